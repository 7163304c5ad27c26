//! Shared loops over row-major data: elementwise maps and strided index walks.

/// `y[k] = f(x[k])`.
#[inline]
pub(crate) fn map_unary(x: &[f64], y: &mut [f64], f: impl Fn(f64) -> f64) {
    for (o, &a) in y.iter_mut().zip(x) {
        *o = f(a);
    }
}

/// `y[k] = f(a[k], b[k])`.
#[inline]
pub(crate) fn map_binary(a: &[f64], b: &[f64], y: &mut [f64], f: impl Fn(f64, f64) -> f64) {
    for ((o, &p), &q) in y.iter_mut().zip(a).zip(b) {
        *o = f(p, q);
    }
}

/// Calls `visit(out_index, in_index)` for every element of an array of shape `out`, where
/// `in_strides` are the strides (in elements, possibly 0) of the array read at each position.
/// Iterates in row-major order of `out` without allocating.
#[inline]
pub(crate) fn strided_walk(out: &[usize], in_strides: &[usize], mut visit: impl FnMut(usize, usize)) {
    let total: usize = out.iter().product();
    if total == 0 {
        return;
    }
    let rank = out.len();
    if rank == 0 {
        visit(0, 0);
        return;
    }
    // Odometer over all but the last axis; the last axis is the inner loop.
    const MAX_RANK: usize = 16;
    assert!(rank <= MAX_RANK, "arrays of rank above {MAX_RANK} are not supported");
    let mut idx = [0usize; MAX_RANK];
    let inner = out[rank - 1];
    let inner_stride = in_strides[rank - 1];
    let mut base_in = 0usize;
    let mut o = 0usize;
    loop {
        let mut i = base_in;
        for _ in 0..inner {
            visit(o, i);
            o += 1;
            i += inner_stride;
        }
        // Advance the odometer over axes rank-2 .. 0.
        let mut ax = rank - 1;
        loop {
            if ax == 0 {
                return;
            }
            ax -= 1;
            idx[ax] += 1;
            base_in += in_strides[ax];
            if idx[ax] < out[ax] {
                break;
            }
            base_in -= in_strides[ax] * out[ax];
            idx[ax] = 0;
        }
    }
}

/// Row-major strides of `shape`.
pub(crate) fn strides(shape: &[usize]) -> Vec<usize> {
    let mut s = vec![1; shape.len()];
    for i in (0..shape.len().saturating_sub(1)).rev() {
        s[i] = s[i + 1] * shape[i + 1];
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strided_walk_visits_in_row_major_order() {
        let mut seen = Vec::new();
        strided_walk(&[2, 3], &[0, 1], |o, i| seen.push((o, i)));
        assert_eq!(seen, vec![(0, 0), (1, 1), (2, 2), (3, 0), (4, 1), (5, 2)]);
        let mut seen = Vec::new();
        strided_walk(&[2, 2, 2], &[1, 0, 2], |o, i| seen.push((o, i)));
        let ins: Vec<usize> = seen.iter().map(|p| p.1).collect();
        assert_eq!(ins, vec![0, 2, 0, 2, 1, 3, 1, 3]);
    }
}
