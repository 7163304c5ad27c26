//! Thwaites' laminar boundary layer on a batch of marching lines, as graph operations, so the
//! friction it gives is differentiable with respect to the edge speeds, the station positions
//! and the viscosity (paper §5.6, `reference/paper-model-chain.md`).
//!
//! A *line* is one spanwise strip on one side of the body, marched from the stagnation line
//! (its first station) to the trailing edge (its last). The lines are a batch: every array is
//! `[n_lines, n_stations]`, row-major, one row per line.
//!
//! # Method
//! - Momentum thickness: `θ²(s) = 0.45 ν Ue⁻⁶ ∫₀ˢ Ue⁵ ds`. The integral is a cumulative sum (a
//!   [`linear_recurrence`] along the stations). By default each interval is integrated exactly
//!   for an edge speed linear between its stations, `Δs (a⁶ − b⁶)/(6(a − b)) =
//!   Δs (a + b)(a⁴ + a²b² + b⁴)/6` ([`ThwaitesQuadrature::LinearEdgeSpeed`]): at a stagnation
//!   point (`a = 0`, `Ue ≈ Ue′ s`) it gives the stagnation value `θ² = 0.075 ν/Ue′` at the very
//!   next station, where the reference's trapezoid (also offered) gives three times that.
//! - At the first station the integral form is 0/0 (`Ue = 0`, `∫ = 0`); it takes the
//!   stagnation-point limit `θ₀² = 0.075 ν/|dUe/ds|₀`, with `|g|` smoothed to
//!   `√(g² + g_f²)` so a line whose first station is not accelerating (a flat plate's leading
//!   edge) gets a finite, large `θ₀` instead of a division by zero.
//! - `λ = θ² (dUe/ds)/ν`, with `dUe/ds` from second-order three-point differences on the
//!   (possibly uneven) stations: central inside, one-sided at the two ends.
//! - Closures of Cebeci and Bradshaw, blended at `λ = 0` by `w = ½(1 + tanh(100 λ))`:
//!   `λ ≥ 0`: `H = 2.61 − 3.75λ + 5.24λ²`, `ℓ = 0.22 + 1.57λ − 1.8λ²`;
//!   `λ < 0`: `H = 2.088 + 0.0731/(λ + 0.14)`, `ℓ = 0.22 + 1.402λ + 0.018λ/(λ + 0.107)`.
//! - `c_f = 2νℓ/(Ue θ)`, smoothed to `c_f⁺ = ln(1 + e^{ρ c_f})/ρ` (`ρ = 1000`, the reference's
//!   KS form of `max(c_f, 0)`); `δ* = Hθ`; the kinematic wall shear `τ_w/ρ = ½ Ue² c_f⁺`.
//!
//! # No NaN, by construction
//! - Divisions by the edge speed use `Ue_f = u_f ln(1 + e^{Ue/u_f}) = Ue + u_f ln(1 + e^{−Ue/u_f})`
//!   (`u_f = 1e-6 m/s` by default), equal to `Ue` to rounding once `Ue > 40 u_f` and never below
//!   `u_f ln 2`, and Thwaites' integral gets `u_f⁵ Δs` per interval (a relative `(u_f/Ue)⁵`), so
//!   a rear stagnation point or a line at rest gives huge but finite `θ` and `λ`, not 0/0.
//! - The closures see `λ` clamped smoothly to `[−0.1, 0.25]` (softplus of sharpness 1000): the
//!   poles of `ℓ` (−0.107) and `H` (−0.14) stay out of reach, and past separation (−0.09) the
//!   friction saturates instead of diverging. The reported `λ` is the unclamped one.
//! - Inputs are checked when the program runs ([`BoundaryLayerCheck`]): a negative or
//!   non-finite edge speed, non-finite or non-increasing arc lengths and a viscosity that is not
//!   positive are errors naming the line and station ([`BoundaryLayerError`]).
//!
//! # Why fine-grained operations
//! The boundary layer is O(n) work with a handful of operations per station; a custom model
//! operation would need hand-written tangent and adjoint operations (and their own rules for
//! second derivatives) to save almost nothing. Composed from elementwise operations, slices,
//! concatenation and the linear recurrence, every derivative — to any order, forward and
//! reverse — comes from the operations' own tested rules, and the graph stays the same size
//! for any number of lines.
//!
//! # Panel grid
//! [`panel_stations`] maps per-line panel-centre speeds and panel lengths to the reference's
//! grid of two stations per panel (panel edges and centres) and [`panel_mean`] maps station
//! values back to panels (Simpson's rule over each panel), both as graph operations on arrays,
//! so the panel method calls them without any mesh type.

use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    arity, scale,
};
use anguilla_ops::{
    add, concat, div, linear_recurrence, mul, powi, reshape, shift, slice, softplus, sqrt, square, stack, sub, tanh,
};

/// Thwaites' λ at which the laminar boundary layer separates.
pub const SEPARATION_LAMBDA: f64 = -0.09;

/// How Thwaites' integral `∫ Ue⁵ ds` is taken over each interval between stations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ThwaitesQuadrature {
    /// Exact for an edge speed linear between stations: `Δs (a + b)(a⁴ + a²b² + b⁴)/6`.
    #[default]
    LinearEdgeSpeed,
    /// The trapezoid `Δs (a⁵ + b⁵)/2` of the reference code.
    Trapezoid,
}

/// Options of [`thwaites_boundary_layer`]; every field has the default of the module docs.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct BoundaryLayerOptions {
    /// Quadrature of Thwaites' integral.
    pub quadrature: ThwaitesQuadrature,
    /// KS sharpness ρ of the smooth `max(c_f, 0)` (1000 in the reference). Dimensionless. It
    /// raises `c_f` by `ln 2/ρ` at `c_f = 0` and by `e^{−ρ c_f}/ρ` above, e.g. +6 % at
    /// `c_f = 0.002`; the unsmoothed value is [`BoundaryLayer::skin_friction_raw`].
    pub friction_sharpness: f64,
    /// Scale of the tanh switch between the closures' two branches at `λ = 0` (100).
    pub closure_blend_scale: f64,
    /// Lower end of the smooth clamp of `λ` before the closures (−0.1, above ℓ's pole −0.107).
    pub lambda_min: f64,
    /// Upper end of the smooth clamp of `λ` before the closures (0.25, Thwaites' table's end).
    pub lambda_max: f64,
    /// Sharpness of the smooth clamp of `λ` (1000: the clamp moves `λ` by less than 5e-8 at
    /// separation).
    pub lambda_sharpness: f64,
    /// `u_f` in `Ue_f = u_f ln(1 + e^{Ue/u_f})`, the edge speed divided by, and in the `u_f⁵ Δs`
    /// added to each interval of Thwaites' integral, in m/s.
    pub edge_speed_floor_m_s: f64,
    /// `g_f` in `θ₀² = 0.075ν/√(g₀² + g_f²)`, in 1/s.
    pub stagnation_gradient_floor_per_s: f64,
}

impl Default for BoundaryLayerOptions {
    fn default() -> Self {
        BoundaryLayerOptions {
            quadrature: ThwaitesQuadrature::default(),
            friction_sharpness: 1000.0,
            closure_blend_scale: 100.0,
            lambda_min: -0.1,
            lambda_max: 0.25,
            lambda_sharpness: 1000.0,
            edge_speed_floor_m_s: 1e-6,
            stagnation_gradient_floor_per_s: 1e-6,
        }
    }
}

impl BoundaryLayerOptions {
    /// Checks that every option is usable.
    fn check(&self) -> Result<(), GraphError> {
        let positive = [
            ("friction_sharpness", self.friction_sharpness),
            ("closure_blend_scale", self.closure_blend_scale),
            ("lambda_sharpness", self.lambda_sharpness),
            ("edge_speed_floor_m_s", self.edge_speed_floor_m_s),
            ("stagnation_gradient_floor_per_s", self.stagnation_gradient_floor_per_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(GraphError::Invalid(format!(
                    "thwaites_boundary_layer: option {name} must be positive and finite, got {value}"
                )));
            }
        }
        // ℓ's pole is at −0.107 and the clamp overshoots its ends by ~ln 2/sharpness.
        let lowest = -0.107 + 2.0 / self.lambda_sharpness;
        if !(self.lambda_min > lowest && self.lambda_min < 0.0 && self.lambda_max > 0.0 && self.lambda_max.is_finite())
        {
            return Err(GraphError::Invalid(format!(
                "thwaites_boundary_layer: need {lowest:.4} < lambda_min < 0 < lambda_max (finite), got [{}, {}]",
                self.lambda_min, self.lambda_max
            )));
        }
        Ok(())
    }
}

/// The boundary layer of every line: graph variables of shape `[n_lines, n_stations]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoundaryLayer {
    /// Momentum thickness θ, m.
    pub momentum_thickness_m: VarId,
    /// Thwaites' pressure-gradient parameter `λ = θ² (dUe/ds)/ν`, unclamped. Dimensionless.
    pub pressure_gradient_parameter: VarId,
    /// Edge-speed gradient `dUe/ds` along the line, 1/s.
    pub edge_speed_gradient_per_s: VarId,
    /// Shape factor `H = δ*/θ` of the closure. Dimensionless.
    pub shape_factor: VarId,
    /// Shear parameter `ℓ = τ_w θ/(μ Ue)` of the closure. Dimensionless.
    pub shear_parameter: VarId,
    /// Skin-friction coefficient `c_f = 2νℓ/(Ue θ)`, unsmoothed (negative past separation).
    /// Dimensionless.
    pub skin_friction_raw: VarId,
    /// Skin-friction coefficient smoothed to `ln(1 + e^{ρ c_f})/ρ ≥ 0`. Dimensionless.
    pub skin_friction: VarId,
    /// Displacement thickness `δ* = Hθ`, m.
    pub displacement_thickness_m: VarId,
    /// Kinematic wall shear `τ_w/ρ = ½ Ue² c_f⁺` (smoothed; exactly 0 where `Ue = 0`), m²/s².
    /// Average this, not `c_f`, onto panels: `c_f` is referred to the local `Ue` and is large
    /// where `Ue` is small.
    pub kinematic_wall_shear_m2_s2: VarId,
}

/// Bad boundary-layer input, found when the program runs.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BoundaryLayerError {
    /// A station's edge speed or arc length is NaN or infinite.
    #[error("line {line}, station {station}: {quantity} is {value}")]
    NonFinite {
        /// What is not finite (`edge speed` or `arc length`).
        quantity: &'static str,
        /// Line (row) index.
        line: usize,
        /// Station (column) index.
        station: usize,
        /// The value found.
        value: f64,
    },
    /// A station's edge speed is negative (edge speeds are magnitudes).
    #[error("line {line}, station {station}: edge speed {value_m_s} m/s is negative")]
    NegativeEdgeSpeed {
        /// Line (row) index.
        line: usize,
        /// Station (column) index.
        station: usize,
        /// The value found, m/s.
        value_m_s: f64,
    },
    /// A station's arc length does not exceed the previous station's.
    #[error(
        "line {line}, station {station}: arc length {value_m} m does not exceed the previous station's {previous_m} m"
    )]
    ArcLengthNotIncreasing {
        /// Line (row) index.
        line: usize,
        /// Station (column) index.
        station: usize,
        /// The previous station's arc length, m.
        previous_m: f64,
        /// This station's arc length, m.
        value_m: f64,
    },
    /// The kinematic viscosity is not a positive finite number.
    #[error("kinematic viscosity {value_m2_s} m²/s is not positive and finite")]
    NonPositiveViscosity {
        /// The value found, m²/s.
        value_m2_s: f64,
    },
}

/// Checks boundary-layer input: `s_m` and `ue_m_s` row-major `[n_lines, n_stations]`, arc
/// lengths finite and strictly increasing along each line, edge speeds finite and `≥ 0`, the
/// kinematic viscosity positive and finite.
///
/// # Errors
/// The first violation, scanning line by line.
///
/// # Panics
/// If the slices are not both `n_lines · n_stations` long (a caller bug).
#[track_caller]
pub fn check_stations(
    s_m: &[f64],
    ue_m_s: &[f64],
    viscosity_m2_s: f64,
    n_lines: usize,
    n_stations: usize,
) -> Result<(), BoundaryLayerError> {
    assert!(
        s_m.len() == n_lines * n_stations && ue_m_s.len() == n_lines * n_stations,
        "check_stations: {} arc lengths and {} edge speeds for {n_lines} lines of {n_stations} stations",
        s_m.len(),
        ue_m_s.len()
    );
    if !(viscosity_m2_s.is_finite() && viscosity_m2_s > 0.0) {
        return Err(BoundaryLayerError::NonPositiveViscosity { value_m2_s: viscosity_m2_s });
    }
    for line in 0..n_lines {
        let row = line * n_stations..(line + 1) * n_stations;
        for (station, (&s, &ue)) in s_m[row.clone()].iter().zip(&ue_m_s[row.clone()]).enumerate() {
            if !s.is_finite() {
                return Err(BoundaryLayerError::NonFinite { quantity: "arc length", line, station, value: s });
            }
            if !ue.is_finite() {
                return Err(BoundaryLayerError::NonFinite { quantity: "edge speed", line, station, value: ue });
            }
            if ue < 0.0 {
                return Err(BoundaryLayerError::NegativeEdgeSpeed { line, station, value_m_s: ue });
            }
            if station > 0 {
                let previous_m = s_m[row.start + station - 1];
                if s <= previous_m {
                    return Err(BoundaryLayerError::ArcLengthNotIncreasing { line, station, previous_m, value_m: s });
                }
            }
        }
    }
    Ok(())
}

/// The identity on `(s_m, ue_m_s, viscosity_m2_s)` that checks them when the program runs
/// ([`check_stations`]), so bad input stops the run with an error naming the line and station
/// instead of flowing on as NaN.
///
/// # Rules
/// - evaluate: `(s, ue, ν) ↦ (s, ue, ν)` after [`check_stations`]; `EvalError` (domain) if it fails
/// - jvp: `(ṡ, u̇e, ν̇)` passed through
/// - vjp: `(s̄, ūe, ν̄)` passed through
#[derive(Clone, Debug, PartialEq)]
pub struct BoundaryLayerCheck;

impl Op for BoundaryLayerCheck {
    fn name(&self) -> &'static str {
        "boundary_layer_check"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [s, ue, nu] = arity::<3>(self, inputs)?;
        if s.rank() != 2 || s != ue {
            return Err(ShapeError::new(format!(
                "arc lengths and edge speeds must both be [n_lines, n_stations], got {s} and {ue}"
            )));
        }
        if s[1] < 3 {
            return Err(ShapeError::new(format!("need at least 3 stations per line, got {}", s[1])));
        }
        if nu.rank() != 0 {
            return Err(ShapeError::new(format!("kinematic viscosity must be a scalar, got {nu}")));
        }
        Ok(vec![s.clone(), ue.clone(), nu.clone()])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (n_lines, n_stations) = (x[0].shape[0], x[0].shape[1]);
        check_stations(x[0].data, x[1].data, x[2].data[0], n_lines, n_stations)
            .map_err(|e| EvalError::domain(e.to_string()))?;
        for (out, input) in y.iter_mut().zip(x) {
            out.data.copy_from_slice(input.data);
        }
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Ok(x_dot.to_vec())
    }
    fn vjp(&self, _: &mut Graph, _: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Ok(y_bar.iter().zip(wanted).map(|(&t, &w)| if w { t } else { None }).collect())
    }
    fn dependence(&self, output: usize, input: usize, _: &[Shape]) -> Dependence {
        if output == input { Dependence::Diagonal } else { Dependence::Independent }
    }
    fn local_jacobian(
        &self,
        _: usize,
        _: usize,
        _: &[ArrayRef<'_>],
        _: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        values.fill(1.0);
        Some(Ok(()))
    }
}

/// Stations `start..stop` of every line (`[n_lines, stop − start]`).
#[track_caller]
fn stations(g: &mut Graph, x: VarId, start: usize, stop: usize) -> Result<VarId, GraphError> {
    slice(g, x, 1, start, stop, 1)
}

/// `c0 + c1·x + c2·x²` by Horner's rule.
#[track_caller]
fn quadratic(g: &mut Graph, x: VarId, [c0, c1, c2]: [f64; 3]) -> Result<VarId, GraphError> {
    let t = scale(g, x, c2)?;
    let t = shift(g, t, c1)?;
    let t = mul(g, t, x)?;
    shift(g, t, c0)
}

/// `Σ_k c_k·u_k` for coefficient and value arrays of one shape.
#[track_caller]
fn weighted_sum(g: &mut Graph, terms: &[(VarId, VarId)]) -> Result<VarId, GraphError> {
    let mut total = mul(g, terms[0].0, terms[0].1)?;
    for &(c, u) in &terms[1..] {
        let cu = mul(g, c, u)?;
        total = add(g, total, cu)?;
    }
    Ok(total)
}

/// Second-order three-point `du/ds` on uneven stations, `[n_lines, n]`, from the values `u`
/// (`[n_lines, n]`) and the intervals `h` (`[n_lines, n − 1]`): central inside, one-sided at
/// both ends (the weights of the quadratic through the three nearest stations).
#[track_caller]
fn station_gradient(g: &mut Graph, u: VarId, h: VarId, n: usize) -> Result<VarId, GraphError> {
    // Interior k: h1 = s_k − s_{k−1}, h2 = s_{k+1} − s_k;
    // u'_k = −h2/(h1(h1+h2)) u_{k−1} + (h2 − h1)/(h1 h2) u_k + h1/(h2(h1+h2)) u_{k+1}.
    let h1 = stations(g, h, 0, n - 2)?;
    let h2 = stations(g, h, 1, n - 1)?;
    let sum = add(g, h1, h2)?;
    let h1h2 = mul(g, h1, h2)?;
    let h1s = mul(g, h1, sum)?;
    let h2s = mul(g, h2, sum)?;
    let c_minus = div(g, h2, h1s)?;
    let c_minus = scale(g, c_minus, -1.0)?;
    let diff = sub(g, h2, h1)?;
    let c_centre = div(g, diff, h1h2)?;
    let c_plus = div(g, h1, h2s)?;
    let u_minus = stations(g, u, 0, n - 2)?;
    let u_centre = stations(g, u, 1, n - 1)?;
    let u_plus = stations(g, u, 2, n)?;
    let interior = weighted_sum(g, &[(c_minus, u_minus), (c_centre, u_centre), (c_plus, u_plus)])?;

    // First station, from stations 0, 1, 2 (h1, h2 the first two intervals):
    // u'_0 = −(2h1+h2)/(h1(h1+h2)) u_0 + (h1+h2)/(h1 h2) u_1 − h1/(h2(h1+h2)) u_2.
    let (a1, a2) = (stations(g, h, 0, 1)?, stations(g, h, 1, 2)?);
    let first = {
        let sum = add(g, a1, a2)?;
        let two_a1 = scale(g, a1, 2.0)?;
        let num0 = add(g, two_a1, a2)?;
        let den0 = mul(g, a1, sum)?;
        let c0 = div(g, num0, den0)?;
        let c0 = scale(g, c0, -1.0)?;
        let den1 = mul(g, a1, a2)?;
        let c1 = div(g, sum, den1)?;
        let den2 = mul(g, a2, sum)?;
        let c2 = div(g, a1, den2)?;
        let c2 = scale(g, c2, -1.0)?;
        let u0 = stations(g, u, 0, 1)?;
        let u1 = stations(g, u, 1, 2)?;
        let u2 = stations(g, u, 2, 3)?;
        weighted_sum(g, &[(c0, u0), (c1, u1), (c2, u2)])?
    };

    // Last station, from stations n−3, n−2, n−1 (h1, h2 the last two intervals):
    // u'_{n−1} = h2/(h1(h1+h2)) u_{n−3} − (h1+h2)/(h1 h2) u_{n−2} + (h1+2h2)/(h2(h1+h2)) u_{n−1}.
    let (b1, b2) = (stations(g, h, n - 3, n - 2)?, stations(g, h, n - 2, n - 1)?);
    let last = {
        let sum = add(g, b1, b2)?;
        let den0 = mul(g, b1, sum)?;
        let c0 = div(g, b2, den0)?;
        let den1 = mul(g, b1, b2)?;
        let c1 = div(g, sum, den1)?;
        let c1 = scale(g, c1, -1.0)?;
        let two_b2 = scale(g, b2, 2.0)?;
        let num2 = add(g, b1, two_b2)?;
        let den2 = mul(g, b2, sum)?;
        let c2 = div(g, num2, den2)?;
        let u0 = stations(g, u, n - 3, n - 2)?;
        let u1 = stations(g, u, n - 2, n - 1)?;
        let u2 = stations(g, u, n - 1, n)?;
        weighted_sum(g, &[(c0, u0), (c1, u1), (c2, u2)])?
    };
    concat(g, &[first, interior, last], 1)
}

/// `∫ Ue⁵ ds` over each interval between stations, `[n_lines, n − 1]`, from the edge speeds at
/// its two ends `a`, `b` and its length `h`.
#[track_caller]
fn interval_integrals(
    g: &mut Graph,
    a: VarId,
    b: VarId,
    h: VarId,
    quadrature: ThwaitesQuadrature,
) -> Result<VarId, GraphError> {
    let per_length = match quadrature {
        ThwaitesQuadrature::LinearEdgeSpeed => {
            // (a⁶ − b⁶)/(6(a − b)) = (a + b)(a⁴ + a²b² + b⁴)/6, with no cancellation for a ≈ b.
            let a2 = square(g, a)?;
            let b2 = square(g, b)?;
            let a4 = square(g, a2)?;
            let b4 = square(g, b2)?;
            let a2b2 = mul(g, a2, b2)?;
            let quartic = add(g, a4, a2b2)?;
            let quartic = add(g, quartic, b4)?;
            let ab = add(g, a, b)?;
            let p = mul(g, ab, quartic)?;
            scale(g, p, 1.0 / 6.0)?
        }
        ThwaitesQuadrature::Trapezoid => {
            let a5 = powi(g, a, 5)?;
            let b5 = powi(g, b, 5)?;
            let p = add(g, a5, b5)?;
            scale(g, p, 0.5)?
        }
    };
    mul(g, per_length, h)
}

/// `lo + softplus(k(x − lo))/k`, then `hi − softplus(k(hi − y))/k`: `x` clamped smoothly to
/// `[lo, hi]`.
#[track_caller]
fn smooth_clamp(g: &mut Graph, x: VarId, lo: f64, hi: f64, k: f64) -> Result<VarId, GraphError> {
    let t = shift(g, x, -lo)?;
    let t = scale(g, t, k)?;
    let t = softplus(g, t)?;
    let t = scale(g, t, 1.0 / k)?;
    let above_lo = shift(g, t, lo)?;
    let t = scale(g, above_lo, -k)?;
    let t = shift(g, t, k * hi)?;
    let t = softplus(g, t)?;
    let t = scale(g, t, -1.0 / k)?;
    shift(g, t, hi)
}

/// The Cebeci–Bradshaw closures `(H(λ), ℓ(λ))`, the two branches blended at `λ = 0` by
/// `w = ½(1 + tanh(blend·λ))`. `λ` must stay above −0.107 (ℓ's pole).
#[track_caller]
fn closures(g: &mut Graph, lambda: VarId, blend: f64) -> Result<(VarId, VarId), GraphError> {
    let h_favourable = quadratic(g, lambda, [2.61, -3.75, 5.24])?;
    let l_favourable = quadratic(g, lambda, [0.22, 1.57, -1.8])?;
    let to_h_pole = shift(g, lambda, 0.14)?;
    let h_adverse = {
        let c = g.scalar(0.0731);
        let t = div(g, c, to_h_pole)?;
        shift(g, t, 2.088)?
    };
    let l_adverse = {
        let to_l_pole = shift(g, lambda, 0.107)?;
        let t = div(g, lambda, to_l_pole)?;
        let t = scale(g, t, 0.018)?;
        let linear = scale(g, lambda, 1.402)?;
        let t = add(g, t, linear)?;
        shift(g, t, 0.22)?
    };
    let w = scale(g, lambda, blend)?;
    let w = tanh(g, w)?;
    let w = scale(g, w, 0.5)?;
    let w = shift(g, w, 0.5)?;
    let blended = |g: &mut Graph, favourable: VarId, adverse: VarId| -> Result<VarId, GraphError> {
        let d = sub(g, favourable, adverse)?;
        let wd = mul(g, w, d)?;
        add(g, adverse, wd)
    };
    let h = blended(g, h_favourable, h_adverse)?;
    let l = blended(g, l_favourable, l_adverse)?;
    Ok((h, l))
}

/// Adds Thwaites' boundary layer of a batch of lines.
///
/// `s_m` is the arc length of every station along its line (`[n_lines, n_stations]`, strictly
/// increasing; its origin is the line's first station, the stagnation line), `ue_m_s` the edge
/// speed there (same shape, `≥ 0`), `viscosity_m2_s` the kinematic viscosity (shape `[]`). All
/// three are ordinary graph variables, so derivatives flow to each. See the module docs for the
/// method and how it stays finite.
///
/// # Errors
/// [`GraphError::Shape`] when the shapes differ, are not `[n_lines, n_stations]` with at least
/// 3 stations, or the viscosity is not a scalar; [`GraphError::Invalid`] for unusable options.
/// When the program runs: the `boundary_layer_check` operation fails with the
/// [`BoundaryLayerError`] message for bad values.
#[track_caller]
pub fn thwaites_boundary_layer(
    g: &mut Graph,
    s_m: VarId,
    ue_m_s: VarId,
    viscosity_m2_s: VarId,
    options: &BoundaryLayerOptions,
) -> Result<BoundaryLayer, GraphError> {
    options.check()?;
    let checked = g.apply(BoundaryLayerCheck, &[s_m, ue_m_s, viscosity_m2_s])?;
    let (s, ue, nu) = (checked[0], checked[1], checked[2]);
    let n = g.shape(s)[1];

    let s_next = stations(g, s, 1, n)?;
    let s_prev = stations(g, s, 0, n - 1)?;
    let h = sub(g, s_next, s_prev)?;
    let ue_floored = {
        let u_f = options.edge_speed_floor_m_s;
        let t = scale(g, ue, 1.0 / u_f)?;
        let t = softplus(g, t)?;
        scale(g, t, u_f)?
    };
    let gradient = station_gradient(g, ue, h, n)?;

    // θ²/ν at stations 1.. from Thwaites' integral; at station 0 the stagnation limit.
    let b = stations(g, ue_floored, 1, n)?;
    // The raw speeds keep the floor out of the integral (where it would bias the first
    // interval by u_f/Ue); `u_f⁵ Δs` keeps the integral positive on a line at rest.
    let a_raw = stations(g, ue, 0, n - 1)?;
    let b_raw = stations(g, ue, 1, n)?;
    let pieces = interval_integrals(g, a_raw, b_raw, h, options.quadrature)?;
    let floor_pieces = scale(g, h, options.edge_speed_floor_m_s.powi(5))?;
    let pieces = add(g, pieces, floor_pieces)?;
    let ones = g.constant(anguilla_graph::Array::filled(g.shape(pieces).clone(), 1.0));
    let integral = linear_recurrence(g, ones, pieces, 1, false)?;
    let b6 = powi(g, b, 6)?;
    let downstream = div(g, integral, b6)?;
    let downstream = scale(g, downstream, 0.45)?;
    let stagnation = {
        let g0 = stations(g, gradient, 0, 1)?;
        let g0_sq = square(g, g0)?;
        let g0_sq = shift(g, g0_sq, options.stagnation_gradient_floor_per_s.powi(2))?;
        let g0_abs = sqrt(g, g0_sq)?;
        let c = g.scalar(0.075);
        div(g, c, g0_abs)?
    };
    let theta_sq_per_nu = concat(g, &[stagnation, downstream], 1)?;

    let lambda = mul(g, theta_sq_per_nu, gradient)?;
    let theta_sq = mul(g, theta_sq_per_nu, nu)?;
    let theta = sqrt(g, theta_sq)?;
    let clamped = smooth_clamp(g, lambda, options.lambda_min, options.lambda_max, options.lambda_sharpness)?;
    let (shape_factor, shear) = closures(g, clamped, options.closure_blend_scale)?;

    let cf_raw = {
        let num = mul(g, shear, nu)?;
        let num = scale(g, num, 2.0)?;
        let den = mul(g, ue_floored, theta)?;
        div(g, num, den)?
    };
    let rho = options.friction_sharpness;
    let cf = {
        let t = scale(g, cf_raw, rho)?;
        let t = softplus(g, t)?;
        scale(g, t, 1.0 / rho)?
    };
    let delta_star = mul(g, shape_factor, theta)?;
    let wall_shear = {
        let u2 = square(g, ue)?;
        let t = mul(g, u2, cf)?;
        scale(g, t, 0.5)?
    };
    Ok(BoundaryLayer {
        momentum_thickness_m: theta,
        pressure_gradient_parameter: lambda,
        edge_speed_gradient_per_s: gradient,
        shape_factor,
        shear_parameter: shear,
        skin_friction_raw: cf_raw,
        skin_friction: cf,
        displacement_thickness_m: delta_star,
        kinematic_wall_shear_m2_s2: wall_shear,
    })
}

/// Where a line's laminar boundary layer separates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaminarSeparation {
    /// The first station with `λ ≤ −0.09`.
    pub station: usize,
    /// The arc length where `λ` crosses −0.09 between that station and the one before, m: the
    /// root of the quadratic through that station and the two before it (the two after it when
    /// it is the second station), or the first station's arc length when that one already has
    /// `λ ≤ −0.09`.
    pub arc_length_m: f64,
}

/// The root of the quadratic through `(s[i], l[i])` for `i` in `points` where it crosses
/// `level` inside `[s[lo], s[lo + 1]]` (which brackets it), by bisection.
fn quadratic_crossing(s: &[f64], l: &[f64], points: [usize; 3], lo: usize, level: f64) -> f64 {
    let [i, j, k] = points;
    let q = |x: f64| {
        l[i] * (x - s[j]) * (x - s[k]) / ((s[i] - s[j]) * (s[i] - s[k]))
            + l[j] * (x - s[i]) * (x - s[k]) / ((s[j] - s[i]) * (s[j] - s[k]))
            + l[k] * (x - s[i]) * (x - s[j]) / ((s[k] - s[i]) * (s[k] - s[j]))
            - level
    };
    let (mut a, mut b) = (s[lo], s[lo + 1]);
    // q(a) > 0 ≥ q(b): λ at the bracket's ends are the data the quadratic passes through.
    for _ in 0..200 {
        let mid = 0.5 * (a + b);
        if mid <= a || mid >= b {
            break;
        }
        if q(mid) > 0.0 { a = mid } else { b = mid }
    }
    0.5 * (a + b)
}

/// The laminar separation point of every line (`None` where `λ` stays above −0.09), from the
/// values of the arc lengths and of [`BoundaryLayer::pressure_gradient_parameter`] after a run
/// (row-major `[n_lines, n_stations]`). Data, not a graph variable: it is not differentiated.
///
/// The crossing is interpolated quadratically (see [`LaminarSeparation`]): λ bends down
/// steeply towards separation, and a straight line between stations places the crossing early
/// (0.16° on a cylinder with 6° between stations).
///
/// # Panics
/// If the slices are not both `n_lines · n_stations` long (a caller bug).
#[track_caller]
pub fn laminar_separation(
    s_m: &[f64],
    lambda: &[f64],
    n_lines: usize,
    n_stations: usize,
) -> Vec<Option<LaminarSeparation>> {
    assert!(
        s_m.len() == n_lines * n_stations && lambda.len() == n_lines * n_stations,
        "laminar_separation: {} arc lengths and {} values of λ for {n_lines} lines of {n_stations} stations",
        s_m.len(),
        lambda.len()
    );
    (0..n_lines)
        .map(|line| {
            let s = &s_m[line * n_stations..(line + 1) * n_stations];
            let l = &lambda[line * n_stations..(line + 1) * n_stations];
            let station = l.iter().position(|&v| v <= SEPARATION_LAMBDA)?;
            let arc_length_m = match station {
                0 => s[0],
                // Upstream points where there are two: downstream λ may already be the huge
                // values of a rear stagnation point.
                k if k >= 2 => quadratic_crossing(s, l, [k - 2, k - 1, k], k - 1, SEPARATION_LAMBDA),
                k if k + 1 < n_stations => quadratic_crossing(s, l, [k - 1, k, k + 1], k - 1, SEPARATION_LAMBDA),
                k => {
                    let t = (l[k - 1] - SEPARATION_LAMBDA) / (l[k - 1] - l[k]);
                    s[k - 1] + t * (s[k] - s[k - 1])
                }
            };
            Some(LaminarSeparation { station, arc_length_m })
        })
        .collect()
}

/// The boundary-layer stations of a panel line: graph variables of shape
/// `[n_lines, 2·n_panels + 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PanelStations {
    /// Arc length of each station from the line's first panel edge, m.
    pub s_m: VarId,
    /// Edge speed at each station, m/s.
    pub ue_m_s: VarId,
}

/// Maps per-panel edge speeds to the reference's boundary-layer grid of two stations per
/// panel: station `2j` is the leading edge of panel `j` (from the stagnation line), station
/// `2j + 1` its centre, station `2·n_panels` the trailing edge of the last panel.
///
/// `panel_speed_m_s` (`[n_lines, n_panels]`) is the speed at each panel centre, panels ordered
/// from the stagnation line to the trailing edge; `panel_length_m` (same shape) the length of
/// each panel along the line. Speeds at interior edges are the mean of the two panels'; at the
/// first edge `stagnation_speed_m_s` (`[n_lines]`, zero when `None`: a stagnation point), at the
/// last edge `trailing_speed_m_s` (`[n_lines]`, the last panel's speed when `None`).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not fit.
#[track_caller]
pub fn panel_stations(
    g: &mut Graph,
    panel_speed_m_s: VarId,
    panel_length_m: VarId,
    stagnation_speed_m_s: Option<VarId>,
    trailing_speed_m_s: Option<VarId>,
) -> Result<PanelStations, GraphError> {
    let shape = g.shape(panel_speed_m_s).clone();
    if shape.rank() != 2 || shape[1] == 0 || g.shape(panel_length_m) != &shape {
        return Err(g.shape_error(
            "panel_stations",
            format!(
                "panel speeds and lengths must both be [n_lines, n_panels] with n_panels ≥ 1, got {} and {}",
                shape,
                g.shape(panel_length_m)
            ),
        ));
    }
    let (n_lines, n_panels) = (shape[0], shape[1]);
    for (what, end) in [("stagnation", stagnation_speed_m_s), ("trailing", trailing_speed_m_s)] {
        if let Some(v) = end
            && g.shape(v).dims() != [n_lines]
        {
            return Err(g.shape_error(
                "panel_stations",
                format!("{what} speeds must be [n_lines] = [{n_lines}], got {}", g.shape(v)),
            ));
        }
    }
    let column = Shape::new([n_lines, 1]);
    // Interleaves `edges` [n_lines, n_panels] (leading edges) and `centres` into
    // [n_lines, 2·n_panels], then appends `last` [n_lines, 1].
    let interleave = |g: &mut Graph, edges: VarId, centres: VarId, last: VarId| -> Result<VarId, GraphError> {
        let pairs = stack(g, &[edges, centres], 2)?;
        let pairs = reshape(g, pairs, [n_lines, 2 * n_panels])?;
        concat(g, &[pairs, last], 1)
    };

    let ones = g.constant(anguilla_graph::Array::filled(shape.clone(), 1.0));
    let trailing_edges = linear_recurrence(g, ones, panel_length_m, 1, false)?;
    let zero_column = g.constant(anguilla_graph::Array::zeros(column.clone()));
    let edges = if n_panels > 1 {
        let inner = stations(g, trailing_edges, 0, n_panels - 1)?;
        concat(g, &[zero_column, inner], 1)?
    } else {
        zero_column
    };
    let half = scale(g, panel_length_m, 0.5)?;
    let centres = add(g, edges, half)?;
    let end = stations(g, trailing_edges, n_panels - 1, n_panels)?;
    let s_m = interleave(g, edges, centres, end)?;

    let first = match stagnation_speed_m_s {
        Some(v) => reshape(g, v, column.clone())?,
        None => g.constant(anguilla_graph::Array::zeros(column.clone())),
    };
    let last = match trailing_speed_m_s {
        Some(v) => reshape(g, v, column.clone())?,
        None => stations(g, panel_speed_m_s, n_panels - 1, n_panels)?,
    };
    let edge_speeds = if n_panels > 1 {
        let left = stations(g, panel_speed_m_s, 0, n_panels - 1)?;
        let right = stations(g, panel_speed_m_s, 1, n_panels)?;
        let mean = add(g, left, right)?;
        let mean = scale(g, mean, 0.5)?;
        concat(g, &[first, mean], 1)?
    } else {
        first
    };
    let ue_m_s = interleave(g, edge_speeds, panel_speed_m_s, last)?;
    Ok(PanelStations { s_m, ue_m_s })
}

/// The mean over each panel of a station quantity on the grid of [`panel_stations`]
/// (`[n_lines, 2·n_panels + 1]` → `[n_lines, n_panels]`), by Simpson's rule over the panel's
/// leading edge, centre and trailing edge: `(q_{2j} + 4q_{2j+1} + q_{2j+2})/6`.
///
/// # Errors
/// [`GraphError::Shape`] when `station_values` is not `[n_lines, 2·n_panels + 1]`.
#[track_caller]
pub fn panel_mean(g: &mut Graph, station_values: VarId) -> Result<VarId, GraphError> {
    let shape = g.shape(station_values).clone();
    if shape.rank() != 2 || shape[1] < 3 || shape[1].is_multiple_of(2) {
        return Err(g.shape_error(
            "panel_mean",
            format!("station values must be [n_lines, 2·n_panels + 1] with n_panels ≥ 1, got {shape}"),
        ));
    }
    let n = shape[1];
    let leading = slice(g, station_values, 1, 0, n - 1, 2)?;
    let centre = slice(g, station_values, 1, 1, n - 1, 2)?;
    let trailing = slice(g, station_values, 1, 2, n, 2)?;
    let ends = add(g, leading, trailing)?;
    let centre4 = scale(g, centre, 4.0)?;
    let total = add(g, ends, centre4)?;
    scale(g, total, 1.0 / 6.0)
}
