//! The standard operation library of Anguilla. Every builder takes `&mut Graph`, checks shapes
//! at once, and adds one operation (or a short composition) whose derivative rules are graph
//! operations too.
//!
//! - `elementwise`: arithmetic with broadcasting, exp/log/trig/powers, smooth max/min.
//! - `broadcast`: `broadcast_to` and its transpose `sum_to`.
//! - `expr`: text expressions (the `anguilla expr` grammar) parsed into graph nodes.
#![warn(missing_docs)]

mod broadcast;
mod elementwise;
mod expr;
mod kernel;

pub use anguilla_graph::{scale, zeros};
pub use broadcast::{BroadcastTo, SumTo, broadcast_pair, broadcast_to, sum_to};
pub use elementwise::*;
pub use expr::{ExprError, ParsedExpression, is_variable_name, parse_expression};
