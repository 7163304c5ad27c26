//! The unsteady panel method against its classical oracles, printed as tables: added mass of a
//! sphere and a 6:1 spheroid from constant acceleration; a rectangular wing's impulsive start
//! against Wagner's Φ(s) (aspect ratios 20 and 10); steady lift slopes at aspect ratios 4 and 6
//! against the converged lifting-surface values; heave against Theodorsen (lift amplitude and
//! phase) and Garrick (mean thrust); the B5 travelling-wave eel at 1.5 Hz (amplitude scaling,
//! three meshes) and the B5 workload's forward and gradient times.
//!
//! `cargo run --release --example fluid_validation [added-mass|wagner|slope|heave|eel|b5]`

use anguilla_graph::{Array, Graph, Program, VarId, derivative};
use anguilla_models::fluid::{
    Surface, UnsteadyOptions, WingOptions, constant_acceleration, eel_body, friction, heave, node_input,
    prolate_spheroid, rectangular_wing, rigid_steady, sphere, step_meshes, total_force, travelling_wave, unsteady_flow,
};
use anguilla_models::geometry::PanelMeshOptions;
use std::f64::consts::PI;
use std::time::Instant;

const RHO: f64 = 1000.0;

fn lamb_k1(ratio: f64) -> f64 {
    let e = (1.0 - 1.0 / (ratio * ratio)).sqrt();
    let alpha0 = 2.0 * (1.0 - e * e) / e.powi(3) * (0.5 * ((1.0 + e) / (1.0 - e)).ln() - e);
    alpha0 / (2.0 - alpha0)
}

fn forces(g: &Graph, out: VarId) -> Vec<[f64; 3]> {
    let mut p = Program::compile(g, &[out]).expect("compile");
    p.run().expect("run");
    p.get(out).expect("forces").chunks(3).map(|f| [f[0], f[1], f[2]]).collect()
}

fn added_mass() {
    println!("## Added mass from constant acceleration (a = 2 m/s², Δt = 0.05 s, still water)");
    println!("| body | panels | k (panel) | k (exact) | error |");
    println!("|---|---|---|---|---|");
    for (name, ratio, n) in
        [("sphere", 1.0, 400), ("sphere", 1.0, 1600), ("spheroid 6:1", 6.0, 800), ("spheroid 6:1", 6.0, 2000)]
    {
        let (surface, x) = if ratio == 1.0 { sphere(1.0, n).unwrap() } else { prolate_spheroid(6.0, 1.0, n).unwrap() };
        let volume = if ratio == 1.0 { PI / 6.0 } else { PI / 6.0 * 6.0 };
        let mut g = Graph::new();
        let nodes = node_input(&mut g, "nodes", &x);
        let kin = constant_acceleration(&mut g, nodes, [1.0, 0.0, 0.0], 2.0, 0.05, 3).unwrap();
        let meshes = step_meshes(&mut g, &kin).unwrap();
        let v = g.input_with("v", Array::vector(vec![0.0; 3]));
        let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &UnsteadyOptions::default()).unwrap();
        let f = forces(&g, flow.pressure_force_n);
        let k = -f[2][0] / (RHO * volume * 2.0);
        let exact = if ratio == 1.0 { 0.5 } else { lamb_k1(ratio) };
        println!("| {name} | {} | {k:.5} | {exact:.5} | {:+.2} % |", surface.n_panels(), 100.0 * (k / exact - 1.0));
    }
}

fn wing(aspect_ratio: f64, n_chordwise: usize, n_spanwise: usize, thickness: f64) -> (Surface, Vec<f64>) {
    rectangular_wing(&WingOptions { aspect_ratio, chord_m: 1.0, thickness_ratio: thickness, n_chordwise, n_spanwise })
        .unwrap()
}

/// Lift coefficient per step of a wing held at `alpha` in a unit free stream from t = 0.
fn impulsive(surface: &Surface, x: &[f64], span: f64, alpha: f64, dt: f64, n_steps: usize) -> Vec<f64> {
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", x);
    let kin = rigid_steady(&mut g, nodes, dt, n_steps).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    let v = g.input_with("v", Array::vector(vec![alpha.cos(), 0.0, alpha.sin()]));
    let flow = unsteady_flow(&mut g, surface, x, &meshes, v, &UnsteadyOptions::default()).unwrap();
    forces(&g, flow.pressure_force_n)
        .iter()
        .map(|f| (f[2] * alpha.cos() - f[0] * alpha.sin()) / (0.5 * RHO * span))
        .collect()
}

fn wagner_exact(s: f64) -> f64 {
    // Table of fluid-validation.md §4c, linear in between.
    let t = [
        (0.0, 0.5),
        (0.25, 0.52943),
        (0.5, 0.55566),
        (1.0, 0.60061),
        (1.5, 0.63785),
        (2.0, 0.66929),
        (3.0, 0.71956),
        (4.0, 0.75797),
        (5.0, 0.78820),
        (6.0, 0.81255),
        (8.0, 0.84913),
        (10.0, 0.87504),
        (15.0, 0.91478),
        (20.0, 0.93665),
        (30.0, 0.95916),
    ];
    for w in t.windows(2) {
        if s <= w[1].0 {
            return w[0].1 + (w[1].1 - w[0].1) * (s - w[0].0) / (w[1].0 - w[0].0);
        }
    }
    1.0
}

fn wagner() {
    println!("## Impulsive start vs Wagner Φ(s), α = 2°, t/c = 0.12, Δt = c/(8U) (s = 2Ut/c)");
    for (ar, nc, ns) in [(20.0, 8, 24), (10.0, 8, 16)] {
        let (surface, x) = wing(ar, nc, ns, 0.12);
        let alpha = 2f64.to_radians();
        let steady = impulsive(&surface, &x, ar, alpha, 1e3, 1)[0];
        let dt = 0.125;
        let n = 84;
        let cl = impulsive(&surface, &x, ar, alpha, dt, n);
        println!("AR {ar}: {} panels, steady C_L {steady:.5} ({:.4}/rad)", surface.n_panels(), steady / alpha);
        println!("| s | C_L/C_L,steady | Φ(s) | deviation |");
        println!("|---|---|---|---|");
        let mut worst: f64 = 0.0;
        for (k, c) in cl.iter().enumerate() {
            let s = 2.0 * (k as f64 + 0.5) * dt; // mid-step time
            let ratio = c / steady;
            let dev = ratio / wagner_exact(s) - 1.0;
            if (4.0..=20.0).contains(&s) {
                worst = worst.max(dev.abs());
            }
            if k % 4 == 3 {
                println!("| {s:.2} | {ratio:.4} | {:.4} | {:+.2} % |", wagner_exact(s), 100.0 * dev);
            }
        }
        println!("AR {ar}: largest |deviation| for 4 ≤ s ≤ 20: {:.2} %", 100.0 * worst);
    }
}

fn slope() {
    println!("## Steady lift slope (α = 2°), thickness t/c = 0.12: 2-D thickness factor 1 + 0.77·t/c = 1.092 stated");
    println!("| AR | panels | C_Lα (panel) | C_Lα/1.092 | lifting surface | error (corrected) |");
    println!("|---|---|---|---|---|---|");
    for (ar, oracle) in [(4.0, 3.63), (6.0, 4.23)] {
        for (nc, ns) in [(8, 16), (12, 24)] {
            let (surface, x) = wing(ar, nc, ns, 0.12);
            let alpha = 2f64.to_radians();
            let cl = impulsive(&surface, &x, ar, alpha, 1e3, 1)[0] / alpha;
            let corrected = cl / (1.0 + 0.77 * 0.12);
            println!(
                "| {ar} | {} | {cl:.4} | {corrected:.4} | {oracle} | {:+.2} % |",
                surface.n_panels(),
                100.0 * (corrected / oracle - 1.0)
            );
        }
    }
}

/// Theodorsen's C(k) at the table's k (fluid-validation.md §4a).
fn theodorsen(k: f64) -> (f64, f64) {
    match k {
        _ if (k - 0.1).abs() < 1e-9 => (0.83192, -0.17230),
        _ if (k - 0.5).abs() < 1e-9 => (0.59794, -0.15071),
        _ => (0.53943, -0.10027),
    }
}

fn heave_table() {
    println!("## Heave h = h0·sin ωt, h0/b = 0.1, AR 10, t/c = 0.12: lift vs Theodorsen, mean thrust vs Garrick");
    println!(
        "| k | |C_L| panel | |C_L| Theodorsen | ratio | phase panel (deg) | phase Theodorsen | C_T panel | C_T Garrick | ratio |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (surface, x) = wing(10.0, 8, 16, 0.12);
    for k in [0.1, 0.5, 1.0] {
        // b = c/2 = 0.5, U = 1: ω = k U/b.
        let b = 0.5;
        let omega = k / b;
        let f = omega / (2.0 * PI);
        let h0 = 0.1 * b;
        let steps_per_cycle = 40;
        let cycles = 3;
        let dt = 1.0 / (f * steps_per_cycle as f64);
        let n = steps_per_cycle * cycles;
        let mut g = Graph::new();
        let nodes = node_input(&mut g, "nodes", &x);
        let kin = heave(&mut g, nodes, [0.0, 0.0, 1.0], h0, f, dt, n).unwrap();
        let meshes = step_meshes(&mut g, &kin).unwrap();
        let v = g.input_with("v", Array::vector(vec![1.0, 0.0, 0.0]));
        let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &UnsteadyOptions::default()).unwrap();
        let fs = forces(&g, flow.pressure_force_n);
        let q_s = 0.5 * RHO * 10.0;
        // Fourier coefficients of the last cycle at mid-step times.
        let (mut a_s, mut a_c, mut thrust) = (0.0, 0.0, 0.0);
        #[allow(clippy::needless_range_loop)]
        for kk in n - steps_per_cycle..n {
            let t = (kk as f64 + 0.5) * dt;
            let cl = fs[kk][2] / q_s;
            a_s += 2.0 * cl * (omega * t).sin() / steps_per_cycle as f64;
            a_c += 2.0 * cl * (omega * t).cos() / steps_per_cycle as f64;
            thrust += -fs[kk][0] / q_s / steps_per_cycle as f64;
        }
        // Theodorsen for h = h0 sin ωt (h positive up, lift up): L = πρb²(−ḧ) + 2πρUbC(k)(−ḣ), per unit span.
        let (fr, gi) = theodorsen(k);
        // With h = Im(h0 e^{iωt}) and U = 1: C_L = Im(Ĉ e^{iωt}), Ĉ = h0(πbω² − 2πiωC(k)), so the
        // sin ωt coefficient is h0(πbω² + 2πωG) and the cos ωt one −2πωF·h0.
        let c_nc = PI * b * h0 * omega * omega;
        let circ = -2.0 * PI * h0 * omega;
        let th_sin = c_nc + circ * (-gi);
        let th_cos = circ * fr;
        let amp_th = (th_sin * th_sin + th_cos * th_cos).sqrt();
        let amp = (a_s * a_s + a_c * a_c).sqrt();
        let ph = a_c.atan2(a_s).to_degrees();
        let ph_th = th_cos.atan2(th_sin).to_degrees();
        let ct_garrick = PI * k * k * (h0 / b).powi(2) * (fr * fr + gi * gi);
        println!(
            "| {k} | {amp:.4} | {amp_th:.4} | {:.3} | {ph:.1} | {ph_th:.1} | {thrust:.5} | {ct_garrick:.5} | {:.3} |",
            amp / amp_th,
            thrust / ct_garrick
        );
    }
}

/// The B5 workload (with the boundary layer) on an eel mesh: (mean pressure force x, mean total
/// force x) and the graph parts for timing.
fn eel(
    n_side: (usize, usize),
    frequency_hz: f64,
    a_tail_fraction: f64,
    steps_per_cycle: usize,
    checkpoints: usize,
) -> (Graph, Vec<VarId>, VarId, VarId, usize) {
    let (surface, x, _) = eel_body(PanelMeshOptions { n_side_chordwise: n_side.0, n_side_spanwise: n_side.1 }).unwrap();
    let xs: Vec<f64> = x.chunks(3).map(|p| p[0]).collect();
    let x_nose = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let length = x_nose - xs.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", &x);
    let speed = g.input_with("speed_m_s", Array::scalar(0.297));
    let f = g.input_with("frequency_hz", Array::scalar(frequency_hz));
    let a_tail = g.input_with("a_tail_m", Array::scalar(a_tail_fraction * length));
    let kin = travelling_wave(&mut g, nodes, x_nose, length, 1.0, f, a_tail, steps_per_cycle, 1).unwrap();
    let meshes = step_meshes(&mut g, &kin).unwrap();
    let ex = g.constant(Array::vector(vec![-1.0, 0.0, 0.0]));
    let v = anguilla_ops::mul(&mut g, ex, speed).unwrap();
    let options = UnsteadyOptions { checkpoints, ..UnsteadyOptions::default() };
    let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &options).unwrap();
    let nu = g.constant(Array::scalar(1.0e-6));
    let fr = friction(&mut g, &surface, &meshes, &flow, nu, RHO).unwrap();
    let one = g.constant(Array::scalar(1.0));
    let (_, mean_total) = total_force(&mut g, flow.pressure_force_n, fr.force_n, one, one).unwrap();
    let idx = anguilla_ops::Indices::vector(vec![0]);
    let thrust = anguilla_ops::gather(&mut g, flow.mean_pressure_force_n, 0, &idx).unwrap();
    let net = anguilla_ops::gather(&mut g, mean_total, 0, &idx).unwrap();
    (g, vec![nodes, speed, f, a_tail], thrust, net, surface.n_panels())
}

fn eel_table() {
    println!("## B5 travelling-wave eel at f = 1.5 Hz, 30 steps: mean pressure thrust (N)");
    println!("| mesh (N × S) | panels | a_tail = 0 | 0.05 L | 0.1 L | (T(0.05)−T0)/(T(0.1)−T0) | net force (0.1 L) |");
    println!("|---|---|---|---|---|---|---|");
    for n_side in [(7, 5), (11, 7), (15, 11), (23, 15)] {
        let mut row = Vec::new();
        let mut net = 0.0;
        let mut panels = 0;
        for a in [0.0, 0.05, 0.1] {
            let (g, _, thrust, total, n) = eel(n_side, 1.5, a, 30, 8);
            let mut p = Program::compile(&g, &[thrust, total]).unwrap();
            p.run().unwrap();
            row.push(p.get(thrust).unwrap()[0]);
            net = p.get(total).unwrap()[0];
            panels = n;
        }
        println!(
            "| {} × {} | {panels} | {:.4e} | {:.4e} | {:.4e} | {:.4} | {net:.4e} |",
            n_side.0,
            n_side.1,
            row[0],
            row[1],
            row[2],
            (row[1] - row[0]) / (row[2] - row[0])
        );
    }
}

fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(|l| l.split_whitespace().nth(1).unwrap().parse::<f64>().unwrap())
        })
        .unwrap_or(0.0)
        / 1024.0
}

fn b5(steps: usize, f_hz: f64) {
    let (mut g, inputs, thrust, net, panels) = eel((15, 11), f_hz, 0.1, steps, 8);
    let grads = derivative(&mut g, net, &inputs).unwrap();
    let mut fwd = Program::compile(&g, &[thrust, net]).unwrap();
    let t = Instant::now();
    fwd.run().unwrap();
    let t_fwd = t.elapsed().as_secs_f64();
    let mut outs = vec![net];
    outs.extend(&grads);
    let mut grad = Program::compile(&g, &outs).unwrap();
    let t = Instant::now();
    grad.run().unwrap();
    let t_grad = t.elapsed().as_secs_f64();
    println!(
        "{{\"bench\":\"B5\",\"panels\":{panels},\"steps\":{steps},\"frequency_hz\":{f_hz},\"net_force_mean_n\":{:.6e},\"thrust_pressure_mean_n\":{:.6e},\"t_forward_s\":{t_fwd:.3},\"t_gradient_s\":{t_grad:.3},\"gradient_ratio\":{:.2},\"peak_rss_mb\":{:.0},\"dnet_dU\":{:.6e},\"dnet_df\":{:.6e},\"dnet_da\":{:.6e}}}",
        fwd.get(net).unwrap()[0],
        fwd.get(thrust).unwrap()[0],
        t_grad / t_fwd,
        rss_mb(),
        grad.get(grads[1]).unwrap()[0],
        grad.get(grads[2]).unwrap()[0],
        grad.get(grads[3]).unwrap()[0],
    );
}

fn main() {
    let which: Vec<String> = std::env::args().skip(1).collect();
    let all = which.is_empty();
    let want = |s: &str| all || which.iter().any(|w| w == s);
    if want("added-mass") {
        added_mass();
    }
    if want("slope") {
        slope();
    }
    if want("wagner") {
        wagner();
    }
    if want("heave") {
        heave_table();
    }
    if want("eel") {
        eel_table();
    }
    if want("b5") {
        for s in [30, 120, 480] {
            b5(s, 0.7);
        }
    }
}
