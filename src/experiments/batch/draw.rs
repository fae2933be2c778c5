//! One run's random inputs: the noise, the shards of the run ids, the draw from `(S, i)`.

use super::BatchError;
use crate::config::Scenario;
use crate::core::settings::Preference;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Standard deviations of the Gaussian noise added to each vehicle's preference parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Standard deviation of the noise on `alpha`, dimensionless (≥ 0).
    pub sigma_alpha: f64,
    /// Standard deviation of the noise on `beta`, dimensionless (≥ 0).
    pub sigma_beta: f64,
}

impl Noise {
    /// Checked noise: both standard deviations finite and ≥ 0.
    pub fn new(sigma_alpha: f64, sigma_beta: f64) -> Result<Noise, BatchError> {
        for (name, v) in [("--sigma-alpha", sigma_alpha), ("--sigma-beta", sigma_beta)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(BatchError::Usage(format!("{name} must be finite and >= 0, got {v}")));
            }
        }
        Ok(Noise { sigma_alpha, sigma_beta })
    }
}

/// Every `count`-th run id starting at `index - 1` (1-based `index`, as in `--shard I/K`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 1..=count.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl Shard {
    /// Whether run `id` belongs to this shard.
    pub fn contains(&self, id: u64) -> bool { id % self.count == self.index - 1 }
}

impl std::str::FromStr for Shard {
    type Err = BatchError;
    fn from_str(s: &str) -> Result<Shard, BatchError> {
        let bad = || BatchError::Usage(format!("--shard {s:?}: expected I/K with 1 <= I <= K, e.g. 1/4"));
        let (i, k) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = k.trim().parse().map_err(|_| bad())?;
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result { write!(f, "{}/{}", self.index, self.count) }
}

/// One run's random inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Draw {
    /// The run id.
    pub run_id: u64,
    /// Seed for SUMO and the planner (31 bits, SUMO's `--seed` is an `int`).
    pub seed: u64,
    /// Noisy preferences, one per scenario vehicle in file order.
    pub prefs: Vec<Preference>,
}

/// A standard normal variate (Box–Muller on two uniforms from `rng`).
fn std_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Run `run_id`'s seed and noisy preferences, from the batch seed and the run id only.
/// `base` gives the vehicles' own `alpha`/`beta` (the means); negative beta is reflected.
pub fn draw(base: &Scenario, batch_seed: u64, run_id: u64, noise: Noise) -> Draw {
    let mut rng = ChaCha8Rng::seed_from_u64(batch_seed);
    rng.set_stream(run_id);
    let seed = rng.random::<u64>() >> 33;
    let prefs = base
        .vehicles
        .iter()
        .map(|v| {
            let za = std_normal(&mut rng);
            let zb = std_normal(&mut rng);
            Preference { alpha: v.alpha + noise.sigma_alpha * za, beta: (v.beta + noise.sigma_beta * zb).abs() }
        })
        .collect();
    Draw { run_id, seed, prefs }
}
