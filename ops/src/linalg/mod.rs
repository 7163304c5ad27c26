//! Dense and sparse linear algebra: einsum and the products built on it, constant sparse
//! matrices times variables, dense linear solves, and batched 3×3 algebra.
//!
//! - `einsum`: [`Einsum`], one- and two-operand Einstein summation with einsum rules.
//! - `products`: `matmul`, `mat_vec`, `dot`, `outer` as einsum builders.

mod einsum;
mod einsum_kernel;
mod products;

pub use einsum::{Einsum, einsum};
pub use products::{dot, mat_vec, matmul, outer};
