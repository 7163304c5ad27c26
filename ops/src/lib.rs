//! The standard operation library of Anguilla. Every builder takes `&mut Graph`, checks shapes
//! at once, and adds one operation (or a short composition) whose derivative rules are graph
//! operations too.
//!
//! - `elementwise`: arithmetic with broadcasting, exp/log/trig/powers, smooth max/min.
//! - `broadcast`: `broadcast_to` and its transpose `sum_to`.
//! - `reduce`: sum, mean, product and Euclidean norm over axes.
//! - `recurrence`: the first-order linear recurrence along an axis (a scan).
//! - `layout`: reshape, axis permutation and transpose, expand_dims/squeeze/flatten.
//! - `slice`: strided slices, `pad` and `slice_update`.
//! - `gather`: `gather`/`scatter_add` of sub-arrays by index arrays.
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
mod gather;
mod kernel;
mod layout;
mod linalg;
mod model;
mod recurrence;
mod reduce;
mod slice;

pub use anguilla_graph::{scale, zeros};
pub use broadcast::{BroadcastTo, SumTo, broadcast_pair, broadcast_to, sum_to};
pub use concat::{Concat, Split, Stack, concat, split, stack};
pub use elementwise::*;
pub use expr::{ExprError, ParsedExpression, is_variable_name, parse_expression};
pub use gather::{Gather, Indices, ScatterAdd, gather, scatter_add};
pub use layout::{Permute, Reshape, expand_dims, flatten, permute, reshape, squeeze, transpose};
pub use linalg::*;
pub use model::{Model, Var, build};
pub use recurrence::{LinearRecurrence, linear_recurrence};
pub use reduce::{Mean, Norm, Prod, Sum, mean, mean_all, norm, prod, sum, sum_all};
pub use slice::{AxisSlice, Pad, Slice, SliceUpdate, pad, slice, slice_axes, slice_update};
