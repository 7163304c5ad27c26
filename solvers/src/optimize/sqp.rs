//! Sequential quadratic programming on a [`Problem`]: a damped-BFGS Hessian of the Lagrangian,
//! QP subproblems solved by clarabel (with an elastic mode when the linearized constraints are
//! inconsistent), an L1 merit-function line search with one second-order correction, and
//! SNOPT-style scaled optimality and feasibility tests.
//!
//! Everything runs in the problem's scaled space. The iteration for `x_k`:
//! 1. solve `min ½pᵀBp + gᵀp` s.t. `c_l ≤ c + Jp ≤ c_u`, `x_l ≤ x + p ≤ x_u`; if that QP is
//!    infeasible, solve the elastic QP, which adds `ρ‖v‖₁` for nonnegative violations `v` of
//!    the linearized constraints (bounds stay hard), raising `ρ` while it does not reduce the
//!    linearized infeasibility;
//! 2. test convergence at `x_k` with the QP multipliers `λ`, `ν`:
//!    optimality `max(‖g − Jᵀλ − ν‖∞, complementarity) ≤ tol_opt·(1 + ‖(λ, ν)‖∞)` and
//!    feasibility `max violation ≤ tol_feas` (scaled units, absolute);
//! 3. line search on `φ = f + Σ μᵢ violᵢ(c)` (μ updated as in SLSQP, `μᵢ ≥ |λᵢ|`), trying a
//!    second-order correction when the full step is rejected, backing off (halving) when the
//!    model fails at a trial point;
//! 4. evaluate the gradients at the accepted point and update `B` with
//!    `y = ∇ₓL(x_{k+1}, λ) − ∇ₓL(x_k, λ)`.

use super::bfgs::DampedBfgs;
use super::problem::{EvaluationRecord, Problem, ScaledGradients, ScaledValues};
use super::qp::{self, QpData, QpOutcome, Row};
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

/// A QP step with its multipliers.
struct Step {
    p: Vec<f64>,
    lambda: Vec<f64>,
    nu: Vec<f64>,
    elastic: bool,
    /// Per constraint: violation of the linearization `c + Jp`.
    lin_violation: Vec<f64>,
}

enum SubproblemOutcome {
    Step(Step),
    /// The point is stationary for the (linearized) constraint violation.
    Infeasible(Step),
    Failed(String),
}

fn violation(c: f64, lo: f64, hi: f64) -> f64 {
    (lo - c).max(c - hi).max(0.0)
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

struct Sqp<'a> {
    problem: &'a mut Problem,
    options: &'a SqpOptions,
    n: usize,
    m: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    cl: Vec<f64>,
    cu: Vec<f64>,
    rho: f64,
    rho_max: f64,
}

impl Sqp<'_> {
    /// `g − Jᵀλ` (the bound multipliers cancel in BFGS differences).
    fn lagrangian_gradient(&self, d: &ScaledGradients, lambda: &[f64]) -> Vec<f64> {
        let mut r = d.g.clone();
        for (row, l) in d.jac.chunks_exact(self.n).zip(lambda) {
            for (rj, a) in r.iter_mut().zip(row) {
                *rj -= a * l;
            }
        }
        r
    }

    fn lin_violation(&self, v: &ScaledValues, d: &ScaledGradients, p: &[f64]) -> Vec<f64> {
        (0..self.m)
            .map(|i| violation(v.c[i] + dot(&d.jac[i * self.n..(i + 1) * self.n], p), self.cl[i], self.cu[i]))
            .collect()
    }

    fn violations(&self, v: &ScaledValues) -> Vec<f64> {
        (0..self.m).map(|i| violation(v.c[i], self.cl[i], self.cu[i])).collect()
    }

    /// Builds the QP at `x` (elastic with weight `rho` when `Some`), with the constraint
    /// linearization shifted by `shift` (the second-order correction), and Hessian `b + δI`.
    #[allow(clippy::too_many_arguments)]
    fn build_qp(
        &self,
        x: &[f64],
        v: &ScaledValues,
        d: &ScaledGradients,
        b: &DampedBfgs,
        delta: f64,
        elastic: Option<f64>,
        shift: Option<&[f64]>,
    ) -> (QpData, RowMap) {
        let (n, m) = (self.n, self.m);
        // Elastic variables: one per finite side of each constraint.
        let mut n_el = 0;
        let mut el_index = vec![(None, None); m];
        if elastic.is_some() {
            for (i, slot) in el_index.iter_mut().enumerate() {
                let up = if self.cl[i].is_finite() {
                    n_el += 1;
                    Some(n + n_el - 1)
                } else {
                    None
                };
                let down = if self.cu[i].is_finite() {
                    n_el += 1;
                    Some(n + n_el - 1)
                } else {
                    None
                };
                *slot = (up, down);
            }
        }
        let nv = n + n_el;
        let mut hessian = vec![0.0; nv * nv];
        for i in 0..n {
            for j in 0..n {
                hessian[i * nv + j] = b.b[i * n + j];
            }
            hessian[i * nv + i] += delta;
        }
        let mut q = vec![0.0; nv];
        q[..n].copy_from_slice(&d.g);
        if let Some(rho) = elastic {
            for v in &mut q[n..] {
                *v = rho;
            }
        }
        let mut map = RowMap::default();
        let mut qp = QpData { n: nv, hessian, q, eq: Vec::new(), le: Vec::new() };
        for i in 0..m {
            let c = v.c[i] + shift.map_or(0.0, |s| s[i]);
            let (lo, hi) = (self.cl[i] - c, self.cu[i] - c);
            let mut a = vec![0.0; nv];
            a[..n].copy_from_slice(&d.jac[i * n..(i + 1) * n]);
            let (up, down) = el_index[i];
            if let Some(k) = up {
                a[k] = 1.0;
            }
            if let Some(k) = down {
                a[k] = -1.0;
            }
            if self.cl[i] == self.cu[i] {
                map.eq.push(i);
                qp.eq.push(Row { a, b: lo });
            } else {
                if hi.is_finite() {
                    map.le.push(Target::Upper(i));
                    qp.le.push(Row { a: a.clone(), b: hi });
                }
                if lo.is_finite() {
                    map.le.push(Target::Lower(i));
                    qp.le.push(Row { a: a.iter().map(|v| -v).collect(), b: -lo });
                }
            }
        }
        for j in 0..n {
            if self.hi[j].is_finite() {
                let mut a = vec![0.0; nv];
                a[j] = 1.0;
                map.le.push(Target::BoundUpper(j));
                qp.le.push(Row { a, b: self.hi[j] - x[j] });
            }
            if self.lo[j].is_finite() {
                let mut a = vec![0.0; nv];
                a[j] = -1.0;
                map.le.push(Target::BoundLower(j));
                qp.le.push(Row { a, b: x[j] - self.lo[j] });
            }
        }
        for k in n..nv {
            let mut a = vec![0.0; nv];
            a[k] = -1.0;
            map.le.push(Target::Elastic);
            qp.le.push(Row { a, b: 0.0 });
        }
        (qp, map)
    }

    /// Solves the QP with growing regularization when clarabel fails on it.
    fn solve_qp(
        &self,
        x: &[f64],
        v: &ScaledValues,
        d: &ScaledGradients,
        b: &DampedBfgs,
        elastic: Option<f64>,
        shift: Option<&[f64]>,
    ) -> Result<Option<Step>, String> {
        let scale = 1.0 + b.max_diagonal();
        let mut last = String::new();
        for delta in [0.0, 1e-8 * scale, 1e-5 * scale, 1e-2 * scale] {
            let (qp, map) = self.build_qp(x, v, d, b, delta, elastic, shift);
            match qp::solve(&qp) {
                QpOutcome::Solved(s) => {
                    let p = s.x[..self.n].to_vec();
                    let (mut lambda, mut nu) = (vec![0.0; self.m], vec![0.0; self.n]);
                    for (k, &i) in map.eq.iter().enumerate() {
                        lambda[i] = -s.y_eq[k];
                    }
                    for (k, t) in map.le.iter().enumerate() {
                        match *t {
                            Target::Upper(i) => lambda[i] -= s.y_le[k],
                            Target::Lower(i) => lambda[i] += s.y_le[k],
                            Target::BoundUpper(j) => nu[j] -= s.y_le[k],
                            Target::BoundLower(j) => nu[j] += s.y_le[k],
                            Target::Elastic => {}
                        }
                    }
                    let lin_violation = self.lin_violation(v, d, &p);
                    return Ok(Some(Step { p, lambda, nu, elastic: elastic.is_some(), lin_violation }));
                }
                QpOutcome::Infeasible => return Ok(None),
                QpOutcome::Failed(msg) => last = msg,
            }
        }
        Err(last)
    }

    /// The QP step at `x`: the ordinary QP, or the elastic one when its linearization is
    /// inconsistent.
    fn subproblem(&mut self, x: &[f64], v: &ScaledValues, d: &ScaledGradients, b: &DampedBfgs) -> SubproblemOutcome {
        match self.solve_qp(x, v, d, b, None, None) {
            // Multipliers above the elastic weight mean the linearization is close to
            // inconsistent; the elastic QP gives the same step whenever they are below it.
            Ok(Some(step)) if self.m == 0 || norm_inf(&step.lambda) <= self.rho => {
                return SubproblemOutcome::Step(step);
            }
            Ok(_) => {}
            Err(msg) => {
                // An ordinary QP clarabel cannot solve: the elastic one is always feasible and
                // may still be solvable.
                if self.m == 0 {
                    return SubproblemOutcome::Failed(format!("QP subproblem failed: {msg}"));
                }
            }
        }
        let viol: f64 = self.violations(v).iter().sum();
        let tol = self.options.optimality_tol * (1.0 + viol);
        // The largest reduction of the linearized violation any step can give: the elastic QP
        // without the objective at the largest weight.
        let probe_d = ScaledGradients { g: vec![0.0; self.n], jac: d.jac.clone() };
        let best = match self.solve_qp(x, v, &probe_d, b, Some(self.rho_max), None) {
            Ok(Some(probe)) => viol - probe.lin_violation.iter().sum::<f64>(),
            _ => 0.0,
        };
        loop {
            let step = match self.solve_qp(x, v, d, b, Some(self.rho), None) {
                Ok(Some(step)) => step,
                Ok(None) => return SubproblemOutcome::Failed("elastic QP subproblem reported infeasible".into()),
                Err(msg) => return SubproblemOutcome::Failed(format!("elastic QP subproblem failed: {msg}")),
            };
            let reduction = viol - step.lin_violation.iter().sum::<f64>();
            // Steering rule: the step must achieve a fair share of the possible reduction,
            // otherwise the weight grows.
            if best > tol && reduction < 0.1 * best && self.rho < self.rho_max {
                self.rho = (self.rho * 10.0).min(self.rho_max);
                continue;
            }
            // A point where the linearized violation cannot be reduced and the elastic step
            // vanishes is stationary for the violation: infeasible (unless already feasible).
            let small = norm_inf(&step.p) <= self.options.optimality_tol * (1.0 + norm_inf(x));
            return if best <= tol && small && viol > 0.0 {
                SubproblemOutcome::Infeasible(step)
            } else {
                SubproblemOutcome::Step(step)
            };
        }
    }

    /// Scaled optimality at `x` with the step's multipliers.
    fn optimality(&self, x: &[f64], v: &ScaledValues, d: &ScaledGradients, step: &Step) -> f64 {
        let mut r = self.lagrangian_gradient(d, &step.lambda);
        for (rj, nu) in r.iter_mut().zip(&step.nu) {
            *rj -= nu;
        }
        let mut worst = norm_inf(&r);
        for i in 0..self.m {
            let l = step.lambda[i];
            if self.cl[i] != self.cu[i] && l != 0.0 {
                let gap = if l > 0.0 { v.c[i] - self.cl[i] } else { self.cu[i] - v.c[i] };
                worst = worst.max(l.abs() * gap.abs());
            }
        }
        for (j, &l) in step.nu.iter().enumerate() {
            if l != 0.0 {
                let gap = if l > 0.0 { x[j] - self.lo[j] } else { self.hi[j] - x[j] };
                worst = worst.max(l.abs() * gap.abs());
            }
        }
        worst / (1.0 + norm_inf(&step.lambda).max(norm_inf(&step.nu)))
    }

    /// `x + αp`, clipped into the bounds (the QP keeps it inside up to rounding).
    fn trial_point(&self, x: &[f64], p: &[f64], alpha: f64) -> Vec<f64> {
        (0..self.n).map(|j| (x[j] + alpha * p[j]).clamp(self.lo[j], self.hi[j])).collect()
    }
}

#[derive(Copy, Clone, Debug)]
enum Target {
    Upper(usize),
    Lower(usize),
    BoundUpper(usize),
    BoundLower(usize),
    Elastic,
}

/// Which constraint or bound each QP row came from.
#[derive(Default)]
struct RowMap {
    eq: Vec<usize>,
    le: Vec<Target>,
}

/// How a line search ended.
enum LineSearch {
    /// A trial point decreased the merit function; `d` is `None` when the small-change test
    /// ended the run there without evaluating its gradients.
    Accepted {
        x: Vec<f64>,
        v: ScaledValues,
        d: Option<ScaledGradients>,
        phi: f64,
        alpha: f64,
    },
    Failed(Status, String),
}

/// What the line search needs to know about the current iterate.
struct Current<'a> {
    x: &'a [f64],
    v: &'a ScaledValues,
    d: &'a ScaledGradients,
    b: &'a DampedBfgs,
    step: &'a Step,
    mu: &'a [f64],
    phi0: f64,
    slope: f64,
    optimality: f64,
    feasibility: f64,
}

impl Sqp<'_> {
    fn merit(&self, v: &ScaledValues, mu: &[f64]) -> f64 {
        v.f + self.violations(v).iter().zip(mu).map(|(a, b)| a * b).sum::<f64>()
    }

    /// SLSQP's small-change test, guarded by the KKT measure at the last gradient point: a full
    /// ordinary QP step landed on a feasible point and changed the objective by at most
    /// `objective_change_tol · (1 + |f|)`, from a point whose optimality was already within
    /// `√optimality_tol`.
    fn small_change(&self, cur: &Current<'_>, vt: &ScaledValues, alpha: f64) -> bool {
        let o = self.options;
        alpha == 1.0
            && !cur.step.elastic
            && cur.optimality <= o.optimality_tol.sqrt()
            && self.violations(vt).iter().all(|&w| w <= o.feasibility_tol)
            && (vt.f - cur.v.f).abs() <= o.objective_change_tol * (1.0 + vt.f.abs())
    }

    /// Accepts `xt` if it decreases the merit function enough; then ends the run by the
    /// small-change test or evaluates the gradients there. `Err` carries a model failure.
    fn try_point(
        &mut self,
        cur: &Current<'_>,
        xt: Vec<f64>,
        vt: ScaledValues,
        alpha: f64,
        armijo_alpha: f64,
    ) -> Result<Option<LineSearch>, EvalError> {
        let phit = self.merit(&vt, cur.mu);
        if phit > cur.phi0 + 1e-4 * armijo_alpha * cur.slope {
            return Ok(None);
        }
        if self.small_change(cur, &vt, alpha) {
            return Ok(Some(LineSearch::Accepted { x: xt, v: vt, d: None, phi: phit, alpha }));
        }
        let dt = self.problem.gradients(&xt)?;
        Ok(Some(LineSearch::Accepted { x: xt, v: vt, d: Some(dt), phi: phit, alpha }))
    }

    /// Backtracking on the L1 merit function along the QP step, with one second-order
    /// correction after a rejected full step and halving after model failures.
    fn line_search(&mut self, cur: &Current<'_>) -> LineSearch {
        let (n, m) = (self.n, self.m);
        let o = self.options;
        let mut alpha = 1.0;
        let mut soc_pending = o.second_order_correction && m > 0 && !cur.step.elastic;
        let mut last_failure: Option<EvalError> = None;
        let mut trials = 0;
        while trials < o.max_line_search_steps {
            trials += 1;
            let xt = self.trial_point(cur.x, &cur.step.p, alpha);
            let vt = match self.problem.values(&xt) {
                Ok(vt) => vt,
                Err(e) => {
                    last_failure = Some(e);
                    alpha *= 0.5;
                    continue;
                }
            };
            last_failure = None;
            let phit = self.merit(&vt, cur.mu);
            let c_trial = vt.c.clone();
            match self.try_point(cur, xt, vt, alpha, alpha) {
                Ok(Some(done)) => return done,
                Ok(None) => {}
                Err(e) => {
                    last_failure = Some(e);
                    alpha *= 0.5;
                    continue;
                }
            }
            if soc_pending && alpha == 1.0 && trials < o.max_line_search_steps {
                // Second-order correction: the same QP with the constraints shifted by their
                // curvature along p, c(x + p) − c(x) − Jp, which keeps full steps near the
                // solution (the Maratos effect).
                soc_pending = false;
                let shift: Vec<f64> = (0..m)
                    .map(|i| c_trial[i] - cur.v.c[i] - dot(&cur.d.jac[i * n..(i + 1) * n], &cur.step.p))
                    .collect();
                if let Ok(Some(corr)) = self.solve_qp(cur.x, cur.v, cur.d, cur.b, None, Some(&shift)) {
                    trials += 1;
                    let xc = self.trial_point(cur.x, &corr.p, 1.0);
                    if let Ok(vc) = self.problem.values(&xc)
                        && let Ok(Some(done)) = self.try_point(cur, xc, vc, 1.0, 1.0)
                    {
                        return done;
                    }
                }
            }
            // Quadratic interpolation of φ along the step, kept within [0.1, 0.5]·α.
            let curvature = (phit - cur.phi0 - cur.slope * alpha) / (alpha * alpha);
            let next = if curvature > 0.0 { -cur.slope / (2.0 * curvature) } else { 0.5 * alpha };
            alpha = next.clamp(0.1 * alpha, 0.5 * alpha);
        }
        match last_failure {
            Some(e) => {
                LineSearch::Failed(Status::ModelFailure, format!("the model failed at every trial point; last: {e}"))
            }
            None if cur.step.elastic && cur.feasibility > o.feasibility_tol => LineSearch::Failed(
                Status::Infeasible,
                "no trial point reduced the merit function in elastic mode".to_string(),
            ),
            None => LineSearch::Failed(
                Status::LineSearchFailure,
                format!("no trial point reduced the merit function in {} trials", o.max_line_search_steps),
            ),
        }
    }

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
