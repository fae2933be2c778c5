//! The executed motion of a grid trajectory along its route (beyond the paper; the planner's
//! `motion = "body"`, the default).
//!
//! A vehicle in SUMO (and a lab car behind its tracker) moves along a fixed route, so what it
//! executes is a 1-D motion `s(t)` (`s` = centre's distance along the route). This module turns a
//! grid trajectory of the library into that motion *before* the intersection manager reasons about
//! it, so that the cells the IM checks ([`crate::core::occupancy`]) are computed from the motion
//! the vehicle will really drive — "plan = motion".
//!
//! # Reference (the paper's reading of stays)
//! Grid time `k` is `k · step_s` from now. A grid point that differs from the one before is an
//! *arrival*: the reference is at the middle of that path cell at that time. Repeated grid points
//! are merged into the next move (the paper: "if the trajectory points are the same, they are
//! skipped"): between two arrivals the reference moves linearly, i.e. a stay is a slow-down, not a
//! stop. Trailing stays (no later arrival within the horizon) hold at the last arrival, so every
//! motion ends at rest inside the cells it checked — the receding horizon can always keep the
//! previous plan (the planner's fallback). A trajectory that reaches the last cell of its grid path
//! is leaving the control zone: its reference goes on at `v_max` (no stop).
//!
//! # Tracking
//! A deterministic jerk-limited tracker in sub-steps of `step_s / SUBSTEPS`: desired speed from the
//! reference half a step ahead, capped by the speed from which the vehicle can still stop at the
//! hold point, then a desired acceleration, reached with jerk `≤ max_jerk`; speed stays in
//! `[0, v_max]`, acceleration in `[-max_decel, max_accel]`, the acceleration is continuous (piecewise
//! linear) and the position never goes back. Exact constant-jerk integration in each sub-step. The
//! result need not pass the reference exactly: the occupancy is computed from the motion, not from
//! the grid points, so a lag is checked like everything else.

use super::geometry::{RoutePolyline, SpeedLimit};
use super::settings::VehicleLimits;
use super::units::Meters;

/// Sub-steps of one grid step.
pub const SUBSTEPS: usize = 12;

/// The limits a motion respects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Maximal speed, m/s.
    pub v_max: f64,
    /// Maximal acceleration, m/s².
    pub a_max: f64,
    /// Maximal deceleration (positive), m/s².
    pub d_max: f64,
    /// Maximal jerk (absolute), m/s³.
    pub j_max: f64,
    /// A lower speed limit on a stretch of the route, in *centre* positions along it (SUMO's turn
    /// speed through the junction): the motion keeps it there and brakes for it in time.
    pub cap: Option<SpeedLimit>,
}

impl MotionLimits {
    /// The limits of a vehicle with the planner's jerk limit.
    pub fn of(l: &VehicleLimits, max_jerk: f64) -> MotionLimits {
        MotionLimits { v_max: l.max_speed_mps.0, a_max: l.max_accel_mps2.0, d_max: l.max_decel_mps2.0, j_max: max_jerk, cap: None }
    }

    /// [`MotionLimits::of`] with the route's speed limit ([`RoutePolyline::speed_limit`], front
    /// bumper positions) turned into centre positions.
    pub fn of_route(l: &VehicleLimits, route: &RoutePolyline, max_jerk: f64) -> MotionLimits {
        let half = 0.5 * l.length_m.0;
        let cap = route.speed_limit().filter(|c| c.speed < l.max_speed_mps.0).map(|c| SpeedLimit { from: c.from - Meters(half), to: c.to - Meters(half), ..c });
        MotionLimits { cap, ..Self::of(l, max_jerk) }
    }
}

/// Start state along the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlongStart {
    /// Centre's distance along the route, m.
    pub s: f64,
    /// Speed, m/s (clamped to `[0, v_max]`).
    pub v: f64,
    /// Acceleration, m/s² (clamped to the limits).
    pub a: f64,
}

/// What the reference does after its last anchor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tail {
    /// Hold at the last anchor (stop there).
    Hold,
    /// Go on at this speed (m/s): the vehicle is leaving.
    Continue(f64),
}

/// How a grid trajectory becomes a [`Reference`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefShape {
    /// A vehicle ahead of its current cell's middle keeps that lead ([`Reference::of_grid_with_lead`]).
    pub keep_lead: bool,
    /// Anchored only where a stretch of moves ends ([`Reference::of_grid_even_runs`]).
    pub even_runs: bool,
    /// `Some(v)`: a move takes its along-route length at `v` (m/s; at most one step), a stay a
    /// whole step (`planner.arc_moves`, with `v` the grid speed `cell / step`); `None`: every
    /// grid point is one step.
    pub move_speed: Option<f64>,
}

/// A piecewise-linear reference through `(time, position)` anchors (times from now, s).
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Anchors, times increasing, positions non-decreasing; the first is `(0, s0)`.
    pub anchors: Vec<(f64, f64)>,
    /// After the last anchor.
    pub tail: Tail,
}

impl Reference {
    /// The reference of a grid trajectory (`path_indices`, one per grid point, the first is the
    /// vehicle's current cell) over cell middles `mid(j)`, from `s0`; `last` is the last index of
    /// the grid path (reaching it = leaving, tail at `v_leave`).
    pub fn of_grid(path_indices: &[u32], mid: impl Fn(usize) -> f64, s0: f64, step: f64, last: usize, v_leave: f64) -> Reference {
        Self::of_grid_with_lead(path_indices, mid, s0, step, last, v_leave, false)
    }

    /// [`Reference::of_grid`]; with `keep_lead`, a vehicle ahead of its current cell's middle
    /// keeps that lead at every move but the last (its anchors are `mid + lead`, still inside each
    /// cell: the lead is under half a cell), so the fastest trajectory is one cell per step from
    /// where the vehicle *is* instead of pulling it back to the middles (which cost up to half a
    /// cell per cycle). The last anchor, where a hold would begin, stays at the middle.
    pub fn of_grid_with_lead(path_indices: &[u32], mid: impl Fn(usize) -> f64, s0: f64, step: f64, last: usize, v_leave: f64, keep_lead: bool) -> Reference {
        Self::of_grid_shaped(path_indices, mid, s0, step, last, v_leave, RefShape { keep_lead, even_runs: false, move_speed: None })
    }

    /// [`Reference::of_grid_with_lead`] with `keep_lead`, but anchored only where a stretch of
    /// moves ends (a move followed by a stay, or the last moves) instead of at every cell's middle
    /// at its step, so each stretch, with the stays before it, is driven at one speed: on a turn,
    /// where the route clips some cells for a few centimetres and crosses others diagonally, the
    /// middles are unevenly spaced along the route and "one cell per step" through them is a
    /// brake-and-go (`planner.even_runs`). On a straight path a trajectory without stays before
    /// its moves has the same reference; a stay before a run becomes part of its slow-down.
    pub fn of_grid_even_runs(path_indices: &[u32], mid: impl Fn(usize) -> f64, s0: f64, step: f64, last: usize, v_leave: f64) -> Reference {
        Self::of_grid_shaped(path_indices, mid, s0, step, last, v_leave, RefShape { keep_lead: true, even_runs: true, move_speed: None })
    }

    /// The reference of a grid trajectory in the given [`RefShape`] (the constructors above are
    /// its cases).
    pub fn of_grid_shaped(path_indices: &[u32], mid: impl Fn(usize) -> f64, s0: f64, step: f64, last: usize, v_leave: f64, shape: RefShape) -> Reference {
        let RefShape { keep_lead, even_runs, move_speed } = shape;
        let mut anchors = vec![(0.0, s0)];
        let mut pos = s0;
        let lead = match path_indices.first() {
            Some(&l) if keep_lead => (s0 - mid(l as usize)).max(0.0),
            _ => 0.0,
        };
        let last_move = (1..path_indices.len()).rev().find(|&k| path_indices[k] != path_indices[k - 1]);
        let moves = |k: usize| k < path_indices.len() && path_indices[k] != path_indices[k - 1];
        // Time of grid point `k`: `k` steps, or with a move speed, a whole step per stay and the
        // along-route length at that speed (at most a step) per move.
        let mut t = 0.0;
        for k in 1..path_indices.len() {
            t = match move_speed {
                Some(v) if moves(k) && v > 0.0 => {
                    let len = (mid(path_indices[k] as usize) - mid(path_indices[k - 1] as usize)).max(0.0);
                    t + (len / v).min(step)
                }
                Some(_) => t + step,
                None => k as f64 * step,
            };
            // With even runs, a move is anchored only where a stretch ends (the next step stays,
            // or the trajectory ends) and before the last move (where the lead is given back).
            let inner = moves(k + 1) && Some(k + 1) != last_move;
            if moves(k) && !(even_runs && inner) {
                let extra = if Some(k) == last_move { 0.0 } else { lead };
                pos = pos.max(mid(path_indices[k] as usize) + extra);
                anchors.push((t, pos));
            }
        }
        let end = path_indices.last().copied().unwrap_or(0) as usize;
        let horizon = path_indices.len().saturating_sub(1) as f64 * step;
        if anchors.len() == 1 && horizon > 0.0 {
            // No move at all: creep to the middle of the current cell at most (the hold).
            anchors.push((horizon, s0.max(mid(end))));
        }
        let tail = if end >= last { Tail::Continue(v_leave) } else { Tail::Hold };
        Reference { anchors, tail }
    }

    /// The reference position at time `t` (from now).
    pub fn at(&self, t: f64) -> f64 {
        let mut cursor = self.anchors.partition_point(|x| x.0 <= t);
        self.at_from(t, &mut cursor)
    }

    /// [`Reference::at`] for times that never decrease between calls: `cursor` (start it at 0)
    /// remembers the anchor reached, so a sweep over a motion's samples costs one pass over the
    /// anchors instead of a search per sample. The same numbers as `at`.
    pub fn at_from(&self, t: f64, cursor: &mut usize) -> f64 {
        let a = &self.anchors;
        let (t_last, p_last) = *a.last().expect("a reference has an anchor");
        if t >= t_last {
            return match self.tail {
                Tail::Hold => p_last,
                Tail::Continue(v) => p_last + v * (t - t_last),
            };
        }
        // The first anchor after `t` (at least the second): `partition_point(|x| x.0 <= t)`.
        let mut i = (*cursor).min(a.len());
        while i > 0 && a[i - 1].0 > t {
            i -= 1;
        }
        while i < a.len() && a[i].0 <= t {
            i += 1;
        }
        *cursor = i;
        let i = i.max(1);
        let (t0, p0) = a[i - 1];
        let (t1, p1) = a[i];
        if t1 - t0 <= 1e-12 {
            return p1;
        }
        p0 + (p1 - p0) * (t - t0) / (t1 - t0)
    }

    /// The same reference holding at `p` instead (a later point: see [`track_to_a_middle`]).
    pub fn holding_at(&self, p: f64) -> Reference {
        let mut r = self.clone();
        if let Some(last) = r.anchors.last_mut() {
            last.1 = last.1.max(p);
        }
        r
    }

    /// Where the reference stops for good (`None`: it does not).
    pub fn hold_point(&self) -> Option<f64> {
        match self.tail {
            Tail::Hold => self.anchors.last().map(|a| a.1),
            Tail::Continue(_) => None,
        }
    }
}

/// A motion sampled every `h` seconds from now: position, speed, acceleration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AlongMotion {
    /// Sample period, s.
    pub h: f64,
    /// Samples per grid step.
    pub per_step: usize,
    /// Grid steps of the planning horizon; samples after them (a motion that holds) run on until
    /// it is at rest, and the last step's footprint includes them.
    pub checked_steps: usize,
    /// Centre's distance along the route, m.
    pub s: Vec<f64>,
    /// Speed, m/s.
    pub v: Vec<f64>,
    /// Acceleration, m/s².
    pub a: Vec<f64>,
}

impl AlongMotion {
    /// Grid steps covered.
    pub fn steps(&self) -> usize { (self.s.len().saturating_sub(1)) / self.per_step.max(1) }

    /// Duration, s.
    pub fn duration(&self) -> f64 { self.h * self.s.len().saturating_sub(1) as f64 }

    /// The positions at the start and end of grid step `k` (`[t_k, t_{k+1}]`; the motion is
    /// monotone, so this is its range over the step).
    /// The last checked step's range runs to the end of the samples (rest).
    pub fn step_range(&self, k: usize) -> (f64, f64) {
        let i0 = (k * self.per_step).min(self.s.len() - 1);
        let i1 = if k + 1 >= self.checked_steps { self.s.len() - 1 } else { ((k + 1) * self.per_step).min(self.s.len() - 1) };
        (self.s[i0], self.s[i1])
    }

    /// `(s, v, a)` at time `t` from now (held at the end), between samples with their constant jerk.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let n = self.s.len();
        let u = (t / self.h).max(0.0);
        let i = u.floor() as usize;
        if i + 1 >= n {
            return (self.s[n - 1], self.v[n - 1], self.a[n - 1]);
        }
        // Constant jerk between samples (how `track` integrates): exact between its samples.
        let tau = (u - i as f64) * self.h;
        let j = (self.a[i + 1] - self.a[i]) / self.h;
        let (s0, v0, a0) = (self.s[i], self.v[i], self.a[i]);
        let s = (s0 + v0 * tau + 0.5 * a0 * tau * tau + j * tau * tau * tau / 6.0).clamp(s0.min(self.s[i + 1]), s0.max(self.s[i + 1]));
        (s, (v0 + a0 * tau + 0.5 * j * tau * tau).max(0.0), a0 + j * tau)
    }

    /// `(s, v)` at time `t` from now, also after the samples: held at the end (at rest), or
    /// extrapolated at its final speed when the motion is `leaving` the control zone (goes on).
    pub fn run_on(&self, t: f64, leaving: bool) -> (f64, f64) {
        let d = self.duration();
        if t <= d {
            let (s, v, _) = self.at(t.max(0.0));
            return (s, v);
        }
        let (s, v) = (self.s.last().copied().unwrap_or(0.0), self.v.last().copied().unwrap_or(0.0));
        if leaving && v > 1e-6 {
            (s + v * (t - d), v)
        } else {
            (s, 0.0)
        }
    }

    /// This motion from `shift` seconds on, re-based so that it starts at `s0` (the vehicle's
    /// position now; the offset is the tracking error of the execution, millimetres), checked over
    /// `steps` grid steps: the previous cycle's plan followed on (the planner's fallback). A motion
    /// that ended at rest stays there; one that ended moving (leaving) goes on at its last speed.
    pub fn shifted(&self, shift: f64, s0: f64, steps: usize) -> AlongMotion {
        let h = self.h;
        let (s_at, _, _) = self.at(shift);
        let offset = s0 - s_at;
        let remaining = ((self.duration() - shift) / h).ceil().max(0.0) as usize;
        let n = remaining.max(steps * self.per_step);
        let (last_s, last_v) = (*self.s.last().unwrap_or(&s0), *self.v.last().unwrap_or(&0.0));
        let mut m = AlongMotion { h, per_step: self.per_step, checked_steps: steps, s: Vec::with_capacity(n + 1), v: Vec::with_capacity(n + 1), a: Vec::with_capacity(n + 1) };
        for i in 0..=n {
            let t = shift + h * i as f64;
            let (s, v, a) = if t <= self.duration() { self.at(t) } else { (last_s + last_v * (t - self.duration()), last_v, 0.0) };
            m.s.push(s + offset);
            m.v.push(v);
            m.a.push(a);
        }
        m
    }

    /// The largest |jerk| between samples, m/s³.
    pub fn max_jerk(&self) -> f64 { self.a.windows(2).map(|w| (w[1] - w[0]).abs() / self.h).fold(0.0, f64::max) }
}

/// The jerk-limited motion tracking `r` for `steps` grid steps of `step` seconds (module doc).
///
/// A motion whose reference holds runs on after the horizon until it is at rest (at most the
/// time to brake from `v_max` at half the deceleration plus the jerk ramps), so that the checked
/// footprint of its last step includes where it comes to rest.
pub fn track(start: AlongStart, r: &Reference, step: f64, steps: usize, lim: &MotionLimits) -> AlongMotion {
    let (vmax, amax, dmax, jmax) = (lim.v_max, lim.a_max, lim.d_max, lim.j_max.max(1e-6));
    let run_out = if r.hold_point().is_some() { ((vmax / (0.5 * dmax) + 4.0 * dmax / jmax) / step).ceil() as usize } else { 0 };
    let n = (steps + run_out) * SUBSTEPS;
    let h = step / SUBSTEPS as f64;
    let mut m = AlongMotion { h, per_step: SUBSTEPS, checked_steps: steps, s: Vec::with_capacity(n + 1), v: Vec::with_capacity(n + 1), a: Vec::with_capacity(n + 1) };
    let (mut s, mut v, mut a) = (start.s, start.v.clamp(0.0, vmax), start.a.clamp(-dmax, amax));
    if v <= 1e-9 && a < 0.0 {
        a = 0.0;
    }
    let hold = r.hold_point();
    // Look-ahead of the position law and time constant of the speed law.
    let tau = (0.5 * step).max(2.0 * h);
    let tau_v = (0.25 * step).max(2.0 * h);
    // Braking deceleration the stop cap plans with (margin for the jerk ramps).
    let d_plan = 0.5 * dmax;
    let mut cursor = 0usize;
    m.s.push(s);
    m.v.push(v);
    m.a.push(a);
    for i in 0..n {
        if i >= steps * SUBSTEPS && v <= 1e-9 && a.abs() <= 1e-9 {
            break;
        }
        let t = i as f64 * h;
        let mut v_d = ((r.at_from(t + tau, &mut cursor) - s) / tau).clamp(0.0, vmax);
        // Distance covered while the deceleration ramps in: about v·a/j.
        let ramp = v * (dmax / jmax);
        if let Some(p) = hold {
            let gap = (p - s).max(0.0);
            v_d = v_d.min((2.0 * d_plan * (gap - ramp).max(0.0)).sqrt());
        }
        if let Some(c) = lim.cap {
            if s < c.to.0 {
                let gap = (c.from.0 - s - ramp).max(0.0);
                v_d = v_d.min((c.speed * c.speed + 2.0 * d_plan * gap).sqrt());
            }
        }
        let a_d = ((v_d - v) / tau_v).clamp(-dmax, amax);
        let mut j = ((a_d - a) / h).clamp(-jmax, jmax);
        // Never reverse: with a < 0, keep v ≥ a²/(2j) so the deceleration can be released in time.
        let a_next = a + j * h;
        let v_next = v + a * h + 0.5 * j * h * h;
        if a_next < 0.0 && v_next <= a_next * a_next / (2.0 * jmax) + 1e-12 {
            j = jmax.min((0.0 - a) / h).max(j);
        }
        // Never exceed v_max: with a > 0, keep v + a²/(2j) ≤ v_max.
        let a_next = a + j * h;
        let v_next = v + a * h + 0.5 * j * h * h;
        if a_next > 0.0 && v_next + a_next * a_next / (2.0 * jmax) >= vmax {
            j = (-jmax).max((0.0 - a) / h).min(j);
        }
        let s1 = s + v * h + 0.5 * a * h * h + j * h * h * h / 6.0;
        let v1 = v + a * h + 0.5 * j * h * h;
        let a1 = (a + j * h).clamp(-dmax, amax);
        if v1 < 0.0 {
            // The release came a little late (discrete sub-steps): stop at rest, no reversing.
            s = s.max(s + 0.5 * v * h).max(s);
            v = 0.0;
            a = 0.0;
        } else {
            s = s1.max(s);
            v = v1.min(vmax);
            a = a1;
        }
        m.s.push(s);
        m.v.push(v);
        m.a.push(a);
    }
    m
}

/// [`track`], but a motion that cannot come to rest at its hold point (it runs past it by more
/// than `tol`) is tracked again to the first cell middle (`next_mid(s)`: the middle at or after
/// `s`) at or after where it came to rest, so that vehicles do not end straddling two cells (a
/// car stopped with its bumper in the next cell blocks the vehicles crossing that cell: four of
/// them at the four box entries block each other for good). At most two retries.
pub fn track_to_a_middle(start: AlongStart, r: &Reference, step: f64, steps: usize, lim: &MotionLimits, tol: f64, next_mid: impl Fn(f64) -> Option<f64>) -> AlongMotion {
    let mut m = track(start, r, step, steps, lim);
    let mut r = r.clone();
    for _ in 0..2 {
        let (Some(p), Some(&rest)) = (r.hold_point(), m.s.last()) else { break };
        if rest <= p + tol {
            break;
        }
        let Some(q) = next_mid(rest - tol) else { break };
        if q <= p {
            break;
        }
        r = r.holding_at(q);
        m = track(start, &r, step, steps, lim);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cursor_reads_the_reference_as_at_does() {
        // Stays and moves, a hold tail and a leaving one; times forward (the tracker's sweep),
        // then backward and repeated (the cursor steps back).
        let mid = |ix: usize| 0.3 * ix as f64 + 0.15;
        for (ix, last) in [(vec![2u32, 2, 3, 4, 4, 4, 5, 6, 6], 9usize), (vec![2u32, 3, 4, 5, 6, 7, 8, 9, 9], 9)] {
            let r = Reference::of_grid(&ix, mid, 0.7, 0.3, last, 1.0);
            let mut cursor = 0;
            let ts: Vec<f64> = (0..400).map(|k| k as f64 * 0.0125).chain([3.0, 1.2, 1.2, 0.0, 0.31, 5.0]).collect();
            for t in ts {
                assert_eq!(r.at_from(t, &mut cursor).to_bits(), r.at(t).to_bits(), "t = {t}");
            }
        }
    }

    fn lab() -> MotionLimits { MotionLimits { v_max: 1.0, a_max: 1.0, d_max: 2.0, j_max: 10.0, cap: None } }

    fn check_limits(m: &AlongMotion, lim: &MotionLimits) {
        for w in m.s.windows(2) {
            assert!(w[1] >= w[0] - 1e-12, "reversed: {w:?}");
        }
        for &v in &m.v {
            assert!((-1e-12..=lim.v_max + 1e-9).contains(&v), "speed {v}");
        }
        for &a in &m.a {
            assert!(a >= -lim.d_max - 1e-9 && a <= lim.a_max + 1e-9, "accel {a}");
        }
        // The only jerk above the limit is the release at rest (a → 0 at v = 0).
        let over = m.a.windows(2).zip(m.v.windows(2)).filter(|(a, v)| (a[1] - a[0]).abs() / m.h > lim.j_max + 1e-6 && v[1] > 0.0).count();
        assert_eq!(over, 0, "jerk limit exceeded while moving");
    }

    #[test]
    fn steady_moves_track_the_cell_middles() {
        // One cell (0.3 m) per 0.6 s step, starting at a middle at the reference speed.
        let mid = |j: usize| 0.15 + 0.3 * j as f64;
        let r = Reference::of_grid(&[0, 1, 2, 3, 4, 5], mid, 0.15, 0.6, 20, 1.0);
        let m = track(AlongStart { s: 0.15, v: 0.5, a: 0.0 }, &r, 0.6, 5, &lab());
        check_limits(&m, &lab());
        for k in 1..=5 {
            let (s, _, _) = m.at(0.6 * k as f64);
            assert!((s - mid(k)).abs() < 0.06, "step {k}: {s} vs {}", mid(k));
        }
    }

    #[test]
    fn even_runs_keep_a_straight_reference_and_smooth_a_turn() {
        let straight = |j: usize| 0.15 + 0.3 * j as f64;
        for traj in [&[0u32, 1, 2, 3, 4, 5][..], &[0, 1, 1, 2, 3, 3], &[0, 1, 2, 2, 2, 3], &[2, 3, 4, 4, 4, 4]] {
            let a = Reference::of_grid_with_lead(traj, straight, 0.2 + 0.3 * traj[0] as f64, 0.3, 20, 1.0, true);
            let b = Reference::of_grid_even_runs(traj, straight, 0.2 + 0.3 * traj[0] as f64, 0.3, 20, 1.0);
            for k in 0..=50 {
                let t = 0.03 * k as f64;
                assert!((a.at(t) - b.at(t)).abs() < 1e-9, "{traj:?} at {t}: {} vs {}", a.at(t), b.at(t));
            }
        }
        // A turn: cells 2 and 3 are clipped (a few centimetres of route each).
        let bounds = [0.0, 0.3, 0.6, 0.65, 0.7, 1.0, 1.3, 1.6];
        let turn = |j: usize| 0.5 * (bounds[j] + bounds[j + 1]);
        let traj = [0u32, 1, 2, 3, 4, 5, 6, 6];
        let per_cell = Reference::of_grid_with_lead(&traj, turn, turn(0), 0.3, 20, 1.0, true);
        let even = Reference::of_grid_even_runs(&traj, turn, turn(0), 0.3, 20, 1.0);
        let speeds = |r: &Reference| (1..=6).map(|k| (r.at(0.3 * k as f64) - r.at(0.3 * (k - 1) as f64)) / 0.3).collect::<Vec<_>>();
        let (v1, v2) = (speeds(&per_cell), speeds(&even));
        // Per cell: it crawls through the clipped cells (1/6 of a cell per step); even: one speed
        // up to the last move (anchored on its own, where a lead would be given back).
        assert!(v1.iter().copied().fold(f64::INFINITY, f64::min) < 0.2, "{v1:?}");
        assert!(v2[..5].windows(2).all(|w| (w[0] - w[1]).abs() < 1e-9), "{v2:?}");
        assert!(v2.iter().all(|&v| v > 0.6), "{v2:?}");
        assert!((even.at(1.8) - turn(6)).abs() < 1e-12 && (per_cell.at(1.8) - turn(6)).abs() < 1e-12);
    }

    #[test]
    fn arc_moves_keep_a_straight_reference_and_take_a_turn_at_the_grid_speed() {
        let straight = |j: usize| 0.15 + 0.3 * j as f64;
        let arc = |keep_lead, even_runs| RefShape { keep_lead, even_runs, move_speed: Some(1.0) };
        for traj in [&[0u32, 1, 2, 3, 4, 5][..], &[0, 1, 1, 2, 3, 3], &[0, 0, 1, 2, 2, 3], &[2, 3, 4, 4, 4, 4]] {
            for even in [false, true] {
                let s0 = 0.2 + 0.3 * traj[0] as f64;
                let a = Reference::of_grid_shaped(traj, straight, s0, 0.3, 20, 1.0, RefShape { move_speed: None, ..arc(true, even) });
                let b = Reference::of_grid_shaped(traj, straight, s0, 0.3, 20, 1.0, arc(true, even));
                assert_eq!(a.tail, b.tail);
                assert!(a.anchors.len() == b.anchors.len() && a.anchors.iter().zip(&b.anchors).all(|(x, y)| (x.0 - y.0).abs() < 1e-9 && x.1 == y.1), "{traj:?}, even runs {even}: {a:?} vs {b:?}");
            }
        }
        // A turn: cells 2 and 3 are clipped (5 cm of route each), cell 4 is 30 cm.
        let bounds = [0.0, 0.3, 0.6, 0.65, 0.7, 1.0, 1.3, 1.6];
        let turn = |j: usize| 0.5 * (bounds[j] + bounds[j + 1]);
        let traj = [0u32, 1, 2, 3, 4, 5, 6, 6];
        let grid = Reference::of_grid_even_runs(&traj, turn, turn(0), 0.3, 20, 1.0);
        let fast = Reference::of_grid_shaped(&traj, turn, turn(0), 0.3, 20, 1.0, arc(true, true));
        // Every move at 1 m/s: cell 6's middle (1.3 m from cell 0's) at 1.3 s, not 1.8 s.
        let (t_end, p_end) = *fast.anchors.last().unwrap();
        assert!((p_end - turn(6)).abs() < 1e-12 && (t_end - (turn(6) - turn(0))).abs() < 1e-9, "{fast:?}");
        assert!((grid.anchors.last().unwrap().0 - 1.8).abs() < 1e-9, "{grid:?}");
        let v = (fast.at(1.0) - fast.at(0.5)) / 0.5;
        assert!((v - 1.0).abs() < 1e-9, "{v}");
        // A stay keeps its whole step: 0,0,1,... arrives at cell 1 a step later.
        let stay = Reference::of_grid_shaped(&[0, 0, 1, 2], turn, turn(0), 0.3, 20, 1.0, arc(true, false));
        assert!((stay.anchors[1].0 - 0.6).abs() < 1e-9 && (stay.anchors[2].0 - 0.6 - 0.175).abs() < 1e-9, "{stay:?}");
    }

    #[test]
    fn trailing_stays_end_at_rest_before_the_hold_point() {
        let mid = |j: usize| 0.15 + 0.3 * j as f64;
        let r = Reference::of_grid(&[0, 1, 2, 2, 2, 2], mid, 0.15, 0.6, 20, 1.0);
        let m = track(AlongStart { s: 0.15, v: 0.5, a: 0.0 }, &r, 0.6, 5, &lab());
        check_limits(&m, &lab());
        let end = *m.s.last().unwrap();
        assert!(end <= mid(2) + 1e-9, "overshot the hold point: {end}");
        assert!(*m.v.last().unwrap() < 1e-6, "not at rest: {}", m.v.last().unwrap());
    }

    #[test]
    fn a_stay_in_the_middle_is_a_slow_down_not_a_stop() {
        let mid = |j: usize| 0.15 + 0.3 * j as f64;
        let r = Reference::of_grid(&[0, 1, 1, 2, 3, 4], mid, 0.15, 0.6, 20, 1.0);
        let m = track(AlongStart { s: 0.15, v: 0.5, a: 0.0 }, &r, 0.6, 5, &lab());
        check_limits(&m, &lab());
        // The stay is between grid points 1 and 3.
        let slowest = m.v[SUBSTEPS..3 * SUBSTEPS].iter().copied().fold(f64::INFINITY, f64::min);
        assert!(slowest > 0.05, "stopped: {slowest}");
    }

    #[test]
    fn a_hold_from_speed_brakes_without_reversing() {
        let mid = |j: usize| 0.15 + 0.3 * j as f64;
        let r = Reference::of_grid(&[0, 0, 0, 0, 0, 0], mid, 0.2, 0.6, 20, 1.0);
        let m = track(AlongStart { s: 0.2, v: 1.0, a: 0.5 }, &r, 0.6, 5, &lab());
        check_limits(&m, &lab());
        assert!(*m.v.last().unwrap() < 1e-6);
    }

    #[test]
    fn a_speed_cap_is_kept_on_its_stretch_and_braked_for_in_time() {
        // Road scale: 13.9 m/s, a turn at 7.4 m/s from 40 m to 52 m (centre positions).
        let lim = MotionLimits { v_max: 13.9, a_max: 2.6, d_max: 4.5, j_max: 10.0, cap: Some(SpeedLimit { from: Meters(40.0), to: Meters(52.0), speed: 7.4 }) };
        let mid = |j: usize| 2.5 + 5.0 * j as f64;
        let traj: Vec<u32> = (0..=24).collect();
        let r = Reference::of_grid(&traj, mid, 2.5, 0.36, 24, 13.9);
        let m = track(AlongStart { s: 2.5, v: 13.9, a: 0.0 }, &r, 0.36, 24, &lim);
        check_limits(&m, &lim);
        let on = m.s.iter().zip(&m.v).filter(|(s, _)| (40.0..52.0).contains(*s)).map(|(_, v)| *v).collect::<Vec<_>>();
        assert!(!on.is_empty() && on.iter().all(|&v| v <= 7.4 + 0.05), "{on:?}");
        // It brakes before the stretch (at half the deceleration: 31 m from 13.9 to 7.4 m/s), not
        // earlier than it needs, and drives on after it.
        assert!(m.s.iter().zip(&m.v).all(|(s, v)| *s > 5.0 || *v > 13.0), "braked too early");
        assert!(m.s.last().unwrap() > &52.0 && m.v.last().unwrap() > &7.4);
        // Without the cap the same motion keeps its speed through the stretch.
        let free = track(AlongStart { s: 2.5, v: 13.9, a: 0.0 }, &r, 0.36, 24, &MotionLimits { cap: None, ..lim });
        assert!(free.s.iter().zip(&free.v).any(|(s, v)| (40.0..52.0).contains(s) && *v > 13.0));
    }

    #[test]
    fn leaving_vehicles_do_not_stop() {
        let mid = |j: usize| 0.15 + 0.3 * j as f64;
        let r = Reference::of_grid(&[3, 4, 4, 4, 4, 4], mid, mid(3), 0.6, 4, 1.0);
        let m = track(AlongStart { s: mid(3), v: 0.5, a: 0.0 }, &r, 0.6, 5, &lab());
        check_limits(&m, &lab());
        assert!(*m.v.last().unwrap() > 0.9);
    }

    #[test]
    fn following_a_motion_shifted_reproduces_it() {
        let mid = |j: usize| 0.15 + 0.3 * j as f64;
        let r = Reference::of_grid(&[0, 1, 2, 3, 3, 3], mid, 0.15, 0.6, 20, 1.0);
        let m = track(AlongStart { s: 0.15, v: 0.5, a: 0.0 }, &r, 0.6, 5, &lab());
        let (s, _, _) = m.at(0.6);
        let m2 = m.shifted(0.6, s, 5);
        check_limits(&m2, &lab());
        assert!(*m2.s.last().unwrap() <= *m.s.last().unwrap() + 1e-6, "went past the previous hold point");
    }
}
