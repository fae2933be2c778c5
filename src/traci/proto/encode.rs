//! Encoders: append a command (or, for fixtures, a reply) to a caller's `Vec<u8>`.

use super::*;

// ---- low-level writers ------------------------------------------------------------------------

#[inline]
pub(super) fn put_i32(out: &mut Vec<u8>, v: i32) {
    out.extend_from_slice(&v.to_be_bytes());
}
#[inline]
pub(super) fn put_len(out: &mut Vec<u8>, n: usize) {
    put_i32(out, i32::try_from(n).unwrap_or(i32::MAX));
}
#[inline]
pub(super) fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_be_bytes());
}
#[inline]
pub(super) fn put_str(out: &mut Vec<u8>, s: &str) {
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
pub(super) fn start_cmd(out: &mut Vec<u8>, id: u8) -> usize {
    let start = out.len();
    out.push(0);
    out.push(id);
    start
}

/// Appends a command `[id][var][object id][typed value]`: a set command, or a get's response.
fn put_var_command(out: &mut Vec<u8>, id: u8, var: u8, object: &str, value: &Value) {
    let s = start_cmd(out, id);
    out.push(var);
    put_str(out, object);
    value.encode(out);
    finish_cmd(out, s);
}

/// Finishes a command begun at `start`, choosing the short or long length form.
#[inline]
pub(super) fn finish_cmd(out: &mut Vec<u8>, start: usize) {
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
            Command::Set { cmd, var, id, value } => put_var_command(out, *cmd, *var, id, value),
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
    put_var_command(out, cmd, var, id, &Value::Double(v));
}

/// Appends a set-variable command with an int value.
#[inline]
pub fn encode_set_int(out: &mut Vec<u8>, cmd: u8, var: u8, id: &str, v: i32) {
    put_var_command(out, cmd, var, id, &Value::Int(v));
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
        Payload::Get { response, var, id, value } => put_var_command(out, *response, *var, id, value),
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
