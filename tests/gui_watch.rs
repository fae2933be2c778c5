//! `ceim run --gui` under a virtual X display: sumo-gui starts playing by itself, in real time by
//! default (`--delay 0`: as fast as it can), zoomed by the generated view settings, with the
//! vehicles in the figures' colours, and closes at the end (the run returns).
//!
//! Needs `xvfb-run` (Debian: `apt-get install xvfb`), so it is ignored by default; run it with
//! `cargo test --release --test gui_watch -- --ignored`.

mod closed_loop_support;

use closed_loop_support::{root, tmp_dir};
use std::process::Command;
use std::time::{Duration, Instant};

fn watch(out: &std::path::Path, extra: &[&str]) -> (Duration, serde_json::Value) {
    let t0 = Instant::now();
    let o = Command::new("timeout")
        .arg("120")
        .args(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"])
        .arg(env!("CARGO_BIN_EXE_ceim"))
        .current_dir(root())
        .args(["run", "scenarios/paper/two-vehicle.toml", "--gui", "--no-plots", "--out", out.to_str().unwrap()])
        .args(extra)
        .output()
        .expect("xvfb-run (apt-get install xvfb)");
    let wall = t0.elapsed();
    assert!(o.status.success(), "the run must end by itself (sumo-gui --start --quit-on-end): {}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "ok", "{s}");
    (wall, s)
}

#[test]
#[ignore = "needs xvfb-run"]
fn gui_plays_in_real_time_zoomed_coloured_and_closes() {
    let d = tmp_dir("gui");
    let (wall, s) = watch(&d.join("real"), &[]);
    let sim = s["sim_time_s"].as_f64().unwrap();
    assert!(wall.as_secs_f64() >= 0.9 * sim, "real time by default: {wall:?} for {sim} s simulated");
    let view = std::fs::read_to_string(d.join("real/sumo/view.xml")).unwrap();
    assert!(view.contains("<viewport zoom=") && view.contains("<delay value=\"1000\"/>"), "{view}");
    let routes = std::fs::read_to_string(d.join("real/sumo/routes.rou.xml")).unwrap();
    // The first two vehicles of the scenario: the figures' first two colours (#1f77b4, #d62728).
    assert!(routes.contains("id=\"east_0\"") && routes.contains("color=\"31,119,180\"") && routes.contains("color=\"214,39,40\""), "{routes}");
    let (fast, _) = watch(&d.join("fast"), &["--delay", "0"]);
    assert!(fast < wall, "--delay 0 ({fast:?}) must be faster than real time ({wall:?})");
}
