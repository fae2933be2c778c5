//! Local search over pure(-ish) profiles that keeps CE feasibility (regime of slack CE
//! constraints). A move puts one vehicle (or two vehicles sharing a risk point) on a vertex of its
//! floored simplex (`1 - (k-1) eps` on one trajectory); a move is taken only if it lowers the
//! objective and every CE slack stays `>= -FEAS_TOL`.
//!
//! Evaluation is incremental: the search keeps the member sums, risk-point products, rests and
//! CE slacks of the current point, and a move of vehicle `i` only recomputes the terms of `i`'s
//! risk points and the slacks of the vehicles that share one with `i` (bit-identical to a full
//! re-evaluation, so the search takes the same path as one that re-evaluates everything).

use super::problem::{Problem, Work};

/// Feasibility tolerance used inside the search (well inside the format's -1e-7).
pub const FEAS_TOL: f64 = 1e-10;

/// Storage of the pure search, reused between solves.
#[derive(Debug, Clone, Default)]
pub struct PureSearch {
    /// Member sums, products and rests at the current point.
    work: Work,
    /// CE slacks at the current point.
    slack: Vec<f64>,
    /// Objective at the current point, valid unless `f_stale` (a move marks it stale; it is
    /// summed when read, so a move that is undone right away costs no objective sum).
    f: f64,
    f_stale: bool,
    /// `nb_start[i]..nb_start[i+1]` index `nb`: vehicle `i` and the vehicles sharing a risk
    /// point with it (whose slacks a move of `i` changes).
    nb_start: Vec<usize>,
    nb: Vec<usize>,
    mark: Vec<usize>,
    /// Vehicles whose slack is stale (`slack` is updated lazily, when feasibility is asked).
    dirty: Vec<bool>,
    dirty_list: Vec<usize>,
    /// `Problem::own(i, x)` per vehicle at the current point, valid where `own_ok`.
    own: Vec<f64>,
    own_ok: Vec<bool>,
    x_pair: Vec<f64>,
    delta: Vec<f64>,
    cand: Vec<usize>,
    x_try: Vec<f64>,
    /// `pair_moves`: per vehicle `j`, whether the pair with the current `i` was tried, and the
    /// evaluations each of its `k_i` trials cost (`pair_cost[j * k_i + n]`).
    pair_tried: Vec<bool>,
    pair_cost: Vec<u64>,
    /// Moves evaluated in the last runs (for the iteration count).
    pub evaluations: u64,
    /// The searches stop (returning their current, feasible point) once `evaluations` reaches
    /// this (the solver's work budget; `u64::MAX`: none). Set after [`PureSearch::bind`].
    pub limit: u64,
}

impl PureSearch {
    /// Feasible at `x` (all slacks `>= -FEAS_TOL`)? Also returns the objective. Makes `x` the
    /// current point of the search.
    pub fn check(&mut self, pb: &Problem, x: &[f64]) -> (bool, f64) {
        self.evaluations += 1;
        self.load(pb, x);
        let ok = self.feasible(pb, x);
        (ok, self.f(pb))
    }

    /// Full evaluation at `x`.
    fn load(&mut self, pb: &Problem, x: &[f64]) {
        self.f = pb.eval(x, &mut self.work, &mut self.slack);
        self.f_stale = false;
        self.dirty.clear();
        self.dirty.resize(pb.nv, false);
        self.dirty_list.clear();
        self.own_ok.clear();
        self.own_ok.resize(pb.nv, false);
        self.own.resize(pb.nv, 0.0);
    }

    /// The evaluation limit is reached: searches return their current point.
    #[inline]
    pub fn spent(&self) -> bool {
        self.evaluations >= self.limit
    }

    /// Prepare for searches on `pb` (call once per problem, before any other method). Resets the
    /// evaluation count and lifts the limit.
    pub fn bind(&mut self, pb: &Problem) {
        self.evaluations = 0;
        self.limit = u64::MAX;
        self.nb_start.clear();
        self.nb.clear();
        self.mark.clear();
        self.mark.resize(pb.nv, usize::MAX);
        self.nb_start.push(0);
        for i in 0..pb.nv {
            self.mark[i] = i;
            self.nb.push(i);
            for &e in pb.vmem(i) {
                for b in pb.rp_members(pb.mem_rp[e]) {
                    let j = pb.mem_vehicle[b];
                    if self.mark[j] != i {
                        self.mark[j] = i;
                        self.nb.push(j);
                    }
                }
            }
            self.nb_start.push(self.nb.len());
        }
    }

    /// Vehicle `i`'s row of `x` changed: update the current point's terms (slacks lazily).
    fn moved(&mut self, pb: &Problem, x: &[f64], i: usize) {
        pb.update_vehicle(i, x, &mut self.work);
        self.own_ok[i] = false;
        for &j in &self.nb[self.nb_start[i]..self.nb_start[i + 1]] {
            if !self.dirty[j] {
                self.dirty[j] = true;
                self.dirty_list.push(j);
            }
        }
        self.f_stale = true;
    }

    /// Objective at the current point.
    #[inline]
    fn f(&mut self, pb: &Problem) -> f64 {
        if self.f_stale {
            self.f = pb.objective_prepared(&self.work);
            self.f_stale = false;
        }
        self.f
    }

    /// All slacks of the current point `x` `>= -FEAS_TOL`?
    fn feasible(&mut self, pb: &Problem, x: &[f64]) -> bool {
        for &j in &self.dirty_list {
            if !self.own_ok[j] {
                self.own[j] = pb.own(j, x);
                self.own_ok[j] = true;
            }
            self.slack[j] = pb.slack_with_own(j, self.own[j], &self.work);
            self.dirty[j] = false;
        }
        self.dirty_list.clear();
        self.slack.iter().all(|&g| g >= -FEAS_TOL)
    }

    /// Evaluate the current point after a move of vehicle `i` (one evaluation).
    fn check_moved(&mut self, pb: &Problem, x: &[f64], i: usize) -> (bool, f64) {
        self.evaluations += 1;
        self.moved(pb, x, i);
        let ok = self.feasible(pb, x);
        (ok, self.f(pb))
    }

    /// Objective changes of putting vehicle `i` on each of its vertices (after `prepare`
    /// of `self.work` at the current point), into `self.delta`.
    fn vertex_deltas(&mut self, pb: &Problem, i: usize) {
        let k = pb.off[i + 1] - pb.off[i];
        let big = pb.row_tot[i] - k as f64 * pb.eps;
        self.delta.clear();
        self.delta.resize(k, 0.0);
        let mut base = 0.0;
        for &e in pb.vmem(i) {
            let r = self.work.rest[e];
            let tr = pb.tr(e);
            base += (pb.mem_c[e] + tr.len() as f64 * pb.eps - self.work.psum[e]) * r;
            for &g in tr {
                self.delta[g - pb.off[i]] += big * r;
            }
        }
        for d in &mut self.delta {
            *d += base;
        }
    }

    /// Coordinate descent over vertices from the feasible point `x` (modified in place), vehicles
    /// visited in `order`; then pair moves within the budget. Returns the objective at `x`.
    pub fn descend(&mut self, pb: &Problem, x: &mut Vec<f64>, order: &[usize], pair_budget: usize) -> f64 {
        let (_, mut f) = self.check(pb, x);
        for _sweep in 0..100 {
            let mut improved = false;
            for &i in order {
                if self.spent() {
                    return f;
                }
                if self.single_move(pb, x, i, &mut f) {
                    improved = true;
                }
            }
            if !improved && pair_budget > 0 {
                improved = self.pair_moves(pb, x, order, &mut f, pair_budget);
            }
            if !improved {
                break;
            }
        }
        f
    }

    /// Greedy construction: starting from `x`, vehicles in `order` each jump to the vertex with
    /// the lowest objective given the others' current rows (ties: higher `p0`). No feasibility
    /// check; the caller verifies the result.
    pub fn greedy_profile(&mut self, pb: &Problem, x: &mut [f64], order: &[usize]) {
        self.evaluations += 1;
        self.load(pb, x);
        for &i in order {
            self.vertex_deltas(pb, i);
            let lo = pb.off[i];
            let mut best = 0usize;
            for n in 1..self.delta.len() {
                let (d, db) = (self.delta[n], self.delta[best]);
                if d < db - 1e-15 || (d <= db + 1e-15 && pb.p0[lo + n] > pb.p0[lo + best]) {
                    best = n;
                }
            }
            pb.set_pure(x, i, best);
            self.moved(pb, x, i);
        }
    }

    /// Partial vertex moves from the feasible point `x` (modified in place): a vehicle moves
    /// part of the way towards one of its vertices, `x_i + t (v - x_i)`, the largest `t` that
    /// keeps every CE slack `>= 0`. Along such a line the objective and the other vehicles'
    /// slacks are linear in `t` (every risk point holds the mover once), so their limits come
    /// from the slacks at `t = 0` and `t = 1` in closed form; the mover's own slack is convex
    /// in `t` (its entropy term plus a linear risk part), and its boundary is found by bisection
    /// on that one-vehicle function (`O(k)` per step, no re-evaluation of the neighbours). One
    /// line costs two evaluations of the search, whatever the number of vehicles. This is where
    /// the slack regime's optima sit when a full vertex move would break the mover's own CE
    /// constraint. Per vehicle the `cands` best vertices are tried and the largest decrease is
    /// taken; at most `sweeps` sweeps over `order`. Returns the objective at `x`.
    pub fn line_descend(&mut self, pb: &Problem, x: &mut [f64], order: &[usize], cands: usize, sweeps: usize) -> f64 {
        let (_, mut f) = self.check(pb, x);
        let mut s0: Vec<f64> = Vec::new();
        for _ in 0..sweeps {
            let f_start = f;
            for &i in order {
                if self.spent() {
                    return f;
                }
                self.vertex_deltas(pb, i);
                let thr = -1e-13 * f.abs().max(1e-12);
                self.cand.clear();
                self.cand.extend((0..self.delta.len()).filter(|&n| self.delta[n] < thr));
                let delta = std::mem::take(&mut self.delta);
                self.cand.sort_by(|&a, &b| delta[a].total_cmp(&delta[b]).then(a.cmp(&b)));
                self.cand.truncate(cands);
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                self.x_try.clear();
                self.x_try.extend_from_slice(&x[lo..hi]);
                let big = pb.row_tot[i] - (hi - lo - 1) as f64 * pb.eps;
                // Slacks of the vehicles a move of `i` changes, at t = 0 (the current point).
                self.feasible(pb, x);
                let (nb_lo, nb_hi) = (self.nb_start[i], self.nb_start[i + 1]);
                s0.clear();
                s0.extend(self.nb[nb_lo..nb_hi].iter().map(|&j| self.slack[j]));
                let own_t0 = self.own_line(pb, i, 0, 0.0, big);
                // Best (t, candidate) by predicted decrease t * delta_n.
                let mut best: Option<(f64, usize)> = None;
                let cand = std::mem::take(&mut self.cand);
                for &n in &cand {
                    self.set_line(pb, x, i, n, 1.0, big);
                    self.evaluations += 1;
                    self.feasible(pb, x);
                    // Linear limits of the other vehicles.
                    let mut tmax = 1.0f64;
                    let mut own_s = (0.0, 0.0);
                    for (q, &j) in self.nb[nb_lo..nb_hi].iter().enumerate() {
                        let (a, b) = (s0[q].max(0.0), self.slack[j]);
                        if j == i {
                            own_s = (s0[q], b);
                        } else if b < 0.0 {
                            tmax = tmax.min(a / (a - b));
                        }
                    }
                    // The mover's own slack: g(t) = own(t) - own0 + r0 + t (r1 - r0).
                    let own_t1 = self.own_line(pb, i, n, 1.0, big);
                    let (r0, r1) = (own_s.0 - own_t0, own_s.1 - own_t1);
                    let g = |me: &Self, t: f64| me.own_line(pb, i, n, t, big) + r0 + t * (r1 - r0);
                    let t = if g(self, tmax) >= 0.0 {
                        tmax
                    } else {
                        let (mut tlo, mut thi) = (0.0f64, tmax);
                        for _ in 0..50 {
                            let tm = 0.5 * (tlo + thi);
                            if g(self, tm) >= 0.0 {
                                tlo = tm;
                            } else {
                                thi = tm;
                            }
                        }
                        tlo
                    };
                    if t > 0.0 && best.is_none_or(|(tb, nb)| t * delta[n] < tb * delta[nb]) {
                        best = Some((t, n));
                    }
                }
                self.cand = cand;
                x[lo..hi].copy_from_slice(&self.x_try);
                self.moved(pb, x, i);
                if let Some((t, n)) = best {
                    self.set_line(pb, x, i, n, t, big);
                    self.evaluations += 1;
                    if self.feasible(pb, x) && self.f(pb) < f - 1e-15 {
                        f = self.f(pb);
                    } else {
                        x[lo..hi].copy_from_slice(&self.x_try);
                        self.moved(pb, x, i);
                    }
                }
                self.delta = delta;
            }
            if !(f < f_start - 1e-12 * f_start.abs()) {
                break;
            }
        }
        f
    }

    /// `Problem::own(i, .)` of vehicle `i`'s row at `x_try + t (vertex n - x_try)`.
    fn own_line(&self, pb: &Problem, i: usize, n: usize, t: f64, big: f64) -> f64 {
        let lo = pb.off[i];
        let mut u = 0.0;
        for (g, &q0) in (lo..pb.off[i + 1]).zip(&self.x_try) {
            let v = if g == lo + n { big } else { pb.eps };
            let q = q0 + t * (v - q0);
            u += if q > 0.0 { q * q.ln() } else { 0.0 } + q * pb.s[g];
        }
        u
    }

    /// Vehicle `i`'s row at `x_try + t (vertex n - x_try)` (the vertex's big entry is `big`).
    fn set_line(&mut self, pb: &Problem, x: &mut [f64], i: usize, n: usize, t: f64, big: f64) {
        let lo = pb.off[i];
        for (g, &q) in (lo..pb.off[i + 1]).zip(&self.x_try) {
            let v = if g == lo + n { big } else { pb.eps };
            x[g] = q + t * (v - q);
        }
        self.moved(pb, x, i);
    }

    fn single_move(&mut self, pb: &Problem, x: &mut [f64], i: usize, f: &mut f64) -> bool {
        self.single_move_any(pb, x, i, f, false)
    }

    /// Move vehicle `i` to the best vertex that keeps feasibility and lowers the objective (below
    /// `*f`, or just below the current point's objective if `from_current`). `x` must be the
    /// current point of the search.
    fn single_move_any(&mut self, pb: &Problem, x: &mut [f64], i: usize, f: &mut f64, from_current: bool) -> bool {
        self.vertex_deltas(pb, i);
        let thr = -1e-13 * f.abs().max(1e-12);
        let accept = if from_current { self.f(pb) } else { *f };
        self.cand.clear();
        self.cand.extend((0..self.delta.len()).filter(|&n| self.delta[n] < thr));
        let delta = std::mem::take(&mut self.delta);
        self.cand.sort_by(|&a, &b| delta[a].total_cmp(&delta[b]).then(a.cmp(&b)));
        self.delta = delta;
        let lo = pb.off[i];
        let hi = pb.off[i + 1];
        self.x_try.clear();
        self.x_try.extend_from_slice(&x[lo..hi]);
        let cand = std::mem::take(&mut self.cand);
        let mut moved = false;
        for &n in &cand {
            if self.spent() {
                break;
            }
            pb.set_pure(x, i, n);
            let (ok, fnew) = self.check_moved(pb, x, i);
            if ok && fnew < accept - 1e-15 {
                *f = fnew;
                moved = true;
                break;
            }
            x[lo..hi].copy_from_slice(&self.x_try);
            self.moved(pb, x, i);
        }
        self.cand = cand;
        moved
    }

    fn pair_moves(&mut self, pb: &Problem, x: &mut [f64], order: &[usize], f: &mut f64, budget: usize) -> bool {
        let mut spent = 0usize;
        for &i in order {
            let (lo, hi) = (pb.off[i], pb.off[i + 1]);
            let ki = hi - lo;
            self.pair_tried.clear();
            self.pair_tried.resize(pb.nv, false);
            self.pair_cost.resize(pb.nv * ki, 0);
            // Each pair is met once per risk point the two share. Its trials undo their moves
            // when they fail, so a second meeting would repeat them exactly: it is charged their
            // budget (the pair budget and the evaluations, as if run) instead of running them —
            // unless the work budget would run out within a trial, which then runs for real
            // (it stops where the budget ends, as the repeat did).
            for &e in pb.vmem(i) {
                for b in pb.rp_members(pb.mem_rp[e]) {
                    let j = pb.mem_vehicle[b];
                    if j <= i {
                        continue;
                    }
                    let mut from = 0;
                    if self.pair_tried[j] {
                        while from < ki && self.evaluations.saturating_add(self.pair_cost[j * ki + from]) <= self.limit {
                            spent += 1;
                            if spent > budget || self.spent() {
                                return false;
                            }
                            self.evaluations += self.pair_cost[j * ki + from];
                            from += 1;
                        }
                        if from == ki {
                            continue;
                        }
                    }
                    self.pair_tried[j] = true;
                    if self.try_pair(pb, x, i, j, from, f, budget, &mut spent) {
                        return true;
                    }
                    if spent > budget || self.spent() {
                        return false;
                    }
                }
            }
        }
        false
    }

    /// The trials `from..k_i` of `pair_moves` for the pair `(i, j)`: `i` to each of its vertices,
    /// then `j`'s best single move; true (and the move kept) at the first that lowers `f` and
    /// stays feasible. Records each trial's evaluations in `pair_cost`; `spent` counts the trials.
    #[allow(clippy::too_many_arguments)]
    fn try_pair(&mut self, pb: &Problem, x: &mut [f64], i: usize, j: usize, from: usize, f: &mut f64, budget: usize, spent: &mut usize) -> bool {
        let (lo, hi) = (pb.off[i], pb.off[i + 1]);
        let (lj, hj) = (pb.off[j], pb.off[j + 1]);
        let ki = hi - lo;
        self.x_pair.clear();
        self.x_pair.extend_from_slice(&x[lo..hi]);
        self.x_pair.extend_from_slice(&x[lj..hj]);
        for n in from..ki {
            *spent += 1;
            if *spent > budget || self.spent() {
                return false;
            }
            let before = self.evaluations;
            pb.set_pure(x, i, n);
            self.moved(pb, x, i);
            let mut fj = *f;
            if self.single_move_any(pb, x, j, &mut fj, true) {
                let ok = self.feasible(pb, x);
                let fnew = self.f(pb);
                self.evaluations += 1;
                if ok && fnew < *f - 1e-15 {
                    *f = fnew;
                    return true;
                }
            }
            x[lo..hi].copy_from_slice(&self.x_pair[..ki]);
            x[lj..hj].copy_from_slice(&self.x_pair[ki..]);
            self.moved(pb, x, i);
            self.moved(pb, x, j);
            self.pair_cost[j * ki + n] = self.evaluations - before;
        }
        false
    }
}
