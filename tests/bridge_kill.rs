//! The reproduction with the real binaries: `ceim-labsim` is killed (`SIGKILL`) in the
//! middle of a `ceim-bridge --record` run and started again on the same port 2 s later (a new
//! process: the cars stand at their start poses again, far from where the bridge last saw
//! them). After the reconnect the bridge sends only stops until every car has a pose received
//! on the new connection (the race the issue measured: a plan from the poses before the kill
//! at the first tick after the reconnect; `tests/bridge_safety.rs` holds one car's mocap dark
//! after the reconnect to test the rule deterministically).

mod bridge_common;
use std::net::{TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/lab/two-vehicle.toml");

fn labsim(port: u16) -> Child {
    let child = Command::new(env!("CARGO_BIN_EXE_ceim-labsim")).args([CONFIG, "--port", &port.to_string()]).stderr(Stdio::null()).spawn().expect("spawn ceim-labsim");
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed() < Duration::from_secs(5), "labsim does not listen on {port}");
        std::thread::sleep(Duration::from_millis(10));
    }
    child
}

fn rows(path: &std::path::Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect()
}

#[test]
fn labsim_killed_and_restarted_mid_run() {
    let port = TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port();
    let dir = std::env::temp_dir().join(format!("ceim-bridge-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut sim = labsim(port);
    let bridge = Command::new(env!("CARGO_BIN_EXE_ceim-bridge"))
        .args([CONFIG, "--url", &format!("ws://127.0.0.1:{port}"), "--duration", "8", "--record"])
        .arg(&dir)
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn ceim-bridge");
    std::thread::sleep(Duration::from_millis(2500));
    sim.kill().expect("SIGKILL labsim");
    let _ = sim.wait();
    std::thread::sleep(Duration::from_secs(2));
    let mut sim = labsim(port);
    let out = bridge.wait_with_output().expect("bridge");
    let _ = sim.kill();
    let _ = sim.wait();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("link lost") && stderr.contains("link up (connect #2)"), "{stderr}");
    let events = rows(&dir.join("events.csv"));
    let t_up2: f64 = events.iter().find(|r| r[1].contains("connect #2")).expect("second connect")[0].parse().expect("t");
    let commands = rows(&dir.join("commands.csv"));
    let poses = rows(&dir.join("poses.csv"));
    let t = |r: &Vec<String>| r[0].parse::<f64>().expect("t_s");
    // Before the outage the cars drove.
    assert!(commands.iter().any(|r| t(r) < t_up2 - 2.0 && r[4] == "track" && r[2].parse::<f64>().unwrap() > 0.1), "no car drove before the kill");
    // After the reconnect: the first pose of each car on the new connection, and the first
    // motion command of any car.
    let first_pose = |car: &str| poses.iter().find(|r| t(r) >= t_up2 && r[1] == car).unwrap_or_else(|| panic!("{car}: no pose after the reconnect")).clone();
    let fresh: Vec<_> = ["east_0", "north_0"].iter().map(|c| first_pose(c)).collect();
    let all_fresh = fresh.iter().map(t).fold(0.0, f64::max);
    let go = commands.iter().find(|r| t(r) >= t_up2 && r[2].parse::<f64>().unwrap() > 0.0).expect("motion after the reconnect");
    // Until every car has a fresh pose, every command is a stop (not even a tracking command
    // at speed 0: there is no plan).
    let stops: Vec<_> = commands.iter().filter(|r| t(r) >= t_up2 && t(r) <= all_fresh).collect();
    assert!(stops.len() >= 2 && stops.iter().all(|r| r[4] == "stop"), "{stops:?}");
    assert!(stops.iter().take(2).all(|r| r[5] == "connect"), "the connect stops come first: {stops:?}");
    assert!(t(go) > all_fresh, "motion at {:.3} s before every car had a fresh pose ({all_fresh:.3} s): {go:?}", t(go));
    // The fresh poses are the restarted lab's start poses, not the last poses before the kill.
    let last_before = poses.iter().rev().find(|r| t(r) < t_up2 && r[1] == "east_0").expect("east_0 before").clone();
    let (x_old, x_new): (f64, f64) = (last_before[2].parse().unwrap(), fresh[0][2].parse().unwrap());
    eprintln!("east_0: last pose before the kill x = {x_old:.3} m, first after the restart x = {x_new:.3} m; first motion command {:.0} ms after every car had a fresh pose", (t(go) - all_fresh) * 1e3);
    assert!((x_old - x_new).abs() > 0.2, "the restart did not move the car: {x_old} vs {x_new}");
    let _ = std::fs::remove_dir_all(&dir);
}
