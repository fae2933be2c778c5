//! Reading a plan into motion: which motion a planned vehicle follows ([`read_plan`] →
//! [`Motion`]), and the along-route target [`Profile`] of each kind (the SUMO loop commands
//! speeds from it; the bridge builds its 2-D references from the same [`Motion`]).

use crate::core::baselines::SpeedSchedule;
use crate::core::geometry::RoutePolyline;
use crate::core::motion::AlongMotion;
use crate::core::planner::{VehiclePlan, VehicleStatus};
use crate::core::refine::RefinedTrajectory;
use crate::core::units::{Meters, MetersPerSecond, Seconds};

/// A vehicle standing below this fraction of its top speed counts as standing (the reading of a
/// braking fallback, the deadlock breaker's stall test).
pub const STANDING_FRACTION: f64 = 0.05;

/// Which motion the plan gives a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion<'p> {
    /// An explicit speed schedule (`mpc`).
    Schedule(&'p SpeedSchedule),
    /// The planner's checked body motion along the route (`motion = "body"`): what the IM checked.
    Body(&'p AlongMotion),
    /// The refined Bézier trajectory (optimal, or the braking fallback of a moving vehicle).
    Refined(&'p RefinedTrajectory),
    /// The sampled grid trajectory (cell middles at the grid steps): no refinement, or a braking
    /// fallback of a vehicle standing still whose grid trajectory moves. At some positions in a
    /// cell no Bézier in the corridor restarts from rest, and the vehicle would stay there cycle
    /// after cycle (seen under continuous traffic: queues frozen for minutes).
    Grid,
    /// Drive on along the route: before or past the grid, or (with [`Reading::exit_cells`])
    /// leaving at the zone edge. The SUMO loop leaves such a vehicle to what drives it (SUMO's
    /// car following, or its last profile); the bridge cruises it.
    Cruise,
    /// No motion to follow: the vehicle holds (why).
    Hold(&'static str),
}

/// How an adapter reads plans (its one parameter).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// A planned vehicle this many cells (or fewer) from the end of its grid path cruises out
    /// (`None`: it follows its plan to the end; the SUMO loop hands vehicles back past the box).
    pub exit_cells: Option<usize>,
}

/// The motion `vp` gives a vehicle now moving at `speed` with top speed `v_max`; `schedule` is
/// the method's explicit speed schedule of that vehicle, if any.
pub fn read_plan<'p>(vp: &'p VehiclePlan, schedule: Option<&'p SpeedSchedule>, speed: MetersPerSecond, v_max: MetersPerSecond, reading: Reading) -> Motion<'p> {
    match &vp.status {
        VehicleStatus::NotYetInGrid | VehicleStatus::LeftGrid => return Motion::Cruise,
        VehicleStatus::NoPath(_) => return Motion::Hold("no grid path"),
        VehicleStatus::Planned => {}
    }
    if let (Some(n), Some(p), Some(l)) = (reading.exit_cells, &vp.path, vp.l) {
        if l + n >= p.len() {
            return Motion::Cruise;
        }
    }
    if let Some(ss) = schedule {
        return Motion::Schedule(ss);
    }
    if let Some(m) = &vp.motion {
        return Motion::Body(m);
    }
    if vp.path.is_none() {
        return Motion::Hold("no grid path");
    }
    let Some(refined) = vp.refinement.as_ref() else { return Motion::Grid };
    let standing = speed.0 < STANDING_FRACTION * v_max.0;
    if refined.status.is_fallback() && standing && vp.path_indices.windows(2).any(|w| w[1] > w[0]) {
        return Motion::Grid;
    }
    Motion::Refined(&refined.trajectory)
}

/// Whether the grid trajectory of `vp` reaches the last cell of its grid path (the vehicle is
/// leaving the control zone).
pub fn is_leaving(vp: &VehiclePlan) -> bool {
    match (vp.path.as_ref(), vp.path_indices.last()) {
        (Some(p), Some(&ix)) => ix as usize + 1 >= p.len(),
        _ => false,
    }
}

/// A vehicle's planned motion along its route: target along-route distances sampled every `dt`
/// from `t0` (simulation time), linearly interpolated and held after the last sample.
///
/// Tracking: each SUMO step the vehicle is commanded the speed that brings it from where it is
/// to the target one step later, `v = (s*(t + Δt) − s(t)) / Δt`, clipped to `[0, v_max]`. SUMO
/// applies the acceleration limits (speed mode bits 1 and 2). Position feedback keeps the
/// vehicle on its planned cells instead of letting the error of an open-loop speed profile
/// accumulate.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Simulation time of the first sample, in seconds.
    pub t0: Seconds,
    /// Sampling step, in seconds.
    pub dt: Seconds,
    /// Target along-route distances, in metres.
    pub along: Vec<Meters>,
}

impl Profile {
    /// The target along-route distance at simulation time `t`.
    pub fn target(&self, t: Seconds) -> Option<Meters> {
        let n = self.along.len();
        if n == 0 {
            return None;
        }
        let u = ((t.0 - self.t0.0) / self.dt.0).max(0.0);
        let i = u.floor() as usize;
        if i + 1 >= n {
            return Some(self.along[n - 1]);
        }
        let f = u - i as f64;
        Some(Meters(self.along[i].0 * (1.0 - f) + self.along[i + 1].0 * f))
    }

    /// The speed command at time `now` for a vehicle at `along`, over a step of `step`.
    pub fn command(&self, now: Seconds, step: Seconds, along: Meters, v_max: MetersPerSecond) -> Option<MetersPerSecond> {
        let target = self.target(now + step)?;
        Some(MetersPerSecond(((target.0 - along.0) / step.0).clamp(0.0, v_max.0)))
    }
}

/// Where a vehicle is when its profile is made.
#[derive(Debug, Clone, Copy)]
pub struct Start<'a> {
    /// Along-route distance now.
    pub along: Meters,
    /// Its route.
    pub route: &'a RoutePolyline,
    /// Top speed.
    pub v_max: MetersPerSecond,
}

/// The target profile of `motion` (from [`read_plan`]) for the vehicle at `start`, made at `now`;
/// `step_s` is the grid step, `sumo_step` the SUMO step. `None` for [`Motion::Cruise`] and
/// [`Motion::Hold`] (and a grid trajectory without samples).
pub fn profile(motion: Motion<'_>, vp: &VehiclePlan, start: Start<'_>, now: Seconds, step_s: Seconds, sumo_step: Seconds) -> Option<Profile> {
    match motion {
        Motion::Schedule(ss) => Some(schedule_profile(ss, start.along, now)),
        Motion::Body(m) => Some(body_profile(m, is_leaving(vp), now, sumo_step)),
        Motion::Refined(traj) => refined_profile(traj, vp, start, now, step_s, sumo_step),
        Motion::Grid => grid_profile(vp, start.along, now, step_s),
        Motion::Cruise | Motion::Hold(_) => None,
    }
}

/// The target profile of an explicit speed schedule (MPC): the along-route positions it reaches.
pub fn schedule_profile(ss: &SpeedSchedule, along: Meters, now: Seconds) -> Profile {
    let mut a = vec![along];
    for v in &ss.speeds {
        let last = a[a.len() - 1];
        a.push(last + *v * ss.dt);
    }
    Profile { t0: now, dt: ss.dt, along: a }
}

/// The target profile of a planned motion (`motion = "body"`): its samples as they are — the
/// motion the IM checked. A motion whose grid trajectory reaches the last cell of its grid path
/// (`leaving`) goes on at its final speed after the horizon (the next plan or the hand-back after
/// the box takes over well before).
pub fn body_profile(m: &AlongMotion, leaving: bool, now: Seconds, dt: Seconds) -> Profile {
    // Sampled at the SUMO step (exact between the motion's samples), so that the speed commands
    // are the motion's own.
    let n = ((m.duration() / dt.0).ceil() as usize).min(1_000_000);
    let mut along: Vec<Meters> = (0..=n).map(|k| Meters(m.at(dt.0 * k as f64).0)).collect();
    if leaving {
        let v_end = m.v.last().copied().unwrap_or(0.0);
        let last = m.s.last().copied().unwrap_or(0.0);
        for i in 1..=(10 * n.max(1)) {
            along.push(Meters(last + v_end * dt.0 * i as f64));
        }
    }
    Profile { t0: now, dt, along }
}

/// A profile driving on along the route at `v_max` from `along` to `end` (the deadlock breaker's).
pub fn drive_on(along: Meters, end: Meters, now: Seconds, step: Seconds, v_max: MetersPerSecond) -> Profile {
    let n = ((((end.0 - along.0).max(0.0) / (v_max.0 * step.0).max(1e-6)).ceil() as usize) + 2).min(100_000);
    Profile { t0: now, dt: step, along: (0..n).map(|k| Meters(along.0 + v_max.0 * step.0 * k as f64)).collect() }
}

/// The target profile of a refined trajectory: its position every SUMO step, projected onto the
/// route.
///
/// The grid path ends at the edge of the control zone, where the library can only "stay"; a
/// vehicle whose trajectory reaches the last path cell is leaving, so from that moment on its
/// target keeps advancing at its speed there (at least one cell per grid step, at most `v_max`).
fn refined_profile(traj: &RefinedTrajectory, vp: &VehiclePlan, start: Start<'_>, now: Seconds, step_s: Seconds, sumo_step: Seconds) -> Option<Profile> {
    let path = vp.path.as_ref()?;
    let last = path.len().saturating_sub(1);
    let k_exit = vp.path_indices.iter().position(|&ix| ix as usize >= last);
    let t_exit = k_exit.map(|k| step_s.0 * k as f64);
    let horizon = traj.duration().0;
    let n = ((horizon / sumo_step.0).ceil() as usize).clamp(1, 100_000);
    let cell = (path.along_range(last).1 .0 - path.along_range(last).0 .0).max(1e-3);
    let v_max = start.v_max.0;
    let mut along = Vec::with_capacity(n + 1);
    along.push(start.along);
    let mut exit: Option<(f64, f64)> = None; // (time, speed) from which the target extrapolates
    let s0 = start.route.project(traj.eval(Seconds(0.0)).pos).0;
    for k in 1..=n {
        let t = (sumo_step.0 * k as f64).min(horizon);
        let prev = along[k - 1].0;
        let a = match (t_exit, exit) {
            (_, Some((te, ve))) => prev + ve * (t - te).min(sumo_step.0),
            (Some(te), None) if t >= te => {
                let ve = traj.speed_at(Seconds(te)).0.max(cell / step_s.0).min(v_max);
                exit = Some((te, ve));
                prev + ve * sumo_step.0
            }
            // Displacement along the route relative to the trajectory's start, so that the
            // vehicle's centre being off the centre line (chord of a turn) cancels out.
            _ => (start.along.0 + start.route.project(traj.eval(Seconds(t)).pos).0 - s0).max(prev),
        };
        along.push(Meters(a));
    }
    Some(Profile { t0: now, dt: sumo_step, along })
}

/// The target profile from the grid trajectory alone: at grid time step `k` the vehicle is to
/// be at the middle of path cell `path_indices[k]` (now: where it is, `along`).
pub fn grid_profile(vp: &VehiclePlan, along: Meters, now: Seconds, step_s: Seconds) -> Option<Profile> {
    let path = vp.path.as_ref()?;
    if vp.path_indices.is_empty() {
        return None;
    }
    let last = path.len().saturating_sub(1);
    let mut targets = vec![along];
    let mut beyond = 0.0;
    for &ix in vp.path_indices.iter().skip(1) {
        let (a, b) = path.along_range(ix as usize);
        let mid = 0.5 * (a.0 + b.0);
        if ix as usize >= last {
            beyond += (b.0 - a.0).max(1e-3);
            targets.push(Meters(mid + beyond));
        } else {
            // Never ask a vehicle to back up (it may already be past the cell middle).
            targets.push(Meters(mid.max(along.0)));
        }
    }
    for k in 1..targets.len() {
        if targets[k].0 < targets[k - 1].0 {
            targets[k] = targets[k - 1];
        }
    }
    Some(Profile { t0: now, dt: step_s, along: targets })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::ids::VehicleId;

    #[test]
    fn profile_interpolates_holds_and_tracks() {
        let p = Profile { t0: Seconds(1.0), dt: Seconds(0.5), along: vec![Meters(0.0), Meters(1.0)] };
        assert_eq!(p.target(Seconds(0.0)), Some(Meters(0.0)));
        assert_eq!(p.target(Seconds(1.25)), Some(Meters(0.5)));
        assert_eq!(p.target(Seconds(9.0)), Some(Meters(1.0)));
        // At 1.0 s and 0.1 m, the target 0.1 s later is 0.2 m: 1 m/s, capped at v_max.
        let v = p.command(Seconds(1.0), Seconds(0.1), Meters(0.1), MetersPerSecond(5.0)).unwrap();
        assert!((v.0 - 1.0).abs() < 1e-9);
        assert_eq!(p.command(Seconds(1.0), Seconds(0.1), Meters(0.1), MetersPerSecond(0.5)), Some(MetersPerSecond(0.5)));
        // Ahead of the target: stop, never reverse.
        assert_eq!(p.command(Seconds(1.0), Seconds(0.1), Meters(0.9), MetersPerSecond(5.0)), Some(MetersPerSecond(0.0)));
    }

    #[test]
    fn the_plan_status_says_which_motion() {
        let (v, vmax) = (MetersPerSecond(0.5), MetersPerSecond(1.0));
        let mut vp = VehiclePlan::empty(VehicleId::new("a"));
        vp.status = VehicleStatus::NotYetInGrid;
        assert_eq!(read_plan(&vp, None, v, vmax, Reading::default()), Motion::Cruise);
        vp.status = VehicleStatus::LeftGrid;
        assert_eq!(read_plan(&vp, None, v, vmax, Reading::default()), Motion::Cruise);
        vp.status = VehicleStatus::NoPath("x".into());
        assert!(matches!(read_plan(&vp, None, v, vmax, Reading::default()), Motion::Hold(_)));
        // Planned without a grid path: nothing to follow.
        vp.status = VehicleStatus::Planned;
        assert!(matches!(read_plan(&vp, None, v, vmax, Reading::default()), Motion::Hold(_)));
        // An explicit schedule wins over everything else of the plan.
        let ss = SpeedSchedule { dt: Seconds(0.1), speeds: vec![MetersPerSecond(1.0); 3] };
        assert!(matches!(read_plan(&vp, Some(&ss), v, vmax, Reading::default()), Motion::Schedule(_)));
        let p = schedule_profile(&ss, Meters(2.0), Seconds(5.0));
        assert_eq!(p.along.len(), 4);
        assert!((p.along[3].0 - 2.3).abs() < 1e-12);
    }

    #[test]
    fn drive_on_reaches_the_end() {
        let p = drive_on(Meters(1.0), Meters(2.0), Seconds(0.0), Seconds(0.1), MetersPerSecond(1.0));
        assert!(p.along.last().unwrap().0 >= 2.0);
        assert!(p.along.windows(2).all(|w| (w[1].0 - w[0].0 - 0.1).abs() < 1e-12));
    }
}
