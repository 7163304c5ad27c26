//! Gent `f = −μ J_m/2 ln(1 − (I₁ − 3)/J_m)`, parameters `(E, ν, J_m)`.

use super::invariant::DevTerms;
use super::mu_from_e_nu;

pub(crate) const KEYS: &[&str] = &["E", "nu", "Jm"];
/// `None` outside the law's domain `I₁ − 3 < J_m`.
pub(crate) fn terms(p: &[f64], i1: f64) -> Option<DevTerms> {
    let (mu, _, _) = mu_from_e_nu(p[0], p[1]);
    let jm = p[2];
    let x = i1 - 3.0;
    let gap = jm - x;
    if !(gap > 0.0) {
        return None;
    }
    Some(DevTerms {
        f: -0.5 * mu * jm * (1.0 - x / jm).ln(),
        f1: 0.5 * mu * jm / gap,
        f11: 0.5 * mu * jm / (gap * gap),
        ..Default::default()
    })
}
pub(crate) fn terms_sensitivity(p: &[f64], i1: f64, k: usize) -> (f64, f64, f64) {
    let (mu, dmu_de, dmu_dnu) = mu_from_e_nu(p[0], p[1]);
    let jm = p[2];
    let x = i1 - 3.0;
    let gap = jm - x;
    let g = -0.5 * jm * (1.0 - x / jm).ln();
    let g1 = 0.5 * jm / gap;
    match k {
        0 => (dmu_de * g, dmu_de * g1, 0.0),
        1 => (dmu_dnu * g, dmu_dnu * g1, 0.0),
        _ => (mu * (-0.5 * (1.0 - x / jm).ln() - 0.5 * x / gap), -0.5 * mu * x / (gap * gap), 0.0),
    }
}
pub(crate) fn moduli(p: &[f64]) -> (f64, f64, [f64; 3]) {
    let (mu, a, b) = mu_from_e_nu(p[0], p[1]);
    (mu, mu, [a, b, 0.0])
}
