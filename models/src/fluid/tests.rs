//! Tests of the panel method: influence coefficients, their derivatives, surfaces, bodies
//! and the steady closed-body solve.

use super::*;
use anguilla_graph::testing::{Tol, check_op, random_values};
use anguilla_graph::{Array, CheckOptions, Graph, Program, check_derivatives};
use std::sync::Arc;

/// Two non-planar quads sharing an edge, over 6 nodes.
fn two_panels() -> (Arc<PanelTopology>, Vec<f64>) {
    let base = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.1], [2.0, 0.0, 0.0], [0.0, 1.0, -0.1], [1.0, 1.1, 0.0], [2.1, 1.0, 0.2]];
    let jitter = random_values(18, 3);
    let x: Vec<f64> = base.iter().flatten().zip(&jitter).map(|(b, j)| b + 0.05 * j).collect();
    (Arc::new(PanelTopology::new(6, vec![[0, 1, 4, 3], [1, 2, 5, 4]]).unwrap()), x)
}

#[test]
fn influence_passes_check_op_near_and_far() {
    let (topo, x) = two_panels();
    // Near field (0.2–0.5 panel sizes off the planes, above and below, over edges) and far.
    let points = vec![0.5, 0.5, 0.3, 1.4, 0.6, -0.25, 1.0, 0.2, 0.4, 2.4, 1.3, 0.5, 5.0, -3.0, 2.0];
    let inputs = [Array::new([6, 3], x), Array::new([5, 3], points)];
    check_op(Influence::new(topo), &inputs, Tol { rtol: 1e-6, second_order: false, seed: 11 }).unwrap();
}

#[test]
fn doublet_potential_passes_check_op_and_is_the_truncated_doublet_matrix_times_the_strengths() {
    let (topo, x) = two_panels();
    let points = vec![0.5, 0.5, 0.3, 1.4, 0.6, -0.25, 1.0, 0.2, 0.4, 2.4, 1.3, 0.5, 5.0, -3.0, 2.0];
    let mu = vec![0.7, -1.3];
    let (d, _) = influence_values(&topo, &x, &points);
    for live in [0usize, 1, 2] {
        let inputs = [
            Array::new([6, 3], x.clone()),
            Array::new([5, 3], points.clone()),
            Array::vector(mu.clone()),
            Array::scalar(live as f64),
        ];
        check_op(DoubletPotential::new(topo.clone()), &inputs, Tol { rtol: 1e-6, second_order: false, seed: 5 })
            .unwrap();
        let mut g = Graph::new();
        let v: Vec<_> = inputs.iter().enumerate().map(|(k, a)| g.input_with(&format!("x{k}"), a.clone())).collect();
        let phi = doublet_potential(&mut g, &topo, v[0], v[1], v[2], v[3]).unwrap();
        let mut p = Program::compile(&g, &[phi]).unwrap();
        p.run().unwrap();
        for (i, &got) in p.get(phi).unwrap().iter().enumerate() {
            let expected: f64 = (0..live).map(|j| d[i * 2 + j] * mu[j]).sum();
            assert!(
                (got - expected).abs() <= 1e-15 * (1.0 + expected.abs()),
                "live {live}, point {i}: {got} vs {expected}"
            );
        }
    }
    let mut g = Graph::new();
    let nodes = g.input_with("nodes", Array::new([6, 3], x));
    let pts = g.input_with("points", Array::new([1, 3], vec![0.5, 0.5, 0.3]));
    let mu = g.input_with("mu", Array::vector(vec![1.0, 1.0]));
    let live = g.constant(Array::scalar(3.0));
    let phi = doublet_potential(&mut g, &topo, nodes, pts, mu, live).unwrap();
    let err = Program::compile(&g, &[phi]).unwrap().run().unwrap_err();
    assert!(err.to_string().contains("live panel count 3"), "{err}");
}

#[test]
fn influence_second_derivatives_are_declined_with_a_named_error() {
    let (topo, x) = two_panels();
    let mut g = Graph::new();
    let nodes = g.input_with("nodes", Array::new([6, 3], x));
    let pts = g.input_with("points", Array::new([1, 3], vec![0.5, 0.5, 0.3]));
    let (d, _) = influence(&mut g, &topo, nodes, pts).unwrap();
    let total = anguilla_ops::sum_all(&mut g, d).unwrap();
    let first = anguilla_graph::derivative(&mut g, total, &[nodes]).unwrap();
    let second_total = anguilla_ops::sum_all(&mut g, first[0]).unwrap();
    let err = anguilla_graph::derivative(&mut g, second_total, &[nodes]).unwrap_err();
    assert!(err.to_string().contains("influence_vjp"), "{err}");
}

#[test]
fn closed_body_doublet_sums_to_one_inside_zero_outside_and_self_is_half() {
    let sphere_probes = vec![0.0, 0.0, 0.0, 0.2, 0.1, -0.05, -0.3, 0.0, 0.1, 3.0, 0.0, 0.0, 0.0, 2.0, 1.0];
    let spheroid_probes = vec![0.0, 0.0, 0.0, 2.0, 0.1, -0.05, -2.5, 0.0, 0.1, 3.5, 0.0, 0.0, 0.0, 0.6, 0.2];
    for ((surface, x), probes) in
        [(sphere(1.0, 200).unwrap(), sphere_probes), (prolate_spheroid(6.0, 1.0, 300).unwrap(), spheroid_probes)]
    {
        let topo = surface.topology();
        let n = topo.n_panels();
        let mut g = Graph::new();
        let nodes = node_input(&mut g, "nodes", &x);
        let geo = panel_geometry(&mut g, topo, nodes).unwrap();
        let mut p = Program::compile(&g, &[geo.centres]).unwrap();
        p.run().unwrap();
        let centres = p.get(geo.centres).unwrap().to_vec();
        let (c, _) = influence_values(topo, &x, &centres);
        for i in 0..n {
            assert_eq!(c[i * n + i], 0.5, "{}: self-influence of panel {i}", surface.name());
        }
        let (c, _) = influence_values(topo, &x, &probes);
        for (k, want) in [1.0, 1.0, 1.0, 0.0, 0.0].iter().enumerate() {
            let total: f64 = c[k * n..(k + 1) * n].iter().sum();
            assert!((total - want).abs() < 1e-10, "{}: probe {k} sum {total} (want {want})", surface.name());
        }
        // The collocation points are inside in the Dirichlet sense: each row sums to 1.
        let (c, _) = influence_values(topo, &x, &centres);
        for i in 0..n {
            let total: f64 = c[i * n..(i + 1) * n].iter().sum();
            assert!((total - 1.0).abs() < 1e-10, "row {i}: {total}");
        }
    }
}

#[test]
fn influence_derivatives_match_central_differences_per_pair_on_a_closed_body() {
    // Every (collocation point, panel) pair of a coarse sphere through the graph: forward and
    // reverse against Richardson-extrapolated central differences, w.r.t. all node
    // coordinates except the poles' (a single pole node moved alone opens a collapsed edge).
    let (surface, x) = sphere(1.0, 32).unwrap();
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", &x);
    let pts = g.input_with("points", Array::new([3, 3], vec![0.1, 0.2, -0.1, 0.45, 0.2, 0.1, 0.9, -0.4, 0.3]));
    let (d, s) = influence(&mut g, surface.topology(), nodes, pts).unwrap();
    let report = check_derivatives(&g, &[d, s], &[pts], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(report.passed, "{report}");
}

/// Nodes of a body of revolution as a function of its independent coordinates: one row per
/// distinct node (the seam column and each pole row collapse onto one), so finite differences
/// keep coincident nodes together.
fn independent_nodes(surface: &Surface, x: &[f64]) -> (Vec<f64>, anguilla_ops::Indices) {
    let n = surface.n_nodes();
    let mut rows: Vec<[f64; 3]> = Vec::new();
    let mut map = Vec::with_capacity(n);
    for k in 0..n {
        let p = [x[3 * k], x[3 * k + 1], x[3 * k + 2]];
        match rows.iter().position(|r| r.iter().zip(&p).all(|(a, b)| (a - b).abs() < 1e-12)) {
            Some(r) => map.push(r),
            None => {
                map.push(rows.len());
                rows.push(p);
            }
        }
    }
    (rows.into_iter().flatten().collect(), anguilla_ops::Indices::vector(map))
}

/// Lamb's axial added-mass coefficient of a prolate spheroid of length/diameter `ratio`
/// (fluid-validation.md §2a); 0.5 for the sphere.
fn lamb_k1(ratio: f64) -> f64 {
    if ratio == 1.0 {
        return 0.5;
    }
    let e = (1.0 - 1.0 / (ratio * ratio)).sqrt();
    let alpha0 = 2.0 * (1.0 - e * e) / e.powi(3) * (0.5 * ((1.0 + e) / (1.0 - e)).ln() - e);
    alpha0 / (2.0 - alpha0)
}

/// Panels, RMS error of Cp against Lamb's `1 − (1 + k1)²(1 − n_x²)` (the sphere's
/// `1 − (9/4) sin²θ`), and |drag|/(½ρU²·frontal area) of a body of revolution in axial flow.
fn body_rms_cp(length_m: f64, diameter_m: f64, n_panels: usize) -> (usize, f64, f64) {
    let (surface, x) = if length_m == diameter_m {
        sphere(diameter_m, n_panels).unwrap()
    } else {
        prolate_spheroid(length_m, diameter_m, n_panels).unwrap()
    };
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", &x);
    let v = g.input_with("free_stream_m_s", Array::vector(vec![-1.0, 0.0, 0.0]));
    let flow = steady_flow(&mut g, &surface, nodes, v, 1000.0).unwrap();
    let mut p = Program::compile(&g, &[flow.cp, flow.geometry.centres, flow.force_n]).unwrap();
    p.run().unwrap();
    let cp = p.get(flow.cp).unwrap();
    let c = p.get(flow.geometry.centres).unwrap();
    let f = p.get(flow.force_n).unwrap();
    let (a, b) = (0.5 * length_m, 0.5 * diameter_m);
    let k1 = lamb_k1(length_m / diameter_m);
    let mut sq = 0.0;
    for (k, cpk) in cp.iter().enumerate() {
        let nrm = [c[3 * k] / (a * a), c[3 * k + 1] / (b * b), c[3 * k + 2] / (b * b)];
        let nx2 = nrm[0] * nrm[0] / (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
        sq += (cpk - (1.0 - (1.0 + k1).powi(2) * (1.0 - nx2))).powi(2);
    }
    let q_area = 0.5 * 1000.0 * std::f64::consts::PI * b * b;
    (surface.n_panels(), (sq / cp.len() as f64).sqrt(), f[0].abs() / q_area)
}

#[test]
fn lamb_coefficient_matches_the_table() {
    assert!((lamb_k1(6.0) - 0.04518).abs() < 5e-6);
    assert!((lamb_k1(2.0) - 0.21002).abs() < 5e-6);
}

#[test]
fn sphere_cp_follows_the_exact_solution_and_has_no_drag() {
    let (n, rms, drag) = body_rms_cp(1.0, 1.0, 200);
    eprintln!("sphere {n} panels: Cp RMS error {rms:.4}, |drag|/(q A) {drag:.2e}");
    assert!(rms < 0.04, "{rms}");
    assert!(drag < 1e-3, "{drag}");
}

#[test]
fn spheroid_cp_follows_lambs_solution_and_has_no_drag() {
    let (n, rms, drag) = body_rms_cp(6.0, 1.0, 300);
    eprintln!("6:1 spheroid {n} panels: Cp RMS error {rms:.4}, |drag|/(q A) {drag:.2e}");
    assert!(rms < 0.04, "{rms}");
    assert!(drag < 1e-3, "{drag}");
}

#[test]
#[ignore = "about 2 000 panels: seconds in release, longer in debug; the example prints the convergence"]
fn cp_error_is_below_one_hundredth_at_two_thousand_panels() {
    for (l, d) in [(1.0, 1.0), (6.0, 1.0)] {
        let (n, rms, drag) = body_rms_cp(l, d, 2000);
        eprintln!("L/D = {l}: {n} panels, Cp RMS error {rms:.5}, |drag|/(q A) {drag:.2e}");
        assert!(rms <= 0.01, "L/D = {l}: {rms}");
        assert!(drag <= 1e-3, "L/D = {l}: {drag}");
    }
}

#[test]
fn steady_drag_derivatives_pass_check_derivatives_through_the_solve() {
    let (surface, x) = sphere(1.0, 32).unwrap();
    let (free, map) = independent_nodes(&surface, &x);
    let mut g = Graph::new();
    let free_var = g.input_with("independent_nodes", Array::new([free.len() / 3, 3], free));
    let nodes = anguilla_ops::gather(&mut g, free_var, 0, &map).unwrap();
    let v = g.input_with("free_stream_m_s", Array::vector(vec![-1.2, 0.1, 0.05]));
    let flow = steady_flow(&mut g, &surface, nodes, v, 1000.0).unwrap();
    let cp_sum = anguilla_ops::sum_all(&mut g, flow.cp).unwrap();
    // The force is a sum of terms of ~10² N cancelling to ~1e-12 N (d'Alembert): its rounding
    // noise, ~1e-8 N in a difference quotient, needs an absolute tolerance; the Cp sum is O(1).
    let opts = CheckOptions { atol: 1e-6, ..CheckOptions::rtol(1e-5) };
    let report = check_derivatives(&g, &[flow.force_n, cp_sum], &[v, free_var], &[], &opts).unwrap();
    assert!(report.passed, "{report}");
}

#[test]
fn bad_surfaces_are_one_line_errors_naming_the_panel() {
    let (_, x) = sphere(1.0, 50).unwrap();
    let opts = |closure| SurfaceOptions {
        name: "s".into(),
        n_chord: 11,
        n_span: 6,
        orientation: Orientation::GridOrderInward,
        closure,
        trailing_edge: false,
    };
    assert_eq!(sphere(1.0, 50).unwrap().0.n_chord(), 11, "test grid size");
    let mut bad = x.clone();
    bad[3 * (2 * 6 + 3) + 1] = f64::NAN;
    let e = Surface::new(opts(Closure::Closed), &bad).unwrap_err().to_string();
    assert!(e.contains("node (2, 3)") && !e.contains('\n'), "{e}");
    // Collapse panel (4, 2) onto a line: move node (5, 3) onto the middle of (4, 2)–(5, 2)...
    let mut flat = x.clone();
    let k = |i: usize, j: usize| 3 * (i * 6 + j);
    for d in 0..3 {
        let (a, b, c) = (flat[k(4, 2) + d], flat[k(5, 2) + d], flat[k(4, 3) + d]);
        flat[k(5, 3) + d] = 0.5 * (a + b);
        let _ = c;
        flat[k(4, 3) + d] = 0.25 * a + 0.75 * b;
    }
    let e = Surface::new(opts(Closure::Closed), &flat).unwrap_err().to_string();
    assert!(e.contains("(4, 2)") && !e.contains('\n'), "{e}");
    // Inverted: the declared orientation is wrong.
    let inv = SurfaceOptions { orientation: Orientation::GridOrderOutward, ..opts(Closure::Closed) };
    let e = Surface::new(inv, &x).unwrap_err().to_string();
    assert!(e.contains("inside out") && !e.contains('\n'), "{e}");
    // Open: a closed-body solve on a sheet, and a closed surface with a hole.
    let sheet = Surface::new(opts(Closure::Open), &x).unwrap();
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", &x);
    let v = g.input_with("v", Array::vector(vec![1.0, 0.0, 0.0]));
    let e = steady_flow(&mut g, &sheet, nodes, v, 1.0).unwrap_err().to_string();
    assert!(e.contains("open") && !e.contains('\n'), "{e}");
    let mut hole = x.clone();
    for j in 0..6 {
        hole[k(10, j) + 2] += 0.05;
    }
    let e = Surface::new(opts(Closure::Closed), &hole).unwrap_err().to_string();
    assert!(e.contains("open") && e.contains("panel (") && !e.contains('\n'), "{e}");
}

#[test]
fn wing_surface_is_closed_with_a_sharp_trailing_edge_on_every_strip() {
    let opts = WingOptions { aspect_ratio: 4.0, chord_m: 1.0, thickness_ratio: 0.12, n_chordwise: 24, n_spanwise: 6 };
    let (w, x) = rectangular_wing(&opts).unwrap();
    let te = w.trailing_edge().unwrap();
    assert_eq!(te.strips, (1..=6).collect::<Vec<_>>());
    // The volume is the section's area times the span (midpoint rule on 2·t(x)).
    let v = w.reference_volume_m3().unwrap();
    let k = 200_000;
    let area: f64 = (0..k).map(|i| 2.0 * naca_half_thickness(0.12, (i as f64 + 0.5) / k as f64) / k as f64).sum();
    let want = area * 4.0;
    assert!(v < want && v / want > 0.99, "{v} vs {want}");
    // Upper and lower TE panels are neighbours of nothing across the TE.
    for (&lo, &up) in te.lower.iter().zip(&te.upper) {
        assert_eq!(w.neighbours()[lo][0], None);
        assert_eq!(w.neighbours()[up][1], None);
    }
    assert_eq!(x.len(), 3 * w.n_nodes());
}

#[test]
fn eel_body_has_no_degenerate_or_folded_panels_and_encloses_the_body_volume() {
    let (eel, x, mesh) = eel_body(crate::geometry::PanelMeshOptions::default()).unwrap();
    assert_eq!((eel.n_chord(), eel.n_span(), eel.n_panels()), (39, 13, 456));
    // Every live panel's normal agrees with its neighbours'.
    let topo = eel.topology();
    let normal = |p: usize| {
        let r = topo.corners()[p].map(|k| [x[3 * k], x[3 * k + 1], x[3 * k + 2]]);
        let d1 = [r[2][0] - r[0][0], r[2][1] - r[0][1], r[2][2] - r[0][2]];
        let d2 = [r[3][0] - r[1][0], r[3][1] - r[1][1], r[3][2] - r[1][2]];
        let c = [d1[1] * d2[2] - d1[2] * d2[1], d1[2] * d2[0] - d1[0] * d2[2], d1[0] * d2[1] - d1[1] * d2[0]];
        let l = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        (c.map(|v| v / l), 0.5 * l)
    };
    let mut min_cos = f64::INFINITY;
    let mut min_area = f64::INFINITY;
    for p in 0..eel.n_panels() {
        let (n_p, a) = normal(p);
        min_area = min_area.min(a);
        for q in eel.neighbours()[p].iter().flatten() {
            let (n_q, _) = normal(*q);
            min_cos = min_cos.min(n_p[0] * n_q[0] + n_p[1] * n_q[1] + n_p[2] * n_q[2]);
        }
    }
    eprintln!("eel panels: smallest neighbour-normal cosine {min_cos:.3}, smallest area {min_area:.3e} m²");
    assert!(min_cos > -0.1, "{min_cos}");
    // The smallest are the nose face's triangles at its bottom and top points (~0.4 mm²).
    assert!(min_area > 1e-7, "{min_area}");
    // Sharp trailing edge: every strip sheds, and on the sides (strips 1..=10) its two TE
    // panels close at a small angle; strips 0 and 11 are the bottom and top faces' ends,
    // where the tail's rounded section meets the centre line at a ridge.
    let te = eel.trailing_edge().unwrap();
    assert_eq!(te.strips, (0..12).collect::<Vec<_>>());
    for (s, (&lo, &up)) in te.lower.iter().zip(&te.upper).enumerate() {
        let (a, b) = (normal(lo).0, normal(up).0);
        let cos = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        eprintln!("TE strip {s}: cosine between the TE panels' normals {cos:.3}");
        if (3..=8).contains(&s) {
            assert!(cos < -0.75, "TE strip {s}: the edge is not sharp (cosine {cos})");
        }
    }
    // Volume: the surface's and the geometry's panel volume agree, and are the body's within 2 %.
    let xs: Vec<[f64; 3]> = x.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let v = eel.reference_volume_m3().unwrap();
    assert!((mesh.enclosed_volume_m3(&xs) - v).abs() < 1e-12 * v);
    let body = crate::geometry::EelGeometry::baseline().unwrap().body.volume.volume_m3();
    eprintln!("eel panel volume {v:.6e} m³ vs body {body:.6e} m³ ({:.2} % less)", 100.0 * (1.0 - v / body));
    assert!(v < body && v > 0.98 * body, "{v} vs {body}");
    // Dirichlet self-influence and row sums at the collocation points.
    let n = eel.n_panels();
    let centres: Vec<f64> = topo
        .corners()
        .iter()
        .flat_map(|c| {
            let r = c.map(|k| [x[3 * k], x[3 * k + 1], x[3 * k + 2]]);
            (0..3).map(move |d| ((r[0][d] + r[1][d]) + (r[2][d] + r[3][d])) * 0.25).collect::<Vec<_>>()
        })
        .collect();
    // The eel's quads are not planar (the wedge's most), and the planar approximation of each
    // leaves small gaps between neighbours: the row sums deviate from 1 by that leakage
    // (worst, 1.8 %, on the nose face next to the head taper's twisted side panels).
    let (c, _) = influence_values(topo, &x, &centres);
    let mut worst = (0.0f64, 0);
    for i in 0..n {
        assert_eq!(c[i * n + i], 0.5, "self-influence of panel {:?}", eel.grid_index(i));
        let total: f64 = c[i * n..(i + 1) * n].iter().sum();
        if (total - 1.0).abs() > worst.0.abs() {
            worst = (total - 1.0, i);
        }
    }
    eprintln!("eel: largest |Σ_j C_ij − 1| = {:.2e} at panel {:?}", worst.0, eel.grid_index(worst.1));
    assert!(worst.0.abs() < 0.025, "{worst:?}");
}

#[test]
fn an_open_wake_sheet_acts_as_its_outline() {
    // A flat sheet of 4 × 3 panels (an open surface, as a wake): constant doublets on it are
    // the doublet of the one panel with its outline, at any point off the sheet.
    let (nc, ns) = (5, 4);
    let mut x = Vec::new();
    for i in 0..nc {
        for j in 0..ns {
            x.extend([1.0 + 0.5 * i as f64, -0.6 + 0.4 * j as f64, 0.0]);
        }
    }
    let sheet = Surface::new(
        SurfaceOptions {
            name: "wake".into(),
            n_chord: nc,
            n_span: ns,
            orientation: Orientation::GridOrderOutward,
            closure: Closure::Open,
            trailing_edge: false,
        },
        &x,
    )
    .unwrap();
    assert_eq!(sheet.n_panels(), 12);
    assert_eq!(sheet.neighbours()[0], [None, Some(3), None, Some(1)]);
    let k = |i: usize, j: usize| i * ns + j;
    let outline =
        PanelTopology::new(x.len() / 3, vec![[k(0, 0), k(nc - 1, 0), k(nc - 1, ns - 1), k(0, ns - 1)]]).unwrap();
    let points = [0.3, 0.1, 0.5, 2.0, 0.0, -0.7, 5.0, 1.0, 1.0, 1.7, 0.2, 0.2];
    let (c_sheet, _) = influence_values(sheet.topology(), &x, &points);
    let (c_one, _) = influence_values(&outline, &x, &points);
    for p in 0..4 {
        let total: f64 = c_sheet[p * 12..(p + 1) * 12].iter().sum();
        assert!((total - c_one[p]).abs() < 1e-12, "point {p}: {total} vs {}", c_one[p]);
    }
}

#[test]
#[ignore = "prints the influence kernel's primal and reverse times (measured, not asserted)"]
fn influence_kernel_times_are_printed() {
    let cases = [
        eel_body(crate::geometry::PanelMeshOptions::default()).map(|(s, x, _)| (s, x)).unwrap(),
        sphere(1.0, 2000).unwrap(),
    ];
    for (surface, x) in cases {
        let topo = surface.topology();
        let n = topo.n_panels();
        let x = &x[..];
        let centres: Vec<f64> = topo
            .corners()
            .iter()
            .flat_map(|c| (0..3).map(move |d| 0.25 * c.iter().map(|&k| x[3 * k + d]).sum::<f64>()).collect::<Vec<_>>())
            .collect();
        let reps = if n < 1000 { 5 } else { 1 };
        let t = std::time::Instant::now();
        for _ in 0..reps {
            std::hint::black_box(influence_values(topo, x, &centres));
        }
        let t_primal = t.elapsed().as_secs_f64() / reps as f64;
        let bars: Vec<f64> = (0..n * n).map(|k| ((k * 7919) % 1000) as f64 / 1000.0 - 0.5).collect();
        let t = std::time::Instant::now();
        for _ in 0..reps {
            std::hint::black_box(influence_vjp_values(topo, x, &centres, &bars, &bars));
        }
        let t_vjp = t.elapsed().as_secs_f64() / reps as f64;
        eprintln!(
            "{}: {n} panels: primal {:.1} ms, reverse {:.1} ms, ratio {:.2}",
            surface.name(),
            1e3 * t_primal,
            1e3 * t_vjp,
            t_vjp / t_primal
        );
    }
}

/// One row per distinct node of `x` and the gather map back to all nodes.
fn tied_nodes(x: &[f64]) -> (Vec<f64>, anguilla_ops::Indices) {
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

#[test]
fn eel_influence_at_its_own_collocation_points_passes_check_derivatives() {
    let (eel, x, _) = eel_body(crate::geometry::PanelMeshOptions { n_side_chordwise: 3, n_side_spanwise: 3 }).unwrap();
    let (free, map) = tied_nodes(&x);
    let mut g = Graph::new();
    let free_var = g.input_with("independent_nodes", Array::new([free.len() / 3, 3], free));
    let nodes = anguilla_ops::gather(&mut g, free_var, 0, &map).unwrap();
    let geo = panel_geometry(&mut g, eel.topology(), nodes).unwrap();
    let (d, s) = influence(&mut g, eel.topology(), nodes, geo.centres).unwrap();
    let n = eel.n_panels();
    let r = g.constant(Array::vector(random_values(n, 17)));
    let dr = anguilla_ops::mat_vec(&mut g, d, r).unwrap();
    let sr = anguilla_ops::mat_vec(&mut g, s, r).unwrap();
    let report = check_derivatives(&g, &[dr, sr], &[free_var], &[], &CheckOptions::rtol(1e-6)).unwrap();
    eprintln!("{n} panels: {report}");
    assert!(report.passed, "{report}");
}

/// The eel's nose-face corner triangles (1 mm, next to 9 cm side panels across a right angle):
/// the chord to the side panel's centre projected on a triangle's plane moves by the chord
/// times the triangle's tilt, so the projected-chord gradient changes by percents over
/// micrometres of node motion and central differences at the usual step miss it; offsets
/// measured along the surface keep the gradient smooth.
#[test]
fn surface_gradient_across_the_eel_nose_corner_is_smooth_in_the_nodes() {
    let (eel, x, _) = eel_body(crate::geometry::PanelMeshOptions { n_side_chordwise: 3, n_side_spanwise: 3 }).unwrap();
    let (free, map) = tied_nodes(&x);
    let n = eel.n_panels();
    let check = |unfolded: bool| {
        let mut g = Graph::new();
        let free_var = g.input_with("independent_nodes", Array::new([free.len() / 3, 3], free.clone()));
        let nodes = anguilla_ops::gather(&mut g, free_var, 0, &map).unwrap();
        let geo = panel_geometry(&mut g, eel.topology(), nodes).unwrap();
        // A smooth field over the body: a linear function of the centres.
        let w = g.constant(Array::vector(vec![0.3, 1.0, 3.0]));
        let f = anguilla_ops::einsum(&mut g, "jd,d->j", &[geo.centres, w]).unwrap();
        let (gl, gm) = if unfolded {
            surface_gradient_unfolded(&mut g, &eel, nodes, &geo, f).unwrap()
        } else {
            surface_gradient(&mut g, &eel, &geo, f).unwrap()
        };
        let r = g.constant(Array::vector(random_values(n, 23)));
        let (gl, gm) = (anguilla_ops::mul(&mut g, gl, r).unwrap(), anguilla_ops::mul(&mut g, gm, r).unwrap());
        let total_l = anguilla_ops::sum_all(&mut g, gl).unwrap();
        let total_m = anguilla_ops::sum_all(&mut g, gm).unwrap();
        check_derivatives(&g, &[total_l, total_m], &[free_var], &[], &CheckOptions::rtol(1e-5)).unwrap()
    };
    let chord = check(false);
    eprintln!("projected chords: {chord}");
    assert!(!chord.passed, "the projected-chord gradient is expected to be too steep for central differences");
    let surface = check(true);
    eprintln!("offsets along the surface: {surface}");
    assert!(surface.passed, "{surface}");
}

/// On a flat patch the offsets along the surface are the chords between the centres.
#[test]
fn unfolded_and_chord_gradients_agree_on_a_flat_sheet() {
    let (n_chord, n_span) = (5, 4);
    let mut x = Vec::new();
    for i in 0..n_chord {
        for j in 0..n_span {
            let (u, v) = (i as f64 + 0.1 * (j as f64).powi(2), j as f64 * (1.0 + 0.05 * i as f64));
            x.extend([u, v, 0.0]);
        }
    }
    let sheet = Surface::new(
        SurfaceOptions {
            name: "flat sheet".into(),
            n_chord,
            n_span,
            orientation: Orientation::GridOrderOutward,
            closure: Closure::Open,
            trailing_edge: false,
        },
        &x,
    )
    .unwrap();
    let mut g = Graph::new();
    let nodes = node_input(&mut g, "nodes", &x);
    let geo = panel_geometry(&mut g, sheet.topology(), nodes).unwrap();
    let w = g.constant(Array::vector(vec![0.7, -1.3, 0.0]));
    let f = anguilla_ops::einsum(&mut g, "jd,d->j", &[geo.centres, w]).unwrap();
    let f2 = anguilla_ops::square(&mut g, f).unwrap();
    let (a_l, a_m) = surface_gradient(&mut g, &sheet, &geo, f2).unwrap();
    let (b_l, b_m) = surface_gradient_unfolded(&mut g, &sheet, nodes, &geo, f2).unwrap();
    let mut p = Program::compile(&g, &[a_l, a_m, b_l, b_m]).unwrap();
    p.run().unwrap();
    for (a, b) in [(a_l, b_l), (a_m, b_m)] {
        for (u, v) in p.get(a).unwrap().iter().zip(p.get(b).unwrap()) {
            assert!((u - v).abs() < 1e-12 * (1.0 + u.abs()), "{u} vs {v}");
        }
    }
}
