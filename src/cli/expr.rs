//! `anguilla expr`: evaluates a text expression at a point and prints its value, its gradient
//! (reverse mode) and optionally its Hessian (forward mode over the reverse-mode gradient) as
//! JSON.

use super::{CliError, print_line};
use anguilla::graph::{
    Array, EvalError, EvalErrorKind, Graph, GraphError, JacobianProgram, Mode, Program, VarId, derivative,
};
use anguilla::ops::{ParsedExpression, is_variable_name, parse_expression};
use clap::Args;
use serde::Serialize;
use serde::ser::{SerializeMap, Serializer};

/// Arguments of `anguilla expr`.
#[derive(Debug, Args)]
#[command(after_long_help = GRAMMAR)]
pub struct ExprArgs {
    /// The expression, for example "x^2 + sin(y)" (grammar below with --help).
    #[arg(value_name = "EXPR", allow_hyphen_values = true)]
    pub expression: String,
    /// Values of the variables, NAME=VALUE, comma-separated; may be repeated. A variable given
    /// here but not used in EXPR gets gradient (and Hessian) 0.
    #[arg(long = "at", value_name = "NAME=VALUE[,...]")]
    pub at: Vec<String>,
    /// Also print the Hessian ("hessian": {"x": {"x": …, "y": …}, …}).
    #[arg(long)]
    pub hessian: bool,
    /// `--threads`.
    #[command(flatten)]
    pub common: super::run_dir::CommonArgs,
}

const GRAMMAR: &str = "\
Output: {\"value\": v, \"gradient\": {\"x\": ...}, \"hessian\": {\"x\": {\"x\": ..., \"y\": ...}, ...}} with
variables in the order of --at (\"hessian\" only with --hessian).

Grammar, lowest precedence first:
  + -          left associative
  * /          left associative
  unary -
  ^            right associative, binds tighter than unary minus: -x^2 = -(x^2), 2^3^2 = 2^9
Numbers 2, 2.5, 1e-3, 2.5E2; names [a-zA-Z_][a-zA-Z0-9_]*; parentheses.
A number exponent (x^2, x^-2, (-2)^3, pow(x, 2)) is a fixed power, integer powers accept negative
bases; any other exponent needs a positive base.
Functions: sin cos tan exp log sqrt abs tanh atan atan2(y, x) pow(x, y) smooth_max(a, b, k)
smooth_min(a, b, k) (k the smoothing parameter).

A non-finite value or derivative (log of a negative, division by zero, sqrt of a negative, the
derivative of |x| at 0) is an error: exit 1 with the column of the operation at fault.";

/// Which program failed, for the wording of errors in derivative nodes.
#[derive(Copy, Clone)]
enum Stage {
    Gradient,
    Hessian,
}

/// Parses the expression, evaluates value, gradient and (with `--hessian`) Hessian, and prints
/// them as one JSON object.
///
/// # Errors
/// Exit code 1 for malformed `--at`, a malformed expression, an unknown variable, and any
/// non-finite value or derivative, with the column of the operation at fault.
pub fn run(args: ExprArgs) -> Result<(), CliError> {
    args.common.threads()?;
    let point = parse_point(&args.at)?;
    let mut g = Graph::new();
    let inputs: Vec<VarId> = point.iter().map(|(name, value)| g.input_with(name, Array::scalar(*value))).collect();

    let mut unknown = false;
    let parsed = parse_expression(&mut g, &args.expression, &mut |_, name| {
        let found = point.iter().position(|(n, _)| n == name).map(|k| inputs[k]);
        unknown = found.is_none();
        found
    })
    .map_err(|e| {
        let hint = if unknown { " (give its value with --at NAME=VALUE)" } else { "" };
        CliError::error(format!("{e}{hint}"))
    })?;

    let gradient =
        derivative(&mut g, parsed.value, &inputs).map_err(|e| graph_failure(&g, &parsed, e, Stage::Gradient))?;
    let mut outputs = vec![parsed.value];
    outputs.extend(&gradient);
    let mut program = Program::compile(&g, &outputs).map_err(|e| graph_failure(&g, &parsed, e, Stage::Gradient))?;
    program.run().map_err(|e| eval_failure(&g, &parsed, &e, Stage::Gradient))?;
    let read = |v: VarId| program.get(v).map(|x| x[0]).map_err(|e| eval_failure(&g, &parsed, &e, Stage::Gradient));
    let value = finite("the value", read(parsed.value)?)?;
    let mut grad = Vec::with_capacity(point.len());
    for ((name, _), &d) in point.iter().zip(&gradient) {
        grad.push((name.clone(), finite(&format!("d/d{name}"), read(d)?)?));
    }

    let hessian = if args.hessian {
        let mut jacobian = JacobianProgram::new(&g, &gradient, &inputs, Mode::Forward)
            .map_err(|e| graph_failure(&g, &parsed, e, Stage::Hessian))?;
        let h = jacobian.evaluate().map_err(|e| eval_failure(&g, &parsed, &e, Stage::Hessian))?;
        let mut rows = Vec::with_capacity(point.len());
        for (i, (row_name, _)) in point.iter().enumerate() {
            let mut row = Vec::with_capacity(point.len());
            for (j, (col_name, _)) in point.iter().enumerate() {
                row.push((col_name.clone(), finite(&format!("d2/d{row_name}d{col_name}"), h.get(i, j))?));
            }
            rows.push((row_name.clone(), Named(row)));
        }
        Some(Named(rows))
    } else {
        None
    };

    let output = Output { value, gradient: Named(grad), hessian };
    let line = serde_json::to_string(&output).map_err(|e| CliError::error(format!("cannot write the JSON: {e}")))?;
    print_line(&line)
}

/// Reads `--at` values: `NAME=VALUE` entries, comma-separated, in order, each name once.
fn parse_point(args: &[String]) -> Result<Vec<(String, f64)>, CliError> {
    let mut point: Vec<(String, f64)> = Vec::new();
    for arg in args {
        for entry in arg.split(',').map(str::trim) {
            if entry.is_empty() {
                return Err(CliError::error(format!("--at: empty entry in '{arg}' (expected NAME=VALUE[,...])")));
            }
            let Some((name, text)) = entry.split_once('=').map(|(n, v)| (n.trim(), v.trim())) else {
                return Err(CliError::error(format!("--at: '{entry}' is not NAME=VALUE")));
            };
            if !is_variable_name(name) {
                return Err(CliError::error(format!(
                    "--at: '{name}' is not a variable name ([a-zA-Z_][a-zA-Z0-9_]*, not a function name)"
                )));
            }
            let value: f64 =
                text.parse().map_err(|_| CliError::error(format!("--at: {name}: '{text}' is not a number")))?;
            if !value.is_finite() {
                return Err(CliError::error(format!("--at: {name}: {text} is not a finite number")));
            }
            if point.iter().any(|(n, _)| n == name) {
                return Err(CliError::error(format!("--at: {name} is given more than once")));
            }
            point.push((name.to_string(), value));
        }
    }
    Ok(point)
}

/// A graph error as a CLI error; evaluation failures (of constant parts, at compile time) get
/// their column.
fn graph_failure(g: &Graph, parsed: &ParsedExpression, e: GraphError, stage: Stage) -> CliError {
    match e {
        GraphError::Eval(e) => eval_failure(g, parsed, &e, stage),
        other => CliError::error(other.to_string()),
    }
}

/// An evaluation failure as a CLI error with the column of the operation at fault (for a
/// derivative node: of the primal operation it differentiates).
fn eval_failure(g: &Graph, parsed: &ParsedExpression, e: &EvalError, stage: Stage) -> CliError {
    let Some(context) = &e.context else { return CliError::error(e.message.clone()) };
    // `column_of` knows every node the parser or the derivative transforms added; column 1
    // (the whole expression) only for an operation it cannot trace.
    let column = parsed.column_of(g, context).unwrap_or(1);
    let what = match (&context.origin, stage) {
        (None, _) => context.op.to_string(),
        (Some(root), Stage::Gradient) => format!("derivative of {} ({})", root.op, context.op),
        (Some(root), Stage::Hessian) => format!("second derivative of {} ({})", root.op, context.op),
    };
    let kind = if e.kind == EvalErrorKind::NonFinite { "not finite: " } else { "" };
    CliError::error(format!("column {column}: {what}: {kind}{}", e.message))
}

/// `x` itself when finite; JSON output never carries NaN or infinity.
fn finite(what: &str, x: f64) -> Result<f64, CliError> {
    if x.is_finite() { Ok(x) } else { Err(CliError::error(format!("{what} is not finite ({x})"))) }
}

/// The JSON object printed.
#[derive(Serialize)]
struct Output {
    value: f64,
    gradient: Named<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hessian: Option<Named<Named<f64>>>,
}

/// A JSON object whose keys keep their order (the order of `--at`).
struct Named<T>(Vec<(String, T)>);

impl<T: Serialize> Serialize for Named<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}
