//! The kinematic feasibility filter (`core::feasibility`) against the real refiner: on a
//! straight road-scale corridor (5 m cells, 1 s steps, the flow scenarios' car), for a sweep of
//! start positions, speeds and accelerations and every trajectory of the m = 2, N = 6 library,
//! the filter (with the refiner's limits and start model) never drops a trajectory the refiner
//! follows without stretching time (except by backing up inside a wait cell), and it drops the typical infeasible ones (a hold at speed,
//! a first move from the far end of a cell at rest).

use ceim::core::corridor::{Corridor, GridFrame};
use ceim::core::feasibility::{admits_motion, AlongState, Kinematics};
use ceim::core::grid::GridPath;
use ceim::core::ids::Cell;
use ceim::core::library::TrajectoryLibrary;
use ceim::core::refine::{RefineOptions, Refiner, Relaxation, StartState};
use ceim::core::settings::{PlannerSettings, VehicleLimits};
use ceim::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};

const CELL: f64 = 5.0;

fn car() -> VehicleLimits {
    VehicleLimits {
        length_m: Meters(5.0),
        width_m: Meters(1.8),
        max_speed_mps: MetersPerSecond(10.0),
        max_accel_mps2: MetersPerSecond2(2.6),
        max_decel_mps2: MetersPerSecond2(4.5),
    }
}

struct Setup {
    path: GridPath,
    frame: GridFrame,
    refiner: Refiner,
    settings: PlannerSettings,
}

fn setup() -> Setup {
    let n = 20;
    let cells: Vec<Cell> = (0..n).map(|i| Cell { x: i, y: 0 }).collect();
    let ranges = (0..n).map(|i| (Meters(CELL * i as f64), Meters(CELL * (i + 1) as f64))).collect();
    let path = GridPath::from_parts(cells, ranges).unwrap();
    let settings = PlannerSettings { cell_size_m: Meters(CELL), step_s: Seconds(1.0), ..PlannerSettings::default() };
    let frame = GridFrame::new(Point2::new(0.0, 0.0), Meters(CELL)).unwrap();
    let refiner = Refiner::new(&settings, RefineOptions::default()).unwrap();
    Setup { path, frame, refiner, settings }
}

/// The refiner's verdict: `None` = fallback, `Some(stretched)` = followed (time-stretched or not).
fn refine(su: &mut Setup, traj: &[u32], s0: f64, v0: f64, a0: f64) -> Option<bool> {
    refine_reversing(su, traj, s0, v0, a0).map(|r| r.0)
}

/// As [`refine`], with whether the refined trajectory moves backwards (by more than 1 mm from
/// its furthest point so far) anywhere in the first 3 steps.
fn refine_reversing(su: &mut Setup, traj: &[u32], s0: f64, v0: f64, a0: f64) -> Option<(bool, bool)> {
    let cells: Vec<Cell> = traj.iter().map(|&i| su.path.cells()[i as usize]).collect();
    let pos = Point2::new(s0, 0.5 * CELL);
    let corridor = Corridor::build(&cells, &su.frame, su.settings.step_s, pos).unwrap();
    let start = StartState::from_speed_heading(pos, MetersPerSecond(v0), Radians(0.0), MetersPerSecond2(a0));
    let r = su.refiner.refine(&corridor, &start, &car()).unwrap();
    if r.status.is_fallback() {
        return None;
    }
    let (mut far, mut back) = (f64::NEG_INFINITY, false);
    for k in 0..=300 {
        let x = r.trajectory.eval(Seconds(0.01 * k as f64)).pos.x.0;
        far = far.max(x);
        back |= x < far - 1e-3;
    }
    Some((matches!(r.relaxed, Some(Relaxation::TimeStretch { .. })), back))
}

fn keeps(su: &Setup, traj: &[u32], s0: f64, v0: f64, a0: f64) -> bool {
    let kin = Kinematics::of_refiner(&car(), su.settings.bezier_degree);
    let st = AlongState { along: Meters(s0), speed: MetersPerSecond(v0), accel: MetersPerSecond2(a0) };
    admits_motion(traj, &su.path, st, &kin, su.settings.step_s, Meters(CELL), Meters::ZERO)
}

#[test]
fn never_drops_what_the_refiner_follows_in_time() {
    let mut su = setup();
    let (mut total, mut dropped, mut infeasible, mut kept_infeasible, mut backing) = (0, 0, 0, 0, 0);
    for &v0 in &[0.0, 0.5, 2.0, 4.0, 5.0, 6.5, 8.0, 10.0] {
        for &a0 in &[-2.0, 0.0, 1.0, 2.6] {
            for q in 0..11 {
                // start positions through cell 2 (from its start to just before its end)
                let s0 = if q < 10 { 2.0 * CELL + 0.05 + q as f64 * 0.49 } else { 3.0 * CELL - 1e-4 };
                let lib = TrajectoryLibrary::generate(2, 19, 2, 6).unwrap();
                for traj in lib.iter() {
                    total += 1;
                    let keep = keeps(&su, traj, s0, v0, a0);
                    let full = refine_reversing(&mut su, traj, s0, v0, a0);
                    let verdict = full.map(|r| r.0);
                    if let Some((false, reversing)) = full {
                        // The one documented exception: the refiner may back up inside a wait
                        // cell to gain speed, which the filter (and a real car) does not.
                        assert!(keep || reversing, "dropped a trajectory the refiner follows: {traj:?} from s0 = {s0}, v0 = {v0}, a0 = {a0}");
                        if !keep {
                            backing += 1;
                        }
                    }
                    if !keep {
                        dropped += 1;
                    }
                    if verdict.is_none() {
                        infeasible += 1;
                        if keep {
                            kept_infeasible += 1;
                        }
                    }
                }
            }
        }
    }
    eprintln!("{total} trajectories: {dropped} dropped ({backing} the refiner follows only by backing up), {infeasible} fall back in the refiner, {kept_infeasible} of those kept");
    // The filter must catch most of what the refiner cannot do.
    assert!(infeasible > 0 && kept_infeasible * 4 < infeasible, "kept {kept_infeasible} of {infeasible} infeasible");
}

#[test]
fn typical_infeasible_moves_are_dropped_and_refiner_agrees() {
    let mut su = setup();
    // At 8 m/s a hold of the current cell: neither can do it.
    let hold = [2, 2, 3, 4, 5, 6];
    assert!(!keeps(&su, &hold, 10.5, 8.0, 0.0));
    assert_eq!(refine(&mut su, &hold, 10.5, 8.0, 0.0), None);
    // ... while one cell per step is fine for both.
    let go = [2, 3, 4, 5, 6, 7];
    assert!(keeps(&su, &go, 10.5, 8.0, 0.0));
    assert_eq!(refine(&mut su, &go, 10.5, 8.0, 0.0), Some(false));
    // Creeping at the very end of a cell with a positive acceleration: the start-fixed
    // control points leave the cell, so a hold fails (both agree), a move does not.
    assert!(!keeps(&su, &hold, 14.95, 0.1, 2.6));
    assert_eq!(refine(&mut su, &hold, 14.95, 0.1, 2.6), None);
    let step = [2, 3, 3, 4, 4, 5];
    assert!(keeps(&su, &step, 14.95, 0.1, 2.6));
    assert!(refine(&mut su, &step, 14.95, 0.1, 2.6).is_some());
}


mod planner_level {
    use ceim::config::Scenario;
    use ceim::core::ids::VehicleId;
    use ceim::core::planner::{Planner, Snapshot, StageClock, VehicleState};
    use ceim::core::settings::{Approach, Preference, Turn};
    use ceim::core::units::{Meters, MetersPerSecond, Seconds};
    use std::path::Path;

    struct Zero;
    impl StageClock for Zero {
        fn now(&self) -> Seconds { Seconds(0.0) }
    }

    /// One cycle of the flow-600 planner with the filter on or off: a vehicle at 8 m/s four and a
    /// half cells before the box and one at rest at the cell centre two cells behind it.
    fn cycle(filter: bool) -> ceim::core::planner::Plan {
        let mut sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/road/flow-600.toml")).unwrap();
        sc.planner.kinematic_filter = filter;
        sc.planner.motion = ceim::core::settings::MotionModel::Paper;
        // The case below is built for 1 s grid steps (the road files' step before it became cell / v_max).
        sc.planner.step_s = Seconds(1.0);
        // ... and for the paper's 6-point horizon (13 trajectories).
        sc.planner.horizon_steps = 6;
        let limits = sc.vtypes["car"];
        let mk = |id: &str, approach, offset: f64, speed: f64| {
            VehicleState::on_crossroad_route(VehicleId::new(id), &sc.geometry, approach, Turn::Straight, 0, Meters(offset), MetersPerSecond(speed), Preference::default(), limits).unwrap()
        };
        let fast = mk("fast", Approach::West, 22.5, 8.0);
        let rest = mk("rest", Approach::North, 12.5, 0.0);
        let mut p = Planner::new(sc.planner.clone(), sc.geometry.clone()).unwrap().with_seed(1);
        p.step(&Snapshot { time: Seconds(0.0), vehicles: vec![fast, rest] }, &Zero).unwrap()
    }

    #[test]
    fn the_planner_filters_libraries_when_asked() {
        let off = cycle(false);
        assert!(off.vehicles.iter().all(|v| v.kinematic.is_none() && v.library_size == 13), "{:?}", off.vehicles.iter().map(|v| v.library_size).collect::<Vec<_>>());
        let on = cycle(true);
        let (fast, rest) = (&on.vehicles[0], &on.vehicles[1]);
        let kf = fast.kinematic.expect("filter ran");
        assert!(!kf.none_feasible && kf.dropped > 0 && fast.library_size == 13 - kf.dropped, "{kf:?}");
        // At 8 m/s nothing that holds in the first two steps is left, so the sample cannot.
        let ix = &fast.path_indices;
        assert!(ix[1] > ix[0] && ix[2] > ix[1], "{ix:?}");
        assert_eq!(fast.p0.len(), fast.library_size);
        // From rest at a cell centre (2.5 m from the next cell) the first move is impossible:
        // every kept trajectory holds first.
        let kr = rest.kinematic.expect("filter ran");
        assert!(kr.dropped > 0 && !kr.none_feasible, "{kr:?}");
        assert_eq!(rest.path_indices[1], rest.path_indices[0]);
        // The refiner follows both samples.
        for v in &on.vehicles {
            assert!(!v.refinement.as_ref().unwrap().status.is_fallback(), "{}: {:?}", v.id, v.refinement.as_ref().unwrap().status);
        }
    }
}
