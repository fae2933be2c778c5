//! The lab-car adapter: `ceim-bridge` drives Ackermann cars through rosbridge (JSON over
//! WebSocket) with the same [`Planner::step`](crate::core::planner::Planner::step) as the SUMO
//! loop. See `docs/bridge.md`.
//!
//! * [`rosbridge`]: the protocol and message types (pure).
//! * [`gate`]: the plausibility gate on incoming poses (pure).
//! * [`clock`]: ROS time and per-topic stamps and sequence numbers (pure).
//! * [`bag`]: the rosbag2 (MCAP, CDR) recording.
//! * [`link`]: the WebSocket client with reconnect/backoff.
//! * [`config`]: the lab TOML.
//! * [`control`]: pure pursuit + speed tracking and the safety watchdog (pure).
//! * [`run`]: the bridge loop (poses → snapshot → plan → control → commands).
//! * [`labsim`]: the simulated lab (rosbridge-protocol server with kinematic-bicycle cars).

pub mod bag;
pub mod clock;
pub mod config;
pub mod control;
pub mod gate;
pub mod labsim;
pub mod link;
pub mod rosbridge;
pub mod run;
