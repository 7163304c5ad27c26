// The rod's conduction as a graph operation: shapes, evaluation, declared sparsity with local
// Jacobian values, and derivative rules that build graph (the rule operations in rules.rs).

use super::kernel::{Conductivity, conduction, conduction_local_jacobian, rod_pattern, rod_shapes};
use super::rules::{RodConductionJvp, RodConductionVjp};
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity, materialize,
};

/// Net heat conducted into each node of a rod, `c_i = q_{i−1} − q_i` (W).
///
/// Inputs: `T` (temperature rise, K, shape `(n,)`, n ≥ 2) and `A` (face areas, m², `(n − 1,)`).
/// Output: `c` (W, `(n,)`).
///
/// # Rules
/// - evaluate: one pass over the faces; a face whose conductivity is not positive is a domain
///   error (Newton's line search then shortens its step);
/// - dependence and local Jacobian: `∂c/∂T` tridiagonal, `∂c/∂A` two faces per node, with
///   analytic values, so Newton assembles `∂R/∂T` without forward runs;
/// - jvp: [`RodConductionJvp`]; vjp: [`RodConductionVjp`] (both decline second derivatives).
#[derive(Clone, Debug, PartialEq)]
pub struct RodConduction {
    /// The material law.
    pub conductivity: Conductivity,
    /// Node spacing, m.
    pub dx_m: f64,
}

impl Op for RodConduction {
    fn name(&self) -> &'static str {
        "rod_conduction"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [t, area] = arity::<2>(self, inputs)?;
        rod_shapes(t, area)?;
        Ok(vec![t.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        conduction(self.conductivity, self.dx_m, x[0].data, x[1].data, y[0].data)
    }
    fn dependence(&self, _output: usize, input: usize, inputs: &[Shape]) -> Dependence {
        rod_pattern(input, inputs[0].size())
    }
    fn local_jacobian(
        &self,
        _output: usize,
        input: usize,
        x: &[ArrayRef<'_>],
        _y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        Some(conduction_local_jacobian(self.conductivity, self.dx_m, input, x[0].data, x[1].data, values))
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let t_dot = materialize(g, x_dot[0], at.input(0));
        let area_dot = materialize(g, x_dot[1], at.input(1));
        let rule = RodConductionJvp { conductivity: self.conductivity, dx_m: self.dx_m };
        let c_dot = g.apply1(rule, &[at.input(0), at.input(1), t_dot, area_dot])?;
        Ok(vec![Some(c_dot)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(c_bar) = y_bar[0] else { return Ok(vec![None, None]) };
        if !wanted.iter().any(|w| *w) {
            return Ok(vec![None, None]);
        }
        let rule =
            RodConductionVjp { conductivity: self.conductivity, dx_m: self.dx_m, wanted: [wanted[0], wanted[1]] };
        let mut bars = g.apply(rule, &[at.input(0), at.input(1), c_bar])?.into_iter();
        Ok(wanted.iter().map(|&w| if w { bars.next() } else { None }).collect())
    }
    fn describe(&self) -> String {
        let Conductivity { k0_w_per_m_k, beta_per_k } = self.conductivity;
        format!("k0 {k0_w_per_m_k} W/(m·K), β {beta_per_k} 1/K, Δx {} m", self.dx_m)
    }
}

/// Adds `c = rod_conduction(T, A)` to `g`.
///
/// # Errors
/// [`GraphError::Shape`] when `T` is not `(n,)` with n ≥ 2 or `A` is not `(n − 1,)`.
#[track_caller]
pub fn rod_conduction(g: &mut Graph, op: &RodConduction, t_k: VarId, area_m2: VarId) -> Result<VarId, GraphError> {
    g.apply1(op.clone(), &[t_k, area_m2])
}
