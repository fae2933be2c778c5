//! What a folder's rows say: the braking histogram, counts, the summary text.

use super::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Braking-count distribution over the `ok` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// `counts[k]` = ok runs with `brakes_total == k`, for k = 0..=max.
    pub counts: Vec<u64>,
}

impl Histogram {
    /// The histogram of `records` (ok runs only).
    pub fn of(records: &[RunRecord]) -> Histogram {
        let mut counts: Vec<u64> = Vec::new();
        for r in records.iter().filter(|r| r.ok) {
            let k = r.brakes_total.unwrap_or(0) as usize;
            if counts.len() <= k {
                counts.resize(k + 1, 0);
            }
            counts[k] += 1;
        }
        Histogram { counts }
    }

    /// Number of runs counted.
    pub fn runs(&self) -> u64 { self.counts.iter().sum() }

    /// Shares of 0, 1–2 and ≥ 3 brakes (fractions; zeros when empty).
    pub fn shares(&self) -> [f64; 3] {
        let n = self.runs() as f64;
        if n == 0.0 {
            return [0.0; 3];
        }
        let c = |k: usize| self.counts.get(k).copied().unwrap_or(0) as f64;
        let rest: u64 = self.counts.iter().skip(3).sum();
        [c(0) / n, (c(1) + c(2)) / n, rest as f64 / n]
    }

    /// `histogram.csv` text: `brakes_total,runs,share`.
    pub fn csv(&self) -> String {
        let n = self.runs().max(1) as f64;
        let mut s = String::from("brakes_total,runs,share\n");
        for (k, c) in self.counts.iter().enumerate() {
            s.push_str(&format!("{k},{c},{:.4}\n", *c as f64 / n));
        }
        s
    }
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// Counts over a folder's rows, for the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStats {
    /// Rows.
    pub rows: u64,
    /// Rows with status ok.
    pub ok: u64,
    /// Rows with status error.
    pub errors: u64,
    /// Runs (ok or not) with at least one SUMO collision.
    pub runs_with_collision: u64,
    /// Runs (ok or not) with at least one body overlap.
    pub runs_with_overlap: u64,
    /// Runs (ok or not) whose d_min is below the car length (near misses, collisions included).
    pub near_misses: u64,
    /// Smallest d_min over ok runs, in metres.
    pub d_min_m: Option<f64>,
    /// Median d_min over ok runs, in metres.
    pub d_min_median_m: Option<f64>,
    /// Mean t_total over ok runs, in seconds.
    pub t_total_mean_s: Option<f64>,
    /// Sum of the runs' wall times, in seconds.
    pub run_wall_s: f64,
}

impl BatchStats {
    /// Statistics of `records` under `spec`.
    pub fn of(spec: &BatchSpec, records: &[RunRecord]) -> BatchStats {
        let ok: Vec<&RunRecord> = records.iter().filter(|r| r.ok).collect();
        let thr = spec.near_miss_m();
        let mut d: Vec<f64> = ok.iter().filter_map(|r| r.d_min_m).collect();
        d.sort_by(f64::total_cmp);
        let t: Vec<f64> = ok.iter().filter_map(|r| r.t_total_s).collect();
        BatchStats {
            rows: records.len() as u64,
            ok: ok.len() as u64,
            errors: (records.len() - ok.len()) as u64,
            runs_with_collision: records.iter().filter(|r| r.collisions > 0).count() as u64,
            runs_with_overlap: records.iter().filter(|r| r.overlaps > 0).count() as u64,
            near_misses: records.iter().filter(|r| r.d_min_m.is_some_and(|x| x < thr)).count() as u64,
            d_min_m: d.first().copied(),
            d_min_median_m: if d.is_empty() { None } else { Some(d[d.len() / 2]) },
            t_total_mean_s: if t.is_empty() { None } else { Some(t.iter().sum::<f64>() / t.len() as f64) },
            run_wall_s: records.iter().map(|r| r.wall_s).sum(),
        }
    }
}

/// The summary text of a folder (what `ceim batch`, `merge` and `plot` print).
pub fn summary_text(spec: &BatchSpec, records: &[RunRecord]) -> String {
    let st = BatchStats::of(spec, records);
    let h = Histogram::of(records);
    let sh = h.shares();
    let pct = |x: f64| format!("{:5.1} %", 100.0 * x);
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    let mut s = String::new();
    s.push_str(&format!(
        "batch {} ({}), method {}, seed {}, sigma_alpha {}, sigma_beta {}, safety layer {}, controller guard {}{}\n",
        spec.scenario_name,
        spec.scenario,
        spec.method,
        spec.seed,
        spec.noise.sigma_alpha,
        spec.noise.sigma_beta,
        if spec.safety_layer { "ON" } else { "OFF (the paper's independent sampling)" },
        if spec.guard { "ON" } else { "OFF" },
        spec.shard.map_or(String::new(), |s| format!(", shard {s}")),
    ));
    s.push_str(&format!("rows {} of {}: {} ok, {} error\n", st.rows, spec.len(), st.ok, st.errors));
    s.push_str(&format!("braking (total over vehicles, {} ok runs)   this batch   paper\n", h.runs()));
    let labels = ["  0 brakes", "  1-2 brakes", "  >= 3 brakes"];
    for k in 0..3 {
        s.push_str(&format!("{:<42}{}    {}\n", labels[k], pct(sh[k]), pct(PAPER_SHARES[k])));
    }
    s.push_str(&format!(
        "collisions (all rows): {} runs (SUMO), {} runs (body overlap); near misses (d_min < {} m car length): {} runs\n",
        st.runs_with_collision,
        st.runs_with_overlap,
        spec.near_miss_m(),
        st.near_misses
    ));
    s.push_str(&format!("d_min: min {} m, median {} m; mean t_total {} s\n", f(st.d_min_m), f(st.d_min_median_m), f(st.t_total_mean_s)));
    s.push_str(&format!(
        "controller guard: {} stop commands in {} runs, {} deadlock breaks in {} runs\n",
        records.iter().map(|r| r.guard_interventions).sum::<u64>(),
        records.iter().filter(|r| r.guard_interventions > 0).count(),
        records.iter().map(|r| r.deadlock_breaks).sum::<u64>(),
        records.iter().filter(|r| r.deadlock_breaks > 0).count(),
    ));
    let errs: BTreeMap<String, u64> = records.iter().filter(|r| !r.ok).fold(BTreeMap::new(), |mut m, r| {
        let kind = r.message.split(':').next().unwrap_or("").to_string();
        *m.entry(kind).or_default() += 1;
        m
    });
    for (k, n) in errs {
        s.push_str(&format!("errors: {n} x {k}\n"));
    }
    s
}

/// Write `histogram.csv` and `histogram.svg` of `records` into `dir`; returns the files.
pub fn write_histogram(dir: &Path, spec: &BatchSpec, records: &[RunRecord]) -> Result<Vec<PathBuf>, BatchError> {
    let h = Histogram::of(records);
    let csv_f = dir.join("histogram.csv");
    std::fs::write(&csv_f, h.csv()).map_err(io(&csv_f))?;
    let svg_f = dir.join("histogram.svg");
    let title = format!(
        "{}: braking occurrences, {} runs, safety layer {}, guard {}",
        spec.scenario_name,
        h.runs(),
        if spec.safety_layer { "on" } else { "off" },
        if spec.guard { "on" } else { "off" }
    );
    std::fs::write(&svg_f, crate::report::plot_hist::histogram_svg(&title, &h.counts, &PAPER_SHARES)).map_err(io(&svg_f))?;
    Ok(vec![csv_f, svg_f])
}
