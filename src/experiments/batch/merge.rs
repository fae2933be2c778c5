//! Reading, merging and watching batch folders (`ceim merge`, `ceim batch-status`).

use super::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Read a batch folder: its spec and all rows (sorted by run id).
pub fn read_dir(dir: &Path) -> Result<(BatchSpec, Vec<RunRecord>), BatchError> {
    let spec = BatchSpec::read(dir)?;
    let (mut rows, _) = read_runs(&dir.join(RUNS_CSV), &spec)?;
    rows.sort_by_key(|r| r.run_id);
    Ok((spec, rows))
}

/// Join shard folders into `out`: every folder must hold the same batch; the union must have
/// every id of `0..runs` exactly once. Writes `out/runs.csv` (sorted), `out/batch.json`,
/// the histogram, and returns the spec and rows.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(BatchSpec, Vec<RunRecord>), BatchError> {
    let Some(first) = dirs.first() else {
        return Err(BatchError::Usage("merge: no folders given".into()));
    };
    let (spec0, _) = read_dir(first)?;
    let mut all: Vec<RunRecord> = Vec::new();
    for d in dirs {
        let (spec, rows) = read_dir(d)?;
        if !spec.same_batch(&spec0) {
            return Err(BatchError::Usage(format!(
                "merge: {} holds another batch than {} ({})",
                d.display(),
                first.display(),
                diff(&spec0, &spec)
            )));
        }
        all.extend(rows);
    }
    all.sort_by_key(|r| r.run_id);
    let mut count: BTreeMap<u64, u64> = BTreeMap::new();
    for r in &all {
        *count.entry(r.run_id).or_default() += 1;
    }
    let doubled: Vec<u64> = count.iter().filter(|(_, n)| **n > 1).map(|(i, _)| *i).collect();
    let mut missing: Vec<u64> = (0..spec0.runs).filter(|i| !count.contains_key(i)).collect();
    missing.extend(count.keys().filter(|i| **i >= spec0.runs));
    if !doubled.is_empty() || !missing.is_empty() {
        return Err(BatchError::Ids { missing, doubled });
    }
    let mut spec = spec0;
    spec.shard = None;
    let f = out.join(RUNS_CSV);
    if f.exists() && dirs.iter().all(|d| d != out) {
        return Err(BatchError::Usage(format!("{} exists; merge into a new folder", f.display())));
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    spec.write(out)?;
    let mut text = csv_line(&spec.header());
    for r in &all {
        text.extend(csv_line(&r.fields()));
    }
    std::fs::write(&f, text).map_err(io(&f))?;
    write_histogram(out, &spec, &all)?;
    Ok((spec, all))
}

/// The state of one batch folder, read while its batch may still be running.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderStatus {
    /// The folder.
    pub dir: PathBuf,
    /// Its `batch.json`.
    pub spec: BatchSpec,
    /// Complete rows in its `runs.csv` (0 before the first run finished).
    pub rows: u64,
    /// Rows with status ok.
    pub ok: u64,
    /// Rows the folder has when its batch is complete ([`BatchSpec::len`]).
    pub expected: u64,
}

/// What [`status`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStatus {
    /// The batch folders found, by shard index.
    pub folders: Vec<FolderStatus>,
    /// Shard indices (1-based) of the batch's `K` shards that have no folder yet.
    pub not_started: Vec<u64>,
}

impl BatchStatus {
    /// Rows done over every folder.
    pub fn rows(&self) -> u64 { self.folders.iter().map(|f| f.rows).sum() }
    /// Rows of the whole batch (`runs`).
    pub fn expected(&self) -> u64 { self.folders.first().map_or(0, |f| f.spec.runs) }
    /// Whether every shard folder exists and holds all its rows.
    pub fn complete(&self) -> bool { self.not_started.is_empty() && self.folders.iter().all(|f| f.rows == f.expected) }
}

/// Batch folders named by `dirs`: a folder holding a `batch.json`, else its subfolders that do.
fn batch_folders(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, BatchError> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join(BATCH_JSON).is_file() {
            out.push(d.clone());
            continue;
        }
        let mut sub: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(io(d))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join(BATCH_JSON).is_file())
            .collect();
        if sub.is_empty() {
            return Err(BatchError::Usage(format!("{}: no batch folder (with a {BATCH_JSON}) there or in its subfolders", d.display())));
        }
        sub.sort();
        out.extend(sub);
    }
    Ok(out)
}

/// Rows done per folder of one batch (`dirs`: batch folders, or folders holding shard folders),
/// read from their `runs.csv` while the batches run (a partial last line is not counted). The
/// folders must hold shards of the same batch, each shard once (an unsharded folder next to
/// shard folders, i.e. their merge, is left out); the batch's shards without a folder are listed.
pub fn status(dirs: &[PathBuf]) -> Result<BatchStatus, BatchError> {
    let mut folders = Vec::new();
    for dir in batch_folders(dirs)? {
        let spec = BatchSpec::read(&dir)?;
        let f = dir.join(RUNS_CSV);
        let rows = if f.exists() { read_runs(&f, &spec)?.0 } else { Vec::new() };
        let expected = spec.len();
        folders.push(FolderStatus { dir, rows: rows.len() as u64, ok: rows.iter().filter(|r| r.ok).count() as u64, expected, spec });
    }
    // A merged folder next to the shards (OUT/merged of scripts/slurm) holds the same rows again.
    if folders.iter().any(|f| f.spec.shard.is_some()) {
        folders.retain(|f| f.spec.shard.is_some());
    }
    let first = &folders[0];
    for f in &folders[1..] {
        if !f.spec.same_batch(&first.spec) {
            return Err(BatchError::Usage(format!(
                "batch-status: {} holds another batch than {} ({})",
                f.dir.display(),
                first.dir.display(),
                diff(&first.spec, &f.spec)
            )));
        }
    }
    let shard = first.spec.shard;
    folders.sort_by_key(|f| f.spec.shard.map_or(0, |s| s.index));
    for w in folders.windows(2) {
        if w[0].spec.shard.is_some() && w[0].spec.shard == w[1].spec.shard {
            return Err(BatchError::Usage(format!(
                "batch-status: {} and {} hold the same shard {}",
                w[0].dir.display(),
                w[1].dir.display(),
                w[0].spec.shard.map_or(String::new(), |s| s.to_string())
            )));
        }
    }
    let not_started = match shard {
        Some(s) => (1..=s.count).filter(|i| !folders.iter().any(|f| f.spec.shard.is_some_and(|t| t.index == *i))).collect(),
        None => Vec::new(),
    };
    Ok(BatchStatus { folders, not_started })
}
