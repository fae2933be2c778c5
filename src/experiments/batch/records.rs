//! `runs.csv`: one row per finished run, appended whole; sorted when the batch ends.

use super::*;
use std::collections::BTreeSet;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

/// One vehicle's part of a row.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleRecord {
    /// Drawn `alpha`.
    pub alpha: f64,
    /// Drawn `beta`.
    pub beta: f64,
    /// Brakes counted (None when the run ended before the vehicle was seen).
    pub brakes: Option<u32>,
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// One row of `runs.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Run id (0-based).
    pub run_id: u64,
    /// Seed given to SUMO and the planner.
    pub seed: u64,
    /// Planning method.
    pub method: String,
    /// Whether every vehicle arrived (`ok`) or the run failed (`error`, see `message`).
    pub ok: bool,
    /// Time until the last vehicle left the control zone, in seconds.
    pub t_total_s: Option<f64>,
    /// Smallest centre distance between two vehicles, in metres.
    pub d_min_m: Option<f64>,
    /// Sum of the vehicles' brakes (None if no vehicle was seen).
    pub brakes_total: Option<u32>,
    /// SUMO collisions.
    pub collisions: u64,
    /// Geometric body overlaps (the second collision judge).
    pub overlaps: u64,
    /// Planning cycles per second of planner time (timing column).
    pub planner_capacity_hz: f64,
    /// Wall time of the run, in seconds (timing column).
    pub wall_s: f64,
    /// Whether the controller's safety guard was on (`BatchSpec::guard`).
    pub guard: bool,
    /// Stop commands of the guard (vehicles × SUMO steps).
    pub guard_interventions: u64,
    /// Vehicles released by the deadlock breaker.
    pub deadlock_breaks: u64,
    /// Largest |jerk| of an executed motion over the vehicles, m/s³ (`summary.json`
    /// `max_jerk_mps3`; the stops are the brakes columns).
    pub max_jerk_mps3: f64,
    /// Per vehicle, in `BatchSpec::vehicles` order.
    pub vehicles: Vec<VehicleRecord>,
    /// Empty when ok; else `<status>: <message>` on one line.
    pub message: String,
}

pub(crate) fn opt<T: std::fmt::Display>(x: &Option<T>) -> String { x.as_ref().map_or(String::new(), |v| v.to_string()) }

impl RunRecord {
    /// The CSV fields, in header order.
    pub fn fields(&self) -> Vec<String> {
        let mut f = vec![
            self.run_id.to_string(),
            self.seed.to_string(),
            self.method.clone(),
            if self.ok { "ok" } else { "error" }.to_string(),
            opt(&self.t_total_s),
            opt(&self.d_min_m),
            opt(&self.brakes_total),
            self.collisions.to_string(),
            self.overlaps.to_string(),
            self.planner_capacity_hz.to_string(),
            self.wall_s.to_string(),
            self.guard.to_string(),
            self.guard_interventions.to_string(),
            self.deadlock_breaks.to_string(),
            self.max_jerk_mps3.to_string(),
        ];
        for v in &self.vehicles {
            f.push(v.alpha.to_string());
            f.push(v.beta.to_string());
            f.push(opt(&v.brakes));
        }
        f.push(one_line(&self.message));
        f
    }

    /// The fields without the timing columns (`planner_capacity_hz`, `wall_s`): equal for equal inputs.
    pub fn deterministic_fields(&self) -> Vec<String> {
        let mut f = self.fields();
        f[9].clear();
        f[10].clear();
        f
    }

    /// Parse a CSV record written by [`RunRecord::fields`] for a batch with `n` vehicles.
    pub fn parse(rec: &csv::StringRecord, n: usize) -> Result<RunRecord, String> {
        let want = FIXED.len() + 3 * n + 1;
        if rec.len() != want {
            return Err(format!("{} fields, expected {want}", rec.len()));
        }
        let g = |i: usize| rec.get(i).unwrap_or("");
        fn num<T: std::str::FromStr>(s: &str, col: &str) -> Result<T, String> {
            s.parse().map_err(|_| format!("{col}: cannot parse {s:?}"))
        }
        fn onum<T: std::str::FromStr>(s: &str, col: &str) -> Result<Option<T>, String> {
            if s.is_empty() { Ok(None) } else { num(s, col).map(Some) }
        }
        let ok = match g(3) {
            "ok" => true,
            "error" => false,
            s => return Err(format!("status: {s:?} is neither ok nor error")),
        };
        let mut vehicles = Vec::with_capacity(n);
        for k in 0..n {
            let b = FIXED.len() + 3 * k;
            vehicles.push(VehicleRecord {
                alpha: num(g(b), "alpha")?,
                beta: num(g(b + 1), "beta")?,
                brakes: onum(g(b + 2), "brakes")?,
            });
        }
        Ok(RunRecord {
            run_id: num(g(0), "run_id")?,
            seed: num(g(1), "seed")?,
            method: g(2).to_string(),
            ok,
            t_total_s: onum(g(4), "t_total_s")?,
            d_min_m: onum(g(5), "d_min_m")?,
            brakes_total: onum(g(6), "brakes_total")?,
            collisions: num(g(7), "collisions")?,
            overlaps: num(g(8), "overlaps")?,
            planner_capacity_hz: num(g(9), "planner_capacity_hz")?,
            wall_s: num(g(10), "wall_s")?,
            guard: num(g(11), "guard")?,
            guard_interventions: num(g(12), "guard_interventions")?,
            deadlock_breaks: num(g(13), "deadlock_breaks")?,
            max_jerk_mps3: num(g(14), "max_jerk_mps3")?,
            vehicles,
            message: g(want - 1).to_string(),
        })
    }
}

pub(crate) fn one_line(s: &str) -> String {
    s.split(['\n', '\r']).map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" | ")
}

pub(crate) fn csv_line(fields: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
    // Writing into a Vec cannot fail.
    let _ = w.write_record(fields);
    w.into_inner().unwrap_or_default()
}

/// Read the rows of a `runs.csv`. A trailing partial line (a kill mid-write) is ignored; returns
/// the records and the byte length of the complete part.
pub fn read_runs(file: &Path, spec: &BatchSpec) -> Result<(Vec<RunRecord>, u64), BatchError> {
    let bytes = std::fs::read(file).map_err(io(file))?;
    let complete = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |p| p + 1);
    let fmt = |message: String| BatchError::Format { file: file.to_path_buf(), message };
    let mut rd = csv::ReaderBuilder::new().has_headers(true).flexible(true).from_reader(&bytes[..complete]);
    if complete == 0 {
        return Ok((Vec::new(), 0));
    }
    let header: Vec<String> = rd.headers().map_err(|e| fmt(e.to_string()))?.iter().map(str::to_string).collect();
    if header != spec.header() {
        return Err(fmt(format!("header {:?} does not match this batch's columns {:?}", header.join(","), spec.header().join(","))));
    }
    let mut out = Vec::new();
    for (i, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| fmt(format!("line {}: {e}", i + 2)))?;
        out.push(RunRecord::parse(&rec, spec.vehicles.len()).map_err(|m| fmt(format!("line {}: {m}", i + 2)))?);
    }
    Ok((out, complete as u64))
}

/// `runs.csv` opened for appending whole rows.
pub struct RunsFile {
    path: PathBuf,
    file: File,
}

impl RunsFile {
    /// Open `DIR/runs.csv` for `spec`. Without `resume`, the folder must not hold a batch yet;
    /// with it, `batch.json` must match `spec`, a trailing partial line is cut off and the
    /// existing rows are returned (an error if an id appears twice or is outside the batch).
    pub fn open(dir: &Path, spec: &BatchSpec, resume: bool) -> Result<(RunsFile, Vec<RunRecord>), BatchError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(RUNS_CSV);
        let exists = path.exists();
        let mut done = Vec::new();
        if resume && exists {
            let old = BatchSpec::read(dir)?;
            if old != *spec {
                return Err(BatchError::Usage(format!(
                    "{}: written with other parameters ({}); resume with the same scenario file content, ceim version, --runs, --seed, --sigma-*, --method, --shard, safety layer and guard, or start a new batch with another --out",
                    dir.join(BATCH_JSON).display(),
                    diff(&old, spec)
                )));
            }
            let (rows, complete) = read_runs(&path, spec)?;
            let f = OpenOptions::new().write(true).open(&path).map_err(io(&path))?;
            f.set_len(complete).map_err(io(&path))?;
            let mut seen = BTreeSet::new();
            for r in &rows {
                if !seen.insert(r.run_id) {
                    return Err(BatchError::Format { file: path.clone(), message: format!("run id {} appears twice", r.run_id) });
                }
                if !spec.contains(r.run_id) {
                    return Err(BatchError::Format { file: path.clone(), message: format!("run id {} is not part of this batch", r.run_id) });
                }
            }
            done = rows;
        } else if exists && std::fs::metadata(&path).map_err(io(&path))?.len() > 0 {
            return Err(BatchError::Usage(format!("{} exists: use --resume to continue that batch, or another --out", path.display())));
        }
        spec.write(dir)?;
        let mut file = OpenOptions::new().create(true).append(true).open(&path).map_err(io(&path))?;
        if file.metadata().map_err(io(&path))?.len() == 0 {
            file.write_all(&csv_line(&spec.header())).map_err(io(&path))?;
            file.flush().map_err(io(&path))?;
        }
        Ok((RunsFile { path, file }, done))
    }

    /// Append one row with a single write and flush it.
    pub fn append(&mut self, r: &RunRecord) -> Result<(), BatchError> {
        self.file.write_all(&csv_line(&r.fields())).map_err(io(&self.path))?;
        self.file.flush().map_err(io(&self.path))
    }

    /// Replace the file by `records` sorted by run id (a temporary file renamed over it, so a
    /// kill leaves either version whole): rows are appended in completion order, which depends
    /// on `--jobs` and on scheduling; the finished file does not.
    pub fn finish_sorted(self, spec: &BatchSpec, records: &[RunRecord]) -> Result<(), BatchError> {
        let RunsFile { path, file } = self;
        drop(file);
        let mut sorted: Vec<&RunRecord> = records.iter().collect();
        sorted.sort_by_key(|r| r.run_id);
        let mut text = csv_line(&spec.header());
        for r in sorted {
            text.extend(csv_line(&r.fields()));
        }
        let tmp = path.with_extension("csv.tmp");
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(&text).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(io(&path))
    }
}
