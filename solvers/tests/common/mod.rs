//! Hand-written nonlinear systems shared by the solver tests (no graph involved).

#![allow(dead_code)]

pub mod bratu;

use anguilla_graph::{
    EvalError, Factorization, IterationLog, JacobianError, LinearError, LinearKind, LinearSolver, NonlinearSystem,
    SparsityPattern,
};
use anguilla_solvers::FaerLinearSolver;
use std::ops::Range;

type ResidualFn = Box<dyn FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>>;
type JacobianFn = Box<dyn FnMut(&[f64], &mut [f64])>;

/// A small system given by closures: the residual and its dense column-major Jacobian, solved
/// with the project's dense LU (the full matrix) and per-block dense LUs.
pub struct DenseSystem {
    label: String,
    n: usize,
    residual: ResidualFn,
    jacobian: JacobianFn,
    blocks: Vec<Range<usize>>,
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
    jac: Vec<f64>,
    lu: Box<dyn Factorization>,
    block_lus: Vec<Box<dyn Factorization>>,
    /// Every state the residual was evaluated at.
    pub trace: Vec<Vec<f64>>,
    /// Calls of `factor_jacobian`.
    pub full_factorizations: usize,
    /// The state of the last `factor_jacobian` call.
    pub factored_at: Option<Vec<f64>>,
    /// Calls of `factor_block`.
    pub block_factorizations: usize,
}

impl DenseSystem {
    pub fn new(
        label: &str,
        n: usize,
        residual: impl FnMut(&[f64], &mut [f64]) -> Result<(), EvalError> + 'static,
        jacobian: impl FnMut(&[f64], &mut [f64]) + 'static,
    ) -> Self {
        let solver = FaerLinearSolver::new(LinearKind::DenseLu);
        #[allow(clippy::single_range_in_vec_init, reason = "one block holding every unknown")]
        DenseSystem {
            label: label.to_string(),
            n,
            residual: Box::new(residual),
            jacobian: Box::new(jacobian),
            blocks: vec![0..n],
            lower: None,
            upper: None,
            jac: vec![0.0; n * n],
            lu: solver.analyze(&SparsityPattern::dense(n, n)).unwrap(),
            block_lus: Vec::new(),
            trace: Vec::new(),
            full_factorizations: 0,
            factored_at: None,
            block_factorizations: 0,
        }
    }

    pub fn with_blocks(mut self, blocks: Vec<Range<usize>>) -> Self {
        let solver = FaerLinearSolver::new(LinearKind::DenseLu);
        self.block_lus =
            blocks.iter().map(|b| solver.analyze(&SparsityPattern::dense(b.len(), b.len())).unwrap()).collect();
        self.blocks = blocks;
        self
    }

    pub fn with_bounds(mut self, lower: Option<Vec<f64>>, upper: Option<Vec<f64>>) -> Self {
        self.lower = lower;
        self.upper = upper;
        self
    }
}

impl NonlinearSystem for DenseSystem {
    fn len(&self) -> usize {
        self.n
    }
    fn label(&self) -> &str {
        &self.label
    }
    fn residual(&mut self, y: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        self.trace.push(y.to_vec());
        (self.residual)(y, r)
    }
    fn factor_jacobian(&mut self, y: &[f64]) -> Result<(), JacobianError> {
        self.full_factorizations += 1;
        self.factored_at = Some(y.to_vec());
        (self.jacobian)(y, &mut self.jac);
        self.lu.factor(&self.jac)?;
        Ok(())
    }
    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.lu.solve_in_place(rhs)
    }
    fn blocks(&self) -> Vec<Range<usize>> {
        self.blocks.clone()
    }
    fn factor_block(&mut self, b: usize, y: &[f64]) -> Result<(), JacobianError> {
        self.block_factorizations += 1;
        (self.jacobian)(y, &mut self.jac);
        let range = self.blocks[b].clone();
        let mut values = Vec::with_capacity(range.len() * range.len());
        for c in range.clone() {
            for r in range.clone() {
                values.push(self.jac[c * self.n + r]);
            }
        }
        self.block_lus[b].factor(&values)?;
        Ok(())
    }
    fn solve_block(&mut self, b: usize, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.block_lus[b].solve_in_place(rhs)
    }
    fn lower_bounds(&self) -> Option<&[f64]> {
        self.lower.as_deref()
    }
    fn upper_bounds(&self) -> Option<&[f64]> {
        self.upper.as_deref()
    }
}

/// A scalar system `f(y) = 0` with derivative `df`.
pub fn scalar(
    label: &str,
    f: impl Fn(f64) -> Result<f64, EvalError> + 'static,
    df: impl Fn(f64) -> f64 + 'static,
) -> DenseSystem {
    DenseSystem::new(
        label,
        1,
        move |y, r| {
            r[0] = f(y[0])?;
            Ok(())
        },
        move |y, j| j[0] = df(y[0]),
    )
}

/// Collects the iteration log of a solve.
pub fn collect_log(log: &mut Vec<IterationLog>) -> impl FnMut(&IterationLog) + '_ {
    move |entry| log.push(entry.clone())
}

/// A small deterministic generator (SplitMix64) for test matrices.
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}
