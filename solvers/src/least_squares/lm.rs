//! Levenberg–Marquardt for bounded nonlinear least squares `min ½‖r(x)‖²`, `l ≤ x ≤ u`.
//!
//! - Steps solve `(JᵀJ + μDᵀD) δ = −Jᵀr` through one thin SVD of the column-scaled Jacobian per
//!   accepted point (every damping value then costs a few dot products), with MINPACK's
//!   scaling `D = diag(max over iterations of ‖J_j‖)`.
//! - Bounds: an active set — parameters at a bound whose gradient pushes outward are held
//!   fixed — then the step is projected onto the box; the gain ratio uses the projected step.
//! - Damping follows Nielsen's gain-ratio rule: on success `μ ← μ·max(1/3, 1 − (2ρ − 1)³)`,
//!   `ν ← 2`; on failure `μ ← μ·ν`, `ν ← 2ν`. A model failure at a trial point counts as a
//!   failure.
//! - Stopping tests as MINPACK's `lmder`: relative reductions (actual and predicted) below
//!   `ftol`; scaled step `‖Ds‖ ≤ xtol·‖Dx‖`; orthogonality of the residual to the free columns
//!   of `J` below `gtol`; a zero residual; the iteration limit.

use super::residuals::Residuals;
use super::stats::{FitStatistics, fit_statistics};
use crate::optimize::{Control, OptimizeError, Status};
use anguilla_graph::EvalError;
use faer::Mat;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Options of [`levenberg_marquardt`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmOptions {
    /// Trial steps (accepted or not) before stopping with `iteration_limit`.
    pub max_iterations: usize,
    /// Relative reduction of the sum of squares (actual and predicted) that counts as converged.
    pub ftol: f64,
    /// Relative scaled step size that counts as converged.
    pub xtol: f64,
    /// Largest cosine between the residual and a free Jacobian column that counts as converged.
    pub gtol: f64,
    /// Initial damping `μ₀` relative to the largest scaled diagonal of `JᵀJ`.
    pub initial_damping: f64,
    /// Relative singular value below which a parameter combination is poorly determined.
    pub identifiability_threshold: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 1000,
            ftol: 1e-15,
            xtol: 1e-13,
            gtol: 1e-13,
            initial_damping: 1e-3,
            identifiability_threshold: 1e-3,
        }
    }
}

/// Which test ended a Levenberg–Marquardt run.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LmStop {
    /// Actual and predicted relative reductions below `ftol`.
    ResidualReduction,
    /// Scaled step below `xtol` relative to the scaled parameters.
    StepSize,
    /// The residual is orthogonal to the free Jacobian columns (within `gtol`).
    Orthogonality,
    /// The residual vanished.
    ZeroResidual,
    /// `max_iterations` trial steps.
    IterationLimit,
    /// The model failed at the start.
    ModelFailure,
    /// The damping grew without bound and no step decreased the sum of squares.
    NoProgress,
    /// An observer asked to stop.
    Stopped,
}

impl LmStop {
    /// The status word of a run ending this way.
    pub fn status(self) -> Status {
        match self {
            LmStop::ResidualReduction | LmStop::StepSize | LmStop::Orthogonality | LmStop::ZeroResidual => {
                Status::Converged
            }
            LmStop::IterationLimit | LmStop::Stopped => Status::IterationLimit,
            LmStop::ModelFailure => Status::ModelFailure,
            LmStop::NoProgress => Status::LineSearchFailure,
        }
    }
}

/// One trial step (iteration 0 is the start), as observers see it: the current point after
/// the trial was accepted or rejected.
#[derive(Clone, Debug, PartialEq)]
pub struct LmIteration {
    /// Trial number.
    pub iteration: usize,
    /// Parameters (the trial point if it was accepted, the previous point otherwise).
    pub x: Vec<f64>,
    /// Residual sum of squares `‖r‖²`.
    pub rss: f64,
    /// Damping `μ` after the step.
    pub damping: f64,
    /// Gain ratio of the trial (0 at the start).
    pub gain_ratio: f64,
    /// Whether the trial was accepted (true at the start).
    pub accepted: bool,
    /// Largest cosine between the residual and a free Jacobian column.
    pub orthogonality: f64,
    /// `‖trial − x‖∞` of the trial step.
    pub step: f64,
    /// Residual evaluations so far.
    pub n_fev: usize,
    /// Jacobian evaluations so far.
    pub n_jev: usize,
    /// Wall time since the start.
    pub time: Duration,
}

/// Receives every trial step of a Levenberg–Marquardt run.
pub trait LmObserver {
    /// Called after each trial step (and once at the start).
    fn iteration(&mut self, it: &LmIteration) -> Control;
}

impl LmObserver for () {
    fn iteration(&mut self, _: &LmIteration) -> Control {
        Control::Continue
    }
}

impl<F: FnMut(&LmIteration) -> Control> LmObserver for F {
    fn iteration(&mut self, it: &LmIteration) -> Control {
        self(it)
    }
}

/// The result of [`levenberg_marquardt`].
#[derive(Clone, Debug)]
pub struct LmReport {
    /// The status word (`converged`, `iteration_limit`, `model_failure`, `line_search_failure`).
    pub status: Status,
    /// The test that ended the run.
    pub stop: LmStop,
    /// Detail (the model failure, …); empty when converged.
    pub message: String,
    /// The parameters.
    pub x: Vec<f64>,
    /// The residuals there.
    pub residuals: Vec<f64>,
    /// Residual sum of squares `‖r‖²`.
    pub rss: f64,
    /// Largest cosine between the residual and a free Jacobian column at the end.
    pub orthogonality: f64,
    /// Trial steps (accepted or not; one history line each).
    pub iterations: usize,
    /// Accepted steps.
    pub accepted_steps: usize,
    /// Residual evaluations.
    pub n_fev: usize,
    /// Jacobian evaluations.
    pub n_jev: usize,
    /// Covariance, standard errors and identifiability at the solution (`None` after a model
    /// failure at the start).
    pub statistics: Option<FitStatistics>,
    /// Wall time.
    pub elapsed: Duration,
}

/// The damped step over the free parameters from a thin SVD of `J_F·D_F⁻¹`.
struct StepSolver {
    free: Vec<usize>,
    /// `U ᵀ r` per singular value.
    utr: Vec<f64>,
    s: Vec<f64>,
    /// `V` columns, per singular value, over the free parameters.
    v: Vec<Vec<f64>>,
}

impl StepSolver {
    fn new(jac: &[f64], r: &[f64], m: usize, n: usize, d: &[f64], free: Vec<usize>) -> Option<StepSolver> {
        let nf = free.len();
        let a = Mat::<f64>::from_fn(m, nf, |i, k| jac[i * n + free[k]] / d[free[k]]);
        let svd = a.thin_svd().ok()?;
        let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
        let k = s.nrows();
        let utr = (0..k).map(|c| (0..m).map(|i| u[(i, c)] * r[i]).sum()).collect();
        Some(StepSolver {
            free,
            utr,
            s: (0..k).map(|c| s[c]).collect(),
            v: (0..k).map(|c| (0..nf).map(|i| v[(i, c)]).collect()).collect(),
        })
    }

    /// `δ` with `(JᵀJ + μDᵀD) δ = −Jᵀr` on the free parameters, zero elsewhere.
    fn step(&self, mu: f64, d: &[f64], n: usize) -> Vec<f64> {
        let mut z = vec![0.0; self.free.len()];
        for (c, (&s, &utr)) in self.s.iter().zip(&self.utr).enumerate() {
            if s > 0.0 {
                let w = -s * utr / (s * s + mu);
                for (zi, vi) in z.iter_mut().zip(&self.v[c]) {
                    *zi += w * vi;
                }
            }
        }
        let mut delta = vec![0.0; n];
        for (k, &j) in self.free.iter().enumerate() {
            delta[j] = z[k] / d[j];
        }
        delta
    }
}

fn sum_sq(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum()
}

/// Minimizes `½‖r(x)‖²` over `lower ≤ x ≤ upper` from `start` (clipped into the bounds).
///
/// # Errors
/// [`OptimizeError::InvalidProblem`] when the lengths disagree, a bound pair is inverted or
/// NaN, or the start is not finite. Model failures are not errors: at the start they end the
/// run with [`Status::ModelFailure`], at trial points they shorten the step.
pub fn levenberg_marquardt(
    model: &mut dyn Residuals,
    start: &[f64],
    lower: &[f64],
    upper: &[f64],
    options: &LmOptions,
    observer: &mut dyn LmObserver,
) -> Result<LmReport, OptimizeError> {
    let started = Instant::now();
    let (n, m) = (model.n_params(), model.n_residuals());
    if start.len() != n || lower.len() != n || upper.len() != n {
        return Err(OptimizeError::InvalidProblem(format!(
            "{n} parameters, but {} start values, {} lower and {} upper bounds",
            start.len(),
            lower.len(),
            upper.len()
        )));
    }
    for j in 0..n {
        if lower[j].is_nan() || upper[j].is_nan() || lower[j] > upper[j] {
            return Err(OptimizeError::InvalidProblem(format!(
                "parameter {j}: lower bound {} exceeds upper bound {}",
                lower[j], upper[j]
            )));
        }
        if !start[j].is_finite() {
            return Err(OptimizeError::InvalidProblem(format!(
                "parameter {j}: start value {} is not finite",
                start[j]
            )));
        }
    }
    let mut x: Vec<f64> = (0..n).map(|j| start[j].clamp(lower[j], upper[j])).collect();
    let mut r = vec![0.0; m];
    let mut jac = vec![0.0; m * n];
    let (mut n_fev, mut n_jev) = (1, 0);
    let failure = |x: Vec<f64>, e: EvalError, n_fev, n_jev| LmReport {
        status: Status::ModelFailure,
        stop: LmStop::ModelFailure,
        message: format!("the model failed at the starting point: {e}"),
        x,
        residuals: vec![f64::NAN; m],
        rss: f64::NAN,
        orthogonality: f64::NAN,
        iterations: 0,
        accepted_steps: 0,
        n_fev,
        n_jev,
        statistics: None,
        elapsed: started.elapsed(),
    };
    if let Err(e) = evaluate_residuals(model, &x, &mut r) {
        return Ok(failure(x, e, n_fev, n_jev));
    }
    n_jev += 1;
    if let Err(e) = evaluate_jacobian(model, &x, &mut jac) {
        return Ok(failure(x, e, n_fev, n_jev));
    }
    let col_norm = |jac: &[f64], j: usize| (0..m).map(|i| jac[i * n + j] * jac[i * n + j]).sum::<f64>().sqrt();
    let mut d: Vec<f64> = (0..n).map(|j| col_norm(&jac, j)).map(|c| if c > 0.0 { c } else { 1.0 }).collect();
    let mut f = sum_sq(&r);
    let mut mu = options.initial_damping;
    let mut nu = 2.0;
    let (mut trials, mut accepted_steps) = (0, 0);
    let (mut gain, mut step_norm, mut accepted) = (0.0, 0.0, true);
    // Relative actual and predicted reductions of the last accepted step (MINPACK's ftol test).
    let mut last_reduction = (f64::INFINITY, f64::INFINITY);
    // The step solver of the current point; rebuilt after each accepted step.
    let mut solver: Option<StepSolver> = None;
    let stop = loop {
        let (free, orthogonality) = free_set(&jac, &r, &x, lower, upper);
        let it = LmIteration {
            iteration: trials,
            x: x.clone(),
            rss: f,
            damping: mu,
            gain_ratio: gain,
            accepted,
            orthogonality,
            step: step_norm,
            n_fev,
            n_jev,
            time: started.elapsed(),
        };
        let control = observer.iteration(&it);
        if f == 0.0 {
            break LmStop::ZeroResidual;
        }
        if orthogonality <= options.gtol {
            break LmStop::Orthogonality;
        }
        if accepted && trials > 0 && last_reduction.0 <= options.ftol && last_reduction.1 <= options.ftol && gain <= 2.0
        {
            break LmStop::ResidualReduction;
        }
        if !mu.is_finite() || mu > 1e300 {
            break LmStop::NoProgress;
        }
        if control == Control::Stop {
            break LmStop::Stopped;
        }
        if trials >= options.max_iterations {
            break LmStop::IterationLimit;
        }
        if accepted || solver.is_none() {
            solver = StepSolver::new(&jac, &r, m, n, &d, free);
        }
        let Some(sol) = &solver else { break LmStop::NoProgress };
        let dx_norm = x.iter().zip(&d).map(|(x, d)| (x * d).powi(2)).sum::<f64>().sqrt();
        let delta = sol.step(mu, &d, n);
        let xt: Vec<f64> = (0..n).map(|j| (x[j] + delta[j]).clamp(lower[j], upper[j])).collect();
        let s: Vec<f64> = xt.iter().zip(&x).map(|(a, b)| a - b).collect();
        let ds_norm = s.iter().zip(&d).map(|(s, d)| (s * d).powi(2)).sum::<f64>().sqrt();
        if ds_norm <= options.xtol * dx_norm {
            break LmStop::StepSize;
        }
        // Predicted reduction of ‖r‖² by the linear model along the projected step.
        let js: Vec<f64> = (0..m).map(|i| (0..n).map(|j| jac[i * n + j] * s[j]).sum()).collect();
        let predicted = f - r.iter().zip(&js).map(|(r, js)| (r + js).powi(2)).sum::<f64>();
        if predicted <= options.ftol * f && !accepted {
            // After a rejection, neither the model nor (so far) the function reduces the sum of
            // squares by more than ftol: converged as far as the data allow.
            break LmStop::ResidualReduction;
        }
        trials += 1;
        step_norm = s.iter().fold(0.0, |a: f64, v| a.max(v.abs()));
        let mut rt = vec![0.0; m];
        n_fev += 1;
        let ft = match evaluate_residuals(model, &xt, &mut rt) {
            Ok(()) => sum_sq(&rt),
            Err(_) => f64::INFINITY,
        };
        let rho = if predicted > 0.0 { (f - ft) / predicted } else { -1.0 };
        gain = rho;
        accepted = false;
        if rho > 0.0 && ft < f {
            let mut jt = vec![0.0; m * n];
            n_jev += 1;
            if evaluate_jacobian(model, &xt, &mut jt).is_ok() {
                last_reduction = ((f - ft) / f, predicted / f);
                mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                x = xt;
                r = rt;
                f = ft;
                jac = jt;
                for (j, dj) in d.iter_mut().enumerate() {
                    *dj = dj.max(col_norm(&jac, j));
                }
                accepted = true;
                accepted_steps += 1;
                continue;
            }
        }
        mu *= nu;
        nu *= 2.0;
    };
    let at_bound: Vec<bool> = (0..n).map(|j| x[j] <= lower[j] || x[j] >= upper[j]).collect();
    let orthogonality = free_set(&jac, &r, &x, lower, upper).1;
    let statistics = fit_statistics(&jac, m, n, f, &at_bound, options.identifiability_threshold);
    let message = match stop {
        LmStop::IterationLimit => format!("{trials} trial steps without convergence"),
        LmStop::NoProgress => "no step decreased the sum of squares".to_string(),
        LmStop::Stopped => format!("stopped on request after {trials} trial steps"),
        _ => String::new(),
    };
    Ok(LmReport {
        status: stop.status(),
        stop,
        message,
        x,
        residuals: r,
        rss: f,
        orthogonality,
        iterations: trials,
        accepted_steps,
        n_fev,
        n_jev,
        statistics: Some(statistics),
        elapsed: started.elapsed(),
    })
}

/// The free parameters (a parameter at a bound whose descent direction points out of the box
/// is held) and the largest cosine between the residual and a free Jacobian column.
fn free_set(jac: &[f64], r: &[f64], x: &[f64], lower: &[f64], upper: &[f64]) -> (Vec<usize>, f64) {
    let (n, m) = (x.len(), r.len());
    let g: Vec<f64> = (0..n).map(|j| (0..m).map(|i| jac[i * n + j] * r[i]).sum()).collect();
    let free: Vec<usize> =
        (0..n).filter(|&j| !((x[j] <= lower[j] && g[j] > 0.0) || (x[j] >= upper[j] && g[j] < 0.0))).collect();
    let r_norm = sum_sq(r).sqrt();
    let orthogonality = free
        .iter()
        .map(|&j| {
            let c = (0..m).map(|i| jac[i * n + j] * jac[i * n + j]).sum::<f64>().sqrt();
            if c > 0.0 && r_norm > 0.0 { (g[j] / (c * r_norm)).abs() } else { 0.0 }
        })
        .fold(0.0, f64::max);
    (free, orthogonality)
}

fn evaluate_residuals(model: &mut dyn Residuals, x: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
    model.residuals(x, r)?;
    match r.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(EvalError::non_finite(format!("residual {i} = {}", r[i]))),
        None => Ok(()),
    }
}

fn evaluate_jacobian(model: &mut dyn Residuals, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError> {
    model.jacobian(x, jac)?;
    match jac.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(EvalError::non_finite(format!("Jacobian entry {k} = {}", jac[k]))),
        None => Ok(()),
    }
}

/// One run of a multi-start search.
#[derive(Clone, Debug)]
pub struct MultiStartRun {
    /// The start it began from.
    pub start: Vec<f64>,
    /// Its report.
    pub report: LmReport,
}

/// Runs [`levenberg_marquardt`] from each start and returns every run plus the index of the
/// best converged one (smallest residual sum of squares; if none converged, the smallest
/// among all that evaluated).
///
/// # Errors
/// As [`levenberg_marquardt`] (the same checks, on each start).
pub fn multi_start(
    model: &mut dyn Residuals,
    starts: &[Vec<f64>],
    lower: &[f64],
    upper: &[f64],
    options: &LmOptions,
) -> Result<(Vec<MultiStartRun>, Option<usize>), OptimizeError> {
    let mut runs = Vec::with_capacity(starts.len());
    for s in starts {
        let report = levenberg_marquardt(model, s, lower, upper, options, &mut ())?;
        runs.push(MultiStartRun { start: s.clone(), report });
    }
    let pick = |want_converged: bool| {
        runs.iter()
            .enumerate()
            .filter(|(_, r)| r.report.rss.is_finite() && (!want_converged || r.report.status == Status::Converged))
            .min_by(|a, b| a.1.report.rss.total_cmp(&b.1.report.rss))
            .map(|(i, _)| i)
    };
    let best = pick(true).or_else(|| pick(false));
    Ok((runs, best))
}

/// `count` deterministic starts spread over the box `[lower, upper]` by a Halton sequence
/// (one prime base per parameter; beyond 16 parameters the bases repeat with shifted indices).
/// Infinite bounds are replaced by `center ± width`.
pub fn spread_starts(center: &[f64], width: &[f64], lower: &[f64], upper: &[f64], count: usize) -> Vec<Vec<f64>> {
    const PRIMES: [u64; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    let n = center.len();
    (1..=count as u64)
        .map(|k| {
            (0..n)
                .map(|j| {
                    let base = PRIMES[j % PRIMES.len()];
                    // Radical inverse of k in `base`, shifted per dimension beyond 16.
                    let (mut i, mut f, mut h) = (k + (j / PRIMES.len()) as u64 * 7919, 1.0, 0.0);
                    while i > 0 {
                        f /= base as f64;
                        h += f * (i % base) as f64;
                        i /= base;
                    }
                    let lo = if lower[j].is_finite() { lower[j] } else { center[j] - width[j] };
                    let hi = if upper[j].is_finite() { upper[j] } else { center[j] + width[j] };
                    lo + h * (hi - lo)
                })
                .collect()
        })
        .collect()
}
