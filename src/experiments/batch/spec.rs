//! `batch.json`: the parameters of a batch, what `--resume` and `merge` compare.

use super::*;
use crate::sumo::method::MethodId;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub(crate) fn yes() -> bool { true }

/// The parameters of a batch, stored as `batch.json` in its folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSpec {
    /// The scenario file as given on the command line.
    pub scenario: String,
    /// The scenario's name.
    pub scenario_name: String,
    /// Planning method.
    pub method: MethodId,
    /// Batch seed `S`.
    pub seed: u64,
    /// Number of runs of the whole batch (ids `0..runs`), all shards together.
    pub runs: u64,
    /// The noise.
    pub noise: Noise,
    /// Whether the planner's safety layer was on (off = the paper's independent sampling).
    pub safety_layer: bool,
    /// Whether the controller's safety guard and deadlock breaker were on (`[controller] guard`;
    /// off with the safety layer off = the paper's own risk). Folders written before the
    /// switch existed had it on.
    #[serde(default = "yes")]
    pub guard: bool,
    /// This folder's shard, if any.
    pub shard: Option<Shard>,
    /// The scenario's vehicle ids (the per-vehicle columns), in file order.
    pub vehicles: Vec<String>,
    /// Vehicle body lengths in metres, for the near-miss count (d_min below the car length).
    pub lengths_m: Vec<f64>,
    /// SHA-1 (hex) of the scenario file's bytes when the batch (or this shard) started; empty in
    /// folders written before the field existed (they cannot be resumed or merged with new ones).
    #[serde(default)]
    pub scenario_sha1: String,
    /// SHA-1 (hex) of the SUMO net file the scenario names (`[sumo] net`).
    #[serde(default)]
    pub net_sha1: String,
    /// ceim's crate version that wrote the folder.
    #[serde(default)]
    pub ceim_version: String,
}

impl BatchSpec {
    /// Read `DIR/batch.json`.
    pub fn read(dir: &Path) -> Result<BatchSpec, BatchError> {
        let f = dir.join(BATCH_JSON);
        let text = std::fs::read_to_string(&f).map_err(io(&f))?;
        let spec: BatchSpec = serde_json::from_str(&text).map_err(|e| BatchError::Format { file: f.clone(), message: e.to_string() })?;
        let bad = |message: String| Err(BatchError::Format { file: f.clone(), message });
        if spec.runs == 0 || spec.runs > MAX_RUNS {
            return bad(format!("runs: {} is not in 1..={MAX_RUNS}", spec.runs));
        }
        if let Some(sh) = spec.shard {
            if sh.count == 0 || sh.index == 0 || sh.index > sh.count {
                return bad(format!("shard: {}/{} is not I/K with 1 <= I <= K", sh.index, sh.count));
            }
        }
        if spec.lengths_m.len() != spec.vehicles.len() {
            return bad(format!("lengths_m: {} lengths for {} vehicles", spec.lengths_m.len(), spec.vehicles.len()));
        }
        Ok(spec)
    }

    /// Write `DIR/batch.json`.
    pub fn write(&self, dir: &Path) -> Result<(), BatchError> {
        let f = dir.join(BATCH_JSON);
        let text = serde_json::to_string_pretty(self).map_err(|e| BatchError::Format { file: f.clone(), message: e.to_string() })?;
        std::fs::write(&f, text + "\n").map_err(io(&f))
    }

    /// The run ids of this folder (its shard of `0..runs`), in increasing order.
    pub fn ids(&self) -> impl Iterator<Item = u64> + '_ { (0..self.len()).filter_map(move |k| self.nth_id(k)) }

    /// Whether run `id` belongs to this folder.
    pub fn contains(&self, id: u64) -> bool { id < self.runs && self.shard.is_none_or(|s| s.contains(id)) }

    /// The number of run ids of this folder.
    pub fn len(&self) -> u64 {
        match self.shard {
            None => self.runs,
            Some(s) => {
                let first = s.index - 1;
                if first >= self.runs { 0 } else { (self.runs - first).div_ceil(s.count) }
            }
        }
    }

    /// Whether this folder has no run ids (a shard beyond `runs`).
    pub fn is_empty(&self) -> bool { self.len() == 0 }

    /// The `k`-th run id of this folder (0-based), if any.
    pub fn nth_id(&self, k: u64) -> Option<u64> {
        let id = match self.shard {
            None => k,
            Some(s) => k.checked_mul(s.count)?.checked_add(s.index - 1)?,
        };
        (id < self.runs).then_some(id)
    }

    /// The `runs.csv` header.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = FIXED.iter().map(|s| s.to_string()).collect();
        for v in &self.vehicles {
            h.push(format!("alpha_{v}"));
            h.push(format!("beta_{v}"));
            h.push(format!("brakes_{v}"));
        }
        h.push("message".into());
        h
    }

    /// The shortest vehicle length, in metres: a d_min below it is a near miss.
    pub fn near_miss_m(&self) -> f64 { self.lengths_m.iter().cloned().fold(f64::INFINITY, f64::min) }

    /// Whether two specs describe the same batch (everything but the shard).
    pub fn same_batch(&self, o: &BatchSpec) -> bool {
        let mut a = self.clone();
        a.shard = o.shard;
        a == *o
    }
}

pub(crate) const FIXED: [&str; 15] = [
    "run_id",
    "seed",
    "method",
    "status",
    "t_total_s",
    "d_min_m",
    "brakes_total",
    "collisions",
    "overlaps",
    "planner_capacity_hz",
    "wall_s",
    "guard",
    "guard_interventions",
    "deadlock_breaks",
    "max_jerk_mps3",
];

/// What differs between two specs, field by field (`a` is "there", the folder's; `b` "here").
pub(crate) fn diff(a: &BatchSpec, b: &BatchSpec) -> String {
    let ja = serde_json::to_value(a).unwrap_or_default();
    let jb = serde_json::to_value(b).unwrap_or_default();
    let mut out = Vec::new();
    let short = |v: &serde_json::Value| match v.as_str() {
        Some("") => "not recorded".to_string(),
        Some(h) => h.chars().take(12).collect(),
        None => v.to_string(),
    };
    if let (Some(ma), Some(mb)) = (ja.as_object(), jb.as_object()) {
        for (k, va) in ma {
            let vb = mb.get(k).cloned().unwrap_or_default();
            if vb == *va {
                continue;
            }
            out.push(match k.as_str() {
                "scenario_sha1" => format!("scenario file {} changed: content SHA-1 {} there, {} here", b.scenario, short(va), short(&vb)),
                "net_sha1" => format!("the scenario's SUMO net changed: content SHA-1 {} there, {} here", short(va), short(&vb)),
                "ceim_version" => format!("ceim version {} there, {} here", short(va), short(&vb)),
                _ => format!("{k}: {va} there, {vb} here"),
            });
        }
    }
    out.join("; ")
}

/// SHA-1 (hex) of a file's bytes.
pub fn file_sha1(file: &Path) -> Result<String, BatchError> {
    use sha1::Digest;
    let bytes = std::fs::read(file).map_err(io(file))?;
    Ok(sha1::Sha1::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}
