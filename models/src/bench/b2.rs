//! B2 of BENCHMARKS.md: the nearly incompressible neo-Hookean cantilever — 40×8×8 trilinear
//! hexahedra with full 2×2×2 integration on [0, 0.1]×[0, 0.02]×[0, 0.02] m, E = 0.22 MPa,
//! ν = 0.45, the x = 0 face clamped, a 200 Pa dead pressure on y = 0.02 pointing −y — solved by
//! Newton from u = 0 to a relative residual of 1e-10 through the implicit-operation machinery;
//! output the mean y-displacement of the x = 0.1 nodes and its gradient with respect to E and
//! the pressure by the adjoint (reusing the last factorization).

use crate::error::ModelError;
use crate::structure::{
    Assembly, ElementKind, FemNewtonOptions, Material, OutputKind, PressureLoad, SolveOptions, StructureGraph,
    StructureProblem, box_mesh,
};
use anguilla_graph::{Program, derivative};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// Options of the B2 workload.
#[derive(Clone, Debug, PartialEq)]
pub struct B2Options {
    /// Cells along x, y, z (default 40×8×8).
    pub cells: [usize; 3],
    /// Timed repetitions; the times reported are medians (default 3).
    pub repetitions: usize,
}

impl Default for B2Options {
    fn default() -> Self {
        B2Options { cells: [40, 8, 8], repetitions: 3 }
    }
}

/// The B2 record (field names fixed by BENCHMARKS.md).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct B2Report {
    /// Always `"B2"`.
    pub bench: &'static str,
    /// Unknowns (free displacement components).
    pub dofs: usize,
    /// Newton iterations of one solve.
    pub newton_iterations: u64,
    /// Mean y-displacement of the x = 0.1 nodes (m).
    pub tip_uy: f64,
    /// Median wall time of the solve from u = 0 (s).
    pub t_solve_s: f64,
    /// Median wall time of the adjoint: a run of the solve-and-gradient program at its converged
    /// state (the solve takes no iteration and reuses its factorization), s.
    pub t_adjoint_s: f64,
    /// `d tip_uy / dE` (m/Pa).
    #[serde(rename = "dtip_dE")]
    pub dtip_d_e: f64,
    /// `d tip_uy / dp` (m/Pa).
    pub dtip_dp: f64,
    /// Median time of one Newton iteration (`t_solve_s / newton_iterations`, s).
    pub t_newton_iteration_s: f64,
    /// `t_adjoint_s / t_newton_iteration_s`.
    pub ratio: f64,
    /// Factorizations the adjoint performed (0: it reused the solve's).
    pub factorizations_in_adjoint: u64,
    /// Nonzeros of the tangent.
    pub nnz: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Builds the B2 problem (`cells` along x, y, z).
///
/// # Errors
/// [`ModelError::Structure`] for an invalid problem.
pub fn b2_problem(cells: [usize; 3]) -> Result<(Arc<Assembly>, Vec<u32>), ModelError> {
    let (lx, ly) = (0.1, 0.02);
    let mesh = box_mesh([lx, ly, 0.02], cells);
    let top = mesh.faces_where(|c| (c[1] - ly).abs() < 1e-12);
    let tip = mesh.nodes_where(|x| (x[0] - lx).abs() < 1e-12);
    let problem = StructureProblem {
        clamped_nodes: mesh.nodes_where(|x| x[0].abs() < 1e-12),
        mesh,
        element: ElementKind::Hex8Full,
        materials: vec![Material::NEO_HOOKEAN],
        constant_materials: vec![],
        loads: vec![PressureLoad { name: "top".into(), facets: top, sign: 1.0, follower: false }],
        fixed_dofs: vec![],
    };
    Ok((Arc::new(Assembly::new(problem)?), tip))
}

/// Runs B2.
///
/// # Errors
/// [`ModelError::Structure`] or graph/evaluation errors of the model.
pub fn run_b2(options: &B2Options) -> Result<B2Report, ModelError> {
    let (asm, tip) = b2_problem(options.cells)?;
    // Relative residual 1e-10 from u = 0, written as an absolute tolerance on ‖R‖ (‖R(0)‖ is
    // the load vector's norm), so a warm-started repeat at the solution takes no iteration and
    // its run times the adjoint alone.
    let r0 = asm.load_norm(200.0)?;
    let solve = SolveOptions {
        newton: FemNewtonOptions {
            atol: 1e-10 * r0,
            rtol: 0.0,
            max_iterations: 30,
            factor_at_solution: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut sg = StructureGraph::new(asm.clone(), &[vec![0.22e6, 0.45]], 200.0, &solve)?;
    let out = sg.output(&OutputKind::MeanDisplacement { nodes: tip, component: 1 })?;
    let grads = {
        let (params, pressure) = (sg.params[0], sg.pressure);
        derivative(&mut sg.graph, out, &[params, pressure])?
    };
    let mut solve_only = Program::compile(&sg.graph, &[out])?;
    let mut with_adjoint = Program::compile(&sg.graph, &[out, grads[0], grads[1]])?;
    let reps = options.repetitions.max(1);
    let (mut ts, mut ta) = (Vec::new(), Vec::new());
    let mut iterations = 0;
    let mut tip_uy = 0.0;
    let (mut d_e, mut d_p) = (0.0, 0.0);
    let mut adjoint_factorizations = 0;
    for _ in 0..reps {
        solve_only.reset_state();
        let before = solve_only.counter("newton_iterations");
        let t0 = Instant::now();
        solve_only.run()?;
        ts.push(t0.elapsed().as_secs_f64());
        iterations = solve_only.counter("newton_iterations") - before;
        tip_uy = solve_only.get(out)?[0];
        with_adjoint.reset_state();
        with_adjoint.run()?;
        // Again at the same inputs: the solve starts at its converged state (no iteration, the
        // kept factorization is at that state), so this run is the adjoint.
        let before_f = with_adjoint.counter("factorizations_in_adjoint");
        let before_s = with_adjoint.counter("factorizations_in_solve");
        let t0 = Instant::now();
        with_adjoint.run()?;
        ta.push(t0.elapsed().as_secs_f64());
        if with_adjoint.counter("factorizations_in_solve") != before_s {
            return Err(ModelError::InvalidOption {
                option: "B2".into(),
                message: "the repeated run refactorized; the adjoint time would include a factorization".into(),
            });
        }
        adjoint_factorizations = with_adjoint.counter("factorizations_in_adjoint") - before_f;
        d_e = with_adjoint.get(grads[0])?[0];
        d_p = with_adjoint.get(grads[1])?[0];
    }
    let t_solve = median(ts.clone());
    let t_adjoint = median(ta);
    let t_iter = t_solve / iterations.max(1) as f64;
    Ok(B2Report {
        bench: "B2",
        dofs: asm.n_free(),
        newton_iterations: iterations,
        tip_uy,
        t_solve_s: t_solve,
        t_adjoint_s: t_adjoint,
        dtip_d_e: d_e,
        dtip_dp: d_p,
        t_newton_iteration_s: t_iter,
        ratio: t_adjoint / t_iter,
        factorizations_in_adjoint: adjoint_factorizations,
        nnz: asm.nnz(),
    })
}
