//! The planner: one entry point, [`Planner::step`], from a [`Snapshot`] of the vehicles to a
//! [`Plan`]. Both adapters (SUMO loop, lab bridge) and the CLI call it.
//!
//! One cycle (paper Sects. III–V, receding horizon of Sect. VI-A-4):
//! 1. *path*: each vehicle's grid path, computed once per vehicle from its route polyline and
//!    cached (recomputed only if the route changes; entries of vehicles that left the snapshot
//!    are dropped); its along-route distance projects onto the path index `l`;
//! 2. *library*: Alg. 1 from `l` (`core::library`); with `commit_box` the committed vehicles'
//!    libraries shrink to their committed trajectory; with `kinematic_filter` the others keep
//!    only the trajectories they can drive from their speed (`core::feasibility`); then with
//!    `commit_box` the others drop the trajectories meeting committed cells; then
//!    comfort/efficiency/MNL `p0`;
//! 3. *risk*: the space-time risk map and the `ce-instance/1` (`core::risk`);
//! 4. *ce*: the CE recommendation `p` (`core::ce`); a solver error falls back to `p0` (status);
//! 5. *sample*: seeded joint sample and the safety layer (`core::sample`);
//! 6. *refine*: each vehicle's sampled grid trajectory becomes a safety corridor
//!    (`core::corridor`, built from the vehicle's real position) and a minimum-jerk Bézier
//!    trajectory from its real state (`core::refine`); a QP failure gives the refiner's braking
//!    fallback (its status), bad input an error string in the vehicle's plan.
//!
//! The core never reads a clock: stage timings come from the injected [`StageClock`]. Vehicles
//! whose along-route distance lies before the grid (not yet in the control zone) or past it
//! (left) are reported but not planned.

use super::ce::{CeInstance, CeOptions, CeSolution, CeSolver, CeStatus, CeVehicle};
use super::corridor::{Corridor, GridFrame};
use super::feasibility::{filter_library, AlongState, FilterOutcome, Kinematics};
use super::refine::{RefineOptions, Refinement, Refiner, StartState};
use super::motion::{track_to_a_middle, AlongMotion, AlongStart, MotionLimits, RefShape, Reference};
use super::occupancy::{BodyRaster, Footprints, END_TOLERANCE_CELLS};
use super::risk::LibraryFootprints;
use super::settings::{MotionModel, Recommendation, ServiceOrder};
use super::ce::efficient::{MoveRules, Preferred};
use super::geometry::{box_entry_along, crossroad_route, GeometryError, RoutePolyline};
use super::grid::{Grid, GridError, GridPath, Projection};
use super::ids::{Cell, VehicleId};
use super::library::{library_size_bound, preferences_into, Preferences, TrajectoryLibrary, MAX_LIBRARY};
use super::risk::{LibraryCells, RiskMap};
use super::priority::{earliest_arrival, precedence_order, priority_order, PriorityKey};
use super::sample::{cycle_rng, sample_profile, Queue, SafetyReport, SampleKind, SampleVehicle};
use super::settings::{Approach, CrossroadGeometry, EfficiencyUnit, InvalidSetting, PlannerSettings, Preference, Turn, VehicleLimits};
use super::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use serde::Serialize;
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

/// A monotonic clock for stage timings, injected by the caller (the binary passes an
/// `Instant`-based one, tests a fake).
pub trait StageClock {
    /// Time since an arbitrary fixed origin.
    fn now(&self) -> Seconds;
}

/// Why the planner could not be built or could not run a cycle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// A setting is out of range.
    #[error("{0}")]
    Invalid(#[from] InvalidSetting),
    /// The grid could not be built.
    #[error("{0}")]
    Grid(GridError),
    /// A vehicle's state is unusable.
    #[error("vehicle {id}: {reason}")]
    BadVehicle {
        /// The vehicle.
        id: VehicleId,
        /// What is wrong.
        reason: String,
    },
    /// The CE solver could not be set up.
    #[error("ce solver: {0}")]
    Solver(String),
    /// The refiner could not be set up.
    #[error("refiner: {0}")]
    Refiner(String),
}

/// One vehicle's state as the adapters observe it.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleState {
    /// Its id.
    pub id: VehicleId,
    /// The arm it comes from.
    pub approach: Approach,
    /// Centre position, world frame.
    pub position: Point2,
    /// Heading (angle from the x axis).
    pub heading: Radians,
    /// Speed.
    pub speed: MetersPerSecond,
    /// Longitudinal acceleration.
    pub accel: MetersPerSecond2,
    /// Distance along its route polyline from the polyline's first point.
    pub along: Meters,
    /// Its route through the junction (world points).
    pub route: Arc<RoutePolyline>,
    /// MNL parameters.
    pub preference: Preference,
    /// Size and dynamic limits.
    pub limits: VehicleLimits,
}

impl VehicleState {
    /// A vehicle on the analytic centreline of `approach`/`turn`/`lane`
    /// ([`crossroad_route`](super::geometry::crossroad_route)), `start_offset` before the edge of
    /// the junction box, heading along the route at `speed` (acceleration 0). This is how
    /// `ceim plan` builds a scenario's initial state.
    #[allow(clippy::too_many_arguments)]
    pub fn on_crossroad_route(
        id: VehicleId,
        geometry: &CrossroadGeometry,
        approach: Approach,
        turn: Turn,
        lane: u32,
        start_offset: Meters,
        speed: MetersPerSecond,
        preference: Preference,
        limits: VehicleLimits,
    ) -> Result<VehicleState, GeometryError> {
        let route = Arc::new(crossroad_route(geometry, approach, turn, lane)?);
        let along = (box_entry_along(geometry) - start_offset).max(Meters::ZERO);
        Ok(VehicleState {
            id,
            approach,
            position: route.point_at(along),
            heading: route.heading_at(along),
            speed,
            accel: MetersPerSecond2::ZERO,
            along,
            route,
            preference,
            limits,
        })
    }
}

/// The vehicles at one instant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Snapshot {
    /// Simulation (or wall) time of the observation.
    pub time: Seconds,
    /// The vehicles.
    pub vehicles: Vec<VehicleState>,
}

impl Snapshot {
    /// A synthetic crossroad snapshot for benchmarks: `n` vehicles spread round-robin over the
    /// four approaches (north, east, south, west), the `r`-th vehicle of an arm `(0.5 + 2r)` cells
    /// before the box (cell centres, two cells apart), turns cycling straight/left/right, lane 0,
    /// speed one cell per step, default preferences and limits.
    pub fn synthetic(geometry: &CrossroadGeometry, settings: &PlannerSettings, n: usize) -> Result<Snapshot, GeometryError> {
        let cell = settings.cell_size_m;
        let mut vehicles = Vec::with_capacity(n);
        for k in 0..n {
            let approach = Approach::ALL[k % 4];
            let rank = k / 4;
            let turn = [Turn::Straight, Turn::Left, Turn::Right][(k + rank) % 3];
            vehicles.push(VehicleState::on_crossroad_route(
                VehicleId::new(format!("{}_{rank}", approach.name())),
                geometry,
                approach,
                turn,
                0,
                cell * (0.5 + 2.0 * rank as f64),
                cell / settings.step_s,
                Preference::default(),
                VehicleLimits::default(),
            )?);
        }
        Ok(Snapshot { time: Seconds::ZERO, vehicles })
    }
}

/// Whether and how a vehicle was planned.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "reason")]
pub enum VehicleStatus {
    /// Planned this cycle.
    Planned,
    /// Its along-route distance is before the grid (not yet in the control zone).
    NotYetInGrid,
    /// It has passed the end of its grid path.
    LeftGrid,
    /// No grid path: the reason.
    NoPath(String),
}

/// The plan of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VehiclePlan {
    /// The vehicle.
    pub id: VehicleId,
    /// Whether it was planned.
    pub status: VehicleStatus,
    /// Its grid path (shared with the planner's cache).
    pub path: Option<Arc<GridPath>>,
    /// Its current path index `l`.
    pub l: Option<usize>,
    /// Number of trajectories in its library.
    pub library_size: usize,
    /// Original MNL probabilities.
    pub p0: Vec<f64>,
    /// Efficiency term `s_n` per trajectory (unit: `Plan::efficiency_unit`).
    pub s: Vec<f64>,
    /// Recommended probabilities (= `p0` when the CE solver fell back).
    pub p: Vec<f64>,
    /// Library index of the sampled trajectory (`None` for the safety layer's hold).
    pub chosen: Option<usize>,
    /// How it was chosen.
    pub sample_kind: Option<SampleKind>,
    /// The sampled grid trajectory: `N` path indices (absolute).
    pub path_indices: Vec<u32>,
    /// The sampled grid trajectory: `N` cells, `t = 0` now.
    pub trajectory: Vec<Cell>,
    /// The refined trajectory in its safety corridor, with the refiner's status (optimal, fast
    /// path or braking fallback); `None` if refinement could not start (see `refine_error`).
    pub refinement: Option<Refinement>,
    /// Why refinement could not start (bad corridor or start state), if so.
    pub refine_error: Option<String>,
    /// What the kinematic feasibility filter did to its library (`None` when the filter is off
    /// or the vehicle was committed by `commit_box`).
    pub kinematic: Option<FilterOutcome>,
    /// The motion along the route it is to execute (`motion = "body"`: the chosen option's
    /// jerk-limited motion, `core::motion`; `None` in the paper reading, which executes
    /// `refinement`). Times from `Plan::time`.
    pub motion: Option<AlongMotion>,
    /// The cells its body covers at each grid step of `motion` (`t = 0` now), as the IM checked
    /// them (`motion = "body"`; empty otherwise).
    pub footprint: Vec<Vec<Cell>>,
    /// Whether its choice is in a conflict the safety layer could not resolve (or that it did not
    /// look for, with the safety layer off).
    pub conflicted: bool,
}

impl VehiclePlan {
    /// A plan entry with no path or trajectory yet (status `Planned`).
    pub fn empty(id: VehicleId) -> VehiclePlan {
        VehiclePlan {
            id,
            status: VehicleStatus::Planned,
            path: None,
            l: None,
            library_size: 0,
            p0: Vec::new(),
            s: Vec::new(),
            p: Vec::new(),
            chosen: None,
            sample_kind: None,
            path_indices: Vec::new(),
            trajectory: Vec::new(),
            refinement: None,
            refine_error: None,
            kinematic: None,
            motion: None,
            footprint: Vec::new(),
            conflicted: false,
        }
    }
}

/// The CE stage's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CeReport {
    /// What the solver reached (`fallback_p0` also when it failed).
    pub status: CeStatus,
    /// Objective `sum_m p^m` at `p0`.
    pub objective_at_p0: f64,
    /// Objective at the recommendation.
    pub objective: f64,
    /// Solver iterations.
    pub iterations: u64,
    /// The solver's error, if it failed.
    pub error: Option<String>,
    /// `recommendation = "preferred"`: vehicles moved to a more preferred trajectory after the
    /// solve (risk not raised, CE constraints kept; `core::ce::efficient`).
    pub preference_moves: usize,
    /// Vehicles that yielded to such moves (`recommendation = "right-of-way"`).
    pub preference_yields: usize,
}

/// Wall time of each stage of a cycle, from the injected clock.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct StageTimings {
    /// Paths, libraries and preferences.
    pub library: Seconds,
    /// Risk map and CE instance.
    pub risk: Seconds,
    /// CE solve.
    pub ce: Seconds,
    /// Sampling and safety layer.
    pub sample: Seconds,
    /// Trajectory refinement.
    pub refine: Seconds,
    /// The whole `step`.
    pub cycle: Seconds,
}

/// The result of one planning cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// Time of the snapshot.
    pub time: Seconds,
    /// Cycle index (0-based; the RNG stream).
    pub cycle: u64,
    /// The seed.
    pub seed: u64,
    /// Unit of `s` in the CE instance.
    pub efficiency_unit: EfficiencyUnit,
    /// One entry per snapshot vehicle, same order.
    pub vehicles: Vec<VehiclePlan>,
    /// Number of risk points in the CE instance.
    pub risk_points: usize,
    /// The CE stage.
    pub ce: CeReport,
    /// The safety layer.
    pub safety: SafetyReport,
    /// Stage timings.
    pub timings: StageTimings,
}

struct CachedPath {
    route: Arc<RoutePolyline>,
    path: Result<Arc<GridPath>, GridError>,
}

/// The planner (see the module doc). Holds the grid, the path cache, reusable buffers and the
/// CE solver.
pub struct Planner {
    settings: PlannerSettings,
    geometry: CrossroadGeometry,
    grid: Grid,
    seed: u64,
    cycle: u64,
    paths: HashMap<VehicleId, CachedPath>,
    solver: CeSolver,
    refiner: Refiner,
    frame: GridFrame,
    libs: Vec<TrajectoryLibrary>,
    prefs: Vec<Preferences>,
    cells: Vec<Vec<Cell>>,
    offsets: Vec<Vec<u32>>,
    risk: RiskMap,
    last_instance: Option<CeInstance>,
    /// Each vehicle's last sampled trajectory (path indices) and its cycle time, for
    /// `commit_box`.
    previous: HashMap<VehicleId, (Seconds, Vec<u32>)>,
    last_committed: Vec<VehicleId>,
    /// Each vehicle's last recommendation for `ce_warm_start`: cycle time, library (flat path
    /// indices), its horizon and `p`.
    recommended: HashMap<VehicleId, Recommended>,
    /// `motion = "body"`: per planned vehicle, the motions of its options
    /// (library, then fallback) and their footprints.
    rasters: Vec<BodyRaster>,
    motions: Vec<Vec<AlongMotion>>,
    foot: Vec<Footprints>,
    /// Each vehicle's executed motion of the last cycle (cycle time, motion): its fallback.
    prev_motion: HashMap<VehicleId, (Seconds, AlongMotion)>,
    /// Scratch: the recommendation without its floor (`floor_draws = false`), one row per vehicle.
    draw_p: Vec<Vec<f64>>,
    /// The preferred-recommendation stage's storage (`recommendation = "preferred"`).
    preferred: Preferred,
}

/// A vehicle's recommendation of the last cycle (`ce_warm_start`).
#[derive(Debug, Clone)]
struct Recommended {
    time: Seconds,
    library: Vec<u32>,
    horizon: usize,
    p: Vec<f64>,
}

/// The warm start of one vehicle from its last recommendation `prev`: after `shift` grid steps a
/// trajectory of the new library `lib` continues an old one when its moves over the first
/// `N - shift` steps are the old one's from step `shift` on; it gets the old trajectories'
/// probability mass, mixed 95/5 with `p0` (every trajectory keeps some mass). `None` when
/// nothing continues (or the shift is a whole horizon).
fn warm_row(prev: &Recommended, shift: usize, lib: &TrajectoryLibrary, p0: &[f64]) -> Option<Vec<f64>> {
    let n = lib.horizon();
    if prev.horizon != n || shift >= n || n == 0 {
        return None;
    }
    let keep = n - shift;
    let mut mass: HashMap<Vec<i64>, f64> = HashMap::with_capacity(prev.p.len());
    for (q, &pq) in prev.library.chunks_exact(n).zip(&prev.p) {
        let key: Vec<i64> = (0..keep).map(|k| i64::from(q[k + shift]) - i64::from(q[shift])).collect();
        *mass.entry(key).or_insert(0.0) += pq;
    }
    // Several new trajectories can continue one old one: they share its mass.
    let keys: Vec<Vec<i64>> = lib.iter().map(|t| (0..keep).map(|k| i64::from(t[k]) - i64::from(t[0])).collect()).collect();
    let mut count: HashMap<&[i64], usize> = HashMap::with_capacity(keys.len());
    for key in &keys {
        *count.entry(key.as_slice()).or_insert(0) += 1;
    }
    let w: Vec<f64> = keys.iter().map(|key| mass.get(key).map_or(0.0, |m| m / count[key.as_slice()] as f64)).collect();
    let total: f64 = w.iter().sum();
    if !(total > 1e-12) || p0.len() != w.len() {
        return None;
    }
    Some(w.iter().zip(p0).map(|(x, q)| 0.95 * x / total + 0.05 * q).collect())
}

/// The checks every planner (CE and the baselines) makes before building its grid: the settings
/// and geometry validate, the largest library (`m`-bonacci of `N`) fits [`MAX_LIBRARY`], and the
/// floor `epsilon` leaves room for a distribution over it.
/// Stage 6 for one vehicle (`motion = "paper"`): its safety corridor from its real position
/// and the minimum-jerk refinement from its real state into `vp` (or the error why not).
pub(crate) fn refine_vehicle(refiner: &mut Refiner, frame: &GridFrame, step: Seconds, v: &VehicleState, vp: &mut VehiclePlan) {
    let start = StartState::from_speed_heading(v.position, v.speed, v.heading, v.accel);
    let refined = Corridor::build(&vp.trajectory, frame, step, v.position)
        .map_err(|e| e.to_string())
        .and_then(|c| refiner.refine(&c, &start, &v.limits).map_err(|e| e.to_string()));
    match refined {
        Ok(r) => vp.refinement = Some(r),
        Err(e) => vp.refine_error = Some(e),
    }
}

/// Check one vehicle of a snapshot: finite numbers and valid limits (one clear error naming it).
fn check_vehicle(v: &VehicleState) -> Result<(), PlannerError> {
    let bad = |reason: &str| Err(PlannerError::BadVehicle { id: v.id.clone(), reason: reason.to_string() });
    if !(v.position.x.is_finite() && v.position.y.is_finite()) {
        return bad("position is not finite");
    }
    if !v.along.is_finite() {
        return bad("along-route distance is not finite");
    }
    if !(v.speed.is_finite() && v.heading.is_finite() && v.accel.is_finite()) {
        return bad("speed, heading or acceleration is not finite");
    }
    if !(v.preference.alpha.is_finite() && v.preference.beta.is_finite()) {
        return bad("preference alpha/beta is not finite");
    }
    v.limits.validate("limits").map_err(|e| PlannerError::BadVehicle { id: v.id.clone(), reason: e.to_string() })
}

/// Check every vehicle of a snapshot ([`check_vehicle`]) and that no id repeats; the set of ids.
/// The opening of every planning cycle (the CE planner's and the grid baselines').
pub(crate) fn checked_ids(snapshot: &Snapshot) -> Result<HashSet<&VehicleId>, PlannerError> {
    let mut seen = HashSet::with_capacity(snapshot.vehicles.len());
    for v in &snapshot.vehicles {
        check_vehicle(v)?;
        if !seen.insert(&v.id) {
            return Err(PlannerError::BadVehicle { id: v.id.clone(), reason: "duplicate id in snapshot".into() });
        }
    }
    Ok(seen)
}

/// Place a vehicle on its grid path (or say why it has none): sets `vp.status`, `vp.l` and
/// `vp.path`; the path index when the vehicle is in the grid.
pub(crate) fn place_on_path(vp: &mut VehiclePlan, path: Result<Arc<GridPath>, GridError>, along: Meters) -> Option<usize> {
    match path {
        Err(e) => {
            vp.status = VehicleStatus::NoPath(e.to_string());
            None
        }
        Ok(path) => {
            let l = match path.project(along) {
                Projection::Before => {
                    vp.status = VehicleStatus::NotYetInGrid;
                    None
                }
                Projection::After => {
                    vp.status = VehicleStatus::LeftGrid;
                    None
                }
                Projection::At(l) => Some(l),
            };
            vp.l = l;
            vp.path = Some(path);
            l
        }
    }
}

pub fn validate_inputs(settings: &PlannerSettings, geometry: &CrossroadGeometry) -> Result<(), PlannerError> {
    settings.validate("planner")?;
    geometry.validate("geometry")?;
    let k = library_size_bound(settings.m, settings.horizon_steps);
    if k > MAX_LIBRARY {
        return Err(InvalidSetting::new("planner.horizon_steps", format!("library of {k} trajectories exceeds {MAX_LIBRARY}; lower m or horizon_steps")).into());
    }
    if k > 1 && k as f64 * settings.epsilon >= 1.0 {
        return Err(InvalidSetting::new("planner.epsilon", format!("{k} trajectories * epsilon >= 1")).into());
    }
    Ok(())
}

impl Planner {
    /// A planner for a crossroad. Validates the settings, builds the grid, checks that the
    /// largest library (`m`-bonacci of `N`) fits [`MAX_LIBRARY`] and the floor `epsilon`.
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry) -> Result<Planner, PlannerError> {
        validate_inputs(&settings, &geometry)?;
        let grid = Grid::new(&geometry, &settings).map_err(PlannerError::Grid)?;
        let work_budget = if settings.ce_budget == 0 { u64::MAX } else { settings.ce_budget };
        let solver = CeSolver::new(CeOptions { work_budget, ..CeOptions::default() }).map_err(|e| PlannerError::Solver(e.to_string()))?;
        let refiner = Refiner::new(&settings, RefineOptions::default()).map_err(|e| PlannerError::Refiner(e.to_string()))?;
        let frame = GridFrame::new(grid.origin(), grid.cell_size()).map_err(|e| PlannerError::Refiner(e.to_string()))?;
        Ok(Planner {
            settings,
            geometry,
            grid,
            seed: 0,
            cycle: 0,
            paths: HashMap::new(),
            solver,
            refiner,
            frame,
            libs: Vec::new(),
            prefs: Vec::new(),
            cells: Vec::new(),
            offsets: Vec::new(),
            risk: RiskMap::default(),
            last_instance: None,
            previous: HashMap::new(),
            last_committed: Vec::new(),
            recommended: HashMap::new(),
            rasters: Vec::new(),
            motions: Vec::new(),
            draw_p: Vec::new(),
            foot: Vec::new(),
            prev_motion: HashMap::new(),
            preferred: Preferred::default(),
        })
    }

    /// Set the sampling seed (the scenario seed); cycle `c` samples with `cycle_rng(seed, c)`.
    pub fn with_seed(mut self, seed: u64) -> Planner {
        self.seed = seed;
        self
    }

    /// The settings.
    pub fn settings(&self) -> &PlannerSettings { &self.settings }

    /// The crossroad geometry.
    pub fn geometry(&self) -> &CrossroadGeometry { &self.geometry }

    /// The grid.
    pub fn grid(&self) -> &Grid { &self.grid }

    /// The next cycle's index.
    pub fn cycle(&self) -> u64 { self.cycle }

    /// The CE instance of the last cycle (for inspection and `solve-ce` dumps).
    pub fn last_instance(&self) -> Option<&CeInstance> { self.last_instance.as_ref() }

    /// The vehicles whose previous plan was committed in the last cycle (`commit_box`).
    pub fn last_committed(&self) -> &[VehicleId] { &self.last_committed }

    /// Whether grid cell `c` lies in the junction box.
    fn in_box(&self, c: Cell) -> bool {
        let p = self.grid.cell_center(c);
        let h = self.geometry.half_box().0;
        p.x.0.abs() < h && p.y.0.abs() < h
    }

    /// A path's junction-box cells (first and last path index) and where the box begins and
    /// ends along the route (exact cell transitions); `None` if the path has no box cell.
    fn box_span(&self, path: &GridPath) -> Option<((usize, usize), (f64, f64))> {
        let b0 = (0..path.len()).find(|&ix| self.in_box(path.cells()[ix]))?;
        let b1 = (0..path.len()).rfind(|&ix| self.in_box(path.cells()[ix]))?;
        Some(((b0, b1), (path.exact_range(b0).0 .0, path.exact_range(b1).1 .0)))
    }

    /// Whole grid steps from `then` to `now` (rounded; 0 if `now` is earlier).
    fn steps_since(&self, then: Seconds, now: Seconds) -> usize { ((now.0 - then.0) / self.settings.step_s.0).round().max(0.0) as usize }

    /// The committed trajectory of a vehicle at path index `l` now (`commit_box`): its previous
    /// sampled trajectory shifted by the grid steps elapsed, re-anchored at `l` and extended by
    /// advancing one cell per step; `None` when it is not committed (no previous plan, neither in
    /// the box now nor entering it at the next step by that plan).
    fn committed_trajectory(&self, id: &VehicleId, now: Seconds, path: &GridPath, l: usize, n: usize) -> Option<Vec<u32>> {
        let (t0, prev) = self.previous.get(id)?;
        let shift = self.steps_since(*t0, now);
        if shift >= prev.len().min(n) {
            return None;
        }
        let last = path.len().checked_sub(1)? as i64;
        let off = l as i64 - i64::from(prev[shift]);
        let mut traj: Vec<u32> = Vec::with_capacity(n);
        for k in 0..n {
            let ix = match prev.get(shift + k) {
                Some(&p) => (i64::from(p) + off).clamp(0, last),
                None => (i64::from(traj[k - 1]) + 1).min(last),
            };
            traj.push(ix as u32);
        }
        let cells = path.cells();
        let now_in = self.in_box(cells[l]);
        let next_in = traj.get(1).is_some_and(|&i| self.in_box(cells[i as usize]));
        (now_in || next_in).then_some(traj)
    }

    /// The cached grid path of a vehicle, computing it if needed.
    fn path_for(&mut self, v: &VehicleState) -> Result<Arc<GridPath>, GridError> {
        if let Some(c) = self.paths.get(&v.id) {
            if Arc::ptr_eq(&c.route, &v.route) || *c.route == *v.route {
                return c.path.clone();
            }
        }
        let path = self.grid.path_along(&v.route).map(Arc::new);
        self.paths.insert(v.id.clone(), CachedPath { route: v.route.clone(), path: path.clone() });
        path
    }

    /// One planning cycle (see the module doc).
    pub fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<Plan, PlannerError> {
        let t_start = clock.now();
        let seen = checked_ids(snapshot)?;
        self.paths.retain(|id, _| seen.contains(id));

        // 1–2. Paths, projections, libraries, preferences.
        let (m, n) = (self.settings.m, self.settings.horizon_steps);
        let mut out: Vec<VehiclePlan> = Vec::with_capacity(snapshot.vehicles.len());
        let mut planned: Vec<usize> = Vec::new(); // indices into snapshot / out
        for v in &snapshot.vehicles {
            let mut vp = VehiclePlan::empty(v.id.clone());
            let path = self.path_for(v);
            if place_on_path(&mut vp, path, v.along).is_some() {
                planned.push(out.len());
            }
            out.push(vp);
        }
        let k = planned.len();
        self.libs.resize_with(k.max(self.libs.len()), TrajectoryLibrary::default);
        self.prefs.resize_with(k.max(self.prefs.len()), Preferences::default);
        self.cells.resize_with(k.max(self.cells.len()), Vec::new);
        self.offsets.resize_with(k.max(self.offsets.len()), Vec::new);
        for (j, &i) in planned.iter().enumerate() {
            let v = &snapshot.vehicles[i];
            let vp = &out[i];
            let (Some(path), Some(l)) = (vp.path.as_ref(), vp.l) else { continue };
            self.libs[j].regenerate(l, path.len() - 1, m, n).map_err(|e| PlannerError::BadVehicle { id: v.id.clone(), reason: e.to_string() })?;
        }
        if self.settings.clear_box && self.settings.motion == MotionModel::Body {
            self.extend_through_box(snapshot, &out, &planned);
        }
        let fixed = if self.settings.commit_box { self.select_committed(snapshot, &out, &planned) } else { Vec::new() };
        self.last_committed.clear();
        self.last_committed.extend(fixed.iter().map(|f| out[planned[f.0]].id.clone()));
        // The kinematic filter belongs to the paper reading's refinement; in the body model every
        // option's motion is computed from the vehicle's state (the filter's Bézier model dropped
        // the options that stop before the box, leaving only ones that stop in it).
        if self.settings.kinematic_filter && self.settings.motion == MotionModel::Paper {
            for (j, &i) in planned.iter().enumerate() {
                if fixed.iter().any(|f| f.0 == j) {
                    continue;
                }
                let v = &snapshot.vehicles[i];
                let Some(path) = out[i].path.as_ref() else { continue };
                let start = AlongState { along: v.along, speed: v.speed, accel: v.accel };
                let kin = Kinematics::of_refiner(&v.limits, self.settings.bezier_degree);
                let outcome = filter_library(&mut self.libs[j], path, start, &kin, self.settings.step_s, self.settings.cell_size_m, self.settings.kinematic_slack_m);
                out[i].kinematic = Some(outcome);
            }
        }
        if !fixed.is_empty() {
            self.drop_meeting(snapshot, &out, &planned, &fixed);
        }
        let body = self.settings.motion == MotionModel::Body;
        if body {
            self.body_options(snapshot, &out, &planned);
        }
        for (j, &i) in planned.iter().enumerate() {
            let v = &snapshot.vehicles[i];
            let vp = &out[i];
            let (Some(path), Some(l)) = (vp.path.as_ref(), vp.l) else { continue };
            let lib = &mut self.libs[j];
            preferences_into(lib, v.preference, self.settings.efficiency_unit, self.settings.cell_size_m, self.settings.epsilon, &mut self.prefs[j])
                .map_err(|e| PlannerError::BadVehicle { id: v.id.clone(), reason: e.to_string() })?;
            let cells = &mut self.cells[j];
            let offs = &mut self.offsets[j];
            cells.clear();
            offs.clear();
            let pc = path.cells();
            for &ix in lib.flat() {
                cells.push(pc[ix as usize]);
                offs.push(ix - l as u32);
            }
        }
        let t_lib = clock.now();

        // 3. Risk map and CE instance.
        let inputs: Vec<LibraryCells<'_>> = planned
            .iter()
            .enumerate()
            .map(|(j, &i)| LibraryCells {
                path: out[i].path.as_ref().map_or(&[][..], |p| p.cells()),
                l: out[i].l.unwrap_or(0),
                indices: self.libs[j].flat(),
                horizon: self.libs[j].horizon(),
            })
            .collect();
        if body {
            drop(inputs);
            let inputs: Vec<LibraryFootprints<'_>> = planned
                .iter()
                .enumerate()
                .map(|(j, &i)| LibraryFootprints {
                    foot: &self.foot[j],
                    library: self.libs[j].len(),
                    l: out[i].l.unwrap_or(0),
                    indices: self.libs[j].flat(),
                    horizon: self.libs[j].horizon(),
                    approach: snapshot.vehicles[i].approach,
                })
                .collect();
            self.risk.rebuild_footprints(&inputs);
        } else {
            self.risk.rebuild(&inputs);
            drop(inputs);
        }
        let ce_vehicles: Vec<CeVehicle> = planned
            .iter()
            .enumerate()
            .map(|(j, &i)| CeVehicle { id: out[i].id.to_string(), p0: self.prefs[j].p0.clone(), s: self.prefs[j].efficiency.clone() })
            .collect();
        let instance = self.risk.to_ce_instance(ce_vehicles, self.settings.epsilon, self.settings.d_tor, self.settings.risk_form);
        let t_risk = clock.now();

        // 4. CE recommendation (warm-started from the last cycle's when `ce_warm_start`).
        let warm: Option<Vec<Vec<f64>>> = if self.settings.ce_warm_start && !planned.is_empty() {
            let rows: Vec<Option<Vec<f64>>> = planned
                .iter()
                .enumerate()
                .map(|(j, &i)| {
                    let prev = self.recommended.get(&out[i].id)?;
                    warm_row(prev, self.steps_since(prev.time, snapshot.time), &self.libs[j], &instance.vehicles[j].p0)
                })
                .collect();
            // Vehicles without a previous recommendation start from their p0.
            rows.iter().any(Option::is_some).then(|| rows.into_iter().enumerate().map(|(j, r)| r.unwrap_or_else(|| instance.vehicles[j].p0.clone())).collect())
        } else {
            None
        };
        let (p, ce) = match self.solver.solve(&instance, warm.as_deref()) {
            Ok(sol) if solution_fits(&sol, &instance) => {
                let rep = CeReport {
                    status: sol.status,
                    objective_at_p0: sol.objective_at_p0,
                    objective: sol.objective,
                    iterations: sol.iterations,
                    error: None,
                    preference_moves: 0,
                    preference_yields: 0,
                };
                (sol.p, rep)
            }
            other => {
                let error = match other {
                    Err(e) => e.to_string(),
                    Ok(_) => "solution does not match the instance".to_string(),
                };
                let p: Vec<Vec<f64>> = instance.vehicles.iter().map(|v| v.p0.clone()).collect();
                let objective_at_p0 = objective_at(&instance, &p);
                let rep = CeReport { status: CeStatus::FallbackP0, objective_at_p0, objective: objective_at_p0, iterations: 0, error: Some(error), preference_moves: 0, preference_yields: 0 };
                (p, rep)
            }
        };
        // Least risk first, then each vehicle's most preferred (beyond the paper), in right-of-way order.
        let ranks = self.ranks(snapshot, &out, &planned);
        let (mut p, mut ce) = (p, ce);
        if self.settings.recommendation != Recommendation::LeastRisk && !planned.is_empty() {
            let mut order: Vec<usize> = (0..planned.len()).collect();
            order.sort_by_key(|&j| ranks[j]);
            let yields = self.settings.recommendation == Recommendation::RightOfWay;
            // Progress over the horizon (sum of path indices): among equally preferred
            // trajectories, the one that moves first.
            let progress: Vec<Vec<f64>> = if yields { (0..planned.len()).map(|j| self.libs[j].iter().map(|tr| tr.iter().map(|&x| x as f64).sum()).collect()).collect() } else { Vec::new() };
            let rules = MoveRules { yields, tiebreak: yields.then_some(&progress[..]), yield_risk: self.settings.yield_risk };
            if let Ok(r) = self.preferred.more_preferred_with(&instance, &mut p, &order, &rules) {
                ce.preference_moves = r.moves;
                ce.preference_yields = r.yields;
                ce.objective = r.objective_after;
            }
        }
        let t_ce = clock.now();

        // 5. Sampling and safety layer (resolving in the service order, `ranks`).
        // Without floor draws (`floor_draws = false`), the draws are from the recommended
        // trajectories only: the floor's mass is left out.
        if !self.settings.floor_draws {
            recommended_only(&p, self.settings.epsilon, &mut self.draw_p);
        }
        let sv: Vec<SampleVehicle<'_>> = planned
            .iter()
            .enumerate()
            .map(|(j, &i)| SampleVehicle {
                approach: snapshot.vehicles[i].approach,
                p: if self.settings.floor_draws { &p[j] } else { &self.draw_p[j] },
                cells: &self.cells[j],
                offsets: &self.offsets[j],
                horizon: self.libs[j].horizon(),
                rank: ranks[j],
                foot: if body { Some(&self.foot[j]) } else { None },
                queue: (body && self.settings.keep_gap).then(|| {
                    let front_at_box = out[i].path.as_ref().and_then(|p| self.box_span(p)).map_or(f64::INFINITY, |(_, (s_in, _))| s_in);
                    let lim = &snapshot.vehicles[i].limits;
                    Queue {
                        motions: &self.motions[j][..],
                        front_at_box: front_at_box - 0.5 * lim.length_m.0,
                        length: lim.length_m.0,
                        hold_behind: self.settings.hold_behind,
                        into_box: self.settings.queue_into_box,
                        straight: goes_straight(&snapshot.vehicles[i].route),
                        lane: snapshot.vehicles[i].route.point_at(Meters::ZERO),
                    }
                }),
                prefer: Some(&self.prefs[j].p0[..]),
            })
            .collect();
        let mut rng = cycle_rng(self.seed, self.cycle);
        let outcome = sample_profile(&sv, &mut rng, self.settings.safety_layer);
        drop(sv);

        for (j, &i) in planned.iter().enumerate() {
            let vp = &mut out[i];
            let lib = &self.libs[j];
            let choice = outcome.choices[j];
            vp.library_size = lib.len();
            vp.p0 = instance.vehicles[j].p0.clone();
            vp.s = instance.vehicles[j].s.clone();
            vp.p = p[j].clone();
            vp.chosen = choice.trajectory;
            vp.sample_kind = Some(choice.kind);
            vp.conflicted = outcome.conflicted.get(j).copied().unwrap_or(false);
            let nn = lib.horizon();
            match choice.trajectory {
                Some(c) => {
                    vp.path_indices = lib.trajectory(c).to_vec();
                    vp.trajectory = self.cells[j][c * nn..(c + 1) * nn].to_vec();
                }
                None => {
                    let l = lib.start() as u32;
                    vp.path_indices = vec![l; nn];
                    vp.trajectory = vec![self.cells[j][0]; nn];
                }
            }
            if body {
                let k = choice.trajectory.unwrap_or(lib.len());
                vp.motion = self.motions[j].get(k).cloned();
                vp.footprint = (0..self.foot[j].horizon()).map(|t| self.foot[j].get(k, t).to_vec()).collect();
            }
        }
        let t_sample = clock.now();

        // 6. Refinement from each vehicle's real state (the paper's reading; in the body model
        // the motion is the executed trajectory, already checked).
        if body {
            self.prev_motion.clear();
            for &i in &planned {
                let vp = &out[i];
                if let Some(m) = vp.motion.as_ref() {
                    self.prev_motion.insert(vp.id.clone(), (snapshot.time, m.clone()));
                }
            }
        }
        for &i in planned.iter().filter(|_| !body) {
            let v = &snapshot.vehicles[i];
            let vp = &mut out[i];
            refine_vehicle(&mut self.refiner, &self.frame, self.settings.step_s, v, vp);
        }
        let t_refine = clock.now();
        if self.settings.ce_warm_start {
            self.recommended.clear();
            for (j, &i) in planned.iter().enumerate() {
                let lib = &self.libs[j];
                self.recommended.insert(out[i].id.clone(), Recommended { time: snapshot.time, library: lib.flat().to_vec(), horizon: lib.horizon(), p: p[j].clone() });
            }
        }
        if self.settings.commit_box {
            self.previous.clear();
            for &i in &planned {
                let vp = &out[i];
                if vp.chosen.is_some() {
                    self.previous.insert(vp.id.clone(), (snapshot.time, vp.path_indices.clone()));
                }
            }
        }
        let plan = Plan {
            time: snapshot.time,
            cycle: self.cycle,
            seed: self.seed,
            efficiency_unit: self.settings.efficiency_unit,
            vehicles: out,
            risk_points: instance.risk_points.len(),
            ce,
            safety: outcome.safety,
            timings: StageTimings {
                library: t_lib - t_start,
                risk: t_risk - t_lib,
                ce: t_ce - t_risk,
                sample: t_sample - t_ce,
                refine: t_refine - t_sample,
                cycle: clock.now() - t_start,
            },
        };
        self.last_instance = Some(instance);
        self.cycle += 1;
        Ok(plan)
    }
}

impl Planner {
    /// `motion = "body"`: each planned vehicle's option motions (its library trajectories, then
    /// its fallback: the previous cycle's motion followed on, or a hold in its cell) and their body
    /// footprints (`core::motion`, `core::occupancy`).
    fn body_options(&mut self, snapshot: &Snapshot, out: &[VehiclePlan], planned: &[usize]) {
        let k = planned.len();
        self.rasters.resize_with(k.max(self.rasters.len()), BodyRaster::default);
        self.motions.resize_with(k.max(self.motions.len()), Vec::new);
        self.foot.resize_with(k.max(self.foot.len()), Footprints::default);
        let step = self.settings.step_s.0;
        for (j, &i) in planned.iter().enumerate() {
            let v = &snapshot.vehicles[i];
            let (Some(path), Some(_l)) = (out[i].path.as_ref(), out[i].l) else { continue };
            let lib = &self.libs[j];
            let n = lib.horizon();
            let lim = MotionLimits::of_route(&v.limits, &v.route, self.settings.max_jerk_mps3);
            let start = AlongStart { s: v.along.0, v: v.speed.0, a: v.accel.0 };
            // Exact cell transitions (the sampled `along_range` is off by up to 1/16 cell, enough
            // for a car held at a "middle" to reach into the next cell).
            let mid = |ix: usize| path.middle(ix);
            let last = path.len().saturating_sub(1);
            let steps = n.saturating_sub(1);
            let (box_ix, box_range) = self.box_span(path).unzip();
            // The first cell middle at or after `x`, unless it is in the junction box: a vehicle
            // that cannot stop where its option holds goes on to the next middle, never into the
            // box (there it would stand in the crossing vehicles' way or drive through unasked; it
            // stays where it can stop, straddling the box edge).
            let next_mid = |x: f64| path.next_middle_outside(x, box_ix);
            let motions = &mut self.motions[j];
            motions.clear();
            let tol = 0.5 * END_TOLERANCE_CELLS * self.settings.cell_size_m.0;
            let shape = RefShape {
                keep_lead: true,
                even_runs: self.settings.even_runs,
                move_speed: self.settings.arc_moves.then_some(self.settings.cell_size_m.0 / step),
            };
            for tr in lib.iter() {
                let r = Reference::of_grid_shaped(tr, mid, start.s, step, last, lim.v_max, shape);
                motions.push(track_to_a_middle(start, &r, step, steps, &lim, tol, next_mid));
            }
            match self.prev_motion.get(&v.id) {
                Some((t0, m)) if (snapshot.time.0 - t0.0) < m.duration() => motions.push(m.shifted(snapshot.time.0 - t0.0, start.s, steps)),
                _ => {
                    let hold = Reference::of_grid(&vec![lib.start() as u32; n], mid, start.s, step, last, lim.v_max);
                    motions.push(track_to_a_middle(start, &hold, step, steps, &lim, tol, next_mid));
                }
            }
            // Never come to rest inside the junction box (unless every option does): a vehicle
            // enters the box only on a motion that takes it through, so vehicles in the box never
            // wait for each other in a circle (seen under continuous traffic: three turning
            // vehicles in the box, each standing in the next one's way).
            if let Some((box_in, box_out)) = box_range {
                let half = 0.5 * v.limits.length_m.0 - END_TOLERANCE_CELLS * self.settings.cell_size_m.0;
                let rests_inside = |m: &AlongMotion| {
                    let r = *m.s.last().unwrap_or(&start.s);
                    let moving = m.v.last().is_some_and(|&x| x > 0.05 * lim.v_max);
                    !moving && r + half > box_in && r - half < box_out
                };
                let lib_len = self.libs[j].len();
                let keep: Vec<bool> = motions[..lib_len].iter().map(|m| !rests_inside(m)).collect();
                if keep.iter().any(|&k| k) && keep.iter().any(|&k| !k) {
                    let mut it = keep.iter();
                    self.libs[j].retain(|_| *it.next().unwrap_or(&true));
                    let mut w = 0;
                    for (k, &kp) in keep.iter().enumerate() {
                        if kp {
                            motions.swap(w, k);
                            w += 1;
                        }
                    }
                    let fallback = motions.pop();
                    motions.truncate(w);
                    motions.extend(fallback);
                }
            }
            let s_to = motions.iter().filter_map(|m| m.s.last().copied()).fold(start.s, f64::max);
            let raster = &mut self.rasters[j];
            raster.rebuild(&v.route, start.s, s_to, v.limits.length_m.0, v.limits.width_m.0, &self.frame);
            let f = &mut self.foot[j];
            f.clear(n);
            for m in motions.iter() {
                f.push_motion(m, raster);
            }
        }
    }

    /// `clear_box` (see [`PlannerSettings::clear_box`]): continue every planned vehicle's library
    /// by as many points as the longest run through the box needs (one horizon for all
    /// vehicles), so that a trajectory that would end with the body in the junction box goes on
    /// through it at one cell per step instead of being dropped by the no-rest-in-the-box rule of
    /// [`Self::body_options`].
    fn extend_through_box(&mut self, snapshot: &Snapshot, out: &[VehiclePlan], planned: &[usize]) {
        let tol = END_TOLERANCE_CELLS * self.settings.cell_size_m.0;
        let spans: Vec<Option<(u32, u32, u32)>> = planned
            .iter()
            .map(|&i| {
                let path = out[i].path.as_ref()?;
                let half = 0.5 * snapshot.vehicles[i].limits.length_m.0 - tol;
                let (_, (box_in, box_out)) = self.box_span(path)?;
                let from = (0..path.len()).find(|&ix| path.middle(ix) + half > box_in)?;
                let last = path.len() - 1;
                let clear = (from..path.len()).find(|&ix| path.middle(ix) - half >= box_out).unwrap_or(last);
                Some((from as u32, clear as u32, last as u32))
            })
            .collect();
        let extra = spans.iter().flatten().map(|&(from, clear, _)| (clear - from) as usize).max().unwrap_or(0);
        for (j, span) in spans.into_iter().enumerate() {
            let (from, clear, last) = span.unwrap_or((u32::MAX, u32::MAX, u32::MAX));
            self.libs[j].extend_through(extra, from, clear, last);
        }
    }

    /// The service-order rank of each planned vehicle (`planner.service_order`), 0 first: the
    /// right-of-way order of [`crate::core::priority`] (front in the box, then further past /
    /// closer to its box entry, then the smaller id) or, by default, that order refined pair by
    /// pair by who reaches a shared box cell first ([`Planner::conflict_precedence`]). The box
    /// entry is where its grid path's first box cell begins.
    fn ranks(&self, snapshot: &Snapshot, out: &[VehiclePlan], planned: &[usize]) -> Vec<u32> {
        let keys: Vec<PriorityKey<'_>> = planned
            .iter()
            .map(|&i| {
                let v = &snapshot.vehicles[i];
                let entry = out[i]
                    .path
                    .as_ref()
                    .and_then(|path| path.cells().iter().position(|&c| self.in_box(c)).map(|k| path.along_range(k).0))
                    .unwrap_or(Meters(f64::INFINITY));
                PriorityKey::new(&v.id, v.along, v.limits.length_m, entry)
            })
            .collect();
        let nearest = priority_order(&keys);
        let order = match self.settings.service_order {
            ServiceOrder::Nearest => nearest,
            ServiceOrder::ConflictArrival => {
                let mut rank_of = vec![0usize; nearest.len()];
                for (r, &j) in nearest.iter().enumerate() {
                    rank_of[j] = r;
                }
                let first = self.conflict_precedence(snapshot, out, planned, &rank_of);
                let in_box = |j: usize| keys[j].in_box();
                let mut o = precedence_order(&nearest, |a, b| match (in_box(a), in_box(b)) {
                    (true, false) => Some(true),
                    (false, true) => Some(false),
                    _ => first[a][b],
                });
                o.sort_by_key(|&j| !in_box(j)); // stable: in the box first, whatever the cycles
                o
            }
        };
        let mut ranks = vec![0u32; keys.len()];
        for (r, j) in order.into_iter().enumerate() {
            ranks[j] = r as u32;
        }
        ranks
    }

    /// `first[a][b]` for [`ServiceOrder::ConflictArrival`]: `Some(true)` if the grid paths of
    /// planned vehicles `a` and `b` share a box cell and `a`'s front can reach its first shared
    /// cell sooner ([`earliest_arrival`]; ties: the smaller `rank_of`, the position in the
    /// nearest order), `None` if they share no box cell.
    fn conflict_precedence(&self, snapshot: &Snapshot, out: &[VehiclePlan], planned: &[usize], rank_of: &[usize]) -> Vec<Vec<Option<bool>>> {
        let n = planned.len();
        let cells: Vec<&[Cell]> = planned.iter().map(|&i| out[i].path.as_ref().map_or(&[][..], |p| p.cells())).collect();
        // When vehicle `j`'s front can reach the entry of its path cell `k`.
        let arrival = |j: usize, k: usize| {
            let i = planned[j];
            let v = &snapshot.vehicles[i];
            let Some(path) = out[i].path.as_ref() else { return f64::INFINITY };
            let d = path.along_range(k).0 .0 - (v.along.0 + 0.5 * v.limits.length_m.0);
            earliest_arrival(d, v.speed.0, v.limits.max_accel_mps2.0, v.limits.max_speed_mps.0)
        };
        // The first box cell of `x`'s path that is on `y`'s path (index on `x`'s path).
        let shared = |x: usize, y: usize| cells[x].iter().position(|&c| self.in_box(c) && cells[y].contains(&c));
        let mut first = vec![vec![None; n]; n];
        for a in 0..n {
            for b in a + 1..n {
                let (Some(ka), Some(kb)) = (shared(a, b), shared(b, a)) else { continue };
                let (ta, tb) = (arrival(a, ka), arrival(b, kb));
                let a_first = ta < tb || (ta == tb && rank_of[a] < rank_of[b]);
                first[a][b] = Some(a_first);
                first[b][a] = Some(!a_first);
            }
        }
        first
    }

    /// `commit_box` (see [`PlannerSettings::commit_box`]), first half: restrict each committed
    /// vehicle's library (`self.libs[j]`, already generated) to its committed trajectory; returns
    /// the committed vehicles (library slot, approach, cells).
    fn select_committed(&mut self, snapshot: &Snapshot, out: &[VehiclePlan], planned: &[usize]) -> Vec<(usize, Approach, Vec<Cell>)> {
        let mut fixed: Vec<(usize, Approach, Vec<Cell>)> = Vec::new();
        for (j, &i) in planned.iter().enumerate() {
            let vp = &out[i];
            let (Some(path), Some(l)) = (vp.path.as_ref(), vp.l) else { continue };
            let Some(traj) = self.committed_trajectory(&vp.id, snapshot.time, path, l, self.libs[j].horizon()) else { continue };
            // Only a trajectory of the library (the shift can leave it, e.g. after the guard
            // held the vehicle): then the vehicle is not committed this cycle.
            if self.libs[j].iter().any(|t| t == traj.as_slice()) {
                self.libs[j].retain(|t| t == traj.as_slice());
                let cells = traj.iter().map(|&ix| path.cells()[ix as usize]).collect();
                fixed.push((j, snapshot.vehicles[i].approach, cells));
            }
        }
        fixed
    }

    /// `commit_box`, second half: drop from the other vehicles' libraries the trajectories that
    /// meet a committed one (same cell and step, or swept across approaches), unless none would
    /// be left.
    fn drop_meeting(&mut self, snapshot: &Snapshot, out: &[VehiclePlan], planned: &[usize], fixed: &[(usize, Approach, Vec<Cell>)]) {
        for (j, &i) in planned.iter().enumerate() {
            if fixed.iter().any(|f| f.0 == j) {
                continue;
            }
            let Some(path) = out[i].path.as_ref() else { continue };
            let pc = path.cells();
            let approach = snapshot.vehicles[i].approach;
            let meets = |t: &[u32]| {
                fixed.iter().any(|(_, fa, fc)| {
                    let swept = *fa != approach;
                    (1..t.len().min(fc.len())).any(|k| {
                        let (a, a0) = (pc[t[k] as usize], pc[t[k - 1] as usize]);
                        a == fc[k] || (swept && (a0 == fc[k] || a == fc[k - 1]))
                    })
                })
            };
            let lib = &mut self.libs[j];
            if lib.iter().any(|t| !meets(t)) {
                lib.retain(|t| !meets(t));
            }
        }
    }
}

fn solution_fits(sol: &CeSolution, inst: &CeInstance) -> bool {
    sol.p.len() == inst.vehicles.len()
        && sol.p.iter().zip(&inst.vehicles).all(|(p, v)| p.len() == v.p0.len() && p.iter().all(|x| x.is_finite()))
}

/// `p` without eq. (11)'s floor, into `out` (one row per vehicle): entries at most 1.5 `eps` are
/// set to 0 where some entry of the row is above that (a row all at the floor is kept); the
/// draw renormalises ([`draw_index`](super::sample::draw_index) scales by the row's sum).
fn recommended_only(p: &[Vec<f64>], eps: f64, out: &mut Vec<Vec<f64>>) {
    let floor = 1.5 * eps;
    out.resize_with(p.len(), Vec::new);
    for (row, o) in p.iter().zip(out.iter_mut()) {
        o.clear();
        if row.iter().any(|&x| x > floor) {
            o.extend(row.iter().map(|&x| if x > floor { x } else { 0.0 }));
        } else {
            o.extend_from_slice(row);
        }
    }
}

/// `sum_m prod_{i in I_m} p^{i,m}` (eq. 8) at `p`, for the fallback report.
fn objective_at(inst: &CeInstance, p: &[Vec<f64>]) -> f64 {
    inst.risk_points
        .iter()
        .map(|rp| {
            rp.members
                .iter()
                .map(|m| m.trajectories.iter().map(|&k| p.get(m.vehicle).and_then(|v| v.get(k)).copied().unwrap_or(0.0)).sum::<f64>())
                .product::<f64>()
        })
        .sum()
}

/// Whether a route leaves in the direction it came from (a straight movement through the box).
fn goes_straight(route: &RoutePolyline) -> bool {
    let (a, b) = (route.heading_at(Meters::ZERO).0, route.heading_at(route.length()).0);
    (a - b).sin().abs() < 1e-6 && (a - b).cos() > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform(k: usize) -> Vec<f64> { vec![1.0 / k as f64; k] }

    #[test]
    fn recommended_only_drops_the_floor_and_keeps_a_row_all_at_it() {
        let eps = 1e-4;
        let p = vec![vec![1.0 - 3.0 * eps, eps, eps, eps], vec![0.5 - eps, 0.5 - eps, eps, eps], vec![0.25; 4]];
        let mut out = Vec::new();
        recommended_only(&p, eps, &mut out);
        assert_eq!(out[0], vec![1.0 - 3.0 * eps, 0.0, 0.0, 0.0]);
        assert_eq!(out[1], vec![0.5 - eps, 0.5 - eps, 0.0, 0.0]);
        assert_eq!(out[2], p[2]);
        // A row at the floor everywhere (cannot happen for a sum of 1 unless k eps = 1) is kept.
        recommended_only(&[vec![eps; 3]], eps, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0], vec![eps; 3]);
    }

    #[test]
    fn warm_row_carries_the_mass_to_the_continuing_trajectories() {
        let old = TrajectoryLibrary::generate(0, 20, 2, 6).unwrap();
        let fastest = old.iter().position(|t| t == [0, 1, 2, 3, 4, 5]).unwrap();
        let mut p = vec![0.0; old.len()];
        p[fastest] = 1.0;
        let prev = Recommended { time: Seconds(0.0), library: old.flat().to_vec(), horizon: 6, p };
        // One step later the vehicle is one cell on.
        let new = TrajectoryLibrary::generate(1, 20, 2, 6).unwrap();
        let p0 = uniform(new.len());
        let w = warm_row(&prev, 1, &new, &p0).unwrap();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // The two trajectories that continue [0..5] by its last five moves share its mass.
        let cont: Vec<usize> = new.iter().enumerate().filter(|(_, t)| t[..5] == [1, 2, 3, 4, 5]).map(|(k, _)| k).collect();
        assert_eq!(cont.len(), 2);
        for (k, &x) in w.iter().enumerate() {
            let expect = if cont.contains(&k) { 0.95 * 0.5 + 0.05 * p0[k] } else { 0.05 * p0[k] };
            assert!((x - expect).abs() < 1e-12, "trajectory {k}: {x} vs {expect}");
        }
        // A whole horizon later nothing carries over; neither does another horizon length.
        assert!(warm_row(&prev, 6, &new, &p0).is_none());
        let short = TrajectoryLibrary::generate(1, 20, 2, 5).unwrap();
        assert!(warm_row(&prev, 1, &short, &uniform(short.len())).is_none());
    }

    #[test]
    fn warm_row_is_none_when_nothing_continues() {
        // All old mass on a trajectory that holds every cell; the new library (m = 1) only has
        // the trajectory that moves every step, which continues none of it.
        let old = TrajectoryLibrary::generate(0, 20, 2, 6).unwrap();
        let hold = old.iter().position(|t| t == [0, 0, 1, 1, 2, 2]).unwrap();
        let mut p = vec![0.0; old.len()];
        p[hold] = 1.0;
        let prev = Recommended { time: Seconds(0.0), library: old.flat().to_vec(), horizon: 6, p };
        let new = TrajectoryLibrary::generate(0, 20, 1, 6).unwrap();
        assert_eq!(new.len(), 1);
        assert!(warm_row(&prev, 1, &new, &[1.0]).is_none());
    }
}
