//! Verification of the swimming body's whole chain into the fluid and the co-design problems:
//! the forces of the calibrated model, the parametrizations' marks and bounds, and the
//! derivatives of the objective and the constraint through geometry, structure, dynamic
//! geometry, panel method and boundary layer.

use super::*;
use crate::geometry::{Design, PanelMeshOptions};
use anguilla_graph::{CheckOptions, check_derivatives};

/// The coarsest chain: level-0 module, a 3 × 3 side panel mesh, 4 steps per cycle.
fn coarse_setup() -> SwimSetup {
    SwimSetup {
        level: 0,
        dynamic: DynamicOptions { steps_per_cycle: 4, ..DynamicOptions::default() },
        panel: PanelMeshOptions { n_side_chordwise: 3, n_side_spanwise: 3 },
        ..SwimSetup::default()
    }
}

fn point(pressure_pa: f64, design: Design) -> SwimPoint {
    SwimPoint { design, pressure_pa, frequency_hz: 0.7, speed_m_s: 0.2974 }
}

fn perturbed_design() -> Design {
    Design { height_m: 0.07, width_deltas_m: [1e-3, -2e-3, -3e-3, 0.5e-3] }
}

#[test]
fn the_net_force_is_the_calibrated_sum_of_pressure_and_friction() {
    let sg = SwimGraph::new(&coarse_setup(), &point(10e3, ModuleDesign::baseline_design().unwrap())).unwrap();
    let f = &sg.fluid;
    let outs = [f.net_force_n, f.thrust_pressure_n, f.friction_x_n, sg.cost_of_transport];
    let prog = sg.run(&outs).unwrap();
    let [net, pressure, friction, cot] = outs.map(|v| prog.get(v).unwrap()[0]);
    eprintln!(
        "coarse chain, 10 kPa: net {net:.5e} N, pressure {pressure:.5e} N, friction {friction:.5e} N, CoT {cot:.4}"
    );
    assert!(friction < 0.0, "friction must be a drag along the swimming direction: {friction}");
    assert!((net - (1.8 * pressure + 24.0 * friction)).abs() <= 1e-12 * net.abs().max(1e-9), "{net}");
    assert!(cot > 0.0 && cot.is_finite());
}

#[test]
fn the_parametrizations_mark_their_variables_with_the_papers_bounds_and_scalers() {
    let start = point(10e3, ModuleDesign::baseline_design().unwrap());
    for (p, n_vars) in
        [(Parametrization::Control, 2), (Parametrization::HighLevel, 4), (Parametrization::Multilevel, 4)]
    {
        let cg = CodesignGraph::new(&coarse_setup(), &start, p).unwrap();
        let g = &cg.swim.design.structure.graph;
        let dvs = g.design_variables();
        assert_eq!(dvs.len(), n_vars, "{}", p.name());
        let n_elements: usize = dvs.iter().map(|d| g.shape(d.var).size()).sum();
        let expected = match p {
            Parametrization::Control => 2,
            Parametrization::HighLevel => 4,
            Parametrization::Multilevel => 7,
        };
        assert_eq!(n_elements, expected, "{}", p.name());
        let f = dvs.iter().find(|d| d.var == cg.swim.frequency).unwrap();
        assert_eq!((f.lower[0], f.upper[0], f.scaler[0]), (0.5, 1.0, 10.0));
        assert_eq!(g.objective().unwrap().var, cg.swim.cost_of_transport);
        let c = &g.constraints()[0];
        assert_eq!((c.var, c.lower[0], c.upper[0], c.scaler[0]), (cg.swim.fluid.net_force_n, 0.0, 0.0, 10.0));
        assert_eq!(Parametrization::parse(p.name()).unwrap(), p);
    }
    let e = Parametrization::parse("shape").unwrap_err().to_string();
    assert!(e.contains("--parametrization") && e.contains("shape"), "{e}");
    let e = CodesignGraph::new(&coarse_setup(), &SwimPoint { frequency_hz: 1.5, ..start }, Parametrization::Control)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--frequency-hz"), "{e}");
    let e = CodesignGraph::new(&coarse_setup(), &SwimPoint { pressure_pa: 40e3, ..start }, Parametrization::Control)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--pressure-kpa"), "{e}");
}

#[test]
fn a_uniform_width_delta_is_the_same_body_as_four_equal_deltas() {
    let design = Design { height_m: 0.07, width_deltas_m: [-2e-3; 4] };
    let start = point(8e3, design);
    let uniform = SwimGraph::new(&SwimSetup { width: WidthInputs::Uniform, ..coarse_setup() }, &start).unwrap();
    let per_section = SwimGraph::new(&coarse_setup(), &start).unwrap();
    let value = |sg: &SwimGraph| {
        let prog = sg.run(&[sg.fluid.net_force_n]).unwrap();
        prog.get(sg.fluid.net_force_n).unwrap()[0]
    };
    assert_eq!(value(&uniform).to_bits(), value(&per_section).to_bits());
}

/// The acceptance check of the co-design: the objective and the constraint of the multilevel
/// problem with respect to every design variable (f, p, δ₁..δ₄, H*) through the whole chain —
/// the geometry's nested solve, the FEM solve and its adjoint, the dynamic geometry, the
/// unsteady panel method and the boundary layer — forward and reverse against central
/// differences at rtol 1e-5, at the baseline and at a perturbed design.
#[test]
fn codesign_objective_and_constraint_derivatives_pass_check_derivatives() {
    for design in [ModuleDesign::baseline_design().unwrap(), perturbed_design()] {
        let cg = CodesignGraph::new(&coarse_setup(), &point(8e3, design), Parametrization::Multilevel).unwrap();
        let sg = &cg.swim;
        let g = &sg.design.structure.graph;
        let wrt: Vec<_> = g.design_variables().iter().map(|d| d.var).collect();
        let options = CheckOptions { typical: Some(1e-3), ..CheckOptions::rtol(1e-5) };
        let started = std::time::Instant::now();
        let report = check_derivatives(g, &[sg.cost_of_transport, sg.fluid.net_force_n], &wrt, &[], &options).unwrap();
        eprintln!("{design:?}\n{report}\n({:.1} s)", started.elapsed().as_secs_f64());
        assert!(report.passed, "{report}");
    }
}
