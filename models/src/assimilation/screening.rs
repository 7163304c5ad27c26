//! Score (Rao) tests of each extension at its null, from one baseline fit and no refits:
//! the sensitivities `S = ∂ŷ/∂ψ` of the extension's tested parameters at `ψ = 0` (the model's
//! Jacobian), projected off the baseline Jacobian so a candidate cannot pose as a change of
//! baseline parameters, `S̃ = (I − P_J) S`, and `LM = rᵀS̃(S̃ᵀS̃)⁻¹S̃ᵀr / σ̂²` against `χ²(k)`.
//!
//! A one-parameter boundary null counts only the one-sided direction (the mixture
//! `½χ²₀ + ½χ²₁`); a nuisance parameter undefined under the null (Mullins `m`, the relaxation
//! time `τ`) is scanned over a grid and the smallest p-value multiplied by the grid size.

use super::extension::Extension;
use super::fit::Fit;
use super::model::{ModelSpec, Response};
use super::op::{SharedResponse, graph_jacobian};
use super::stats::chi2_sf;
use faer::Mat;
use serde::Serialize;
use std::sync::Arc;

/// The score test of one extension.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Score {
    /// The extension.
    pub extension: String,
    /// The score statistic (at the best nuisance value).
    pub statistic: f64,
    /// Its p-value (grid-adjusted for nuisance parameters).
    pub p_value: f64,
    /// The nuisance value with the largest score, if any (`ln_m`, `ln_tau`).
    pub nuisance: Option<(String, f64)>,
    /// The screening's local fit: the fit variables after one Gauss–Newton step from the null
    /// (at the best nuisance value) over `ln_E` and the tested parameters — the linearized
    /// optimum, a start for the nonlinear refit.
    #[serde(skip)]
    pub local_fit: Option<Vec<f64>>,
}

/// Grid of a nuisance fit variable.
pub(crate) const NUISANCE_GRID: [f64; 5] = [-4.5, -3.0, -1.5, 0.0, 1.5];

/// Least-squares residual of `v` after projecting out the columns of `j` (row-major `n × k`).
fn project_out(j: &[f64], n: usize, k: usize, v: &[f64]) -> Vec<f64> {
    let a = Mat::<f64>::from_fn(n, k, |i, c| j[i * k + c]);
    let Ok(svd) = a.thin_svd() else { return v.to_vec() };
    let u = svd.U();
    let s = svd.S().column_vector();
    let smax = (0..s.nrows()).map(|c| s[c]).fold(0.0, f64::max);
    let mut out = v.to_vec();
    for c in 0..s.nrows() {
        if s[c] > 1e-12 * smax {
            let d: f64 = (0..n).map(|i| u[(i, c)] * v[i]).sum();
            for i in 0..n {
                out[i] -= d * u[(i, c)];
            }
        }
    }
    out
}

/// Score test of `extension` against the baseline fit `base` on the training `rows`.
///
/// `make` builds the extension's response; `sigma2` is the noise variance (known, or the
/// baseline's residual variance).
pub fn score_test(
    extension: Extension,
    base: &Fit,
    response: &Arc<dyn Response>,
    y: &[f64],
    rows: &[usize],
    sigma2: f64,
) -> Option<Score> {
    let spec: &ModelSpec = response.spec()?;
    let params = spec.params();
    let nz = params.len();
    let tested: Vec<usize> = (1..nz).filter(|&c| !params[c].nuisance).collect();
    let nuisance: Option<usize> = (1..nz).find(|&c| params[c].nuisance);
    let n = rows.len();
    let r: Vec<f64> = base.residuals(y, rows);
    // Baseline Jacobian over the training rows (one column, ln_E).
    let kb = base.z.len();
    let jb: Vec<f64> = rows.iter().flat_map(|&i| base.jacobian[i * kb..(i + 1) * kb].to_vec()).collect();
    let grid: Vec<Option<f64>> = match nuisance {
        Some(_) => NUISANCE_GRID.iter().map(|&v| Some(v)).collect(),
        None => vec![None],
    };
    let mut best: Option<Score> = None;
    let n_grid = grid.len() as f64;
    for g in grid {
        let mut z: Vec<f64> = params.iter().map(|p| p.null).collect();
        z[0] = base.z[0];
        if let (Some(c), Some(v)) = (nuisance, g) {
            z[c] = v;
        }
        // The sensitivities at the null are the graph's forward derivative of the predictions.
        let Ok((_, jac)) = graph_jacobian(&SharedResponse::new(response.clone()), &z) else { continue };
        let cols: Vec<Vec<f64>> = tested
            .iter()
            .map(|&c| project_out(&jb, n, kb, &rows.iter().map(|&i| jac[i * nz + c]).collect::<Vec<_>>()))
            .collect();
        let k = cols.len();
        // LM = rᵀS̃(S̃ᵀS̃)⁻¹S̃ᵀr/σ² through a thin SVD of S̃.
        let s = Mat::<f64>::from_fn(n, k, |i, c| cols[c][i]);
        let Ok(svd) = s.thin_svd() else { continue };
        let u = svd.U();
        let sv = svd.S().column_vector();
        let smax = (0..sv.nrows()).map(|c| sv[c]).fold(0.0, f64::max);
        if !(smax > 0.0) {
            continue;
        }
        let mut stat = 0.0;
        let mut rank = 0;
        for c in 0..sv.nrows() {
            if sv[c] > 1e-9 * smax {
                rank += 1;
                let d: f64 = (0..n).map(|i| u[(i, c)] * r[i]).sum();
                stat += d * d;
            }
        }
        stat /= sigma2;
        // The linearized least-squares step over [ln_E, tested…] from the null.
        let cols_lin: Vec<usize> = std::iter::once(0).chain(tested.iter().copied()).collect();
        let a = Mat::<f64>::from_fn(n, cols_lin.len(), |i, c| jac[rows[i] * nz + cols_lin[c]]);
        let local_fit = a.thin_svd().ok().map(|svd| {
            let (u, v, sv) = (svd.U(), svd.V(), svd.S().column_vector());
            let smax = (0..sv.nrows()).map(|c| sv[c]).fold(0.0, f64::max);
            let mut step = vec![0.0; cols_lin.len()];
            for c in 0..sv.nrows() {
                if sv[c] > 1e-10 * smax {
                    let d: f64 = (0..n).map(|i| u[(i, c)] * r[i]).sum::<f64>() / sv[c];
                    for (k, st) in step.iter_mut().enumerate() {
                        *st += v[(k, c)] * d;
                    }
                }
            }
            let mut zl = z.clone();
            for (k, &c) in cols_lin.iter().enumerate() {
                zl[c] += step[k];
            }
            zl
        });
        let p = if extension.boundary_null() && k == 1 {
            let direction: f64 = (0..n).map(|i| cols[0][i] * r[i]).sum();
            if direction > 0.0 { 0.5 * chi2_sf(stat, 1.0) } else { 1.0 }
        } else {
            chi2_sf(stat, rank as f64)
        };
        let p = if nuisance.is_some() { (p * n_grid).min(1.0) } else { p };
        if best.as_ref().is_none_or(|b| p < b.p_value || (p == b.p_value && stat > b.statistic)) {
            best = Some(Score {
                extension: extension.name().into(),
                statistic: stat,
                p_value: p,
                nuisance: nuisance.zip(g).map(|(c, v)| (params[c].name.to_string(), v)),
                local_fit,
            });
        }
    }
    best
}

/// Score tests of every extension in `responses` (one response per extension).
pub fn score_tests(
    base: &Fit,
    responses: &[(Extension, Arc<dyn Response>)],
    y: &[f64],
    rows: &[usize],
    sigma2: f64,
) -> Vec<Score> {
    responses.iter().filter_map(|(e, r)| score_test(*e, base, r, y, rows, sigma2)).collect()
}
