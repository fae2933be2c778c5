//! SVG figures of a comparison, written by hand: the safety/efficiency weights per method (the
//! paper's Fig. 8) and the metrics per method (`t_total`, `d_min`, `f`, brakes with ± std error
//! bars), one panel row per scenario.

use super::{MeanStd, MethodSummary};
use std::fmt::Write as _;

const SAFETY: &str = "#1f77b4";
const EFFICIENCY: &str = "#ff7f0e";
const BAR: &str = "#4c72b0";

fn esc(s: &str) -> String { s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;") }

fn nice_max(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(v.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|x| *x >= v).unwrap_or(10.0 * mag)
}

/// One bar panel at `(x0, y0)` of size `w × h`: one bar (or group of bars) per label.
#[allow(clippy::too_many_arguments)]
fn panel(svg: &mut String, x0: f64, y0: f64, w: f64, h: f64, title: &str, labels: &[String], groups: &[(&str, Vec<Option<MeanStd>>)], ymax: Option<f64>) {
    // Bottom: room for the rotated method names (`sumo-tls-actuated`), clear of the next row.
    let (l, r, t, b) = (46.0, 8.0, 22.0, 72.0);
    let (px0, px1, py0, py1) = (x0 + l, x0 + w - r, y0 + t, y0 + h - b);
    let top = groups.iter().flat_map(|(_, v)| v.iter().flatten().map(|m| m.mean + m.std)).fold(0.0, f64::max);
    let ymax = ymax.unwrap_or_else(|| nice_max(top * 1.05));
    let ymap = |v: f64| py1 - (v / ymax).clamp(0.0, 1.0) * (py1 - py0);
    let _ = writeln!(svg, r#"<text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle">{}</text>"#, (px0 + px1) / 2.0, y0 + 15.0, esc(title));
    for k in 0..=4 {
        let v = ymax * k as f64 / 4.0;
        let y = ymap(v);
        let _ = writeln!(svg, r##"<line x1="{px0:.1}" y1="{y:.1}" x2="{px1:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{}</text>"##, px0 - 4.0, y + 3.5, fmt(v));
    }
    let _ = writeln!(svg, r#"<line x1="{px0:.1}" y1="{py1:.1}" x2="{px1:.1}" y2="{py1:.1}" stroke="black"/><line x1="{px0:.1}" y1="{py0:.1}" x2="{px0:.1}" y2="{py1:.1}" stroke="black"/>"#);
    let n = labels.len().max(1);
    let slot = (px1 - px0) / n as f64;
    let g = groups.len().max(1);
    let bw = slot * 0.7 / g as f64;
    for (i, lab) in labels.iter().enumerate() {
        let cx = px0 + slot * (i as f64 + 0.5);
        let _ = writeln!(svg, r#"<text x="{cx:.1}" y="{:.1}" font-size="10" text-anchor="end" transform="rotate(-30 {cx:.1} {:.1})">{}</text>"#, py1 + 14.0, py1 + 14.0, esc(lab));
        for (gi, (name, vals)) in groups.iter().enumerate() {
            let color = match *name {
                "w_s" => SAFETY,
                "w_e" => EFFICIENCY,
                _ => BAR,
            };
            let x = cx - slot * 0.35 + bw * gi as f64;
            match vals.get(i).copied().flatten() {
                Some(m) => {
                    let y = ymap(m.mean);
                    let _ = writeln!(svg, r#"<rect x="{x:.1}" y="{y:.1}" width="{bw:.1}" height="{:.1}" fill="{color}"><title>{} {}: {}</title></rect>"#, (py1 - y).max(0.0), esc(lab), esc(name), fmt(m.mean));
                    if m.std > 0.0 {
                        let (ya, yb) = (ymap(m.mean - m.std), ymap(m.mean + m.std));
                        let xm = x + bw / 2.0;
                        let _ = writeln!(svg, r#"<line x1="{xm:.1}" y1="{ya:.1}" x2="{xm:.1}" y2="{yb:.1}" stroke="black"/>"#);
                    }
                }
                None => {
                    let _ = writeln!(svg, r##"<text x="{:.1}" y="{:.1}" font-size="9" text-anchor="middle" fill="#888">n/a</text>"##, x + bw / 2.0, py1 - 4.0);
                }
            }
        }
    }
}

fn fmt(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn header(w: f64, h: f64) -> String {
    format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n")
}

/// The weights bar chart (paper Fig. 8): per scenario, `w_s` and `w_e` per method.
pub fn weights_svg(summaries: &[(String, Vec<MethodSummary>)]) -> String {
    let (pw, ph) = (460.0, 280.0);
    let h = ph * summaries.len().max(1) as f64 + 30.0;
    let mut s = header(pw, h);
    let _ = writeln!(s, r#"<rect x="{}" y="8" width="10" height="10" fill="{SAFETY}"/><text x="{}" y="17" font-size="11">w_s (safety)</text><rect x="{}" y="8" width="10" height="10" fill="{EFFICIENCY}"/><text x="{}" y="17" font-size="11">w_e (efficiency)</text>"#, pw - 230.0, pw - 216.0, pw - 120.0, pw - 106.0);
    for (k, (scen, ms)) in summaries.iter().enumerate() {
        let labels: Vec<String> = ms.iter().map(|m| m.method.clone()).collect();
        let one = |f: fn(&super::Weights) -> f64| ms.iter().map(|m| m.weights.map(|w| MeanStd { mean: f(&w), std: 0.0, n: 1 })).collect::<Vec<_>>();
        let groups = [("w_s", one(|w| w.safety)), ("w_e", one(|w| w.efficiency))];
        panel(&mut s, 0.0, 30.0 + ph * k as f64, pw, ph, &format!("{scen}: weights"), &labels, &groups, Some(1.0));
    }
    s.push_str("</svg>\n");
    s
}

/// The metrics per method: `t_total`, `d_min`, `f` and brakes (mean ± std), one row per scenario.
pub fn metrics_svg(summaries: &[(String, Vec<MethodSummary>)]) -> String {
    let (pw, ph) = (300.0, 270.0);
    let h = ph * summaries.len().max(1) as f64;
    let mut s = header(pw * 4.0, h);
    for (k, (scen, ms)) in summaries.iter().enumerate() {
        let labels: Vec<String> = ms.iter().map(|m| m.method.clone()).collect();
        let y = ph * k as f64;
        let col = |f: fn(&MethodSummary) -> Option<MeanStd>| vec![("", ms.iter().map(f).collect::<Vec<_>>())];
        panel(&mut s, 0.0, y, pw, ph, &format!("{scen}: t_total (s)"), &labels, &col(|m| m.t_total_s), None);
        panel(&mut s, pw, y, pw, ph, &format!("{scen}: d_min (m)"), &labels, &col(|m| m.d_min_m), None);
        panel(&mut s, 2.0 * pw, y, pw, ph, &format!("{scen}: planner capacity (Hz)"), &labels, &col(|m| m.f_hz), None);
        panel(&mut s, 3.0 * pw, y, pw, ph, &format!("{scen}: brakes"), &labels, &col(|m| m.brakes), None);
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::super::{summarize, CompareRow};
    use super::*;

    #[test]
    fn figures_have_one_bar_per_method_and_value() {
        let row = |m: &str, t: f64, d: f64| CompareRow {
            scenario: "two".into(),
            method: m.into(),
            seed: 1,
            status: "ok".into(),
            t_total_s: Some(t),
            d_min_m: Some(d),
            brakes_total: 0,
            collisions: 0,
            planning_hz: 5.0,
            mean_delay_s: None,
            overlaps: 0,
            guard: true,
            guard_interventions: 0,
            deadlock_breaks: 0,
            max_jerk_mps3: 0.0,
            occupancy_violations: 0,
        };
        let s = summarize(&[row("ce", 11.0, 0.4), row("ne", 7.6, 0.36), row("mpc", 15.7, 1.9)], &[]);
        let w = weights_svg(&s);
        assert_eq!(w.matches("<rect x=").count() - 2, 6, "{w}");
        assert!(w.contains("ne w_s"));
        let m = metrics_svg(&s);
        assert_eq!(m.matches("<title>").count(), 12);
        assert!(m.starts_with("<svg") && m.trim_end().ends_with("</svg>"));
    }
}
