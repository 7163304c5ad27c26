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
            format!(
                "expected a of shape (…, m, n) and x of shape (…, n) with equal leading axes: a is {sa}, x is {sx}"
            ),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::einsum::Einsum;
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, Program};
    use nalgebra::DMatrix;

    fn arr(shape: &[usize], seed: u64) -> Array {
        Array::new(shape, random_values(shape.iter().product(), seed))
    }

    fn eval(build: impl Fn(&mut Graph, VarId, VarId) -> Result<VarId, GraphError>, a: &Array, b: &Array) -> Array {
        let mut g = Graph::new();
        let (x, y) = (g.input_with("a", a.clone()), g.input_with("b", b.clone()));
        let z = build(&mut g, x, y).unwrap();
        let mut p = Program::compile(&g, &[z]).unwrap();
        p.run().unwrap();
        p.get_array(z).unwrap()
    }

    /// The einsum a builder adds, for running `check_op` on it.
    fn built_op(build: impl Fn(&mut Graph, VarId, VarId) -> Result<VarId, GraphError>, a: &Array, b: &Array) -> Einsum {
        let mut g = Graph::new();
        let (x, y) = (g.input("a", a.shape.clone()), g.input("b", b.shape.clone()));
        let z = build(&mut g, x, y).unwrap();
        let op = g.op(g.producer(z).unwrap().0);
        op.as_any().downcast_ref::<Einsum>().unwrap().clone()
    }

    #[test]
    fn matmul_matches_nalgebra_plain_and_batched() {
        for (m, k, n) in [(2, 3, 4), (1, 5, 1), (45, 60, 50)] {
            let (a, b) = (arr(&[m, k], 1), arr(&[k, n], 2));
            let c = eval(matmul, &a, &b);
            let want = DMatrix::from_row_slice(m, k, &a.data) * DMatrix::from_row_slice(k, n, &b.data);
            for i in 0..m {
                for j in 0..n {
                    assert!((c.data[i * n + j] - want[(i, j)]).abs() < 1e-12);
                }
            }
        }
        let (a, b) = (arr(&[2, 3, 2, 4], 3), arr(&[2, 3, 4, 3], 4));
        let c = eval(matmul, &a, &b);
        assert_eq!(c.shape, Shape::from([2, 3, 2, 3]));
        for bt in 0..6 {
            let am = DMatrix::from_row_slice(2, 4, &a.data[bt * 8..bt * 8 + 8]);
            let bm = DMatrix::from_row_slice(4, 3, &b.data[bt * 12..bt * 12 + 12]);
            let want = am * bm;
            for i in 0..2 {
                for j in 0..3 {
                    assert!((c.data[bt * 6 + i * 3 + j] - want[(i, j)]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn vector_products_match_hand_results() {
        let a = Array::new([2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let x = Array::vector(vec![1.0, 0.0, -1.0]);
        assert_eq!(eval(mat_vec, &a, &x).data, vec![-2.0, -2.0]);
        let u = Array::vector(vec![1.0, 2.0]);
        let v = Array::vector(vec![3.0, 4.0, 5.0]);
        assert_eq!(eval(outer, &u, &v).data, vec![3.0, 4.0, 5.0, 6.0, 8.0, 10.0]);
        assert_eq!(eval(dot, &v, &v).data, vec![50.0]);
        let d = eval(dot, &a, &a);
        assert_eq!((d.shape.clone(), d.data), (Shape::from([2]), vec![14.0, 77.0]));
    }

    #[test]
    fn builders_pass_check_op_at_several_shapes() {
        type Build = fn(&mut Graph, VarId, VarId) -> Result<VarId, GraphError>;
        let cases: &[(Build, &[usize], &[usize])] = &[
            (matmul, &[2, 3], &[3, 2]),
            (matmul, &[1, 1], &[1, 1]),
            (matmul, &[2, 2, 3], &[2, 3, 2]),
            (mat_vec, &[3, 4], &[4]),
            (mat_vec, &[2, 2, 3], &[2, 3]),
            (dot, &[4], &[4]),
            (dot, &[2, 3], &[2, 3]),
            (outer, &[3], &[2]),
            (outer, &[2, 2], &[2, 3]),
        ];
        for (n, &(build, sa, sb)) in cases.iter().enumerate() {
            let (a, b) = (arr(sa, 10 + n as u64), arr(sb, 20 + n as u64));
            let op = built_op(build, &a, &b);
            check_op(op.clone(), &[a, b], Tol::default()).unwrap_or_else(|m| panic!("{}: {m}", op.spec()));
        }
    }

    #[test]
    fn mismatched_shapes_name_the_builder_and_both_shapes() {
        let mut g = Graph::new();
        let a = g.input("a", [2, 3]);
        let b = g.input("b", [4, 5]);
        let v = g.input("v", [4]);
        let t = g.input("t", [2, 2, 3]);
        let e = matmul(&mut g, a, b).unwrap_err().to_string();
        assert!(e.starts_with("matmul (op0") && e.contains("inner dimensions differ: a is (2, 3), b is (4, 5)"), "{e}");
        let e = matmul(&mut g, a, v).unwrap_err().to_string();
        assert!(e.contains("operands need at least 2 axes: a is (2, 3), b is (4,)"), "{e}");
        let e = matmul(&mut g, t, b).unwrap_err().to_string();
        assert!(e.contains("leading (batch) axes differ"), "{e}");
        let e = mat_vec(&mut g, a, v).unwrap_err().to_string();
        assert!(e.starts_with("mat_vec") && e.contains("inner dimensions differ: a is (2, 3), x is (4,)"), "{e}");
        let e = dot(&mut g, a, b).unwrap_err().to_string();
        assert!(e.starts_with("dot") && e.contains("a is (2, 3), b is (4, 5)"), "{e}");
        let e = outer(&mut g, t, v).unwrap_err().to_string();
        assert!(e.starts_with("outer") && e.contains("a is (2, 2, 3), b is (4,)"), "{e}");
    }
}
