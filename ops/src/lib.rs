//! The standard operation library of Anguilla. Every builder takes `&mut Graph`, checks shapes
//! at once, and adds one operation (or a short composition) whose derivative rules are graph
//! operations too.
//!
//! - `elementwise`: arithmetic with broadcasting, exp/log/trig/powers, smooth max/min.
//! - `broadcast`: `broadcast_to` and its transpose `sum_to`.
//! - `linalg`: einsum and matrix products, constant sparse matrix products, dense solves,
//!   batched 3×3 determinant, inverse, cofactor and cross product.
#![warn(missing_docs)]

mod broadcast;
mod elementwise;
mod kernel;
mod linalg;

pub use anguilla_graph::{scale, zeros};
pub use broadcast::{BroadcastTo, SumTo, broadcast_pair, broadcast_to, sum_to};
pub use elementwise::*;
pub use linalg::*;
