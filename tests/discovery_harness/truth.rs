//! Truth models of the hidden-effect suite, written here independently of the library:
//! closed-form incompressible homogeneous stresses from the strain-energy derivatives, the
//! Ogden–Roxburgh softening with its running maximum, a Prony term integrated as an ODE
//! (RK4 on sub-steps), and the out-of-library effects (ripple, step change, cycle drift).

/// A coupon deformation mode.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Mode {
    Uniaxial,
    Equibiaxial,
    PureShear,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Uniaxial => "uniaxial",
            Mode::Equibiaxial => "equibiaxial",
            Mode::PureShear => "pure-shear",
        }
    }
}

/// One row of a design.
#[derive(Clone, Debug)]
pub struct Point {
    pub mode: Mode,
    pub stretch: f64,
    pub cycle: usize,
    pub unloading: bool,
    pub time_s: f64,
}

/// Principal stretches (λ₁ loaded, λ₂, λ₃ the traction-free one).
fn stretches(mode: Mode, l: f64) -> [f64; 3] {
    match mode {
        Mode::Uniaxial => [l, l.powf(-0.5), l.powf(-0.5)],
        Mode::Equibiaxial => [l, l, l.powi(-2)],
        Mode::PureShear => [l, 1.0, 1.0 / l],
    }
}

pub fn invariants(mode: Mode, l: f64) -> (f64, f64) {
    let [a, b, c] = stretches(mode, l);
    (a * a + b * b + c * c, a * a * b * b + b * b * c * c + c * c * a * a)
}

/// Nominal stress of an invariant law with `W₁`, `W₂` given as functions of `(I₁, I₂)`:
/// `P = 2(λ₁² − λ₃²)(W₁ + λ₂² W₂)/λ₁`.
fn invariant_stress(mode: Mode, l: f64, w: impl Fn(f64, f64) -> (f64, f64)) -> f64 {
    let [a, b, c] = stretches(mode, l);
    let (i1, i2) = invariants(mode, l);
    let (w1, w2) = w(i1, i2);
    2.0 * (a * a - c * c) * (w1 + b * b * w2) / a
}

/// The material truths (`GentMooneyRivlin`: Gent stiffening with a second-invariant term,
/// `W = Gent(μ_g, J_m) + C01 (I₂ − 3)`).
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Law {
    NeoHookean { mu: f64 },
    Gent { mu: f64, jm: f64 },
    Yeoh { c10: f64, c20: f64, c30: f64 },
    MooneyRivlin { c10: f64, c01: f64 },
    Ogden { mu1: f64, alpha: f64 },
    GentMooneyRivlin { mu_g: f64, jm: f64, c01: f64 },
}

pub fn stress(law: Law, mode: Mode, l: f64) -> f64 {
    match law {
        Law::NeoHookean { mu } => invariant_stress(mode, l, |_, _| (mu / 2.0, 0.0)),
        Law::Gent { mu, jm } => invariant_stress(mode, l, |i1, _| (0.5 * mu * jm / (jm - i1 + 3.0), 0.0)),
        Law::Yeoh { c10, c20, c30 } => invariant_stress(mode, l, |i1, _| {
            let x = i1 - 3.0;
            (c10 + 2.0 * c20 * x + 3.0 * c30 * x * x, 0.0)
        }),
        Law::MooneyRivlin { c10, c01 } => invariant_stress(mode, l, |_, _| (c10, c01)),
        Law::GentMooneyRivlin { mu_g, jm, c01 } => {
            invariant_stress(mode, l, |i1, _| (0.5 * mu_g * jm / (jm - i1 + 3.0), c01))
        }
        Law::Ogden { mu1, alpha } => {
            let [a, _, c] = stretches(mode, l);
            mu1 * (a.powf(alpha) - c.powf(alpha)) / a
        }
    }
}

/// Neo-Hookean strain energy `μ/2 (I₁ − 3)`.
pub fn nh_energy(mu: f64, mode: Mode, l: f64) -> f64 {
    0.5 * mu * (invariants(mode, l).0 - 3.0)
}

/// `erf` by its Taylor series (|x| < 3) and continued-fraction complement (beyond).
pub fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x < 3.0 {
        let (mut term, mut sum, mut n) = (x, x, 0.0);
        while term.abs() > 1e-17 * sum.abs() {
            n += 1.0;
            term *= -x * x / n;
            sum += term / (2.0 * n + 1.0);
        }
        return 2.0 / std::f64::consts::PI.sqrt() * sum;
    }
    // erfc(x) = e^{-x²}/√π · 1/(x + 1/2/(x + 1/(x + 3/2/(x + …))))
    let mut f = x;
    for k in (1..60).rev() {
        f = x + (k as f64 / 2.0) / f;
    }
    1.0 - (-x * x).exp() / (std::f64::consts::PI.sqrt() * f)
}

/// Ogden–Roxburgh softening on neo-Hookean (β = 0) along the rows' history (segments restart
/// at each change of mode).
pub fn mullins_stresses(mu: f64, r: f64, m: f64, points: &[Point]) -> Vec<f64> {
    let mut w_max = 0.0_f64;
    let mut last = None;
    points
        .iter()
        .map(|p| {
            if last != Some(p.mode) {
                w_max = 0.0;
                last = Some(p.mode);
            }
            let w0 = nh_energy(mu, p.mode, p.stretch);
            let eta = if w0 >= w_max { 1.0 } else { 1.0 - erf((w_max - w0) / m) / r };
            w_max = w_max.max(w0);
            eta * stress(Law::NeoHookean { mu }, p.mode, p.stretch)
        })
        .collect()
}

/// A Prony term `dh/dt = −h/τ + dPₑ/dt` (Pₑ linear in time between rows), RK4 with 40
/// sub-steps per interval; `P = Pₑ + g h`.
pub fn prony(elastic: &[f64], times: &[f64], g: f64, tau: f64) -> Vec<f64> {
    let mut h = 0.0;
    let mut out = vec![elastic[0]];
    for i in 1..elastic.len() {
        let dt = times[i] - times[i - 1];
        let rate = if dt > 0.0 { (elastic[i] - elastic[i - 1]) / dt } else { 0.0 };
        let steps = 40;
        let s = dt / steps as f64;
        for _ in 0..steps {
            let f = |h: f64| -h / tau + rate;
            let k1 = f(h);
            let k2 = f(h + 0.5 * s * k1);
            let k3 = f(h + 0.5 * s * k2);
            let k4 = f(h + s * k3);
            h += s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        if dt <= 0.0 {
            h += elastic[i] - elastic[i - 1];
        }
        out.push(elastic[i] + g * h);
    }
    out
}
