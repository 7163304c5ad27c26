//! The standard operation library of Anguilla. Every builder takes `&mut Graph`, checks shapes
//! at once, and adds one operation (or a short composition) whose derivative rules are graph
//! operations too.
//!
//! - `elementwise`: arithmetic with broadcasting, exp/log/trig/powers, smooth max/min.
//! - `broadcast`: `broadcast_to` and its transpose `sum_to`.
#![warn(missing_docs)]

mod broadcast;
mod elementwise;
mod kernel;

pub use anguilla_graph::{scale, zeros};
pub use broadcast::{BroadcastTo, SumTo, broadcast_pair, broadcast_to, sum_to};
pub use elementwise::*;
