//! `ceim solve-ce INSTANCE.json [--json]`: solve one `ce-instance/1` and print `ce-solution/1`.

use anyhow::Result;
use ceim::core::ce::{CeInstance, CeOptions, CeSolver};
use std::io::Read;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `solve-ce`.
#[derive(clap::Args)]
pub struct SolveCeArgs {
    /// Path of the `ce-instance/1` JSON file, or `-` for stdin; at most 200000 trajectories over
    /// all vehicles (`MAX_TRAJECTORIES`).
    pub instance: String,
    /// Print the solution as compact one-line JSON (default: pretty-printed JSON).
    #[arg(long)]
    pub json: bool,
}

/// Largest instance `solve-ce` accepts: trajectories summed over the vehicles. The solver's time
/// grows about quadratically with it (10^5 trajectories: 0.84 s, 10^6: 74 s and 137 MB on the
/// 2-core development machine); the planner's own instances have at most a few thousand.
pub const MAX_TRAJECTORIES: usize = 200_000;

/// Bad input: one line on stderr, exit code 2.
fn bad_input(what: &str, msg: impl std::fmt::Display) -> ExitCode {
    let line = msg.to_string().replace('\n', " ");
    eprintln!("ceim solve-ce: {what}: {line}");
    ExitCode::from(2)
}

/// Run the subcommand.
pub fn run(args: &SolveCeArgs) -> Result<ExitCode> {
    let mut text = String::new();
    let read = if args.instance == "-" {
        std::io::stdin().read_to_string(&mut text).map(|_| ())
    } else {
        std::fs::read_to_string(&args.instance).map(|t| text = t)
    };
    if let Err(e) = read {
        return Ok(bad_input(&args.instance, e));
    }
    let inst: CeInstance = match serde_json::from_str(&text) {
        Ok(i) => i,
        Err(e) => return Ok(bad_input(&args.instance, e)),
    };
    let total: usize = inst.vehicles.iter().map(|v| v.p0.len()).sum();
    if total > MAX_TRAJECTORIES {
        return Ok(bad_input(&args.instance, format!("{total} trajectories: more than solve-ce's limit of {MAX_TRAJECTORIES} (the solve time grows about quadratically)")));
    }
    let mut solver = CeSolver::new(CeOptions::default())?;
    let start = Instant::now();
    let sol = solver.solve(&inst, None);
    let secs = start.elapsed().as_secs_f64();
    let mut sol = match sol {
        Ok(s) => s,
        Err(e) => return Ok(bad_input(&args.instance, e)),
    };
    sol.solve_seconds = secs;
    let out = if args.json { serde_json::to_string(&sol)? } else { serde_json::to_string_pretty(&sol)? };
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}
