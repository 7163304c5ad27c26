//! Dense convex QP subproblems `min ½xᵀHx + qᵀx` subject to equality and `≤` rows, solved by
//! clarabel's interior-point method with tight tolerances and then polished on the identified
//! active set, so that active bounds hold exactly and multipliers are those of the exact QP.
//!
//! Clarabel's iterates are interior-point accurate, not active-set exact: on weakly active
//! bounds the error is of the order of the square root of its tolerance. The polish solves the
//! equality-constrained QP of the rows clarabel found active (a dense KKT system) and keeps the
//! result only if it is primal and dual feasible; otherwise clarabel's solution stands.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use faer::Mat;
use faer::prelude::Solve;

/// One constraint row `a·x (= or ≤) b`, with `a` dense.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Row {
    pub a: Vec<f64>,
    pub b: f64,
}

/// A dense QP: `min ½xᵀHx + qᵀx` s.t. `eq` rows hold with equality and `le` rows as `≤`.
#[derive(Clone, Debug, Default)]
pub(crate) struct QpData {
    /// Number of unknowns.
    pub n: usize,
    /// Symmetric Hessian, row-major `n × n`.
    pub hessian: Vec<f64>,
    /// Linear term.
    pub q: Vec<f64>,
    pub eq: Vec<Row>,
    pub le: Vec<Row>,
}

/// A QP solution with multipliers in clarabel's convention `Hx + q + Aᵀy = 0`
/// (`y ≥ 0` on `≤` rows).
#[derive(Clone, Debug)]
pub(crate) struct QpSolution {
    pub x: Vec<f64>,
    pub y_eq: Vec<f64>,
    pub y_le: Vec<f64>,
}

#[derive(Clone, Debug)]
pub(crate) enum QpOutcome {
    Solved(QpSolution),
    Infeasible,
    Failed(String),
}

/// Interior-point tolerances; tight because the SQP reads active sets and multipliers off the
/// solution (and the polish repairs the rest).
const TOL: f64 = 1e-10;

/// Solves `qp`: clarabel on the objective normalized to unit scale (clarabel can stall on
/// badly scaled small QPs), retried with relaxed tolerances when it reports a failure, then
/// the active-set polish.
pub(crate) fn solve(qp: &QpData) -> QpOutcome {
    let scale = qp.hessian.iter().chain(&qp.q).fold(1.0f64, |a, v| a.max(v.abs()));
    let mut last = String::new();
    for tol in [TOL, RELAXED_TOL] {
        match clarabel(qp, scale, tol) {
            Ok((raw, slack_le)) => {
                return match polish(qp, &raw, &slack_le) {
                    Some(p) => QpOutcome::Solved(p),
                    None => QpOutcome::Solved(raw),
                };
            }
            Err(QpOutcome::Failed(msg)) => last = msg,
            Err(other) => return other,
        }
    }
    QpOutcome::Failed(last)
}

/// Tolerances of the retry after a clarabel failure.
const RELAXED_TOL: f64 = 1e-8;

/// One clarabel solve of `qp` with its objective divided by `scale`; returns the solution (with
/// multipliers of the unscaled QP) and the slacks of the `≤` rows.
fn clarabel(qp: &QpData, scale: f64, tol: f64) -> Result<(QpSolution, Vec<f64>), QpOutcome> {
    let n = qp.n;
    // Upper triangle of H, column by column.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            let v = qp.hessian[i * n + j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v / scale);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let q: Vec<f64> = qp.q.iter().map(|v| v / scale).collect();
    let rows: Vec<&Row> = qp.eq.iter().chain(&qp.le).collect();
    let m = rows.len();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for (i, r) in rows.iter().enumerate() {
            if r.a[j] != 0.0 {
                rowval.push(i);
                nzval.push(r.a[j]);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, n, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|r| r.b).collect();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if !qp.eq.is_empty() {
        cones.push(ZeroConeT(qp.eq.len()));
    }
    if !qp.le.is_empty() {
        cones.push(NonnegativeConeT(qp.le.len()));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(tol * 100.0)
        .build()
        .map_err(|e| QpOutcome::Failed(format!("clarabel settings: {e}")))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| QpOutcome::Failed(format!("clarabel set-up: {e}")))?;
    solver.solve();
    let sol = &solver.solution;
    // `AlmostSolved` (reduced accuracy) is accepted: the polish usually restores full
    // accuracy, and the SQP's own tests judge the step either way.
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => return Err(QpOutcome::Infeasible),
        other => return Err(QpOutcome::Failed(format!("clarabel status {other:?}"))),
    }
    if sol.x.iter().chain(&sol.z).any(|v| !v.is_finite()) {
        return Err(QpOutcome::Failed("clarabel returned a non-finite solution".into()));
    }
    let ne = qp.eq.len();
    let raw = QpSolution {
        x: sol.x.clone(),
        y_eq: sol.z[..ne].iter().map(|y| y * scale).collect(),
        y_le: sol.z[ne..].iter().map(|y| y * scale).collect(),
    };
    // Complementarity `y·s` holds in either scaling, so comparing them stays meaningful.
    Ok((raw, sol.s[ne..].iter().map(|s| s * scale).collect()))
}

/// Solves the equality-constrained QP on the active set clarabel identified (rows whose dual
/// exceeds their slack) and checks primal and dual feasibility of the result.
fn polish(qp: &QpData, raw: &QpSolution, slack_le: &[f64]) -> Option<QpSolution> {
    let n = qp.n;
    let active: Vec<usize> = (0..qp.le.len()).filter(|&i| raw.y_le[i] > slack_le[i]).collect();
    let rows: Vec<&Row> = qp.eq.iter().chain(active.iter().map(|&i| &qp.le[i])).collect();
    let k = rows.len();
    if k > n {
        // More active rows than unknowns: degenerate, the KKT matrix is singular.
        return None;
    }
    let dim = n + k;
    let mut kkt = Mat::<f64>::zeros(dim, dim);
    let mut rhs = Mat::<f64>::zeros(dim, 1);
    for i in 0..n {
        for j in 0..n {
            kkt[(i, j)] = qp.hessian[i * n + j];
        }
        rhs[(i, 0)] = -qp.q[i];
    }
    for (r, row) in rows.iter().enumerate() {
        for j in 0..n {
            kkt[(n + r, j)] = row.a[j];
            kkt[(j, n + r)] = row.a[j];
        }
        rhs[(n + r, 0)] = row.b;
    }
    let z = kkt.partial_piv_lu().solve(&rhs);
    if (0..dim).any(|i| !z[(i, 0)].is_finite()) {
        return None;
    }
    // Residual check: a singular KKT matrix gives a solution that does not solve it.
    let scale = 1.0
        + (0..dim).map(|i| rhs[(i, 0)].abs()).fold(0.0, f64::max)
        + (0..dim).map(|i| z[(i, 0)].abs()).fold(0.0, f64::max)
            * (0..dim).flat_map(|i| (0..dim).map(move |j| (i, j))).map(|(i, j)| kkt[(i, j)].abs()).fold(0.0, f64::max);
    for i in 0..dim {
        let mut s = -rhs[(i, 0)];
        for j in 0..dim {
            s += kkt[(i, j)] * z[(j, 0)];
        }
        if s.abs() > 1e-11 * scale {
            return None;
        }
    }
    let x: Vec<f64> = (0..n).map(|i| z[(i, 0)]).collect();
    let y: Vec<f64> = (n..dim).map(|i| z[(i, 0)]).collect();
    let y_scale = 1.0 + y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut y_le = vec![0.0; qp.le.len()];
    for (r, &i) in active.iter().enumerate() {
        let yi = y[qp.eq.len() + r];
        if yi < -1e-9 * y_scale {
            return None;
        }
        y_le[i] = yi.max(0.0);
    }
    for (i, row) in qp.le.iter().enumerate() {
        if active.contains(&i) {
            continue;
        }
        let ax: f64 = row.a.iter().zip(&x).map(|(a, x)| a * x).sum();
        if ax > row.b + 1e-9 * (1.0 + row.b.abs()) {
            return None;
        }
    }
    Some(QpSolution { x, y_eq: y[..qp.eq.len()].to_vec(), y_le })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn qp2() -> QpData {
        // min ½(4x² + 2xy + 2y²) + x + y  s.t.  x + y = 1, x ≥ 0, y ≥ 0  →  (0.25, 0.75).
        QpData {
            n: 2,
            hessian: vec![4.0, 1.0, 1.0, 2.0],
            q: vec![1.0, 1.0],
            eq: vec![Row { a: vec![1.0, 1.0], b: 1.0 }],
            le: vec![Row { a: vec![-1.0, 0.0], b: 0.0 }, Row { a: vec![0.0, -1.0], b: 0.0 }],
        }
    }

    #[test]
    fn solves_a_small_qp_exactly() {
        let QpOutcome::Solved(s) = solve(&qp2()) else { panic!("not solved") };
        assert!((s.x[0] - 0.25).abs() < 1e-14 && (s.x[1] - 0.75).abs() < 1e-14, "{:?}", s.x);
    }

    #[test]
    fn weakly_active_bound_is_exact_after_polish() {
        // min ½((x-1)² + y²) s.t. y ≥ 0: the bound on y is weakly active (zero multiplier).
        let qp = QpData {
            n: 2,
            hessian: vec![1.0, 0.0, 0.0, 1.0],
            q: vec![-1.0, 0.0],
            eq: vec![],
            le: vec![Row { a: vec![0.0, -1.0], b: 0.0 }, Row { a: vec![1.0, 1.0], b: 1.0 }],
        };
        let QpOutcome::Solved(s) = solve(&qp) else { panic!("not solved") };
        assert!((s.x[0] - 1.0).abs() < 1e-12 && s.x[1].abs() < 1e-12, "{:?}", s.x);
    }

    #[test]
    fn badly_scaled_objective_is_solved() {
        // A one-variable QP an SQP met after a near-singular point: clarabel stalls on it
        // (InsufficientProgress) at tight tolerances unless the objective is normalized; the
        // relaxed retry alone also rescues it.
        let qp = QpData {
            n: 1,
            hessian: vec![16776173.765587293],
            q: vec![-8.313845381949912],
            eq: vec![],
            le: vec![Row { a: vec![1.0], b: 1.9921876890412604 }, Row { a: vec![-1.0], b: 2.0078123109587396 }],
        };
        let QpOutcome::Solved(s) = solve(&qp) else { panic!("not solved") };
        let exact = 8.313845381949912 / 16776173.765587293;
        assert!((s.x[0] - exact).abs() < 1e-15, "{} vs {exact}", s.x[0]);
    }

    #[test]
    fn reports_infeasible_rows() {
        let qp = QpData {
            n: 1,
            hessian: vec![1.0],
            q: vec![0.0],
            eq: vec![],
            le: vec![Row { a: vec![1.0], b: -1.0 }, Row { a: vec![-1.0], b: -1.0 }],
        };
        assert!(matches!(solve(&qp), QpOutcome::Infeasible));
    }
}
