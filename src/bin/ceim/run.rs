//! `ceim run SCENARIO.toml [--method ce] [--seed S] [--out DIR] [--gui] [--no-guard]`: one closed-loop
//! co-simulation with SUMO; writes `summary.json`, `vehicles.csv`, `plans.csv`, `sumo/` and the
//! SVG figures into DIR. Exits non-zero when the run did not finish (`status` in the summary).

use anyhow::Context;
use ceim::sumo::run::{default_out, run as run_once, RunOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ceim run`.
#[derive(clap::Args)]
pub struct Args {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Planning method.
    #[arg(long, value_enum, default_value_t = crate::Method::Ce)]
    method: crate::Method,
    /// Seed (default: the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Result folder (default: results/<scenario file name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Watch the run in sumo-gui: it starts playing, in real time, zoomed to the junction, the
    /// vehicles in the figures' colours, and closes at the end (README, "Watching a run").
    #[arg(long)]
    gui: bool,
    /// With --gui: milliseconds of wall time per simulated second (sumo-gui's delay; default
    /// 1000 = real time; 0: as fast as possible; 5000: five times slower).
    #[arg(long, value_name = "MS", requires = "gui", value_parser = delay_ms)]
    delay: Option<f64>,
    /// Switch the controller's safety guard and deadlock breaker off (every method executes its
    /// own plan as is, so its own safety is measured; default: the scenario's `[controller] guard`).
    #[arg(long)]
    no_guard: bool,
    /// Do not draw the SVG figures.
    #[arg(long)]
    no_plots: bool,
}

fn delay_ms(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => Err(format!("{s:?} is not a number of milliseconds >= 0")),
    }
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    // A scenario that does not load is one error line and no result folder.
    let scenario = ceim::config::Scenario::load(&a.scenario)?;
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.scenario));
    // First Ctrl-C: stop after the current step and write the summary; second: kill SUMO now.
    let interrupt = ceim::sumo::launch::interrupt_flag(None)?;
    let opts = RunOptions { scenario: a.scenario, method: a.method, seed: a.seed, out: out.clone(), gui: a.gui, gui_delay_ms: a.delay, interrupt: Some(interrupt), guard: a.no_guard.then_some(false) };
    let s = run_once(&opts).with_context(|| format!("writing results into {}", out.display()))?;
    if !a.no_plots && out.join("vehicles.csv").exists() && !s.vehicles.is_empty() {
        if let Err(e) = ceim::report::plot::plot_dir(&out) {
            eprintln!("ceim: plots: {e}");
        }
    }
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    println!(
        "{}: status {}, guard {}, t_total {} s, d_min {} m, collisions {} (SUMO) / {} (body overlaps), {} cycles every {} s (planner capacity {:.1} Hz), real-time factor {:.0}x -> {}",
        s.scenario,
        s.status,
        if s.guard { format!("on ({} stops, {} deadlock breaks)", s.guard_interventions, s.deadlock_breaks) } else { "off".to_string() },
        f(s.t_total_s),
        f(s.d_min_m),
        s.collisions,
        s.overlaps,
        s.planning_cycles,
        scenario.planner.planning_period_s.0,
        s.planner_capacity_hz,
        s.real_time_factor,
        out.display()
    );
    if s.status.is_ok() {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!("ceim: run {}: {}", s.status, s.message.as_deref().unwrap_or(""));
        Ok(ExitCode::from(2))
    }
}
