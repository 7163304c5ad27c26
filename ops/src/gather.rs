//! Gathering and scattering whole sub-arrays by an index array along one axis: `gather`
//! (numpy `take`) and its transpose `scatter_add`. Strided slices are in `slice.rs`.
//!
//! Index arrays are operation parameters, checked when the operation is built (an out-of-range
//! index is a shape error naming it, its position and the bound); they are never graph inputs.
//! Both operations are linear and each is the other's rule.

use crate::layout::{around_axis, check_axis, one_per_row, ones};
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity,
};
use std::sync::Arc;

/// An n-d array of indices (row-major), a parameter of [`Gather`] and [`ScatterAdd`]. Cheap to
/// clone (the values are shared).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Indices {
    values: Arc<[usize]>,
    shape: Shape,
}

impl Indices {
    /// Indices of the given shape; operations check that the count matches the shape.
    pub fn new(shape: impl Into<Shape>, values: impl Into<Arc<[usize]>>) -> Self {
        Indices { values: values.into(), shape: shape.into() }
    }
    /// A 1-d index array.
    pub fn vector(values: Vec<usize>) -> Self {
        let n = values.len();
        Indices { values: values.into(), shape: Shape::from([n]) }
    }
    /// A single index (shape `[]`): gathering with it removes the axis.
    pub fn scalar(index: usize) -> Self {
        Indices { values: Arc::new([index]), shape: Shape::scalar() }
    }
    /// The indices, row-major.
    pub fn values(&self) -> &[usize] {
        &self.values
    }
    /// The shape of the index array.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }
    /// Checks the count against the shape and every index against `bound`.
    fn check(&self, bound: usize, what: &str) -> Result<(), ShapeError> {
        if self.values.len() != self.shape.size() {
            return Err(ShapeError::new(format!(
                "index array of shape {} holds {} indices, expected {}",
                self.shape,
                self.values.len(),
                self.shape.size()
            )));
        }
        if self.values.is_empty() {
            return Err(ShapeError::new(format!("index array of shape {} is empty", self.shape)));
        }
        if let Some((k, &i)) = self.values.iter().enumerate().find(|&(_, &i)| i >= bound) {
            return Err(ShapeError::new(format!(
                "index {i} at position {k} is out of range for {what} of length {bound}"
            )));
        }
        Ok(())
    }
}

impl From<Vec<usize>> for Indices {
    fn from(values: Vec<usize>) -> Self {
        Indices::vector(values)
    }
}

/// Sub-arrays picked by an index array along one axis (numpy `take(x, indices, axis)`): the
/// output shape is `x.shape[..axis] + indices.shape + x.shape[axis + 1..]`. Indices may repeat.
///
/// # Rules
/// - evaluate: `y[o, k, i] = x[o, indices[k], i]`
/// - jvp: `y_dot = gather(x_dot)`
/// - vjp: `x_bar = scatter_add(y_bar, length = x.shape[axis])`
#[derive(Debug, Clone, PartialEq)]
pub struct Gather {
    /// The indexed axis of `x`.
    pub axis: usize,
    /// The index array (each below `x.shape[axis]`).
    pub indices: Indices,
}

impl Op for Gather {
    fn name(&self) -> &'static str {
        "gather"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        check_axis(self.axis, x)?;
        self.indices.check(x[self.axis], &format!("axis {} of x {x}", self.axis))?;
        let mut dims = x[..self.axis].to_vec();
        dims.extend_from_slice(&self.indices.shape);
        dims.extend_from_slice(&x[self.axis + 1..]);
        Ok(vec![Shape::new(dims)])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (outer, n, inner) = around_axis(x[0].shape, self.axis);
        gather_rows(x[0].data, y[0].data, self.indices.values(), outer, n, inner);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let length = at.input_shape(0)[self.axis];
        Ok(vec![Some(scatter_add(g, t, self.axis, &self.indices, length)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        let (outer, n, inner) = around_axis(&inputs[0], self.axis);
        let idx = self.indices.values();
        let mut cols = Vec::with_capacity(outer * idx.len() * inner);
        for o in 0..outer {
            for &k in idx {
                cols.extend((0..inner).map(|i| (o * n + k) * inner + i));
            }
        }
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
        format!("axis={}, indices {}", self.axis, self.indices.shape)
    }
}

/// Sums sub-arrays into an output of `length` along one axis at positions given by an index
/// array (the transpose of [`Gather`]): the input has shape
/// `prefix + indices.shape + suffix`, the output `prefix + [length] + suffix`. Repeated indices
/// accumulate, in index order.
///
/// # Rules
/// - evaluate: `y = 0`, then `y[o, indices[k], i] += u[o, k, i]` for `k` in order
/// - jvp: `y_dot = scatter_add(u_dot)`
/// - vjp: `u_bar = gather(y_bar)`
#[derive(Debug, Clone, PartialEq)]
pub struct ScatterAdd {
    /// The axis of the output the indices refer to (where the index axes start in the input).
    pub axis: usize,
    /// The index array (each below `length`).
    pub indices: Indices,
    /// Length of the output along `axis`.
    pub length: usize,
}

impl Op for ScatterAdd {
    fn name(&self) -> &'static str {
        "scatter_add"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [u] = arity::<1>(self, inputs)?;
        let idx = &self.indices.shape;
        if u.rank() < self.axis + idx.rank() || u[self.axis..self.axis + idx.rank()] != idx[..] {
            return Err(ShapeError::new(format!(
                "u has shape {u}; expected the index shape {idx} at axis {} (u.shape[{}..{}])",
                self.axis,
                self.axis,
                self.axis + idx.rank()
            )));
        }
        self.indices.check(self.length, &format!("an output axis {}", self.axis))?;
        let mut dims = u[..self.axis].to_vec();
        dims.push(self.length);
        dims.extend_from_slice(&u[self.axis + idx.rank()..]);
        Ok(vec![Shape::new(dims)])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (outer, n, inner) = around_axis(y[0].shape, self.axis);
        scatter_rows(x[0].data, y[0].data, self.indices.values(), outer, n, inner);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0].map(|t| g.apply1(self.clone(), &[t])).transpose()?])
    }
    fn vjp(&self, g: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(gather(g, t, self.axis, &self.indices)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        let u = &inputs[0];
        let idx = self.indices.values();
        let outer: usize = u[..self.axis].iter().product();
        let inner: usize = u[self.axis + self.indices.shape.rank()..].iter().product();
        // Positions k taking each output index j, ascending (a counting sort).
        let mut starts = vec![0; self.length + 1];
        idx.iter().for_each(|&j| starts[j + 1] += 1);
        for j in 0..self.length {
            starts[j + 1] += starts[j];
        }
        let mut fill = starts.clone();
        let mut by_target = vec![0; idx.len()];
        for (k, &j) in idx.iter().enumerate() {
            by_target[fill[j]] = k;
            fill[j] += 1;
        }
        let mut row_starts = Vec::with_capacity(outer * self.length * inner + 1);
        let mut cols = Vec::with_capacity(u.size());
        row_starts.push(0);
        for o in 0..outer {
            for j in 0..self.length {
                for i in 0..inner {
                    let ks = &by_target[starts[j]..starts[j + 1]];
                    cols.extend(ks.iter().map(|&k| (o * idx.len() + k) * inner + i));
                    row_starts.push(cols.len());
                }
            }
        }
        Dependence::Pattern { row_starts, cols }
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
        format!("axis={}, indices {}, length={}", self.axis, self.indices.shape, self.length)
    }
}

/// `y[o, k, :] = x[o, idx[k], :]` for `x` seen as `(outer, n, inner)`.
fn gather_rows(x: &[f64], y: &mut [f64], idx: &[usize], outer: usize, n: usize, inner: usize) {
    // Fixed-width rows compile to plain moves; the (35301, 3) coordinate tables of the panel
    // and FEM kernels take the `3` arm.
    fn fixed<const W: usize>(x: &[f64], y: &mut [f64], idx: &[usize], outer: usize, n: usize) {
        let per = idx.len() * W;
        for o in 0..outer {
            let (src, _) = x[o * n * W..(o + 1) * n * W].as_chunks::<W>();
            let (dst, _) = y[o * per..(o + 1) * per].as_chunks_mut::<W>();
            for (d, &k) in dst.iter_mut().zip(idx) {
                *d = src[k];
            }
        }
    }
    match inner {
        1 => fixed::<1>(x, y, idx, outer, n),
        2 => fixed::<2>(x, y, idx, outer, n),
        3 => fixed::<3>(x, y, idx, outer, n),
        4 => fixed::<4>(x, y, idx, outer, n),
        _ => {
            let per = idx.len() * inner;
            for o in 0..outer {
                let src = &x[o * n * inner..(o + 1) * n * inner];
                let dst = &mut y[o * per..(o + 1) * per];
                for (d, &k) in dst.chunks_exact_mut(inner).zip(idx) {
                    d.copy_from_slice(&src[k * inner..(k + 1) * inner]);
                }
            }
        }
    }
}

/// `y = 0; y[o, idx[k], :] += u[o, k, :]` for `y` seen as `(outer, n, inner)`.
fn scatter_rows(u: &[f64], y: &mut [f64], idx: &[usize], outer: usize, n: usize, inner: usize) {
    fn fixed<const W: usize>(u: &[f64], y: &mut [f64], idx: &[usize], outer: usize, n: usize) {
        let per = idx.len() * W;
        for o in 0..outer {
            let (src, _) = u[o * per..(o + 1) * per].as_chunks::<W>();
            let (dst, _) = y[o * n * W..(o + 1) * n * W].as_chunks_mut::<W>();
            for (s, &k) in src.iter().zip(idx) {
                let d = &mut dst[k];
                for w in 0..W {
                    d[w] += s[w];
                }
            }
        }
    }
    y.fill(0.0);
    match inner {
        1 => fixed::<1>(u, y, idx, outer, n),
        2 => fixed::<2>(u, y, idx, outer, n),
        3 => fixed::<3>(u, y, idx, outer, n),
        4 => fixed::<4>(u, y, idx, outer, n),
        _ => {
            let per = idx.len() * inner;
            for o in 0..outer {
                let src = &u[o * per..(o + 1) * per];
                let dst = &mut y[o * n * inner..(o + 1) * n * inner];
                for (s, &k) in src.chunks_exact(inner).zip(idx) {
                    for (d, v) in dst[k * inner..(k + 1) * inner].iter_mut().zip(s) {
                        *d += v;
                    }
                }
            }
        }
    }
}

/// Adds `y = take(x, indices, axis)` (see [`Gather`]).
///
/// # Errors
/// [`GraphError::Shape`] when `axis` is out of range, the index array is empty or its count
/// does not match its shape, or an index is not below `x.shape[axis]` (the message names the
/// index, its position and the bound).
///
/// # Examples
/// ```
/// use anguilla_graph::{Array, Graph, Program};
/// use anguilla_ops::{Indices, gather};
/// let mut g = Graph::new();
/// // Three nodes in 2-d, one triangle: its corner coordinates have shape (1, 3, 2).
/// let nodes = g.input_with("nodes", Array::new([3, 2], vec![0.0, 0.0, 1.0, 0.0, 1.0, 1.0]));
/// let triangles = Indices::new([1, 3], vec![0, 2, 1]);
/// let corners = gather(&mut g, nodes, 0, &triangles)?;
/// assert_eq!(g.shape(corners).dims(), &[1, 3, 2]);
/// let mut p = Program::compile(&g, &[corners])?;
/// p.run()?;
/// assert_eq!(p.get(corners)?, &[0.0, 0.0, 1.0, 1.0, 1.0, 0.0]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[track_caller]
pub fn gather(g: &mut Graph, x: VarId, axis: usize, indices: &Indices) -> Result<VarId, GraphError> {
    g.apply1(Gather { axis, indices: indices.clone() }, &[x])
}

/// Adds the scatter-add of `u` into `length` positions along `axis` (see [`ScatterAdd`]).
///
/// # Errors
/// [`GraphError::Shape`] when `u` does not have the index shape at `axis`, the index array is
/// empty, or an index is not below `length`.
#[track_caller]
pub fn scatter_add(
    g: &mut Graph,
    u: VarId,
    axis: usize,
    indices: &Indices,
    length: usize,
) -> Result<VarId, GraphError> {
    g.apply1(ScatterAdd { axis, indices: indices.clone(), length }, &[u])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::tests::{arr, check_structure, run1};
    use anguilla_graph::Array;
    use anguilla_graph::testing::{Tol, check_op};
    use proptest::prelude::*;

    fn err(r: Result<VarId, GraphError>) -> String {
        r.unwrap_err().to_string()
    }

    fn counting(shape: &[usize]) -> Array {
        let n: usize = shape.iter().product();
        Array::new(shape, (0..n).map(|k| k as f64).collect())
    }

    #[test]
    fn gathers_pass_check_op() {
        let cases: Vec<(Vec<usize>, usize, Indices)> = vec![
            (vec![5], 0, Indices::vector(vec![4, 0, 4, 2])),
            (vec![3, 4], 1, Indices::new([2, 2], vec![3, 0, 0, 1])),
            (vec![3, 4], 0, Indices::scalar(2)),
            (vec![2, 3, 2], 1, Indices::vector(vec![2, 2])),
            (vec![4, 5], 0, Indices::new([3, 1], vec![1, 3, 1])),
            (vec![4, 3], 0, Indices::new([2, 3], vec![0, 3, 3, 1, 2, 0])),
            (vec![1], 0, Indices::vector(vec![0])),
        ];
        for (k, (shape, axis, idx)) in cases.into_iter().enumerate() {
            let s = 10 * k as u64;
            let op = Gather { axis, indices: idx.clone() };
            let out = op.infer(&[Shape::from(shape.as_slice())]).unwrap().remove(0);
            check_op(op.clone(), &[arr(&shape, s + 1)], Tol::default()).unwrap();
            check_structure(op, &[arr(&shape, s + 1)]);
            let sc = ScatterAdd { axis, indices: idx, length: shape[axis] };
            check_op(sc.clone(), &[arr(&out, s + 2)], Tol::default()).unwrap();
            check_structure(sc, &[arr(&out, s + 2)]);
        }
    }

    #[test]
    fn gather_and_scatter_values() {
        let mut g = Graph::new();
        let x = g.input_with("x", counting(&[4, 2]));
        let idx = Indices::new([2, 2], vec![3, 0, 3, 1]);
        let y = gather(&mut g, x, 0, &idx).unwrap();
        assert_eq!(run1(&g, y), Array::new([2, 2, 2], vec![6., 7., 0., 1., 6., 7., 2., 3.]));
        let y = gather(&mut g, x, 1, &Indices::scalar(1)).unwrap();
        assert_eq!(run1(&g, y), Array::new([4], vec![1., 3., 5., 7.]));
        let u = g.input_with("u", Array::new([3], vec![1., 10., 100.]));
        let s = scatter_add(&mut g, u, 0, &Indices::vector(vec![2, 0, 2]), 4).unwrap();
        assert_eq!(run1(&g, s).data, vec![10., 0., 101., 0.]);
        // Rows wider than the fixed-width kernels take the general path.
        let w = g.input_with("w", counting(&[3, 6]));
        let y = gather(&mut g, w, 0, &Indices::vector(vec![2, 2, 0])).unwrap();
        let want: Vec<f64> =
            [12., 13., 14., 15., 16., 17., 12., 13., 14., 15., 16., 17., 0., 1., 2., 3., 4., 5.].into();
        assert_eq!(run1(&g, y).data, want);
        let s = scatter_add(&mut g, y, 0, &Indices::vector(vec![1, 1, 0]), 2).unwrap();
        let want: Vec<f64> = (0..6).map(f64::from).chain((12..18).map(|v| 2.0 * f64::from(v))).collect();
        assert_eq!(run1(&g, s).data, want);
    }

    #[test]
    fn index_errors_name_the_index_and_bound() {
        let mut g = Graph::new();
        let x = g.input("x", [5, 3]);
        let e = err(gather(&mut g, x, 0, &Indices::vector(vec![1, 7, 2])));
        assert!(
            e.contains("gather (op0")
                && e.contains("index 7 at position 1 is out of range for axis 0 of x (5, 3) of length 5"),
            "{e}"
        );
        let e = err(gather(&mut g, x, 2, &Indices::vector(vec![0])));
        assert!(e.contains("axis 2 is out of range for an array of shape (5, 3)"), "{e}");
        let e = err(gather(&mut g, x, 0, &Indices::new([2, 2], vec![0, 1, 2])));
        assert!(e.contains("index array of shape (2, 2) holds 3 indices, expected 4"), "{e}");
        let e = err(gather(&mut g, x, 0, &Indices::vector(vec![])));
        assert!(e.contains("index array of shape (0,) is empty"), "{e}");
        let u = g.input("u", [2, 3]);
        let e = err(scatter_add(&mut g, u, 0, &Indices::vector(vec![0, 1, 2]), 4));
        assert!(
            e.contains("scatter_add") && e.contains("u has shape (2, 3); expected the index shape (3,) at axis 0"),
            "{e}"
        );
        let e = err(scatter_add(&mut g, u, 0, &Indices::vector(vec![0, 4]), 4));
        assert!(e.contains("index 4 at position 1 is out of range for an output axis 0 of length 4"), "{e}");
    }

    fn gather_case() -> impl Strategy<Value = (Vec<usize>, usize, Vec<usize>, Vec<usize>)> {
        (proptest::collection::vec(1usize..5, 1..=3), proptest::collection::vec(1usize..4, 0..=2)).prop_flat_map(
            |(s, idx_shape)| {
                let rank = s.len();
                (Just(s), 0..rank, Just(idx_shape)).prop_flat_map(|(s, axis, idx_shape)| {
                    let count: usize = idx_shape.iter().product();
                    let idx = proptest::collection::vec(0..s[axis], count);
                    (Just(s), Just(axis), Just(idx_shape), idx)
                })
            },
        )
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
        fn random_gathers_match_numpy_take((shape, axis, idx_shape, idx) in gather_case(), seed in 0u64..1000) {
            let x = arr(&shape, seed);
            let indices = Indices::new(idx_shape.clone(), idx.clone());
            check_op(Gather { axis, indices: indices.clone() }, std::slice::from_ref(&x), Tol::default())
                .map_err(TestCaseError::fail)?;
            let mut g = Graph::new();
            let xv = g.input_with("x", x.clone());
            let y = gather(&mut g, xv, axis, &indices).unwrap();
            let y = run1(&g, y);
            let r = idx_shape.len();
            for (k, v) in y.data.iter().enumerate() {
                let c = coords(k, &y.shape);
                let mut src = c[..axis].to_vec();
                src.push(idx[flat(&c[axis..axis + r], &idx_shape)]);
                src.extend_from_slice(&c[axis + r..]);
                prop_assert_eq!(*v, x.data[flat(&src, &shape)]);
            }
            let out = y.shape.clone();
            let sc = ScatterAdd { axis, indices, length: shape[axis] };
            check_op(sc, &[arr(&out, seed + 1)], Tol::default()).map_err(TestCaseError::fail)?;
        }
    }
}
