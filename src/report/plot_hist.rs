//! The Monte Carlo braking histogram (paper Fig. 7) as a hand-written SVG: total braking count
//! across the vehicles (x) against the number of runs (y), with the 0 / 1–2 / ≥ 3 shares of the
//! batch next to the paper's in the legend.

use std::fmt::Write as _;

fn esc(s: &str) -> String { s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;") }

/// A "nice" tick step for an axis from 0 to `hi`.
fn tick_step(hi: f64) -> f64 {
    let raw = (hi / 6.0).max(1.0);
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag)
}

/// The histogram figure. `counts[k]` = runs with `k` brakes in total; `paper` = the paper's
/// shares of 0, 1–2 and ≥ 3 brakes (fractions), shown in the legend.
pub fn histogram_svg(title: &str, counts: &[u64], paper: &[f64; 3]) -> String {
    let (w, h, l, r, t, b) = (780.0, 440.0, 70.0, 230.0, 40.0, 55.0);
    let n: u64 = counts.iter().sum();
    let kmax = counts.len().max(4);
    let ymax = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let step = tick_step(ymax);
    // Headroom above the tallest bar for its label.
    let ytop = (1.08 * ymax / step).ceil() * step;
    let slot = (w - r - l) / kmax as f64;
    let px = |k: f64| l + k * slot;
    let py = |c: f64| (h - b) - c / ytop * (h - b - t);
    let mut s = String::new();
    let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#);
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(s, r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#, (l + w - r) / 2.0, esc(title));
    let _ = writeln!(s, r#"<text x="{}" y="{}" text-anchor="middle">total braking occurrences (both vehicles)</text>"#, (l + w - r) / 2.0, h - 15.0);
    let _ = writeln!(s, r#"<text x="18" y="{0}" text-anchor="middle" transform="rotate(-90 18 {0})">frequency (runs)</text>"#, (t + h - b) / 2.0);
    let mut y = 0.0;
    while y <= ytop + 1e-9 {
        let p = py(y);
        let _ = writeln!(s, r##"<line x1="{l}" y1="{p:.1}" x2="{}" y2="{p:.1}" stroke="#e5e5e5"/>"##, w - r);
        let _ = writeln!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">{y}</text>"#, l - 6.0, p + 4.0);
        y += step;
    }
    let colors = ["#2ca02c", "#1f77b4", "#d62728"];
    for k in 0..kmax {
        let c = counts.get(k).copied().unwrap_or(0) as f64;
        let color = colors[match k { 0 => 0, 1 | 2 => 1, _ => 2 }];
        let x0 = px(k as f64) + 0.15 * slot;
        let bw = 0.7 * slot;
        if c > 0.0 {
            let _ = writeln!(s, r#"<rect x="{x0:.1}" y="{:.1}" width="{bw:.1}" height="{:.1}" fill="{color}"/>"#, py(c), (h - b) - py(c));
            let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{c}</text>"#, x0 + bw / 2.0, py(c) - 4.0);
        }
        let _ = writeln!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle">{k}</text>"#, px(k as f64 + 0.5), h - b + 16.0);
    }
    let _ = writeln!(s, r#"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="black"/>"#, w - r - l, h - b - t);
    let share = |ks: std::ops::Range<usize>| -> f64 {
        if n == 0 { 0.0 } else { counts.iter().enumerate().filter(|(k, _)| ks.contains(k)).map(|(_, c)| *c).sum::<u64>() as f64 / n as f64 }
    };
    let rows = [("0", share(0..1), paper[0], colors[0]), ("1-2", share(1..3), paper[1], colors[1]), (">= 3", share(3..usize::MAX), paper[2], colors[2])];
    let x = w - r + 14.0;
    let _ = writeln!(s, r#"<text x="{x}" y="{}" font-weight="bold">brakes   batch   paper</text>"#, t + 12.0);
    for (i, (label, a, p, color)) in rows.iter().enumerate() {
        let yy = t + 34.0 + 20.0 * i as f64;
        let _ = writeln!(s, r#"<rect x="{x}" y="{}" width="10" height="10" fill="{color}"/>"#, yy - 9.0);
        let _ = writeln!(s, r#"<text x="{}" y="{yy}">{}</text>"#, x + 14.0, esc(label));
        let _ = writeln!(s, r#"<text x="{}" y="{yy}">{:.1} %</text>"#, x + 62.0, 100.0 * a);
        let _ = writeln!(s, r#"<text x="{}" y="{yy}">{:.1} %</text>"#, x + 120.0, 100.0 * p);
    }
    let _ = writeln!(s, r#"<text x="{x}" y="{}">{n} runs</text>"#, t + 110.0);
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_bar_per_nonzero_count() {
        let svg = histogram_svg("t & x", &[3, 0, 5, 1], &[0.3, 0.6, 0.1]);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        // 3 bars + 3 legend swatches with a fill colour, and the escaped title.
        assert_eq!(svg.matches(r#"height="10" fill"#).count(), 3);
        assert_eq!(svg.matches("<rect x=").count(), 3 + 3 + 1);
        assert!(svg.contains("t &amp; x"));
        assert!(svg.contains("33.3 %") && svg.contains("55.6 %") && svg.contains("11.1 %"));
    }
}
