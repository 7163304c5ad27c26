//! Regularized least-squares fitting of B-spline volumes to points at known parameters:
//! `(BᵀB + αI) c = Bᵀx` (as the reference fits its eel volume), solved by Jacobi-preconditioned
//! conjugate gradients on the sparse basis matrix without forming `BᵀB`.

use super::basis::{BasisMatrix, basis_matrix};
use super::bspline::{BSplineVolume, KnotVector};
use super::error::GeometryError;
use serde::{Deserialize, Serialize};

/// Options of [`fit_volume`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Tikhonov weight α, relative to the mean diagonal of `BᵀB` (dimensionless; the reference
    /// uses an absolute 1e-3 with ~10⁵ points). It pulls control points without data towards
    /// zero and biases the others by about α times their value.
    pub regularization: f64,
    /// Relative residual at which conjugate gradients stop.
    pub tolerance: f64,
    /// Iteration limit of conjugate gradients.
    pub max_iterations: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { regularization: 1e-10, tolerance: 1e-14, max_iterations: 10_000 }
    }
}

/// How well a fit matches its points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Root-mean-square distance between the fitted and given points (m).
    pub rms_error_m: f64,
    /// Largest distance (m).
    pub max_error_m: f64,
    /// Conjugate-gradient iterations (the largest over the three coordinates).
    pub iterations: usize,
}

/// Fits the control points of a volume with the given knot vectors to `points` at `params`.
///
/// # Errors
/// [`GeometryError::InvalidInput`] when the lengths differ or values are not finite;
/// [`GeometryError::FitFailed`] when a control point has no data and no regularization, or
/// conjugate gradients do not converge.
pub fn fit_volume(
    knots: [KnotVector; 3],
    params: &[[f64; 3]],
    points: &[[f64; 3]],
    options: &FitOptions,
) -> Result<(BSplineVolume, FitReport), GeometryError> {
    if params.len() != points.len() {
        return Err(GeometryError::InvalidInput(format!(
            "fit: {} parameters for {} points",
            params.len(),
            points.len()
        )));
    }
    if let Some(k) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(GeometryError::InvalidInput(format!("fit: point {k} is not finite: {:?}", points[k])));
    }
    let n: usize = knots.iter().map(KnotVector::n_ctrl).product();
    let zero = BSplineVolume::new(knots, vec![[0.0; 3]; n])?;
    let b = basis_matrix(&zero, params)?;
    let (ctrl, iterations) = solve_normal_equations(&b, points, options)?;
    let volume = zero.with_control_points(ctrl)?;
    let fitted = b.apply(volume.control_points());
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    for (f, p) in fitted.iter().zip(points) {
        let d2 = (0..3).map(|d| (f[d] - p[d]).powi(2)).sum::<f64>();
        sum += d2;
        max = max.max(d2.sqrt());
    }
    let rms = (sum / points.len().max(1) as f64).sqrt();
    Ok((volume, FitReport { rms_error_m: rms, max_error_m: max, iterations }))
}

/// Solves `(BᵀB + αI) c = Bᵀx` for the three coordinates; returns `c` and the iterations.
///
/// # Errors
/// As [`fit_volume`].
pub fn solve_normal_equations(
    b: &BasisMatrix,
    points: &[[f64; 3]],
    options: &FitOptions,
) -> Result<(Vec<[f64; 3]>, usize), GeometryError> {
    let n = b.n_cols();
    let mut diag = vec![0.0; n];
    for r in 0..b.n_rows() {
        let (c, v) = b.row(r);
        for (&c, &v) in c.iter().zip(v) {
            diag[c] += v * v;
        }
    }
    let mean_diag = diag.iter().sum::<f64>() / n.max(1) as f64;
    let alpha = options.regularization * mean_diag;
    if let Some(k) = diag.iter().position(|&d| d + alpha <= 0.0) {
        return Err(GeometryError::FitFailed(format!(
            "control point {k} has no fitting point in its support and there is no regularization"
        )));
    }
    let precond: Vec<f64> = diag.iter().map(|&d| 1.0 / (d + alpha)).collect();
    let rhs = b.apply_transpose(points);
    let apply = |x: &[[f64; 3]]| -> Vec<[f64; 3]> {
        let mut y = b.apply_transpose(&b.apply(x));
        for (yi, xi) in y.iter_mut().zip(x) {
            for d in 0..3 {
                yi[d] += alpha * xi[d];
            }
        }
        y
    };
    // Conjugate gradients, one independent recurrence per coordinate (the matrix is shared).
    let mut x = vec![[0.0; 3]; n];
    let mut r = rhs.clone();
    let mut z: Vec<[f64; 3]> = r.iter().zip(&precond).map(|(ri, m)| [ri[0] * m, ri[1] * m, ri[2] * m]).collect();
    let mut p = z.clone();
    let dot = |a: &[[f64; 3]], c: &[[f64; 3]], d: usize| a.iter().zip(c).map(|(a, c)| a[d] * c[d]).sum::<f64>();
    let mut rz: [f64; 3] = std::array::from_fn(|d| dot(&r, &z, d));
    let rhs_norm: [f64; 3] = std::array::from_fn(|d| dot(&rhs, &rhs, d).sqrt());
    let mut done = [false; 3];
    for d in 0..3 {
        done[d] = rhs_norm[d] == 0.0;
    }
    let mut iterations = 0;
    while !done.iter().all(|&x| x) {
        if iterations >= options.max_iterations {
            let res: Vec<String> =
                (0..3).map(|d| format!("{:.2e}", dot(&r, &r, d).sqrt() / rhs_norm[d].max(f64::MIN_POSITIVE))).collect();
            return Err(GeometryError::FitFailed(format!(
                "conjugate gradients did not converge in {iterations} iterations (relative residuals {})",
                res.join(", ")
            )));
        }
        iterations += 1;
        let ap = apply(&p);
        for d in 0..3 {
            if done[d] {
                continue;
            }
            let pap = dot(&p, &ap, d);
            if pap <= 0.0 {
                return Err(GeometryError::FitFailed(
                    "the normal equations are not positive definite (a control point lacks data)".into(),
                ));
            }
            let a = rz[d] / pap;
            for i in 0..n {
                x[i][d] += a * p[i][d];
                r[i][d] -= a * ap[i][d];
            }
            let rn = dot(&r, &r, d).sqrt();
            if rn <= options.tolerance * rhs_norm[d] {
                done[d] = true;
                continue;
            }
            for i in 0..n {
                z[i][d] = r[i][d] * precond[i];
            }
            let rz_new = dot(&r, &z, d);
            let beta = rz_new / rz[d];
            rz[d] = rz_new;
            for i in 0..n {
                p[i][d] = z[i][d] + beta * p[i][d];
            }
        }
    }
    Ok((x, iterations))
}

/// A tensor grid of parametric points, `n[d]` equally spaced values in [0, 1] per direction,
/// row-major over `(i, j, k)`.
pub fn parametric_grid(n: [usize; 3]) -> Vec<[f64; 3]> {
    let axis =
        |m: usize| -> Vec<f64> { if m == 1 { vec![0.5] } else { (0..m).map(|i| i as f64 / (m - 1) as f64).collect() } };
    let (a, b, c) = (axis(n[0]), axis(n[1]), axis(n[2]));
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for &u in &a {
        for &v in &b {
            for &w in &c {
                out.push([u, v, w]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_reproduces_a_representable_volume() {
        let knots = [
            KnotVector::open_uniform(2, 6).unwrap(),
            KnotVector::open_uniform(3, 5).unwrap(),
            KnotVector::open_uniform(1, 3).unwrap(),
        ];
        let n: usize = knots.iter().map(KnotVector::n_ctrl).product();
        let truth_ctrl: Vec<[f64; 3]> =
            (0..n).map(|k| [(k as f64 * 0.37).sin(), (k as f64 * 0.11).cos(), k as f64 * 0.01]).collect();
        let truth = BSplineVolume::new(knots.clone(), truth_ctrl).unwrap();
        let params = parametric_grid([13, 11, 7]);
        let points: Vec<[f64; 3]> = params.iter().map(|&p| truth.evaluate(p)).collect();
        let opts = FitOptions { regularization: 0.0, ..FitOptions::default() };
        let (fit, report) = fit_volume(knots, &params, &points, &opts).unwrap();
        assert!(report.max_error_m < 1e-11, "{report:?}");
        for (a, b) in fit.control_points().iter().zip(truth.control_points()) {
            for d in 0..3 {
                assert!((a[d] - b[d]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn regularization_handles_control_points_without_data() {
        let knots = [
            KnotVector::open_uniform(1, 5).unwrap(),
            KnotVector::open_uniform(0, 1).unwrap(),
            KnotVector::open_uniform(0, 1).unwrap(),
        ];
        // All points in the first half: the last control points have no data.
        let params: Vec<[f64; 3]> = (0..20).map(|i| [i as f64 / 50.0, 0.5, 0.5]).collect();
        let points: Vec<[f64; 3]> = params.iter().map(|p| [p[0], 2.0 * p[0], 1.0]).collect();
        let err =
            fit_volume(knots.clone(), &params, &points, &FitOptions { regularization: 0.0, ..Default::default() })
                .unwrap_err();
        assert!(err.to_string().contains("no fitting point"), "{err}");
        let (_, report) =
            fit_volume(knots, &params, &points, &FitOptions { regularization: 1e-6, ..Default::default() }).unwrap();
        assert!(report.max_error_m < 1e-5, "{report:?}");
        assert!(
            fit_volume(
                [
                    KnotVector::open_uniform(0, 1).unwrap(),
                    KnotVector::open_uniform(0, 1).unwrap(),
                    KnotVector::open_uniform(0, 1).unwrap()
                ],
                &[[0.5; 3]],
                &[[f64::NAN, 0.0, 0.0]],
                &FitOptions::default()
            )
            .is_err()
        );
    }
}
