//! Newton on hand-written systems: convergence, globalization, bounds, typed failures, the log,
//! and the 2-D Bratu problem with sparse LU and Cholesky.

mod common;

use anguilla_graph::{EvalError, FailureReason, IterationLog, LinearKind, NonlinearSolver, SolveContext};
use anguilla_solvers::{BoundEnforcement, LineSearch, Newton, NewtonOptions};
use common::bratu::Bratu;
use common::{DenseSystem, collect_log, scalar};

fn quiet() -> SolveContext<'static> {
    SolveContext::quiet(false)
}

/// y³ + x·y − p = 0 with x = 2, p = 3: the root is y = 1.
#[test]
fn cubic_converges_quadratically() {
    let (x, p) = (2.0, 3.0);
    let mut system = scalar("cubic", move |y| Ok(y * y * y + x * y - p), move |y| 3.0 * y * y + x);
    let mut y = [3.0];
    let report = Newton::default().solve(&mut system, &mut y, &mut quiet()).unwrap();
    // |R| <= 1e-10 |R0| = 3e-9 and dR/dy = 5 at the root.
    assert!((y[0] - 1.0).abs() < 1e-9, "y = {}", y[0]);
    assert!(report.residual_norm <= 1e-10 * report.residual_history[0]);
    assert_eq!(report.residual_history.len(), report.iterations + 1);
    // Quadratic convergence: once close, each residual is below the square of the previous.
    let h = &report.residual_history;
    let last = h.len() - 1;
    assert!(h[last] <= 10.0 * h[last - 1] * h[last - 1], "history {h:?}");
    // One factorization per iteration plus the one at the solution for the adjoint.
    assert_eq!(report.factorizations, report.iterations + 1);
    assert_eq!(system.full_factorizations, report.factorizations);
    // The factorization the system keeps (for the adjoint) is the one at the solution.
    assert_eq!(system.factored_at.as_deref(), Some(&y[..]));
}

#[test]
fn tight_mode_converges_to_1e13_relative() {
    let (x, p) = (2.0, 3.0);
    let mut system = scalar("cubic", move |y| Ok(y * y * y + x * y - p), move |y| 3.0 * y * y + x);
    let options = NewtonOptions { rtol: 1e-4, atol: 1e-4, ..Default::default() };
    let mut y = [3.0];
    let loose = Newton::new(options.clone()).solve(&mut system, &mut y, &mut quiet()).unwrap();
    let mut y_tight = [3.0];
    let tight = Newton::new(options).solve(&mut system, &mut y_tight, &mut SolveContext::quiet(true)).unwrap();
    assert!(loose.residual_norm > 1e-13 * loose.residual_history[0], "loose solve already tight");
    assert!(tight.residual_norm <= 1e-13 * tight.residual_history[0], "{tight:?}");
    assert!(tight.iterations > loose.iterations);
}

#[test]
fn already_converged_start_takes_no_step_but_factorizes_for_the_adjoint() {
    let mut system = scalar("linear", |y| Ok(2.0 * y - 4.0), |_| 2.0);
    let mut y = [2.0];
    let report = Newton::default().solve(&mut system, &mut y, &mut quiet()).unwrap();
    assert_eq!((report.iterations, report.factorizations), (0, 1));
    assert_eq!(system.full_factorizations, 1);
    let off = NewtonOptions { factor_at_solution: false, ..Default::default() };
    let report = Newton::new(off).solve(&mut system, &mut y, &mut quiet()).unwrap();
    assert_eq!(report.factorizations, 0);
}

fn arctan_system() -> DenseSystem {
    // arctan(y) = 1: root tan(1) ≈ 1.5574.
    scalar("arctan", |y| Ok(y.atan() - 1.0), |y| 1.0 / (1.0 + y * y))
}

#[test]
fn arctan_from_far_diverges_undamped_and_converges_with_line_search() {
    let undamped = NewtonOptions { line_search: LineSearch::None, max_iterations: 8, ..Default::default() };
    let mut y = [10.0];
    let failure = Newton::new(undamped).solve(&mut arctan_system(), &mut y, &mut quiet()).unwrap_err();
    // Full steps overshoot ever farther: |y| grows without bound and |R| never decreases.
    assert!(y[0].abs() > 1e10 || !y[0].is_finite(), "y = {}", y[0]);
    let h = &failure.residual_history;
    assert!(h.iter().skip(1).all(|&r| r > h[0]), "history {h:?}");

    let mut log: Vec<IterationLog> = Vec::new();
    let mut y = [10.0];
    let report = {
        let mut sink = collect_log(&mut log);
        let mut ctx = SolveContext { tight: false, log: Some(&mut sink), reference_norm: None, relaxed_rtol: None };
        Newton::default().solve(&mut arctan_system(), &mut y, &mut ctx).unwrap()
    };
    assert!((y[0] - 1f64.tan()).abs() < 1e-10, "y = {}", y[0]);
    // The first step is damped; the last ones are full Newton steps.
    assert!(log[1].step_length < 1.0, "{log:?}");
    assert_eq!(log.last().unwrap().step_length, 1.0);
    assert_eq!(log.len(), report.iterations + 1);
    assert_eq!(log[0].iteration, 0);
    assert_eq!(log[0].label, "arctan");
    assert_eq!(log.iter().map(|l| l.residual_norm).collect::<Vec<_>>(), report.residual_history);
}

#[test]
fn failed_trial_evaluation_shortens_the_step() {
    // ln(y) = 1 from y = 10: the full step lands at y < 0, outside the domain.
    let mut system = scalar(
        "log",
        |y| if y > 0.0 { Ok(y.ln() - 1.0) } else { Err(EvalError::domain(format!("log of {y}"))) },
        |y| 1.0 / y,
    );
    let mut log = Vec::new();
    let mut y = [10.0];
    {
        let mut sink = collect_log(&mut log);
        let mut ctx = SolveContext { tight: false, log: Some(&mut sink), reference_norm: None, relaxed_rtol: None };
        Newton::default().solve(&mut system, &mut y, &mut ctx).unwrap();
    }
    assert!((y[0] - 1f64.exp()).abs() < 1e-10);
    assert_eq!(log[1].step_length, 0.5);
    assert!(system.trace.iter().any(|t| t[0] < 0.0), "the full step was not tried");
}

#[test]
fn singular_jacobian_is_a_typed_failure() {
    // Two copies of the same equation: dR/dy = [[1, 1], [2, 2]] everywhere.
    let mut system = DenseSystem::new(
        "twice",
        2,
        |y, r| {
            r[0] = y[0] + y[1] - 1.0;
            r[1] = 2.0 * (y[0] + y[1] - 1.0);
            Ok(())
        },
        |_, j| j.copy_from_slice(&[1.0, 2.0, 1.0, 2.0]),
    );
    let mut y = [0.0, 0.0];
    let failure = Newton::default().solve(&mut system, &mut y, &mut quiet()).unwrap_err();
    assert_eq!(failure.reason, FailureReason::SingularJacobian);
    assert_eq!(failure.operation, "twice");
    assert_eq!(failure.iterations, 0);
    assert_eq!(failure.residual_history, vec![5f64.sqrt()]);
    assert_eq!(failure.worst_entries, vec![(1, -2.0), (0, -1.0)]);
    assert!(failure.detail.contains("pivot 1 is 0"), "{}", failure.detail);
    let text = failure.to_string();
    assert!(text.starts_with("twice: singular Jacobian after 0 iterations"), "{text}");
    assert_eq!(y, [0.0, 0.0]);
}

#[test]
fn iteration_limit_is_not_converged_with_history_and_worst_entries() {
    // y⁵ = 0 converges only linearly (each Newton step multiplies y by 4/5).
    let mut system = DenseSystem::new(
        "quintic",
        2,
        |y, r| {
            r[0] = y[0].powi(5);
            r[1] = y[1] - 0.5;
            Ok(())
        },
        |y, j| j.copy_from_slice(&[5.0 * y[0].powi(4), 0.0, 0.0, 1.0]),
    );
    let mut y = [1.0, 0.0];
    let options = NewtonOptions { max_iterations: 5, ..Default::default() };
    let failure = Newton::new(options).solve(&mut system, &mut y, &mut quiet()).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert_eq!(failure.iterations, 5);
    assert_eq!(failure.residual_history.len(), 6);
    assert!(failure.residual_history.windows(2).all(|w| w[1] < w[0]));
    let expected = 0.8f64.powi(25);
    assert_eq!(failure.worst_entries.len(), 2);
    assert_eq!(failure.worst_entries[0].0, 0);
    assert!((failure.worst_entries[0].1 - expected).abs() < 1e-12, "{:?}", failure.worst_entries);
    assert_eq!(failure.worst_entries[1], (1, 0.0));
    assert!((y[0] - 0.8f64.powi(5)).abs() < 1e-12);
    let text = failure.to_string();
    assert!(text.starts_with("quintic: did not converge after 5 iterations (|R| 1.118e0 -> "), "{text}");
}

#[test]
fn residual_failing_at_every_trial_is_non_finite_residual() {
    // The residual is defined only at the start: every trial fails.
    let mut system = scalar(
        "cliff",
        |y| if y == 1.0 { Ok(1.0) } else { Err(EvalError::non_finite(format!("element inverted at y = {y}"))) },
        |_| 1.0,
    );
    let mut y = [1.0];
    let failure = Newton::default().solve(&mut system, &mut y, &mut quiet()).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NonFiniteResidual);
    assert_eq!(failure.iterations, 0);
    assert_eq!(failure.worst_entries, vec![(0, 1.0)]);
    assert!(failure.detail.contains("element inverted"), "{}", failure.detail);
    assert_eq!(y, [1.0]);

    let mut start_fails = scalar("nan", |_| Ok(f64::NAN), |_| 1.0);
    let failure = Newton::default().solve(&mut start_fails, &mut [0.0], &mut quiet()).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NonFiniteResidual);
    assert!(failure.detail.contains("starting point: R[0] = NaN"), "{}", failure.detail);
}

fn square_minus_four() -> DenseSystem {
    scalar("square", |y| Ok(y * y - 4.0), |y| 2.0 * y)
}

#[test]
fn bounds_keep_iterates_inside() {
    for mode in [BoundEnforcement::Project, BoundEnforcement::Shorten] {
        let mut system = square_minus_four().with_bounds(None, Some(vec![3.0]));
        let mut y = [0.5];
        let options = NewtonOptions { bounds: mode, ..Default::default() };
        Newton::new(options).solve(&mut system, &mut y, &mut quiet()).unwrap();
        assert!((y[0] - 2.0).abs() < 1e-9);
        assert!(system.trace.iter().all(|t| t[0] <= 3.0), "{mode:?}: {:?}", system.trace);
        // Unbounded, the first full step goes to 4.25.
        let mut free = square_minus_four();
        Newton::default().solve(&mut free, &mut [0.5], &mut quiet()).unwrap();
        assert!(free.trace.iter().any(|t| t[0] > 3.0));
    }
}

#[test]
fn start_outside_the_bounds_is_clipped() {
    let mut system = square_minus_four().with_bounds(Some(vec![1.0]), Some(vec![3.0]));
    let mut y = [5.0];
    Newton::default().solve(&mut system, &mut y, &mut quiet()).unwrap();
    assert_eq!(system.trace[0], vec![3.0]);
    assert!((y[0] - 2.0).abs() < 1e-9);
}

#[test]
fn step_blocked_by_bounds_is_line_search_failed() {
    // y + 1 = 0 with y >= 1: the root is outside and the step points out of the bounds.
    let mut system = scalar("shifted", |y| Ok(y + 1.0), |_| 1.0).with_bounds(Some(vec![1.0]), None);
    let mut y = [1.0];
    let failure = Newton::default().solve(&mut system, &mut y, &mut quiet()).unwrap_err();
    assert_eq!(failure.reason, FailureReason::LineSearchFailed);
    assert_eq!(failure.iterations, 0);
    assert!(failure.detail.contains("blocked by the bounds"), "{}", failure.detail);
    assert_eq!(failure.worst_entries, vec![(0, 2.0)]);
}

#[test]
fn impossible_bounds_are_reported() {
    let mut system = square_minus_four().with_bounds(Some(vec![3.0]), Some(vec![1.0]));
    let failure = Newton::default().solve(&mut system, &mut [2.0], &mut quiet()).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert_eq!(failure.detail, "impossible bounds for y[0]: lower 3 > upper 1");
}

#[test]
fn max_step_caps_the_step() {
    let options = NewtonOptions { max_step: Some(0.25), ..Default::default() };
    let mut system = square_minus_four();
    let mut y = [0.5];
    Newton::new(options).solve(&mut system, &mut y, &mut quiet()).unwrap();
    assert!((y[0] - 2.0).abs() < 1e-9);
    assert!(system.trace.windows(2).all(|w| (w[1][0] - w[0][0]).abs() <= 0.25 + 1e-15));
}

#[test]
fn options_round_trip_through_json_and_are_validated() {
    let options = NewtonOptions { max_iterations: 30, bounds: BoundEnforcement::Shorten, ..Default::default() };
    let json = serde_json::to_string(&options).unwrap();
    assert!(json.contains("\"bounds\":\"shorten\""), "{json}");
    assert_eq!(serde_json::from_str::<NewtonOptions>(&json).unwrap(), options);
    let partial: NewtonOptions = serde_json::from_str(r#"{"rtol": 1e-6}"#).unwrap();
    assert_eq!(partial, NewtonOptions { rtol: 1e-6, ..Default::default() });
    assert!(serde_json::from_str::<NewtonOptions>(r#"{"rtl": 1e-6}"#).is_err());
    let bad = NewtonOptions { backtrack_factor: 1.5, ..Default::default() };
    assert_eq!(bad.validate(), Err("backtrack_factor must be in (0, 1), found 1.5".to_string()));
}

#[test]
#[should_panic(expected = "newton: invalid options: min_step must be in (0, 1], found 0")]
fn invalid_options_panic_at_construction() {
    Newton::new(NewtonOptions { min_step: 0.0, ..Default::default() });
}

fn solve_bratu(m: usize, lambda: f64, kind: LinearKind) -> (Vec<f64>, anguilla_graph::SolveReport) {
    let mut system = Bratu::new(m, lambda, kind);
    let mut u = vec![0.0; m * m];
    let report = Newton::default().solve(&mut system, &mut u, &mut quiet()).unwrap();
    assert_eq!(system.factorization.n_factorizations(), report.factorizations);
    (u, report)
}

#[test]
fn bratu_10k_unknowns_with_sparse_lu_and_cholesky() {
    let m = 100;
    let (u_lu, lu) = solve_bratu(m, 6.0, LinearKind::SparseLu);
    let (u_llt, llt) = solve_bratu(m, 6.0, LinearKind::SparseLlt);
    assert!(lu.iterations <= 8 && llt.iterations == lu.iterations, "{lu:?} {llt:?}");
    assert!(lu.residual_norm <= 1e-10 * lu.residual_history[0]);
    let diff = u_lu.iter().zip(&u_llt).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(diff < 1e-12, "LU and LLT differ by {diff}");
    // The solution is symmetric about both diagonals and peaks at the centre; for λ = 6 on
    // the lower branch the peak is about 0.80 (it reaches 1.39 at the turning point 6.808).
    let at = |i: usize, j: usize| u_lu[i + m * j];
    assert!((at(10, 30) - at(30, 10)).abs() < 1e-12);
    let peak = u_lu.iter().cloned().fold(f64::MIN, f64::max);
    assert_eq!(peak, at(49, 49).max(at(50, 50)));
    assert!((peak - 0.797).abs() < 0.01, "peak {peak}");
}

#[test]
fn bratu_beyond_the_turning_point_fails_with_a_typed_error() {
    // No solution exists for λ > 6.808: Newton must fail, not return a state.
    let m = 12;
    let mut system = Bratu::new(m, 8.0, LinearKind::SparseLu);
    let mut u = vec![0.0; m * m];
    let options = NewtonOptions { max_iterations: 40, ..Default::default() };
    let failure = Newton::new(options).solve(&mut system, &mut u, &mut quiet()).unwrap_err();
    assert!(
        matches!(
            failure.reason,
            FailureReason::NotConverged | FailureReason::LineSearchFailed | FailureReason::SingularJacobian
        ),
        "{failure}"
    );
    assert_eq!(failure.residual_history.len(), failure.iterations + 1);
    assert_eq!(failure.worst_entries.len(), 5);
    let min_norm = failure.residual_history.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(min_norm > 1.0, "|R| got down to {min_norm}");
}

#[test]
#[ignore = "large: run with --release -- --ignored"]
fn bratu_320_squared_with_cholesky() {
    let (_, report) = solve_bratu(320, 6.0, LinearKind::SparseLlt);
    assert!(report.residual_norm <= 1e-10 * report.residual_history[0]);
}

#[test]
fn a_relaxed_tolerance_stops_newton_early_except_in_tight_mode() {
    let own = Newton::default();
    let solve = |relaxed: Option<f64>, tight: bool| {
        let mut y = [1.0];
        let mut ctx = SolveContext { tight, log: None, reference_norm: None, relaxed_rtol: relaxed };
        let report = own.solve(&mut arctan_system(), &mut y, &mut ctx).unwrap();
        (report.iterations, report.residual_norm / report.residual_history[0])
    };
    let (full_its, full_rel) = solve(None, false);
    let (relaxed_its, relaxed_rel) = solve(Some(1e-3), false);
    assert!(full_rel <= 1e-9, "{full_rel:e}"); // atol 1e-10 against |R0| = 0.21
    // Stopped at the looser target, above the solver's own, in fewer iterations.
    assert!(relaxed_rel <= 1e-3 && relaxed_rel > 1e-9, "{relaxed_rel:e}");
    assert!(relaxed_its < full_its, "{relaxed_its} vs {full_its}");
    // A relaxed tolerance tighter than the solver's own changes nothing, nor does one in tight mode.
    assert_eq!(solve(Some(1e-14), false), (full_its, full_rel));
    assert_eq!(solve(Some(1e-3), true), solve(None, true));
}
