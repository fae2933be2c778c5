//! Pure (sans-IO) encoding and decoding of TraCI messages.
//!
//! Wire format (all integers big-endian):
//! - a *message* is a 4-byte total length (including those 4 bytes) followed by commands;
//! - a *command* is a length byte (counting itself and the id byte), an id byte and content; when
//!   the command is longer than 255 bytes the length byte is 0 and is followed by a 4-byte length
//!   (counting the 0 byte, the 4 bytes and the id). SUMO uses the long form for subscription
//!   results, and both forms are accepted everywhere;
//! - a *reply* holds, for each command sent, a status command (`[len][cmd id][result][string]`)
//!   followed, when the command succeeded and has a result, by a response command.
//!
//! Encoders append to a caller's `Vec<u8>`; [`split_message`] returns `Ok(None)` while a message
//! is incomplete; [`decode_reply`] turns a message body into typed [`Reply`]s, and malformed bytes
//! give a [`ProtoError`] with the byte offset where decoding failed. Nothing here does I/O.

use super::constants as c;

/// Why bytes could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtoErrorKind {
    /// The bytes end before the value or command is complete.
    #[error("truncated: needed {needed} more byte(s)")]
    Truncated {
        /// Bytes still needed.
        needed: usize,
    },
    /// A length field is negative, too small or overruns its container.
    #[error("bad length {0}")]
    BadLength(i64),
    /// An unknown data type byte.
    #[error("unknown data type 0x{0:02x}")]
    UnknownType(u8),
    /// A value has a different type than required.
    #[error("expected type 0x{expected:02x}, found 0x{found:02x}")]
    WrongType {
        /// The type required here.
        expected: u8,
        /// The type found.
        found: u8,
    },
    /// A reply belongs to another command than the one sent.
    #[error("expected reply to command 0x{expected:02x}, found 0x{found:02x}")]
    WrongCommand {
        /// The command (or response) id required here.
        expected: u8,
        /// The id found.
        found: u8,
    },
    /// A string is not valid UTF-8.
    #[error("string is not UTF-8")]
    BadUtf8,
    /// A command's content does not fill its declared length.
    #[error("command content ends at {end} but its length says {declared}")]
    LengthMismatch {
        /// Where the content really ended.
        end: usize,
        /// Where the length field says it ends.
        declared: usize,
    },
    /// Bytes are left after the last expected reply.
    #[error("{0} unexpected trailing byte(s)")]
    Trailing(usize),
    /// A value is out of the range the protocol allows.
    #[error("{0}")]
    Invalid(&'static str),
}

/// A decoding error: what went wrong and at which byte offset of the decoded buffer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("TraCI protocol error at byte {offset}: {kind}")]
pub struct ProtoError {
    /// Offset in the buffer given to the decoder.
    pub offset: usize,
    /// What went wrong.
    pub kind: ProtoErrorKind,
}

/// A typed TraCI value (the data types of the protocol).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Unsigned byte.
    UByte(u8),
    /// Signed byte.
    Byte(i8),
    /// 32-bit integer.
    Int(i32),
    /// 64-bit float.
    Double(f64),
    /// UTF-8 string.
    String(String),
    /// List of strings.
    StringList(Vec<String>),
    /// List of doubles.
    DoubleList(Vec<f64>),
    /// Compound of typed items.
    Compound(Vec<Value>),
    /// 2-D position in metres.
    Pos2D(f64, f64),
    /// 3-D position in metres.
    Pos3D(f64, f64, f64),
    /// Longitude and latitude.
    LonLat(f64, f64),
    /// Longitude, latitude, altitude.
    LonLatAlt(f64, f64, f64),
    /// Road-map position: edge id, offset along it, lane index.
    RoadMap(String, f64, u8),
    /// Polygon / shape: list of (x, y).
    Polygon(Vec<(f64, f64)>),
    /// RGBA colour.
    Color([u8; 4]),
}

impl Value {
    /// The type byte of this value.
    pub fn type_id(&self) -> u8 {
        match self {
            Value::UByte(_) => c::TYPE_UBYTE,
            Value::Byte(_) => c::TYPE_BYTE,
            Value::Int(_) => c::TYPE_INTEGER,
            Value::Double(_) => c::TYPE_DOUBLE,
            Value::String(_) => c::TYPE_STRING,
            Value::StringList(_) => c::TYPE_STRINGLIST,
            Value::DoubleList(_) => c::TYPE_DOUBLELIST,
            Value::Compound(_) => c::TYPE_COMPOUND,
            Value::Pos2D(..) => c::POSITION_2D,
            Value::Pos3D(..) => c::POSITION_3D,
            Value::LonLat(..) => c::POSITION_LON_LAT,
            Value::LonLatAlt(..) => c::POSITION_LON_LAT_ALT,
            Value::RoadMap(..) => c::POSITION_ROADMAP,
            Value::Polygon(_) => c::TYPE_POLYGON,
            Value::Color(_) => c::TYPE_COLOR,
        }
    }

    /// A short name of the value's type, for messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::UByte(_) => "ubyte",
            Value::Byte(_) => "byte",
            Value::Int(_) => "int",
            Value::Double(_) => "double",
            Value::String(_) => "string",
            Value::StringList(_) => "string list",
            Value::DoubleList(_) => "double list",
            Value::Compound(_) => "compound",
            Value::Pos2D(..) => "2-D position",
            Value::Pos3D(..) => "3-D position",
            Value::LonLat(..) => "lon/lat",
            Value::LonLatAlt(..) => "lon/lat/alt",
            Value::RoadMap(..) => "road-map position",
            Value::Polygon(_) => "polygon",
            Value::Color(_) => "colour",
        }
    }

    /// Appends the typed value (type byte and content).
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.push(self.type_id());
        match self {
            Value::UByte(v) => out.push(*v),
            Value::Byte(v) => out.push(*v as u8),
            Value::Int(v) => put_i32(out, *v),
            Value::Double(v) => put_f64(out, *v),
            Value::String(s) => put_str(out, s),
            Value::StringList(l) => {
                put_len(out, l.len());
                for s in l {
                    put_str(out, s);
                }
            }
            Value::DoubleList(l) => {
                put_len(out, l.len());
                for v in l {
                    put_f64(out, *v);
                }
            }
            Value::Compound(items) => {
                put_len(out, items.len());
                for v in items {
                    v.encode(out);
                }
            }
            Value::Pos2D(x, y) | Value::LonLat(x, y) => {
                put_f64(out, *x);
                put_f64(out, *y);
            }
            Value::Pos3D(x, y, z) | Value::LonLatAlt(x, y, z) => {
                put_f64(out, *x);
                put_f64(out, *y);
                put_f64(out, *z);
            }
            Value::RoadMap(road, pos, lane) => {
                put_str(out, road);
                put_f64(out, *pos);
                out.push(*lane);
            }
            Value::Polygon(pts) => {
                if pts.len() <= 255 && !pts.is_empty() {
                    out.push(pts.len() as u8);
                } else {
                    out.push(0);
                    put_len(out, pts.len());
                }
                for (x, y) in pts {
                    put_f64(out, *x);
                    put_f64(out, *y);
                }
            }
            Value::Color(rgba) => out.extend_from_slice(rgba),
        }
    }
}

// ---- low-level writers ------------------------------------------------------------------------

#[inline]
fn put_i32(out: &mut Vec<u8>, v: i32) {
    out.extend_from_slice(&v.to_be_bytes());
}
#[inline]
fn put_len(out: &mut Vec<u8>, n: usize) {
    put_i32(out, i32::try_from(n).unwrap_or(i32::MAX));
}
#[inline]
fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_be_bytes());
}
#[inline]
fn put_str(out: &mut Vec<u8>, s: &str) {
    put_len(out, s.len());
    out.extend_from_slice(s.as_bytes());
}

/// Starts a message: reserves the 4-byte length header and returns its position.
#[inline]
pub fn start_message(out: &mut Vec<u8>) -> usize {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    start
}

/// Finishes a message begun at `start`: writes the total length into the header.
#[inline]
pub fn finish_message(out: &mut [u8], start: usize) {
    let len = (out.len() - start) as u32;
    out[start..start + 4].copy_from_slice(&len.to_be_bytes());
}

/// Starts a command with id `id`: writes a placeholder length and the id; returns the position.
#[inline]
fn start_cmd(out: &mut Vec<u8>, id: u8) -> usize {
    let start = out.len();
    out.push(0);
    out.push(id);
    start
}

/// Finishes a command begun at `start`, choosing the short or long length form.
#[inline]
fn finish_cmd(out: &mut Vec<u8>, start: usize) {
    let len = out.len() - start;
    if len <= 255 {
        out[start] = len as u8;
    } else {
        // long form: 0, then a 4-byte length counting the 0 byte, itself and the rest.
        let total = (len + 4) as u32;
        out.splice(start + 1..start + 1, total.to_be_bytes());
    }
}

// ---- commands -----------------------------------------------------------------------------

/// A command a client sends (the subset ceim uses, in a general form).
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Ask for the API version.
    GetVersion,
    /// Set this client's execution order (multi-client runs).
    SetOrder(i32),
    /// Simulate up to `target` seconds (0: one step).
    SimStep(f64),
    /// Close the connection.
    Close,
    /// Get a variable: domain command id (e.g. 0xa4), variable, object id, optional parameter.
    Get {
        /// Domain get command (`CMD_GET_*_VARIABLE`).
        cmd: u8,
        /// Variable id.
        var: u8,
        /// Object id (empty for the simulation domain).
        id: String,
        /// Optional typed parameter.
        param: Option<Value>,
    },
    /// Set a variable: domain command id (e.g. 0xc4), variable, object id, typed value.
    Set {
        /// Domain set command (`CMD_SET_*_VARIABLE`).
        cmd: u8,
        /// Variable id.
        var: u8,
        /// Object id.
        id: String,
        /// Typed value.
        value: Value,
    },
    /// Subscribe variables of an object for the time interval `[begin, end]` (seconds).
    Subscribe {
        /// Domain subscribe command (`CMD_SUBSCRIBE_*_VARIABLE`).
        cmd: u8,
        /// Begin time (s).
        begin: f64,
        /// End time (s).
        end: f64,
        /// Object id.
        id: String,
        /// Variable ids (an empty list cancels the subscription).
        vars: Vec<u8>,
    },
}

impl Command {
    /// Appends the command (with its length prefix) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Command::GetVersion => encode_simple(out, c::CMD_GETVERSION),
            Command::SetOrder(o) => encode_set_order(out, *o),
            Command::SimStep(t) => encode_simstep(out, *t),
            Command::Close => encode_simple(out, c::CMD_CLOSE),
            Command::Get { cmd, var, id, param } => {
                let s = start_cmd(out, *cmd);
                out.push(*var);
                put_str(out, id);
                if let Some(p) = param {
                    p.encode(out);
                }
                finish_cmd(out, s);
            }
            Command::Set { cmd, var, id, value } => {
                let s = start_cmd(out, *cmd);
                out.push(*var);
                put_str(out, id);
                value.encode(out);
                finish_cmd(out, s);
            }
            Command::Subscribe { cmd, begin, end, id, vars } => {
                encode_subscribe(out, *cmd, *begin, *end, id, vars)
            }
        }
    }

    /// The id byte of the command.
    pub fn id(&self) -> u8 {
        match self {
            Command::GetVersion => c::CMD_GETVERSION,
            Command::SetOrder(_) => c::CMD_SETORDER,
            Command::SimStep(_) => c::CMD_SIMSTEP,
            Command::Close => c::CMD_CLOSE,
            Command::Get { cmd, .. } | Command::Set { cmd, .. } | Command::Subscribe { cmd, .. } => *cmd,
        }
    }

    /// What the reply to this command carries after its status.
    pub fn expect(&self) -> Expect {
        match self {
            Command::GetVersion => Expect::Version,
            Command::SimStep(_) => Expect::Step,
            Command::Get { cmd, .. } => Expect::Get(cmd.wrapping_add(0x10)),
            Command::Subscribe { cmd, vars, .. } if !vars.is_empty() => Expect::Subscribe(cmd.wrapping_add(0x10)),
            _ => Expect::StatusOnly(self.id()),
        }
    }
}

/// Appends a command without content (getVersion, close).
#[inline]
pub fn encode_simple(out: &mut Vec<u8>, id: u8) {
    out.push(2);
    out.push(id);
}

/// Appends setOrder.
#[inline]
pub fn encode_set_order(out: &mut Vec<u8>, order: i32) {
    out.push(6);
    out.push(c::CMD_SETORDER);
    put_i32(out, order);
}

/// Appends simulationStep to `target` seconds (0 = one step).
#[inline]
pub fn encode_simstep(out: &mut Vec<u8>, target: f64) {
    out.push(10);
    out.push(c::CMD_SIMSTEP);
    put_f64(out, target);
}

/// Appends a get-variable command without parameter.
#[inline]
pub fn encode_get(out: &mut Vec<u8>, cmd: u8, var: u8, id: &str) {
    let s = start_cmd(out, cmd);
    out.push(var);
    put_str(out, id);
    finish_cmd(out, s);
}

/// Appends a set-variable command with a double value.
#[inline]
pub fn encode_set_double(out: &mut Vec<u8>, cmd: u8, var: u8, id: &str, v: f64) {
    let s = start_cmd(out, cmd);
    out.push(var);
    put_str(out, id);
    out.push(c::TYPE_DOUBLE);
    put_f64(out, v);
    finish_cmd(out, s);
}

/// Appends a set-variable command with an int value.
#[inline]
pub fn encode_set_int(out: &mut Vec<u8>, cmd: u8, var: u8, id: &str, v: i32) {
    let s = start_cmd(out, cmd);
    out.push(var);
    put_str(out, id);
    out.push(c::TYPE_INTEGER);
    put_i32(out, v);
    finish_cmd(out, s);
}

/// Appends a set-variable command with a compound of two doubles (slowDown, setAcceleration).
#[inline]
pub fn encode_set_double_pair(out: &mut Vec<u8>, cmd: u8, var: u8, id: &str, a: f64, b: f64) {
    let s = start_cmd(out, cmd);
    out.push(var);
    put_str(out, id);
    out.push(c::TYPE_COMPOUND);
    put_i32(out, 2);
    out.push(c::TYPE_DOUBLE);
    put_f64(out, a);
    out.push(c::TYPE_DOUBLE);
    put_f64(out, b);
    finish_cmd(out, s);
}

/// Appends a variable subscription.
pub fn encode_subscribe(out: &mut Vec<u8>, cmd: u8, begin: f64, end: f64, id: &str, vars: &[u8]) {
    let s = start_cmd(out, cmd);
    put_f64(out, begin);
    put_f64(out, end);
    put_str(out, id);
    out.push(vars.len().min(255) as u8);
    out.extend_from_slice(&vars[..vars.len().min(255)]);
    finish_cmd(out, s);
}

// ---- replies ------------------------------------------------------------------------------

/// What follows the status of a command in the reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Only a status for command `id`.
    StatusOnly(u8),
    /// getVersion: status then the version response.
    Version,
    /// simulationStep: status, a count, then that many subscription results.
    Step,
    /// A get: status then a response command with this response id (`0xb*`).
    Get(u8),
    /// A subscription: status then one subscription result with this response id (`0xe*`).
    Subscribe(u8),
}

impl Expect {
    /// The command id whose status is expected.
    pub fn command_id(self) -> u8 {
        match self {
            Expect::StatusOnly(id) => id,
            Expect::Version => c::CMD_GETVERSION,
            Expect::Step => c::CMD_SIMSTEP,
            Expect::Get(r) | Expect::Subscribe(r) => r.wrapping_sub(0x10),
        }
    }
}

/// A status reply: command id, result code and description.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// The command this status answers.
    pub command: u8,
    /// [`c::RTYPE_OK`], [`c::RTYPE_NOTIMPLEMENTED`] or [`c::RTYPE_ERR`].
    pub result: u8,
    /// SUMO's message (empty on success).
    pub description: String,
}

impl Status {
    /// Whether the command succeeded.
    pub fn is_ok(&self) -> bool {
        self.result == c::RTYPE_OK
    }
}

/// One variable in a subscription result.
#[derive(Debug, Clone, PartialEq)]
pub struct SubVar {
    /// Variable id.
    pub var: u8,
    /// `Ok(value)`, or `Err(message)` when SUMO could not compute the variable.
    pub value: Result<Value, String>,
}

/// A variable subscription result of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct SubscriptionResult {
    /// Response id (`0xe*`, e.g. 0xe4 for vehicles).
    pub response: u8,
    /// Object id.
    pub id: String,
    /// The subscribed variables.
    pub vars: Vec<SubVar>,
}

/// The payload that follows a successful status.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// Nothing (set commands, setOrder, close, or a failed command).
    None,
    /// getVersion.
    Version {
        /// API version (22 for SUMO 1.28).
        api: i32,
        /// SUMO's identifier string, e.g. "SUMO 1.28.0".
        identifier: String,
    },
    /// A get-variable response.
    Get {
        /// Response id (`0xb*`).
        response: u8,
        /// Variable id.
        var: u8,
        /// Object id.
        id: String,
        /// The value.
        value: Value,
    },
    /// Subscription results (one for a subscribe command, all of them for a step).
    Subscriptions(Vec<SubscriptionResult>),
}

/// The reply to one command: its status and, on success, its payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The status.
    pub status: Status,
    /// The payload ([`Payload::None`] when the status is an error).
    pub payload: Payload,
}

/// A cursor over a byte slice with offset-carrying errors.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }
    /// Current offset.
    pub fn pos(&self) -> usize {
        self.pos
    }
    /// Bytes left.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
    fn err(&self, kind: ProtoErrorKind) -> ProtoError {
        ProtoError { offset: self.pos, kind }
    }
    fn err_at(&self, offset: usize, kind: ProtoErrorKind) -> ProtoError {
        ProtoError { offset, kind }
    }
    #[inline]
    fn take(&mut self, n: usize) -> Result<&'a [u8], ProtoError> {
        if self.remaining() < n {
            return Err(self.err(ProtoErrorKind::Truncated { needed: n - self.remaining() }));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    /// Reads an unsigned byte.
    #[inline]
    pub fn u8(&mut self) -> Result<u8, ProtoError> {
        Ok(self.take(1)?[0])
    }
    /// Reads a big-endian i32.
    #[inline]
    pub fn i32(&mut self) -> Result<i32, ProtoError> {
        let b = self.take(4)?;
        Ok(i32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// Reads a big-endian f64.
    #[inline]
    pub fn f64(&mut self) -> Result<f64, ProtoError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_be_bytes(a))
    }
    /// Reads a count (non-negative i32) whose items take at least `min_item` bytes each.
    fn count(&mut self, min_item: usize) -> Result<usize, ProtoError> {
        let at = self.pos;
        let n = self.i32()?;
        if n < 0 || (n as usize).saturating_mul(min_item) > self.remaining() {
            return Err(self.err_at(at, ProtoErrorKind::BadLength(n as i64)));
        }
        Ok(n as usize)
    }
    /// Reads a string as a borrowed `&str`.
    #[inline]
    pub fn str(&mut self) -> Result<&'a str, ProtoError> {
        let at = self.pos;
        let n = self.i32()?;
        if n < 0 {
            return Err(self.err_at(at, ProtoErrorKind::BadLength(n as i64)));
        }
        let b = self.take(n as usize)?;
        std::str::from_utf8(b).map_err(|_| self.err_at(at + 4, ProtoErrorKind::BadUtf8))
    }
    /// Reads a string.
    pub fn string(&mut self) -> Result<String, ProtoError> {
        self.str().map(str::to_owned)
    }
    /// Reads a type byte and checks it.
    #[inline]
    pub fn expect_type(&mut self, t: u8) -> Result<(), ProtoError> {
        let at = self.pos;
        let found = self.u8()?;
        if found != t {
            return Err(self.err_at(at, ProtoErrorKind::WrongType { expected: t, found }));
        }
        Ok(())
    }
    /// Reads a typed value (type byte and content).
    pub fn value(&mut self) -> Result<Value, ProtoError> {
        self.value_depth(0)
    }
    fn value_depth(&mut self, depth: u32) -> Result<Value, ProtoError> {
        let at = self.pos;
        let t = self.u8()?;
        Ok(match t {
            c::TYPE_UBYTE => Value::UByte(self.u8()?),
            c::TYPE_BYTE => Value::Byte(self.u8()? as i8),
            c::TYPE_INTEGER => Value::Int(self.i32()?),
            c::TYPE_DOUBLE => Value::Double(self.f64()?),
            c::TYPE_STRING => Value::String(self.string()?),
            c::TYPE_STRINGLIST => {
                let n = self.count(4)?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.string()?);
                }
                Value::StringList(v)
            }
            c::TYPE_DOUBLELIST => {
                let n = self.count(8)?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.f64()?);
                }
                Value::DoubleList(v)
            }
            c::TYPE_COMPOUND => {
                if depth > 16 {
                    return Err(self.err_at(at, ProtoErrorKind::Invalid("compound nested too deeply")));
                }
                let n = self.count(1)?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.value_depth(depth + 1)?);
                }
                Value::Compound(v)
            }
            c::POSITION_2D => Value::Pos2D(self.f64()?, self.f64()?),
            c::POSITION_3D => Value::Pos3D(self.f64()?, self.f64()?, self.f64()?),
            c::POSITION_LON_LAT => Value::LonLat(self.f64()?, self.f64()?),
            c::POSITION_LON_LAT_ALT => Value::LonLatAlt(self.f64()?, self.f64()?, self.f64()?),
            c::POSITION_ROADMAP => Value::RoadMap(self.string()?, self.f64()?, self.u8()?),
            c::TYPE_POLYGON => {
                let n = match self.u8()? {
                    0 => self.count(16)?,
                    n => n as usize,
                };
                let mut v = Vec::with_capacity(n.min(self.remaining() / 16));
                for _ in 0..n {
                    v.push((self.f64()?, self.f64()?));
                }
                Value::Polygon(v)
            }
            c::TYPE_COLOR => {
                let b = self.take(4)?;
                Value::Color([b[0], b[1], b[2], b[3]])
            }
            other => return Err(self.err_at(at, ProtoErrorKind::UnknownType(other))),
        })
    }

    /// Reads a command header; returns (id, end offset of the command).
    pub fn command_header(&mut self) -> Result<(u8, usize), ProtoError> {
        let start = self.pos;
        let short = self.u8()?;
        let (len, header) = if short == 0 {
            let l = self.i32()?;
            if l < 6 {
                return Err(self.err_at(start, ProtoErrorKind::BadLength(l as i64)));
            }
            (l as usize, 5usize)
        } else {
            if short < 2 {
                return Err(self.err_at(start, ProtoErrorKind::BadLength(short as i64)));
            }
            (short as usize, 1usize)
        };
        let end = start + len;
        if end > self.buf.len() {
            return Err(self.err_at(start, ProtoErrorKind::Truncated { needed: end - self.buf.len() }));
        }
        debug_assert!(header <= len);
        let id = self.u8()?;
        Ok((id, end))
    }

    fn end_command(&mut self, end: usize) -> Result<(), ProtoError> {
        if self.pos != end {
            return Err(self.err(ProtoErrorKind::LengthMismatch { end: self.pos, declared: end }));
        }
        Ok(())
    }

    /// Reads a status command answering `expected`.
    pub fn status(&mut self, expected: u8) -> Result<Status, ProtoError> {
        let at = self.pos;
        let (id, end) = self.command_header()?;
        if id != expected {
            return Err(self.err_at(at, ProtoErrorKind::WrongCommand { expected, found: id }));
        }
        let result = self.u8()?;
        let description = self.string()?;
        self.end_command(end)?;
        Ok(Status { command: id, result, description })
    }

    /// Reads one variable subscription result (a response command `0xe*`).
    pub fn subscription_result(&mut self) -> Result<SubscriptionResult, ProtoError> {
        let at = self.pos;
        let (response, end) = self.command_header()?;
        if !(0xe0..=0xef).contains(&response) && !(0x64..=0x6b).contains(&response) {
            return Err(self.err_at(at, ProtoErrorKind::Invalid("not a variable subscription response")));
        }
        let id = self.string()?;
        let n = self.u8()? as usize;
        let mut vars = Vec::with_capacity(n);
        for _ in 0..n {
            let var = self.u8()?;
            let st = self.u8()?;
            let value = if st == c::RTYPE_OK {
                Ok(self.value()?)
            } else {
                let vat = self.pos;
                match self.value()? {
                    Value::String(s) => Err(s),
                    other => {
                        return Err(self.err_at(
                            vat,
                            ProtoErrorKind::WrongType { expected: c::TYPE_STRING, found: other.type_id() },
                        ))
                    }
                }
            };
            vars.push(SubVar { var, value });
        }
        self.end_command(end)?;
        Ok(SubscriptionResult { response, id, vars })
    }

    /// Reads the reply (status and payload) to one command.
    pub fn reply(&mut self, expect: Expect) -> Result<Reply, ProtoError> {
        let status = self.status(expect.command_id())?;
        if !status.is_ok() {
            return Ok(Reply { status, payload: Payload::None });
        }
        let payload = match expect {
            Expect::StatusOnly(_) => Payload::None,
            Expect::Version => {
                let at = self.pos;
                let (id, end) = self.command_header()?;
                if id != c::CMD_GETVERSION {
                    return Err(self.err_at(at, ProtoErrorKind::WrongCommand { expected: c::CMD_GETVERSION, found: id }));
                }
                let api = self.i32()?;
                let identifier = self.string()?;
                self.end_command(end)?;
                Payload::Version { api, identifier }
            }
            Expect::Step => {
                let n = self.count(6)?;
                let mut subs = Vec::with_capacity(n);
                for _ in 0..n {
                    subs.push(self.subscription_result()?);
                }
                Payload::Subscriptions(subs)
            }
            Expect::Get(resp) => {
                let at = self.pos;
                let (id, end) = self.command_header()?;
                if id != resp {
                    return Err(self.err_at(at, ProtoErrorKind::WrongCommand { expected: resp, found: id }));
                }
                let var = self.u8()?;
                let oid = self.string()?;
                let value = self.value()?;
                self.end_command(end)?;
                Payload::Get { response: id, var, id: oid, value }
            }
            Expect::Subscribe(resp) => {
                let at = self.pos;
                let sub = self.subscription_result()?;
                if sub.response != resp {
                    return Err(self.err_at(at, ProtoErrorKind::WrongCommand { expected: resp, found: sub.response }));
                }
                Payload::Subscriptions(vec![sub])
            }
        };
        Ok(Reply { status, payload })
    }
}

/// The largest message accepted (256 MiB); a larger length header is treated as corruption.
pub const MAX_MESSAGE_LEN: usize = 1 << 28;

/// Splits one framed message off the front of `buf`.
///
/// Returns `Ok(None)` when `buf` does not yet hold a whole message, `Ok(Some((body, consumed)))`
/// with the body (without the 4-byte header) and the number of bytes the message took, or an
/// error when the length header is impossible (less than 4 or above [`MAX_MESSAGE_LEN`]).
pub fn split_message(buf: &[u8]) -> Result<Option<(&[u8], usize)>, ProtoError> {
    if buf.len() < 4 {
        return Ok(None);
    }
    let len = u32::from_be_bytes([buf[0], buf[1], buf[2], buf[3]]) as usize;
    if !(4..=MAX_MESSAGE_LEN).contains(&len) {
        return Err(ProtoError { offset: 0, kind: ProtoErrorKind::BadLength(len as i64) });
    }
    if buf.len() < len {
        return Ok(None);
    }
    Ok(Some((&buf[4..len], len)))
}

/// Decodes a whole reply body (the message without its length header) given what each command
/// sent expects; every byte must be used.
pub fn decode_reply(body: &[u8], expected: &[Expect]) -> Result<Vec<Reply>, ProtoError> {
    let mut r = Reader::new(body);
    let mut out = Vec::with_capacity(expected.len());
    for &e in expected {
        out.push(r.reply(e)?);
    }
    if r.remaining() > 0 {
        return Err(r.err(ProtoErrorKind::Trailing(r.remaining())));
    }
    Ok(out)
}

/// Decodes the commands of a client message body (for tests, fuzzing and tracing).
pub fn decode_commands(body: &[u8]) -> Result<Vec<Command>, ProtoError> {
    let mut r = Reader::new(body);
    let mut out = Vec::new();
    while r.remaining() > 0 {
        let at = r.pos;
        let (id, end) = r.command_header()?;
        let cmd = match id {
            c::CMD_GETVERSION => Command::GetVersion,
            c::CMD_CLOSE => Command::Close,
            c::CMD_SETORDER => Command::SetOrder(r.i32()?),
            c::CMD_SIMSTEP => Command::SimStep(r.f64()?),
            0xa0..=0xaf => {
                let var = r.u8()?;
                let oid = r.string()?;
                let param = if r.pos < end { Some(r.value()?) } else { None };
                Command::Get { cmd: id, var, id: oid, param }
            }
            0xc0..=0xcf => {
                let var = r.u8()?;
                let oid = r.string()?;
                let value = r.value()?;
                Command::Set { cmd: id, var, id: oid, value }
            }
            0xd0..=0xdf => {
                let begin = r.f64()?;
                let endt = r.f64()?;
                let oid = r.string()?;
                let n = r.u8()? as usize;
                let vars = r.take(n)?.to_vec();
                Command::Subscribe { cmd: id, begin, end: endt, id: oid, vars }
            }
            _ => return Err(r.err_at(at, ProtoErrorKind::Invalid("unsupported command id"))),
        };
        r.end_command(end)?;
        out.push(cmd);
    }
    Ok(out)
}

// ---- server-side encoders (for tests, fixtures and fuzzing) -------------------------------------

/// Appends a status command.
pub fn encode_status(out: &mut Vec<u8>, st: &Status) {
    let s = start_cmd(out, st.command);
    out.push(st.result);
    put_str(out, &st.description);
    finish_cmd(out, s);
}

/// Appends a subscription result, in the long command form as SUMO always writes them.
pub fn encode_subscription_result(out: &mut Vec<u8>, sub: &SubscriptionResult) {
    let s = out.len();
    out.extend_from_slice(&[0, 0, 0, 0, 0, sub.response]);
    put_str(out, &sub.id);
    out.push(sub.vars.len().min(255) as u8);
    for v in sub.vars.iter().take(255) {
        out.push(v.var);
        match &v.value {
            Ok(val) => {
                out.push(c::RTYPE_OK);
                val.encode(out);
            }
            Err(msg) => {
                out.push(c::RTYPE_ERR);
                Value::String(msg.clone()).encode(out);
            }
        }
    }
    let total = (out.len() - s) as u32;
    out[s + 1..s + 5].copy_from_slice(&total.to_be_bytes());
}

/// Appends a reply (status and payload) as SUMO would send it.
pub fn encode_reply(out: &mut Vec<u8>, reply: &Reply) {
    encode_status(out, &reply.status);
    match &reply.payload {
        Payload::None => {}
        Payload::Version { api, identifier } => {
            let s = start_cmd(out, c::CMD_GETVERSION);
            put_i32(out, *api);
            put_str(out, identifier);
            finish_cmd(out, s);
        }
        Payload::Get { response, var, id, value } => {
            let s = start_cmd(out, *response);
            out.push(*var);
            put_str(out, id);
            value.encode(out);
            finish_cmd(out, s);
        }
        Payload::Subscriptions(subs) => {
            if reply.status.command == c::CMD_SIMSTEP {
                put_len(out, subs.len());
            }
            for sub in subs {
                encode_subscription_result(out, sub);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_and_long_command_forms() {
        let mut out = Vec::new();
        encode_get(&mut out, c::CMD_GET_VEHICLE_VARIABLE, c::VAR_SPEED, "v0");
        assert_eq!(out, [9, 0xa4, 0x40, 0, 0, 0, 2, b'v', b'0']);
        let long_id = "x".repeat(300);
        let mut out = Vec::new();
        encode_get(&mut out, c::CMD_GET_VEHICLE_VARIABLE, c::VAR_SPEED, &long_id);
        assert_eq!(out[0], 0);
        assert_eq!(u32::from_be_bytes([out[1], out[2], out[3], out[4]]) as usize, out.len());
        let cmds = decode_commands(&out).unwrap();
        assert_eq!(
            cmds,
            vec![Command::Get { cmd: 0xa4, var: 0x40, id: long_id, param: None }]
        );
    }

    #[test]
    fn incomplete_message_is_none() {
        let mut msg = Vec::new();
        let s = start_message(&mut msg);
        encode_simstep(&mut msg, 1.0);
        finish_message(&mut msg, s);
        for cut in 0..msg.len() {
            assert_eq!(split_message(&msg[..cut]).unwrap(), None);
        }
        let (body, used) = split_message(&msg).unwrap().unwrap();
        assert_eq!(used, msg.len());
        assert_eq!(decode_commands(body).unwrap(), vec![Command::SimStep(1.0)]);
    }

    #[test]
    fn impossible_message_lengths_are_errors() {
        assert!(split_message(&[0, 0, 0, 3]).is_err());
        assert!(split_message(&[0xff, 0xff, 0xff, 0xff]).is_err());
        assert_eq!(split_message(&[0, 0, 0, 4]).unwrap(), Some((&[][..], 4)));
    }

    #[test]
    fn wrong_command_reports_offset() {
        let mut body = Vec::new();
        encode_status(&mut body, &Status { command: 0x02, result: 0, description: String::new() });
        let e = decode_reply(&body, &[Expect::StatusOnly(0xc4)]).unwrap_err();
        assert_eq!(e.offset, 0);
        assert!(matches!(e.kind, ProtoErrorKind::WrongCommand { expected: 0xc4, found: 0x02 }));
    }
}
