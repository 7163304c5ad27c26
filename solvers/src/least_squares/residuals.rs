//! Residual models for least squares: a residual vector and its Jacobian with respect to the
//! parameters, from a graph's compiled programs or from plain closures.

use crate::optimize::OptimizeError;
use anguilla_graph::{EvalError, Graph, JacobianProgram, Mode, Program, VarId};
use std::ops::Range;

/// A residual vector `r(x)` (`n_residuals` entries) of `n_params` parameters, with its Jacobian.
///
/// Failures are values: an [`EvalError`] makes the solver shorten its step.
pub trait Residuals {
    /// Number of parameters.
    fn n_params(&self) -> usize;

    /// Number of residuals.
    fn n_residuals(&self) -> usize;

    /// Writes `r(x)` into `r`.
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError>;

    /// Writes `∂r/∂x` at `x` into `jac`, row-major `n_residuals × n_params`.
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError>;
}

/// Residuals from two closures: `r(x, out)` and `J(x, out)` (row-major).
pub struct ClosureResiduals<F, J> {
    n_params: usize,
    n_residuals: usize,
    residuals: F,
    jacobian: J,
}

impl<F, J> ClosureResiduals<F, J>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
    J: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
{
    /// Residuals of `n_params` parameters with `n_residuals` entries.
    pub fn new(n_params: usize, n_residuals: usize, residuals: F, jacobian: J) -> Self {
        ClosureResiduals { n_params, n_residuals, residuals, jacobian }
    }
}

impl<F, J> Residuals for ClosureResiduals<F, J>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
    J: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
{
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_residuals(&self) -> usize {
        self.n_residuals
    }
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        (self.residuals)(x, r)
    }
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError> {
        (self.jacobian)(x, jac)
    }
}

/// Residuals of a graph: one variable (any shape, flattened) as a function of parameter
/// inputs, through a compiled [`Program`] and a [`JacobianProgram`] (forward mode when there
/// are fewer parameters than residuals, as usual in calibration).
pub struct GraphResiduals {
    primal: Program,
    jacobian: JacobianProgram,
    residual: VarId,
    params: Vec<(VarId, Range<usize>)>,
    n_params: usize,
    n_residuals: usize,
}

impl std::fmt::Debug for GraphResiduals {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphResiduals")
            .field("n_params", &self.n_params)
            .field("n_residuals", &self.n_residuals)
            .finish()
    }
}

impl GraphResiduals {
    /// Compiles the residual `residual` as a function of the inputs `params`, flattened in
    /// order.
    ///
    /// # Errors
    /// [`OptimizeError::InvalidProblem`] when a parameter is not an input or an input the
    /// residual needs has no default; [`OptimizeError::Graph`] when compiling fails.
    pub fn new(g: &Graph, residual: VarId, params: &[VarId]) -> Result<GraphResiduals, OptimizeError> {
        for &p in params {
            if !g.contains(p) || !g.is_input(p) {
                return Err(OptimizeError::InvalidProblem(format!("{}: a parameter must be an input", g.label(p))));
            }
        }
        let primal = Program::compile(g, &[residual])?;
        for &v in primal.inputs() {
            if !params.contains(&v) && g.input_default(v).is_none() {
                return Err(OptimizeError::InvalidProblem(format!(
                    "input {} is needed by the residual but is neither a parameter nor has a default value",
                    g.label(v)
                )));
            }
        }
        let jacobian = JacobianProgram::new(g, &[residual], params, Mode::Auto)?;
        let mut at = 0;
        let params: Vec<(VarId, Range<usize>)> = params
            .iter()
            .map(|&v| {
                let n = g.shape(v).size();
                at += n;
                (v, at - n..at)
            })
            .collect();
        Ok(GraphResiduals { primal, jacobian, residual, params, n_params: at, n_residuals: g.shape(residual).size() })
    }
}

impl Residuals for GraphResiduals {
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_residuals(&self) -> usize {
        self.n_residuals
    }
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        for (v, range) in &self.params {
            if self.primal.has_input(*v) {
                self.primal.set(*v, &x[range.clone()])?;
            }
        }
        self.primal.run()?;
        r.copy_from_slice(self.primal.get(self.residual)?);
        Ok(())
    }
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError> {
        for (v, range) in &self.params {
            self.jacobian.set(*v, &x[range.clone()])?;
        }
        let j = self.jacobian.evaluate()?;
        jac.copy_from_slice(&j.data);
        Ok(())
    }
}
