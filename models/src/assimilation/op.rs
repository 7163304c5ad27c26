//! A model's predictions as one graph model operation, so fits and score tests take their
//! derivatives from the graph: [`ModelResponse`] maps the fit variables `z` to the predictions
//! `ŷ` at every row; its forward and reverse rules multiply by [`ModelResponseJacobian`], a model
//! operation holding `∂ŷ/∂z` (from the material laws' parameter sensitivities), which declines
//! further derivatives.
//!
//! [`ResidualGraph`] builds `r = ŷ[rows] − y[rows]` on top, the graph a Levenberg–Marquardt fit
//! runs through (`GraphResiduals`: a compiled program for `r`, a forward-mode Jacobian program
//! for `∂r/∂z`).

use super::model::{Response, RowFailure};
use anguilla_graph::{
    Array, ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity,
};
use anguilla_ops::{Indices, gather, mat_vec, sub, transpose};
use std::sync::{Arc, Mutex};

/// A response shared by the graph operations, with the last row failure (for messages that
/// name the row).
#[derive(Clone)]
pub struct SharedResponse {
    inner: Arc<dyn Response + Send + Sync>,
    failure: Arc<Mutex<Option<RowFailure>>>,
}

impl std::fmt::Debug for SharedResponse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({} rows, {} fit variables)", self.inner.name(), self.inner.n_rows(), self.inner.n_params())
    }
}

impl SharedResponse {
    /// Wraps a response.
    pub fn new(inner: Arc<dyn Response + Send + Sync>) -> Self {
        SharedResponse { inner, failure: Arc::new(Mutex::new(None)) }
    }

    /// The response.
    pub fn response(&self) -> &(dyn Response + Send + Sync) {
        self.inner.as_ref()
    }

    /// The last failure at a row, if any (cleared by reading).
    pub fn take_failure(&self) -> Option<RowFailure> {
        self.failure.lock().ok().and_then(|mut f| f.take())
    }

    fn evaluate(&self, z: &[f64], y: &mut [f64], jac: Option<&mut [f64]>) -> Result<(), EvalError> {
        self.inner.evaluate(z, y, jac).map_err(|f| {
            let message = format!("row {}: {}", f.row, f.message);
            if let Ok(mut slot) = self.failure.lock() {
                *slot = Some(f);
            }
            EvalError::domain(message)
        })
    }
}

fn check(op: &dyn Op, r: &SharedResponse, inputs: &[Shape]) -> Result<(), ShapeError> {
    let [z] = arity::<1>(op, inputs)?;
    if z.dims() != [r.inner.n_params()] {
        return Err(ShapeError::new(format!("{}: z must have shape ({},), found {z}", op.name(), r.inner.n_params())));
    }
    Ok(())
}

/// Predictions `ŷ(z)` of a response at every row.
///
/// # Rules
/// - evaluate: the response's predictions (a row it cannot evaluate is a domain error);
/// - jvp: `ẏ = J ż`; vjp: `z̄ = Jᵀ ȳ`, with `J` from [`ModelResponseJacobian`].
#[derive(Debug, Clone)]
pub struct ModelResponse {
    response: SharedResponse,
}

impl Op for ModelResponse {
    fn name(&self) -> &'static str {
        "model_response"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        check(self, &self.response, inputs)?;
        Ok(vec![Shape::from([self.response.inner.n_rows()])])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        self.response.evaluate(x[0].data, y[0].data, None)
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(z_dot) = x_dot[0] else { return Ok(vec![None]) };
        let j = g.apply1(ModelResponseJacobian { response: self.response.clone() }, &[at.input(0)])?;
        Ok(vec![Some(mat_vec(g, j, z_dot)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(y_bar), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let j = g.apply1(ModelResponseJacobian { response: self.response.clone() }, &[at.input(0)])?;
        let jt = transpose(g, j)?;
        Ok(vec![Some(mat_vec(g, jt, y_bar)?)])
    }
    fn describe(&self) -> String {
        format!("{:?}", self.response)
    }
}

/// `∂ŷ/∂z` of a response, shape `(n_rows, n_params)`.
///
/// # Rules
/// - evaluate: the response's Jacobian (exact: material parameter sensitivities, the Mullins
///   history term, implicit lateral stretches);
/// - jvp, vjp: declined (a model operation without second derivatives).
#[derive(Debug, Clone)]
pub struct ModelResponseJacobian {
    response: SharedResponse,
}

impl Op for ModelResponseJacobian {
    fn name(&self) -> &'static str {
        "model_response_jacobian"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        check(self, &self.response, inputs)?;
        Ok(vec![Shape::from([self.response.inner.n_rows(), self.response.inner.n_params()])])
    }
    fn scratch_len(&self, _inputs: &[Shape]) -> usize {
        self.response.inner.n_rows()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        self.response.evaluate(x[0].data, ctx.scratch, Some(y[0].data))
    }
    fn jvp(&self, _: &mut Graph, at: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _: &mut Graph, at: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

fn declined(op: &str, at: &Site) -> GraphError {
    GraphError::NotDifferentiable {
        op: op.to_string(),
        op_id: Some(at.op()),
        reason: "the model's Jacobian is a model operation without second derivatives".into(),
    }
}

/// Adds `ŷ = model_response(z)` to `g`.
///
/// # Errors
/// [`GraphError::Shape`] when `z` does not have the response's parameter count.
#[track_caller]
pub fn model_response(g: &mut Graph, response: &SharedResponse, z: VarId) -> Result<VarId, GraphError> {
    g.apply1(ModelResponse { response: response.clone() }, &[z])
}

/// The graph of a fit: input `z`, predictions `ŷ` at every row, residuals at the fitted rows.
#[derive(Debug)]
pub struct ResidualGraph {
    /// The graph.
    pub graph: Graph,
    /// Fit variables (input, shape `(n_params,)`).
    pub z: VarId,
    /// Predictions at every row.
    pub predictions: VarId,
    /// `ŷ[rows] − y[rows]`.
    pub residual: VarId,
}

impl ResidualGraph {
    /// Builds the graph for `response`, observations `y` (every row) and the fitted `rows`, with
    /// `z0` as the input's default value.
    ///
    /// # Errors
    /// A graph error (shapes).
    pub fn new(response: &SharedResponse, y: &[f64], rows: &[usize], z0: &[f64]) -> Result<Self, GraphError> {
        let mut g = Graph::new();
        let z = g.input_with("z", Array::vector(z0.to_vec()));
        let predictions = model_response(&mut g, response, z)?;
        let fitted = gather(&mut g, predictions, 0, &Indices::new([rows.len()], rows.to_vec()))?;
        let observed = g.constant(Array::vector(rows.iter().map(|&i| y[i]).collect()));
        let residual = sub(&mut g, fitted, observed)?;
        Ok(ResidualGraph { graph: g, z, predictions, residual })
    }
}

/// Predictions and `∂ŷ/∂z` at `z` through the graph: a compiled program for `ŷ` and a
/// forward-mode Jacobian program (one `jvp` run per fit variable).
///
/// # Errors
/// The model's failure at a row (also kept in `response` for [`SharedResponse::take_failure`]),
/// or a graph error.
pub fn graph_jacobian(response: &SharedResponse, z: &[f64]) -> Result<(Vec<f64>, Vec<f64>), EvalError> {
    let mut g = Graph::new();
    let zv = g.input_with("z", Array::vector(z.to_vec()));
    let y = model_response(&mut g, response, zv).map_err(|e| EvalError::input(e.to_string()))?;
    let mut jp = anguilla_graph::JacobianProgram::new(&g, &[y], &[zv], anguilla_graph::Mode::Forward)
        .map_err(|e| EvalError::input(e.to_string()))?;
    let j = jp.evaluate()?;
    let mut p = anguilla_graph::Program::compile(&g, &[y]).map_err(|e| EvalError::input(e.to_string()))?;
    p.run()?;
    Ok((p.get(y)?.to_vec(), j.data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assimilation::experiment::read_experiment;
    use crate::assimilation::extension::Extension;
    use crate::assimilation::model::{CouponResponse, ModelSpec, scales_for};
    use anguilla_graph::{CheckOptions, JacobianProgram, Mode, Program, check_derivatives, jvp};

    fn response(ext: Option<Extension>) -> SharedResponse {
        let text = "mode,stretch,nominal_stress_pa,time_s\nuniaxial,1.2,1,1\nuniaxial,1.8,1,2\nuniaxial,1.5,1,3\nuniaxial,2.2,1,4\nequibiaxial,1.3,1,5\nequibiaxial,1.6,1,6\n";
        let e = read_experiment("t.csv", text).unwrap();
        let spec = ModelSpec {
            extension: ext,
            second: None,
            nu: 0.49,
            incompressible: true,
            scales: scales_for(&e, 1e6, 0.49),
        };
        SharedResponse::new(Arc::new(CouponResponse::new(spec, &e).unwrap()))
    }

    #[test]
    fn the_graph_derivatives_match_finite_differences() {
        for (ext, z) in [
            (None, vec![13.8]),
            (Some(Extension::Gent), vec![13.8, 0.05]),
            (Some(Extension::Mullins), vec![13.8, 0.4, -1.0]),
            (Some(Extension::Viscoelastic), vec![13.8, 0.7, -1.2]),
        ] {
            let r = response(ext);
            let mut g = Graph::new();
            let zv = g.input_with("z", Array::vector(z.clone()));
            let y = model_response(&mut g, &r, zv).unwrap();
            let report = check_derivatives(&g, &[y], &[zv], &[(zv, &z)], &CheckOptions::default()).unwrap();
            assert!(report.passed, "{ext:?}: {report:?}");
        }
    }

    #[test]
    fn the_score_direction_comes_from_a_forward_derivative_and_second_derivatives_are_declined() {
        let r = response(Some(Extension::Gent));
        let mut g = Graph::new();
        let z = g.input_with("z", Array::vector(vec![13.8, 0.0]));
        let y = model_response(&mut g, &r, z).unwrap();
        let seed = g.constant(Array::vector(vec![0.0, 1.0]));
        let s = jvp(&mut g, &[y], &[z], &[seed]).unwrap()[0].unwrap();
        let mut p = Program::compile(&g, &[s]).unwrap();
        p.run().unwrap();
        let direction = p.get(s).unwrap().to_vec();
        let mut jp = JacobianProgram::new(&g, &[y], &[z], Mode::Forward).unwrap();
        let j = jp.evaluate().unwrap();
        for (i, d) in direction.iter().enumerate() {
            assert_eq!(*d, j.get(i, 1));
            assert!(*d > 0.0, "Gent stiffens every stretched row");
        }
        let err = jvp(&mut g, &[s], &[z], &[seed]).unwrap_err();
        assert!(err.to_string().contains("model_response_jacobian"), "{err}");
    }
}
