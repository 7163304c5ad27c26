//! Elementwise functions of two arrays and smooth approximations: `pow`, `atan2`, `softplus`,
//! `sigmoid`, and `smooth_max`/`smooth_min` with an explicit smoothing parameter.

use super::arith::{Mul, div, mul, neg, sub};
use super::unary::{log, square};
use crate::broadcast::broadcast_pair;
use crate::kernel::{map_binary, map_unary};
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    add, add_tangents, arity, same_shapes,
};

/// Elementwise power of two arrays; refuses negative bases (use an integer exponent, which
/// becomes `powi`, for those).
///
/// # Rules
/// - evaluate: `y = aᵇ`
/// - jvp: `y_dot = b·aᵇ⁻¹ · a_dot + y·ln(a) · b_dot`
/// - vjp: `a_bar = b·aᵇ⁻¹ · y_bar`, `b_bar = y·ln(a) · y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Pow;

impl Pow {
    fn d_base(g: &mut Graph, at: &Site) -> Result<VarId, GraphError> {
        let (a, b) = (at.input(0), at.input(1));
        let bm1 = crate::shift(g, b, -1.0)?;
        let p = g.apply1(Pow, &[a, bm1])?;
        g.apply1(Mul, &[b, p])
    }
    fn d_exponent(g: &mut Graph, at: &Site) -> Result<VarId, GraphError> {
        let l = log(g, at.input(0))?;
        g.apply1(Mul, &[at.output(0), l])
    }
}

impl Op for Pow {
    fn name(&self) -> &'static str {
        "pow"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<2>(self, inputs)?;
        Ok(vec![same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        if let Some(k) = x[0].data.iter().position(|&a| a <= 0.0) {
            return Err(EvalError::domain(format!(
                "base[{k}] = {} must be positive for a variable exponent",
                x[0].data[k]
            )));
        }
        map_binary(x[0].data, x[1].data, y[0].data, f64::powf);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let ta = match x_dot[0] {
            Some(t) => {
                let d = Self::d_base(g, at)?;
                Some(g.apply1(Mul, &[d, t])?)
            }
            None => None,
        };
        let tb = match x_dot[1] {
            Some(t) => {
                let d = Self::d_exponent(g, at)?;
                Some(g.apply1(Mul, &[d, t])?)
            }
            None => None,
        };
        Ok(vec![add_tangents(g, ta, tb)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let a_bar = if wanted[0] {
            let d = Self::d_base(g, at)?;
            Some(g.apply1(Mul, &[d, yb])?)
        } else {
            None
        };
        let b_bar = if wanted[1] {
            let d = Self::d_exponent(g, at)?;
            Some(g.apply1(Mul, &[d, yb])?)
        } else {
            None
        };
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
        y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        if input == 0 {
            map_binary(x[0].data, x[1].data, values, |a, b| b * a.powf(b - 1.0));
        } else {
            map_binary(x[0].data, y[0].data, values, |a, p| p * a.ln());
        }
        Some(Ok(()))
    }
}

/// Adds `y = aᵇ` elementwise with broadcasting; a constant exponent becomes `powf`/`powi`.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn pow(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    let rank_fits = g.shape(b).rank() <= g.shape(a).rank();
    if let Some(c) = g.constant_value(b).filter(|c| c.len() == 1 && rank_fits).map(|c| c.data[0]) {
        return super::unary::powf(g, a, c);
    }
    let (a, b) = broadcast_pair(g, "pow", a, b)?;
    g.apply1(Pow, &[a, b])
}

/// Elementwise two-argument arctangent `atan2(y, x)` (the angle of the point (x, y)).
///
/// # Rules
/// - evaluate: `θ = atan2(y, x)`
/// - jvp: `θ_dot = (x·y_dot − y·x_dot) / (x² + y²)`
/// - vjp: `y_bar = x/(x²+y²) · θ_bar`, `x_bar = −y/(x²+y²) · θ_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Atan2;

impl Atan2 {
    fn partials(g: &mut Graph, at: &Site) -> Result<(VarId, VarId), GraphError> {
        let (y, x) = (at.input(0), at.input(1));
        let y2 = square(g, y)?;
        let x2 = square(g, x)?;
        let r2 = add(g, x2, y2)?;
        let dy = div(g, x, r2)?;
        let ny = neg(g, y)?;
        let dx = div(g, ny, r2)?;
        Ok((dy, dx))
    }
}

impl Op for Atan2 {
    fn name(&self) -> &'static str {
        "atan2"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        arity::<2>(self, inputs)?;
        Ok(vec![same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        map_binary(x[0].data, x[1].data, y[0].data, f64::atan2);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let (dy, dx) = Self::partials(g, at)?;
        let ty = x_dot[0].map(|t| g.apply1(Mul, &[dy, t])).transpose()?;
        let tx = x_dot[1].map(|t| g.apply1(Mul, &[dx, t])).transpose()?;
        Ok(vec![add_tangents(g, ty, tx)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(tb) = y_bar[0] else { return Ok(vec![None, None]) };
        let (dy, dx) = Self::partials(g, at)?;
        let yb = if wanted[0] { Some(g.apply1(Mul, &[dy, tb])?) } else { None };
        let xb = if wanted[1] { Some(g.apply1(Mul, &[dx, tb])?) } else { None };
        Ok(vec![yb, xb])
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
        if input == 0 {
            map_binary(x[0].data, x[1].data, values, |y, x| x / (x * x + y * y));
        } else {
            map_binary(x[0].data, x[1].data, values, |y, x| -y / (x * x + y * y));
        }
        Some(Ok(()))
    }
}

/// Adds `θ = atan2(y, x)` elementwise with broadcasting.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn atan2(g: &mut Graph, y: VarId, x: VarId) -> Result<VarId, GraphError> {
    let (y, x) = broadcast_pair(g, "atan2", y, x)?;
    g.apply1(Atan2, &[y, x])
}

/// The logistic function `1 / (1 + e⁻ˣ)`, evaluated without overflow.
///
/// # Rules
/// - evaluate: `s = σ(x)`
/// - jvp: `s_dot = s(1 − s) · x_dot`;  vjp: `x_bar = s(1 − s) · s_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Sigmoid;

fn sigmoid_value(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

impl Sigmoid {
    fn slope(g: &mut Graph, at: &Site) -> Result<VarId, GraphError> {
        let s = at.output(0);
        let one_minus = {
            let m = neg(g, s)?;
            crate::shift(g, m, 1.0)?
        };
        g.apply1(Mul, &[s, one_minus])
    }
}

impl Op for Sigmoid {
    fn name(&self) -> &'static str {
        "sigmoid"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        map_unary(x[0].data, y[0].data, sigmoid_value);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = x_dot[0] else { return Ok(vec![None]) };
        let d = Self::slope(g, at)?;
        Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let d = Self::slope(g, at)?;
        Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        map_unary(y[0].data, values, |s| s * (1.0 - s));
        Some(Ok(()))
    }
}

/// Adds `s = 1 / (1 + e⁻ˣ)`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn sigmoid(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    g.apply1(Sigmoid, &[x])
}

/// The softplus function `ln(1 + eˣ)`, evaluated without overflow.
///
/// # Rules
/// - evaluate: `y = ln(1 + eˣ) = max(x, 0) + ln(1 + e^{−|x|})`
/// - jvp: `y_dot = σ(x) · x_dot`;  vjp: `x_bar = σ(x) · y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct Softplus;

impl Op for Softplus {
    fn name(&self) -> &'static str {
        "softplus"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        map_unary(x[0].data, y[0].data, |v| v.max(0.0) + (-v.abs()).exp().ln_1p());
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = x_dot[0] else { return Ok(vec![None]) };
        let d = sigmoid(g, at.input(0))?;
        Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let d = sigmoid(g, at.input(0))?;
        Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        map_unary(x[0].data, values, sigmoid_value);
        Some(Ok(()))
    }
}

/// Adds `y = ln(1 + eˣ)`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn softplus(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    g.apply1(Softplus, &[x])
}

/// Adds the smooth maximum `(1/k)·ln(e^{ka} + e^{kb}) = a + softplus(k(b − a))/k`
/// (log-sum-exp with sharpness `k > 0`; exceeds `max(a, b)` by at most `ln 2 / k`).
///
/// Smoothing is never implicit: `k` is an argument (a constant or any variable).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn smooth_max(g: &mut Graph, a: VarId, b: VarId, k: VarId) -> Result<VarId, GraphError> {
    let d = sub(g, b, a)?;
    let kd = mul(g, k, d)?;
    let sp = softplus(g, kd)?;
    let sk = div(g, sp, k)?;
    crate::add(g, a, sk)
}

/// Adds the smooth minimum `−smooth_max(−a, −b, k)`.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not broadcast.
#[track_caller]
pub fn smooth_min(g: &mut Graph, a: VarId, b: VarId, k: VarId) -> Result<VarId, GraphError> {
    let na = neg(g, a)?;
    let nb = neg(g, b)?;
    let m = smooth_max(g, na, nb, k)?;
    neg(g, m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, CheckOptions, Program, check_derivatives};

    fn arr(shape: &[usize], seed: u64, offset: f64) -> Array {
        let n = shape.iter().product();
        Array::new(shape, random_values(n, seed).into_iter().map(|v| v + offset).collect())
    }

    #[test]
    fn binary_special_ops_pass_check_op() {
        for (k, shape) in [&[][..], &[5], &[2, 2]].into_iter().enumerate() {
            let s = 100 + 10 * k as u64;
            check_op(Pow, &[arr(shape, s, 2.0), arr(shape, s + 1, 0.5)], Tol::default()).unwrap();
            check_op(Atan2, &[arr(shape, s + 2, 0.0), arr(shape, s + 3, 2.0)], Tol::default()).unwrap();
            check_op(Sigmoid, &[arr(shape, s + 4, 0.0)], Tol::default()).unwrap();
            check_op(Softplus, &[arr(shape, s + 5, 0.0)], Tol::default()).unwrap();
        }
    }

    #[test]
    fn smooth_max_is_explicit_and_differentiable() {
        let mut g = Graph::new();
        let a = g.input_with("a", Array::vector(vec![1.0, -2.0, 3.0]));
        let b = g.input_with("b", Array::vector(vec![1.5, -2.5, 2.6]));
        let k = g.input_with("k", Array::scalar(4.0));
        let m = smooth_max(&mut g, a, b, k).unwrap();
        let mut p = Program::compile(&g, &[m]).unwrap();
        p.run().unwrap();
        let v = p.get(m).unwrap();
        for (i, (x, y)) in [(1.0f64, 1.5f64), (-2.0, -2.5), (3.0, 2.6)].iter().enumerate() {
            let exact = ((4.0 * x).exp() + (4.0 * y).exp()).ln() / 4.0;
            assert!((v[i] - exact).abs() < 1e-14, "{} vs {exact}", v[i]);
            assert!(v[i] >= x.max(*y) && v[i] <= x.max(*y) + 2f64.ln() / 4.0);
        }
        let r = check_derivatives(&g, &[m], &[a, b, k], &[], &CheckOptions::default()).unwrap();
        assert!(r.passed, "{r}");
        let n = smooth_min(&mut g, a, b, k).unwrap();
        let r = check_derivatives(&g, &[n], &[a, b, k], &[], &CheckOptions::default()).unwrap();
        assert!(r.passed, "{r}");
    }
}
