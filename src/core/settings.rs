//! Settings the planning core needs: planner parameters, crossroad geometry, vehicle limits and
//! personal preferences. Serde structs with `Default`, `deny_unknown_fields` and `validate()`;
//! the scenario file (`crate::config`) embeds them.

use super::units::{Meters, MetersPerSecond, MetersPerSecond2, Seconds};
use serde::{Deserialize, Serialize};

pub use super::ce::efficient::YieldRisk;

/// A settings value that failed validation: the field (dotted path) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct InvalidSetting {
    /// Dotted field path, e.g. `planner.m`.
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl InvalidSetting {
    /// An error for `field` with `reason`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }
}

fn check(ok: bool, field: &str, reason: &str) -> Result<(), InvalidSetting> {
    if ok { Ok(()) } else { Err(InvalidSetting::new(field, reason)) }
}

/// Unit of the efficiency term `s_n` of eq. (10): it decides whether the CE constraints are slack
/// (cells: `s` is small next to the entropy and risk terms) or binding (metres at road scale).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EfficiencyUnit {
    /// `s_n` = trajectory length in grid cells (the `ce-instance/1` default).
    #[default]
    Cells,
    /// `s_n` = trajectory length in metres.
    Meters,
}

/// How a space-time cell shared by three or more vehicles enters the objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiskForm {
    /// The paper's eq. (8) (default): one risk point, probability = product over all its
    /// members. A cell that a third vehicle can also reach counts two vehicles' likely meeting
    /// times the third's (small) probability of being there too: the likely meeting is nearly
    /// free.
    #[default]
    Product,
    /// Beyond the paper: one risk point per pair of members (product of two), so that three-way
    /// cells are not understated (README "Where ceim differs": "Pairwise risk").
    Pairwise,
}

/// What the IM checks and the vehicles execute (`planner.motion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionModel {
    /// Beyond the paper (default): each library trajectory is turned into the jerk-limited motion
    /// along the route the vehicle will drive (`core::motion`; stays merged into the next move),
    /// and the IM (risk points, CE, safety layer) checks the cells its *body* covers over each
    /// step (`core::occupancy`); the vehicle executes exactly that motion. The safety layer's
    /// fallback is the previous cycle's motion, followed on.
    #[default]
    Body,
    /// The paper's reading: one grid cell per vehicle and step, the Bézier corridor refinement of
    /// the sampled grid trajectory (`core::refine`) as the executed motion.
    Paper,
}

/// Which recommendation the IM hands out among the CE-feasible ones (`planner.recommendation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Recommendation {
    /// Beyond the paper: least risk first, then each vehicle's most preferred — the solver's
    /// recommendation, then vehicles in right-of-way order moved to the trajectory they prefer
    /// most (largest `p0`; the fastest at the paper's preferences) where the risk does not rise
    /// and every CE constraint still holds (`core::ce::efficient`).
    Preferred,
    /// Beyond the paper (default): as `preferred`, and a move that would raise the risk is still
    /// taken if the vehicles after the mover in right-of-way order that share a risk point with
    /// it yield (each to its least-risk vertex given the others, the most preferred within `eps`
    /// of it whose CE constraint holds), so that every CE constraint holds and the risk rises by
    /// at most the floor's mass (`eps` per vehicle over the stage): the least-risk CE that is
    /// best in right-of-way order. Among equally preferred trajectories, the one that moves first.
    #[default]
    RightOfWay,
    /// The paper's eqs. (6)–(12) as stated: the least-risk recommendation the solver reaches,
    /// whatever its efficiency (vehicles without a risk point keep `p0`).
    LeastRisk,
}
/// The order in which the IM serves vehicles beyond the paper (`planner.service_order`): the
/// order of `recommendation = "right-of-way"` (who moves to its preferred trajectory first, who
/// yields) and of the safety layer's resolution. The paper has no order (its profile leaves both
/// stages out).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ServiceOrder {
    /// The guards' right-of-way order ([`crate::core::priority`]): in the box first, then the
    /// front nearest to its box entry.
    Nearest,
    /// Default: first come, first served at each conflict ([`crate::core::priority::precedence_order`]):
    /// of two vehicles whose paths share a box cell, the one whose front can reach the first
    /// shared cell sooner (from its speed at full acceleration up to its top speed) goes first;
    /// vehicles in the box first; where the pairwise rule is cyclic, the nearest order breaks it.
    #[default]
    ConflictArrival,
}

/// Default of [`PlannerSettings::ce_budget`], in CE solver evaluations.
pub const DEFAULT_CE_BUDGET: u64 = 1500;

/// Planner parameters (paper Sects. III–V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerSettings {
    /// Maximal stay `m` at one path point, in time steps (paper: 2).
    pub m: u32,
    /// Planning horizon `N`, in time steps (paper: 6).
    pub horizon_steps: u32,
    /// Threshold `d_tor` of eq. (12), in grid cells (paper: 2).
    pub d_tor: u32,
    /// Edge length of a square grid cell, in metres (paper: 0.3 at lab scale).
    pub cell_size_m: Meters,
    /// Temporal resolution of the spatial-temporal grid: duration of one time step, in seconds.
    pub step_s: Seconds,
    /// Probability floor `epsilon` of eq. (11), dimensionless.
    pub epsilon: f64,
    /// Unit of the efficiency term `s_n` of eq. (10).
    pub efficiency_unit: EfficiencyUnit,
    /// Risk-point form for cells shared by three or more vehicles: `product` (default, the
    /// paper's eq. 8) or `pairwise` (one risk point per pair) ([`RiskForm`]).
    pub risk_form: RiskForm,
    /// Time between two planning cycles (receding horizon), in seconds (paper: ≈ 0.2, 5 Hz).
    pub planning_period_s: Seconds,
    /// Safety layer: redraw conflicting joint samples (on by default; off reproduces the paper).
    pub safety_layer: bool,
    /// Committed cells (beyond the paper; off by default): a vehicle inside the junction box, or
    /// entering it at the next step by its previous plan, keeps that plan (shifted to now) as its
    /// only trajectory, and the other vehicles' libraries drop the trajectories that would meet
    /// its cells (same cell and step, or swept across approaches), unless none would be left.
    pub commit_box: bool,
    /// Run through the box (beyond the paper; off by default, on in the lab-scale files;
    /// `motion = "body"` only): every
    /// library trajectory that would end with the vehicle's body in the junction box is
    /// continued one cell per step until the body has left the box, every other one holds its
    /// last cell, so that all libraries of a cycle share one horizon of `horizon_steps` plus the
    /// longest run through the box. Without it a vehicle may enter the box only on a trajectory
    /// that clears it within `horizon_steps`, so it slows down on approach whenever the box
    /// exit is beyond its horizon. Alg. 1's branching (and the library size) is unchanged.
    pub clear_box: bool,
    /// Even runs (beyond the paper; off by default, on in the lab-scale files; `motion =
    /// "body"` only): each stretch of a trajectory up to where it pauses (a move followed by a
    /// stay), stays before it included, is driven at one speed to the middle of its last cell,
    /// instead of through every cell's middle at its step. On a turn the route clips some cells
    /// for a few centimetres and crosses others diagonally, so the middles are unevenly spaced
    /// and "one cell per step" through them brakes and accelerates inside the box; on a straight
    /// path without stays the two readings are the same.
    pub even_runs: bool,
    /// Moves at the grid speed along the route (beyond the paper; off by default and in every
    /// scenario file, measured in `docs/paper-comparison.md` and `docs/robustness.md`;
    /// `motion = "body"` only): a move from one path cell to the
    /// next takes the time its along-route length needs at the grid speed `cell_size_m /
    /// step_s` (at most one step), a stay a whole step. On a straight path every move is one
    /// cell long, so nothing changes; on a turn the route between two cell middles is shorter
    /// (clipped corners, diagonal crossings), and one step per cell drives a turning vehicle
    /// below `v_max` from where its horizon first reaches the turn.
    pub arc_moves: bool,
    /// Warm-start the CE solver from the previous cycle (on/off): each vehicle's previous
    /// recommendation, shifted by the grid steps elapsed, is carried over to the trajectories of
    /// its new library that continue the old ones; the solver uses it as one more candidate
    /// (only if it passes its feasibility check) and its pure rounding as the first start of
    /// its pure search (kept on ties). Off by default: measured without gain (docs/flows.md).
    pub ce_warm_start: bool,
    /// Whether a vehicle's draw may land on a trajectory that the recommendation holds at eq.
    /// (11)'s floor `epsilon` (on/off). On: the paper's sampling from `p` as it is (with 34 lab /
    /// 610 road trajectories, `k·epsilon` = 0.3 % / 6.1 % per vehicle and cycle of a trajectory
    /// the IM did not recommend), and the safety layer's redraws search the whole library at
    /// random. Off (default, beyond the paper): draws and redraws are from the recommended
    /// trajectories only (those above the floor; `p` renormalised over them), and a conflict
    /// they cannot resolve is settled in the service order, each vehicle taking its most
    /// probable, then most preferred (`p0`) conflict-free trajectory: the same recommendation
    /// gives the same plan whatever the seed.
    pub floor_draws: bool,
    /// Kinematic feasibility filter (beyond the paper; off by default): before preferences,
    /// risk and CE, each vehicle's library keeps only the trajectories whose cell sequence admits
    /// a 1-D motion along its route from its current along-route position and speed within the
    /// refiner's limits (`core::feasibility`); a library where none passes stays unchanged.
    /// Vehicles committed by `commit_box` keep their committed trajectory.
    pub kinematic_filter: bool,
    /// Tolerance of the kinematic filter on every cell's along-route range, in metres (≥ 0;
    /// larger keeps more trajectories).
    pub kinematic_slack_m: Meters,
    /// Degree of the Bézier pieces of the refined trajectory (dimensionless, ≥ 4).
    pub bezier_degree: u32,
    /// What the IM checks and the vehicles execute: `body` (default) or `paper` ([`MotionModel`]).
    pub motion: MotionModel,
    /// Jerk limit of the executed motion (`motion = "body"`), in metres per second cubed (> 0).
    pub max_jerk_mps3: f64,
    /// Which CE-feasible recommendation the IM hands out: `right-of-way` (default: least risk,
    /// then each vehicle's most preferred trajectory in right-of-way order, later vehicles
    /// yielding), `preferred` (the same without yields) or `least-risk` (the paper's)
    /// ([`Recommendation`]).
    pub recommendation: Recommendation,
    /// How `recommendation = "right-of-way"` judges the risk of a move with yields: `whole`
    /// (default: the whole objective may exceed the solver's by at most `epsilon` per vehicle)
    /// or `above-floor` (the objective without the terms of eq. (11)'s floor, each at most
    /// `|I| epsilon`, must stay within the solver's) ([`YieldRisk`]).
    pub yield_risk: YieldRisk,
    /// The order in which vehicles are served by `recommendation = "right-of-way"` and the
    /// safety layer: `conflict-arrival` (default: first to reach a shared box cell first) or
    /// `nearest` (nearest to the box first) ([`ServiceOrder`]).
    pub service_order: ServiceOrder,
    /// A queue may keep its gap (beyond the paper; on by default, `motion = "body"` only): two
    /// vehicles of one approach whose cells conflict do not, if the one behind stays before its
    /// box entry and the gap between them (along their routes, at every motion sample) never
    /// shrinks below the gap they have now (`core::sample::SampleVehicle::queue`). The cells a
    /// grid step sweeps cannot tell a leader's rear leaving a cell early in the step from its
    /// follower's front entering it late: without it a follower one cell behind at the same
    /// speed conflicted with its leader, and a follower's hold could block the leader too.
    pub keep_gap: bool,
    /// A follower's hold keeps a gap behind its leader (beyond the paper; on by default, with
    /// `keep_gap`): when the one behind of two vehicles of one approach holds (the safety layer's
    /// last resort), their bodies need only stay a fifth of its length apart along their routes
    /// (at every motion sample, the follower before its box entry, the leader held at the end of
    /// its motion; SUMO's `minGap`), not off each other's cells (`core::sample::hold_stays_behind`).
    /// Without it the cells a follower's hold sweeps behind a leader that moves on made the
    /// leader yield to it: the leader held too and a car across waited for it. No effect
    /// without `keep_gap`.
    pub hold_behind: bool,
    /// A queue keeps its gap into the box (beyond the paper; on by default, with `keep_gap`):
    /// behind a leader of its lane that goes straight, the gap rule of `keep_gap` holds on past
    /// the follower's box entry, with the bodies at least a fifth of the follower's length apart
    /// there too (SUMO's `minGap`; it covers the corners of a turning follower), so a follower
    /// may enter the box right behind its leader (`core::sample::GapRule::Keep`; behind a
    /// turning leader the cells judge). Without it the cells judge a follower once it reaches its
    /// box entry: at road scale, where a body spans two 5 m cells and a step sweeps one more, a
    /// follower 7 m behind at full speed conflicted with its leader and slowed down on approach
    /// (`mpc`, which leaves following to SUMO, was faster). No effect without `keep_gap`.
    pub queue_into_box: bool,
    /// Work budget of the CE solver per planning cycle, in solver evaluations (one candidate
    /// point of its pure-profile search; an interior-point iteration counts as several,
    /// `core::ce::ipm_iteration_cost`); deterministic, never wall-clock. When it runs out the
    /// solver returns its best verified point (never worse than `p0`) with `ce_status` `budget`.
    /// 0: no budget; otherwise in 100..=1e9. The default leaves the 4-vehicle cycles untouched.
    pub ce_budget: u64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            m: 2,
            horizon_steps: 6,
            d_tor: 2,
            cell_size_m: Meters(0.3),
            step_s: Seconds(0.6),
            epsilon: 1e-4,
            efficiency_unit: EfficiencyUnit::Cells,
            risk_form: RiskForm::Product,
            planning_period_s: Seconds(0.2),
            safety_layer: true,
            commit_box: false,
            clear_box: false,
            even_runs: false,
            arc_moves: false,
            ce_warm_start: false,
            floor_draws: false,
            kinematic_filter: false,
            kinematic_slack_m: Meters(0.0),
            bezier_degree: 5,
            motion: MotionModel::Body,
            max_jerk_mps3: 10.0,
            recommendation: Recommendation::RightOfWay,
            yield_risk: YieldRisk::Whole,
            service_order: ServiceOrder::ConflictArrival,
            keep_gap: true,
            hold_behind: true,
            queue_into_box: true,
            ce_budget: DEFAULT_CE_BUDGET,
        }
    }
}

impl PlannerSettings {
    /// Check ranges; the error names the field under `prefix` (e.g. `planner`).
    pub fn validate(&self, prefix: &str) -> Result<(), InvalidSetting> {
        let f = |n: &str| format!("{prefix}.{n}");
        check(self.m >= 1 && self.m <= 8, &f("m"), "must be in 1..=8")?;
        check(self.horizon_steps >= 1 && self.horizon_steps <= 24, &f("horizon_steps"), "must be in 1..=24")?;
        check(self.cell_size_m.0.is_finite() && self.cell_size_m.0 > 0.0, &f("cell_size_m"), "must be > 0")?;
        check(self.step_s.0.is_finite() && self.step_s.0 > 0.0, &f("step_s"), "must be > 0")?;
        check(self.epsilon > 0.0 && self.epsilon < 0.01, &f("epsilon"), "must be in (0, 0.01)")?;
        check(
            self.planning_period_s.0.is_finite() && self.planning_period_s.0 > 0.0,
            &f("planning_period_s"),
            "must be > 0",
        )?;
        check(
            self.kinematic_slack_m.0.is_finite() && self.kinematic_slack_m.0 >= 0.0,
            &f("kinematic_slack_m"),
            "must be >= 0",
        )?;
        check(self.bezier_degree >= 4 && self.bezier_degree <= 9, &f("bezier_degree"), "must be in 4..=9")?;
        check(self.max_jerk_mps3.is_finite() && self.max_jerk_mps3 > 0.0, &f("max_jerk_mps3"), "must be > 0")?;
        check(
            self.ce_budget == 0 || (100..=1_000_000_000).contains(&self.ce_budget),
            &f("ce_budget"),
            "must be 0 (no budget) or in 100..=1000000000 evaluations",
        )?;
        Ok(())
    }
}

/// The side of the crossroad a vehicle comes from (it drives towards the opposite side when
/// going straight). Right-hand traffic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Approach {
    /// Comes from the north arm, drives south.
    North,
    /// Comes from the east arm, drives west.
    East,
    /// Comes from the south arm, drives north.
    South,
    /// Comes from the west arm, drives east.
    West,
}

impl Approach {
    /// All four, in a fixed order.
    pub const ALL: [Approach; 4] = [Approach::North, Approach::East, Approach::South, Approach::West];
    /// Lower-case name, as in files and SUMO edge ids.
    pub fn name(self) -> &'static str {
        match self {
            Approach::North => "north",
            Approach::East => "east",
            Approach::South => "south",
            Approach::West => "west",
        }
    }
    /// The side a vehicle leaves by after `turn` (right-hand traffic).
    pub fn exit(self, turn: Turn) -> Approach {
        use Approach::*;
        match (self, turn) {
            (North, Turn::Straight) => South,
            (South, Turn::Straight) => North,
            (East, Turn::Straight) => West,
            (West, Turn::Straight) => East,
            // Driving south (from north), a right turn heads west.
            (North, Turn::Right) => West,
            (North, Turn::Left) => East,
            (South, Turn::Right) => East,
            (South, Turn::Left) => West,
            (East, Turn::Right) => North,
            (East, Turn::Left) => South,
            (West, Turn::Right) => South,
            (West, Turn::Left) => North,
        }
    }
}

/// A vehicle's movement through the junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// Straight across.
    Straight,
    /// Left turn (crosses the opposing flow).
    Left,
    /// Right turn.
    Right,
}

impl Turn {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Turn::Straight => "straight",
            Turn::Left => "left",
            Turn::Right => "right",
        }
    }
}

/// Geometry of a symmetric four-arm crossroad centred on the origin of the world frame
/// (the SUMO net is built with the junction node at (0, 0)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CrossroadGeometry {
    /// Width of one lane, in metres.
    pub lane_width_m: Meters,
    /// Lanes per direction on every arm (1 or 2).
    pub lanes_per_direction: u32,
    /// Length of each arm from the edge of the junction box to the end of the network, in metres.
    pub arm_length_m: Meters,
    /// Half-size of the control zone: a vehicle is IM-controlled while its centre is within this
    /// distance of the junction centre along both axes, in metres.
    pub control_zone_m: Meters,
}

impl Default for CrossroadGeometry {
    fn default() -> Self {
        Self {
            lane_width_m: Meters(0.3),
            lanes_per_direction: 1,
            arm_length_m: Meters(3.0),
            control_zone_m: Meters(2.4),
        }
    }
}

impl CrossroadGeometry {
    /// Half the width of the junction box (all lanes of both directions), in metres.
    pub fn half_box(&self) -> Meters {
        self.lane_width_m * self.lanes_per_direction as f64
    }
    /// Check ranges; the error names the field under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), InvalidSetting> {
        let f = |n: &str| format!("{prefix}.{n}");
        check(self.lane_width_m.0 > 0.0 && self.lane_width_m.0.is_finite(), &f("lane_width_m"), "must be > 0")?;
        check((1..=2).contains(&self.lanes_per_direction), &f("lanes_per_direction"), "must be 1 or 2")?;
        check(self.arm_length_m.0 > 0.0 && self.arm_length_m.0.is_finite(), &f("arm_length_m"), "must be > 0")?;
        check(
            self.control_zone_m.0 > self.half_box().0 && self.control_zone_m.0 <= self.half_box().0 + self.arm_length_m.0,
            &f("control_zone_m"),
            "must exceed the half junction box and lie within the arms",
        )?;
        Ok(())
    }
}

/// Dynamic limits and size of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleLimits {
    /// Length, bumper to bumper, in metres.
    pub length_m: Meters,
    /// Width, in metres.
    pub width_m: Meters,
    /// Maximal speed, in metres per second.
    pub max_speed_mps: MetersPerSecond,
    /// Maximal acceleration, in metres per second squared.
    pub max_accel_mps2: MetersPerSecond2,
    /// Maximal (comfortable) deceleration, positive, in metres per second squared.
    pub max_decel_mps2: MetersPerSecond2,
}

impl Default for VehicleLimits {
    fn default() -> Self {
        Self {
            length_m: Meters(0.3),
            width_m: Meters(0.15),
            max_speed_mps: MetersPerSecond(1.0),
            max_accel_mps2: MetersPerSecond2(1.0),
            max_decel_mps2: MetersPerSecond2(2.0),
        }
    }
}

impl VehicleLimits {
    /// Check ranges; the error names the field under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), InvalidSetting> {
        let f = |n: &str| format!("{prefix}.{n}");
        let pos = |v: f64| v.is_finite() && v > 0.0;
        check(pos(self.length_m.0), &f("length_m"), "must be > 0")?;
        check(pos(self.width_m.0), &f("width_m"), "must be > 0")?;
        check(pos(self.max_speed_mps.0), &f("max_speed_mps"), "must be > 0")?;
        check(pos(self.max_accel_mps2.0), &f("max_accel_mps2"), "must be > 0")?;
        check(pos(self.max_decel_mps2.0), &f("max_decel_mps2"), "must be > 0")?;
        Ok(())
    }
}

/// A vehicle's personal MNL parameters (eq. 5): `V_n = -(alpha + beta * P_n)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Preference {
    /// `alpha` (see `core::library` for how a non-zero value is read), dimensionless.
    pub alpha: f64,
    /// `beta`: sensitivity to the trajectory's cost `P_n`, dimensionless.
    pub beta: f64,
}

impl Default for Preference {
    fn default() -> Self { Self { alpha: 0.0, beta: 1.0 } }
}
