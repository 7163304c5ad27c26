//! Fitting a model to the training rows: Levenberg–Marquardt (the solvers crate's, with bounds
//! and scaled-Jacobian statistics) from several starts, on the graph of the residuals
//! `ŷ(z) − y`, whose Jacobian is the graph's forward derivative.

use super::error::AssimilationError;
use super::model::{ModelSpec, Response, RowFailure};

use super::op::{ResidualGraph, SharedResponse, graph_jacobian};
use anguilla_solvers::{FitStatistics, GraphResiduals, LmOptions, Status, levenberg_marquardt, spread_starts};
use std::sync::Arc;

/// A fitted model.
#[derive(Clone, Debug)]
pub struct Fit {
    /// The model (`None` for a directly parameterized law).
    pub spec: Option<ModelSpec>,
    /// The model's name.
    pub name: String,
    /// Fit variables at the optimum.
    pub z: Vec<f64>,
    /// Predictions at every row (SI).
    pub predictions: Vec<f64>,
    /// `∂ŷ/∂z` at every row, row-major.
    pub jacobian: Vec<f64>,
    /// Residual sum of squares over the training rows (SI² units).
    pub rss: f64,
    /// Training rows used.
    pub n_train: usize,
    /// Covariance and identifiability at the optimum (over the training rows).
    pub statistics: Option<FitStatistics>,
    /// Whether the best run converged.
    pub converged: bool,
}

impl Fit {
    /// Residuals `y − ŷ` at the given rows.
    pub fn residuals(&self, y: &[f64], rows: &[usize]) -> Vec<f64> {
        rows.iter().map(|&i| y[i] - self.predictions[i]).collect()
    }

    /// RMS of the residuals at the given rows.
    pub fn rmse(&self, y: &[f64], rows: &[usize]) -> f64 {
        if rows.is_empty() {
            return f64::NAN;
        }
        (self.residuals(y, rows).iter().map(|r| r * r).sum::<f64>() / rows.len() as f64).sqrt()
    }

    /// Standard errors of the fit variables (0 at a bound; `None` when rank deficient).
    pub fn std_errors(&self) -> Option<Vec<f64>> {
        self.statistics.as_ref().and_then(|s| s.std_errors.clone())
    }
}

/// Bounds of the fit variables of `spec`.
pub fn bounds(spec: &ModelSpec) -> (Vec<f64>, Vec<f64>) {
    super::model::spec_bounds(spec)
}

/// Deterministic starts for `spec`: the null at `ln_e`, then `extra` Halton points over the
/// extension's box (at the same `ln_E`).
pub fn starts(spec: &ModelSpec, ln_e: f64, extra: usize) -> Vec<Vec<f64>> {
    let ps = spec.params();
    let mut null: Vec<f64> = ps.iter().map(|p| p.null).collect();
    null[0] = ln_e;
    let mut out = vec![null.clone()];
    if ps.len() > 1 && extra > 0 {
        let (lo, hi) = bounds(spec);
        // Starts cover the lower part of each box, where physical extensions live.
        let lo_e: Vec<f64> = lo[1..].to_vec();
        let hi_e: Vec<f64> = (1..ps.len()).map(|k| lo[k] + 0.35 * (hi[k].min(lo[k] + 50.0) - lo[k])).collect();
        let center: Vec<f64> = null[1..].to_vec();
        let width: Vec<f64> = vec![1.0; ps.len() - 1];
        for s in spread_starts(&center, &width, &lo_e, &hi_e, extra) {
            let mut z = vec![ln_e];
            z.extend(s);
            out.push(z);
        }
    }
    out
}

/// Fits `response` to `y` at `rows` from each start, through the graph of
/// [`ResidualGraph`](super::op::ResidualGraph) (residuals from a compiled program, their
/// Jacobian from a forward-mode Jacobian program); keeps the best run.
///
/// # Errors
/// `Ok(AssimilationError::Fit)` for fewer rows than parameters or a graph that cannot be built;
/// `Err(RowFailure)` naming the first failing row when no start can be evaluated.
pub fn fit(
    response: &Arc<dyn Response>,
    y: &[f64],
    rows: &[usize],
    starts: &[Vec<f64>],
) -> Result<Fit, Result<AssimilationError, RowFailure>> {
    let spec = response.spec().cloned();
    let name = response.name();
    let nz = response.n_params();
    if rows.len() <= nz {
        return Err(Ok(AssimilationError::Fit(format!(
            "{} rows for {} parameters of {name}: need more rows than parameters",
            rows.len(),
            nz,
        ))));
    }
    let (lower, upper) = response.bounds();
    // A structural model solves to about 1e-10 relative, and every trial step is a sweep of
    // solves: stop at 1e-8 (parameters to ~1e-8 relative) and after 15 trial steps.
    let options = if response.costly() {
        LmOptions { max_iterations: 15, ftol: 1e-8, xtol: 1e-8, gtol: 1e-8, ..LmOptions::default() }
    } else {
        LmOptions { max_iterations: 300, ftol: 1e-14, xtol: 1e-12, gtol: 1e-12, ..LmOptions::default() }
    };
    let shared = SharedResponse::new(response.clone());
    let z0 = starts.first().cloned().unwrap_or_else(|| vec![0.0; nz]);
    let graph_error = |e: &dyn std::fmt::Display| Ok(AssimilationError::Fit(format!("{name}: {e}")));
    let rg = ResidualGraph::new(&shared, y, rows, &z0).map_err(|e| graph_error(&e))?;
    let mut residuals = GraphResiduals::new(&rg.graph, rg.residual, &[rg.z]).map_err(|e| graph_error(&e))?;
    let mut best: Option<(f64, Vec<f64>, bool, Option<FitStatistics>)> = None;
    let mut first_failure = None;
    for s in starts {
        let report = levenberg_marquardt(&mut residuals, s, &lower, &upper, &options, &mut ())
            .map_err(|e| Ok(AssimilationError::Fit(e.to_string())))?;
        let failure = shared.take_failure();
        if report.status == Status::ModelFailure {
            if first_failure.is_none() {
                first_failure = failure;
            }
            continue;
        }
        let better = best.as_ref().is_none_or(|b| report.rss < b.0);
        if better && report.rss.is_finite() {
            best = Some((report.rss, report.x.clone(), report.status == Status::Converged, report.statistics.clone()));
        }
    }
    let Some((rss, z, converged, statistics)) = best else {
        return Err(Err(
            first_failure.unwrap_or(RowFailure { row: 0, message: "the model failed at every start".into() })
        ));
    };
    let (predictions, jacobian) = graph_jacobian(&shared, &z).map_err(|e| match shared.take_failure() {
        Some(f) => Err(f),
        None => graph_error(&e),
    })?;
    Ok(Fit { spec, name, z, predictions, jacobian, rss, n_train: rows.len(), statistics, converged })
}
