//! Solving the structure: the implicit operation `u(X, P, θ)` (full-step [`FemNewton`]
//! through the graph's implicit machinery), the linear solver choice (symmetric-indefinite
//! `LBLᵀ` with solves refined to the exact tangent), and adaptive load stepping
//! (try the whole increment, halve it on failure, double it again after each success).

use super::assemble::Assembly;
use super::newton::{FemNewton, FemNewtonOptions};
use super::op::fem_residual;
use super::{MeshPart, StructureError};
use anguilla_graph::{
    Array, EvalError, Graph, GraphError, ImplicitOptions, LinearKind, LinearSolver, Predictor, Program, VarId, implicit,
};
use anguilla_solvers::linear_solver;
use std::collections::HashMap;
use std::sync::Arc;

/// How the structure is solved.
#[derive(Clone, Debug)]
pub struct SolveOptions {
    /// Newton settings (tolerances on `‖R‖₂` in N).
    pub newton: FemNewtonOptions,
    /// The linear solver; `None` picks sparse `LBLᵀ` of the tangent's symmetric part with
    /// solves refined to the exact tangent (see [`structure_linear_solver`]).
    pub linear: Option<LinearKind>,
    /// A linear solver to use instead of the one `linear` selects (for instrumentation, or a
    /// solver from outside the solvers crate); see [`structure_linear_solver`].
    pub linear_solver: Option<Arc<dyn LinearSolver>>,
    /// Print Newton's per-iteration log to stderr.
    pub log: bool,
    /// Start each solve from the last converged state.
    pub warm_start: bool,
    /// Where warm-started solves start: by default the last converged state. The secant
    /// predictor ([`Predictor::Secant`]) cost more factorizations than it saved on the level-1
    /// module from 0 to 10 kPa (50 against 40 with the same load steps: its extrapolated
    /// states, a linear extrapolation of rotating walls, start the iteration with a large
    /// volumetric residual and diverged where the last state converged).
    pub predictor: Predictor,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            newton: FemNewtonOptions::default(),
            linear: None,
            linear_solver: None,
            log: false,
            warm_start: true,
            predictor: Predictor::LastState,
        }
    }
}

impl Assembly {
    /// Whether `∂R/∂u` is symmetric: true without follower loads, and when every follower
    /// load acts on a closed surface (each edge shared by two of its facets in opposite
    /// directions; then the load is the gradient of `P·V` and its stiffness is symmetric).
    pub fn symmetric_tangent(&self) -> bool {
        self.problem.loads.iter().filter(|l| l.follower).all(|l| {
            let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
            for f in &l.facets {
                for k in 0..f.len() {
                    let (a, b) = (f[k], f[(k + 1) % f.len()]);
                    *edges.entry((a.min(b), a.max(b))).or_insert(0) += if a < b { 1 } else { -1 };
                }
            }
            !l.facets.is_empty() && edges.values().all(|&c| c == 0)
        })
    }
}

/// The linear solver [`structure_solve`] uses for `kind` (see [`SolveOptions::linear`]).
///
/// The default is sparse `LBLᵀ` of the tangent's symmetric part with an AMD ordering, its
/// solves refined to the exact (possibly nonsymmetric) tangent ([`LinearKind::SparseLblt`]).
/// The tangent of the module under pressure is indefinite at early Newton iterates, so
/// Cholesky fails there; the former fallback, sparse LU with COLAMD, cost 4–5× a Cholesky
/// factorization at 1e4 unknowns and did not finish in 16 minutes (5.4 GB) at 7e4
/// (`examples/fem_solve_timing.rs`). The symmetric ordering and factor keep the fill and the
/// time of Cholesky while pivoting through indefinite tangents.
pub fn structure_linear_solver(kind: Option<LinearKind>) -> Arc<dyn LinearSolver> {
    linear_solver(kind.unwrap_or(LinearKind::SparseLblt))
}

/// Adds the displacement solve `u(X, P, θ)` with `R(u; X, P, θ) = 0` to `g` as an implicit
/// operation; returns the free displacements (m).
///
/// # Errors
/// [`GraphError::Shape`] when the inputs do not fit the problem.
#[track_caller]
pub fn structure_solve(
    g: &mut Graph,
    asm: &Arc<Assembly>,
    x: VarId,
    pressure: VarId,
    params: &[VarId],
    options: &SolveOptions,
) -> Result<VarId, GraphError> {
    let linear = match &options.linear_solver {
        Some(solver) => solver.clone(),
        None => structure_linear_solver(options.linear),
    };
    let mut opts =
        ImplicitOptions::new(STRUCTURE_LABEL, Arc::new(FemNewton { options: options.newton.clone() }), linear);
    opts.log = options.log;
    opts.warm_start = options.warm_start;
    opts.predictor = options.predictor;
    let mut inputs = vec![x, pressure];
    inputs.extend_from_slice(params);
    let asm2 = asm.clone();
    let outs = implicit(
        g,
        &inputs,
        &[Array::zeros([asm.n_free()])],
        move |sub, y, p| Ok(vec![fem_residual(sub, &asm2, y[0], p[0], p[1], &p[2..])?]),
        opts,
    )?;
    Ok(outs[0])
}

/// The label of the structure's implicit operation (its failures and warm start carry it).
pub const STRUCTURE_LABEL: &str = "structure";

/// The default [`StepOptions::intermediate_rtol`].
pub const INTERMEDIATE_RTOL: f64 = 1e-6;

/// The default [`StepOptions::grow_within_iterations`].
pub const GROW_WITHIN_ITERATIONS: usize = 4;

/// Options of [`step_to`].
#[derive(Clone, Debug, PartialEq)]
pub struct StepOptions {
    /// Smallest increment tried, as a fraction of the distance to the target (dimensionless).
    pub min_fraction: f64,
    /// Most solve attempts before giving up.
    pub max_attempts: usize,
    /// The first increment tried (Pa, magnitude), when smaller than the whole distance: a
    /// caller stepping through several targets passes the last report's
    /// [`next_increment_pa`](StepReport::next_increment_pa), so each target does not begin by
    /// failing the increments the previous one already had to halve.
    pub first_increment_pa: Option<f64>,
    /// Tolerance, relative to the cold start's residual, of the solves at the load steps
    /// before the target ([`RunSettings::relaxed_rtol`]); the target is solved to Newton's own
    /// tolerance. `None` solves every step to it. Measured on the level-1 module with the
    /// fully integrated element from 0 to 35 kPa in one call (`examples/fem_solve_timing.rs`,
    /// `--tight-intermediate` for `None`): 1e-6 took 46 factorizations against 51 (22.8–23.2 s
    /// against 25.0–26.0 s), with the same steps and failures and the angle equal to 7 digits;
    /// an intermediate state is only a starting point, and Newton converges quadratically from
    /// it to the next one.
    ///
    /// [`RunSettings::relaxed_rtol`]: anguilla_graph::RunSettings::relaxed_rtol
    pub intermediate_rtol: Option<f64>,
    /// The increment doubles after a converged step that took at most this many Newton
    /// iterations; a step that took more keeps its increment for the next one (`usize::MAX`:
    /// every converged step doubles it). A step that converges slowly is near the edge of
    /// Newton's basin, and twice its increment mostly fails. Measured with
    /// `examples/fem_solve_timing.rs`: 4 took 40 factorizations against 46 for the level-1
    /// module with the fully integrated element, 0 to 35 kPa in one call, and 195 against 227
    /// for level 0 with mean dilatation, 5 to 40 kPa in 5 kPa points, with the same results;
    /// 3 took 43, and 5 or 6 the same as doubling always.
    pub grow_within_iterations: usize,
}

impl Default for StepOptions {
    fn default() -> Self {
        StepOptions {
            min_fraction: 1.0 / 1024.0,
            max_attempts: 80,
            first_increment_pa: None,
            intermediate_rtol: Some(INTERMEDIATE_RTOL),
            grow_within_iterations: GROW_WITHIN_ITERATIONS,
        }
    }
}

/// What load stepping did.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct StepReport {
    /// The pressures (Pa) at which a solve converged, in order (the target last).
    pub converged_pa: Vec<f64>,
    /// Failed attempts (each followed by an attempt at half the failed step).
    pub failures: usize,
    /// The pressures (Pa) of the failed attempts, in order.
    pub failed_pa: Vec<f64>,
    /// The increment (Pa, magnitude) stepping would have tried next: the last successful one,
    /// doubled when that step converged fast enough ([`StepOptions::grow_within_iterations`]).
    pub next_increment_pa: f64,
}

/// Runs `program` (whose implicit structure solve warm-starts from its last converged state)
/// at pressures from `from_pa` to `target_pa`: the whole increment first, the failed step halved
/// (restarting from the last converged state), doubled again after each success that took at
/// most [`StepOptions::grow_within_iterations`] Newton iterations. The steps
/// before the target are solved to [`StepOptions::intermediate_rtol`].
///
/// # Errors
/// [`StructureError::LoadNotCarried`] when the increment falls below
/// `min_fraction·|target − from|` or the attempts run out — the structure cannot carry the
/// load (or the solver cannot follow it); the program then holds the last converged state.
pub fn step_to(
    program: &mut Program,
    pressure: VarId,
    from_pa: f64,
    target_pa: f64,
    options: &StepOptions,
) -> Result<StepReport, StructureError> {
    let span = target_pa - from_pa;
    let min_inc = options.min_fraction * span.abs();
    let mut at = from_pa;
    let mut inc = match options.first_increment_pa {
        Some(first) if first > 0.0 && first < span.abs() => first.max(min_inc) * span.signum(),
        _ => span,
    };
    let mut report = StepReport::default();
    let mut last_failure = String::new();
    let mut attempts = 0;
    if span == 0.0 {
        program.set(pressure, &[target_pa])?;
        program.run()?;
        report.converged_pa.push(target_pa);
        report.next_increment_pa = options.first_increment_pa.unwrap_or(0.0);
        return Ok(report);
    }
    while (target_pa - at).abs() > 0.0 {
        if attempts == options.max_attempts || inc.abs() < min_inc {
            return Err(StructureError::LoadNotCarried {
                target_pa,
                reached_pa: at,
                steps: report.converged_pa.len(),
                min_increment_pa: inc.abs(),
                last_failure,
            });
        }
        attempts += 1;
        let next = if (target_pa - at).abs() <= inc.abs() { target_pa } else { at + inc };
        program.set(pressure, &[next])?;
        let relaxed = if next == target_pa { None } else { options.intermediate_rtol };
        let kept = std::mem::replace(&mut program.settings_mut().relaxed_rtol, relaxed);
        let iterations_before = program.counter("newton_iterations");
        let run = program.run();
        let iterations = program.counter("newton_iterations") - iterations_before;
        program.settings_mut().relaxed_rtol = kept;
        match run {
            Ok(()) => {
                at = next;
                report.converged_pa.push(next);
                if iterations <= options.grow_within_iterations as u64 {
                    inc *= 2.0;
                }
            }
            Err(e) => {
                last_failure = describe(&e);
                report.failures += 1;
                report.failed_pa.push(next);
                // Half the step that failed, which is shorter than `inc` when the step was cut
                // to the target: halving `inc` could retry the same step from the same state.
                inc = 0.5 * (next - at);
            }
        }
    }
    report.next_increment_pa = inc.abs();
    Ok(report)
}

fn describe(e: &EvalError) -> String {
    e.to_string()
}

/// A graph holding one structural solve: inputs `X` (`x_m`, defaulting to the mesh), `P`
/// (`pressure_pa`) and one parameter vector per region (`params_<k>`), the implicit solve `u`,
/// and any outputs added with [`output`](Self::output).
#[derive(Debug)]
pub struct StructureGraph {
    /// The graph.
    pub graph: Graph,
    /// The problem.
    pub asm: Arc<Assembly>,
    /// Node coordinates input (m), shape `(n_nodes, 3)`.
    pub x: VarId,
    /// Pressure input (Pa), scalar.
    pub pressure: VarId,
    /// Material parameter inputs, one per region.
    pub params: Vec<VarId>,
    /// Free displacements (m).
    pub u: VarId,
}

impl StructureGraph {
    /// Builds the graph with default input values (`pressure_pa`, `params` per region).
    ///
    /// # Errors
    /// [`StructureError::InvalidParameter`] for invalid parameters, or a graph error.
    pub fn new(
        asm: Arc<Assembly>,
        params: &[Vec<f64>],
        pressure_pa: f64,
        options: &SolveOptions,
    ) -> Result<Self, StructureError> {
        Self::check_params(&asm, params)?;
        let problem = asm.problem();
        let mut g = Graph::new();
        let xs: Vec<f64> = problem.mesh.nodes_m.iter().flatten().copied().collect();
        let x = g.input_with("x_m", Array::new([asm.n_nodes(), 3], xs));
        Self::on_nodes(g, asm, x, params, pressure_pa, options)
    }

    /// Checks one parameter vector per region, each valid for its material.
    ///
    /// # Errors
    /// [`StructureError::Mesh`] for a wrong count, [`StructureError::InvalidParameter`].
    pub(crate) fn check_params(asm: &Assembly, params: &[Vec<f64>]) -> Result<(), StructureError> {
        let problem = asm.problem();
        if params.len() != problem.materials.len() {
            return Err(StructureError::mesh(
                MeshPart::Problem,
                format!("{} parameter vectors for {} regions", params.len(), problem.materials.len()),
            ));
        }
        for (m, p) in problem.materials.iter().zip(params) {
            m.validate(p)?;
        }
        Ok(())
    }

    /// Completes a graph whose node coordinates `x` are already built: adds the pressure and
    /// parameter inputs and the structure solve (parameters checked by the caller).
    ///
    /// # Errors
    /// Graph errors.
    pub(crate) fn on_nodes(
        mut g: Graph,
        asm: Arc<Assembly>,
        x: VarId,
        params: &[Vec<f64>],
        pressure_pa: f64,
        options: &SolveOptions,
    ) -> Result<Self, StructureError> {
        let pressure = g.input_with("pressure_pa", Array::scalar(pressure_pa));
        let params: Vec<VarId> = params
            .iter()
            .enumerate()
            .map(|(k, p)| g.input_with(&format!("params_{k}"), Array::vector(p.clone())))
            .collect();
        let u = structure_solve(&mut g, &asm, x, pressure, &params, options)?;
        Ok(StructureGraph { graph: g, asm, x, pressure, params, u })
    }

    /// Adds a scalar output.
    ///
    /// # Errors
    /// As [`structure_output`](super::structure_output).
    pub fn output(&mut self, kind: &super::OutputKind) -> Result<VarId, StructureError> {
        Ok(super::structure_output(&mut self.graph, &self.asm, kind, self.u, self.x, self.pressure)?)
    }
}

impl StructureGraph {
    /// As [`new`](Self::new), with the height as a design input: `X(H) = X₀ + (H/H₀ − 1)·Y₀`
    /// (the y coordinates scale with the height `H`, `H₀ = reference_height_m`, input
    /// `height_m`, defaulting to `H₀`). Returns the graph and the height input.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_height(
        asm: Arc<Assembly>,
        params: &[Vec<f64>],
        pressure_pa: f64,
        options: &SolveOptions,
        reference_height_m: f64,
    ) -> Result<(Self, VarId), StructureError> {
        Self::check_params(&asm, params)?;
        let problem = asm.problem();
        let mut g = Graph::new();
        let n = asm.n_nodes();
        let y0: Vec<f64> = problem.mesh.nodes_m.iter().flat_map(|x| [0.0, x[1], 0.0]).collect();
        let base: Vec<f64> = problem.mesh.nodes_m.iter().flat_map(|x| [x[0], 0.0, x[2]]).collect();
        let height = g.input_with("height_m", Array::scalar(reference_height_m));
        let ratio = anguilla_graph::scale(&mut g, height, 1.0 / reference_height_m)?;
        let y0 = g.constant(Array::new([n, 3], y0));
        let base = g.constant(Array::new([n, 3], base));
        let y = anguilla_ops::mul(&mut g, y0, ratio)?;
        let x = anguilla_ops::add(&mut g, base, y)?;
        Ok((Self::on_nodes(g, asm, x, params, pressure_pa, options)?, height))
    }
}
