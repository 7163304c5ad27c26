//! SQP end to end: infeasible starts, inconsistent linearizations, infeasible problems, model
//! failures in part of the domain, scaling, and histories that stop, resume and replay.

use anguilla_graph::{Array, Bounds, EvalError, FailureReason, Graph, SolveFailure};
use anguilla_solvers::{
    ConstraintSpec, Control, Gradients, History, Iteration, Observer, Problem, ProblemSpec, SqpOptions, Status, Values,
    VariableSpec, sqp,
};
use std::cell::Cell;
use std::rc::Rc;

/// Counts model calls made by closures (as opposed to replayed or cached answers).
#[derive(Clone, Default)]
struct Calls {
    values: Rc<Cell<usize>>,
    gradients: Rc<Cell<usize>>,
}

/// HS071 as closures, counting model calls.
fn hs071(calls: &Calls, spec: ProblemSpec) -> Problem {
    let (cv, cg) = (calls.values.clone(), calls.gradients.clone());
    Problem::from_closures(
        spec,
        move |x| {
            cv.set(cv.get() + 1);
            let f = x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2];
            Ok(Values { f, c: vec![x[0] * x[1] * x[2] * x[3], x.iter().map(|v| v * v).sum()] })
        },
        move |x| {
            cg.set(cg.get() + 1);
            let g =
                vec![x[3] * (2.0 * x[0] + x[1] + x[2]), x[0] * x[3], x[0] * x[3] + 1.0, x[0] * (x[0] + x[1] + x[2])];
            let jac = vec![
                x[1] * x[2] * x[3],
                x[0] * x[2] * x[3],
                x[0] * x[1] * x[3],
                x[0] * x[1] * x[2],
                2.0 * x[0],
                2.0 * x[1],
                2.0 * x[2],
                2.0 * x[3],
            ];
            Ok(Gradients { g, jac })
        },
    )
    .unwrap()
}

fn hs071_spec() -> ProblemSpec {
    let vars = [1.0, 5.0, 5.0, 1.0]
        .iter()
        .enumerate()
        .map(|(i, &s)| VariableSpec::scalar(&format!("x{}", i + 1), s).lower(1.0).upper(5.0))
        .collect();
    ProblemSpec::new(vars)
        .with_constraints(vec![ConstraintSpec::at_least("product", 25.0), ConstraintSpec::equals("squares", 40.0)])
}

const HS071_F: f64 = 17.014017289134703;

#[test]
fn infeasible_start_converges() {
    // HS071 starts off its equality constraint (Σx² = 52, not 40).
    let calls = Calls::default();
    let mut p = hs071(&calls, hs071_spec());
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.f - HS071_F).abs() < 1e-8, "f = {}", r.f);
    assert!(r.feasibility <= 1e-9);
    // The counts are the model calls: no evaluation is repeated at a cached point.
    assert_eq!(r.n_fev, calls.values.get());
    assert_eq!(r.n_gev, calls.gradients.get());
}

#[test]
fn scaling_does_not_change_the_solution() {
    let calls = Calls::default();
    let mut spec = hs071_spec();
    for v in &mut spec.variables {
        v.scaler = vec![4.0];
        v.adder = vec![-3.0];
    }
    spec.objective_scaler = 0.1;
    spec.objective_adder = -17.0;
    spec.constraints[0].scaler = vec![0.05];
    spec.constraints[1].scaler = vec![-0.5];
    let mut p = hs071(&calls, spec);
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.f - HS071_F).abs() < 1e-7, "f = {}", r.f);
    let x_star = [1.0, 4.742999643, 3.821149978, 1.379408293];
    for (a, b) in r.x.iter().zip(x_star) {
        assert!((a - b).abs() < 1e-6, "{:?}", r.x);
    }
}

#[test]
fn maximization_by_a_negative_objective_scaler() {
    // max x1 + x2 on the unit disk → (1/√2, 1/√2).
    let spec = ProblemSpec {
        objective_scaler: -1.0,
        ..ProblemSpec::new(vec![VariableSpec::scalar("x1", 0.1), VariableSpec::scalar("x2", 0.0)])
            .with_constraints(vec![ConstraintSpec::at_most("disk", 1.0)])
    };
    let mut p = Problem::from_closures(
        spec,
        |x| Ok(Values { f: x[0] + x[1], c: vec![x[0] * x[0] + x[1] * x[1]] }),
        |x| Ok(Gradients { g: vec![1.0, 1.0], jac: vec![2.0 * x[0], 2.0 * x[1]] }),
    )
    .unwrap();
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.f - 2f64.sqrt()).abs() < 1e-8, "f = {}", r.f);
}

#[test]
fn inconsistent_linearization_goes_elastic_and_converges() {
    // c1 = x2 − x1² = 0 and c2 = x2 + x1² − 2 = 0 linearize at x1 = 0 to p2 = −x2 and
    // p2 = 2 − x2: inconsistent. Feasible points (±1, 1); min (x1 − 2)² + x2² picks (1, 1).
    let spec = ProblemSpec::new(vec![VariableSpec::scalar("x1", 0.0), VariableSpec::scalar("x2", 0.0)])
        .with_constraints(vec![ConstraintSpec::equals("c1", 0.0), ConstraintSpec::equals("c2", 2.0)]);
    let mut p = Problem::from_closures(
        spec,
        |x| Ok(Values { f: (x[0] - 2.0).powi(2) + x[1] * x[1], c: vec![x[1] - x[0] * x[0], x[1] + x[0] * x[0]] }),
        |x| Ok(Gradients { g: vec![2.0 * (x[0] - 2.0), 2.0 * x[1]], jac: vec![-2.0 * x[0], 1.0, 2.0 * x[0], 1.0] }),
    )
    .unwrap();
    let mut elastic_seen = false;
    let mut obs = |_: &Problem, it: &Iteration| {
        elastic_seen |= it.elastic;
        Control::Continue
    };
    let r = sqp(&mut p, &SqpOptions::default(), &mut obs);
    assert!(elastic_seen, "the first QP is inconsistent and must run elastic");
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.x[0] - 1.0).abs() < 1e-7 && (r.x[1] - 1.0).abs() < 1e-7, "{:?}", r.x);
    assert!((r.f - 2.0).abs() < 1e-8);
}

#[test]
fn zero_constraint_gradient_at_the_start() {
    // x1² + x2² = 1 has a zero gradient at the start (0, 0): its linearization 0·p = 1 is
    // inconsistent. min x1 + x2 → (−1/√2, −1/√2).
    let spec = ProblemSpec::new(vec![VariableSpec::scalar("x1", 0.0), VariableSpec::scalar("x2", 0.0)])
        .with_constraints(vec![ConstraintSpec::equals("circle", 1.0)]);
    let mut p = Problem::from_closures(
        spec,
        |x| Ok(Values { f: x[0] + x[1], c: vec![x[0] * x[0] + x[1] * x[1]] }),
        |x| Ok(Gradients { g: vec![1.0, 1.0], jac: vec![2.0 * x[0], 2.0 * x[1]] }),
    )
    .unwrap();
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.f + 2f64.sqrt()).abs() < 1e-8, "f = {}", r.f);
}

#[test]
fn infeasible_problem_is_reported_infeasible() {
    // The unit disk and the half-plane x1 + x2 ≥ 3 do not meet.
    let spec = ProblemSpec::new(vec![VariableSpec::scalar("x1", 0.0), VariableSpec::scalar("x2", 0.0)])
        .with_constraints(vec![ConstraintSpec::at_most("disk", 1.0), ConstraintSpec::at_least("line", 3.0)]);
    let mut p = Problem::from_closures(
        spec,
        |x| Ok(Values { f: x[0] * x[0] + 2.0 * x[1] * x[1], c: vec![x[0] * x[0] + x[1] * x[1], x[0] + x[1]] }),
        |x| Ok(Gradients { g: vec![2.0 * x[0], 4.0 * x[1]], jac: vec![2.0 * x[0], 2.0 * x[1], 1.0, 1.0] }),
    )
    .unwrap();
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Infeasible, "{}: {}", r.status, r.message);
    assert!(r.feasibility > 0.1);
    assert!(r.iterations < 60, "took {} iterations", r.iterations);
}

fn not_converged(x: f64) -> EvalError {
    EvalError::solve(SolveFailure {
        operation: "state".into(),
        reason: FailureReason::NotConverged,
        iterations: 30,
        residual_history: vec![1.0, 0.5],
        worst_entries: vec![],
        detail: format!("no solution for x1 = {x}"),
    })
}

#[test]
fn model_failure_in_part_of_the_domain_backs_off() {
    // An "implicit solve" that fails for x1 > 2.5; the optimum (2, 0) lies inside. The first
    // full step (from x1 = −10 with B = I) lands at x1 = 14, where the model fails.
    let failures = Rc::new(Cell::new(0));
    let (fv, fg) = (failures.clone(), failures.clone());
    let spec = ProblemSpec::new(vec![VariableSpec::scalar("x1", -10.0), VariableSpec::scalar("x2", 1.0)]);
    let mut p = Problem::from_closures(
        spec,
        move |x| {
            if x[0] > 2.5 {
                fv.set(fv.get() + 1);
                return Err(not_converged(x[0]));
            }
            Ok(Values { f: (x[0] - 2.0).powi(2) + x[1] * x[1], c: vec![] })
        },
        move |x| {
            if x[0] > 2.5 {
                fg.set(fg.get() + 1);
                return Err(not_converged(x[0]));
            }
            Ok(Gradients { g: vec![2.0 * (x[0] - 2.0), 2.0 * x[1]], jac: vec![] })
        },
    )
    .unwrap();
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!(failures.get() >= 1, "the first trial point must have failed");
    assert!((r.x[0] - 2.0).abs() < 1e-6 && r.x[1].abs() < 1e-6, "{:?}", r.x);
}

#[test]
fn graph_domain_error_backs_off() {
    // f = (x − 1)² + (log x)² from x = 5: the first step (B = I) goes to x = −3 where log fails.
    let mut g = Graph::new();
    let x = g.input_with("x", Array::scalar(5.0));
    let d = anguilla_ops::shift(&mut g, x, -1.0).unwrap();
    let d2 = anguilla_ops::square(&mut g, d).unwrap();
    let l = anguilla_ops::log(&mut g, x).unwrap();
    let l2 = anguilla_ops::square(&mut g, l).unwrap();
    let f = anguilla_ops::add(&mut g, d2, l2).unwrap();
    g.mark_design_variable(x, Bounds::new()).unwrap();
    g.mark_objective(f, 1.0, 0.0).unwrap();
    let mut p = Problem::from_graph(&g).unwrap();
    let mut failed = 0;
    let mut obs = |_: &Problem, it: &Iteration| {
        failed += it.evaluations.iter().filter(|e| matches!(e.outcome, anguilla_solvers::Outcome::Failed(_))).count();
        Control::Continue
    };
    let r = sqp(&mut p, &SqpOptions::default(), &mut obs);
    assert!(failed >= 1, "log of a negative trial point must fail");
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.x[0] - 1.0).abs() < 1e-6 && r.f.abs() < 1e-10, "{:?} {}", r.x, r.f);
}

#[test]
fn model_failure_at_the_start_is_a_status() {
    let spec = ProblemSpec::new(vec![VariableSpec::scalar("x", -1.0)]);
    let mut p = Problem::from_closures(
        spec,
        |x| if x[0] < 0.0 { Err(EvalError::domain("sqrt of a negative")) } else { Ok(Values { f: x[0], c: vec![] }) },
        |_| Ok(Gradients { g: vec![1.0], jac: vec![] }),
    )
    .unwrap();
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::ModelFailure);
    assert!(r.message.contains("sqrt of a negative"), "{}", r.message);
}

#[test]
fn model_failing_everywhere_but_the_start_is_a_model_failure() {
    let spec = ProblemSpec::new(vec![VariableSpec::scalar("x", 3.0)]);
    let mut p = Problem::from_closures(
        spec,
        |x| if x[0] != 3.0 { Err(not_converged(x[0])) } else { Ok(Values { f: x[0] * x[0], c: vec![] }) },
        |x| Ok(Gradients { g: vec![2.0 * x[0]], jac: vec![] }),
    )
    .unwrap();
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::ModelFailure, "{}", r.message);
    assert!(r.message.contains("did not converge"), "{}", r.message);
}

#[test]
fn iteration_limit() {
    let calls = Calls::default();
    let mut p = hs071(&calls, hs071_spec());
    let r = sqp(&mut p, &SqpOptions { max_iterations: 2, ..Default::default() }, &mut ());
    assert_eq!(r.status, Status::IterationLimit);
    assert_eq!(r.iterations, 2);
}

/// History plus an optional stop after `n` iterations.
struct Recorder {
    history: History,
    stop_after: Option<usize>,
}

impl Observer for Recorder {
    fn iteration(&mut self, p: &Problem, it: &Iteration) -> Control {
        if self.history.iteration(p, it) == Control::Stop {
            return Control::Stop;
        }
        match self.stop_after {
            Some(n) if it.iteration >= n => Control::Stop,
            _ => Control::Continue,
        }
    }
}

fn provenance() -> serde_json::Value {
    serde_json::json!({"version": "test", "command": "sqp test", "seed": 0})
}

#[test]
fn stop_and_resume_replays_without_reevaluating() {
    let dir = std::env::temp_dir().join(format!("anguilla-sqp-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("history.jsonl");
    let options = SqpOptions::default();

    // Uninterrupted reference run.
    let reference_calls = Calls::default();
    let mut p = hs071(&reference_calls, hs071_spec());
    let reference = sqp(&mut p, &options, &mut ());
    assert_eq!(reference.status, Status::Converged);
    assert!(reference.iterations > 3);

    // Stop after 2 iterations, then resume.
    let calls = Calls::default();
    let mut p = hs071(&calls, hs071_spec());
    let mut rec = Recorder { history: History::create(&path, provenance()).unwrap(), stop_after: Some(2) };
    let first = sqp(&mut p, &options, &mut rec);
    rec.history.finish().unwrap();
    assert_eq!(first.status, Status::IterationLimit);
    assert_eq!(first.iterations, 2);
    let (v1, g1) = (calls.values.get(), calls.gradients.get());

    let mut p = hs071(&calls, hs071_spec());
    let (history, records) = History::resume(&path, &p, provenance()).unwrap();
    assert_eq!(records.len(), first.n_fev + first.n_gev);
    p.set_replay(records);
    let mut rec = Recorder { history, stop_after: None };
    let resumed = sqp(&mut p, &options, &mut rec);
    rec.history.finish().unwrap();
    assert_eq!(resumed.status, Status::Converged);
    assert_eq!(resumed.x, reference.x, "the resumed run ends where the uninterrupted one does");
    assert_eq!(resumed.iterations, reference.iterations);
    assert_eq!((resumed.n_fev, resumed.n_gev), (reference.n_fev, reference.n_gev));
    assert_eq!((resumed.n_fev_replayed, resumed.n_gev_replayed), (first.n_fev, first.n_gev));
    // No recorded point was evaluated again: the model saw only the remaining evaluations.
    assert_eq!(calls.values.get() - v1 + v1, reference_calls.values.get());
    assert_eq!(calls.gradients.get() - g1 + g1, reference_calls.gradients.get());
    assert_eq!(calls.values.get() - v1, reference.n_fev - first.n_fev);
    assert_eq!(calls.gradients.get() - g1, reference.n_gev - first.n_gev);
    let lines = std::fs::read_to_string(&path).unwrap().lines().count();
    assert_eq!(lines, reference.iterations + 1, "one history line per iteration, none duplicated");

    // A history whose last line was cut off mid-write resumes too: the partial line is dropped
    // and its evaluations are made again.
    let text = std::fs::read_to_string(&path).unwrap();
    let cut = text.trim_end().rfind('\n').unwrap() + 40;
    std::fs::write(&path, &text[..cut]).unwrap();
    let calls2 = Calls::default();
    let mut p = hs071(&calls2, hs071_spec());
    let (history, records) = History::resume(&path, &p, provenance()).unwrap();
    p.set_replay(records);
    let mut rec = Recorder { history, stop_after: None };
    let again = sqp(&mut p, &options, &mut rec);
    rec.history.finish().unwrap();
    assert_eq!(again.x, reference.x);
    assert_eq!((again.n_fev, again.n_gev), (reference.n_fev, reference.n_gev));
    assert!(calls2.values.get() + calls2.gradients.get() > 0, "the dropped line's evaluations are redone");
    assert!(calls2.values.get() + calls2.gradients.get() < reference.n_fev + reference.n_gev);
    assert_eq!(without_times(&std::fs::read_to_string(&path).unwrap()), without_times(&text), "same history again");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The history lines with their wall times removed (everything else is deterministic).
fn without_times(text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("time_s");
            v
        })
        .collect()
}

#[test]
fn resuming_a_finished_run_evaluates_nothing() {
    let dir = std::env::temp_dir().join(format!("anguilla-sqp-finished-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("history.jsonl");
    let calls = Calls::default();
    let mut p = hs071(&calls, hs071_spec());
    let mut rec = Recorder { history: History::create(&path, provenance()).unwrap(), stop_after: None };
    let done = sqp(&mut p, &SqpOptions::default(), &mut rec);
    rec.history.finish().unwrap();
    let calls2 = Calls::default();
    let mut p = hs071(&calls2, hs071_spec());
    let (history, records) = History::resume(&path, &p, provenance()).unwrap();
    p.set_replay(records);
    let mut rec = Recorder { history, stop_after: None };
    let again = sqp(&mut p, &SqpOptions::default(), &mut rec);
    rec.history.finish().unwrap();
    assert_eq!(calls2.values.get() + calls2.gradients.get(), 0);
    assert_eq!(again.x, done.x);
    assert_eq!(again.status, Status::Converged);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn graph_problem_with_a_vector_variable_scaling_and_a_vector_constraint() {
    // min Σ (x − c)²  s.t.  Σ x = 1 (scaled by 10),  x ≤ 0.4 elementwise (a vector constraint),
    // x ∈ [0, 1] with scaler 2 and adder −0.5. With c = (0.9, 0.2, −0.1) the solution, the
    // projection of c onto that set, is (0.4, 0.4, 0.2): two caps active.
    let mut g = Graph::new();
    let x = g.input_with("x", Array::vector(vec![0.5, 0.5, 0.5]));
    let c = g.constant(Array::vector(vec![0.9, 0.2, -0.1]));
    let d = anguilla_ops::sub(&mut g, x, c).unwrap();
    let d2 = anguilla_ops::square(&mut g, d).unwrap();
    let f = anguilla_ops::sum_all(&mut g, d2).unwrap();
    let s = anguilla_ops::sum_all(&mut g, x).unwrap();
    let cap = anguilla_ops::shift(&mut g, x, 0.0).unwrap();
    g.set_name(s, "total");
    g.set_name(cap, "cap");
    g.mark_design_variable(x, Bounds::new().lower(0.0).upper(1.0).scaler(2.0).adder(-0.5)).unwrap();
    g.mark_objective(f, 1.0, 0.0).unwrap();
    g.mark_constraint(s, Bounds::new().equals(1.0).scaler(10.0)).unwrap();
    g.mark_constraint(cap, Bounds::new().upper(0.4)).unwrap();
    let mut p = Problem::from_graph(&g).unwrap();
    assert_eq!((p.n(), p.m()), (3, 4));
    let r = sqp(&mut p, &SqpOptions::default(), &mut ());
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    for (a, b) in r.x.iter().zip([0.4, 0.4, 0.2]) {
        assert!((a - b).abs() < 1e-8, "{:?}", r.x);
    }
    let json = anguilla_solvers::variables_json(&p, &r.x);
    assert_eq!(json["x"].as_array().map(Vec::len), Some(3));
    let cons = anguilla_solvers::constraints_json(&p, &r.constraints);
    assert!(cons["total"].is_number() && cons["cap"].as_array().is_some_and(|a| a.len() == 3), "{cons}");
}

/// y solves y² = p (Newton, from y = 1): no real root for p < 0, where the solve fails with a
/// typed error. f = (y − 1)² + 2p pushes p down: from p = 1 the first full step (B = I) lands
/// at p = −1. The optimum is √p = 1/3, p = 1/9, f = 2/3.
fn implicit_root_graph() -> Graph {
    use anguilla_graph::{ImplicitOptions, LinearKind, implicit};
    use anguilla_solvers::{Newton, NewtonOptions, linear_solver};
    use std::sync::Arc;
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(1.0));
    let solver = Arc::new(Newton::new(NewtonOptions { max_iterations: 40, ..Default::default() }));
    let options = ImplicitOptions::new("root", solver, linear_solver(LinearKind::DenseLu));
    let y = implicit(
        &mut g,
        &[p],
        &[Array::scalar(1.0)],
        |s, y, q| {
            let y2 = anguilla_ops::square(s, y[0])?;
            anguilla_ops::sub(s, y2, q[0]).map(|r| vec![r])
        },
        options,
    )
    .unwrap()[0];
    let d = anguilla_ops::shift(&mut g, y, -1.0).unwrap();
    let d2 = anguilla_ops::square(&mut g, d).unwrap();
    let two_p = anguilla_graph::scale(&mut g, p, 2.0).unwrap();
    let f = anguilla_ops::add(&mut g, d2, two_p).unwrap();
    g.mark_design_variable(p, Bounds::new().lower(-2.0).upper(2.0)).unwrap();
    g.mark_objective(f, 1.0, 0.0).unwrap();
    g
}

#[test]
fn implicit_solve_failing_in_part_of_the_domain() {
    let g = implicit_root_graph();
    let mut p = Problem::from_graph(&g).unwrap();
    let mut solve_failures = 0;
    let mut obs = |_: &Problem, it: &Iteration| {
        solve_failures += it
            .evaluations
            .iter()
            .filter(|e| matches!(&e.outcome, anguilla_solvers::Outcome::Failed(err) if err.solve_failure().is_some()))
            .count();
        Control::Continue
    };
    let r = sqp(&mut p, &SqpOptions::default(), &mut obs);
    assert!(solve_failures >= 1, "the first trial point has no root");
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.x[0] - 1.0 / 9.0).abs() < 1e-6 && (r.f - 2.0 / 3.0).abs() < 1e-9, "{:?} {}", r.x, r.f);
}

#[test]
fn resumed_implicit_run_without_warm_starts_ends_bitwise_where_the_uninterrupted_one_does() {
    let g = implicit_root_graph();
    let options = SqpOptions::default();
    let mut p = Problem::from_graph_without_warm_starts(&g).unwrap();
    let reference = sqp(&mut p, &options, &mut ());
    let dir = std::env::temp_dir().join(format!("anguilla-sqp-implicit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("history.jsonl");
    let mut p = Problem::from_graph_without_warm_starts(&g).unwrap();
    let mut rec = Recorder { history: History::create(&path, provenance()).unwrap(), stop_after: Some(4) };
    sqp(&mut p, &options, &mut rec);
    rec.history.finish().unwrap();
    let mut p = Problem::from_graph_without_warm_starts(&g).unwrap();
    let (history, records) = History::resume(&path, &p, provenance()).unwrap();
    p.set_replay(records);
    let mut rec = Recorder { history, stop_after: None };
    let resumed = sqp(&mut p, &options, &mut rec);
    rec.history.finish().unwrap();
    assert!(!p.replay_diverged());
    assert_eq!(resumed.x, reference.x);
    assert_eq!((resumed.n_fev, resumed.n_gev), (reference.n_fev, reference.n_gev));
    std::fs::remove_dir_all(&dir).unwrap();
}
