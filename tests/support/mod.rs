//! What the integration tests share: the repository root and temporary folders named after the
//! test and the process (parallel test binaries do not collide). Each test file includes it
//! with `mod support;` and uses what it needs.
#![allow(dead_code)]

use std::path::PathBuf;

/// The repository root.
pub fn root() -> PathBuf { PathBuf::from(env!("CARGO_MANIFEST_DIR")) }

/// A temporary folder for one test, removed if it exists (not created).
pub fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ceim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A fresh, empty temporary folder for one test (created).
pub fn fresh_dir(name: &str) -> PathBuf {
    let d = tmp_dir(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A recorded-like TraCI step sequence without SUMO (for the controller's test and bench): every
/// scenario vehicle drives its SUMO route at a constant 0.5 m/s whatever it is told, its centre
/// starting `before_box(v)` m before its box entry; `n` steps of the scenario's step length.
pub fn replayed_steps(
    scenario: &ceim::config::Scenario,
    net: &ceim::sumo::net::Network,
    n: usize,
    before_box: impl Fn(&ceim::config::VehicleSpec) -> f64,
) -> Vec<ceim::traci::StepResult> {
    use ceim::core::units::Meters;
    use ceim::traci::{Position, StepResult, VehicleId, VehicleState};
    let dt = scenario.sumo.step_length_s.0;
    (0..n)
        .map(|k| {
            let t = dt * (k + 1) as f64;
            let mut res = StepResult { time: t, min_expected: scenario.vehicles.len() as i32, ..Default::default() };
            for v in &scenario.vehicles {
                let (from, to) = ceim::sumo::inputs::route_edges(v);
                let lp = net.lane_path(&from, v.lane, &to).unwrap();
                let len = scenario.limits(v).length_m.0;
                let start = lp.junction_entry().0 - before_box(v);
                let front = (start + 0.5 * len + 0.5 * (t - dt)).min(lp.length().0);
                let (p, heading) = ceim::sumo::net::point_at(&lp.polyline, Meters(front));
                let lane = lp.lane_start.iter().rposition(|s| s.0 <= front).unwrap_or(0);
                let mut s = VehicleState::new(VehicleId::new(&v.id));
                s.position = Some(Position { x: p.x.0, y: p.y.0 });
                s.speed = Some(0.5);
                s.angle = Some(std::f64::consts::FRAC_PI_2 - heading);
                s.lane_id = Some(std::sync::Arc::from(lp.lanes[lane].as_str()));
                s.lane_position = Some(front - lp.lane_start[lane].0);
                s.acceleration = Some(0.0);
                res.vehicles.push(s);
            }
            res
        })
        .collect()
}
