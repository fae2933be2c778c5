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
    /// Print the SUMO binary that would be used, its version, SUMO_HOME and venv.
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
    // `ceim plan S | head`: end quietly on a closed pipe instead of panicking in println!.
    // SAFETY: setting a signal disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result: anyhow::Result<ExitCode> = match cli.cmd {
        Cmd::SumoInfo => sumo_info(),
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
            eprintln!("ceim: {}", error_line(&e));
            ExitCode::from(1)
        }
    }
}

/// An error and its causes on one line, each text once: the `thiserror` enums below the binaries
/// put their source into their own message (`{file}: {source}`), so printing the chain as is
/// (`{e:#}`) would repeat it (`planner.epsilon: must be …: planner.epsilon: must be …`).
fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line.replace('\n', " ")
}

/// `ceim sumo-info`.
fn sumo_info() -> anyhow::Result<ExitCode> {
    let i = ceim::sumo::launch::sumo_info()?;
    let opt = |p: &Option<std::path::PathBuf>| p.as_ref().map_or("-".to_string(), |p| p.display().to_string());
    println!("sumo:      {}", i.binary.display());
    println!("version:   {}", if i.version.is_empty() { "(sumo --version printed nothing)" } else { &i.version });
    println!("SUMO_HOME: {}", opt(&i.sumo_home));
    println!("venv:      {}", opt(&i.venv));
    match &i.gui {
        Ok(p) => println!("sumo-gui:  {}", p.display()),
        Err(e) => println!("sumo-gui:  not found ({e})"),
    }
    Ok(ExitCode::SUCCESS)
}

/// The methods of `ceim run` / `ceim batch` `--method` (clap lists them in `--help` and rejects
/// others before anything runs): the library's typed method id.
pub use ceim::sumo::method::MethodId as Method;

#[cfg(test)]
mod tests {
    use super::*;


    #[test]
    fn error_chain_printed_once() {
        let inner = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file (os error 2)");
        let e = anyhow::Error::from(OuterError { source: inner });
        assert_eq!(error_line(&e), "x.toml: No such file (os error 2)");
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_line(&e), "outer: inner");
    }

    #[derive(Debug, thiserror::Error)]
    #[error("x.toml: {source}")]
    struct OuterError {
        source: std::io::Error,
    }
}
