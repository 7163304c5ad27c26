//! Elementwise arithmetic: subtraction, multiplication, division and shifts by a number
//! (addition and scaling live in the graph crate, which its transforms need).

use crate::broadcast::broadcast_pair;
use crate::kernel::{map_binary, map_unary};
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    add_tangents, arity, same_shapes,
};

fn scalar_constant(g: &Graph, v: VarId) -> Option<f64> {
    g.constant_value(v).filter(|a| a.len() == 1).map(|a| a.data[0])
}

/// Elementwise difference of two arrays of one shape.
///
/// # Rules
/// - evaluate: `y = a − b`
/// - jvp: `y_dot = a_dot − b_dot`
/// - vjp: `a_bar = y_bar`, `b_bar = −y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Sub;

impl Op for Sub {
    fn name(&self) -> &'static str {
        "sub"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<2>(self, inputs)?;
        Ok(vec![same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        map_binary(x[0].data, x[1].data, y[0].data, |a, b| a - b);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![match (x_dot[0], x_dot[1]) {
            (a, None) => a,
            (None, Some(b)) => Some(neg(g, b)?),
            (Some(a), Some(b)) => Some(g.apply1(Sub, &[a, b])?),
        }])
    }
    fn vjp(&self, g: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let b_bar = if wanted[1] { Some(neg(g, yb)?) } else { None };
        Ok(vec![wanted[0].then_some(yb), b_bar])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        input: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.fill(if input == 0 { 1.0 } else { -1.0 });
        Some(Ok(()))
    }
}

/// Elementwise product of two arrays of one shape.
///
/// # Rules
/// - evaluate: `y = a · b`
/// - jvp: `y_dot = a_dot · b + a · b_dot`
/// - vjp: `a_bar = y_bar · b`, `b_bar = y_bar · a`
#[derive(Debug, Clone, PartialEq)]
pub struct Mul;

impl Op for Mul {
    fn name(&self) -> &'static str {
        "mul"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<2>(self, inputs)?;
        Ok(vec![same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        map_binary(x[0].data, x[1].data, y[0].data, |a, b| a * b);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let (a, b) = (at.input(0), at.input(1));
        let ta = x_dot[0].map(|t| g.apply1(Mul, &[t, b])).transpose()?;
        let tb = x_dot[1].map(|t| g.apply1(Mul, &[a, t])).transpose()?;
        Ok(vec![add_tangents(g, ta, tb)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let a_bar = if wanted[0] { Some(g.apply1(Mul, &[yb, at.input(1)])?) } else { None };
        let b_bar = if wanted[1] { Some(g.apply1(Mul, &[yb, at.input(0)])?) } else { None };
        Ok(vec![a_bar, b_bar])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        input: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.copy_from_slice(x[1 - input].data);
        Some(Ok(()))
    }
}

/// Elementwise quotient of two arrays of one shape.
///
/// # Rules
/// - evaluate: `y = a / b`
/// - jvp: `y_dot = (a_dot − y · b_dot) / b`
/// - vjp: `a_bar = y_bar / b`, `b_bar = −a_bar · y`
#[derive(Debug, Clone, PartialEq)]
pub struct Div;

impl Op for Div {
    fn name(&self) -> &'static str {
        "div"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<2>(self, inputs)?;
        Ok(vec![same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        if let Some(k) = x[1].data.iter().position(|&b| b == 0.0) {
            return Err(EvalError::domain(format!("division by zero: divisor[{k}] = 0")));
        }
        map_binary(x[0].data, x[1].data, y[0].data, |a, b| a / b);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let (b, y) = (at.input(1), at.output(0));
        let tb = x_dot[1].map(|t| g.apply1(Mul, &[y, t])).transpose()?;
        let num = match (x_dot[0], tb) {
            (None, None) => return Ok(vec![None]),
            (Some(a), None) => a,
            (None, Some(t)) => neg(g, t)?,
            (Some(a), Some(t)) => g.apply1(Sub, &[a, t])?,
        };
        Ok(vec![Some(g.apply1(Div, &[num, b])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let a_bar = g.apply1(Div, &[yb, at.input(1)])?;
        let b_bar = if wanted[1] {
            let t = g.apply1(Mul, &[a_bar, at.output(0)])?;
            Some(neg(g, t)?)
        } else {
            None
        };
        Ok(vec![wanted[0].then_some(a_bar), b_bar])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        input: usize,
        x: &[ArrayRef<'_>],
        y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        if input == 0 {
            map_unary(x[1].data, values, |b| 1.0 / b);
        } else {
            map_binary(y[0].data, x[1].data, values, |q, b| -q / b);
        }
        Some(Ok(()))
    }
}

/// Addition of a fixed number.
///
/// # Rules
/// - evaluate: `y = x + c`
/// - jvp: `y_dot = x_dot`
/// - vjp: `x_bar = y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Shift {
    /// The number added.
    pub offset: f64,
}

impl Op for Shift {
    fn name(&self) -> &'static str {
        "shift"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let c = self.offset;
        map_unary(x[0].data, y[0].data, |a| a + c);
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[0]])
    }
    fn vjp(&self, _: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![if wanted[0] { y_bar[0] } else { None }])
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
    fn describe(&self) -> String {
        format!("{}", self.offset)
    }
}

/// Sum of an array and a smaller one repeated along the leading axes (a bias added to every
/// row: `b`'s shape is a trailing part of `a`'s), without materialising the repetition.
///
/// # Rules
/// - evaluate: `y[..., k] = a[..., k] + b[k]`
/// - jvp: `y_dot = a_dot + tile(b_dot)`
/// - vjp: `a_bar = y_bar`, `b_bar = sum_to(y_bar, shape(b))`
#[derive(Debug, Clone, PartialEq)]
pub struct TiledAdd;

impl Op for TiledAdd {
    fn name(&self) -> &'static str {
        "tiled_add"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [a, b] = arity::<2>(self, inputs)?;
        if !a.ends_with(b) || b.size() == 0 {
            return Err(ShapeError::new(format!("{b} is not a trailing part of {a}")));
        }
        Ok(vec![a.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        tiled_add(x[0].data, x[1].data, y[0].data);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![match (x_dot[0], x_dot[1]) {
            (None, None) => None,
            (Some(a), None) => Some(a),
            (a, Some(b)) => {
                let a = match a {
                    Some(a) => a,
                    None => anguilla_graph::zeros(g, at.input_shape(0).clone()),
                };
                Some(g.apply1(TiledAdd, &[a, b])?)
            }
        }])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let b_bar = if wanted[1] { Some(crate::sum_to(g, yb, at.input_shape(1).clone())?) } else { None };
        Ok(vec![wanted[0].then_some(yb), b_bar])
    }
    fn dependence(&self, _: usize, input: usize, inputs: &[Shape]) -> Dependence {
        let n = inputs[0].size();
        if input == 0 {
            return Dependence::Diagonal;
        }
        let m = inputs[1].size();
        Dependence::Pattern { row_starts: (0..=n).collect(), cols: (0..n).map(|k| k % m).collect() }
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

/// Tile length (in `f64`s) up to which a short bias is repeated into a longer one on the
/// stack, so the inner loop is long enough to vectorise (a 3×3 bias has 9 elements).
const TILE: usize = 64;

/// `y[i·n + k] = a[i·n + k] + b[k]` with `n = b.len()`, `a.len()` a multiple of `n`.
fn tiled_add(a: &[f64], b: &[f64], y: &mut [f64]) {
    let n = b.len();
    if n >= TILE {
        for (o, a) in y.chunks_exact_mut(n).zip(a.chunks_exact(n)) {
            for ((o, a), b) in o.iter_mut().zip(a).zip(b) {
                *o = a + b;
            }
        }
        return;
    }
    // The bias repeated to the longest whole number of copies that fits a tile.
    let mut tile = [0.0; TILE];
    let len = n * (TILE / n);
    for (t, &v) in tile[..len].iter_mut().zip(b.iter().cycle()) {
        *t = v;
    }
    let tile = &tile[..len];
    let (ys, as_) = (y.chunks_exact_mut(len), a.chunks_exact(len));
    let split = ys.len() * len;
    for (o, a) in ys.zip(as_) {
        for ((o, a), b) in o.iter_mut().zip(a).zip(tile) {
            *o = a + b;
        }
    }
    // What is left is a whole number of copies of `b`, fewer than fit a tile.
    for ((o, a), b) in y[split..].iter_mut().zip(&a[split..]).zip(tile) {
        *o = a + b;
    }
}

/// Adds `y = a + b`, broadcasting numpy-style; adding a constant scalar becomes a [`Shift`].
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn add(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    if let Some(c) = scalar_constant(g, b).filter(|_| g.shape(b).rank() <= g.shape(a).rank()) {
        return shift(g, a, c);
    }
    if let Some(c) = scalar_constant(g, a).filter(|_| g.shape(a).rank() <= g.shape(b).rank()) {
        return shift(g, b, c);
    }
    let (sa, sb) = (g.shape(a).clone(), g.shape(b).clone());
    if sa.ends_with(&sb) && sb.size() < sa.size() && sb.size() > 0 {
        return g.apply1(TiledAdd, &[a, b]);
    }
    if sb.ends_with(&sa) && sa.size() < sb.size() && sa.size() > 0 {
        return g.apply1(TiledAdd, &[b, a]);
    }
    let (a, b) = broadcast_pair(g, "add", a, b)?;
    anguilla_graph::add(g, a, b)
}

/// Adds `y = a − b`, broadcasting numpy-style.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn sub(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    if let Some(c) = scalar_constant(g, b).filter(|_| g.shape(b).rank() <= g.shape(a).rank()) {
        return shift(g, a, -c);
    }
    let (a, b) = broadcast_pair(g, "sub", a, b)?;
    g.apply1(Sub, &[a, b])
}

/// Adds `y = a · b`, broadcasting numpy-style; a constant scalar factor becomes a scale.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn mul(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    if let Some(c) = scalar_constant(g, b).filter(|_| g.shape(b).rank() <= g.shape(a).rank()) {
        return anguilla_graph::scale(g, a, c);
    }
    if let Some(c) = scalar_constant(g, a).filter(|_| g.shape(a).rank() <= g.shape(b).rank()) {
        return anguilla_graph::scale(g, b, c);
    }
    let (a, b) = broadcast_pair(g, "mul", a, b)?;
    g.apply1(Mul, &[a, b])
}

/// Adds `y = a / b`, broadcasting numpy-style; dividing by a nonzero constant scalar becomes a
/// scale.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn div(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    if let Some(c) = scalar_constant(g, b).filter(|&c| c != 0.0 && g.shape(b).rank() <= g.shape(a).rank()) {
        return anguilla_graph::scale(g, a, 1.0 / c);
    }
    let (a, b) = broadcast_pair(g, "div", a, b)?;
    g.apply1(Div, &[a, b])
}

/// Adds `y = −x`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn neg(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    anguilla_graph::scale(g, x, -1.0)
}

/// Adds `y = x + offset`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn shift(g: &mut Graph, x: VarId, offset: f64) -> Result<VarId, GraphError> {
    g.apply1(Shift { offset }, &[x])
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::Array;
    use anguilla_graph::testing::{Tol, check_op, random_values};

    fn arr(shape: &[usize], seed: u64) -> Array {
        let n = shape.iter().product();
        Array::new(shape, random_values(n, seed))
    }

    #[test]
    fn arithmetic_ops_pass_check_op() {
        for shape in [&[][..], &[3], &[2, 3]] {
            check_op(Sub, &[arr(shape, 1), arr(shape, 2)], Tol::default()).unwrap();
            check_op(Mul, &[arr(shape, 3), arr(shape, 4)], Tol::default()).unwrap();
            let mut d = arr(shape, 6);
            d.data.iter_mut().for_each(|v| *v += 2.0);
            check_op(Div, &[arr(shape, 5), d], Tol::default()).unwrap();
            check_op(Shift { offset: 0.5 }, &[arr(shape, 7)], Tol::default()).unwrap();
            let mut big = vec![2];
            big.extend_from_slice(shape);
            check_op(TiledAdd, &[arr(&big, 8), arr(shape, 9)], Tol::default()).unwrap();
        }
    }

    #[test]
    fn tiled_add_matches_the_plain_loop_for_every_bias_length() {
        for n in [1, 2, 3, 7, 9, 21, 63, 64, 65, 130] {
            for rows in [1, 2, 5, 8, 13, 100] {
                let a = random_values(n * rows, (n * 1000 + rows) as u64);
                let b = random_values(n, n as u64);
                let mut y = vec![f64::NAN; a.len()];
                tiled_add(&a, &b, &mut y);
                for (k, (got, a)) in y.iter().zip(&a).enumerate() {
                    assert_eq!(got.to_bits(), (a + b[k % n]).to_bits(), "bias {n}, rows {rows}, element {k}");
                }
            }
        }
    }

    #[test]
    fn division_by_zero_is_a_domain_error() {
        let mut g = Graph::new();
        let a = g.input_with("a", Array::vector(vec![1.0, 2.0]));
        let b = g.input_with("b", Array::vector(vec![1.0, 0.0]));
        let y = div(&mut g, a, b).unwrap();
        let mut p = anguilla_graph::Program::compile(&g, &[y]).unwrap();
        let e = p.run().unwrap_err();
        assert!(e.to_string().starts_with("div (op0, built at"), "{e}");
        assert!(e.to_string().contains("divisor[1] = 0"), "{e}");
    }

    #[test]
    fn builders_broadcast_and_fold_constant_scalars() {
        let mut g = Graph::new();
        let x = g.input("x", [2, 3]);
        let r = g.input("r", [3]);
        let two = g.scalar(2.0);
        let y = mul(&mut g, x, two).unwrap();
        assert_eq!(g.op(g.producer(y).unwrap().0).name(), "scale");
        let z = sub(&mut g, x, r).unwrap();
        assert_eq!(g.shape(z).dims(), &[2, 3]);
        let bad = g.input("bad", [4]);
        let e = add(&mut g, x, bad).unwrap_err();
        assert!(e.to_string().contains("shapes (2, 3) and (4,) do not broadcast"), "{e}");
    }
}
