//! Tests of the time march: added mass from constant acceleration, the wing's impulsive start
//! and heave against the classical 2-D results, and derivatives through the whole march.

use super::*;
use anguilla_graph::{Array, CheckOptions, Graph, Program, check_derivatives};

/// The x-force of every step of a closed body accelerating from rest at `a` (m/s²) along +x in
/// still water.
fn accelerating_force_x(surface: &Surface, x: &[f64], a: f64, dt: f64, n_steps: usize) -> Vec<f64> {
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", x);
    let kin = constant_acceleration(&mut g, nodes, [1.0, 0.0, 0.0], a, dt, n_steps).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    let v = g.input_with("free_stream_m_s", Array::vector(vec![0.0, 0.0, 0.0]));
    let flow = unsteady_flow(&mut g, surface, x, &meshes, v, &UnsteadyOptions::default()).unwrap();
    let mut p = Program::compile(&g, &[flow.pressure_force_n]).unwrap();
    p.run().unwrap();
    p.get(flow.pressure_force_n).unwrap().chunks(3).map(|f| f[0]).collect()
}

#[test]
fn sphere_added_mass_from_constant_acceleration_is_half_the_displaced_mass() {
    let (surface, x) = sphere(1.0, 400).unwrap();
    let volume = surface.reference_volume_m3().unwrap();
    let a = 2.0;
    let fx = accelerating_force_x(&surface, &x, a, 0.05, 4);
    let exact = -0.5 * 1000.0 * std::f64::consts::PI / 6.0 * a;
    let panel_volume = -0.5 * 1000.0 * volume * a;
    eprintln!(
        "sphere {} panels: F_x per step {fx:?}, exact −½ρVa = {exact:.4}, with the panels' volume {panel_volume:.4}",
        surface.n_panels()
    );
    assert!(fx[0].abs() < 1e-6 * exact.abs(), "first step has no ∂μ/∂t: {}", fx[0]);
    for &f in &fx[1..] {
        assert!((f / exact - 1.0).abs() < 0.02, "{f} vs {exact}");
    }
}

/// One row per distinct node (coincident nodes — seams, collapsed rows, a closed trailing
/// edge — share a row) and the gather map back to all nodes, so finite differences keep
/// coincident nodes together as every parametrized motion does.
fn independent_nodes(x: &[f64]) -> (Vec<f64>, anguilla_ops::Indices) {
    let mut rows: Vec<[f64; 3]> = Vec::new();
    let mut map = Vec::with_capacity(x.len() / 3);
    for p in x.chunks(3) {
        match rows.iter().position(|r| r.iter().zip(p).all(|(a, b)| (a - b).abs() < 1e-12)) {
            Some(r) => map.push(r),
            None => {
                map.push(rows.len());
                rows.push([p[0], p[1], p[2]]);
            }
        }
    }
    (rows.into_iter().flatten().collect(), anguilla_ops::Indices::vector(map))
}

/// A wing of unit chord; thick enough that its coarse leading-edge panels are not a fold.
fn small_wing(aspect_ratio: f64, thickness_ratio: f64, n_chordwise: usize, n_spanwise: usize) -> (Surface, Vec<f64>) {
    rectangular_wing(&WingOptions { aspect_ratio, chord_m: 1.0, thickness_ratio, n_chordwise, n_spanwise }).unwrap()
}

/// Lift coefficients `C_L = F_z/(½ρU²S)` per step of a wing in a free stream at incidence
/// `alpha_rad` switched on at t = 0.
fn impulsive_lift(surface: &Surface, x: &[f64], area_m2: f64, alpha_rad: f64, dt: f64, n_steps: usize) -> Vec<f64> {
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", x);
    let kin = rigid_steady(&mut g, nodes, dt, n_steps).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    let v = g.input_with("free_stream_m_s", Array::vector(vec![alpha_rad.cos(), 0.0, alpha_rad.sin()]));
    let flow = unsteady_flow(&mut g, surface, x, &meshes, v, &UnsteadyOptions::default()).unwrap();
    let mut p = Program::compile(&g, &[flow.pressure_force_n]).unwrap();
    p.run().unwrap();
    let q = 0.5 * 1000.0 * area_m2;
    p.get(flow.pressure_force_n)
        .unwrap()
        .chunks(3)
        .map(|f| (f[2] * alpha_rad.cos() - f[0] * alpha_rad.sin()) / q)
        .collect()
}

#[test]
fn wing_lift_is_positive_and_grows_towards_the_steady_value_after_an_impulsive_start() {
    let (surface, x) = small_wing(8.0, 0.12, 6, 8);
    let alpha = 5f64.to_radians();
    let cl = impulsive_lift(&surface, &x, 8.0, alpha, 0.25, 12);
    let steady = impulsive_lift(&surface, &x, 8.0, alpha, 1e3, 1)[0];
    eprintln!("C_L(t) {cl:?}, steady {steady:.4} ({:.3}/rad)", steady / alpha);
    assert!(steady > 0.0 && steady / alpha > 3.0 && steady / alpha < 2.0 * std::f64::consts::PI, "{steady}");
    for w in cl[2..].windows(2) {
        assert!(w[1] >= w[0] - 1e-9, "lift must grow after the start: {cl:?}");
    }
    assert!(cl[11] < steady && cl[11] > 0.6 * steady, "{} vs {steady}", cl[11]);
}

#[test]
fn wing_mean_force_derivatives_through_the_march_pass_check_derivatives() {
    let (surface, x) = small_wing(4.0, 0.2, 4, 3);
    let (free, map) = independent_nodes(&x);
    let mut g = Graph::new();
    let free_var = g.input_with("independent_nodes", Array::new([free.len() / 3, 3], free));
    let nodes = anguilla_ops::gather(&mut g, free_var, 0, &map).unwrap();
    let kin = heave(&mut g, nodes, [0.0, 0.0, 1.0], 0.1, 0.3, 0.4, 3).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    // A side-slip too: at zero side-slip dF_x/dV_y is zero by symmetry and its difference
    // only rounding.
    let v = g.input_with("free_stream_m_s", Array::vector(vec![1.0, 0.02, 0.05]));
    let options = UnsteadyOptions { checkpoints: 2, ..UnsteadyOptions::default() };
    let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &options).unwrap();
    let report =
        check_derivatives(&g, &[flow.mean_pressure_force_n], &[v, free_var], &[], &CheckOptions::rtol(1e-5)).unwrap();
    eprintln!("{report}");
    assert!(report.passed, "{report}");
}

#[test]
fn sphere_force_derivatives_through_an_accelerating_march_pass_check_derivatives() {
    let (surface, x) = sphere(1.0, 32).unwrap();
    let (free, map) = independent_nodes(&x);
    let mut g = Graph::new();
    let free_var = g.input_with("independent_nodes", Array::new([free.len() / 3, 3], free));
    let nodes = anguilla_ops::gather(&mut g, free_var, 0, &map).unwrap();
    let kin = constant_acceleration(&mut g, nodes, [1.0, 0.0, 0.0], 2.0, 0.1, 3).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    let v = g.input_with("free_stream_m_s", Array::vector(vec![-0.5, 0.1, 0.0]));
    let flow =
        unsteady_flow(&mut g, &surface, &x, &meshes, v, &UnsteadyOptions { checkpoints: 1, ..Default::default() })
            .unwrap();
    // The drag (x); the side forces are zero by symmetry and their differences only noise.
    let drag =
        anguilla_ops::gather(&mut g, flow.mean_pressure_force_n, 0, &anguilla_ops::Indices::vector(vec![0])).unwrap();
    let report = check_derivatives(&g, &[drag], &[v, free_var], &[], &CheckOptions::rtol(1e-5)).unwrap();
    eprintln!("{report}");
    assert!(report.passed, "{report}");
}

/// The B5 workload on an eel panel mesh with `n_side_chordwise × n_side_spanwise` side
/// panels: returns the graph, its inputs (independent nodes, U, f, a_tail) and the outputs
/// (mean pressure force, mean total force).
pub(super) fn eel_b5(
    n_side_chordwise: usize,
    n_side_spanwise: usize,
    frequency_hz: f64,
    a_tail_fraction: f64,
    steps_per_cycle: usize,
    cycles: usize,
) -> (Graph, [VarId; 4], VarId, VarId) {
    let (surface, x, _) = eel_body(crate::geometry::PanelMeshOptions { n_side_chordwise, n_side_spanwise }).unwrap();
    let xs: Vec<f64> = x.chunks(3).map(|p| p[0]).collect();
    let x_nose = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let length = x_nose - xs.iter().cloned().fold(f64::INFINITY, f64::min);
    let (free, map) = independent_nodes(&x);
    let mut g = Graph::new();
    let free_var = g.input_with("independent_nodes", Array::new([free.len() / 3, 3], free));
    let nodes = anguilla_ops::gather(&mut g, free_var, 0, &map).unwrap();
    let speed = g.input_with("speed_m_s", Array::scalar(0.297));
    let f = g.input_with("frequency_hz", Array::scalar(frequency_hz));
    let a_tail = g.input_with("a_tail_m", Array::scalar(a_tail_fraction * length));
    let kin = travelling_wave(&mut g, nodes, x_nose, length, 1.0, f, a_tail, steps_per_cycle, cycles).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    let ex = g.constant(Array::vector(vec![-1.0, 0.0, 0.0]));
    let v = anguilla_ops::mul(&mut g, ex, speed).unwrap();
    let options = UnsteadyOptions::default();
    let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &options).unwrap();
    let nu = g.constant(Array::scalar(1.0e-6));
    let fr = friction(&mut g, &surface, &meshes, &flow, nu, options.density_kg_m3).unwrap();
    let one = g.constant(Array::scalar(1.0));
    let (_, mean_total) = total_force(&mut g, flow.pressure_force_n, fr.force_n, one, one).unwrap();
    (g, [free_var, speed, f, a_tail], flow.mean_pressure_force_n, mean_total)
}

use anguilla_graph::VarId;

/// The nose face's corner triangles once made these fail (0.6 % and 2.7×): their gradient of
/// μ used the chord to the side panel across the corner projected on the triangle's plane,
/// which swings with the triangle's tilt, so the force was a steep (but smooth) function of
/// the nose nodes' x and the central differences were off, not the derivatives (see
/// `fluid::tests::surface_gradient_across_the_eel_nose_corner_is_smooth_in_the_nodes`).
#[test]
fn eel_travelling_wave_mean_pressure_force_derivatives_pass_check_derivatives() {
    let (g, inputs, pressure, _) = eel_b5(3, 3, 1.5, 0.1, 4, 1);
    let fx = anguilla_ops::Indices::vector(vec![0]);
    let mut g = g;
    let thrust = anguilla_ops::gather(&mut g, pressure, 0, &fx).unwrap();
    let report = check_derivatives(&g, &[thrust], &inputs, &[], &CheckOptions::rtol(1e-5)).unwrap();
    eprintln!("{report}");
    assert!(report.passed, "{report}");
}

#[test]
fn eel_travelling_wave_mean_force_with_boundary_layer_derivatives_pass_check_derivatives() {
    let (g, inputs, _, total) = eel_b5(3, 3, 1.5, 0.1, 4, 1);
    let fx = anguilla_ops::Indices::vector(vec![0]);
    let mut g = g;
    let total_x = anguilla_ops::gather(&mut g, total, 0, &fx).unwrap();
    let report = check_derivatives(&g, &[total_x], &inputs, &[], &CheckOptions::rtol(1e-5)).unwrap();
    eprintln!("{report}");
    assert!(report.passed, "{report}");
}

#[test]
#[ignore = "validation tables, about a minute in debug: cargo test -p anguilla-models --lib fluid::unsteady_tests -- --ignored --nocapture"]
fn validation_tables_added_mass_wagner_and_eel_amplitude_scaling() {
    // 6:1 spheroid axial added mass (Lamb: 0.04518).
    for n in [400, 800] {
        let (surface, x) = prolate_spheroid(6.0, 1.0, n).unwrap();
        let volume = std::f64::consts::PI / 6.0 * 6.0;
        let fx = accelerating_force_x(&surface, &x, 2.0, 0.05, 3);
        let k = -fx[2] / (1000.0 * volume * 2.0);
        eprintln!(
            "spheroid 6:1, {} panels: k1 = {k:.5} (Lamb 0.04518, {:+.2} %)",
            surface.n_panels(),
            100.0 * (k / 0.04518 - 1.0)
        );
    }
    // Impulsive start at AR 20 and 10 against Wagner (s = 2Ut/c at the mid-step time).
    let wagner = [(4.0, 0.75797), (6.0, 0.81255), (8.0, 0.84913), (10.0, 0.87504), (15.0, 0.91478), (20.0, 0.93665)];
    for (ar, ns) in [(20.0, 16), (10.0, 12)] {
        let (surface, x) = small_wing(ar, 0.12, 6, ns);
        let alpha = 2f64.to_radians();
        let steady = impulsive_lift(&surface, &x, ar, alpha, 1e3, 1)[0];
        let dt = 0.125;
        let cl = impulsive_lift(&surface, &x, ar, alpha, dt, 84);
        eprintln!("AR {ar}, {} panels: steady C_L/α = {:.4}/rad", surface.n_panels(), steady / alpha);
        for (s, phi) in wagner {
            // Mid-step time (k + ½)Δt = s/2 → k = s/(2Δt) − ½; interpolate between steps.
            let kf = s / (2.0 * dt) - 0.5;
            let k0 = kf.floor() as usize;
            let w = kf - k0 as f64;
            let c = (1.0 - w) * cl[k0] + w * cl[k0 + 1];
            eprintln!(
                "  s = {s:>4}: C_L/C_L,steady = {:.4}, Φ = {phi:.4}, deviation {:+.2} %",
                c / steady,
                100.0 * (c / steady / phi - 1.0)
            );
        }
    }
    // B5 eel at 1.5 Hz: amplitude scaling of the mean pressure thrust on a coarse mesh.
    let mut t = Vec::new();
    for a in [0.0, 0.05, 0.1] {
        let (g, _, pressure, total) = eel_b5(7, 5, 1.5, a, 30, 1);
        let mut p = Program::compile(&g, &[pressure, total]).unwrap();
        p.run().unwrap();
        let (tp, tt) = (p.get(pressure).unwrap()[0], p.get(total).unwrap()[0]);
        eprintln!("eel 7×5, 30 steps, a_tail = {a} L: mean pressure force x {tp:.5e} N, with friction {tt:.5e} N");
        t.push(tp);
    }
    eprintln!(
        "eel: (T(0.05 L) − T0)/(T(0.1 L) − T0) = {:.4} (amplitude² scaling: 0.25)",
        (t[1] - t[0]) / (t[2] - t[0])
    );
}

#[test]
#[ignore = "the B5 workload's timings (456 panels, 30/120 steps): run in release or with --ignored --nocapture"]
fn b5_workload_forward_and_gradient_times() {
    for steps in [30, 120] {
        let (mut g, inputs, pressure, total) = eel_b5(15, 11, 0.7, 0.1, steps, 1);
        let fx = anguilla_ops::Indices::vector(vec![0]);
        let net = anguilla_ops::gather(&mut g, total, 0, &fx).unwrap();
        let grads = anguilla_graph::derivative(&mut g, net, &inputs).unwrap();
        let mut fwd = Program::compile(&g, &[pressure, net]).unwrap();
        let t = std::time::Instant::now();
        fwd.run().unwrap();
        let t_fwd = t.elapsed().as_secs_f64();
        let mut outs = vec![net];
        outs.extend(&grads);
        let mut grad = Program::compile(&g, &outs).unwrap();
        let t = std::time::Instant::now();
        grad.run().unwrap();
        let t_grad = t.elapsed().as_secs_f64();
        let rss = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("VmHWM:"))
                    .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
            })
            .unwrap_or(0.0)
            / 1024.0;
        eprintln!(
            "{{\"bench\":\"B5\",\"steps\":{steps},\"net_force_mean_n\":{:.6e},\"thrust_pressure_mean_n\":{:.6e},\"t_forward_s\":{t_fwd:.3},\"t_gradient_s\":{t_grad:.3},\"gradient_ratio\":{:.2},\"peak_rss_mb\":{rss:.0}}}",
            fwd.get(net).unwrap()[0],
            fwd.get(pressure).unwrap()[0],
            t_grad / t_fwd
        );
    }
}

#[test]
fn spheroid_axial_added_mass_from_constant_acceleration_matches_lamb() {
    let (surface, x) = prolate_spheroid(6.0, 1.0, 400).unwrap();
    let volume = std::f64::consts::PI / 6.0 * 6.0;
    let fx = accelerating_force_x(&surface, &x, 2.0, 0.05, 3);
    let k = -fx[2] / (1000.0 * volume * 2.0);
    eprintln!("spheroid 6:1, {} panels: k1 = {k:.5} (Lamb 0.04518)", surface.n_panels());
    assert!((k / 0.04518 - 1.0).abs() < 0.02, "{k}");
}

#[test]
fn eel_travelling_wave_thrust_is_positive_and_scales_with_amplitude_squared() {
    let mut t = Vec::new();
    for a in [0.0, 0.05, 0.1] {
        let (g, _, pressure, _) = eel_b5(7, 5, 1.5, a, 30, 1);
        let mut p = Program::compile(&g, &[pressure]).unwrap();
        p.run().unwrap();
        t.push(p.get(pressure).unwrap()[0]);
    }
    let ratio = (t[1] - t[0]) / (t[2] - t[0]);
    eprintln!("eel 7×5 at 1.5 Hz: mean pressure force x {t:?} N; half-amplitude change ratio {ratio:.4}");
    assert!(t[2] > 0.0, "{t:?}");
    assert!((ratio / 0.25 - 1.0).abs() < 0.1, "{ratio}");
}

/// The error of a march on a 96-panel sphere over 3 steps whose step meshes are the sphere's
/// nodes except at step 1, where `spoil` changes them.
fn march_error(spoil: impl Fn(&mut [f64])) -> String {
    let (surface, x) = sphere(1.0, 96).unwrap();
    let n_nodes = surface.n_nodes();
    let mut nodes = Vec::new();
    for k in 0..3 {
        let mut step = x.clone();
        if k == 1 {
            spoil(&mut step);
        }
        nodes.extend(step);
    }
    let mut g = Graph::new();
    let meshes = StepMeshes {
        nodes_m: g.input_with("step_nodes", Array::new([3, n_nodes, 3], nodes)),
        velocities_m_s: g.constant(Array::zeros([3, n_nodes, 3])),
        dt_s: g.constant(Array::scalar(0.1)),
        n_steps: 3,
    };
    let v = g.input_with("free_stream_m_s", Array::vector(vec![1.0, 0.0, 0.0]));
    let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &UnsteadyOptions::default()).unwrap();
    let mut p = Program::compile(&g, &[flow.mean_pressure_force_n]).unwrap();
    p.run().unwrap_err().to_string()
}

#[test]
fn a_non_finite_node_during_the_march_is_a_one_line_error_naming_the_step_and_node() {
    let e = march_error(|x| x[3 * 7 + 1] = f64::NAN);
    eprintln!("{e}");
    assert!(e.contains("step 1") && e.contains("position of node (") && e.contains("(index 7)"), "{e}");
    assert!(!e.contains('\n'), "{e}");
}

#[test]
fn a_degenerate_step_mesh_is_a_one_line_error_naming_the_step_not_a_nan() {
    // The sphere squashed flat: its two halves coincide and its equator has no area.
    let e = march_error(|x| x.chunks_mut(3).for_each(|p| p[2] = 0.0));
    eprintln!("{e}");
    assert!(e.contains("step 1"), "{e}");
    assert!(!e.contains('\n'), "{e}");
}
