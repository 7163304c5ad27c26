//! Vectorized bracketed root finding for systems of independent scalar equations.

use super::common::{Evaluation, Monitor, Target, evaluate, norm2};
use super::params::{Bracket, BracketOptions};
use anguilla_graph::{FailureReason, NonlinearSolver, NonlinearSystem, SolveContext, SolveFailure, SolveReport};

/// Bracketed search for `R(y) = 0` when element `i` of `R` depends only on `y_i`.
///
/// Each element keeps a bracket `[lo_i, hi_i]` with a sign change of `R_i`; every iteration
/// evaluates the residual once at the vector of trial points. The trial point of an element is
/// the Illinois (modified regula falsi) point, replaced by the midpoint whenever the bracket
/// has not halved over the last two iterations, so convergence is superlinear on smooth roots
/// and never slower than about half the speed of bisection. The starting `y` is used when it
/// lies inside a bracket: its sign shrinks the bracket. An element stops moving once
/// `|R_i| ≤ target / √n`; the elements it holds fixed are checked to keep their residual, which
/// catches systems that are not elementwise independent.
///
/// # Errors
/// A [`SolveFailure`] with reason
/// - `NotConverged`: a bracket without a sign change (the detail lists the elements and their
///   end values), invalid or infinite brackets, a residual element that changed while its
///   unknown was held fixed (not independent), brackets that collapsed onto a sign change that
///   is not a root (a discontinuity), or the iteration limit;
/// - `NonFiniteResidual`: the residual could not be evaluated at a bracket end or trial point.
#[derive(Clone, Debug, Default)]
pub struct BracketedSearch {
    options: BracketOptions,
}

impl BracketedSearch {
    /// A bracketed search with `options`.
    ///
    /// # Panics
    /// If the options are out of range ([`BracketOptions::validate`] says which).
    #[track_caller]
    pub fn new(options: BracketOptions) -> Self {
        if let Err(e) = options.validate() {
            panic!("bracketed_search: invalid options: {e}");
        }
        BracketedSearch { options }
    }

    /// The options.
    pub fn options(&self) -> &BracketOptions {
        &self.options
    }
}

/// The brackets for `system` as configured.
fn brackets(bracket: &Bracket, system: &dyn NonlinearSystem) -> Result<(Vec<f64>, Vec<f64>), String> {
    let n = system.len();
    let (lo, hi) = match bracket {
        Bracket::Uniform { lo, hi } => (vec![*lo; n], vec![*hi; n]),
        Bracket::PerElement { lo, hi } => {
            if lo.len() != n || hi.len() != n {
                return Err(format!(
                    "per-element brackets have {} lower and {} upper ends for {n} unknowns",
                    lo.len(),
                    hi.len()
                ));
            }
            (lo.clone(), hi.clone())
        }
        Bracket::FromBounds => match (system.lower_bounds(), system.upper_bounds()) {
            (Some(lo), Some(hi)) if lo.len() == n && hi.len() == n => (lo.to_vec(), hi.to_vec()),
            _ => {
                return Err("brackets come from the bounds, but the system does not have lower and upper bounds for every unknown".to_string());
            }
        },
    };
    if let Some(i) = (0..n).find(|&i| !(lo[i].is_finite() && hi[i].is_finite() && lo[i] <= hi[i])) {
        return Err(format!("invalid bracket for y[{i}]: [{}, {}] (ends must be finite with lo <= hi)", lo[i], hi[i]));
    }
    Ok((lo, hi))
}

/// Which end of a bracket the last update kept (for the Illinois modification).
#[derive(Copy, Clone, PartialEq, Eq)]
enum Kept {
    Neither,
    Lo,
    Hi,
}

impl NonlinearSolver for BracketedSearch {
    fn name(&self) -> &'static str {
        "bracketed_search"
    }

    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        let o = &self.options;
        let n = system.len();
        assert_eq!(y.len(), n, "bracketed_search: `{}` has {n} unknowns but y has {} entries", system.label(), y.len());
        let settings = format!(
            "atol {:.1e}, rtol {:.1e}{}, at most {} iterations",
            o.atol,
            o.rtol,
            if ctx.tight { " (tight: 1e-13 relative)" } else { "" },
            o.max_iterations
        );
        let mut monitor = Monitor::new("bracketed_search", system, o.verbose, &settings);
        let (mut lo, mut hi) =
            brackets(&o.bracket, system).map_err(|e| monitor.fail(FailureReason::NotConverged, 0, None, e))?;

        // The starting point (clipped into the brackets) sets |R0| and may shrink the brackets.
        for i in 0..n {
            y[i] = y[i].clamp(lo[i], hi[i]);
        }
        let mut r = vec![0.0; n];
        let norm0 = match evaluate(system, y, &mut r) {
            Evaluation::Finite(norm) => norm,
            failure => {
                let detail = format!("at the starting point: {}", failure.describe());
                return Err(monitor.fail(FailureReason::NonFiniteResidual, 0, None, detail));
            }
        };
        monitor.record(ctx, 0, norm0, 0.0, "");
        let target = Target::new(o.atol, o.rtol, ctx.tight, norm0);
        let element_goal = target.goal / (n.max(1) as f64).sqrt();

        let mut f_lo = vec![0.0; n];
        let mut f_hi = vec![0.0; n];
        for (end, ends, values) in [("lower", &lo, &mut f_lo), ("upper", &hi, &mut f_hi)] {
            if let failure @ (Evaluation::Failed(_) | Evaluation::NonFinite(..)) = evaluate(system, ends, values) {
                let detail = format!("at the {end} bracket ends: {}", failure.describe());
                return Err(monitor.fail(FailureReason::NonFiniteResidual, 0, Some(&r), detail));
            }
        }
        let no_sign_change: Vec<usize> = (0..n).filter(|&i| f_lo[i] * f_hi[i] > 0.0).collect();
        if !no_sign_change.is_empty() {
            let listed: Vec<String> = no_sign_change
                .iter()
                .take(5)
                .map(|&i| format!("y[{i}] in [{}, {}]: R = {:.3e} and {:.3e}", lo[i], hi[i], f_lo[i], f_hi[i]))
                .collect();
            let detail = format!(
                "{} of {n} brackets have no sign change of the residual, so they may hold no root: {}{}",
                no_sign_change.len(),
                listed.join("; "),
                if no_sign_change.len() > 5 { "; ..." } else { "" }
            );
            return Err(monitor.fail(FailureReason::NotConverged, 0, Some(&r), detail));
        }

        // done[i]: y[i] is fixed (|R_i| small or the bracket collapsed); r_fixed[i] its residual.
        let mut done = vec![false; n];
        let mut kept = vec![Kept::Neither; n];
        let mut width_before = vec![f64::INFINITY; n];
        let mut width_last = vec![f64::INFINITY; n];
        for i in 0..n {
            if r[i].abs() <= element_goal {
                done[i] = true;
            } else if f_lo[i] == 0.0 {
                // A root at a bracket end: the degenerate bracket makes the next trial that end.
                hi[i] = lo[i];
            } else if f_hi[i] == 0.0 {
                lo[i] = hi[i];
            } else if y[i] > lo[i] && y[i] < hi[i] {
                if r[i] * f_lo[i] > 0.0 {
                    (lo[i], f_lo[i]) = (y[i], r[i]);
                } else {
                    (hi[i], f_hi[i]) = (y[i], r[i]);
                }
            }
        }
        let mut r_fixed = r.clone();
        let mut norm = norm0;
        let mut iterations = 0;
        let fixed_tolerance = 1e-6 * element_goal;
        while !target.met(norm) {
            if iterations == o.max_iterations {
                let open = done.iter().filter(|d| !**d).count();
                let detail = format!(
                    "|R| = {norm:.3e} after {iterations} iterations, target {:.3e}; {open} of {n} elements still bracketing",
                    target.goal
                );
                return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
            }
            let mut bisections = 0;
            for i in (0..n).filter(|&i| !done[i]) {
                let width = hi[i] - lo[i];
                let falsi = (lo[i] * f_hi[i] - hi[i] * f_lo[i]) / (f_hi[i] - f_lo[i]);
                let slow = width > 0.5 * width_before[i];
                y[i] = if slow || !(falsi > lo[i] && falsi < hi[i]) {
                    bisections += 1;
                    0.5 * (lo[i] + hi[i])
                } else {
                    falsi
                };
                width_before[i] = width_last[i];
                width_last[i] = width;
            }
            if let failure @ (Evaluation::Failed(_) | Evaluation::NonFinite(..)) = evaluate(system, y, &mut r) {
                let detail = format!("at the trial points of iteration {}: {}", iterations + 1, failure.describe());
                return Err(monitor.fail(FailureReason::NonFiniteResidual, iterations, None, detail));
            }
            iterations += 1;
            if let Some(i) =
                (0..n).find(|&i| done[i] && (r[i] - r_fixed[i]).abs() > fixed_tolerance.max(1e-12 * r_fixed[i].abs()))
            {
                let detail = format!(
                    "R[{i}] changed from {:.6e} to {:.6e} while y[{i}] was held fixed: the equations are not independent, use Newton",
                    r_fixed[i], r[i]
                );
                return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
            }
            for i in 0..n {
                if done[i] {
                    continue;
                }
                if r[i] == 0.0 || r[i].abs() <= element_goal {
                    done[i] = true;
                } else {
                    if r[i] * f_lo[i] > 0.0 {
                        (lo[i], f_lo[i]) = (y[i], r[i]);
                        if kept[i] == Kept::Hi {
                            f_hi[i] *= 0.5;
                        }
                        kept[i] = Kept::Hi;
                    } else {
                        (hi[i], f_hi[i]) = (y[i], r[i]);
                        if kept[i] == Kept::Lo {
                            f_lo[i] *= 0.5;
                        }
                        kept[i] = Kept::Lo;
                    }
                    let mid = 0.5 * (lo[i] + hi[i]);
                    if mid <= lo[i] || mid >= hi[i] {
                        // No float strictly inside: the bracket is as small as it gets.
                        done[i] = true;
                    }
                }
                r_fixed[i] = r[i];
            }
            norm = norm2(&r);
            let open = done.iter().filter(|d| !**d).count();
            let note = format!("{open} open, {bisections} bisections");
            monitor.record(ctx, iterations, norm, 1.0, &note);
            if open == 0 && !target.met(norm) {
                if target.met_at_rounding_floor(norm) {
                    let how = " (tight; every bracket is down to adjacent floats)";
                    return finish(o, system, y, &r, (iterations, norm, how), &monitor);
                }
                let jumps: Vec<String> = (0..n)
                    .filter(|&i| r[i].abs() > element_goal)
                    .take(5)
                    .map(|i| format!("y[{i}] = {:.17e}: R = {:.3e}", y[i], r[i]))
                    .collect();
                let detail = format!(
                    "every bracket collapsed, but |R| = {norm:.3e} > {:.3e}: the residual changes sign without a root (a discontinuity) at {}",
                    target.goal,
                    jumps.join("; ")
                );
                return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
            }
        }
        finish(o, system, y, &r, (iterations, norm, ""), &monitor)
    }
}

fn finish(
    o: &BracketOptions,
    system: &mut dyn NonlinearSystem,
    y: &[f64],
    r: &[f64],
    (iterations, norm, how): (usize, f64, &str),
    monitor: &Monitor,
) -> Result<SolveReport, SolveFailure> {
    let mut factorizations = 0;
    if o.factor_at_solution {
        factorizations = 1;
        if let Err(e) = system.factor_jacobian(y) {
            let detail = format!(
                "converged (|R| = {norm:.3e}), but dR/dy at the solution could not be factorized, so its derivatives do not exist: {e}"
            );
            return Err(monitor.fail(FailureReason::SingularJacobian, iterations, Some(r), detail));
        }
    }
    monitor.converged(iterations, factorizations, how);
    Ok(SolveReport { iterations, residual_norm: norm, residual_history: monitor.history.clone(), factorizations })
}
