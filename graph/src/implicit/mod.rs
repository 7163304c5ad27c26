//! Implicit operations: states `y` defined by `R(y, p) = 0`, solved by a nonlinear solver and
//! differentiated by the implicit function theorem.
//!
//! The model author writes only the residual, as a closure that builds it on fresh state and
//! parameter variables of a sub-graph. The result is one node of the outer graph whose outputs
//! are the converged states. `∂R/∂y` is assembled sparse (pattern detected from the operations'
//! declared dependence, columns colored, one forward run per color) and factorized by the
//! given linear solver; the program keeps the last factorization, so the adjoint of a solve
//! costs triangular solves only. Implicit operations nest: one may sit inside another's
//! residual.

mod accumulate;
mod assemble;
mod op;
mod sparsity;
mod state;

pub use sparsity::{color_columns, detect_sparsity};

use crate::array::Array;
use crate::error::GraphError;
use crate::graph::Graph;
use crate::ids::VarId;
use crate::linear::LinearSolver;
use crate::nonlinear::NonlinearSolver;
use crate::op::StateKey;
use crate::program::Program;
use crate::shape::{Shape, ShapeError};
use assemble::JacobianAssembler;
use op::ImplicitSolve;
use std::sync::{Arc, Mutex};

/// Where a warm-started solve starts (with [`ImplicitOptions::warm_start`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Predictor {
    /// The last converged state.
    #[default]
    LastState,
    /// The secant through the last two converged states, extrapolated to the new parameters
    /// when they lie on the line through the last two parameter vectors (as in a load sweep):
    /// with `d₀ = p₁ − p₀` and `d₁ = p − p₁`, `y = y₁ + t·(y₁ − y₀)`, `t = d₁·d₀ / d₀·d₀`, for
    /// `t` in `[−1, 4]`; the last state otherwise, and again from the last state when the solve
    /// from the extrapolated state fails. A first-order predictor for path following that costs
    /// no factorization; deterministic (it depends only on the converged states and
    /// parameters).
    Secant,
}

/// How an implicit operation is solved.
#[derive(Clone, Debug)]
pub struct ImplicitOptions {
    /// A name for logs and errors (prefixed with the graph's namespace).
    pub name: String,
    /// The nonlinear solver (Newton, Gauss–Seidel, ...).
    pub solver: Arc<dyn NonlinearSolver>,
    /// The linear solver for `∂R/∂y` (sparse LU, LLT, dense LU).
    pub linear: Arc<dyn LinearSolver>,
    /// Start each solve from the last converged state of this program (reset with
    /// `Program::reset_state`); otherwise from the initial guess every time.
    pub warm_start: bool,
    /// Where warm-started solves start.
    pub predictor: Predictor,
    /// Print the solver's per-iteration log to stderr.
    pub log: bool,
    /// Lower bounds on the states, concatenated (`-inf` where unbounded).
    pub lower: Option<Vec<f64>>,
    /// Upper bounds on the states, concatenated (`+inf` where unbounded).
    pub upper: Option<Vec<f64>>,
}

impl ImplicitOptions {
    /// Options with warm starts from the last state on, no log and no bounds.
    pub fn new(name: &str, solver: Arc<dyn NonlinearSolver>, linear: Arc<dyn LinearSolver>) -> Self {
        ImplicitOptions {
            name: name.to_string(),
            solver,
            linear,
            warm_start: true,
            predictor: Predictor::LastState,
            log: false,
            lower: None,
            upper: None,
        }
    }
}

/// Everything an implicit operation and its derivative operations share.
pub(crate) struct ImplicitDef {
    pub(crate) label: String,
    pub(crate) sub: Graph,
    pub(crate) states: Vec<VarId>,
    pub(crate) params: Vec<VarId>,
    pub(crate) residuals: Vec<VarId>,
    pub(crate) state_shapes: Vec<Shape>,
    pub(crate) state_sizes: Vec<usize>,
    pub(crate) residual_shapes: Vec<Shape>,
    pub(crate) param_shapes: Vec<Shape>,
    pub(crate) guess: Vec<f64>,
    pub(crate) lower: Option<Vec<f64>>,
    pub(crate) upper: Option<Vec<f64>>,
    pub(crate) options: ImplicitOptions,
    pub(crate) key: StateKey,
    /// Programs compiled while validating, handed to the first run state.
    template: Mutex<Option<(Program, JacobianAssembler)>>,
}

impl std::fmt::Debug for ImplicitDef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImplicitDef").field("label", &self.label).field("states", &self.state_shapes).finish()
    }
}

impl ImplicitDef {
    pub(crate) fn check_params(&self, inputs: &[Shape]) -> Result<(), ShapeError> {
        if inputs != self.param_shapes.as_slice() {
            let got: Vec<String> = inputs.iter().map(|s| s.to_string()).collect();
            let want: Vec<String> = self.param_shapes.iter().map(|s| s.to_string()).collect();
            return Err(ShapeError::new(format!(
                "{}: parameters have shapes [{}], the residual was built for [{}]",
                self.label,
                got.join(", "),
                want.join(", ")
            )));
        }
        Ok(())
    }

    fn compile(
        sub: &Graph,
        states: &[VarId],
        params: &[VarId],
        residuals: &[VarId],
    ) -> Result<(Program, JacobianAssembler), GraphError> {
        let residual = Program::compile(sub, residuals)?;
        let jacobian = JacobianAssembler::new(sub, states, params, residuals)?;
        Ok((residual, jacobian))
    }

    /// The residual and Jacobian programs for a new run state.
    pub(crate) fn programs(&self) -> (Program, JacobianAssembler) {
        if let Some(t) = self.template.lock().map(|mut t| t.take()).unwrap_or(None) {
            return t;
        }
        // Compiling succeeded when the operation was built and is deterministic, so it
        // succeeds again.
        Self::compile(&self.sub, &self.states, &self.params, &self.residuals)
            .expect("an implicit operation's programs compiled when it was built")
    }
}

/// Adds an implicit operation: states `y` with `R(y, p) = 0` for the parameters `params`.
///
/// `guess` gives each state's shape and initial value. `residual` receives a fresh sub-graph
/// and, in it, one variable per state and per parameter; it returns one residual per state,
/// each with as many elements as its state. Returns the converged states as variables of `g`.
///
/// # Errors
/// If the residual closure fails, returns the wrong number or sizes of residuals, uses inputs
/// other than the given state and parameter variables, or the bounds have the wrong length.
#[track_caller]
pub fn implicit(
    g: &mut Graph,
    params: &[VarId],
    guess: &[Array],
    residual: impl FnOnce(&mut Graph, &[VarId], &[VarId]) -> Result<Vec<VarId>, GraphError>,
    options: ImplicitOptions,
) -> Result<Vec<VarId>, GraphError> {
    for &p in params {
        g.check_var(p)?;
    }
    let label = {
        let ns = g.current_namespace();
        if ns.is_empty() { options.name.clone() } else { format!("{ns}.{}", options.name) }
    };
    let mut sub = Graph::new();
    let states: Vec<VarId> =
        guess.iter().enumerate().map(|(k, a)| sub.input(&format!("y{k}"), a.shape.clone())).collect();
    let sub_params: Vec<VarId> =
        params.iter().enumerate().map(|(k, &p)| sub.input(&format!("p{k}"), g.shape(p).clone())).collect();
    let residuals = residual(&mut sub, &states, &sub_params)?;
    let invalid = |m: String| GraphError::Invalid(format!("implicit {label}: {m}"));
    if residuals.len() != states.len() {
        return Err(invalid(format!("{} residuals for {} states", residuals.len(), states.len())));
    }
    for (k, (&r, &s)) in residuals.iter().zip(&states).enumerate() {
        sub.check_var(r)?;
        if sub.shape(r).size() != sub.shape(s).size() {
            return Err(invalid(format!(
                "residual {k} has shape {} but state {k} has shape {}",
                sub.shape(r),
                sub.shape(s)
            )));
        }
    }
    let needed = sub.ancestors(&residuals);
    if let Some(v) =
        sub.var_ids().find(|&v| needed.vars[v] && sub.is_input(v) && !states.contains(&v) && !sub_params.contains(&v))
    {
        return Err(invalid(format!(
            "the residual uses {}, which is neither a state nor a parameter (pass outer values as parameters)",
            sub.label(v)
        )));
    }
    let n: usize = states.iter().map(|&s| sub.shape(s).size()).sum();
    for (name, b) in [("lower", &options.lower), ("upper", &options.upper)] {
        if let Some(b) = b.as_ref().filter(|b| b.len() != n) {
            return Err(invalid(format!("{name} bounds have {} values for {n} unknowns", b.len())));
        }
    }
    let template = ImplicitDef::compile(&sub, &states, &sub_params, &residuals)?;
    let def = ImplicitDef {
        label,
        state_shapes: states.iter().map(|&s| sub.shape(s).clone()).collect(),
        state_sizes: states.iter().map(|&s| sub.shape(s).size()).collect(),
        residual_shapes: residuals.iter().map(|&r| sub.shape(r).clone()).collect(),
        param_shapes: params.iter().map(|&p| g.shape(p).clone()).collect(),
        guess: guess.iter().flat_map(|a| a.data.iter().copied()).collect(),
        lower: options.lower.clone(),
        upper: options.upper.clone(),
        sub,
        states,
        params: sub_params,
        residuals,
        options,
        key: StateKey::fresh(),
        template: Mutex::new(Some(template)),
    };
    g.apply(ImplicitSolve { def: Arc::new(def) }, params)
}

#[cfg(test)]
mod tests;
