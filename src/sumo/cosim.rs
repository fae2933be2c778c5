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
//! Positions: TraCI reports the front bumper; the controller converts to the centre with the
//! heading and half the length. The along-route distance comes from the lane SUMO reports and
//! the position on it (mapped onto the route polyline lane by lane), so it is exact on curves.

use crate::config::{Scenario, VehicleSpec};
use crate::core::geometry::RoutePolyline;
use crate::core::ids::{Cell, VehicleId};
use crate::core::occupancy::BodyRaster;
use crate::core::refine::RefineStatus;
use crate::core::baselines::{self, Method, SpeedSchedule};
use crate::core::planner::{Plan, PlannerError, Snapshot, StageClock, VehiclePlan, VehicleState, VehicleStatus};
use crate::core::priority::{has_priority, right_of_way, PriorityKey};
use crate::core::settings::PlannerSettings;
use crate::core::settings::{Approach, Turn, VehicleLimits};
use crate::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use crate::metrics::{in_zone, Body, BrakeCounter, MinDistance, OverlapDetector};
use crate::output::{join_f64, PlanRow, VehicleRow};
use crate::sumo::inputs::route_edges;
use crate::sumo::net::{polyline_length, LanePath, NetError, Network};
use crate::traci::client::sumo_angle_to_heading;
use crate::traci::StepResult;
use std::collections::HashMap;
use std::sync::Arc;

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

/// The safety guard's body margin on every side, as a fraction of the vehicle's length.
pub const GUARD_MARGIN: f64 = 0.1;
/// Planning periods every controlled vehicle must stand still before the deadlock breaker acts.
pub const STALL_PERIODS: f64 = 3.0;
/// The safety guard's prediction horizon beyond the largest stopping time, in seconds.
pub const GUARD_EXTRA_S: f64 = 0.5;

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

/// A vehicle's planned motion along its route: target along-route distances sampled every `dt`
/// from `t0` (simulation time), linearly interpolated and held after the last sample.
///
/// Tracking: each SUMO step the vehicle is commanded the speed that brings it from where it is
/// to the target one step later, `v = (s*(t + Δt) − s(t)) / Δt`, clipped to `[0, v_max]`. SUMO
/// applies the acceleration limits (speed mode bits 1 and 2). Position feedback keeps the
/// vehicle on its planned cells instead of letting the error of an open-loop speed profile
/// accumulate.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Simulation time of the first sample, in seconds.
    pub t0: Seconds,
    /// Sampling step, in seconds.
    pub dt: Seconds,
    /// Target along-route distances, in metres.
    pub along: Vec<Meters>,
}

impl Profile {
    /// The target along-route distance at simulation time `t`.
    pub fn target(&self, t: Seconds) -> Option<Meters> {
        let n = self.along.len();
        if n == 0 {
            return None;
        }
        let u = ((t.0 - self.t0.0) / self.dt.0).max(0.0);
        let i = u.floor() as usize;
        if i + 1 >= n {
            return Some(self.along[n - 1]);
        }
        let f = u - i as f64;
        Some(Meters(self.along[i].0 * (1.0 - f) + self.along[i + 1].0 * f))
    }

    /// The speed command at time `now` for a vehicle at `along`, over a step of `step`.
    pub fn command(&self, now: Seconds, step: Seconds, along: Meters, v_max: MetersPerSecond) -> Option<MetersPerSecond> {
        let target = self.target(now + step)?;
        Some(MetersPerSecond(((target.0 - along.0) / step.0).clamp(0.0, v_max.0)))
    }
}

/// Per-vehicle state of the loop.
#[derive(Debug)]
struct Tracked {
    id: VehicleId,
    approach: Approach,
    turn: Turn,
    limits: VehicleLimits,
    preference: crate::core::settings::Preference,
    path: LanePath,
    /// Shape length / SUMO length per lane of `path` (maps lane positions onto the polyline).
    scale: Vec<f64>,
    route: Arc<RoutePolyline>,
    present: bool,
    arrived: bool,
    controlled: bool,
    left_zone: bool,
    /// Handed back after clearing the box: never taken over again.
    released: bool,
    /// Released by the deadlock breaker: drives on along its route (the guard still applies)
    /// instead of following the plan, until it is handed back.
    forced: bool,
    /// Released by the deadlock breaker's second pass: the guard predicts its body without the
    /// [`GUARD_MARGIN`] (its real size), see `Controller::break_deadlock`.
    tight: bool,
    zone_entry: Option<Seconds>,
    zone_exit: Option<Seconds>,
    brakes: BrakeCounter,
    profile: Option<Profile>,
    centre: Point2,
    heading: Radians,
    speed: MetersPerSecond,
    accel: MetersPerSecond2,
    along: Meters,
    /// `motion = "body"`: the body footprint the IM checked for the vehicle's current plan
    /// (plan time, rows per grid step `t = 0..`), for the occupancy check.
    checked: Option<(Seconds, Vec<Vec<Cell>>)>,
    /// Acceleration at the previous SUMO step while controlled (for the executed jerk).
    prev_accel: Option<f64>,
    max_jerk: f64,
    /// Its body covers a cell outside its checked footprint now (it does not follow its plan).
    off_plan: bool,
    /// Its current plan's choice is in no conflict the safety layer left: only then may the guard
    /// trust it against the other vehicles of that cycle.
    plan_clean: bool,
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
    settings: PlannerSettings,
    /// Conflicting pairs in the joint profiles the vehicles executed, summed over the cycles
    /// (`ne`: vehicles on different equilibria).
    pub executed_conflicts: u64,
    /// Vehicle-cycles that held their cell.
    pub holds: u64,
    /// Vehicle-cycles whose own computation fell back (NE not converged, MPC slack/QP failure).
    pub method_fallbacks: u64,
    vehicles: Vec<Tracked>,
    index: HashMap<VehicleId, usize>,
    zone: Meters,
    period: Seconds,
    sumo_step: Seconds,
    next_plan: Seconds,
    seed: u64,
    /// Running `d_min` (centres, vehicles of different approaches).
    pub min_distance: MinDistance,
    /// Body overlaps (geometric collision check).
    pub overlaps: OverlapDetector,
    /// Planning cycles run.
    pub cycles: u64,
    /// Cycles whose CE stage fell back to `p0`.
    pub ce_fallbacks: u64,
    /// Cycles per CE solver status (`summary.json` `ce_status_counts`).
    pub ce_status_counts: std::collections::BTreeMap<String, u64>,
    /// Vehicle-cycles whose refinement fell back while the controller drove the vehicle (taken
    /// over, not handed back): the fallbacks that reach SUMO as commands.
    pub qp_fallbacks_controlled: u64,
    /// Vehicle-cycles of planned vehicles the controller drove (the denominator of the
    /// refinement fallback share).
    pub controlled_plan_cycles: u64,
    /// `motion = "body"`: SUMO steps × controlled vehicles whose executed body was checked
    /// against the footprint the IM checked for that moment, and how many of them covered a cell
    /// outside it.
    pub occupancy_checks: u64,
    /// See `occupancy_checks`.
    pub occupancy_violations: u64,
    /// First few occupancy violations: (time, vehicle, cell outside the checked footprint).
    pub occupancy_examples: Vec<(f64, String, (i32, i32))>,
    /// Largest |jerk| of a controlled vehicle's executed motion (SUMO's accelerations, finite
    /// differences over one SUMO step), m/s³.
    pub max_jerk_mps3: f64,
    frame: Option<crate::core::corridor::GridFrame>,
    /// Whether the safety guard and the deadlock breaker act (`[controller] guard`).
    guard_on: bool,
    /// Stop commands of the last-line safety guard (vehicles × steps), see `Controller::guard`.
    pub guard_interventions: u64,
    /// Times the deadlock breaker released a vehicle, see `Controller::break_deadlock`.
    pub deadlock_breaks: u64,
    /// Largest number of present vehicles inside the control zone at one step.
    pub max_in_zone: usize,
    /// Planning cycles whose wall time exceeded the planning period (the co-simulation waits for
    /// the planner, so such a cycle costs wall time only; counted for the report).
    pub cycles_over_budget: u64,
    stall: Seconds,
    /// Wall time per stage and cycle, seconds: library, risk, ce, sample, refine, cycle.
    pub stage_samples: [Vec<f64>; 6],
    snapshot: Snapshot,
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
        Self::with_method(scenario, net, seed, "ce")
    }

    /// A controller running `method`: a planner method of [`baselines::PLANNER_METHODS`], or a
    /// `sumo-*` method (no planner: the vehicles stay under SUMO's default speed mode).
    pub fn with_method(scenario: &Scenario, net: &Network, seed: u64, method: &str) -> Result<Controller, CosimError> {
        let settings = scenario.method_settings(method);
        let method = if method.starts_with("sumo-") {
            None
        } else {
            Some(baselines::build(method, settings.clone(), scenario.geometry.clone(), seed)?)
        };
        let mut vehicles = Vec::new();
        let mut index = HashMap::new();
        for v in &scenario.vehicles {
            let t = Self::track(scenario, net, v)?;
            index.insert(t.id.clone(), vehicles.len());
            vehicles.push(t);
        }
        let frame = crate::core::grid::Grid::new(&scenario.geometry, &settings).ok().map(|g| crate::core::corridor::GridFrame::of_grid(&g));
        Ok(Controller {
            controlled_plan_cycles: 0,
            occupancy_checks: 0,
            occupancy_violations: 0,
            occupancy_examples: Vec::new(),
            max_jerk_mps3: 0.0,
            frame,
            method,
            executed_conflicts: 0,
            holds: 0,
            method_fallbacks: 0,
            vehicles,
            index,
            zone: scenario.geometry.control_zone_m,
            period: settings.planning_period_s,
            settings,
            sumo_step: scenario.sumo.step_length_s,
            next_plan: Seconds::ZERO,
            seed,
            min_distance: MinDistance::default(),
            overlaps: OverlapDetector::default(),
            cycles: 0,
            ce_fallbacks: 0,
            ce_status_counts: Default::default(),
            qp_fallbacks_controlled: 0,
            guard_on: scenario.controller.guard,
            guard_interventions: 0,
            deadlock_breaks: 0,
            max_in_zone: 0,
            cycles_over_budget: 0,
            stall: Seconds::ZERO,
            stage_samples: Default::default(),
            snapshot: Snapshot::default(),
        })
    }

    fn track(scenario: &Scenario, net: &Network, v: &VehicleSpec) -> Result<Tracked, CosimError> {
        let (from, to) = route_edges(v);
        let path = net.lane_path(&from, v.lane, &to)?;
        let route = RoutePolyline::new(path.polyline.clone())
            .map_err(|e| CosimError::Route { vehicle: v.id.clone(), reason: e.to_string() })?;
        let limits = scenario.limits(v);
        Ok(Tracked {
            id: v.vehicle_id(),
            approach: v.approach,
            turn: v.turn,
            limits,
            preference: v.preference(),
            scale: lane_scale(net, &path),
            path,
            route: Arc::new(route),
            present: false,
            arrived: false,
            controlled: false,
            left_zone: false,
            released: false,
            forced: false,
            tight: false,
            zone_entry: None,
            zone_exit: None,
            brakes: BrakeCounter::new(limits.max_speed_mps.0),
            profile: None,
            centre: Point2::default(),
            heading: Radians::ZERO,
            speed: MetersPerSecond::ZERO,
            accel: MetersPerSecond2::ZERO,
            along: Meters::ZERO,
            checked: None,
            prev_accel: None,
            max_jerk: 0.0,
            off_plan: false,
            plan_clean: false,
        })
    }

    /// The route polyline of a vehicle (world frame), as handed to the planner.
    pub fn route_of(&self, id: &VehicleId) -> Option<&Arc<RoutePolyline>> {
        self.index.get(id).map(|&i| &self.vehicles[i].route)
    }

    /// The planner settings.
    pub fn settings(&self) -> &PlannerSettings { &self.settings }

    /// The method's name (`None` for SUMO's own control).
    pub fn method_name(&self) -> Option<&'static str> { self.method.as_ref().map(|m| m.name()) }

    /// Whether the safety guard and the deadlock breaker act (`[controller] guard`).
    pub fn guard_enabled(&self) -> bool { self.guard_on }

    /// Whether every scenario vehicle has arrived.
    pub fn all_arrived(&self) -> bool { self.vehicles.iter().all(|v| v.arrived) }

    /// Process one step: update states from `res` (time `res.time` − step length), run a planning cycle when one
    /// is due, and fill `out` with the commands for the next step and the rows to log.
    pub fn on_step(&mut self, res: &StepResult, clock: &dyn StageClock, out: &mut StepOutput) -> Result<(), CosimError> {
        out.clear();
        // TraCI's time after a step is the start of the next one; SUMO labels the states it
        // reached (fcd, tripinfo, collisions) with the step's own time. Use SUMO's label.
        let now = Seconds((res.time.0 - self.sumo_step.0).max(0.0));
        for id in &res.arrived {
            if let Some(&i) = self.index.get(id) {
                let v = &mut self.vehicles[i];
                v.present = false;
                v.arrived = true;
                v.controlled = false;
                if v.zone_entry.is_some() && v.zone_exit.is_none() {
                    v.zone_exit = Some(now);
                }
            }
        }
        // 1. Observe.
        for s in &res.vehicles {
            let Some(&i) = self.index.get(&s.id) else { continue };
            let v = &mut self.vehicles[i];
            let (Some(front), Some(angle)) = (s.position, s.angle) else { continue };
            let heading = sumo_angle_to_heading(angle);
            let half = v.limits.length_m.0 * 0.5;
            v.centre = Point2::new(front.x.0 - half * heading.0.cos(), front.y.0 - half * heading.0.sin());
            v.heading = heading;
            v.speed = s.speed.unwrap_or(v.speed);
            v.accel = s.acceleration.unwrap_or(MetersPerSecond2::ZERO);
            let lane_k = s.lane_id.as_deref().and_then(|l| v.path.lanes.iter().position(|p| p == l));
            v.along = match (lane_k, s.lane_position) {
                (Some(k), Some(pos)) => Meters((v.path.lane_start[k].0 + pos.0 * v.scale[k] - half).max(0.0)),
                _ => v.route.project(v.centre),
            };
            v.present = true;
            v.brakes.step(v.speed.0);
            if v.controlled && v.along.0 - half > v.path.junction_exit().0 {
                v.controlled = false;
                v.released = true;
                v.profile = None;
                out.commands.push(Command::SpeedMode(v.id.clone(), SPEED_MODE_SUMO));
                out.commands.push(Command::Speed(v.id.clone(), MetersPerSecond(-1.0)));
            }
            let inside = in_zone(v.centre, self.zone);
            if inside && v.zone_entry.is_none() {
                v.zone_entry = Some(now);
            }
            if !inside && v.zone_entry.is_some() && !v.left_zone {
                v.left_zone = true;
                v.zone_exit = Some(now);
                if v.controlled {
                    v.controlled = false;
                    v.profile = None;
                    out.commands.push(Command::SpeedMode(v.id.clone(), SPEED_MODE_SUMO));
                    out.commands.push(Command::Speed(v.id.clone(), MetersPerSecond(-1.0)));
                }
            }
        }
        let group: Vec<(&str, Approach, Point2)> =
            self.vehicles.iter().filter(|v| v.present).map(|v| (v.id.as_str(), v.approach, v.centre)).collect();
        self.min_distance.step(now, &group);
        self.max_in_zone = self.max_in_zone.max(group.iter().filter(|g| in_zone(g.2, self.zone)).count());
        let bodies: Vec<(&str, Body)> = self
            .vehicles
            .iter()
            .filter(|v| v.present)
            .map(|v| {
                let body = Body { centre: v.centre, heading: v.heading.0, length: v.limits.length_m.0, width: v.limits.width_m.0 };
                (v.id.as_str(), body)
            })
            .collect();
        self.overlaps.step(now, &bodies);
        self.check_occupancy(now);

        // 2. Plan when due.
        if now.0 + 1e-9 >= self.next_plan.0 {
            while self.next_plan.0 <= now.0 + 1e-9 {
                self.next_plan += self.period;
            }
            self.plan(now, clock, out)?;
        }

        // 3. Commands (the plan's, the deadlock breaker, then the last-line guard) and rows.
        // With the guard off (`[controller] guard = false`) the vehicles execute the plan as is.
        let stop = if self.guard_on {
            self.break_deadlock(now);
            self.guard(now)
        } else {
            vec![false; self.vehicles.len()]
        };
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            if !v.present {
                continue;
            }
            let mut cmd = None;
            if v.controlled {
                // Euler integration: over the coming step the vehicle moves by v_cmd · dt.
                let speed = if stop[i] {
                    // Stop; SUMO clips the deceleration to the vehicle's maximum (speed mode bit 2).
                    MetersPerSecond::ZERO
                } else {
                    v.profile
                        .as_ref()
                        .and_then(|p| p.command(now, self.sumo_step, v.along, v.limits.max_speed_mps))
                        .unwrap_or(v.speed)
                };
                out.commands.push(Command::Speed(v.id.clone(), speed));
                cmd = Some(speed.0);
            }
            out.rows.push(VehicleRow {
                seed: self.seed,
                t: now.0,
                id: v.id.to_string(),
                x: v.centre.x.0,
                y: v.centre.y.0,
                along_m: v.along.0,
                speed: v.speed.0,
                accel: v.accel.0,
                cmd_speed: cmd,
                in_zone: in_zone(v.centre, self.zone),
            });
        }
        Ok(())
    }

    /// The last-line safety guard (beyond the paper): which controlled vehicles must stop now.
    ///
    /// Every SUMO step each present vehicle's motion over a short horizon (the largest stopping
    /// time `v_max / b` plus [`GUARD_EXTRA_S`]) is predicted step by step as SUMO will execute it:
    /// a controlled vehicle tracks its commanded profile (speed clipped to `[0, v_max]` and to the
    /// acceleration limits), an uncontrolled one keeps its speed. Its body (length × width
    /// enlarged by [`GUARD_MARGIN`] of its length on every side) is placed on its route polyline at
    /// the predicted distance. When two vehicles of different approaches would overlap, the one
    /// of lower priority is commanded to stop (at its maximal deceleration), unless stopping it
    /// cannot clear the conflict while stopping the other can (then the other stops); the
    /// prediction is repeated, and if a conflict remains, the other one stops too.
    /// Priority is a total order: a vehicle whose front is inside the junction box (or past it)
    /// before one that is not; then the one further along relative to its box entry; then the
    /// smaller id. A vehicle the IM does not control cannot be stopped. Each stop decision is
    /// counted in [`Controller::guard_interventions`] (once per vehicle and step).
    fn guard(&mut self, now: Seconds) -> Vec<bool> {
        let n = self.vehicles.len();
        let mut stop = vec![false; n];
        let dt = self.sumo_step.0.max(1e-3);
        let horizon = self
            .vehicles
            .iter()
            .filter(|v| v.present)
            .map(|v| v.limits.max_speed_mps.0 / v.limits.max_decel_mps2.0.max(1e-6))
            .fold(0.0, f64::max)
            + GUARD_EXTRA_S;
        let steps = ((horizon / dt).ceil() as usize).clamp(1, 400);
        // Whether a has priority over b (the order shared with the lab bridge).
        let before = |a: &Tracked, b: &Tracked| has_priority(&guard_key(a), &guard_key(b));
        for _ in 0..=n {
            let bodies: Vec<Option<Vec<Body>>> =
                (0..n).map(|i| self.vehicles[i].present.then(|| self.predict(i, now, dt, steps, stop[i]))).collect();
            let mut changed = false;
            // How far from its plan's target a vehicle may be and still count as on its plan.
            let tol = 0.5 * crate::core::occupancy::END_TOLERANCE_CELLS * self.settings.cell_size_m.0;
            for i in 0..n {
                for j in i + 1..n {
                    let (a, b) = (&self.vehicles[i], &self.vehicles[j]);
                    // Same approach: car following (SUMO's, speed mode bit 0) keeps them apart
                    // on a shared lane; only where their routes part inside the box (different
                    // turns, one of them in it) is the pair checked.
                    if a.approach == b.approach && (a.turn == b.turn || !(guard_key(a).in_box() || guard_key(b).in_box())) {
                        continue;
                    }
                    // Two vehicles driving body plans of the same cycle (`motion = "body"`): the IM
                    // checked their bodies against each other and they execute exactly that
                    // (`occupancy_violations`); the guard is for plans that were not checked or
                    // are not followed (a vehicle it stopped, one the breaker released).
                    let at_target = |v: &Tracked| v.profile.as_ref().and_then(|p| p.target(now)).is_some_and(|x| (x.0 - v.along.0).abs() <= tol);
                    let on_plan = |v: &Tracked, k: usize| v.controlled && !v.forced && !stop[k] && !v.off_plan && v.plan_clean && v.checked.is_some() && at_target(v);
                    if on_plan(a, i) && on_plan(b, j) && a.checked.as_ref().map(|c| c.0) == b.checked.as_ref().map(|c| c.0) {
                        continue;
                    }
                    let (Some(pa), Some(pb)) = (&bodies[i], &bodies[j]) else { continue };
                    if !any_overlap(pa, pb) {
                        continue;
                    }
                    let (hi, lo) = if before(a, b) { (i, j) } else { (j, i) };
                    let can = |k: usize| self.vehicles[k].controlled && !stop[k];
                    // Whether stopping `k` alone clears this pair.
                    let clears = |k: usize| {
                        let other = if k == i { pb } else { pa };
                        let stopped = self.predict(k, now, dt, steps, true);
                        !any_overlap(&stopped, other)
                    };
                    // The lower-priority vehicle stops; if that cannot clear the conflict but
                    // stopping the other can (it is the one in the way), the other stops.
                    let pick = if can(lo) && (clears(lo) || !can(hi) || !clears(hi)) {
                        Some(lo)
                    } else if can(hi) {
                        Some(hi)
                    } else {
                        None
                    };
                    if let Some(k) = pick {
                        stop[k] = true;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        self.guard_interventions += stop.iter().filter(|&&s| s).count() as u64;
        stop
    }

    /// The deadlock breaker (beyond the paper). The receding horizon can re-sample "wait first"
    /// for every vehicle cycle after cycle (or the guard can hold the vehicles the plan lets go):
    /// when every IM-controlled vehicle has stood still (speed below `0.05 · v_max`) for
    /// [`STALL_PERIODS`] planning periods, the vehicle first in the guard's priority order whose
    /// drive along its route at `v_max` the guard finds free of conflicts with the others
    /// (standing as they are) is released: it drives on and no longer follows the plan until it
    /// is handed back; the guard still stops it if a conflict appears. Vehicles already released
    /// count as standing when they stand (the guard stopped them). If no vehicle's drive is free
    /// with the guard's margin, a second pass tries each (released ones too) with its real body:
    /// one that passes is released *tight* and the guard predicts its body without margin until it
    /// is handed back (the others keep theirs).
    fn break_deadlock(&mut self, now: Seconds) {
        let ctl: Vec<usize> = (0..self.vehicles.len()).filter(|&i| self.vehicles[i].present && self.vehicles[i].controlled).collect();
        let still = !ctl.is_empty()
            && ctl.iter().all(|&i| {
                let v = &self.vehicles[i];
                v.speed.0 < 0.05 * v.limits.max_speed_mps.0
            });
        if !still {
            self.stall = Seconds::ZERO;
            return;
        }
        self.stall += self.sumo_step;
        if self.stall.0 + 1e-9 < STALL_PERIODS * self.period.0 {
            return;
        }
        self.stall = Seconds::ZERO;
        let mut order = ctl.clone();
        order.sort_by(|&a, &b| {
            let (va, vb) = (&self.vehicles[a], &self.vehicles[b]);
            right_of_way(&guard_key(va), &guard_key(vb))
        });
        let dt = self.sumo_step.0.max(1e-3);
        // First pass with the guard's margin; if no vehicle can go, a second pass with the
        // released vehicle's real body (a vehicle standing at the box edge can intrude on the
        // enlarged body of one crossing diagonally in front of it while the real bodies are
        // clear; each then waits for the other forever). Already released vehicles that stand
        // again (the guard stopped them) are candidates again in the second pass.
        for tight in [false, true] {
            for &i in &order {
                if self.vehicles[i].forced && (!tight || self.vehicles[i].tight) {
                    continue;
                }
                let saved = (self.vehicles[i].profile.take(), self.vehicles[i].forced, self.vehicles[i].tight);
                let v = &self.vehicles[i];
                let steps = (((v.limits.max_speed_mps.0 / v.limits.max_accel_mps2.0.max(1e-6)) + 2.0 * GUARD_EXTRA_S + 1.0) / dt).ceil() as usize;
                let end = self.vehicles[i].route.length();
                self.vehicles[i].profile = Some(drive_on(self.vehicles[i].along, end, now, self.sumo_step, self.vehicles[i].limits.max_speed_mps));
                self.vehicles[i].forced = true;
                self.vehicles[i].tight = tight;
                let mine = self.predict(i, now, dt, steps.clamp(1, 400), false);
                let free = ctl.iter().filter(|&&j| j != i && self.vehicles[j].approach != self.vehicles[i].approach).all(|&j| {
                    let theirs = self.predict(j, now, dt, steps.clamp(1, 400), true);
                    !any_overlap(&mine, &theirs)
                });
                if free {
                    self.deadlock_breaks += 1;
                    return;
                }
                (self.vehicles[i].profile, self.vehicles[i].forced, self.vehicles[i].tight) = saved;
            }
        }
    }

    /// The predicted bodies of vehicle `i` at steps 1..=steps (see [`Controller::guard`]).
    fn predict(&self, i: usize, now: Seconds, dt: f64, steps: usize, stop: bool) -> Vec<Body> {
        let v = &self.vehicles[i];
        let l = &v.limits;
        let margin = if v.tight { 0.0 } else { GUARD_MARGIN * l.length_m.0 };
        let (mut s, mut speed) = (v.along.0, v.speed.0);
        let mut out = Vec::with_capacity(steps);
        for k in 0..steps {
            let t = now.0 + dt * k as f64;
            let cmd = if !v.controlled {
                speed
            } else if stop {
                0.0
            } else {
                match v.profile.as_ref().and_then(|p| p.target(Seconds(t + dt))) {
                    Some(target) => ((target.0 - s) / dt).clamp(0.0, l.max_speed_mps.0),
                    None => speed,
                }
            };
            speed = cmd.clamp((speed - l.max_decel_mps2.0 * dt).max(0.0), speed + l.max_accel_mps2.0 * dt);
            s += speed * dt;
            let along = Meters(s.min(v.route.length().0));
            let centre = v.route.point_at(along);
            let heading = v.route.heading_at(along).0;
            out.push(Body { centre, heading, length: l.length_m.0 + 2.0 * margin, width: l.width_m.0 + 2.0 * margin });
        }
        out
    }

    fn plan(&mut self, now: Seconds, clock: &dyn StageClock, out: &mut StepOutput) -> Result<(), CosimError> {
        self.snapshot.time = now;
        self.snapshot.vehicles.clear();
        for v in &self.vehicles {
            if v.present && !v.left_zone {
                self.snapshot.vehicles.push(VehicleState {
                    id: v.id.clone(),
                    approach: v.approach,
                    position: v.centre,
                    heading: v.heading,
                    // SUMO integrates positions with the speed of the step (Euler), so its speed is
                    // the mean over the last step: the speed now is half a step of acceleration on.
                    speed: MetersPerSecond((v.speed.0 + 0.5 * v.accel.0 * self.sumo_step.0).clamp(0.0, v.limits.max_speed_mps.0)),
                    accel: v.accel,
                    along: v.along,
                    route: v.route.clone(),
                    preference: v.preference,
                    limits: v.limits,
                });
            }
        }
        if self.snapshot.vehicles.is_empty() {
            return Ok(());
        }
        let Some(method) = self.method.as_mut() else { return Ok(()) };
        let mp = method.step(&self.snapshot, clock)?;
        let (plan, schedules) = (mp.plan, mp.speeds);
        self.executed_conflicts += u64::from(mp.diagnostics.executed_conflicts);
        self.holds += u64::from(mp.diagnostics.holds);
        self.method_fallbacks += u64::from(mp.diagnostics.fallbacks);
        self.cycles += 1;
        if plan.ce.status == crate::core::ce::CeStatus::FallbackP0 && plan.ce.error.is_some() {
            self.ce_fallbacks += 1;
        }
        if method.name() == "ce" {
            let key = serde_json::to_value(plan.ce.status).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
            *self.ce_status_counts.entry(key).or_insert(0) += 1;
        }
        let t = &plan.timings;
        if t.cycle.0 > self.period.0 {
            self.cycles_over_budget += 1;
        }
        for (k, d) in [t.library, t.risk, t.ce, t.sample, t.refine, t.cycle].into_iter().enumerate() {
            self.stage_samples[k].push(d.0);
        }
        for (k, vp) in plan.vehicles.iter().enumerate() {
            let Some(&i) = self.index.get(&vp.id) else { continue };
            let step_s = self.settings.step_s;
            let v = &mut self.vehicles[i];
            if vp.status == VehicleStatus::Planned && !v.forced {
                v.profile = match schedules.get(k).and_then(Option::as_ref) {
                    Some(ss) => Some(profile_of_schedule(ss, v.along, now)),
                    None => match vp.motion.as_ref() {
                        Some(m) => Some(profile_of_motion(m, vp, now, self.sumo_step)),
                        None => profile_of(vp, v, now, step_s, self.sumo_step),
                    },
                };
                if !v.controlled && !v.released && in_zone(v.centre, self.zone) && v.profile.is_some() {
                    v.controlled = true;
                    out.commands.push(Command::SpeedMode(v.id.clone(), SPEED_MODE_IM));
                }
                if v.controlled && matches!(vp.refinement.as_ref().map(|r| &r.status), Some(RefineStatus::Fallback { .. })) {
                    self.qp_fallbacks_controlled += 1;
                }
                if v.controlled {
                    self.controlled_plan_cycles += 1;
                }
                v.checked = (vp.motion.is_some() && !vp.footprint.is_empty()).then(|| (now, vp.footprint.clone()));
                v.plan_clean = !vp.conflicted;
            }
            out.plan_rows.push(plan_row(self.seed, &plan, vp, v.along));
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
        for v in self.vehicles.iter_mut() {
            if !(v.present && v.controlled && !v.forced) {
                v.prev_accel = None;
                continue;
            }
            if let Some(a0) = v.prev_accel {
                v.max_jerk = v.max_jerk.max((v.accel.0 - a0).abs() / dt);
                self.max_jerk_mps3 = self.max_jerk_mps3.max(v.max_jerk);
            }
            v.prev_accel = Some(v.accel.0);
            let (Some(frame), Some((t0, rows))) = (self.frame.as_ref(), v.checked.as_ref()) else { continue };
            let u = (now.0 - t0.0) / step_s;
            if u < -1e-9 || rows.is_empty() {
                continue;
            }
            // Rows: t = 0 the plan time, t ≥ 1 the step [t-1, t]; past the horizon the last row.
            let k_hi = ((u - 1e-9).ceil().max(0.0) as usize).min(rows.len() - 1);
            let k_lo = ((u + 1e-9).floor().max(0.0) as usize + 1).min(rows.len() - 1);
            let allowed = |c: &Cell| rows[k_hi].binary_search(c).is_ok() || rows[k_lo].binary_search(c).is_ok() || (u < 1e-9 && rows[0].binary_search(c).is_ok());
            cells.clear();
            let raster = BodyRaster::build(&v.route, v.along.0, v.along.0, v.limits.length_m.0, v.limits.width_m.0, frame);
            raster.cells_between(v.along.0, v.along.0, &mut cells);
            self.occupancy_checks += 1;
            v.off_plan = cells.iter().any(|c| !allowed(c));
            if let Some(c) = cells.iter().find(|c| !allowed(c)) {
                self.occupancy_violations += 1;
                if self.occupancy_examples.len() < 5 {
                    self.occupancy_examples.push((now.0, v.id.to_string(), (c.x, c.y)));
                }
            }
        }
    }

    /// Per-vehicle outcomes (for the summary).
    pub fn outcomes(&self) -> Vec<VehicleOutcome> {
        self.vehicles
            .iter()
            .map(|v| VehicleOutcome {
                id: v.id.clone(),
                approach: v.approach,
                turn: v.turn,
                length: v.limits.length_m,
                arrived: v.arrived,
                brakes: v.brakes.count,
                max_jerk_mps3: v.max_jerk,
                zone_entry: v.zone_entry,
                zone_exit: v.zone_exit,
                box_in_out: (v.path.junction_entry(), v.path.junction_exit()),
                lanes: v.path.lanes.clone(),
            })
            .collect()
    }
}

/// The target profile of an explicit speed schedule (MPC): the along-route positions it reaches.
fn profile_of_schedule(ss: &SpeedSchedule, along: Meters, now: Seconds) -> Profile {
    let mut a = vec![along];
    for v in &ss.speeds {
        let last = a[a.len() - 1];
        a.push(last + *v * ss.dt);
    }
    Profile { t0: now, dt: ss.dt, along: a }
}

/// The target profile of a planned motion (`motion = "body"`): its samples as they are — the
/// motion the IM checked. A motion whose grid trajectory reaches the last cell of its grid path
/// (leaving) goes on at its final speed after the horizon (the next plan or the hand-back after
/// the box takes over well before).
fn profile_of_motion(m: &crate::core::motion::AlongMotion, vp: &VehiclePlan, now: Seconds, dt: Seconds) -> Profile {
    // Sampled at the SUMO step (exact between the motion's samples), so that the speed commands
    // are the motion's own.
    let n = ((m.duration() / dt.0).ceil() as usize).min(1_000_000);
    let mut along: Vec<Meters> = (0..=n).map(|k| Meters(m.at(dt.0 * k as f64).0)).collect();
    let leaving = match (vp.path.as_ref(), vp.path_indices.last()) {
        (Some(p), Some(&ix)) => ix as usize + 1 >= p.len(),
        _ => false,
    };
    if leaving {
        let v_end = m.v.last().copied().unwrap_or(0.0);
        let last = m.s.last().copied().unwrap_or(0.0);
        for i in 1..=(10 * n.max(1)) {
            along.push(Meters(last + v_end * dt.0 * i as f64));
        }
    }
    Profile { t0: now, dt, along }
}

/// Whether two predictions overlap at some common step. A bounding-circle test per step skips
/// the separating-axis test for bodies far apart (the common case with many vehicles).
fn any_overlap(a: &[Body], b: &[Body]) -> bool {
    a.iter().zip(b).any(|(x, y)| {
        let r = 0.5 * (x.length.hypot(x.width) + y.length.hypot(y.width));
        let (dx, dy) = (x.centre.x.0 - y.centre.x.0, x.centre.y.0 - y.centre.y.0);
        dx * dx + dy * dy < r * r && x.overlaps(y)
    })
}

/// The guard's priority key of a vehicle: how far its front is past its box entry
/// ([`crate::core::priority`]).
fn guard_key(v: &Tracked) -> PriorityKey<'_> { PriorityKey::new(&v.id, v.along, v.limits.length_m, v.path.junction_entry()) }

/// A profile driving on along the route at `v_max` from `along` to `end` (the deadlock breaker's).
fn drive_on(along: Meters, end: Meters, now: Seconds, step: Seconds, v_max: MetersPerSecond) -> Profile {
    let n = ((((end.0 - along.0).max(0.0) / (v_max.0 * step.0).max(1e-6)).ceil() as usize) + 2).min(100_000);
    Profile { t0: now, dt: step, along: (0..n).map(|k| Meters(along.0 + v_max.0 * step.0 * k as f64)).collect() }
}

/// The target profile of a planned vehicle: from its refined trajectory when the planner
/// produced one (the trajectory's position every SUMO step, projected onto the route), else from
/// its grid trajectory (see [`grid_profile`]).
///
/// The grid path ends at the edge of the control zone, where the library can only "stay"; a
/// vehicle whose trajectory reaches the last path cell is leaving, so from that moment on its
/// target keeps advancing at its speed there (at least one cell per grid step, at most `v_max`).
fn profile_of(vp: &VehiclePlan, v: &Tracked, now: Seconds, step_s: Seconds, sumo_step: Seconds) -> Option<Profile> {
    let path = vp.path.as_ref()?;
    let Some(refined) = vp.refinement.as_ref() else { return grid_profile(vp, v, now, step_s) };
    // A braking fallback of a vehicle standing still is "stay", whatever the grid trajectory the
    // IM checked says: at some positions in a cell no Bézier in the corridor restarts from rest,
    // and the vehicle would stay there cycle after cycle (seen under continuous traffic: queues
    // frozen for minutes). Such a vehicle follows its grid trajectory instead (cell middles at
    // the grid steps; SUMO clips the acceleration), the guard still applies.
    if refined.status.is_fallback() && v.speed.0 < 0.05 * v.limits.max_speed_mps.0 && vp.path_indices.windows(2).any(|w| w[1] > w[0]) {
        return grid_profile(vp, v, now, step_s);
    }
    let traj = &refined.trajectory;
    let last = path.len().saturating_sub(1);
    let k_exit = vp.path_indices.iter().position(|&ix| ix as usize >= last);
    let t_exit = k_exit.map(|k| step_s.0 * k as f64);
    let horizon = traj.duration().0;
    let n = ((horizon / sumo_step.0).ceil() as usize).clamp(1, 100_000);
    let cell = (path.along_range(last).1 .0 - path.along_range(last).0 .0).max(1e-3);
    let v_max = v.limits.max_speed_mps.0;
    let mut along = Vec::with_capacity(n + 1);
    along.push(v.along);
    let mut exit: Option<(f64, f64)> = None; // (time, speed) from which the target extrapolates
    let s0 = v.route.project(traj.eval(Seconds(0.0)).pos).0;
    for k in 1..=n {
        let t = (sumo_step.0 * k as f64).min(horizon);
        let prev = along[k - 1].0;
        let a = match (t_exit, exit) {
            (_, Some((te, ve))) => prev + ve * (t - te).min(sumo_step.0),
            (Some(te), None) if t >= te => {
                let ve = traj.speed_at(Seconds(te)).0.max(cell / step_s.0).min(v_max);
                exit = Some((te, ve));
                prev + ve * sumo_step.0
            }
            // Displacement along the route relative to the trajectory's start, so that the
            // vehicle's centre being off the centre line (chord of a turn) cancels out.
            _ => (v.along.0 + v.route.project(traj.eval(Seconds(t)).pos).0 - s0).max(prev),
        };
        along.push(Meters(a));
    }
    Some(Profile { t0: now, dt: sumo_step, along })
}

/// The target profile from the grid trajectory alone: at grid time step `k` the vehicle is to
/// be at the middle of path cell `path_indices[k]` (now: where it is).
fn grid_profile(vp: &VehiclePlan, v: &Tracked, now: Seconds, step_s: Seconds) -> Option<Profile> {
    let path = vp.path.as_ref()?;
    if vp.path_indices.is_empty() {
        return None;
    }
    let last = path.len().saturating_sub(1);
    let mut along = vec![v.along];
    let mut beyond = 0.0;
    for &ix in vp.path_indices.iter().skip(1) {
        let (a, b) = path.along_range(ix as usize);
        let mid = 0.5 * (a.0 + b.0);
        if ix as usize >= last {
            beyond += (b.0 - a.0).max(1e-3);
            along.push(Meters(mid + beyond));
        } else {
            // Never ask a vehicle to back up (it may already be past the cell middle).
            along.push(Meters(mid.max(v.along.0)));
        }
    }
    for k in 1..along.len() {
        if along[k].0 < along[k - 1].0 {
            along[k] = along[k - 1];
        }
    }
    Some(Profile { t0: now, dt: step_s, along })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_interpolates_holds_and_tracks() {
        let p = Profile { t0: Seconds(1.0), dt: Seconds(0.5), along: vec![Meters(0.0), Meters(1.0)] };
        assert_eq!(p.target(Seconds(0.0)), Some(Meters(0.0)));
        assert_eq!(p.target(Seconds(1.25)), Some(Meters(0.5)));
        assert_eq!(p.target(Seconds(9.0)), Some(Meters(1.0)));
        // At 1.0 s and 0.1 m, the target 0.1 s later is 0.2 m: 1 m/s, capped at v_max.
        let v = p.command(Seconds(1.0), Seconds(0.1), Meters(0.1), MetersPerSecond(5.0)).unwrap();
        assert!((v.0 - 1.0).abs() < 1e-9);
        assert_eq!(p.command(Seconds(1.0), Seconds(0.1), Meters(0.1), MetersPerSecond(0.5)), Some(MetersPerSecond(0.5)));
        // Ahead of the target: stop, never reverse.
        assert_eq!(p.command(Seconds(1.0), Seconds(0.1), Meters(0.9), MetersPerSecond(5.0)), Some(MetersPerSecond(0.0)));
    }

    #[test]
    fn im_speed_mode_ignores_junction_keeps_following() {
        assert_eq!(SPEED_MODE_IM & 1, 1, "safe speed to the leader");
        assert_eq!(SPEED_MODE_IM & 8, 0, "no yielding to approaching foes");
        assert_eq!(SPEED_MODE_IM & 32, 32, "disregard foes inside the junction");
    }
}
