//! What a reply holds: the status of each command and, on success, its payload.

use super::*;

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
