//! Sequential quadratic programming on a [`Problem`]: a damped-BFGS Hessian of the Lagrangian,
//! QP subproblems solved by clarabel (with an elastic mode when the linearized constraints are
//! inconsistent), an L1 merit-function line search with one second-order correction, and
//! SNOPT-style scaled optimality and feasibility tests.
//!
//! Everything runs in the problem's scaled space, from the start clipped into the bounds and
//! `B₀ = I`. The iteration for `x_k`:
//! 1. solve `min ½pᵀBp + gᵀp` s.t. `c_l ≤ c + Jp ≤ c_u`, `x_l ≤ x + p ≤ x_u`. If that QP is
//!    infeasible, or its multipliers exceed the elastic weight `ρ` (a nearly inconsistent
//!    linearization), solve the elastic QP instead: it adds `ρ‖v‖₁` for nonnegative violations
//!    `v` of the linearized constraints (bounds stay hard) and equals the ordinary QP whenever
//!    `‖λ‖∞ ≤ ρ`. `ρ` grows tenfold while the step reduces the linearized violation by less
//!    than a tenth of what a pure feasibility step could (a steering rule);
//! 2. test convergence at `x_k` with the QP multipliers `λ`, `ν`: optimality
//!    `max(‖g − Jᵀλ − ν‖∞, complementarity) ≤ tol_opt·(1 + ‖(λ, ν)‖∞)` and feasibility
//!    `max violation ≤ tol_feas` (scaled units, absolute). A point where no step can reduce the
//!    linearized violation and the elastic step vanishes is `infeasible`;
//! 3. line search on `φ = f + Σ μᵢ violᵢ(c)` (μ as in SLSQP, `μᵢ ≥ |λᵢ|`; `μᵢ = ρ` for elastic
//!    steps), trying a second-order correction when the full step is rejected, halving when the
//!    model fails at a trial point. SLSQP's small-change test may end the run at the accepted
//!    point without evaluating its gradients (see [`SqpOptions::objective_change_tol`]);
//! 4. evaluate the gradients at the accepted point and update `B` with
//!    `y = ∇ₓL(x_{k+1}, λ) − ∇ₓL(x_k, λ)` (Powell's damping keeps `B` positive definite).

use super::bfgs::DampedBfgs;
use super::linesearch::{Current, LineSearch};
use super::problem::Problem;
use super::spec::{EvaluationRecord, ScaledValues};
use super::subproblem::{Sqp, Step, SubproblemOutcome, dot, norm_inf};
use anguilla_graph::EvalError;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Options of [`sqp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SqpOptions {
    /// Major iterations before stopping with `iteration_limit`.
    pub max_iterations: usize,
    /// Scaled optimality tolerance (relative to `1 + ‖multipliers‖∞`).
    pub optimality_tol: f64,
    /// Largest constraint violation accepted as feasible (scaled units, absolute).
    pub feasibility_tol: f64,
    /// Trial points per line search.
    pub max_line_search_steps: usize,
    /// Initial weight `ρ` of the elastic penalty, relative to `1 + ‖g₀‖∞` (the objective
    /// gradient at the start).
    pub elastic_weight: f64,
    /// Largest elastic weight, relative to `1 + ‖g₀‖∞`.
    pub max_elastic_weight: f64,
    /// Try a second-order correction when the full step is rejected.
    pub second_order_correction: bool,
    /// Scale the initial identity Hessian at the first update (Shanno–Phua).
    pub scale_initial_hessian: bool,
    /// SLSQP's small-change test: stop after a full step to a feasible point that changed the
    /// objective by at most this, relative to `1 + |f|`, when the optimality measure before
    /// the step was within `√optimality_tol` (0 disables the test).
    pub objective_change_tol: f64,
}

impl Default for SqpOptions {
    fn default() -> Self {
        SqpOptions {
            max_iterations: 200,
            optimality_tol: 1e-6,
            feasibility_tol: 1e-9,
            max_line_search_steps: 20,
            elastic_weight: 100.0,
            max_elastic_weight: 1e6,
            second_order_correction: true,
            scale_initial_hessian: false,
            objective_change_tol: 1e-10,
        }
    }
}

/// How a run ended.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The optimality and feasibility tests passed.
    Converged,
    /// The iteration limit (or a requested stop) came first.
    IterationLimit,
    /// The constraints could not be satisfied: the point is stationary for the violation.
    Infeasible,
    /// The model failed at the start, or at every trial point of a line search.
    ModelFailure,
    /// No trial point decreased the merit function, or no QP subproblem could be solved.
    LineSearchFailure,
}

impl Status {
    /// The status word of summaries and histories.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::IterationLimit => "iteration_limit",
            Status::Infeasible => "infeasible",
            Status::ModelFailure => "model_failure",
            Status::LineSearchFailure => "line_search_failure",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One major iteration as observers see it (model units except where noted).
#[derive(Clone, Debug)]
pub struct Iteration {
    /// Iteration number; 0 is the starting point.
    pub iteration: usize,
    /// The design point.
    pub x: Vec<f64>,
    /// The objective.
    pub f: f64,
    /// The constraints.
    pub constraints: Vec<f64>,
    /// Scaled optimality measure (see the module docs); infinite in elastic mode.
    pub optimality: f64,
    /// Largest scaled constraint violation.
    pub feasibility: f64,
    /// `‖x_k − x_{k−1}‖∞` in scaled units.
    pub step: f64,
    /// The accepted step length along the search direction.
    pub step_length: f64,
    /// The L1 merit function at `x_k` with the penalties used to accept it.
    pub merit: f64,
    /// Whether the QP at `x_k` ran in elastic mode.
    pub elastic: bool,
    /// Wall time since the run started.
    pub time: Duration,
    /// Function evaluations so far.
    pub n_fev: usize,
    /// Gradient evaluations so far.
    pub n_gev: usize,
    /// The evaluations since the previous iteration, for hot starts.
    pub evaluations: Vec<EvaluationRecord>,
    /// Whether every one of those evaluations was replayed from a history.
    pub replayed: bool,
}

/// What an observer wants after an iteration.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// Stop now (the run ends with `iteration_limit`).
    Stop,
}

/// Receives every iteration as the run goes (history files, progress tables, stop requests).
pub trait Observer {
    /// Called once per iteration, after its convergence test.
    fn iteration(&mut self, problem: &Problem, it: &Iteration) -> Control;
}

impl Observer for () {
    fn iteration(&mut self, _: &Problem, _: &Iteration) -> Control {
        Control::Continue
    }
}

impl<F: FnMut(&Problem, &Iteration) -> Control> Observer for F {
    fn iteration(&mut self, problem: &Problem, it: &Iteration) -> Control {
        self(problem, it)
    }
}

/// The result of [`sqp`].
#[derive(Clone, Debug)]
pub struct SqpReport {
    /// How the run ended.
    pub status: Status,
    /// Detail on the status (which model failure, which QP failure, which convergence test
    /// when it was not the KKT test); empty when the KKT tests passed.
    pub message: String,
    /// The final design point (model units).
    pub x: Vec<f64>,
    /// The objective there (model units; NaN if the model never evaluated).
    pub f: f64,
    /// The constraints there (model units).
    pub constraints: Vec<f64>,
    /// Constraint multipliers of the scaled problem (positive when a lower bound is active).
    pub multipliers: Vec<f64>,
    /// Bound multipliers of the scaled problem (positive at a lower bound).
    pub bound_multipliers: Vec<f64>,
    /// Final scaled optimality measure.
    pub optimality: f64,
    /// Final scaled feasibility measure.
    pub feasibility: f64,
    /// Major iterations taken.
    pub iterations: usize,
    /// Function evaluations (replayed ones included).
    pub n_fev: usize,
    /// Gradient evaluations (replayed ones included).
    pub n_gev: usize,
    /// Function evaluations answered from a history.
    pub n_fev_replayed: usize,
    /// Gradient evaluations answered from a history.
    pub n_gev_replayed: usize,
    /// Wall time of the run.
    pub elapsed: Duration,
}

impl Sqp<'_> {
    #[allow(clippy::too_many_arguments)]
    fn iteration(
        &mut self,
        k: usize,
        x: &[f64],
        v: &ScaledValues,
        optimality: f64,
        feasibility: f64,
        step: f64,
        step_length: f64,
        merit: f64,
        elastic: bool,
        started: Instant,
    ) -> Iteration {
        let replayed = self.problem.live_evaluations_pending() == 0;
        Iteration {
            iteration: k,
            x: self.problem.to_model(x),
            f: self.problem.objective_to_model(v.f),
            constraints: self.problem.constraints_to_model(&v.c),
            optimality,
            feasibility,
            step,
            step_length,
            merit,
            elastic,
            time: started.elapsed(),
            n_fev: self.problem.n_fev(),
            n_gev: self.problem.n_gev(),
            evaluations: self.problem.take_evaluations(),
            replayed,
        }
    }
}

/// Minimizes the problem's scaled objective subject to its constraints and bounds, from its
/// start clipped into the bounds. Every iteration goes to `observer` (after its convergence
/// test); the evaluations it made come with it.
///
/// Model failures are not errors: a failure at a trial point shortens the step, a failure at
/// the start ends the run with [`Status::ModelFailure`].
pub fn sqp(problem: &mut Problem, options: &SqpOptions, observer: &mut dyn Observer) -> SqpReport {
    let started = Instant::now();
    let (n, m) = (problem.n(), problem.m());
    let (lo, hi) = problem.scaled_bounds();
    let (cl, cu) = problem.scaled_constraint_bounds();
    let mut x = problem.scaled_start();
    let first = problem.values(&x).and_then(|v| problem.gradients(&x).map(|d| (v, d)));
    let (mut v, mut d) = match first {
        Ok(vd) => vd,
        Err(e) => return start_failure(problem, observer, &x, e, started),
    };
    let g_scale = 1.0 + norm_inf(&d.g);
    let (rho, rho_max) =
        (options.elastic_weight * g_scale, options.max_elastic_weight.max(options.elastic_weight) * g_scale);
    let mut s = Sqp { problem, options, n, m, lo, hi, cl, cu, rho, rho_max };
    let mut b = DampedBfgs::identity(n, options.scale_initial_hessian);
    let mut mu = vec![0.0; m];
    let (mut step_norm, mut step_length, mut merit) = (0.0, 0.0, v.f);
    let mut k = 0;
    macro_rules! finish {
        ($x:expr, $v:expr, $step:expr, $status:expr, $message:expr, $opt:expr, $feas:expr, $k:expr) => {{
            let (lambda, nu) = match $step {
                Some(st) => (st.lambda.clone(), st.nu.clone()),
                None => (vec![0.0; m], vec![0.0; n]),
            };
            return report(s.problem, $x, $v, $status, $message, lambda, nu, $opt, $feas, $k, started);
        }};
    }
    loop {
        let sub = s.subproblem(&x, &v, &d, &b);
        let feasibility = s.violations(&v).iter().fold(0.0, |a: f64, b| a.max(*b));
        let (step, mut status, message) = match sub {
            SubproblemOutcome::Step(step) => (Some(step), None, String::new()),
            SubproblemOutcome::Infeasible(step) => {
                let status = (feasibility > options.feasibility_tol).then_some(Status::Infeasible);
                let message =
                    "the constraints cannot be satisfied: the point is stationary for the constraint violation";
                (Some(step), status, message.to_string())
            }
            SubproblemOutcome::Failed(msg) => (None, Some(Status::LineSearchFailure), msg),
        };
        let optimality = match &step {
            Some(st) if !st.elastic => s.optimality(&x, &v, &d, st),
            _ => f64::INFINITY,
        };
        if optimality <= options.optimality_tol && feasibility <= options.feasibility_tol {
            status = Some(Status::Converged);
        }
        let elastic = step.as_ref().is_some_and(|st| st.elastic);
        let it = s.iteration(k, &x, &v, optimality, feasibility, step_norm, step_length, merit, elastic, started);
        let control = observer.iteration(s.problem, &it);
        if let Some(status) = status {
            finish!(&x, &v, step.as_ref(), status, message, optimality, feasibility, k);
        }
        if control == Control::Stop {
            let message = format!("stopped on request after {k} iterations");
            finish!(&x, &v, step.as_ref(), Status::IterationLimit, message, optimality, feasibility, k);
        }
        if k >= options.max_iterations {
            let message = format!("{k} iterations without convergence");
            finish!(&x, &v, step.as_ref(), Status::IterationLimit, message, optimality, feasibility, k);
        }
        let Some(step) = step else {
            finish!(&x, &v, None::<&Step>, Status::LineSearchFailure, message, optimality, feasibility, k)
        };

        // Penalties of the L1 merit function: SLSQP's rule, or the elastic weight for a step of
        // the elastic QP (which then descends on exactly that merit function).
        for (mu, l) in mu.iter_mut().zip(&step.lambda) {
            let l = l.abs();
            *mu = if step.elastic { s.rho } else { l.max(0.5 * (*mu + l)) };
        }
        let viol0 = s.violations(&v);
        let phi0 = s.merit(&v, &mu);
        let slope = dot(&d.g, &step.p) + (0..m).map(|i| mu[i] * (step.lin_violation[i] - viol0[i])).sum::<f64>();
        // `slope >= 0` or NaN: not a descent direction.
        if slope.is_nan() || slope >= 0.0 {
            let message = format!(
                "the QP step is not a descent direction of the merit function (slope {slope:.3e}, |p| {:.3e})",
                norm_inf(&step.p)
            );
            finish!(&x, &v, Some(&step), Status::LineSearchFailure, message, optimality, feasibility, k);
        }
        let cur = Current { x: &x, v: &v, d: &d, b: &b, step: &step, mu: &mu, phi0, slope, optimality, feasibility };
        let (xt, vt, dt, phit, alpha) = match s.line_search(&cur) {
            LineSearch::Accepted { x, v, d, phi, alpha } => (x, v, d, phi, alpha),
            LineSearch::Failed(status, message) => {
                finish!(&x, &v, Some(&step), status, message, optimality, feasibility, k)
            }
        };
        step_norm = norm_inf(&xt.iter().zip(&x).map(|(a, b)| a - b).collect::<Vec<_>>());
        step_length = alpha;
        merit = phit;
        let Some(dt) = dt else {
            // Converged by the small-change test: report the new point with the optimality
            // measured at the last point that has gradients.
            let feas = s.violations(&vt).iter().fold(0.0, |a: f64, b| a.max(*b));
            let it = s.iteration(k + 1, &xt, &vt, optimality, feas, step_norm, step_length, merit, false, started);
            observer.iteration(s.problem, &it);
            let change = (vt.f - v.f).abs() / (1.0 + vt.f.abs());
            let message = format!(
                "converged by the small-change test: a full step to a feasible point changed the scaled \
                 objective by {change:.1e} (relative); the optimality is that of the iterate before it"
            );
            finish!(&xt, &vt, Some(&step), Status::Converged, message, optimality, feas, k + 1);
        };

        // BFGS update of the Lagrangian Hessian with the new multipliers.
        let sx: Vec<f64> = xt.iter().zip(&x).map(|(a, b)| a - b).collect();
        let g_new = s.lagrangian_gradient(&dt, &step.lambda);
        let g_old = s.lagrangian_gradient(&d, &step.lambda);
        let yv: Vec<f64> = g_new.iter().zip(&g_old).map(|(a, b)| a - b).collect();
        b.update(&sx, &yv);
        x = xt;
        v = vt;
        d = dt;
        k += 1;
    }
}

fn start_failure(
    problem: &mut Problem,
    observer: &mut dyn Observer,
    x: &[f64],
    e: EvalError,
    started: Instant,
) -> SqpReport {
    let m = problem.m();
    let n = problem.n();
    let replayed = problem.live_evaluations_pending() == 0;
    let it = Iteration {
        iteration: 0,
        x: problem.to_model(x),
        f: f64::NAN,
        constraints: vec![f64::NAN; m],
        optimality: f64::INFINITY,
        feasibility: f64::INFINITY,
        step: 0.0,
        step_length: 0.0,
        merit: f64::NAN,
        elastic: false,
        time: started.elapsed(),
        n_fev: problem.n_fev(),
        n_gev: problem.n_gev(),
        evaluations: problem.take_evaluations(),
        replayed,
    };
    observer.iteration(problem, &it);
    SqpReport {
        status: Status::ModelFailure,
        message: format!("the model failed at the starting point: {e}"),
        x: problem.to_model(x),
        f: f64::NAN,
        constraints: vec![f64::NAN; m],
        multipliers: vec![0.0; m],
        bound_multipliers: vec![0.0; n],
        optimality: f64::INFINITY,
        feasibility: f64::INFINITY,
        iterations: 0,
        n_fev: problem.n_fev(),
        n_gev: problem.n_gev(),
        n_fev_replayed: problem.n_fev_replayed(),
        n_gev_replayed: problem.n_gev_replayed(),
        elapsed: started.elapsed(),
    }
}

#[allow(clippy::too_many_arguments)]
fn report(
    problem: &Problem,
    x: &[f64],
    v: &ScaledValues,
    status: Status,
    message: String,
    multipliers: Vec<f64>,
    bound_multipliers: Vec<f64>,
    optimality: f64,
    feasibility: f64,
    iterations: usize,
    started: Instant,
) -> SqpReport {
    SqpReport {
        status,
        message,
        x: problem.to_model(x),
        f: problem.objective_to_model(v.f),
        constraints: problem.constraints_to_model(&v.c),
        multipliers,
        bound_multipliers,
        optimality,
        feasibility,
        iterations,
        n_fev: problem.n_fev(),
        n_gev: problem.n_gev(),
        n_fev_replayed: problem.n_fev_replayed(),
        n_gev_replayed: problem.n_gev_replayed(),
        elapsed: started.elapsed(),
    }
}
