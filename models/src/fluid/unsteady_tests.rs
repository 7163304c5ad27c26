//! Tests of the time march: added mass from constant acceleration, the wing's impulsive start
//! and heave against the classical 2-D results, and derivatives through the whole march.

use super::*;
use anguilla_graph::{Array, CheckOptions, Graph, Program, check_derivatives};

/// The x-force of every step of a closed body accelerating from rest at `a` (m/s²) along +x in
/// still water, and its enclosed volume.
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
    eprintln!("sphere {} panels: F_x per step {fx:?}, exact −½ρVa = {exact:.4}, with the panels' volume {panel_volume:.4}", surface.n_panels());
    assert_eq!(fx[0].abs() < 1e-6 * exact.abs(), true, "first step has no ∂μ/∂t: {}", fx[0]);
    for &f in &fx[1..] {
        assert!((f / exact - 1.0).abs() < 0.02, "{f} vs {exact}");
    }
}
