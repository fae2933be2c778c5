//! `--record DIR` writes a rosbag2 folder (`DIR/bag`: MCAP storage, CDR, message definitions
//! embedded, `metadata.yaml`) next to the CSVs, and the real `rosbags` reader (Python, installed
//! by `scripts/setup-rosbags` into `.venv-rosbags`) reads it back: every topic the bridge reads
//! and writes, with the counts the CSVs and the simulated lab saw, and decoded messages.
//! Skipped (with a message) only when the package index cannot be reached.

mod bridge_common;
use bridge_common::lab;
use ceim::bridge::labsim::LabSim;
use ceim::bridge::run::{run, RunOptions};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn rosbags_python() -> Option<std::path::PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let st = Command::new("bash").arg(root.join("scripts/setup-rosbags")).status().expect("run scripts/setup-rosbags");
    match st.code() {
        Some(0) => Some(root.join(".venv-rosbags/bin/python")),
        Some(75) => None,
        _ => panic!("scripts/setup-rosbags failed: {st:?}"),
    }
}

fn csv_rows(path: &Path, car: &str) -> usize {
    std::fs::read_to_string(path).expect("csv").lines().skip(1).filter(|l| l.split(',').nth(1) == Some(car)).count()
}

#[test]
fn record_writes_a_rosbag2_that_rosbags_reads_back() {
    let Some(python) = rosbags_python() else {
        eprintln!("SKIPPED record_writes_a_rosbag2_that_rosbags_reads_back: PyPI unreachable, cannot install rosbags");
        return;
    };
    let mut cfg = lab("two-vehicle.toml");
    cfg.sim.drop_probability = 0.0;
    let sim = LabSim::start(&cfg).expect("labsim");
    cfg.rosbridge_url = sim.url();
    let dir = std::env::temp_dir().join(format!("ceim-bridge-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions { record_dir: Some(dir.clone()), max_duration: Some(Duration::from_secs(3)), ..RunOptions::default() };
    let c2 = cfg.clone();
    let h = std::thread::spawn(move || run(&c2, opts).expect("bridge runs"));
    // An e-stop engaged and released while it runs (two messages on the e-stop topic).
    std::thread::sleep(Duration::from_millis(1200));
    sim.publish(&cfg.estop_topic, &serde_json::json!({ "data": true }));
    std::thread::sleep(Duration::from_millis(300));
    sim.publish(&cfg.estop_topic, &serde_json::json!({ "data": false }));
    let summary = h.join().expect("bridge thread");
    std::thread::sleep(Duration::from_millis(100));
    let bag = dir.join("bag");
    assert!(bag.join("metadata.yaml").is_file() && bag.join("ceim_0.mcap").is_file(), "{:?}", std::fs::read_dir(&bag).map(|d| d.count()));
    let out = Command::new(&python).arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/bridge_common/read_bag.py")).arg(&bag).output().expect("python");
    assert!(out.status.success(), "rosbags could not read the bag: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let topics = &v["topics"];
    let count = |t: &str| topics[t]["read"].as_u64().unwrap_or_else(|| panic!("topic {t} missing: {topics}"));
    assert_eq!(topics.as_object().expect("topics").len(), 3 * cfg.cars.len() + 1, "{topics}");
    for t in topics.as_object().expect("topics").values() {
        assert_eq!(t["indexed"], t["read"], "index and messages disagree: {t}");
    }
    assert_eq!(count(&cfg.estop_topic), 2);
    assert_eq!(topics[&cfg.estop_topic]["type"], "std_msgs/msg/Bool");
    assert_eq!(topics[&cfg.estop_topic]["last"]["data"], false);
    let mut commands = 0;
    for (i, c) in cfg.cars.iter().enumerate() {
        // Every command sent is in the bag and in commands.csv; every pose received in both
        // (none was rejected); every plan the lab received.
        let n_cmd = count(&c.command_topic);
        assert_eq!(n_cmd as usize, csv_rows(&dir.join("commands.csv"), &c.id), "{}: commands", c.id);
        assert_eq!(n_cmd as usize, sim.commands().iter().filter(|x| x.car == i).count(), "{}: commands the lab received", c.id);
        commands += n_cmd;
        assert!(count(&c.pose_topic) > 150, "{}: {} poses", c.id, count(&c.pose_topic));
        assert_eq!(count(&c.pose_topic) as usize, csv_rows(&dir.join("poses.csv"), &c.id), "{}: poses", c.id);
        assert_eq!(count(&c.path_topic), sim.paths_received(i), "{}: plans", c.id);
        assert!(count(&c.path_topic) > 3);
        assert_eq!(topics[&c.command_topic]["type"], "ackermann_msgs/msg/AckermannDriveStamped");
        assert_eq!(topics[&c.pose_topic]["type"], "geometry_msgs/msg/PoseStamped");
        assert_eq!(topics[&c.path_topic]["type"], "nav_msgs/msg/Path");
        // Decoded: the last command is the shutdown stop as the lab received it.
        let last = &topics[&c.command_topic]["last"];
        let got = sim.commands().into_iter().rfind(|x| x.car == i).expect("commands");
        assert_eq!(last["drive"]["speed"].as_f64(), Some(0.0), "{last}");
        assert_eq!(last["header"]["frame_id"], "base_link");
        let stamp = last["header"]["stamp"]["sec"].as_f64().unwrap() + last["header"]["stamp"]["nanosec"].as_f64().unwrap() * 1e-9;
        assert!((stamp - got.stamp).abs() < 1e-6, "{}: bag stamp {stamp:.9}, sent {:.9}", c.id, got.stamp);
        assert!((last["drive"]["steering_angle"].as_f64().unwrap() - got.steer).abs() < 1e-6);
        // What the bridge sends is logged at its stamp.
        let ns = last["header"]["stamp"]["sec"].as_u64().unwrap() * 1_000_000_000 + last["header"]["stamp"]["nanosec"].as_u64().unwrap();
        assert_eq!(topics[&c.command_topic]["last_log_ns"].as_u64(), Some(ns));
        // The last pose: in the mocap frame, on the car's lane, a unit quaternion.
        let p = &topics[&c.pose_topic]["last"];
        assert_eq!(p["header"]["frame_id"], cfg.frame.frame_id);
        let q = &p["pose"]["orientation"];
        let n: f64 = ["x", "y", "z", "w"].iter().map(|k| q[*k].as_f64().unwrap().powi(2)).sum();
        assert!((n - 1.0).abs() < 1e-9, "{p}");
        // ... where the car truly was when that pose was sampled (identity frame, 2 mm noise).
        let ps = p["header"]["stamp"]["sec"].as_f64().unwrap() + p["header"]["stamp"]["nanosec"].as_f64().unwrap() * 1e-9;
        let trace = sim.trace();
        let row = trace.iter().filter(|r| r.car == i).min_by(|a, b| (sim.stamp_at(a.t) - ps).abs().total_cmp(&(sim.stamp_at(b.t) - ps).abs())).expect("trace");
        let truth = row.state.pos;
        let (x, y) = (p["pose"]["position"]["x"].as_f64().unwrap(), p["pose"]["position"]["y"].as_f64().unwrap());
        assert!((x - truth.x.0).hypot(y - truth.y.0) < 0.02, "{}: last pose ({x}, {y}) vs the car at {truth:?} then", c.id);
        // The last plan: a path with points, in the mocap frame.
        let path = &topics[&c.path_topic]["last"];
        assert!(path["poses"].as_array().is_some_and(|a| a.len() > 5), "{path}");
        assert_eq!(path["header"]["frame_id"], cfg.frame.frame_id);
    }
    assert_eq!(commands, summary.commands_sent);
    eprintln!(
        "bag: {} commands, {} + {} poses, {} + {} plans, 2 e-stops; {} bytes of MCAP",
        commands,
        count(&cfg.cars[0].pose_topic),
        count(&cfg.cars[1].pose_topic),
        count(&cfg.cars[0].path_topic),
        count(&cfg.cars[1].path_topic),
        std::fs::metadata(bag.join("ceim_0.mcap")).map_or(0, |m| m.len())
    );
    let _ = std::fs::remove_dir_all(&dir);
}
