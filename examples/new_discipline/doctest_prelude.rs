// What every code block of docs/model-authors.md starts with (one hidden line includes this
// file): the discipline's files as modules, and the names its excerpts use. A block that shows
// an item defines it again at its top level, where it shadows the glob-imported one.

mod kernel {
    include!(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/new_discipline/kernel.rs"));
}
mod op {
    include!(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/new_discipline/op.rs"));
}
mod rod {
    include!(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/new_discipline/rod.rs"));
}
mod rules {
    include!(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/new_discipline/rules.rs"));
}
#[allow(unused_imports)]
use {
    anguilla_graph::{
        Array, ArrayMut, ArrayRef, Bounds, CheckOptions, CheckReport, Dependence, EvalCtx, EvalError, Graph,
        GraphError, Op, Program, ScanOptions, Shape, ShapeError, Site, StepOutputs, Tangent, VarId, arity,
        check_derivatives, implicit, materialize, scale, scan,
    },
    anguilla_models::geometry::{BasisMatrix, KnotVector, basis_sparse},
    anguilla_ops::{SparseMatrix, add, mul, slice, sparse_mat_vec, sub, sum_all},
    anguilla_solvers::{Control, Iteration, Problem, SqpOptions, SqpReport, implicit_options, sqp},
    kernel::*,
    op::*,
    rod::*,
    rules::*,
};
