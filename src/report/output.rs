//! A run's result folder: `summary.json`, `vehicles.csv` (per step and vehicle), `plans.csv`
//! (per planning cycle and vehicle) and `sumo/` (SUMO's own outputs and log).
//!
//! The CSV files are written incrementally and flushed after every step / cycle, so a run that
//! dies keeps everything up to the failure. Every row carries the run's seed.

use crate::report::metrics::{ClosestPair, CollisionEvent, OverlapEvent};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::path::{Path, PathBuf};

/// Why an output file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// File system error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// CSV error.
    #[error("{file}: {source}")]
    Csv {
        /// The file.
        file: PathBuf,
        /// The error.
        source: csv::Error,
    },
    /// JSON error.
    #[error("{file}: {source}")]
    Json {
        /// The file.
        file: PathBuf,
        /// The error.
        source: serde_json::Error,
    },
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Every vehicle arrived (collisions, if any, are reported separately).
    Ok,
    /// Still running (the summary is rewritten at the end; seen only if the process was killed).
    #[default]
    Running,
    /// The scenario or network could not be prepared.
    SetupError,
    /// SUMO could not be started or connected.
    LaunchFailed,
    /// SUMO died or the TraCI connection broke mid-run.
    SumoDied,
    /// The planner failed.
    PlannerError,
    /// `sumo.max_sim_time_s` passed before every vehicle arrived.
    Timeout,
    /// Interrupted by the user (Ctrl-C).
    Interrupted,
}

impl RunStatus {
    /// Whether this status means success (exit code 0).
    pub fn is_ok(self) -> bool { self == RunStatus::Ok }
    /// The name as in `summary.json` (`ok`, `setup_error`, ...).
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Running => "running",
            RunStatus::SetupError => "setup_error",
            RunStatus::LaunchFailed => "launch_failed",
            RunStatus::SumoDied => "sumo_died",
            RunStatus::PlannerError => "planner_error",
            RunStatus::Timeout => "timeout",
            RunStatus::Interrupted => "interrupted",
        }
    }
}

/// The `summary.json` spelling, so printed lines and files agree.
impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result { f.write_str(self.name()) }
}

/// Versions of the programs involved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Versions {
    /// ceim's crate version.
    pub ceim: String,
    /// SUMO's version string (empty when SUMO did not start).
    pub sumo: String,
}

/// Median and 95th percentile of a duration sample, in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Stat {
    /// Median, in seconds.
    pub median_s: f64,
    /// 95th percentile, in seconds.
    pub p95_s: f64,
}

impl Stat {
    /// From a sample (seconds); zeros when empty.
    pub fn of(xs: &[f64]) -> Stat {
        crate::report::metrics::median_p95(xs).map(|(m, p)| Stat { median_s: m, p95_s: p }).unwrap_or_default()
    }
}

/// Wall time per planner stage over all cycles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct StageStats {
    /// Paths, libraries and preferences.
    pub library: Stat,
    /// Risk map and CE instance.
    pub risk: Stat,
    /// CE solve.
    pub ce: Stat,
    /// Sampling and safety layer.
    pub sample: Stat,
    /// Refinement.
    pub refine: Stat,
    /// Whole planning cycle.
    pub cycle: Stat,
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// One executed body outside the cells the IM checked (`RunSummary::occupancy_examples`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OccupancyExample {
    /// Simulation time, s.
    pub time_s: f64,
    /// The vehicle.
    pub vehicle: String,
    /// The grid cell `[x, y]`.
    pub cell: [i32; 2],
}

/// Per-vehicle summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleSummary {
    /// Vehicle id.
    pub id: String,
    /// Approach arm.
    pub approach: String,
    /// Movement.
    pub turn: String,
    /// Length, in metres.
    pub length_m: f64,
    /// Whether it reached the end of its route.
    pub arrived: bool,
    /// Stops after moving (see `crate::report::metrics`): the vehicle's stops.
    pub brakes: u32,
    /// Largest |jerk| of its executed motion while the controller drove it (SUMO's accelerations
    /// differenced over one SUMO step), m/s³; 0 when it was never driven (`sumo-*` methods).
    #[serde(default)]
    pub max_jerk_mps3: f64,
    /// When its centre entered the control zone, in seconds (simulation time).
    pub zone_entry_s: Option<f64>,
    /// When its centre left the control zone, in seconds.
    pub zone_exit_s: Option<f64>,
    /// Distance along its route polyline where it enters the junction box, in metres.
    pub box_in_m: f64,
    /// Distance along its route polyline where it leaves the junction box, in metres.
    pub box_out_m: f64,
    /// SUMO lanes of its route (incoming, internal…, outgoing).
    pub lanes: Vec<String>,
}

fn guard_default() -> bool { true }

/// The fields of `summary.json` that are wall-clock measurements (timings, rates, counts of
/// cycles longer than a wall-time budget) and so differ from run to run; every other field
/// depends only on (scenario, method, seed, guard) — see `docs/reproducibility.md`.
pub const WALL_CLOCK_FIELDS: &[&str] =
    &["stages", "planner_capacity_hz", "controller_step", "sumo_step", "wall_time_s", "sumo_launch_s", "planning_wall_s", "real_time_factor", "cycles_over_budget"];

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// `summary.json`. Wall-clock fields: [`WALL_CLOCK_FIELDS`] (marked "wall clock" below).
/// `Default`: an empty summary of a run that is starting (status `running`, every count 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub scenario_file: String,
    /// Planning method (`ce`).
    pub method: String,
    /// Seed (SUMO `--seed` and the planner's RNG).
    pub seed: u64,
    /// Program versions.
    pub versions: Versions,
    /// How the run ended.
    pub status: RunStatus,
    /// Details when `status` is not `ok`.
    pub message: Option<String>,
    /// Start until the last vehicle leaves the control zone, in seconds (`None` if one never did).
    pub t_total_s: Option<f64>,
    /// Minimum centre-to-centre distance between vehicles of different approaches, in metres.
    pub d_min_m: Option<f64>,
    /// When and between whom `d_min_m` happened: `d_m` (= `d_min_m`), simulation time `time_s`
    /// and the two vehicles' ids `a` and `b` (`a` the smaller id; different approaches).
    pub d_min_at: Option<ClosestPair>,
    /// Number of SUMO-reported collisions.
    pub collisions: usize,
    /// SUMO's collision output entries.
    pub collision_events: Vec<CollisionEvent>,
    /// Episodes of two vehicle bodies overlapping (geometric check, see `crate::report::metrics`).
    pub overlaps: usize,
    /// The overlap episodes.
    pub overlap_events: Vec<OverlapEvent>,
    /// Planning cycles run.
    pub planning_cycles: u64,
    /// Planner capacity: cycles per wall second spent planning (1 / mean cycle compute time), in
    /// hertz (wall clock) — how often the planner *could* replan, not how often it did (that is
    /// `planning_period_s`). Summaries before this name called it `planning_hz` (still read).
    #[serde(alias = "planning_hz")]
    pub planner_capacity_hz: f64,
    /// The replanning period the run used (`planner.planning_period_s`), in seconds.
    #[serde(default)]
    pub planning_period_s: f64,
    /// Cycles in which the CE solver fell back to `p0` or failed.
    pub ce_fallbacks: u64,
    /// Planning cycles per CE solver status (`optimal`, `feasible`, `fallback_p0`, `budget`:
    /// the work budget `[planner] ce_budget` ran out); empty for methods without a CE stage.
    #[serde(default)]
    pub ce_status_counts: std::collections::BTreeMap<String, u64>,
    /// Whether the controller's safety guard and deadlock breaker were on (`[controller] guard`;
    /// summaries written before the switch existed had it on).
    #[serde(default = "guard_default")]
    pub guard: bool,
    /// Stop commands of the controller's last-line safety guard (vehicles × SUMO steps).
    #[serde(default)]
    pub guard_interventions: u64,
    /// Vehicles the controller's deadlock breaker released (see `crate::sumo::cosim`).
    #[serde(default)]
    pub deadlock_breaks: u64,
    /// Vehicle-cycles whose trajectory refinement fell back (braking profile, see
    /// `crate::core::refine`).
    #[serde(default)]
    pub qp_fallbacks: u64,
    /// Of those, the vehicle-cycles of vehicles the controller drove (taken over, not handed
    /// back to SUMO): the fallbacks that became commands. `qp_fallbacks` also counts vehicles
    /// already handed back behind the box, whose refinement is computed but not used.
    #[serde(default)]
    pub qp_fallbacks_controlled: u64,
    /// Vehicle-cycles of planned vehicles the controller drove: `qp_fallbacks_controlled` of
    /// them fell back (`refine_fallback_share`).
    #[serde(default)]
    pub controlled_plan_cycles: u64,
    /// `qp_fallbacks_controlled / controlled_plan_cycles` (0 without cycles), dimensionless.
    #[serde(default)]
    pub refine_fallback_share: f64,
    /// Largest |jerk| of a vehicle's executed motion while the controller drove it (SUMO's
    /// accelerations differenced over one SUMO step), m/s³.
    #[serde(default)]
    pub max_jerk_mps3: f64,
    /// `motion = "body"`: controlled vehicle × SUMO steps whose executed body was checked against
    /// the cells the IM checked for that moment (`sumo::cosim`, "plan = motion").
    #[serde(default)]
    pub occupancy_checks: u64,
    /// Of those, the ones whose body covered a cell outside them (0: the plan is the motion).
    #[serde(default)]
    pub occupancy_violations: u64,
    /// The first (at most 5) of them: simulation time (s), vehicle, and the grid cell `[x, y]`
    /// its body covered outside the checked cells.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub occupancy_examples: Vec<OccupancyExample>,
    /// Failed refinement QPs written to `qp-dumps/` (see `crate::report::qp_dumps`).
    #[serde(default)]
    pub qp_dumps_written: u64,
    /// Failed refinement QPs not written (repeated vehicle and reason, or past
    /// `[output] max_qp_dumps`).
    #[serde(default)]
    pub qp_dumps_skipped: u64,
    /// Wall time per planner stage (wall clock).
    pub stages: StageStats,
    /// Controller overhead per SUMO step (everything but the step round trip), in seconds (wall
    /// clock).
    pub controller_step: Stat,
    /// SUMO step round trip (TraCI message and SUMO's own step), in seconds (wall clock).
    pub sumo_step: Stat,
    /// Simulated time, in seconds.
    pub sim_time_s: f64,
    /// Wall time of the whole run (launch to close), in seconds (wall clock).
    pub wall_time_s: f64,
    /// Wall time to start SUMO and connect (part of `wall_time_s`), in seconds (wall clock).
    pub sumo_launch_s: f64,
    /// Wall time spent in planning cycles (part of `wall_time_s`), in seconds (wall clock).
    pub planning_wall_s: f64,
    /// Simulated over wall time (wall clock).
    pub real_time_factor: f64,
    /// Per-vehicle summaries.
    pub vehicles: Vec<VehicleSummary>,
    /// Planning cycles whose wall time exceeded `planner.planning_period_s` (wall clock). A
    /// count for the report only: SUMO waits for the planner, the commands still apply at the
    /// same simulated time, and no decision depends on it.
    #[serde(default)]
    pub cycles_over_budget: u64,
    /// Continuous-traffic metrics (scenarios with a `[flow]` section), from SUMO's tripinfo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow: Option<crate::report::flows::FlowMetrics>,
}

impl Summary {
    /// Write `summary.json` (pretty, trailing newline, numbers to [`SIGNIFICANT_DIGITS`])
    /// atomically (temp file + rename).
    pub fn write(&self, dir: &Path) -> Result<(), OutputError> {
        let file = dir.join("summary.json");
        let tmp = dir.join("summary.json.tmp");
        let mut text = to_json_rounded(self).map_err(|source| OutputError::Json { file: file.clone(), source })?;
        text.push('\n');
        std::fs::write(&tmp, text).map_err(|source| OutputError::Io { file: tmp.clone(), source })?;
        std::fs::rename(&tmp, &file).map_err(|source| OutputError::Io { file, source })
    }
    /// Read a `summary.json`.
    pub fn read(dir: &Path) -> Result<Summary, OutputError> {
        let file = dir.join("summary.json");
        let text = std::fs::read_to_string(&file).map_err(|source| OutputError::Io { file: file.clone(), source })?;
        serde_json::from_str(&text).map_err(|source| OutputError::Json { file, source })
    }
}

/// Significant digits of the floating-point numbers in `summary.json` (`11.649999999999999` →
/// `11.65`, a 40.7215 µs stage median `4.07215e-5`): beyond the resolution of any quantity in it.
pub const SIGNIFICANT_DIGITS: usize = 6;

/// `x` rounded to `digits` significant digits.
pub fn round_significant(x: f64, digits: usize) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{:.*e}", digits.saturating_sub(1), x).parse().unwrap_or(x)
}

/// Pretty JSON whose floats are rounded to [`SIGNIFICANT_DIGITS`] (field order kept).
pub fn to_json_rounded<T: Serialize>(v: &T) -> Result<String, serde_json::Error> {
    let mut buf = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(&mut buf, Rounding(serde_json::ser::PrettyFormatter::new()));
    v.serialize(&mut ser)?;
    Ok(String::from_utf8(buf).expect("serde_json writes UTF-8"))
}

/// serde_json's pretty formatter, with floats rounded.
struct Rounding<'a>(serde_json::ser::PrettyFormatter<'a>);

impl serde_json::ser::Formatter for Rounding<'_> {
    fn write_f64<W: ?Sized + std::io::Write>(&mut self, w: &mut W, value: f64) -> std::io::Result<()> {
        write!(w, "{:?}", round_significant(value, SIGNIFICANT_DIGITS))
    }
    fn begin_array<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.begin_array(w) }
    fn end_array<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.end_array(w) }
    fn begin_array_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W, first: bool) -> std::io::Result<()> { self.0.begin_array_value(w, first) }
    fn end_array_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.end_array_value(w) }
    fn begin_object<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.begin_object(w) }
    fn end_object<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.end_object(w) }
    fn begin_object_key<W: ?Sized + std::io::Write>(&mut self, w: &mut W, first: bool) -> std::io::Result<()> { self.0.begin_object_key(w, first) }
    fn begin_object_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.begin_object_value(w) }
    fn end_object_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> { self.0.end_object_value(w) }
}

/// One row of `vehicles.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleRow {
    /// Run seed.
    pub seed: u64,
    /// Simulation time, in seconds (column `t_s`).
    #[serde(rename = "t_s", alias = "t")]
    pub t: f64,
    /// Vehicle id.
    pub id: String,
    /// Centre x, in metres (column `x_m`).
    #[serde(rename = "x_m", alias = "x")]
    pub x: f64,
    /// Centre y, in metres (column `y_m`).
    #[serde(rename = "y_m", alias = "y")]
    pub y: f64,
    /// Distance along its route polyline, in metres.
    pub along_m: f64,
    /// Speed, in metres per second (column `speed_mps`).
    #[serde(rename = "speed_mps", alias = "speed")]
    pub speed: f64,
    /// Acceleration, in metres per second squared (column `accel_mps2`).
    #[serde(rename = "accel_mps2", alias = "accel")]
    pub accel: f64,
    /// Speed commanded by the IM for the coming step (empty when not controlled), in m/s
    /// (column `cmd_speed_mps`).
    #[serde(rename = "cmd_speed_mps", alias = "cmd_speed")]
    pub cmd_speed: Option<f64>,
    /// Whether the centre is in the control zone (IM-controlled).
    pub in_zone: bool,
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// One row of `plans.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRow {
    /// Run seed.
    pub seed: u64,
    /// Planning cycle.
    pub cycle: u64,
    /// Simulation time of the snapshot, in seconds (column `t_s`).
    #[serde(rename = "t_s", alias = "t")]
    pub t: f64,
    /// Vehicle id.
    pub id: String,
    /// Planner status of the vehicle (`planned`, `not_yet_in_grid`, …).
    pub status: String,
    /// Its along-route distance in the snapshot, in metres.
    pub along_m: f64,
    /// Current path index `l`.
    pub l: Option<usize>,
    /// Library size.
    pub library_size: usize,
    /// Index of the chosen trajectory (empty for the safety layer's hold).
    pub chosen: Option<usize>,
    /// How it was chosen.
    pub sample_kind: String,
    /// `p0` of the chosen trajectory.
    pub p0_chosen: Option<f64>,
    /// Recommended `p` of the chosen trajectory.
    pub p_chosen: Option<f64>,
    /// CE objective at `p0`.
    pub ce_objective_p0: f64,
    /// CE objective at the recommendation.
    pub ce_objective: f64,
    /// CE solver status.
    pub ce_status: String,
    /// Refinement: `optimal`, `fast_path`, `active_set`, `fallback: <reason>`, `relaxed …`, or
    /// `error: <why>` (empty when the vehicle was not planned).
    pub refine_status: String,
    /// The chosen grid trajectory: path indices, `;`-separated.
    pub path_indices: String,
    /// The chosen grid trajectory: cells `x:y`, `;`-separated.
    pub cells: String,
    /// All `p0`, `;`-separated.
    pub p0: String,
    /// All recommended `p`, `;`-separated.
    pub p: String,
}

/// An incrementally written CSV file (header once, flushed after each batch).
pub struct CsvLog {
    file: PathBuf,
    w: csv::Writer<File>,
}

impl CsvLog {
    /// Create (truncate) a CSV file.
    pub fn create(file: &Path) -> Result<CsvLog, OutputError> {
        let w = csv::Writer::from_path(file).map_err(|source| OutputError::Csv { file: file.to_path_buf(), source })?;
        Ok(CsvLog { file: file.to_path_buf(), w })
    }
    /// Append one row.
    pub fn row<T: Serialize>(&mut self, r: &T) -> Result<(), OutputError> {
        self.w.serialize(r).map_err(|source| OutputError::Csv { file: self.file.clone(), source })
    }
    /// Flush to the file.
    pub fn flush(&mut self) -> Result<(), OutputError> {
        self.w.flush().map_err(|source| OutputError::Io { file: self.file.clone(), source })
    }
}

/// Read every row of a CSV file.
pub fn read_csv<T: for<'de> Deserialize<'de>>(file: &Path) -> Result<Vec<T>, OutputError> {
    let mut r = csv::Reader::from_path(file).map_err(|source| OutputError::Csv { file: file.to_path_buf(), source })?;
    r.deserialize().collect::<Result<Vec<T>, _>>().map_err(|source| OutputError::Csv { file: file.to_path_buf(), source })
}

/// Join numbers with `;` (6 significant decimals).
pub fn join_f64(xs: &[f64]) -> String {
    xs.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(";")
}

/// Split a `;`-joined list of numbers (empty string → empty list; bad entries skipped).
pub fn split_f64(s: &str) -> Vec<f64> {
    s.split(';').filter(|x| !x.is_empty()).filter_map(|x| x.parse().ok()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_numbers_are_rounded_in_field_order() {
        assert_eq!(round_significant(11.649999999999999, 6), 11.65);
        assert_eq!(round_significant(0.000040721499999993305, 6), 4.07215e-5);
        #[derive(Serialize)]
        struct T {
            z: f64,
            a: f64,
            n: u64,
            none: Option<f64>,
        }
        let text = to_json_rounded(&T { z: 0.1 + 0.2, a: 11.649999999999999, n: 18446744073709551615, none: None }).unwrap();
        assert_eq!(text, "{\n  \"z\": 0.3,\n  \"a\": 11.65,\n  \"n\": 18446744073709551615,\n  \"none\": null\n}");
        // Old summaries (planning_hz) still read.
        let v = serde_json::json!({"planning_hz": 3.5});
        #[derive(Deserialize)]
        struct Old {
            #[serde(alias = "planning_hz")]
            planner_capacity_hz: f64,
        }
        assert_eq!(serde_json::from_value::<Old>(v).unwrap().planner_capacity_hz, 3.5);
    }

    #[test]
    fn csv_headers_carry_units() {
        let dir = std::env::temp_dir().join(format!("ceim-output-units-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("v.csv");
        let mut log = CsvLog::create(&f).unwrap();
        log.row(&VehicleRow { seed: 7, t: 0.05, id: "a".into(), x: 1.0, y: -0.15, along_m: 0.5, speed: 0.5, accel: 0.0, cmd_speed: None, in_zone: false }).unwrap();
        log.flush().unwrap();
        let text = std::fs::read_to_string(&f).unwrap();
        assert!(text.starts_with("seed,t_s,id,x_m,y_m,along_m,speed_mps,accel_mps2,cmd_speed_mps,in_zone\n"), "{text}");
        // Files written before the units still read.
        std::fs::write(&f, "seed,t,id,x,y,along_m,speed,accel,cmd_speed,in_zone\n7,0.05,a,1,-0.15,0.5,0.5,0,,false\n").unwrap();
        let back: Vec<VehicleRow> = read_csv(&f).unwrap();
        assert_eq!(back[0].speed, 0.5);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn csv_round_trip_and_flush() {
        let dir = std::env::temp_dir().join(format!("ceim-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("v.csv");
        let mut log = CsvLog::create(&f).unwrap();
        let r = VehicleRow { seed: 7, t: 0.05, id: "a".into(), x: 1.0, y: -0.15, along_m: 0.5, speed: 0.5, accel: 0.0, cmd_speed: None, in_zone: false };
        log.row(&r).unwrap();
        log.flush().unwrap();
        // Readable while the writer is still open (a killed run keeps its rows).
        let back: Vec<VehicleRow> = read_csv(&f).unwrap();
        assert_eq!(back, vec![r]);
        assert_eq!(split_f64(&join_f64(&[0.25, 0.75])), vec![0.25, 0.75]);
        std::fs::remove_dir_all(&dir).ok();
    }
}
