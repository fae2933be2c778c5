//! The pure planning core: no sockets, files, clocks or printing. Everything here takes its
//! inputs as arguments and returns its outputs; the SUMO loop and the lab-car bridge are
//! adapters around it.

pub mod baselines;
pub mod ce;
pub mod corridor;
pub mod feasibility;
pub mod geometry;
pub mod grid;
pub mod ids;
pub mod library;
pub mod motion;
pub mod occupancy;
pub mod planner;
pub mod priority;
pub mod refine;
pub mod risk;
pub mod sample;
pub mod settings;
pub mod units;
