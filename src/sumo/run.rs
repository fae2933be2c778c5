//! One co-simulation run: scenario → SUMO inputs → launch SUMO → step/plan/actuate until every
//! vehicle has left → close SUMO → parse its outputs → `summary.json`.
//!
//! A run that fails part-way (SUMO died, planner error, Ctrl-C, timeout) still closes its files
//! and writes a summary whose `status` says why; [`run`] returns that summary and the caller
//! turns a non-ok status into a non-zero exit code.

use crate::config::Scenario;
use crate::sumo::method::MethodId;
use crate::report::flows::FlowMetrics;
use crate::core::planner::StageClock;
use crate::core::units::Seconds;
use crate::report::metrics::{parse_collisions, parse_tripinfo};
use crate::report::qp_dumps::DumpWriter;
use crate::report::output::{CsvLog, OutputError, RunStatus, Stat, StageStats, Summary, VehicleSummary, Versions};
use crate::sumo::cosim::{traci_id, Command, Controller, StepOutput};
use crate::sumo::inputs::{prepare, SumoFiles};
use crate::sumo::launch::{LaunchOptions, Sumo};
use crate::sumo::net::Network;
use crate::traci::{StepResult, VehVar};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Planning method.
    pub method: MethodId,
    /// Seed override (default: the scenario's).
    pub seed: Option<u64>,
    /// Result folder (created; existing files are overwritten).
    pub out: PathBuf,
    /// Run `sumo-gui` (playing from the start, closing at the end, zoomed to the junction).
    pub gui: bool,
    /// With `gui`: milliseconds of wall time per simulated second (sumo-gui's delay; `None`:
    /// 1000, real time; 0: as fast as possible).
    pub gui_delay_ms: Option<f64>,
    /// Set by a Ctrl-C handler: the run stops, SUMO is closed, the summary says `interrupted`.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Override of the scenario's `[controller] guard` (`None`: the scenario's; `--no-guard`
    /// gives `Some(false)`).
    pub guard: Option<bool>,
}

/// Why a run could not even write its summary.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The result folder or a result file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Wall clock for the planner's stage timings.
pub struct WallClock(Instant);

impl WallClock {
    /// A clock starting now.
    pub fn new() -> Self { WallClock(Instant::now()) }
}

impl Default for WallClock {
    fn default() -> Self { Self::new() }
}

impl StageClock for WallClock {
    fn now(&self) -> Seconds { Seconds(self.0.elapsed().as_secs_f64()) }
}

/// Method counters of a run, written to `method.json` next to `summary.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MethodReport {
    /// The method.
    pub method: String,
    /// Planning cycles.
    pub cycles: u64,
    /// Conflicting pairs in the executed joint grid profiles, summed over cycles.
    pub executed_conflicts: u64,
    /// Vehicle-cycles holding their cell.
    pub holds: u64,
    /// Vehicle-cycles whose own computation fell back.
    pub fallbacks: u64,
    /// The SUMO net used.
    pub net: String,
}

/// The vehicle variables subscribed for every vehicle.
pub const SUBSCRIBED: [VehVar; 6] =
    [VehVar::Position, VehVar::Speed, VehVar::Angle, VehVar::LaneId, VehVar::LanePosition, VehVar::Acceleration];

struct Failure {
    status: RunStatus,
    message: String,
}

fn fail(status: RunStatus, message: impl std::fmt::Display) -> Failure {
    Failure { status, message: message.to_string() }
}

/// Run one co-simulation (see the module docs). `Err` only when the result folder cannot be
/// written; every other failure is a summary with a non-ok status.
pub fn run(opts: &RunOptions) -> Result<Summary, RunError> {
    let wall0 = Instant::now();
    std::fs::create_dir_all(&opts.out).map_err(|source| OutputError::Io { file: opts.out.clone(), source })?;
    let mut summary = Summary {
        scenario: String::new(),
        scenario_file: opts.scenario.display().to_string(),
        method: opts.method.name().to_string(),
        seed: opts.seed.unwrap_or(0),
        versions: Versions { ceim: env!("CARGO_PKG_VERSION").to_string(), sumo: String::new() },
        status: RunStatus::Running,
        guard: opts.guard.unwrap_or(true),
        ..Summary::default()
    };
    let result = run_inner(opts, &mut summary);
    if let Err(f) = result {
        summary.status = f.status;
        summary.message = Some(f.message);
    } else {
        summary.status = RunStatus::Ok;
    }
    summary.wall_time_s = wall0.elapsed().as_secs_f64();
    summary.real_time_factor = if summary.wall_time_s > 0.0 { summary.sim_time_s / summary.wall_time_s } else { 0.0 };
    summary.write(&opts.out)?;
    Ok(summary)
}

fn run_inner(opts: &RunOptions, summary: &mut Summary) -> Result<(), Failure> {
    let mut scenario = Scenario::load(&opts.scenario).map_err(|e| fail(RunStatus::SetupError, e))?;
    if !scenario.sumo.net.exists() {
        // Name the field; without it the default path alone would read as ceim's own fault.
        let named = std::fs::read_to_string(&opts.scenario)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .is_some_and(|t| t.get("sumo").and_then(|s| s.get("net")).is_some());
        let file = opts.scenario.display();
        let net = scenario.sumo.net.display();
        return Err(fail(
            RunStatus::SetupError,
            if named {
                format!("{file}: sumo.net: {net} does not exist")
            } else {
                format!("{file}: sumo.net is not set and the default ({net}, relative to the scenario file) does not exist: set [sumo] net = \"<path to the .net.xml>\"")
            },
        ));
    }
    if let Some(net) = opts.method.variant_net(&scenario.sumo.net, scenario.sumo.major_road) {
        if !net.exists() {
            return Err(fail(RunStatus::SetupError, format!("method {}: net {} does not exist (run scripts/build-net-variants)", opts.method, net.display())));
        }
        scenario.sumo.net = net;
    }
    if let Some(g) = opts.guard {
        scenario.controller.guard = g;
    }
    summary.guard = scenario.controller.guard;
    summary.planning_period_s = scenario.planner.planning_period_s.0;
    let seed = opts.seed.unwrap_or(scenario.seed);
    scenario.expand_flows(seed).map_err(|e| fail(RunStatus::SetupError, format!("{}: {e}", opts.scenario.display())))?;
    summary.scenario = scenario.name.clone();
    summary.seed = seed;
    let net = Network::load(&scenario.sumo.net).map_err(|e| fail(RunStatus::SetupError, e))?;
    let files = SumoFiles::in_dir(&opts.out.join("sumo"));
    let args = prepare(&net, &scenario, seed, &files).map_err(|e| fail(RunStatus::SetupError, e))?;
    let mut ctl = Controller::with_method(&scenario, &net, seed, opts.method).map_err(|e| fail(RunStatus::SetupError, e))?;
    let out_err = |e: OutputError| fail(RunStatus::SetupError, e);
    let mut vlog = CsvLog::create(&opts.out.join("vehicles.csv")).map_err(out_err)?;
    let mut plog = CsvLog::create(&opts.out.join("plans.csv")).map_err(out_err)?;
    let dump_dir = opts.out.join("qp-dumps");
    // Dumps of an earlier run into the same folder would mix with this run's.
    if dump_dir.exists() {
        std::fs::remove_dir_all(&dump_dir).map_err(|e| fail(RunStatus::SetupError, format!("{}: {e}", dump_dir.display())))?;
    }
    let mut dumps = DumpWriter::new(&dump_dir, scenario.output.max_qp_dumps, &scenario.name, seed);
    // A summary exists from the start: a run killed hard still leaves one saying `running`.
    summary.write(&opts.out).map_err(out_err)?;

    let mut args = args;
    if opts.gui {
        let view = files.dir.join("view.xml");
        std::fs::write(&view, crate::sumo::inputs::gui_settings_xml(&scenario, opts.gui_delay_ms)).map_err(|e| fail(RunStatus::SetupError, format!("{}: {e}", view.display())))?;
        args.extend(crate::sumo::inputs::gui_args(&scenario, &view, opts.gui_delay_ms));
    }
    let mut launch = LaunchOptions::new(args, files.log.clone());
    launch.gui = opts.gui;
    let t_launch = Instant::now();
    let mut sumo = Sumo::launch(&launch).map_err(|e| fail(RunStatus::LaunchFailed, e))?;
    summary.sumo_launch_s = t_launch.elapsed().as_secs_f64();
    summary.versions.sumo = sumo.identifier.clone();
    sumo.client.set_auto_subscribe(&SUBSCRIBED);

    let clock = WallClock::new();
    let mut out = StepOutput::default();
    let mut ctrl_times: Vec<f64> = Vec::new();
    let mut step_times: Vec<f64> = Vec::new();
    let mut loop_result: Result<(), Failure> = Ok(());
    let mut last_time = 0.0;
    // Plan rows of vehicles the method planned, and the first reason one could not be.
    let mut planned_rows = 0u64;
    let mut unplanned: Option<String> = None;
    loop {
        if opts.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst)) {
            loop_result = Err(fail(RunStatus::Interrupted, "interrupted by the user"));
            break;
        }
        let t_step = Instant::now();
        let res: StepResult = match sumo.client.step(0.0) {
            Ok(r) => r,
            Err(e) => {
                let err = sumo.annotate(e);
                loop_result = Err(fail(RunStatus::SumoDied, format!("SUMO stopped answering at t = {last_time:.2} s: {err}")));
                break;
            }
        };
        step_times.push(t_step.elapsed().as_secs_f64());
        let t_ctrl = Instant::now();
        last_time = res.time;
        summary.sim_time_s = res.time;
        if let Err(e) = ctl.on_step(&res, &clock, &mut out) {
            loop_result = Err(fail(RunStatus::PlannerError, format!("at t = {:.2} s: {e}", res.time)));
            break;
        }
        for c in &out.commands {
            match c {
                Command::SpeedMode(id, m) => sumo.client.set_speed_mode(&traci_id(id), *m),
                Command::Speed(id, v) => sumo.client.set_speed(&traci_id(id), v.0),
            }
        }
        let logged = (|| -> Result<(), OutputError> {
            for r in &out.rows {
                vlog.row(r)?;
            }
            vlog.flush()?;
            if !out.plan_rows.is_empty() {
                for r in &out.plan_rows {
                    if r.status == "planned" {
                        planned_rows += 1;
                    } else if r.status.starts_with("no_path") && unplanned.is_none() {
                        unplanned = Some(format!("{} at t = {:.2} s: {}", r.id, r.t, r.status));
                    }
                    plog.row(r)?;
                }
                plog.flush()?;
            }
            Ok(())
        })();
        if let Err(e) = logged {
            loop_result = Err(fail(RunStatus::SetupError, e));
            break;
        }
        if let Some(plan) = &out.plan {
            if let Err(e) = dumps.record(Seconds(res.time), plan) {
                loop_result = Err(fail(RunStatus::SetupError, e));
                break;
            }
        }
        ctrl_times.push(t_ctrl.elapsed().as_secs_f64());
        if res.min_expected <= 0 {
            break;
        }
        if res.time >= scenario.sumo.max_sim_time_s.0 {
            loop_result = Err(fail(
                RunStatus::Timeout,
                format!("sumo.max_sim_time_s = {} s passed with {} vehicles not arrived", scenario.sumo.max_sim_time_s.0, res.min_expected),
            ));
            break;
        }
    }
    // Close SUMO so it writes its outputs (on a dead SUMO this only reaps it).
    let close = sumo.close();
    if loop_result.is_ok() {
        if let Err(e) = close {
            loop_result = Err(fail(RunStatus::SumoDied, format!("closing SUMO: {e}")));
        }
    }

    // Metrics.
    let st = &ctl.stats;
    let sv = ctl.supervisor_stats();
    summary.planning_cycles = st.cycles;
    let report = MethodReport {
        method: opts.method.name().to_string(),
        cycles: st.cycles,
        executed_conflicts: st.executed_conflicts,
        holds: st.holds,
        fallbacks: st.method_fallbacks,
        net: scenario.sumo.net.display().to_string(),
    };
    if let Ok(text) = serde_json::to_string_pretty(&report) {
        if let Err(e) = std::fs::write(opts.out.join("method.json"), text + "\n") {
            if loop_result.is_ok() {
                loop_result = Err(fail(RunStatus::SetupError, format!("{}: {e}", opts.out.join("method.json").display())));
            }
        }
    }
    summary.ce_fallbacks = st.ce_fallbacks;
    summary.ce_status_counts = st.ce_status_counts.clone();
    summary.guard_interventions = sv.guard_interventions;
    summary.deadlock_breaks = sv.deadlock_breaks;
    summary.qp_fallbacks = dumps.fallbacks;
    summary.qp_fallbacks_controlled = sv.qp_fallbacks_controlled;
    summary.controlled_plan_cycles = sv.controlled_plan_cycles;
    summary.refine_fallback_share = if sv.controlled_plan_cycles > 0 { sv.qp_fallbacks_controlled as f64 / sv.controlled_plan_cycles as f64 } else { 0.0 };
    summary.max_jerk_mps3 = st.max_jerk_mps3;
    summary.occupancy_checks = st.occupancy_checks;
    summary.occupancy_violations = st.occupancy_violations;
    summary.occupancy_examples = st.occupancy_examples.clone();
    summary.qp_dumps_written = dumps.written;
    summary.qp_dumps_skipped = dumps.skipped;
    summary.cycles_over_budget = st.cycles_over_budget;
    let s = &st.stages;
    summary.stages = StageStats {
        library: Stat::of(&s.library),
        risk: Stat::of(&s.risk),
        ce: Stat::of(&s.ce),
        sample: Stat::of(&s.sample),
        refine: Stat::of(&s.refine),
        cycle: Stat::of(&s.cycle),
    };
    let total_plan: f64 = s.cycle.iter().sum();
    summary.planning_wall_s = total_plan;
    summary.planner_capacity_hz = if total_plan > 0.0 { s.cycle.len() as f64 / total_plan } else { 0.0 };
    summary.controller_step = Stat::of(&ctrl_times);
    summary.sumo_step = Stat::of(&step_times);
    summary.overlaps = st.overlaps.events.len();
    summary.overlap_events = st.overlaps.events.clone();
    if let Some(p) = st.min_distance.result() {
        summary.d_min_m = Some(p.d_m);
        summary.d_min_at = Some(p.clone());
    }
    let outcomes = ctl.outcomes();
    summary.t_total_s = outcomes.iter().map(|o| o.zone_exit.map(|t| t.0)).collect::<Option<Vec<f64>>>().map(|v| v.into_iter().fold(0.0, f64::max));
    summary.vehicles = outcomes
        .iter()
        .map(|o| VehicleSummary {
            id: o.id.to_string(),
            approach: o.approach.name().to_string(),
            turn: o.turn.name().to_string(),
            length_m: o.length.0,
            arrived: o.arrived,
            brakes: o.brakes,
            max_jerk_mps3: o.max_jerk_mps3,
            zone_entry_s: o.zone_entry.map(|t| t.0),
            zone_exit_s: o.zone_exit.map(|t| t.0),
            box_in_m: o.box_in_out.0 .0,
            box_out_m: o.box_in_out.1 .0,
            lanes: o.lanes.clone(),
        })
        .collect();
    match parse_collisions(&files.collisions) {
        Ok(c) => {
            summary.collisions = c.len();
            summary.collision_events = c;
        }
        Err(e) if loop_result.is_ok() => loop_result = Err(fail(RunStatus::SumoDied, e)),
        Err(_) => {}
    }
    // Tripinfo confirms arrivals independently of TraCI.
    if let Ok(trips) = parse_tripinfo(&files.tripinfo) {
        let ids: std::collections::HashSet<&str> = trips.iter().map(|t| t.id.as_str()).collect();
        for v in &mut summary.vehicles {
            if ids.contains(v.id.as_str()) {
                v.arrived = true;
            }
        }
        if let Some(flow) = &scenario.flow {
            let generated = scenario.vehicles.len() - scenario.generated_from.unwrap_or(scenario.vehicles.len());
            summary.flow = Some(FlowMetrics::from_trips(flow, &trips, generated, ctl.stats.max_in_zone));
        }
    }
    loop_result?;
    nothing_planned(ctl.stats.cycles, planned_rows, unplanned.as_deref())?;
    if let Some(v) = summary.vehicles.iter().find(|v| !v.arrived) {
        return Err(fail(RunStatus::Timeout, format!("vehicle {} never arrived", v.id)));
    }
    Ok(())
}

/// A run whose planning cycles planned no vehicle at all is not `ok`: every vehicle went
/// through on SUMO's own driving and nothing of the method was tested.
fn nothing_planned(cycles: u64, planned_rows: u64, first_unplanned: Option<&str>) -> Result<(), Failure> {
    if cycles > 0 && planned_rows == 0 {
        return Err(fail(
            RunStatus::PlannerError,
            format!("no vehicle could be planned in {cycles} planning cycles (first: {})", first_unplanned.unwrap_or("no plan rows")),
        ));
    }
    Ok(())
}

/// The default result folder for a scenario file: `results/<scenario file stem>`.
pub fn default_out(scenario: &Path) -> PathBuf {
    let stem = scenario.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
    PathBuf::from("results").join(stem)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_with_no_planned_vehicle_is_a_planner_error() {
        let f = nothing_planned(12, 0, Some("a at t = 0.00 s: no_path: route does not pass through the grid's drivable cells")).unwrap_err();
        assert_eq!(f.status, RunStatus::PlannerError);
        assert!(f.message.contains("no vehicle could be planned in 12 planning cycles") && f.message.contains("no_path"), "{}", f.message);
        assert!(nothing_planned(12, 1, None).is_ok());
        // `sumo-*` methods plan nothing and have no cycles.
        assert!(nothing_planned(0, 0, None).is_ok());
    }
}
