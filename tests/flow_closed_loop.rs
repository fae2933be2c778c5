//! Continuous traffic through a real SUMO (issue 9): `scenarios/road/flow-600.toml`, 600 veh/h in
//! total for 10 simulated minutes of arrivals, with the CE manager. Zero SUMO collisions, no body
//! overlap, no teleport (SUMO's log), every vehicle that entered the network leaves it (no
//! deadlock: the run ends before `max_sim_time_s` with every generated vehicle in tripinfo), and
//! the flow metrics are consistent with the tripinfo file.
//!
//! Wall time: the planning cycle dominates; with main's CE and refinement (≈ 4 ms per cycle with
//! 5–15 vehicles in the zone, ≈ 620 cycles) the test takes ≈ 7 s; see docs/flows.md.

mod closed_loop_support;

use ceim::config::Scenario;
use ceim::report::metrics::parse_tripinfo;
use ceim::report::output::{RunStatus, Summary};
use std::path::Path;
use closed_loop_support::{root, run_scenario, tmp_dir};

/// The run ended `ok` (every vehicle left before the time limit) with zero SUMO collisions, no
/// body overlap and no teleport in SUMO's log.
fn assert_finished_safely(out: &Path, s: &Summary) {
    assert_eq!(s.status, RunStatus::Ok, "{:?}", s.message);
    assert_eq!(s.collisions, 0, "SUMO collisions {:?}", s.collision_events);
    assert_eq!(s.overlaps, 0, "body overlaps {:?}", s.overlap_events);
    let log = std::fs::read_to_string(out.join("sumo/sumo.log")).unwrap();
    assert!(!log.to_lowercase().contains("teleport"), "teleport in SUMO's log:\n{log}");
}

#[test]
fn flow_600_ten_minutes_no_collision_no_deadlock() {
    let scenario = "scenarios/road/flow-600.toml";
    let out = tmp_dir("flow-600");
    let s = run_scenario(scenario, &out, None);
    assert_finished_safely(&out, &s);

    let mut sc = Scenario::load(&root().join(scenario)).unwrap();
    let flow = sc.flow.clone().unwrap();
    assert!((flow.duration_s.0 - 600.0).abs() < 1e-9 && (flow.total_vehicles_per_hour() - 600.0).abs() < 1e-9);
    sc.expand_flows(sc.seed).unwrap();
    let generated = sc.vehicles.len();
    // Poisson arrivals at 600 veh/h over 10 min: 100 expected.
    assert!((70..=130).contains(&generated), "{generated} vehicles generated");
    // Every generated vehicle entered and left (tripinfo is written at arrival).
    let trips = parse_tripinfo(&out.join("sumo/tripinfo.xml")).unwrap();
    assert_eq!(trips.len(), generated, "vehicles in tripinfo");
    assert!(s.vehicles.iter().all(|v| v.arrived && v.zone_entry_s.is_some() && v.zone_exit_s.is_some()));
    assert!(s.sim_time_s < sc.sumo.max_sim_time_s.0);

    let m = s.flow.as_ref().expect("flow metrics in the summary");
    assert_eq!(m.generated, generated);
    assert_eq!(m.measured, m.measured_arrived);
    assert!(m.measured > 0 && m.measured < generated, "warm-up excluded: {m:?}");
    // Throughput in the window is the demand give or take the Poisson noise and the queue.
    assert!(m.throughput_veh_h > 300.0 && m.throughput_veh_h < 900.0, "{m:?}");
    let (mean, p95) = (m.delay_mean_s.unwrap(), m.delay_p95_s.unwrap());
    assert!(mean >= 0.0 && p95 >= mean, "{m:?}");
    assert!(m.max_in_zone >= 4, "{m:?}");
    // Plan = motion (`motion = "body"`): no refinement fallback, every driven vehicle's body inside
    // the cells the IM checked, no guard stop needed.
    assert_eq!(s.qp_fallbacks_controlled, 0);
    assert!(s.occupancy_checks > 1000 && s.occupancy_violations == 0, "{} of {}", s.occupancy_violations, s.occupancy_checks);
    assert_eq!(s.guard_interventions, 0);
    // Over-budget cycles (wall time > planning period) are counted, never fatal.
    assert!(s.cycles_over_budget <= s.planning_cycles);
}

/// Issue 9's scale test: 32 vehicles forced into the control zone at once
/// (`scenarios/road/burst-32.toml`: eight standing in a queue on every approach, the first at the
/// box). Zero SUMO collisions, no overlap, no teleport, and every vehicle leaves (no deadlock):
/// the run must end well before `max_sim_time_s`. Before the safety layer settled conflicts in
/// right-of-way order, 24 of the 32 stood still from t ≈ 50 s until the time limit.
#[test]
fn burst_32_at_once_no_collision_no_deadlock() {
    let scenario = "scenarios/road/burst-32.toml";
    let out = tmp_dir("burst-32");
    let s = run_scenario(scenario, &out, None);
    assert_finished_safely(&out, &s);
    assert_eq!(s.vehicles.len(), 32);
    assert!(s.vehicles.iter().all(|v| v.arrived && v.zone_exit_s.is_some()), "not all left the zone");
    let trips = parse_tripinfo(&out.join("sumo/tripinfo.xml")).unwrap();
    assert_eq!(trips.len(), 32, "vehicles in tripinfo");
    let sc = Scenario::load(&root().join(scenario)).unwrap();
    assert!(s.sim_time_s < 0.5 * sc.sumo.max_sim_time_s.0, "took {} s", s.sim_time_s);
    // All 32 were in the planner's first cycle at once.
    let mut rd = csv::Reader::from_path(out.join("plans.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (cyc, status) = (col("cycle"), col("status"));
    let first = rd.records().map(|r| r.unwrap()).filter(|r| &r[cyc] == "0" && &r[status] == "planned").count();
    assert_eq!(first, 32, "vehicles planned in cycle 0");
}
