//! SVG line plots drawn with `plotters`: labelled axes with round ticks and a mesh, series
//! (solid or dashed, open or closed polylines) and a legend; optionally equal aspect (for
//! cross-sections). The bytes depend only on the data, so plots are reproducible.

use super::error::IoError;
use plotters::prelude::*;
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

/// Plot size (px).
const SIZE_PX: (u32, u32) = (800, 600);
/// Space around the chart, for the axis labels (x below, y left) and the tick labels (px).
const MARGIN_PX: u32 = 15;
const X_LABEL_AREA_PX: u32 = 50;
const Y_LABEL_AREA_PX: u32 = 70;
const TITLE_PX: u32 = 30;

/// An SVG colour (`#rrggbb`, `#rgb` or one of the names the plots use) as RGB; unknown names
/// are black.
fn rgb(color: &str) -> RGBColor {
    let hex = |s: &str| u8::from_str_radix(s, 16).ok();
    if let Some(h) = color.strip_prefix('#') {
        let parsed = match h.len() {
            6 => hex(&h[0..2]).zip(hex(&h[2..4])).zip(hex(&h[4..6])).map(|((r, g), b)| (r, g, b)),
            3 => {
                let d = |k: usize| hex(&h[k..k + 1]).map(|v| v * 17);
                d(0).zip(d(1)).zip(d(2)).map(|((r, g), b)| (r, g, b))
            }
            _ => None,
        };
        return parsed.map_or(BLACK, |(r, g, b)| RGBColor(r, g, b));
    }
    match color.to_ascii_lowercase().as_str() {
        "gray" | "grey" => RGBColor(128, 128, 128),
        "steelblue" => RGBColor(70, 130, 180),
        "red" => RGBColor(255, 0, 0),
        "blue" => RGBColor(0, 0, 255),
        "green" => RGBColor(0, 128, 0),
        "orange" => RGBColor(255, 165, 0),
        "white" => WHITE,
        _ => BLACK,
    }
}

impl LinePlot {
    /// The data range `(x0, x1, y0, y1)`, padded by 5 % (or ±0.5 for a constant), and widened
    /// on one axis for equal aspect in a plotting area of `pw × ph` px.
    fn ranges(&self, pw: f64, ph: f64) -> (f64, f64, f64, f64) {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for p in self.series.iter().flat_map(|s| s.points.iter()).filter(|p| p[0].is_finite() && p[1].is_finite()) {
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
        if self.equal_aspect {
            let s = (pw / (x1 - x0)).min(ph / (y1 - y0));
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            (x0, x1) = (cx - 0.5 * pw / s, cx + 0.5 * pw / s);
            (y0, y1) = (cy - 0.5 * ph / s, cy + 0.5 * ph / s);
        }
        (x0, x1, y0, y1)
    }

    /// The plot as SVG text (800 × 600 px).
    pub fn to_svg(&self) -> String {
        let mut text = String::new();
        // Drawing into a string cannot fail for I/O; a plotters error (none is expected for
        // finite ranges) leaves what was drawn so far.
        let _ = self.draw(&mut text);
        one_line_text(&text)
    }

    fn draw(&self, text: &mut String) -> Result<(), Box<dyn std::error::Error + '_>> {
        let root = SVGBackend::with_string(text, SIZE_PX).into_drawing_area();
        root.fill(&WHITE)?;
        let (w, h) = SIZE_PX;
        let pw = f64::from(w - 2 * MARGIN_PX - Y_LABEL_AREA_PX);
        let ph = f64::from(h - 2 * MARGIN_PX - X_LABEL_AREA_PX - TITLE_PX);
        let (x0, x1, y0, y1) = self.ranges(pw, ph);
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(WHITE)
            .bold_line_style(RGBColor(221, 221, 221))
            .draw()?;
        for series in &self.series {
            let style = rgb(&series.color).stroke_width(series.width.round().max(1.0) as u32);
            let mut points: Vec<(f64, f64)> = series.points.iter().map(|p| (p[0], p[1])).collect();
            if series.closed && points.len() > 2 {
                points.push(points[0]);
            }
            let legend = move |(x, y): (i32, i32)| PathElement::new(vec![(x, y), (x + 25, y)], style);
            if series.dashed {
                chart.draw_series(DashedLineSeries::new(points, 6, 4, style))?.label(&series.name).legend(legend);
            } else {
                chart.draw_series(LineSeries::new(points, style))?.label(&series.name).legend(legend);
            }
        }
        if self.series.iter().any(|s| !s.name.is_empty()) {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()?;
        }
        root.present()?;
        Ok(())
    }

    /// Writes the plot to `path` (atomically).
    ///
    /// # Errors
    /// [`IoError::Io`] from the file system.
    pub fn write(&self, path: &Path) -> Result<(), IoError> {
        super::write_atomic(path, self.to_svg().as_bytes())
    }
}

/// `svg` with each `<text>` element's content on the line of its tag (plotters puts it on a
/// line of its own), so labels are not padded with line breaks and read as `>label<`.
fn one_line_text(svg: &str) -> String {
    let lines: Vec<&str> = svg.lines().collect();
    let mut out = String::with_capacity(svg.len());
    let mut i = 0;
    while i < lines.len() {
        if lines[i].starts_with("<text") && lines.get(i + 2) == Some(&"</text>") {
            out.push_str(lines[i]);
            out.push_str(lines[i + 1]);
            out.push_str("</text>\n");
            i += 3;
        } else {
            out.push_str(lines[i]);
            out.push('\n');
            i += 1;
        }
    }
    out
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
        assert!(s.contains(">baseline<") && s.contains(">design<") && s.contains("a &lt; b"), "{s}");
        assert!(s.contains(">z (mm)<") && s.contains(">y (mm)<"), "axis labels with units");
        // The closed baseline returns to its first point; the dashed design is cut into dashes.
        let solid = s.lines().filter(|l| l.contains("<polyline") && l.contains("#808080")).count();
        let dashes = s.lines().filter(|l| l.contains("<polyline") && l.contains("#D62728")).count();
        assert!(solid >= 1 && dashes > 2, "{solid} solid, {dashes} dashed polylines");
        assert_eq!(plot.to_svg(), s, "the bytes depend only on the data");
        // Equal aspect: one data unit spans as many pixels along x as along y.
        let (x0, x1, y0, y1) = plot.ranges(400.0, 300.0);
        assert!(((x1 - x0) / 400.0 - (y1 - y0) / 300.0).abs() < 1e-12);
        assert!(x0 <= 0.0 && x1 >= 2.0 && y0 <= 0.0 && y1 >= 2.0);
        assert_eq!(rgb("#d62728"), RGBColor(0xd6, 0x27, 0x28));
        assert_eq!(rgb("gray"), RGBColor(128, 128, 128));
    }
}
