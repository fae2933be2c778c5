//! The supervisor: the decisions between a plan and the actuators, shared by the SUMO loop
//! (`crate::sumo::cosim`) and the lab bridge (`crate::bridge`). Sans-IO: it takes an observation
//! (vehicle states, time) and the current plan and returns actuations; the adapters only
//! observe (TraCI results, poses) and actuate (TraCI commands, Ackermann commands).
//!
//! ```text
//! observe (adapter) ──► Supervisor::observe      phases: hand-back past the box / the zone
//!                        Supervisor::apply_plan   which motion the plan gives (motion::read_plan),
//!                                                 its target profile, take-over in the zone
//!                        Supervisor::actuate      deadlock breaker, last-line guard, speed per
//!                                                 controlled vehicle ──► actuate (adapter)
//! ```
//!
//! * [`motion`]: the reading of a plan into motion ([`motion::Motion`]: schedule / body /
//!   refined / grid / cruise / hold) and the along-route target profiles.
//! * [`guard`]: the SUMO loop's last-line guard (predicts the vehicles' tracking of their
//!   profiles) and deadlock breaker, over the supervisor's vehicles.
//! * [`footprint`]: the lab's footprint guard and the breaker's free-drive test (the cars' poses
//!   are noisy and their speed lags: it predicts at the about-to-be-commanded speed).
//! * [`body`]: the one rectangle-overlap test.
//!
//! Both guards and both breakers use the right-of-way order of [`crate::core::priority`] and the
//! one stall rule ([`stall_due`], [`STALL_PERIODS`]).

pub mod body;
pub mod footprint;
pub mod guard;
pub mod motion;

use crate::core::baselines::SpeedSchedule;
use crate::core::geometry::RoutePolyline;
use crate::core::ids::{Cell, VehicleId};
use crate::core::planner::{Plan, VehicleStatus};
use crate::core::refine::RefineStatus;
use crate::core::settings::{Approach, PlannerSettings, Turn, VehicleLimits};
use crate::core::units::{Meters, MetersPerSecond, Seconds};
use motion::{Motion, Profile, Reading, Start};
use std::sync::Arc;

/// Planning periods every supervised vehicle must have stood still before the deadlock breaker
/// acts (both adapters). Three periods (0.6 s at the usual 0.2 s): long enough that a vehicle
/// waiting one replanning for a crossing one to pass is not taken for a deadlock, short enough
/// that a real one costs little time. The SUMO loop always used 3, so its outputs stay as they
/// were (golden and reproducibility tests; `ceim compare` of the paper scenarios identical with
/// and without the guard). The bridge used 5 for the lab cars' speed lag and pose noise; its
/// stand-still test already absorbs both (a car stands when it moved less than 3 cm along its
/// route, the pose noise is ~2 mm), and the simulated lab's scenarios cross without any break
/// either way (`tests/bridge_crossing.rs`).
pub const STALL_PERIODS: f64 = 3.0;

/// Whether vehicles that have all stood still for `still` should have a deadlock broken, at the
/// planning period `period`.
pub fn stall_due(still: Seconds, period: Seconds) -> bool { still.0 + 1e-9 >= STALL_PERIODS * period.0 }

/// Where a supervised vehicle is in its run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Not in the simulation yet.
    Absent,
    /// Present, driven by the simulator's own model (not yet taken over, or never).
    Free,
    /// Taken over: follows its plan's profile.
    Planned,
    /// Released by the deadlock breaker: drives on along its route (the guard still applies)
    /// instead of following the plan, until it is handed back.
    Forced,
    /// Handed back after clearing the box or leaving the zone: never taken over again.
    HandedBack,
    /// Arrived (left the simulation).
    Arrived,
}

impl Phase {
    /// In the simulation.
    pub fn present(self) -> bool { matches!(self, Phase::Free | Phase::Planned | Phase::Forced | Phase::HandedBack) }
    /// Driven by the supervisor.
    pub fn controlled(self) -> bool { matches!(self, Phase::Planned | Phase::Forced) }
}

/// One vehicle as the supervisor sees it: what it knows of the vehicle, the observation of the
/// current step, and its decisions so far.
#[derive(Debug, Clone)]
pub struct Supervised {
    /// Vehicle id.
    pub id: VehicleId,
    /// Approach.
    pub approach: Approach,
    /// Movement.
    pub turn: Turn,
    /// Size and dynamic limits.
    pub limits: VehicleLimits,
    /// Route polyline (world frame).
    pub route: Arc<RoutePolyline>,
    /// Along-route distance of the junction box entry and exit.
    pub box_in_out: (Meters, Meters),
    /// Phase.
    pub phase: Phase,
    /// Released by the deadlock breaker's second pass: the guard predicts its body without the
    /// [`guard::GUARD_MARGIN`] (its real size), see [`guard::break_deadlock`]; kept after hand-back.
    pub tight: bool,
    /// Observed along-route distance (of the centre), metres.
    pub along: Meters,
    /// Observed speed.
    pub speed: MetersPerSecond,
    /// Whether its centre is in the control zone (observed).
    pub in_zone: bool,
    /// Zone entry time.
    pub zone_entry: Option<Seconds>,
    /// Zone exit time (also set at arrival inside the zone).
    pub zone_exit: Option<Seconds>,
    /// The target profile it follows while controlled.
    pub profile: Option<Profile>,
    /// `motion = "body"`: the body footprint the IM checked for the vehicle's current plan
    /// (plan time, rows per grid step `t = 0..`), for the occupancy check and the guard.
    pub checked: Option<(Seconds, Vec<Vec<Cell>>)>,
    /// Its body covers a cell outside its checked footprint now (it does not follow its plan).
    pub off_plan: bool,
    /// Its current plan's choice is in no conflict the safety layer left: only then may the guard
    /// trust it against the other vehicles of that cycle.
    pub plan_clean: bool,
}

impl Supervised {
    /// A vehicle not yet in the simulation.
    pub fn new(id: VehicleId, approach: Approach, turn: Turn, limits: VehicleLimits, route: Arc<RoutePolyline>, box_in_out: (Meters, Meters)) -> Supervised {
        Supervised {
            id,
            approach,
            turn,
            limits,
            route,
            box_in_out,
            phase: Phase::Absent,
            tight: false,
            along: Meters::ZERO,
            speed: MetersPerSecond::ZERO,
            in_zone: false,
            zone_entry: None,
            zone_exit: None,
            profile: None,
            checked: None,
            off_plan: false,
            plan_clean: false,
        }
    }

    /// Whether its body has cleared its box (its rear is past the box exit).
    pub fn cleared_box(&self) -> bool { self.along.0 - 0.5 * self.limits.length_m.0 > self.box_in_out.1 .0 }

    /// Whether it stands (below [`motion::STANDING_FRACTION`] of its top speed).
    pub fn standing(&self) -> bool { self.speed.0 < motion::STANDING_FRACTION * self.limits.max_speed_mps.0 }
}

/// What the adapter is to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Actuation {
    /// Take the vehicle over (SUMO: the IM speed mode).
    TakeOver(VehicleId),
    /// Hand it back to the simulator's own model.
    HandBack(VehicleId),
    /// Command this speed over the coming step.
    Speed(VehicleId, MetersPerSecond),
}

/// The supervisor's counters (`summary.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SupervisorStats {
    /// Stop commands of the last-line safety guard (vehicles × steps).
    pub guard_interventions: u64,
    /// Times the deadlock breaker released a vehicle.
    pub deadlock_breaks: u64,
    /// Vehicle-cycles whose refinement fell back while the supervisor drove the vehicle: the
    /// fallbacks that reach the actuators.
    pub qp_fallbacks_controlled: u64,
    /// Vehicle-cycles of planned vehicles the supervisor drove (the denominator of the
    /// refinement fallback share).
    pub controlled_plan_cycles: u64,
}

/// The supervisor of the SUMO loop (see the module docs).
#[derive(Debug, Clone)]
pub struct Supervisor {
    /// Whether the guard and the deadlock breaker act (`[controller] guard`).
    pub guard_on: bool,
    period: Seconds,
    step_s: Seconds,
    cell_size: Meters,
    sumo_step: Seconds,
    stall: Seconds,
    /// When the last plan was applied ([`Supervisor::apply_plan`]).
    last_plan: Option<Seconds>,
    /// Counters.
    pub stats: SupervisorStats,
}

impl Supervisor {
    /// A supervisor for `settings` (planning period, grid step, cell size) at the simulator step
    /// `sumo_step`.
    pub fn new(settings: &PlannerSettings, sumo_step: Seconds, guard_on: bool) -> Supervisor {
        Supervisor {
            guard_on,
            period: settings.planning_period_s,
            step_s: settings.step_s,
            cell_size: settings.cell_size_m,
            sumo_step,
            stall: Seconds::ZERO,
            last_plan: None,
            stats: SupervisorStats::default(),
        }
    }

    /// The observation of one vehicle at `now` has been written into `v` (`along`, `speed`,
    /// `in_zone`; [`Phase::Free`] when it has just appeared): phase changes and the hand-backs.
    /// A controlled vehicle whose body has cleared the box is handed back (past the box only car
    /// following is left, which the simulator does), as is one leaving the zone.
    pub fn observe(&mut self, v: &mut Supervised, now: Seconds, out: &mut Vec<Actuation>) {
        if v.phase.controlled() && v.cleared_box() {
            v.phase = Phase::HandedBack;
            v.profile = None;
            out.push(Actuation::HandBack(v.id.clone()));
        }
        if v.in_zone && v.zone_entry.is_none() {
            v.zone_entry = Some(now);
        }
        if !v.in_zone && v.zone_entry.is_some() && v.zone_exit.is_none() {
            v.zone_exit = Some(now);
            if v.phase.controlled() {
                v.phase = Phase::HandedBack;
                v.profile = None;
                out.push(Actuation::HandBack(v.id.clone()));
            }
        }
    }

    /// The vehicle arrived at `now`.
    pub fn arrived(&mut self, v: &mut Supervised, now: Seconds) {
        v.phase = Phase::Arrived;
        if v.zone_entry.is_some() && v.zone_exit.is_none() {
            v.zone_exit = Some(now);
        }
    }

    /// Whether `v` is to be planned (present, not yet out of the zone).
    pub fn plans(v: &Supervised) -> bool { v.phase.present() && v.zone_exit.is_none() }

    /// Apply the plan of a cycle at `now`: each planned vehicle (not released by the breaker)
    /// gets the target profile of the motion its plan says ([`motion::read_plan`]); a vehicle in
    /// the zone with a profile is taken over. `index` maps the plan's vehicles onto `vehicles`,
    /// `schedules` are the method's explicit speed schedules (per plan vehicle).
    pub fn apply_plan(&mut self, vehicles: &mut [Supervised], index: impl Fn(&VehicleId) -> Option<usize>, plan: &Plan, schedules: &[Option<SpeedSchedule>], now: Seconds, out: &mut Vec<Actuation>) {
        self.last_plan = Some(now);
        for (k, vp) in plan.vehicles.iter().enumerate() {
            let Some(i) = index(&vp.id) else { continue };
            let v = &mut vehicles[i];
            if vp.status != VehicleStatus::Planned || v.phase == Phase::Forced {
                continue;
            }
            let m = motion::read_plan(vp, schedules.get(k).and_then(Option::as_ref), v.speed, v.limits.max_speed_mps, Reading::default());
            let start = Start { along: v.along, route: &v.route, v_max: v.limits.max_speed_mps };
            v.profile = motion::profile(m, vp, start, now, self.step_s, self.sumo_step);
            debug_assert!(!matches!(m, Motion::Cruise));
            if v.phase == Phase::Free && v.in_zone && v.profile.is_some() {
                v.phase = Phase::Planned;
                out.push(Actuation::TakeOver(v.id.clone()));
            }
            if v.phase.controlled() {
                if matches!(vp.refinement.as_ref().map(|r| &r.status), Some(RefineStatus::Fallback { .. })) {
                    self.stats.qp_fallbacks_controlled += 1;
                }
                self.stats.controlled_plan_cycles += 1;
            }
            v.checked = (vp.motion.is_some() && !vp.footprint.is_empty()).then(|| (now, vp.footprint.clone()));
            v.plan_clean = !vp.conflicted;
        }
    }

    /// Every step at `now`: the deadlock breaker, then the last-line guard (both when the guard
    /// is on), then the speed of every controlled vehicle: its profile's command (`None` keeps
    /// its speed), or 0 when the guard stops it. Returns, per vehicle, the commanded speed.
    pub fn actuate(&mut self, vehicles: &mut [Supervised], now: Seconds, out: &mut Vec<Actuation>) -> Vec<Option<MetersPerSecond>> {
        let stop = if self.guard_on {
            if guard::break_deadlock(vehicles, &mut self.stall, now, self.sumo_step, self.period) {
                self.stats.deadlock_breaks += 1;
            }
            let tol = Meters(0.5 * crate::core::occupancy::END_TOLERANCE_CELLS * self.cell_size.0);
            // A vehicle entering the zone is taken over at the next planning cycle: a period
            // after the last (and a step, for cycles that fall between the simulator's steps).
            let takeover = self.last_plan.map(|t| guard::TakeOver { since: t, by: t + self.period + self.sumo_step });
            let stop = guard::guard(vehicles, now, self.sumo_step, tol, takeover);
            self.stats.guard_interventions += stop.iter().filter(|&&s| s).count() as u64;
            stop
        } else {
            vec![false; vehicles.len()]
        };
        let mut speeds = vec![None; vehicles.len()];
        for (i, v) in vehicles.iter().enumerate() {
            if !v.phase.controlled() {
                continue;
            }
            // Euler integration: over the coming step the vehicle moves by v_cmd · dt.
            let speed = if stop[i] {
                // Stop; SUMO clips the deceleration to the vehicle's maximum (speed mode bit 2).
                MetersPerSecond::ZERO
            } else {
                v.profile.as_ref().and_then(|p| p.command(now, self.sumo_step, v.along, v.limits.max_speed_mps)).unwrap_or(v.speed)
            };
            out.push(Actuation::Speed(v.id.clone(), speed));
            speeds[i] = Some(speed);
        }
        speeds
    }
}
