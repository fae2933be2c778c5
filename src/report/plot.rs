//! SVG figures of a run, drawn from its result folder (`vehicles.csv`, `plans.csv`,
//! `summary.json`), written by hand (no plotting crate):
//! - `space_time.svg`: distance along the path (0 = junction-box entry) against time per vehicle,
//!   the conflict zone (the junction box) shaded;
//! - `speed.svg`: speed (solid) and IM-commanded speed (dashed) against time per vehicle;
//! - `probabilities.svg`: the paper's "preference vs recommended probabilities" bars for one
//!   planning cycle (the cycle where the CE recommendation lowered the risk objective most).

use crate::report::output::{read_csv, split_f64, OutputError, PlanRow, Summary, VehicleRow};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The vehicle palette of the figures (and of sumo-gui, `crate::sumo::inputs`).
pub const COLORS: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// A vehicle's colour, the same in every figure of a run and of every run of the scenario
/// (`ceim compare`): by its position in the scenario (`summary.json` `vehicles`), ids not in the
/// summary after them in id order.
pub fn vehicle_color(summary: &Summary, id: &str) -> &'static str {
    let k = summary.vehicles.iter().position(|v| v.id == id).unwrap_or_else(|| summary.vehicles.len() + id.bytes().map(usize::from).sum::<usize>());
    COLORS[k % COLORS.len()]
}

/// A vehicle's label, one scheme in every figure: `id (from <approach>, <turn>)` — the approach is
/// the arm it comes from.
pub fn vehicle_label(summary: &Summary, id: &str) -> String {
    match summary.vehicles.iter().find(|v| v.id == id) {
        Some(v) => format!("{id} (from {}, {})", v.approach, v.turn),
        None => id.to_string(),
    }
}

/// Linear axis mapping with "nice" ticks.
#[derive(Debug, Clone, Copy)]
struct Axis {
    lo: f64,
    hi: f64,
    px0: f64,
    px1: f64,
}

impl Axis {
    fn new(lo: f64, hi: f64, px0: f64, px1: f64) -> Axis {
        let (lo, hi) = if (hi - lo).abs() < 1e-12 { (lo - 0.5, hi + 0.5) } else { (lo, hi) };
        Axis { lo, hi, px0, px1 }
    }
    fn map(&self, v: f64) -> f64 { self.px0 + (v - self.lo) / (self.hi - self.lo) * (self.px1 - self.px0) }
    fn ticks(&self) -> Vec<f64> {
        let span = self.hi - self.lo;
        let raw = span / 6.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
        let mut t = (self.lo / step).ceil() * step;
        let mut out = Vec::new();
        while t <= self.hi + 1e-9 * span {
            out.push(if t.abs() < 1e-12 * span { 0.0 } else { t });
            t += step;
        }
        out
    }
}

fn fmt_tick(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn esc(s: &str) -> String { s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;") }

/// A figure with one plot area.
struct Figure {
    svg: String,
    x: Axis,
    y: Axis,
}

// Repeats only in shape (a list of named constants): declarations, no logic to share.
const W: f64 = 840.0;
const H: f64 = 440.0;
const L: f64 = 70.0;
const R: f64 = 260.0;
const T: f64 = 40.0;
const B: f64 = 55.0;

impl Figure {
    fn new(title: &str, xlabel: &str, ylabel: &str, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> Figure {
        let x = Axis::new(x0, x1, L, W - R);
        let y = Axis::new(y0, y1, H - B, T);
        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(svg, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = writeln!(svg, r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#, (L + W - R) / 2.0, esc(title));
        let _ = writeln!(svg, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, (L + W - R) / 2.0, H - 15.0, esc(xlabel));
        let _ = writeln!(
            svg,
            r#"<text x="18" y="{0}" text-anchor="middle" transform="rotate(-90 18 {0})">{1}</text>"#,
            (T + H - B) / 2.0,
            esc(ylabel)
        );
        Figure { svg, x, y }
    }

    fn frame(&mut self) {
        let (x0, x1, y0, y1) = (L, W - R, H - B, T);
        for t in self.x.ticks() {
            let px = self.x.map(t);
            let _ = writeln!(self.svg, r##"<line x1="{px:.1}" y1="{y1}" x2="{px:.1}" y2="{y0}" stroke="#e5e5e5"/>"##);
            let _ = writeln!(self.svg, r#"<text x="{px:.1}" y="{}" text-anchor="middle">{}</text>"#, y0 + 16.0, fmt_tick(t));
        }
        for t in self.y.ticks() {
            let py = self.y.map(t);
            let _ = writeln!(self.svg, r##"<line x1="{x0}" y1="{py:.1}" x2="{x1}" y2="{py:.1}" stroke="#e5e5e5"/>"##);
            let _ = writeln!(self.svg, r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#, x0 - 6.0, py + 4.0, fmt_tick(t));
        }
        let _ = writeln!(self.svg, r#"<rect x="{x0}" y="{y1}" width="{}" height="{}" fill="none" stroke="black"/>"#, x1 - x0, y0 - y1);
    }

    fn band_y(&mut self, lo: f64, hi: f64, fill: &str, label: &str) {
        let (a, b) = (self.y.map(hi).max(T), self.y.map(lo).min(H - B));
        if b > a {
            let _ = writeln!(self.svg, r#"<rect x="{L}" y="{a:.1}" width="{}" height="{:.1}" fill="{fill}" opacity="0.5"/>"#, W - R - L, b - a);
            let _ = writeln!(self.svg, r##"<text x="{}" y="{:.1}" fill="#666">{}</text>"##, L + 6.0, a + 14.0, esc(label));
        }
    }

    fn line(&mut self, pts: &[(f64, f64)], color: &str, dashed: bool) {
        if pts.len() < 2 {
            return;
        }
        let mut d = String::new();
        for (i, (x, y)) in pts.iter().enumerate() {
            let _ = write!(d, "{}{:.2},{:.2}", if i == 0 { "M" } else { " L" }, self.x.map(*x), self.y.map(*y));
        }
        let dash = if dashed { r#" stroke-dasharray="5,4""# } else { "" };
        let _ = writeln!(self.svg, r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.8"{dash}/>"#);
    }

    fn legend(&mut self, entries: &[(String, String, bool)]) {
        for (i, (label, color, dashed)) in entries.iter().enumerate() {
            let y = T + 10.0 + 18.0 * i as f64;
            let x = W - R + 12.0;
            let dash = if *dashed { r#" stroke-dasharray="5,4""# } else { "" };
            let _ = writeln!(self.svg, r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" stroke="{color}" stroke-width="2"{dash}/>"#, x + 22.0);
            let _ = writeln!(self.svg, r#"<text x="{}" y="{}">{}</text>"#, x + 28.0, y + 4.0, esc(label));
        }
    }

    fn finish(mut self) -> String {
        self.svg.push_str("</svg>\n");
        self.svg
    }
}

fn by_vehicle(rows: &[VehicleRow]) -> BTreeMap<&str, Vec<&VehicleRow>> {
    let mut m: BTreeMap<&str, Vec<&VehicleRow>> = BTreeMap::new();
    for r in rows {
        m.entry(r.id.as_str()).or_default().push(r);
    }
    m
}

fn range(it: impl Iterator<Item = f64>) -> (f64, f64) {
    it.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
}

/// Space-time figure: distance along the path relative to the box entry, against time.
pub fn space_time_svg(summary: &Summary, rows: &[VehicleRow]) -> String {
    let box_in: BTreeMap<&str, (f64, f64)> = summary.vehicles.iter().map(|v| (v.id.as_str(), (v.box_in_m, v.box_out_m))).collect();
    let rel = |r: &VehicleRow| r.along_m - box_in.get(r.id.as_str()).map_or(0.0, |b| b.0);
    let (t0, t1) = range(rows.iter().map(|r| r.t));
    let (s0, s1) = range(rows.iter().map(rel));
    let (t0, t1) = if t0.is_finite() { (t0, t1) } else { (0.0, 1.0) };
    let (s0, s1) = if s0.is_finite() { (s0, s1) } else { (0.0, 1.0) };
    let mut f = Figure::new(
        &format!("{}: space-time", summary.scenario),
        "time [s]",
        "distance past junction-box entry [m]",
        (t0, t1),
        (s0, s1),
    );
    let box_len = summary.vehicles.iter().map(|v| v.box_out_m - v.box_in_m).fold(0.0, f64::max);
    f.band_y(0.0, box_len, "#f4c7c3", "conflict zone (junction box)");
    f.frame();
    let mut legend = Vec::new();
    for (id, rs) in by_vehicle(rows) {
        let c = vehicle_color(summary, id);
        let pts: Vec<(f64, f64)> = rs.iter().map(|r| (r.t, rel(r))).collect();
        f.line(&pts, c, false);
        legend.push((vehicle_label(summary, id), c.to_string(), false));
    }
    f.legend(&legend);
    f.finish()
}

/// Speed figure: measured speed (solid) and commanded speed (dashed) against time.
pub fn speed_svg(summary: &Summary, rows: &[VehicleRow]) -> String {
    let (t0, t1) = range(rows.iter().map(|r| r.t));
    let (_, v1) = range(rows.iter().map(|r| r.speed.max(r.cmd_speed.unwrap_or(0.0))));
    let (t0, t1) = if t0.is_finite() { (t0, t1) } else { (0.0, 1.0) };
    let v1 = if v1.is_finite() && v1 > 0.0 { v1 * 1.05 } else { 1.0 };
    let mut f = Figure::new(&format!("{}: speed profiles", summary.scenario), "time [s]", "speed [m/s]", (t0, t1), (0.0, v1));
    f.frame();
    let mut legend = Vec::new();
    for (id, rs) in by_vehicle(rows) {
        let c = vehicle_color(summary, id);
        f.line(&rs.iter().map(|r| (r.t, r.speed)).collect::<Vec<_>>(), c, false);
        // Commanded speed: contiguous runs where the vehicle is controlled.
        let mut run: Vec<(f64, f64)> = Vec::new();
        for r in &rs {
            match r.cmd_speed {
                Some(v) => run.push((r.t, v)),
                None => {
                    f.line(&run, c, true);
                    run.clear();
                }
            }
        }
        f.line(&run, c, true);
        legend.push((vehicle_label(summary, id), c.to_string(), false));
    }
    legend.push(("executed (SUMO)".to_string(), "#444".to_string(), false));
    legend.push(("commanded (IM)".to_string(), "#444".to_string(), true));
    f.legend(&legend);
    f.finish()
}

/// The cycle shown in the probabilities figure: the one with at least two planned vehicles where
/// the CE objective dropped most from `p0` (ties: the earliest).
pub fn pick_cycle(plans: &[PlanRow]) -> Option<u64> {
    let mut per: BTreeMap<u64, (usize, f64)> = BTreeMap::new();
    for p in plans {
        let e = per.entry(p.cycle).or_insert((0, p.ce_objective_p0 - p.ce_objective));
        if !split_f64(&p.p0).is_empty() {
            e.0 += 1;
        }
    }
    let mut best: Option<(u64, f64)> = None;
    for (c, (n, gain)) in per {
        if n >= 2 && best.is_none_or(|(_, g)| gain > g + 1e-12) {
            best = Some((c, gain));
        }
    }
    best.map(|b| b.0)
}

/// Bar chart of `p0` (coloured) and recommended `p` (grey) per trajectory, one panel per vehicle,
/// for one planning cycle (the one [`pick_cycle`] chooses; the subtitle says why).
pub fn probabilities_svg(summary: &Summary, plans: &[PlanRow], cycle: u64) -> String {
    let rows: Vec<&PlanRow> = plans.iter().filter(|p| p.cycle == cycle && !split_f64(&p.p0).is_empty()).collect();
    let n = rows.len().max(1);
    let pw = 340.0;
    let ph = 260.0;
    let (top, left) = (70.0, 30.0);
    let width = pw * n as f64 + 2.0 * left;
    let height = top + ph + 126.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{width}" height="{height}" fill="white"/>"#);
    let (t, obj0, obj) = rows.first().map_or((0.0, 0.0, 0.0), |r| (r.t, r.ce_objective_p0, r.ce_objective));
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}: preference p0 vs recommended p (cycle {cycle}, t = {t:.2} s)</text>"#,
        width / 2.0,
        esc(&summary.scenario)
    );
    let _ = writeln!(
        s,
        r##"<text x="{}" y="42" text-anchor="middle" fill="#444">shown: the cycle where CE lowered the risk objective most ({} at p0 → {} at p)</text>"##,
        width / 2.0,
        fmt_obj(obj0),
        fmt_obj(obj)
    );
    let pmax = rows.iter().flat_map(|r| split_f64(&r.p0).into_iter().chain(split_f64(&r.p))).fold(0.0, f64::max).max(0.05);
    // Headroom above the tallest bar, so a bar at 1.0 stays inside the frame under a 1.0 tick.
    let ymax = if pmax > 0.9 { 1.1 } else { pmax * 1.1 };
    for (k, r) in rows.iter().enumerate() {
        let p0 = split_f64(&r.p0);
        let p = split_f64(&r.p);
        let x0 = left + pw * k as f64 + 40.0;
        let x1 = x0 + pw - 60.0;
        let y0 = top + ph;
        let y1 = top + 10.0;
        let ya = Axis::new(0.0, ymax, y0, y1);
        for tk in ya.ticks() {
            let py = ya.map(tk);
            let _ = writeln!(s, r##"<line x1="{x0}" y1="{py:.1}" x2="{x1}" y2="{py:.1}" stroke="#e5e5e5"/>"##);
            let _ = writeln!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#, x0 - 4.0, py + 4.0, fmt_tick(tk));
        }
        let _ = writeln!(
            s,
            r#"<text x="{0}" y="{1}" text-anchor="middle" transform="rotate(-90 {0} {1})">probability</text>"#,
            x0 - 36.0,
            (y0 + y1) / 2.0
        );
        let m = p0.len().max(1);
        let slot = (x1 - x0) / m as f64;
        let c = vehicle_color(summary, &r.id);
        for j in 0..m {
            let bx = x0 + slot * j as f64;
            let bw = slot * 0.4;
            if let Some(v) = p0.get(j) {
                let top = ya.map(*v);
                let _ = writeln!(s, r#"<rect x="{:.1}" y="{top:.1}" width="{bw:.1}" height="{:.1}" fill="{c}"/>"#, bx + slot * 0.08, y0 - top);
            }
            if let Some(v) = p.get(j) {
                let top = ya.map(*v);
                let _ = writeln!(s, r##"<rect x="{:.1}" y="{top:.1}" width="{bw:.1}" height="{:.1}" fill="#999"/>"##, bx + slot * 0.5, y0 - top);
            }
            if m <= 20 || j % 5 == 0 {
                let _ = writeln!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle" font-size="10">{}</text>"#, bx + slot * 0.5, y0 + 13.0, j + 1);
            }
            if r.chosen == Some(j) {
                let _ = writeln!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle" font-size="11">▼</text>"#, bx + slot * 0.5, y1 + 12.0);
            }
        }
        let _ = writeln!(s, r#"<rect x="{x0}" y="{y1}" width="{}" height="{}" fill="none" stroke="black"/>"#, x1 - x0, y0 - y1);
        let _ = writeln!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, (x0 + x1) / 2.0, y0 + 30.0, esc(&vehicle_label(summary, &r.id)));
        let sampled = if r.chosen.is_some() { "trajectory (▼ sampled)".to_string() } else { format!("trajectory (none sampled: {})", if r.sample_kind.is_empty() { "hold" } else { &r.sample_kind }) };
        let _ = writeln!(s, r##"<text x="{}" y="{}" text-anchor="middle" fill="#444">{}</text>"##, (x0 + x1) / 2.0, y0 + 46.0, esc(&sampled));
    }
    let ly = top + ph + 68.0;
    let lx = width / 2.0 - 150.0;
    let first = rows.first().map_or(COLORS[0], |r| vehicle_color(summary, &r.id));
    let _ = writeln!(s, r#"<rect x="{lx}" y="{}" width="10" height="10" fill="{first}"/><text x="{}" y="{ly}">p0: preference (the vehicle's colour)</text>"#, ly - 9.0, lx + 14.0);
    let _ = writeln!(s, r##"<rect x="{}" y="{}" width="10" height="10" fill="#999"/><text x="{}" y="{ly}">p: CE recommendation</text>"##, lx + 250.0, ly - 9.0, lx + 264.0);
    for (i, line) in ["trajectory k = the k-th of the vehicle's library (paper Alg. 1 order):", "1 advances one cell per step (the fastest); later ones stay longer; the last is the slowest"].iter().enumerate() {
        let _ = writeln!(s, r##"<text x="{}" y="{}" text-anchor="middle" fill="#444">{}</text>"##, width / 2.0, ly + 22.0 + 16.0 * i as f64, esc(line));
    }
    s.push_str("</svg>\n");
    s
}

fn fmt_obj(x: f64) -> String { format!("{x:.4}") }

/// Redraw every figure of a result folder; returns the files written.
pub fn plot_dir(dir: &Path) -> Result<Vec<PathBuf>, OutputError> {
    let summary = Summary::read(dir)?;
    let rows: Vec<VehicleRow> = read_csv(&dir.join("vehicles.csv"))?;
    let plans: Vec<PlanRow> = read_csv(&dir.join("plans.csv"))?;
    let mut out = Vec::new();
    let mut write = |name: &str, text: String| -> Result<(), OutputError> {
        let f = dir.join(name);
        std::fs::write(&f, text).map_err(|source| OutputError::Io { file: f.clone(), source })?;
        out.push(f);
        Ok(())
    };
    write("space_time.svg", space_time_svg(&summary, &rows))?;
    write("speed.svg", speed_svg(&summary, &rows))?;
    if let Some(c) = pick_cycle(&plans) {
        write("probabilities.svg", probabilities_svg(&summary, &plans, c))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover() {
        let a = Axis::new(0.0, 11.3, 0.0, 100.0);
        let t = a.ticks();
        assert_eq!(t[0], 0.0);
        assert!(t.windows(2).all(|w| (w[1] - w[0] - 2.0).abs() < 1e-9), "{t:?}");
        assert_eq!(fmt_tick(2.50), "2.5");
        assert_eq!(fmt_tick(-0.0), "0");
    }

    fn plan(cycle: u64, id: &str, obj0: f64, obj: f64) -> PlanRow {
        PlanRow {
            seed: 1,
            cycle,
            t: cycle as f64 * 0.2,
            id: id.into(),
            status: "planned".into(),
            along_m: 0.0,
            l: Some(0),
            library_size: 2,
            chosen: Some(1),
            sample_kind: "sampled".into(),
            p0_chosen: Some(0.4),
            p_chosen: Some(0.9),
            ce_objective_p0: obj0,
            ce_objective: obj,
            ce_status: "optimal".into(),
            refine_status: "optimal".into(),
            path_indices: "0;1".into(),
            cells: "0:0;1:0".into(),
            p0: "0.6;0.4".into(),
            p: "0.1;0.9".into(),
        }
    }

    #[test]
    fn probabilities_pick_the_biggest_improvement() {
        let plans = vec![plan(0, "a", 0.5, 0.4), plan(0, "b", 0.5, 0.4), plan(1, "a", 0.5, 0.1), plan(1, "b", 0.5, 0.1), plan(2, "a", 0.9, 0.0)];
        assert_eq!(pick_cycle(&plans), Some(1));
        let summary = Summary {
            scenario: "x".into(),
            scenario_file: String::new(),
            method: "ce".into(),
            seed: 1,
            versions: Default::default(),
            status: crate::report::output::RunStatus::Ok,
            guard: true,
            ..Summary::default()
        };
        let svg = probabilities_svg(&summary, &plans, 1);
        // Two panels × two p bars, and one legend entry for the figure.
        assert_eq!(svg.matches("fill=\"#999\"").count(), 2 * 2 + 1);
        assert_eq!(svg.matches(">probability</text>").count(), 2, "a y label per panel");
        assert!(svg.contains("the k-th of the vehicle's library"));
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    }
}
