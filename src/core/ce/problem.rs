//! Validation of a `ce-instance/1` and its compiled, flat form with the evaluation kernels
//! (objective, CE slacks, gradients, Jacobian and the exact Hessian of the Lagrangian).
//!
//! Notation (format doc): for a member `e` of risk point `m` (vehicle `i = v(e)`),
//! `P_e = sum_{n in I_m^i} x_n` and `R_e = prod_{b in m, b != e} P_b`. With `sigma_e = -1` if
//! `d <= d_tor` (`c = 1 - q`) and `+1` otherwise (`c = q`), `c(p) - c(p0) = sigma_e (P_e - P0_e)`,
//! so the CE slack of vehicle `i` is
//!
//! `g_i(x) = Phi(x_i) - Phi(p0_i) + s_i . (x_i - p0_i) - sum_{e in V_i} sigma_e (P_e - P0_e) R_e`
//!
//! with `Phi(q) = sum q log q`. Every risk point holds each vehicle at most once, so the
//! objective and the risk parts are multilinear in the member sums `P`.

use super::CeInstance;
use thiserror::Error;

/// Why an instance or a solver option was rejected. The message names the field.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CeError {
    /// A field of the instance is malformed or inconsistent.
    #[error("{field}: {reason}")]
    Invalid {
        /// Path of the field, e.g. `vehicles[2].p0`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A solver option is out of range.
    #[error("solver option {option}: {reason}")]
    Option {
        /// Name of the option.
        option: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> CeError {
    CeError::Invalid { field: field.into(), reason: reason.into() }
}

/// Tolerance of the `p0` simplex check (format doc: "sum to 1 within 1e-9").
pub const P0_SUM_TOL: f64 = 1e-9;

/// The compiled instance: flat arrays, everything indexed by integers.
#[derive(Debug, Clone, Default)]
pub struct Problem {
    /// Number of vehicles.
    pub nv: usize,
    /// `off[i]..off[i+1]` are vehicle `i`'s entries in the flat variable vector.
    pub off: Vec<usize>,
    /// Probability floor.
    pub eps: f64,
    /// Flat `p0`.
    pub p0: Vec<f64>,
    /// Simplex total of each vehicle's row (1 for a compiled instance; less in a reduced
    /// problem, where fixed mass sits on trajectories outside the problem).
    pub row_tot: Vec<f64>,
    /// Constant mass added to each member sum (0 for a compiled instance; the fixed `eps` of the
    /// trajectories folded into a group in a reduced problem).
    pub mem_c: Vec<f64>,
    /// Flat `s`.
    pub s: Vec<f64>,
    /// `rp_start[m]..rp_start[m+1]` are risk point `m`'s members.
    pub rp_start: Vec<usize>,
    /// Vehicle of each member.
    pub mem_vehicle: Vec<usize>,
    /// Risk point of each member.
    pub mem_rp: Vec<usize>,
    /// `sigma_e`: -1 if `d <= d_tor`, +1 otherwise.
    pub mem_sigma: Vec<f64>,
    /// `mem_tr_start[e]..mem_tr_start[e+1]` index `mem_tr`.
    pub mem_tr_start: Vec<usize>,
    /// Flat (global) variable indices of each member's trajectories.
    pub mem_tr: Vec<usize>,
    /// `P0_e`: member sums at `p0`.
    pub mem_p0: Vec<f64>,
    /// `veh_mem_start[i]..veh_mem_start[i+1]` index `veh_mem` (the members of vehicle `i`: `V_i`).
    pub veh_mem_start: Vec<usize>,
    /// Member ids per vehicle.
    pub veh_mem: Vec<usize>,
    /// `Phi(p0_i) + s_i . p0_i` per vehicle.
    pub own0: Vec<f64>,
}

/// Reusable evaluation storage (member sums and products).
#[derive(Debug, Clone, Default)]
pub struct Work {
    /// Member sums `P_e`.
    pub psum: Vec<f64>,
    /// Risk point products `p^m`.
    pub prod: Vec<f64>,
    /// `R_e`: product of the other members' sums.
    pub rest: Vec<f64>,
}

/// Product of `vals` over the indices `lo..hi` except those in `skip`.
#[inline]
fn prod_except(vals: &[f64], lo: usize, hi: usize, skip: &[usize]) -> f64 {
    let mut p = 1.0;
    for b in lo..hi {
        if !skip.contains(&b) {
            p *= vals[b];
        }
    }
    p
}

impl Problem {
    /// Validate `inst` and compile it into `self`, reusing the storage.
    pub fn compile_from(&mut self, inst: &CeInstance) -> Result<(), CeError> {
        if inst.format != "ce-instance/1" {
            return Err(invalid("format", format!("\"{}\", expected \"ce-instance/1\"", inst.format)));
        }
        let eps = inst.epsilon;
        if !(eps.is_finite() && eps > 0.0) {
            return Err(invalid("epsilon", format!("{eps}, expected a finite number > 0")));
        }
        let nv = inst.vehicles.len();
        self.nv = nv;
        self.eps = eps;
        self.off.clear();
        self.p0.clear();
        self.s.clear();
        self.own0.clear();
        self.row_tot.clear();
        self.row_tot.resize(nv, 1.0);
        self.off.push(0);
        for (i, v) in inst.vehicles.iter().enumerate() {
            let k = v.p0.len();
            if k == 0 {
                return Err(invalid(format!("vehicles[{i}].p0"), "empty, expected at least one trajectory"));
            }
            if v.s.len() != k {
                return Err(invalid(
                    format!("vehicles[{i}].s"),
                    format!("length {} differs from p0's length {k}", v.s.len()),
                ));
            }
            if (k as f64) * eps > 1.0 + P0_SUM_TOL {
                return Err(invalid("epsilon", format!("{eps} times {k} trajectories of vehicle {i} exceeds 1")));
            }
            let mut sum = 0.0;
            for (n, &q) in v.p0.iter().enumerate() {
                if !q.is_finite() {
                    return Err(invalid(format!("vehicles[{i}].p0[{n}]"), format!("{q} is not finite")));
                }
                if q < eps - P0_SUM_TOL {
                    return Err(invalid(format!("vehicles[{i}].p0[{n}]"), format!("{q} below epsilon {eps}")));
                }
                sum += q;
            }
            if (sum - 1.0).abs() > P0_SUM_TOL {
                return Err(invalid(format!("vehicles[{i}].p0"), format!("sums to {sum}, expected 1")));
            }
            for (n, &sv) in v.s.iter().enumerate() {
                if !sv.is_finite() {
                    return Err(invalid(format!("vehicles[{i}].s[{n}]"), format!("{sv} is not finite")));
                }
            }
            let mut own = 0.0;
            for n in 0..k {
                let q = v.p0[n].max(f64::MIN_POSITIVE);
                own += q * q.ln() + q * v.s[n];
            }
            self.own0.push(own);
            self.p0.extend_from_slice(&v.p0);
            self.s.extend_from_slice(&v.s);
            self.off.push(self.p0.len());
        }
        self.rp_start.clear();
        self.mem_vehicle.clear();
        self.mem_rp.clear();
        self.mem_sigma.clear();
        self.mem_tr_start.clear();
        self.mem_tr.clear();
        self.mem_p0.clear();
        self.mem_c.clear();
        self.rp_start.push(0);
        self.mem_tr_start.push(0);
        for (m, rp) in inst.risk_points.iter().enumerate() {
            if rp.members.len() < 2 {
                return Err(invalid(
                    format!("risk_points[{m}].members"),
                    format!("{} member(s), expected at least 2", rp.members.len()),
                ));
            }
            let first = self.mem_vehicle.len();
            for (a, mem) in rp.members.iter().enumerate() {
                let field = format!("risk_points[{m}].members[{a}]");
                if mem.vehicle >= nv {
                    return Err(invalid(
                        format!("{field}.vehicle"),
                        format!("{} out of range ({nv} vehicles)", mem.vehicle),
                    ));
                }
                if self.mem_vehicle[first..].contains(&mem.vehicle) {
                    return Err(invalid(
                        format!("{field}.vehicle"),
                        format!("vehicle {} appears twice in the risk point", mem.vehicle),
                    ));
                }
                let i = mem.vehicle;
                let k = self.off[i + 1] - self.off[i];
                if mem.trajectories.is_empty() {
                    return Err(invalid(format!("{field}.trajectories"), "empty"));
                }
                let start = self.mem_tr.len();
                let mut p0sum = 0.0;
                for (t, &n) in mem.trajectories.iter().enumerate() {
                    if n >= k {
                        return Err(invalid(
                            format!("{field}.trajectories[{t}]"),
                            format!("{n} out of range (vehicle {i} has {k} trajectories)"),
                        ));
                    }
                    let g = self.off[i] + n;
                    if self.mem_tr[start..].contains(&g) {
                        return Err(invalid(format!("{field}.trajectories[{t}]"), format!("{n} repeated")));
                    }
                    self.mem_tr.push(g);
                    p0sum += self.p0[g];
                }
                self.mem_tr_start.push(self.mem_tr.len());
                self.mem_vehicle.push(i);
                self.mem_rp.push(m);
                self.mem_sigma.push(if mem.d <= inst.d_tor { -1.0 } else { 1.0 });
                self.mem_p0.push(p0sum);
                self.mem_c.push(0.0);
            }
            self.rp_start.push(self.mem_vehicle.len());
        }
        // V_i lists (counting sort by vehicle).
        self.veh_mem_start.clear();
        self.veh_mem_start.resize(nv + 1, 0);
        for &i in &self.mem_vehicle {
            self.veh_mem_start[i + 1] += 1;
        }
        for i in 0..nv {
            self.veh_mem_start[i + 1] += self.veh_mem_start[i];
        }
        self.veh_mem.clear();
        self.veh_mem.resize(self.mem_vehicle.len(), 0);
        let mut fill: Vec<usize> = self.veh_mem_start[..nv].to_vec();
        for (e, &i) in self.mem_vehicle.iter().enumerate() {
            self.veh_mem[fill[i]] = e;
            fill[i] += 1;
        }
        Ok(())
    }

    /// Total number of variables.
    pub fn dim(&self) -> usize {
        self.p0.len()
    }

    /// Number of risk points.
    pub fn n_rp(&self) -> usize {
        self.rp_start.len().saturating_sub(1)
    }

    /// Number of members (over all risk points).
    pub fn n_mem(&self) -> usize {
        self.mem_vehicle.len()
    }

    /// Member range of risk point `m`.
    #[inline]
    pub fn rp_members(&self, m: usize) -> std::ops::Range<usize> {
        self.rp_start[m]..self.rp_start[m + 1]
    }

    /// Flat trajectory indices of member `e`.
    #[inline]
    pub fn tr(&self, e: usize) -> &[usize] {
        &self.mem_tr[self.mem_tr_start[e]..self.mem_tr_start[e + 1]]
    }

    /// Members of vehicle `i` (`V_i`).
    #[inline]
    pub fn vmem(&self, i: usize) -> &[usize] {
        &self.veh_mem[self.veh_mem_start[i]..self.veh_mem_start[i + 1]]
    }

    /// Fill member sums, products and rests at `x`. Cost linear in the instance size.
    pub fn prepare(&self, x: &[f64], w: &mut Work) {
        let ne = self.n_mem();
        w.psum.resize(ne, 0.0);
        for e in 0..ne {
            w.psum[e] = self.member_sum(e, x);
        }
        let nrp = self.n_rp();
        w.prod.resize(nrp, 0.0);
        w.rest.resize(ne, 0.0);
        for m in 0..nrp {
            self.prepare_rp(m, w);
        }
    }

    /// Update `w` (prepared at a point that differs from `x` only in vehicle `i`'s row) to `x`:
    /// the same numbers as a full [`Problem::prepare`], at a cost proportional to the risk
    /// points of vehicle `i` and their members.
    pub fn update_vehicle(&self, i: usize, x: &[f64], w: &mut Work) {
        for &e in self.vmem(i) {
            w.psum[e] = self.member_sum(e, x);
        }
        for &e in self.vmem(i) {
            self.prepare_rp(self.mem_rp[e], w);
        }
    }

    /// `P_e` at `x`.
    #[inline]
    fn member_sum(&self, e: usize, x: &[f64]) -> f64 {
        let mut acc = self.mem_c[e];
        for &g in &self.mem_tr[self.mem_tr_start[e]..self.mem_tr_start[e + 1]] {
            acc += x[g];
        }
        acc
    }

    /// Product and rests of risk point `m` from the member sums in `w`.
    #[inline]
    fn prepare_rp(&self, m: usize, w: &mut Work) {
        let (lo, hi) = (self.rp_start[m], self.rp_start[m + 1]);
        if hi - lo == 2 {
            let (a, b) = (w.psum[lo], w.psum[lo + 1]);
            w.prod[m] = a * b;
            w.rest[lo] = b;
            w.rest[lo + 1] = a;
        } else {
            w.prod[m] = prod_except(&w.psum, lo, hi, &[]);
            for e in lo..hi {
                w.rest[e] = prod_except(&w.psum, lo, hi, &[e]);
            }
        }
    }

    /// Objective `sum_m p^m` (after [`Problem::prepare`]).
    pub fn objective_prepared(&self, w: &Work) -> f64 {
        w.prod.iter().sum()
    }

    /// The objective without the floor's terms (after [`Problem::prepare`]): the sum of `p^m`
    /// over the risk points none of whose members is at its floor (member sum at most
    /// `mem_c + |I| eps`, `|I|` the member's trajectories, fewer than all of its vehicle's).
    /// A dropped term is at most `|I| eps` (its other factors are at most 1): the risk that eq.
    /// (11)'s floor leaves on trajectories the vehicle is not recommended.
    pub fn objective_above_floor(&self, w: &Work) -> f64 {
        let mut f = 0.0;
        for m in 0..self.n_rp() {
            let floored = self.rp_members(m).any(|e| {
                let i = self.mem_vehicle[e];
                let len = self.mem_tr_start[e + 1] - self.mem_tr_start[e];
                len < self.off[i + 1] - self.off[i] && w.psum[e] <= (self.mem_c[e] + len as f64 * self.eps) * (1.0 + 1e-9)
            });
            if !floored {
                f += w.prod[m];
            }
        }
        f
    }

    /// Objective at `x`.
    pub fn objective(&self, x: &[f64], w: &mut Work) -> f64 {
        self.prepare(x, w);
        self.objective_prepared(w)
    }

    /// `Phi(x_i) + s_i . x_i`.
    #[inline]
    pub fn own(&self, i: usize, x: &[f64]) -> f64 {
        let mut u = 0.0;
        for g in self.off[i]..self.off[i + 1] {
            let q = x[g];
            u += if q > 0.0 { q * q.ln() } else { 0.0 } + q * self.s[g];
        }
        u
    }

    /// CE slack of vehicle `i` (after [`Problem::prepare`]).
    pub fn slack_prepared(&self, i: usize, x: &[f64], w: &Work) -> f64 {
        self.slack_with_own(i, self.own(i, x), w)
    }

    /// CE slack of vehicle `i` given `own = self.own(i, x)` (after [`Problem::prepare`]).
    #[inline]
    pub fn slack_with_own(&self, i: usize, own: f64, w: &Work) -> f64 {
        let mut g = own - self.own0[i];
        for &e in self.vmem(i) {
            g -= self.mem_sigma[e] * (w.psum[e] - self.mem_p0[e]) * w.rest[e];
        }
        g
    }

    /// All CE slacks at `x` into `out`; returns the objective.
    pub fn eval(&self, x: &[f64], w: &mut Work, out: &mut Vec<f64>) -> f64 {
        self.prepare(x, w);
        out.clear();
        for i in 0..self.nv {
            out.push(self.slack_prepared(i, x, w));
        }
        self.objective_prepared(w)
    }

    /// Gradient of the objective into `grad` (length `dim`), after `prepare`.
    pub fn grad_objective(&self, w: &Work, grad: &mut [f64]) {
        grad.iter_mut().for_each(|v| *v = 0.0);
        for e in 0..self.n_mem() {
            for &g in self.tr(e) {
                grad[g] += w.rest[e];
            }
        }
    }

    /// Dense Jacobian of the slacks, row-major `nv x dim`, after `prepare`.
    pub fn jacobian(&self, x: &[f64], w: &Work, jac: &mut [f64]) {
        let n = self.dim();
        jac.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..self.nv {
            let row = &mut jac[i * n..(i + 1) * n];
            for g in self.off[i]..self.off[i + 1] {
                row[g] = x[g].max(f64::MIN_POSITIVE).ln() + 1.0 + self.s[g];
            }
        }
        for m in 0..self.n_rp() {
            let r = self.rp_members(m);
            if r.len() == 2 {
                // Two members (the usual case): no products of other members.
                for (a, c) in [(r.start, r.start + 1), (r.start + 1, r.start)] {
                    let row = self.mem_vehicle[a] * n;
                    let sa = self.mem_sigma[a];
                    let ca = -sa * w.rest[a];
                    if ca != 0.0 {
                        for &g in self.tr(a) {
                            jac[row + g] += ca;
                        }
                    }
                    let cc = -sa * (w.psum[a] - self.mem_p0[a]);
                    if cc != 0.0 {
                        for &g in self.tr(c) {
                            jac[row + g] += cc;
                        }
                    }
                }
                continue;
            }
            for a in r.clone() {
                let i = self.mem_vehicle[a];
                let sa = self.mem_sigma[a];
                let da = w.psum[a] - self.mem_p0[a];
                let row = i * n;
                for c in r.clone() {
                    let coef = if c == a {
                        -sa * w.rest[a]
                    } else {
                        -sa * da * prod_except(&w.psum, r.start, r.end, &[a, c])
                    };
                    if coef != 0.0 {
                        for &g in self.tr(c) {
                            jac[row + g] += coef;
                        }
                    }
                }
            }
        }
    }

    /// Dense Hessian of `L = wf * f - sum_i lambda_i g_i`, column-major `dim x dim`
    /// (symmetric, both triangles filled), after `prepare`.
    pub fn hessian_lagrangian(&self, x: &[f64], wf: f64, lambda: &[f64], w: &Work, h: &mut [f64]) {
        self.hessian_lagrangian_weighted(x, wf, lambda, 1.0, w, h);
    }

    /// [`Problem::hessian_lagrangian`] with the CE constraints' own-entropy curvature
    /// (`-lambda_i / q` on the diagonal: the reverse-convex part, the only negative-definite
    /// block of `W`) weighted by `own_curvature` (1: the exact Hessian; 0: without it, the
    /// convex-part Hessian that `IpmOptions::own_curvature` selects).
    pub fn hessian_lagrangian_weighted(&self, x: &[f64], wf: f64, lambda: &[f64], own_curvature: f64, w: &Work, h: &mut [f64]) {
        let n = self.dim();
        h.iter_mut().for_each(|v| *v = 0.0);
        if own_curvature != 0.0 {
            for i in 0..self.nv {
                for g in self.off[i]..self.off[i + 1] {
                    h[g * n + g] -= own_curvature * lambda[i] / x[g].max(f64::MIN_POSITIVE);
                }
            }
        }
        for m in 0..self.n_rp() {
            let r = self.rp_members(m);
            let mut lin = wf;
            for a in r.clone() {
                lin += lambda[self.mem_vehicle[a]] * self.mem_sigma[a];
            }
            if r.len() == 2 {
                // Two members: the cross term is `lin` on both off-diagonal blocks.
                if lin != 0.0 {
                    let (c, d) = (r.start, r.start + 1);
                    for &gc in self.tr(c) {
                        for &gd in self.tr(d) {
                            h[gd * n + gc] += lin;
                            h[gc * n + gd] += lin;
                        }
                    }
                }
                continue;
            }
            for c in r.clone() {
                for d in r.clone() {
                    if c == d {
                        continue;
                    }
                    let mut coef = lin * prod_except(&w.psum, r.start, r.end, &[c, d]);
                    for a in r.clone() {
                        if a != c && a != d {
                            coef -= lambda[self.mem_vehicle[a]]
                                * self.mem_sigma[a]
                                * self.mem_p0[a]
                                * prod_except(&w.psum, r.start, r.end, &[a, c, d]);
                        }
                    }
                    if coef != 0.0 {
                        for &gc in self.tr(c) {
                            for &gd in self.tr(d) {
                                h[gd * n + gc] += coef;
                            }
                        }
                    }
                }
            }
        }
    }

    /// A lower bound of the objective over the feasible set: every member sum at its smallest
    /// value (`mem_c + |I| eps`, or the whole row if the member holds all of the vehicle's
    /// trajectories). Cost linear in the number of members.
    pub fn objective_lower_bound(&self) -> f64 {
        let mut lb = 0.0;
        for m in 0..self.n_rp() {
            let mut p = 1.0;
            for e in self.rp_members(m) {
                let i = self.mem_vehicle[e];
                let (len, k) = (self.mem_tr_start[e + 1] - self.mem_tr_start[e], self.off[i + 1] - self.off[i]);
                p *= self.mem_c[e] + if len == k { self.row_tot[i] } else { len as f64 * self.eps };
            }
            lb += p;
        }
        lb
    }

    /// Pure-ish vertex of vehicle `i`'s floored simplex: `1 - (k-1) eps` on `n`, `eps` elsewhere.
    pub fn set_pure(&self, x: &mut [f64], i: usize, n: usize) {
        let k = self.off[i + 1] - self.off[i];
        for g in self.off[i]..self.off[i + 1] {
            x[g] = self.eps;
        }
        x[self.off[i] + n] = self.row_tot[i] - (k as f64 - 1.0) * self.eps;
    }

    /// The exact reduction of the vehicles `veh` (a union of connected components of the
    /// vehicle–risk-point graph, so no risk point links them to other vehicles) to a smaller
    /// problem of the same form.
    ///
    /// Trajectories of a vehicle with the same risk-point membership are interchangeable for the
    /// objective and for every vehicle's risk terms: only their total `Q` matters there. For a
    /// fixed total, the vehicle's own term `sum q log q + q s` (which its CE constraint wants
    /// large) is convex, so its maximum over the group's floored simplex sits at a vertex: all
    /// but `eps` on the group's largest-`s` trajectory (the representative). The reduced problem
    /// has one variable per group (the representative), the others fixed at `eps`; its optimum
    /// is the original's and its points expand to original points with the same objective and
    /// CE slacks ([`Reduction::expand`]).
    pub fn reduce(&self, veh: &[usize]) -> (Problem, Reduction) {
        let eps = self.eps;
        let mut r = Problem { nv: veh.len(), eps, ..Problem::default() };
        let mut red = Reduction::default();
        let mut grp_of = vec![usize::MAX; self.dim()];
        let mut veh_new = vec![usize::MAX; self.nv];
        let mut sig: Vec<Vec<usize>> = Vec::new();
        let mut map: std::collections::HashMap<Vec<usize>, usize> = std::collections::HashMap::new();
        r.off.push(0);
        for (ni, &i) in veh.iter().enumerate() {
            veh_new[i] = ni;
            let (lo, hi) = (self.off[i], self.off[i + 1]);
            sig.clear();
            sig.resize(hi - lo, Vec::new());
            for &e in self.vmem(i) {
                for &g in self.tr(e) {
                    sig[g - lo].push(e);
                }
            }
            map.clear();
            let first = r.p0.len();
            let mut fixed = 0usize;
            let mut own_c = 0.0;
            let mut totals: Vec<f64> = Vec::new();
            let mut sizes: Vec<usize> = Vec::new();
            for g in lo..hi {
                let next = first + map.len();
                let v = *map.entry(std::mem::take(&mut sig[g - lo])).or_insert(next);
                grp_of[g] = v;
                if v == next {
                    red.rep.push(g);
                    totals.push(0.0);
                    sizes.push(0);
                } else {
                    let rg = red.rep[v];
                    let better = self.s[g] > self.s[rg] || (self.s[g] == self.s[rg] && self.p0[g] > self.p0[rg]);
                    if better {
                        red.rep[v] = g;
                    }
                }
                totals[v - first] += self.p0[g];
                sizes[v - first] += 1;
                red.full.push(g);
                red.var.push(v);
            }
            for (t, &v) in (first..first + totals.len()).zip(&red.rep[first..]) {
                let sz = sizes[t - first];
                fixed += sz - 1;
                r.p0.push((totals[t - first] - (sz as f64 - 1.0) * eps).max(eps));
                r.s.push(self.s[v]);
            }
            for g in lo..hi {
                if red.rep[grp_of[g]] != g {
                    own_c += eps * eps.ln() + eps * self.s[g];
                }
            }
            r.row_tot.push(1.0 - fixed as f64 * eps);
            r.own0.push(self.own0[i] - own_c);
            r.off.push(r.p0.len());
        }
        // Risk points of these vehicles.
        r.rp_start.push(0);
        r.mem_tr_start.push(0);
        for m in 0..self.n_rp() {
            let rg = self.rp_members(m);
            if veh_new[self.mem_vehicle[rg.start]] == usize::MAX {
                continue;
            }
            for e in rg {
                let start = r.mem_tr.len();
                let mut cnt = 0usize;
                for &g in self.tr(e) {
                    let v = grp_of[g];
                    cnt += 1;
                    if !r.mem_tr[start..].contains(&v) {
                        r.mem_tr.push(v);
                    }
                }
                let reps = r.mem_tr.len() - start;
                r.mem_tr_start.push(r.mem_tr.len());
                r.mem_vehicle.push(veh_new[self.mem_vehicle[e]]);
                r.mem_rp.push(r.rp_start.len() - 1);
                r.mem_sigma.push(self.mem_sigma[e]);
                r.mem_p0.push(self.mem_p0[e]);
                r.mem_c.push((cnt - reps) as f64 * eps);
            }
            r.rp_start.push(r.mem_vehicle.len());
        }
        let nv = r.nv;
        r.veh_mem_start.resize(nv + 1, 0);
        for &i in &r.mem_vehicle {
            r.veh_mem_start[i + 1] += 1;
        }
        for i in 0..nv {
            r.veh_mem_start[i + 1] += r.veh_mem_start[i];
        }
        r.veh_mem.resize(r.mem_vehicle.len(), 0);
        let mut fill: Vec<usize> = r.veh_mem_start[..nv].to_vec();
        for (e, &i) in r.mem_vehicle.iter().enumerate() {
            r.veh_mem[fill[i]] = e;
            fill[i] += 1;
        }
        (r, red)
    }

    /// Connected components of the vehicle–risk-point graph that contain at least one risk
    /// point, each a sorted list of vehicles (ordered by their smallest vehicle).
    pub fn components(&self) -> Vec<Vec<usize>> {
        let mut parent: Vec<usize> = (0..self.nv).collect();
        fn find(p: &mut [usize], mut a: usize) -> usize {
            while p[a] != a {
                p[a] = p[p[a]];
                a = p[a];
            }
            a
        }
        for m in 0..self.n_rp() {
            let rg = self.rp_members(m);
            let first = self.mem_vehicle[rg.start];
            for e in rg {
                let a = find(&mut parent, first);
                let b = find(&mut parent, self.mem_vehicle[e]);
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let mut out: Vec<Vec<usize>> = Vec::new();
        let mut idx = vec![usize::MAX; self.nv];
        for i in 0..self.nv {
            if self.vmem(i).is_empty() {
                continue;
            }
            let root = find(&mut parent, i);
            if idx[root] == usize::MAX {
                idx[root] = out.len();
                out.push(Vec::new());
            }
            out[idx[root]].push(i);
        }
        out
    }
}

/// The map between a problem and its reduction ([`Problem::reduce`]).
#[derive(Debug, Clone, Default)]
pub struct Reduction {
    /// Full flat index of each reduced variable's representative trajectory.
    pub rep: Vec<usize>,
    /// Full flat indices of the reduced vehicles' trajectories.
    pub full: Vec<usize>,
    /// Reduced variable (group) of each entry of `full`.
    pub var: Vec<usize>,
}

impl Reduction {
    /// Write the reduced point `y` into the full point `x` (only the reduced vehicles' entries).
    pub fn expand(&self, y: &[f64], eps: f64, x: &mut [f64]) {
        for (&g, &v) in self.full.iter().zip(&self.var) {
            x[g] = if self.rep[v] == g { y[v] } else { eps };
        }
    }

    /// Map the full point `x` to the reduced point `y` with the same group totals (its CE
    /// slacks are no smaller, its objective the same). `y` gets the reduced dimension.
    pub fn project(&self, x: &[f64], eps: f64, y: &mut Vec<f64>) {
        y.clear();
        y.resize(self.rep.len(), 0.0);
        let mut cnt = vec![0usize; self.rep.len()];
        for (&g, &v) in self.full.iter().zip(&self.var) {
            y[v] += x[g];
            cnt[v] += 1;
        }
        for (q, c) in y.iter_mut().zip(cnt) {
            *q = (*q - (c as f64 - 1.0) * eps).max(eps);
        }
    }
}
