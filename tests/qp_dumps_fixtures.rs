//! Regression tests from failed refinement QPs: every `tests/fixtures/refine/dumps/*.json` (a
//! file `ceim run` wrote to `<out>/qp-dumps/` or `ceim plan --dump-dir` wrote, copied here) is
//! re-solved with Clarabel and the refiner's settings, and must give the verdict the refiner
//! recorded in its `ceim` object (infeasible stays infeasible). See ARCHITECTURE.md.

use ceim::report::qp_dumps::{agrees, resolve};
use std::path::PathBuf;

#[test]
fn every_fixture_dump_resolves_to_its_recorded_status() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/refine/dumps");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no dumps in {}", dir.display());
    for f in &files {
        let (meta, status) = resolve(f).unwrap_or_else(|e| panic!("{e}"));
        assert!(agrees(&meta, status), "{}: recorded {} ({:?}), Clarabel now says {status:?}", f.display(), meta.reason, meta.status);
    }
}

#[test]
fn a_dump_that_is_not_one_is_an_error() {
    let d = std::env::temp_dir().join(format!("ceim-qp-dump-bad-{}.json", std::process::id()));
    std::fs::write(&d, "{\"P\": 1}").unwrap();
    let e = resolve(&d).unwrap_err().to_string();
    let _ = std::fs::remove_file(&d);
    assert!(e.contains("not a QP dump"), "{e}");
}

#[test]
fn plan_dump_dir_writes_the_fallback_that_the_json_holds() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("ceim-plan-dumps-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scenario = root.join("tests/fixtures/scenarios/two-vehicle-paper-motion.toml");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ceim"))
        .arg("plan")
        .arg(&scenario)
        .arg("--json")
        .arg("--dump-dir")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let in_json: usize = json["plan"]["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["refinement"]["dumps"].as_array().map_or(0, Vec::len))
        .sum();
    let files: Vec<PathBuf> = std::fs::read_dir(&dir).map(|rd| rd.map(|e| e.unwrap().path()).collect()).unwrap_or_default();
    assert!(in_json >= 1, "the paper two-vehicle start has a refinement fallback");
    assert_eq!(files.len(), in_json);
    for f in &files {
        let (meta, status) = resolve(f).unwrap();
        assert_eq!(meta.time_s, 0.0);
        assert!(agrees(&meta, status), "{}: {status:?}", f.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
