//! Hand-written SVG plots (deterministic bytes): scatter points and polylines on linear axes
//! with ticks, labels and a legend.

use std::fmt::Write;

/// How a series is drawn.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Style {
    /// Circles.
    Points,
    /// A polyline in the given order.
    Line,
}

/// One series of a plot.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// `(x, y)` points.
    pub points: Vec<(f64, f64)>,
    /// Points or line.
    pub style: Style,
    /// CSS colour.
    pub color: &'static str,
}

/// Colours for successive series.
pub const PALETTE: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];

fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).abs().max(1e-300);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| span / s <= 6.0).unwrap_or(10.0 * mag);
    // Ticks by index, not by repeated addition: a step below the spacing of floating-point
    // numbers at `lo` (constant data far from zero) never advances a running sum.
    let first = (lo / step).ceil();
    let count = ((hi + 1e-9 * step) / step).floor() - first + 1.0;
    if !(count.is_finite() && count >= 1.0) {
        return vec![];
    }
    (0..count.min(12.0) as usize)
        .map(|k| {
            let t = (first + k as f64) * step;
            if t.abs() < 1e-12 * step { 0.0 } else { t }
        })
        .collect()
}

/// `[lo, hi]` widened when it is empty or narrower than floating-point resolution at its
/// magnitude (constant data), so that the axis has a span to divide: `[lo, lo + 1]` as for any
/// constant, or ± a thousandth of the value where 1 is below that resolution.
fn axis_range(lo: f64, hi: f64) -> (f64, f64) {
    let scale = lo.abs().max(hi.abs());
    if hi - lo > 1e-12 * scale {
        return (lo, hi);
    }
    if lo + 1.0 - lo == 1.0 && hi <= lo {
        return (lo, lo + 1.0);
    }
    let half = 0.5f64.max(1e-3 * scale);
    (0.5 * (lo + hi) - half, 0.5 * (lo + hi) + half)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// An SVG document of the series, 640×420 px.
pub fn svg(title: &str, x_label: &str, y_label: &str, series: &[Series], zero_line: bool) -> String {
    let (w, h) = (640.0, 420.0);
    let (l, r, t, b) = (70.0, 20.0, 40.0, 55.0);
    let all: Vec<(f64, f64)> =
        series.iter().flat_map(|s| s.points.iter().copied()).filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in &all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if zero_line {
        y0 = y0.min(0.0);
        y1 = y1.max(0.0);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    (x0, x1) = axis_range(x0, x1);
    (y0, y1) = axis_range(y0, y1);
    let pad = 0.05 * (y1 - y0);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let px = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let py = |y: f64| h - b - (y - y0) / (y1 - y0) * (h - t - b);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(s, r#"<text x="{}" y="22" text-anchor="middle" font-size="14">{}</text>"#, w / 2.0, esc(title));
    let _ = writeln!(
        s,
        r#"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="black"/>"#,
        w - l - r,
        h - t - b
    );
    for tx in nice_ticks(x0, x1) {
        let x = px(tx);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.2}" y1="{}" x2="{x:.2}" y2="{}" stroke="#ddd"/><text x="{x:.2}" y="{}" text-anchor="middle">{}</text>"##,
            t,
            h - b,
            h - b + 16.0,
            fmt_tick(tx)
        );
    }
    for ty in nice_ticks(y0, y1) {
        let y = py(ty);
        let _ = writeln!(
            s,
            r##"<line x1="{l}" y1="{y:.2}" x2="{}" y2="{y:.2}" stroke="#ddd"/><text x="{}" y="{:.2}" text-anchor="end">{}</text>"##,
            w - r,
            l - 5.0,
            y + 4.0,
            fmt_tick(ty)
        );
    }
    if zero_line {
        let y = py(0.0);
        let _ = writeln!(
            s,
            r#"<line x1="{l}" y1="{y:.2}" x2="{}" y2="{y:.2}" stroke="black" stroke-dasharray="4 3"/>"#,
            w - r
        );
    }
    let _ =
        writeln!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, (l + w - r) / 2.0, h - 15.0, esc(x_label));
    let _ = writeln!(
        s,
        r#"<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>"#,
        (t + h - b) / 2.0,
        (t + h - b) / 2.0,
        esc(y_label)
    );
    for se in series {
        match se.style {
            Style::Points => {
                for &(x, y) in se.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()) {
                    let _ = writeln!(
                        s,
                        r#"<circle cx="{:.2}" cy="{:.2}" r="2.5" fill="none" stroke="{}"/>"#,
                        px(x),
                        py(y),
                        se.color
                    );
                }
            }
            Style::Line => {
                let pts: Vec<String> = se
                    .points
                    .iter()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .map(|&(x, y)| format!("{:.2},{:.2}", px(x), py(y)))
                    .collect();
                let _ = writeln!(
                    s,
                    r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.5"/>"#,
                    pts.join(" "),
                    se.color
                );
            }
        }
    }
    for (k, se) in series.iter().enumerate() {
        let y = t + 14.0 + 16.0 * k as f64;
        let x = l + 10.0;
        match se.style {
            Style::Points => {
                let _ = writeln!(
                    s,
                    r#"<circle cx="{}" cy="{}" r="3" fill="none" stroke="{}"/>"#,
                    x + 8.0,
                    y - 4.0,
                    se.color
                );
            }
            Style::Line => {
                let _ = writeln!(
                    s,
                    r#"<line x1="{x}" y1="{}" x2="{}" y2="{}" stroke="{}" stroke-width="2"/>"#,
                    y - 4.0,
                    x + 16.0,
                    y - 4.0,
                    se.color
                );
            }
        }
        let _ = writeln!(s, r#"<text x="{}" y="{y}">{}</text>"#, x + 22.0, esc(&se.name));
    }
    s.push_str("</svg>\n");
    s
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_are_deterministic_and_well_formed() {
        let s = vec![Series {
            name: "a<b".into(),
            points: vec![(0.0, 1.0), (2.0, 3.0)],
            style: Style::Line,
            color: PALETTE[0],
        }];
        let a = svg("t", "x", "y", &s, true);
        assert_eq!(a, svg("t", "x", "y", &s, true));
        assert!(a.starts_with("<svg") && a.ends_with("</svg>\n") && a.contains("a&lt;b"));
        let ticks = nice_ticks(0.0, 1.0);
        // Constant data far from zero: a span below the float spacing there still gives a
        // handful of ticks (it used to loop, allocating without bound).
        assert!(nice_ticks(1e5, 1e5 + 1e-11).len() <= 12);
        let (a, b) = axis_range(2.5e5, 2.5e5);
        assert!(b > a && nice_ticks(a, b).len() >= 2, "{a} {b}");
        let (a, b) = axis_range(1e17, 1e17);
        assert!(b > a && !nice_ticks(a, b).is_empty(), "{a} {b}");
        assert_eq!((ticks.len(), ticks[0], ticks[5]), (6, 0.0, 1.0));
    }
}
