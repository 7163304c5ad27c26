//! Actuator-bending truth of the hidden-effect suite: the module finite elements (the library's
//! `simulate_bending` on the coarsest mesh, push–pull) at hidden parameters, with the hidden
//! effect written here independently of the library's extension code — a pressure threshold
//! `p_eff = s ln(1 + e^{(p − p₀)/s})`, `s = p₀/8`; an angle gain and offset `θ_obs = kθ + θ₀`;
//! a pressure-sensor gain and offset `p_obs = g p + p_b`; or Gent strain stiffening of the soft
//! material (the library's law inside the finite elements, as the physics of the module).

use anguilla::models::eel::{BendingOptions, simulate_bending};
use anguilla::models::structure::Material;

/// Pressure levels (Pa) of one sweep: five (each a finite-element solve per model evaluation),
/// so the held-out rows (every 4th) rotate through them; the reading at rest (0 kPa) is what
/// tells an angle offset from a pressure threshold (whose effect elsewhere is a near-constant
/// angle deficit on a near-linear curve).
pub const LEVELS_PA: [f64; 5] = [0.0, 2.5e3, 5e3, 7.5e3, 10e3];

/// Repeated sweeps per trial (240 rows, 60 held out: the held-out RMSE of a correct model
/// stays below 1.15σ with high probability).
pub const SWEEPS: usize = 48;

/// The soft material's Poisson ratio (the pipeline's default).
pub const NU: f64 = 0.499;

/// A hidden bending effect with its size.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Effect {
    Deadband { p0_pa: f64 },
    AngleBias { k: f64, offset_rad: f64 },
    PressureBias { g: f64, offset_pa: f64 },
    Gent { jm: f64 },
}

fn softplus(u: f64) -> f64 {
    if u > 40.0 { u } else { (1.0 + u.exp()).ln() }
}

/// Module angles (rad) at `pressures_pa` (any order) for the soft material `(material, params)`.
pub fn fem_angles(material: Material, params: &[f64], pressures_pa: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..pressures_pa.len()).collect();
    order.sort_by(|&a, &b| pressures_pa[a].total_cmp(&pressures_pa[b]));
    let options = BendingOptions {
        pressures_pa: order.iter().map(|&i| pressures_pa[i]).collect(),
        soft: (material, params.to_vec()),
        refine: 0,
        ..BendingOptions::default()
    };
    let result = simulate_bending(&options).expect("the module carries the truth's pressures");
    let mut out = vec![0.0; pressures_pa.len()];
    for (k, &i) in order.iter().enumerate() {
        out[i] = result.points[k].angle_rad;
    }
    out
}

/// The noise-free measured angle (rad) at each of `levels_pa` of a module with soft modulus
/// `e_pa` and the hidden `effect`.
pub fn truth(effect: Effect, e_pa: f64, levels_pa: &[f64]) -> Vec<f64> {
    let nh = Material::NEO_HOOKEAN;
    match effect {
        Effect::Deadband { p0_pa } => {
            let s = p0_pa / 8.0;
            let p_eff: Vec<f64> = levels_pa.iter().map(|&p| s * softplus((p - p0_pa) / s)).collect();
            fem_angles(nh, &[e_pa, NU], &p_eff)
        }
        Effect::AngleBias { k, offset_rad } => {
            fem_angles(nh, &[e_pa, NU], levels_pa).into_iter().map(|t| k * t + offset_rad).collect()
        }
        Effect::PressureBias { g, offset_pa } => {
            let p: Vec<f64> = levels_pa.iter().map(|&q| (q - offset_pa) / g).collect();
            fem_angles(nh, &[e_pa, NU], &p)
        }
        Effect::Gent { jm } => {
            let (gent, p) = Material::from_params("gent", &[("E", e_pa), ("nu", NU), ("Jm", jm)]).unwrap();
            fem_angles(gent, &p, levels_pa)
        }
    }
}

/// The noise-free measured angle (rad) of a module whose soft material stiffens (Gent, `jm`)
/// and that carries a measurement effect too (a threshold or an angle gain and offset).
pub fn truth_with_gent(effect: Effect, jm: f64, e_pa: f64, levels_pa: &[f64]) -> Vec<f64> {
    let (gent, p) = Material::from_params("gent", &[("E", e_pa), ("nu", NU), ("Jm", jm)]).unwrap();
    match effect {
        Effect::Deadband { p0_pa } => {
            let s = p0_pa / 8.0;
            let p_eff: Vec<f64> = levels_pa.iter().map(|&q| s * softplus((q - p0_pa) / s)).collect();
            fem_angles(gent, &p, &p_eff)
        }
        Effect::AngleBias { k, offset_rad } => {
            fem_angles(gent, &p, levels_pa).into_iter().map(|t| k * t + offset_rad).collect()
        }
        other => panic!("no compound bending truth for {other:?}"),
    }
}

/// RMS of what is left after refitting the baseline's soft modulus to `y` (rad) at `levels_pa`
/// (equal weights), through the library's calibration on the finite elements (a measurement of
/// the trial's signal, not part of its truth).
pub fn baseline_residual_rms(levels_pa: &[f64], y: &[f64]) -> f64 {
    use anguilla::models::assimilation::{BendingModel, CalibrateOptions, FemBending, calibrate_with, read_experiment};
    let mut text = String::from("pressure_pa,angle_rad\n");
    for (p, t) in levels_pa.iter().zip(y) {
        text.push_str(&format!("{p},{t}\n"));
    }
    let e = read_experiment("truth.csv", &text).unwrap();
    let model: std::sync::Arc<dyn BendingModel> = std::sync::Arc::new(FemBending::new(Default::default()).unwrap());
    let options = CalibrateOptions { fix: vec![("nu".into(), NU)], ..CalibrateOptions::default() };
    calibrate_with(&e, &options, Some(&model)).expect("baseline refit").rmse
}
