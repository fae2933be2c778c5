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

use crate::config::{ConfigError, Scenario};
use crate::core::settings::Preference;
use crate::report::output::RunStatus;
use crate::sumo::method::MethodId;
use crate::sumo::run::{run, RunOptions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Instant;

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

fn list(ids: &[u64]) -> String {
    if ids.is_empty() {
        return String::new();
    }
    let mut s: Vec<String> = ids.iter().take(10).map(|i| i.to_string()).collect();
    if ids.len() > 10 {
        s.push("...".into());
    }
    format!("[{}]", s.join(", "))
}

fn io(file: &Path) -> impl FnOnce(std::io::Error) -> BatchError + '_ {
    move |source| BatchError::Io { file: file.to_path_buf(), source }
}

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

fn yes() -> bool { true }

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

const FIXED: [&str; 15] = [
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

/// One vehicle's part of a row.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleRecord {
    /// Drawn `alpha`.
    pub alpha: f64,
    /// Drawn `beta`.
    pub beta: f64,
    /// Brakes counted (None when the run ended before the vehicle was seen).
    pub brakes: Option<u32>,
}

/// One row of `runs.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Run id (0-based).
    pub run_id: u64,
    /// Seed given to SUMO and the planner.
    pub seed: u64,
    /// Planning method.
    pub method: String,
    /// Whether every vehicle arrived (`ok`) or the run failed (`error`, see `message`).
    pub ok: bool,
    /// Time until the last vehicle left the control zone, in seconds.
    pub t_total_s: Option<f64>,
    /// Smallest centre distance between two vehicles, in metres.
    pub d_min_m: Option<f64>,
    /// Sum of the vehicles' brakes (None if no vehicle was seen).
    pub brakes_total: Option<u32>,
    /// SUMO collisions.
    pub collisions: u64,
    /// Geometric body overlaps (the second collision judge).
    pub overlaps: u64,
    /// Planning cycles per second of planner time (timing column).
    pub planner_capacity_hz: f64,
    /// Wall time of the run, in seconds (timing column).
    pub wall_s: f64,
    /// Whether the controller's safety guard was on (`BatchSpec::guard`).
    pub guard: bool,
    /// Stop commands of the guard (vehicles × SUMO steps).
    pub guard_interventions: u64,
    /// Vehicles released by the deadlock breaker.
    pub deadlock_breaks: u64,
    /// Largest |jerk| of an executed motion over the vehicles, m/s³ (`summary.json`
    /// `max_jerk_mps3`; the stops are the brakes columns).
    pub max_jerk_mps3: f64,
    /// Per vehicle, in `BatchSpec::vehicles` order.
    pub vehicles: Vec<VehicleRecord>,
    /// Empty when ok; else `<status>: <message>` on one line.
    pub message: String,
}

fn opt<T: std::fmt::Display>(x: &Option<T>) -> String { x.as_ref().map_or(String::new(), |v| v.to_string()) }

impl RunRecord {
    /// The CSV fields, in header order.
    pub fn fields(&self) -> Vec<String> {
        let mut f = vec![
            self.run_id.to_string(),
            self.seed.to_string(),
            self.method.clone(),
            if self.ok { "ok" } else { "error" }.to_string(),
            opt(&self.t_total_s),
            opt(&self.d_min_m),
            opt(&self.brakes_total),
            self.collisions.to_string(),
            self.overlaps.to_string(),
            self.planner_capacity_hz.to_string(),
            self.wall_s.to_string(),
            self.guard.to_string(),
            self.guard_interventions.to_string(),
            self.deadlock_breaks.to_string(),
            self.max_jerk_mps3.to_string(),
        ];
        for v in &self.vehicles {
            f.push(v.alpha.to_string());
            f.push(v.beta.to_string());
            f.push(opt(&v.brakes));
        }
        f.push(one_line(&self.message));
        f
    }

    /// The fields without the timing columns (`planner_capacity_hz`, `wall_s`): equal for equal inputs.
    pub fn deterministic_fields(&self) -> Vec<String> {
        let mut f = self.fields();
        f[9].clear();
        f[10].clear();
        f
    }

    /// Parse a CSV record written by [`RunRecord::fields`] for a batch with `n` vehicles.
    pub fn parse(rec: &csv::StringRecord, n: usize) -> Result<RunRecord, String> {
        let want = FIXED.len() + 3 * n + 1;
        if rec.len() != want {
            return Err(format!("{} fields, expected {want}", rec.len()));
        }
        let g = |i: usize| rec.get(i).unwrap_or("");
        fn num<T: std::str::FromStr>(s: &str, col: &str) -> Result<T, String> {
            s.parse().map_err(|_| format!("{col}: cannot parse {s:?}"))
        }
        fn onum<T: std::str::FromStr>(s: &str, col: &str) -> Result<Option<T>, String> {
            if s.is_empty() { Ok(None) } else { num(s, col).map(Some) }
        }
        let ok = match g(3) {
            "ok" => true,
            "error" => false,
            s => return Err(format!("status: {s:?} is neither ok nor error")),
        };
        let mut vehicles = Vec::with_capacity(n);
        for k in 0..n {
            let b = FIXED.len() + 3 * k;
            vehicles.push(VehicleRecord {
                alpha: num(g(b), "alpha")?,
                beta: num(g(b + 1), "beta")?,
                brakes: onum(g(b + 2), "brakes")?,
            });
        }
        Ok(RunRecord {
            run_id: num(g(0), "run_id")?,
            seed: num(g(1), "seed")?,
            method: g(2).to_string(),
            ok,
            t_total_s: onum(g(4), "t_total_s")?,
            d_min_m: onum(g(5), "d_min_m")?,
            brakes_total: onum(g(6), "brakes_total")?,
            collisions: num(g(7), "collisions")?,
            overlaps: num(g(8), "overlaps")?,
            planner_capacity_hz: num(g(9), "planner_capacity_hz")?,
            wall_s: num(g(10), "wall_s")?,
            guard: num(g(11), "guard")?,
            guard_interventions: num(g(12), "guard_interventions")?,
            deadlock_breaks: num(g(13), "deadlock_breaks")?,
            max_jerk_mps3: num(g(14), "max_jerk_mps3")?,
            vehicles,
            message: g(want - 1).to_string(),
        })
    }
}

fn one_line(s: &str) -> String {
    s.split(['\n', '\r']).map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" | ")
}

fn csv_line(fields: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
    // Writing into a Vec cannot fail.
    let _ = w.write_record(fields);
    w.into_inner().unwrap_or_default()
}

/// Read the rows of a `runs.csv`. A trailing partial line (a kill mid-write) is ignored; returns
/// the records and the byte length of the complete part.
pub fn read_runs(file: &Path, spec: &BatchSpec) -> Result<(Vec<RunRecord>, u64), BatchError> {
    let bytes = std::fs::read(file).map_err(io(file))?;
    let complete = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |p| p + 1);
    let fmt = |message: String| BatchError::Format { file: file.to_path_buf(), message };
    let mut rd = csv::ReaderBuilder::new().has_headers(true).flexible(true).from_reader(&bytes[..complete]);
    if complete == 0 {
        return Ok((Vec::new(), 0));
    }
    let header: Vec<String> = rd.headers().map_err(|e| fmt(e.to_string()))?.iter().map(str::to_string).collect();
    if header != spec.header() {
        return Err(fmt(format!("header {:?} does not match this batch's columns {:?}", header.join(","), spec.header().join(","))));
    }
    let mut out = Vec::new();
    for (i, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| fmt(format!("line {}: {e}", i + 2)))?;
        out.push(RunRecord::parse(&rec, spec.vehicles.len()).map_err(|m| fmt(format!("line {}: {m}", i + 2)))?);
    }
    Ok((out, complete as u64))
}

/// `runs.csv` opened for appending whole rows.
pub struct RunsFile {
    path: PathBuf,
    file: File,
}

impl RunsFile {
    /// Open `DIR/runs.csv` for `spec`. Without `resume`, the folder must not hold a batch yet;
    /// with it, `batch.json` must match `spec`, a trailing partial line is cut off and the
    /// existing rows are returned (an error if an id appears twice or is outside the batch).
    pub fn open(dir: &Path, spec: &BatchSpec, resume: bool) -> Result<(RunsFile, Vec<RunRecord>), BatchError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(RUNS_CSV);
        let exists = path.exists();
        let mut done = Vec::new();
        if resume && exists {
            let old = BatchSpec::read(dir)?;
            if old != *spec {
                return Err(BatchError::Usage(format!(
                    "{}: written with other parameters ({}); resume with the same scenario file content, ceim version, --runs, --seed, --sigma-*, --method, --shard, safety layer and guard, or start a new batch with another --out",
                    dir.join(BATCH_JSON).display(),
                    diff(&old, spec)
                )));
            }
            let (rows, complete) = read_runs(&path, spec)?;
            let f = OpenOptions::new().write(true).open(&path).map_err(io(&path))?;
            f.set_len(complete).map_err(io(&path))?;
            let mut seen = BTreeSet::new();
            for r in &rows {
                if !seen.insert(r.run_id) {
                    return Err(BatchError::Format { file: path.clone(), message: format!("run id {} appears twice", r.run_id) });
                }
                if !spec.contains(r.run_id) {
                    return Err(BatchError::Format { file: path.clone(), message: format!("run id {} is not part of this batch", r.run_id) });
                }
            }
            done = rows;
        } else if exists && std::fs::metadata(&path).map_err(io(&path))?.len() > 0 {
            return Err(BatchError::Usage(format!("{} exists: use --resume to continue that batch, or another --out", path.display())));
        }
        spec.write(dir)?;
        let mut file = OpenOptions::new().create(true).append(true).open(&path).map_err(io(&path))?;
        if file.metadata().map_err(io(&path))?.len() == 0 {
            file.write_all(&csv_line(&spec.header())).map_err(io(&path))?;
            file.flush().map_err(io(&path))?;
        }
        Ok((RunsFile { path, file }, done))
    }

    /// Append one row with a single write and flush it.
    pub fn append(&mut self, r: &RunRecord) -> Result<(), BatchError> {
        self.file.write_all(&csv_line(&r.fields())).map_err(io(&self.path))?;
        self.file.flush().map_err(io(&self.path))
    }

    /// Replace the file by `records` sorted by run id (a temporary file renamed over it, so a
    /// kill leaves either version whole): rows are appended in completion order, which depends
    /// on `--jobs` and on scheduling; the finished file does not.
    pub fn finish_sorted(self, spec: &BatchSpec, records: &[RunRecord]) -> Result<(), BatchError> {
        let RunsFile { path, file } = self;
        drop(file);
        let mut sorted: Vec<&RunRecord> = records.iter().collect();
        sorted.sort_by_key(|r| r.run_id);
        let mut text = csv_line(&spec.header());
        for r in sorted {
            text.extend(csv_line(&r.fields()));
        }
        let tmp = path.with_extension("csv.tmp");
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(&text).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(io(&path))
    }
}

/// What differs between two specs, field by field (`a` is "there", the folder's; `b` "here").
fn diff(a: &BatchSpec, b: &BatchSpec) -> String {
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

/// What to run.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Total number of runs (all shards).
    pub runs: u64,
    /// The noise.
    pub noise: Noise,
    /// Planning method.
    pub method: MethodId,
    /// Batch seed.
    pub seed: u64,
    /// Worker threads, each with its own SUMO (≥ 1).
    pub jobs: usize,
    /// Result folder.
    pub out: PathBuf,
    /// Continue a batch in `out`.
    pub resume: bool,
    /// Only this shard's run ids.
    pub shard: Option<Shard>,
    /// Switch the planner's safety layer off (the paper's independent sampling).
    pub no_safety_layer: bool,
    /// Switch the controller's safety guard and deadlock breaker off (with `no_safety_layer`:
    /// the paper's own risk).
    pub no_guard: bool,
    /// Keep each run's folder under `out/runs/<id>/` (default: a temporary folder, removed).
    pub keep_runs: bool,
    /// Set by a Ctrl-C handler: no new runs start and running ones stop without a row.
    pub interrupt: Option<Arc<AtomicBool>>,
}

impl BatchOptions {
    /// Check the options that need no file: `--runs` in `1..=MAX_RUNS`, `--jobs >= 1`, a known
    /// method.
    pub fn validate(&self) -> Result<(), BatchError> {
        if self.runs == 0 || self.runs > MAX_RUNS {
            return Err(BatchError::Usage(format!(
                "--runs {}: must be in 1..={MAX_RUNS} (ceim::experiments::batch::MAX_RUNS; for more, run several batches with different --seed)",
                self.runs
            )));
        }
        if self.jobs == 0 {
            return Err(BatchError::Usage("--jobs must be >= 1".into()));
        }
        Ok(())
    }
}

/// Progress after a row was written.
#[derive(Debug, Clone)]
pub struct Progress<'a> {
    /// Rows of this folder now (including resumed ones).
    pub done: u64,
    /// Rows this folder will have when complete.
    pub total: u64,
    /// Rows written by this invocation.
    pub done_now: u64,
    /// Rows this invocation set out to write.
    pub todo_now: u64,
    /// Since this invocation started, in seconds.
    pub elapsed_s: f64,
    /// The row just written.
    pub record: &'a RunRecord,
}

/// How a batch ended.
#[derive(Debug, Clone)]
pub struct BatchOutcome {
    /// The batch's parameters.
    pub spec: BatchSpec,
    /// All rows of the folder (resumed + new), sorted by run id.
    pub records: Vec<RunRecord>,
    /// Rows found on `--resume`.
    pub resumed: u64,
    /// Rows written now.
    pub written: u64,
    /// Whether an interrupt stopped the batch before every id was done.
    pub interrupted: bool,
    /// Wall time of this invocation, in seconds.
    pub wall_s: f64,
}

/// The per-run scenario: the base with the drawn preferences, the run's seed, the safety layer
/// switch, and the net path made absolute (the file is written elsewhere).
fn run_scenario(base: &Scenario, d: &Draw, safety_layer: bool, guard: bool) -> Scenario {
    let mut s = base.clone();
    s.seed = d.seed;
    s.planner.safety_layer = safety_layer;
    s.controller.guard = guard;
    for (v, p) in s.vehicles.iter_mut().zip(&d.prefs) {
        v.alpha = p.alpha;
        v.beta = p.beta;
    }
    s.apply_profile();
    s
}

/// Run one draw in `dir` (created; the caller removes it). `None` when interrupted.
pub fn run_draw(
    spec: &BatchSpec,
    base: &Scenario,
    d: &Draw,
    dir: &Path,
    interrupt: Option<Arc<AtomicBool>>,
) -> Option<RunRecord> {
    let t0 = Instant::now();
    let mut rec = RunRecord {
        run_id: d.run_id,
        seed: d.seed,
        method: spec.method.name().to_string(),
        ok: false,
        t_total_s: None,
        d_min_m: None,
        brakes_total: None,
        collisions: 0,
        overlaps: 0,
        planner_capacity_hz: 0.0,
        wall_s: 0.0,
        guard: spec.guard,
        guard_interventions: 0,
        deadlock_breaks: 0,
        max_jerk_mps3: 0.0,
        vehicles: d.prefs.iter().map(|p| VehicleRecord { alpha: p.alpha, beta: p.beta, brakes: None }).collect(),
        message: String::new(),
    };
    let scen = run_scenario(base, d, spec.safety_layer, spec.guard);
    let file = dir.join("scenario.toml");
    let prepared = std::fs::create_dir_all(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))
        .and_then(|_| toml::to_string(&scen).map_err(|e| format!("scenario to TOML: {e}")))
        .and_then(|text| std::fs::write(&file, text).map_err(|e| format!("{}: {e}", file.display())));
    if let Err(m) = prepared {
        rec.message = format!("setup_error: {m}");
        rec.wall_s = t0.elapsed().as_secs_f64();
        return Some(rec);
    }
    let opts = RunOptions {
        scenario: file,
        method: spec.method,
        seed: Some(d.seed),
        out: dir.to_path_buf(),
        gui: false,
        gui_delay_ms: None,
        interrupt: interrupt.clone(),
        guard: Some(spec.guard),
    };
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(&opts)));
    rec.wall_s = t0.elapsed().as_secs_f64();
    match res {
        Err(p) => {
            let m = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default();
            rec.message = format!("panic: {m}");
        }
        Ok(Err(e)) => rec.message = format!("output_error: {e}"),
        Ok(Ok(s)) => {
            if s.status == RunStatus::Interrupted {
                return None;
            }
            rec.ok = s.status.is_ok();
            if !rec.ok {
                let st = s.status.name();
                rec.message = format!("{st}: {}", s.message.as_deref().unwrap_or(""));
            }
            rec.t_total_s = s.t_total_s;
            rec.d_min_m = s.d_min_m;
            rec.collisions = s.collisions as u64;
            rec.overlaps = s.overlaps as u64;
            rec.planner_capacity_hz = s.planner_capacity_hz;
            rec.guard_interventions = s.guard_interventions;
            rec.deadlock_breaks = s.deadlock_breaks;
            rec.max_jerk_mps3 = s.max_jerk_mps3;
            for (vr, id) in rec.vehicles.iter_mut().zip(&spec.vehicles) {
                vr.brakes = s.vehicles.iter().find(|v| &v.id == id).map(|v| v.brakes);
            }
            if !s.vehicles.is_empty() {
                rec.brakes_total = Some(rec.vehicles.iter().filter_map(|v| v.brakes).sum());
            }
        }
    }
    Some(rec)
}

/// The spec of a batch from its options and loaded scenario.
pub fn spec_for(opts: &BatchOptions, base: &Scenario) -> BatchSpec {
    BatchSpec {
        scenario: opts.scenario.display().to_string(),
        scenario_name: base.name.clone(),
        method: opts.method,
        seed: opts.seed,
        runs: opts.runs,
        noise: opts.noise,
        safety_layer: base.planner.safety_layer && !opts.no_safety_layer,
        guard: base.controller.guard && !opts.no_guard,
        shard: opts.shard,
        vehicles: base.vehicles.iter().map(|v| v.id.clone()).collect(),
        lengths_m: base.vehicles.iter().map(|v| base.limits(v).length_m.0).collect(),
        scenario_sha1: String::new(),
        net_sha1: String::new(),
        ceim_version: env!("CARGO_PKG_VERSION").to_string(),
    }
}

/// Run a batch (see the module docs); `progress` is called on the calling thread after each row.
pub fn run_batch(opts: &BatchOptions, mut progress: impl FnMut(&Progress)) -> Result<BatchOutcome, BatchError> {
    let t0 = Instant::now();
    opts.validate()?;
    // Hash the file before loading it: an edit in between makes the hash (not the rows) stale,
    // which the next --resume then refuses.
    let scenario_sha1 = file_sha1(&opts.scenario)?;
    let mut base = Scenario::load(&opts.scenario)?;
    // The per-run scenario files live elsewhere: make the net path absolute.
    let net = std::fs::canonicalize(&base.sumo.net).map_err(|source| BatchError::Io { file: base.sumo.net.clone(), source })?;
    let net_sha1 = file_sha1(&net)?;
    base.sumo.net = net;
    let spec = BatchSpec { scenario_sha1, net_sha1, ..spec_for(opts, &base) };
    let (mut runs_file, done) = RunsFile::open(&opts.out, &spec, opts.resume)?;
    let done_ids: BTreeSet<u64> = done.iter().map(|r| r.run_id).collect();
    let total = spec.len();
    let todo_n = total - done.len() as u64;
    let resumed = done.len() as u64;
    let mut records = done;
    let work = if opts.keep_runs { opts.out.join("runs") } else { opts.out.join(".work") };
    let next = AtomicU64::new(0);
    let (tx, rx) = mpsc::channel::<RunRecord>();
    let stop = opts.interrupt.clone().unwrap_or_else(|| Arc::new(AtomicBool::new(false)));
    let mut written = 0u64;
    let mut write_err: Option<BatchError> = None;
    std::thread::scope(|sc| {
        for _ in 0..(opts.jobs as u64).min(todo_n.max(1)) {
            let tx = tx.clone();
            let (done_ids, next, spec, base, work, stop) = (&done_ids, &next, &spec, &base, &work, stop.clone());
            let keep = opts.keep_runs;
            let seed = opts.seed;
            let noise = opts.noise;
            sc.spawn(move || loop {
                if stop.load(Ordering::SeqCst) {
                    break;
                }
                // Ids are handed out one by one (no list of the batch's ids is built).
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(id) = spec.nth_id(k) else { break };
                if done_ids.contains(&id) {
                    continue;
                }
                let d = draw(base, seed, id, noise);
                let dir = work.join(id.to_string());
                let rec = run_draw(spec, base, &d, &dir, Some(stop.clone()));
                if !keep {
                    let _ = std::fs::remove_dir_all(&dir);
                }
                match rec {
                    Some(r) => {
                        if tx.send(r).is_err() {
                            break;
                        }
                    }
                    None => break,
                }
            });
        }
        drop(tx);
        for r in rx {
            if write_err.is_some() {
                continue;
            }
            if let Err(e) = runs_file.append(&r) {
                // Cannot record results: stop the workers.
                stop.store(true, Ordering::SeqCst);
                write_err = Some(e);
                continue;
            }
            written += 1;
            progress(&Progress {
                done: resumed + written,
                total,
                done_now: written,
                todo_now: todo_n,
                elapsed_s: t0.elapsed().as_secs_f64(),
                record: &r,
            });
            records.push(r);
        }
    });
    if !opts.keep_runs {
        let _ = std::fs::remove_dir(&work);
    }
    if let Some(e) = write_err {
        return Err(e);
    }
    records.sort_by_key(|r| r.run_id);
    runs_file.finish_sorted(&spec, &records)?;
    let interrupted = (records.len() as u64) < total;
    Ok(BatchOutcome { spec, records, resumed, written, interrupted, wall_s: t0.elapsed().as_secs_f64() })
}

/// Braking-count distribution over the `ok` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// `counts[k]` = ok runs with `brakes_total == k`, for k = 0..=max.
    pub counts: Vec<u64>,
}

impl Histogram {
    /// The histogram of `records` (ok runs only).
    pub fn of(records: &[RunRecord]) -> Histogram {
        let mut counts: Vec<u64> = Vec::new();
        for r in records.iter().filter(|r| r.ok) {
            let k = r.brakes_total.unwrap_or(0) as usize;
            if counts.len() <= k {
                counts.resize(k + 1, 0);
            }
            counts[k] += 1;
        }
        Histogram { counts }
    }

    /// Number of runs counted.
    pub fn runs(&self) -> u64 { self.counts.iter().sum() }

    /// Shares of 0, 1–2 and ≥ 3 brakes (fractions; zeros when empty).
    pub fn shares(&self) -> [f64; 3] {
        let n = self.runs() as f64;
        if n == 0.0 {
            return [0.0; 3];
        }
        let c = |k: usize| self.counts.get(k).copied().unwrap_or(0) as f64;
        let rest: u64 = self.counts.iter().skip(3).sum();
        [c(0) / n, (c(1) + c(2)) / n, rest as f64 / n]
    }

    /// `histogram.csv` text: `brakes_total,runs,share`.
    pub fn csv(&self) -> String {
        let n = self.runs().max(1) as f64;
        let mut s = String::from("brakes_total,runs,share\n");
        for (k, c) in self.counts.iter().enumerate() {
            s.push_str(&format!("{k},{c},{:.4}\n", *c as f64 / n));
        }
        s
    }
}

/// Counts over a folder's rows, for the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStats {
    /// Rows.
    pub rows: u64,
    /// Rows with status ok.
    pub ok: u64,
    /// Rows with status error.
    pub errors: u64,
    /// Runs (ok or not) with at least one SUMO collision.
    pub runs_with_collision: u64,
    /// Runs (ok or not) with at least one body overlap.
    pub runs_with_overlap: u64,
    /// Runs (ok or not) whose d_min is below the car length (near misses, collisions included).
    pub near_misses: u64,
    /// Smallest d_min over ok runs, in metres.
    pub d_min_m: Option<f64>,
    /// Median d_min over ok runs, in metres.
    pub d_min_median_m: Option<f64>,
    /// Mean t_total over ok runs, in seconds.
    pub t_total_mean_s: Option<f64>,
    /// Sum of the runs' wall times, in seconds.
    pub run_wall_s: f64,
}

impl BatchStats {
    /// Statistics of `records` under `spec`.
    pub fn of(spec: &BatchSpec, records: &[RunRecord]) -> BatchStats {
        let ok: Vec<&RunRecord> = records.iter().filter(|r| r.ok).collect();
        let thr = spec.near_miss_m();
        let mut d: Vec<f64> = ok.iter().filter_map(|r| r.d_min_m).collect();
        d.sort_by(f64::total_cmp);
        let t: Vec<f64> = ok.iter().filter_map(|r| r.t_total_s).collect();
        BatchStats {
            rows: records.len() as u64,
            ok: ok.len() as u64,
            errors: (records.len() - ok.len()) as u64,
            runs_with_collision: records.iter().filter(|r| r.collisions > 0).count() as u64,
            runs_with_overlap: records.iter().filter(|r| r.overlaps > 0).count() as u64,
            near_misses: records.iter().filter(|r| r.d_min_m.is_some_and(|x| x < thr)).count() as u64,
            d_min_m: d.first().copied(),
            d_min_median_m: if d.is_empty() { None } else { Some(d[d.len() / 2]) },
            t_total_mean_s: if t.is_empty() { None } else { Some(t.iter().sum::<f64>() / t.len() as f64) },
            run_wall_s: records.iter().map(|r| r.wall_s).sum(),
        }
    }
}

/// The summary text of a folder (what `ceim batch`, `merge` and `plot` print).
pub fn summary_text(spec: &BatchSpec, records: &[RunRecord]) -> String {
    let st = BatchStats::of(spec, records);
    let h = Histogram::of(records);
    let sh = h.shares();
    let pct = |x: f64| format!("{:5.1} %", 100.0 * x);
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    let mut s = String::new();
    s.push_str(&format!(
        "batch {} ({}), method {}, seed {}, sigma_alpha {}, sigma_beta {}, safety layer {}, controller guard {}{}\n",
        spec.scenario_name,
        spec.scenario,
        spec.method,
        spec.seed,
        spec.noise.sigma_alpha,
        spec.noise.sigma_beta,
        if spec.safety_layer { "ON" } else { "OFF (the paper's independent sampling)" },
        if spec.guard { "ON" } else { "OFF" },
        spec.shard.map_or(String::new(), |s| format!(", shard {s}")),
    ));
    s.push_str(&format!("rows {} of {}: {} ok, {} error\n", st.rows, spec.len(), st.ok, st.errors));
    s.push_str(&format!("braking (total over vehicles, {} ok runs)   this batch   paper\n", h.runs()));
    let labels = ["  0 brakes", "  1-2 brakes", "  >= 3 brakes"];
    for k in 0..3 {
        s.push_str(&format!("{:<42}{}    {}\n", labels[k], pct(sh[k]), pct(PAPER_SHARES[k])));
    }
    s.push_str(&format!(
        "collisions (all rows): {} runs (SUMO), {} runs (body overlap); near misses (d_min < {} m car length): {} runs\n",
        st.runs_with_collision,
        st.runs_with_overlap,
        spec.near_miss_m(),
        st.near_misses
    ));
    s.push_str(&format!("d_min: min {} m, median {} m; mean t_total {} s\n", f(st.d_min_m), f(st.d_min_median_m), f(st.t_total_mean_s)));
    s.push_str(&format!(
        "controller guard: {} stop commands in {} runs, {} deadlock breaks in {} runs\n",
        records.iter().map(|r| r.guard_interventions).sum::<u64>(),
        records.iter().filter(|r| r.guard_interventions > 0).count(),
        records.iter().map(|r| r.deadlock_breaks).sum::<u64>(),
        records.iter().filter(|r| r.deadlock_breaks > 0).count(),
    ));
    let errs: BTreeMap<String, u64> = records.iter().filter(|r| !r.ok).fold(BTreeMap::new(), |mut m, r| {
        let kind = r.message.split(':').next().unwrap_or("").to_string();
        *m.entry(kind).or_default() += 1;
        m
    });
    for (k, n) in errs {
        s.push_str(&format!("errors: {n} x {k}\n"));
    }
    s
}

/// Write `histogram.csv` and `histogram.svg` of `records` into `dir`; returns the files.
pub fn write_histogram(dir: &Path, spec: &BatchSpec, records: &[RunRecord]) -> Result<Vec<PathBuf>, BatchError> {
    let h = Histogram::of(records);
    let csv_f = dir.join("histogram.csv");
    std::fs::write(&csv_f, h.csv()).map_err(io(&csv_f))?;
    let svg_f = dir.join("histogram.svg");
    let title = format!(
        "{}: braking occurrences, {} runs, safety layer {}, guard {}",
        spec.scenario_name,
        h.runs(),
        if spec.safety_layer { "on" } else { "off" },
        if spec.guard { "on" } else { "off" }
    );
    std::fs::write(&svg_f, crate::report::plot_hist::histogram_svg(&title, &h.counts, &PAPER_SHARES)).map_err(io(&svg_f))?;
    Ok(vec![csv_f, svg_f])
}

/// Read a batch folder: its spec and all rows (sorted by run id).
pub fn read_dir(dir: &Path) -> Result<(BatchSpec, Vec<RunRecord>), BatchError> {
    let spec = BatchSpec::read(dir)?;
    let (mut rows, _) = read_runs(&dir.join(RUNS_CSV), &spec)?;
    rows.sort_by_key(|r| r.run_id);
    Ok((spec, rows))
}

/// Join shard folders into `out`: every folder must hold the same batch; the union must have
/// every id of `0..runs` exactly once. Writes `out/runs.csv` (sorted), `out/batch.json`,
/// the histogram, and returns the spec and rows.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(BatchSpec, Vec<RunRecord>), BatchError> {
    let Some(first) = dirs.first() else {
        return Err(BatchError::Usage("merge: no folders given".into()));
    };
    let (spec0, _) = read_dir(first)?;
    let mut all: Vec<RunRecord> = Vec::new();
    for d in dirs {
        let (spec, rows) = read_dir(d)?;
        if !spec.same_batch(&spec0) {
            return Err(BatchError::Usage(format!(
                "merge: {} holds another batch than {} ({})",
                d.display(),
                first.display(),
                diff(&spec0, &spec)
            )));
        }
        all.extend(rows);
    }
    all.sort_by_key(|r| r.run_id);
    let mut count: BTreeMap<u64, u64> = BTreeMap::new();
    for r in &all {
        *count.entry(r.run_id).or_default() += 1;
    }
    let doubled: Vec<u64> = count.iter().filter(|(_, n)| **n > 1).map(|(i, _)| *i).collect();
    let mut missing: Vec<u64> = (0..spec0.runs).filter(|i| !count.contains_key(i)).collect();
    missing.extend(count.keys().filter(|i| **i >= spec0.runs));
    if !doubled.is_empty() || !missing.is_empty() {
        return Err(BatchError::Ids { missing, doubled });
    }
    let mut spec = spec0;
    spec.shard = None;
    let f = out.join(RUNS_CSV);
    if f.exists() && dirs.iter().all(|d| d != out) {
        return Err(BatchError::Usage(format!("{} exists; merge into a new folder", f.display())));
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    spec.write(out)?;
    let mut text = csv_line(&spec.header());
    for r in &all {
        text.extend(csv_line(&r.fields()));
    }
    std::fs::write(&f, text).map_err(io(&f))?;
    write_histogram(out, &spec, &all)?;
    Ok((spec, all))
}

/// The state of one batch folder, read while its batch may still be running.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderStatus {
    /// The folder.
    pub dir: PathBuf,
    /// Its `batch.json`.
    pub spec: BatchSpec,
    /// Complete rows in its `runs.csv` (0 before the first run finished).
    pub rows: u64,
    /// Rows with status ok.
    pub ok: u64,
    /// Rows the folder has when its batch is complete ([`BatchSpec::len`]).
    pub expected: u64,
}

/// What [`status`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStatus {
    /// The batch folders found, by shard index.
    pub folders: Vec<FolderStatus>,
    /// Shard indices (1-based) of the batch's `K` shards that have no folder yet.
    pub not_started: Vec<u64>,
}

impl BatchStatus {
    /// Rows done over every folder.
    pub fn rows(&self) -> u64 { self.folders.iter().map(|f| f.rows).sum() }
    /// Rows of the whole batch (`runs`).
    pub fn expected(&self) -> u64 { self.folders.first().map_or(0, |f| f.spec.runs) }
    /// Whether every shard folder exists and holds all its rows.
    pub fn complete(&self) -> bool { self.not_started.is_empty() && self.folders.iter().all(|f| f.rows == f.expected) }
}

/// Batch folders named by `dirs`: a folder holding a `batch.json`, else its subfolders that do.
fn batch_folders(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, BatchError> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join(BATCH_JSON).is_file() {
            out.push(d.clone());
            continue;
        }
        let mut sub: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(io(d))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join(BATCH_JSON).is_file())
            .collect();
        if sub.is_empty() {
            return Err(BatchError::Usage(format!("{}: no batch folder (with a {BATCH_JSON}) there or in its subfolders", d.display())));
        }
        sub.sort();
        out.extend(sub);
    }
    Ok(out)
}

/// Rows done per folder of one batch (`dirs`: batch folders, or folders holding shard folders),
/// read from their `runs.csv` while the batches run (a partial last line is not counted). The
/// folders must hold shards of the same batch, each shard once (an unsharded folder next to
/// shard folders, i.e. their merge, is left out); the batch's shards without a folder are listed.
pub fn status(dirs: &[PathBuf]) -> Result<BatchStatus, BatchError> {
    let mut folders = Vec::new();
    for dir in batch_folders(dirs)? {
        let spec = BatchSpec::read(&dir)?;
        let f = dir.join(RUNS_CSV);
        let rows = if f.exists() { read_runs(&f, &spec)?.0 } else { Vec::new() };
        let expected = spec.len();
        folders.push(FolderStatus { dir, rows: rows.len() as u64, ok: rows.iter().filter(|r| r.ok).count() as u64, expected, spec });
    }
    // A merged folder next to the shards (OUT/merged of scripts/slurm) holds the same rows again.
    if folders.iter().any(|f| f.spec.shard.is_some()) {
        folders.retain(|f| f.spec.shard.is_some());
    }
    let first = &folders[0];
    for f in &folders[1..] {
        if !f.spec.same_batch(&first.spec) {
            return Err(BatchError::Usage(format!(
                "batch-status: {} holds another batch than {} ({})",
                f.dir.display(),
                first.dir.display(),
                diff(&first.spec, &f.spec)
            )));
        }
    }
    let shard = first.spec.shard;
    folders.sort_by_key(|f| f.spec.shard.map_or(0, |s| s.index));
    for w in folders.windows(2) {
        if w[0].spec.shard.is_some() && w[0].spec.shard == w[1].spec.shard {
            return Err(BatchError::Usage(format!(
                "batch-status: {} and {} hold the same shard {}",
                w[0].dir.display(),
                w[1].dir.display(),
                w[0].spec.shard.map_or(String::new(), |s| s.to_string())
            )));
        }
    }
    let not_started = match shard {
        Some(s) => (1..=s.count).filter(|i| !folders.iter().any(|f| f.spec.shard.is_some_and(|t| t.index == *i))).collect(),
        None => Vec::new(),
    };
    Ok(BatchStatus { folders, not_started })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Scenario {
        let mut s = Scenario::default();
        for id in ["a", "b"] {
            s.vehicles.push(crate::config::VehicleSpec {
                id: id.into(),
                approach: crate::core::settings::Approach::West,
                turn: crate::core::settings::Turn::Straight,
                lane: 0,
                start_offset_m: crate::core::units::Meters(0.5),
                depart_s: Default::default(),
                depart_speed_mps: Default::default(),
                alpha: 0.0,
                beta: 1.0,
                vtype: "car".into(),
            });
        }
        s
    }

    #[test]
    fn draws_depend_on_seed_and_id_only() {
        let n = Noise::new(0.5, 0.5).unwrap();
        let b = base();
        assert_eq!(draw(&b, 7, 3, n), draw(&b, 7, 3, n));
        assert_ne!(draw(&b, 7, 3, n), draw(&b, 7, 4, n));
        assert_ne!(draw(&b, 8, 3, n), draw(&b, 7, 3, n));
        for i in 0..500 {
            let d = draw(&b, 1, i, n);
            assert!(d.prefs.iter().all(|p| p.beta >= 0.0 && p.alpha.is_finite()));
            assert!(d.seed < (1 << 31));
        }
        let zero = draw(&b, 1, 0, Noise::new(0.0, 0.0).unwrap());
        assert!(zero.prefs.iter().all(|p| p.alpha == 0.0 && p.beta == 1.0));
    }

    #[test]
    fn noise_has_the_asked_spread() {
        let b = base();
        let n = Noise::new(0.5, 0.0).unwrap();
        let xs: Vec<f64> = (0..4000).map(|i| draw(&b, 3, i, n).prefs[0].alpha).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(m.abs() < 0.03 && (sd - 0.5).abs() < 0.03, "mean {m} sd {sd}");
    }

    #[test]
    fn shards_partition_the_ids() {
        let s: Shard = "2/3".parse().unwrap();
        assert_eq!((0..9).filter(|i| s.contains(*i)).collect::<Vec<_>>(), vec![1, 4, 7]);
        for bad in ["0/2", "3/2", "1/0", "x", "1/2/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn shard_ids_are_computed_not_listed() {
        let opts = |runs: u64, shard: Option<Shard>| BatchOptions {
            scenario: PathBuf::from("x.toml"),
            runs,
            noise: Noise::new(0.5, 0.5).unwrap(),
            method: MethodId::Ce,
            seed: 1,
            jobs: 1,
            out: PathBuf::from("unused"),
            resume: false,
            shard,
            no_safety_layer: false,
            no_guard: false,
            keep_runs: false,
            interrupt: None,
        };
        let b = base();
        for runs in [1u64, 2, 7, 8, 9] {
            for k in 1..=5u64 {
                for i in 1..=k {
                    let spec = spec_for(&opts(runs, Some(Shard { index: i, count: k })), &b);
                    let brute: Vec<u64> = (0..runs).filter(|id| id % k == i - 1).collect();
                    assert_eq!(spec.ids().collect::<Vec<_>>(), brute, "{runs} runs, shard {i}/{k}");
                    assert_eq!(spec.len(), brute.len() as u64);
                    assert_eq!(spec.nth_id(spec.len()), None);
                    assert!((0..runs + 3).all(|id| spec.contains(id) == brute.contains(&id)));
                }
            }
        }
        // The bound: MAX_RUNS passes the check, one more does not, and neither builds an id list.
        assert!(opts(MAX_RUNS, None).validate().is_ok());
        for bad in [0, MAX_RUNS + 1, u64::MAX] {
            let e = opts(bad, None).validate().unwrap_err().to_string();
            assert!(e.starts_with(&format!("--runs {bad}: must be in 1..={MAX_RUNS}")), "{e}");
        }
        let big = spec_for(&opts(MAX_RUNS, Some(Shard { index: 3, count: 4 })), &b);
        assert_eq!((big.len(), big.nth_id(big.len() - 1)), (MAX_RUNS / 4, Some(MAX_RUNS - 2)));
    }

    #[test]
    fn spec_diff_names_the_changed_scenario_content() {
        let opts = BatchOptions {
            scenario: PathBuf::from("s.toml"),
            runs: 4,
            noise: Noise::new(0.5, 0.5).unwrap(),
            method: MethodId::Ce,
            seed: 1,
            jobs: 1,
            out: PathBuf::from("unused"),
            resume: false,
            shard: None,
            no_safety_layer: false,
            no_guard: false,
            keep_runs: false,
            interrupt: None,
        };
        let a = BatchSpec { scenario_sha1: "a".repeat(40), net_sha1: "c".repeat(40), ..spec_for(&opts, &base()) };
        let b = BatchSpec { scenario_sha1: "b".repeat(40), ..a.clone() };
        assert!(!a.same_batch(&b));
        assert_eq!(diff(&a, &b), "scenario file s.toml changed: content SHA-1 aaaaaaaaaaaa there, bbbbbbbbbbbb here");
        let old = BatchSpec { scenario_sha1: String::new(), ..a.clone() };
        assert!(diff(&old, &a).contains("not recorded there"));
        let v = BatchSpec { ceim_version: "9.9.9".into(), ..a.clone() };
        assert_eq!(diff(&v, &a), format!("ceim version 9.9.9 there, {} here", env!("CARGO_PKG_VERSION")));
        assert!(a.same_batch(&BatchSpec { shard: Some(Shard { index: 1, count: 2 }), ..a.clone() }));
    }

    #[test]
    fn record_round_trips_through_csv() {
        let r = RunRecord {
            run_id: 4,
            seed: 123,
            method: "ce".into(),
            ok: false,
            t_total_s: Some(6.25),
            d_min_m: None,
            brakes_total: Some(3),
            collisions: 1,
            overlaps: 0,
            planner_capacity_hz: 12.5,
            wall_s: 0.1 + 0.2,
            guard: false,
            guard_interventions: 7,
            deadlock_breaks: 1,
            max_jerk_mps3: 0.0,
            vehicles: vec![VehicleRecord { alpha: -0.1, beta: 1.0000000000000002, brakes: Some(1) }, VehicleRecord { alpha: 0.0, beta: 0.5, brakes: None }],
            message: "sumo_died: x, \"y\"\nlast line".into(),
        };
        let line = csv_line(&r.fields());
        assert_eq!(line.iter().filter(|b| **b == b'\n').count(), 1);
        let mut rd = csv::ReaderBuilder::new().has_headers(false).from_reader(&line[..]);
        let rec = rd.records().next().unwrap().unwrap();
        let back = RunRecord::parse(&rec, 2).unwrap();
        assert_eq!(back.message, "sumo_died: x, \"y\" | last line");
        assert_eq!(RunRecord { message: back.message.clone(), ..r }, back);
    }

    #[test]
    fn finished_runs_file_is_in_run_id_order() {
        let dir = std::env::temp_dir().join(format!("ceim-batch-sorted-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let b = base();
        let opts = BatchOptions {
            scenario: PathBuf::from("x.toml"),
            runs: 3,
            noise: Noise::new(0.5, 0.5).unwrap(),
            method: MethodId::Ce,
            seed: 1,
            jobs: 2,
            out: dir.clone(),
            resume: false,
            shard: None,
            no_safety_layer: false,
            no_guard: false,
            keep_runs: false,
            interrupt: None,
        };
        let spec = spec_for(&opts, &b);
        let (mut f, _) = RunsFile::open(&dir, &spec, false).unwrap();
        let rec = |id: u64| RunRecord {
            run_id: id,
            seed: id,
            method: "ce".into(),
            ok: true,
            t_total_s: Some(1.0),
            d_min_m: Some(0.5),
            brakes_total: Some(0),
            collisions: 0,
            overlaps: 0,
            planner_capacity_hz: 1.0,
            wall_s: 1.0,
            guard: true,
            guard_interventions: 0,
            deadlock_breaks: 0,
            max_jerk_mps3: 0.0,
            vehicles: vec![VehicleRecord { alpha: 0.0, beta: 1.0, brakes: Some(0) }; 2],
            message: String::new(),
        };
        // Completion order of two workers.
        let recs = [rec(2), rec(0), rec(1)];
        for r in &recs {
            f.append(r).unwrap();
        }
        f.finish_sorted(&spec, &recs).unwrap();
        let text = std::fs::read_to_string(dir.join(RUNS_CSV)).unwrap();
        let ids: Vec<&str> = text.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
        assert_eq!(ids, ["0", "1", "2"]);
        let (rows, _) = read_runs(&dir.join(RUNS_CSV), &spec).unwrap();
        assert_eq!(rows, [rec(0), rec(1), rec(2)]);
        assert!(!dir.join("runs.csv.tmp").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn histogram_shares() {
        let mk = |b: u32, ok: bool| RunRecord {
            run_id: 0,
            seed: 0,
            method: "ce".into(),
            ok,
            t_total_s: None,
            d_min_m: None,
            brakes_total: Some(b),
            collisions: 0,
            overlaps: 0,
            planner_capacity_hz: 0.0,
            wall_s: 0.0,
            guard: true,
            guard_interventions: 0,
            deadlock_breaks: 0,
            max_jerk_mps3: 0.0,
            vehicles: vec![],
            message: String::new(),
        };
        let rs = vec![mk(0, true), mk(1, true), mk(2, true), mk(5, true), mk(0, false)];
        let h = Histogram::of(&rs);
        assert_eq!(h.counts, vec![1, 1, 1, 0, 0, 1]);
        assert_eq!(h.shares(), [0.25, 0.5, 0.25]);
    }
}
