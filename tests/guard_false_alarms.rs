//! The last-line guard does not stop vehicles that a correct plan keeps apart anyway, on the
//! real SUMO (two false alarms found on `scripts/robustness` road scenarios, fixed in
//! `src/supervise/guard.rs`): with the guard on, `ce` runs these scenarios with no guard stop,
//! no deadlock break and the same t_total as with the guard off, and collision-free both ways.
//!
//! * `guard-newcomer.toml`: a car entering the zone at SUMO's lane speed is not taken over until
//!   the next planning cycle; the guard used to stop the planned car of priority in front of it.
//! * `guard-exit-follower.toml`: a car handed back after clearing the box, followed into the
//!   same exit lane by a planned one; the guard used to stop the follower (SUMO's car following
//!   keeps it behind) and then the cars behind the stopped follower.

#[path = "closed_loop_support/mod.rs"]
mod closed_loop_support;

use ceim::report::output::{RunStatus, Summary};
use ceim::sumo::run::{run, RunOptions};
use closed_loop_support::{root, tmp_dir};

fn run_ce(scenario: &str, guard: bool) -> Summary {
    let out = tmp_dir(&format!("guard-false-alarm-{guard}-{}", scenario.replace('/', "-")));
    let opts = RunOptions { scenario: root().join(scenario), method: "ce".parse().unwrap(), seed: Some(1), out: out.clone(), gui: false, gui_delay_ms: None, interrupt: None, guard: Some(guard) };
    let s = run(&opts).unwrap_or_else(|e| panic!("{scenario}: {e}"));
    let _ = std::fs::remove_dir_all(&out);
    assert_eq!(s.status, RunStatus::Ok, "{scenario} guard {guard}: {:?}", s.message);
    assert_eq!((s.collisions, s.overlaps), (0, 0), "{scenario} guard {guard}: collisions / overlaps");
    assert!(s.vehicles.iter().all(|v| v.arrived), "{scenario} guard {guard}: not every vehicle arrived");
    s
}

fn no_false_alarm(scenario: &str) {
    let off = run_ce(scenario, false);
    let on = run_ce(scenario, true);
    assert_eq!((on.guard_interventions, on.deadlock_breaks), (0, 0), "{scenario}: guard stops / deadlock breaks with the guard on");
    assert_eq!(on.t_total_s, off.t_total_s, "{scenario}: t_total guard on against off");
}

#[test]
fn a_car_entering_the_zone_does_not_stop_the_planned_car_in_front_of_it() { no_false_alarm("tests/fixtures/scenarios/guard-newcomer.toml"); }

#[test]
fn a_car_following_a_handed_back_one_into_its_exit_lane_is_not_stopped() { no_false_alarm("tests/fixtures/scenarios/guard-exit-follower.toml"); }
