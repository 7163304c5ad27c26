//! The standard operation library of Anguilla. Every builder takes `&mut Graph`, checks shapes
//! at once, and adds one operation (or a short composition) whose derivative rules are graph
//! operations too.
//!
//! - `elementwise`: arithmetic with broadcasting, exp/log/trig/powers, smooth max/min.
//! - `broadcast`: `broadcast_to` and its transpose `sum_to`.
//! - `reduce`: sum, mean, product and Euclidean norm over axes; the linear recurrence (scan).
//! - `layout`: reshape, axis permutation and transpose, expand_dims/squeeze/flatten.
//! - `index`: strided slices, `pad` and `slice_update`, `gather`/`scatter_add` by index arrays.
//! - `concat`: `concat`, `stack` and the multi-output `split`.
//! - `model`: [`build`], [`Model`] and [`Var`]: operator overloading for model authors.
//! - `expr`: text expressions (the `anguilla expr` grammar) parsed into graph nodes.
//! - `linalg`: einsum and matrix products, constant sparse matrix products, dense solves,
//!   batched 3×3 determinant, inverse, cofactor and cross product.
#![warn(missing_docs)]

mod broadcast;
mod concat;
mod elementwise;
mod expr;
mod index;
mod kernel;
mod layout;
mod linalg;
mod model;
mod reduce;

pub use anguilla_graph::{scale, zeros};
pub use broadcast::{BroadcastTo, SumTo, broadcast_pair, broadcast_to, sum_to};
pub use concat::{Concat, Split, Stack, concat, split, stack};
pub use elementwise::*;
pub use expr::{ExprError, ParsedExpression, is_variable_name, parse_expression};
pub use index::{
    AxisSlice, Gather, Indices, Pad, ScatterAdd, Slice, SliceUpdate, gather, pad, scatter_add, slice, slice_axes,
    slice_update,
};
pub use layout::{Permute, Reshape, expand_dims, flatten, permute, reshape, squeeze, transpose};
pub use linalg::*;
pub use model::{Model, Var, build};
pub use reduce::{
    LinearRecurrence, Mean, Norm, Prod, Sum, linear_recurrence, mean, mean_all, norm, prod, sum, sum_all,
};
