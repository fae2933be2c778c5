//! Bad-input and round-trip tests of `ceim solve-ce`.

use ceim::core::ce::gen::{generate, GenParams, Regime};
use std::io::Write;
use std::process::{Command, Stdio};

fn run_stdin(input: &str) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ceim"))
        .args(["solve-ce", "-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

fn base() -> serde_json::Value {
    serde_json::to_value(generate(&GenParams { vehicles: 3, trajectories: 5, regime: Regime::Cells, seed: 3 })).unwrap()
}

fn expect_bad(v: &serde_json::Value, needle: &str) {
    let (code, out, err) = run_stdin(&v.to_string());
    assert_eq!(code, 2, "stderr: {err}");
    assert!(out.is_empty());
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{needle:?} not in {err:?}");
    assert!(!err.contains("panicked"));
}

#[test]
fn solves_a_valid_instance() {
    let (code, out, err) = run_stdin(&base().to_string());
    assert_eq!(code, 0, "{err}");
    let sol: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(sol["format"], "ce-solution/1");
    assert!(sol["objective"].as_f64().unwrap() <= sol["objective_at_p0"].as_f64().unwrap());
    assert!(sol["solve_seconds"].as_f64().unwrap() > 0.0);
}

#[test]
fn rejects_bad_input() {
    let mut v = base();
    v["vehicles"][1]["p0"][0] = serde_json::json!(0.5);
    expect_bad(&v, "vehicles[1].p0: sums to");

    let mut v = base();
    v["risk_points"][0]["members"][1]["vehicle"] = serde_json::json!(7);
    expect_bad(&v, "risk_points[0].members[1].vehicle: 7 out of range");

    let mut v = base();
    v["risk_points"][0]["members"][0]["trajectories"] = serde_json::json!([9]);
    expect_bad(&v, "risk_points[0].members[0].trajectories[0]: 9 out of range");

    let mut v = base();
    v["vehicles"][0]["s"] = serde_json::json!([1.0]);
    expect_bad(&v, "vehicles[0].s: length 1");

    let mut v = base();
    let m0 = v["risk_points"][0]["members"][0].clone();
    v["risk_points"][0]["members"] = serde_json::json!([m0]);
    expect_bad(&v, "risk_points[0].members: 1 member(s)");

    let mut v = base();
    v["format"] = serde_json::json!("ce-instance/2");
    expect_bad(&v, "format");

    let mut v = base();
    v["vehicles"][2]["colour"] = serde_json::json!("red");
    expect_bad(&v, "unknown field `colour`");

    let mut v = base();
    v["epsilon"] = serde_json::json!(-1.0);
    expect_bad(&v, "epsilon");

    let mut v = base();
    let k = v["vehicles"][0]["p0"].as_array().unwrap().len();
    let mut p0 = vec![serde_json::json!(0.0); k];
    p0[0] = serde_json::json!(1.0);
    v["vehicles"][0]["p0"] = serde_json::json!(p0);
    expect_bad(&v, "below epsilon");

    let (code, _, err) = run_stdin("{ not json");
    assert_eq!(code, 2);
    assert_eq!(err.trim_end().lines().count(), 1);

    let out = Command::new(env!("CARGO_BIN_EXE_ceim")).args(["solve-ce", "/nonexistent/ce.json"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/ce.json"));
}
