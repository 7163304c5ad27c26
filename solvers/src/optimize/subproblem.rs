//! The SQP subproblem: the QP at the current point (ordinary, or elastic when the
//! linearization is inconsistent or its multipliers exceed the elastic weight), its
//! multipliers mapped back to constraints and bounds, and the optimality measure.

use super::bfgs::DampedBfgs;
use super::problem::Problem;
use super::qp::{self, QpData, QpOutcome, Row};
use super::spec::{ScaledGradients, ScaledValues};
use super::sqp::SqpOptions;

/// A QP step with its multipliers.
pub(super) struct Step {
    pub(super) p: Vec<f64>,
    pub(super) lambda: Vec<f64>,
    pub(super) nu: Vec<f64>,
    pub(super) elastic: bool,
    /// Per constraint: violation of the linearization `c + Jp`.
    pub(super) lin_violation: Vec<f64>,
}

pub(super) enum SubproblemOutcome {
    Step(Step),
    /// The point is stationary for the (linearized) constraint violation.
    Infeasible(Step),
    Failed(String),
}

pub(super) fn violation(c: f64, lo: f64, hi: f64) -> f64 {
    (lo - c).max(c - hi).max(0.0)
}

pub(super) fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The state of an SQP run that the subproblem and the line search share.
pub(super) struct Sqp<'a> {
    pub(super) problem: &'a mut Problem,
    pub(super) options: &'a SqpOptions,
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
    pub(super) cl: Vec<f64>,
    pub(super) cu: Vec<f64>,
    pub(super) rho: f64,
    pub(super) rho_max: f64,
}

impl Sqp<'_> {
    /// `g − Jᵀλ` (the bound multipliers cancel in BFGS differences).
    pub(super) fn lagrangian_gradient(&self, d: &ScaledGradients, lambda: &[f64]) -> Vec<f64> {
        let mut r = d.g.clone();
        for (row, l) in d.jac.chunks_exact(self.n).zip(lambda) {
            for (rj, a) in r.iter_mut().zip(row) {
                *rj -= a * l;
            }
        }
        r
    }

    pub(super) fn lin_violation(&self, v: &ScaledValues, d: &ScaledGradients, p: &[f64]) -> Vec<f64> {
        (0..self.m)
            .map(|i| violation(v.c[i] + dot(&d.jac[i * self.n..(i + 1) * self.n], p), self.cl[i], self.cu[i]))
            .collect()
    }

    pub(super) fn violations(&self, v: &ScaledValues) -> Vec<f64> {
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
    pub(super) fn solve_qp(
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
    pub(super) fn subproblem(
        &mut self,
        x: &[f64],
        v: &ScaledValues,
        d: &ScaledGradients,
        b: &DampedBfgs,
    ) -> SubproblemOutcome {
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
    pub(super) fn optimality(&self, x: &[f64], v: &ScaledValues, d: &ScaledGradients, step: &Step) -> f64 {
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
    pub(super) fn trial_point(&self, x: &[f64], p: &[f64], alpha: f64) -> Vec<f64> {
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
