//! The paper scenarios (two vehicles, four four-vehicle cases) at lab and road scale, each run
//! through a real SUMO: every vehicle arrives, SUMO reports no collision, no two vehicle bodies
//! ever overlap (the geometric check of `ceim::report::metrics`), and the summary's
//! `d_min_m` equals the value recomputed from SUMO's own fcd output.

mod closed_loop_support;

use ceim::config::Scenario;
use ceim::core::units::Meters;
use ceim::report::metrics::{d_min_from_fcd, parse_fcd, parse_tripinfo};
use ceim::report::output::RunStatus;
use closed_loop_support::{root, run_scenario, tmp_dir};
use std::collections::HashMap;

fn check(scenario: &str) {
    let out = tmp_dir(&scenario.replace('/', "-"));
    let s = run_scenario(scenario, &out, None);
    assert_eq!(s.status, RunStatus::Ok, "{scenario}: {:?}", s.message);
    assert_eq!(s.collisions, 0, "{scenario}: SUMO collisions {:?}", s.collision_events);
    // SUMO checks only foe lanes; the geometric body check covers the rest.
    assert_eq!(s.overlaps, 0, "{scenario}: body overlaps {:?}", s.overlap_events);
    assert!(s.vehicles.iter().all(|v| v.arrived), "{scenario}: {:?}", s.vehicles);
    let sc = Scenario::load(&root().join(scenario)).unwrap();
    // Every vehicle appears in SUMO's tripinfo (arrived by SUMO's own account).
    let trips = parse_tripinfo(&out.join("sumo/tripinfo.xml")).unwrap();
    assert_eq!(trips.len(), sc.vehicles.len(), "{scenario}: tripinfo");
    // d_min from SUMO's fcd (front bumper → centre) equals the loop's (from TraCI states).
    let fcd = parse_fcd(&out.join("sumo/fcd.xml")).unwrap();
    let info: HashMap<String, (ceim::core::settings::Approach, Meters)> =
        sc.vehicles.iter().map(|v| (v.id.clone(), (v.approach, sc.limits(v).length_m))).collect();
    let from_fcd = d_min_from_fcd(&fcd, &info).expect("vehicles of different approaches met");
    let d = s.d_min_m.expect("summary has d_min");
    assert!((d - from_fcd.d_m).abs() < 1e-4, "{scenario}: d_min {d} vs fcd {}", from_fcd.d_m);
    let at = s.d_min_at.as_ref().unwrap();
    assert!((at.time_s - from_fcd.time_s).abs() < 1e-6 || (d - from_fcd.d_m).abs() < 1e-9, "{scenario}: {at:?} vs {from_fcd:?}");
    // t_total: every vehicle left the zone, the last one at t_total.
    let t = s.t_total_s.expect("t_total");
    assert!(s.vehicles.iter().all(|v| v.zone_exit_s.is_some_and(|x| x <= t + 1e-9)));
    assert!(t <= sc.sumo.max_sim_time_s.0);
}

#[test]
fn lab_two_vehicle() { check("scenarios/paper/two-vehicle.toml") }
#[test]
fn lab_four_vehicle_1() { check("scenarios/paper/four-vehicle-1.toml") }
#[test]
fn lab_four_vehicle_2() { check("scenarios/paper/four-vehicle-2.toml") }
#[test]
fn lab_four_vehicle_3() { check("scenarios/paper/four-vehicle-3.toml") }
#[test]
fn lab_four_vehicle_4() { check("scenarios/paper/four-vehicle-4.toml") }
#[test]
fn road_two_vehicle() { check("scenarios/road/two-vehicle.toml") }
#[test]
fn road_four_vehicle_1() { check("scenarios/road/four-vehicle-1.toml") }
#[test]
fn road_four_vehicle_2() { check("scenarios/road/four-vehicle-2.toml") }
#[test]
fn road_four_vehicle_3() { check("scenarios/road/four-vehicle-3.toml") }
#[test]
fn road_four_vehicle_4() { check("scenarios/road/four-vehicle-4.toml") }
