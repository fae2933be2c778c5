//! The refined trajectory: a chain of Bézier pieces in x and y, its evaluation, the speed
//! commands for SUMO and the 2-D reference for a lab car.

use super::bezier::{de_casteljau, derivative_points};
use crate::core::units::{MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use serde::{Deserialize, Serialize};

/// One polynomial piece: Bézier control points in world metres over `[start_time, start_time +
/// duration]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BezierPiece {
    /// Start time relative to the planning instant, in seconds.
    pub start_time: Seconds,
    /// Duration, in seconds (> 0).
    pub duration: Seconds,
    /// Index of the corridor segment whose rectangle contains this piece (`None` for the
    /// fallback's pieces).
    pub segment: Option<usize>,
    /// Control points of x (east), metres; `degree + 1` of them.
    pub x: Vec<f64>,
    /// Control points of y (north), metres; `degree + 1` of them.
    pub y: Vec<f64>,
}

/// Kinematic state on the trajectory at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KinState {
    /// Time relative to the planning instant, in seconds.
    pub t: Seconds,
    /// Position.
    pub pos: Point2,
    /// Velocity, east component.
    pub vel_x: MetersPerSecond,
    /// Velocity, north component.
    pub vel_y: MetersPerSecond,
    /// Acceleration, east component.
    pub acc_x: MetersPerSecond2,
    /// Acceleration, north component.
    pub acc_y: MetersPerSecond2,
    /// Jerk, east component, in m/s³.
    pub jerk_x_mps3: f64,
    /// Jerk, north component, in m/s³.
    pub jerk_y_mps3: f64,
}

/// Below this speed the heading is undefined.
const REST_SPEED: f64 = 1e-6;

impl KinState {
    /// Speed (norm of the velocity).
    pub fn speed(&self) -> MetersPerSecond { MetersPerSecond(self.vel_x.0.hypot(self.vel_y.0)) }
    /// Norm of the acceleration vector.
    pub fn accel_norm(&self) -> MetersPerSecond2 { MetersPerSecond2(self.acc_x.0.hypot(self.acc_y.0)) }
    /// Acceleration along the direction of travel (0 at rest).
    pub fn tangential_accel(&self) -> MetersPerSecond2 {
        let v = self.speed().0;
        if v < REST_SPEED {
            return MetersPerSecond2(0.0);
        }
        MetersPerSecond2((self.vel_x.0 * self.acc_x.0 + self.vel_y.0 * self.acc_y.0) / v)
    }
    /// Heading of the velocity, counter-clockwise from east (`atan2(v_y, v_x)`), or `None` at
    /// rest.
    pub fn heading(&self) -> Option<Radians> {
        if self.speed().0 < REST_SPEED {
            None
        } else {
            Some(Radians(self.vel_y.0.atan2(self.vel_x.0)))
        }
    }
    /// Signed curvature `(v_x a_y − v_y a_x) / |v|³` in 1/m (positive = turning left); 0 at rest.
    pub fn curvature(&self) -> f64 {
        let v = self.speed().0;
        if v < REST_SPEED {
            return 0.0;
        }
        (self.vel_x.0 * self.acc_y.0 - self.vel_y.0 * self.acc_x.0) / (v * v * v)
    }
}

/// One point of the 2-D reference a lab car tracks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferencePoint {
    /// Time relative to the planning instant, in seconds.
    pub t: Seconds,
    /// Position.
    pub pos: Point2,
    /// Heading, counter-clockwise from east; at rest the last defined heading is carried.
    pub heading: Radians,
    /// Signed curvature in 1/m.
    pub curvature: f64,
    /// Speed.
    pub speed: MetersPerSecond,
    /// Acceleration along the path.
    pub accel: MetersPerSecond2,
}

/// Why a speed profile or reference could not be produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// The sampling step is not a positive finite number.
    #[error("speed profile: step {0} s must be finite and > 0")]
    BadStep(f64),
    /// The period is negative or not finite.
    #[error("speed profile: period {0} s must be finite and >= 0")]
    BadPeriod(f64),
    /// More than 100 000 samples requested.
    #[error("speed profile: {0} samples requested (max 100000)")]
    TooMany(f64),
}

/// A smooth trajectory: Bézier pieces of one degree, contiguous in time from `t = 0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefinedTrajectory {
    /// Degree of every piece.
    pub degree: u32,
    /// Pieces in time order (at least one).
    pub pieces: Vec<BezierPiece>,
}

// 5-point Gauss–Legendre nodes and weights on [-1, 1].
const GL_X: [f64; 5] = [0.0, -0.538_469_310_105_683, 0.538_469_310_105_683, -0.906_179_845_938_664, 0.906_179_845_938_664];
const GL_W: [f64; 5] = [0.568_888_888_888_889, 0.478_628_670_499_366, 0.478_628_670_499_366, 0.236_926_885_056_189, 0.236_926_885_056_189];

impl RefinedTrajectory {
    /// Total duration.
    pub fn duration(&self) -> Seconds {
        self.pieces.last().map(|p| p.start_time + p.duration).unwrap_or(Seconds(0.0))
    }

    fn piece_at(&self, t: f64) -> usize {
        // pieces are few (≤ 24): linear scan from the end is cheap and simple
        let mut i = 0;
        for (k, p) in self.pieces.iter().enumerate() {
            if t >= p.start_time.0 {
                i = k;
            } else {
                break;
            }
        }
        i
    }

    /// State at `t` (clamped to `[0, duration]`; outside, the state at the nearest end).
    pub fn eval(&self, t: Seconds) -> KinState {
        let Some(last) = self.pieces.last() else {
            return KinState {
                t,
                pos: Point2::default(),
                vel_x: MetersPerSecond(0.0),
                vel_y: MetersPerSecond(0.0),
                acc_x: MetersPerSecond2(0.0),
                acc_y: MetersPerSecond2(0.0),
                jerk_x_mps3: 0.0,
                jerk_y_mps3: 0.0,
            };
        };
        let tc = if t.0.is_nan() { 0.0 } else { t.0.clamp(0.0, (last.start_time + last.duration).0) };
        let i = self.piece_at(tc);
        self.eval_piece(i, (tc - self.pieces[i].start_time.0) / self.pieces[i].duration.0, t)
    }

    /// State in piece `i` at local parameter `s ∈ [0, 1]`, labelled with time `t`.
    pub fn eval_piece(&self, i: usize, s: f64, t: Seconds) -> KinState {
        let p = &self.pieces[i];
        let s = s.clamp(0.0, 1.0);
        let tt = p.duration.0;
        let d = |c: &[f64], k: usize| {
            if k == 0 {
                return de_casteljau(c, s);
            }
            if k >= c.len() {
                return 0.0;
            }
            let (w, len) = derivative_points(c, k);
            de_casteljau(&w[..len], s) / tt.powi(k as i32)
        };
        KinState {
            t,
            pos: Point2::new(d(&p.x, 0), d(&p.y, 0)),
            vel_x: MetersPerSecond(d(&p.x, 1)),
            vel_y: MetersPerSecond(d(&p.y, 1)),
            acc_x: MetersPerSecond2(d(&p.x, 2)),
            acc_y: MetersPerSecond2(d(&p.y, 2)),
            jerk_x_mps3: d(&p.x, 3),
            jerk_y_mps3: d(&p.y, 3),
        }
    }

    /// Speed at `t`.
    pub fn speed_at(&self, t: Seconds) -> MetersPerSecond { self.eval(t).speed() }

    /// Heading at `t` (`None` at rest).
    pub fn heading_at(&self, t: Seconds) -> Option<Radians> { self.eval(t).heading() }

    /// Curvature at `t`, 1/m.
    pub fn curvature_at(&self, t: Seconds) -> f64 { self.eval(t).curvature() }

    /// Path length travelled over `[a, b]` (5-point Gauss–Legendre on each piece overlap).
    pub fn arc_length(&self, a: Seconds, b: Seconds) -> f64 {
        let end = self.duration().0;
        let (a, b) = (a.0.max(0.0), b.0.min(end));
        let mut len = 0.0;
        if b <= a {
            return 0.0;
        }
        for p in &self.pieces {
            let lo = a.max(p.start_time.0);
            let hi = b.min(p.start_time.0 + p.duration.0);
            if hi <= lo {
                continue;
            }
            let (m, h) = (0.5 * (lo + hi), 0.5 * (hi - lo));
            for (x, w) in GL_X.iter().zip(GL_W) {
                len += w * h * self.speed_at(Seconds(m + h * x)).0;
            }
        }
        len
    }

    fn count(dt: Seconds, period: Seconds) -> Result<usize, ProfileError> {
        if !(dt.0.is_finite() && dt.0 > 0.0) {
            return Err(ProfileError::BadStep(dt.0));
        }
        if !(period.0.is_finite() && period.0 >= 0.0) {
            return Err(ProfileError::BadPeriod(period.0));
        }
        let n = (period.0 / dt.0 - 1e-9).ceil().max(0.0);
        if n > 100_000.0 {
            return Err(ProfileError::TooMany(n));
        }
        Ok(n as usize)
    }

    /// Speed commands for the coming `period`, one per simulation step of length `dt`:
    /// element `k` is the mean speed along the path over `[k·dt, (k+1)·dt]` (path length / dt),
    /// so that a simulator moving `v·dt` per step (SUMO's Euler update) stays on the
    /// trajectory's arc length. Beyond the trajectory's end, the end speed is held.
    pub fn speed_commands(&self, dt: Seconds, period: Seconds) -> Result<Vec<MetersPerSecond>, ProfileError> {
        let n = Self::count(dt, period)?;
        let end = self.duration().0;
        let v_end = self.speed_at(self.duration()).0;
        Ok((0..n)
            .map(|k| {
                let a = k as f64 * dt.0;
                let b = a + dt.0;
                let inside = self.arc_length(Seconds(a), Seconds(b.min(end)));
                let beyond = (b - a.max(end)).max(0.0) * v_end;
                MetersPerSecond((inside + beyond) / dt.0)
            })
            .collect())
    }

    /// The 2-D reference at `t = dt, 2·dt, …` up to `period` (inclusive), with heading and
    /// curvature; while at rest the last defined heading (or `rest_heading`) is carried.
    pub fn reference(&self, dt: Seconds, period: Seconds, rest_heading: Radians) -> Result<Vec<ReferencePoint>, ProfileError> {
        let n = Self::count(dt, period)?;
        let mut heading = rest_heading;
        Ok((1..=n)
            .map(|k| {
                let st = self.eval(dt * k as f64);
                if let Some(h) = st.heading() {
                    heading = h;
                }
                ReferencePoint {
                    t: st.t,
                    pos: st.pos,
                    heading,
                    curvature: st.curvature(),
                    speed: st.speed(),
                    accel: st.tangential_accel(),
                }
            })
            .collect())
    }
}
