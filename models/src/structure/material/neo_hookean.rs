//! Neo-Hookean `f = μ/2 (I₁ − 3)`, parameters `(E, ν)`.

use super::invariant::DevTerms;
use super::mu_from_e_nu;

pub(crate) const KEYS: &[&str] = &["E", "nu"];
pub(crate) fn terms(p: &[f64], i1: f64) -> DevTerms {
    let (mu, _, _) = mu_from_e_nu(p[0], p[1]);
    DevTerms { f: 0.5 * mu * (i1 - 3.0), f1: 0.5 * mu, ..Default::default() }
}
/// `(∂f, ∂f₁, ∂f₂)/∂p_k`.
pub(crate) fn terms_sensitivity(p: &[f64], i1: f64, k: usize) -> (f64, f64, f64) {
    let (_, dmu_de, dmu_dnu) = mu_from_e_nu(p[0], p[1]);
    let dmu = if k == 0 { dmu_de } else { dmu_dnu };
    (0.5 * dmu * (i1 - 3.0), 0.5 * dmu, 0.0)
}
/// `(μ, s₀)` and their partials.
pub(crate) fn moduli(p: &[f64]) -> (f64, f64, [f64; 2]) {
    let (mu, a, b) = mu_from_e_nu(p[0], p[1]);
    (mu, mu, [a, b])
}
