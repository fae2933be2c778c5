//! `ceim batch SCENARIO.toml --runs N [--sigma-alpha A] [--sigma-beta B] [--method M] [--seed S]
//! [--jobs J] [--out DIR] [--resume] [--shard I/K] [--no-safety-layer] [--no-guard] [--keep-runs]
//! [--emit-sbatch K]`:
//! a Monte Carlo batch over preference noise (see `ceim::experiments::batch`). Writes `DIR/runs.csv`,
//! `DIR/batch.json`, `DIR/histogram.csv` and `DIR/histogram.svg`; prints a summary. Exit code 1
//! when every run of the folder failed, 130 when interrupted.

use ceim::experiments::batch::{run_batch, summary_text, write_histogram, BatchOptions, Noise, Progress, Shard};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ceim batch`.
#[derive(clap::Args)]
pub struct Args {
    /// The scenario file (TOML); its vehicles' alpha/beta are the means of the noise.
    scenario: PathBuf,
    /// Number of runs of the whole batch (ids 0..N, all shards together), 1..=10000000
    /// (`ceim::experiments::batch::MAX_RUNS`).
    #[arg(long)]
    runs: u64,
    /// Standard deviation of the Gaussian noise on each vehicle's alpha (dimensionless).
    #[arg(long, default_value_t = 0.5)]
    sigma_alpha: f64,
    /// Standard deviation of the Gaussian noise on each vehicle's beta (dimensionless; a negative
    /// draw is reflected: beta = |beta0 + noise|).
    #[arg(long, default_value_t = 0.5)]
    sigma_beta: f64,
    /// Planning method.
    #[arg(long, value_enum, default_value_t = crate::Method::Ce)]
    method: crate::Method,
    /// Batch seed S: run i's noise and SUMO/planner seed derive from (S, i) only.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads, one SUMO each (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Result folder (default: results/batch-<scenario file name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the batch in the result folder: skip the run ids already in runs.csv.
    #[arg(long)]
    resume: bool,
    /// Run only every K-th run id, starting at I-1 (1-based I, e.g. 2/4); join with `ceim merge`.
    #[arg(long)]
    shard: Option<String>,
    /// Switch the planner's safety layer off (the paper's independent sampling).
    #[arg(long)]
    no_safety_layer: bool,
    /// Switch the controller's safety guard and deadlock breaker off (every method executes its
    /// own plan as is, so its own safety is measured; with --no-safety-layer: the paper's own risk).
    #[arg(long)]
    no_guard: bool,
    /// Keep each run's result folder in DIR/runs/<id>/ (default: temporary, removed).
    #[arg(long)]
    keep_runs: bool,
    /// Run nothing: print a bash script that submits this batch to Slurm as a job array of K
    /// shards (scripts/slurm/ceim-batch.sbatch, --cpus-per-task = --jobs, default 1) and its merge
    /// (afterok), job logs in DIR/logs/ (docs/cluster.md). Run from the ceim checkout.
    #[arg(long, value_name = "K", conflicts_with_all = ["shard", "resume"])]
    emit_sbatch: Option<u64>,
}

/// A word quoted for bash (single quotes).
fn sh(word: &str) -> String {
    if !word.is_empty() && word.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+".contains(&b)) {
        return word.to_string();
    }
    format!("'{}'", word.replace('\'', "'\\''"))
}

/// The submit script of `--emit-sbatch K`.
fn sbatch_script(jobs: Option<usize>, opts: &BatchOptions, k: u64) -> anyhow::Result<String> {
    let repo = std::env::current_dir()?;
    for f in ["scripts/slurm/ceim-batch.sbatch", "scripts/slurm/ceim-merge.sbatch"] {
        if !repo.join(f).is_file() {
            anyhow::bail!("--emit-sbatch: no {f} in {}: run it from the ceim checkout", repo.display());
        }
    }
    if k == 0 || k > opts.runs {
        anyhow::bail!("--emit-sbatch {k}: the number of shards must be in 1..={} (--runs)", opts.runs);
    }
    // Fail now, not on the cluster, when the scenario does not load.
    ceim::config::Scenario::load(&opts.scenario)?;
    let cpus = jobs.unwrap_or(1);
    let mut batch_args: Vec<String> = vec![
        opts.scenario.display().to_string(),
        "--runs".into(),
        opts.runs.to_string(),
        "--seed".into(),
        opts.seed.to_string(),
        "--sigma-alpha".into(),
        opts.noise.sigma_alpha.to_string(),
        "--sigma-beta".into(),
        opts.noise.sigma_beta.to_string(),
        "--method".into(),
        opts.method.name().to_string(),
    ];
    for (on, flag) in [(opts.no_safety_layer, "--no-safety-layer"), (opts.no_guard, "--no-guard"), (opts.keep_runs, "--keep-runs")] {
        if on {
            batch_args.push(flag.into());
        }
    }
    let out = opts.out.display().to_string();
    let logs = format!("{out}/logs");
    let args: Vec<String> = batch_args.iter().map(|w| sh(w)).collect();
    let invoked: Vec<String> = std::env::args().map(|w| sh(&w)).collect();
    Ok(format!(
        r#"#!/usr/bin/env bash
# Submits one ceim batch to Slurm: a job array of {k} shards and the merge of their folders, which
# starts when every shard succeeded (docs/cluster.md). Written by ceim {version}:
#   {invoked}
# Run it on the login node: bash THIS_FILE [sbatch options for every job, e.g. --time=02:00:00
# --partition=NAME]. Shard I writes {out}/shard-I-of-{k}/, the merge {out}/merged/, the jobs'
# logs go to {logs}/. A failed shard I: submit it again alone with the same arguments,
#   sbatch --array=I --cpus-per-task={cpus} {output_q} scripts/slurm/ceim-batch.sbatch {k} {out_q} {args}
# (it resumes its folder), and then the merge as below.
set -euo pipefail
cd {repo}
mkdir -p {logs_q}
jid=$(sbatch --parsable --array=1-{k} --cpus-per-task={cpus} --output={logs_q}/%x-%A_%a.out "$@" \
    scripts/slurm/ceim-batch.sbatch {k} {out_q} {args})
jid=${{jid%%;*}}
mjid=$(sbatch --parsable --dependency=afterok:"$jid" --output={logs_q}/%x-%j.out "$@" \
    scripts/slurm/ceim-merge.sbatch {k} {out_q})
mjid=${{mjid%%;*}}
echo "array job $jid ({k} shards), merge job $mjid"
echo "progress: {ceim} batch-status {out_q}; merged rows: {out_q}/merged/runs.csv"
"#,
        version = env!("CARGO_PKG_VERSION"),
        invoked = invoked.join(" "),
        repo = sh(&repo.display().to_string()),
        out_q = sh(&out),
        logs_q = sh(&logs),
        output_q = sh(&format!("--output={logs}/%x-%A_%a.out")),
        args = args.join(" "),
        ceim = "target/release/ceim",
    ))
}

fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 { format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60) } else { format!("{}:{:02}", s / 60, s % 60) }
}

/// One progress report: a redrawn bar on a terminal, a plain line otherwise.
fn report(p: &Progress, tty: bool) {
    let rate = p.done_now as f64 / p.elapsed_s.max(1e-9);
    let eta = (p.todo_now - p.done_now) as f64 / rate.max(1e-9);
    let r = p.record;
    let what = if r.ok {
        format!("ok, brakes {}, d_min {} m", r.brakes_total.unwrap_or(0), r.d_min_m.map_or("-".into(), |d| format!("{d:.3}")))
    } else {
        format!("error: {}", r.message.chars().take(80).collect::<String>())
    };
    let mut err = std::io::stderr().lock();
    if tty {
        let width = 30usize;
        let fill = ((p.done as f64 / p.total.max(1) as f64) * width as f64).round() as usize;
        let _ = write!(
            err,
            "\r\x1b[2K[{}{}] {}/{}  {:.1} runs/min  ETA {}  (run {}: {})",
            "#".repeat(fill.min(width)),
            ".".repeat(width - fill.min(width)),
            p.done,
            p.total,
            60.0 * rate,
            hms(eta),
            r.run_id,
            what.chars().take(40).collect::<String>()
        );
        if p.done_now == p.todo_now {
            let _ = writeln!(err);
        }
    } else {
        let _ = writeln!(err, "run {} ({}/{}): {}  [{:.1} runs/min, ETA {}]", r.run_id, p.done, p.total, what, 60.0 * rate, hms(eta));
    }
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let shard: Option<Shard> = a.shard.as_deref().map(str::parse).transpose()?;
    let jobs_arg = a.jobs;
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a.scenario.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "batch".into());
        PathBuf::from("results").join(format!("batch-{stem}"))
    });
    // First Ctrl-C: start no new run, stop the running ones (they write no row; --resume redoes
    // them); second: kill every SUMO now and exit.
    let interrupt = ceim::sumo::launch::interrupt_flag(Some("ceim batch: interrupted; finishing (Ctrl-C again to kill SUMO now)"))?;
    let opts = BatchOptions {
        scenario: a.scenario,
        runs: a.runs,
        noise: Noise::new(a.sigma_alpha, a.sigma_beta)?,
        method: a.method,
        seed: a.seed,
        jobs,
        out: out.clone(),
        resume: a.resume,
        shard,
        no_safety_layer: a.no_safety_layer,
        no_guard: a.no_guard,
        keep_runs: a.keep_runs,
        interrupt: Some(interrupt),
    };
    opts.validate()?;
    if let Some(k) = a.emit_sbatch {
        print!("{}", sbatch_script(jobs_arg, &opts, k)?);
        return Ok(ExitCode::SUCCESS);
    }
    let tty = std::io::stderr().is_terminal();
    eprintln!(
        "ceim batch: {} runs{} with --jobs {jobs} into {}",
        opts.runs,
        shard.map_or(String::new(), |s| format!(" (shard {s})")),
        out.display()
    );
    let o = run_batch(&opts, |p| report(p, tty))?;
    write_histogram(&out, &o.spec, &o.records)?;
    print!("{}", summary_text(&o.spec, &o.records));
    let rate = if o.wall_s > 0.0 { 60.0 * o.written as f64 / o.wall_s } else { 0.0 };
    println!(
        "this invocation: {} runs in {:.1} s wall with --jobs {jobs} ({:.1} runs/min){} -> {}",
        o.written,
        o.wall_s,
        rate,
        if o.resumed > 0 { format!(", {} resumed rows kept", o.resumed) } else { String::new() },
        out.display()
    );
    if o.interrupted {
        eprintln!("ceim batch: interrupted with {} of {} rows; continue with --resume", o.records.len(), o.spec.len());
        return Ok(ExitCode::from(130));
    }
    if let Some(first) = o.records.first().filter(|_| o.records.iter().all(|r| !r.ok)) {
        // Nothing to learn from such a batch (a broken scenario or SUMO): say so, fail.
        eprintln!("ceim batch: all {} runs failed (run {}: {})", o.records.len(), first.run_id, first.message);
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
