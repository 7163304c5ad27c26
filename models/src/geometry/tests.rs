//! Tests of the assembled eel geometry: baseline facts, the nested solve and its derivatives
//! (first and second order), symmetry and the septum, mesh volumes, bounds.

use super::*;
use anguilla_graph::{CheckOptions, Graph, Program, Shape, VarId, check_derivatives, jvp};
use anguilla_ops::SparseMatrix;
use std::sync::OnceLock;

fn geo() -> &'static EelGeometry {
    static GEO: OnceLock<EelGeometry> = OnceLock::new();
    GEO.get_or_init(|| EelGeometry::baseline().expect("the baseline geometry builds"))
}

struct Built {
    g: Graph,
    h: VarId,
    d: VarId,
    vars: GeometryVars,
}

fn build() -> Built {
    let mut g = Graph::new();
    let h = g.input("height_m", Shape::scalar());
    let d = g.input("width_deltas_m", [4]);
    let vars = geometry_model(&mut g, geo(), h, d, &NestedOptions::default()).unwrap();
    Built { g, h, d, vars }
}

/// A seeded generator of values in [lo, hi].
struct Lcg(u64);
impl Lcg {
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn random_design(rng: &mut Lcg) -> Design {
    let b = geo().bounds();
    Design {
        height_m: rng.next(b.height_m.0, b.height_m.1),
        width_deltas_m: std::array::from_fn(|_| rng.next(b.width_delta_m.0, b.width_delta_m.1)),
    }
}

#[test]
fn baseline_geometry_facts() {
    let geo = geo();
    let m = geo.baseline;
    assert!((m.length_m - 0.4506).abs() <= 0.5e-3, "length {}", m.length_m);
    assert!((m.height_m - 0.0667).abs() <= 0.1e-3, "height {}", m.height_m);
    assert!((m.width_m - 0.0402).abs() <= 0.1e-3, "width {}", m.width_m);
    // The B-spline volume against the volume of the elliptical body it was built from,
    // ∫ π a(x) b(x) dx of the interpolated profiles (the fits agree to ~1e-5 of the section).
    let st = &BASELINE_STATIONS;
    let xs: Vec<f64> = st.iter().map(|s| s.x_m).collect();
    let a = Pchip::new(&xs, &st.iter().map(|s| 0.5 * s.height_m).collect::<Vec<_>>()).unwrap();
    let b = Pchip::new(&xs, &st.iter().map(|s| 0.5 * s.width_m).collect::<Vec<_>>()).unwrap();
    let n = 20000;
    let (x0, x1) = (xs[0], xs[xs.len() - 1]);
    let exact: f64 = (0..n)
        .map(|i| {
            let x = x0 + (x1 - x0) * (i as f64 + 0.5) / n as f64;
            std::f64::consts::PI * a.value(x) * b.value(x) * (x1 - x0) / n as f64
        })
        .sum();
    let vol = geo.body.volume.volume_m3();
    assert!((vol - exact).abs() < 1e-3 * exact, "volume {vol} vs {exact}");
    eprintln!("baseline {m:?}; body volume {vol:.6e} m3 (profiles: {exact:.6e})");
}

#[test]
fn nested_solve_meets_its_targets_across_the_height_bounds() {
    let b = build();
    let geo = geo();
    let mut prog = Program::compile(&b.g, &[b.vars.stretches, b.vars.measures]).unwrap();
    let (lo, hi) = geo.bounds().height_m;
    let mut rng = Lcg(3);
    for k in 0..=7 {
        let h = lo + (hi - lo) * k as f64 / 7.0;
        let design = Design { height_m: h, ..random_design(&mut rng) };
        prog.set(b.h, &[h]).unwrap();
        prog.set(b.d, &design.width_deltas_m).unwrap();
        prog.run().unwrap();
        let m = prog.get(b.vars.measures).unwrap();
        assert!((m[0] - geo.baseline.length_m).abs() <= 1e-10, "length {}", m[0]);
        assert!((m[1] - h).abs() <= 1e-10, "height {} vs {h}", m[1]);
    }
    // The measured height of the body built from the graph's control points agrees.
    let mut prog = Program::compile(&b.g, &[b.vars.body_points]).unwrap();
    prog.set(b.h, &[0.08]).unwrap();
    prog.set(b.d, &[0.0; 4]).unwrap();
    prog.run().unwrap();
    let ctrl: Vec<[f64; 3]> = prog.get(b.vars.body_points).unwrap().chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert!((geo.measure(&ctrl).height_m - 0.08).abs() < 1e-10);
    b.g.verify().unwrap();
}

#[test]
fn stretches_derivatives_pass_check_derivatives() {
    let b = build();
    let h = 1.17 * geo().baseline.height_m;
    let d = [0.002, -0.003, 0.004, -0.001];
    let report =
        check_derivatives(&b.g, &[b.vars.stretches], &[b.h, b.d], &[(b.h, &[h]), (b.d, &d)], &CheckOptions::rtol(1e-6))
            .unwrap();
    assert!(report.passed, "{report}");
    // dp_H/dH* is the ratio of the FFD section's height to the body's (a uniform scaling).
    assert!(report.forward.get(1, 0) > 1.0);
}

#[test]
fn every_fem_and_panel_node_derivative_passes_check_derivatives() {
    let geo = geo();
    let mut b = build();
    let module = geo.module_mesh(&ModuleDimensions::default(), 0, DEFAULT_MESH_BUDGET_BYTES).unwrap();
    let fem_basis = basis_matrix(&geo.body.volume, &module.params).unwrap();
    let panels = geo.panel_mesh(PanelMeshOptions::default()).unwrap();
    let panel_basis = basis_matrix(&geo.body.volume, panels.params()).unwrap();
    let fem = mesh_nodes(&mut b.g, &fem_basis, b.vars.body_points).unwrap();
    let pan = mesh_nodes(&mut b.g, &panel_basis, b.vars.body_points).unwrap();
    let h = 0.93 * geo.baseline.height_m;
    let d = [0.004, -0.005, 0.001, 0.006];
    let t = std::time::Instant::now();
    // Entries that are exactly zero (x of every node w.r.t. the height, y at mid-height) have
    // differences of coordinates up to 0.28 m: a rounding floor of ~ε·0.28 m/(2h) ≈ 1e-10 that
    // the relative test cannot see. Every nonzero entry is O(0.1–1).
    let opts = CheckOptions { atol: 1e-9, ..CheckOptions::rtol(1e-6) };
    let report = check_derivatives(&b.g, &[fem, pan], &[b.h, b.d], &[(b.h, &[h]), (b.d, &d)], &opts).unwrap();
    eprintln!("{} entries checked in {:?}", report.n_entries, t.elapsed());
    assert_eq!(report.n_entries, 5 * 3 * (module.mesh.n_nodes() + panels.params().len()));
    assert!(report.passed, "{report}");
}

#[test]
fn second_derivatives_through_the_nested_solve_match_differences_of_first_derivatives() {
    // A nested solve with genuinely nonlinear constraints: g₁ = |right − nose| (moves with the
    // length stretch and the width variables), g₂ = |top − tail| (length and height).
    let geo = geo();
    let probes = geo.probe_basis().compose(geo.ffd.embedding()).unwrap();
    let mut t = Vec::new();
    for (row, (a, c)) in [(5usize, 0usize), (2, 1)].into_iter().enumerate() {
        for (probe, sign) in [(a, 1.0), (c, -1.0)] {
            let (cols, vals) = probes.row(probe);
            for (&col, &v) in cols.iter().zip(vals) {
                for k in 0..3 {
                    t.push((3 * row + k, 3 * col + k, sign * v));
                }
            }
        }
    }
    let constraints = SparseMatrix::from_triplets(6, 3 * probes.n_cols(), &t).unwrap();
    let mut g = Graph::new();
    let targets = g.input("targets_m", [2]);
    let d = g.input("width_deltas_m", [4]);
    let q0: Vec<f64> = geo.ffd.volume().control_points().iter().flatten().copied().collect();
    let q0 = g.constant(anguilla_graph::Array::vector(q0));
    let a = SparseMatrix::from_triplets(geo.width_map.n_rows, 4, &geo.width_map.triplets).unwrap();
    let dq = anguilla_ops::sparse_mat_vec(&mut g, &a, d).unwrap();
    let q_base = anguilla_ops::add(&mut g, q0, dq).unwrap();
    let nopts = NestedOptions { log: std::env::var("NESTED_LOG").is_ok(), ..NestedOptions::default() };
    let (p, _) = nested_solve(&mut g, &geo.stretch_map, &constraints, q_base, targets, &nopts).unwrap();
    // First derivatives as graph variables: dp/dg*₂ and dp/dδ·v.
    let one = g.constant(anguilla_graph::Array::vector(vec![0.0, 1.0]));
    let v = g.constant(anguilla_graph::Array::vector(vec![0.3, -0.2, 0.5, 1.0]));
    let dp_dt = jvp(&mut g, &[p], &[targets], &[one]).unwrap()[0].unwrap();
    let dp_dd = jvp(&mut g, &[p], &[d], &[v]).unwrap()[0].unwrap();
    // Baseline values of the two distances, then targets moved away from them.
    let x = probes.apply(geo.ffd.volume().control_points());
    let dist = |i: usize, j: usize| ((0..3).map(|k| (x[i][k] - x[j][k]).powi(2)).sum::<f64>()).sqrt();
    let tg = [dist(5, 0) * 1.01, dist(2, 1) * 1.02];
    let dv = [0.003, -0.004, 0.002, 0.005];
    // dp_L/dg₂* is identically zero (g₁ alone fixes p_L); its differences are the solves' noise
    // (~1e-13 relative of first derivatives ~10, over 2h ~ 4e-8), hence the absolute floor.
    let opts = CheckOptions { atol: 1e-6, ..CheckOptions::rtol(1e-6) };
    let report = check_derivatives(&g, &[dp_dt, dp_dd], &[targets, d], &[(targets, &tg), (d, &dv)], &opts).unwrap();
    assert!(report.passed, "{report}");
    // The second derivatives are not trivially zero.
    let max = report.forward.data.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max > 1e-3, "largest second derivative {max}");
}

#[test]
fn double_symmetry_holds_and_the_septum_never_moves() {
    let geo = geo();
    let mut rng = Lcg(11);
    let [_, nv, nw] = geo.body.volume.counts();
    // The undeformed chain B_ffd·Q₀ (the embedding reproduces the fitted points to rounding).
    let q0 = geo.ffd.volume().control_points();
    let base = geo.body_points(q0);
    let module = geo.module_mesh(&ModuleDimensions::default(), 0, DEFAULT_MESH_BUDGET_BYTES).unwrap();
    let fem_basis = basis_matrix(&geo.body.volume, &module.params).unwrap();
    let x0 = fem_basis.apply(&base);
    for _ in 0..5 {
        let design = random_design(&mut rng);
        let p = [0.0, rng.next(-0.02, 0.05)];
        let q = geo.ffd_points(p, &design.width_deltas_m);
        let ctrl = geo.body_points(&q);
        // The deformed body is mirror-symmetric to rounding of its coordinates (≤ 0.28 m).
        let scale = ctrl.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let tol = 4.0 * f64::EPSILON * scale;
        let mut moved = 0.0f64;
        for i in 0..ctrl.len() {
            let (j, k) = ((i / nw) % nv, i % nw);
            let side = i - k + (nw - 1 - k);
            let top = i - j * nw + (nv - 1 - j) * nw;
            let (a, s, t) = (ctrl[i], ctrl[side], ctrl[top]);
            assert!(
                (a[0] - s[0]).abs() <= tol && (a[1] - s[1]).abs() <= tol && (a[2] + s[2]).abs() <= tol,
                "left/right {a:?} {s:?}"
            );
            assert!(
                (a[0] - t[0]).abs() <= tol && (a[1] + t[1]).abs() <= tol && (a[2] - t[2]).abs() <= tol,
                "top/bottom {a:?} {t:?}"
            );
            moved = moved.max((0..3).map(|d| (a[d] - base[i][d]).abs()).fold(0.0, f64::max));
        }
        assert!(moved > 1e-3, "the design moved the body by {moved} m");
        // The inner FFD sections (width layers 1 and 2) move only with the height stretch.
        let dq_zero = geo.ffd_points(p, &[0.0; 4]);
        for n in 0..q.len() {
            if n % 4 == 1 || n % 4 == 2 {
                assert_eq!(q[n], dq_zero[n]);
                assert_eq!(q[n][2], q0[n][2]);
            }
        }
        // Septum nodes (|z| ≤ 1.5 mm) keep their width coordinate exactly: its thickness is fixed.
        let x = fem_basis.apply(&ctrl);
        let mut n_septum = 0;
        for (a, b) in x.iter().zip(&x0) {
            if b[2].abs() <= 1.5e-3 + 1e-12 {
                n_septum += 1;
                assert_eq!(a[2], b[2], "septum node moved in width: {b:?} -> {a:?}");
            }
        }
        assert!(n_septum > 100);
    }
}

#[test]
fn panel_surface_is_closed_and_encloses_the_body_volume() {
    let geo = geo();
    let vol = geo.body.volume.volume_m3();
    let ctrl = geo.body.volume.control_points();
    for (opts, tol) in [
        (PanelMeshOptions::default(), None),
        (PanelMeshOptions { n_side_chordwise: 45, n_side_spanwise: 23 }, Some(0.01)),
    ] {
        let mesh = geo.panel_mesh(opts).unwrap();
        let x = basis_matrix(&geo.body.volume, mesh.params()).unwrap().apply(ctrl);
        let v = mesh.enclosed_volume_m3(&x);
        // Closed: the divergence-theorem volume does not depend on the origin.
        let shifted: Vec<[f64; 3]> = x.iter().map(|p| [p[0] + 0.3, p[1] - 0.2, p[2] + 0.1]).collect();
        assert!((mesh.enclosed_volume_m3(&shifted) - v).abs() < 1e-12 * v);
        let deficit = 1.0 - v / vol;
        eprintln!(
            "panels {opts:?}: {} panels, volume {v:.6e} vs {vol:.6e} (deficit {:.3} %)",
            mesh.n_panels(),
            100.0 * deficit
        );
        assert!(deficit > 0.0, "an inscribed surface encloses less than the body");
        match tol {
            Some(t) => assert!(deficit < t, "deficit {deficit}"),
            // An equal-angle 24-gon inscribed in an ellipse loses 1 − 12 sin(15°)/π = 1.14 % of
            // its area: the default mesh cannot be within 1 %, and is within 2 %.
            None => assert!(deficit < 0.02 && deficit > 0.0114, "deficit {deficit}"),
        }
    }
}

#[test]
fn chambers_have_their_analytic_volume_through_the_body() {
    let geo = geo();
    let dims = ModuleDimensions::default();
    let module = geo.module_mesh(&dims, 1, DEFAULT_MESH_BUDGET_BYTES).unwrap();
    assert!(module.max_projection_distance_m < 1e-5, "{}", module.max_projection_distance_m);
    let x = basis_matrix(&geo.body.volume, &module.params).unwrap().apply(geo.body.volume.control_points());
    let analytic = dims.chamber_volume_m3();
    for tag in [FacetTag::LeftChamber, FacetTag::RightChamber] {
        let v = module.mesh.enclosed_volume_m3_at(&x, tag);
        assert!((v - analytic).abs() < 0.01 * analytic, "{tag:?}: {v} vs {analytic}");
        assert!((v - MEASURED_CHAMBER_VOLUME_M3).abs() < 0.15 * MEASURED_CHAMBER_VOLUME_M3);
    }
    let solid = module.mesh.volume_m3_at(&x);
    assert!((solid - dims.solid_volume_m3()).abs() < 0.01 * dims.solid_volume_m3(), "{solid}");
    assert!(module.mesh.min_corner_jacobian_at(&x).0 > 0.3);
}

#[test]
fn out_of_bounds_designs_and_huge_meshes_are_errors() {
    let geo = geo();
    let e = geo.check_design(&Design { height_m: 5.0, width_deltas_m: [0.0; 4] }).unwrap_err();
    assert!(e.to_string().starts_with("--height-m = 5 is outside its bounds"), "{e}");
    let e = geo.check_design(&Design { height_m: 0.0667, width_deltas_m: [0.0, -0.01, 0.0, 0.0] }).unwrap_err();
    assert!(e.to_string().contains("--width-deltas-m[2]"), "{e}");
    let e = geo.check_design(&Design { height_m: f64::NAN, width_deltas_m: [0.0; 4] }).unwrap_err();
    assert!(matches!(e, GeometryError::OutOfBounds { .. }));
    assert!(
        geo.check_design(&Design { height_m: 0.0793, width_deltas_m: [5.731e-3, -6.657e-3, -7.965e-3, -8.003e-3] })
            .is_ok()
    );
    let e = module_mesh(&ModuleDimensions::default(), 12, DEFAULT_MESH_BUDGET_BYTES).unwrap_err();
    assert!(matches!(e, GeometryError::MeshTooLarge { level: 12, .. }), "{e}");
    assert!(e.to_string().contains("use a lower --refine"));
    let e = module_mesh(&ModuleDimensions::default(), 400, DEFAULT_MESH_BUDGET_BYTES).unwrap_err();
    assert!(matches!(e, GeometryError::MeshTooLarge { .. }), "{e}");
}

#[test]
fn an_imported_gmsh_tet_mesh_embeds_in_the_body_with_its_tags() {
    // A small tetrahedral block in mm inside the middle module, as a CAD mesh would come.
    let mut text = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Entities\n0 0 0 1\n");
    text.push_str("1 0 0 0 1 1 1 1 7 0\n$EndEntities\n$Nodes\n1 8 1 8\n3 1 0 8\n");
    let corners: Vec<[f64; 3]> = (0..8)
        .map(|k| {
            [70.0 + 10.0 * (k & 1) as f64, -20.0 + 40.0 * ((k >> 1) & 1) as f64, -8.0 + 16.0 * ((k >> 2) & 1) as f64]
        })
        .collect();
    for k in 1..=8 {
        text.push_str(&format!("{k}\n"));
    }
    for c in &corners {
        text.push_str(&format!("{} {} {}\n", c[0], c[1], c[2]));
    }
    // Six tetrahedra of the cube (Kuhn split along the 1–8 diagonal).
    let tets = [[1, 2, 4, 8], [1, 2, 6, 8], [1, 3, 4, 8], [1, 3, 7, 8], [1, 5, 6, 8], [1, 5, 7, 8]];
    text.push_str("$EndNodes\n$Elements\n1 6 1 6\n3 1 4 6\n");
    for (k, t) in tets.iter().enumerate() {
        text.push_str(&format!("{} {} {} {} {}\n", k + 1, t[0], t[1], t[2], t[3]));
    }
    text.push_str("$EndElements\n");
    let mesh = crate::io::parse_msh(&text, "block.msh").unwrap().scaled(1e-3);
    assert_eq!(mesh.in_physical_group(7).count(), 6);
    let geo = geo();
    let body: Vec<[f64; 3]> = mesh.nodes.iter().map(|p| [p[0] + MODULE_ORIGIN_M[0], p[1], p[2]]).collect();
    let (params, dist) = geo.embed_points(&body).unwrap();
    assert!(dist < 1e-12, "{dist}");
    let back = basis_matrix(&geo.body.volume, &params).unwrap().apply(geo.body.volume.control_points());
    for (a, b) in back.iter().zip(&body) {
        assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-12));
    }
}

#[test]
fn module_nodes_in_the_module_frame_reproduce_the_mesh_and_keep_the_clamp_plane() {
    let geo = geo();
    let module = geo.module_mesh(&ModuleDimensions::default(), 0, DEFAULT_MESH_BUDGET_BYTES).unwrap();
    let mut b = build();
    let nodes = module_nodes(&mut b.g, geo, &module, b.vars.body_points).unwrap();
    let mut prog = Program::compile(&b.g, &[nodes]).unwrap();
    for (h, d) in [(geo.baseline.height_m, [0.0; 4]), (0.09, [0.004, -0.003, 0.002, -0.006])] {
        prog.set(b.h, &[h]).unwrap();
        prog.set(b.d, &d).unwrap();
        prog.run().unwrap();
        let x: Vec<&[f64]> = prog.get(nodes).unwrap().chunks(3).collect();
        for (n, p) in module.mesh.nodes.iter().enumerate() {
            if d == [0.0; 4] && h == geo.baseline.height_m {
                // Interior nodes exactly; outer-surface nodes within the projection distance
                // (they were clamped onto the fitted surface).
                let dist = (0..3).map(|k| (x[n][k] - p[k]).powi(2)).sum::<f64>().sqrt();
                assert!(dist <= module.max_projection_distance_m + 1e-12, "node {n}: {:?} vs {p:?}", x[n]);
            }
        }
        for &n in &module.mesh.clamp_nodes {
            assert!((x[n][0] - 0.04).abs() < 1e-9, "clamp node {n} at x = {}", x[n][0]);
        }
    }
}

#[test]
fn designs_at_the_corners_of_the_bounds_keep_every_fem_cell_valid() {
    let geo = geo();
    let module = geo.module_mesh(&ModuleDimensions::default(), 0, DEFAULT_MESH_BUDGET_BYTES).unwrap();
    let mut b = build();
    let nodes = module_nodes(&mut b.g, geo, &module, b.vars.body_points).unwrap();
    let mut prog = Program::compile(&b.g, &[nodes]).unwrap();
    let bounds = geo.bounds();
    let (h0, h1) = bounds.height_m;
    let (d0, d1) = bounds.width_delta_m;
    for h in [h0, h1] {
        for d in [[d0; 4], [d1; 4], [d1, d0, d1, d0], [d0, d1, d0, d1]] {
            prog.set(b.h, &[h]).unwrap();
            prog.set(b.d, &d).unwrap();
            prog.run().unwrap();
            let x: Vec<[f64; 3]> = prog.get(nodes).unwrap().chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            let (jac, cell) = module.mesh.min_corner_jacobian_at(&x);
            // Positive everywhere (no inverted cell); the worst corner design (0.6·H₀, all δ at
            // +w₀/2: a flat, wide section) squeezes the top skin cells to ~0.18.
            assert!(jac > 0.1, "H {h}, δ {d:?}: cell {cell} has scaled Jacobian {jac}");
            for tag in [FacetTag::LeftChamber, FacetTag::RightChamber] {
                assert!(module.mesh.enclosed_volume_m3_at(&x, tag) > 0.0);
            }
        }
    }
}
