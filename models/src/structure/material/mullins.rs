//! Ogden–Roxburgh pseudo-elastic softening (Mullins effect) on a base law:
//! `W = η W₀ + φ(η)`, `η = 1 − (1/r) erf((W_max − W₀)/(m + β W_max))`, where `W₀` is the base
//! law's energy density and `W_max` its largest value over the load history (the history
//! variable). Stationarity in `η` gives `P = η P₀` and `∂P/∂F = η A₀ + η′ P₀ ⊗ P₀`.
//! On the primary loading path (`W₀ ≥ W_max`) `η = 1` and the law is its base.
//!
//! `φ(η) = ∫_η^1 W₀(s) ds = (1 − η) W_max − (m + β W_max)/(r√π) (1 − e^{−x²})` with
//! `x = (W_max − W₀)/(m + β W_max)`, so the energy is continuous with the base law.

use super::erf::{erf, erf_prime};
use std::f64::consts::PI;

pub(crate) const KEYS: &[&str] = &["r", "m", "beta"];

fn argument(mp: &[f64], w0: f64, w_hist: f64) -> (f64, f64, f64) {
    let w_max = w_hist.max(w0);
    let scale = mp[1] + mp[2] * w_max;
    ((w_max - w0) / scale, scale, w_max)
}

/// `(η, ∂η/∂W₀)`; on the primary path both the value and the slope are those of `η ≡ 1`.
pub(crate) fn softening(mp: &[f64], w0: f64, w_hist: f64) -> (f64, f64) {
    if w0 >= w_hist {
        return (1.0, 0.0);
    }
    let (x, scale, _) = argument(mp, w0, w_hist);
    (1.0 - erf(x) / mp[0], erf_prime(x) / (mp[0] * scale))
}

/// The pseudo-energy `η W₀ + φ(η)`.
pub(crate) fn energy(mp: &[f64], w0: f64, w_hist: f64) -> f64 {
    if w0 >= w_hist {
        return w0;
    }
    let (x, scale, w_max) = argument(mp, w0, w_hist);
    let eta = 1.0 - erf(x) / mp[0];
    eta * w0 + (1.0 - eta) * w_max - scale / (mp[0] * PI.sqrt()) * (1.0 - (-x * x).exp())
}

/// `(∂η/∂(r, m, β), ∂W/∂(r, m, β))` at fixed `W₀` and history.
pub(crate) fn parameter_sensitivity(mp: &[f64], w0: f64, w_hist: f64) -> ([f64; 3], [f64; 3]) {
    if w0 >= w_hist {
        return ([0.0; 3], [0.0; 3]);
    }
    let (x, scale, w_max) = argument(mp, w0, w_hist);
    let r = mp[0];
    let e = erf(x);
    let ep = erf_prime(x);
    // ∂x/∂m = −x/scale, ∂x/∂β = −x·W_max/scale.
    let dx = [0.0, -x / scale, -x * w_max / scale];
    let dscale = [0.0, 1.0, w_max];
    let mut deta = [0.0; 3];
    let mut dw = [0.0; 3];
    let g = 1.0 - (-x * x).exp();
    for q in 0..3 {
        deta[q] = if q == 0 { e / (r * r) } else { -ep * dx[q] / r };
        // W = η W0 + (1 − η) W_max − scale/(r√π)·g(x); ∂W/∂η = W0 − W_max + ... cancels by
        // stationarity only for the total, so differentiate term by term.
        let dg = 2.0 * x * (-x * x).exp() * dx[q];
        let d_last = if q == 0 {
            -scale * g / PI.sqrt() * (-1.0 / (r * r))
        } else {
            -(dscale[q] * g + scale * dg) / (r * PI.sqrt())
        };
        dw[q] = deta[q] * (w0 - w_max) + d_last;
    }
    (deta, dw)
}
