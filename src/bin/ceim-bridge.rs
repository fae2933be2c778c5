//! `ceim-bridge`: drive lab Ackermann cars through rosbridge with the shared planner.
//! See `docs/bridge.md`.

use anyhow::{anyhow, Result};
use ceim::bridge::config::LabConfig;
use ceim::bridge::run::{run, RunOptions};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Drive lab cars (rosbridge, JSON over WebSocket) with the ceim planner.
#[derive(Parser, Debug)]
#[command(name = "ceim-bridge", version)]
struct Args {
    /// Lab config (TOML), e.g. scenarios/lab/two-vehicle.toml.
    config: PathBuf,
    /// Override the config's rosbridge URL (ws://host:port).
    #[arg(long)]
    url: Option<String>,
    /// Write poses.csv, commands.csv, events.csv and a rosbag2 folder (bag/, MCAP) into this
    /// directory.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Stop when every car has reached the end of its route.
    #[arg(long)]
    until_done: bool,
}

/// Errors are printed as one line (`ceim-bridge: <file>: <field>: <why>`), exit code 2; a run
/// that never connected exits with 1.
fn main() -> ExitCode {
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("ceim-bridge: {e}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> Result<ExitCode> {
    let args = Args::parse();
    let mut cfg = LabConfig::load(&args.config)?;
    if let Some(u) = args.url {
        cfg.rosbridge_url = u;
        cfg.validate().map_err(|e| anyhow!("--url: {e}"))?;
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be > 0 seconds");
    }
    // First Ctrl-C: stop every car and exit; second: exit now.
    let stop = ceim::sumo::launch::interrupt_flag(None)?;
    eprintln!("ceim-bridge: {} cars, rosbridge {}", cfg.cars.len(), cfg.rosbridge_url);
    let opts = RunOptions {
        record_dir: args.record,
        max_duration: args.duration.map(Duration::from_secs_f64),
        until_done: args.until_done,
        stop,
        on_event: Box::new(|e| eprintln!("{e}")),
    };
    let s = run(&cfg, opts)?;
    eprintln!(
        "ceim-bridge: {:.1} s, {} plans ({} failed), plan+refine median {:.2} ms max {:.2} ms, {} refined + {} grid references, {} commands, {} connects, {} stops, {} poses rejected ({} episodes), max tracking error {:.3} m{}",
        s.duration_s,
        s.plans,
        s.plan_failures,
        s.plan_median_s * 1e3,
        s.plan_max_s * 1e3,
        s.refined,
        s.grid_references,
        s.commands_sent,
        s.connects,
        s.stops,
        s.poses_rejected,
        s.pose_reject_episodes,
        s.max_tracking_error_m,
        if s.all_done { ", every car arrived" } else { "" }
    );
    if s.connects == 0 {
        eprintln!("ceim-bridge: never connected to {}: {}", cfg.rosbridge_url, s.last_link_error.as_deref().unwrap_or("no attempt finished"));
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
