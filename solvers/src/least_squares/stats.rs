//! Statistics of a least-squares fit: residual variance, parameter covariance `σ̂²(JᵀJ)⁻¹`,
//! standard errors, and identifiability diagnostics from the singular values and right
//! singular vectors of the column-scaled Jacobian.
//!
//! All of it comes from one thin SVD of `J·D⁻¹`, `D = diag(‖J_j‖)` (columns of unit norm):
//! `(JᵀJ)⁻¹ = D⁻¹ V S⁻² Vᵀ D⁻¹`. The singular values of the column-scaled Jacobian do not depend
//! on the parameters' units; a small one (relative to the largest) means a combination of
//! parameters — its right singular vector, in the normalized parameters `‖J_j‖·x_j` — that the
//! data barely determine (Brun et al. 2001's collinearity index is `1/σ_min`).

use faer::Mat;
use serde::{Deserialize, Serialize};

/// Identifiability diagnostics of a fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    /// Singular values of the column-scaled Jacobian, largest first (dimensionless, at most
    /// `√n_params`).
    pub singular_values: Vec<f64>,
    /// The right singular vector of each singular value: weights of the normalized parameters
    /// `‖J_j‖·x_j` (unit length; sign arbitrary).
    pub directions: Vec<Vec<f64>>,
    /// Indices (into the two lists above) of the poorly determined combinations: singular
    /// values below `threshold` times the largest.
    pub poorly_determined: Vec<usize>,
    /// The relative threshold used.
    pub threshold: f64,
}

/// Statistics of a least-squares fit at its solution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitStatistics {
    /// Degrees of freedom: residuals minus free parameters.
    pub dof: usize,
    /// Residual variance `σ̂² = RSS / dof` (NaN when `dof` is 0).
    pub sigma2: f64,
    /// Parameter covariance `σ̂²(JᵀJ)⁻¹`, row-major `n × n`; rows and columns of parameters at
    /// a bound are zero. `None` when the Jacobian is rank deficient or `dof` is 0.
    pub covariance: Option<Vec<f64>>,
    /// Standard errors `√diag(covariance)` (0 for parameters at a bound).
    pub std_errors: Option<Vec<f64>>,
    /// Which parameters ended at a bound (held fixed for the statistics).
    pub at_bound: Vec<bool>,
    /// Sensitivities `‖∂r/∂x_j‖` at the solution, one per parameter: a vanishing one marks a
    /// parameter the residuals no longer depend on (the column scaling of the identifiability
    /// SVD hides that, by design).
    pub column_norms: Vec<f64>,
    /// Singular-value diagnostics over the free parameters (indices into the free ones).
    pub identifiability: Identifiability,
}

/// Condition number of the column-scaled Jacobian above which the covariance is not reported.
const RANK_TOL: f64 = 1e-12;

/// Computes the statistics from the Jacobian `jac` (row-major `m × n`) at the solution, the
/// residual sum of squares `rss`, and which parameters sit at a bound.
pub fn fit_statistics(jac: &[f64], m: usize, n: usize, rss: f64, at_bound: &[bool], threshold: f64) -> FitStatistics {
    let free: Vec<usize> = (0..n).filter(|&j| !at_bound[j]).collect();
    let nf = free.len();
    let dof = m.saturating_sub(nf);
    let sigma2 = if dof > 0 { rss / dof as f64 } else { f64::NAN };
    let column_norms: Vec<f64> =
        (0..n).map(|j| (0..m).map(|i| jac[i * n + j] * jac[i * n + j]).sum::<f64>().sqrt()).collect();
    let norms: Vec<f64> = free.iter().map(|&j| column_norms[j]).collect();
    let empty = Identifiability { singular_values: vec![], directions: vec![], poorly_determined: vec![], threshold };
    if nf == 0 {
        return FitStatistics {
            dof,
            sigma2,
            covariance: None,
            std_errors: None,
            at_bound: at_bound.to_vec(),
            column_norms: column_norms.clone(),
            identifiability: empty,
        };
    }
    let scaled = Mat::<f64>::from_fn(m, nf, |i, k| {
        let d = norms[k];
        if d > 0.0 { jac[i * n + free[k]] / d } else { 0.0 }
    });
    let Ok(svd) = scaled.thin_svd() else {
        return FitStatistics {
            dof,
            sigma2,
            covariance: None,
            std_errors: None,
            at_bound: at_bound.to_vec(),
            column_norms: column_norms.clone(),
            identifiability: empty,
        };
    };
    let s_diag = svd.S().column_vector();
    let v = svd.V();
    let k_sv = s_diag.nrows();
    // faer orders singular values nonincreasingly; sort anyway so the contract holds.
    let mut order: Vec<usize> = (0..k_sv).collect();
    order.sort_by(|&a, &b| s_diag[b].total_cmp(&s_diag[a]));
    let singular_values: Vec<f64> = order.iter().map(|&i| s_diag[i]).collect();
    let directions: Vec<Vec<f64>> = order.iter().map(|&i| (0..nf).map(|r| v[(r, i)]).collect()).collect();
    let s_max = singular_values.first().copied().unwrap_or(0.0);
    let poorly_determined = (0..k_sv).filter(|&i| singular_values[i] < threshold * s_max).collect();
    let identifiability =
        Identifiability { singular_values: singular_values.clone(), directions, poorly_determined, threshold };
    let full_rank =
        k_sv == nf && norms.iter().all(|&d| d > 0.0) && singular_values.last().is_some_and(|&s| s > RANK_TOL * s_max);
    let (covariance, std_errors) = if full_rank && dof > 0 {
        let mut cov = vec![0.0; n * n];
        for (a, &ja) in free.iter().enumerate() {
            for (b, &jb) in free.iter().enumerate() {
                let mut acc = 0.0;
                for i in 0..k_sv {
                    acc += v[(a, i)] * v[(b, i)] / (s_diag[i] * s_diag[i]);
                }
                cov[ja * n + jb] = sigma2 * acc / (norms[a] * norms[b]);
            }
        }
        let se = (0..n).map(|j| cov[j * n + j].max(0.0).sqrt()).collect();
        (Some(cov), Some(se))
    } else {
        (None, None)
    };
    FitStatistics { dof, sigma2, covariance, std_errors, at_bound: at_bound.to_vec(), column_norms, identifiability }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_covariance_matches_the_closed_form() {
        // y = a + b t at t = 0, 1, 2, 3: (JᵀJ)⁻¹ = [[7, -3], [-3, 2]] / 10.
        let jac = [1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0];
        let st = fit_statistics(&jac, 4, 2, 2.0, &[false, false], 1e-3);
        assert_eq!(st.dof, 2);
        let cov = st.covariance.unwrap();
        let expected = [0.7, -0.3, -0.3, 0.2];
        for (c, e) in cov.iter().zip(expected) {
            assert!((c - e).abs() < 1e-14, "{cov:?}");
        }
        assert!(st.identifiability.poorly_determined.is_empty());
    }

    #[test]
    fn collinear_columns_are_flagged() {
        // Two parameters entering only through their sum: the difference is not determined.
        let jac = [1.0, 1.0, 2.0, 2.0, 3.0, 3.0];
        let st = fit_statistics(&jac, 3, 2, 1.0, &[false, false], 1e-3);
        assert!(st.covariance.is_none());
        assert_eq!(st.identifiability.poorly_determined, vec![1]);
        let d = &st.identifiability.directions[1];
        assert!((d[0] + d[1]).abs() < 1e-12, "the poorly determined combination is x1 − x2: {d:?}");
    }
}
