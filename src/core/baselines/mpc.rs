//! Observe-then-plan MPC without communication (the paper's MPC baseline, after Fan et al.'s
//! Baidu Apollo planner): every vehicle observes the others' positions along their routes and plans
//! its own along-route motion by a receding-horizon QP (Clarabel), replanned every
//! `planning_period_s` (5 Hz at the paper's 0.2 s).
//!
//! # Conflict zones
//! For two vehicles from different approaches, the conflict zone on vehicle `i`'s route is the
//! range `[in_i, out_i]` of along-route distances where `i`'s centre is closer than the safety
//! distance `d_safe` ([`MpcSettings::safety_factor`] × the [`contact_distance`] of the two bodies,
//! half the sum of their diagonals: closer than that two bodies can touch, whatever their headings) to a point of `j`'s route where the two headings cross (points on parallel or
//! opposite headings are lanes side by side, or one lane after a merge, where SUMO's car following
//! applies: [`PARALLEL_COS`]); `j`'s zone likewise. Cached per pair of routes.
//!
//! # Who goes first (no communication: only what every vehicle observes)
//! A total order every vehicle computes alike from the same observation, so two vehicles never
//! both go: a vehicle whose centre is more than half a length into its zone goes before one that is
//! not; otherwise the right-of-way order of `core::priority` (front in the box, then closer to /
//! further past its box entry, then the smaller id). The second one keeps its centre before `in_i`
//! over the whole horizon until the first is *seen* past its own zone (`s_j > out_j`) — no
//! prediction that a foe which slows down would break. A vehicle already committed into its zone
//! is never told to stop in it.
//!
//! # The QP (per vehicle, `H` steps of `dt = planning_period_s`)
//! Variables: positions `s_1..s_H`, speeds `v_1..v_H`, accelerations `a_0..a_{H-1}` and a slack
//! per step. Double-integrator dynamics from the observed `(s_0, v_0)`; `0 ≤ v ≤ v_max`,
//! `−decel ≤ a ≤ accel`; stop constraints `s_k + v_k·v_max/(2·decel) ≤ in_i + slack_k` (the
//! position plus a linear upper bound of the stopping distance, so the vehicle can still stop
//! after the horizon), `slack ≥ 0`. Objective:
//! `Σ w_v (v_k − v_max)² + w_a a_k² + w_j (a_k − a_{k−1})² + w_s slack_k² + w_l slack_k`. The slack
//! (heavily weighted) keeps the QP feasible when the vehicle can no longer stop before the zone; a
//! positive slack (a stop bound it cannot keep) or a Clarabel failure gives a full-braking schedule
//! instead (a fallback): it stops as short of the zone as it can, never drives on into it.
//!
//! The plan's grid trajectory (for logs and space-time plots) is the QP's positions at the grid
//! steps projected onto the vehicle's grid path; the loop follows the explicit speed schedule.

use super::{assemble, GridStage, Method, MethodDiagnostics, MethodPlan, SpeedSchedule};
use crate::core::geometry::RoutePolyline;
use crate::core::grid::Projection;
use crate::core::priority::{has_priority, PriorityKey};
use crate::core::ids::VehicleId;
use crate::core::planner::{PlannerError, Snapshot, StageClock, VehicleState};
use crate::core::sample::SafetyReport;
use crate::core::settings::{Approach, CrossroadGeometry, InvalidSetting, PlannerSettings};
use crate::core::units::{Meters, MetersPerSecond, Seconds};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use std::collections::HashMap;
use std::sync::Arc;

/// Parameters of the MPC baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcSettings {
    /// Prediction/planning horizon, in planning periods (dimensionless; default 15 = 3 s at 5 Hz).
    pub horizon_steps: usize,
    /// Safety distance as a multiple of the centre distance at which the two bodies can touch
    /// ([`contact_distance`], half the sum of their diagonals; dimensionless; default 1.1: a margin
    /// for the zone's sampling and SUMO's tracking). It was 2 × the larger length (10 m for 5 m cars,
    /// almost twice the contact distance of 5.3 m): the zones reached 7.5 m before the road box and
    /// a vehicle held its foes for 4–5 s, so the junction served fewer vehicles than arrived
    /// (flow-1200 seed 1: mean delay 82 s; 6.6–9.9 s now, 0 collisions, guard off).
    pub safety_factor: f64,
    /// Time margin around a foe's predicted occupation of its zone, in seconds (default 0.4).
    pub margin_s: Seconds,
    /// Weight of the speed tracking term (per (m/s)²).
    pub w_speed: f64,
    /// Weight of the acceleration term (per (m/s²)²).
    pub w_accel: f64,
    /// Weight of the jerk term (per (m/s²)² of change per step).
    pub w_jerk: f64,
    /// Quadratic weight of the stop-constraint slack (per m²).
    pub w_slack: f64,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self { horizon_steps: 15, safety_factor: 1.1, margin_s: Seconds(0.4), w_speed: 1.0, w_accel: 0.1, w_jerk: 0.5, w_slack: 1e5 }
    }
}

impl MpcSettings {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if !(2..=200).contains(&self.horizon_steps) {
            return Err(InvalidSetting::new("mpc.horizon_steps", "must be in 2..=200"));
        }
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !pos(self.safety_factor) {
            return Err(InvalidSetting::new("mpc.safety_factor", "must be > 0"));
        }
        if !(self.margin_s.0.is_finite() && self.margin_s.0 >= 0.0) {
            return Err(InvalidSetting::new("mpc.margin_s", "must be >= 0"));
        }
        if !(pos(self.w_speed) && pos(self.w_accel) && pos(self.w_jerk) && pos(self.w_slack)) {
            return Err(InvalidSetting::new("mpc.weights", "must be > 0"));
        }
        Ok(())
    }
}

/// The conflict zones of two routes: along-route ranges on each (`None` if they never come
/// within the safety distance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConflictZone {
    /// `[in, out]` on the first route.
    pub a: (Meters, Meters),
    /// `[in, out]` on the second route.
    pub b: (Meters, Meters),
}

/// Two route points whose headings differ by less than 20° (or more than 160°) are not a crossing.
pub const PARALLEL_COS: f64 = 0.94;

/// The conflict zones of routes `ra` and `rb` for safety distance `d_safe`, sampling every `ds`.
pub fn conflict_zone(ra: &RoutePolyline, rb: &RoutePolyline, d_safe: Meters, ds: Meters) -> Option<ConflictZone> {
    let sample = |r: &RoutePolyline| {
        let n = (r.length().0 / ds.0).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| {
                let s = Meters(r.length().0 * k as f64 / n as f64);
                (s.0, r.point_at(s), r.heading_at(s).0)
            })
            .collect::<Vec<_>>()
    };
    let (pa, pb) = (sample(ra), sample(rb));
    let mut za: Option<(f64, f64)> = None;
    let mut zb: Option<(f64, f64)> = None;
    let grow = |z: &mut Option<(f64, f64)>, s: f64| {
        *z = Some(match *z {
            None => (s, s),
            Some((a, b)) => (a.min(s), b.max(s)),
        })
    };
    for &(sa, a, ha) in &pa {
        for &(sb, b, hb) in &pb {
            // Parallel or opposite headings are lanes side by side, or one lane after a merge
            // (car following): not a crossing.
            if a.dist(b).0 < d_safe.0 && (ha - hb).cos().abs() < PARALLEL_COS {
                grow(&mut za, sa);
                grow(&mut zb, sb);
            }
        }
    }
    match (za, zb) {
        (Some(a), Some(b)) => Some(ConflictZone { a: (Meters(a.0), Meters(a.1)), b: (Meters(b.0), Meters(b.1)) }),
        _ => None,
    }
}

/// Whether vehicle `id_a` must let `id_b` go first by the no-communication convention: a
/// fixed total order of the vehicles (the smaller id goes first). (Right-before-left is not a
/// total order: with all four arms occupied everybody yields to the right and nobody moves.)
pub fn convention_yields(_a: Approach, id_a: &VehicleId, _b: Approach, id_b: &VehicleId) -> bool { id_b < id_a }

/// Time to travel `dist` from speed `v0` accelerating at `accel` up to `vmax`.
pub fn time_to_cover(dist: f64, v0: f64, vmax: f64, accel: f64) -> f64 {
    if dist <= 0.0 {
        return 0.0;
    }
    let v0 = v0.clamp(0.0, vmax);
    let t_acc = (vmax - v0) / accel;
    let d_acc = v0 * t_acc + 0.5 * accel * t_acc * t_acc;
    if d_acc >= dist {
        // v0 t + a t²/2 = dist
        (-v0 + (v0 * v0 + 2.0 * accel * dist).sqrt()) / accel
    } else {
        t_acc + (dist - d_acc) / vmax
    }
}

/// The outcome of one vehicle's QP.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedPlan {
    /// Positions `s_1..s_H` (along-route).
    pub positions: Vec<f64>,
    /// Average speed over each step.
    pub speeds: Vec<f64>,
    /// Largest stop-constraint slack (m).
    pub max_slack: f64,
    /// Whether Clarabel failed (braking schedule used).
    pub failed: bool,
}

/// Solve the speed QP of the module doc. `stops[k]` is the stop bound on `s_{k+1}` (`None`: free).
#[allow(clippy::too_many_arguments)]
pub fn plan_speed(s0: f64, v0: f64, a_prev: f64, vmax: f64, accel: f64, decel: f64, dt: f64, stops: &[Option<f64>], w: &MpcSettings) -> SpeedPlan {
    let h = stops.len();
    let (is, iv, ia, isl) = (0, h, 2 * h, 3 * h);
    let nvar = 4 * h;
    // Objective (upper triangle).
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    let mut q = vec![0.0; nvar];
    let mut put = |r: usize, c: usize, x: f64| {
        let (r, c) = if r <= c { (r, c) } else { (c, r) };
        pi.push(r);
        pj.push(c);
        pv.push(x);
    };
    for k in 0..h {
        put(iv + k, iv + k, 2.0 * w.w_speed);
        q[iv + k] -= 2.0 * w.w_speed * vmax;
        put(ia + k, ia + k, 2.0 * (w.w_accel + w.w_jerk));
        if k >= 1 {
            put(ia + k - 1, ia + k - 1, 2.0 * w.w_jerk);
            put(ia + k - 1, ia + k, -2.0 * w.w_jerk);
        } else {
            q[ia] -= 2.0 * w.w_jerk * a_prev;
        }
        put(isl + k, isl + k, 2.0 * w.w_slack);
        q[isl + k] += w.w_slack * 0.01;
    }
    let p = CscMatrix::new_from_triplets(nvar, nvar, pi, pj, pv);
    // Constraints.
    let (mut ai, mut aj, mut av, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    let mut add = |cols: &[(usize, f64)], rhs: f64, row: &mut usize| {
        for &(c, x) in cols {
            ai.push(*row);
            aj.push(c);
            av.push(x);
        }
        b.push(rhs);
        *row += 1;
    };
    let half = 0.5 * dt * dt;
    for k in 0..h {
        if k == 0 {
            add(&[(is, 1.0), (ia, -half)], s0 + v0 * dt, &mut row);
            add(&[(iv, 1.0), (ia, -dt)], v0, &mut row);
        } else {
            add(&[(is + k, 1.0), (is + k - 1, -1.0), (iv + k - 1, -dt), (ia + k, -half)], 0.0, &mut row);
            add(&[(iv + k, 1.0), (iv + k - 1, -1.0), (ia + k, -dt)], 0.0, &mut row);
        }
    }
    let n_eq = row;
    for k in 0..h {
        add(&[(iv + k, 1.0)], vmax.max(v0), &mut row);
        add(&[(iv + k, -1.0)], 0.0, &mut row);
        add(&[(ia + k, 1.0)], accel, &mut row);
        add(&[(ia + k, -1.0)], decel, &mut row);
        add(&[(isl + k, -1.0)], 0.0, &mut row);
        if let Some(stop) = stops[k] {
            // Stopping distance v²/(2·decel) ≤ v·v_max/(2·decel): linear and conservative, so
            // the vehicle can still stop before the line after the horizon.
            add(&[(is + k, 1.0), (iv + k, vmax.max(v0) / (2.0 * decel)), (isl + k, -1.0)], stop, &mut row);
        }
    }
    let a = CscMatrix::new_from_triplets(row, nvar, ai, aj, av);
    let cones = [SupportedConeT::ZeroConeT(n_eq), SupportedConeT::NonnegativeConeT(row - n_eq)];
    let settings = DefaultSettings { verbose: false, max_iter: 200, ..DefaultSettings::default() };
    let brake = || brake_plan(s0, v0, decel, dt, h);
    let Ok(mut solver) = DefaultSolver::new(&p, &q, &a, &b, &cones, settings) else { return brake() };
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            let positions: Vec<f64> = x[is..is + h].to_vec();
            let mut speeds = Vec::with_capacity(h);
            let mut prev = s0;
            for &s in &positions {
                speeds.push(((s - prev) / dt).clamp(0.0, vmax.max(v0)));
                prev = s;
            }
            let max_slack = x[isl..isl + h].iter().cloned().fold(0.0, f64::max);
            SpeedPlan { positions, speeds, max_slack, failed: false }
        }
        _ => brake(),
    }
}

/// Braking at `decel` from `(s0, v0)` to a standstill, `h` steps of `dt`.
pub fn brake_plan(s0: f64, v0: f64, decel: f64, dt: f64, h: usize) -> SpeedPlan {
    let (mut s, mut v) = (s0, v0.max(0.0));
    let (mut positions, mut speeds) = (Vec::with_capacity(h), Vec::with_capacity(h));
    for _ in 0..h {
        let v1 = (v - decel * dt).max(0.0);
        let ds = 0.5 * (v + v1) * dt;
        s += ds;
        v = v1;
        positions.push(s);
        speeds.push(ds / dt);
    }
    SpeedPlan { positions, speeds, max_slack: 0.0, failed: true }
}

/// The MPC baseline (see the module doc).
pub struct Mpc {
    stage: GridStage,
    mpc: MpcSettings,
    zones: HashMap<(VehicleId, VehicleId), (Arc<RoutePolyline>, Arc<RoutePolyline>, Option<ConflictZone>)>,
    cycle: u64,
}

impl Mpc {
    /// The baseline for a crossroad.
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry, mpc: MpcSettings) -> Result<Mpc, PlannerError> {
        mpc.validate()?;
        Ok(Mpc { stage: GridStage::new(settings, geometry)?, mpc, zones: HashMap::new(), cycle: 0 })
    }

    fn zone(&mut self, a: &VehicleState, b: &VehicleState) -> Option<ConflictZone> {
        let key = (a.id.clone(), b.id.clone());
        if let Some((ra, rb, z)) = self.zones.get(&key) {
            if Arc::ptr_eq(ra, &a.route) && Arc::ptr_eq(rb, &b.route) {
                return *z;
            }
        }
        let d_safe = Meters(contact_distance(&a.limits, &b.limits) * self.mpc.safety_factor);
        let z = conflict_zone(&a.route, &b.route, d_safe, self.stage.settings().cell_size_m / 8.0);
        self.zones.insert(key, (a.route.clone(), b.route.clone(), z));
        z
    }

    /// The stop bounds of vehicle `i` (module doc), one per QP step.
    fn stops_for(&mut self, snapshot: &Snapshot, i: usize) -> Vec<Option<f64>> {
        let h = self.mpc.horizon_steps;
        let me = &snapshot.vehicles[i];
        let mut stops: Vec<Option<f64>> = vec![None; h];
        let entry_i = box_entry(&me.route, self.stage.geometry().half_box().0);
        for (j, other) in snapshot.vehicles.iter().enumerate() {
            if j == i || other.approach == me.approach {
                continue;
            }
            let Some(z) = self.zone(me, other) else { continue };
            let (in_i, out_i) = (z.a.0 .0, z.a.1 .0);
            let (in_j, out_j) = (z.b.0 .0, z.b.1 .0);
            let (si, sj) = (me.along.0, other.along.0);
            // Either one is past its zone: no conflict left.
            if si > out_i || sj > out_j {
                continue;
            }
            // Committed once half a length past the zone's entry (creeping up to it within the
            // QP's tolerance does not count as having entered).
            let (commit_i, commit_j) = (si > in_i + 0.5 * me.limits.length_m.0, sj > in_j + 0.5 * other.limits.length_m.0);
            let entry_j = box_entry(&other.route, self.stage.geometry().half_box().0);
            let ki = PriorityKey::new(&me.id, me.along, me.limits.length_m, Meters(entry_i));
            let kj = PriorityKey::new(&other.id, other.along, other.limits.length_m, Meters(entry_j));
            let j_first = match (commit_i, commit_j) {
                (true, false) => false,
                (false, true) => true,
                _ => has_priority(&kj, &ki),
            };
            // The one second stays before its zone until the first is seen past its own (no
            // prediction: a foe that slows down is waited for). One that is in the zone already
            // cannot stop before it and goes on.
            if j_first && !commit_i {
                for s in stops.iter_mut() {
                    *s = Some(s.map_or(in_i, |x: f64| x.min(in_i)));
                }
            }
        }
        stops
    }
}

/// The largest centre distance at which two bodies can touch: half the sum of their diagonals, m.
pub fn contact_distance(a: &crate::core::settings::VehicleLimits, b: &crate::core::settings::VehicleLimits) -> f64 {
    0.5 * (a.length_m.0.hypot(a.width_m.0) + b.length_m.0.hypot(b.width_m.0))
}

/// Where a route first enters the junction box (`|x|, |y| < half`), along-route metres (its end if
/// it never does).
fn box_entry(route: &RoutePolyline, half: f64) -> f64 {
    let n = ((route.length().0 / (0.05 * half.max(1e-3))).ceil() as usize).clamp(1, 100_000);
    (0..=n)
        .map(|k| route.length().0 * k as f64 / n as f64)
        .find(|&s| {
            let p = route.point_at(Meters(s));
            p.x.0.abs() < half && p.y.0.abs() < half
        })
        .unwrap_or(route.length().0)
}

impl Method for Mpc {
    fn name(&self) -> &'static str { "mpc" }
    fn settings(&self) -> &PlannerSettings { self.stage.settings() }

    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError> {
        let t_start = clock.now();
        let (mut out, planned) = self.stage.prepare(snapshot)?;
        let t_lib = clock.now();
        let present: std::collections::HashSet<&VehicleId> = snapshot.vehicles.iter().map(|v| &v.id).collect();
        self.zones.retain(|(a, b), _| present.contains(a) && present.contains(b));
        let dt = self.stage.settings().planning_period_s;
        let step = self.stage.settings().step_s;
        let n_grid = self.stage.settings().horizon_steps as usize;
        let mut speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
        let mut fallbacks = 0;
        let mut holds = 0;
        for pv in &planned {
            let v = &snapshot.vehicles[pv.index];
            let stops = self.stops_for(snapshot, pv.index);
            let lim = &v.limits;
            let mut sp = plan_speed(v.along.0, v.speed.0, v.accel.0, lim.max_speed_mps.0, lim.max_accel_mps2.0, lim.max_decel_mps2.0, dt.0, &stops, &self.mpc);
            if sp.failed || sp.max_slack > 1e-3 {
                fallbacks += 1;
                // A stop bound it cannot keep: brake as hard as it can (stop as short of the zone
                // as possible), never drive on into the conflict.
                if !sp.failed {
                    sp = brake_plan(v.along.0, v.speed.0, lim.max_decel_mps2.0, dt.0, stops.len());
                }
            }
            if sp.positions.last().is_some_and(|&s| s - v.along.0 < 1e-3) {
                holds += 1;
            }
            // Grid trajectory: positions at the grid steps projected on the path.
            let at = |t: f64| -> f64 {
                let u = t / dt.0;
                let k = u.floor() as usize;
                let pos = |k: usize| if k == 0 { v.along.0 } else { sp.positions[(k - 1).min(sp.positions.len() - 1)] };
                let f = u - k as f64;
                pos(k) * (1.0 - f) + pos(k + 1) * f
            };
            let vp = &mut out[pv.index];
            let last = pv.path.len() - 1;
            vp.path_indices = (0..n_grid)
                .map(|t| match pv.path.project(Meters(at(t as f64 * step.0))) {
                    Projection::At(l) => l.max(pv.l) as u32,
                    Projection::Before => pv.l as u32,
                    Projection::After => last as u32,
                })
                .collect();
            vp.trajectory = vp.path_indices.iter().map(|&ix| pv.path.cells()[ix as usize]).collect();
            speeds[pv.index] = Some(SpeedSchedule { dt, speeds: sp.speeds.iter().map(|&x| MetersPerSecond(x)).collect() });
        }
        let safety = SafetyReport { enabled: false, holds, ..SafetyReport::default() };
        let t_decide = clock.now();
        let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
        self.cycle += 1;
        Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics { executed_conflicts: 0, holds, fallbacks } })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{snapshot, vehicle, FakeClock};
    use super::*;
    use crate::core::settings::Turn;

    fn mpc() -> Mpc { Mpc::new(PlannerSettings::default(), CrossroadGeometry::default(), MpcSettings::default()).unwrap() }

    #[test]
    fn free_road_accelerates_to_max_speed() {
        let sp = plan_speed(0.0, 0.5, 0.0, 1.0, 1.0, 2.0, 0.2, &[None; 15], &MpcSettings::default());
        assert!(!sp.failed);
        assert!(sp.speeds.windows(2).all(|w| w[1] >= w[0] - 1e-4), "{:?}", sp.speeds);
        assert!(sp.speeds[14] > 0.95, "{:?}", sp.speeds);
        assert!(sp.speeds[0] <= 0.5 + 1.0 * 0.2 + 1e-6);
    }

    #[test]
    fn stop_line_is_respected_within_the_braking_limit() {
        // 0.5 m ahead at 1 m/s with 2 m/s² braking (stopping distance 0.25 m): stop before it.
        let stops = vec![Some(0.5); 15];
        let sp = plan_speed(0.0, 1.0, 0.0, 1.0, 1.0, 2.0, 0.2, &stops, &MpcSettings::default());
        assert!(!sp.failed);
        assert!(sp.max_slack < 1e-4, "slack {}", sp.max_slack);
        assert!(sp.positions.iter().all(|&s| s <= 0.5 + 1e-4), "{:?}", sp.positions);
        assert!(sp.speeds[14] < 0.05, "{:?} {:?}", sp.positions, sp.speeds);
        // Too close to stop (0.1 m at 1 m/s): the slack absorbs the overshoot, reported.
        let sp = plan_speed(0.0, 1.0, 0.0, 1.0, 1.0, 2.0, 0.2, &vec![Some(0.1); 15], &MpcSettings::default());
        assert!(sp.max_slack > 0.05);
    }

    #[test]
    fn crossing_routes_have_zones_parallel_ones_do_not() {
        let g = CrossroadGeometry::default();
        let w = crate::core::geometry::crossroad_route(&g, Approach::West, Turn::Straight, 0).unwrap();
        let s = crate::core::geometry::crossroad_route(&g, Approach::South, Turn::Straight, 0).unwrap();
        let e = crate::core::geometry::crossroad_route(&g, Approach::East, Turn::Straight, 0).unwrap();
        let z = conflict_zone(&w, &s, Meters(0.6), Meters(0.02)).unwrap();
        // West route: y = -0.15, crossing x = +0.15 at along 3.3 + 0.15 = 3.45.
        assert!(z.a.0 .0 < 3.45 && z.a.1 .0 > 3.45, "{z:?}");
        assert!((z.a.1 .0 - z.a.0 .0 - 2.0 * (0.6f64.powi(2) - 0.0f64).sqrt()).abs() < 0.05);
        // Opposite straight lanes are 0.3 m apart: no zone at a 0.25 m safety distance.
        assert!(conflict_zone(&w, &e, Meters(0.25), Meters(0.02)).is_none());
    }

    #[test]
    fn convention_is_antisymmetric_and_acyclic() {
        let ids: Vec<VehicleId> = ["e", "n", "s", "w"].iter().map(|s| VehicleId::new(s)).collect();
        for (i, a) in ids.iter().enumerate() {
            for (j, b) in ids.iter().enumerate() {
                if i != j {
                    let (x, y) = (Approach::ALL[i], Approach::ALL[j]);
                    assert_ne!(convention_yields(x, a, y, b), convention_yields(y, b, x, a));
                }
            }
        }
        // Somebody never yields: no cycle of four.
        assert!(ids.iter().any(|a| ids.iter().all(|b| !convention_yields(Approach::North, a, Approach::East, b))));
    }

    #[test]
    fn near_vehicle_goes_far_one_gets_stop_bounds() {
        // w at the edge of its zone at full speed; s 2.2 m before the box: w clears first.
        let mut m = mpc();
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.15, 1.0), vehicle("s", Approach::South, Turn::Straight, 2.2, 1.0)]);
        assert!(m.stops_for(&s, 0).iter().all(|x| x.is_none()), "{:?}", m.stops_for(&s, 0));
        let st = m.stops_for(&s, 1);
        assert!(st[0].is_some() && st[5].is_some(), "{st:?}");
    }

    #[test]
    fn vehicle_stops_for_a_foe_inside_the_junction() {
        // w is in the box at 1 m/s; s, 0.9 m before the box, must wait before its zone until w
        // has left it (+ margin), then go.
        let mut m = mpc();
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, -0.1, 1.0), vehicle("s", Approach::South, Turn::Straight, 0.9, 1.0)]);
        let mp = m.step(&s, &FakeClock).unwrap();
        let ss = mp.speeds[1].as_ref().unwrap();
        assert!(ss.speeds.iter().any(|v| v.0 < 0.5), "s should slow down: {ss:?}");
        let sw = mp.speeds[0].as_ref().unwrap();
        assert!(sw.speeds.iter().all(|v| v.0 > 0.99), "w keeps going: {sw:?}");
        let stops = m.stops_for(&s, 1);
        let in_s = stops[0].unwrap();
        let mut pos = 2.1;
        for (k, v) in ss.speeds.iter().enumerate() {
            pos += v.0 * 0.2;
            if stops[k].is_some() {
                assert!(pos <= in_s + 1e-3, "step {k}: {pos} > {in_s}");
            }
        }
        assert_eq!(mp.diagnostics.fallbacks, 0);
    }

    #[test]
    fn opposite_lanes_are_no_conflict_at_the_default_safety_distance() {
        // Regression: with d_safe = 2 lengths (0.6 m) the opposite straight lanes, 0.3 m apart, were
        // one long "conflict zone": vehicles on them waited for each other.
        let g = CrossroadGeometry::default();
        let w = crate::core::geometry::crossroad_route(&g, Approach::West, Turn::Straight, 0).unwrap();
        let e = crate::core::geometry::crossroad_route(&g, Approach::East, Turn::Straight, 0).unwrap();
        assert!(conflict_zone(&w, &e, Meters(0.6), Meters(0.02)).is_none());
        // A left turn against the oncoming straight still is one.
        let el = crate::core::geometry::crossroad_route(&g, Approach::East, Turn::Left, 0).unwrap();
        assert!(conflict_zone(&w, &el, Meters(0.6), Meters(0.02)).is_some());
    }

    #[test]
    fn zones_reach_the_contact_distance_with_a_margin_not_two_lengths() {
        // Regression: d_safe was 2 × the length (10 m for road cars): a west-east car waited 7.5 m
        // before the box and held every crossing foe for 4-5 s (flow-1200: mean delay 82 s).
        let g = CrossroadGeometry { lane_width_m: Meters(5.0), lanes_per_direction: 1, arm_length_m: Meters(100.0), control_zone_m: Meters(60.0) };
        let settings = PlannerSettings { cell_size_m: Meters(5.0), ..PlannerSettings::default() };
        let mut m = Mpc::new(settings, g.clone(), MpcSettings::default()).unwrap();
        let car = crate::core::settings::VehicleLimits { length_m: Meters(5.0), width_m: Meters(1.8), ..Default::default() };
        let at = |a, off| VehicleState { limits: car, ..VehicleState::on_crossroad_route(VehicleId::new(&format!("{a:?}")), &g, a, Turn::Straight, 0, Meters(off), crate::core::units::MetersPerSecond(10.0), Default::default(), car).unwrap() };
        let (w, s) = (at(Approach::West, 30.0), at(Approach::South, 30.0));
        let z = m.zone(&w, &s).unwrap();
        let contact = contact_distance(&car, &car);
        assert!((contact - 0.5 * 2.0 * 5.0f64.hypot(1.8)).abs() < 1e-9);
        // Straight across: the zone is the stretch of the west route within d_safe of the south
        // route's line, symmetric about the crossing.
        let reach = 0.5 * (z.a.1 .0 - z.a.0 .0);
        assert!(reach >= contact - 0.7 && reach <= 1.1 * contact + 0.7, "zone reaches {reach} m either side of the crossing (contact {contact}): {z:?}");
    }

    #[test]
    fn of_two_vehicles_exactly_one_yields_whatever_their_speeds() {
        // Regression: each predicted the other and both went (collisions in paper four-vehicle-2/3).
        for (ow, os, vw, vs) in [(0.3, 0.3, 1.0, 1.0), (0.3, 0.6, 0.2, 1.0), (0.9, 0.3, 1.0, 0.0), (0.15, 0.15, 0.0, 0.0)] {
            let mut m = mpc();
            let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, ow, vw), vehicle("s", Approach::South, Turn::Straight, os, vs)]);
            let (a, b) = (m.stops_for(&s, 0).iter().any(|x| x.is_some()), m.stops_for(&s, 1).iter().any(|x| x.is_some()));
            assert!(a != b, "offsets {ow} {os}: w yields {a}, s yields {b}");
        }
    }

    #[test]
    fn a_stop_bound_it_cannot_keep_brakes() {
        // 0.05 m before the zone at full speed: the QP needs slack; the plan is full braking.
        let mut m = mpc();
        let s = snapshot(0.0, vec![vehicle("s", Approach::South, Turn::Straight, -0.1, 1.0), vehicle("w", Approach::West, Turn::Straight, 0.05, 1.0)]);
        let mp = m.step(&s, &FakeClock).unwrap();
        let sw = mp.speeds[1].as_ref().unwrap();
        assert!(sw.speeds.windows(2).all(|w| w[1].0 <= w[0].0 + 1e-9), "not braking: {sw:?}");
        assert!(sw.speeds.last().unwrap().0 < 1e-9);
    }
}
