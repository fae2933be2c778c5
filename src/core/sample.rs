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
//!    too, until no such conflict is left. Conflicts between two holding vehicles (two vehicles in
//!    one cell now) cannot be resolved and are reported as `unresolved`.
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
    /// Car following on a shared lane (`planner.following = "headway"`, with `foot`): where two
    /// vehicles' routes coincide, their motions are judged by the gap between their bodies
    /// instead of by the cells their steps sweep ([`Following`]); `None`: the cells.
    pub following: Option<Following<'a>>,
}

/// One vehicle's car-following view for the safety layer (`planner.following = "headway"`).
///
/// Two vehicles whose routes start on the same lane drive one behind the other, in one
/// along-route coordinate, up to where the routes part. There the cell rule is blind to time
/// inside a step: a step's footprint is the whole range its body sweeps, so a leader's rear
/// leaving a cell early in a step and its follower's front entering it late in the same step
/// "share" the cell, and a follower one cell behind its leader at the same speed conflicts with
/// it, as does a follower braking behind a leader at full speed. On the shared stretch the rule
/// is instead the one SUMO's car following keeps (Krauss, the vType's `minGap` and `tau`): at
/// every motion sample the bumper gap `g` must cover `min_gap + v_f·headway + (v_f² − v_l²)/(2·b)`
/// (`v_f`, `b`: the follower's speed and deceleration, `v_l` the leader's), less the deficit the
/// pair already has now, so the plan is one the simulator's car following executes as planned.
/// Once the follower's front has passed the end of the shared stretch (where the routes part),
/// the cells judge the step.
#[derive(Debug, Clone, Copy)]
pub struct Following<'a> {
    /// The motion of each option, in the order of the footprint rows (library, then fallback).
    pub motions: &'a [AlongMotion],
    /// Per vehicle of the sample (by index): the along-route distance from the route start up to
    /// which its route and this one coincide, in metres (0: no shared stretch).
    pub shared: &'a [f64],
    /// Half the body length, in metres.
    pub half_length: f64,
    /// Smallest bumper gap to a leader, in metres (SUMO's `minGap`).
    pub min_gap: f64,
    /// Time headway to a leader, in seconds (SUMO's `tau`).
    pub headway: f64,
    /// Deceleration the follower brakes with, in m/s² (> 0).
    pub decel: f64,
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
    /// A follower closer to its leader on their shared lane than car following allows
    /// ([`Following`]).
    Following,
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
pub fn pair_conflict(va: &SampleVehicle<'_>, ca: Choice, vb: &SampleVehicle<'_>, cb: Choice, (ia, ib): (usize, usize)) -> Option<Conflict> {
    if let (Some(fa), Some(fb)) = (va.foot, vb.foot) {
        let (ka, kb) = (foot_option(ca, fa), foot_option(cb, fb));
        let n = fa.horizon().min(fb.horizon());
        let off = |v: &SampleVehicle<'_>, c: Choice, t: usize| c.trajectory.map_or(0, |k| v.offsets.get(k * v.horizon + t).copied().unwrap_or(0));
        // Two vehicles of one approach (a queue) whose bodies share a cell now may keep sharing
        // it: only a cell they do not share now is a conflict (the follower closing in on its
        // leader is one). Across approaches every shared cell is.
        let same = va.approach == vb.approach;
        let (a0, b0) = (fa.get(ka, 0), fb.get(kb, 0));
        let queue = match (va.following, vb.following) {
            (Some(qa), Some(qb)) if same => FollowPair::new(&qa, ka, &qb, kb, ib),
            _ => None,
        };
        for t in 1..n {
            if let Some(q) = &queue {
                match q.step(t, n) {
                    StepJudge::Clear => continue,
                    StepJudge::TooClose => {
                        let cell = fb.get(kb, t).first().or(fa.get(ka, t).first()).copied().unwrap_or(Cell::new(0, 0));
                        return Some(Conflict { a: ia, b: ib, t, cell, kind: ConflictKind::Following, d: (off(va, ca, t), off(vb, cb, t)) });
                    }
                    StepJudge::Cells => {}
                }
            }
            let (ra, rb) = (fa.get(ka, t), fb.get(kb, t));
            let hit = if same {
                ra.iter().copied().find(|c| rb.binary_search(c).is_ok() && !(a0.binary_search(c).is_ok() && b0.binary_search(c).is_ok()))
            } else {
                share_a_cell(ra, rb)
            };
            if let Some(cell) = hit {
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

/// The car-following judgement of one pair of options ([`Following`]).
struct FollowPair<'a> {
    lead: &'a AlongMotion,
    follow: &'a AlongMotion,
    /// End of the shared stretch, m.
    shared: f64,
    /// Half lengths of the leader and the follower, m.
    halves: (f64, f64),
    min_gap: f64,
    headway: f64,
    decel: f64,
    /// The shortfall the pair has now (≥ 0), m.
    deficit0: f64,
}

/// What car following says about one grid step of a pair.
enum StepJudge {
    /// Both on the shared stretch, far enough apart.
    Clear,
    /// Both on the shared stretch, too close.
    TooClose,
    /// A front has passed the shared stretch: the cells judge.
    Cells,
}

impl<'a> FollowPair<'a> {
    fn new(qa: &Following<'a>, ka: usize, qb: &Following<'a>, kb: usize, ib: usize) -> Option<FollowPair<'a>> {
        let shared = qa.shared.get(ib).copied().unwrap_or(0.0);
        let (ma, mb) = (qa.motions.get(ka)?, qb.motions.get(kb)?);
        if shared <= 0.0 || ma.s.is_empty() || mb.s.is_empty() || ma.per_step != mb.per_step || (ma.h - mb.h).abs() > 1e-9 {
            return None;
        }
        let (lead, follow, ql, qf) = if ma.s[0] >= mb.s[0] { (ma, mb, qa, qb) } else { (mb, ma, qb, qa) };
        let mut p = FollowPair { lead, follow, shared, halves: (ql.half_length, qf.half_length), min_gap: qf.min_gap, headway: qf.headway, decel: qf.decel.max(1e-6), deficit0: 0.0 };
        p.deficit0 = p.shortfall(0).max(0.0);
        Some(p)
    }

    /// Required gap minus the gap at sample `i` (held at each motion's end), m.
    fn shortfall(&self, i: usize) -> f64 {
        let at = |m: &AlongMotion| { let k = i.min(m.s.len() - 1); (m.s[k], m.v[k]) };
        let ((sl, vl), (sf, vf)) = (at(self.lead), at(self.follow));
        let gap = sl - sf - self.halves.0 - self.halves.1;
        let need = self.min_gap + vf * self.headway + ((vf * vf - vl * vl) / (2.0 * self.decel)).max(0.0);
        need - gap
    }

    fn step(&self, t: usize, n: usize) -> StepJudge {
        let ps = self.lead.per_step.max(1);
        let len = self.lead.s.len().max(self.follow.s.len());
        let i1 = if t + 1 >= n { len - 1 } else { (t * ps).min(len - 1) };
        // The follower's front past the shared stretch: the routes part there, the cells judge.
        let front = |m: &AlongMotion| m.s[i1.min(m.s.len() - 1)];
        if front(self.follow) + self.halves.1 > self.shared {
            return StepJudge::Cells;
        }
        let i0 = ((t - 1) * ps).min(len - 1);
        if (i0 + 1..=i1).any(|i| self.shortfall(i) > self.deficit0 + 1e-6) { StepJudge::TooClose } else { StepJudge::Clear }
    }
}

/// All conflicting pairs of a profile (first conflict of each pair), ordered by `(t, a, b)`.
pub fn find_conflicts(vs: &[SampleVehicle<'_>], choices: &[Choice]) -> Vec<Conflict> {
    let mut out = Vec::new();
    for a in 0..vs.len() {
        for b in a + 1..vs.len() {
            if let Some(c) = pair_conflict(&vs[a], choices[a], &vs[b], choices[b], (a, b)) {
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
        (0..vs.len()).all(|j| j == y || !against(j) || pair_conflict(v, c, &vs[j], choices[j], (y, j)).is_none())
    };
    match order.into_iter().find(|&k| free(k)) {
        Some(k) => Choice { trajectory: Some(k), kind: SampleKind::Override },
        None => Choice { trajectory: None, kind: SampleKind::Hold },
    }
}

/// Steps 2 and 3 of the module doc: settle the vehicles in right-of-way order, then release the
/// vehicles a later hold blocks.
fn settle_in_order(vs: &[SampleVehicle<'_>], choices: &mut [Choice]) {
    let mut order: Vec<usize> = (0..vs.len()).collect();
    order.sort_by_key(|&i| (vs[i].rank, i));
    let mut settled = vec![false; vs.len()];
    for &i in &order {
        let clash = (0..vs.len()).any(|j| j != i && settled[j] && pair_conflict(&vs[i], choices[i], &vs[j], choices[j], (i, j)).is_some());
        if clash {
            choices[i] = best_free(vs, choices, i, |j| settled[j]);
        }
        settled[i] = true;
    }
    // Each pass turns one blocked vehicle into a conflict-free trajectory or a hold; holds only
    // grow, so this ends; the budget is a belt on top.
    let mut budget = 4 * vs.len() + 4;
    while budget > 0 {
        budget -= 1;
        let conflicts = find_conflicts(vs, choices);
        let blocked = conflicts.iter().find_map(|c| match (choices[c.a].trajectory, choices[c.b].trajectory) {
            (Some(_), None) => Some(c.a),
            (None, Some(_)) => Some(c.b),
            (Some(_), Some(_)) => Some(if (vs[c.a].rank, c.a) > (vs[c.b].rank, c.b) { c.a } else { c.b }),
            (None, None) => None,
        });
        let Some(y) = blocked else { break };
        choices[y] = best_free(vs, choices, y, |_| true);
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
    /// per 0.3 s step, `steps` steps.
    fn motion(s: f64, v: f64, a: f64, steps: usize) -> AlongMotion {
        let (per_step, h) = (12, 0.3 / 12.0);
        let mut m = AlongMotion { h, per_step, checked_steps: steps, s: vec![s], v: vec![v], a: vec![a] };
        for _ in 0..steps * per_step {
            let (s0, v0) = (*m.s.last().unwrap(), *m.v.last().unwrap());
            let v1 = (v0 + a * h).clamp(0.0, 1.0);
            m.s.push(s0 + 0.5 * (v0 + v1) * h);
            m.v.push(v1);
            m.a.push(a);
        }
        m
    }

    fn view<'a>(motions: &'a [AlongMotion], shared: &'a [f64]) -> Following<'a> {
        Following { motions, shared, half_length: 0.15, min_gap: 0.06, headway: 0.5, decel: 2.0 }
    }

    #[test]
    fn following_judges_the_bumper_gap_on_the_shared_lane() {
        // random-lab-28 at 0.6 s: the leader at 1 m/s, its follower 0.405 m behind at 0.82 m/s.
        let lead = [motion(1.623, 1.0, 0.0, 8)];
        let brake = [motion(0.918, 0.82, -1.0, 8)];
        let speed_up = [motion(0.918, 0.82, 1.0, 8)];
        let shared = [10.0, 10.0];
        let (ql, qb, qu) = (view(&lead, &shared), view(&brake, &shared), view(&speed_up, &shared));
        // The follower braking never closes in: no step is too close (the cells, whole-step
        // sweeps, had this pair share a cell).
        let p = FollowPair::new(&qb, 0, &ql, 0, 0).unwrap();
        assert!((p.deficit0 - (0.06 + 0.82 * 0.5 - 0.405)).abs() < 1e-9, "deficit now {}", p.deficit0);
        assert!((1..8).all(|t| matches!(p.step(t, 8), StepJudge::Clear)));
        // The same follower speeding up to the leader's 1 m/s needs 0.56 m and has 0.4 m.
        let p = FollowPair::new(&qu, 0, &ql, 0, 0).unwrap();
        assert!((1..8).any(|t| matches!(p.step(t, 8), StepJudge::TooClose)));
        // Either order of the two vehicles: the leader is the one ahead.
        let p = FollowPair::new(&ql, 0, &qu, 0, 1).unwrap();
        assert!((1..8).any(|t| matches!(p.step(t, 8), StepJudge::TooClose)));
    }

    #[test]
    fn following_leaves_the_cells_to_judge_where_the_routes_part() {
        let lead = [motion(1.623, 1.0, 0.0, 8)];
        let follow = [motion(0.918, 0.82, 1.0, 8)];
        // The routes part 1.3 m along: the follower's front (1.068 m now) passes it in step 1.
        let shared = [1.3, 1.3];
        let (ql, qf) = (view(&lead, &shared), view(&follow, &shared));
        let p = FollowPair::new(&qf, 0, &ql, 0, 0).unwrap();
        assert!(matches!(p.step(2, 8), StepJudge::Cells));
        // No shared stretch: no car following at all.
        let none = [0.0, 0.0];
        assert!(FollowPair::new(&view(&follow, &none), 0, &view(&lead, &none), 0, 0).is_none());
    }

    #[test]
    fn rng_is_deterministic_per_cycle() {
        let a: Vec<u64> = (0..4).map(|_| cycle_rng(7, 3).random::<u64>()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(cycle_rng(7, 3).random::<u64>(), cycle_rng(7, 4).random::<u64>());
    }
}
