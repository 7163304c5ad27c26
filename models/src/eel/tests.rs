//! Verification of the actuator module: the bridge from the geometry's mesh, the bending
//! direction, design bounds, derivatives through the geometry and the structure, convergence
//! under refinement and checkpoint resume.

use super::*;
use crate::geometry::{Design, FacetTag};
use crate::structure::{
    Assembly, ElementKind, FemNewtonOptions, Material, OutputKind, SolveOptions, StepOptions, step_to,
};
use anguilla_graph::{CheckOptions, Program, check_derivatives};

fn level0_design() -> ModuleDesign {
    let design = Design { height_m: MODULE_HEIGHT_M, width_deltas_m: [0.0; 4] };
    ModuleDesign::new(0, ElementKind::Hex8MeanDilatation, [Material::NEO_HOOKEAN; 2], &design).unwrap()
}

#[test]
fn module_bridge_keeps_regions_chambers_and_clamp_of_the_geometry_mesh() {
    let hex = module_hex_mesh(0).unwrap();
    let problem = hex_mesh_problem(&hex, ElementKind::Hex8MeanDilatation).unwrap();
    assert_eq!(problem.mesh.n_cells(), hex.n_cells());
    assert_eq!(3 * problem.mesh.n_nodes(), hex.n_dofs());
    let stiff = problem.mesh.regions.iter().filter(|&&r| r == STIFF_REGION).count();
    assert_eq!(stiff, hex.cell_tags.iter().filter(|t| t.is_stiff()).count());
    assert!(stiff > 0 && stiff < hex.n_cells());
    // Facet normals out of the solid into the cavity (PressureLoad's convention): the flux
    // volume −⅓∮x·n da of each chamber is its (positive) volume, the geometry's value.
    for (load, tag) in problem.loads.iter().zip([FacetTag::LeftChamber, FacetTag::RightChamber]) {
        let rule = crate::structure::facet_rule(4);
        let v: f64 = load
            .facets
            .iter()
            .map(|f| {
                let x: Vec<[f64; 3]> = f.iter().map(|&n| problem.mesh.nodes_m[n as usize]).collect();
                crate::structure::flux(&rule, &x, &x, -1.0 / 3.0, None, None)
            })
            .sum();
        let want = hex.enclosed_volume_m3_at(&hex.nodes, tag);
        assert!(v > 0.0 && (v - want).abs() < 1e-12 * want, "{}: {v} vs {want}", load.name);
    }
    assert_eq!((problem.loads[0].sign, problem.loads[1].sign), (1.0, -1.0));
    // Clamp: the mid-plane nodes with |z| ≤ 10 mm.
    assert!(problem.clamped_nodes.iter().all(|&n| {
        let x = problem.mesh.nodes_m[n as usize];
        (x[0] - 0.04).abs() < 1e-12 && x[2].abs() <= 0.010 + 1e-12
    }));
    let asm = Assembly::new(problem).unwrap();
    assert_eq!(asm.n_free(), 3789 - 3 * hex.clamp_nodes.len());
    assert!(asm.symmetric_tangent(), "closed chambers give a symmetric tangent");
    assert!(hex_mesh_problem(&hex, ElementKind::Tet4).is_err());
    // The design graph's nodes at the baseline are the mesh reconstructed from the body.
    let md = level0_design();
    let err = reconstruction_error_m(&md.geometry, &md.module).unwrap();
    assert!(err <= md.module.max_projection_distance_m + 1e-9 && err < 1e-4, "{err}");
}

#[test]
fn module_bends_toward_positive_z_when_the_z_negative_chamber_is_inflated() {
    let md = level0_design();
    let opts = SolveOptions { newton: FemNewtonOptions { verbose: true, ..Default::default() }, ..Default::default() };
    let mut dg = module_design_graph(&md, &baseline_parameters(), 5e3, &opts).unwrap();
    let sg = &mut dg.structure;
    let angle = sg.output(&OutputKind::BendingAngle).unwrap();
    let work = sg.output(&OutputKind::AppliedWork).unwrap();
    let dv_left = sg.output(&OutputKind::ChamberVolumeChange { index: 0 }).unwrap();
    let dv_right = sg.output(&OutputKind::ChamberVolumeChange { index: 1 }).unwrap();
    let mut program = Program::compile(&sg.graph, &[sg.u, angle, work, dv_left, dv_right]).unwrap();
    step_to(&mut program, sg.pressure, 0.0, 5e3, &StepOptions::default()).unwrap();
    let (a, w) = (program.get(angle).unwrap()[0], program.get(work).unwrap()[0]);
    let (vl, vr) = (program.get(dv_left).unwrap()[0], program.get(dv_right).unwrap()[0]);
    let u = program.get(sg.u).unwrap().to_vec();
    let asm = &md.asm;
    let mut full = vec![0.0; 3 * asm.n_nodes()];
    asm.expand(&u, &mut full);
    let mean_uz = |at_x: f64| {
        let end = asm.problem().mesh.nodes_where(|x| (x[0] - at_x).abs() < 1e-9);
        end.iter().map(|&n| full[3 * n as usize + 2]).sum::<f64>() / end.len() as f64
    };
    let (uz0, uz1) = (mean_uz(0.0), mean_uz(MODULE_LENGTH_M));
    eprintln!(
        "module at 5 kPa: angle {:.4} deg, work {w:.4e} J, dV {vl:.3e} / {vr:.3e} m3, end uz {uz0:.3e} / {uz1:.3e} m",
        a.to_degrees()
    );
    // +P in the z < 0 chamber: both ends (the module is clamped at its mid-plane) turn to +z.
    assert!(a > 0.0 && uz0 > 0.0 && uz1 > 0.0, "angle {a}, end uz {uz0} / {uz1}");
    assert!(w > 0.0 && vl > 0.0 && vr < 0.0);
    // The one-chamber variant bends the same way, less.
    let one = simulate_bending(&BendingOptions {
        pressures_pa: vec![5e3],
        refine: 0,
        push_pull: false,
        ..BendingOptions::default()
    })
    .unwrap();
    let a1 = one.points[0].angle_rad;
    assert!(a1 > 0.0 && a1 < a, "one chamber {a1}, push-pull {a}");
}

#[test]
fn out_of_range_designs_are_refused_naming_the_parameter() {
    for (height_m, deltas, name) in [
        (MODULE_HEIGHT_M, [0.0, 0.03, 0.0, 0.0], "--width-deltas-m[2]"),
        (MODULE_HEIGHT_M, [0.0, 0.0, 0.0, -0.01], "--width-deltas-m[4]"),
        (MODULE_HEIGHT_M, [f64::NAN, 0.0, 0.0, 0.0], "--width-deltas-m[1]"),
        (0.02, [0.0; 4], "--height-m"),
        (0.2, [0.0; 4], "--height-m"),
    ] {
        let options = BendingOptions {
            pressures_pa: vec![1e3],
            refine: 0,
            height_m,
            width_deltas_m: deltas,
            ..Default::default()
        };
        let e = simulate_bending(&options).unwrap_err();
        assert!(matches!(e, EelError::Geometry(_)), "{e:?}");
        let text = e.to_string();
        assert!(text.starts_with(name) && text.contains("outside its bounds"), "{text}");
    }
    let e = simulate_bending(&BendingOptions { refine: MAX_MODULE_LEVEL + 1, ..Default::default() }).unwrap_err();
    assert!(e.to_string().contains("refinement level"), "{e}");
}

/// Derivatives of the bending angle and the applied work on the level-0 module mesh with
/// respect to E_s, ν_s, E_c, ν_c, the pressure, the height H* and δ₁..δ₄, all through the
/// geometry model's nested solve and the structure's implicit solve (graph traversal).
#[test]
fn module_design_derivatives_pass_the_derivative_check() {
    let md = level0_design();
    let mut dg = module_design_graph(&md, &baseline_parameters(), 5e3, &SolveOptions::default()).unwrap();
    let angle = dg.structure.output(&OutputKind::BendingAngle).unwrap();
    let work = dg.structure.output(&OutputKind::AppliedWork).unwrap();
    let sg = &dg.structure;
    let wrt = [sg.params[0], sg.params[1], sg.pressure, dg.height, dg.width_deltas];
    let options = CheckOptions { typical: Some(1e-3), ..CheckOptions::rtol(1e-5) };
    let started = std::time::Instant::now();
    let report = check_derivatives(&sg.graph, &[angle, work], &wrt, &[], &options).unwrap();
    eprintln!("{report}\n({:.1} s)", started.elapsed().as_secs_f64());
    assert!(report.passed, "{report}");
}

fn module_angle_deg(level: usize, pressures_pa: Vec<f64>, contact: bool) -> f64 {
    let options = BendingOptions { pressures_pa, refine: level, progress: true, contact, ..BendingOptions::default() };
    simulate_bending(&options).unwrap().points.last().unwrap().angle_rad.to_degrees()
}

/// Mesh convergence of the bending angle, levels 0 and 1 (each level halves every edge), at
/// 2 kPa (what CI affords): refinement softens the thin-walled module (the angle grows), and
/// the change is a bounded fraction of the angle — both fail for a wrong bridge or a level
/// that does not refine. The 20 kPa study over levels 0–2 with the observed order is the
/// `module_convergence` example.
#[test]
fn module_angle_converges_under_refinement_at_low_pressure() {
    let started = std::time::Instant::now();
    let a0 = module_angle_deg(0, vec![2e3], false);
    let a1 = module_angle_deg(1, vec![2e3], false);
    eprintln!("2 kPa: level 0 {a0:.5} deg, level 1 {a1:.5} deg ({:.1} s)", started.elapsed().as_secs_f64());
    assert!(a0 > 0.0 && a1 > a0, "{a0} {a1}");
    assert!((a1 - a0) < 0.5 * a1, "{a0} {a1}");
}

/// The same at 20 kPa, with the contact fill (without it the level-1 state there is unstable)
/// (release: `cargo test --release -p anguilla-models module_angle_converges_at_20 --
/// --ignored --nocapture`).
#[test]
#[ignore]
fn module_angle_converges_at_20_kpa() {
    let steps: Vec<f64> = (1..=4).map(|k| 5e3 * k as f64).collect();
    let a0 = module_angle_deg(0, steps.clone(), true);
    let a1 = module_angle_deg(1, steps, true);
    eprintln!("20 kPa: level 0 {a0:.5} deg, level 1 {a1:.5} deg");
    assert!(a0 > 0.0 && a1 > a0 && (a1 - a0) < 0.5 * a1, "{a0} {a1}");
}

#[test]
fn a_bending_run_resumed_from_its_checkpoint_gives_the_uninterrupted_curve_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("anguilla-checkpoint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint.json");
    let run = |pressures_kpa: &[f64], checkpoint: bool, resume: Option<BendingCheckpoint>| {
        simulate_bending(&BendingOptions {
            pressures_pa: pressures_kpa.iter().map(|p| p * 1e3).collect(),
            refine: 0,
            checkpoint_path: checkpoint.then(|| path.clone()),
            resume,
            ..BendingOptions::default()
        })
    };
    let through = run(&[2.0, 4.0, 6.0], false, None).unwrap();
    run(&[2.0, 4.0], true, None).unwrap();
    let saved = BendingCheckpoint::read(&path).unwrap();
    assert_eq!((saved.pressure_pa, saved.points.len()), (4e3, 2));
    let resumed = run(&[2.0, 4.0, 6.0], false, Some(saved.clone())).unwrap();
    let bits = |r: &BendingResult| -> Vec<[u64; 3]> {
        r.points.iter().map(|p| [p.pressure_pa.to_bits(), p.angle_rad.to_bits(), p.work_j.to_bits()]).collect()
    };
    assert_eq!(bits(&resumed), bits(&through));
    assert!(resumed.peak_u.iter().zip(&through.peak_u).all(|(a, b)| a.to_bits() == b.to_bits()));

    // A checkpoint of another problem, or of other pressure points, is refused by name.
    let refused = |options: BendingOptions| simulate_bending(&options).unwrap_err().to_string();
    let other = BendingOptions {
        pressures_pa: vec![2e3, 4e3, 6e3],
        refine: 0,
        resume: Some(saved.clone()),
        ..Default::default()
    };
    let text = refused(BendingOptions { contact: true, ..other.clone() });
    assert!(text.contains("the contact fill is false there, true here"), "{text}");
    let text = refused(BendingOptions { push_pull: false, ..other.clone() });
    assert!(text.contains("push-pull"), "{text}");
    let text = refused(BendingOptions { pressures_pa: vec![3e3, 6e3], ..other.clone() });
    assert!(text.contains("4.0000 kPa is not one of the pressure points"), "{text}");
    let text = refused(BendingOptions { pressures_pa: vec![1e3, 4e3, 6e3], ..other.clone() });
    assert!(text.contains("points up to 4.0000 kPa differ"), "{text}");
    let mut truncated = saved;
    truncated.u.pop();
    let text = refused(BendingOptions { resume: Some(truncated), ..other });
    assert!(text.contains("the number of unknowns"), "{text}");
    std::fs::write(&path, "{").unwrap();
    let text = BendingCheckpoint::read(&path).unwrap_err().to_string();
    assert!(text.starts_with("checkpoint: ") && text.contains("checkpoint.json"), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_design_graph_starts_from_the_nodes_the_assembly_was_built_on() {
    // One geometry graph serves both: the reference nodes and the design graph's `x` agree
    // bit for bit with each other and with a fresh evaluation at the design.
    let design = Design { height_m: 1.05 * MODULE_HEIGHT_M, width_deltas_m: [1e-4, -2e-4, 0.0, 3e-4] };
    let md = ModuleDesign::new(0, ElementKind::Hex8MeanDilatation, [Material::NEO_HOOKEAN; 2], &design).unwrap();
    let dg = module_design_graph(&md, &baseline_parameters(), 5e3, &SolveOptions::default()).unwrap();
    let mut p = Program::compile(&dg.structure.graph, &[dg.structure.x]).unwrap();
    p.run().unwrap();
    let x: Vec<f64> = p.get(dg.structure.x).unwrap().to_vec();
    let reference: Vec<f64> = md.asm.problem().mesh.nodes_m.iter().flatten().copied().collect();
    let fresh: Vec<f64> =
        design_module_nodes(&md.geometry, &md.module, &design).unwrap().into_iter().flatten().collect();
    assert_eq!(
        x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        reference.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(
        fresh.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        reference.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(dg.structure.graph.input_default(dg.height).unwrap().data, vec![design.height_m]);
}
