//! The planner baselines are safe by their own plans (issue 16), on the real SUMO with the
//! controller's guard and deadlock breaker off: no SUMO collision, no body overlap, every run `ok`
//! (every vehicle arrived, no timeout); `fcfs` — whose plans carry their motion and reserved body
//! cells — never leaves its reserved cells (`occupancy_violations`, checked by `sumo::cosim` every
//! SUMO step). Scenarios of `scenarios/` and beyond it (`tests/fixtures/scenarios/baselines-*`).
//!
//! Regressions: `fcfs` reserved grid points with padding and collided in every flow (e.g. flow-600
//! seed 2: 2 collisions); `fcfs` bodies stood in unreserved cells (a motion at rest read as leaving,
//! turning vehicles held to the internal lane's speed by SUMO, plans braking at full deceleration:
//! flow-900 seed 4 had 15 occupancy violations); `fcfs` granted reservations to vehicles in the
//! grid but not yet in the control zone, which the controller does not drive by their plans until
//! the next cycle (flow-1200 seed 1: 104 samples outside the reserved cells, flow-900 seed 2: 52); `mpc` collided in paper four-vehicle-2 and -3 with
//! every seed (each vehicle predicted the other and both went) and timed out on the flows; `mpc`'s
//! conflict zones of two lengths starved the heavy flows (flow-1200 seed 1: mean delay 82 s).

#[path = "closed_loop_support/mod.rs"]
mod closed_loop_support;

use ceim::report::output::{RunStatus, Summary};
use ceim::sumo::run::{run, RunOptions};
use closed_loop_support::{root, tmp_dir};

fn run_unguarded(scenario: &str, method: &str, seed: u64) -> Summary {
    let out = tmp_dir(&format!("guard-off-{method}-{}-{seed}", scenario.replace('/', "-")));
    let opts = RunOptions { scenario: root().join(scenario), method: method.parse().expect("method"), seed: Some(seed), out: out.clone(), gui: false, gui_delay_ms: None, interrupt: None, guard: Some(false) };
    let s = run(&opts).unwrap_or_else(|e| panic!("{scenario} {method} seed {seed}: {e}"));
    let _ = std::fs::remove_dir_all(&out);
    s
}

fn check(scenario: &str, method: &str, seed: u64) -> Summary {
    let s = run_unguarded(scenario, method, seed);
    let what = format!("{scenario} {method} seed {seed}");
    assert_eq!(s.status, RunStatus::Ok, "{what}: {:?}", s.message);
    assert!(!s.guard, "{what}: the guard must be off");
    assert_eq!(s.collisions, 0, "{what}: SUMO collisions {:?}", s.collision_events);
    assert_eq!(s.overlaps, 0, "{what}: body overlaps {:?}", s.overlap_events);
    assert!(s.vehicles.iter().all(|v| v.arrived), "{what}: not every vehicle arrived");
    if method == "fcfs" {
        assert!(s.occupancy_checks > 100, "{what}: {} occupancy checks", s.occupancy_checks);
        assert_eq!(s.occupancy_violations, 0, "{what}: bodies outside their reserved cells");
    }
    s
}

const LAB: &[&str] = &[
    "scenarios/paper/four-vehicle-2.toml",
    "scenarios/paper/four-vehicle-3.toml",
    "scenarios/paper/four-vehicle-4.toml",
    "tests/fixtures/scenarios/baselines-four-left-offsets.toml",
    "tests/fixtures/scenarios/baselines-mixed-turns.toml",
];

#[test]
fn fcfs_lab_and_road_cases_stay_inside_their_reserved_cells() {
    for sc in LAB.iter().chain(&["scenarios/road/four-vehicle-3.toml"]) {
        for seed in [1, 3] {
            let _ = check(sc, "fcfs", seed);
        }
    }
}

#[test]
fn fcfs_flows_are_safe_and_inside_their_reserved_cells() {
    for (sc, seed) in [("scenarios/road/flow-600.toml", 2), ("scenarios/road/flow-900.toml", 4), ("scenarios/road/flow-900.toml", 2), ("scenarios/road/flow-1200.toml", 1), ("scenarios/road/burst-32.toml", 1), ("tests/fixtures/scenarios/baselines-left50-flow.toml", 1)] {
        let _ = check(sc, "fcfs", seed);
    }
}

#[test]
fn mpc_lab_and_road_cases_are_safe_by_their_own_plans() {
    for sc in LAB.iter().chain(&["scenarios/road/four-vehicle-3.toml"]) {
        for seed in [1, 3] {
            let _ = check(sc, "mpc", seed);
        }
    }
}

#[test]
fn mpc_flows_are_safe_and_live_by_their_own_plans() {
    for (sc, seed) in [("scenarios/road/flow-600.toml", 3), ("tests/fixtures/scenarios/baselines-left50-flow.toml", 2)] {
        let _ = check(sc, "mpc", seed);
    }
}

#[test]
fn mpc_serves_the_heaviest_flow_safely() {
    // Regression: conflict zones of 2 lengths (10 m at road scale) held every crossing foe for 4-5 s
    // and the junction served fewer vehicles than arrived: flow-1200 seed 1 had a mean delay of 82 s
    // (33 vehicles in the zone); with the contact distance and a 10 % margin it was 6.5-9.9 s over
    // seeds 1-5.
    let s = check("scenarios/road/flow-1200.toml", "mpc", 1);
    let d = s.flow.as_ref().and_then(|f| f.delay_mean_s).expect("flow metrics with a mean delay");
    assert!(d < 20.0, "mean delay {d} s at 1200 veh/h");
}
