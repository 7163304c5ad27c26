//! The two bending-angle measures — the paper's fit with every node counted once, and the fit
//! weighted by the nodes' lumped volumes — on prescribed displacement fields of the module
//! mesh: no solve, so what is tested is the measure alone.

use super::hex_mesh_problem;
use crate::geometry::{DEFAULT_MESH_BUDGET_BYTES, ModuleDimensions, module_mesh_divided};
use crate::structure::{Assembly, BendingAngle, ElementKind, Functional};

/// Both angles (rad) of the module mesh with `divisions` deformed to `field(X)`.
fn angles(divisions: usize, field: impl Fn([f64; 3]) -> [f64; 3]) -> (f64, f64) {
    let mesh = module_mesh_divided(&ModuleDimensions::default(), divisions, DEFAULT_MESH_BUDGET_BYTES, false).unwrap();
    let asm = Assembly::new(hex_mesh_problem(&mesh, ElementKind::Hex8MeanDilatation).unwrap()).unwrap();
    deformed_angles(&asm, field)
}

/// Both angles (rad) of `asm`'s mesh deformed to `field(X)`.
fn deformed_angles(asm: &Assembly, field: impl Fn([f64; 3]) -> [f64; 3]) -> (f64, f64) {
    let nodes = &asm.problem().mesh.nodes_m;
    let x: Vec<f64> = nodes.iter().flatten().copied().collect();
    let u: Vec<f64> = nodes.iter().flat_map(|&p| std::iter::zip(field(p), p).map(|(y, x)| y - x)).collect();
    let by_node = BendingAngle::new(asm, false).value(asm, &u, &x, 0.0).unwrap();
    let by_volume = BendingAngle::new(asm, true).value(asm, &u, &x, 0.0).unwrap();
    (by_node, by_volume)
}

/// A rigid rotation by θ about the y axis lies in the fit's spline space, so both fits
/// reproduce it exactly on any mesh: the angle is 2θ (the paper's factor 2 for the mirrored
/// half).
#[test]
fn both_measures_give_twice_a_rigid_rotation_on_every_mesh() {
    let theta: f64 = 0.1;
    let (s, c) = theta.sin_cos();
    for divisions in [1, 2, 3] {
        let (by_node, by_volume) = angles(divisions, |[x, y, z]| [c * x + s * z, y, -s * x + c * z]);
        for a in [by_node, by_volume] {
            assert!((a - 2.0 * theta).abs() < 1e-10, "{divisions} divisions: {a} rad against {}", 2.0 * theta);
        }
    }
}

/// Both angles (rad) of a uniform box mesh of the module's length, height and width with
/// `4k × 3k × 2k` cells, centred on the x axis, deformed to `field(X)`.
fn box_angles(k: usize, field: impl Fn([f64; 3]) -> [f64; 3]) -> (f64, f64) {
    use crate::structure::{Material, PressureLoad, StructureProblem, box_mesh};
    let [l, h, w] = BOX_M;
    let mut mesh = box_mesh([l, h, w], [4 * k, 3 * k, 2 * k]);
    for p in &mut mesh.nodes_m {
        p[1] -= h / 2.0;
        p[2] -= w / 2.0;
    }
    let top = mesh.faces_where(|c| (c[1] - h / 2.0).abs() < 1e-12);
    let asm = Assembly::new(StructureProblem {
        mesh,
        element: ElementKind::Hex8MeanDilatation,
        materials: vec![Material::NEO_HOOKEAN],
        constant_materials: vec![],
        loads: vec![PressureLoad { name: "top".into(), facets: top, sign: 1.0, follower: true }],
        clamped_nodes: vec![0],
        fixed_dofs: vec![],
    })
    .unwrap();
    deformed_angles(&asm, field)
}

/// Length, height and width of the box (m): the module's.
const BOX_M: [f64; 3] = [0.080, 0.0667, 0.0402];

/// For a smooth field outside the spline space (a bend along x growing toward the top and
/// bottom, a cubic shear across the width), the volume-weighted fit is a second-order
/// quadrature of one integral, while the paper's fit over-counts the boundary nodes (every
/// node has the same weight), a first-order error: halving the cells twice shows the two
/// orders (1.7 and 0.75 on 16 → 32 → 64 cells along x; the volume-weighted order reaches 2 on
/// finer boxes).
#[test]
fn the_volume_weighted_angle_converges_at_second_order_and_the_node_counted_one_at_first() {
    let [l, h, w] = BOX_M;
    let field = |[x, y, z]: [f64; 3]| {
        let a = 2e-3;
        let bend = a * (std::f64::consts::PI * x / l).sin() * (1.0 + (2.0 * y / h).powi(4));
        let shear = a * (2.0 * z / w).powi(3) * (std::f64::consts::PI * x / l).cos();
        [x + shear, y, z + bend]
    };
    let runs: Vec<(f64, f64)> = [4, 8, 16].into_iter().map(|k| box_angles(k, field)).collect();
    eprintln!("node-counted / volume-weighted angle (rad) on 16, 32, 64 cells along x: {runs:?}");
    let order = |a: f64, b: f64, c: f64| ((b - a) / (c - b)).log2();
    let node_order = order(runs[0].0, runs[1].0, runs[2].0);
    let volume_order = order(runs[0].1, runs[1].1, runs[2].1);
    assert!(volume_order > 1.5, "volume-weighted order {volume_order:.3} ({runs:?})");
    assert!(node_order < 1.1, "node-counted order {node_order:.3} ({runs:?})");
}
