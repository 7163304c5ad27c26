//! Times the linear algebra of Newton on the 2-D Bratu problem `Δu + λeᵘ = 0` at 320² unknowns:
//! symbolic analysis, numeric factorization and solves for sparse LU and sparse Cholesky (on
//! `−J`, which is SPD below the turning point), then whole Newton solves. Run in release mode:
//!
//! ```text
//! cargo run --release -p anguilla-solvers --example bratu_timing [m] [lambda]
//! ```

#[path = "../tests/common/bratu.rs"]
mod bratu;

use anguilla_graph::{LinearKind, LinearSolver, NonlinearSolver, SolveContext};
use anguilla_solvers::{FaerLinearSolver, Newton, NewtonOptions};
use bratu::Bratu;
use std::time::{Duration, Instant};

fn median(mut samples: Vec<Duration>) -> Duration {
    samples.sort();
    samples[samples.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    let mut args = std::env::args().skip(1);
    let m: usize = args.next().map(|a| a.parse().expect("m: interior points per side")).unwrap_or(320);
    let lambda: f64 = args.next().map(|a| a.parse().expect("lambda")).unwrap_or(6.0);
    let n = m * m;
    println!("Bratu {m} x {m} = {n} unknowns, lambda = {lambda}, release, Par::Seq");

    // Matrices at the converged state, so the timings are those of the last Newton iterations.
    let mut system = Bratu::new(m, lambda, LinearKind::SparseLlt);
    let mut u = vec![0.0; n];
    Newton::default().solve(&mut system, &mut u, &mut SolveContext::quiet(false)).expect("bratu converges");
    println!("nnz(J) = {}", system.pattern.nnz());
    println!();
    println!("{:<11} {:>12} {:>12} {:>10} {:>12}", "solver", "symbolic ms", "numeric ms", "solve ms", "solve^T ms");
    for kind in [LinearKind::SparseLu, LinearKind::SparseLlt] {
        let mut bratu = Bratu::new(m, lambda, kind);
        bratu.assemble(&u);
        let values = bratu.values().to_vec();
        let solver = FaerLinearSolver::new(kind);
        let symbolic = median(
            (0..3)
                .map(|_| {
                    let t = Instant::now();
                    let f = solver.analyze(&bratu.pattern).unwrap();
                    let d = t.elapsed();
                    drop(f);
                    d
                })
                .collect(),
        );
        let mut f = solver.analyze(&bratu.pattern).unwrap();
        f.factor(&values).unwrap();
        let numeric = median(
            (0..5)
                .map(|_| {
                    let t = Instant::now();
                    f.factor(&values).unwrap();
                    t.elapsed()
                })
                .collect(),
        );
        let mut rhs = vec![1.0; n];
        let solve = median(
            (0..11)
                .map(|_| {
                    rhs.fill(1.0);
                    let t = Instant::now();
                    f.solve_in_place(&mut rhs).unwrap();
                    t.elapsed()
                })
                .collect(),
        );
        let solve_t = median(
            (0..11)
                .map(|_| {
                    rhs.fill(1.0);
                    let t = Instant::now();
                    f.solve_transpose_in_place(&mut rhs).unwrap();
                    t.elapsed()
                })
                .collect(),
        );
        println!(
            "{:<11} {:>12.1} {:>12.1} {:>10.2} {:>12.2}",
            solver.name(),
            ms(symbolic),
            ms(numeric),
            ms(solve),
            ms(solve_t)
        );
    }
    println!();
    println!("Newton from u = 0 (atol = rtol = 1e-10):");
    for kind in [LinearKind::SparseLu, LinearKind::SparseLlt] {
        let mut system = Bratu::new(m, lambda, kind);
        let mut u = vec![0.0; n];
        let t = Instant::now();
        let report = Newton::new(NewtonOptions { verbose: true, ..Default::default() })
            .solve(&mut system, &mut u, &mut SolveContext::quiet(false))
            .unwrap();
        let name = FaerLinearSolver::new(kind).name();
        println!(
            "{name}: {} iterations, {} factorizations, |R| = {:.3e}, {:.0} ms in total (analysis included)",
            report.iterations,
            report.factorizations,
            report.residual_norm,
            ms(t.elapsed())
        );
    }
}
