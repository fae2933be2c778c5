//! Seeded generator of crossroad-like CE instances for tests and benchmarks (pure code).
//!
//! Model: vehicle `i` approaches the junction along a path; trajectory `n` of its library reaches
//! a conflict cell with a delay `delay_n` (0 = no holding, larger = more holding steps), covers
//! fewer cells when it holds longer (`s` smaller), and is preferred by an MNL over `s`. Every pair
//! of vehicles from different approaches has a conflict cell at a base time per vehicle; the
//! space-time cells where both vehicles' trajectories sit at the same time are the risk points.
//! Some cells in the junction centre are shared by three vehicles.

use super::{CeInstance, CeMember, CeRiskPoint, CeVehicle};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Which regime of the CE constraints the generated `s` puts the instance in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// `s` in cells: the CE constraints are slack at most pure profiles.
    Cells,
    /// `s` in metres (cells x 5 m): the CE constraints bind.
    Metres,
}

/// Parameters of [`generate`].
#[derive(Debug, Clone, Copy)]
pub struct GenParams {
    /// Number of vehicles.
    pub vehicles: usize,
    /// Trajectories per vehicle.
    pub trajectories: usize,
    /// Regime (unit of `s`).
    pub regime: Regime,
    /// RNG seed.
    pub seed: u64,
}

/// A random crossroad-like `ce-instance/1` (deterministic for given parameters).
pub fn generate(p: &GenParams) -> CeInstance {
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed ^ 0x00ce_00ce);
    let k = p.trajectories.max(1);
    let nv = p.vehicles;
    let eps = 1e-4;
    let scale = match p.regime {
        Regime::Cells => 1.0,
        Regime::Metres => 5.0,
    };
    let max_delay = ((k as f64).log2().ceil() as usize).max(2);
    let mut delays: Vec<Vec<usize>> = Vec::with_capacity(nv);
    let mut vehicles = Vec::with_capacity(nv);
    for i in 0..nv {
        let mut dl = Vec::with_capacity(k);
        let mut s = Vec::with_capacity(k);
        let mut util = Vec::with_capacity(k);
        let base_len = 6.0 + rng.random_range(0.0..3.0);
        for n in 0..k {
            // Delay grows with n on average (like the m-bonacci library: few fast, many slow).
            let d = ((n as f64 + 1.0).log2().floor() as usize + rng.random_range(0..2)).min(max_delay);
            dl.push(d);
            let cells = (base_len - d as f64 + rng.random_range(-0.5..0.5)).max(1.0);
            s.push(cells * scale);
            util.push(0.8 * cells + rng.random_range(-0.7..0.7));
        }
        let mx = util.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = util.iter().map(|u| (u - mx).exp()).collect();
        let tot: f64 = w.iter().sum();
        let floor = 2.0 * eps;
        let mut p0: Vec<f64> = w.iter().map(|x| floor + (1.0 - floor * k as f64) * x / tot).collect();
        let sum: f64 = p0.iter().sum();
        p0.iter_mut().for_each(|q| *q /= sum);
        vehicles.push(CeVehicle { id: format!("v{i}"), p0, s });
        delays.push(dl);
    }
    let approach: Vec<usize> = (0..nv).map(|i| i % 4).collect();
    let mut risk_points = Vec::new();
    let members_at = |i: usize, t: usize, base: usize| -> Vec<usize> {
        (0..k).filter(|&n| base + delays[i][n] == t || base + delays[i][n] + 1 == t).collect()
    };
    let mut cell_x = 0i64;
    for i in 0..nv {
        for j in (i + 1)..nv {
            if approach[i] == approach[j] && rng.random_range(0.0..1.0) < 0.7 {
                continue;
            }
            if nv > 2 && rng.random_range(0.0..1.0) < 0.25 {
                continue;
            }
            cell_x += 1;
            let bi = rng.random_range(0..3usize) + i / 4;
            let bj = rng.random_range(0..3usize) + j / 4;
            let di = rng.random_range(0..5u32);
            let dj = rng.random_range(0..5u32);
            for t in 0..(max_delay + 6) {
                let mi = members_at(i, t, bi);
                let mj = members_at(j, t, bj);
                if mi.is_empty() || mj.is_empty() {
                    continue;
                }
                risk_points.push(CeRiskPoint {
                    cell: [cell_x, 0, t as i64],
                    members: vec![
                        CeMember { vehicle: i, trajectories: mi, d: di },
                        CeMember { vehicle: j, trajectories: mj, d: dj },
                    ],
                });
            }
        }
    }
    // Triple cells in the centre.
    if nv >= 3 {
        let triples = nv / 3;
        for _ in 0..triples {
            let a = rng.random_range(0..nv);
            let b = (a + 1 + rng.random_range(0..nv - 1)) % nv;
            let mut c = rng.random_range(0..nv);
            while c == a || c == b {
                c = (c + 1) % nv;
            }
            cell_x += 1;
            let t = rng.random_range(1..(max_delay + 2));
            let base = [rng.random_range(0..2usize), rng.random_range(0..2usize), rng.random_range(0..2usize)];
            let mut members = Vec::new();
            for (q, &v) in [a, b, c].iter().enumerate() {
                let tr = members_at(v, t, base[q]);
                if tr.is_empty() {
                    break;
                }
                members.push(CeMember { vehicle: v, trajectories: tr, d: rng.random_range(0..5u32) });
            }
            if members.len() == 3 {
                risk_points.push(CeRiskPoint { cell: [cell_x, 1, t as i64], members });
            }
        }
    }
    CeInstance { format: "ce-instance/1".into(), epsilon: eps, d_tor: 2, vehicles, risk_points }
}
