//! TraCI: SUMO's socket protocol. `proto` is the pure (sans-IO) encoder/decoder; `client` is a
//! thin blocking TCP layer on top.

pub mod client;
pub mod constants;
pub mod proto;

pub use client::{Client, Collision, CommandError, LaneLink, StepResult, TraciError, VehVar, VehicleState};
