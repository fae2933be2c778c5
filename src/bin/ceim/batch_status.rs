//! `ceim batch-status DIR...`: rows done per shard of a batch that may still be running (on a
//! cluster: the shard folders of a Slurm job array, see docs/cluster.md), read from the shard
//! folders' `runs.csv`. Exit code 0 whether or not the batch is complete.

use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ceim batch-status`.
#[derive(clap::Args)]
pub struct Args {
    /// Batch folders (written by `ceim batch`), or folders holding shard folders.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let st = ceim::experiments::batch::status(&a.dirs)?;
    let s = &st.folders[0].spec;
    let shards = s.shard.map_or("no shards".to_string(), |k| format!("{} shards", k.count));
    println!("batch {} ({}), method {}, seed {}, {} runs, {shards}", s.scenario_name, s.scenario, s.method, s.seed, s.runs);
    let line = |f: &ceim::experiments::batch::FolderStatus| {
        let name = f.spec.shard.map_or("batch".to_string(), |k| format!("shard {k}"));
        let state = if f.rows == f.expected { "complete" } else if f.rows == 0 { "no row yet" } else { "running or stopped" };
        println!("{name}: {}/{} rows ({} ok, {} error), {state}  {}", f.rows, f.expected, f.ok, f.rows - f.ok, f.dir.display());
    };
    match s.shard {
        // One line per shard, in shard order.
        Some(k) => {
            for i in 1..=k.count {
                match st.folders.iter().find(|f| f.spec.shard.is_some_and(|t| t.index == i)) {
                    Some(f) => line(f),
                    None => println!("shard {i}/{}: no folder found (not started, or not among the folders given)", k.count),
                }
            }
        }
        None => st.folders.iter().for_each(line),
    }
    let ok: u64 = st.folders.iter().map(|f| f.ok).sum();
    println!(
        "total: {}/{} rows ({} ok, {} error){}",
        st.rows(),
        st.expected(),
        ok,
        st.rows() - ok,
        if st.complete() { ", complete" } else { "" }
    );
    Ok(ExitCode::SUCCESS)
}
