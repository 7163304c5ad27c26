//! The SQP line search: backtracking on the L1 merit function along the QP step, one
//! second-order correction after a rejected full step, halving after model failures, and
//! SLSQP's small-change stop.

use super::bfgs::DampedBfgs;
use super::spec::{ScaledGradients, ScaledValues};
use super::sqp::Status;
use super::subproblem::{Sqp, Step, dot};
use anguilla_graph::EvalError;

/// How a line search ended.
pub(super) enum LineSearch {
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
pub(super) struct Current<'a> {
    pub(super) x: &'a [f64],
    pub(super) v: &'a ScaledValues,
    pub(super) d: &'a ScaledGradients,
    pub(super) b: &'a DampedBfgs,
    pub(super) step: &'a Step,
    pub(super) mu: &'a [f64],
    pub(super) phi0: f64,
    pub(super) slope: f64,
    pub(super) optimality: f64,
    pub(super) feasibility: f64,
}

impl Sqp<'_> {
    pub(super) fn merit(&self, v: &ScaledValues, mu: &[f64]) -> f64 {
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
    pub(super) fn line_search(&mut self, cur: &Current<'_>) -> LineSearch {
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
}
