//! Mooney–Rivlin `f = C₁₀(I₁ − 3) + C₀₁(I₂ − 3)`, parameters `(C10, C01, ν)`; `μ = 2(C₁₀ + C₀₁)`
//! and `s₀ = 2C₁₀ + 4C₀₁` (the stress of the `I₂` term at `F = I` is `4C₀₁`).

use super::invariant::DevTerms;

pub(crate) const KEYS: &[&str] = &["C10", "C01", "nu"];
pub(crate) fn terms(p: &[f64], i1: f64, i2: f64) -> DevTerms {
    DevTerms { f: p[0] * (i1 - 3.0) + p[1] * (i2 - 3.0), f1: p[0], f2: p[1], ..Default::default() }
}
pub(crate) fn terms_sensitivity(i1: f64, i2: f64, k: usize) -> (f64, f64, f64) {
    match k {
        0 => (i1 - 3.0, 1.0, 0.0),
        1 => (i2 - 3.0, 0.0, 1.0),
        _ => (0.0, 0.0, 0.0),
    }
}
/// `(μ, s₀, ∂μ/∂p)`; `∂s₀/∂p` is `(2, 4, 0)`.
pub(crate) fn moduli(p: &[f64]) -> (f64, f64, [f64; 3]) {
    (2.0 * (p[0] + p[1]), 2.0 * p[0] + 4.0 * p[1], [2.0, 2.0, 0.0])
}
pub(crate) const DS0: [f64; 3] = [2.0, 4.0, 0.0];
