//! The `ceim-bridge` binary against the simulated lab: SIGINT (Ctrl-C) sends a stop to every car
//! before it exits, and `--record DIR` writes poses, commands and events as CSV.

mod bridge_common;
use bridge_common::lab;
use ceim::bridge::labsim::LabSim;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn ctrl_c_stops_every_car_and_record_writes_csv() {
    let cfg = lab("two-vehicle.toml");
    let sim = LabSim::start(&cfg).expect("labsim");
    let dir = std::env::temp_dir().join(format!("ceim-bridge-ctrlc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/lab/two-vehicle.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ceim-bridge"))
        .args([config, "--url", &sim.url(), "--record"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn ceim-bridge");
    // Wait until the cars are driving, and for a second of recording.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) && !sim.states().iter().any(|s| s.speed > 0.2) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let t_drive = Instant::now();
    while t_drive.elapsed() < Duration::from_secs(1) && sim.states().iter().any(|s| s.speed > 0.2) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(sim.states().iter().any(|s| s.speed > 0.2), "cars never drove");
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill -INT");
    assert!(status.success());
    let t1 = Instant::now();
    let exit = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        assert!(t1.elapsed() < Duration::from_secs(5), "ceim-bridge did not exit after SIGINT");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().expect("stderr"), &mut stderr).expect("read stderr");
    assert!(exit.success(), "exit {exit:?}: {stderr}");
    assert!(stderr.contains("STOP east_0: shutdown") && stderr.contains("STOP north_0: shutdown"), "{stderr}");
    std::thread::sleep(Duration::from_millis(100));
    let cmds = sim.commands();
    for car in 0..2 {
        let last = cmds.iter().rev().find(|c| c.car == car).expect("commands");
        assert_eq!(last.speed, 0.0, "car {car}: last command {last:?}");
    }
    // The recording.
    let poses = std::fs::read_to_string(dir.join("poses.csv")).expect("poses.csv");
    let commands = std::fs::read_to_string(dir.join("commands.csv")).expect("commands.csv");
    let events = std::fs::read_to_string(dir.join("events.csv")).expect("events.csv");
    assert!(poses.starts_with("t_s,car,x_m,y_m,heading_rad,speed_mps,along_m\n") && poses.lines().count() > 50, "{}", &poses[..poses.len().min(300)]);
    assert!(commands.starts_with("t_s,car,speed_mps,steer_rad,mode,cause\n") && commands.lines().count() > 20);
    assert!(commands.lines().any(|l| l.ends_with(",track,")), "no tracked command recorded");
    assert!(commands.lines().last().is_some_and(|l| l.ends_with(",stop,shutdown")), "{:?}", commands.lines().last());
    assert!(events.contains("STOP east_0: shutdown"));
    // Every row parses, both cars are in both files, and time never goes back (replayable).
    for (name, text, n_fields) in [("poses.csv", &poses, 7), ("commands.csv", &commands, 6)] {
        let mut last_t = f64::NEG_INFINITY;
        let mut cars = std::collections::BTreeSet::new();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), n_fields, "{name}: {line}");
            let t: f64 = f[0].parse().unwrap_or_else(|_| panic!("{name}: bad t_s in {line}"));
            assert!(t >= last_t, "{name}: time goes back at {line}");
            last_t = t;
            cars.insert(f[1].to_string());
            let numeric = if name == "poses.csv" { &f[2..7] } else { &f[2..4] };
            assert!(numeric.iter().all(|x| x.parse::<f64>().is_ok_and(f64::is_finite)), "{name}: {line}");
        }
        assert_eq!(cars.into_iter().collect::<Vec<_>>(), vec!["east_0".to_string(), "north_0".to_string()], "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
