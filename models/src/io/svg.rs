//! Hand-written SVG line plots: axes with round ticks, labelled series (solid or dashed,
//! open or closed polylines) and a legend; optionally equal aspect (for cross-sections).

use super::error::IoError;
use std::fmt::Write as _;
use std::path::Path;

/// One polyline of a plot.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points `(x, y)` in data units.
    pub points: Vec<[f64; 2]>,
    /// An SVG colour (`"gray"`, `"#d62728"`).
    pub color: String,
    /// Stroke width (px).
    pub width: f64,
    /// Dashed stroke.
    pub dashed: bool,
    /// Join the last point to the first.
    pub closed: bool,
}

/// A line plot.
#[derive(Clone, Debug, PartialEq)]
pub struct LinePlot {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis (with units).
    pub x_label: String,
    /// Label of the y axis (with units).
    pub y_label: String,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// One data unit is the same length on both axes.
    pub equal_aspect: bool,
}

/// Round tick positions covering `[lo, hi]`.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(f64::MIN_POSITIVE);
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|&s| s >= raw).unwrap_or(10.0 * mag);
    // By index, not by repeated addition (which stalls when the step is below the spacing of
    // floating-point numbers at `lo`), and never more than a screenful.
    let first = (lo / step).ceil();
    let count = ((hi + 1e-9 * span) / step).floor() - first + 1.0;
    if !(count.is_finite() && count >= 1.0) {
        return vec![];
    }
    (0..count.min(16.0) as usize)
        .map(|k| {
            let t = (first + k as f64) * step;
            if t.abs() < 1e-12 * span { 0.0 } else { t }
        })
        .collect()
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

impl LinePlot {
    /// The plot as SVG text (800 × 600 px).
    pub fn to_svg(&self) -> String {
        let (w, h) = (800.0, 600.0);
        let (ml, mr, mt, mb) = (80.0, 180.0, 50.0, 60.0);
        let pts = self.series.iter().flat_map(|s| s.points.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for p in pts.filter(|p| p[0].is_finite() && p[1].is_finite()) {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = |a: f64, b: f64| {
            let d = if b > a { 0.05 * (b - a) } else { 0.5 };
            (a - d, b + d)
        };
        (x0, x1) = pad(x0, x1);
        (y0, y1) = pad(y0, y1);
        let (pw, ph) = (w - ml - mr, h - mt - mb);
        let (mut sx, mut sy) = (pw / (x1 - x0), ph / (y1 - y0));
        if self.equal_aspect {
            let s = sx.min(sy);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            (sx, sy) = (s, s);
            x0 = cx - 0.5 * pw / s;
            x1 = cx + 0.5 * pw / s;
            y0 = cy - 0.5 * ph / s;
            y1 = cy + 0.5 * ph / s;
        }
        let px = |x: f64| ml + (x - x0) * sx;
        let py = |y: f64| mt + ph - (y - y0) * sy;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">"
        );
        let _ = writeln!(s, "<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>");
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"28\" font-size=\"18\" text-anchor=\"middle\">{}</text>",
            ml + pw / 2.0,
            esc(&self.title)
        );
        let _ =
            writeln!(s, "<rect x=\"{ml}\" y=\"{mt}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>");
        for t in ticks(x0, x1) {
            let x = px(t);
            let _ = writeln!(s, "<line x1=\"{x:.2}\" y1=\"{}\" x2=\"{x:.2}\" y2=\"{}\" stroke=\"#ddd\"/>", mt, mt + ph);
            let _ = writeln!(
                s,
                "<text x=\"{x:.2}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\">{}</text>",
                mt + ph + 18.0,
                fmt_tick(t)
            );
        }
        for t in ticks(y0, y1) {
            let y = py(t);
            let _ = writeln!(s, "<line x1=\"{ml}\" y1=\"{y:.2}\" x2=\"{}\" y2=\"{y:.2}\" stroke=\"#ddd\"/>", ml + pw);
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{:.2}\" font-size=\"12\" text-anchor=\"end\">{}</text>",
                ml - 6.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"14\" text-anchor=\"middle\">{}</text>",
            ml + pw / 2.0,
            h - 15.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            "<text x=\"0\" y=\"0\" font-size=\"14\" text-anchor=\"middle\" transform=\"translate(22 {}) rotate(-90)\">{}</text>",
            mt + ph / 2.0,
            esc(&self.y_label)
        );
        for (k, ser) in self.series.iter().enumerate() {
            let path: Vec<String> = ser.points.iter().map(|p| format!("{:.2},{:.2}", px(p[0]), py(p[1]))).collect();
            let tag = if ser.closed { "polygon" } else { "polyline" };
            let dash = if ser.dashed { " stroke-dasharray=\"6 4\"" } else { "" };
            let _ = writeln!(
                s,
                "<{tag} points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\"{dash}/>",
                path.join(" "),
                esc(&ser.color),
                ser.width
            );
            let ly = mt + 20.0 + 22.0 * k as f64;
            let lx = ml + pw + 15.0;
            let _ = writeln!(
                s,
                "<line x1=\"{lx}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{}\" stroke-width=\"{}\"{dash}/>",
                lx + 30.0,
                esc(&ser.color),
                ser.width
            );
            let _ =
                writeln!(s, "<text x=\"{}\" y=\"{}\" font-size=\"13\">{}</text>", lx + 38.0, ly + 4.0, esc(&ser.name));
        }
        s.push_str("</svg>\n");
        s
    }

    /// Writes the plot to `path` (atomically).
    ///
    /// # Errors
    /// [`IoError::Io`] from the file system.
    pub fn write(&self, path: &Path) -> Result<(), IoError> {
        super::write_atomic(path, self.to_svg().as_bytes())
    }
}

fn fmt_tick(t: f64) -> String {
    let s = format!("{t:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svg_has_the_series_legend_and_round_ticks() {
        let plot = LinePlot {
            title: "a < b".into(),
            x_label: "z (mm)".into(),
            y_label: "y (mm)".into(),
            series: vec![
                Series {
                    name: "baseline".into(),
                    points: vec![[0.0, 0.0], [1.0, 2.0], [2.0, 0.5]],
                    color: "gray".into(),
                    width: 2.0,
                    dashed: false,
                    closed: true,
                },
                Series {
                    name: "design".into(),
                    points: vec![[0.5, 0.1], [1.5, 1.9]],
                    color: "#d62728".into(),
                    width: 1.5,
                    dashed: true,
                    closed: false,
                },
            ],
            equal_aspect: true,
        };
        let s = plot.to_svg();
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<polygon").count(), 1);
        assert_eq!(s.matches("<polyline").count(), 1);
        assert!(s.contains(">baseline<") && s.contains(">design<") && s.contains("a &lt; b"));
        assert_eq!(ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(fmt_tick(2.5), "2.5");
    }
}
