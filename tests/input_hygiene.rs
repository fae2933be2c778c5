//! Input hygiene of the `ceim` CLI (issue "a newcomer's first hour"): each bad input is one clear
//! line naming the field, before any result folder is made; SIGTERM ends a run like Ctrl-C.

mod closed_loop_support;

use closed_loop_support::{root, tmp_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn ceim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ceim")).current_dir(root()).args(args).output().unwrap()
}

/// The two-vehicle scenario with absolute net paths, edited by `f`, written into `dir`.
fn scenario(dir: &Path, name: &str, f: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/paper/two-vehicle.toml")).unwrap();
    let text = f(text.replace("../../sumo-nets", &root().join("sumo-nets").display().to_string()));
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `ceim run FILE --out DIR` fails with one stderr line containing every needle, and creates no DIR.
fn run_refused(file: &Path, needles: &[&str]) -> String {
    let out = file.with_extension("out");
    let o = ceim(&["run", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err:?}");
    }
    assert!(!out.exists(), "a refused run must not create {}", out.display());
    err
}

#[test]
fn non_finite_numbers_name_the_field() {
    let d = tmp_dir("hyg-inf");
    let f = scenario(&d, "inf.toml", |t| t.replace("[sumo]", "[sumo]\nmax_sim_time_s = inf"));
    run_refused(&f, &["inf.toml", "sumo.max_sim_time_s", "finite"]);
    let f = scenario(&d, "nan.toml", |t| t.replacen("start_offset_m = 0.45", "start_offset_m = 0.45\nalpha = nan", 1));
    let err = run_refused(&f, &["vehicles[0].alpha", "finite"]);
    assert!(!err.contains("panicked"));
}

#[test]
fn a_cell_larger_than_the_junction_box_is_refused() {
    let d = tmp_dir("hyg-cell");
    let f = scenario(&d, "cell.toml", |t| t.replace("cell_size_m = 0.3", "cell_size_m = 1e30"));
    run_refused(&f, &["planner.cell_size_m", "junction box"]);
}

#[test]
fn errors_are_printed_once() {
    let d = tmp_dir("hyg-once");
    let f = scenario(&d, "eps.toml", |t| format!("{t}\n").replace("[planner]", "[planner]\nepsilon = 0.5"));
    let err = run_refused(&f, &["planner.epsilon: must be in (0, 0.01)"]);
    assert_eq!(err.matches("must be in").count(), 1, "{err}");
    let o = ceim(&["plan", "/nonexistent/s.toml"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

#[test]
fn an_empty_scenario_file_says_so() {
    let d = tmp_dir("hyg-empty");
    let f = d.join("empty.toml");
    std::fs::write(&f, "# nothing yet\n").unwrap();
    run_refused(&f, &["empty.toml", "the file is empty"]);
    let o = ceim(&["plan", f.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("the file is empty"));
}

#[test]
fn a_missing_net_names_the_field() {
    let d = tmp_dir("hyg-net");
    let f = scenario(&d, "nonet.toml", |t| t.lines().filter(|l| !l.starts_with("net =")).collect::<Vec<_>>().join("\n"));
    let out = d.join("out");
    let o = ceim(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-plots"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("sumo.net is not set"), "{err}");
}

#[test]
fn a_start_offset_with_the_bumper_in_the_box_is_refused() {
    let d = tmp_dir("hyg-offset");
    // Cars are 0.3 m long: the front bumper is 0.15 m ahead of the centre.
    let f = scenario(&d, "offset.toml", |t| t.replacen("start_offset_m = 0.45", "start_offset_m = 0.1", 1));
    run_refused(&f, &["vehicles[0].start_offset_m", "front bumper"]);
    let o = ceim(&["plan", f.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("front bumper"));
}

#[test]
fn an_unknown_method_is_claps_error_and_no_folder() {
    let out = tmp_dir("hyg-method").join("out");
    let o = ceim(&["run", "scenarios/paper/two-vehicle.toml", "--method", "nosuch", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty(), "no summary line: {}", String::from_utf8_lossy(&o.stdout));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("invalid value 'nosuch'") && err.contains("sumo-tls-actuated"), "{err}");
    assert!(!out.exists());
    let help = String::from_utf8_lossy(&ceim(&["run", "--help"]).stdout).to_string();
    for m in ceim::sumo::method::MethodId::ALL {
        assert!(help.contains(m.name()), "--help lacks {m}");
    }
}

#[test]
fn solve_ce_refuses_instances_above_its_limit() {
    let n = 200_001;
    let p = 1.0 / n as f64;
    let inst = serde_json::json!({
        "format": "ce-instance/1", "epsilon": 1e-9, "d_tor": 2,
        "vehicles": [{"id": "a", "p0": vec![p; n], "s": vec![1.0; n]}],
        "risk_points": []
    });
    let f = tmp_dir("hyg-ce").join("big.json");
    std::fs::write(&f, inst.to_string()).unwrap();
    let t0 = Instant::now();
    let o = ceim(&["solve-ce", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("200001 trajectories") && err.contains("limit of 200000"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(20));
}

#[test]
fn sumo_info_finds_sumo() {
    let o = ceim(&["sumo-info"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("Version 1.28") || text.contains("sumo 1.28"), "{text}");
    let bin = text.lines().find_map(|l| l.strip_prefix("sumo:")).unwrap().trim();
    assert!(Path::new(bin).is_file(), "{bin}");
}

#[test]
fn sigterm_ends_a_run_like_ctrl_c() {
    let d = tmp_dir("hyg-term");
    // A late vehicle keeps SUMO busy long enough to be signalled mid-run.
    let f = scenario(&d, "long.toml", |mut t| {
        t = t.replace("[sumo]", "[sumo]\nmax_sim_time_s = 600.0");
        t.push_str("\n[[vehicles]]\nid = \"late\"\napproach = \"north\"\nturn = \"straight\"\nstart_offset_m = 2.0\ndepart_s = 500.0\ndepart_speed_mps = 0.5\n");
        t
    });
    let out = d.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ceim"))
        .current_dir(root())
        .args(["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-plots"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(60), "run did not start");
        let rows = std::fs::read_to_string(out.join("vehicles.csv")).map(|s| s.lines().count()).unwrap_or(0);
        if rows > 50 {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "ceim exited early");
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: signalling our own child by its pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "interrupted", "{s}");
    let line = String::from_utf8_lossy(&o.stdout);
    assert!(line.contains("status interrupted"), "printed as in summary.json: {line}");
}
