//! Stress and tangent of laws written in the invariants `I₁ = tr C`, `I₂ = ½(I₁² − C:C)` and
//! `J = det F`, with the paper's volumetric part: `ψ = f(I₁, I₂) − s₀ ln J + λ/2 (ln J)²`.
//!
//! Tensors are stored row-major as 3×3 matrices; a fourth-order tangent `A = ∂P/∂F` is a 9×9
//! matrix with row `3i + J` (for `P_iJ`) and column `3k + L` (for `F_kL`).

use super::Tangent9;
use nalgebra::Matrix3;

/// The deviatoric function `f(I₁, I₂)` and its derivatives at one point (dimension: Pa).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub(crate) struct DevTerms {
    pub(crate) f: f64,
    pub(crate) f1: f64,
    pub(crate) f2: f64,
    pub(crate) f11: f64,
    pub(crate) f12: f64,
    pub(crate) f22: f64,
}

/// Kinematic quantities of `F` shared by the stress and the tangent.
pub(crate) struct Kinematics {
    pub(crate) f: Matrix3<f64>,
    pub(crate) c: Matrix3<f64>,
    /// `F⁻ᵀ`.
    pub(crate) g: Matrix3<f64>,
    pub(crate) i1: f64,
    pub(crate) i2: f64,
    pub(crate) j: f64,
    pub(crate) ln_j: f64,
}

impl Kinematics {
    /// `None` when `det F ≤ 0` (an inverted material point).
    pub(crate) fn new(f: &Matrix3<f64>) -> Option<Self> {
        let j = f.determinant();
        if !(j > 0.0) || !j.is_finite() {
            return None;
        }
        let inv = f.try_inverse()?;
        let c = f.transpose() * f;
        let i1 = c.trace();
        let i2 = 0.5 * (i1 * i1 - c.component_mul(&c).sum());
        Some(Kinematics { f: *f, c, g: inv.transpose(), i1, i2, j, ln_j: j.ln() })
    }
}

/// `P = 2f₁F + 2f₂(I₁F − FC) + v F⁻ᵀ` with `v = −s₀ + λ ln J`.
pub(crate) fn stress(k: &Kinematics, d: &DevTerms, v: f64) -> Matrix3<f64> {
    let fc = k.f * k.c;
    k.f * (2.0 * d.f1 + 2.0 * d.f2 * k.i1) - fc * (2.0 * d.f2) + k.g * v
}

/// `dP` for an increment `dF` (the tangent applied to one direction).
pub(crate) fn stress_increment(
    k: &Kinematics,
    d: &DevTerms,
    v: f64,
    lambda: f64,
    df: &Matrix3<f64>,
) -> Matrix3<f64> {
    let f = &k.f;
    let di1 = 2.0 * f.dot(df);
    let d2 = (f * k.i1 - f * k.c) * 2.0;
    let di2 = d2.dot(df);
    let dc = df.transpose() * f + f.transpose() * df;
    let mut dp = df * (2.0 * d.f1) + f * (2.0 * (d.f11 * di1 + d.f12 * di2));
    dp += (f * di1 + df * k.i1 - df * k.c - f * dc) * (2.0 * d.f2);
    dp += d2 * (d.f12 * di1 + d.f22 * di2);
    let tr = k.g.dot(df);
    dp += k.g * (lambda * tr) - k.g * df.transpose() * k.g * v;
    dp
}

/// The 9×9 tangent `∂P/∂F` by applying [`stress_increment`] to the nine unit directions.
pub(crate) fn tangent(k: &Kinematics, d: &DevTerms, v: f64, lambda: f64) -> Tangent9 {
    tangent_from(|df| stress_increment(k, d, v, lambda, df))
}

/// Builds a 9×9 tangent from a directional-derivative function of `dF`.
pub(crate) fn tangent_from(mut dp: impl FnMut(&Matrix3<f64>) -> Matrix3<f64>) -> Tangent9 {
    let mut a = Tangent9::zeros();
    for kk in 0..3 {
        for l in 0..3 {
            let mut df = Matrix3::zeros();
            df[(kk, l)] = 1.0;
            let col = dp(&df);
            for i in 0..3 {
                for jj in 0..3 {
                    a[(3 * i + jj, 3 * kk + l)] = col[(i, jj)];
                }
            }
        }
    }
    a
}
