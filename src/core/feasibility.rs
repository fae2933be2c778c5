//! Kinematic feasibility filter of a vehicle's trajectory library (beyond the paper; switched by
//! [`PlannerSettings::kinematic_filter`](super::settings::PlannerSettings::kinematic_filter)).
//!
//! The library of Alg. 1 is purely combinatorial: every sequence of path points held 1..=`m`
//! steps. From a given speed many of them cannot be driven — holding a 5 m cell for a step at
//! 8 m/s, or reaching the next cell within one step from rest at its far end — and the
//! minimum-jerk refinement of such a sampled trajectory is infeasible and ends in the braking
//! fallback. The filter drops those trajectories before preferences, risk and CE, so that the
//! recommendation puts no mass on them.
//!
//! # Test
//! A trajectory `x_0 = l, x_1, …, x_{N-1}` (path indices, one per grid step of `T` seconds) is
//! kept when its cell sequence admits a 1-D motion along the route: a position `s(t)` and speed
//! `v(t)` from the vehicle's current along-route distance `s_0` and speed `v_0`, with
//! `0 ≤ v ≤ max(v_max, v_0)`, acceleration in `[-d, a]`, and `s(kT)` inside the along-route range
//! of cell `x_k` ([`GridPath::exact_range`]: the real cell boundaries, not the sampled ones) for
//! `k = 1..N-1`. Because the motion never reverses (`v ≥ 0`, as the refiner's no-reversing
//! bound), being in cell `x_k` at every grid time is the same as staying in the corridor's
//! rectangles between them (a wait step keeps the cell, a move step the union of both cells) on a
//! straight route.
//!
//! The check is a forward reachability over the grid steps on an outer approximation: at grid
//! time `k` the reachable set is kept as a position interval `[lo, hi]` and a speed interval
//! `[v_lo, v_hi]`. The lowest position after a step comes from `(lo, v_lo)` braking at `d` (to a
//! stop), the highest from `(hi, v_hi)` accelerating at `a` up to the speed cap; the interval is
//! then cut to the cell's range (widened by the slack, and a range shorter than a cell — a
//! corner cell of a turn, a bridging cell — widened to a whole cell around its middle, since the
//! refined trajectory may cross a cell away from the route), and `v_hi` to
//! `sqrt(v_hi² + 2a (hi - lo_prev))` (the most a vehicle can gain over the distance it covered —
//! this is what makes a hold at the very end of a cell a stop). An empty interval means no
//! motion exists.
//!
//! With the refiner's start model ([`Kinematics::bezier_degree`], what the planner uses) two
//! things follow the refiner's Bézier pieces instead of a point mass: the first step, where the
//! start acceleration `a0` is fixed and the control points `s0 + v0 T/n` and
//! `s0 + 2 v0 T/n + a0 T²/(n(n-1))` must lie in the first rectangle (a vehicle creeping forward
//! at the very end of its cell cannot hold it), and a step after a grid time at which the vehicle
//! is at rest (`v_hi ≤` 0.1 m/s), which restarts like a start from rest (0.78 m and 1.95 m/s in a
//! 1 s step at 2.6 m/s², not 1.3 m and 2.6 m/s). The latter is stricter than the refiner, which
//! may back up inside a wait cell to gain speed — something a SUMO vehicle (or a car) does not
//! do: the refined plan then says "wait, then go" every cycle while the vehicle stands still.
//!
//! Otherwise the approximation only ever contains more states than the refiner's (no false
//! drops, checked against the real refiner in `tests/planner_feasibility.rs`); some kept
//! trajectories may still be infeasible for it (its Bézier hull bounds are stricter than the
//! pointwise limits, and a 2-D trajectory in a turn is not exactly the 1-D motion). Trajectories
//! the refiner can follow only later than the grid times (its time-stretch relaxation) are
//! dropped: the CE and the safety layer reasoned about the grid times.
//!
//! The planner passes the limits the refiner enforces ([`Kinematics::of_refiner`]: the refiner
//! bounds the whole acceleration vector by `min(max_accel, max_decel)`, so braking harder than
//! that is not available to it either).
//!
//! If no trajectory passes, the library is left unchanged ([`FilterOutcome::none_feasible`]):
//! then nothing the grid offers can be followed (typically a vehicle entering the zone faster
//! than the library's top speed of one cell per step), and the refiner's braking fallback is the
//! answer. A trajectory that stops (the slowest ones) is never dropped while a stop inside the
//! cells is possible, because the test is exact on a single braking motion.
//!
//! The paper's library (Alg. 1) has no such filter; it is off by default
//! ([`PlannerSettings::kinematic_filter`](super::settings::PlannerSettings::kinematic_filter)) and
//! on in the road flow scenarios.

use super::grid::GridPath;
use super::library::TrajectoryLibrary;
use super::settings::VehicleLimits;
use super::units::{Meters, MetersPerSecond, MetersPerSecond2, Seconds};

/// The longitudinal limits the filter checks against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Speed cap (a start above it may keep its speed, never exceed it), m/s.
    pub max_speed: MetersPerSecond,
    /// Largest acceleration, m/s², > 0.
    pub max_accel: MetersPerSecond2,
    /// Largest deceleration (positive), m/s², > 0.
    pub max_decel: MetersPerSecond2,
    /// `Some(n)`: the first step follows the refiner's start model with Bézier pieces of degree
    /// `n` (see the module doc); `None`: a plain double integrator from the start speed.
    pub bezier_degree: Option<u32>,
}

impl Kinematics {
    /// The vehicle's own limits, plain double integrator.
    pub fn of_limits(limits: &VehicleLimits) -> Kinematics {
        Kinematics { max_speed: limits.max_speed_mps, max_accel: limits.max_accel_mps2, max_decel: limits.max_decel_mps2, bezier_degree: None }
    }

    /// The limits the refiner enforces on a vehicle with `limits` and Bézier pieces of degree
    /// `degree`: the speed cap, an acceleration disc of radius `min(max_accel, max_decel)` for
    /// both directions, and its start model (`core::refine`).
    pub fn of_refiner(limits: &VehicleLimits, degree: u32) -> Kinematics {
        let a = limits.max_accel_mps2.min(limits.max_decel_mps2);
        Kinematics { max_speed: limits.max_speed_mps, max_accel: a, max_decel: a, bezier_degree: Some(degree) }
    }
}

/// Where the vehicle is on its path now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlongState {
    /// Distance along the route polyline (the frame of [`GridPath::exact_range`]).
    pub along: Meters,
    /// Speed, m/s (negative values count as 0).
    pub speed: MetersPerSecond,
    /// Longitudinal acceleration, m/s² (used by the refiner's start model only).
    pub accel: MetersPerSecond2,
}

/// What the filter did to one library.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FilterOutcome {
    /// Trajectories dropped as not drivable.
    pub dropped: usize,
    /// No trajectory was drivable: the library was left unchanged.
    pub none_feasible: bool,
}

/// Distance and end speed of a step of `t` seconds from speed `v`, braking at `d` until rest.
fn brake(v: f64, d: f64, t: f64) -> (f64, f64) {
    if v >= d * t {
        (v * t - 0.5 * d * t * t, v - d * t)
    } else {
        (v * v / (2.0 * d), 0.0)
    }
}

/// Distance and end speed of a step of `t` seconds from speed `v`, accelerating at `a` until
/// `cap` (a start above `cap` keeps its speed).
fn accelerate(v: f64, a: f64, cap: f64, t: f64) -> (f64, f64) {
    if v >= cap {
        return (v * t, v);
    }
    let t1 = (cap - v) / a;
    if t1 >= t {
        (v * t + 0.5 * a * t * t, v + a * t)
    } else {
        (v * t1 + 0.5 * a * t1 * t1 + cap * (t - t1), cap)
    }
}

/// The along-route interval the vehicle must be in at a grid time when the plan puts it in cell
/// `i` of `path`: the cell's range widened by `slack` each side; a range shorter than
/// `cell_size` (a cell the route only clips) is first widened to `cell_size` around its middle.
fn cell_interval(path: &GridPath, i: usize, cell_size: f64, slack: f64) -> (f64, f64) {
    let (a, b) = path.exact_range(i);
    let (mut a, mut b) = (a.0, b.0);
    if b - a < cell_size {
        let mid = 0.5 * (a + b);
        a = mid - 0.5 * cell_size;
        b = mid + 0.5 * cell_size;
    }
    (a - slack, b + slack)
}

/// Whether the grid trajectory `traj` (absolute path indices on `path`, `traj[0]` = now) admits
/// a 1-D motion from `start` with `kin`, one grid step lasting `step` (see the module doc).
/// `cell_size` is the grid's cell edge, `slack` the tolerance on every cell's range.
pub fn admits_motion(traj: &[u32], path: &GridPath, start: AlongState, kin: &Kinematics, step: Seconds, cell_size: Meters, slack: Meters) -> bool {
    let t = step.0;
    let (a, d) = (kin.max_accel.0, kin.max_decel.0);
    let v0 = start.speed.0.max(0.0);
    let cap = kin.max_speed.0.max(v0);
    let s0 = start.along.0;
    let (mut lo, mut hi) = (s0, s0);
    let (mut v_lo, mut v_hi) = (v0, v0);
    if traj.iter().any(|&ix| ix as usize >= path.len()) {
        return false;
    }
    for (k, &ix) in traj.iter().enumerate().skip(1) {
        let (ca, cb) = cell_interval(path, ix as usize, cell_size.0, slack.0);
        let (lo_prev, v_hi_prev) = (lo, v_hi);
        let mut a_cap = a;
        match (k, kin.bezier_degree) {
            (1, Some(n)) if n >= 3 => {
                // The refiner's first piece: control points p0 = s0, p1 = s0 + v0 T/n,
                // p2 = p1 + (v0 + a0 T/(n-1)) T/n are fixed by the start state and must lie in the
                // first rectangle (cell x0, or the union of x0 and x1), which is only inflated to
                // contain s0 itself; the other acceleration control points lie in [-d, a].
                let (nf, a0) = (n as f64, start.accel.0);
                let p1 = s0 + v0 * t / nf;
                let p2 = p1 + (v0 + a0 * t / (nf - 1.0)) * t / nf;
                let (ra, rb) = cell_interval(path, traj[0] as usize, cell_size.0, slack.0);
                let (ra, rb) = (ra.min(ca).min(s0), rb.max(cb).max(s0));
                if p1 < ra || p1 > rb || p2 < ra || p2 > rb {
                    return false;
                }
                let (dl, dh, vl, vh) = bezier_first_piece(v0, a0, a, d, cap, n, t);
                lo = (s0 + dl).max(ca);
                hi = (s0 + dh).min(cb);
                v_lo = vl;
                v_hi = vh;
                a_cap = a.max(a0);
            }
            (_, Some(n)) if n >= 3 && v_hi <= REST_SPEED => {
                // At (or all but at) rest at the last grid time: the next piece starts like a
                // start from rest (acceleration 0 at the joint).
                let (_, dh, _, vh) = bezier_first_piece(0.0, 0.0, a, d, cap, n, t);
                lo = lo.max(ca);
                hi = (hi + v_hi * t + dh).min(cb);
                v_lo = 0.0;
                v_hi = (v_hi + vh).min(cap);
            }
            _ => {
                let (dl, vl) = brake(v_lo, d, t);
                let (dh, vh) = accelerate(v_hi, a, cap, t);
                lo = (lo + dl).max(ca);
                hi = (hi + dh).min(cb);
                v_lo = vl;
                v_hi = vh;
            }
        }
        if lo > hi {
            return false;
        }
        // Without reversing, the vehicle covered at most hi - lo_prev in the step: its speed is
        // at most sqrt(v² + 2 a (hi - lo_prev)) (this matters when hi was cut by the cell).
        v_hi = v_hi.min((v_hi_prev * v_hi_prev + 2.0 * a_cap * (hi - lo_prev).max(0.0)).sqrt());
    }
    true
}

/// Speed at or below which a vehicle counts as at rest at a grid time (SUMO's own "waiting"
/// threshold), m/s.
const REST_SPEED: f64 = 0.1;

/// The refiner's first Bézier piece (degree `n`, duration `t`) from speed `v0` and the fixed
/// acceleration `a0`, the other acceleration control points in `[-d, a]`: the least and the
/// largest displacement and end speed. `s(T) = v0 T + T² Σ w_i a_i` with
/// `w_i = (n-1-i)/((n-1) n)` (`Σ w_i = 1/2`), `v(T) = v0 + T (a0 + Σ_{i≥1} a_i)/(n-1)`.
fn bezier_first_piece(v0: f64, a0: f64, a: f64, d: f64, cap: f64, n: u32, t: f64) -> (f64, f64, f64, f64) {
    let nf = n as f64;
    let w0 = 1.0 / nf;
    let dl = v0 * t + t * t * (w0 * a0 - d * (0.5 - w0));
    let dh = (v0 * t + t * t * (w0 * a0 + a * (0.5 - w0))).min(cap * t);
    let vl = (v0 + t * (a0 - d * (nf - 2.0)) / (nf - 1.0)).max(0.0);
    let vh = (v0 + t * (a0 + a * (nf - 2.0)) / (nf - 1.0)).clamp(0.0, cap);
    (dl, dh, vl, vh)
}

/// Keep only the trajectories of `lib` that admit a motion ([`admits_motion`]); if none does,
/// leave `lib` unchanged and report it.
pub fn filter_library(lib: &mut TrajectoryLibrary, path: &GridPath, start: AlongState, kin: &Kinematics, step: Seconds, cell_size: Meters, slack: Meters) -> FilterOutcome {
    let before = lib.len();
    let ok = |t: &[u32]| admits_motion(t, path, start, kin, step, cell_size, slack);
    if !lib.iter().any(ok) {
        return FilterOutcome { dropped: 0, none_feasible: before > 0 };
    }
    let after = lib.retain(ok);
    FilterOutcome { dropped: before - after, none_feasible: false }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::ids::Cell;

    const CELL: f64 = 5.0;

    /// A straight path of `n` cells of 5 m, cell `i` spanning `[5 i, 5 (i + 1)]` m.
    fn straight(n: usize) -> GridPath {
        let cells = (0..n).map(|i| Cell { x: i as i32, y: 0 }).collect();
        let ranges = (0..n).map(|i| (Meters(CELL * i as f64), Meters(CELL * (i + 1) as f64))).collect();
        GridPath::from_parts(cells, ranges).unwrap()
    }

    fn kin() -> Kinematics {
        Kinematics { max_speed: MetersPerSecond(10.0), max_accel: MetersPerSecond2(2.6), max_decel: MetersPerSecond2(2.6), bezier_degree: None }
    }

    fn ok(traj: &[u32], along: f64, speed: f64) -> bool {
        let p = straight(30);
        admits_motion(traj, &p, AlongState { along: Meters(along), speed: MetersPerSecond(speed), accel: MetersPerSecond2::ZERO }, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO)
    }

    #[test]
    fn a_vehicle_at_speed_cannot_hold() {
        // 8 m/s braking at 2.6 m/s² covers 6.7 m in a step: more than a 5 m cell.
        assert!(!ok(&[0, 0, 1, 2, 3, 4], 0.0, 8.0));
        assert!(!ok(&[0, 1, 1, 2, 3, 4], 0.0, 8.0));
        // ... but it can keep going one cell per step (braking to 5 m/s on average).
        assert!(ok(&[0, 1, 2, 3, 4, 5], 0.0, 8.0));
        // Slow enough, holding is fine: 3 m/s stops within 9/5.2 = 1.73 m.
        assert!(ok(&[0, 0, 1, 2, 3, 4], 3.0, 3.0));
    }

    #[test]
    fn from_rest_no_jump_of_two_cells_in_one_step() {
        // From rest a step covers at most 1.3 m.
        assert!(!ok(&[0, 2, 3, 4, 5, 6], 4.9, 0.0));
        // Reaching the next cell needs to be within 1.3 m of it.
        assert!(ok(&[0, 1, 1, 2, 2, 3], 3.8, 0.0));
        assert!(!ok(&[0, 1, 1, 2, 2, 3], 3.6, 0.0));
        // ... and one cell per step from rest is too fast (5.2 m in two steps).
        assert!(!ok(&[0, 1, 2, 3, 4, 5], 3.8, 0.0));
        // Far from the next cell, waiting first is the only way.
        assert!(!ok(&[0, 1, 1, 2, 2, 3], 0.5, 0.0));
        assert!(ok(&[0, 0, 1, 1, 2, 2], 0.5, 0.0));
    }

    #[test]
    fn exact_boundaries() {
        let p = straight(30);
        let k2 = Kinematics { max_speed: MetersPerSecond(10.0), max_accel: MetersPerSecond2(2.0), max_decel: MetersPerSecond2(2.0), bezier_degree: None };
        let go = |traj: &[u32], along: f64, speed: f64, k: &Kinematics, slack: f64| {
            admits_motion(traj, &p, AlongState { along: Meters(along), speed: MetersPerSecond(speed), accel: MetersPerSecond2::ZERO }, k, Seconds(1.0), Meters(CELL), Meters(slack))
        };
        // From rest at 2 m/s², 1 m in the first step: the next cell starts at 5 m.
        assert!(go(&[0, 1], 4.0, 0.0, &k2, 0.0));
        assert!(!go(&[0, 1], 4.0 - 1e-9, 0.0, &k2, 0.0));
        // Braking from 4 m/s at 2 m/s²: 3 m in the first step, 1 m in the second (stopped):
        // holding cell 0 for two steps needs the start at most at 1 m.
        assert!(go(&[0, 0, 0], 1.0, 4.0, &k2, 0.0));
        assert!(!go(&[0, 0, 0], 1.0 + 1e-9, 4.0, &k2, 0.0));
        // The slack widens every range.
        assert!(go(&[0, 0, 0], 1.05, 4.0, &k2, 0.1));
        // Top speed: 10 m/s for a step covers 10 m, no more (acceleration irrelevant).
        let k = Kinematics { max_speed: MetersPerSecond(10.0), max_accel: MetersPerSecond2(100.0), max_decel: MetersPerSecond2(100.0), bezier_degree: None };
        assert!(go(&[0, 2], 0.0, 10.0, &k, 0.0));
        assert!(!go(&[0, 3], 5.0 - 1e-9, 10.0, &k, 0.0));
        assert!(go(&[0, 3], 5.0, 10.0, &k, 0.0));
    }

    #[test]
    fn speed_cap_and_later_steps() {
        // From 8 m/s: after braking for two steps (10.8 m, 2.8 m/s) a third step stops within
        // 1.51 m: holding the third cell needs the start within 2.69 m of the cell start.
        assert!(ok(&[0, 1, 2, 2], 2.6, 8.0));
        assert!(!ok(&[0, 1, 2, 2], 2.8, 8.0));
        // From rest at the end of a cell: wait, then one cell per step is reachable.
        assert!(ok(&[0, 0, 1, 2, 3, 4], 4.0, 0.0));
        // A vehicle above the cap keeps its speed at most: 12 m in a step from 12 m/s.
        assert!(ok(&[0, 2], 0.0, 12.0));
        assert!(!ok(&[0, 3], 2.9, 12.0));
    }

    #[test]
    fn at_rest_at_the_cell_end_hold_then_full_speed_is_dropped() {
        // The refiner's start model (Bézier degree 5): from rest, 0.78 m in the first step and
        // 1.95 m/s; a hold at the very end of a cell keeps the vehicle at rest, and the next two
        // steps then reach 4.03 m < 5 m: "wait, then one cell per step" is not drivable, while
        // "go, wait, go" is.
        let p = straight(30);
        let k = Kinematics { bezier_degree: Some(5), ..kin() };
        let st = AlongState { along: Meters(5.0 - 1e-7), speed: MetersPerSecond(0.0), accel: MetersPerSecond2::ZERO };
        let go = |traj: &[u32]| admits_motion(traj, &p, st, &k, Seconds(1.0), Meters(CELL), Meters::ZERO);
        assert!(!go(&[0, 0, 1, 2, 3, 4]));
        assert!(go(&[0, 1, 1, 2, 3, 4]));
        assert!(go(&[0, 0, 1, 1, 2, 2]));
        // Without the start model (plain double integrator: 5.2 m in two steps) it is kept.
        assert!(ok(&[0, 0, 1, 2, 3, 4], 5.0 - 1e-7, 0.0));
        // In the middle of the cell the hold lets it gain speed first: kept.
        let st = AlongState { along: Meters(2.0), ..st };
        assert!(admits_motion(&[0, 0, 1, 2, 3, 4], &p, st, &k, Seconds(1.0), Meters(CELL), Meters::ZERO));
        // The fixed start control points: creeping at 0.1 m/s with 2.6 m/s² at 1 cm before the
        // end of the cell puts p2 = s0 + 0.04 + 0.13 past it: no hold.
        let st = AlongState { along: Meters(5.0 - 0.01), speed: MetersPerSecond(0.1), accel: MetersPerSecond2(2.6) };
        assert!(!admits_motion(&[0, 0, 1, 1, 2, 2], &p, st, &k, Seconds(1.0), Meters(CELL), Meters::ZERO));
        assert!(admits_motion(&[0, 1, 1, 2, 2, 3], &p, st, &k, Seconds(1.0), Meters(CELL), Meters::ZERO));
    }

    #[test]
    fn filter_keeps_all_when_nothing_passes() {
        let p = straight(30);
        let mut lib = TrajectoryLibrary::generate(0, 29, 2, 6).unwrap();
        assert_eq!(lib.len(), 13);
        let st = AlongState { along: Meters(0.0), speed: MetersPerSecond(8.0), accel: MetersPerSecond2::ZERO };
        let out = filter_library(&mut lib, &p, st, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO);
        // Only the trajectories that advance in the first two steps survive (a hold at the
        // third step is possible: 12.3 m braking, within 15 m).
        assert_eq!(out, FilterOutcome { dropped: 8, none_feasible: false });
        assert!(lib.iter().all(|t| t[..3] == [0, 1, 2]), "{:?}", lib.flat());
        assert_eq!(lib.trajectory(0), &[0, 1, 2, 3, 4, 5]);
        // At 10 m/s in the middle of cell 0 even that one is impossible: unchanged.
        let mut lib = TrajectoryLibrary::generate(0, 29, 2, 6).unwrap();
        let st = AlongState { along: Meters(2.5), speed: MetersPerSecond(10.0), accel: MetersPerSecond2::ZERO };
        let out = filter_library(&mut lib, &p, st, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO);
        assert_eq!(out, FilterOutcome { dropped: 0, none_feasible: true });
        assert_eq!(lib.len(), 13);
    }

    #[test]
    fn the_way_to_stop_is_kept_while_stopping_is_possible() {
        // 3 m/s in the middle of cell 0: stops within 1.73 m, so the slowest trajectory (hold
        // 2 steps, then advance and hold) is kept, and so is everything else here.
        let p = straight(30);
        let mut lib = TrajectoryLibrary::generate(0, 29, 2, 6).unwrap();
        let slowest = lib.trajectory(lib.len() - 1).to_vec();
        let st = AlongState { along: Meters(2.5), speed: MetersPerSecond(3.0), accel: MetersPerSecond2::ZERO };
        let out = filter_library(&mut lib, &p, st, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO);
        assert!(!out.none_feasible);
        assert!(lib.iter().any(|t| t == slowest.as_slice()));
        // A parked path end: the last cell must hold the vehicle, fine from 2 m/s.
        let short = straight(3);
        assert!(admits_motion(&[1, 2, 2, 2], &short, AlongState { along: Meters(7.5), speed: MetersPerSecond(2.0), accel: MetersPerSecond2::ZERO }, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO));
    }

    #[test]
    fn clipped_cells_count_as_whole_cells() {
        // A bridging cell with an empty range at 5 m: treated as [2.5, 7.5].
        let cells = vec![Cell { x: 0, y: 0 }, Cell { x: 1, y: 0 }, Cell { x: 1, y: 1 }];
        let ranges = vec![(Meters(0.0), Meters(5.0)), (Meters(5.0), Meters(5.0)), (Meters(5.0), Meters(10.0))];
        let p = GridPath::from_parts(cells, ranges).unwrap();
        let st = AlongState { along: Meters(1.0), speed: MetersPerSecond(2.0), accel: MetersPerSecond2::ZERO };
        // Holding the clipped cell from 2 m/s: reachable positions [3.23, ...] ∩ [2.5, 7.5].
        assert!(admits_motion(&[0, 1, 1], &p, st, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO));
        // A trajectory past the end of the path is never drivable.
        assert!(!admits_motion(&[0, 5], &p, st, &kin(), Seconds(1.0), Meters(CELL), Meters::ZERO));
    }
}
