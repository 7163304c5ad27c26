//! Newton's method as finite-element codes run it: full steps, shortened only when the
//! residual cannot be evaluated at the trial state (an inverted element, `det F ≤ 0`, or a state
//! outside the material's domain).
//!
//! A line search on `‖R‖` (Armijo) is the wrong merit for nearly incompressible solids: a good
//! Newton step that rotates elements changes `J` at second order, and `λ (ln J)` with
//! `λ/μ ≈ 500` makes `‖R‖` at that step orders of magnitude larger than the load although the
//! next iteration converges quadratically (PETSc's `basic` line search, which the paper used,
//! is also the full step). Steps that diverge instead end in the iteration limit, and the load
//! stepping of [`step_to`](super::step_to) halves the load increment.

use anguilla_graph::{
    FailureReason, IterationLog, NonlinearSolver, NonlinearSystem, SolveContext, SolveFailure, SolveReport,
};
use serde::{Deserialize, Serialize};

/// Options of [`FemNewton`].
///
/// Converged when `‖R‖₂ ≤ max(atol, rtol·‖R(u₀)‖₂)`; in tight mode (derivative checks) the
/// target is `min(that, 1e-13·‖R(u₀)‖₂)`, and once `‖R‖₂ ≤ min(rtol, 1e-10)·‖R(u₀)‖₂` a step
/// that no longer halves `‖R‖` counts as having reached the rounding floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FemNewtonOptions {
    /// Maximum iterations (factorizations of the tangent).
    pub max_iterations: usize,
    /// Absolute tolerance on `‖R‖₂` (N).
    pub atol: f64,
    /// Tolerance relative to `‖R(u₀)‖₂` (dimensionless).
    pub rtol: f64,
    /// Smallest step fraction tried when trial states cannot be evaluated (dimensionless).
    pub min_step: f64,
    /// Factorize the tangent at the returned state when the last factorization was at an
    /// earlier iterate, so the adjoint reuses the exact one (the implicit operation also does
    /// this itself when an adjoint is attached).
    pub factor_at_solution: bool,
    /// Print the iteration table to stderr.
    pub verbose: bool,
}

impl Default for FemNewtonOptions {
    fn default() -> Self {
        FemNewtonOptions {
            max_iterations: 25,
            atol: 1e-9,
            rtol: 1e-10,
            min_step: 1.0 / 256.0,
            factor_at_solution: true,
            verbose: false,
        }
    }
}

/// Full-step Newton with step halving on unevaluable trial states (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct FemNewton {
    /// The options.
    pub options: FemNewtonOptions,
}

fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn worst(r: &[f64]) -> Vec<(usize, f64)> {
    let mut idx: Vec<usize> = (0..r.len()).collect();
    idx.sort_by(|&a, &b| r[b].abs().total_cmp(&r[a].abs()));
    idx.into_iter().take(5).map(|i| (i, r[i])).collect()
}

impl NonlinearSolver for FemNewton {
    fn name(&self) -> &'static str {
        "fem_newton"
    }

    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        let o = &self.options;
        let n = system.len();
        let label = system.label().to_string();
        let mut history = Vec::new();
        let fail =
            |reason: FailureReason, iterations: usize, history: &[f64], r: &[f64], detail: String| SolveFailure {
                operation: label.clone(),
                reason,
                iterations,
                residual_history: history.to_vec(),
                worst_entries: worst(r),
                detail,
            };
        let mut r = vec![0.0; n];
        if let Err(e) = system.residual(y, &mut r) {
            return Err(fail(
                FailureReason::NonFiniteResidual,
                0,
                &history,
                &[],
                format!("at the starting point: {e}"),
            ));
        }
        let mut norm = norm2(&r);
        if !norm.is_finite() {
            return Err(fail(
                FailureReason::NonFiniteResidual,
                0,
                &history,
                &r,
                "the starting residual is not finite".into(),
            ));
        }
        history.push(norm);
        let ordinary = o.atol.max(o.rtol * norm);
        let goal = if ctx.tight { ordinary.min(1e-13 * norm) } else { ordinary };
        // In tight mode the rounding floor is only accepted below the relative tolerance.
        let floor_ok = o.rtol.min(1e-10) * norm;
        let log = |ctx: &mut SolveContext<'_>, iteration: usize, norm: f64, step: f64| {
            let line = IterationLog { label: label.clone(), iteration, residual_norm: norm, step_length: step };
            if o.verbose {
                eprintln!("{line}");
            }
            if let Some(l) = ctx.log.as_deref_mut() {
                l(&line);
            }
        };
        log(ctx, 0, norm, 0.0);
        let mut dy = vec![0.0; n];
        let mut trial = vec![0.0; n];
        let mut r_trial = vec![0.0; n];
        let mut iterations = 0;
        let mut factorizations = 0;
        let mut factored_at_y = false;
        while norm > goal {
            if iterations == o.max_iterations {
                return Err(fail(
                    FailureReason::NotConverged,
                    iterations,
                    &history,
                    &r,
                    format!("|R| = {norm:.3e} N after {iterations} iterations, target {goal:.3e} N"),
                ));
            }
            factorizations += 1;
            if let Err(e) = system.factor_jacobian(y) {
                return Err(fail(
                    FailureReason::SingularJacobian,
                    iterations,
                    &history,
                    &r,
                    format!("factorizing the tangent at iteration {iterations}: {e}"),
                ));
            }
            factored_at_y = true;
            dy.copy_from_slice(&r);
            if let Err(e) = system.solve(&mut dy) {
                return Err(fail(
                    FailureReason::SingularJacobian,
                    iterations,
                    &history,
                    &r,
                    format!("solving with the tangent at iteration {iterations}: {e}"),
                ));
            }
            let step_inf = dy.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let y_inf = y.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            if norm <= floor_ok && step_inf <= 4.0 * f64::EPSILON * y_inf {
                break; // tight mode: the step is below the rounding of u
            }
            let mut alpha = 1.0;
            let mut last_error;
            loop {
                for k in 0..n {
                    trial[k] = y[k] - alpha * dy[k];
                }
                match system.residual(&trial, &mut r_trial) {
                    Ok(()) if r_trial.iter().all(|v| v.is_finite()) => break,
                    Ok(()) => last_error = "the residual is not finite".into(),
                    Err(e) => last_error = e.to_string(),
                }
                alpha *= 0.5;
                if alpha < o.min_step {
                    return Err(fail(
                        FailureReason::LineSearchFailed,
                        iterations,
                        &history,
                        &r,
                        format!(
                            "no step down to {} of the Newton step can be evaluated at iteration {}: {last_error}",
                            o.min_step,
                            iterations + 1
                        ),
                    ));
                }
            }
            y.copy_from_slice(&trial);
            std::mem::swap(&mut r, &mut r_trial);
            let previous = norm;
            norm = norm2(&r);
            factored_at_y = false;
            iterations += 1;
            history.push(norm);
            log(ctx, iterations, norm, alpha);
            if ctx.tight && norm <= floor_ok && norm > 0.5 * previous {
                break; // tight mode: rounding stalls the decrease
            }
        }
        if o.factor_at_solution && !factored_at_y && iterations > 0 {
            factorizations += 1;
            if let Err(e) = system.factor_jacobian(y) {
                return Err(fail(
                    FailureReason::SingularJacobian,
                    iterations,
                    &history,
                    &r,
                    format!("converged, but the tangent at the solution cannot be factorized: {e}"),
                ));
            }
        }
        Ok(SolveReport { iterations, residual_norm: norm, residual_history: history, factorizations })
    }
}
