//! Scenario files (TOML): the crossroad, the SUMO network, planner settings, vehicle types and
//! vehicles. `Scenario::load` reads, parses (unknown fields are errors) and validates; every error
//! names the file and the field.

use crate::core::ids::VehicleId;
use crate::core::settings::{
    Approach, CrossroadGeometry, InvalidSetting, PlannerSettings, Preference, Turn, VehicleLimits,
};
use crate::core::units::{Meters, MetersPerSecond, Seconds};
pub use crate::sumo::method::MajorRoad;
use crate::sumo::method::MethodId;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read, or is not valid TOML or does not match the schema (unknown
    /// field, wrong type; the parser's message names the field and line).
    #[error(transparent)]
    File(#[from] crate::error::FileError),
    /// A value is out of range or inconsistent.
    #[error("{file}: {source}")]
    Invalid {
        /// The scenario file.
        file: PathBuf,
        /// The field and reason.
        source: InvalidSetting,
    },
}

/// SUMO-side settings of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SumoSettings {
    /// The SUMO network file, relative to the scenario file.
    pub net: PathBuf,
    /// SUMO's simulation step length (`--step-length`), in seconds.
    pub step_length_s: Seconds,
    /// Give up when the simulation has not finished after this much simulated time, in seconds.
    pub max_sim_time_s: Seconds,
    /// The major road of SUMO's own junction control (`sumo-*` methods; no unit): `"east-west"`
    /// (the default) or `"north-south"`. It picks the net variant: under `sumo-priority` the
    /// minor road yields, and the signal programs of `sumo-tls-*` serve the major road's
    /// approaches first (`sumo-nets/README.md`). Planner methods ignore it.
    pub major_road: MajorRoad,
}

impl Default for SumoSettings {
    fn default() -> Self {
        Self {
            net: PathBuf::from("../../sumo-nets/lab/crossroad.net.xml"),
            step_length_s: Seconds(0.05),
            max_sim_time_s: Seconds(120.0),
            major_road: MajorRoad::EastWest,
        }
    }
}

/// Closed-loop controller settings (`[controller]`, beyond the paper; see `crate::sumo::cosim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSettings {
    /// The last-line safety guard and the deadlock breaker of the controller (on/off, no unit).
    /// On (the default): every SUMO step a controlled vehicle whose predicted body would
    /// overlap another's is told to stop, and an all-standing deadlock is broken. Off: the
    /// vehicles execute exactly what the method planned, so the method's own safety is measured
    /// (`ceim run/compare/batch --no-guard`).
    pub guard: bool,
}

impl Default for ControllerSettings {
    fn default() -> Self { Self { guard: true } }
}

/// Result-folder settings of `ceim run` (`[output]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSettings {
    /// Most failed refinement QPs written to `<out>/qp-dumps/` per run (files, no unit); only
    /// the first per vehicle and distinct reason is written, the rest are counted in
    /// `summary.json` (`qp_dumps_skipped`). 0 writes none.
    pub max_qp_dumps: usize,
}

impl Default for OutputSettings {
    fn default() -> Self { Self { max_qp_dumps: 20 } }
}

/// One vehicle of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// Vehicle id (also its SUMO id).
    pub id: String,
    /// The arm the vehicle comes from.
    pub approach: Approach,
    /// Its movement through the junction.
    pub turn: Turn,
    /// Lane index on the approach, 0 = rightmost.
    #[serde(default)]
    pub lane: u32,
    /// Distance from the vehicle's centre to the edge of the junction box when it is inserted,
    /// in metres.
    pub start_offset_m: Meters,
    /// Simulation time at which the vehicle is inserted, in seconds.
    #[serde(default)]
    pub depart_s: Seconds,
    /// Speed at insertion, in metres per second.
    #[serde(default)]
    pub depart_speed_mps: MetersPerSecond,
    /// MNL `alpha` (eq. 5), dimensionless.
    #[serde(default)]
    pub alpha: f64,
    /// MNL `beta` (eq. 5), dimensionless.
    #[serde(default = "one")]
    pub beta: f64,
    /// Name of an entry of `[vtypes]`.
    #[serde(default = "default_vtype")]
    pub vtype: String,
}

fn one() -> f64 { 1.0 }
fn default_vtype() -> String { "car".to_string() }

impl VehicleSpec {
    /// The typed id.
    pub fn vehicle_id(&self) -> VehicleId { VehicleId::new(&self.id) }
    /// The MNL parameters.
    pub fn preference(&self) -> Preference { Preference { alpha: self.alpha, beta: self.beta } }
}

/// Grid settings of the `fcfs` baseline that differ from `[planner]` (`[fcfs]`; each field unset =
/// the planner's value). FCFS requests library trajectories that must be kinematically reachable
/// and cross the whole box within the horizon; at a fine grid step the m-limited library has no
/// slow enough start from rest and the horizon is too short to cross, so waiting vehicles are
/// never granted (measured at 0.36 s on the road files: timeouts). The road scenario files give
/// it the 1 s grid step it runs live with.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FcfsSettings {
    /// FCFS's grid step (temporal resolution of its reservation table), in seconds (> 0).
    pub step_s: Option<Seconds>,
    /// FCFS's replanning period, in seconds (> 0).
    pub planning_period_s: Option<Seconds>,
    /// FCFS's horizon, in grid steps (1..=24).
    pub horizon_steps: Option<u32>,
}

/// Which set of choices a scenario runs with (`profile`, top level of the file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// ceim's defaults and the file's settings as written (README "Where ceim differs from the
    /// paper").
    #[default]
    Ceim,
    /// The paper exactly: every beyond-the-paper switch is set to the paper's reading whatever the
    /// file says — `planner.motion = "paper"` (one cell per step, Bézier refinement),
    /// `planner.safety_layer = false` (independent sampling), `planner.recommendation =
    /// "least-risk"`, `planner.commit_box`, `planner.clear_box`, `planner.even_runs`,
    /// `planner.arc_moves`, `planner.kinematic_filter`, `planner.ce_warm_start` off,
    /// `planner.floor_draws` on, `planner.risk_form = "product"`, `planner.service_order =
    /// "nearest"`, `planner.keep_gap`, `planner.hold_behind` and `planner.queue_into_box` off, and `controller.guard = false` (no last-line guard, no deadlock breaker). The grid,
    /// horizon, preferences and the scenario itself stay as written.
    Paper,
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used in output rows.
    pub name: String,
    /// `ceim` (default) or `paper`: the paper's reading of every beyond-the-paper switch
    /// ([`Profile`]).
    pub profile: Profile,
    /// What the scenario is and how its initial states were chosen.
    pub description: String,
    /// Seed for SUMO (`--seed`) and for the planner's RNG.
    pub seed: u64,
    /// Crossroad geometry (must match the SUMO network).
    pub geometry: CrossroadGeometry,
    /// Planner parameters.
    pub planner: PlannerSettings,
    /// SUMO settings.
    pub sumo: SumoSettings,
    /// Closed-loop controller settings.
    pub controller: ControllerSettings,
    /// The `fcfs` baseline's own grid settings ([`FcfsSettings`]).
    pub fcfs: FcfsSettings,
    /// Result-folder settings.
    pub output: OutputSettings,
    /// Vehicle types by name.
    pub vtypes: BTreeMap<String, VehicleLimits>,
    /// The vehicles.
    pub vehicles: Vec<VehicleSpec>,
    /// Continuous arrivals (optional): vehicles generated from the seed, see [`FlowSpec`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flow: Option<FlowSpec>,
    /// Index in `vehicles` from which the vehicles were generated by [`Scenario::expand_flows`]
    /// (not a file field).
    #[serde(skip)]
    pub generated_from: Option<usize>,
}

/// Continuous arrivals: per approach a Poisson stream of vehicles (exponential headways, at least
/// `min_headway_s` apart) with turning ratios, generated from the run's seed
/// ([`Scenario::expand_flows`]) as ordinary vehicles `<approach initial>.<k>` (e.g. `n.12`),
/// inserted with SUMO's insertion checks (a vehicle whose insertion point is blocked by a queue
/// waits: tripinfo `departDelay`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSpec {
    /// Arrivals are generated over `[0, duration_s)`, in seconds; the run then lasts until every
    /// vehicle has left (at most `sumo.max_sim_time_s`).
    pub duration_s: Seconds,
    /// Vehicles departing before this time are excluded from the metrics, in seconds.
    #[serde(default)]
    pub warmup_s: Seconds,
    /// Smallest headway between two departures of one approach, in seconds.
    #[serde(default = "one_second")]
    pub min_headway_s: Seconds,
    /// Distance from the vehicle's centre to the edge of the junction box at insertion, in metres.
    pub start_offset_m: Meters,
    /// Speed at insertion, in metres per second.
    pub depart_speed_mps: MetersPerSecond,
    /// Name of an entry of `[vtypes]`.
    #[serde(default = "default_vtype")]
    pub vtype: String,
    /// MNL `alpha` of every generated vehicle (eq. 5), dimensionless.
    #[serde(default)]
    pub alpha: f64,
    /// MNL `beta` of every generated vehicle (eq. 5), dimensionless.
    #[serde(default = "one")]
    pub beta: f64,
    /// The approaches with traffic (each at most once).
    pub approaches: Vec<ApproachFlow>,
}

/// The demand of one approach.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApproachFlow {
    /// The arm.
    pub approach: Approach,
    /// Mean arrival rate, in vehicles per hour.
    pub vehicles_per_hour: f64,
    /// Share of straight movements (the three shares are normalised by their sum), dimensionless.
    #[serde(default)]
    pub straight: f64,
    /// Share of left turns, dimensionless.
    #[serde(default)]
    pub left: f64,
    /// Share of right turns, dimensionless.
    #[serde(default)]
    pub right: f64,
}

fn one_second() -> Seconds { Seconds(1.0) }

impl FlowSpec {
    /// Total demand over the approaches, in vehicles per hour.
    pub fn total_vehicles_per_hour(&self) -> f64 { self.approaches.iter().map(|a| a.vehicles_per_hour).sum() }

    /// Check the values (field names under `prefix`, e.g. `flow`).
    pub fn validate(&self, prefix: &str, vtypes: &BTreeMap<String, VehicleLimits>, geometry: &CrossroadGeometry) -> Result<(), InvalidSetting> {
        let f = |n: &str| format!("{prefix}.{n}");
        if !(self.duration_s.0 > 0.0 && self.duration_s.0.is_finite()) {
            return Err(InvalidSetting::new(f("duration_s"), "must be > 0"));
        }
        if !(self.warmup_s.0 >= 0.0 && self.warmup_s.0 < self.duration_s.0) {
            return Err(InvalidSetting::new(f("warmup_s"), "must be in [0, duration_s)"));
        }
        if !(self.min_headway_s.0 > 0.0 && self.min_headway_s.0.is_finite()) {
            return Err(InvalidSetting::new(f("min_headway_s"), "must be > 0"));
        }
        let Some(vt) = vtypes.get(&self.vtype) else {
            return Err(InvalidSetting::new(f("vtype"), format!("unknown vtype {:?}", self.vtype)));
        };
        if !(self.start_offset_m.0 >= 0.0 && self.start_offset_m.0 < geometry.arm_length_m.0) {
            return Err(InvalidSetting::new(f("start_offset_m"), "must be in [0, geometry.arm_length_m)"));
        }
        if self.start_offset_m.0 < 0.5 * vt.length_m.0 {
            return Err(InvalidSetting::new(f("start_offset_m"), "puts the front bumper inside the junction box: must be >= half the vehicle length"));
        }
        if !(self.depart_speed_mps.0 >= 0.0 && self.depart_speed_mps.0 <= vt.max_speed_mps.0) {
            return Err(InvalidSetting::new(f("depart_speed_mps"), "must be in [0, vtype max_speed_mps]"));
        }
        if !self.alpha.is_finite() {
            return Err(InvalidSetting::new(f("alpha"), "must be finite"));
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(InvalidSetting::new(f("beta"), "must be finite and >= 0"));
        }
        if self.approaches.is_empty() {
            return Err(InvalidSetting::new(f("approaches"), "must name at least one approach"));
        }
        for (i, a) in self.approaches.iter().enumerate() {
            let g = |n: &str| format!("{prefix}.approaches[{i}].{n}");
            if self.approaches[..i].iter().any(|b| b.approach == a.approach) {
                return Err(InvalidSetting::new(g("approach"), format!("{} appears twice", a.approach.name())));
            }
            // Above 1 vehicle per min_headway the stream cannot be realised.
            if !(a.vehicles_per_hour >= 0.0 && a.vehicles_per_hour * self.min_headway_s.0 < 3600.0) {
                return Err(InvalidSetting::new(g("vehicles_per_hour"), "must be >= 0 and below 3600 / min_headway_s"));
            }
            for (n, x) in [("straight", a.straight), ("left", a.left), ("right", a.right)] {
                if !(x.is_finite() && x >= 0.0) {
                    return Err(InvalidSetting::new(g(n), "must be finite and >= 0"));
                }
            }
            if !(a.straight + a.left + a.right > 0.0) {
                return Err(InvalidSetting::new(g("straight"), "the turning shares must not all be 0"));
            }
        }
        Ok(())
    }

    /// The generated vehicles for `seed`, sorted by departure time (ties: approach order).
    ///
    /// Per approach `a` (stream `a` of a ChaCha8 generator seeded with `seed`): headways
    /// `max(Exp(rate), min_headway_s)` from a first arrival `Exp(rate)` after 0, then a turn drawn
    /// from the shares; arrivals at or after `duration_s` are dropped.
    pub fn generate(&self, seed: u64) -> Vec<VehicleSpec> {
        use rand::{RngExt, SeedableRng};
        let mut out = Vec::new();
        for a in &self.approaches {
            let k_app = Approach::ALL.iter().position(|&x| x == a.approach).unwrap_or(0) as u64;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xf10f_0000);
            rng.set_stream(k_app + 1);
            if a.vehicles_per_hour <= 0.0 {
                continue;
            }
            let rate = a.vehicles_per_hour / 3600.0;
            let exp = |rng: &mut rand_chacha::ChaCha8Rng| -> f64 {
                let u: f64 = rng.random::<f64>();
                -(1.0 - u).ln() / rate
            };
            let total = a.straight + a.left + a.right;
            let mut t = exp(&mut rng);
            let mut k = 0usize;
            while t < self.duration_s.0 {
                let u: f64 = rng.random::<f64>() * total;
                let turn = if u < a.straight {
                    Turn::Straight
                } else if u < a.straight + a.left {
                    Turn::Left
                } else {
                    Turn::Right
                };
                out.push(VehicleSpec {
                    id: format!("{}.{k}", &a.approach.name()[..1]),
                    approach: a.approach,
                    turn,
                    lane: 0,
                    start_offset_m: self.start_offset_m,
                    // Millisecond resolution: the route file has 3 decimals.
                    depart_s: Seconds((t * 1000.0).round() / 1000.0),
                    depart_speed_mps: self.depart_speed_mps,
                    alpha: self.alpha,
                    beta: self.beta,
                    vtype: self.vtype.clone(),
                });
                k += 1;
                t += exp(&mut rng).max(self.min_headway_s.0);
            }
        }
        out.sort_by(|a, b| a.depart_s.0.total_cmp(&b.depart_s.0).then_with(|| a.id.cmp(&b.id)));
        out
    }
}

impl Default for Scenario {
    fn default() -> Self {
        let mut vtypes = BTreeMap::new();
        vtypes.insert("car".to_string(), VehicleLimits::default());
        Self {
            name: "unnamed".to_string(),
            profile: Profile::Ceim,
            description: String::new(),
            seed: 1,
            geometry: CrossroadGeometry::default(),
            planner: PlannerSettings::default(),
            sumo: SumoSettings::default(),
            controller: ControllerSettings::default(),
            fcfs: FcfsSettings::default(),
            output: OutputSettings::default(),
            vtypes,
            vehicles: Vec::new(),
            flow: None,
            generated_from: None,
        }
    }
}

impl Scenario {
    /// Read, parse and validate a scenario file. Relative paths inside it (the net) are resolved
    /// against the file's folder.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| crate::error::FileError::Io { file: path.to_path_buf(), source })?;
        if text.parse::<toml::Table>().is_ok_and(|t| t.is_empty()) {
            return Err(crate::error::FileError::parse(path, "the file is empty (no settings, no vehicles)").into());
        }
        let mut s = Scenario::parse(&text).map_err(|message| crate::error::FileError::parse(path, message))?;
        if s.sumo.net.is_relative() {
            let dir = path.parent().unwrap_or(Path::new("."));
            s.sumo.net = dir.join(&s.sumo.net);
        }
        s.validate().map_err(|source| ConfigError::Invalid { file: path.to_path_buf(), source })?;
        Ok(s)
    }

    /// Parse TOML text (no validation, but every number must be finite; the profile applied). The error is one line naming the
    /// field.
    pub fn parse(text: &str) -> Result<Scenario, String> {
        let table = text.parse::<toml::Table>().ok();
        let given = |k: &str| table.as_ref().is_none_or(|t| t.contains_key(k));
        let (planner_given, fcfs_given) = (given("planner"), given("fcfs"));
        let mut s = Self::parse_raw(text, table)?;
        if !planner_given && s.profile == Profile::Ceim {
            s.planner = s.scale_planner();
            if !fcfs_given {
                s.fcfs = s.scale_fcfs();
            }
        }
        s.apply_profile();
        Ok(s)
    }

    /// ceim's planner for a file without `[planner]` (README "Where ceim differs", "A file
    /// without `[planner]`"): cells as wide as a lane, the grid step `cell / v_max` (one cell per
    /// step is the top speed of the slowest vehicle type), replanning once per step, a horizon
    /// that covers stopping from top speed at the planner's braking (half the deceleration) plus
    /// the box and a car, and one step more (10 to 14 points: the lab files' 10, the road files'
    /// 14), and the run-through settings of the scenario files
    /// (`clear_box`, `even_runs`, `yield_risk = "above-floor"`).
    pub fn scale_planner(&self) -> PlannerSettings {
        let g = &self.geometry;
        let cell = g.lane_width_m.0;
        let lims = || self.vtypes.values();
        let v = lims().map(|l| l.max_speed_mps.0).fold(f64::INFINITY, f64::min);
        let d = lims().map(|l| l.max_decel_mps2.0).fold(f64::INFINITY, f64::min);
        let len = lims().map(|l| l.length_m.0).fold(0.0, f64::max);
        let paper = PlannerSettings::default();
        if !(cell > 0.0 && v.is_finite() && v > 0.0 && d.is_finite() && d > 0.0) {
            return paper;
        }
        let step = cell / v;
        let need = v * v / d + 2.0 * g.lanes_per_direction as f64 * cell + len;
        let n = ((need / cell).ceil() as u32 + 2).clamp(10, 14);
        PlannerSettings {
            cell_size_m: Meters(cell),
            step_s: Seconds(step),
            planning_period_s: Seconds(step),
            horizon_steps: n,
            clear_box: true,
            even_runs: true,
            yield_risk: crate::core::ce::efficient::YieldRisk::AboveFloor,
            ..paper
        }
    }

    /// `fcfs`'s own grid for a file without `[planner]` and `[fcfs]`: the planner's, unless a
    /// vehicle at rest cannot reach the next cell middle within `m + 1` of its steps at its
    /// acceleration (then its requests from rest are never reachable and it waits for good: the
    /// road files give it 1 s for this reason); then a step in which it reaches it within two
    /// (the road files' 1 s at road scale), 6 points.
    pub fn scale_fcfs(&self) -> FcfsSettings {
        let a = self.vtypes.values().map(|l| l.max_accel_mps2.0).fold(f64::INFINITY, f64::min);
        let p = &self.planner;
        if !(a.is_finite() && a > 0.0) {
            return FcfsSettings::default();
        }
        let from_rest = (2.0 * p.cell_size_m.0 / a).sqrt();
        if from_rest / (p.m as f64 + 1.0) <= p.step_s.0 {
            return FcfsSettings::default();
        }
        let step = Seconds((from_rest / 2.0 * 20.0).ceil() / 20.0);
        FcfsSettings { step_s: Some(step), planning_period_s: Some(step), horizon_steps: Some(6) }
    }

    /// Set every beyond-the-paper switch to the paper's reading if `profile = "paper"`
    /// ([`Profile::Paper`]); idempotent.
    pub fn apply_profile(&mut self) {
        if self.profile == Profile::Paper {
            let p = &mut self.planner;
            p.motion = crate::core::settings::MotionModel::Paper;
            p.safety_layer = false;
            p.recommendation = crate::core::settings::Recommendation::LeastRisk;
            p.commit_box = false;
            p.clear_box = false;
            p.even_runs = false;
            p.arc_moves = false;
            p.kinematic_filter = false;
            p.ce_warm_start = false;
            p.floor_draws = true;
            p.service_order = crate::core::settings::ServiceOrder::Nearest;
            p.risk_form = crate::core::settings::RiskForm::Product;
            p.keep_gap = false;
            p.hold_behind = false;
            p.queue_into_box = false;
            self.controller.guard = false;
        }
    }

    /// `table`: `text` parsed as a TOML table, if it parses (for the finite-number check).
    fn parse_raw(text: &str, table: Option<toml::Table>) -> Result<Scenario, String> {
        if let Some(table) = table {
            if let Some((field, x)) = non_finite(&toml::Value::Table(table), "") {
                return Err(format!("{field}: must be a finite number, not {x}"));
            }
        }
        toml::from_str(text).map_err(|e| {
            let msg = e.message().trim().to_string();
            match e.span() {
                Some(span) => {
                    let before = &text[..span.start.min(text.len())];
                    let line = before.matches('\n').count() + 1;
                    match field_at(before) {
                        Some(field) if !msg.contains(&field) => format!("line {line}: {field}: {msg}"),
                        _ => format!("line {line}: {msg}"),
                    }
                }
                None => msg,
            }
        })
    }

}

/// The first number of a TOML value that is not finite (`inf`, `nan`), with its dotted path.
fn non_finite(v: &toml::Value, path: &str) -> Option<(String, f64)> {
    match v {
        toml::Value::Float(x) if !x.is_finite() => Some((path.to_string(), *x)),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| non_finite(v, &if path.is_empty() { k.clone() } else { format!("{path}.{k}") })),
        toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, v)| non_finite(v, &format!("{path}[{i}]"))),
        _ => None,
    }
}

/// The dotted field (`table.key`) whose value starts where `before` ends, for type errors whose
/// message does not name it (e.g. `geometry.lane_width_m`).
fn field_at(before: &str) -> Option<String> {
    let line = before.rsplit('\n').next()?;
    let key = line.split_once('=')?.0.trim().trim_matches('"').to_string();
    if key.is_empty() {
        return None;
    }
    let table = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match table {
        Some(t) => format!("{t}.{key}"),
        None => key,
    })
}

impl Scenario {
    /// Append the vehicles of `flow` for `seed` (no-op without a flow section or when already
    /// expanded); they are validated like the file's vehicles. Call before building the SUMO
    /// inputs and the controller of a run.
    pub fn expand_flows(&mut self, seed: u64) -> Result<(), InvalidSetting> {
        let Some(flow) = &self.flow else { return Ok(()) };
        if self.generated_from.is_some() {
            return Ok(());
        }
        let generated = flow.generate(seed);
        self.generated_from = Some(self.vehicles.len());
        self.vehicles.extend(generated);
        self.validate()
    }

    /// The planner settings `method` runs with: `[planner]`, with `[fcfs]`'s overrides for `fcfs`.
    pub fn method_settings(&self, method: MethodId) -> PlannerSettings {
        let mut s = self.planner.clone();
        if method == MethodId::Fcfs {
            s.step_s = self.fcfs.step_s.unwrap_or(s.step_s);
            s.planning_period_s = self.fcfs.planning_period_s.unwrap_or(s.planning_period_s);
            s.horizon_steps = self.fcfs.horizon_steps.unwrap_or(s.horizon_steps);
        }
        s
    }

    /// Whether vehicle `i` of `vehicles` was generated by [`Scenario::expand_flows`].
    pub fn is_generated(&self, i: usize) -> bool { self.generated_from.is_some_and(|g| i >= g) }

    /// Check every value and cross-reference; the error names the field.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if let Some(flow) = &self.flow {
            flow.validate("flow", &self.vtypes, &self.geometry)?;
        }
        self.geometry.validate("geometry")?;
        self.planner.validate("planner")?;
        self.method_settings(MethodId::Fcfs).validate("fcfs")?;
        if !(self.sumo.step_length_s.0 > 0.0 && self.sumo.step_length_s.0 <= 1.0) {
            return Err(InvalidSetting::new("sumo.step_length_s", "must be in (0, 1]"));
        }
        if !(self.sumo.max_sim_time_s.0 > 0.0 && self.sumo.max_sim_time_s.0.is_finite()) {
            return Err(InvalidSetting::new("sumo.max_sim_time_s", "must be a finite number > 0"));
        }
        // The grid needs at least one cell across the junction box (else every plan is `no_path`).
        let box_m = 2.0 * self.geometry.half_box().0;
        if self.planner.cell_size_m.0 > box_m {
            return Err(InvalidSetting::new(
                "planner.cell_size_m",
                format!("{} m is larger than the junction box ({box_m} m = 2 × geometry.lanes_per_direction × geometry.lane_width_m)", self.planner.cell_size_m.0),
            ));
        }
        for (name, vt) in &self.vtypes {
            vt.validate(&format!("vtypes.{name}"))?;
        }
        let mut seen = HashSet::new();
        for (i, v) in self.vehicles.iter().enumerate() {
            let f = |n: &str| format!("vehicles[{i}].{n}");
            if v.id.is_empty() || v.id.contains(char::is_whitespace) {
                return Err(InvalidSetting::new(f("id"), "must be non-empty without spaces"));
            }
            if !seen.insert(v.id.as_str()) {
                if self.is_generated(i) {
                    return Err(InvalidSetting::new("flow", format!("generated id {:?} is also a vehicle id of the file", v.id)));
                }
                return Err(InvalidSetting::new(f("id"), format!("duplicate id {:?}", v.id)));
            }
            if !self.vtypes.contains_key(&v.vtype) {
                return Err(InvalidSetting::new(f("vtype"), format!("unknown vtype {:?}", v.vtype)));
            }
            if v.lane >= self.geometry.lanes_per_direction {
                return Err(InvalidSetting::new(f("lane"), "exceeds geometry.lanes_per_direction"));
            }
            if !(v.start_offset_m.0 >= 0.0 && v.start_offset_m.0 < self.geometry.arm_length_m.0) {
                return Err(InvalidSetting::new(f("start_offset_m"), "must be in [0, geometry.arm_length_m)"));
            }
            let half = 0.5 * self.vtypes[&v.vtype].length_m.0;
            if v.start_offset_m.0 < half {
                return Err(InvalidSetting::new(
                    f("start_offset_m"),
                    format!("{} m puts the front bumper inside the junction box: must be >= half the vehicle length ({half} m)", v.start_offset_m.0),
                ));
            }
            if !(v.depart_s.0 >= 0.0 && v.depart_s.0.is_finite()) {
                return Err(InvalidSetting::new(f("depart_s"), "must be >= 0"));
            }
            if !(v.depart_speed_mps.0 >= 0.0 && v.depart_speed_mps.0 <= self.vtypes[&v.vtype].max_speed_mps.0) {
                return Err(InvalidSetting::new(f("depart_speed_mps"), "must be in [0, vtype max_speed_mps]"));
            }
            if !v.alpha.is_finite() {
                return Err(InvalidSetting::new(f("alpha"), "must be finite"));
            }
            if !(v.beta.is_finite() && v.beta >= 0.0) {
                return Err(InvalidSetting::new(f("beta"), "must be finite and >= 0"));
            }
        }
        Ok(())
    }

    /// The limits of a vehicle (its vtype).
    pub fn limits(&self, v: &VehicleSpec) -> VehicleLimits { self.vtypes[&v.vtype] }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_field_is_named() {
        let e = Scenario::parse("name = 'x'\n[planner]\nmm = 3\n").unwrap_err();
        assert!(e.contains("mm") && e.contains("line 3"), "{e}");
    }

    #[test]
    fn bad_value_is_named() {
        let mut s = Scenario::default();
        s.planner.m = 0;
        assert_eq!(s.validate().unwrap_err().field, "planner.m");
    }

    #[test]
    fn defaults_validate() {
        Scenario::default().validate().unwrap();
    }

    #[test]
    fn a_file_without_planner_gets_the_scale_planner() {
        // Lab scale (the default lab car, 0.3 m lanes): the lab files' grid.
        let lab = Scenario::parse("name = 'lab'\n[geometry]\nlane_width_m = 0.3\n").unwrap();
        let p = &lab.planner;
        assert!((p.step_s.0 - 0.3).abs() < 1e-12 && p.planning_period_s == p.step_s && p.cell_size_m.0 == 0.3, "{p:?}");
        assert_eq!((p.horizon_steps, p.clear_box, p.even_runs, p.yield_risk), (10, true, true, crate::core::ce::efficient::YieldRisk::AboveFloor));
        assert_eq!(lab.fcfs, FcfsSettings::default(), "fcfs on the planner's grid at lab scale");
        lab.validate().unwrap();
        // Road scale: 5 m cells at 13.89 m/s, 14 points; fcfs on its 1 s grid as in the road files.
        let road = "name = 'road'\n[geometry]\nlane_width_m = 5.0\narm_length_m = 100.0\ncontrol_zone_m = 60.0\n[vtypes.car]\nlength_m = 5.0\nwidth_m = 1.8\nmax_speed_mps = 13.89\nmax_accel_mps2 = 2.6\nmax_decel_mps2 = 4.5\n";
        let r = Scenario::parse(road).unwrap();
        assert!((r.planner.step_s.0 - 5.0 / 13.89).abs() < 1e-12 && r.planner.horizon_steps == 14, "{:?}", r.planner);
        assert_eq!((r.fcfs.step_s, r.fcfs.horizon_steps), (Some(Seconds(1.0)), Some(6)));
        r.validate().unwrap();
        // A file with `[planner]` keeps the defaults for what it leaves out; the paper profile
        // keeps the paper's.
        let given = Scenario::parse(&format!("{road}[planner]\nm = 2\n")).unwrap();
        assert_eq!(given.planner, PlannerSettings::default());
        let paper = Scenario::parse(&format!("profile = 'paper'\n{road}")).unwrap();
        assert_eq!((paper.planner.step_s, paper.planner.horizon_steps), (Seconds(0.6), 6));
    }
}
