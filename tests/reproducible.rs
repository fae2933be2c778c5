//! A run depends only on (scenario, seed): the same scenario and seed in two processes give the
//! same plans and the same closed-loop outputs, wall-clock fields aside. Two processes differ in
//! everything a run must not depend on: each seeds its `HashMap`s at random, and the two run at
//! the same time so that they are scheduled (and timed) differently.

mod support;
use support::{root, tmp_dir};
use ceim::report::output::WALL_CLOCK_FIELDS;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

/// Runs `ceim` twice with the same arguments (plus `extra[k]` for run `k`) at the same time.
fn twice(args: &[&str], extra: [&[&str]; 2]) -> [Output; 2] {
    let spawn = |e: &[&str]| Command::new(env!("CARGO_BIN_EXE_ceim")).current_dir(root()).args(args).args(e).output();
    std::thread::scope(|s| {
        let a = s.spawn(|| spawn(extra[0]));
        let b = spawn(extra[1]).expect("ceim");
        let a = a.join().expect("thread").expect("ceim");
        for o in [&a, &b] {
            assert!(o.status.success(), "ceim {args:?} failed:\n{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        }
        [a, b]
    })
}

/// The first line where two texts differ, for the failure message.
fn first_difference(a: &str, b: &str) -> String {
    match a.lines().zip(b.lines()).enumerate().find(|(_, (x, y))| x != y) {
        Some((i, (x, y))) => format!("line {}:\n  {x}\n  {y}", i + 1),
        None => format!("{} vs {} lines", a.lines().count(), b.lines().count()),
    }
}

#[test]
fn one_planning_cycle_is_the_same_in_two_processes() {
    // Lab and road scale; burst-32 has 32 vehicles (many risk cells, paths, commits).
    for sc in ["scenarios/paper/four-vehicle-2.toml", "scenarios/road/four-vehicle-3.toml", "scenarios/road/burst-32.toml"] {
        let [a, b] = twice(&["plan", sc, "--json", "--seed", "4"], [&[], &[]]);
        let mut plans = [a, b].map(|o| serde_json::from_slice::<Value>(&o.stdout).expect("plan JSON"));
        for p in &mut plans {
            let timings = p["plan"].as_object_mut().and_then(|o| o.remove("timings"));
            assert!(timings.is_some(), "{sc}: the plan has no timings to set aside");
        }
        if plans[0] != plans[1] {
            let [x, y] = plans.map(|p| serde_json::to_string_pretty(&p).unwrap());
            panic!("{sc}: the plans of two processes differ at {}", first_difference(&x, &y));
        }
    }
}

fn read(dir: &Path, file: &str) -> String {
    std::fs::read_to_string(dir.join(file)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

/// `summary.json` without its wall-clock fields.
fn summary(dir: &Path) -> Value {
    let mut v: Value = serde_json::from_str(&read(dir, "summary.json")).unwrap();
    let o = v.as_object_mut().unwrap();
    for k in WALL_CLOCK_FIELDS {
        assert!(o.remove(*k).is_some(), "summary lacks {k}");
    }
    v
}

#[test]
fn closed_loop_outputs_are_the_same_in_two_processes() {
    let base = tmp_dir("reproducible");
    for method in ["ce", "fcfs", "ne", "mpc"] {
        let dirs = [base.join(format!("{method}-a")), base.join(format!("{method}-b"))];
        let (da, db) = (dirs[0].to_str().unwrap(), dirs[1].to_str().unwrap());
        twice(&["run", "scenarios/road/four-vehicle-3.toml", "--method", method, "--seed", "3", "--no-plots", "--out"], [&[da], &[db]]);
        let (sa, sb) = (summary(&dirs[0]), summary(&dirs[1]));
        assert_eq!(sa["status"], "ok", "{method}: {sa}");
        assert_eq!(sa, sb, "{method}: summary.json differs (wall-clock fields aside)");
        for f in ["vehicles.csv", "plans.csv", "method.json"] {
            let (a, b) = (read(&dirs[0], f), read(&dirs[1], f));
            assert!(a == b, "{method}: {f} differs at {}", first_difference(&a, &b));
        }
    }
    let _ = std::fs::remove_dir_all(&base);
}
