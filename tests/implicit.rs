//! Implicit operations end to end through the real solvers (Newton with line search,
//! Gauss–Seidel, faer sparse and dense factorizations): values against closed forms, total
//! derivatives against finite differences (`check_derivatives`, rtol 1e-6) to first and second
//! order, nesting, coupled disciplines, typed failures, warm starts, bounds, and the reuse of
//! the kept factorization by the adjoint.

use anguilla::graph::{
    Array, ArrayMut, ArrayRef, CheckOptions, Dependence, EvalCtx, EvalError, FailureReason, Graph, GraphError,
    ImplicitOptions, JacobianProgram, LinearKind, Mode, Op, Program, Shape, ShapeError, Site, Tangent, VarId,
    check_derivatives, derivative, detect_sparsity, implicit, jvp, vjp,
};
use anguilla::ops::{self, AxisSlice, SparseMatrix};
use anguilla::solvers::{
    BlockOptions, GaussSeidel, LineSearch, NewtonOptions, implicit_options, implicit_options_using,
    implicit_options_with, linear_solver,
};
use std::sync::{Arc, Mutex};

fn assert_close(found: f64, expected: f64, rtol: f64, what: &str) {
    assert!(
        (found - expected).abs() <= rtol * expected.abs().max(1e-300),
        "{what}: found {found:.15e}, expected {expected:.15e} (rtol {rtol:e})"
    );
}

/// Runs a fresh program for `outputs` and returns their values.
fn values(g: &Graph, outputs: &[VarId]) -> Vec<Vec<f64>> {
    let mut p = Program::compile(g, outputs).unwrap();
    p.run().unwrap();
    outputs.iter().map(|&o| p.get(o).unwrap().to_vec()).collect()
}

/// Checks the derivatives of `of` with respect to `wrt` at rtol 1e-6 and returns the report.
fn check(g: &Graph, of: &[VarId], wrt: &[VarId]) -> anguilla::graph::CheckReport {
    let r = check_derivatives(g, of, wrt, &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(r.passed, "{r}");
    r
}

// ---------------------------------------------------------------------------------------------
// Scalar and vector implicit functions with known derivatives.

/// `y³ + x·y − p = 0`, solved for y by Newton from y = 1.
fn cubic(g: &mut Graph, x: VarId, p: VarId, options: ImplicitOptions) -> Result<VarId, GraphError> {
    Ok(implicit(
        g,
        &[x, p],
        &[Array::scalar(1.0)],
        |s, y, q| {
            let y3 = ops::powi(s, y[0], 3)?;
            let xy = ops::mul(s, q[0], y[0])?;
            let a = ops::add(s, y3, xy)?;
            Ok(vec![ops::sub(s, a, q[1])?])
        },
        options,
    )?[0])
}

#[test]
fn scalar_cubic_matches_the_implicit_function_theorem_to_second_order() {
    // At x = 1, p = 10 the root is y = 2. With F = y³ + xy − p and F_y = 3y² + x = 13:
    // y_p = 1/F_y, y_x = −y/F_y, and y_pp = −F_yy·y_p²/F_y = −6y/F_y³,
    // y_xp = −(F_yy·y_x + F_xy)·y_p/F_y = −(6y·y_x + 1)/F_y², y_xx = −(F_yy·y_x² + 2F_xy·y_x)/F_y.
    let mut g = Graph::new();
    let x = g.input_with("x", Array::scalar(1.0));
    let p = g.input_with("p", Array::scalar(10.0));
    let y = cubic(&mut g, x, p, implicit_options("cubic")).unwrap();
    let grads = derivative(&mut g, y, &[x, p]).unwrap();
    let mut prog = Program::compile(&g, &[y, grads[0], grads[1]]).unwrap();
    prog.run().unwrap();
    let (yv, fy) = (2.0, 13.0);
    assert_close(prog.get(y).unwrap()[0], yv, 1e-12, "y");
    let (y_x, y_p) = (-yv / fy, 1.0 / fy);
    assert_close(prog.get(grads[0]).unwrap()[0], y_x, 1e-12, "dy/dx");
    assert_close(prog.get(grads[1]).unwrap()[0], y_p, 1e-12, "dy/dp");
    assert_eq!(prog.counter("factorizations_in_adjoint"), 0);
    assert_eq!(prog.counter("adjoint_solves"), 1);

    let r = check(&g, &[y], &[x, p]);
    assert_close(r.reverse.get(0, 1), y_p, 1e-12, "reverse dy/dp");
    assert_close(r.forward.get(0, 0), y_x, 1e-12, "forward dy/dx");

    // Second derivatives: the Jacobian of the gradient is the Hessian of y.
    let r = check(&g, &grads, &[x, p]);
    let y_pp = -6.0 * yv / fy.powi(3);
    let y_xp = -(6.0 * yv * y_x + 1.0) / fy.powi(2);
    let y_xx = -(6.0 * yv * y_x * y_x + 2.0 * y_x) / fy;
    for (h, name) in [(&r.forward, "forward-over-reverse"), (&r.reverse, "reverse-over-reverse")] {
        assert_close(h.get(0, 0), y_xx, 1e-10, &format!("{name} y_xx"));
        assert_close(h.get(0, 1), y_xp, 1e-10, &format!("{name} y_xp"));
        assert_close(h.get(1, 0), y_xp, 1e-10, &format!("{name} y_px"));
        assert_close(h.get(1, 1), y_pp, 1e-10, &format!("{name} y_pp"));
    }
}

/// A 3×3 symmetric positive definite coupling matrix.
const A3: [[f64; 3]; 3] = [[4.0, -1.0, 0.5], [-1.0, 3.0, -1.0], [0.5, -1.0, 5.0]];

/// `A·y + y³ − p = 0` (elementwise cube), with `A` a constant dense matrix: ∂R/∂y = A + 3·diag(y²)
/// is coupled and dense, so Auto picks dense LU; `mat_vec` (an einsum) provides no local Jacobian
/// values, so ∂R/∂y is assembled by colored forward runs.
fn coupled_cubic(g: &mut Graph, p: VarId) -> VarId {
    implicit(
        g,
        &[p],
        &[Array::vector(vec![0.0; 3])],
        |s, y, q| {
            let a = s.constant(Array::new([3, 3], A3.iter().flatten().copied().collect()));
            let ay = ops::mat_vec(s, a, y[0])?;
            let y3 = ops::powi(s, y[0], 3)?;
            let lhs = ops::add(s, ay, y3)?;
            Ok(vec![ops::sub(s, lhs, q[0])?])
        },
        implicit_options("coupled_cubic"),
    )
    .unwrap()[0]
}

/// Solves the 3×3 system `m·x = b` by Gaussian elimination (the test's own reference).
fn solve3(mut m: [[f64; 3]; 3], mut b: [f64; 3]) -> [f64; 3] {
    for k in 0..3 {
        let piv = (k..3).max_by(|&i, &j| m[i][k].abs().total_cmp(&m[j][k].abs())).unwrap();
        m.swap(k, piv);
        b.swap(k, piv);
        for i in k + 1..3 {
            let f = m[i][k] / m[k][k];
            let row_k = m[k];
            for (a, &b) in m[i][k..].iter_mut().zip(&row_k[k..]) {
                *a -= f * b;
            }
            b[i] -= f * b[k];
        }
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        x[i] = (b[i] - (i + 1..3).map(|j| m[i][j] * x[j]).sum::<f64>()) / m[i][i];
    }
    x
}

#[test]
fn vector_implicit_function_has_the_inverse_jacobian_as_its_derivative() {
    let mut g = Graph::new();
    let p = g.input_with("p", Array::vector(vec![1.0, -2.0, 3.0]));
    let y = coupled_cubic(&mut g, p);
    let yv = values(&g, &[y]).remove(0);
    // The residual vanishes.
    for i in 0..3 {
        let ay: f64 = (0..3).map(|j| A3[i][j] * yv[j]).sum();
        assert!((ay + yv[i].powi(3) - [1.0, -2.0, 3.0][i]).abs() < 1e-10, "R[{i}] at {yv:?}");
    }
    // dy/dp = (A + 3 diag(y²))⁻¹, column by column.
    let mut m = A3;
    for i in 0..3 {
        m[i][i] += 3.0 * yv[i] * yv[i];
    }
    let mut jac = JacobianProgram::new(&g, &[y], &[p], Mode::Reverse).unwrap();
    let j = jac.evaluate().unwrap();
    assert_eq!(jac.program_mut().counter("factorizations_in_adjoint"), 0);
    for c in 0..3 {
        let mut e = [0.0; 3];
        e[c] = 1.0;
        let col = solve3(m, e);
        for (r, &expected) in col.iter().enumerate() {
            assert!((j.get(r, c) - expected).abs() < 1e-12, "dy{r}/dp{c}: {} vs {expected}", j.get(r, c));
        }
    }
    let mut prog = Program::compile(&g, &[y]).unwrap();
    prog.run().unwrap();
    assert_eq!(prog.counter("jacobian_colors"), 0, "mat_vec declares its local Jacobian: no colored assembly");
    check(&g, &[y], &[p]);
}

// ---------------------------------------------------------------------------------------------
// Second derivatives through an implicit operation.

#[test]
fn hessian_through_an_implicit_operation_agrees_in_both_modes_and_with_differences() {
    // f(p) = Σ yᵢ²·wᵢ + y₀·p₁ with y(p) from the coupled cubic: its Hessian needs the second
    // derivatives of the solution map (the rules of implicit_adjoint and implicit_tangent).
    let mut g = Graph::new();
    let p = g.input_with("p", Array::vector(vec![1.0, -2.0, 3.0]));
    let y = coupled_cubic(&mut g, p);
    let w = g.constant(Array::vector(vec![0.5, 2.0, -1.0]));
    let y2 = ops::square(&mut g, y).unwrap();
    let wy2 = ops::mul(&mut g, y2, w).unwrap();
    let s = ops::sum_all(&mut g, wy2).unwrap();
    let y0 = ops::slice(&mut g, y, 0, 0, 1, 1).unwrap();
    let p1 = ops::slice(&mut g, p, 0, 1, 2, 1).unwrap();
    let y0p1 = ops::mul(&mut g, y0, p1).unwrap();
    let y0p1 = ops::reshape(&mut g, y0p1, Vec::<usize>::new()).unwrap();
    let f = ops::add(&mut g, s, y0p1).unwrap();
    let grad = derivative(&mut g, f, &[p]).unwrap();

    // Forward-over-reverse and reverse-over-reverse Hessians.
    let mut fwd = JacobianProgram::new(&g, &grad, &[p], Mode::Forward).unwrap();
    let mut rev = JacobianProgram::new(&g, &grad, &[p], Mode::Reverse).unwrap();
    let hf = fwd.evaluate().unwrap();
    let hr = rev.evaluate().unwrap();
    for i in 0..3 {
        for j in 0..3 {
            let (a, b) = (hf.get(i, j), hr.get(i, j));
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "H[{i}][{j}]: {a} vs {b}");
            let t = hf.get(j, i);
            assert!((a - t).abs() <= 1e-12 * a.abs().max(1.0), "H not symmetric at [{i}][{j}]: {a} vs {t}");
        }
    }
    assert_eq!(fwd.program_mut().counter("factorizations_in_adjoint"), 0);
    assert_eq!(rev.program_mut().counter("factorizations_in_adjoint"), 0);
    // Against differences of the gradient (and the first derivatives against differences of f).
    check(&g, &[f], &[p]);
    let r = check(&g, &grad, &[p]);
    assert!(r.finite_difference.data.iter().any(|v| v.abs() > 1e-3), "a Hessian worth checking: {r}");
}

// ---------------------------------------------------------------------------------------------
// The 2-D Bratu problem.

/// `−Δ_h` on an `m × m` interior grid (unknown `k = i + m·j`, `h = 1/(m+1)`, homogeneous
/// Dirichlet): the SPD five-point matrix `(4uₖ − Σ neighbours)/h²`.
fn neg_laplacian(m: usize) -> SparseMatrix {
    let inv_h2 = ((m + 1) as f64).powi(2);
    let mut t = Vec::with_capacity(5 * m * m);
    for j in 0..m {
        for i in 0..m {
            let k = i + m * j;
            t.push((k, k, 4.0 * inv_h2));
            if i > 0 {
                t.push((k, k - 1, -inv_h2));
            }
            if i + 1 < m {
                t.push((k, k + 1, -inv_h2));
            }
            if j > 0 {
                t.push((k, k - m, -inv_h2));
            }
            if j + 1 < m {
                t.push((k, k + m, -inv_h2));
            }
        }
    }
    SparseMatrix::from_triplets(m * m, m * m, &t).unwrap()
}

/// How the Bratu residual applies `−Δ_h`.
#[derive(Copy, Clone, Debug, PartialEq)]
enum Stencil {
    /// A constant `sparse_mat_vec` on the state of shape (m²,).
    SparseMatrix,
    /// `pad` the state of shape (m, m) with the zero boundary and take four shifted slices.
    Slices,
}

/// The Bratu residual `R = −Δ_h u − λ·eᵘ − f` (∂R/∂u = −Δ_h − λ·diag(eᵘ) is SPD below the turning
/// point λ* ≈ 6.81).
fn bratu_residual(
    s: &mut Graph,
    u: VarId,
    lambda: VarId,
    f: VarId,
    m: usize,
    stencil: Stencil,
) -> Result<VarId, GraphError> {
    let lap = match stencil {
        Stencil::SparseMatrix => ops::sparse_mat_vec(s, &neg_laplacian(m), u)?,
        Stencil::Slices => {
            let inv_h2 = ((m + 1) as f64).powi(2);
            let padded =
                ops::pad(s, u, [m + 2, m + 2], &[AxisSlice::range(0, 1, m + 1), AxisSlice::range(1, 1, m + 1)])?;
            let shifted = |s: &mut Graph, dj: usize, di: usize| {
                ops::slice_axes(s, padded, &[AxisSlice::range(0, dj, dj + m), AxisSlice::range(1, di, di + m)])
            };
            let (n, so, w, e) = (shifted(s, 0, 1)?, shifted(s, 2, 1)?, shifted(s, 1, 0)?, shifted(s, 1, 2)?);
            let ns = ops::add(s, n, so)?;
            let we = ops::add(s, w, e)?;
            let sum = ops::add(s, ns, we)?;
            let four_u = ops::scale(s, u, 4.0)?;
            let d = ops::sub(s, four_u, sum)?;
            ops::scale(s, d, inv_h2)?
        }
    };
    let eu = ops::exp(s, u)?;
    let src = ops::mul(s, lambda, eu)?;
    let r = ops::sub(s, lap, src)?;
    ops::sub(s, r, f)
}

struct Bratu {
    g: Graph,
    lambda: VarId,
    f: VarId,
    u: VarId,
    /// J = mean(u).
    j: VarId,
}

fn bratu(m: usize, lambda: f64, stencil: Stencil, options: ImplicitOptions) -> Bratu {
    let mut g = Graph::new();
    let lambda = g.input_with("lambda", Array::scalar(lambda));
    let shape: Vec<usize> = if stencil == Stencil::Slices { vec![m, m] } else { vec![m * m] };
    let f = g.input_with("f", Array::zeros(shape.clone()));
    let u = implicit(
        &mut g,
        &[lambda, f],
        &[Array::zeros(shape)],
        |s, u, q| Ok(vec![bratu_residual(s, u[0], q[0], q[1], m, stencil)?]),
        options,
    )
    .unwrap()[0];
    let j = ops::mean_all(&mut g, u).unwrap();
    Bratu { g, lambda, f, u, j }
}

fn llt(name: &str) -> ImplicitOptions {
    ImplicitOptions { linear: linear_solver(LinearKind::SparseLlt), ..implicit_options(name) }
}

#[test]
fn bratu_on_ten_thousand_unknowns_takes_the_sparse_path_and_its_adjoint_matches_differences() {
    let m = 100;
    let b = bratu(m, 6.0, Stencil::SparseMatrix, llt("bratu"));
    let n = m * m;

    // The detected pattern of ∂R/∂u is the five-point stencil: 5m² − 4m entries.
    let mut sub = Graph::new();
    let (u, l, f) = (sub.input("u", [n]), sub.input("lambda", []), sub.input("f", [n]));
    let r = bratu_residual(&mut sub, u, l, f, m, Stencil::SparseMatrix).unwrap();
    let pattern = detect_sparsity(&sub, &[r], &[u]).unwrap();
    assert_eq!(pattern.nnz(), 5 * n - 4 * m);
    assert!(pattern.nnz() as f64 / n as f64 <= 5.0);

    let mut g = b.g;
    let grad = derivative(&mut g, b.j, &[b.lambda]).unwrap()[0];
    let mut prog = Program::compile(&g, &[b.j, grad, b.u]).unwrap();
    prog.run().unwrap();
    let (j, dj) = (prog.get(b.j).unwrap()[0], prog.get(grad).unwrap()[0]);
    // Newton from u = 0 converges in a handful of iterations on the lower branch.
    let iterations = prog.counter("newton_iterations");
    assert!((3..=8).contains(&iterations), "{iterations} Newton iterations");
    assert_eq!(prog.counter("jacobian_colors"), 0, "local accumulation, no colored runs");
    assert_eq!(prog.counter("factorizations_in_adjoint"), 0);
    assert_eq!(prog.counter("adjoint_solves"), 1);
    // Each Newton iteration factorizes once, and the adjoint needs ∂R/∂u at the solution.
    assert_eq!(prog.counter("factorizations_in_solve"), iterations + 1);
    // The solution satisfies the hand-written five-point equations.
    let uv = prog.get(b.u).unwrap_or_else(|_| panic!("u is an output")).to_vec();
    let inv_h2 = ((m + 1) as f64).powi(2);
    let at = |i: usize, j: usize| if i < m && j < m { uv[i + m * j] } else { 0.0 };
    let mut worst = 0.0f64;
    for j in 0..m {
        for i in 0..m {
            let nb = at(i.wrapping_sub(1), j) + at(i + 1, j) + at(i, j.wrapping_sub(1)) + at(i, j + 1);
            let r = (4.0 * at(i, j) - nb) * inv_h2 - 6.0 * at(i, j).exp();
            worst = worst.max(r.abs());
        }
    }
    assert!(worst < 1e-8, "max |R| = {worst:e}");
    assert_close(j, uv.iter().sum::<f64>() / n as f64, 1e-13, "J = mean(u)");

    // dJ/dλ against a central difference of two converged solves.
    let mut primal = Program::compile(&g, &[b.j]).unwrap();
    let h = 1e-3;
    let mut at = |lambda: f64| {
        primal.set(b.lambda, &[lambda]).unwrap();
        primal.reset_state();
        primal.run().unwrap();
        primal.get(b.j).unwrap()[0]
    };
    let fd = (at(6.0 + h) - at(6.0 - h)) / (2.0 * h);
    assert_close(dj, fd, 1e-6, "dJ/dlambda (adjoint vs central difference)");

    // Forward mode (the tangent solve) gives the same number.
    let mut fwd = JacobianProgram::new(&g, &[b.j], &[b.lambda], Mode::Forward).unwrap();
    assert_close(fwd.evaluate().unwrap().get(0, 0), dj, 1e-12, "dJ/dlambda forward vs reverse");
    assert_eq!(fwd.program_mut().counter("factorizations_in_adjoint"), 0);
}

#[test]
fn bratu_derivatives_on_a_small_grid_to_second_order_with_either_stencil() {
    let m = 6;
    let mut results = Vec::new();
    for stencil in [Stencil::SparseMatrix, Stencil::Slices] {
        let b = bratu(m, 5.0, stencil, implicit_options("bratu"));
        let mut g = b.g;
        let f_values: Vec<f64> = (0..m * m).map(|k| 0.3 * ((k as f64) * 0.7).sin()).collect();
        g.set_input_default(b.f, Array::new(g.shape(b.f).clone(), f_values)).unwrap();
        check(&g, &[b.u, b.j], &[b.lambda, b.f]);
        let grads = derivative(&mut g, b.j, &[b.lambda, b.f]).unwrap();
        // The Hessian of J in (λ, f): second derivatives through exp, pad/slices or the sparse
        // product, and the implicit operation.
        check(&g, &grads, &[b.lambda, b.f]);
        let mut prog = Program::compile(&g, &[b.j]).unwrap();
        prog.run().unwrap();
        assert_eq!(prog.counter("jacobian_colors"), 0, "{stencil:?}: local accumulation");
        results.push(prog.get(b.j).unwrap()[0]);
    }
    assert_close(results[1], results[0], 1e-12, "both stencils solve the same problem");
}

// ---------------------------------------------------------------------------------------------
// Nested implicit operations.

#[test]
fn nested_implicit_operations_have_first_and_second_derivatives() {
    // Outer state z (2,): z − 0.5·y(z, p) − q = 0, where the inner y solves yᵢ³ + zᵢ·yᵢ − pᵢ = 0.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::vector(vec![3.0, 10.0]));
    let q = g.input_with("q", Array::vector(vec![1.5, 0.8]));
    let z = implicit(
        &mut g,
        &[p, q],
        &[Array::vector(vec![1.0, 1.0])],
        |s, z, k| {
            let y = implicit(
                s,
                &[z[0], k[0]],
                &[Array::vector(vec![1.0, 1.0])],
                |t, y, c| {
                    let y3 = ops::powi(t, y[0], 3)?;
                    let zy = ops::mul(t, c[0], y[0])?;
                    let a = ops::add(t, y3, zy)?;
                    Ok(vec![ops::sub(t, a, c[1])?])
                },
                implicit_options("inner"),
            )?[0];
            let half_y = ops::scale(s, y, 0.5)?;
            let a = ops::sub(s, z[0], half_y)?;
            Ok(vec![ops::sub(s, a, k[1])?])
        },
        implicit_options("outer"),
    )
    .unwrap()[0];
    // The fixed point: z = 0.5·y + q with y³ + z·y = p.
    let zv = values(&g, &[z]).remove(0);
    for i in 0..2 {
        let (pv, qv) = ([3.0, 10.0][i], [1.5, 0.8][i]);
        let y = 2.0 * (zv[i] - qv);
        assert!((y.powi(3) + zv[i] * y - pv).abs() < 1e-9, "inner residual {i}: z = {zv:?}");
    }
    let mut prog = Program::compile(&g, &[z]).unwrap();
    prog.run().unwrap();
    assert!(prog.counter("jacobian_colors") >= 1, "the inner solve has no local Jacobian: colored assembly");

    let w = g.constant(Array::vector(vec![1.0, -0.5]));
    let zw = ops::mul(&mut g, z, w).unwrap();
    let zw2 = ops::square(&mut g, zw).unwrap();
    let out = ops::sum_all(&mut g, zw2).unwrap();
    check(&g, &[z, out], &[p, q]);
    let grads = derivative(&mut g, out, &[p, q]).unwrap();
    check(&g, &grads, &[p, q]);
    let mut prog = Program::compile(&g, &grads).unwrap();
    prog.run().unwrap();
    assert_eq!(prog.counter("factorizations_in_adjoint"), 0);
}

// ---------------------------------------------------------------------------------------------
// A coupled two-discipline system (Sellar), by Gauss–Seidel and by Newton.

/// The Sellar disciplines as one implicit operation with two states (two blocks):
/// `y1 = z1² + z2 + x − 0.2·y2`, `y2 = √y1 + z1 + z2`.
fn sellar(g: &mut Graph, x: VarId, z1: VarId, z2: VarId, options: ImplicitOptions) -> (VarId, VarId) {
    let ys = implicit(
        g,
        &[x, z1, z2],
        &[Array::scalar(1.0), Array::scalar(1.0)],
        |s, y, k| {
            let (x, z1, z2) = (k[0], k[1], k[2]);
            let z1sq = ops::square(s, z1)?;
            let a = ops::add(s, z1sq, z2)?;
            let a = ops::add(s, a, x)?;
            let c = ops::scale(s, y[1], -0.2)?;
            let d1 = ops::add(s, a, c)?;
            let r1 = ops::sub(s, y[0], d1)?;
            let sq = ops::sqrt(s, y[0])?;
            let b = ops::add(s, sq, z1)?;
            let d2 = ops::add(s, b, z2)?;
            let r2 = ops::sub(s, y[1], d2)?;
            Ok(vec![r1, r2])
        },
        options,
    )
    .unwrap();
    (ys[0], ys[1])
}

fn sellar_graph(options: ImplicitOptions) -> (Graph, [VarId; 3], [VarId; 2]) {
    let mut g = Graph::new();
    let x = g.input_with("x", Array::scalar(1.0));
    let z1 = g.input_with("z1", Array::scalar(5.0));
    let z2 = g.input_with("z2", Array::scalar(2.0));
    let (y1, y2) = sellar(&mut g, x, z1, z2, options);
    (g, [x, z1, z2], [y1, y2])
}

fn gauss_seidel(name: &str, rtol: f64) -> ImplicitOptions {
    let gs = GaussSeidel::new(BlockOptions { rtol, atol: 1e-14, ..Default::default() });
    implicit_options_using(name, Arc::new(gs))
}

#[test]
fn coupled_disciplines_agree_between_gauss_seidel_and_newton_with_derivatives() {
    let (g_gs, inputs_gs, ys_gs) = sellar_graph(gauss_seidel("sellar", 1e-12));
    let (g_nt, inputs_nt, ys_nt) = sellar_graph(implicit_options("sellar"));
    let mut gs = Program::compile(&g_gs, &ys_gs).unwrap();
    let mut nt = Program::compile(&g_nt, &ys_nt).unwrap();
    gs.run().unwrap();
    nt.run().unwrap();
    // The published solution at z = (5, 2), x = 1.
    let expected = [25.588302369877, 12.058488150611];
    for k in 0..2 {
        let (a, b) = (gs.get(ys_gs[k]).unwrap()[0], nt.get(ys_nt[k]).unwrap()[0]);
        assert!((a - b).abs() < 1e-9, "y{}: Gauss–Seidel {a} vs Newton {b}", k + 1);
        assert_close(b, expected[k], 1e-10, &format!("y{}", k + 1));
    }
    assert!(
        gs.counter("newton_iterations") > nt.counter("newton_iterations"),
        "Gauss–Seidel sweeps ({}) converge linearly, Newton ({}) quadratically",
        gs.counter("newton_iterations"),
        nt.counter("newton_iterations")
    );
    let r_gs = check(&g_gs, &ys_gs, &inputs_gs);
    let r_nt = check(&g_nt, &ys_nt, &inputs_nt);
    for (a, b) in r_gs.reverse.data.iter().zip(&r_nt.reverse.data) {
        assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "derivatives differ: {a} vs {b}");
    }
    // Second derivatives through the Gauss–Seidel-solved operation.
    let mut g = g_gs;
    let obj = ops::mul(&mut g, ys_gs[0], ys_gs[1]).unwrap();
    let grads = derivative(&mut g, obj, &inputs_gs).unwrap();
    check(&g, &grads, &inputs_gs);
}

// ---------------------------------------------------------------------------------------------
// Line search, failures as values, bounds.

/// `arctan(y) = p` from y = 10 with the given Newton options.
fn arctan(newton: NewtonOptions) -> (Graph, VarId, VarId) {
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(1.0));
    let y = implicit(
        &mut g,
        &[p],
        &[Array::scalar(10.0)],
        |s, y, q| {
            let a = ops::atan(s, y[0])?;
            Ok(vec![ops::sub(s, a, q[0])?])
        },
        implicit_options_with("pitch_trim", newton),
    )
    .unwrap()[0];
    (g, p, y)
}

#[test]
fn arctan_from_a_far_start_diverges_undamped_and_converges_with_the_line_search() {
    let undamped = NewtonOptions { line_search: LineSearch::None, max_iterations: 20, ..Default::default() };
    let (g, _, y) = arctan(undamped);
    let mut prog = Program::compile(&g, &[y]).unwrap();
    let e = prog.run().unwrap_err();
    let f = e.solve_failure().unwrap_or_else(|| panic!("a solve failure, got {e}"));
    assert_eq!(f.operation, "pitch_trim");
    // The undamped iterates jump from one side to the other, further out every time, so |R|
    // alternates towards π/2 − 1 and π/2 + 1 and never comes back below its starting value.
    let h = &f.residual_history;
    assert!(h.len() >= 4, "{f}");
    // In the end the slope 1/(1 + y²) underflows to zero: the Jacobian is singular.
    assert_eq!(f.reason, FailureReason::SingularJacobian, "{f}");
    assert!(h[1..].iter().all(|&r| r > h[0]), "the undamped residual never decreases below |R0|: {h:?}");
    let half_pi = std::f64::consts::FRAC_PI_2;
    assert!((h[h.len() - 1] - (half_pi - 1.0)).abs().min((h[h.len() - 1] - (half_pi + 1.0)).abs()) < 1e-6, "{h:?}");
    eprintln!("undamped arctan: {e}");
    // With the line search (its log: `cargo test --test implicit arctan -- --nocapture`).
    let (g, _, y) = arctan(NewtonOptions { verbose: true, ..Default::default() });
    let mut prog = Program::compile(&g, &[y]).unwrap();
    prog.run().unwrap();
    assert_close(prog.get(y).unwrap()[0], 1f64.tan(), 1e-10, "y = tan(1)");
    let (g, p, y) = arctan(NewtonOptions::default());
    let r = check(&g, &[y], &[p]);
    assert_close(r.reverse.get(0, 0), 1.0 + 1f64.tan().powi(2), 1e-10, "dy/dp = 1 + y²");
}

#[test]
fn a_singular_jacobian_is_a_typed_error_naming_the_operation() {
    // R = (y0 + y1 − p, 2·y0 + 2·y1 − 1): ∂R/∂y = [[1, 1], [2, 2]] is singular everywhere.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(3.0));
    let ys = g
        .namespace("structure", |g| {
            implicit(
                g,
                &[p],
                &[Array::scalar(0.0), Array::scalar(0.0)],
                |s, y, q| {
                    let sum = ops::add(s, y[0], y[1])?;
                    let r0 = ops::sub(s, sum, q[0])?;
                    let two = ops::scale(s, sum, 2.0)?;
                    let r1 = ops::shift(s, two, -1.0)?;
                    Ok(vec![r0, r1])
                },
                implicit_options("chamber_pressure"),
            )
        })
        .unwrap();
    let mut prog = Program::compile(&g, &ys).unwrap();
    let e = prog.run().unwrap_err();
    let f = e.solve_failure().expect("a solve failure");
    assert_eq!(f.operation, "structure.chamber_pressure");
    assert_eq!(f.reason, FailureReason::SingularJacobian);
    assert_eq!(f.iterations, 0);
    // |R(0)| = |(−3, −1)| = √10; the worst entry first.
    assert_eq!(f.residual_history.len(), 1);
    assert_close(f.residual_history[0], 10f64.sqrt(), 1e-15, "|R0|");
    assert_eq!(f.worst_entries, vec![(0, -3.0), (1, -1.0)]);
    assert!(f.detail.contains("factorizing dR/dy at iteration 0"), "{}", f.detail);
    assert!(f.detail.contains("singular matrix"), "{}", f.detail);
    let text = e.to_string();
    assert!(text.starts_with("implicit (op"), "{text}");
    assert!(text.contains("tests/implicit.rs"), "the error names the line that built the operation: {text}");
    assert!(text.contains("structure.chamber_pressure: singular Jacobian after 0 iterations"), "{text}");
}

#[test]
fn a_solve_that_runs_out_of_iterations_reports_its_history_and_worst_entries() {
    // R = y⁵ − p with p = 0: Newton multiplies y by 0.8 per step (|R| by 0.8⁵), far from done
    // after 5 iterations.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::vector(vec![0.0; 3]));
    let y = implicit(
        &mut g,
        &[p],
        &[Array::vector(vec![1.0, 0.5, 2.0])],
        |s, y, q| {
            let y5 = ops::powi(s, y[0], 5)?;
            Ok(vec![ops::sub(s, y5, q[0])?])
        },
        implicit_options_with("ffd_fit", NewtonOptions { max_iterations: 5, ..Default::default() }),
    )
    .unwrap()[0];
    let mut prog = Program::compile(&g, &[y]).unwrap();
    let e = prog.run().unwrap_err();
    let f = e.solve_failure().expect("a solve failure");
    assert_eq!(f.operation, "ffd_fit");
    assert_eq!(f.reason, FailureReason::NotConverged);
    assert_eq!(f.iterations, 5);
    assert_eq!(f.residual_history.len(), 6);
    let norm0 = (1.0f64 + 0.5f64.powi(10) + 2.0f64.powi(10)).sqrt();
    assert_close(f.residual_history[0], norm0, 1e-14, "|R0|");
    for w in f.residual_history.windows(2) {
        assert_close(w[1] / w[0], 0.8f64.powi(5), 1e-12, "linear convergence rate");
    }
    let shrink = 0.8f64.powi(25);
    let indices: Vec<usize> = f.worst_entries.iter().map(|e| e.0).collect();
    assert_eq!(indices, vec![2, 0, 1]);
    for &(i, v) in &f.worst_entries {
        assert_close(v, [1.0f64, 0.5, 2.0][i].powi(5) * shrink, 1e-12, &format!("R[{i}]"));
    }
    assert!(f.detail.contains("the target is |R| <="), "{}", f.detail);
    assert!(e.to_string().contains("ffd_fit: did not converge after 5 iterations"), "{e}");
    // The failure is recoverable: with more iterations the same program converges.
    let mut g2 = Graph::new();
    let p2 = g2.input_with("p", Array::vector(vec![1.0, 0.5, 2.0]));
    let y2 = implicit(
        &mut g2,
        &[p2],
        &[Array::vector(vec![1.0, 1.0, 1.0])],
        |s, y, q| {
            let y5 = ops::powi(s, y[0], 5)?;
            Ok(vec![ops::sub(s, y5, q[0])?])
        },
        implicit_options_with("ffd_fit", NewtonOptions { max_iterations: 5, ..Default::default() }),
    )
    .unwrap()[0];
    prog = Program::compile(&g2, &[y2]).unwrap();
    prog.run().unwrap();
}

#[test]
fn a_residual_outside_its_domain_at_the_start_names_the_operation_that_failed() {
    // ln(y) = p from y = −1: the residual cannot be evaluated at the initial guess.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(1.0));
    let y = implicit(
        &mut g,
        &[p],
        &[Array::scalar(-1.0)],
        |s, y, q| {
            let l = ops::log(s, y[0])?;
            Ok(vec![ops::sub(s, l, q[0])?])
        },
        implicit_options("wake_length"),
    )
    .unwrap()[0];
    let e = Program::compile(&g, &[y]).unwrap().run().unwrap_err();
    let f = e.solve_failure().expect("a solve failure");
    assert_eq!(f.reason, FailureReason::NonFiniteResidual);
    assert_eq!((f.iterations, f.residual_history.len()), (0, 0));
    assert!(
        f.detail.starts_with("at the starting point: the residual could not be evaluated: log (op"),
        "{}",
        f.detail
    );
    assert!(f.detail.contains("tests/implicit.rs"), "{}", f.detail);
    assert!(f.detail.contains("x[0] = -1 is outside the domain"), "{}", f.detail);
}

/// The identity, recording the smallest value it is evaluated at (every residual evaluation of
/// the solve, trial points of the line search included, passes through it).
#[derive(Debug, Clone)]
struct Probe(Arc<Mutex<f64>>);

impl Op for Probe {
    fn name(&self) -> &'static str {
        "probe"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        Ok(vec![inputs[0].clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mut min = self.0.lock().unwrap();
        *min = x[0].data.iter().fold(*min, |m, &v| m.min(v));
        y[0].data.copy_from_slice(x[0].data);
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(x_dot.to_vec())
    }
    fn vjp(&self, _: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![if wanted[0] { y_bar[0] } else { None }])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.fill(1.0);
        Some(Ok(()))
    }
}

#[test]
fn bounded_states_stay_inside_their_bounds_at_every_trial_point() {
    // arctan(y − 3) = p with p = 0 from y = 6: the full Newton step lands at y ≈ −6.5.
    let solve = |lower: Option<Vec<f64>>| {
        let seen = Arc::new(Mutex::new(f64::INFINITY));
        let mut g = Graph::new();
        let p = g.input_with("p", Array::scalar(0.0));
        let probe = Probe(seen.clone());
        let y = implicit(
            &mut g,
            &[p],
            &[Array::scalar(6.0)],
            move |s, y, q| {
                let y = s.apply1(probe, &[y[0]])?;
                let a = ops::shift(s, y, -3.0)?;
                let a = ops::atan(s, a)?;
                Ok(vec![ops::sub(s, a, q[0])?])
            },
            ImplicitOptions { lower, ..implicit_options("bounded") },
        )
        .unwrap()[0];
        let yv = values(&g, &[y])[0][0];
        let min = *seen.lock().unwrap();
        (yv, min)
    };
    let (y_free, min_free) = solve(None);
    assert_close(y_free, 3.0, 1e-10, "unbounded root");
    assert!(min_free < -6.0, "without bounds the first trial point is y = {min_free}");
    let (y_bounded, min_bounded) = solve(Some(vec![0.0]));
    assert_close(y_bounded, 3.0, 1e-10, "bounded root");
    assert_eq!(min_bounded, 0.0, "the trial point is projected onto the bound y = 0, never below it");
}

#[test]
fn bounds_on_the_states_select_the_root_inside_them() {
    // (y − 1)(y + 2) = p with p = 0, from y = −0.6: unbounded Newton finds −2, with y ≥ 0 it finds 1.
    let build = |lower: Option<Vec<f64>>, upper: Option<Vec<f64>>| {
        let mut g = Graph::new();
        let p = g.input_with("p", Array::vector(vec![0.0, 0.0]));
        let y = implicit(
            &mut g,
            &[p],
            &[Array::vector(vec![-0.6, -0.6])],
            |s, y, q| {
                let y2 = ops::square(s, y[0])?;
                let a = ops::add(s, y2, y[0])?;
                let a = ops::shift(s, a, -2.0)?;
                Ok(vec![ops::sub(s, a, q[0])?])
            },
            ImplicitOptions { lower, upper, ..implicit_options("roots") },
        );
        (g, p, y)
    };
    let (g, _, y) = build(None, None);
    assert_eq!(values(&g, &[y.unwrap()[0]])[0].iter().map(|v| v.round()).collect::<Vec<_>>(), vec![-2.0, -2.0]);

    // Only the first element is bounded below.
    let (g, p, y) = build(Some(vec![0.0, f64::NEG_INFINITY]), None);
    let y = y.unwrap()[0];
    let yv = values(&g, &[y]).remove(0);
    assert_close(yv[0], 1.0, 1e-10, "bounded element");
    assert_close(yv[1], -2.0, 1e-10, "unbounded element");
    // The bound is inactive at the solution, so the derivatives are those of the root.
    let r = check(&g, &[y], &[p]);
    assert_close(r.reverse.get(0, 0), 1.0 / 3.0, 1e-10, "dy0/dp0 = 1/(2y + 1)");

    // No root inside [-1.5, 0.5]: Newton stops at the bound and says so.
    let (g, _, y) = build(Some(vec![-1.5; 2]), Some(vec![0.5; 2]));
    let y = y.unwrap()[0];
    let e = Program::compile(&g, &[y]).unwrap().run().unwrap_err();
    let f = e.solve_failure().expect("a solve failure");
    assert_eq!(f.reason, FailureReason::LineSearchFailed, "{f}");
    assert!(f.detail.contains("blocked by the bounds"), "{f}");

    // Bounds of the wrong length are refused when the operation is built.
    let (_, _, y) = build(Some(vec![0.0; 3]), None);
    let e = y.unwrap_err();
    assert!(e.to_string().contains("lower bounds have 3 values for 2 unknowns"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Warm starts and tight solves in derivative checks.

#[test]
fn warm_starts_save_iterations_and_reset_state_restores_cold_behaviour() {
    let b = bratu(30, 5.0, Stencil::SparseMatrix, llt("bratu"));
    let mut prog = Program::compile(&b.g, &[b.j]).unwrap();
    prog.run().unwrap();
    let cold = prog.counter("newton_iterations");
    prog.set(b.lambda, &[5.05]).unwrap();
    prog.run().unwrap();
    let warm = prog.counter("newton_iterations") - cold;
    let j_warm = prog.get(b.j).unwrap()[0];
    assert!(warm < cold, "warm start: {warm} iterations, cold: {cold}");

    // After a reset the same run starts from the initial guess again, like a fresh program.
    prog.reset_state();
    let before = prog.counter("newton_iterations");
    prog.run().unwrap();
    let after_reset = prog.counter("newton_iterations") - before;
    let mut fresh = Program::compile(&b.g, &[b.j]).unwrap();
    fresh.set(b.lambda, &[5.05]).unwrap();
    fresh.run().unwrap();
    assert_eq!(after_reset, fresh.counter("newton_iterations"));
    assert!(after_reset > warm);
    assert_eq!(prog.get(b.j).unwrap()[0].to_bits(), fresh.get(b.j).unwrap()[0].to_bits(), "bitwise the same");
    assert_close(j_warm, fresh.get(b.j).unwrap()[0], 1e-9, "warm and cold solutions");

    // Without warm starts every run is cold.
    let b = bratu(30, 5.0, Stencil::SparseMatrix, ImplicitOptions { warm_start: false, ..llt("bratu") });
    let mut prog = Program::compile(&b.g, &[b.j]).unwrap();
    prog.run().unwrap();
    let first = prog.counter("newton_iterations");
    prog.run().unwrap();
    assert_eq!(prog.counter("newton_iterations"), 2 * first);
}

#[test]
fn derivative_checks_converge_tightly_where_loose_solves_make_differences_noisy() {
    // Gauss–Seidel converges linearly, so a loose tolerance leaves an error that changes with
    // the inputs: finite differences of loosely converged solves are off by far more than 1e-6.
    let (g, inputs, ys) = sellar_graph(gauss_seidel("sellar", 1e-6));
    let z1 = inputs[1];
    let mut prog = Program::compile(&g, &ys).unwrap();
    let h = 1e-5;
    let mut at = |v: f64| {
        prog.set(z1, &[v]).unwrap();
        prog.run().unwrap();
        prog.get(ys[0]).unwrap()[0]
    };
    let loose_fd = (at(5.0 + h) - at(5.0 - h)) / (2.0 * h);

    let tight = check_derivatives(&g, &ys, &inputs, &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(tight.passed, "{tight}");
    let exact = tight.reverse.get(0, 1);
    assert!(
        (loose_fd - exact).abs() > 1e-5 * exact.abs(),
        "loose solves: finite difference {loose_fd} vs exact {exact}"
    );
    // The same check without tight solves fails: the difference noise masks nothing here, it
    // exposes itself.
    let loose = CheckOptions { tight_solves: false, ..CheckOptions::rtol(1e-6) };
    let r = check_derivatives(&g, &ys, &inputs, &[], &loose).unwrap();
    assert!(!r.passed, "loose solves should fail the check: {r}");
}

// ---------------------------------------------------------------------------------------------
// Factorization reuse by the adjoint, in reverse and forward mode, and both in one program.

#[test]
fn adjoint_and_tangent_solves_reuse_the_factorization_of_the_solve() {
    let b = bratu(20, 4.0, Stencil::Slices, llt("bratu"));
    let mut g = b.g;
    let grad = derivative(&mut g, b.j, &[b.lambda]).unwrap()[0];
    let seed = g.constant(Array::scalar(1.0));
    let tangent = jvp(&mut g, &[b.j], &[b.lambda], &[seed]).unwrap()[0].unwrap();
    let bar = g.constant(Array::scalar(1.0));
    let f_bar = vjp(&mut g, &[b.j], &[bar], &[b.f]).unwrap()[0].unwrap();
    let mut prog = Program::compile(&g, &[b.j, grad, tangent, f_bar]).unwrap();
    for lambda in [4.0, 4.2, 4.4] {
        prog.set(b.lambda, &[lambda]).unwrap();
        prog.run().unwrap();
        let (dj_rev, dj_fwd) = (prog.get(grad).unwrap()[0], prog.get(tangent).unwrap()[0]);
        assert_close(dj_fwd, dj_rev, 1e-12, "forward and reverse dJ/dλ");
    }
    assert_eq!(prog.counter("implicit_solves"), 3);
    assert_eq!(prog.counter("factorizations_in_adjoint"), 0);
    // Per run: one adjoint solve for each of the two reverse sweeps (λ̄ and f̄) and one tangent
    // solve, all with the factorization Newton left at the solution.
    assert_eq!(prog.counter("adjoint_solves"), 9);
    assert_eq!(prog.counter("factorizations_in_solve"), prog.counter("newton_iterations") + 3);
}

/// A warm-started solve aims at the residual a cold solve would (tolerances relative to
/// `|R(guess)|` at the current parameters): re-running a converged program at the same or
/// nearby inputs must not chase the rounding floor (`atol` here is below it) and fail.
#[test]
fn a_warm_rerun_at_the_same_or_a_nearby_point_converges() {
    let b = bratu(100, 6.0, Stencil::SparseMatrix, llt("bratu"));
    let mut g = b.g;
    let grad = derivative(&mut g, b.j, &[b.lambda]).unwrap()[0];
    let mut prog = Program::compile(&g, &[b.j, grad]).unwrap();
    prog.run().unwrap();
    let first = prog.get(b.j).unwrap()[0];
    // A step of 1e-7 (a finite difference, a short optimizer step) fails in the same way;
    // 1e-2 away the warm residual is large enough for its rtol target to be reachable.
    prog.set(b.lambda, &[6.0 + 1e-7]).unwrap();
    prog.run().unwrap_or_else(|e| panic!("warm start at λ + 1e-7: {e}"));
    prog.set(b.lambda, &[6.0]).unwrap();
    prog.run().unwrap_or_else(|e| panic!("re-run at the same λ: {e}"));
    assert_close(prog.get(b.j).unwrap()[0], first, 1e-9, "same λ, same J");
}
