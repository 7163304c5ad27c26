//! Models in fit coordinates: the baseline (neo-Hookean, fit variable `ln_E`) or the baseline
//! with one extension, evaluated at every row of an experiment with the Jacobian of the
//! predictions with respect to the fit variables.
//!
//! Coupon rows go through the structure module's material laws (`Material::evaluate` for the
//! stress, `Material::sensitivity` for `∂P/∂p`), with homogeneous kinematics: incompressible
//! (exact, the pressure from the traction-free face) or compressible (the lateral stretch from
//! `coupon_curve`, its parameter derivative by the implicit function theorem). Two pieces the
//! material API does not expose are added here: the derivative of the Ogden–Roxburgh stress with
//! respect to the history variable `W_max` (which moves with the base parameters), and the
//! derivatives at nulls where a law's own parameter is infinite (Gent `J_m`, Mullins `r`).

use super::bending::BendingModel;
use super::experiment::{Experiment, ExperimentKind, Row};
use super::extension::{Extension, ParamInfo};
use super::stats::erfc;
use crate::structure::{CouponMode, Law, Material, coupon_curve};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Data-derived scales that make the fit variables dimensionless; stored in reports so a model
/// can be rebuilt exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scales {
    /// Largest `I₁ − 3` over the rows (coupons), or 1.
    pub i1_span: f64,
    /// Energy scale `W_s` (Pa) of the Mullins `m`.
    pub energy_pa: f64,
    /// Time span `T` (s) of the viscoelastic `τ`.
    pub time_s: f64,
}

/// A model: the baseline, the baseline with one extension, or with two (a compound cause), in
/// fit coordinates `z = [ln_E, extension parameters…, second extension's parameters…]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelSpec {
    /// The extension (`None` for the baseline).
    #[serde(with = "extension_name")]
    pub extension: Option<Extension>,
    /// A second extension (a compound model; see [`Extension::combination`]).
    #[serde(default, skip_serializing_if = "Option::is_none", with = "second_name")]
    pub second: Option<Extension>,
    /// Poisson ratio of the soft material (held fixed).
    pub nu: f64,
    /// Coupon kinematics: incompressible (exact) or compressible.
    pub incompressible: bool,
    /// Scales of the fit variables.
    pub scales: Scales,
}

mod extension_name {
    use super::Extension;
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(e: &Option<Extension>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(e.map_or("neo_hookean", |e| e.name()))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Extension>, D::Error> {
        let s = String::deserialize(d)?;
        if s == "neo_hookean" {
            return Ok(None);
        }
        Extension::parse(&s).map(Some).ok_or_else(|| serde::de::Error::custom(format!("unknown model '{s}'")))
    }
}

mod second_name {
    use super::Extension;
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(e: &Option<Extension>, s: S) -> Result<S::Ok, S::Error> {
        match e {
            Some(e) => s.serialize_str(e.name()),
            None => s.serialize_none(),
        }
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Extension>, D::Error> {
        match Option::<String>::deserialize(d)? {
            None => Ok(None),
            Some(s) => Extension::parse(&s)
                .map(Some)
                .ok_or_else(|| serde::de::Error::custom(format!("unknown extension '{s}'"))),
        }
    }
}

/// The baseline's fit variable.
pub const LN_E: ParamInfo = ParamInfo { name: "ln_E", lower: 0.0, upper: 27.6, null: 12.0, nuisance: false };

impl ModelSpec {
    /// The model's name (`neo_hookean`, the extension's, or `first+second`).
    pub fn name(&self) -> String {
        match (self.extension, self.second) {
            (None, _) => "neo_hookean".into(),
            (Some(e), None) => e.name().into(),
            (Some(a), Some(b)) => format!("{a}+{b}"),
        }
    }

    /// The model's extensions, each with the index of its first fit variable in `z`.
    pub fn parts(&self) -> Vec<(Extension, usize)> {
        let mut out = Vec::new();
        let mut at = 1;
        for e in self.extension.into_iter().chain(self.second) {
            out.push((e, at));
            at += e.params().len();
        }
        out
    }

    /// The first part satisfying `which`, with its offset in `z`.
    pub(crate) fn part(&self, which: impl Fn(Extension) -> bool) -> Option<(Extension, usize)> {
        self.parts().into_iter().find(|&(e, _)| which(e))
    }

    /// The one-extension model of part `e` (offset `at`) and its fit variables `[ln_E, ψ_e…]`
    /// taken from the compound's `z`.
    pub(crate) fn view(&self, e: Extension, at: usize, z: &[f64]) -> (ModelSpec, Vec<f64>) {
        let mut zv = vec![z[0]];
        zv.extend_from_slice(&z[at..at + e.params().len()]);
        (ModelSpec { extension: Some(e), second: None, ..self.clone() }, zv)
    }

    /// Fit parameters in order.
    pub fn params(&self) -> Vec<ParamInfo> {
        let mut v = vec![LN_E];
        for (e, _) in self.parts() {
            v.extend_from_slice(e.params());
        }
        v
    }

    /// Number of fit parameters.
    pub fn n_params(&self) -> usize {
        1 + self.parts().iter().map(|(e, _)| e.params().len()).sum::<usize>()
    }

    /// The same model with another (single) extension.
    pub fn with(&self, extension: Option<Extension>) -> ModelSpec {
        ModelSpec { extension, second: None, ..self.clone() }
    }

    /// The compound model of `first` and `second` (in [`Extension::ALL`] order).
    pub fn with_pair(&self, first: Extension, second: Extension) -> ModelSpec {
        let (a, b) = if first <= second { (first, second) } else { (second, first) };
        ModelSpec { extension: Some(a), second: Some(b), ..self.clone() }
    }

    /// Upper bound of Gent's `kappa` that keeps every row inside the law's domain.
    pub fn kappa_max(&self) -> f64 {
        0.98 / self.scales.i1_span
    }

    /// Physical parameters with their `CLI.md` keys (and the extension's own, e.g. `Jm`).
    pub fn physical(&self, z: &[f64]) -> Vec<(String, f64)> {
        if self.second.is_some() {
            // Each part's own physical parameters (E and ν once); with a second-invariant part
            // on a material law, its fraction of the small-strain modulus.
            let mut out: Vec<(String, f64)> = Vec::new();
            let parts = self.parts();
            let law_pair = parts.iter().filter(|(e, _)| e.changes_law()).count() == 2;
            for (e, at) in parts {
                let (view, mut zv) = self.view(e, at, z);
                if law_pair && e == Extension::MooneyRivlin {
                    // W = W_law((1 − f)μ) + C01 (I₂ − 3) with C01 = fμ/2.
                    let mu = z[0].exp() / (2.0 * (1.0 + self.nu));
                    out.push(("C01".into(), z[at] * mu / 2.0));
                    continue;
                }
                if law_pair {
                    let f = self.part(|q| q == Extension::MooneyRivlin).map_or(0.0, |(_, am)| z[am]);
                    zv[0] += (1.0 - f).ln();
                }
                for (k, v) in view.physical(&zv) {
                    if !out.iter().any(|(q, _)| *q == k) {
                        out.push((k, v));
                    }
                }
            }
            return out;
        }
        let e = z[0].exp();
        let mu = e / (2.0 * (1.0 + self.nu));
        let mut out = vec![("E".to_string(), e), ("nu".to_string(), self.nu)];
        let s = &self.scales;
        match self.extension {
            None => {}
            Some(Extension::Gent) => out.push(("Jm".into(), if z[1] > 0.0 { 1.0 / z[1] } else { f64::INFINITY })),
            Some(Extension::Yeoh) => {
                let c10 = mu / 2.0;
                out = vec![
                    ("C10".into(), c10),
                    ("C20".into(), z[1] * c10 / s.i1_span),
                    ("C30".into(), z[2] * c10 / (s.i1_span * s.i1_span)),
                    ("nu".into(), self.nu),
                ];
            }
            Some(Extension::Ogden) => {
                let alpha = 2.0 + z[1];
                out = vec![("mu1".into(), 2.0 * mu / alpha), ("alpha1".into(), alpha), ("nu".into(), self.nu)];
            }
            Some(Extension::MooneyRivlin) => {
                out = vec![
                    ("C10".into(), (1.0 - z[1]) * mu / 2.0),
                    ("C01".into(), z[1] * mu / 2.0),
                    ("nu".into(), self.nu),
                ];
            }
            Some(Extension::Mullins) => {
                out.push(("r".into(), if z[1] > 0.0 { 1.0 / z[1] } else { f64::INFINITY }));
                out.push(("m".into(), s.energy_pa * z[2].exp()));
                out.push(("beta".into(), 0.0));
            }
            Some(Extension::Viscoelastic) => {
                out.push(("g".into(), z[1]));
                out.push(("tau_s".into(), s.time_s * z[2].exp()));
            }
            Some(Extension::Deadband) => out.push(("p0_pa".into(), z[1])),
            Some(Extension::AngleBias) => {
                out.push(("k".into(), z[1].exp()));
                out.push(("offset_deg".into(), z[2].to_degrees()));
            }
            Some(Extension::PressureBias) => {
                out.push(("g".into(), z[1].exp()));
                out.push(("offset_pa".into(), z[2]));
            }
        }
        out
    }

    /// The material law and its parameters at `z`, with `∂p/∂z` (row `j` of parameter `j`,
    /// one column per fit variable), for the laws this model evaluates through.
    fn material(&self, z: &[f64], kappa_floor: f64) -> MaterialAt {
        if self.second.is_some() {
            // The one part that changes the law (the combinations allow at most one in a
            // structural model; a coupon's law pair is summed by `CouponResponse`).
            let nz = self.n_params();
            let Some((e, at)) = self.part(Extension::changes_law) else {
                let mut dp = vec![vec![0.0; nz]; 2];
                dp[0][0] = z[0].exp();
                return MaterialAt { material: Material::NEO_HOOKEAN, p: vec![z[0].exp(), self.nu], dp };
            };
            let (view, zv) = self.view(e, at, z);
            let inner = view.material(&zv, kappa_floor);
            let dp = inner
                .dp
                .iter()
                .map(|row| {
                    let mut full = vec![0.0; nz];
                    full[0] = row[0];
                    for (c, v) in row.iter().enumerate().skip(1) {
                        full[at + c - 1] = *v;
                    }
                    full
                })
                .collect();
            return MaterialAt { material: inner.material, p: inner.p, dp };
        }
        let nz = self.n_params();
        let e = z[0].exp();
        let nu = self.nu;
        let mu = e / (2.0 * (1.0 + nu));
        let nh = |dp: &mut Vec<Vec<f64>>| {
            *dp = vec![vec![0.0; nz]; 2];
            dp[0][0] = e;
        };
        let mut dp = Vec::new();
        let (material, p) = match self.extension {
            None
            | Some(Extension::Viscoelastic | Extension::Deadband | Extension::AngleBias | Extension::PressureBias) => {
                nh(&mut dp);
                (Material::NEO_HOOKEAN, vec![e, nu])
            }
            Some(Extension::Gent) => {
                let kappa = z[1].max(kappa_floor);
                if kappa <= 0.0 {
                    nh(&mut dp);
                    (Material::NEO_HOOKEAN, vec![e, nu])
                } else {
                    dp = vec![vec![0.0; nz]; 3];
                    dp[0][0] = e;
                    dp[2][1] = -1.0 / (kappa * kappa);
                    (Material { law: Law::Gent, mullins: false }, vec![e, nu, 1.0 / kappa])
                }
            }
            Some(Extension::Yeoh) => {
                let x = self.scales.i1_span;
                let c10 = mu / 2.0;
                let (c20, c30) = (z[1] * c10 / x, z[2] * c10 / (x * x));
                dp = vec![vec![0.0; nz]; 4];
                dp[0][0] = c10;
                dp[1][0] = c20;
                dp[2][0] = c30;
                dp[1][1] = c10 / x;
                dp[2][2] = c10 / (x * x);
                (Material { law: Law::Yeoh, mullins: false }, vec![c10, c20, c30, nu])
            }
            Some(Extension::Ogden) => {
                let alpha = 2.0 + z[1];
                let mu1 = 2.0 * mu / alpha;
                dp = vec![vec![0.0; nz]; 3];
                dp[0][0] = mu1;
                dp[0][1] = -2.0 * mu / (alpha * alpha);
                dp[1][1] = 1.0;
                (Material { law: Law::Ogden { terms: 1 }, mullins: false }, vec![mu1, alpha, nu])
            }
            Some(Extension::MooneyRivlin) => {
                let f = z[1];
                dp = vec![vec![0.0; nz]; 3];
                dp[0][0] = (1.0 - f) * mu / 2.0;
                dp[1][0] = f * mu / 2.0;
                dp[0][1] = -mu / 2.0;
                dp[1][1] = mu / 2.0;
                (Material { law: Law::MooneyRivlin, mullins: false }, vec![(1.0 - f) * mu / 2.0, f * mu / 2.0, nu])
            }
            Some(Extension::Mullins) => {
                let q = z[1];
                let m = self.scales.energy_pa * z[2].exp();
                if q <= 0.0 {
                    nh(&mut dp);
                    (Material::NEO_HOOKEAN, vec![e, nu])
                } else {
                    dp = vec![vec![0.0; nz]; 5];
                    dp[0][0] = e;
                    dp[2][1] = -1.0 / (q * q);
                    dp[3][2] = m;
                    (Material { law: Law::NeoHookean, mullins: true }, vec![e, nu, 1.0 / q, m, 0.0])
                }
            }
        };
        MaterialAt { material, p, dp }
    }
}

impl ModelSpec {
    /// The soft material at `z` for structural models (Gent's `κ` floored at a tiny value so
    /// its derivative exists at the null), with `∂p/∂z`.
    pub(crate) fn material_at(&self, z: &[f64]) -> (Material, Vec<f64>, Vec<Vec<f64>>) {
        let gent = self.part(|e| e == Extension::Gent).is_some();
        let at = self.material(z, if gent { 1e-5 / self.scales.i1_span } else { 0.0 });
        (at.material, at.p, at.dp)
    }
}

struct MaterialAt {
    material: Material,
    p: Vec<f64>,
    dp: Vec<Vec<f64>>,
}

/// A failure of the model at one row (its index in the experiment) with the model's message.
#[derive(Clone, Debug, PartialEq)]
pub struct RowFailure {
    /// Row index (0-based, into the experiment's rows).
    pub row: usize,
    /// What failed.
    pub message: String,
}

/// The predictions of a model at an experiment's rows.
pub trait Response: Send + Sync {
    /// Number of rows.
    fn n_rows(&self) -> usize;
    /// Number of fit variables.
    fn n_params(&self) -> usize;
    /// The model's name.
    fn name(&self) -> String;
    /// Bounds of the fit variables.
    fn bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// The extension model, when the response is one (not a directly parameterized law).
    fn spec(&self) -> Option<&ModelSpec>;
    /// Whether an evaluation is expensive (a structural solve): fits then stop at tolerances
    /// the model's own solve tolerance can meet, and start from fewer points.
    fn costly(&self) -> bool {
        false
    }
    /// Predictions at every row (SI units), and `∂ŷ/∂z` row-major (`n_rows × n_params`) when
    /// `jac` is given.
    ///
    /// # Errors
    /// The first row where the model cannot be evaluated.
    fn evaluate(&self, z: &[f64], y: &mut [f64], jac: Option<&mut [f64]>) -> Result<(), RowFailure>;
}

/// Scales of an experiment at a baseline modulus `e_pa` (Pa).
pub fn scales_for(experiment: &Experiment, e_pa: f64, nu: f64) -> Scales {
    let mut i1_span = 0.0_f64;
    for r in &experiment.rows {
        if let Some(mode) = r.mode {
            let f = kinematics(mode, r.x, incompressible_lateral(mode, r.x));
            i1_span = i1_span.max((f.transpose() * f).trace() - 3.0);
        }
    }
    if !(i1_span > 1e-9) {
        i1_span = 1.0;
    }
    let mu = e_pa / (2.0 * (1.0 + nu));
    let times: Vec<f64> = experiment.rows.iter().filter_map(|r| r.time_s).collect();
    let span =
        times.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - times.iter().cloned().fold(f64::INFINITY, f64::min);
    Scales { i1_span, energy_pa: 0.5 * mu * i1_span, time_s: if span > 0.0 { span } else { 1.0 } }
}

fn kinematics(mode: CouponMode, l: f64, a: f64) -> Matrix3<f64> {
    let d = match mode {
        CouponMode::Uniaxial => nalgebra::Vector3::new(l, a, a),
        CouponMode::Equibiaxial => nalgebra::Vector3::new(l, l, a),
        CouponMode::PureShear => nalgebra::Vector3::new(l, 1.0, a),
    };
    Matrix3::from_diagonal(&d)
}

fn incompressible_lateral(mode: CouponMode, l: f64) -> f64 {
    match mode {
        CouponMode::Uniaxial => l.powf(-0.5),
        CouponMode::Equibiaxial => l.powi(-2),
        CouponMode::PureShear => 1.0 / l,
    }
}

/// Lateral diagonal entries set by the lateral stretch, and the traction-free index.
fn lateral(mode: CouponMode) -> (&'static [usize], usize) {
    match mode {
        CouponMode::Uniaxial => (&[1, 2], 1),
        CouponMode::Equibiaxial | CouponMode::PureShear => (&[2], 2),
    }
}

/// A material law with some parameters free (fit variables, `ln` of positive ones) and the
/// rest fixed: the parameterization of `calibrate`.
#[derive(Clone, Debug, PartialEq)]
pub struct DirectLaw {
    /// The law.
    pub material: Material,
    /// All parameter values (the free ones are overwritten from the fit variables).
    pub values: Vec<f64>,
    /// Indices of the free parameters, in fit-variable order.
    pub free: Vec<usize>,
    /// Whether each free parameter is fitted as its logarithm.
    pub log: Vec<bool>,
    /// Bounds of the fit variables.
    pub lower: Vec<f64>,
    /// Bounds of the fit variables.
    pub upper: Vec<f64>,
}

impl DirectLaw {
    /// The parameter values at fit variables `z`.
    pub fn values_at(&self, z: &[f64]) -> Vec<f64> {
        let mut p = self.values.clone();
        for (k, &j) in self.free.iter().enumerate() {
            p[j] = if self.log[k] { z[k].exp() } else { z[k] };
        }
        p
    }

    /// Fit variables of the current values.
    pub fn z_of(&self, values: &[f64]) -> Vec<f64> {
        self.free.iter().zip(&self.log).map(|(&j, &l)| if l { values[j].ln() } else { values[j] }).collect()
    }

    /// The law, its parameter values at `z` and `∂p/∂z` (row `j` of parameter `j`).
    pub(crate) fn material_at(&self, z: &[f64]) -> (Material, Vec<f64>, Vec<Vec<f64>>) {
        let at = self.at(z);
        (at.material, at.p, at.dp)
    }

    fn at(&self, z: &[f64]) -> MaterialAt {
        let p = self.values_at(z);
        let mut dp = vec![vec![0.0; z.len()]; p.len()];
        for (k, &j) in self.free.iter().enumerate() {
            dp[j][k] = if self.log[k] { p[j] } else { 1.0 };
        }
        MaterialAt { material: self.material, p, dp }
    }
}

#[derive(Clone, Debug)]
enum Source {
    Spec(ModelSpec),
    Direct(DirectLaw, bool),
}

/// Coupon predictions (nominal stress, Pa) through the material laws.
#[derive(Clone, Debug)]
pub struct CouponResponse {
    source: Source,
    rows: Vec<Row>,
    starts: Vec<bool>,
}

impl CouponResponse {
    /// The model `spec` at the rows of a coupon experiment.
    ///
    /// # Errors
    /// A viscoelastic model on rows without `time_s` (the row is named).
    pub fn new(spec: ModelSpec, experiment: &Experiment) -> Result<Self, RowFailure> {
        if spec.part(|e| e == Extension::Viscoelastic).is_some()
            && let Some(i) = experiment.rows.iter().position(|r| r.time_s.is_none())
        {
            return Err(RowFailure { row: i, message: "the viscoelastic model needs time_s on every row".into() });
        }
        Ok(CouponResponse {
            source: Source::Spec(spec),
            rows: experiment.rows.clone(),
            starts: experiment.segment_starts(),
        })
    }

    /// A directly parameterized law at the rows of a coupon experiment.
    pub fn direct(law: DirectLaw, incompressible: bool, experiment: &Experiment) -> Self {
        CouponResponse {
            source: Source::Direct(law, incompressible),
            rows: experiment.rows.clone(),
            starts: experiment.segment_starts(),
        }
    }

    /// Elastic nominal stresses of a compound model and their z-derivatives: a law with a
    /// second-invariant part, `P = (1 − f)·P_law(E, ψ) + f·P_MR(C10 = 0, C01 = μ/2)` (exact for
    /// incompressible kinematics, where the nominal stress is linear in the strain energy), or
    /// the one law part (the baseline when there is none).
    fn compound_elastic(
        &self,
        s: &ModelSpec,
        z: &[f64],
        y: &mut [f64],
        jac: Option<&mut [f64]>,
    ) -> Result<(), RowFailure> {
        let (n, nz) = (self.rows.len(), z.len());
        let laws: Vec<(Extension, usize)> = s.parts().into_iter().filter(|&(e, _)| e.changes_law()).collect();
        let run = |view: ModelSpec, zv: &[f64], want: bool| -> Result<(Vec<f64>, Vec<f64>), RowFailure> {
            let (mut yv, mut jv) = (vec![0.0; n], vec![0.0; if want { n * zv.len() } else { 0 }]);
            self.elastic(&Source::Spec(view), zv, &mut yv, want.then_some(&mut jv[..]))?;
            Ok((yv, jv))
        };
        let want = jac.is_some();
        match laws.as_slice() {
            [(law, at), (Extension::MooneyRivlin, am)] => {
                let f = z[*am];
                let (view, zv) = s.view(*law, *at, z);
                let nv = zv.len();
                let (h, hj) = run(view, &zv, want)?;
                let (g, gj) = run(s.with(Some(Extension::MooneyRivlin)), &[z[0], 1.0], want)?;
                for i in 0..n {
                    y[i] = (1.0 - f) * h[i] + f * g[i];
                }
                if let Some(jac) = jac {
                    for i in 0..n {
                        let row = &mut jac[i * nz..(i + 1) * nz];
                        row.iter_mut().for_each(|v| *v = 0.0);
                        row[0] = (1.0 - f) * hj[i * nv] + f * gj[i * 2];
                        for c in 1..nv {
                            row[at + c - 1] = (1.0 - f) * hj[i * nv + c];
                        }
                        row[*am] = g[i] - h[i];
                    }
                }
            }
            _ => {
                let (view, zv) = match laws.first() {
                    Some(&(law, at)) => s.view(law, at, z),
                    None => (s.with(None), vec![z[0]]),
                };
                let nv = zv.len();
                let at = laws.first().map_or(1, |l| l.1);
                let (h, hj) = run(view, &zv, want)?;
                y.copy_from_slice(&h);
                if let Some(jac) = jac {
                    for i in 0..n {
                        let row = &mut jac[i * nz..(i + 1) * nz];
                        row.iter_mut().for_each(|v| *v = 0.0);
                        row[0] = hj[i * nv];
                        for c in 1..nv {
                            row[at + c - 1] = hj[i * nv + c];
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Elastic nominal stresses of `source` and their z-derivatives.
    fn elastic(
        &self,
        source: &Source,
        z: &[f64],
        y: &mut [f64],
        mut jac: Option<&mut [f64]>,
    ) -> Result<(), RowFailure> {
        let nz = z.len();
        let want = jac.is_some();
        let incompressible = match source {
            Source::Spec(s) => s.incompressible,
            Source::Direct(_, inc) => *inc,
        };
        let (at, spec) = match source {
            Source::Spec(s) => (s.material(z, 0.0), Some(s)),
            Source::Direct(d, _) => (d.at(z), None),
        };
        let extension = spec.and_then(|s| s.extension);
        // Derivatives at Gent's null come from a law with a tiny κ (error O(κ·(I₁ − 3))).
        let gent_aux = spec.and_then(|s| {
            let kappa_eps = 1e-5 / s.scales.i1_span;
            (want && extension == Some(Extension::Gent) && z[1] < kappa_eps).then(|| s.material(z, kappa_eps))
        });
        let base = Material { mullins: false, ..at.material };
        let n_base = base.n_params();
        let fail = |row: usize, e: &dyn std::fmt::Display| RowFailure { row, message: e.to_string() };
        let mullins_null = extension == Some(Extension::Mullins) && z[1] <= 0.0;
        let m_null = spec.map_or(1.0, |s| s.scales.energy_pa) * z.get(2).copied().unwrap_or(0.0).exp();
        // Compressible runs take lateral stretches from the material library's coupon solver,
        // one call per segment (the history restarts there).
        let laterals: Vec<f64> = if incompressible {
            self.rows.iter().map(|r| incompressible_lateral(r.mode.expect("coupon row"), r.x)).collect()
        } else {
            let mut out = Vec::with_capacity(self.rows.len());
            let mut i = 0;
            while i < self.rows.len() {
                let mut j = i + 1;
                while j < self.rows.len() && !self.starts[j] {
                    j += 1;
                }
                let mode = self.rows[i].mode.expect("coupon row");
                let stretches: Vec<f64> = self.rows[i..j].iter().map(|r| r.x).collect();
                let pts = coupon_curve(&at.material, &at.p, mode, &stretches, false).map_err(|e| fail(i, &e))?;
                out.extend(pts.iter().map(|q| q.lateral_stretch));
                i = j;
            }
            out
        };
        let mut w_max = 0.0_f64;
        let mut dw_max = vec![0.0; nz];
        let np = at.p.len();
        let mut dpm = [Matrix3::zeros(); crate::structure::MAX_PARAMS];
        let mut dem = [0.0; crate::structure::MAX_PARAMS];
        let mut dpb = vec![Matrix3::zeros(); n_base];
        let mut deb = vec![0.0; n_base];
        let mut dpz = vec![Matrix3::<f64>::zeros(); nz];
        for (i, r) in self.rows.iter().enumerate() {
            if self.starts[i] {
                w_max = 0.0;
                dw_max.iter_mut().for_each(|v| *v = 0.0);
            }
            let mode = r.mode.expect("coupon row");
            let f = kinematics(mode, r.x, laterals[i]);
            let (_, pk, tangent) =
                at.material.evaluate(&at.p, &f, w_max, want && !incompressible).map_err(|e| fail(i, &e))?;
            let (set, free) = lateral(mode);
            let w0 = base.energy(&at.p[..n_base], &f).map_err(|e| fail(i, &e))?;
            let nominal_of = |m: &Matrix3<f64>| {
                if incompressible { m[(0, 0)] - m[(free, free)] * f[(free, free)] / f[(0, 0)] } else { m[(0, 0)] }
            };
            y[i] = nominal_of(&pk);
            if let Some(jac) = jac.as_deref_mut() {
                at.material.sensitivity(&at.p, &f, w_max, &mut dpm[..np], &mut dem[..np]).map_err(|e| fail(i, &e))?;
                for (k, d) in dpz.iter_mut().enumerate() {
                    *d = Matrix3::zeros();
                    for (j, dpj) in dpm[..np].iter().enumerate() {
                        if at.dp[j][k] != 0.0 {
                            *d += dpj * at.dp[j][k];
                        }
                    }
                }
                if let Some(aux) = &gent_aux {
                    aux.material.sensitivity(&aux.p, &f, 0.0, &mut dpm[..3], &mut dem[..3]).map_err(|e| fail(i, &e))?;
                    dpz[1] = dpm[2] * aux.dp[2][1];
                }
                if at.material.mullins {
                    // P = η(W₀, W_max) P₀: the history variable moves with the base parameters.
                    let (q, m, beta) = (1.0 / at.p[n_base], at.p[n_base + 1], at.p[n_base + 2]);
                    if w0 < w_max {
                        let scale = m + beta * w_max;
                        let x = (w_max - w0) / scale;
                        let eta = 1.0 - q * (1.0 - erfc(x));
                        // ∂x/∂W_max = (m + β W₀)/(m + β W_max)².
                        let dx = (m + beta * w0) / (scale * scale);
                        let deta_dwmax = -q * 2.0 / std::f64::consts::PI.sqrt() * (-x * x).exp() * dx;
                        let p0 = pk / eta;
                        for (k, d) in dpz.iter_mut().enumerate() {
                            *d += p0 * (deta_dwmax * dw_max[k]);
                        }
                    }
                }
                if mullins_null && w0 < w_max {
                    // ∂P/∂(1/r) at 1/r = 0 is −erf(x) P₀ (P₀ = P there); m has no effect.
                    let x = (w_max - w0) / m_null;
                    dpz[1] = pk * -(1.0 - erfc(x));
                }
                let row = &mut jac[i * nz..(i + 1) * nz];
                if incompressible {
                    for k in 0..nz {
                        row[k] = nominal_of(&dpz[k]);
                    }
                } else {
                    // P_free(a(z), z) = 0 fixes the lateral stretch a: da/dz = −∂P_free/∂z / ∂P_free/∂a.
                    let t = tangent.expect("requested");
                    let slope: f64 = set.iter().map(|&d| t[(4 * free, 4 * d)]).sum();
                    let p11_a: f64 = set.iter().map(|&d| t[(0, 4 * d)]).sum();
                    for k in 0..nz {
                        row[k] = dpz[k][(0, 0)] - p11_a * dpz[k][(free, free)] / slope;
                    }
                }
                if w0 > w_max {
                    base.sensitivity(&at.p[..n_base], &f, 0.0, &mut dpb, &mut deb).map_err(|e| fail(i, &e))?;
                    for (k, d) in dw_max.iter_mut().enumerate() {
                        *d = (0..n_base).map(|j| deb[j] * at.dp[j][k]).sum();
                    }
                }
            }
            w_max = w_max.max(w0);
        }
        Ok(())
    }
}

impl Response for CouponResponse {
    fn n_rows(&self) -> usize {
        self.rows.len()
    }
    fn n_params(&self) -> usize {
        match &self.source {
            Source::Spec(s) => s.n_params(),
            Source::Direct(d, _) => d.free.len(),
        }
    }
    fn name(&self) -> String {
        match &self.source {
            Source::Spec(s) => s.name().to_string(),
            Source::Direct(d, _) => d.material.name().to_string(),
        }
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        match &self.source {
            Source::Spec(s) => spec_bounds(s),
            Source::Direct(d, _) => (d.lower.clone(), d.upper.clone()),
        }
    }
    fn spec(&self) -> Option<&ModelSpec> {
        match &self.source {
            Source::Spec(s) => Some(s),
            Source::Direct(..) => None,
        }
    }
    fn evaluate(&self, z: &[f64], y: &mut [f64], mut jac: Option<&mut [f64]>) -> Result<(), RowFailure> {
        match &self.source {
            Source::Spec(s) if s.second.is_some() => self.compound_elastic(s, z, y, jac.as_deref_mut())?,
            source => self.elastic(source, z, y, jac.as_deref_mut())?,
        }
        if let Source::Spec(s) = &self.source
            && let Some((_, at)) = s.part(|e| e == Extension::Viscoelastic)
        {
            prony(&self.rows, &self.starts, s.scales.time_s, z, at, y, jac);
        }
        Ok(())
    }
}

/// Bounds of the fit variables of `spec` (Gent's `κ` capped to keep the data in its domain).
pub fn spec_bounds(spec: &ModelSpec) -> (Vec<f64>, Vec<f64>) {
    let ps = spec.params();
    let lower = ps.iter().map(|p| p.lower).collect();
    let upper = ps
        .iter()
        .map(|p| {
            if p.name == "kappa" {
                spec.kappa_max()
            } else if p.upper.is_infinite() {
                1e9
            } else {
                p.upper
            }
        })
        .collect();
    (lower, upper)
}

/// One Prony term on the elastic nominal stress `Pₑ` (in `y` on entry):
/// `h_k = a_k h_{k−1} + b_k (Pₑ,k − Pₑ,k−1)`, `a = e^{−Δt/τ}`, `b = τ(1 − a)/Δt` (exact for
/// `Pₑ` linear in time between rows), `y = Pₑ + g h`; the memory is empty at each segment start.
/// `g` and `ln_tau` are the fit variables `at` and `at + 1`.
fn prony(
    rows: &[Row],
    starts: &[bool],
    time_scale_s: f64,
    z: &[f64],
    at: usize,
    y: &mut [f64],
    jac: Option<&mut [f64]>,
) {
    let nz = z.len();
    let (g, tau) = (z[at], time_scale_s * z[at + 1].exp());
    let pe = y.to_vec();
    let mut h = 0.0;
    let mut h_tau = 0.0; // ∂h/∂τ
    let mut dh = vec![0.0; nz]; // ∂h/∂z through Pₑ (only the base columns are nonzero)
    let mut jac = jac;
    let pe_jac: Option<Vec<f64>> = jac.as_deref().map(|j| j.to_vec());
    for i in 0..rows.len() {
        if starts[i] {
            h = 0.0;
            h_tau = 0.0;
            dh.iter_mut().for_each(|v| *v = 0.0);
        } else {
            let dt = (rows[i].time_s.unwrap_or(0.0) - rows[i - 1].time_s.unwrap_or(0.0)).max(0.0);
            let u = dt / tau;
            let a = (-u).exp();
            let one_minus_a = -(-u).exp_m1();
            let (b, a_tau, b_tau) = if dt > 0.0 {
                (one_minus_a / u, a * dt / (tau * tau), one_minus_a / dt - a / tau)
            } else {
                (1.0, 0.0, 0.0)
            };
            let dpe = pe[i] - pe[i - 1];
            h_tau = a_tau * h + a * h_tau + b_tau * dpe;
            h = a * h + b * dpe;
            if let Some(pj) = &pe_jac {
                for k in 0..nz {
                    dh[k] = a * dh[k] + b * (pj[i * nz + k] - pj[(i - 1) * nz + k]);
                }
            }
        }
        y[i] = pe[i] + g * h;
        if let Some(j) = jac.as_deref_mut() {
            let row = &mut j[i * nz..(i + 1) * nz];
            for k in 0..nz {
                row[k] += g * dh[k];
            }
            row[at] = h;
            row[at + 1] = g * tau * h_tau;
        }
    }
}

/// The response of `spec` at an experiment's rows: coupons through the material laws, bending
/// through `bending` (required for bending experiments).
///
/// # Errors
/// A row the model cannot use, or a bending experiment without a bending model.
pub fn response_for(
    spec: ModelSpec,
    experiment: &Experiment,
    bending: Option<&Arc<dyn BendingModel>>,
) -> Result<Arc<dyn Response>, RowFailure> {
    match experiment.kind {
        ExperimentKind::Coupon => Ok(Arc::new(CouponResponse::new(spec, experiment)?)),
        ExperimentKind::Bending => {
            let Some(model) = bending else {
                return Err(RowFailure { row: 0, message: "bending experiments need a bending model".into() });
            };
            Ok(Arc::new(super::bending::BendingResponse::new(spec, experiment, model.clone())?))
        }
    }
}

#[cfg(test)]
mod tests;
