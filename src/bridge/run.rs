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

struct Recorder {
    poses: csv::Writer<std::fs::File>,
    commands: csv::Writer<std::fs::File>,
    events: csv::Writer<std::fs::File>,
    bag: BagWriter,
}

/// The rosbag2 folder inside the record directory.
pub const BAG_DIR: &str = "bag";

/// Every topic the bridge reads and writes, with its type (the bag's channels).
pub fn bag_topics(cfg: &LabConfig) -> Vec<(String, MsgType)> {
    let mut v = Vec::new();
    for c in &cfg.cars {
        v.push((c.pose_topic.clone(), MsgType::PoseStamped));
        v.push((c.command_topic.clone(), MsgType::AckermannDriveStamped));
        v.push((c.path_topic.clone(), MsgType::Path));
    }
    v.push((cfg.estop_topic.clone(), MsgType::Bool));
    v
}

impl Recorder {
    fn open(dir: &std::path::Path, cfg: &LabConfig) -> Result<Recorder, BridgeError> {
        let err = |p: &std::path::Path, e: &dyn std::fmt::Display| BridgeError::Record { path: p.display().to_string(), reason: e.to_string() };
        std::fs::create_dir_all(dir).map_err(|e| err(dir, &e))?;
        // A bag of an earlier run in the same directory is replaced, as the CSVs are.
        let bag_dir = dir.join(BAG_DIR);
        if bag_dir.exists() {
            for f in [super::bag::MCAP_FILE, "metadata.yaml"] {
                let p = bag_dir.join(f);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| err(&p, &e))?;
                }
            }
            std::fs::remove_dir(&bag_dir).map_err(|e| err(&bag_dir, &format!("{e} (not a bag of ceim-bridge?)")))?;
        }
        let bag = BagWriter::create(&bag_dir, &bag_topics(cfg)).map_err(|e| err(&bag_dir, &e))?;
        let open = |name: &str, header: &[&str]| -> Result<csv::Writer<std::fs::File>, BridgeError> {
            let p = dir.join(name);
            let mut w = csv::Writer::from_path(&p).map_err(|e| err(&p, &e))?;
            w.write_record(header).map_err(|e| err(&p, &e))?;
            Ok(w)
        };
        Ok(Recorder {
            poses: open("poses.csv", &["t_s", "car", "x_m", "y_m", "heading_rad", "speed_mps", "along_m"])?,
            commands: open("commands.csv", &["t_s", "car", "speed_mps", "steer_rad", "mode", "cause"])?,
            events: open("events.csv", &["t_s", "event"])?,
            bag,
        })
    }
    fn flush(&mut self) -> Result<(), String> {
        self.poses.flush().map_err(|e| e.to_string())?;
        self.commands.flush().map_err(|e| e.to_string())?;
        self.events.flush().map_err(|e| e.to_string())?;
        self.bag.flush().map_err(|e| e.to_string())
    }
}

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

impl<'a> Bridge<'a> {
    fn now(&self) -> f64 { self.start.elapsed().as_secs_f64() }

    /// Send a command to car `i` now (stamped, counted, recorded); `mode`/`cause` go to the CSV.
    fn send_command(&mut self, i: usize, t: f64, cmd: Command, mode: &str, cause: &str) {
        if !self.link.is_connected() {
            return;
        }
        let topic = self.cars[i].cfg.command_topic.clone();
        let (seq, stamp) = self.stamper.next(&topic, self.clock.ros(t));
        let msg = command_msg(self.cfg, seq, stamp, cmd);
        let op = Op::publish(&topic, &msg);
        let mut evs = std::mem::take(&mut self.link_events);
        if self.link.send(&op, &mut evs).is_ok() {
            self.summary.commands_sent += 1;
            let c = &mut self.cars[i];
            c.last_cmd_speed = cmd.speed.0;
            c.cmd_pose_count = c.pose_count;
            if let Some(r) = self.rec.as_mut() {
                let _ = r.commands.write_record([
                    format!("{t:.4}"),
                    c.cfg.id.clone(),
                    format!("{:.4}", cmd.speed.0),
                    format!("{:.4}", cmd.steer.0),
                    mode.to_string(),
                    cause.to_string(),
                ]);
                let _ = r.bag.write(&topic, stamp_ns(stamp), &BagMsg::Drive(&msg));
            }
        }
        self.link_events = evs;
    }

    /// A stop to every car (on every connect, before anything else, and at exit).
    fn stop_all(&mut self, cause: &str) {
        let t = self.now();
        for i in 0..self.cars.len() {
            let steer = self.cars[i].last_steer;
            self.send_command(i, t, Command::stop(steer), "stop", cause);
        }
    }

    /// Forget every car's pose and plan (at a link change): a car drives again only on poses
    /// received on the new connection and a plan computed from them.
    fn forget_poses_and_plans(&mut self) {
        self.epoch += 1;
        for c in &mut self.cars {
            c.guidance = Guidance::None;
            c.forced = false;
            c.obs = None;
            c.last_pose = None;
            c.anchor = None;
            c.still_along = Meters(f64::NAN);
        }
    }

    fn emit(&mut self, e: Event) {
        if let Some(r) = self.rec.as_mut() {
            let t = match &e {
                Event::Connected { t, .. }
                | Event::Disconnected { t, .. }
                | Event::Stop { t, .. }
                | Event::Resume { t, .. }
                | Event::EStop { t, .. }
                | Event::PlanFailed { t, .. }
                | Event::DeadlockBreak { t, .. }
                | Event::PoseRejected { t, .. }
                | Event::PosesAccepted { t, .. }
                | Event::BadFrame { t, .. } => *t,
            };
            // Recording is best effort once running: a full disk must not stop the cars' control.
            let _ = r.events.write_record([format!("{t:.4}"), e.to_string()]);
        }
        if matches!(e, Event::Stop { .. }) {
            self.summary.stops += 1;
        }
        (self.on_event)(&e);
    }

    fn transition(&mut self, i: usize, tr: Option<Transition>) {
        let t = self.now();
        let car = self.cars[i].cfg.id.clone();
        match tr {
            Some(Transition::Stopped(cause)) => self.emit(Event::Stop { t, car, cause }),
            Some(Transition::Resumed) => self.emit(Event::Resume { t, car }),
            None => {}
        }
    }

    fn poll_link(&mut self) {
        let mut evs = std::mem::take(&mut self.link_events);
        self.link.poll(&mut evs);
        for ev in evs.drain(..) {
            let t = self.now();
            match ev {
                LinkEvent::Connected { attempt } => {
                    // A stop to every car before anything else; no pose or plan from before is
                    // used.
                    self.forget_poses_and_plans();
                    self.stop_all("connect");
                    self.summary.connects = attempt;
                    self.emit(Event::Connected { t, attempt });
                }
                LinkEvent::Disconnected { reason, was_up } => {
                    self.summary.last_link_error = Some(reason.clone());
                    self.emit(Event::Disconnected { t, reason, was_up });
                    if was_up {
                        self.forget_poses_and_plans();
                        for i in 0..self.cars.len() {
                            let tr = self.cars[i].safety.force(StopCause::LinkLost);
                            self.transition(i, tr);
                        }
                    }
                }
                LinkEvent::Frame(Op::Publish { topic, msg, .. }) => self.on_publish(t, &topic, &msg),
                LinkEvent::Frame(Op::Status { level, msg, .. }) if level == "error" || level == "warning" => {
                    self.emit(Event::BadFrame { t, detail: format!("server {level}: {msg}") })
                }
                LinkEvent::Frame(_) => {}
                LinkEvent::BadFrame(e) => self.emit(Event::BadFrame { t, detail: e.to_string() }),
            }
        }
        // Events of sends made while handling these (e.g. a loss while sending the connect
        // stops) wait in `link_events` for the next poll.
        evs.append(&mut self.link_events);
        self.link_events = evs;
    }

    fn on_publish(&mut self, t: f64, topic: &str, msg: &serde_json::Value) {
        if topic == self.cfg.estop_topic {
            match BoolMsg::from_json(msg) {
                Ok(b) => {
                    if let Some(r) = self.rec.as_mut() {
                        let _ = r.bag.write(topic, stamp_ns(Stamp::from_secs_f64(self.clock.ros(t))), &BagMsg::Bool(&b));
                    }
                    if b.data != self.estop {
                        self.estop = b.data;
                        self.emit(Event::EStop { t, on: b.data });
                    }
                }
                Err(e) => self.emit(Event::BadFrame { t, detail: format!("{topic}: {e}") }),
            }
            return;
        }
        let Some(i) = self.cars.iter().position(|c| c.cfg.pose_topic == topic) else { return };
        let msg = PoseStamped::from_json(msg);
        if let (Some(r), Ok(m)) = (self.rec.as_mut(), &msg) {
            // The bag keeps every pose as received, rejected ones too.
            let _ = r.bag.write(topic, stamp_ns(Stamp::from_secs_f64(self.clock.ros(t))), &BagMsg::Pose(m));
        }
        let checked = msg.and_then(|m| m.planar().map(|p| (m.header.frame_id, p))).map_err(|e| PoseReject::Invalid(e.to_string())).and_then(|(frame_id, p)| {
            let (pos, heading) = self.cfg.frame.to_crossroad(p.x, p.y, p.yaw);
            let car = &self.cars[i];
            self.gate.check(&frame_id, pos, t, car.accepted, car.cfg.max_speed_mps).map(|()| (p, pos, heading))
        });
        let (pose, pos, heading) = match checked {
            Ok(x) => x,
            Err(reason) => {
                self.summary.poses_rejected += 1;
                let car = &mut self.cars[i];
                match car.rejecting.as_mut() {
                    Some(n) => *n += 1,
                    None => {
                        car.rejecting = Some(1);
                        self.summary.pose_reject_episodes += 1;
                        let car = car.cfg.id.clone();
                        self.emit(Event::PoseRejected { t, car, reason });
                    }
                }
                return;
            }
        };
        if let Some(rejected) = self.cars[i].rejecting.take() {
            let car = self.cars[i].cfg.id.clone();
            self.emit(Event::PosesAccepted { t, car, rejected });
        }
        self.clock.observe(pose.stamp, t);
        let car = &mut self.cars[i];
        car.accepted = Some((t, pos));
        car.pose_count += 1;
        let along = car.route.project(pos);
        let mut speed = car.obs.map_or(MetersPerSecond::ZERO, |o| o.speed);
        match car.anchor {
            Some((ta, pa)) if t - ta >= 0.05 => {
                let dt = t - ta;
                let (dx, dy) = (pos.x.0 - pa.x.0, pos.y.0 - pa.y.0);
                let fwd = dx * heading.0.cos() + dy * heading.0.sin();
                let raw = dx.hypot(dy) / dt * if fwd < 0.0 { -1.0 } else { 1.0 };
                speed = MetersPerSecond(0.5 * speed.0 + 0.5 * raw.max(0.0));
                car.anchor = Some((t, pos));
            }
            Some(_) => {}
            None => car.anchor = Some((t, pos)),
        }
        car.obs = Some(Observed { pos, heading, speed, along });
        car.last_pose = Some(t);
        if car.still_along.0.is_nan() || (along - car.still_along).0.abs() > STILL_DIST_M {
            car.still_along = along;
            car.still_since = t;
        }
        if let Some(r) = self.rec.as_mut() {
            let _ = r.poses.write_record([
                format!("{t:.4}"),
                car.cfg.id.clone(),
                format!("{:.4}", pos.x.0),
                format!("{:.4}", pos.y.0),
                format!("{:.4}", heading.0),
                format!("{:.4}", speed.0),
                format!("{:.4}", along.0),
            ]);
        }
    }

    /// Send a planning request to the worker (if none is in flight and every car has been seen).
    fn request_plan(&mut self) {
        if self.in_flight || !self.link.is_connected() || self.cars.iter().any(|c| c.obs.is_none()) {
            return;
        }
        let t = self.now();
        let timeout = self.cfg.pose_timeout_s;
        let vehicles: Vec<VehicleState> = self
            .cars
            .iter()
            .filter_map(|c| {
                let o = c.obs?;
                let fresh = c.last_pose.is_some_and(|lp| t - lp <= timeout);
                let speed = if fresh { o.speed } else { MetersPerSecond::ZERO };
                // Receding-horizon continuity: the planner refines from the previous reference's
                // speed and acceleration while the car follows it; otherwise from the
                // observation (the speed enters only the refinement's start state).
                let (speed, accel) = match (&c.guidance, c.safety.stop_cause()) {
                    (Guidance::Track(r), None) => {
                        let s = r.at(Seconds(t) - r.t0);
                        if (s.speed.0 - speed.0).abs() <= CONTINUITY_SPEED_TOL { (s.speed, s.accel) } else { (speed, MetersPerSecond2::ZERO) }
                    }
                    _ => (speed, MetersPerSecond2::ZERO),
                };
                Some(VehicleState {
                    id: c.id.clone(),
                    approach: c.cfg.approach,
                    position: o.pos,
                    heading: o.heading,
                    speed,
                    accel,
                    along: o.along,
                    route: c.route.clone(),
                    preference: c.cfg.preference(),
                    limits: c.limits,
                })
            })
            .collect();
        let req = PlanRequest { epoch: self.epoch, snapshot: Snapshot { time: Seconds(t), vehicles } };
        if self.plan_tx.send(req).is_ok() {
            self.in_flight = true;
        }
    }

    /// Take a finished plan from the worker, if any, and apply it (unless it predates the last
    /// connect or loss of the link).
    fn take_plan(&mut self) {
        let Ok(out) = self.plan_rx.try_recv() else { return };
        self.in_flight = false;
        self.summary.plans += 1;
        self.plan_times.push(out.elapsed_s);
        self.summary.refined += out.refined;
        self.summary.grid_references += out.grid_references;
        if out.epoch != self.epoch {
            return;
        }
        let t = out.t;
        match out.result {
            Err(msg) => {
                self.summary.plan_failures += 1;
                for c in &mut self.cars {
                    c.guidance = Guidance::Failed(msg.clone());
                    c.guidance_t = t;
                }
                self.emit(Event::PlanFailed { t, error: msg });
            }
            Ok(gs) => {
                for (id, g) in gs {
                    if let Some(c) = self.cars.iter_mut().find(|c| c.id == id) {
                        if c.forced && matches!(g, Guidance::Track(_)) {
                            // Released by the deadlock breaker: keeps cruising out.
                            c.guidance_t = t;
                            continue;
                        }
                        c.forced = false;
                        if !matches!(c.guidance, Guidance::Track(_)) {
                            // Stand-still is counted from the first plan it follows.
                            c.still_since = c.still_since.max(t);
                        }
                        c.guidance = g;
                        c.guidance_t = t;
                    }
                }
                self.publish_paths(t);
            }
        }
    }

    fn publish_paths(&mut self, t: f64) {
        for i in 0..self.cars.len() {
            let pts: Vec<(Point2, Radians)> = match &self.cars[i].guidance {
                Guidance::Track(r) => r.points_from(Seconds(0.0)),
                _ => continue,
            };
            let topic = self.cars[i].cfg.path_topic.clone();
            let (seq, stamp) = self.stamper.next(&topic, self.clock.ros(t));
            let fid = &self.cfg.frame.frame_id;
            let poses = pts
                .iter()
                .map(|&(p, h)| {
                    let (x, y, yaw) = self.cfg.frame.to_world(p, h);
                    PoseStamped::planar_msg(header(self.cfg.ros_version, 0, stamp, fid), x, y, yaw)
                })
                .collect();
            let msg = PathMsg { header: header(self.cfg.ros_version, seq, stamp, fid), poses };
            let op = Op::publish(&topic, &msg);
            let mut evs = std::mem::take(&mut self.link_events);
            // A failure here is reported through the link's Disconnected event.
            if self.link.send(&op, &mut evs).is_ok() {
                if let Some(r) = self.rec.as_mut() {
                    let _ = r.bag.write(&topic, stamp_ns(stamp), &BagMsg::Path(&msg));
                }
            }
            self.link_events = evs;
        }
    }

    /// Whether a driving car's newest pose has just become older than the timeout (the
    /// control tick then runs at once instead of at the next period).
    fn watchdog_due(&self) -> bool {
        let t = self.now();
        self.cars.iter().any(|c| c.safety.stop_cause().is_none() && c.last_pose.is_some_and(|lp| t - lp > self.cfg.pose_timeout_s))
    }

    /// The command the controller would give a car now (no safety override).
    fn nominal(&self, i: usize, t: f64) -> Option<Command> {
        let c = &self.cars[i];
        let o = c.obs?;
        match &c.guidance {
            Guidance::Track(r) => Some(track(r, &c.route, &o, Seconds(t), &c.model, &self.cfg.control)),
            Guidance::Cruise => Some(cruise(&c.route, &o, MetersPerSecond(self.cfg.control.cruise_speed_mps), SLOW_ZONE, &c.model, &self.cfg.control)),
            _ => None,
        }
    }

    /// The cars with a pose, and the speed each is about to be commanded (0 if it is stopped
    /// for a reason other than a footprint conflict).
    fn guard_speeds(&self, t: f64) -> (Vec<usize>, Vec<MetersPerSecond>) {
        let mut idx = Vec::new();
        let mut speeds = Vec::new();
        for (i, c) in self.cars.iter().enumerate() {
            if c.obs.is_none() {
                continue;
            }
            let speed = match c.safety.stop_cause() {
                Some(StopCause::Conflict(_)) | None => self.nominal(i, t).map_or(MetersPerSecond::ZERO, |m| m.speed),
                Some(_) => MetersPerSecond::ZERO,
            };
            idx.push(i);
            speeds.push(speed);
        }
        (idx, speeds)
    }

    fn guard_cars<'s>(&'s self, idx: &[usize], speeds: &[MetersPerSecond]) -> Vec<GuardCar<'s>> {
        idx.iter()
            .zip(speeds)
            .filter_map(|(&i, &speed)| {
                let c = &self.cars[i];
                Some(GuardCar {
                    id: &c.id,
                    obs: c.obs?,
                    speed,
                    route: &c.route,
                    size: (Meters(c.cfg.length_m), Meters(c.cfg.width_m)),
                    box_entry: box_entry_along(&self.cfg.geometry),
                    box_exit: c.route.length() - self.cfg.geometry.arm_length_m,
                })
            })
            .collect()
    }

    /// The deadlock breaker (as the SUMO controller's, beyond the paper): the receding horizon
    /// can re-sample "wait first" for every car cycle after cycle, or the guard can hold the
    /// cars the plan lets go. When every car that follows a plan has stood still for
    /// [`STALL_PERIODS`] planning periods (and none is stopped for a safety cause other than a
    /// footprint conflict), the first of them in the shared right-of-way order whose drive along
    /// its route at cruise speed over [`BREAK_HORIZON_S`] is clear of every other car (those
    /// candidates standing, the rest as about to be commanded) is released: it cruises out
    /// instead of following the plan, until the plan lets it leave the grid; the guard still
    /// stops it if a conflict appears.
    fn break_deadlock(&mut self, t: f64) {
        let period = self.cfg.planning_period().0;
        let cand: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                let c = &self.cars[i];
                c.obs.is_some() && !c.forced && !c.arrived && matches!(c.guidance, Guidance::Track(_))
            })
            .collect();
        if cand.is_empty() || t < self.next_break {
            return;
        }
        let stalled = cand.iter().all(|&i| {
            let c = &self.cars[i];
            matches!(c.safety.stop_cause(), None | Some(StopCause::Conflict(_))) && stall_due(Seconds(t - c.still_since), Seconds(period))
        });
        if !stalled {
            return;
        }
        self.next_break = t + STALL_PERIODS * period;
        let (idx, mut speeds) = self.guard_speeds(t);
        let mut standing = vec![false; idx.len()];
        for (k, i) in idx.iter().enumerate() {
            if cand.contains(i) {
                standing[k] = true;
                speeds[k] = MetersPerSecond::ZERO;
            }
        }
        let cruise_v = MetersPerSecond(self.cfg.control.cruise_speed_mps);
        let cars = self.guard_cars(&idx, &speeds);
        let released = release_first(&cars, &standing, cruise_v, Seconds(BREAK_HORIZON_S), Meters(GUARD_MARGIN_M)).map(|k| idx[k]);
        if let Some(i) = released {
            let c = &mut self.cars[i];
            c.forced = true;
            c.guidance = Guidance::Cruise;
            c.guidance_t = t;
            self.summary.deadlock_breaks += 1;
            let car = c.cfg.id.clone();
            self.emit(Event::DeadlockBreak { t, car });
        }
    }

    fn control(&mut self, shutdown: bool) {
        let t = self.now();
        let period = self.cfg.planning_period().0;
        if !shutdown {
            self.break_deadlock(t);
        }
        // Footprint guard over the cars that have a pose.
        let (guard_idx, guard_speeds) = self.guard_speeds(t);
        let guard_cars = self.guard_cars(&guard_idx, &guard_speeds);
        let yields = footprint_guard(&guard_cars, Seconds(GUARD_HORIZON_S), Meters(GUARD_MARGIN_M));
        let mut conflict: Vec<Option<String>> = vec![None; self.cars.len()];
        for (k, y) in yields.iter().enumerate() {
            if let Some(o) = y {
                conflict[guard_idx[k]] = Some(self.cars[guard_idx[*o]].cfg.id.clone());
            }
        }
        for i in 0..self.cars.len() {
            let c = &self.cars[i];
            let pose_age = c.last_pose.map(|lp| Seconds(t - lp));
            let stale_plan = t - c.guidance_t > PLAN_STALE_PERIODS * period;
            let (planner_error, has_plan) = match &c.guidance {
                Guidance::None => (None, false),
                Guidance::Failed(e) => (Some(e.clone()), false),
                Guidance::Track(_) | Guidance::Cruise => (None, !stale_plan),
            };
            let route_done = c.arrived || c.obs.is_some_and(|o| (c.route.length() - o.along).0 < END_TOLERANCE);
            self.cars[i].arrived = route_done;
            let inputs = SafetyInputs {
                shutdown,
                link_up: self.link.is_connected(),
                estop: self.estop,
                pose_age,
                planner_error,
                has_plan,
                route_done,
                conflict: conflict[i].take(),
            };
            let decision = decide(&inputs, Seconds(self.cfg.pose_timeout_s));
            let held = |c: Option<&StopCause>| matches!(c, Some(cause) if !matches!(cause, StopCause::Conflict(_)));
            let was_held = held(self.cars[i].safety.stop_cause());
            let tr = self.cars[i].safety.update(decision);
            if was_held && !held(self.cars[i].safety.stop_cause()) {
                // Standing still for a safety stop (e-stop, pose timeout, ...) is no deadlock.
                self.cars[i].still_since = self.cars[i].still_since.max(t);
            }
            self.transition(i, tr);
            let c = &self.cars[i];
            if let (None, Guidance::Track(r), Some(o)) = (c.safety.stop_cause(), &c.guidance, c.obs) {
                let e = r.at(Seconds(t) - r.t0).pos.dist(o.pos).0;
                self.summary.max_tracking_error_m = self.summary.max_tracking_error_m.max(e);
            }
            let c = &self.cars[i];
            let mut cmd = match c.safety.stop_cause() {
                None => self.nominal(i, t).unwrap_or(Command::stop(c.last_steer)),
                Some(_) => Command::stop(c.last_steer),
            };
            if c.pose_count == c.cmd_pose_count && cmd.speed.0 > c.last_cmd_speed {
                // No pose since the previous command: what the controller sees has not changed
                // (the reference has moved on), so the speed must not rise.
                cmd.speed = MetersPerSecond(c.last_cmd_speed.max(0.0));
            }
            let mode = match (c.safety.stop_cause(), &c.guidance) {
                (Some(_), _) => "stop",
                (None, Guidance::Track(_)) => "track",
                (None, Guidance::Cruise) => "cruise",
                _ => "stop",
            };
            let cause = c.safety.stop_cause().map_or("", StopCause::kind);
            self.cars[i].last_steer = cmd.steer;
            self.send_command(i, t, cmd, mode, cause);
        }
    }
}

struct PlanRequest {
    epoch: u64,
    snapshot: Snapshot,
}

struct PlanOutcome {
    epoch: u64,
    t: f64,
    result: Result<Vec<(VehicleId, Guidance)>, String>,
    elapsed_s: f64,
    refined: u64,
    grid_references: u64,
}

/// The planning worker: owns the planner (which also refines), so that a slow cycle never
/// delays the watchdog and the commands of the control loop.
struct PlanWorker {
    planner: Planner,
    max_speed: Vec<(VehicleId, MetersPerSecond)>,
    dt: Seconds,
    clock: WallClock,
}

impl PlanWorker {
    fn compute(&mut self, req: PlanRequest) -> PlanOutcome {
        let t_begin = Instant::now();
        let t = req.snapshot.time.0;
        let (mut refined, mut grid_references) = (0, 0);
        let result = match self.planner.step(&req.snapshot, &self.clock) {
            Err(e) => Err(e.to_string()),
            Ok(plan) => {
                let step = self.planner.settings().step_s;
                let mut out = Vec::with_capacity(plan.vehicles.len());
                for (vp, vs) in plan.vehicles.iter().zip(&req.snapshot.vehicles) {
                    let max_v = self.max_speed.iter().find(|(id, _)| *id == vp.id).map_or(vs.limits.max_speed_mps, |x| x.1);
                    // The supervisor's reading of the plan (shared with the SUMO loop); the planner
                    // parks a car at the last cell of its grid path (the edge of the control
                    // zone), so from the last cells on it leaves along its route.
                    let reading = Reading { exit_cells: Some(EXIT_CELLS) };
                    let g = match read_plan(vp, None, vs.speed, vs.limits.max_speed_mps, reading) {
                        Motion::Cruise => Guidance::Cruise,
                        // The planner's motion along the route (`motion = "body"`: what the IM checked).
                        Motion::Body(m) => {
                            refined += 1;
                            Guidance::Track(Reference::from_motion(m, Seconds(t), self.dt, &vs.route))
                        }
                        // The planner's own refinement (from the snapshot's start state).
                        Motion::Refined(traj) => match Reference::from_refined(traj, Seconds(t), self.dt, &vs.route, vs.heading) {
                            Ok(reference) => {
                                refined += 1;
                                Guidance::Track(reference)
                            }
                            Err(e) => Guidance::Failed(format!("refinement: {e}")),
                        },
                        Motion::Grid => match &vp.path {
                            Some(path) => {
                                grid_references += 1;
                                Guidance::Track(Reference::from_grid(path, &vp.path_indices, vs.along, Seconds(t), step, self.dt, &vs.route, max_v))
                            }
                            None => Guidance::Failed("no grid path".into()),
                        },
                        // The planner gives the bridge no speed schedules (it runs the CE planner).
                        Motion::Schedule(_) => Guidance::Failed("speed schedules are not supported by the bridge".into()),
                        Motion::Hold(why) => Guidance::Failed(match &vp.status {
                            VehicleStatus::NoPath(r) => format!("{why}: {r}"),
                            _ => why.to_string(),
                        }),
                    };
                    out.push((vp.id.clone(), g));
                }
                Ok(out)
            }
        };
        PlanOutcome { epoch: req.epoch, t, result, elapsed_s: t_begin.elapsed().as_secs_f64(), refined, grid_references }
    }
}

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
    let planner = Planner::new(cfg.planner.clone(), cfg.geometry.clone())?.with_seed(cfg.seed);
    let mut worker = PlanWorker {
        planner,
        max_speed: cfg.cars.iter().map(|c| (c.vehicle_id(), MetersPerSecond(c.max_speed_mps))).collect(),
        dt: cfg.control_period(),
        clock: WallClock(Instant::now()),
    };
    let (plan_tx, req_rx) = std::sync::mpsc::channel::<PlanRequest>();
    let (out_tx, plan_rx) = std::sync::mpsc::channel::<PlanOutcome>();
    let worker_handle = std::thread::Builder::new()
        .name("ceim-plan".into())
        .spawn(move || {
            while let Ok(req) = req_rx.recv() {
                if out_tx.send(worker.compute(req)).is_err() {
                    break;
                }
            }
        })
        .map_err(BridgeError::Spawn)?;
    let mut cars = Vec::with_capacity(cfg.cars.len());
    for c in &cfg.cars {
        let route = crossroad_route(&cfg.geometry, c.approach, c.turn, c.lane).map_err(|source| BridgeError::Route { car: c.id.clone(), source })?;
        cars.push(CarRt {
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
        });
    }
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
    let control_dt = Duration::from_secs_f64(cfg.control_period().0);
    let plan_dt = cfg.planning_period().0;
    let mut next_tick = Instant::now();
    let mut next_plan = 0.0;
    let mut last_flush = 0.0;
    let mut was_connected = false;
    loop {
        // Read the link until the tick is due (poses are taken as soon as they arrive).
        loop {
            b.poll_link();
            b.take_plan();
            if Instant::now() >= next_tick || b.watchdog_due() {
                break;
            }
            std::thread::sleep(Duration::from_micros(if b.link.is_connected() { 300 } else { 1000 }));
        }
        if Instant::now() >= next_tick {
            next_tick += control_dt;
            if next_tick < Instant::now() {
                next_tick = Instant::now() + control_dt;
            }
        } // else: an early tick for the watchdog; the period's own tick still comes

        let t = b.now();
        if b.link.is_connected() && !was_connected {
            next_plan = t; // plan at once after a (re)connect
        }
        was_connected = b.link.is_connected();
        let done = b.cars.iter().all(|c| matches!(c.safety.stop_cause(), Some(StopCause::RouteEnd)));
        let quit = opts.stop.load(Ordering::SeqCst) || opts.max_duration.is_some_and(|d| t >= d.as_secs_f64()) || (opts.until_done && done);
        if quit {
            b.summary.all_done = done;
            break;
        }
        if t < next_plan && b.cars.iter().all(|c| matches!(c.guidance, Guidance::None)) {
            // No car has a plan (start, or a link change): plan as soon as every car has a pose.
            b.request_plan();
        }
        if t >= next_plan {
            b.request_plan();
            next_plan += plan_dt;
            if next_plan < t {
                next_plan = t + plan_dt;
            }
        }
        b.control(false);
        if t - last_flush > 1.0 {
            if let Some(r) = b.rec.as_mut() {
                let _ = r.flush();
            }
            last_flush = t;
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn worker(cfg: &LabConfig) -> PlanWorker {
        let planner = Planner::new(cfg.planner.clone(), cfg.geometry.clone()).unwrap().with_seed(cfg.seed);
        PlanWorker { planner, max_speed: vec![], dt: cfg.control_period(), clock: WallClock(Instant::now()) }
    }

    fn snapshot(cfg: &LabConfig, offsets: &[f64]) -> Snapshot {
        let vehicles = cfg
            .cars
            .iter()
            .zip(offsets)
            .map(|(c, &off)| {
                VehicleState::on_crossroad_route(c.vehicle_id(), &cfg.geometry, c.approach, c.turn, c.lane, Meters(off), MetersPerSecond(0.3), c.preference(), c.limits())
                    .unwrap()
            })
            .collect();
        Snapshot { time: Seconds(1.0), vehicles }
    }

    #[test]
    fn plan_worker_tracks_the_planners_refinement_and_reports_failures() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/lab/two-vehicle.toml");
        let cfg = LabConfig::load(&path).unwrap();
        let mut w = worker(&cfg);
        // Both cars in the control zone: each tracks a reference that starts where it stands
        // (the planner's refinement from the snapshot state), with heading and curvature.
        let snap = snapshot(&cfg, &[1.0, 1.2]);
        let out = w.compute(PlanRequest { epoch: 3, snapshot: snap.clone() });
        assert_eq!(out.epoch, 3);
        let gs = out.result.expect("plan");
        assert_eq!(gs.len(), 2);
        assert_eq!(out.refined + out.grid_references, 2, "both planned cars got a reference");
        for ((id, g), v) in gs.iter().zip(&snap.vehicles) {
            assert_eq!(*id, v.id);
            let Guidance::Track(r) = g else { panic!("{id}: not tracking") };
            assert_eq!(r.t0, Seconds(1.0));
            assert!(r.samples[0].pos.dist(v.position).0 < 1e-6, "{id}: reference starts at {:?}", r.samples[0].pos);
            assert!(r.samples.windows(2).all(|p| p[1].along.0 >= p[0].along.0 - 1e-3), "{id}: reference goes backwards");
        }
        // A snapshot the planner rejects (a non-finite speed) is a failed cycle: every car stops.
        let mut bad = snap;
        bad.vehicles[1].speed = MetersPerSecond(f64::NAN);
        let out = w.compute(PlanRequest { epoch: 4, snapshot: bad });
        assert!(out.result.is_err());
    }
}
