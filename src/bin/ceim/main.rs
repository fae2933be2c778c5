//! The `ceim` command-line interface. Each subcommand lives in its own file of this folder.

mod batch;
mod batch_status;
mod bench;
mod merge;
mod compare;
mod plan;
mod plot;
mod run;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod solve_ce;

#[derive(Parser)]
#[command(name = "ceim", version, about = "Correlated-equilibrium intersection manager co-simulated with SUMO")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print the SUMO binary that would be used and its version.
    SumoInfo,
    /// One planning cycle from a scenario's initial states (no SUMO).
    Plan(plan::Args),
    /// Medians of the planner's stages on synthetic crossroad snapshots.
    Bench(bench::Args),
    /// Solve a ce-instance/1 JSON file (or - for stdin) and print ce-solution/1.
    SolveCe(solve_ce::SolveCeArgs),
    /// Closed loop: drive a scenario's vehicles through a real SUMO crossroad.
    Run(run::Args),
    /// Redraw the SVG figures of a result folder.
    Plot(plot::Args),
    /// Monte Carlo batch over preference noise (runs.csv, braking histogram).
    Batch(batch::Args),
    /// Rows done per shard of a batch that may still be running (e.g. a Slurm job array).
    BatchStatus(batch_status::Args),
    /// Join the shard folders of one batch and check that no run id is missing or doubled.
    Merge(merge::Args),
    /// Every method on every scenario and seed: compare.csv, table.md, figures.
    Compare(compare::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<ExitCode> = match cli.cmd {
        Cmd::SumoInfo => Err(anyhow::anyhow!("sumo-info: not built yet")),
        Cmd::Plan(a) => plan::run(a),
        Cmd::Bench(a) => bench::run(a),
        Cmd::SolveCe(a) => solve_ce::run(&a),
        Cmd::Run(a) => run::run(a),
        Cmd::Plot(a) => plot::run(a),
        Cmd::Batch(a) => batch::run(a),
        Cmd::BatchStatus(a) => batch_status::run(a),
        Cmd::Merge(a) => merge::run(a),
        Cmd::Compare(a) => compare::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("ceim: {e:#}");
            ExitCode::from(1)
        }
    }
}
