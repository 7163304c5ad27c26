//! Verification of the structural model: derivatives, patch test, homogeneous responses,
//! beam theory, the inflated sphere, and bad input.

use super::assemble::Inputs;
use super::*;
use anguilla_graph::{Array, CheckOptions, Graph, Program, check_derivatives};
use std::sync::Arc;

fn nh(e: f64, nu: f64) -> (Material, Vec<f64>) {
    Material::from_params("neo_hookean", &[("E", e), ("nu", nu)]).unwrap()
}

/// A small box with its x = 0 face clamped and a follower pressure on the open top face.
fn small_problem(element: ElementKind, follower: bool) -> StructureProblem {
    let mesh = box_mesh([0.03, 0.01, 0.01], [3, 1, 2]);
    let top = mesh.faces_where(|c| (c[1] - 0.01).abs() < 1e-12);
    let clamped = mesh.nodes_where(|x| x[0].abs() < 1e-12);
    StructureProblem {
        mesh,
        element,
        materials: vec![Material::NEO_HOOKEAN],
        constant_materials: vec![],
        loads: vec![PressureLoad { name: "top".into(), facets: top, sign: 1.0, follower }],
        clamped_nodes: clamped,
        fixed_dofs: vec![],
    }
}

fn test_u(n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|k| scale * ((0.37 * k as f64).sin() + 0.3 * (1.1 * k as f64).cos())).collect()
}

#[test]
fn assembled_tangent_is_the_residual_jacobian_with_follower_load() {
    for element in [ElementKind::Hex8Full, ElementKind::Hex8MeanDilatation] {
        let asm = Assembly::new(small_problem(element, true)).unwrap();
        let xs: Vec<f64> = asm.problem().mesh.nodes_m.iter().flatten().copied().collect();
        let (_, p) = nh(0.22e6, 0.49);
        let params = [&p[..]];
        let u = test_u(asm.n_free(), 2e-4);
        let inp = Inputs { u: &u, x: &xs, pressure_pa: 3e4, params: &params };
        let nn = 3 * asm.n_nodes();
        let mut values = vec![0.0; asm.nnz()];
        asm.tangent(&inp, &mut vec![0.0; nn], &mut values).unwrap();
        // The public diagnostic accessors give the same matrix.
        assert_eq!(asm.tangent_values(&u, &xs, 3e4, &params).unwrap(), values);
        let (rows, cols) = asm.tangent_pattern();
        assert_eq!((rows.len(), cols.len()), (asm.n_free() + 1, asm.nnz()));
        let h = 1e-9;
        let scale = values.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let mut asym = 0.0f64;
        for c in 0..asm.n_free() {
            let eval = |s: f64| {
                let mut v = u.clone();
                v[c] += s;
                let inp = Inputs { u: &v, x: &xs, pressure_pa: 3e4, params: &params };
                let mut r = vec![0.0; asm.n_free()];
                asm.residual(&inp, &mut vec![0.0; nn], &mut vec![0.0; nn], &mut r).unwrap();
                r
            };
            let (a, b) = (eval(h), eval(-h));
            for r in 0..asm.n_free() {
                let fd = (a[r] - b[r]) / (2.0 * h);
                let row = &asm.cols[asm.row_starts[r]..asm.row_starts[r + 1]];
                let k = row.binary_search(&c).map(|i| values[asm.row_starts[r] + i]).unwrap_or(0.0);
                assert!((fd - k).abs() < 1e-6 * scale, "{element}: K[{r},{c}] {k} vs fd {fd}");
                let kt = asm.cols[asm.row_starts[c]..asm.row_starts[c + 1]]
                    .binary_search(&r)
                    .map(|i| values[asm.row_starts[c] + i])
                    .unwrap_or(0.0);
                asym = asym.max((k - kt).abs());
            }
        }
        // An open follower-loaded surface makes the tangent unsymmetric.
        assert!(asym > 1e-6 * scale, "{element}: expected an unsymmetric load stiffness");
        assert!(!asm.symmetric_tangent());
    }
}

#[test]
fn public_tangent_values_refuse_wrong_lengths_and_invalid_parameters() {
    let asm = Assembly::new(small_problem(ElementKind::Hex8MeanDilatation, true)).unwrap();
    let xs: Vec<f64> = asm.problem().mesh.nodes_m.iter().flatten().copied().collect();
    let u = test_u(asm.n_free(), 2e-4);
    let (_, p) = nh(0.22e6, 0.49);
    let err = asm.tangent_values(&u[1..], &xs, 3e4, &[&p[..]]).unwrap_err().to_string();
    assert!(err.contains("tangent_values") && err.contains("unknowns"), "{err}");
    let bad = [0.22e6, 0.5];
    assert!(matches!(asm.tangent_values(&u, &xs, 3e4, &[&bad[..]]), Err(StructureError::InvalidParameter { .. })));
}

#[test]
fn residual_rules_pass_the_derivative_check() {
    let asm = Arc::new(Assembly::new(small_problem(ElementKind::Hex8MeanDilatation, true)).unwrap());
    let (_, p) = nh(0.22e6, 0.3);
    let mut g = Graph::new();
    let xs: Vec<f64> = asm.problem().mesh.nodes_m.iter().flatten().copied().collect();
    let u = g.input_with("u", Array::vector(test_u(asm.n_free(), 2e-4)));
    let x = g.input_with("x", Array::new([asm.n_nodes(), 3], xs));
    let pr = g.input_with("p", Array::scalar(2e4));
    let th = g.input_with("theta", Array::vector(p));
    let r = fem_residual(&mut g, &asm, u, x, pr, &[th]).unwrap();
    // Steps of at least 1 cm·ε^{1/3} (the coordinates and displacements are small), and an
    // absolute floor of 1e-12 on entries that are zero but for rounding.
    let options = CheckOptions { typical: Some(1e-2), atol: 1e-12, ..CheckOptions::rtol(1e-5) };
    let report = check_derivatives(&g, &[r], &[u, x, pr, th], &[], &options).unwrap();
    assert!(report.passed, "{report}");
}

/// The solved small box with outputs, for end-to-end derivative checks.
#[test]
fn outputs_of_the_solve_pass_the_derivative_check() {
    let asm = Arc::new(Assembly::new(small_problem(ElementKind::Hex8MeanDilatation, true)).unwrap());
    let (_, p) = nh(0.22e6, 0.45);
    let mut sg = StructureGraph::new(asm, &[p], 60.0, &SolveOptions::default()).unwrap();
    let w = sg.output(&OutputKind::AppliedWork).unwrap();
    let a = sg.output(&OutputKind::BendingAngle).unwrap();
    let av = sg.output(&OutputKind::BendingAngleVolumeWeighted).unwrap();
    let v = sg.output(&OutputKind::ChamberVolumeChange { index: 0 }).unwrap();
    let wrt = [sg.x, sg.pressure, sg.params[0]];
    // Steps of at least ε^{1/3} (6e-6 m on a 3 cm box): on this coarse box the 7×3×3 fit is
    // underdetermined and the angle sums large weights of both signs, so smaller coordinate
    // steps drown the difference quotient in rounding.
    let options = CheckOptions { typical: Some(1.0), atol: 1e-12, ..CheckOptions::rtol(1e-5) };
    let report = check_derivatives(&sg.graph, &[w, a, av, v], &wrt, &[], &options).unwrap();
    eprintln!("{report}");
    assert!(report.passed, "{report}");
}

/// Unit-cube patch with distorted interior nodes, rollers on x = 0, y = 0, z = 0 and a dead
/// traction on x = 1: the solution is homogeneous uniaxial stress.
fn patch(element: ElementKind, material: Material) -> StructureProblem {
    let mut mesh = box_mesh([1.0, 1.0, 1.0], [2, 2, 2]);
    let centre =
        mesh.nodes_where(|x| (x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.5).abs() < 1e-12 && (x[2] - 0.5).abs() < 1e-12);
    mesh.nodes_m[centre[0] as usize] = [0.57, 0.44, 0.53];
    let mut fixed = Vec::new();
    for (axis, _) in [(0, ()), (1, ()), (2, ())] {
        for n in mesh.nodes_where(|x| x[axis].abs() < 1e-12) {
            fixed.push(3 * n + axis as u32);
        }
    }
    let face = mesh.faces_where(|c| (c[0] - 1.0).abs() < 1e-12);
    StructureProblem {
        mesh,
        element,
        materials: vec![material],
        constant_materials: vec![],
        loads: vec![PressureLoad { name: "end".into(), facets: face, sign: 1.0, follower: false }],
        clamped_nodes: vec![],
        fixed_dofs: fixed,
    }
}

#[test]
fn patch_test_reproduces_the_homogeneous_response_of_every_material() {
    let materials = super::material::tests::catalogue();
    for element in [ElementKind::Hex8Full, ElementKind::Hex8MeanDilatation] {
        for (m, p, _) in materials.iter().filter(|(m, _, _)| !m.mullins) {
            let asm = Arc::new(Assembly::new(patch(element, *m)).unwrap());
            // A tensile nominal stress of 0.3 μ (dead pressure −0.3 μ on the end face).
            let sigma = 0.3 * m.shear_modulus_pa(p);
            let sg =
                StructureGraph::new(asm.clone(), std::slice::from_ref(p), -sigma, &SolveOptions::default()).unwrap();
            let mut program = Program::compile(&sg.graph, &[sg.u]).unwrap();
            let report = step_to(&mut program, sg.pressure, 0.0, -sigma, &StepOptions::default()).unwrap();
            assert!(!report.converged_pa.is_empty());
            let u = program.get(sg.u).unwrap().to_vec();
            let mut full = vec![0.0; 3 * asm.n_nodes()];
            asm.expand(&u, &mut full);
            // Every node moves as x ↦ diag(λ, a, a)·x.
            let mesh = &asm.problem().mesh;
            let far = mesh
                .nodes_where(|x| (x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12 && (x[2] - 1.0).abs() < 1e-12)
                [0] as usize;
            let stretch = 1.0 + full[3 * far];
            let lateral = 1.0 + full[3 * far + 1];
            for (n, x) in mesh.nodes_m.iter().enumerate() {
                let want = [(stretch - 1.0) * x[0], (lateral - 1.0) * x[1], (lateral - 1.0) * x[2]];
                for i in 0..3 {
                    assert!(
                        (full[3 * n + i] - want[i]).abs() < 1e-9,
                        "{element} {m}: node {n} u[{i}] = {} vs {}",
                        full[3 * n + i],
                        want[i]
                    );
                }
            }
            let coupon = coupon_curve(m, p, CouponMode::Uniaxial, &[stretch], false).unwrap()[0];
            assert!(
                (coupon.nominal_stress_pa - sigma).abs() < 1e-7 * sigma,
                "{element} {m}: coupon {} vs FEM {sigma}",
                coupon.nominal_stress_pa
            );
            assert!(
                (coupon.lateral_stretch - lateral).abs() < 1e-9,
                "{element} {m}: lateral {} vs {lateral}",
                coupon.lateral_stretch
            );
        }
    }
}

/// A cantilever `L × h × h` (L/h = 20), clamped at x = 0, under a small uniform dead pressure
/// on its top face; returns the mean tip deflection (m) and the Timoshenko value.
fn cantilever(element: ElementKind, counts: [usize; 3], nu: f64) -> (f64, f64) {
    let (l, h) = (0.2, 0.01);
    let e = 1e6;
    let q = 0.2; // Pa: tip deflection ≈ 0.25 % of L
    let mesh = box_mesh([l, h, h], counts);
    let top = mesh.faces_where(|c| (c[1] - h).abs() < 1e-12);
    let tip = mesh.nodes_where(|x| (x[0] - l).abs() < 1e-12);
    let problem = StructureProblem {
        clamped_nodes: mesh.nodes_where(|x| x[0].abs() < 1e-12),
        mesh,
        element,
        materials: vec![Material::NEO_HOOKEAN],
        constant_materials: vec![],
        loads: vec![PressureLoad { name: "top".into(), facets: top, sign: 1.0, follower: false }],
        fixed_dofs: vec![],
    };
    let (_, p) = nh(e, nu);
    let mut sg =
        StructureGraph::new(Arc::new(Assembly::new(problem).unwrap()), &[p], q, &SolveOptions::default()).unwrap();
    let out = sg.output(&OutputKind::MeanDisplacement { nodes: tip, component: 1 }).unwrap();
    let mut program = Program::compile(&sg.graph, &[out]).unwrap();
    program.run().unwrap();
    let delta = -program.get(out).unwrap()[0];
    let w = q * h;
    let inertia = h * h.powi(3) / 12.0;
    let g_mod = e / (2.0 * (1.0 + nu));
    let kappa = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu);
    let timoshenko = w * l.powi(4) / (8.0 * e * inertia) + w * l * l / (2.0 * kappa * g_mod * h * h);
    (delta, timoshenko)
}

#[test]
fn slender_cantilever_matches_timoshenko_with_mean_dilatation_and_locks_with_full_integration() {
    let (md, reference) = cantilever(ElementKind::Hex8MeanDilatation, [160, 2, 1], 0.499);
    eprintln!(
        "cantilever L/h = 20, nu = 0.499: mean dilatation {md:.6e} m, Timoshenko {reference:.6e} m, ratio {:.4}",
        md / reference
    );
    assert!((md / reference - 1.0).abs() < 0.02, "mean dilatation {md} vs Timoshenko {reference}");
    let (full, _) = cantilever(ElementKind::Hex8Full, [160, 2, 1], 0.499);
    eprintln!("full integration: {full:.6e} m, ratio {:.4}", full / reference);
    assert!(full < 0.7 * reference, "full integration should lock: {full} vs {reference}");
}

/// The small follower-loaded problem's structure graph and program, for the load-stepping
/// tests: Newton limited to `max_iterations` when given.
fn stepping_program(max_iterations: Option<usize>) -> (StructureGraph, Program) {
    let asm = Arc::new(Assembly::new(small_problem(ElementKind::Hex8MeanDilatation, true)).unwrap());
    let (_, p) = nh(0.22e6, 0.45);
    let defaults = FemNewtonOptions::default();
    let newton = FemNewtonOptions { max_iterations: max_iterations.unwrap_or(defaults.max_iterations), ..defaults };
    let sg = StructureGraph::new(asm, &[p], 0.0, &SolveOptions { newton, ..Default::default() }).unwrap();
    let program = Program::compile(&sg.graph, &[sg.u]).unwrap();
    (sg, program)
}

#[test]
fn load_stepping_ends_in_a_typed_error_when_no_increment_converges() {
    // One Newton iteration per solve cannot reach 1e-10 relative on a nonlinear response, so
    // every increment fails until the increment limit: a typed error, not a hang.
    let (sg, mut program) = stepping_program(Some(1));
    let options = StepOptions {
        min_fraction: 1.0 / 64.0,
        max_attempts: 40,
        first_increment_pa: None,
        intermediate_rtol: Some(INTERMEDIATE_RTOL),
        grow_within_iterations: GROW_WITHIN_ITERATIONS,
    };
    match step_to(&mut program, sg.pressure, 0.0, 2e4, &options) {
        Err(e @ StructureError::LoadNotCarried { .. }) => {
            let StructureError::LoadNotCarried { reached_pa, target_pa, ref last_failure, .. } = e else {
                unreachable!()
            };
            assert!(reached_pa < target_pa, "reached {reached_pa}");
            assert!(last_failure.contains("did not converge"), "{last_failure}");
            assert!(e.to_string().starts_with("the structure cannot carry 2.000000e4 Pa"), "{e}");
        }
        other => panic!("expected LoadNotCarried, got {other:?}"),
    }
}

#[test]
fn load_stepping_starts_from_the_given_increment_and_reports_the_next_one() {
    let (sg, mut program) = stepping_program(None);
    // Every converged step doubles the increment (see the next test for the default, which
    // doubles only after fast ones).
    let options =
        StepOptions { first_increment_pa: Some(500.0), grow_within_iterations: usize::MAX, ..StepOptions::default() };
    let report = step_to(&mut program, sg.pressure, 0.0, 2e3, &options).unwrap();
    // 0.5 kPa, then doubled: 1.5 kPa, then the target.
    assert_eq!(report.converged_pa, vec![500.0, 1500.0, 2e3], "{report:?}");
    assert_eq!(report.failures, 0);
    assert_eq!(report.next_increment_pa, 4e3);
    // Without it the whole span is tried first: from rest it fails once and is halved.
    program.reset_state();
    let report = step_to(&mut program, sg.pressure, 0.0, 2e3, &StepOptions::default()).unwrap();
    assert_eq!((report.converged_pa, report.failures), (vec![1e3, 2e3], 1));
}

#[test]
fn only_a_step_that_converged_fast_doubles_the_increment() {
    let (sg, mut program) = stepping_program(None);
    let mut steps = |grow_within_iterations: usize| {
        program.reset_state();
        let options = StepOptions { first_increment_pa: Some(500.0), grow_within_iterations, ..StepOptions::default() };
        let report = step_to(&mut program, sg.pressure, 0.0, 2e3, &options).unwrap();
        (report.converged_pa, report.next_increment_pa)
    };
    // Every step here takes more than one Newton iteration: with a limit of one the increment
    // stays; without a limit it doubles after each.
    assert_eq!(steps(1), (vec![500.0, 1e3, 1500.0, 2e3], 500.0));
    assert_eq!(steps(usize::MAX), (vec![500.0, 1500.0, 2e3], 4e3));
    // With Newton limited to 8 iterations, the default wastes fewer attempts on increments
    // that fail than doubling after every step (7 failures, the next test).
    let (sg, mut program) = stepping_program(Some(8));
    let report = step_to(&mut program, sg.pressure, 0.0, 5e3, &StepOptions::default()).unwrap();
    assert_eq!(report.failed_pa, vec![5e3, 2500.0, 1250.0], "{report:?}");
    assert_eq!(report.converged_pa.len(), 8, "{report:?}");
}

#[test]
fn a_failed_step_cut_to_the_target_is_halved_not_retried() {
    // Newton limited to 8 iterations, so only short steps converge. From 3.75 kPa the doubled
    // increment (2.5 kPa) is cut to the 1.25 kPa left; that step fails, and the next attempt is
    // half of it (4.375 kPa). Halving the 2.5 kPa instead would retry the same step from the
    // same state, which fails again.
    // Every converged step doubles the increment here, so that the doubled one gets cut.
    let (sg, mut program) = stepping_program(Some(8));
    let always_double = StepOptions { grow_within_iterations: usize::MAX, ..StepOptions::default() };
    let report = step_to(&mut program, sg.pressure, 0.0, 5e3, &always_double).unwrap();
    assert_eq!(report.converged_pa, vec![625.0, 1250.0, 1875.0, 2500.0, 3750.0, 4375.0, 5e3], "{report:?}");
    assert_eq!(report.failed_pa, vec![5e3, 2500.0, 1250.0, 1875.0, 2500.0, 3125.0, 5e3], "{report:?}");
    assert_eq!(report.failures, report.failed_pa.len());
}

#[test]
fn intermediate_load_steps_are_solved_loosely_and_the_target_to_full_tolerance() {
    let (sg, mut program) = stepping_program(None);
    let mut run = |intermediate_rtol: Option<f64>| {
        program.reset_state();
        let before = program.counter("newton_iterations");
        let options = StepOptions { first_increment_pa: Some(500.0), intermediate_rtol, ..StepOptions::default() };
        let report = step_to(&mut program, sg.pressure, 0.0, 4e3, &options).unwrap();
        assert_eq!(program.settings_mut().relaxed_rtol, None, "the setting is restored");
        (report.converged_pa, program.counter("newton_iterations") - before, program.get(sg.u).unwrap().to_vec())
    };
    let (full_steps, full_its, full_u) = run(None);
    let (loose_steps, loose_its, loose_u) = run(Some(1e-4));
    assert_eq!(loose_steps, full_steps);
    assert!(full_steps.len() >= 3, "{full_steps:?}");
    assert!(loose_its < full_its, "{loose_its} vs {full_its} Newton iterations");
    // Both targets are converged to Newton's 1e-10 relative: the states agree to about that.
    let scale = full_u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let diff = full_u.iter().zip(&loose_u).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    assert!(diff <= 1e-8 * scale, "max |du| {diff:e} m of {scale:e} m");
}

#[test]
fn inverted_elements_are_domain_errors_of_the_residual() {
    let asm = Arc::new(Assembly::new(small_problem(ElementKind::Hex8Full, false)).unwrap());
    let (_, p) = nh(0.22e6, 0.45);
    let mut g = Graph::new();
    let xs: Vec<f64> = asm.problem().mesh.nodes_m.iter().flatten().copied().collect();
    // Push every free node far through the clamped face: cells invert.
    let u = g.input_with("u", Array::vector(vec![-0.05; asm.n_free()]));
    let x = g.input_with("x", Array::new([asm.n_nodes(), 3], xs));
    let pr = g.input_with("p", Array::scalar(0.0));
    let th = g.input_with("theta", Array::vector(p));
    let r = fem_residual(&mut g, &asm, u, x, pr, &[th]).unwrap();
    let mut program = Program::compile(&g, &[r]).unwrap();
    let err = program.run().unwrap_err();
    assert_eq!(err.kind, anguilla_graph::EvalErrorKind::Domain);
    assert!(err.to_string().contains("fem_residual") && err.to_string().contains("inverted"), "{err}");
}

#[test]
fn malformed_problems_name_the_part_at_fault() {
    let problem = sphere_octant_problem(0.5, 1.0, 2, 1, ElementKind::Hex8MeanDilatation).unwrap();
    let n = problem.mesh.nodes_m.len() as u32;
    let per_cell = problem.mesh.shape.n_nodes();
    let mut bad = problem.clone();
    bad.mesh.cells[2 * per_cell + 3] = n + 4;
    let err = bad.validate().unwrap_err();
    assert_eq!(err, StructureError::mesh(MeshPart::Cell(2), format!("refers to node {} of {n}", n + 4)));
    assert_eq!(err.to_string(), format!("cell 2: refers to node {} of {n}", n + 4));
    let mut bad = problem.clone();
    bad.mesh.nodes_m[5][1] = f64::NAN;
    let err = bad.validate().unwrap_err();
    assert!(matches!(err, StructureError::Mesh { part: MeshPart::Node(5), .. }), "{err:?}");
    assert!(err.to_string().starts_with("node 5: node coordinates must be finite"), "{err}");
    let mut bad = problem;
    bad.loads[0].sign = 2.0;
    let name = bad.loads[0].name.clone();
    let err = bad.validate().unwrap_err();
    assert_eq!(err.to_string(), format!("load {name}: sign must be +1 or -1, got 2"));
    let err = sphere_octant_problem(1.0, 0.5, 2, 1, ElementKind::Hex8MeanDilatation).unwrap_err();
    assert!(matches!(err, StructureError::Mesh { part: MeshPart::Inputs("sphere"), .. }), "{err:?}");
    assert!(err.to_string().starts_with("sphere: needs 0 < inner radius < outer radius"), "{err}");
}

#[test]
fn a_stalled_solve_reports_its_last_state() {
    let err = StructureError::NotConverged {
        solve: "uniaxial at stretch 3: no traction-free lateral stretch found".into(),
        report: SolverReport {
            iterations: 61,
            unknown: "a",
            last_iterate: 0.5,
            residual_name: "τ",
            residual: 1.25e3,
            residual_unit: "Pa",
        },
    };
    assert_eq!(
        err.to_string(),
        "uniaxial at stretch 3: no traction-free lateral stretch found (after 61 residual evaluations: last a = 0.5, τ = 1.250e3 Pa)"
    );
}
