//! The model author's guide's discipline (examples/new_discipline/rod.rs, shared with the
//! example): its operation passes `check_op`, a step's Jacobian is assembled from local
//! Jacobians, the whole chain's derivatives pass in both modes, the optimum satisfies the
//! first-order conditions by finite differences of the primal alone, and the guide's code
//! blocks are excerpts of the example.

#[allow(dead_code)]
#[path = "../examples/new_discipline/kernel.rs"]
mod kernel;
#[allow(dead_code)]
#[path = "../examples/new_discipline/op.rs"]
mod op;
#[allow(dead_code)]
#[path = "../examples/new_discipline/rod.rs"]
mod rod;
#[allow(dead_code)]
#[path = "../examples/new_discipline/rules.rs"]
mod rules;

use anguilla_graph::{Array, EvalErrorKind, Graph, JacobianProgram, Mode, Program, implicit};
use anguilla_solvers::{Status, implicit_options};
use kernel::Conductivity;
use op::{RodConduction, rod_conduction};
use rod::{Rod, RodError, build_rod, check_conduction_op, check_rod, optimize_rod};

#[test]
fn conduction_op_passes_check_op() {
    check_conduction_op(&Rod::default()).unwrap();
}

#[test]
fn conduction_op_rejects_wrong_shapes_and_reports_a_nonpositive_conductivity() {
    let op = RodConduction { conductivity: Conductivity { k0_w_per_m_k: 200.0, beta_per_k: -0.1 }, dx_m: 0.01 };
    let mut g = Graph::new();
    let t = g.input_with("t", Array::vector(vec![0.0, 20.0, 5.0]));
    let too_short = g.input_with("a", Array::vector(vec![1e-4]));
    let e = rod_conduction(&mut g, &op, t, too_short).unwrap_err().to_string();
    assert!(e.contains("rod_conduction") && e.contains("A must have shape (2,)"), "{e}");

    // k = 200·(1 − 0.1·10) = 0 on the first face: a domain error naming the face, not a panic.
    let area = g.input_with("area", Array::vector(vec![1e-4, 1e-4]));
    let c = rod_conduction(&mut g, &op, t, area).unwrap();
    let mut p = Program::compile(&g, &[c]).unwrap();
    let e = p.run().unwrap_err();
    assert_eq!(e.kind, EvalErrorKind::Domain);
    assert!(e.to_string().contains("face 0"), "{e}");
}

#[test]
fn invalid_rod_parameters_are_errors_naming_the_field() {
    let rod = Rod { n_nodes: 2, ..Rod::default() };
    assert!(matches!(build_rod(&rod), Err(RodError::InvalidRod { parameter: "n_nodes", .. })));
    let rod = Rod { radius_bounds_m: [1e-3, 2e-3], ..Rod::default() };
    let e = build_rod(&rod).err().unwrap().to_string();
    assert!(e.starts_with("rod: radius_bounds_m"), "{e}");
}

#[test]
fn a_step_is_newton_on_a_locally_assembled_jacobian() {
    // One step on its own, outside the time loop, so its counters are the program's.
    let rod = Rod::default();
    let n = rod.n_nodes;
    let mut g = Graph::new();
    let area = g.input_with("area", Array::filled(vec![n - 1], 1e-4));
    let capacity = g.input_with("capacity", Array::filled(vec![n], 30.0));
    let t_old = g.input_with("t_old", Array::zeros(vec![n]));
    let heat = g.input_with("heat", Array::scalar(5.0));
    let t = implicit(
        &mut g,
        &[area, capacity, t_old, heat],
        &[Array::zeros(vec![n])],
        |r, y, p| Ok(vec![rod::step_residual(r, &rod, y[0], [p[0], p[1], p[2], p[3]])?]),
        implicit_options("rod_step"),
    )
    .unwrap()[0];
    let mut p = Program::compile(&g, &[t]).unwrap();
    p.run().unwrap();
    assert_eq!(p.counter("jacobian_colors"), 0, "every operation on the path gives its local Jacobian");
    let iterations = p.counter("newton_iterations");
    assert!((2..=8).contains(&iterations), "{iterations} Newton iterations for a nonlinear step");
    // Energy balance of the converged step: heat in = heat stored + heat to the sink.
    let t_id = t;
    let t = p.get(t).unwrap().to_vec();
    let stored_w: f64 = t.iter().map(|ti| 30.0 * ti / rod.dt_s).sum();
    let sunk_w = rod.sink_conductance_w_per_k * t[n - 1];
    assert!((stored_w + sunk_w - 5.0).abs() < 1e-8, "stored {stored_w} W + sunk {sunk_w} W ≠ 5 W");

    // The adjoint of the step reuses the factorization of the solve at the converged state.
    let mut reverse = JacobianProgram::new(&g, &[t_id], &[area, heat], Mode::Reverse).unwrap();
    reverse.evaluate().unwrap();
    let program = reverse.program_mut();
    assert!(program.counter("adjoint_solves") > 0);
    assert_eq!(program.counter("factorizations_in_adjoint"), 0);
}

#[test]
fn whole_chain_derivatives_pass_in_both_modes() {
    let model = build_rod(&Rod::default()).unwrap();
    let report = check_rod(&model).unwrap();
    assert!(report.passed, "{report}");
    assert_eq!(report.rtol, 1e-5);
    // Every column is exercised: the radii move every temperature, the heat history too.
    assert!(report.forward.data.iter().filter(|v| **v != 0.0).count() > report.n_entries / 2);
}

#[test]
fn optimization_converges_to_a_stationary_point_on_the_constraint() {
    let rod = Rod::default();
    let model = build_rod(&rod).unwrap();
    let mut volumes = Vec::new();
    let result = optimize_rod(&model, &mut |it| volumes.push(it.f)).unwrap();
    assert_eq!(result.status, Status::Converged, "{}", result.message);
    let check = rod::stationarity(&model, &result.x).unwrap();
    // The constraint is active (to the SQP's feasibility tolerance, scaled by 1/40 K) ...
    assert!((check.final_heated_end_k - rod.max_rise_k).abs() < 1e-6, "{check:?}");
    // ... with a positive multiplier, and no bound is active ...
    assert!(check.multiplier_m3_per_k > 0.0, "{check:?}");
    let [lo, hi] = rod.radius_bounds_m;
    assert!(result.x.iter().all(|&r| r > lo * 1.01 && r < hi * 0.99), "{:?}", result.x);
    // ... so ∇V + λ∇T = 0, by central differences of the primal alone.
    assert!(check.residual < 1e-4, "{check:?}");
    // The start was feasible with more material than needed: the volume went down.
    assert!(result.f < volumes[0], "{} ≥ {}", result.f, volumes[0]);

    // From another start the same optimum.
    let thin = build_rod(&Rod { start_radius_m: 6e-3, ..rod.clone() }).unwrap();
    let again = optimize_rod(&thin, &mut |_| {}).unwrap();
    assert_eq!(again.status, Status::Converged, "{}", again.message);
    for (a, b) in again.x.iter().zip(&result.x) {
        assert!((a - b).abs() < 1e-4 * b, "{:?} vs {:?}", again.x, result.x);
    }
}

/// The visible lines of each Rust block of the guide appear, consecutively (blank lines aside),
/// in the example's files: the guide shows the code that runs, not a copy that drifts. Blocks
/// showing what not to do (their first line says `// Wrong`) are exempt.
#[test]
fn the_guides_code_blocks_are_excerpts_of_the_example() {
    let guide = include_str!("../docs/model-authors.md");
    let example = [
        include_str!("../examples/new_discipline/kernel.rs"),
        include_str!("../examples/new_discipline/op.rs"),
        include_str!("../examples/new_discipline/rules.rs"),
        include_str!("../examples/new_discipline/rod.rs"),
    ]
    .join("\n");
    let source: Vec<&str> = example.lines().map(str::trim_end).filter(|l| !l.trim().is_empty()).collect();
    let mut block: Option<Vec<&str>> = None;
    let (mut n_excerpts, mut n_rust) = (0, 0);
    for line in guide.lines() {
        match (&mut block, line.strip_prefix("```")) {
            (None, Some("rust")) => block = Some(Vec::new()),
            (None, Some(_)) => {}
            (Some(lines), Some("")) => {
                n_rust += 1;
                let shown: Vec<&str> =
                    lines.iter().copied().filter(|l| !l.trim().is_empty() && !l.starts_with("# ")).collect();
                if !shown.first().is_some_and(|l| l.starts_with("// Wrong")) {
                    let found = source.windows(shown.len()).any(|w| w == shown.as_slice());
                    assert!(found, "guide block {n_rust} is not an excerpt of the example:\n{}", shown.join("\n"));
                    n_excerpts += 1;
                }
                block = None;
            }
            (Some(lines), _) => lines.push(line),
            (None, None) => {}
        }
    }
    assert!(block.is_none(), "the guide ends inside a code block");
    assert!(n_excerpts >= 10, "the guide shows {n_excerpts} excerpts");
}

/// The conduction with rules 0.1 % off (their conductivity is wrong): `check_op` must catch it.
#[derive(Clone, Debug)]
struct SlightlyWrongRules(RodConduction);

impl anguilla_graph::Op for SlightlyWrongRules {
    fn name(&self) -> &'static str {
        "slightly_wrong_rules"
    }
    fn infer(
        &self,
        inputs: &[anguilla_graph::Shape],
    ) -> Result<Vec<anguilla_graph::Shape>, anguilla_graph::ShapeError> {
        self.0.infer(inputs)
    }
    fn evaluate(
        &self,
        x: &[anguilla_graph::ArrayRef<'_>],
        y: &mut [anguilla_graph::ArrayMut<'_>],
        ctx: &mut anguilla_graph::EvalCtx<'_>,
    ) -> Result<(), anguilla_graph::EvalError> {
        self.0.evaluate(x, y, ctx)
    }
    fn jvp(
        &self,
        g: &mut Graph,
        at: &anguilla_graph::Site,
        x_dot: &[anguilla_graph::Tangent],
    ) -> Result<Vec<anguilla_graph::Tangent>, anguilla_graph::GraphError> {
        self.wrong().jvp(g, at, x_dot)
    }
    fn vjp(
        &self,
        g: &mut Graph,
        at: &anguilla_graph::Site,
        y_bar: &[anguilla_graph::Tangent],
        wanted: &[bool],
    ) -> Result<Vec<anguilla_graph::Tangent>, anguilla_graph::GraphError> {
        self.wrong().vjp(g, at, y_bar, wanted)
    }
}

impl SlightlyWrongRules {
    fn wrong(&self) -> RodConduction {
        let mut op = self.0.clone();
        op.conductivity.k0_w_per_m_k *= 1.001;
        op
    }
}

#[test]
fn check_op_catches_a_rule_that_is_slightly_wrong() {
    use anguilla_graph::testing::{Tol, check_op};
    let op = SlightlyWrongRules(Rod::default().conduction());
    let inputs = [Array::vector(vec![0.0, 4.0, -2.0, 1.0]), Array::vector(vec![1e-4, 2e-4, 1.5e-4])];
    let e = check_op(op, &inputs, Tol { second_order: false, ..Tol::default() }).unwrap_err();
    assert!(e.contains("first derivatives") && e.contains("FAILED"), "{e}");
}
