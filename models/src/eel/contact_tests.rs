//! Verification of the third-medium contact fill: the fill cells are exactly the chambers, a
//! filled cavity under vacuum stays open where an empty one collapses through itself, the
//! fill's rules pass the derivative check (also squeezed to a fraction of its volume), and the
//! module's design derivatives hold with the fill.

use super::*;
use crate::geometry::{DEFAULT_MESH_BUDGET_BYTES, FacetTag, ModuleDimensions, module_mesh, module_mesh_with_fill};
use crate::structure::*;
use anguilla_graph::{Array, CheckOptions, Graph, Program, check_derivatives};
use std::sync::Arc;

#[test]
fn fill_cells_are_exactly_the_chambers_and_leave_the_solid_unchanged() {
    let dims = ModuleDimensions::default();
    for level in [0, 1] {
        let bare = module_mesh(&dims, level, DEFAULT_MESH_BUDGET_BYTES).unwrap();
        let filled = module_mesh_with_fill(&dims, level, DEFAULT_MESH_BUDGET_BYTES, true).unwrap();
        assert!(bare.fill_cells.is_empty());
        assert!(!filled.fill_cells.is_empty());
        assert_eq!(bare.cells.len(), filled.cells.len());
        assert_eq!(bare.cell_tags, filled.cell_tags);
        assert_eq!(bare.facets.len(), filled.facets.len());
        // Same solid, node for node (coordinates; numbering may differ where cavity nodes
        // are added).
        for (cb, cf) in bare.cells.iter().zip(&filled.cells) {
            for (a, b) in cb.iter().zip(cf) {
                assert_eq!(bare.nodes[*a], filled.nodes[*b]);
            }
        }
        assert_eq!(bare.volume_m3_at(&bare.nodes), filled.volume_m3_at(&filled.nodes));
        // The fill's volume is the cavities' volume from their wall facets.
        let cavities = filled.enclosed_volume_m3_at(&filled.nodes, FacetTag::LeftChamber)
            + filled.enclosed_volume_m3_at(&filled.nodes, FacetTag::RightChamber);
        let only_fill = crate::geometry::HexMesh {
            cells: filled.fill_cells.clone(),
            cell_tags: vec![crate::geometry::CellTag::Soft; filled.fill_cells.len()],
            ..filled.clone()
        };
        let fill_volume = only_fill.volume_m3_at(&filled.nodes);
        assert!(
            (fill_volume - cavities).abs() <= 1e-12 * cavities,
            "level {level}: fill {fill_volume:.12e} m³ vs cavities {cavities:.12e} m³"
        );
        assert!(only_fill.min_corner_jacobian().0 > 0.0, "level {level}: an inverted fill cell");
        if level == 1 {
            assert!(filled.nodes.len() > bare.nodes.len(), "level 1 has nodes inside the cavities");
        }
    }
}

/// A 5 × 5 × 3-cell plate (5 × 5 × 1.2 cm) clamped at z = 0 with a flat slot — the middle
/// layer's central 3 × 3 cells, 2 mm high under a 5 mm lid — under the vacuum `−P`
/// (follower), the slot empty or filled with [`CONTACT_FILL`].
fn cavity_cube(filled: bool) -> StructureProblem {
    let mut mesh = box_mesh([0.05, 0.05, 0.03], [5, 5, 3]);
    let layers = [0.0, 0.005, 0.007, 0.012];
    for x in &mut mesh.nodes_m {
        x[2] = layers[(x[2] / 0.01).round() as usize];
    }
    let slot: Vec<usize> = (1..4).flat_map(|j| (1..4).map(move |i| i + 5 * (j + 5))).collect();
    // The slot's boundary faces: faces of slot cells not shared with another slot cell. The
    // cells' outward faces point into the solid; the load's facets point out of the solid
    // into the slot, so they are reversed.
    let shape = mesh.shape;
    let mut faces: std::collections::HashMap<Vec<u32>, (Vec<u32>, usize)> = Default::default();
    for &c in &slot {
        let cell = mesh.cell(c).to_vec();
        for face in shape.faces() {
            let f: Vec<u32> = face[..shape.face_nodes()].iter().map(|&a| cell[a]).collect();
            let mut key = f.clone();
            key.sort_unstable();
            faces.entry(key).or_insert((f, 0)).1 += 1;
        }
    }
    let mut cavity_faces: Vec<Vec<u32>> = faces
        .into_values()
        .filter(|(_, n)| *n == 1)
        .map(|(mut f, _)| {
            f.reverse();
            f
        })
        .collect();
    cavity_faces.sort();
    if filled {
        for &c in &slot {
            mesh.regions[c] = 1;
        }
    } else {
        for &c in slot.iter().rev() {
            mesh.cells.drain(8 * c..8 * c + 8);
            mesh.regions.remove(c);
        }
    }
    let clamped = mesh.nodes_where(|x| x[2].abs() < 1e-12);
    StructureProblem {
        mesh,
        element: ElementKind::Hex8MeanDilatation,
        materials: vec![Material::NEO_HOOKEAN],
        constant_materials: if filled { vec![(CONTACT_FILL.0, CONTACT_FILL.1.to_vec())] } else { vec![] },
        loads: vec![PressureLoad { name: "slot".into(), facets: cavity_faces, sign: -1.0, follower: true }],
        clamped_nodes: clamped,
        fixed_dofs: vec![],
    }
}

const CUBE_SOLID: [f64; 2] = [0.22e6, 0.45];
const CAVITY_M3: f64 = 0.03 * 0.03 * 0.002;

/// Runs the cube to `target_pa`; the cavity's volume (m³) at the last converged load and
/// whether the target was reached.
fn squeeze(filled: bool, target_pa: f64) -> (f64, bool) {
    let asm = Arc::new(Assembly::new(cavity_cube(filled)).unwrap());
    let mut sg = StructureGraph::new(asm, &[CUBE_SOLID.to_vec()], 0.0, &SolveOptions::default()).unwrap();
    let dv = sg.output(&OutputKind::ChamberVolumeChange { index: 0 }).unwrap();
    let mut program = Program::compile(&sg.graph, &[sg.u, dv]).unwrap();
    let reached = step_to(&mut program, sg.pressure, 0.0, target_pa, &StepOptions::default()).is_ok();
    // On failure the program holds the last converged state; run it there.
    program.run().unwrap();
    (CAVITY_M3 + program.get(dv).unwrap()[0], reached)
}

#[test]
fn a_filled_cavity_under_vacuum_stays_open_where_an_empty_one_collapses_through_itself() {
    // A vacuum of 0.2 E on the slot: without the fill the lid is pulled through the floor
    // (the volume the load sees goes negative, or an element inverts and load stepping
    // stops); with it the lid stops short of the floor.
    let p = 0.2 * CUBE_SOLID[0];
    let (empty_m3, empty_reached) = squeeze(false, p);
    let (filled_m3, filled_reached) = squeeze(true, p);
    eprintln!("cavity volume: empty {empty_m3:.4e} m³ (reached: {empty_reached}), filled {filled_m3:.4e} m³");
    assert!(filled_reached, "the filled cavity carries the vacuum");
    assert!(filled_m3 > 0.0 && filled_m3 < 0.5 * CAVITY_M3, "filled cavity {filled_m3:e} m³");
    assert!(!empty_reached || empty_m3 <= 0.0, "empty cavity {empty_m3:e} m³, reached {empty_reached}");
}

#[test]
fn fill_residual_rules_pass_the_derivative_check_squeezed_and_at_rest() {
    let asm = Arc::new(Assembly::new(cavity_cube(true)).unwrap());
    // A converged squeezed state (the fill at a fraction of its volume) and the rest state.
    let squeezed_u = {
        let sg = StructureGraph::new(asm.clone(), &[CUBE_SOLID.to_vec()], 0.0, &SolveOptions::default()).unwrap();
        let mut program = Program::compile(&sg.graph, &[sg.u]).unwrap();
        step_to(&mut program, sg.pressure, 0.0, 0.05 * CUBE_SOLID[0], &StepOptions::default()).unwrap();
        program.get(sg.u).unwrap().to_vec()
    };
    let xs: Vec<f64> = asm.problem().mesh.nodes_m.iter().flatten().copied().collect();
    // Steps of 5e-2·ε^{1/3} (0.3 µm): the residual's forces are large against some entries,
    // so smaller steps are rounding-bound (1e-3 fails by 9×, 1e-2 by 1.01× squeezed); the
    // absolute floor 1e-6 N/m is 1e-9 of the lid's stiffness entries (~2e3 N/m), for entries
    // that are zero but for rounding.
    let cases = [("squeezed", squeezed_u, 0.05 * CUBE_SOLID[0]), ("rest", vec![0.0; asm.n_free()], 1e4)];
    for (label, u0, p0) in cases {
        let mut g = Graph::new();
        let u = g.input_with("u", Array::vector(u0));
        let x = g.input_with("x", Array::new([asm.n_nodes(), 3], xs.clone()));
        let pr = g.input_with("p", Array::scalar(p0));
        let th = g.input_with("theta", Array::vector(CUBE_SOLID.to_vec()));
        let r = fem_residual(&mut g, &asm, u, x, pr, &[th]).unwrap();
        let options = CheckOptions { typical: Some(5e-2), atol: 1e-6, ..CheckOptions::rtol(1e-5) };
        let report = check_derivatives(&g, &[r], &[u, x, pr, th], &[], &options).unwrap();
        assert!(report.passed, "{label}: {report}");
    }
}

/// The level-0 module with the fill: bending angle and applied work against E_s, the
/// pressure and δ₁..δ₄ (the fill's nodes move with the design through the geometry model).
#[test]
fn module_design_derivatives_pass_the_derivative_check_with_the_contact_fill() {
    let design = ModuleDesign::baseline_design().unwrap();
    let md = ModuleDesign::with_options(
        0,
        ElementKind::Hex8MeanDilatation,
        [Material::NEO_HOOKEAN; 2],
        &design,
        &ModuleOptions { push_pull: true, contact: true, divisions: None },
    )
    .unwrap();
    assert!(md.asm.problem().mesh.regions.contains(&FILL_REGION));
    let mut dg = module_design_graph(&md, &baseline_parameters(), 5e3, &SolveOptions::default()).unwrap();
    let angle = dg.structure.output(&OutputKind::BendingAngle).unwrap();
    let work = dg.structure.output(&OutputKind::AppliedWork).unwrap();
    let sg = &dg.structure;
    let wrt = [sg.params[0], sg.pressure, dg.width_deltas];
    let options = CheckOptions { typical: Some(1e-3), ..CheckOptions::rtol(1e-5) };
    let report = check_derivatives(&sg.graph, &[angle, work], &wrt, &[], &options).unwrap();
    eprintln!("{report}");
    assert!(report.passed, "{report}");
}
