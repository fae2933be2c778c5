//! Stored Ipopt-from-p0 results (generated once with `scripts/ipopt-reference`) against which the
//! native solver must be no worse (+1e-3 relative), in both regimes at 2, 4, 8, 16 vehicles.
//!
//! Regenerate (needs casadi; creates `.venv-ipopt`):
//! `cargo test --release --test ce_fixtures -- --ignored regenerate`

use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeInstance, CeOptions, CeSolver, CeStatus};
use std::path::PathBuf;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/ce")
}

/// The fixed set of generated instances: (name, params).
fn cases() -> Vec<(String, GenParams)> {
    let mut v = Vec::new();
    for regime in [Regime::Cells, Regime::Metres] {
        for &n in &[2usize, 4, 8, 16] {
            for &k in &[13usize, 89] {
                // Ipopt takes minutes on 8 x 89 and 16 x 89 on this machine: not stored.
                if k == 89 && n > 4 {
                    continue;
                }
                let tag = if regime == Regime::Cells { "cells" } else { "metres" };
                let seed = 1000 + n as u64 * 10 + k as u64;
                v.push((format!("{tag}_n{n}_k{k}"), GenParams { vehicles: n, trajectories: k, regime, seed }));
            }
        }
    }
    v
}

/// Instances on which the native solver may still be worse than Ipopt-from-p0 (held to 1.03x
/// Ipopt's objective so regressions still fail). Empty: `metres_n16_k13` (1.027x until the
/// extra polishes from further pure-profile local minima, `CeOptions::extra_polish`) is now
/// below Ipopt. All others: no worse than Ipopt + 1e-3 relative.
const KNOWN_GAPS: [&str; 0] = [];

#[derive(serde::Serialize, serde::Deserialize)]
struct Reference {
    name: String,
    ipopt_objective: f64,
    ipopt_status: String,
    ipopt_seconds: f64,
    objective_at_p0: f64,
}

#[test]
#[ignore]
fn regenerate() {
    let mut refs = Vec::new();
    for (name, params) in cases() {
        let inst = generate(&params);
        let path = dir().join(format!("{name}.json"));
        std::fs::write(&path, serde_json::to_string(&inst).unwrap()).unwrap();
        let out = std::process::Command::new(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/ipopt-reference"))
            .arg(&path)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let sol: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        refs.push(Reference {
            name,
            ipopt_objective: sol["objective"].as_f64().unwrap(),
            ipopt_status: sol["status"].as_str().unwrap().to_string(),
            ipopt_seconds: sol["solve_seconds"].as_f64().unwrap(),
            objective_at_p0: sol["objective_at_p0"].as_f64().unwrap(),
        });
    }
    std::fs::write(dir().join("ipopt.json"), serde_json::to_string_pretty(&refs).unwrap()).unwrap();
}

#[test]
fn native_no_worse_than_ipopt_from_p0() {
    let text = std::fs::read_to_string(dir().join("ipopt.json")).expect("tests/fixtures/ce/ipopt.json");
    let refs: Vec<Reference> = serde_json::from_str(&text).unwrap();
    assert_eq!(refs.len(), cases().len());
    let mut solver = CeSolver::new(CeOptions::default()).unwrap();
    let mut report = String::new();
    let mut failures = Vec::new();
    for r in &refs {
        let inst: CeInstance =
            serde_json::from_str(&std::fs::read_to_string(dir().join(format!("{}.json", r.name))).unwrap()).unwrap();
        let sol = solver.solve(&inst, None).unwrap();
        // Feasibility to the format's tolerances.
        for (i, row) in sol.p.iter().enumerate() {
            let s: f64 = row.iter().sum();
            assert!((s - 1.0).abs() <= 1e-9, "{}: vehicle {i} sums to {s}", r.name);
            assert!(row.iter().all(|&q| q >= inst.epsilon - 1e-9), "{}: vehicle {i} below floor", r.name);
        }
        assert!(sol.ce_slack.iter().all(|&g| g >= -1e-7), "{}: slack {:?}", r.name, sol.ce_slack);
        assert!((sol.objective_at_p0 - r.objective_at_p0).abs() <= 1e-9 * r.objective_at_p0.max(1.0));
        assert!(sol.objective <= sol.objective_at_p0);
        if sol.status == CeStatus::FallbackP0 {
            assert_eq!(sol.objective, sol.objective_at_p0);
        }
        report.push_str(&format!(
            "{:<18} p0 {:>10.4e} ipopt {:>10.4e} native {:>10.4e} ({:?})\n",
            r.name, r.objective_at_p0, r.ipopt_objective, sol.objective, sol.status
        ));
        let limit = if KNOWN_GAPS.contains(&r.name.as_str()) { 1.03 } else { 1.0 + 1e-3 };
        if sol.objective > r.ipopt_objective * limit + 1e-12 {
            failures.push(r.name.clone());
        }
    }
    eprintln!("{report}");
    assert!(failures.is_empty(), "worse than Ipopt on {failures:?}\n{report}");
}
