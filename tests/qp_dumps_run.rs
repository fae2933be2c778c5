//! `ceim run` writes the refiner's failed QPs to `<out>/qp-dumps/` (real SUMO, paper two-vehicle
//! case, seed 7, where the refinement falls back in about half the vehicle-cycles): each file
//! parses, reloads into Clarabel with the recorded verdict, the cap `[output] max_qp_dumps` is
//! honoured and `summary.json` counts match the files.

mod closed_loop_support;

use ceim::report::qp_dumps::{agrees, resolve, DumpFile};
use closed_loop_support::{root, run_scenario, tmp_dir};
use std::path::{Path, PathBuf};

fn dump_files(out: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(out.join("qp-dumps")) else { return Vec::new() };
    let mut v: Vec<PathBuf> = rd.map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

/// The paper two-vehicle scenario with `[output] max_qp_dumps = cap`, in `dir`.
fn capped_scenario(dir: &Path, cap: usize) -> String {
    let src = root().join("tests/fixtures/scenarios/two-vehicle-paper-motion.toml");
    let mut doc: toml::Table = std::fs::read_to_string(&src).unwrap().parse().unwrap();
    let sumo = doc.get_mut("sumo").and_then(|s| s.as_table_mut()).unwrap();
    let net = root().join("tests/fixtures/scenarios").join(sumo["net"].as_str().unwrap());
    sumo.insert("net".into(), toml::Value::String(net.display().to_string()));
    let mut output = toml::Table::new();
    output.insert("max_qp_dumps".into(), toml::Value::Integer(cap as i64));
    doc.insert("output".into(), toml::Value::Table(output));
    let file = dir.join("two-vehicle-capped.toml");
    std::fs::write(&file, toml::to_string(&doc).unwrap()).unwrap();
    file.display().to_string()
}

#[test]
fn run_writes_reloadable_dumps_counted_in_the_summary() {
    let out = tmp_dir("qp-dumps-default");
    let s = run_scenario("tests/fixtures/scenarios/two-vehicle-paper-motion.toml", &out, Some(7));
    assert_eq!(s.status, ceim::report::output::RunStatus::Ok, "{:?}", s.message);
    let files = dump_files(&out);
    assert!(s.qp_fallbacks > 0, "the scenario is chosen for its fallbacks");
    assert!(!files.is_empty());
    assert_eq!(s.qp_dumps_written as usize, files.len());
    assert!(s.qp_dumps_written + s.qp_dumps_skipped <= s.qp_fallbacks);
    assert!(s.qp_fallbacks_controlled <= s.qp_fallbacks);
    // summary.json on disk says the same
    let on_disk: ceim::report::output::Summary = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!((on_disk.qp_fallbacks, on_disk.qp_dumps_written, on_disk.qp_dumps_skipped), (s.qp_fallbacks, s.qp_dumps_written, s.qp_dumps_skipped));
    let mut seen = std::collections::HashSet::new();
    for f in &files {
        let d: DumpFile = serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        assert_eq!(d.ceim.seed, 7);
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(name, ceim::report::qp_dumps::file_name(ceim::core::units::Seconds(d.ceim.time_s), &d.ceim.vehicle));
        assert!(seen.insert((d.ceim.vehicle.clone(), d.ceim.kind.clone(), d.ceim.status.clone())), "one dump per vehicle and reason: {name}");
        let (meta, status) = resolve(f).unwrap();
        assert!(agrees(&meta, status), "{name}: recorded {}, Clarabel says {status:?}", meta.reason);
    }
    // a rerun into the same folder replaces the dumps, with the same names (deterministic)
    let again = run_scenario("tests/fixtures/scenarios/two-vehicle-paper-motion.toml", &out, Some(7));
    assert_eq!(dump_files(&out), files);
    assert_eq!(again.qp_fallbacks, s.qp_fallbacks);
}

#[test]
fn the_cap_is_honoured_and_the_rest_counted() {
    let dir = tmp_dir("qp-dumps-cap");
    let scenario = capped_scenario(&dir, 1);
    let out = dir.join("out");
    let s = run_scenario(&scenario, &out, Some(7));
    assert_eq!(s.status, ceim::report::output::RunStatus::Ok, "{:?}", s.message);
    assert_eq!(dump_files(&out).len(), 1);
    assert_eq!(s.qp_dumps_written, 1);
    assert!(s.qp_dumps_skipped >= 1, "the uncapped run writes more than one");

    let zero = capped_scenario(&dir, 0);
    let out0 = dir.join("out0");
    let s0 = run_scenario(&zero, &out0, Some(7));
    assert!(dump_files(&out0).is_empty());
    assert_eq!(s0.qp_dumps_written, 0);
    assert_eq!(s0.qp_dumps_skipped, s.qp_dumps_skipped + 1);
}
