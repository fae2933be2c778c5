//! Bernstein/Bézier helpers: binomials, the Gram matrix of the Bernstein basis, forward
//! differences, the exact jerk Hessian, de Casteljau evaluation and degree elevation.

/// Largest supported degree (matches `PlannerSettings::bezier_degree`'s range).
pub const MAX_DEGREE: usize = 9;

/// Binomial coefficient as f64 (exact for the small arguments used here).
pub fn binom(n: usize, k: usize) -> f64 {
    if k > n {
        return 0.0;
    }
    let k = k.min(n - k);
    let mut r = 1.0;
    for i in 0..k {
        r = r * (n - i) as f64 / (i + 1) as f64;
    }
    r.round()
}

/// Falling factorial `n (n-1) ... (n-k+1)`.
pub fn falling(n: usize, k: usize) -> f64 {
    (0..k).map(|i| (n - i) as f64).product()
}

/// Gram matrix of the degree-`m` Bernstein basis on `[0, 1]`:
/// `G_ij = ∫ b_i b_j ds = C(m,i) C(m,j) / ((2m+1) C(2m, i+j))`, row-major `(m+1)²`.
pub fn gram(m: usize) -> Vec<f64> {
    let k = m + 1;
    let mut g = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..k {
            g[i * k + j] = binom(m, i) * binom(m, j) / ((2 * m + 1) as f64 * binom(2 * m, i + j));
        }
    }
    g
}

/// Coefficients of the `k`-th forward difference `Δ^k p_j = Σ_l c_l p_{j+l}`, `l = 0..=k`.
pub fn diff_coeffs(k: usize) -> Vec<f64> {
    (0..=k).map(|l| if (k - l).is_multiple_of(2) { binom(k, l) } else { -binom(k, l) }).collect()
}

/// Hessian `H` (row-major `(n+1)²`) of `∫_0^1 |d³B/ds³|² ds = (n(n-1)(n-2))² pᵀ H p`, i.e.
/// `H = D3ᵀ G_{n-3} D3`. For a piece of duration `T` the jerk cost in time is
/// `(n(n-1)(n-2))² / T⁵ · pᵀ H p`.
pub fn jerk_hessian(n: usize) -> Vec<f64> {
    let k = n + 1;
    let m = n - 3;
    let g = gram(m);
    let c = diff_coeffs(3);
    // D3: (m+1) × (n+1), row j has c_l at column j+l.
    let mut d = vec![0.0; (m + 1) * k];
    for j in 0..=m {
        for (l, cl) in c.iter().enumerate() {
            d[j * k + j + l] = *cl;
        }
    }
    let mut h = vec![0.0; k * k];
    for a in 0..k {
        for b in 0..k {
            let mut s = 0.0;
            for i in 0..=m {
                for j in 0..=m {
                    s += d[i * k + a] * g[i * (m + 1) + j] * d[j * k + b];
                }
            }
            h[a * k + b] = s;
        }
    }
    h
}

/// Value at `s ∈ [0,1]` of the Bézier curve with control points `p` (de Casteljau; every step
/// is a convex combination, so the value stays in the hull of `p` to rounding).
pub fn de_casteljau(p: &[f64], s: f64) -> f64 {
    let n = p.len();
    if n == 0 {
        return 0.0;
    }
    let mut w = [0.0; MAX_DEGREE + 1];
    w[..n].copy_from_slice(p);
    for r in 1..n {
        for i in 0..n - r {
            w[i] = (1.0 - s) * w[i] + s * w[i + 1];
        }
    }
    w[0]
}

/// Control points of the `k`-th derivative with respect to `s` (unscaled by time):
/// `falling(n, k) · Δ^k p_j`, `j = 0..=n-k`.
pub fn derivative_points(p: &[f64], k: usize) -> ([f64; MAX_DEGREE + 1], usize) {
    let n = p.len() - 1;
    let mut w = [0.0; MAX_DEGREE + 1];
    w[..=n].copy_from_slice(p);
    let mut len = n + 1;
    for r in 0..k {
        for i in 0..len - 1 {
            w[i] = (n - r) as f64 * (w[i + 1] - w[i]);
        }
        len -= 1;
    }
    (w, len)
}

/// Elevates a Bézier control polygon to degree `target` (`target ≥ p.len() - 1`).
pub fn elevate(p: &[f64], target: usize) -> Vec<f64> {
    let mut q = p.to_vec();
    while q.len() - 1 < target {
        let m = q.len() - 1; // current degree
        let mut r = Vec::with_capacity(m + 2);
        r.push(q[0]);
        for i in 1..=m {
            let a = i as f64 / (m + 1) as f64;
            r.push(a * q[i - 1] + (1.0 - a) * q[i]);
        }
        r.push(q[m]);
        q = r;
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binomials() {
        assert_eq!(binom(5, 2), 10.0);
        assert_eq!(binom(10, 5), 252.0);
        assert_eq!(binom(3, 4), 0.0);
    }

    #[test]
    fn gram_integrates_partition_of_unity() {
        // Σ_ij G_ij = ∫ (Σ b_i)² = 1
        for m in 1..7 {
            let s: f64 = gram(m).iter().sum();
            assert!((s - 1.0).abs() < 1e-12, "m = {m}: {s}");
        }
    }

    #[test]
    fn jerk_of_cubic_term() {
        // x(s) = s³ in degree 5: control points from the power basis; x''' = 6, ∫ 36 = 36.
        // Bernstein coefficients of s³ in degree 5: C(i,3)/C(5,3).
        let p: Vec<f64> = (0..=5).map(|i| binom(i, 3) / binom(5, 3)).collect();
        let h = jerk_hessian(5);
        let mut q = 0.0;
        for a in 0..6 {
            for b in 0..6 {
                q += p[a] * h[a * 6 + b] * p[b];
            }
        }
        let cost = falling(5, 3).powi(2) * q;
        assert!((cost - 36.0).abs() < 1e-9, "{cost}");
        let (d, len) = derivative_points(&p, 3);
        assert_eq!(len, 3);
        assert!((de_casteljau(&d[..len], 0.37) - 6.0).abs() < 1e-12);
    }

    #[test]
    fn elevation_keeps_curve() {
        let p = [0.0, 1.0, 3.0];
        let q = elevate(&p, 5);
        for s in [0.0, 0.2, 0.5, 0.9, 1.0] {
            assert!((de_casteljau(&p, s) - de_casteljau(&q, s)).abs() < 1e-12);
        }
    }
}
