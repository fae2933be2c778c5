//! The client's errors: [`TraciError`] and the queued commands SUMO refused ([`CommandError`]).

use super::constants as c;
use super::proto::ProtoError;
use super::types::VehicleId;
use std::io;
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

pub(super) fn is_not_known_message(m: &str) -> bool {
    m.contains("is not known")
}

fn is_vehicle_command(cmd: u8) -> bool {
    matches!(cmd, c::CMD_GET_VEHICLE_VARIABLE | c::CMD_SET_VEHICLE_VARIABLE | c::CMD_SUBSCRIBE_VEHICLE_VARIABLE)
}
