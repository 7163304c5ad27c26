//! The nonlinear-solver interface of implicit operations: a residual system `R(y) = 0` that can
//! evaluate residuals and factorize its Jacobian, and the solvers that drive it (Newton,
//! Gauss–Seidel, Jacobi and bracketed search live in the solvers crate).

use crate::error::{EvalError, SolveFailure};
use crate::linear::{Inertia, LinearError};
use std::fmt;
use std::ops::Range;

/// A square nonlinear system `R(y) = 0` in the unknowns `y`, as an implicit operation presents
/// it to a solver (parameters are fixed for the duration of a solve).
pub trait NonlinearSystem {
    /// Number of unknowns (and residuals).
    fn len(&self) -> usize;

    /// Whether there are no unknowns.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The implicit operation's label, for logs and errors.
    fn label(&self) -> &str;

    /// Writes `R(y)` into `r`.
    ///
    /// # Errors
    /// The evaluation error of the operation that failed (a domain error, a non-finite value,
    /// a failed inner solve), so the solver can shorten its step.
    fn residual(&mut self, y: &[f64], r: &mut [f64]) -> Result<(), EvalError>;

    /// Assembles `∂R/∂y` at `y` and factorizes it; [`solve`](Self::solve) then uses this
    /// factorization (it is also kept for the adjoint).
    ///
    /// # Errors
    /// [`JacobianError::Eval`] when assembling fails, [`JacobianError::Linear`] when the
    /// factorization fails (singular matrix).
    fn factor_jacobian(&mut self, y: &[f64]) -> Result<(), JacobianError>;

    /// Overwrites `rhs` with `(∂R/∂y)⁻¹ rhs` using the last factorization.
    ///
    /// # Errors
    /// [`LinearError::NonFinite`] for a numerically singular factorization.
    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError>;

    /// Assembles `∂R/∂y + shift·I` at `y` and factorizes it for [`solve`](Self::solve), for
    /// solvers that shift an indefinite tangent until it is positive definite (descent toward a
    /// stable equilibrium). This factorization is not the Jacobian's and is never used for
    /// derivatives.
    ///
    /// # Errors
    /// As [`factor_jacobian`](Self::factor_jacobian); [`LinearError::Unsupported`] by default.
    fn factor_jacobian_shifted(&mut self, y: &[f64], shift: f64) -> Result<(), JacobianError> {
        let _ = (y, shift);
        Err(JacobianError::Linear(LinearError::Unsupported(format!(
            "{}: shifted factorizations of the Jacobian",
            self.label()
        ))))
    }

    /// The inertia of the last factorization (of the matrix's symmetric part), when the linear
    /// solver reads it off its factor.
    fn inertia(&self) -> Option<Inertia> {
        None
    }

    /// The state blocks (one range of unknowns per state variable), for block solvers.
    #[allow(clippy::single_range_in_vec_init)]
    fn blocks(&self) -> Vec<Range<usize>> {
        vec![0..self.len()]
    }

    /// Assembles and factorizes the diagonal block `∂R_b/∂y_b` of block `b` at `y`.
    ///
    /// # Errors
    /// As [`factor_jacobian`](Self::factor_jacobian).
    fn factor_block(&mut self, b: usize, y: &[f64]) -> Result<(), JacobianError>;

    /// Overwrites `rhs` (block `b`'s length) with `(∂R_b/∂y_b)⁻¹ rhs`.
    ///
    /// # Errors
    /// As [`solve`](Self::solve).
    fn solve_block(&mut self, b: usize, rhs: &mut [f64]) -> Result<(), LinearError>;

    /// Lower bounds on the unknowns (`-inf` where unbounded), if any.
    fn lower_bounds(&self) -> Option<&[f64]> {
        None
    }

    /// Upper bounds on the unknowns (`+inf` where unbounded), if any.
    fn upper_bounds(&self) -> Option<&[f64]> {
        None
    }
}

/// Why `∂R/∂y` could not be assembled or factorized.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum JacobianError {
    /// Evaluating the derivative failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The factorization failed.
    #[error(transparent)]
    Linear(#[from] LinearError),
}

/// One line of a solver's per-iteration log.
#[derive(Clone, Debug, PartialEq)]
pub struct IterationLog {
    /// The implicit operation's label.
    pub label: String,
    /// Iteration number (0 = the starting point).
    pub iteration: usize,
    /// `‖R‖₂` after the iteration.
    pub residual_norm: f64,
    /// Accepted step length (1 = full Newton step); 0 at the starting point.
    pub step_length: f64,
}

impl fmt::Display for IterationLog {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} iter {:>3}  |R| = {:.6e}  step = {:.4}",
            self.label, self.iteration, self.residual_norm, self.step_length
        )
    }
}

/// What a solver is told besides the system: whether to converge tightly (derivative checks)
/// and where to send its log.
pub struct SolveContext<'a> {
    /// Converge to ~1e-13 relative regardless of the solver's own tolerances.
    pub tight: bool,
    /// Receives one [`IterationLog`] per iteration when set.
    pub log: Option<&'a mut dyn FnMut(&IterationLog)>,
    /// `‖R‖₂` at the cold starting point (the initial guess) for the current parameters, when
    /// the solve starts elsewhere (a warm start): relative tolerances refer to it, so a warm
    /// and a cold solve aim at the same residual and a warm start at a converged state stops
    /// at once instead of chasing the rounding floor.
    pub reference_norm: Option<f64>,
    /// A looser relative tolerance the solve may stop at ([`RunSettings::relaxed_rtol`]);
    /// solvers take it through [`rtol`](Self::rtol).
    ///
    /// [`RunSettings::relaxed_rtol`]: crate::RunSettings::relaxed_rtol
    pub relaxed_rtol: Option<f64>,
}

impl SolveContext<'_> {
    /// A context without logging.
    pub fn quiet(tight: bool) -> Self {
        SolveContext { tight, log: None, reference_norm: None, relaxed_rtol: None }
    }

    /// The relative tolerance a solver whose own is `own` aims at: the relaxed one when set,
    /// looser and the solve not tight, else `own`.
    pub fn rtol(&self, own: f64) -> f64 {
        match self.relaxed_rtol {
            Some(relaxed) if !self.tight && relaxed > own => relaxed,
            _ => own,
        }
    }

    /// The norm relative tolerances refer to: the reference norm when given, else `start`.
    pub fn relative_to(&self, start: f64) -> f64 {
        self.reference_norm.unwrap_or(start)
    }
}

/// How a successful solve went.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SolveReport {
    /// Iterations taken.
    pub iterations: usize,
    /// Final `‖R‖₂`.
    pub residual_norm: f64,
    /// `‖R‖₂` at the start and after each iteration.
    pub residual_history: Vec<f64>,
    /// Jacobian factorizations performed.
    pub factorizations: usize,
}

/// A nonlinear solver usable by implicit operations.
pub trait NonlinearSolver: Send + Sync + fmt::Debug {
    /// A readable name (`"newton"`, ...).
    fn name(&self) -> &'static str;

    /// Solves `system` starting from `y` (overwritten with the solution).
    ///
    /// # Errors
    /// A [`SolveFailure`] carrying the operation label, iterations, residual history and worst
    /// residual entries; `y` then holds the last iterate.
    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure>;
}
