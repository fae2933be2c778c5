//! A fixed-seed run's summary matches the stored golden file `tests/golden/two-vehicle.summary.json`
//! (regenerate with `CEIM_UPDATE_GOLDEN=1 cargo test --release --test closed_loop_golden`).
//! Simulation results must match to 1e-6; wall-clock fields (stage timings, planning frequency,
//! step overheads, wall, launch and planning time, real-time factor) only need to be positive and finite.

mod closed_loop_support;

use closed_loop_support::{root, run_scenario, tmp_dir};
use serde_json::Value;

use ceim::report::output::WALL_CLOCK_FIELDS as WALL_CLOCK;

fn close(path: &str, a: &Value, b: &Value, diffs: &mut Vec<String>) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() > 1e-6 * (1.0 + y.abs()) {
                diffs.push(format!("{path}: {x} vs golden {y}"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            for k in x.keys().chain(y.keys()) {
                close(&format!("{path}.{k}"), x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null), diffs);
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                close(&format!("{path}[{i}]"), p, q, diffs);
            }
        }
        _ if a == b => {}
        _ => diffs.push(format!("{path}: {a} vs golden {b}")),
    }
}

fn positive_numbers(v: &Value) -> bool {
    match v {
        Value::Number(n) => n.as_f64().is_some_and(|x| x.is_finite() && x >= 0.0),
        Value::Object(o) => o.values().all(positive_numbers),
        _ => false,
    }
}

#[test]
fn two_vehicle_summary_matches_golden() {
    let out = tmp_dir("golden");
    let s = run_scenario("scenarios/paper/two-vehicle.toml", &out, Some(7));
    let mut got = serde_json::to_value(&s).unwrap();
    let obj = got.as_object_mut().unwrap();
    for k in WALL_CLOCK {
        let v = obj.remove(*k).unwrap_or_else(|| panic!("summary lacks {k}"));
        assert!(positive_numbers(&v), "{k}: {v}");
    }
    // The scenario path depends on the checkout.
    obj.insert("scenario_file".into(), Value::String("scenarios/paper/two-vehicle.toml".into()));
    let golden = root().join("tests/golden/two-vehicle.summary.json");
    if std::env::var_os("CEIM_UPDATE_GOLDEN").is_some() {
        std::fs::write(&golden, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
        return;
    }
    let want: Value = serde_json::from_str(&std::fs::read_to_string(&golden).expect("golden file (CEIM_UPDATE_GOLDEN=1 to create)")).unwrap();
    let mut diffs = Vec::new();
    close("summary", &got, &want, &mut diffs);
    assert!(diffs.is_empty(), "summary differs from {}:\n{}", golden.display(), diffs.join("\n"));
    // Same seed twice: identical results (determinism).
    let again = run_scenario("scenarios/paper/two-vehicle.toml", &tmp_dir("golden-again"), Some(7));
    assert_eq!((again.t_total_s, again.d_min_m, again.planning_cycles), (s.t_total_s, s.d_min_m, s.planning_cycles));
}
