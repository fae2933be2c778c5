//! `ceim-labsim`: the simulated lab (rosbridge-protocol server with kinematic-bicycle cars) for
//! trying `ceim-bridge` without cars. See `docs/bridge.md`.

use anyhow::Result;
use ceim::bridge::config::LabConfig;
use ceim::bridge::labsim::LabSim;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Simulated lab: serves rosbridge on 127.0.0.1 and moves the config's cars.
#[derive(Parser, Debug)]
#[command(name = "ceim-labsim", version)]
struct Args {
    /// Lab config (TOML); its [sim] table sets noise, latency, dropouts and start offsets.
    config: PathBuf,
    /// Port (overrides sim.port).
    #[arg(long)]
    port: Option<u16>,
    /// Stop after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
}

/// Errors are printed as one line (`ceim-labsim: <file>: <field>: <why>`), exit code 2.
fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ceim-labsim: {e}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> Result<()> {
    let args = Args::parse();
    let mut cfg = LabConfig::load(&args.config)?;
    if let Some(p) = args.port {
        cfg.sim.port = p;
    }
    // First Ctrl-C: report and exit; second: exit now.
    let stop = ceim::sumo::launch::interrupt_flag(None)?;
    let mut sim = LabSim::start(&cfg)?;
    eprintln!("ceim-labsim: {} cars, serving {}", cfg.cars.len(), sim.url());
    let mut reported = 0;
    while !stop.load(Ordering::SeqCst) && args.duration.is_none_or(|d| sim.now() < d) {
        std::thread::sleep(Duration::from_millis(100));
        let cols = sim.collisions();
        for c in &cols[reported..] {
            eprintln!("[{:8.3}] COLLISION {} / {}", c.t, cfg.cars[c.a].id, cfg.cars[c.b].id);
        }
        reported = cols.len();
    }
    for (c, s) in cfg.cars.iter().zip(sim.states()) {
        eprintln!("{}: x {:.3} m, y {:.3} m, heading {:.3} rad, speed {:.3} m/s", c.id, s.pos.x.0, s.pos.y.0, s.heading, s.speed);
    }
    eprintln!("ceim-labsim: {} collisions, {} commands received", sim.collisions().len(), sim.commands().len());
    sim.shutdown();
    Ok(())
}
