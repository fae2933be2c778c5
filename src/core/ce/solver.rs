//! The CE solver: pure-profile search, interior-point polish, verification and fallback.

use super::ipm::{Ipm, IpmOptions};
use super::problem::{CeError, Problem, Work};
use super::pure::PureSearch;
use super::{CeInstance, CeSolution, CeStatus};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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
}

impl Default for CeOptions {
    fn default() -> Self {
        Self { random_orders: 2, pair_budget: 400, use_ipm: true, ipm: IpmOptions::default(), ipm_max_dim: 400, polish_max_iter: 60 }
    }
}

impl CeOptions {
    fn validate(&self) -> Result<(), CeError> {
        if !(self.ipm.tol > 0.0 && self.ipm.tol < 1.0) {
            return Err(CeError::Option { option: "ipm.tol", reason: format!("{}, expected in (0, 1)", self.ipm.tol) });
        }
        if !(self.ipm.mu0 > 0.0 && self.ipm.mu0.is_finite()) {
            return Err(CeError::Option { option: "ipm.mu0", reason: format!("{}, expected > 0", self.ipm.mu0) });
        }
        Ok(())
    }
}

/// Reusable CE solver. Deterministic: the same instance gives the same solution.
#[derive(Debug, Clone)]
pub struct CeSolver {
    opt: CeOptions,
    pb: Problem,
    work: Work,
    pure: PureSearch,
    ipm: Ipm,
    slack: Vec<f64>,
    best: Vec<f64>,
    cur: Vec<f64>,
    /// IPM traces of the last solve (diagnostics).
    pub ipm_traces: Vec<Vec<[f64; 5]>>,
}

/// Verify a candidate: simplex and floor to [`SIMPLEX_TOL`], slacks `>= -SLACK_TOL`.
/// Returns the objective if it passes.
fn verify(pb: &Problem, x: &[f64], w: &mut Work, slack: &mut Vec<f64>) -> Option<f64> {
    for i in 0..pb.nv {
        let row = &x[pb.off[i]..pb.off[i + 1]];
        let sum: f64 = row.iter().sum();
        if (sum - 1.0).abs() > SIMPLEX_TOL || row.iter().any(|&q| !(q >= pb.eps - SIMPLEX_TOL)) {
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
        let room = 1.0 - k * pb.eps;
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
            work: Work::default(),
            pure: PureSearch::default(),
            ipm: Ipm::default(),
            slack: Vec::new(),
            best: Vec::new(),
            cur: Vec::new(),
            ipm_traces: Vec::new(),
        })
    }

    /// The compiled form of the last instance (for evaluation by callers and tests).
    pub fn problem(&self) -> &Problem {
        &self.pb
    }

    /// Solve `inst`. `warm_start` (one row per vehicle) is an extra start, used only if it
    /// passes verification. Never returns a point worse than `p0` nor an infeasible one.
    pub fn solve(&mut self, inst: &CeInstance, warm_start: Option<&[Vec<f64>]>) -> Result<CeSolution, CeError> {
        self.pb.compile_from(inst)?;
        let pb = &self.pb;
        let n = pb.dim();
        self.pure.evaluations = 0;
        self.ipm_traces.clear();
        let f0 = pb.eval(&pb.p0, &mut self.work, &mut self.slack);
        let mut best_f = f0;
        self.best.clear();
        self.best.extend_from_slice(&pb.p0);
        let mut iterations: u64 = 0;
        let mut best_is_kkt = false;

        // Warm start.
        if let Some(ws) = warm_start {
            if ws.len() == pb.nv && ws.iter().enumerate().all(|(i, r)| r.len() == pb.off[i + 1] - pb.off[i]) {
                self.cur.clear();
                for r in ws {
                    self.cur.extend_from_slice(r);
                }
                project(pb, &mut self.cur);
                if let Some(f) = verify(pb, &self.cur, &mut self.work, &mut self.slack) {
                    if f < best_f {
                        best_f = f;
                        self.best.copy_from_slice(&self.cur);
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
        for _ in 0..self.opt.random_orders {
            let mut o = ident.clone();
            o.shuffle(&mut rng);
            orders.push(o);
        }
        orders.dedup();
        let mut pure_best = f64::INFINITY;
        let mut pure_x: Vec<f64> = Vec::new();
        // Whole pure profiles (every vehicle gains its entropy slack at once): favourites,
        // most efficient, and greedy priority constructions.
        let mut profiles: Vec<Vec<f64>> = Vec::new();
        for key in 0..2 {
            self.cur.clear();
            self.cur.extend_from_slice(&pb.p0);
            for i in 0..pb.nv {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                let v = if key == 0 { &pb.p0 } else { &pb.s };
                let best = (lo..hi).fold(lo, |b, g| if v[g] > v[b] { g } else { b }) - lo;
                pb.set_pure(&mut self.cur, i, best);
            }
            profiles.push(self.cur.clone());
        }
        for order in &orders {
            self.cur.clear();
            self.cur.extend_from_slice(&pb.p0);
            self.pure.greedy_profile(pb, &mut self.cur, order);
            profiles.push(self.cur.clone());
        }
        for (pi, prof) in profiles.iter().enumerate() {
            self.cur.clear();
            self.cur.extend_from_slice(prof);
            if !self.pure.check(pb, &self.cur).0 {
                continue;
            }
            let order = &orders[pi.saturating_sub(2) % orders.len()];
            let f = self.pure.descend(pb, &mut self.cur, order, 0);
            if f < pure_best {
                if let Some(fv) = verify(pb, &self.cur, &mut self.work, &mut self.slack) {
                    pure_best = fv;
                    pure_x.clear();
                    pure_x.extend_from_slice(&self.cur);
                }
            }
        }
        for (oi, order) in orders.iter().enumerate() {
            // Start A: from p0, vehicles move one by one to vertices.
            // Start B (odd orders): "leaders keep their favourite": vehicles in the order first put
            // on their most preferred trajectory if that stays feasible.
            self.cur.clear();
            self.cur.extend_from_slice(&pb.p0);
            if oi % 2 == 1 {
                for &i in order {
                    let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                    let fav = (lo..hi).max_by(|&a, &b| pb.p0[a].total_cmp(&pb.p0[b]).then(b.cmp(&a))).unwrap_or(lo) - lo;
                    let saved: Vec<f64> = self.cur[lo..hi].to_vec();
                    pb.set_pure(&mut self.cur, i, fav);
                    if !self.pure.check(pb, &self.cur).0 {
                        self.cur[lo..hi].copy_from_slice(&saved);
                    }
                }
                if !self.pure.check(pb, &self.cur).0 {
                    continue;
                }
            }
            let f = self.pure.descend(pb, &mut self.cur, order, 0);
            if f < pure_best {
                if let Some(fv) = verify(pb, &self.cur, &mut self.work, &mut self.slack) {
                    pure_best = fv;
                    pure_x.clear();
                    pure_x.extend_from_slice(&self.cur);
                }
            }
        }
        if !pure_x.is_empty() && self.opt.pair_budget > 0 {
            self.cur.clear();
            self.cur.extend_from_slice(&pure_x);
            let f = self.pure.descend(pb, &mut self.cur, &orders[0], self.opt.pair_budget);
            if f < pure_best {
                if let Some(fv) = verify(pb, &self.cur, &mut self.work, &mut self.slack) {
                    pure_best = fv;
                    pure_x.copy_from_slice(&self.cur);
                }
            }
        }
        iterations += self.pure.evaluations;
        if pure_best < best_f {
            best_f = pure_best;
            self.best.copy_from_slice(&pure_x);
        }

        // 2. Interior-point method from p0 and from the pure-profile result.
        if self.opt.use_ipm && n <= self.opt.ipm_max_dim {
            let mut starts: Vec<Vec<f64>> = vec![pb.p0.clone()];
            if !pure_x.is_empty() {
                starts.push(pure_x.clone());
            }
            for (si, st) in starts.iter().enumerate() {
                let mut iopt = self.opt.ipm;
                if si > 0 {
                    iopt.max_iter = iopt.max_iter.min(self.opt.polish_max_iter);
                }
                let mut cand_f = f64::INFINITY;
                let mut cand: Vec<f64> = Vec::new();
                let work = &mut self.work;
                let slack = &mut self.slack;
                let mut tmp = vec![0.0; n];
                let out = self.ipm.run(pb, st, &iopt, |x| {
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
                self.ipm_traces.push(self.ipm.trace.clone());
                // Ipopt-like final point: prefer it when converged and verified.
                if cand_f < best_f - 1e-15 * best_f.abs() {
                    best_f = cand_f;
                    self.best.copy_from_slice(&cand);
                    best_is_kkt = out.converged;
                }
            }
        }

        // 3. Vertex moves from the best (possibly mixed) point: rounds vehicles whose CE
        //    constraint leaves room.
        if pure_best > best_f {
            self.cur.clear();
            self.cur.extend_from_slice(&self.best);
            let before = self.pure.evaluations;
            let f = self.pure.descend(pb, &mut self.cur, &orders[0], 0);
            iterations += self.pure.evaluations - before;
            if f < best_f {
                if let Some(fv) = verify(pb, &self.cur, &mut self.work, &mut self.slack) {
                    if fv < best_f {
                        best_f = fv;
                        self.best.copy_from_slice(&self.cur);
                        best_is_kkt = false;
                    }
                }
            }
        }

        // 4. Final verification; fall back to p0.
        let status;
        let p_flat: &[f64] = match verify(pb, &self.best, &mut self.work, &mut self.slack) {
            Some(f) if f < f0 => {
                best_f = f;
                status = if best_is_kkt || pure_best <= best_f { CeStatus::Optimal } else { CeStatus::Feasible };
                &self.best
            }
            _ => {
                best_f = f0;
                status = CeStatus::FallbackP0;
                &pb.p0
            }
        };
        let p: Vec<Vec<f64>> = (0..pb.nv).map(|i| p_flat[pb.off[i]..pb.off[i + 1]].to_vec()).collect();
        let objective = pb.eval(p_flat, &mut self.work, &mut self.slack);
        let _ = best_f;
        Ok(CeSolution {
            format: "ce-solution/1".into(),
            status,
            p,
            objective,
            objective_at_p0: f0,
            ce_slack: self.slack.clone(),
            iterations,
            solve_seconds: 0.0,
        })
    }
}
