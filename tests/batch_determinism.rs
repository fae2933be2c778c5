//! Real-SUMO batch determinism: the same batch gives the same rows (timing columns aside) with
//! `--jobs 1`, `--jobs 2`, and as two shards joined by `ceim merge`; the finished `runs.csv` is
//! in run-id order whatever order the runs finished in.

mod support;
use support::{root, tmp_dir};
use ceim::experiments::batch::{read_dir, RunRecord};
use std::path::Path;
use std::process::Command;

fn ceim(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_ceim")).current_dir(root()).args(args).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "ceim {args:?} failed:\n{text}");
    text
}

fn batch(out: &Path, extra: &[&str]) -> String {
    let o = out.to_str().unwrap();
    let mut a = vec!["batch", "scenarios/paper/two-vehicle.toml", "--runs", "4", "--seed", "11", "--sigma-alpha", "1", "--sigma-beta", "1", "--out", o];
    a.extend_from_slice(extra);
    ceim(&a)
}

/// The run ids of `runs.csv` in file order.
fn file_order(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join(ceim::experiments::batch::RUNS_CSV)).unwrap();
    text.lines().skip(1).map(|l| l.split(',').next().unwrap_or_default().to_string()).collect()
}

fn rows(dir: &Path) -> Vec<Vec<String>> {
    let (_, rs) = read_dir(dir).unwrap();
    rs.iter().map(RunRecord::deterministic_fields).collect()
}

#[test]
fn same_rows_for_any_jobs_and_sharding() {
    let base = tmp_dir("det");
    let (a, b, s1, s2, m) = (base.join("j1"), base.join("j2"), base.join("s1"), base.join("s2"), base.join("merged"));
    let text = batch(&a, &["--jobs", "1"]);
    assert!(text.contains("safety layer ON"), "{text}");
    batch(&b, &["--jobs", "2"]);
    batch(&s1, &["--jobs", "1", "--shard", "1/2"]);
    batch(&s2, &["--jobs", "1", "--shard", "2/2"]);
    let ra = rows(&a);
    assert_eq!(ra.len(), 4);
    assert_eq!(ra.iter().map(|r| r[0].clone()).collect::<Vec<_>>(), ["0", "1", "2", "3"]);
    assert!(ra.iter().all(|r| r[3] == "ok"), "{ra:?}");
    // The noise differs between runs (4 distinct alpha draws of the first vehicle).
    // (column 15: after the 15 fixed columns run_id … max_jerk_mps3)
    let alphas: std::collections::BTreeSet<&String> = ra.iter().map(|r| &r[15]).collect();
    assert_eq!(alphas.len(), 4);
    assert_eq!(ra, rows(&b), "--jobs 1 vs --jobs 2");
    // Two workers finish in any order; the finished file is sorted all the same.
    assert_eq!(file_order(&a), ["0", "1", "2", "3"]);
    assert_eq!(file_order(&b), ["0", "1", "2", "3"], "--jobs 2: runs.csv not in run-id order");
    assert_eq!(rows(&s1).len(), 2);
    let text = ceim(&["merge", s1.to_str().unwrap(), s2.to_str().unwrap(), "--out", m.to_str().unwrap()]);
    assert!(text.contains("4 rows"), "{text}");
    assert_eq!(ra, rows(&m), "unsharded vs two shards merged");
    // The per-run folders are temporary by default.
    assert!(!a.join(".work").exists() && !a.join("runs").exists());
    let _ = std::fs::remove_dir_all(&base);
}
