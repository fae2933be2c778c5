//! Every scenario file in `scenarios/` (except `scenarios/lab/`, the bridge's lab configs, which
//! `tests/bridge_labsim.rs` loads) loads and validates, and a malformed one gives a one-line
//! error naming the file and the field.

use ceim::config::Scenario;
use std::path::{Path, PathBuf};

fn scenario_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut out = Vec::new();
    for dir in std::fs::read_dir(&root).unwrap() {
        let dir = dir.unwrap().path();
        if dir.is_dir() && !dir.ends_with("lab") {
            for f in std::fs::read_dir(&dir).unwrap() {
                let f = f.unwrap().path();
                if f.extension().is_some_and(|e| e == "toml") {
                    out.push(f);
                }
            }
        }
    }
    out.sort();
    out
}

#[test]
fn all_scenarios_load() {
    let files = scenario_files();
    assert!(files.len() >= 9, "{files:?}");
    for f in files {
        let s = Scenario::load(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.description.is_empty(), "{}: no description", f.display());
        assert!(!s.vehicles.is_empty());
    }
}

#[test]
fn four_vehicle_cases_are_distinct_and_turn() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    for scale in ["paper", "road"] {
        let mut seen = Vec::new();
        let mut turns = 0;
        for k in 1..=4 {
            let s = Scenario::load(&root.join(scale).join(format!("four-vehicle-{k}.toml"))).unwrap();
            assert_eq!(s.vehicles.len(), 4);
            turns += s.vehicles.iter().filter(|v| v.turn != ceim::core::settings::Turn::Straight).count();
            let state: Vec<String> = s
                .vehicles
                .iter()
                .map(|v| format!("{:?}{:?}{}{}", v.approach, v.turn, v.start_offset_m.0, v.depart_s.0))
                .collect();
            assert!(!seen.contains(&state), "{scale} case {k} repeats another");
            seen.push(state);
        }
        assert!(turns >= 4, "{scale}: too few turning vehicles");
    }
}

#[test]
fn malformed_scenario_names_file_and_field() {
    let dir = std::env::temp_dir().join(format!("ceim-bad-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("unknown.toml", "name = 'x'\n[planner]\nhorizon = 6\n", "horizon"),
        ("range.toml", "name = 'x'\n[planner]\ncell_size_m = -1.0\n", "planner.cell_size_m"),
        ("type.toml", "name = 'x'\n[geometry]\nlane_width_m = 'wide'\n", "lane_width_m"),
        (
            "vehicle.toml",
            "[[vehicles]]\nid = 'a'\napproach = 'north'\nturn = 'left'\nstart_offset_m = 1.0\nvtype = 'bus'\n",
            "vehicles[0].vtype",
        ),
    ];
    for (name, text, field) in cases {
        let f = dir.join(name);
        std::fs::write(&f, text).unwrap();
        let e = Scenario::load(&f).unwrap_err().to_string();
        assert!(!e.contains('\n'), "not one line: {e}");
        assert!(e.contains(name) && e.contains(field), "{e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
