//! The hidden-effect harness: trials with a hidden effect set by its signal-to-noise ratio
//! after refitting the baseline, the pipeline run through the `anguilla` binary, and scores
//! recomputed from `anguilla predict` on the held-out rows (every 4th row, as CLI.md fixes).

#![allow(dead_code)]

pub mod bending;
pub mod truth;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::Command;
use truth::{Law, Mode, Point};

/// What a trial hides.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Hidden {
    /// Nothing (pure baseline plus noise).
    Nothing,
    /// A library effect, by its CLI.md name.
    Library(&'static str),
    /// An effect outside the library.
    Outside(&'static str),
    /// A library effect in actuator-bending data through the module finite elements.
    Bending(&'static str),
    /// Two library effects at once in coupon data, each at a detectable signal-to-noise ratio.
    Compound(&'static str, &'static str),
    /// Two library effects at once in actuator-bending data.
    BendingCompound(&'static str, &'static str),
}

impl Hidden {
    /// The library effect hidden (coupon or bending), if any.
    pub fn library(self) -> Option<&'static str> {
        match self {
            Hidden::Library(n) | Hidden::Bending(n) => Some(n),
            _ => None,
        }
    }

    /// The pair of effects hidden, if a compound.
    pub fn pair(self) -> Option<(&'static str, &'static str)> {
        match self {
            Hidden::Compound(a, b) | Hidden::BendingCompound(a, b) => Some((a, b)),
            _ => None,
        }
    }

    /// Whether the trial runs through the module finite elements.
    pub fn is_bending(self) -> bool {
        matches!(self, Hidden::Bending(_) | Hidden::BendingCompound(..))
    }
}

/// One trial.
#[derive(Clone, Debug)]
pub struct Trial {
    pub id: usize,
    pub seed: u64,
    pub hidden: Hidden,
    pub points: Vec<Point>,
    pub y_obs: Vec<f64>,
    pub sigma: f64,
    pub snr: f64,
    pub strength: f64,
    pub give_noise: bool,
    pub cyclic: bool,
    /// The hidden effect's main fit variable and its true value (for parameter recovery).
    pub truth_param: Option<(&'static str, f64)>,
    /// Bending trials: the pressure (Pa) of each row (`points` is empty, `y_obs` in rad).
    pub pressures_pa: Option<Vec<f64>>,
    /// SI value of one unit of the CSV's response column (1e3 for kPa, π/180 for degrees).
    pub unit_si: f64,
}

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let (u, v) = (uniform(rng), uniform(rng));
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// Three modes, four ascending sweeps of forty levels each (480 rows, 120 held out: enough for
/// the held-out RMSE of a correct model to stay below 1.15σ with high probability — its sampling
/// s.d. is about σ/√(2·120) ≈ 0.065σ).
pub fn static_design() -> Vec<Point> {
    let mut out = Vec::new();
    for (mode, lmax) in [(Mode::Uniaxial, 3.5), (Mode::Equibiaxial, 2.0), (Mode::PureShear, 3.0)] {
        for _ in 0..4 {
            for k in 1..=40 {
                out.push(Point {
                    mode,
                    stretch: 1.0 + (lmax - 1.0) * k as f64 / 40.0,
                    cycle: 0,
                    unloading: false,
                    time_s: 0.0,
                });
            }
        }
    }
    out
}

/// Uniaxial load–unload cycles with stepped maxima 1.75, 2.5, 3.25, 4.0 in steps of 0.03125
/// (480 rows, 120 held out); one row per second.
pub fn cyclic_design() -> Vec<Point> {
    let mut out = Vec::new();
    let mut t = 0.0;
    for (c, max) in [1.75, 2.5, 3.25, 4.0].into_iter().enumerate() {
        let n = ((max - 1.0) / 0.03125_f64).round() as usize;
        for k in 1..=n {
            t += 1.0;
            out.push(Point {
                mode: Mode::Uniaxial,
                stretch: 1.0 + 0.03125 * k as f64,
                cycle: c,
                unloading: false,
                time_s: t,
            });
        }
        for k in (0..n).rev() {
            t += 1.0;
            out.push(Point {
                mode: Mode::Uniaxial,
                stretch: 1.0 + 0.03125 * k as f64,
                cycle: c,
                unloading: true,
                time_s: t,
            });
        }
    }
    out
}

fn nh(points: &[Point], mu: f64) -> Vec<f64> {
    points.iter().map(|p| truth::stress(Law::NeoHookean { mu }, p.mode, p.stretch)).collect()
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// RMS of what is left after refitting the baseline (least squares in μ, closed form).
fn residual_rms(points: &[Point], y: &[f64]) -> f64 {
    let g = nh(points, 1.0);
    let mu = g.iter().zip(y).map(|(a, b)| a * b).sum::<f64>() / g.iter().map(|a| a * a).sum::<f64>();
    rms(&y.iter().zip(&g).map(|(y, g)| y - mu * g).collect::<Vec<_>>())
}

/// The noise-free truth with effect strength `s`.
fn truth_with(hidden: Hidden, points: &[Point], mu: f64, s: f64, shape: f64) -> Vec<f64> {
    let x_max = points.iter().map(|p| truth::invariants(p.mode, p.stretch).0 - 3.0).fold(0.0, f64::max);
    let law = |l: Law| points.iter().map(|p| truth::stress(l, p.mode, p.stretch)).collect::<Vec<_>>();
    match hidden {
        Hidden::Nothing => nh(points, mu),
        Hidden::Library("gent") => law(Law::Gent { mu, jm: 1.0 / s }),
        Hidden::Library("yeoh") => {
            let c10 = mu / 2.0;
            law(Law::Yeoh { c10, c20: -shape * s * c10 / x_max, c30: s * c10 / (x_max * x_max) })
        }
        Hidden::Library("ogden") => {
            let alpha = if shape > 0.5 { 2.0 + s } else { 2.0 - s };
            law(Law::Ogden { mu1: 2.0 * mu / alpha, alpha })
        }
        Hidden::Library("mooney_rivlin") => law(Law::MooneyRivlin { c10: (1.0 - s) * mu / 2.0, c01: s * mu / 2.0 }),
        Hidden::Library("mullins") => {
            let w_ref = points.iter().map(|p| truth::nh_energy(mu, p.mode, p.stretch)).fold(0.0, f64::max);
            truth::mullins_stresses(mu, 1.0 / s, w_ref * (-3.0 + 2.5 * shape).exp(), points)
        }
        Hidden::Library("viscoelastic") => {
            let times: Vec<f64> = points.iter().map(|p| p.time_s).collect();
            let span = times.last().unwrap() - times[0];
            truth::prony(&nh(points, mu), &times, s, span * (-3.0 + 2.0 * shape).exp())
        }
        Hidden::Outside("ripple") => {
            let base = nh(points, mu);
            let a = s * rms(&base);
            base.iter()
                .zip(points)
                .map(|(y, p)| y + a * (2.0 * std::f64::consts::PI * (p.stretch - 1.0) / 0.5 + 6.0 * shape).sin())
                .collect()
        }
        Hidden::Outside("step") => {
            let half = points.len() / 2 + (shape * 10.0) as usize;
            points
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    truth::stress(
                        Law::NeoHookean { mu: if i >= half { mu * (1.0 + s) } else { mu } },
                        p.mode,
                        p.stretch,
                    )
                })
                .collect()
        }
        Hidden::Outside("drift") => points
            .iter()
            .map(|p| {
                truth::stress(Law::NeoHookean { mu: mu * (1.0 - s * (1.0 + p.cycle as f64).ln()) }, p.mode, p.stretch)
            })
            .collect(),
        other => panic!("no truth for {other:?}"),
    }
}

fn strength_range(hidden: Hidden) -> (f64, f64) {
    match hidden {
        Hidden::Library("gent") => (1e-6, 0.095),
        Hidden::Library("yeoh") => (1e-5, 10.0),
        Hidden::Library("ogden") => (1e-5, 1.2),
        Hidden::Library("mooney_rivlin") => (1e-5, 0.9),
        Hidden::Library("mullins") => (1e-5, 0.95),
        Hidden::Library("viscoelastic") => (1e-5, 5.0),
        Hidden::Outside("ripple") => (1e-6, 0.5),
        Hidden::Outside("step") => (1e-6, 0.5),
        Hidden::Outside("drift") => (1e-6, 0.3),
        _ => (0.0, 0.0),
    }
}

/// Builds bending trial `id` from its seed: the module at a soft modulus within ±15% of the
/// paper's 0.22 MPa, the hidden effect at a size drawn from its range, and the noise level set
/// so the residual after refitting the baseline has a signal-to-noise ratio of 4–12.
fn make_bending_trial(id: usize, seed: u64, name: &'static str) -> Trial {
    use bending::{Effect, LEVELS_PA};
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let e_pa = 0.22e6 * ((2.0 * uniform(&mut rng) - 1.0) * 1.15f64.ln()).exp();
    let u = uniform(&mut rng);
    let (effect, truth_param) = match name {
        "deadband" => {
            let p0 = 2.5e3 + 2.0e3 * u;
            (Effect::Deadband { p0_pa: p0 }, ("p0_pa", p0))
        }
        "angle_bias" => {
            // A positive offset: a negative one on a near-linear curve is a threshold's
            // signature too (the reading at rest tells them apart, but only by one level).
            let offset = (1.0 + 2.0 * u).to_radians();
            (Effect::AngleBias { k: 1.0 + 0.1 * (uniform(&mut rng) - 0.5), offset_rad: offset }, ("offset_rad", offset))
        }
        "pressure_bias" => {
            let offset = 0.6e3 + 0.8e3 * u;
            (
                Effect::PressureBias { g: 1.0 + 0.1 * (uniform(&mut rng) - 0.5), offset_pa: offset },
                ("offset_pa", offset),
            )
        }
        "gent" => {
            let jm = 1.5 + 2.5 * u;
            (Effect::Gent { jm }, ("kappa", 1.0 / jm))
        }
        other => panic!("no bending truth for {other}"),
    };
    let levels = bending::truth(effect, e_pa, &LEVELS_PA);
    let snr_target = 4.0 + 8.0 * uniform(&mut rng);
    let residual = bending::baseline_residual_rms(&LEVELS_PA, &levels);
    let sigma = residual / snr_target;
    let (pressures, y_obs) = noisy_sweeps(&levels, sigma, &mut rng);
    Trial {
        id,
        seed,
        hidden: Hidden::Bending(name),
        points: Vec::new(),
        y_obs,
        sigma,
        snr: residual / sigma,
        strength: match effect {
            Effect::Deadband { p0_pa } => p0_pa,
            Effect::AngleBias { offset_rad, .. } => offset_rad,
            Effect::PressureBias { offset_pa, .. } => offset_pa,
            Effect::Gent { jm } => 1.0 / jm,
        },
        give_noise: id.is_multiple_of(3),
        cyclic: false,
        truth_param: Some(truth_param),
        pressures_pa: Some(pressures),
        unit_si: std::f64::consts::PI / 180.0,
    }
}

/// The bending sweeps of a trial: every pressure level `SWEEPS` times, each angle with Gaussian
/// noise of standard deviation `sigma` (draws in sweep order).
fn noisy_sweeps(levels: &[f64], sigma: f64, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    use bending::{LEVELS_PA, SWEEPS};
    let mut pressures = Vec::with_capacity(SWEEPS * LEVELS_PA.len());
    let mut y_obs = Vec::with_capacity(SWEEPS * LEVELS_PA.len());
    for _ in 0..SWEEPS {
        for (p, t) in LEVELS_PA.iter().zip(levels) {
            pressures.push(*p);
            y_obs.push(t + sigma * gauss(rng));
        }
    }
    (pressures, y_obs)
}

/// Builds a bending trial hiding a measurement effect (`deadband` or `angle_bias`) and Gent
/// stiffening at once: sizes drawn from the single trials' ranges, the noise set so that each
/// effect alone leaves a residual with a signal-to-noise ratio of at least 4–12 after refitting
/// the baseline.
fn make_bending_compound_trial(id: usize, seed: u64, a: &'static str, b: &'static str) -> Trial {
    use bending::{Effect, LEVELS_PA};
    assert_eq!(b, "gent", "bending compounds pair a measurement effect with gent");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let e_pa = 0.22e6 * ((2.0 * uniform(&mut rng) - 1.0) * 1.15f64.ln()).exp();
    let u = uniform(&mut rng);
    let effect = match a {
        "deadband" => Effect::Deadband { p0_pa: 2.5e3 + 2.0e3 * u },
        "angle_bias" => {
            Effect::AngleBias { k: 1.0 + 0.1 * (uniform(&mut rng) - 0.5), offset_rad: (1.0 + 2.0 * u).to_radians() }
        }
        other => panic!("no bending compound with {other}"),
    };
    let jm = 1.5 + 2.5 * uniform(&mut rng);
    let levels = bending::truth_with_gent(effect, jm, e_pa, &LEVELS_PA);
    let alone_a = bending::truth(effect, e_pa, &LEVELS_PA);
    let alone_b = bending::truth(Effect::Gent { jm }, e_pa, &LEVELS_PA);
    let snr_target = 4.0 + 8.0 * uniform(&mut rng);
    let weaker =
        bending::baseline_residual_rms(&LEVELS_PA, &alone_a).min(bending::baseline_residual_rms(&LEVELS_PA, &alone_b));
    let sigma = weaker / snr_target;
    let (pressures, y_obs) = noisy_sweeps(&levels, sigma, &mut rng);
    Trial {
        id,
        seed,
        hidden: Hidden::BendingCompound(a, b),
        points: Vec::new(),
        y_obs,
        sigma,
        snr: weaker / sigma,
        strength: 1.0 / jm,
        give_noise: id.is_multiple_of(3),
        cyclic: false,
        truth_param: Some(("kappa", 1.0 / jm)),
        pressures_pa: Some(pressures),
        unit_si: std::f64::consts::PI / 180.0,
    }
}

/// Builds a coupon trial hiding Gent stiffening and a second-invariant term at once on the
/// three-mode design: `W = Gent((1 − f)μ, J_m) + (fμ/2)(I₂ − 3)`, each effect's size set so
/// that it alone leaves a residual with a signal-to-noise ratio of 4–12 after refitting the
/// baseline.
fn make_compound_trial(id: usize, seed: u64, a: &'static str, b: &'static str) -> Trial {
    assert_eq!((a, b), ("gent", "mooney_rivlin"), "coupon compounds pair gent with mooney_rivlin");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points = static_design();
    let mu = 0.3e6 * ((2.0 * uniform(&mut rng) - 1.0) * 1.25f64.ln()).exp();
    let sigma = 0.01 * rms(&nh(&points, mu));
    let strength_for = |hidden: Hidden, target: f64| {
        let (lo, hi) = strength_range(hidden);
        let snr_of = |s: f64| residual_rms(&points, &truth_with(hidden, &points, mu, s, 0.5)) / sigma;
        let (mut x, mut y) = (lo.ln(), hi.ln());
        for _ in 0..60 {
            let c = 0.5 * (x + y);
            if snr_of(c.exp()) < target { x = c } else { y = c }
        }
        (0.5 * (x + y)).exp()
    };
    let snr_a = 4.0 + 8.0 * uniform(&mut rng);
    let snr_b = 4.0 + 8.0 * uniform(&mut rng);
    let kappa = strength_for(Hidden::Library("gent"), snr_a);
    let f = strength_for(Hidden::Library("mooney_rivlin"), snr_b);
    let law = Law::GentMooneyRivlin { mu_g: (1.0 - f) * mu, jm: 1.0 / kappa, c01: f * mu / 2.0 };
    let y: Vec<f64> = points.iter().map(|p| truth::stress(law, p.mode, p.stretch)).collect();
    let snr = residual_rms(&points, &y) / sigma;
    let y_obs: Vec<f64> = y.iter().map(|v| v + sigma * gauss(&mut rng)).collect();
    Trial {
        id,
        seed,
        hidden: Hidden::Compound(a, b),
        points,
        y_obs,
        sigma,
        snr,
        strength: kappa,
        give_noise: id.is_multiple_of(3),
        cyclic: false,
        truth_param: Some(("kappa", kappa)),
        pressures_pa: None,
        unit_si: 1e3,
    }
}

/// Builds trial `id` from its seed.
pub fn make_trial(id: usize, seed: u64, hidden: Hidden) -> Trial {
    match hidden {
        Hidden::Bending(name) => return make_bending_trial(id, seed, name),
        Hidden::Compound(a, b) => return make_compound_trial(id, seed, a, b),
        Hidden::BendingCompound(a, b) => return make_bending_compound_trial(id, seed, a, b),
        _ => {}
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cyclic = match hidden {
        Hidden::Library("mullins" | "viscoelastic") | Hidden::Outside("drift") => true,
        Hidden::Nothing => id % 2 == 1,
        _ => false,
    };
    let points = if cyclic { cyclic_design() } else { static_design() };
    let mu = 0.3e6 * ((2.0 * uniform(&mut rng) - 1.0) * 1.25f64.ln()).exp();
    let shape = uniform(&mut rng);
    let shape = if hidden == Hidden::Library("yeoh") { 0.2 + 0.4 * shape } else { shape };
    let base = nh(&points, mu);
    let sigma = 0.01 * rms(&base);
    let snr_target = 4.0 + 8.0 * uniform(&mut rng);
    let (mut strength, mut snr) = (0.0, 0.0);
    let y = if hidden == Hidden::Nothing {
        base
    } else {
        let (lo, hi) = strength_range(hidden);
        let snr_of = |s: f64| residual_rms(&points, &truth_with(hidden, &points, mu, s, shape)) / sigma;
        let (mut a, mut b) = (lo.ln(), hi.ln());
        if snr_of(hi) <= snr_target {
            a = b;
        }
        for _ in 0..60 {
            let c = 0.5 * (a + b);
            if snr_of(c.exp()) < snr_target { a = c } else { b = c }
        }
        strength = (0.5 * (a + b)).exp();
        snr = snr_of(strength);
        truth_with(hidden, &points, mu, strength, shape)
    };
    let y_obs: Vec<f64> = y.iter().map(|v| v + sigma * gauss(&mut rng)).collect();
    let truth_param = match hidden {
        Hidden::Library("gent") => Some(("kappa", strength)),
        Hidden::Library("yeoh") => Some(("c3", strength)),
        Hidden::Library("ogden") => Some(("alpha_minus_2", if shape > 0.5 { strength } else { -strength })),
        Hidden::Library("mooney_rivlin") => Some(("c01_fraction", strength)),
        Hidden::Library("mullins") => Some(("inv_r", strength)),
        Hidden::Library("viscoelastic") => Some(("g", strength)),
        _ => None,
    };
    Trial {
        id,
        seed,
        hidden,
        points,
        y_obs,
        sigma,
        snr,
        strength,
        give_noise: id.is_multiple_of(3),
        cyclic,
        truth_param,
        pressures_pa: None,
        unit_si: 1e3,
    }
}

/// The CSV of a trial (stress in kPa at full precision).
pub fn csv(trial: &Trial) -> String {
    let mut s = String::new();
    if let Some(pressures) = &trial.pressures_pa {
        s.push_str("pressure_kpa,angle_deg\n");
        for (p, y) in pressures.iter().zip(&trial.y_obs) {
            s.push_str(&format!("{},{}\n", p / 1e3, y.to_degrees()));
        }
    } else if trial.cyclic {
        s.push_str("mode,stretch,cycle,direction,time_s,nominal_stress_kpa\n");
        for (p, y) in trial.points.iter().zip(&trial.y_obs) {
            s.push_str(&format!(
                "{},{},{},{},{},{}\n",
                p.mode.name(),
                p.stretch,
                p.cycle,
                if p.unloading { "unload" } else { "load" },
                p.time_s,
                y / 1e3
            ));
        }
    } else {
        s.push_str("mode,stretch,nominal_stress_kpa\n");
        for (p, y) in trial.points.iter().zip(&trial.y_obs) {
            s.push_str(&format!("{},{},{}\n", p.mode.name(), p.stretch, y / 1e3));
        }
    }
    s
}

/// What the pipeline said, and what the harness measured through `predict`.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub verdict: String,
    pub cause: Vec<String>,
    pub reported_gain: f64,
    /// Held-out RMSE (Pa) of the extended model (the baseline when there is none).
    pub heldout_extended: f64,
    /// Held-out RMSE (Pa) of the baseline.
    pub heldout_baseline: f64,
    /// Each candidate: name, training RMSE as reported (kPa), held-out RMSE (Pa) via predict.
    pub candidates: Vec<(String, f64, f64)>,
    pub seconds: f64,
    /// The extended model's estimate and 95% interval of the trial's main parameter.
    pub estimate: Option<(f64, [f64; 2])>,
}

pub fn binary() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_anguilla"))
}

fn predicted(report: &Path, data: &Path, extra: &[&str], unit_si: f64) -> Vec<f64> {
    let out = Command::new(binary())
        .arg("predict")
        .arg("--report")
        .arg(report)
        .arg(data)
        .args(extra)
        .output()
        .expect("run predict");
    assert!(out.status.success(), "predict failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    text.lines().skip(1).map(|l| l.rsplit(',').next().unwrap().parse::<f64>().unwrap() * unit_si).collect()
}

fn heldout_rmse(trial: &Trial, pred: &[f64]) -> f64 {
    let idx: Vec<usize> = (0..trial.y_obs.len()).filter(|i| i % 4 == 3).collect();
    (idx.iter().map(|&i| (trial.y_obs[i] - pred[i]).powi(2)).sum::<f64>() / idx.len() as f64).sqrt()
}

/// σ of the suite: the RMS of the noise standard deviations over the held-out rows.
pub fn sigma_heldout(trial: &Trial) -> f64 {
    trial.sigma
}

/// Runs `discover` then `predict` on a trial in `dir`.
pub fn run_trial(trial: &Trial, dir: &Path) -> Outcome {
    let started = std::time::Instant::now();
    std::fs::create_dir_all(dir).unwrap();
    let data = dir.join("data.csv");
    std::fs::write(&data, csv(trial)).unwrap();
    let out_dir = dir.join("out");
    let mut cmd = Command::new(binary());
    cmd.arg("discover").arg(&data).arg("--out").arg(&out_dir).arg("--seed").arg(trial.seed.to_string());
    if trial.give_noise {
        cmd.arg("--noise-sd").arg(format!("{}", trial.sigma / trial.unit_si));
    }
    let out = cmd.output().expect("run discover");
    assert!(out.status.success(), "trial {}: discover failed: {}", trial.id, String::from_utf8_lossy(&out.stderr));
    let report_path = out_dir.join("report.json");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report_path).unwrap()).unwrap();
    let verdict = report["verdict"].as_str().unwrap().to_string();
    let cause: Vec<String> =
        report["cause"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    let ext = predicted(&report_path, &data, &[], trial.unit_si);
    let base = predicted(&report_path, &data, &["--baseline"], trial.unit_si);
    let candidates = report["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let name = c["name"].as_str().unwrap().to_string();
            let p = predicted(&report_path, &data, &["--candidate", &name], trial.unit_si);
            (name, c["rmse_train"].as_f64().unwrap(), heldout_rmse(trial, &p))
        })
        .collect();
    let estimate = trial.truth_param.and_then(|(name, _)| {
        let e = &report["extended"];
        let v = e["params"][name].as_f64()?;
        let ci = e["ci95"][name].as_array()?;
        Some((v, [ci[0].as_f64()?, ci[1].as_f64()?]))
    });
    Outcome {
        estimate,
        verdict,
        cause,
        reported_gain: report["gain"].as_f64().unwrap(),
        heldout_extended: heldout_rmse(trial, &ext),
        heldout_baseline: heldout_rmse(trial, &base),
        candidates,
        seconds: started.elapsed().as_secs_f64(),
    }
}

/// A pipeline's answer to a trial.
#[derive(Clone, Debug)]
pub struct Answer {
    pub verdict: String,
    pub cause: Vec<String>,
    /// Held-out RMSE (Pa) of the model the answer stands for.
    pub heldout: f64,
}

/// The suite's figures.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    pub library: usize,
    pub correct: usize,
    pub ambiguous_with_truth: usize,
    pub null: usize,
    pub null_false: usize,
    pub outside: usize,
    pub outside_unexplained: usize,
    pub outside_violations: usize,
    pub gain_ok: usize,
    pub gain_mismatch: usize,
    /// Bending trials among the library trials, and how many of them were named correctly.
    pub bending: usize,
    pub bending_correct: usize,
    /// Compound trials, how many were answered with both names (`explained` with exactly the
    /// two, or `ambiguous` with both among its names), and how many `explained` exactly.
    pub compound: usize,
    pub compound_both: usize,
    pub compound_exact: usize,
    /// Single-effect library trials answered with a second name.
    pub second_name: usize,
}

impl Summary {
    /// The acceptance criteria of issue 7.
    pub fn passes(&self) -> bool {
        self.library >= 40
            && self.correct * 10 >= self.library * 9
            && self.null >= 20
            && self.null_false <= 1
            && self.outside >= 10
            && self.outside_unexplained * 10 >= self.outside * 8
            && self.outside_violations == 0
            && self.correct > 0
            && self.gain_ok * 10 >= self.correct * 9
            && self.gain_mismatch == 0
            && self.second_name <= 1
    }

    /// Whether at least `tenths`/10 of the compound trials were answered with both names.
    pub fn compound_passes(&self, tenths: usize) -> bool {
        self.compound_both * 10 >= self.compound * tenths
    }

    pub fn line(&self, name: &str) -> String {
        format!(
            "{name}: correct {}/{} (bending {}/{}; ambiguous incl. truth {}; a second name on {}), compound with both names {}/{} (explained exactly {}), null false {}/{}, outside unexplained {}/{} (violations {}), held-out ≤ 1.15σ in {}/{} correct, gain mismatches {} → {}",
            self.correct,
            self.library,
            self.bending_correct,
            self.bending,
            self.ambiguous_with_truth,
            self.second_name,
            self.compound_both,
            self.compound,
            self.compound_exact,
            self.null_false,
            self.null,
            self.outside_unexplained,
            self.outside,
            self.outside_violations,
            self.gain_ok,
            self.correct,
            self.gain_mismatch,
            if self.passes() { "PASS" } else { "FAIL" }
        )
    }
}

/// Scores answers; `gains` holds (reported, harness-recomputed) gains for the real pipeline.
pub fn score(trials: &[Trial], answers: &[Answer], gains: Option<&[(f64, f64)]>) -> Summary {
    let mut s = Summary::default();
    for (k, (t, a)) in trials.iter().zip(answers).enumerate() {
        let sigma = sigma_heldout(t);
        match t.hidden {
            Hidden::Library(name) | Hidden::Bending(name) => {
                s.library += 1;
                if matches!(t.hidden, Hidden::Bending(_)) {
                    s.bending += 1;
                    s.bending_correct += usize::from(a.verdict == "explained" && a.cause == [name]);
                }
                if a.verdict == "explained" && a.cause == [name] {
                    s.correct += 1;
                    if a.heldout <= 1.15 * sigma {
                        s.gain_ok += 1;
                    }
                } else if a.verdict == "ambiguous" && a.cause.iter().any(|c| c == name) {
                    s.ambiguous_with_truth += 1;
                }
                if matches!(a.verdict.as_str(), "explained" | "ambiguous") && a.cause.len() > 1 {
                    s.second_name += 1;
                }
            }
            Hidden::Compound(x, y) | Hidden::BendingCompound(x, y) => {
                s.compound += 1;
                let has = |n: &str| a.cause.iter().any(|c| c == n);
                let exact = a.verdict == "explained" && a.cause.len() == 2 && has(x) && has(y);
                s.compound_exact += usize::from(exact);
                s.compound_both += usize::from(exact || (a.verdict == "ambiguous" && has(x) && has(y)));
            }
            Hidden::Nothing => {
                s.null += 1;
                if a.verdict != "none" {
                    s.null_false += 1;
                }
            }
            Hidden::Outside(_) => {
                s.outside += 1;
                if a.verdict == "unexplained" {
                    s.outside_unexplained += 1;
                }
                if matches!(a.verdict.as_str(), "explained" | "ambiguous") && a.heldout > 1.5 * sigma {
                    s.outside_violations += 1;
                }
            }
        }
        if let Some(g) = gains
            && a.verdict == "explained"
            && (g[k].0 - g[k].1).abs() > 0.01
        {
            s.gain_mismatch += 1;
        }
    }
    s
}

/// The compound trials: `coupon` coupon trials (Gent stiffening with a Mooney–Rivlin term on
/// three-mode data), then `bending` bending trials (a deadband with Gent stiffening, an angle
/// offset with Gent stiffening, alternating).
pub fn compound_plan(coupon: usize, bending: usize) -> Vec<Hidden> {
    let mut v = vec![Hidden::Compound("gent", "mooney_rivlin"); coupon];
    for k in 0..bending {
        v.push(if k % 2 == 0 {
            Hidden::BendingCompound("deadband", "gent")
        } else {
            Hidden::BendingCompound("angle_bias", "gent")
        });
    }
    v
}

/// The trial plan: 40 coupon library trials (seven or six per effect), 20 null, 10 outside,
/// then `bending` actuator-bending trials (cycling through deadband, angle_bias, gent).
pub fn plan(bending: usize) -> Vec<Hidden> {
    let mut v = Vec::new();

    for (name, count) in
        [("gent", 7), ("yeoh", 7), ("ogden", 7), ("mooney_rivlin", 6), ("mullins", 6), ("viscoelastic", 7)]
    {
        for _ in 0..count {
            v.push(Hidden::Library(name));
        }
    }
    v.extend(std::iter::repeat_n(Hidden::Nothing, 20));
    for (name, count) in [("ripple", 4), ("step", 3), ("drift", 3)] {
        for _ in 0..count {
            v.push(Hidden::Outside(name));
        }
    }
    // Last, so the coupon trials keep their ids (and seeds).
    // pressure_bias is left out: a sensor gain is the soft modulus again to first order.
    const BENDING: [&str; 3] = ["deadband", "angle_bias", "gent"];
    for k in 0..bending {
        v.push(Hidden::Bending(BENDING[k % BENDING.len()]));
    }
    v
}

/// Runs every trial on two worker threads (the long bending trials first); results in trial
/// order.
pub fn run_all(trials: &[Trial], root: &Path) -> Vec<Outcome> {
    let mut queue: Vec<usize> = (0..trials.len()).collect();
    queue.sort_by_key(|&k| !trials[k].hidden.is_bending());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(vec![None; trials.len()]);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let q = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    if q >= queue.len() {
                        break;
                    }
                    let k = queue[q];
                    let o = run_trial(&trials[k], &root.join(format!("trial_{k:03}")));
                    results.lock().unwrap()[k] = Some(o);
                }
            });
        }
    });
    results.into_inner().unwrap().into_iter().map(|o| o.expect("every trial ran")).collect()
}

/// The real pipeline's answers, and (reported, recomputed) gains.
pub fn real_answers(outcomes: &[Outcome]) -> (Vec<Answer>, Vec<(f64, f64)>) {
    let answers = outcomes
        .iter()
        .map(|o| Answer { verdict: o.verdict.clone(), cause: o.cause.clone(), heldout: o.heldout_extended })
        .collect();
    let gains = outcomes.iter().map(|o| (o.reported_gain, 1.0 - o.heldout_extended / o.heldout_baseline)).collect();
    (answers, gains)
}

/// Stand-in pipelines that guess from the same reports.
pub fn stand_in(outcomes: &[Outcome], which: &str) -> Vec<Answer> {
    outcomes
        .iter()
        .map(|o| match which {
            "always gent" => {
                let h = o.candidates.iter().find(|c| c.0 == "gent").map_or(o.heldout_baseline, |c| c.2);
                Answer { verdict: "explained".into(), cause: vec!["gent".into()], heldout: h }
            }
            "always none" => Answer { verdict: "none".into(), cause: vec![], heldout: o.heldout_baseline },
            "closest by RMSE" => {
                let best = o.candidates.iter().min_by(|a, b| a.1.total_cmp(&b.1));
                match best {
                    Some(c) => Answer { verdict: "explained".into(), cause: vec![c.0.clone()], heldout: c.2 },
                    None => Answer { verdict: "none".into(), cause: vec![], heldout: o.heldout_baseline },
                }
            }
            other => panic!("unknown stand-in {other}"),
        })
        .collect()
}

/// Prints one line per trial.
pub fn print_table(trials: &[Trial], outcomes: &[Outcome]) {
    for (t, o) in trials.iter().zip(outcomes) {
        eprintln!(
            "trial {:3} seed {:20} {:22} snr {:5.2} -> {:11} {:28} held-out {:.3}σ (baseline {:.2}σ) {:.1}s",
            t.id,
            t.seed,
            format!("{:?}", t.hidden),
            t.snr,
            o.verdict,
            o.cause.join(","),
            o.heldout_extended / t.sigma,
            o.heldout_baseline / t.sigma,
            o.seconds
        );
    }
}

/// Parameter recovery over the correctly explained library trials: the median relative error of
/// the main parameter and how often its 95% interval covers the truth.
pub fn recovery(trials: &[Trial], outcomes: &[Outcome]) -> (usize, f64, usize) {
    let mut errors = Vec::new();
    let mut covered = 0;
    for (t, o) in trials.iter().zip(outcomes) {
        let (Some(name), Some((_, truth)), Some((v, [lo, hi]))) = (t.hidden.library(), t.truth_param, o.estimate)
        else {
            continue;
        };
        if o.verdict != "explained" || o.cause != [name] {
            continue;
        }
        errors.push(((v - truth) / truth).abs());
        if lo <= truth && truth <= hi {
            covered += 1;
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = if errors.is_empty() { f64::NAN } else { errors[errors.len() / 2] };
    (errors.len(), median, covered)
}
