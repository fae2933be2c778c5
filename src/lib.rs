//! ceim: a correlated-equilibrium intersection manager (Wang, Yi, Hong) co-simulated with SUMO.
//!
//! See `ARCHITECTURE.md` for the module map and data flow.
#![deny(unsafe_code)] // audited exceptions: `sumo::launch::die_with_parent` (prctl in pre_exec), `sumo::launch::bound_socket` (bind without listen), `core::ce::ipm::Ipm::run` / `run_avx2` (AVX2 path behind a runtime CPU check)

// The planner (pure): SUMO and the lab enter through the adapters below, never here.
pub mod core;
// Between a plan and the actuators (sans-IO, shared by both adapters).
pub mod supervise;
// The simulator side: TraCI protocol and client, then the SUMO run loop.
pub mod traci;
pub mod sumo;
// The lab side: rosbridge link, watchdog, pure pursuit, simulated lab.
pub mod bridge;
// Many runs: `ceim compare`, `ceim batch`.
pub mod experiments;
// Metrics, output files, figures.
pub mod report;
// Shared leaves: scenario files, file errors.
pub mod config;
pub mod error;
