//! `ceim plan SCENARIO.toml [--seed S] [--json] [--dump-dir DIR]`: one planning cycle from a scenario's initial
//! vehicle states, without SUMO. Each vehicle starts on the analytic centreline of its route,
//! `start_offset_m` before the junction box, at `depart_speed_mps` (all vehicles of the file are
//! placed, whatever their `depart_s`).

use anyhow::{Context, Result};
use ceim::config::Scenario;
use ceim::core::ce::CeInstance;
use ceim::core::ids::Cell;
use ceim::core::planner::{Plan, Planner, Snapshot, StageClock, VehicleState, VehicleStatus};
use ceim::core::units::Seconds;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `ceim plan`.
#[derive(clap::Args)]
pub struct Args {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Sampling seed (default: the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Print machine-readable JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Write each failed refinement QP (a fallback's Clarabel problem, as `ceim run` writes to
    /// `<out>/qp-dumps/`) to this folder as `t<time>_<vehicle>.json`. The `--json` output
    /// holds them too (`refinement.dumps`).
    #[arg(long, value_name = "DIR")]
    dump_dir: Option<PathBuf>,
}

/// A [`StageClock`] on `std::time::Instant`.
pub struct InstantClock(Instant);

impl InstantClock {
    /// A clock starting now.
    pub fn new() -> Self { Self(Instant::now()) }
}

impl StageClock for InstantClock {
    fn now(&self) -> Seconds { Seconds(self.0.elapsed().as_secs_f64()) }
}

/// The initial snapshot of a scenario (see the module doc).
pub fn initial_snapshot(sc: &Scenario) -> Result<Snapshot> {
    let mut vehicles = Vec::with_capacity(sc.vehicles.len());
    for (i, v) in sc.vehicles.iter().enumerate() {
        let st = VehicleState::on_crossroad_route(
            v.vehicle_id(),
            &sc.geometry,
            v.approach,
            v.turn,
            v.lane,
            v.start_offset_m,
            v.depart_speed_mps,
            v.preference(),
            sc.limits(v),
        )
        .with_context(|| format!("vehicles[{i}] ({})", v.id))?;
        vehicles.push(st);
    }
    Ok(Snapshot { time: Seconds::ZERO, vehicles })
}

#[derive(Serialize)]
struct JsonOut<'a> {
    scenario: &'a str,
    seed: u64,
    grid_cells_per_axis: u32,
    cell_size_m: f64,
    plan: &'a Plan,
    ce_instance: Option<&'a CeInstance>,
}

fn fmt_cells(c: &[Cell]) -> String {
    c.iter().map(|c| format!("({},{})", c.x, c.y)).collect::<Vec<_>>().join(" ")
}

fn fmt_p(p: &[f64]) -> String {
    p.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ")
}

/// Run `ceim plan`.
pub fn run(args: Args) -> Result<ExitCode> {
    let sc = Scenario::load(&args.scenario)?;
    let seed = args.seed.unwrap_or(sc.seed);
    let snapshot = initial_snapshot(&sc)?;
    let mut planner = Planner::new(sc.planner.clone(), sc.geometry.clone())
        .with_context(|| format!("{}", args.scenario.display()))?
        .with_seed(seed);
    let clock = InstantClock::new();
    let plan = planner.step(&snapshot, &clock)?;
    if let Some(dir) = &args.dump_dir {
        let mut w = ceim::report::qp_dumps::DumpWriter::new(dir, sc.output.max_qp_dumps, &sc.name, seed);
        w.record(snapshot.time, &plan)?;
        eprintln!("{} refinement fallbacks, {} QP dumps written to {}, {} skipped", w.fallbacks, w.written, dir.display(), w.skipped);
    }
    if args.json {
        let out = JsonOut {
            scenario: &sc.name,
            seed,
            grid_cells_per_axis: planner.grid().cells_per_axis(),
            cell_size_m: planner.grid().cell_size().0,
            plan: &plan,
            ce_instance: planner.last_instance(),
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    let g = planner.grid();
    println!(
        "scenario {} (seed {seed}): {} vehicles, grid {n}x{n} cells of {} m, m = {}, N = {}, s in {:?}",
        sc.name,
        snapshot.vehicles.len(),
        g.cell_size().0,
        sc.planner.m,
        sc.planner.horizon_steps,
        plan.efficiency_unit,
        n = g.cells_per_axis()
    );
    let names: Vec<String> = plan.vehicles.iter().map(|v| v.id.to_string()).collect();
    for (vp, st) in plan.vehicles.iter().zip(&snapshot.vehicles) {
        println!("\nvehicle {} (from {}, at along {:.3} m):", vp.id, st.approach.name(), st.along.0);
        if let Some(path) = &vp.path {
            println!("  path ({} cells): {}", path.len(), fmt_cells(path.cells()));
        }
        if vp.status != VehicleStatus::Planned {
            println!("  not planned: {:?}", vp.status);
            continue;
        }
        println!("  l = {}, library: {} trajectories", vp.l.unwrap_or(0), vp.library_size);
        println!("  p0: {}", fmt_p(&vp.p0));
        println!("  p:  {}", fmt_p(&vp.p));
        let chosen = vp.chosen.map_or("hold".to_string(), |k| format!("#{k}"));
        println!("  sampled {chosen} ({:?}): path indices {:?}", vp.sample_kind, vp.path_indices);
        println!("    cells t=0..: {}", fmt_cells(&vp.trajectory));
        match (&vp.refinement, &vp.refine_error) {
            (Some(r), _) => {
                let tr = &r.trajectory;
                let d = tr.duration();
                let samples: Vec<String> =
                    (0..=4).map(|k| format!("{:.3}", tr.speed_at(Seconds(d.0 * k as f64 / 4.0)).0)).collect();
                println!(
                    "  refined: {}, {} corridor segments, {:.2} s, jerk cost {:.4}, speed (m/s) at 0..end: {}",
                    serde_json::to_value(&r.status).ok().and_then(|v| v.get("status").and_then(|s| s.as_str()).map(str::to_string)).unwrap_or_default(),
                    r.corridor.segments.len(),
                    d.0,
                    r.jerk_cost,
                    samples.join(" ")
                );
            }
            (None, Some(e)) => println!("  refinement failed: {e}"),
            _ => {}
        }
    }
    println!("\nrisk points: {}", plan.risk_points);
    if let Some(inst) = planner.last_instance() {
        // Only the planned vehicles are in the instance, in snapshot order.
        let planned: Vec<&String> =
            plan.vehicles.iter().zip(&names).filter(|(v, _)| v.status == VehicleStatus::Planned).map(|(_, n)| n).collect();
        for rp in &inst.risk_points {
            let members: Vec<String> = rp
                .members
                .iter()
                .map(|m| format!("{} traj {:?} d={}", planned.get(m.vehicle).map_or("?", |s| s.as_str()), m.trajectories, m.d))
                .collect();
            println!("  [{}, {}, t={}]: {}", rp.cell[0], rp.cell[1], rp.cell[2], members.join("; "));
        }
    }
    println!(
        "\nCE: status {:?}, objective {:.6} at p0 -> {:.6} recommended, {} iterations{}",
        plan.ce.status,
        plan.ce.objective_at_p0,
        plan.ce.objective,
        plan.ce.iterations,
        plan.ce.error.as_ref().map_or(String::new(), |e| format!(" (error: {e})"))
    );
    let s = &plan.safety;
    println!(
        "safety layer {}: {} conflicts in the first draw, {} redraw rounds, {} vehicles changed ({} overrides, {} holds), {} conflicts left",
        if s.enabled { "on" } else { "off" },
        s.initial_conflicts,
        s.redraw_rounds,
        s.changed_vehicles,
        s.overrides,
        s.holds,
        s.final_conflicts
    );
    let t = &plan.timings;
    let ms = |x: Seconds| x.0 * 1e3;
    println!(
        "time (ms): library {:.3}, risk {:.3}, ce {:.3}, sample {:.3}, refine {:.3}, cycle {:.3}",
        ms(t.library),
        ms(t.risk),
        ms(t.ce),
        ms(t.sample),
        ms(t.refine),
        ms(t.cycle)
    );
    Ok(ExitCode::SUCCESS)
}
