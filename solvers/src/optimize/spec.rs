//! The definition of an optimization problem — variable and constraint blocks with bounds and
//! scaling — and the records of its evaluations (values, gradients, failures) that histories
//! store and hot starts replay.

use anguilla_graph::{EvalError, EvalErrorKind, FailureReason, SolveFailure};

/// Objective and constraint values at one point, in model units.
#[derive(Clone, Debug, PartialEq)]
pub struct Values {
    /// The objective.
    pub f: f64,
    /// The constraints, flattened in the order they were declared.
    pub c: Vec<f64>,
}

/// The objective gradient and constraint Jacobian at one point, in model units.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradients {
    /// ∂f/∂x, one entry per design-variable element.
    pub g: Vec<f64>,
    /// ∂c/∂x, row-major: `n_constraints × n_variables`.
    pub jac: Vec<f64>,
}

/// A named block of design variables (one graph variable, or one scalar of a problem file).
#[derive(Clone, Debug, PartialEq)]
pub struct VariableSpec {
    /// Name, used in histories and summaries.
    pub name: String,
    /// Shape of the block (`[]` for a scalar); its size is the number of elements.
    pub shape: Vec<usize>,
    /// Starting values (model units).
    pub start: Vec<f64>,
    /// Lower bounds (`-inf` = none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf` = none).
    pub upper: Vec<f64>,
    /// Multiplier of the scaled variable.
    pub scaler: Vec<f64>,
    /// Shift of the scaled variable.
    pub adder: Vec<f64>,
}

impl VariableSpec {
    /// An unbounded, unscaled scalar variable starting at `start`.
    pub fn scalar(name: &str, start: f64) -> Self {
        Self::vector(name, vec![start]).with_shape(Vec::new())
    }

    /// An unbounded, unscaled 1-d block starting at `start`.
    pub fn vector(name: &str, start: Vec<f64>) -> Self {
        let n = start.len();
        VariableSpec {
            name: name.to_string(),
            shape: vec![n],
            start,
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
            scaler: vec![1.0; n],
            adder: vec![0.0; n],
        }
    }

    fn with_shape(mut self, shape: Vec<usize>) -> Self {
        self.shape = shape;
        self
    }

    /// The same lower bound on every element.
    pub fn lower(mut self, v: f64) -> Self {
        self.lower.fill(v);
        self
    }

    /// The same upper bound on every element.
    pub fn upper(mut self, v: f64) -> Self {
        self.upper.fill(v);
        self
    }

    /// The same scaler on every element.
    pub fn scaler(mut self, v: f64) -> Self {
        self.scaler.fill(v);
        self
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.start.len()
    }

    /// Whether the block has no elements.
    pub fn is_empty(&self) -> bool {
        self.start.is_empty()
    }
}

/// A named block of constraints; `lower == upper` makes an element an equality.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintSpec {
    /// Name, used in histories and summaries.
    pub name: String,
    /// Lower bounds (`-inf` = none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf` = none).
    pub upper: Vec<f64>,
    /// Multiplier of the scaled constraint.
    pub scaler: Vec<f64>,
    /// Shift of the scaled constraint.
    pub adder: Vec<f64>,
}

impl ConstraintSpec {
    /// A scalar equality `c = value`.
    pub fn equals(name: &str, value: f64) -> Self {
        Self::between(name, value, value)
    }

    /// A scalar inequality `c ≥ lower`.
    pub fn at_least(name: &str, lower: f64) -> Self {
        Self::between(name, lower, f64::INFINITY)
    }

    /// A scalar inequality `c ≤ upper`.
    pub fn at_most(name: &str, upper: f64) -> Self {
        Self::between(name, f64::NEG_INFINITY, upper)
    }

    /// A scalar range `lower ≤ c ≤ upper`.
    pub fn between(name: &str, lower: f64, upper: f64) -> Self {
        ConstraintSpec {
            name: name.to_string(),
            lower: vec![lower],
            upper: vec![upper],
            scaler: vec![1.0],
            adder: vec![0.0],
        }
    }

    /// The same scaler on every element.
    pub fn scaler(mut self, v: f64) -> Self {
        self.scaler.fill(v);
        self
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.lower.len()
    }

    /// Whether the block has no elements.
    pub fn is_empty(&self) -> bool {
        self.lower.is_empty()
    }
}

/// What a [`Problem`](super::Problem) optimizes: variable blocks, objective scaling and constraint blocks.
#[derive(Clone, Debug, PartialEq)]
pub struct ProblemSpec {
    /// The design-variable blocks, flattened in this order.
    pub variables: Vec<VariableSpec>,
    /// Objective name (for messages).
    pub objective: String,
    /// Multiplier of the scaled objective.
    pub objective_scaler: f64,
    /// Shift of the scaled objective.
    pub objective_adder: f64,
    /// The constraint blocks, flattened in this order.
    pub constraints: Vec<ConstraintSpec>,
}

impl ProblemSpec {
    /// An unconstrained problem in `variables` with an unscaled objective.
    pub fn new(variables: Vec<VariableSpec>) -> Self {
        ProblemSpec {
            variables,
            objective: "objective".to_string(),
            objective_scaler: 1.0,
            objective_adder: 0.0,
            constraints: Vec::new(),
        }
    }

    /// With constraint blocks.
    pub fn with_constraints(mut self, constraints: Vec<ConstraintSpec>) -> Self {
        self.constraints = constraints;
        self
    }
}

/// Which derivative level an evaluation record holds.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum EvaluationKind {
    /// Objective and constraint values.
    Values,
    /// Objective gradient and constraint Jacobian.
    Gradients,
}

/// What one evaluation returned.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Values of a [`EvaluationKind::Values`] evaluation.
    Values(Values),
    /// Derivatives (and values, when they came with them) of a gradient evaluation.
    Gradients(Gradients, Option<Values>),
    /// The model failed at this point.
    Failed(EvalError),
}

/// One model evaluation as a history records it, in model units.
#[derive(Clone, Debug, PartialEq)]
pub struct EvaluationRecord {
    /// Values or gradients.
    pub kind: EvaluationKind,
    /// The design point, flattened.
    pub x: Vec<f64>,
    /// What the model returned.
    pub outcome: Outcome,
}

/// Scaled objective and constraint values.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaledValues {
    /// `(f + adder) · scaler`.
    pub f: f64,
    /// `(c + adder) · scaler`, elementwise.
    pub c: Vec<f64>,
}

/// Scaled derivatives: `g_s = g · s_f / s_x`, `J_s = J ⊙ (s_c ⊗ 1/s_x)`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaledGradients {
    /// Gradient of the scaled objective in scaled variables.
    pub g: Vec<f64>,
    /// Jacobian of the scaled constraints in scaled variables, row-major `m × n`.
    pub jac: Vec<f64>,
}

/// Rebuilds an evaluation error from its recorded kind and message (the operation context is
/// part of the message; a solve failure keeps its reason and residual history).
pub fn rebuild_error(kind: &str, message: String, failure: Option<SolveFailure>) -> EvalError {
    let kind = match (kind, failure) {
        ("solve", Some(f)) => EvalErrorKind::Solve(Box::new(f)),
        ("solve", None) => EvalErrorKind::Solve(Box::new(SolveFailure {
            operation: String::new(),
            reason: FailureReason::NotConverged,
            iterations: 0,
            residual_history: Vec::new(),
            worst_entries: Vec::new(),
            detail: String::new(),
        })),
        ("non_finite", _) => EvalErrorKind::NonFinite,
        ("input", _) => EvalErrorKind::Input,
        _ => EvalErrorKind::Domain,
    };
    EvalError { kind, message, context: None }
}

/// The recorded name of an evaluation error's kind (`domain`, `non_finite`, `solve`, `input`).
pub fn error_kind_name(e: &EvalError) -> &'static str {
    match e.kind {
        EvalErrorKind::Domain => "domain",
        EvalErrorKind::NonFinite => "non_finite",
        EvalErrorKind::Solve(_) => "solve",
        EvalErrorKind::Input => "input",
    }
}
