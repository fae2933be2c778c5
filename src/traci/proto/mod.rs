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
//!
//! Files: this one (errors, values, message framing), `encode` (the client's commands and the
//! server side's replies, for fixtures and tests), `reply` (what a reply holds), `reader` (the
//! decoding cursor).

mod encode;
mod reader;
mod reply;
#[cfg(test)]
mod tests;

pub use encode::*;
pub use reader::*;
pub use reply::*;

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
