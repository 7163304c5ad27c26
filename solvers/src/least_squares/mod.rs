//! Nonlinear least squares: Levenberg–Marquardt with bounds, parameter covariance, and
//! identifiability diagnostics, for calibrating models against data.
//!
//! - `residuals`: the [`Residuals`] trait, from a graph ([`GraphResiduals`]) or closures.
//! - `lm`: [`levenberg_marquardt`], [`multi_start`] and [`spread_starts`].
//! - `stats`: [`FitStatistics`] — `σ̂²(JᵀJ)⁻¹`, standard errors, scaled-Jacobian SVD.

mod lm;
mod residuals;
mod stats;

pub use lm::{
    LmIteration, LmObserver, LmOptions, LmReport, LmStop, MultiStartRun, levenberg_marquardt, multi_start,
    spread_starts,
};
pub use residuals::{ClosureResiduals, GraphResiduals, Residuals};
pub use stats::{FitStatistics, Identifiability, fit_statistics};
