//! Verification of the dynamic geometry and the energy cost: the fit reproduces what it can
//! represent, zero pressure leaves the body at the baseline, the phases, the mirrored stroke,
//! the rigid head, the composed mesh map, the body wave, and the derivatives of the whole chain
//! through the structure solve.

use super::*;
use crate::geometry::{Design, PanelMeshOptions, basis_matrix};
use crate::structure::{ElementKind, StepOptions, step_to};
use anguilla_graph::{Array, CheckOptions, Graph, Program, check_derivatives};
use anguilla_ops::{mul, sum_all};
use std::f64::consts::PI;

/// A deterministic set of control vectors (m): an arc-like lateral shape, a small shortening
/// and a small vertical part, so every component is exercised.
fn synthetic_control_vectors() -> Vec<f64> {
    let z = [4e-3, 1e-3, 0.0, 1.2e-3, 4.5e-3];
    let x = [8e-4, 2e-4, 0.0, -2.5e-4, -9e-4];
    let y = [1e-4, -5e-5, 0.0, 3e-5, -1.2e-4];
    (0..5).flat_map(|c| [x[c], y[c], z[c]]).collect()
}

fn level0_point(pressure_pa: f64) -> SwimPoint {
    let design = ModuleDesign::baseline_design().unwrap();
    SwimPoint { design, pressure_pa, frequency_hz: 0.7, speed_m_s: 0.2974 }
}

fn level0_setup() -> SwimSetup {
    SwimSetup { level: 0, ..SwimSetup::default() }
}

/// Static body points and the dynamic body points and panel nodes for given control vectors.
struct Synthetic {
    prog: Program,
    body: anguilla_graph::VarId,
    panels: anguilla_graph::VarId,
    /// Instant 5 of the panel nodes from the list form ([`split_instants`]).
    instant5: anguilla_graph::VarId,
    dynamic: DynamicGeometry,
    base_ctrl: Vec<[f64; 3]>,
    base_panels: Vec<[f64; 3]>,
}

fn synthetic(options: &DynamicOptions, cv: &[f64]) -> Synthetic {
    let geo = baseline_geometry().unwrap();
    let dynamic = DynamicGeometry::new(&geo, options).unwrap();
    let base_ctrl = geo.body.volume.control_points().to_vec();
    let panel = geo.panel_mesh(PanelMeshOptions::default()).unwrap();
    let basis = basis_matrix(&geo.body.volume, panel.params()).unwrap();
    let mut g = Graph::new();
    let p = g.constant(Array::new([base_ctrl.len(), 3], base_ctrl.iter().flatten().copied().collect()));
    let c = g.input_with("control_vectors_m", Array::new([5, 3], cv.to_vec()));
    let body = dynamic_body_points(&mut g, &dynamic, p, c).unwrap();
    let panels = dynamic_mesh_nodes(&mut g, &dynamic, &basis, p, c).unwrap();
    let instant5 = split_instants(&mut g, panels).unwrap()[5];
    let mut prog = Program::compile(&g, &[body, panels, instant5]).unwrap();
    prog.run().unwrap();
    let base_panels = basis.apply(&base_ctrl);
    Synthetic { prog, body, panels, instant5, dynamic, base_ctrl, base_panels }
}

/// Displacement `[k][n][d]` of `v` (flattened (K, n, 3)) from `base`.
fn displacements(v: &[f64], base: &[[f64; 3]]) -> Vec<Vec<[f64; 3]>> {
    let n = base.len();
    v.chunks_exact(3 * n)
        .map(|inst| inst.chunks_exact(3).zip(base).map(|(x, b)| [x[0] - b[0], x[1] - b[1], x[2] - b[2]]).collect())
        .collect()
}

#[test]
fn fit_reproduces_a_displacement_that_is_a_quadratic_spline_of_the_module_parameter() {
    let module = baseline_module_mesh(0).unwrap();
    let (lo, hi) = module_u_range(&module).unwrap();
    let cv = synthetic_control_vectors();
    let cv_ref = &cv;
    let d: Vec<f64> = module
        .params
        .iter()
        .flat_map(|p| {
            let e = displacement_basis((p[0] - lo) / (hi - lo));
            (0..3).map(move |k| (0..5).map(|c| e[c] * cv_ref[3 * c + k]).sum::<f64>())
        })
        .collect();
    let mut g = Graph::new();
    let x = g.input_with("nodal_displacement_m", Array::new([module.params.len(), 3], d));
    let c = displacement_fit(&mut g, &module, x).unwrap();
    let mut prog = Program::compile(&g, &[c]).unwrap();
    prog.run().unwrap();
    let got = prog.get(c).unwrap();
    let err = got.iter().zip(&cv).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(err < 1e-15, "largest control-vector error {err:.3e} m");
    // The basis: a partition of unity inside, continued linearly outside.
    let e = displacement_basis(0.4);
    assert!((e.iter().sum::<f64>() - 1.0).abs() < 1e-15);
    let (a, b, c3) = (displacement_basis(1.0), displacement_basis(1.3), displacement_basis(1.6));
    for k in 0..5 {
        assert!(((b[k] - a[k]) - 0.5 * (c3[k] - a[k])).abs() < 1e-14, "extrapolation is linear");
    }
    assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-14, "a rigid translation stays rigid outside");
}

#[test]
fn zero_pressure_leaves_every_instant_at_the_baseline_panel_nodes() {
    let sg = SwimGraph::new(&level0_setup(), &level0_point(0.0)).unwrap();
    let k = sg.panels;
    let mut prog =
        Program::compile(&sg.design.structure.graph, &[k.positions, k.velocities_m_s, sg.cost_of_transport]).unwrap();
    prog.run().unwrap();
    let geo = baseline_geometry().unwrap();
    let base = basis_matrix(&geo.body.volume, sg.panel_mesh.params()).unwrap().apply(geo.body.volume.control_points());
    let d = displacements(prog.get(k.positions).unwrap(), &base);
    assert_eq!(d.len(), DEFAULT_STEPS_PER_CYCLE + 1);
    let err = d.iter().flatten().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(err < 1e-12, "largest node offset from the baseline at zero pressure: {err:.3e} m");
    let v = prog.get(k.velocities_m_s).unwrap().iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(v < 1e-9, "largest node velocity {v:.3e} m/s");
    assert_eq!(prog.get(sg.cost_of_transport).unwrap()[0].abs(), 0.0);
}

#[test]
fn the_mesh_map_equals_the_panel_basis_applied_to_the_body_points_at_every_instant() {
    let s = synthetic(&DynamicOptions::default(), &synthetic_control_vectors());
    let geo = baseline_geometry().unwrap();
    let panel = geo.panel_mesh(PanelMeshOptions::default()).unwrap();
    let basis = basis_matrix(&geo.body.volume, panel.params()).unwrap();
    let body = s.prog.get(s.body).unwrap();
    let nodes = s.prog.get(s.panels).unwrap();
    let n_ctrl = s.base_ctrl.len();
    let mut err = 0.0_f64;
    for (k, inst) in body.chunks_exact(3 * n_ctrl).enumerate() {
        let p: Vec<[f64; 3]> = inst.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let x = basis.apply(&p);
        let got = &nodes[k * 3 * x.len()..(k + 1) * 3 * x.len()];
        err = x.iter().flatten().zip(got).fold(err, |m, (a, b)| m.max((a - b).abs()));
    }
    assert!(err < 1e-15, "{err:.3e} m");
    let n = 3 * panel.params().len();
    assert_eq!(s.prog.get(s.instant5).unwrap(), &nodes[5 * n..6 * n], "the list form holds the same instants");
}

/// Second divided differences in u of the slabs' lateral displacement at the slab triplet
/// nearest module `m`'s centre, at every instant: only module `m` bends there (the others
/// contribute first-order extrapolations, linear in u), so this signal is `sin(2πτ_k − φ_m)`
/// times a constant.
fn module_curvature(s: &Synthetic, body: &[f64], m: usize) -> Vec<f64> {
    let d = displacements(body, &s.base_ctrl);
    let (a, b) = s.dynamic.module_u[m];
    let centre = 0.5 * (a + b);
    let u = &s.dynamic.slab_u;
    let i = (1..u.len() - 1).min_by(|&i, &j| (u[i] - centre).abs().total_cmp(&(u[j] - centre).abs())).unwrap();
    assert!(u[i - 1] > a && u[i + 1] < b, "triplet inside module {m}");
    let at = |k: usize, i: usize| d[k][i * s.dynamic.slab_size][2];
    d.iter()
        .enumerate()
        .map(|(k, _)| {
            let s1 = (at(k, i + 1) - at(k, i)) / (u[i + 1] - u[i]);
            let s0 = (at(k, i) - at(k, i - 1)) / (u[i] - u[i - 1]);
            2.0 * (s1 - s0) / (u[i + 1] - u[i - 1])
        })
        .collect()
}

fn normalized(v: &[f64]) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.iter().map(|x| x / n).collect()
}

/// The exact phase relation: module 2's bending at instant k is module 1's at k − N/3, and
/// module 3's is module 2's a third of a cycle later still.
fn assert_phase_lags(s: &Synthetic, body: &[f64]) {
    let n = s.dynamic.options.steps_per_cycle;
    let kappa: Vec<Vec<f64>> = (0..3).map(|m| normalized(&module_curvature(s, body, m)[..n])).collect();
    for m in 1..3 {
        let err = (0..n).map(|k| (kappa[m][k] - kappa[m - 1][(k + n - n / 3) % n]).abs()).fold(0.0, f64::max);
        eprintln!("module {} lags module {m} by N/3 = {} instants: largest mismatch {err:.2e}", m + 1, n / 3);
        assert!(err < 1e-9, "module {} against module {m}: {err:.3e}", m + 1);
    }
}

#[test]
fn module_two_lags_module_one_by_a_third_of_a_cycle_and_the_modules_superpose() {
    let cv = synthetic_control_vectors();
    let options = DynamicOptions::default();
    let full = synthetic(&options, &cv);
    let body = full.prog.get(full.body).unwrap().to_vec();
    assert_phase_lags(&full, &body);
    // Superposition: the three modules' motions add up.
    let base = displacements(full.prog.get(full.panels).unwrap(), &full.base_panels);
    let mut sum = vec![vec![[0.0; 3]; full.base_panels.len()]; base.len()];
    for m in 0..3 {
        let one = DynamicOptions { modules: vec![options.modules[m]], ..options.clone() };
        let s = synthetic(&one, &cv);
        for (acc, d) in sum.iter_mut().zip(displacements(s.prog.get(s.panels).unwrap(), &s.base_panels)) {
            for (a, b) in acc.iter_mut().zip(d) {
                (0..3).for_each(|c| a[c] += b[c]);
            }
        }
    }
    let err = sum
        .iter()
        .flatten()
        .flatten()
        .zip(base.iter().flatten().flatten())
        .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err < 1e-15, "{err:.3e}");
}

#[test]
fn half_a_cycle_later_the_lateral_displacement_is_opposite() {
    let s = synthetic(&DynamicOptions::default(), &synthetic_control_vectors());
    let d = displacements(s.prog.get(s.panels).unwrap(), &s.base_panels);
    let n = s.dynamic.options.steps_per_cycle;
    let (mut lateral, mut other, mut peak) = (0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..=n / 2 {
        for (a, b) in d[k].iter().zip(&d[k + n / 2]) {
            lateral = lateral.max((a[2] + b[2]).abs());
            other = other.max((a[0] - b[0]).abs()).max((a[1] - b[1]).abs());
            peak = peak.max(a[2].abs());
        }
    }
    assert!(peak > 1e-3, "the body moves laterally ({peak:.3e} m)");
    assert!(lateral < 1e-16 && other < 1e-16, "z: {lateral:.3e}, x and y: {other:.3e} m");
    // The first and last instants are the same state (one closed cycle).
    let cycle = d[0].iter().zip(&d[n]).fold(0.0_f64, |m, (a, b)| (0..3).fold(m, |m, c| m.max((a[c] - b[c]).abs())));
    assert!(cycle < 1e-16, "{cycle:.3e}");
}

/// Largest residual of the least-squares line through `(t, y)`.
fn line_residual(t: &[f64], y: &[f64]) -> f64 {
    let n = t.len() as f64;
    let (mt, my) = (t.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let stt: f64 = t.iter().map(|v| (v - mt).powi(2)).sum();
    let sty: f64 = t.iter().zip(y).map(|(a, b)| (a - mt) * (b - my)).sum();
    let slope = sty / stt;
    t.iter().zip(y).map(|(a, b)| (b - my - slope * (a - mt)).abs()).fold(0.0, f64::max)
}

#[test]
#[allow(clippy::needless_range_loop)]
fn the_head_and_the_tail_move_as_rigid_links_of_the_end_modules() {
    let s = synthetic(&DynamicOptions::default(), &synthetic_control_vectors());
    let body = s.prog.get(s.body).unwrap();
    let d = displacements(body, &s.base_ctrl);
    let u = &s.dynamic.slab_u;
    let front = s.dynamic.module_u[0].1;
    let rear = s.dynamic.module_u[2].0;
    let head: Vec<usize> = (0..u.len()).filter(|&i| u[i] >= front).collect();
    let tail: Vec<usize> = (0..u.len()).filter(|&i| u[i] <= rear).collect();
    assert!(head.len() >= 5 && tail.len() >= 5, "{} head and {} tail slabs", head.len(), tail.len());
    let x_of = |i: usize| s.base_ctrl[i * s.dynamic.slab_size][0];
    let (mut worst_u, mut worst_x, mut peak) = (0.0_f64, 0.0_f64, 0.0_f64);
    for part in [&head, &tail] {
        let t: Vec<f64> = part.iter().map(|&i| u[i]).collect();
        let x: Vec<f64> = part.iter().map(|&i| x_of(i)).collect();
        for dk in &d {
            for c in 0..3 {
                let y: Vec<f64> = part.iter().map(|&i| dk[i * s.dynamic.slab_size][c]).collect();
                peak = peak.max(y.iter().fold(0.0_f64, |m, v| m.max(v.abs())));
                worst_u = worst_u.max(line_residual(&t, &y));
                worst_x = worst_x.max(line_residual(&x, &y));
            }
            // Every control point of a slab moves alike (cross-sections translate rigidly).
            for &i in part.iter() {
                let slab = &dk[i * s.dynamic.slab_size..(i + 1) * s.dynamic.slab_size];
                assert!(slab.iter().all(|p| (0..3).all(|c| (p[c] - slab[0][c]).abs() < 1e-15)));
            }
        }
    }
    eprintln!(
        "head and tail: largest deviation from a straight line {worst_u:.2e} m in u, {worst_x:.2e} m in x (peak {peak:.2e} m)"
    );
    assert!(peak > 1e-3 && worst_u < 1e-15, "linear in the body parameter: {worst_u:.3e} m");
    assert!(worst_x < 1e-6 * peak, "linear in x: {worst_x:.3e} m");
}

#[test]
fn dynamic_options_are_checked() {
    let geo = baseline_geometry().unwrap();
    for options in [
        DynamicOptions { steps_per_cycle: 31, ..DynamicOptions::default() },
        DynamicOptions { steps_per_cycle: 0, ..DynamicOptions::default() },
        DynamicOptions { modules: vec![], ..DynamicOptions::default() },
        DynamicOptions {
            modules: vec![ModuleSpan { x_rear_m: 0.1, x_front_m: 0.05, phase_rad: 0.0 }],
            ..DynamicOptions::default()
        },
    ] {
        let e = DynamicGeometry::new(&geo, &options).unwrap_err();
        assert!(e.to_string().contains("dynamic geometry"), "{e}");
    }
    let e = SwimGraph::new(&level0_setup(), &SwimPoint { speed_m_s: 0.0, ..level0_point(1e3) }).unwrap_err();
    assert!(e.to_string().contains("swimming speed"), "{e}");
}

/// The body wave of the real module at 20 kPa on the level-0 mesh: the bending phase lag per
/// module is exact; the lateral wave's length and speed are measured (slender-body estimate in
/// the issue: about 0.27 m and 0.19 m/s at 0.7 Hz); W and CoT are printed.
#[test]
fn the_body_wave_of_the_module_solution() {
    let sg = SwimGraph::new(&level0_setup(), &level0_point(20e3)).unwrap();
    let g = &sg.design.structure.graph;
    let mut prog = Program::compile(g, &[sg.body_points, sg.control_vectors, sg.work, sg.cost_of_transport]).unwrap();
    step_to(&mut prog, sg.design.structure.pressure, 0.0, 20e3, &StepOptions::default()).unwrap();
    let (w, cot) = (prog.get(sg.work).unwrap()[0], prog.get(sg.cost_of_transport).unwrap()[0]);
    let cv = prog.get(sg.control_vectors).unwrap().to_vec();
    eprintln!("20 kPa, level 0: W = {w:.5e} J, CoT = {cot:.5e} J/m at 0.7 Hz, 0.2974 m/s; D⁺ = {cv:.3?}");
    assert!(w > 0.0 && (cot - w * 0.7 / 0.2974).abs() < 1e-15 * cot.abs().max(1.0));
    // The same kinematics on the baseline control points (the design graph's body at the
    // baseline design is the baseline body) for the exact lag.
    let s = synthetic(&DynamicOptions::default(), &cv);
    let body = prog.get(sg.body_points).unwrap().to_vec();
    assert_phase_lags(&s, &body);
    // Lateral wave: the first harmonic of each slab's lateral displacement over the cycle
    // (exactly sinusoidal: |s|·D^{sign s} has z-component s·D_z).
    let d = displacements(&body, &s.base_ctrl);
    let n = s.dynamic.options.steps_per_cycle;
    let x_of = |i: usize| s.base_ctrl[i * s.dynamic.slab_size][0];
    let mut phases: Vec<(f64, f64, f64)> = Vec::new(); // (x, phase, amplitude)
    for i in 0..s.dynamic.slab_u.len() {
        let (mut a, mut b) = (0.0, 0.0);
        for (k, dk) in d.iter().enumerate().take(n) {
            let z = dk[i * s.dynamic.slab_size][2];
            let t = 2.0 * PI * k as f64 / n as f64;
            a += z * t.sin();
            b += z * t.cos();
        }
        phases.push((x_of(i), b.atan2(a), 2.0 * (a * a + b * b).sqrt() / n as f64));
    }
    // From the nose back: unwrap, then the slope over the actuated length.
    phases.reverse();
    for k in 1..phases.len() {
        let mut p = phases[k].1;
        while p - phases[k - 1].1 > PI {
            p -= 2.0 * PI;
        }
        while p - phases[k - 1].1 < -PI {
            p += 2.0 * PI;
        }
        phases[k].1 = p;
    }
    let span: Vec<&(f64, f64, f64)> = phases.iter().filter(|p| p.0 >= -0.04 && p.0 <= 0.20).collect();
    let (xs, ps): (Vec<f64>, Vec<f64>) = span.iter().map(|p| (p.0, p.1)).unzip();
    let nx = xs.len() as f64;
    let (mx, mp) = (xs.iter().sum::<f64>() / nx, ps.iter().sum::<f64>() / nx);
    let slope = xs.iter().zip(&ps).map(|(x, p)| (x - mx) * (p - mp)).sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    let wavelength_m = 2.0 * PI / slope.abs();
    eprintln!(
        "lateral wave over x ∈ [−0.04, 0.20] m: length {wavelength_m:.4} m, speed {:.4} m/s at 0.7 Hz \
         (phase falls toward the tail: {}); amplitude nose {:.2e} m, tail tip {:.2e} m",
        wavelength_m * 0.7,
        slope > 0.0,
        phases[0].2,
        phases.last().unwrap().2
    );
    // The phase grows toward the nose: the wave travels head → tail.
    assert!(slope > 0.0 && wavelength_m.is_finite());
}

/// Derivatives of a scalar of the panel nodes at a few instants, a scalar of their velocities
/// and the energy cost with respect to p, f, H*, δ₁..δ₄ and U, through the geometry's nested
/// solve and the structure's solve on the level-0 mesh (forward and reverse against central
/// differences, rtol 1e-5).
#[test]
fn swim_chain_derivatives_pass_the_derivative_check() {
    let point = SwimPoint {
        design: Design { height_m: 0.07, width_deltas_m: [1e-3, -2e-3, -3e-3, 0.5e-3] },
        ..level0_point(5e3)
    };
    let mut sg = SwimGraph::new(&level0_setup(), &point).unwrap();
    let k = sg.panels;
    let g = &mut sg.design.structure.graph;
    let n_nodes = sg.panel_mesh.params().len();
    let n = sg.dynamic.options.steps_per_cycle;
    // Weights on the lateral and streamwise components of a few nodes at instants 3, 11, 24.
    let mut wp = vec![0.0; (n + 1) * n_nodes * 3];
    let mut wv = vec![0.0; n * n_nodes * 3];
    for (j, &inst) in [3usize, 11, 24].iter().enumerate() {
        for (r, &node) in [0usize, 40, 200, 250, 480].iter().enumerate() {
            wp[(inst * n_nodes + node) * 3 + 2] = 1.0 + 0.3 * (j + r) as f64;
            wp[(inst * n_nodes + node) * 3] = 0.5 - 0.1 * r as f64;
            wv[(inst * n_nodes + node) * 3 + 2] = 1.0 - 0.2 * r as f64;
        }
    }
    let wp = g.constant(Array::new([n + 1, n_nodes, 3], wp));
    let wv = g.constant(Array::new([n, n_nodes, 3], wv));
    let sp = mul(g, k.positions, wp).unwrap();
    let sp = sum_all(g, sp).unwrap();
    let sv = mul(g, k.velocities_m_s, wv).unwrap();
    let sv = sum_all(g, sv).unwrap();
    let wrt = [sg.design.structure.pressure, sg.frequency, sg.design.height, sg.design.width_deltas, sg.speed];
    let options = CheckOptions { typical: Some(1e-3), ..CheckOptions::rtol(1e-5) };
    let started = std::time::Instant::now();
    let report = check_derivatives(g, &[sp, sv, sg.cost_of_transport], &wrt, &[], &options).unwrap();
    eprintln!("{report}\n({:.1} s)", started.elapsed().as_secs_f64());
    assert!(report.passed, "{report}");
}

#[test]
fn the_fully_integrated_element_builds_the_same_chain() {
    let setup = SwimSetup { element: ElementKind::Hex8Full, ..level0_setup() };
    let sg = SwimGraph::new(&setup, &level0_point(5e3)).unwrap();
    let mut prog = Program::compile(&sg.design.structure.graph, &[sg.cost_of_transport]).unwrap();
    prog.run().unwrap();
    let cot = prog.get(sg.cost_of_transport).unwrap()[0];
    let locking_free = SwimGraph::new(&level0_setup(), &level0_point(5e3)).unwrap();
    let mut p2 = Program::compile(&locking_free.design.structure.graph, &[locking_free.cost_of_transport]).unwrap();
    p2.run().unwrap();
    let cot2 = p2.get(locking_free.cost_of_transport).unwrap()[0];
    eprintln!("5 kPa, level 0: CoT {cot:.4e} J/m (hex8 full), {cot2:.4e} J/m (mean dilatation)");
    // Full integration locks: the module is stiffer, sweeps less volume and does less work.
    assert!(cot > 0.0 && cot < cot2);
}
