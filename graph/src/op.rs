//! The `Op` trait every operation implements, and what its rules see.

use crate::array::{ArrayMut, ArrayRef};
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::{OpId, VarId};
use crate::shape::{Shape, ShapeError};
use std::any::Any;
use std::fmt;

/// A tangent or cotangent: `None` is a symbolic zero shaped like the primal.
pub type Tangent = Option<VarId>;

/// How many threads a kernel may use. Results never depend on it beyond the summation order,
/// which each kernel keeps fixed.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum Par {
    /// One thread (the default: faer's thread pool is slower than sequential on 2 cores).
    #[default]
    Seq,
    /// Up to this many threads.
    Threads(usize),
}

/// Identifies run state shared by operations of one program (an implicit operation and its
/// adjoint share the factorization of ∂R/∂y through it).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StateKey(u64);

impl StateKey {
    /// A key distinct from every other key made in this process.
    pub fn fresh() -> Self {
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(1);
        StateKey(NEXT.fetch_add(1, Ordering::Relaxed))
    }
}

/// Per-run settings a program passes to every operation.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSettings {
    /// Solves converge to ~1e-13 relative instead of their own tolerance (derivative checks).
    pub tight_solves: bool,
    /// Solves may stop at this tolerance relative to their reference residual when it is
    /// looser than their own: for states only passed through on the way to a later one (the
    /// intermediate load steps of a continuation), whose accuracy does not reach the result.
    /// Ignored by tight solves.
    pub relaxed_rtol: Option<f64>,
    /// Where to look for non-finite values.
    pub check_finite: FiniteCheck,
    /// Thread budget for kernels.
    pub par: Par,
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings { tight_solves: false, relaxed_rtol: None, check_finite: FiniteCheck::Outputs, par: Par::Seq }
    }
}

/// Where a program checks for non-finite values.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum FiniteCheck {
    /// Never.
    Off,
    /// The requested outputs after each run; when one is not finite the run is repeated with
    /// every operation checked, so the error names the operation that produced it.
    #[default]
    Outputs,
    /// Every output of every operation, as it runs.
    EveryOp,
}

/// What an operation's `evaluate` gets besides its inputs and outputs.
pub struct EvalCtx<'a> {
    /// Scratch space of the length `Op::scratch_len` asked for; contents unspecified.
    pub scratch: &'a mut [f64],
    /// Run settings of the program.
    pub settings: &'a RunSettings,
    pub(crate) state: Option<&'a mut dyn OpState>,
}

impl<'a> EvalCtx<'a> {
    /// A context with no scratch and no state, for evaluating an operation outside a program.
    pub fn detached(settings: &'a RunSettings, scratch: &'a mut [f64]) -> Self {
        EvalCtx { scratch, settings, state: None }
    }
    /// A context carrying run state (for running a stateful operation by hand).
    pub fn with_state(settings: &'a RunSettings, scratch: &'a mut [f64], state: &'a mut dyn OpState) -> Self {
        EvalCtx { scratch, settings, state: Some(state) }
    }
    /// The run state this operation asked for with `Op::state_key`, if it has the type `T`.
    pub fn state<T: Any>(&mut self) -> Option<&mut T> {
        self.state.as_deref_mut().and_then(|s| s.as_any_mut().downcast_mut::<T>())
    }
}

/// Run state an operation keeps across runs of one program (warm starts, factorizations).
pub trait OpState: Any + Send {
    /// Forgets everything that makes the next run depend on earlier ones (warm starts).
    fn reset(&mut self);
    /// `self` as `Any`, for downcasting to the concrete state.
    fn as_any_mut(&mut self) -> &mut dyn Any;
    /// Called once per operation of the program that shares this state (its creator included),
    /// with that operation's name.
    fn attach(&mut self, _op: &'static str) {}
    /// Named counters for reports (solves, factorizations, ...).
    fn counters(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }
    /// The label of the operation whose warm start this state keeps, if it keeps one.
    fn warm_start_label(&self) -> Option<&str> {
        None
    }
    /// Makes `y` the warm start of the next run (a converged state saved from an earlier
    /// program, to resume a load path); `Err` with a message for a wrong length.
    fn set_warm_start(&mut self, _y: &[f64]) -> Result<(), String> {
        Err("this operation keeps no warm start".into())
    }
    /// A copy of this state that another program's operations with the same key can use
    /// (a loop's reverse sweep restores each step's factorizations from its forward sweep);
    /// `None` when the state cannot be copied. The copy's counters start at zero.
    fn snapshot(&self) -> Option<Box<dyn OpState>> {
        None
    }
    /// Moves the counters of `other` (a snapshot of this state that ran in its place) into this
    /// state's own, leaving `other`'s at zero.
    fn absorb_counters(&mut self, _other: &mut dyn OpState) {}
    /// How many floats (or float-sized values) the state holds, for memory reports.
    fn stored_len(&self) -> usize {
        0
    }
}

/// How one output of an operation depends on one input, element by element.
#[derive(Clone, Debug, PartialEq)]
pub enum Dependence {
    /// The output does not depend on this input.
    Independent,
    /// Output element k depends on input element k only (same size).
    Diagonal,
    /// Output element k may depend on every input element.
    Dense,
    /// Output element k depends on the input elements `cols[row_starts[k]..row_starts[k + 1]]`.
    Pattern {
        /// Offsets into `cols`, one per output element plus one.
        row_starts: Vec<usize>,
        /// Input element indices, sorted within each row.
        cols: Vec<usize>,
    },
}

/// The node being differentiated, as a rule sees it: input and output ids and shapes.
#[derive(Clone, Debug)]
pub struct Site {
    pub(crate) op: OpId,
    pub(crate) inputs: Vec<VarId>,
    pub(crate) outputs: Vec<VarId>,
    pub(crate) input_shapes: Vec<Shape>,
    pub(crate) output_shapes: Vec<Shape>,
}

impl Site {
    /// The operation node.
    pub fn op(&self) -> OpId {
        self.op
    }
    /// Input `i` of the primal operation.
    pub fn input(&self, i: usize) -> VarId {
        self.inputs[i]
    }
    /// Output `j` of the primal operation.
    pub fn output(&self, j: usize) -> VarId {
        self.outputs[j]
    }
    /// All inputs.
    pub fn inputs(&self) -> &[VarId] {
        &self.inputs
    }
    /// All outputs.
    pub fn outputs(&self) -> &[VarId] {
        &self.outputs
    }
    /// Shape of input `i`.
    pub fn input_shape(&self, i: usize) -> &Shape {
        &self.input_shapes[i]
    }
    /// Shape of output `j`.
    pub fn output_shape(&self, j: usize) -> &Shape {
        &self.output_shapes[j]
    }
}

/// Access to an operation as `Any`, so passes can recognise particular operations.
pub trait AsAny {
    /// `self` as `Any`.
    fn as_any(&self) -> &dyn Any;
}
impl<T: Any> AsAny for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// An operation: shape inference, a numeric forward pass, and forward/reverse derivative rules
/// that build graph nodes (so that derivatives can be differentiated again).
///
/// Rules never compute numbers; any operation they use needs rules of its own. An operation that
/// is not differentiable returns [`GraphError::NotDifferentiable`] from its rule explicitly.
pub trait Op: AsAny + fmt::Debug + Send + Sync + 'static {
    /// The builder's name in snake case, used in errors, dumps and CLI output.
    fn name(&self) -> &'static str;

    /// Output shapes for the given input shapes; all validation happens here.
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError>;

    /// Computes the outputs from the inputs. May rely on `infer` having accepted the shapes.
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError>;

    /// Forward rule: output tangents from input tangents (`None` = zero).
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError>;

    /// Reverse rule: input cotangents from output cotangents; `None` where `!wanted[i]`.
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError>;

    /// Scratch `f64`s `evaluate` needs for these input shapes.
    fn scratch_len(&self, _inputs: &[Shape]) -> usize {
        0
    }

    /// Element-level dependence of `output` on `input` (for sparsity detection); `Dense` is
    /// always a correct answer.
    fn dependence(&self, _output: usize, _input: usize, _inputs: &[Shape]) -> Dependence {
        Dependence::Dense
    }

    /// Numeric values of ∂output/∂input in the order of `dependence` (row by row), for sparse
    /// Jacobian assembly. `None` when the operation does not provide them.
    fn local_jacobian(
        &self,
        _output: usize,
        _input: usize,
        _x: &[ArrayRef<'_>],
        _y: &[ArrayRef<'_>],
        _values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        None
    }

    /// Operations that keep state across runs of a program (warm starts, factorizations)
    /// return a key; operations with the same key in one program share one state.
    fn state_key(&self) -> Option<StateKey> {
        None
    }

    /// Creates the state for `state_key` (called once per program).
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        None
    }

    /// Parameters worth showing in a graph dump, if any.
    fn describe(&self) -> String {
        String::new()
    }
}

/// Checks the number of inputs and returns them as an array.
pub fn arity<'a, const N: usize>(op: &dyn Op, inputs: &'a [Shape]) -> Result<&'a [Shape; N], ShapeError> {
    inputs.try_into().map_err(|_| ShapeError::new(format!("{} takes {N} inputs, got {}", op.name(), inputs.len())))
}

/// Checks that all inputs share one shape and returns it (for elementwise operations).
pub fn same_shapes(op: &dyn Op, inputs: &[Shape]) -> Result<Shape, ShapeError> {
    let first = inputs.first().ok_or_else(|| ShapeError::new(format!("{} needs inputs", op.name())))?;
    for s in &inputs[1..] {
        if s != first {
            let all: Vec<String> = inputs.iter().map(|s| s.to_string()).collect();
            return Err(ShapeError::new(format!("shapes differ: {}", all.join(" vs "))));
        }
    }
    Ok(first.clone())
}
