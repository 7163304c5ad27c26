//! The graph crate's errors: building (`GraphError`) and evaluating (`EvalError`).

use crate::ids::{OpId, VarId};
use std::fmt;
use std::panic::Location;

/// Where an operation came from, for messages: its name, id and the line that built it.
#[derive(Clone, Debug, PartialEq)]
pub struct OpContext {
    /// `Op::name()` of the operation.
    pub op: &'static str,
    /// The operation's id.
    pub op_id: OpId,
    /// The caller's line that built the operation.
    pub location: &'static Location<'static>,
    /// For a node built by a derivative rule: the primal operation it differentiates.
    pub origin: Option<Box<OpContext>>,
}

impl fmt::Display for OpContext {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}, built at {}:{})", self.op, self.op_id, self.location.file(), self.location.line())?;
        if let Some(o) = &self.origin {
            write!(f, " in the derivative of {o}")?;
        }
        Ok(())
    }
}

/// An error while building or transforming a graph.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// An operation's inputs have shapes it cannot take.
    #[error("{context}: {message}")]
    Shape {
        /// The operation that refused its inputs.
        context: OpContext,
        /// What was expected and what was found.
        message: String,
    },
    /// A derivative was requested through an operation that has no rule for it.
    #[error("{op}{}: not differentiable: {reason}", op_id.map(|id| format!(" ({id})")).unwrap_or_default())]
    NotDifferentiable {
        /// The operation's name.
        op: String,
        /// The operation node, when known.
        op_id: Option<OpId>,
        /// Why (for example: a model operation that declines second derivatives).
        reason: String,
    },
    /// A variable id that does not belong to this graph.
    #[error("unknown variable {0}")]
    UnknownVar(VarId),
    /// A builder or transform was called with arguments it cannot accept.
    #[error("{0}")]
    Invalid(String),
    /// A rule returned a tangent or cotangent of the wrong shape (a bug in that operation's rule).
    #[error("{context}: rule returned a derivative of shape {found} for a variable of shape {expected}")]
    RuleShape {
        /// The operation whose rule misbehaved.
        context: OpContext,
        /// Shape of the primal variable.
        expected: String,
        /// Shape the rule produced.
        found: String,
    },
    /// Evaluating constant parts of the graph at compile time failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
}

/// Why an evaluation failed.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalErrorKind {
    /// An input outside the operation's domain (log of a negative, singular matrix, ...).
    Domain,
    /// An operation produced a non-finite value.
    NonFinite,
    /// An implicit operation's solver failed; the report says how.
    Solve(Box<SolveFailure>),
    /// Invalid run-time input (wrong length, unknown variable).
    Input,
}

/// An error while running a compiled program.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalError {
    /// What kind of failure.
    pub kind: EvalErrorKind,
    /// What was expected and what was found.
    pub message: String,
    /// The operation that failed; filled in by the program.
    pub context: Option<OpContext>,
}

impl EvalError {
    /// A domain error (input outside where the operation is defined).
    pub fn domain(message: impl Into<String>) -> Self {
        EvalError { kind: EvalErrorKind::Domain, message: message.into(), context: None }
    }
    /// A non-finite result.
    pub fn non_finite(message: impl Into<String>) -> Self {
        EvalError { kind: EvalErrorKind::NonFinite, message: message.into(), context: None }
    }
    /// Bad run-time input.
    pub fn input(message: impl Into<String>) -> Self {
        EvalError { kind: EvalErrorKind::Input, message: message.into(), context: None }
    }
    /// A failed implicit solve.
    pub fn solve(failure: SolveFailure) -> Self {
        let message = failure.to_string();
        EvalError { kind: EvalErrorKind::Solve(Box::new(failure)), message, context: None }
    }
    /// The solver report when this is a failed implicit solve.
    pub fn solve_failure(&self) -> Option<&SolveFailure> {
        match &self.kind {
            EvalErrorKind::Solve(f) => Some(f),
            _ => None,
        }
    }
    pub(crate) fn with_context(mut self, context: OpContext) -> Self {
        if self.context.is_none() {
            self.context = Some(context);
        }
        self
    }
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.context {
            Some(c) => write!(f, "{c}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}
impl std::error::Error for EvalError {}

/// Why a nonlinear solve stopped without a usable state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FailureReason {
    /// The iteration limit was reached before the tolerances were met.
    NotConverged,
    /// The Jacobian ∂R/∂y could not be factorized (or its solve was not finite).
    SingularJacobian,
    /// The residual became non-finite at a trial state and no step length recovered.
    NonFiniteResidual,
    /// The line search could not decrease the residual norm.
    LineSearchFailed,
    /// The iteration was stopped early because it was moving away from a solution (the
    /// solver's documented divergence test, e.g. a growing Newton decrement).
    Diverged,
}

/// The report of a failed nonlinear solve: which operation, how far it got, and where it failed.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveFailure {
    /// The implicit operation's name (its namespace-qualified label).
    pub operation: String,
    /// What went wrong.
    pub reason: FailureReason,
    /// Iterations taken.
    pub iterations: usize,
    /// ‖R‖₂ at the start and after each iteration.
    pub residual_history: Vec<f64>,
    /// The largest residual entries at the last state, as (index, value), largest first.
    pub worst_entries: Vec<(usize, f64)>,
    /// Extra detail (which operation produced a non-finite value, the pivot, ...).
    pub detail: String,
}

impl fmt::Display for SolveFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.reason {
            FailureReason::NotConverged => "did not converge",
            FailureReason::SingularJacobian => "singular Jacobian",
            FailureReason::NonFiniteResidual => "non-finite residual",
            FailureReason::LineSearchFailed => "line search failed",
            FailureReason::Diverged => "diverged",
        };
        write!(f, "{}: {what} after {} iterations", self.operation, self.iterations)?;
        if let (Some(first), Some(last)) = (self.residual_history.first(), self.residual_history.last()) {
            write!(f, " (|R| {first:.3e} -> {last:.3e})")?;
        }
        if !self.worst_entries.is_empty() {
            let worst: Vec<String> =
                self.worst_entries.iter().take(3).map(|(i, v)| format!("R[{i}]={v:.3e}")).collect();
            write!(f, "; worst entries {}", worst.join(", "))?;
        }
        if !self.detail.is_empty() {
            write!(f, "; {}", self.detail)?;
        }
        Ok(())
    }
}
