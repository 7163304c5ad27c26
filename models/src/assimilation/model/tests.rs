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
    ModelSpec { extension: ext, nu: 0.45, incompressible, scales: scales_for(e, 1e6, 0.45) }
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
