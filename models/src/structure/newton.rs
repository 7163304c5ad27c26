//! Newton's method as finite-element codes run it: full steps, shortened only when the
//! residual cannot be evaluated at the trial state (an inverted element, `det F ≤ 0`, or a state
//! outside the material's domain).
//!
//! A line search on `‖R‖` (Armijo) is the wrong merit for nearly incompressible solids: a good
//! Newton step that rotates elements changes `J` at second order, and `λ (ln J)` with
//! `λ/μ ≈ 500` makes `‖R‖` at that step orders of magnitude larger than the load although the
//! next iteration converges quadratically (PETSc's `basic` line search, which the paper used,
//! is also the full step).
//!
//! Diverging iterations are stopped early instead of running to the iteration limit (measured
//! on the level-1 module, `examples/fem_solve_timing.rs`: failed attempts used 49 of the 81
//! factorizations of a 0→10 kPa load path). The test watches the Newton decrement
//! `δ_k = |Δu_kᵀ R(u_k)| = |R_kᵀ K_k⁻¹ R_k|` (J), the energy norm of the Newton step, rather
//! than `‖R‖`: the volumetric part of a residual spike is weighted by the inverse of its large
//! stiffness, so `δ` falls steadily while `‖R‖` jumps by orders of magnitude after a good step.
//! On that load path every converging solve had `δ_k < δ_0` for `k ≥ 1`, every diverging one had
//! `δ` growing past `δ_0` by its third or fourth iteration. So an attempt stops with
//! [`FailureReason::Diverged`] at iteration `k ≥ 2` when `δ_k > δ_0` and `δ_k > δ_{k−1}` (above
//! its start and still growing), and the load stepping of [`step_to`](super::step_to) halves
//! the load increment.
//!
//! Chord steps (modified Newton: the kept factorization `K_j` reused while it contracts) are
//! available and off by default: at each iterate the step `K_j⁻¹ R` is tried first and taken
//! when its decrement `|Rᵀ K_j⁻¹ R|` — in the metric of the same `K_j` as the last step's, so
//! the two compare — is at most `chord_contraction` of the last step's; otherwise, or when its
//! state cannot be evaluated, the tangent is factorized anew. Measured on the level-1 module
//! from 0 to 10 kPa with `chord_contraction = 0.1` they cost more than they saved (65
//! factorizations and 12 failed load steps against 40 and 4): an early chord step that passes
//! the test can land where the fresh tangent's decrement is three times the first, so the
//! attempt diverges, and in the quadratic tail the old tangent contracts `‖R‖` only ~3× per
//! step (15 chord steps, at a tenth of a factorization each, for two Newton iterations).
//!
//! Why this solver and `stability.rs` stay here rather than in `solvers/` beside the general
//! Newton (`anguilla_solvers::Newton`): their pieces take any `&mut dyn NonlinearSystem`, but
//! each is correct only for a system whose residual is the gradient of an energy,
//! `R = ∂Π/∂y`, with a symmetric tangent factorized as `LBLᵀ`:
//! - the divergence test reads the Newton decrement `|Δuᵀ R| = |Rᵀ K⁻¹ R|` as an energy norm,
//!   which it is only for a symmetric positive tangent (for a general Jacobian it can be zero
//!   or change sign with a good step);
//! - the shifted steps and the departures from saddles need `factor_jacobian_shifted` and the
//!   factor's `inertia`, which only the structure's systems provide (Sylvester's law holds for
//!   the symmetric `LBLᵀ`, not for the LU of a general Jacobian);
//! - the critical-point line search and `descend_along` use `−R·Δu` as the energy's slope.
//!
//! `solvers/` holds methods for general residuals (Armijo on `‖R‖²`, bounds), and none of these
//! preconditions can be checked there from a `NonlinearSystem`. Moving the pieces would give
//! that crate a public API with unverifiable preconditions and a single caller; they move,
//! as an energy-minimizing Newton in `solvers/src/nonlinear/`, when a second discipline with an
//! energy (a shell or beam model, say) needs them.

use super::stability::{definite, descend_along, negative_curvature_direction, shift_until_definite, smallest_scale};
use anguilla_graph::{
    FailureReason, IterationLog, NonlinearSolver, NonlinearSystem, SolveContext, SolveFailure, SolveReport,
};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::{Duration, Instant};

/// Options of [`FemNewton`].
///
/// Converged when `‖R‖₂ ≤ max(atol, rtol·‖R₀‖₂)`; in tight mode (derivative checks) the
/// target is `min(that, 1e-13·‖R₀‖₂)`, and once `‖R‖₂ ≤ min(rtol, 1e-10)·‖R₀‖₂` a step
/// that no longer halves `‖R‖` counts as having reached the rounding floor. `R₀` is the
/// residual at the cold start (the implicit operation's initial guess) when the solve is warm
/// started ([`SolveContext::reference_norm`]), else at the starting point. A looser
/// [`SolveContext::relaxed_rtol`] (intermediate load steps) replaces `rtol` outside tight mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FemNewtonOptions {
    /// Maximum iterations (Newton and chord steps).
    pub max_iterations: usize,
    /// Absolute tolerance on `‖R‖₂` (N).
    pub atol: f64,
    /// Tolerance relative to `‖R(u₀)‖₂` (dimensionless).
    pub rtol: f64,
    /// Smallest step fraction tried when trial states cannot be evaluated (dimensionless).
    pub min_step: f64,
    /// Factorize the tangent at the returned state when the last factorization was at an
    /// earlier iterate. Off by default: inside an implicit operation (how the structure is
    /// solved) the operation does this itself when an adjoint is attached, and otherwise the
    /// factorization (one per load step) would go unused.
    pub factor_at_solution: bool,
    /// Stop an iteration whose Newton decrement `|Δuᵀ R|` grows past its first value (see the
    /// module docs) with [`FailureReason::Diverged`] instead of running to `max_iterations`.
    pub stop_diverging: bool,
    /// Take a chord step (the kept factorization, no new tangent) when its decrement
    /// `|Δuᵀ R|` in the kept factor's metric is at most this fraction of the last step's (see
    /// the module docs); 0 (the default) turns chord steps off. Never in tight mode.
    pub chord_contraction: f64,
    /// Most chord steps in one solve.
    pub max_chord_steps: usize,
    /// Shorten a Newton step that passes the minimum of the energy along its direction to
    /// that minimum (a critical-point line search on residuals alone, `critical_point` in
    /// this module). Off by default: it is for load steps where full steps cycle along a
    /// soft mode. Valid only where the residual is an energy's gradient (conservative loads;
    /// the module's pressures act on closed chambers).
    pub energy_line_search: bool,
    /// Converge only to a stable equilibrium: one where the tangent's symmetric part has no
    /// negative eigenvalue, read off the factor's inertia. A converged saddle is left along its
    /// direction of negative curvature down to the energy's minimum along it, and from there
    /// steps at indefinite tangents are taken with the tangent shifted positive definite (with
    /// the energy line search; see the structure's `stability` module). Each check costs one
    /// factorization at the converged state. Off by default. Valid only where the residual is
    /// an energy's gradient; needs a linear solver that reports inertia (the structure's sparse
    /// `LBLᵀ`).
    pub seek_stable: bool,
    /// Print the iteration table (with step sizes, decrements and times) to stderr.
    pub verbose: bool,
}

impl Default for FemNewtonOptions {
    fn default() -> Self {
        FemNewtonOptions {
            max_iterations: 25,
            atol: 1e-9,
            rtol: 1e-10,
            min_step: 1.0 / 256.0,
            factor_at_solution: false,
            stop_diverging: true,
            chord_contraction: 0.0,
            max_chord_steps: 20,
            energy_line_search: false,
            seek_stable: false,
            verbose: false,
        }
    }
}

/// Full-step Newton with step halving on unevaluable trial states (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct FemNewton {
    /// The options.
    pub options: FemNewtonOptions,
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Wall time spent so far in one solve's residual evaluations, tangent assemblies with
/// factorizations, and linear solves (printed in verbose mode).
#[derive(Default)]
struct Timings {
    residual: Duration,
    factor: Duration,
    solve: Duration,
}

impl fmt::Display for Timings {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "time: residuals {:.2} s, tangent + factorization {:.2} s, solves {:.2} s",
            self.residual.as_secs_f64(),
            self.factor.as_secs_f64(),
            self.solve.as_secs_f64()
        )
    }
}

/// The divergence test of the module docs on the decrements `δ_0..δ_k` so far.
fn diverging(decrements: &[f64]) -> bool {
    match decrements {
        [first, .., previous, last] if decrements.len() >= 3 => last > first && last > previous,
        _ => false,
    }
}

/// The first iteration of a solve whose step the energy line search may shorten. The first
/// steps of a nearly incompressible solve are kept whole: they move along curved constraints
/// (rotating elements), where the energy along the straight step rises steeply although the
/// next Newton step lands on the solution (`a_residual_spike_after_a_good_step_is_not_divergence`
/// in the tests: a line search from the first step takes more than 25 iterations there
/// instead of 2).
const ENERGY_LINE_SEARCH_FROM: usize = 2;

/// Most departures from converged saddles in one solve (with
/// [`seek_stable`](FemNewtonOptions::seek_stable)).
const MAX_DEPARTURES: usize = 3;

/// After a departure the relaxation shift falls with the residual; below this fraction of the
/// departure's shift the steps are Newton's again.
const PTC_END: f64 = 1e-3;

/// Factorizes `K + σI` with `σ` doubled from `start` until positive definite (see
/// [`shift_until_definite`]) and solves for the step `dy = (K + σI)⁻¹ r`; returns `σ` and the
/// factorizations made.
fn shifted_step(
    system: &mut dyn NonlinearSystem,
    y: &[f64],
    r: &[f64],
    dy: &mut [f64],
    start: f64,
    max_step: f64,
) -> Result<(f64, usize), String> {
    let mut start = start;
    let mut total = 0;
    // A trust region on the step (Levenberg–Marquardt): a larger shift gives a shorter step.
    for _ in 0..MAX_TRUST_SHRINKS {
        let (shift, made) = shift_until_definite(system, y, start)?;
        total += made;
        dy.copy_from_slice(r);
        system.solve(dy).map_err(|e| format!("solving with the shifted tangent: {e}"))?;
        if dy.iter().all(|d| d.abs() <= max_step) {
            return Ok((shift, total));
        }
        start = 4.0 * shift;
    }
    Err(format!("no shift up to {start:.3e} keeps the step within {max_step:.3e}"))
}

/// Most shift increases that shorten one step after a departure into its trust region.
const MAX_TRUST_SHRINKS: usize = 20;

/// Most residual evaluations of one [`critical_point`] search.
const CRITICAL_POINT_EVALUATIONS: usize = 6;

/// The critical-point line search: where the residual `R` is the gradient of an energy `Π`,
/// the energy's slope along the step `y − α Δu` is `dΠ/dα = −R(y − α Δu)·Δu`, so the residuals
/// alone locate the energy's minimum along the Newton direction. `trial` and `r_trial` hold
/// the state and residual at `alpha`; when the energy has passed its minimum there (its
/// slope `R(trial)·Δu` below −0.1 of the start's `R(y)·Δu > 0`), regula falsi on the slope between 0
/// and `alpha` moves them to where the slope is within a tenth of its start (or to the last
/// evaluable point tried), and the step length is returned. PETSc's `cp` line search does
/// the same. It stops the cycling of full steps along a soft mode, where each step overshoots
/// the minimum and the next one overshoots back.
#[allow(clippy::too_many_arguments)]
fn critical_point(
    system: &mut dyn NonlinearSystem,
    y: &[f64],
    dy: &[f64],
    r: &[f64],
    alpha: f64,
    trial: &mut Vec<f64>,
    r_trial: &mut Vec<f64>,
    scratch: &mut (Vec<f64>, Vec<f64>),
    timer: &mut Timings,
) -> f64 {
    let start = dot(r, dy);
    let mut slope_hi = dot(r_trial, dy);
    if !(start > 0.0 && slope_hi < -0.1 * start) {
        // Not a descent direction, the energy still falls at the step, or the step is already
        // near the minimum (as in Newton's quadratic tail, which this leaves alone).
        return alpha;
    }
    let (mut lo, mut slope_lo, mut hi) = (0.0, start, alpha);
    let mut held = alpha;
    let mut bisect = false;
    let (at, r_at) = scratch;
    at.resize(y.len(), 0.0);
    r_at.resize(y.len(), 0.0);
    for _ in 0..CRITICAL_POINT_EVALUATIONS {
        let a = if bisect { 0.5 * (lo + hi) } else { lo + (hi - lo) * slope_lo / (slope_lo - slope_hi) };
        for k in 0..y.len() {
            at[k] = y[k] - a * dy[k];
        }
        let started = Instant::now();
        let evaluated = system.residual(at, r_at);
        timer.residual += started.elapsed();
        if evaluated.is_err() || !r_at.iter().all(|v| v.is_finite()) {
            (hi, bisect) = (a, true);
            continue;
        }
        std::mem::swap(trial, at);
        std::mem::swap(r_trial, r_at);
        held = a;
        let slope = dot(r_trial, dy);
        if slope.abs() <= 0.1 * start {
            break;
        }
        if slope > 0.0 {
            (lo, slope_lo) = (a, slope);
        } else {
            (hi, slope_hi, bisect) = (a, slope, false);
        }
    }
    held
}

fn worst(r: &[f64]) -> Vec<(usize, f64)> {
    let mut idx: Vec<usize> = (0..r.len()).collect();
    idx.sort_by(|&a, &b| r[b].abs().total_cmp(&r[a].abs()));
    idx.into_iter().take(5).map(|i| (i, r[i])).collect()
}

impl NonlinearSolver for FemNewton {
    fn name(&self) -> &'static str {
        "fem_newton"
    }

    fn solve(
        &self,
        system: &mut dyn NonlinearSystem,
        y: &mut [f64],
        ctx: &mut SolveContext<'_>,
    ) -> Result<SolveReport, SolveFailure> {
        let o = &self.options;
        let n = system.len();
        let label = system.label().to_string();
        let mut history = Vec::new();
        let fail =
            |reason: FailureReason, iterations: usize, history: &[f64], r: &[f64], detail: String| SolveFailure {
                operation: label.clone(),
                reason,
                iterations,
                residual_history: history.to_vec(),
                worst_entries: worst(r),
                detail,
            };
        let mut r = vec![0.0; n];
        if let Err(e) = system.residual(y, &mut r) {
            return Err(fail(
                FailureReason::NonFiniteResidual,
                0,
                &history,
                &[],
                format!("at the starting point: {e}"),
            ));
        }
        let mut norm = norm2(&r);
        if !norm.is_finite() {
            return Err(fail(
                FailureReason::NonFiniteResidual,
                0,
                &history,
                &r,
                "the starting residual is not finite".into(),
            ));
        }
        history.push(norm);
        // Relative to the cold start's residual, so a warm start aims where a cold one would.
        let reference = ctx.relative_to(norm);
        let ordinary = o.atol.max(ctx.rtol(o.rtol) * reference);
        let goal = if ctx.tight { ordinary.min(1e-13 * reference) } else { ordinary };
        // In tight mode the rounding floor is only accepted below the relative tolerance.
        let floor_ok = o.rtol.min(1e-10) * reference;
        let log = |ctx: &mut SolveContext<'_>, iteration: usize, norm: f64, step: f64| {
            let line = IterationLog { label: label.clone(), iteration, residual_norm: norm, step_length: step };
            if o.verbose {
                eprintln!("{line}");
            }
            if let Some(l) = ctx.log.as_deref_mut() {
                l(&line);
            }
        };
        log(ctx, 0, norm, 0.0);
        let mut dy = vec![0.0; n];
        let mut trial = vec![0.0; n];
        let mut r_trial = vec![0.0; n];
        let mut scratch = (Vec::new(), Vec::new());
        let mut iterations = 0;
        let mut factorizations = 0;
        let mut timer = Timings::default();
        let mut decrements = Vec::new();
        let mut factored_at_y = false;
        // A factorization from this solve is kept; the decrement of the last step in its metric.
        let mut have_factor = false;
        let mut last_decrement = f64::INFINITY;
        let mut chord_steps = 0;
        let mut no_chord = false;
        let mut last_shift = 0.0f64;
        let mut departures = 0;
        // The shift and ‖R‖ right after the last departure from a saddle.
        let mut departure: Option<(f64, f64)> = None;
        let mut departure_distance = 0.0f64;
        loop {
            if norm <= goal {
                if !o.seek_stable {
                    break;
                }
                // Converged: stable only if the tangent here is positive definite.
                factorizations += 1;
                let started = Instant::now();
                let factored = system.factor_jacobian(y);
                timer.factor += started.elapsed();
                if let Err(e) = factored {
                    return Err(fail(
                        FailureReason::SingularJacobian,
                        iterations,
                        &history,
                        &r,
                        format!("converged, but the tangent there cannot be factorized to check its stability: {e}"),
                    ));
                }
                factored_at_y = true;
                let inertia = system.inertia().ok_or_else(|| {
                    fail(
                        FailureReason::SingularJacobian,
                        iterations,
                        &history,
                        &r,
                        "seek_stable: the linear solver does not report the inertia of its factor".into(),
                    )
                })?;
                if definite(inertia) {
                    break;
                }
                let unstable = |detail: String| {
                    fail(
                        FailureReason::NotConverged,
                        iterations,
                        &history,
                        &r,
                        format!(
                            "converged to an unstable equilibrium ({} negative eigenvalues of the tangent): {detail}",
                            inertia.negative
                        ),
                    )
                };
                if departures == MAX_DEPARTURES {
                    return Err(unstable(format!("still unstable after {MAX_DEPARTURES} departures along its modes")));
                }
                departures += 1;
                let start = if last_shift > 0.0 { last_shift } else { smallest_scale(system, n).map_err(&unstable)? };
                let started = Instant::now();
                let (shift, made) = shift_until_definite(system, y, start).map_err(&unstable)?;
                timer.factor += started.elapsed();
                factorizations += made;
                factored_at_y = false;
                last_shift = shift;
                let started = Instant::now();
                let (mode, curvature) =
                    negative_curvature_direction(system, y).map_err(&unstable)?.ok_or_else(|| {
                        unstable("the lowest mode of the shifted tangent has no negative curvature".into())
                    })?;
                let moved = descend_along(system, y, &mode);
                timer.residual += started.elapsed();
                if let Err(e) = system.residual(y, &mut r) {
                    return Err(fail(
                        FailureReason::NonFiniteResidual,
                        iterations,
                        &history,
                        &r,
                        format!("after the departure along a mode of negative curvature: {e}"),
                    ));
                }
                norm = norm2(&r);
                history.push(norm);
                decrements.clear();
                have_factor = false;
                departure = Some((shift, norm));
                departure_distance = moved.abs();
                if o.verbose {
                    eprintln!(
                        "{label} unstable ({} negative eigenvalues): moved {moved:.3e} m along a mode of curvature \
                         {curvature:.3e} (shift {shift:.3e}); |R| = {norm:.3e}",
                        inertia.negative
                    );
                }
                continue;
            }
            if iterations == o.max_iterations {
                return Err(fail(
                    FailureReason::NotConverged,
                    iterations,
                    &history,
                    &r,
                    format!("|R| = {norm:.3e} N after {iterations} iterations, target {goal:.3e} N"),
                ));
            }
            // A chord step with the kept factorization when it still contracts fast enough.
            let mut chord = false;
            let mut decrement = 0.0;
            let mut shifted = None;
            if have_factor && !no_chord && !ctx.tight && o.chord_contraction > 0.0 && chord_steps < o.max_chord_steps {
                dy.copy_from_slice(&r);
                let started = Instant::now();
                let solved = system.solve(&mut dy);
                timer.solve += started.elapsed();
                if solved.is_ok() {
                    decrement = dot(&dy, &r).abs();
                    chord = decrement <= o.chord_contraction * last_decrement;
                }
            }
            no_chord = false;
            if !chord {
                // After leaving a saddle: pseudo-transient continuation, steps with
                // `K + σI` and `σ` falling with the residual (switched evolution relaxation,
                // Kelley and Keyes 1998). Implicit Euler steps of the energy's gradient flow
                // restore the stiff (volumetric) balance at once while the buckle grows or
                // settles, and cannot climb back to the saddle; as `σ` falls they become
                // Newton's steps.
                let relaxation = departure.and_then(|(shift, at_norm)| {
                    let sigma = shift * norm / at_norm;
                    (sigma > PTC_END * shift).then_some(sigma)
                });
                let shift_from = if relaxation.is_some() {
                    relaxation
                } else {
                    factorizations += 1;
                    let started = Instant::now();
                    let factored = system.factor_jacobian(y);
                    timer.factor += started.elapsed();
                    if let Err(e) = factored {
                        return Err(fail(
                            FailureReason::SingularJacobian,
                            iterations,
                            &history,
                            &r,
                            format!("factorizing the tangent at iteration {iterations}: {e}"),
                        ));
                    }
                    factored_at_y = true;
                    dy.copy_from_slice(&r);
                    let started = Instant::now();
                    let solved = system.solve(&mut dy);
                    timer.solve += started.elapsed();
                    if let Err(e) = solved {
                        return Err(fail(
                            FailureReason::SingularJacobian,
                            iterations,
                            &history,
                            &r,
                            format!("solving with the tangent at iteration {iterations}: {e}"),
                        ));
                    }
                    // After a departure an indefinite tangent would lead Newton back to the
                    // saddle: step with it shifted positive definite instead, a descent
                    // direction of the energy. Not before one: shifted steps converge only
                    // linearly along stable soft modes, and Newton's own saddle is left at
                    // convergence.
                    (departures > 0 && system.inertia().is_some_and(|i| !definite(i))).then_some(0.25 * last_shift)
                };
                have_factor = true;
                if let Some(start) = shift_from {
                    // Steps after a departure stay within twice its distance (or 1e-3 of ‖y‖∞).
                    let trust = 2.0 * departure_distance.max(1e-3 * y.iter().fold(0.0f64, |m, v| m.max(v.abs())));
                    let started = Instant::now();
                    let step = shifted_step(system, y, &r, &mut dy, start, trust);
                    timer.factor += started.elapsed();
                    let (shift, made) = step.map_err(|e| {
                        fail(
                            FailureReason::SingularJacobian,
                            iterations,
                            &history,
                            &r,
                            format!("iteration {iterations}: {e}"),
                        )
                    })?;
                    factorizations += made;
                    shifted = Some(shift);
                }
                decrement = dot(&dy, &r).abs();
                if shifted.is_some() {
                    factored_at_y = false;
                } else {
                    decrements.push(decrement);
                }
                // Leaving a saddle the decrement grows as the state falls away from it.
                if shifted.is_none() && departures == 0 && o.stop_diverging && diverging(&decrements) {
                    let shown: Vec<String> = decrements.iter().map(|d| format!("{d:.3e}")).collect();
                    return Err(fail(
                        FailureReason::Diverged,
                        iterations,
                        &history,
                        &r,
                        format!(
                            "the Newton decrement |du.R| grew above its first value at iteration {iterations}: [{}] J",
                            shown.join(", ")
                        ),
                    ));
                }
                let step_inf = dy.iter().fold(0.0f64, |a, b| a.max(b.abs()));
                let y_inf = y.iter().fold(0.0f64, |a, b| a.max(b.abs()));
                if norm <= floor_ok && step_inf <= 4.0 * f64::EPSILON * y_inf {
                    break; // tight mode: the step is below the rounding of u
                }
            }
            let mut alpha = 1.0;
            let mut last_error;
            let evaluable = loop {
                for k in 0..n {
                    trial[k] = y[k] - alpha * dy[k];
                }
                let started = Instant::now();
                let evaluated = system.residual(&trial, &mut r_trial);
                timer.residual += started.elapsed();
                match evaluated {
                    Ok(()) if r_trial.iter().all(|v| v.is_finite()) => break true,
                    Ok(()) => last_error = "the residual is not finite".into(),
                    Err(e) => last_error = e.to_string(),
                }
                if chord {
                    break false; // a fresh tangent instead of a shorter chord step
                }
                alpha *= 0.5;
                if alpha < o.min_step {
                    return Err(fail(
                        FailureReason::LineSearchFailed,
                        iterations,
                        &history,
                        &r,
                        format!(
                            "no step down to {} of the Newton step can be evaluated at iteration {}: {last_error}",
                            o.min_step,
                            iterations + 1
                        ),
                    ));
                }
            };
            if !evaluable {
                no_chord = true;
                continue;
            }
            if o.energy_line_search && !chord && iterations >= ENERGY_LINE_SEARCH_FROM {
                alpha = critical_point(system, y, &dy, &r, alpha, &mut trial, &mut r_trial, &mut scratch, &mut timer);
            }
            y.copy_from_slice(&trial);
            std::mem::swap(&mut r, &mut r_trial);
            let previous = norm;
            norm = norm2(&r);
            factored_at_y = false;
            last_decrement = decrement;
            iterations += 1;
            chord_steps += chord as usize;
            history.push(norm);
            log(ctx, iterations, norm, alpha);
            if o.verbose {
                let kind = match shifted {
                    Some(shift) => format!("shifted {shift:.2e}"),
                    None if chord => "chord".into(),
                    None => "newton".into(),
                };
                eprintln!(
                    "{label} iter {iterations:>3}  {kind}  |du| = {:.3e} m  |du.R| = {decrement:.3e} J  {timer}",
                    alpha * norm2(&dy),
                );
            }
            if ctx.tight && norm <= floor_ok && norm > 0.5 * previous {
                break; // tight mode: rounding stalls the decrease
            }
        }
        if o.factor_at_solution && !factored_at_y && iterations > 0 {
            factorizations += 1;
            if let Err(e) = system.factor_jacobian(y) {
                return Err(fail(
                    FailureReason::SingularJacobian,
                    iterations,
                    &history,
                    &r,
                    format!("converged, but the tangent at the solution cannot be factorized: {e}"),
                ));
            }
        }
        Ok(SolveReport { iterations, residual_norm: norm, residual_history: history, factorizations })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::{EvalError, Inertia, JacobianError, LinearError};
    use std::ops::Range;

    /// A two-unknown system with a dense Jacobian given by closures.
    struct Toy {
        residual: fn(&[f64], &mut [f64]),
        jacobian: fn(&[f64]) -> [[f64; 2]; 2],
        n: usize,
        factor: [[f64; 2]; 2],
        /// Whether the toy's "factorization" reports its inertia (and offers shifts).
        reports_inertia: bool,
    }

    impl NonlinearSystem for Toy {
        fn len(&self) -> usize {
            self.n
        }
        fn label(&self) -> &str {
            "toy"
        }
        fn residual(&mut self, y: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
            (self.residual)(y, r);
            Ok(())
        }
        fn factor_jacobian(&mut self, y: &[f64]) -> Result<(), JacobianError> {
            self.factor = (self.jacobian)(y);
            Ok(())
        }
        fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
            let k = self.factor;
            if self.n == 1 {
                rhs[0] /= k[0][0];
            } else {
                let det = k[0][0] * k[1][1] - k[0][1] * k[1][0];
                let (a, b) = (rhs[0], rhs[1]);
                rhs[0] = (k[1][1] * a - k[0][1] * b) / det;
                rhs[1] = (k[0][0] * b - k[1][0] * a) / det;
            }
            if rhs.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(LinearError::NonFinite(String::new())) }
        }
        fn factor_jacobian_shifted(&mut self, y: &[f64], shift: f64) -> Result<(), JacobianError> {
            if !self.reports_inertia {
                return Err(JacobianError::Linear(LinearError::Unsupported("toy".into())));
            }
            self.factor = (self.jacobian)(y);
            for k in 0..self.n {
                self.factor[k][k] += shift;
            }
            Ok(())
        }
        fn inertia(&self) -> Option<Inertia> {
            let k = self.factor;
            // The eigenvalues of the symmetric part, from its trace and determinant.
            let eigenvalues = if self.n == 1 {
                vec![k[0][0]]
            } else {
                let off = 0.5 * (k[0][1] + k[1][0]);
                let (mean, det) = (0.5 * (k[0][0] + k[1][1]), k[0][0] * k[1][1] - off * off);
                let root = (mean * mean - det).max(0.0).sqrt();
                vec![mean - root, mean + root]
            };
            self.reports_inertia.then(|| Inertia {
                negative: eigenvalues.iter().filter(|&&l| l < 0.0).count(),
                zero: eigenvalues.iter().filter(|&&l| l == 0.0).count(),
                positive: eigenvalues.iter().filter(|&&l| l > 0.0).count(),
            })
        }
        fn blocks(&self) -> Vec<Range<usize>> {
            std::iter::once(0..self.n).collect()
        }
        fn factor_block(&mut self, _: usize, y: &[f64]) -> Result<(), JacobianError> {
            self.factor_jacobian(y)
        }
        fn solve_block(&mut self, _: usize, rhs: &mut [f64]) -> Result<(), LinearError> {
            self.solve(rhs)
        }
    }

    /// `R = atan(y)`: Newton from |y₀| > 1.39 overshoots further every iteration.
    fn arctan() -> Toy {
        Toy {
            residual: |y, r| r[0] = y[0].atan(),
            jacobian: |y| [[1.0 / (1.0 + y[0] * y[0]), 0.0], [0.0, 0.0]],
            n: 1,
            factor: [[0.0; 2]; 2],
            reports_inertia: true,
        }
    }

    const STIFF: f64 = 500.0;

    /// The gradient of `Π = λ/2 (a − b²)² + μ/2 (b − 1)²` with `λ/μ = 500`: a stiff
    /// constraint `a = b²` like near incompressibility. From `(0, 0)` the first Newton step
    /// lands off the constraint, so `‖R‖` jumps ~1000-fold (and the decrement with it), and the
    /// second step lands on the solution `(1, 1)`.
    fn constrained() -> Toy {
        Toy {
            residual: |y, r| {
                let c = y[0] - y[1] * y[1];
                r[0] = STIFF * c;
                r[1] = -2.0 * y[1] * STIFF * c + (y[1] - 1.0);
            },
            jacobian: |y| {
                let c = y[0] - y[1] * y[1];
                let off = -2.0 * y[1] * STIFF;
                [[STIFF, off], [off, -2.0 * STIFF * c + 4.0 * y[1] * y[1] * STIFF + 1.0]]
            },
            n: 2,
            factor: [[0.0; 2]; 2],
            reports_inertia: true,
        }
    }

    const BUCKLE: f64 = 0.5;

    /// The gradient of `Π = ½ x² + ¼ b⁴ − ½ a b²` (`a` = [`BUCKLE`]): a saddle at the origin
    /// (the unbuckled state, curvature `−a` along `b`) and stable minima at `b = ±√a`. From
    /// `(0.5, 0)` Newton converges to the saddle: the residual has no component along `b`.
    fn buckling() -> Toy {
        Toy {
            residual: |y, r| {
                r[0] = y[0];
                r[1] = y[1] * y[1] * y[1] - BUCKLE * y[1];
            },
            jacobian: |y| [[1.0, 0.0], [0.0, 3.0 * y[1] * y[1] - BUCKLE]],
            n: 2,
            factor: [[0.0; 2]; 2],
            reports_inertia: true,
        }
    }

    #[test]
    fn a_diverging_iteration_stops_early_with_a_typed_reason() {
        let newton = FemNewton::default();
        let mut y = [3.0];
        let failure = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap_err();
        assert_eq!(failure.reason, FailureReason::Diverged, "{failure}");
        // δ = atan(y)²(1 + y²): 15.6, 195, 3.7e4 — stopped at the third factorization.
        assert_eq!(failure.iterations, 2, "{failure}");
        assert!(failure.to_string().contains("diverged"), "{failure}");
        assert!(failure.detail.contains("Newton decrement"), "{failure}");
        // Without the test the same iteration runs on until it can no longer solve.
        let mut newton = FemNewton::default();
        newton.options.stop_diverging = false;
        let mut y = [3.0];
        let failure = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap_err();
        assert_ne!(failure.reason, FailureReason::Diverged, "{failure}");
        assert!(failure.iterations > 2, "{failure}");
    }

    #[test]
    fn a_residual_spike_after_a_good_step_is_not_divergence() {
        let newton = FemNewton::default();
        let mut y = [0.0, 0.0];
        let report = newton.solve(&mut constrained(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        let h = &report.residual_history;
        assert!(h[1] > 100.0 * h[0], "{h:?}");
        assert_eq!(report.iterations, 2, "{h:?}");
        assert!((y[0] - 1.0).abs() < 1e-12 && (y[1] - 1.0).abs() < 1e-12, "{y:?}");
        assert!(diverging(&[1.0, 5.0, 6.0]) && !diverging(&[1.0, 5.0]) && !diverging(&[1.0, 5.0, 0.5]));
        assert!(!diverging(&[1.0, 0.5, 0.8]), "growing again, but still below its start");
    }

    #[test]
    fn chord_steps_replace_factorizations_once_the_iteration_contracts() {
        let mut y = [0.5];
        let mut newton = FemNewton::default();
        newton.options.chord_contraction = 0.1;
        let with = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!(y[0].abs() <= 1e-9, "{y:?}");
        assert!(with.factorizations < with.iterations, "{with:?}");
        let mut y = [0.5];
        let without = FemNewton::default().solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert_eq!(without.factorizations, without.iterations, "{without:?}");
        assert!(with.factorizations < without.factorizations, "{with:?} against {without:?}");
        // Tight mode (derivative checks) takes Newton steps only.
        let mut y = [0.5];
        let tight = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(true)).unwrap();
        assert_eq!(tight.factorizations, tight.iterations, "{tight:?}");
    }

    #[test]
    fn the_energy_line_search_stops_overshooting_steps_at_the_minimum_along_them() {
        // atan is the gradient of the convex Π = y·atan y − ½ ln(1 + y²). From y₀ = 1.3917452
        // full Newton steps cycle: y → −y (2y₀ = (1 + y₀²) atan y₀), to the iteration limit.
        let cycle = 1.391_745_200_270_735;
        let mut newton = FemNewton::default();
        newton.options.stop_diverging = false;
        let mut y = [cycle];
        let failure = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap_err();
        assert_eq!(failure.reason, FailureReason::NotConverged, "{failure}");
        assert!(failure.residual_history.iter().all(|&h| (h - cycle.atan()).abs() < 1e-3), "{failure:?}");
        // With the line search the third step stops at the minimum along it.
        newton.options.energy_line_search = true;
        let mut y = [cycle];
        let report = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!(y[0].abs() <= 1e-9, "{y:?}");
        let h = &report.residual_history;
        assert!(h[3] < 0.1 * h[2], "{h:?}");
        assert!(report.iterations <= 6, "{report:?}");
        // In Newton's quadratic tail the search leaves full steps alone: the same iterates.
        let mut a = [0.1];
        let with = newton.solve(&mut arctan(), &mut a, &mut SolveContext::quiet(false)).unwrap();
        let mut b = [0.1];
        let without = FemNewton::default().solve(&mut arctan(), &mut b, &mut SolveContext::quiet(false)).unwrap();
        assert_eq!(with.residual_history, without.residual_history);
        // The stiff constraint of the spike test still converges in its two steps.
        let mut y = [0.0, 0.0];
        let report = newton.solve(&mut constrained(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!((y[0] - 1.0).abs() < 1e-12 && (y[1] - 1.0).abs() < 1e-12, "{y:?} {report:?}");
        assert_eq!(report.iterations, 2);
    }

    #[test]
    fn seeking_a_stable_equilibrium_leaves_the_saddle_newton_converges_to() {
        let mut y = [0.5, 0.0];
        let plain = FemNewton::default().solve(&mut buckling(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert_eq!(y, [0.0, 0.0], "plain Newton stops on the saddle: {plain:?}");
        let mut newton = FemNewton::default();
        newton.options.seek_stable = true;
        let mut y = [0.5, 0.0];
        let report = newton.solve(&mut buckling(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!(y[0].abs() <= 1e-12, "{y:?} {report:?}");
        assert!((y[1] - BUCKLE.sqrt()).abs() <= 1e-9, "the buckled minimum b = +√a: {y:?} {report:?}");
        assert!(report.residual_norm <= 1e-9, "{report:?}");
        // One factorization more than Newton's steps at least: the stability check at the end.
        assert!(report.factorizations > report.iterations, "{report:?}");
        let mut toy = buckling();
        toy.factor_jacobian(&y).unwrap();
        assert_eq!(toy.inertia(), Some(Inertia { negative: 0, zero: 0, positive: 2 }));
        // From a buckled start it stays on the stable branch, with Newton steps only.
        let mut y = [0.1, 0.6];
        let report = newton.solve(&mut buckling(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!((y[1] - BUCKLE.sqrt()).abs() <= 1e-9, "{y:?} {report:?}");
        assert_eq!(report.factorizations, report.iterations + 1, "{report:?}");
    }

    /// The gradient of `Π = ½ K (x − b²)² − ½ a b² + ¼ b⁴` (`K` = [`STIFF`], `a` = [`BUCKLE`]):
    /// the saddle at the origin buckles along `b` while a stiff constraint `x = b²` (like the
    /// volume under a rotating mode) makes the energy along the straight line `(0, t)` rise at
    /// fourth order from `t² = a/(2K + 1)` on; the minima `(a, ±√a)` lie along the curve.
    fn constrained_buckling() -> Toy {
        Toy {
            residual: |y, r| {
                let c = y[0] - y[1] * y[1];
                r[0] = STIFF * c;
                r[1] = -2.0 * STIFF * y[1] * c - BUCKLE * y[1] + y[1] * y[1] * y[1];
            },
            jacobian: |y| {
                let c = y[0] - y[1] * y[1];
                let off = -2.0 * STIFF * y[1];
                [[STIFF, off], [off, -2.0 * STIFF * c + 4.0 * STIFF * y[1] * y[1] - BUCKLE + 3.0 * y[1] * y[1]]]
            },
            n: 2,
            factor: [[0.0; 2]; 2],
            reports_inertia: true,
        }
    }

    #[test]
    fn leaving_a_saddle_follows_the_constraint_to_the_buckled_minimum() {
        let mut newton = FemNewton::default();
        newton.options.seek_stable = true;
        let mut y = [0.1, 0.0];
        let report = newton.solve(&mut constrained_buckling(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!((y[0] - BUCKLE).abs() <= 1e-8 && (y[1] - BUCKLE.sqrt()).abs() <= 1e-8, "{y:?} {report:?}");
        // The second-order departure lands near the minimum: a few Newton steps remain. Along the
        // straight line it would stop at |b| = 0.022 and crawl.
        assert!(report.iterations <= 8, "{report:?}");
    }

    #[test]
    fn seeking_a_stable_equilibrium_needs_a_solver_that_reports_inertia() {
        let mut newton = FemNewton::default();
        newton.options.seek_stable = true;
        let mut toy = buckling();
        toy.reports_inertia = false;
        let mut y = [0.5, 0.0];
        let failure = newton.solve(&mut toy, &mut y, &mut SolveContext::quiet(false)).unwrap_err();
        assert_eq!(failure.reason, FailureReason::SingularJacobian, "{failure}");
        assert!(failure.detail.contains("inertia"), "{failure}");
    }

    #[test]
    fn warm_starts_aim_at_the_cold_start_residual() {
        // From a warm start whose residual is already below rtol·‖R(cold start)‖ no iteration
        // is needed.
        let newton = FemNewton::default();
        let mut y = [1e-8];
        let mut ctx = SolveContext { tight: false, log: None, reference_norm: Some(1e3), relaxed_rtol: None };
        let report = newton.solve(&mut arctan(), &mut y, &mut ctx).unwrap();
        assert_eq!(report.iterations, 0);
        let report = newton.solve(&mut arctan(), &mut y, &mut SolveContext::quiet(false)).unwrap();
        assert!(report.iterations >= 1);
    }
}
