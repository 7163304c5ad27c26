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
//!   negative curvature (the buckling mode), and a line search on the energy's slope along it,
//!   `dΠ/dt = R(y + t v)·v` (residuals only), moves the state down to the energy's minimum along
//!   the mode;
//! - from there, while the tangent is indefinite, steps are taken with `K + σI`, which descend
//!   the energy instead of leading back to the saddle (a modified Newton method, as in
//!   trust-region and Levenberg–Marquardt energy minimization).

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

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The residual's slope along `v` at `y + t v` (the energy's `dΠ/dt`), or `None` where the
/// residual cannot be evaluated.
fn slope_at(
    system: &mut dyn NonlinearSystem,
    y: &[f64],
    v: &[f64],
    t: f64,
    at: &mut [f64],
    r: &mut [f64],
) -> Option<f64> {
    for k in 0..y.len() {
        at[k] = y[k] + t * v[k];
    }
    match system.residual(at, r) {
        Ok(()) if r.iter().all(|x| x.is_finite()) => Some(dot(r, v)),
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
    let mut h = 1e-7 * max_abs(y).max(1e-3);
    for _ in 0..10 {
        if let (Some(plus), Some(minus)) =
            (slope_at(system, y, &v, h, &mut at, &mut r), slope_at(system, y, &v, -h, &mut at, &mut r))
        {
            let curvature = (plus - minus) / (2.0 * h) / dot(&v, &v);
            return Ok((curvature < 0.0).then_some((v, curvature)));
        }
        h *= 0.1;
    }
    Err("the residual cannot be evaluated beside the state to measure its curvature".into())
}

/// Moves `y` along `±v` (the side where the energy falls faster) to the energy's minimum
/// along the line, located from the residual's slope `R(y + t v)·v`: the distance is doubled
/// from [`FIRST_DISTANCE`] of `‖y‖∞` until the slope turns (or the state can no longer be
/// evaluated), then refined by regula falsi. Returns the signed distance moved (in units of
/// `v`'s largest entry, which is one).
pub(super) fn descend_along(system: &mut dyn NonlinearSystem, y: &mut [f64], v: &[f64]) -> f64 {
    let n = y.len();
    let (mut at, mut r) = (vec![0.0; n], vec![0.0; n]);
    let first = FIRST_DISTANCE * if max_abs(y) > 0.0 { max_abs(y) } else { 1.0 };
    // The energy falls along +v where the slope is negative, along −v where it is positive.
    let plus = slope_at(system, y, v, first, &mut at, &mut r).unwrap_or(f64::INFINITY);
    let minus = slope_at(system, y, v, -first, &mut at, &mut r).unwrap_or(f64::NEG_INFINITY);
    let sign = if -plus >= minus { 1.0 } else { -1.0 };
    let mut lo = (0.0, -1.0); // (distance, slope along sign·v); negative: the energy still falls
    let mut hi = None;
    let mut t = first;
    for _ in 0..MAX_DISTANCE_DOUBLINGS {
        match slope_at(system, y, v, sign * t, &mut at, &mut r).map(|s| sign * s) {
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
    let Some(mut hi) = hi else {
        // The energy falls as far as the doublings went: stop at the last distance tried.
        axpy(y, sign * lo.0, v);
        return sign * lo.0;
    };
    for _ in 0..SLOPE_REFINEMENTS {
        let (t_lo, s_lo) = lo;
        let (t_hi, s_hi, evaluable) = hi;
        let t = if evaluable && lo.0 > 0.0 { t_lo + (t_hi - t_lo) * s_lo / (s_lo - s_hi) } else { 0.5 * (t_lo + t_hi) };
        match slope_at(system, y, v, sign * t, &mut at, &mut r).map(|s| sign * s) {
            Some(s) if s < 0.0 => lo = (t, s),
            Some(s) => hi = (t, s, true),
            None => hi = (t, 0.0, false),
        }
    }
    axpy(y, sign * lo.0, v);
    sign * lo.0
}

fn axpy(y: &mut [f64], a: f64, v: &[f64]) {
    y.iter_mut().zip(v).for_each(|(y, v)| *y += a * v);
}
