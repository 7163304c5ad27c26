//! Strided slices and their transposes: `slice`, `pad` into zeros and `slice_update` replacing
//! a slice. Gathering and scattering by index arrays are in `gather.rs`.
//!
//! Slice bounds are operation parameters, checked when the operation is built (an
//! out-of-range bound is a shape error naming it); they are never graph inputs. Every operation
//! here is linear, so their rules are each other: `slice` ↔ `pad`, `slice_update` ↔
//! (`slice_update` with zeros, `slice`).

use crate::layout::{MAX_RANK, check_axis, check_rank, copy_strided, odometer2, one_per_row, ones, row_major};
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity, materialize, zeros,
};
use std::fmt::Write as _;

/// The elements `start, start + step, …` below `stop` along one axis (numpy
/// `start:stop:step`, with `start < stop` and `step ≥ 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AxisSlice {
    /// The axis.
    pub axis: usize,
    /// First element taken.
    pub start: usize,
    /// One past the last element that may be taken.
    pub stop: usize,
    /// Distance between taken elements (≥ 1).
    pub step: usize,
}

impl AxisSlice {
    /// `start..stop` along `axis` with step `step`.
    pub fn new(axis: usize, start: usize, stop: usize, step: usize) -> Self {
        AxisSlice { axis, start, stop, step }
    }
    /// `start..stop` along `axis`, every element.
    pub fn range(axis: usize, start: usize, stop: usize) -> Self {
        AxisSlice { axis, start, stop, step: 1 }
    }
    /// Number of elements taken (valid once checked: `start < stop`, `step ≥ 1`).
    pub fn len(&self) -> usize {
        (self.stop - self.start).div_ceil(self.step)
    }
    /// Whether the slice takes no elements (a checked slice never does).
    pub fn is_empty(&self) -> bool {
        self.stop <= self.start
    }
}

/// Checks `spans` against `x` and returns the shape of the slice.
fn sliced_shape(x: &Shape, spans: &[AxisSlice]) -> Result<Shape, ShapeError> {
    check_rank("x", x)?;
    let mut dims = x.dims().to_vec();
    let mut seen = [false; MAX_RANK];
    for s in spans {
        check_axis(s.axis, x)?;
        if std::mem::replace(&mut seen[s.axis], true) {
            return Err(ShapeError::new(format!("axis {} is sliced twice", s.axis)));
        }
        let n = x[s.axis];
        if s.step == 0 {
            return Err(ShapeError::new(format!("slice step along axis {} is 0; it must be at least 1", s.axis)));
        }
        if s.start >= s.stop || s.stop > n {
            return Err(ShapeError::new(format!(
                "slice {}..{} along axis {} is {} for length {n} (shape {x}); need start < stop ≤ {n}",
                s.start,
                s.stop,
                s.axis,
                if s.start >= s.stop { "empty" } else { "out of range" },
            )));
        }
        dims[s.axis] = s.len();
    }
    Ok(Shape::new(dims))
}

/// Offset of the first sliced element and the strides between sliced elements, in the array of
/// shape `full` (row-major).
fn slice_layout(full: &[usize], spans: &[AxisSlice]) -> (usize, [usize; MAX_RANK]) {
    let mut st = row_major(full);
    let mut offset = 0;
    for s in spans {
        offset += s.start * st[s.axis];
        st[s.axis] *= s.step;
    }
    (offset, st)
}

/// For each element of the full array, the element of the slice stored there (if any).
fn slice_positions(full: &[usize], part: &[usize], spans: &[AxisSlice]) -> Vec<Option<usize>> {
    let (offset, st) = slice_layout(full, spans);
    let mut at = vec![None; full.iter().product()];
    let mut k = 0;
    odometer2(part, &st[..part.len()], &vec![0; part.len()], |d, _| {
        at[offset + d] = Some(k);
        k += 1;
    });
    at
}

/// A pattern with at most one column per row.
fn at_most_one_per_row(cols_of: impl Iterator<Item = Option<usize>>) -> Dependence {
    let mut row_starts = vec![0];
    let mut cols = Vec::new();
    for c in cols_of {
        cols.extend(c);
        row_starts.push(cols.len());
    }
    Dependence::Pattern { row_starts, cols }
}

fn describe_spans(spans: &[AxisSlice]) -> String {
    let mut s = String::new();
    for (k, a) in spans.iter().enumerate() {
        let sep = if k > 0 { ", " } else { "" };
        let _ = write!(s, "{sep}axis {}: {}..{}", a.axis, a.start, a.stop);
        if a.step != 1 {
            let _ = write!(s, " step {}", a.step);
        }
    }
    s
}

/// A strided slice along one or more axes (the other axes are kept whole).
///
/// # Rules
/// - evaluate: `y[…, i, …] = x[…, start + i·step, …]` on each sliced axis
/// - jvp: `y_dot = slice(x_dot)`
/// - vjp: `x_bar = pad(y_bar, shape(x))` (zeros outside the slice)
#[derive(Debug, Clone, PartialEq)]
pub struct Slice {
    /// The sliced axes (each at most once).
    pub spans: Vec<AxisSlice>,
}

impl Op for Slice {
    fn name(&self) -> &'static str {
        "slice"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![sliced_shape(x, &self.spans)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (x, y) = (x[0], &mut y[0]);
        let rank = x.shape.len();
        let (offset, src) = slice_layout(x.shape, &self.spans);
        let dst = row_major(y.shape);
        copy_strided(y.shape, x.data, offset, &src[..rank], y.data, 0, &dst[..rank]);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(pad(g, t, at.input_shape(0).clone(), &self.spans)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        let x = &inputs[0];
        let part = sliced_shape(x, &self.spans).expect("infer accepted the slice");
        let (offset, st) = slice_layout(x, &self.spans);
        let mut cols = Vec::with_capacity(part.size());
        odometer2(&part, &st[..part.rank()], &vec![0; part.rank()], |s, _| cols.push(offset + s));
        one_per_row(cols)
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
    fn describe(&self) -> String {
        describe_spans(&self.spans)
    }
}

/// Zeros of a given shape with `v` written at a slice (the transpose of [`Slice`]).
///
/// # Rules
/// - evaluate: `y = 0`, then `y[slice] = v`
/// - jvp: `y_dot = pad(v_dot)`
/// - vjp: `v_bar = slice(y_bar)`
#[derive(Debug, Clone, PartialEq)]
pub struct Pad {
    /// Shape of the output.
    pub shape: Shape,
    /// Where `v` goes; `v` has the shape of this slice of the output.
    pub spans: Vec<AxisSlice>,
}

impl Op for Pad {
    fn name(&self) -> &'static str {
        "pad"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [v] = arity::<1>(self, inputs)?;
        let part = sliced_shape(&self.shape, &self.spans)?;
        if *v != part {
            return Err(ShapeError::new(format!(
                "v has shape {v} but the slice [{}] of {} has shape {part}",
                describe_spans(&self.spans),
                self.shape
            )));
        }
        Ok(vec![self.shape.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (v, y) = (x[0], &mut y[0]);
        y.data.fill(0.0);
        write_slice(v, y.data, y.shape, &self.spans);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(g.apply1(Slice { spans: self.spans.clone() }, &[t])?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        at_most_one_per_row(slice_positions(&self.shape, &inputs[0], &self.spans).into_iter())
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
    fn describe(&self) -> String {
        format!("{} [{}]", self.shape, describe_spans(&self.spans))
    }
}

/// Copies `v` (contiguous) into the slice `spans` of `y` (shape `full`).
fn write_slice(v: ArrayRef<'_>, y: &mut [f64], full: &[usize], spans: &[AxisSlice]) {
    let rank = full.len();
    let (offset, dst) = slice_layout(full, spans);
    let src = row_major(v.shape);
    copy_strided(v.shape, v.data, 0, &src[..rank], y, offset, &dst[..rank]);
}

/// `x` with a slice replaced by `v` (CSDL's `x.set(slice, v)`).
///
/// # Rules
/// - evaluate: `y = x`, then `y[slice] = v`
/// - jvp: `y_dot = slice_update(x_dot, v_dot)` (a missing tangent counts as zeros)
/// - vjp: `x_bar = slice_update(y_bar, 0)`, `v_bar = slice(y_bar)`
#[derive(Debug, Clone, PartialEq)]
pub struct SliceUpdate {
    /// The replaced slice; `v` has its shape.
    pub spans: Vec<AxisSlice>,
}

impl Op for SliceUpdate {
    fn name(&self) -> &'static str {
        "slice_update"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x, v] = arity::<2>(self, inputs)?;
        let part = sliced_shape(x, &self.spans)?;
        if *v != part {
            return Err(ShapeError::new(format!(
                "v has shape {v} but the slice [{}] of x {x} has shape {part}",
                describe_spans(&self.spans)
            )));
        }
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let y = &mut y[0];
        y.data.copy_from_slice(x[0].data);
        write_slice(x[1], y.data, y.shape, &self.spans);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![match (x_dot[0], x_dot[1]) {
            (None, None) => None,
            (None, Some(v)) => Some(pad(g, v, at.input_shape(0).clone(), &self.spans)?),
            (Some(x), v) => {
                let v = materialize(g, v, at.input(1));
                Some(g.apply1(self.clone(), &[x, v])?)
            }
        }])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = y_bar[0] else { return Ok(vec![None, None]) };
        let x_bar = if wanted[0] {
            let z = zeros(g, at.input_shape(1).clone());
            Some(g.apply1(self.clone(), &[t, z])?)
        } else {
            None
        };
        let v_bar = if wanted[1] { Some(g.apply1(Slice { spans: self.spans.clone() }, &[t])?) } else { None };
        Ok(vec![x_bar, v_bar])
    }
    fn dependence(&self, _: usize, input: usize, inputs: &[Shape]) -> Dependence {
        let at = slice_positions(&inputs[0], &inputs[1], &self.spans);
        if input == 0 {
            at_most_one_per_row(at.into_iter().enumerate().map(|(r, p)| if p.is_none() { Some(r) } else { None }))
        } else {
            at_most_one_per_row(at.into_iter())
        }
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
    fn describe(&self) -> String {
        describe_spans(&self.spans)
    }
}

/// Adds `y = x[start:stop:step]` along `axis` (other axes whole).
///
/// # Errors
/// [`GraphError::Shape`] when `axis` is out of range, `step` is 0, or the range is empty or
/// reaches past the axis.
#[track_caller]
pub fn slice(
    g: &mut Graph,
    x: VarId,
    axis: usize,
    start: usize,
    stop: usize,
    step: usize,
) -> Result<VarId, GraphError> {
    g.apply1(Slice { spans: vec![AxisSlice::new(axis, start, stop, step)] }, &[x])
}

/// Adds a slice along several axes at once (one [`AxisSlice`] per sliced axis).
///
/// # Errors
/// As [`slice()`], and when an axis is sliced twice.
#[track_caller]
pub fn slice_axes(g: &mut Graph, x: VarId, spans: &[AxisSlice]) -> Result<VarId, GraphError> {
    g.apply1(Slice { spans: spans.to_vec() }, &[x])
}

/// Adds zeros of `shape` with `v` written at the slice `spans` (the transpose of a slice).
///
/// # Errors
/// [`GraphError::Shape`] when the slice is invalid for `shape` or `v` does not have its shape.
#[track_caller]
pub fn pad(g: &mut Graph, v: VarId, shape: impl Into<Shape>, spans: &[AxisSlice]) -> Result<VarId, GraphError> {
    g.apply1(Pad { shape: shape.into(), spans: spans.to_vec() }, &[v])
}

/// Adds `x` with the slice `spans` replaced by `v` (CSDL's `x.set(slice, v)`).
///
/// # Errors
/// [`GraphError::Shape`] when the slice is invalid for `x` or `v` does not have its shape.
///
/// # Examples
/// ```
/// use anguilla_graph::{Array, Graph, Program};
/// use anguilla_ops::{AxisSlice, slice_update};
/// let mut g = Graph::new();
/// let x = g.input_with("x", Array::vector(vec![1.0, 2.0, 3.0, 4.0]));
/// let v = g.input_with("v", Array::vector(vec![-1.0, -3.0]));
/// let y = slice_update(&mut g, x, v, &[AxisSlice::new(0, 0, 4, 2)])?; // x[0:4:2] = v
/// let mut p = Program::compile(&g, &[y])?;
/// p.run()?;
/// assert_eq!(p.get(y)?, &[-1.0, 2.0, -3.0, 4.0]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[track_caller]
pub fn slice_update(g: &mut Graph, x: VarId, v: VarId, spans: &[AxisSlice]) -> Result<VarId, GraphError> {
    g.apply1(SliceUpdate { spans: spans.to_vec() }, &[x, v])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elementwise::{add, sub};
    use crate::layout::tests::{arr, check_structure, run1};
    use anguilla_graph::testing::{Tol, check_op};
    use anguilla_graph::{Array, JacobianProgram, Mode, scale};
    use proptest::prelude::*;
    use std::collections::BTreeSet;

    fn err(r: Result<VarId, GraphError>) -> String {
        r.unwrap_err().to_string()
    }

    fn counting(shape: &[usize]) -> Array {
        let n: usize = shape.iter().product();
        Array::new(shape, (0..n).map(|k| k as f64).collect())
    }

    fn sl(axis: usize, start: usize, stop: usize, step: usize) -> AxisSlice {
        AxisSlice::new(axis, start, stop, step)
    }

    #[test]
    fn slices_pass_check_op() {
        let cases: Vec<(Vec<usize>, Vec<AxisSlice>)> = vec![
            (vec![5], vec![sl(0, 1, 4, 1)]),
            (vec![5], vec![sl(0, 0, 5, 2)]),
            (vec![1], vec![sl(0, 0, 1, 1)]),
            (vec![3, 4], vec![sl(1, 0, 4, 3)]),
            (vec![3, 4], vec![sl(0, 2, 3, 1)]),
            (vec![3, 4, 2], vec![sl(0, 1, 3, 1), sl(2, 0, 1, 1)]),
            (vec![2, 5, 3], vec![sl(2, 1, 3, 1), sl(1, 0, 5, 2)]),
            (vec![3, 4], vec![]),
        ];
        for (k, (shape, spans)) in cases.into_iter().enumerate() {
            let s = 10 * k as u64;
            let part = sliced_shape(&Shape::from(shape.as_slice()), &spans).unwrap();
            check_op(Slice { spans: spans.clone() }, &[arr(&shape, s + 1)], Tol::default()).unwrap();
            let pad_op = Pad { shape: Shape::from(shape.as_slice()), spans: spans.clone() };
            check_op(pad_op.clone(), &[arr(&part, s + 2)], Tol::default()).unwrap();
            let upd = SliceUpdate { spans: spans.clone() };
            check_op(upd.clone(), &[arr(&shape, s + 3), arr(&part, s + 4)], Tol::default()).unwrap();
            check_structure(Slice { spans: spans.clone() }, &[arr(&shape, s + 1)]);
            check_structure(pad_op, &[arr(&part, s + 2)]);
            check_structure(upd, &[arr(&shape, s + 3), arr(&part, s + 4)]);
        }
    }

    #[test]
    fn slice_values() {
        let mut g = Graph::new();
        let x = g.input_with("x", counting(&[3, 4]));
        let y = slice(&mut g, x, 1, 1, 4, 2).unwrap();
        assert_eq!(run1(&g, y), Array::new([3, 2], vec![1., 3., 5., 7., 9., 11.]));
        let y = slice_axes(&mut g, x, &[sl(0, 1, 3, 1), sl(1, 0, 2, 1)]).unwrap();
        assert_eq!(run1(&g, y), Array::new([2, 2], vec![4., 5., 8., 9.]));
        let v = g.input_with("v", Array::new([2], vec![-1., -2.]));
        let p = pad(&mut g, v, [5], &[sl(0, 1, 5, 3)]).unwrap();
        assert_eq!(run1(&g, p).data, vec![0., -1., 0., 0., -2.]);
        let v2 = g.input_with("v2", Array::new([3, 1], vec![-1., -2., -3.]));
        let u = slice_update(&mut g, x, v2, &[AxisSlice::range(1, 2, 3)]).unwrap();
        assert_eq!(run1(&g, u).data, vec![0., 1., -1., 3., 4., 5., -2., 7., 8., 9., -3., 11.]);
    }

    #[test]
    fn slice_errors_are_clear() {
        let mut g = Graph::new();
        let x = g.input("x", [3, 4]);
        let e = err(slice(&mut g, x, 2, 0, 1, 1));
        assert!(e.contains("slice (op0") && e.contains("axis 2 is out of range for an array of shape (3, 4)"), "{e}");
        let e = err(slice(&mut g, x, 1, 0, 4, 0));
        assert!(e.contains("slice step along axis 1 is 0"), "{e}");
        let e = err(slice(&mut g, x, 1, 2, 2, 1));
        assert!(
            e.contains("slice 2..2 along axis 1 is empty for length 4 (shape (3, 4)); need start < stop ≤ 4"),
            "{e}"
        );
        let e = err(slice(&mut g, x, 0, 1, 4, 1));
        assert!(e.contains("slice 1..4 along axis 0 is out of range for length 3"), "{e}");
        let e = err(slice_axes(&mut g, x, &[sl(0, 0, 1, 1), sl(0, 1, 2, 1)]));
        assert!(e.contains("axis 0 is sliced twice"), "{e}");
        let v = g.input("v", [2, 2]);
        let e = err(pad(&mut g, v, [3, 4], &[sl(1, 0, 4, 2)]));
        assert!(
            e.contains("pad")
                && e.contains("v has shape (2, 2) but the slice [axis 1: 0..4 step 2] of (3, 4) has shape (3, 2)"),
            "{e}"
        );
        let e = err(slice_update(&mut g, x, v, &[sl(0, 0, 3, 1)]));
        assert!(
            e.contains("slice_update")
                && e.contains("v has shape (2, 2) but the slice [axis 0: 0..3] of x (3, 4) has shape (3, 4)"),
            "{e}"
        );
        let s = g.input("s", []);
        let e = err(slice(&mut g, s, 0, 0, 1, 1));
        assert!(e.contains("axis 0 is out of range for an array of shape ()"), "{e}");
    }

    /// The dependence of `of` on `wrt` element by element, composed through every operation's
    /// `dependence` (what sparse Jacobian assembly does).
    fn composed_pattern(g: &Graph, of: VarId, wrt: VarId) -> Vec<BTreeSet<usize>> {
        let mut deps: Vec<Option<Vec<BTreeSet<usize>>>> = vec![None; g.n_vars()];
        deps[wrt.index()] = Some((0..g.shape(wrt).size()).map(|k| BTreeSet::from([k])).collect());
        for op in g.op_ids() {
            let ins = g.op_inputs(op).to_vec();
            let shapes: Vec<Shape> = ins.iter().map(|&i| g.shape(i).clone()).collect();
            for (j, &y) in g.op_outputs(op).iter().enumerate() {
                let mut rows = vec![BTreeSet::new(); g.shape(y).size()];
                let mut any = false;
                for (i, &x) in ins.iter().enumerate() {
                    let Some(d_in) = &deps[x.index()] else { continue };
                    any = true;
                    match g.op(op).dependence(j, i, &shapes) {
                        Dependence::Independent => {}
                        Dependence::Diagonal => rows.iter_mut().zip(d_in).for_each(|(r, d)| r.extend(d)),
                        Dependence::Dense => {
                            let all: BTreeSet<usize> = d_in.iter().flatten().copied().collect();
                            rows.iter_mut().for_each(|r| r.extend(&all));
                        }
                        Dependence::Pattern { row_starts, cols } => {
                            for (r, row) in rows.iter_mut().enumerate() {
                                cols[row_starts[r]..row_starts[r + 1]].iter().for_each(|&c| row.extend(&d_in[c]));
                            }
                        }
                    }
                }
                if any {
                    deps[y.index()] = Some(rows);
                }
            }
        }
        deps[of.index()].clone().expect("of depends on wrt")
    }

    #[test]
    fn stencil_from_slices_has_a_sparse_exact_pattern() {
        // r[k] = x[k + 2] − 2 x[k + 1] + x[k]: three entries per row, exactly where J ≠ 0.
        let n = 9;
        let mut g = Graph::new();
        let x = g.input_with("x", arr(&[n], 3));
        let right = slice(&mut g, x, 0, 2, n, 1).unwrap();
        let mid = slice(&mut g, x, 0, 1, n - 1, 1).unwrap();
        let left = slice(&mut g, x, 0, 0, n - 2, 1).unwrap();
        let mid2 = scale(&mut g, mid, 2.0).unwrap();
        let d = sub(&mut g, right, mid2).unwrap();
        let r = add(&mut g, d, left).unwrap();
        let pattern = composed_pattern(&g, r, x);
        let jac = JacobianProgram::new(&g, &[r], &[x], Mode::Reverse).unwrap().evaluate().unwrap();
        for (k, row) in pattern.iter().enumerate() {
            assert_eq!(row, &BTreeSet::from([k, k + 1, k + 2]), "row {k}");
            for c in 0..n {
                let want = match c as isize - k as isize {
                    0 | 2 => 1.0,
                    1 => -2.0,
                    _ => 0.0,
                };
                assert_eq!(jac.get(k, c), want);
            }
        }
    }

    fn slice_case() -> impl Strategy<Value = (Vec<usize>, AxisSlice)> {
        proptest::collection::vec(1usize..6, 1..=3).prop_flat_map(|s| {
            let rank = s.len();
            (Just(s), 0..rank).prop_flat_map(|(s, axis)| {
                let n = s[axis];
                (Just(s), Just(axis), 0..n, 1usize..4).prop_flat_map(move |(s, axis, start, step)| {
                    (Just(s), (start + 1..=n).prop_map(move |stop| AxisSlice::new(axis, start, stop, step)))
                })
            })
        })
    }

    /// Row-major coordinates of flat index `k` in `shape`.
    fn coords(mut k: usize, shape: &[usize]) -> Vec<usize> {
        let mut c = vec![0; shape.len()];
        for a in (0..shape.len()).rev() {
            c[a] = k % shape[a];
            k /= shape[a];
        }
        c
    }

    fn flat(c: &[usize], shape: &[usize]) -> usize {
        c.iter().zip(shape).fold(0, |acc, (&i, &n)| acc * n + i)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 16, rng_seed: proptest::test_runner::RngSeed::Fixed(16), ..ProptestConfig::default() })]

        #[test]
        fn random_slices_match_numpy((shape, span) in slice_case(), seed in 0u64..1000) {
            let x = arr(&shape, seed);
            check_op(Slice { spans: vec![span] }, std::slice::from_ref(&x), Tol::default()).map_err(TestCaseError::fail)?;
            let mut g = Graph::new();
            let xv = g.input_with("x", x.clone());
            let y = slice(&mut g, xv, span.axis, span.start, span.stop, span.step).unwrap();
            let y = run1(&g, y);
            for (k, v) in y.data.iter().enumerate() {
                let mut c = coords(k, &y.shape);
                c[span.axis] = span.start + c[span.axis] * span.step;
                prop_assert_eq!(*v, x.data[flat(&c, &shape)]);
            }
        }

    }
}
