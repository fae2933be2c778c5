//! ceim: a correlated-equilibrium intersection manager (Wang, Yi, Hong) co-simulated with SUMO.
//!
//! See `ARCHITECTURE.md` for the module map and data flow.
#![deny(unsafe_code)] // audited exceptions: `sumo::launch::die_with_parent` (prctl in pre_exec), `sumo::launch::bound_socket` (bind without listen)

pub mod bridge;
pub mod batch;
pub mod compare;
pub mod config;
pub mod error;
pub mod flows;
pub mod metrics;
pub mod output;
pub mod plot;
pub mod plot_hist;
pub mod qp_dumps;
pub mod core;
pub mod sumo;
pub mod supervise;
pub mod traci;
