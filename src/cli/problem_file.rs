//! Problem files of `anguilla optimize` (TOML, CLI.md's schema plus a `[least_squares]`
//! extension), read with their source spans so every complaint names the file, line and column,
//! and turned into a graph with marked design variables, objective and constraints.

use anguilla::graph::{Array, Bounds, Graph, VarId};
use anguilla::ops::{is_variable_name, parse_expression};
use anguilla::solvers::{LmOptions, SqpOptions};
use serde::Deserialize;
use serde::de::{Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt;
use std::ops::Range;
use toml::Spanned;

/// A map that keeps the file's order (variables flatten in declaration order).
struct Ordered<V>(Vec<(String, V)>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Ordered<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for Visit<V> {
            type Value = Ordered<V>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a table")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut entries = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, V>()? {
                    entries.push((k, v));
                }
                Ok(Ordered(entries))
            }
        }
        d.deserialize_map(Visit(std::marker::PhantomData))
    }
}

/// One number or a list of them.
#[derive(Clone)]
enum Numbers {
    One(f64),
    Many(Vec<f64>),
}

impl<'de> Deserialize<'de> for Numbers {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> Visitor<'de> for Visit {
            type Value = Numbers;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number or an array of numbers")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Numbers, E> {
                Ok(Numbers::One(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Numbers, E> {
                Ok(Numbers::One(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Numbers, E> {
                Ok(Numbers::One(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Numbers, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(Numbers::Many(v))
            }
        }
        d.deserialize_any(Visit)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSchema {
    variables: Spanned<Ordered<Spanned<VariableEntry>>>,
    objective: Option<Spanned<ObjectiveEntry>>,
    #[serde(default)]
    constraints: Vec<Spanned<ConstraintEntry>>,
    options: Option<Spanned<OptionsEntry>>,
    least_squares: Option<Spanned<LeastSquaresEntry>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VariableEntry {
    start: Spanned<Numbers>,
    lower: Option<Spanned<Numbers>>,
    upper: Option<Spanned<Numbers>>,
    scaler: Option<Spanned<Numbers>>,
    adder: Option<Spanned<Numbers>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectiveEntry {
    expr: Spanned<String>,
    scaler: Option<Spanned<f64>>,
    adder: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConstraintEntry {
    expr: Spanned<String>,
    name: Option<Spanned<String>>,
    equals: Option<Spanned<Numbers>>,
    lower: Option<Spanned<Numbers>>,
    upper: Option<Spanned<Numbers>>,
    scaler: Option<Spanned<Numbers>>,
    adder: Option<Spanned<Numbers>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LeastSquaresEntry {
    residual: Spanned<String>,
    data: Spanned<Ordered<Spanned<Vec<f64>>>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct OptionsEntry {
    max_iterations: Option<Spanned<usize>>,
    optimality_tol: Option<Spanned<f64>>,
    feasibility_tol: Option<Spanned<f64>>,
    max_line_search_steps: Option<Spanned<usize>>,
    elastic_weight: Option<Spanned<f64>>,
    max_elastic_weight: Option<Spanned<f64>>,
    second_order_correction: Option<Spanned<bool>>,
    objective_change_tol: Option<Spanned<f64>>,
    ftol: Option<Spanned<f64>>,
    xtol: Option<Spanned<f64>>,
    gtol: Option<Spanned<f64>>,
    initial_damping: Option<Spanned<f64>>,
    identifiability_threshold: Option<Spanned<f64>>,
}

/// What kind of run a problem file asks for.
pub enum Kind {
    /// Minimize the objective subject to the constraints (SQP).
    Minimize(SqpOptions),
    /// Fit the parameters to data (Levenberg–Marquardt).
    LeastSquares {
        /// The residual vector.
        residual: VarId,
        /// LM options.
        options: LmOptions,
    },
}

/// A problem file read into a graph.
pub struct ProblemFile {
    /// The graph: design variables (starting at their defaults, with bounds and scaling),
    /// objective and constraints marked (for a least-squares file, design variables only).
    pub graph: Graph,
    /// The design variables, in file order.
    pub variables: Vec<VarId>,
    /// Minimization or least squares, with options.
    pub kind: Kind,
}

/// Where in the file something is: converts byte spans to `file:line:column` messages.
struct Source<'a> {
    path: &'a str,
    text: &'a str,
}

impl Source<'_> {
    fn at(&self, offset: usize, message: impl fmt::Display) -> String {
        let offset = offset.min(self.text.len());
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let column = before.rfind('\n').map_or(before, |k| &before[k + 1..]).chars().count() + 1;
        format!("{}:{line}:{column}: {message}", self.path)
    }
    fn span(&self, span: &Range<usize>, message: impl fmt::Display) -> String {
        self.at(span.start, message)
    }
    /// The byte offset of the first character inside a string literal starting at `start`.
    fn string_body(&self, start: usize) -> usize {
        let rest = &self.text[start.min(self.text.len())..];
        if rest.starts_with("\"\"\"") || rest.starts_with("'''") { start + 3 } else { start + 1 }
    }
    /// The offset of character `column` (1-based) of the string literal at `start`.
    fn in_string(&self, start: usize, column: usize) -> usize {
        let body = self.string_body(start);
        let chars = self.text[body.min(self.text.len())..].char_indices().nth(column.saturating_sub(1));
        chars.map_or(body, |(k, _)| body + k)
    }
}

/// Expands `value` (one number, or `n`) to `n` values.
fn expand(src: &Source<'_>, value: &Spanned<Numbers>, n: usize, what: &str) -> Result<Vec<f64>, String> {
    match value.get_ref() {
        Numbers::One(v) => Ok(vec![*v; n]),
        Numbers::Many(v) if v.len() == n => Ok(v.clone()),
        Numbers::Many(v) => Err(src.span(&value.span(), format!("{what} has {} values for {n} elements", v.len()))),
    }
}

fn check_finite(src: &Source<'_>, value: &Spanned<Numbers>, values: &[f64], what: &str) -> Result<(), String> {
    match values.iter().find(|v| v.is_nan()) {
        Some(_) => Err(src.span(&value.span(), format!("{what} is not a number"))),
        None => Ok(()),
    }
}

/// Reads and checks the problem file at `path` (its text in `text`) and builds its graph.
///
/// # Errors
/// A one-line message `path:line:column: what` for TOML syntax errors, unknown keys, missing
/// or ill-typed fields, bad names, lower > upper, lengths that do not match, unparsable
/// expressions and unknown variables (at the column inside the expression).
pub fn read(path: &str, text: &str) -> Result<ProblemFile, String> {
    let src = Source { path, text };
    let file: FileSchema = toml::from_str(text).map_err(|e| match e.span() {
        Some(span) => src.span(&span, e.message().trim()),
        None => format!("{path}: {}", e.message().trim()),
    })?;
    let mut g = Graph::new();
    let mut variables = Vec::new();
    let mut names: Vec<String> = Vec::new();
    if file.variables.get_ref().0.is_empty() {
        return Err(src.span(&file.variables.span(), "[variables] declares no variable"));
    }
    for (name, entry) in &file.variables.get_ref().0 {
        let at = entry.span();
        if !is_variable_name(name) {
            return Err(
                src.span(&at, format!("'{name}' is not a variable name ([a-zA-Z_][a-zA-Z0-9_]*, not a function name)"))
            );
        }
        let e = entry.get_ref();
        let (start, scalar) = match e.start.get_ref() {
            Numbers::One(v) => (vec![*v], true),
            Numbers::Many(v) if !v.is_empty() => (v.clone(), false),
            Numbers::Many(_) => return Err(src.span(&e.start.span(), format!("{name}: start is empty"))),
        };
        let n = start.len();
        if let Some(bad) = start.iter().find(|v| !v.is_finite()) {
            return Err(src.span(&e.start.span(), format!("{name}: start value {bad} is not finite")));
        }
        let field = |v: &Option<Spanned<Numbers>>, what: &str, default: f64| -> Result<Vec<f64>, String> {
            match v {
                Some(v) => {
                    let values = expand(&src, v, n, &format!("{name}: {what}"))?;
                    check_finite(&src, v, &values, &format!("{name}: {what}"))?;
                    Ok(values)
                }
                None => Ok(vec![default; n]),
            }
        };
        let lower = field(&e.lower, "lower", f64::NEG_INFINITY)?;
        let upper = field(&e.upper, "upper", f64::INFINITY)?;
        let scaler = field(&e.scaler, "scaler", 1.0)?;
        let adder = field(&e.adder, "adder", 0.0)?;
        for i in 0..n {
            let label = if scalar { name.clone() } else { format!("{name}[{i}]") };
            if lower[i] > upper[i] {
                let span = e.lower.as_ref().map_or(at.clone(), Spanned::span);
                return Err(
                    src.span(&span, format!("{label}: lower bound {} exceeds upper bound {}", lower[i], upper[i]))
                );
            }
            if scaler[i] == 0.0 || !scaler[i].is_finite() || !adder[i].is_finite() {
                let span = e.scaler.as_ref().or(e.adder.as_ref()).map_or(at.clone(), Spanned::span);
                return Err(src.span(&span, format!("{label}: scaler must be finite and nonzero, adder finite")));
            }
        }
        let value = if scalar { Array::scalar(start[0]) } else { Array::vector(start) };
        let v = g.input_with(name, value);
        let bounds = Bounds { lower, upper, scaler, adder };
        g.mark_design_variable(v, bounds).map_err(|err| src.span(&at, err))?;
        variables.push(v);
        names.push(name.clone());
    }

    let mut data: Vec<(String, VarId)> = Vec::new();
    let kind = match (&file.least_squares, &file.objective) {
        (Some(_), Some(obj)) => {
            return Err(src.span(&obj.span(), "a file has either [objective] or [least_squares], not both"));
        }
        (None, None) => return Err(format!("{path}: the file has neither [objective] nor [least_squares]")),
        (Some(ls), None) => {
            if let Some(c) = file.constraints.first() {
                return Err(src.span(&c.span(), "[least_squares] problems take no [[constraints]] (bounds only)"));
            }
            let ls = ls.get_ref();
            let mut rows = None;
            for (col, values) in &ls.data.get_ref().0 {
                if !is_variable_name(col) {
                    return Err(src.span(&values.span(), format!("'{col}' is not a column name")));
                }
                if names.contains(col) {
                    return Err(src.span(&values.span(), format!("data column '{col}' has the name of a variable")));
                }
                let m = values.get_ref().len();
                match rows {
                    None => rows = Some(m),
                    Some(r) if r != m => {
                        return Err(src.span(&values.span(), format!("column '{col}' has {m} rows, the first has {r}")));
                    }
                    Some(_) => {}
                }
                if m == 0 {
                    return Err(src.span(&values.span(), format!("column '{col}' is empty")));
                }
                if values.get_ref().iter().any(|v| !v.is_finite()) {
                    return Err(src.span(&values.span(), format!("column '{col}' holds a non-finite value")));
                }
                data.push((col.clone(), g.constant(Array::vector(values.get_ref().clone()))));
            }
            let residual = expression(&src, &mut g, &ls.residual, &variables, &names, &data)?;
            let options = lm_options(&src, file.options.as_ref())?;
            Kind::LeastSquares { residual, options }
        }
        (None, Some(obj)) => {
            let o = obj.get_ref();
            let f = expression(&src, &mut g, &o.expr, &variables, &names, &data)?;
            if g.shape(f).size() != 1 {
                return Err(src.span(
                    &o.expr.span(),
                    format!("the objective must be one number, this expression has shape {}", g.shape(f)),
                ));
            }
            let scaler = o.scaler.as_ref().map_or(1.0, |s| *s.get_ref());
            g.mark_objective(f, scaler, o.adder.unwrap_or(0.0))
                .map_err(|e| src.span(&o.scaler.as_ref().map_or(obj.span(), Spanned::span), e))?;
            for (k, c) in file.constraints.iter().enumerate() {
                constraint(&src, &mut g, k, c, &variables, &names)?;
            }
            Kind::Minimize(sqp_options(&src, file.options.as_ref())?)
        }
    };
    Ok(ProblemFile { graph: g, variables, kind })
}

/// Parses `text` into `g`, with the variables and data columns as its names.
fn expression(
    src: &Source<'_>,
    g: &mut Graph,
    text: &Spanned<String>,
    variables: &[VarId],
    names: &[String],
    data: &[(String, VarId)],
) -> Result<VarId, String> {
    let parsed = parse_expression(g, text.get_ref(), &mut |_, name| {
        names
            .iter()
            .position(|n| n == name)
            .map(|k| variables[k])
            .or_else(|| data.iter().find(|(n, _)| n == name).map(|(_, v)| *v))
    })
    .map_err(|e| src.at(src.in_string(text.span().start, e.column), &e.message))?;
    Ok(parsed.value)
}

fn constraint(
    src: &Source<'_>,
    g: &mut Graph,
    k: usize,
    c: &Spanned<ConstraintEntry>,
    variables: &[VarId],
    names: &[String],
) -> Result<(), String> {
    let e = c.get_ref();
    let v = expression(src, g, &e.expr, variables, names, &[])?;
    let n = g.shape(v).size();
    let name = match &e.name {
        Some(name) => name.get_ref().clone(),
        None => format!("c{}", k + 1),
    };
    let (lower, upper) = match (&e.equals, &e.lower, &e.upper) {
        (Some(eq), None, None) => {
            let v = expand(src, eq, n, &format!("{name}: equals"))?;
            check_finite(src, eq, &v, &format!("{name}: equals"))?;
            if v.iter().any(|x| x.is_infinite()) {
                return Err(src.span(&eq.span(), format!("{name}: equals must be finite")));
            }
            (v.clone(), v)
        }
        (Some(eq), _, _) => {
            return Err(src.span(&eq.span(), format!("{name}: give either equals or lower/upper, not both")));
        }
        (None, None, None) => {
            return Err(src.span(&c.span(), format!("{name}: a constraint needs equals, lower or upper")));
        }
        (None, lo, hi) => {
            let get = |b: &Option<Spanned<Numbers>>, what: &str, default: f64| -> Result<Vec<f64>, String> {
                match b {
                    Some(b) => {
                        let v = expand(src, b, n, &format!("{name}: {what}"))?;
                        check_finite(src, b, &v, &format!("{name}: {what}"))?;
                        Ok(v)
                    }
                    None => Ok(vec![default; n]),
                }
            };
            (get(lo, "lower", f64::NEG_INFINITY)?, get(hi, "upper", f64::INFINITY)?)
        }
    };
    for i in 0..n {
        let label = if n == 1 { name.clone() } else { format!("{name}[{i}]") };
        if lower[i] > upper[i] {
            let span = e.lower.as_ref().map_or(c.span(), Spanned::span);
            return Err(src.span(&span, format!("{label}: lower bound {} exceeds upper bound {}", lower[i], upper[i])));
        }
        if lower[i].is_infinite() && upper[i].is_infinite() {
            return Err(src.span(&c.span(), format!("{label}: a constraint needs a finite lower or upper bound")));
        }
    }
    let scaler = match &e.scaler {
        Some(s) => expand(src, s, n, &format!("{name}: scaler"))?,
        None => vec![1.0; n],
    };
    let adder = match &e.adder {
        Some(a) => expand(src, a, n, &format!("{name}: adder"))?,
        None => vec![0.0; n],
    };
    // A constraint that is a design variable itself (`expr = "x"`) needs its own node, so the
    // marks on the variable and on the constraint stay apart.
    let v =
        if g.is_input(v) { anguilla::ops::shift(g, v, 0.0).map_err(|err| src.span(&e.expr.span(), err))? } else { v };
    g.set_name(v, &name);
    g.mark_constraint(v, Bounds { lower, upper, scaler, adder }).map_err(|err| src.span(&c.span(), err))
}

/// Options that belong to the other kind of run are refused, naming them.
fn refuse<T>(src: &Source<'_>, field: &Option<Spanned<T>>, key: &str, kind: &str) -> Result<(), String> {
    match field {
        Some(f) => Err(src.span(&f.span(), format!("[options] {key} does not apply to {kind} problems"))),
        None => Ok(()),
    }
}

fn positive(src: &Source<'_>, v: &Spanned<f64>, key: &str) -> Result<f64, String> {
    let x = *v.get_ref();
    if x > 0.0 && x.is_finite() {
        Ok(x)
    } else {
        Err(src.span(&v.span(), format!("{key} must be positive and finite")))
    }
}

fn sqp_options(src: &Source<'_>, o: Option<&Spanned<OptionsEntry>>) -> Result<SqpOptions, String> {
    let mut out = SqpOptions::default();
    let Some(o) = o else { return Ok(out) };
    let o = o.get_ref();
    for (f, k) in [(&o.ftol, "ftol"), (&o.xtol, "xtol"), (&o.gtol, "gtol"), (&o.initial_damping, "initial_damping")] {
        refuse(src, f, k, "[objective]")?;
    }
    refuse(src, &o.identifiability_threshold, "identifiability_threshold", "[objective]")?;
    if let Some(v) = &o.max_iterations {
        out.max_iterations = *v.get_ref();
    }
    if let Some(v) = &o.max_line_search_steps {
        out.max_line_search_steps = (*v.get_ref()).max(1);
    }
    if let Some(v) = &o.optimality_tol {
        out.optimality_tol = positive(src, v, "optimality_tol")?;
    }
    if let Some(v) = &o.feasibility_tol {
        out.feasibility_tol = positive(src, v, "feasibility_tol")?;
    }
    if let Some(v) = &o.elastic_weight {
        out.elastic_weight = positive(src, v, "elastic_weight")?;
    }
    if let Some(v) = &o.max_elastic_weight {
        out.max_elastic_weight = positive(src, v, "max_elastic_weight")?;
    }
    if let Some(v) = &o.second_order_correction {
        out.second_order_correction = *v.get_ref();
    }
    if let Some(v) = &o.objective_change_tol {
        let x = *v.get_ref();
        if !(0.0..f64::INFINITY).contains(&x) {
            return Err(src.span(&v.span(), "objective_change_tol must be finite and not negative"));
        }
        out.objective_change_tol = x;
    }
    Ok(out)
}

fn lm_options(src: &Source<'_>, o: Option<&Spanned<OptionsEntry>>) -> Result<LmOptions, String> {
    let mut out = LmOptions::default();
    let Some(o) = o else { return Ok(out) };
    let o = o.get_ref();
    for (f, k) in [
        (&o.optimality_tol, "optimality_tol"),
        (&o.feasibility_tol, "feasibility_tol"),
        (&o.elastic_weight, "elastic_weight"),
        (&o.max_elastic_weight, "max_elastic_weight"),
        (&o.objective_change_tol, "objective_change_tol"),
    ] {
        refuse(src, f, k, "[least_squares]")?;
    }
    refuse(src, &o.max_line_search_steps, "max_line_search_steps", "[least_squares]")?;
    refuse(src, &o.second_order_correction, "second_order_correction", "[least_squares]")?;
    if let Some(v) = &o.max_iterations {
        out.max_iterations = *v.get_ref();
    }
    if let Some(v) = &o.ftol {
        out.ftol = positive(src, v, "ftol")?;
    }
    if let Some(v) = &o.xtol {
        out.xtol = positive(src, v, "xtol")?;
    }
    if let Some(v) = &o.gtol {
        out.gtol = positive(src, v, "gtol")?;
    }
    if let Some(v) = &o.initial_damping {
        out.initial_damping = positive(src, v, "initial_damping")?;
    }
    if let Some(v) = &o.identifiability_threshold {
        out.identifiability_threshold = positive(src, v, "identifiability_threshold")?;
    }
    Ok(out)
}
