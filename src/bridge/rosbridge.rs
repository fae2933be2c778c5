//! The rosbridge v2 protocol, pure: the JSON operations a rosbridge client and server exchange
//! over the WebSocket, and the four ROS message types the bridge uses, encoded and decoded exactly
//! as `rosbridge_server` sends them. No sockets here (see [`super::link`]).
//!
//! Operations (`"op"` field): `advertise`, `unadvertise`, `publish`, `subscribe`,
//! `unsubscribe`, and the server's `status` reports. Messages:
//! `geometry_msgs/PoseStamped` (motion-capture poses in), `ackermann_msgs/AckermannDriveStamped`
//! (commands out), `nav_msgs/Path` (planned path out, for RViz) and `std_msgs/Bool` (e-stop in).
//!
//! ROS 1 and ROS 2 differ in the header: ROS 1 has `seq` and a stamp `{secs, nsecs}`, ROS 2 has
//! no `seq` and a stamp `{sec, nanosec}`; type names are `pkg/Msg` (ROS 1) and `pkg/msg/Msg`
//! (ROS 2). Decoding accepts both; encoding follows the configured [`RosVersion`].

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Which ROS generation the rosbridge server runs (header layout and type names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RosVersion {
    /// ROS 1 (`rosbridge_server` on Noetic and earlier).
    #[default]
    Ros1,
    /// ROS 2 (`rosbridge_server` on Humble and later).
    Ros2,
}

/// The ROS message types the bridge speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MsgType {
    /// `geometry_msgs/PoseStamped`.
    PoseStamped,
    /// `ackermann_msgs/AckermannDriveStamped`.
    AckermannDriveStamped,
    /// `nav_msgs/Path`.
    Path,
    /// `std_msgs/Bool`.
    Bool,
}

impl MsgType {
    /// The type name as rosbridge expects it for `version`.
    pub fn name(self, version: RosVersion) -> &'static str {
        match (self, version) {
            (MsgType::PoseStamped, RosVersion::Ros1) => "geometry_msgs/PoseStamped",
            (MsgType::PoseStamped, RosVersion::Ros2) => "geometry_msgs/msg/PoseStamped",
            (MsgType::AckermannDriveStamped, RosVersion::Ros1) => "ackermann_msgs/AckermannDriveStamped",
            (MsgType::AckermannDriveStamped, RosVersion::Ros2) => "ackermann_msgs/msg/AckermannDriveStamped",
            (MsgType::Path, RosVersion::Ros1) => "nav_msgs/Path",
            (MsgType::Path, RosVersion::Ros2) => "nav_msgs/msg/Path",
            (MsgType::Bool, RosVersion::Ros1) => "std_msgs/Bool",
            (MsgType::Bool, RosVersion::Ros2) => "std_msgs/msg/Bool",
        }
    }

    /// The type for a name in either spelling (`pkg/Msg` or `pkg/msg/Msg`).
    pub fn parse(name: &str) -> Option<MsgType> {
        let short = name.replacen("/msg/", "/", 1);
        match short.as_str() {
            "geometry_msgs/PoseStamped" => Some(MsgType::PoseStamped),
            "ackermann_msgs/AckermannDriveStamped" => Some(MsgType::AckermannDriveStamped),
            "nav_msgs/Path" => Some(MsgType::Path),
            "std_msgs/Bool" => Some(MsgType::Bool),
            _ => None,
        }
    }
}

/// Why a rosbridge frame could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The text is not JSON, or does not have the operation's shape.
    #[error("rosbridge: malformed {what}: {source}")]
    Json {
        /// What was being decoded (an operation or a message type).
        what: &'static str,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
    },
    /// The frame has no `op` field or it is not a string.
    #[error("rosbridge: frame has no \"op\" field")]
    NoOp,
    /// An operation the protocol does not define (or that this bridge does not use).
    #[error("rosbridge: unknown op \"{0}\"")]
    UnknownOp(String),
    /// A message field is NaN/infinite or out of range.
    #[error("rosbridge: {what}: {reason}")]
    BadValue {
        /// The message type or field.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

fn json_err(what: &'static str) -> impl FnOnce(serde_json::Error) -> ProtocolError {
    move |source| ProtocolError::Json { what, source }
}

// ---------------------------------------------------------------------------------------------
// Operations
// ---------------------------------------------------------------------------------------------

/// One rosbridge v2 operation (one WebSocket text frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum Op {
    /// Announce that this client will publish on `topic`.
    Advertise {
        /// Topic name.
        topic: String,
        /// Message type name.
        #[serde(rename = "type")]
        msg_type: String,
        /// Optional request id.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
    /// Withdraw an advertisement.
    Unadvertise {
        /// Topic name.
        topic: String,
        /// Optional request id.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
    /// A message on a topic (client → server: publish it; server → client: a subscribed message).
    Publish {
        /// Topic name.
        topic: String,
        /// The message as JSON.
        msg: Value,
        /// Optional request id.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
    /// Ask the server to forward messages of `topic`.
    Subscribe {
        /// Topic name.
        topic: String,
        /// Message type name (optional in the protocol; the bridge always sends it).
        #[serde(rename = "type", default, skip_serializing_if = "Option::is_none")]
        msg_type: Option<String>,
        /// Minimum time between two forwarded messages, in milliseconds (0 = every message).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        throttle_rate: Option<u32>,
        /// Server-side queue length (1 = only the newest message).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        queue_length: Option<u32>,
        /// Optional request id.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
    /// Stop forwarding `topic`.
    Unsubscribe {
        /// Topic name.
        topic: String,
        /// Optional request id.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
    /// A status report of the server (errors, warnings).
    Status {
        /// `error`, `warning`, `info` or `none`.
        #[serde(default)]
        level: String,
        /// The text.
        #[serde(default)]
        msg: String,
        /// Id of the request it refers to.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
}

impl Op {
    /// `advertise` of `topic` with type `t`.
    pub fn advertise(topic: &str, t: MsgType, v: RosVersion) -> Op {
        Op::Advertise { topic: topic.to_string(), msg_type: t.name(v).to_string(), id: None }
    }
    /// `subscribe` to `topic` with type `t`, every message (`throttle_rate` 0), newest only
    /// (`queue_length` 1).
    pub fn subscribe(topic: &str, t: MsgType, v: RosVersion) -> Op {
        Op::Subscribe {
            topic: topic.to_string(),
            msg_type: Some(t.name(v).to_string()),
            throttle_rate: Some(0),
            queue_length: Some(1),
            id: None,
        }
    }
    /// `publish` of a message on `topic`.
    pub fn publish<M: Serialize>(topic: &str, msg: &M) -> Op {
        // Serializing the plain message structs of this module cannot fail (no maps with
        // non-string keys); keep a null message rather than panic if it ever did.
        Op::Publish { topic: topic.to_string(), msg: serde_json::to_value(msg).unwrap_or(Value::Null), id: None }
    }
    /// `unsubscribe` from `topic`.
    pub fn unsubscribe(topic: &str) -> Op { Op::Unsubscribe { topic: topic.to_string(), id: None } }

    /// The JSON text of the frame.
    pub fn encode(&self) -> String {
        // Same reasoning as in `publish`: these types always serialize.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Decode one text frame.
    pub fn decode(text: &str) -> Result<Op, ProtocolError> {
        let v: Value = serde_json::from_str(text).map_err(json_err("frame"))?;
        let op = v.get("op").and_then(Value::as_str).ok_or(ProtocolError::NoOp)?;
        match op {
            "advertise" | "unadvertise" | "publish" | "subscribe" | "unsubscribe" | "status" => {
                serde_json::from_value(v).map_err(json_err("operation"))
            }
            other => Err(ProtocolError::UnknownOp(other.to_string())),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Messages
// ---------------------------------------------------------------------------------------------

/// A ROS time stamp. Decodes `{secs, nsecs}` (ROS 1) and `{sec, nanosec}` (ROS 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub struct Stamp {
    /// Whole seconds.
    #[serde(alias = "sec")]
    pub secs: i64,
    /// Nanoseconds, `0..1e9`.
    #[serde(alias = "nanosec")]
    pub nsecs: u32,
}

impl Stamp {
    /// A stamp from seconds (negative values clamp to 0).
    pub fn from_secs_f64(t: f64) -> Stamp {
        let t = if t.is_finite() { t.max(0.0) } else { 0.0 };
        let secs = t.floor();
        let nsecs = ((t - secs) * 1e9).round().min(999_999_999.0) as u32;
        Stamp { secs: secs as i64, nsecs }
    }
    /// Seconds as `f64`.
    pub fn as_secs_f64(&self) -> f64 { self.secs as f64 + self.nsecs as f64 * 1e-9 }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Sequence number (ROS 1 only; 0 when absent).
    pub seq: u32,
    /// Time stamp.
    pub stamp: Stamp,
    /// Coordinate frame.
    pub frame_id: String,
    /// Layout to encode with.
    pub version: RosVersion,
}

#[derive(Serialize)]
struct Ros1Stamp {
    secs: i64,
    nsecs: u32,
}
#[derive(Serialize)]
struct Ros2Stamp {
    sec: i64,
    nanosec: u32,
}
#[derive(Serialize)]
struct Ros1Header<'a> {
    seq: u32,
    stamp: Ros1Stamp,
    frame_id: &'a str,
}
#[derive(Serialize)]
struct Ros2Header<'a> {
    stamp: Ros2Stamp,
    frame_id: &'a str,
}

impl Serialize for Header {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.version {
            RosVersion::Ros1 => Ros1Header {
                seq: self.seq,
                stamp: Ros1Stamp { secs: self.stamp.secs, nsecs: self.stamp.nsecs },
                frame_id: &self.frame_id,
            }
            .serialize(s),
            RosVersion::Ros2 => Ros2Header {
                stamp: Ros2Stamp { sec: self.stamp.secs, nanosec: self.stamp.nsecs },
                frame_id: &self.frame_id,
            }
            .serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for Header {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Raw {
            seq: Option<u32>,
            #[serde(default)]
            stamp: Stamp,
            #[serde(default)]
            frame_id: String,
        }
        let r = Raw::deserialize(d)?;
        let version = if r.seq.is_some() { RosVersion::Ros1 } else { RosVersion::Ros2 };
        Ok(Header { seq: r.seq.unwrap_or(0), stamp: r.stamp, frame_id: r.frame_id, version })
    }
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PointMsg {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// z, metres.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuaternionMsg {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for QuaternionMsg {
    fn default() -> Self { Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } }
}

impl QuaternionMsg {
    /// The rotation by `yaw` radians about z.
    pub fn from_yaw(yaw: f64) -> QuaternionMsg {
        let (s, c) = (0.5 * yaw).sin_cos();
        QuaternionMsg { x: 0.0, y: 0.0, z: s, w: c }
    }
    /// Yaw (rotation about z, counter-clockwise from x, in `(-π, π]`) of the (not necessarily
    /// normalised) quaternion: `atan2(2(wz + xy), 1 − 2(y² + z²))` after normalisation. `None`
    /// for a zero or non-finite quaternion.
    pub fn yaw(&self) -> Option<f64> {
        let n = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        if !(n.is_finite() && n > 1e-9) {
            return None;
        }
        let (x, y, z, w) = (self.x / n, self.y / n, self.z / n, self.w / n);
        Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseMsg {
    /// Position.
    pub position: PointMsg,
    /// Orientation.
    pub orientation: QuaternionMsg,
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: PoseMsg,
}

/// A planar pose decoded from a [`PoseStamped`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// x, metres (message frame).
    pub x: f64,
    /// y, metres (message frame).
    pub y: f64,
    /// Yaw, radians, counter-clockwise from x.
    pub yaw: f64,
    /// The header's stamp, seconds.
    pub stamp: f64,
}

impl PoseStamped {
    /// Decode a `msg` object.
    pub fn from_json(v: &Value) -> Result<PoseStamped, ProtocolError> {
        PoseStamped::deserialize(v).map_err(json_err("geometry_msgs/PoseStamped"))
    }
    /// The planar pose (x, y, yaw); an error for non-finite coordinates or a zero quaternion.
    pub fn planar(&self) -> Result<PlanarPose, ProtocolError> {
        let p = self.pose.position;
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(ProtocolError::BadValue { what: "geometry_msgs/PoseStamped", reason: "position is not finite".into() });
        }
        let yaw = self.pose.orientation.yaw().ok_or_else(|| ProtocolError::BadValue {
            what: "geometry_msgs/PoseStamped",
            reason: "orientation quaternion is zero or not finite".into(),
        })?;
        Ok(PlanarPose { x: p.x, y: p.y, yaw, stamp: self.header.stamp.as_secs_f64() })
    }
    /// A planar pose message.
    pub fn planar_msg(header: Header, x: f64, y: f64, yaw: f64) -> PoseStamped {
        PoseStamped { header, pose: PoseMsg { position: PointMsg { x, y, z: 0.0 }, orientation: QuaternionMsg::from_yaw(yaw) } }
    }
}

/// `ackermann_msgs/AckermannDrive` (the ROS message has `float32` fields).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AckermannDrive {
    /// Desired virtual steering angle, radians (positive = left).
    pub steering_angle: f32,
    /// Desired steering velocity, rad/s (0 = as fast as possible).
    pub steering_angle_velocity: f32,
    /// Desired forward speed, m/s.
    pub speed: f32,
    /// Desired acceleration, m/s² (0 = the driver's default).
    pub acceleration: f32,
    /// Desired jerk, m/s³ (0 = the driver's default).
    pub jerk: f32,
}

/// `ackermann_msgs/AckermannDriveStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AckermannDriveStamped {
    /// Header.
    pub header: Header,
    /// The command.
    pub drive: AckermannDrive,
}

impl AckermannDriveStamped {
    /// Decode a `msg` object; the speed and steering angle must be finite.
    pub fn from_json(v: &Value) -> Result<AckermannDriveStamped, ProtocolError> {
        let m = AckermannDriveStamped::deserialize(v).map_err(json_err("ackermann_msgs/AckermannDriveStamped"))?;
        if !(m.drive.speed.is_finite() && m.drive.steering_angle.is_finite()) {
            return Err(ProtocolError::BadValue { what: "ackermann_msgs/AckermannDriveStamped", reason: "speed or steering angle is not finite".into() });
        }
        Ok(m)
    }
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PathMsg {
    /// Header.
    pub header: Header,
    /// The poses in order.
    pub poses: Vec<PoseStamped>,
}

impl PathMsg {
    /// Decode a `msg` object.
    pub fn from_json(v: &Value) -> Result<PathMsg, ProtocolError> {
        PathMsg::deserialize(v).map_err(json_err("nav_msgs/Path"))
    }
}

/// `std_msgs/Bool`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct BoolMsg {
    /// The value.
    pub data: bool,
}

impl BoolMsg {
    /// Decode a `msg` object.
    pub fn from_json(v: &Value) -> Result<BoolMsg, ProtocolError> {
        BoolMsg::deserialize(v).map_err(json_err("std_msgs/Bool"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_yaw_round_trip() {
        for k in -7..=7 {
            let yaw = k as f64 * 0.45;
            let q = QuaternionMsg::from_yaw(yaw);
            let back = q.yaw().unwrap();
            let d = (back - yaw + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            assert!(d.abs() < 1e-12, "{yaw} -> {back}");
        }
        assert!(QuaternionMsg { x: 0.0, y: 0.0, z: 0.0, w: 0.0 }.yaw().is_none());
        // Unnormalised quaternion gives the same yaw.
        let q = QuaternionMsg::from_yaw(1.0);
        let q2 = QuaternionMsg { x: 0.0, y: 0.0, z: 3.0 * q.z, w: 3.0 * q.w };
        assert!((q2.yaw().unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn msg_type_names() {
        for t in [MsgType::PoseStamped, MsgType::AckermannDriveStamped, MsgType::Path, MsgType::Bool] {
            assert_eq!(MsgType::parse(t.name(RosVersion::Ros1)), Some(t));
            assert_eq!(MsgType::parse(t.name(RosVersion::Ros2)), Some(t));
        }
        assert_eq!(MsgType::parse("std_msgs/String"), None);
    }

    #[test]
    fn stamp_conversion() {
        let s = Stamp::from_secs_f64(12.25);
        assert_eq!(s, Stamp { secs: 12, nsecs: 250_000_000 });
        assert!((s.as_secs_f64() - 12.25).abs() < 1e-12);
        assert_eq!(Stamp::from_secs_f64(-1.0), Stamp::default());
    }
}
