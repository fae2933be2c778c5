//! Baseline planners behind one trait, [`Method`], that the closed loop calls exactly like
//! [`Planner::step`]: the same [`Snapshot`] in, a [`MethodPlan`] (a [`Plan`] plus optional
//! explicit speed schedules) out.
//!
//! - [`Planner`] itself (`ce`): the CE manager;
//! - [`fcfs::Fcfs`] (`fcfs`): first-come-first-served reservation (Dresner & Stone's AIM) of the
//!   body footprints of the planner's motions (`core::motion`, `core::occupancy`); communication, no game;
//! - [`ne::NashPlanner`] (`ne`): every vehicle computes a Nash equilibrium of the trajectory game
//!   on its own (iterated best response from its own initial guess) and drives its own part; a
//!   stand-in for the paper's Algames, which is a continuous game solver in Julia;
//! - [`mpc::Mpc`] (`mpc`): observe-then-plan without communication: a right-of-way order every
//!   vehicle computes alike, the second waits before its conflict zone until the first is past it,
//!   a receding-horizon speed QP (Clarabel) per vehicle.
//!
//! SUMO's own junction control (`sumo-*` methods) needs no planner at all and lives in the run
//! loop. All grid baselines share [`GridStage`]: the planner's grid, its cached grid paths and
//! the Alg. 1 libraries with the MNL preferences — the same pieces `Planner::step` uses.

pub mod fcfs;
pub mod mpc;
pub mod ne;

use super::corridor::GridFrame;
use super::geometry::RoutePolyline;
use super::refine::{RefineOptions, Refiner};
use super::grid::{Grid, GridError, GridPath, Projection};
use super::ids::{Cell, VehicleId};
use super::motion::{track, track_to_a_middle, AlongMotion, AlongStart, MotionLimits, Reference};
use super::occupancy::END_TOLERANCE_CELLS;
use super::library::{preferences_into, Preferences, TrajectoryLibrary};
use super::planner::{checked_ids, place_on_path, refine_vehicle, CeReport, Plan, Planner, PlannerError, Snapshot, StageClock, StageTimings, VehiclePlan, VehicleState, VehicleStatus};
use super::sample::{Choice, SafetyReport, SampleKind, SampleVehicle};
use super::settings::{CrossroadGeometry, PlannerSettings};
use super::units::{MetersPerSecond, Seconds};
use std::collections::HashMap;
use std::sync::Arc;

/// An explicit speed schedule for one vehicle: `speeds[k]` is the commanded along-route speed
/// over `[t0 + k·dt, t0 + (k+1)·dt)`, `t0` the plan's time. Methods that plan continuous speeds
/// (MPC) give one; grid methods leave it to the loop to derive speeds from the grid trajectory.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SpeedSchedule {
    /// Sampling step.
    pub dt: Seconds,
    /// Speeds, one per step.
    pub speeds: Vec<MetersPerSecond>,
}

/// Method-specific counters of one cycle (zero when they do not apply).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct MethodDiagnostics {
    /// Conflicting vehicle pairs in the joint profile the vehicles actually execute (same-cell
    /// and swept rule of `core::sample`); for `ne` the cost of vehicles settling on different
    /// equilibria.
    pub executed_conflicts: u32,
    /// Vehicles that hold their cell (no free trajectory / no feasible plan).
    pub holds: u32,
    /// Vehicles whose own computation did not converge or fell back (NE without convergence, MPC
    /// QP failure → braking).
    pub fallbacks: u32,
}

/// The output of one cycle of any method.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodPlan {
    /// The plan, in the planner's shape (grid trajectories of the planned vehicles).
    pub plan: Plan,
    /// One entry per `plan.vehicles` entry: an explicit speed schedule the loop should follow
    /// instead of deriving speeds from the grid trajectory (`None` for grid methods).
    pub speeds: Vec<Option<SpeedSchedule>>,
    /// Method-specific counters.
    pub diagnostics: MethodDiagnostics,
}

/// A planning method the closed loop can run (see the module doc).
pub trait Method {
    /// The method's name as given to `--method`.
    fn name(&self) -> &'static str;
    /// The planner settings it runs with (grid, horizon, period).
    fn settings(&self) -> &PlannerSettings;
    /// One planning cycle.
    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError>;
}

impl Method for Planner {
    fn name(&self) -> &'static str { "ce" }
    fn settings(&self) -> &PlannerSettings { Planner::settings(self) }
    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError> {
        let plan = Planner::step(self, snapshot, clock)?;
        let n = plan.vehicles.len();
        let diagnostics = MethodDiagnostics {
            executed_conflicts: plan.safety.final_conflicts,
            holds: plan.safety.holds,
            fallbacks: u32::from(plan.ce.error.is_some()),
        };
        Ok(MethodPlan { plan, speeds: vec![None; n], diagnostics })
    }
}

/// The planner methods (the IM's and the grid baselines); SUMO's own junction control is not
/// one (it runs no planner).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerMethod {
    /// The CE intersection manager ([`Planner`]).
    Ce,
    /// First come, first served reservation ([`fcfs::Fcfs`]).
    Fcfs,
    /// Nash equilibrium by iterated best response ([`ne::NashPlanner`]).
    Ne,
    /// Observed right of way + speed QP ([`mpc::Mpc`]).
    Mpc,
}

/// Build a planner method.
pub fn build(method: PlannerMethod, settings: PlannerSettings, geometry: CrossroadGeometry, seed: u64) -> Result<Box<dyn Method + Send>, PlannerError> {
    Ok(match method {
        PlannerMethod::Ce => Box::new(Planner::new(settings, geometry)?.with_seed(seed)),
        PlannerMethod::Fcfs => Box::new(fcfs::Fcfs::new(settings, geometry)?),
        PlannerMethod::Ne => Box::new(ne::NashPlanner::new(settings, geometry)?),
        PlannerMethod::Mpc => Box::new(mpc::Mpc::new(settings, geometry, mpc::MpcSettings::default())?),
    })
}

/// One planned vehicle of a [`GridStage`] cycle.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Index into the snapshot (and into the plan's vehicles).
    pub index: usize,
    /// Its grid path.
    pub path: Arc<GridPath>,
    /// Current path index.
    pub l: usize,
    /// Its Alg. 1 library from `l`.
    pub lib: TrajectoryLibrary,
    /// Comfort, efficiency, cost and `p0` of the library.
    pub prefs: Preferences,
    /// Trajectory cells, `horizon` per trajectory.
    pub cells: Vec<Cell>,
    /// Path cells from `l` at each trajectory point (same layout as `cells`).
    pub offsets: Vec<u32>,
}

impl Prepared {
    /// The sampling view of this vehicle with probabilities `p` (for the conflict rules; the
    /// baselines do not use the safety layer, so `rank` is 0).
    pub fn view<'a>(&'a self, v: &VehicleState, p: &'a [f64]) -> SampleVehicle<'a> {
        SampleVehicle { approach: v.approach, p, cells: &self.cells, offsets: &self.offsets, horizon: self.lib.horizon(), rank: 0, foot: None, prefer: None, queue: None }
    }
    /// Cells of trajectory `k` (or of the hold for `None`).
    pub fn trajectory_cells(&self, k: Option<usize>) -> Vec<Cell> {
        let n = self.lib.horizon();
        match k {
            Some(k) => self.cells[k * n..(k + 1) * n].to_vec(),
            None => vec![self.cells[0]; n],
        }
    }
    /// Library indices ordered fastest first: efficiency descending, then earliest progress
    /// (sum of path indices descending: of two trajectories reaching the same cell, the one that
    /// advances first and waits later — a wait first would be replayed at every decision),
    /// then `p0` descending, then index.
    pub fn fastest_first(&self) -> Vec<usize> {
        let e = &self.prefs.efficiency;
        let p = &self.prefs.p0;
        let prog: Vec<u64> = self.lib.iter().map(|t| t.iter().map(|&x| x as u64).sum()).collect();
        let mut o: Vec<usize> = (0..self.lib.len()).collect();
        o.sort_by(|&a, &b| e[b].total_cmp(&e[a]).then(prog[b].cmp(&prog[a])).then(p[b].total_cmp(&p[a])).then(a.cmp(&b)));
        o
    }
}

/// The grid stage shared by the grid baselines: the planner's grid, a per-vehicle grid-path
/// cache and stages 1–2 of `Planner::step` (paths, projection, libraries, preferences).
pub struct GridStage {
    settings: PlannerSettings,
    geometry: CrossroadGeometry,
    grid: Grid,
    paths: HashMap<VehicleId, (Arc<RoutePolyline>, Result<Arc<GridPath>, GridError>)>,
    refiner: Refiner,
    frame: GridFrame,
}

impl GridStage {
    /// Validate the settings (as `Planner::new` does) and build the grid.
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry) -> Result<GridStage, PlannerError> {
        super::planner::validate_inputs(&settings, &geometry)?;
        let grid = Grid::new(&geometry, &settings).map_err(PlannerError::Grid)?;
        let refiner = Refiner::new(&settings, RefineOptions::default()).map_err(|e| PlannerError::Refiner(e.to_string()))?;
        let frame = GridFrame::new(grid.origin(), grid.cell_size()).map_err(|e| PlannerError::Refiner(e.to_string()))?;
        Ok(GridStage { settings, geometry, grid, paths: HashMap::new(), refiner, frame })
    }

    /// The settings.
    pub fn settings(&self) -> &PlannerSettings { &self.settings }
    /// The geometry.
    pub fn geometry(&self) -> &CrossroadGeometry { &self.geometry }
    /// The grid.
    pub fn grid(&self) -> &Grid { &self.grid }

    fn path_for(&mut self, v: &VehicleState) -> Result<Arc<GridPath>, GridError> {
        if let Some((route, path)) = self.paths.get(&v.id) {
            if Arc::ptr_eq(route, &v.route) || **route == *v.route {
                return path.clone();
            }
        }
        let path = self.grid.path_along(&v.route).map(Arc::new);
        self.paths.insert(v.id.clone(), (v.route.clone(), path.clone()));
        path
    }

    /// Check the snapshot, then compute every vehicle's status, path and (if in the grid) its
    /// library and preferences. Returns the plan entries (one per snapshot vehicle, not yet
    /// filled with a trajectory) and the planned vehicles.
    pub fn prepare(&mut self, snapshot: &Snapshot) -> Result<(Vec<VehiclePlan>, Vec<Prepared>), PlannerError> {
        let seen = checked_ids(snapshot)?;
        self.paths.retain(|id, _| seen.contains(id));
        let (m, n) = (self.settings.m, self.settings.horizon_steps);
        let mut out = Vec::with_capacity(snapshot.vehicles.len());
        let mut planned = Vec::new();
        for (i, v) in snapshot.vehicles.iter().enumerate() {
            let mut vp = VehiclePlan::empty(v.id.clone());
            let path = self.path_for(v);
            if let (Some(l), Some(path)) = (place_on_path(&mut vp, path, v.along), vp.path.clone()) {
                let bad = |e: &dyn std::fmt::Display| PlannerError::BadVehicle { id: v.id.clone(), reason: e.to_string() };
                let lib = TrajectoryLibrary::generate(l, path.len() - 1, m, n).map_err(|e| bad(&e))?;
                let mut prefs = Preferences::default();
                preferences_into(&lib, v.preference, self.settings.efficiency_unit, self.settings.cell_size_m, self.settings.epsilon, &mut prefs)
                    .map_err(|e| bad(&e))?;
                let pc = path.cells();
                let cells = lib.flat().iter().map(|&ix| pc[ix as usize]).collect();
                let offsets = lib.flat().iter().map(|&ix| ix - l as u32).collect();
                vp.library_size = lib.len();
                vp.p0 = prefs.p0.clone();
                vp.s = prefs.efficiency.clone();
                planned.push(Prepared { index: i, path, l, lib, prefs, cells, offsets });
            }
            out.push(vp);
        }
        Ok((out, planned))
    }
}

impl GridStage {
    /// Whether `v`'s centre is inside the control zone (within `control_zone_m` of the junction
    /// centre along both axes), the controller's rule for taking a vehicle over (`sumo::cosim`).
    pub fn in_control_zone(&self, v: &VehicleState) -> bool {
        let z = self.geometry.control_zone_m.0;
        v.position.x.0.abs() <= z && v.position.y.0.abs() <= z
    }

    /// Keep only the prepared vehicles inside the control zone; the others' plan entries become
    /// `NotYetInGrid` (before the box) or `LeftGrid` (past it), without a library. The grid reaches
    /// a little beyond the zone, and the controller drives a vehicle by its plan only from the
    /// first cycle that plans it inside the zone: a plan made before is not driven (SUMO's own car
    /// following drives the vehicle until the next cycle), so a method reasoning about what the
    /// vehicles will do must not count on it (measured: an fcfs grant made 0.2 m outside the zone
    /// was driven one planning period late, and the body left its reserved cells).
    pub fn keep_in_zone(&self, snapshot: &Snapshot, out: &mut [VehiclePlan], planned: Vec<Prepared>) -> Vec<Prepared> {
        planned
            .into_iter()
            .filter(|pv| {
                let v = &snapshot.vehicles[pv.index];
                if self.in_control_zone(v) {
                    return true;
                }
                let past = self.box_of(&pv.path).is_none_or(|b| pv.l > b.last);
                let vp = &mut out[pv.index];
                *vp = VehiclePlan { path: vp.path.take(), ..VehiclePlan::empty(v.id.clone()) };
                vp.status = if past { VehicleStatus::LeftGrid } else { VehicleStatus::NotYetInGrid };
                false
            })
            .collect()
    }
}

/// Where a grid path crosses the junction box: its first and last box cell (path indices) and the
/// exact along-route range `[s_in, s_out]` of those cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxSpan {
    /// First path index in the box.
    pub first: usize,
    /// Last path index in the box.
    pub last: usize,
    /// Along-route distance where the path enters the box (exact cell boundary), m.
    pub s_in: f64,
    /// Along-route distance where it leaves the box, m.
    pub s_out: f64,
}

impl GridStage {
    /// The grid frame (cell size and origin) the body rasters use.
    pub fn frame(&self) -> &GridFrame { &self.frame }

    /// Whether a cell is a junction-box cell (its centre inside the box), as the planner reads it.
    pub fn in_box(&self, c: Cell) -> bool {
        let p = self.grid.cell_center(c);
        let h = self.geometry.half_box().0;
        p.x.0.abs() < h && p.y.0.abs() < h
    }

    /// Where `path` crosses the box (`None`: it does not).
    pub fn box_of(&self, path: &GridPath) -> Option<BoxSpan> {
        let cells = path.cells();
        let first = cells.iter().position(|&c| self.in_box(c))?;
        let last = cells.iter().rposition(|&c| self.in_box(c))?;
        Some(BoxSpan { first, last, s_in: path.exact_range(first).0 .0, s_out: path.exact_range(last).1 .0 })
    }

    /// The executed motion of grid trajectory `indices` (absolute path indices, one per grid point,
    /// the first the current cell) of vehicle `v` on `path`, exactly as the planner's body model
    /// builds its options (`core::motion`: reference through the cell middles of the arrivals,
    /// jerk-limited tracking from the vehicle's state, a vehicle that cannot stop at its hold point
    /// goes on to the next cell middle outside the box).
    pub fn body_motion(&self, v: &VehicleState, path: &GridPath, indices: &[u32]) -> AlongMotion {
        let step = self.settings.step_s.0;
        let lim = MotionLimits::of(&v.limits, self.settings.max_jerk_mps3);
        let start = AlongStart { s: v.along.0, v: v.speed.0, a: v.accel.0 };
        let mid = |ix: usize| path.middle(ix);
        let last = path.len().saturating_sub(1);
        let steps = indices.len().saturating_sub(1);
        let span = self.box_of(path).map(|b| (b.first, b.last));
        let next_mid = |x: f64| path.next_middle_outside(x, span);
        let tol = 0.5 * END_TOLERANCE_CELLS * self.settings.cell_size_m.0;
        let r = Reference::of_grid(indices, mid, start.s, step, last, lim.v_max);
        track_to_a_middle(start, &r, step, steps, &lim, tol, next_mid)
    }

    /// The motion of `v` tracking reference `r` (`core::motion::track`) for `steps` grid steps.
    pub fn motion_of_reference(&self, v: &VehicleState, r: &Reference, steps: usize) -> AlongMotion {
        let lim = MotionLimits::of(&v.limits, self.settings.max_jerk_mps3);
        let start = AlongStart { s: v.along.0, v: v.speed.0, a: v.accel.0 };
        track(start, r, self.settings.step_s.0, steps, &lim)
    }

    /// The grid trajectory (absolute path indices at the `n` grid times, never behind `l`; the
    /// last path index once past the path) of a motion on `path`.
    pub fn indices_of_motion(&self, m: &AlongMotion, path: &GridPath, l: usize, n: usize) -> Vec<u32> {
        let step = self.settings.step_s.0;
        let last = path.len().saturating_sub(1);
        (0..n)
            .map(|k| match path.project(super::units::Meters(m.at(k as f64 * step).0)) {
                Projection::At(ix) => ix.max(l) as u32,
                Projection::Before => l as u32,
                Projection::After => last as u32,
            })
            .collect()
    }
}

impl GridStage {
    /// Stage 6 of `Planner::step` for the chosen grid trajectories: each planned vehicle's safety
    /// corridor from its real position and its minimum-jerk refinement from its real state
    /// (braking fallback on QP failure, as in the planner).
    pub fn refine(&mut self, snapshot: &Snapshot, out: &mut [VehiclePlan], planned: &[Prepared]) {
        for pv in planned {
            let v = &snapshot.vehicles[pv.index];
            let vp = &mut out[pv.index];
            refine_vehicle(&mut self.refiner, &self.frame, self.settings.step_s, v, vp);
        }
    }
}

/// Fill a plan entry with the chosen trajectory (library index or hold) of a prepared vehicle;
/// `p` is what the method reports as its distribution (one-hot for deterministic methods).
pub fn fill_choice(vp: &mut VehiclePlan, pv: &Prepared, choice: Choice) {
    let n = pv.lib.horizon();
    vp.chosen = choice.trajectory;
    vp.sample_kind = Some(choice.kind);
    vp.p = one_hot(pv.lib.len(), choice.trajectory);
    match choice.trajectory {
        Some(k) => {
            vp.path_indices = pv.lib.trajectory(k).to_vec();
            vp.trajectory = pv.cells[k * n..(k + 1) * n].to_vec();
        }
        None => {
            vp.path_indices = vec![pv.l as u32; n];
            vp.trajectory = vec![pv.cells[0]; n];
        }
    }
}

/// A one-hot distribution over `k` entries (all zero for `None`).
pub fn one_hot(k: usize, at: Option<usize>) -> Vec<f64> {
    let mut p = vec![0.0; k];
    if let Some(i) = at {
        if i < k {
            p[i] = 1.0;
        }
    }
    p
}

/// The CE report of a method that does not run the CE stage.
pub fn no_ce() -> CeReport {
    CeReport { status: super::ce::CeStatus::FallbackP0, objective_at_p0: 0.0, objective: 0.0, iterations: 0, error: None, preference_moves: 0, preference_yields: 0 }
}

/// A plan of a grid method from its parts: `t_lib` after stages 1–2, `t_decide` after the
/// method's own decision, `t_refine` after refinement.
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(settings: &PlannerSettings, snapshot: &Snapshot, cycle: u64, vehicles: Vec<VehiclePlan>, safety: SafetyReport, t_start: Seconds, t_lib: Seconds, t_decide: Seconds, clock: &dyn StageClock) -> Plan {
    let t_end = clock.now();
    Plan {
        time: snapshot.time,
        cycle,
        seed: 0,
        efficiency_unit: settings.efficiency_unit,
        vehicles,
        risk_points: 0,
        ce: no_ce(),
        safety,
        timings: StageTimings { library: t_lib - t_start, risk: Seconds::ZERO, ce: t_decide - t_lib, sample: Seconds::ZERO, refine: t_end - t_decide, cycle: t_end - t_start },
    }
}

/// A vehicle's committed grid trajectory, driven until the method decides again at the next
/// grid step. Grid methods decide once per grid step (`step_s`) and drive in between: deciding
/// again at the 5 Hz planning rate would replay a trajectory that starts with a one-step stay
/// forever (its first grid step never elapses) — a frozen robot caused by replanning faster
/// than the grid.
#[derive(Debug, Clone)]
pub struct Committed {
    /// Along-route distance when the decision was made.
    pub along: super::units::Meters,
    /// The vehicle's grid path.
    pub path: Arc<GridPath>,
    /// The trajectory's absolute path indices.
    pub indices: Vec<u32>,
    /// Its library index at decision time (`None`: hold).
    pub trajectory: Option<usize>,
    /// How it was chosen.
    pub kind: SampleKind,
}

impl Committed {
    /// The target along-route distance `t` seconds after the decision: from where the vehicle
    /// was to the middle of each path cell of its trajectory at the grid steps (linear in
    /// between, never backwards; the path's last cell is the way out: one cell per step).
    pub fn target(&self, t: f64, step: f64) -> f64 {
        let last = self.path.len().saturating_sub(1);
        let mut beyond = 0.0;
        let mut pts: Vec<f64> = vec![self.along.0];
        for &ix in self.indices.iter().skip(1) {
            let (a, b) = self.path.along_range(ix as usize);
            let mut x = 0.5 * (a.0 + b.0);
            if ix as usize >= last {
                beyond += (b.0 - a.0).max(1e-3);
                x += beyond;
            }
            let prev = pts[pts.len() - 1];
            pts.push(x.max(prev));
        }
        let u = (t / step).max(0.0);
        let k = u.floor() as usize;
        if k + 1 >= pts.len() {
            return pts[pts.len() - 1];
        }
        let f = u - k as f64;
        pts[k] * (1.0 - f) + pts[k + 1] * f
    }

    /// The speed schedule that drives the committed trajectory from `since` seconds after the
    /// decision, from the vehicle's current along-route distance.
    pub fn schedule(&self, since: f64, along: super::units::Meters, v_max: MetersPerSecond, settings: &PlannerSettings) -> SpeedSchedule {
        let step = settings.step_s.0;
        let dt = settings.planning_period_s.0.min(step);
        let n = settings.horizon_steps as usize;
        let horizon = (n.saturating_sub(1)) as f64 * step - since;
        let m = (horizon / dt).ceil().max(1.0) as usize;
        let mut prev = along.0;
        let mut sp = Vec::with_capacity(m);
        for j in 0..m {
            let x = self.target(since + (j + 1) as f64 * dt, step).max(prev);
            let v = ((x - prev) / dt).min(v_max.0);
            sp.push(MetersPerSecond(v));
            prev += v * dt;
        }
        SpeedSchedule { dt: Seconds(dt), speeds: sp }
    }
}

/// Choice helpers.
pub(crate) fn choice(k: Option<usize>, kind: SampleKind) -> Choice { Choice { trajectory: k, kind } }

#[cfg(test)]
pub(crate) mod testutil {
    use super::*;
    use crate::core::settings::{Approach, Preference, Turn, VehicleLimits};
    use crate::core::units::Meters;

    pub struct FakeClock;
    impl StageClock for FakeClock {
        fn now(&self) -> Seconds { Seconds::ZERO }
    }

    /// A lab-scale vehicle `offset` before the box on `approach`, going `turn` at `speed`.
    pub fn vehicle(id: &str, approach: Approach, turn: Turn, offset: f64, speed: f64) -> VehicleState {
        VehicleState::on_crossroad_route(
            VehicleId::new(id),
            &CrossroadGeometry::default(),
            approach,
            turn,
            0,
            Meters(offset),
            MetersPerSecond(speed),
            Preference::default(),
            VehicleLimits::default(),
        )
        .unwrap()
    }

    pub fn snapshot(t: f64, vs: Vec<VehicleState>) -> Snapshot { Snapshot { time: Seconds(t), vehicles: vs } }
}
