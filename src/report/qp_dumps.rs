//! Writing the refiner's failed QPs ([`QpDump`]) to a run's output folder, so that a fallback
//! can become a regression test (`tests/fixtures/refine/dumps/`, see `ARCHITECTURE.md`).
//!
//! One file per dump, `<dir>/t<time>_<vehicle>.json` (time in seconds, zero-padded to
//! `00012.500`, so names sort by time then vehicle). The file is Clarabel's own JSON problem
//! (`P`, `q`, `A`, `b`, `cones`: `DefaultSolver::load_from_file` reads it as it is, ignoring the
//! rest) plus a `ceim` object with [`DumpMeta`]: why, which vehicle, when, which seed. Each file
//! is written and flushed when its cycle ran, so a killed run keeps the ones written so far.
//!
//! Fallbacks are frequent in closed loop (a plan that says "wait" in a cell the vehicle cannot
//! stop in), so [`DumpWriter`] keeps only the first dump per vehicle and distinct reason, and at
//! most `max` per run; it counts the rest.

use crate::core::planner::Plan;
use crate::core::refine::{clarabel_settings, FallbackReason, QpDump, RefineStatus};
use clarabel::solver::{DefaultSolver, IPSolver, SolverJSONReadWrite, SolverStatus};
use crate::core::units::Seconds;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The `ceim` object of a dump file: what the Clarabel problem is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DumpMeta {
    /// Why the refiner fell back ([`FallbackReason`]'s text, e.g. `QP infeasible (PrimalInfeasible)`).
    pub reason: String,
    /// The reason's kind: `infeasible`, `solver_failed`, `setup_failed` or `verification`.
    pub kind: String,
    /// The Clarabel status the refiner recorded (`Infeasible`/`SolverFailed` reasons), e.g.
    /// `PrimalInfeasible`; `None` for the other kinds.
    pub status: Option<String>,
    /// Vehicle id.
    pub vehicle: String,
    /// Simulation time of the planning cycle, in seconds.
    pub time_s: f64,
    /// The run's seed.
    pub seed: u64,
    /// Scenario name.
    pub scenario: String,
    /// World position of the problem's local frame origin (x, y), in metres.
    pub origin_m: [f64; 2],
}

/// A dump file as read back (the Clarabel part kept as JSON).
#[derive(Debug, Clone, Deserialize)]
pub struct DumpFile {
    /// What it is.
    pub ceim: DumpMeta,
}

/// Why a dump could not be written.
#[derive(Debug, thiserror::Error)]
pub enum DumpError {
    /// The folder or file could not be written.
    #[error("{file}: {source}")]
    Io {
        /// The file or folder.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A dump file is not JSON with a `ceim` object.
    #[error("{file}: not a QP dump: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// Clarabel could not load the problem of a dump file.
    #[error("{file}: Clarabel cannot load it: {message}")]
    Load {
        /// The file.
        file: PathBuf,
        /// Clarabel's message.
        message: String,
    },
    /// The refiner's problem text is not a JSON object.
    #[error("QP dump of vehicle {vehicle} at t = {time_s} s is not a JSON object")]
    NotAnObject {
        /// Vehicle id.
        vehicle: String,
        /// Cycle time, seconds.
        time_s: f64,
    },
}

fn kind_status(r: &FallbackReason) -> (&'static str, Option<String>) {
    match r {
        FallbackReason::Infeasible { status } => ("infeasible", Some(status.clone())),
        FallbackReason::SolverFailed { status } => ("solver_failed", Some(status.clone())),
        FallbackReason::SetupFailed { .. } => ("setup_failed", None),
        FallbackReason::Verification { .. } => ("verification", None),
    }
}

/// The file name of a dump: `t<time>_<vehicle>.json` (characters other than ASCII
/// alphanumerics, `-`, `_` and `.` in the id become `_`).
pub fn file_name(time: Seconds, vehicle: &str) -> String {
    let id: String = vehicle.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
    format!("t{:09.3}_{id}.json", time.0.max(0.0))
}

/// The text of a dump file: the Clarabel problem object with a `ceim` member appended (the
/// problem's numbers are kept byte for byte).
pub fn file_text(dump: &QpDump, meta: &DumpMeta) -> Result<String, DumpError> {
    let body = dump.clarabel_json.trim_end();
    let not_obj = || DumpError::NotAnObject { vehicle: meta.vehicle.clone(), time_s: meta.time_s };
    let inner = body.strip_prefix('{').and_then(|b| b.strip_suffix('}')).ok_or_else(not_obj)?;
    let meta_json = serde_json::to_string(meta).map_err(|_| not_obj())?;
    let sep = if inner.trim().is_empty() { "" } else { "," };
    Ok(format!("{{{inner}{sep}\"ceim\":{meta_json}}}\n"))
}

/// Writes the dumps of a run's plans (see the module docs) and counts them.
#[derive(Debug)]
pub struct DumpWriter {
    dir: PathBuf,
    max: usize,
    scenario: String,
    seed: u64,
    seen: HashSet<(String, String)>,
    /// Vehicle-cycles whose refinement fell back.
    pub fallbacks: u64,
    /// Dump files written.
    pub written: u64,
    /// Dumps not written (a repeated vehicle and reason, or past the cap).
    pub skipped: u64,
}

impl DumpWriter {
    /// A writer into `dir` (created on the first dump), at most `max` files.
    pub fn new(dir: &Path, max: usize, scenario: &str, seed: u64) -> Self {
        Self { dir: dir.to_path_buf(), max, scenario: scenario.to_string(), seed, seen: HashSet::new(), fallbacks: 0, written: 0, skipped: 0 }
    }

    /// Count the fallbacks of `plan` (planned at simulation time `time`) and write its dumps.
    pub fn record(&mut self, time: Seconds, plan: &Plan) -> Result<(), DumpError> {
        for vp in &plan.vehicles {
            let Some(r) = &vp.refinement else { continue };
            let RefineStatus::Fallback { reason, .. } = &r.status else { continue };
            self.fallbacks += 1;
            let (kind, status) = kind_status(reason);
            for d in &r.dumps {
                let key = (vp.id.to_string(), format!("{kind}:{}", status.as_deref().unwrap_or("")));
                if self.written as usize >= self.max || self.seen.contains(&key) {
                    self.skipped += 1;
                    continue;
                }
                let meta = DumpMeta {
                    reason: d.reason.clone(),
                    kind: kind.to_string(),
                    status: status.clone(),
                    vehicle: vp.id.to_string(),
                    time_s: time.0,
                    seed: self.seed,
                    scenario: self.scenario.clone(),
                    origin_m: [d.origin.x.0, d.origin.y.0],
                };
                let text = file_text(d, &meta)?;
                self.write(&file_name(time, &meta.vehicle), &text)?;
                self.seen.insert(key);
                self.written += 1;
            }
        }
        Ok(())
    }

    fn write(&self, name: &str, text: &str) -> Result<(), DumpError> {
        std::fs::create_dir_all(&self.dir).map_err(|source| DumpError::Io { file: self.dir.clone(), source })?;
        let path = self.dir.join(name);
        let io = |source| DumpError::Io { file: path.clone(), source };
        let mut f = std::fs::File::create(&path).map_err(io)?;
        f.write_all(text.as_bytes()).map_err(io)?;
        f.sync_data().map_err(io)
    }
}

/// Re-solve a dump file with Clarabel and the refiner's settings
/// ([`clarabel_settings`]): the file's [`DumpMeta`] and Clarabel's status.
pub fn resolve(path: &Path) -> Result<(DumpMeta, SolverStatus), DumpError> {
    let text = std::fs::read_to_string(path).map_err(|source| DumpError::Io { file: path.to_path_buf(), source })?;
    let file: DumpFile = serde_json::from_str(&text).map_err(|e| DumpError::Parse { file: path.to_path_buf(), message: e.to_string() })?;
    let mut f = std::fs::File::open(path).map_err(|source| DumpError::Io { file: path.to_path_buf(), source })?;
    let mut solver = DefaultSolver::<f64>::load_from_file(&mut f, Some(clarabel_settings()))
        .map_err(|e| DumpError::Load { file: path.to_path_buf(), message: e.to_string() })?;
    solver.solve();
    Ok((file.ceim, solver.solution.status))
}

/// Whether Clarabel's `status` on re-solving a dump agrees with what the refiner recorded: an
/// `infeasible` dump must come out (almost) primal infeasible, a `solver_failed` one with the
/// recorded status (any non-solved status when none was recorded); `setup_failed` and
/// `verification` dumps must not come out infeasible.
pub fn agrees(meta: &DumpMeta, status: SolverStatus) -> bool {
    use SolverStatus::*;
    let name = format!("{status:?}");
    match meta.kind.as_str() {
        "infeasible" => matches!(status, PrimalInfeasible | AlmostPrimalInfeasible),
        "solver_failed" => match &meta.status {
            Some(s) => *s == name,
            None => !matches!(status, Solved | AlmostSolved),
        },
        "setup_failed" | "verification" => !matches!(status, PrimalInfeasible | AlmostPrimalInfeasible),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::units::Point2;

    #[test]
    fn names_sort_by_time_and_are_safe() {
        assert_eq!(file_name(Seconds(12.5), "v1"), "t00012.500_v1.json");
        assert_eq!(file_name(Seconds(3.0), "a/b c"), "t00003.000_a_b_c.json");
        assert!(file_name(Seconds(3.0), "z") < file_name(Seconds(12.5), "a"));
    }

    #[test]
    fn text_keeps_the_problem_and_appends_meta() {
        let d = QpDump { reason: "r".into(), origin: Point2::new(1.0, 2.0), clarabel_json: "{\"q\":[0.1]}".into() };
        let meta = DumpMeta {
            reason: "r".into(),
            kind: "infeasible".into(),
            status: Some("PrimalInfeasible".into()),
            vehicle: "v".into(),
            time_s: 1.0,
            seed: 3,
            scenario: "s".into(),
            origin_m: [1.0, 2.0],
        };
        let t = file_text(&d, &meta).unwrap();
        assert!(t.starts_with("{\"q\":[0.1],\"ceim\":{"), "{t}");
        let back: DumpFile = serde_json::from_str(&t).unwrap();
        assert_eq!(back.ceim, meta);
        let bad = QpDump { clarabel_json: "[1]".into(), ..d };
        assert!(file_text(&bad, &meta).is_err());
    }
}
