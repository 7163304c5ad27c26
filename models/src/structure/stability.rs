//! Steering Newton's method to a *stable* equilibrium of an energy: one where the tangent
//! stiffness has no negative eigenvalue.
//!
//! Why: Newton's method converges to any root of the residual, and past a bifurcation the
//! load path it continues is an unstable one (a saddle of the energy). On the module's level-2
//! mesh the vacuum chamber's skin buckles at ≈ 18.3 kPa; above it the unbuckled states that
//! Newton finds are saddles, and the steps beside them wander because their tangent is
//! indefinite. Three pieces fix that, all read off factorizations the solver already makes:
//! - the tangent's *inertia* (Sylvester's law on its `LBLᵀ` factor) says whether a state is
//!   stable, at the cost of the factorization Newton needs anyway;
//! - at a converged saddle, inverse iteration with the tangent shifted positive definite
//!   (`K + σI`, `σ` doubled until the inertia shows it definite) finds the direction of
//!   negative curvature (the buckling mode) `v`, and a line search on the energy's slope
//!   (residuals only) moves the state down the second-order path `y + t v + t² w` to the
//!   energy's minimum along it (`w` keeps the volume to second order; see
//!   [`descend_along`]);
//! - from there, while the tangent is indefinite, steps are taken with `K + σI`, which descend
//!   the energy instead of leading back to the saddle (a modified Newton method, as in
//!   trust-region and Levenberg–Marquardt energy minimization).

use super::newton::dot;
use anguilla_graph::{Inertia, NonlinearSystem};

/// Most doublings of the shift before giving up on making the tangent positive definite.
const MAX_SHIFT_DOUBLINGS: usize = 60;

/// Inverse iterations for the direction of negative curvature. Their contraction is
/// `(λ₁ + σ)/(λ₂ + σ)` with `σ ≤ 2|λ₁|`, below one half when the next eigenvalue is as far from
/// zero as the lowest.
const INVERSE_ITERATIONS: usize = 20;

/// The first trial distance along the mode, as a fraction of the state's largest entry.
const FIRST_DISTANCE: f64 = 1e-3;

/// Most doublings of the distance along the mode before the energy's slope turns.
const MAX_DISTANCE_DOUBLINGS: usize = 40;

/// Regula falsi steps on the slope once the minimum along the mode is bracketed.
const SLOPE_REFINEMENTS: usize = 8;

/// Whether an inertia shows a positive definite matrix.
pub(super) fn definite(inertia: Inertia) -> bool {
    inertia.negative == 0 && inertia.zero == 0
}

/// Factorizes `∂R/∂y + σI` at `y` for the next solves, with `σ` doubled from `start` until the
/// factor's inertia shows it positive definite, and returns `σ` and the factorizations made.
///
/// # Errors
/// A message when the system offers no shifted factorization or inertia, or no shift up to
/// `start·2⁶⁰` makes the tangent definite.
pub(super) fn shift_until_definite(
    system: &mut dyn NonlinearSystem,
    y: &[f64],
    start: f64,
) -> Result<(f64, usize), String> {
    let mut shift = if start.is_finite() && start > 0.0 { start } else { 1.0 };
    for attempt in 1..=MAX_SHIFT_DOUBLINGS {
        match system.factor_jacobian_shifted(y, shift) {
            Ok(()) => match system.inertia() {
                Some(inertia) if definite(inertia) => return Ok((shift, attempt)),
                Some(_) => {}
                None => return Err("the linear solver does not report the inertia of its factor".into()),
            },
            // Exactly at an eigenvalue the shifted matrix is singular: shift further.
            Err(anguilla_graph::JacobianError::Linear(anguilla_graph::LinearError::Singular(_))) => {}
            Err(e) => return Err(format!("factorizing the shifted tangent: {e}")),
        }
        shift *= 2.0;
    }
    Err(format!("no shift up to {shift:.3e} makes the tangent positive definite"))
}

/// A deterministic start for inverse iteration with no special structure.
fn start_vector(n: usize) -> Vec<f64> {
    (0..n).map(|k| (0.754_877_666 * k as f64 + 0.3).sin() + 0.5 * (2.097 * k as f64).cos()).collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The point `y + t v + t² w` of the departure path.
fn path_point(y: &[f64], v: &[f64], w: &[f64], t: f64, at: &mut [f64]) {
    for k in 0..y.len() {
        at[k] = y[k] + t * v[k] + t * t * w[k];
    }
}

/// The energy's slope `dΠ/dt = R(c(t))·c'(t)` along the path `c(t) = y + t v + t² w`, or
/// `None` where the residual cannot be evaluated.
fn slope_at(
    system: &mut dyn NonlinearSystem,
    (y, v, w): (&[f64], &[f64], &[f64]),
    t: f64,
    at: &mut [f64],
    r: &mut [f64],
) -> Option<f64> {
    path_point(y, v, w, t, at);
    match system.residual(at, r) {
        Ok(()) if r.iter().all(|x| x.is_finite()) => {
            Some(r.iter().zip(v.iter().zip(w)).map(|(r, (v, w))| r * (v + 2.0 * t * w)).sum())
        }
        _ => None,
    }
}

/// The size of the tangent's eigenvalues nearest zero, `|v·K⁻¹v| / ‖K⁻¹v‖²` for a fixed `v`
/// with the current factorization: where to start doubling the shift.
///
/// # Errors
/// A message when the solve fails.
pub(super) fn smallest_scale(system: &mut dyn NonlinearSystem, n: usize) -> Result<f64, String> {
    let v = start_vector(n);
    let mut w = v.clone();
    system.solve(&mut w).map_err(|e| format!("estimating the smallest eigenvalues: {e}"))?;
    Ok(dot(&v, &w).abs() / dot(&w, &w))
}

/// Inverse iteration with the current (positive definite, shifted) factorization from a fixed
/// start: the eigenvector of the tangent's lowest eigenvalue, scaled to a largest entry of one,
/// with the tangent's curvature `vᵀKv/vᵀv` along it measured by a central residual difference
/// at `y` (independent of the shift). `None` when the curvature is not negative.
///
/// # Errors
/// A message when a solve fails.
pub(super) fn negative_curvature_direction(
    system: &mut dyn NonlinearSystem,
    y: &[f64],
) -> Result<Option<(Vec<f64>, f64)>, String> {
    let n = y.len();
    let mut v = start_vector(n);
    for _ in 0..INVERSE_ITERATIONS {
        system.solve(&mut v).map_err(|e| format!("inverse iteration: {e}"))?;
        let scale = max_abs(&v);
        if !(scale.is_finite() && scale > 0.0) {
            return Err("inverse iteration: the iterate vanished or overflowed".into());
        }
        v.iter_mut().for_each(|x| *x /= scale);
    }
    let (mut at, mut r) = (vec![0.0; n], vec![0.0; n]);
    let zero = vec![0.0; n];
    let mut h = 1e-7 * max_abs(y).max(1e-3);
    for _ in 0..10 {
        let line = (y, v.as_slice(), zero.as_slice());
        if let (Some(plus), Some(minus)) =
            (slope_at(system, line, h, &mut at, &mut r), slope_at(system, line, -h, &mut at, &mut r))
        {
            let curvature = (plus - minus) / (2.0 * h) / dot(&v, &v);
            return Ok((curvature < 0.0).then_some((v, curvature)));
        }
        h *= 0.1;
    }
    Err("the residual cannot be evaluated beside the state to measure its curvature".into())
}

/// The second-order correction `w` of the departure path `y + t v + t² w` (Koiter's
/// second-order field): `K w = −½ D²R[v, v]`, the residual's second derivative along `v` taken
/// by a central difference, solved with the current positive definite (shifted) factor, its
/// component along `v` removed. Why: a buckling mode that rotates material changes `det F` at
/// second order, and the volumetric stiffness (`λ/μ ≈ 500`) makes the energy along the straight
/// line `y + t v` rise at fourth order almost at once; along the corrected path the volume is
/// kept to second order and the energy falls to the buckle's amplitude. Zero when the residual
/// cannot be evaluated beside `y` or the solve fails.
fn second_order_field(system: &mut dyn NonlinearSystem, y: &[f64], v: &[f64]) -> Vec<f64> {
    let n = y.len();
    let (mut at, mut r_plus, mut r_minus, mut r0) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let h = 1e-3 * max_abs(y).max(1e-3);
    let mut eval = |t: f64, r: &mut [f64]| {
        for k in 0..n {
            at[k] = y[k] + t * v[k];
        }
        system.residual(&at, r).is_ok() && r.iter().all(|x| x.is_finite())
    };
    if !(eval(h, &mut r_plus) && eval(-h, &mut r_minus) && eval(0.0, &mut r0)) {
        return vec![0.0; n];
    }
    let mut w: Vec<f64> = (0..n).map(|k| -0.5 * (r_plus[k] + r_minus[k] - 2.0 * r0[k]) / (h * h)).collect();
    if system.solve(&mut w).is_err() || !w.iter().all(|x| x.is_finite()) {
        return vec![0.0; n];
    }
    let along = dot(&w, v) / dot(v, v);
    w.iter_mut().zip(v).for_each(|(w, v)| *w -= along * v);
    w
}

/// Moves `y` along the departure path `c(t) = y ± t v + t² w` (`w` from
/// [`second_order_field`], with the current positive definite factor; the sign where the
/// energy falls faster) to the energy's minimum along it, located from the slope
/// `R(c(t))·c'(t)`: the distance is doubled from [`FIRST_DISTANCE`] of `‖y‖∞` until the slope
/// turns (or the state can no longer be evaluated), then refined by regula falsi. Returns the
/// signed distance `t` moved (in units of `v`'s largest entry, which is one).
pub(super) fn descend_along(system: &mut dyn NonlinearSystem, y: &mut [f64], v: &[f64]) -> f64 {
    let n = y.len();
    let w = second_order_field(system, y, v);
    let (mut at, mut r) = (vec![0.0; n], vec![0.0; n]);
    let first = FIRST_DISTANCE * if max_abs(y) > 0.0 { max_abs(y) } else { 1.0 };
    let path = (&*y, v, w.as_slice());
    // The energy falls along +t where the slope is negative, along −t where it is positive.
    let plus = slope_at(system, path, first, &mut at, &mut r).unwrap_or(f64::INFINITY);
    let minus = slope_at(system, path, -first, &mut at, &mut r).unwrap_or(f64::NEG_INFINITY);
    let sign = if -plus >= minus { 1.0 } else { -1.0 };
    let mut slope = |t: f64| slope_at(system, path, sign * t, &mut at, &mut r).map(|s| sign * s);
    let mut lo = (0.0, -1.0); // (distance, slope along the chosen side); negative: still falling
    let mut hi = None;
    let mut t = first;
    for _ in 0..MAX_DISTANCE_DOUBLINGS {
        match slope(t) {
            Some(s) if s < 0.0 => lo = (t, s),
            Some(s) => {
                hi = Some((t, s, true));
                break;
            }
            None => {
                hi = Some((t, 0.0, false));
                break;
            }
        }
        t *= 2.0;
    }
    if let Some(mut hi) = hi {
        for _ in 0..SLOPE_REFINEMENTS {
            let ((t_lo, s_lo), (t_hi, s_hi, evaluable)) = (lo, hi);
            let t =
                if evaluable && t_lo > 0.0 { t_lo + (t_hi - t_lo) * s_lo / (s_lo - s_hi) } else { 0.5 * (t_lo + t_hi) };
            match slope(t) {
                Some(s) if s < 0.0 => lo = (t, s),
                Some(s) => hi = (t, s, true),
                None => hi = (t, 0.0, false),
            }
        }
    }
    // Otherwise the energy fell as far as the doublings went: stop at the last distance tried.
    let moved = sign * lo.0;
    path_point(path.0, v, &w, moved, &mut at);
    y.copy_from_slice(&at);
    moved
}
