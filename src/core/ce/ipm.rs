//! Primal-dual interior-point method for the CE problem (regime of binding CE constraints).
//!
//! Problem: `min f(x)` s.t. `A x = 1` (one simplex row per vehicle), `g(x) - t = 0`, `t >= 0`,
//! `x >= eps`. Barrier `-mu sum log(x - eps) - mu sum log t`; Newton steps on the primal-dual
//! equations with the exact Hessian `W = grad^2 f - sum lambda_i grad^2 g_i` (see
//! `Problem::hessian_lagrangian`). The slacks and their multipliers are eliminated, giving
//! `K = W + Z/(X - eps) + J^T (Lambda/T) J`; the simplex rows are eliminated by a null-space
//! basis `Z` (each vehicle's last entry is the row total minus the others), so one Cholesky of
//! `Z^T K Z` (size `dim - nv`) gives the step. Inertia correction: `Z^T (K + delta I) Z` is factorised by
//! Cholesky, `delta` raised (Ipopt's rule) until it succeeds, so the step is a descent direction of the merit function on the
//! null space of `A`. Fraction-to-the-boundary rule, Fiacco–McCormick barrier update, and a
//! backtracking line search on the exact l1 merit `phi_mu(x, t) + nu |g(x) - t|_1`.
//! The simplex rows are linear, so every iterate keeps them (the start is on the simplex).

use super::problem::{Problem, Work};

/// Options of the interior-point method.
#[derive(Debug, Clone, Copy)]
pub struct IpmOptions {
    /// Maximum number of Newton iterations.
    pub max_iter: usize,
    /// Tolerance on the scaled KKT error.
    pub tol: f64,
    /// Initial barrier parameter.
    pub mu0: f64,
    /// Put the CE slacks at their merit-optimal value at each trial point.
    pub slack_reset: bool,
    /// Smallest distance of the start from the floor, as a fraction of the room of a vehicle's
    /// row above its floors (each row is renormalised afterwards; Ipopt's `bound_push` is 1e-2).
    pub bound_push: f64,
    /// Give up once the barrier parameter is at most [`STOP_MU`] and the objective is still above
    /// this value (the caller's incumbent plus a margin: from there a run gains well under 1 %,
    /// so it cannot beat the incumbent). `f64::INFINITY`: never.
    pub stop_above: f64,
    /// Weight of the CE constraints' own-entropy curvature in the Newton matrix (see
    /// [`Problem::hessian_lagrangian_weighted`]): 1 is the exact Hessian of the Lagrangian, 0
    /// leaves out its only negative-definite part (`-lambda_i / q` on the diagonal, from the
    /// reverse-convex entropy term), so the matrix needs little or no inertia correction and
    /// the steps are longer. The KKT conditions, the merit function and the stopping test are
    /// the same either way: only the Newton direction changes.
    pub own_curvature: f64,
}

/// Barrier parameter from which [`IpmOptions::stop_above`] applies (the last barrier stages,
/// where the objective still moves by well under 1 %).
pub const STOP_MU: f64 = 1e-5;

impl Default for IpmOptions {
    fn default() -> Self {
        Self { max_iter: 150, tol: 1e-9, mu0: 0.1, slack_reset: true, bound_push: 0.0, stop_above: f64::INFINITY, own_curvature: 1.0 }
    }
}

/// Outcome of one IPM run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IpmOutcome {
    /// Converged to the KKT tolerance.
    pub converged: bool,
    /// Newton iterations done.
    pub iterations: usize,
}

/// Storage of the IPM, reused between runs.
#[derive(Debug, Clone, Default)]
pub struct Ipm {
    w: Work,
    x: Vec<f64>,
    t: Vec<f64>,
    y: Vec<f64>,
    lam: Vec<f64>,
    z: Vec<f64>,
    g: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    kmat: Vec<f64>,
    rhs: Vec<f64>,
    u: Vec<f64>,
    schur: Vec<f64>,
    dx: Vec<f64>,
    dt: Vec<f64>,
    dy: Vec<f64>,
    dl: Vec<f64>,
    dz: Vec<f64>,
    xt: Vec<f64>,
    tt: Vec<f64>,
    gt: Vec<f64>,
    last_delta: f64,
    red: Vec<usize>,
    last: Vec<usize>,
    dxp: Vec<f64>,
    bz: Vec<f64>,
    kz: Vec<f64>,
    fac: Vec<f64>,
    rz: Vec<f64>,
    st: Vec<f64>,
    jd: Vec<f64>,
    jdx: Vec<f64>,
    bt: Vec<f64>,
    nzl: Vec<usize>,
    kd: Vec<f64>,
    /// Per iteration of the last run: (mu, KKT error, step length, regularisation, objective).
    pub trace: Vec<[f64; 5]>,
}

/// Dot product with independent accumulators (lets the compiler vectorise).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// `y += a x` (lengths equal).
#[inline(always)]
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yv, &xv) in y.iter_mut().zip(x) {
        *yv += a * xv;
    }
}

/// In-place Cholesky of the row-major `n x n` matrix `a` (lower triangle used and overwritten).
/// Left-looking by columns; the rows below the diagonal are done four at a time, sharing the
/// loads of row `j` (each row's dot product accumulates exactly as [`dot`] does).
#[inline(always)]
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let (head, tail) = a.split_at_mut((j + 1) * n);
        let rowj = &mut head[j * n..];
        let d = rowj[j] - dot(&rowj[..j], &rowj[..j]);
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        rowj[j] = d;
        let rj = &rowj[..j];
        let mut quads = tail.chunks_exact_mut(4 * n);
        for q in &mut quads {
            let (r0, r) = q.split_at_mut(n);
            let (r1, r) = r.split_at_mut(n);
            let (r2, r3) = r.split_at_mut(n);
            let s = dot4(rj, &r0[..j], &r1[..j], &r2[..j], &r3[..j]);
            r0[j] = (r0[j] - s[0]) / d;
            r1[j] = (r1[j] - s[1]) / d;
            r2[j] = (r2[j] - s[2]) / d;
            r3[j] = (r3[j] - s[3]) / d;
        }
        for ri in quads.into_remainder().chunks_exact_mut(n) {
            let s = ri[j] - dot(&ri[..j], rj);
            ri[j] = s / d;
        }
    }
    true
}

/// Four dot products with the same `x`, each accumulated exactly as [`dot`] does.
#[inline(always)]
fn dot4(x: &[f64], a: &[f64], b: &[f64], c: &[f64], e: &[f64]) -> [f64; 4] {
    let m = x.len();
    let full = m - m % 8;
    let mut acc = [[0.0f64; 8]; 4];
    let rows = [a, b, c, e];
    let mut k = 0;
    while k < full {
        let xs = &x[k..k + 8];
        for (r, row) in rows.iter().enumerate() {
            let ys = &row[k..k + 8];
            for l in 0..8 {
                acc[r][l] += ys[l] * xs[l];
            }
        }
        k += 8;
    }
    let mut out = [0.0; 4];
    for (r, row) in rows.iter().enumerate() {
        let ac = &acc[r];
        let mut s = ((ac[0] + ac[4]) + (ac[1] + ac[5])) + ((ac[2] + ac[6]) + (ac[3] + ac[7]));
        for t in full..m {
            s += row[t] * x[t];
        }
        out[r] = s;
    }
    out
}

/// Solve `L L^T v = b` in place with the factor of [`cholesky`].
#[inline(always)]
fn chol_solve(l: &[f64], n: usize, b: &mut [f64]) {
    fwd_solve(l, n, b, 0);
    bwd_solve(l, n, b);
}

/// Forward substitution `L w = b` in place; `b[..start]` must be zero (skipped).
#[inline(always)]
fn fwd_solve(l: &[f64], n: usize, b: &mut [f64], start: usize) {
    for i in start..n {
        let s = b[i] - dot(&l[i * n + start..i * n + i], &b[start..i]);
        b[i] = s / l[i * n + i];
    }
}

/// Backward substitution `L^T v = w` in place.
#[inline(always)]
fn bwd_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        let bi = b[i] / l[i * n + i];
        b[i] = bi;
        let row = &l[i * n..i * n + i];
        for (bk, lk) in b[..i].iter_mut().zip(row) {
            *bk -= lk * bi;
        }
    }
}

impl Ipm {
    /// The final iterate of the last run.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Run from `start` (on the simplex, `>= eps`). `on_iterate(x, f)` is called with every
    /// accepted iterate and its objective (the caller keeps the best verified one).
    ///
    /// On x86-64 CPUs with AVX2 the same code runs compiled for AVX2 (four lanes instead of
    /// SSE2's two in the dense kernels: the reduced matrix, its Cholesky factorisation and the
    /// solves). Only the vector width changes: no fused multiply-add is enabled and Rust does not
    /// reassociate, so every operation and its rounding are the same and the iterates are
    /// bit-identical on either path.
    #[allow(unsafe_code)] // audited: the AVX2 path is called only after the CPU check
    pub fn run(&mut self, pb: &Problem, start: &[f64], opt: &IpmOptions, on_iterate: impl FnMut(&[f64], f64)) -> IpmOutcome {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.run_avx2(pb, start, opt, on_iterate) };
        }
        self.run_impl(pb, start, opt, on_iterate)
    }

    /// [`Ipm::run`] compiled for AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)] // audited: see `run`
    unsafe fn run_avx2(&mut self, pb: &Problem, start: &[f64], opt: &IpmOptions, on_iterate: impl FnMut(&[f64], f64)) -> IpmOutcome {
        self.run_impl(pb, start, opt, on_iterate)
    }

    #[inline(always)]
    fn run_impl(&mut self, pb: &Problem, start: &[f64], opt: &IpmOptions, mut on_iterate: impl FnMut(&[f64], f64)) -> IpmOutcome {
        let n = pb.dim();
        let nv = pb.nv;
        let eps = pb.eps;
        // Push the start into the interior, keeping each simplex row.
        self.x.clear();
        self.x.extend_from_slice(start);
        for i in 0..nv {
            let (lo, hi) = (pb.off[i], pb.off[i + 1]);
            let k = (hi - lo) as f64;
            let room = pb.row_tot[i] - k * eps;
            if room <= 0.0 {
                continue;
            }
            let push = (1e-3 * room / k).min(1e-5).max(opt.bound_push * room);
            let mut sum = 0.0;
            for g in lo..hi {
                let v = (self.x[g] - eps).max(push);
                self.x[g] = v;
                sum += v;
            }
            for g in lo..hi {
                self.x[g] = eps + self.x[g] * room / sum;
            }
        }
        let mut mu = opt.mu0;
        pb.eval(&self.x, &mut self.w, &mut self.g);
        self.t.clear();
        self.t.extend(self.g.iter().map(|&g| g.max(1e-4)));
        self.lam.clear();
        self.lam.extend(self.t.iter().map(|&t| (mu / t).min(1.0)));
        self.z.clear();
        self.z.extend(self.x.iter().map(|&x| mu / (x - eps)));
        self.y.clear();
        self.y.resize(nv, 0.0);
        self.grad.resize(n, 0.0);
        self.jac.resize(nv * n, 0.0);
        self.kmat.resize(n * n, 0.0);
        self.rhs.resize(n, 0.0);
        self.u.resize(nv * n, 0.0);
        self.schur.resize(nv * nv, 0.0);
        self.dx.resize(n, 0.0);
        self.dt.resize(nv, 0.0);
        self.dy.resize(nv, 0.0);
        self.dl.resize(nv, 0.0);
        self.dz.resize(n, 0.0);
        self.dxp.resize(nv, 0.0);
        self.bz.resize(n, 0.0);
        self.last_delta = 0.0;
        let mut nu: f64 = 1.0;
        // Least-squares y at the start.
        pb.prepare(&self.x, &mut self.w);
        pb.grad_objective(&self.w, &mut self.grad);
        pb.jacobian(&self.x, &self.w, &mut self.jac);
        for i in 0..nv {
            let (lo, hi) = (pb.off[i], pb.off[i + 1]);
            let mut s = 0.0;
            for g in lo..hi {
                let mut r = self.grad[g] - self.z[g];
                for c in 0..nv {
                    r -= self.jac[c * n + g] * self.lam[c];
                }
                s += r;
            }
            self.y[i] = s / (hi - lo) as f64;
        }
        on_iterate(&self.x, pb.objective_prepared(&self.w));
        let mut it = 0usize;
        self.trace.clear();
        let mut converged = false;
        // `self.w` and `self.gt` hold the accepted trial point's terms and slacks after a step
        // (the line search's last evaluation): the same numbers a fresh evaluation gives.
        let mut w_at_x = false;
        while it < opt.max_iter {
            if w_at_x {
                std::mem::swap(&mut self.g, &mut self.gt);
            } else {
                pb.prepare(&self.x, &mut self.w);
                for i in 0..nv {
                    self.g[i] = pb.slack_prepared(i, &self.x, &self.w);
                }
            }
            let f = pb.objective_prepared(&self.w);
            if mu <= STOP_MU && f > opt.stop_above {
                break;
            }
            pb.grad_objective(&self.w, &mut self.grad);
            pb.jacobian(&self.x, &self.w, &mut self.jac);
            // Residuals. rd = grad f - A^T y - J^T lam - z.
            let mut rd_inf: f64 = 0.0;
            let mut rdmu_inf: f64 = 0.0;
            for gi in 0..n {
                let mut r = self.grad[gi];
                self.rhs[gi] = r;
                let _ = &mut r;
            }
            for c in 0..nv {
                let l = self.lam[c];
                let row = &self.jac[c * n..(c + 1) * n];
                for gi in 0..n {
                    self.rhs[gi] -= row[gi] * l;
                }
            }
            for i in 0..nv {
                for gi in pb.off[i]..pb.off[i + 1] {
                    self.rhs[gi] -= self.y[i];
                }
            }
            // rhs now holds grad f - A^T y - J^T lam.
            let mut comp_inf: f64 = 0.0;
            let mut comp0_inf: f64 = 0.0;
            for gi in 0..n {
                let xs = self.x[gi] - eps;
                rd_inf = rd_inf.max((self.rhs[gi] - self.z[gi]).abs());
                rdmu_inf = rdmu_inf.max((self.rhs[gi] - mu / xs).abs());
                comp_inf = comp_inf.max((xs * self.z[gi] - mu).abs());
                comp0_inf = comp0_inf.max((xs * self.z[gi]).abs());
            }
            let mut rg_inf: f64 = 0.0;
            let mut rg_1 = 0.0;
            for i in 0..nv {
                let r = self.g[i] - self.t[i];
                rg_inf = rg_inf.max(r.abs());
                rg_1 += r.abs();
                comp_inf = comp_inf.max((self.t[i] * self.lam[i] - mu).abs());
                comp0_inf = comp0_inf.max((self.t[i] * self.lam[i]).abs());
            }
            let msum: f64 = self.y.iter().map(|v| v.abs()).sum::<f64>()
                + self.lam.iter().sum::<f64>()
                + self.z.iter().sum::<f64>();
            let sd = (msum / (n + 2 * nv) as f64 / 100.0).max(1.0);
            let err0 = (rd_inf / sd).max(rg_inf).max(comp0_inf / sd);
            if err0 <= opt.tol {
                converged = true;
                break;
            }
            // Monotone barrier update (Ipopt's rule), one decrease per iteration: the barrier
            // error is recomputed at the next iterate.
            let err_mu = (rd_inf / sd).max(rg_inf).max(comp_inf / sd);
            if err_mu <= 10.0 * mu && mu > opt.tol / 10.0 {
                mu = (0.2 * mu).min(mu.powf(1.5)).max(opt.tol / 10.0);
            }
            let _ = rdmu_inf;
            // K = W + Sigma_x + J^T Sigma_t J is never formed in full: H = W + Sigma_x is (the
            // exact Hessian plus the bound term), and the rank-nv CE term enters only the reduced
            // matrix, as (J Z)^T Sigma_t (J Z) (a product of nv-long rows, O(nz^2 nv)).
            pb.hessian_lagrangian_weighted(&self.x, 1.0, &self.lam, opt.own_curvature, &self.w, &mut self.kmat);
            for gi in 0..n {
                self.kmat[gi * n + gi] += self.z[gi] / (self.x[gi] - eps);
            }
            self.st.clear();
            self.st.extend((0..nv).map(|c| self.lam[c] / self.t[c]));
            // rhs b = -(grad f - A^T y - J^T lam - mu/xs) + J^T (mu/t - lam - Sigma_t (g - t)).
            for gi in 0..n {
                self.rhs[gi] = -(self.rhs[gi] - mu / (self.x[gi] - eps));
            }
            for c in 0..nv {
                let coef = mu / self.t[c] - self.lam[c] - self.st[c] * (self.g[c] - self.t[c]);
                let row = &self.jac[c * n..(c + 1) * n];
                for (r, &j) in self.rhs.iter_mut().zip(row) {
                    *r += j * coef;
                }
            }
            // Null-space step: the simplex rows are eliminated by writing each vehicle's last
            // entry as the row total minus the others, `dx = dx_p + Z du` with `dx_p` the
            // row-residual correction on the last entries; the reduced matrix `Z^T K Z` has
            // `dim - nv` rows (no Schur complement, no forward solves per vehicle).
            // Inertia correction on `Z^T (K + delta I) Z` (Ipopt's rule on the null space of A).
            let nz = n - nv;
            self.red.clear();
            self.last.clear();
            for i in 0..nv {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                for g in lo..hi - 1 {
                    self.red.push(g);
                    self.last.push(hi - 1);
                }
            }
            for i in 0..nv {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                let re: f64 = (lo..hi).map(|gi| self.x[gi]).sum::<f64>() - pb.row_tot[i];
                self.dxp[i] = -re;
            }
            // bz = b - H dx_p - J^T Sigma_t J dx_p (dx_p lives on the last entries).
            self.jd.resize(nv, 0.0);
            for c in 0..nv {
                let row = &self.jac[c * n..(c + 1) * n];
                let mut acc = 0.0;
                for i in 0..nv {
                    acc += row[pb.off[i + 1] - 1] * self.dxp[i];
                }
                self.jd[c] = acc * self.st[c];
            }
            // H dx_p by the rows of the last entries (H is symmetric, both triangles filled):
            // contiguous, the same operations in the same order per entry as a loop over
            // `H[gi][last_i]`, and the (usual) exact-zero row residuals are skipped.
            self.bz.copy_from_slice(&self.rhs[..n]);
            for i in 0..nv {
                let d = self.dxp[i];
                if d != 0.0 {
                    let la = pb.off[i + 1] - 1;
                    let hrow = &self.kmat[la * n..(la + 1) * n];
                    for (bz, &h) in self.bz.iter_mut().zip(hrow) {
                        *bz -= h * d;
                    }
                }
            }
            for c in 0..nv {
                let s = self.jd[c];
                if s != 0.0 {
                    let row = &self.jac[c * n..(c + 1) * n];
                    for (bz, &j) in self.bz.iter_mut().zip(row) {
                        *bz -= j * s;
                    }
                }
            }
            // Z^T H Z (lower triangle), then the CE term (J Z)^T Sigma_t (J Z). Row `p` of the
            // reduced matrix is `u_p = H[a] - H[la]` taken at the reduced columns minus the
            // column of each block's last entry: contiguous per vehicle block. The CE term is
            // added row by row from the nv-by-nz matrix `J Z` (zero entries skipped: a vehicle's
            // row of J vanishes outside its own block and its neighbours' member trajectories).
            self.kz.resize(nz * nz, 0.0);
            self.rz.resize(nz, 0.0);
            self.bt.resize(nv * nz, 0.0);
            self.nzl.resize(nv, 0);
            for c in 0..nv {
                let row = &self.jac[c * n..(c + 1) * n];
                let bc = &mut self.bt[c * nz..(c + 1) * nz];
                for p in 0..nz {
                    bc[p] = row[self.red[p]] - row[self.last[p]];
                }
                self.nzl[c] = bc.iter().position(|&v| v != 0.0).unwrap_or(nz);
            }
            self.u.resize(n, 0.0);
            for p in 0..nz {
                let (a, la) = (self.red[p], self.last[p]);
                self.rz[p] = self.bz[a] - self.bz[la];
                {
                    let ha = &self.kmat[a * n..(a + 1) * n];
                    let hla = &self.kmat[la * n..(la + 1) * n];
                    for ((u, &x), &y) in self.u.iter_mut().zip(ha).zip(hla) {
                        *u = x - y;
                    }
                }
                let kzp = &mut self.kz[p * nz..p * nz + p + 1];
                // Reduced columns 0..=p block by block (vehicle i: columns off[i] - i ..
                // off[i+1] - 1 - i, the block's last entry off[i+1] - 1 is eliminated).
                let mut q0 = 0usize;
                for i in 0..nv {
                    if q0 > p {
                        break;
                    }
                    let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                    let len = (hi - 1 - lo).min(p + 1 - q0);
                    let ul = self.u[hi - 1];
                    for (k, &uv) in kzp[q0..q0 + len].iter_mut().zip(&self.u[lo..lo + len]) {
                        *k = uv - ul;
                    }
                    q0 += hi - 1 - lo;
                }
            }
            // The CE term, four rows at a time: row `p` gets `v_p (J Z)_c[first..=p]` for every
            // vehicle `c` in turn (the same operations in the same order per entry as row by
            // row), the four rows sharing the loads of `(J Z)_c` on their common columns.
            let mut p0 = 0usize;
            while p0 < nz {
                let pe = (p0 + 4).min(nz);
                for c in 0..nv {
                    let first = self.nzl[c];
                    if first >= pe {
                        continue;
                    }
                    let bc = &self.bt[c * nz..(c + 1) * nz];
                    let s = self.st[c];
                    if pe == p0 + 4 && first <= p0 {
                        let v = [bc[p0] * s, bc[p0 + 1] * s, bc[p0 + 2] * s, bc[p0 + 3] * s];
                        if v.iter().all(|&x| x != 0.0) {
                            let (r0, rest) = self.kz[p0 * nz..(p0 + 4) * nz].split_at_mut(nz);
                            let (r1, rest) = rest.split_at_mut(nz);
                            let (r2, r3) = rest.split_at_mut(nz);
                            for ((((a, b), c2), d), &x) in r0[first..=p0]
                                .iter_mut()
                                .zip(&mut r1[first..=p0])
                                .zip(&mut r2[first..=p0])
                                .zip(&mut r3[first..=p0])
                                .zip(&bc[first..=p0])
                            {
                                *a += v[0] * x;
                                *b += v[1] * x;
                                *c2 += v[2] * x;
                                *d += v[3] * x;
                            }
                            // Each row's columns past p0 (up to its diagonal).
                            r1[p0 + 1] += v[1] * bc[p0 + 1];
                            r2[p0 + 1] += v[2] * bc[p0 + 1];
                            r2[p0 + 2] += v[2] * bc[p0 + 2];
                            r3[p0 + 1] += v[3] * bc[p0 + 1];
                            r3[p0 + 2] += v[3] * bc[p0 + 2];
                            r3[p0 + 3] += v[3] * bc[p0 + 3];
                            continue;
                        }
                    }
                    for p in p0.max(first)..pe {
                        let v = bc[p] * s;
                        if v != 0.0 {
                            axpy(&mut self.kz[p * nz + first..p * nz + p + 1], v, &bc[first..=p]);
                        }
                    }
                }
                p0 = pe;
            }
            // Ipopt's rule, except that delta = 0 is skipped while the last step needed a shift
            // (the reverse-convex CE terms make W indefinite at almost every iterate).
            let mut delta = if self.last_delta > 0.0 { (self.last_delta / 3.0).max(1e-20) } else { 0.0 };
            self.fac.resize(nz * nz, 0.0);
            let factored = loop {
                self.fac.copy_from_slice(&self.kz);
                if delta > 0.0 {
                    // Z^T (delta I) Z: delta (I + 1 1^T) on each vehicle's block (the reduced
                    // columns off[i] - i .. off[i+1] - 1 - i), nothing outside the blocks.
                    for i in 0..nv {
                        let (b0, b1) = (pb.off[i] - i, pb.off[i + 1] - 1 - i);
                        for p in b0..b1 {
                            for q in b0..p {
                                self.fac[p * nz + q] += delta;
                            }
                            self.fac[p * nz + p] += delta * 2.0;
                        }
                    }
                }
                if cholesky(&mut self.fac, nz) {
                    break true;
                }
                delta = if delta == 0.0 {
                    1e-4
                } else if self.last_delta == 0.0 {
                    delta * 100.0
                } else {
                    delta * 8.0
                };
                if delta > 1e40 {
                    break false;
                }
            };
            if !factored {
                break;
            }
            self.last_delta = delta;
            chol_solve(&self.fac, nz, &mut self.rz);
            for i in 0..nv {
                self.dx[pb.off[i + 1] - 1] = self.dxp[i];
            }
            for p in 0..nz {
                self.dx[self.red[p]] = self.rz[p];
                self.dx[self.last[p]] -= self.rz[p];
            }
            // J dx (for the slack steps) and Sigma_t J dx.
            self.jdx.resize(nv, 0.0);
            for c in 0..nv {
                let v = dot(&self.jac[c * n..(c + 1) * n], &self.dx);
                self.jdx[c] = v;
                self.jd[c] = v * self.st[c];
            }
            // Simplex multipliers: (K + delta I) dx - b = A^T dy, averaged over each block.
            // Row by row of J (contiguous; per entry the same operations in the same order as
            // a loop over the column `J[.][a]`).
            self.kd.resize(n, 0.0);
            for a in 0..n {
                self.kd[a] = delta * self.dx[a] - self.rhs[a] + dot(&self.kmat[a * n..(a + 1) * n], &self.dx);
            }
            for c in 0..nv {
                let s = self.jd[c];
                let row = &self.jac[c * n..(c + 1) * n];
                for (k, &j) in self.kd.iter_mut().zip(row) {
                    *k += j * s;
                }
            }
            for i in 0..nv {
                let (lo, hi) = (pb.off[i], pb.off[i + 1]);
                let mut acc = 0.0;
                for a in lo..hi {
                    acc += self.kd[a];
                }
                self.dy[i] = acc / (hi - lo) as f64;
            }
            // Slack and multiplier steps.
            for c in 0..nv {
                self.dt[c] = self.jdx[c] + (self.g[c] - self.t[c]);
                self.dl[c] = mu / self.t[c] - self.lam[c] - self.st[c] * self.dt[c];
            }
            for gi in 0..n {
                let xs = self.x[gi] - eps;
                self.dz[gi] = mu / xs - self.z[gi] - self.z[gi] / xs * self.dx[gi];
            }
            let tau = (1.0 - mu).max(0.99);
            let mut ap: f64 = 1.0;
            for gi in 0..n {
                if self.dx[gi] < 0.0 {
                    ap = ap.min(-tau * (self.x[gi] - eps) / self.dx[gi]);
                }
            }
            for c in 0..nv {
                if self.dt[c] < 0.0 {
                    ap = ap.min(-tau * self.t[c] / self.dt[c]);
                }
            }
            let mut ad: f64 = 1.0;
            for gi in 0..n {
                if self.dz[gi] < 0.0 {
                    ad = ad.min(-tau * self.z[gi] / self.dz[gi]);
                }
            }
            for c in 0..nv {
                if self.dl[c] < 0.0 {
                    ad = ad.min(-tau * self.lam[c] / self.dl[c]);
                }
            }
            // Merit line search.
            let mut dphi = 0.0;
            for gi in 0..n {
                dphi += (self.grad[gi] - mu / (self.x[gi] - eps)) * self.dx[gi];
            }
            for c in 0..nv {
                dphi -= mu / self.t[c] * self.dt[c];
            }
            let lmax = self.lam.iter().zip(&self.dl).map(|(l, d)| (l + d).abs()).fold(0.0, f64::max);
            nu = nu.max(1.1 * lmax + 1e-6);
            if rg_1 > 1e-14 && dphi - nu * rg_1 > -1e-12 * (1.0 + f.abs()) {
                nu = (dphi + 1e-8) / (0.5 * rg_1);
            }
            let dmerit = dphi - nu * rg_1;
            let barrier = |x: &[f64], t: &[f64]| -> f64 {
                let mut b = 0.0;
                for &v in x {
                    b -= mu * (v - eps).ln();
                }
                for &v in t {
                    b -= mu * v.ln();
                }
                b
            };
            let phi0 = f + barrier(&self.x, &self.t) + nu * rg_1;
            let mut alpha = ap;
            let mut accepted = false;
            for _ in 0..40 {
                self.xt.clear();
                self.xt.extend(self.x.iter().zip(&self.dx).map(|(x, d)| x + alpha * d));
                self.tt.clear();
                self.tt.extend(self.t.iter().zip(&self.dt).map(|(t, d)| t + alpha * d));
                let ft = pb.eval(&self.xt, &mut self.w, &mut self.gt);
                // Merit-optimal slacks at the trial point: for `g > 0` the minimiser of
                // `-mu log t + nu |g - t|` is `t = g` (when `nu g >= mu`), which removes the
                // linearisation error of `g` from the merit (no Maratos-type stalls).
                if opt.slack_reset {
                    for c in 0..nv {
                        if self.gt[c] > 0.0 && nu * self.gt[c] >= mu {
                            self.tt[c] = self.gt[c];
                        }
                    }
                }
                let rg: f64 = self.gt.iter().zip(&self.tt).map(|(g, t)| (g - t).abs()).sum();
                let phi = ft + barrier(&self.xt, &self.tt) + nu * rg;
                if phi.is_finite() && phi <= phi0 + 1e-4 * alpha * dmerit.min(0.0) + 1e-14 * phi0.abs() {
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            it += 1;
            self.trace.push([mu, err0, if accepted { alpha } else { -alpha }, delta, f]);
            if !accepted {
                break;
            }
            std::mem::swap(&mut self.x, &mut self.xt);
            std::mem::swap(&mut self.t, &mut self.tt);
            w_at_x = true;
            for c in 0..nv {
                self.y[c] += alpha * self.dy[c];
                self.lam[c] = (self.lam[c] + ad * self.dl[c]).max(1e-300);
            }
            for gi in 0..n {
                let xs = self.x[gi] - eps;
                let zn = (self.z[gi] + ad * self.dz[gi]).max(1e-300);
                self.z[gi] = zn.clamp(mu / (1e10 * xs), 1e10 * mu / xs);
            }
            for c in 0..nv {
                let tc = self.t[c];
                self.lam[c] = self.lam[c].clamp(mu / (1e10 * tc), 1e10 * mu / tc);
            }
            on_iterate(&self.x, pb.objective_prepared(&self.w));
            // Stall test: at a small barrier parameter, stop when ten iterations gained less
            // than 1e-4 relative in the objective (tiny steps near a degenerate local optimum).
            let nt = self.trace.len();
            if mu <= 1e-5 && nt > 10 {
                let (fa, fb) = (self.trace[nt - 11][4], self.trace[nt - 1][4]);

                if fa - fb <= 1e-4 * fb.abs() + 1e-12 {
                    break;
                }
            }
        }
        IpmOutcome { converged, iterations: it }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::ce::gen::{generate, GenParams, Regime};

    /// From `p0` on `metres_n32_k13` (`ceim bench --only dense`), the Newton matrix without the
    /// CE constraints' own-entropy curvature (`own_curvature` 0) converges in fewer iterations
    /// than the exact Hessian, to a lower local optimum (40 iterations to 51.201 against 63 to
    /// 51.679 when this was written).
    #[test]
    fn convex_part_newton_matrix_converges_faster_from_p0() {
        let inst = generate(&GenParams { vehicles: 32, trajectories: 13, regime: Regime::Metres, seed: 1000 + 320 + 13 });
        let mut full = Problem::default();
        full.compile_from(&inst).unwrap();
        let comps = full.components();
        assert_eq!(comps.len(), 1);
        let (pb, _) = full.reduce(&comps[0]);
        let mut w = Work::default();
        let mut run = |own_curvature: f64| {
            let mut ipm = Ipm::default();
            let out = ipm.run(&pb, &pb.p0, &IpmOptions { own_curvature, ..IpmOptions::default() }, |_, _| {});
            (out, pb.objective(ipm.x(), &mut w))
        };
        let (exact, f_exact) = run(1.0);
        let (convex, f_convex) = run(0.0);
        assert!(exact.converged && convex.converged, "{exact:?} {convex:?}");
        assert!(convex.iterations * 5 <= exact.iterations * 4, "{convex:?} against {exact:?}");
        assert!(f_convex <= f_exact + 1e-9, "{f_convex} > {f_exact}");
    }

    /// The AVX2 build of the method (taken by `run` where the CPU has it) and the portable one
    /// give bit-identical iterates.
    #[test]
    fn vector_paths_are_bit_identical() {
        for (vehicles, trajectories, seed) in [(8, 13, 1), (16, 34, 2), (6, 89, 3)] {
            let inst = generate(&GenParams { vehicles, trajectories, regime: Regime::Metres, seed });
            let mut full = Problem::default();
            full.compile_from(&inst).unwrap();
            let (pb, _) = full.reduce(&full.components()[0]);
            let opt = IpmOptions::default();
            let (mut a, mut b) = (Ipm::default(), Ipm::default());
            let (mut xa, mut xb) = (Vec::new(), Vec::new());
            let oa = a.run(&pb, &pb.p0, &opt, |x, _| xa.extend_from_slice(x));
            let ob = b.run_impl(&pb, &pb.p0, &opt, |x, _| xb.extend_from_slice(x));
            assert!(oa.iterations > 3, "{oa:?}");
            assert_eq!(oa, ob);
            assert_eq!(xa.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), xb.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
            assert_eq!(format!("{:?}", a.trace), format!("{:?}", b.trace));
        }
    }
}
