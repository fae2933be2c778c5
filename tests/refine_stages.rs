//! Which stage of the solve chain answers, on a stored set of real planner corridors
//! (`tests/fixtures/refine/planner_corridors.json`: the sampled grid trajectories and start
//! states of `Planner::step` on synthetic crossroad snapshots at 2–16 vehicles, horizons 6 and
//! 10, speeds 0–1.2 cells per step, small accelerations; many of them are infeasible because the
//! plan says "wait" in the cell the vehicle is driving through).
//!
//! Behaviour, not timing: the cheap solvers (fast path, active set, prefix relaxations) must
//! answer nearly every corridor without Clarabel, their infeasibility certificates must agree
//! with Clarabel's, and every accepted trajectory must pass dense sampling.

use ceim::core::refine::{RefineOptions, RefineStatus, Refinement, Refiner, Relaxation, StartState};
use ceim::core::settings::{PlannerSettings, VehicleLimits};
use ceim::core::units::{Meters, Seconds};

mod refine_support;
use refine_support::planner_corridors as load;

/// Dense sampling (400 points per piece): inside the rectangles to 1e-9 m, within the speed
/// and acceleration limits; continuity of derivatives 0–3 at the joints; start state.
fn check(res: &Refinement, start: &StartState, lim: &VehicleLimits) {
    let tr = &res.trajectory;
    let vmax = lim.max_speed_mps.0.max(start.speed().0);
    let amax = lim.max_accel_mps2.0.min(lim.max_decel_mps2.0);
    for (i, p) in tr.pieces.iter().enumerate() {
        let rect = res.corridor.segments[p.segment.expect("segment")].rect;
        for k in 0..=400 {
            let s = k as f64 / 400.0;
            let st = tr.eval_piece(i, s, p.start_time + p.duration * s);
            assert!(rect.contains(st.pos, Meters(1e-9)), "piece {i} s={s}: {:?} outside {:?} ({:?})", st.pos, rect, res.status);
            assert!(st.speed().0 <= vmax * (1.0 + 1e-9) + 1e-9, "piece {i}: speed {}", st.speed().0);
            if i > 0 {
                assert!(st.accel_norm().0 <= amax * (1.0 + 1e-9) + 1e-9, "piece {i}: accel {}", st.accel_norm().0);
            }
        }
    }
    for i in 1..tr.pieces.len() {
        let a = tr.eval_piece(i - 1, 1.0, Seconds(0.0));
        let b = tr.eval_piece(i, 0.0, Seconds(0.0));
        for (u, v) in [(a.pos.x.0, b.pos.x.0), (a.pos.y.0, b.pos.y.0), (a.vel_x.0, b.vel_x.0), (a.vel_y.0, b.vel_y.0), (a.acc_x.0, b.acc_x.0), (a.acc_y.0, b.acc_y.0), (a.jerk_x_mps3, b.jerk_x_mps3), (a.jerk_y_mps3, b.jerk_y_mps3)] {
            assert!((u - v).abs() <= 1e-6 * u.abs().max(1.0), "joint {i}: {u} vs {v}");
        }
    }
    let s0 = tr.eval(Seconds(0.0));
    assert!(s0.pos.dist(start.pos).0 < 1e-9);
    assert!((s0.vel_x.0 - start.vel_x.0).abs() < 1e-7 && (s0.vel_y.0 - start.vel_y.0).abs() < 1e-7);
    let factor = match res.relaxed {
        Some(Relaxation::TimeStretch { factor }) => factor,
        _ => 1.0,
    };
    assert!((tr.duration().0 - res.corridor.duration().0 * factor).abs() < 1e-9);
}

#[test]
fn planner_corridors_are_answered_without_clarabel() {
    let (cases, limits) = load();
    assert!(cases.len() >= 100, "{} cases", cases.len());
    let mut r = Refiner::new(&PlannerSettings::default(), RefineOptions::default()).unwrap();
    let mut solved = 0;
    let mut fallbacks = 0;
    for (c, s) in &cases {
        let res = r.refine(c, s, &limits).unwrap();
        match &res.status {
            RefineStatus::Fallback { reason, .. } => {
                fallbacks += 1;
                assert_eq!(res.dumps.len(), 1, "a fallback carries the dump of the configured problem");
                assert!(!reason.to_string().is_empty());
            }
            _ => {
                solved += 1;
                check(&res, s, &limits);
            }
        }
    }
    let st = *r.stats();
    assert_eq!(st.calls as usize, cases.len());
    assert_eq!(st.fallback as usize, fallbacks);
    // the stage that answers: Clarabel is the exception (numerical trouble), not the rule
    let cheap = st.fast_path + st.active_set;
    assert!(cheap as usize + st.clarabel_solved as usize == solved, "{st:?}");
    assert!(cheap as f64 >= 0.95 * solved as f64, "cheap solvers answered {cheap} of {solved}: {st:?}");
    assert!(st.clarabel as f64 <= 0.05 * cases.len() as f64, "Clarabel called {} times for {} corridors: {st:?}", st.clarabel, cases.len());
    // infeasible corridors are certified by the active set (directly or on a prefix) on every
    // rung of the ladder: no Clarabel infeasibility certificate needed
    assert!(st.active_infeasible >= 4 * fallbacks as u64, "{st:?}");
    assert!(solved >= 40 && fallbacks >= 40, "the fixture should mix feasible and infeasible: {solved} / {fallbacks}");
}

#[test]
fn active_set_infeasibility_agrees_with_clarabel() {
    let (cases, limits) = load();
    let mut fast = Refiner::new(&PlannerSettings::default(), RefineOptions::default()).unwrap();
    let mut clar = Refiner::new(&PlannerSettings::default(), RefineOptions { fast_path: false, ..RefineOptions::default() }).unwrap();
    for (k, (c, s)) in cases.iter().enumerate().step_by(3) {
        let a = fast.refine(c, s, &limits).unwrap();
        let b = clar.refine(c, s, &limits).unwrap();
        assert_eq!(a.status.is_fallback(), b.status.is_fallback(), "case {k}: cheap chain {:?} {:?}, Clarabel {:?} {:?}", a.status, a.relaxed, b.status, b.relaxed);
        if !b.status.is_fallback() {
            check(&b, s, &limits);
            if a.relaxed == b.relaxed {
                // polygons inside Clarabel's discs: no better, and at most slightly worse
                assert!(a.jerk_cost >= b.jerk_cost * (1.0 - 1e-2) - 1e-6, "case {k}: {} < {}", a.jerk_cost, b.jerk_cost);
                assert!(a.jerk_cost <= b.jerk_cost * 1.05 + 1e-6, "case {k}: {} vs {}", a.jerk_cost, b.jerk_cost);
            }
        }
    }
}
