//! The simulated lab: a rosbridge-protocol WebSocket server on 127.0.0.1 (tungstenite, server
//! side) with kinematic-bicycle cars driven by the `ackermann_msgs/AckermannDriveStamped`
//! commands it receives.
//!
//! * **Physics** (own thread, `sim.physics_rate_hz`): per car, first-order lags on speed and
//!   steering towards the clamped command, then the kinematic bicycle about the rear axle
//!   (`ẋ = v cos ψ, ẏ = v sin ψ, ψ̇ = v tan δ / L`). Like a real car's firmware watchdog, a car
//!   without a command for `sim.command_timeout_s` brakes to a stop.
//! * **Judge**: at every physics step the cars' footprints (oriented length × width rectangles
//!   about their centres) are tested for overlap (separating axes); overlaps are recorded.
//! * **Poses**: published at `sim.pose_rate_hz` as `geometry_msgs/PoseStamped` in the mocap frame
//!   (`frame`), stamped with the epoch wall clock + `sim.stamp_offset_s` at sampling (a mocap
//!   node on ROS time), with seeded Gaussian noise, a latency and random dropouts; tests can
//!   also cut a car's poses or corrupt them ([`LabSim::set_pose_fault`]: absurd values, another
//!   frame id, a jump).
//! * **Broker**: like rosbridge, any `publish` is forwarded to every connection subscribed to the
//!   topic ([`LabSim::publish`] injects one, e.g. the e-stop).
//! * **Kill / restart**: [`LabSim::stop_server`] drops the listener and every connection without
//!   a close handshake (as a crashed server would); the cars keep their state and physics keeps
//!   running. [`LabSim::start_server`] listens again on the same port.

use super::config::{LabConfig, LabFrame};
use super::rosbridge::{AckermannDriveStamped, Header, MsgType, Op, PathMsg, PoseStamped, Stamp};
use crate::core::geometry::{box_entry_along, crossroad_route};
use crate::core::units::{Meters, Point2};
use crate::supervise::body::Body;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{HashSet, VecDeque};
use std::io::ErrorKind;
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::{Message, WebSocket};

/// Why the lab simulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum LabSimError {
    /// Binding the port failed.
    #[error("labsim: bind 127.0.0.1:{port}: {source}")]
    Bind {
        /// The port.
        port: u16,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A car's start pose could not be computed.
    #[error("labsim: car {car}: {reason}")]
    Car {
        /// The car.
        car: String,
        /// Why.
        reason: String,
    },
    /// A thread could not be spawned.
    #[error("labsim: spawn: {0}")]
    Spawn(std::io::Error),
}

/// A simulated car's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarTruth {
    /// Centre position, crossroad frame.
    pub pos: Point2,
    /// Heading, radians, crossroad frame.
    pub heading: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Steering angle, radians.
    pub steer: f64,
}

/// One command as received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRecord {
    /// Simulator time of receipt, seconds.
    pub t: f64,
    /// Car index (config order).
    pub car: usize,
    /// Commanded speed, m/s.
    pub speed: f64,
    /// Commanded steering angle, rad.
    pub steer: f64,
    /// The header's stamp, seconds.
    pub stamp: f64,
    /// The header's `seq` (ROS 1; 0 for ROS 2).
    pub seq: u32,
}

/// An overlap of two footprints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// Simulator time, seconds.
    pub t: f64,
    /// First car (index).
    pub a: usize,
    /// Second car (index).
    pub b: usize,
}

/// A `nav_msgs/Path` as received.
#[derive(Debug, Clone, PartialEq)]
pub struct PathRecord {
    /// Simulator time of receipt, seconds.
    pub t: f64,
    /// Car index.
    pub car: usize,
    /// The first pose's position (mocap frame), if the path has any.
    pub first: Option<(f64, f64)>,
    /// The header's stamp, seconds.
    pub stamp: f64,
}

/// What happens to the poses a car's mocap publishes ([`LabSim::set_pose_fault`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PoseFault {
    /// Published as measured.
    #[default]
    None,
    /// Not published (marker set covered).
    Drop,
    /// Published with position `(v, -v)` (e.g. `1e300`).
    Absurd(f64),
    /// Published with this `frame_id`.
    Frame(String),
    /// Published shifted by `(dx, dy)` metres (mocap frame): a jump the car cannot make.
    Shift(f64, f64),
}

/// A row of the true-state trace (one per car per pose period).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Simulator time, seconds.
    pub t: f64,
    /// Car index.
    pub car: usize,
    /// True state.
    pub state: CarTruth,
}

#[derive(Debug, Clone)]
struct SimCar {
    id: String,
    pose_topic: String,
    command_topic: String,
    path_topic: String,
    wheelbase: f64,
    max_steer: f64,
    max_speed: f64,
    length: f64,
    width: f64,
    rx: f64,
    ry: f64,
    yaw: f64,
    v: f64,
    steer: f64,
    cmd: Option<(f64, f64, f64)>, // speed, steer, receipt time
    fault: PoseFault,
    last_pose_published: Option<f64>,
    paths_received: u64,
}

impl SimCar {
    fn centre(&self) -> Point2 {
        let h = 0.5 * self.wheelbase;
        Point2::new(self.rx + h * self.yaw.cos(), self.ry + h * self.yaw.sin())
    }
    fn truth(&self) -> CarTruth { CarTruth { pos: self.centre(), heading: self.yaw, speed: self.v, steer: self.steer } }
    fn body(&self) -> Body { Body { centre: self.centre(), heading: self.yaw, length: self.length, width: self.width } }
}


struct World {
    cars: Vec<SimCar>,
    commands: Vec<CommandRecord>,
    paths: Vec<PathRecord>,
    collisions: Vec<Collision>,
    colliding: HashSet<(usize, usize)>,
    trace: Vec<TraceRow>,
    queue: VecDeque<(f64, String, String)>, // due time, topic, frame text
    rng: ChaCha8Rng,
    seq: u32,
}

struct Conn {
    id: u64,
    topics: HashSet<String>,
    tx: Sender<String>,
}

struct Shared {
    start: Instant,
    /// Epoch wall time at `start` + `sim.stamp_offset_s`.
    stamp_zero: f64,
    cfg: LabConfig,
    world: Mutex<World>,
    conns: Mutex<Vec<Conn>>,
    advertised: Mutex<HashSet<String>>,
    running: AtomicBool,
    server_up: AtomicBool,
    next_conn: AtomicU64,
    connections_total: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> { m.lock().unwrap_or_else(|e| e.into_inner()) }

impl Shared {
    fn now(&self) -> f64 { self.start.elapsed().as_secs_f64() }

    fn stamp_at(&self, t: f64) -> f64 { self.stamp_zero + t }

    fn broadcast(&self, topic: &str, text: &str) {
        let conns = lock(&self.conns);
        for c in conns.iter() {
            if c.topics.contains(topic) {
                // A closed receiver only means that connection is going away.
                let _ = c.tx.send(text.to_string());
            }
        }
    }
}

/// The running lab simulator (see the module doc). Dropping it stops everything.
pub struct LabSim {
    shared: Arc<Shared>,
    port: u16,
    physics: Option<JoinHandle<()>>,
    server: Option<JoinHandle<()>>,
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl LabSim {
    /// Build the cars of `cfg` at their start poses (`sim.start_offset_m` before the box on
    /// their routes) and start physics and the server on `127.0.0.1:sim.port` (0 = free port).
    pub fn start(cfg: &LabConfig) -> Result<LabSim, LabSimError> {
        let mut cars = Vec::with_capacity(cfg.cars.len());
        for c in &cfg.cars {
            let route = crossroad_route(&cfg.geometry, c.approach, c.turn, c.lane).map_err(|e| LabSimError::Car { car: c.id.clone(), reason: e.to_string() })?;
            let along = (box_entry_along(&cfg.geometry) - cfg.sim_start_offset(&c.id)).max(Meters::ZERO);
            let p = route.point_at(along);
            let yaw = route.heading_at(along).0;
            let h = 0.5 * c.wheelbase_m;
            cars.push(SimCar {
                id: c.id.clone(),
                pose_topic: c.pose_topic.clone(),
                command_topic: c.command_topic.clone(),
                path_topic: c.path_topic.clone(),
                wheelbase: c.wheelbase_m,
                max_steer: c.max_steer_rad,
                max_speed: c.max_speed_mps,
                length: c.length_m,
                width: c.width_m,
                rx: p.x.0 - h * yaw.cos(),
                ry: p.y.0 - h * yaw.sin(),
                yaw,
                v: 0.0,
                steer: 0.0,
                cmd: None,
                fault: PoseFault::None,
                last_pose_published: None,
                paths_received: 0,
            });
        }
        let listener = TcpListener::bind(("127.0.0.1", cfg.sim.port)).map_err(|source| LabSimError::Bind { port: cfg.sim.port, source })?;
        let port = listener.local_addr().map_err(|source| LabSimError::Bind { port: cfg.sim.port, source })?.port();
        let shared = Arc::new(Shared {
            start: Instant::now(),
            stamp_zero: super::clock::RosClock::wall_now() + cfg.sim.stamp_offset_s,
            cfg: cfg.clone(),
            world: Mutex::new(World {
                cars,
                commands: Vec::new(),
                paths: Vec::new(),
                collisions: Vec::new(),
                colliding: HashSet::new(),
                trace: Vec::new(),
                queue: VecDeque::new(),
                rng: ChaCha8Rng::seed_from_u64(cfg.sim.seed),
                seq: 0,
            }),
            conns: Mutex::new(Vec::new()),
            advertised: Mutex::new(HashSet::new()),
            running: AtomicBool::new(true),
            server_up: AtomicBool::new(false),
            next_conn: AtomicU64::new(0),
            connections_total: AtomicU64::new(0),
        });
        let sh = shared.clone();
        let physics = std::thread::Builder::new().name("labsim-physics".into()).spawn(move || physics_loop(&sh)).map_err(LabSimError::Spawn)?;
        let mut sim = LabSim { shared, port, physics: Some(physics), server: None };
        sim.serve(listener)?;
        Ok(sim)
    }

    fn serve(&mut self, listener: TcpListener) -> Result<(), LabSimError> {
        listener.set_nonblocking(true).map_err(|source| LabSimError::Bind { port: self.port, source })?;
        self.shared.server_up.store(true, Ordering::SeqCst);
        let sh = self.shared.clone();
        self.server = Some(std::thread::Builder::new().name("labsim-server".into()).spawn(move || server_loop(&sh, listener)).map_err(LabSimError::Spawn)?);
        Ok(())
    }

    /// The server's port.
    pub fn port(&self) -> u16 { self.port }

    /// `ws://127.0.0.1:<port>`.
    pub fn url(&self) -> String { format!("ws://127.0.0.1:{}", self.port) }

    /// Simulator time (seconds since start).
    pub fn now(&self) -> f64 { self.shared.now() }

    /// Kill the server: close the listener and drop every connection without a close handshake.
    /// Physics goes on.
    pub fn stop_server(&mut self) {
        self.shared.server_up.store(false, Ordering::SeqCst);
        if let Some(h) = self.server.take() {
            // The server thread joins its connection threads before it returns.
            let _ = h.join();
        }
    }

    /// Listen again on the same port.
    pub fn start_server(&mut self) -> Result<(), LabSimError> {
        if self.server.is_some() {
            return Ok(());
        }
        let listener = TcpListener::bind(("127.0.0.1", self.port)).map_err(|source| LabSimError::Bind { port: self.port, source })?;
        self.serve(listener)
    }

    /// Cut (or restore) the pose stream of a car. Returns false for an unknown car.
    pub fn set_dropout(&self, car: &str, on: bool) -> bool { self.set_pose_fault(car, if on { PoseFault::Drop } else { PoseFault::None }) }

    /// Corrupt (or, with [`PoseFault::None`], restore) the poses of a car. Returns false for an
    /// unknown car.
    pub fn set_pose_fault(&self, car: &str, fault: PoseFault) -> bool {
        let mut w = lock(&self.shared.world);
        match w.cars.iter_mut().find(|c| c.id == car) {
            Some(c) => {
                c.fault = fault;
                true
            }
            None => false,
        }
    }

    /// The stamp (seconds, the simulated mocap clock) of a pose sampled now.
    pub fn stamp_now(&self) -> f64 { self.shared.stamp_at(self.shared.now()) }

    /// The simulated mocap clock (seconds) at simulator time `t`.
    pub fn stamp_at(&self, t: f64) -> f64 { self.shared.stamp_at(t) }

    /// Publish a message on a topic to every subscriber (as if another ROS node had).
    pub fn publish(&self, topic: &str, msg: &serde_json::Value) {
        let text = Op::Publish { topic: topic.to_string(), msg: msg.clone(), id: None }.encode();
        self.shared.broadcast(topic, &text);
    }

    /// Index of a car by id.
    pub fn car_index(&self, car: &str) -> Option<usize> { lock(&self.shared.world).cars.iter().position(|c| c.id == car) }

    /// True states of all cars (config order).
    pub fn states(&self) -> Vec<CarTruth> { lock(&self.shared.world).cars.iter().map(SimCar::truth).collect() }

    /// Every command received so far.
    pub fn commands(&self) -> Vec<CommandRecord> { lock(&self.shared.world).commands.clone() }

    /// Every footprint overlap so far (one record per start of an overlap).
    pub fn collisions(&self) -> Vec<Collision> { lock(&self.shared.world).collisions.clone() }

    /// The true-state trace (per car, one row per pose period).
    pub fn trace(&self) -> Vec<TraceRow> { lock(&self.shared.world).trace.clone() }

    /// Simulator time at which the newest pose of a car was published.
    pub fn last_pose_published(&self, car: usize) -> Option<f64> { lock(&self.shared.world).cars.get(car).and_then(|c| c.last_pose_published) }

    /// Every `nav_msgs/Path` received so far.
    pub fn paths(&self) -> Vec<PathRecord> { lock(&self.shared.world).paths.clone() }

    /// Number of `nav_msgs/Path` messages received for a car.
    pub fn paths_received(&self, car: usize) -> u64 { lock(&self.shared.world).cars.get(car).map_or(0, |c| c.paths_received) }

    /// Topics advertised by clients.
    pub fn advertised(&self) -> HashSet<String> { lock(&self.shared.advertised).clone() }

    /// Connections accepted so far.
    pub fn connections_total(&self) -> u64 { self.shared.connections_total.load(Ordering::SeqCst) }

    /// Stop the server and physics.
    pub fn shutdown(&mut self) {
        self.stop_server();
        self.shared.running.store(false, Ordering::SeqCst);
        if let Some(h) = self.physics.take() {
            let _ = h.join();
        }
    }
}

impl Drop for LabSim {
    fn drop(&mut self) { self.shutdown(); }
}

fn physics_loop(sh: &Shared) {
    let cfg = &sh.cfg.sim;
    let frame: LabFrame = sh.cfg.frame.clone();
    let dt_nom = 1.0 / cfg.physics_rate_hz;
    let pose_dt = 1.0 / cfg.pose_rate_hz;
    let mut t_prev = sh.now();
    let mut next_pose = t_prev;
    let ros = sh.cfg.ros_version;
    while sh.running.load(Ordering::SeqCst) {
        let target = t_prev + dt_nom;
        let now = sh.now();
        if target > now {
            std::thread::sleep(Duration::from_secs_f64(target - now));
        }
        let t = sh.now();
        let dt = (t - t_prev).clamp(0.0, 0.05);
        t_prev = t;
        let mut due: Vec<(String, String)> = Vec::new();
        {
            let mut w = lock(&sh.world);
            let a_v = 1.0 - (-dt / cfg.speed_lag_s).exp();
            let a_s = 1.0 - (-dt / cfg.steer_lag_s).exp();
            for c in w.cars.iter_mut() {
                let (vt, st) = match c.cmd {
                    Some((v, s, tr)) if t - tr <= cfg.command_timeout_s => (v.clamp(-c.max_speed, c.max_speed), s.clamp(-c.max_steer, c.max_steer)),
                    Some((_, s, _)) => (0.0, s.clamp(-c.max_steer, c.max_steer)),
                    None => (0.0, 0.0),
                };
                c.v += a_v * (vt - c.v);
                c.steer += a_s * (st - c.steer);
                c.rx += c.v * c.yaw.cos() * dt;
                c.ry += c.v * c.yaw.sin() * dt;
                c.yaw = super::config::wrap_angle(c.yaw + c.v * c.steer.tan() / c.wheelbase * dt);
            }
            let n = w.cars.len();
            let bodies: Vec<Body> = w.cars.iter().map(SimCar::body).collect();
            for a in 0..n {
                for b in a + 1..n {
                    let hit = bodies[a].overlaps(&bodies[b]);
                    if hit && w.colliding.insert((a, b)) {
                        w.collisions.push(Collision { t, a, b });
                    } else if !hit {
                        w.colliding.remove(&(a, b));
                    }
                }
            }
            if t >= next_pose {
                next_pose += pose_dt;
                if next_pose < t {
                    next_pose = t + pose_dt;
                }
                for i in 0..n {
                    let truth = w.cars[i].truth();
                    w.trace.push(TraceRow { t, car: i, state: truth });
                    let fault = w.cars[i].fault.clone();
                    if fault == PoseFault::Drop {
                        continue;
                    }
                    let drop = cfg.drop_probability > 0.0 && w.rng.random::<f64>() < cfg.drop_probability;
                    let nx = gauss(&mut w.rng) * cfg.noise_pos_m;
                    let ny = gauss(&mut w.rng) * cfg.noise_pos_m;
                    let nyaw = gauss(&mut w.rng) * cfg.noise_yaw_rad;
                    if drop {
                        continue;
                    }
                    let noisy = Point2::new(truth.pos.x.0 + nx, truth.pos.y.0 + ny);
                    let (mut x, mut y, yaw) = frame.to_world(noisy, crate::core::units::Radians(truth.heading + nyaw));
                    let mut frame_id = frame.frame_id.clone();
                    match fault {
                        PoseFault::Absurd(v) => (x, y) = (v, -v),
                        PoseFault::Frame(f) => frame_id = f,
                        PoseFault::Shift(dx, dy) => (x, y) = (x + dx, y + dy),
                        PoseFault::None | PoseFault::Drop => {}
                    }
                    w.seq = w.seq.wrapping_add(1);
                    let header = Header { seq: w.seq, stamp: Stamp::from_secs_f64(sh.stamp_at(t)), frame_id, version: ros };
                    let msg = PoseStamped::planar_msg(header, x, y, yaw);
                    let topic = w.cars[i].pose_topic.clone();
                    let text = Op::publish(&topic, &msg).encode();
                    w.queue.push_back((t + cfg.latency_s, topic, text));
                }
            }
            while w.queue.front().is_some_and(|q| q.0 <= t) {
                if let Some((_, topic, text)) = w.queue.pop_front() {
                    if let Some(c) = w.cars.iter_mut().find(|c| c.pose_topic == topic) {
                        c.last_pose_published = Some(t);
                    }
                    due.push((topic, text));
                }
            }
        }
        for (topic, text) in due {
            sh.broadcast(&topic, &text);
        }
    }
}

fn server_loop(sh: &Arc<Shared>, listener: TcpListener) {
    let mut workers: Vec<JoinHandle<()>> = Vec::new();
    while sh.server_up.load(Ordering::SeqCst) && sh.running.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, addr)) => {
                let sh2 = sh.clone();
                if let Ok(h) = std::thread::Builder::new().name("labsim-conn".into()).spawn(move || connection(&sh2, stream, addr)) {
                    workers.push(h);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(2)),
            Err(_) => std::thread::sleep(Duration::from_millis(2)),
        }
        workers.retain(|h| !h.is_finished());
    }
    drop(listener);
    for h in workers {
        let _ = h.join();
    }
}

fn connection(sh: &Arc<Shared>, stream: TcpStream, _addr: SocketAddr) {
    if stream.set_nonblocking(false).is_err() || stream.set_nodelay(true).is_err() || stream.set_read_timeout(Some(Duration::from_millis(2))).is_err() {
        return;
    }
    let raw = match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    };
    let mut hs = tungstenite::accept(stream);
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut ws: WebSocket<TcpStream> = loop {
        match hs {
            Ok(ws) => break ws,
            Err(tungstenite::HandshakeError::Interrupted(mid)) if Instant::now() < deadline && sh.server_up.load(Ordering::SeqCst) => hs = mid.handshake(),
            Err(_) => return,
        }
    };
    // Non-blocking from here on (a read timeout would be rounded up to the kernel tick).
    if raw.set_nonblocking(true).is_err() {
        return;
    }
    sh.connections_total.fetch_add(1, Ordering::SeqCst);
    let id = sh.next_conn.fetch_add(1, Ordering::SeqCst);
    let (tx, rx): (Sender<String>, Receiver<String>) = channel();
    lock(&sh.conns).push(Conn { id, topics: HashSet::new(), tx });
    'outer: while sh.server_up.load(Ordering::SeqCst) && sh.running.load(Ordering::SeqCst) {
        let mut idle = true;
        match ws.read() {
            Ok(Message::Text(t)) => {
                idle = false;
                handle_frame(sh, id, t.as_str(), &mut ws)
            }
            Ok(Message::Close(_)) => break,
            Ok(_) => idle = false,
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => break,
        }
        while let Ok(text) = rx.try_recv() {
            idle = false;
            match ws.send(Message::text(text)) {
                Ok(()) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => {}
                Err(_) => break 'outer,
            }
        }
        if idle {
            match ws.flush() {
                Ok(()) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => {}
                Err(_) => break,
            }
            std::thread::sleep(Duration::from_micros(300));
        }
    }
    lock(&sh.conns).retain(|c| c.id != id);
    // A killed server: no close handshake, just the socket going away.
    let _ = raw.shutdown(Shutdown::Both);
}

fn handle_frame(sh: &Shared, conn: u64, text: &str, ws: &mut WebSocket<TcpStream>) {
    let status = |ws: &mut WebSocket<TcpStream>, msg: String| {
        let _ = ws.send(Message::text(Op::Status { level: "error".into(), msg, id: None }.encode()));
    };
    let op = match Op::decode(text) {
        Ok(op) => op,
        Err(e) => return status(ws, e.to_string()),
    };
    match op {
        Op::Subscribe { topic, .. } => {
            if let Some(c) = lock(&sh.conns).iter_mut().find(|c| c.id == conn) {
                c.topics.insert(topic);
            }
        }
        Op::Unsubscribe { topic, .. } => {
            if let Some(c) = lock(&sh.conns).iter_mut().find(|c| c.id == conn) {
                c.topics.remove(&topic);
            }
        }
        Op::Advertise { topic, msg_type, .. } => {
            if MsgType::parse(&msg_type).is_none() {
                return status(ws, format!("advertise {topic}: unknown type {msg_type}"));
            }
            lock(&sh.advertised).insert(topic);
        }
        Op::Unadvertise { topic, .. } => {
            lock(&sh.advertised).remove(&topic);
        }
        Op::Publish { topic, msg, .. } => {
            let t = sh.now();
            let mut err = None;
            {
                let mut w = lock(&sh.world);
                if let Some(i) = w.cars.iter().position(|c| c.command_topic == topic) {
                    match AckermannDriveStamped::from_json(&msg) {
                        Ok(m) => {
                            let (v, s) = (m.drive.speed as f64, m.drive.steering_angle as f64);
                            w.cars[i].cmd = Some((v, s, t));
                            w.commands.push(CommandRecord { t, car: i, speed: v, steer: s, stamp: m.header.stamp.as_secs_f64(), seq: m.header.seq });
                        }
                        Err(e) => err = Some(format!("{topic}: {e}")),
                    }
                } else if let Some(i) = w.cars.iter().position(|c| c.path_topic == topic) {
                    match PathMsg::from_json(&msg) {
                        Ok(p) => {
                            w.cars[i].paths_received += 1;
                            let first = p.poses.first().map(|q| (q.pose.position.x, q.pose.position.y));
                            w.paths.push(PathRecord { t, car: i, first, stamp: p.header.stamp.as_secs_f64() });
                        }
                        Err(e) => err = Some(format!("{topic}: {e}")),
                    }
                }
            }
            if let Some(e) = err {
                return status(ws, e);
            }
            sh.broadcast(&topic, &Op::Publish { topic: topic.clone(), msg, id: None }.encode());
        }
        Op::Status { .. } => {}
    }
}

