//! `ceim merge DIR... --out OUT`: join the shard folders of one `ceim batch` (`--shard I/K`)
//! into OUT (sorted `runs.csv`, `batch.json`, histogram) after checking that every folder holds
//! the same batch and that no run id is missing or doubled.

use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ceim merge`.
#[derive(clap::Args)]
pub struct Args {
    /// Shard folders written by `ceim batch --shard I/K`.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// The merged result folder (must not hold a runs.csv yet).
    #[arg(long)]
    out: PathBuf,
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let (spec, rows) = ceim::experiments::batch::merge(&a.dirs, &a.out)?;
    print!("{}", ceim::experiments::batch::summary_text(&spec, &rows));
    println!("merged {} folders, {} rows -> {}", a.dirs.len(), rows.len(), a.out.display());
    Ok(ExitCode::SUCCESS)
}
