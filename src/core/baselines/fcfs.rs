//! First-come-first-served reservation (Dresner & Stone's AIM) on the planner's space-time grid.
//!
//! The IM keeps a reservation table in *absolute* time: each entry is one vehicle occupying one
//! grid cell over a time interval `[from, to]` (seconds). A trajectory of the library planned at
//! time `now` occupies its cell at step `t` at `now + t·step_s`; consecutive steps in one cell
//! merge into one interval. The current cell at `t = 0` is part of it: the cell a vehicle
//! occupies (perhaps longer than planned: SUMO may hold it back) stays reserved. Each cell also
//! reserves, as padding, the previous and next path cell (a car is about a cell long).
//!
//! Two entries of the same cell conflict when their intervals come closer than the planner's
//! safety rule allows (`core::sample`) plus a buffer: vehicles from different approaches may
//! not be in a cell within [`BUFFER_STEPS`] steps of each other (the swept rule is one step;
//! AIM pads reservations with a buffer); vehicles from the same approach may follow cell by
//! cell (gap < half a step is a conflict).
//!
//! As in AIM, the junction box is entered only with a reservation through it, and a reservation,
//! once granted, is the vehicle's until it has cleared the box. Each allocation (once per grid
//! step; in between the vehicles drive their grants):
//! 1. reservations of vehicles whose centre is past the box (or that left) end; of each
//!    vehicle's previous grant only the *committed part* is kept: its entries starting before
//!    `now + step_s`, cut at `now + step_s`;
//! 2. the planned vehicles are served in this order: those past the box (they drive on: SUMO
//!    has them once their body is out), those in the box (centre in a box cell, or front past
//!    the box entry) in the right-of-way order of `core::priority` (the controller guard's: the
//!    two never disagree on who goes first), those holding a reservation in the order it was
//!    granted, then the others in arrival order (the first cycle at which each was in the grid =
//!    its control-zone entry); ties by arrival, then id. Each vehicle requests, in turn: the
//!    continuation of its previous grant (the same cells one allocation later), then its library
//!    trajectories fastest first (efficiency descending, then earliest progress, then `p0`).
//!    The IM grants the first that is *reachable* (every cell within what the vehicle can cover
//!    from its speed with its acceleration and deceleration limits, [`reachable`]: a grid
//!    trajectory out of reach is a reservation the vehicle would miss) and *free* (conflicts with
//!    none of this cycle's earlier grants nor, for a vehicle before the box, anybody's committed
//!    part); a vehicle before the box is granted only trajectories that cross it completely
//!    within the horizon, and gets (or keeps) its reservation with it;
//! 3. a vehicle before the box that gets none *waits*: it drops its reservation if it had one
//!    (only if it can still stop before the box; one that cannot takes any free crossing), and
//!    its grant is a wait trajectory outside the library ([`wait_indices`]): driving on and
//!    braking with [`WAIT_DECEL_FRACTION`] of its deceleration to a wait point with its front
//!    [`WAIT_GAP_FRACTION`] of its length short of the box. Its entries reserve no box cell, not
//!    even as padding: a vehicle waiting at the box edge does not block the box. (Before, the
//!    hold of a vehicle at each of the four box edges padded the box cell in front of it and was
//!    kept from cycle to cycle as committed; every crossing met another's hold and dense traffic
//!    froze.) A vehicle in the box that gets no free trajectory takes any free one, failing that
//!    it holds its cell (granted anyway and counted as a hold: holding is what it physically
//!    does); one past the box takes its fastest reachable trajectory;
//! 4. the grants replace the vehicles' future entries.
//!
//! The loop gets explicit speed schedules (sampled [`SCHEDULE_SUBSTEPS`] times a grid step; the
//! loop tracks their positions): a granted trajectory is driven as fast as the vehicle's limits
//! allow while it can still keep within each later step's reserved cell
//! ([`reservation_schedule`]; a vehicle at rest is never frozen by a trajectory that starts with
//! a stay), a wait trajectory kinematically to the wait point ([`wait_schedule`]).
//!
//! A vehicle with a reservation is therefore never displaced by a later one, and one without
//! never blocks the box; the vehicles in the box are served first and leave it. Deterministic:
//! no randomness at all.

use super::{assemble, choice, fill_choice, Committed, GridStage, MethodDiagnostics, MethodPlan, Method, SpeedSchedule};
use crate::core::grid::GridPath;
use crate::core::ids::{Cell, VehicleId};
use crate::core::planner::{PlannerError, Snapshot, StageClock, VehicleState};
use crate::core::priority::{right_of_way, PriorityKey};
use crate::core::sample::{find_conflicts, SafetyReport, SampleKind, SampleVehicle};
use crate::core::settings::{Approach, CrossroadGeometry, PlannerSettings, VehicleLimits};
use crate::core::units::{Meters, MetersPerSecond, Seconds};
use std::collections::{HashMap, HashSet};

/// One reservation: `vehicle` occupies `cell` during `[from, to]` (simulation seconds).
#[derive(Debug, Clone, PartialEq)]
pub struct Reservation {
    /// The vehicle.
    pub vehicle: VehicleId,
    /// Its approach (the swept rule applies across approaches).
    pub approach: Approach,
    /// The cell.
    pub cell: Cell,
    /// Start of the occupation.
    pub from: Seconds,
    /// End of the occupation.
    pub to: Seconds,
    /// A padding entry (a neighbouring path cell the car's body may cover): checked against
    /// crossing vehicles only.
    pub pad: bool,
}

/// Time buffer between crossing vehicles in one cell, in grid steps: the planner's swept rule
/// (1) plus one step of buffer, as AIM pads reservations: at lab scale a car is as long as a
/// cell and on a left-turn arc its body covers the neighbouring cells, so one step apart is
/// not enough in continuous space.
pub const BUFFER_STEPS: f64 = 2.0;

/// Whether two reservations conflict (see the module doc); `step` is the grid step.
pub fn reservations_conflict(a: &Reservation, b: &Reservation, step: Seconds) -> bool {
    if a.cell != b.cell || a.vehicle == b.vehicle || (a.approach == b.approach && (a.pad || b.pad)) {
        return false;
    }
    let gap = a.from.0.max(b.from.0) - a.to.0.min(b.to.0);
    if a.approach == b.approach {
        gap < 0.5 * step.0
    } else {
        gap <= BUFFER_STEPS * step.0 * (1.0 + 1e-9)
    }
}

/// The entries of a trajectory's cells planned at `now` (its current cell included: a vehicle
/// that is slower than planned is still there).
pub fn entries_of(vehicle: &VehicleId, approach: Approach, cells: &[Cell], now: Seconds, step: Seconds) -> Vec<Reservation> {
    let mut out: Vec<Reservation> = Vec::new();
    for (t, &c) in cells.iter().enumerate() {
        let at = Seconds(now.0 + t as f64 * step.0);
        match out.last_mut() {
            Some(r) if r.cell == c => r.to = at,
            _ => out.push(Reservation { vehicle: vehicle.clone(), approach, cell: c, from: at, to: at, pad: false }),
        }
    }
    out
}

/// The entries of a trajectory given as path indices on `path`: its cells (as [`entries_of`])
/// and, as padding, the previous and next path cell at each step — at lab scale a car is a
/// cell long, so half of it is in a neighbouring cell, and on a left-turn arc its body crosses
/// cells diagonally.
pub fn padded_entries(vehicle: &VehicleId, approach: Approach, path: &[Cell], indices: &[u32], now: Seconds, step: Seconds) -> Vec<Reservation> {
    let cells: Vec<Cell> = indices.iter().map(|&ix| path[ix as usize]).collect();
    let mut out = entries_of(vehicle, approach, &cells, now, step);
    for d in [-1i64, 1] {
        let nb: Vec<Cell> = indices.iter().map(|&ix| path[(ix as i64 + d).clamp(0, path.len() as i64 - 1) as usize]).collect();
        out.extend(entries_of(vehicle, approach, &nb, now, step).into_iter().map(|mut r| {
            r.pad = true;
            r
        }));
    }
    out
}

/// A vehicle without a reservation brakes towards its wait point with this fraction of its
/// maximal deceleration (the rest is the margin for the cycle it learns that it must wait).
pub const WAIT_DECEL_FRACTION: f64 = 0.5;
/// A waiting vehicle stops with its front this far before the box entry, as a fraction of its
/// length (more than the controller guard's body margin of 0.1 length, so that a vehicle waiting
/// at the box edge does not intrude on the guard's body of one crossing in front of it).
pub const WAIT_GAP_FRACTION: f64 = 0.2;
/// Speeds per grid step in the schedules FCFS hands to the loop.
pub const SCHEDULE_SUBSTEPS: usize = 10;
/// Tolerance of the kinematic reachability check, as a fraction of a cell.
pub const REACH_TOLERANCE: f64 = 0.25;

/// The farthest advance (metres) in `t` seconds from speed `v0` accelerating at `a` up to `v_max`.
pub fn max_advance(v0: f64, a: f64, v_max: f64, t: f64) -> f64 {
    let v0 = v0.clamp(0.0, v_max);
    if a <= 0.0 {
        return v0 * t;
    }
    let ta = (v_max - v0) / a;
    if t <= ta {
        v0 * t + 0.5 * a * t * t
    } else {
        v0 * ta + 0.5 * a * ta * ta + v_max * (t - ta)
    }
}

/// The shortest advance (metres) in `t` seconds from speed `v0` braking at `b` to a standstill.
pub fn min_advance(v0: f64, b: f64, t: f64) -> f64 {
    let v0 = v0.max(0.0);
    if b <= 0.0 {
        return v0 * t;
    }
    let ts = v0 / b;
    if t >= ts {
        v0 * v0 / (2.0 * b)
    } else {
        v0 * t - 0.5 * b * t * t
    }
}

/// Whether a grid trajectory (absolute path `indices`, one per grid step, the first the current
/// cell) is kinematically reachable by a vehicle at `along` with `speed` and `limits`: at every
/// step `t` the cell must overlap the along-route interval the vehicle can be in after `t·step`
/// (between braking at its maximal deceleration and accelerating at its maximal acceleration,
/// up to `v_max`), within `tol` metres. The path's last cell is the way out (open-ended).
pub fn reachable(path: &GridPath, indices: &[u32], along: Meters, speed: f64, limits: &VehicleLimits, step: Seconds, tol: f64) -> bool {
    let (a, b, v_max) = (limits.max_accel_mps2.0, limits.max_decel_mps2.0, limits.max_speed_mps.0);
    indices.iter().enumerate().skip(1).all(|(t, &ix)| {
        let tt = t as f64 * step.0;
        let (lo, hi) = (along.0 + min_advance(speed, b, tt), along.0 + max_advance(speed, a, v_max, tt));
        let (c_in, c_out) = path.along_range(ix as usize);
        c_in.0 <= hi + tol && (ix as usize + 1 >= path.len() || c_out.0 >= lo - tol)
    })
}

/// The path index whose cell holds along-route distance `s`, searching from `from` on.
fn index_at(path: &GridPath, s: f64, from: usize) -> usize {
    let mut i = from;
    while i + 1 < path.len() && path.along_range(i + 1).0 .0 <= s {
        i += 1;
    }
    i
}

/// The wait trajectory of a vehicle without a reservation (outside the library): it drives on
/// (accelerating up to `v_max`) and brakes with [`WAIT_DECEL_FRACTION`] of its deceleration so
/// as to stop at `stop` (its centre's along-route distance); the grid cells it is in at the grid
/// steps, never past `last_cell`.
#[allow(clippy::too_many_arguments)]
pub fn wait_indices(path: &GridPath, l: usize, last_cell: usize, along: Meters, speed: f64, limits: &VehicleLimits, stop: Meters, step: Seconds, n: usize) -> Vec<u32> {
    let (a, b, v_max) = (limits.max_accel_mps2.0, limits.max_decel_mps2.0, limits.max_speed_mps.0);
    let bw = WAIT_DECEL_FRACTION * b;
    let sub = 20;
    let dt = step.0 / sub as f64;
    let (mut s, mut v) = (along.0, speed.max(0.0));
    let mut out = Vec::with_capacity(n);
    let mut ix = l;
    for t in 0..n {
        if t > 0 {
            for _ in 0..sub {
                let cap = (2.0 * bw * (stop.0 - s).max(0.0)).sqrt();
                v = (v + a * dt).min(v_max).min(cap).max(v - b * dt).max(0.0);
                s += v * dt;
            }
        }
        ix = index_at(path, s, ix).min(last_cell.max(l));
        out.push(ix as u32);
    }
    out
}

/// The speed schedule of a waiting vehicle at `along` with `speed` (`m` speeds `dt` apart): it
/// accelerates up to `v_max` and brakes with [`WAIT_DECEL_FRACTION`] of its deceleration so as
/// to stop at `stop` — each speed is at most `sqrt(2·b·d)` and `d / dt`, `d` the distance left.
/// Kinematic, not through the cells: a vehicle standing short of its wait point creeps up to it
/// (a grid trajectory from a standstill would start with a stay and replay it).
pub fn wait_schedule(along: Meters, speed: f64, limits: &VehicleLimits, stop: Meters, dt: Seconds, m: usize) -> SpeedSchedule {
    let (a, v_max) = (limits.max_accel_mps2.0, limits.max_speed_mps.0);
    let b = WAIT_DECEL_FRACTION * limits.max_decel_mps2.0;
    let dt_s = dt.0.max(1e-9);
    let (mut s, mut v) = (along.0, speed.max(0.0));
    let mut speeds = Vec::with_capacity(m);
    for _ in 0..m.max(1) {
        let d = (stop.0 - s).max(0.0);
        v = (v + a * dt_s).min(v_max).min((2.0 * b * d).sqrt()).min(d / dt_s).max(0.0);
        s += v * dt_s;
        speeds.push(MetersPerSecond(v));
    }
    SpeedSchedule { dt, speeds }
}

/// The speed schedule that drives a granted grid trajectory (absolute path `indices` planned
/// `since` seconds ago, one per grid step) from the vehicle's current `along` and `speed`: as
/// fast as its limits allow (accelerating up to `v_max`) while it can still be, braking with
/// [`WAIT_DECEL_FRACTION`] of its deceleration, within the reserved cell at every later grid
/// step (its centre at most at the cell's far end; the path's last cell is open; with
/// `before_box = Some((first, stop))`, in a cell before the box entry `first` that is not
/// followed by a box cell at the next step, at most at `stop`: its front stays out of the box
/// until the reservation takes it in). Unlike
/// [`Committed::schedule`] (from cell middle to cell middle), a vehicle standing in its cell is
/// never frozen by a trajectory that starts with a stay: it creeps to the cell's end.
#[allow(clippy::too_many_arguments)]
pub fn reservation_schedule(path: &GridPath, indices: &[u32], before_box: Option<(usize, Meters)>, step: Seconds, since: f64, along: Meters, speed: f64, limits: &VehicleLimits, dt: Seconds, m: usize) -> SpeedSchedule {
    let (a, v_max) = (limits.max_accel_mps2.0, limits.max_speed_mps.0);
    let b = WAIT_DECEL_FRACTION * limits.max_decel_mps2.0;
    let dt_s = dt.0.max(1e-9);
    let n = indices.len();
    // Bounds: (time after the plan, farthest centre position).
    let bounds: Vec<(f64, f64)> = (1..n)
        .filter(|&k| (indices[k] as usize) + 1 < path.len())
        .map(|k| {
            let end = path.along_range(indices[k] as usize).1 .0;
            let outside = |i: usize| before_box.is_some_and(|(first, _)| (indices[i] as usize) < first);
            let end = match before_box {
                Some((_, stop)) if outside(k) && (k + 1 == n || outside(k + 1)) => end.min(stop.0.max(along.0)),
                _ => end,
            };
            (k as f64 * step.0, end)
        })
        .collect();
    // Whether from (s, v) at time tau every bound is still met when braking.
    let ok = |tau: f64, s: f64, v: f64| bounds.iter().all(|&(tk, bk)| s + min_advance(v, b, (tk - tau).max(0.0)) <= bk + 1e-9);
    let (mut s, mut v) = (along.0, speed.max(0.0));
    let mut speeds = Vec::with_capacity(m);
    for j in 0..m.max(1) {
        let tau = since + (j + 1) as f64 * dt_s;
        let hi = (v + a * dt_s).min(v_max).max(0.0);
        let next = if ok(tau, s + hi * dt_s, hi) {
            hi
        } else {
            let (mut lo_v, mut hi_v) = (0.0, hi);
            for _ in 0..30 {
                let mid = 0.5 * (lo_v + hi_v);
                if ok(tau, s + mid * dt_s, mid) {
                    lo_v = mid;
                } else {
                    hi_v = mid;
                }
            }
            lo_v
        };
        v = next;
        s += v * dt_s;
        speeds.push(MetersPerSecond(v));
    }
    SpeedSchedule { dt, speeds }
}

/// Where a vehicle's grant stands with respect to the junction box (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Phase {
    /// Its centre is past the box (or its path has no box cell): it drives on.
    Past,
    /// Its centre is in a box cell or its front is past the box entry: it must leave the box.
    InBox,
    /// It holds a reservation through the box.
    Reserved,
    /// It waits for one.
    Waiting,
}

/// A vehicle's grant as it drives it until the next allocation.
#[derive(Debug, Clone)]
struct Grant {
    committed: Committed,
    /// Its wait point when it has no reservation (centre along-route distance).
    wait: Option<Meters>,
    /// Its first box index and the point before the box its centre keeps to while its grant
    /// does not take it in (see [`reservation_schedule`]).
    before_box: Option<(usize, Meters)>,
}

impl Grant {
    fn schedule(&self, since: f64, v: &VehicleState, settings: &PlannerSettings) -> SpeedSchedule {
        // Over the committed horizon, sampled SCHEDULE_SUBSTEPS times per grid step: the loop
        // tracks the positions, so a coarse schedule would make it rush at a stop point.
        let step = settings.step_s;
        let dt = Seconds(step.0 / SCHEDULE_SUBSTEPS as f64);
        let horizon = (settings.horizon_steps as f64 - 1.0) * step.0 - since;
        let m = (horizon / dt.0).ceil().max(1.0) as usize;
        let c = &self.committed;
        match self.wait {
            Some(stop) => wait_schedule(v.along, v.speed.0, &v.limits, stop, dt, m),
            None => reservation_schedule(&c.path, &c.indices, self.before_box, step, since, v.along, v.speed.0, &v.limits, dt, m),
        }
    }
}

/// The FCFS reservation manager (see the module doc).
pub struct Fcfs {
    stage: GridStage,
    arrivals: HashMap<VehicleId, Seconds>,
    /// Vehicles holding a reservation through the box, with the time it was granted.
    reserved: HashMap<VehicleId, Seconds>,
    table: Vec<Reservation>,
    cycle: u64,
    /// Time of the last allocation and each vehicle's granted trajectory with, for a waiting
    /// vehicle, its wait point (centre along-route distance).
    commit: Option<(Seconds, HashMap<VehicleId, Grant>)>,
}

impl Fcfs {
    /// A manager for a crossroad (validates the settings like `Planner::new`).
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry) -> Result<Fcfs, PlannerError> {
        Ok(Fcfs { stage: GridStage::new(settings, geometry)?, arrivals: HashMap::new(), reserved: HashMap::new(), table: Vec::new(), cycle: 0, commit: None })
    }

    /// The current reservation table.
    pub fn reservations(&self) -> &[Reservation] { &self.table }

    /// The arrival (control-zone entry) time recorded for a vehicle.
    pub fn arrival(&self, id: &VehicleId) -> Option<Seconds> { self.arrivals.get(id).copied() }

    /// When the vehicle's reservation through the box was granted (`None`: it has none, or it
    /// has cleared the box).
    pub fn reserved_since(&self, id: &VehicleId) -> Option<Seconds> { self.reserved.get(id).copied() }
}

impl Method for Fcfs {
    fn name(&self) -> &'static str { "fcfs" }
    fn settings(&self) -> &PlannerSettings { self.stage.settings() }

    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError> {
        let t_start = clock.now();
        let (mut out, planned) = self.stage.prepare(snapshot)?;
        let t_lib = clock.now();
        let now = snapshot.time;
        let step = self.stage.settings().step_s;
        for pv in &planned {
            self.arrivals.entry(snapshot.vehicles[pv.index].id.clone()).or_insert(now);
        }
        let present: HashSet<&VehicleId> = snapshot.vehicles.iter().map(|v| &v.id).collect();
        self.arrivals.retain(|id, _| present.contains(id));
        // Allocate at every grid step (or when a vehicle without a grant appears); in between
        // the vehicles drive their grants.
        let fresh = match &self.commit {
            Some((t, c)) => now.0 - t.0 >= step.0 - 1e-6 || planned.iter().any(|p| !c.contains_key(&snapshot.vehicles[p.index].id)),
            None => true,
        };
        if !fresh {
            let t_decide = clock.now();
            let mut speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
            if let Some((t_plan, commits)) = &self.commit {
                for pv in &planned {
                    let v = &snapshot.vehicles[pv.index];
                    let Some(g) = commits.get(&v.id) else { continue };
                    let c = &g.committed;
                    let vp = &mut out[pv.index];
                    vp.sample_kind = Some(c.kind);
                    vp.p = super::one_hot(pv.lib.len(), None);
                    vp.path_indices = c.indices.clone();
                    vp.trajectory = c.indices.iter().map(|&ix| c.path.cells()[ix as usize]).collect();
                    speeds[pv.index] = Some(g.schedule(now.0 - t_plan.0, v, self.stage.settings()));
                }
            }
            self.stage.refine(snapshot, &mut out, &planned);
            let safety = SafetyReport { enabled: true, ..SafetyReport::default() };
            let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
            self.cycle += 1;
            return Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics::default() });
        }
        let settings = self.stage.settings().clone();
        let n = settings.horizon_steps as usize;
        let h = self.stage.geometry().half_box().0;
        let grid = self.stage.grid();
        let is_box = |c: Cell| {
            let p = grid.cell_center(c);
            p.x.0.abs() < h && p.y.0.abs() < h
        };
        // Each planned vehicle's box cells (first and last path index) and phase.
        let boxes: Vec<Option<(usize, usize)>> = planned
            .iter()
            .map(|pv| {
                let cells = pv.path.cells();
                let first = cells.iter().position(|&c| is_box(c))?;
                let last = cells.iter().rposition(|&c| is_box(c))?;
                Some((first, last))
            })
            .collect();
        // Each vehicle's wait point: its front WAIT_GAP_FRACTION of its length before the box
        // entry (within the cell before the box, never behind the vehicle).
        let stops: Vec<Option<(usize, Meters)>> = planned
            .iter()
            .zip(&boxes)
            .map(|(pv, b)| {
                let (first, _) = (*b)?;
                let v = &snapshot.vehicles[pv.index];
                let entry = pv.path.along_range(first).0 .0;
                let len = v.limits.length_m.0;
                let floor = if first > 0 { pv.path.along_range(first - 1).0 .0 } else { entry };
                Some((first, Meters((entry - 0.5 * len - WAIT_GAP_FRACTION * len).max(floor).max(v.along.0))))
            })
            .collect();
        let phases: Vec<Phase> = planned
            .iter()
            .zip(&boxes)
            .map(|(pv, b)| {
                let v = &snapshot.vehicles[pv.index];
                match *b {
                    None => Phase::Past,
                    Some((_, last)) if pv.l > last => Phase::Past,
                    Some((first, _)) if pv.l >= first || v.along.0 + 0.5 * v.limits.length_m.0 > pv.path.along_range(first).0 .0 => Phase::InBox,
                    Some(_) if self.reserved.contains_key(&v.id) => Phase::Reserved,
                    Some(_) => Phase::Waiting,
                }
            })
            .collect();
        // 1. Reservations end when the vehicle has cleared the box (or left); of the previous
        // grants only the committed part is kept: the entries starting before `now + step_s`,
        // cut at `now + step_s`.
        let planned_ids: HashSet<&VehicleId> = planned.iter().map(|p| &snapshot.vehicles[p.index].id).collect();
        let keep: HashSet<&VehicleId> = planned.iter().zip(&phases).filter(|(_, ph)| **ph != Phase::Past).map(|(p, _)| &snapshot.vehicles[p.index].id).collect();
        self.reserved.retain(|id, _| keep.contains(id));
        let horizon_end = now.0 + step.0;
        self.table.retain(|r| planned_ids.contains(&r.vehicle) && r.to.0 >= now.0 - step.0 && r.from.0 < horizon_end - 1e-9);
        for r in &mut self.table {
            r.to = Seconds(r.to.0.min(horizon_end));
        }
        // 2. Serve: past the box, in the box, reserved (by grant time), then the others, each
        // class in arrival order (ties by id).
        let keys: Vec<PriorityKey<'_>> = planned
            .iter()
            .zip(&boxes)
            .map(|(pv, b)| {
                let v = &snapshot.vehicles[pv.index];
                let entry = b.map_or(Meters(0.0), |(first, _)| pv.path.along_range(first).0);
                PriorityKey::new(&v.id, v.along, v.limits.length_m, entry)
            })
            .collect();
        let mut order: Vec<usize> = (0..planned.len()).collect();
        order.sort_by(|&a, &b| {
            let (va, vb) = (&snapshot.vehicles[planned[a].index], &snapshot.vehicles[planned[b].index]);
            let ra = self.reserved.get(&va.id).map_or(f64::INFINITY, |t| t.0);
            let rb = self.reserved.get(&vb.id).map_or(f64::INFINITY, |t| t.0);
            let (ta, tb) = (self.arrivals[&va.id], self.arrivals[&vb.id]);
            let by_grant = || ra.total_cmp(&rb).then(ta.0.total_cmp(&tb.0)).then_with(|| va.id.cmp(&vb.id));
            match (phases[a], phases[b]) {
                (Phase::InBox, Phase::InBox) => right_of_way(&keys[a], &keys[b]),
                (pa, pb) => pa.cmp(&pb).then_with(by_grant),
            }
        });
        let prev = self.commit.take();
        let mut grants: Vec<Reservation> = Vec::new();
        let mut choices = vec![choice(None, SampleKind::Hold); planned.len()];
        let mut waits: Vec<Option<(Vec<u32>, Meters)>> = vec![None; planned.len()];
        let mut denied_first = 0u32;
        for j in order {
            let pv = &planned[j];
            let v = &snapshot.vehicles[pv.index];
            let speed = v.speed.0;
            // Vehicles in or past the box are checked against this cycle's grants only (the
            // others are served after them and must give way); the others against the committed
            // parts too.
            let committed: &[Reservation] = if matches!(phases[j], Phase::InBox | Phase::Past) { &[] } else { &self.table };
            let free = |ix: &[u32], grants: &[Reservation]| {
                let mine = padded_entries(&v.id, v.approach, pv.path.cells(), ix, now, step);
                !mine.iter().any(|e| committed.iter().chain(grants.iter()).any(|r| reservations_conflict(e, r, step)))
            };
            let reach = |ix: &[u32]| reachable(&pv.path, ix, v.along, speed, &v.limits, step, REACH_TOLERANCE * settings.cell_size_m.0);
            let crosses = |ix: &[u32]| boxes[j].is_none_or(|(_, last)| ix[ix.len() - 1] as usize > last);
            let fastest = pv.fastest_first();
            // The continuation of its previous grant (the same cells, one allocation later).
            let cont: Option<usize> = prev.as_ref().and_then(|(t0, c)| {
                let cm = &c.get(&v.id)?.committed;
                let shift = ((now.0 - t0.0) / step.0).round().max(0.0) as usize;
                if shift == 0 || shift >= n || cm.indices.len() != n {
                    return None;
                }
                fastest.iter().copied().find(|&k| pv.lib.trajectory(k)[..n - shift] == cm.indices[shift..])
            });
            let candidates: Vec<usize> = cont.into_iter().chain(fastest.iter().copied().filter(|&k| Some(k) != cont)).collect();
            let pick = |cond: &dyn Fn(&[u32]) -> bool| candidates.iter().copied().find(|&k| cond(pv.lib.trajectory(k)));
            let mut pick_k: Option<usize>;
            let mut wait = false;
            match phases[j] {
                Phase::Past => {
                    pick_k = pick(&|ix| reach(ix) && free(ix, &grants)).or_else(|| pick(&|ix| reach(ix))).or_else(|| candidates.first().copied());
                }
                Phase::InBox => {
                    pick_k = pick(&|ix| reach(ix) && free(ix, &grants)).or_else(|| pick(&|ix| free(ix, &grants)));
                }
                Phase::Reserved | Phase::Waiting => {
                    pick_k = pick(&|ix| crosses(ix) && reach(ix) && free(ix, &grants));
                    if pick_k.is_none() {
                        let (first, _) = boxes[j].expect("a box");
                        let entry = pv.path.along_range(first).0 .0;
                        let stop_dist = speed * speed / (2.0 * v.limits.max_decel_mps2.0);
                        let can_stop = v.along.0 + 0.5 * v.limits.length_m.0 + stop_dist <= entry;
                        if phases[j] == Phase::Reserved && !can_stop {
                            pick_k = pick(&|ix| crosses(ix) && free(ix, &grants));
                        }
                        wait = pick_k.is_none();
                    }
                }
            }
            let ix: Vec<u32> = if wait {
                // No reservation: drive up to the wait point before the box and stop there.
                self.reserved.remove(&v.id);
                let (first, stop) = stops[j].expect("a box");
                let w = wait_indices(&pv.path, pv.l, first.saturating_sub(1), v.along, speed, &v.limits, stop, step, n);
                waits[j] = Some((w.clone(), stop));
                w
            } else {
                match pick_k {
                    Some(k) => pv.lib.trajectory(k).to_vec(),
                    None => vec![pv.l as u32; n],
                }
            };
            if !wait && phases[j] != Phase::Past && pick_k.is_some() {
                self.reserved.entry(v.id.clone()).or_insert(now);
            }
            let first_choice = candidates.first().copied();
            choices[j] = match pick_k {
                Some(k) if Some(k) == first_choice => choice(Some(k), SampleKind::Sampled),
                Some(k) => {
                    denied_first += 1;
                    choice(Some(k), SampleKind::Override)
                }
                None => {
                    denied_first += 1;
                    choice(None, SampleKind::Hold)
                }
            };
            let mut mine = padded_entries(&v.id, v.approach, pv.path.cells(), &ix, now, step);
            if wait {
                // A waiting vehicle stops before the box: it covers none of its cells.
                mine.retain(|r| !(r.pad && is_box(r.cell)));
            }
            grants.extend(mine);
        }
        // 3. Grants replace the future entries.
        self.table.extend(grants);

        let views: Vec<SampleVehicle<'_>> = planned.iter().map(|p| p.view(&snapshot.vehicles[p.index], &p.prefs.p0)).collect();
        let executed = find_conflicts(&views, &choices).len() as u32;
        let holds = choices.iter().filter(|c| c.kind == SampleKind::Hold).count() as u32;
        let overrides = choices.iter().filter(|c| c.kind == SampleKind::Override).count() as u32;
        let mut unavoidable = 0;
        for a in 0..planned.len() {
            for b in a + 1..planned.len() {
                if planned[a].cells[0] == planned[b].cells[0] {
                    unavoidable += 1;
                }
            }
        }
        let mut commits = HashMap::new();
        let mut speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
        for (((pv, c), w), bb) in planned.iter().zip(&choices).zip(&waits).zip(&stops) {
            fill_choice(&mut out[pv.index], pv, *c);
            if let Some((w, _)) = w {
                out[pv.index].path_indices = w.clone();
                out[pv.index].trajectory = w.iter().map(|&ix| pv.path.cells()[ix as usize]).collect();
            }
            let v = &snapshot.vehicles[pv.index];
            let cm = Committed { along: v.along, path: pv.path.clone(), indices: out[pv.index].path_indices.clone(), trajectory: c.trajectory, kind: c.kind };
            let g = Grant { committed: cm, wait: w.as_ref().map(|(_, s)| *s), before_box: *bb };
            speeds[pv.index] = Some(g.schedule(0.0, v, &settings));
            commits.insert(v.id.clone(), g);
        }
        self.commit = Some((now, commits));
        let safety = SafetyReport {
            enabled: true,
            initial_conflicts: denied_first,
            redraw_rounds: 0,
            changed_vehicles: overrides + holds,
            overrides,
            holds,
            final_conflicts: executed,
            unavoidable,
        };
        let t_decide = clock.now();
        self.stage.refine(snapshot, &mut out, &planned);
        let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
        self.cycle += 1;
        Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics { executed_conflicts: executed, holds, fallbacks: 0 } })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{snapshot, vehicle, FakeClock};
    use super::*;
    use crate::core::settings::Turn;

    fn fcfs() -> Fcfs { Fcfs::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap() }

    #[test]
    fn swept_and_same_cell_rules() {
        let id = |s: &str| VehicleId::new(s);
        let r = |v: &str, a, t0: f64, t1: f64| Reservation { vehicle: id(v), approach: a, cell: Cell::new(3, 3), from: Seconds(t0), to: Seconds(t1), pad: false };
        let st = Seconds(0.6);
        // Crossing vehicles one step apart: swept conflict; two: buffer; three steps apart: free.
        assert!(reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::South, 1.2, 1.2), st));
        assert!(reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::South, 1.8, 1.8), st));
        assert!(!reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::South, 2.4, 2.4), st));
        // Followers on one approach may be one step apart, not in the same step.
        assert!(!reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::West, 1.2, 1.2), st));
        assert!(reservations_conflict(&r("a", Approach::West, 0.6, 1.2), &r("b", Approach::West, 1.2, 1.8), st));
        // A vehicle never conflicts with itself.
        assert!(!reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("a", Approach::South, 0.6, 0.6), st));
    }

    #[test]
    fn earlier_arrival_gets_its_fastest_trajectory_later_one_yields() {
        // The paper's two-vehicle conflict: both fastest trajectories meet in the box.
        let mut f = fcfs();
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5)]);
        let mp = f.step(&s, &FakeClock).unwrap();
        let (w, so) = (&mp.plan.vehicles[0], &mp.plan.vehicles[1]);
        // Same arrival time: tie broken by id, "s" < "w": s goes first with its fastest.
        assert_eq!(so.sample_kind, Some(SampleKind::Sampled));
        assert_eq!(so.chosen, Some(0));
        assert_ne!(w.chosen, Some(0), "w must not get its fastest trajectory");
        // Both granted trajectories are refined like the planner's.
        assert!(w.refinement.is_some() && so.refinement.is_some(), "{:?} {:?}", w.refine_error, so.refine_error);
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
        // Reservations exist and are conflict-free pairwise.
        let t = f.reservations();
        assert!(!t.is_empty());
        for a in t {
            for b in t {
                assert!(!reservations_conflict(a, b, Seconds(0.6)), "{a:?} {b:?}");
            }
        }
        // 0.2 s later (within the grid step): both drive their grants.
        let s2 = snapshot(0.2, vec![vehicle("w", Approach::West, Turn::Straight, 0.35, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.65, 0.5)]);
        let mp2 = f.step(&s2, &FakeClock).unwrap();
        assert_eq!(mp2.plan.vehicles[1].path_indices, mp.plan.vehicles[1].path_indices);
        assert_eq!(mp2.plan.vehicles[0].path_indices, mp.plan.vehicles[0].path_indices);
        assert!(mp2.speeds.iter().all(|s| s.is_some()));
        // Next grid step (w waiting short of the box, s on its reservation): s keeps its
        // reservation and drives on along it (the continuation of its grant).
        let s3 = snapshot(0.6, vec![vehicle("w", Approach::West, Turn::Straight, 0.2, 0.0), vehicle("s", Approach::South, Turn::Straight, 0.45, 0.5)]);
        let mp3 = f.step(&s3, &FakeClock).unwrap();
        assert_eq!(f.reserved_since(&VehicleId::new("s")), Some(Seconds(0.0)));
        assert_eq!(mp3.plan.vehicles[1].path_indices[..5], mp.plan.vehicles[1].path_indices[1..]);
        assert_eq!(mp3.plan.vehicles[1].sample_kind, Some(SampleKind::Sampled));
        assert_eq!(mp3.diagnostics.executed_conflicts, 0);
    }

    #[test]
    fn arrival_order_beats_id_order() {
        let mut f = fcfs();
        // Only w is in the grid at t = 0 (s is outside the control zone).
        let s0 = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 3.0, 0.5)]);
        let mp = f.step(&s0, &FakeClock).unwrap();
        assert_eq!(mp.plan.vehicles[1].status, crate::core::planner::VehicleStatus::NotYetInGrid);
        assert_eq!(f.arrival(&VehicleId::new("w")), Some(Seconds(0.0)));
        let s1 = snapshot(0.2, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5)]);
        let mp = f.step(&s1, &FakeClock).unwrap();
        // w arrived first: it keeps its fastest trajectory although "s" < "w".
        assert_eq!(mp.plan.vehicles[0].chosen, Some(0));
        assert_ne!(mp.plan.vehicles[1].chosen, Some(0));
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
    }

    #[test]
    fn four_crossing_vehicles_get_conflict_free_grants() {
        let mut f = fcfs();
        let s = snapshot(
            0.0,
            vec![
                vehicle("n", Approach::North, Turn::Straight, 0.45, 0.5),
                vehicle("e", Approach::East, Turn::Straight, 0.45, 0.5),
                vehicle("s", Approach::South, Turn::Straight, 0.45, 0.5),
                vehicle("w", Approach::West, Turn::Left, 0.45, 0.5),
            ],
        );
        let mp = f.step(&s, &FakeClock).unwrap();
        assert_eq!(mp.diagnostics.executed_conflicts, 0, "{:?}", mp.plan.safety);
        assert!(mp.plan.safety.initial_conflicts >= 1, "some request must have been denied");
        // The first served (smallest id at equal arrival: "e") got its fastest trajectory.
        assert_eq!(mp.plan.vehicles[1].chosen, Some(0));
    }

    fn standing(id: &str, a: Approach, offset: f64) -> crate::core::planner::VehicleState {
        let mut v = vehicle(id, a, Turn::Straight, offset, 0.0);
        v.speed = crate::core::units::MetersPerSecond(0.0);
        v
    }

    #[test]
    fn kinematic_envelope() {
        // From 1 m/s at 1 m/s² up to 2 m/s: 1 s accelerating (1.5 m), then 2 m/s.
        assert!((max_advance(1.0, 1.0, 2.0, 1.0) - 1.5).abs() < 1e-12);
        assert!((max_advance(1.0, 1.0, 2.0, 2.0) - 3.5).abs() < 1e-12);
        // Braking from 2 m/s at 2 m/s²: standstill after 1 s and 1 m.
        assert!((min_advance(2.0, 2.0, 0.5) - 0.75).abs() < 1e-12);
        assert!((min_advance(2.0, 2.0, 3.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reachability_rejects_jumps_from_a_standstill_and_stays_at_speed() {
        let s = snapshot(0.0, vec![standing("w", Approach::West, 0.9)]);
        let mut f = fcfs();
        let (_, planned) = f.stage.prepare(&s).unwrap();
        let pv = &planned[0];
        let v = &s.vehicles[0];
        let st = f.stage.settings().step_s;
        let l = pv.l as u32;
        // Two cells in the first 0.6 s from a standstill at 1 m/s²: out of reach; a stay is fine.
        assert!(!reachable(&pv.path, &[l, l + 2, l + 4], v.along, 0.0, &v.limits, st, 0.0));
        assert!(reachable(&pv.path, &[l, l, l], v.along, 0.0, &v.limits, st, 0.0));
        // At 1 m/s the vehicle cannot stand still for 1.2 s (it needs 0.25 m to stop).
        assert!(reachable(&pv.path, &[l, l + 2, l + 4], v.along, 1.0, &v.limits, st, 0.0));
    }

    #[test]
    fn wait_schedule_stops_at_the_point_without_overshoot() {
        let lim = VehicleLimits::default();
        let ss = wait_schedule(Meters(0.0), 1.0, &lim, Meters(0.8), Seconds(0.06), 100);
        let (mut s, mut v_prev) = (0.0, 1.0);
        for v in &ss.speeds {
            // Never faster than the limit, never braking harder than the vehicle can (the
            // planned fraction of it but for the last steps' discretisation).
            assert!(v.0 <= lim.max_speed_mps.0 + 1e-12);
            assert!(v_prev - v.0 <= lim.max_decel_mps2.0 * 0.06 + 1e-9, "{v_prev} -> {}", v.0);
            s += v.0 * 0.06;
            v_prev = v.0;
        }
        assert!(s <= 0.8 + 1e-9 && s > 0.75, "stopped at {s}");
        assert!(ss.speeds.last().unwrap().0 < 1e-6);
    }

    #[test]
    fn a_stay_first_does_not_freeze_a_standing_vehicle() {
        // A grid trajectory that starts with a stay, driven from a standstill in the middle of
        // the cell: the cell-middle targets would command 0 for the first step (and the next
        // allocation replays the stay); the reservation schedule creeps to the cell's end.
        let s = snapshot(0.0, vec![standing("w", Approach::West, 1.5)]);
        let mut f = fcfs();
        let (_, planned) = f.stage.prepare(&s).unwrap();
        let pv = &planned[0];
        let v = &s.vehicles[0];
        let st = f.stage.settings().step_s;
        let l = pv.l as u32;
        let ix = [l, l, l + 1, l + 2, l + 3, l + 4];
        let ss = reservation_schedule(&pv.path, &ix, None, st, 0.0, v.along, 0.0, &v.limits, Seconds(0.06), 50);
        let first_step: f64 = ss.speeds.iter().take(10).map(|x| x.0 * 0.06).sum();
        assert!(first_step > 0.0, "frozen");
        // ... but within its cell at the end of the stay.
        assert!(v.along.0 + first_step <= pv.path.along_range(l as usize).1 .0 + 1e-9);
    }

    #[test]
    fn four_standing_at_the_box_edge_do_not_deadlock_and_reservations_persist() {
        // The stall of issue 9: one vehicle standing at each box edge. Before, each one's hold
        // reserved the box cell in front of it (a padding entry) over the whole horizon and kept
        // it as "committed" from cycle to cycle: every crossing met another's hold, nobody moved.
        let mut f = fcfs();
        let vs = || vec![standing("n", Approach::North, 0.2), standing("e", Approach::East, 0.2), standing("s", Approach::South, 0.2), standing("w", Approach::West, 0.2)];
        let mp = f.step(&snapshot(0.0, vs()), &FakeClock).unwrap();
        let crossing: Vec<usize> = (0..4).filter(|&k| mp.plan.vehicles[k].chosen.is_some()).collect();
        assert!(!crossing.is_empty(), "{:?}", mp.plan.vehicles.iter().map(|v| (&v.id, v.sample_kind)).collect::<Vec<_>>());
        let first = mp.plan.vehicles[crossing[0]].id.clone();
        assert!(f.reserved_since(&first).is_some());
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
        // Waiting vehicles reserve no box cell (not even as padding).
        let h = CrossroadGeometry::default().half_box().0;
        let grid = f.stage.grid().clone();
        for r in f.reservations() {
            let p = grid.cell_center(r.cell);
            if p.x.0.abs() < h && p.y.0.abs() < h {
                assert!(f.reserved_since(&r.vehicle).is_some(), "{r:?} in the box without a reservation");
            }
        }
        // The next allocation (nobody has moved: SUMO may lag): the reservation holder keeps a
        // crossing trajectory, and is served before the others.
        for t in [0.6, 1.2, 1.8] {
            let mp = f.step(&snapshot(t, vs()), &FakeClock).unwrap();
            let vp = mp.plan.vehicles.iter().find(|v| v.id == first).unwrap();
            assert!(vp.chosen.is_some(), "t = {t}: {:?} lost its crossing: {:?}", first, vp.path_indices);
            assert_eq!(f.reserved_since(&first), Some(Seconds(0.0)));
            assert_eq!(mp.diagnostics.executed_conflicts, 0);
        }
    }

    #[test]
    fn a_reservation_holder_goes_before_an_earlier_arrival_without_one() {
        let mut f = fcfs();
        // w arrives first but far out; s arrives later at the box edge and gets the box.
        let w0 = vehicle("w", Approach::West, Turn::Straight, 2.0, 0.0);
        f.step(&snapshot(0.0, vec![w0.clone(), vehicle("s", Approach::South, Turn::Straight, 3.0, 0.0)]), &FakeClock).unwrap();
        let mp = f.step(&snapshot(0.6, vec![w0, standing("s", Approach::South, 0.2)]), &FakeClock).unwrap();
        assert!(f.arrival(&VehicleId::new("w")) < f.arrival(&VehicleId::new("s")));
        if f.reserved_since(&VehicleId::new("s")).is_some() {
            // Later, w (still without one) arrives at the edge: s keeps its crossing.
            let s_ix = mp.plan.vehicles[1].path_indices.clone();
            let mp2 = f.step(&snapshot(1.2, vec![standing("w", Approach::West, 0.2), standing("s", Approach::South, 0.2)]), &FakeClock).unwrap();
            assert!(mp2.plan.vehicles[1].chosen.is_some(), "s lost its reservation: {:?} then {:?}", s_ix, mp2.plan.vehicles[1].path_indices);
            assert_eq!(mp2.diagnostics.executed_conflicts, 0);
        } else {
            panic!("s at the box edge with a free box got no reservation");
        }
    }
}
