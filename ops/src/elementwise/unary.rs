//! Elementwise functions of one array: exp, log, sqrt, trigonometric and hyperbolic functions,
//! abs and its sign, and powers with a fixed exponent.

use super::arith::{Mul, mul, neg, shift};
use crate::kernel::map_unary;
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity, scale,
};

/// The shared shape of an elementwise unary op: output like input, diagonal dependence, and
/// rules `y_dot = f'(x) · x_dot`, `x_bar = f'(x) · y_bar` with `f'` built by `derivative`.
macro_rules! unary_op {
    (
        $(#[$meta:meta])*
        $name:ident, $label:literal, $builder:ident,
        eval: |$x:ident| $eval:expr,
        domain: |$dx:ident| $domain:expr, $why:literal,
        slope: |$sx:ident, $sy:ident| $slope:expr,
        derivative: |$g:ident, $at_x:ident, $at_y:ident| $deriv:expr $(,)?
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name;

        impl $name {
            /// The local derivative `f'(x)` as graph nodes (used by both rules).
            fn slope_var(&self, $g: &mut Graph, at: &Site) -> Result<VarId, GraphError> {
                let ($at_x, $at_y) = (at.input(0), at.output(0));
                let _ = (&$g, $at_x, $at_y);
                $deriv
            }
        }

        impl Op for $name {
            fn name(&self) -> &'static str {
                $label
            }
            fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
                let [x] = arity::<1>(self, inputs)?;
                Ok(vec![x.clone()])
            }
            fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
                // One pass: evaluate everywhere while noting whether every input is inside the
                // domain (NaN is not: the test is written so that it fails), and look for the
                // first one outside only to report it.
                let mut inside = true;
                for (o, &v) in y[0].data.iter_mut().zip(x[0].data) {
                    let $dx = v;
                    inside &= $domain;
                    let $x = v;
                    *o = $eval;
                }
                if !inside {
                    #[allow(clippy::neg_cmp_op_on_partial_ord)]
                    let k = x[0].data.iter().position(|&$dx| !($domain)).expect("some input is outside the domain");
                    return Err(EvalError::domain(format!("x[{k}] = {} is outside the domain ({})", x[0].data[k], $why)));
                }
                Ok(())
            }
            fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
                let Some(t) = x_dot[0] else { return Ok(vec![None]) };
                let d = self.slope_var(g, at)?;
                Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
            }
            fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
                let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
                let d = self.slope_var(g, at)?;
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
                y: &[ArrayRef<'_>],
                values: &mut [f64],
            ) -> Option<Result<(), EvalError>> {
                for ((v, &$sx), &$sy) in values.iter_mut().zip(x[0].data).zip(y[0].data) {
                    *v = $slope;
                }
                Some(Ok(()))
            }
        }

        #[doc = concat!("Adds `y = ", $label, "(x)` elementwise.")]
        ///
        /// # Errors
        /// [`GraphError::UnknownVar`] for an id from another graph.
        #[track_caller]
        pub fn $builder(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
            g.apply1($name, &[x])
        }
    };
}

unary_op! {
    /// Elementwise exponential.
    ///
    /// # Rules
    /// - evaluate: `y = eˣ`
    /// - jvp: `y_dot = y · x_dot`;  vjp: `x_bar = y · y_bar`
    Exp, "exp", exp,
    eval: |x| x.exp(),
    domain: |_x| true, "all reals",
    slope: |_x, y| y,
    derivative: |g, x, y| Ok(y),
}

unary_op! {
    /// Elementwise natural logarithm; refuses `x ≤ 0`.
    ///
    /// # Rules
    /// - evaluate: `y = ln x`
    /// - jvp: `y_dot = x_dot / x`;  vjp: `x_bar = y_bar / x`
    Log, "log", log,
    eval: |x| x.ln(),
    domain: |x| x > 0.0, "x > 0",
    slope: |x, _y| 1.0 / x,
    derivative: |g, x, y| reciprocal(g, x),
}

unary_op! {
    /// Elementwise square root; refuses `x < 0`.
    ///
    /// # Rules
    /// - evaluate: `y = √x`
    /// - jvp: `y_dot = x_dot / (2y)`;  vjp: `x_bar = y_bar / (2y)`
    Sqrt, "sqrt", sqrt,
    eval: |x| x.sqrt(),
    domain: |x| x >= 0.0, "x ≥ 0",
    slope: |_x, y| 0.5 / y,
    derivative: |g, x, y| { let r = reciprocal(g, y)?; scale(g, r, 0.5) },
}

unary_op! {
    /// Elementwise sine.
    ///
    /// # Rules
    /// - evaluate: `y = sin x`
    /// - jvp: `y_dot = cos(x) · x_dot`;  vjp: `x_bar = cos(x) · y_bar`
    Sin, "sin", sin,
    eval: |x| x.sin(),
    domain: |_x| true, "all reals",
    slope: |x, _y| x.cos(),
    derivative: |g, x, y| cos(g, x),
}

unary_op! {
    /// Elementwise cosine.
    ///
    /// # Rules
    /// - evaluate: `y = cos x`
    /// - jvp: `y_dot = −sin(x) · x_dot`;  vjp: `x_bar = −sin(x) · y_bar`
    Cos, "cos", cos,
    eval: |x| x.cos(),
    domain: |_x| true, "all reals",
    slope: |x, _y| -x.sin(),
    derivative: |g, x, y| { let s = sin(g, x)?; neg(g, s) },
}

unary_op! {
    /// Elementwise tangent.
    ///
    /// # Rules
    /// - evaluate: `y = tan x`
    /// - jvp: `y_dot = (1 + y²) · x_dot`;  vjp: `x_bar = (1 + y²) · y_bar`
    Tan, "tan", tan,
    eval: |x| x.tan(),
    domain: |x| x.cos() != 0.0, "cos x ≠ 0",
    slope: |_x, y| 1.0 + y * y,
    derivative: |g, x, y| { let y2 = mul(g, y, y)?; shift(g, y2, 1.0) },
}

unary_op! {
    /// Elementwise hyperbolic tangent.
    ///
    /// # Rules
    /// - evaluate: `y = tanh x`
    /// - jvp: `y_dot = (1 − y²) · x_dot`;  vjp: `x_bar = (1 − y²) · y_bar`
    Tanh, "tanh", tanh,
    eval: |x| x.tanh(),
    domain: |_x| true, "all reals",
    slope: |_x, y| 1.0 - y * y,
    derivative: |g, x, y| { let y2 = mul(g, y, y)?; let m = neg(g, y2)?; shift(g, m, 1.0) },
}

unary_op! {
    /// Elementwise arctangent.
    ///
    /// # Rules
    /// - evaluate: `y = atan x`
    /// - jvp: `y_dot = x_dot / (1 + x²)`;  vjp: `x_bar = y_bar / (1 + x²)`
    Atan, "atan", atan,
    eval: |x| x.atan(),
    domain: |_x| true, "all reals",
    slope: |x, _y| 1.0 / (1.0 + x * x),
    derivative: |g, x, y| { let x2 = mul(g, x, x)?; let d = shift(g, x2, 1.0)?; reciprocal(g, d) },
}

unary_op! {
    /// Elementwise absolute value. Its derivative at exactly 0 is undefined and evaluates to
    /// NaN (no silent choice of a subgradient); use `smooth_abs`-style smoothing explicitly.
    ///
    /// # Rules
    /// - evaluate: `y = |x|`
    /// - jvp: `y_dot = sign(x) · x_dot`;  vjp: `x_bar = sign(x) · y_bar`
    Abs, "abs", abs,
    eval: |x| x.abs(),
    domain: |_x| true, "all reals",
    slope: |x, _y| strict_sign(x),
    derivative: |g, x, y| sign(g, x),
}

fn strict_sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        f64::NAN
    }
}

/// Elementwise sign, NaN at 0 (where |x| has no derivative) and for NaN input.
///
/// # Rules
/// - evaluate: `y = sign(x)`
/// - jvp, vjp: zero (piecewise constant)
#[derive(Debug, Clone, PartialEq)]
pub struct Sign;

impl Op for Sign {
    fn name(&self) -> &'static str {
        "sign"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        map_unary(x[0].data, y[0].data, strict_sign);
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![None])
    }
    fn vjp(&self, _: &mut Graph, _: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![None])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Independent
    }
}

/// Adds `y = sign(x)` (NaN at 0).
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn sign(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    g.apply1(Sign, &[x])
}

/// Elementwise power with a fixed integer exponent (valid for negative bases).
///
/// # Rules
/// - evaluate: `y = xⁿ`
/// - jvp: `y_dot = n·xⁿ⁻¹ · x_dot`;  vjp: `x_bar = n·xⁿ⁻¹ · y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct PowI {
    /// The exponent.
    pub exponent: i32,
}

impl PowI {
    fn slope_var(&self, g: &mut Graph, at: &Site) -> Result<Option<VarId>, GraphError> {
        let n = self.exponent;
        if n == 0 {
            return Ok(None);
        }
        if n == 1 {
            let one = g.scalar(1.0);
            let shape = at.input_shape(0).clone();
            return Ok(Some(crate::broadcast::broadcast_to(g, one, shape)?));
        }
        let p = powi(g, at.input(0), n - 1)?;
        Ok(Some(scale(g, p, n as f64)?))
    }
}

impl Op for PowI {
    fn name(&self) -> &'static str {
        "powi"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let n = self.exponent;
        if let Some(k) = x[0].data.iter().position(|&v| n < 0 && v == 0.0) {
            return Err(EvalError::domain(format!("x[{k}] = 0 raised to the negative power {n}")));
        }
        // Small exponents as the products `powi` itself forms (binary powering from 1:
        // x⁻¹ = 1/x, x¹ = x, x⁰ = 1, x² = x·x, x³ = x·x²), so results are identical, but the
        // loops vectorise instead of calling the runtime's powi for every element.
        match n {
            -2 => map_unary(x[0].data, y[0].data, |v| 1.0 / (v * v)),
            -1 => map_unary(x[0].data, y[0].data, |v| 1.0 / v),
            0 => y[0].data.fill(1.0),
            1 => y[0].data.copy_from_slice(x[0].data),
            2 => map_unary(x[0].data, y[0].data, |v| v * v),
            3 => map_unary(x[0].data, y[0].data, |v| v * v * v),
            _ => map_unary(x[0].data, y[0].data, |v| v.powi(n)),
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), Some(d)) = (x_dot[0], self.slope_var(g, at)?) else { return Ok(vec![None]) };
        Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let Some(d) = self.slope_var(g, at)? else { return Ok(vec![None]) };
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
        let n = self.exponent;
        map_unary(x[0].data, values, |v| if n == 0 { 0.0 } else { n as f64 * v.powi(n - 1) });
        Some(Ok(()))
    }
    fn describe(&self) -> String {
        self.exponent.to_string()
    }
}

/// Adds `y = xⁿ` for a fixed integer `n`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn powi(g: &mut Graph, x: VarId, exponent: i32) -> Result<VarId, GraphError> {
    g.apply1(PowI { exponent }, &[x])
}

/// Elementwise power with a fixed real exponent; refuses negative bases (and 0 for a negative
/// exponent).
///
/// # Rules
/// - evaluate: `y = xᵖ`
/// - jvp: `y_dot = p·xᵖ⁻¹ · x_dot`;  vjp: `x_bar = p·xᵖ⁻¹ · y_bar`
#[derive(Debug, Clone, PartialEq)]
pub struct PowF {
    /// The exponent.
    pub exponent: f64,
}

impl Op for PowF {
    fn name(&self) -> &'static str {
        "powf"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [x] = arity::<1>(self, inputs)?;
        Ok(vec![x.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let p = self.exponent;
        if let Some(k) = x[0].data.iter().position(|&v| v < 0.0 || (v == 0.0 && p < 0.0)) {
            return Err(EvalError::domain(format!(
                "x[{k}] = {} raised to the non-integer power {p} (needs x > 0)",
                x[0].data[k]
            )));
        }
        map_unary(x[0].data, y[0].data, |v| v.powf(p));
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = x_dot[0] else { return Ok(vec![None]) };
        let p = powf(g, at.input(0), self.exponent - 1.0)?;
        let d = scale(g, p, self.exponent)?;
        Ok(vec![Some(g.apply1(Mul, &[d, t])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(t), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let p = powf(g, at.input(0), self.exponent - 1.0)?;
        let d = scale(g, p, self.exponent)?;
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
        let p = self.exponent;
        map_unary(x[0].data, values, |v| p * v.powf(p - 1.0));
        Some(Ok(()))
    }
    fn describe(&self) -> String {
        self.exponent.to_string()
    }
}

/// Adds `y = xᵖ` for a fixed real `p`; integer `p` becomes [`PowI`] (valid for negative `x`).
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn powf(g: &mut Graph, x: VarId, exponent: f64) -> Result<VarId, GraphError> {
    if exponent.fract() == 0.0 && exponent.abs() <= i32::MAX as f64 {
        return powi(g, x, exponent as i32);
    }
    g.apply1(PowF { exponent }, &[x])
}

/// Adds `y = 1 / x`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn reciprocal(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    powi(g, x, -1)
}

/// Adds `y = x²`.
///
/// # Errors
/// [`GraphError::UnknownVar`] for an id from another graph.
#[track_caller]
pub fn square(g: &mut Graph, x: VarId) -> Result<VarId, GraphError> {
    powi(g, x, 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::Array;
    use anguilla_graph::testing::{Tol, check_op, random_values};

    fn arr(shape: &[usize], seed: u64, offset: f64) -> Array {
        let n = shape.iter().product();
        Array::new(shape, random_values(n, seed).into_iter().map(|v| v + offset).collect())
    }

    #[test]
    fn unary_ops_pass_check_op() {
        for (k, shape) in [&[][..], &[4], &[2, 3]].into_iter().enumerate() {
            let s = k as u64 * 10;
            check_op(Exp, &[arr(shape, s + 1, 0.0)], Tol::default()).unwrap();
            check_op(Log, &[arr(shape, s + 2, 2.0)], Tol::default()).unwrap();
            check_op(Sqrt, &[arr(shape, s + 3, 2.0)], Tol::default()).unwrap();
            check_op(Sin, &[arr(shape, s + 4, 0.0)], Tol::default()).unwrap();
            check_op(Cos, &[arr(shape, s + 5, 0.0)], Tol::default()).unwrap();
            check_op(Tan, &[arr(shape, s + 6, 0.0)], Tol::default()).unwrap();
            check_op(Tanh, &[arr(shape, s + 7, 0.0)], Tol::default()).unwrap();
            check_op(Atan, &[arr(shape, s + 8, 0.0)], Tol::default()).unwrap();
            check_op(Abs, &[arr(shape, s + 9, 3.0)], Tol::default()).unwrap();
            check_op(PowI { exponent: 3 }, &[arr(shape, s + 10, 0.0)], Tol::default()).unwrap();
            check_op(PowI { exponent: -2 }, &[arr(shape, s + 11, 3.0)], Tol::default()).unwrap();
            check_op(PowF { exponent: 1.7 }, &[arr(shape, s + 12, 2.0)], Tol::default()).unwrap();
        }
    }

    #[test]
    fn domain_errors_name_the_element() {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::vector(vec![1.0, -2.0]));
        let y = log(&mut g, x).unwrap();
        let mut p = anguilla_graph::Program::compile(&g, &[y]).unwrap();
        let e = p.run().unwrap_err().to_string();
        assert!(e.contains("log (op0") && e.contains("x[1] = -2 is outside the domain (x > 0)"), "{e}");
    }

    #[test]
    fn small_integer_powers_are_bitwise_the_runtime_powi() {
        let mut x = random_values(64, 3).into_iter().map(|v| 40.0 * v).collect::<Vec<f64>>();
        x.extend([-0.0, 1.0, -1.0, f64::MIN_POSITIVE / 8.0, 1e300, -1e-300, f64::INFINITY, f64::NEG_INFINITY]);
        for exponent in -2..=3 {
            let values: Vec<f64> = x.iter().copied().filter(|&v| exponent >= 0 || v != 0.0).collect();
            let mut y = vec![f64::NAN; values.len()];
            let settings = anguilla_graph::RunSettings::default();
            let shape = Shape::from(&[values.len()][..]);
            let xs = [ArrayRef { data: &values, shape: &shape }];
            let mut ys = [ArrayMut { data: &mut y, shape: &shape }];
            PowI { exponent }.evaluate(&xs, &mut ys, &mut EvalCtx::detached(&settings, &mut [])).unwrap();
            let n = std::hint::black_box(exponent);
            for (v, got) in values.iter().zip(&y) {
                assert_eq!(got.to_bits(), v.powi(n).to_bits(), "{v}^{exponent}: {got} vs {}", v.powi(n));
            }
        }
    }

    #[test]
    fn abs_has_no_derivative_at_zero() {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::scalar(0.0));
        let y = abs(&mut g, x).unwrap();
        let d = anguilla_graph::derivative(&mut g, y, &[x]).unwrap();
        let mut p = anguilla_graph::Program::compile(&g, &[d[0]]).unwrap();
        let e = p.run().unwrap_err().to_string();
        assert!(e.contains("in the derivative of abs"), "{e}");
    }
}
