//! Actuator bending: the angle against chamber pressure from a [`BendingModel`] (the module
//! finite elements, or any model with the same outputs), wrapped by the bending extensions
//! (`deadband`, `pressure_bias` on the pressure, `angle_bias` on the angle) and by the material
//! extensions (the law the model is evaluated with).
//!
//! A [`BendingModel`] is the one adapter between this module and a structural model: angles
//! (rad) at pressures (Pa) for a design, with their derivatives with respect to the law's
//! parameters and the pressure.

use super::experiment::{Experiment, Row};
use super::extension::Extension;
use super::model::{ModelSpec, Response, RowFailure};
use crate::structure::Material;
use std::fmt;
use std::sync::Arc;

/// Bending angles at a set of pressures, with derivatives.
#[derive(Clone, Debug, PartialEq)]
pub struct BendingAngles {
    /// Angle (rad) at each pressure.
    pub angle_rad: Vec<f64>,
    /// `∂θ/∂p_j` for the law's parameters, row-major `n_pressures × n_params` (rad per unit).
    pub d_params: Vec<f64>,
    /// `∂θ/∂P` (rad/Pa) at each pressure.
    pub d_pressure: Vec<f64>,
}

/// A structural model of actuator bending.
pub trait BendingModel: fmt::Debug + Send + Sync {
    /// A short description for reports (`module FEM, refine 0`).
    fn describe(&self) -> String;

    /// Angles at `pressures_pa` (increasing, nonnegative) of `design` (`None` the baseline
    /// design) for the soft material `material` with parameters `params`.
    ///
    /// # Errors
    /// The index of the first pressure the model cannot carry, with the model's message.
    fn angles(
        &self,
        design: Option<&str>,
        material: &Material,
        params: &[f64],
        pressures_pa: &[f64],
    ) -> Result<BendingAngles, (usize, String)>;
}

/// Bending predictions (rad) of a model spec through a [`BendingModel`].
#[derive(Clone, Debug)]
pub struct BendingResponse {
    spec: ModelSpec,
    rows: Vec<Row>,
    model: Arc<dyn BendingModel>,
}

impl BendingResponse {
    /// The model `spec` at the rows of a bending experiment.
    ///
    /// # Errors
    /// An extension that does not apply to bending (the first row is named).
    pub fn new(spec: ModelSpec, experiment: &Experiment, model: Arc<dyn BendingModel>) -> Result<Self, RowFailure> {
        if let Some(e) = spec.extension
            && let Err(why) = e.applicability(experiment)
        {
            return Err(RowFailure { row: 0, message: format!("{e}: {why}") });
        }
        Ok(BendingResponse { spec, rows: experiment.rows.clone(), model })
    }
}

/// `s ln(1 + e^{u})` computed without overflow.
fn softplus(u: f64) -> f64 {
    if u > 30.0 { u } else { u.exp().ln_1p() }
}

fn logistic(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

impl Response for BendingResponse {
    fn n_rows(&self) -> usize {
        self.rows.len()
    }
    fn n_params(&self) -> usize {
        self.spec.n_params()
    }
    fn name(&self) -> String {
        self.spec.name().to_string()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let (lo, mut hi) = super::model::spec_bounds(&self.spec);
        if self.spec.extension == Some(Extension::Gent) {
            hi[1] = 10.0;
        }
        (lo, hi)
    }
    fn spec(&self) -> Option<&ModelSpec> {
        Some(&self.spec)
    }
    fn evaluate(&self, z: &[f64], y: &mut [f64], mut jac: Option<&mut [f64]>) -> Result<(), RowFailure> {
        let nz = self.spec.n_params();
        let (material, p, dp) = self.spec.bending_material(z);
        // Effective pressure per row and its z-derivative.
        let mut p_eff = vec![0.0; self.rows.len()];
        let mut dpe = vec![vec![0.0; nz]; self.rows.len()];
        for (i, r) in self.rows.iter().enumerate() {
            let (v, d) = match self.spec.extension {
                Some(Extension::Deadband) => {
                    let p0 = z[1];
                    if p0 <= 0.0 {
                        (r.x.max(0.0), if r.x > 0.0 { -1.0 } else { 0.0 })
                    } else {
                        let s = p0 / 8.0;
                        let u = (r.x - p0) / s;
                        (s * softplus(u), softplus(u) / 8.0 - logistic(u) * r.x / p0)
                    }
                }
                Some(Extension::PressureBias) => {
                    // p_obs = g p + p_b, so p = (p_obs − p_b)/g.
                    let g = 1.0 + z[1];
                    let v = (r.x - z[2]) / g;
                    dpe[i][2] = -1.0 / g;
                    (v, -v / g)
                }
                _ => (r.x, 0.0),
            };
            p_eff[i] = v;
            if matches!(self.spec.extension, Some(Extension::Deadband | Extension::PressureBias)) {
                dpe[i][1] = d;
            }
        }
        // One model call per design, at its distinct effective pressures.
        let mut designs: Vec<Option<&str>> = self.rows.iter().map(|r| r.design.as_deref()).collect();
        designs.sort();
        designs.dedup();
        let (k, offset) = match self.spec.extension {
            Some(Extension::AngleBias) => (1.0 + z[1], z[2]),
            _ => (1.0, 0.0),
        };
        for design in designs {
            let idx: Vec<usize> = (0..self.rows.len()).filter(|&i| self.rows[i].design.as_deref() == design).collect();
            let mut pressures: Vec<f64> = idx.iter().map(|&i| p_eff[i]).collect();
            pressures.sort_by(f64::total_cmp);
            pressures.dedup();
            let out = self.model.angles(design, &material, &p, &pressures).map_err(|(at, message)| {
                let row = idx.iter().copied().find(|&i| p_eff[i] == pressures[at]).unwrap_or(idx[0]);
                RowFailure { row, message }
            })?;
            let np = p.len();
            for &i in &idx {
                let at = pressures.partition_point(|&q| q < p_eff[i]);
                let theta = out.angle_rad[at];
                y[i] = k * theta + offset;
                if let Some(jac) = jac.as_deref_mut() {
                    let row = &mut jac[i * nz..(i + 1) * nz];
                    for (c, v) in row.iter_mut().enumerate() {
                        let mut d = 0.0;
                        for j in 0..np {
                            d += out.d_params[at * np + j] * dp[j][c];
                        }
                        d += out.d_pressure[at] * dpe[i][c];
                        *v = k * d;
                    }
                    if self.spec.extension == Some(Extension::AngleBias) {
                        row[1] = theta;
                        row[2] = 1.0;
                    }
                }
            }
        }
        Ok(())
    }
}

impl ModelSpec {
    /// The soft material's law and parameters for a bending model at `z`, with `∂p/∂z`.
    fn bending_material(&self, z: &[f64]) -> (Material, Vec<f64>, Vec<Vec<f64>>) {
        let at = self.material_at(z);
        (at.0, at.1, at.2)
    }
}
