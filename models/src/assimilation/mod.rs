//! Measured-data assimilation for structural experiments: reading coupon and bending data,
//! calibrating the material law (or the module model) by Levenberg–Marquardt, and discovering
//! what the baseline gets wrong — residual diagnostics, score tests of a library of nested
//! extensions, refits, selection by blocked cross-validation and AICc, post-checks — with
//! reports a person reads and predictions anyone can recompute.
//!
//! - `experiment`: CSV reading with units converted at the edge, line-numbered errors.
//! - `extension`: the extension library with its nulls.
//! - `model`: models in fit coordinates, coupon predictions through the material laws.
//! - `bending`: the [`BendingModel`] adapter trait and bending predictions.
//! - `fem`: the module finite elements as a [`BendingModel`] ([`FemBending`]).
//! - `op`: a model's predictions as a graph model operation, and the residual graph of a fit.
//! - `fit`: multi-start Levenberg–Marquardt fits through that graph.
//! - `calibrate`: calibration of a named material with confidence intervals and
//!   identifiability.
//! - `stats`: normal, χ², t and F tails; Holm's adjustment.
//! - `diagnostics`: runs, trend, binned, autocorrelation, branch, lack-of-fit and χ² tests.
//! - `screening`: score tests of each extension at its null.
//! - `discover`: the discovery pipeline and its verdict.
//! - `report`: `report.json`, `report.md` and SVG plots.
//! - `error`: [`AssimilationError`].

// Comparisons written `!(x > 0.0)` reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod bending;
mod calibrate;
mod diagnostics;
mod discover;
mod error;
mod experiment;
mod extension;
mod fem;
mod fit;
mod model;
mod op;
mod plot;
mod report;
mod screening;
mod stats;

pub use bending::{BendingAngles, BendingModel, BendingResponse};
pub use calibrate::{CalibrateOptions, Calibration, PoorlyDetermined, calibrate, calibrate_with};
pub use diagnostics::{Diagnostic, diagnose};
pub use discover::{Candidate, DiscoverOptions, Discovery, Verdict, discover, heldout_rows, training_rows};
pub use error::AssimilationError;
pub use experiment::{Direction, Experiment, ExperimentKind, PA_PER_PSI, ResponseUnit, Row, read_experiment};
pub use extension::{Extension, ParamInfo};
pub use fem::{BendingDesign, FemBending, FemBendingOptions, FemBendingStats};
pub use fit::{Fit, fit};
pub use model::{CouponResponse, DirectLaw, LN_E, ModelSpec, Response, RowFailure, Scales, response_for, scales_for};
pub use op::{ModelResponse, ModelResponseJacobian, ResidualGraph, SharedResponse, graph_jacobian, model_response};
pub use report::{calibration_plot, predict_rows, report_json, report_markdown, write_plots};
pub use screening::{Score, score_tests};
pub use stats::{chi2_sf, f_sf, holm, normal_cdf, normal_sf, t_two_sided};
