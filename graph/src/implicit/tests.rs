//! Tests of implicit operations with a small dense Newton and LU written here, so the graph
//! crate is tested without the solvers crate (which has the real ones).

use super::*;
use crate::autodiff::derivative;
use crate::check::{CheckOptions, check_derivatives};
use crate::error::{EvalError, FailureReason, SolveFailure};
use crate::linear::{Factorization, LinearError, SparsityPattern};
use crate::nonlinear::{NonlinearSystem, SolveContext, SolveReport};
use crate::op::{Dependence, EvalCtx, Op, Site, Tangent};
use crate::structural::{Add, Scale, add};
use crate::{ArrayMut, ArrayRef, ShapeError};

/// Dense LU with partial pivoting on a copy of the CSC values.
#[derive(Debug)]
struct DenseLu {
    pattern: SparsityPattern,
    lu: Vec<f64>,
    piv: Vec<usize>,
    count: usize,
}

impl Factorization for DenseLu {
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError> {
        let n = self.pattern.nrows;
        self.lu = vec![0.0; n * n];
        for c in 0..n {
            let range = self.pattern.col_starts[c]..self.pattern.col_starts[c + 1];
            for (&r, &v) in self.pattern.row_indices[range.clone()].iter().zip(&values[range]) {
                self.lu[r * n + c] = v;
            }
        }
        self.piv = (0..n).collect();
        for k in 0..n {
            let p = (k..n).max_by(|&a, &b| self.lu[a * n + k].abs().total_cmp(&self.lu[b * n + k].abs())).unwrap();
            if self.lu[p * n + k] == 0.0 {
                return Err(LinearError::Singular(format!("zero pivot in column {k}")));
            }
            if p != k {
                for j in 0..n {
                    self.lu.swap(k * n + j, p * n + j);
                }
                self.piv.swap(k, p);
            }
            for i in k + 1..n {
                let f = self.lu[i * n + k] / self.lu[k * n + k];
                self.lu[i * n + k] = f;
                for j in k + 1..n {
                    self.lu[i * n + j] -= f * self.lu[k * n + j];
                }
            }
        }
        self.count += 1;
        Ok(())
    }
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        let n = self.pattern.nrows;
        let b: Vec<f64> = self.piv.iter().map(|&p| rhs[p]).collect();
        rhs.copy_from_slice(&b);
        for i in 0..n {
            for j in 0..i {
                rhs[i] -= self.lu[i * n + j] * rhs[j];
            }
        }
        for i in (0..n).rev() {
            for j in i + 1..n {
                rhs[i] -= self.lu[i * n + j] * rhs[j];
            }
            rhs[i] /= self.lu[i * n + i];
        }
        Ok(())
    }
    fn solve_transpose_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        let n = self.pattern.nrows;
        // (PA)ᵀ = AᵀPᵀ = (LU)ᵀ = UᵀLᵀ, so Aᵀx = b  ⇔  UᵀLᵀ(Px) = b.
        for i in 0..n {
            for j in 0..i {
                rhs[i] -= self.lu[j * n + i] * rhs[j];
            }
            rhs[i] /= self.lu[i * n + i];
        }
        for i in (0..n).rev() {
            for j in i + 1..n {
                rhs[i] -= self.lu[j * n + i] * rhs[j];
            }
        }
        let mut x = vec![0.0; n];
        for (k, &p) in self.piv.iter().enumerate() {
            x[p] = rhs[k];
        }
        rhs.copy_from_slice(&x);
        Ok(())
    }
    fn n_factorizations(&self) -> usize {
        self.count
    }
}

#[derive(Debug)]
struct TestLu;

impl LinearSolver for TestLu {
    fn name(&self) -> &'static str {
        "test_dense_lu"
    }
    fn analyze(&self, pattern: &SparsityPattern) -> Result<Box<dyn Factorization>, LinearError> {
        Ok(Box::new(DenseLu { pattern: pattern.clone(), lu: vec![], piv: vec![], count: 0 }))
    }
}

/// Plain Newton with a backtracking step on ‖R‖.
#[derive(Debug)]
struct TestNewton {
    max_iterations: usize,
}

impl NonlinearSolver for TestNewton {
    fn name(&self) -> &'static str {
        "test_newton"
    }
    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        let n = system.len();
        let mut r = vec![0.0; n];
        let fail = |reason, it, history: &[f64], detail: String| SolveFailure {
            operation: String::new(),
            reason,
            iterations: it,
            residual_history: history.to_vec(),
            worst_entries: vec![],
            detail,
        };
        let norm = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
        system.residual(y, &mut r).map_err(|e| fail(FailureReason::NonFiniteResidual, 0, &[], e.to_string()))?;
        let mut history = vec![norm(&r)];
        let tol = if ctx.tight { 1e-14 } else { 1e-11 };
        for it in 1..=self.max_iterations {
            if history[it - 1] <= tol * history[0].max(1.0) {
                return Ok(SolveReport {
                    iterations: it - 1,
                    residual_norm: history[it - 1],
                    residual_history: history,
                    factorizations: it - 1,
                });
            }
            system
                .factor_jacobian(y)
                .map_err(|e| fail(FailureReason::SingularJacobian, it, &history, e.to_string()))?;
            let mut dy = r.clone();
            system.solve(&mut dy).map_err(|e| fail(FailureReason::SingularJacobian, it, &history, e.to_string()))?;
            let y0 = y.to_vec();
            let mut step = 1.0;
            loop {
                for i in 0..n {
                    y[i] = y0[i] - step * dy[i];
                }
                if system.residual(y, &mut r).is_ok() && norm(&r) < history[it - 1] {
                    break;
                }
                step *= 0.5;
                if step < 1e-10 {
                    return Err(fail(FailureReason::LineSearchFailed, it, &history, String::new()));
                }
            }
            history.push(norm(&r));
        }
        Err(fail(FailureReason::NotConverged, self.max_iterations, &history, String::new()))
    }
}

fn options(name: &str) -> ImplicitOptions {
    ImplicitOptions::new(name, Arc::new(TestNewton { max_iterations: 50 }), Arc::new(TestLu))
}

/// `y = a · b` elementwise (a local multiply op so the graph crate's tests need no ops crate);
/// `Times` provides local Jacobian values, `TimesOpaque` does not (forcing colored assembly).
#[derive(Debug, Clone)]
struct Times;

#[derive(Debug, Clone)]
struct TimesOpaque;

impl Op for TimesOpaque {
    fn name(&self) -> &'static str {
        "times_opaque"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        Times.infer(inputs)
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        Times.evaluate(x, y, ctx)
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Times.jvp(g, at, x_dot)
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Times.vjp(g, at, y_bar, wanted)
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
}

impl Op for Times {
    fn name(&self) -> &'static str {
        "times"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        crate::op::arity::<2>(self, inputs)?;
        Ok(vec![crate::op::same_shapes(self, inputs)?])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        for ((o, a), b) in y[0].data.iter_mut().zip(x[0].data).zip(x[1].data) {
            *o = a * b;
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let a = x_dot[0].map(|t| g.apply1(Times, &[t, at.input(1)])).transpose()?;
        let b = x_dot[1].map(|t| g.apply1(Times, &[at.input(0), t])).transpose()?;
        Ok(vec![crate::structural::add_tangents(g, a, b)?])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(t) = y_bar[0] else { return Ok(vec![None, None]) };
        let a = if wanted[0] { Some(g.apply1(Times, &[t, at.input(1)])?) } else { None };
        let b = if wanted[1] { Some(g.apply1(Times, &[at.input(0), t])?) } else { None };
        Ok(vec![a, b])
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        input: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.copy_from_slice(x[1 - input].data);
        Some(Ok(()))
    }
}

fn times(g: &mut Graph, a: VarId, b: VarId) -> VarId {
    g.apply1(Times, &[a, b]).unwrap()
}

/// The cubic `y³ + x·y − p = 0`, solved for y.
fn cubic(g: &mut Graph, x: VarId, p: VarId) -> VarId {
    cubic_with(g, x, p, options("cubic"))
}

/// [`cubic`] with the given options (its solver, say).
fn cubic_with(g: &mut Graph, x: VarId, p: VarId, options: ImplicitOptions) -> VarId {
    implicit(
        g,
        &[x, p],
        &[Array::scalar(1.0)],
        |s, y, q| {
            let y2 = times(s, y[0], y[0]);
            let y3 = times(s, y2, y[0]);
            let xy = times(s, q[0], y[0]);
            let a = add(s, y3, xy)?;
            let mp = s.apply1(Scale { factor: -1.0 }, &[q[1]])?;
            Ok(vec![add(s, a, mp)?])
        },
        options,
    )
    .unwrap()[0]
}

#[test]
fn scalar_implicit_function_and_its_derivatives() {
    let mut g = Graph::new();
    let x = g.input_with("x", Array::scalar(2.0));
    let p = g.input_with("p", Array::scalar(3.0));
    let y = cubic(&mut g, x, p);
    let mut prog = Program::compile(&g, &[y]).unwrap();
    prog.run().unwrap();
    let yv = prog.get(y).unwrap()[0];
    assert!((yv.powi(3) + 2.0 * yv - 3.0).abs() < 1e-12, "y = {yv}");
    assert!((yv - 1.0).abs() < 1e-12);
    // dy/dp = 1/(3y² + x), dy/dx = −y/(3y² + x).
    let grads = derivative(&mut g, y, &[x, p]).unwrap();
    let mut prog = Program::compile(&g, &grads).unwrap();
    prog.run().unwrap();
    assert!((prog.get(grads[0]).unwrap()[0] + 1.0 / 5.0).abs() < 1e-12);
    assert!((prog.get(grads[1]).unwrap()[0] - 1.0 / 5.0).abs() < 1e-12);
    assert_eq!(prog.counter("factorizations_in_adjoint"), 0);
    let r = check_derivatives(&g, &[y], &[x, p], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(r.passed, "{r}");
    // Second derivatives: the Jacobian of the gradient against differences of the gradient.
    let r = check_derivatives(&g, &grads, &[x, p], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(r.passed, "{r}");
}

#[test]
fn vector_implicit_function_with_coupled_states() {
    // y0 + y0·y1 − p0 = 0, y1·y1 + y0 − p1 = 0 as two states.
    let mut g = Graph::new();
    let p0 = g.input_with("p0", Array::vector(vec![2.0, 3.0]));
    let p1 = g.input_with("p1", Array::vector(vec![5.0, 4.0]));
    let ys = implicit(
        &mut g,
        &[p0, p1],
        &[Array::vector(vec![1.0, 1.0]), Array::vector(vec![2.0, 2.0])],
        |s, y, q| {
            let y01 = times(s, y[0], y[1]);
            let a = add(s, y[0], y01)?;
            let m0 = s.apply1(Scale { factor: -1.0 }, &[q[0]])?;
            let r0 = add(s, a, m0)?;
            let y11 = times(s, y[1], y[1]);
            let b = add(s, y11, y[0])?;
            let m1 = s.apply1(Scale { factor: -1.0 }, &[q[1]])?;
            let r1 = add(s, b, m1)?;
            Ok(vec![r0, r1])
        },
        options("pair"),
    )
    .unwrap();
    let total = add(&mut g, ys[0], ys[1]).unwrap();
    let r = check_derivatives(&g, &[ys[0], ys[1], total], &[p0, p1], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(r.passed, "{r}");
    let grads = {
        let w = g.constant(Array::vector(vec![0.7, -1.3]));
        let weighted = times(&mut g, total, w);
        let sum = g.apply1(Add, &[weighted, weighted]).unwrap();
        let seed = g.constant(Array::vector(vec![1.0, 1.0]));
        crate::autodiff::vjp(&mut g, &[sum], &[seed], &[p0, p1]).unwrap().into_iter().flatten().collect::<Vec<_>>()
    };
    let r = check_derivatives(&g, &grads, &[p0, p1], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(r.passed, "{r}");
}

#[test]
fn nested_implicit_operation_inside_a_residual() {
    // Outer: z − y(z, p)·2 + p = 0... with inner y solving y³ + z·y − p = 0.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(3.0));
    let z = implicit(
        &mut g,
        &[p],
        &[Array::scalar(1.0)],
        |s, z, q| {
            let y = cubic(s, z[0], q[0]);
            let two_y = s.apply1(Scale { factor: -2.0 }, &[y])?;
            let a = add(s, z[0], two_y)?;
            let b = s.apply1(Scale { factor: 0.5 }, &[q[0]])?;
            Ok(vec![add(s, a, b)?])
        },
        options("outer"),
    )
    .unwrap()[0];
    let r = check_derivatives(&g, &[z], &[p], &[], &CheckOptions::rtol(1e-6)).unwrap();
    assert!(r.passed, "{r}");
    let dz = derivative(&mut g, z, &[p]).unwrap();
    let r = check_derivatives(&g, &dz, &[p], &[], &CheckOptions::rtol(1e-5)).unwrap();
    assert!(r.passed, "{r}");
}

#[test]
fn failures_are_typed_and_name_the_operation() {
    // y² + 1 = 0 has no real root.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(1.0));
    let y = implicit(
        &mut g,
        &[p],
        &[Array::scalar(0.5)],
        |s, y, q| {
            let y2 = s.apply1(TimesOpaque, &[y[0], y[0]])?;
            Ok(vec![add(s, y2, q[0])?])
        },
        ImplicitOptions::new("no_root", Arc::new(TestNewton { max_iterations: 5 }), Arc::new(TestLu)),
    )
    .unwrap()[0];
    let mut prog = Program::compile(&g, &[y]).unwrap();
    let e = prog.run().unwrap_err();
    let f = e.solve_failure().expect("a solve failure");
    assert_eq!(f.operation, "no_root");
    assert!(matches!(f.reason, FailureReason::NotConverged | FailureReason::LineSearchFailed), "{f}");
    assert!(e.to_string().contains("implicit (op"), "{e}");
}

#[test]
fn residual_must_not_capture_outer_inputs() {
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(1.0));
    let e = implicit(
        &mut g,
        &[p],
        &[Array::scalar(0.5)],
        |s, y, _| {
            let stray = s.input("stray", Shape::scalar());
            Ok(vec![add(s, y[0], stray)?])
        },
        options("bad"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("uses stray"), "{e}");
}

#[test]
fn local_and_colored_assembly_agree() {
    // The same coupled system, once with local Jacobians throughout and once with an op that
    // provides none (colored forward runs).
    let solve = |opaque: bool| {
        let mut g = Graph::new();
        let p = g.input_with("p", Array::vector(vec![2.0, 3.0, 1.5]));
        let y = implicit(
            &mut g,
            &[p],
            &[Array::vector(vec![1.0, 1.0, 1.0])],
            |s, y, q| {
                let yy = if opaque { s.apply1(TimesOpaque, &[y[0], y[0]])? } else { times(s, y[0], y[0]) };
                let a = add(s, yy, y[0])?;
                let m = s.apply1(Scale { factor: -1.0 }, &[q[0]])?;
                Ok(vec![add(s, a, m)?])
            },
            options("local"),
        )
        .unwrap()[0];
        let mut prog = Program::compile(&g, &[y]).unwrap();
        prog.run().unwrap();
        let colors = prog.counter("jacobian_colors");
        let r = check_derivatives(&g, &[y], &[p], &[], &CheckOptions::rtol(1e-6)).unwrap();
        assert!(r.passed, "{r}");
        (prog.get(y).unwrap().to_vec(), colors)
    };
    let (a, colors_local) = solve(false);
    let (b, colors_colored) = solve(true);
    assert_eq!(colors_local, 0, "local accumulation needs no forward runs");
    assert_eq!(colors_colored, 1, "a diagonal Jacobian needs one color");
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-13);
    }
}

/// `y = √a`, a domain error for `a < 0` (to make states that cannot be evaluated); its rules
/// decline, as the predictor tests take no derivatives.
#[derive(Debug, Clone)]
struct SqrtOrFail;

impl Op for SqrtOrFail {
    fn name(&self) -> &'static str {
        "sqrt_or_fail"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [a] = crate::op::arity::<1>(self, inputs)?;
        Ok(vec![a.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        for (o, &a) in y[0].data.iter_mut().zip(x[0].data) {
            if a < 0.0 {
                return Err(EvalError::domain(format!("sqrt_or_fail: negative argument {a}")));
            }
            *o = a.sqrt();
        }
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, at: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(GraphError::NotDifferentiable {
            op: self.name().into(),
            op_id: Some(at.op()),
            reason: "a test operation".into(),
        })
    }
    fn vjp(&self, _: &mut Graph, at: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(GraphError::NotDifferentiable {
            op: self.name().into(),
            op_id: Some(at.op()),
            reason: "a test operation".into(),
        })
    }
    fn dependence(&self, _: usize, _: usize, _: &[Shape]) -> Dependence {
        Dependence::Diagonal
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        x: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        for (v, &a) in values.iter_mut().zip(x[0].data) {
            *v = 0.5 / a.sqrt();
        }
        Some(Ok(()))
    }
}

/// `x·y − p = 0` (the solution `y = p/x` is linear along lines of constant `x`), with the
/// given predictor.
fn linear_path(g: &mut Graph, x: VarId, p: VarId, predictor: Predictor) -> VarId {
    let mut opts = options("linear_path");
    opts.predictor = predictor;
    implicit(
        g,
        &[x, p],
        &[Array::scalar(0.0)],
        |s, y, q| {
            let xy = times(s, q[0], y[0]);
            let mp = s.apply1(Scale { factor: -1.0 }, &[q[1]])?;
            Ok(vec![add(s, xy, mp)?])
        },
        opts,
    )
    .unwrap()[0]
}

/// Solves at `p` and returns `(y, Newton iterations of this solve)`.
fn solve_at(prog: &mut Program, x: (VarId, f64), p: (VarId, f64), y: VarId) -> (f64, u64) {
    let before = prog.counter("newton_iterations");
    prog.set(x.0, &[x.1]).unwrap();
    prog.set(p.0, &[p.1]).unwrap();
    prog.run().unwrap();
    (prog.get(y).unwrap()[0], prog.counter("newton_iterations") - before)
}

#[test]
fn the_secant_predictor_follows_a_linear_path_without_iterations() {
    for predictor in [Predictor::Secant, Predictor::LastState] {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::scalar(2.0));
        let p = g.input_with("p", Array::scalar(0.0));
        let y = linear_path(&mut g, x, p, predictor);
        let mut prog = Program::compile(&g, &[y]).unwrap();
        solve_at(&mut prog, (x, 2.0), (p, 1.0), y);
        solve_at(&mut prog, (x, 2.0), (p, 2.0), y);
        // Doubling the increment: t = 2, and the extrapolation is the solution.
        let (value, iterations) = solve_at(&mut prog, (x, 2.0), (p, 4.0), y);
        assert!((value - 2.0).abs() < 1e-12, "{value}");
        assert_eq!(iterations == 0, predictor == Predictor::Secant, "{predictor:?}: {iterations} iterations");
        // Off the line through the last two parameter vectors: the last state is the start.
        let (value, iterations) = solve_at(&mut prog, (x, 4.0), (p, 6.0), y);
        assert!((value - 1.5).abs() < 1e-12, "{value}");
        assert!(iterations >= 1);
        // Repeating a solve at the same parameters keeps the history (no zero-length secant).
        let (value, iterations) = solve_at(&mut prog, (x, 4.0), (p, 6.0), y);
        assert_eq!((value, iterations), (1.5, 0));
        // After a reset there is no history, and the first solve starts from the guess.
        prog.reset_state();
        let (value, _) = solve_at(&mut prog, (x, 4.0), (p, 8.0), y);
        assert!((value - 2.0).abs() < 1e-12, "{value}");
    }
}

#[test]
fn the_secant_predictor_falls_back_to_the_last_state_when_its_state_cannot_be_evaluated() {
    // √y − p = 0, y = p²: from p = 1, 0.8 to 0.2 the secant (t = 3) predicts y = −0.44.
    let mut g = Graph::new();
    let p = g.input_with("p", Array::scalar(1.0));
    let mut opts = options("sqrt_path");
    opts.predictor = Predictor::Secant;
    let y = implicit(
        &mut g,
        &[p],
        &[Array::scalar(1.0)],
        |s, y, q| {
            let root = s.apply1(SqrtOrFail, &[y[0]])?;
            let mp = s.apply1(Scale { factor: -1.0 }, &[q[0]])?;
            Ok(vec![add(s, root, mp)?])
        },
        opts,
    )
    .unwrap()[0];
    let mut prog = Program::compile(&g, &[y]).unwrap();
    for (pv, expected) in [(1.0, 1.0), (0.8, 0.64), (0.2, 0.04)] {
        prog.set(p, &[pv]).unwrap();
        prog.run().unwrap();
        let value = prog.get(y).unwrap()[0];
        assert!((value - expected).abs() < 1e-10, "p = {pv}: y = {value}");
    }
}

#[test]
fn a_saved_state_set_as_the_warm_start_resumes_the_path_as_if_never_interrupted() {
    // The path p = 1, 2, 3 of the cubic, run through, against a fresh program given the state
    // saved at p = 2: the solve at p = 3 starts from the same state and gives the same bits.
    let mut g = Graph::new();
    let x = g.input_with("x", Array::scalar(2.0));
    let p = g.input_with("p", Array::scalar(0.0));
    let y = cubic(&mut g, x, p);
    let mut through = Program::compile(&g, &[y]).unwrap();
    solve_at(&mut through, (x, 2.0), (p, 1.0), y);
    let (saved, _) = solve_at(&mut through, (x, 2.0), (p, 2.0), y);
    let (expected, expected_iterations) = solve_at(&mut through, (x, 2.0), (p, 3.0), y);

    let mut resumed = Program::compile(&g, &[y]).unwrap();
    resumed.set_warm_start("cubic", &[saved]).unwrap();
    let (value, iterations) = solve_at(&mut resumed, (x, 2.0), (p, 3.0), y);
    assert_eq!(value.to_bits(), expected.to_bits(), "{value} against {expected}");
    assert_eq!(iterations, expected_iterations);
    // A cold start from the guess takes a different path to the root.
    let mut cold = Program::compile(&g, &[y]).unwrap();
    let (_, cold_iterations) = solve_at(&mut cold, (x, 2.0), (p, 3.0), y);
    assert_ne!(cold_iterations, iterations);

    let wrong_length = resumed.set_warm_start("cubic", &[1.0, 2.0]).unwrap_err().to_string();
    assert!(wrong_length.contains("\"cubic\"") && wrong_length.contains("1 states expected, got 2"), "{wrong_length}");
    let unknown = resumed.set_warm_start("structure", &[1.0]).unwrap_err().to_string();
    assert!(unknown.contains("no implicit operation") && unknown.contains("cubic"), "{unknown}");
}

/// [`TestNewton`], then a factorization of `∂R/∂y + shift·I` at the solution whose solve of
/// `[1]` it records: the last factorization the operation sees is not the Jacobian's.
#[derive(Debug)]
struct ShiftAfterNewton {
    shift: f64,
    seen: Arc<std::sync::Mutex<Vec<f64>>>,
}

impl NonlinearSolver for ShiftAfterNewton {
    fn name(&self) -> &'static str {
        "shift_after_newton"
    }
    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        let report = TestNewton { max_iterations: 50 }.solve(system, y, ctx)?;
        system.factor_jacobian_shifted(y, self.shift).expect("the shifted factorization");
        let mut e = vec![1.0];
        system.solve(&mut e).expect("the shifted solve");
        self.seen.lock().unwrap().push(e[0]);
        assert_eq!(system.inertia(), None, "the test LU does not report inertia");
        Ok(report)
    }
}

#[test]
fn a_shifted_factorization_serves_solves_but_never_the_adjoint() {
    let seen = Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut g = Graph::new();
    let x = g.input_with("x", Array::scalar(2.0));
    let p = g.input_with("p", Array::scalar(3.0));
    let solver = Arc::new(ShiftAfterNewton { shift: 0.5, seen: seen.clone() });
    let y = cubic_with(&mut g, x, p, ImplicitOptions::new("shifted_cubic", solver, Arc::new(TestLu)));
    // y = 1 solves y³ + 2y − 3 = 0; ∂R/∂y = 3y² + 2 = 5, so the shifted solve of [1] is 1/5.5.
    let grads = derivative(&mut g, y, &[x, p]).unwrap();
    let mut prog = Program::compile(&g, &grads).unwrap();
    prog.run().unwrap();
    let recorded = seen.lock().unwrap().clone();
    assert!(!recorded.is_empty() && recorded.iter().all(|v| (v - 1.0 / 5.5).abs() < 1e-14), "{recorded:?}");
    // The adjoint refactorizes the true Jacobian: dy/dp = 1/5 and dy/dx = −1/5, not 1/5.5.
    assert!((prog.get(grads[1]).unwrap()[0] - 0.2).abs() < 1e-12, "{:?}", prog.get(grads[1]));
    assert!((prog.get(grads[0]).unwrap()[0] + 0.2).abs() < 1e-12, "{:?}", prog.get(grads[0]));
}
