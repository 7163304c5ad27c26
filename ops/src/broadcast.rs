//! Broadcasting as its own operation (`broadcast_to`) and its transpose (`sum_to`), so no other
//! rule ever has to reduce a cotangent back to a smaller shape.

use crate::kernel::strided_walk;
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity, broadcast_shapes,
};

/// Strides for reading an array of shape `small` at every position of `big` (numpy alignment:
/// trailing axes match, broadcast axes get stride 0); the first `big.len()` entries are used.
/// On the stack, so `evaluate` does not allocate.
fn broadcast_strides(small: &[usize], big: &[usize]) -> [usize; 16] {
    assert!(big.len() <= 16, "arrays of rank above 16 are not supported");
    let mut st = [0; 16];
    let offset = big.len() - small.len();
    let mut acc = 1;
    for i in (0..small.len()).rev() {
        st[i + offset] = if small[i] == 1 { 0 } else { acc };
        acc *= small[i];
    }
    st
}

fn check_broadcastable(from: &Shape, to: &Shape) -> Result<(), ShapeError> {
    if from.rank() > to.rank() || broadcast_shapes(from, to).as_ref() != Some(to) {
        return Err(ShapeError::new(format!("cannot broadcast {from} to {to}")));
    }
    Ok(())
}

fn gather_pattern(big: &[usize], small: &[usize], big_to_small: bool) -> Dependence {
    let st = broadcast_strides(small, big);
    let n_small: usize = small.iter().product();
    let n_big: usize = big.iter().product();
    if big_to_small {
        // sum_to: row i of the small output collects every big element mapped to it.
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); n_small];
        strided_walk(big, &st[..big.len()], |o, i| rows[i].push(o));
        let mut row_starts = Vec::with_capacity(n_small + 1);
        let mut cols = Vec::with_capacity(n_big);
        row_starts.push(0);
        for r in rows {
            cols.extend(r);
            row_starts.push(cols.len());
        }
        Dependence::Pattern { row_starts, cols }
    } else {
        let mut cols = vec![0; n_big];
        strided_walk(big, &st[..big.len()], |o, i| cols[o] = i);
        Dependence::Pattern { row_starts: (0..=n_big).collect(), cols }
    }
}

/// Broadcasts an array to a larger shape (numpy rules: trailing axes align, size-1 axes repeat).
///
/// # Rules
/// - evaluate: `y[..., i, ...] = x[..., i mod n, ...]`
/// - jvp: `y_dot = broadcast_to(x_dot)`
/// - vjp: `x_bar = sum_to(y_bar, shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct BroadcastTo {
    /// The target shape.
    pub shape: Shape,
}

impl Op for BroadcastTo {
    fn name(&self) -> &'static str {
        "broadcast_to"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        check_broadcastable(x, &self.shape)?;
        Ok(vec![self.shape.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (x, y) = (x[0], &mut y[0]);
        if x.data.len() == 1 {
            y.data.fill(x.data[0]);
        } else if self.shape.ends_with(x.shape) {
            for chunk in y.data.chunks_exact_mut(x.data.len()) {
                chunk.copy_from_slice(x.data);
            }
        } else {
            let st = broadcast_strides(x.shape, &self.shape);
            let (src, dst) = (x.data, &mut *y.data);
            strided_walk(&self.shape, &st[..self.shape.len()], |o, i| dst[o] = src[i]);
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| broadcast_to(g, t, self.shape.clone())).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if !wanted[0] {
            return Ok(vec![None]);
        }
        let shape = at.input_shape(0).clone();
        Ok(vec![y_bar[0].map(|t| sum_to(g, t, shape)).transpose()?])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        gather_pattern(&self.shape, &inputs[0], false)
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
    fn describe(&self) -> String {
        self.shape.to_string()
    }
}

/// Sums an array down to a shape it broadcasts from (the transpose of [`BroadcastTo`]).
///
/// # Rules
/// - evaluate: `y[j] = Σ_{i ↦ j} x[i]`, in row-major order of `x`
/// - jvp: `y_dot = sum_to(x_dot)`
/// - vjp: `x_bar = broadcast_to(y_bar, shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct SumTo {
    /// The target (smaller) shape.
    pub shape: Shape,
}

impl Op for SumTo {
    fn name(&self) -> &'static str {
        "sum_to"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        check_broadcastable(&self.shape, x)
            .map_err(|_| ShapeError::new(format!("cannot sum {x} to {}", self.shape)))?;
        Ok(vec![self.shape.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (x, y) = (x[0], &mut y[0]);
        if y.data.len() == 1 {
            y.data[0] = x.data.iter().sum();
        } else if x.shape.ends_with(&self.shape) {
            y.data.copy_from_slice(&x.data[..y.data.len()]);
            for chunk in x.data.chunks_exact(y.data.len()).skip(1) {
                for (o, v) in y.data.iter_mut().zip(chunk) {
                    *o += v;
                }
            }
        } else {
            y.data.fill(0.0);
            let st = broadcast_strides(&self.shape, x.shape);
            let (src, dst) = (x.data, &mut *y.data);
            strided_walk(x.shape, &st[..x.shape.len()], |o, i| dst[i] += src[o]);
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| sum_to(g, t, self.shape.clone())).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if !wanted[0] {
            return Ok(vec![None]);
        }
        let shape = at.input_shape(0).clone();
        Ok(vec![y_bar[0].map(|t| broadcast_to(g, t, shape)).transpose()?])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        gather_pattern(&inputs[0], &self.shape, true)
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
    fn describe(&self) -> String {
        self.shape.to_string()
    }
}

/// Adds `y = broadcast_to(x, shape)`; returns `x` itself when the shapes already agree.
///
/// # Errors
/// [`GraphError::Shape`] when `x` does not broadcast to `shape`.
#[track_caller]
pub fn broadcast_to(g: &mut Graph, x: VarId, shape: impl Into<Shape>) -> Result<VarId, GraphError> {
    let shape = shape.into();
    if *g.shape(x) == shape {
        return Ok(x);
    }
    g.apply1(BroadcastTo { shape }, &[x])
}

/// Adds `y = sum_to(x, shape)`; returns `x` itself when the shapes already agree.
///
/// # Errors
/// [`GraphError::Shape`] when `shape` does not broadcast to `x`'s shape.
#[track_caller]
pub fn sum_to(g: &mut Graph, x: VarId, shape: impl Into<Shape>) -> Result<VarId, GraphError> {
    let shape = shape.into();
    if *g.shape(x) == shape {
        return Ok(x);
    }
    g.apply1(SumTo { shape }, &[x])
}

/// Broadcasts `a` and `b` to their common shape (numpy rules).
///
/// # Errors
/// [`GraphError::Shape`] naming `op` when the shapes are incompatible.
#[track_caller]
pub fn broadcast_pair(g: &mut Graph, op: &'static str, a: VarId, b: VarId) -> Result<(VarId, VarId), GraphError> {
    let (sa, sb) = (g.shape(a).clone(), g.shape(b).clone());
    if sa == sb {
        return Ok((a, b));
    }
    let Some(common) = broadcast_shapes(&sa, &sb) else {
        return Err(g.shape_error(op, format!("shapes {sa} and {sb} do not broadcast")));
    };
    Ok((broadcast_to(g, a, common.clone())?, broadcast_to(g, b, common)?))
}
