//! Newton's method with Armijo backtracking, bounds, absolute/relative tolerances and typed
//! failures.

use super::common::{Bounds, Evaluation, Monitor, Target, evaluate, norm_inf};
use super::line_search::{Start, StepRule, line_search};
use super::params::{LineSearch, NewtonOptions};
use anguilla_graph::{
    FailureReason, JacobianError, NonlinearSolver, NonlinearSystem, SolveContext, SolveFailure, SolveReport,
};

/// Newton's method for `R(y) = 0`: factorize `∂R/∂y` (through the system), solve for the step
/// `Δ = −(∂R/∂y)⁻¹ R`, and pick a step length by Armijo backtracking on `‖R‖²` within the
/// system's bounds.
///
/// - A trial point whose residual cannot be evaluated (an `EvalError`, such as a domain error
///   or an inverted element, or a non-finite value) shortens the step instead of ending the
///   solve.
/// - Convergence, tight mode and the options are described on [`NewtonOptions`].
/// - On success the last factorization the system performed is `∂R/∂y` at the returned `y`
///   (unless [`NewtonOptions::factor_at_solution`] is off), so an implicit operation's adjoint
///   can reuse it; [`SolveReport::factorizations`] counts every factorization, that one
///   included.
/// - A starting point outside the bounds is first clipped into them.
///
/// # Errors
/// A [`SolveFailure`] whose `reason` is
/// - `NotConverged`: the iteration limit was reached (also used for invalid bounds, with
///   zero iterations);
/// - `SingularJacobian`: a factorization or solve of `∂R/∂y` failed (the detail carries the
///   linear solver's message: pivot, column);
/// - `NonFiniteResidual`: the residual could not be evaluated (or was not finite) at the start
///   or at every trial step length;
/// - `LineSearchFailed`: no step length down to `min_step` decreased `‖R‖` enough, or the
///   step was blocked by the bounds.
///
/// `y` then holds the last accepted iterate, and the failure's worst entries are its residual.
///
/// # Examples
/// ```
/// use anguilla_graph::{EvalError, JacobianError, LinearError, NonlinearSolver, NonlinearSystem, SolveContext};
/// use anguilla_solvers::{Newton, NewtonOptions};
///
/// /// y² − 2 = 0.
/// struct Sqrt2 { dr: f64 }
/// impl NonlinearSystem for Sqrt2 {
///     fn len(&self) -> usize { 1 }
///     fn label(&self) -> &str { "sqrt2" }
///     fn residual(&mut self, y: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
///         r[0] = y[0] * y[0] - 2.0;
///         Ok(())
///     }
///     fn factor_jacobian(&mut self, y: &[f64]) -> Result<(), JacobianError> {
///         self.dr = 2.0 * y[0];
///         Ok(())
///     }
///     fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
///         rhs[0] /= self.dr;
///         Ok(())
///     }
///     fn factor_block(&mut self, _: usize, y: &[f64]) -> Result<(), JacobianError> { self.factor_jacobian(y) }
///     fn solve_block(&mut self, _: usize, rhs: &mut [f64]) -> Result<(), LinearError> { self.solve(rhs) }
/// }
///
/// let newton = Newton::new(NewtonOptions { max_iterations: 30, ..Default::default() });
/// let mut y = [1.0];
/// let report = newton.solve(&mut Sqrt2 { dr: 0.0 }, &mut y, &mut SolveContext::quiet(false)).unwrap();
/// assert!((y[0] - 2f64.sqrt()).abs() < 1e-10);
/// assert!(report.iterations <= 6);
/// ```
#[derive(Clone, Debug, Default)]
pub struct Newton {
    options: NewtonOptions,
}

impl Newton {
    /// A Newton solver with `options`.
    ///
    /// # Panics
    /// If the options are out of range ([`NewtonOptions::validate`] says which).
    #[track_caller]
    pub fn new(options: NewtonOptions) -> Self {
        if let Err(e) = options.validate() {
            panic!("newton: invalid options: {e}");
        }
        Newton { options }
    }

    /// The options.
    pub fn options(&self) -> &NewtonOptions {
        &self.options
    }
}

impl NonlinearSolver for Newton {
    fn name(&self) -> &'static str {
        "newton"
    }

    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        let o = &self.options;
        let n = system.len();
        assert_eq!(y.len(), n, "newton: `{}` has {n} unknowns but y has {} entries", system.label(), y.len());
        let settings = format!(
            "atol {:.1e}, rtol {:.1e}{}, at most {} iterations, {} line search",
            o.atol,
            o.rtol,
            if ctx.tight { " (tight: 1e-13 relative)" } else { "" },
            o.max_iterations,
            match o.line_search {
                LineSearch::Armijo => "armijo",
                LineSearch::None => "no",
            }
        );
        let mut monitor = Monitor::new("newton", system, o.verbose, &settings);
        let bounds = Bounds::of(system).map_err(|e| monitor.fail(FailureReason::NotConverged, 0, None, e))?;
        bounds.project(y, 0);

        let mut r = vec![0.0; n];
        let mut norm = match evaluate(system, y, &mut r) {
            Evaluation::Finite(norm) => norm,
            failure => {
                let r = matches!(failure, Evaluation::NonFinite(..)).then_some(&r[..]);
                let detail = format!("at the starting point: {}", failure.describe());
                return Err(monitor.fail(FailureReason::NonFiniteResidual, 0, r, detail));
            }
        };
        monitor.record(ctx, 0, norm, 0.0, "");
        let target = Target::new(o.atol, ctx.rtol(o.rtol), ctx.tight, ctx.relative_to(norm));
        let rule = StepRule {
            armijo: o.line_search == LineSearch::Armijo,
            sufficient_decrease: o.sufficient_decrease,
            backtrack_factor: o.backtrack_factor,
            min_step: o.min_step,
            bounds: o.bounds,
        };

        let mut dy = vec![0.0; n];
        let mut y_trial = vec![0.0; n];
        let mut r_trial = vec![0.0; n];
        let mut factorizations = 0;
        let mut factored_at_y = false;
        let mut iterations = 0;
        let mut how = "";
        while !target.met(norm) {
            if iterations == o.max_iterations {
                let detail = format!(
                    "the target is |R| <= {:.3e} (atol {:.1e}, rtol {:.1e} x |R0| {:.3e})",
                    target.goal,
                    o.atol,
                    if ctx.tight { super::common::TIGHT_RTOL } else { ctx.rtol(o.rtol) },
                    ctx.relative_to(monitor.history[0])
                );
                return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
            }
            factorizations += 1;
            if let Err(e) = system.factor_jacobian(y) {
                let (reason, detail) = match e {
                    JacobianError::Linear(e) => {
                        (FailureReason::SingularJacobian, format!("factorizing dR/dy at iteration {iterations}: {e}"))
                    }
                    JacobianError::Eval(e) => (
                        FailureReason::NonFiniteResidual,
                        format!("the Jacobian could not be evaluated at iteration {iterations}: {e}"),
                    ),
                };
                return Err(monitor.fail(reason, iterations, Some(&r), detail));
            }
            factored_at_y = true;
            dy.copy_from_slice(&r);
            if let Err(e) = system.solve(&mut dy) {
                let detail = format!("solving with dR/dy at iteration {iterations}: {e}");
                return Err(monitor.fail(FailureReason::SingularJacobian, iterations, Some(&r), detail));
            }
            dy.iter_mut().for_each(|d| *d = -*d);
            let step_inf = norm_inf(&dy);
            if !step_inf.is_finite() {
                let detail = format!("the Newton step at iteration {iterations} is not finite (|dy|inf = {step_inf})");
                return Err(monitor.fail(FailureReason::SingularJacobian, iterations, Some(&r), detail));
            }
            let mut capped = false;
            if let Some(cap) = o.max_step
                && step_inf > cap
            {
                let scale = cap / step_inf;
                dy.iter_mut().for_each(|d| *d *= scale);
                capped = true;
            }
            if target.met_at_rounding_floor(norm) && step_inf <= 4.0 * f64::EPSILON * norm_inf(y).max(f64::MIN_POSITIVE)
            {
                how = " (tight; the step is below the rounding of y)";
                break;
            }
            let start = Start { y, range: 0..n, dy: &dy, merit_range: 0..n, merit0: norm };
            match line_search(system, &bounds, &rule, &start, &mut y_trial, &mut r_trial) {
                Ok(step) => {
                    y.copy_from_slice(&y_trial);
                    std::mem::swap(&mut r, &mut r_trial);
                    norm = step.norm;
                    factored_at_y = false;
                    iterations += 1;
                    let mut note = step.note();
                    if capped {
                        note = if note.is_empty() { "step capped".to_string() } else { format!("step capped, {note}") };
                    }
                    monitor.record(ctx, iterations, norm, step.alpha, &note);
                }
                Err(_) if target.met_at_rounding_floor(norm) => {
                    how = " (tight; rounding stops further decrease)";
                    break;
                }
                Err(rejected) => {
                    let detail = format!("at iteration {}: {}", iterations + 1, rejected.detail);
                    return Err(monitor.fail(rejected.reason, iterations, Some(&r), detail));
                }
            }
        }
        if o.factor_at_solution && !factored_at_y {
            factorizations += 1;
            if let Err(e) = system.factor_jacobian(y) {
                let detail = format!(
                    "converged (|R| = {norm:.3e}), but dR/dy at the solution could not be factorized, so its derivatives do not exist: {e}"
                );
                return Err(monitor.fail(FailureReason::SingularJacobian, iterations, Some(&r), detail));
            }
        }
        monitor.converged(iterations, factorizations, how);
        Ok(SolveReport { iterations, residual_norm: norm, residual_history: monitor.history, factorizations })
    }
}
