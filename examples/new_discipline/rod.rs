// The rod model: a heated rod with temperature-dependent conductivity (kernel.rs, op.rs) and a
// B-spline cross-section, each time step an implicit residual solved by Newton, the steps a
// `scan`, then its derivative check and its optimization.
//
// The rod (length L, nodes i = 0..n at x_i = i·Δx) is heated at x = 0 by a prescribed heat
// history Q(t) and loses heat at x = L through a sink conductance G. Temperatures are rises
// above the surroundings (K). Face f between nodes f and f + 1 carries the flux
//     q_f = k(T̄_f)·A_f·(T_f − T_{f+1})/Δx,   k(T) = k0·(1 + β·T),   T̄_f = (T_f + T_{f+1})/2,
// and backward Euler makes each time step the nonlinear system
//     R_i(T) = C_i·(T_i − T_i^old)/Δt − (q_{i−1} − q_i) − Q·δ_{i0} + G·T_i·δ_{i,n−1} = 0,
// with node capacities C_i = ρc·Δx·(A_{i−1} + A_i)/2.

use super::kernel::Conductivity;
use super::op::{RodConduction, rod_conduction};
use anguilla_graph::{
    Array, Bounds, CheckOptions, CheckReport, EvalError, Graph, GraphError, Program, ScanOptions, StepOutputs, VarId,
    check_derivatives, implicit, scale, scan,
};
use anguilla_models::geometry::{BasisMatrix, GeometryError, KnotVector, basis_sparse};
use anguilla_ops::{SparseMatrix, add, mul, slice, sparse_mat_vec, sub, sum_all};
use anguilla_solvers::{Iteration, OptimizeError, Problem, SqpOptions, SqpReport, implicit_options, sqp};

// ---------------------------------------------------------------------------------------------
// The rod: plain data, validated where it enters.
// ---------------------------------------------------------------------------------------------

/// Why a rod model could not be built, checked or optimized.
#[derive(Debug, thiserror::Error)]
pub enum RodError {
    /// A rod parameter out of range: which one, and why.
    #[error("rod: {parameter}: {message}")]
    InvalidRod {
        /// The field of [`Rod`].
        parameter: &'static str,
        /// What was expected and what was found.
        message: String,
    },
    /// Building the graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running it failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The B-spline of the radius is invalid.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The optimization problem is invalid.
    #[error(transparent)]
    Optimize(#[from] OptimizeError),
}

/// A heated rod and its design problem.
#[derive(Clone, Debug, PartialEq)]
pub struct Rod {
    /// Length, m.
    pub length_m: f64,
    /// Number of nodes (at least 3).
    pub n_nodes: usize,
    /// Conductivity law.
    pub conductivity: Conductivity,
    /// Volumetric heat capacity ρc, J/(m³·K).
    pub heat_capacity_j_per_m3_k: f64,
    /// Conductance from the far end to the sink, W/K.
    pub sink_conductance_w_per_k: f64,
    /// Number of B-spline control radii along the rod.
    pub n_radius_ctrl: usize,
    /// Degree of the radius B-spline.
    pub radius_degree: usize,
    /// Initial design: every control radius, m.
    pub start_radius_m: f64,
    /// Bounds on the control radii, m.
    pub radius_bounds_m: [f64; 2],
    /// Time step, s.
    pub dt_s: f64,
    /// Heat input at x = 0 during each step, W (one value per step).
    pub heat_w: Vec<f64>,
    /// Largest allowed temperature rise of the heated end at the final time, K.
    pub max_rise_k: f64,
}

impl Default for Rod {
    /// An aluminium-like rod, 0.2 m long, heated by 5 W ramped up over 600 s, for 1800 s.
    fn default() -> Self {
        let n_steps = 12;
        let heat_w = (0..n_steps).map(|k| 5.0 * ((k + 1) as f64 / 4.0).min(1.0)).collect();
        Rod {
            length_m: 0.2,
            n_nodes: 17,
            conductivity: Conductivity { k0_w_per_m_k: 200.0, beta_per_k: 4e-3 },
            heat_capacity_j_per_m3_k: 2.4e6,
            sink_conductance_w_per_k: 0.5,
            n_radius_ctrl: 4,
            radius_degree: 2,
            start_radius_m: 8e-3,
            radius_bounds_m: [1e-3, 15e-3],
            dt_s: 150.0,
            heat_w,
            max_rise_k: 40.0,
        }
    }
}

impl Rod {
    /// Checks every field.
    ///
    /// # Errors
    /// [`RodError::InvalidRod`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), RodError> {
        let bad = |parameter: &'static str, message: String| Err(RodError::InvalidRod { parameter, message });
        let positive = [
            ("length_m", self.length_m),
            ("conductivity.k0_w_per_m_k", self.conductivity.k0_w_per_m_k),
            ("heat_capacity_j_per_m3_k", self.heat_capacity_j_per_m3_k),
            ("sink_conductance_w_per_k", self.sink_conductance_w_per_k),
            ("start_radius_m", self.start_radius_m),
            ("dt_s", self.dt_s),
            ("max_rise_k", self.max_rise_k),
        ];
        for (parameter, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return bad(parameter, format!("must be positive and finite, found {v}"));
            }
        }
        if !self.conductivity.beta_per_k.is_finite() {
            return bad("conductivity.beta_per_k", format!("must be finite, found {}", self.conductivity.beta_per_k));
        }
        if self.n_nodes < 3 {
            return bad("n_nodes", format!("needs at least 3 nodes, found {}", self.n_nodes));
        }
        if self.n_radius_ctrl <= self.radius_degree {
            return bad(
                "n_radius_ctrl",
                format!("{} control radii cannot carry a degree-{} B-spline", self.n_radius_ctrl, self.radius_degree),
            );
        }
        let [lo, hi] = self.radius_bounds_m;
        if !(lo > 0.0 && lo <= self.start_radius_m && self.start_radius_m <= hi && hi.is_finite()) {
            return bad("radius_bounds_m", format!("need 0 < {lo} ≤ start {} ≤ {hi}", self.start_radius_m));
        }
        if self.heat_w.is_empty() || self.heat_w.iter().any(|q| !q.is_finite()) {
            return bad("heat_w", "needs at least one step and finite values".into());
        }
        Ok(())
    }

    /// Node spacing Δx, m.
    pub fn dx_m(&self) -> f64 {
        self.length_m / (self.n_nodes - 1) as f64
    }

    /// The conduction operation of this rod.
    pub fn conduction(&self) -> RodConduction {
        RodConduction { conductivity: self.conductivity, dx_m: self.dx_m() }
    }
}

// ---------------------------------------------------------------------------------------------
// 2. One time step: an implicit residual solved by Newton.
// ---------------------------------------------------------------------------------------------

/// The backward-Euler heat balance of one step, `R(T) = C·(T − T_old)/Δt − c(T, A) − Q·e₀ +
/// G·T·e_{n−1}` (W), built from the conduction operation and standard operations.
///
/// # Errors
/// Shape errors from the builders.
pub fn step_residual(
    s: &mut Graph,
    rod: &Rod,
    t_k: VarId,
    [area_m2, capacity_j_per_k, t_old_k, heat_w]: [VarId; 4],
) -> Result<VarId, GraphError> {
    let n = rod.n_nodes;
    let mut heated = vec![0.0; n];
    heated[0] = 1.0;
    let mut sink = vec![0.0; n];
    sink[n - 1] = rod.sink_conductance_w_per_k;
    let heated = s.constant(Array::vector(heated));
    let sink_w_per_k = s.constant(Array::vector(sink));

    let conducted_w = rod_conduction(s, &rod.conduction(), t_k, area_m2)?;
    let rise_k = sub(s, t_k, t_old_k)?;
    let stored_j = mul(s, capacity_j_per_k, rise_k)?;
    let stored_w = scale(s, stored_j, 1.0 / rod.dt_s)?;
    let inflow_w = mul(s, heat_w, heated)?;
    let sunk_w = mul(s, t_k, sink_w_per_k)?;
    let r = sub(s, stored_w, conducted_w)?;
    let r = sub(s, r, inflow_w)?;
    add(s, r, sunk_w)
}

/// The temperatures at the end of a step: `R(T) = 0` solved by Newton, warm-started from the
/// previous step's solution.
///
/// # Errors
/// Graph errors from building the residual.
pub fn step_temperature(s: &mut Graph, rod: &Rod, params: [VarId; 4]) -> Result<VarId, GraphError> {
    let guess = Array::zeros(vec![rod.n_nodes]);
    let t = implicit(
        s,
        &params,
        &[guess],
        |r, y, p| Ok(vec![step_residual(r, rod, y[0], [p[0], p[1], p[2], p[3]])?]),
        implicit_options("rod_step"),
    )?;
    Ok(t[0])
}

// ---------------------------------------------------------------------------------------------
// 3. The time loop.
// ---------------------------------------------------------------------------------------------

/// The whole model as a graph, with its design variable, objective and constraint marked.
pub struct RodGraph {
    /// The graph.
    pub g: Graph,
    /// Design variable: control radii, m (shape `(n_radius_ctrl,)`).
    pub radius_ctrl_m: VarId,
    /// Input: heat at x = 0 per step, W (shape `(n_steps,)`).
    pub heat_w: VarId,
    /// Temperature rise at the final time, K (shape `(n_nodes,)`).
    pub temperature_k: VarId,
    /// Temperature rise of the heated end after each step, K (shape `(n_steps,)`).
    pub heated_end_k: VarId,
    /// Constraint: the heated end's rise at the final time, K (scalar).
    pub final_heated_end_k: VarId,
    /// Objective: the rod's volume, m³ (scalar).
    pub volume_m3: VarId,
}

/// Element 0 of `t` as a scalar.
///
/// # Errors
/// A shape error when `t` is not a non-empty vector.
pub fn first_element(g: &mut Graph, t: VarId) -> Result<VarId, GraphError> {
    let head = slice(g, t, 0, 0, 1, 1)?;
    sum_all(g, head)
}

/// Builds the rod model: geometry, the time loop of implicit steps, and the optimization marks
/// (minimize the volume, in cm³, with the heated end at most `max_rise_k` at the final time).
///
/// # Errors
/// [`RodError::InvalidRod`] for an invalid rod; graph errors.
pub fn build_rod(rod: &Rod) -> Result<RodGraph, RodError> {
    rod.validate()?;
    let n_steps = rod.heat_w.len();
    let mut g = Graph::new();
    let radius_ctrl_m = g.input_with("radius_ctrl_m", Array::filled(vec![rod.n_radius_ctrl], rod.start_radius_m));
    let heat_w = g.input_with("heat_w", Array::vector(rod.heat_w.clone()));
    let [area_m2, capacity_j_per_k, volume_m3] = rod_geometry(&mut g, rod, radius_ctrl_m)?;
    let start_k = g.constant(Array::zeros(vec![rod.n_nodes]));
    let outs = scan(
        &mut g,
        &[start_k],
        &[heat_w],
        &[area_m2, capacity_j_per_k],
        n_steps,
        |s, carry, x, p| {
            let t_k = step_temperature(s, rod, [p[0], p[1], carry[0], x[0]])?;
            let heated_k = first_element(s, t_k)?;
            Ok(StepOutputs { carry: vec![t_k], outputs: vec![heated_k] })
        },
        ScanOptions::new("rod_transient", 4),
    )?;
    let temperature_k = g.set_name(outs[0], "temperature_k");
    let heated_end_k = g.set_name(outs[1], "heated_end_k");
    let final_heated_end_k = first_element(&mut g, temperature_k)?;
    g.set_name(final_heated_end_k, "final_heated_end_k");

    let [lo, hi] = rod.radius_bounds_m;
    g.mark_design_variable(radius_ctrl_m, Bounds::new().lower(lo).upper(hi).scaler(1e3))?;
    g.mark_objective(volume_m3, 1e6, 0.0)?;
    g.mark_constraint(final_heated_end_k, Bounds::new().upper(rod.max_rise_k).scaler(1.0 / rod.max_rise_k))?;
    Ok(RodGraph { g, radius_ctrl_m, heat_w, temperature_k, heated_end_k, final_heated_end_k, volume_m3 })
}

// ---------------------------------------------------------------------------------------------
// 4. The design variable: control radii of a B-spline from the geometry module.
// ---------------------------------------------------------------------------------------------

/// The constant matrix mapping control radii to face radii: the B-spline basis of
/// `anguilla_models::geometry` at the face midpoints `t_f = (f + ½)/(n − 1)`.
///
/// # Errors
/// [`GeometryError`] for an invalid degree or count.
pub fn radius_basis(rod: &Rod) -> Result<SparseMatrix, RodError> {
    let knots = KnotVector::open_uniform(rod.radius_degree, rod.n_radius_ctrl)?;
    let p = rod.radius_degree;
    let n_faces = rod.n_nodes - 1;
    let mut basis = Vec::new();
    let rows = (0..n_faces)
        .map(|f| {
            let span = knots.basis_derivatives((f as f64 + 0.5) / n_faces as f64, 0, &mut basis);
            (0..=p).map(|r| (span - p + r, basis[r])).collect()
        })
        .collect();
    Ok(basis_sparse(&BasisMatrix::from_rows(rod.n_radius_ctrl, rows)?)?)
}

/// The constant matrix mapping face areas to node capacities, `C_i = ρc·Δx·(A_{i−1} + A_i)/2`.
///
/// # Errors
/// None for a validated rod.
pub fn capacity_matrix(rod: &Rod) -> Result<SparseMatrix, RodError> {
    let n = rod.n_nodes;
    let w = 0.5 * rod.heat_capacity_j_per_m3_k * rod.dx_m();
    let triplets: Vec<(usize, usize, f64)> = (0..n - 1).flat_map(|f| [(f, f, w), (f + 1, f, w)]).collect();
    Ok(SparseMatrix::from_triplets(n, n - 1, &triplets)?)
}

/// Face areas `A = π·(B·r)²` (m²), node capacities (J/K) and the rod's volume `Σ A·Δx` (m³).
///
/// # Errors
/// As [`radius_basis`].
pub fn rod_geometry(g: &mut Graph, rod: &Rod, radius_ctrl_m: VarId) -> Result<[VarId; 3], RodError> {
    let basis = radius_basis(rod)?;
    let capacity = capacity_matrix(rod)?;
    let dx_m = rod.dx_m();
    // The shapes below follow from the validated rod, so the panicking operator layer is safe.
    Ok(anguilla_ops::build(g, |m| {
        let radius_m = m.var(m.with(|g| sparse_mat_vec(g, &basis, radius_ctrl_m)));
        let area_m2 = (radius_m * radius_m * std::f64::consts::PI).named("area_m2");
        let capacity_j_per_k = m.var(m.with(|g| sparse_mat_vec(g, &capacity, area_m2.id())));
        let volume_m3 = (area_m2.sum() * dx_m).named("volume_m3");
        [area_m2.id(), capacity_j_per_k.id(), volume_m3.id()]
    }))
}

// ---------------------------------------------------------------------------------------------
// 5. The derivative check of the whole chain.
// ---------------------------------------------------------------------------------------------

/// Checks the final temperatures and the volume against central finite differences with
/// respect to the control radii and the heat history, in forward and reverse mode (rtol 1e-5,
/// the tolerance through solvers).
///
/// # Errors
/// Graph errors from building or running the derivative programs.
pub fn check_rod(rod: &RodGraph) -> Result<CheckReport, GraphError> {
    let options = CheckOptions::rtol(1e-5);
    check_derivatives(&rod.g, &[rod.temperature_k, rod.volume_m3], &[rod.radius_ctrl_m, rod.heat_w], &[], &options)
}

// ---------------------------------------------------------------------------------------------
// 6. The optimization.
// ---------------------------------------------------------------------------------------------

/// Minimizes the volume subject to the final heated-end rise with the project's SQP, from the
/// graph's marks. `observer` sees every iteration.
///
/// # Errors
/// [`RodError::Optimize`] when the marks do not make a valid problem.
pub fn optimize_rod(rod: &RodGraph, observer: &mut dyn FnMut(&Iteration)) -> Result<SqpReport, RodError> {
    let mut problem = Problem::from_graph(&rod.g)?;
    let options = SqpOptions { optimality_tol: 1e-8, ..SqpOptions::default() };
    let mut observe = |_: &Problem, it: &Iteration| {
        observer(it);
        anguilla_solvers::Control::Continue
    };
    Ok(sqp(&mut problem, &options, &mut observe))
}

/// The first-order optimality condition at `x`, from finite differences of the primal only (no
/// derivative rule involved): with `∇V` and `∇T` the central-difference gradients of the volume
/// and the constrained rise, `λ = −∇V·∇T/‖∇T‖²` and the relative residual `‖∇V + λ∇T‖/‖∇V‖`.
#[derive(Clone, Debug, PartialEq)]
pub struct Stationarity {
    /// Volume at `x`, m³.
    pub volume_m3: f64,
    /// Constrained rise at `x`, K.
    pub final_heated_end_k: f64,
    /// The multiplier, m³/K (positive: the constraint pushes the volume up).
    pub multiplier_m3_per_k: f64,
    /// `‖∇V + λ∇T‖/‖∇V‖` (dimensionless).
    pub residual: f64,
}

/// Evaluates [`Stationarity`] at control radii `x` (m) with tight solves, relative step 1e-5.
///
/// # Errors
/// Evaluation errors of the primal.
pub fn stationarity(rod: &RodGraph, x: &[f64]) -> Result<Stationarity, RodError> {
    let mut program = Program::compile(&rod.g, &[rod.volume_m3, rod.final_heated_end_k])?;
    program.settings_mut().tight_solves = true;
    let mut at = |x: &[f64]| -> Result<[f64; 2], RodError> {
        program.reset_state();
        program.set(rod.radius_ctrl_m, x)?;
        program.run()?;
        Ok([program.get(rod.volume_m3)?[0], program.get(rod.final_heated_end_k)?[0]])
    };
    let [volume_m3, final_heated_end_k] = at(x)?;
    let (mut grad_v, mut grad_t) = (Vec::new(), Vec::new());
    for j in 0..x.len() {
        let h = 1e-5 * x[j];
        let (mut plus, mut minus) = (x.to_vec(), x.to_vec());
        plus[j] += h;
        minus[j] -= h;
        let (fp, fm) = (at(&plus)?, at(&minus)?);
        grad_v.push((fp[0] - fm[0]) / (plus[j] - minus[j]));
        grad_t.push((fp[1] - fm[1]) / (plus[j] - minus[j]));
    }
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
    let multiplier_m3_per_k = -dot(&grad_v, &grad_t) / dot(&grad_t, &grad_t);
    let lagrangian: Vec<f64> = grad_v.iter().zip(&grad_t).map(|(v, t)| v + multiplier_m3_per_k * t).collect();
    let residual = dot(&lagrangian, &lagrangian).sqrt() / dot(&grad_v, &grad_v).sqrt();
    Ok(Stationarity { volume_m3, final_heated_end_k, multiplier_m3_per_k, residual })
}

/// `check_op` for the conduction operation at seeded random temperatures (±10 K) and areas
/// (0.5–1.5 cm²): program against `evaluate`, jvp and vjp against finite differences and each
/// other. Second order is off: the rule operations decline it.
///
/// # Errors
/// The report of the first failing check.
pub fn check_conduction_op(rod: &Rod) -> Result<(), String> {
    use anguilla_graph::testing::{Tol, check_op, random_values};
    let n = rod.n_nodes;
    let t_k: Vec<f64> = random_values(n, 1).iter().map(|v| 10.0 * v).collect();
    let area_m2: Vec<f64> = random_values(n - 1, 2).iter().map(|v| 1e-4 * (1.0 + 0.5 * v)).collect();
    let inputs = [Array::vector(t_k), Array::vector(area_m2)];
    check_op(rod.conduction(), &inputs, Tol { second_order: false, ..Tol::default() })
}
