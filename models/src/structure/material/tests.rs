use super::homogeneous::{CouponMode, coupon_curve};
use super::*;

/// One instance of every law (and Mullins on two bases), with valid parameters.
pub(crate) fn catalogue() -> Vec<(Material, Vec<f64>, f64)> {
    let nh = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.45)]).unwrap();
    let gent = Material::from_params("gent", &[("E", 0.3e6), ("nu", 0.4), ("Jm", 5.0)]).unwrap();
    let yeoh = Material::from_params("yeoh", &[("C10", 4e4), ("C20", -2e3), ("C30", 300.0), ("nu", 0.45)]).unwrap();
    let mr = Material::from_params("mooney-rivlin", &[("C10", 3e4), ("C01", 1e4), ("nu", 0.4)]).unwrap();
    let ogden = Material::from_params(
        "ogden",
        &[
            ("mu1", 6.3e5),
            ("alpha1", 1.3),
            ("mu2", 1.2e3),
            ("alpha2", 5.0),
            ("mu3", -1e4),
            ("alpha3", -2.0),
            ("nu", 0.45),
        ],
    )
    .unwrap();
    let ogden1 = Material::from_params("ogden", &[("mu1", 5e4), ("alpha1", 2.5), ("nu", 0.3)]).unwrap();
    let mullins = Material::from_params_with_base(
        "mullins",
        Some("neo_hookean"),
        &[("E", 0.22e6), ("nu", 0.45), ("r", 1.5), ("m", 2e3), ("beta", 0.1)],
    )
    .unwrap();
    let mullins_og = Material::from_params_with_base(
        "mullins",
        Some("ogden"),
        &[("mu1", 5e4), ("alpha1", 2.5), ("nu", 0.3), ("r", 2.0), ("m", 1e3), ("beta", 0.2)],
    )
    .unwrap();
    vec![
        (nh.0, nh.1, 0.0),
        (gent.0, gent.1, 0.0),
        (yeoh.0, yeoh.1, 0.0),
        (mr.0, mr.1, 0.0),
        (ogden.0, ogden.1, 0.0),
        (ogden1.0, ogden1.1, 0.0),
        (mullins.0, mullins.1, 3e4),
        (mullins_og.0, mullins_og.1, 2e4),
    ]
}

pub(crate) fn test_f(seed: u64) -> Matrix3<f64> {
    // A deterministic, well-conditioned deformation gradient with distinct stretches.
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut next = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    Matrix3::identity() + Matrix3::from_fn(|_, _| 0.3 * next())
}

fn fd(h: f64, f: impl Fn(f64) -> f64) -> f64 {
    (f(h) - f(-h)) / (2.0 * h)
}

#[test]
fn every_law_is_stress_free_at_identity() {
    for (m, p, _) in catalogue() {
        let s = m.stress(&p, &Matrix3::identity()).unwrap();
        assert!(s.norm() < 1e-9 * m.shear_modulus_pa(&p), "{m}: P(I) = {s}");
    }
}

#[test]
fn stress_is_the_energy_gradient_and_tangent_the_stress_gradient() {
    for (m, p, w) in catalogue() {
        for seed in 0..3 {
            let f0 = test_f(seed);
            let (_, pk, a) = m.evaluate(&p, &f0, w, true).unwrap();
            let a = a.unwrap();
            let scale = m.shear_modulus_pa(&p);
            for k in 0..3 {
                for l in 0..3 {
                    let shifted = |h: f64| {
                        let mut f = f0;
                        f[(k, l)] += h;
                        f
                    };
                    let d = fd(1e-6, |h| m.energy_with_history(&p, &shifted(h), w).unwrap());
                    assert!((d - pk[(k, l)]).abs() < 1e-6 * scale, "{m} dpsi/dF[{k}{l}] {d} vs {}", pk[(k, l)]);
                    for i in 0..3 {
                        for j in 0..3 {
                            let d = fd(1e-6, |h| m.evaluate(&p, &shifted(h), w, false).unwrap().1[(i, j)]);
                            let want = a[(3 * i + j, 3 * k + l)];
                            assert!((d - want).abs() < 1e-5 * scale, "{m} A[{i}{j},{k}{l}] fd {d} vs {want}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn tangent_is_accurate_at_repeated_stretches() {
    // Ogden's spectral form at F = I and at an equibiaxial state (two equal eigenvalues).
    for (m, p, w) in catalogue() {
        for f0 in [Matrix3::identity(), Matrix3::from_diagonal(&nalgebra::Vector3::new(1.2, 1.2, 0.8))] {
            let (_, _, a) = m.evaluate(&p, &f0, w, true).unwrap();
            let a = a.unwrap();
            let scale = m.shear_modulus_pa(&p).max(1.0);
            for k in 0..3 {
                for l in 0..3 {
                    for i in 0..3 {
                        for j in 0..3 {
                            let d = fd(1e-6, |h| {
                                let mut f = f0;
                                f[(k, l)] += h;
                                m.evaluate(&p, &f, w, false).unwrap().1[(i, j)]
                            });
                            let want = a[(3 * i + j, 3 * k + l)];
                            assert!((d - want).abs() < 1e-4 * scale, "{m} at {f0}: A[{i}{j},{k}{l}] {d} vs {want}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn parameter_sensitivities_match_finite_differences() {
    for (m, p, w) in catalogue() {
        let f0 = test_f(7);
        let n = m.n_params();
        let mut dp = vec![Matrix3::zeros(); n];
        let mut de = vec![0.0; n];
        m.sensitivity(&p, &f0, w, &mut dp, &mut de).unwrap();
        let p_scale = m.stress(&p, &f0).unwrap().norm();
        for k in 0..n {
            let h = 1e-6 * p[k].abs().max(1e-3);
            let at = |s: f64| {
                let mut q = p.clone();
                q[k] += s;
                q
            };
            let de_fd = fd(h, |s| m.energy_with_history(&at(s), &f0, w).unwrap());
            let scale_e = de.iter().map(|v| v.abs()).fold(de_fd.abs(), f64::max).max(1e-12);
            assert!(
                (de_fd - de[k]).abs() < 1e-6 * scale_e + 1e-7 * de_fd.abs(),
                "{m} dpsi/d{}: {de_fd} vs {}",
                m.keys()[k],
                de[k]
            );
            for i in 0..3 {
                for j in 0..3 {
                    let d = fd(h, |s| m.evaluate(&at(s), &f0, w, false).unwrap().1[(i, j)]);
                    let scale = dp[k].norm().max(d.abs()).max(1e-12);
                    // Rounding of the central difference itself: ε·|P|/h.
                    let noise = 1e-15 * p_scale / h;
                    assert!(
                        (d - dp[k][(i, j)]).abs() < 1e-6 * scale + noise,
                        "{m} dP[{i}{j}]/d{}: {d} vs {}",
                        m.keys()[k],
                        dp[k][(i, j)]
                    );
                }
            }
        }
    }
}

#[test]
fn invalid_parameters_are_refused_with_the_key() {
    type Case<'a> = (&'a str, Vec<(&'a str, f64)>, &'a str);
    let cases: Vec<Case> = vec![
        ("neo_hookean", vec![("E", -1.0), ("nu", 0.3)], "E"),
        ("neo_hookean", vec![("E", 1e5), ("nu", 0.5)], "nu"),
        ("neo_hookean", vec![("E", 1e5), ("nu", 0.7)], "nu"),
        ("gent", vec![("E", 1e5), ("nu", 0.3), ("Jm", 0.0)], "Jm"),
        ("yeoh", vec![("C10", 0.0), ("C20", 1.0), ("C30", 1.0), ("nu", 0.3)], "C10"),
        ("mooney_rivlin", vec![("C10", -2.0), ("C01", 1.0), ("nu", 0.3)], "C10"),
        ("ogden", vec![("mu1", 1e4), ("alpha1", -2.0), ("nu", 0.3)], "mu1"),
    ];
    for (name, params, key) in cases {
        match Material::from_params(name, &params) {
            Err(StructureError::InvalidParameter { key: k, .. }) => assert_eq!(k, key, "{name}"),
            other => panic!("{name}: expected an invalid-parameter error, got {other:?}"),
        }
    }
    let msg = Material::from_params("neo_hookean", &[("E", 1e5), ("nu", 0.5)]).unwrap_err().to_string();
    assert!(msg.contains("nu = 0.5") && msg.contains("below 0.5"), "{msg}");
    assert!(matches!(Material::from_params("rubber", &[]), Err(StructureError::UnknownMaterial(_))));
    assert!(matches!(
        Material::from_params("neo_hookean", &[("E", 1e5)]),
        Err(StructureError::MissingParameter { .. })
    ));
    assert!(matches!(
        Material::from_params("neo_hookean", &[("E", 1e5), ("nu", 0.3), ("mu", 1.0)]),
        Err(StructureError::UnknownParameter { .. })
    ));
}

#[test]
fn inverted_and_over_stretched_states_are_domain_errors() {
    let (m, p) = Material::from_params("neo_hookean", &[("E", 1e5), ("nu", 0.3)]).unwrap();
    let inverted = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, -0.5));
    assert!(matches!(m.stress(&p, &inverted), Err(StructureError::Domain { .. })));
    let (g, q) = Material::from_params("gent", &[("E", 1e5), ("nu", 0.3), ("Jm", 1.0)]).unwrap();
    let far = Matrix3::from_diagonal(&nalgebra::Vector3::new(2.0, 1.0, 1.0));
    assert!(matches!(g.stress(&q, &far), Err(StructureError::Domain { .. })));
}

/// Closed-form incompressible nominal stresses (Pa) for each law and mode.
fn analytic(m: &Material, p: &[f64], mode: CouponMode, l: f64) -> f64 {
    // Principal stretches of the incompressible kinematics, and dλ₂/dλ, dλ₃/dλ along the path.
    let (l2, l3, weight) = match mode {
        CouponMode::Uniaxial => (l.powf(-0.5), l.powf(-0.5), 1.0),
        CouponMode::Equibiaxial => (l, l.powi(-2), 0.5),
        CouponMode::PureShear => (1.0, 1.0 / l, 1.0),
    };
    // Nominal stress = weight · dW/dλ along the constrained path (the constraint does no work);
    // dW/dλ by the chain rule through the principal stretches.
    let (d2, d3) = match mode {
        CouponMode::Uniaxial => (-0.5 * l.powf(-1.5), -0.5 * l.powf(-1.5)),
        CouponMode::Equibiaxial => (1.0, -2.0 * l.powi(-3)),
        CouponMode::PureShear => (0.0, -1.0 / (l * l)),
    };
    let s = [l, l2, l3];
    let ds = [1.0, d2, d3];
    let i1: f64 = s.iter().map(|x| x * x).sum();
    let di1: f64 = s.iter().zip(&ds).map(|(x, d)| 2.0 * x * d).sum();
    // I₂ = Σ 1/λᵢ² when J = 1.
    let di2: f64 = s.iter().zip(&ds).map(|(x, d)| -2.0 * d / (x * x * x)).sum();
    weight
        * match m.law {
            Law::NeoHookean => {
                let mu = p[0] / (2.0 * (1.0 + p[1]));
                0.5 * mu * di1
            }
            Law::Gent => {
                let mu = p[0] / (2.0 * (1.0 + p[1]));
                0.5 * mu * p[2] / (p[2] - (i1 - 3.0)) * di1
            }
            Law::Yeoh => {
                let x = i1 - 3.0;
                (p[0] + 2.0 * p[1] * x + 3.0 * p[2] * x * x) * di1
            }
            Law::MooneyRivlin => p[0] * di1 + p[1] * di2,
            Law::Ogden { terms } => (0..terms)
                .map(|t| {
                    let (mu, a) = (p[2 * t], p[2 * t + 1]);
                    mu * s.iter().zip(&ds).map(|(x, d)| x.powf(a - 1.0) * d).sum::<f64>()
                })
                .sum(),
        }
}

#[test]
fn incompressible_coupons_match_the_closed_forms() {
    let stretches: Vec<f64> = (0..12).map(|i| 0.7 + 0.1 * i as f64).collect();
    for (m, p, _) in catalogue().into_iter().filter(|(m, _, _)| !m.mullins) {
        for mode in [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear] {
            let stretches: Vec<f64> = if m.law == Law::Gent { stretches[..8].to_vec() } else { stretches.clone() };
            let curve = coupon_curve(&m, &p, mode, &stretches, true).unwrap();
            for pt in curve {
                let want = analytic(&m, &p, mode, pt.stretch);
                let scale = m.shear_modulus_pa(&p);
                assert!(
                    (pt.nominal_stress_pa - want).abs() < 1e-9 * scale,
                    "{m} {mode} at {}: {} vs {want}",
                    pt.stretch,
                    pt.nominal_stress_pa
                );
            }
        }
    }
}

#[test]
fn compressible_coupons_have_free_lateral_faces_and_small_strain_moduli() {
    let (m, p) = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.3)]).unwrap();
    let eps = 1e-6;
    let pt = coupon_curve(&m, &p, CouponMode::Uniaxial, &[1.0 + eps], false).unwrap()[0];
    assert!((pt.nominal_stress_pa / eps - 0.22e6).abs() < 1e-4 * 0.22e6, "E = {}", pt.nominal_stress_pa / eps);
    assert!(((1.0 - pt.lateral_stretch) / eps - 0.3).abs() < 1e-4, "nu = {}", (1.0 - pt.lateral_stretch) / eps);
    for (m, p, _) in catalogue() {
        for mode in [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear] {
            let curve = coupon_curve(&m, &p, mode, &[1.05, 1.2, 1.4], false).unwrap();
            for pt in curve {
                let f = match mode {
                    CouponMode::Uniaxial => Matrix3::from_diagonal(&nalgebra::Vector3::new(
                        pt.stretch,
                        pt.lateral_stretch,
                        pt.lateral_stretch,
                    )),
                    CouponMode::Equibiaxial => {
                        Matrix3::from_diagonal(&nalgebra::Vector3::new(pt.stretch, pt.stretch, pt.lateral_stretch))
                    }
                    CouponMode::PureShear => {
                        Matrix3::from_diagonal(&nalgebra::Vector3::new(pt.stretch, 1.0, pt.lateral_stretch))
                    }
                };
                let s = m.stress(&p, &f).unwrap();
                let free = if mode == CouponMode::Uniaxial { 1 } else { 2 };
                assert!(
                    s[(free, free)].abs() < 1e-9 * m.shear_modulus_pa(&p),
                    "{m} {mode}: lateral P = {}",
                    s[(free, free)]
                );
                assert!(pt.nominal_stress_pa > 0.0);
            }
        }
    }
}

#[test]
fn nearly_incompressible_coupons_approach_the_incompressible_curve() {
    let (m, p) = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.49999)]).unwrap();
    let s = [1.5, 2.0];
    let c = coupon_curve(&m, &p, CouponMode::Uniaxial, &s, false).unwrap();
    let i = coupon_curve(&m, &p, CouponMode::Uniaxial, &s, true).unwrap();
    for (a, b) in c.iter().zip(&i) {
        assert!((a.nominal_stress_pa - b.nominal_stress_pa).abs() < 1e-3 * b.nominal_stress_pa);
    }
}

#[test]
fn mullins_softens_unloading_and_not_loading() {
    let (base, pb) = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.45)]).unwrap();
    let (m, p) = Material::from_params_with_base(
        "mullins",
        Some("neo-hookean"),
        &[("E", 0.22e6), ("nu", 0.45), ("r", 1.5), ("m", 5e3), ("beta", 0.1)],
    )
    .unwrap();
    let path = [1.2, 1.5, 2.0, 1.5, 1.2, 1.5, 2.0, 2.2];
    let soft = coupon_curve(&m, &p, CouponMode::Uniaxial, &path, true).unwrap();
    let hard = coupon_curve(&base, &pb, CouponMode::Uniaxial, &path, true).unwrap();
    for k in [0, 1, 2, 7] {
        assert!((soft[k].nominal_stress_pa - hard[k].nominal_stress_pa).abs() < 1e-9 * hard[k].nominal_stress_pa);
    }
    for k in [3, 4, 5] {
        assert!(soft[k].nominal_stress_pa < 0.99 * hard[k].nominal_stress_pa, "point {k} not softened");
    }
    // Reloading to the earlier maximum returns to the primary curve.
    assert!((soft[6].nominal_stress_pa - hard[6].nominal_stress_pa).abs() < 1e-9 * hard[6].nominal_stress_pa);
}
