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
use super::model::{DirectLaw, ModelSpec, Response, RowFailure};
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

    /// A model with the same options and solver state of its own, for work on another thread
    /// whose results must not depend on what this one solved before (`None`: none can be made;
    /// callers then share this one, in order).
    fn fresh(&self) -> Option<Arc<dyn BendingModel>> {
        None
    }
}

/// What a [`BendingResponse`] evaluates: an extension model, or a directly parameterized law
/// (`calibrate`).
#[derive(Clone, Debug)]
enum Source {
    Spec(ModelSpec),
    Direct(DirectLaw),
}

/// Bending predictions (rad) of a model spec (or a directly parameterized law) through a
/// [`BendingModel`].
#[derive(Clone, Debug)]
pub struct BendingResponse {
    source: Source,
    rows: Vec<Row>,
    model: Arc<dyn BendingModel>,
}

impl BendingResponse {
    /// The model `spec` at the rows of a bending experiment.
    ///
    /// # Errors
    /// An extension that does not apply to bending (the first row is named).
    pub fn new(spec: ModelSpec, experiment: &Experiment, model: Arc<dyn BendingModel>) -> Result<Self, RowFailure> {
        for (e, _) in spec.parts() {
            if let Err(why) = e.applicability(experiment) {
                return Err(RowFailure { row: 0, message: format!("{e}: {why}") });
            }
        }
        if let (Some(a), Some(b)) = (spec.extension, spec.second)
            && let Err(why) = a.combination(b, experiment)
        {
            return Err(RowFailure { row: 0, message: format!("{a}+{b}: {why}") });
        }
        Ok(BendingResponse { source: Source::Spec(spec), rows: experiment.rows.clone(), model })
    }

    /// A directly parameterized soft-material law at the rows of a bending experiment.
    pub fn direct(law: DirectLaw, experiment: &Experiment, model: Arc<dyn BendingModel>) -> Self {
        BendingResponse { source: Source::Direct(law), rows: experiment.rows.clone(), model }
    }

    /// The part of the model matching `which`, with the index of its first fit variable.
    fn part(&self, which: impl Fn(Extension) -> bool) -> Option<(Extension, usize)> {
        match &self.source {
            Source::Spec(s) => s.part(which),
            Source::Direct(_) => None,
        }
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
        match &self.source {
            Source::Spec(s) => s.n_params(),
            Source::Direct(d) => d.free.len(),
        }
    }
    fn name(&self) -> String {
        match &self.source {
            Source::Spec(s) => s.name().to_string(),
            Source::Direct(d) => d.material.name().to_string(),
        }
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        match &self.source {
            Source::Spec(s) => {
                // Boxes the module model can be solved in: J_m ≥ 1 (strains stay far from
                // Gent's limit), a threshold below the largest pressure, sensor biases that keep
                // the effective pressures within ±50% of the data's.
                let (mut lo, mut hi) = super::model::spec_bounds(s);
                let p_max = self.rows.iter().map(|r| r.x.abs()).fold(0.0, f64::max).max(1.0);
                for (e, at) in s.parts() {
                    match e {
                        Extension::Gent => hi[at] = 1.0,
                        Extension::Deadband => hi[at] = 0.9 * p_max,
                        Extension::PressureBias => {
                            (lo[at], hi[at]) = (-0.5, 1.0);
                            (lo[at + 1], hi[at + 1]) = (-0.5 * p_max, 0.5 * p_max);
                        }
                        _ => {}
                    }
                }
                (lo, hi)
            }
            Source::Direct(d) => (d.lower.clone(), d.upper.clone()),
        }
    }
    fn spec(&self) -> Option<&ModelSpec> {
        match &self.source {
            Source::Spec(s) => Some(s),
            Source::Direct(_) => None,
        }
    }
    fn costly(&self) -> bool {
        true
    }
    fn evaluate(&self, z: &[f64], y: &mut [f64], mut jac: Option<&mut [f64]>) -> Result<(), RowFailure> {
        let nz = self.n_params();
        let on_pressure = self.part(|e| matches!(e, Extension::Deadband | Extension::PressureBias));
        let on_angle = self.part(|e| e == Extension::AngleBias);
        let (material, p, dp) = match &self.source {
            Source::Spec(s) => s.bending_material(z),
            Source::Direct(d) => d.material_at(z),
        };
        // Effective pressure per row and its z-derivative.
        let mut p_eff = vec![0.0; self.rows.len()];
        let mut dpe = vec![vec![0.0; nz]; self.rows.len()];
        for (i, r) in self.rows.iter().enumerate() {
            let (v, d) = match on_pressure {
                Some((Extension::Deadband, at)) => {
                    let p0 = z[at];
                    if p0 <= 0.0 {
                        (r.x.max(0.0), if r.x > 0.0 { -1.0 } else { 0.0 })
                    } else {
                        let s = p0 / 8.0;
                        let u = (r.x - p0) / s;
                        (s * softplus(u), softplus(u) / 8.0 - logistic(u) * r.x / p0)
                    }
                }
                Some((_, at)) => {
                    // p_obs = g p + p_b with g = e^{z₁}, so p = (p_obs − p_b)/g.
                    let g = z[at].exp();
                    let v = (r.x - z[at + 1]) / g;
                    dpe[i][at + 1] = -1.0 / g;
                    (v, -v)
                }
                None => (r.x, 0.0),
            };
            p_eff[i] = v;
            if let Some((_, at)) = on_pressure {
                dpe[i][at] = d;
            }
        }
        // One model call per design, at its distinct effective pressures.
        let mut designs: Vec<Option<&str>> = self.rows.iter().map(|r| r.design.as_deref()).collect();
        designs.sort();
        designs.dedup();
        let (k, offset) = match on_angle {
            Some((_, at)) => (z[at].exp(), z[at + 1]),
            None => (1.0, 0.0),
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
                        let mut d: f64 = dp.iter().enumerate().map(|(j, dpj)| out.d_params[at * np + j] * dpj[c]).sum();
                        d += out.d_pressure[at] * dpe[i][c];
                        *v = k * d;
                    }
                    if let Some((_, at)) = on_angle {
                        row[at] = k * theta;
                        row[at + 1] = 1.0;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assimilation::discover::{DiscoverOptions, discover};
    use crate::assimilation::error::AssimilationError;
    use crate::assimilation::experiment::read_experiment;
    use crate::assimilation::model::scales_for;

    /// A closed-form stand-in for the module model: `θ = a·(P/μ) / (1 + b·P/μ)` with the
    /// neo-Hookean or Gent shear modulus (Gent stiffens with `1/J_m`), failing above 60 kPa.
    #[derive(Debug)]
    struct Analytic;

    impl BendingModel for Analytic {
        fn describe(&self) -> String {
            "analytic test model".into()
        }
        fn angles(
            &self,
            _: Option<&str>,
            m: &Material,
            p: &[f64],
            pressures: &[f64],
        ) -> Result<BendingAngles, (usize, String)> {
            let (e, nu) = (p[0], p[1]);
            let kappa = if m.law == crate::structure::Law::Gent { 1.0 / p[2] } else { 0.0 };
            let mu = e / (2.0 * (1.0 + nu));
            let n = pressures.len();
            let np = p.len();
            let mut out =
                BendingAngles { angle_rad: vec![0.0; n], d_params: vec![0.0; n * np], d_pressure: vec![0.0; n] };
            for (i, &q) in pressures.iter().enumerate() {
                if q > 60e3 {
                    return Err((i, format!("the structure cannot carry {q:.6e} Pa")));
                }
                let s = q / mu;
                let den = 1.0 + 0.3 * s + 40.0 * kappa * s * s;
                out.angle_rad[i] = 2.0 * s / den;
                let dth_ds = 2.0 / den - 2.0 * s * (0.3 + 80.0 * kappa * s) / (den * den);
                out.d_pressure[i] = dth_ds / mu;
                out.d_params[i * np] = -dth_ds * s / e;
                out.d_params[i * np + 1] = dth_ds * s / (1.0 + nu);
                if np == 3 {
                    // ∂/∂J_m = −κ² ∂/∂κ.
                    out.d_params[i * np + 2] = kappa * kappa * 2.0 * s * 40.0 * s * s / (den * den);
                }
            }
            Ok(out)
        }
    }

    fn data(rows: &[(f64, f64)]) -> Experiment {
        let text: String =
            rows.iter().fold("pressure_kpa,angle_deg\n".to_string(), |a, (p, t)| a + &format!("{p},{t}\n"));
        read_experiment("bend.csv", &text).unwrap()
    }

    #[test]
    fn bending_jacobians_match_finite_differences() {
        let e = data(&(0..16).map(|k| (3.0 * k as f64, 0.0)).collect::<Vec<_>>());
        let model: Arc<dyn BendingModel> = Arc::new(Analytic);
        let singles = [
            (None, vec![0.22e6f64.ln()]),
            (Some(Extension::Gent), vec![0.22e6f64.ln(), 0.05]),
            (Some(Extension::Deadband), vec![0.22e6f64.ln(), 4e3]),
            (Some(Extension::AngleBias), vec![0.22e6f64.ln(), 0.1, 0.05]),
            (Some(Extension::PressureBias), vec![0.22e6f64.ln(), 0.1, 2e3]),
        ];
        // Compounds: a law with a measurement effect, an angle effect with a pressure effect.
        let pairs = [
            (Some(Extension::Gent), Some(Extension::Deadband), vec![0.22e6f64.ln(), 0.05, 4e3]),
            (Some(Extension::Gent), Some(Extension::AngleBias), vec![0.22e6f64.ln(), 0.05, 0.1, 0.05]),
            (Some(Extension::Deadband), Some(Extension::AngleBias), vec![0.22e6f64.ln(), 4e3, 0.1, 0.05]),
            (Some(Extension::Gent), Some(Extension::PressureBias), vec![0.22e6f64.ln(), 0.05, 0.1, 2e3]),
        ];
        for (ext, second, z) in singles.into_iter().map(|(e, z)| (e, None, z)).chain(pairs) {
            let spec = ModelSpec {
                extension: ext,
                second,
                nu: 0.45,
                incompressible: true,
                scales: scales_for(&e, 0.22e6, 0.45),
            };
            let r = BendingResponse::new(spec, &e, model.clone()).unwrap();
            let n = r.n_rows();
            let nz = z.len();
            let (mut y, mut j) = (vec![0.0; n], vec![0.0; n * nz]);
            r.evaluate(&z, &mut y, Some(&mut j)).unwrap();
            for k in 0..nz {
                let h = 1e-6 * z[k].abs().max(1.0);
                let (mut zp, mut zm) = (z.clone(), z.clone());
                zp[k] += h;
                zm[k] -= h;
                let (mut yp, mut ym) = (vec![0.0; n], vec![0.0; n]);
                r.evaluate(&zp, &mut yp, None).unwrap();
                r.evaluate(&zm, &mut ym, None).unwrap();
                for i in 0..n {
                    let fd = (yp[i] - ym[i]) / (2.0 * h);
                    assert!(
                        (j[i * nz + k] - fd).abs() <= 1e-5 * (fd.abs() + 1e-3),
                        "{ext:?} {second:?} col {k} row {i}: {} vs {fd}",
                        j[i * nz + k]
                    );
                }
            }
        }
    }

    #[test]
    fn a_hidden_angle_offset_is_found_and_a_pressure_beyond_the_model_names_its_line() {
        let model: Arc<dyn BendingModel> = Arc::new(Analytic);
        let mu = 0.22e6 / (2.0 * 1.499);
        let mut rows = Vec::new();
        for rep in 0..3 {
            for k in 0..16 {
                let p = 3e3 * k as f64;
                let s = p / mu;
                let noise = 0.05 * (((rep * 16 + k) * 7919 % 17) as f64 / 8.0 - 1.0);
                rows.push((p / 1e3, (2.0 * s / (1.0 + 0.3 * s)).to_degrees() + 3.0 + noise));
            }
        }
        let e = data(&rows);
        let d = discover(&e, Some(&model), &DiscoverOptions { nu: 0.499, ..DiscoverOptions::default() }).unwrap();
        assert_eq!(d.cause, vec![Extension::AngleBias], "{:?} {:?}", d.verdict, d.notes);
        let c = &d.candidates[d.extended.unwrap()];
        assert!((c.fit.z[2].to_degrees() - 3.0).abs() < 0.1, "offset {}", c.fit.z[2].to_degrees());
        // Screening ranks the cause among the first two, with a pressure offset that this model
        // cannot tell from an angle offset at the score level (its pressure gain is the modulus,
        // so the refit's post-checks reject it): refitting only those two finds the cause.
        let two = DiscoverOptions { nu: 0.499, max_refits: Some(2), ..DiscoverOptions::default() };
        let one = discover(&e, Some(&model), &two).unwrap();
        assert_eq!(one.cause, vec![Extension::AngleBias], "{:?} {:?} {:?}", one.scores, one.skipped, one.notes);
        assert_eq!(one.candidates.len(), 2);
        assert!(one.skipped.iter().any(|(_, why)| why.starts_with("not refitted")), "{:?}", one.skipped);
        rows.push((75.0, 10.0));
        let err = discover(&data(&rows), Some(&model), &DiscoverOptions::default()).unwrap_err();
        assert!(matches!(&err, AssimilationError::Row { line: 50, .. }), "{err}");
        assert!(err.to_string().starts_with("bend.csv:50: neo_hookean: the structure cannot carry"), "{err}");
    }
}
