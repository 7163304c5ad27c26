// The derivative rules of the rod's conduction as operations of their own: one pass over the
// faces each, like the primal. They are linear in their seeds but decline second derivatives
// (the optimization and the derivative checks need first derivatives only).

use super::kernel::{Conductivity, conduction_jvp, conduction_vjp, rod_shapes};
use anguilla_graph::{
    ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, arity,
};

/// The error of a rule operation asked for its own derivatives.
pub fn declined(op: &str, at: &Site) -> GraphError {
    GraphError::NotDifferentiable {
        op: op.to_string(),
        op_id: Some(at.op()),
        reason: "a derivative operation of the rod conduction declines second derivatives".into(),
    }
}

/// Forward rule of `rod_conduction`: `ċ(T, A; Ṫ, Ȧ)`.
///
/// # Rules
/// - inputs: `T`, `A`, `Ṫ`, `Ȧ`; output `ċ` (see [`conduction_jvp`]);
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RodConductionJvp {
    /// The material law.
    pub conductivity: Conductivity,
    /// Node spacing, m.
    pub dx_m: f64,
}

impl Op for RodConductionJvp {
    fn name(&self) -> &'static str {
        "rod_conduction_jvp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [t, area, t_dot, area_dot] = arity::<4>(self, inputs)?;
        rod_shapes(t, area)?;
        if t_dot != t || area_dot != area {
            return Err(ShapeError::new(format!(
                "tangents have shapes {t_dot} and {area_dot}, the primal inputs {t} and {area}"
            )));
        }
        Ok(vec![t.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (law, dx) = (self.conductivity, self.dx_m);
        conduction_jvp(law, dx, x[0].data, x[1].data, x[2].data, x[3].data, y[0].data)
    }
    fn jvp(&self, _: &mut Graph, at: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _: &mut Graph, at: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Reverse rule of `rod_conduction`: `(T̄, Ā)(T, A; c̄)`, each only when wanted.
///
/// # Rules
/// - inputs: `T`, `A`, `c̄`; outputs: `T̄` if `wanted[0]`, then `Ā` if `wanted[1]` (see
///   [`conduction_vjp`]);
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RodConductionVjp {
    /// The material law.
    pub conductivity: Conductivity,
    /// Node spacing, m.
    pub dx_m: f64,
    /// Which cotangents to produce: `[T̄, Ā]`.
    pub wanted: [bool; 2],
}

impl Op for RodConductionVjp {
    fn name(&self) -> &'static str {
        "rod_conduction_vjp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [t, area, c_bar] = arity::<3>(self, inputs)?;
        rod_shapes(t, area)?;
        if c_bar != t {
            return Err(ShapeError::new(format!("c̄ has shape {c_bar}, c has {t}")));
        }
        let shapes = [t, area].into_iter().zip(self.wanted).filter(|(_, w)| *w);
        Ok(shapes.map(|(s, _)| s.clone()).collect())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let mut outs = y.iter_mut().map(|o| &mut *o.data);
        let t_bar = if self.wanted[0] { outs.next() } else { None };
        let area_bar = if self.wanted[1] { outs.next() } else { None };
        let (law, dx) = (self.conductivity, self.dx_m);
        conduction_vjp(law, dx, x[0].data, x[1].data, x[2].data, t_bar, area_bar)
    }
    fn jvp(&self, _: &mut Graph, at: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _: &mut Graph, at: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}
