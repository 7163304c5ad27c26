//! Coupons at single large stretches (2 and 3), compressible and incompressible, for every law,
//! against an independent principal-stretch evaluation: closed forms for the incompressible
//! kinematics, and for the compressible ones the same laws with the traction-free lateral
//! stretch found by bisection. Regression of the compressible equibiaxial coupon that stalled
//! at a single stretch of 2 (the lateral Newton started at `a = 1`, where `∂P₃₃/∂a < 0`).

use super::homogeneous::{CouponMode, coupon_curve};
use super::tests::catalogue;
use super::{Law, Material};

/// Principal Kirchhoff stresses `τᵢ = λᵢ ∂ψ/∂λᵢ` (Pa) of `ψ = ψ_dev − s₀ ln J + Λ/2 (ln J)²`,
/// written from each law's definition in principal stretches (no Mullins: on the primary path
/// of a single stretch the softening is inactive).
fn kirchhoff(m: &Material, p: &[f64], l: [f64; 3]) -> [f64; 3] {
    let j = l[0] * l[1] * l[2];
    let sq = l.map(|x| x * x);
    let i1: f64 = sq.iter().sum();
    let mu_e_nu = |e: f64, nu: f64| e / (2.0 * (1.0 + nu));
    // (μ, s₀, ν, dev τᵢ).
    let (mu, s0, nu, dev): (f64, f64, f64, [f64; 3]) = match m.law {
        Law::NeoHookean => {
            let mu = mu_e_nu(p[0], p[1]);
            (mu, mu, p[1], sq.map(|b| mu * b))
        }
        Law::Gent => {
            let mu = mu_e_nu(p[0], p[1]);
            let f1 = 0.5 * mu * p[2] / (p[2] - (i1 - 3.0));
            assert!(i1 - 3.0 < p[2], "reference state beyond the Gent limit");
            (mu, mu, p[1], sq.map(|b| 2.0 * f1 * b))
        }
        Law::Yeoh => {
            let x = i1 - 3.0;
            let f1 = p[0] + 2.0 * p[1] * x + 3.0 * p[2] * x * x;
            (2.0 * p[0], 2.0 * p[0], p[3], sq.map(|b| 2.0 * f1 * b))
        }
        Law::MooneyRivlin => {
            // τᵢ = 2C₁₀ bᵢ + 2C₀₁(I₁ bᵢ − bᵢ²).
            let (c10, c01) = (p[0], p[1]);
            (2.0 * (c10 + c01), 2.0 * c10 + 4.0 * c01, p[2], sq.map(|b| 2.0 * c10 * b + 2.0 * c01 * (i1 * b - b * b)))
        }
        Law::Ogden { terms } => {
            let mut dev = [0.0; 3];
            let (mut mu, mut s0) = (0.0, 0.0);
            for t in 0..terms {
                let (mp, ap) = (p[2 * t], p[2 * t + 1]);
                mu += 0.5 * mp * ap;
                s0 += mp;
                for i in 0..3 {
                    dev[i] += mp * l[i].powf(ap);
                }
            }
            (mu, s0, p[2 * terms], dev)
        }
    };
    let lame = 2.0 * mu * nu / (1.0 - 2.0 * nu);
    dev.map(|d| d - s0 + lame * j.ln())
}

/// The principal stretches of a coupon at `stretch` with lateral stretch `a`, and the index of
/// the traction-free direction.
fn stretches(mode: CouponMode, stretch: f64, a: f64) -> ([f64; 3], usize) {
    match mode {
        CouponMode::Uniaxial => ([stretch, a, a], 1),
        CouponMode::Equibiaxial => ([stretch, stretch, a], 2),
        CouponMode::PureShear => ([stretch, 1.0, a], 2),
    }
}

/// `(P₁₁, a)`: incompressible, `P₁₁ = (τ₁ − τ_free)/λ₁` (the pressure eliminated) on the exact
/// kinematics; compressible, `τ₁/λ₁` with `τ_free(a) = 0` by bisection in `ln a`.
fn reference(m: &Material, p: &[f64], mode: CouponMode, stretch: f64, incompressible: bool) -> (f64, f64) {
    if incompressible {
        let a = match mode {
            CouponMode::Uniaxial => 1.0 / stretch.sqrt(),
            CouponMode::Equibiaxial => 1.0 / (stretch * stretch),
            CouponMode::PureShear => 1.0 / stretch,
        };
        let (l, free) = stretches(mode, stretch, a);
        let t = kirchhoff(m, p, l);
        return ((t[0] - t[free]) / stretch, a);
    }
    let free_stress = |x: f64| {
        let (l, free) = stretches(mode, stretch, x.exp());
        kirchhoff(m, p, l)[free]
    };
    // A bracket below the incompressible value (compression of J) and above 1.
    let (mut lo, mut hi) = ((1e-3f64).ln(), (1.5f64).ln());
    assert!(free_stress(lo) < 0.0 && free_stress(hi) > 0.0, "{m} {mode} {stretch}: no reference bracket");
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if free_stress(mid) < 0.0 { lo = mid } else { hi = mid }
    }
    let a = (0.5 * (lo + hi)).exp();
    let (l, _) = stretches(mode, stretch, a);
    (kirchhoff(m, p, l)[0] / stretch, a)
}

/// The library catalogue with a Gent limit that admits stretch 3 in every mode
/// (`I₁ − 3 ≈ 15` equibiaxially), plus the paper's nearly incompressible neo-Hookean.
fn laws() -> Vec<(Material, Vec<f64>)> {
    let mut out: Vec<(Material, Vec<f64>)> = catalogue().into_iter().map(|(m, p, _)| (m, p)).collect();
    for (m, p) in out.iter_mut() {
        if m.law == Law::Gent {
            p[2] = 50.0;
        }
    }
    out.push(Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.499)]).unwrap());
    out.push(Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.3)]).unwrap());
    out
}

#[test]
fn coupons_at_single_large_stretches_match_the_principal_stretch_reference_for_every_law() {
    let modes = [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear];
    let mut failures = Vec::new();
    let mut checked = 0;
    for (m, p) in laws() {
        let mu = m.shear_modulus_pa(&p);
        for mode in modes {
            for stretch in [2.0, 3.0] {
                for incompressible in [false, true] {
                    let (want, a_want) = reference(&m, &p, mode, stretch, incompressible);
                    let label = format!("{m} {p:?} {mode} at {stretch}, incompressible {incompressible}");
                    match coupon_curve(&m, &p, mode, &[stretch], incompressible) {
                        Ok(c) => {
                            let got = c[0];
                            checked += 1;
                            let tol = 1e-9 * mu.max(want.abs());
                            if (got.nominal_stress_pa - want).abs() > tol || (got.lateral_stretch - a_want).abs() > 1e-9
                            {
                                failures.push(format!(
                                    "{label}: P {} vs {want}, a {} vs {a_want}",
                                    got.nominal_stress_pa, got.lateral_stretch
                                ));
                            }
                        }
                        Err(e) => failures.push(format!("{label}: {e}")),
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} coupons wrong:\n{}", failures.len(), checked, failures.join("\n"));
}

/// A curve through the same stretches reaches the same states as the single points (the
/// continuation guess changes nothing but the start), loading and unloading.
#[test]
fn coupon_curves_agree_with_single_points_loading_and_unloading() {
    let path = [1.0, 1.5, 2.0, 3.0, 2.0, 1.2];
    for (m, p) in laws().into_iter().filter(|(m, _)| !m.mullins) {
        for mode in [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear] {
            let curve = coupon_curve(&m, &p, mode, &path, false).unwrap_or_else(|e| panic!("{m} {mode}: {e}"));
            for pt in curve {
                let single = coupon_curve(&m, &p, mode, &[pt.stretch], false).unwrap()[0];
                let scale = m.shear_modulus_pa(&p).max(pt.nominal_stress_pa.abs());
                assert!(
                    (pt.nominal_stress_pa - single.nominal_stress_pa).abs() < 1e-9 * scale
                        && (pt.lateral_stretch - single.lateral_stretch).abs() < 1e-10,
                    "{m} {mode} at {}: curve {pt:?} vs single {single:?}",
                    pt.stretch
                );
            }
        }
    }
}

/// The neo-Hookean closed forms the reference reproduces (so it is not merely the library
/// again): incompressible `P = μ(λ − λ⁻²)`, `μ(λ − λ⁻⁵)`, `μ(λ − λ⁻³)`; compressible lateral
/// equations `μ(a² − 1) + Λ ln J = 0`.
#[test]
fn the_coupon_reference_reproduces_the_neo_hookean_closed_forms() {
    let (m, p) = Material::from_params("neo_hookean", &[("E", 0.3e6), ("nu", 0.45)]).unwrap();
    let mu = 0.3e6 / 2.9;
    let lame = 2.0 * mu * 0.45 / 0.1;
    for l in [2.0f64, 3.0] {
        let closed = [l - l.powi(-2), l - l.powi(-5), l - l.powi(-3)];
        for (k, mode) in [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear].into_iter().enumerate()
        {
            let (got, _) = reference(&m, &p, mode, l, true);
            assert!((got - mu * closed[k]).abs() < 1e-9 * mu, "{mode} at {l}: {got} vs {}", mu * closed[k]);
            let (pc, a) = reference(&m, &p, mode, l, false);
            let (s, free) = stretches(mode, l, a);
            let j = s[0] * s[1] * s[2];
            assert!((mu * (a * a - 1.0) + lame * j.ln()).abs() < 1e-8 * mu, "{mode} at {l}: lateral {a} {free}");
            assert!((pc - (mu * (l * l - 1.0) + lame * j.ln()) / l).abs() < 1e-8 * mu);
        }
    }
}
