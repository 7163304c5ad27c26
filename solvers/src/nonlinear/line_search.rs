//! Backtracking (Armijo) line search along a Newton step, with bound enforcement and recovery
//! from trial points where the residual cannot be evaluated. Shared by Newton (full system) and
//! the block solvers (one block moves, its residual block is the merit).

use super::common::{Bounds, Evaluation, count, evaluate, norm2};
use super::params::BoundEnforcement;
use anguilla_graph::{FailureReason, NonlinearSystem};
use std::ops::Range;

/// Step-length settings.
#[derive(Copy, Clone, Debug)]
pub(crate) struct StepRule {
    /// Armijo backtracking (`false`: take the first trial whatever it gives).
    pub(crate) armijo: bool,
    pub(crate) sufficient_decrease: f64,
    pub(crate) backtrack_factor: f64,
    pub(crate) min_step: f64,
    pub(crate) bounds: BoundEnforcement,
}

/// The state a line search starts from.
pub(crate) struct Start<'a> {
    /// The current full state.
    pub(crate) y: &'a [f64],
    /// The unknowns that move.
    pub(crate) range: Range<usize>,
    /// The step for `range`.
    pub(crate) dy: &'a [f64],
    /// The residual entries whose norm is the merit function.
    pub(crate) merit_range: Range<usize>,
    /// The merit at `y`.
    pub(crate) merit0: f64,
}

/// A successful line search: `y_trial` / `r_trial` hold the accepted state and its residual.
#[derive(Debug)]
pub(crate) struct Accepted {
    /// The accepted step length.
    pub(crate) alpha: f64,
    /// The merit at the accepted state.
    pub(crate) merit: f64,
    /// `‖R‖₂` of the whole residual at the accepted state.
    pub(crate) norm: f64,
    /// Rejected trial step lengths.
    pub(crate) backtracks: usize,
    /// Trials whose residual could not be evaluated or was not finite.
    pub(crate) failed_evaluations: usize,
    /// Components of the step clipped by the bounds at the accepted length.
    pub(crate) clipped: usize,
}

impl Accepted {
    /// A note for the verbose table.
    pub(crate) fn note(&self) -> String {
        let mut parts = Vec::new();
        if self.backtracks > 0 {
            parts.push(count(self.backtracks, "backtrack", "backtracks"));
        }
        if self.failed_evaluations > 0 {
            parts.push(format!("{} failed", count(self.failed_evaluations, "trial evaluation", "trial evaluations")));
        }
        if self.clipped > 0 {
            parts.push(format!("{} held at bounds", count(self.clipped, "component", "components")));
        }
        parts.join(", ")
    }
}

/// A failed line search: why, and what was tried.
#[derive(Debug)]
pub(crate) struct Rejected {
    pub(crate) reason: FailureReason,
    pub(crate) detail: String,
}

/// Searches along `start.dy` for a step length that satisfies the Armijo condition on the merit
/// `‖R[merit_range]‖²`: `merit(α)² ≤ (1 − 2cα) · merit0²` (the Newton model's decrease, since
/// the directional derivative of `½‖R‖²` along the Newton step is `−‖R‖²`).
///
/// Trial points are `y + α·dy` on `range`, clipped into the bounds; with
/// [`BoundEnforcement::Shorten`] the first trial length is the largest that stays inside.
pub(crate) fn line_search(
    system: &mut dyn NonlinearSystem,
    bounds: &Bounds,
    rule: &StepRule,
    start: &Start<'_>,
    y_trial: &mut [f64],
    r_trial: &mut [f64],
) -> Result<Accepted, Rejected> {
    let Start { y, range, dy, merit_range, merit0 } = start;
    let offset = range.start;
    let mut alpha = 1.0;
    if rule.bounds == BoundEnforcement::Shorten && bounds.any() {
        let alpha_max = bounds.max_step(&y[range.clone()], dy, offset);
        // A zero-length step (a component on its bound, pointing out) falls back to projection.
        if alpha_max >= rule.min_step {
            alpha = alpha_max;
        }
    }
    y_trial.copy_from_slice(y);
    let mut backtracks = 0;
    let mut failed_evaluations = 0;
    let mut last_failure = String::new();
    let mut best: Option<(f64, f64)> = None;
    let mut first = true;
    loop {
        let moving = &mut y_trial[range.clone()];
        for ((t, &yi), &di) in moving.iter_mut().zip(&y[range.clone()]).zip(dy.iter()) {
            *t = yi + alpha * di;
        }
        bounds.project(moving, offset);
        let clipped = moving
            .iter()
            .zip(&y[range.clone()])
            .zip(dy.iter())
            .filter(|&((&t, &yi), &di)| t != yi + alpha * di)
            .count();
        if first && moving.iter().zip(&y[range.clone()]).all(|(t, yi)| t == yi) {
            return Err(Rejected {
                reason: FailureReason::LineSearchFailed,
                detail: format!(
                    "the Newton step is blocked by the bounds: all {} moving unknowns stay where they are ({clipped} sit on a bound with the step pointing outwards)",
                    range.len()
                ),
            });
        }
        first = false;
        match evaluate(system, y_trial, r_trial) {
            Evaluation::Finite(norm) => {
                let merit =
                    if merit_range.len() == r_trial.len() { norm } else { norm2(&r_trial[merit_range.clone()]) };
                if !rule.armijo || merit * merit <= (1.0 - 2.0 * rule.sufficient_decrease * alpha) * merit0 * merit0 {
                    return Ok(Accepted { alpha, merit, norm, backtracks, failed_evaluations, clipped });
                }
                if best.is_none_or(|(m, _)| merit < m) {
                    best = Some((merit, alpha));
                }
            }
            failure => {
                failed_evaluations += 1;
                last_failure = failure.describe();
                if !rule.armijo {
                    return Err(Rejected {
                        reason: FailureReason::NonFiniteResidual,
                        detail: format!("at the full step (no line search): {last_failure}"),
                    });
                }
            }
        }
        if alpha * rule.backtrack_factor < rule.min_step {
            break;
        }
        alpha *= rule.backtrack_factor;
        backtracks += 1;
    }
    let tried = backtracks + 1;
    match best {
        Some((merit, at)) => {
            let mut detail = format!(
                "no step length from 1 down to {alpha:.3e} decreased |R| enough ({tried} tried; |R| = {merit0:.6e} at the current state, best trial {merit:.6e} at step {at:.3e})"
            );
            if failed_evaluations > 0 {
                let failed = count(failed_evaluations, "trial evaluation", "trial evaluations");
                detail.push_str(&format!("; {failed} failed, the last: {last_failure}"));
            }
            Err(Rejected { reason: FailureReason::LineSearchFailed, detail })
        }
        None => Err(Rejected {
            reason: FailureReason::NonFiniteResidual,
            detail: format!(
                "the residual could not be evaluated at any of {tried} trial points along the step (step lengths 1 down to {alpha:.3e}); the last: {last_failure}"
            ),
        }),
    }
}
