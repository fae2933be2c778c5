//! The simulated lab on its own, seen by a plain rosbridge client (tungstenite on 127.0.0.1):
//! pose rate, seeded noise, latency and dropouts as configured; commands move the car with
//! the kinematic bicycle; every lab scenario file loads and validates.

mod bridge_common;
use bridge_common::lab;
use ceim::bridge::config::LabConfig;
use ceim::bridge::labsim::LabSim;
use ceim::bridge::rosbridge::*;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::{Message, WebSocket};

fn client(url: &str) -> WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>> {
    let (ws, _) = tungstenite::connect(url).expect("connect");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_millis(20))).expect("timeout");
    }
    ws
}

/// Poses of `topic` received for `secs`: (receipt time on the simulated mocap clock, pose).
fn collect(ws: &mut WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>, sim: &LabSim, topic: &str, secs: f64) -> Vec<(f64, PlanarPose)> {
    let mut out = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        if let Ok(Message::Text(t)) = ws.read() {
            if let Ok(Op::Publish { topic: tp, msg, .. }) = Op::decode(t.as_str()) {
                if tp == topic {
                    out.push((sim.stamp_now(), PoseStamped::from_json(&msg).expect("pose").planar().expect("planar")));
                }
            }
        }
    }
    out
}

#[test]
fn poses_have_the_configured_rate_noise_latency_and_dropouts() {
    let mut cfg = lab("two-vehicle.toml");
    cfg.sim.pose_rate_hz = 100.0;
    cfg.sim.noise_pos_m = 0.01;
    cfg.sim.noise_yaw_rad = 0.02;
    cfg.sim.latency_s = 0.05;
    cfg.sim.drop_probability = 0.2;
    let sim = LabSim::start(&cfg).expect("labsim");
    let mut ws = client(&sim.url());
    let topic = cfg.cars[0].pose_topic.clone();
    ws.send(Message::text(Op::subscribe(&topic, MsgType::PoseStamped, RosVersion::Ros1).encode())).expect("subscribe");
    let poses = collect(&mut ws, &sim, &topic, 1.5);
    // 100 Hz minus 20 % dropped, over ~1.5 s (allow for the subscription start).
    let n = poses.len() as f64;
    assert!((95.0..=135.0).contains(&n), "{n} poses in 1.5 s");
    // Latency: received at least 50 ms after the stamp (the sampling time, mocap clock).
    let lat: Vec<f64> = poses.iter().map(|(t, p)| t - p.stamp).collect();
    assert!(lat.iter().all(|&l| l >= 0.049), "latency below 50 ms: {:?}", lat.iter().cloned().fold(f64::INFINITY, f64::min));
    let mean_lat = lat.iter().sum::<f64>() / n;
    assert!(mean_lat < 0.07, "mean latency {mean_lat}");
    // Noise: the car stands still (no commands), so the spread is the noise.
    let truth = sim.states()[0].pos;
    let sd = (poses.iter().map(|(_, p)| (p.x - truth.x.0).powi(2)).sum::<f64>() / n).sqrt();
    assert!((0.007..0.013).contains(&sd), "x noise sd {sd} (configured 0.01)");
    // A cut stream: nothing arrives.
    sim.set_dropout(&cfg.cars[0].id, true);
    let _in_flight = collect(&mut ws, &sim, &topic, 0.2); // sampled before the cut, still delayed
    assert!(collect(&mut ws, &sim, &topic, 0.3).is_empty());
}

#[test]
fn commands_drive_the_kinematic_bicycle() {
    let mut cfg = lab("two-vehicle.toml");
    cfg.sim.noise_pos_m = 0.0;
    let sim = LabSim::start(&cfg).expect("labsim");
    let mut ws = client(&sim.url());
    let car = &cfg.cars[0];
    ws.send(Message::text(Op::advertise(&car.command_topic, MsgType::AckermannDriveStamped, RosVersion::Ros1).encode())).expect("advertise");
    let start = sim.states()[0];
    // 0.5 m/s with full left lock for 1 s, commanded at 50 Hz; over the car's limit on purpose.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) {
        let m = AckermannDriveStamped { header: Header::default(), drive: AckermannDrive { speed: 0.5, steering_angle: 1.5, ..Default::default() } };
        ws.send(Message::text(Op::publish(&car.command_topic, &m).encode())).expect("publish");
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = sim.states()[0];
    assert!((s.speed - 0.5).abs() < 0.02, "speed {}", s.speed);
    assert!((s.steer - car.max_steer_rad).abs() < 1e-3, "steering not clamped to the limit: {}", s.steer);
    let turned = s.heading - start.heading;
    assert!(turned > 0.5, "turned {turned} rad");
    // Without commands the onboard watchdog brakes the car.
    std::thread::sleep(Duration::from_millis((cfg.sim.command_timeout_s * 1000.0) as u64 + 800));
    assert!(sim.states()[0].speed.abs() < 0.02, "still moving: {:?}", sim.states()[0]);
    assert!(sim.commands().iter().filter(|c| c.car == 0).count() >= 40);
    // A malformed command is answered with a status error, as rosbridge does.
    ws.send(Message::text(r#"{"op":"publish","topic":"/east_0/ackermann_cmd","msg":{"drive":{"speed":"fast"}}}"#)).expect("send");
    let t1 = Instant::now();
    let mut status = None;
    while t1.elapsed() < Duration::from_secs(1) && status.is_none() {
        if let Ok(Message::Text(t)) = ws.read() {
            if let Ok(Op::Status { level, msg, .. }) = Op::decode(t.as_str()) {
                status = Some((level, msg));
            }
        }
    }
    let (level, msg) = status.expect("a status frame");
    assert_eq!(level, "error");
    assert!(msg.contains("/east_0/ackermann_cmd"), "{msg}");
}

#[test]
fn every_lab_scenario_loads_and_errors_name_file_and_field() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/lab");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).expect("scenarios/lab") {
        let p = e.expect("entry").path();
        if p.extension().is_some_and(|x| x == "toml") {
            LabConfig::load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 3, "{n} lab scenarios");
    let text = std::fs::read_to_string(dir.join("two-vehicle.toml")).expect("read").replace("pose_timeout_s = 0.2", "pose_timeout_s = -1.0");
    let e = LabConfig::from_toml(&text, "lab.toml").unwrap_err().to_string();
    assert!(e.starts_with("lab.toml: pose_timeout_s"), "{e}");
}
