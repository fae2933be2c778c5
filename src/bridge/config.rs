//! The lab configuration (TOML): where rosbridge is, the cars and their topics, the lab frame,
//! the crossroad geometry and planner settings, rates, control gains and the simulated lab.
//!
//! Every table has `Default` and `deny_unknown_fields`; [`LabConfig::validate`] checks ranges and
//! names the offending field (`cars[1].max_steer_rad: must be in (0, 1.2]`).

use super::rosbridge::RosVersion;
use crate::core::ids::VehicleId;
use crate::core::settings::{Approach, CrossroadGeometry, InvalidSetting, PlannerSettings, Preference, Turn, VehicleLimits};
use crate::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::path::Path;

/// Why a lab config could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LabConfigError {
    /// The file could not be read, or the TOML does not parse or has unknown fields / wrong
    /// types (the parser's message names the key).
    #[error(transparent)]
    File(#[from] crate::error::FileError),
    /// A value is out of range.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: String,
        /// The field and why.
        #[source]
        source: InvalidSetting,
    },
}

/// Placement of the crossroad in the motion-capture (world) frame: the crossroad frame has the
/// junction centre at its origin and its x axis along the west→east road.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabFrame {
    /// Frame id of the motion-capture poses and of the published paths (e.g. `world`, `map`).
    pub frame_id: String,
    /// x of the junction centre in the mocap frame, in metres.
    pub origin_x_m: f64,
    /// y of the junction centre in the mocap frame, in metres.
    pub origin_y_m: f64,
    /// Angle of the crossroad's x axis in the mocap frame (counter-clockwise), in radians.
    pub yaw_rad: f64,
}

impl Default for LabFrame {
    fn default() -> Self { Self { frame_id: "world".into(), origin_x_m: 0.0, origin_y_m: 0.0, yaw_rad: 0.0 } }
}

impl LabFrame {
    /// Mocap-frame pose → crossroad-frame (position, heading).
    pub fn to_crossroad(&self, x: f64, y: f64, yaw: f64) -> (Point2, Radians) {
        let (s, c) = self.yaw_rad.sin_cos();
        let (dx, dy) = (x - self.origin_x_m, y - self.origin_y_m);
        (Point2::new(c * dx + s * dy, -s * dx + c * dy), Radians(wrap_angle(yaw - self.yaw_rad)))
    }
    /// Crossroad-frame (position, heading) → mocap-frame `(x, y, yaw)`.
    pub fn to_world(&self, p: Point2, heading: Radians) -> (f64, f64, f64) {
        let (s, c) = self.yaw_rad.sin_cos();
        let (x, y) = (p.x.0, p.y.0);
        (self.origin_x_m + c * x - s * y, self.origin_y_m + s * x + c * y, wrap_angle(heading.0 + self.yaw_rad))
    }
}

/// An angle wrapped into `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// One lab car.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CarConfig {
    /// The car's id (vehicle id in the planner, names in logs and CSV).
    pub id: String,
    /// Topic of its motion-capture pose, `geometry_msgs/PoseStamped` (e.g.
    /// `/vrpn_client_node/car1/pose`).
    pub pose_topic: String,
    /// Topic its driver listens to, `ackermann_msgs/AckermannDriveStamped`.
    pub command_topic: String,
    /// Topic the planned path is published on, `nav_msgs/Path` (for RViz).
    pub path_topic: String,
    /// Wheelbase (rear to front axle), in metres. The pose is taken as the car's centre, half a
    /// wheelbase ahead of the rear axle.
    pub wheelbase_m: f64,
    /// Largest steering angle the car accepts, in radians (symmetric).
    pub max_steer_rad: f64,
    /// Largest speed the bridge commands, in metres per second (also the planner's limit).
    pub max_speed_mps: f64,
    /// Length bumper to bumper, in metres (footprint).
    pub length_m: f64,
    /// Width, in metres (footprint).
    pub width_m: f64,
    /// Largest acceleration the planner assumes, in metres per second squared.
    pub max_accel_mps2: f64,
    /// Largest deceleration (positive) the planner assumes, in metres per second squared.
    pub max_decel_mps2: f64,
    /// The arm the car comes from.
    pub approach: Approach,
    /// Its movement through the junction.
    pub turn: Turn,
    /// Its lane index (0 = rightmost).
    pub lane: u32,
    /// MNL `alpha` (extra weight on comfort), dimensionless.
    pub alpha: f64,
    /// MNL `beta` (sensitivity to the trajectory cost), dimensionless.
    pub beta: f64,
}

impl Default for CarConfig {
    fn default() -> Self {
        Self {
            id: String::new(),
            pose_topic: String::new(),
            command_topic: String::new(),
            path_topic: String::new(),
            wheelbase_m: 0.2,
            max_steer_rad: 0.6,
            max_speed_mps: 1.0,
            length_m: 0.3,
            width_m: 0.15,
            max_accel_mps2: 1.0,
            max_decel_mps2: 2.0,
            approach: Approach::West,
            turn: Turn::Straight,
            lane: 0,
            alpha: 0.0,
            beta: 1.0,
        }
    }
}

impl CarConfig {
    /// The car's planner id.
    pub fn vehicle_id(&self) -> VehicleId { VehicleId::new(&self.id) }
    /// Size and limits as the planner sees them.
    pub fn limits(&self) -> VehicleLimits {
        VehicleLimits {
            length_m: Meters(self.length_m),
            width_m: Meters(self.width_m),
            max_speed_mps: MetersPerSecond(self.max_speed_mps),
            max_accel_mps2: MetersPerSecond2(self.max_accel_mps2),
            max_decel_mps2: MetersPerSecond2(self.max_decel_mps2),
        }
    }
    /// MNL preference.
    pub fn preference(&self) -> Preference { Preference { alpha: self.alpha, beta: self.beta } }
}

/// Tracking controller gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Pure-pursuit look-ahead distance at standstill, in metres.
    pub lookahead_m: f64,
    /// Extra look-ahead per unit of speed, in seconds (look-ahead = `lookahead_m + lookahead_time_s · v`).
    pub lookahead_time_s: f64,
    /// Feed-forward preview: the reference speed this far ahead is commanded, to make up for
    /// the car's speed lag and the link latency, in seconds.
    pub preview_s: f64,
    /// Gain of the along-path error feedback on the speed, in 1/s (m/s of speed per metre behind).
    pub along_gain_per_s: f64,
    /// Largest speed correction of the feedback term, in metres per second.
    pub max_correction_mps: f64,
    /// Speed used outside the control zone (before the grid and after leaving it), in metres per
    /// second.
    pub cruise_speed_mps: f64,
    /// Speed below which a reference speed counts as standing, in metres per second.
    pub standstill_mps: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            lookahead_m: 0.2,
            lookahead_time_s: 0.3,
            preview_s: 0.2,
            along_gain_per_s: 1.5,
            max_correction_mps: 0.3,
            cruise_speed_mps: 0.5,
            standstill_mps: 0.02,
        }
    }
}

/// Reconnection of the rosbridge link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkConfig {
    /// First delay before reconnecting, in seconds.
    pub backoff_initial_s: f64,
    /// Factor applied to the delay after each failed attempt, dimensionless (≥ 1).
    pub backoff_factor: f64,
    /// Largest delay between attempts, in seconds.
    pub backoff_max_s: f64,
    /// Timeout of one TCP connect + WebSocket handshake, in seconds.
    pub connect_timeout_s: f64,
    /// A connection that stays up this long counts as stable: only then does the backoff start
    /// again from `backoff_initial_s` (a server that accepts and closes at once keeps backing
    /// off), in seconds.
    pub stable_after_s: f64,
}

impl Default for LinkConfig {
    fn default() -> Self { Self { backoff_initial_s: 0.1, backoff_factor: 2.0, backoff_max_s: 2.0, connect_timeout_s: 1.0, stable_after_s: 2.0 } }
}

/// The plausibility gate every incoming pose passes before the bridge uses it. A rejected pose
/// counts as no pose: the car's newest accepted pose ages, and the watchdog stops the car at
/// `pose_timeout_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseGateConfig {
    /// Margin around the lab crossroad (the square of half-size `half_box + arm_length_m` about
    /// the junction centre, crossroad frame) within which a pose is plausible, in metres.
    pub margin_m: f64,
    /// A pose farther from the car's previous accepted pose than `max_speed_factor ·
    /// max_speed_mps · dt + jump_tolerance_m` (dt = time between their receipts) is a jump the
    /// car cannot make; dimensionless (≥ 1).
    pub max_speed_factor: f64,
    /// Distance a pose may jump regardless of the time since the previous one (mocap noise,
    /// poses arriving in a burst), in metres.
    pub jump_tolerance_m: f64,
}

impl Default for PoseGateConfig {
    fn default() -> Self { Self { margin_m: 0.5, max_speed_factor: 1.5, jump_tolerance_m: 0.05 } }
}

/// The simulated lab (`ceim-labsim` and the tests); ignored by `ceim-bridge`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Port of the rosbridge-protocol server on 127.0.0.1 (0 = any free port).
    pub port: u16,
    /// Rate at which poses are published, in hertz.
    pub pose_rate_hz: f64,
    /// Rate of the physics integration, in hertz.
    pub physics_rate_hz: f64,
    /// Standard deviation of the Gaussian noise on published positions, in metres.
    pub noise_pos_m: f64,
    /// Standard deviation of the Gaussian noise on published yaw, in radians.
    pub noise_yaw_rad: f64,
    /// Delay between sampling a pose and publishing it, in seconds.
    pub latency_s: f64,
    /// Probability that one pose message is dropped, dimensionless in `[0, 1)`.
    pub drop_probability: f64,
    /// Time constant of the speed response (first-order lag), in seconds.
    pub speed_lag_s: f64,
    /// Time constant of the steering response (first-order lag), in seconds.
    pub steer_lag_s: f64,
    /// The car's onboard watchdog: without a command for this long it brakes to a stop, in
    /// seconds.
    pub command_timeout_s: f64,
    /// Seed of the noise and dropouts.
    pub seed: u64,
    /// Offset of the simulated mocap clock from the epoch wall clock: poses are stamped with
    /// wall time + this, in seconds (0: a mocap node on ROS time = wall time).
    pub stamp_offset_s: f64,
    /// Default start: distance of the car's centre before the edge of the junction box, along
    /// its route, in metres.
    pub start_offset_m: f64,
    /// Per-car start offsets (car id → metres before the box), overriding `start_offset_m`.
    pub start_offsets_m: BTreeMap<String, f64>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            port: 9090,
            pose_rate_hz: 100.0,
            physics_rate_hz: 200.0,
            noise_pos_m: 0.002,
            noise_yaw_rad: 0.005,
            latency_s: 0.0,
            drop_probability: 0.0,
            speed_lag_s: 0.15,
            steer_lag_s: 0.08,
            command_timeout_s: 0.5,
            seed: 1,
            stamp_offset_s: 0.0,
            start_offset_m: 0.9,
            start_offsets_m: BTreeMap::new(),
        }
    }
}

/// The whole lab configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabConfig {
    /// WebSocket URL of the rosbridge server (`ws://host:9090`; TLS is not supported).
    pub rosbridge_url: String,
    /// ROS generation of the rosbridge server (header layout, type names).
    pub ros_version: RosVersion,
    /// Emergency-stop topic, `std_msgs/Bool`: `true` halts every car until `false` is received.
    pub estop_topic: String,
    /// Rate of the tracking controller and of the commands sent, in hertz (default 50).
    pub control_rate_hz: f64,
    /// Rate of `Planner::step`, in hertz; must agree with `planner.planning_period_s`.
    pub planning_rate_hz: f64,
    /// A car whose newest pose is older than this is commanded to stop, in seconds (default 0.2).
    pub pose_timeout_s: f64,
    /// Seed of the planner's sampling.
    pub seed: u64,
    /// Placement of the crossroad in the mocap frame.
    pub frame: LabFrame,
    /// Lab crossroad geometry (crossroad frame, metres).
    pub geometry: CrossroadGeometry,
    /// Planner settings.
    pub planner: PlannerSettings,
    /// Tracking controller.
    pub control: ControlConfig,
    /// Reconnection.
    pub link: LinkConfig,
    /// Plausibility gate on incoming poses.
    pub pose_gate: PoseGateConfig,
    /// Simulated lab.
    pub sim: SimConfig,
    /// The cars.
    pub cars: Vec<CarConfig>,
}

impl Default for LabConfig {
    fn default() -> Self {
        Self {
            rosbridge_url: "ws://127.0.0.1:9090".into(),
            ros_version: RosVersion::Ros1,
            estop_topic: "/ceim/estop".into(),
            control_rate_hz: 50.0,
            planning_rate_hz: 5.0,
            pose_timeout_s: 0.2,
            seed: 0,
            frame: LabFrame::default(),
            geometry: CrossroadGeometry::default(),
            planner: PlannerSettings::default(),
            control: ControlConfig::default(),
            link: LinkConfig::default(),
            pose_gate: PoseGateConfig::default(),
            sim: SimConfig::default(),
            cars: Vec::new(),
        }
    }
}

fn check(ok: bool, field: impl Into<String>, reason: &str) -> Result<(), InvalidSetting> {
    if ok { Ok(()) } else { Err(InvalidSetting::new(field, reason)) }
}

fn pos(v: f64) -> bool { v.is_finite() && v > 0.0 }

fn topic_ok(t: &str) -> bool { t.starts_with('/') && t.len() > 1 && !t.contains(char::is_whitespace) }

impl LabConfig {
    /// Parse a TOML text (`path` only names the source in errors) and validate it.
    pub fn from_toml(text: &str, path: &str) -> Result<LabConfig, LabConfigError> {
        let cfg: LabConfig = toml::from_str(text).map_err(|e| crate::error::FileError::parse(Path::new(path), e.message().to_string() + &span_hint(text, e.span())))?;
        cfg.validate().map_err(|source| LabConfigError::Invalid { path: path.to_string(), source })?;
        Ok(cfg)
    }

    /// Read, parse and validate a file.
    pub fn load(path: &Path) -> Result<LabConfig, LabConfigError> {
        let p = path.display().to_string();
        let text = crate::error::FileError::read(path)?;
        LabConfig::from_toml(&text, &p)
    }

    /// Control period.
    pub fn control_period(&self) -> Seconds { Seconds(1.0 / self.control_rate_hz) }
    /// Planning period.
    pub fn planning_period(&self) -> Seconds { Seconds(1.0 / self.planning_rate_hz) }

    /// Start offset of a car in the simulated lab (metres before the box).
    pub fn sim_start_offset(&self, car: &str) -> Meters {
        Meters(self.sim.start_offsets_m.get(car).copied().unwrap_or(self.sim.start_offset_m))
    }

    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check(
            self.rosbridge_url.starts_with("ws://") && self.rosbridge_url.len() > 5,
            "rosbridge_url",
            "must be a ws:// URL (wss:// is not supported)",
        )?;
        check(topic_ok(&self.estop_topic), "estop_topic", "must be an absolute topic name (\"/...\")")?;
        check(pos(self.control_rate_hz) && self.control_rate_hz <= 1000.0, "control_rate_hz", "must be in (0, 1000]")?;
        check(pos(self.planning_rate_hz) && self.planning_rate_hz <= self.control_rate_hz, "planning_rate_hz", "must be > 0 and <= control_rate_hz")?;
        check(
            (1.0 / self.planning_rate_hz - self.planner.planning_period_s.0).abs() < 1e-6,
            "planning_rate_hz",
            "must equal 1 / planner.planning_period_s",
        )?;
        check(pos(self.pose_timeout_s) && self.pose_timeout_s <= 5.0, "pose_timeout_s", "must be in (0, 5]")?;
        let f = &self.frame;
        check(!f.frame_id.is_empty(), "frame.frame_id", "must not be empty")?;
        check(f.origin_x_m.is_finite() && f.origin_y_m.is_finite() && f.yaw_rad.is_finite(), "frame", "origin and yaw must be finite")?;
        self.geometry.validate("geometry")?;
        self.planner.validate("planner")?;
        let c = &self.control;
        check(pos(c.lookahead_m), "control.lookahead_m", "must be > 0")?;
        check(c.lookahead_time_s.is_finite() && c.lookahead_time_s >= 0.0, "control.lookahead_time_s", "must be >= 0")?;
        check(c.preview_s.is_finite() && (0.0..=2.0).contains(&c.preview_s), "control.preview_s", "must be in [0, 2]")?;
        check(c.along_gain_per_s.is_finite() && c.along_gain_per_s >= 0.0, "control.along_gain_per_s", "must be >= 0")?;
        check(c.max_correction_mps.is_finite() && c.max_correction_mps >= 0.0, "control.max_correction_mps", "must be >= 0")?;
        check(c.cruise_speed_mps.is_finite() && c.cruise_speed_mps >= 0.0, "control.cruise_speed_mps", "must be >= 0")?;
        check(c.standstill_mps.is_finite() && c.standstill_mps >= 0.0, "control.standstill_mps", "must be >= 0")?;
        let l = &self.link;
        check(pos(l.backoff_initial_s), "link.backoff_initial_s", "must be > 0")?;
        check(l.backoff_factor.is_finite() && l.backoff_factor >= 1.0, "link.backoff_factor", "must be >= 1")?;
        check(pos(l.backoff_max_s) && l.backoff_max_s >= l.backoff_initial_s, "link.backoff_max_s", "must be >= backoff_initial_s")?;
        check(pos(l.connect_timeout_s), "link.connect_timeout_s", "must be > 0")?;
        check(l.stable_after_s.is_finite() && l.stable_after_s >= 0.0, "link.stable_after_s", "must be >= 0")?;
        let g = &self.pose_gate;
        check(g.margin_m.is_finite() && g.margin_m >= 0.0, "pose_gate.margin_m", "must be >= 0")?;
        check(g.max_speed_factor.is_finite() && g.max_speed_factor >= 1.0, "pose_gate.max_speed_factor", "must be >= 1")?;
        check(g.jump_tolerance_m.is_finite() && g.jump_tolerance_m >= 0.0, "pose_gate.jump_tolerance_m", "must be >= 0")?;
        let s = &self.sim;
        check(pos(s.pose_rate_hz) && s.pose_rate_hz <= 1000.0, "sim.pose_rate_hz", "must be in (0, 1000]")?;
        check(pos(s.physics_rate_hz) && s.physics_rate_hz <= 5000.0, "sim.physics_rate_hz", "must be in (0, 5000]")?;
        check(s.noise_pos_m.is_finite() && s.noise_pos_m >= 0.0, "sim.noise_pos_m", "must be >= 0")?;
        check(s.noise_yaw_rad.is_finite() && s.noise_yaw_rad >= 0.0, "sim.noise_yaw_rad", "must be >= 0")?;
        check(s.latency_s.is_finite() && (0.0..=2.0).contains(&s.latency_s), "sim.latency_s", "must be in [0, 2]")?;
        check((0.0..1.0).contains(&s.drop_probability), "sim.drop_probability", "must be in [0, 1)")?;
        check(pos(s.speed_lag_s), "sim.speed_lag_s", "must be > 0")?;
        check(pos(s.steer_lag_s), "sim.steer_lag_s", "must be > 0")?;
        check(pos(s.command_timeout_s), "sim.command_timeout_s", "must be > 0")?;
        check(s.stamp_offset_s.is_finite() && s.stamp_offset_s.abs() <= 1e9, "sim.stamp_offset_s", "must be finite, |offset| <= 1e9")?;
        check(s.start_offset_m.is_finite() && s.start_offset_m >= 0.0, "sim.start_offset_m", "must be >= 0")?;
        for (k, v) in &s.start_offsets_m {
            check(v.is_finite() && *v >= 0.0, format!("sim.start_offsets_m.{k}"), "must be >= 0")?;
            check(self.cars.iter().any(|c| &c.id == k), format!("sim.start_offsets_m.{k}"), "names no car")?;
        }
        check(!self.cars.is_empty(), "cars", "at least one car is needed")?;
        let mut ids = HashSet::new();
        let mut topics = HashSet::new();
        for (i, car) in self.cars.iter().enumerate() {
            let fld = |n: &str| format!("cars[{i}].{n}");
            check(!car.id.is_empty() && !car.id.contains(char::is_whitespace), fld("id"), "must be a non-empty name without spaces")?;
            check(ids.insert(car.id.as_str()), fld("id"), "duplicate car id")?;
            for (name, t) in [("pose_topic", &car.pose_topic), ("command_topic", &car.command_topic), ("path_topic", &car.path_topic)] {
                check(topic_ok(t), fld(name), "must be an absolute topic name (\"/...\")")?;
                check(t != &self.estop_topic && topics.insert(t.as_str()), fld(name), "topic used twice")?;
            }
            check(pos(car.wheelbase_m) && car.wheelbase_m < car.length_m, fld("wheelbase_m"), "must be > 0 and < length_m")?;
            check(pos(car.max_steer_rad) && car.max_steer_rad <= 1.2, fld("max_steer_rad"), "must be in (0, 1.2]")?;
            check(car.alpha.is_finite() && car.beta.is_finite(), fld("alpha"), "alpha and beta must be finite")?;
            check(car.lane < self.geometry.lanes_per_direction, fld("lane"), "no such lane on this crossroad")?;
            car.limits().validate(&format!("cars[{i}]"))?;
        }
        Ok(())
    }
}

fn span_hint(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(r) if r.start <= text.len() => format!(" (line {})", text[..r.start].matches('\n').count() + 1),
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_cars() -> &'static str {
        r#"
rosbridge_url = "ws://127.0.0.1:9090"
[[cars]]
id = "car1"
pose_topic = "/vrpn_client_node/car1/pose"
command_topic = "/car1/ackermann_cmd"
path_topic = "/car1/plan"
approach = "west"
turn = "straight"
[[cars]]
id = "car2"
pose_topic = "/vrpn_client_node/car2/pose"
command_topic = "/car2/ackermann_cmd"
path_topic = "/car2/plan"
approach = "south"
turn = "left"
"#
    }

    #[test]
    fn parses_with_defaults() {
        let c = LabConfig::from_toml(two_cars(), "t.toml").unwrap();
        assert_eq!(c.cars.len(), 2);
        assert_eq!(c.control_rate_hz, 50.0);
        assert_eq!(c.pose_timeout_s, 0.2);
        assert_eq!(c.cars[1].turn, Turn::Left);
        assert_eq!(c.cars[0].wheelbase_m, 0.2);
    }

    #[test]
    fn errors_name_the_field() {
        let bad = two_cars().replace("turn = \"left\"", "turn = \"left\"\nmax_steer_rad = 3.0");
        let e = LabConfig::from_toml(&bad, "t.toml").unwrap_err().to_string();
        assert!(e.contains("cars[1].max_steer_rad"), "{e}");
        let bad = two_cars().replace("/car2/plan", "/car1/plan");
        let e = LabConfig::from_toml(&bad, "t.toml").unwrap_err().to_string();
        assert!(e.contains("cars[1].path_topic") && e.contains("twice"), "{e}");
        let bad = two_cars().replace("approach = \"west\"", "approach = \"west\"\nspeeed = 1");
        let e = LabConfig::from_toml(&bad, "t.toml").unwrap_err().to_string();
        assert!(e.contains("speeed") && e.contains("t.toml"), "{e}");
        let bad = format!("planning_rate_hz = 10.0\n{}", two_cars());
        let e = LabConfig::from_toml(&bad, "t.toml").unwrap_err().to_string();
        assert!(e.contains("planning_rate_hz"), "{e}");
    }

    #[test]
    fn frame_round_trip() {
        let f = LabFrame { frame_id: "world".into(), origin_x_m: 1.5, origin_y_m: -0.5, yaw_rad: 0.7 };
        let (p, h) = f.to_crossroad(2.0, 1.0, 0.2);
        let (x, y, yaw) = f.to_world(p, h);
        assert!((x - 2.0).abs() < 1e-12 && (y - 1.0).abs() < 1e-12 && (yaw - 0.2).abs() < 1e-12);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
