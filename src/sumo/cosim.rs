//! The closed-loop controller: from each SUMO step's vehicle states to the planner and back to
//! speed commands. No I/O of its own: [`Controller::on_step`] takes the step's [`StepResult`]
//! and fills a [`StepOutput`] with the TraCI commands to send with the next step and the rows to
//! log; the run loop (`crate::sumo::run`) does the sockets and files, and the benchmark feeds it
//! recorded steps.
//!
//! Control zone and hand-over:
//! - a vehicle is *in the zone* while its centre is within `geometry.control_zone_m` of the
//!   junction centre along both axes;
//! - it becomes IM-controlled at the first planning cycle that plans it while it is in the zone:
//!   speed mode [`SPEED_MODE_IM`] and, every step, `setSpeed` from its refined speed profile;
//! - when its body has cleared the junction box on its outgoing lane, or its centre leaves the
//!   zone (or it arrives), it is handed back: speed mode [`SPEED_MODE_SUMO`] and `setSpeed -1`.
//!   Past the box no crossing conflict is left, only car following on the exit lane, which
//!   SUMO does; and the grid path ends at the zone edge, where the planner's library can only
//!   "stay", so an IM-driven vehicle would creep out of the zone. It stays in the snapshot (the
//!   others' plans see it) until it leaves the zone.
//!
//! The decisions between the plan and the commands (which motion, take-over and hand-back, the
//! guard, the deadlock breaker) are the supervisor's ([`crate::supervise`]); this module
//! observes (TraCI results → the supervisor's vehicles, metrics) and actuates (the
//! supervisor's actuations → TraCI commands, rows).
//!
//! Positions: TraCI reports the front bumper; the controller converts to the centre with the
//! heading and half the length. The along-route distance comes from the lane SUMO reports and
//! the position on it (mapped onto the route polyline lane by lane), so it is exact on curves.

use crate::config::{Scenario, VehicleSpec};
use crate::core::baselines::{self, Method};
use crate::core::corridor::GridFrame;
use crate::core::geometry::{RoutePolyline, SpeedLimit};
use crate::core::ids::{Cell, VehicleId};
use crate::core::occupancy::BodyRaster;
use crate::core::planner::{Plan, PlannerError, Snapshot, StageClock, VehiclePlan, VehicleState, VehicleStatus};
use crate::core::refine::RefineStatus;
use crate::core::settings::{Approach, PlannerSettings, Preference, Turn};
use crate::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use crate::report::metrics::{in_zone, Body, BrakeCounter, MinDistance, OverlapDetector};
use crate::report::output::{join_f64, OccupancyExample, PlanRow, VehicleRow};
use crate::sumo::inputs::route_edges;
use crate::sumo::method::MethodId;
use crate::sumo::net::{polyline_length, LanePath, NetError, Network};
use crate::supervise::{Actuation, Phase, Supervised, Supervisor};
use crate::traci::StepResult;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

pub use crate::supervise::guard::{GUARD_EXTRA_S, GUARD_MARGIN};
pub use crate::supervise::motion::Profile;
pub use crate::supervise::STALL_PERIODS;

/// Speed mode while the IM controls a vehicle: bit 0 (1, keep a safe speed to the leader on its
/// own lane: car following stays safe), bit 1 (2, respect max acceleration) and bit 2 (4, respect
/// max deceleration) on, so an out-of-limit command is clipped rather than executed; bit 3 (8,
/// yield to foes approaching the junction) and bit 4 (16, brake for red lights) off, and bit 5
/// (32) on: disregard right of way to foes already inside the junction. SUMO's junction logic
/// therefore never overrides the IM, while SUMO's collision check still judges the result.
/// (32 alone would also drop the car-following safety and the dynamic limits.)
pub const SPEED_MODE_IM: i32 = 1 + 2 + 4 + 32;
/// SUMO's default speed mode, restored at hand-back.
pub const SPEED_MODE_SUMO: i32 = 31;

// Repeats only in shape (variants wrapping the errors of other modules, like the other error enums): declarations, no logic to share.
/// Why the controller could not be set up or run.
#[derive(Debug, thiserror::Error)]
pub enum CosimError {
    /// The network lacks a lane or connection a vehicle needs.
    #[error(transparent)]
    Net(#[from] NetError),
    /// A route polyline is unusable.
    #[error("vehicle {vehicle}: route geometry: {reason}")]
    Route {
        /// The vehicle.
        vehicle: String,
        /// Why.
        reason: String,
    },
    /// The planner failed.
    #[error("planner: {0}")]
    Planner(#[from] PlannerError),
}

/// A TraCI command the run loop sends with the next step.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// `vehicle.setSpeedMode`.
    SpeedMode(VehicleId, i32),
    /// `vehicle.setSpeed` (negative: hand back to SUMO's car-following model).
    Speed(VehicleId, MetersPerSecond),
}

/// What one step produced.
#[derive(Debug, Default)]
pub struct StepOutput {
    /// Commands to send before the next step.
    pub commands: Vec<Command>,
    /// `vehicles.csv` rows of this step.
    pub rows: Vec<VehicleRow>,
    /// `plans.csv` rows, when a planning cycle ran in this step.
    pub plan_rows: Vec<PlanRow>,
    /// The plan of this step's cycle, if one ran.
    pub plan: Option<Plan>,
}

impl StepOutput {
    fn clear(&mut self) {
        self.commands.clear();
        self.rows.clear();
        self.plan_rows.clear();
        self.plan = None;
    }
}

/// The adapter's own per-vehicle state (the supervisor's view is in `Controller::sup`, same
/// index).
#[derive(Debug)]
struct Tracked {
    preference: Preference,
    path: LanePath,
    /// Shape length / SUMO length per lane of `path` (maps lane positions onto the polyline).
    scale: Vec<f64>,
    brakes: BrakeCounter,
    centre: Point2,
    heading: Radians,
    accel: MetersPerSecond2,
    /// Acceleration at the previous SUMO step while controlled (for the executed jerk).
    prev_accel: Option<f64>,
    max_jerk: f64,
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// Wall time per planning cycle and stage, seconds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageSamples {
    /// Trajectory library.
    pub library: Vec<f64>,
    /// Risk map.
    pub risk: Vec<f64>,
    /// CE solve.
    pub ce: Vec<f64>,
    /// Joint sampling and safety layer.
    pub sample: Vec<f64>,
    /// Refinement.
    pub refine: Vec<f64>,
    /// The whole cycle.
    pub cycle: Vec<f64>,
}

/// The controller's counters and running metrics, read into `summary.json` at the end of a run.
#[derive(Debug, Clone, Default)]
pub struct ControllerStats {
    /// Planning cycles run.
    pub cycles: u64,
    /// Conflicting pairs in the joint profiles the vehicles executed, summed over the cycles
    /// (`ne`: vehicles on different equilibria).
    pub executed_conflicts: u64,
    /// Vehicle-cycles that held their cell.
    pub holds: u64,
    /// Vehicle-cycles whose own computation fell back (NE not converged, MPC slack/QP failure).
    pub method_fallbacks: u64,
    /// Cycles whose CE stage fell back to `p0`.
    pub ce_fallbacks: u64,
    /// Cycles per CE solver status (`summary.json` `ce_status_counts`).
    pub ce_status_counts: BTreeMap<String, u64>,
    /// `motion = "body"`: SUMO steps × controlled vehicles whose executed body was checked
    /// against the footprint the IM checked for that moment, and how many of them covered a cell
    /// outside it.
    pub occupancy_checks: u64,
    /// See `occupancy_checks`.
    pub occupancy_violations: u64,
    /// First few occupancy violations (time, vehicle, cell outside the checked footprint).
    pub occupancy_examples: Vec<OccupancyExample>,
    /// Largest |jerk| of a controlled vehicle's executed motion (SUMO's accelerations, finite
    /// differences over one SUMO step), m/s³.
    pub max_jerk_mps3: f64,
    /// Largest number of present vehicles inside the control zone at one step.
    pub max_in_zone: usize,
    /// Planning cycles whose wall time exceeded the planning period (the co-simulation waits for
    /// the planner, so such a cycle costs wall time only; counted for the report).
    pub cycles_over_budget: u64,
    /// Wall time per stage and cycle.
    pub stages: StageSamples,
    /// Running `d_min` (centres, vehicles of different approaches).
    pub min_distance: MinDistance,
    /// Body overlaps (geometric collision check).
    pub overlaps: OverlapDetector,
}

/// Per-vehicle results at the end of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleOutcome {
    /// Vehicle id.
    pub id: VehicleId,
    /// Approach.
    pub approach: Approach,
    /// Movement.
    pub turn: Turn,
    /// Length.
    pub length: Meters,
    /// Whether it arrived.
    pub arrived: bool,
    /// Stops after moving.
    pub brakes: u32,
    /// Largest |jerk| of its executed motion while controlled, m/s³.
    pub max_jerk_mps3: f64,
    /// Zone entry time.
    pub zone_entry: Option<Seconds>,
    /// Zone exit time.
    pub zone_exit: Option<Seconds>,
    /// Along-route distance of the box entry and exit.
    pub box_in_out: (Meters, Meters),
    /// SUMO lanes of its route.
    pub lanes: Vec<String>,
}

/// The controller (see the module docs).
pub struct Controller {
    /// The planning method; `None` for SUMO's own junction control (`sumo-*`: no IM at all).
    method: Option<Box<dyn Method + Send>>,
    method_id: MethodId,
    settings: PlannerSettings,
    vehicles: Vec<Tracked>,
    /// The supervisor's view of the same vehicles (same index).
    sup: Vec<Supervised>,
    supervisor: Supervisor,
    /// Vehicle id → index; keyed by the id string, so TraCI's ids look it up as they are.
    index: HashMap<Arc<str>, usize>,
    zone: Meters,
    period: Seconds,
    sumo_step: Seconds,
    next_plan: Seconds,
    seed: u64,
    frame: Option<GridFrame>,
    snapshot: Snapshot,
    actuations: Vec<Actuation>,
    /// Counters and running metrics; the supervisor's own are in [`Controller::supervisor_stats`].
    pub stats: ControllerStats,
}

fn lane_scale(net: &Network, path: &LanePath) -> Vec<f64> {
    path.lanes
        .iter()
        .map(|id| {
            let lane = &net.lanes[id];
            let shape = polyline_length(&lane.shape).0;
            if lane.length.0 > 1e-9 { shape / lane.length.0 } else { 1.0 }
        })
        .collect()
}

impl Controller {
    /// A controller for `scenario` on `net` with `seed`.
    pub fn new(scenario: &Scenario, net: &Network, seed: u64) -> Result<Controller, CosimError> {
        Self::with_method(scenario, net, seed, MethodId::Ce)
    }

    /// A controller running `method`: a planner method, or a `sumo-*` method (no planner: the
    /// vehicles stay under SUMO's default speed mode).
    pub fn with_method(scenario: &Scenario, net: &Network, seed: u64, method: MethodId) -> Result<Controller, CosimError> {
        let settings = scenario.method_settings(method);
        let method_id = method;
        let method = match planner_of(method) {
            Some(m) => Some(baselines::build(m, settings.clone(), scenario.geometry.clone(), seed)?),
            None => None,
        };
        let (mut vehicles, mut sup) = (Vec::new(), Vec::new());
        let mut index = HashMap::new();
        for v in &scenario.vehicles {
            let (t, s) = Self::track(scenario, net, v)?;
            index.insert(s.id.0.clone(), vehicles.len());
            vehicles.push(t);
            sup.push(s);
        }
        let frame = crate::core::grid::Grid::new(&scenario.geometry, &settings).ok().map(|g| GridFrame::of_grid(&g));
        Ok(Controller {
            supervisor: Supervisor::new(&settings, scenario.sumo.step_length_s, scenario.controller.guard),
            frame,
            method,
            method_id,
            vehicles,
            sup,
            index,
            zone: scenario.geometry.control_zone_m,
            period: settings.planning_period_s,
            settings,
            sumo_step: scenario.sumo.step_length_s,
            next_plan: Seconds::ZERO,
            seed,
            snapshot: Snapshot::default(),
            actuations: Vec::new(),
            stats: ControllerStats::default(),
        })
    }

    fn track(scenario: &Scenario, net: &Network, v: &VehicleSpec) -> Result<(Tracked, Supervised), CosimError> {
        let (from, to) = route_edges(v);
        let path = net.lane_path(&from, v.lane, &to)?;
        let limits = scenario.limits(v);
        let mut route = RoutePolyline::new(path.polyline.clone()).map_err(|e| CosimError::Route { vehicle: v.id.clone(), reason: e.to_string() })?;
        // SUMO's turn speed through the junction (netconvert lowers internal lanes' limits for
        // their curvature): the planner's motions respect it, so the vehicle is not held back
        // behind its plan (`core::motion`, `MotionLimits::cap`).
        if let Some(speed) = net.junction_speed(&path).filter(|&v| v < limits.max_speed_mps.0) {
            route = route.with_speed_limit(SpeedLimit { from: path.junction_entry(), to: path.junction_exit(), speed });
        }
        let sup = Supervised::new(v.vehicle_id(), v.approach, v.turn, limits, Arc::new(route), (path.junction_entry(), path.junction_exit()));
        let tracked = Tracked {
            preference: v.preference(),
            scale: lane_scale(net, &path),
            path,
            brakes: BrakeCounter::new(limits.max_speed_mps.0),
            centre: Point2::default(),
            heading: Radians::ZERO,
            accel: MetersPerSecond2::ZERO,
            prev_accel: None,
            max_jerk: 0.0,
        };
        Ok((tracked, sup))
    }

    /// The route polyline of a vehicle (world frame), as handed to the planner.
    pub fn route_of(&self, id: &VehicleId) -> Option<&Arc<RoutePolyline>> {
        self.index.get(id.as_str()).map(|&i| &self.sup[i].route)
    }

    /// The planner settings.
    pub fn settings(&self) -> &PlannerSettings { &self.settings }

    /// The method's name (`None` for SUMO's own control).
    pub fn method_name(&self) -> Option<&'static str> { self.method.as_ref().map(|m| m.name()) }

    /// Whether the safety guard and the deadlock breaker act (`[controller] guard`).
    pub fn guard_enabled(&self) -> bool { self.supervisor.guard_on }

    /// The supervisor's counters (guard stops, deadlock breaks, refinement fallbacks reaching SUMO).
    pub fn supervisor_stats(&self) -> crate::supervise::SupervisorStats { self.supervisor.stats }

    /// Whether every scenario vehicle has arrived.
    pub fn all_arrived(&self) -> bool { self.sup.iter().all(|v| v.phase == Phase::Arrived) }

    /// Process one step: update states from `res` (time `res.time` − step length), run a planning
    /// cycle when one is due, and fill `out` with the commands for the next step and the rows to
    /// log. Observe → supervise → actuate.
    pub fn on_step(&mut self, res: &StepResult, clock: &dyn StageClock, out: &mut StepOutput) -> Result<(), CosimError> {
        out.clear();
        self.actuations.clear();
        // TraCI's time after a step is the start of the next one; SUMO labels the states it
        // reached (fcd, tripinfo, collisions) with the step's own time. Use SUMO's label.
        let now = Seconds((res.time - self.sumo_step.0).max(0.0));
        self.observe(res, now);
        self.measure(now);
        if now.0 + 1e-9 >= self.next_plan.0 {
            while self.next_plan.0 <= now.0 + 1e-9 {
                self.next_plan += self.period;
            }
            self.plan(now, clock, out)?;
        }
        let speeds = self.supervisor.actuate(&mut self.sup, now, &mut self.actuations);
        self.actuate(out);
        for (i, (v, s)) in self.vehicles.iter().zip(&self.sup).enumerate() {
            if !s.phase.present() {
                continue;
            }
            out.rows.push(VehicleRow {
                seed: self.seed,
                t: now.0,
                id: s.id.to_string(),
                x: v.centre.x.0,
                y: v.centre.y.0,
                along_m: s.along.0,
                speed: s.speed.0,
                accel: v.accel.0,
                cmd_speed: speeds[i].map(|v| v.0),
                in_zone: s.in_zone,
            });
        }
        Ok(())
    }

    /// Observe: arrivals, then each reported vehicle's centre (TraCI reports the front bumper),
    /// heading, speed, acceleration and along-route distance; the supervisor's phase changes
    /// (hand-backs) follow each observation.
    fn observe(&mut self, res: &StepResult, now: Seconds) {
        for id in &res.arrived {
            if let Some(&i) = self.index.get(id.as_str()) {
                self.supervisor.arrived(&mut self.sup[i], now);
            }
        }
        for s in &res.vehicles {
            let Some(&i) = self.index.get(s.id.as_str()) else { continue };
            let (v, sv) = (&mut self.vehicles[i], &mut self.sup[i]);
            let (Some(front), Some(angle)) = (s.position, s.angle) else { continue };
            let heading = sumo_angle_to_heading(angle);
            let half = sv.limits.length_m.0 * 0.5;
            v.centre = Point2::new(front.x - half * heading.0.cos(), front.y - half * heading.0.sin());
            v.heading = heading;
            sv.speed = s.speed.map_or(sv.speed, MetersPerSecond);
            v.accel = MetersPerSecond2(s.acceleration.unwrap_or(0.0));
            let lane_k = s.lane_id.as_deref().and_then(|l| v.path.lanes.iter().position(|p| p == l));
            sv.along = match (lane_k, s.lane_position) {
                (Some(k), Some(pos)) => Meters((v.path.lane_start[k].0 + pos * v.scale[k] - half).max(0.0)),
                _ => sv.route.project(v.centre),
            };
            if sv.phase == Phase::Absent {
                sv.phase = Phase::Free;
            }
            v.brakes.step(sv.speed.0);
            sv.in_zone = in_zone(v.centre, self.zone);
            self.supervisor.observe(sv, now, &mut self.actuations);
        }
    }

    /// The running metrics of the step: `d_min`, vehicles in the zone, body overlaps, the
    /// occupancy check and the executed jerk.
    fn measure(&mut self, now: Seconds) {
        let present = || self.vehicles.iter().zip(&self.sup).filter(|(_, s)| s.phase.present());
        let group: Vec<(&str, Approach, Point2)> = present().map(|(v, s)| (s.id.as_str(), s.approach, v.centre)).collect();
        self.stats.min_distance.step(now, &group);
        self.stats.max_in_zone = self.stats.max_in_zone.max(group.iter().filter(|g| in_zone(g.2, self.zone)).count());
        let bodies: Vec<(&str, Body)> = present()
            .map(|(v, s)| (s.id.as_str(), Body { centre: v.centre, heading: v.heading.0, length: s.limits.length_m.0, width: s.limits.width_m.0 }))
            .collect();
        self.stats.overlaps.step(now, &bodies);
        self.check_occupancy(now);
    }

    /// Actuate: the supervisor's actuations as TraCI commands, in its order.
    fn actuate(&mut self, out: &mut StepOutput) {
        for a in self.actuations.drain(..) {
            match a {
                Actuation::TakeOver(id) => out.commands.push(Command::SpeedMode(id, SPEED_MODE_IM)),
                Actuation::HandBack(id) => {
                    out.commands.push(Command::SpeedMode(id.clone(), SPEED_MODE_SUMO));
                    out.commands.push(Command::Speed(id, MetersPerSecond(-1.0)));
                }
                Actuation::Speed(id, v) => out.commands.push(Command::Speed(id, v)),
            }
        }
    }

    fn plan(&mut self, now: Seconds, clock: &dyn StageClock, out: &mut StepOutput) -> Result<(), CosimError> {
        self.snapshot.time = now;
        self.snapshot.vehicles.clear();
        for (v, s) in self.vehicles.iter().zip(&self.sup) {
            if Supervisor::plans(s) {
                self.snapshot.vehicles.push(VehicleState {
                    id: s.id.clone(),
                    approach: s.approach,
                    position: v.centre,
                    heading: v.heading,
                    // SUMO integrates positions with the speed of the step (Euler), so its speed is
                    // the mean over the last step: the speed now is half a step of acceleration on.
                    speed: MetersPerSecond((s.speed.0 + 0.5 * v.accel.0 * self.sumo_step.0).clamp(0.0, s.limits.max_speed_mps.0)),
                    accel: v.accel,
                    along: s.along,
                    route: s.route.clone(),
                    preference: v.preference,
                    limits: s.limits,
                });
            }
        }
        if self.snapshot.vehicles.is_empty() {
            return Ok(());
        }
        let Some(method) = self.method.as_mut() else { return Ok(()) };
        let mp = method.step(&self.snapshot, clock)?;
        let (plan, schedules) = (mp.plan, mp.speeds);
        let st = &mut self.stats;
        st.executed_conflicts += u64::from(mp.diagnostics.executed_conflicts);
        st.holds += u64::from(mp.diagnostics.holds);
        st.method_fallbacks += u64::from(mp.diagnostics.fallbacks);
        st.cycles += 1;
        if plan.ce.status == crate::core::ce::CeStatus::FallbackP0 && plan.ce.error.is_some() {
            st.ce_fallbacks += 1;
        }
        if self.method_id == MethodId::Ce {
            let key = serde_json::to_value(plan.ce.status).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
            *st.ce_status_counts.entry(key).or_insert(0) += 1;
        }
        let t = &plan.timings;
        if t.cycle.0 > self.period.0 {
            st.cycles_over_budget += 1;
        }
        let s = &mut st.stages;
        for (samples, d) in [(&mut s.library, t.library), (&mut s.risk, t.risk), (&mut s.ce, t.ce), (&mut s.sample, t.sample), (&mut s.refine, t.refine), (&mut s.cycle, t.cycle)] {
            samples.push(d.0);
        }
        let index = &self.index;
        self.supervisor.apply_plan(&mut self.sup, |id| index.get(id.as_str()).copied(), &plan, &schedules, now, &mut self.actuations);
        for vp in &plan.vehicles {
            let Some(&i) = self.index.get(vp.id.as_str()) else { continue };
            out.plan_rows.push(plan_row(self.seed, &plan, vp, self.sup[i].along));
        }
        out.plan = Some(plan);
        Ok(())
    }

    /// Plan = motion, checked: each controlled vehicle with a body plan covers, now, only cells of
    /// the footprint the IM checked for the grid step containing this moment (`t = 0` at the plan
    /// time; at a grid time both adjacent steps count). Also the executed jerk.
    fn check_occupancy(&mut self, now: Seconds) {
        let step_s = self.settings.step_s.0;
        let dt = self.sumo_step.0;
        let mut cells = Vec::new();
        let st = &mut self.stats;
        for (v, s) in self.vehicles.iter_mut().zip(self.sup.iter_mut()) {
            if s.phase != Phase::Planned {
                v.prev_accel = None;
                continue;
            }
            if let Some(a0) = v.prev_accel {
                v.max_jerk = v.max_jerk.max((v.accel.0 - a0).abs() / dt);
                st.max_jerk_mps3 = st.max_jerk_mps3.max(v.max_jerk);
            }
            v.prev_accel = Some(v.accel.0);
            let (Some(frame), Some((t0, rows))) = (self.frame.as_ref(), s.checked.as_ref()) else { continue };
            let u = (now.0 - t0.0) / step_s;
            if u < -1e-9 || rows.is_empty() {
                continue;
            }
            // Rows: t = 0 the plan time, t ≥ 1 the step [t-1, t]; past the horizon the last row.
            let k_hi = ((u - 1e-9).ceil().max(0.0) as usize).min(rows.len() - 1);
            let k_lo = ((u + 1e-9).floor().max(0.0) as usize + 1).min(rows.len() - 1);
            let allowed = |c: &Cell| rows[k_hi].binary_search(c).is_ok() || rows[k_lo].binary_search(c).is_ok() || (u < 1e-9 && rows[0].binary_search(c).is_ok());
            cells.clear();
            let raster = BodyRaster::build(&s.route, s.along.0, s.along.0, s.limits.length_m.0, s.limits.width_m.0, frame);
            raster.cells_between(s.along.0, s.along.0, &mut cells);
            st.occupancy_checks += 1;
            s.off_plan = cells.iter().any(|c| !allowed(c));
            if let Some(c) = cells.iter().find(|c| !allowed(c)) {
                st.occupancy_violations += 1;
                if st.occupancy_examples.len() < 5 {
                    st.occupancy_examples.push(OccupancyExample { time_s: now.0, vehicle: s.id.to_string(), cell: [c.x, c.y] });
                }
            }
        }
    }

    /// Per-vehicle outcomes (for the summary).
    pub fn outcomes(&self) -> Vec<VehicleOutcome> {
        self.vehicles
            .iter()
            .zip(&self.sup)
            .map(|(v, s)| VehicleOutcome {
                id: s.id.clone(),
                approach: s.approach,
                turn: s.turn,
                length: s.limits.length_m,
                arrived: s.phase == Phase::Arrived,
                brakes: v.brakes.count,
                max_jerk_mps3: v.max_jerk,
                zone_entry: s.zone_entry,
                zone_exit: s.zone_exit,
                box_in_out: s.box_in_out,
                lanes: v.path.lanes.clone(),
            })
            .collect()
    }
}

fn plan_row(seed: u64, plan: &Plan, vp: &VehiclePlan, along: Meters) -> PlanRow {
    let status = match &vp.status {
        VehicleStatus::Planned => "planned".to_string(),
        VehicleStatus::NotYetInGrid => "not_yet_in_grid".to_string(),
        VehicleStatus::LeftGrid => "left_grid".to_string(),
        VehicleStatus::NoPath(r) => format!("no_path: {r}"),
    };
    let ce_status = serde_json::to_value(plan.ce.status).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
    let kind = vp
        .sample_kind
        .and_then(|k| serde_json::to_value(k).ok())
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let refine_status = match (&vp.refinement, &vp.refine_error) {
        (Some(r), _) => {
            let base = match &r.status {
                RefineStatus::Optimal { .. } => "optimal".to_string(),
                RefineStatus::FastPath => "fast_path".to_string(),
                RefineStatus::ActiveSet { .. } => "active_set".to_string(),
                RefineStatus::Fallback { reason, .. } => format!("fallback: {reason}"),
            };
            match &r.relaxed {
                Some(x) => format!("{base} (relaxed: {x:?})"),
                None => base,
            }
        }
        (None, Some(e)) => format!("error: {e}"),
        (None, None) => String::new(),
    };
    PlanRow {
        seed,
        cycle: plan.cycle,
        t: plan.time.0,
        id: vp.id.to_string(),
        status,
        along_m: along.0,
        l: vp.l,
        library_size: vp.library_size,
        chosen: vp.chosen,
        sample_kind: kind,
        p0_chosen: vp.chosen.and_then(|c| vp.p0.get(c).copied()),
        p_chosen: vp.chosen.and_then(|c| vp.p.get(c).copied()),
        ce_objective_p0: plan.ce.objective_at_p0,
        ce_objective: plan.ce.objective,
        ce_status,
        refine_status,
        path_indices: vp.path_indices.iter().map(u32::to_string).collect::<Vec<_>>().join(";"),
        cells: vp.trajectory.iter().map(|c| format!("{}:{}", c.x, c.y)).collect::<Vec<_>>().join(";"),
        p0: join_f64(&vp.p0),
        p: join_f64(&vp.p),
    }
}

/// Converts SUMO's navigational angle (radians, clockwise from north, as TraCI reports it) to the
/// planner's math heading (counter-clockwise from east, in (-π, π]).
pub fn sumo_angle_to_heading(angle: f64) -> Radians {
    let h = std::f64::consts::FRAC_PI_2 - angle;
    Radians(h.sin().atan2(h.cos()))
}

/// The TraCI id of a planner vehicle id (the same shared string, no copy).
pub fn traci_id(id: &VehicleId) -> crate::traci::VehicleId {
    crate::traci::VehicleId(id.0.clone())
}

/// The planner method a method id runs (`None` for SUMO's own junction control).
fn planner_of(method: MethodId) -> Option<baselines::PlannerMethod> {
    use baselines::PlannerMethod as P;
    match method {
        MethodId::Ce => Some(P::Ce),
        MethodId::Fcfs => Some(P::Fcfs),
        MethodId::Ne => Some(P::Ne),
        MethodId::Mpc => Some(P::Mpc),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn im_speed_mode_ignores_junction_keeps_following() {
        assert_eq!(SPEED_MODE_IM & 1, 1, "safe speed to the leader");
        assert_eq!(SPEED_MODE_IM & 8, 0, "no yielding to approaching foes");
        assert_eq!(SPEED_MODE_IM & 32, 32, "disregard foes inside the junction");
    }
}
