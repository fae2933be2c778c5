//! Side-by-side comparison of methods: the `compare.csv` rows, their aggregation over seeds, the
//! paper's safety/efficiency weights, `table.md` in the shape of the paper's Tables I/II and the
//! comparison figures. Everything here is pure (strings in, strings out); running the
//! co-simulations is [`runner`].
//!
//! # Weights (paper Sect. VI-A-3)
//! "We first perform min-max normalization on the `d_min` and the inverse of the `t_total` of
//! three algorithms separately, and then apply softmax to the normalized data of each algorithm
//! to derive the respective weights." Our reading, for the methods `k` of one scenario:
//!
//! - `ŝ_k = (d_k − min d) / (max d − min d)` — normalised over the methods;
//! - `ê_k = (1/t_k − min 1/t) / (max 1/t − min 1/t)` — likewise;
//! - `(w_s, w_e)_k = softmax(ŝ_k, ê_k) = (e^ŝ, e^ê) / (e^ŝ + e^ê)` — per method, so
//!   `w_s + w_e = 1` for every method.
//!
//! A metric equal for all methods normalises to 0.5 for each (no method is favoured). With the
//! paper's Table I (ours 11.24 s / 0.43 m, Algames 7.61 s / 0.36 m, MPC 15.73 s / 1.91 m) this
//! gives `w_s` = 0.418 / 0.269 / 0.731: Algames weighs efficiency, MPC safety, CE in between —
//! the ordering of the paper's Fig. 8 (its bar heights are not given in the text).

pub mod figures;
pub mod flows;
pub mod runner;


use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// One run of `ceim compare` (a row of `compare.csv`; the column order is the contract). Every
/// column depends only on (scenario, method, seed, guard) but the wall-clock ones,
/// [`CompareRow::WALL_CLOCK_COLUMNS`] (see `docs/reproducibility.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompareRow {
    /// Scenario name.
    pub scenario: String,
    /// Method (`ce`, `fcfs`, `ne`, `mpc`, `sumo-…`).
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// Run status (`ok`, `timeout`, …, as in `summary.json`).
    pub status: String,
    /// Total transit time, in seconds (empty if unknown).
    pub t_total_s: Option<f64>,
    /// Minimum centre distance between vehicles of different approaches, in metres.
    pub d_min_m: Option<f64>,
    /// Brakes (stops after moving) summed over the vehicles.
    pub brakes_total: u32,
    /// SUMO collision events.
    pub collisions: u32,
    /// Planner capacity: planning cycles per second of planning wall time (1 / compute time,
    /// not the replanning rate), in Hz (0 for the `sumo-*` methods; wall clock). Column
    /// `planner_capacity_hz` (`planning_hz` in files written before; still read).
    #[serde(rename = "planner_capacity_hz", alias = "planning_hz")]
    pub planning_hz: f64,
    /// Mean `timeLoss` of SUMO's tripinfo over the vehicles, in seconds.
    pub mean_delay_s: Option<f64>,
    /// Episodes of two vehicle bodies overlapping (the geometric collision judge).
    pub overlaps: u32,
    /// Whether the controller's safety guard and deadlock breaker were on.
    pub guard: bool,
    /// Stop commands of the guard (vehicles × SUMO steps; 0 with the guard off).
    pub guard_interventions: u64,
    /// Vehicles released by the deadlock breaker.
    pub deadlock_breaks: u64,
    /// Largest |jerk| of an executed motion over the vehicles, m/s³ (`summary.json`
    /// `max_jerk_mps3`; 0 for the `sumo-*` methods, whose vehicles the controller never drives).
    #[serde(default)]
    pub max_jerk_mps3: f64,
    /// Controller samples (vehicles × SUMO steps) of a body outside the cells its plan's checked
    /// footprint allows (`summary.json` `occupancy_violations`; only methods whose plans carry a
    /// footprint are checked: `ce` in the body model, `fcfs`; 0 for the others). Empty in files
    /// written before the column existed.
    #[serde(default)]
    pub occupancy_violations: u64,
}

impl CompareRow {
    /// The columns that are wall-clock measurements (they differ from run to run).
    pub const WALL_CLOCK_COLUMNS: &'static [&'static str] = &["planner_capacity_hz"];
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub std: f64,
    /// Number of values.
    pub n: usize,
}

impl MeanStd {
    /// Of the finite values (`None` if there are none).
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Option<MeanStd> {
        let v: Vec<f64> = xs.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let std = if n > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 };
        Some(MeanStd { mean, std, n })
    }
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// One method of one scenario, over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodSummary {
    /// Method.
    pub method: String,
    /// Runs (all statuses).
    pub runs: usize,
    /// Runs with status `ok`.
    pub ok: usize,
    /// Planning frequency over the ok runs.
    pub f_hz: Option<MeanStd>,
    /// `t_total` over the ok runs.
    pub t_total_s: Option<MeanStd>,
    /// `d_min` over the ok runs.
    pub d_min_m: Option<MeanStd>,
    /// Brakes over the ok runs.
    pub brakes: Option<MeanStd>,
    /// Collisions over all runs (sum).
    pub collisions: u32,
    /// Body overlaps over all runs (sum).
    pub overlaps: u32,
    /// Guard stop commands over all runs (sum).
    pub guard_interventions: u64,
    /// Deadlock-breaker releases over all runs (sum).
    pub deadlock_breaks: u64,
    /// The guard setting of the runs: `on`, `off` or `mixed`.
    pub guard: String,
    /// Mean delay over the ok runs.
    pub delay_s: Option<MeanStd>,
    /// The paper's weights, from the means (`None` if a mean is missing).
    pub weights: Option<Weights>,
}

/// The safety and efficiency weights of one method (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Weights {
    /// Normalised `d_min`.
    pub norm_safety: f64,
    /// Normalised `1/t_total`.
    pub norm_efficiency: f64,
    /// `w_s`.
    pub safety: f64,
    /// `w_e`.
    pub efficiency: f64,
}

/// Why the weights cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    /// A `t_total` is not positive or a value is not finite.
    #[error("method {0}: t_total must be > 0 and d_min finite")]
    BadValue(String),
}

fn min_max(xs: &[f64]) -> Vec<f64> {
    let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    xs.iter().map(|&x| if hi - lo > 1e-12 * hi.abs().max(1.0) { (x - lo) / (hi - lo) } else { 0.5 }).collect()
}

/// The paper's weights for methods given as `(name, t_total_s, d_min_m)` (module doc).
pub fn weights(methods: &[(&str, f64, f64)]) -> Result<Vec<Weights>, WeightsError> {
    for (m, t, d) in methods {
        if !(t.is_finite() && *t > 0.0 && d.is_finite()) {
            return Err(WeightsError::BadValue(m.to_string()));
        }
    }
    let ns = min_max(&methods.iter().map(|m| m.2).collect::<Vec<_>>());
    let ne = min_max(&methods.iter().map(|m| 1.0 / m.1).collect::<Vec<_>>());
    Ok(ns
        .iter()
        .zip(&ne)
        .map(|(&s, &e)| {
            let (xs, xe) = (s.exp(), e.exp());
            Weights { norm_safety: s, norm_efficiency: e, safety: xs / (xs + xe), efficiency: xe / (xs + xe) }
        })
        .collect())
}

/// Group rows by scenario (in first-seen order) and method (in `methods` order, then others).
pub fn summarize(rows: &[CompareRow], methods: &[String]) -> Vec<(String, Vec<MethodSummary>)> {
    let mut scen: Vec<String> = Vec::new();
    for r in rows {
        if !scen.contains(&r.scenario) {
            scen.push(r.scenario.clone());
        }
    }
    let mut out = Vec::new();
    for s in scen {
        let mut order: Vec<String> = methods.to_vec();
        for r in rows.iter().filter(|r| r.scenario == s) {
            if !order.contains(&r.method) {
                order.push(r.method.clone());
            }
        }
        let mut ms: Vec<MethodSummary> = Vec::new();
        for m in order {
            let runs: Vec<&CompareRow> = rows.iter().filter(|r| r.scenario == s && r.method == m).collect();
            if runs.is_empty() {
                continue;
            }
            let ok: Vec<&&CompareRow> = runs.iter().filter(|r| r.status == "ok").collect();
            ms.push(MethodSummary {
                method: m.clone(),
                runs: runs.len(),
                ok: ok.len(),
                f_hz: MeanStd::of(ok.iter().map(|r| r.planning_hz)),
                t_total_s: MeanStd::of(ok.iter().filter_map(|r| r.t_total_s)),
                d_min_m: MeanStd::of(ok.iter().filter_map(|r| r.d_min_m)),
                brakes: MeanStd::of(ok.iter().map(|r| r.brakes_total as f64)),
                collisions: runs.iter().map(|r| r.collisions).sum(),
                overlaps: runs.iter().map(|r| r.overlaps).sum(),
                guard_interventions: runs.iter().map(|r| r.guard_interventions).sum(),
                deadlock_breaks: runs.iter().map(|r| r.deadlock_breaks).sum(),
                guard: match (runs.iter().all(|r| r.guard), runs.iter().any(|r| r.guard)) {
                    (true, _) => "on".into(),
                    (false, true) => "mixed".into(),
                    (false, false) => "off".into(),
                },
                delay_s: MeanStd::of(ok.iter().filter_map(|r| r.mean_delay_s)),
                weights: None,
            });
        }
        let have: Vec<(usize, (&str, f64, f64))> = ms
            .iter()
            .enumerate()
            .filter_map(|(i, m)| Some((i, (m.method.as_str(), m.t_total_s?.mean, m.d_min_m?.mean))))
            .collect();
        if have.len() >= 2 {
            let input: Vec<(&str, f64, f64)> = have.iter().map(|h| h.1).collect();
            if let Ok(w) = weights(&input) {
                let idx: Vec<usize> = have.iter().map(|h| h.0).collect();
                for (i, w) in idx.into_iter().zip(w) {
                    ms[i].weights = Some(w);
                }
            }
        }
        out.push((s, ms));
    }
    out
}

fn ms(x: Option<MeanStd>, digits: usize) -> String {
    match x {
        None => "–".into(),
        Some(m) if m.n > 1 => format!("{:.*} ± {:.*}", digits, m.mean, digits, m.std),
        Some(m) => format!("{:.*}", digits, m.mean),
    }
}

/// `table.md`: per scenario, the paper's Table I/II rows (f, t_total, d_min) per method as mean
/// ± std over the ok seeds, then brakes, collisions, delay and the weights.
pub fn table_md(summaries: &[(String, Vec<MethodSummary>)], command: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Method comparison\n");
    let _ = writeln!(s, "Produced by `{command}`. Values are mean ± sample std over the seeds whose run ended `ok` (`ok/runs` column); collisions (SUMO's check), body overlaps (geometric check), guard stops (vehicles × SUMO steps the controller's safety guard told to stop) and deadlock breaks are summed over all runs; `guard` says whether the controller's guard was on. `f` is planning cycles per second of planning wall time (0: no planner). Weights: paper Sect. VI-A-3 (min-max normalisation of d_min and 1/t_total across the methods of the scenario, softmax per method), from the means.\n");
    for (scen, ms_) in summaries {
        let _ = writeln!(s, "## {scen}\n");
        let mut head = String::from("| |");
        let mut sep = String::from("|---|");
        for m in ms_ {
            let _ = write!(head, " {} |", m.method);
            sep.push_str("---|");
        }
        let _ = writeln!(s, "{head}\n{sep}");
        let row = |label: &str, f: &dyn Fn(&MethodSummary) -> String| {
            let mut r = format!("| {label} |");
            for m in ms_ {
                let _ = write!(r, " {} |", f(m));
            }
            r
        };
        let lines = [
            row("ok/runs", &|m| format!("{}/{}", m.ok, m.runs)),
            row("f: planner capacity (Hz)", &|m| ms(m.f_hz, 2)),
            row("t_total (s)", &|m| ms(m.t_total_s, 2)),
            row("d_min (m)", &|m| ms(m.d_min_m, 3)),
            row("brakes", &|m| ms(m.brakes, 1)),
            row("collisions", &|m| m.collisions.to_string()),
            row("body overlaps", &|m| m.overlaps.to_string()),
            row("guard", &|m| m.guard.clone()),
            row("guard stops", &|m| m.guard_interventions.to_string()),
            row("deadlock breaks", &|m| m.deadlock_breaks.to_string()),
            row("mean delay (s)", &|m| ms(m.delay_s, 2)),
            row("w_s", &|m| m.weights.map_or("–".into(), |w| format!("{:.3}", w.safety))),
            row("w_e", &|m| m.weights.map_or("–".into(), |w| format!("{:.3}", w.efficiency))),
        ];
        for l in lines {
            let _ = writeln!(s, "{l}");
        }
        s.push('\n');
    }
    s
}

/// Rows keyed by `(scenario, method, seed)`, for comparisons that ignore order.
pub fn by_key(rows: &[CompareRow]) -> BTreeMap<(String, String, u64), &CompareRow> {
    rows.iter().map(|r| ((r.scenario.clone(), r.method.clone(), r.seed), r)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_hand_example() {
        // A: t = 10 s, d = 1 m; B: 5 s, 0.5 m; C: 20 s, 2 m.
        // 1/t = 0.1, 0.2, 0.05 → normalised 1/3, 1, 0; d → 1/3, 0, 1.
        // A: softmax(1/3, 1/3) = (0.5, 0.5); B: softmax(0, 1) → w_s = 1/(1+e);
        // C: softmax(1, 0) → w_s = e/(1+e).
        let w = weights(&[("A", 10.0, 1.0), ("B", 5.0, 0.5), ("C", 20.0, 2.0)]).unwrap();
        let e = std::f64::consts::E;
        assert!((w[0].norm_safety - 1.0 / 3.0).abs() < 1e-12 && (w[0].norm_efficiency - 1.0 / 3.0).abs() < 1e-12);
        assert!((w[0].safety - 0.5).abs() < 1e-12 && (w[0].efficiency - 0.5).abs() < 1e-12);
        assert!((w[1].safety - 1.0 / (1.0 + e)).abs() < 1e-12, "{:?}", w[1]);
        assert!((w[1].safety - 0.268_941_421_369_995).abs() < 1e-12);
        assert!((w[2].safety - e / (1.0 + e)).abs() < 1e-12);
        for x in &w {
            assert!((x.safety + x.efficiency - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn weights_of_the_papers_table_one() {
        let w = weights(&[("ours", 11.24, 0.43), ("algames", 7.61, 0.36), ("mpc", 15.73, 1.91)]).unwrap();
        // ŝ = 0.07/1.55; ê = (1/11.24 − 1/15.73)/(1/7.61 − 1/15.73).
        let s: f64 = 0.07 / 1.55;
        let e = (1.0 / 11.24 - 1.0 / 15.73) / (1.0 / 7.61 - 1.0 / 15.73);
        assert!((w[0].safety - 1.0 / (1.0 + (e - s).exp())).abs() < 1e-12);
        assert!((w[0].safety - 0.418).abs() < 5e-4, "{:?}", w[0]);
        assert!(w[1].safety < w[0].safety && w[0].safety < w[2].safety);
    }

    #[test]
    fn degenerate_and_bad_inputs() {
        let w = weights(&[("a", 10.0, 1.0), ("b", 10.0, 1.0)]).unwrap();
        assert!(w.iter().all(|x| (x.safety - 0.5).abs() < 1e-12));
        assert_eq!(weights(&[("a", 0.0, 1.0)]).unwrap_err(), WeightsError::BadValue("a".into()));
    }

    fn row(s: &str, m: &str, seed: u64, t: f64, d: f64, status: &str) -> CompareRow {
        CompareRow {
            scenario: s.into(),
            method: m.into(),
            seed,
            status: status.into(),
            t_total_s: Some(t),
            d_min_m: Some(d),
            brakes_total: 1,
            collisions: 0,
            planning_hz: 5.0,
            mean_delay_s: Some(1.0),
            overlaps: 0,
            guard: true,
            guard_interventions: 0,
            deadlock_breaks: 0,
            max_jerk_mps3: 0.0,
            occupancy_violations: 0,
        }
    }

    #[test]
    fn summary_means_and_table() {
        let rows = vec![
            row("two", "ce", 1, 10.0, 0.4, "ok"),
            row("two", "ce", 2, 12.0, 0.6, "ok"),
            row("two", "ce", 3, 99.0, 0.0, "timeout"),
            row("two", "mpc", 1, 15.0, 1.9, "ok"),
        ];
        let s = summarize(&rows, &["ce".into(), "mpc".into(), "ne".into()]);
        assert_eq!(s.len(), 1);
        let ce = &s[0].1[0];
        assert_eq!((ce.runs, ce.ok), (3, 2));
        let t = ce.t_total_s.unwrap();
        assert!((t.mean - 11.0).abs() < 1e-12 && (t.std - 2f64.sqrt()).abs() < 1e-12);
        assert!(s[0].1.iter().all(|m| m.weights.is_some()));
        let md = table_md(&s, "ceim compare x");
        assert!(md.contains("| t_total (s) | 11.00 ± 1.41 | 15.00 |"), "{md}");
        assert!(md.contains("| ok/runs | 2/3 | 1/1 |"));
    }

}
