//! Ogden `ψ = Σₚ μₚ/αₚ (λ₁^αₚ + λ₂^αₚ + λ₃^αₚ − 3) − s₀ ln J + λ/2 (ln J)²` with up to three
//! terms, parameters `(mu1, alpha1[, mu2, alpha2, mu3, alpha3], nu)`.
//!
//! Written with matrix powers of `C` (`Σᵢ λᵢ^α = tr C^{α/2}`), so the stress
//! `S = Σₚ μₚ C^{αₚ/2 − 1} + v C⁻¹` is well defined at repeated stretches (at `F = I` in
//! particular); the tangent uses the Daleckii–Krein derivative of the matrix power with
//! divided differences that stay accurate as two eigenvalues of `C` meet.
//! `μ = ½ Σ μₚαₚ` (initial shear modulus), `s₀ = Σ μₚ`.

use super::invariant::{Kinematics, tangent_from};
use super::{Tangent9, lambda_of};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Parameter keys for `terms` terms.
pub(crate) fn keys(terms: usize) -> &'static [&'static str] {
    match terms {
        1 => &["mu1", "alpha1", "nu"],
        2 => &["mu1", "alpha1", "mu2", "alpha2", "nu"],
        _ => &["mu1", "alpha1", "mu2", "alpha2", "mu3", "alpha3", "nu"],
    }
}

/// The spectral decomposition of `C` used by every evaluation.
pub(crate) struct Spectral {
    q: Matrix3<f64>,
    c: Vector3<f64>,
}

impl Spectral {
    pub(crate) fn new(c: &Matrix3<f64>) -> Self {
        let e = SymmetricEigen::new(*c);
        Spectral { q: e.eigenvectors, c: e.eigenvalues }
    }
    /// `Q diag(h(cᵢ)) Qᵀ`.
    fn function(&self, h: impl Fn(f64) -> f64) -> Matrix3<f64> {
        let d = Matrix3::from_diagonal(&self.c.map(h));
        self.q * d * self.q.transpose()
    }
    /// Directional derivative of `C^γ` along `dC` (Daleckii–Krein).
    fn power_increment(&self, gamma: f64, dc: &Matrix3<f64>) -> Matrix3<f64> {
        let m = self.q.transpose() * dc * self.q;
        let mut out = Matrix3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                out[(i, j)] = m[(i, j)] * divided_power(self.c[i], self.c[j], gamma);
            }
        }
        self.q * out * self.q.transpose()
    }
}

/// `(a^γ − b^γ)/(a − b)`, and `γ a^{γ−1}` when `a = b`, computed as
/// `b^{γ−1} expm1(γ ln(1 + δ))/δ` with `δ = a/b − 1` so it stays accurate for close values.
fn divided_power(a: f64, b: f64, gamma: f64) -> f64 {
    let delta = a / b - 1.0;
    if delta == 0.0 {
        return gamma * a.powf(gamma - 1.0);
    }
    b.powf(gamma - 1.0) * (gamma * delta.ln_1p()).exp_m1() / delta
}

fn terms_of(p: &[f64]) -> usize {
    (p.len() - 1) / 2
}

/// `(μ, s₀)` and `∂μ/∂p`.
pub(crate) fn moduli(p: &[f64], dmu: &mut [f64]) -> (f64, f64) {
    let n = terms_of(p);
    let mut mu = 0.0;
    let mut s0 = 0.0;
    dmu.iter_mut().for_each(|d| *d = 0.0);
    for t in 0..n {
        let (m, a) = (p[2 * t], p[2 * t + 1]);
        mu += 0.5 * m * a;
        s0 += m;
        dmu[2 * t] = 0.5 * a;
        dmu[2 * t + 1] = 0.5 * m;
    }
    (mu, s0)
}

/// Energy, stress and (optionally) tangent.
pub(crate) fn evaluate(p: &[f64], k: &Kinematics, want_tangent: bool) -> (f64, Matrix3<f64>, Option<Tangent9>) {
    let n = terms_of(p);
    let nu = p[2 * n];
    let mut dmu = [0.0; 7];
    let (mu, s0) = moduli(p, &mut dmu[..p.len()]);
    let lambda = lambda_of(mu, nu);
    let sp = Spectral::new(&k.c);
    let mut psi = 0.0;
    let mut s_dev = Matrix3::zeros();
    for t in 0..n {
        let (m, a) = (p[2 * t], p[2 * t + 1]);
        let sum: f64 = sp.c.iter().map(|c| c.powf(0.5 * a)).sum();
        psi += m / a * (sum - 3.0);
        s_dev += sp.function(|c| c.powf(0.5 * a - 1.0)) * m;
    }
    psi += -s0 * k.ln_j + 0.5 * lambda * k.ln_j * k.ln_j;
    let v = -s0 + lambda * k.ln_j;
    let p_stress = k.f * s_dev + k.g * v;
    let tangent = want_tangent.then(|| {
        tangent_from(|df| {
            let dc = df.transpose() * k.f + k.f.transpose() * df;
            let mut ds = Matrix3::zeros();
            for t in 0..n {
                ds += sp.power_increment(0.5 * p[2 * t + 1] - 1.0, &dc) * p[2 * t];
            }
            let tr = k.g.dot(df);
            df * s_dev + k.f * ds + k.g * (lambda * tr) - k.g * df.transpose() * k.g * v
        })
    });
    (psi, p_stress, tangent)
}

/// `∂P/∂p_k` into `dp` and `∂ψ/∂p_k` into `de`.
pub(crate) fn sensitivity(p: &[f64], k: &Kinematics, dp: &mut [Matrix3<f64>], de: &mut [f64]) {
    let n = terms_of(p);
    let nu = p[2 * n];
    let mut dmu = [0.0; 7];
    let (mu, _) = moduli(p, &mut dmu[..p.len()]);
    let r = 2.0 * nu / (1.0 - 2.0 * nu);
    let sp = Spectral::new(&k.c);
    let l2 = 0.5 * k.ln_j * k.ln_j;
    for t in 0..n {
        let (m, a) = (p[2 * t], p[2 * t + 1]);
        let pow = sp.function(|c| c.powf(0.5 * a - 1.0));
        let pow_log = sp.function(|c| 0.5 * c.powf(0.5 * a - 1.0) * c.ln());
        let sum: f64 = sp.c.iter().map(|c| c.powf(0.5 * a)).sum();
        let sum_log: f64 = sp.c.iter().map(|c| 0.5 * c.powf(0.5 * a) * c.ln()).sum();
        let dl_dm = r * dmu[2 * t];
        let dl_da = r * dmu[2 * t + 1];
        dp[2 * t] = k.f * pow + k.g * (-1.0 + dl_dm * k.ln_j);
        de[2 * t] = (sum - 3.0) / a - k.ln_j + dl_dm * l2;
        dp[2 * t + 1] = k.f * pow_log * m + k.g * (dl_da * k.ln_j);
        de[2 * t + 1] = -m / (a * a) * (sum - 3.0) + m / a * sum_log + dl_da * l2;
    }
    let dl_dnu = 2.0 * mu / ((1.0 - 2.0 * nu) * (1.0 - 2.0 * nu));
    dp[2 * n] = k.g * (dl_dnu * k.ln_j);
    de[2 * n] = dl_dnu * l2;
}
