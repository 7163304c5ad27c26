//! Pieces every nonlinear solver shares: the convergence target, the residual history and log
//! (the `ctx.log` callback and the verbose stderr table), failure reports, and bounds.

use anguilla_graph::{EvalError, FailureReason, IterationLog, NonlinearSystem, SolveContext, SolveFailure};

/// Relative target of a tight solve (derivative checks).
pub(crate) const TIGHT_RTOL: f64 = 1e-13;

/// How many of the largest residual entries a failure reports.
pub(crate) const N_WORST: usize = 5;

/// `"1 backtrack"`, `"3 backtracks"`: a count with its noun, plural when needed.
pub(crate) fn count(n: usize, singular: &str, plural: &str) -> String {
    format!("{n} {}", if n == 1 { singular } else { plural })
}

/// The Euclidean norm.
pub(crate) fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The max norm (`NaN` if any entry is `NaN`).
pub(crate) fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| if x.is_nan() || m.is_nan() { f64::NAN } else { m.max(x.abs()) })
}

/// The `N_WORST` entries of largest magnitude (non-finite ones first), largest first.
pub(crate) fn worst_entries(r: &[f64]) -> Vec<(usize, f64)> {
    let key = |v: f64| if v.is_finite() { v.abs() } else { f64::INFINITY };
    let mut worst: Vec<(usize, f64)> = Vec::with_capacity(N_WORST + 1);
    for (i, &v) in r.iter().enumerate() {
        if worst.len() == N_WORST && key(v) <= key(worst[N_WORST - 1].1) {
            continue;
        }
        let at = worst.iter().position(|&(_, w)| key(v) > key(w)).unwrap_or(worst.len());
        worst.insert(at, (i, v));
        worst.truncate(N_WORST);
    }
    worst
}

/// The first non-finite entry, if any.
pub(crate) fn first_non_finite(r: &[f64]) -> Option<(usize, f64)> {
    r.iter().position(|v| !v.is_finite()).map(|i| (i, r[i]))
}

/// The convergence target of one solve.
#[derive(Copy, Clone, Debug)]
pub(crate) struct Target {
    /// The norm to reach.
    pub(crate) goal: f64,
    /// The ordinary (non-tight) target; in tight mode a solve stopped by rounding above `goal`
    /// but below this one counts as converged.
    pub(crate) ordinary: f64,
    /// Whether the solve is tight.
    pub(crate) tight: bool,
}

impl Target {
    pub(crate) fn new(atol: f64, rtol: f64, tight: bool, norm0: f64) -> Self {
        let ordinary = atol.max(rtol * norm0);
        let goal = if tight { ordinary.min(TIGHT_RTOL * norm0) } else { ordinary };
        Target { goal, ordinary, tight }
    }

    pub(crate) fn met(&self, norm: f64) -> bool {
        norm <= self.goal
    }

    /// Whether a solve that cannot make further progress may stop as converged.
    pub(crate) fn met_at_rounding_floor(&self, norm: f64) -> bool {
        self.tight && norm <= self.ordinary
    }
}

/// The residual history and the per-iteration log of one solve.
pub(crate) struct Monitor {
    solver: &'static str,
    label: String,
    verbose: bool,
    pub(crate) history: Vec<f64>,
}

impl Monitor {
    /// Starts the log; `settings` is printed in the verbose header.
    pub(crate) fn new(solver: &'static str, system: &dyn NonlinearSystem, verbose: bool, settings: &str) -> Self {
        let label = system.label().to_string();
        if verbose {
            eprintln!("{solver} `{label}`: {}, {settings}", count(system.len(), "unknown", "unknowns"));
            eprintln!("{:>5}  {:>12}  {:>10}  {:>8}  note", "iter", "|R|", "|R|/|R0|", "step");
        }
        Monitor { solver, label, verbose, history: Vec::new() }
    }

    /// Records the norm after `iteration` (0 = the start) with its step length and a note for
    /// the verbose table.
    pub(crate) fn record(&mut self, ctx: &mut SolveContext<'_>, iteration: usize, norm: f64, step: f64, note: &str) {
        self.history.push(norm);
        if let Some(log) = ctx.log.as_mut() {
            (*log)(&IterationLog { label: self.label.clone(), iteration, residual_norm: norm, step_length: step });
        }
        if self.verbose {
            let relative = norm / self.history[0];
            let step = if iteration == 0 { "-".to_string() } else { format!("{step:.4}") };
            eprintln!("{iteration:>5}  {norm:>12.4e}  {relative:>10.3e}  {step:>8}  {note}");
        }
    }

    /// The last recorded norm.
    pub(crate) fn last(&self) -> f64 {
        self.history.last().copied().unwrap_or(f64::NAN)
    }

    /// Prints the verbose summary of a converged solve.
    pub(crate) fn converged(&self, iterations: usize, factorizations: usize, how: &str) {
        if self.verbose {
            let norm = self.last();
            eprintln!(
                "{} `{}`: converged{how} in {iterations} iterations, |R| = {norm:.3e} (|R|/|R0| = {:.3e}), {factorizations} factorizations",
                self.solver,
                self.label,
                norm / self.history[0]
            );
        }
    }

    /// Builds the failure report (with the worst entries of `r`, the residual at the returned
    /// state, when it is known) and prints it when verbose.
    pub(crate) fn fail(
        &self,
        reason: FailureReason,
        iterations: usize,
        r: Option<&[f64]>,
        detail: impl Into<String>,
    ) -> SolveFailure {
        let failure = SolveFailure {
            operation: self.label.clone(),
            reason,
            iterations,
            residual_history: self.history.clone(),
            worst_entries: r.map(worst_entries).unwrap_or_default(),
            detail: detail.into(),
        };
        if self.verbose {
            eprintln!("{}: {failure}", self.solver);
        }
        failure
    }
}

/// The outcome of evaluating a residual at a trial state.
pub(crate) enum Evaluation {
    /// Finite residual, with its norm.
    Finite(f64),
    /// The system returned an error.
    Failed(EvalError),
    /// The residual has a non-finite entry.
    NonFinite(usize, f64),
}

/// Evaluates `R(y)` into `r` and classifies the result.
pub(crate) fn evaluate(system: &mut dyn NonlinearSystem, y: &[f64], r: &mut [f64]) -> Evaluation {
    match system.residual(y, r) {
        Err(e) => Evaluation::Failed(e),
        Ok(()) => match first_non_finite(r) {
            Some((i, v)) => Evaluation::NonFinite(i, v),
            None => Evaluation::Finite(norm2(r)),
        },
    }
}

impl Evaluation {
    /// A readable description of a failed evaluation.
    pub(crate) fn describe(&self) -> String {
        match self {
            Evaluation::Finite(n) => format!("|R| = {n:.3e}"),
            Evaluation::Failed(e) => format!("the residual could not be evaluated: {e}"),
            Evaluation::NonFinite(i, v) => format!("R[{i}] = {v}"),
        }
    }
}

/// The system's bounds, copied and checked.
pub(crate) struct Bounds {
    pub(crate) lower: Option<Vec<f64>>,
    pub(crate) upper: Option<Vec<f64>>,
}

impl Bounds {
    /// Copies the bounds of `system`.
    ///
    /// # Errors
    /// A message for bounds of the wrong length, `NaN` bounds, or `lower > upper`.
    pub(crate) fn of(system: &dyn NonlinearSystem) -> Result<Self, String> {
        let n = system.len();
        let lower = system.lower_bounds().map(<[f64]>::to_vec);
        let upper = system.upper_bounds().map(<[f64]>::to_vec);
        for (name, b) in [("lower", &lower), ("upper", &upper)] {
            if let Some(b) = b {
                if b.len() != n {
                    return Err(format!("{name} bounds have {} entries for {n} unknowns", b.len()));
                }
                if let Some(i) = b.iter().position(|v| v.is_nan()) {
                    return Err(format!("{name} bound {i} is NaN"));
                }
            }
        }
        if let (Some(l), Some(u)) = (&lower, &upper)
            && let Some(i) = (0..n).find(|&i| l[i] > u[i])
        {
            return Err(format!("impossible bounds for y[{i}]: lower {} > upper {}", l[i], u[i]));
        }
        Ok(Bounds { lower, upper })
    }

    /// Whether there are any bounds.
    pub(crate) fn any(&self) -> bool {
        self.lower.is_some() || self.upper.is_some()
    }

    /// Clips `y[range]` (which holds unknowns `offset..offset + y.len()`) into the bounds.
    pub(crate) fn project(&self, y: &mut [f64], offset: usize) {
        if let Some(l) = &self.lower {
            for (v, &b) in y.iter_mut().zip(&l[offset..]) {
                *v = v.max(b);
            }
        }
        if let Some(u) = &self.upper {
            for (v, &b) in y.iter_mut().zip(&u[offset..]) {
                *v = v.min(b);
            }
        }
    }

    /// The largest `α ∈ [0, 1]` with `y + α·dy` inside the bounds (unknowns from `offset`).
    pub(crate) fn max_step(&self, y: &[f64], dy: &[f64], offset: usize) -> f64 {
        let mut alpha = 1.0_f64;
        for (i, (&yi, &di)) in y.iter().zip(dy).enumerate() {
            if di < 0.0
                && let Some(l) = &self.lower
            {
                alpha = alpha.min(((l[offset + i] - yi) / di).max(0.0));
            }
            if di > 0.0
                && let Some(u) = &self.upper
            {
                alpha = alpha.min(((u[offset + i] - yi) / di).max(0.0));
            }
        }
        alpha
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worst_entries_are_sorted_with_non_finite_first() {
        let r = [0.1, -3.0, f64::NAN, 2.0, 0.0, -0.5, 1.0];
        let w = worst_entries(&r);
        assert_eq!(w.len(), N_WORST);
        assert_eq!(w[0].0, 2);
        assert!(w[0].1.is_nan());
        let rest: Vec<(usize, f64)> = w[1..].to_vec();
        assert_eq!(rest, vec![(1, -3.0), (3, 2.0), (6, 1.0), (5, -0.5)]);
    }

    #[test]
    fn tight_target_is_relative_and_floor_uses_ordinary_target() {
        let t = Target::new(1e-10, 1e-8, true, 2.0);
        assert_eq!(t.goal, 2e-13);
        assert_eq!(t.ordinary, 2e-8);
        assert!(t.met_at_rounding_floor(1e-9) && !t.met(1e-9));
        let loose = Target::new(1e-10, 1e-8, false, 2.0);
        assert!(loose.met(1e-8) && !loose.met_at_rounding_floor(1e-9));
    }

    #[test]
    fn max_step_stops_at_the_first_bound() {
        let b = Bounds { lower: Some(vec![0.0, -1.0]), upper: Some(vec![1.0, 1.0]) };
        assert_eq!(b.max_step(&[0.5, 0.0], &[-1.0, 0.25], 0), 0.5);
        assert_eq!(b.max_step(&[0.0, 0.0], &[-1.0, 0.25], 0), 0.0);
        let mut y = [2.0, -5.0];
        b.project(&mut y, 0);
        assert_eq!(y, [1.0, -1.0]);
    }
}
