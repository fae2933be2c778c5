//! Tracking control and the safety state machine, pure (no sockets, no clock: time is an
//! argument).
//!
//! * [`Reference`]: a car's refined 2-D trajectory from one plan (the planner's own
//!   `VehiclePlan::refinement`), sampled in time with heading and curvature, with each sample's
//!   distance along the car's route.
//! * [`track`]: pure pursuit on the reference (steering) and speed feed-forward from the
//!   reference speed plus feedback on the along-route error, clamped to the car's limits.
//! * [`cruise`]: pure pursuit on the route itself at a given speed (outside the control zone).
//! * The footprint guard and the breaker's free-drive test live in the supervisor
//!   ([`crate::supervise::footprint`]).
//! * [`decide`] / [`CarSafety`]: the watchdog: which stop cause, if any, overrides the
//!   controller for a car, and the transitions to log.

use super::config::{wrap_angle, CarConfig, ControlConfig};
use crate::core::geometry::RoutePolyline;
use crate::core::grid::GridPath;
use crate::core::refine::{ProfileError, RefinedTrajectory};
use crate::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
pub use crate::supervise::footprint::Observed;

/// A command for one car.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Forward speed.
    pub speed: MetersPerSecond,
    /// Steering angle (positive = left).
    pub steer: Radians,
}

impl Command {
    /// Stand still, wheels as they are.
    pub fn stop(steer: Radians) -> Command { Command { speed: MetersPerSecond::ZERO, steer } }
}

/// The limits of a car that the controller clamps to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarModel {
    /// Wheelbase.
    pub wheelbase: Meters,
    /// Largest steering angle (symmetric).
    pub max_steer: Radians,
    /// Largest speed.
    pub max_speed: MetersPerSecond,
}

impl CarModel {
    /// From a car's config.
    pub fn of(car: &CarConfig) -> CarModel {
        CarModel { wheelbase: Meters(car.wheelbase_m), max_steer: Radians(car.max_steer_rad), max_speed: MetersPerSecond(car.max_speed_mps) }
    }
}

/// One sample of a [`Reference`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefSample {
    /// Time since the plan's snapshot.
    pub t: Seconds,
    /// Position.
    pub pos: Point2,
    /// Heading.
    pub heading: Radians,
    /// Speed.
    pub speed: MetersPerSecond,
    /// Acceleration along the path.
    pub accel: MetersPerSecond2,
    /// Signed curvature of the path, 1/m (0 on the grid reference, which follows the route).
    pub curvature: f64,
    /// Projection onto the car's route.
    pub along: Meters,
}

/// A car's reference from one plan: samples at `t = 0, dt, 2dt, …` of the refined trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Snapshot time of the plan (the bridge's clock).
    pub t0: Seconds,
    /// The samples (at least one).
    pub samples: Vec<RefSample>,
}

impl Reference {
    /// The 2-D reference of a refined trajectory (the planner's `VehiclePlan::refinement`):
    /// its state at `t = 0` and [`RefinedTrajectory::reference`] every `dt` over its duration
    /// (position, heading, curvature, speed, acceleration); `route` gives each sample's
    /// along-route distance, `heading` is carried while the trajectory is at rest.
    pub fn from_refined(traj: &RefinedTrajectory, t0: Seconds, dt: Seconds, route: &RoutePolyline, heading: Radians) -> Result<Reference, ProfileError> {
        let st = traj.eval(Seconds::ZERO);
        let h0 = st.heading().unwrap_or(heading);
        let first = RefSample { t: Seconds::ZERO, pos: st.pos, heading: h0, speed: st.speed(), accel: st.tangential_accel(), curvature: st.curvature(), along: route.project(st.pos) };
        let rest = traj.reference(dt, traj.duration(), h0)?;
        let mut samples = Vec::with_capacity(rest.len() + 1);
        samples.push(first);
        samples.extend(rest.iter().map(|p| RefSample { t: p.t, pos: p.pos, heading: p.heading, speed: p.speed, accel: p.accel, curvature: p.curvature, along: route.project(p.pos) }));
        Ok(Reference { t0, samples })
    }

    /// The along-route reference of a planner motion (`motion = "body"`, `core::motion`), sampled
    /// every `dt`; heading from the route.
    pub fn from_motion(m: &crate::core::motion::AlongMotion, t0: Seconds, dt: Seconds, route: &RoutePolyline) -> Reference {
        let dur = m.duration();
        let n = if dt.0 > 0.0 { ((dur / dt.0).ceil() as usize).min(100_000) } else { 0 };
        let samples = (0..=n)
            .map(|j| {
                let t = (j as f64 * dt.0).min(dur);
                let (s, v, a) = m.at(t);
                RefSample {
                    t: Seconds(t),
                    pos: route.point_at(Meters(s)),
                    heading: route.heading_at(Meters(s)),
                    speed: MetersPerSecond(v),
                    accel: MetersPerSecond2(a),
                    curvature: 0.0,
                    along: Meters(s),
                }
            })
            .collect();
        Reference { t0, samples }
    }

    /// The along-route reference of a sampled grid trajectory, used when the refinement QP is
    /// infeasible (its braking fallback would stall a car that stands near the back of its
    /// cell, since every replan asks the same): knots at `t = k·step` at the middle of the
    /// along-route range of path cell `indices[k]` (`indices[0]`: the car's own `along`; never
    /// backwards; a repeated cell holds), linear in between with the slope capped at
    /// `max_speed`; positions and headings on the route.
    #[allow(clippy::too_many_arguments)]
    pub fn from_grid(
        path: &GridPath,
        indices: &[u32],
        along: Meters,
        t0: Seconds,
        step: Seconds,
        dt: Seconds,
        route: &RoutePolyline,
        max_speed: MetersPerSecond,
    ) -> Reference {
        let mut knots = vec![along.0];
        for k in 1..indices.len() {
            let prev = knots[k - 1];
            let i = (indices[k] as usize).min(path.len().saturating_sub(1));
            let same = indices[k] == indices[k - 1];
            let (a, b) = path.along_range(i);
            let mid = 0.5 * (a.0 + b.0);
            let target = if same { prev } else { mid.max(prev) };
            knots.push(target.min(prev + max_speed.0 * step.0));
        }
        let dur = step.0 * (knots.len() - 1) as f64;
        let n = if dt.0 > 0.0 { (dur / dt.0).ceil() as usize } else { 0 };
        let mut samples = Vec::with_capacity(n + 1);
        for j in 0..=n.min(100_000) {
            let t = (j as f64 * dt.0).min(dur);
            let k = if step.0 > 0.0 { ((t / step.0).floor() as usize).min(knots.len().saturating_sub(2)) } else { 0 };
            let (s, v) = if knots.len() < 2 {
                (knots[0], 0.0)
            } else {
                let f = ((t - k as f64 * step.0) / step.0).clamp(0.0, 1.0);
                (knots[k] + f * (knots[k + 1] - knots[k]), (knots[k + 1] - knots[k]) / step.0)
            };
            let v = if j == n { 0.0 } else { v };
            samples.push(RefSample {
                t: Seconds(t),
                pos: route.point_at(Meters(s)),
                heading: route.heading_at(Meters(s)),
                speed: MetersPerSecond(v),
                accel: MetersPerSecond2::ZERO,
                curvature: 0.0,
                along: Meters(s),
            });
        }
        Reference { t0, samples }
    }

    /// A reference standing at `pos` (used for tests and holds).
    pub fn standing(t0: Seconds, pos: Point2, heading: Radians, route: &RoutePolyline) -> Reference {
        Reference { t0, samples: vec![RefSample { t: Seconds::ZERO, pos, heading, speed: MetersPerSecond::ZERO, accel: MetersPerSecond2::ZERO, curvature: 0.0, along: route.project(pos) }] }
    }

    /// Linear interpolation at time `tau` since the plan (clamped to the samples).
    pub fn at(&self, tau: Seconds) -> RefSample {
        let s = &self.samples;
        let last = s[s.len() - 1];
        if tau.0 <= s[0].t.0 {
            return s[0];
        }
        if tau.0 >= last.t.0 {
            return last;
        }
        let k = s.partition_point(|x| x.t.0 <= tau.0).clamp(1, s.len() - 1);
        let (a, b) = (s[k - 1], s[k]);
        let span = b.t.0 - a.t.0;
        let f = if span > 0.0 { (tau.0 - a.t.0) / span } else { 0.0 };
        let lerp = |x: f64, y: f64| x + f * (y - x);
        RefSample {
            t: tau,
            pos: Point2::new(lerp(a.pos.x.0, b.pos.x.0), lerp(a.pos.y.0, b.pos.y.0)),
            heading: Radians(a.heading.0 + f * wrap_angle(b.heading.0 - a.heading.0)),
            speed: MetersPerSecond(lerp(a.speed.0, b.speed.0)),
            accel: MetersPerSecond2(lerp(a.accel.0, b.accel.0)),
            curvature: lerp(a.curvature, b.curvature),
            along: Meters(lerp(a.along.0, b.along.0)),
        }
    }

    /// The reference positions from `tau` on (for the published path).
    pub fn points_from(&self, tau: Seconds) -> Vec<(Point2, Radians)> {
        let mut v = vec![{
            let s = self.at(tau);
            (s.pos, s.heading)
        }];
        v.extend(self.samples.iter().filter(|s| s.t.0 > tau.0).map(|s| (s.pos, s.heading)));
        v
    }
}

fn rear_axle(obs: &Observed, car: &CarModel) -> Point2 {
    let (s, c) = obs.heading.0.sin_cos();
    let half = 0.5 * car.wheelbase.0;
    Point2::new(obs.pos.x.0 - half * c, obs.pos.y.0 - half * s)
}

/// Pure-pursuit steering towards the point of `path` `lookahead` beyond the rear axle's
/// projection, clamped to the car's steering limit.
pub fn pure_pursuit(path: &RoutePolyline, obs: &Observed, car: &CarModel, lookahead: Meters) -> Radians {
    let rear = rear_axle(obs, car);
    let s = path.project(rear);
    let target = path.point_at(s + lookahead);
    let (dx, dy) = (target.x.0 - rear.x.0, target.y.0 - rear.y.0);
    let (sn, cs) = obs.heading.0.sin_cos();
    let (lx, ly) = (cs * dx + sn * dy, -sn * dx + cs * dy);
    let ld2 = lx * lx + ly * ly;
    let max = car.max_steer.0;
    if ld2 < 1e-12 {
        return Radians(0.0);
    }
    // Curvature of the arc through the rear axle and the target: 2·y / L².
    let kappa = 2.0 * ly / ld2;
    let mut steer = (car.wheelbase.0 * kappa).atan();
    if lx < 0.0 {
        // Target behind: full lock towards it.
        steer = max.copysign(ly);
    }
    Radians(steer.clamp(-max, max))
}

fn lookahead(gains: &ControlConfig, speed: MetersPerSecond) -> Meters {
    Meters(gains.lookahead_m + gains.lookahead_time_s * speed.0.abs())
}

/// Track a reference at time `now` (the bridge's clock): pure pursuit on the reference from
/// `now` on (continued by the route past its end); speed = reference speed `preview_s` ahead
/// (feed-forward through the car's speed lag) + gain × along-route error at `now` (capped),
/// clamped to `[0, max_speed]`. A standing reference the car has reached gives speed 0.
pub fn track(reference: &Reference, route: &RoutePolyline, obs: &Observed, now: Seconds, car: &CarModel, gains: &ControlConfig) -> Command {
    let tau = now - reference.t0;
    let r = reference.at(tau);
    let ff = reference.at(tau + Seconds(gains.preview_s));
    // Lateral path: the reference from `tau` on, then the route beyond the reference's end.
    let mut pts: Vec<Point2> = reference.points_from(tau).into_iter().map(|(p, _)| p).collect();
    let end_along = reference.samples[reference.samples.len() - 1].along;
    let route_pts = route.points();
    for (i, p) in route_pts.iter().enumerate() {
        if route.vertex_along(i).0 > end_along.0 + 1e-6 {
            pts.push(*p);
        }
    }
    let lat = match RoutePolyline::new(pts) {
        Ok(p) => p,
        Err(_) => route.clone(),
    };
    let v_look = ff.speed.max(obs.speed);
    let steer = pure_pursuit(&lat, obs, car, lookahead(gains, v_look));
    let err = r.along.0 - obs.along.0;
    let corr = (gains.along_gain_per_s * err).clamp(-gains.max_correction_mps, gains.max_correction_mps);
    let mut v = ff.speed.0 + corr;
    if ff.speed.0 < gains.standstill_mps && err <= 0.01 {
        v = 0.0;
    }
    Command { speed: MetersPerSecond(v.clamp(0.0, car.max_speed.0)), steer }
}

/// Drive along the route at `speed` (outside the control zone), slowing linearly to 0 over the
/// last `slow_zone` before the route's end.
pub fn cruise(route: &RoutePolyline, obs: &Observed, speed: MetersPerSecond, slow_zone: Meters, car: &CarModel, gains: &ControlConfig) -> Command {
    let steer = pure_pursuit(route, obs, car, lookahead(gains, speed));
    let remaining = (route.length() - obs.along).0.max(0.0);
    let f = if slow_zone.0 > 0.0 { (remaining / slow_zone.0).min(1.0) } else { 1.0 };
    Command { speed: MetersPerSecond((speed.0 * f).clamp(0.0, car.max_speed.0)), steer }
}

/// Why a car is commanded to stop.
#[derive(Debug, Clone, PartialEq)]
pub enum StopCause {
    /// No pose received yet.
    NoPose,
    /// The newest pose is older than the timeout.
    PoseTimeout {
        /// Its age.
        age: Seconds,
    },
    /// The emergency stop is engaged.
    EStop,
    /// The rosbridge link was lost (stop sent as soon as it is back).
    LinkLost,
    /// The planner failed (for all cars, or for this one).
    PlannerFailed(String),
    /// No plan yet (start-up, or after a reconnect until the next planning cycle).
    NoPlan,
    /// Driving on would make its footprint overlap another car's within the guard horizon,
    /// and it is the less advanced of the two (last-line guard; the plan is not violated
    /// otherwise).
    Conflict(String),
    /// The car reached the end of its route.
    RouteEnd,
    /// The bridge is shutting down (Ctrl-C).
    Shutdown,
}

impl std::fmt::Display for StopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopCause::NoPose => write!(f, "no pose received"),
            StopCause::PoseTimeout { age } => write!(f, "pose timeout (newest pose {:.0} ms old)", age.0 * 1e3),
            StopCause::EStop => write!(f, "emergency stop"),
            StopCause::LinkLost => write!(f, "rosbridge link lost"),
            StopCause::PlannerFailed(e) => write!(f, "planner failed: {e}"),
            StopCause::NoPlan => write!(f, "no plan yet"),
            StopCause::Conflict(o) => write!(f, "footprint conflict with {o} (yields)"),
            StopCause::RouteEnd => write!(f, "end of route"),
            StopCause::Shutdown => write!(f, "shutdown"),
        }
    }
}

impl StopCause {
    /// A short machine-readable name (CSV `cause` column).
    pub fn kind(&self) -> &'static str {
        match self {
            StopCause::NoPose => "no_pose",
            StopCause::PoseTimeout { .. } => "pose_timeout",
            StopCause::EStop => "estop",
            StopCause::LinkLost => "link_lost",
            StopCause::PlannerFailed(_) => "planner_failed",
            StopCause::NoPlan => "no_plan",
            StopCause::Conflict(_) => "conflict",
            StopCause::RouteEnd => "route_end",
            StopCause::Shutdown => "shutdown",
        }
    }
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// What the watchdog looks at for one car at one control tick.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyInputs {
    /// Shutting down.
    pub shutdown: bool,
    /// Whether the rosbridge link is up.
    pub link_up: bool,
    /// Emergency stop engaged.
    pub estop: bool,
    /// Age of the newest pose (`None`: never received).
    pub pose_age: Option<Seconds>,
    /// The planner's error for this car (whole-cycle failure or no path), if any.
    pub planner_error: Option<String>,
    /// Whether a usable plan exists for this car.
    pub has_plan: bool,
    /// Whether the car reached its route's end.
    pub route_done: bool,
    /// The car it must yield to (footprint guard), if any.
    pub conflict: Option<String>,
}

/// The stop cause that applies, by priority: shutdown, link lost, e-stop, no pose, stale pose, planner
/// failure, no plan, end of route; `None` = drive.
pub fn decide(i: &SafetyInputs, pose_timeout: Seconds) -> Option<StopCause> {
    if i.shutdown {
        return Some(StopCause::Shutdown);
    }
    if !i.link_up {
        return Some(StopCause::LinkLost);
    }
    if i.estop {
        return Some(StopCause::EStop);
    }
    match i.pose_age {
        None => return Some(StopCause::NoPose),
        Some(age) if age.0 > pose_timeout.0 => return Some(StopCause::PoseTimeout { age }),
        _ => {}
    }
    if let Some(e) = &i.planner_error {
        return Some(StopCause::PlannerFailed(e.clone()));
    }
    if !i.has_plan {
        return Some(StopCause::NoPlan);
    }
    if let Some(o) = &i.conflict {
        return Some(StopCause::Conflict(o.clone()));
    }
    if i.route_done {
        return Some(StopCause::RouteEnd);
    }
    None
}

/// A change of a car's safety state, to be logged.
#[derive(Debug, Clone, PartialEq)]
pub enum Transition {
    /// The car is (now) stopped for this cause.
    Stopped(StopCause),
    /// The car drives again.
    Resumed,
}

/// One car's safety state: driving, or stopped with a cause.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CarSafety {
    stopped: Option<StopCause>,
    started: bool,
}

impl CarSafety {
    /// The current stop cause (`None` = driving).
    pub fn stop_cause(&self) -> Option<&StopCause> { self.stopped.as_ref() }

    /// Apply this tick's decision; returns the transition if the state (or the kind of cause)
    /// changed. The first call always reports.
    pub fn update(&mut self, decision: Option<StopCause>) -> Option<Transition> {
        let first = !self.started;
        self.started = true;
        let changed = match (&self.stopped, &decision) {
            (None, None) => false,
            (Some(a), Some(b)) => a.kind() != b.kind(),
            _ => true,
        };
        self.stopped = decision;
        if !(changed || first) {
            return None;
        }
        Some(match &self.stopped {
            Some(c) => Transition::Stopped(c.clone()),
            None => Transition::Resumed,
        })
    }

    /// Force a stop cause (e.g. link lost) and report it if new.
    pub fn force(&mut self, cause: StopCause) -> Option<Transition> { self.update(Some(cause)) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::geometry::crossroad_route;
    use crate::core::settings::{Approach, CrossroadGeometry, Turn};

    fn car() -> CarModel { CarModel { wheelbase: Meters(0.2), max_steer: Radians(0.6), max_speed: MetersPerSecond(1.0) } }

    #[test]
    fn pure_pursuit_steers_towards_the_path() {
        let route = RoutePolyline::new(vec![Point2::new(-5.0, 0.0), Point2::new(5.0, 0.0)]).unwrap();
        let g = ControlConfig::default();
        // Car left of the path heading east: steer right (negative).
        let obs = Observed { pos: Point2::new(0.0, 0.1), heading: Radians(0.0), speed: MetersPerSecond(0.5), along: Meters(5.0) };
        assert!(pure_pursuit(&route, &obs, &car(), Meters(0.3)).0 < -0.05);
        let obs = Observed { pos: Point2::new(0.0, -0.1), ..obs };
        assert!(pure_pursuit(&route, &obs, &car(), Meters(0.3)).0 > 0.05);
        let obs = Observed { pos: Point2::new(0.0, 0.0), ..obs };
        assert!(pure_pursuit(&route, &obs, &car(), Meters(0.3)).0.abs() < 1e-9);
        // Target behind (car heading west, above the eastbound path): full lock, to the left.
        let back = Observed { pos: Point2::new(0.0, 0.5), heading: Radians(std::f64::consts::PI), ..obs };
        assert!((pure_pursuit(&route, &back, &car(), Meters(0.3)).0 - 0.6).abs() < 1e-12);
        let c = cruise(&route, &Observed { pos: Point2::new(4.9, 0.0), along: Meters(9.9), ..obs }, MetersPerSecond(0.5), Meters(0.3), &car(), &g);
        assert!(c.speed.0 < 0.5 * 0.5);
    }

    #[test]
    fn speed_feedback_on_along_error() {
        let geom = CrossroadGeometry::default();
        let route = crossroad_route(&geom, Approach::West, Turn::Straight, 0).unwrap();
        let g = ControlConfig::default();
        let mk = |s: f64, v: f64, t: f64| {
            let p = route.point_at(Meters(s));
            RefSample { t: Seconds(t), pos: p, heading: Radians(0.0), speed: MetersPerSecond(v), accel: MetersPerSecond2::ZERO, curvature: 0.0, along: Meters(s) }
        };
        let reference = Reference { t0: Seconds(10.0), samples: (0..=10).map(|k| mk(1.0 + 0.05 * k as f64, 0.5, 0.1 * k as f64)).collect() };
        let at = |s: f64| Observed { pos: route.point_at(Meters(s)), heading: Radians(0.0), speed: MetersPerSecond(0.5), along: Meters(s) };
        let on = track(&reference, &route, &at(1.25), Seconds(10.5), &car(), &g);
        assert!((on.speed.0 - 0.5).abs() < 1e-9, "{on:?}");
        let behind = track(&reference, &route, &at(1.1), Seconds(10.5), &car(), &g);
        assert!(behind.speed.0 > 0.6);
        let ahead = track(&reference, &route, &at(1.4), Seconds(10.5), &car(), &g);
        assert!(ahead.speed.0 < 0.4);
        // Standing reference reached: speed 0.
        let stand = Reference::standing(Seconds(0.0), route.point_at(Meters(1.0)), Radians(0.0), &route);
        assert_eq!(track(&stand, &route, &at(1.0), Seconds(1.0), &car(), &g).speed.0, 0.0);
        assert_eq!(track(&stand, &route, &at(1.2), Seconds(1.0), &car(), &g).speed.0, 0.0);
    }

    #[test]
    fn reference_from_the_planners_refinement_has_heading_and_curvature() {
        use crate::core::refine::BezierPiece;
        // A quarter circle-ish quadratic from (0,0) heading east to (1,1) heading north in 2 s.
        let piece = BezierPiece { start_time: Seconds(0.0), duration: Seconds(2.0), segment: None, x: vec![0.0, 1.0, 1.0], y: vec![0.0, 0.0, 1.0] };
        let traj = RefinedTrajectory { degree: 2, pieces: vec![piece] };
        let route = RoutePolyline::new(vec![Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(1.0, 1.0)]).unwrap();
        let r = Reference::from_refined(&traj, Seconds(5.0), Seconds(0.1), &route, Radians(0.0)).unwrap();
        assert_eq!(r.samples.len(), 21);
        assert_eq!(r.samples[0].t, Seconds(0.0));
        assert!(r.samples[0].heading.0.abs() < 1e-9 && (r.samples[20].heading.0 - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(r.samples.iter().all(|s| s.curvature > 0.0), "left turn: positive curvature");
        assert!((r.samples[20].along.0 - 2.0).abs() < 1e-9);
        assert!(Reference::from_refined(&traj, Seconds(5.0), Seconds(0.0), &route, Radians(0.0)).is_err());
    }

    #[test]
    fn watchdog_priorities_and_transitions() {
        let to = Seconds(0.2);
        let ok = SafetyInputs { shutdown: false, link_up: true, estop: false, pose_age: Some(Seconds(0.01)), planner_error: None, has_plan: true, route_done: false, conflict: None };
        assert_eq!(decide(&ok, to), None);
        assert_eq!(decide(&SafetyInputs { pose_age: None, ..ok.clone() }, to), Some(StopCause::NoPose));
        assert_eq!(decide(&SafetyInputs { pose_age: Some(Seconds(0.25)), ..ok.clone() }, to), Some(StopCause::PoseTimeout { age: Seconds(0.25) }));
        assert_eq!(decide(&SafetyInputs { estop: true, pose_age: None, ..ok.clone() }, to), Some(StopCause::EStop));
        assert_eq!(decide(&SafetyInputs { planner_error: Some("x".into()), ..ok.clone() }, to), Some(StopCause::PlannerFailed("x".into())));
        assert_eq!(decide(&SafetyInputs { has_plan: false, ..ok.clone() }, to), Some(StopCause::NoPlan));
        assert_eq!(decide(&SafetyInputs { link_up: false, estop: true, ..ok.clone() }, to), Some(StopCause::LinkLost));
        assert_eq!(decide(&SafetyInputs { route_done: true, ..ok.clone() }, to), Some(StopCause::RouteEnd));
        assert_eq!(decide(&SafetyInputs { conflict: Some("b".into()), route_done: true, ..ok.clone() }, to), Some(StopCause::Conflict("b".into())));
        let mut s = CarSafety::default();
        assert_eq!(s.update(Some(StopCause::NoPose)), Some(Transition::Stopped(StopCause::NoPose)));
        assert_eq!(s.update(Some(StopCause::NoPose)), None);
        assert_eq!(s.update(None), Some(Transition::Resumed));
        assert_eq!(s.update(None), None);
        assert!(matches!(s.update(Some(StopCause::PoseTimeout { age: Seconds(0.3) })), Some(Transition::Stopped(_))));
        assert_eq!(s.update(Some(StopCause::PoseTimeout { age: Seconds(0.4) })), None);
    }
}
