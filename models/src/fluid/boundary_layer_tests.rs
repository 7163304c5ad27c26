//! Tests of the Thwaites boundary layer: the flat plate against Thwaites' own values and
//! Blasius, stagnation flow, the circular cylinder's λ and separation angle, derivatives
//! against finite differences, bad input, and the panel ↔ station maps.

use super::boundary_layer::*;
use anguilla_graph::testing::{Tol, check_op};
use anguilla_graph::{Array, CheckOptions, Graph, Program, VarId, check_derivatives, derivative};
use anguilla_ops::{mul, sum_all};
use std::f64::consts::PI;

/// A boundary-layer graph on the given lines, with its inputs.
struct Case {
    g: Graph,
    s: VarId,
    ue: VarId,
    nu: VarId,
    bl: BoundaryLayer,
}

fn case(s_m: &[f64], ue_m_s: &[f64], n_lines: usize, nu_m2_s: f64, options: &BoundaryLayerOptions) -> Case {
    let n = s_m.len() / n_lines;
    let mut g = Graph::new();
    let s = g.input_with("s_m", Array::new([n_lines, n], s_m.to_vec()));
    let ue = g.input_with("ue_m_s", Array::new([n_lines, n], ue_m_s.to_vec()));
    let nu = g.input_with("nu_m2_s", Array::scalar(nu_m2_s));
    let bl = thwaites_boundary_layer(&mut g, s, ue, nu, options).unwrap();
    Case { g, s, ue, nu, bl }
}

/// Values of `vars` after one run.
fn run(g: &Graph, vars: &[VarId]) -> Vec<Vec<f64>> {
    let mut p = Program::compile(g, vars).unwrap();
    p.run().unwrap();
    vars.iter().map(|&v| p.get(v).unwrap().to_vec()).collect()
}

fn all_outputs(bl: &BoundaryLayer) -> [VarId; 9] {
    [
        bl.momentum_thickness_m,
        bl.pressure_gradient_parameter,
        bl.edge_speed_gradient_per_s,
        bl.shape_factor,
        bl.shear_parameter,
        bl.skin_friction_raw,
        bl.skin_friction,
        bl.displacement_thickness_m,
        bl.kinematic_wall_shear_m2_s2,
    ]
}

/// `n` stations from 0 to `length`, uniform (`stretch = 1`) or geometrically stretched.
fn stations_m(n: usize, length: f64, stretch: f64) -> Vec<f64> {
    let steps: Vec<f64> = (0..n - 1).map(|k| stretch.powi(k as i32)).collect();
    let total: f64 = steps.iter().sum();
    let mut s = vec![0.0];
    for d in steps {
        s.push(s.last().unwrap() + d * length / total);
    }
    s
}

/// Thwaites' λ for the cylinder's potential flow `Ue = 2U∞ sin φ`, in closed form:
/// `λ = 0.45 cos φ F(φ)/sin⁶φ` with `F = ∫₀^φ sin⁵ = 8/15 − cos φ + ⅔cos³φ − ⅕cos⁵φ`.
fn cylinder_lambda(phi: f64) -> f64 {
    let c = phi.cos();
    let f = 8.0 / 15.0 - c + 2.0 / 3.0 * c.powi(3) - 0.2 * c.powi(5);
    0.45 * c * f / phi.sin().powi(6)
}

/// The angle where the closed-form λ crosses −0.09 (bisection), rad.
fn cylinder_separation_rad() -> f64 {
    let (mut lo, mut hi) = (95f64.to_radians(), 110f64.to_radians());
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if cylinder_lambda(mid) > SEPARATION_LAMBDA { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

#[test]
fn flat_plate_gives_thwaites_values_and_blasius_within_two_percent() {
    // Two lines per run: a uniform one at 1 m/s and a stretched one at 2.5 m/s.
    let nu = 1.5e-6;
    let speeds = [1.0, 2.5];
    let (thwaites_cf, thwaites_theta, blasius) = (0.6559, 0.6708, 0.664115);
    for n in [5, 17, 65] {
        let mut s = stations_m(n, 1.0, 1.0);
        s.extend(stations_m(n, 0.6, 1.15));
        let ue: Vec<f64> = (0..2 * n).map(|i| speeds[i / n]).collect();
        let c = case(&s, &ue, 2, nu, &BoundaryLayerOptions::default());
        let v = run(&c.g, &[c.bl.skin_friction_raw, c.bl.momentum_thickness_m, c.bl.shape_factor, c.bl.skin_friction]);
        let (mut worst_cf, mut worst_theta, mut worst_blasius) = (0.0f64, 0.0f64, 0.0f64);
        for (line, speed) in speeds.iter().enumerate() {
            for k in 1..n {
                let i = line * n + k;
                let re_x = speed * s[i] / nu;
                let cf = v[0][i] * re_x.sqrt();
                let theta = v[1][i] * re_x.sqrt() / s[i];
                // Exact Thwaites: c_f √Re_x = 2·0.22/√0.45, θ √Re_x / x = √0.45, H = 2.61.
                assert!((cf - 0.44 / 0.45f64.sqrt()).abs() < 1e-9, "n {n}, station {k}: c_f √Re_x = {cf}");
                assert!((theta - 0.45f64.sqrt()).abs() < 1e-9, "n {n}, station {k}: θ √Re_x/x = {theta}");
                // H is the mean of the two branches at λ = 0: 2.61 and 2.088 + 0.0731/0.14.
                assert!((v[2][i] - 2.610071).abs() < 1e-6, "H = {}", v[2][i]);
                worst_cf = worst_cf.max((cf / thwaites_cf - 1.0).abs());
                worst_theta = worst_theta.max((theta / thwaites_theta - 1.0).abs());
                worst_blasius = worst_blasius.max((cf / blasius - 1.0).abs()).max((theta / blasius - 1.0).abs());
                // The KS smoothing raises c_f by at most ln 2/ρ and never lowers it.
                let excess = v[3][i] - v[0][i];
                assert!((0.0..=2f64.ln() / 1000.0).contains(&excess), "KS excess {excess}");
            }
        }
        eprintln!(
            "flat plate, {n} stations: c_f √Re_x off Thwaites' 0.6559 by {:.2e}, θ √Re_x/x off 0.6708 by {:.2e}, \
             off Blasius by at most {:.2e}",
            worst_cf, worst_theta, worst_blasius
        );
        assert!(worst_cf < 0.005 && worst_theta < 0.005);
        assert!(worst_blasius < 0.02);
        // The stagnation formula with a zero gradient stays finite at the leading edge.
        assert!(v.iter().all(|col| col.iter().all(|x| x.is_finite())));
    }
}

#[test]
fn smoothed_friction_reaches_the_targets_with_a_sharper_switch() {
    let nu = 1e-6;
    let s = stations_m(21, 1.0, 1.0);
    let ue = vec![1.0; 21];
    let options = BoundaryLayerOptions { friction_sharpness: 1e6, ..Default::default() };
    let c = case(&s, &ue, 1, nu, &options);
    let v = run(&c.g, &[c.bl.skin_friction]);
    for k in 1..21 {
        let cf = v[0][k] * (s[k] / nu).sqrt();
        assert!((cf / 0.6559 - 1.0).abs() < 0.005, "station {k}: {cf}");
    }
}

#[test]
fn stagnation_flow_has_lambda_0075_everywhere() {
    // Ue = a s (2-D stagnation flow, Hiemenz): θ² = 0.075ν/a and λ = 0.075 at every station.
    let (a, nu) = (3.0, 1e-6);
    let mut s = stations_m(11, 0.5, 1.0);
    s.extend(stations_m(11, 0.2, 1.3));
    let ue: Vec<f64> = s.iter().map(|x| a * x).collect();
    let c = case(&s, &ue, 2, nu, &BoundaryLayerOptions::default());
    let v = run(&c.g, &[c.bl.pressure_gradient_parameter, c.bl.momentum_thickness_m, c.bl.kinematic_wall_shear_m2_s2]);
    let theta0 = (0.075 * nu / a).sqrt();
    for (i, (lambda, theta)) in v[0].iter().zip(&v[1]).enumerate() {
        assert!((lambda - 0.075).abs() < 1e-9, "station {i}: λ = {lambda}");
        assert!((theta / theta0 - 1.0).abs() < 1e-9, "station {i}: θ = {theta}");
    }
    // No shear at the stagnation point itself.
    assert_eq!(v[2][0], 0.0);

    // The reference's trapezoid overestimates θ² threefold at the first station after it.
    let trapezoid = BoundaryLayerOptions { quadrature: ThwaitesQuadrature::Trapezoid, ..Default::default() };
    let c = case(&s[..11], &ue[..11], 1, nu, &trapezoid);
    let v = run(&c.g, &[c.bl.pressure_gradient_parameter]);
    assert!((v[0][1] - 0.225).abs() < 1e-9, "trapezoid λ₁ = {}", v[0][1]);
}

/// The cylinder's upper side from the front to the rear stagnation point, `n` stations, as
/// `(s, ue)` with radius `r_m` and free stream `u_m_s`.
fn cylinder_line(n: usize, r_m: f64, u_m_s: f64) -> (Vec<f64>, Vec<f64>) {
    let s = stations_m(n, PI * r_m, 1.0);
    let ue = s.iter().map(|x| 2.0 * u_m_s * (x / r_m).sin().max(0.0)).collect();
    (s, ue)
}

#[test]
fn cylinder_lambda_converges_to_the_closed_form_at_second_order() {
    let (r, u, nu) = (0.05, 0.3, 1e-6);
    let mut errors = Vec::new();
    for n in [31, 61, 121, 241] {
        let (s, ue) = cylinder_line(n, r, u);
        let c = case(&s, &ue, 1, nu, &BoundaryLayerOptions::default());
        let lambda = &run(&c.g, &[c.bl.pressure_gradient_parameter])[0];
        // λ at the stagnation point is Thwaites' 0.075.
        assert!((lambda[0] - 0.075).abs() < 1e-9, "λ₀ = {}", lambda[0]);
        let worst = (1..n)
            .filter(|&k| s[k] / r < 100f64.to_radians())
            .map(|k| (lambda[k] - cylinder_lambda(s[k] / r)).abs())
            .fold(0.0, f64::max);
        errors.push(worst);
    }
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("cylinder λ on 0–100°: max errors {errors:?} at 31/61/121/241 stations, observed orders {orders:.2?}");
    assert!(errors[0] < 2e-3, "coarse error {}", errors[0]);
    assert!(orders.iter().all(|&p| p > 1.8), "orders {orders:?}");
}

/// The separation angle of a cylinder line of radius `r_m`, degrees.
fn separation_deg(s: &[f64], ue: &[f64], r_m: f64, options: &BoundaryLayerOptions) -> f64 {
    let c = case(s, ue, 1, 1e-6, options);
    let lambda = &run(&c.g, &[c.bl.pressure_gradient_parameter])[0];
    let sep = laminar_separation(s, lambda, 1, s.len())[0].expect("the cylinder separates");
    if std::env::var("BL_DEBUG").is_ok() {
        for k in sep.station.saturating_sub(3)..sep.station + 2 {
            let phi = s[k] / r_m;
            eprintln!("  {:.3}° λ {:.6} exact {:.6}", phi.to_degrees(), lambda[k], cylinder_lambda(phi));
        }
    }
    (sep.arc_length_m / r_m).to_degrees()
}

#[test]
fn cylinder_separates_at_thwaites_103_degrees() {
    let (r, u) = (0.05, 0.3);
    let exact = cylinder_separation_rad().to_degrees();
    eprintln!("closed-form Thwaites separation (λ = −0.09): {exact:.4}°");
    assert!((exact - 103.1).abs() < 0.1);
    let trapezoid = BoundaryLayerOptions { quadrature: ThwaitesQuadrature::Trapezoid, ..Default::default() };
    let mut last_error = f64::INFINITY;
    for n in [31, 61, 121, 481] {
        let (s, ue) = cylinder_line(n, r, u);
        let angle = separation_deg(&s, &ue, r, &BoundaryLayerOptions::default());
        let angle_trapezoid = separation_deg(&s, &ue, r, &trapezoid);
        eprintln!("cylinder, {n} stations per side: separation at {angle:.4}° (trapezoid {angle_trapezoid:.4}°)");
        assert!((103.0..=105.0).contains(&angle), "{n} stations: {angle}°");
        assert!((103.0..=105.0).contains(&angle_trapezoid), "{n} stations, trapezoid: {angle_trapezoid}°");
        let error = (angle - exact).abs();
        assert!(error < last_error.max(1e-3), "not converging: {error} after {last_error}");
        last_error = error;
    }
    assert!(last_error < 0.01);
}

#[test]
fn cylinder_separates_on_a_panel_grid_of_two_stations_per_panel() {
    // 30 panels per side, edge speed at panel centres: 61 stations.
    let (r, u, n_panels) = (0.05, 0.3, 30);
    let dphi = PI / n_panels as f64;
    let chord = 2.0 * r * (0.5 * dphi).sin();
    let centre_speed: Vec<f64> = (0..n_panels).map(|j| 2.0 * u * ((j as f64 + 0.5) * dphi).sin()).collect();
    let mut g = Graph::new();
    let v = g.input_with("panel_speed_m_s", Array::new([1, n_panels], centre_speed));
    let len = g.input_with("panel_length_m", Array::new([1, n_panels], vec![chord; n_panels]));
    let zero = g.input_with("trailing_speed_m_s", Array::vector(vec![0.0]));
    let grid = panel_stations(&mut g, v, len, None, Some(zero)).unwrap();
    let nu = g.input_with("nu_m2_s", Array::scalar(1e-6));
    let bl = thwaites_boundary_layer(&mut g, grid.s_m, grid.ue_m_s, nu, &BoundaryLayerOptions::default()).unwrap();
    let out = run(&g, &[grid.s_m, bl.pressure_gradient_parameter]);
    let sep = laminar_separation(&out[0], &out[1], 1, 2 * n_panels + 1)[0].unwrap();
    // Arc length along the chords; the angle is the chord-polygon fraction of π.
    let angle = sep.arc_length_m / (n_panels as f64 * chord) * 180.0;
    eprintln!("cylinder, 30 panels per side (61 stations): separation at {angle:.3}°");
    assert!((103.0..=105.0).contains(&angle), "{angle}°");
}

#[test]
fn separation_point_is_interpolated_between_stations() {
    // Line 0: λ = 0.075 − 0.01 s² reaches −0.09 at s = √16.5; line 1 never separates; line 2
    // at its second station (the quadratic through stations 0, 1, 2: 0.075 − 0.2 s).
    let s = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5];
    let parabola = |x: f64| 0.075 - 0.01 * x * x;
    let mut lambda: Vec<f64> = s[..6].iter().map(|&x| parabola(x)).collect();
    lambda.extend([0.075, 0.01, -0.02, -0.08, -0.089, -0.05]);
    lambda.extend(s[12..].iter().map(|&x| 0.075 - 0.2 * x));
    let sep = laminar_separation(&s, &lambda, 3, 6);
    let first = sep[0].unwrap();
    assert_eq!(first.station, 5);
    assert!((first.arc_length_m - 16.5f64.sqrt()).abs() < 1e-12, "{first:?}");
    assert_eq!(sep[1], None);
    let third = sep[2].unwrap();
    assert_eq!(third.station, 2);
    assert!((third.arc_length_m - 0.825).abs() < 1e-12, "{third:?}");
}

/// A cylinder-like line past separation (0–115°, uneven stations, a small speed at the
/// stagnation station as a panel average gives) and a decelerating one starting at speed.
fn derivative_case() -> (Vec<f64>, Vec<f64>) {
    let n = 12;
    let (r, u) = (0.05, 0.3);
    let mut s = stations_m(n, 2.0 * r, 1.08);
    let mut ue: Vec<f64> = s.iter().map(|x| 2.0 * u * (x / r).sin()).collect();
    ue[0] = 0.01;
    let s2 = stations_m(n, 0.2, 0.95);
    ue.extend(s2.iter().map(|x| u * (1.0 - 0.6 * x / 0.2)));
    s.extend(s2);
    (s, ue)
}

#[test]
fn derivatives_match_finite_differences() {
    let (s, ue) = derivative_case();
    let n = s.len() / 2;
    let mut c = case(&s, &ue, 2, 1e-6, &BoundaryLayerOptions::default());
    let g = &mut c.g;
    let weights: Vec<f64> = (0..2 * n).map(|i| 1.0 + 0.37 * ((i * 7) % 5) as f64).collect();
    let w = g.constant(Array::new([2, n], weights));
    let objective = |g: &mut Graph, x: VarId, scale_by: f64| {
        let wx = mul(g, w, x).unwrap();
        let t = sum_all(g, wx).unwrap();
        anguilla_graph::scale(g, t, scale_by).unwrap()
    };
    let cf = objective(g, c.bl.skin_friction, 1.0);
    let tau = objective(g, c.bl.kinematic_wall_shear_m2_s2, 1e3);
    let delta = objective(g, c.bl.displacement_thickness_m, 1e3);
    let report = check_derivatives(g, &[cf, tau, delta], &[c.s, c.ue, c.nu], &[], &CheckOptions::rtol(1e-6)).unwrap();
    eprintln!("{report}");
    assert!(report.passed);
}

#[test]
fn trapezoid_derivatives_match_finite_differences() {
    let (s, ue) = derivative_case();
    let options = BoundaryLayerOptions { quadrature: ThwaitesQuadrature::Trapezoid, ..Default::default() };
    let c = case(&s, &ue, 2, 1e-6, &options);
    let mut g = c.g;
    let cf = sum_all(&mut g, c.bl.skin_friction).unwrap();
    let report = check_derivatives(&g, &[cf], &[c.s, c.ue], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(report.passed, "{report}");
}

#[test]
fn panel_maps_place_stations_and_average_by_simpson() {
    let mut g = Graph::new();
    let v = g.input_with("v", Array::new([2, 3], vec![1.0, 2.0, 4.0, 3.0, 5.0, 6.0]));
    let len = g.input_with("len", Array::new([2, 3], vec![1.0, 2.0, 1.0, 0.5, 0.5, 1.0]));
    let stag = g.input_with("stag", Array::vector(vec![0.2, 0.0]));
    let grid = panel_stations(&mut g, v, len, Some(stag), None).unwrap();
    let out = run(&g, &[grid.s_m, grid.ue_m_s]);
    assert_eq!(out[0], vec![0.0, 0.5, 1.0, 2.0, 3.0, 3.5, 4.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0]);
    assert_eq!(out[1], vec![0.2, 1.0, 1.5, 2.0, 3.0, 4.0, 4.0, 0.0, 3.0, 4.0, 5.0, 5.5, 6.0, 6.0]);

    // Simpson's mean is exact for a cubic over each panel.
    let q = |x: f64| 1.0 - 2.0 * x + 0.5 * x * x + 0.25 * x * x * x;
    let antiderivative = |x: f64| x - x * x + x.powi(3) / 6.0 + x.powi(4) / 16.0;
    let values: Vec<f64> = out[0].iter().map(|&x| q(x)).collect();
    let qv = g.input_with("q", Array::new([2, 7], values));
    let mean = panel_mean(&mut g, qv).unwrap();
    let m = &run(&g, &[mean])[0];
    for line in 0..2 {
        for j in 0..3 {
            let (a, b) = (out[0][line * 7 + 2 * j], out[0][line * 7 + 2 * j + 2]);
            let exact = (antiderivative(b) - antiderivative(a)) / (b - a);
            assert!((m[line * 3 + j] - exact).abs() < 1e-13, "line {line}, panel {j}");
        }
    }
}

#[test]
fn panel_friction_derivatives_match_finite_differences() {
    // Panel speeds and lengths → stations → boundary layer → wall shear per panel.
    let n_panels = 8;
    let dphi = 0.6 * PI / n_panels as f64;
    let speeds: Vec<f64> = (0..2 * n_panels)
        .map(|i| {
            let centre = (i % n_panels) as f64 + 0.5 + 0.1 * (i / n_panels) as f64;
            0.6 * (centre * dphi).sin()
        })
        .collect();
    let lengths: Vec<f64> = (0..2 * n_panels).map(|i| 0.05 * dphi * (1.0 + 0.05 * (i % 3) as f64)).collect();
    let mut g = Graph::new();
    let v = g.input_with("panel_speed_m_s", Array::new([2, n_panels], speeds));
    let len = g.input_with("panel_length_m", Array::new([2, n_panels], lengths));
    let stag = g.input_with("stagnation_speed_m_s", Array::vector(vec![0.02, 0.03]));
    let grid = panel_stations(&mut g, v, len, Some(stag), None).unwrap();
    let nu = g.scalar(1e-6);
    let bl = thwaites_boundary_layer(&mut g, grid.s_m, grid.ue_m_s, nu, &BoundaryLayerOptions::default()).unwrap();
    let per_panel = panel_mean(&mut g, bl.kinematic_wall_shear_m2_s2).unwrap();
    let weighted = mul(&mut g, per_panel, len).unwrap();
    let total = sum_all(&mut g, weighted).unwrap();
    let total = anguilla_graph::scale(&mut g, total, 1e6).unwrap();
    let report = check_derivatives(&g, &[total], &[v, len, stag], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(report.passed, "{report}");
}

#[test]
fn extreme_lines_stay_finite_with_finite_derivatives() {
    let n = 10;
    let s = stations_m(n, 1.0, 1.0);
    let lines: [Vec<f64>; 5] = [
        vec![0.0; n],                                                         // at rest
        (0..n).map(|k| if k == 5 { 0.0 } else { 1.0 }).collect(),             // a zero inside
        (0..n).map(|k| 1e-12 * (k as f64 + 1.0)).collect(),                   // tiny speeds
        (0..n).map(|k| if k < 4 { 0.01 } else { 50.0 }).collect(),            // a jump
        (0..n).map(|k| (1.0 - k as f64 / (n - 1) as f64).max(0.0)).collect(), // rear stagnation
    ];
    let ue: Vec<f64> = lines.concat();
    let s_all: Vec<f64> = (0..5).flat_map(|_| s.clone()).collect();
    let mut c = case(&s_all, &ue, 5, 1e-6, &BoundaryLayerOptions::default());
    let outputs = all_outputs(&c.bl);
    let total = {
        let g = &mut c.g;
        let a = sum_all(g, c.bl.skin_friction).unwrap();
        let b = sum_all(g, c.bl.kinematic_wall_shear_m2_s2).unwrap();
        let d = sum_all(g, c.bl.shape_factor).unwrap();
        let ab = anguilla_ops::add(g, a, b).unwrap();
        anguilla_ops::add(g, ab, d).unwrap()
    };
    let grads = derivative(&mut c.g, total, &[c.s, c.ue, c.nu]).unwrap();
    let mut vars = outputs.to_vec();
    vars.extend(&grads);
    for (k, values) in run(&c.g, &vars).iter().enumerate() {
        assert!(values.iter().all(|x| x.is_finite()), "output {k} not finite: {values:?}");
    }
    let values = run(&c.g, &[c.bl.skin_friction, c.bl.shape_factor]);
    assert!(values[0].iter().all(|&x| x >= 0.0));
    assert!(values[1].iter().all(|&h| (1.9..4.0).contains(&h)), "H {:?}", values[1]);
}

#[test]
fn bad_values_are_errors_naming_line_and_station() {
    let n = 6;
    let s: Vec<f64> = (0..2).flat_map(|_| stations_m(n, 1.0, 1.0)).collect();
    let ue = vec![1.0; 2 * n];
    let c = case(&s, &ue, 2, 1e-6, &BoundaryLayerOptions::default());
    let mut p = Program::compile(&c.g, &[c.bl.skin_friction]).unwrap();
    p.run().unwrap();
    let fails = |p: &mut Program, var: VarId, values: &[f64]| {
        p.set(var, values).unwrap();
        let e = p.run().unwrap_err().to_string();
        p.set(
            var,
            if var == c.nu {
                &[1e-6][..]
            } else if var == c.s {
                &s[..]
            } else {
                &ue[..]
            },
        )
        .unwrap();
        e
    };
    let mut bad = ue.clone();
    bad[n + 3] = -0.1;
    let e = fails(&mut p, c.ue, &bad);
    assert!(e.contains("boundary_layer_check") && e.contains("line 1, station 3") && e.contains("negative"), "{e}");
    bad[n + 3] = f64::NAN;
    let e = fails(&mut p, c.ue, &bad);
    assert!(e.contains("line 1, station 3: edge speed is NaN"), "{e}");
    let mut bad_s = s.clone();
    bad_s[2] = bad_s[1];
    let e = fails(&mut p, c.s, &bad_s);
    assert!(e.contains("line 0, station 2: arc length") && e.contains("does not exceed"), "{e}");
    bad_s[2] = f64::INFINITY;
    let e = fails(&mut p, c.s, &bad_s);
    assert!(e.contains("line 0, station 2: arc length is inf"), "{e}");
    let e = fails(&mut p, c.nu, &[0.0]);
    assert!(e.contains("kinematic viscosity 0"), "{e}");
    p.run().unwrap();

    assert!(matches!(
        check_stations(&s, &bad, 1e-6, 2, n),
        Err(BoundaryLayerError::NonFinite { quantity: "edge speed", line: 1, station: 3, value }) if value.is_nan()
    ));
}

#[test]
fn bad_shapes_and_options_are_build_errors() {
    let mut g = Graph::new();
    let s = g.input("s", [2, 2]);
    let ue = g.input("ue", [2, 2]);
    let nu = g.input("nu", []);
    let e = thwaites_boundary_layer(&mut g, s, ue, nu, &BoundaryLayerOptions::default()).unwrap_err().to_string();
    assert!(e.contains("boundary_layer_check") && e.contains("at least 3 stations"), "{e}");
    let s = g.input("s3", [2, 4]);
    let e = thwaites_boundary_layer(&mut g, s, ue, nu, &BoundaryLayerOptions::default()).unwrap_err().to_string();
    assert!(e.contains("[n_lines, n_stations]"), "{e}");
    let ue = g.input("ue3", [2, 4]);
    let options = BoundaryLayerOptions { lambda_min: -0.12, ..Default::default() };
    let e = thwaites_boundary_layer(&mut g, s, ue, nu, &options).unwrap_err().to_string();
    assert!(e.contains("lambda_min"), "{e}");
    let options = BoundaryLayerOptions { edge_speed_floor_m_s: 0.0, ..Default::default() };
    let e = thwaites_boundary_layer(&mut g, s, ue, nu, &options).unwrap_err().to_string();
    assert!(e.contains("edge_speed_floor_m_s"), "{e}");
    let v = g.input("v", [2, 3]);
    let len = g.input("len", [2, 4]);
    let e = panel_stations(&mut g, v, len, None, None).unwrap_err().to_string();
    assert!(e.contains("panel_stations"), "{e}");
    let even = g.input("even", [2, 4]);
    let e = panel_mean(&mut g, even).unwrap_err().to_string();
    assert!(e.contains("panel_mean"), "{e}");
}

#[test]
fn check_operation_passes_check_op() {
    let s = Array::new([2, 3], vec![0.0, 0.4, 1.1, 0.0, 0.3, 0.5]);
    let ue = Array::new([2, 3], vec![0.2, 0.7, 0.9, 1.0, 0.8, 0.5]);
    check_op(BoundaryLayerCheck, &[s, ue, Array::scalar(0.7)], Tol::default()).unwrap();
}

#[test]
fn boundary_layer_runs_inside_a_scan_with_checked_derivatives() {
    // Three time steps of edge speeds on the derivative-test lines; the carry accumulates
    // the wall shear, as the panel method's time loop will.
    let (s, ue) = derivative_case();
    let n = s.len() / 2;
    let n_steps = 3;
    let speeds: Vec<f64> = (0..n_steps).flat_map(|k| ue.iter().map(move |u| u * (1.0 + 0.1 * k as f64))).collect();
    let mut g = Graph::new();
    let s_m = g.input_with("s_m", Array::new([2, n], s.clone()));
    let nu = g.input_with("nu_m2_s", Array::scalar(1e-6));
    let ue_steps = g.input_with("ue_m_s", Array::new([n_steps, 2, n], speeds.clone()));
    let zero = g.constant(Array::scalar(0.0));
    let out = anguilla_graph::scan(
        &mut g,
        &[zero],
        &[ue_steps],
        &[s_m, nu],
        n_steps,
        |b, carry, x, p| {
            let bl = thwaites_boundary_layer(b, p[0], x[0], p[1], &BoundaryLayerOptions::default())?;
            let shear = sum_all(b, bl.kinematic_wall_shear_m2_s2)?;
            let shear = anguilla_graph::scale(b, shear, 1e3)?;
            let next = anguilla_ops::add(b, carry[0], shear)?;
            Ok(anguilla_graph::StepOutputs { carry: vec![next], outputs: vec![] })
        },
        anguilla_graph::ScanOptions::new("boundary_layer_steps", 2),
    )
    .unwrap();
    let total = out[0];

    // The same sum from three separate boundary layers.
    let mut expected = 0.0;
    for k in 0..n_steps {
        let c = case(&s, &speeds[k * 2 * n..(k + 1) * 2 * n], 2, 1e-6, &BoundaryLayerOptions::default());
        expected += 1e3 * run(&c.g, &[c.bl.kinematic_wall_shear_m2_s2])[0].iter().sum::<f64>();
    }
    let value = run(&g, &[total])[0][0];
    assert!((value - expected).abs() <= 1e-12 * expected.abs(), "{value} vs {expected}");
    let report = check_derivatives(&g, &[total], &[ue_steps, s_m, nu], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(report.passed, "{report}");
}
