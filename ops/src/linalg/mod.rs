//! Dense and sparse linear algebra: einsum and the products built on it, constant sparse
//! matrices times variables, dense linear solves, and batched 3×3 algebra.
//!
//! - `einsum`: [`Einsum`], one- and two-operand Einstein summation with einsum rules.
//! - `einsum_kernel`: the evaluation plan (label groups, gather tables, loop order) and loops.
//! - `einsum_blocked`: the plan's fast path for tiny row-major blocks (batched 3×3 algebra,
//!   element kernels, batched elementwise products and dots).
//! - `einsum_avx2`: hand-vectorised AVX2 kernels for the hexahedral element contractions.
//! - `products`: `matmul`, `mat_vec`, `dot`, `outer` as einsum builders.
//! - `sparse`: [`SparseMatrix`] (constant, from triplets) and `sparse_mat_vec`.
//! - `solve`: [`LinearSolve`], dense `solve`, `solve_transposed` and `solve_sharing` by LU, the
//!   factorization kept in run state ([`DenseLuState`]) and shared with the derivative solves.
//! - `small`: batched 3×3 `det3`, `cofactor3`, `inv3` and `cross`.

mod einsum;
mod einsum_avx2;
mod einsum_blocked;
mod einsum_jacobian;
mod einsum_kernel;
mod products;
mod small;
mod solve;
mod sparse;

pub use einsum::{Einsum, einsum};
pub use products::{dot, mat_vec, matmul, outer};
pub use small::{
    Cofactor3, CofactorPair, Cross, Det3, Inv3, ScaledCofactor3, cofactor_pair, cofactor3, cross, det3, inv3,
    scaled_cofactor3,
};
pub use solve::{DenseLuState, LinearSolve, solve, solve_sharing, solve_transposed};
pub use sparse::{SparseMatVec, SparseMatrix, sparse_mat_vec};
