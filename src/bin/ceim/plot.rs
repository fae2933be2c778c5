//! `ceim plot DIR`: redraw the SVG figures of a result folder from its CSV/JSON files: a run
//! folder (`ceim run`) gets its space-time, speed and probability figures; a batch folder
//! (`ceim batch`, `ceim merge`: `batch.json` + `runs.csv`) its braking histogram.

use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ceim plot`.
#[derive(clap::Args)]
pub struct Args {
    /// A result folder written by `ceim run`, `ceim batch` or `ceim merge`.
    dir: PathBuf,
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let mut files = Vec::new();
    let is_batch = a.dir.join(ceim::experiments::batch::BATCH_JSON).exists();
    if is_batch {
        let (spec, rows) = ceim::experiments::batch::read_dir(&a.dir)?;
        files.extend(ceim::experiments::batch::write_histogram(&a.dir, &spec, &rows)?);
        eprint!("{}", ceim::experiments::batch::summary_text(&spec, &rows));
    }
    if !is_batch || a.dir.join("summary.json").exists() {
        files.extend(ceim::report::plot::plot_dir(&a.dir)?);
    }
    for f in files {
        println!("{}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}
