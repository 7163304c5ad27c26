//! Optimization problems: a model with its bounds and affine scaling, and the bookkeeping every
//! optimizer needs — caching by design point (bitwise), evaluation counts, the records a
//! history stores, and hot-start replay of recorded evaluations.
//!
//! Scaling follows the graph marks: `x_s = (x + adder) · scaler`, likewise `f_s` and `c_s`.
//! Optimizers see only scaled quantities; bounds, the start and reported results are in model
//! units. A negative scaler swaps the roles of the lower and upper bound.

use super::error::OptimizeError;
use super::functions::{ClosureFunctions, Functions, GraphFunctions, PrepareFn};
use super::spec::{
    ConstraintSpec, EvaluationKind, EvaluationRecord, Gradients, Outcome, ProblemSpec, ScaledGradients, ScaledValues,
    Values, VariableSpec,
};
use anguilla_graph::{EvalError, Graph, VarId};
use std::collections::VecDeque;
use std::ops::Range;

struct CacheEntry {
    bits: Vec<u64>,
    values: Option<Result<Values, EvalError>>,
    gradients: Option<Result<Gradients, EvalError>>,
}

/// How many recent design points keep their evaluations (an SQP revisits only the last few).
const CACHE_POINTS: usize = 8;

/// An optimization problem: the model, its bounds and scaling, and the bookkeeping every
/// optimizer needs (cache, counts, records for the history, replay for hot starts).
pub struct Problem {
    spec: ProblemSpec,
    functions: Box<dyn Functions>,
    blocks: Vec<Range<usize>>,
    constraint_blocks: Vec<Range<usize>>,
    x_scaler: Vec<f64>,
    x_adder: Vec<f64>,
    c_scaler: Vec<f64>,
    c_adder: Vec<f64>,
    x_lower: Vec<f64>,
    x_upper: Vec<f64>,
    c_lower: Vec<f64>,
    c_upper: Vec<f64>,
    start: Vec<f64>,
    cache: VecDeque<CacheEntry>,
    n_fev: usize,
    n_gev: usize,
    n_fev_replayed: usize,
    n_gev_replayed: usize,
    replay: VecDeque<EvaluationRecord>,
    replay_diverged: bool,
    log: Vec<EvaluationRecord>,
    live_since_take: usize,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("n_variables", &self.n())
            .field("n_constraints", &self.m())
            .field("n_fev", &self.n_fev)
            .field("n_gev", &self.n_gev)
            .finish()
    }
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// The scaled interval of `[lower, upper]` under `(v + adder) · scaler`.
fn scaled_interval(lower: f64, upper: f64, scaler: f64, adder: f64) -> (f64, f64) {
    let a = (lower + adder) * scaler;
    let b = (upper + adder) * scaler;
    if scaler > 0.0 { (a, b) } else { (b, a) }
}

impl Problem {
    /// A problem from a specification and the functions evaluating it.
    ///
    /// # Errors
    /// [`OptimizeError::InvalidProblem`] when a field has the wrong length, a lower bound
    /// exceeds its upper bound, a scaler is zero or not finite, a start value is not finite, or
    /// a constraint element has no finite bound.
    pub fn new(spec: ProblemSpec, functions: Box<dyn Functions>) -> Result<Problem, OptimizeError> {
        let invalid = |m: String| Err(OptimizeError::InvalidProblem(m));
        if spec.variables.is_empty() {
            return invalid("the problem has no design variables".into());
        }
        if spec.objective_scaler == 0.0 || !spec.objective_scaler.is_finite() || !spec.objective_adder.is_finite() {
            return invalid(format!("{}: objective scaler must be finite and nonzero", spec.objective));
        }
        let mut blocks = Vec::new();
        let (mut x_scaler, mut x_adder, mut x_lower, mut x_upper, mut start) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for v in &spec.variables {
            let n = v.start.len();
            if n == 0 || v.shape.iter().product::<usize>() != n {
                return invalid(format!("{}: shape {:?} does not match {} start values", v.name, v.shape, n));
            }
            for (field, len) in [
                ("lower", v.lower.len()),
                ("upper", v.upper.len()),
                ("scaler", v.scaler.len()),
                ("adder", v.adder.len()),
            ] {
                if len != n {
                    return invalid(format!("{}: {field} has {len} values for {n} elements", v.name));
                }
            }
            for i in 0..n {
                let at = if n == 1 && v.shape.is_empty() { v.name.clone() } else { format!("{}[{i}]", v.name) };
                if !v.start[i].is_finite() {
                    return invalid(format!("{at}: start value {} is not finite", v.start[i]));
                }
                if v.lower[i].is_nan() || v.upper[i].is_nan() || v.lower[i] > v.upper[i] {
                    return invalid(format!("{at}: lower bound {} exceeds upper bound {}", v.lower[i], v.upper[i]));
                }
                if v.lower[i] == f64::INFINITY || v.upper[i] == f64::NEG_INFINITY {
                    return invalid(format!("{at}: bounds [{}, {}] admit no value", v.lower[i], v.upper[i]));
                }
                if v.scaler[i] == 0.0 || !v.scaler[i].is_finite() || !v.adder[i].is_finite() {
                    return invalid(format!("{at}: scaler must be finite and nonzero, adder finite"));
                }
            }
            blocks.push(start.len()..start.len() + n);
            start.extend_from_slice(&v.start);
            x_lower.extend_from_slice(&v.lower);
            x_upper.extend_from_slice(&v.upper);
            x_scaler.extend_from_slice(&v.scaler);
            x_adder.extend_from_slice(&v.adder);
        }
        let mut constraint_blocks = Vec::new();
        let (mut c_scaler, mut c_adder, mut c_lower, mut c_upper) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for c in &spec.constraints {
            let n = c.lower.len();
            for (field, len) in [("upper", c.upper.len()), ("scaler", c.scaler.len()), ("adder", c.adder.len())] {
                if len != n {
                    return invalid(format!("{}: {field} has {len} values for {n} elements", c.name));
                }
            }
            for i in 0..n {
                let at = if n == 1 { c.name.clone() } else { format!("{}[{i}]", c.name) };
                if c.lower[i].is_nan() || c.upper[i].is_nan() || c.lower[i] > c.upper[i] {
                    return invalid(format!("{at}: lower bound {} exceeds upper bound {}", c.lower[i], c.upper[i]));
                }
                if c.lower[i].is_infinite() && c.upper[i].is_infinite() {
                    return invalid(format!("{at}: a constraint needs a finite lower or upper bound"));
                }
                if c.scaler[i] == 0.0 || !c.scaler[i].is_finite() || !c.adder[i].is_finite() {
                    return invalid(format!("{at}: scaler must be finite and nonzero, adder finite"));
                }
            }
            constraint_blocks.push(c_lower.len()..c_lower.len() + n);
            c_lower.extend_from_slice(&c.lower);
            c_upper.extend_from_slice(&c.upper);
            c_scaler.extend_from_slice(&c.scaler);
            c_adder.extend_from_slice(&c.adder);
        }
        Ok(Problem {
            spec,
            functions,
            blocks,
            constraint_blocks,
            x_scaler,
            x_adder,
            c_scaler,
            c_adder,
            x_lower,
            x_upper,
            c_lower,
            c_upper,
            start,
            cache: VecDeque::new(),
            n_fev: 0,
            n_gev: 0,
            n_fev_replayed: 0,
            n_gev_replayed: 0,
            replay: VecDeque::new(),
            replay_diverged: false,
            log: Vec::new(),
            live_since_take: 0,
        })
    }

    /// A problem from plain closures: `values(x)` returns the objective and constraints,
    /// `gradients(x)` the objective gradient and the row-major constraint Jacobian.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn from_closures<F, G>(spec: ProblemSpec, values: F, gradients: G) -> Result<Problem, OptimizeError>
    where
        F: FnMut(&[f64]) -> Result<Values, EvalError> + 'static,
        G: FnMut(&[f64]) -> Result<Gradients, EvalError> + 'static,
    {
        Self::new(spec, Box::new(ClosureFunctions { values, gradients }))
    }

    /// A problem from a graph's marks: its design variables (bounds, scaler, adder; starting
    /// from their input defaults), its objective and its constraints. Values run through one
    /// compiled [`Program`](anguilla_graph::Program); the objective gradient and constraint
    /// Jacobian through one [`JacobianProgram`](anguilla_graph::JacobianProgram) in whichever
    /// direction needs fewer runs.
    ///
    /// Implicit operations keep their warm starts between evaluations. A resumed run starts
    /// them afresh, so it then matches an uninterrupted run to the solvers' tolerances; for
    /// bitwise agreement use [`from_graph_without_warm_starts`](Self::from_graph_without_warm_starts).
    ///
    /// # Errors
    /// [`OptimizeError::InvalidProblem`] when no objective or design variable is marked, a
    /// design variable has no default value to start from, or the outputs need an input that
    /// is neither a design variable nor has a default; [`OptimizeError::Graph`] when compiling
    /// or differentiating fails.
    pub fn from_graph(g: &Graph) -> Result<Problem, OptimizeError> {
        Self::from_graph_with(g, false)
    }

    /// As [`from_graph`](Self::from_graph), with the programs' run state (warm starts of
    /// implicit operations) reset before every evaluation, so each evaluation depends on its
    /// point alone: resumed runs then end bitwise where uninterrupted ones do.
    ///
    /// # Errors
    /// As [`from_graph`](Self::from_graph).
    pub fn from_graph_without_warm_starts(g: &Graph) -> Result<Problem, OptimizeError> {
        Self::from_graph_with(g, true)
    }

    /// As [`from_graph_without_warm_starts`](Self::from_graph_without_warm_starts), with
    /// `prepare` called on each program before each evaluation (after the state is reset):
    /// the hook through which a model brings its implicit operations to the solution at the
    /// point by a continuation of its own, so each evaluation still depends on its point alone.
    ///
    /// # Errors
    /// As [`from_graph`](Self::from_graph).
    pub fn from_graph_prepared(g: &Graph, prepare: PrepareFn) -> Result<Problem, OptimizeError> {
        Self::from_graph_inner(g, true, Some(prepare))
    }

    fn from_graph_with(g: &Graph, reset_state: bool) -> Result<Problem, OptimizeError> {
        Self::from_graph_inner(g, reset_state, None)
    }

    fn from_graph_inner(g: &Graph, reset_state: bool, prepare: Option<PrepareFn>) -> Result<Problem, OptimizeError> {
        let objective =
            g.objective().ok_or_else(|| OptimizeError::InvalidProblem("the graph has no marked objective".into()))?;
        let mut variables = Vec::new();
        for dv in g.design_variables() {
            let name = g.label(dv.var);
            let start = g.input_default(dv.var).ok_or_else(|| {
                OptimizeError::InvalidProblem(format!("design variable {name} has no default value to start from"))
            })?;
            variables.push(VariableSpec {
                name,
                shape: g.shape(dv.var).to_vec(),
                start: start.data.clone(),
                lower: dv.lower.clone(),
                upper: dv.upper.clone(),
                scaler: dv.scaler.clone(),
                adder: dv.adder.clone(),
            });
        }
        let constraints: Vec<ConstraintSpec> = g
            .constraints()
            .iter()
            .map(|c| ConstraintSpec {
                name: g.label(c.var),
                lower: c.lower.clone(),
                upper: c.upper.clone(),
                scaler: c.scaler.clone(),
                adder: c.adder.clone(),
            })
            .collect();
        let spec = ProblemSpec {
            variables,
            objective: g.label(objective.var),
            objective_scaler: objective.scaler,
            objective_adder: objective.adder,
            constraints,
        };
        let dvs: Vec<VarId> = g.design_variables().iter().map(|d| d.var).collect();
        let mut outputs = vec![objective.var];
        outputs.extend(g.constraints().iter().map(|c| c.var));
        let mut functions = GraphFunctions::new(g, &dvs, &outputs)?;
        functions.reset_state_each_evaluation(reset_state);
        if let Some(prepare) = prepare {
            functions.prepare_each_evaluation(prepare);
        }
        Self::new(spec, Box::new(functions))
    }

    /// The specification the problem was built from.
    pub fn spec(&self) -> &ProblemSpec {
        &self.spec
    }

    /// Number of design-variable elements.
    pub fn n(&self) -> usize {
        self.start.len()
    }

    /// Number of constraint elements.
    pub fn m(&self) -> usize {
        self.c_lower.len()
    }

    /// The element range of each variable block, in declaration order.
    pub fn variable_blocks(&self) -> &[Range<usize>] {
        &self.blocks
    }

    /// The element range of each constraint block, in declaration order.
    pub fn constraint_blocks(&self) -> &[Range<usize>] {
        &self.constraint_blocks
    }

    /// The starting point in model units, as given (not clipped).
    pub fn start(&self) -> &[f64] {
        &self.start
    }

    /// Model-unit design point of a scaled one.
    pub fn to_model(&self, xs: &[f64]) -> Vec<f64> {
        xs.iter().zip(&self.x_scaler).zip(&self.x_adder).map(|((v, s), a)| v / s - a).collect()
    }

    /// Scaled design point of a model-unit one.
    pub fn to_scaled(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.x_scaler).zip(&self.x_adder).map(|((v, s), a)| (v + a) * s).collect()
    }

    /// The scaled starting point, clipped into the bounds.
    pub fn scaled_start(&self) -> Vec<f64> {
        let (lo, hi) = self.scaled_bounds();
        let mut xs = self.to_scaled(&self.start);
        for ((v, l), u) in xs.iter_mut().zip(&lo).zip(&hi) {
            *v = v.clamp(*l, *u);
        }
        xs
    }

    /// Scaled variable bounds `(lower, upper)`.
    pub fn scaled_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (0..self.n())
            .map(|i| scaled_interval(self.x_lower[i], self.x_upper[i], self.x_scaler[i], self.x_adder[i]))
            .unzip()
    }

    /// Scaled constraint bounds `(lower, upper)`; equal entries are equalities.
    pub fn scaled_constraint_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (0..self.m())
            .map(|i| scaled_interval(self.c_lower[i], self.c_upper[i], self.c_scaler[i], self.c_adder[i]))
            .unzip()
    }

    /// Model-unit objective of a scaled one.
    pub fn objective_to_model(&self, fs: f64) -> f64 {
        fs / self.spec.objective_scaler - self.spec.objective_adder
    }

    /// Model-unit constraints of scaled ones.
    pub fn constraints_to_model(&self, cs: &[f64]) -> Vec<f64> {
        cs.iter().zip(&self.c_scaler).zip(&self.c_adder).map(|((v, s), a)| v / s - a).collect()
    }

    fn scale_values(&self, v: &Values) -> ScaledValues {
        ScaledValues {
            f: (v.f + self.spec.objective_adder) * self.spec.objective_scaler,
            c: v.c.iter().zip(&self.c_scaler).zip(&self.c_adder).map(|((c, s), a)| (c + a) * s).collect(),
        }
    }

    fn scale_gradients(&self, d: &Gradients) -> ScaledGradients {
        let n = self.n();
        let sf = self.spec.objective_scaler;
        let g = d.g.iter().zip(&self.x_scaler).map(|(g, s)| g * sf / s).collect();
        let jac = d.jac.iter().enumerate().map(|(k, j)| j * self.c_scaler[k / n] / self.x_scaler[k % n]).collect();
        ScaledGradients { g, jac }
    }

    /// Scaled objective and constraints at the scaled point `xs` (cached by point).
    ///
    /// # Errors
    /// The model's evaluation error at `xs`.
    pub fn values(&mut self, xs: &[f64]) -> Result<ScaledValues, EvalError> {
        let x = self.to_model(xs);
        let v = self.model_values(&x)?;
        Ok(self.scale_values(&v))
    }

    /// Scaled objective gradient and constraint Jacobian at the scaled point `xs` (cached).
    ///
    /// # Errors
    /// The model's evaluation error at `xs`.
    pub fn gradients(&mut self, xs: &[f64]) -> Result<ScaledGradients, EvalError> {
        let x = self.to_model(xs);
        let d = self.model_gradients(&x)?;
        Ok(self.scale_gradients(&d))
    }

    fn entry(&mut self, x: &[f64]) -> usize {
        let b = bits(x);
        if let Some(k) = self.cache.iter().position(|e| e.bits == b) {
            return k;
        }
        if self.cache.len() == CACHE_POINTS {
            self.cache.pop_front();
        }
        self.cache.push_back(CacheEntry { bits: b, values: None, gradients: None });
        self.cache.len() - 1
    }

    /// Objective and constraints in model units at the model point `x` (cached by point).
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    pub fn model_values(&mut self, x: &[f64]) -> Result<Values, EvalError> {
        let k = self.entry(x);
        if let Some(v) = &self.cache[k].values {
            return v.clone();
        }
        let result = match self.take_replay(EvaluationKind::Values, x) {
            Some(Outcome::Values(v)) => {
                self.n_fev_replayed += 1;
                Ok(v)
            }
            Some(Outcome::Failed(e)) => {
                self.n_fev_replayed += 1;
                Err(e)
            }
            _ => {
                self.live_since_take += 1;
                self.functions.values(x).and_then(|v| self.check_values(v))
            }
        };
        self.n_fev += 1;
        let outcome = match &result {
            Ok(v) => Outcome::Values(v.clone()),
            Err(e) => Outcome::Failed(e.clone()),
        };
        self.log.push(EvaluationRecord { kind: EvaluationKind::Values, x: x.to_vec(), outcome });
        let k = self.entry(x);
        self.cache[k].values = Some(result.clone());
        result
    }

    /// Objective gradient and constraint Jacobian in model units at the model point `x`.
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    pub fn model_gradients(&mut self, x: &[f64]) -> Result<Gradients, EvalError> {
        let k = self.entry(x);
        if let Some(d) = &self.cache[k].gradients {
            return d.clone();
        }
        let result = match self.take_replay(EvaluationKind::Gradients, x) {
            Some(Outcome::Gradients(d, v)) => {
                self.n_gev_replayed += 1;
                Ok((d, v))
            }
            Some(Outcome::Failed(e)) => {
                self.n_gev_replayed += 1;
                Err(e)
            }
            _ => {
                self.live_since_take += 1;
                self.functions.gradients(x).and_then(|(d, v)| self.check_gradients(d, v))
            }
        };
        self.n_gev += 1;
        let outcome = match &result {
            Ok((d, v)) => Outcome::Gradients(d.clone(), v.clone()),
            Err(e) => Outcome::Failed(e.clone()),
        };
        self.log.push(EvaluationRecord { kind: EvaluationKind::Gradients, x: x.to_vec(), outcome });
        let k = self.entry(x);
        let entry = &mut self.cache[k];
        match result {
            Ok((d, v)) => {
                if entry.values.is_none() {
                    entry.values = v.map(Ok);
                }
                entry.gradients = Some(Ok(d.clone()));
                Ok(d)
            }
            Err(e) => {
                entry.gradients = Some(Err(e.clone()));
                Err(e)
            }
        }
    }

    fn check_values(&self, v: Values) -> Result<Values, EvalError> {
        if v.c.len() != self.m() {
            return Err(EvalError::input(format!(
                "the model returned {} constraint values, the problem has {}",
                v.c.len(),
                self.m()
            )));
        }
        if !v.f.is_finite() {
            return Err(EvalError::non_finite(format!("objective {} = {}", self.spec.objective, v.f)));
        }
        if let Some(i) = v.c.iter().position(|c| !c.is_finite()) {
            return Err(EvalError::non_finite(format!("constraint {} = {}", self.constraint_label(i), v.c[i])));
        }
        Ok(v)
    }

    fn check_gradients(&self, d: Gradients, v: Option<Values>) -> Result<(Gradients, Option<Values>), EvalError> {
        let (n, m) = (self.n(), self.m());
        if d.g.len() != n || d.jac.len() != n * m {
            return Err(EvalError::input(format!(
                "the model returned a gradient of {} and a Jacobian of {} entries, expected {n} and {}",
                d.g.len(),
                d.jac.len(),
                n * m
            )));
        }
        if let Some(i) = d.g.iter().position(|g| !g.is_finite()) {
            return Err(EvalError::non_finite(format!(
                "objective gradient entry {} = {}",
                self.variable_label(i),
                d.g[i]
            )));
        }
        if let Some(k) = d.jac.iter().position(|j| !j.is_finite()) {
            return Err(EvalError::non_finite(format!(
                "d {} / d {} = {}",
                self.constraint_label(k / n),
                self.variable_label(k % n),
                d.jac[k]
            )));
        }
        let v = match v {
            Some(v) => Some(self.check_values(v)?),
            None => None,
        };
        Ok((d, v))
    }

    /// The readable name of variable element `i` (`x1`, `x[3]`).
    pub fn variable_label(&self, i: usize) -> String {
        for (b, r) in self.blocks.iter().enumerate() {
            if r.contains(&i) {
                let v = &self.spec.variables[b];
                return if v.shape.is_empty() { v.name.clone() } else { format!("{}[{}]", v.name, i - r.start) };
            }
        }
        format!("x[{i}]")
    }

    /// The readable name of constraint element `i`.
    pub fn constraint_label(&self, i: usize) -> String {
        for (b, r) in self.constraint_blocks.iter().enumerate() {
            if r.contains(&i) {
                let c = &self.spec.constraints[b];
                return if r.len() == 1 { c.name.clone() } else { format!("{}[{}]", c.name, i - r.start) };
            }
        }
        format!("c[{i}]")
    }

    fn take_replay(&mut self, kind: EvaluationKind, x: &[f64]) -> Option<Outcome> {
        if self.replay.is_empty() {
            return None;
        }
        let next = &self.replay[0];
        if next.kind == kind && bits(&next.x) == bits(x) {
            return self.replay.pop_front().map(|r| r.outcome);
        }
        // The run left the recorded path: everything after this point is evaluated afresh.
        self.replay.clear();
        self.replay_diverged = true;
        None
    }

    /// Hot start: evaluations requested in exactly this order at exactly these points (bitwise)
    /// are answered from `records` instead of the model, until the first mismatch.
    pub fn set_replay(&mut self, records: Vec<EvaluationRecord>) {
        self.replay = records.into();
        self.replay_diverged = false;
    }

    /// Whether recorded evaluations remain to be replayed.
    pub fn replaying(&self) -> bool {
        !self.replay.is_empty()
    }

    /// Whether a requested evaluation differed from the recorded one (the replay was dropped).
    pub fn replay_diverged(&self) -> bool {
        self.replay_diverged
    }

    /// The evaluations performed (or replayed) since the last call, in order; cached answers
    /// are not evaluations and do not appear.
    pub fn take_evaluations(&mut self) -> Vec<EvaluationRecord> {
        self.live_since_take = 0;
        std::mem::take(&mut self.log)
    }

    /// Number of evaluations since the last [`take_evaluations`](Self::take_evaluations) that
    /// were run on the model rather than replayed.
    pub fn live_evaluations_pending(&self) -> usize {
        self.live_since_take
    }

    /// Function evaluations (objective and constraints together), replayed ones included.
    pub fn n_fev(&self) -> usize {
        self.n_fev
    }

    /// Gradient evaluations (objective gradient and constraint Jacobian together), replayed
    /// ones included.
    pub fn n_gev(&self) -> usize {
        self.n_gev
    }

    /// Function evaluations answered from a replayed history.
    pub fn n_fev_replayed(&self) -> usize {
        self.n_fev_replayed
    }

    /// Gradient evaluations answered from a replayed history.
    pub fn n_gev_replayed(&self) -> usize {
        self.n_gev_replayed
    }
}
