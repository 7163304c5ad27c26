//! The first-order linear recurrence along one axis (a scan), `h[k] = a[k]·h[k−1] + b[k]`:
//! cumulative sums and products are special cases, and the product reduction takes its
//! derivatives from it without dividing by `x`. Its rules are recurrences running the other way.

use crate::elementwise::mul;
use crate::layout::{around_axis, check_axis};
use crate::slice::{AxisSlice, pad, slice};
use anguilla_graph::{
    ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    add_tangents, arity, zeros,
};

/// `x` moved by one position along `axis` with a zero entering: `y[k] = x[k − 1]`, `y[0] = 0`
/// when `delay`, else `y[k] = x[k + 1]`, `y[n − 1] = 0`.
pub(crate) fn shift_along(g: &mut Graph, x: VarId, axis: usize, delay: bool) -> Result<VarId, GraphError> {
    let shape = g.shape(x).clone();
    let n = shape[axis];
    if n == 1 {
        return Ok(zeros(g, shape));
    }
    let (from, to) = if delay { (0, 1) } else { (1, 0) };
    let part = slice(g, x, axis, from, from + n - 1, 1)?;
    pad(g, part, shape, &[AxisSlice::range(axis, to, to + n - 1)])
}

/// The first-order linear recurrence along one axis, `h[k] = a[k]·h[k−1] + b[k]` from
/// `h[−1] = 0` (or, `reverse`, `h[k] = a[k]·h[k+1] + b[k]` from `h[n] = 0`), independently for
/// every position of the other axes. Cumulative sums (`a = 1`) and products are special cases.
///
/// Its rules are recurrences too (the transposed one runs the other way), so it can be
/// differentiated to any order.
///
/// # Rules
/// - evaluate: as above; `a[0]` (`a[n − 1]` reversed) multiplies zero and is unused
/// - jvp: `h_dot = recurrence(a, a_dot · h[k∓1] + b_dot)`
/// - vjp: `b_bar = recurrence'(a[k±1], h_bar)` in the opposite direction, `a_bar = b_bar · h[k∓1]`
#[derive(Debug, Clone, PartialEq)]
pub struct LinearRecurrence {
    /// The axis the recurrence runs along.
    pub axis: usize,
    /// Run from the last element to the first.
    pub reverse: bool,
}

impl Op for LinearRecurrence {
    fn name(&self) -> &'static str {
        "linear_recurrence"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [a, b] = arity::<2>(self, inputs)?;
        if a != b {
            return Err(ShapeError::new(format!("coefficients a {a} and inputs b {b} differ in shape")));
        }
        check_axis(self.axis, a)?;
        Ok(vec![a.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (a, b, h) = (x[0].data, x[1].data, &mut *y[0].data);
        let (outer, n, inner) = around_axis(x[0].shape, self.axis);
        if h.is_empty() {
            return Ok(());
        }
        for o in 0..outer {
            let base = o * n * inner;
            let line = &mut h[base..base + n * inner];
            let (a, b) = (&a[base..base + n * inner], &b[base..base + n * inner]);
            if self.reverse {
                let last = (n - 1) * inner;
                line[last..].copy_from_slice(&b[last..]);
                for k in (0..n - 1).rev() {
                    let (head, tail) = line.split_at_mut((k + 1) * inner);
                    let (row, next) = (&mut head[k * inner..], &tail[..inner]);
                    let (ak, bk) = (&a[k * inner..(k + 1) * inner], &b[k * inner..(k + 1) * inner]);
                    for i in 0..inner {
                        row[i] = ak[i] * next[i] + bk[i];
                    }
                }
            } else {
                line[..inner].copy_from_slice(&b[..inner]);
                for k in 1..n {
                    let (head, tail) = line.split_at_mut(k * inner);
                    let (prev, row) = (&head[(k - 1) * inner..], &mut tail[..inner]);
                    let (ak, bk) = (&a[k * inner..(k + 1) * inner], &b[k * inner..(k + 1) * inner]);
                    for i in 0..inner {
                        row[i] = ak[i] * prev[i] + bk[i];
                    }
                }
            }
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let from_a = match x_dot[0] {
            Some(t) => {
                let h = shift_along(g, at.output(0), self.axis, !self.reverse)?;
                Some(mul(g, t, h)?)
            }
            None => None,
        };
        let Some(rhs) = add_tangents(g, from_a, x_dot[1])? else { return Ok(vec![None]) };
        Ok(vec![Some(g.apply1(self.clone(), &[at.input(0), rhs])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = y_bar[0] else { return Ok(vec![None, None]) };
        let a = shift_along(g, at.input(0), self.axis, self.reverse)?;
        let back = LinearRecurrence { axis: self.axis, reverse: !self.reverse };
        let b_bar = g.apply1(back, &[a, t])?;
        let a_bar = if wanted[0] {
            let h = shift_along(g, at.output(0), self.axis, !self.reverse)?;
            Some(mul(g, b_bar, h)?)
        } else {
            None
        };
        Ok(vec![a_bar, wanted[1].then_some(b_bar)])
    }
    fn describe(&self) -> String {
        format!("axis={}{}", self.axis, if self.reverse { ", reverse" } else { "" })
    }
}

/// Adds `h = linear_recurrence(a, b)` along `axis` (see [`LinearRecurrence`]).
///
/// # Errors
/// [`GraphError::Shape`] when `a` and `b` differ in shape or `axis` is out of range.
#[track_caller]
pub fn linear_recurrence(g: &mut Graph, a: VarId, b: VarId, axis: usize, reverse: bool) -> Result<VarId, GraphError> {
    g.apply1(LinearRecurrence { axis, reverse }, &[a, b])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::tests::{arr, run1};
    use anguilla_graph::Array;
    use anguilla_graph::testing::{Tol, check_op};

    #[test]
    fn linear_recurrence_values_and_rules() {
        let mut g = Graph::new();
        let a = g.input_with("a", Array::new([2, 3], vec![9., 2., 3., 9., 1., 1.]));
        let b = g.input_with("b", Array::new([2, 3], vec![1., 1., 1., 1., 2., 3.]));
        let h = linear_recurrence(&mut g, a, b, 1, false).unwrap();
        assert_eq!(run1(&g, h).data, vec![1., 3., 10., 1., 3., 6.]);
        let h = linear_recurrence(&mut g, a, b, 1, true).unwrap();
        assert_eq!(run1(&g, h).data, vec![9. * 3. + 1., 2. * 1. + 1., 1., 9. * 5. + 1., 1. * 3. + 2., 3.]);
        for (shape, axis) in [(&[4][..], 0), (&[3, 2], 0), (&[2, 3, 2], 1), (&[1], 0)] {
            for reverse in [false, true] {
                let op = LinearRecurrence { axis, reverse };
                check_op(op, &[arr(shape, 1), arr(shape, 2)], Tol::default()).unwrap();
            }
        }
    }

    #[test]
    fn linear_recurrence_errors_are_clear() {
        let mut g = Graph::new();
        let x = g.input("x", [2, 3]);
        let b = g.input("b", [3, 2]);
        let e = linear_recurrence(&mut g, x, b, 0, false).unwrap_err().to_string();
        assert!(e.contains("linear_recurrence") && e.contains("a (2, 3) and inputs b (3, 2) differ"), "{e}");
    }
}
