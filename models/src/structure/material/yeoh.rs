//! Yeoh `f = C₁₀x + C₂₀x² + C₃₀x³` with `x = I₁ − 3`, parameters `(C10, C20, C30, ν)`.

use super::invariant::DevTerms;

pub(crate) const KEYS: &[&str] = &["C10", "C20", "C30", "nu"];
pub(crate) fn terms(p: &[f64], i1: f64) -> DevTerms {
    let x = i1 - 3.0;
    DevTerms {
        f: p[0] * x + p[1] * x * x + p[2] * x * x * x,
        f1: p[0] + 2.0 * p[1] * x + 3.0 * p[2] * x * x,
        f11: 2.0 * p[1] + 6.0 * p[2] * x,
        ..Default::default()
    }
}
pub(crate) fn terms_sensitivity(i1: f64, k: usize) -> (f64, f64, f64) {
    let x = i1 - 3.0;
    match k {
        0 => (x, 1.0, 0.0),
        1 => (x * x, 2.0 * x, 0.0),
        2 => (x * x * x, 3.0 * x * x, 0.0),
        _ => (0.0, 0.0, 0.0),
    }
}
pub(crate) fn moduli(p: &[f64]) -> (f64, f64, [f64; 4]) {
    (2.0 * p[0], 2.0 * p[0], [2.0, 0.0, 0.0, 0.0])
}
