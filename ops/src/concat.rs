//! Joining and splitting arrays along an axis: `concat`, `stack` (along a new axis) and `split`
//! (one operation with several outputs). Their rules are each other: the transpose of a
//! concatenation is a split (slices), that of a split a concatenation.

use crate::layout::{check_axis, check_rank, reshape, shape_of};
use crate::slice::slice;
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity, materialize,
};

/// Copies part `p` of every outer row: `y[o·total + offset .. + block] = part[o·block ..]`.
#[inline]
fn join_block(y: &mut [f64], part: &[f64], outer: usize, total: usize, offset: usize, block: usize) {
    for o in 0..outer {
        y[o * total + offset..o * total + offset + block].copy_from_slice(&part[o * block..(o + 1) * block]);
    }
}

/// Pattern of a joined output on one part: rows of that part's blocks take one element each.
fn join_pattern(outer: usize, total: usize, offset: usize, block: usize) -> Dependence {
    let mut row_starts = Vec::with_capacity(outer * total + 1);
    let mut cols = Vec::with_capacity(outer * block);
    row_starts.push(0);
    for o in 0..outer {
        for k in 0..total {
            if (offset..offset + block).contains(&k) {
                cols.push(o * block + k - offset);
            }
            row_starts.push(cols.len());
        }
    }
    Dependence::Pattern { row_starts, cols }
}

/// Pattern of one part of a split on the whole: each element comes from one element.
fn split_pattern(outer: usize, total: usize, offset: usize, block: usize) -> Dependence {
    let cols: Vec<usize> = (0..outer).flat_map(|o| (0..block).map(move |k| o * total + offset + k)).collect();
    crate::layout::one_per_row(cols)
}

/// Concatenation along an existing axis; all other axes must agree.
///
/// # Rules
/// - evaluate: `y = [x_0, x_1, …]` along `axis`
/// - jvp: `y_dot = concat(x_dot_i)` (zeros for missing tangents)
/// - vjp: `x_bar_i = slice(y_bar, axis, offset_i, offset_i + n_i)`
#[derive(Debug, Clone, PartialEq)]
pub struct Concat {
    /// The axis joined along.
    pub axis: usize,
}

impl Concat {
    /// Offsets of each input along the axis.
    fn offsets(&self, shapes: &[Shape]) -> Vec<usize> {
        shapes.iter().scan(0, |at, s| Some(std::mem::replace(at, *at + s[self.axis]))).collect()
    }
}

impl Op for Concat {
    fn name(&self) -> &'static str {
        "concat"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let first = inputs.first().ok_or_else(|| ShapeError::new("needs at least one input"))?;
        if first.rank() == 0 {
            return Err(ShapeError::new("cannot concatenate arrays of shape (); use stack for scalars"));
        }
        check_axis(self.axis, first)?;
        let mut dims = first.dims().to_vec();
        for (k, s) in inputs.iter().enumerate().skip(1) {
            let agrees = s.rank() == first.rank() && (0..s.rank()).all(|a| a == self.axis || s[a] == first[a]);
            if !agrees {
                return Err(ShapeError::new(format!(
                    "input {k} has shape {s} but input 0 has shape {first}; they must agree except along axis {}",
                    self.axis
                )));
            }
            dims[self.axis] += s[self.axis];
        }
        Ok(vec![Shape::new(dims)])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let y = &mut y[0];
        let outer: usize = y.shape[..self.axis].iter().product();
        if y.data.is_empty() {
            return Ok(());
        }
        let total = y.data.len() / outer;
        let mut offset = 0;
        for part in x {
            let block = part.data.len() / outer;
            join_block(y.data, part.data, outer, total, offset, block);
            offset += block;
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let parts: Vec<VarId> = x_dot.iter().zip(at.inputs()).map(|(&t, &x)| materialize(g, t, x)).collect();
        Ok(vec![Some(g.apply1(self.clone(), &parts)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let n = at.inputs().len();
        let Some(t) = y_bar[0] else { return Ok(vec![None; n]) };
        let shapes: Vec<Shape> = (0..n).map(|i| at.input_shape(i).clone()).collect();
        let offsets = self.offsets(&shapes);
        (0..n)
            .map(|i| {
                if !wanted[i] {
                    return Ok(None);
                }
                let len = shapes[i][self.axis];
                slice(g, t, self.axis, offsets[i], offsets[i] + len, 1).map(Some)
            })
            .collect()
    }
    fn dependence(&self, _: usize, input: usize, inputs: &[Shape]) -> Dependence {
        let outer: usize = inputs[0][..self.axis].iter().product();
        let inner: usize = inputs[0][self.axis + 1..].iter().product();
        let offsets = self.offsets(inputs);
        let total = inputs.iter().map(|s| s[self.axis]).sum::<usize>() * inner;
        join_pattern(outer, total, offsets[input] * inner, inputs[input][self.axis] * inner)
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        crate::layout::ones(values)
    }
    fn describe(&self) -> String {
        format!("axis={}", self.axis)
    }
}

/// Stacking arrays of one shape along a new axis.
///
/// # Rules
/// - evaluate: `y[…, i, …] = x_i` with the new axis at `axis`
/// - jvp: `y_dot = stack(x_dot_i)` (zeros for missing tangents)
/// - vjp: `x_bar_i = reshape(slice(y_bar, axis, i, i + 1), shape(x_i))`
#[derive(Debug, Clone, PartialEq)]
pub struct Stack {
    /// Position of the new axis in the output (`0..=rank`).
    pub axis: usize,
}

impl Op for Stack {
    fn name(&self) -> &'static str {
        "stack"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let first = inputs.first().ok_or_else(|| ShapeError::new("needs at least one input"))?;
        if let Some((k, s)) = inputs.iter().enumerate().find(|(_, s)| *s != first) {
            return Err(ShapeError::new(format!(
                "input {k} has shape {s} but input 0 has shape {first}; they must agree"
            )));
        }
        if self.axis > first.rank() {
            return Err(ShapeError::new(format!(
                "axis {} is out of range 0..={} for inputs of shape {first}",
                self.axis,
                first.rank()
            )));
        }
        let mut dims = first.dims().to_vec();
        dims.insert(self.axis, inputs.len());
        let out = Shape::new(dims);
        check_rank("the output", &out)?;
        Ok(vec![out])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let y = &mut y[0];
        let outer: usize = y.shape[..self.axis].iter().product();
        if y.data.is_empty() {
            return Ok(());
        }
        let block = x[0].data.len() / outer;
        let total = block * x.len();
        for (i, part) in x.iter().enumerate() {
            join_block(y.data, part.data, outer, total, i * block, block);
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let parts: Vec<VarId> = x_dot.iter().zip(at.inputs()).map(|(&t, &x)| materialize(g, t, x)).collect();
        Ok(vec![Some(g.apply1(self.clone(), &parts)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let n = at.inputs().len();
        let Some(t) = y_bar[0] else { return Ok(vec![None; n]) };
        (0..n)
            .map(|i| {
                if !wanted[i] {
                    return Ok(None);
                }
                let s = slice(g, t, self.axis, i, i + 1, 1)?;
                reshape(g, s, at.input_shape(i).clone()).map(Some)
            })
            .collect()
    }
    fn dependence(&self, _: usize, input: usize, inputs: &[Shape]) -> Dependence {
        let outer: usize = inputs[0][..self.axis].iter().product();
        let block: usize = inputs[0][self.axis..].iter().product();
        join_pattern(outer, block * inputs.len(), input * block, block)
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        crate::layout::ones(values)
    }
    fn describe(&self) -> String {
        format!("axis={}", self.axis)
    }
}

/// Splitting an array along an axis into consecutive parts of given lengths (one output each).
///
/// # Rules
/// - evaluate: `y_j = x[…, offset_j .. offset_j + sizes[j], …]`
/// - jvp: `y_dot_j = split(x_dot)_j`
/// - vjp: `x_bar = concat(y_bar_j)` (zeros for missing cotangents)
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    /// The axis split along.
    pub axis: usize,
    /// Length of each part along `axis` (each ≥ 1, adding up to the axis length).
    pub sizes: Vec<usize>,
}

impl Op for Split {
    fn name(&self) -> &'static str {
        "split"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        check_axis(self.axis, x)?;
        let total: usize = self.sizes.iter().sum();
        if self.sizes.is_empty() || self.sizes.contains(&0) || total != x[self.axis] {
            let why = if self.sizes.is_empty() {
                "no sizes given".to_string()
            } else if self.sizes.contains(&0) {
                "a part of size 0".to_string()
            } else {
                format!("they add up to {total}")
            };
            return Err(ShapeError::new(format!(
                "sizes {:?} do not split axis {} of length {} (x {x}): {why}",
                self.sizes, self.axis, x[self.axis]
            )));
        }
        Ok(self
            .sizes
            .iter()
            .map(|&n| {
                let mut dims = x.dims().to_vec();
                dims[self.axis] = n;
                Shape::new(dims)
            })
            .collect())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let x = x[0];
        let outer: usize = x.shape[..self.axis].iter().product();
        if x.data.is_empty() {
            return Ok(());
        }
        let total = x.data.len() / outer;
        let mut offset = 0;
        for part in y.iter_mut() {
            let block = part.data.len() / outer;
            for o in 0..outer {
                part.data[o * block..(o + 1) * block]
                    .copy_from_slice(&x.data[o * total + offset..o * total + offset + block]);
            }
            offset += block;
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = x_dot[0] else { return Ok(vec![None; self.sizes.len()]) };
        Ok(g.apply(self.clone(), &[t])?.into_iter().map(Some).collect())
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if !wanted[0] || y_bar.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let parts: Vec<VarId> = y_bar.iter().zip(at.outputs()).map(|(&t, &y)| materialize(g, t, y)).collect();
        Ok(vec![Some(g.apply1(Concat { axis: self.axis }, &parts)?)])
    }
    fn dependence(&self, output: usize, _: usize, inputs: &[Shape]) -> Dependence {
        let x = &inputs[0];
        let outer: usize = x[..self.axis].iter().product();
        let inner: usize = x[self.axis + 1..].iter().product();
        let offset: usize = self.sizes[..output].iter().sum();
        split_pattern(outer, x[self.axis] * inner, offset * inner, self.sizes[output] * inner)
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        crate::layout::ones(values)
    }
    fn describe(&self) -> String {
        format!("axis={}, sizes={:?}", self.axis, self.sizes)
    }
}

/// Adds the concatenation of `xs` along `axis`; returns the input itself for one input.
///
/// # Errors
/// [`GraphError::Shape`] for no inputs, scalars, an axis out of range, or shapes that differ
/// off the axis (the message names the first mismatching input).
#[track_caller]
pub fn concat(g: &mut Graph, xs: &[VarId], axis: usize) -> Result<VarId, GraphError> {
    if let [x] = xs {
        shape_of(g, *x)?;
        if let Err(e) = check_axis(axis, g.shape(*x)) {
            return Err(g.shape_error("concat", e.0));
        }
        return Ok(*x);
    }
    g.apply1(Concat { axis }, xs)
}

/// Adds the stack of `xs` (all of one shape) along a new axis at position `axis`.
///
/// # Errors
/// [`GraphError::Shape`] for no inputs, differing shapes, or `axis` above the rank.
#[track_caller]
pub fn stack(g: &mut Graph, xs: &[VarId], axis: usize) -> Result<VarId, GraphError> {
    g.apply1(Stack { axis }, xs)
}

/// Adds the split of `x` along `axis` into parts of lengths `sizes`, returned in order.
///
/// # Errors
/// [`GraphError::Shape`] when `axis` is out of range, or the sizes are empty, contain 0, or do
/// not add up to the axis length.
#[track_caller]
pub fn split(g: &mut Graph, x: VarId, axis: usize, sizes: &[usize]) -> Result<Vec<VarId>, GraphError> {
    g.apply(Split { axis, sizes: sizes.to_vec() }, &[x])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::tests::{arr, check_structure, run1};
    use anguilla_graph::testing::{Tol, check_op};
    use anguilla_graph::{Array, Program};
    use proptest::prelude::*;

    fn err<T: std::fmt::Debug>(r: Result<T, GraphError>) -> String {
        r.unwrap_err().to_string()
    }

    fn with_axis(shape: &[usize], axis: usize, n: usize) -> Vec<usize> {
        let mut s = shape.to_vec();
        s[axis] = n;
        s
    }

    #[test]
    fn joins_and_splits_pass_check_op() {
        let cases: &[(&[usize], usize, &[usize])] =
            &[(&[3], 0, &[1, 2]), (&[2, 3], 1, &[2, 1, 3]), (&[2, 3], 0, &[1, 1]), (&[2, 2, 3], 1, &[3, 1])];
        for (k, &(shape, axis, sizes)) in cases.iter().enumerate() {
            let s = 10 * k as u64;
            let parts: Vec<Array> =
                sizes.iter().enumerate().map(|(i, &n)| arr(&with_axis(shape, axis, n), s + i as u64)).collect();
            check_op(Concat { axis }, &parts, Tol::default()).unwrap();
            check_structure(Concat { axis }, &parts);
            let whole = arr(&with_axis(shape, axis, sizes.iter().sum()), s + 7);
            let op = Split { axis, sizes: sizes.to_vec() };
            check_op(op.clone(), std::slice::from_ref(&whole), Tol::default()).unwrap();
            check_structure(op, &[whole]);
        }
        for (shape, axis) in [(&[][..], 0), (&[3][..], 0), (&[3][..], 1), (&[2, 3][..], 1), (&[2, 3][..], 2)] {
            let parts: Vec<Array> = (0..3).map(|i| arr(shape, 40 + i)).collect();
            check_op(Stack { axis }, &parts, Tol::default()).unwrap();
            check_structure(Stack { axis }, &parts);
        }
        check_op(Split { axis: 0, sizes: vec![1] }, &[arr(&[1], 50)], Tol::default()).unwrap();
    }

    #[test]
    fn join_and_split_values() {
        let mut g = Graph::new();
        let a = g.input_with("a", Array::new([2, 2], vec![1., 2., 3., 4.]));
        let b = g.input_with("b", Array::new([2, 1], vec![5., 6.]));
        let c = concat(&mut g, &[a, b], 1).unwrap();
        assert_eq!(run1(&g, c), Array::new([2, 3], vec![1., 2., 5., 3., 4., 6.]));
        let d = concat(&mut g, &[a, a], 0).unwrap();
        assert_eq!(run1(&g, d).data, vec![1., 2., 3., 4., 1., 2., 3., 4.]);
        let s = stack(&mut g, &[a, a], 2).unwrap();
        assert_eq!(run1(&g, s), Array::new([2, 2, 2], vec![1., 1., 2., 2., 3., 3., 4., 4.]));
        let x = g.scalar(1.5);
        let y = g.scalar(-2.0);
        let v = stack(&mut g, &[x, y], 0).unwrap();
        assert_eq!(run1(&g, v), Array::vector(vec![1.5, -2.0]));
        assert_eq!(concat(&mut g, &[a], 1).unwrap(), a);
        let parts = split(&mut g, c, 1, &[1, 2]).unwrap();
        let mut p = Program::compile(&g, &parts).unwrap();
        p.run().unwrap();
        assert_eq!(p.get_array(parts[0]).unwrap(), Array::new([2, 1], vec![1., 3.]));
        assert_eq!(p.get_array(parts[1]).unwrap(), Array::new([2, 2], vec![2., 5., 4., 6.]));
    }

    #[test]
    fn split_cotangents_may_be_missing() {
        // Only one part is used: the other part's cotangent is a symbolic zero.
        let mut g = Graph::new();
        let x = g.input_with("x", arr(&[5], 1));
        let parts = split(&mut g, x, 0, &[2, 3]).unwrap();
        let s = crate::reduce::sum_all(&mut g, parts[1]).unwrap();
        let d = anguilla_graph::derivative(&mut g, s, &[x]).unwrap()[0];
        assert_eq!(run1(&g, d).data, vec![0., 0., 1., 1., 1.]);
    }

    #[test]
    fn join_and_split_errors_are_clear() {
        let mut g = Graph::new();
        let a = g.input("a", [2, 3]);
        let b = g.input("b", [3, 3]);
        let e = err(concat(&mut g, &[a, b], 1));
        assert!(
            e.contains("concat (op0")
                && e.contains(
                    "input 1 has shape (3, 3) but input 0 has shape (2, 3); they must agree except along axis 1"
                ),
            "{e}"
        );
        let e = err(concat(&mut g, &[], 0));
        assert!(e.contains("concat") && e.contains("needs at least one input"), "{e}");
        let e = err(concat(&mut g, &[a, a], 2));
        assert!(e.contains("axis 2 is out of range for an array of shape (2, 3)"), "{e}");
        let e = err(concat(&mut g, &[a], 2));
        assert!(e.contains("concat") && e.contains("axis 2 is out of range"), "{e}");
        let s = g.input("s", []);
        let e = err(concat(&mut g, &[s, s], 0));
        assert!(e.contains("cannot concatenate arrays of shape (); use stack"), "{e}");
        let e = err(stack(&mut g, &[a, b], 0));
        assert!(e.contains("stack") && e.contains("input 1 has shape (3, 3) but input 0 has shape (2, 3)"), "{e}");
        let e = err(stack(&mut g, &[a, a], 3));
        assert!(e.contains("axis 3 is out of range 0..=2 for inputs of shape (2, 3)"), "{e}");
        let e = err(split(&mut g, a, 1, &[1, 1]));
        assert!(
            e.contains("split")
                && e.contains("sizes [1, 1] do not split axis 1 of length 3 (x (2, 3)): they add up to 2"),
            "{e}"
        );
        let e = err(split(&mut g, a, 1, &[3, 0]));
        assert!(e.contains("a part of size 0"), "{e}");
        let e = err(split(&mut g, a, 1, &[]));
        assert!(e.contains("no sizes given"), "{e}");
        let e = err(split(&mut g, a, 2, &[1]));
        assert!(e.contains("axis 2 is out of range"), "{e}");
    }

    fn join_case() -> impl Strategy<Value = (Vec<usize>, usize, Vec<usize>)> {
        proptest::collection::vec(1usize..4, 1..=3).prop_flat_map(|s| {
            let rank = s.len();
            (Just(s), 0..rank, proptest::collection::vec(1usize..4, 1..=3))
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 12, rng_seed: proptest::test_runner::RngSeed::Fixed(12), ..ProptestConfig::default() })]

        #[test]
        fn random_concat_then_split_round_trips((shape, axis, sizes) in join_case(), seed in 0u64..1000) {
            let parts: Vec<Array> =
                sizes.iter().enumerate().map(|(i, &n)| arr(&with_axis(&shape, axis, n), seed + i as u64)).collect();
            check_op(Concat { axis }, &parts, Tol::default()).map_err(TestCaseError::fail)?;
            let mut g = Graph::new();
            let xs: Vec<VarId> = parts.iter().enumerate().map(|(i, p)| g.input_with(&format!("p{i}"), p.clone())).collect();
            let c = concat(&mut g, &xs, axis).unwrap();
            let back = split(&mut g, c, axis, &sizes).unwrap();
            let mut p = Program::compile(&g, &back).unwrap();
            p.run().unwrap();
            for (b, want) in back.iter().zip(&parts) {
                prop_assert_eq!(&p.get_array(*b).unwrap(), want);
            }
        }
    }
}
