//! Matrix and vector products (`matmul`, `mat_vec`, `dot`, `outer`) as thin builders on
//! [`einsum`](super::einsum), batched over equal leading axes.
//!
//! Each builder checks its shapes under its own name and adds one [`Einsum`](super::Einsum)
//! node (named `einsum` in dumps, with the spec as its parameter); the rules are einsum's.

use super::einsum::einsum;
use anguilla_graph::{Graph, GraphError, Shape, VarId};

const BATCH_LABELS: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZ";

pub(crate) fn batch_labels(g: &Graph, op: &'static str, rank: usize) -> Result<String, GraphError> {
    if rank > BATCH_LABELS.len() {
        return Err(g.shape_error(op, format!("at most {} batch axes are supported, found {rank}", BATCH_LABELS.len())));
    }
    Ok(String::from_utf8_lossy(&BATCH_LABELS[..rank]).into_owned())
}

fn shapes(g: &Graph, a: VarId, b: VarId) -> Result<(Shape, Shape), GraphError> {
    for v in [a, b] {
        if !g.contains(v) {
            return Err(GraphError::UnknownVar(v));
        }
    }
    Ok((g.shape(a).clone(), g.shape(b).clone()))
}

/// Matrix product `c = a·b` of `a` (…, m, k) and `b` (…, k, n), batched over equal leading
/// axes: `c[…, i, j] = Σ_l a[…, i, l]·b[…, l, j]`.
///
/// # Rules
/// As [`Einsum`](super::Einsum) with spec `"…ik,…kj->…ij"`: `c_dot = a_dot·b + a·b_dot`,
/// `a_bar = c_bar·bᵀ`, `b_bar = aᵀ·c_bar`.
///
/// # Errors
/// [`GraphError::Shape`] (op `matmul`) when an operand has fewer than two axes, the ranks or
/// leading axes differ, or the inner dimensions differ.
#[track_caller]
pub fn matmul(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    let (sa, sb) = shapes(g, a, b)?;
    if sa.rank() < 2 || sb.rank() < 2 {
        return Err(g.shape_error("matmul", format!("operands need at least 2 axes: a is {sa}, b is {sb}")));
    }
    let r = sa.rank();
    if sb.rank() != r || sa[..r - 2] != sb[..r - 2] {
        return Err(g.shape_error("matmul", format!("leading (batch) axes differ: a is {sa}, b is {sb}")));
    }
    if sa[r - 1] != sb[r - 2] {
        return Err(g.shape_error("matmul", format!("inner dimensions differ: a is {sa}, b is {sb}")));
    }
    let p = batch_labels(g, "matmul", r - 2)?;
    einsum(g, &format!("{p}ik,{p}kj->{p}ij"), &[a, b])
}

/// Matrix–vector product `y = a·x` of `a` (…, m, n) and `x` (…, n), batched over equal leading
/// axes: `y[…, i] = Σ_j a[…, i, j]·x[…, j]`.
///
/// # Rules
/// As [`Einsum`](super::Einsum) with spec `"…ij,…j->…i"`: `y_dot = a_dot·x + a·x_dot`,
/// `a_bar = y_bar ⊗ x`, `x_bar = aᵀ·y_bar`.
///
/// # Errors
/// [`GraphError::Shape`] (op `mat_vec`) when `a` has fewer than two axes, the leading axes
/// differ, or the inner dimensions differ.
#[track_caller]
pub fn mat_vec(g: &mut Graph, a: VarId, x: VarId) -> Result<VarId, GraphError> {
    let (sa, sx) = shapes(g, a, x)?;
    if sa.rank() < 2 || sx.rank() + 1 != sa.rank() || sa[..sa.rank() - 2] != sx[..sx.rank() - 1] {
        return Err(g.shape_error(
            "mat_vec",
            format!("expected a of shape (…, m, n) and x of shape (…, n) with equal leading axes: a is {sa}, x is {sx}"),
        ));
    }
    if sa[sa.rank() - 1] != sx[sx.rank() - 1] {
        return Err(g.shape_error("mat_vec", format!("inner dimensions differ: a is {sa}, x is {sx}")));
    }
    let p = batch_labels(g, "mat_vec", sx.rank() - 1)?;
    einsum(g, &format!("{p}ij,{p}j->{p}i"), &[a, x])
}

/// Dot product along the last axis of two arrays of one shape (…, n), batched over the leading
/// axes: `y[…] = Σ_i a[…, i]·b[…, i]` (a scalar for vectors).
///
/// # Rules
/// As [`Einsum`](super::Einsum) with spec `"…i,…i->…"`: `y_dot = a_dot·b + a·b_dot`,
/// `a_bar = y_bar·b`, `b_bar = y_bar·a` (broadcast along the last axis).
///
/// # Errors
/// [`GraphError::Shape`] (op `dot`) when the operands are scalars or their shapes differ.
#[track_caller]
pub fn dot(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    let (sa, sb) = shapes(g, a, b)?;
    if sa.rank() == 0 || sa != sb {
        return Err(g.shape_error("dot", format!("expected two arrays of one shape (…, n): a is {sa}, b is {sb}")));
    }
    let p = batch_labels(g, "dot", sa.rank() - 1)?;
    einsum(g, &format!("{p}i,{p}i->{p}"), &[a, b])
}

/// Outer product of `a` (…, m) and `b` (…, n), batched over equal leading axes:
/// `y[…, i, j] = a[…, i]·b[…, j]`.
///
/// # Rules
/// As [`Einsum`](super::Einsum) with spec `"…i,…j->…ij"`: `y_dot = a_dot ⊗ b + a ⊗ b_dot`,
/// `a_bar = y_bar·b`, `b_bar = y_barᵀ·a`.
///
/// # Errors
/// [`GraphError::Shape`] (op `outer`) when an operand is a scalar or the leading axes differ.
#[track_caller]
pub fn outer(g: &mut Graph, a: VarId, b: VarId) -> Result<VarId, GraphError> {
    let (sa, sb) = shapes(g, a, b)?;
    if sa.rank() == 0 || sb.rank() != sa.rank() || sa[..sa.rank() - 1] != sb[..sb.rank() - 1] {
        return Err(g.shape_error(
            "outer",
            format!("expected a of shape (…, m) and b of shape (…, n) with equal leading axes: a is {sa}, b is {sb}"),
        ));
    }
    let p = batch_labels(g, "outer", sa.rank() - 1)?;
    einsum(g, &format!("{p}i,{p}j->{p}ij"), &[a, b])
}
