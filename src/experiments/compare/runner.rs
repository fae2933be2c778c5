//! `ceim compare`: every method on every scenario and seed, each run a full co-simulation
//! (`crate::sumo::run::run`) in its own folder `DIR/runs/<scenario>/<method>/seed-<s>`, then
//! `DIR/compare.csv`, `DIR/table.md` and the figures.
//!
//! Seeds: `K` seeds are the scenario's `seed`, `seed + 1`, …, `seed + K − 1`. Workers: `jobs`
//! threads take runs from a shared queue; each run launches its own SUMO on its own free TCP
//! port (`crate::sumo::launch`), so runs never share a simulator. Rows are written in the fixed
//! order (scenario, method, seed) whatever the completion order, so `--jobs 2` gives the same
//! file as `--jobs 1` apart from the timing column `planner_capacity_hz`.

use super::{figures, flows, summarize, table_md, CompareRow};
use crate::config::Scenario;
use crate::report::output::{read_csv, Summary, VehicleRow};
use crate::sumo::method::MethodId;
use crate::sumo::run::{run, RunOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// What to compare.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Scenario files.
    pub scenarios: Vec<PathBuf>,
    /// Methods, in table order.
    pub methods: Vec<MethodId>,
    /// Seeds per scenario and method.
    pub seeds: u32,
    /// Output folder.
    pub out: PathBuf,
    /// Worker threads (each with its own SUMO).
    pub jobs: usize,
    /// The command line, recorded in `table.md`.
    pub command: String,
    /// Set by Ctrl-C: the running runs stop, no new ones start.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Override of the scenarios' `[controller] guard` for every method (`None`: each
    /// scenario's; `--no-guard`: `Some(false)`, each method's own safety is measured).
    pub guard: Option<bool>,
}

/// Why the comparison could not be written.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A scenario file could not be loaded.
    #[error(transparent)]
    Scenario(#[from] crate::config::ConfigError),
    /// A file of the comparison could not be written.
    #[error("{file}: {message}")]
    Write {
        /// The file.
        file: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A run could not write its own result folder.
    #[error("run {0}: {1}")]
    Run(String, String),
}

/// One planned run.
#[derive(Debug, Clone)]
struct Job {
    scenario_file: PathBuf,
    scenario: String,
    method: MethodId,
    seed: u64,
    dir: PathBuf,
}

fn write(file: &Path, text: &str) -> Result<(), CompareError> {
    if let Some(d) = file.parent() {
        std::fs::create_dir_all(d).map_err(|e| CompareError::Write { file: d.to_path_buf(), message: e.to_string() })?;
    }
    std::fs::write(file, text).map_err(|e| CompareError::Write { file: file.to_path_buf(), message: e.to_string() })
}

/// Mean `timeLoss` over the vehicles of a SUMO tripinfo file (`None` if there is none).
pub fn mean_time_loss(tripinfo: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(tripinfo).ok()?;
    let mut reader = quick_xml::Reader::from_str(&text);
    let mut xs = Vec::new();
    loop {
        match reader.read_event() {
            Ok(quick_xml::events::Event::Start(e)) | Ok(quick_xml::events::Event::Empty(e)) => {
                if AsRef::<str>::as_ref(&e.name()) == "tripinfo" {
                    let v = e.attributes().flatten().find(|a| AsRef::<str>::as_ref(&a.key) == "timeLoss").and_then(|a| a.value.parse::<f64>().ok());
                    if let Some(v) = v {
                        xs.push(v);
                    }
                }
            }
            Ok(quick_xml::events::Event::Eof) | Err(_) => break,
            Ok(_) => {}
        }
    }
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The `compare.csv` row of a finished run.
pub fn row_of(summary: &Summary, scenario: &str, method: &str, seed: u64, dir: &Path) -> CompareRow {
    let status = summary.status.name().to_string();
    CompareRow {
        scenario: scenario.to_string(),
        method: method.to_string(),
        seed,
        status,
        t_total_s: summary.t_total_s,
        d_min_m: summary.d_min_m,
        brakes_total: summary.vehicles.iter().map(|v| v.brakes).sum(),
        collisions: summary.collisions as u32,
        planning_hz: summary.planner_capacity_hz,
        mean_delay_s: mean_time_loss(&dir.join("sumo").join("tripinfo.xml")),
        overlaps: summary.overlaps as u32,
        guard: summary.guard,
        guard_interventions: summary.guard_interventions,
        deadlock_breaks: summary.deadlock_breaks,
        max_jerk_mps3: summary.max_jerk_mps3,
        occupancy_violations: summary.occupancy_violations,
    }
}

fn dir_name(s: &str) -> String { s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect() }

/// Run the comparison (module doc); returns the rows in their fixed order.
pub fn compare(opts: &CompareOptions) -> Result<Vec<CompareRow>, CompareError> {
    let mut jobs = Vec::new();
    for file in &opts.scenarios {
        let sc = Scenario::load(file)?;
        for m in &opts.methods {
            for k in 0..opts.seeds.max(1) {
                let seed = sc.seed + k as u64;
                let dir = opts.out.join("runs").join(dir_name(&sc.name)).join(dir_name(m.name())).join(format!("seed-{seed}"));
                jobs.push(Job { scenario_file: file.clone(), scenario: sc.name.clone(), method: *m, seed, dir });
            }
        }
    }
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<CompareRow, CompareError>>>> = Mutex::new(Vec::new());
    {
        let mut r = results.lock().map_err(|_| CompareError::Run("queue".into(), "poisoned".into()))?;
        r.resize_with(jobs.len(), || None);
    }
    let workers = opts.jobs.clamp(1, jobs.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                if opts.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst)) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(job) = jobs.get(i) else { break };
                let ro = RunOptions {
                    scenario: job.scenario_file.clone(),
                    method: job.method,
                    seed: Some(job.seed),
                    out: job.dir.clone(),
                    gui: false,
                    gui_delay_ms: None,
                    interrupt: opts.interrupt.clone(),
                    guard: opts.guard,
                };
                let label = format!("{}/{}/seed {}", job.scenario, job.method, job.seed);
                let res = match run(&ro) {
                    Ok(s) => Ok(row_of(&s, &job.scenario, job.method.name(), job.seed, &job.dir)),
                    Err(e) => Err(CompareError::Run(label, e.to_string())),
                };
                if let Ok(mut r) = results.lock() {
                    r[i] = Some(res);
                }
            });
        }
    });
    let results = results.into_inner().map_err(|_| CompareError::Run("queue".into(), "poisoned".into()))?;
    let mut rows = Vec::with_capacity(results.len());
    for r in results.into_iter().flatten() {
        rows.push(r?);
    }
    // CSV.
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in &rows {
        w.serialize(r).map_err(|e| CompareError::Write { file: opts.out.join("compare.csv"), message: e.to_string() })?;
    }
    let bytes = w.into_inner().map_err(|e| CompareError::Write { file: opts.out.join("compare.csv"), message: e.to_string() })?;
    write(&opts.out.join("compare.csv"), &String::from_utf8_lossy(&bytes))?;
    // Table and figures.
    let names: Vec<String> = opts.methods.iter().map(|m| m.name().to_string()).collect();
    let sums = summarize(&rows, &names);
    write(&opts.out.join("table.md"), &table_md(&sums, &opts.command))?;
    write(&opts.out.join("weights.svg"), &figures::weights_svg(&sums))?;
    write(&opts.out.join("metrics.svg"), &figures::metrics_svg(&sums))?;
    // Flow scenarios: flows.csv, flows.md, delay_vs_demand.svg.
    let flow_rows: Vec<flows::FlowRow> = jobs
        .iter()
        .zip(&rows)
        .filter_map(|(job, row)| Summary::read(&job.dir).ok().and_then(|s| flows::FlowRow::of(&s, &job.scenario, job.method.name(), job.seed, &row.status)))
        .collect();
    if !flow_rows.is_empty() {
        let file = opts.out.join("flows.csv");
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in &flow_rows {
            w.serialize(r).map_err(|e| CompareError::Write { file: file.clone(), message: e.to_string() })?;
        }
        let bytes = w.into_inner().map_err(|e| CompareError::Write { file: file.clone(), message: e.to_string() })?;
        write(&file, &String::from_utf8_lossy(&bytes))?;
        write(&opts.out.join("flows.md"), &flows::flows_md(&flow_rows, &names, &opts.command))?;
        write(&opts.out.join("delay_vs_demand.svg"), &flows::delay_vs_demand_svg(&flow_rows, &names))?;
    }
    // One space-time diagram per scenario and method: the first seed (not for flow scenarios:
    // a hundred vehicles make it unreadable).
    for job in jobs.iter().filter(|j| !flow_rows.iter().any(|f| f.scenario == j.scenario)).filter(|j| j.seed == jobs.iter().find(|k| k.scenario == j.scenario).map_or(j.seed, |k| k.seed)) {
        let (Ok(summary), Ok(vrows)) = (Summary::read(&job.dir), read_csv::<VehicleRow>(&job.dir.join("vehicles.csv"))) else { continue };
        if vrows.is_empty() {
            continue;
        }
        let mut svg = crate::report::plot::space_time_svg(&summary, &vrows);
        svg = svg.replacen(": space-time", &format!(" — {} (seed {}): space-time", job.method, job.seed), 1);
        write(&opts.out.join("space_time").join(format!("{}-{}.svg", dir_name(&job.scenario), dir_name(job.method.name()))), &svg)?;
    }
    Ok(rows)
}
