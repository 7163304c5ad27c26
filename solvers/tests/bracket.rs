//! Bracketed search on independent scalar equations.

mod common;

use anguilla_graph::{FailureReason, NonlinearSolver, SolveContext};
use anguilla_solvers::{Bracket, BracketOptions, BracketedSearch, Newton};
use common::DenseSystem;

/// `R_i = y_i³ + x_i·y_i − p_i`, elementwise, with a diagonal Jacobian.
fn cubics(x: Vec<f64>, p: Vec<f64>) -> DenseSystem {
    let n = x.len();
    let (x2, p2) = (x.clone(), p.clone());
    DenseSystem::new(
        "cubics",
        n,
        move |y, r| {
            for i in 0..y.len() {
                r[i] = y[i].powi(3) + x[i] * y[i] - p[i];
            }
            Ok(())
        },
        move |y, j| {
            j.fill(0.0);
            for i in 0..y.len() {
                j[i * y.len() + i] = 3.0 * y[i] * y[i] + x2[i];
            }
            let _ = &p2;
        },
    )
}

fn uniform(lo: f64, hi: f64) -> BracketedSearch {
    BracketedSearch::new(BracketOptions { bracket: Bracket::Uniform { lo, hi }, ..Default::default() })
}

#[test]
fn matches_newton_on_independent_cubics() {
    let x = vec![2.0, 0.5, 1.0, 3.0, 0.1, 1.0];
    let p = vec![3.0, -4.0, 0.0, 50.0, 1e-3, 2.0];
    let mut y_newton = vec![0.5; 6];
    Newton::default().solve(&mut cubics(x.clone(), p.clone()), &mut y_newton, &mut SolveContext::quiet(true)).unwrap();
    let mut y = vec![0.5; 6];
    let report = uniform(-10.0, 10.0).solve(&mut cubics(x, p), &mut y, &mut SolveContext::quiet(false)).unwrap();
    // Each |R_i| <= 1e-10 |R0| / sqrt(6) ≈ 2e-9, and dR_i/dy_i >= 0.1: |y_i − y*_i| <= 2e-8.
    for (a, b) in y.iter().zip(&y_newton) {
        assert!((a - b).abs() < 2e-8, "{y:?} vs {y_newton:?}");
    }
    assert!(report.residual_norm <= 1e-10 * report.residual_history[0]);
    // Superlinear: far fewer iterations than the ~40 bisections for this accuracy.
    assert!(report.iterations <= 20, "{report:?}");
    assert_eq!(report.factorizations, 1);
}

#[test]
fn per_element_brackets_and_bounds_select_roots() {
    // y² − 1 has roots ±1; each element's bracket picks one.
    let system = || {
        DenseSystem::new(
            "square",
            2,
            |y, r| {
                for i in 0..2 {
                    r[i] = y[i] * y[i] - 1.0;
                }
                Ok(())
            },
            |y, j| j.copy_from_slice(&[2.0 * y[0], 0.0, 0.0, 2.0 * y[1]]),
        )
    };
    let per = BracketedSearch::new(BracketOptions {
        bracket: Bracket::PerElement { lo: vec![0.0, -3.0], hi: vec![3.0, 0.0] },
        ..Default::default()
    });
    let mut y = vec![0.0, 0.0];
    per.solve(&mut system(), &mut y, &mut SolveContext::quiet(false)).unwrap();
    assert!((y[0] - 1.0).abs() < 1e-9 && (y[1] + 1.0).abs() < 1e-9, "{y:?}");

    let mut bounded = system().with_bounds(Some(vec![-2.0, 0.5]), Some(vec![-0.5, 2.0]));
    let mut y = vec![0.0, 0.0];
    BracketedSearch::default().solve(&mut bounded, &mut y, &mut SolveContext::quiet(false)).unwrap();
    assert!((y[0] + 1.0).abs() < 1e-9 && (y[1] - 1.0).abs() < 1e-9, "{y:?}");
}

#[test]
fn bracket_without_sign_change_is_a_clear_error() {
    let mut system = cubics(vec![1.0, 1.0, 1.0], vec![1.0, 100.0, 0.5]);
    let failure = uniform(0.0, 2.0).solve(&mut system, &mut [1.0; 3], &mut SolveContext::quiet(false)).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert_eq!(failure.iterations, 0);
    assert_eq!(
        failure.detail,
        "1 of 3 brackets have no sign change of the residual, so they may hold no root: \
         y[1] in [0, 2]: R = -1.000e2 and -9.000e1"
    );
    assert_eq!(failure.worst_entries[0], (1, -98.0));
}

#[test]
fn unbounded_system_needs_explicit_brackets() {
    let failure = BracketedSearch::default()
        .solve(&mut cubics(vec![1.0], vec![1.0]), &mut [0.0], &mut SolveContext::quiet(false))
        .unwrap_err();
    assert!(failure.detail.contains("does not have lower and upper bounds"), "{}", failure.detail);
}

#[test]
fn dependent_equations_are_detected() {
    // R_1 depends on y_0: once y_1 is fixed, moving y_0 changes R_1.
    let mut system = DenseSystem::new(
        "coupled",
        2,
        |y, r| {
            r[0] = y[0] - 0.3;
            r[1] = y[1] - 0.5 + 0.1 * y[0];
            Ok(())
        },
        |_, j| j.copy_from_slice(&[1.0, 0.1, 0.0, 1.0]),
    );
    // y_1 starts at its root for y_0 = 0.
    let failure = uniform(-1.0, 1.0).solve(&mut system, &mut [0.0, 0.5], &mut SolveContext::quiet(false)).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert!(failure.detail.contains("R[1] changed from 0.000000e0"), "{}", failure.detail);
    assert!(failure.detail.contains("not independent"), "{}", failure.detail);
}

#[test]
fn sign_change_without_root_is_reported_as_a_discontinuity() {
    let mut system = DenseSystem::new(
        "step",
        1,
        |y, r| {
            r[0] = if y[0] < 0.3 { -1.0 } else { 1.0 };
            Ok(())
        },
        |_, j| j[0] = 1.0,
    );
    let options = BracketOptions {
        bracket: Bracket::Uniform { lo: 0.0, hi: 1.0 },
        factor_at_solution: false,
        ..Default::default()
    };
    let failure =
        BracketedSearch::new(options).solve(&mut system, &mut [0.9], &mut SolveContext::quiet(false)).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert!(failure.detail.contains("a discontinuity"), "{}", failure.detail);
    assert!(failure.iterations < 100, "{}", failure.iterations);
}

#[test]
fn tight_bracketing_reaches_1e13_relative() {
    let mut y = vec![0.0; 3];
    let report = uniform(-5.0, 5.0)
        .solve(&mut cubics(vec![1.0, 2.0, 3.0], vec![1.0, 2.0, 3.0]), &mut y, &mut SolveContext::quiet(true))
        .unwrap();
    assert!(report.residual_norm <= 1e-13 * report.residual_history[0], "{report:?}");
}

#[test]
fn roots_at_bracket_ends_are_taken() {
    let mut system = DenseSystem::new(
        "ends",
        3,
        |y, r| {
            r[0] = y[0] - 1.0;
            r[1] = y[1] * y[1] - 4.0;
            r[2] = 3.0 - y[2];
            Ok(())
        },
        |_, j| j.fill(0.0),
    );
    let options = BracketOptions {
        bracket: Bracket::Uniform { lo: 1.0, hi: 3.0 },
        factor_at_solution: false,
        ..Default::default()
    };
    let mut y = vec![2.5; 3];
    let report = BracketedSearch::new(options).solve(&mut system, &mut y, &mut SolveContext::quiet(false)).unwrap();
    assert_eq!((y[0], y[2]), (1.0, 3.0));
    assert!((y[1] - 2.0).abs() < 1e-9, "{y:?}");
    // The last evaluation is at the returned state.
    assert_eq!(system.trace.last().unwrap(), &y);
    assert!(report.residual_norm < 1e-9);
}
