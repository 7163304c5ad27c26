//! Nonlinear least squares: Levenberg–Marquardt with bounds, parameter covariance, and
//! identifiability diagnostics, for calibrating models against data.
//!
//! - `residuals`: the [`Residuals`] trait, from a graph ([`GraphResiduals`]) or closures.
//! - `lm`: [`levenberg_marquardt`], [`multi_start`] and [`spread_starts`].
//! - `json`: history lines and summaries of fits.
//! - `stats`: [`FitStatistics`] — `σ̂²(JᵀJ)⁻¹`, standard errors, scaled-Jacobian SVD.

mod json;
mod lm;
mod residuals;
mod stats;

pub use json::{lm_iteration_json, lm_summary_json};
pub use lm::{
    LmIteration, LmObserver, LmOptions, LmReport, LmStop, MultiStartRun, levenberg_marquardt, multi_start,
    spread_starts,
};
pub use residuals::{ClosureResiduals, EvaluationLog, GraphResiduals, RecordingResiduals, Residuals};
pub use stats::{FitStatistics, Identifiability, fit_statistics};
