//! Steady closed-body panel solutions against exact potential flow, over three meshes each:
//! the sphere's Cp against 1 − (9/4)·sin²θ and a 6:1 prolate spheroid's against Lamb's
//! Cp = 1 − (1 + k1)²(1 − n_x²) (k1 = 0.04518), with the RMS error, the observed order of
//! convergence and the drag; then the influence kernel's primal and reverse times for the eel
//! body (456 panels) and a ~2 000-panel sphere.
//!
//! `cargo run --release --example fluid_steady_convergence`

use anguilla_graph::{Array, Graph, Program};
use anguilla_models::fluid::{
    Surface, eel_body, influence_values, influence_vjp_values, node_input, prolate_spheroid, sphere, steady_flow,
};
use anguilla_models::geometry::PanelMeshOptions;
use std::time::Instant;

/// Lamb's axial added-mass coefficient of a prolate spheroid of length/diameter `ratio`.
fn lamb_k1(ratio: f64) -> f64 {
    let e = (1.0 - 1.0 / (ratio * ratio)).sqrt();
    let alpha0 = 2.0 * (1.0 - e * e) / e.powi(3) * (0.5 * ((1.0 + e) / (1.0 - e)).ln() - e);
    alpha0 / (2.0 - alpha0)
}

/// RMS Cp error against the exact solution and |drag|/(½ρU²·frontal area).
fn solve(surface: &Surface, x: &[f64], length_m: f64, diameter_m: f64) -> (f64, f64, f64) {
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", x);
    let v = g.input_with("free_stream_m_s", Array::vector(vec![-1.0, 0.0, 0.0]));
    let flow = steady_flow(&mut g, surface, nodes, v, 1000.0).expect("steady flow");
    let mut p = Program::compile(&g, &[flow.cp, flow.geometry.centres, flow.force_n]).expect("compile");
    let t = Instant::now();
    p.run().expect("run");
    let elapsed = t.elapsed().as_secs_f64();
    let (cp, c, f) = (p.get(flow.cp).unwrap(), p.get(flow.geometry.centres).unwrap(), p.get(flow.force_n).unwrap());
    let (a, b) = (0.5 * length_m, 0.5 * diameter_m);
    let k1 = if (length_m - diameter_m).abs() < 1e-12 { 0.5 } else { lamb_k1(length_m / diameter_m) };
    let mut sq = 0.0;
    for (k, cpk) in cp.iter().enumerate() {
        // Exact outward normal of the body at the panel centre's direction.
        let nrm = [c[3 * k] / (a * a), c[3 * k + 1] / (b * b), c[3 * k + 2] / (b * b)];
        let nx2 = nrm[0] * nrm[0] / (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
        let exact = 1.0 - (1.0 + k1).powi(2) * (1.0 - nx2);
        sq += (cpk - exact).powi(2);
    }
    let q_area = 0.5 * 1000.0 * std::f64::consts::PI * b * b;
    ((sq / cp.len() as f64).sqrt(), f[0].abs() / q_area, elapsed)
}

fn convergence(name: &str, length_m: f64, diameter_m: f64, counts: [usize; 3]) {
    println!("{name}: panels, Cp RMS error, |drag|/(q·A_frontal), solve time (s), observed order");
    let mut prev: Option<(usize, f64)> = None;
    for n in counts {
        let (surface, x) = if name == "sphere" {
            sphere(diameter_m, n).expect("sphere")
        } else {
            prolate_spheroid(length_m, diameter_m, n).expect("spheroid")
        };
        let (rms, drag, t) = solve(&surface, &x, length_m, diameter_m);
        let np = surface.n_panels();
        let order = prev.map(|(n0, e0)| (e0 / rms).ln() / (0.5 * (np as f64 / n0 as f64).ln()));
        println!("  {np:5} {rms:.5} {drag:.2e} {t:7.2} {}", order.map_or("-".to_string(), |o| format!("{o:.2}")));
        prev = Some((np, rms));
    }
}

fn time_kernel(name: &str, surface: &Surface, x: &[f64]) {
    let topo = surface.topology();
    let centres: Vec<f64> = topo
        .corners()
        .iter()
        .flat_map(|c| (0..3).map(move |d| 0.25 * c.iter().map(|&k| x[3 * k + d]).sum::<f64>()).collect::<Vec<_>>())
        .collect();
    let n = topo.n_panels();
    let reps = if n < 1000 { 10 } else { 2 };
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(influence_values(topo, x, &centres));
    }
    let t_primal = t.elapsed().as_secs_f64() / reps as f64;
    let bars: Vec<f64> = (0..n * n).map(|k| ((k * 7919) % 1000) as f64 / 1000.0 - 0.5).collect();
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(influence_vjp_values(topo, x, &centres, &bars, &bars));
    }
    let t_vjp = t.elapsed().as_secs_f64() / reps as f64;
    println!(
        "influence kernel, {name} ({n} panels, {n}² pairs): primal {:.1} ms, reverse {:.1} ms (ratio {:.2}), {:.1} ns per pair",
        1e3 * t_primal,
        1e3 * t_vjp,
        t_vjp / t_primal,
        1e9 * t_primal / (n * n) as f64
    );
}

fn main() {
    convergence("sphere", 1.0, 1.0, [500, 1000, 2000]);
    convergence("6:1 prolate spheroid", 6.0, 1.0, [500, 1000, 2000]);
    let (eel, x, _) = eel_body(PanelMeshOptions::default()).expect("eel body");
    time_kernel("eel body", &eel, &x);
    let (s, x) = sphere(1.0, 2000).expect("sphere");
    time_kernel("sphere", &s, &x);
}
