//! The operations the derivative transforms themselves need: constants, zeros, addition of
//! equal shapes, and scaling by a fixed number.

use crate::array::{Array, ArrayMut, ArrayRef};
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::op::{Dependence, EvalCtx, Op, Site, Tangent, arity, same_shapes};
use crate::shape::{Shape, ShapeError};
use std::sync::Arc;

/// A constant array (a leaf computed once when a program is compiled).
///
/// # Rules
/// - evaluate: `y = value`
/// - jvp, vjp: no inputs, nothing to propagate
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    value: Arc<Array>,
}

impl Constant {
    /// A constant holding `value`.
    pub fn new(value: Array) -> Self {
        Constant { value: Arc::new(value) }
    }
    /// The constant's value.
    pub fn value(&self) -> &Array {
        &self.value
    }
}

impl Op for Constant {
    fn name(&self) -> &'static str {
        "constant"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<0>(self, inputs)?;
        Ok(vec![self.value.shape.clone()])
    }
    fn evaluate(&self, _x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        y[0].data.copy_from_slice(&self.value.data);
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![None])
    }
    fn vjp(&self, _: &mut Graph, _: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![])
    }
    fn describe(&self) -> String {
        if self.value.data.len() == 1 { format!("{}", self.value.data[0]) } else { String::new() }
    }
}

/// An array of zeros of a fixed shape (materialises a symbolic zero).
///
/// # Rules
/// - evaluate: `y = 0`
/// - jvp, vjp: no inputs
#[derive(Debug, Clone, PartialEq)]
pub struct Zeros {
    shape: Shape,
}

impl Op for Zeros {
    fn name(&self) -> &'static str {
        "zeros"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<0>(self, inputs)?;
        Ok(vec![self.shape.clone()])
    }
    fn evaluate(&self, _x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        y[0].data.fill(0.0);
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![None])
    }
    fn vjp(&self, _: &mut Graph, _: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![])
    }
}

/// Elementwise sum of two arrays of the same shape.
///
/// # Rules
/// - evaluate: `y = a + b`
/// - jvp: `y_dot = a_dot + b_dot`
/// - vjp: `a_bar = y_bar`, `b_bar = y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Add;

impl Op for Add {
    fn name(&self) -> &'static str {
        "add"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<2>(self, inputs)?;
        Ok(vec![same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        for ((o, a), b) in y[0].data.iter_mut().zip(x[0].data).zip(x[1].data) {
            *o = a + b;
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![add_tangents(g, x_dot[0], x_dot[1])?])
    }
    fn vjp(&self, _: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(wanted.iter().map(|&w| if w { y_bar[0] } else { None }).collect())
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.fill(1.0);
        Some(Ok(()))
    }
}

/// Multiplication by a fixed number.
///
/// # Rules
/// - evaluate: `y = c · x`
/// - jvp: `y_dot = c · x_dot`
/// - vjp: `x_bar = c · y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Scale {
    /// The factor.
    pub factor: f64,
}

impl Op for Scale {
    fn name(&self) -> &'static str {
        "scale"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let c = self.factor;
        for (o, a) in y[0].data.iter_mut().zip(x[0].data) {
            *o = c * a;
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        x_dot[0].map(|t| scale(g, t, self.factor)).transpose().map(|t| vec![t])
    }
    fn vjp(&self, g: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if !wanted[0] {
            return Ok(vec![None]);
        }
        y_bar[0].map(|t| scale(g, t, self.factor)).transpose().map(|t| vec![t])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.fill(self.factor);
        Some(Ok(()))
    }
    fn describe(&self) -> String {
        format!("{}", self.factor)
    }
}

/// Adds `y = a + b` for arrays of the same shape.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes differ (use `anguilla_ops::add` to broadcast).
#[track_caller]
pub fn add(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    g.apply1(Add, &[a, b])
}

/// Adds `y = factor · x`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn scale(g: &mut Graph, x: VarId, factor: f64) -> Result<VarId, GraphError> {
    g.apply1(Scale { factor }, &[x])
}

/// Adds an array of zeros.
#[track_caller]
pub fn zeros(g: &mut Graph, shape: impl Into<Shape>) -> VarId {
    g.apply1(Zeros { shape: shape.into() }, &[]).expect("zeros has no inputs to reject")
}

/// Sum of two tangents where `None` is zero.
///
/// # Errors
/// As [`add`].
#[track_caller]
pub fn add_tangents(g: &mut Graph, a: Tangent, b: Tangent) -> Result<Tangent, GraphError> {
    Ok(match (a, b) {
        (None, t) | (t, None) => t,
        (Some(a), Some(b)) => Some(add(g, a, b)?),
    })
}

/// A tangent made concrete: zeros of `v`'s shape for a symbolic zero.
#[track_caller]
pub fn materialize(g: &mut Graph, t: Tangent, like: VarId) -> VarId {
    match t {
        Some(t) => t,
        None => {
            let shape = g.shape(like).clone();
            zeros(g, shape)
        }
    }
}
