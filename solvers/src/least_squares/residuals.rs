//! Residual models for least squares: a residual vector and its Jacobian with respect to the
//! parameters, from a graph's compiled programs or from plain closures, and a wrapper that
//! records evaluations for histories and replays them for hot starts.

use crate::optimize::{EvaluationKind, EvaluationRecord, Gradients, OptimizeError, Outcome, Values};
use anguilla_graph::{EvalError, Graph, JacobianProgram, Mode, Program, VarId};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::ops::Range;
use std::rc::Rc;

/// A residual vector `r(x)` (`n_residuals` entries) of `n_params` parameters, with its Jacobian.
///
/// Failures are values: an [`EvalError`] makes the solver shorten its step.
pub trait Residuals {
    /// Number of parameters.
    fn n_params(&self) -> usize;

    /// Number of residuals.
    fn n_residuals(&self) -> usize;

    /// Writes `r(x)` into `r`.
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError>;

    /// Writes `∂r/∂x` at `x` into `jac`, row-major `n_residuals × n_params`.
    ///
    /// # Errors
    /// The model's evaluation error at `x`.
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError>;
}

/// Residuals from two closures: `r(x, out)` and `J(x, out)` (row-major).
pub struct ClosureResiduals<F, J> {
    n_params: usize,
    n_residuals: usize,
    residuals: F,
    jacobian: J,
}

impl<F, J> ClosureResiduals<F, J>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
    J: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
{
    /// Residuals of `n_params` parameters with `n_residuals` entries.
    pub fn new(n_params: usize, n_residuals: usize, residuals: F, jacobian: J) -> Self {
        ClosureResiduals { n_params, n_residuals, residuals, jacobian }
    }
}

impl<F, J> Residuals for ClosureResiduals<F, J>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
    J: FnMut(&[f64], &mut [f64]) -> Result<(), EvalError>,
{
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_residuals(&self) -> usize {
        self.n_residuals
    }
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        (self.residuals)(x, r)
    }
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError> {
        (self.jacobian)(x, jac)
    }
}

/// Residuals of a graph: one variable (any shape, flattened) as a function of parameter
/// inputs, through a compiled [`Program`] and a [`JacobianProgram`] (forward mode when there
/// are fewer parameters than residuals, as usual in calibration).
pub struct GraphResiduals {
    primal: Program,
    jacobian: JacobianProgram,
    residual: VarId,
    params: Vec<(VarId, Range<usize>)>,
    n_params: usize,
    n_residuals: usize,
}

impl std::fmt::Debug for GraphResiduals {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphResiduals")
            .field("n_params", &self.n_params)
            .field("n_residuals", &self.n_residuals)
            .finish()
    }
}

impl GraphResiduals {
    /// Compiles the residual `residual` as a function of the inputs `params`, flattened in
    /// order.
    ///
    /// # Errors
    /// [`OptimizeError::InvalidProblem`] when a parameter is not an input or an input the
    /// residual needs has no default; [`OptimizeError::Graph`] when compiling fails.
    pub fn new(g: &Graph, residual: VarId, params: &[VarId]) -> Result<GraphResiduals, OptimizeError> {
        for &p in params {
            if !g.contains(p) || !g.is_input(p) {
                return Err(OptimizeError::InvalidProblem(format!("{}: a parameter must be an input", g.label(p))));
            }
        }
        let primal = Program::compile(g, &[residual])?;
        for &v in primal.inputs() {
            if !params.contains(&v) && g.input_default(v).is_none() {
                return Err(OptimizeError::InvalidProblem(format!(
                    "input {} is needed by the residual but is neither a parameter nor has a default value",
                    g.label(v)
                )));
            }
        }
        let jacobian = JacobianProgram::new(g, &[residual], params, Mode::Auto)?;
        let mut at = 0;
        let params: Vec<(VarId, Range<usize>)> = params
            .iter()
            .map(|&v| {
                let n = g.shape(v).size();
                at += n;
                (v, at - n..at)
            })
            .collect();
        Ok(GraphResiduals { primal, jacobian, residual, params, n_params: at, n_residuals: g.shape(residual).size() })
    }
}

impl Residuals for GraphResiduals {
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_residuals(&self) -> usize {
        self.n_residuals
    }
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        for (v, range) in &self.params {
            if self.primal.has_input(*v) {
                self.primal.set(*v, &x[range.clone()])?;
            }
        }
        self.primal.run()?;
        r.copy_from_slice(self.primal.get(self.residual)?);
        Ok(())
    }
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError> {
        for (v, range) in &self.params {
            self.jacobian.set(*v, &x[range.clone()])?;
        }
        let j = self.jacobian.evaluate()?;
        jac.copy_from_slice(&j.data);
        Ok(())
    }
}

/// The shared record of a [`RecordingResiduals`]: evaluations made since the last
/// [`take`](EvaluationLog::take), and the recorded ones still to replay.
#[derive(Debug, Default)]
struct LogState {
    replay: VecDeque<EvaluationRecord>,
    log: Vec<EvaluationRecord>,
    live: usize,
    replayed: usize,
}

/// A handle on the evaluations a [`RecordingResiduals`] made, for the observer that writes the
/// history while the solver holds the residuals.
#[derive(Clone, Debug, Default)]
pub struct EvaluationLog(Rc<RefCell<LogState>>);

impl EvaluationLog {
    /// The evaluations since the last call, in order (residuals as `Values { f: ‖r‖², c: r }`,
    /// Jacobians as `Gradients { g: [], jac }`).
    pub fn take(&self) -> Vec<EvaluationRecord> {
        let mut s = self.0.borrow_mut();
        s.live = 0;
        std::mem::take(&mut s.log)
    }

    /// Evaluations since the last [`take`](Self::take) that ran on the model (not replayed).
    pub fn live_pending(&self) -> usize {
        self.0.borrow().live
    }

    /// Evaluations answered from the replay so far.
    pub fn replayed(&self) -> usize {
        self.0.borrow().replayed
    }

    /// Hot start: evaluations requested in this order at these points (bitwise) are answered
    /// from `records` until the first mismatch.
    pub fn set_replay(&self, records: Vec<EvaluationRecord>) {
        self.0.borrow_mut().replay = records.into();
    }

    fn next_replay(&self, kind: EvaluationKind, x: &[f64]) -> Option<Outcome> {
        let mut s = self.0.borrow_mut();
        let matches = s.replay.front().is_some_and(|r| {
            r.kind == kind && r.x.len() == x.len() && r.x.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits())
        });
        if matches {
            s.replayed += 1;
            s.replay.pop_front().map(|r| r.outcome)
        } else {
            s.replay.clear();
            None
        }
    }

    fn push(&self, record: EvaluationRecord, live: bool) {
        let mut s = self.0.borrow_mut();
        if live {
            s.live += 1;
        }
        s.log.push(record);
    }
}

/// Residuals that record every evaluation (for a history) and replay recorded ones (for a hot
/// start), around any other [`Residuals`].
pub struct RecordingResiduals<'a> {
    inner: &'a mut dyn Residuals,
    log: EvaluationLog,
}

impl<'a> RecordingResiduals<'a> {
    /// Wraps `inner`; the returned log sees every evaluation.
    pub fn new(inner: &'a mut dyn Residuals) -> (Self, EvaluationLog) {
        let log = EvaluationLog::default();
        (RecordingResiduals { inner, log: log.clone() }, log)
    }
}

impl Residuals for RecordingResiduals<'_> {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }
    fn n_residuals(&self) -> usize {
        self.inner.n_residuals()
    }
    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        let (result, live) = match self.log.next_replay(EvaluationKind::Values, x) {
            Some(Outcome::Values(v)) if v.c.len() == r.len() => {
                r.copy_from_slice(&v.c);
                (Ok(()), false)
            }
            Some(Outcome::Failed(e)) => (Err(e), false),
            _ => (self.inner.residuals(x, r), true),
        };
        let outcome = match &result {
            Ok(()) => Outcome::Values(Values { f: r.iter().map(|v| v * v).sum(), c: r.to_vec() }),
            Err(e) => Outcome::Failed(e.clone()),
        };
        self.log.push(EvaluationRecord { kind: EvaluationKind::Values, x: x.to_vec(), outcome }, live);
        result
    }
    fn jacobian(&mut self, x: &[f64], jac: &mut [f64]) -> Result<(), EvalError> {
        let (result, live) = match self.log.next_replay(EvaluationKind::Gradients, x) {
            Some(Outcome::Gradients(d, _)) if d.jac.len() == jac.len() => {
                jac.copy_from_slice(&d.jac);
                (Ok(()), false)
            }
            Some(Outcome::Failed(e)) => (Err(e), false),
            _ => (self.inner.jacobian(x, jac), true),
        };
        let outcome = match &result {
            Ok(()) => Outcome::Gradients(Gradients { g: Vec::new(), jac: jac.to_vec() }, None),
            Err(e) => Outcome::Failed(e.clone()),
        };
        self.log.push(EvaluationRecord { kind: EvaluationKind::Gradients, x: x.to_vec(), outcome }, live);
        result
    }
}
