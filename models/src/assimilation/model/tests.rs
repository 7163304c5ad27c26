use super::*;
use crate::assimilation::experiment::read_experiment;

fn coupon(cyclic: bool) -> Experiment {
    let mut text = String::from("mode,stretch,nominal_stress_pa,time_s\n");
    let mut t = 0.0;
    for mode in ["uniaxial", "equibiaxial", "pure-shear"] {
        let path: Vec<f64> = if cyclic {
            vec![1.0, 1.4, 1.8, 1.5, 1.2, 1.6, 2.0, 2.3, 1.9, 1.3, 1.7]
        } else {
            (0..8).map(|k| 1.0 + 0.25 * k as f64).collect()
        };
        for l in path {
            t += 0.7;
            text.push_str(&format!("{mode},{l},1.0,{t}\n"));
        }
    }
    read_experiment("t.csv", &text).unwrap()
}

fn spec(ext: Option<Extension>, e: &Experiment, incompressible: bool) -> ModelSpec {
    ModelSpec { extension: ext, second: None, nu: 0.45, incompressible, scales: scales_for(e, 1e6, 0.45) }
}

/// Central differences of the predictions against the analytic Jacobian.
fn check_jacobian(resp: &dyn Response, z: &[f64], tol: f64) {
    let n = resp.n_rows();
    let nz = z.len();
    let mut y = vec![0.0; n];
    let mut j = vec![0.0; n * nz];
    resp.evaluate(z, &mut y, Some(&mut j)).unwrap();
    let scale = y.iter().map(|v| v.abs()).fold(0.0, f64::max);
    for k in 0..nz {
        let h = 1e-6 * z[k].abs().max(1.0);
        let (mut zp, mut zm) = (z.to_vec(), z.to_vec());
        zp[k] += h;
        zm[k] -= h;
        let (mut yp, mut ym) = (vec![0.0; n], vec![0.0; n]);
        resp.evaluate(&zp, &mut yp, None).unwrap();
        resp.evaluate(&zm, &mut ym, None).unwrap();
        for i in 0..n {
            let fd = (yp[i] - ym[i]) / (2.0 * h);
            let a = j[i * nz + k];
            assert!(
                (a - fd).abs() <= tol * (fd.abs() + 1e-3 * scale),
                "{} column {k} row {i}: {a} vs {fd}",
                resp.name()
            );
        }
    }
}

#[test]
fn the_baseline_matches_the_material_library_coupon_curves() {
    let e = coupon(false);
    for incompressible in [true, false] {
        let r = CouponResponse::new(spec(None, &e, incompressible), &e).unwrap();
        let mut y = vec![0.0; r.n_rows()];
        r.evaluate(&[1e6f64.ln()], &mut y, None).unwrap();
        let (m, p) = Material::from_params("neo_hookean", &[("E", 1e6), ("nu", 0.45)]).unwrap();
        for (s, mode) in [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear].into_iter().enumerate()
        {
            let stretches: Vec<f64> = e.rows[8 * s..8 * s + 8].iter().map(|r| r.x).collect();
            let c = coupon_curve(&m, &p, mode, &stretches, incompressible).unwrap();
            for k in 0..8 {
                let want = c[k].nominal_stress_pa;
                assert!((want - y[8 * s + k]).abs() <= 1e-9 * want.abs().max(1.0), "{mode} {k}");
            }
        }
    }
}

#[test]
fn extensions_reduce_to_the_baseline_at_their_null() {
    let e = coupon(true);
    let base = CouponResponse::new(spec(None, &e, true), &e).unwrap();
    let mut y0 = vec![0.0; base.n_rows()];
    base.evaluate(&[1e6f64.ln()], &mut y0, None).unwrap();
    for ext in [
        Extension::Gent,
        Extension::Yeoh,
        Extension::Ogden,
        Extension::MooneyRivlin,
        Extension::Mullins,
        Extension::Viscoelastic,
    ] {
        let s = spec(Some(ext), &e, true);
        let mut z: Vec<f64> = s.params().iter().map(|p| p.null).collect();
        z[0] = 1e6f64.ln();
        let r = CouponResponse::new(s, &e).unwrap();
        let mut y = vec![0.0; r.n_rows()];
        r.evaluate(&z, &mut y, None).unwrap();
        for i in 0..y.len() {
            assert!((y[i] - y0[i]).abs() <= 1e-9 * y0[i].abs().max(1.0), "{ext} row {i}: {} vs {}", y[i], y0[i]);
        }
    }
}

#[test]
fn jacobians_match_finite_differences_at_and_away_from_the_null() {
    let e = coupon(true);
    for incompressible in [true, false] {
        for ext in [
            None,
            Some(Extension::Gent),
            Some(Extension::Yeoh),
            Some(Extension::Ogden),
            Some(Extension::MooneyRivlin),
            Some(Extension::Mullins),
            Some(Extension::Viscoelastic),
        ] {
            let s = spec(ext, &e, incompressible);
            let mut away: Vec<f64> = vec![1e6f64.ln()];
            let mut null: Vec<f64> = s.params().iter().map(|p| p.null).collect();
            null[0] = away[0];
            match ext {
                None => {}
                Some(Extension::Gent) => away.push(0.3 * s.kappa_max()),
                Some(Extension::Yeoh) => away.extend([-0.2, 0.3]),
                Some(Extension::Ogden) => away.push(1.3),
                Some(Extension::MooneyRivlin) => away.push(0.2),
                Some(Extension::Mullins) => away.extend([0.4, -1.0]),
                Some(Extension::Viscoelastic) => away.extend([0.5, -1.5]),
                _ => unreachable!(),
            }
            let r = CouponResponse::new(s, &e).unwrap();
            check_jacobian(&r, &away, 1e-5);
            // At Gent's null the derivative comes from κ = 1e-5/(I₁ − 3): accurate to ~1e-5.
            let tol = if ext == Some(Extension::Gent) { 1e-4 } else { 1e-5 };
            if !matches!(ext, Some(Extension::Gent | Extension::Mullins | Extension::Viscoelastic)) {
                check_jacobian(&r, &null, tol);
            }
        }
    }
}

#[test]
fn derivatives_at_boundary_nulls_are_one_sided_limits() {
    let e = coupon(true);
    for ext in [Extension::Gent, Extension::Mullins, Extension::Viscoelastic] {
        let s = spec(Some(ext), &e, true);
        let mut z: Vec<f64> = s.params().iter().map(|p| p.null).collect();
        z[0] = 1e6f64.ln();
        let r = CouponResponse::new(s, &e).unwrap();
        let n = r.n_rows();
        let nz = z.len();
        let (mut y0, mut y1, mut j) = (vec![0.0; n], vec![0.0; n], vec![0.0; n * nz]);
        r.evaluate(&z, &mut y0, Some(&mut j)).unwrap();
        let h = 1e-7;
        let mut zp = z.clone();
        zp[1] += h;
        r.evaluate(&zp, &mut y1, None).unwrap();
        let scale = y0.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let mut moved = 0.0_f64;
        for i in 0..n {
            let fd = (y1[i] - y0[i]) / h;
            moved = moved.max(fd.abs());
            assert!(
                (j[i * nz + 1] - fd).abs() <= 1e-4 * (fd.abs() + 1e-3 * scale),
                "{ext} row {i}: {} vs {fd}",
                j[i * nz + 1]
            );
        }
        assert!(moved > 1e-3 * scale, "{ext}: the tested parameter moves the predictions");
    }
}

/// A compound coupon model is the sum of its parts' strain energies: Gent with a
/// second-invariant share `f` against the material library's own Mooney–Rivlin and Gent laws
/// (`W = Gent((1 − f)μ, J_m) + C01 (I₂ − 3)` is their stresses' sum under incompressible
/// kinematics), and each part at its null reduces the compound to the other part alone.
#[test]
fn compound_coupon_models_add_their_parts() {
    let e = coupon(false);
    let s = spec(None, &e, true);
    let pair = s.with_pair(Extension::MooneyRivlin, Extension::Gent);
    assert_eq!((pair.extension, pair.second), (Some(Extension::Gent), Some(Extension::MooneyRivlin)));
    assert_eq!(pair.name(), "gent+mooney_rivlin");
    assert_eq!(pair.n_params(), 3);
    let r = CouponResponse::new(pair.clone(), &e).unwrap();
    let (ln_e, kappa, f) = (1e6f64.ln(), 0.05, 0.3);
    let mut y = vec![0.0; r.n_rows()];
    r.evaluate(&[ln_e, kappa, f], &mut y, None).unwrap();
    let mu = 1e6 / (2.0 * 1.45);
    let (gent, pg) =
        Material::from_params("gent", &[("E", (1.0 - f) * 1e6), ("nu", 0.45), ("Jm", 1.0 / kappa)]).unwrap();
    let (mr, pm) =
        Material::from_params("mooney_rivlin", &[("C10", 0.0), ("C01", f * mu / 2.0), ("nu", 0.45)]).unwrap();
    for (s_idx, mode) in [CouponMode::Uniaxial, CouponMode::Equibiaxial, CouponMode::PureShear].into_iter().enumerate()
    {
        let stretches: Vec<f64> = e.rows[8 * s_idx..8 * s_idx + 8].iter().map(|r| r.x).collect();
        let a = coupon_curve(&gent, &pg, mode, &stretches, true).unwrap();
        let b = coupon_curve(&mr, &pm, mode, &stretches, true).unwrap();
        for k in 0..8 {
            let want = a[k].nominal_stress_pa + b[k].nominal_stress_pa;
            let got = y[8 * s_idx + k];
            assert!((want - got).abs() <= 1e-9 * want.abs().max(1.0), "{mode} {k}: {got} vs {want}");
        }
    }
    // f = 0: Gent alone; κ = 0: Mooney–Rivlin alone.
    for (z, part, zp) in [
        (vec![ln_e, kappa, 0.0], Extension::Gent, vec![ln_e, kappa]),
        (vec![ln_e, 0.0, f], Extension::MooneyRivlin, vec![ln_e, f]),
    ] {
        let single = CouponResponse::new(s.with(Some(part)), &e).unwrap();
        let (mut yc, mut ys) = (vec![0.0; r.n_rows()], vec![0.0; r.n_rows()]);
        r.evaluate(&z, &mut yc, None).unwrap();
        single.evaluate(&zp, &mut ys, None).unwrap();
        for i in 0..yc.len() {
            assert!((yc[i] - ys[i]).abs() <= 1e-9 * ys[i].abs().max(1.0), "{part} row {i}: {} vs {}", yc[i], ys[i]);
        }
    }
}

#[test]
fn compound_coupon_jacobians_match_finite_differences() {
    let e = coupon(true);
    let s = spec(None, &e, true);
    let ln_e = 1e6f64.ln();
    for (a, b, z) in [
        (Extension::Gent, Extension::MooneyRivlin, vec![ln_e, 0.04, 0.2]),
        (Extension::Gent, Extension::MooneyRivlin, vec![ln_e, 1e-3, 0.0]),
        (Extension::Yeoh, Extension::MooneyRivlin, vec![ln_e, -0.2, 0.3, 0.25]),
        (Extension::Ogden, Extension::MooneyRivlin, vec![ln_e, 1.5, 0.3]),
        (Extension::Gent, Extension::Viscoelastic, vec![ln_e, 0.04, 0.5, -1.0]),
        (Extension::MooneyRivlin, Extension::Viscoelastic, vec![ln_e, 0.2, 0.5, -1.0]),
    ] {
        let r = CouponResponse::new(s.with_pair(a, b), &e).unwrap();
        check_jacobian(&r, &z, 1e-5);
    }
}

#[test]
fn combinations_follow_the_experiment_kind() {
    let coupon = coupon(true);
    let bend = read_experiment("b.csv", "pressure_kpa,angle_deg\n0,0\n5,1\n").unwrap();
    use Extension::*;
    assert!(Gent.combination(MooneyRivlin, &coupon).is_ok());
    assert!(MooneyRivlin.combination(Ogden, &coupon).is_ok());
    assert!(Gent.combination(Viscoelastic, &coupon).is_ok());
    assert!(Gent.combination(Yeoh, &coupon).is_err());
    assert!(Gent.combination(Mullins, &coupon).is_err());
    assert!(Gent.combination(Deadband, &bend).is_ok());
    assert!(AngleBias.combination(Deadband, &bend).is_ok());
    assert!(Deadband.combination(PressureBias, &bend).is_err());
    assert!(Gent.combination(MooneyRivlin, &bend).is_err());
    assert!(Gent.combination(Gent, &bend).is_err());
}
