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
        assert!(!s.vehicles.is_empty() || s.flow.is_some(), "{}: no vehicles and no flow", f.display());
    }
}

/// Flow scenarios: the generated vehicles depend only on the seed, respect the minimum headway
/// per approach, and a flow error names the field.
#[test]
fn flow_scenarios_expand_deterministically() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/road");
    for d in [300.0, 600.0, 900.0, 1200.0] {
        let f = root.join(format!("flow-{d}.toml"));
        let s = Scenario::load(&f).unwrap_or_else(|e| panic!("{e}"));
        let flow = s.flow.clone().unwrap();
        assert!((flow.total_vehicles_per_hour() - d).abs() < 1e-9);
        let (mut a, mut b, mut c) = (s.clone(), s.clone(), s.clone());
        a.expand_flows(1).unwrap();
        b.expand_flows(1).unwrap();
        c.expand_flows(2).unwrap();
        assert_eq!(a.vehicles, b.vehicles);
        assert_ne!(a.vehicles, c.vehicles);
        // Expected count d/6 over 600 s; Poisson spread.
        let n = a.vehicles.len() as f64;
        assert!((n - d / 6.0).abs() < 5.0 * (d / 6.0).sqrt(), "{}: {n} vehicles", f.display());
        for app in ceim::core::settings::Approach::ALL {
            let t: Vec<f64> = a.vehicles.iter().filter(|v| v.approach == app).map(|v| v.depart_s.0).collect();
            assert!(t.windows(2).all(|w| w[1] - w[0] >= flow.min_headway_s.0 - 1e-3), "{app:?}: {t:?}");
            assert!(t.iter().all(|&x| x < flow.duration_s.0));
        }
        a.expand_flows(1).unwrap();
        assert_eq!(a.vehicles, b.vehicles, "a second expansion is a no-op");
    }
    let text = std::fs::read_to_string(root.join("flow-600.toml")).unwrap();
    let bad = text.replacen("vehicles_per_hour = 150", "vehicles_per_hour = -1", 1);
    let e = Scenario::parse(&bad).unwrap().validate().unwrap_err();
    assert_eq!(e.field, "flow.approaches[0].vehicles_per_hour");
    let e = Scenario::parse(&text.replacen("warmup_s = 60.0", "warmup_s = 600.0", 1)).unwrap().validate().unwrap_err();
    assert_eq!(e.field, "flow.warmup_s");
    assert!(Scenario::parse(&text.replacen("min_headway_s", "min_headway", 1)).unwrap_err().contains("min_headway"));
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
        ("major.toml", "name = 'x'\n[sumo]\nmajor_road = 'diagonal'\n", "sumo.major_road"),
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

#[test]
fn major_road_defaults_to_east_west() {
    use ceim::config::MajorRoad;
    assert_eq!(Scenario::parse("name = 'x'\n").unwrap().sumo.major_road, MajorRoad::EastWest);
    let s = Scenario::parse("name = 'x'\n[sumo]\nmajor_road = 'north-south'\n").unwrap();
    assert_eq!(s.sumo.major_road, MajorRoad::NorthSouth);
}
