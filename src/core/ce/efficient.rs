//! The preferred recommendation among the least-risk ones (beyond the paper).
//!
//! The paper's problem (eqs. 6–12) minimises the collision risk `sum_m p^m` under the CE
//! constraints and nothing else: where no risk point links a vehicle to another, its row stays at
//! `p0`, and among recommendations of (nearly) the same risk the solver returns whichever vertex
//! it reached first, e.g. the farther vehicle first. A vehicle then draws a slow trajectory with
//! the probability `p0` gives it (about one in five "wait first" at the paper's preferences) with
//! nobody around.
//!
//! [`more_preferred`] is a second, lexicographic stage: starting from the solver's
//! recommendation it moves vehicles, one at a time in the given order (the planner's service
//! order, `planner.service_order`), to the floored vertex `1 - (k-1) eps` of the trajectory
//! it prefers most (largest `p0`, i.e. largest MNL utility `V_n` of eq. 5: with the paper's
//! `alpha = 0, beta = 1` the fastest; among equal `p0` the larger `s`) that keeps
//! - the objective no larger than the solver's (the risk is never worse), and
//! - every vehicle's CE slack no lower than `min(0, its slack before)` (so a CE-feasible input
//!   stays a correlated equilibrium of the paper's problem: eq. 10 holds for every vehicle),
//!
//! and only if the move raises the vehicle's expected utility `sum_n p_n ln p0_n` (`V_n` up to
//! a constant). Passes repeat until nothing moves (at most [`MAX_PASSES`]). The cost is one
//! incremental evaluation per candidate (the moved vehicle's risk points and its neighbours'
//! slacks).

use super::problem::{Problem, Work};
use super::{CeError, CeInstance};

/// Largest number of passes over the vehicles.
pub const MAX_PASSES: usize = 3;

/// Most preferred candidates of one vehicle (per pass) for which yields are tried: each try
/// scans the later vehicles' libraries (cost `O(k)` incremental evaluations per yielder).
pub const MAX_YIELD_TRIES: usize = 3;

/// Relative tolerance on "the objective is no larger" (rounding of the incremental evaluation).
const OBJ_TOL: f64 = 1e-12;

/// What [`more_preferred`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PreferenceReport {
    /// Vehicles moved to a more preferred vertex (counted once per move).
    pub moves: usize,
    /// Vehicles that yielded to such a move (see [`MoveRules::yields`]).
    pub yields: usize,
    /// Expected utility `sum_i sum_n p_n ln p0_n` before.
    pub utility_before: f64,
    /// Expected utility after.
    pub utility_after: f64,
    /// Objective before (the solver's).
    pub objective_before: f64,
    /// Objective after (never larger).
    pub objective_after: f64,
}

/// Reusable storage.
#[derive(Debug, Clone, Default)]
pub struct Preferred {
    pb: Problem,
    work: Work,
    x: Vec<f64>,
    row: Vec<f64>,
    cand: Vec<usize>,
    later: Vec<usize>,
    yielded: Vec<(usize, Vec<f64>)>,
    order_of: Vec<Vec<usize>>,
    f_of: Vec<f64>,
}

/// How [`Preferred::more_preferred_with`] may move vehicles.
#[derive(Debug, Clone, Copy, Default)]
pub struct MoveRules<'a> {
    /// A move that would raise the risk is still taken if the vehicles after the mover in the
    /// order, that share a risk point with it, can yield (each to its least-risk vertex given
    /// the others) so that the risk does not rise and every CE constraint still holds: the
    /// least-risk recommendation that is best in right-of-way order (`recommendation =
    /// "right-of-way"`).
    pub yields: bool,
    /// Per vehicle and trajectory, a tie-break among trajectories of equal `p0` and `s` (larger
    /// first; e.g. the progress along the path over the horizon, so that among equally long
    /// trajectories the one that moves first is taken).
    pub tiebreak: Option<&'a [Vec<f64>]>,
    /// How a move with yields is judged ([`YieldRisk`]).
    pub yield_risk: YieldRisk,
}

/// How [`Preferred::more_preferred_with`] judges the risk of a move with yields. Yields end on
/// floored vertices, where eq. (11)'s floor leaves `eps` on every trajectory a vehicle is not
/// recommended; the solver's mixed point can undercut that floor's risk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum YieldRisk {
    /// The whole objective may exceed the solver's by at most `eps` per vehicle.
    #[default]
    Whole,
    /// The objective without the floor's terms ([`Problem::objective_above_floor`]) must stay
    /// within the solver's whole objective; each dropped term is at most `|I| eps`.
    AboveFloor,
}

impl Preferred {
    /// Improve `p` (the solver's recommendation for `inst`, one row per vehicle) in place; see
    /// the module doc. `order` lists vehicle indices, first served first; vehicles missing from
    /// it are not moved. Fails only if `inst` is malformed or `p` does not fit it.
    pub fn more_preferred(&mut self, inst: &CeInstance, p: &mut [Vec<f64>], order: &[usize]) -> Result<PreferenceReport, CeError> {
        self.more_preferred_with(inst, p, order, &MoveRules::default())
    }

    /// [`Preferred::more_preferred`] with [`MoveRules`]: yields by the vehicles later in `order`
    /// and a tie-break among equally preferred trajectories.
    pub fn more_preferred_with(&mut self, inst: &CeInstance, p: &mut [Vec<f64>], order: &[usize], rules: &MoveRules<'_>) -> Result<PreferenceReport, CeError> {
        self.pb.compile_from(inst)?;
        let pb = &self.pb;
        if p.len() != pb.nv || (0..pb.nv).any(|i| p[i].len() != pb.off[i + 1] - pb.off[i]) {
            return Err(CeError::Invalid { field: "p".into(), reason: "does not match the instance's vehicles and libraries".into() });
        }
        self.x.clear();
        for row in p.iter() {
            self.x.extend_from_slice(row);
        }
        let x = &mut self.x;
        let w = &mut self.work;
        pb.prepare(x, w);
        let eff = |x: &[f64], i: usize| (pb.off[i]..pb.off[i + 1]).map(|g| x[g] * pb.p0[g].ln()).sum::<f64>();
        let total_eff = |x: &[f64]| (0..pb.nv).map(|i| eff(x, i)).sum::<f64>();
        let f0 = pb.objective_prepared(w);
        let cap = f0 + OBJ_TOL * f0.abs().max(1e-300);
        // Yields end on floored vertices, where eq. (11)'s floor leaves `eps` on every
        // trajectory a vehicle is not recommended ([`YieldRisk`]): `yield_risk(w)` is the risk
        // a move with yields is judged by, `cap_yield` its limit.
        let (cap_yield, above_floor) = match rules.yield_risk {
            YieldRisk::Whole => (cap + pb.eps * pb.nv as f64, false),
            YieldRisk::AboveFloor => (cap, true),
        };
        let yield_risk = |w: &Work| if above_floor { pb.objective_above_floor(w) } else { pb.objective_prepared(w) };
        let mut rep = PreferenceReport { utility_before: total_eff(x), objective_before: f0, ..Default::default() };
        // A vehicle's slack may be slightly negative on input (the solver accepts -SLACK_TOL):
        // a move must then not lower it further.
        let floor: Vec<f64> = (0..pb.nv).map(|i| pb.slack_prepared(i, x, w).min(0.0)).collect();
        let slack_ok = |i: usize, x: &[f64], w: &Work| pb.slack_prepared(i, x, w) >= floor[i];
        // Position of each vehicle in `order` (vehicles missing from it: after everyone, never
        // asked to yield) and each vehicle's trajectories, most preferred first (largest `p0`,
        // then `s`, then the tie-break, then the index).
        let mut pos = vec![usize::MAX; pb.nv];
        for (r, &i) in order.iter().enumerate() {
            if i < pb.nv {
                pos[i] = pos[i].min(r);
            }
        }
        self.order_of.resize_with(pb.nv, Vec::new);
        for i in 0..pb.nv {
            let lo = pb.off[i];
            let tie = |n: usize| rules.tiebreak.and_then(|t| t.get(i)).and_then(|r| r.get(n)).copied().unwrap_or(0.0);
            let o = &mut self.order_of[i];
            o.clear();
            o.extend(0..pb.off[i + 1] - lo);
            o.sort_by(|&a, &b| pb.p0[lo + b].total_cmp(&pb.p0[lo + a]).then(pb.s[lo + b].total_cmp(&pb.s[lo + a])).then(tie(b).total_cmp(&tie(a))).then(a.cmp(&b)));
        }
        let pos = &pos;
        // Some move was judged by `yield_risk` (the final check must judge the same way).
        let mut judged_with_yields = false;
        for _ in 0..MAX_PASSES {
            let mut moved = false;
            for &i in order.iter().filter(|&&i| i < pb.nv) {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                let k = hi - lo;
                if k < 2 {
                    continue;
                }
                let here = eff(x, i);
                self.cand.clear();
                self.cand.extend_from_slice(&self.order_of[i]);
                self.row.clear();
                self.row.extend_from_slice(&x[lo..hi]);
                let mut tries = 0;
                for &n in &self.cand {
                    let u = |g: usize| pb.p0[g].ln();
                    let vertex_u = pb.row_tot[i] * u(lo + n) - pb.eps * (0..k).map(|m| u(lo + n) - u(lo + m)).sum::<f64>();
                    if vertex_u <= here + 1e-12 * here.abs().max(1.0) {
                        break; // sorted by p0: no later candidate is more preferred
                    }
                    pb.set_pure(x, i, n);
                    pb.update_vehicle(i, x, w);
                    self.yielded.clear();
                    // Judged as a move with yields: its added risk is the later vehicles' to
                    // take, by yielding now or (above the floor) by being at their floor already.
                    let mut with_yields = false;
                    if rules.yields && tries < MAX_YIELD_TRIES && pb.objective_prepared(w) > cap {
                        tries += 1;
                        with_yields = above_floor;
                        // The move adds risk: let the vehicles after `i` in the order that share
                        // a risk point with it yield ([`yield_vertex`]), first in order first.
                        self.later.clear();
                        self.later.extend(neighbours(pb, i).filter(|&j| pos[j] > pos[i]));
                        self.later.sort_by_key(|&j| pos[j]);
                        self.later.dedup();
                        for &j in &self.later {
                            if yield_risk(w) <= cap {
                                break;
                            }
                            let (jlo, jhi) = (pb.off[j], pb.off[j + 1]);
                            with_yields = true;
                            self.yielded.push((j, x[jlo..jhi].to_vec()));
                            yield_vertex(pb, j, &self.order_of[j], cap_yield, &yield_risk, &slack_ok, x, w, &mut self.f_of);
                        }
                    }
                    let ok = if with_yields { yield_risk(w) <= cap_yield } else { pb.objective_prepared(w) <= cap }
                        && slack_ok(i, x, w)
                        && neighbours(pb, i).all(|j| slack_ok(j, x, w))
                        && self.yielded.iter().all(|(j, _)| slack_ok(*j, x, w) && neighbours(pb, *j).all(|q| slack_ok(q, x, w)));
                    if ok {
                        judged_with_yields |= with_yields;
                        rep.moves += 1;
                        rep.yields += self.yielded.len();
                        moved = true;
                        break;
                    }
                    for (j, row) in self.yielded.drain(..).rev() {
                        x[pb.off[j]..pb.off[j + 1]].copy_from_slice(&row);
                        pb.update_vehicle(j, x, w);
                    }
                    x[lo..hi].copy_from_slice(&self.row);
                    pb.update_vehicle(i, x, w);
                }
            }
            if !moved {
                break;
            }
        }
        // Final check on a fresh evaluation (no drift of the incremental one).
        pb.prepare(x, w);
        let f1 = pb.objective_prepared(w);
        let over = if judged_with_yields { yield_risk(w) > cap_yield } else { f1 > cap };
        if over || (0..pb.nv).any(|i| !slack_ok(i, x, w)) {
            // Never hand back something worse than the input: keep the solver's point.
            return Ok(PreferenceReport { moves: 0, yields: 0, utility_after: rep.utility_before, objective_after: f0, ..rep });
        }
        rep.utility_after = total_eff(x);
        rep.objective_after = f1;
        for (i, row) in p.iter_mut().enumerate() {
            row.copy_from_slice(&x[pb.off[i]..pb.off[i + 1]]);
        }
        Ok(rep)
    }
}

/// Put yielder `j` (`x` and `w` prepared) on the vertex it yields to: the first in `pref` (its
/// trajectories, most preferred first) that brings the risk (`risk`, [`YieldRisk`]) within
/// `cap` and keeps its CE constraint (early exit); else the most preferred within `eps` of its
/// least risk whose CE constraint holds; else its least-risk vertex. `f_of` is scratch storage.
#[allow(clippy::too_many_arguments)]
fn yield_vertex(pb: &Problem, j: usize, pref: &[usize], cap: f64, risk: &impl Fn(&Work) -> f64, slack_ok: &impl Fn(usize, &[f64], &Work) -> bool, x: &mut [f64], w: &mut Work, f_of: &mut Vec<f64>) {
    let put = |m: usize, x: &mut [f64], w: &mut Work| {
        pb.set_pure(x, j, m);
        pb.update_vehicle(j, x, w);
    };
    f_of.clear();
    for &m in pref {
        put(m, x, w);
        let f = risk(w);
        f_of.push(f);
        if f <= cap && slack_ok(j, x, w) {
            return;
        }
    }
    let f_min = f_of.iter().copied().fold(f64::INFINITY, f64::min);
    for (r, &m) in pref.iter().enumerate() {
        if f_of[r] <= f_min + pb.eps {
            put(m, x, w);
            if slack_ok(j, x, w) {
                return;
            }
        }
    }
    if let Some(r) = (0..f_of.len()).min_by(|&a, &b| f_of[a].total_cmp(&f_of[b])) {
        put(pref[r], x, w);
    }
}

/// The other vehicles that share a risk point with `i` (with repeats).
fn neighbours(pb: &Problem, i: usize) -> impl Iterator<Item = usize> + '_ {
    pb.vmem(i).iter().flat_map(move |&e| pb.rp_members(pb.mem_rp[e]).map(|b| pb.mem_vehicle[b])).filter(move |&j| j != i)
}

#[cfg(test)]
mod tests {
    use super::super::{CeMember, CeRiskPoint, CeVehicle};
    use super::*;

    fn veh(id: &str, p0: &[f64], s: &[f64]) -> CeVehicle { CeVehicle { id: id.into(), p0: p0.to_vec(), s: s.to_vec() } }

    fn inst(vehicles: Vec<CeVehicle>, risk_points: Vec<CeRiskPoint>) -> CeInstance {
        CeInstance { format: "ce-instance/1".into(), epsilon: 1e-4, d_tor: 2, vehicles, risk_points }
    }

    /// One risk point at cell `[0, 0, 1]` shared by vehicle 0's trajectory 0 (at grid distance
    /// `da`) and vehicle 1's trajectories `b` (at `db`).
    fn shared_cell(da: u32, b: Vec<usize>, db: u32) -> CeRiskPoint {
        CeRiskPoint { cell: [0, 0, 1], members: vec![CeMember { vehicle: 0, trajectories: vec![0], d: da }, CeMember { vehicle: 1, trajectories: b, d: db }] }
    }

    fn objective(inst: &CeInstance, p: &[Vec<f64>]) -> (f64, Vec<f64>) {
        let mut pb = Problem::default();
        pb.compile_from(inst).unwrap();
        let x: Vec<f64> = p.iter().flatten().copied().collect();
        let mut w = Work::default();
        let mut sl = Vec::new();
        let f = pb.eval(&x, &mut w, &mut sl);
        (f, sl)
    }

    #[test]
    fn a_vehicle_alone_goes_to_its_preferred_trajectory() {
        let i = inst(vec![veh("a", &[0.5, 0.3, 0.2], &[5.0, 4.0, 3.0])], vec![]);
        let mut p = vec![i.vehicles[0].p0.clone()];
        let r = Preferred::default().more_preferred(&i, &mut p, &[0]).unwrap();
        assert_eq!(r.moves, 1);
        assert!((p[0][0] - (1.0 - 2e-4)).abs() < 1e-12 && p[0][1] == 1e-4);
        assert!(r.utility_after > r.utility_before);
    }

    #[test]
    fn risk_never_rises_and_the_first_in_order_goes_first() {
        // Two vehicles whose fast trajectories (0) share a cell; both start at p0.
        let rp = shared_cell(1, vec![0], 1);
        let i = inst(vec![veh("a", &[0.6, 0.4], &[5.0, 3.0]), veh("b", &[0.6, 0.4], &[5.0, 3.0])], vec![rp]);
        // A least-risk recommendation: b goes first, a yields.
        let mut p = vec![vec![1e-4, 1.0 - 1e-4], vec![1.0 - 1e-4, 1e-4]];
        let (f0, sl0) = objective(&i, &p);
        let r = Preferred::default().more_preferred(&i, &mut p, &[0, 1]).unwrap();
        let (f1, sl) = objective(&i, &p);
        assert!(f1 <= f0 * (1.0 + 1e-12), "{f1} > {f0}");
        assert!(sl.iter().zip(&sl0).all(|(&g, &g0)| g >= g0.min(0.0)), "{sl:?} vs {sl0:?}");
        // a cannot take the fast trajectory without raising the risk: nothing moves.
        assert_eq!(r.moves, 0);
        assert_eq!(p[0][1], 1.0 - 1e-4);
    }

    #[test]
    fn with_yields_the_first_in_order_goes_first_and_the_risk_stays_at_the_floor() {
        // As above, but the later vehicle may yield: a takes the fast trajectory, b the slow one.
        let rp = shared_cell(1, vec![0], 1);
        // b loses little by yielding (s 5.0 vs 4.9), so yielding to a sure conflict is in its interest.
        let i = inst(vec![veh("a", &[0.6, 0.4], &[5.0, 3.0]), veh("b", &[0.6, 0.4], &[5.0, 4.9])], vec![rp]);
        let mut p = vec![vec![1e-4, 1.0 - 1e-4], vec![1.0 - 1e-4, 1e-4]];
        let (f0, sl0) = objective(&i, &p);
        let rules = MoveRules { yields: true, ..MoveRules::default() };
        let r = Preferred::default().more_preferred_with(&i, &mut p, &[0, 1], &rules).unwrap();
        let (f1, sl) = objective(&i, &p);
        assert_eq!((r.moves, r.yields), (1, 1), "{r:?}");
        assert_eq!(p[0][0], 1.0 - 1e-4, "a goes first: {p:?}");
        assert_eq!(p[1][1], 1.0 - 1e-4, "b yields: {p:?}");
        // The risk is the floor's (eps on the other's conflicting trajectory), within eps per vehicle.
        assert!(f1 <= f0 + 2.0 * 1e-4, "{f1} vs {f0}");
        assert!(sl.iter().zip(&sl0).all(|(&g, &g0)| g >= g0.min(0.0)), "{sl:?} vs {sl0:?}");
        // In the other order b keeps going first.
        let mut q = vec![vec![1e-4, 1.0 - 1e-4], vec![1.0 - 1e-4, 1e-4]];
        let r = Preferred::default().more_preferred_with(&i, &mut q, &[1, 0], &rules).unwrap();
        assert_eq!(r.yields, 0);
        assert_eq!(q[1][0], 1.0 - 1e-4);
    }

    #[test]
    fn a_yield_that_breaks_the_yielders_ce_constraint_is_not_taken() {
        // b's slow trajectory is far worse for it (s = -50) than the small risk it would avoid:
        // it would deviate, so a's move with b yielding is not a CE and nothing moves.
        let rp = shared_cell(1, vec![0], 1);
        let i = inst(vec![veh("a", &[0.6, 0.4], &[5.0, 3.0]), veh("b", &[0.999, 0.001], &[5.0, -50.0])], vec![rp]);
        let mut p = vec![vec![1e-4, 1.0 - 1e-4], vec![1.0 - 1e-4, 1e-4]];
        let before = p.clone();
        let (_, sl0) = objective(&i, &p);
        let r = Preferred::default().more_preferred_with(&i, &mut p, &[0, 1], &MoveRules { yields: true, ..MoveRules::default() }).unwrap();
        let (_, sl) = objective(&i, &p);
        assert!(sl.iter().zip(&sl0).all(|(&g, &g0)| g >= g0.min(0.0)), "{sl:?} vs {sl0:?}");
        if r.yields == 0 {
            assert_eq!(p, before);
        }
    }

    #[test]
    fn above_floor_takes_a_yield_whose_only_risk_is_the_floor() {
        // b has 12 trajectories, 11 of them through the risk point (d = 3 > d_tor: yielding is
        // in its interest). Yielding to its slow one leaves eps on each of the 11: a floor risk of
        // about 11 eps, more than the `eps` per vehicle that `whole` allows.
        let rp = shared_cell(3, (0..11).collect(), 3);
        let mut s_b = vec![5.0; 12];
        s_b[11] = 4.9;
        let i = inst(vec![veh("a", &[0.6, 0.4], &[5.0, 3.0]), veh("b", &[1.0 / 12.0; 12], &s_b)], vec![rp]);
        let start = || {
            let mut b = vec![1e-4; 12];
            b[0] = 1.0 - 11e-4;
            vec![vec![1e-4, 1.0 - 1e-4], b]
        };
        let (f0, _) = objective(&i, &start());
        let whole = MoveRules { yields: true, ..MoveRules::default() };
        let mut p = start();
        let r = Preferred::default().more_preferred_with(&i, &mut p, &[0, 1], &whole).unwrap();
        assert_eq!(r.yields, 0, "whole: {r:?}");
        assert_eq!(p, start());
        let floor = MoveRules { yields: true, yield_risk: YieldRisk::AboveFloor, ..MoveRules::default() };
        let mut p = start();
        let r = Preferred::default().more_preferred_with(&i, &mut p, &[0, 1], &floor).unwrap();
        assert_eq!((r.moves, r.yields), (1, 1), "above-floor: {r:?}");
        assert_eq!(p[0][0], 1.0 - 1e-4, "a goes first: {p:?}");
        assert_eq!(p[1][11], 1.0 - 11e-4, "b yields: {p:?}");
        let (f1, sl) = objective(&i, &p);
        assert!(sl.iter().all(|&g| g >= 0.0), "CE holds: {sl:?}");
        // The whole objective is the floor's: at most |I| eps above the solver's.
        assert!(f1 > f0 + 2e-4 && f1 <= f0 + 11e-4 + 1e-12, "{f1} vs {f0}");
        let mut pb = Problem::default();
        pb.compile_from(&i).unwrap();
        let mut w = Work::default();
        pb.prepare(&p.iter().flatten().copied().collect::<Vec<_>>(), &mut w);
        assert_eq!(pb.objective_above_floor(&w), 0.0);
    }

    #[test]
    fn above_floor_takes_a_move_whose_later_vehicle_is_at_its_floor_already() {
        // The solver's least-risk point has both vehicles off the shared cell: a on its slow
        // trajectory, b on its trajectory 1 (eps left on 0, the one through the cell). a going
        // fast adds only terms in which b is at its floor, so nobody needs to yield; the move was
        // refused (judged by the whole objective because no yield was pushed) on
        // `var-lab-11-2`, where the nearer car then crawled behind the farther one.
        let rp = shared_cell(3, vec![0], 5);
        let i = inst(vec![veh("a", &[0.6, 0.4], &[5.0, 3.0]), veh("b", &[0.7, 0.3], &[5.0, 4.0])], vec![rp]);
        let start = || vec![vec![1e-4, 1.0 - 1e-4], vec![1e-4, 1.0 - 1e-4]];
        let floor = MoveRules { yields: true, yield_risk: YieldRisk::AboveFloor, ..MoveRules::default() };
        let mut p = start();
        let r = Preferred::default().more_preferred_with(&i, &mut p, &[0, 1], &floor).unwrap();
        assert_eq!((r.moves, r.yields), (1, 0), "above-floor: {r:?}");
        assert_eq!(p[0][0], 1.0 - 1e-4, "a goes first: {p:?}");
        assert_eq!(p[1], start()[1], "b stays off the cell: {p:?}");
        let (_, sl) = objective(&i, &p);
        assert!(sl.iter().all(|&g| g >= 0.0), "CE holds: {sl:?}");
        // `whole` takes it too (b "yields" to where it is; the risk rises by about eps).
        let whole = MoveRules { yields: true, ..MoveRules::default() };
        let mut q = start();
        let r = Preferred::default().more_preferred_with(&i, &mut q, &[0, 1], &whole).unwrap();
        assert_eq!((r.moves, q), (1, p), "whole: {r:?}");
    }

    #[test]
    fn a_mismatched_recommendation_is_refused() {
        let i = inst(vec![veh("a", &[0.5, 0.5], &[1.0, 0.0])], vec![]);
        let mut p = vec![vec![1.0]];
        assert!(Preferred::default().more_preferred(&i, &mut p, &[0]).is_err());
    }
}
