//! Restarted, right-preconditioned GMRES on a CSC matrix (or its transpose), used to make
//! solves with an approximate factorization exact: each restart recomputes the true residual
//! `b − A x`, so the loop is iterative refinement whose correction equations are solved by
//! GMRES (Saad, *Iterative methods for sparse linear systems*, 2nd ed., Alg. 9.5, with Givens
//! rotations as in §6.5.3).

use anguilla_graph::{LinearError, SparsityPattern};

/// `y = A x` (`transpose = false`) or `y = Aᵀ x` for `A` with `pattern` and `values`.
pub(crate) fn mat_vec(pattern: &SparsityPattern, values: &[f64], transpose: bool, x: &[f64], y: &mut [f64]) {
    let (starts, rows) = (&pattern.col_starts, &pattern.row_indices);
    if transpose {
        for (c, yc) in y.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in starts[c]..starts[c + 1] {
                s += values[k] * x[rows[k]];
            }
            *yc = s;
        }
    } else {
        y.fill(0.0);
        for (c, &xc) in x.iter().enumerate() {
            for k in starts[c]..starts[c + 1] {
                y[rows[k]] += values[k] * xc;
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Settings of [`refine`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct RefineOptions {
    /// Target normwise backward error `‖b − A x‖∞ / (‖A‖∞ ‖x‖∞ + ‖b‖∞)`.
    pub(crate) target: f64,
    /// Backward error accepted when the iteration stagnates above `target` (rounding).
    pub(crate) acceptable: f64,
    /// Krylov dimension per restart.
    pub(crate) restart: usize,
    /// Most restarts (true-residual recomputations) after the first preconditioner solve.
    pub(crate) max_restarts: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions { target: 32.0 * f64::EPSILON, acceptable: 1e-11, restart: 40, max_restarts: 12 }
    }
}

/// What [`refine`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct RefineReport {
    /// GMRES iterations (preconditioner applications after the first).
    pub(crate) iterations: usize,
    /// Final normwise backward error.
    pub(crate) backward_error: f64,
}

/// Work vectors of [`refine`], kept between solves so solves do not allocate.
#[derive(Debug, Default)]
pub(crate) struct RefineWork {
    b: Vec<f64>,
    r: Vec<f64>,
    w: Vec<f64>,
    d: Vec<f64>,
    basis: Vec<Vec<f64>>,
    h: Vec<f64>,
    g: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
}

/// Solves `A x = b` (or `Aᵀ x = b`) to a normwise backward error of `options.target`, given a
/// preconditioner `precondition(v)` that overwrites `v` with `M⁻¹ v` for some `M ≈ A` (or `Aᵀ`).
/// `rhs` holds `b` on entry and `x` on exit; `a_norm` is `‖A‖∞` (or `‖Aᵀ‖∞`).
///
/// Starts from `x = M⁻¹ b`; when `M = A` up to rounding this is one preconditioner solve and
/// one product.
///
/// # Errors
/// The preconditioner's error, or [`LinearError::Singular`] when the backward error stays above
/// `options.acceptable` (the preconditioner is too far from `A`, or `A` is numerically
/// singular).
#[allow(clippy::too_many_arguments)]
pub(crate) fn refine(
    name: &str,
    pattern: &SparsityPattern,
    values: &[f64],
    a_norm: f64,
    transpose: bool,
    rhs: &mut [f64],
    work: &mut RefineWork,
    options: RefineOptions,
    precondition: &mut dyn FnMut(&mut [f64]) -> Result<(), LinearError>,
) -> Result<RefineReport, LinearError> {
    let n = rhs.len();
    let m = options.restart.max(1);
    let RefineWork { b, r, w, d, basis, h, g, cs, sn } = work;
    b.clear();
    b.extend_from_slice(rhs);
    r.resize(n, 0.0);
    w.resize(n, 0.0);
    d.resize(n, 0.0);
    if basis.len() < m + 1 {
        basis.resize_with(m + 1, Vec::new);
    }
    for v in basis.iter_mut() {
        v.resize(n, 0.0);
    }
    h.resize((m + 1) * m, 0.0);
    g.resize(m + 1, 0.0);
    cs.resize(m, 0.0);
    sn.resize(m, 0.0);
    let b_norm = inf_norm(b);
    let x = rhs;
    precondition(x)?;
    let mut report = RefineReport::default();
    let backward = |x: &[f64], r: &mut [f64]| {
        mat_vec(pattern, values, transpose, x, r);
        for (ri, bi) in r.iter_mut().zip(b.iter()) {
            *ri = bi - *ri;
        }
        let denominator = a_norm * inf_norm(x) + b_norm;
        if denominator == 0.0 { 0.0 } else { inf_norm(r) / denominator }
    };
    let mut eta = backward(x, r);
    let mut best = f64::INFINITY;
    for _ in 0..options.max_restarts {
        if !eta.is_finite() || eta <= options.target || eta >= 0.5 * best {
            break;
        }
        best = eta;
        // GMRES(m) on A d = r, right preconditioned: A M⁻¹ z = r, d = M⁻¹ z.
        let beta = dot(r, r).sqrt();
        if beta == 0.0 {
            break;
        }
        for (v, ri) in basis[0].iter_mut().zip(r.iter()) {
            *v = ri / beta;
        }
        g.fill(0.0);
        g[0] = beta;
        // Enough to bring the backward error down to the target in this cycle.
        let goal = beta * (options.target / eta).min(1.0) * 0.5;
        let mut k_used = 0;
        for k in 0..m {
            w.copy_from_slice(&basis[k]);
            precondition(w)?;
            d.copy_from_slice(w);
            mat_vec(pattern, values, transpose, d, w);
            for i in 0..=k {
                let hik = dot(w, &basis[i]);
                h[i * m + k] = hik;
                for (wj, vj) in w.iter_mut().zip(basis[i].iter()) {
                    *wj -= hik * vj;
                }
            }
            let h_next = dot(w, w).sqrt();
            h[(k + 1) * m + k] = h_next;
            if h_next > 0.0 {
                for (v, wj) in basis[k + 1].iter_mut().zip(w.iter()) {
                    *v = wj / h_next;
                }
            }
            for i in 0..k {
                let (a, c) = (h[i * m + k], h[(i + 1) * m + k]);
                h[i * m + k] = cs[i] * a + sn[i] * c;
                h[(i + 1) * m + k] = -sn[i] * a + cs[i] * c;
            }
            let (a, c) = (h[k * m + k], h[(k + 1) * m + k]);
            let rho = a.hypot(c);
            (cs[k], sn[k]) = if rho == 0.0 { (1.0, 0.0) } else { (a / rho, c / rho) };
            h[k * m + k] = rho;
            h[(k + 1) * m + k] = 0.0;
            g[k + 1] = -sn[k] * g[k];
            g[k] *= cs[k];
            k_used = k + 1;
            report.iterations += 1;
            if g[k + 1].abs() <= goal || h_next == 0.0 {
                break;
            }
        }
        // y = H⁻¹ g (upper triangular), z = V y, d = M⁻¹ z, x += d.
        for i in (0..k_used).rev() {
            let mut s = g[i];
            for j in i + 1..k_used {
                s -= h[i * m + j] * g[j];
            }
            g[i] = if h[i * m + i] == 0.0 { 0.0 } else { s / h[i * m + i] };
        }
        d.fill(0.0);
        for j in 0..k_used {
            for (di, vi) in d.iter_mut().zip(basis[j].iter()) {
                *di += g[j] * vi;
            }
        }
        precondition(d)?;
        for (xi, di) in x.iter_mut().zip(d.iter()) {
            *xi += di;
        }
        eta = backward(x, r);
    }
    report.backward_error = eta;
    if eta.is_nan() || eta > options.acceptable {
        return Err(LinearError::Singular(format!(
            "{name}: the solve reached a backward error of only {eta:.3e} after {} GMRES iterations (target {:.1e}): the matrix is numerically singular or far from its symmetric part",
            report.iterations, options.target
        )));
    }
    Ok(report)
}
