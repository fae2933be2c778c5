//! `ceim bench [--json] [--only SECTIONS] [--write-dense DIR] [--write-stages DIR] [--clock wall|cpu]
//! [--vehicles N,..] [--trajectories K,..]`: three sections (`--clock cpu` times with this thread's
//! CPU time instead of the wall clock; `--vehicles` and `--trajectories` keep only those
//! configurations of `stages` and `dense`, e.g. the 4-vehicle cycle of issue 14 or one instance to
//! profile).
//!
//! * `stages`: medians and 95th/99th percentiles of the planner's stages (library, risk map, CE
//!   solve, sampling, whole cycle) on synthetic crossroad snapshots (`Snapshot::synthetic`:
//!   vehicles on all four approaches) at 2, 4, 8 and 16 vehicles with 13 (m = 2, N = 6) and 89
//!   (m = 2, N = 10) trajectories each, lab-scale geometry. Stage times come from the planner's
//!   own per-stage timings of `Planner::step` with an `Instant` clock; `cycle` is the whole step
//!   (refinement included), `core` the cycle without refinement (library + risk + CE + sampling).
//! * `dense`: the CE solver alone (no budget) on dense generated instances (`ce::gen`, `s` in
//!   metres so the CE constraints bind) at 8, 16 and 32 vehicles × 13, 34 and 89 trajectories
//!   (stage `ce_dense`), each solved repeatedly; the row also gives the objective and status.
//!   `--write-dense DIR` writes those instances as `ce-instance/1` files (`metres_n{N}_k{K}.json`)
//!   for `scripts/ce-solver`, which solves the same files with Ipopt.
//! * `road`: planning cycles at road scale with the CE work budget on (`[planner] ce_budget` of
//!   `scenarios/road/burst-32.toml`, default settings otherwise as in that file): 16 vehicles (the
//!   first 4 of each approach's queue) and 32; every cycle plans a different state (each
//!   vehicle's offset and speed jittered by a seeded RNG, cycle `c` uses seed `c`), so the
//!   percentiles cover a spread of CE instances. Stages `road_cycle`, `road_ce` (the rows count
//!   the cycles whose CE stopped on its budget), `road_library`, `road_risk`, `road_sample`,
//!   `road_refine`; the `road_cycle` row also gives the mean time per stage over its slowest 5 %
//!   of cycles (`tail_ms`: what makes the tail). Targets (printed, not asserted): p99 of the
//!   cycle <= 20 ms at 16 vehicles and <= 50 ms at 32 (issue 17).

use crate::plan::InstantClock;
use anyhow::{Context, Result};
use ceim::config::Scenario;
use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeOptions, CeSolver, CeStatus};
use ceim::core::planner::{Plan, Planner, Snapshot, VehicleState};
use ceim::core::settings::{CrossroadGeometry, PlannerSettings};
use ceim::core::units::{Meters, MetersPerSecond, Seconds};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `ceim bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Print JSON rows `{stage, vehicles, trajectories, runs, median_ms, p95_ms, p99_ms, ...}`.
    #[arg(long)]
    json: bool,
    /// Time budget per configuration, in seconds.
    #[arg(long, default_value_t = 0.5)]
    budget_s: f64,
    /// Fewest cycles (or solves) per configuration (whatever the budget).
    #[arg(long, default_value_t = 5)]
    min_runs: usize,
    /// Sections to run, comma-separated: `stages`, `dense`, `road`.
    #[arg(long, default_value = "stages,dense,road")]
    only: String,
    /// Write the dense section's instances into this folder (`metres_n{N}_k{K}.json`).
    #[arg(long)]
    write_dense: Option<PathBuf>,
    /// Largest vehicle count of the dense section.
    #[arg(long, default_value_t = 32)]
    dense_max_vehicles: usize,
    /// Only these vehicle counts (comma-separated, e.g. `4` or `4,16`) in the `stages` and
    /// `dense` sections (all when absent).
    #[arg(long, value_delimiter = ',')]
    vehicles: Option<Vec<usize>>,
    /// Only these trajectory counts (comma-separated: 13, 89 in `stages`; 13, 34, 89 in `dense`).
    #[arg(long, value_delimiter = ',')]
    trajectories: Option<Vec<usize>>,
    /// Write the last CE instance of each `stages` configuration into this folder
    /// (`stages_n{N}_k{K}.json`, `ce-instance/1`; e.g. for `ceim solve-ce` or a profiler).
    #[arg(long)]
    write_stages: Option<PathBuf>,
    /// Clock of the timings: `wall` (elapsed time) or `cpu` (this thread's CPU time, less
    /// sensitive to other processes on a shared machine).
    #[arg(long, default_value = "wall")]
    clock: String,
    /// The road scenario of the `road` section.
    #[arg(long, default_value = "scenarios/road/burst-32.toml")]
    road_scenario: PathBuf,
}

#[derive(Serialize)]
struct Row {
    stage: &'static str,
    vehicles: usize,
    trajectories: usize,
    runs: usize,
    median_ms: f64,
    p95_ms: f64,
    p99_ms: f64,
    /// Instance name (dense section).
    #[serde(skip_serializing_if = "Option::is_none")]
    instance: Option<String>,
    /// CE objective (dense section) at the solver's result.
    #[serde(skip_serializing_if = "Option::is_none")]
    objective: Option<f64>,
    /// CE objective at `p0` (dense section).
    #[serde(skip_serializing_if = "Option::is_none")]
    objective_at_p0: Option<f64>,
    /// CE status (dense section).
    #[serde(skip_serializing_if = "Option::is_none")]
    status: Option<CeStatus>,
    /// Cycles whose CE stage stopped on its work budget (road section).
    #[serde(skip_serializing_if = "Option::is_none")]
    budget_cycles: Option<usize>,
    /// The p99 target of the row, in milliseconds (road section; printed, not asserted).
    #[serde(skip_serializing_if = "Option::is_none")]
    target_p99_ms: Option<f64>,
    /// Road section, `road_cycle` rows: mean milliseconds per stage (`library`, `risk`, `ce`,
    /// `sample`, `refine`, `other`) over the slowest 5 % of the cycles (at least 2), i.e. what
    /// makes the tail.
    #[serde(skip_serializing_if = "Option::is_none")]
    tail_ms: Option<std::collections::BTreeMap<&'static str, f64>>,
}

/// This thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`), in seconds.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; the clock id is a constant of the platform.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// The bench's clock: wall (`Instant`) or this thread's CPU time.
struct BenchClock {
    cpu: bool,
    wall: InstantClock,
    cpu0: f64,
}

impl BenchClock {
    fn new(kind: &str) -> Result<Self> {
        let cpu = match kind {
            "wall" => false,
            "cpu" => true,
            other => anyhow::bail!("--clock: {other:?}, expected wall or cpu"),
        };
        Ok(Self { cpu, wall: InstantClock::new(), cpu0: thread_cpu_s() })
    }
    fn secs(&self) -> f64 {
        if self.cpu {
            thread_cpu_s() - self.cpu0
        } else {
            ceim::core::planner::StageClock::now(&self.wall).0
        }
    }
}

impl ceim::core::planner::StageClock for BenchClock {
    fn now(&self) -> Seconds {
        Seconds(self.secs())
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    v[k]
}

fn row(stage: &'static str, vehicles: usize, trajectories: usize, mut v: Vec<f64>) -> Row {
    Row {
        stage,
        vehicles,
        trajectories,
        runs: v.len(),
        median_ms: quantile(&mut v, 0.5),
        p95_ms: quantile(&mut v, 0.95),
        p99_ms: quantile(&mut v, 0.99),
        instance: None,
        objective: None,
        objective_at_p0: None,
        status: None,
        budget_cycles: None,
        target_p99_ms: None,
        tail_ms: None,
    }
}

/// Keep going: at least `min_runs`, then until the time budget is spent (at most 5000).
fn more(n: usize, start: &Instant, args: &Args) -> bool {
    n < args.min_runs || (start.elapsed().as_secs_f64() < args.budget_s && n < 5000)
}

/// The configuration of `n` vehicles with `k` trajectories is selected by `--vehicles` and
/// `--trajectories`.
fn selected(args: &Args, n: usize, k: usize) -> bool {
    args.vehicles.as_ref().is_none_or(|v| v.contains(&n)) && args.trajectories.as_ref().is_none_or(|v| v.contains(&k))
}

fn stages(args: &Args, rows: &mut Vec<Row>) -> Result<()> {
    let geometry = CrossroadGeometry::default();
    if let Some(dir) = &args.write_stages {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    }
    for &(horizon, k) in &[(6u32, 13usize), (10, 89)] {
        for &n in &[2usize, 4, 8, 16] {
            if !selected(args, n, k) {
                continue;
            }
            let settings = PlannerSettings { m: 2, horizon_steps: horizon, ..PlannerSettings::default() };
            let snap = Snapshot::synthetic(&geometry, &settings, n)?;
            let mut planner = Planner::new(settings, geometry.clone())?.with_seed(1);
            let clock = BenchClock::new(&args.clock)?;
            planner.step(&snap, &clock)?;
            let mut plans: Vec<Plan> = Vec::new();
            let start = Instant::now();
            while more(plans.len(), &start, args) {
                plans.push(planner.step(&snap, &clock)?);
            }
            let stages: [(&'static str, fn(&Plan) -> f64); 7] = [
                ("library", |p| p.timings.library.0),
                ("risk", |p| p.timings.risk.0),
                ("ce", |p| p.timings.ce.0),
                ("sample", |p| p.timings.sample.0),
                ("refine", |p| p.timings.refine.0),
                ("core", |p| p.timings.cycle.0 - p.timings.refine.0),
                ("cycle", |p| p.timings.cycle.0),
            ];
            for (stage, f) in stages {
                rows.push(row(stage, n, k, plans.iter().map(|p| f(p) * 1e3).collect()));
            }
            if let (Some(dir), Some(inst)) = (&args.write_stages, planner.last_instance()) {
                let path = dir.join(format!("stages_n{n}_k{k}.json"));
                std::fs::write(&path, serde_json::to_string(inst)?).with_context(|| format!("{}", path.display()))?;
            }
        }
    }
    Ok(())
}

/// The dense instances: (name, vehicles, trajectories, params).
pub fn dense_cases(max_vehicles: usize) -> Vec<(String, usize, usize, GenParams)> {
    let mut v = Vec::new();
    for &n in &[8usize, 16, 32] {
        if n > max_vehicles {
            continue;
        }
        for &k in &[13usize, 34, 89] {
            let seed = 1000 + n as u64 * 10 + k as u64;
            v.push((format!("metres_n{n}_k{k}"), n, k, GenParams { vehicles: n, trajectories: k, regime: Regime::Metres, seed }));
        }
    }
    v
}

fn dense(args: &Args, rows: &mut Vec<Row>) -> Result<()> {
    if let Some(dir) = &args.write_dense {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    }
    let mut solver = CeSolver::new(CeOptions::default())?;
    let clock = BenchClock::new(&args.clock)?;
    for (name, n, k, params) in dense_cases(args.dense_max_vehicles) {
        if !selected(args, n, k) {
            continue;
        }
        let inst = generate(&params);
        if let Some(dir) = &args.write_dense {
            let path = dir.join(format!("{name}.json"));
            std::fs::write(&path, serde_json::to_string(&inst)?).with_context(|| format!("{}", path.display()))?;
        }
        let mut times = Vec::new();
        let mut last = None;
        let start = Instant::now();
        while more(times.len(), &start, args) {
            let t = clock.secs();
            let sol = solver.solve(&inst, None)?;
            times.push((clock.secs() - t) * 1e3);
            last = Some(sol);
        }
        let sol = last.context("no solve")?;
        let mut r = row("ce_dense", n, k, times);
        r.instance = Some(name);
        r.objective = Some(sol.objective);
        r.objective_at_p0 = Some(sol.objective_at_p0);
        r.status = Some(sol.status);
        rows.push(r);
    }
    Ok(())
}

fn road(args: &Args, rows: &mut Vec<Row>) -> Result<()> {
    let sc = Scenario::load(&args.road_scenario).with_context(|| format!("{}", args.road_scenario.display()))?;
    for &(n, target) in &[(16usize, 20.0), (32, 50.0)] {
        // The first n/4 vehicles of each approach's queue.
        let mut specs: Vec<_> = sc.vehicles.iter().collect();
        specs.sort_by(|a, b| (a.approach as u8, a.start_offset_m.0).partial_cmp(&(b.approach as u8, b.start_offset_m.0)).unwrap());
        let mut kept = Vec::new();
        let mut per: std::collections::BTreeMap<u8, usize> = Default::default();
        for v in specs {
            let c = per.entry(v.approach as u8).or_insert(0);
            if *c < n / 4 {
                *c += 1;
                kept.push(v);
            }
        }
        let mut planner = Planner::new(sc.planner.clone(), sc.geometry.clone())?.with_seed(1);
        let clock = BenchClock::new(&args.clock)?;
        let snapshot = |c: u64| -> Result<Snapshot> {
            let mut rng = ChaCha8Rng::seed_from_u64(c);
            let mut vehicles = Vec::with_capacity(kept.len());
            for v in &kept {
                let off = v.start_offset_m.0 + rng.random_range(-1.0..1.0);
                let speed = rng.random_range(0.0..6.0);
                vehicles.push(VehicleState::on_crossroad_route(
                    v.vehicle_id(),
                    &sc.geometry,
                    v.approach,
                    v.turn,
                    v.lane,
                    Meters(off),
                    MetersPerSecond(speed),
                    v.preference(),
                    sc.limits(v),
                )?);
            }
            Ok(Snapshot { time: Seconds::ZERO, vehicles })
        };
        planner.step(&snapshot(u64::MAX)?, &clock)?;
        let mut cycle = Vec::new();
        let mut ce = Vec::new();
        // Per cycle: library, risk, ce, sample, refine (ms).
        let mut parts: Vec<[f64; 5]> = Vec::new();
        let mut budget_cycles = 0usize;
        let start = Instant::now();
        let mut c = 0u64;
        while more(cycle.len(), &start, args) || cycle.len() < 100 {
            let snap = snapshot(c)?;
            c += 1;
            let plan = planner.step(&snap, &clock)?;
            cycle.push(plan.timings.cycle.0 * 1e3);
            ce.push(plan.timings.ce.0 * 1e3);
            let t = &plan.timings;
            parts.push([t.library.0 * 1e3, t.risk.0 * 1e3, t.ce.0 * 1e3, t.sample.0 * 1e3, t.refine.0 * 1e3]);
            budget_cycles += usize::from(plan.ce.status == CeStatus::Budget);
        }
        let k = planner.last_instance().map_or(0, |i| i.vehicles.iter().map(|v| v.p0.len()).max().unwrap_or(0));
        // The slowest 5 % of the cycles (at least 2): mean time per stage.
        let mut idx: Vec<usize> = (0..cycle.len()).collect();
        idx.sort_by(|&a, &b| cycle[b].total_cmp(&cycle[a]));
        let tail = &idx[..(cycle.len() / 20).max(2).min(cycle.len())];
        let names = ["library", "risk", "ce", "sample", "refine"];
        let mut tail_ms: std::collections::BTreeMap<&'static str, f64> = Default::default();
        for &c in tail {
            let mut known = 0.0;
            for (q, name) in names.iter().enumerate() {
                *tail_ms.entry(name).or_insert(0.0) += parts[c][q] / tail.len() as f64;
                known += parts[c][q];
            }
            *tail_ms.entry("other").or_insert(0.0) += (cycle[c] - known).max(0.0) / tail.len() as f64;
            *tail_ms.entry("cycle").or_insert(0.0) += cycle[c] / tail.len() as f64;
        }
        let stage_rows: Vec<(&'static str, Vec<f64>)> = vec![
            ("road_library", parts.iter().map(|p| p[0]).collect()),
            ("road_risk", parts.iter().map(|p| p[1]).collect()),
            ("road_sample", parts.iter().map(|p| p[3]).collect()),
            ("road_refine", parts.iter().map(|p| p[4]).collect()),
        ];
        let mut r = row("road_cycle", n, k, cycle);
        r.budget_cycles = Some(budget_cycles);
        r.target_p99_ms = Some(target);
        r.tail_ms = Some(tail_ms);
        rows.push(r);
        let mut r = row("road_ce", n, k, ce);
        r.budget_cycles = Some(budget_cycles);
        rows.push(r);
        for (stage, v) in stage_rows {
            rows.push(row(stage, n, k, v));
        }
    }
    Ok(())
}

/// Run `ceim bench`.
pub fn run(args: Args) -> Result<ExitCode> {
    let sections: Vec<&str> = args.only.split(',').map(str::trim).collect();
    if let Some(bad) = sections.iter().find(|s| !["stages", "dense", "road"].contains(s)) {
        anyhow::bail!("--only: unknown section {bad:?} (expected stages, dense, road)");
    }
    let mut rows = Vec::new();
    if sections.contains(&"stages") {
        stages(&args, &mut rows)?;
    }
    if sections.contains(&"dense") {
        dense(&args, &mut rows)?;
    }
    if rows.is_empty() && (args.vehicles.is_some() || args.trajectories.is_some()) && !sections.contains(&"road") {
        anyhow::bail!("--vehicles/--trajectories select no configuration (stages: 2, 4, 8, 16 vehicles x 13, 89; dense: 8, 16, 32 x 13, 34, 89)");
    }
    if sections.contains(&"road") {
        road(&args, &mut rows)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{:<10} {:>8} {:>12} {:>6} {:>11} {:>10} {:>10}  extra",
            "stage", "vehicles", "trajectories", "runs", "median_ms", "p95_ms", "p99_ms"
        );
        for r in &rows {
            let mut extra = String::new();
            if let (Some(f), Some(f0), Some(st)) = (r.objective, r.objective_at_p0, r.status) {
                extra = format!("objective {f:.6} (p0 {f0:.4}) {st:?}");
            }
            if let Some(b) = r.budget_cycles {
                extra = format!("budget stops {b}/{}", r.runs);
            }
            if let Some(t) = r.target_p99_ms {
                extra.push_str(&format!("; target p99 <= {t} ms: {}", if r.p99_ms <= t { "met" } else { "NOT met" }));
            }
            if let Some(tail) = &r.tail_ms {
                let parts: Vec<String> = tail.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
                extra.push_str(&format!("; slowest 5 % (ms): {}", parts.join(", ")));
            }
            println!(
                "{:<10} {:>8} {:>12} {:>6} {:>11.4} {:>10.4} {:>10.4}  {extra}",
                r.stage, r.vehicles, r.trajectories, r.runs, r.median_ms, r.p95_ms, r.p99_ms
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
