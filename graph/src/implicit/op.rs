//! The three operations of an implicit model: the solve itself, and the adjoint and tangent
//! solves its derivative rules use (all sharing one factorization of `∂R/∂y` through the
//! program's run state).
//!
//! With `A = ∂R/∂y` at the converged state:
//! - solve: `y(p)` with `R(y, p) = 0`; jvp `ẏ = A⁻¹(−∂R/∂p·ṗ)`, vjp `p̄ = −(∂R/∂p)ᵀ A⁻ᵀ ȳ`;
//! - adjoint `ψ = A⁻ᵀ ȳ`; tangent `φ = A⁻¹ b`. Their own rules differentiate `A` through the
//!   residual sub-graph, inlined at `(y, p)`, so second derivatives work wherever the
//!   residual's operations have second-order rules.

use super::state::{ImplicitState, System};
use super::{ImplicitDef, Predictor};
use crate::array::{ArrayMut, ArrayRef};
use crate::autodiff::{jvp_blocked, vjp_blocked};
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::nonlinear::{IterationLog, SolveContext};
use crate::op::{EvalCtx, Op, OpState, Site, StateKey, Tangent};
use crate::shape::{Shape, ShapeError};
use crate::structural::{materialize, scale};
use std::sync::Arc;

pub(crate) const IMPLICIT: &str = "implicit";
const ADJOINT: &str = "implicit_adjoint";
const TANGENT: &str = "implicit_tangent";

fn state<'c>(ctx: &'c mut EvalCtx<'_>, label: &str) -> Result<&'c mut ImplicitState, EvalError> {
    ctx.state::<ImplicitState>()
        .ok_or_else(|| EvalError::input(format!("{label}: run state missing (evaluated outside a program)")))
}

fn concat_into(buf: &mut Vec<f64>, parts: &[ArrayRef<'_>]) {
    buf.clear();
    for p in parts {
        buf.extend_from_slice(p.data);
    }
}

fn scatter(values: &[f64], outs: &mut [ArrayMut<'_>]) {
    let mut at = 0;
    for o in outs {
        let n = o.data.len();
        o.data.copy_from_slice(&values[at..at + n]);
        at += n;
    }
}

/// Inlines the residual sub-graph at the site's `(y, p)`.
fn residual_at(g: &mut Graph, def: &ImplicitDef, p: &[VarId], y: &[VarId]) -> Result<Vec<VarId>, GraphError> {
    let mut leaves: Vec<(VarId, VarId)> = def.states.iter().copied().zip(y.iter().copied()).collect();
    leaves.extend(def.params.iter().copied().zip(p.iter().copied()));
    g.inline(&def.sub, &leaves, &def.residuals)
}

/// Variables with a tangent, and those tangents (dropping symbolic zeros).
fn with_tangents(vars: &[VarId], dots: &[Tangent]) -> (Vec<VarId>, Vec<VarId>) {
    vars.iter().zip(dots).filter_map(|(&v, t)| t.map(|t| (v, t))).unzip()
}

/// Scatters cotangents computed for `subset` back to the positions of `all`.
fn place(all: &[VarId], subset: &[VarId], bars: Vec<Tangent>) -> Vec<Tangent> {
    all.iter().map(|v| subset.iter().position(|s| s == v).and_then(|k| bars[k])).collect()
}

/// The implicit solve `y(p)`: inputs are the parameters, outputs the converged states.
#[derive(Debug, Clone)]
pub(crate) struct ImplicitSolve {
    pub(crate) def: Arc<ImplicitDef>,
}

impl Op for ImplicitSolve {
    fn name(&self) -> &'static str {
        IMPLICIT
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        self.def.check_params(inputs)?;
        Ok(self.def.state_shapes.clone())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let def = &self.def;
        let tight = ctx.settings.tight_solves;
        let relaxed_rtol = ctx.settings.relaxed_rtol;
        let st = state(ctx, &def.label)?;
        set_params_from(st, x, tight)?;
        let warm = def.options.warm_start && st.has_warm;
        // A warm start aims at the residual a cold start would: tolerances relative to R(guess).
        let reference_norm = if warm { st.reference_norm() } else { None };
        let mut yv = std::mem::take(&mut st.y);
        yv.clear();
        yv.extend_from_slice(if warm { &st.warm } else { &def.guess });
        let predicted = warm && def.options.predictor == Predictor::Secant && st.secant(&mut yv);
        let mut printer = |line: &IterationLog| eprintln!("{line}");
        let log: Option<&mut dyn FnMut(&IterationLog)> = if def.options.log { Some(&mut printer) } else { None };
        let mut solve_ctx = SolveContext { tight, log, reference_norm, relaxed_rtol };
        st.solves += 1;
        let solver = def.options.solver.clone();
        let mut result = solver.solve(&mut System { st: &mut *st }, &mut yv, &mut solve_ctx);
        if predicted && result.is_err() {
            // The extrapolation is a heuristic: when the solve from it fails (its state cannot
            // be evaluated, or the iteration diverges), try the last converged state before
            // reporting the failure.
            yv.clear();
            yv.extend_from_slice(&st.warm);
            result = solver.solve(&mut System { st: &mut *st }, &mut yv, &mut solve_ctx);
        }
        let outcome = match result {
            Ok(report) => {
                st.iterations += report.iterations as u64;
                let factored = if st.adjoint_attached && !st.factored_here(&yv) {
                    // The adjoint reuses this factorization at the converged state.
                    st.solve_factorizations += 1;
                    st.factor(&yv).map_err(|e| EvalError::domain(format!("factorizing at the solution: {e}")))
                } else {
                    Ok(())
                };
                factored.map(|()| {
                    st.keep_warm(&yv);
                    scatter(&yv, y);
                })
            }
            Err(mut failure) => {
                // The warm start stays at the last converged state (not the failed iterate), so
                // a caller can continue from there, e.g. with a smaller load increment.
                if failure.operation.is_empty() {
                    failure.operation = def.label.clone();
                }
                Err(EvalError::solve(failure))
            }
        };
        st.y = yv;
        outcome
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let (p, y) = (at.inputs(), at.outputs());
        let (wrt, seeds) = with_tangents(p, x_dot);
        if wrt.is_empty() {
            return Ok(vec![None; y.len()]);
        }
        let r = residual_at(g, &self.def, p, y)?;
        let mut blocked: Vec<VarId> = y.to_vec();
        blocked.extend(p.iter().zip(x_dot).filter(|(_, t)| t.is_none()).map(|(&v, _)| v));
        let r_dot = jvp_blocked(g, &r, &wrt, &seeds, &blocked)?;
        if r_dot.iter().all(Option::is_none) {
            return Ok(vec![None; y.len()]);
        }
        let mut inputs: Vec<VarId> = p.to_vec();
        inputs.extend_from_slice(y);
        for (t, &rv) in r_dot.iter().zip(&r) {
            let t = materialize(g, *t, rv);
            inputs.push(scale(g, t, -1.0)?);
        }
        let y_dot = g.apply(TangentSolve { def: self.def.clone() }, &inputs)?;
        Ok(y_dot.into_iter().map(Some).collect())
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let (p, y) = (at.inputs(), at.outputs());
        let wrt: Vec<VarId> = p.iter().zip(wanted).filter(|(_, w)| **w).map(|(&v, _)| v).collect();
        if wrt.is_empty() || y_bar.iter().all(Option::is_none) {
            return Ok(vec![None; p.len()]);
        }
        let mut inputs: Vec<VarId> = p.to_vec();
        inputs.extend_from_slice(y);
        for (t, &yv) in y_bar.iter().zip(y) {
            inputs.push(materialize(g, *t, yv));
        }
        let psi = g.apply(AdjointSolve { def: self.def.clone() }, &inputs)?;
        let r = residual_at(g, &self.def, p, y)?;
        // Inputs whose cotangent is not wanted are held fixed, like the states.
        let mut blocked: Vec<VarId> = y.to_vec();
        blocked.extend(p.iter().zip(wanted).filter(|(_, w)| !**w).map(|(&v, _)| v));
        let bars = vjp_blocked(g, &r, &psi, &wrt, &blocked)?;
        let mut neg = Vec::with_capacity(bars.len());
        for b in bars {
            neg.push(b.map(|b| scale(g, b, -1.0)).transpose()?);
        }
        Ok(place(p, &wrt, neg))
    }
    fn state_key(&self) -> Option<StateKey> {
        Some(self.def.key)
    }
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        Some(Box::new(ImplicitState::new(self.def.clone())))
    }
    fn describe(&self) -> String {
        self.def.label.clone()
    }
}

/// `ψ = A⁻ᵀ ȳ` with the kept factorization. Inputs: parameters, states, `ȳ` (one per state);
/// outputs: `ψ` (one per residual).
#[derive(Debug, Clone)]
pub(crate) struct AdjointSolve {
    pub(crate) def: Arc<ImplicitDef>,
}

/// `φ = A⁻¹ b`. Inputs: parameters, states, `b` (one per residual); outputs: `φ` (one per state).
#[derive(Debug, Clone)]
pub(crate) struct TangentSolve {
    pub(crate) def: Arc<ImplicitDef>,
}

/// What the adjoint and tangent solves share: checking inputs, making sure the factorization is
/// at the inputs' point, and the partial-derivative constructions of their rules.
fn check_linear_inputs(def: &ImplicitDef, inputs: &[Shape], rhs: &[Shape], name: &str) -> Result<(), ShapeError> {
    let m = def.params.len();
    let k = def.states.len();
    if inputs.len() != m + 2 * k {
        return Err(ShapeError::new(format!("{name} takes {} inputs, got {}", m + 2 * k, inputs.len())));
    }
    def.check_params(&inputs[..m])?;
    if inputs[m..m + k] != def.state_shapes[..] {
        return Err(ShapeError::new(format!("{name}: state shapes differ from the implicit operation's")));
    }
    if inputs[m + k..] != rhs[..] {
        return Err(ShapeError::new(format!("{name}: right-hand side shapes differ")));
    }
    Ok(())
}

/// Sets the parameters in `st` unless they are already current (bitwise).
fn set_params_from(st: &mut ImplicitState, x: &[ArrayRef<'_>], tight: bool) -> Result<(), EvalError> {
    st.set_tight(tight);
    let m = st.def.params.len();
    let mut views = [&[][..]; 8];
    if m <= views.len() {
        for (v, a) in views.iter_mut().zip(&x[..m]) {
            *v = a.data;
        }
        if !st.params_equal(&views[..m]) {
            st.set_params(&views[..m], tight)?;
        }
    } else {
        let params: Vec<&[f64]> = x[..m].iter().map(|a| a.data).collect();
        if !st.params_equal(&params) {
            st.set_params(&params, tight)?;
        }
    }
    Ok(())
}

/// Makes sure the kept factorization is at the inputs' `(y, p)` and loads the right-hand side
/// into `st.rhs`.
fn prepare<'c>(
    def: &ImplicitDef,
    x: &[ArrayRef<'_>],
    ctx: &'c mut EvalCtx<'_>,
) -> Result<&'c mut ImplicitState, EvalError> {
    let m = def.params.len();
    let k = def.states.len();
    let tight = ctx.settings.tight_solves;
    let st = state(ctx, &def.label)?;
    set_params_from(st, &x[..m], tight)?;
    let mut y = std::mem::take(&mut st.y);
    concat_into(&mut y, &x[m..m + k]);
    let refactor = !st.factored_here(&y);
    let result = if refactor {
        st.adjoint_factorizations += 1;
        st.factor(&y).map_err(|e| EvalError::domain(format!("{}: factorizing the Jacobian: {e}", def.label)))
    } else {
        Ok(())
    };
    st.y = y;
    result?;
    let mut rhs = std::mem::take(&mut st.rhs);
    concat_into(&mut rhs, &x[m + k..]);
    st.rhs = rhs;
    Ok(st)
}

/// `w = (∂R/∂y)ᵀ ψ` built in the graph at `(y, p)`, one per state (zeros where absent).
fn transpose_product(
    g: &mut Graph,
    def: &ImplicitDef,
    p: &[VarId],
    y: &[VarId],
    psi: &[VarId],
) -> Result<Vec<VarId>, GraphError> {
    let r = residual_at(g, def, p, y)?;
    let w = vjp_blocked(g, &r, psi, y, &[])?;
    Ok(w.into_iter().zip(y).map(|(t, &yv)| materialize(g, t, yv)).collect())
}

/// `u = (∂R/∂y) φ` built in the graph at `(y, p)`, one per residual (zeros where absent).
fn product(
    g: &mut Graph,
    def: &ImplicitDef,
    p: &[VarId],
    y: &[VarId],
    phi: &[VarId],
) -> Result<Vec<VarId>, GraphError> {
    let r = residual_at(g, def, p, y)?;
    let u = crate::autodiff::jvp(g, &r, y, phi)?;
    Ok(u.into_iter().zip(&r).map(|(t, &rv)| materialize(g, t, rv)).collect())
}

/// Builds `M·z` (the Jacobian, or its transpose, times a solve's output) in the graph.
type ProductBuilder = fn(&mut Graph, &ImplicitDef, &[VarId], &[VarId], &[VarId]) -> Result<Vec<VarId>, GraphError>;

/// Shared rule shape: `out_dot = Solve(rhs_dot − ∂(M·z)/∂(p, y)·(ṗ, ẏ))` where `M·z` is the
/// product built by `make` and `z` (the solve's own output) is held fixed.
#[allow(clippy::too_many_arguments)]
fn linear_jvp(
    g: &mut Graph,
    def: &Arc<ImplicitDef>,
    at: &Site,
    x_dot: &[Tangent],
    make: ProductBuilder,
    transposed: bool,
) -> Result<Vec<Tangent>, GraphError> {
    let m = def.params.len();
    let k = def.states.len();
    let ins = at.inputs();
    let (p, y) = (&ins[..m], &ins[m..m + k]);
    let z = at.outputs();
    let (wrt, seeds) = with_tangents(&ins[..m + k], &x_dot[..m + k]);
    let mz_dot: Vec<Tangent> = if wrt.is_empty() {
        vec![None; k]
    } else {
        let mz = make(g, def, p, y, z)?;
        let mut blocked: Vec<VarId> = z.to_vec();
        blocked.extend(ins[..m + k].iter().zip(&x_dot[..m + k]).filter(|(_, t)| t.is_none()).map(|(&v, _)| v));
        jvp_blocked(g, &mz, &wrt, &seeds, &blocked)?
    };
    let rhs_dot = &x_dot[m + k..];
    if mz_dot.iter().all(Option::is_none) && rhs_dot.iter().all(Option::is_none) {
        return Ok(vec![None; k]);
    }
    let mut inputs: Vec<VarId> = ins[..m + k].to_vec();
    for i in 0..k {
        let like = ins[m + k + i];
        let term = match (rhs_dot[i], mz_dot[i]) {
            (None, None) => materialize(g, None, like),
            (Some(r), None) => r,
            (None, Some(t)) => scale(g, t, -1.0)?,
            (Some(r), Some(t)) => {
                let nt = scale(g, t, -1.0)?;
                crate::structural::add(g, r, nt)?
            }
        };
        inputs.push(term);
    }
    let out = if transposed {
        g.apply(AdjointSolve { def: def.clone() }, &inputs)?
    } else {
        g.apply(TangentSolve { def: def.clone() }, &inputs)?
    };
    Ok(out.into_iter().map(Some).collect())
}

/// Shared reverse rule: `rhs_bar = OtherSolve(z_bar)`, `(p, y)_bar = −∂(M·z)/∂(p, y)ᵀ · rhs_bar`
/// with `z` held fixed.
fn linear_vjp(
    g: &mut Graph,
    def: &Arc<ImplicitDef>,
    at: &Site,
    y_bar: &[Tangent],
    wanted: &[bool],
    make: ProductBuilder,
    transposed: bool,
) -> Result<Vec<Tangent>, GraphError> {
    let m = def.params.len();
    let k = def.states.len();
    let ins = at.inputs();
    let (p, y) = (&ins[..m], &ins[m..m + k]);
    let z = at.outputs();
    if y_bar.iter().all(Option::is_none) {
        return Ok(vec![None; ins.len()]);
    }
    let mut inputs: Vec<VarId> = ins[..m + k].to_vec();
    for (t, &zv) in y_bar.iter().zip(z) {
        inputs.push(materialize(g, *t, zv));
    }
    // The other solve: the adjoint's reverse rule needs A⁻¹, the tangent's needs A⁻ᵀ.
    let rhs_bar = if transposed {
        g.apply(TangentSolve { def: def.clone() }, &inputs)?
    } else {
        g.apply(AdjointSolve { def: def.clone() }, &inputs)?
    };
    let wrt: Vec<VarId> = ins[..m + k].iter().zip(&wanted[..m + k]).filter(|(_, w)| **w).map(|(&v, _)| v).collect();
    let mut out = vec![None; ins.len()];
    if !wrt.is_empty() {
        let mz = make(g, def, p, y, z)?;
        let mut blocked: Vec<VarId> = z.to_vec();
        blocked.extend(ins[..m + k].iter().zip(&wanted[..m + k]).filter(|(_, w)| !**w).map(|(&v, _)| v));
        let bars = vjp_blocked(g, &mz, &rhs_bar, &wrt, &blocked)?;
        let mut neg = Vec::with_capacity(bars.len());
        for b in bars {
            neg.push(b.map(|b| scale(g, b, -1.0)).transpose()?);
        }
        let placed = place(&ins[..m + k], &wrt, neg);
        out[..m + k].clone_from_slice(&placed);
    }
    for i in 0..k {
        if wanted[m + k + i] {
            out[m + k + i] = Some(rhs_bar[i]);
        }
    }
    Ok(out)
}

impl Op for AdjointSolve {
    fn name(&self) -> &'static str {
        ADJOINT
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        check_linear_inputs(&self.def, inputs, &self.def.state_shapes, ADJOINT)?;
        Ok(self.def.residual_shapes.clone())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let st = prepare(&self.def, x, ctx)?;
        let mut rhs = std::mem::take(&mut st.rhs);
        let solved = st.solve_transpose(&mut rhs);
        scatter(&rhs, y);
        st.rhs = rhs;
        solved.map_err(|e| EvalError::domain(format!("{}: adjoint solve: {e}", self.def.label)))
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        linear_jvp(g, &self.def, at, x_dot, transpose_product, true)
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        linear_vjp(g, &self.def, at, y_bar, wanted, transpose_product, true)
    }
    fn state_key(&self) -> Option<StateKey> {
        Some(self.def.key)
    }
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        Some(Box::new(ImplicitState::new(self.def.clone())))
    }
    fn describe(&self) -> String {
        self.def.label.clone()
    }
}

impl Op for TangentSolve {
    fn name(&self) -> &'static str {
        TANGENT
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        check_linear_inputs(&self.def, inputs, &self.def.residual_shapes, TANGENT)?;
        Ok(self.def.state_shapes.clone())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let st = prepare(&self.def, x, ctx)?;
        let mut rhs = std::mem::take(&mut st.rhs);
        let solved = st.solve_forward(&mut rhs);
        scatter(&rhs, y);
        st.rhs = rhs;
        solved.map_err(|e| EvalError::domain(format!("{}: tangent solve: {e}", self.def.label)))
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        linear_jvp(g, &self.def, at, x_dot, product, false)
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        linear_vjp(g, &self.def, at, y_bar, wanted, product, false)
    }
    fn state_key(&self) -> Option<StateKey> {
        Some(self.def.key)
    }
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        Some(Box::new(ImplicitState::new(self.def.clone())))
    }
    fn describe(&self) -> String {
        self.def.label.clone()
    }
}
