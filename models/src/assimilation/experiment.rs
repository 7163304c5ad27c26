//! Measured experiments read from CSV with the columns of `CLI.md`: coupon tests (`mode`,
//! `stretch`, `nominal_stress_*`) and actuator bending (`pressure_*`, `angle_deg`), each with
//! optional `cycle`, `direction`, `time_s` (and `trial`, `design` for bending).
//!
//! Units are converted at this edge: stress to Pa (`_pa`, `_kpa`, `_mpa`, `_psi`), pressure to
//! Pa (`_pa`, `_kpa`, `_psi`), angles to rad. A column of a known quantity with an unknown or
//! missing unit suffix is an error; other unknown columns are ignored (so files may carry
//! notes). Blank lines and lines starting with `#` are skipped. Every error names the file, the
//! 1-based line and the column.
//!
//! The response column may be absent (rows to predict at); such an experiment cannot be fitted.

use super::error::AssimilationError;
use crate::io::{CsvRecord, IoError, read_csv_records};
use crate::structure::CouponMode;

/// Pascals per psi.
pub const PA_PER_PSI: f64 = 6_894.757_293_168_361;

/// Which kind of experiment a file holds (from its columns: `stretch` → coupon,
/// `angle_deg` or a pressure column → bending).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum ExperimentKind {
    /// Homogeneous coupon tests: nominal stress against stretch.
    Coupon,
    /// Actuator bending: bending angle against chamber pressure.
    Bending,
}

impl ExperimentKind {
    /// `coupon` or `bending` (the `report.json` word).
    pub fn name(self) -> &'static str {
        match self {
            ExperimentKind::Coupon => "coupon",
            ExperimentKind::Bending => "bending",
        }
    }
}

/// Loading or unloading.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Direction {
    /// `load`.
    Load,
    /// `unload`.
    Unload,
}

/// One data row, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// 1-based line in the file.
    pub line: usize,
    /// Coupon mode (coupon rows).
    pub mode: Option<CouponMode>,
    /// The explanatory variable: stretch (dimensionless) for coupons, pressure (Pa) for bending.
    pub x: f64,
    /// The measured response (Pa or rad), if the file has the column.
    pub y: Option<f64>,
    /// Cycle index.
    pub cycle: Option<f64>,
    /// Loading direction.
    pub direction: Option<Direction>,
    /// Time (s).
    pub time_s: Option<f64>,
    /// Trial name (bending).
    pub trial: Option<String>,
    /// Design name (bending).
    pub design: Option<String>,
}

/// The unit of the response column as written in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct ResponseUnit {
    /// The column name (`nominal_stress_kpa`, `angle_deg`).
    pub column: String,
    /// The unit word (`kpa`, `deg`).
    pub unit: String,
    /// SI value of one file unit (1000 for kPa, π/180 for degrees).
    pub to_si: f64,
}

/// A measured experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct Experiment {
    /// Coupon or bending.
    pub kind: ExperimentKind,
    /// The file as the user named it (for messages).
    pub file: String,
    /// The rows in file order (the loading history).
    pub rows: Vec<Row>,
    /// The response column's unit (the file's, or the canonical `Pa`/`deg` when absent).
    pub response_unit: ResponseUnit,
    /// Whether the response column is present.
    pub has_response: bool,
    /// Whether the optional columns are present.
    pub has_cycle: bool,
    /// Whether `direction` is present.
    pub has_direction: bool,
    /// Whether `time_s` is present.
    pub has_time: bool,
}

impl Experiment {
    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.rows.len()
    }

    /// The measured responses (SI).
    ///
    /// # Errors
    /// [`AssimilationError::File`] when the file has no response column.
    pub fn responses(&self) -> Result<Vec<f64>, AssimilationError> {
        if !self.has_response {
            return Err(AssimilationError::File {
                file: self.file.clone(),
                message: format!(
                    "no response column ({})",
                    match self.kind {
                        ExperimentKind::Coupon => "nominal_stress_pa, _kpa, _mpa or _psi",
                        ExperimentKind::Bending => "angle_deg",
                    }
                ),
            });
        }
        Ok(self.rows.iter().map(|r| r.y.unwrap_or(f64::NAN)).collect())
    }

    /// Whether the rows reload below an earlier maximum (a history a Mullins model can see):
    /// some row of a segment has a smaller `x` than an earlier row of the same segment.
    pub fn has_unloading(&self) -> bool {
        let mut max = f64::NEG_INFINITY;
        let mut last_mode = None;
        for r in &self.rows {
            if r.mode != last_mode {
                max = f64::NEG_INFINITY;
                last_mode = r.mode;
            }
            if r.x < max - 1e-12 * max.abs() {
                return true;
            }
            max = max.max(r.x);
        }
        false
    }

    /// Indices where a new loading history starts (the first row, each change of coupon mode,
    /// trial or design, and each step back in time).
    pub fn segment_starts(&self) -> Vec<bool> {
        let mut out = Vec::with_capacity(self.rows.len());
        for (i, r) in self.rows.iter().enumerate() {
            let start = i == 0 || {
                let p = &self.rows[i - 1];
                p.mode != r.mode
                    || p.trial != r.trial
                    || p.design != r.design
                    || matches!((p.time_s, r.time_s), (Some(a), Some(b)) if b < a)
            };
            out.push(start);
        }
        out
    }
}

/// A recognised column.
#[derive(Copy, Clone, Debug, PartialEq)]
enum Col {
    Mode,
    Stretch,
    Stress(f64),
    Pressure(f64),
    Angle(f64),
    Cycle,
    Direction,
    Time,
    Trial,
    Design,
}

fn unit_error(file: &str, column: &str, expected: &str) -> AssimilationError {
    AssimilationError::Data {
        file: file.to_string(),
        line: 1,
        column: column.to_string(),
        message: format!("unknown or missing unit (expected {expected})"),
    }
}

fn classify(file: &str, name: &str) -> Result<Option<Col>, AssimilationError> {
    let lower = name.to_ascii_lowercase();
    Ok(Some(match lower.as_str() {
        "mode" => Col::Mode,
        "stretch" => Col::Stretch,
        "nominal_stress_pa" => Col::Stress(1.0),
        "nominal_stress_kpa" => Col::Stress(1e3),
        "nominal_stress_mpa" => Col::Stress(1e6),
        "nominal_stress_psi" => Col::Stress(PA_PER_PSI),
        "pressure_pa" => Col::Pressure(1.0),
        "pressure_kpa" => Col::Pressure(1e3),
        "pressure_psi" => Col::Pressure(PA_PER_PSI),
        "angle_deg" => Col::Angle(std::f64::consts::PI / 180.0),
        "angle_rad" => Col::Angle(1.0),
        "cycle" => Col::Cycle,
        "direction" => Col::Direction,
        "time_s" => Col::Time,
        "trial" => Col::Trial,
        "design" => Col::Design,
        _ if lower.starts_with("nominal_stress") => {
            return Err(unit_error(file, name, "nominal_stress_pa, _kpa, _mpa or _psi"));
        }
        _ if lower.starts_with("pressure") => return Err(unit_error(file, name, "pressure_pa, _kpa or _psi")),
        _ if lower.starts_with("angle") => return Err(unit_error(file, name, "angle_deg")),
        _ if lower.starts_with("time") => return Err(unit_error(file, name, "time_s")),
        _ if lower.starts_with("stretch") => {
            return Err(unit_error(file, name, "stretch (dimensionless, no suffix)"));
        }
        _ => return Ok(None),
    }))
}

/// Reads an experiment from CSV text; `file` names it in messages.
///
/// # Errors
/// [`AssimilationError::Data`] naming the line and column for a malformed cell (not a number,
/// NaN or infinite, a non-positive stretch, an unknown mode or direction, a missing value) or a
/// column with a wrong unit; [`AssimilationError::File`] for missing columns, a duplicated
/// column, mixed coupon and bending columns, or no data rows.
pub fn read_experiment(file: &str, text: &str) -> Result<Experiment, AssimilationError> {
    let ferr = |message: String| AssimilationError::File { file: file.to_string(), message };
    let records = read_csv_records(file, text).map_err(|e| match e {
        IoError::Parse { line, message, .. } => ferr(format!("line {line}: {message}")),
        IoError::Io { message, .. } => ferr(message),
    })?;
    let mut lines = records.into_iter();
    let Some(CsvRecord { line: header_line, fields: names, .. }) = lines.next() else {
        return Err(ferr("empty file (no header line)".into()));
    };
    let mut cols: Vec<Option<Col>> = Vec::with_capacity(names.len());
    for name in &names {
        let c = classify(file, name).map_err(|e| match e {
            AssimilationError::Data { file, column, message, .. } => {
                AssimilationError::Data { file, line: header_line, column, message }
            }
            other => other,
        })?;
        if let Some(c) = c
            && cols.iter().flatten().any(|o| std::mem::discriminant(o) == std::mem::discriminant(&c))
        {
            return Err(ferr(format!("column '{name}' duplicates another column of the same quantity")));
        }
        cols.push(c);
    }
    let find = |pred: &dyn Fn(&Col) -> bool| cols.iter().position(|c| c.as_ref().is_some_and(pred));
    let stretch = find(&|c| matches!(c, Col::Stretch));
    let stress = find(&|c| matches!(c, Col::Stress(_)));
    let pressure = find(&|c| matches!(c, Col::Pressure(_)));
    let angle = find(&|c| matches!(c, Col::Angle(_)));
    let mode_col = find(&|c| matches!(c, Col::Mode));
    let kind = match (stretch.is_some() || stress.is_some(), pressure.is_some() || angle.is_some()) {
        (true, false) => ExperimentKind::Coupon,
        (false, true) => ExperimentKind::Bending,
        (true, true) => {
            return Err(ferr("the header mixes coupon columns (stretch, nominal_stress_*) and bending columns (pressure_*, angle_deg)".into()));
        }
        (false, false) => {
            return Err(ferr(format!(
                "missing columns: a coupon file needs mode, stretch and nominal_stress_pa (or _kpa, _mpa, _psi); a bending file needs pressure_kpa (or _pa, _psi) and angle_deg (header: {})",
                names.join(",")
            )));
        }
    };
    let (_x_col, y_col) = match kind {
        ExperimentKind::Coupon => {
            let x = stretch.ok_or_else(|| ferr("missing column 'stretch'".into()))?;
            if mode_col.is_none() {
                return Err(ferr("missing column 'mode' (uniaxial, equibiaxial or pure-shear)".into()));
            }
            (x, stress)
        }
        ExperimentKind::Bending => {
            let x =
                pressure.ok_or_else(|| ferr("missing column 'pressure_kpa' (or pressure_pa, pressure_psi)".into()))?;
            (x, angle)
        }
    };
    let response_unit = match y_col {
        Some(i) => {
            let to_si = match cols[i] {
                Some(Col::Stress(f)) | Some(Col::Angle(f)) => f,
                _ => 1.0,
            };
            let name = names[i].to_ascii_lowercase();
            let unit = name.rsplit('_').next().unwrap_or("").to_string();
            ResponseUnit { column: name, unit, to_si }
        }
        None => match kind {
            ExperimentKind::Coupon => {
                ResponseUnit { column: "nominal_stress_pa".into(), unit: "pa".into(), to_si: 1.0 }
            }
            ExperimentKind::Bending => {
                ResponseUnit { column: "angle_deg".into(), unit: "deg".into(), to_si: std::f64::consts::PI / 180.0 }
            }
        },
    };
    let mut rows = Vec::new();
    for CsvRecord { line: line_no, fields, .. } in lines {
        if fields.len() != names.len() {
            return Err(ferr(format!(
                "line {line_no}: {} fields, but the header has {} columns",
                fields.len(),
                names.len()
            )));
        }
        let cell_err = |i: usize, message: String| AssimilationError::Data {
            file: file.to_string(),
            line: line_no,
            column: names[i].clone(),
            message,
        };
        let number = |i: usize| -> Result<Option<f64>, AssimilationError> {
            let s = fields[i].as_str();
            if s.is_empty() {
                return Ok(None);
            }
            let v: f64 = s.parse().map_err(|_| cell_err(i, format!("'{s}' is not a number")))?;
            if !v.is_finite() {
                return Err(cell_err(i, format!("'{s}' is not a finite number")));
            }
            Ok(Some(v))
        };
        let required = |i: usize| -> Result<f64, AssimilationError> {
            number(i)?.ok_or_else(|| cell_err(i, "missing value".into()))
        };
        let mut row = Row {
            line: line_no,
            mode: None,
            x: 0.0,
            y: None,
            cycle: None,
            direction: None,
            time_s: None,
            trial: None,
            design: None,
        };
        for (i, c) in cols.iter().enumerate() {
            let Some(c) = c else { continue };
            match *c {
                Col::Mode => {
                    let s = fields[i].as_str();
                    row.mode = Some(s.parse().map_err(|_| {
                        cell_err(i, format!("unknown mode '{s}' (uniaxial, equibiaxial or pure-shear)"))
                    })?);
                }
                Col::Stretch => {
                    let v = required(i)?;
                    if !(v > 0.0) {
                        return Err(cell_err(i, format!("stretch {v} is not positive")));
                    }
                    row.x = v;
                }
                Col::Pressure(f) => row.x = required(i)? * f,
                Col::Stress(f) | Col::Angle(f) => {
                    if Some(i) == y_col {
                        row.y = Some(required(i)? * f);
                    }
                }
                Col::Cycle => row.cycle = number(i)?,
                Col::Time => row.time_s = number(i)?,
                Col::Direction => {
                    let s = fields[i].to_ascii_lowercase();
                    row.direction = match s.as_str() {
                        "" => None,
                        "load" | "loading" => Some(Direction::Load),
                        "unload" | "unloading" => Some(Direction::Unload),
                        _ => return Err(cell_err(i, format!("unknown direction '{}' (load or unload)", fields[i]))),
                    };
                }
                Col::Trial => row.trial = Some(fields[i].clone()).filter(|s| !s.is_empty()),
                Col::Design => row.design = Some(fields[i].clone()).filter(|s| !s.is_empty()),
            }
        }
        if kind == ExperimentKind::Coupon && row.mode.is_none() {
            return Err(cell_err(mode_col.unwrap_or(0), "missing value".into()));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(ferr("no data rows after the header".into()));
    }
    let has = |p: &dyn Fn(&Col) -> bool| find(p).is_some();
    Ok(Experiment {
        kind,
        file: file.to_string(),
        rows,
        response_unit,
        has_response: y_col.is_some(),
        has_cycle: has(&|c| matches!(c, Col::Cycle)),
        has_direction: has(&|c| matches!(c, Col::Direction)),
        has_time: has(&|c| matches!(c, Col::Time)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_are_converted_at_the_edge() {
        let e = read_experiment("a.csv", "mode,stretch,nominal_stress_kpa\nuniaxial,1.5,120\n").unwrap();
        assert_eq!(e.kind, ExperimentKind::Coupon);
        assert_eq!(e.rows[0].y, Some(120e3));
        assert_eq!(e.rows[0].line, 2);
        let b = read_experiment("b.csv", "pressure_psi,angle_deg,trial\n# comment\n2,45,t1\n").unwrap();
        assert_eq!(b.kind, ExperimentKind::Bending);
        assert!((b.rows[0].x - 2.0 * PA_PER_PSI).abs() < 1e-9);
        assert!((b.rows[0].y.unwrap() - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
        assert_eq!(b.rows[0].line, 3);
        assert_eq!(b.rows[0].trial.as_deref(), Some("t1"));
    }

    #[test]
    fn malformed_input_names_line_and_column() {
        let msg = |t: &str| read_experiment("d.csv", t).unwrap_err().to_string();
        assert_eq!(
            msg("mode,stretch,nominal_stress_gpa\nuniaxial,1.2,3\n"),
            "d.csv:1: column 'nominal_stress_gpa': unknown or missing unit (expected nominal_stress_pa, _kpa, _mpa or _psi)"
        );
        assert_eq!(
            msg("mode,stretch,nominal_stress_pa\nuniaxial,1.2,NaN\n"),
            "d.csv:2: column 'nominal_stress_pa': 'NaN' is not a finite number"
        );
        assert_eq!(
            msg("mode,stretch,nominal_stress_pa\nuniaxial,1.2,1\nuniaxial,x,2\n"),
            "d.csv:3: column 'stretch': 'x' is not a number"
        );
        assert_eq!(
            msg("mode,stretch,nominal_stress_pa\nuniaxial,-1,1\n"),
            "d.csv:2: column 'stretch': stretch -1 is not positive"
        );
        assert_eq!(
            msg("mode,stretch,nominal_stress_pa\nbiaxial,1.1,1\n"),
            "d.csv:2: column 'mode': unknown mode 'biaxial' (uniaxial, equibiaxial or pure-shear)"
        );
        assert!(msg("stretch,nominal_stress_pa\n1.1,1\n").contains("missing column 'mode'"));
        assert!(msg("pressure,angle_deg\n1,1\n").contains("column 'pressure': unknown or missing unit"));
        assert!(msg("foo,bar\n1,2\n").starts_with("d.csv: missing columns"));
        assert_eq!(msg("mode,stretch,nominal_stress_pa\n"), "d.csv: no data rows after the header");
        // A quoted comma is one field, so the row is one short; the message stays on one line.
        let m = msg("mode,stretch,nominal_stress_pa\r\nuniaxial,1.2,1\r\n\"uniaxial,1.3\",2\r\n");
        assert_eq!(m, "d.csv: line 3: 2 fields, but the header has 3 columns");
    }

    #[test]
    fn quoted_fields_crlf_bom_and_blank_trailing_lines_are_read() {
        let plain = read_experiment("p.csv", "mode,stretch,nominal_stress_pa,trial\nuniaxial,1.5,120,a b\n").unwrap();
        let text = "\u{feff}\"mode\",stretch,nominal_stress_pa,trial\r\n\"uniaxial\", 1.5 ,\"120\",\"a b\"\r\n\r\n\r\n";
        let e = read_experiment("q.csv", text).unwrap();
        assert_eq!(e.rows, plain.rows);
        assert_eq!(e.response_unit, plain.response_unit);
        let trial = read_experiment("t.csv", "pressure_kpa,angle_deg,trial\n10,5,\"left, slow\"\n").unwrap();
        assert_eq!(trial.rows[0].trial.as_deref(), Some("left, slow"));
    }
}
