//! The CE solver: pure-profile search, interior-point polish, verification and fallback.

use super::bound::{Certificate, VertexBound};
use super::ipm::{Ipm, IpmOptions};
use super::problem::{CeError, Problem, Work};
use super::pure::PureSearch;
use super::{CeInstance, CeSolution, CeStatus};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Relative margin above the incumbent objective from which an interior-point polish is stopped
/// once its barrier parameter reaches [`super::ipm::STOP_MU`] (dimensionless).
const STOP_MARGIN: f64 = 0.01;

/// Final acceptance tolerance on the simplex and the floor (format doc).
pub const SIMPLEX_TOL: f64 = 1e-9;
/// Final acceptance tolerance on the CE slack (format doc).
pub const SLACK_TOL: f64 = 1e-7;

/// Options of [`CeSolver`].
#[derive(Debug, Clone, Copy)]
pub struct CeOptions {
    /// Number of extra random priority orders for the pure-profile search (besides the
    /// structured ones).
    pub random_orders: usize,
    /// Budget of pair moves (candidate evaluations) per descent.
    pub pair_budget: usize,
    /// Run the interior-point method (from `p0` and from the pure-profile result).
    pub use_ipm: bool,
    /// Interior-point options.
    pub ipm: IpmOptions,
    /// Largest number of variables for the (dense) interior-point method; larger instances use
    /// the pure-profile search only.
    pub ipm_max_dim: usize,
    /// Iteration cap of the interior-point polish started from the pure-profile result.
    pub polish_max_iter: usize,
    /// Budget of interior-point iterations per solve, shared by all runs and components (for a
    /// real-time closed loop); when it runs out the remaining runs are cut or skipped and the
    /// status is `feasible` unless a local optimum was certified. `usize::MAX`: no budget.
    pub ipm_iteration_budget: usize,
    /// Extra interior-point polishes from the next-best distinct pure-profile local minima
    /// (other basins than the best pure profile's; the binding regime needs them on large
    /// instances).
    pub extra_polish: usize,
    /// The extra polishes ([`CeOptions::extra_polish`]) start from `a p0 + (1 - a) x` for a
    /// pure-profile local minimum `x` and this `a` in `[0, 1)`, not from `x` itself: a pure
    /// profile sits on the floor of every trajectory but one, the worst start for an
    /// interior-point method (the first barrier stages spend their iterations pulling it off the
    /// boundary, and from there it tends to slide back into the pure profile's own basin), while
    /// a small step towards the preferences `p0` keeps the basin's orientation and starts
    /// interior. On `metres_n16_k34` this reaches 16.679 (against 16.716 from the pure profiles
    /// and Ipopt's 16.701). 0: the pure profiles themselves (the solver before this option).
    pub polish_mix: f64,
    /// [`IpmOptions::own_curvature`] of the interior-point runs from `p0` (the polishes use
    /// `ipm.own_curvature`, by default the exact Hessian). Default 0: the Newton matrix without
    /// the CE constraints' reverse-convex entropy curvature, which from `p0` takes about a third
    /// fewer iterations (63 -> 40 on `metres_n32_k13`, 56 -> 37 on `metres_n16_k34`) and on the
    /// dense instances reaches the same or a lower local optimum; 1: the exact Hessian (the
    /// solver before this option).
    pub p0_own_curvature: f64,
    /// Partial vertex moves after the pure-profile search: per vehicle, this many best vertices
    /// are tried as directions ([`PureSearch::line_descend`]); 0 disables them.
    pub line_candidates: usize,
    /// Skip the interior-point phase when the pure-profile result is certified within this
    /// fraction of the objective at `p0` of the global minimum (by the floor lower bound
    /// [`Problem::objective_lower_bound`]): the remaining risk is then negligible. Dimensionless;
    /// 0 disables the skip.
    pub skip_gap: f64,
    /// Node limit of the vertex certificate ([`VertexBound::certify`]): when the floor bound
    /// does not certify the pure-profile result, a branch and bound over the vertices of the
    /// product of simplices checks that none lies below it (the objective's minimum without the
    /// CE constraints sits at such a vertex); if none does, the result is a global minimum and
    /// the interior-point phase is skipped. Each node counts one evaluation against
    /// [`CeOptions::work_budget`]. 0 disables the certificate.
    pub certify_nodes: u64,
    /// Work budget of one solve, in evaluations (anytime mode; `u64::MAX`: none): one
    /// evaluation is one candidate point of the pure-profile search, one interior-point
    /// iteration counts [`ipm_iteration_cost`] evaluations. Deterministic (never wall-clock):
    /// when it runs out, the remaining phases are cut or skipped and the best verified point
    /// found so far is returned (never worse than `p0`, never infeasible) with status
    /// [`CeStatus::Budget`]. Shared by the components in proportion to their reduced size.
    pub work_budget: u64,
}

/// Evaluations one interior-point iteration counts against [`CeOptions::work_budget`] on a
/// problem of `dim` variables and `nv` vehicles: `1 + d^3 / 6000` with `d = dim - nv` the size
/// of its factorised null-space matrix (the factorisation's `d^3 / 3` flops against the ~2000
/// of one pure-search evaluation on the dense instances).
pub fn ipm_iteration_cost(dim: usize, nv: usize) -> u64 {
    let d = dim.saturating_sub(nv) as u64;
    1 + d * d * d / 6000
}

impl Default for CeOptions {
    fn default() -> Self {
        Self { random_orders: 2, pair_budget: 400, use_ipm: true, ipm: IpmOptions::default(), ipm_max_dim: 160, polish_max_iter: 60, ipm_iteration_budget: usize::MAX, extra_polish: 3, polish_mix: 0.1, p0_own_curvature: 0.0, line_candidates: 3, skip_gap: 1e-3, certify_nodes: 4096, work_budget: u64::MAX }
    }
}

impl CeOptions {
    fn validate(&self) -> Result<(), CeError> {
        if !(self.ipm.tol > 0.0 && self.ipm.tol < 1.0) {
            return Err(CeError::Option { option: "ipm.tol", reason: format!("{}, expected in (0, 1)", self.ipm.tol) });
        }
        if !(self.skip_gap >= 0.0 && self.skip_gap.is_finite()) {
            return Err(CeError::Option { option: "skip_gap", reason: format!("{}, expected a finite number >= 0", self.skip_gap) });
        }
        if self.work_budget == 0 {
            return Err(CeError::Option { option: "work_budget", reason: "0, expected at least 1 evaluation (u64::MAX: no budget)".into() });
        }
        if !(self.polish_mix >= 0.0 && self.polish_mix < 1.0) {
            return Err(CeError::Option { option: "polish_mix", reason: format!("{}, expected in [0, 1)", self.polish_mix) });
        }
        for (option, c) in [("p0_own_curvature", self.p0_own_curvature), ("ipm.own_curvature", self.ipm.own_curvature)] {
            if !(0.0..=1.0).contains(&c) {
                return Err(CeError::Option { option, reason: format!("{c}, expected in [0, 1]") });
            }
        }
        if !(self.ipm.mu0 > 0.0 && self.ipm.mu0.is_finite()) {
            return Err(CeError::Option { option: "ipm.mu0", reason: format!("{}, expected > 0", self.ipm.mu0) });
        }
        Ok(())
    }
}

/// Scratch storage of the solver, reused between solves.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// Interior-point iterations left in this solve.
    ipm_left: usize,
    work: Work,
    pure: PureSearch,
    vertex: VertexBound,
    ipm: Ipm,
    slack: Vec<f64>,
    best: Vec<f64>,
    cur: Vec<f64>,
    ipm_traces: Vec<Vec<[f64; 5]>>,
}

/// What [`solve_core`] reached on one (reduced) problem; the point is `sc.best`.
struct CoreOut {
    /// A verified point better than the problem's `p0` was found.
    improved: bool,
    /// That point is a local optimum (KKT or pure-profile local minimum).
    optimal: bool,
    iterations: u64,
    /// Work spent against the budget, in evaluations.
    used: u64,
    /// The work budget cut or skipped a phase.
    exhausted: bool,
}

/// Pure-profile search, interior point and vertex rounding on one problem; the best verified
/// point (at worst `pb.p0`) is left in `sc.best`.
/// `allot` is this problem's share of the work budget, in evaluations.
fn solve_core(opt: &CeOptions, pb: &Problem, warm: Option<&[f64]>, allot: u64, sc: &mut Scratch) -> CoreOut {
        let n = pb.dim();
        sc.pure.bind(pb);
        sc.pure.limit = allot;
        let ipm_cost = ipm_iteration_cost(n, pb.nv);
        let mut ipm_used: u64 = 0;
        let mut exhausted = false;
        sc.ipm_traces.clear();
        let f0 = pb.eval(&pb.p0, &mut sc.work, &mut sc.slack);
        let mut best_f = f0;
        sc.best.clear();
        sc.best.extend_from_slice(&pb.p0);
        let mut iterations: u64 = 0;
        let mut best_is_kkt = false;

        // Warm start (already mapped to this problem).
        if let Some(ws) = warm {
            if ws.len() == n {
                sc.cur.clear();
                sc.cur.extend_from_slice(ws);
                project(pb, &mut sc.cur);
                if let Some(f) = verify(pb, &sc.cur, &mut sc.work, &mut sc.slack) {
                    if f < best_f {
                        best_f = f;
                        sc.best.copy_from_slice(&sc.cur);
                    }
                }
            }
        }

        // 1. Pure-profile local search from several structure-aware starts.
        let mut orders: Vec<Vec<usize>> = Vec::new();
        let ident: Vec<usize> = (0..pb.nv).collect();
        orders.push(ident.clone());
        orders.push(ident.iter().rev().cloned().collect());
        let mut by_deg = ident.clone();
        by_deg.sort_by_key(|&i| (std::cmp::Reverse(pb.vmem(i).len()), i));
        orders.push(by_deg.clone());
        orders.push(by_deg.iter().rev().cloned().collect());
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_ce00 ^ (pb.nv as u64) << 20 ^ n as u64);
        for _ in 0..opt.random_orders {
            let mut o = ident.clone();
            o.shuffle(&mut rng);
            orders.push(o);
        }
        orders.dedup();
        let mut pure_best = f64::INFINITY;
        let mut pure_x: Vec<f64> = Vec::new();
        let mut pool: Vec<(f64, Vec<f64>)> = Vec::new();
        // Whole pure profiles (every vehicle gains its entropy slack at once): favourites,
        // most efficient, and greedy priority constructions.
        let mut profiles: Vec<Vec<f64>> = Vec::new();
        for key in 0..2 {
            sc.cur.clear();
            sc.cur.extend_from_slice(&pb.p0);
            for i in 0..pb.nv {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                let v = if key == 0 { &pb.p0 } else { &pb.s };
                let best = (lo..hi).fold(lo, |b, g| if v[g] > v[b] { g } else { b }) - lo;
                pb.set_pure(&mut sc.cur, i, best);
            }
            profiles.push(sc.cur.clone());
        }
        for order in &orders {
            sc.cur.clear();
            sc.cur.extend_from_slice(&pb.p0);
            sc.pure.greedy_profile(pb, &mut sc.cur, order);
            profiles.push(sc.cur.clone());
        }
        // The warm start rounded to a pure profile (each vehicle on its most probable
        // trajectory) goes first: on ties with later starts it is kept, so the recommendation
        // keeps the previous cycle's decisions when nothing better exists.
        if let Some(ws) = warm.filter(|ws| ws.len() == n) {
            sc.cur.clear();
            sc.cur.extend_from_slice(&pb.p0);
            for i in 0..pb.nv {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                let best = (lo..hi).fold(lo, |b, g| if ws[g] > ws[b] { g } else { b }) - lo;
                pb.set_pure(&mut sc.cur, i, best);
            }
            if sc.pure.check(pb, &sc.cur).0 {
                let f = sc.pure.descend(pb, &mut sc.cur, &orders[0], 0);
                if let Some(fv) = verify(pb, &sc.cur, &mut sc.work, &mut sc.slack) {
                    if f < pure_best {
                        pure_best = fv;
                        pure_x.clear();
                        pure_x.extend_from_slice(&sc.cur);
                    }
                }
            }
        }
        for (pi, prof) in profiles.iter().enumerate() {
            if profiles[..pi].contains(prof) {
                continue;
            }
            sc.cur.clear();
            sc.cur.extend_from_slice(prof);
            if !sc.pure.check(pb, &sc.cur).0 {
                continue;
            }
            let order = &orders[pi.saturating_sub(2) % orders.len()];
            let f = sc.pure.descend(pb, &mut sc.cur, order, 0);
            keep_descended(pb, &sc.cur, f, opt.extra_polish > 0, &mut sc.work, &mut sc.slack, &mut pool, &mut pure_best, &mut pure_x);
        }
        for (oi, order) in orders.iter().enumerate() {
            // Start A: from p0, vehicles move one by one to vertices.
            // Start B (odd orders): "leaders keep their favourite": vehicles in the order first put
            // on their most preferred trajectory if that stays feasible.
            sc.cur.clear();
            sc.cur.extend_from_slice(&pb.p0);
            if oi % 2 == 1 {
                for &i in order {
                    let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                    let fav = (lo..hi).max_by(|&a, &b| pb.p0[a].total_cmp(&pb.p0[b]).then(b.cmp(&a))).unwrap_or(lo) - lo;
                    let saved: Vec<f64> = sc.cur[lo..hi].to_vec();
                    pb.set_pure(&mut sc.cur, i, fav);
                    if !sc.pure.check(pb, &sc.cur).0 {
                        sc.cur[lo..hi].copy_from_slice(&saved);
                    }
                }
                if !sc.pure.check(pb, &sc.cur).0 {
                    continue;
                }
            }
            let f = sc.pure.descend(pb, &mut sc.cur, order, 0);
            keep_descended(pb, &sc.cur, f, opt.extra_polish > 0, &mut sc.work, &mut sc.slack, &mut pool, &mut pure_best, &mut pure_x);
        }
        if !pure_x.is_empty() && opt.pair_budget > 0 {
            sc.cur.clear();
            sc.cur.extend_from_slice(&pure_x);
            let f = sc.pure.descend(pb, &mut sc.cur, &orders[0], opt.pair_budget);
            if f < pure_best {
                if let Some(fv) = verify(pb, &sc.cur, &mut sc.work, &mut sc.slack) {
                    pure_best = fv;
                    pure_x.copy_from_slice(&sc.cur);
                }
            }
        }
        // Partial vertex moves from the best pure result (slack regime: the mover's own CE
        // constraint becomes binding). A candidate, not a start: the interior-point polishes
        // below start from the vertex results.
        let mut line_best = f64::INFINITY;
        let mut line_x: Vec<f64> = Vec::new();
        if !pure_x.is_empty() && opt.line_candidates > 0 {
            sc.cur.clear();
            sc.cur.extend_from_slice(&pure_x);
            let f = sc.pure.line_descend(pb, &mut sc.cur, &orders[0], opt.line_candidates, 10);
            if f < pure_best {
                if let Some(fv) = verify(pb, &sc.cur, &mut sc.work, &mut sc.slack) {
                    if fv < pure_best {
                        line_best = fv;
                        line_x.extend_from_slice(&sc.cur);
                    }
                }
            }
        }
        iterations += sc.pure.evaluations;
        exhausted |= sc.pure.spent();
        if pure_best < best_f {
            best_f = pure_best;
            sc.best.copy_from_slice(&pure_x);
        }
        if line_best < best_f {
            best_f = line_best;
            sc.best.copy_from_slice(&line_x);
        }
        // Best of the pure-profile phase (vertex and partial vertex moves).
        let local_best = pure_best.min(line_best);

        // 2. Interior-point method from p0 and from the pure-profile result, unless the pure
        //    result is certified: near the floor bound, or (branch and bound) no vertex of the
        //    simplices lies below it, so that it is a global minimum.
        let mut certified = local_best - pb.objective_lower_bound() <= opt.skip_gap * f0;
        let run_ipm = opt.use_ipm && n <= opt.ipm_max_dim && sc.ipm_left > 0;
        let mut bound_used: u64 = 0;
        if run_ipm && !certified && local_best.is_finite() && opt.certify_nodes > 0 {
            let limit = opt.certify_nodes.min(allot.saturating_sub(sc.pure.evaluations));
            let cert = sc.vertex.certify(pb, local_best - 1e-12 * local_best.abs(), limit);
            bound_used = sc.vertex.nodes;
            iterations += bound_used;
            certified = cert == Certificate::Proved;
        }
        if run_ipm && !certified {
            // From p0 with the configured initial barrier parameter (plus Ipopt's 0.1 if that
            // differs: they may reach different local optima), then a capped polish from the pure
            // result.
            // Kinds of start: from p0, the polish of the best pure result, and the extra polishes,
            // which run only if that polish improved on the pure-profile phase (the binding
            // regime, where other basins matter; otherwise they are IPM runs for nothing).
            const FROM_P0: u8 = 0;
            const POLISH: u8 = 1;
            const EXTRA: u8 = 2;
            let mut starts: Vec<(Vec<f64>, f64, usize, u8)> = vec![(pb.p0.clone(), opt.ipm.mu0, opt.ipm.max_iter, FROM_P0)];
            if opt.ipm.mu0 != 0.1 {
                starts.push((pb.p0.clone(), 0.1, opt.ipm.max_iter, FROM_P0));
            }
            if !pure_x.is_empty() {
                starts.push((pure_x.clone(), opt.ipm.mu0, opt.polish_max_iter, POLISH));
            }
            pool.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, p) in pool.iter().filter(|(_, p)| p != &pure_x).take(opt.extra_polish) {
                // Part of the way back to p0 (`CeOptions::polish_mix`): on the simplex, above
                // the floor, interior.
                let a = opt.polish_mix;
                let st: Vec<f64> = if a > 0.0 { p.iter().zip(&pb.p0).map(|(&x, &z)| a * z + (1.0 - a) * x).collect() } else { p.clone() };
                starts.push((st, opt.ipm.mu0, opt.polish_max_iter, EXTRA));
            }
            let mut polish_gained = false;
            for (st, mu0, max_iter, kind) in starts.iter() {
                if sc.ipm_left == 0 || (*kind == EXTRA && !polish_gained) {
                    break;
                }
                let left = allot.saturating_sub(sc.pure.evaluations + bound_used + ipm_used) / ipm_cost;
                if left == 0 {
                    exhausted = true;
                    break;
                }
                let mut iopt = opt.ipm;
                iopt.mu0 = *mu0;
                if *kind == FROM_P0 {
                    iopt.own_curvature = opt.p0_own_curvature;
                }
                iopt.max_iter = (*max_iter).min(sc.ipm_left).min(usize::try_from(left).unwrap_or(usize::MAX));
                // A polish that is still 1 % above the incumbent in the last barrier stages cannot
                // win (they move the objective by well under 1 %): stop it there.
                if *kind != FROM_P0 && best_f.is_finite() {
                    iopt.stop_above = best_f + STOP_MARGIN * best_f.abs();
                }
                let mut cand_f = f64::INFINITY;
                let mut cand: Vec<f64> = Vec::new();
                let work = &mut sc.work;
                let slack = &mut sc.slack;
                let mut tmp = vec![0.0; n];
                let out = sc.ipm.run(pb, st, &iopt, |x, fx| {
                    // Projecting moves the point by ~1e-16: an iterate whose objective is above
                    // the run's best by more than 1e-9 relative cannot become it.
                    if fx > cand_f + 1e-9 * cand_f.abs() {
                        return;
                    }
                    tmp.copy_from_slice(x);
                    project(pb, &mut tmp);
                    if let Some(f) = verify(pb, &tmp, work, slack) {
                        if f < cand_f {
                            cand_f = f;
                            cand.clear();
                            cand.extend_from_slice(&tmp);
                        }
                    }
                });
                iterations += out.iterations as u64;
                ipm_used += out.iterations.max(1) as u64 * ipm_cost;
                if !out.converged && out.iterations as u64 >= left {
                    exhausted = true;
                }
                sc.ipm_left = sc.ipm_left.saturating_sub(out.iterations.max(1));
                sc.ipm_traces.push(sc.ipm.trace.clone());
                // Ipopt-like final point: prefer it when converged and verified.
                if *kind == POLISH && cand_f < local_best - 1e-12 * local_best.abs() {
                    polish_gained = true;
                }
                if cand_f < best_f - 1e-15 * best_f.abs() {
                    best_f = cand_f;
                    sc.best.copy_from_slice(&cand);
                    best_is_kkt = out.converged;
                }
            }
        }

        // 3. Vertex moves from the best (possibly mixed) point: rounds vehicles whose CE
        //    constraint leaves room.
        if local_best > best_f && !exhausted {
            sc.cur.clear();
            sc.cur.extend_from_slice(&sc.best);
            let before = sc.pure.evaluations;
            sc.pure.limit = allot.saturating_sub(bound_used + ipm_used);
            let f = sc.pure.descend(pb, &mut sc.cur, &orders[0], 0);
            iterations += sc.pure.evaluations - before;
            exhausted |= sc.pure.spent();
            if f < best_f {
                if let Some(fv) = verify(pb, &sc.cur, &mut sc.work, &mut sc.slack) {
                    if fv < best_f {
                        best_f = fv;
                        sc.best.copy_from_slice(&sc.cur);
                        best_is_kkt = false;
                    }
                }
            }
        }

        let improved = best_f < f0;
        let used = sc.pure.evaluations + bound_used + ipm_used;
        CoreOut { improved, optimal: improved && (best_is_kkt || local_best <= best_f) && !exhausted, iterations, used, exhausted }
}

/// Reusable CE solver. Deterministic: the same instance gives the same solution.
#[derive(Debug, Clone)]
pub struct CeSolver {
    opt: CeOptions,
    pb: Problem,
    sc: Scratch,
    last_work: u64,
}

/// Verify a candidate: simplex and floor to [`SIMPLEX_TOL`], slacks `>= -SLACK_TOL`.
/// Returns the objective if it passes.
/// A descended pure point `cur` (objective `f` by the search): into the polish pool when
/// polishing (verified, once), and the pure incumbent `pure_best` / `pure_x` when it is better
/// and verifies.
#[allow(clippy::too_many_arguments)]
fn keep_descended(pb: &Problem, cur: &[f64], f: f64, polish: bool, work: &mut Work, slack: &mut Vec<f64>, pool: &mut Vec<(f64, Vec<f64>)>, pure_best: &mut f64, pure_x: &mut Vec<f64>) {
    if polish && !pool.iter().any(|(_, p)| p == cur) {
        if let Some(fv) = verify(pb, cur, work, slack) {
            pool.push((fv, cur.to_vec()));
        }
    }
    if f < *pure_best {
        if let Some(fv) = verify(pb, cur, work, slack) {
            *pure_best = fv;
            pure_x.clear();
            pure_x.extend_from_slice(cur);
        }
    }
}

fn verify(pb: &Problem, x: &[f64], w: &mut Work, slack: &mut Vec<f64>) -> Option<f64> {
    for i in 0..pb.nv {
        let row = &x[pb.off[i]..pb.off[i + 1]];
        let sum: f64 = row.iter().sum();
        if (sum - pb.row_tot[i]).abs() > SIMPLEX_TOL || row.iter().any(|&q| !(q >= pb.eps - SIMPLEX_TOL)) {
            return None;
        }
    }
    let f = pb.eval(x, w, slack);
    if f.is_finite() && slack.iter().all(|&g| g >= -SLACK_TOL) {
        Some(f)
    } else {
        None
    }
}

/// Clamp to the floor and renormalise each vehicle's row exactly (moves a point by ~1e-16).
fn project(pb: &Problem, x: &mut [f64]) {
    for i in 0..pb.nv {
        let row = &mut x[pb.off[i]..pb.off[i + 1]];
        let k = row.len() as f64;
        let room = pb.row_tot[i] - k * pb.eps;
        let mut s = 0.0;
        for q in row.iter_mut() {
            *q = (*q - pb.eps).max(0.0);
            s += *q;
        }
        for q in row.iter_mut() {
            *q = pb.eps + if s > 0.0 { *q * room / s } else { room / k };
        }
    }
}

impl CeSolver {
    /// A solver with the given options.
    pub fn new(options: CeOptions) -> Result<Self, CeError> {
        options.validate()?;
        Ok(Self {
            opt: options,
            pb: Problem::default(),
            sc: Scratch::default(),
            last_work: 0,
        })
    }

    /// Work of the last solve counted against [`CeOptions::work_budget`], in evaluations.
    pub fn last_work(&self) -> u64 {
        self.last_work
    }

    /// The options.
    pub fn options(&self) -> &CeOptions {
        &self.opt
    }

    /// The compiled form of the last instance (for evaluation by callers and tests).
    pub fn problem(&self) -> &Problem {
        &self.pb
    }

    /// Solve `inst`. `warm_start` (one row per vehicle) is an extra candidate, used only if it
    /// passes verification, and its pure rounding an extra start of the pure search, tried first
    /// (kept on ties). Never returns a point worse than `p0` nor an infeasible one.
    ///
    /// Vehicles are split into connected components of the vehicle–risk-point graph (vehicles
    /// without risk points keep `p0`), each component is reduced exactly by grouping
    /// interchangeable trajectories ([`Problem::reduce`]) and solved on its own.
    pub fn solve(&mut self, inst: &CeInstance, warm_start: Option<&[Vec<f64>]>) -> Result<CeSolution, CeError> {
        self.pb.compile_from(inst)?;
        let pb = &self.pb;
        let sc = &mut self.sc;
        sc.ipm_traces.clear();
        sc.ipm_left = self.opt.ipm_iteration_budget;
        let f0 = pb.eval(&pb.p0, &mut sc.work, &mut sc.slack);
        let mut warm: Option<Vec<f64>> = None;
        if let Some(ws) = warm_start {
            if ws.len() == pb.nv && ws.iter().enumerate().all(|(i, r)| r.len() == pb.off[i + 1] - pb.off[i]) {
                let mut w: Vec<f64> = ws.iter().flatten().cloned().collect();
                if w.iter().all(|x| x.is_finite()) {
                    // Not verified here: each component checks it as a candidate point and
                    // checks its pure rounding as a start.
                    project(pb, &mut w);
                    warm = Some(w);
                }
            }
        }
        let mut x = pb.p0.clone();
        let mut iterations = 0u64;
        let mut all_optimal = true;
        let mut ywarm: Vec<f64> = Vec::new();
        let mut exhausted = false;
        let reduced: Vec<(Problem, super::Reduction)> = pb.components().iter().map(|c| pb.reduce(c)).collect();
        let mut dims_left: u64 = reduced.iter().map(|(r, _)| r.dim() as u64).sum();
        let mut work_left = self.opt.work_budget;
        let mut work: u64 = 0;
        for (rpb, red) in &reduced {
            let wr = match &warm {
                Some(w) => {
                    red.project(w, pb.eps, &mut ywarm);
                    Some(ywarm.as_slice())
                }
                None => None,
            };
            // This component's share of the budget left, by reduced size.
            let d = rpb.dim() as u64;
            let allot = if work_left == u64::MAX || dims_left <= d {
                work_left
            } else {
                ((work_left as u128 * d as u128) / dims_left as u128).max(1) as u64
            };
            dims_left -= d;
            let out = solve_core(&self.opt, rpb, wr, allot.max(1), sc);
            if work_left != u64::MAX {
                work_left = work_left.saturating_sub(out.used);
            }
            work += out.used;
            iterations += out.iterations;
            all_optimal &= out.optimal;
            exhausted |= out.exhausted;
            if out.improved {
                red.expand(&sc.best, pb.eps, &mut x);
            }
        }
        self.last_work = work;
        let status;
        let p_flat: &[f64] = match verify(pb, &x, &mut sc.work, &mut sc.slack) {
            Some(f) if f < f0 => {
                status = if exhausted {
                    CeStatus::Budget
                } else if all_optimal {
                    CeStatus::Optimal
                } else {
                    CeStatus::Feasible
                };
                &x
            }
            _ => {
                status = if exhausted { CeStatus::Budget } else { CeStatus::FallbackP0 };
                &pb.p0
            }
        };
        let p: Vec<Vec<f64>> = (0..pb.nv).map(|i| p_flat[pb.off[i]..pb.off[i + 1]].to_vec()).collect();
        let objective = pb.eval(p_flat, &mut sc.work, &mut sc.slack);
        Ok(CeSolution {
            format: "ce-solution/1".into(),
            status,
            p,
            objective,
            objective_at_p0: f0,
            ce_slack: sc.slack.clone(),
            iterations,
            solve_seconds: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::ce::gen::{generate, GenParams, Regime};

    /// `ceim bench --only dense`'s instance `metres_n{n}_k{k}` (as in docs/ce-solver.md).
    fn dense(n: usize, k: usize) -> CeInstance {
        generate(&GenParams { vehicles: n, trajectories: k, regime: Regime::Metres, seed: 1000 + n as u64 * 10 + k as u64 })
    }

    fn objective(inst: &CeInstance, opt: CeOptions) -> f64 {
        CeSolver::new(opt).unwrap().solve(inst, None).unwrap().objective
    }

    /// `metres_n16_k34`: Ipopt from `p0` reaches 16.700568; the extra polishes from the pure
    /// profiles themselves stopped at 16.716490 (0.10 % worse), from starts mixed with `p0`
    /// (`CeOptions::polish_mix`) they reach 16.679.
    #[test]
    fn mixed_polish_starts_beat_ipopt_on_metres_n16_k34() {
        let inst = dense(16, 34);
        let ipopt = 16.700568;
        let mixed = objective(&inst, CeOptions::default());
        assert!(mixed <= ipopt, "{mixed} > Ipopt's {ipopt}");
        let pure = objective(&inst, CeOptions { polish_mix: 0.0, ..CeOptions::default() });
        assert!(pure > ipopt, "pure-profile polishes alone now reach {pure}: the test no longer shows what polish_mix adds");
    }

    #[test]
    fn polish_mix_and_curvatures_outside_their_range_are_option_errors() {
        for a in [-0.1, 1.0, f64::NAN] {
            assert!(CeSolver::new(CeOptions { polish_mix: a, ..CeOptions::default() }).is_err(), "{a}");
        }
        for c in [-0.1, 1.5, f64::NAN] {
            assert!(CeSolver::new(CeOptions { p0_own_curvature: c, ..CeOptions::default() }).is_err(), "{c}");
            let ipm = IpmOptions { own_curvature: c, ..IpmOptions::default() };
            assert!(CeSolver::new(CeOptions { ipm, ..CeOptions::default() }).is_err(), "{c}");
        }
    }

    /// `metres_n32_k13`: the run from `p0` with the convex-part Newton matrix
    /// (`p0_own_curvature` 0) keeps the solve's objective at or below the exact-Hessian one's
    /// (50.267416 with both when this was written; Ipopt 53.452861) with fewer iterations.
    #[test]
    fn convex_part_p0_run_keeps_metres_n32_k13() {
        let inst = dense(32, 13);
        let solve = |c: f64| CeSolver::new(CeOptions { p0_own_curvature: c, ..CeOptions::default() }).unwrap().solve(&inst, None).unwrap();
        let (convex, exact) = (solve(0.0), solve(1.0));
        assert!(convex.objective <= exact.objective * (1.0 + 1e-9), "{} > {}", convex.objective, exact.objective);
        assert!(convex.objective <= 53.452861, "{} above Ipopt's", convex.objective);
        assert!(convex.iterations < exact.iterations, "{} >= {}", convex.iterations, exact.iterations);
    }
}
