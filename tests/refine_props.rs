//! Random corridors and start states: every non-fallback result is inside its rectangles, within
//! the limits and C³ at the joints; the active-set optimum agrees with Clarabel's; fallbacks are
//! reported, never panics.

use ceim::core::corridor::{Corridor, GridFrame, WaitPolicy};
use ceim::core::ids::Cell;
use ceim::core::refine::{POLYGON_SIDES, RefineOptions, RefineStatus, Refinement, Refiner, Relaxation, StartState};
use ceim::core::settings::{PlannerSettings, VehicleLimits};
use ceim::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use proptest::prelude::*;

fn check(res: &Refinement, limits: &VehicleLimits, start: &StartState) -> Result<(), String> {
    let tr = &res.trajectory;
    let vmax = limits.max_speed_mps.0.max(start.speed().0);
    let amax = limits.max_accel_mps2.0.min(limits.max_decel_mps2.0);
    for (i, p) in tr.pieces.iter().enumerate() {
        let rect = res.corridor.segments[p.segment.ok_or("no segment")?].rect;
        for k in 0..=200 {
            let s = k as f64 / 200.0;
            let st = tr.eval_piece(i, s, Seconds(0.0));
            if !rect.contains(st.pos, Meters(1e-9)) {
                return Err(format!("piece {i} s {s} outside"));
            }
            if st.speed().0 > vmax * (1.0 + 1e-9) + 1e-9 {
                return Err(format!("piece {i} s {s} speed {}", st.speed().0));
            }
            if i > 0 && st.accel_norm().0 > amax * (1.0 + 1e-7) + 1e-9 {
                return Err(format!("piece {i} s {s} accel {}", st.accel_norm().0));
            }
        }
        if i > 0 {
            let a = tr.eval_piece(i - 1, 1.0, Seconds(0.0));
            let b = tr.eval_piece(i, 0.0, Seconds(0.0));
            for (u, v) in [
                (a.pos.x.0, b.pos.x.0),
                (a.pos.y.0, b.pos.y.0),
                (a.vel_x.0, b.vel_x.0),
                (a.vel_y.0, b.vel_y.0),
                (a.acc_x.0, b.acc_x.0),
                (a.acc_y.0, b.acc_y.0),
                (a.jerk_x_mps3, b.jerk_x_mps3),
                (a.jerk_y_mps3, b.jerk_y_mps3),
            ] {
                if (u - v).abs() > 1e-6 * u.abs().max(1.0) {
                    return Err(format!("joint {i}: {u} vs {v}"));
                }
            }
        }
    }
    let factor = match res.relaxed {
        Some(Relaxation::TimeStretch { factor }) => factor,
        _ => 1.0,
    };
    if (tr.duration().0 - res.corridor.duration().0 * factor).abs() > 1e-9 {
        return Err("duration".into());
    }
    let s0 = tr.eval(Seconds(0.0));
    if s0.pos.dist(start.pos).0 > 1e-9 || (s0.vel_x.0 - start.vel_x.0).abs() > 1e-7 || (s0.vel_y.0 - start.vel_y.0).abs() > 1e-7 {
        return Err("start state".into());
    }
    Ok(())
}

/// A grid trajectory: moves east, then possibly turns north, with random waits.
fn trajectory(n: usize, turn_at: usize, waits: &[bool]) -> Vec<Cell> {
    let mut c = Cell::new(0, 0);
    let mut out = vec![c];
    for (k, &wait) in waits.iter().enumerate().take(n) {
        if !wait {
            c = if k >= turn_at { Cell::new(c.x, c.y + 1) } else { Cell::new(c.x + 1, c.y) };
        }
        out.push(c);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn random_corridors(
        road in any::<bool>(),
        merge in any::<bool>(),
        n in 3usize..=12,
        turn_at in 0usize..14,
        waits in proptest::collection::vec(proptest::bool::weighted(0.3), 12),
        fx in 0.1f64..0.9, fy in 0.1f64..0.9,
        speed_frac in 0.0f64..1.0,
        heading_noise in -0.15f64..0.15,
        accel in -0.5f64..0.5,
    ) {
        let (cell, step, limits) = if road {
            (5.0, 0.5, VehicleLimits {
                length_m: Meters(4.5), width_m: Meters(1.8),
                max_speed_mps: MetersPerSecond(13.9), max_accel_mps2: MetersPerSecond2(2.6), max_decel_mps2: MetersPerSecond2(4.5),
            })
        } else {
            (0.3, 0.6, VehicleLimits::default())
        };
        let frame = GridFrame::new(Point2::new(12.0, -7.0), Meters(cell)).unwrap();
        let cells = trajectory(n, turn_at, &waits);
        let r0 = frame.rect(cells[0]);
        let pos = Point2::new(r0.x_min.0 + fx * cell, r0.y_min.0 + fy * cell);
        let speed = speed_frac * 0.6 * cell / step; // up to 60 % of one cell per step
        let heading = if turn_at == 0 { std::f64::consts::FRAC_PI_2 } else { 0.0 } + heading_noise;
        let start = StartState::from_speed_heading(pos, MetersPerSecond(speed), Radians(heading), MetersPerSecond2(accel * limits.max_accel_mps2.0));
        let policy = if merge { WaitPolicy::MergeIntoMove } else { WaitPolicy::StayInCell };
        let corridor = Corridor::build_with(&cells, &frame, Seconds(step), pos, policy).unwrap();
        let settings = PlannerSettings { cell_size_m: Meters(cell), step_s: Seconds(step), ..PlannerSettings::default() };
        let mut fast = Refiner::new(&settings, RefineOptions::default()).unwrap();
        let mut clar = Refiner::new(&settings, RefineOptions { fast_path: false, ..RefineOptions::default() }).unwrap();
        let a = fast.refine(&corridor, &start, &limits).unwrap();
        let c = clar.refine(&corridor, &start, &limits).unwrap();
        if !a.status.is_fallback() {
            prop_assert!(check(&a, &limits, &start).is_ok(), "{:?}: {:?}", a.status, check(&a, &limits, &start));
        }
        if !c.status.is_fallback() {
            prop_assert!(check(&c, &limits, &start).is_ok(), "{:?}: {:?}", c.status, check(&c, &limits, &start));
        }
        if let (RefineStatus::ActiveSet { .. } | RefineStatus::FastPath, RefineStatus::Optimal { .. }, true) = (&a.status, &c.status, a.relaxed == c.relaxed) {
            // Clarabel's discs contain the active set's polygons, so its optimum is no worse —
            // up to the 1e-6 tightening of its bounds, which near-infeasible cases (huge
            // multipliers) can turn into a few 0.1 % of cost
            prop_assert!(a.jerk_cost >= c.jerk_cost * (1.0 - 1e-2) - 1e-6, "{} < {}", a.jerk_cost, c.jerk_cost);
            // ... and the polygons contain the discs shrunk by cos(pi / sides), so Clarabel on
            // those limits is no better than the active set. Near the limits the gap between the
            // two discs can cost more than a few per cent (a braking start at road scale: 6.6 %).
            let k = (std::f64::consts::PI / POLYGON_SIDES as f64).cos();
            let inner = VehicleLimits {
                max_speed_mps: MetersPerSecond(limits.max_speed_mps.0 * k),
                max_accel_mps2: MetersPerSecond2(limits.max_accel_mps2.0 * k),
                max_decel_mps2: MetersPerSecond2(limits.max_decel_mps2.0 * k),
                ..limits
            };
            let ci = clar.refine(&corridor, &start, &inner).unwrap();
            if let (RefineStatus::Optimal { .. }, true) = (&ci.status, ci.relaxed == a.relaxed) {
                prop_assert!(a.jerk_cost <= ci.jerk_cost * (1.0 + 1e-2) + 1e-6, "{} vs {} inside, {} outside ({:?})", a.jerk_cost, ci.jerk_cost, c.jerk_cost, a.status);
            }
        }
        // the fast chain must not give up where Clarabel succeeds with the configured end
        if matches!(c.status, RefineStatus::Optimal { .. }) {
            prop_assert!(!a.status.is_fallback(), "fast chain fell back: {:?}", a.status);
        }
    }
}
