//! Reductions over axes — sum, mean, product and Euclidean norm. The product's derivatives
//! come from the linear recurrence (`recurrence.rs`) without dividing by `x`.
//!
//! A reduction removes the axes it reduces. Its reverse rule reshapes the cotangent to the
//! keep-dims shape (reduced axes of length 1) and broadcasts it back with `broadcast_to`.
//! Sums run in row-major order of `x` with a fixed split into eight partial sums, so results are
//! bitwise reproducible.

use crate::broadcast::broadcast_to;
use crate::elementwise::{div, mul, sign};
use crate::layout::{MAX_RANK, around_axis, check_axis, check_rank, odometer2, ones, reshape, row_major, shape_of};
use crate::recurrence::{linear_recurrence, shift_along};
use crate::slice::{AxisSlice, pad};
use anguilla_graph::{
    Array, ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent,
    VarId, arity, scale,
};

/// Which axes of `x` are reduced, after checking `axes` (any order, no repeats).
fn reduced_mask(x: &Shape, axes: &[usize]) -> Result<[bool; MAX_RANK], ShapeError> {
    check_rank("x", x)?;
    let mut mask = [false; MAX_RANK];
    for &a in axes {
        check_axis(a, x)?;
        if std::mem::replace(&mut mask[a], true) {
            return Err(ShapeError::new(format!("axis {a} appears twice in {axes:?}")));
        }
    }
    Ok(mask)
}

/// Output shape (reduced axes removed) and keep-dims shape (reduced axes of length 1).
fn reduced_shapes(x: &Shape, mask: &[bool]) -> (Shape, Shape) {
    let out: Vec<usize> = (0..x.rank()).filter(|&a| !mask[a]).map(|a| x[a]).collect();
    let keep: Vec<usize> = (0..x.rank()).map(|a| if mask[a] { 1 } else { x[a] }).collect();
    (Shape::new(out), Shape::new(keep))
}

/// Number of elements reduced into each output element.
fn reduced_count(x: &[usize], mask: &[bool]) -> usize {
    (0..x.len()).filter(|&a| mask[a]).map(|a| x[a]).product()
}

/// Strides for walking `x`: into the output for kept axes (0 for reduced ones), and into the
/// row-major order of the reduced axes for reduced ones (0 for kept ones).
fn walk_strides(x: &[usize], mask: &[bool]) -> ([usize; MAX_RANK], [usize; MAX_RANK]) {
    let (mut out, mut red) = ([0; MAX_RANK], [0; MAX_RANK]);
    let (mut so, mut sr) = (1, 1);
    for a in (0..x.len()).rev() {
        if mask[a] {
            red[a] = sr;
            sr *= x[a];
        } else {
            out[a] = so;
            so *= x[a];
        }
    }
    (out, red)
}

/// Calls `visit(x_index, y_index, r)` for every element of `x` in row-major order, where `r` is
/// its position among the elements reduced into `y_index` (also row-major).
fn walk_reduction(x: &[usize], mask: &[bool], mut visit: impl FnMut(usize, usize, usize)) {
    let (out, red) = walk_strides(x, mask);
    let mut k = 0;
    odometer2(x, &out[..x.len()], &red[..x.len()], |i, r| {
        visit(k, i, r);
        k += 1;
    });
}

/// Output element `i` depends on the `n` input elements reduced into it, in ascending order.
fn reduction_pattern(x: &Shape, mask: &[bool]) -> Dependence {
    let n = reduced_count(x, mask);
    let rows: usize = (0..x.rank()).filter(|&a| !mask[a]).map(|a| x[a]).product();
    let mut cols = vec![0; x.size()];
    walk_reduction(x, mask, |k, i, r| cols[i * n + r] = k);
    Dependence::Pattern { row_starts: (0..=rows).map(|i| i * n).collect(), cols }
}

/// Sum of a contiguous run with eight partial sums (vectorizes; fixed order).
#[inline]
fn sum_run(s: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let chunks = s.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] += c[l];
        }
    }
    let mut t = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for v in rest {
        t += v;
    }
    t
}

/// Sum of squares of a contiguous run, like [`sum_run`].
#[inline]
fn sum_squares_run(s: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let chunks = s.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] += c[l] * c[l];
        }
    }
    let mut t = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for v in rest {
        t += v * v;
    }
    t
}

/// Product of a contiguous run with eight partial products.
#[inline]
fn prod_run(s: &[f64]) -> f64 {
    let mut acc = [1.0; 8];
    let chunks = s.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] *= c[l];
        }
    }
    let mut t = ((acc[0] * acc[4]) * (acc[1] * acc[5])) * ((acc[2] * acc[6]) * (acc[3] * acc[7]));
    for v in rest {
        t *= v;
    }
    t
}

/// Folds `x` into `y` over the reduced axes: `y` starts at `init`; a contiguous reduced run `s`
/// is folded as `y = run(y, s)`, a contiguous kept run elementwise as `y = elem(y, x)`.
///
/// Size-1 axes are dropped and neighbouring axes of the same kind merged, so the innermost loop
/// is always contiguous. Allocates nothing.
fn fold(
    x: &[f64],
    shape: &[usize],
    mask: &[bool],
    y: &mut [f64],
    init: f64,
    run: impl Fn(f64, &[f64]) -> f64,
    elem: impl Fn(f64, f64) -> f64,
) {
    y.fill(init);
    let (mut dims, mut red) = ([0usize; MAX_RANK], [false; MAX_RANK]);
    let mut m = 0;
    for a in 0..shape.len() {
        if shape[a] == 1 {
            continue;
        }
        if m > 0 && red[m - 1] == mask[a] {
            dims[m - 1] *= shape[a];
        } else {
            dims[m] = shape[a];
            red[m] = mask[a];
            m += 1;
        }
    }
    if m == 0 {
        y[0] = run(y[0], x);
        return;
    }
    let xs = row_major(&dims[..m]);
    let (ys, _) = walk_strides(&dims[..m], &red[..m]);
    let n = dims[m - 1];
    if red[m - 1] {
        odometer2(&dims[..m - 1], &xs[..m - 1], &ys[..m - 1], |xo, yo| {
            y[yo] = run(y[yo], &x[xo..xo + n]);
        });
    } else {
        odometer2(&dims[..m - 1], &xs[..m - 1], &ys[..m - 1], |xo, yo| {
            for (o, &v) in y[yo..yo + n].iter_mut().zip(&x[xo..xo + n]) {
                *o = elem(*o, v);
            }
        });
    }
}

/// `broadcast_to(reshape(t, keep), shape(x))`: a reduced-shape array spread back over `x`.
fn spread(g: &mut Graph, t: VarId, x: &Shape, axes: &[usize]) -> Result<VarId, GraphError> {
    let mask = reduced_mask(x, axes).map_err(|e| GraphError::Invalid(e.0))?;
    let (_, keep) = reduced_shapes(x, &mask);
    let k = reshape(g, t, keep)?;
    broadcast_to(g, k, x.clone())
}

macro_rules! axes_infer {
    () => {
        fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
            let [x] = arity::<1>(self, inputs)?;
            let mask = reduced_mask(x, &self.axes)?;
            Ok(vec![reduced_shapes(x, &mask).0])
        }
        fn describe(&self) -> String {
            format!("axes={:?}", self.axes)
        }
    };
}

/// Sum over axes (the axes are removed).
///
/// # Rules
/// - evaluate: `y[i] = Σ_r x[i, r]` over the reduced axes `r`
/// - jvp: `y_dot = sum(x_dot, axes)`
/// - vjp: `x_bar = broadcast_to(reshape(y_bar, keep-dims), shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct Sum {
    /// The reduced axes (any order, no repeats).
    pub axes: Vec<usize>,
}

impl Op for Sum {
    fn name(&self) -> &'static str {
        "sum"
    }
    axes_infer!();
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mask = mask_of(x[0].shape, &self.axes);
        fold(x[0].data, x[0].shape, &mask, y[0].data, 0.0, |a, s| a + sum_run(s), |a, v| a + v);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(spread(g, t, at.input_shape(0), &self.axes)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        reduction_pattern(&inputs[0], &mask_of(&inputs[0], &self.axes))
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        ones(values)
    }
}

/// Arithmetic mean over axes (the axes are removed).
///
/// # Rules
/// - evaluate: `y[i] = (1/n) Σ_r x[i, r]`, `n` the number of reduced elements
/// - jvp: `y_dot = mean(x_dot, axes)`
/// - vjp: `x_bar = broadcast_to(reshape(y_bar / n, keep-dims), shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct Mean {
    /// The reduced axes (any order, no repeats).
    pub axes: Vec<usize>,
}

impl Op for Mean {
    fn name(&self) -> &'static str {
        "mean"
    }
    axes_infer!();
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mask = mask_of(x[0].shape, &self.axes);
        fold(x[0].data, x[0].shape, &mask, y[0].data, 0.0, |a, s| a + sum_run(s), |a, v| a + v);
        let inv = 1.0 / reduced_count(x[0].shape, &mask) as f64;
        y[0].data.iter_mut().for_each(|v| *v *= inv);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let x = at.input_shape(0);
        let n = reduced_count(x, &mask_of(x, &self.axes));
        let t = scale(g, t, 1.0 / n as f64)?;
        Ok(vec![Some(spread(g, t, x, &self.axes)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        reduction_pattern(&inputs[0], &mask_of(&inputs[0], &self.axes))
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.fill(1.0 / reduced_count(x[0].shape, &mask_of(x[0].shape, &self.axes)) as f64);
        Some(Ok(()))
    }
}

/// Euclidean norm over axes (the axes are removed).
///
/// The norm has no derivative where it is 0: there the derivative is NaN (0/0), like `abs` at 0,
/// with no silent smoothing (a program run then reports the non-finite value in the derivative
/// of `norm`). Squares are summed without rescaling, so entries beyond ~1e154 overflow.
///
/// # Rules
/// - evaluate: `y[i] = √(Σ_r x[i, r]²)`
/// - jvp: `y_dot = sum(x · x_dot, axes) / y`
/// - vjp: `x_bar = x · broadcast_to(reshape(y_bar / y, keep-dims), shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct Norm {
    /// The reduced axes (any order, no repeats).
    pub axes: Vec<usize>,
}

impl Norm {
    /// Whether every output takes a single element, so the norm is `|x|` (reshaped). The rules
    /// then use `sign(x)`, whose own derivative is an exact zero, rather than `x / y`.
    fn is_abs(&self, x: &[usize]) -> bool {
        reduced_count(x, &mask_of(x, &self.axes)) == 1
    }
}

/// `y` where `y > 0` and NaN where `y = 0`, as graph nodes (`y · sign(y)`, exact for `y > 0`):
/// dividing by it gives the NaN the norm's derivative has at 0 instead of a division error.
fn positive_or_nan(g: &mut Graph, y: VarId) -> Result<VarId, GraphError> {
    let s = sign(g, y)?;
    mul(g, y, s)
}

impl Op for Norm {
    fn name(&self) -> &'static str {
        "norm"
    }
    axes_infer!();
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mask = mask_of(x[0].shape, &self.axes);
        fold(x[0].data, x[0].shape, &mask, y[0].data, 0.0, |a, s| a + sum_squares_run(s), |a, v| a + v * v);
        y[0].data.iter_mut().for_each(|v| *v = v.sqrt());
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = x_dot[0] else { return Ok(vec![None]) };
        if self.is_abs(at.input_shape(0)) {
            let s = sign(g, at.input(0))?;
            let st = mul(g, s, t)?;
            return Ok(vec![Some(reshape(g, st, at.output_shape(0).clone())?)]);
        }
        let xt = mul(g, at.input(0), t)?;
        let s = g.apply1(Sum { axes: self.axes.clone() }, &[xt])?;
        let d = positive_or_nan(g, at.output(0))?;
        Ok(vec![Some(div(g, s, d)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        if self.is_abs(at.input_shape(0)) {
            let s = sign(g, at.input(0))?;
            let t = reshape(g, t, at.input_shape(0).clone())?;
            return Ok(vec![Some(mul(g, s, t)?)]);
        }
        let d = positive_or_nan(g, at.output(0))?;
        let r = div(g, t, d)?;
        let r = spread(g, r, at.input_shape(0), &self.axes)?;
        Ok(vec![Some(mul(g, at.input(0), r)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        reduction_pattern(&inputs[0], &mask_of(&inputs[0], &self.axes))
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        let mask = mask_of(x[0].shape, &self.axes);
        let n = reduced_count(x[0].shape, &mask);
        let (xd, yd) = (x[0].data, y[0].data);
        walk_reduction(x[0].shape, &mask, |k, i, r| values[i * n + r] = xd[k] / yd[i]);
        Some(Ok(()))
    }
}

/// The mask of `axes` for a shape `infer` accepted.
fn mask_of(x: &[usize], axes: &[usize]) -> [bool; MAX_RANK] {
    let mut mask = [false; MAX_RANK];
    debug_assert!(x.len() <= MAX_RANK && axes.iter().all(|&a| a < x.len()));
    axes.iter().for_each(|&a| mask[a] = true);
    mask
}

/// Product along one axis (the axis is removed); `prod` over several axes chains these.
///
/// The derivative is the product of the other elements, built from prefix and suffix products
/// (two [`LinearRecurrence`] scans), never by dividing `y` by `x`, so it is exact when elements are 0.
///
/// # Rules
/// - evaluate: `y[i, j] = Π_k x[i, k, j]` (`k` along `axis`)
/// - jvp: `y_dot = sum(p · x_dot, axis)` with `p[k] = Π_{m≠k} x[m]`
/// - vjp: `x_bar = p · broadcast_to(reshape(y_bar, keep-dims), shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct Prod {
    /// The reduced axis.
    pub axis: usize,
}

impl Op for Prod {
    fn name(&self) -> &'static str {
        "prod"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        let mask = reduced_mask(x, &[self.axis])?;
        Ok(vec![reduced_shapes(x, &mask).0])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mask = mask_of(x[0].shape, &[self.axis]);
        fold(x[0].data, x[0].shape, &mask, y[0].data, 1.0, |a, s| a * prod_run(s), |a, v| a * v);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = x_dot[0] else { return Ok(vec![None]) };
        let p = prod_of_others(g, at.input(0), self.axis)?;
        let pt = mul(g, p, t)?;
        Ok(vec![Some(g.apply1(Sum { axes: vec![self.axis] }, &[pt])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let p = prod_of_others(g, at.input(0), self.axis)?;
        let s = spread(g, t, at.input_shape(0), &[self.axis])?;
        Ok(vec![Some(mul(g, p, s)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        reduction_pattern(&inputs[0], &mask_of(&inputs[0], &[self.axis]))
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        // Row (o, j) holds Π_{m≠k} x[o, m, j] for k = 0..n: prefix products forward, then
        // suffix products multiplied in backward.
        let (outer, n, inner) = around_axis(x[0].shape, self.axis);
        let xd = x[0].data;
        for o in 0..outer {
            for j in 0..inner {
                let row = &mut values[(o * inner + j) * n..(o * inner + j + 1) * n];
                let at = |k: usize| xd[(o * n + k) * inner + j];
                let mut acc = 1.0;
                for (k, v) in row.iter_mut().enumerate() {
                    *v = acc;
                    acc *= at(k);
                }
                acc = 1.0;
                for (k, v) in row.iter_mut().enumerate().rev() {
                    *v *= acc;
                    acc *= at(k);
                }
            }
        }
        Some(Ok(()))
    }
    fn describe(&self) -> String {
        format!("axis={}", self.axis)
    }
}

/// `p[k] = Π_{m≠k} x[m]` along `axis`, as prefix products times suffix products.
fn prod_of_others(g: &mut Graph, x: VarId, axis: usize) -> Result<VarId, GraphError> {
    let shape = g.shape(x).clone();
    let n = shape[axis];
    if n == 1 {
        return Ok(g.constant(Array::filled(shape, 1.0)));
    }
    // Ones at position k along the axis and zeros elsewhere (a small constant, padded).
    let mut keep = shape.dims().to_vec();
    keep[axis] = 1;
    let one = g.constant(Array::filled(keep, 1.0));
    let unit_at = |g: &mut Graph, k: usize| pad(g, one, shape.clone(), &[AxisSlice::range(axis, k, k + 1)]);
    // prefix[k] = x[k−1]·prefix[k−1], prefix[0] = 1; suffix[k] = x[k+1]·suffix[k+1], suffix[n−1] = 1.
    let first = unit_at(g, 0)?;
    let last = unit_at(g, n - 1)?;
    let a = shift_along(g, x, axis, true)?;
    let prefix = linear_recurrence(g, a, first, axis, false)?;
    let a = shift_along(g, x, axis, false)?;
    let suffix = linear_recurrence(g, a, last, axis, true)?;
    mul(g, prefix, suffix)
}

/// Adds the sum of `x` over `axes` (removed from the shape); returns `x` itself for no axes.
///
/// # Errors
/// [`GraphError::Shape`] for an axis out of range or repeated.
#[track_caller]
pub fn sum(g: &mut Graph, x: VarId, axes: &[usize]) -> Result<VarId, GraphError> {
    if axes.is_empty() && g.contains(x) {
        return Ok(x);
    }
    g.apply1(Sum { axes: axes.to_vec() }, &[x])
}

/// Adds the sum of all elements of `x` (shape `[]`).
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn sum_all(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    let axes: Vec<usize> = (0..g.shape(x).rank()).collect();
    sum(g, x, &axes)
}

/// Adds the mean of `x` over `axes` (removed from the shape); returns `x` itself for no axes.
///
/// # Errors
/// [`GraphError::Shape`] for an axis out of range or repeated.
#[track_caller]
pub fn mean(g: &mut Graph, x: VarId, axes: &[usize]) -> Result<VarId, GraphError> {
    if axes.is_empty() && g.contains(x) {
        return Ok(x);
    }
    g.apply1(Mean { axes: axes.to_vec() }, &[x])
}

/// Adds the mean of all elements of `x` (shape `[]`).
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn mean_all(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    let axes: Vec<usize> = (0..g.shape(x).rank()).collect();
    mean(g, x, &axes)
}

/// Adds the product of `x` over `axes` (removed from the shape), as one [`Prod`] per axis;
/// returns `x` itself for no axes. Derivatives are exact when elements are 0.
///
/// # Errors
/// [`GraphError::Shape`] for an axis out of range or repeated.
///
/// # Examples
/// ```
/// use anguilla_graph::{Array, Graph, Program, derivative};
/// use anguilla_ops::prod;
/// let mut g = Graph::new();
/// let x = g.input_with("x", Array::vector(vec![2.0, 0.0, 3.0]));
/// let y = prod(&mut g, x, &[0])?;
/// let dy = derivative(&mut g, y, &[x])?[0];
/// let mut p = Program::compile(&g, &[y, dy])?;
/// p.run()?;
/// assert_eq!(p.get(y)?, &[0.0]);
/// assert_eq!(p.get(dy)?, &[0.0, 6.0, 0.0]); // no 0/0
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[track_caller]
pub fn prod(g: &mut Graph, x: VarId, axes: &[usize]) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    if let Err(e) = reduced_mask(g.shape(x), axes) {
        return Err(g.shape_error("prod", e.0));
    }
    let mut sorted = axes.to_vec();
    sorted.sort_unstable();
    // Highest axis first, so the remaining axis numbers stay valid.
    let mut y = x;
    for &axis in sorted.iter().rev() {
        y = g.apply1(Prod { axis }, &[y])?;
    }
    Ok(y)
}

/// Adds the Euclidean norm of `x` over `axes` (removed from the shape). Its derivative is NaN
/// where the norm is 0 (see [`Norm`]).
///
/// # Errors
/// [`GraphError::Shape`] for an axis out of range or repeated.
#[track_caller]
pub fn norm(g: &mut Graph, x: VarId, axes: &[usize]) -> Result<VarId, GraphError> {
    g.apply1(Norm { axes: axes.to_vec() }, &[x])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::tests::{arr, check_structure, run1};
    use anguilla_graph::testing::{Tol, check_op};
    use anguilla_graph::{Program, derivative};
    use proptest::prelude::*;

    fn err(r: Result<VarId, GraphError>) -> String {
        r.unwrap_err().to_string()
    }

    /// Values bounded away from 0 (for the norm, whose derivative needs y > 0).
    fn away_from_zero(shape: &[usize], seed: u64) -> Array {
        let a = arr(shape, seed);
        Array::new(a.shape, a.data.into_iter().map(|v| v + v.signum() * 0.5).collect())
    }

    #[test]
    fn reductions_pass_check_op() {
        let cases: &[(&[usize], &[usize])] = &[
            (&[], &[]),
            (&[4], &[0]),
            (&[4], &[]),
            (&[2, 3], &[1]),
            (&[2, 3], &[0]),
            (&[2, 3], &[0, 1]),
            (&[2, 3, 4], &[0, 2]),
            (&[2, 1, 3], &[1]),
            (&[3, 2, 2], &[2, 1]),
        ];
        for (k, &(shape, axes)) in cases.iter().enumerate() {
            let s = 10 * k as u64;
            let axes = axes.to_vec();
            check_op(Sum { axes: axes.clone() }, &[arr(shape, s + 1)], Tol::default()).unwrap();
            check_op(Mean { axes: axes.clone() }, &[arr(shape, s + 2)], Tol::default()).unwrap();
            check_op(Norm { axes: axes.clone() }, &[away_from_zero(shape, s + 3)], Tol::default()).unwrap();
        }
        for (shape, axis) in [(&[4][..], 0), (&[2, 3], 1), (&[3, 2], 0), (&[2, 3, 2], 1), (&[2, 1], 1)] {
            check_op(Prod { axis }, &[arr(shape, 40 + axis as u64)], Tol::default()).unwrap();
        }
    }

    #[test]
    fn prod_derivatives_are_exact_with_zeros() {
        // One zero: only its own partial is nonzero; two zeros: all partials vanish.
        let x = Array::new([2, 4], vec![2.0, 0.0, 3.0, -1.0, 0.0, 5.0, 0.0, 2.0]);
        check_op(Prod { axis: 1 }, std::slice::from_ref(&x), Tol::default()).unwrap();
        check_op(Prod { axis: 0 }, std::slice::from_ref(&x), Tol::default()).unwrap();
        let mut g = Graph::new();
        let xv = g.input_with("x", x.clone());
        let y = prod(&mut g, xv, &[1]).unwrap();
        let s = sum_all(&mut g, y).unwrap();
        let d = derivative(&mut g, s, &[xv]).unwrap()[0];
        assert_eq!(run1(&g, y).data, vec![0.0, 0.0]);
        assert_eq!(run1(&g, d).data, vec![0.0, -6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        check_structure(Prod { axis: 1 }, &[x]);
    }

    #[test]
    fn reduction_values() {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::new([2, 3], vec![1., 2., 3., 4., 5., 6.]));
        let cases = [
            (sum(&mut g, x, &[1]).unwrap(), vec![6., 15.]),
            (sum(&mut g, x, &[0]).unwrap(), vec![5., 7., 9.]),
            (sum_all(&mut g, x).unwrap(), vec![21.]),
            (mean(&mut g, x, &[0]).unwrap(), vec![2.5, 3.5, 4.5]),
            (mean_all(&mut g, x).unwrap(), vec![3.5]),
            (prod(&mut g, x, &[1]).unwrap(), vec![6., 120.]),
            (prod(&mut g, x, &[0, 1]).unwrap(), vec![720.]),
            (norm(&mut g, x, &[0]).unwrap(), vec![17f64.sqrt(), 29f64.sqrt(), 45f64.sqrt()]),
        ];
        for (y, want) in cases {
            assert_eq!(run1(&g, y).data, want);
        }
        let total = sum_all(&mut g, x).unwrap();
        assert_eq!(g.shape(total), &Shape::scalar());
        let s = g.input_with("s", Array::scalar(-2.0));
        assert_eq!(sum_all(&mut g, s).unwrap(), s);
        let n = norm(&mut g, s, &[]).unwrap();
        assert_eq!(run1(&g, n).data, vec![2.0]);
    }

    #[test]
    fn long_reductions_match_a_plain_loop() {
        // Many elements along the reduced axes exercise the eight-way partial sums.
        let x = arr(&[3, 50, 7], 5);
        let mut g = Graph::new();
        let xv = g.input_with("x", x.clone());
        let y = sum(&mut g, xv, &[1, 2]).unwrap();
        let got = run1(&g, y);
        for i in 0..3 {
            let want: f64 = x.data[i * 350..(i + 1) * 350].iter().sum();
            assert!((got.data[i] - want).abs() < 1e-12, "{} vs {want}", got.data[i]);
        }
        let y = sum(&mut g, xv, &[0, 1]).unwrap();
        let got = run1(&g, y);
        for j in 0..7 {
            let want: f64 = (0..150).map(|r| x.data[r * 7 + j]).sum();
            assert!((got.data[j] - want).abs() < 1e-12);
        }
    }

    #[test]
    fn reduction_structure_matches_the_jacobian() {
        check_structure(Sum { axes: vec![0, 2] }, &[arr(&[2, 3, 2], 1)]);
        check_structure(Mean { axes: vec![1] }, &[arr(&[2, 3, 2], 2)]);
        check_structure(Norm { axes: vec![2, 0] }, &[away_from_zero(&[2, 3, 2], 3)]);
        check_structure(Prod { axis: 1 }, &[arr(&[2, 3, 2], 4)]);
        check_structure(Sum { axes: vec![] }, &[arr(&[3], 5)]);
    }

    #[test]
    fn norm_derivative_at_zero_is_nan() {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::vector(vec![0.0, 0.0]));
        let y = norm(&mut g, x, &[0]).unwrap();
        let d = derivative(&mut g, y, &[x]).unwrap()[0];
        let mut p = Program::compile(&g, &[d]).unwrap();
        p.settings_mut().check_finite = anguilla_graph::FiniteCheck::Off;
        p.run().unwrap();
        assert!(p.get(d).unwrap().iter().all(|v| v.is_nan()));
        let mut p = Program::compile(&g, &[d]).unwrap();
        let e = p.run().unwrap_err().to_string();
        assert!(e.contains("in the derivative of norm"), "{e}");
    }

    #[test]
    fn reduction_errors_are_clear() {
        let mut g = Graph::new();
        let x = g.input("x", [2, 3]);
        let e = err(sum(&mut g, x, &[2]));
        assert!(e.contains("sum (op0") && e.contains("axis 2 is out of range for an array of shape (2, 3)"), "{e}");
        let e = err(mean(&mut g, x, &[1, 1]));
        assert!(e.contains("mean") && e.contains("axis 1 appears twice in [1, 1]"), "{e}");
        let e = err(prod(&mut g, x, &[0, 5]));
        assert!(e.contains("prod") && e.contains("axis 5 is out of range"), "{e}");
        let e = err(norm(&mut g, x, &[3]));
        assert!(e.contains("norm") && e.contains("axis 3"), "{e}");
    }

    fn shape_and_axes() -> impl Strategy<Value = (Vec<usize>, Vec<usize>)> {
        proptest::collection::vec(1usize..4, 0..=4).prop_flat_map(|s| {
            let n = s.len();
            (Just(s), proptest::sample::subsequence((0..n).collect::<Vec<_>>(), 0..=n).prop_shuffle())
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 12, rng_seed: proptest::test_runner::RngSeed::Fixed(12), ..ProptestConfig::default() })]

        #[test]
        fn random_reductions_pass_check_op((shape, axes) in shape_and_axes(), seed in 0u64..1000) {
            check_op(Sum { axes: axes.clone() }, &[arr(&shape, seed)], Tol::default()).map_err(TestCaseError::fail)?;
            check_op(Norm { axes: axes.clone() }, &[away_from_zero(&shape, seed)], Tol::default())
                .map_err(TestCaseError::fail)?;
            if let Some(&axis) = axes.first() {
                check_op(Prod { axis }, &[arr(&shape, seed)], Tol::default()).map_err(TestCaseError::fail)?;
            }
        }

        #[test]
        fn random_sums_match_a_definition((shape, axes) in shape_and_axes(), seed in 0u64..1000) {
            let x = arr(&shape, seed);
            let mut g = Graph::new();
            let xv = g.input_with("x", x.clone());
            let y = sum(&mut g, xv, &axes).unwrap();
            let y = run1(&g, y);
            // Independent definition: decode every flat index and drop the reduced coordinates.
            let mut want = vec![0.0; y.len()];
            for (k, v) in x.data.iter().enumerate() {
                let mut rest = k;
                let mut coords = vec![0; shape.len()];
                for a in (0..shape.len()).rev() {
                    coords[a] = rest % shape[a];
                    rest /= shape[a];
                }
                let mut i = 0;
                for a in 0..shape.len() {
                    if !axes.contains(&a) {
                        i = i * shape[a] + coords[a];
                    }
                }
                want[i] += v;
            }
            for (a, b) in y.data.iter().zip(&want) {
                prop_assert!((a - b).abs() < 1e-12);
            }
        }
    }
}
