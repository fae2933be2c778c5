//! Blocking TCP TraCI client on top of [`super::proto`].
//!
//! A closed-loop step costs one round trip: queued set commands (speed, speed mode, ...), the
//! simulation step and every subscription result travel in one message each way. When vehicles
//! depart and automatic subscription is on ([`Client::set_auto_subscribe`]), one more round trip
//! subscribes them so the [`StepResult`] already holds their state.

use super::constants as c;
use super::proto::{self, Expect, Payload, ProtoError, ProtoErrorKind, Reader, Reply, Value};
use crate::core::ids::VehicleId;
use crate::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::Arc;
use std::time::Duration;

/// Errors of the TraCI client.
#[derive(Debug, thiserror::Error)]
pub enum TraciError {
    /// A socket operation failed.
    #[error("TraCI I/O error while {context}: {source}")]
    Io {
        /// What the client was doing.
        context: &'static str,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// SUMO did not answer within the socket timeout.
    #[error("SUMO did not answer within {0:?} (hung or too slow; socket timeout)")]
    Timeout(Duration),
    /// SUMO closed the connection (it exited or crashed).
    #[error("SUMO closed the TraCI connection while {0} (did it exit or crash? see its log)")]
    Closed(&'static str),
    /// SUMO's bytes could not be decoded.
    #[error(transparent)]
    Protocol(#[from] ProtoError),
    /// SUMO answered a command with an error status.
    #[error("SUMO refused command 0x{command:02x} (variable 0x{var:02x}, object '{object}'): {message}")]
    Sumo {
        /// Command id.
        command: u8,
        /// Variable id (0 when the command has none).
        var: u8,
        /// Object id (may be empty).
        object: String,
        /// SUMO's message.
        message: String,
    },
    /// The vehicle is not (or no longer) in the simulation. Recoverable: the run can go on.
    #[error("vehicle '{id}' is not known to SUMO (it left the network or has not departed): {message}")]
    VehicleNotKnown {
        /// The vehicle id.
        id: VehicleId,
        /// SUMO's message.
        message: String,
    },
    /// SUMO speaks another TraCI API version.
    #[error("TraCI API version mismatch: ceim needs API {expected} (SUMO 1.28), but the SUMO binary reports API {found} ('{identifier}'); install the pinned SUMO with `bash scripts/setup-sumo`")]
    VersionMismatch {
        /// The version this client needs.
        expected: i32,
        /// The version SUMO reported.
        found: i32,
        /// SUMO's identifier string.
        identifier: String,
    },
    /// A value of another type than the variable should have.
    #[error("unexpected {found} for variable 0x{var:02x} of '{object}' (expected {expected})")]
    UnexpectedValue {
        /// Variable id.
        var: u8,
        /// Object id.
        object: String,
        /// The type expected.
        expected: &'static str,
        /// The type found.
        found: &'static str,
    },
}

impl TraciError {
    /// Whether the run can continue after this error (a vehicle that left the simulation).
    pub fn is_recoverable(&self) -> bool {
        matches!(self, TraciError::VehicleNotKnown { .. })
    }
}

/// A failed queued command (e.g. a set command for a vehicle that has just left).
#[derive(Debug, Clone, PartialEq)]
pub struct CommandError {
    /// Command id.
    pub command: u8,
    /// Variable id (0 when none).
    pub var: u8,
    /// Object id.
    pub object: String,
    /// SUMO's message.
    pub message: String,
}

impl CommandError {
    /// Whether SUMO refused because the vehicle is not known (left or not yet departed).
    pub fn is_vehicle_not_known(&self) -> bool {
        is_not_known_message(&self.message)
    }

    /// Converts into a [`TraciError`] ([`TraciError::VehicleNotKnown`] where it applies).
    pub fn into_error(self) -> TraciError {
        if self.is_vehicle_not_known() && is_vehicle_command(self.command) {
            TraciError::VehicleNotKnown { id: VehicleId::new(&self.object), message: self.message }
        } else {
            TraciError::Sumo { command: self.command, var: self.var, object: self.object, message: self.message }
        }
    }
}

fn is_not_known_message(m: &str) -> bool {
    m.contains("is not known")
}

fn is_vehicle_command(cmd: u8) -> bool {
    matches!(cmd, c::CMD_GET_VEHICLE_VARIABLE | c::CMD_SET_VEHICLE_VARIABLE | c::CMD_SUBSCRIBE_VEHICLE_VARIABLE)
}

/// A vehicle variable that can be subscribed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VehVar {
    /// Position (centre of the front bumper, SUMO's convention), m.
    Position,
    /// Speed, m/s.
    Speed,
    /// Heading angle.
    Angle,
    /// Current lane id.
    LaneId,
    /// Position along the current lane, m.
    LanePosition,
    /// Current edge id.
    RoadId,
    /// Acceleration, m/s².
    Acceleration,
    /// Index of the current edge in the route.
    RouteIndex,
    /// Index of the current lane on its edge.
    LaneIndex,
}

impl VehVar {
    /// Every variable, in the order of [`VehicleState`]'s fields.
    pub const ALL: [VehVar; 9] = [
        VehVar::Position,
        VehVar::Speed,
        VehVar::Angle,
        VehVar::LaneId,
        VehVar::LanePosition,
        VehVar::RoadId,
        VehVar::Acceleration,
        VehVar::RouteIndex,
        VehVar::LaneIndex,
    ];

    /// The TraCI variable id.
    pub fn id(self) -> u8 {
        match self {
            VehVar::Position => c::VAR_POSITION,
            VehVar::Speed => c::VAR_SPEED,
            VehVar::Angle => c::VAR_ANGLE,
            VehVar::LaneId => c::VAR_LANE_ID,
            VehVar::LanePosition => c::VAR_LANEPOSITION,
            VehVar::RoadId => c::VAR_ROAD_ID,
            VehVar::Acceleration => c::VAR_ACCELERATION,
            VehVar::RouteIndex => c::VAR_ROUTE_INDEX,
            VehVar::LaneIndex => c::VAR_LANE_INDEX,
        }
    }
}

/// The subscribed state of one vehicle after a step; fields not subscribed are `None`.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleState {
    /// Vehicle id.
    pub id: VehicleId,
    /// Position (front bumper centre), world frame.
    pub position: Option<Point2>,
    /// Speed.
    pub speed: Option<MetersPerSecond>,
    /// SUMO's heading converted to radians: navigational convention, clockwise from north
    /// (0 = north, π/2 = east). See [`sumo_angle_to_heading`] for the math convention.
    pub angle: Option<Radians>,
    /// Lane id (`":C_…"` for a lane inside the junction).
    pub lane_id: Option<Arc<str>>,
    /// Position along the lane from its start.
    pub lane_position: Option<Meters>,
    /// Edge id.
    pub road_id: Option<Arc<str>>,
    /// Acceleration.
    pub acceleration: Option<MetersPerSecond2>,
    /// Index of the current edge in the route (internal edges count as the previous edge).
    pub route_index: Option<i32>,
    /// Index of the lane on its edge.
    pub lane_index: Option<i32>,
}

impl VehicleState {
    /// A state with only the id set.
    pub fn new(id: VehicleId) -> Self {
        Self {
            id,
            position: None,
            speed: None,
            angle: None,
            lane_id: None,
            lane_position: None,
            road_id: None,
            acceleration: None,
            route_index: None,
            lane_index: None,
        }
    }
}

/// Converts SUMO's navigational angle (clockwise from north) to the math heading
/// (counter-clockwise from east, in (-π, π]).
pub fn sumo_angle_to_heading(angle: Radians) -> Radians {
    let h = std::f64::consts::FRAC_PI_2 - angle.0;
    Radians(h.sin().atan2(h.cos()))
}

/// What one simulation step reported.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepResult {
    /// Simulation time after the step.
    pub time: Seconds,
    /// Vehicles that entered the network in this step.
    pub departed: Vec<VehicleId>,
    /// Vehicles that left the network in this step (their subscriptions are gone).
    pub arrived: Vec<VehicleId>,
    /// Vehicles involved in a collision in this step (SUMO's collision check).
    pub colliding: Vec<VehicleId>,
    /// Vehicles in the network plus those still waiting to be inserted; 0 means the scenario
    /// is over (SUMO ignores `--end` under TraCI: stop on 0 and close).
    pub min_expected: i32,
    /// States of every subscribed vehicle still in the network, in SUMO's order followed by
    /// vehicles auto-subscribed in this step.
    pub vehicles: Vec<VehicleState>,
    /// Queued commands SUMO refused (e.g. setSpeed for a vehicle that has just left).
    pub command_errors: Vec<CommandError>,
}

impl StepResult {
    /// The state of vehicle `id`, if it is subscribed and still in the network.
    pub fn vehicle(&self, id: &VehicleId) -> Option<&VehicleState> {
        self.vehicles.iter().find(|v| v.id == *id)
    }
}

/// One collision reported by `simulation.getCollisions`.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The vehicle that caused the collision.
    pub collider: VehicleId,
    /// The vehicle that was hit.
    pub victim: VehicleId,
    /// Collider's vehicle type.
    pub collider_type: String,
    /// Victim's vehicle type.
    pub victim_type: String,
    /// Collider's speed.
    pub collider_speed: MetersPerSecond,
    /// Victim's speed.
    pub victim_speed: MetersPerSecond,
    /// SUMO's collision type (e.g. "collision", "junction", "frontal", "side").
    pub kind: String,
    /// Lane where it happened.
    pub lane: String,
    /// Position on the lane.
    pub pos: Meters,
}

/// One outgoing connection of a lane (`lane.getLinks`).
#[derive(Debug, Clone, PartialEq)]
pub struct LaneLink {
    /// The lane reached after the junction.
    pub to_lane: String,
    /// The internal (junction) lane on the way, empty when none.
    pub via_lane: String,
    /// Whether the link has priority.
    pub has_priority: bool,
    /// Whether it is open.
    pub is_open: bool,
    /// Whether it has an approaching foe.
    pub has_foe: bool,
    /// Link state letter (e.g. "M" major, "m" minor).
    pub state: String,
    /// Direction letter ("s" straight, "l" left, "r" right, "t" turnaround).
    pub direction: String,
    /// Length of the link, m.
    pub length: Meters,
}

#[derive(Debug, Clone)]
enum Pending {
    /// A queued set command on `object`.
    Set { command: u8, var: u8, object: VehicleId },
    /// A sim-variable subscription.
    SimSubscribe,
}

/// Interns strings so repeated ids cost no allocation.
#[derive(Debug, Default)]
struct Interner {
    map: HashMap<Box<str>, Arc<str>>,
}

impl Interner {
    #[inline]
    fn get(&mut self, s: &str) -> Arc<str> {
        if let Some(a) = self.map.get(s) {
            return a.clone();
        }
        let a: Arc<str> = Arc::from(s);
        self.map.insert(Box::from(s), a.clone());
        a
    }
    fn forget(&mut self, s: &str) {
        self.map.remove(s);
    }
}

const SIM_VARS: [u8; 5] = [
    c::VAR_TIME,
    c::VAR_DEPARTED_VEHICLES_IDS,
    c::VAR_ARRIVED_VEHICLES_IDS,
    c::VAR_MIN_EXPECTED_VEHICLES,
    c::VAR_COLLIDING_VEHICLES_IDS,
];

/// The pure decoder of subscription results into [`StepResult`]s that [`Client`] uses (no
/// I/O; ids are interned, so known vehicle, lane and edge ids cost no allocation).
#[derive(Debug, Default)]
pub struct StepDecoder {
    vehicle_ids: Interner,
    strings: Interner,
}

impl StepDecoder {
    /// A decoder with empty intern tables.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets an interned vehicle id (after the vehicle left).
    pub fn forget_vehicle(&mut self, id: &str) {
        self.vehicle_ids.forget(id);
    }

    /// Reads a whole simulationStep reply (status, count, subscription results) off `r` into
    /// `res`: simulation variables into its fields, vehicle states into `res.vehicles`.
    pub fn read_step(&mut self, r: &mut Reader<'_>, res: &mut StepResult) -> Result<(), TraciError> {
        let st = r.status(c::CMD_SIMSTEP)?;
        if !st.is_ok() {
            return Err(TraciError::Sumo { command: c::CMD_SIMSTEP, var: 0, object: String::new(), message: st.description });
        }
        let at = r.pos();
        let n = r.i32()?;
        if n < 0 || n as usize > r.remaining() / 7 {
            return Err(ProtoError { offset: at, kind: ProtoErrorKind::BadLength(n as i64) }.into());
        }
        res.vehicles.reserve(n as usize);
        for _ in 0..n {
            self.read_subscription(r, res)?;
        }
        Ok(())
    }

    /// Reads one subscription result off `r` into `res` without allocating for known ids.
    pub fn read_subscription(&mut self, r: &mut Reader<'_>, res: &mut StepResult) -> Result<(), TraciError> {
        let (response, end) = r.command_header()?;
        let id = r.str()?;
        let n = r.u8()?;
        match response {
            c::RESPONSE_SUBSCRIBE_SIM_VARIABLE => {
                for _ in 0..n {
                    let var = r.u8()?;
                    let st = r.u8()?;
                    if st != c::RTYPE_OK {
                        let msg = match r.value()? {
                            Value::String(s) => s,
                            v => v.type_name().to_string(),
                        };
                        return Err(TraciError::Sumo { command: c::CMD_SUBSCRIBE_SIM_VARIABLE, var, object: String::new(), message: msg });
                    }
                    match var {
                        c::VAR_TIME => res.time = Seconds(typed_f64(r)?),
                        c::VAR_MIN_EXPECTED_VEHICLES => res.min_expected = typed_i32(r)?,
                        c::VAR_DEPARTED_VEHICLES_IDS => self.id_list(r, &mut res.departed)?,
                        c::VAR_ARRIVED_VEHICLES_IDS => self.id_list(r, &mut res.arrived)?,
                        c::VAR_COLLIDING_VEHICLES_IDS => self.id_list(r, &mut res.colliding)?,
                        _ => {
                            r.value()?;
                        }
                    }
                }
            }
            c::RESPONSE_SUBSCRIBE_VEHICLE_VARIABLE => {
                let mut v = VehicleState::new(VehicleId(self.vehicle_ids.get(id)));
                for _ in 0..n {
                    let var = r.u8()?;
                    let st = r.u8()?;
                    if st != c::RTYPE_OK {
                        r.value()?; // error text; the field stays None
                        continue;
                    }
                    match var {
                        c::VAR_POSITION => {
                            r.expect_type(c::POSITION_2D)?;
                            v.position = Some(Point2::new(r.f64()?, r.f64()?));
                        }
                        c::VAR_SPEED => v.speed = Some(MetersPerSecond(typed_f64(r)?)),
                        c::VAR_ANGLE => v.angle = Some(Radians(typed_f64(r)?.to_radians())),
                        c::VAR_LANE_ID => v.lane_id = Some(self.typed_interned(r)?),
                        c::VAR_LANEPOSITION => v.lane_position = Some(Meters(typed_f64(r)?)),
                        c::VAR_ROAD_ID => v.road_id = Some(self.typed_interned(r)?),
                        c::VAR_ACCELERATION => v.acceleration = Some(MetersPerSecond2(typed_f64(r)?)),
                        c::VAR_ROUTE_INDEX => v.route_index = Some(typed_i32(r)?),
                        c::VAR_LANE_INDEX => v.lane_index = Some(typed_i32(r)?),
                        _ => {
                            r.value()?;
                        }
                    }
                }
                res.vehicles.push(v);
            }
            _ => {
                // a subscription of another domain made elsewhere: skip its variables
                for _ in 0..n {
                    r.u8()?;
                    r.u8()?;
                    r.value()?;
                }
            }
        }
        if r.pos() != end {
            return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::LengthMismatch { end: r.pos(), declared: end } }.into());
        }
        Ok(())
    }

    fn id_list(&mut self, r: &mut Reader<'_>, out: &mut Vec<VehicleId>) -> Result<(), TraciError> {
        r.expect_type(c::TYPE_STRINGLIST)?;
        let at = r.pos();
        let n = r.i32()?;
        if n < 0 || n as usize > r.remaining() / 4 {
            return Err(ProtoError { offset: at, kind: ProtoErrorKind::BadLength(n as i64) }.into());
        }
        out.reserve(n as usize);
        for _ in 0..n {
            out.push(VehicleId(self.vehicle_ids.get(r.str()?)));
        }
        Ok(())
    }

    fn typed_interned(&mut self, r: &mut Reader<'_>) -> Result<Arc<str>, TraciError> {
        r.expect_type(c::TYPE_STRING)?;
        Ok(self.strings.get(r.str()?))
    }

}

/// A blocking TraCI connection to one SUMO.
#[derive(Debug)]
pub struct Client {
    stream: TcpStream,
    timeout: Duration,
    /// The message being built; `queued` describes its commands.
    out: Vec<u8>,
    queued: Vec<Pending>,
    inbuf: Vec<u8>,
    sim_subscribed: bool,
    auto_vars: Vec<u8>,
    decoder: StepDecoder,
    deferred_errors: Vec<CommandError>,
    last_time: Seconds,
}

/// Subscription begin/end meaning "the whole simulation" (SUMO's invalid double).
const ALWAYS: f64 = c::INVALID_DOUBLE_VALUE;

impl Client {
    /// Connects to SUMO at `addr`; `timeout` bounds the connect and every later read or write.
    pub fn connect(addr: impl ToSocketAddrs, timeout: Duration) -> Result<Self, TraciError> {
        let addrs: Vec<SocketAddr> = addr
            .to_socket_addrs()
            .map_err(|source| TraciError::Io { context: "resolving the address", source })?
            .collect();
        let mut last = io::Error::new(io::ErrorKind::InvalidInput, "no address");
        for a in addrs {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(s) => return Self::from_stream(s, timeout),
                Err(e) => last = e,
            }
        }
        Err(TraciError::Io { context: "connecting", source: last })
    }

    /// Wraps a connected stream (sets no-delay and the timeouts).
    pub fn from_stream(stream: TcpStream, timeout: Duration) -> Result<Self, TraciError> {
        let io = |source| TraciError::Io { context: "configuring the socket", source };
        stream.set_nodelay(true).map_err(io)?;
        stream.set_read_timeout(Some(timeout)).map_err(io)?;
        stream.set_write_timeout(Some(timeout)).map_err(io)?;
        let mut cl = Self {
            stream,
            timeout,
            out: Vec::with_capacity(4096),
            queued: Vec::new(),
            inbuf: Vec::with_capacity(64 * 1024),
            sim_subscribed: false,
            auto_vars: Vec::new(),
            decoder: StepDecoder::new(),
            deferred_errors: Vec::new(),
            last_time: Seconds::ZERO,
        };
        cl.reset_out();
        Ok(cl)
    }

    /// Changes the socket timeout for reads and writes.
    pub fn set_timeout(&mut self, timeout: Duration) -> Result<(), TraciError> {
        let io = |source| TraciError::Io { context: "configuring the socket", source };
        self.stream.set_read_timeout(Some(timeout)).map_err(io)?;
        self.stream.set_write_timeout(Some(timeout)).map_err(io)?;
        self.timeout = timeout;
        Ok(())
    }

    /// The simulation time of the last step.
    pub fn time(&self) -> Seconds {
        self.last_time
    }

    fn reset_out(&mut self) {
        self.out.clear();
        proto::start_message(&mut self.out);
        self.queued.clear();
    }

    fn io_err(&self, context: &'static str, e: io::Error) -> TraciError {
        match e.kind() {
            io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => TraciError::Timeout(self.timeout),
            io::ErrorKind::BrokenPipe | io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionAborted => {
                TraciError::Closed(context)
            }
            _ => TraciError::Io { context, source: e },
        }
    }

    /// Sends the built message and reads one reply message into `inbuf`; returns the body range.
    fn exchange(&mut self, context: &'static str) -> Result<std::ops::Range<usize>, TraciError> {
        proto::finish_message(&mut self.out, 0);
        let res = self.stream.write_all(&self.out);
        if let Err(e) = res {
            self.reset_out();
            return Err(self.io_err(context, e));
        }
        self.inbuf.clear();
        let mut chunk = [0u8; 16 * 1024];
        loop {
            match proto::split_message(&self.inbuf) {
                Ok(Some((_, len))) => {
                    if self.inbuf.len() != len {
                        return Err(TraciError::Protocol(ProtoError {
                            offset: len,
                            kind: ProtoErrorKind::Trailing(self.inbuf.len() - len),
                        }));
                    }
                    return Ok(4..len);
                }
                Ok(None) => {}
                Err(e) => return Err(e.into()),
            }
            // read directly into the buffer's spare space when large, else via chunk
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(TraciError::Closed(context)),
                Ok(n) => self.inbuf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io_err(context, e)),
            }
        }
    }

    /// Reads the replies to the queued commands off `r` (collecting failures).
    fn read_queued(&mut self, r: &mut Reader<'_>, queued: &[Pending], errors: &mut Vec<CommandError>) -> Result<(), TraciError> {
        for p in queued {
            match p {
                Pending::Set { command, var, object } => {
                    let st = r.status(*command)?;
                    if !st.is_ok() {
                        errors.push(CommandError {
                            command: *command,
                            var: *var,
                            object: object.to_string(),
                            message: st.description,
                        });
                    }
                }
                Pending::SimSubscribe => {
                    let st = r.status(c::CMD_SUBSCRIBE_SIM_VARIABLE)?;
                    if !st.is_ok() {
                        return Err(TraciError::Sumo {
                            command: c::CMD_SUBSCRIBE_SIM_VARIABLE,
                            var: 0,
                            object: String::new(),
                            message: st.description,
                        });
                    }
                    // the immediate result describes the current step; skip it
                    r.subscription_result()?;
                }
            }
        }
        Ok(())
    }

    /// Sends the queued commands plus one `extra` command and returns the extra's reply.
    fn request(&mut self, extra: impl FnOnce(&mut Vec<u8>), expect: Expect, context: &'static str) -> Result<Reply, TraciError> {
        extra(&mut self.out);
        let queued = std::mem::take(&mut self.queued);
        let range = match self.exchange(context) {
            Ok(r) => r,
            Err(e) => {
                self.reset_out();
                return Err(e);
            }
        };
        let inbuf = std::mem::take(&mut self.inbuf);
        let mut r = Reader::new(&inbuf[range]);
        let mut errors = Vec::new();
        let res = self.read_queued(&mut r, &queued, &mut errors).and_then(|_| {
            let rep = r.reply(expect)?;
            if r.remaining() > 0 {
                return Err(TraciError::Protocol(ProtoError { offset: r.pos(), kind: ProtoErrorKind::Trailing(r.remaining()) }));
            }
            Ok(rep)
        });
        self.inbuf = inbuf;
        self.deferred_errors.extend(errors);
        self.reset_out();
        res
    }

    /// Sends `commands` (encoded command bytes, without the message header) as one message after
    /// flushing any queued commands, and returns SUMO's raw reply message (with its header).
    /// For capturing protocol fixtures and debugging; the client's own state is not updated.
    pub fn raw_exchange(&mut self, commands: &[u8]) -> Result<Vec<u8>, TraciError> {
        let errors = self.flush()?;
        self.deferred_errors = errors;
        self.out.extend_from_slice(commands);
        let range = self.exchange("exchanging raw bytes");
        self.reset_out();
        let range = range?;
        Ok(self.inbuf[..range.end].to_vec())
    }

    // ---- basic commands ---------------------------------------------------------------------

    /// getVersion: SUMO's API version and identifier.
    pub fn version(&mut self) -> Result<(i32, String), TraciError> {
        let rep = self.request(|o| proto::encode_simple(o, c::CMD_GETVERSION), Expect::Version, "getting the version")?;
        check_ok(&rep, 0, "")?;
        match rep.payload {
            Payload::Version { api, identifier } => Ok((api, identifier)),
            _ => Err(TraciError::Closed("getting the version")),
        }
    }

    /// getVersion, failing with [`TraciError::VersionMismatch`] unless the API is 22.
    pub fn check_version(&mut self) -> Result<String, TraciError> {
        let (api, identifier) = self.version()?;
        if api != c::TRACI_VERSION {
            return Err(TraciError::VersionMismatch { expected: c::TRACI_VERSION, found: api, identifier });
        }
        Ok(identifier)
    }

    /// setOrder: this client's position among several clients (set before anything else).
    pub fn set_order(&mut self, order: i32) -> Result<(), TraciError> {
        let rep = self.request(|o| proto::encode_set_order(o, order), Expect::StatusOnly(c::CMD_SETORDER), "setting the order")?;
        check_ok(&rep, 0, "")
    }

    /// Sends the queued commands alone; returns those SUMO refused (and earlier deferred ones).
    pub fn flush(&mut self) -> Result<Vec<CommandError>, TraciError> {
        if !self.queued.is_empty() {
            let queued = std::mem::take(&mut self.queued);
            let range = match self.exchange("sending queued commands") {
                Ok(r) => r,
                Err(e) => {
                    self.reset_out();
                    return Err(e);
                }
            };
            let inbuf = std::mem::take(&mut self.inbuf);
            let mut r = Reader::new(&inbuf[range]);
            let mut errors = Vec::new();
            let res = self.read_queued(&mut r, &queued, &mut errors);
            self.inbuf = inbuf;
            self.deferred_errors.extend(errors);
            self.reset_out();
            res?;
        }
        Ok(std::mem::take(&mut self.deferred_errors))
    }

    /// Sends close and waits for SUMO's acknowledgement. SUMO then writes its outputs and exits.
    pub fn close(mut self) -> Result<(), TraciError> {
        let rep = self.request(|o| proto::encode_simple(o, c::CMD_CLOSE), Expect::StatusOnly(c::CMD_CLOSE), "closing")?;
        check_ok(&rep, 0, "")
    }

    // ---- stepping -----------------------------------------------------------------------------

    /// Subscribes every vehicle that departs from now on to `vars` (in the round trip right
    /// after the step that reports its departure), so each [`StepResult`] carries its state.
    pub fn set_auto_subscribe(&mut self, vars: &[VehVar]) {
        self.auto_vars = vars.iter().map(|v| v.id()).collect();
    }

    /// Advances the simulation to `target` (0 or anything ≤ now: one step), sending every queued
    /// command first in the same message, and returns the step's results.
    ///
    /// SUMO 1.28 drops the replies of commands sent in the same message as a simulationStep that
    /// spans several steps, so with a non-zero `target` queued commands go in a message of their
    /// own first (one more round trip); `Seconds::ZERO` keeps everything in one message.
    pub fn step(&mut self, target: Seconds) -> Result<StepResult, TraciError> {
        if !self.sim_subscribed {
            proto::encode_subscribe(&mut self.out, c::CMD_SUBSCRIBE_SIM_VARIABLE, ALWAYS, ALWAYS, "", &SIM_VARS);
            self.queued.push(Pending::SimSubscribe);
            let errors = self.flush()?;
            self.deferred_errors = errors;
            self.sim_subscribed = true;
        }
        if target.0 != 0.0 && !self.queued.is_empty() {
            let errors = self.flush()?;
            self.deferred_errors = errors;
        }
        proto::encode_simstep(&mut self.out, target.0);
        let queued = std::mem::take(&mut self.queued);
        let range = match self.exchange("stepping") {
            Ok(r) => r,
            Err(e) => {
                self.reset_out();
                return Err(e);
            }
        };
        let mut res = StepResult { time: self.last_time, ..Default::default() };
        res.command_errors = std::mem::take(&mut self.deferred_errors);
        let inbuf = std::mem::take(&mut self.inbuf);
        let parsed = (|| -> Result<(), TraciError> {
            let mut r = Reader::new(&inbuf[range.clone()]);
            self.read_queued(&mut r, &queued, &mut res.command_errors)?;
            self.decoder.read_step(&mut r, &mut res)?;
            if r.remaining() > 0 {
                return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::Trailing(r.remaining()) }.into());
            }
            Ok(())
        })();
        self.inbuf = inbuf;
        self.reset_out();
        parsed?;
        self.last_time = res.time;
        for a in &res.arrived {
            self.decoder.forget_vehicle(a.as_str());
        }
        if !self.auto_vars.is_empty() && !res.departed.is_empty() {
            self.subscribe_departed(&mut res)?;
        }
        Ok(res)
    }

    /// One round trip subscribing the step's departed vehicles; appends their states.
    fn subscribe_departed(&mut self, res: &mut StepResult) -> Result<(), TraciError> {
        let vars = std::mem::take(&mut self.auto_vars);
        for id in &res.departed {
            proto::encode_subscribe(&mut self.out, c::CMD_SUBSCRIBE_VEHICLE_VARIABLE, ALWAYS, ALWAYS, id.as_str(), &vars);
        }
        self.auto_vars = vars;
        let range = match self.exchange("subscribing departed vehicles") {
            Ok(r) => r,
            Err(e) => {
                self.reset_out();
                return Err(e);
            }
        };
        let inbuf = std::mem::take(&mut self.inbuf);
        let parsed = (|| -> Result<(), TraciError> {
            let mut r = Reader::new(&inbuf[range.clone()]);
            for i in 0..res.departed.len() {
                let st = r.status(c::CMD_SUBSCRIBE_VEHICLE_VARIABLE)?;
                if st.is_ok() {
                    self.decoder.read_subscription(&mut r, res)?;
                } else {
                    let id = &res.departed[i];
                    // a vehicle that departed and arrived in the same step is simply gone
                    if !(is_not_known_message(&st.description) && res.arrived.contains(id)) {
                        res.command_errors.push(CommandError {
                            command: c::CMD_SUBSCRIBE_VEHICLE_VARIABLE,
                            var: 0,
                            object: id.to_string(),
                            message: st.description,
                        });
                    }
                }
            }
            if r.remaining() > 0 {
                return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::Trailing(r.remaining()) }.into());
            }
            Ok(())
        })();
        self.inbuf = inbuf;
        self.reset_out();
        parsed
    }

    // ---- subscriptions -------------------------------------------------------------------------

    /// Subscribes vehicle `id` to `vars` now (one round trip) and returns its current state.
    pub fn subscribe_vehicle(&mut self, id: &VehicleId, vars: &[VehVar]) -> Result<VehicleState, TraciError> {
        let ids: Vec<u8> = vars.iter().map(|v| v.id()).collect();
        let rep = self.request(
            |o| proto::encode_subscribe(o, c::CMD_SUBSCRIBE_VEHICLE_VARIABLE, ALWAYS, ALWAYS, id.as_str(), &ids),
            Expect::Subscribe(c::RESPONSE_SUBSCRIBE_VEHICLE_VARIABLE),
            "subscribing a vehicle",
        )?;
        check_ok(&rep, 0, id.as_str())?;
        // re-encode the decoded result and parse it with the step decoder (one code path)
        let mut buf = Vec::new();
        if let Payload::Subscriptions(subs) = &rep.payload {
            for s in subs {
                proto::encode_subscription_result(&mut buf, s);
            }
        }
        let mut res = StepResult::default();
        let mut r = Reader::new(&buf);
        self.decoder.read_subscription(&mut r, &mut res)?;
        res.vehicles.pop().ok_or(TraciError::Closed("subscribing a vehicle"))
    }

    /// Cancels the subscription of vehicle `id`.
    pub fn unsubscribe_vehicle(&mut self, id: &VehicleId) -> Result<(), TraciError> {
        let rep = self.request(
            |o| proto::encode_subscribe(o, c::CMD_SUBSCRIBE_VEHICLE_VARIABLE, ALWAYS, ALWAYS, id.as_str(), &[]),
            Expect::StatusOnly(c::CMD_SUBSCRIBE_VEHICLE_VARIABLE),
            "unsubscribing a vehicle",
        )?;
        check_ok(&rep, 0, id.as_str())
    }

    // ---- queued vehicle set commands ------------------------------------------------------------

    fn queue_double(&mut self, id: &VehicleId, var: u8, v: f64) {
        proto::encode_set_double(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, var, id.as_str(), v);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var, object: id.clone() });
    }
    fn queue_int(&mut self, id: &VehicleId, var: u8, v: i32) {
        proto::encode_set_int(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, var, id.as_str(), v);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var, object: id.clone() });
    }

    /// Queues `vehicle.setSpeed` (negative: give control back to SUMO's car-following model).
    pub fn set_speed(&mut self, id: &VehicleId, v: MetersPerSecond) {
        self.queue_double(id, c::VAR_SPEED, v.0);
    }
    /// Queues `vehicle.setSpeedMode` (bit field; 32 = ignore all safety checks and right of way
    /// at junctions, 31 = SUMO default).
    pub fn set_speed_mode(&mut self, id: &VehicleId, mode: i32) {
        self.queue_int(id, c::VAR_SPEEDSETMODE, mode);
    }
    /// Queues `vehicle.setLaneChangeMode` (bit field; 0 = no lane changes by SUMO).
    pub fn set_lane_change_mode(&mut self, id: &VehicleId, mode: i32) {
        self.queue_int(id, c::VAR_LANECHANGE_MODE, mode);
    }
    /// Queues `vehicle.slowDown`: reach `v` linearly over `duration`.
    pub fn slow_down(&mut self, id: &VehicleId, v: MetersPerSecond, duration: Seconds) {
        proto::encode_set_double_pair(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, c::CMD_SLOWDOWN, id.as_str(), v.0, duration.0);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var: c::CMD_SLOWDOWN, object: id.clone() });
    }
    /// Queues `vehicle.setAcceleration`: hold acceleration `a` for `duration`.
    pub fn set_acceleration(&mut self, id: &VehicleId, a: MetersPerSecond2, duration: Seconds) {
        proto::encode_set_double_pair(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, c::VAR_ACCELERATION, id.as_str(), a.0, duration.0);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var: c::VAR_ACCELERATION, object: id.clone() });
    }
    /// Queues `vehicle.setAccel` (the vehicle's maximum acceleration).
    pub fn set_accel(&mut self, id: &VehicleId, a: MetersPerSecond2) {
        self.queue_double(id, c::VAR_ACCEL, a.0);
    }
    /// Queues `vehicle.setDecel` (the vehicle's normal maximum deceleration, positive).
    pub fn set_decel(&mut self, id: &VehicleId, d: MetersPerSecond2) {
        self.queue_double(id, c::VAR_DECEL, d.0);
    }
    /// Queues `vehicle.setEmergencyDecel` (positive).
    pub fn set_emergency_decel(&mut self, id: &VehicleId, d: MetersPerSecond2) {
        self.queue_double(id, c::VAR_EMERGENCY_DECEL, d.0);
    }
    /// Queues `vehicle.setMaxSpeed`.
    pub fn set_max_speed(&mut self, id: &VehicleId, v: MetersPerSecond) {
        self.queue_double(id, c::VAR_MAXSPEED, v.0);
    }
    /// Number of commands waiting for the next step or flush.
    pub fn queued_len(&self) -> usize {
        self.queued.len()
    }

    // ---- getters (one round trip each, after any queued commands) -------------------------------

    /// Gets any variable: `cmd` a `CMD_GET_*_VARIABLE`, `var` its variable, `id` the object.
    /// A vehicle that is not known gives [`TraciError::VehicleNotKnown`].
    pub fn get(&mut self, cmd: u8, var: u8, id: &str) -> Result<Value, TraciError> {
        self.get_with(cmd, var, id, |r| Ok(r.value()?))
    }

    /// Gets a variable whose value `parse` reads off the reply (for values with a layout the
    /// generic [`Value`] decoder does not cover, such as collisions).
    pub fn get_with<T>(
        &mut self,
        cmd: u8,
        var: u8,
        id: &str,
        parse: impl FnOnce(&mut Reader<'_>) -> Result<T, TraciError>,
    ) -> Result<T, TraciError> {
        proto::encode_get(&mut self.out, cmd, var, id);
        let queued = std::mem::take(&mut self.queued);
        let range = match self.exchange("getting a variable") {
            Ok(r) => r,
            Err(e) => {
                self.reset_out();
                return Err(e);
            }
        };
        let inbuf = std::mem::take(&mut self.inbuf);
        let mut r = Reader::new(&inbuf[range]);
        let mut errors = Vec::new();
        let res = (|| {
            self.read_queued(&mut r, &queued, &mut errors)?;
            let st = r.status(cmd)?;
            if !st.is_ok() {
                return Err(CommandError { command: cmd, var, object: id.to_string(), message: st.description }.into_error());
            }
            let at = r.pos();
            let (resp, end) = r.command_header()?;
            let expected = cmd.wrapping_add(0x10);
            if resp != expected {
                return Err(ProtoError { offset: at, kind: ProtoErrorKind::WrongCommand { expected, found: resp } }.into());
            }
            let _var = r.u8()?;
            let _id = r.str()?;
            let v = parse(&mut r)?;
            if r.pos() != end {
                return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::LengthMismatch { end: r.pos(), declared: end } }.into());
            }
            if r.remaining() > 0 {
                return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::Trailing(r.remaining()) }.into());
            }
            Ok(v)
        })();
        self.inbuf = inbuf;
        self.deferred_errors.extend(errors);
        self.reset_out();
        res
    }

    fn veh(&mut self, var: u8, id: &VehicleId) -> Result<Value, TraciError> {
        self.get(c::CMD_GET_VEHICLE_VARIABLE, var, id.as_str())
    }
    fn veh_f64(&mut self, var: u8, id: &VehicleId) -> Result<f64, TraciError> {
        let v = self.veh(var, id)?;
        as_f64(v, var, id.as_str())
    }
    fn veh_string(&mut self, var: u8, id: &VehicleId) -> Result<String, TraciError> {
        let v = self.veh(var, id)?;
        as_string(v, var, id.as_str())
    }

    /// Ids of the vehicles in the network.
    pub fn vehicle_ids(&mut self) -> Result<Vec<VehicleId>, TraciError> {
        let v = self.get(c::CMD_GET_VEHICLE_VARIABLE, c::TRACI_ID_LIST, "")?;
        Ok(as_string_list(v, c::TRACI_ID_LIST, "")?.iter().map(VehicleId::new).collect())
    }
    /// Speed of a vehicle.
    pub fn vehicle_speed(&mut self, id: &VehicleId) -> Result<MetersPerSecond, TraciError> {
        self.veh_f64(c::VAR_SPEED, id).map(MetersPerSecond)
    }
    /// Position (front bumper centre) of a vehicle.
    pub fn vehicle_position(&mut self, id: &VehicleId) -> Result<Point2, TraciError> {
        match self.veh(c::VAR_POSITION, id)? {
            Value::Pos2D(x, y) => Ok(Point2::new(x, y)),
            v => Err(unexpected(c::VAR_POSITION, id.as_str(), "2-D position", &v)),
        }
    }
    /// Heading of a vehicle (SUMO's navigational angle in radians, see [`VehicleState::angle`]).
    pub fn vehicle_angle(&mut self, id: &VehicleId) -> Result<Radians, TraciError> {
        self.veh_f64(c::VAR_ANGLE, id).map(|d| Radians(d.to_radians()))
    }
    /// Lane id of a vehicle.
    pub fn vehicle_lane_id(&mut self, id: &VehicleId) -> Result<String, TraciError> {
        self.veh_string(c::VAR_LANE_ID, id)
    }
    /// Position of a vehicle along its lane.
    pub fn vehicle_lane_position(&mut self, id: &VehicleId) -> Result<Meters, TraciError> {
        self.veh_f64(c::VAR_LANEPOSITION, id).map(Meters)
    }
    /// Edge id of a vehicle.
    pub fn vehicle_road_id(&mut self, id: &VehicleId) -> Result<String, TraciError> {
        self.veh_string(c::VAR_ROAD_ID, id)
    }
    /// Acceleration of a vehicle.
    pub fn vehicle_acceleration(&mut self, id: &VehicleId) -> Result<MetersPerSecond2, TraciError> {
        self.veh_f64(c::VAR_ACCELERATION, id).map(MetersPerSecond2)
    }
    /// Length of a vehicle.
    pub fn vehicle_length(&mut self, id: &VehicleId) -> Result<Meters, TraciError> {
        self.veh_f64(c::VAR_LENGTH, id).map(Meters)
    }
    /// Width of a vehicle.
    pub fn vehicle_width(&mut self, id: &VehicleId) -> Result<Meters, TraciError> {
        self.veh_f64(c::VAR_WIDTH, id).map(Meters)
    }
    /// Maximum speed of a vehicle.
    pub fn vehicle_max_speed(&mut self, id: &VehicleId) -> Result<MetersPerSecond, TraciError> {
        self.veh_f64(c::VAR_MAXSPEED, id).map(MetersPerSecond)
    }
    /// Speed mode bit field of a vehicle.
    pub fn vehicle_speed_mode(&mut self, id: &VehicleId) -> Result<i32, TraciError> {
        let v = self.veh(c::VAR_SPEEDSETMODE, id)?;
        as_i32(v, c::VAR_SPEEDSETMODE, id.as_str())
    }
    /// Route id of a vehicle.
    pub fn vehicle_route_id(&mut self, id: &VehicleId) -> Result<String, TraciError> {
        self.veh_string(c::VAR_ROUTE_ID, id)
    }
    /// Edges of a vehicle's route.
    pub fn vehicle_route(&mut self, id: &VehicleId) -> Result<Vec<String>, TraciError> {
        let v = self.veh(c::VAR_EDGES, id)?;
        as_string_list(v, c::VAR_EDGES, id.as_str())
    }
    /// Index of the vehicle's current edge in its route.
    pub fn vehicle_route_index(&mut self, id: &VehicleId) -> Result<i32, TraciError> {
        let v = self.veh(c::VAR_ROUTE_INDEX, id)?;
        as_i32(v, c::VAR_ROUTE_INDEX, id.as_str())
    }

    /// Edges of route `route_id`.
    pub fn route_edges(&mut self, route_id: &str) -> Result<Vec<String>, TraciError> {
        let v = self.get(c::CMD_GET_ROUTE_VARIABLE, c::VAR_EDGES, route_id)?;
        as_string_list(v, c::VAR_EDGES, route_id)
    }
    /// Shape (centre line) of a lane.
    pub fn lane_shape(&mut self, lane_id: &str) -> Result<Vec<Point2>, TraciError> {
        match self.get(c::CMD_GET_LANE_VARIABLE, c::VAR_SHAPE, lane_id)? {
            Value::Polygon(p) => Ok(p.into_iter().map(|(x, y)| Point2::new(x, y)).collect()),
            v => Err(unexpected(c::VAR_SHAPE, lane_id, "polygon", &v)),
        }
    }
    /// Length of a lane.
    pub fn lane_length(&mut self, lane_id: &str) -> Result<Meters, TraciError> {
        let v = self.get(c::CMD_GET_LANE_VARIABLE, c::VAR_LENGTH, lane_id)?;
        as_f64(v, c::VAR_LENGTH, lane_id).map(Meters)
    }
    /// Width of a lane.
    pub fn lane_width(&mut self, lane_id: &str) -> Result<Meters, TraciError> {
        let v = self.get(c::CMD_GET_LANE_VARIABLE, c::VAR_WIDTH, lane_id)?;
        as_f64(v, c::VAR_WIDTH, lane_id).map(Meters)
    }
    /// Outgoing connections of a lane, with the internal lane each goes through.
    pub fn lane_links(&mut self, lane_id: &str) -> Result<Vec<LaneLink>, TraciError> {
        let v = self.get(c::CMD_GET_LANE_VARIABLE, c::LANE_LINKS, lane_id)?;
        parse_links(v, lane_id)
    }

    /// Simulation time.
    pub fn sim_time(&mut self) -> Result<Seconds, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_TIME, "")?;
        as_f64(v, c::VAR_TIME, "").map(Seconds)
    }
    /// Step length.
    pub fn delta_t(&mut self) -> Result<Seconds, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_DELTA_T, "")?;
        as_f64(v, c::VAR_DELTA_T, "").map(Seconds)
    }
    /// Vehicles in the network plus those waiting to be inserted.
    pub fn min_expected(&mut self) -> Result<i32, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_MIN_EXPECTED_VEHICLES, "")?;
        as_i32(v, c::VAR_MIN_EXPECTED_VEHICLES, "")
    }
    /// Ids of the vehicles in collisions during the last step.
    pub fn colliding_vehicle_ids(&mut self) -> Result<Vec<VehicleId>, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_COLLIDING_VEHICLES_IDS, "")?;
        Ok(as_string_list(v, c::VAR_COLLIDING_VEHICLES_IDS, "")?.iter().map(VehicleId::new).collect())
    }
    /// Collisions of the last step.
    pub fn collisions(&mut self) -> Result<Vec<Collision>, TraciError> {
        self.get_with(c::CMD_GET_SIM_VARIABLE, c::VAR_COLLISIONS, "", read_collisions)
    }
}

fn check_ok(rep: &Reply, var: u8, object: &str) -> Result<(), TraciError> {
    if rep.status.is_ok() {
        return Ok(());
    }
    Err(CommandError { command: rep.status.command, var, object: object.to_string(), message: rep.status.description.clone() }
        .into_error())
}

fn unexpected(var: u8, object: &str, expected: &'static str, found: &Value) -> TraciError {
    TraciError::UnexpectedValue { var, object: object.to_string(), expected, found: found.type_name() }
}

fn as_f64(v: Value, var: u8, object: &str) -> Result<f64, TraciError> {
    match v {
        Value::Double(d) => Ok(d),
        v => Err(unexpected(var, object, "double", &v)),
    }
}
fn as_i32(v: Value, var: u8, object: &str) -> Result<i32, TraciError> {
    match v {
        Value::Int(i) => Ok(i),
        v => Err(unexpected(var, object, "int", &v)),
    }
}
fn as_string(v: Value, var: u8, object: &str) -> Result<String, TraciError> {
    match v {
        Value::String(s) => Ok(s),
        v => Err(unexpected(var, object, "string", &v)),
    }
}
fn as_string_list(v: Value, var: u8, object: &str) -> Result<Vec<String>, TraciError> {
    match v {
        Value::StringList(s) => Ok(s),
        v => Err(unexpected(var, object, "string list", &v)),
    }
}

#[inline]
fn typed_f64(r: &mut Reader<'_>) -> Result<f64, TraciError> {
    r.expect_type(c::TYPE_DOUBLE)?;
    Ok(r.f64()?)
}
#[inline]
fn typed_i32(r: &mut Reader<'_>) -> Result<i32, TraciError> {
    r.expect_type(c::TYPE_INTEGER)?;
    Ok(r.i32()?)
}

/// Reads the value of `simulation.getCollisions`. SUMO 1.28 writes a compound whose item count
/// is not the number of items that follow (seen in captured replies: 5 for one collision), then
/// the number of collisions as a typed int, then 9 typed items per collision; like SUMO's own
/// Python client, the count is skipped.
pub fn read_collisions(r: &mut Reader<'_>) -> Result<Vec<Collision>, TraciError> {
    r.expect_type(c::TYPE_COMPOUND)?;
    let _count = r.i32()?;
    let n = typed_i32(r)?;
    if n < 0 || n as usize > r.remaining() / 9 {
        return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::BadLength(n as i64) }.into());
    }
    let s = |r: &mut Reader<'_>| -> Result<String, TraciError> {
        r.expect_type(c::TYPE_STRING)?;
        Ok(r.string()?)
    };
    let mut out = Vec::with_capacity(n as usize);
    for _ in 0..n {
        out.push(Collision {
            collider: VehicleId::new(s(r)?),
            victim: VehicleId::new(s(r)?),
            collider_type: s(r)?,
            victim_type: s(r)?,
            collider_speed: MetersPerSecond(typed_f64(r)?),
            victim_speed: MetersPerSecond(typed_f64(r)?),
            kind: s(r)?,
            lane: s(r)?,
            pos: Meters(typed_f64(r)?),
        });
    }
    Ok(out)
}

/// Interprets the compound of `lane.getLinks`.
pub fn parse_links(v: Value, lane_id: &str) -> Result<Vec<LaneLink>, TraciError> {
    let bad = |found: &Value| unexpected(c::LANE_LINKS, lane_id, "links compound", found);
    let items = match v {
        Value::Compound(items) => items,
        v => return Err(bad(&v)),
    };
    let mut it = items.into_iter();
    let n = match it.next() {
        Some(Value::Int(n)) if n >= 0 => n as usize,
        Some(v) => return Err(bad(&v)),
        None => return Ok(Vec::new()),
    };
    let rest: Vec<Value> = it.collect();
    if rest.len() != n * 8 {
        return Err(bad(&Value::Compound(rest)));
    }
    let s = |v: &Value| match v {
        Value::String(s) => Ok(s.clone()),
        v => Err(bad(v)),
    };
    let b = |v: &Value| match v {
        Value::UByte(x) => Ok(*x != 0),
        Value::Byte(x) => Ok(*x != 0),
        v => Err(bad(v)),
    };
    rest.chunks(8)
        .map(|ch| {
            Ok(LaneLink {
                to_lane: s(&ch[0])?,
                via_lane: s(&ch[1])?,
                has_priority: b(&ch[2])?,
                is_open: b(&ch[3])?,
                has_foe: b(&ch[4])?,
                state: s(&ch[5])?,
                direction: s(&ch[6])?,
                length: Meters(match &ch[7] {
                    Value::Double(x) => *x,
                    v => return Err(bad(v)),
                }),
            })
        })
        .collect()
}
