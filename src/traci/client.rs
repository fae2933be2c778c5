//! Blocking TCP TraCI client on top of [`super::proto`].
//!
//! A closed-loop step costs one round trip: queued set commands (speed, speed mode, ...), the
//! simulation step and every subscription result travel in one message each way. When vehicles
//! depart and automatic subscription is on ([`Client::set_auto_subscribe`]), one more round trip
//! subscribes them so the [`StepResult`] already holds their state. The getters are in
//! [`super::query`].

use super::constants as c;
use super::decode::{check_ok, StepDecoder};
use super::error::{is_not_known_message, CommandError, TraciError};
use super::proto::{self, Expect, Payload, ProtoError, ProtoErrorKind, Reader, Reply, Value};
use super::types::{StepResult, VehVar, VehicleId, VehicleState};
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

pub use super::decode::{parse_links, read_collisions};

#[derive(Debug, Clone)]
enum Pending {
    /// A queued set command on `object`.
    Set { command: u8, var: u8, object: VehicleId },
    /// A sim-variable subscription.
    SimSubscribe,
}

const SIM_VARS: [u8; 5] = [
    c::VAR_TIME,
    c::VAR_DEPARTED_VEHICLES_IDS,
    c::VAR_ARRIVED_VEHICLES_IDS,
    c::VAR_MIN_EXPECTED_VEHICLES,
    c::VAR_COLLIDING_VEHICLES_IDS,
];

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
    last_time: f64,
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
            last_time: 0.0,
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

    /// The simulation time of the last step, s.
    pub fn time(&self) -> f64 {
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

    /// One round trip: sends the built message, reads SUMO's reply, reads the replies to the
    /// queued commands off it (those SUMO refused are deferred to the next step or flush), lets
    /// `read` decode the rest and checks that nothing is left over. Every request, flush, step
    /// and getter goes through here; the outgoing message is reset whatever happens.
    fn round_trip<T>(
        &mut self,
        context: &'static str,
        read: impl FnOnce(&mut Self, &mut Reader<'_>) -> Result<T, TraciError>,
    ) -> Result<T, TraciError> {
        let queued = std::mem::take(&mut self.queued);
        let res = self.exchange(context).and_then(|range| {
            let inbuf = std::mem::take(&mut self.inbuf);
            let mut r = Reader::new(&inbuf[range]);
            let res = read_queued(&mut r, &queued, &mut self.deferred_errors).and_then(|()| read(self, &mut r)).and_then(|v| {
                if r.remaining() > 0 {
                    return Err(TraciError::Protocol(ProtoError { offset: r.pos(), kind: ProtoErrorKind::Trailing(r.remaining()) }));
                }
                Ok(v)
            });
            self.inbuf = inbuf;
            res
        });
        self.reset_out();
        res
    }

    /// Sends the queued commands plus one `extra` command and returns the extra's reply.
    fn request(&mut self, extra: impl FnOnce(&mut Vec<u8>), expect: Expect, context: &'static str) -> Result<Reply, TraciError> {
        extra(&mut self.out);
        self.round_trip(context, |_, r| Ok(r.reply(expect)?))
    }

    /// Sends `commands` (encoded command bytes, without the message header) as one message after
    /// flushing any queued commands, and returns SUMO's raw reply message (with its header).
    /// For capturing protocol fixtures and debugging; the client's own state is not updated.
    pub fn raw_exchange(&mut self, commands: &[u8]) -> Result<Vec<u8>, TraciError> {
        self.send_queued()?;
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
        self.send_queued()?;
        Ok(std::mem::take(&mut self.deferred_errors))
    }

    /// Sends the queued commands alone (if any); those SUMO refused stay deferred.
    fn send_queued(&mut self) -> Result<(), TraciError> {
        if self.queued.is_empty() {
            return Ok(());
        }
        self.round_trip("sending queued commands", |_, _| Ok(()))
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

    /// Advances the simulation to `target` seconds (0 or anything ≤ now: one step), sending every
    /// queued command first in the same message, and returns the step's results.
    ///
    /// SUMO 1.28 drops the replies of commands sent in the same message as a simulationStep that
    /// spans several steps, so with a non-zero `target` queued commands go in a message of their
    /// own first (one more round trip); `0.0` keeps everything in one message.
    pub fn step(&mut self, target: f64) -> Result<StepResult, TraciError> {
        if !self.sim_subscribed {
            proto::encode_subscribe(&mut self.out, c::CMD_SUBSCRIBE_SIM_VARIABLE, ALWAYS, ALWAYS, "", &SIM_VARS);
            self.queued.push(Pending::SimSubscribe);
            self.send_queued()?;
            self.sim_subscribed = true;
        }
        if target != 0.0 {
            self.send_queued()?;
        }
        proto::encode_simstep(&mut self.out, target);
        let mut res = StepResult { time: self.last_time, ..Default::default() };
        self.round_trip("stepping", |cl, r| cl.decoder.read_step(r, &mut res))?;
        res.command_errors = std::mem::take(&mut self.deferred_errors);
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
        for id in &res.departed {
            proto::encode_subscribe(&mut self.out, c::CMD_SUBSCRIBE_VEHICLE_VARIABLE, ALWAYS, ALWAYS, id.as_str(), &self.auto_vars);
        }
        self.round_trip("subscribing departed vehicles", |cl, r| {
            for i in 0..res.departed.len() {
                let st = r.status(c::CMD_SUBSCRIBE_VEHICLE_VARIABLE)?;
                if st.is_ok() {
                    cl.decoder.read_subscription(r, res)?;
                    continue;
                }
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
            Ok(())
        })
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
    // One method per TraCI variable: the setters repeat in shape by design (each names its
    // variable and unit in the public API).

    fn queue_double(&mut self, id: &VehicleId, var: u8, v: f64) {
        proto::encode_set_double(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, var, id.as_str(), v);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var, object: id.clone() });
    }
    fn queue_int(&mut self, id: &VehicleId, var: u8, v: i32) {
        proto::encode_set_int(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, var, id.as_str(), v);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var, object: id.clone() });
    }
    fn queue_double_pair(&mut self, id: &VehicleId, var: u8, a: f64, b: f64) {
        proto::encode_set_double_pair(&mut self.out, c::CMD_SET_VEHICLE_VARIABLE, var, id.as_str(), a, b);
        self.queued.push(Pending::Set { command: c::CMD_SET_VEHICLE_VARIABLE, var, object: id.clone() });
    }

    /// Queues `vehicle.setSpeed` to `v` m/s (negative: give control back to SUMO's car-following
    /// model).
    pub fn set_speed(&mut self, id: &VehicleId, v: f64) {
        self.queue_double(id, c::VAR_SPEED, v);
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
    /// Queues `vehicle.slowDown`: reach `v` m/s linearly over `duration` s.
    pub fn slow_down(&mut self, id: &VehicleId, v: f64, duration: f64) {
        self.queue_double_pair(id, c::CMD_SLOWDOWN, v, duration);
    }
    /// Queues `vehicle.setAcceleration`: hold acceleration `a` m/s² for `duration` s.
    pub fn set_acceleration(&mut self, id: &VehicleId, a: f64, duration: f64) {
        self.queue_double_pair(id, c::VAR_ACCELERATION, a, duration);
    }
    /// Queues `vehicle.setAccel` (the vehicle's maximum acceleration, m/s²).
    pub fn set_accel(&mut self, id: &VehicleId, a: f64) {
        self.queue_double(id, c::VAR_ACCEL, a);
    }
    /// Queues `vehicle.setDecel` (the vehicle's normal maximum deceleration, m/s², positive).
    pub fn set_decel(&mut self, id: &VehicleId, d: f64) {
        self.queue_double(id, c::VAR_DECEL, d);
    }
    /// Queues `vehicle.setEmergencyDecel` (m/s², positive).
    pub fn set_emergency_decel(&mut self, id: &VehicleId, d: f64) {
        self.queue_double(id, c::VAR_EMERGENCY_DECEL, d);
    }
    /// Queues `vehicle.setMaxSpeed` (m/s).
    pub fn set_max_speed(&mut self, id: &VehicleId, v: f64) {
        self.queue_double(id, c::VAR_MAXSPEED, v);
    }
    /// Number of commands waiting for the next step or flush.
    pub fn queued_len(&self) -> usize {
        self.queued.len()
    }
    // ---- getting a variable (the typed getters are in `super::query`) ---------------------------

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
        self.round_trip("getting a variable", |_, r| {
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
            let v = parse(r)?;
            if r.pos() != end {
                return Err(ProtoError { offset: r.pos(), kind: ProtoErrorKind::LengthMismatch { end: r.pos(), declared: end } }.into());
            }
            Ok(v)
        })
    }

}

/// Reads the replies to the `queued` commands off `r`; those SUMO refused go to `errors`.
fn read_queued(r: &mut Reader<'_>, queued: &[Pending], errors: &mut Vec<CommandError>) -> Result<(), TraciError> {
    for p in queued {
        match p {
            Pending::Set { command, var, object } => {
                let st = r.status(*command)?;
                if !st.is_ok() {
                    errors.push(CommandError { command: *command, var: *var, object: object.to_string(), message: st.description });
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
