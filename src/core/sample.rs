//! Sampling the recommended trajectories (paper Sect. IV, last step) and the safety layer.
//!
//! Each vehicle draws one trajectory from its recommended distribution `p` with a seeded
//! [`ChaCha8Rng`] ([`cycle_rng`]: seed from the scenario seed, stream from the cycle index — the
//! same input and seed give the same draw). As in the paper the draws are independent, so a
//! joint sample can still conflict.
//!
//! # Safety layer (beyond the paper; on by default, `PlannerSettings::safety_layer`)
//! The IM checks the joint sample for conflicts between two vehicles `a`, `b`:
//! - *same cell*: both in the same cell at the same step `t ≥ 1` (at `t = 0` both are where they
//!   are now: that is counted as `unavoidable`, not resolved);
//! - *swept*: for vehicles from different approaches, one in a cell at `t` while the other is in
//!   it at `t ± 1`. Cells are about one car long, so a vehicle leaving a cell while a crossing
//!   vehicle enters it in the same step would overlap in continuous space. Vehicles from the same
//!   approach may follow each other cell by cell (car following).
//!
//! With body footprints (`motion = "body"`), two choices conflict when their bodies share a cell
//! in one grid step's sweep; for two vehicles of one approach, not when they keep their gap
//! ([`SampleVehicle::queue`], `planner.keep_gap`), nor when the one behind holds and stays
//! behind (`planner.hold_behind`).
//!
//! Resolution, deterministic for a seed:
//! 1. up to [`MAX_REDRAWS`] rounds: redraw every vehicle involved in a conflict (ascending vehicle
//!    order) from its own `p`, the other vehicles fixed — rejection sampling from the product of
//!    the conflicting vehicles' distributions conditioned on a conflict-free profile;
//! 2. if conflicts remain, the vehicles are settled one at a time in right-of-way order
//!    ([`SampleVehicle::rank`]; the planner gives its service order, `planner.service_order`: in
//!    the junction box first, then first come, first served at each shared box cell, or the one
//!    closer to — or further past — its box entry, then the smaller id):
//!    a vehicle keeps its draw when it conflicts with no vehicle settled before it, else takes its
//!    most probable library trajectory that conflicts with none of them (`Override`; among equally
//!    probable ones the most preferred, [`SampleVehicle::prefer`]), else holds
//!    its current cell for the whole horizon (`Hold`, a trajectory outside the library, flagged);
//! 3. a hold can block a vehicle settled earlier (its trajectory runs through the holder's cell):
//!    that vehicle then takes its most probable trajectory free of every other vehicle, or holds
//!    too, until no such conflict is left. With `planner.hold_behind`, a leader whose only
//!    conflict is the hold of its follower (the follower's fallback motion behind it, bodies a
//!    fifth of a length apart at least, [`hold_stays_behind`]) takes a trajectory free of every
//!    vehicle's cells if it has one, and otherwise keeps its own instead of holding too (the same
//!    in step 2). Conflicts between
//!    two holding vehicles (two vehicles in one cell now) cannot be resolved and are reported as
//!    `unresolved`.
//!
//! The order matters for liveness: an earlier version let the vehicle farther from each conflict
//! cell yield, one conflict at a time, and never revisited a hold — in a dense queue at the box
//! every vehicle could end up holding although the first in the order had a free way (a
//! 32-vehicle burst stood still for minutes). Settling in right-of-way order always lets the first
//! vehicle keep a conflict-free trajectory unless a vehicle stands in its way.

use super::ids::Cell;
use super::motion::AlongMotion;
use super::occupancy::{share_a_cell, Footprints};
use super::settings::Approach;
use super::units::Point2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Redraw rounds before the deterministic resolution.
pub const MAX_REDRAWS: u32 = 64;

/// The RNG of planning cycle `cycle` for scenario seed `seed`.
pub fn cycle_rng(seed: u64, cycle: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(cycle);
    r
}

/// One vehicle's sampling input.
#[derive(Debug, Clone, Copy)]
pub struct SampleVehicle<'a> {
    /// The arm it comes from (swept conflicts are checked across approaches only).
    pub approach: Approach,
    /// Recommended probabilities, one per trajectory.
    pub p: &'a [f64],
    /// Trajectory cells, `horizon` per trajectory; every trajectory starts at the current cell.
    pub cells: &'a [Cell],
    /// Path cells from the current index at each trajectory point (same layout as `cells`).
    pub offsets: &'a [u32],
    /// Points per trajectory `N`.
    pub horizon: usize,
    /// Right-of-way rank in the deterministic resolution: smaller goes first (ties: the smaller
    /// index).
    pub rank: u32,
    /// Body footprints of its options (`motion = "body"`): one row per library trajectory, then
    /// its fallback (the "hold" choice). When set, two choices conflict when their bodies share
    /// a cell at some step `t ≥ 1` ([`ConflictKind::Body`]), for every pair of vehicles, and the
    /// cell/swept rules above are not used.
    pub foot: Option<&'a Footprints>,
    /// Tie-break among equally probable trajectories in the deterministic resolution (larger
    /// first; e.g. the vehicle's own preference `p0`); `None`: the library order.
    pub prefer: Option<&'a [f64]>,
    /// A queue keeping its gap (`planner.keep_gap`, with `foot`): the motion of each option (the
    /// footprint rows' order) and the centre's along-route position at which its front reaches
    /// the box (m).
    /// Two vehicles of one approach whose cells conflict do not, if the follower stays before
    /// its box entry (or, with `into_box`, also inside it behind a straight leader of its lane,
    /// the bodies a fifth of its length apart there) and the gap between them never shrinks
    /// below the gap they have now ([`keeps_its_gap`]), or, with `hold_behind`, if the follower holds and stays a fifth of
    /// its length behind ([`hold_stays_behind`]). `None`: the cells judge (`keep_gap` off).
    pub queue: Option<Queue<'a>>,
}

/// A vehicle's view of its queue ([`SampleVehicle::queue`], `planner.keep_gap`).
#[derive(Debug, Clone, Copy)]
pub struct Queue<'a> {
    /// The motion of each option (the footprint rows' order).
    pub motions: &'a [AlongMotion],
    /// The centre's along-route position at which its front reaches the box, m.
    pub front_at_box: f64,
    /// Its length, m.
    pub length: f64,
    /// A hold of the one behind need only keep a gap to the one ahead ([`hold_stays_behind`],
    /// `planner.hold_behind`).
    pub hold_behind: bool,
    /// The gap rule of [`keeps_its_gap`] holds on past the follower's box entry, behind a
    /// straight leader of its lane (`planner.queue_into_box`, [`GapRule::Keep`]).
    pub into_box: bool,
    /// Its route goes straight through the box.
    pub straight: bool,
    /// The first point of its route: two vehicles of one approach are on one lane when theirs
    /// coincide.
    pub lane: Point2,
}

/// How a vehicle's trajectory was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleKind {
    /// Drawn from `p` (first draw).
    Sampled,
    /// Redrawn from `p` by the safety layer.
    Redrawn,
    /// Deterministically chosen by the safety layer: its most probable conflict-free trajectory.
    Override,
    /// Holds its current cell for the whole horizon: outside the library (safety layer's last resort).
    Hold,
}

/// A vehicle's chosen trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Choice {
    /// Library index, or `None` for the hold trajectory.
    pub trajectory: Option<usize>,
    /// How it was chosen.
    pub kind: SampleKind,
}

/// What kind of conflict two trajectories have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ConflictKind {
    /// Same cell, same step.
    SameCell,
    /// Same cell at consecutive steps (crossing vehicles).
    Swept,
    /// The two bodies cover a common cell during the same step (`motion = "body"`).
    Body,
}

/// A conflict of a joint sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Conflict {
    /// First vehicle (lower index).
    pub a: usize,
    /// Second vehicle.
    pub b: usize,
    /// The later step of the conflict.
    pub t: usize,
    /// The shared cell.
    pub cell: Cell,
    /// Kind.
    pub kind: ConflictKind,
    /// `d` of `a` and `b` to the cell (path cells from their current index).
    pub d: (u32, u32),
}

/// What the safety layer did in one cycle.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct SafetyReport {
    /// Whether the layer was on.
    pub enabled: bool,
    /// Conflicting vehicle pairs in the first (independent) joint sample.
    pub initial_conflicts: u32,
    /// Redraw rounds used.
    pub redraw_rounds: u32,
    /// Vehicles whose final trajectory is not their first draw.
    pub changed_vehicles: u32,
    /// Vehicles given their most probable conflict-free trajectory.
    pub overrides: u32,
    /// Vehicles told to hold their cell (outside the library).
    pub holds: u32,
    /// Conflicting pairs left in the final profile (0 unless two holders conflict, or the layer
    /// is off).
    pub final_conflicts: u32,
    /// Pairs of vehicles in the same cell now (t = 0).
    pub unavoidable: u32,
}

impl SafetyReport {
    /// Whether the layer changed anything.
    pub fn intervened(&self) -> bool { self.changed_vehicles > 0 }
}

/// The sampled joint profile.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampleOutcome {
    /// One choice per vehicle.
    pub choices: Vec<Choice>,
    /// The safety layer's report.
    pub safety: SafetyReport,
    /// Per vehicle: whether it is in a conflict the resolution left (`final_conflicts`).
    pub conflicted: Vec<bool>,
}

/// Draw an index from `p` with a uniform `u ∈ [0, 1)`.
pub fn draw_index(p: &[f64], u: f64) -> usize {
    let total: f64 = p.iter().sum();
    let target = u * total;
    let mut acc = 0.0;
    for (k, &x) in p.iter().enumerate() {
        acc += x;
        if target < acc {
            return k;
        }
    }
    p.len().saturating_sub(1)
}

fn occupancy<'a>(v: &SampleVehicle<'a>, c: Choice) -> (&'a [Cell], Option<&'a [u32]>) {
    match c.trajectory {
        Some(k) => (&v.cells[k * v.horizon..(k + 1) * v.horizon], Some(&v.offsets[k * v.horizon..(k + 1) * v.horizon])),
        None => (&v.cells[..v.horizon], None),
    }
}

#[inline]
fn cell_at(cells: &[Cell], hold: bool, t: usize) -> Cell { if hold { cells[0] } else { cells[t] } }

/// The footprint option of a choice (the fallback row after the library).
fn foot_option(c: Choice, f: &Footprints) -> usize { c.trajectory.unwrap_or(f.options().saturating_sub(1)) }

/// The first conflict between two vehicles' choices, if any (see the module doc).
pub fn pair_conflict(va: &SampleVehicle<'_>, ca: Choice, vb: &SampleVehicle<'_>, cb: Choice, ids: (usize, usize)) -> Option<Conflict> {
    conflict_as(va, ca, vb, cb, ids, true)
}

/// [`pair_conflict`] without [`hold_stays_behind`]: a follower's hold conflicts with its leader
/// by the cells. The safety layer picks new trajectories by it, so a leader that can get out of
/// its follower's way does.
fn cell_conflict(va: &SampleVehicle<'_>, ca: Choice, vb: &SampleVehicle<'_>, cb: Choice, ids: (usize, usize)) -> Option<Conflict> {
    conflict_as(va, ca, vb, cb, ids, false)
}

fn conflict_as(va: &SampleVehicle<'_>, ca: Choice, vb: &SampleVehicle<'_>, cb: Choice, (ia, ib): (usize, usize), hold_gap: bool) -> Option<Conflict> {
    if let (Some(fa), Some(fb)) = (va.foot, vb.foot) {
        let (ka, kb) = (foot_option(ca, fa), foot_option(cb, fb));
        let n = fa.horizon().min(fb.horizon());
        let off = |v: &SampleVehicle<'_>, c: Choice, t: usize| c.trajectory.map_or(0, |k| v.offsets.get(k * v.horizon + t).copied().unwrap_or(0));
        // Two vehicles of one approach (a queue) whose bodies share a cell now may keep sharing
        // it: only a cell they do not share now is a conflict (the follower closing in on its
        // leader is one). Across approaches every shared cell is.
        let same = va.approach == vb.approach;
        let (a0, b0) = (fa.get(ka, 0), fb.get(kb, 0));
        for t in 1..n {
            let (ra, rb) = (fa.get(ka, t), fb.get(kb, t));
            let hit = if same {
                ra.iter().copied().find(|c| rb.binary_search(c).is_ok() && !(a0.binary_search(c).is_ok() && b0.binary_search(c).is_ok()))
            } else {
                share_a_cell(ra, rb)
            };
            if let Some(cell) = hit {
                if same && keeps_its_gap(va, ka, vb, kb) {
                    return None;
                }
                let (a_holds, b_holds) = (ca.trajectory.is_none(), cb.trajectory.is_none());
                if same && hold_gap && (a_holds || b_holds) && hold_stays_behind(va, ka, a_holds, vb, kb, b_holds) {
                    return None;
                }
                return Some(Conflict { a: ia, b: ib, t, cell, kind: ConflictKind::Body, d: (off(va, ca, t), off(vb, cb, t)) });
            }
        }
        return None;
    }
    let (ta, oa) = occupancy(va, ca);
    let (tb, ob) = occupancy(vb, cb);
    let (ha, hb) = (oa.is_none(), ob.is_none());
    let n = va.horizon.min(vb.horizon);
    let off = |o: Option<&[u32]>, t: usize| o.map_or(0, |o| o[t]);
    let swept = va.approach != vb.approach;
    for t in 1..n {
        let (a, b) = (cell_at(ta, ha, t), cell_at(tb, hb, t));
        if a == b {
            return Some(Conflict { a: ia, b: ib, t, cell: a, kind: ConflictKind::SameCell, d: (off(oa, t), off(ob, t)) });
        }
        if swept {
            let (a0, b0) = (cell_at(ta, ha, t - 1), cell_at(tb, hb, t - 1));
            if a0 == b {
                return Some(Conflict { a: ia, b: ib, t, cell: b, kind: ConflictKind::Swept, d: (off(oa, t - 1), off(ob, t)) });
            }
            if a == b0 {
                return Some(Conflict { a: ia, b: ib, t, cell: a, kind: ConflictKind::Swept, d: (off(oa, t), off(ob, t - 1)) });
            }
        }
    }
    None
}

/// Whether two vehicles of one approach driving options `ka`, `kb` keep their gap
/// ([`SampleVehicle::queue`]): the one ahead is never less far ahead of the one behind (along
/// their routes, at every motion sample; a motion is held at its end, or goes on at its last
/// speed when it leaves) than now, and the one behind stays before its box entry or, with
/// [`Queue::into_box`], keeps that gap into the box behind a leader of its lane that goes
/// straight ([`GapRule::Keep`]).
fn keeps_its_gap(va: &SampleVehicle<'_>, ka: usize, vb: &SampleVehicle<'_>, kb: usize) -> bool { queue_gap_holds(va, ka, vb, kb, GapRule::Keep) }

/// Bodies of a queue that a follower's hold keeps apart, as a fraction of the follower's length
/// (SUMO's `minGap` is a fifth of the length, `sumo::inputs`).
pub const HOLD_GAP_FRACTION: f64 = 0.2;

/// Whether the one behind of two vehicles of one approach holds (`a_holds`, `b_holds`: whether
/// `va`, `vb` hold) and stays behind the one ahead ([`SampleVehicle::queue`]): before its box entry, its body at
/// least [`HOLD_GAP_FRACTION`] of its length behind the other's at every motion sample (the one
/// ahead held at the end of its motion). A hold (the follower's fallback: its previous motion
/// followed on, or a stop in its cell) is its last resort; the cells it sweeps behind a leader
/// that moves on must not make the leader yield to it.
fn hold_stays_behind(va: &SampleVehicle<'_>, ka: usize, a_holds: bool, vb: &SampleVehicle<'_>, kb: usize, b_holds: bool) -> bool {
    let (Some(qa), Some(qb)) = (va.queue, vb.queue) else { return false };
    let (Some(ma), Some(mb)) = (qa.motions.get(ka), qb.motions.get(kb)) else { return false };
    if !(qa.hold_behind && qb.hold_behind) {
        return false;
    }
    let a_behind = ma.s.first() < mb.s.first();
    if !(if a_behind { a_holds } else { b_holds }) {
        return false;
    }
    queue_gap_holds(va, ka, vb, kb, GapRule::Hold)
}

/// Which gap [`queue_gap_holds`] asks of a queue of two.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GapRule {
    /// [`keeps_its_gap`]: never closer than now, the one ahead run on past its samples; past the
    /// follower's box entry only with [`Queue::into_box`] (both vehicles), on one lane, behind a
    /// leader that goes straight, and with the bodies at least [`HOLD_GAP_FRACTION`] of the
    /// follower's length apart. Behind a straight leader a follower's body reaches at most its
    /// half diagonal ahead of its centre whatever it turns (lab 0.018 m, road 0.16 m beyond half
    /// its length, both within that fifth); behind a turning leader the arc brings the bodies
    /// closer than their along-route gap (a lab right turn of radius 0.15 m needs 1.29 lengths
    /// between the centres), so there the cells judge.
    Keep,
    /// [`hold_stays_behind`]: the bodies at least [`HOLD_GAP_FRACTION`] of the follower's length
    /// apart, the one ahead held at the end of its motion, the follower before its box entry.
    Hold,
}

/// The shared test of [`keeps_its_gap`] and [`hold_stays_behind`] ([`GapRule`]): the centres
/// along their routes stay far enough apart at every motion sample (a motion run on past its
/// samples).
fn queue_gap_holds(va: &SampleVehicle<'_>, ka: usize, vb: &SampleVehicle<'_>, kb: usize, rule: GapRule) -> bool {
    let (Some(qa), Some(qb)) = (va.queue, vb.queue) else { return false };
    let (Some(ma), Some(mb)) = (qa.motions.get(ka), qb.motions.get(kb)) else { return false };
    if ma.s.is_empty() || mb.s.is_empty() || (ma.h - mb.h).abs() > 1e-12 {
        return false;
    }
    let ((lead, ql), (foll, qf)) = if ma.s[0] >= mb.s[0] { ((ma, qa), (mb, qb)) } else { ((mb, qb), (ma, qa)) };
    // Sample `i` of a motion, run on past its end ([`AlongMotion::run_on`]).
    let at = |m: &AlongMotion, i: usize, runs_on: bool| m.s.get(i).copied().unwrap_or_else(|| m.run_on(i as f64 * m.h, runs_on && leaves(m)).0);
    let bodies_apart = 0.5 * (ql.length + qf.length) + HOLD_GAP_FRACTION * qf.length;
    let (min_gap, lead_runs_on, into_box) = match rule {
        GapRule::Keep => (lead.s[0] - foll.s[0], true, ql.into_box && qf.into_box && ql.straight && same_lane(&ql, &qf)),
        GapRule::Hold => (bodies_apart, false, false),
    };
    let box_gap = min_gap.max(bodies_apart);
    let len = lead.s.len().max(foll.s.len());
    (0..len).all(|i| {
        let sf = at(foll, i, true);
        let g = at(lead, i, lead_runs_on) - sf;
        if sf < qf.front_at_box {
            g >= min_gap - 1e-9
        } else {
            into_box && g >= box_gap - 1e-9
        }
    })
}

/// Whether two vehicles' routes start at the same point (one lane of their approach).
fn same_lane(a: &Queue<'_>, b: &Queue<'_>) -> bool { a.lane.dist(b.lane).0 <= 1e-3 }

/// Whether a motion goes on at its final speed (it leaves the control zone) instead of coming to
/// rest: its last sample still moves.
fn leaves(m: &AlongMotion) -> bool { m.v.last().is_some_and(|&v| v > 1e-6) }

/// All conflicting pairs of a profile (first conflict of each pair), ordered by `(t, a, b)`.
pub fn find_conflicts(vs: &[SampleVehicle<'_>], choices: &[Choice]) -> Vec<Conflict> { conflicts_by(vs, choices, pair_conflict) }

fn conflicts_by(vs: &[SampleVehicle<'_>], choices: &[Choice], rule: fn(&SampleVehicle<'_>, Choice, &SampleVehicle<'_>, Choice, (usize, usize)) -> Option<Conflict>) -> Vec<Conflict> {
    let mut out = Vec::new();
    for a in 0..vs.len() {
        for b in a + 1..vs.len() {
            if let Some(c) = rule(&vs[a], choices[a], &vs[b], choices[b], (a, b)) {
                out.push(c);
            }
        }
    }
    out.sort_by_key(|c| (c.t, c.a, c.b));
    out
}

/// The most probable library trajectory of vehicle `y` that conflicts with none of the vehicles
/// `j` with `against(j)` (their current choices), or the hold when there is none.
fn best_free(vs: &[SampleVehicle<'_>], choices: &[Choice], y: usize, against: impl Fn(usize) -> bool) -> Choice {
    let v = &vs[y];
    let mut order: Vec<usize> = (0..v.p.len()).collect();
    let pr = |k: usize| v.prefer.and_then(|x| x.get(k)).copied().unwrap_or(0.0);
    order.sort_by(|&i, &j| v.p[j].total_cmp(&v.p[i]).then(pr(j).total_cmp(&pr(i))).then(i.cmp(&j)));
    let free = |k: usize| {
        let c = Choice { trajectory: Some(k), kind: SampleKind::Override };
        (0..vs.len()).all(|j| j == y || !against(j) || cell_conflict(v, c, &vs[j], choices[j], (y, j)).is_none())
    };
    match order.into_iter().find(|&k| free(k)) {
        Some(k) => Choice { trajectory: Some(k), kind: SampleKind::Override },
        None => Choice { trajectory: None, kind: SampleKind::Hold },
    }
}

/// A new choice for vehicle `y` against the vehicles `j` with `against(j)`: its most probable
/// trajectory free of their cells ([`best_free`]); if it has none but its current choice
/// conflicts with none of them once a follower's hold need only keep its gap
/// ([`hold_stays_behind`]), that choice (`None`). A leader gets out of its follower's way when it
/// can, and does not stop for a follower braking behind it when it cannot.
fn resolve(vs: &[SampleVehicle<'_>], choices: &[Choice], y: usize, against: impl Fn(usize) -> bool + Copy) -> Option<Choice> {
    let new = best_free(vs, choices, y, against);
    let keeps = new.trajectory.is_none()
        && choices[y].trajectory.is_some()
        && (0..vs.len()).all(|j| j == y || !against(j) || pair_conflict(&vs[y], choices[y], &vs[j], choices[j], (y, j)).is_none());
    (!keeps).then_some(new)
}

/// Steps 2 and 3 of the module doc: settle the vehicles in right-of-way order, then release the
/// vehicles a later hold blocks.
fn settle_in_order(vs: &[SampleVehicle<'_>], choices: &mut [Choice]) {
    let mut order: Vec<usize> = (0..vs.len()).collect();
    order.sort_by_key(|&i| (vs[i].rank, i));
    let mut settled = vec![false; vs.len()];
    for &i in &order {
        let clash = (0..vs.len()).any(|j| j != i && settled[j] && cell_conflict(&vs[i], choices[i], &vs[j], choices[j], (i, j)).is_some());
        if clash {
            if let Some(c) = resolve(vs, choices, i, |j| settled[j]) {
                choices[i] = c;
            }
        }
        settled[i] = true;
    }
    // Each pass turns one blocked vehicle into a trajectory free of every vehicle's cells or a
    // hold, or lets it keep its trajectory behind a follower's hold (`kept`; a kept vehicle is
    // picked again only for a conflict the lenient rule sees too, and then cannot keep); the
    // budget bounds the passes.
    let mut kept = vec![false; vs.len()];
    let mut budget = 4 * vs.len() + 4;
    while budget > 0 {
        budget -= 1;
        let conflicts = conflicts_by(vs, choices, cell_conflict);
        let blocked = conflicts.iter().find_map(|c| {
            let y = match (choices[c.a].trajectory, choices[c.b].trajectory) {
                (Some(_), None) => c.a,
                (None, Some(_)) => c.b,
                (Some(_), Some(_)) => if (vs[c.a].rank, c.a) > (vs[c.b].rank, c.b) { c.a } else { c.b },
                (None, None) => return None,
            };
            let settled_behind = kept[y] && pair_conflict(&vs[c.a], choices[c.a], &vs[c.b], choices[c.b], (c.a, c.b)).is_none();
            (!settled_behind).then_some(y)
        });
        let Some(y) = blocked else { break };
        match resolve(vs, choices, y, |_| true) {
            Some(c) => choices[y] = c,
            None => kept[y] = true,
        }
    }
}

/// Sample a joint profile; with `safety` the safety layer resolves conflicts (module doc).
pub fn sample_profile(vs: &[SampleVehicle<'_>], rng: &mut ChaCha8Rng, safety: bool) -> SampleOutcome {
    let mut choices: Vec<Choice> = vs
        .iter()
        .map(|v| Choice { trajectory: Some(draw_index(v.p, rng.random::<f64>())), kind: SampleKind::Sampled })
        .collect();
    let first = choices.clone();
    let mut rep = SafetyReport { enabled: safety, ..Default::default() };
    for a in 0..vs.len() {
        for b in a + 1..vs.len() {
            let now_shared = match (vs[a].foot, vs[b].foot) {
                (Some(fa), Some(fb)) if fa.options() > 0 && fb.options() > 0 => share_a_cell(fa.get(0, 0), fb.get(0, 0)).is_some(),
                _ => !vs[a].cells.is_empty() && vs[a].cells.first() == vs[b].cells.first(),
            };
            if now_shared {
                rep.unavoidable += 1;
            }
        }
    }
    let mut conflicts = find_conflicts(vs, &choices);
    rep.initial_conflicts = conflicts.len() as u32;
    if safety {
        let mut involved = vec![false; vs.len()];
        while !conflicts.is_empty() && rep.redraw_rounds < MAX_REDRAWS {
            involved.iter_mut().for_each(|x| *x = false);
            for c in &conflicts {
                involved[c.a] = true;
                involved[c.b] = true;
            }
            for (i, v) in vs.iter().enumerate() {
                if involved[i] {
                    choices[i] = Choice { trajectory: Some(draw_index(v.p, rng.random::<f64>())), kind: SampleKind::Redrawn };
                }
            }
            rep.redraw_rounds += 1;
            conflicts = find_conflicts(vs, &choices);
        }
        if !conflicts.is_empty() {
            settle_in_order(vs, &mut choices);
            conflicts = find_conflicts(vs, &choices);
        }
        rep.overrides = choices.iter().filter(|c| c.kind == SampleKind::Override).count() as u32;
        rep.holds = choices.iter().filter(|c| c.kind == SampleKind::Hold).count() as u32;
        rep.changed_vehicles = choices.iter().zip(&first).filter(|(c, f)| c.trajectory != f.trajectory).count() as u32;
        // Vehicles redrawn back to their first draw are not changes; keep their kind honest.
        for (c, f) in choices.iter_mut().zip(&first) {
            if c.kind == SampleKind::Redrawn && c.trajectory == f.trajectory {
                c.kind = SampleKind::Sampled;
            }
        }
    }
    rep.final_conflicts = conflicts.len() as u32;
    let mut conflicted = vec![false; vs.len()];
    for c in &conflicts {
        conflicted[c.a] = true;
        conflicted[c.b] = true;
    }
    SampleOutcome { choices, safety: rep, conflicted }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draw_index_follows_cdf() {
        let p = [0.2, 0.5, 0.3];
        assert_eq!(draw_index(&p, 0.0), 0);
        assert_eq!(draw_index(&p, 0.19), 0);
        assert_eq!(draw_index(&p, 0.21), 1);
        assert_eq!(draw_index(&p, 0.71), 2);
        assert_eq!(draw_index(&p, 0.999999), 2);
    }

    /// A motion at constant acceleration `a` from `(s, v)`, speed kept in `[0, 1]`, 12 samples
    /// per 0.3 s step over 8 steps.
    fn motion(s: f64, v: f64, a: f64) -> AlongMotion {
        let (per_step, h) = (12, 0.3 / 12.0);
        let mut m = AlongMotion { h, per_step, checked_steps: 8, s: vec![s], v: vec![v], a: vec![a] };
        for _ in 0..8 * per_step {
            let (s0, v0) = (*m.s.last().unwrap(), *m.v.last().unwrap());
            let v1 = (v0 + a * h).clamp(0.0, 1.0);
            m.s.push(s0 + 0.5 * (v0 + v1) * h);
            m.v.push(v1);
            m.a.push(a);
        }
        m
    }

    fn queued<'a>(motions: &'a [AlongMotion], front_at_box: f64) -> SampleVehicle<'a> {
        let queue = Queue { motions, front_at_box, length: 0.3, hold_behind: true, into_box: false, straight: true, lane: Point2::default() };
        SampleVehicle { approach: Approach::South, p: &[], cells: &[], offsets: &[], horizon: 9, rank: 0, foot: None, prefer: None, queue: Some(queue) }
    }

    #[test]
    fn a_queue_that_keeps_its_gap_does_not_conflict() {
        // random-lab-28 at 0.6 s: the leader at 1 m/s, its follower 0.7 m behind (centres) at
        // 0.82 m/s; the leader's box entry is far ahead, the follower's 3.0 m along.
        let lead = [motion(1.623, 1.0, 0.0)];
        let (brake, hold_speed, catch_up) = ([motion(0.918, 0.82, -1.0)], [motion(0.918, 0.82, 0.0)], [motion(0.918, 0.82, 1.0)]);
        let l = queued(&lead, 10.0);
        // Braking or holding its speed, the follower never closes in: no conflict, either order.
        assert!(keeps_its_gap(&queued(&brake, 3.0), 0, &l, 0) && keeps_its_gap(&l, 0, &queued(&brake, 3.0), 0));
        assert!(keeps_its_gap(&queued(&hold_speed, 3.0), 0, &l, 0));
        // Speeding up to the leader's 1 m/s it closes in: the cells judge.
        assert!(!keeps_its_gap(&queued(&catch_up, 3.0), 0, &l, 0));
        // A follower whose motion reaches its box entry: the cells judge.
        assert!(!keeps_its_gap(&queued(&hold_speed, 2.0), 0, &l, 0));
        // Without the queue view (keep_gap off): the cells judge.
        let plain = SampleVehicle { queue: None, ..queued(&brake, 3.0) };
        assert!(!keeps_its_gap(&plain, 0, &l, 0));
    }

    /// [`queued`] with `queue_into_box`.
    fn into_box(motions: &[AlongMotion], front_at_box: f64) -> SampleVehicle<'_> {
        let v = queued(motions, front_at_box);
        SampleVehicle { queue: v.queue.map(|q| Queue { into_box: true, ..q }), ..v }
    }

    #[test]
    fn a_queue_keeps_its_gap_into_the_box_behind_a_straight_leader_of_its_lane() {
        // As above: the leader 0.7 m ahead at 1 m/s; the follower at 0.82 m/s reaches its box
        // entry (2.0 m along) within the horizon.
        let lead = [motion(1.623, 1.0, 0.0)];
        let hold_speed = [motion(0.918, 0.82, 0.0)];
        // Without `into_box` the cells judge once it reaches its box entry; with it (both
        // vehicles), the gap does, in either order.
        assert!(!keeps_its_gap(&queued(&hold_speed, 2.0), 0, &queued(&lead, 10.0), 0));
        assert!(keeps_its_gap(&into_box(&hold_speed, 2.0), 0, &into_box(&lead, 10.0), 0));
        assert!(keeps_its_gap(&into_box(&lead, 10.0), 0, &into_box(&hold_speed, 2.0), 0));
        assert!(!keeps_its_gap(&into_box(&hold_speed, 2.0), 0, &queued(&lead, 10.0), 0));
        // Behind a leader that turns, or one of another lane, the cells judge in the box.
        let turning = into_box(&lead, 10.0);
        let turning = SampleVehicle { queue: turning.queue.map(|q| Queue { straight: false, ..q }), ..turning };
        assert!(!keeps_its_gap(&into_box(&hold_speed, 2.0), 0, &turning, 0));
        let other_lane = into_box(&lead, 10.0);
        let other_lane = SampleVehicle { queue: other_lane.queue.map(|q| Queue { lane: Point2::new(0.0, 0.3), ..q }), ..other_lane };
        assert!(!keeps_its_gap(&into_box(&hold_speed, 2.0), 0, &other_lane, 0));
        // The follower turning behind a straight leader: its own turn does not matter.
        let f = into_box(&hold_speed, 2.0);
        let f = SampleVehicle { queue: f.queue.map(|q| Queue { straight: false, ..q }), ..f };
        assert!(keeps_its_gap(&f, 0, &into_box(&lead, 10.0), 0));
        // A follower 0.35 m behind (centres; bodies 0.05 m apart) at the leader's speed keeps
        // its gap before the box, but in the box the bodies must stay a fifth of its length
        // (0.06 m) apart: the cells judge.
        let close = [motion(1.273, 1.0, 0.0)];
        assert!(keeps_its_gap(&into_box(&close, 10.0), 0, &into_box(&lead, 10.0), 0));
        assert!(!keeps_its_gap(&into_box(&close, 2.0), 0, &into_box(&lead, 10.0), 0));
        // Closing in is not allowed in the box either: the leader slows down, the follower keeps
        // its speed.
        let slowing = [motion(1.623, 1.0, -0.5)];
        assert!(!keeps_its_gap(&into_box(&hold_speed, 2.0), 0, &into_box(&slowing, 10.0), 0));
    }

    #[test]
    fn a_followers_hold_keeps_a_gap_not_the_cells() {
        // random-lab-11 of seed 4 at 0 s: the leader 0.6 m ahead (centres) slows down to 0.2 m/s,
        // the follower brakes from 0.46 m/s; cars 0.3 m long.
        let lead = [motion(1.89, 0.42, -0.7)];
        let brake = [motion(1.29, 0.46, -1.0)];
        let (l, f) = (queued(&lead, 10.0), queued(&brake, 3.0));
        // The follower's braking closes in on the slowing leader: the gap rule fails.
        assert!(!keeps_its_gap(&f, 0, &l, 0));
        // As a hold of the one behind its bodies stay more than a fifth of its length apart.
        assert!(hold_stays_behind(&f, 0, true, &l, 0, false) && hold_stays_behind(&l, 0, false, &f, 0, true));
        // Not when the one holding is the leader, nor for a follower's library trajectory.
        assert!(!hold_stays_behind(&f, 0, false, &l, 0, true) && !hold_stays_behind(&f, 0, false, &l, 0, false));
        // A leader 0.35 m ahead that stops at once: the bodies come closer than 0.06 m (they
        // overlap), the cells judge.
        let stop = [motion(1.29 + 0.35, 0.46, -3.0)];
        assert!(!hold_stays_behind(&f, 0, true, &queued(&stop, 10.0), 0, false));
        // A follower holding into its box entry: the cells judge.
        assert!(!hold_stays_behind(&queued(&brake, 1.35), 0, true, &l, 0, false));
        // A leader whose motion ends after one step still moving is held there, not run on:
        // the follower's hold (0.44 m behind at 0.5 m/s, braking to rest 0.34 m behind that
        // end) comes too close, although the leader running on would keep the gap.
        let mut short = motion(1.89, 0.5, 0.0);
        for x in [&mut short.s, &mut short.v, &mut short.a] {
            x.truncate(13);
        }
        let (short, slow) = ([short], [motion(1.45, 0.5, -0.5)]);
        let (ls, fs) = (queued(&short, 10.0), queued(&slow, 3.0));
        assert!(keeps_its_gap(&fs, 0, &ls, 0) && !hold_stays_behind(&fs, 0, true, &ls, 0, false));
        // Switched off (`hold_behind = false`): the cells judge.
        let off = SampleVehicle { queue: f.queue.map(|q| Queue { hold_behind: false, ..q }), ..f };
        assert!(!hold_stays_behind(&off, 0, true, &l, 0, false));
    }

    /// The safety layer on a queue of two (`sample_profile`, steps 2 and 3): the follower's only
    /// trajectory runs into its leader, so it holds; the hold's braking body enters the cell of
    /// the leader's rear, and the leader has no other trajectory.
    #[test]
    fn a_leader_keeps_its_trajectory_behind_which_its_follower_holds() {
        use crate::core::geometry::RoutePolyline;
        use crate::core::corridor::GridFrame;
        use crate::core::occupancy::BodyRaster;
        use crate::core::units::{Meters, Point2};
        let route = RoutePolyline::new(vec![Point2::new(0.0, 0.15), Point2::new(6.0, 0.15)]).unwrap();
        let frame = GridFrame::new(Point2::new(0.0, 0.0), Meters(0.3)).unwrap();
        let raster = BodyRaster::build(&route, 0.0, 6.0, 0.3, 0.15, &frame);
        // Leader: 2.0 m along at 0.35 m/s, slowing down (its one trajectory) or stopping (its hold).
        let lead = [motion(2.0, 0.35, -1.0), motion(2.0, 0.35, -3.0)];
        // Follower 0.6 m behind at 0.75 m/s: keeping its speed (its one trajectory) or braking to
        // rest 0.38 m (centres) behind the leader's stop (its hold).
        let foll = [motion(1.4, 0.75, 0.0), motion(1.4, 0.75, -1.0)];
        let foot = |ms: &[AlongMotion]| {
            let mut f = Footprints::default();
            f.clear(9);
            ms.iter().for_each(|m| f.push_motion(m, &raster));
            f
        };
        let (fl, ff) = (foot(&lead), foot(&foll));
        fn q(motions: &[AlongMotion], hold_behind: bool) -> Queue<'_> { Queue { motions, front_at_box: 10.0, length: 0.3, hold_behind, into_box: false, straight: true, lane: Point2::default() } }
        let run = |hold_behind: bool| {
            let vs = [
                SampleVehicle { approach: Approach::West, p: &[1.0], cells: &[], offsets: &[], horizon: 9, rank: 0, foot: Some(&fl), prefer: None, queue: Some(q(&lead, hold_behind)) },
                SampleVehicle { approach: Approach::West, p: &[1.0], cells: &[], offsets: &[], horizon: 9, rank: 1, foot: Some(&ff), prefer: None, queue: Some(q(&foll, hold_behind)) },
            ];
            sample_profile(&vs, &mut cycle_rng(1, 0), true)
        };
        let on = run(true);
        assert_eq!(on.choices[1].trajectory, None, "the follower holds");
        assert_eq!(on.choices[0].trajectory, Some(0), "the leader keeps its trajectory");
        assert_eq!(on.safety.final_conflicts, 0);
        // Judged by the cells (`hold_behind = false`), the leader holds too.
        let off = run(false);
        assert_eq!((off.choices[0].trajectory, off.choices[1].trajectory), (None, None));
    }

    #[test]
    fn rng_is_deterministic_per_cycle() {
        let a: Vec<u64> = (0..4).map(|_| cycle_rng(7, 3).random::<u64>()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(cycle_rng(7, 3).random::<u64>(), cycle_rng(7, 4).random::<u64>());
    }
}
