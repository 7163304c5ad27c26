//! Calibration of a named material law against an experiment: Levenberg–Marquardt from several
//! starts over the free parameters (logarithms of the positive ones), 95% confidence intervals
//! from the covariance `σ̂²(JᵀJ)⁻¹`, and the identifiability report — the singular values of the
//! column-scaled Jacobian and the parameter combinations the data cannot see.

use super::bending::{BendingModel, BendingResponse};
use super::error::AssimilationError;
use super::experiment::{Experiment, ExperimentKind};
use super::fit::fit;
use super::model::{CouponResponse, DirectLaw, Response};
use crate::structure::{Law, Material};
use anguilla_solvers::spread_starts;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Options of [`calibrate`].
#[derive(Clone, Debug)]
pub struct CalibrateOptions {
    /// `CLI.md` material name.
    pub material: String,
    /// Base law of `mullins` (default `neo_hookean`).
    pub base: Option<String>,
    /// Parameters held fixed, by key.
    pub fix: Vec<(String, f64)>,
    /// Coupon kinematics.
    pub incompressible: bool,
    /// Relative singular value below which a combination is poorly determined.
    pub threshold: f64,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        CalibrateOptions {
            material: "neo_hookean".into(),
            base: None,
            fix: vec![],
            incompressible: true,
            threshold: 1e-3,
        }
    }
}

/// A parameter combination the data barely determine.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoorlyDetermined {
    /// Weights of the normalized parameters (`‖∂r/∂z_j‖·z_j`, `z` the fit variables) by key.
    pub combination: BTreeMap<String, f64>,
    /// Its singular value (relative to the largest, which is at most `√n_free`).
    pub singular_value: f64,
}

/// The result of [`calibrate`].
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// The material's name.
    pub material: String,
    /// The law.
    pub law: Material,
    /// All parameters by key (fitted and fixed), in the law's order.
    pub params: Vec<(String, f64)>,
    /// 95% intervals of the fitted parameters (`None` when not identifiable).
    pub ci95: Vec<(String, Option<[f64; 2]>)>,
    /// RMSE over all rows (SI).
    pub rmse: f64,
    /// Singular values of the column-scaled Jacobian, largest first.
    pub singular_values: Vec<f64>,
    /// Poorly determined combinations.
    pub poorly_determined: Vec<PoorlyDetermined>,
    /// Predictions at every row (SI).
    pub predictions: Vec<f64>,
    /// Whether the fit converged to values the data determine (false when a modulus ends on
    /// the bound of its search range, as on all-zero or negative stresses).
    pub converged: bool,
}

fn positive_key(law: &Material, key: &str) -> bool {
    matches!(key, "E" | "Jm" | "m") || (key == "C10" && law.law != Law::MooneyRivlin)
}

fn default_value(key: &str, mu: f64) -> f64 {
    match key {
        "E" => 3.0 * mu,
        "nu" => 0.49,
        "Jm" => 50.0,
        "C10" => mu / 2.0,
        "C20" | "C30" | "C01" => 0.0,
        k if k.starts_with("mu") => mu,
        k if k.starts_with("alpha") => 2.0,
        "r" => 2.0,
        "m" => mu,
        "beta" => 0.1,
        _ => 1.0,
    }
}

/// Calibrates `options.material` against a coupon experiment.
///
/// # Errors
/// As [`calibrate_with`]; a bending experiment needs a bending model, which this function does
/// not take.
pub fn calibrate(experiment: &Experiment, options: &CalibrateOptions) -> Result<Calibration, AssimilationError> {
    calibrate_with(experiment, options, None)
}

/// Calibrates `options.material` against a coupon experiment (through the material law) or a
/// bending experiment (the soft material through `bending`, e.g. the module finite elements;
/// the fit starts from the paper's `E_s = 0.22 MPa`, `ν_s = 0.499` unless fixed otherwise).
///
/// # Errors
/// Unknown materials or keys, invalid fixed values, too few rows, a law failing at a row (its
/// line, e.g. a pressure the structure cannot carry), a bending experiment without a bending
/// model, or a law that applies to coupons only (`mullins`).
pub fn calibrate_with(
    experiment: &Experiment,
    options: &CalibrateOptions,
    bending: Option<&Arc<dyn BendingModel>>,
) -> Result<Calibration, AssimilationError> {
    let is_bending = experiment.kind == ExperimentKind::Bending;
    if is_bending && bending.is_none() {
        return Err(AssimilationError::File {
            file: experiment.file.clone(),
            message: "bending experiments are calibrated through a bending model (the module's finite elements)".into(),
        });
    }
    let y = experiment.responses()?;
    let name = options.material.replace('-', "_").to_ascii_lowercase();
    // Mullins softening sits on the paper's law unless another base is named.
    let base = options.base.as_deref().or((name == "mullins").then_some("neo_hookean"));
    let law = keys_of(&name, base)?.0;
    if is_bending && law.mullins {
        return Err(AssimilationError::InvalidOption {
            option: "--material mullins".into(),
            message: "Ogden–Roxburgh softening is calibrated from coupon experiments only in this version (the module model carries no load history)".into(),
        });
    }
    let keys = law.keys();
    for (k, _) in &options.fix {
        if !keys.contains(&k.as_str()) {
            return Err(AssimilationError::InvalidOption {
                option: format!("--fix {k}"),
                message: format!("{} has no parameter '{k}' (keys: {})", law, keys.join(", ")),
            });
        }
    }
    // A modulus scale from the data: stress over strain at the largest stretch.
    let (mut num, mut den) = (0.0, 0.0);
    for (r, &yi) in experiment.rows.iter().zip(&y) {
        let g = r.x - r.x.powi(-2);
        num += g * yi;
        den += g * g;
    }
    let mu = if is_bending {
        // The paper's soft elastomer, E = 0.22 MPa, ν = 0.499.
        0.22e6 / (2.0 * 1.499)
    } else if num > 0.0 && den > 0.0 {
        num / den
    } else {
        1e5
    };
    let mut values: Vec<f64> = keys
        .iter()
        .map(|k| options.fix.iter().find(|(f, _)| f == k).map_or(default_value(k, mu), |(_, v)| *v))
        .collect();
    if let Some(i) = keys.iter().position(|k| *k == "E")
        && !options.fix.iter().any(|(f, _)| f == "E")
    {
        if is_bending
            && let Some(j) = keys.iter().position(|k| *k == "nu")
            && !options.fix.iter().any(|(f, _)| f == "nu")
        {
            values[j] = 0.499;
        }
        let nu = keys.iter().position(|k| *k == "nu").map_or(0.49, |j| values[j]);
        values[i] = 2.0 * (1.0 + nu) * mu;
    }
    law.validate(&values)?;
    let free: Vec<usize> = (0..keys.len()).filter(|&j| !options.fix.iter().any(|(f, _)| f == keys[j])).collect();
    if free.is_empty() {
        return Err(AssimilationError::InvalidOption {
            option: "--fix".into(),
            message: "every parameter is fixed: nothing to calibrate".into(),
        });
    }
    if experiment.n_rows() <= free.len() {
        return Err(AssimilationError::File {
            file: experiment.file.clone(),
            message: format!(
                "{} data row{}; calibrating {} free parameter{} needs more rows than that",
                experiment.n_rows(),
                if experiment.n_rows() == 1 { "" } else { "s" },
                free.len(),
                if free.len() == 1 { "" } else { "s" }
            ),
        });
    }
    let log: Vec<bool> = free.iter().map(|&j| positive_key(&law, keys[j])).collect();
    let mut lower = Vec::new();
    let mut upper = Vec::new();
    for (k, &j) in free.iter().enumerate() {
        let key = keys[j];
        let (lo, hi) = if log[k] {
            (values[j].ln() - 12.0, values[j].ln() + 12.0)
        } else {
            match key {
                "nu" => (-0.99, 0.4999),
                "r" => (1.0 + 1e-6, 1e6),
                "beta" => (0.0, 100.0),
                k if k.starts_with("alpha") => (-30.0, 30.0),
                _ => (-1e3 * mu.abs().max(1.0), 1e3 * mu.abs().max(1.0)),
            }
        };
        lower.push(lo);
        upper.push(hi);
    }
    let direct =
        DirectLaw { material: law, values: values.clone(), free: free.clone(), log: log.clone(), lower, upper };
    let response: Arc<dyn Response> = match bending {
        Some(model) if is_bending => Arc::new(BendingResponse::direct(direct.clone(), experiment, model.clone())),
        _ => Arc::new(CouponResponse::direct(direct.clone(), options.incompressible, experiment)),
    };
    let z0 = direct.z_of(&values);
    let center = z0.clone();
    let width = vec![1.0; log.len()];
    let lo_s: Vec<f64> = z0.iter().zip(&direct.lower).map(|(z, l)| (z - 1.0).max(*l)).collect();
    let hi_s: Vec<f64> = z0.iter().zip(&direct.upper).map(|(z, u)| (z + 1.0).min(*u)).collect();
    let mut starts = vec![z0.clone()];
    // Structural solves are costly (and fail far from the data): the paper's values only.
    starts.extend(spread_starts(&center, &width, &lo_s, &hi_s, if is_bending { 0 } else { 6 }));
    let rows: Vec<usize> = (0..experiment.n_rows()).collect();
    let f = fit(&response, &y, &rows, &starts).map_err(|e| match e {
        Ok(e) => e,
        Err(fail) => AssimilationError::Row {
            file: experiment.file.clone(),
            line: experiment.rows.get(fail.row).map_or(0, |r| r.line),
            model: law.to_string(),
            message: fail.message,
        },
    })?;
    let p = direct.values_at(&f.z);
    let se = f.std_errors();
    // A fit variable the optimum leaves on a bound of its box is not determined by the data
    // (the box is ours, not the law's: ν at 0.4999 on incompressible coupons, a modulus 12
    // e-folds from the data's scale on all-zero or negative stresses).
    let at_bound: Vec<bool> = (0..free.len())
        .map(|k| {
            let near = |b: f64| (f.z[k] - b).abs() <= 1e-9 * (1.0 + b.abs());
            near(direct.lower[k]) || near(direct.upper[k])
        })
        .collect();
    let mut ci95 = Vec::new();
    for (k, &j) in free.iter().enumerate() {
        let interval = se.as_ref().filter(|_| !at_bound[k]).map(|se| {
            let (a, b) = (f.z[k] - 1.96 * se[k], f.z[k] + 1.96 * se[k]);
            if log[k] { [a.exp(), b.exp()] } else { [a, b] }
        });
        ci95.push((keys[j].to_string(), interval));
    }
    let (singular_values, poorly_determined) = match &f.statistics {
        Some(st) => {
            let id = &st.identifiability;
            let free_idx: Vec<usize> = (0..free.len()).filter(|&k| !st.at_bound[k]).collect();
            let pd = id
                .poorly_determined
                .iter()
                .map(|&i| PoorlyDetermined {
                    combination: id.directions[i]
                        .iter()
                        .enumerate()
                        .map(|(c, w)| (keys[free[free_idx[c]]].to_string(), *w))
                        .collect(),
                    singular_value: id.singular_values[i],
                })
                .collect();
            (id.singular_values.clone(), pd)
        }
        None => (vec![], vec![]),
    };
    let mut poorly_determined = poorly_determined;
    for (k, &j) in free.iter().enumerate() {
        if at_bound[k] {
            poorly_determined.push(PoorlyDetermined {
                combination: BTreeMap::from([(keys[j].to_string(), 1.0)]),
                singular_value: 0.0,
            });
        }
    }
    // A modulus on its bound is no fit at all.
    let modulus_at_bound = (0..free.len()).any(|k| at_bound[k] && log[k]);
    let rmse = f.rmse(&y, &rows);
    Ok(Calibration {
        material: law.name().to_string(),
        law,
        params: keys.iter().zip(&p).map(|(k, v)| (k.to_string(), *v)).collect(),
        ci95,
        rmse,
        singular_values,
        poorly_determined,
        predictions: f.predictions.clone(),
        converged: f.converged && !modulus_at_bound,
    })
}

/// The law of `name` (with `base` for Mullins) without parameter values.
fn keys_of(name: &str, base: Option<&str>) -> Result<(Material, ()), AssimilationError> {
    // Build with every key at a valid placeholder so the library reports the law.
    for terms in [1usize, 2, 3] {
        let trial: Vec<(&str, f64)> = placeholder(name, base, terms);
        if let Ok((m, _)) = Material::from_params_with_base(name, base, &trial) {
            return Ok((m, ()));
        }
    }
    Err(Material::from_params_with_base(name, base, &[]).map(|_| ()).unwrap_err().into())
}

fn placeholder(name: &str, base: Option<&str>, terms: usize) -> Vec<(&'static str, f64)> {
    let law = if name == "mullins" { base.unwrap_or("neo_hookean") } else { name };
    let mut v: Vec<(&'static str, f64)> = match law.replace('-', "_").as_str() {
        "neo_hookean" => vec![("E", 1e5), ("nu", 0.45)],
        "gent" => vec![("E", 1e5), ("nu", 0.45), ("Jm", 50.0)],
        "yeoh" => vec![("C10", 1e4), ("C20", 0.0), ("C30", 0.0), ("nu", 0.45)],
        "mooney_rivlin" => vec![("C10", 1e4), ("C01", 0.0), ("nu", 0.45)],
        "ogden" => {
            let mut o = vec![("mu1", 1e4), ("alpha1", 2.0)];
            if terms >= 2 {
                o.extend([("mu2", 1e3), ("alpha2", 4.0)]);
            }
            if terms >= 3 {
                o.extend([("mu3", -1e2), ("alpha3", -2.0)]);
            }
            o.push(("nu", 0.45));
            o
        }
        _ => vec![],
    };
    if name == "mullins" {
        v.extend([("r", 2.0), ("m", 1e4), ("beta", 0.1)]);
    }
    v
}
