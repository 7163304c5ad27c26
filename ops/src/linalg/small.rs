//! Batched 3×3 algebra over the last axes: determinant, cofactor matrix, inverse and cross
//! product, with rules closed under differentiation (the cofactor's derivative is its own
//! polarization, [`CofactorPair`]).

use super::einsum::einsum;
use super::products::batch_labels;
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    add_tangents, arity, scale,
};

fn check_mats(s: &Shape) -> Result<Shape, ShapeError> {
    let r = s.rank();
    if r < 2 || s[r - 2..] != [3, 3] {
        return Err(ShapeError::new(format!("expected matrices of shape (…, 3, 3), found {s}")));
    }
    Ok(Shape::from(&s[..r - 2]))
}

fn check_vecs(a: &Shape, b: &Shape) -> Result<(), ShapeError> {
    if a.rank() == 0 || a[a.rank() - 1] != 3 || a != b {
        return Err(ShapeError::new(format!("expected two arrays of one shape (…, 3): a is {a}, b is {b}")));
    }
    Ok(())
}

/// Output element `i` depends on the input elements `[i / per_out · per_in, …)` of its block.
fn block_pattern(n_out: usize, per_out: usize, per_in: usize) -> Dependence {
    let mut row_starts = Vec::with_capacity(n_out + 1);
    let mut cols = Vec::with_capacity(n_out * per_in);
    row_starts.push(0);
    for i in 0..n_out {
        let b = i / per_out;
        cols.extend(b * per_in..(b + 1) * per_in);
        row_starts.push(cols.len());
    }
    Dependence::Pattern { row_starts, cols }
}

#[inline(always)]
fn det(m: &[f64; 9]) -> f64 {
    m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6])
}

#[inline]
fn cross3(a: &[f64], b: &[f64], out: &mut [f64]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/// Cofactor matrix, row `i` = row `i+1` × row `i+2` (indices mod 3).
#[inline(always)]
fn cofactor(m: &[f64; 9], out: &mut [f64; 9]) {
    out[0] = m[4] * m[8] - m[5] * m[7];
    out[1] = m[5] * m[6] - m[3] * m[8];
    out[2] = m[3] * m[7] - m[4] * m[6];
    out[3] = m[7] * m[2] - m[8] * m[1];
    out[4] = m[8] * m[0] - m[6] * m[2];
    out[5] = m[6] * m[1] - m[7] * m[0];
    out[6] = m[1] * m[5] - m[2] * m[4];
    out[7] = m[2] * m[3] - m[0] * m[5];
    out[8] = m[0] * m[4] - m[1] * m[3];
}

/// `y[k] = det(F_k)` over fixed-size blocks (no index checks in the loop).
fn dets(f: &[f64], y: &mut [f64]) {
    for (o, m) in y.iter_mut().zip(f.as_chunks::<9>().0) {
        *o = det(m);
    }
}

/// `Y_k = cof(F_k)`.
fn cofactors(f: &[f64], y: &mut [f64]) {
    for (o, m) in y.as_chunks_mut::<9>().0.iter_mut().zip(f.as_chunks::<9>().0) {
        cofactor(m, o);
    }
}

/// `Y_k = s_k · cof(F_k)` in one pass.
fn scaled_cofactors(f: &[f64], s: &[f64], y: &mut [f64]) {
    for ((o, m), &s) in y.as_chunks_mut::<9>().0.iter_mut().zip(f.as_chunks::<9>().0).zip(s) {
        let mut c = [0.0; 9];
        cofactor(m, &mut c);
        for (o, c) in o.iter_mut().zip(c) {
            *o = c * s;
        }
    }
}

/// Determinant of each 3×3 matrix over the last two axes: (…, 3, 3) → (…).
///
/// # Rules
/// - evaluate: `y = det(F)` (cofactor expansion along the first row)
/// - jvp: `y_dot = Σ_ij cof(F)_ij · F_dot_ij`
/// - vjp: `F_bar = y_bar · cof(F)` (`cof(F) = det(F)·F⁻ᵀ`, defined for singular `F` too)
#[derive(Debug, Clone, PartialEq)]
pub struct Det3;

impl Op for Det3 {
    fn name(&self) -> &'static str {
        "det3"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [f] = arity::<1>(self, inputs)?;
        Ok(vec![check_mats(f)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        dets(x[0].data, y[0].data);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(f_dot) = x_dot[0] else { return Ok(vec![None]) };
        let c = cofactor3(g, at.input(0))?;
        let p = batch_labels(g, "det3", at.output_shape(0).rank())?;
        Ok(vec![Some(einsum(g, &format!("{p}ij,{p}ij->{p}"), &[c, f_dot])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(yb), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(scaled_cofactor3(g, at.input(0), yb)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        block_pattern(inputs[0].size() / 9, 1, 9)
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        for (v, m) in values.as_chunks_mut::<9>().0.iter_mut().zip(x[0].data.as_chunks::<9>().0) {
            cofactor(m, v);
        }
        Some(Ok(()))
    }
}

/// Cofactor matrix of each 3×3 matrix: `cof(F)_iJ = ½ ε_ijk ε_JLM F_jL F_kM`, row `i` being
/// row `i+1` × row `i+2` of `F`; equals `det(F)·F⁻ᵀ` where `F` is invertible.
///
/// # Rules
/// - evaluate: `Y = cof(F)`
/// - jvp: `Y_dot = cofactor_pair(F, F_dot)`
/// - vjp: `F_bar = cofactor_pair(Y_bar, F)`
#[derive(Debug, Clone, PartialEq)]
pub struct Cofactor3;

impl Op for Cofactor3 {
    fn name(&self) -> &'static str {
        "cofactor3"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [f] = arity::<1>(self, inputs)?;
        check_mats(f)?;
        Ok(vec![f.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        cofactors(x[0].data, y[0].data);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(f_dot) = x_dot[0] else { return Ok(vec![None]) };
        Ok(vec![Some(cofactor_pair(g, at.input(0), f_dot)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(yb), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        Ok(vec![Some(cofactor_pair(g, yb, at.input(0))?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        block_pattern(inputs[0].size(), 9, 9)
    }
}

/// Scaled cofactor matrices `Y = s · cof(F)` for `F` (…, 3, 3) and `s` (…): the reverse rule of
/// `det3` in one pass (no cofactor array is stored).
///
/// # Rules
/// - evaluate: `Y = s · cof(F)`
/// - jvp: `Y_dot = s_dot · cof(F) + s · P(F, F_dot)`
/// - vjp: `F_bar = P(s · Y_bar, F)`, `s_bar = Σ_ij cof(F)_ij · Y_bar_ij`
#[derive(Debug, Clone, PartialEq)]
pub struct ScaledCofactor3;

impl Op for ScaledCofactor3 {
    fn name(&self) -> &'static str {
        "scaled_cofactor3"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [f, s] = arity::<2>(self, inputs)?;
        let lead = check_mats(f)?;
        if &lead != s {
            return Err(ShapeError::new(format!("scale has shape {s}, the matrices are {f} (expected scale {lead})")));
        }
        Ok(vec![f.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        scaled_cofactors(x[0].data, x[1].data, y[0].data);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let (f, s) = (at.input(0), at.input(1));
        let p = batch_labels(g, "scaled_cofactor3", at.input_shape(1).rank())?;
        let from_f = match x_dot[0] {
            Some(fd) => {
                let pair = cofactor_pair(g, f, fd)?;
                Some(einsum(g, &format!("{p},{p}ij->{p}ij"), &[s, pair])?)
            }
            None => None,
        };
        let from_s = match x_dot[1] {
            Some(sd) => Some(scaled_cofactor3(g, f, sd)?),
            None => None,
        };
        Ok(vec![add_tangents(g, from_f, from_s)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let (f, s) = (at.input(0), at.input(1));
        let p = batch_labels(g, "scaled_cofactor3", at.input_shape(1).rank())?;
        let f_bar = if wanted[0] {
            let scaled = einsum(g, &format!("{p},{p}ij->{p}ij"), &[s, yb])?;
            Some(cofactor_pair(g, scaled, f)?)
        } else {
            None
        };
        let s_bar = if wanted[1] {
            let c = cofactor3(g, f)?;
            Some(einsum(g, &format!("{p}ij,{p}ij->{p}"), &[c, yb])?)
        } else {
            None
        };
        Ok(vec![f_bar, s_bar])
    }
    fn dependence(&self, _: usize, input: usize, inputs: &[Shape]) -> Dependence {
        let n = inputs[0].size();
        if input == 0 { block_pattern(n, 9, 9) } else { block_pattern(n, 9, 1) }
    }
}

/// The polarization of the cofactor, a symmetric bilinear form of two batches of 3×3 matrices:
/// `P(F, G)_iJ = ε_ijk ε_JLM F_jL G_kM`, row `i` = `f_{i+1} × g_{i+2} + g_{i+1} × f_{i+2}`, so
/// `P(F, F) = 2·cof(F)` and `d cof(F)[F_dot] = P(F, F_dot)`.
///
/// # Rules
/// - evaluate: `Y = P(F, G)`
/// - jvp: `Y_dot = P(F_dot, G) + P(F, G_dot)`
/// - vjp: `F_bar = P(Y_bar, G)`, `G_bar = P(Y_bar, F)` (the ε symmetries make `P` its own adjoint)
#[derive(Debug, Clone, PartialEq)]
pub struct CofactorPair;

impl Op for CofactorPair {
    fn name(&self) -> &'static str {
        "cofactor_pair"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [f, h] = arity::<2>(self, inputs)?;
        check_mats(f)?;
        if f != h {
            return Err(ShapeError::new(format!("shapes differ: F is {f}, G is {h}")));
        }
        Ok(vec![f.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mut t = [0.0; 3];
        for ((o, f), h) in y[0].data.chunks_exact_mut(9).zip(x[0].data.chunks_exact(9)).zip(x[1].data.chunks_exact(9)) {
            for i in 0..3 {
                let (r1, r2) = (3 * ((i + 1) % 3), 3 * ((i + 2) % 3));
                cross3(&f[r1..r1 + 3], &h[r2..r2 + 3], &mut o[3 * i..3 * i + 3]);
                cross3(&h[r1..r1 + 3], &f[r2..r2 + 3], &mut t);
                for j in 0..3 {
                    o[3 * i + j] += t[j];
                }
            }
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let a = x_dot[0].map(|t| cofactor_pair(g, t, at.input(1))).transpose()?;
        let b = x_dot[1].map(|t| cofactor_pair(g, at.input(0), t)).transpose()?;
        Ok(vec![add_tangents(g, a, b)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let f_bar = if wanted[0] { Some(cofactor_pair(g, yb, at.input(1))?) } else { None };
        let g_bar = if wanted[1] { Some(cofactor_pair(g, yb, at.input(0))?) } else { None };
        Ok(vec![f_bar, g_bar])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        block_pattern(inputs[0].size(), 9, 9)
    }
}

/// Inverse of each 3×3 matrix: (…, 3, 3) → (…, 3, 3), `F⁻¹ = cof(F)ᵀ / det(F)`.
///
/// A matrix counts as singular when `|det F| ≤ 16ε·‖f₀‖‖f₁‖‖f₂‖` (the rows' Hadamard bound), so
/// the error comes before a meaningless inverse.
///
/// # Rules
/// - evaluate: `Y = F⁻¹`
/// - jvp: `Y_dot = −Y·F_dot·Y`
/// - vjp: `F_bar = −Yᵀ·Y_bar·Yᵀ`
#[derive(Debug, Clone, PartialEq)]
pub struct Inv3;

impl Op for Inv3 {
    fn name(&self) -> &'static str {
        "inv3"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [f] = arity::<1>(self, inputs)?;
        check_mats(f)?;
        Ok(vec![f.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let n = x[0].data.len() / 9;
        let mut c = [0.0; 9];
        for (k, (o, m)) in y[0].data.as_chunks_mut::<9>().0.iter_mut().zip(x[0].data.as_chunks::<9>().0).enumerate() {
            cofactor(m, &mut c);
            let d = m[0] * c[0] + m[1] * c[1] + m[2] * c[2];
            let row =
                |i: usize| (m[3 * i] * m[3 * i] + m[3 * i + 1] * m[3 * i + 1] + m[3 * i + 2] * m[3 * i + 2]).sqrt();
            let bound = row(0) * row(1) * row(2);
            if !d.is_finite() || d.abs() <= 16.0 * f64::EPSILON * bound {
                return Err(EvalError::domain(format!(
                    "matrix {k} of {n} in F {} is singular to working precision: det = {d:e}, row-norm product = {bound:e}",
                    Shape::from(x[0].shape)
                )));
            }
            let r = 1.0 / d;
            for i in 0..3 {
                for j in 0..3 {
                    o[3 * i + j] = c[3 * j + i] * r;
                }
            }
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let Some(f_dot) = x_dot[0] else { return Ok(vec![None]) };
        let y = at.output(0);
        let p = batch_labels(g, "inv3", at.input_shape(0).rank() - 2)?;
        let t = einsum(g, &format!("{p}ij,{p}jk->{p}ik"), &[y, f_dot])?;
        let t = einsum(g, &format!("{p}ij,{p}jk->{p}ik"), &[t, y])?;
        Ok(vec![Some(scale(g, t, -1.0)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (Some(yb), true) = (y_bar[0], wanted[0]) else { return Ok(vec![None]) };
        let y = at.output(0);
        let p = batch_labels(g, "inv3", at.input_shape(0).rank() - 2)?;
        let t = einsum(g, &format!("{p}ij,{p}ik->{p}jk"), &[y, yb])?;
        let t = einsum(g, &format!("{p}jk,{p}lk->{p}jl"), &[t, y])?;
        Ok(vec![Some(scale(g, t, -1.0)?)])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        block_pattern(inputs[0].size(), 9, 9)
    }
}

/// Cross product along the last axis of two arrays of one shape (…, 3).
///
/// # Rules
/// - evaluate: `y = a × b`
/// - jvp: `y_dot = a_dot × b + a × b_dot`
/// - vjp: `a_bar = b × y_bar`, `b_bar = y_bar × a`
#[derive(Debug, Clone, PartialEq)]
pub struct Cross;

impl Op for Cross {
    fn name(&self) -> &'static str {
        "cross"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [a, b] = arity::<2>(self, inputs)?;
        check_vecs(a, b)?;
        Ok(vec![a.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        for ((o, a), b) in y[0].data.chunks_exact_mut(3).zip(x[0].data.chunks_exact(3)).zip(x[1].data.chunks_exact(3)) {
            cross3(a, b, o);
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let a = x_dot[0].map(|t| cross(g, t, at.input(1))).transpose()?;
        let b = x_dot[1].map(|t| cross(g, at.input(0), t)).transpose()?;
        Ok(vec![add_tangents(g, a, b)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None, None]) };
        let a_bar = if wanted[0] { Some(cross(g, at.input(1), yb)?) } else { None };
        let b_bar = if wanted[1] { Some(cross(g, yb, at.input(0))?) } else { None };
        Ok(vec![a_bar, b_bar])
    }
    fn dependence(&self, _: usize, _: usize, inputs: &[Shape]) -> Dependence {
        block_pattern(inputs[0].size(), 3, 3)
    }
}

/// Adds `y = det(F)` for `F` of shape (…, 3, 3).
///
/// # Errors
/// [`GraphError::Shape`] when the last two axes are not (3, 3).
#[track_caller]
pub fn det3(g: &mut Graph, f: VarId) -> Result<VarId, GraphError> {
    g.apply1(Det3, &[f])
}

/// Adds `y = cof(F)` (the cofactor matrix, `det(F)·F⁻ᵀ`) for `F` of shape (…, 3, 3).
///
/// # Errors
/// [`GraphError::Shape`] when the last two axes are not (3, 3).
#[track_caller]
pub fn cofactor3(g: &mut Graph, f: VarId) -> Result<VarId, GraphError> {
    g.apply1(Cofactor3, &[f])
}

/// Adds `Y = s · cof(F)` for `F` (…, 3, 3) and `s` (…) (see [`ScaledCofactor3`]).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not fit.
#[track_caller]
pub fn scaled_cofactor3(g: &mut Graph, f: VarId, s: VarId) -> Result<VarId, GraphError> {
    g.apply1(ScaledCofactor3, &[f, s])
}

/// Adds `y = P(F, G)`, the polarization of the cofactor (see [`CofactorPair`]).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes differ or are not (…, 3, 3).
#[track_caller]
pub fn cofactor_pair(g: &mut Graph, f: VarId, h: VarId) -> Result<VarId, GraphError> {
    g.apply1(CofactorPair, &[f, h])
}

/// Adds `y = F⁻¹` for `F` of shape (…, 3, 3); a singular matrix is an evaluation error.
///
/// # Errors
/// [`GraphError::Shape`] when the last two axes are not (3, 3).
#[track_caller]
pub fn inv3(g: &mut Graph, f: VarId) -> Result<VarId, GraphError> {
    g.apply1(Inv3, &[f])
}

/// Adds `y = a × b` along the last axis of `a`, `b` of shape (…, 3).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes differ or the last axis is not 3.
#[track_caller]
pub fn cross(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    g.apply1(Cross, &[a, b])
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, Program};
    use nalgebra::Matrix3;

    /// Random matrices near the identity (well conditioned).
    fn mats(lead: &[usize], seed: u64) -> Array {
        let mut shape = lead.to_vec();
        shape.extend([3, 3]);
        let n: usize = shape.iter().product();
        let mut v = random_values(n, seed);
        for (k, x) in v.iter_mut().enumerate() {
            *x *= 0.4;
            if k % 9 % 4 == 0 {
                *x += 1.5;
            }
        }
        Array::new(shape, v)
    }

    fn eval1(op: impl Op, inputs: &[Array]) -> Result<Array, EvalError> {
        let mut g = Graph::new();
        let xs: Vec<VarId> =
            inputs.iter().enumerate().map(|(k, a)| g.input_with(&format!("x{k}"), a.clone())).collect();
        let y = g.apply1(op, &xs).unwrap();
        let mut p = Program::compile(&g, &[y]).unwrap();
        p.run()?;
        p.get_array(y)
    }

    #[test]
    fn values_match_nalgebra() {
        let f = mats(&[4], 1);
        let det = eval1(Det3, std::slice::from_ref(&f)).unwrap();
        let inv = eval1(Inv3, std::slice::from_ref(&f)).unwrap();
        let cof = eval1(Cofactor3, std::slice::from_ref(&f)).unwrap();
        let pair = eval1(CofactorPair, &[f.clone(), f.clone()]).unwrap();
        for k in 0..4 {
            let m = Matrix3::<f64>::from_row_slice(&f.data[9 * k..9 * k + 9]);
            assert!((det.data[k] - m.determinant()).abs() < 1e-14);
            let mi = m.try_inverse().unwrap();
            let c = mi.transpose() * m.determinant();
            for i in 0..3 {
                for j in 0..3 {
                    let at = 9 * k + 3 * i + j;
                    assert!((inv.data[at] - mi[(i, j)]).abs() < 1e-13);
                    assert!((cof.data[at] - c[(i, j)]).abs() < 1e-13);
                    assert!((pair.data[at] - 2.0 * c[(i, j)]).abs() < 1e-13);
                }
            }
        }
        let a = Array::new([2, 3], vec![1.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        let b = Array::new([2, 3], vec![0.0, 1.0, 0.0, -1.0, 0.5, 2.0]);
        let c = eval1(Cross, &[a, b]).unwrap();
        assert_eq!(c.data, vec![0.0, 0.0, 1.0, 2.5, -5.0, 2.5]);
    }

    #[test]
    fn ops_pass_check_op_first_and_second_order() {
        for (n, lead) in [&[][..], &[2], &[2, 1]].into_iter().enumerate() {
            let s = 10 * n as u64;
            check_op(Det3, &[mats(lead, s + 1)], Tol::default()).unwrap();
            check_op(Cofactor3, &[mats(lead, s + 2)], Tol::default()).unwrap();
            let scales = Array::new(lead.to_vec(), random_values(lead.iter().product(), s + 9));
            check_op(ScaledCofactor3, &[mats(lead, s + 3), scales], Tol::default()).unwrap();
            check_op(CofactorPair, &[mats(lead, s + 3), mats(lead, s + 4)], Tol::default()).unwrap();
            check_op(Inv3, &[mats(lead, s + 5)], Tol::default()).unwrap();
            let mut shape = lead.to_vec();
            shape.push(3);
            let v = |seed| Array::new(shape.clone(), random_values(shape.iter().product(), seed));
            check_op(Cross, &[v(s + 6), v(s + 7)], Tol::default()).unwrap();
        }
    }

    #[test]
    fn det_hessian_matches_its_closed_form() {
        // d²det/dF² in direction (H, H) is 2·tr(cof-pair) = ⟨P(F, H), H⟩ = 6·det(H) for F = H.
        let mut g = Graph::new();
        let f = mats(&[], 9);
        let x = g.input_with("f", f.clone());
        let d = det3(&mut g, x).unwrap();
        let v = g.constant(f.clone());
        let hv = anguilla_graph::hvp(&mut g, d, &[x], &[v]).unwrap();
        let mut p = Program::compile(&g, &[hv[0]]).unwrap();
        p.run().unwrap();
        let hv = p.get(hv[0]).unwrap();
        let quad: f64 = hv.iter().zip(&f.data).map(|(a, b)| a * b).sum();
        let det_f = Matrix3::<f64>::from_row_slice(&f.data).determinant();
        assert!((quad - 6.0 * det_f).abs() < 1e-12 * det_f.abs().max(1.0), "{quad} vs {}", 6.0 * det_f);
    }

    #[test]
    fn singular_inverse_and_bad_shapes_are_errors() {
        let mut f = mats(&[3], 2);
        let row = [1.0, 2.0, 3.0];
        f.data[9..12].copy_from_slice(&row);
        f.data[12..15].copy_from_slice(&[2.0, 4.0, 6.0]);
        let e = eval1(Inv3, &[f]).unwrap_err().to_string();
        assert!(e.starts_with("inv3 (op0, built at") && e.contains("matrix 1 of 3 in F (3, 3, 3) is singular"), "{e}");
        let mut g = Graph::new();
        let a = g.input("a", [3, 2]);
        let e = det3(&mut g, a).unwrap_err().to_string();
        assert!(e.contains("det3") && e.contains("expected matrices of shape (…, 3, 3), found (3, 2)"), "{e}");
        let u = g.input("u", [3]);
        let w = g.input("w", [2, 3]);
        let e = cross(&mut g, u, w).unwrap_err().to_string();
        assert!(e.contains("cross") && e.contains("a is (3,), b is (2, 3)"), "{e}");
    }

    #[test]
    fn det_declares_block_sparsity() {
        let Dependence::Pattern { row_starts, cols } = Det3.dependence(0, 0, &[Shape::from([2, 3, 3])]) else {
            panic!("det3 should declare a pattern")
        };
        assert_eq!(row_starts, vec![0, 9, 18]);
        assert_eq!(cols, (0..18).collect::<Vec<_>>());
    }
}
