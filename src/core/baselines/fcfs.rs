//! First-come-first-served reservation (Dresner & Stone's AIM) of the planner's space-time grid,
//! with the body occupancy model of the CE manager (`planner.motion = "body"`).
//!
//! # What is reserved: the body, over time
//! A vehicle requests a *motion*, not grid points: each trajectory of its Alg. 1 library is turned
//! into the motion it will drive along its route exactly as the planner's body model does
//! ([`GridStage::body_motion`]: `core::motion`, jerk-limited, from the vehicle's real state), and
//! the motion into the cells its body covers ([`BodyRaster`] / [`Footprints`] of
//! `core::occupancy`): one [`Window`] per grid step `[t0 + k·step_s, t0 + (k+1)·step_s]` (absolute
//! simulation time) with the cells the body sweeps over it. A motion that comes to rest keeps its
//! last window open (`to = ∞`: it stays there until it is granted another motion); one that leaves
//! the control zone (reaches the last cell of its grid path, going on at speed) gets extension
//! windows at that speed up to the end of its grid path. The windows of a vehicle's grant are its
//! reservation; the plan carries the motion (`VehiclePlan::motion`) and those cells per grid step
//! from the plan time (`VehiclePlan::footprint`), so the controller drives exactly that motion and
//! checks every SUMO step that the body stays inside its reserved cells (`occupancy_violations`),
//! as for CE.
//!
//! # Conflicts
//! Two windows of different vehicles whose time intervals overlap (positive length) conflict when
//! they share a cell — the body at any moment is inside the cells of every window containing that
//! moment, so disjoint cells mean disjoint bodies. Vehicles of one approach share their approach
//! lane: there, SUMO's car following would hold a follower back from a leader closer than its
//! safe gap (and the follower would lag its reservation), so the cells of the shared lane are not
//! compared; instead a [`follows_safely`] check of the two motions keeps the follower at least
//! `(len_L + len_F)/2 + FOLLOW_GAP_FRACTION·len_F + FOLLOW_HEADWAY_S·v_F + (v_F² − v_L²)⁺/(2 b_F)`
//! behind (more than SUMO's `minGap` = length/5 and `tau` = 0.5 s, `sumo::inputs`), for the same
//! route everywhere, for routes that part in the box while the leader's rear is before its box
//! entry; their box and exit cells are compared as above.
//!
//! # Allocation (once per grid step, or when a vehicle without a grant appears)
//! The table is always conflict-free: a vehicle served releases its own reservation and is granted
//! the first free option, else it keeps its previous grant followed on (which every other grant was
//! checked against). Order: vehicles past the box, those in the box (centre in a box cell or front
//! past the entry; the right-of-way order of `core::priority`), those holding a reservation through
//! the box (by grant time), then the others in arrival order (the first cycle at which each was
//! in the grid); ties by arrival, then id. Options, fastest first ([`Prepared::fastest_first`]):
//! - before the box: a motion that *crosses* the box (its rear past the box when it comes to rest,
//!   or at the end of the horizon when leaving) gives (or keeps) a reservation through the box; if
//!   none is free, its previous grant when that crosses; else a motion that comes to rest *before*
//!   the box (its front out of the box: it waits, and loses its reservation); motions that would come
//!   to rest in the box are never granted to a vehicle before it;
//! - in the box: a free motion that leaves the box, else its previous grant, else any free motion;
//! - past the box: the first free motion, else its previous grant;
//! - a vehicle without a free option and without a previous grant holds (its hold motion); if even
//!   that conflicts it is granted anyway and counted (`executed_conflicts`, `VehiclePlan::conflicted`).
//!
//! A vehicle with a reservation through the box is never displaced (its previous grant is always
//! free), one without never enters the box; vehicles in the box are served first. Deterministic.

use super::{assemble, one_hot, BoxSpan, GridStage, MethodDiagnostics, MethodPlan, Method, Prepared, SpeedSchedule};
use crate::core::geometry::RoutePolyline;
use crate::core::grid::GridPath;
use crate::core::ids::{Cell, VehicleId};
use crate::core::motion::{AlongMotion, Reference, Tail};
use crate::core::occupancy::{BodyRaster, Footprints, END_TOLERANCE_CELLS};
use crate::core::planner::{PlannerError, Snapshot, StageClock, VehicleState};
use crate::core::priority::{right_of_way, PriorityKey};
use crate::core::sample::{SafetyReport, SampleKind};
use crate::core::settings::{Approach, CrossroadGeometry, PlannerSettings};
use crate::core::units::{Meters, Seconds};
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

/// Extra gap a follower keeps behind its leader on a shared lane, as a fraction of its length
/// (SUMO's `minGap` is a fifth of the length, `sumo::inputs`).
pub const FOLLOW_GAP_FRACTION: f64 = 0.5;
/// Time headway a follower keeps behind its leader on a shared lane, in seconds (SUMO's car
/// following `tau` is 0.5 s, `sumo::inputs`).
pub const FOLLOW_HEADWAY_S: f64 = 0.6;
/// Lateral acceleration behind the speed cap on turns, m/s² (SUMO's netconvert limits the speed of
/// a turn's internal lane to about `sqrt(a · radius)` with `junctions.limit-turn-speed` = 5.5 m/s²;
/// SUMO holds a vehicle to it whatever speed it is commanded, so a motion faster than that through a
/// turn would lag its reservation).
pub const TURN_LATERAL_ACCEL_MPS2: f64 = 5.5;

/// The speed cap at along-route distance `s` of `route` from its curvature over `±w` (module doc;
/// `v_max` where the route is straight).
pub fn turn_cap(route: &RoutePolyline, s: f64, w: f64, v_max: f64) -> f64 {
    let a = route.heading_at(Meters((s - w).max(0.0))).0;
    let b = route.heading_at(Meters((s + w).min(route.length().0))).0;
    let mut d = (b - a).abs() % std::f64::consts::TAU;
    if d > std::f64::consts::PI {
        d = std::f64::consts::TAU - d;
    }
    let kappa = d / (2.0 * w).max(1e-9);
    if kappa < 1e-6 {
        return v_max;
    }
    (TURN_LATERAL_ACCEL_MPS2 / kappa).sqrt().min(v_max)
}

/// `m` slowed down where the route's [`turn_cap`] is below its speed (braking towards a cap with
/// half the deceleration, as the tracker plans its stops): the vehicle is never ahead of `m`, and a
/// motion that ended at rest still comes to rest where `m` did. `m` itself when no cap binds.
pub fn capped(m: &AlongMotion, route: &RoutePolyline, leaving: bool, cell: f64, v_max: f64, a_max: f64, d_max: f64) -> AlongMotion {
    let (s0, s_end) = (m.s[0], *m.s.last().unwrap_or(&m.s[0]));
    let ds = cell / 8.0;
    let w = 0.5 * cell;
    let hi = s_end + v_max * v_max / d_max + cell;
    let k = (((hi - s0) / ds).ceil().max(1.0) as usize).min(200_000);
    let mut env: Vec<f64> = (0..=k).map(|i| turn_cap(route, s0 + i as f64 * ds, w, v_max)).collect();
    if env.iter().all(|&c| c >= v_max - 1e-9) {
        return m.clone();
    }
    let d_b = 0.5 * d_max;
    for i in (0..k).rev() {
        env[i] = env[i].min((env[i + 1] * env[i + 1] + 2.0 * d_b * ds).sqrt());
    }
    let env_at = |s: f64| env[(((s - s0) / ds).floor().max(0.0) as usize).min(k)].min(env[(((s - s0) / ds).ceil().max(0.0) as usize).min(k)]);
    let h = m.h;
    let mut out = AlongMotion { h, per_step: m.per_step, checked_steps: m.checked_steps, s: vec![s0], v: vec![m.v[0].min(env_at(s0))], a: vec![m.a[0]] };
    let (mut s, mut v) = (s0, out.v[0]);
    let mut i = 0usize;
    loop {
        i += 1;
        let beyond = i >= m.s.len();
        if beyond && (leaving || v <= 1e-9 || s >= s_end - 1e-9 || i > m.s.len() + 200_000) {
            break;
        }
        let want = if beyond { (2.0 * d_b * (s_end - s).max(0.0)).sqrt().min(v_max) } else { m.v[i] };
        let v1 = want.min(env_at(s)).min(v + a_max * h).max((v - d_max * h).max(0.0));
        let mut s1 = s + 0.5 * (v + v1) * h;
        if !beyond {
            s1 = s1.min(m.s[i]);
        }
        s1 = s1.min(if leaving { f64::INFINITY } else { s_end }).max(s);
        out.a.push((v1 - v) / h);
        out.s.push(s1);
        out.v.push(v1);
        s = s1;
        v = v1;
    }
    if !leaving {
        if let Some(last) = out.v.last_mut() {
            *last = 0.0;
        }
    }
    out
}

/// Largest deceleration of a granted motion, as a fraction of the vehicle's maximal deceleration.
pub const GENTLE_DECEL_FRACTION: f64 = 0.8;

/// Most extension windows of a leaving motion.
const MAX_EXTENSION_WINDOWS: usize = 400;

/// One reserved window: the cells (sorted, unique) a vehicle's body may cover during `[from, to]`
/// (simulation seconds; `to = ∞` for a motion at rest at its end).
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// Start, s.
    pub from: f64,
    /// End, s.
    pub to: f64,
    /// Cells.
    pub cells: Vec<Cell>,
}

/// Whether two time intervals overlap with positive length.
fn overlap(a: &Window, b: &Window) -> bool { a.from.max(b.from) < a.to.min(b.to) - 1e-9 }

/// A cell shared by two sorted lists for which `count(cell)` holds.
fn shared_cell(a: &[Cell], b: &[Cell], count: &dyn Fn(Cell) -> bool) -> Option<Cell> {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                if count(a[i]) {
                    return Some(a[i]);
                }
                i += 1;
                j += 1;
            }
        }
    }
    None
}

/// The reservation windows of `motion` planned at `t0` (module doc): one per checked grid step,
/// the last one open when the motion ends at rest, extension windows at its final speed up to
/// `path_end` when it ends moving.
pub fn windows_of(motion: &AlongMotion, leaving: bool, raster: &BodyRaster, foot: &mut Footprints, t0: f64, step: f64, path_end: f64) -> Vec<Window> {
    let k_max = motion.checked_steps.max(1);
    let v_end = motion.v.last().copied().unwrap_or(0.0);
    let s_end = motion.s.last().copied().unwrap_or(0.0);
    let moving = leaving && v_end > 1e-6;
    let mut out = Vec::with_capacity(k_max + 4);
    // Footprints rows t = 1..=k_max: the body swept over grid step t-1 (the last one to rest).
    foot.clear(k_max + 1);
    foot.push_motion(motion, raster);
    for k in 0..k_max {
        // The last checked step runs to the end of the samples (at rest: for good).
        let to = match (k + 1 == k_max, moving) {
            (true, false) => f64::INFINITY,
            (true, true) => t0 + motion.duration().max(k_max as f64 * step),
            _ => t0 + (k + 1) as f64 * step,
        };
        out.push(Window { from: t0 + k as f64 * step, to, cells: foot.get(0, k + 1).to_vec() });
    }
    if moving {
        let t_end = t0 + motion.duration();
        let mut k = 0;
        while k < MAX_EXTENSION_WINDOWS {
            let lo = s_end + v_end * step * k as f64;
            if lo > path_end {
                break;
            }
            let mut cells = Vec::new();
            raster.cells_between(lo, lo + v_end * step, &mut cells);
            out.push(Window { from: t_end + k as f64 * step, to: t_end + (k + 1) as f64 * step, cells });
            k += 1;
        }
    }
    out
}

/// Position and speed of `m` (planned at `t0`) at simulation time `t`
/// ([`AlongMotion::run_on`]).
fn motion_at(m: &AlongMotion, leaving: bool, t0: f64, t: f64) -> (f64, f64) { m.run_on(t - t0, leaving) }

/// A vehicle's motion as the follower check reads it.
#[derive(Debug, Clone, Copy)]
pub struct Mover<'a> {
    /// Its motion.
    pub motion: &'a AlongMotion,
    /// Its plan time, s.
    pub t0: f64,
    /// Its length, m.
    pub length: f64,
    /// Its maximal deceleration, m/s².
    pub decel: f64,
    /// Where its route enters the box (`∞` when the routes are the same: shared to the end), m.
    pub part_at: f64,
    /// Whether it leaves the control zone at the end of its motion (goes on at its final speed).
    pub leaving: bool,
}

/// Whether two vehicles of one approach keep the following distance of the module doc between
/// `now` and `until` while the leader's rear is before its `part_at` (the one ahead now leads). A
/// deficit the two have now is tolerated, not made worse.
pub fn follows_safely(a: &Mover<'_>, b: &Mover<'_>, now: f64, until: f64, h: f64) -> bool {
    let (sa, _) = motion_at(a.motion, a.leaving, a.t0, now);
    let (sb, _) = motion_at(b.motion, b.leaving, b.t0, now);
    let (lead, foll) = if sa >= sb { (a, b) } else { (b, a) };
    let need = |t: f64| {
        let (sl, vl) = motion_at(lead.motion, lead.leaving, lead.t0, t);
        let (sf, vf) = motion_at(foll.motion, foll.leaving, foll.t0, t);
        let req = 0.5 * (lead.length + foll.length) + FOLLOW_GAP_FRACTION * foll.length + FOLLOW_HEADWAY_S * vf + (vf * vf - vl * vl).max(0.0) / (2.0 * foll.decel.max(1e-6));
        (sl - 0.5 * lead.length < lead.part_at).then_some(req - (sl - sf))
    };
    let slack = need(now).unwrap_or(0.0).max(0.0);
    let n = (((until - now) / h).ceil().max(0.0) as usize).min(100_000);
    (0..=n).all(|i| need(now + i as f64 * h).is_none_or(|d| d <= slack + 1e-9))
}

/// A vehicle's grant as it drives it until the next allocation.
#[derive(Debug, Clone)]
struct Grant {
    /// Allocation time, s.
    t0: f64,
    /// The motion from `t0`.
    motion: AlongMotion,
    /// Its reservation.
    windows: Vec<Window>,
    /// Grid trajectory at `t0` (absolute path indices).
    indices: Vec<u32>,
    path: Arc<GridPath>,
    route: Arc<RoutePolyline>,
    approach: Approach,
    length: f64,
    decel: f64,
    span: Option<BoxSpan>,
    /// Library index at `t0` (`None`: previous grant or hold).
    trajectory: Option<usize>,
    kind: SampleKind,
    /// Granted although it conflicts with another reservation.
    conflicted: bool,
    /// Its grid trajectory reaches the last cell of its grid path: it leaves at its final speed.
    leaving: bool,
}

impl Grant {
    /// The cells reserved per grid step from `now` (`n` rows: row 0 = now, row `k` =
    /// `[now + (k-1)·step, now + k·step]`), as the plan's footprint.
    fn rows(&self, now: f64, step: f64, n: usize) -> Vec<Vec<Cell>> {
        (0..n)
            .map(|k| {
                let (a, b) = if k == 0 { (now, now) } else { (now + (k - 1) as f64 * step, now + k as f64 * step) };
                let mut cells: Vec<Cell> = Vec::new();
                for w in &self.windows {
                    let hit = if k == 0 { w.from <= now + 1e-9 && w.to >= now - 1e-9 } else { w.from.max(a) < w.to.min(b) - 1e-9 };
                    if hit {
                        cells.extend_from_slice(&w.cells);
                    }
                }
                cells.sort_unstable();
                cells.dedup();
                cells
            })
            .collect()
    }

    /// This grant followed on from `now`: windows ending before `now` dropped, the motion from
    /// `now` (not re-based: the reservation is that motion's).
    fn followed_on(&self, now: f64, step: f64, steps: usize) -> Grant {
        let shift = (now - self.t0).max(0.0);
        let (s_at, _, _) = self.motion.at(shift);
        let mut g = self.clone();
        g.motion = self.motion.shifted(shift, s_at, steps);
        if !self.leaving {
            // Held at its end, as the controller holds a motion that does not leave.
            let s_end = self.motion.s.last().copied().unwrap_or(s_at);
            for i in 0..g.motion.s.len() {
                if g.motion.s[i] >= s_end {
                    g.motion.s[i] = s_end;
                    g.motion.v[i] = 0.0;
                    g.motion.a[i] = 0.0;
                }
            }
        }
        g.t0 = now;
        g.windows.retain(|w| w.to > now + 1e-9);
        let k = ((shift / step).round() as usize).min(self.indices.len());
        let last = *self.indices.last().unwrap_or(&0);
        g.indices = self.indices[k..].iter().copied().chain(std::iter::repeat(last)).take(self.indices.len()).collect();
        g.trajectory = None;
        g
    }

    fn mover(&self) -> Mover<'_> {
        Mover { motion: &self.motion, t0: self.t0, length: self.length, decel: self.decel, part_at: f64::INFINITY, leaving: self.leaving }
    }
}

/// What an option does with respect to the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Class {
    /// Its rear is past the box at its end.
    Crosses,
    /// Its front stays out of the box.
    Waits,
    /// It ends (at rest) inside the box.
    Inside,
}

/// Where a vehicle stands with respect to the junction box (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Phase {
    /// Its centre is past the box (or its path has no box cell): it drives on.
    Past,
    /// Its centre is in a box cell or its front is past the box entry: it must leave the box.
    InBox,
    /// It holds a reservation through the box.
    Reserved,
    /// It waits for one.
    Waiting,
}

/// The FCFS reservation manager (see the module doc).
pub struct Fcfs {
    stage: GridStage,
    arrivals: HashMap<VehicleId, Seconds>,
    /// Vehicles holding a reservation through the box, with the time it was granted.
    reserved: HashMap<VehicleId, Seconds>,
    /// Time of the last allocation and each vehicle's grant.
    grants: HashMap<VehicleId, Grant>,
    last_alloc: Option<Seconds>,
    cycle: u64,
    raster: BodyRaster,
    foot: Footprints,
}

impl Fcfs {
    /// A manager for a crossroad (validates the settings like `Planner::new`).
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry) -> Result<Fcfs, PlannerError> {
        Ok(Fcfs {
            stage: GridStage::new(settings, geometry)?,
            arrivals: HashMap::new(),
            reserved: HashMap::new(),
            grants: HashMap::new(),
            last_alloc: None,
            cycle: 0,
            raster: BodyRaster::default(),
            foot: Footprints::default(),
        })
    }

    /// Every vehicle's reservation (its windows), sorted by vehicle id.
    pub fn reservations(&self) -> Vec<(&VehicleId, &[Window])> {
        let mut v: Vec<(&VehicleId, &[Window])> = self.grants.iter().map(|(id, g)| (id, g.windows.as_slice())).collect();
        v.sort_by(|a, b| a.0.cmp(b.0));
        v
    }

    /// The arrival (control-zone entry) time recorded for a vehicle.
    pub fn arrival(&self, id: &VehicleId) -> Option<Seconds> { self.arrivals.get(id).copied() }

    /// When the vehicle's reservation through the box was granted (`None`: it has none, or it
    /// has cleared the box).
    pub fn reserved_since(&self, id: &VehicleId) -> Option<Seconds> { self.reserved.get(id).copied() }

}

/// Whether two vehicles' reservations conflict (module doc), from `now` on.
fn grants_conflict(a: &Grant, b: &Grant, now: f64) -> bool {
        let same_approach = a.approach == b.approach;
        let same_route = same_approach && (Arc::ptr_eq(&a.route, &b.route) || *a.route == *b.route);
        if same_approach {
            let h = a.motion.h;
            let until = (a.t0 + a.motion.duration()).max(b.t0 + b.motion.duration()).max(now);
            let part = |g: &Grant| if same_route { f64::INFINITY } else { g.span.map_or(f64::INFINITY, |s| s.s_in) };
            let (ma, mb) = (Mover { part_at: part(a), ..a.mover() }, Mover { part_at: part(b), ..b.mover() });
            if !follows_safely(&ma, &mb, now, until, h) {
                return true;
            }
            if same_route {
                return false;
            }
        }
        // The shared approach lane (cells before the box on a's path) is the follower check's.
        let lane: HashSet<Cell> = if same_approach {
            let first = a.span.map_or(a.path.len(), |s| s.first);
            a.path.cells()[..first].iter().copied().collect()
        } else {
            HashSet::new()
        };
        let count = |c: Cell| !lane.contains(&c);
        for wa in a.windows.iter().filter(|w| w.to > now + 1e-9) {
            for wb in b.windows.iter().filter(|w| w.to > now + 1e-9) {
                if overlap(wa, wb) && shared_cell(&wa.cells, &wb.cells, &count).is_some() {
                    return true;
                }
            }
        }
        false
    }

/// Counters of one allocation.
#[derive(Debug, Clone, Copy, Default)]
struct Counters {
    denied_first: u32,
    overrides: u32,
    holds: u32,
    conflicted: u32,
}

impl Fcfs {
    /// One allocation at `snapshot.time` (module doc): replaces `self.grants`.
    fn allocate(&mut self, snapshot: &Snapshot, planned: &[Prepared]) -> Counters {
        let settings = self.stage.settings().clone();
        let now = snapshot.time.0;
        let step = settings.step_s.0;
        let n = settings.horizon_steps as usize;
        let tol = END_TOLERANCE_CELLS * settings.cell_size_m.0;
        let spans: Vec<Option<BoxSpan>> = planned.iter().map(|pv| self.stage.box_of(&pv.path)).collect();
        let phases: Vec<Phase> = planned
            .iter()
            .zip(&spans)
            .map(|(pv, b)| {
                let v = &snapshot.vehicles[pv.index];
                match *b {
                    None => Phase::Past,
                    Some(b) if pv.l > b.last => Phase::Past,
                    Some(b) if pv.l >= b.first || v.along.0 + 0.5 * v.limits.length_m.0 > b.s_in + tol => Phase::InBox,
                    Some(_) if self.reserved.contains_key(&v.id) => Phase::Reserved,
                    Some(_) => Phase::Waiting,
                }
            })
            .collect();
        let keep: HashSet<&VehicleId> = planned.iter().zip(&phases).filter(|(_, ph)| **ph != Phase::Past).map(|(p, _)| &snapshot.vehicles[p.index].id).collect();
        self.reserved.retain(|id, _| keep.contains(id));
        // Serving order.
        let keys: Vec<PriorityKey<'_>> = planned
            .iter()
            .zip(&spans)
            .map(|(pv, b)| {
                let v = &snapshot.vehicles[pv.index];
                PriorityKey::new(&v.id, v.along, v.limits.length_m, Meters(b.map_or(0.0, |b| b.s_in)))
            })
            .collect();
        let mut order: Vec<usize> = (0..planned.len()).collect();
        order.sort_by(|&a, &b| {
            let (va, vb) = (&snapshot.vehicles[planned[a].index], &snapshot.vehicles[planned[b].index]);
            let ra = self.reserved.get(&va.id).map_or(f64::INFINITY, |t| t.0);
            let rb = self.reserved.get(&vb.id).map_or(f64::INFINITY, |t| t.0);
            let (ta, tb) = (self.arrivals[&va.id], self.arrivals[&vb.id]);
            let by_grant = || ra.total_cmp(&rb).then(ta.0.total_cmp(&tb.0)).then_with(|| va.id.cmp(&vb.id));
            match (phases[a], phases[b]) {
                (Phase::InBox, Phase::InBox) => right_of_way(&keys[a], &keys[b]),
                (pa, pb) => pa.cmp(&pb).then_with(by_grant),
            }
        });
        // The table: every planned vehicle's previous grant followed on, or (new vehicles) its
        // hold, so that vehicles served before it respect where it is.
        let prev = std::mem::take(&mut self.grants);
        let mut table: HashMap<VehicleId, Grant> = HashMap::with_capacity(planned.len());
        for (j, pv) in planned.iter().enumerate() {
            let v = &snapshot.vehicles[pv.index];
            let g = match prev.get(&v.id) {
                Some(g) => g.followed_on(now, step, n.saturating_sub(1)),
                None => {
                    let hold = vec![pv.l as u32; n];
                    let m = self.stage.body_motion(v, &pv.path, &hold);
                    self.grant_of(v, pv, spans[j], m, None, hold, SampleKind::Hold, now, false)
                }
            };
            table.insert(v.id.clone(), g);
        }
        // New vehicles behind a queue: their hold stops behind their leader, not at a cell middle.
        for (j, pv) in planned.iter().enumerate() {
            let v = &snapshot.vehicles[pv.index];
            if prev.contains_key(&v.id) {
                continue;
            }
            let Some(stop) = Self::behind_leader(v, &table, now) else { continue };
            if table[&v.id].motion.s.last().is_some_and(|&e| e > stop) {
                let (m, ix) = self.stop_at(v, pv, stop);
                let g = self.grant_of(v, pv, spans[j], m, None, ix, SampleKind::Hold, now, false);
                table.insert(v.id.clone(), g);
            }
        }
        let mut c = Counters::default();
        for j in order {
            let pv = &planned[j];
            let v = &snapshot.vehicles[pv.index];
            let fallback = table.remove(&v.id).expect("every planned vehicle has a grant");
            let half = 0.5 * v.limits.length_m.0;
            let class = |g: &Grant| match spans[j] {
                None => Class::Crosses,
                Some(b) => {
                    let s_end = g.motion.s.last().copied().unwrap_or(v.along.0);
                    if s_end - half + tol >= b.s_out {
                        Class::Crosses
                    } else if s_end + half - tol <= b.s_in {
                        Class::Waits
                    } else {
                        Class::Inside
                    }
                }
            };
            let free = |g: &Grant, table: &HashMap<VehicleId, Grant>| table.values().all(|o| !grants_conflict(g, o, now));
            // The library options, fastest first, as grants.
            // First the two kinematic extremes (AIM's request at full speed, and full speed up to
            // the wait point before the box), then the library fastest first.
            let fastest = pv.fastest_first();
            let mut motions: Vec<(AlongMotion, Vec<u32>, Option<usize>)> = self.extremes(v, pv, spans[j]);
            if let Some(stop) = Self::behind_leader(v, &table, now) {
                let (m, ix) = self.stop_at(v, pv, stop);
                motions.push((m, ix, None));
            }
            motions.extend(fastest.iter().map(|&k| (self.stage.body_motion(v, &pv.path, pv.lib.trajectory(k)), pv.lib.trajectory(k).to_vec(), Some(k))));
            let just: Vec<AlongMotion> = motions.iter().map(|m| m.0.clone()).collect();
            self.prepare_raster(v, pv, &just);
            let options: Vec<Grant> = motions.into_iter().map(|(m, ix, k)| self.grant_of(v, pv, spans[j], m, k, ix, SampleKind::Sampled, now, true)).collect();
            // SUMO follows a motion by position feedback: a plan braking at the vehicle's full
            // deceleration leaves no room for the smallest lead, so options brake with at most
            // GENTLE_DECEL_FRACTION of it.
            let d_ok = -GENTLE_DECEL_FRACTION * v.limits.max_decel_mps2.0;
            let gentle = |g: &Grant| g.motion.a.iter().all(|&a| a >= d_ok);
            let first_free = |want: &dyn Fn(Class) -> bool| options.iter().position(|g| want(class(g)) && gentle(g) && free(g, &table));
            let fb_free = free(&fallback, &table);
            let fb_class = class(&fallback);
            // None: the fallback.
            let pick: Option<usize> = match phases[j] {
                Phase::Past => first_free(&|_| true),
                Phase::InBox => first_free(&|c| c == Class::Crosses).or_else(|| if fb_free { None } else { first_free(&|_| true) }),
                Phase::Reserved | Phase::Waiting => first_free(&|c| c == Class::Crosses)
                    .or_else(|| if fb_free && fb_class == Class::Crosses { None } else { first_free(&|c| c == Class::Waits) }),
            };
            let mut g = match pick {
                Some(i) => {
                    if i > 0 {
                        c.denied_first += 1;
                        c.overrides += 1;
                    }
                    let mut g = options[i].clone();
                    g.kind = if i == 0 { SampleKind::Sampled } else { SampleKind::Override };
                    g
                }
                None => {
                    c.denied_first += 1;
                    c.holds += 1;
                    let mut g = fallback;
                    g.kind = SampleKind::Hold;
                    g.conflicted = !fb_free;
                    g
                }
            };
            if g.conflicted {
                c.conflicted += 1;
            } else {
                g.conflicted = false;
            }
            if phases[j] != Phase::Past {
                match class(&g) {
                    Class::Crosses => {
                        self.reserved.entry(v.id.clone()).or_insert(snapshot.time);
                    }
                    Class::Waits if phases[j] != Phase::InBox => {
                        self.reserved.remove(&v.id);
                    }
                    _ => {}
                }
            }
            table.insert(v.id.clone(), g);
        }
        self.grants = table;
        c
    }

    /// The kinematic extremes of `v`'s options (module doc): accelerate to `v_max` and drive out of
    /// the control zone; drive at up to `v_max` to the middle of the last cell before the box and
    /// stop there (only before the box). With their grid trajectories (indices at the grid times).
    fn extremes(&self, v: &VehicleState, pv: &Prepared, span: Option<BoxSpan>) -> Vec<(AlongMotion, Vec<u32>, Option<usize>)> {
        let settings = self.stage.settings();
        let (step, n) = (settings.step_s.0, settings.horizon_steps as usize);
        let l = &v.limits;
        let (vmax, s0) = (l.max_speed_mps.0, v.along.0);
        let path_end = pv.path.exact_range(pv.path.len() - 1).1 .0;
        let mut out = Vec::with_capacity(2);
        let t_out = (path_end - s0).max(0.0) / vmax + vmax / l.max_accel_mps2.0.max(1e-6);
        let k_out = ((t_out / step).ceil() as usize + 1).clamp(n.saturating_sub(1).max(1), 400);
        let r = Reference { anchors: vec![(0.0, s0)], tail: Tail::Continue(vmax) };
        let m = self.stage.motion_of_reference(v, &r, k_out);
        let ix = self.stage.indices_of_motion(&m, &pv.path, pv.l, k_out + 1);
        out.push((m, ix, None));
        if let Some(b) = span {
            if b.first > 0 && pv.l < b.first {
                let (a, z) = pv.path.exact_range(b.first - 1);
                let s_w = 0.5 * (a.0 + z.0);
                if s_w > s0 {
                    let r = Reference { anchors: vec![(0.0, s0), ((s_w - s0) / vmax, s_w)], tail: Tail::Hold };
                    let m = self.stage.motion_of_reference(v, &r, n.saturating_sub(1));
                    let ix = self.stage.indices_of_motion(&m, &pv.path, pv.l, n);
                    out.push((m, ix, None));
                }
            }
        }
        out
    }

    /// Where `v` must come to rest at the latest behind its leader on its approach lane (the
    /// nearest vehicle of its approach ahead in `table`, where that one comes to rest), with the
    /// following distance at a standstill of the module doc; `None` without a leader at rest.
    fn behind_leader(v: &VehicleState, table: &HashMap<VehicleId, Grant>, now: f64) -> Option<f64> {
        let lead = table
            .iter()
            .filter(|(id, g)| **id != v.id && g.approach == v.approach)
            .map(|(_, g)| (motion_at(&g.motion, g.leaving, g.t0, now).0, g))
            .filter(|(s, _)| *s > v.along.0)
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        let g = lead.1;
        if g.leaving {
            return None;
        }
        let rest = g.motion.s.last().copied()?;
        let len = v.limits.length_m.0;
        Some(rest - (0.5 * (g.length + len) + FOLLOW_GAP_FRACTION * len) - 0.02 * len)
    }

    /// The motion of `v` braking (half its deceleration, as the tracker plans stops) to rest at
    /// `stop`, with its grid trajectory.
    fn stop_at(&self, v: &VehicleState, pv: &Prepared, stop: f64) -> (AlongMotion, Vec<u32>) {
        let n = self.stage.settings().horizon_steps as usize;
        let s0 = v.along.0;
        let r = Reference { anchors: vec![(0.0, s0), (((stop - s0).max(0.0) / v.limits.max_speed_mps.0).max(1e-3), stop.max(s0))], tail: Tail::Hold };
        let m = self.stage.motion_of_reference(v, &r, n.saturating_sub(1));
        let ix = self.stage.indices_of_motion(&m, &pv.path, pv.l, n);
        (m, ix)
    }

    /// The body raster of `v` over the range its options reach (and its grid path's end).
    fn prepare_raster(&mut self, v: &VehicleState, pv: &Prepared, motions: &[AlongMotion]) {
        let path_end = pv.path.exact_range(pv.path.len() - 1).1 .0;
        let leaving = motions.iter().any(|m| m.v.last().is_some_and(|&x| x > 1e-6));
        let mut s_to = motions.iter().filter_map(|m| m.s.last().copied()).fold(v.along.0, f64::max);
        if leaving {
            s_to = s_to.max(path_end) + 2.0 * self.stage.settings().cell_size_m.0 + v.limits.max_speed_mps.0 * self.stage.settings().step_s.0;
        }
        self.raster.rebuild(&v.route, v.along.0, s_to, v.limits.length_m.0, v.limits.width_m.0, self.stage.frame());
    }

    /// A grant of `motion` for `v` planned at `now` (with `raster_ready`, the raster of `v` is
    /// prepared for it already).
    #[allow(clippy::too_many_arguments)]
    fn grant_of(&mut self, v: &VehicleState, pv: &Prepared, span: Option<BoxSpan>, motion: AlongMotion, trajectory: Option<usize>, indices: Vec<u32>, kind: SampleKind, now: f64, raster_ready: bool) -> Grant {
        if !raster_ready {
            self.prepare_raster(v, pv, std::slice::from_ref(&motion));
        }
        let path_end = pv.path.exact_range(pv.path.len() - 1).1 .0;
        let step = self.stage.settings().step_s.0;
        let leaving = indices.last().is_some_and(|&ix| ix as usize + 1 >= pv.path.len());
        let l = &v.limits;
        let motion = capped(&motion, &v.route, leaving, self.stage.settings().cell_size_m.0, l.max_speed_mps.0, l.max_accel_mps2.0, l.max_decel_mps2.0);
        let windows = windows_of(&motion, leaving, &self.raster, &mut self.foot, now, step, path_end);
        Grant {
            t0: now,
            motion,
            windows,
            indices,
            path: pv.path.clone(),
            route: v.route.clone(),
            approach: v.approach,
            length: v.limits.length_m.0,
            decel: v.limits.max_decel_mps2.0,
            span,
            trajectory,
            kind,
            conflicted: false,
            leaving,
        }
    }
}

impl Method for Fcfs {
    fn name(&self) -> &'static str { "fcfs" }
    fn settings(&self) -> &PlannerSettings { self.stage.settings() }

    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError> {
        let t_start = clock.now();
        let (mut out, planned) = self.stage.prepare(snapshot)?;
        // Only vehicles the controller drives by their plans hold reservations (a grant made
        // before the vehicle is in the control zone would not be driven: `keep_in_zone`).
        let planned = self.stage.keep_in_zone(snapshot, &mut out, planned);
        let t_lib = clock.now();
        let now = snapshot.time;
        let step = self.stage.settings().step_s.0;
        let n = self.stage.settings().horizon_steps as usize;
        for pv in &planned {
            self.arrivals.entry(snapshot.vehicles[pv.index].id.clone()).or_insert(now);
        }
        let present: HashSet<&VehicleId> = snapshot.vehicles.iter().map(|v| &v.id).collect();
        self.arrivals.retain(|id, _| present.contains(id));
        // Allocate at every grid step (or when a vehicle without a grant appears); in between
        // the vehicles drive their grants.
        let fresh = match self.last_alloc {
            Some(t) => now.0 - t.0 >= step - 1e-6 || planned.iter().any(|p| !self.grants.contains_key(&snapshot.vehicles[p.index].id)),
            None => true,
        };
        let c = if fresh {
            self.last_alloc = Some(now);
            self.allocate(snapshot, &planned)
        } else {
            Counters::default()
        };
        let t_decide = clock.now();
        for pv in &planned {
            let v = &snapshot.vehicles[pv.index];
            let Some(g) = self.grants.get(&v.id) else { continue };
            let vp = &mut out[pv.index];
            let at_now = (g.t0 - now.0).abs() < 1e-9;
            let driven = if at_now { g.clone() } else { g.followed_on(now.0, step, n.saturating_sub(1)) };
            let chosen = if at_now { g.trajectory } else { None };
            vp.chosen = chosen;
            vp.sample_kind = Some(g.kind);
            vp.p = one_hot(pv.lib.len(), chosen);
            vp.path_indices = driven.indices.clone();
            vp.trajectory = driven.indices.iter().map(|&ix| pv.path.cells()[ix as usize]).collect();
            vp.footprint = g.rows(now.0, step, n.max(driven.indices.len()));
            vp.motion = Some(driven.motion);
            vp.conflicted = g.conflicted;
        }
        let safety = SafetyReport {
            enabled: true,
            initial_conflicts: c.denied_first,
            redraw_rounds: 0,
            changed_vehicles: c.overrides + c.holds,
            overrides: c.overrides,
            holds: c.holds,
            final_conflicts: c.conflicted,
            unavoidable: 0,
        };
        let speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
        let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
        self.cycle += 1;
        Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics { executed_conflicts: c.conflicted, holds: c.holds, fallbacks: 0 } })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{snapshot, vehicle, FakeClock};
    use super::*;
    use crate::core::occupancy::BodyRaster;
    use crate::core::settings::Turn;

    fn fcfs() -> Fcfs { Fcfs::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap() }

    fn four() -> Snapshot {
        snapshot(
            0.0,
            vec![
                vehicle("n", Approach::North, Turn::Straight, 0.45, 0.5),
                vehicle("e", Approach::East, Turn::Left, 0.45, 0.5),
                vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5),
                vehicle("w", Approach::West, Turn::Left, 0.45, 0.5),
            ],
        )
    }

    #[test]
    fn grants_are_pairwise_conflict_free_and_carry_motion_and_reserved_cells() {
        let mut f = fcfs();
        let s = four();
        let mp = f.step(&s, &FakeClock).unwrap();
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
        let ids: Vec<&VehicleId> = f.grants.keys().collect();
        for a in &ids {
            for b in &ids {
                if a != b {
                    assert!(!grants_conflict(&f.grants[*a], &f.grants[*b], 0.0), "{a:?} {b:?}");
                }
            }
        }
        // Every plan carries the motion to drive and its reserved cells; the body along the motion
        // at each grid time is inside the reserved cells of that time.
        let frame = *f.stage.frame();
        for (vp, v) in mp.plan.vehicles.iter().zip(&s.vehicles) {
            let m = vp.motion.as_ref().expect("a motion");
            assert!(vp.footprint.len() >= 6 && mp.speeds.iter().all(|x| x.is_none()));
            let r = BodyRaster::build(&v.route, m.s[0], *m.s.last().unwrap() + 1.0, v.limits.length_m.0, v.limits.width_m.0, &frame);
            for k in 0..6 {
                let (sk, _, _) = m.at(0.6 * k as f64);
                let mut cells = Vec::new();
                r.cells_between(sk, sk, &mut cells);
                let row = &vp.footprint[k.max(1)];
                assert!(cells.iter().all(|c| row.contains(c) || vp.footprint[(k + 1).min(vp.footprint.len() - 1)].contains(c)), "{:?} t={k}: {cells:?} not in {row:?}", v.id);
            }
        }
    }

    #[test]
    fn a_reservation_is_kept_between_allocations_and_the_table_stays_conflict_free() {
        let mut f = fcfs();
        f.step(&four(), &FakeClock).unwrap();
        let first: HashMap<VehicleId, Vec<Window>> = f.grants.iter().map(|(k, g)| (k.clone(), g.windows.clone())).collect();
        // Nobody moved (SUMO may lag): the next allocation keeps the table conflict-free.
        let mut s = four();
        s.time = Seconds(0.6);
        let mp = f.step(&s, &FakeClock).unwrap();
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
        assert_eq!(f.grants.len(), first.len());
        let ids: Vec<&VehicleId> = f.grants.keys().collect();
        for a in &ids {
            for b in &ids {
                if a != b {
                    assert!(!grants_conflict(&f.grants[*a], &f.grants[*b], 0.6), "{a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn a_motion_at_rest_keeps_its_last_window_open_without_a_gap() {
        // Regression: a hold motion ending with a tiny speed was read as leaving and got windows
        // from the end of its samples on, with a gap after the last checked step (the body stood in
        // unreserved cells).
        let f = fcfs();
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.9, 0.5)]);
        let mut st = GridStage::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap();
        let (_, planned) = st.prepare(&s).unwrap();
        let pv = &planned[0];
        let v = &s.vehicles[0];
        let mut m = f.stage.body_motion(v, &pv.path, &[pv.l as u32; 6]);
        *m.v.last_mut().unwrap() = 1e-4;
        let r = BodyRaster::build(&v.route, m.s[0], *m.s.last().unwrap() + 1.0, v.limits.length_m.0, v.limits.width_m.0, f.stage.frame());
        let w = windows_of(&m, false, &r, &mut Footprints::default(), 2.0, 0.6, 10.0);
        assert_eq!(w.len(), 5);
        for k in 1..w.len() {
            assert!((w[k].from - w[k - 1].to).abs() < 1e-9, "gap: {:?}", w);
        }
        assert!(w.last().unwrap().to.is_infinite());
        assert!(w.iter().all(|x| !x.cells.is_empty()));
    }

    #[test]
    fn turning_motions_are_slowed_to_the_turn_speed() {
        // Regression: SUMO holds a turning vehicle to its internal lane's speed (4.9 m/s on the
        // road net's right turns); a motion at 10 m/s through the turn lagged its reservation.
        let g = CrossroadGeometry { lane_width_m: Meters(5.0), lanes_per_direction: 1, arm_length_m: Meters(100.0), control_zone_m: Meters(60.0) };
        let route = crate::core::geometry::crossroad_route(&g, Approach::North, Turn::Right, 0).unwrap();
        let n = 400;
        let h = 0.05;
        let m = AlongMotion { h, per_step: 20, checked_steps: n / 20, s: (0..=n).map(|i| 70.0 + 10.0 * h * i as f64).collect(), v: vec![10.0; n + 1], a: vec![0.0; n + 1] };
        let c = capped(&m, &route, true, 5.0, 10.0, 2.6, 4.5);
        let mut slowed = false;
        for (s, v) in c.s.iter().zip(&c.v) {
            // Within the step's discretisation (the cap is read at the start of each sample).
            assert!(*v <= 1.05 * turn_cap(&route, *s, 2.5, 10.0), "{v} at {s}: cap {}", turn_cap(&route, *s, 2.5, 10.0));
            slowed |= *v < 9.0;
        }
        assert!(slowed, "no slow-down on a right turn");
        assert!(c.s.iter().zip(&m.s).all(|(a, b)| a <= &(b + 1e-9)), "ahead of the original");
        // Straight on: untouched.
        let straight = crate::core::geometry::crossroad_route(&g, Approach::North, Turn::Straight, 0).unwrap();
        assert_eq!(capped(&m, &straight, true, 5.0, 10.0, 2.6, 4.5), m);
    }

    #[test]
    fn a_follower_keeps_its_distance_behind_a_standing_leader() {
        let mut f = fcfs();
        let mut lead = vehicle("a", Approach::West, Turn::Straight, 0.15, 0.0);
        lead.speed = crate::core::units::MetersPerSecond(0.0);
        let foll = vehicle("b", Approach::West, Turn::Straight, 1.8, 1.0);
        // A crossing vehicle in the box holds the leader at the line.
        let cross = vehicle("c", Approach::South, Turn::Straight, -0.3, 1.0);
        let s = snapshot(0.0, vec![cross, lead, foll]);
        f.step(&s, &FakeClock).unwrap();
        let (a, b) = (&f.grants[&VehicleId::new("a")], &f.grants[&VehicleId::new("b")]);
        assert!(!a.conflicted && !b.conflicted);
        assert!(follows_safely(&Mover { part_at: f64::INFINITY, ..a.mover() }, &Mover { part_at: f64::INFINITY, ..b.mover() }, 0.0, 10.0, 0.01));
        let gap = motion_at(&a.motion, a.leaving, 0.0, 10.0).0 - motion_at(&b.motion, b.leaving, 0.0, 10.0).0;
        assert!(gap >= 0.3 * (1.0 + FOLLOW_GAP_FRACTION) - 1e-6, "gap {gap}");
    }

    #[test]
    fn vehicles_outside_the_control_zone_hold_no_reservation() {
        // Regression: a vehicle in the grid but not yet in the control zone got a grant, which the
        // controller does not drive (it takes a vehicle over only inside the zone): the body ran
        // one planning period ahead of its reservation.
        let mut f = fcfs();
        let zone = CrossroadGeometry::default().control_zone_m.0;
        let half = CrossroadGeometry::default().half_box().0;
        // The grid reaches beyond the zone: the first offset outside it that is still in the grid.
        let outside = (1..200)
            .map(|k| vehicle("o", Approach::West, Turn::Straight, zone - half + 0.005 * k as f64, 0.5))
            .find(|o| f.stage.prepare(&snapshot(0.0, vec![o.clone()])).unwrap().1.len() == 1 && !f.stage.in_control_zone(o))
            .expect("a grid position outside the control zone");
        let inside = vehicle("i", Approach::South, Turn::Straight, 0.45, 0.5);
        let mp = f.step(&snapshot(0.0, vec![outside, inside]), &FakeClock).unwrap();
        assert_eq!(mp.plan.vehicles[0].status, crate::core::planner::VehicleStatus::NotYetInGrid);
        assert!(mp.plan.vehicles[0].motion.is_none() && mp.plan.vehicles[0].footprint.is_empty());
        assert!(!f.grants.contains_key(&VehicleId::new("o")) && f.grants.contains_key(&VehicleId::new("i")));
        assert!(f.arrival(&VehicleId::new("o")).is_none());
    }

    #[test]
    fn earlier_arrival_is_served_first() {
        let mut f = fcfs();
        let s0 = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 3.0, 0.5)]);
        f.step(&s0, &FakeClock).unwrap();
        let s1 = snapshot(0.6, vec![vehicle("w", Approach::West, Turn::Straight, 0.3, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.3, 0.5)]);
        let mp = f.step(&s1, &FakeClock).unwrap();
        assert!(f.arrival(&VehicleId::new("w")) < f.arrival(&VehicleId::new("s")));
        assert_eq!(mp.plan.vehicles[0].sample_kind, Some(SampleKind::Sampled), "w must get its first option");
        assert!(f.reserved_since(&VehicleId::new("w")).is_some());
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
    }
}
