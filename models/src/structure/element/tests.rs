use super::kernel::{Need, Prepared, prepare};
use super::shape::{CellShape, cell_rule, hex_corners};
use super::*;
use crate::structure::material::Material;
use crate::structure::{DomainViolation, StructureError};

fn cell(shape: CellShape) -> Vec<[f64; 3]> {
    let base: Vec<[f64; 3]> = match shape {
        CellShape::Hex8 => {
            hex_corners().iter().map(|c| [0.01 * (1.0 + c[0]), 0.007 * (1.0 + c[1]), 0.005 * (1.0 + c[2])]).collect()
        }
        CellShape::Tet4 => vec![[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.008, 0.0], [0.0, 0.0, 0.006]],
    };
    // Distort the cell a little so no symmetry hides an error.
    base.iter()
        .enumerate()
        .map(|(a, x)| {
            [x[0] + 4e-4 * (a as f64).sin(), x[1] + 3e-4 * (1.7 * a as f64).cos(), x[2] + 2e-4 * (a as f64 * 0.3).sin()]
        })
        .collect()
}

fn displacement(n: usize, scale: f64) -> Vec<[f64; 3]> {
    (0..n)
        .map(|a| {
            [scale * (0.9 * a as f64).sin(), scale * (1.3 * a as f64 + 0.4).cos(), scale * (0.7 * a as f64 + 1.0).sin()]
        })
        .collect()
}

fn eval(kind: ElementKind, m: &Material, p: &[f64], x: &[[f64; 3]], u: &[[f64; 3]], need: Need) -> Prepared {
    let rule = cell_rule(kind.shape());
    let mut prep = Prepared::new();
    prepare(&mut prep, &rule, kind.shape().n_nodes(), kind.mean_dilatation(), m, p, x, u, need).unwrap();
    prep
}

fn kinds() -> [ElementKind; 3] {
    [ElementKind::Hex8Full, ElementKind::Hex8MeanDilatation, ElementKind::Tet4]
}

#[test]
fn residual_is_the_energy_gradient_and_tangent_its_hessian() {
    let (m, p) = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.49)]).unwrap();
    for kind in kinds() {
        let n = kind.shape().n_nodes();
        let x = cell(kind.shape());
        let u = displacement(n, 6e-4);
        let prep = eval(kind, &m, &p, &x, &u, Need::Tangent);
        let mut r = vec![0.0; 24];
        prep.residual(&mut r);
        let mut k = [0.0; 576];
        prep.tangent(&mut k);
        let h = 1e-8;
        let r_scale = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let k_scale = k.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for a in 0..n {
            for i in 0..3 {
                let shifted = |s: f64| {
                    let mut v = u.clone();
                    v[a][i] += s;
                    v
                };
                let e = |s: f64| eval(kind, &m, &p, &x, &shifted(s), Need::Residual).energy();
                let d = (e(h) - e(-h)) / (2.0 * h);
                assert!((d - r[3 * a + i]).abs() < 1e-6 * r_scale, "{kind}: R[{a},{i}] {d} vs {}", r[3 * a + i]);
                let rp = |s: f64| {
                    let mut out = vec![0.0; 24];
                    eval(kind, &m, &p, &x, &shifted(s), Need::Residual).residual(&mut out);
                    out
                };
                let (plus, minus) = (rp(h), rp(-h));
                for row in 0..3 * n {
                    let d = (plus[row] - minus[row]) / (2.0 * h);
                    let want = k[row * 24 + 3 * a + i];
                    assert!((d - want).abs() < 1e-6 * k_scale, "{kind}: K[{row},{}] {d} vs {want}", 3 * a + i);
                    assert!(
                        (k[row * 24 + 3 * a + i] - k[(3 * a + i) * 24 + row]).abs() < 1e-9 * k_scale,
                        "{kind}: K not symmetric"
                    );
                }
            }
        }
    }
}

#[test]
fn directional_derivatives_match_finite_differences_in_u_x_and_parameters() {
    let materials = [
        Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.45)]).unwrap(),
        Material::from_params("ogden", &[("mu1", 5e4), ("alpha1", 2.5), ("nu", 0.4)]).unwrap(),
    ];
    for (m, p) in &materials {
        for kind in kinds() {
            let n = kind.shape().n_nodes();
            let x = cell(kind.shape());
            let u = displacement(n, 5e-4);
            let du = displacement(n, 1.0);
            let dx: Vec<[f64; 3]> = displacement(n, 1.0).iter().map(|v| [v[1], -v[2], 0.5 * v[0]]).collect();
            let dp: Vec<f64> = p.iter().enumerate().map(|(k, v)| v * (0.3 + 0.1 * k as f64)).collect();
            let prep = eval(kind, m, p, &x, &u, Need::Sensitivity);
            let mut dr = vec![0.0; 24];
            prep.directional(&du, &dx, &dp, &mut dr);
            let h = 1e-7;
            let at = |s: f64| {
                let uu: Vec<[f64; 3]> = u
                    .iter()
                    .zip(&du)
                    .map(|(a, b)| [a[0] + s * b[0] * 1e-3, a[1] + s * b[1] * 1e-3, a[2] + s * b[2] * 1e-3])
                    .collect();
                let xx: Vec<[f64; 3]> = x
                    .iter()
                    .zip(&dx)
                    .map(|(a, b)| [a[0] + s * b[0] * 1e-3, a[1] + s * b[1] * 1e-3, a[2] + s * b[2] * 1e-3])
                    .collect();
                let pp: Vec<f64> = p.iter().zip(&dp).map(|(a, b)| a + s * b * 1e-3).collect();
                let mut out = vec![0.0; 24];
                eval(kind, m, &pp, &xx, &uu, Need::Residual).residual(&mut out);
                out
            };
            let (plus, minus) = (at(h), at(-h));
            let scale = dr.iter().map(|v| v.abs()).fold(0.0, f64::max);
            for row in 0..3 * n {
                let d = (plus[row] - minus[row]) / (2.0 * h * 1e-3);
                assert!((d - dr[row]).abs() < 1e-6 * scale, "{m} {kind}: dR[{row}] {d} vs {}", dr[row]);
            }
        }
    }
}

#[test]
fn the_parameter_vjp_is_the_directional_derivative_along_each_parameter_dotted_with_r_bar() {
    let materials = [
        Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.499)]).unwrap(),
        Material::from_params("ogden", &[("mu1", 5e4), ("alpha1", 2.5), ("nu", 0.4)]).unwrap(),
        Material::from_params("gent", &[("E", 0.22e6), ("nu", 0.45), ("Jm", 10.0)]).unwrap(),
    ];
    for (m, p) in &materials {
        for kind in kinds() {
            let n = kind.shape().n_nodes();
            let x = cell(kind.shape());
            let u = displacement(n, 5e-4);
            let r_bar: Vec<f64> = displacement(n, 1.0).iter().flat_map(|v| [v[2], v[0], -v[1]]).collect();
            for need in [Need::Sensitivity, Need::SensitivityOnly] {
                let prep = eval(kind, m, p, &x, &u, need);
                let mut got = vec![0.0; p.len()];
                prep.parameter_vjp(&r_bar, &mut got);
                for (k, got_k) in got.iter().enumerate() {
                    let mut dp = vec![0.0; p.len()];
                    dp[k] = 1.0;
                    let mut dr = vec![0.0; 24];
                    prep.directional(&vec![[0.0; 3]; n], &vec![[0.0; 3]; n], &dp, &mut dr);
                    let want: f64 = dr[..3 * n].iter().zip(&r_bar).map(|(a, b)| a * b).sum();
                    let scale = dr.iter().zip(&r_bar).map(|(a, b)| (a * b).abs()).sum::<f64>();
                    assert!(
                        (got_k - want).abs() <= 1e-12 * scale,
                        "{m} {kind} {need:?}: parameter {k}: {got_k} against {want}"
                    );
                }
            }
        }
    }
}

#[test]
fn mean_dilatation_equals_full_integration_for_homogeneous_states() {
    // Under a homogeneous deformation J is the same everywhere, so F̄ = F.
    let (m, p) = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.499)]).unwrap();
    let x = cell(CellShape::Hex8);
    let f = nalgebra::Matrix3::new(1.1, 0.05, 0.0, -0.02, 0.95, 0.03, 0.01, 0.0, 0.98);
    let u: Vec<[f64; 3]> = x
        .iter()
        .map(|xa| {
            let v = (f - nalgebra::Matrix3::identity()) * nalgebra::Vector3::new(xa[0], xa[1], xa[2]);
            [v[0], v[1], v[2]]
        })
        .collect();
    let a = eval(ElementKind::Hex8Full, &m, &p, &x, &u, Need::Residual);
    let b = eval(ElementKind::Hex8MeanDilatation, &m, &p, &x, &u, Need::Residual);
    assert!((a.energy() - b.energy()).abs() < 1e-12 * a.energy().abs());
    let (mut ra, mut rb) = (vec![0.0; 24], vec![0.0; 24]);
    a.residual(&mut ra);
    b.residual(&mut rb);
    let scale = ra.iter().map(|v| v.abs()).fold(0.0, f64::max);
    for (x, y) in ra.iter().zip(&rb) {
        assert!((x - y).abs() < 1e-9 * scale);
    }
}

#[test]
fn inverted_cells_are_domain_errors() {
    let (m, p) = Material::from_params("neo_hookean", &[("E", 0.22e6), ("nu", 0.45)]).unwrap();
    let x = cell(CellShape::Hex8);
    let mut u = vec![[0.0; 3]; 8];
    for (a, ua) in u.iter_mut().enumerate() {
        ua[2] = -2.0 * x[a][2]; // mirror through z = 0
    }
    let rule = cell_rule(CellShape::Hex8);
    let mut prep = Prepared::new();
    let err = prepare(&mut prep, &rule, 8, false, &m, &p, &x, &u, Need::Residual).unwrap_err();
    assert!(err.to_string().contains("inverted element"), "{err}");
    let StructureError::Domain { cell: None, violation: DomainViolation::InvertedElement { point: 0, det_f } } = err
    else {
        panic!("expected an inverted element at the first quadrature point, got {err:?}")
    };
    assert!(det_f < 0.0, "{det_f}");
    // Assembly locates it in its cell.
    let located = err.in_cell(7);
    assert!(located.to_string().starts_with("cell 7: inverted element: det F = "), "{located}");
}
