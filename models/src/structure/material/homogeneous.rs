//! Homogeneous deformations for coupon tests — uniaxial, equibiaxial and pure shear — through
//! the same material code as the finite elements.
//!
//! The loading axis is 1. Incompressible runs use the exact kinematics
//! (`diag(λ, λ^{−1/2}, λ^{−1/2})`, `diag(λ, λ, λ^{−2})`, `diag(λ, 1, λ^{−1})`) with the
//! hydrostatic pressure fixed by the traction-free lateral face; compressible runs solve the
//! lateral stretch so that face is traction free. The result is the nominal (first
//! Piola–Kirchhoff) stress `P₁₁` in Pa. With Mullins softening the history variable follows
//! the sequence of stretches (the row order is the loading history).

use super::Material;
use crate::structure::{DomainViolation, MeshPart, SolverReport, StructureError};
use nalgebra::Matrix3;
use std::fmt;
use std::str::FromStr;

/// A homogeneous coupon deformation.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum CouponMode {
    /// Stretch along 1, faces 2 and 3 traction free.
    Uniaxial,
    /// Equal stretch along 1 and 2, face 3 traction free.
    Equibiaxial,
    /// Stretch along 1, direction 2 held at stretch 1, face 3 traction free.
    PureShear,
}

impl CouponMode {
    /// The `CLI.md` name (`uniaxial`, `equibiaxial`, `pure-shear`).
    pub fn name(self) -> &'static str {
        match self {
            CouponMode::Uniaxial => "uniaxial",
            CouponMode::Equibiaxial => "equibiaxial",
            CouponMode::PureShear => "pure-shear",
        }
    }
}

impl fmt::Display for CouponMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for CouponMode {
    type Err = StructureError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.replace('_', "-").to_ascii_lowercase().as_str() {
            "uniaxial" => Ok(CouponMode::Uniaxial),
            "equibiaxial" => Ok(CouponMode::Equibiaxial),
            "pure-shear" => Ok(CouponMode::PureShear),
            _ => Err(StructureError::mesh(
                MeshPart::Problem,
                format!("unknown coupon mode '{s}' (uniaxial, equibiaxial, pure-shear)"),
            )),
        }
    }
}

/// One point of a coupon curve.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct CouponPoint {
    /// Stretch along the loading axis (dimensionless).
    pub stretch: f64,
    /// Nominal stress `P₁₁` (Pa).
    pub nominal_stress_pa: f64,
    /// The stretch of the traction-free direction (dimensionless).
    pub lateral_stretch: f64,
}

/// Which diagonal entries of `F` the lateral unknown sets, and which stress component is free.
fn lateral(mode: CouponMode) -> (&'static [usize], usize) {
    match mode {
        CouponMode::Uniaxial => (&[1, 2], 1),
        CouponMode::Equibiaxial | CouponMode::PureShear => (&[2], 2),
    }
}

fn kinematics(mode: CouponMode, stretch: f64, lateral_stretch: f64) -> Matrix3<f64> {
    let (l, a) = (stretch, lateral_stretch);
    match mode {
        CouponMode::Uniaxial => Matrix3::from_diagonal(&nalgebra::Vector3::new(l, a, a)),
        CouponMode::Equibiaxial => Matrix3::from_diagonal(&nalgebra::Vector3::new(l, l, a)),
        CouponMode::PureShear => Matrix3::from_diagonal(&nalgebra::Vector3::new(l, 1.0, a)),
    }
}

fn incompressible_lateral(mode: CouponMode, stretch: f64) -> f64 {
    match mode {
        CouponMode::Uniaxial => stretch.powf(-0.5),
        CouponMode::Equibiaxial => stretch.powi(-2),
        CouponMode::PureShear => 1.0 / stretch,
    }
}

/// The nominal stress curve of `material` with parameters `p` at the given stretches (the
/// loading history, in order).
///
/// # Errors
/// [`StructureError::InvalidParameter`] for invalid parameters,
/// [`StructureError::Domain`] for a non-positive stretch or a stretch outside the law's domain,
/// [`StructureError::NotConverged`] if the lateral stretch cannot be found.
pub fn coupon_curve(
    material: &Material,
    p: &[f64],
    mode: CouponMode,
    stretches: &[f64],
    incompressible: bool,
) -> Result<Vec<CouponPoint>, StructureError> {
    material.validate(p)?;
    let mut w_max = 0.0_f64;
    // The first point starts from the incompressible lateral stretch, later ones from the
    // previous point's (a zero guess selects the former).
    let mut lateral_guess = 0.0;
    let mut out = Vec::with_capacity(stretches.len());
    let (set, free) = lateral(mode);
    for &stretch in stretches {
        if !(stretch > 0.0 && stretch.is_finite()) {
            return Err(StructureError::domain(DomainViolation::NonPositiveStretch { stretch }));
        }
        let (a, f) = if incompressible {
            let a = incompressible_lateral(mode, stretch);
            (a, kinematics(mode, stretch, a))
        } else {
            let a = solve_lateral(material, p, mode, stretch, lateral_guess, w_max, set, free)?;
            lateral_guess = a;
            (a, kinematics(mode, stretch, a))
        };
        let (_, pk, _) = material.evaluate(p, &f, w_max, false)?;
        let nominal = if incompressible {
            // P = ∂ψ/∂F − q F⁻ᵀ with q from the traction-free face.
            let q = pk[(free, free)] * f[(free, free)];
            pk[(0, 0)] - q / f[(0, 0)]
        } else {
            pk[(0, 0)]
        };
        let w0 = Material { mullins: false, ..*material }.energy(p, &f)?;
        // Overflowing parameters (E = 1e308) or stretches far outside the law's range give
        // infinities or NaN here, not an error: refuse them naming the point and parameters.
        if !(nominal.is_finite() && a.is_finite() && w0.is_finite()) {
            return Err(StructureError::domain(DomainViolation::NonFiniteStress {
                stretch,
                nominal_stress_pa: nominal,
                lateral_stretch: a,
                material: material.to_string(),
                params: p.to_vec(),
            }));
        }
        w_max = w_max.max(w0);
        out.push(CouponPoint { stretch, nominal_stress_pa: nominal, lateral_stretch: a });
    }
    Ok(out)
}

/// The lateral stretch `a` with `P_free(a) = 0`: safeguarded Newton in `ln a` on the Kirchhoff
/// stress `τ_free = a·P_free` inside a sign-change bracket.
///
/// The nominal stress itself is a poor residual: for the compressible forms
/// `a·P_free = dev − s₀ + λ ln J` (λ the Lamé modulus), so `P_free` carries `λ ln J / a`,
/// which falls with `a` wherever `ln J > 1`. An equibiaxial stretch of 2 from the guess
/// `a = 1` (the old start) has `J = 4`: `∂P_free/∂a < 0` there for λ ≫ μ, Newton walks away
/// from the root (`a ≈ 1/4`), and the descent on `|P_free|` never reaches a sign change — it
/// stalled with `P_free > 0` at `a ≈ 3.8` (ν = 0.45) or `a ≈ 46` (ν = 0.499). `τ_free` is
/// increasing in `a` for the neo-Hookean (`2μa² + λ` per unit `ln a`); for any law the
/// bracket, found by doubling or halving `a` from the guess, keeps the iteration on a sign
/// change, with bisection (in `ln a`) whenever the Newton step leaves it. A state outside
/// the law's domain above the guess (Gent chain locking, where `τ → +∞`) counts as `τ > 0`.
#[allow(clippy::too_many_arguments)]
fn solve_lateral(
    material: &Material,
    p: &[f64],
    mode: CouponMode,
    stretch: f64,
    guess: f64,
    w_max: f64,
    set: &[usize],
    free: usize,
) -> Result<f64, StructureError> {
    let mu = material.shear_modulus_pa(p);
    // (τ_free, dτ_free/d ln a) at a.
    let evaluations = std::cell::Cell::new(0);
    let residual = |a: f64| -> Result<(f64, f64), StructureError> {
        evaluations.set(evaluations.get() + 1);
        let f = kinematics(mode, stretch, a);
        let (_, pk, t) = material.evaluate(p, &f, w_max, true)?;
        let t = t.expect("requested");
        let row = 4 * free;
        let slope: f64 = set.iter().map(|&d| t[(row, 4 * d)]).sum();
        let pf = pk[(free, free)];
        Ok((a * pf, a * (pf + a * slope)))
    };
    let stalled = |a: f64, r: f64| StructureError::NotConverged {
        solve: format!("{mode} at stretch {stretch}: no traction-free lateral stretch found"),
        report: SolverReport {
            iterations: evaluations.get(),
            unknown: "a",
            last_iterate: a,
            residual_name: "τ",
            residual: r,
            residual_unit: "Pa",
        },
    };
    let a0 = if guess > 0.0 && guess.is_finite() { guess } else { incompressible_lateral(mode, stretch) };
    let (r0, d0) = residual(a0)?;
    // Bracket [lo, hi] in ln a with τ(lo) < 0 < τ(hi) (hi may be a domain error above).
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut x, mut r, mut d) = (a0.ln(), r0, d0);
    if r < 0.0 {
        lo = x;
    } else {
        hi = x;
    }
    let mut probe = x;
    for _ in 0..60 {
        if lo.is_finite() && hi.is_finite() {
            break;
        }
        probe += if lo.is_finite() { std::f64::consts::LN_2 } else { -std::f64::consts::LN_2 };
        match residual(probe.exp()) {
            Ok((rp, dp)) => {
                if rp < 0.0 {
                    lo = probe;
                } else {
                    hi = probe;
                }
                if rp.abs() < r.abs() {
                    (x, r, d) = (probe, rp, dp);
                }
            }
            // Only stretching the free direction can leave the domain (det F > 0 for a > 0).
            Err(StructureError::Domain { .. }) if lo.is_finite() => hi = probe,
            Err(e) => return Err(e),
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(stalled(x.exp(), r));
    }
    for _ in 0..200 {
        let a = x.exp();
        // Stress resolution is set by the stiffest (volumetric) modulus, |dτ/d ln a|.
        if r.abs() <= 1e-13 * (mu * a).max(d.abs()) || hi - lo <= 4.0 * f64::EPSILON * x.abs().max(1.0) {
            return Ok(a);
        }
        let newton = x - r / d;
        let next = if d > 0.0 && newton > lo && newton < hi { newton } else { 0.5 * (lo + hi) };
        if (next - x).abs() <= 4.0 * f64::EPSILON * x.abs().max(1.0) {
            return Ok(a);
        }
        match residual(next.exp()) {
            Ok((rn, dn)) => {
                if rn < 0.0 {
                    lo = next;
                } else {
                    hi = next;
                }
                (x, r, d) = (next, rn, dn);
            }
            Err(StructureError::Domain { .. }) => hi = next,
            Err(e) => return Err(e),
        }
    }
    Err(stalled(x.exp(), r))
}
