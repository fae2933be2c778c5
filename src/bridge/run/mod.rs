//! The bridge loop, in the library so that tests run it in-process against a lab simulator.
//!
//! Every control period (`control_rate_hz`, default 50 Hz):
//! 1. read the link: poses (mocap frame → crossroad frame, projected onto the car's route for
//!    `along`, speed estimated from successive poses), the e-stop, (re)connects and losses;
//! 2. every planning period, once every car has been seen: build a [`Snapshot`] (a car whose
//!    pose is stale enters at its last pose with speed 0) and call the shared
//!    [`Planner::step`]; each planned car's refined trajectory (the planner's own
//!    `VehiclePlan::refinement`, started from the previous reference's speed and acceleration)
//!    becomes its 2-D reference; cars before or past the grid cruise along their route;
//! 3. the footprint guard ([`footprint_guard`]) and, when every planned car has stood still for
//!    [`STALL_PERIODS`] planning periods, the deadlock breaker (releases the first car in the
//!    shared right-of-way order whose drive is free: it cruises out);
//! 4. per car, the watchdog ([`decide`]) either lets the controller ([`track`] / [`cruise`])
//!    command it or sends a stop; every stop and resume is reported with its cause;
//! 5. publish the commands (`AckermannDriveStamped`) and, after each plan, the planned paths
//!    (`nav_msgs/Path`, mocap frame).
//!
//! Every incoming pose passes the plausibility gate ([`PoseGate`]) first; a rejected one counts
//! as no pose. After any link loss (and at start) a car has no pose and no plan: only stops go
//! out until every car has a pose received on the new connection and a plan computed from
//! those poses. While no new pose of a car has arrived since its previous command, its
//! commanded speed does not rise.
//!
//! Stamps are ROS time ([`RosClock`]: the poses' clock, or the epoch wall clock while no
//! stamped pose has arrived), monotone per topic, with per-topic ROS 1 `seq` ([`Stamper`]).
//!
//! On exit (stop flag, e.g. Ctrl-C, or the time limit, or every car at its route's end) a stop
//! command is sent to every car before the link is closed.

//!
//! Files: this one (the loop, its state and its summary), `inputs` (the link: poses, e-stop,
//! events), `plans` (the planning worker and the plans' references), `drive` (guard, deadlock
//! breaker, watchdog, commands), `record` (`--record`: CSV and rosbag2).

mod drive;
mod inputs;
mod plans;
mod record;

pub use record::{bag_topics, BAG_DIR};
use plans::{PlanOutcome, PlanRequest, PlanWorker};
use record::{csv_row, Recorder};

use super::bag::{BagMsg, BagWriter};
use super::clock::{RosClock, Stamper};
use super::config::{CarConfig, LabConfig};
use super::control::{cruise, decide, track, CarModel, CarSafety, Command, Observed, Reference, SafetyInputs, StopCause, Transition};
use crate::supervise::footprint::{footprint_guard, release_first, GuardCar};
use crate::supervise::motion::{read_plan, Motion, Reading};
use crate::supervise::{stall_due, STALL_PERIODS};
use super::gate::{PoseGate, PoseReject};
use super::link::{Backoff, Link, LinkEvent, LinkSetup};
use super::rosbridge::{AckermannDrive, AckermannDriveStamped, BoolMsg, Header, MsgType, Op, PathMsg, PoseStamped, RosVersion, Stamp};
use crate::core::geometry::{box_entry_along, crossroad_route, GeometryError, RoutePolyline};
use crate::core::ids::VehicleId;
use crate::core::planner::{Planner, PlannerError, Snapshot, StageClock, VehicleState, VehicleStatus};
use crate::core::settings::{InvalidSetting, VehicleLimits};
use crate::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Why the bridge could not start or had to abort.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The configuration is invalid.
    #[error("config: {0}")]
    Config(#[from] InvalidSetting),
    /// The planner could not be built.
    #[error("planner: {0}")]
    Planner(#[from] PlannerError),
    /// A car's route could not be built.
    #[error("car {car}: route: {source}")]
    Route {
        /// The car.
        car: String,
        /// Why.
        #[source]
        source: GeometryError,
    },
    /// The planning thread could not be started.
    #[error("spawn planning thread: {0}")]
    Spawn(std::io::Error),
    /// The record directory could not be written.
    #[error("record {path}: {reason}")]
    Record {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

/// Something worth logging.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Link up (attempt 1 = first connect).
    Connected {
        /// Bridge time, seconds.
        t: f64,
        /// Connect count.
        attempt: u32,
    },
    /// Link down, or a failed attempt.
    Disconnected {
        /// Bridge time, seconds.
        t: f64,
        /// Why.
        reason: String,
        /// Whether it had been up.
        was_up: bool,
    },
    /// A car is commanded to stop.
    Stop {
        /// Bridge time, seconds.
        t: f64,
        /// The car.
        car: String,
        /// Why.
        cause: StopCause,
    },
    /// A car drives again.
    Resume {
        /// Bridge time, seconds.
        t: f64,
        /// The car.
        car: String,
    },
    /// The e-stop changed.
    EStop {
        /// Bridge time, seconds.
        t: f64,
        /// Engaged.
        on: bool,
    },
    /// A planning cycle failed (every car stops).
    PlanFailed {
        /// Bridge time, seconds.
        t: f64,
        /// The planner's error.
        error: String,
    },
    /// The deadlock breaker released a car: every planned car had stood still for
    /// [`STALL_PERIODS`] planning periods; this one (the first in the right-of-way order whose
    /// drive is free) cruises out instead of following the plan, until it leaves the grid.
    DeadlockBreak {
        /// Bridge time, seconds.
        t: f64,
        /// The car.
        car: String,
    },
    /// A car's pose failed the plausibility gate: it counts as no pose until one passes again
    /// (logged once per car and episode).
    PoseRejected {
        /// Bridge time, seconds.
        t: f64,
        /// The car.
        car: String,
        /// Why (the first rejection of the episode).
        reason: PoseReject,
    },
    /// A car's poses pass the gate again after an episode of rejections.
    PosesAccepted {
        /// Bridge time, seconds.
        t: f64,
        /// The car.
        car: String,
        /// Poses rejected in the episode.
        rejected: u64,
    },
    /// A frame could not be used, or the server reported an error.
    BadFrame {
        /// Bridge time, seconds.
        t: f64,
        /// What.
        detail: String,
    },
}

impl std::fmt::Display for Event {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Event::Connected { t, attempt } => write!(f, "[{t:8.3}] link up (connect #{attempt}); stop sent to every car"),
            Event::Disconnected { t, reason, was_up: true } => write!(f, "[{t:8.3}] link lost: {reason}"),
            Event::Disconnected { t, reason, was_up: false } => write!(f, "[{t:8.3}] connect failed: {reason}"),
            Event::Stop { t, car, cause } => write!(f, "[{t:8.3}] STOP {car}: {cause}"),
            Event::Resume { t, car } => write!(f, "[{t:8.3}] drive {car}"),
            Event::EStop { t, on } => write!(f, "[{t:8.3}] e-stop {}", if *on { "ENGAGED" } else { "released" }),
            Event::PlanFailed { t, error } => write!(f, "[{t:8.3}] planner failed: {error}"),
            Event::DeadlockBreak { t, car } => write!(f, "[{t:8.3}] deadlock breaker: {car} drives on (every planned car stood still)"),
            Event::PoseRejected { t, car, reason } => write!(f, "[{t:8.3}] POSE REJECTED {car}: {reason} (treated as no pose until one passes)"),
            Event::PosesAccepted { t, car, rejected } => write!(f, "[{t:8.3}] poses of {car} pass again ({rejected} rejected)"),
            Event::BadFrame { t, detail } => write!(f, "[{t:8.3}] bad frame: {detail}"),
        }
    }
}

/// Options of one run.
pub struct RunOptions {
    /// Write `poses.csv`, `commands.csv`, `events.csv` and the rosbag2 folder `bag/` here.
    pub record_dir: Option<PathBuf>,
    /// Stop after this long.
    pub max_duration: Option<Duration>,
    /// Stop when every car has reached its route's end.
    pub until_done: bool,
    /// Set to stop (Ctrl-C handler, tests).
    pub stop: Arc<AtomicBool>,
    /// Called with every event.
    pub on_event: Box<dyn FnMut(&Event) + Send>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions { record_dir: None, max_duration: None, until_done: false, stop: Arc::new(AtomicBool::new(false)), on_event: Box::new(|_| {}) }
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunSummary {
    /// Wall time, seconds.
    pub duration_s: f64,
    /// Planning cycles run.
    pub plans: u64,
    /// Planning cycles that failed.
    pub plan_failures: u64,
    /// Median wall time of a planning cycle (planner + refinement), seconds.
    pub plan_median_s: f64,
    /// Largest wall time of a planning cycle, seconds.
    pub plan_max_s: f64,
    /// Planned car-cycles tracked on the refined (QP) trajectory.
    pub refined: u64,
    /// Planned car-cycles tracked on the grid reference because the QP was infeasible.
    pub grid_references: u64,
    /// Commands sent.
    pub commands_sent: u64,
    /// Successful connects.
    pub connects: u32,
    /// Whether every car reached its route's end.
    pub all_done: bool,
    /// Stop events reported.
    pub stops: u64,
    /// Times the deadlock breaker released a car.
    pub deadlock_breaks: u64,
    /// Largest distance between a tracking car's observed centre and its reference position at
    /// the same instant, metres.
    pub max_tracking_error_m: f64,
    /// Poses rejected by the plausibility gate.
    pub poses_rejected: u64,
    /// Episodes of rejected poses (a car's run of rejections until one passes), over all cars.
    pub pose_reject_episodes: u64,
    /// Why the last connect attempt failed or the link was lost, if it ever did.
    pub last_link_error: Option<String>,
}

struct WallClock(Instant);

impl StageClock for WallClock {
    fn now(&self) -> Seconds { Seconds(self.0.elapsed().as_secs_f64()) }
}

enum Guidance {
    None,
    Track(Reference),
    Cruise,
    Failed(String),
}

struct CarRt {
    cfg: CarConfig,
    id: VehicleId,
    model: CarModel,
    limits: VehicleLimits,
    route: Arc<RoutePolyline>,
    obs: Option<Observed>,
    last_pose: Option<f64>,
    anchor: Option<(f64, Point2)>,
    /// Receipt time and position of the newest accepted pose (the gate's jump reference; kept
    /// across link losses).
    accepted: Option<(f64, Point2)>,
    /// Rejections in the current episode (`None`: the newest pose passed).
    rejecting: Option<u64>,
    /// Poses accepted so far, and their count when the previous command was sent.
    pose_count: u64,
    cmd_pose_count: u64,
    /// Speed of the previous command sent.
    last_cmd_speed: f64,
    guidance: Guidance,
    guidance_t: f64,
    safety: CarSafety,
    last_steer: Radians,
    arrived: bool,
    /// Released by the deadlock breaker: cruises along its route (the guard still applies)
    /// instead of following the plan, until the plan lets it leave the grid.
    forced: bool,
    /// Since when (bridge time) the car has not advanced more than [`STILL_DIST_M`] from
    /// `still_along`.
    still_since: f64,
    still_along: Meters,
}

// Repeats only in shape (a list of named constants): declarations, no logic to share.
/// Distance before the route's end over which cruising slows to a stop.
const SLOW_ZONE: Meters = Meters(0.3);
/// A car this close to its route's end has arrived.
const END_TOLERANCE: f64 = 0.05;
/// Largest gap between the previous reference's speed and the observed speed for which a new
/// plan starts from the reference's state, m/s.
const CONTINUITY_SPEED_TOL: f64 = 0.25;
/// Horizon of the footprint guard, seconds.
const GUARD_HORIZON_S: f64 = 0.6;
/// Margin added around each footprint by the guard, metres.
const GUARD_MARGIN_M: f64 = 0.02;
/// A planned car this many cells (or fewer) from the end of its grid path cruises out.
const EXIT_CELLS: usize = 2;
/// A plan older than this many planning periods is not followed.
const PLAN_STALE_PERIODS: f64 = 5.0;
/// A car that has moved less than this along its route stands still (pose noise is ~2 mm).
const STILL_DIST_M: f64 = 0.03;
/// Horizon over which a released car's drive at cruise speed must be free of the others.
const BREAK_HORIZON_S: f64 = 2.0;

struct Bridge<'a> {
    cfg: &'a LabConfig,
    cars: Vec<CarRt>,
    plan_tx: std::sync::mpsc::Sender<PlanRequest>,
    plan_rx: std::sync::mpsc::Receiver<PlanOutcome>,
    in_flight: bool,
    epoch: u64,
    link: Link,
    estop: bool,
    start: Instant,
    rec: Option<Recorder>,
    on_event: Box<dyn FnMut(&Event) + Send>,
    summary: RunSummary,
    plan_times: Vec<f64>,
    link_events: Vec<LinkEvent>,
    /// Earliest time of the deadlock breaker's next attempt.
    next_break: f64,
    gate: PoseGate,
    clock: RosClock,
    stamper: Stamper,
}

fn header(version: RosVersion, seq: u32, stamp: Stamp, frame_id: &str) -> Header { Header { seq, stamp, frame_id: frame_id.to_string(), version } }

fn command_msg(cfg: &LabConfig, seq: u32, stamp: Stamp, c: Command) -> AckermannDriveStamped {
    AckermannDriveStamped {
        header: header(cfg.ros_version, seq, stamp, "base_link"),
        drive: AckermannDrive { steering_angle: c.steer.0 as f32, steering_angle_velocity: 0.0, speed: c.speed.0 as f32, acceleration: 0.0, jerk: 0.0 },
    }
}

fn stamp_ns(s: Stamp) -> u64 { (s.secs.max(0) as u64).saturating_mul(1_000_000_000).saturating_add(s.nsecs as u64) }

/// The link setup of a lab: advertise command and path topics, subscribe to pose topics and
/// the e-stop (the bridge then stops every car on the `Connected` event, before anything else).
pub fn link_setup(cfg: &LabConfig) -> LinkSetup {
    let v = cfg.ros_version;
    let mut advertise = Vec::new();
    let mut subscribe = Vec::new();
    for c in &cfg.cars {
        advertise.push(Op::advertise(&c.command_topic, MsgType::AckermannDriveStamped, v));
        advertise.push(Op::advertise(&c.path_topic, MsgType::Path, v));
        subscribe.push(Op::subscribe(&c.pose_topic, MsgType::PoseStamped, v));
    }
    subscribe.push(Op::subscribe(&cfg.estop_topic, MsgType::Bool, v));
    LinkSetup { advertise, subscribe, on_connect: Vec::new() }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Run the bridge until `opts.stop` is set, the time limit passes, or (with `until_done`)
/// every car has arrived. Stop commands go to every car before it returns.
pub fn run(cfg: &LabConfig, opts: RunOptions) -> Result<RunSummary, BridgeError> {
    cfg.validate()?;
    let (plan_tx, plan_rx, worker_handle) = spawn_planner(cfg)?;
    let cars = cfg.cars.iter().map(|c| CarRt::new(c, cfg)).collect::<Result<Vec<_>, _>>()?;
    let rec = match &opts.record_dir {
        Some(d) => Some(Recorder::open(d, cfg)?),
        None => None,
    };
    let l = &cfg.link;
    let link = Link::new(
        &cfg.rosbridge_url,
        link_setup(cfg),
        Backoff::new(Duration::from_secs_f64(l.backoff_initial_s), l.backoff_factor, Duration::from_secs_f64(l.backoff_max_s)),
        Duration::from_secs_f64(l.connect_timeout_s),
        Duration::from_secs_f64(l.stable_after_s),
    );
    let start = Instant::now();
    let wall_at_start = RosClock::wall_now();
    let mut b = Bridge {
        cfg,
        cars,
        plan_tx,
        plan_rx,
        in_flight: false,
        epoch: 0,
        link,
        estop: false,
        start,
        rec,
        on_event: opts.on_event,
        summary: RunSummary::default(),
        plan_times: Vec::new(),
        link_events: Vec::new(),
        next_break: 0.0,
        gate: PoseGate::of(cfg),
        clock: RosClock::new(wall_at_start),
        stamper: Stamper::default(),
    };
    b.drive_until(&opts.stop, opts.max_duration, opts.until_done);
    // Shutdown: stop every car (logged), then close.
    b.control(true);
    b.stop_all("shutdown");
    b.link.close();
    b.summary.duration_s = b.now();
    let mut times = std::mem::take(&mut b.plan_times);
    b.summary.plan_max_s = times.iter().copied().fold(0.0, f64::max);
    b.summary.plan_median_s = median(&mut times);
    let rec = b.rec.take();
    let summary = b.summary.clone();
    drop(b); // closes the request channel: the worker returns
    let _ = worker_handle.join();
    if let Some(mut r) = rec {
        let dir = opts.record_dir.as_ref().map_or(String::new(), |d| d.display().to_string());
        r.flush().map_err(|reason| BridgeError::Record { path: dir.clone(), reason })?;
        r.bag.finish().map_err(|e| BridgeError::Record { path: dir, reason: e.to_string() })?;
    }
    Ok(summary)
}

/// The planning worker thread (it owns the planner): requests in, outcomes out.
fn spawn_planner(
    cfg: &LabConfig,
) -> Result<(std::sync::mpsc::Sender<PlanRequest>, std::sync::mpsc::Receiver<PlanOutcome>, std::thread::JoinHandle<()>), BridgeError> {
    let planner = Planner::new(cfg.planner.clone(), cfg.geometry.clone())?.with_seed(cfg.seed);
    let mut worker = PlanWorker {
        planner,
        max_speed: cfg.cars.iter().map(|c| (c.vehicle_id(), MetersPerSecond(c.max_speed_mps))).collect(),
        dt: cfg.control_period(),
        clock: WallClock(Instant::now()),
    };
    let (plan_tx, req_rx) = std::sync::mpsc::channel::<PlanRequest>();
    let (out_tx, plan_rx) = std::sync::mpsc::channel::<PlanOutcome>();
    let handle = std::thread::Builder::new()
        .name("ceim-plan".into())
        .spawn(move || {
            while let Ok(req) = req_rx.recv() {
                if out_tx.send(worker.compute(req)).is_err() {
                    break;
                }
            }
        })
        .map_err(BridgeError::Spawn)?;
    Ok((plan_tx, plan_rx, handle))
}

impl CarRt {
    /// A car at the start: its route, no pose, no plan.
    fn new(c: &CarConfig, cfg: &LabConfig) -> Result<CarRt, BridgeError> {
        let route = crossroad_route(&cfg.geometry, c.approach, c.turn, c.lane).map_err(|source| BridgeError::Route { car: c.id.clone(), source })?;
        Ok(CarRt {
            cfg: c.clone(),
            id: c.vehicle_id(),
            model: CarModel::of(c),
            limits: c.limits(),
            route: Arc::new(route),
            obs: None,
            last_pose: None,
            anchor: None,
            accepted: None,
            rejecting: None,
            pose_count: 0,
            cmd_pose_count: 0,
            last_cmd_speed: 0.0,
            guidance: Guidance::None,
            guidance_t: 0.0,
            safety: CarSafety::default(),
            last_steer: Radians(0.0),
            arrived: false,
            forced: false,
            still_since: 0.0,
            still_along: Meters(f64::NAN),
        })
    }
}

impl Bridge<'_> {
    /// The control loop: read the link until each tick, plan every planning period, control
    /// every car; until `stop`, the time limit, or (with `until_done`) every car at its end.
    fn drive_until(&mut self, stop: &AtomicBool, max_duration: Option<Duration>, until_done: bool) {
        let control_dt = Duration::from_secs_f64(self.cfg.control_period().0);
        let plan_dt = self.cfg.planning_period().0;
        let mut next_tick = Instant::now();
        let mut next_plan = 0.0;
        let mut last_flush = 0.0;
        let mut was_connected = false;
        loop {
            // Read the link until the tick is due (poses are taken as soon as they arrive).
            loop {
                self.poll_link();
                self.take_plan();
                if Instant::now() >= next_tick || self.watchdog_due() {
                    break;
                }
                std::thread::sleep(Duration::from_micros(if self.link.is_connected() { 300 } else { 1000 }));
            }
            if Instant::now() >= next_tick {
                next_tick += control_dt;
                if next_tick < Instant::now() {
                    next_tick = Instant::now() + control_dt;
                }
            } // else: an early tick for the watchdog; the period's own tick still comes

            let t = self.now();
            if self.link.is_connected() && !was_connected {
                next_plan = t; // plan at once after a (re)connect
            }
            was_connected = self.link.is_connected();
            let done = self.cars.iter().all(|c| matches!(c.safety.stop_cause(), Some(StopCause::RouteEnd)));
            if stop.load(Ordering::SeqCst) || max_duration.is_some_and(|d| t >= d.as_secs_f64()) || (until_done && done) {
                self.summary.all_done = done;
                return;
            }
            if t < next_plan && self.cars.iter().all(|c| matches!(c.guidance, Guidance::None)) {
                // No car has a plan (start, or a link change): plan as soon as every car has a pose.
                self.request_plan();
            }
            if t >= next_plan {
                self.request_plan();
                next_plan += plan_dt;
                if next_plan < t {
                    next_plan = t + plan_dt;
                }
            }
            self.control(false);
            if t - last_flush > 1.0 {
                if let Some(r) = self.rec.as_mut() {
                    let _ = r.flush();
                }
                last_flush = t;
            }
        }
    }
}
