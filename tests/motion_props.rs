//! Property test of the executed motion (`core::motion`, the body model's "refinement"): from any
//! start state a planner produces (position, speed in [0, v_max], acceleration within the limits)
//! and any library trajectory, the motion exists (no fallback), never reverses, keeps speed and
//! acceleration within the limits, keeps the jerk within the limit while moving, and — when its
//! reference holds — comes to rest.

use ceim::core::library::TrajectoryLibrary;
use ceim::core::motion::{track, AlongStart, MotionLimits, Reference};
use proptest::prelude::*;

fn limits(road: bool) -> MotionLimits {
    if road { MotionLimits { v_max: 10.0, a_max: 2.6, d_max: 4.5, j_max: 10.0, cap: None } } else { MotionLimits { v_max: 1.0, a_max: 1.0, d_max: 2.0, j_max: 10.0, cap: None } }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    #[test]
    fn motions_are_feasible_from_planner_start_states(road in any::<bool>(), fv in 0.0f64..=1.0, fa in -1.0f64..=1.0, off in 0.0f64..1.0, k in 0usize..13, l in 0usize..10) {
        let lim = limits(road);
        let (cell, step) = if road { (5.0, 1.0) } else { (0.3, 0.6) };
        let mid = |j: usize| cell * (j as f64 + 0.5);
        let lib = TrajectoryLibrary::generate(l, 30, 2, 6).unwrap();
        let tr = lib.trajectory(k % lib.len());
        let s0 = cell * (l as f64 + off);
        let a0 = if fa >= 0.0 { fa * lim.a_max } else { fa * lim.d_max };
        let start = AlongStart { s: s0, v: fv * lim.v_max, a: a0 };
        let r = Reference::of_grid(tr, mid, s0, step, 30, lim.v_max);
        let m = track(start, &r, step, 5, &lim);
        prop_assert!(m.s.len() > 5 * m.per_step);
        for w in m.s.windows(2) { prop_assert!(w[1] >= w[0] - 1e-12); }
        for &v in &m.v { prop_assert!((-1e-12..=lim.v_max + 1e-9).contains(&v)); }
        for &a in &m.a[1..] { prop_assert!(a >= -lim.d_max - 1e-9 && a <= lim.a_max + 1e-9); }
        for (i, w) in m.a.windows(2).enumerate() {
            if m.v[i + 1] > 1e-9 {
                prop_assert!((w[1] - w[0]).abs() / m.h <= lim.j_max + 1e-6, "jerk {} at {i}", (w[1] - w[0]).abs() / m.h);
            }
        }
        if r.hold_point().is_some() {
            prop_assert!(*m.v.last().unwrap() < 0.05 * lim.v_max, "not at rest: {}", m.v.last().unwrap());
        }
    }
}
