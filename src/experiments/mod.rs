//! Experiments over many co-simulations: `ceim compare` (every method on every scenario and
//! seed: tables, weights, figures) and `ceim batch` / `merge` (Monte Carlo draws, resumable,
//! sharded). Each run is one `crate::sumo::run::run`.

pub mod batch;
pub mod compare;
