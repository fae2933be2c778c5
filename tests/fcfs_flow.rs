//! The FCFS reservation baseline stays live under dense traffic through a real SUMO (issue 9).
//! Before reservations were held until the box was cleared and waiting vehicles stopped short of
//! the box without reserving any of its cells, FCFS froze at 600–1200 veh/h (four vehicles at
//! the four box edges, each one's hold padding the box cell in front of it: every crossing met
//! another's hold) and on the 32-vehicle burst; the runs ended `timeout` with tens of vehicles
//! standing. Here FCFS must finish on its own: status `ok`, no collision or overlap, every vehicle
//! out, and the controller's deadlock breaker never needed.
//!
//! Wall time: ≈ 5 s each (FCFS cycles take well under a millisecond).

mod closed_loop_support;

use ceim::config::Scenario;
use ceim::report::output::{RunStatus, Summary};
use closed_loop_support::{root, run_scenario_with, tmp_dir};

fn check_live(scenario: &str, s: &Summary) {
    assert_eq!(s.status, RunStatus::Ok, "{:?}", s.message);
    assert_eq!(s.collisions, 0, "SUMO collisions {:?}", s.collision_events);
    assert_eq!(s.overlaps, 0, "body overlaps {:?}", s.overlap_events);
    assert!(s.vehicles.iter().all(|v| v.arrived && v.zone_exit_s.is_some()), "not all left the zone");
    // Live by itself: the controller never had to release a vehicle of a standstill.
    assert_eq!(s.deadlock_breaks, 0, "{scenario}: deadlock breaker released {} vehicles", s.deadlock_breaks);
}

#[test]
fn fcfs_burst_32_clears_without_the_deadlock_breaker() {
    let scenario = "scenarios/road/burst-32.toml";
    let out = tmp_dir("fcfs-burst-32");
    let s = run_scenario_with(scenario, &out, None, "fcfs");
    check_live(scenario, &s);
    assert_eq!(s.vehicles.len(), 32);
    let sc = Scenario::load(&root().join(scenario)).unwrap();
    // Before: 28 of 32 still there at the 400 s limit.
    assert!(s.sim_time_s < 0.5 * sc.sumo.max_sim_time_s.0, "took {} s", s.sim_time_s);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn fcfs_flow_900_is_live() {
    let scenario = "scenarios/road/flow-900.toml";
    let out = tmp_dir("fcfs-flow-900");
    let s = run_scenario_with(scenario, &out, None, "fcfs");
    check_live(scenario, &s);
    let sc = Scenario::load(&root().join(scenario)).unwrap();
    let flow = sc.flow.clone().unwrap();
    // The queue is gone soon after the arrivals end (not at the time limit).
    assert!(s.sim_time_s < flow.duration_s.0 + 0.25 * (sc.sumo.max_sim_time_s.0 - flow.duration_s.0), "took {} s", s.sim_time_s);
    let m = s.flow.as_ref().expect("flow metrics in the summary");
    assert_eq!(m.measured, m.measured_arrived);
    // Throughput in the window is the demand give or take the Poisson noise.
    assert!(m.throughput_veh_h > 0.6 * 900.0 && m.throughput_veh_h < 1.4 * 900.0, "{m:?}");
    let _ = std::fs::remove_dir_all(&out);
}
