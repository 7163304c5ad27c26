//! Dense linear solves `x = A⁻¹·b` and `x = A⁻ᵀ·b` by LU with partial pivoting (faer), with
//! the factorization kept in the program's run state and shared by every solve with the same
//! matrix in one program: the transposed solve of the adjoint, the tangent solve of forward
//! mode, and their second-order rules factorize nothing more.
//!
//! # Using a dense solve in a model
//! `solve(g, a, b)` is all a model author writes. Its derivative rules build `LinearSolve`
//! operations with the same [`StateKey`], so in a compiled program they share one
//! [`DenseLuState`]: the first of them to run with a given `A` factorizes it, and every later
//! one whose `A` is bitwise the same reuses the factors (counters `linear_solve_factorizations`
//! and `linear_solve_reuses` of [`Program::counters`](anguilla_graph::Program::counters)). More
//! right-hand sides of the same matrix share the factorization too when passed as one `b` of
//! shape (n, k), or when built with [`solve_sharing`].
//!
//! Inside a [`scan`](anguilla_graph::scan) body the reverse sweep reuses the per-step
//! factorizations of the forward sweep when every step is stored (see
//! [`ScanOptions`](anguilla_graph::ScanOptions)): a gradient through an unsteady loop then costs
//! one factorization per step in total, the forward sweep's.
//!
//! Memory: a state keeps a copy of the factored `A` (to recognise it) and its LU factors,
//! `2·n²` floats, per distinct key in a program.

use super::einsum::einsum;
use anguilla_graph::{
    ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, OpState, Shape, ShapeError, Site, StateKey, Tangent,
    VarId, arity, scale,
};
use faer::dyn_stack::{MemStack, StackReq};
use faer::linalg::lu::partial_pivoting::{factor, solve as lu_solve};
use faer::perm::PermRef;
use faer::{Conj, MatMut, MatRef, Par};
use std::any::Any;
use std::mem::MaybeUninit;

/// Solution of a dense square system: `x = A⁻¹·b`, or `x = A⁻ᵀ·b` when `transposed`, for `A`
/// of shape (n, n) and `b` of shape (n,) or (n, k).
///
/// `A` is factorized by LU with partial pivoting (sequential) into the run state named by
/// `key`, unless that state already holds the factors of a bitwise-equal `A`. It counts as
/// singular when a pivot is not finite or `|u_ii| ≤ n·ε·max|A|`; that is an [`EvalError`] of
/// kind domain naming the pivot.
///
/// # Rules
/// - evaluate: `x = A⁻¹·b` (transposed: `x = A⁻ᵀ·b`)
/// - jvp: `x_dot = A⁻¹·(b_dot − A_dot·x)` (transposed: `A⁻ᵀ·(b_dot − A_dotᵀ·x)`), a solve with
///   the same key
/// - vjp: `b_bar = A⁻ᵀ·x_bar`, `A_bar = −b_bar·xᵀ` (transposed: `b_bar = A⁻¹·x_bar`,
///   `A_bar = −x·b_barᵀ`), the other solve with the same key
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSolve {
    /// Solve with `Aᵀ` instead of `A`.
    pub transposed: bool,
    /// The run state holding the factorization; solves with one key in one program share it.
    pub key: StateKey,
}

impl LinearSolve {
    /// A solve with a factorization state of its own.
    pub fn new(transposed: bool) -> Self {
        LinearSolve { transposed, key: StateKey::fresh() }
    }
}

/// The factorization a [`LinearSolve`] keeps in run state: a copy of the factored `A` (to
/// recognise it), its LU factors and pivots, and faer's workspace.
#[derive(Clone, Debug, Default)]
pub struct DenseLuState {
    n: usize,
    /// The factored matrix, row-major, when `valid`.
    a: Vec<f64>,
    /// The LU factors of `Aᵀ` (the row-major data of `A` read column-major), column-major.
    lu: Vec<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    valid: bool,
    /// faer's workspace, grown on demand (so runs after the first do not allocate).
    work: Vec<MaybeUninit<u8>>,
    factorizations: u64,
    reuses: u64,
}

/// A faer stack over `work`, grown to hold `req`.
fn stack(work: &mut Vec<MaybeUninit<u8>>, req: StackReq) -> &mut MemStack {
    let len = req.unaligned_bytes_required();
    if work.len() < len {
        work.resize(len, MaybeUninit::uninit());
    }
    MemStack::new(work)
}

impl DenseLuState {
    /// Makes the state hold the factors of `a` (n × n, row-major), factorizing only when the
    /// held ones belong to another matrix.
    ///
    /// # Errors
    /// A domain error when `a` is not finite or singular to working precision.
    fn factor(&mut self, a: &[f64], n: usize) -> Result<(), EvalError> {
        if self.valid && self.n == n && bitwise_eq(&self.a, a) {
            self.reuses += 1;
            return Ok(());
        }
        self.valid = false;
        if let Some(i) = a.iter().position(|v| !v.is_finite()) {
            return Err(EvalError::domain(format!("A[{}][{}] = {} is not finite", i / n, i % n, a[i])));
        }
        let a_max = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        self.n = n;
        self.a.clear();
        self.a.extend_from_slice(a);
        self.lu.clear();
        self.lu.extend_from_slice(a);
        self.perm.resize(n, 0);
        self.perm_inv.resize(n, 0);
        let par = Par::Seq;
        let stack = stack(&mut self.work, factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default()));
        // The row-major data of A, read column-major, is Aᵀ: factor that (no transposing copy)
        // and swap the roles of the two solves.
        let mut lu = MatMut::from_column_major_slice_mut(&mut self.lu, n, n);
        factor::lu_in_place(lu.as_mut(), &mut self.perm, &mut self.perm_inv, par, stack, Default::default());
        self.factorizations += 1;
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
        self.valid = true;
        Ok(())
    }

    /// Overwrites `rhs` (n × k, row-major) with `A⁻¹·rhs`, or `A⁻ᵀ·rhs` when `transposed`, for
    /// the held factors.
    fn solve(&mut self, rhs: &mut [f64], k: usize, transposed: bool) {
        let n = self.n;
        let par = Par::Seq;
        let req = if transposed {
            lu_solve::solve_in_place_scratch::<usize, f64>(n, k, par)
        } else {
            lu_solve::solve_transpose_in_place_scratch::<usize, f64>(n, k, par)
        };
        let stack = stack(&mut self.work, req);
        let lu = MatRef::from_column_major_slice(&self.lu, n, n);
        let p = PermRef::new_checked(&self.perm, &self.perm_inv, n);
        let rhs = MatMut::from_row_major_slice_mut(rhs, n, k);
        // The factors are of Aᵀ: a plain solve with them is a transposed solve with A.
        if transposed {
            lu_solve::solve_in_place_with_conj(lu, lu, p, Conj::No, rhs, par, stack);
        } else {
            lu_solve::solve_transpose_in_place_with_conj(lu, lu, p, Conj::No, rhs, par, stack);
        }
    }

    /// Numeric factorizations performed.
    pub fn factorizations(&self) -> u64 {
        self.factorizations
    }
}

fn bitwise_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl OpState for DenseLuState {
    fn reset(&mut self) {
        // The kept factors are a cache of a pure function of A: results never depend on them,
        // so there is nothing to forget.
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![("linear_solve_factorizations", self.factorizations), ("linear_solve_reuses", self.reuses)]
    }
    fn snapshot(&self) -> Option<Box<dyn OpState>> {
        // Counters stay with the original, so a restored snapshot counts only its own work.
        let mut copy = self.clone();
        copy.factorizations = 0;
        copy.reuses = 0;
        copy.work = Vec::new();
        Some(Box::new(copy))
    }
    fn absorb_counters(&mut self, other: &mut dyn OpState) {
        if let Some(o) = other.as_any_mut().downcast_mut::<DenseLuState>() {
            self.factorizations += std::mem::take(&mut o.factorizations);
            self.reuses += std::mem::take(&mut o.reuses);
        }
    }
    fn stored_len(&self) -> usize {
        self.a.len() + self.lu.len() + self.perm.len() + self.perm_inv.len()
    }
}

fn dims(inputs: &[Shape]) -> (usize, usize) {
    let n = inputs[0][0];
    let k = if inputs[1].rank() == 2 { inputs[1][1] } else { 1 };
    (n, k)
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
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (a, b) = (x[0], x[1]);
        let shapes = [Shape::from(a.shape), Shape::from(b.shape)];
        let (n, k) = dims(&shapes);
        let mut own = None;
        let st = match ctx.state::<DenseLuState>() {
            Some(st) => st,
            // Evaluated outside a program: a factorization of its own.
            None => own.insert(DenseLuState::default()),
        };
        st.factor(a.data, n)?;
        let out = &mut y[0].data;
        out.copy_from_slice(b.data);
        st.solve(out, k, self.transposed);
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
        // The same key: the tangent solve reuses this solve's factorization.
        Ok(vec![Some(g.apply1(self.clone(), &[a, rhs])?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(x_bar) = y_bar[0] else { return Ok(vec![None, None]) };
        let (a, x) = (at.input(0), at.output(0));
        // The same key: the adjoint solve reuses this solve's factorization.
        let b_bar = g.apply1(LinearSolve { transposed: !self.transposed, key: self.key }, &[a, x_bar])?;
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
    fn state_key(&self) -> Option<StateKey> {
        Some(self.key)
    }
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        Some(Box::new(DenseLuState::default()))
    }
    fn describe(&self) -> String {
        if self.transposed { "transposed".into() } else { String::new() }
    }
}

/// Adds `x = A⁻¹·b` for `A` (n, n) and `b` (n,) or (n, k); a singular `A` is an evaluation
/// error. Its derivatives reuse its factorization (see the module docs).
///
/// # Errors
/// [`GraphError::Shape`] when `A` is not square or `b` does not have `n` rows.
#[track_caller]
pub fn solve(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    g.apply1(LinearSolve::new(false), &[a, b])
}

/// Adds `x = A⁻ᵀ·b` for `A` (n, n) and `b` (n,) or (n, k) (the adjoint solve).
///
/// # Errors
/// As [`solve`].
#[track_caller]
pub fn solve_transposed(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    g.apply1(LinearSolve::new(true), &[a, b])
}

/// Adds a solve with `A` (or `Aᵀ` when `transposed`) that shares the factorization of the solve
/// `like` (a variable returned by [`solve`], [`solve_transposed`] or this function): in one
/// program, when both see bitwise the same `A`, only the first factorizes. For a second
/// right-hand side computed from the first solution.
///
/// # Errors
/// [`GraphError::Invalid`] when `like` is not the output of a solve; shape errors as
/// [`solve`].
#[track_caller]
pub fn solve_sharing(g: &mut Graph, like: VarId, a: VarId, b: VarId, transposed: bool) -> Result<VarId, GraphError> {
    g.check_var(like)?;
    let key = g
        .producer(like)
        .and_then(|(op, _)| g.op(op).as_any().downcast_ref::<LinearSolve>().map(|s| s.key))
        .ok_or_else(|| GraphError::Invalid(format!("solve_sharing: {} is not the result of a solve", g.label(like))))?;
    g.apply1(LinearSolve { transposed, key }, &[a, b])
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
                check_op(LinearSolve::new(transposed), &[a, b], Tol::default())
                    .unwrap_or_else(|m| panic!("n={n} k={k} transposed={transposed}: {m}"));
            }
        }
    }

    /// `linear_solve_factorizations` after one run of a program computing `of`.
    fn factorizations(g: &Graph, of: &[VarId]) -> (u64, u64) {
        let mut p = Program::compile(g, of).unwrap();
        p.run().unwrap();
        (p.counter("linear_solve_factorizations"), p.counter("linear_solve_reuses"))
    }

    #[test]
    fn derivatives_reuse_the_factorization_of_the_solve() {
        use anguilla_graph::{derivative, hvp, jvp};
        let n = 6;
        let mut g = Graph::new();
        let a = g.input_with("a", matrix(n, 3));
        let b = g.input_with("b", Array::vector(random_values(n, 4)));
        let x = solve(&mut g, a, b).unwrap();
        let x2 = crate::mul(&mut g, x, x).unwrap();
        let f = crate::sum_all(&mut g, x2).unwrap();
        assert_eq!(factorizations(&g, &[f]), (1, 0));
        // Reverse mode: the adjoint solve with Aᵀ reuses the factors.
        let grads = derivative(&mut g, f, &[a, b]).unwrap();
        assert_eq!(factorizations(&g, &[f, grads[0], grads[1]]), (1, 1));
        // Forward mode: the tangent solve reuses them too.
        let da = g.input_with("da", Array::new([n, n], random_values(n * n, 5)));
        let db = g.input_with("db", Array::vector(random_values(n, 6)));
        let t = jvp(&mut g, &[x], &[a, b], &[da, db]).unwrap()[0].unwrap();
        assert_eq!(factorizations(&g, &[x, t]), (1, 1));
        // Second order (forward over reverse): every solve of the Hessian-vector product too.
        let h = hvp(&mut g, f, &[a, b], &[da, db]).unwrap();
        let (count, reuses) = factorizations(&g, &[f, h[0], h[1]]);
        assert_eq!(count, 1, "{reuses} reuses");
        assert!(reuses >= 3, "{reuses} reuses");
        // A second run with a new matrix factorizes it once; with the same matrix, never.
        let mut p = Program::compile(&g, &[f, grads[0], grads[1]]).unwrap();
        p.run().unwrap();
        p.run().unwrap();
        assert_eq!(p.counter("linear_solve_factorizations"), 1);
        p.set(a, &matrix(n, 9).data).unwrap();
        p.run().unwrap();
        assert_eq!(p.counter("linear_solve_factorizations"), 2);
    }

    #[test]
    fn solve_sharing_factorizes_once_for_two_right_hand_sides() {
        let n = 5;
        let mut g = Graph::new();
        let a = g.input_with("a", matrix(n, 11));
        let b = g.input_with("b", Array::vector(random_values(n, 12)));
        let x = solve(&mut g, a, b).unwrap();
        let y = solve_sharing(&mut g, x, a, x, true).unwrap();
        let mut p = Program::compile(&g, &[y]).unwrap();
        p.run().unwrap();
        assert_eq!(p.counter("linear_solve_factorizations"), 1);
        let am = DMatrix::from_row_slice(n, n, &matrix(n, 11).data);
        let bm = DVector::from_vec(random_values(n, 12));
        let want = am.transpose().lu().solve(&am.lu().solve(&bm).unwrap()).unwrap();
        for (got, w) in p.get(y).unwrap().iter().zip(want.iter()) {
            assert!((got - w).abs() < 1e-12 * (1.0 + w.abs()), "{got} vs {w}");
        }
        let e = solve_sharing(&mut g, b, a, b, false).unwrap_err().to_string();
        assert!(e.contains("is not the result of a solve"), "{e}");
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
