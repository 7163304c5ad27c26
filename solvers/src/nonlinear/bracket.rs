//! Vectorized bracketed root finding for systems of independent scalar equations.

use super::common::{Evaluation, Monitor, Target, evaluate, norm2};
use super::params::{Bracket, BracketOptions};
use anguilla_graph::{FailureReason, NonlinearSolver, NonlinearSystem, SolveContext, SolveFailure, SolveReport};

/// Bracketed search for `R(y) = 0` when element `i` of `R` depends only on `y_i`.
///
/// Each element keeps a bracket `[lo_i, hi_i]` with a sign change of `R_i`; every iteration
/// evaluates the residual once at the vector of trial points. Each element runs Brent's method
/// (inverse quadratic interpolation or secant steps, safeguarded by bisection), so convergence
/// is superlinear on smooth roots and the bracket keeps shrinking on rough ones. The starting
/// `y` is used when it lies inside a bracket: its sign shrinks the bracket. An element stops moving once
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
        let (lo, hi) =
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
        let target = Target::new(o.atol, ctx.rtol(o.rtol), ctx.tight, ctx.relative_to(norm0));
        let element_goal = target.goal / (n.max(1) as f64).sqrt();
        let fixed_tolerance = 1e-6 * element_goal;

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

        if target.met(norm0) {
            return finish(o, system, y, &r, (0, norm0, ""), &monitor);
        }
        let mut elements: Vec<Brent> = (0..n).map(|i| Brent::new(lo[i], hi[i], f_lo[i], f_hi[i])).collect();
        // r_fixed[i]: the residual of a finished element, once evaluated at its final point.
        let mut r_fixed: Vec<Option<f64>> = vec![None; n];
        // Whether y has changed since the residual in r was evaluated.
        let mut stale = false;
        for (i, e) in elements.iter_mut().enumerate() {
            if e.done {
                // A root at a bracket end.
                y[i] = e.b;
                stale = true;
            } else if r[i].abs() <= element_goal {
                e.finish_at(y[i], r[i]);
                r_fixed[i] = Some(r[i]);
            } else if y[i] > lo[i] && y[i] < hi[i] {
                e.shrink(y[i], r[i]);
            }
        }
        let mut norm = norm0;
        let mut iterations = 0;
        loop {
            let mut bisections = 0;
            let mut moved = std::mem::take(&mut stale);
            for (i, e) in elements.iter_mut().enumerate() {
                if e.done {
                    continue;
                }
                match e.next_point(element_goal) {
                    Some((x, bisection)) => {
                        y[i] = x;
                        bisections += usize::from(bisection);
                    }
                    None => y[i] = e.b,
                }
                moved = true;
            }
            let open = elements.iter().filter(|e| !e.done).count();
            if open == 0 && !moved {
                break;
            }
            if iterations == o.max_iterations {
                let detail =
                    format!("the target is |R| <= {:.3e}; {open} of {n} elements still bracketing", target.goal);
                return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
            }
            if let failure @ (Evaluation::Failed(_) | Evaluation::NonFinite(..)) = evaluate(system, y, &mut r) {
                let detail = format!("at the trial points of iteration {}: {}", iterations + 1, failure.describe());
                return Err(monitor.fail(FailureReason::NonFiniteResidual, iterations, None, detail));
            }
            iterations += 1;
            for (i, e) in elements.iter_mut().enumerate() {
                match (e.done, r_fixed[i]) {
                    (true, Some(fixed)) if (r[i] - fixed).abs() > fixed_tolerance.max(1e-12 * fixed.abs()) => {
                        let detail = format!(
                            "R[{i}] changed from {fixed:.6e} to {:.6e} while y[{i}] was held fixed: the equations are not independent, use Newton",
                            r[i]
                        );
                        return Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail));
                    }
                    (true, Some(_)) => {}
                    (true, None) => r_fixed[i] = Some(r[i]),
                    (false, _) => e.update(r[i]),
                }
            }
            norm = norm2(&r);
            let open = elements.iter().filter(|e| !e.done).count();
            monitor.record(ctx, iterations, norm, 1.0, &format!("{open} open, {bisections} bisections"));
            if target.met(norm) {
                return finish(o, system, y, &r, (iterations, norm, ""), &monitor);
            }
        }
        // Every element has stopped at its best point, but the norm target is not met.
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
        Err(monitor.fail(FailureReason::NotConverged, iterations, Some(&r), detail))
    }
}

/// Brent's method for one element (after Brent 1973 / `zbrent`): `b` is the best point,
/// `[b, c]` (either order) brackets the root, `a` is the previous `b`; `d` and `e` are the
/// last two step sizes. Each iteration proposes one point by inverse quadratic interpolation or
/// secant, falling back to bisection when the interpolated step is not clearly shrinking.
#[derive(Clone, Debug)]
struct Brent {
    a: f64,
    b: f64,
    c: f64,
    fa: f64,
    fb: f64,
    fc: f64,
    d: f64,
    e: f64,
    done: bool,
}

impl Brent {
    fn new(lo: f64, hi: f64, f_lo: f64, f_hi: f64) -> Self {
        let mut e = Brent { a: lo, b: hi, c: hi, fa: f_lo, fb: f_hi, fc: f_hi, d: hi - lo, e: hi - lo, done: false };
        if f_lo == 0.0 {
            e.finish_at(lo, 0.0);
        } else if f_hi == 0.0 {
            e.finish_at(hi, 0.0);
        }
        e
    }

    /// Stops at `x` (residual `fx`).
    fn finish_at(&mut self, x: f64, fx: f64) {
        self.b = x;
        self.fb = fx;
        self.done = true;
    }

    /// Replaces the end of `[a, b]` that has the sign of `fx` by `x` (a warm start inside).
    fn shrink(&mut self, x: f64, fx: f64) {
        if fx * self.fa > 0.0 {
            (self.a, self.fa) = (x, fx);
        } else {
            (self.b, self.fb) = (x, fx);
        }
        (self.c, self.fc) = (self.b, self.fb);
        self.d = self.b - self.a;
        self.e = self.d;
    }

    /// The next trial point and whether it is a bisection; `None` (and `done`) when `b` is
    /// good enough or the bracket is down to adjacent floats.
    fn next_point(&mut self, goal: f64) -> Option<(f64, bool)> {
        if self.fb * self.fc > 0.0 {
            (self.c, self.fc) = (self.a, self.fa);
            self.d = self.b - self.a;
            self.e = self.d;
        }
        if self.fc.abs() < self.fb.abs() {
            (self.a, self.fa) = (self.b, self.fb);
            (self.b, self.fb) = (self.c, self.fc);
            (self.c, self.fc) = (self.a, self.fa);
        }
        let tol = 2.0 * f64::EPSILON * self.b.abs() + f64::MIN_POSITIVE;
        let xm = 0.5 * (self.c - self.b);
        if self.fb.abs() <= goal || xm.abs() <= tol {
            self.done = true;
            return None;
        }
        let mut bisection = true;
        if self.e.abs() >= tol && self.fa.abs() > self.fb.abs() {
            let s = self.fb / self.fa;
            let (mut p, mut q);
            if self.a == self.c {
                p = 2.0 * xm * s;
                q = 1.0 - s;
            } else {
                let qa = self.fa / self.fc;
                let r = self.fb / self.fc;
                p = s * (2.0 * xm * qa * (qa - r) - (self.b - self.a) * (r - 1.0));
                q = (qa - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            }
            p = p.abs();
            if 2.0 * p < (3.0 * xm * q - (tol * q).abs()).min((self.e * q).abs()) {
                self.e = self.d;
                self.d = p / q;
                bisection = false;
            }
        }
        if bisection {
            self.d = xm;
            self.e = xm;
        }
        (self.a, self.fa) = (self.b, self.fb);
        self.b += if self.d.abs() > tol { self.d } else { tol.copysign(xm) };
        Some((self.b, bisection))
    }

    /// Takes the residual at the point `next_point` proposed.
    fn update(&mut self, fb: f64) {
        self.fb = fb;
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
