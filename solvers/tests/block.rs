//! Gauss–Seidel and Jacobi on a coupled two-block system, against Newton.

mod common;

use anguilla_graph::{FailureReason, NonlinearSolver, SolveContext};
use anguilla_solvers::{BlockOptions, GaussSeidel, Jacobi, Newton};
use common::DenseSystem;

/// Unknowns `a` (2, block 0) and `b` (3, block 1):
/// `R_a[i] = 3a_i + 0.2a_i³ + 0.5 sin(b_i) − 1`,
/// `R_b[j] = 4b_j + 0.1b_j³ + 0.3 b_{j+1 mod 3} − 0.5 cos(a_{j mod 2}) − 2`.
fn coupled(scale: f64) -> DenseSystem {
    DenseSystem::new(
        "coupled",
        5,
        move |y, r| {
            let (a, b) = (&y[..2], &y[2..]);
            for i in 0..2 {
                r[i] = 3.0 * a[i] + 0.2 * a[i].powi(3) + scale * 0.5 * b[i].sin() - 1.0;
            }
            for j in 0..3 {
                r[2 + j] = 4.0 * b[j] + 0.1 * b[j].powi(3) + 0.3 * b[(j + 1) % 3] - scale * 0.5 * a[j % 2].cos() - 2.0;
            }
            Ok(())
        },
        move |y, jac| {
            jac.fill(0.0);
            let at = |row: usize, col: usize| row + 5 * col;
            let (a, b) = (&y[..2], &y[2..]);
            for i in 0..2 {
                jac[at(i, i)] = 3.0 + 0.6 * a[i] * a[i];
                jac[at(i, 2 + i)] = scale * 0.5 * b[i].cos();
            }
            for j in 0..3 {
                jac[at(2 + j, 2 + j)] = 4.0 + 0.3 * b[j] * b[j];
                jac[at(2 + j, 2 + (j + 1) % 3)] = 0.3;
                jac[at(2 + j, j % 2)] = scale * 0.5 * a[j % 2].sin();
            }
        },
    )
    .with_blocks(vec![0..2, 2..5])
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn gauss_seidel_jacobi_and_newton_agree() {
    let ctx = || SolveContext::quiet(false);
    let mut y_newton = [0.0; 5];
    Newton::default().solve(&mut coupled(1.0), &mut y_newton, &mut ctx()).unwrap();

    let mut gs_system = coupled(1.0);
    let mut y_gs = [0.0; 5];
    let gs = GaussSeidel::default().solve(&mut gs_system, &mut y_gs, &mut ctx()).unwrap();
    let mut y_jacobi = [0.0; 5];
    let jacobi = Jacobi::default().solve(&mut coupled(1.0), &mut y_jacobi, &mut ctx()).unwrap();
    let aitken = GaussSeidel::new(BlockOptions { aitken: true, ..Default::default() });
    let mut y_aitken = [0.0; 5];
    let relaxed = aitken.solve(&mut coupled(1.0), &mut y_aitken, &mut ctx()).unwrap();

    for (name, y) in [("gauss_seidel", &y_gs), ("jacobi", &y_jacobi), ("aitken", &y_aitken)] {
        let d = max_diff(y, &y_newton);
        assert!(d < 1e-9, "{name} differs from Newton by {d}: {y:?} vs {y_newton:?}");
    }
    // Gauss–Seidel uses newer values, so it needs no more sweeps than Jacobi.
    assert!(gs.iterations <= jacobi.iterations, "gs {} jacobi {}", gs.iterations, jacobi.iterations);
    assert!(gs.iterations >= 2 && relaxed.iterations >= 2);
    for report in [&gs, &jacobi, &relaxed] {
        assert_eq!(report.residual_history.len(), report.iterations + 1);
        assert!(report.residual_norm <= 1e-10 * report.residual_history[0]);
    }
    // Block factorizations plus one full factorization at the solution for the adjoint.
    assert_eq!(gs_system.full_factorizations, 1);
    assert_eq!(gs_system.factored_at.as_deref(), Some(&y_gs[..]));
    assert_eq!(gs.factorizations, gs_system.block_factorizations + 1);
}

#[test]
fn sweep_limit_is_not_converged() {
    let options = BlockOptions { max_iterations: 2, ..Default::default() };
    let failure =
        Jacobi::new(options).solve(&mut coupled(1.0), &mut [0.0; 5], &mut SolveContext::quiet(false)).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert_eq!((failure.iterations, failure.residual_history.len()), (2, 3));
    assert_eq!(failure.worst_entries.len(), 5);
    assert!(failure.detail.starts_with("sweep limit reached; the target is |R| <= "), "{}", failure.detail);
}

#[test]
fn tight_block_solve_reaches_1e13_relative() {
    let options = BlockOptions { rtol: 1e-6, ..Default::default() };
    let mut y = [0.0; 5];
    let report = GaussSeidel::new(options).solve(&mut coupled(1.0), &mut y, &mut SolveContext::quiet(true)).unwrap();
    assert!(report.residual_norm <= 1e-13 * report.residual_history[0], "{report:?}");
}

#[test]
fn singular_diagonal_block_names_the_block() {
    // Block 1 (b) enters its own residual only through a·b: with a = 0 its diagonal block is 0.
    let mut system = DenseSystem::new(
        "degenerate",
        2,
        |y, r| {
            r[0] = y[0] - 1.0 + y[1];
            r[1] = y[0] * y[1] - 1.0;
            Ok(())
        },
        |y, j| j.copy_from_slice(&[1.0, y[1], 1.0, y[0]]),
    )
    .with_blocks(vec![0..1, 1..2]);
    let failure = Jacobi::default().solve(&mut system, &mut [0.0, 0.0], &mut SolveContext::quiet(false)).unwrap_err();
    assert_eq!(failure.reason, FailureReason::SingularJacobian);
    assert!(failure.detail.contains("diagonal block 1 (unknowns 1..2)"), "{}", failure.detail);
    assert_eq!(failure.iterations, 0);
}

#[test]
fn blocks_that_do_not_partition_are_rejected() {
    let mut system = coupled(1.0).with_blocks(vec![0..2, 3..5]);
    let failure =
        GaussSeidel::default().solve(&mut system, &mut [0.0; 5], &mut SolveContext::quiet(false)).unwrap_err();
    assert_eq!(failure.reason, FailureReason::NotConverged);
    assert!(failure.detail.contains("do not partition the 5 unknowns"), "{}", failure.detail);
}
