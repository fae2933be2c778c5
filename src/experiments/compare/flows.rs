//! The continuous-traffic part of `ceim compare`: for runs of flow scenarios (`[flow]`),
//! `flows.csv` (one row per run), `flows.md` (per demand and method: throughput, delay, stops,
//! safety counters, planning cycle) and `delay_vs_demand.svg` (mean delay against total demand,
//! one line per method). Pure: summaries in, strings out.

use super::MeanStd;
use crate::report::output::Summary;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// One flow run (a row of `flows.csv`). The wall-clock columns are
/// [`FlowRow::WALL_CLOCK_COLUMNS`]; every other one depends only on (scenario, method, seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowRow {
    /// Scenario name.
    pub scenario: String,
    /// Method.
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// Run status.
    pub status: String,
    /// Configured total demand, in vehicles per hour.
    pub demand_veh_h: f64,
    /// Throughput in the measurement window, in vehicles per hour.
    pub throughput_veh_h: f64,
    /// Mean `timeLoss` of the measured vehicles, in seconds.
    pub delay_mean_s: Option<f64>,
    /// 95th percentile of `timeLoss`, in seconds.
    pub delay_p95_s: Option<f64>,
    /// Mean `departDelay`, in seconds.
    pub depart_delay_mean_s: Option<f64>,
    /// Mean stops per vehicle.
    pub stops_mean: Option<f64>,
    /// SUMO collisions.
    pub collisions: u32,
    /// Minimum centre distance between vehicles of different approaches, in metres.
    pub d_min_m: Option<f64>,
    /// Measured vehicles.
    pub measured: usize,
    /// Most vehicles in the control zone at once.
    pub max_in_zone: usize,
    /// Guard stop decisions (vehicles × SUMO steps).
    pub guard_interventions: u64,
    /// Deadlock-breaker releases.
    pub deadlock_breaks: u64,
    /// Refinement fallbacks (braking profile) of vehicles the controller drove, vehicle-cycles.
    pub qp_fallbacks_controlled: u64,
    /// Median planning cycle, in milliseconds (0 without a planner; wall clock).
    pub cycle_median_ms: f64,
    /// 95th-percentile planning cycle, in milliseconds (wall clock).
    pub cycle_p95_ms: f64,
}

impl FlowRow {
    /// The columns that are wall-clock measurements (they differ from run to run).
    pub const WALL_CLOCK_COLUMNS: &'static [&'static str] = &["cycle_median_ms", "cycle_p95_ms"];
}

impl FlowRow {
    /// The row of a run's summary; `None` if the run had no flow metrics.
    pub fn of(s: &Summary, scenario: &str, method: &str, seed: u64, status: &str) -> Option<FlowRow> {
        let m = s.flow.as_ref()?;
        Some(FlowRow {
            scenario: scenario.to_string(),
            method: method.to_string(),
            seed,
            status: status.to_string(),
            demand_veh_h: m.demand_veh_h,
            throughput_veh_h: m.throughput_veh_h,
            delay_mean_s: m.delay_mean_s,
            delay_p95_s: m.delay_p95_s,
            depart_delay_mean_s: m.depart_delay_mean_s,
            stops_mean: m.stops_mean,
            collisions: s.collisions as u32,
            d_min_m: s.d_min_m,
            measured: m.measured,
            max_in_zone: m.max_in_zone,
            guard_interventions: s.guard_interventions,
            deadlock_breaks: s.deadlock_breaks,
            qp_fallbacks_controlled: s.qp_fallbacks_controlled,
            cycle_median_ms: s.stages.cycle.median_s * 1e3,
            cycle_p95_ms: s.stages.cycle.p95_s * 1e3,
        })
    }
}

fn cell(x: Option<MeanStd>, digits: usize) -> String {
    match x {
        None => "–".into(),
        Some(m) if m.n > 1 => format!("{:.*} ± {:.*}", digits, m.mean, digits, m.std),
        Some(m) => format!("{:.*}", digits, m.mean),
    }
}

/// The demands (ascending) and methods (in `methods` order, then others) of the rows.
fn axes(rows: &[FlowRow], methods: &[String]) -> (Vec<f64>, Vec<String>) {
    let mut demands: Vec<f64> = Vec::new();
    for r in rows {
        if !demands.iter().any(|d| (d - r.demand_veh_h).abs() < 1e-9) {
            demands.push(r.demand_veh_h);
        }
    }
    demands.sort_by(f64::total_cmp);
    let mut ms: Vec<String> = methods.iter().filter(|m| rows.iter().any(|r| &r.method == *m)).cloned().collect();
    for r in rows {
        if !ms.contains(&r.method) {
            ms.push(r.method.clone());
        }
    }
    (demands, ms)
}

/// `flows.md`: one table per demand, methods as columns; values are mean ± std over the seeds
/// whose run ended `ok`, collisions summed over all runs.
pub fn flows_md(rows: &[FlowRow], methods: &[String], command: &str) -> String {
    let (demands, ms) = axes(rows, methods);
    let mut s = String::new();
    let _ = writeln!(s, "# Continuous traffic\n");
    let _ = writeln!(s, "Produced by `{command}`. Per total demand, mean ± sample std over the seeds whose run ended `ok` (`ok/runs`); delay is SUMO's `timeLoss` of the vehicles scheduled to depart after the warm-up and before the end of the arrivals; throughput counts vehicles finishing their route in that window; collisions are summed over all runs. Cycle times are wall clock on a shared machine.\n");
    for d in &demands {
        let _ = writeln!(s, "## {d:.0} veh/h\n");
        let mut head = String::from("| |");
        let mut sep = String::from("|---|");
        for m in &ms {
            let _ = write!(head, " {m} |");
            sep.push_str("---|");
        }
        let _ = writeln!(s, "{head}\n{sep}");
        let sel = |m: &str| -> (Vec<&FlowRow>, Vec<&FlowRow>) {
            let all: Vec<&FlowRow> = rows.iter().filter(|r| r.method == m && (r.demand_veh_h - d).abs() < 1e-9).collect();
            let ok = all.iter().copied().filter(|r| r.status == "ok").collect();
            (all, ok)
        };
        type F<'a> = &'a dyn Fn(&[&FlowRow], &[&FlowRow]) -> String;
        let lines: [(&str, F); 13] = [
            ("ok/runs", &|a, o| format!("{}/{}", o.len(), a.len())),
            ("throughput (veh/h)", &|_, o| cell(MeanStd::of(o.iter().map(|r| r.throughput_veh_h)), 0)),
            ("mean delay (s)", &|_, o| cell(MeanStd::of(o.iter().filter_map(|r| r.delay_mean_s)), 1)),
            ("p95 delay (s)", &|_, o| cell(MeanStd::of(o.iter().filter_map(|r| r.delay_p95_s)), 1)),
            ("mean insertion delay (s)", &|_, o| cell(MeanStd::of(o.iter().filter_map(|r| r.depart_delay_mean_s)), 1)),
            ("stops / vehicle", &|_, o| cell(MeanStd::of(o.iter().filter_map(|r| r.stops_mean)), 2)),
            ("collisions", &|a, _| a.iter().map(|r| r.collisions).sum::<u32>().to_string()),
            ("d_min (m)", &|_, o| cell(MeanStd::of(o.iter().filter_map(|r| r.d_min_m)), 2)),
            ("max in zone", &|_, o| o.iter().map(|r| r.max_in_zone).max().map_or("–".into(), |x| x.to_string())),
            ("guard stops", &|_, o| cell(MeanStd::of(o.iter().map(|r| r.guard_interventions as f64)), 0)),
            ("deadlock breaks", &|_, o| cell(MeanStd::of(o.iter().map(|r| r.deadlock_breaks as f64)), 1)),
            ("refinement fallbacks of driven vehicles", &|_, o| cell(MeanStd::of(o.iter().map(|r| r.qp_fallbacks_controlled as f64)), 0)),
            ("cycle median / p95 (ms)", &|_, o| {
                let md = MeanStd::of(o.iter().map(|r| r.cycle_median_ms));
                let p = MeanStd::of(o.iter().map(|r| r.cycle_p95_ms));
                match (md, p) {
                    (Some(a), Some(b)) if a.mean > 0.0 => format!("{:.1} / {:.1}", a.mean, b.mean),
                    _ => "–".into(),
                }
            }),
        ];
        for (label, f) in lines {
            let mut r = format!("| {label} |");
            for m in &ms {
                let (a, o) = sel(m);
                let _ = write!(r, " {} |", f(&a, &o));
            }
            let _ = writeln!(s, "{r}");
        }
        s.push('\n');
    }
    s
}

const COLORS: [&str; 8] = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"];

/// `delay_vs_demand.svg`: mean delay (mean over the ok seeds) against total demand, one polyline
/// per method.
pub fn delay_vs_demand_svg(rows: &[FlowRow], methods: &[String]) -> String {
    let (demands, ms) = axes(rows, methods);
    let (w, h) = (640.0, 400.0);
    let (l, r, t, b) = (60.0, 150.0, 30.0, 50.0);
    let (x0, x1, y0, y1) = (l, w - r, t, h - b);
    let series: Vec<(String, Vec<(f64, f64)>)> = ms
        .iter()
        .map(|m| {
            let pts = demands
                .iter()
                .filter_map(|&d| {
                    let ok = rows.iter().filter(|r| &r.method == m && (r.demand_veh_h - d).abs() < 1e-9 && r.status == "ok");
                    MeanStd::of(ok.filter_map(|r| r.delay_mean_s)).map(|x| (d, x.mean))
                })
                .collect();
            (m.clone(), pts)
        })
        .collect();
    let dmax = demands.iter().cloned().fold(0.0, f64::max).max(1.0);
    let ytop = series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)).fold(0.0, f64::max);
    let ymax = {
        let v = (ytop * 1.1).max(1.0);
        let mag = 10f64.powf(v.log10().floor());
        [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|k| k * mag).find(|x| *x >= v).unwrap_or(10.0 * mag)
    };
    let xm = |d: f64| x0 + d / (dmax * 1.05) * (x1 - x0);
    let ym = |v: f64| y1 - (v / ymax).clamp(0.0, 1.0) * (y1 - y0);
    let mut s = String::new();
    let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif">"#);
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/><text x="{:.1}" y="18" font-size="14" text-anchor="middle">Mean delay (timeLoss) vs total demand</text>"#, (x0 + x1) / 2.0);
    for k in 0..=5 {
        let v = ymax * k as f64 / 5.0;
        let y = ym(v);
        let _ = writeln!(s, r##"<line x1="{x0:.1}" y1="{y:.1}" x2="{x1:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{v:.0}</text>"##, x0 - 5.0, y + 4.0);
    }
    for &d in &demands {
        let x = xm(d);
        let _ = writeln!(s, r#"<text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{d:.0}</text>"#, y1 + 16.0);
    }
    let _ = writeln!(s, r#"<line x1="{x0}" y1="{y1}" x2="{x1}" y2="{y1}" stroke="black"/><line x1="{x0}" y1="{y0}" x2="{x0}" y2="{y1}" stroke="black"/>"#);
    let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">total demand (veh/h)</text>"#, (x0 + x1) / 2.0, h - 12.0);
    let _ = writeln!(s, r#"<text x="16" y="{:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 16 {:.1})">mean delay (s)</text>"#, (y0 + y1) / 2.0, (y0 + y1) / 2.0);
    for (k, (m, pts)) in series.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        let path: Vec<String> = pts.iter().map(|&(d, v)| format!("{:.1},{:.1}", xm(d), ym(v))).collect();
        if !path.is_empty() {
            let _ = writeln!(s, r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="2"/>"#, path.join(" "));
        }
        for &(d, v) in pts {
            let _ = writeln!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{c}"><title>{m} {d:.0} veh/h: {v:.1} s</title></circle>"#, xm(d), ym(v));
        }
        let ly = y0 + 18.0 * k as f64;
        let _ = writeln!(s, r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{c}" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-size="12">{}</text>"#, x1 + 12.0, x1 + 32.0, x1 + 38.0, ly + 4.0, m.replace('&', "&amp;").replace('<', "&lt;"));
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(m: &str, d: f64, delay: f64, status: &str) -> FlowRow {
        FlowRow {
            scenario: format!("flow-{d}"),
            method: m.into(),
            seed: 1,
            status: status.into(),
            demand_veh_h: d,
            throughput_veh_h: d,
            delay_mean_s: Some(delay),
            delay_p95_s: Some(2.0 * delay),
            depart_delay_mean_s: Some(0.0),
            stops_mean: Some(1.0),
            collisions: 0,
            d_min_m: Some(5.0),
            measured: 10,
            max_in_zone: 8,
            guard_interventions: 3,
            deadlock_breaks: 0,
            qp_fallbacks_controlled: 0,
            cycle_median_ms: 10.0,
            cycle_p95_ms: 20.0,
        }
    }

    #[test]
    fn table_and_plot() {
        let rows = vec![row("ce", 300.0, 5.0, "ok"), row("ce", 600.0, 9.0, "ok"), row("fcfs", 600.0, 7.0, "ok"), row("fcfs", 300.0, 99.0, "timeout")];
        let md = flows_md(&rows, &["fcfs".into(), "ce".into()], "ceim compare x");
        assert!(md.contains("## 300 veh/h") && md.contains("## 600 veh/h"), "{md}");
        assert!(md.contains("| | fcfs | ce |"), "{md}");
        assert!(md.contains("| ok/runs | 0/1 | 1/1 |"), "{md}");
        assert!(md.contains("| mean delay (s) | 7.0 | 9.0 |"), "{md}");
        let svg = delay_vs_demand_svg(&rows, &["ce".into(), "fcfs".into()]);
        // ce has two points, fcfs one (its 300 veh/h run failed).
        assert_eq!(svg.matches("<circle").count(), 3);
        assert!(svg.contains("ce 600 veh/h: 9.0 s"));
    }
}
