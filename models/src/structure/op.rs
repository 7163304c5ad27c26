//! The structure's graph operations: the finite-element residual `R(u; X, P, θ)` with its
//! sparse analytic tangent as local Jacobian, and its forward and reverse rules as model
//! operations (second derivatives are declined).
//!
//! Inputs of [`FemResidual`], in order: `u` (free displacements, m, shape `(n_free,)`), `X`
//! (node coordinates, m, `(n_nodes, 3)`), `P` (pressure, Pa, scalar), then one parameter vector
//! per region (`CLI.md` keys and units). Output: `R` (N, `(n_free,)`).

use super::StructureError;
use super::assemble::{Assembly, Inputs};
use anguilla_graph::materialize;
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent,
};
use std::sync::Arc;

pub(crate) fn eval_error(e: StructureError) -> EvalError {
    EvalError::domain(e.to_string())
}

pub(crate) fn declined(op: &str, at: &Site) -> GraphError {
    GraphError::NotDifferentiable {
        op: op.to_string(),
        op_id: Some(at.op()),
        reason: "a derivative operation of the finite-element model declines second derivatives".into(),
    }
}

fn n_regions(asm: &Assembly) -> usize {
    asm.params_len().len()
}

/// Checks `[u, X, P, params…]` shapes.
fn check_primal(asm: &Assembly, name: &str, inputs: &[Shape]) -> Result<(), ShapeError> {
    let r = n_regions(asm);
    if inputs.len() < 3 + r {
        return Err(ShapeError::new(format!(
            "{name} takes {} inputs (u, X, P, one parameter vector per region), got {}",
            3 + r,
            inputs.len()
        )));
    }
    if inputs[0].dims() != [asm.n_free()] {
        return Err(ShapeError::new(format!("{name}: u must have shape ({},), found {}", asm.n_free(), inputs[0])));
    }
    if inputs[1].dims() != [asm.n_nodes(), 3] {
        return Err(ShapeError::new(format!("{name}: X must have shape ({}, 3), found {}", asm.n_nodes(), inputs[1])));
    }
    if inputs[2].size() != 1 {
        return Err(ShapeError::new(format!("{name}: P must be a scalar, found {}", inputs[2])));
    }
    for (k, &len) in asm.params_len().iter().enumerate() {
        if inputs[3 + k].dims() != [len] {
            return Err(ShapeError::new(format!(
                "{name}: region {k} ({}) takes {len} parameters, found shape {}",
                asm.problem().materials[k],
                inputs[3 + k]
            )));
        }
    }
    Ok(())
}

fn primal<'a>(x: &'a [ArrayRef<'_>], r: usize, params: &'a mut Vec<&'a [f64]>) -> Inputs<'a> {
    params.extend(x[3..3 + r].iter().map(|a| a.data));
    Inputs { u: x[0].data, x: x[1].data, pressure_pa: x[2].data[0], params }
}

/// The finite-element residual `R = ∂Π/∂u + Σ sign·P ∫ N n da` over the free dofs.
///
/// # Rules
/// - evaluate: `R(u; X, P, θ)`; a cell with `det F ≤ 0` is a domain error (Newton's line search
///   then shortens the step);
/// - local Jacobian: the tangent `∂R/∂u` (material and geometric stiffness, follower-load
///   stiffness) in the mesh pattern;
/// - jvp: [`FemResidualJvp`]; vjp: [`FemResidualVjp`] (both decline further derivatives).
#[derive(Debug, Clone)]
pub struct FemResidual {
    pub(crate) asm: Arc<Assembly>,
}

impl Op for FemResidual {
    fn name(&self) -> &'static str {
        "fem_residual"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        check_primal(&self.asm, self.name(), inputs)?;
        if inputs.len() != 3 + n_regions(&self.asm) {
            return Err(ShapeError::new(format!(
                "fem_residual takes {} inputs, got {}",
                3 + n_regions(&self.asm),
                inputs.len()
            )));
        }
        Ok(vec![Shape::from([self.asm.n_free()])])
    }
    fn scratch_len(&self, _inputs: &[Shape]) -> usize {
        6 * self.asm.n_nodes()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mut params = Vec::with_capacity(8);
        let inp = primal(x, n_regions(&self.asm), &mut params);
        let (u_full, r_full) = ctx.scratch.split_at_mut(3 * self.asm.n_nodes());
        self.asm.residual(&inp, u_full, r_full, y[0].data).map_err(eval_error)
    }
    fn dependence(&self, output: usize, input: usize, _inputs: &[Shape]) -> Dependence {
        if output == 0 && input == 0 {
            Dependence::Pattern { row_starts: self.asm.row_starts.clone(), cols: self.asm.cols.clone() }
        } else {
            Dependence::Dense
        }
    }
    fn local_jacobian(
        &self,
        output: usize,
        input: usize,
        x: &[ArrayRef<'_>],
        _y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        if output != 0 || input != 0 {
            return None;
        }
        let mut params = Vec::with_capacity(8);
        let inp = primal(x, n_regions(&self.asm), &mut params);
        let mut u_full = vec![0.0; 3 * self.asm.n_nodes()];
        Some(self.asm.tangent(&inp, &mut u_full, values).map_err(eval_error))
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let mut inputs = at.inputs().to_vec();
        for (t, &v) in x_dot.iter().zip(at.inputs()) {
            inputs.push(materialize(g, *t, v));
        }
        let r_dot = g.apply1(FemResidualJvp { asm: self.asm.clone() }, &inputs)?;
        Ok(vec![Some(r_dot)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(r_bar) = y_bar[0] else { return Ok(vec![None; wanted.len()]) };
        if !wanted.iter().any(|w| *w) {
            return Ok(vec![None; wanted.len()]);
        }
        let mut inputs = at.inputs().to_vec();
        inputs.push(r_bar);
        let outs = g.apply(FemResidualVjp { asm: self.asm.clone(), wanted: wanted.to_vec() }, &inputs)?;
        let mut it = outs.into_iter();
        Ok(wanted.iter().map(|&w| if w { it.next() } else { None }).collect())
    }
    fn describe(&self) -> String {
        let p = self.asm.problem();
        format!("{} {} cells, {} unknowns", p.element, p.mesh.n_cells(), self.asm.n_free())
    }
}

/// Forward rule of [`FemResidual`]: `Ṙ = K u̇ + ∂R/∂X Ẋ + ∂R/∂P Ṗ + Σ ∂R/∂θ θ̇`.
///
/// # Rules
/// - inputs: the primal inputs, then one tangent per primal input; output `Ṙ`;
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Debug, Clone)]
pub struct FemResidualJvp {
    asm: Arc<Assembly>,
}

impl Op for FemResidualJvp {
    fn name(&self) -> &'static str {
        "fem_residual_jvp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let m = 3 + n_regions(&self.asm);
        if inputs.len() != 2 * m || inputs[..m] != inputs[m..] {
            return Err(ShapeError::new("fem_residual_jvp takes the primal inputs and one tangent of each shape"));
        }
        check_primal(&self.asm, self.name(), &inputs[..m])?;
        Ok(vec![Shape::from([self.asm.n_free()])])
    }
    fn scratch_len(&self, _inputs: &[Shape]) -> usize {
        9 * self.asm.n_nodes()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let r = n_regions(&self.asm);
        let m = 3 + r;
        let mut params = Vec::with_capacity(8);
        let inp = primal(x, r, &mut params);
        let dots: Vec<&[f64]> = x[m + 3..m + 3 + r].iter().map(|a| a.data).collect();
        let nn = 3 * self.asm.n_nodes();
        let (u_full, rest) = ctx.scratch.split_at_mut(nn);
        let (du_full, r_full) = rest.split_at_mut(nn);
        self.asm
            .jvp(&inp, x[m].data, x[m + 1].data, x[m + 2].data[0], &dots, u_full, du_full, r_full, y[0].data)
            .map_err(eval_error)
    }
    fn jvp(&self, _g: &mut Graph, at: &Site, _x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _g: &mut Graph, at: &Site, _y_bar: &[Tangent], _wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Reverse rule of [`FemResidual`]: `ū = Kᵀ r̄`, `X̄ = (∂R/∂X)ᵀ r̄`, `P̄ = (∂R/∂P)ᵀ r̄`,
/// `θ̄ = (∂R/∂θ)ᵀ r̄`, each only for the wanted inputs.
///
/// # Rules
/// - inputs: the primal inputs, then `r̄`; outputs: one cotangent per wanted primal input;
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Debug, Clone)]
pub struct FemResidualVjp {
    asm: Arc<Assembly>,
    wanted: Vec<bool>,
}

impl Op for FemResidualVjp {
    fn name(&self) -> &'static str {
        "fem_residual_vjp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let m = 3 + n_regions(&self.asm);
        if inputs.len() != m + 1 || self.wanted.len() != m {
            return Err(ShapeError::new(format!("fem_residual_vjp takes {} inputs, got {}", m + 1, inputs.len())));
        }
        check_primal(&self.asm, self.name(), &inputs[..m])?;
        if inputs[m] != inputs[0] {
            return Err(ShapeError::new(format!(
                "fem_residual_vjp: the cotangent has shape {}, R has {}",
                inputs[m], inputs[0]
            )));
        }
        Ok(inputs[..m].iter().zip(&self.wanted).filter(|(_, w)| **w).map(|(s, _)| s.clone()).collect())
    }
    fn scratch_len(&self, _inputs: &[Shape]) -> usize {
        9 * self.asm.n_nodes()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let r = n_regions(&self.asm);
        let m = 3 + r;
        let mut params = Vec::with_capacity(8);
        let inp = primal(x, r, &mut params);
        let mut outs = y.iter_mut();
        let mut slots: Vec<Option<&mut [f64]>> = self
            .wanted
            .iter()
            .map(|&w| {
                if w {
                    let o = outs.next().expect("one output per wanted input");
                    o.data.iter_mut().for_each(|v| *v = 0.0);
                    Some(&mut *o.data)
                } else {
                    None
                }
            })
            .collect();
        let mut rest = slots.split_off(3);
        let p_bar = slots.pop().expect("three primal slots").map(|s| &mut s[0]);
        let x_bar = slots.pop().expect("three primal slots");
        let u_bar = slots.pop().expect("three primal slots");
        let nn = 3 * self.asm.n_nodes();
        let (u_full, tail) = ctx.scratch.split_at_mut(nn);
        let (rb_full, ub_full) = tail.split_at_mut(nn);
        self.asm
            .vjp(&inp, x[m].data, u_bar, x_bar, p_bar, &mut rest, u_full, rb_full, &mut ub_full[..nn])
            .map_err(eval_error)
    }
    fn jvp(&self, _g: &mut Graph, at: &Site, _x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _g: &mut Graph, at: &Site, _y_bar: &[Tangent], _wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Adds `R(u; X, P, θ)` of `asm` to `g` (`params`: one vector per region).
///
/// # Errors
/// [`GraphError::Shape`] when the inputs do not fit the problem.
#[track_caller]
pub fn fem_residual(
    g: &mut Graph,
    asm: &Arc<Assembly>,
    u: anguilla_graph::VarId,
    x: anguilla_graph::VarId,
    pressure: anguilla_graph::VarId,
    params: &[anguilla_graph::VarId],
) -> Result<anguilla_graph::VarId, GraphError> {
    let mut inputs = vec![u, x, pressure];
    inputs.extend_from_slice(params);
    g.apply1(FemResidual { asm: asm.clone() }, &inputs)
}
