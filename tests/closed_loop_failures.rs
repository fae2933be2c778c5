//! Failures of `ceim run`: a malformed scenario gives a one-line error naming the file and the
//! field and no result folder; SUMO killed mid-run gives a clear error, a
//! non-zero exit and a summary with `status = sumo_died` that keeps the rows logged so far.

mod closed_loop_support;

use closed_loop_support::{root, tmp_dir};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn ceim() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ceim"));
    c.current_dir(root());
    c
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written")).unwrap()
}

#[test]
fn malformed_scenario_is_one_line_naming_file_and_field() {
    let dir = tmp_dir("malformed");
    let text = std::fs::read_to_string(root().join("scenarios/paper/two-vehicle.toml")).unwrap();
    let text = text.replace("step_s = 0.3", "step_s = \"fast\"").replace("../../sumo-nets", &root().join("sumo-nets").display().to_string());
    assert!(text.contains("\"fast\""));
    let f = dir.join("broken.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    let o = ceim().arg("run").arg(&f).arg("--out").arg(&out).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.contains("broken.toml") && err.contains("planner.step_s"), "{err}");
    // Refused before the run: no result folder with a bogus summary.
    assert!(!out.exists(), "a scenario that does not load must not create {}", out.display());
}

/// Pids of the direct children of `pid` (from /proc).
fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else { continue };
        // pid (comm) state ppid ...
        let Some(rest) = stat.rsplit_once(')').map(|r| r.1) else { continue };
        if rest.split_whitespace().nth(1).and_then(|x| x.parse::<u32>().ok()) == Some(pid) {
            out.push(p);
        }
    }
    out
}

#[test]
fn sumo_killed_mid_run_is_reported() {
    let dir = tmp_dir("killed");
    // A long run: a third vehicle departs late, so SUMO is alive for a while.
    let mut text = std::fs::read_to_string(root().join("scenarios/paper/two-vehicle.toml")).unwrap();
    text = text.replace("../../sumo-nets", &root().join("sumo-nets").display().to_string());
    text = text.replace("[sumo]", "[sumo]\nmax_sim_time_s = 600.0");
    text.push_str("\n[[vehicles]]\nid = \"late\"\napproach = \"north\"\nturn = \"straight\"\nstart_offset_m = 2.0\ndepart_s = 500.0\ndepart_speed_mps = 0.5\n");
    let f = dir.join("long.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    let mut child = ceim()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .arg("--no-plots")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    // Wait until the loop is running (rows logged), then kill SUMO hard.
    let sumo = loop {
        assert!(t0.elapsed() < Duration::from_secs(30), "run did not start");
        let rows = std::fs::read_to_string(out.join("vehicles.csv")).map(|s| s.lines().count()).unwrap_or(0);
        if rows > 50 {
            if let Some(&p) = children(child.id()).first() {
                break p;
            }
        }
        assert!(child.try_wait().unwrap().is_none(), "ceim exited before SUMO could be killed");
        std::thread::sleep(Duration::from_millis(2));
    };
    let killed = Command::new("kill").arg("-9").arg(sumo.to_string()).status().unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success(), "ceim must fail when SUMO dies");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("SUMO"), "unclear error: {err}");
    let s = summary(&out);
    assert_eq!(s["status"], "sumo_died", "{s}");
    assert!(s["message"].as_str().unwrap().contains("SUMO"));
    // What was logged before the failure is kept.
    let rows = std::fs::read_to_string(out.join("vehicles.csv")).unwrap().lines().count();
    assert!(rows > 50, "{rows} rows kept");
}
