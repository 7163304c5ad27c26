//! The geometry as a graph model: design variables (H*, δ₁..δ₄) → the nested optimality solve
//! for the stretches → FFD control points → body control points → mesh nodes, so that every
//! derivative (second order included, through the nested solve) comes from traversal.
//!
//! The nested solve (paper §II.B; reference study §2.5): stretches `p = (length, height)`, each
//! applied to all four width sections, minimize `pᵀp` subject to `L(p) = L*` (held at the
//! baseline length) and `H(p) = H*`, with `L`, `H` distances between projected probe points.
//! It is an implicit operation on the residual of the first-order optimality conditions
//! `R(p, λ) = [2p + ∇ₚg(p)ᵀλ; g(p) − g*]` (4 unknowns), the gradient term built by the graph's
//! reverse transform inside the residual sub-graph, solved by Newton.

use super::basis::BasisMatrix;
use super::design::{EelGeometry, ModuleMesh};
use super::error::GeometryError;
use super::sections::LinearMap;
use anguilla_graph::{Array, Graph, GraphError, ImplicitOptions, LinearKind, VarId, implicit, vjp};
use anguilla_ops::{SparseMatrix, add, concat, mul, reshape, sparse_mat_vec, sqrt, sub};
use anguilla_solvers::{Newton, NewtonOptions, linear_solver};
use std::sync::Arc;

/// Options of the nested solve.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NestedOptions {
    /// Newton options (tolerances are on the KKT residual, in m).
    pub newton: NewtonOptions,
    /// Print Newton's iteration table.
    pub log: bool,
}

impl Default for NestedOptions {
    fn default() -> Self {
        NestedOptions {
            newton: NewtonOptions { atol: 1e-14, rtol: 1e-13, max_iterations: 30, ..NewtonOptions::default() },
            log: false,
        }
    }
}

/// The variables of the geometry model.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GeometryVars {
    /// Stretches `p` = (length, height), m, shape (2,).
    pub stretches: VarId,
    /// Lagrange multipliers λ of the nested solve, shape (2,).
    pub multipliers: VarId,
    /// FFD control points Q, shape (n_ffd, 3).
    pub ffd_points: VarId,
    /// Body control points P, shape (n_ctrl, 3).
    pub body_points: VarId,
    /// Measured (length, height, width) of the designed body, m, shape (3,).
    pub measures: VarId,
}

fn sparse(m: &LinearMap) -> Result<SparseMatrix, GeometryError> {
    Ok(SparseMatrix::from_triplets(m.n_rows, m.n_cols, &m.triplets)?)
}

/// A constant sparse matrix from a basis matrix.
///
/// # Errors
/// [`GeometryError::Graph`] if the matrix is invalid (it is not, for a valid basis).
pub fn basis_sparse(b: &BasisMatrix) -> Result<SparseMatrix, GeometryError> {
    Ok(SparseMatrix::from_triplets(b.n_rows(), b.n_cols(), &b.triplets())?)
}

/// Physical points `B·P` (shape (n, 3)) for body control points `body_points` (n_ctrl, 3).
///
/// # Errors
/// Shape errors from the graph.
#[track_caller]
pub fn mesh_nodes(g: &mut Graph, basis: &BasisMatrix, body_points: VarId) -> Result<VarId, GeometryError> {
    let b = basis_sparse(basis)?;
    Ok(sparse_mat_vec(g, &b, body_points)?)
}

/// The middle module's nodes in the module frame (shape (n, 3)) for body control points
/// `body_points`: `X = B·P` moved back by the module origin and by the design's shift of the
/// module mid-plane along x (reference study §2.6), so the clamp plane x = 40 mm stays put.
///
/// # Errors
/// Graph errors.
#[track_caller]
pub fn module_nodes(
    g: &mut Graph,
    geo: &EelGeometry,
    module: &ModuleMesh,
    body_points: VarId,
) -> Result<VarId, GeometryError> {
    let basis = super::basis::basis_matrix(&geo.body.volume, &module.params)?;
    let x = mesh_nodes(g, &basis, body_points)?;
    let mid = super::basis::basis_matrix(&geo.body.volume, &[geo.probes.module_mid])?;
    let mid_ref = mid.apply(&geo.body_points(geo.ffd.volume().control_points()))[0][0];
    let x_mid = mesh_nodes(g, &mid, body_points)?;
    let mask = g.constant(Array::new([1, 3], vec![1.0, 0.0, 0.0]));
    let shift = mul(g, x_mid, mask)?;
    let o = module.origin_m;
    let offset = g.constant(Array::new([1, 3], vec![o[0] - mid_ref, o[1], o[2]]));
    let moved = sub(g, x, shift)?;
    Ok(sub(g, moved, offset)?)
}

/// The matrix mapping flattened FFD control points to the flattened differences
/// (nose − tail, top − bottom, right − left), shape (9, 3·n_ffd).
///
/// # Errors
/// Graph errors (none for a valid geometry).
pub fn difference_matrix(geo: &EelGeometry) -> Result<SparseMatrix, GeometryError> {
    let probes = geo.probe_basis().compose(geo.ffd.embedding())?;
    let mut t = Vec::new();
    for (row, (a, b)) in [(0usize, 1usize), (2, 3), (5, 4)].into_iter().enumerate() {
        for (probe, sign) in [(a, 1.0), (b, -1.0)] {
            let (cols, vals) = probes.row(probe);
            for (&c, &v) in cols.iter().zip(vals) {
                for d in 0..3 {
                    t.push((3 * row + d, 3 * c + d, sign * v));
                }
            }
        }
    }
    Ok(SparseMatrix::from_triplets(9, 3 * probes.n_cols(), &t)?)
}

/// Euclidean norms of the consecutive triples of `d` (shape (3k,)) → shape (k,).
fn triple_norms(g: &mut Graph, d: VarId, k: usize) -> Result<VarId, GraphError> {
    let t: Vec<(usize, usize, f64)> = (0..3 * k).map(|i| (i / 3, i, 1.0)).collect();
    let sum3 = SparseMatrix::from_triplets(k, 3 * k, &t)?;
    let sq = mul(g, d, d)?;
    let s = sparse_mat_vec(g, &sum3, sq)?;
    sqrt(g, s)
}

/// The nested solve as an implicit operation: stretches `p` (shape (n_p,)) and multipliers λ
/// (shape (n_c,)) with `2p + ∇ₚg(p)ᵀλ = 0` and `g(p) = g*`, where `g_c(p) = |D_c·(q_base +
/// A·p)|` is the length of the c-th difference vector (`D` has three rows per constraint,
/// acting on flattened FFD control points; `A = stretch_map`) and `g* = targets`. Needs as many
/// constraints as stretches (a square KKT system). Returns `(p, λ)`.
///
/// # Errors
/// [`GeometryError::InvalidInput`] when the sizes do not match; graph errors.
#[track_caller]
pub fn nested_solve(
    g: &mut Graph,
    stretch_map: &LinearMap,
    constraints: &SparseMatrix,
    q_base: VarId,
    targets: VarId,
    options: &NestedOptions,
) -> Result<(VarId, VarId), GeometryError> {
    let n_p = stretch_map.n_cols;
    let n_c = constraints.nrows() / 3;
    if constraints.nrows() != 3 * n_c || n_c != n_p || constraints.ncols() != stretch_map.n_rows {
        return Err(GeometryError::InvalidInput(format!(
            "nested solve: {n_p} stretches, a ({}, {}) constraint matrix for {} control-point coordinates; \
             expected three rows per constraint and as many constraints as stretches",
            constraints.nrows(),
            constraints.ncols(),
            stretch_map.n_rows
        )));
    }
    let a_p = sparse(stretch_map)?;
    let d_rows = constraints.clone();
    let residual = move |sub_g: &mut Graph, y: &[VarId], prm: &[VarId]| {
        let (p, lambda) = (y[0], y[1]);
        let (q_base, targets) = (prm[0], prm[1]);
        let dq = sparse_mat_vec(sub_g, &a_p, p)?;
        let q = add(sub_g, q_base, dq)?;
        let d = sparse_mat_vec(sub_g, &d_rows, q)?;
        let gvec = triple_norms(sub_g, d, n_c)?;
        // ∇ₚ(λᵀg) by the reverse transform of the residual's own sub-graph.
        let jt_lambda = vjp(sub_g, &[gvec], &[lambda], &[p])?[0];
        let two_p = add(sub_g, p, p)?;
        let r1 = match jt_lambda {
            Some(v) => add(sub_g, two_p, v)?,
            None => two_p,
        };
        let r2 = sub(sub_g, gvec, targets)?;
        Ok(vec![r1, r2])
    };
    let mut opts = ImplicitOptions::new(
        "nested_geometry",
        Arc::new(Newton::new(options.newton.clone())),
        linear_solver(LinearKind::DenseLu),
    );
    opts.log = options.log;
    let guess = [Array::vector(vec![0.0; n_p]), Array::vector(vec![0.0; n_c])];
    let out = implicit(g, &[q_base, targets], &guess, residual, opts)?;
    Ok((out[0], out[1]))
}

/// Builds the geometry model on `height_m` (shape []) and `width_deltas_m` (shape (4,)).
///
/// # Errors
/// Shape errors (the inputs must have shapes [] and (4,)) and graph errors.
///
/// # Examples
/// ```
/// use anguilla_graph::{Graph, Program, Shape};
/// use anguilla_models::geometry::{EelGeometry, NestedOptions, geometry_model};
///
/// let geo = EelGeometry::baseline()?;
/// let mut g = Graph::new();
/// let h = g.input("height_m", Shape::scalar());
/// let d = g.input("width_deltas_m", [4]);
/// let vars = geometry_model(&mut g, &geo, h, d, &NestedOptions::default())?;
/// let mut prog = Program::compile(&g, &[vars.measures])?;
/// prog.set(h, &[0.08])?;
/// prog.set(d, &[0.002, 0.0, -0.003, -0.004])?;
/// prog.run()?;
/// let [length, height, _width] = prog.get(vars.measures)?.try_into()?;
/// assert!((height - 0.08).abs() < 1e-10 && (length - geo.baseline.length_m).abs() < 1e-10);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[track_caller]
pub fn geometry_model(
    g: &mut Graph,
    geo: &EelGeometry,
    height_m: VarId,
    width_deltas_m: VarId,
    options: &NestedOptions,
) -> Result<GeometryVars, GeometryError> {
    let n_ffd = geo.ffd.volume().n_ctrl();
    let q0: Vec<f64> = geo.ffd.volume().control_points().iter().flatten().copied().collect();
    let q0 = g.constant(Array::vector(q0));
    let a_delta = sparse(&geo.width_map)?;
    let a_p = sparse(&geo.stretch_map)?;
    let dq = sparse_mat_vec(g, &a_delta, width_deltas_m)?;
    let q_base = add(g, q0, dq)?;
    // Targets g* = (L*, H*): the length held at its baseline value, the height a design variable.
    let l_star = g.constant(Array::vector(vec![geo.baseline.length_m]));
    let h_star = reshape(g, height_m, [1])?;
    let targets = concat(g, &[l_star, h_star], 0)?;

    let diff = difference_matrix(geo)?;
    // Rows of (nose − tail) and (top − bottom) only: the constraints.
    let rows: Vec<(usize, usize, f64)> = (0..6)
        .flat_map(|r| {
            let (c, v) = diff.row(r);
            c.iter().zip(v).map(move |(&c, &v)| (r, c, v)).collect::<Vec<_>>()
        })
        .collect();
    let constraints = SparseMatrix::from_triplets(6, diff.ncols(), &rows)?;
    let (p, lambda) = nested_solve(g, &geo.stretch_map, &constraints, q_base, targets, options)?;
    let dq = sparse_mat_vec(g, &a_p, p)?;
    let q = add(g, q_base, dq)?;
    let q_mat = reshape(g, q, [n_ffd, 3])?;
    let embed = basis_sparse(geo.ffd.embedding())?;
    let body = sparse_mat_vec(g, &embed, q_mat)?;
    let d = sparse_mat_vec(g, &diff, q)?;
    let measures = triple_norms(g, d, 3)?;
    Ok(GeometryVars { stretches: p, multipliers: lambda, ffd_points: q_mat, body_points: body, measures })
}
