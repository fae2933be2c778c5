//! Refinement QP: containment, limits, continuity, start state, analytic minimum jerk, fallback.

use ceim::core::corridor::{Corridor, GridFrame};
use ceim::core::ids::Cell;
use ceim::core::refine::{
    quintic_bezier, EndCondition, RefineOptions, RefineStatus, Refinement, Refiner, Relaxation, StartState,
};
use ceim::core::settings::{PlannerSettings, VehicleLimits};
use ceim::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};

struct Scale {
    cell: f64,
    step: f64,
    limits: VehicleLimits,
}

fn lab() -> Scale {
    Scale { cell: 0.3, step: 0.6, limits: VehicleLimits::default() }
}

fn road() -> Scale {
    Scale {
        cell: 5.0,
        step: 0.5,
        limits: VehicleLimits {
            length_m: Meters(4.5),
            width_m: Meters(1.8),
            max_speed_mps: MetersPerSecond(13.9),
            max_accel_mps2: MetersPerSecond2(2.6),
            max_decel_mps2: MetersPerSecond2(4.5),
        },
    }
}

fn cells(v: &[(i32, i32)]) -> Vec<Cell> {
    v.iter().map(|&(x, y)| Cell::new(x, y)).collect()
}

fn settings(sc: &Scale, degree: u32) -> PlannerSettings {
    PlannerSettings { cell_size_m: Meters(sc.cell), step_s: Seconds(sc.step), bezier_degree: degree, ..PlannerSettings::default() }
}

fn run(sc: &Scale, cs: &[Cell], start: StartState, opts: RefineOptions, degree: u32) -> Refinement {
    // a non-trivial origin, like SUMO network coordinates
    let frame = GridFrame::new(Point2::new(-37.0, 112.5), Meters(sc.cell)).unwrap();
    let corridor = Corridor::build(cs, &frame, Seconds(sc.step), start.pos).unwrap();
    let mut r = Refiner::new(&settings(sc, degree), opts).unwrap();
    r.refine(&corridor, &start, &sc.limits).unwrap()
}

fn centre(sc: &Scale, c: Cell) -> Point2 {
    GridFrame::new(Point2::new(-37.0, 112.5), Meters(sc.cell)).unwrap().centre(c)
}

/// Dense sampling: inside rectangles, within limits; continuity at joints; start state.
fn check(sc: &Scale, res: &Refinement, start: &StartState) {
    let tr = &res.trajectory;
    let lim = &sc.limits;
    let vmax = lim.max_speed_mps.0.max(start.speed().0);
    let amax = lim.max_accel_mps2.0.min(lim.max_decel_mps2.0);
    let samples = 400;
    for (i, p) in tr.pieces.iter().enumerate() {
        let seg = p.segment.expect("QP pieces belong to a segment");
        let rect = res.corridor.segments[seg].rect;
        for k in 0..=samples {
            let s = k as f64 / samples as f64;
            let st = tr.eval_piece(i, s, p.start_time + p.duration * s);
            assert!(rect.contains(st.pos, Meters(1e-9)), "piece {i} s={s}: {:?} outside {:?}", st.pos, rect);
            assert!(st.speed().0 <= vmax * (1.0 + 1e-9) + 1e-9, "piece {i} s={s}: speed {} > {vmax}", st.speed().0);
            // the first piece's acceleration hull includes the start's fixed points
            if i > 0 {
                assert!(st.accel_norm().0 <= amax * (1.0 + 1e-9) + 1e-9, "piece {i} s={s}: accel {} > {amax}", st.accel_norm().0);
            }
        }
    }
    for i in 1..tr.pieces.len() {
        let a = tr.eval_piece(i - 1, 1.0, Seconds(0.0));
        let b = tr.eval_piece(i, 0.0, Seconds(0.0));
        let pairs = [
            (a.pos.x.0, b.pos.x.0),
            (a.pos.y.0, b.pos.y.0),
            (a.vel_x.0, b.vel_x.0),
            (a.vel_y.0, b.vel_y.0),
            (a.acc_x.0, b.acc_x.0),
            (a.acc_y.0, b.acc_y.0),
            (a.jerk_x_mps3, b.jerk_x_mps3),
            (a.jerk_y_mps3, b.jerk_y_mps3),
        ];
        for (k, (u, v)) in pairs.iter().enumerate() {
            assert!((u - v).abs() <= 1e-6 * u.abs().max(1.0), "joint {i} derivative {}: {u} vs {v}", k / 2);
        }
    }
    let s0 = tr.eval(Seconds(0.0));
    assert!(s0.pos.dist(start.pos).0 < 1e-9);
    assert!((s0.vel_x.0 - start.vel_x.0).abs() < 1e-7 && (s0.vel_y.0 - start.vel_y.0).abs() < 1e-7);
    assert!((s0.acc_x.0 - start.acc_x.0).abs() < 1e-6 && (s0.acc_y.0 - start.acc_y.0).abs() < 1e-6);
    let factor = match res.relaxed {
        Some(Relaxation::TimeStretch { factor }) => factor,
        _ => 1.0,
    };
    let total = res.corridor.duration().0 * factor;
    assert!((tr.duration().0 - total).abs() < 1e-9);
}

fn moving(sc: &Scale, c: Cell, speed: f64, heading: f64) -> StartState {
    StartState::from_speed_heading(centre(sc, c), MetersPerSecond(speed), Radians(heading), MetersPerSecond2(0.0))
}

#[test]
fn straight_lab_constant_speed_is_exact_fast_path() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0)]);
    let start = moving(&sc, cs[0], 0.5, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert_eq!(res.status, RefineStatus::FastPath);
    check(&sc, &res, &start);
    // one cell per step at 0.5 m/s from a cell centre: the minimum-jerk answer is uniform motion
    let cmds = res.trajectory.speed_commands(Seconds(0.1), Seconds(1.0)).unwrap();
    assert_eq!(cmds.len(), 10);
    for v in cmds {
        assert!((v.0 - 0.5).abs() < 1e-9, "{v}");
    }
    assert!(res.jerk_cost < 1e-8, "{}", res.jerk_cost);
}

#[test]
fn lab_start_from_rest_with_wait_then_move() {
    let sc = lab();
    let cs = cells(&[(0, 0), (0, 0), (1, 0), (2, 0), (2, 0), (3, 0), (4, 0)]);
    let start = StartState::at_rest(centre(&sc, cs[0]));
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc, &res, &start);
    assert_eq!(res.corridor.segments.len(), 6);
}

#[test]
fn lab_moving_then_waiting_needs_the_bounds() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (1, 0), (1, 0), (2, 0), (3, 0), (4, 0)]);
    let start = moving(&sc, cs[0], 0.4, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(matches!(res.status, RefineStatus::ActiveSet { .. }), "{:?}", res.status);
    check(&sc, &res, &start);
    // Clarabel on the same problem (exact discs, a superset of the active set's polygons)
    let cl = run(&sc, &cs, start, RefineOptions { fast_path: false, ..RefineOptions::default() }, 5);
    assert!(matches!(cl.status, RefineStatus::Optimal { .. }), "{:?}", cl.status);
    check(&sc, &cl, &start);
    assert!(res.jerk_cost >= cl.jerk_cost * (1.0 - 1e-4), "{} < {}", res.jerk_cost, cl.jerk_cost);
    assert!(res.jerk_cost <= cl.jerk_cost * 1.05, "{} vs {}", res.jerk_cost, cl.jerk_cost);
}

#[test]
fn active_set_matches_clarabel_on_constrained_cases() {
    let lab = lab();
    let road = road();
    let cases: Vec<(&Scale, Vec<Cell>, StartState)> = vec![
        (&lab, cells(&[(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (2, 4)]), moving(&lab, Cell::new(0, 0), 0.5, 0.0)),
        (&lab, cells(&[(0, 0), (0, 0), (1, 0), (2, 0), (2, 0), (3, 0), (4, 0)]), StartState::at_rest(centre(&lab, Cell::new(0, 0)))),
        (&road, cells(&[(0, 0), (0, 0), (1, 0), (1, 0), (2, 0), (2, 0), (2, 1), (2, 1), (2, 2), (2, 2), (2, 3), (2, 3), (2, 4)]), moving(&road, Cell::new(0, 0), 4.0, 0.0)),
        (&road, cells(&[(0, 0), (1, 0), (1, 0), (2, 0), (2, 0), (3, 0), (3, 0)]), moving(&road, Cell::new(0, 0), 6.0, 0.0)),
    ];
    for (sc, cs, start) in cases {
        let a = run(sc, &cs, start, RefineOptions::default(), 5);
        let c = run(sc, &cs, start, RefineOptions { fast_path: false, ..RefineOptions::default() }, 5);
        assert!(matches!(a.status, RefineStatus::ActiveSet { .. } | RefineStatus::FastPath), "{:?}", a.status);
        assert!(matches!(c.status, RefineStatus::Optimal { .. }), "{:?}", c.status);
        assert_eq!((a.relaxed, c.relaxed), (None, None));
        check(sc, &a, &start);
        check(sc, &c, &start);
        assert!(a.jerk_cost >= c.jerk_cost * (1.0 - 1e-4), "{} < {}", a.jerk_cost, c.jerk_cost);
        assert!(a.jerk_cost <= c.jerk_cost * 1.05 + 1e-9, "{} vs {} ({:?})", a.jerk_cost, c.jerk_cost, a.status);
    }
}

#[test]
fn lab_l_shaped_turn() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (2, 4)]);
    let start = moving(&sc, cs[0], 0.5, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc, &res, &start);
    // it really turns: heading at the end is north-ish
    let h = res.trajectory.heading_at(res.trajectory.duration()).unwrap();
    assert!((h.0 - std::f64::consts::FRAC_PI_2).abs() < 0.5, "{h}");
    let refs = res.trajectory.reference(Seconds(0.05), Seconds(3.6), Radians(0.0)).unwrap();
    assert_eq!(refs.len(), 72);
    assert!(refs.iter().any(|r| r.curvature > 0.5), "a left turn has positive curvature");
}

#[test]
fn road_straight_at_speed_and_turn() {
    let sc = road();
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0)]);
    let start = moving(&sc, cs[0], 10.0, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc, &res, &start);

    // at the speed limit on entry (a grid move per step = 10 m/s = the limit here)
    let mut sc10 = road();
    sc10.limits.max_speed_mps = MetersPerSecond(10.0);
    let start = moving(&sc10, cs[0], 10.0, 0.0);
    let res = run(&sc10, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc10, &res, &start);

    // a 90° turn inside one 5 m cell needs a slow plan: two steps per cell (5 m/s)
    let cs = cells(&[(0, 0), (0, 0), (1, 0), (1, 0), (2, 0), (2, 0), (2, 1), (2, 1), (2, 2), (2, 2), (2, 3), (2, 3), (2, 4)]);
    let start = moving(&sc, cs[0], 4.0, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc, &res, &start);
    assert_eq!(res.trajectory.pieces.len(), 12);
}

#[test]
fn start_from_rest_that_cannot_make_the_next_cell_in_time_is_stretched() {
    // from rest at 0.165 m into a 0.3 m cell, the next cell by t = 0.6 s needs more than the
    // Bézier hull allows at 1 m/s²: the configured problem is infeasible, the stretched one not
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]);
    let mut p = centre(&sc, cs[0]);
    p.x += Meters(0.015);
    let start = StartState::at_rest(p);
    let strict = run(&sc, &cs, start, RefineOptions { relax: false, ..RefineOptions::default() }, 5);
    assert!(strict.status.is_fallback(), "{:?}", strict.status);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    assert!(matches!(res.relaxed, Some(Relaxation::TimeStretch { .. })), "{:?}", res.relaxed);
    check(&sc, &res, &start);
}

#[test]
fn start_slightly_outside_first_cell_is_contained_and_reported() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (3, 0)]);
    let mut p = centre(&sc, cs[0]);
    p.y -= Meters(0.17); // 2 cm below the cell
    let start = StartState::from_speed_heading(p, MetersPerSecond(0.5), Radians(0.0), MetersPerSecond2(0.0));
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!((res.corridor.start_outside_by.0 - 0.02).abs() < 1e-9);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc, &res, &start);
}

fn rest_to_rest(d: f64, tau: f64) -> f64 {
    d * (10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5))
}

#[test]
fn unconstrained_one_segment_equals_analytic_min_jerk() {
    // degree 7 leaves the QP two free control points per axis; the optimum must be the quintic
    let mut sc = lab();
    sc.cell = 1.0;
    sc.limits.max_accel_mps2 = MetersPerSecond2(100.0);
    sc.limits.max_decel_mps2 = MetersPerSecond2(100.0);
    sc.limits.max_speed_mps = MetersPerSecond(100.0);
    let cs = cells(&[(0, 0), (1, 0)]);
    let start = StartState::at_rest(centre(&sc, cs[0]));
    let opts = RefineOptions { end: EndCondition::RestAtCentre, ..RefineOptions::default() };
    let res = run(&sc, &cs, start, opts, 7);
    assert_eq!(res.status, RefineStatus::FastPath);
    let x0 = start.pos.x.0;
    for k in 0..=100 {
        let t = 0.6 * k as f64 / 100.0;
        let st = res.trajectory.eval(Seconds(t));
        assert!((st.pos.x.0 - x0 - rest_to_rest(1.0, t / 0.6)).abs() < 1e-9, "t={t}");
        assert!((st.pos.y.0 - start.pos.y.0).abs() < 1e-12);
    }
    // jerk cost of the rest-to-rest quintic: 720 D² / T⁵
    assert!((res.jerk_cost - 720.0 / 0.6f64.powi(5)).abs() < 1e-6 * res.jerk_cost);

    // and the same problem through Clarabel
    let res_c = run(&sc, &cs, start, RefineOptions { fast_path: false, ..opts }, 7);
    assert!(matches!(res_c.status, RefineStatus::Optimal { .. }), "{:?}", res_c.status);
    for k in 0..=20 {
        let t = Seconds(0.6 * k as f64 / 20.0);
        assert!(res.trajectory.eval(t).pos.dist(res_c.trajectory.eval(t).pos).0 < 1e-6);
    }
}

#[test]
fn unconstrained_three_pieces_equal_the_global_quintic() {
    // A C³ piecewise quintic has the global quintic as its minimum-jerk member.
    let mut sc = lab();
    sc.limits.max_accel_mps2 = MetersPerSecond2(100.0);
    sc.limits.max_decel_mps2 = MetersPerSecond2(100.0);
    sc.limits.max_speed_mps = MetersPerSecond(100.0);
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (3, 0)]);
    let start = StartState::at_rest(centre(&sc, cs[0]));
    let opts = RefineOptions { end: EndCondition::RestAtCentre, ..RefineOptions::default() };
    let res = run(&sc, &cs, start, opts, 5);
    assert_eq!(res.status, RefineStatus::FastPath);
    check(&sc, &res, &start);
    let x0 = start.pos.x.0;
    for k in 0..=90 {
        let t = 1.8 * k as f64 / 90.0;
        let st = res.trajectory.eval(Seconds(t));
        assert!((st.pos.x.0 - x0 - rest_to_rest(0.9, t / 1.8)).abs() < 1e-9, "t={t}");
    }
    // the helper gives the same Bézier form of a quintic over the whole span
    let q = quintic_bezier(0.0, 0.0, 0.0, 0.9, 0.0, 0.0, 1.8);
    assert_eq!(q, [0.0, 0.0, 0.0, 0.9, 0.9, 0.9]);
}

#[test]
fn start_state_with_acceleration_and_heading_matches() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (6, 1)]);
    let p = centre(&sc, cs[0]);
    let start = StartState::from_speed_heading(p, MetersPerSecond(0.45), Radians(0.3), MetersPerSecond2(0.2));
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    assert!(!res.status.is_fallback(), "{:?}", res.status);
    check(&sc, &res, &start);
}

#[test]
fn fast_path_and_clarabel_agree() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0)]);
    let start = moving(&sc, cs[0], 0.45, 0.0);
    let a = run(&sc, &cs, start, RefineOptions::default(), 5);
    let b = run(&sc, &cs, start, RefineOptions { fast_path: false, ..RefineOptions::default() }, 5);
    assert_eq!(a.status, RefineStatus::FastPath);
    assert!(matches!(b.status, RefineStatus::Optimal { .. }));
    for k in 0..=36 {
        let t = Seconds(0.1 * k as f64);
        let d = a.trajectory.eval(t).pos.dist(b.trajectory.eval(t).pos).0;
        assert!(d < 1e-5, "{d}");
    }
}

#[test]
fn solver_reuse_is_deterministic() {
    let sc = lab();
    let frame = GridFrame::new(Point2::new(0.0, 0.0), Meters(sc.cell)).unwrap();
    let cs = cells(&[(0, 0), (1, 0), (1, 0), (1, 0), (2, 0), (3, 0), (4, 0)]);
    let cs2 = cells(&[(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (2, 4)]);
    let start = StartState::from_speed_heading(frame.centre(cs[0]), MetersPerSecond(0.4), Radians(0.0), MetersPerSecond2(0.0));
    let opts = RefineOptions { fast_path: false, ..RefineOptions::default() };
    let mut reuse = Refiner::new(&settings(&sc, 5), opts).unwrap();
    let mut fresh = Refiner::new(&settings(&sc, 5), RefineOptions { reuse_solver: false, ..opts }).unwrap();
    for c in [&cs, &cs2, &cs, &cs2] {
        let corr = Corridor::build(c, &frame, Seconds(sc.step), start.pos).unwrap();
        let a = reuse.refine(&corr, &start, &sc.limits).unwrap();
        let b = fresh.refine(&corr, &start, &sc.limits).unwrap();
        assert_eq!(a.status, b.status);
        for (pa, pb) in a.trajectory.pieces.iter().zip(&b.trajectory.pieces) {
            for (u, v) in pa.x.iter().zip(&pb.x).chain(pa.y.iter().zip(&pb.y)) {
                assert!((u - v).abs() < 1e-9, "{u} vs {v}");
            }
        }
    }
}

#[test]
fn infeasible_start_falls_back_reports_and_dumps() {
    let sc = lab();
    // told to wait in the current cell while driving at 3 m/s: cannot stop inside 0.15 m
    let cs = cells(&[(0, 0); 7]);
    let start = moving(&sc, cs[0], 3.0, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    let RefineStatus::Fallback { reason, stays_in_cell } = &res.status else {
        panic!("expected a fallback, got {:?}", res.status);
    };
    assert!(!stays_in_cell, "3 m/s cannot stop within half a 0.3 m cell at 2 m/s²");
    assert!(reason.to_string().contains("infeasible"), "{reason}");
    // the configured problem's dump
    assert_eq!(res.dumps.len(), 1);
    // the fallback brakes from the real state along the heading and then stands
    let tr = &res.trajectory;
    assert!(tr.eval(Seconds(0.0)).pos.dist(start.pos).0 < 1e-12);
    assert!((tr.speed_at(Seconds(0.0)).0 - 3.0).abs() < 1e-9);
    assert!((tr.speed_at(Seconds(0.5)).0 - 2.0).abs() < 1e-9);
    assert!(tr.speed_at(Seconds(2.0)).0 < 1e-12);
    assert!((tr.duration().0 - 3.6).abs() < 1e-9);
    let stop = tr.eval(Seconds(3.6)).pos;
    assert!((stop.x.0 - start.pos.x.0 - 9.0 / 4.0).abs() < 1e-9);

    // the dump is Clarabel's own format: load it back and get the same verdict
    let path = std::env::temp_dir().join(format!("ceim-refine-dump-{}.json", std::process::id()));
    std::fs::write(&path, &res.dumps[0].clarabel_json).unwrap();
    let mut f = std::fs::File::open(&path).unwrap();
    use clarabel::solver::{DefaultSolver, IPSolver, SolverJSONReadWrite, SolverStatus};
    let quiet = clarabel::solver::DefaultSettings { verbose: false, ..Default::default() };
    let mut s = DefaultSolver::<f64>::load_from_file(&mut f, Some(quiet)).unwrap();
    s.solve();
    let _ = std::fs::remove_file(&path);
    assert!(matches!(s.solution.status, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible), "{:?}", s.solution.status);
}

#[test]
fn fallback_that_can_stop_inside_the_cell_says_so() {
    let sc = lab();
    // 0.7 m/s, told to wait: the QP's acceleration disc is min(accel, decel) = 1 m/s², which needs
    // 0.245 m > 0.15 m of room: infeasible. Braking at max_decel = 2 m/s² needs 0.1225 m: inside.
    let cs = cells(&[(0, 0); 5]);
    let start = moving(&sc, cs[0], 0.7, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    match &res.status {
        RefineStatus::Fallback { stays_in_cell, .. } => assert!(*stays_in_cell),
        other => panic!("expected fallback, got {other:?}"),
    }
    let stop = res.trajectory.eval(res.trajectory.duration()).pos;
    assert!(res.corridor.start_cell.contains(stop, Meters(0.0)));
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let sc = lab();
    let frame = GridFrame::new(Point2::new(0.0, 0.0), Meters(sc.cell)).unwrap();
    let cs = cells(&[(0, 0), (1, 0)]);
    let corr = Corridor::build(&cs, &frame, Seconds(sc.step), frame.centre(cs[0])).unwrap();
    let mut r = Refiner::new(&settings(&sc, 5), RefineOptions::default()).unwrap();
    let mut bad = StartState::at_rest(frame.centre(cs[0]));
    bad.vel_x = MetersPerSecond(f64::NAN);
    assert!(r.refine(&corr, &bad, &sc.limits).is_err());
    let mut lim = sc.limits;
    lim.max_speed_mps = MetersPerSecond(-1.0);
    assert!(r.refine(&corr, &StartState::at_rest(frame.centre(cs[0])), &lim).is_err());
    assert!(Refiner::new(&settings(&sc, 3), RefineOptions::default()).is_err());
}

#[test]
fn json_carries_corridor_times_and_control_points() {
    let sc = lab();
    let cs = cells(&[(0, 0), (1, 0), (1, 0), (2, 0)]);
    let start = moving(&sc, cs[0], 0.3, 0.0);
    let res = run(&sc, &cs, start, RefineOptions::default(), 5);
    let v: serde_json::Value = serde_json::to_value(&res).unwrap();
    assert_eq!(v["corridor"]["segments"].as_array().unwrap().len(), 3);
    assert!(v["corridor"]["segments"][1]["duration"].as_f64().is_some());
    assert_eq!(v["trajectory"]["pieces"][0]["x"].as_array().unwrap().len(), 6);
    assert!(v["status"]["status"].is_string());
}
