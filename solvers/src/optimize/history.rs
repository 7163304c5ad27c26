//! Run histories and summaries: one JSON line per iteration appended as the run goes, read
//! back for hot starts (the recorded evaluations are replayed instead of re-evaluated), and the
//! final summary's JSON (the caller writes it, atomically).
//!
//! A history line holds the iterate (`x` by variable name, `f`, `constraints` by name), its
//! measures (`optimality`, `feasibility`, `step`, `step_length`, `merit`, `elastic`), the wall
//! time `time_s`, the running counts `n_fev`/`n_gev`, every evaluation made since the previous
//! line (`evaluations`: kind, flattened `x` and outputs in model units, or the error), and the
//! `provenance`. Numbers print at full round-trip precision, so replayed values are bitwise
//! the recorded ones.

use super::error::OptimizeError;
use super::problem::Problem;
use super::spec::{EvaluationKind, EvaluationRecord, Gradients, Outcome, Values, error_kind_name, rebuild_error};
use super::sqp::{Control, Iteration, Observer, SqpReport};
use anguilla_graph::{FailureReason, SolveFailure};
use serde_json::{Map, Value, json};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

fn io_error(path: &Path, e: impl std::fmt::Display) -> OptimizeError {
    OptimizeError::Io { path: path.display().to_string(), message: e.to_string() }
}

/// A JSON number, or `null` for a non-finite value (JSON has no infinities).
fn num(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

fn nums(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|&x| num(x)).collect())
}

/// Design-variable values by name: a number for a scalar variable, an array otherwise.
pub fn variables_json(problem: &Problem, x: &[f64]) -> Value {
    let mut map = Map::new();
    for (spec, r) in problem.spec().variables.iter().zip(problem.variable_blocks()) {
        let value = if spec.shape.is_empty() { num(x[r.start]) } else { nums(&x[r.clone()]) };
        map.insert(spec.name.clone(), value);
    }
    Value::Object(map)
}

/// Constraint values by name: a number for a one-element constraint, an array otherwise.
pub fn constraints_json(problem: &Problem, c: &[f64]) -> Value {
    let mut map = Map::new();
    for (spec, r) in problem.spec().constraints.iter().zip(problem.constraint_blocks()) {
        let value = if r.len() == 1 { num(c[r.start]) } else { nums(&c[r.clone()]) };
        map.insert(spec.name.clone(), value);
    }
    Value::Object(map)
}

fn reason_name(r: &FailureReason) -> &'static str {
    match r {
        FailureReason::NotConverged => "not_converged",
        FailureReason::SingularJacobian => "singular_jacobian",
        FailureReason::NonFiniteResidual => "non_finite_residual",
        FailureReason::LineSearchFailed => "line_search_failed",
        FailureReason::Diverged => "diverged",
    }
}

fn reason_from(name: &str) -> FailureReason {
    match name {
        "singular_jacobian" => FailureReason::SingularJacobian,
        "non_finite_residual" => FailureReason::NonFiniteResidual,
        "line_search_failed" => FailureReason::LineSearchFailed,
        "diverged" => FailureReason::Diverged,
        _ => FailureReason::NotConverged,
    }
}

/// One evaluation as a JSON object.
pub fn evaluation_json(r: &EvaluationRecord) -> Value {
    let kind = match r.kind {
        EvaluationKind::Values => "values",
        EvaluationKind::Gradients => "gradients",
    };
    let mut o = Map::new();
    o.insert("kind".into(), json!(kind));
    o.insert("x".into(), nums(&r.x));
    match &r.outcome {
        Outcome::Values(v) => {
            o.insert("f".into(), num(v.f));
            o.insert("c".into(), nums(&v.c));
        }
        Outcome::Gradients(d, v) => {
            o.insert("g".into(), nums(&d.g));
            o.insert("jac".into(), nums(&d.jac));
            if let Some(v) = v {
                o.insert("f".into(), num(v.f));
                o.insert("c".into(), nums(&v.c));
            }
        }
        Outcome::Failed(e) => {
            let mut err = Map::new();
            err.insert("kind".into(), json!(error_kind_name(e)));
            err.insert("message".into(), json!(e.to_string()));
            if let Some(f) = e.solve_failure() {
                err.insert("operation".into(), json!(f.operation));
                err.insert("reason".into(), json!(reason_name(&f.reason)));
                err.insert("iterations".into(), json!(f.iterations));
                err.insert("residual_history".into(), nums(&f.residual_history));
                err.insert("detail".into(), json!(f.detail));
            }
            o.insert("error".into(), Value::Object(err));
        }
    }
    Value::Object(o)
}

fn floats(v: &Value, field: &str) -> Result<Vec<f64>, String> {
    let a = v.get(field).and_then(Value::as_array).ok_or_else(|| format!("evaluation without `{field}` array"))?;
    a.iter().map(|x| x.as_f64().ok_or_else(|| format!("`{field}` holds a non-number"))).collect()
}

fn float(v: &Value, field: &str) -> Result<f64, String> {
    v.get(field).and_then(Value::as_f64).ok_or_else(|| format!("evaluation without number `{field}`"))
}

/// Reads one evaluation back.
///
/// # Errors
/// A message naming the missing or malformed field.
pub fn evaluation_from_json(v: &Value) -> Result<EvaluationRecord, String> {
    let kind = match v.get("kind").and_then(Value::as_str) {
        Some("values") => EvaluationKind::Values,
        Some("gradients") => EvaluationKind::Gradients,
        other => return Err(format!("evaluation kind {other:?} is neither \"values\" nor \"gradients\"")),
    };
    let x = floats(v, "x")?;
    let outcome = if let Some(err) = v.get("error") {
        let ekind = err.get("kind").and_then(Value::as_str).unwrap_or("domain");
        let message = err.get("message").and_then(Value::as_str).unwrap_or_default().to_string();
        let failure = (ekind == "solve").then(|| SolveFailure {
            operation: err.get("operation").and_then(Value::as_str).unwrap_or_default().to_string(),
            reason: reason_from(err.get("reason").and_then(Value::as_str).unwrap_or_default()),
            iterations: err.get("iterations").and_then(Value::as_u64).unwrap_or(0) as usize,
            residual_history: floats(err, "residual_history").unwrap_or_default(),
            worst_entries: Vec::new(),
            detail: err.get("detail").and_then(Value::as_str).unwrap_or_default().to_string(),
        });
        Outcome::Failed(rebuild_error(ekind, message, failure))
    } else {
        let values = if v.get("f").is_some() { Some(Values { f: float(v, "f")?, c: floats(v, "c")? }) } else { None };
        match kind {
            EvaluationKind::Values => Outcome::Values(values.ok_or("values evaluation without `f`")?),
            EvaluationKind::Gradients => {
                Outcome::Gradients(Gradients { g: floats(v, "g")?, jac: floats(v, "jac")? }, values)
            }
        }
    };
    Ok(EvaluationRecord { kind, x, outcome })
}

/// The history line of one iteration.
pub fn iteration_json(problem: &Problem, it: &Iteration, provenance: &Value) -> Value {
    json!({
        "iteration": it.iteration,
        "x": variables_json(problem, &it.x),
        "f": num(it.f),
        "constraints": constraints_json(problem, &it.constraints),
        "optimality": num(it.optimality),
        "feasibility": num(it.feasibility),
        "step": num(it.step),
        "step_length": num(it.step_length),
        "merit": num(it.merit),
        "elastic": it.elastic,
        "time_s": it.time.as_secs_f64(),
        "n_fev": it.n_fev,
        "n_gev": it.n_gev,
        "evaluations": it.evaluations.iter().map(evaluation_json).collect::<Vec<_>>(),
        "provenance": provenance,
    })
}

/// A JSON-lines history file being written (and, on resume, first read).
///
/// As an [`Observer`] it appends one line per iteration and flushes it. On a resumed run the
/// iterations already on disk are replayed, not rewritten; if the run leaves the recorded path
/// the file is cut back to the last line both agree on and the run continues from there.
#[derive(Debug)]
pub struct History {
    path: PathBuf,
    file: File,
    /// Byte offset of the end of each line on disk.
    line_ends: Vec<u64>,
    /// Lines on disk that this run has not (re)written.
    existing: usize,
    /// Lines written or confirmed by this run.
    confirmed: usize,
    provenance: Value,
    error: Option<OptimizeError>,
}

impl History {
    /// Starts a new history at `path`, replacing any file there.
    ///
    /// # Errors
    /// [`OptimizeError::Io`] if the file cannot be created.
    pub fn create(path: &Path, provenance: Value) -> Result<History, OptimizeError> {
        let file = File::create(path).map_err(|e| io_error(path, e))?;
        Ok(History {
            path: path.to_path_buf(),
            file,
            line_ends: Vec::new(),
            existing: 0,
            confirmed: 0,
            provenance,
            error: None,
        })
    }

    /// Opens the history of an SQP run on `problem` at `path` to resume it: returns the writer
    /// and every recorded evaluation, in order, for [`Problem::set_replay`]. A truncated last
    /// line (an interrupted write) is ignored and cut off; a missing file starts an empty
    /// history.
    ///
    /// # Errors
    /// [`OptimizeError::History`] for a malformed line other than the last, or evaluations
    /// whose sizes do not fit `problem`; [`OptimizeError::Io`] when reading fails.
    pub fn resume(
        path: &Path,
        problem: &Problem,
        provenance: Value,
    ) -> Result<(History, Vec<EvaluationRecord>), OptimizeError> {
        let (n, m) = (problem.n(), problem.m());
        Self::resume_with(path, provenance, &|r| check_sizes(r, n, m, n))
    }

    /// As [`resume`](Self::resume) for any run whose evaluations `check` accepts (it returns a
    /// message for one that does not fit).
    ///
    /// # Errors
    /// As [`resume`](Self::resume).
    pub fn resume_with(
        path: &Path,
        provenance: Value,
        check: &dyn Fn(&EvaluationRecord) -> Result<(), String>,
    ) -> Result<(History, Vec<EvaluationRecord>), OptimizeError> {
        if !path.exists() {
            return Ok((Self::create(path, provenance)?, Vec::new()));
        }
        let mut file = OpenOptions::new().read(true).write(true).open(path).map_err(|e| io_error(path, e))?;
        let mut text = String::new();
        file.read_to_string(&mut text).map_err(|e| io_error(path, e))?;
        let history_error =
            |line: usize, message: String| OptimizeError::History { path: path.display().to_string(), line, message };
        let mut line_ends = Vec::new();
        let mut records = Vec::new();
        let mut at = 0usize;
        let lines: Vec<&str> = text.split_inclusive('\n').collect();
        for (k, line) in lines.iter().enumerate() {
            let is_last = k + 1 == lines.len();
            let parsed: Result<Value, _> = serde_json::from_str(line.trim_end());
            let value = match parsed {
                Ok(v) => v,
                Err(_) if is_last => break,
                Err(e) => return Err(history_error(k + 1, format!("not a JSON object: {e}"))),
            };
            if value.get("iteration").and_then(Value::as_u64) != Some(line_ends.len() as u64) {
                return Err(history_error(k + 1, format!("expected iteration {}", line_ends.len())));
            }
            let evals = value
                .get("evaluations")
                .and_then(Value::as_array)
                .ok_or_else(|| history_error(k + 1, "no `evaluations` array".into()))?;
            for e in evals {
                let r = evaluation_from_json(e).map_err(|m| history_error(k + 1, m))?;
                check(&r).map_err(|m| history_error(k + 1, m))?;
                records.push(r);
            }
            at += line.len();
            line_ends.push(at as u64);
        }
        // Cut off an interrupted last line and make sure the file ends with a newline.
        file.set_len(at as u64).map_err(|e| io_error(path, e))?;
        file.seek(SeekFrom::End(0)).map_err(|e| io_error(path, e))?;
        if at > 0 && !text[..at].ends_with('\n') {
            file.write_all(b"\n").map_err(|e| io_error(path, e))?;
            at += 1;
            if let Some(last) = line_ends.last_mut() {
                *last = at as u64;
            }
        }
        let existing = line_ends.len();
        let history =
            History { path: path.to_path_buf(), file, line_ends, existing, confirmed: 0, provenance, error: None };
        Ok((history, records))
    }

    /// Appends (or, when replayed, confirms) the line of SQP iteration `it`.
    ///
    /// # Errors
    /// [`OptimizeError::Io`] when writing fails.
    pub fn record(&mut self, problem: &Problem, it: &Iteration) -> Result<(), OptimizeError> {
        let line = iteration_json(problem, it, &self.provenance);
        self.record_line(it.iteration, it.replayed, &line)
    }

    /// The provenance every line carries.
    pub fn provenance(&self) -> &Value {
        &self.provenance
    }

    /// Appends the line of iteration `k`, or, when every evaluation of it was `replayed` and
    /// the line is already on disk, confirms it. Iterations must come in order from 0.
    ///
    /// # Errors
    /// [`OptimizeError::Io`] when writing fails.
    pub fn record_line(&mut self, k: usize, replayed: bool, line: &Value) -> Result<(), OptimizeError> {
        if k < self.existing && replayed {
            self.confirmed = k + 1;
            return Ok(());
        }
        if k < self.line_ends.len() {
            // The run left the recorded path: drop the lines from here on.
            let end = if k == 0 { 0 } else { self.line_ends[k - 1] };
            self.file.set_len(end).map_err(|e| io_error(&self.path, e))?;
            self.line_ends.truncate(k);
            self.existing = k;
        }
        let mut line = line.to_string();
        line.push('\n');
        self.file.seek(SeekFrom::End(0)).map_err(|e| io_error(&self.path, e))?;
        self.file.write_all(line.as_bytes()).map_err(|e| io_error(&self.path, e))?;
        self.file.flush().map_err(|e| io_error(&self.path, e))?;
        let end = self.line_ends.last().copied().unwrap_or(0) + line.len() as u64;
        self.line_ends.push(end);
        self.confirmed = k + 1;
        Ok(())
    }

    /// Ends the history: lines beyond the last iteration of this run (a resumed run that
    /// stopped earlier than the recorded one) are removed, and the file is synced.
    ///
    /// # Errors
    /// The first write error of the run, or one from this final step.
    pub fn finish(&mut self) -> Result<(), OptimizeError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if self.confirmed < self.line_ends.len() {
            let end = if self.confirmed == 0 { 0 } else { self.line_ends[self.confirmed - 1] };
            self.file.set_len(end).map_err(|e| io_error(&self.path, e))?;
            self.line_ends.truncate(self.confirmed);
        }
        self.file.sync_all().map_err(|e| io_error(&self.path, e))
    }
}

impl Observer for History {
    fn iteration(&mut self, problem: &Problem, it: &Iteration) -> Control {
        match self.record(problem, it) {
            Ok(()) => Control::Continue,
            Err(e) => {
                self.error.get_or_insert(e);
                Control::Stop
            }
        }
    }
}

/// Checks a recorded evaluation against the sizes of a run: `n` variables, `m` outputs besides
/// the objective, and `n_g` gradient entries.
///
/// # Errors
/// A message when a size differs.
pub fn check_sizes(r: &EvaluationRecord, n: usize, m: usize, n_g: usize) -> Result<(), String> {
    let ok_values = |v: &Values| v.c.len() == m;
    let ok = r.x.len() == n
        && match &r.outcome {
            Outcome::Values(v) => ok_values(v),
            Outcome::Gradients(d, v) => d.g.len() == n_g && d.jac.len() == n * m && v.as_ref().is_none_or(ok_values),
            Outcome::Failed(_) => true,
        };
    if ok { Ok(()) } else { Err(format!("an evaluation does not fit this problem ({n} variables, {m} constraints)")) }
}

/// The summary of an SQP run: `status`, `x` by name, `f`, `optimality`, `feasibility`,
/// `n_fev`, `n_gev`, `iterations` (the fields CLI.md fixes), plus `constraints`,
/// `multipliers`, `message`, the replayed counts, `elapsed_s` and `provenance`.
pub fn summary_json(problem: &Problem, report: &SqpReport, provenance: &Value) -> Value {
    json!({
        "status": report.status.as_str(),
        "x": variables_json(problem, &report.x),
        "f": num(report.f),
        "optimality": num(report.optimality),
        "feasibility": num(report.feasibility),
        "n_fev": report.n_fev,
        "n_gev": report.n_gev,
        "iterations": report.iterations,
        "constraints": constraints_json(problem, &report.constraints),
        "multipliers": constraints_json(problem, &report.multipliers),
        "message": report.message,
        "n_fev_replayed": report.n_fev_replayed,
        "n_gev_replayed": report.n_gev_replayed,
        "elapsed_s": report.elapsed.as_secs_f64(),
        "provenance": provenance,
    })
}
