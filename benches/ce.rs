//! CE solve benchmark: medians at 2, 4, 8, 16 vehicles x 13 and 89 trajectories, both regimes
//! (generated instances, `ceim::core::ce::gen`).
//!
//! `cargo bench --bench ce` runs criterion and then prints a table of medians.
//! `CE_IPOPT=1 cargo bench --bench ce` instead runs `scripts/ipopt-reference` (needs casadi;
//! creates `.venv-ipopt`) on the same instances and prints the native and Ipopt medians side by
//! side with their ratio and objectives. `CE_BENCH_MAX_VEHICLES=4` and
//! `CE_BENCH_MAX_TRAJECTORIES=13` limit the sizes.
//!
//! Besides the generated instances, the rows `planner/NxK` are the planner's own instances (the
//! CE instance of one `Planner::step` on `Snapshot::synthetic`, lab geometry, default settings,
//! m = 2, N = 6 / 10), which are much more tightly coupled than the generator's.
//! `CE_BENCH_ONLY=planner/4x13` keeps only the named cases; `CE_BENCH_DUMP=DIR` writes every
//! case as `ce-instance/1` JSON into `DIR` and exits.

use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeInstance, CeOptions, CeSolver};
use ceim::core::planner::{Planner, Snapshot, StageClock};
use ceim::core::settings::{CrossroadGeometry, PlannerSettings};
use ceim::core::units::Seconds;
use criterion::{BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::{Duration, Instant};

fn cases() -> Vec<(String, CeInstance, usize, usize)> {
    let max_n: usize = std::env::var("CE_BENCH_MAX_VEHICLES").ok().and_then(|v| v.parse().ok()).unwrap_or(16);
    let max_k: usize = std::env::var("CE_BENCH_MAX_TRAJECTORIES").ok().and_then(|v| v.parse().ok()).unwrap_or(89);
    let mut v = Vec::new();
    for regime in [Regime::Cells, Regime::Metres] {
        for &k in &[13usize, 89] {
            for &n in &[2usize, 4, 8, 16] {
                if n > max_n || k > max_k {
                    continue;
                }
                let tag = if regime == Regime::Cells { "cells" } else { "metres" };
                let inst = generate(&GenParams { vehicles: n, trajectories: k, regime, seed: 1000 + n as u64 * 10 + k as u64 });
                v.push((format!("{tag}/{n}x{k}"), inst, n, k));
            }
        }
    }
    // The planner's own instances.
    let geometry = CrossroadGeometry::default();
    for &(horizon, k) in &[(6u32, 13usize), (10, 89)] {
        for &n in &[2usize, 4, 8, 16] {
            if n > max_n || k > max_k {
                continue;
            }
            let settings = PlannerSettings { m: 2, horizon_steps: horizon, ..PlannerSettings::default() };
            let snap = Snapshot::synthetic(&geometry, &settings, n).expect("synthetic snapshot");
            let mut planner = Planner::new(settings, geometry.clone()).expect("planner").with_seed(1);
            planner.step(&snap, &ZeroClock).expect("planner step");
            let inst = planner.last_instance().expect("a CE instance").clone();
            v.push((format!("planner/{n}x{k}"), inst, n, k));
        }
    }
    if let Ok(only) = std::env::var("CE_BENCH_ONLY") {
        let keep: Vec<&str> = only.split(',').collect();
        v.retain(|c| keep.contains(&c.0.as_str()));
    }
    v
}

/// A clock that always reads zero (the planner's stage timings are not used here).
struct ZeroClock;
impl StageClock for ZeroClock {
    fn now(&self) -> Seconds {
        Seconds(0.0)
    }
}

/// Median and p95 (ms) of `runs` solves, and the objective.
fn time_native(inst: &CeInstance, runs: usize) -> (f64, f64, f64) {
    let mut solver = CeSolver::new(CeOptions::default()).expect("options");
    let mut t = Vec::with_capacity(runs);
    let mut obj = 0.0;
    for _ in 0..runs {
        let s = Instant::now();
        let sol = solver.solve(black_box(inst), None).expect("valid instance");
        t.push(s.elapsed().as_secs_f64() * 1e3);
        obj = sol.objective;
    }
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[((t.len() as f64 * 0.95) as usize).min(t.len() - 1)], obj)
}

/// CPU time (user + system) of the calling thread in seconds, from `/proc/thread-self/stat`
/// (clock ticks of 10 ms); `None` off Linux.
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let f: Vec<&str> = s.rsplit(')').next()?.split_whitespace().collect();
    Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
}

/// Mean CPU ms per solve over repeated solves until at least 0.3 s of CPU time (the machine is
/// shared, so wall-clock medians include waiting; CPU time does not).
fn cpu_native(inst: &CeInstance) -> f64 {
    let mut solver = CeSolver::new(CeOptions::default()).expect("options");
    let Some(c0) = thread_cpu_seconds() else { return f64::NAN };
    let mut runs = 0usize;
    loop {
        solver.solve(black_box(inst), None).expect("valid instance");
        runs += 1;
        let c = thread_cpu_seconds().unwrap_or(c0) - c0;
        if c >= 0.3 || runs >= 20000 {
            return c * 1e3 / runs as f64;
        }
    }
}

fn runs_for(n: usize, k: usize) -> usize {
    match n * k {
        0..=60 => 51,
        61..=250 => 11,
        _ => 3,
    }
}

fn ipopt_compare() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/ipopt-reference");
    let dir = std::env::temp_dir().join(format!("ceim-ce-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    println!("{:<16} {:>12} {:>12} {:>8} {:>14} {:>14}", "instance", "native_ms", "ipopt_ms", "ratio", "native_obj", "ipopt_obj");
    for (name, inst, n, k) in cases() {
        let path = dir.join(format!("{}.json", name.replace('/', "_")));
        std::fs::write(&path, serde_json::to_string(&inst).expect("json")).expect("write");
        let runs = runs_for(n, k);
        let (med, _, obj) = time_native(&inst, runs);
        let out = std::process::Command::new(script).arg(&path).arg("--repeat").arg(runs.min(5).to_string()).output();
        let (ims, iobj) = match out {
            Ok(o) if o.status.success() => {
                let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
                (v["solve_seconds"].as_f64().unwrap_or(f64::NAN) * 1e3, v["objective"].as_f64().unwrap_or(f64::NAN))
            }
            Ok(o) => {
                eprintln!("ipopt-reference failed on {name}: {}", String::from_utf8_lossy(&o.stderr));
                (f64::NAN, f64::NAN)
            }
            Err(e) => {
                eprintln!("cannot run {script}: {e}");
                return;
            }
        };
        println!("{name:<16} {med:>12.3} {ims:>12.3} {:>8.1} {obj:>14.6} {iobj:>14.6}", ims / med);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    if std::env::var_os("CE_IPOPT").is_some() {
        ipopt_compare();
        return;
    }
    let cases = cases();
    if let Some(dir) = std::env::var_os("CE_BENCH_DUMP") {
        std::fs::create_dir_all(&dir).expect("dump dir");
        for (name, inst, _, _) in &cases {
            let path = std::path::Path::new(&dir).join(format!("{}.json", name.replace('/', "_")));
            std::fs::write(&path, serde_json::to_string(inst).expect("json")).expect("write");
        }
        return;
    }
    if let Ok(secs) = std::env::var("CE_BENCH_PROFILE") {
        // Solve the cases in a loop for a profiler (no criterion).
        let secs: f64 = secs.parse().unwrap_or(5.0);
        let start = Instant::now();
        let mut solver = CeSolver::new(CeOptions::default()).expect("options");
        while start.elapsed().as_secs_f64() < secs {
            for (_, inst, _, _) in &cases {
                black_box(solver.solve(black_box(inst), None).expect("valid instance"));
            }
        }
        return;
    }
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
        .configure_from_args();
    {
        let mut g = c.benchmark_group("ce_solve");
        for (name, inst, _, _) in &cases {
            let mut solver = CeSolver::new(CeOptions::default()).expect("options");
            g.bench_with_input(BenchmarkId::from_parameter(name), inst, |b, inst| {
                b.iter(|| solver.solve(black_box(inst), None).expect("valid instance"))
            });
        }
        g.finish();
    }
    c.final_summary();
    println!(
        "{:<8} {:<16} {:>8} {:>12} {:>6} {:>11} {:>11} {:>11}",
        "stage", "instance", "vehicles", "trajectories", "runs", "median_ms", "p95_ms", "cpu_mean_ms"
    );
    for (name, inst, n, k) in &cases {
        let runs = runs_for(*n, *k);
        let (med, p95, _) = time_native(inst, runs);
        let cpu = cpu_native(inst);
        println!("{:<8} {:<16} {:>8} {:>12} {:>6} {:>11.3} {:>11.3} {:>11.3}", "ce", name, n, k, runs, med, p95, cpu);
    }
}
