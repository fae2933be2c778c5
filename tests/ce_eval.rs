//! The compiled evaluation kernels against a straightforward re-evaluation from the format's
//! formulas, and finite-difference checks of the gradient, Jacobian and Hessian.

use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeInstance, Problem, Work};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Objective and CE slacks straight from `shared/formats/ce-instance.md`.
fn brute(inst: &CeInstance, p: &[Vec<f64>]) -> (f64, Vec<f64>) {
    let big_p = |i: usize, q: &[f64], tr: &[usize]| -> f64 {
        let _ = i;
        tr.iter().map(|&n| q[n]).sum()
    };
    let mut obj = 0.0;
    for rp in &inst.risk_points {
        obj += rp.members.iter().map(|m| big_p(m.vehicle, &p[m.vehicle], &m.trajectories)).product::<f64>();
    }
    let u = |i: usize, q: &[f64]| -> f64 {
        let v = &inst.vehicles[i];
        let mut u: f64 = q.iter().zip(&v.s).map(|(&qn, &sn)| qn * qn.ln() + qn * sn).sum();
        for rp in &inst.risk_points {
            for (a, m) in rp.members.iter().enumerate() {
                if m.vehicle != i {
                    continue;
                }
                let qm = big_p(i, q, &m.trajectories);
                let c = if m.d <= inst.d_tor { 1.0 - qm } else { qm };
                let others: f64 = rp
                    .members
                    .iter()
                    .enumerate()
                    .filter(|(b, _)| *b != a)
                    .map(|(_, o)| big_p(o.vehicle, &p[o.vehicle], &o.trajectories))
                    .product();
                u -= c * others;
            }
        }
        u
    };
    let slack = (0..inst.vehicles.len()).map(|i| u(i, &p[i]) - u(i, &inst.vehicles[i].p0)).collect();
    (obj, slack)
}

fn random_point(inst: &CeInstance, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    inst.vehicles
        .iter()
        .map(|v| {
            let k = v.p0.len();
            let w: Vec<f64> = (0..k).map(|_| rng.random_range(0.01..1.0f64).powi(3)).collect();
            let s: f64 = w.iter().sum();
            w.iter().map(|x| inst.epsilon + (1.0 - k as f64 * inst.epsilon) * x / s).collect()
        })
        .collect()
}

fn instances() -> Vec<CeInstance> {
    let mut v = Vec::new();
    for (n, k, r, seed) in [(2, 13, Regime::Cells, 1), (3, 7, Regime::Metres, 2), (5, 13, Regime::Metres, 3), (6, 5, Regime::Cells, 4)] {
        v.push(generate(&GenParams { vehicles: n, trajectories: k, regime: r, seed }));
    }
    v
}

#[test]
fn objective_and_slacks_equal_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut pb = Problem::default();
    let mut w = Work::default();
    let mut slack = Vec::new();
    for inst in instances() {
        assert!(inst.risk_points.len() > 0);
        assert!(inst.risk_points.iter().any(|r| r.members.len() == 3) || inst.vehicles.len() < 3);
        pb.compile_from(&inst).unwrap();
        // At p0 all slacks are zero.
        pb.eval(&pb.p0.clone(), &mut w, &mut slack);
        assert!(slack.iter().all(|g| g.abs() < 1e-12), "{slack:?}");
        for _ in 0..5 {
            let p = random_point(&inst, &mut rng);
            let flat: Vec<f64> = p.iter().flatten().cloned().collect();
            let f = pb.eval(&flat, &mut w, &mut slack);
            let (fb, sb) = brute(&inst, &p);
            assert!((f - fb).abs() <= 1e-12 * fb.abs().max(1.0), "{f} vs {fb}");
            for (a, b) in slack.iter().zip(&sb) {
                assert!((a - b).abs() <= 1e-10 * b.abs().max(1.0), "{a} vs {b}");
            }
        }
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut pb = Problem::default();
    let mut w = Work::default();
    let mut slack = Vec::new();
    let mut slack2 = Vec::new();
    for inst in instances() {
        pb.compile_from(&inst).unwrap();
        let n = pb.dim();
        let nv = pb.nv;
        let x: Vec<f64> = random_point(&inst, &mut rng).into_iter().flatten().map(|q| q + 0.01).collect();
        let lambda: Vec<f64> = (0..nv).map(|_| rng.random_range(0.0..2.0)).collect();
        pb.prepare(&x, &mut w);
        let mut grad = vec![0.0; n];
        pb.grad_objective(&w, &mut grad);
        let mut jac = vec![0.0; nv * n];
        pb.jacobian(&x, &w, &mut jac);
        let mut hess = vec![0.0; n * n];
        pb.hessian_lagrangian(&x, 1.0, &lambda, &w, &mut hess);
        let h = 1e-6;
        // Gradient of the Lagrangian at x, for the Hessian check.
        let lag_grad = |pb: &Problem, x: &[f64], w: &mut Work| -> Vec<f64> {
            pb.prepare(x, w);
            let mut g = vec![0.0; n];
            pb.grad_objective(w, &mut g);
            let mut j = vec![0.0; nv * n];
            pb.jacobian(x, w, &mut j);
            for c in 0..nv {
                for a in 0..n {
                    g[a] -= lambda[c] * j[c * n + a];
                }
            }
            g
        };
        for a in 0..n {
            let mut xp = x.clone();
            xp[a] += h;
            let mut xm = x.clone();
            xm[a] -= h;
            let fp = pb.eval(&xp, &mut w, &mut slack);
            let fm = pb.eval(&xm, &mut w, &mut slack2);
            let fd = (fp - fm) / (2.0 * h);
            assert!((fd - grad[a]).abs() < 1e-6 * (1.0 + fd.abs()), "grad[{a}] {} vs fd {fd}", grad[a]);
            for c in 0..nv {
                let fdj = (slack[c] - slack2[c]) / (2.0 * h);
                let an = jac[c * n + a];
                assert!((fdj - an).abs() < 1e-5 * (1.0 + fdj.abs()), "jac[{c},{a}] {an} vs fd {fdj}");
            }
            let gp = lag_grad(&pb, &xp, &mut w);
            let gm = lag_grad(&pb, &xm, &mut w);
            for b in 0..n {
                let fdh = (gp[b] - gm[b]) / (2.0 * h);
                let an = hess[a * n + b];
                assert!((fdh - an).abs() < 1e-4 * (1.0 + fdh.abs()), "hess[{a},{b}] {an} vs fd {fdh}");
            }
        }
    }
}

#[test]
fn incremental_update_equals_full_prepare() {
    // `Problem::update_vehicle` (the pure search's incremental evaluation) gives the same numbers,
    // bit for bit, as a full `prepare`, on compiled and on reduced problems.
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut full = Problem::default();
    let (mut wi, mut wf) = (Work::default(), Work::default());
    for inst in instances() {
        full.compile_from(&inst).unwrap();
        let comps = full.components();
        let mut problems = vec![full.clone()];
        problems.extend(comps.iter().map(|c| full.reduce(c).0));
        for pb in &problems {
            let mut x = pb.p0.clone();
            pb.prepare(&x, &mut wi);
            for step in 0..40 {
                let i = rng.random_range(0..pb.nv);
                let k = pb.off[i + 1] - pb.off[i];
                if step % 2 == 0 {
                    pb.set_pure(&mut x, i, rng.random_range(0..k));
                } else {
                    // A random mixed row on the vehicle's (possibly reduced) simplex.
                    let w: Vec<f64> = (0..k).map(|_| rng.random_range(0.01..1.0f64)).collect();
                    let s: f64 = w.iter().sum();
                    let room = pb.row_tot[i] - k as f64 * pb.eps;
                    for (g, wg) in (pb.off[i]..pb.off[i + 1]).zip(&w) {
                        x[g] = pb.eps + room * wg / s;
                    }
                }
                pb.update_vehicle(i, &x, &mut wi);
                pb.prepare(&x, &mut wf);
                assert_eq!(wi.psum, wf.psum);
                assert_eq!(wi.prod, wf.prod);
                assert_eq!(wi.rest, wf.rest);
                for j in 0..pb.nv {
                    assert_eq!(pb.slack_prepared(j, &x, &wi), pb.slack_prepared(j, &x, &wf));
                }
            }
        }
    }
}

#[test]
fn objective_lower_bound_is_a_lower_bound() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut pb = Problem::default();
    let mut w = Work::default();
    for inst in instances() {
        pb.compile_from(&inst).unwrap();
        let lb = pb.objective_lower_bound();
        assert!(lb > 0.0);
        // At p0, at random points and at random vertex profiles.
        assert!(pb.objective(&pb.p0.clone(), &mut w) >= lb);
        for _ in 0..20 {
            let p = random_point(&inst, &mut rng);
            let flat: Vec<f64> = p.iter().flatten().cloned().collect();
            assert!(pb.objective(&flat, &mut w) >= lb * (1.0 - 1e-12));
            let mut v = pb.p0.clone();
            for i in 0..pb.nv {
                let k = pb.off[i + 1] - pb.off[i];
                pb.set_pure(&mut v, i, rng.random_range(0..k));
            }
            assert!(pb.objective(&v, &mut w) >= lb * (1.0 - 1e-12));
        }
        // The reduced problems' bounds add up to at most the full one's (each reduced bound is
        // a bound of its component's risk points).
        let parts: f64 = pb.components().iter().map(|c| pb.reduce(c).0.objective_lower_bound()).sum();
        assert!(parts <= lb * (1.0 + 1e-12) && parts >= lb * (1.0 - 1e-12), "{parts} vs {lb}");
    }
}
