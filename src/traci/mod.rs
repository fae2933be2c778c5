//! TraCI: SUMO's socket protocol. `proto` is the pure (sans-IO) encoder/decoder; `client` is a
//! thin blocking TCP layer on top (its getters in `query`); `decode` reads replies into the
//! client's own plain types (`types`: ids, positions, f64 in SUMO's SI units; this module depends
//! on nothing else of the crate); `error` holds its errors; `constants` the protocol numbers
//! (API 22, SUMO 1.28).
//!
//! A closed loop with the launcher (`ceim::sumo::launch`, which depends on this module):
//!
//! ```no_run
//! use ceim::sumo::launch::{LaunchOptions, Sumo};
//! use ceim::traci::VehVar;
//!
//! let opts = LaunchOptions::new(
//!     ["-n", "sumo-nets/lab/crossroad.net.xml", "-r", "routes.rou.xml", "--step-length", "0.05",
//!      "--collision.check-junctions"],
//!     "out/sumo.log",
//! );
//! let mut sumo = Sumo::launch(&opts)?;            // finds sumo, free port, version check
//! sumo.client.set_auto_subscribe(&VehVar::ALL);   // every departing vehicle is subscribed
//! loop {
//!     let step = sumo.client.step(0.0)?;          // queued commands + step: one round trip
//!     for id in &step.departed {
//!         sumo.client.set_speed_mode(id, 32);     // the IM is in charge inside the box
//!     }
//!     for v in &step.vehicles {
//!         sumo.client.set_speed(&v.id, 0.5);      // m/s, sent with the next step
//!     }
//!     if !step.colliding.is_empty() { /* SUMO's own collision check fired */ }
//!     if step.min_expected == 0 { break; }       // `--end` is ignored under TraCI
//! }
//! sumo.close()?;                                  // SUMO writes its outputs and exits
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod client;
pub mod constants;
pub mod decode;
pub mod error;
pub mod proto;
pub mod query;
pub mod types;

pub use client::Client;
pub use decode::StepDecoder;
pub use error::{CommandError, TraciError};
pub use types::{Collision, LaneLink, Position, StepResult, VehVar, VehicleId, VehicleState};
