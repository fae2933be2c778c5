//! Monte Carlo batches over preference noise (paper Sect. VI-B): many closed-loop SUMO runs of one
//! scenario, each with Gaussian noise on every vehicle's MNL `alpha` and `beta`, summarised as the
//! distribution of braking occurrences.
//!
//! - **Reproducible draws.** Run `i`'s noise and seed come from `(S, i)` only
//!   ([`draw`]: ChaCha8 seeded from the batch seed `S`, stream `i`), so a batch gives the same rows
//!   on any machine, with any `--jobs` and any sharding.
//! - **Negative beta** (the scenario schema requires `beta >= 0`) is *reflected*:
//!   `beta = |beta_0 + sigma_beta * z|`. Reflection keeps a continuous density (clamping would put
//!   a point mass at `beta = 0`, i.e. a vehicle indifferent to cost).
//! - **`runs.csv`** gets one whole row per finished run, written with a single `write` and flushed
//!   as the run finishes, so a kill leaves at most a partial *last line*, which [`RunsFile::open`]
//!   drops on `--resume`. Messages are folded onto one line so every record is one line. When the
//!   batch ends (also on Ctrl-C) the file is rewritten sorted by run id
//!   ([`RunsFile::finish_sorted`]): the completion order depends on `--jobs` and scheduling, the
//!   finished file only on the batch (apart from the wall-clock columns `planner_capacity_hz`, `wall_s`).
//! - **Failed runs** (SUMO died, planner error, timeout, even a panic) become rows with status
//!   `error` and the message; the batch goes on. Interrupted runs (Ctrl-C) write no row, so
//!   `--resume` redoes them.
//! - `batch.json` records the batch's parameters, the SHA-1 of the scenario file and of its SUMO
//!   net, and ceim's version; `--resume` and [`merge`] refuse folders where any of them differ
//!   (an edited scenario would mix rows of two settings), naming what differs.
//! - `--runs` is at most [`MAX_RUNS`]; run ids are handed to the workers one by one (no list of
//!   the batch's ids is built).
//! - [`status`] reads shard folders while their batches run (rows done per shard), for
//!   `ceim batch-status` on a cluster.
//!
//! Files: `draw` (noise, shards, the draws), `spec` (`batch.json`), `records` (`runs.csv` rows
//! and the append-only file), `runner` (running a batch), `stats` (histogram and summary),
//! `merge` (merging shard folders, `batch-status`).

mod draw;
mod merge;
mod records;
mod runner;
mod spec;
mod stats;
#[cfg(test)]
mod tests;

pub use draw::*;
pub use merge::*;
pub use records::*;
pub use runner::*;
pub use spec::*;
pub use stats::*;

use crate::config::ConfigError;
use std::path::{Path, PathBuf};

/// The paper's braking shares (Sect. VI-B, Fig. 7): no braking, one or two, three or more.
pub const PAPER_SHARES: [f64; 3] = [0.3133, 0.64, 0.0467];

/// Name of the per-batch CSV file.
pub const RUNS_CSV: &str = "runs.csv";
/// Name of the batch parameter file.
pub const BATCH_JSON: &str = "batch.json";

/// Largest `--runs` of one batch: 10^7 runs (ids `0..10^7`). A two-vehicle lab run takes about
/// 1 s of one core, so this is months of CPU time; a larger number is a typo, or several batches
/// with different `--seed`s.
pub const MAX_RUNS: u64 = 10_000_000;

// Repeats only in shape (variants wrapping the errors of other modules, like the other error enums): declarations, no logic to share.
/// Why a batch or merge could not proceed.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The scenario could not be loaded.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// File system error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file exists but its content is not what a batch writes.
    #[error("{file}: {message}")]
    Format {
        /// The file.
        file: PathBuf,
        /// What is wrong (names the line or field).
        message: String,
    },
    /// An argument is invalid or conflicts with the result folder.
    #[error("{0}")]
    Usage(String),
    /// `merge`: run ids missing or present more than once.
    #[error("merge: {} run id(s) missing {}, {} doubled {}", missing.len(), list(missing), doubled.len(), list(doubled))]
    Ids {
        /// Ids in `0..runs` found in no folder.
        missing: Vec<u64>,
        /// Ids found more than once.
        doubled: Vec<u64>,
    },
}

pub(crate) fn list(ids: &[u64]) -> String {
    if ids.is_empty() {
        return String::new();
    }
    let mut s: Vec<String> = ids.iter().take(10).map(|i| i.to_string()).collect();
    if ids.len() > 10 {
        s.push("...".into());
    }
    format!("[{}]", s.join(", "))
}

pub(crate) fn io(file: &Path) -> impl FnOnce(std::io::Error) -> BatchError + '_ {
    move |source| BatchError::Io { file: file.to_path_buf(), source }
}
