//! B3 of BENCHMARKS.md: the cost of an implicit operation's adjoint against one Newton
//! iteration, and the reuse of the solve's factorization — the 2-D Bratu problem
//! `−Δu = λeᵘ` on the unit square with `u = 0` on the boundary.
//!
//! The residual is built from graph operations: `R(u, λ) = A·u − λ·eᵘ` with `A = −Δ_h` the
//! five-point matrix on an `n × n` interior grid (a constant `sparse_mat_vec`), `h = 1/(n+1)`,
//! unknown `k = i + n·j` at `(x, y) = ((i+1)h, (j+1)h)`. Written with this sign, `∂R/∂u =
//! A − λ·diag(eᵘ)` is symmetric positive definite on the lower solution branch (below the
//! turning point λ* ≈ 6.808), so Newton's systems and the adjoint are solved by a sparse
//! Cholesky (faer LLT); the adjoint `(∂R/∂u)ᵀψ = ∂J/∂u` is a plain solve with the same factor.

use crate::error::ModelError;
use anguilla_graph::{
    Array, Graph, GraphError, ImplicitOptions, JacobianProgram, LinearKind, Mode, Program, VarId, detect_sparsity,
    implicit,
};
use anguilla_ops::{SparseMatrix, exp, mean_all, mul, sparse_mat_vec, sub};
use anguilla_solvers::{implicit_options, linear_solver};
use serde::Serialize;
use std::time::{Duration, Instant};

/// Options of the B3 workload.
#[derive(Clone, Debug, PartialEq)]
pub struct B3Options {
    /// Interior grid points per side (`n² ≥ 10⁵` for the benchmark: default 320).
    pub n: usize,
    /// The load parameter λ (dimensionless; default 6, below the turning point ≈ 6.808).
    pub lambda: f64,
    /// Timed cold solves, each followed by a timed adjoint (default 5); times are medians.
    pub repetitions: usize,
    /// Step of the central difference `(J(λ + h) − J(λ − h))/2h` that checks `dJ/dλ`.
    pub fd_step: f64,
}

impl Default for B3Options {
    fn default() -> Self {
        B3Options { n: 320, lambda: 6.0, repetitions: 5, fd_step: 1e-3 }
    }
}

/// The B3 graph: input `λ`, the implicit state `u` and the output `J = mean(u)`.
#[derive(Clone, Debug)]
pub struct B3Graph {
    /// The graph.
    pub graph: Graph,
    /// The load parameter (scalar input).
    pub lambda: VarId,
    /// The converged states, shape `(n²,)`.
    pub u: VarId,
    /// `J = mean(u)` (scalar).
    pub j: VarId,
    /// Structural nonzeros of `∂R/∂u` detected from the residual's operations.
    pub jacobian_nnz: usize,
}

/// `A = −Δ_h`, the five-point matrix `(4uₖ − Σ neighbours)/h²` on an `n × n` interior grid.
pub fn negative_laplacian(n: usize) -> Result<SparseMatrix, GraphError> {
    let inv_h2 = ((n + 1) as f64).powi(2);
    let mut t = Vec::with_capacity(5 * n * n);
    for j in 0..n {
        for i in 0..n {
            let k = i + n * j;
            if j > 0 {
                t.push((k, k - n, -inv_h2));
            }
            if i > 0 {
                t.push((k, k - 1, -inv_h2));
            }
            t.push((k, k, 4.0 * inv_h2));
            if i + 1 < n {
                t.push((k, k + 1, -inv_h2));
            }
            if j + 1 < n {
                t.push((k, k + n, -inv_h2));
            }
        }
    }
    SparseMatrix::from_triplets(n * n, n * n, &t)
}

/// The Bratu residual `A·u − λ·eᵘ` in graph operations.
fn residual(s: &mut Graph, a: &SparseMatrix, u: VarId, lambda: VarId) -> Result<VarId, GraphError> {
    let au = sparse_mat_vec(s, a, u)?;
    let eu = exp(s, u)?;
    let source = mul(s, lambda, eu)?;
    sub(s, au, source)
}

/// The implicit-operation options B3 uses: Newton (default options: Armijo line search,
/// `atol = rtol = 1e-10`) with a sparse Cholesky of the SPD `∂R/∂u`.
pub fn b3_implicit_options() -> ImplicitOptions {
    ImplicitOptions { linear: linear_solver(LinearKind::SparseLlt), ..implicit_options("bratu2d") }
}

/// Builds the B3 graph on an `n × n` grid, solved from `u = 0` with `options`.
///
/// # Errors
/// [`ModelError::InvalidOption`] for `n = 0`; graph errors from the builders otherwise.
pub fn build_b3(n: usize, lambda: f64, options: ImplicitOptions) -> Result<B3Graph, ModelError> {
    if n == 0 {
        return Err(ModelError::InvalidOption {
            option: "--size".into(),
            message: "B3 needs at least one interior grid point per side, got 0".into(),
        });
    }
    let a = negative_laplacian(n)?;
    let mut check = Graph::new();
    let (u, l) = (check.input("u", [n * n]), check.input("lambda", []));
    let r = residual(&mut check, &a, u, l)?;
    let jacobian_nnz = detect_sparsity(&check, &[r], &[u])?.nnz();

    let mut g = Graph::new();
    let lambda = g.input_with("lambda", Array::scalar(lambda));
    let u = implicit(
        &mut g,
        &[lambda],
        &[Array::zeros([n * n])],
        |s, u, p| Ok(vec![residual(s, &a, u[0], p[0])?]),
        options,
    )?[0];
    let j = mean_all(&mut g, u)?;
    Ok(B3Graph { graph: g, lambda, u, j, jacobian_nnz })
}

/// What B3 measured: the JSON line of BENCHMARKS.md plus the central-difference check, the
/// Jacobian assembly and the linear solver.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct B3Report {
    /// Always `"B3"`.
    pub bench: &'static str,
    /// Always `"bratu2d"`.
    pub problem: &'static str,
    /// Unknowns `n²`.
    pub states: usize,
    /// Newton iterations of one solve from `u = 0`.
    pub newton_iterations: u64,
    /// Median wall time of a solve from `u = 0` (the primal part of the program: Newton, and
    /// the values the reverse sweep reads), in seconds.
    pub t_solve_s: f64,
    /// `t_solve_s / newton_iterations`, in seconds.
    pub t_newton_iteration_s: f64,
    /// Median wall time of the reverse sweep giving `dJ/dλ` after a solve (the adjoint solve
    /// with the kept factorization and `−ψᵀ∂R/∂λ`), in seconds.
    pub t_adjoint_s: f64,
    /// Factorizations the adjoint performed over all repetitions (the target is 0).
    pub factorizations_in_adjoint: u64,
    /// `t_adjoint_s / t_newton_iteration_s`.
    pub ratio: f64,
    /// `dJ/dλ` by the adjoint.
    #[serde(rename = "dJ_dlambda")]
    pub dj_dlambda: f64,
    /// `J = mean(u)`.
    #[serde(rename = "J")]
    pub j: f64,
    /// `dJ/dλ` by a central difference of two solves from `u = 0` at `λ ± fd_step`.
    #[serde(rename = "dJ_dlambda_fd")]
    pub dj_dlambda_fd: f64,
    /// `|dJ_dlambda − dJ_dlambda_fd| / |dJ_dlambda_fd|`.
    pub fd_relative_error: f64,
    /// The load parameter λ.
    pub lambda: f64,
    /// Factorizations of one solve (Newton's, and the one at the solution the adjoint reuses).
    pub factorizations_in_solve: u64,
    /// How `∂R/∂u` is assembled: `"local_accumulation"` (the operations' local Jacobians) or
    /// `"colored"` (forward runs, one per color).
    pub jacobian_assembly: &'static str,
    /// Forward runs per assembly (0 for local accumulation).
    pub jacobian_colors: u64,
    /// Structural nonzeros of `∂R/∂u`.
    pub jacobian_nnz: usize,
    /// The linear solver of Newton's systems and the adjoint.
    pub linear_solver: &'static str,
    /// Timed repetitions behind the medians.
    pub repetitions: usize,
}

fn median(mut samples: Vec<Duration>) -> f64 {
    samples.sort();
    let mid = samples.len() / 2;
    if samples.len() % 2 == 1 {
        samples[mid].as_secs_f64()
    } else {
        0.5 * (samples[mid - 1] + samples[mid]).as_secs_f64()
    }
}

/// Runs B3: compiles the reverse-mode program for `dJ/dλ` once, then `repetitions` times
/// forgets the warm start, times the solve from `u = 0` and then the reverse sweep alone
/// (`JacobianProgram::apply`, which re-runs only the operations downstream of the seed). A
/// first, untimed solve does the symbolic analysis of `∂R/∂u`.
///
/// # Errors
/// [`ModelError::InvalidOption`] for `n = 0`, no repetitions or a non-positive `fd_step`;
/// evaluation errors (a failed Newton solve) otherwise.
pub fn run_b3(options: &B3Options) -> Result<B3Report, ModelError> {
    if options.repetitions == 0 || options.fd_step.is_nan() || options.fd_step <= 0.0 {
        return Err(ModelError::InvalidOption {
            option: "b3".into(),
            message: format!(
                "needs at least one repetition and a positive difference step, got {} and {}",
                options.repetitions, options.fd_step
            ),
        });
    }
    let b = build_b3(options.n, options.lambda, b3_implicit_options())?;
    let mut jac = JacobianProgram::new(&b.graph, &[b.j], &[b.lambda], Mode::Reverse)?;
    jac.run_primal()?;
    let mut dj = [0.0];
    jac.apply(&[1.0], &mut dj)?;

    let mut t_solve = Vec::with_capacity(options.repetitions);
    let mut t_adjoint = Vec::with_capacity(options.repetitions);
    let iterations_before = jac.program_mut().counter("newton_iterations");
    let factorizations_before = jac.program_mut().counter("factorizations_in_solve");
    for _ in 0..options.repetitions {
        jac.program_mut().reset_state();
        let start = Instant::now();
        jac.run_primal()?;
        t_solve.push(start.elapsed());
        let start = Instant::now();
        jac.apply(&[1.0], &mut dj)?;
        t_adjoint.push(start.elapsed());
    }
    let p = jac.program_mut();
    let reps = options.repetitions as u64;
    let newton_iterations = (p.counter("newton_iterations") - iterations_before) / reps;
    let factorizations_in_solve = (p.counter("factorizations_in_solve") - factorizations_before) / reps;
    let factorizations_in_adjoint = p.counter("factorizations_in_adjoint");
    let jacobian_colors = p.counter("jacobian_colors");
    let j = jac.value(0)?[0];

    let mut primal = Program::compile(&b.graph, &[b.j])?;
    let mut solve_at = |lambda: f64| -> Result<f64, ModelError> {
        primal.set(b.lambda, &[lambda])?;
        primal.reset_state();
        primal.run()?;
        Ok(primal.get(b.j)?[0])
    };
    let h = options.fd_step;
    let dj_dlambda_fd = (solve_at(options.lambda + h)? - solve_at(options.lambda - h)?) / (2.0 * h);

    let t_solve_s = median(t_solve);
    let t_adjoint_s = median(t_adjoint);
    let t_newton_iteration_s = t_solve_s / newton_iterations.max(1) as f64;
    Ok(B3Report {
        bench: "B3",
        problem: "bratu2d",
        states: options.n * options.n,
        newton_iterations,
        t_solve_s,
        t_newton_iteration_s,
        t_adjoint_s,
        factorizations_in_adjoint,
        ratio: t_adjoint_s / t_newton_iteration_s,
        dj_dlambda: dj[0],
        j,
        dj_dlambda_fd,
        fd_relative_error: (dj[0] - dj_dlambda_fd).abs() / dj_dlambda_fd.abs(),
        lambda: options.lambda,
        factorizations_in_solve,
        jacobian_assembly: if jacobian_colors == 0 { "local_accumulation" } else { "colored" },
        jacobian_colors,
        jacobian_nnz: b.jacobian_nnz,
        linear_solver: "sparse_llt",
        repetitions: options.repetitions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_laplacian_is_the_five_point_stencil() {
        let a = negative_laplacian(3).unwrap();
        assert_eq!(a.nnz(), 5 * 9 - 4 * 3);
        // The centre point couples to its four neighbours; h = 1/4.
        let (cols, values) = a.row(4);
        assert_eq!(cols, &[1, 3, 4, 5, 7]);
        assert_eq!(values, &[-16.0, -16.0, 64.0, -16.0, -16.0]);
    }

    #[test]
    fn the_workload_at_a_small_size_solves_bratu_and_its_adjoint_matches_differences() {
        let options = B3Options { n: 24, repetitions: 2, ..B3Options::default() };
        let r = run_b3(&options).unwrap();
        assert_eq!((r.bench, r.problem, r.states), ("B3", "bratu2d", 576));
        assert_eq!(r.factorizations_in_adjoint, 0);
        assert_eq!(r.factorizations_in_solve, r.newton_iterations + 1);
        assert!((3..=8).contains(&r.newton_iterations), "{} iterations", r.newton_iterations);
        assert_eq!((r.jacobian_assembly, r.jacobian_colors), ("local_accumulation", 0));
        assert_eq!(r.jacobian_nnz, 5 * 576 - 4 * 24);
        assert!(r.fd_relative_error < 1e-6, "adjoint {} vs central difference {}", r.dj_dlambda, r.dj_dlambda_fd);
        // The solution solves the five-point equations.
        let b = build_b3(24, 6.0, b3_implicit_options()).unwrap();
        let mut p = Program::compile(&b.graph, &[b.u, b.j]).unwrap();
        p.run().unwrap();
        let u = p.get(b.u).unwrap();
        let (n, inv_h2) = (24usize, 625.0);
        let at = |i: usize, j: usize| if i < n && j < n { u[i + n * j] } else { 0.0 };
        for j in 0..n {
            for i in 0..n {
                let nb = at(i.wrapping_sub(1), j) + at(i + 1, j) + at(i, j.wrapping_sub(1)) + at(i, j + 1);
                let r = (4.0 * at(i, j) - nb) * inv_h2 - 6.0 * at(i, j).exp();
                assert!(r.abs() < 1e-8, "R at ({i}, {j}) = {r:e}");
            }
        }
        let mean = u.iter().sum::<f64>() / u.len() as f64;
        assert!((r.j - mean).abs() < 1e-14 && (p.get(b.j).unwrap()[0] - r.j).abs() < 1e-14);
        let line = serde_json::to_string(&r).unwrap();
        assert!(line.starts_with(r#"{"bench":"B3","problem":"bratu2d","states":576,"newton_iterations":"#), "{line}");
        for field in
            ["t_solve_s", "t_newton_iteration_s", "t_adjoint_s", "factorizations_in_adjoint", "ratio", "dJ_dlambda"]
        {
            assert!(line.contains(&format!("\"{field}\":")), "{field} missing from {line}");
        }
    }

    #[test]
    fn bad_options_are_refused() {
        assert!(matches!(build_b3(0, 6.0, b3_implicit_options()), Err(ModelError::InvalidOption { .. })));
        let options = B3Options { repetitions: 0, ..B3Options::default() };
        assert!(matches!(run_b3(&options), Err(ModelError::InvalidOption { .. })));
    }
}
