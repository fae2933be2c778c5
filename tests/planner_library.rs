//! Trajectory library (Alg. 1), preferences (eq. 5) and the risk map against brute force.

use ceim::core::ids::{Cell, StCell};
use ceim::core::library::{comfort, library_size_bound, preferences, TrajectoryLibrary};
use ceim::core::risk::{LibraryCells, RiskMap};
use ceim::core::settings::{EfficiencyUnit, Preference, RiskForm};
use ceim::core::units::Meters;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet};

/// Every sequence from `l` that advances by 0 or 1 per step, holds each point at most `m` steps
/// except the last path point (parking), never passes `last`; in lexicographically descending order.
fn brute_library(l: u32, last: u32, m: u32, n: usize) -> Vec<Vec<u32>> {
    let mut out = Vec::new();
    let mut stack = vec![vec![l]];
    while let Some(s) = stack.pop() {
        if s.len() == n {
            out.push(s);
            continue;
        }
        let x = *s.last().unwrap();
        let run = s.iter().rev().take_while(|&&y| y == x).count() as u32;
        if x < last {
            let mut a = s.clone();
            a.push(x + 1);
            stack.push(a);
        }
        if run < m || x == last {
            let mut b = s.clone();
            b.push(x);
            stack.push(b);
        }
    }
    out.sort();
    out.reverse();
    out
}

#[test]
fn library_sizes_follow_m_bonacci() {
    for (m, n, k) in [(2, 6, 13), (2, 10, 89), (3, 8, 81), (1, 7, 1), (4, 6, 29), (2, 12, 233)] {
        assert_eq!(library_size_bound(m, n), k);
        let lib = TrajectoryLibrary::generate(3, 1000, m, n).unwrap();
        assert_eq!(lib.len() as u64, k, "m = {m}, N = {n}");
        assert_eq!(lib.horizon(), n as usize);
    }
}

#[test]
fn library_contents_are_exact() {
    let lib = TrajectoryLibrary::generate(0, 50, 2, 3).unwrap();
    let got: Vec<Vec<u32>> = lib.iter().map(|t| t.to_vec()).collect();
    assert_eq!(got, vec![vec![0, 1, 2], vec![0, 1, 1], vec![0, 0, 1]]);
    // The paper's m = 2, N = 6 library from l = 4: the fastest first, the slowest last.
    let lib = TrajectoryLibrary::generate(4, 50, 2, 6).unwrap();
    assert_eq!(lib.trajectory(0), &[4, 5, 6, 7, 8, 9]);
    assert_eq!(lib.trajectory(12), &[4, 4, 5, 5, 6, 6]);
    // Parking at the goal: path of two cells, the vehicle may stay at the last one indefinitely.
    let lib = TrajectoryLibrary::generate(0, 1, 2, 4).unwrap();
    let got: Vec<Vec<u32>> = lib.iter().map(|t| t.to_vec()).collect();
    assert_eq!(got, vec![vec![0, 1, 1, 1], vec![0, 0, 1, 1]]);
    // Already at the goal: one trajectory.
    let lib = TrajectoryLibrary::generate(7, 7, 3, 5).unwrap();
    assert_eq!(lib.len(), 1);
    assert_eq!(lib.trajectory(0), &[7; 5]);
    // Against brute force, with and without parking.
    for m in 1..=4 {
        for n in 1..=9usize {
            for (l, last) in [(0u32, 100u32), (2, 5), (3, 4), (0, 2), (6, 6)] {
                let lib = TrajectoryLibrary::generate(l as usize, last as usize, m, n as u32).unwrap();
                let got: Vec<Vec<u32>> = lib.iter().map(|t| t.to_vec()).collect();
                assert_eq!(got, brute_library(l, last, m, n), "m={m} n={n} l={l} last={last}");
            }
        }
    }
    assert!(TrajectoryLibrary::generate(5, 4, 2, 6).is_err());
    assert!(TrajectoryLibrary::generate(0, 4, 0, 6).is_err());
}

#[test]
fn regenerate_reuses_and_matches_generate() {
    let mut lib = TrajectoryLibrary::generate(0, 100, 2, 10).unwrap();
    lib.regenerate(5, 8, 3, 6).unwrap();
    assert_eq!(lib, TrajectoryLibrary::generate(5, 8, 3, 6).unwrap());
}

#[test]
fn preferences_reproduce_eq5_at_paper_defaults() {
    let lib = TrajectoryLibrary::generate(0, 100, 2, 6).unwrap();
    let pr = preferences(&lib, Preference::default(), EfficiencyUnit::Cells, Meters(0.3), 1e-4).unwrap();
    // Independent re-evaluation of eq. (5): P = A - S, V = -P, softmax.
    let v: Vec<f64> = lib
        .iter()
        .map(|t| {
            let a: f64 = (1..t.len() - 1).map(|i| (t[i + 1] as f64 - 2.0 * t[i] as f64 + t[i - 1] as f64).abs()).sum::<f64>()
                / (t.len() - 2) as f64;
            let s = (t[t.len() - 1] - t[0]) as f64;
            -(a - s)
        })
        .collect();
    let z: f64 = v.iter().map(|x| x.exp()).sum();
    for (k, x) in v.iter().enumerate() {
        assert!((pr.p0[k] - x.exp() / z).abs() < 1e-12, "trajectory {k}");
    }
    assert_eq!(pr.efficiency[0], 5.0);
    assert_eq!(pr.comfort[0], 0.0);
    assert!((comfort(&[0, 0, 1, 2, 2, 3]) - 3.0 / 4.0).abs() < 1e-12);
    // Metres: s scales with the cell size.
    let pm = preferences(&lib, Preference::default(), EfficiencyUnit::Meters, Meters(5.0), 1e-4).unwrap();
    assert_eq!(pm.efficiency[0], 25.0);
    // alpha = extra weight on comfort: V = -(alpha A + beta P).
    let pa = preferences(&lib, Preference { alpha: 2.0, beta: 0.5 }, EfficiencyUnit::Cells, Meters(0.3), 1e-4).unwrap();
    let va: Vec<f64> = pa.comfort.iter().zip(&pa.cost).map(|(a, p)| -(2.0 * a + 0.5 * p)).collect();
    let z: f64 = va.iter().map(|x| x.exp()).sum();
    for (k, x) in va.iter().enumerate() {
        assert!((pa.p0[k] - x.exp() / z).abs() < 1e-12);
    }
    // A constant alpha no longer cancels: comfort-loving vehicles prefer the smooth trajectory.
    assert_ne!(pa.p0, pr.p0);
}

#[test]
fn preferences_respect_the_epsilon_floor() {
    let lib = TrajectoryLibrary::generate(0, 100, 2, 10).unwrap();
    let eps = 1e-3;
    let pr = preferences(&lib, Preference { alpha: 0.0, beta: 6.0 }, EfficiencyUnit::Cells, Meters(0.3), eps).unwrap();
    assert!((pr.p0.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!(pr.p0.iter().all(|&p| p >= eps - 1e-15));
    assert!(pr.p0.iter().any(|&p| (p - eps).abs() < 1e-15), "the floor should be active here");
    // Unclipped entries keep their MNL ratios.
    let v: Vec<f64> = pr.cost.iter().map(|p| -6.0 * p).collect();
    let free: Vec<usize> = (0..pr.p0.len()).filter(|&k| pr.p0[k] > eps * (1.0 + 1e-9)).collect();
    for w in free.windows(2) {
        let r = pr.p0[w[0]] / pr.p0[w[1]];
        assert!((r - (v[w[0]] - v[w[1]]).exp()).abs() < 1e-9 * r.max(1.0));
    }
    assert!(preferences(&lib, Preference::default(), EfficiencyUnit::Cells, Meters(0.3), 0.02).is_err());
}

struct RandVehicle {
    path: Vec<Cell>,
    l: usize,
    lib: TrajectoryLibrary,
}

fn random_vehicles(rng: &mut ChaCha8Rng, count: usize, m: u32, n: u32) -> Vec<RandVehicle> {
    (0..count)
        .map(|_| {
            // A random monotone (simple) path in a small area so libraries overlap a lot.
            let mut c = Cell::new(rng.random_range(0..4), rng.random_range(0..4));
            let len = rng.random_range(3..12);
            let mut path = vec![c];
            for _ in 1..len {
                if rng.random::<bool>() { c.x += 1 } else { c.y += 1 }
                path.push(c);
            }
            let l = rng.random_range(0..path.len());
            let lib = TrajectoryLibrary::generate(l, path.len() - 1, m, n).unwrap();
            RandVehicle { path, l, lib }
        })
        .collect()
}

#[test]
fn risk_points_equal_brute_force_on_random_libraries() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for round in 0..60 {
        let m = rng.random_range(1..=3);
        let n = rng.random_range(2..=7);
        let count = rng.random_range(2..=6);
        let vs = random_vehicles(&mut rng, count, m, n);
        let inputs: Vec<LibraryCells<'_>> =
            vs.iter().map(|v| LibraryCells { path: &v.path, l: v.l, indices: v.lib.flat(), horizon: v.lib.horizon() }).collect();
        let map = RiskMap::build(&inputs);

        // Brute force: all pairs of trajectories of different vehicles sharing a space-time cell.
        let mut expect: BTreeMap<StCell, BTreeMap<usize, (BTreeSet<usize>, u32)>> = BTreeMap::new();
        for i in 0..vs.len() {
            for j in i + 1..vs.len() {
                for (a, ta) in vs[i].lib.iter().enumerate() {
                    for (b, tb) in vs[j].lib.iter().enumerate() {
                        for t in 0..n as usize {
                            let (ca, cb) = (vs[i].path[ta[t] as usize], vs[j].path[tb[t] as usize]);
                            if ca == cb {
                                let e = expect.entry(StCell::new(ca, t as u32)).or_default();
                                e.entry(i).or_insert_with(|| (BTreeSet::new(), ta[t] - vs[i].l as u32)).0.insert(a);
                                e.entry(j).or_insert_with(|| (BTreeSet::new(), tb[t] - vs[j].l as u32)).0.insert(b);
                            }
                        }
                    }
                }
            }
        }
        let got = map.risk_points();
        assert_eq!(got.len(), expect.len(), "round {round}: number of risk points");
        for (cell, members) in &got {
            let e = expect.get(cell).unwrap_or_else(|| panic!("round {round}: spurious risk point {cell:?}"));
            assert_eq!(members.len(), e.len());
            for mem in members.iter() {
                let (trajs, d) = &e[&(mem.vehicle as usize)];
                let got_t: BTreeSet<usize> = mem.trajectories.iter().map(|&k| k as usize).collect();
                assert_eq!(&got_t, trajs, "round {round}: trajectories of vehicle {} at {cell:?}", mem.vehicle);
                assert_eq!(mem.d, *d);
            }
        }
        // The CE instance in both forms.
        let ce_vehicles = vs
            .iter()
            .enumerate()
            .map(|(i, v)| ceim::core::ce::CeVehicle { id: format!("v{i}"), p0: vec![1.0 / v.lib.len() as f64; v.lib.len()], s: vec![0.0; v.lib.len()] })
            .collect::<Vec<_>>();
        let prod = map.to_ce_instance(ce_vehicles.clone(), 1e-4, 2, RiskForm::Product);
        assert_eq!(prod.risk_points.len(), expect.len());
        let pairs: usize = expect.values().map(|e| e.len() * (e.len() - 1) / 2).sum();
        let pw = map.to_ce_instance(ce_vehicles, 1e-4, 2, RiskForm::Pairwise);
        assert_eq!(pw.risk_points.len(), pairs);
        assert!(pw.risk_points.iter().all(|r| r.members.len() == 2));
        // Sorted by (t, x, y).
        let keys: Vec<(i64, i64, i64)> = prod.risk_points.iter().map(|r| (r.cell[2], r.cell[0], r.cell[1])).collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]));
    }
}
