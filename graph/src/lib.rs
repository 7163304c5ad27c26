//! The graph core of Anguilla: an expression graph of n-d `f64` arrays, the [`Op`] trait every
//! operation implements, derivative transforms that build more graph, and compiled programs.
//!
//! - `ids`: typed [`VarId`]/[`OpId`] and [`IdVec`] side tables.
//! - `shape`, `array`: [`Shape`] (row-major, scalars are `[]`) and arrays/views.
//! - `op`: the [`Op`] trait, [`Site`], [`EvalCtx`], run settings and state.
//! - `graph`: [`Graph`] with builders, names, namespaces, reachability, `verify`, `dump`.
//! - `marks`: design-variable, objective and constraint marks with bounds and scaling.
//! - `structural`: the operations the transforms need (`constant`, `zeros`, `add`, `scale`).
//! - `autodiff`: [`vjp`], [`jvp`], [`derivative`], [`hvp`].
//! - `program`: [`Program`], compiled once and run many times without allocating.
//! - `jacobian`: [`JacobianProgram`], Jacobians in the cheaper direction.
//! - `linear`: the [`LinearSolver`]/[`Factorization`] traits and [`SparsityPattern`].
//! - `nonlinear`: the [`NonlinearSystem`]/[`NonlinearSolver`] traits implicit operations use.
//! - `implicit`: [`implicit`] operations (`R(y, p) = 0`) with sparse Jacobians and adjoints.
//! - `scan`: time loops with a carried state and a checkpointed reverse sweep.
//! - `check`: [`check_derivatives`] against central finite differences.
//! - `testing` (feature `testing`): `testing::check_op` for operation authors.
#![warn(missing_docs)]

mod array;
mod autodiff;
mod check;
mod error;
mod graph;
mod ids;
mod implicit;
mod jacobian;
mod linear;
mod marks;
mod nonlinear;
mod op;
mod program;
mod scan;
mod shape;
mod structural;
#[cfg(any(test, feature = "testing"))]
pub mod testing;

pub use array::{Array, ArrayMut, ArrayRef};
pub use autodiff::{derivative, hvp, jvp, jvp_blocked, vjp, vjp_blocked};
pub use check::{CheckEntry, CheckOptions, CheckReport, check_derivatives};
pub use error::{EvalError, EvalErrorKind, FailureReason, GraphError, OpContext, SolveFailure};
pub use graph::{Graph, Node, Reach, VarSource};
pub use ids::{Id, IdVec, OpId, VarId};
pub use implicit::{ImplicitOptions, Predictor, color_columns, detect_sparsity, implicit};
pub use jacobian::{Jacobian, JacobianProgram, Mode};
pub use linear::{Factorization, Inertia, LinearError, LinearKind, LinearSolver, SparsityPattern};
pub use marks::{Bounds, Constraint, DesignVariable, Objective};
pub use nonlinear::{IterationLog, JacobianError, NonlinearSolver, NonlinearSystem, SolveContext, SolveReport};
pub use op::{
    AsAny, Dependence, EvalCtx, FiniteCheck, Op, OpState, Par, RunSettings, Site, StateKey, Tangent, arity, same_shapes,
};
pub use program::{CompileOptions, Program};
pub use scan::{ScanOptions, StepOutputs, scan};
pub use shape::{Shape, ShapeError, broadcast_shapes};
pub use structural::{Add, Constant, Scale, Zeros, add, add_tangents, materialize, scale, zeros};
