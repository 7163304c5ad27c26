//! Gauss–Seidel and Jacobi block iterations over a system's state blocks, each block advanced
//! by Newton steps on its diagonal block `∂R_b/∂y_b` with the other blocks held fixed.

use super::common::{Bounds, Evaluation, Monitor, Target, evaluate, norm2};
use super::line_search::{Start, StepRule, line_search};
use super::params::{BlockOptions, BoundEnforcement};
use anguilla_graph::{
    FailureReason, JacobianError, NonlinearSolver, NonlinearSystem, SolveContext, SolveFailure, SolveReport,
};
use std::ops::Range;

/// Nonlinear block Gauss–Seidel: blocks are updated in order, each seeing the newest values of
/// the blocks before it.
///
/// Each block takes up to [`BlockOptions::inner_iterations`] Newton steps on `∂R_b/∂y_b`
/// (through `factor_block` / `solve_block`) with Armijo backtracking on `‖R_b‖` and the
/// system's bounds. With [`BlockOptions::aitken`] the sweep's update `Δₖ` is relaxed by
/// `θₖ = θₖ₋₁ (1 − (Δₖ − Δₖ₋₁)·Δₖ / ‖Δₖ − Δₖ₋₁‖²)`, clipped to
/// `[aitken_min, aitken_max]` (Irons–Tuck / Aitken, as in OpenMDAO's NonlinearBlockGS). The log's
/// step length is `θ` (1 without relaxation).
///
/// The blocks of `NonlinearSystem::blocks()` must partition the unknowns. On success the system's
/// last factorization is the full `∂R/∂y` at the solution (see
/// [`BlockOptions::factor_at_solution`]).
///
/// # Errors
/// As [`Newton`](crate::Newton): `NotConverged` at the sweep limit (or for blocks that do not
/// partition the unknowns), `SingularJacobian` when a diagonal block cannot be factorized (the
/// detail names the block), `NonFiniteResidual` when the residual cannot be evaluated at the
/// start. A block whose line search stalls keeps its value for that sweep.
#[derive(Clone, Debug, Default)]
pub struct GaussSeidel {
    options: BlockOptions,
}

/// Nonlinear block Jacobi: every block is updated from the previous sweep's values of all the
/// others, then all updates are applied together.
///
/// Blocks are advanced as in [`GaussSeidel`] (without Aitken relaxation).
///
/// # Errors
/// As [`GaussSeidel`]; also `NonFiniteResidual` when the residual cannot be evaluated at the
/// combined update of a sweep.
#[derive(Clone, Debug, Default)]
pub struct Jacobi {
    options: BlockOptions,
}

impl GaussSeidel {
    /// A Gauss–Seidel solver with `options`.
    ///
    /// # Panics
    /// If the options are out of range ([`BlockOptions::validate`] says which).
    #[track_caller]
    pub fn new(options: BlockOptions) -> Self {
        if let Err(e) = options.validate() {
            panic!("gauss_seidel: invalid options: {e}");
        }
        GaussSeidel { options }
    }

    /// The options.
    pub fn options(&self) -> &BlockOptions {
        &self.options
    }
}

impl Jacobi {
    /// A Jacobi solver with `options`.
    ///
    /// # Panics
    /// If the options are out of range ([`BlockOptions::validate`] says which).
    #[track_caller]
    pub fn new(options: BlockOptions) -> Self {
        if let Err(e) = options.validate() {
            panic!("jacobi: invalid options: {e}");
        }
        Jacobi { options }
    }

    /// The options.
    pub fn options(&self) -> &BlockOptions {
        &self.options
    }
}

impl NonlinearSolver for GaussSeidel {
    fn name(&self) -> &'static str {
        "gauss_seidel"
    }

    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        run(&self.options, Scheme::GaussSeidel, system, y, ctx)
    }
}

impl NonlinearSolver for Jacobi {
    fn name(&self) -> &'static str {
        "jacobi"
    }

    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        run(&self.options, Scheme::Jacobi, system, y, ctx)
    }
}

#[derive(Copy, Clone, PartialEq, Eq)]
enum Scheme {
    GaussSeidel,
    Jacobi,
}

/// Buffers of the inner block Newton steps.
struct Work {
    dy: Vec<f64>,
    y_trial: Vec<f64>,
    r_trial: Vec<f64>,
}

/// What one block's inner steps did.
#[derive(Default)]
struct BlockStats {
    steps: usize,
    factorizations: usize,
    stalled: bool,
}

/// Newton steps on block `b` of `w` (the other blocks fixed); `r`/`norm` hold `R(w)` on entry
/// and are kept current.
#[allow(clippy::too_many_arguments)]
fn advance_block(
    system: &mut dyn NonlinearSystem,
    bounds: &Bounds,
    rule: &StepRule,
    options: &BlockOptions,
    (b, range): (usize, Range<usize>),
    goal: f64,
    w: &mut [f64],
    r: &mut Vec<f64>,
    norm: &mut f64,
    work: &mut Work,
) -> Result<BlockStats, String> {
    let mut stats = BlockStats::default();
    let mut merit = norm2(&r[range.clone()]);
    let goal = goal.max(options.inner_rtol * merit);
    while merit > goal && stats.steps < options.inner_iterations {
        stats.factorizations += 1;
        system.factor_block(b, w).map_err(|e| match e {
            JacobianError::Linear(e) => format!("factorizing diagonal block {b} (unknowns {range:?}): {e}"),
            JacobianError::Eval(e) => format!("evaluating diagonal block {b} (unknowns {range:?}): {e}"),
        })?;
        let dy = &mut work.dy[..range.len()];
        dy.copy_from_slice(&r[range.clone()]);
        system.solve_block(b, dy).map_err(|e| format!("solving with diagonal block {b} (unknowns {range:?}): {e}"))?;
        dy.iter_mut().for_each(|d| *d = -*d);
        if dy.iter().any(|d| !d.is_finite()) {
            return Err(format!("the Newton step of block {b} (unknowns {range:?}) is not finite"));
        }
        let start = Start { y: w, range: range.clone(), dy, merit_range: range.clone(), merit0: merit };
        match line_search(system, bounds, rule, &start, &mut work.y_trial, &mut work.r_trial) {
            Ok(step) => {
                w[range.clone()].copy_from_slice(&work.y_trial[range.clone()]);
                std::mem::swap(r, &mut work.r_trial);
                merit = step.merit;
                *norm = step.norm;
                stats.steps += 1;
            }
            Err(_) => {
                stats.stalled = true;
                break;
            }
        }
    }
    Ok(stats)
}

/// Checks that `blocks` partition `0..n`.
fn check_blocks(blocks: &[Range<usize>], n: usize) -> Result<(), String> {
    let mut sorted: Vec<Range<usize>> = blocks.to_vec();
    sorted.sort_by_key(|r| r.start);
    let mut next = 0;
    for r in &sorted {
        if r.start != next || r.end <= r.start {
            return Err(format!("the blocks {blocks:?} do not partition the {n} unknowns into non-empty ranges"));
        }
        next = r.end;
    }
    if next != n {
        return Err(format!("the blocks {blocks:?} do not partition the {n} unknowns into non-empty ranges"));
    }
    Ok(())
}

fn run(
    o: &BlockOptions,
    scheme: Scheme,
    system: &mut dyn NonlinearSystem,
    y: &mut [f64],
    ctx: &mut SolveContext<'_>,
) -> Result<SolveReport, SolveFailure> {
    let solver = match scheme {
        Scheme::GaussSeidel => "gauss_seidel",
        Scheme::Jacobi => "jacobi",
    };
    let n = system.len();
    assert_eq!(y.len(), n, "{solver}: `{}` has {n} unknowns but y has {} entries", system.label(), y.len());
    let blocks = system.blocks();
    let aitken = o.aitken && scheme == Scheme::GaussSeidel;
    let settings = format!(
        "{} blocks, atol {:.1e}, rtol {:.1e}{}, at most {} sweeps{}",
        blocks.len(),
        o.atol,
        o.rtol,
        if ctx.tight { " (tight: 1e-13 relative)" } else { "" },
        o.max_iterations,
        if aitken { ", Aitken relaxation" } else { "" }
    );
    let mut monitor = Monitor::new(solver, system, o.verbose, &settings);
    check_blocks(&blocks, n).map_err(|e| monitor.fail(FailureReason::NotConverged, 0, None, e))?;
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
    let block_goal = target.goal / (blocks.len() as f64).sqrt();
    let rule = StepRule {
        armijo: true,
        sufficient_decrease: 1e-4,
        backtrack_factor: 0.5,
        min_step: 1e-6,
        bounds: BoundEnforcement::Project,
    };
    let max_block = blocks.iter().map(|b| b.len()).max().unwrap_or(0);
    let mut work = Work { dy: vec![0.0; max_block], y_trial: vec![0.0; n], r_trial: vec![0.0; n] };
    let mut factorizations = 0;
    let mut iterations = 0;
    // Jacobi: the previous sweep's state and residual, and the next state.
    let mut y_prev = vec![0.0; n];
    let mut r_prev = vec![0.0; n];
    let mut y_next = vec![0.0; n];
    // Aitken: the sweep's start, its unrelaxed update and the previous one.
    let mut theta = 1.0;
    let mut delta = vec![0.0; n];
    let mut delta_prev: Option<Vec<f64>> = None;
    let mut y_gs = vec![0.0; n];
    let mut r_gs = vec![0.0; n];

    while !target.met(norm) {
        if iterations == o.max_iterations {
            let detail = format!(
                "sweep limit reached; the target is |R| <= {:.3e} (|R0| = {:.3e})",
                target.goal,
                ctx.relative_to(monitor.history[0])
            );
            return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
        }
        let mut stalled = Vec::new();
        y_prev.copy_from_slice(y);
        r_prev.copy_from_slice(&r);
        for (b, range) in blocks.iter().enumerate() {
            let result = match scheme {
                Scheme::GaussSeidel => advance_block(
                    system,
                    &bounds,
                    &rule,
                    o,
                    (b, range.clone()),
                    block_goal,
                    y,
                    &mut r,
                    &mut norm,
                    &mut work,
                ),
                Scheme::Jacobi => {
                    y_next[range.clone()].copy_from_slice(&y_prev[range.clone()]);
                    y.copy_from_slice(&y_prev);
                    r.copy_from_slice(&r_prev);
                    let result = advance_block(
                        system,
                        &bounds,
                        &rule,
                        o,
                        (b, range.clone()),
                        block_goal,
                        y,
                        &mut r,
                        &mut norm,
                        &mut work,
                    );
                    y_next[range.clone()].copy_from_slice(&y[range.clone()]);
                    result
                }
            };
            match result {
                Ok(stats) => {
                    factorizations += stats.factorizations;
                    if stats.stalled {
                        stalled.push(b);
                    }
                }
                Err(detail) => {
                    if scheme == Scheme::Jacobi {
                        y.copy_from_slice(&y_prev);
                        r.copy_from_slice(&r_prev);
                    }
                    let detail = format!("in sweep {}: {detail}", iterations + 1);
                    return Err(monitor.fail(FailureReason::SingularJacobian, iterations, Some(&r), detail));
                }
            }
        }
        if scheme == Scheme::Jacobi {
            y.copy_from_slice(&y_next);
            match evaluate(system, y, &mut r) {
                Evaluation::Finite(new_norm) => norm = new_norm,
                failure => {
                    let detail = format!("at the combined update of sweep {}: {}", iterations + 1, failure.describe());
                    y.copy_from_slice(&y_prev);
                    return Err(monitor.fail(FailureReason::NonFiniteResidual, iterations, Some(&r_prev), detail));
                }
            }
        }
        if aitken {
            for i in 0..n {
                delta[i] = y[i] - y_prev[i];
            }
            if let Some(prev) = &delta_prev {
                let (mut num, mut den) = (0.0, 0.0);
                for i in 0..n {
                    let d = delta[i] - prev[i];
                    num += d * delta[i];
                    den += d * d;
                }
                if den > 0.0 {
                    theta = (theta * (1.0 - num / den)).clamp(o.aitken_min, o.aitken_max);
                }
            }
            delta_prev = Some(delta.clone());
            if theta != 1.0 {
                y_gs.copy_from_slice(y);
                r_gs.copy_from_slice(&r);
                for i in 0..n {
                    y[i] = y_prev[i] + theta * delta[i];
                }
                bounds.project(y, 0);
                match evaluate(system, y, &mut r) {
                    Evaluation::Finite(relaxed) => norm = relaxed,
                    _ => {
                        // The relaxed point is outside the residual's domain: keep the plain update.
                        y.copy_from_slice(&y_gs);
                        r.copy_from_slice(&r_gs);
                        theta = 1.0;
                    }
                }
            }
        }
        iterations += 1;
        if y[..] == y_prev[..] {
            if target.met_at_rounding_floor(norm) {
                monitor.record(ctx, iterations, norm, theta, "no block moves: rounding floor");
                break;
            }
            let detail = format!(
                "sweep {iterations} left every block where it was (|R| = {norm:.3e}, target {:.3e}): the line search stalled in blocks {stalled:?}",
                target.goal
            );
            return Err(monitor.fail(FailureReason::LineSearchFailed, iterations, Some(&r), detail));
        }
        let note =
            if stalled.is_empty() { String::new() } else { format!("line search stalled in blocks {stalled:?}") };
        monitor.record(ctx, iterations, norm, theta, &note);
    }
    if o.factor_at_solution {
        factorizations += 1;
        if let Err(e) = system.factor_jacobian(y) {
            let detail = format!(
                "converged (|R| = {norm:.3e}), but dR/dy at the solution could not be factorized, so its derivatives do not exist: {e}"
            );
            return Err(monitor.fail(FailureReason::SingularJacobian, iterations, Some(&r), detail));
        }
    }
    monitor.converged(iterations, factorizations, "");
    Ok(SolveReport { iterations, residual_norm: norm, residual_history: monitor.history, factorizations })
}

#[cfg(test)]
mod tests {
    use super::check_blocks;

    #[test]
    #[allow(clippy::single_range_in_vec_init, reason = "one block that covers only part of the unknowns")]
    fn blocks_must_partition_the_unknowns() {
        assert!(check_blocks(&[0..2, 2..5], 5).is_ok());
        assert!(check_blocks(&[2..5, 0..2], 5).is_ok());
        assert!(check_blocks(&[0..2, 3..5], 5).is_err());
        assert!(check_blocks(&[0..3, 2..5], 5).is_err());
        assert!(check_blocks(&[0..2], 5).is_err());
        assert!(check_blocks(&[0..0, 0..5], 5).is_err());
    }
}
