//! `planner.service_order`, `planner.risk_form`, `planner.keep_gap`, `planner.hold_behind`, `planner.queue_into_box` and `planner.floor_draws` (issue 14), on the real SUMO with the
//! controller's guard off, each against the other setting.
//!
//! Service order: served
//! first come, first served at each conflict (`conflict-arrival`, the default), `ce` crosses
//! `tests/fixtures/scenarios/ce-conflict-arrival.toml` safely by its own plan and no slower than
//! `fcfs`; served nearest-first (`nearest`, the order before) the same vehicles are slower than
//! `fcfs` — the regression: the nearer car's conflict cell was its second box cell, the farther
//! car got there first, yielded anyway and waited 2 s at its stop line (9.10 s against 6.55 s
//! when it was found, with floor draws; 7.65 s against 6.20 s served by arrival now).

#[path = "closed_loop_support/mod.rs"]
mod closed_loop_support;

use ceim::report::output::{RunStatus, Summary};
use ceim::sumo::run::{run, RunOptions};
use closed_loop_support::{root, tmp_dir};

fn run_unguarded(scenario: &str, method: &str) -> Summary { run_seed(scenario, method, 1) }

fn run_seed(scenario: &str, method: &str, seed: u64) -> Summary {
    let out = tmp_dir(&format!("own-plan-{method}-{seed}-{}", scenario.replace('/', "-")));
    let opts = RunOptions { scenario: root().join(scenario), method: method.parse().expect("method"), seed: Some(seed), out: out.clone(), gui: false, gui_delay_ms: None, interrupt: None, guard: Some(false) };
    let s = run(&opts).unwrap_or_else(|e| panic!("{scenario} {method}: {e}"));
    let _ = std::fs::remove_dir_all(&out);
    assert_eq!(s.status, RunStatus::Ok, "{scenario} {method}: {:?}", s.message);
    assert_eq!((s.collisions, s.overlaps), (0, 0), "{scenario} {method}: collisions / overlaps");
    assert!(s.vehicles.iter().all(|v| v.arrived), "{scenario} {method}: not every vehicle arrived");
    s
}

/// `fixed` (the setting that fixes the regression) must run `ce` no slower than `fcfs` on it,
/// safely by its own plan; `before` (the same vehicles with the other setting) must show the
/// regression: more than `margin` seconds slower than `fcfs`.
fn fixed_against_before(fixed: &str, before: &str, what: &str, margin: f64) {
    let fcfs = run_unguarded(fixed, "fcfs").t_total_s.expect("fcfs t_total");
    let ce = run_unguarded(fixed, "ce");
    let ce_t = ce.t_total_s.expect("ce t_total");
    assert!(ce_t <= fcfs + 1e-9, "{what}: ce {ce_t} s against fcfs {fcfs} s");
    assert_eq!(ce.occupancy_violations, 0, "{what}: ce bodies outside their checked cells");
    let old = run_unguarded(before, "ce").t_total_s.expect("t_total before");
    assert!(old > fcfs + margin, "{what}, other setting: ce {old} s, expected the regression (> fcfs {fcfs} s + {margin} s)");
}

#[test]
fn conflict_arrival_serves_the_first_at_the_shared_cell() {
    fixed_against_before("tests/fixtures/scenarios/ce-conflict-arrival.toml", "tests/fixtures/scenarios/ce-conflict-arrival-nearest.toml", "conflict-arrival", 1.0);
}

/// `risk_form = "pairwise"` (a switch; the default is the paper's product): the likely meeting
/// of two cars in a cell that a third car can also reach is priced as the two cars' meeting;
/// with the paper's product form it was nearly free, the CE recommended it and the safety layer
/// had to hold a car for 3 s.
#[test]
fn pairwise_risk_prices_a_meeting_that_a_third_car_could_join() {
    fixed_against_before("tests/fixtures/scenarios/ce-pairwise-risk.toml", "tests/fixtures/scenarios/ce-pairwise-risk-product.toml", "pairwise", 1.0);
}

/// `keep_gap = true` (the default): a follower close behind its leader that keeps its gap does
/// not conflict with it, so its braking no longer blocks the leader; judged by the cells only,
/// both cars held at 0 s and `ce` lost 0.9 s to `fcfs`.
#[test]
fn a_queue_keeping_its_gap_lets_the_leader_go_on() {
    fixed_against_before("tests/fixtures/scenarios/ce-keep-gap.toml", "tests/fixtures/scenarios/ce-keep-gap-off.toml", "keep_gap", 0.5);
}

/// `hold_behind = true` (the default): a follower's hold that keeps a gap behind its leader does
/// not make the leader yield to it; judged by the cells the hold's body swept, the leader held
/// too and the car across that yields to the leader stood at its line (7.65 s against `fcfs`'s
/// 6.70 s; now 6.15 s).
#[test]
fn a_followers_hold_does_not_stop_its_leader() {
    fixed_against_before("tests/fixtures/scenarios/ce-hold-behind.toml", "tests/fixtures/scenarios/ce-hold-behind-off.toml", "hold_behind", 0.5);
}

/// `queue_into_box = true` (the default): a follower that keeps its gap to its straight leader
/// into the box does not conflict with it there; judged by the cells from its box entry on it
/// slowed down behind its leader and two cars across waited longer (7.65 s against `fcfs`
/// 7.40 s; now 6.80 s).
#[test]
fn a_queue_keeping_its_gap_into_the_box_lets_the_follower_go_on() {
    fixed_against_before("tests/fixtures/scenarios/ce-queue-into-box.toml", "tests/fixtures/scenarios/ce-queue-into-box-off.toml", "queue_into_box", 0.2);
}

/// `floor_draws = false` (the default): the vehicles draw from the recommended trajectories
/// only, and the safety layer settles what they cannot resolve deterministically, so the same
/// scenario gives the same plan whatever the seed; with floor draws the redraws search the
/// library at random and paper four-vehicle-3 takes 6.35 to 6.75 s depending on the seed.
#[test]
fn without_floor_draws_the_plan_does_not_depend_on_the_seed() {
    let t = |sc: &str, seed| run_seed(sc, "ce", seed).t_total_s.expect("t_total");
    let (a, b) = (t("scenarios/paper/four-vehicle-3.toml", 1), t("scenarios/paper/four-vehicle-3.toml", 3));
    assert_eq!(a, b, "floor_draws = false: seed 1 {a} s, seed 3 {b} s");
    let fcfs = run_unguarded("scenarios/paper/four-vehicle-3.toml", "fcfs").t_total_s.expect("fcfs t_total");
    assert!(a <= fcfs + 1e-9, "ce {a} s against fcfs {fcfs} s");
    let (c, d) = (t("tests/fixtures/scenarios/ce-floor-draws.toml", 1), t("tests/fixtures/scenarios/ce-floor-draws.toml", 3));
    assert!(c != d, "floor_draws = true: seeds 1 and 3 gave {c} and {d} s (expected them to differ)");
}
