//! Run-time checks of the time march: the identity on a step's mesh nodes or doublet
//! strengths that fails with a one-line error naming the surface, the step and the node or
//! panel when a value is not finite, so a degenerate mesh or a singular system stops the run
//! instead of flowing on as NaN into the forces.

use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity,
};
use std::sync::Arc;

/// What a [`StepCheck`] looks at, and how it names an entry.
#[derive(Clone, Debug, PartialEq)]
pub enum Checked {
    /// Mesh nodes `[n_nodes, 3]` of a grid with `n_span` nodes per row: node `k` is `(k / n_span,
    /// k % n_span)`.
    Nodes {
        /// Nodes per spanwise row.
        n_span: usize,
        /// What the values are, for messages ("position", "velocity").
        what: &'static str,
    },
    /// Doublet strengths of the live panels `[N]`, with the grid `(i, j)` of each.
    Strengths {
        /// Grid index of each live panel.
        grid: Arc<Vec<(usize, usize)>>,
    },
}

/// The identity on one step's values (second input) that checks them when the program runs.
///
/// # Rules
/// - inputs: the step index (a scalar holding a whole number), the values; output: the values;
/// - evaluate: an [`EvalError`] (non-finite) naming the surface, step and node or panel when a
///   value is NaN or infinite;
/// - jvp: the values' tangent passed through; vjp: the cotangent passed through (none for the
///   step index).
#[derive(Clone, Debug, PartialEq)]
pub struct StepCheck {
    /// The surface's name, for messages.
    pub surface: String,
    /// What is checked.
    pub checked: Checked,
}

impl Op for StepCheck {
    fn name(&self) -> &'static str {
        "unsteady_step_check"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [step, values] = arity::<2>(self, inputs)?;
        if step.rank() != 0 {
            return Err(ShapeError::new(format!("unsteady_step_check: the step index must be a scalar, found {step}")));
        }
        let fits = match &self.checked {
            Checked::Nodes { .. } => values.rank() == 2 && values[1] == 3,
            Checked::Strengths { grid } => values.dims() == [grid.len()],
        };
        if !fits {
            return Err(ShapeError::new(format!(
                "unsteady_step_check: values of shape {values} do not fit {:?}",
                self.checked
            )));
        }
        Ok(vec![values.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let step = x[0].data[0];
        let values = x[1].data;
        if let Some(bad) = values.iter().position(|v| !v.is_finite()) {
            let message = match &self.checked {
                Checked::Nodes { n_span, what } => {
                    let k = bad / 3;
                    format!(
                        "unsteady flow on {}: step {step}: the {what} of node ({}, {}) (index {k}) is not finite: {:?}",
                        self.surface,
                        k / n_span,
                        k % n_span,
                        &values[3 * k..3 * k + 3]
                    )
                }
                Checked::Strengths { grid } => {
                    let (i, j) = grid[bad];
                    format!(
                        "unsteady flow on {}: step {step}: the doublet strength of panel ({i}, {j}) is {} (a singular or non-finite influence system)",
                        self.surface, values[bad]
                    )
                }
            };
            return Err(EvalError::non_finite(message));
        }
        y[0].data.copy_from_slice(values);
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![x_dot[1]])
    }
    fn vjp(&self, _: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(vec![None, if wanted[1] { y_bar[0] } else { None }])
    }
    fn dependence(&self, _output: usize, input: usize, _: &[Shape]) -> Dependence {
        if input == 1 { Dependence::Diagonal } else { Dependence::Independent }
    }
    fn local_jacobian(
        &self,
        _: usize,
        input: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        if input != 1 {
            return None;
        }
        values.fill(1.0);
        Some(Ok(()))
    }
}

/// `values` checked at step `step` (a scalar graph value) as [`StepCheck`] describes.
///
/// # Errors
/// [`GraphError::Shape`] when the values do not fit `checked`.
pub(crate) fn step_check(
    g: &mut Graph,
    surface: &str,
    checked: Checked,
    step: VarId,
    values: VarId,
) -> Result<VarId, GraphError> {
    Ok(g.apply(StepCheck { surface: surface.to_string(), checked }, &[step, values])?[0])
}
