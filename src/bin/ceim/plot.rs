//! `ceim plot DIR`: redraw the SVG figures of a result folder from its CSV/JSON files.

use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ceim plot`.
#[derive(clap::Args)]
pub struct Args {
    /// A result folder written by `ceim run`.
    dir: PathBuf,
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    for f in ceim::plot::plot_dir(&a.dir)? {
        println!("{}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}
