//! The 2-D Bratu problem `Δu + λ eᵘ = 0` on the unit square with `u = 0` on the boundary,
//! discretized by the five-point stencil on an `m × m` grid of interior points (`h = 1/(m+1)`),
//! with a hand-assembled sparse Jacobian.
//!
//! The Jacobian `J = Δ_h + λ diag(eᵘ)` is symmetric and, on the lower solution branch below the
//! turning point (λ* ≈ 6.808), negative definite: `−J` is SPD. The Cholesky variant therefore
//! factorizes `−J` and negates the right-hand side of each solve (`J x = b ⇔ (−J) x = −b`).

use anguilla_graph::{
    EvalError, Factorization, JacobianError, LinearError, LinearKind, LinearSolver, NonlinearSystem, SparsityPattern,
};
use anguilla_solvers::FaerLinearSolver;
use std::ops::Range;

/// The discretized Bratu problem.
pub struct Bratu {
    /// Interior points per side.
    pub m: usize,
    /// The load parameter λ (dimensionless).
    pub lambda: f64,
    /// The pattern of `J` (full, both triangles).
    pub pattern: SparsityPattern,
    /// Position of each diagonal entry in the value array.
    diagonal: Vec<usize>,
    /// Stored values of `J` (or `−J` for Cholesky).
    values: Vec<f64>,
    negate: bool,
    /// The factorization kept for solves.
    pub factorization: Box<dyn Factorization>,
}

impl Bratu {
    /// The problem on an `m × m` grid, factorized with `kind` (`SparseLlt` factorizes `−J`).
    pub fn new(m: usize, lambda: f64, kind: LinearKind) -> Self {
        let pattern = Self::pattern(m);
        let diagonal = (0..m * m).map(|k| pattern.position(k, k).unwrap()).collect();
        let factorization = FaerLinearSolver::new(kind).analyze(&pattern).unwrap();
        Bratu {
            m,
            lambda,
            values: vec![0.0; pattern.nnz()],
            pattern,
            diagonal,
            negate: kind == LinearKind::SparseLlt,
            factorization,
        }
    }

    /// The five-point pattern of an `m × m` grid (unknown `k = i + m·j`).
    pub fn pattern(m: usize) -> SparsityPattern {
        let mut entries = Vec::with_capacity(5 * m * m);
        for j in 0..m {
            for i in 0..m {
                let k = i + m * j;
                entries.push((k, k));
                if i > 0 {
                    entries.push((k - 1, k));
                }
                if i + 1 < m {
                    entries.push((k + 1, k));
                }
                if j > 0 {
                    entries.push((k - m, k));
                }
                if j + 1 < m {
                    entries.push((k + m, k));
                }
            }
        }
        SparsityPattern::from_entries(m * m, m * m, &entries)
    }

    /// Writes the values of `J(u)` (negated for Cholesky) in the pattern's order.
    pub fn assemble(&mut self, u: &[f64]) {
        let h2 = 1.0 / ((self.m + 1) as f64).powi(2);
        let sign = if self.negate { -1.0 } else { 1.0 };
        self.values.iter_mut().for_each(|v| *v = sign / h2);
        for (k, &d) in self.diagonal.iter().enumerate() {
            self.values[d] = sign * (-4.0 / h2 + self.lambda * u[k].exp());
        }
    }

    /// The stored values of the last assembled matrix.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

impl NonlinearSystem for Bratu {
    fn len(&self) -> usize {
        self.m * self.m
    }
    fn label(&self) -> &str {
        "bratu"
    }
    fn residual(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        let m = self.m;
        let inv_h2 = ((m + 1) as f64).powi(2);
        for j in 0..m {
            for i in 0..m {
                let k = i + m * j;
                let mut lap = -4.0 * u[k];
                if i > 0 {
                    lap += u[k - 1];
                }
                if i + 1 < m {
                    lap += u[k + 1];
                }
                if j > 0 {
                    lap += u[k - m];
                }
                if j + 1 < m {
                    lap += u[k + m];
                }
                r[k] = lap * inv_h2 + self.lambda * u[k].exp();
            }
        }
        Ok(())
    }
    fn factor_jacobian(&mut self, u: &[f64]) -> Result<(), JacobianError> {
        self.assemble(u);
        self.factorization.factor(&self.values)?;
        Ok(())
    }
    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        if self.negate {
            rhs.iter_mut().for_each(|v| *v = -*v);
        }
        self.factorization.solve_in_place(rhs)
    }
    #[allow(clippy::single_range_in_vec_init, reason = "one block holding every unknown")]
    fn blocks(&self) -> Vec<Range<usize>> {
        vec![0..self.len()]
    }
    fn factor_block(&mut self, _: usize, u: &[f64]) -> Result<(), JacobianError> {
        self.factor_jacobian(u)
    }
    fn solve_block(&mut self, _: usize, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.solve(rhs)
    }
}
