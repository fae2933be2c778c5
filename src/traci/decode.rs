//! Decoding SUMO's replies into the client's types (pure, no I/O): the step decoder with its
//! intern tables, and the readers of typed values, collisions and lane links.

use super::constants as c;
use super::error::{CommandError, TraciError};
use super::proto::{ProtoError, ProtoErrorKind, Reader, Reply, Value};
use super::types::{Collision, LaneLink, Position, StepResult, VehicleId, VehicleState};
use std::collections::HashMap;
use std::sync::Arc;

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
                        c::VAR_TIME => res.time = typed_f64(r)?,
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
                            v.position = Some(Position { x: r.f64()?, y: r.f64()? });
                        }
                        c::VAR_SPEED => v.speed = Some(typed_f64(r)?),
                        c::VAR_ANGLE => v.angle = Some(typed_f64(r)?.to_radians()),
                        c::VAR_LANE_ID => v.lane_id = Some(self.typed_interned(r)?),
                        c::VAR_LANEPOSITION => v.lane_position = Some(typed_f64(r)?),
                        c::VAR_ROAD_ID => v.road_id = Some(self.typed_interned(r)?),
                        c::VAR_ACCELERATION => v.acceleration = Some(typed_f64(r)?),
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

pub(super) fn check_ok(rep: &Reply, var: u8, object: &str) -> Result<(), TraciError> {
    if rep.status.is_ok() {
        return Ok(());
    }
    Err(CommandError { command: rep.status.command, var, object: object.to_string(), message: rep.status.description.clone() }
        .into_error())
}

pub(super) fn unexpected(var: u8, object: &str, expected: &'static str, found: &Value) -> TraciError {
    TraciError::UnexpectedValue { var, object: object.to_string(), expected, found: found.type_name() }
}

pub(super) fn as_f64(v: Value, var: u8, object: &str) -> Result<f64, TraciError> {
    match v {
        Value::Double(d) => Ok(d),
        v => Err(unexpected(var, object, "double", &v)),
    }
}
pub(super) fn as_i32(v: Value, var: u8, object: &str) -> Result<i32, TraciError> {
    match v {
        Value::Int(i) => Ok(i),
        v => Err(unexpected(var, object, "int", &v)),
    }
}
pub(super) fn as_string(v: Value, var: u8, object: &str) -> Result<String, TraciError> {
    match v {
        Value::String(s) => Ok(s),
        v => Err(unexpected(var, object, "string", &v)),
    }
}
pub(super) fn as_string_list(v: Value, var: u8, object: &str) -> Result<Vec<String>, TraciError> {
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
            collider_speed: typed_f64(r)?,
            victim_speed: typed_f64(r)?,
            kind: s(r)?,
            lane: s(r)?,
            pos: typed_f64(r)?,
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
                length: match &ch[7] {
                    Value::Double(x) => *x,
                    v => return Err(bad(v)),
                },
            })
        })
        .collect()
}
