//! Hyperelastic material laws with the names and parameter keys of `CLI.md`, evaluated in
//! `f64` with the first Piola–Kirchhoff stress, its tangent `∂P/∂F` and its sensitivities to
//! the parameters (so parameters can be graph inputs).
//!
//! Every compressible form is `ψ = ψ_dev(F) − s₀ ln J + λ/2 (ln J)²`: the law's deviatoric
//! part in the unmodified invariants (or stretches), the paper's volumetric part with
//! `λ = 2μν/(1 − 2ν)` from the law's initial shear modulus `μ`, and `s₀` the coefficient that
//! makes the law stress free at `F = I` (`s₀ = μ` for the laws in `I₁` alone, so neo-Hookean is
//! exactly the paper's `ψ = μ/2(I₁ − 3) − μ ln J + λ/2 (ln J)²`). `ν` is then the small-strain
//! Poisson ratio exactly for neo-Hookean and up to `O(μ/λ)` for the others (their second
//! derivatives in `I₁`, `I₂` add to the small-strain `λ`).
//!
//! Storage: 3×3 tensors row-major (`P[(i, J)]`), the tangent as a 9×9 matrix with row `3i + J`
//! and column `3k + L`. Moduli in Pa.

mod erf;
mod gent;
pub(crate) mod homogeneous;
pub(crate) mod invariant;
mod moduli;
mod mooney_rivlin;
mod mullins;
mod neo_hookean;
mod ogden;
mod yeoh;

use super::{DomainViolation, MeshPart, StructureError};
use invariant::{DevTerms, Kinematics};
use moduli::mu_from_e_nu;
use nalgebra::{Matrix3, SMatrix};
use std::fmt;

/// A fourth-order tangent `∂P/∂F` as a 9×9 matrix (row `3i + J`, column `3k + L`).
pub type Tangent9 = SMatrix<f64, 9, 9>;

/// The largest number of parameters a material takes (three-term Ogden with Mullins).
pub const MAX_PARAMS: usize = 10;

/// `λ = 2μν/(1 − 2ν)`.
pub(crate) fn lambda_of(mu: f64, nu: f64) -> f64 {
    2.0 * mu * nu / (1.0 - 2.0 * nu)
}

/// The base laws.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Law {
    /// `neo_hookean`: keys `E`, `nu`.
    NeoHookean,
    /// `gent`: keys `E`, `nu`, `Jm`.
    Gent,
    /// `yeoh`: keys `C10`, `C20`, `C30`, `nu`.
    Yeoh,
    /// `mooney_rivlin`: keys `C10`, `C01`, `nu`.
    MooneyRivlin,
    /// `ogden` with 1–3 terms: keys `mu1`, `alpha1`, …, `nu`.
    Ogden {
        /// Number of terms (1, 2 or 3).
        terms: usize,
    },
}

impl Law {
    /// The `CLI.md` name.
    pub fn name(self) -> &'static str {
        match self {
            Law::NeoHookean => "neo_hookean",
            Law::Gent => "gent",
            Law::Yeoh => "yeoh",
            Law::MooneyRivlin => "mooney_rivlin",
            Law::Ogden { .. } => "ogden",
        }
    }

    /// Parameter keys in order.
    pub fn keys(self) -> &'static [&'static str] {
        match self {
            Law::NeoHookean => neo_hookean::KEYS,
            Law::Gent => gent::KEYS,
            Law::Yeoh => yeoh::KEYS,
            Law::MooneyRivlin => mooney_rivlin::KEYS,
            Law::Ogden { terms } => ogden::keys(terms),
        }
    }

    /// Index of `nu` among the keys.
    pub fn nu_index(self) -> usize {
        match self {
            Law::NeoHookean | Law::Gent => 1,
            Law::Yeoh => 3,
            Law::MooneyRivlin => 2,
            Law::Ogden { terms } => 2 * terms,
        }
    }

    fn parse(name: &str) -> Option<Law> {
        Some(match name.replace('-', "_").to_ascii_lowercase().as_str() {
            "neo_hookean" => Law::NeoHookean,
            "gent" => Law::Gent,
            "yeoh" => Law::Yeoh,
            "mooney_rivlin" => Law::MooneyRivlin,
            "ogden" => Law::Ogden { terms: 3 },
            _ => return None,
        })
    }
}

/// A material law: a base law, optionally with Ogden–Roxburgh (Mullins) softening.
///
/// Parameter values are kept apart (a slice in the order of [`keys`](Self::keys)) so they can
/// be graph inputs.
///
/// # Examples
/// ```
/// use anguilla_models::structure::Material;
/// let (m, p) = Material::from_params("neo-hookean", &[("E", 0.22e6), ("nu", 0.499)]).unwrap();
/// assert_eq!(m.name(), "neo_hookean");
/// let stress = m.stress(&p, &nalgebra::Matrix3::identity()).unwrap();
/// assert!(stress.norm() < 1e-9); // stress free at F = I
/// assert!(Material::from_params("neo_hookean", &[("E", 1e5), ("nu", 0.5)]).is_err());
/// ```
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Material {
    /// The base law.
    pub law: Law,
    /// Whether Ogden–Roxburgh softening (keys `r`, `m`, `beta` after the base law's) applies.
    pub mullins: bool,
}

impl fmt::Display for Material {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.mullins { write!(f, "mullins(base={})", self.law.name()) } else { f.write_str(self.law.name()) }
    }
}

impl Material {
    /// The paper's soft elastomer law.
    pub const NEO_HOOKEAN: Material = Material { law: Law::NeoHookean, mullins: false };

    /// The `CLI.md` name (`mullins` for softened laws).
    pub fn name(&self) -> &'static str {
        if self.mullins { "mullins" } else { self.law.name() }
    }

    /// Parameter keys in order (the base law's, then `r`, `m`, `beta` for Mullins).
    pub fn keys(&self) -> Vec<&'static str> {
        let mut k = self.law.keys().to_vec();
        if self.mullins {
            k.extend_from_slice(mullins::KEYS);
        }
        k
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.law.keys().len() + if self.mullins { 3 } else { 0 }
    }

    fn base_len(&self) -> usize {
        self.law.keys().len()
    }

    /// Builds a material from its `CLI.md` name (kebab-case aliases accepted) and `KEY=VALUE`
    /// pairs; `mullins` takes `base` as a separate argument through
    /// [`from_params_with_base`](Self::from_params_with_base). Ogden takes as many terms as
    /// `mu`/`alpha` pairs are given.
    ///
    /// # Errors
    /// [`StructureError::UnknownMaterial`], [`StructureError::MissingParameter`],
    /// [`StructureError::UnknownParameter`] or [`StructureError::InvalidParameter`].
    pub fn from_params(name: &str, params: &[(&str, f64)]) -> Result<(Material, Vec<f64>), StructureError> {
        Self::from_params_with_base(name, None, params)
    }

    /// As [`from_params`](Self::from_params), with the base law of `mullins`.
    ///
    /// # Errors
    /// As [`from_params`](Self::from_params).
    pub fn from_params_with_base(
        name: &str,
        base: Option<&str>,
        params: &[(&str, f64)],
    ) -> Result<(Material, Vec<f64>), StructureError> {
        let canonical = name.replace('-', "_").to_ascii_lowercase();
        let (law_name, mullins) = if canonical == "mullins" {
            let b = base
                .ok_or_else(|| StructureError::MissingParameter { material: "mullins".into(), key: "base".into() })?;
            (b.to_string(), true)
        } else {
            (canonical.clone(), false)
        };
        let mut law = Law::parse(&law_name).ok_or_else(|| StructureError::UnknownMaterial(law_name.clone()))?;
        if law_name.replace('-', "_").eq_ignore_ascii_case("mullins") {
            return Err(StructureError::UnknownMaterial("mullins cannot be its own base".into()));
        }
        if let Law::Ogden { .. } = law {
            let terms = (1..=3).filter(|t| params.iter().any(|(k, _)| *k == format!("mu{t}"))).count();
            law = Law::Ogden { terms: terms.max(1) };
        }
        let material = Material { law, mullins };
        let keys = material.keys();
        for (k, _) in params {
            if !keys.contains(k) {
                return Err(StructureError::UnknownParameter {
                    material: material.to_string(),
                    key: k.to_string(),
                    expected: keys.join(", "),
                });
            }
        }
        let values =
            keys.iter()
                .map(|key| {
                    params.iter().find(|(k, _)| k == key).map(|(_, v)| *v).ok_or_else(|| {
                        StructureError::MissingParameter { material: material.to_string(), key: key.to_string() }
                    })
                })
                .collect::<Result<Vec<f64>, _>>()?;
        material.validate(&values)?;
        Ok((material, values))
    }

    /// Checks parameter values: finite, `μ > 0`, `−1 < ν < 0.5`, Gent `J_m > 0`, Ogden
    /// `μₚαₚ > 0` per term, Mullins `r > 1`, `m > 0`, `β ≥ 0`.
    ///
    /// # Errors
    /// [`StructureError::InvalidParameter`] naming the key, its value and the condition.
    pub fn validate(&self, p: &[f64]) -> Result<(), StructureError> {
        let keys = self.keys();
        let bad = |i: usize, reason: &str| StructureError::InvalidParameter {
            material: self.to_string(),
            key: keys[i].to_string(),
            value: p[i],
            reason: reason.to_string(),
        };
        if p.len() != keys.len() {
            return Err(StructureError::mesh(
                MeshPart::Problem,
                format!("{}: {} parameter values for {} keys ({})", self, p.len(), keys.len(), keys.join(", ")),
            ));
        }
        if let Some(i) = p.iter().position(|v| !v.is_finite()) {
            return Err(bad(i, "must be finite"));
        }
        let nu_at = self.law.nu_index();
        let nu = p[nu_at];
        if !(nu < 0.5) {
            return Err(bad(nu_at, "Poisson ratio must be below 0.5 (the compressible forms need a finite λ)"));
        }
        if !(nu > -1.0) {
            return Err(bad(nu_at, "Poisson ratio must be above -1"));
        }
        match self.law {
            Law::NeoHookean | Law::Gent => {
                if !(p[0] > 0.0) {
                    return Err(bad(0, "Young's modulus must be positive (μ > 0)"));
                }
                if self.law == Law::Gent && !(p[2] > 0.0) {
                    return Err(bad(2, "the Gent limit Jm must be positive"));
                }
            }
            Law::Yeoh => {
                if !(p[0] > 0.0) {
                    return Err(bad(0, "C10 must be positive (μ = 2·C10 > 0)"));
                }
            }
            Law::MooneyRivlin => {
                if !(p[0] + p[1] > 0.0) {
                    return Err(bad(0, "C10 + C01 must be positive (μ = 2(C10 + C01) > 0)"));
                }
            }
            Law::Ogden { terms } => {
                for t in 0..terms {
                    if !(p[2 * t] * p[2 * t + 1] > 0.0) {
                        return Err(bad(2 * t, "each Ogden term needs mu·alpha > 0 (so μ > 0)"));
                    }
                }
            }
        }
        if self.mullins {
            let b = self.base_len();
            if !(p[b] > 1.0) {
                return Err(bad(b, "r must exceed 1 (the softening variable stays positive)"));
            }
            if !(p[b + 1] > 0.0) {
                return Err(bad(b + 1, "m must be positive"));
            }
            if !(p[b + 2] >= 0.0) {
                return Err(bad(b + 2, "beta must be non-negative"));
            }
        }
        Ok(())
    }

    /// The initial shear modulus `μ` (Pa).
    pub fn shear_modulus_pa(&self, p: &[f64]) -> f64 {
        self.moduli(p).0
    }

    /// `(μ, s₀, λ)` of the base law.
    fn moduli(&self, p: &[f64]) -> (f64, f64, f64) {
        let (mu, s0) = match self.law {
            Law::NeoHookean => {
                let (mu, s0, _) = neo_hookean::moduli(p);
                (mu, s0)
            }
            Law::Gent => {
                let (mu, s0, _) = gent::moduli(p);
                (mu, s0)
            }
            Law::Yeoh => {
                let (mu, s0, _) = yeoh::moduli(p);
                (mu, s0)
            }
            Law::MooneyRivlin => {
                let (mu, s0, _) = mooney_rivlin::moduli(p);
                (mu, s0)
            }
            Law::Ogden { .. } => ogden::moduli(&p[..self.base_len()], &mut [0.0; 7][..self.base_len()]),
        };
        (mu, s0, lambda_of(mu, p[self.law.nu_index()]))
    }

    fn dev_terms(&self, p: &[f64], k: &Kinematics) -> Result<DevTerms, StructureError> {
        Ok(match self.law {
            Law::NeoHookean => neo_hookean::terms(p, k.i1),
            Law::Gent => gent::terms(p, k.i1).ok_or_else(|| {
                StructureError::domain(DomainViolation::ChainLocking { i1_minus_3: k.i1 - 3.0, jm: p[2] })
            })?,
            Law::Yeoh => yeoh::terms(p, k.i1),
            Law::MooneyRivlin => mooney_rivlin::terms(p, k.i1, k.i2),
            Law::Ogden { .. } => unreachable!("ogden is spectral"),
        })
    }

    fn kinematics(&self, f: &Matrix3<f64>) -> Result<Kinematics, StructureError> {
        Kinematics::new(f).ok_or_else(|| {
            StructureError::domain(DomainViolation::InvertedMaterial {
                material: self.to_string(),
                det_f: f.determinant(),
            })
        })
    }

    /// Energy, stress and optionally tangent of the base law.
    fn base(
        &self,
        p: &[f64],
        k: &Kinematics,
        want_tangent: bool,
    ) -> Result<(f64, Matrix3<f64>, Option<Tangent9>), StructureError> {
        let pb = &p[..self.base_len()];
        if let Law::Ogden { .. } = self.law {
            return Ok(ogden::evaluate(pb, k, want_tangent));
        }
        let (_, s0, lambda) = self.moduli(p);
        let d = self.dev_terms(pb, k)?;
        let v = -s0 + lambda * k.ln_j;
        let psi = d.f - s0 * k.ln_j + 0.5 * lambda * k.ln_j * k.ln_j;
        let stress = invariant::stress(k, &d, v);
        let tangent = want_tangent.then(|| invariant::tangent(k, &d, v, lambda));
        Ok((psi, stress, tangent))
    }

    /// `∂P/∂p_j` and `∂ψ/∂p_j` of the base law (over its own parameters).
    fn base_sensitivity(
        &self,
        p: &[f64],
        k: &Kinematics,
        dp: &mut [Matrix3<f64>],
        de: &mut [f64],
    ) -> Result<(), StructureError> {
        let n = self.base_len();
        let pb = &p[..n];
        if let Law::Ogden { .. } = self.law {
            ogden::sensitivity(pb, k, dp, de);
            return Ok(());
        }
        let nu_at = self.law.nu_index();
        let nu = pb[nu_at];
        let (mu, _, _) = self.moduli(p);
        let r = 2.0 * nu / (1.0 - 2.0 * nu);
        let dl_dnu_extra = 2.0 * mu / ((1.0 - 2.0 * nu) * (1.0 - 2.0 * nu));
        let fc = k.f * k.c;
        let i2f = k.f * k.i1 - fc;
        let l2 = 0.5 * k.ln_j * k.ln_j;
        for j in 0..n {
            let ((df, df1, df2), dmu, ds0) = match self.law {
                Law::NeoHookean => {
                    let (_, _, dm) = neo_hookean::moduli(pb);
                    (neo_hookean::terms_sensitivity(pb, k.i1, j), dm[j], dm[j])
                }
                Law::Gent => {
                    let (_, _, dm) = gent::moduli(pb);
                    self.dev_terms(pb, k)?;
                    (gent::terms_sensitivity(pb, k.i1, j), dm[j], dm[j])
                }
                Law::Yeoh => {
                    let (_, _, dm) = yeoh::moduli(pb);
                    (yeoh::terms_sensitivity(k.i1, j), dm[j], dm[j])
                }
                Law::MooneyRivlin => {
                    let (_, _, dm) = mooney_rivlin::moduli(pb);
                    (mooney_rivlin::terms_sensitivity(k.i1, k.i2, j), dm[j], mooney_rivlin::DS0[j])
                }
                Law::Ogden { .. } => unreachable!("handled above"),
            };
            let dl = r * dmu + if j == nu_at { dl_dnu_extra } else { 0.0 };
            dp[j] = k.f * (2.0 * df1) + i2f * (2.0 * df2) + k.g * (-ds0 + dl * k.ln_j);
            de[j] = df - ds0 * k.ln_j + dl * l2;
        }
        Ok(())
    }

    /// Strain energy density `ψ(F)` (J/m³) on the primary loading path.
    ///
    /// # Errors
    /// [`StructureError::Domain`] when `det F ≤ 0` or `F` is outside the law's domain.
    pub fn energy(&self, p: &[f64], f: &Matrix3<f64>) -> Result<f64, StructureError> {
        self.energy_with_history(p, f, 0.0)
    }

    /// First Piola–Kirchhoff stress `P(F)` (Pa) on the primary loading path.
    ///
    /// # Errors
    /// As [`energy`](Self::energy).
    pub fn stress(&self, p: &[f64], f: &Matrix3<f64>) -> Result<Matrix3<f64>, StructureError> {
        Ok(self.evaluate(p, f, 0.0, false)?.1)
    }

    /// Stress and tangent `∂P/∂F` (Pa) on the primary loading path.
    ///
    /// # Errors
    /// As [`energy`](Self::energy).
    pub fn stress_tangent(&self, p: &[f64], f: &Matrix3<f64>) -> Result<(Matrix3<f64>, Tangent9), StructureError> {
        let (_, s, t) = self.evaluate(p, f, 0.0, true)?;
        Ok((s, t.expect("requested")))
    }

    /// Energy with the Mullins history variable `w_max_j_per_m3` (the largest base energy seen
    /// so far; ignored without Mullins).
    ///
    /// # Errors
    /// As [`energy`](Self::energy).
    pub fn energy_with_history(&self, p: &[f64], f: &Matrix3<f64>, w_max_j_per_m3: f64) -> Result<f64, StructureError> {
        let k = self.kinematics(f)?;
        let (w0, _, _) = self.base(p, &k, false)?;
        if !self.mullins {
            return Ok(w0);
        }
        Ok(mullins::energy(&p[self.base_len()..], w0, w_max_j_per_m3))
    }

    /// `(ψ, P, ∂P/∂F if asked)` with the Mullins history variable.
    ///
    /// # Errors
    /// As [`energy`](Self::energy).
    pub fn evaluate(
        &self,
        p: &[f64],
        f: &Matrix3<f64>,
        w_max_j_per_m3: f64,
        want_tangent: bool,
    ) -> Result<(f64, Matrix3<f64>, Option<Tangent9>), StructureError> {
        let k = self.kinematics(f)?;
        let (w0, p0, a0) = self.base(p, &k, want_tangent)?;
        if !self.mullins {
            return Ok((w0, p0, a0));
        }
        let mp = &p[self.base_len()..];
        let (eta, deta) = mullins::softening(mp, w0, w_max_j_per_m3);
        let energy = mullins::energy(mp, w0, w_max_j_per_m3);
        let tangent = a0.map(|a| {
            let mut t = a * eta;
            if deta != 0.0 {
                let pv = SMatrix::<f64, 9, 1>::from_row_slice(p0.transpose().as_slice());
                t += pv * pv.transpose() * deta;
            }
            t
        });
        Ok((energy, p0 * eta, tangent))
    }

    /// `∂P/∂p_j` (into `dp`, one per parameter) and `∂ψ/∂p_j` (into `de`) at `F`, with the
    /// Mullins history variable held fixed.
    ///
    /// # Errors
    /// As [`energy`](Self::energy).
    pub fn sensitivity(
        &self,
        p: &[f64],
        f: &Matrix3<f64>,
        w_max_j_per_m3: f64,
        dp: &mut [Matrix3<f64>],
        de: &mut [f64],
    ) -> Result<(), StructureError> {
        let k = self.kinematics(f)?;
        let n = self.base_len();
        self.base_sensitivity(p, &k, &mut dp[..n], &mut de[..n])?;
        if !self.mullins {
            return Ok(());
        }
        let (w0, p0, _) = self.base(p, &k, false)?;
        let mp = &p[n..];
        let (eta, deta) = mullins::softening(mp, w0, w_max_j_per_m3);
        for j in 0..n {
            // P = η(W0) P0: both factors depend on the base parameters.
            dp[j] = dp[j] * eta + p0 * (deta * de[j]);
            de[j] *= eta;
        }
        let (deta_dm, de_dm) = mullins::parameter_sensitivity(mp, w0, w_max_j_per_m3);
        for q in 0..3 {
            dp[n + q] = p0 * deta_dm[q];
            de[n + q] = de_dm[q];
        }
        Ok(())
    }
}

#[cfg(test)]
mod coupon_tests;
#[cfg(test)]
pub(crate) mod tests;
