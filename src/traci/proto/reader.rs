//! The decoding cursor: typed reads off a byte slice, errors carrying the offset.

use super::*;

/// A cursor over a byte slice with offset-carrying errors.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    pub(super) buf: &'a [u8],
    pub(super) pos: usize,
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
    pub(super) fn err(&self, kind: ProtoErrorKind) -> ProtoError {
        ProtoError { offset: self.pos, kind }
    }
    pub(super) fn err_at(&self, offset: usize, kind: ProtoErrorKind) -> ProtoError {
        ProtoError { offset, kind }
    }
    #[inline]
    pub(super) fn take(&mut self, n: usize) -> Result<&'a [u8], ProtoError> {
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
    pub(super) fn count(&mut self, min_item: usize) -> Result<usize, ProtoError> {
        let at = self.pos;
        let n = self.i32()?;
        if n < 0 || (n as usize).saturating_mul(min_item) > self.remaining() {
            return Err(self.err_at(at, ProtoErrorKind::BadLength(n as i64)));
        }
        Ok(n as usize)
    }
    /// Reads a count, then that many items with `item` (each at least `min_item` bytes).
    pub(super) fn list<T>(&mut self, min_item: usize, item: impl Fn(&mut Self) -> Result<T, ProtoError>) -> Result<Vec<T>, ProtoError> {
        let n = self.count(min_item)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(item(self)?);
        }
        Ok(v)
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
    pub(super) fn value_depth(&mut self, depth: u32) -> Result<Value, ProtoError> {
        let at = self.pos;
        let t = self.u8()?;
        Ok(match t {
            c::TYPE_UBYTE => Value::UByte(self.u8()?),
            c::TYPE_BYTE => Value::Byte(self.u8()? as i8),
            c::TYPE_INTEGER => Value::Int(self.i32()?),
            c::TYPE_DOUBLE => Value::Double(self.f64()?),
            c::TYPE_STRING => Value::String(self.string()?),
            c::TYPE_STRINGLIST => Value::StringList(self.list(4, Self::string)?),
            c::TYPE_DOUBLELIST => Value::DoubleList(self.list(8, Self::f64)?),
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

    pub(super) fn end_command(&mut self, end: usize) -> Result<(), ProtoError> {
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
