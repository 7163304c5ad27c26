//! `anguilla optimize PROBLEM.toml --out DIR [--resume] [--stop-after-iterations N]`: reads a
//! problem file, runs SQP (or Levenberg–Marquardt for a `[least_squares]` file), appends
//! `DIR/history.jsonl` as it goes and writes `DIR/summary.json` atomically at the end.

use super::problem_file::{self, Kind, ProblemFile};
use super::run_dir::{CommonArgs, RunDir, log_line, provenance, run_in, stderr_is_terminal};
use super::{CliError, EXIT_NOT_CONVERGED, print_line};
use anguilla::graph::{Graph, VarId};
use anguilla::models::io::{ProgressBar, progress_bar};
use anguilla::solvers::{
    Control, GraphResiduals, History, Iteration, LmIteration, LmOptions, Observer, Problem, RecordingResiduals,
    SqpOptions, Status, check_sizes, levenberg_marquardt, lm_iteration_json, lm_summary_json, sqp, summary_json,
};
use clap::Args;
use serde_json::{Map, Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `anguilla optimize`.
#[derive(Debug, Args)]
#[command(after_long_help = HELP)]
pub struct OptimizeArgs {
    /// The problem file (TOML; the schema is below, with --help).
    #[arg(value_name = "PROBLEM.toml")]
    pub problem: PathBuf,
    /// Output directory, created if missing: history.jsonl and summary.json (on error the
    /// directory is left as it was, plus error.txt).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Continue the run recorded in DIR/history.jsonl: its evaluations are replayed, not
    /// re-evaluated, and the run ends where an uninterrupted one would. Without a history it
    /// starts afresh.
    #[arg(long)]
    pub resume: bool,
    /// Stop cleanly after N iterations (status iteration_limit, exit 3; resume with --resume).
    #[arg(long, value_name = "N")]
    pub stop_after_iterations: Option<usize>,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

const HELP: &str = "\
Problem file (TOML):
  [variables]                      # scalars, or vectors: x = { start = [..], lower = [..] }
  x1 = { start = -2.0 }            # lower/upper optional (absent = unbounded); scaler, adder
  x2 = { start = 1.0, lower = -1.5 }   # optional (x_scaled = (x + adder) * scaler)
  [objective]
  expr = \"100*(x2 - x1^2)^2 + (1 - x1)^2\"    # optional: scaler, adder (negative scaler = maximize)
  [[constraints]]                  # each: expr plus equals = v, or lower and/or upper;
  expr = \"x1 + x2\"                 # optional: name (default c1, c2, ...), scaler, adder
  lower = 0.0
  [options]                        # optional: max_iterations (200), optimality_tol (1e-6),
                                   # feasibility_tol (1e-9), max_line_search_steps (20),
                                   # elastic_weight (100), max_elastic_weight (1e6),
                                   # second_order_correction (true), objective_change_tol (1e-10)
Expressions use the grammar of `anguilla expr`; variables are named by their keys.

Least squares (an extension of CLI.md's schema), instead of [objective] and [[constraints]]:
  [least_squares]
  residual = \"b1*(1 - exp(-b2*x)) - y\"     # evaluated elementwise over the data rows
  [least_squares.data]             # columns of equal length, usable by name in `residual`
  x = [77.6, 114.9, ...]
  y = [10.07, 14.73, ...]
  [options]                        # optional: max_iterations (500), ftol (1e-15), xtol (1e-13),
                                   # gtol (1e-13), initial_damping (1e-3),
                                   # identifiability_threshold (1e-3)
It is fitted by Levenberg-Marquardt within the variables' bounds (scaler/adder are not used:
LM scales by the Jacobian's column norms). The summary's f is the residual sum of squares,
optimality the largest cosine between the residual and a free Jacobian column, n_gev the
Jacobian evaluations, and `least_squares` adds rss, dof, residual_sd, std_errors, covariance,
sensitivities and identifiability (singular values of the column-scaled Jacobian and the poorly
determined parameter combinations).

Output in DIR:
  history.jsonl   one JSON line per iteration, appended as the run goes: iteration, x, f,
                  constraints, optimality, feasibility, step, merit, time_s, n_fev, n_gev, the
                  evaluations made (for --resume) and provenance; a truncated last line is
                  ignored on resume
  summary.json    written atomically at the end: status, x, f, optimality, feasibility, n_fev,
                  n_gev, iterations, constraints, multipliers, message, provenance
status: converged | iteration_limit | infeasible | model_failure | line_search_failure.
optimality is the scaled KKT measure at the last point with gradients (SQP also stops by
SLSQP's small-change test after a full step; it then reports the measure before that step).
A progress table goes to stderr when it is a terminal; the summary JSON is also printed on
stdout.

Exit codes: 0 converged, 3 stopped without converging (summary written), 1 error (a bad problem
file names its line and column; DIR is left as it was, plus error.txt), 2 usage. A second run
on a DIR in use is refused (DIR/.anguilla.lock).";

/// Runs the command.
///
/// # Errors
/// Exit code 3 when the run ended without converging (the summary is written); exit code 1
/// for a bad problem file, history or output directory, leaving `--out` as it was plus
/// `error.txt`.
pub fn run(args: OptimizeArgs) -> Result<(), CliError> {
    match run_in(&args.out, |out| execute(&args, out).map_err(CliError::error))? {
        Status::Converged => Ok(()),
        status => Err(CliError {
            code: EXIT_NOT_CONVERGED,
            message: format!(
                "the optimization stopped without converging: {status} (see {})",
                args.out.join("summary.json").display()
            ),
        }),
    }
}

/// Reads and checks everything before the history (the one file written as the run goes) is
/// opened, so a bad problem file leaves a finished run's files untouched.
fn execute(args: &OptimizeArgs, out: &mut RunDir) -> Result<Status, String> {
    args.common.threads().map_err(|e| e.message)?;
    let path = args.problem.display().to_string();
    let text = std::fs::read_to_string(&args.problem).map_err(|e| format!("{path}: cannot read: {e}"))?;
    let file = problem_file::read(&path, &text)?;
    let history_path = out.path().join("history.jsonl");
    let provenance = provenance(0);
    let table = stderr_is_terminal();
    match file.kind {
        Kind::Minimize(ref options) => {
            minimize(&path, &file.graph, options, args, out, &history_path, provenance, table)
        }
        Kind::LeastSquares { residual, ref options } => {
            least_squares(&path, &file, residual, options, args, out, &history_path, provenance, table)
        }
    }
}

/// Writes the history, prints the progress table and stops after `--stop-after-iterations`.
struct CliObserver {
    history: History,
    stop_after: Option<usize>,
    table: bool,
    /// Iterations against the limit (on a terminal only); the table prints above it.
    bar: ProgressBar,
}

impl CliObserver {
    /// One row of the progress table: iteration, f, (optimality, feasibility, step), (n_fev, n_gev).
    fn row(&self, k: usize, f: f64, [optimality, feasibility, step]: [f64; 3], [n_fev, n_gev]: [usize; 2]) {
        if !self.table {
            return;
        }
        let say = |line: String| {
            if self.bar.is_hidden() {
                let _ = writeln!(std::io::stderr().lock(), "{line}");
            } else {
                self.bar.println(line);
            }
        };
        if k == 0 {
            say(format!(
                "{:>5}  {:>22}  {:>10}  {:>10}  {:>10}  {:>6}  {:>6}",
                "iter", "f", "optimality", "feasibility", "step", "n_fev", "n_gev"
            ));
        }
        say(format!(
            "{k:>5}  {f:>22.15e}  {optimality:>10.3e}  {feasibility:>10.3e}  {step:>10.3e}  {n_fev:>6}  {n_gev:>6}"
        ));
        self.bar.set_position(k as u64);
    }
    fn stop(&self, k: usize) -> Control {
        match self.stop_after {
            Some(n) if k >= n => Control::Stop,
            _ => Control::Continue,
        }
    }
}

impl Observer for CliObserver {
    fn iteration(&mut self, problem: &Problem, it: &Iteration) -> Control {
        self.row(it.iteration, it.f, [it.optimality, it.feasibility, it.step], [it.n_fev, it.n_gev]);
        if self.history.iteration(problem, it) == Control::Stop {
            return Control::Stop;
        }
        self.stop(it.iteration)
    }
}

fn open_history(
    args: &OptimizeArgs,
    history_path: &Path,
    provenance: Value,
    check: &dyn Fn(&anguilla::solvers::EvaluationRecord) -> Result<(), String>,
) -> Result<(History, Vec<anguilla::solvers::EvaluationRecord>), String> {
    if args.resume {
        History::resume_with(history_path, provenance, check).map_err(|e| e.to_string())
    } else {
        History::create(history_path, provenance).map(|h| (h, Vec::new())).map_err(|e| e.to_string())
    }
}

fn write_summary(out: &mut RunDir, summary: &Value) -> Result<(), String> {
    let text = serde_json::to_string_pretty(summary).map_err(|e| format!("cannot write the summary: {e}"))?;
    out.write("summary.json", format!("{text}\n")).map_err(|e| e.message)?;
    out.commit().map_err(|e| e.message)?;
    print_line(&summary.to_string()).map_err(|e| e.message)
}

#[allow(clippy::too_many_arguments)]
fn minimize(
    path: &str,
    graph: &Graph,
    options: &SqpOptions,
    args: &OptimizeArgs,
    out: &mut RunDir,
    history_path: &Path,
    provenance: Value,
    table: bool,
) -> Result<Status, String> {
    let mut problem = Problem::from_graph(graph).map_err(|e| format!("{path}: {e}"))?;
    let (n, m) = (problem.n(), problem.m());
    let (history, records) = open_history(args, history_path, provenance.clone(), &|r| check_sizes(r, n, m, n))?;
    problem.set_replay(records);
    let bar = progress_bar(options.max_iterations as u64, "optimize");
    let mut observer = CliObserver { history, stop_after: args.stop_after_iterations, table, bar };
    let report = sqp(&mut problem, options, &mut observer);
    observer.bar.finish_and_clear();
    observer.history.finish().map_err(|e| e.to_string())?;
    let mut summary = summary_json(&problem, &report, &provenance);
    if problem.replay_diverged() {
        let warning = "the run left the recorded history (the problem or options changed); it continued from there";
        log_line(&format!("warning: {warning}"));
        summary["warnings"] = json!([warning]);
    }
    write_summary(out, &summary)?;
    Ok(report.status)
}

/// Parameter values by name (numbers for scalars, arrays for vectors) and per-element labels.
fn parameter_names(graph: &Graph, variables: &[VarId]) -> (Vec<(String, usize, bool)>, Vec<String>) {
    let mut blocks = Vec::new();
    let mut labels = Vec::new();
    for &v in variables {
        let name = graph.label(v);
        let scalar = graph.shape(v).rank() == 0;
        let n = graph.shape(v).size();
        for i in 0..n {
            labels.push(if scalar { name.clone() } else { format!("{name}[{i}]") });
        }
        blocks.push((name, n, scalar));
    }
    (blocks, labels)
}

fn x_json(blocks: &[(String, usize, bool)], x: &[f64]) -> Value {
    let mut map = Map::new();
    let mut at = 0;
    for (name, n, scalar) in blocks {
        let v = if *scalar { json!(x[at]) } else { json!(x[at..at + n]) };
        map.insert(name.clone(), v);
        at += n;
    }
    Value::Object(map)
}

#[allow(clippy::too_many_arguments)]
fn least_squares(
    path: &str,
    file: &ProblemFile,
    residual: VarId,
    options: &LmOptions,
    args: &OptimizeArgs,
    out: &mut RunDir,
    history_path: &Path,
    provenance: Value,
    table: bool,
) -> Result<Status, String> {
    let g = &file.graph;
    let mut model = GraphResiduals::new(g, residual, &file.variables).map_err(|e| format!("{path}: {e}"))?;
    let (mut start, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new());
    for dv in g.design_variables() {
        let default = g.input_default(dv.var).map(|a| a.data.clone()).unwrap_or_default();
        start.extend(default);
        lower.extend(&dv.lower);
        upper.extend(&dv.upper);
    }
    let (blocks, labels) = parameter_names(g, &file.variables);
    let (n, m) = (start.len(), anguilla::solvers::Residuals::n_residuals(&model));
    let (history, records) = open_history(args, history_path, provenance.clone(), &|r| check_sizes(r, n, m, 0))?;
    let (mut recording, log) = RecordingResiduals::new(&mut model);
    log.set_replay(records);
    let bar = progress_bar(options.max_iterations as u64, "optimize");
    let mut observer = CliObserver { history, stop_after: args.stop_after_iterations, table, bar };
    let mut failure = None;
    let mut lm_observer = |it: &LmIteration| {
        observer.row(it.iteration, it.rss, [it.orthogonality, 0.0, it.step], [it.n_fev, it.n_jev]);
        let replayed = log.live_pending() == 0;
        let line = lm_iteration_json(x_json(&blocks, &it.x), it, &log.take(), observer.history.provenance());
        if let Err(e) = observer.history.record_line(it.iteration, replayed, &line) {
            failure.get_or_insert(e);
            return Control::Stop;
        }
        observer.stop(it.iteration)
    };
    let report = levenberg_marquardt(&mut recording, &start, &lower, &upper, options, &mut lm_observer);
    observer.bar.finish_and_clear();
    let report = report.map_err(|e| format!("{path}: {e}"))?;
    if let Some(e) = failure {
        return Err(e.to_string());
    }
    observer.history.finish().map_err(|e| e.to_string())?;
    write_summary(out, &lm_summary_json(x_json(&blocks, &report.x), &labels, &report, &provenance))?;
    Ok(report.status)
}
