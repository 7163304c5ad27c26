//! The model behind a problem: the [`Functions`] trait, implemented by closures and by a
//! graph's compiled programs (one primal [`Program`], one [`JacobianProgram`] in the cheaper
//! direction).

use super::error::OptimizeError;
use super::spec::{Gradients, Values};
use anguilla_graph::{EvalError, Graph, JacobianProgram, Mode, Program, VarId};
use std::ops::Range;

/// The model behind a [`Problem`](super::Problem): objective and constraints as functions of the flattened
/// design variables, in model units.
///
/// Failures are values: an [`EvalError`] (a domain error, a non-finite result, an implicit
/// solve that did not converge) tells the optimizer to back off, not to abort.
pub trait Functions {
    /// Evaluates the objective and the constraints at `x`.
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    fn values(&mut self, x: &[f64]) -> Result<Values, EvalError>;

    /// Evaluates the objective gradient and the constraint Jacobian at `x`, with the values at
    /// `x` when they come free with the derivatives (graph programs compute both).
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    fn gradients(&mut self, x: &[f64]) -> Result<(Gradients, Option<Values>), EvalError>;
}

/// [`Functions`] from two closures (see [`Problem::from_closures`](super::Problem::from_closures)).
pub(crate) struct ClosureFunctions<F, G> {
    pub(crate) values: F,
    pub(crate) gradients: G,
}

impl<F, G> Functions for ClosureFunctions<F, G>
where
    F: FnMut(&[f64]) -> Result<Values, EvalError>,
    G: FnMut(&[f64]) -> Result<Gradients, EvalError>,
{
    fn values(&mut self, x: &[f64]) -> Result<Values, EvalError> {
        (self.values)(x)
    }
    fn gradients(&mut self, x: &[f64]) -> Result<(Gradients, Option<Values>), EvalError> {
        Ok(((self.gradients)(x)?, None))
    }
}

/// Prepares a program for an evaluation at the design point `x` (model units) after its
/// inputs are set: e.g. a continuation that brings an implicit operation's warm start to the
/// solution at `x` (a load path from rest), when Newton from the last state may not converge.
pub type PrepareFn = Box<dyn FnMut(&[f64], &mut Program) -> Result<(), EvalError>>;

/// The functions of a graph: one primal program for the objective and constraints, one
/// Jacobian program for their derivatives with respect to the design variables.
pub struct GraphFunctions {
    primal: Program,
    jacobian: JacobianProgram,
    inputs: Vec<(VarId, Range<usize>)>,
    outputs: Vec<(VarId, usize)>,
    reset_state: bool,
    prepare: Option<PrepareFn>,
}

impl std::fmt::Debug for GraphFunctions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphFunctions").field("inputs", &self.inputs).field("outputs", &self.outputs).finish()
    }
}

impl GraphFunctions {
    /// Compiles the programs for `outputs` (the first is the objective) as functions of the
    /// inputs `inputs`, flattened in order.
    ///
    /// # Errors
    /// As [`Problem::from_graph`](super::Problem::from_graph).
    pub fn new(g: &Graph, inputs: &[VarId], outputs: &[VarId]) -> Result<GraphFunctions, OptimizeError> {
        let primal = Program::compile(g, outputs)?;
        for &v in primal.inputs() {
            if !inputs.contains(&v) && g.input_default(v).is_none() {
                return Err(OptimizeError::InvalidProblem(format!(
                    "input {} is needed by the objective or a constraint but is neither a design variable nor has a default value",
                    g.label(v)
                )));
            }
        }
        let jacobian = JacobianProgram::new(g, outputs, inputs, Mode::Auto)?;
        let mut at = 0;
        let inputs = inputs
            .iter()
            .map(|&v| {
                let n = g.shape(v).size();
                at += n;
                (v, at - n..at)
            })
            .collect();
        let outputs = outputs.iter().map(|&v| (v, g.shape(v).size())).collect();
        Ok(GraphFunctions { primal, jacobian, inputs, outputs, reset_state: false, prepare: None })
    }

    /// Whether to reset the programs' run state (warm starts) before every evaluation.
    pub fn reset_state_each_evaluation(&mut self, reset: bool) {
        self.reset_state = reset;
    }

    /// Calls `prepare` on the primal and the Jacobian program before each of their runs,
    /// after the inputs are set and the state is reset.
    pub fn prepare_each_evaluation(&mut self, prepare: PrepareFn) {
        self.prepare = Some(prepare);
    }

    fn read_values(
        outputs: &[(VarId, usize)],
        get: impl Fn(usize) -> Result<Vec<f64>, EvalError>,
    ) -> Result<Values, EvalError> {
        let f = get(0)?[0];
        let mut c = Vec::new();
        for k in 1..outputs.len() {
            c.extend(get(k)?);
        }
        Ok(Values { f, c })
    }
}

impl Functions for GraphFunctions {
    fn values(&mut self, x: &[f64]) -> Result<Values, EvalError> {
        for (v, r) in &self.inputs {
            if self.primal.has_input(*v) {
                self.primal.set(*v, &x[r.clone()])?;
            }
        }
        if self.reset_state {
            self.primal.reset_state();
        }
        if let Some(prepare) = &mut self.prepare {
            prepare(x, &mut self.primal)?;
        }
        self.primal.run()?;
        let (primal, outputs) = (&self.primal, &self.outputs);
        Self::read_values(outputs, |k| primal.get(outputs[k].0).map(<[f64]>::to_vec))
    }

    fn gradients(&mut self, x: &[f64]) -> Result<(Gradients, Option<Values>), EvalError> {
        for (v, r) in &self.inputs {
            self.jacobian.set(*v, &x[r.clone()])?;
        }
        if self.reset_state {
            self.jacobian.program_mut().reset_state();
        }
        if let Some(prepare) = &mut self.prepare {
            prepare(x, self.jacobian.program_mut())?;
        }
        let jac = self.jacobian.evaluate()?;
        let n = jac.cols;
        let g = jac.row(0).to_vec();
        let jac_c = jac.data[n..].to_vec();
        let jp = &self.jacobian;
        let values = Self::read_values(&self.outputs, |k| jp.value(k).map(<[f64]>::to_vec))?;
        Ok((Gradients { g, jac: jac_c }, Some(values)))
    }
}
