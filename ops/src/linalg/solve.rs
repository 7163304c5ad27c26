//! Dense linear solves `x = A⁻¹·b` and `x = A⁻ᵀ·b` by LU with partial pivoting (faer), in the
//! program's scratch so runs do not allocate.

use super::einsum::einsum;
use anguilla_graph::{
    ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId, arity,
    scale,
};
use faer::dyn_stack::{MemStack, StackReq};
use faer::linalg::lu::partial_pivoting::{factor, solve as lu_solve};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Conj, MatMut, MatRef, Par};
use std::mem::MaybeUninit;

/// Solution of a dense square system: `x = A⁻¹·b`, or `x = A⁻ᵀ·b` when `transposed`, for `A`
/// of shape (n, n) and `b` of shape (n,) or (n, k).
///
/// `A` is factorized on every evaluation (LU with partial pivoting, sequential). It counts as
/// singular when a pivot is not finite or `|u_ii| ≤ n·ε·max|A|`; that is an
/// [`EvalError`] of kind domain naming the pivot.
///
/// # Rules
/// - evaluate: `x = A⁻¹·b` (transposed: `x = A⁻ᵀ·b`)
/// - jvp: `x_dot = A⁻¹·(b_dot − A_dot·x)` (transposed: `A⁻ᵀ·(b_dot − A_dotᵀ·x)`)
/// - vjp: `b_bar = A⁻ᵀ·x_bar`, `A_bar = −b_bar·xᵀ` (transposed: `b_bar = A⁻¹·x_bar`,
///   `A_bar = −x·b_barᵀ`)
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSolve {
    /// Solve with `Aᵀ` instead of `A`.
    pub transposed: bool,
}

fn dims(inputs: &[Shape]) -> (usize, usize) {
    let n = inputs[0][0];
    let k = if inputs[1].rank() == 2 { inputs[1][1] } else { 1 };
    (n, k)
}

/// Bytes of faer workspace besides the LU matrix: the two permutations and the larger of the
/// factorization and solve workspaces.
fn workspace(n: usize, k: usize) -> StackReq {
    let par = Par::Seq;
    let perms = StackReq::new::<usize>(n).and(StackReq::new::<usize>(n));
    let lu = factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default());
    let s = lu_solve::solve_in_place_scratch::<usize, f64>(n, k, par);
    let st = lu_solve::solve_transpose_in_place_scratch::<usize, f64>(n, k, par);
    perms.and(lu.or(s).or(st))
}

/// Views `f64` scratch as bytes for faer's `MemStack`.
fn as_bytes(s: &mut [f64]) -> &mut [MaybeUninit<u8>] {
    // SAFETY: `MaybeUninit<u8>` has size and alignment 1 and accepts any byte, the byte length is
    // exactly the slice's, and the `f64` view is mutably borrowed (unused) while this one lives.
    // faer only writes initialized values (indices and floats) through it, and `f64` has no
    // invalid bit patterns, so the scratch stays valid `f64`s afterwards.
    unsafe { std::slice::from_raw_parts_mut(s.as_mut_ptr().cast::<MaybeUninit<u8>>(), std::mem::size_of_val(s)) }
}

impl Op for LinearSolve {
    fn name(&self) -> &'static str {
        "solve"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [a, b] = arity::<2>(self, inputs)?;
        if a.rank() != 2 || a[0] != a[1] {
            return Err(ShapeError::new(format!("A must be a square matrix (n, n), found {a}")));
        }
        let n = a[0];
        if b.rank() == 0 || b.rank() > 2 || b[0] != n {
            return Err(ShapeError::new(format!("expected b of shape ({n},) or ({n}, k) for A {a}, found {b}")));
        }
        Ok(vec![b.clone()])
    }
    fn scratch_len(&self, inputs: &[Shape]) -> usize {
        let (n, k) = dims(inputs);
        n * n + workspace(n, k).unaligned_bytes_required().div_ceil(8)
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (a, b) = (x[0], x[1]);
        let n = a.shape[0];
        let k = if b.shape.len() == 2 { b.shape[1] } else { 1 };
        if let Some(i) = a.data.iter().position(|v| !v.is_finite()) {
            return Err(EvalError::domain(format!("A[{}][{}] = {} is not finite", i / n, i % n, a.data[i])));
        }
        let a_max = a.data.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (lu, rest) = ctx.scratch.split_at_mut(n * n);
        // The row-major data of A, read column-major, is Aᵀ: factor that (no transposing copy)
        // and swap the roles of the two solves.
        lu.copy_from_slice(a.data);
        let stack = MemStack::new(as_bytes(rest));
        let (mut perm, stack) = stack.make_with(n, |_| 0usize);
        let (mut perm_inv, stack) = stack.make_with(n, |_| 0usize);
        let mut lu = MatMut::from_column_major_slice_mut(lu, n, n);
        let (_, p) = factor::lu_in_place(lu.rb_mut(), &mut perm, &mut perm_inv, Par::Seq, stack, Default::default());
        let tiny = n as f64 * f64::EPSILON * a_max;
        for i in 0..n {
            let u = lu[(i, i)];
            if !u.is_finite() || u.abs() <= tiny {
                return Err(EvalError::domain(format!(
                    "A ({n}, {n}) is singular to working precision: pivot {i} of the LU factorization is {u:e} \
                     (max |A| = {a_max:e})"
                )));
            }
        }
        let out = &mut y[0].data;
        out.copy_from_slice(b.data);
        let rhs = MatMut::from_row_major_slice_mut(out, n, k);
        let lu: MatRef<'_, f64> = lu.rb();
        if self.transposed {
            lu_solve::solve_in_place_with_conj(lu, lu, p, Conj::No, rhs, Par::Seq, stack);
        } else {
            lu_solve::solve_transpose_in_place_with_conj(lu, lu, p, Conj::No, rhs, Par::Seq, stack);
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let (a, x) = (at.input(0), at.output(0));
        let matrix_rhs = at.input_shape(1).rank() == 2;
        let ax = match x_dot[0] {
            None => None,
            Some(a_dot) => {
                let spec = match (self.transposed, matrix_rhs) {
                    (false, false) => "ij,j->i",
                    (false, true) => "ij,jk->ik",
                    (true, false) => "ji,j->i",
                    (true, true) => "ji,jk->ik",
                };
                Some(einsum(g, spec, &[a_dot, x])?)
            }
        };
        let rhs = match (x_dot[1], ax) {
            (None, None) => return Ok(vec![None]),
            (Some(b_dot), None) => b_dot,
            (None, Some(t)) => scale(g, t, -1.0)?,
            (Some(b_dot), Some(t)) => crate::sub(g, b_dot, t)?,
        };
        Ok(vec![Some(g.apply1(self.clone(), &[a, rhs])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(x_bar) = y_bar[0] else { return Ok(vec![None, None]) };
        let (a, x) = (at.input(0), at.output(0));
        let b_bar = g.apply1(LinearSolve { transposed: !self.transposed }, &[a, x_bar])?;
        let a_bar = if wanted[0] {
            let spec = if at.input_shape(1).rank() == 2 { "ik,jk->ij" } else { "i,j->ij" };
            let (p, q) = if self.transposed { (x, b_bar) } else { (b_bar, x) };
            let t = einsum(g, spec, &[p, q])?;
            Some(scale(g, t, -1.0)?)
        } else {
            None
        };
        Ok(vec![a_bar, wanted[1].then_some(b_bar)])
    }
    fn describe(&self) -> String {
        if self.transposed { "transposed".into() } else { String::new() }
    }
}

/// Adds `x = A⁻¹·b` for `A` (n, n) and `b` (n,) or (n, k); a singular `A` is an evaluation
/// error.
///
/// # Errors
/// [`GraphError::Shape`] when `A` is not square or `b` does not have `n` rows.
#[track_caller]
pub fn solve(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    g.apply1(LinearSolve { transposed: false }, &[a, b])
}

/// Adds `x = A⁻ᵀ·b` for `A` (n, n) and `b` (n,) or (n, k) (the adjoint solve).
///
/// # Errors
/// As [`solve`].
#[track_caller]
pub fn solve_transposed(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    g.apply1(LinearSolve { transposed: true }, &[a, b])
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, Program};
    use nalgebra::{DMatrix, DVector};

    /// A random diagonally dominant (well conditioned) matrix.
    fn matrix(n: usize, seed: u64) -> Array {
        let mut v = random_values(n * n, seed);
        for i in 0..n {
            v[i * n + i] += n as f64 + 1.0;
        }
        Array::new([n, n], v)
    }

    fn run(a: Array, b: Array, transposed: bool) -> Result<Vec<f64>, EvalError> {
        let mut g = Graph::new();
        let (av, bv) = (g.input_with("a", a), g.input_with("b", b));
        let x = if transposed { solve_transposed(&mut g, av, bv) } else { solve(&mut g, av, bv) }.unwrap();
        let mut p = Program::compile(&g, &[x]).unwrap();
        p.run()?;
        Ok(p.get(x).unwrap().to_vec())
    }

    #[test]
    fn solutions_match_nalgebra() {
        for n in [1, 3, 7, 40] {
            for k in [0, 2] {
                let a = matrix(n, n as u64);
                let b = if k == 0 {
                    Array::vector(random_values(n, 5))
                } else {
                    Array::new([n, k], random_values(n * k, 6))
                };
                let am = DMatrix::from_row_slice(n, n, &a.data);
                let cols = k.max(1);
                let bm = DMatrix::from_row_slice(n, cols, &b.data);
                for transposed in [false, true] {
                    let m = if transposed { am.transpose() } else { am.clone() };
                    let want = m.lu().solve(&bm).unwrap();
                    let got = run(a.clone(), b.clone(), transposed).unwrap();
                    for i in 0..n {
                        for j in 0..cols {
                            let (x, w) = (got[i * cols + j], want[(i, j)]);
                            assert!((x - w).abs() < 1e-12 * (1.0 + w.abs()), "n={n} k={k} t={transposed}: {x} vs {w}");
                        }
                    }
                }
            }
        }
        let x = run(Array::new([2, 2], vec![2.0, 1.0, 1.0, 3.0]), Array::vector(vec![3.0, 5.0]), false).unwrap();
        let want = DVector::from_vec(vec![0.8, 1.4]);
        assert!((x[0] - want[0]).abs() < 1e-15 && (x[1] - want[1]).abs() < 1e-15, "{x:?}");
    }

    #[test]
    fn solve_passes_check_op_first_and_second_order() {
        for transposed in [false, true] {
            for (n, k) in [(1, 0), (3, 0), (3, 2), (4, 1)] {
                let a = matrix(n, 10 + n as u64);
                let b = if k == 0 {
                    Array::vector(random_values(n, 20))
                } else {
                    Array::new([n, k], random_values(n * k, 21))
                };
                check_op(LinearSolve { transposed }, &[a, b], Tol::default())
                    .unwrap_or_else(|m| panic!("n={n} k={k} transposed={transposed}: {m}"));
            }
        }
    }

    #[test]
    fn singular_and_misshapen_systems_are_errors() {
        let a = Array::new([3, 3], vec![1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 1.0]);
        let e = run(a, Array::vector(vec![1.0, 2.0, 3.0]), false).unwrap_err().to_string();
        assert!(
            e.starts_with("solve (op0, built at") && e.contains("A (3, 3) is singular to working precision"),
            "{e}"
        );
        let z = run(Array::zeros([2, 2]), Array::vector(vec![1.0, 2.0]), true).unwrap_err().to_string();
        assert!(z.contains("singular"), "{z}");
        let nan = run(Array::new([1, 1], vec![f64::NAN]), Array::vector(vec![1.0]), false).unwrap_err().to_string();
        assert!(nan.contains("A[0][0] = NaN is not finite"), "{nan}");
        let mut g = Graph::new();
        let a = g.input("a", [3, 2]);
        let b = g.input("b", [3]);
        let e = solve(&mut g, a, b).unwrap_err().to_string();
        assert!(e.contains("solve") && e.contains("A must be a square matrix (n, n), found (3, 2)"), "{e}");
        let a = g.input("a2", [3, 3]);
        let b = g.input("b2", [4, 2]);
        let e = solve(&mut g, a, b).unwrap_err().to_string();
        assert!(e.contains("expected b of shape (3,) or (3, k) for A (3, 3), found (4, 2)"), "{e}");
    }
}
