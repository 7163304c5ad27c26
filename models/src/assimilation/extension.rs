//! The extension library: each candidate is nested in the baseline (neo-Hookean with Young's
//! modulus `E`) and reduces to it exactly at a documented null of its parameters.
//!
//! | name | fit parameters (null) | physical meaning |
//! |---|---|---|
//! | `gent` | `kappa = 1/J_m` (0, boundary) | Gent strain stiffening, `W = −μJ_m/2 ln(1 − (I₁−3)/J_m)` |
//! | `yeoh` | `c2 = C20·x/C10`, `c3 = C30·x²/C10` (0, 0) with `x` the largest `I₁ − 3` of the data | `W = C10 x + C20 x² + C30 x³` |
//! | `ogden` | `alpha_minus_2` (0) | one-term Ogden, `μ₁ = 2μ/α` |
//! | `mooney_rivlin` | `c01_fraction = C01/(C10 + C01)` (0) | `W = C10(I₁−3) + C01(I₂−3)` |
//! | `mullins` | `inv_r = 1/r` (0, boundary); `ln_m` (nuisance: undefined under the null) | Ogden–Roxburgh softening with `β = 0`, `m = W_s e^{ln_m}` |
//! | `viscoelastic` | `g` (0, boundary); `ln_tau` (nuisance) | one Prony term on the nominal stress: `P = Pₑ + g ∫ e^{−(t−s)/τ} dPₑ`, `τ = T e^{ln_tau}` |
//! | `deadband` | `p0_pa` (0, boundary) | `p_eff = s ln(1 + e^{(p − p₀)/s})`, `s = p₀/8` (→ `max(0, p)` at the null) |
//! | `angle_bias` | `ln_k`, `offset_rad` (0, 0) | `θ_obs = kθ + θ₀`, `k = e^{ln_k}` |
//! | `pressure_bias` | `ln_g`, `offset_pa` (0, 0) | `p_obs = g p + p_b`, `g = e^{ln_g}` |
//!
//! `W_s` is the largest base strain energy density of the data at the baseline modulus, `T`
//! the time span of the data. The first four change the material law (coupons and bending);
//! `mullins` needs rows that reload below an earlier maximum; `viscoelastic` needs `time_s`
//! (coupon experiments only); the last three are bending-only measurement effects.

use super::experiment::{Experiment, ExperimentKind};

/// A candidate extension of the baseline.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Extension {
    /// Gent strain stiffening.
    Gent,
    /// Yeoh (two higher-order terms).
    Yeoh,
    /// One-term Ogden.
    Ogden,
    /// Mooney–Rivlin (second invariant).
    MooneyRivlin,
    /// Ogden–Roxburgh softening on reloading.
    Mullins,
    /// One Prony term.
    Viscoelastic,
    /// Pressure threshold.
    Deadband,
    /// Angle gain and offset.
    AngleBias,
    /// Pressure-sensor gain and offset.
    PressureBias,
}

/// One fit parameter of a model.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ParamInfo {
    /// Name in reports.
    pub name: &'static str,
    /// Lower bound of the fit variable.
    pub lower: f64,
    /// Upper bound of the fit variable.
    pub upper: f64,
    /// The value at the null (the baseline).
    pub null: f64,
    /// Whether it is a nuisance parameter (undefined under the null; screened over a grid).
    pub nuisance: bool,
}

const fn p(name: &'static str, lower: f64, upper: f64, null: f64, nuisance: bool) -> ParamInfo {
    ParamInfo { name, lower, upper, null, nuisance }
}

const GENT: &[ParamInfo] = &[p("kappa", 0.0, f64::INFINITY, 0.0, false)];
const YEOH: &[ParamInfo] = &[p("c2", -3.0, 30.0, 0.0, false), p("c3", -1.0, 30.0, 0.0, false)];
const OGDEN: &[ParamInfo] = &[p("alpha_minus_2", -1.5, 10.0, 0.0, false)];
const MOONEY_RIVLIN: &[ParamInfo] = &[p("c01_fraction", -0.6, 0.95, 0.0, false)];
const MULLINS: &[ParamInfo] = &[p("inv_r", 0.0, 0.99, 0.0, false), p("ln_m", -7.0, 2.0, -1.5, true)];
const VISCOELASTIC: &[ParamInfo] = &[p("g", 0.0, 10.0, 0.0, false), p("ln_tau", -7.0, 2.5, -2.0, true)];
const DEADBAND: &[ParamInfo] = &[p("p0_pa", 0.0, f64::INFINITY, 0.0, false)];
// Gains as logarithms: with `ln E` they make the valley of equal `k/E` (or `g·E`) a straight
// line, which Levenberg–Marquardt crosses in a step rather than creeping along a curve.
const ANGLE_BIAS: &[ParamInfo] = &[p("ln_k", -2.3, 1.8, 0.0, false), p("offset_rad", -1.0, 1.0, 0.0, false)];
const PRESSURE_BIAS: &[ParamInfo] = &[p("ln_g", -2.3, 1.8, 0.0, false), p("offset_pa", -1e5, 1e5, 0.0, false)];

impl Extension {
    /// All extensions, in report order.
    pub const ALL: [Extension; 9] = [
        Extension::Gent,
        Extension::Yeoh,
        Extension::Ogden,
        Extension::MooneyRivlin,
        Extension::Mullins,
        Extension::Viscoelastic,
        Extension::Deadband,
        Extension::AngleBias,
        Extension::PressureBias,
    ];

    /// The `CLI.md` name.
    pub fn name(self) -> &'static str {
        match self {
            Extension::Gent => "gent",
            Extension::Yeoh => "yeoh",
            Extension::Ogden => "ogden",
            Extension::MooneyRivlin => "mooney_rivlin",
            Extension::Mullins => "mullins",
            Extension::Viscoelastic => "viscoelastic",
            Extension::Deadband => "deadband",
            Extension::AngleBias => "angle_bias",
            Extension::PressureBias => "pressure_bias",
        }
    }

    /// Parses a `CLI.md` name (kebab-case accepted).
    pub fn parse(name: &str) -> Option<Extension> {
        let n = name.replace('-', "_").to_ascii_lowercase();
        Extension::ALL.into_iter().find(|e| e.name() == n)
    }

    /// The extension's own fit parameters (after the baseline's `ln_E`).
    pub fn params(self) -> &'static [ParamInfo] {
        match self {
            Extension::Gent => GENT,
            Extension::Yeoh => YEOH,
            Extension::Ogden => OGDEN,
            Extension::MooneyRivlin => MOONEY_RIVLIN,
            Extension::Mullins => MULLINS,
            Extension::Viscoelastic => VISCOELASTIC,
            Extension::Deadband => DEADBAND,
            Extension::AngleBias => ANGLE_BIAS,
            Extension::PressureBias => PRESSURE_BIAS,
        }
    }

    /// Whether the null lies on the boundary of the parameter space (the likelihood-ratio
    /// reference is then `½χ²₀ + ½χ²₁`, or a bootstrap when nuisance parameters vanish too).
    pub fn boundary_null(self) -> bool {
        matches!(self, Extension::Gent | Extension::Mullins | Extension::Viscoelastic | Extension::Deadband)
    }

    /// Number of parameters that are tested (not nuisance).
    pub fn n_tested(self) -> usize {
        self.params().iter().filter(|p| !p.nuisance).count()
    }

    /// Whether the extension can be fitted to this experiment, and why not.
    pub fn applicability(self, e: &Experiment) -> Result<(), &'static str> {
        match (self, e.kind) {
            (Extension::Mullins, _) if !e.has_unloading() => {
                Err("needs a load history that returns below an earlier maximum")
            }
            (Extension::Viscoelastic, ExperimentKind::Bending) => Err("coupon experiments only"),
            (Extension::Viscoelastic, _) if !e.has_time => Err("needs time_s"),
            (Extension::Deadband | Extension::AngleBias | Extension::PressureBias, ExperimentKind::Coupon) => {
                Err("bending experiments only")
            }
            (Extension::Mullins, ExperimentKind::Bending) => Err("coupon experiments only in this version"),
            _ => Ok(()),
        }
    }
}

impl Extension {
    /// Whether the extension changes the material law (`gent`, `yeoh`, `ogden`,
    /// `mooney_rivlin`, `mullins`), as opposed to adding memory or a measurement effect.
    pub fn changes_law(self) -> bool {
        matches!(
            self,
            Extension::Gent | Extension::Yeoh | Extension::Ogden | Extension::MooneyRivlin | Extension::Mullins
        )
    }

    /// What a measurement effect acts on (`Some("pressure")` or `Some("angle")`).
    fn acts_on(self) -> Option<&'static str> {
        match self {
            Extension::Deadband | Extension::PressureBias => Some("pressure"),
            Extension::AngleBias => Some("angle"),
            _ => None,
        }
    }

    /// Whether `self` and `other` combine into a compound model of this experiment (two
    /// causes at once), and why not:
    ///
    /// - coupons: a stiffening law (`gent`, `yeoh`, `ogden`) with a second-invariant term
    ///   (`mooney_rivlin`: `P = (1 − f)P_law + f P_I₂`, incompressible kinematics), or any law
    ///   with `viscoelastic` memory;
    /// - bending: a law with a measurement effect, or an angle effect with a pressure effect
    ///   (the finite elements carry one law at a time, so two laws do not combine there).
    ///
    /// `mullins` does not combine in this version.
    pub fn combination(self, other: Extension, e: &Experiment) -> Result<(), &'static str> {
        use Extension::*;
        let (a, b) = if self <= other { (self, other) } else { (other, self) };
        if a == b {
            return Err("an extension does not combine with itself");
        }
        if a == Mullins || b == Mullins {
            return Err("mullins does not combine with another extension in this version");
        }
        match e.kind {
            ExperimentKind::Coupon => match (a, b) {
                (Gent | Yeoh | Ogden, MooneyRivlin) => Ok(()),
                (Gent | Yeoh | Ogden | MooneyRivlin, Viscoelastic) => Ok(()),
                _ => Err(
                    "not a combination of a stiffening law with a second-invariant term or with viscoelastic memory",
                ),
            },
            ExperimentKind::Bending => {
                if a.changes_law() && b.changes_law() {
                    return Err("the module model carries one material law at a time");
                }
                if a.acts_on().is_some() && a.acts_on() == b.acts_on() {
                    return Err("both act on the same measured quantity");
                }
                Ok(())
            }
        }
    }
}

impl std::fmt::Display for Extension {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
