//! rosbridge v2 frames, byte for byte: what the bridge sends and what it accepts from
//! `rosbridge_server` (ROS 1 and ROS 2 header layouts).

use ceim::bridge::rosbridge::*;

fn ros1_header(seq: u32, t: f64, frame: &str) -> Header {
    Header { seq, stamp: Stamp::from_secs_f64(t), frame_id: frame.into(), version: RosVersion::Ros1 }
}

#[test]
fn advertise_subscribe_unsubscribe_bytes() {
    assert_eq!(
        Op::advertise("/car1/ackermann_cmd", MsgType::AckermannDriveStamped, RosVersion::Ros1).encode(),
        r#"{"op":"advertise","topic":"/car1/ackermann_cmd","type":"ackermann_msgs/AckermannDriveStamped"}"#
    );
    assert_eq!(
        Op::advertise("/car1/plan", MsgType::Path, RosVersion::Ros2).encode(),
        r#"{"op":"advertise","topic":"/car1/plan","type":"nav_msgs/msg/Path"}"#
    );
    assert_eq!(
        Op::subscribe("/vrpn_client_node/car1/pose", MsgType::PoseStamped, RosVersion::Ros1).encode(),
        r#"{"op":"subscribe","topic":"/vrpn_client_node/car1/pose","type":"geometry_msgs/PoseStamped","throttle_rate":0,"queue_length":1}"#
    );
    assert_eq!(
        Op::subscribe("/ceim/estop", MsgType::Bool, RosVersion::Ros2).encode(),
        r#"{"op":"subscribe","topic":"/ceim/estop","type":"std_msgs/msg/Bool","throttle_rate":0,"queue_length":1}"#
    );
    assert_eq!(Op::unsubscribe("/ceim/estop").encode(), r#"{"op":"unsubscribe","topic":"/ceim/estop"}"#);
}

#[test]
fn ackermann_publish_bytes_ros1_and_ros2() {
    let drive = AckermannDrive { steering_angle: -0.25, steering_angle_velocity: 0.0, speed: 0.5, acceleration: 0.0, jerk: 0.0 };
    let m = AckermannDriveStamped { header: ros1_header(7, 12.5, "base_link"), drive };
    assert_eq!(
        Op::publish("/car1/ackermann_cmd", &m).encode(),
        r#"{"op":"publish","topic":"/car1/ackermann_cmd","msg":{"drive":{"acceleration":0.0,"jerk":0.0,"speed":0.5,"steering_angle":-0.25,"steering_angle_velocity":0.0},"header":{"frame_id":"base_link","seq":7,"stamp":{"nsecs":500000000,"secs":12}}}}"#
    );
    let m2 = AckermannDriveStamped { header: Header { version: RosVersion::Ros2, ..ros1_header(7, 12.5, "base_link") }, drive };
    assert_eq!(
        Op::publish("/car1/ackermann_cmd", &m2).encode(),
        r#"{"op":"publish","topic":"/car1/ackermann_cmd","msg":{"drive":{"acceleration":0.0,"jerk":0.0,"speed":0.5,"steering_angle":-0.25,"steering_angle_velocity":0.0},"header":{"frame_id":"base_link","stamp":{"nanosec":500000000,"sec":12}}}}"#
    );
}

#[test]
fn estop_and_path_bytes() {
    assert_eq!(Op::publish("/ceim/estop", &BoolMsg { data: true }).encode(), r#"{"op":"publish","topic":"/ceim/estop","msg":{"data":true}}"#);
    let p = PathMsg { header: ros1_header(1, 2.0, "world"), poses: vec![PoseStamped::planar_msg(ros1_header(0, 2.0, "world"), 1.0, -0.5, 0.0)] };
    assert_eq!(
        Op::publish("/car1/plan", &p).encode(),
        r#"{"op":"publish","topic":"/car1/plan","msg":{"header":{"frame_id":"world","seq":1,"stamp":{"nsecs":0,"secs":2}},"poses":[{"header":{"frame_id":"world","seq":0,"stamp":{"nsecs":0,"secs":2}},"pose":{"orientation":{"w":1.0,"x":0.0,"y":0.0,"z":0.0},"position":{"x":1.0,"y":-0.5,"z":0.0}}}]}}"#
    );
}

#[test]
fn decodes_rosbridge_pose_frames() {
    // As rosbridge_server (ROS 1) sends a mocap pose: spaces after separators, yaw = 90°.
    let ros1 = r#"{"op": "publish", "topic": "/vrpn_client_node/car1/pose", "msg": {"header": {"seq": 4711, "stamp": {"secs": 1700000000, "nsecs": 250000000}, "frame_id": "world"}, "pose": {"position": {"x": 1.25, "y": -0.5, "z": 0.05}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.7071067811865476, "w": 0.7071067811865476}}}}"#;
    let Op::Publish { topic, msg, .. } = Op::decode(ros1).unwrap() else { panic!("not a publish") };
    assert_eq!(topic, "/vrpn_client_node/car1/pose");
    let p = PoseStamped::from_json(&msg).unwrap();
    assert_eq!(p.header.seq, 4711);
    assert_eq!(p.header.version, RosVersion::Ros1);
    let pl = p.planar().unwrap();
    assert_eq!((pl.x, pl.y), (1.25, -0.5));
    assert!((pl.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!((pl.stamp - 1_700_000_000.25).abs() < 1e-6);
    // ROS 2 (no seq, sec/nanosec), a pitched-and-rolled-free quaternion with yaw = -135°.
    let q = QuaternionMsg::from_yaw(-0.75 * std::f64::consts::PI);
    let ros2 = format!(
        r#"{{"op":"publish","topic":"/car2/pose","msg":{{"header":{{"stamp":{{"sec":10,"nanosec":5}},"frame_id":"map"}},"pose":{{"position":{{"x":0.0,"y":0.0,"z":0.0}},"orientation":{{"x":0.0,"y":0.0,"z":{},"w":{}}}}}}}}}"#,
        q.z, q.w
    );
    let Op::Publish { msg, .. } = Op::decode(&ros2).unwrap() else { panic!() };
    let p = PoseStamped::from_json(&msg).unwrap();
    assert_eq!(p.header.version, RosVersion::Ros2);
    assert_eq!(p.header.stamp, Stamp { secs: 10, nsecs: 5 });
    assert!((p.planar().unwrap().yaw + 0.75 * std::f64::consts::PI).abs() < 1e-12);
}

#[test]
fn decodes_status_and_bool_and_commands() {
    let st = Op::decode(r#"{"op": "status", "level": "error", "msg": "Unable to load the manifest for package foo"}"#).unwrap();
    assert!(matches!(st, Op::Status { ref level, .. } if level == "error"));
    let Op::Publish { msg, .. } = Op::decode(r#"{"op":"publish","topic":"/ceim/estop","msg":{"data":false}}"#).unwrap() else { panic!() };
    assert_eq!(BoolMsg::from_json(&msg).unwrap(), BoolMsg { data: false });
    let cmd = r#"{"header":{"seq":1,"stamp":{"secs":0,"nsecs":0},"frame_id":""},"drive":{"steering_angle":0.1,"steering_angle_velocity":0.0,"speed":0.3,"acceleration":0.0,"jerk":0.0}}"#;
    let v: serde_json::Value = serde_json::from_str(cmd).unwrap();
    let m = AckermannDriveStamped::from_json(&v).unwrap();
    assert_eq!((m.drive.speed, m.drive.steering_angle), (0.3, 0.1));
    // Round trip of our own encoding.
    let back = Op::decode(&Op::publish("/c", &m).encode()).unwrap();
    let Op::Publish { msg, .. } = back else { panic!() };
    assert_eq!(AckermannDriveStamped::from_json(&msg).unwrap(), m);
}

#[test]
fn typed_errors() {
    assert!(matches!(Op::decode("not json"), Err(ProtocolError::Json { .. })));
    assert!(matches!(Op::decode(r#"{"topic":"/x"}"#), Err(ProtocolError::NoOp)));
    assert!(matches!(Op::decode(r#"{"op":"call_service","service":"/x"}"#), Err(ProtocolError::UnknownOp(ref o)) if o == "call_service"));
    assert!(matches!(Op::decode(r#"{"op":"publish","topic":"/x"}"#), Err(ProtocolError::Json { .. })));
    let zero_q: serde_json::Value = serde_json::from_str(
        r#"{"header":{"seq":1,"stamp":{"secs":0,"nsecs":0},"frame_id":"w"},"pose":{"position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":0}}}"#,
    )
    .unwrap();
    let e = PoseStamped::from_json(&zero_q).unwrap().planar().unwrap_err();
    assert!(matches!(e, ProtocolError::BadValue { .. }) && e.to_string().contains("quaternion"), "{e}");
    let wrong: serde_json::Value = serde_json::from_str(r#"{"data":"yes"}"#).unwrap();
    assert!(BoolMsg::from_json(&wrong).unwrap_err().to_string().contains("std_msgs/Bool"));
}
