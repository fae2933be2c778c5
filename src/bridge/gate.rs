//! The plausibility gate on incoming poses, pure: a pose the bridge must not use (does not
//! decode, non-finite, another frame, outside the lab, or a jump faster than the car can move)
//! is rejected with a reason, and the bridge treats it as no pose at all (the car's newest
//! accepted pose ages; the watchdog stops the car at the pose timeout).

use super::config::{LabConfig, PoseGateConfig};
use crate::core::units::Point2;

/// Why a pose was rejected.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseReject {
    /// The message does not decode, or a value in it is not finite (the decoder's message).
    Invalid(String),
    /// `header.frame_id` is not the configured mocap frame.
    Frame {
        /// The frame it came in.
        got: String,
        /// The configured `frame.frame_id`.
        expected: String,
    },
    /// The position (crossroad frame) is outside the lab area plus the margin.
    OutsideLab {
        /// x, metres (crossroad frame).
        x: f64,
        /// y, metres (crossroad frame).
        y: f64,
        /// The half-size of the accepted square, metres.
        limit: f64,
    },
    /// Farther from the previous accepted pose than the car can move in the time between them.
    Jump {
        /// Distance, metres.
        dist: f64,
        /// Time since the previous accepted pose, seconds.
        dt: f64,
        /// The largest plausible distance, metres.
        limit: f64,
    },
}

impl std::fmt::Display for PoseReject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PoseReject::Invalid(m) => write!(f, "{m}"),
            PoseReject::Frame { got, expected } => write!(f, "frame_id \"{got}\" is not the mocap frame \"{expected}\""),
            PoseReject::OutsideLab { x, y, limit } => write!(f, "position ({x:.3e}, {y:.3e}) m is outside the lab (|x|, |y| <= {limit:.2} m)"),
            PoseReject::Jump { dist, dt, limit } => {
                write!(f, "jump of {dist:.3} m in {:.0} ms (at most {limit:.3} m is plausible)", dt * 1e3)
            }
        }
    }
}

impl PoseReject {
    /// A short machine-readable name.
    pub fn kind(&self) -> &'static str {
        match self {
            PoseReject::Invalid(_) => "invalid",
            PoseReject::Frame { .. } => "frame_id",
            PoseReject::OutsideLab { .. } => "outside_lab",
            PoseReject::Jump { .. } => "jump",
        }
    }
}

/// The gate of one lab (see [`PoseGateConfig`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseGate {
    frame_id: String,
    limit: f64,
    cfg: PoseGateConfig,
}

impl PoseGate {
    /// The gate of a lab: its mocap frame, its crossroad's extent plus `pose_gate.margin_m`.
    pub fn of(cfg: &LabConfig) -> PoseGate {
        let g = &cfg.geometry;
        PoseGate { frame_id: cfg.frame.frame_id.clone(), limit: (g.half_box() + g.arm_length_m).0 + cfg.pose_gate.margin_m, cfg: cfg.pose_gate.clone() }
    }

    /// Half-size of the accepted square about the junction centre (crossroad frame), metres.
    pub fn limit(&self) -> f64 { self.limit }

    /// Check one pose of a car whose speed limit is `max_speed`: `frame_id` as received, `pos`
    /// in the crossroad frame, `prev` = (receipt time, position) of its previous accepted pose,
    /// `t` = receipt time of this one.
    pub fn check(&self, frame_id: &str, pos: Point2, t: f64, prev: Option<(f64, Point2)>, max_speed: f64) -> Result<(), PoseReject> {
        // tf2 ignores a leading slash ("/world" is "world", as ROS 1 tools still write it).
        if frame_id.trim_start_matches('/') != self.frame_id.trim_start_matches('/') {
            return Err(PoseReject::Frame { got: frame_id.to_string(), expected: self.frame_id.clone() });
        }
        let (x, y) = (pos.x.0, pos.y.0);
        if !(x.is_finite() && y.is_finite()) {
            return Err(PoseReject::Invalid("position is not finite in the crossroad frame".into()));
        }
        if x.abs() > self.limit || y.abs() > self.limit {
            return Err(PoseReject::OutsideLab { x, y, limit: self.limit });
        }
        if let Some((tp, pp)) = prev {
            let dt = (t - tp).max(0.0);
            let dist = pos.dist(pp).0;
            let limit = self.cfg.max_speed_factor * max_speed * dt + self.cfg.jump_tolerance_m;
            if dist > limit {
                return Err(PoseReject::Jump { dist, dt, limit });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gate_rejects_frame_area_and_jumps() {
        let mut cfg = LabConfig::default();
        cfg.geometry.lane_width_m = crate::core::units::Meters(0.5);
        let g = PoseGate::of(&cfg);
        assert!((g.limit() - 4.0).abs() < 1e-12, "0.5 box + 3 arm + 0.5 margin");
        let p = Point2::new(1.0, -0.25);
        assert_eq!(g.check("world", p, 1.0, None, 1.0), Ok(()));
        assert_eq!(g.check("map", p, 1.0, None, 1.0).unwrap_err().kind(), "frame_id");
        assert_eq!(g.check("/world", p, 1.0, None, 1.0), Ok(()));
        assert_eq!(g.check("", p, 1.0, None, 1.0).unwrap_err().kind(), "frame_id");
        assert_eq!(g.check("world", Point2::new(1e300, -1e300), 1.0, None, 1.0).unwrap_err().kind(), "outside_lab");
        assert_eq!(g.check("world", Point2::new(f64::INFINITY, 0.0), 1.0, None, 1.0).unwrap_err().kind(), "invalid");
        assert_eq!(g.check("world", Point2::new(0.0, 4.01), 1.0, None, 1.0).unwrap_err().kind(), "outside_lab");
        // 10 ms after a pose 1 cm away: fine; 20 cm away: faster than 1.5 × 1 m/s + 5 cm.
        let prev = Some((0.99, Point2::new(0.99, -0.25)));
        assert_eq!(g.check("world", p, 1.0, prev, 1.0), Ok(()));
        let e = g.check("world", Point2::new(1.2, -0.25), 1.0, prev, 1.0).unwrap_err();
        assert_eq!(e.kind(), "jump");
        assert!(e.to_string().contains("0.210 m"), "{e}");
        // The same distance after 0.5 s is a plausible drive.
        assert_eq!(g.check("world", Point2::new(1.2, -0.25), 1.49, prev, 1.0), Ok(()));
    }
}
