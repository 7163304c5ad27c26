//! Layout operations — reshape and axis permutation, with the reshapes that add, remove or merge
//! axes — and the strided-copy kernels the structural operations (slices, concatenation) share.
//!
//! Every layout operation copies: variables are immutable arrays, not views. `transpose`,
//! `expand_dims`, `squeeze` and `flatten` are builders that add a [`Permute`] or [`Reshape`].

use crate::kernel::strides;
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity,
};

/// The largest rank the strided kernels walk (their index counters live on the stack).
pub(crate) const MAX_RANK: usize = 16;

/// The shape of `x`, or [`GraphError::UnknownVar`] for an id from another graph.
pub(crate) fn shape_of(g: &Graph, x: VarId) -> Result<Shape, GraphError> {
    if g.contains(x) { Ok(g.shape(x).clone()) } else { Err(GraphError::UnknownVar(x)) }
}

/// Refuses arrays of rank above [`MAX_RANK`].
pub(crate) fn check_rank(what: &str, s: &Shape) -> Result<(), ShapeError> {
    if s.rank() > MAX_RANK {
        return Err(ShapeError::new(format!(
            "{what} has rank {} (shape {s}); at most {MAX_RANK} is supported",
            s.rank()
        )));
    }
    Ok(())
}

/// Refuses an axis outside `0..rank` of `x`.
pub(crate) fn check_axis(axis: usize, x: &Shape) -> Result<(), ShapeError> {
    if axis >= x.rank() {
        return Err(ShapeError::new(format!("axis {axis} is out of range for an array of shape {x}")));
    }
    Ok(())
}

/// `(prod(dims[..axis]), dims[axis], prod(dims[axis + 1..]))`: the array seen as
/// `(outer, n, inner)` around one axis.
pub(crate) fn around_axis(dims: &[usize], axis: usize) -> (usize, usize, usize) {
    (dims[..axis].iter().product(), dims[axis], dims[axis + 1..].iter().product())
}

/// Row-major strides of `dims` (at most [`MAX_RANK`] of them), on the stack.
pub(crate) fn row_major(dims: &[usize]) -> [usize; MAX_RANK] {
    let mut s = [0; MAX_RANK];
    let mut acc = 1;
    for a in (0..dims.len()).rev() {
        s[a] = acc;
        acc *= dims[a];
    }
    s
}

/// Calls `visit(a, b)` for every multi-index of `dims` in row-major order, where `a` and `b` are
/// the offsets `Σ idx·sa` and `Σ idx·sb`. Calls once with `(0, 0)` for rank 0, never for an empty
/// shape. Allocates nothing.
#[inline]
pub(crate) fn odometer2(dims: &[usize], sa: &[usize], sb: &[usize], mut visit: impl FnMut(usize, usize)) {
    if dims.contains(&0) {
        return;
    }
    let rank = dims.len();
    let mut idx = [0usize; MAX_RANK];
    let (mut a, mut b) = (0usize, 0usize);
    loop {
        visit(a, b);
        let mut ax = rank;
        loop {
            if ax == 0 {
                return;
            }
            ax -= 1;
            idx[ax] += 1;
            a += sa[ax];
            b += sb[ax];
            if idx[ax] < dims[ax] {
                break;
            }
            a -= sa[ax] * dims[ax];
            b -= sb[ax] * dims[ax];
            idx[ax] = 0;
        }
    }
}

/// A strided block in canonical form: size-1 axes dropped and neighbouring axes merged wherever
/// both stride sets allow it.
struct Merged {
    dims: [usize; MAX_RANK],
    src: [usize; MAX_RANK],
    dst: [usize; MAX_RANK],
    rank: usize,
}

fn merge(dims: &[usize], src: &[usize], dst: &[usize]) -> Merged {
    let mut m = Merged { dims: [0; MAX_RANK], src: [0; MAX_RANK], dst: [0; MAX_RANK], rank: 0 };
    for a in 0..dims.len() {
        if dims[a] == 1 {
            continue;
        }
        let r = m.rank;
        if r > 0 && m.src[r - 1] == src[a] * dims[a] && m.dst[r - 1] == dst[a] * dims[a] {
            m.dims[r - 1] *= dims[a];
            m.src[r - 1] = src[a];
            m.dst[r - 1] = dst[a];
        } else {
            m.dims[r] = dims[a];
            m.src[r] = src[a];
            m.dst[r] = dst[a];
            m.rank += 1;
        }
    }
    m
}

/// Side of the square tiles of the transposing copy (16 × 16 `f64` = 2 KiB per tile).
const TILE: usize = 16;

/// Copies a block of shape `dims`: `dst[dst_off + Σ i·dst_st] = src[src_off + Σ i·src_st]`.
///
/// Contiguous inner runs are copied with `copy_from_slice`; when the innermost destination axis
/// is contiguous but the source is contiguous along the axis before it (a transposition), the
/// copy goes in cache tiles; anything else walks element by element. Allocates nothing.
pub(crate) fn copy_strided(
    dims: &[usize],
    src: &[f64],
    src_off: usize,
    src_st: &[usize],
    dst: &mut [f64],
    dst_off: usize,
    dst_st: &[usize],
) {
    if dims.contains(&0) {
        return;
    }
    let m = merge(dims, src_st, dst_st);
    let r = m.rank;
    if r == 0 {
        dst[dst_off] = src[src_off];
        return;
    }
    let n = m.dims[r - 1];
    let (ss, ds) = (m.src[r - 1], m.dst[r - 1]);
    if ss == 1 && ds == 1 {
        odometer2(&m.dims[..r - 1], &m.src[..r - 1], &m.dst[..r - 1], |s, d| {
            let (s, d) = (src_off + s, dst_off + d);
            dst[d..d + n].copy_from_slice(&src[s..s + n]);
        });
    } else if r >= 2 && ds == 1 && m.src[r - 2] == 1 {
        // Transposition of the last two axes: rows of the destination are columns of the source.
        let rows = m.dims[r - 2];
        let row_stride = m.dst[r - 2];
        odometer2(&m.dims[..r - 2], &m.src[..r - 2], &m.dst[..r - 2], |s, d| {
            let (s, d) = (src_off + s, dst_off + d);
            for i0 in (0..rows).step_by(TILE) {
                for j0 in (0..n).step_by(TILE) {
                    for i in i0..(i0 + TILE).min(rows) {
                        let out = &mut dst[d + i * row_stride + j0..d + i * row_stride + (j0 + TILE).min(n)];
                        for (k, o) in out.iter_mut().enumerate() {
                            *o = src[s + i + (j0 + k) * ss];
                        }
                    }
                }
            }
        });
    } else {
        odometer2(&m.dims[..r - 1], &m.src[..r - 1], &m.dst[..r - 1], |s, d| {
            let (s, d) = (src_off + s, dst_off + d);
            for k in 0..n {
                dst[d + k * ds] = src[s + k * ss];
            }
        });
    }
}

/// A one-column-per-row pattern: output element `k` depends on input element `cols[k]` only.
pub(crate) fn one_per_row(cols: Vec<usize>) -> Dependence {
    Dependence::Pattern { row_starts: (0..=cols.len()).collect(), cols }
}

/// Fills `values` with ones (the local Jacobian of a copy or sum).
pub(crate) fn ones(values: &mut [f64]) -> Option<Result<(), EvalError>> {
    values.fill(1.0);
    Some(Ok(()))
}

/// The same data in a new shape of the same size (row-major order is kept).
///
/// # Rules
/// - evaluate: `y = x` with shape `shape`
/// - jvp: `y_dot = reshape(x_dot, shape)`
/// - vjp: `x_bar = reshape(y_bar, shape(x))`
#[derive(Debug, Clone, PartialEq)]
pub struct Reshape {
    /// The new shape.
    pub shape: Shape,
}

impl Op for Reshape {
    fn name(&self) -> &'static str {
        "reshape"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        if x.size() != self.shape.size() {
            return Err(ShapeError::new(format!(
                "cannot reshape {x} ({} elements) to {} ({} elements)",
                x.size(),
                self.shape,
                self.shape.size()
            )));
        }
        Ok(vec![self.shape.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        y[0].data.copy_from_slice(x[0].data);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| reshape(g, t, self.shape.clone())).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(reshape(g, t, at.input_shape(0).clone())?)])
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
        ones(values)
    }
    fn describe(&self) -> String {
        self.shape.to_string()
    }
}

/// A permutation of the axes: output axis `j` is input axis `axes[j]` (numpy `transpose(x, axes)`).
///
/// # Rules
/// - evaluate: `y[i_0, …, i_{n-1}] = x[j]` with `j[axes[k]] = i_k`
/// - jvp: `y_dot = permute(x_dot, axes)`
/// - vjp: `x_bar = permute(y_bar, axes⁻¹)`
#[derive(Debug, Clone, PartialEq)]
pub struct Permute {
    /// For each output axis, the input axis it takes.
    pub axes: Vec<usize>,
}

impl Permute {
    fn inverse(&self) -> Vec<usize> {
        let mut inv = vec![0; self.axes.len()];
        for (j, &a) in self.axes.iter().enumerate() {
            inv[a] = j;
        }
        inv
    }
}

impl Op for Permute {
    fn name(&self) -> &'static str {
        "permute"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        check_rank("x", x)?;
        let mut seen = vec![false; x.rank()];
        let valid = self.axes.len() == x.rank()
            && self.axes.iter().all(|&a| a < x.rank() && !std::mem::replace(&mut seen[a], true));
        if !valid {
            return Err(ShapeError::new(format!(
                "axes {:?} are not a permutation of the {} axes of an array of shape {x}",
                self.axes,
                x.rank()
            )));
        }
        Ok(vec![Shape::new(self.axes.iter().map(|&a| x[a]).collect::<Vec<_>>())])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (x, y) = (x[0], &mut y[0]);
        let rank = self.axes.len();
        let in_st = row_major(x.shape);
        let mut src_st = [0; MAX_RANK];
        for (j, &a) in self.axes.iter().enumerate() {
            src_st[j] = in_st[a];
        }
        let dst_st = row_major(y.shape);
        copy_strided(y.shape, x.data, 0, &src_st[..rank], y.data, 0, &dst_st[..rank]);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| permute(g, t, &self.axes)).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(permute(g, t, &self.inverse())?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        let x = &inputs[0];
        let rank = x.rank();
        let in_st = strides(x);
        let out: Vec<usize> = self.axes.iter().map(|&a| x[a]).collect();
        let src: Vec<usize> = self.axes.iter().map(|&a| in_st[a]).collect();
        let mut cols = Vec::with_capacity(x.size());
        odometer2(&out, &src, &vec![0; rank], |s, _| cols.push(s));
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
        format!("{:?}", self.axes)
    }
}

/// Adds `y = reshape(x, shape)`; returns `x` itself when the shape is unchanged.
///
/// # Errors
/// [`GraphError::Shape`] when the sizes differ.
#[track_caller]
pub fn reshape(g: &mut Graph, x: VarId, shape: impl Into<Shape>) -> Result<VarId, GraphError> {
    let shape = shape.into();
    if g.contains(x) && *g.shape(x) == shape {
        return Ok(x);
    }
    g.apply1(Reshape { shape }, &[x])
}

/// Adds `y = permute(x, axes)` (output axis `j` is input axis `axes[j]`); returns `x` itself for
/// the identity permutation.
///
/// # Errors
/// [`GraphError::Shape`] when `axes` is not a permutation of `x`'s axes.
#[track_caller]
pub fn permute(g: &mut Graph, x: VarId, axes: &[usize]) -> Result<VarId, GraphError> {
    if g.contains(x) && g.shape(x).rank() == axes.len() && axes.iter().enumerate().all(|(j, &a)| j == a) {
        return Ok(x);
    }
    g.apply1(Permute { axes: axes.to_vec() }, &[x])
}

/// Adds the transpose of the last two axes (a [`Permute`]); batched over any leading axes.
///
/// # Errors
/// [`GraphError::Shape`] when `x` has rank below 2.
#[track_caller]
pub fn transpose(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    let rank = g.shape(x).rank();
    if rank < 2 {
        let msg = format!("needs at least 2 axes, x has shape {}", g.shape(x));
        return Err(g.shape_error("transpose", msg));
    }
    let mut axes: Vec<usize> = (0..rank).collect();
    axes.swap(rank - 2, rank - 1);
    permute(g, x, &axes)
}

/// Adds a new axis of length 1 at position `axis` (`0..=rank`), as a [`Reshape`].
///
/// # Errors
/// [`GraphError::Shape`] when `axis > rank(x)`.
#[track_caller]
pub fn expand_dims(g: &mut Graph, x: VarId, axis: usize) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    let s = g.shape(x).clone();
    if axis > s.rank() {
        return Err(
            g.shape_error("expand_dims", format!("axis {axis} is out of range 0..={} for x of shape {s}", s.rank()))
        );
    }
    let mut dims = s.dims().to_vec();
    dims.insert(axis, 1);
    reshape(g, x, dims)
}

/// Removes the length-1 axis `axis`, as a [`Reshape`].
///
/// # Errors
/// [`GraphError::Shape`] when `axis` is out of range or its length is not 1.
#[track_caller]
pub fn squeeze(g: &mut Graph, x: VarId, axis: usize) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    let s = g.shape(x).clone();
    if axis >= s.rank() || s[axis] != 1 {
        let why = if axis >= s.rank() { "is out of range" } else { "does not have length 1" };
        return Err(g.shape_error("squeeze", format!("axis {axis} {why} for x of shape {s}")));
    }
    let mut dims = s.dims().to_vec();
    dims.remove(axis);
    reshape(g, x, dims)
}

/// Adds the 1-d array of all elements of `x` in row-major order, as a [`Reshape`].
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn flatten(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    shape_of(g, x)?;
    let n = g.shape(x).size();
    reshape(g, x, [n])
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, JacobianProgram, Mode, Program};
    use proptest::prelude::*;

    pub(crate) fn arr(shape: &[usize], seed: u64) -> Array {
        let n = shape.iter().product();
        Array::new(shape, random_values(n, seed))
    }

    /// Expands a dependence to a row-major boolean mask of `rows × cols`.
    fn mask(d: &Dependence, rows: usize, cols: usize) -> Vec<bool> {
        let mut m = vec![false; rows * cols];
        match d {
            Dependence::Independent => {}
            Dependence::Dense => m.fill(true),
            Dependence::Diagonal => {
                assert_eq!(rows, cols, "diagonal dependence between different sizes");
                (0..rows).for_each(|k| m[k * cols + k] = true);
            }
            Dependence::Pattern { row_starts, cols: c } => {
                assert_eq!(row_starts.len(), rows + 1, "row_starts length");
                assert_eq!(*row_starts.last().unwrap(), c.len());
                for r in 0..rows {
                    let row = &c[row_starts[r]..row_starts[r + 1]];
                    assert!(row.windows(2).all(|w| w[0] < w[1]), "row {r} is not sorted: {row:?}");
                    row.iter().for_each(|&j| m[r * cols + j] = true);
                }
            }
        }
        m
    }

    /// Checks `dependence` and `local_jacobian` of every (output, input) pair against the dense
    /// Jacobian: the pattern covers every nonzero and the values match it.
    pub(crate) fn check_structure<O: Op + Clone>(op: O, inputs: &[Array]) {
        let mut g = Graph::new();
        let xs: Vec<VarId> =
            inputs.iter().enumerate().map(|(k, a)| g.input_with(&format!("x{k}"), a.clone())).collect();
        let ys = g.apply(op.clone(), &xs).unwrap();
        let mut p = Program::compile(&g, &ys).unwrap();
        p.run().unwrap();
        let y_vals: Vec<Array> = ys.iter().map(|&y| p.get_array(y).unwrap()).collect();
        let shapes: Vec<Shape> = inputs.iter().map(|a| a.shape.clone()).collect();
        for (j, &y) in ys.iter().enumerate() {
            for (i, &x) in xs.iter().enumerate() {
                let jac = JacobianProgram::new(&g, &[y], &[x], Mode::Forward).unwrap().evaluate().unwrap();
                let d = op.dependence(j, i, &shapes);
                let m = mask(&d, jac.rows, jac.cols);
                for r in 0..jac.rows {
                    for c in 0..jac.cols {
                        assert!(m[r * jac.cols + c] || jac.get(r, c) == 0.0, "{}: entry ({r}, {c}) missing", op.name());
                    }
                }
                let n_values = match &d {
                    Dependence::Independent => 0,
                    Dependence::Diagonal => jac.rows,
                    Dependence::Dense => jac.rows * jac.cols,
                    Dependence::Pattern { cols, .. } => cols.len(),
                };
                let mut values = vec![f64::NAN; n_values];
                let xv: Vec<ArrayRef<'_>> = inputs.iter().map(|a| a.view()).collect();
                let yv: Vec<ArrayRef<'_>> = y_vals.iter().map(|a| a.view()).collect();
                if let Some(res) = op.local_jacobian(j, i, &xv, &yv, &mut values) {
                    res.unwrap();
                    let mut k = 0;
                    for r in 0..jac.rows {
                        for c in 0..jac.cols {
                            if m[r * jac.cols + c] {
                                let want = jac.get(r, c);
                                assert!(
                                    (values[k] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                                    "{}: local_jacobian ({r}, {c}) = {} but the Jacobian has {want}",
                                    op.name(),
                                    values[k]
                                );
                                k += 1;
                            }
                        }
                    }
                }
            }
        }
    }

    pub(crate) fn run1(g: &Graph, y: VarId) -> Array {
        let mut p = Program::compile(g, &[y]).unwrap();
        p.run().unwrap();
        p.get_array(y).unwrap()
    }

    fn err(r: Result<VarId, GraphError>) -> String {
        r.unwrap_err().to_string()
    }

    #[test]
    fn layout_ops_pass_check_op() {
        check_op(Reshape { shape: Shape::from([3, 2]) }, &[arr(&[2, 3], 1)], Tol::default()).unwrap();
        check_op(Reshape { shape: Shape::scalar() }, &[arr(&[1, 1], 2)], Tol::default()).unwrap();
        check_op(Reshape { shape: Shape::from([1]) }, &[arr(&[], 3)], Tol::default()).unwrap();
        check_op(Permute { axes: vec![1, 0] }, &[arr(&[2, 3], 4)], Tol::default()).unwrap();
        check_op(Permute { axes: vec![2, 0, 1] }, &[arr(&[2, 3, 4], 5)], Tol::default()).unwrap();
        check_op(Permute { axes: vec![0] }, &[arr(&[3], 6)], Tol::default()).unwrap();
        check_op(Permute { axes: vec![] }, &[arr(&[], 7)], Tol::default()).unwrap();
        check_op(Permute { axes: vec![1, 3, 0, 2] }, &[arr(&[2, 1, 3, 2], 8)], Tol::default()).unwrap();
    }

    #[test]
    fn layout_structure_matches_the_jacobian() {
        check_structure(Reshape { shape: Shape::from([6]) }, &[arr(&[2, 3], 1)]);
        check_structure(Permute { axes: vec![2, 0, 1] }, &[arr(&[2, 3, 2], 2)]);
    }

    #[test]
    fn permute_values() {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::new([2, 3], vec![0., 1., 2., 3., 4., 5.]));
        let t = transpose(&mut g, x).unwrap();
        assert_eq!(run1(&g, t), Array::new([3, 2], vec![0., 3., 1., 4., 2., 5.]));
        let x3 = g.input_with("x3", Array::new([2, 2, 2], (0..8).map(f64::from).collect()));
        let p = permute(&mut g, x3, &[2, 0, 1]).unwrap();
        // y[i, j, k] = x[j, k, i]
        assert_eq!(run1(&g, p).data, vec![0., 2., 4., 6., 1., 3., 5., 7.]);
        assert_eq!(permute(&mut g, x3, &[0, 1, 2]).unwrap(), x3);
    }

    #[test]
    fn large_transpose_uses_tiles_correctly() {
        let (r, c) = (37, 53);
        let data: Vec<f64> = (0..r * c).map(|k| k as f64).collect();
        let mut g = Graph::new();
        let x = g.input_with("x", Array::new([3, r, c], [data.clone(), data.clone(), data].concat()));
        let t = transpose(&mut g, x).unwrap();
        let y = run1(&g, t);
        for b in 0..3 {
            for i in 0..c {
                for j in 0..r {
                    assert_eq!(y.data[b * r * c + i * r + j], (j * c + i) as f64);
                }
            }
        }
    }

    #[test]
    fn reshapes_add_and_remove_axes() {
        let mut g = Graph::new();
        let x = g.input("x", [2, 3]);
        let e = expand_dims(&mut g, x, 1).unwrap();
        assert_eq!(g.shape(e), &Shape::from([2, 1, 3]));
        let e2 = expand_dims(&mut g, x, 2).unwrap();
        assert_eq!(g.shape(e2), &Shape::from([2, 3, 1]));
        let s = squeeze(&mut g, e, 1).unwrap();
        assert_eq!(g.shape(s), &Shape::from([2, 3]));
        let f = flatten(&mut g, e).unwrap();
        assert_eq!(g.shape(f), &Shape::from([6]));
        let sc = g.input("s", []);
        let e0 = expand_dims(&mut g, sc, 0).unwrap();
        assert_eq!(g.shape(e0), &Shape::from([1]));
        assert_eq!(reshape(&mut g, x, [2, 3]).unwrap(), x);
    }

    #[test]
    fn layout_errors_are_clear() {
        let mut g = Graph::new();
        let x = g.input("x", [2, 3]);
        let e = err(reshape(&mut g, x, [4]));
        assert!(
            e.contains("reshape (op0") && e.contains("cannot reshape (2, 3) (6 elements) to (4,) (4 elements)"),
            "{e}"
        );
        let e = err(permute(&mut g, x, &[0, 0]));
        assert!(e.contains("permute") && e.contains("axes [0, 0] are not a permutation of the 2 axes"), "{e}");
        let e = err(permute(&mut g, x, &[1, 0, 2]));
        assert!(e.contains("not a permutation"), "{e}");
        let v = g.input("v", [3]);
        let e = err(transpose(&mut g, v));
        assert!(e.contains("transpose") && e.contains("needs at least 2 axes, x has shape (3,)"), "{e}");
        let e = err(expand_dims(&mut g, x, 3));
        assert!(e.contains("expand_dims") && e.contains("axis 3 is out of range 0..=2"), "{e}");
        let e = err(squeeze(&mut g, x, 0));
        assert!(e.contains("squeeze") && e.contains("axis 0 does not have length 1 for x of shape (2, 3)"), "{e}");
        let e = err(squeeze(&mut g, x, 2));
        assert!(e.contains("axis 2 is out of range"), "{e}");
    }

    fn shape_strategy(max_rank: usize) -> impl Strategy<Value = Vec<usize>> {
        proptest::collection::vec(1usize..4, 0..=max_rank)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 16, rng_seed: proptest::test_runner::RngSeed::Fixed(16), ..ProptestConfig::default() })]

        #[test]
        fn random_permutations_pass_check_op(
            (shape, axes) in shape_strategy(4).prop_flat_map(|s| {
                let n = s.len();
                (Just(s), Just((0..n).collect::<Vec<_>>()).prop_shuffle())
            }),
            seed in 0u64..1000,
        ) {
            let x = arr(&shape, seed);
            check_op(Permute { axes: axes.clone() }, std::slice::from_ref(&x), Tol::default()).map_err(TestCaseError::fail)?;
            // Against the definition y[i] = x[j] with j[axes[k]] = i[k].
            let mut g = Graph::new();
            let xv = g.input_with("x", x.clone());
            let y = permute(&mut g, xv, &axes).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let y = run1(&g, y);
            for (k, v) in y.data.iter().enumerate() {
                let mut rest = k;
                let mut j = vec![0; shape.len()];
                for a in (0..shape.len()).rev() {
                    j[axes[a]] = rest % y.shape[a];
                    rest /= y.shape[a];
                }
                let src = j.iter().zip(&shape).fold(0, |acc, (&i, &n)| acc * n + i);
                prop_assert_eq!(*v, x.data[src]);
            }
        }
    }
}
