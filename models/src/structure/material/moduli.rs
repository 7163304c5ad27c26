//! Shared modulus conversions of the laws.

/// `μ = E / (2(1 + ν))` and its partials with respect to `(E, ν)`.
pub(crate) fn mu_from_e_nu(e: f64, nu: f64) -> (f64, f64, f64) {
    let mu = e / (2.0 * (1.0 + nu));
    (mu, 1.0 / (2.0 * (1.0 + nu)), -e / (2.0 * (1.0 + nu) * (1.0 + nu)))
}

