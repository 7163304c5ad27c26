//! Option structs of the nonlinear solvers: plain serde data with defaults.

use serde::{Deserialize, Serialize};

/// How Newton chooses the step length along the Newton direction.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineSearch {
    /// Armijo backtracking on `‖R‖²`: accept step length `α` when
    /// `‖R(y + αΔ)‖² ≤ (1 − 2cα)‖R(y)‖²` (`c` = [`NewtonOptions::sufficient_decrease`]), else
    /// multiply `α` by [`NewtonOptions::backtrack_factor`]; a trial whose residual cannot be
    /// evaluated (a domain error, a non-finite value) is treated as a failed trial.
    #[default]
    Armijo,
    /// Always take the full (bound-limited) step: classical undamped Newton. Useful as a
    /// reference; a trial whose residual cannot be evaluated ends the solve.
    None,
}

/// How the bounds of a system (`lower_bounds` / `upper_bounds`) are enforced on trial points.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundEnforcement {
    /// Clip each component of the trial point into its bounds (a projected Newton step): the
    /// direction bends along active bounds, so components away from them keep moving.
    #[default]
    Project,
    /// Shorten the whole step so that no component leaves its bounds (the direction is kept).
    /// When a component already sits on a bound and the step points outwards, the step would be
    /// zero; that iteration falls back to [`Project`](Self::Project).
    Shorten,
}

/// Options of the [`Newton`](crate::Newton) solver.
///
/// Convergence: `‖R‖₂ ≤ max(atol, rtol · ‖R(y₀)‖₂)`. With `SolveContext::tight` (derivative
/// checks) the target becomes `min(that, 1e-13 · ‖R(y₀)‖₂)`; if rounding stops progress before
/// that (the step is below the resolution of `y`, or no step length decreases `‖R‖`) while the
/// ordinary target is met, the solve counts as converged. A looser `SolveContext::relaxed_rtol`
/// (a continuation's intermediate states) replaces `rtol` outside tight mode.
///
/// # Examples
/// ```
/// use anguilla_solvers::NewtonOptions;
/// let options = NewtonOptions { max_iterations: 30, ..Default::default() };
/// assert_eq!(options.rtol, 1e-10);
/// let json = serde_json::to_string(&options).unwrap();
/// let back: NewtonOptions = serde_json::from_str(&json).unwrap();
/// assert_eq!(back.max_iterations, 30);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NewtonOptions {
    /// Maximum Newton iterations (Jacobian factorizations, not counting the optional one at the
    /// solution).
    pub max_iterations: usize,
    /// Absolute tolerance on `‖R‖₂` (in the residual's units).
    pub atol: f64,
    /// Tolerance on `‖R‖₂` relative to the starting norm (dimensionless).
    pub rtol: f64,
    /// Step-length strategy.
    pub line_search: LineSearch,
    /// Armijo sufficient-decrease constant `c`, in `(0, 0.5)` (dimensionless).
    pub sufficient_decrease: f64,
    /// Factor by which a rejected step length is multiplied, in `(0, 1)` (dimensionless).
    pub backtrack_factor: f64,
    /// Smallest step length tried before the line search gives up, in `(0, 1]`.
    pub min_step: f64,
    /// Largest allowed `‖Δy‖∞` of a Newton step (in the units of `y`); longer steps are scaled
    /// down before the line search. `None`: no limit.
    pub max_step: Option<f64>,
    /// How bounds are enforced.
    pub bounds: BoundEnforcement,
    /// Factorize `∂R/∂y` at the returned state if the last factorization was at an earlier
    /// iterate (or there was none), so the factorization the system keeps for the adjoint is
    /// the one at the solution. Costs at most one factorization per solve.
    pub factor_at_solution: bool,
    /// Print the iteration table to stderr.
    pub verbose: bool,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            max_iterations: 50,
            atol: 1e-10,
            rtol: 1e-10,
            line_search: LineSearch::Armijo,
            sufficient_decrease: 1e-4,
            backtrack_factor: 0.5,
            min_step: 1e-6,
            max_step: None,
            bounds: BoundEnforcement::Project,
            factor_at_solution: true,
            verbose: false,
        }
    }
}

impl NewtonOptions {
    /// Checks that every option is in its range.
    ///
    /// # Errors
    /// A message naming the first option out of range.
    pub fn validate(&self) -> Result<(), String> {
        check_tolerances(self.atol, self.rtol)?;
        if !(self.sufficient_decrease > 0.0 && self.sufficient_decrease < 0.5) {
            return Err(format!("sufficient_decrease must be in (0, 0.5), found {}", self.sufficient_decrease));
        }
        if !(self.backtrack_factor > 0.0 && self.backtrack_factor < 1.0) {
            return Err(format!("backtrack_factor must be in (0, 1), found {}", self.backtrack_factor));
        }
        if !(self.min_step > 0.0 && self.min_step <= 1.0) {
            return Err(format!("min_step must be in (0, 1], found {}", self.min_step));
        }
        if let Some(m) = self.max_step
            && (m.is_nan() || m <= 0.0)
        {
            return Err(format!("max_step must be positive, found {m}"));
        }
        Ok(())
    }
}

/// Options of the block solvers [`GaussSeidel`](crate::GaussSeidel) and
/// [`Jacobi`](crate::Jacobi).
///
/// Each outer iteration (sweep) visits every block of `NonlinearSystem::blocks()` and takes up
/// to `inner_iterations` Newton steps on its diagonal block, with the other blocks held fixed,
/// until the block residual has dropped by `inner_rtol` (or meets the outer target). The solve
/// converges when the full `‖R‖₂ ≤ max(atol, rtol · ‖R(y₀)‖₂)` (tight mode as for Newton).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlockOptions {
    /// Maximum outer iterations (sweeps over all blocks).
    pub max_iterations: usize,
    /// Absolute tolerance on the full `‖R‖₂`.
    pub atol: f64,
    /// Tolerance on the full `‖R‖₂` relative to the starting norm.
    pub rtol: f64,
    /// Maximum Newton steps on one block per sweep.
    pub inner_iterations: usize,
    /// Reduction of a block's residual norm at which its inner Newton steps stop (dimensionless).
    pub inner_rtol: f64,
    /// Aitken dynamic relaxation of the Gauss–Seidel update (ignored by Jacobi).
    pub aitken: bool,
    /// Smallest Aitken relaxation factor.
    pub aitken_min: f64,
    /// Largest Aitken relaxation factor.
    pub aitken_max: f64,
    /// As [`NewtonOptions::factor_at_solution`]: factorize the full `∂R/∂y` at the returned
    /// state so the system keeps it for the adjoint.
    pub factor_at_solution: bool,
    /// Print the iteration table to stderr.
    pub verbose: bool,
}

impl Default for BlockOptions {
    fn default() -> Self {
        BlockOptions {
            max_iterations: 100,
            atol: 1e-10,
            rtol: 1e-10,
            inner_iterations: 10,
            inner_rtol: 1e-8,
            aitken: false,
            aitken_min: 0.1,
            aitken_max: 1.5,
            factor_at_solution: true,
            verbose: false,
        }
    }
}

impl BlockOptions {
    /// Checks that every option is in its range.
    ///
    /// # Errors
    /// A message naming the first option out of range.
    pub fn validate(&self) -> Result<(), String> {
        check_tolerances(self.atol, self.rtol)?;
        if self.inner_iterations == 0 {
            return Err("inner_iterations must be at least 1".to_string());
        }
        if !(self.inner_rtol >= 0.0 && self.inner_rtol < 1.0) {
            return Err(format!("inner_rtol must be in [0, 1), found {}", self.inner_rtol));
        }
        if !(self.aitken_min > 0.0 && self.aitken_min <= self.aitken_max && self.aitken_max.is_finite()) {
            return Err(format!(
                "Aitken factors must satisfy 0 < aitken_min <= aitken_max < inf, found {} and {}",
                self.aitken_min, self.aitken_max
            ));
        }
        Ok(())
    }
}

/// Where the brackets of a [`BracketedSearch`](crate::BracketedSearch) come from.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Bracket {
    /// The system's `lower_bounds` / `upper_bounds` (which must be finite).
    #[default]
    FromBounds,
    /// The same bracket `[lo, hi]` for every element.
    Uniform {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// One bracket `[lo[i], hi[i]]` per element.
    PerElement {
        /// Lower ends.
        lo: Vec<f64>,
        /// Upper ends.
        hi: Vec<f64>,
    },
}

/// Options of the [`BracketedSearch`](crate::BracketedSearch) solver.
///
/// Converges when `‖R‖₂ ≤ max(atol, rtol · ‖R(y₀)‖₂)` (tight mode as for Newton); an element
/// stops moving once `|R_i| ≤ target / √n`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BracketOptions {
    /// The per-element brackets.
    pub bracket: Bracket,
    /// Maximum iterations (vectorized residual evaluations after the bracket ends).
    pub max_iterations: usize,
    /// Absolute tolerance on `‖R‖₂`.
    pub atol: f64,
    /// Tolerance on `‖R‖₂` relative to the starting norm.
    pub rtol: f64,
    /// As [`NewtonOptions::factor_at_solution`].
    pub factor_at_solution: bool,
    /// Print the iteration table to stderr.
    pub verbose: bool,
}

impl Default for BracketOptions {
    fn default() -> Self {
        BracketOptions {
            bracket: Bracket::FromBounds,
            max_iterations: 200,
            atol: 1e-10,
            rtol: 1e-10,
            factor_at_solution: true,
            verbose: false,
        }
    }
}

impl BracketOptions {
    /// Checks that every option is in its range.
    ///
    /// # Errors
    /// A message naming the first option out of range.
    pub fn validate(&self) -> Result<(), String> {
        check_tolerances(self.atol, self.rtol)
    }
}

fn check_tolerances(atol: f64, rtol: f64) -> Result<(), String> {
    if !(atol >= 0.0 && atol.is_finite()) {
        return Err(format!("atol must be finite and non-negative, found {atol}"));
    }
    if !(0.0..1.0).contains(&rtol) {
        return Err(format!("rtol must be in [0, 1), found {rtol}"));
    }
    Ok(())
}
