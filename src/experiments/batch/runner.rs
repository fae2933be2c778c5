//! Running a batch: worker threads, one SUMO each, rows appended as runs finish.

use super::*;
use crate::config::Scenario;
use crate::report::output::RunStatus;
use crate::sumo::method::MethodId;
use crate::sumo::run::{run, RunOptions};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Instant;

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
    let mut rec = RunRecord::unfinished(spec, d);
    let file = match write_run_scenario(base, d, spec, dir) {
        Ok(file) => file,
        Err(m) => {
            rec.message = format!("setup_error: {m}");
            rec.wall_s = t0.elapsed().as_secs_f64();
            return Some(rec);
        }
    };
    let opts = RunOptions {
        scenario: file,
        method: spec.method,
        seed: Some(d.seed),
        out: dir.to_path_buf(),
        gui: false,
        gui_delay_ms: None,
        interrupt,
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
        Ok(Ok(s)) if s.status == RunStatus::Interrupted => return None,
        Ok(Ok(s)) => rec.record_summary(&s, spec),
    }
    Some(rec)
}

/// Writes the draw's scenario into `dir` (created) as `scenario.toml`; returns the file.
fn write_run_scenario(base: &Scenario, d: &Draw, spec: &BatchSpec, dir: &Path) -> Result<PathBuf, String> {
    let scen = run_scenario(base, d, spec.safety_layer, spec.guard);
    let file = dir.join("scenario.toml");
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let text = toml::to_string(&scen).map_err(|e| format!("scenario to TOML: {e}"))?;
    std::fs::write(&file, text).map_err(|e| format!("{}: {e}", file.display()))?;
    Ok(file)
}

impl RunRecord {
    /// The row of draw `d` before its run: its inputs, not ok, no results.
    fn unfinished(spec: &BatchSpec, d: &Draw) -> RunRecord {
        RunRecord {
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
        }
    }

    /// The results of a finished run, from its summary.
    fn record_summary(&mut self, s: &crate::report::output::Summary, spec: &BatchSpec) {
        self.ok = s.status.is_ok();
        if !self.ok {
            self.message = format!("{}: {}", s.status.name(), s.message.as_deref().unwrap_or(""));
        }
        self.t_total_s = s.t_total_s;
        self.d_min_m = s.d_min_m;
        self.collisions = s.collisions as u64;
        self.overlaps = s.overlaps as u64;
        self.planner_capacity_hz = s.planner_capacity_hz;
        self.guard_interventions = s.guard_interventions;
        self.deadlock_breaks = s.deadlock_breaks;
        self.max_jerk_mps3 = s.max_jerk_mps3;
        for (vr, id) in self.vehicles.iter_mut().zip(&spec.vehicles) {
            vr.brakes = s.vehicles.iter().find(|v| &v.id == id).map(|v| v.brakes);
        }
        if !s.vehicles.is_empty() {
            self.brakes_total = Some(self.vehicles.iter().filter_map(|v| v.brakes).sum());
        }
    }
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
/// Stages: load the scenario and the batch's spec, open `runs.csv` (resumed rows), run the
/// remaining ids on worker threads while appending their rows, sort the file.
pub fn run_batch(opts: &BatchOptions, mut progress: impl FnMut(&Progress)) -> Result<BatchOutcome, BatchError> {
    let t0 = Instant::now();
    opts.validate()?;
    let (spec, base) = load_batch(opts)?;
    let (mut runs_file, done) = RunsFile::open(&opts.out, &spec, opts.resume)?;
    let total = spec.len();
    let resumed = done.len() as u64;
    let todo_n = total - resumed;
    let workers = Workers {
        spec: &spec,
        base: &base,
        done_ids: done.iter().map(|r| r.run_id).collect(),
        next: AtomicU64::new(0),
        work: if opts.keep_runs { opts.out.join("runs") } else { opts.out.join(".work") },
        stop: opts.interrupt.clone().unwrap_or_else(|| Arc::new(AtomicBool::new(false))),
        opts,
    };
    let mut records = done;
    let mut written = 0u64;
    let mut write_err: Option<BatchError> = None;
    let (tx, rx) = mpsc::channel::<RunRecord>();
    std::thread::scope(|sc| {
        for _ in 0..(opts.jobs as u64).min(todo_n.max(1)) {
            let tx = tx.clone();
            let workers = &workers;
            sc.spawn(move || workers.work(tx));
        }
        drop(tx);
        for r in rx {
            if write_err.is_some() {
                continue;
            }
            if let Err(e) = runs_file.append(&r) {
                // Cannot record results: stop the workers.
                workers.stop.store(true, Ordering::SeqCst);
                write_err = Some(e);
                continue;
            }
            written += 1;
            progress(&Progress { done: resumed + written, total, done_now: written, todo_now: todo_n, elapsed_s: t0.elapsed().as_secs_f64(), record: &r });
            records.push(r);
        }
    });
    if !opts.keep_runs {
        let _ = std::fs::remove_dir(&workers.work);
    }
    if let Some(e) = write_err {
        return Err(e);
    }
    records.sort_by_key(|r| r.run_id);
    runs_file.finish_sorted(&spec, &records)?;
    let interrupted = (records.len() as u64) < total;
    Ok(BatchOutcome { spec, records, resumed, written, interrupted, wall_s: t0.elapsed().as_secs_f64() })
}

/// The batch's spec (with the SHA-1 of the scenario file and of its net) and its base scenario,
/// whose net path is made absolute (the per-run scenario files live elsewhere).
fn load_batch(opts: &BatchOptions) -> Result<(BatchSpec, Scenario), BatchError> {
    // Hash the file before loading it: an edit in between makes the hash (not the rows) stale,
    // which the next --resume then refuses.
    let scenario_sha1 = file_sha1(&opts.scenario)?;
    let mut base = Scenario::load(&opts.scenario)?;
    let net = std::fs::canonicalize(&base.sumo.net).map_err(|source| BatchError::Io { file: base.sumo.net.clone(), source })?;
    let net_sha1 = file_sha1(&net)?;
    base.sumo.net = net;
    let spec = BatchSpec { scenario_sha1, net_sha1, ..spec_for(opts, &base) };
    Ok((spec, base))
}

/// What the worker threads share.
struct Workers<'a> {
    opts: &'a BatchOptions,
    spec: &'a BatchSpec,
    base: &'a Scenario,
    /// Ids with a row already (resumed).
    done_ids: BTreeSet<u64>,
    /// The next index into the batch's ids.
    next: AtomicU64,
    /// Where the runs' folders go.
    work: PathBuf,
    stop: Arc<AtomicBool>,
}

impl Workers<'_> {
    /// One worker: takes the next id not done, runs its draw, sends the row; until the ids run
    /// out, a stop, or an interrupted run.
    fn work(&self, tx: mpsc::Sender<RunRecord>) {
        while !self.stop.load(Ordering::SeqCst) {
            // Ids are handed out one by one (no list of the batch's ids is built).
            let k = self.next.fetch_add(1, Ordering::SeqCst);
            let Some(id) = self.spec.nth_id(k) else { break };
            if self.done_ids.contains(&id) {
                continue;
            }
            let d = draw(self.base, self.opts.seed, id, self.opts.noise);
            let dir = self.work.join(id.to_string());
            let rec = run_draw(self.spec, self.base, &d, &dir, Some(self.stop.clone()));
            if !self.opts.keep_runs {
                let _ = std::fs::remove_dir_all(&dir);
            }
            // interrupted, or the collector is gone
            if rec.is_none_or(|r| tx.send(r).is_err()) {
                break;
            }
        }
    }
}
