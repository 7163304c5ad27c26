//! Dynamic geometry: the swimming body's shape over one actuation cycle, built from the
//! middle module's static solution at the peak pump pressure (paper §II.D; reference study §4),
//! as graph operations so derivatives flow from the pressure and the shape variables into the
//! panel nodes, and from the frequency into their velocities.
//!
//! Steps:
//! 1. **Fit** ([`displacement_fit`]): the module's nodal displacement (m, module frame) is
//!    reduced by least squares to a quadratic B-spline of the module-normalized body
//!    parameter `û = (u − u_min)/(u_max − u_min)` with 5 control vectors (knots 0, 0, 0, ⅓, ⅔,
//!    1, 1, 1): every cross-section translates rigidly. The nodes' `u` are constant, so the fit
//!    is a constant matrix `(NᵀN)⁻¹Nᵀ` applied by a sparse product.
//! 2. **Mirror**: the opposite stroke's control vectors are the same with z negated.
//! 3. **Time**: module `m` with phase `φ_m` contributes `|s|·D^{sign s}`, `s = sin(2πτ − φ_m)`, at
//!    normalized time `τ = t·f`; the geometry instants are `τ_k = k/N`, `k = 0..=N` (one cycle,
//!    `N` steps). Because the instants are fixed in `τ`, the weights are constants and the
//!    frequency enters only through `t_k = τ_k/f`: the node velocities
//!    `(X_{k+1} − X_k)·f·N` ([`Kinematics`]). The reference code froze its time grid at the
//!    initial frequency; this one does not.
//! 4. **Apply** to the body's control points: a control point at parameter `u` (its Greville
//!    abscissa in u) gets module `m`'s displacement at `û_m(u)` inside the module and the
//!    first-order extrapolation `d(edge) + d'(edge)·(û − edge)` outside it (a linearized rigid
//!    link: the head ahead of the front module moves rigidly, the passive tail is carried
//!    along); the contributions of the modules add up.
//! 5. **Meshes**: any mesh stored as constant parametric coordinates (the panel mesh's nodes
//!    from [`PanelMesh::params`](crate::geometry::PanelMesh::params), whatever they are) follows as `X_k = B·P_k`; the composed map
//!    is assembled once so an instant costs one sparse product ([`dynamic_mesh_nodes`]).
//!
//! Frames: the FEM's module frame and the body frame have the same axes — x along the body
//! (forward, the nose at +x), y height, z width — and differ by a translation
//! ([`ModuleMesh::origin_m`] plus the design's mid-plane shift), so a displacement is the same
//! vector in both. The body parameter u runs from the tail tip (0) to the nose (1), so `û = 0`
//! is the module's rear end and `û = 1` its front end.
//!
//! Modules (default [`DynamicOptions`]): three identical 80 mm modules, front (phase 0)
//! x ∈ [0.12, 0.20] m, middle (2π/3) [0.04, 0.12] m — the module the FEM solves, at
//! [`MODULE_ORIGIN_M`] — and rear (4π/3) [−0.04, 0.04] m; the wave travels head → tail. The
//! reference driver's rear module spans [−0.06, 0.04] (reference study §9.6); pass it in
//! [`DynamicOptions::modules`] to compare.

use super::error::EelError;
use crate::geometry::{BasisMatrix, EelGeometry, GeometryError, KnotVector, MODULE_ORIGIN_M, ModuleMesh, basis_sparse};
use crate::structure::Assembly;
use anguilla_graph::{Array, Graph, GraphError, VarId};
use anguilla_ops::{
    Indices, SparseMatrix, add, broadcast_to, concat, gather, mul, reshape, scale, slice, sparse_mat_vec, split, sub,
};
use std::f64::consts::PI;

/// Control vectors of the module's displacement spline (the paper's 5).
pub const N_CONTROL_VECTORS: usize = 5;

/// Degree of the module's displacement spline in û (quadratic).
pub const DISPLACEMENT_DEGREE: usize = 2;

/// The default number of solver steps per cycle (31 geometry instants; reference study §4).
pub const DEFAULT_STEPS_PER_CYCLE: usize = 30;

/// One actuator module along the body: its extent (baseline body x, m) and its phase.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModuleSpan {
    /// Rear end (toward the tail), baseline body x (m).
    pub x_rear_m: f64,
    /// Front end (toward the nose), baseline body x (m).
    pub x_front_m: f64,
    /// Phase `φ` (rad) of `sin(2πτ − φ)`.
    pub phase_rad: f64,
}

/// Options of the dynamic geometry.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DynamicOptions {
    /// The modules, each with its extent and phase (all share the middle module's solution).
    pub modules: Vec<ModuleSpan>,
    /// Solver steps per cycle `N` (`N + 1` geometry instants `τ_k = k/N`).
    pub steps_per_cycle: usize,
}

impl Default for DynamicOptions {
    fn default() -> Self {
        let (x0, l) = (MODULE_ORIGIN_M[0], 0.080);
        DynamicOptions {
            modules: vec![
                ModuleSpan { x_rear_m: x0 + l, x_front_m: x0 + 2.0 * l, phase_rad: 0.0 },
                ModuleSpan { x_rear_m: x0, x_front_m: x0 + l, phase_rad: 2.0 * PI / 3.0 },
                ModuleSpan { x_rear_m: x0 - l, x_front_m: x0, phase_rad: 4.0 * PI / 3.0 },
            ],
            steps_per_cycle: DEFAULT_STEPS_PER_CYCLE,
        }
    }
}

/// The displacement spline's knots in û: open uniform, degree 2, 5 control vectors.
fn displacement_knots() -> KnotVector {
    KnotVector::open_uniform(DISPLACEMENT_DEGREE, N_CONTROL_VECTORS).expect("5 control vectors of degree 2")
}

/// The 5 basis values of the displacement spline at `û` with the first-order extrapolation
/// outside [0, 1]: `N(e) + N'(e)·(û − e)` with `e` the nearer end.
pub fn displacement_basis(u_hat: f64) -> [f64; N_CONTROL_VECTORS] {
    let knots = displacement_knots();
    let edge = u_hat.clamp(0.0, 1.0);
    let mut out = Vec::new();
    let span = knots.basis_derivatives(edge, 1, &mut out);
    let w = DISPLACEMENT_DEGREE + 1;
    let mut row = [0.0; N_CONTROL_VECTORS];
    for r in 0..w {
        let c = span - DISPLACEMENT_DEGREE + r;
        row[c] = out[r] + out[w + r] * (u_hat - edge);
    }
    row
}

/// The module-normalized parameter range `(u_min, u_max)` of the module mesh's nodes.
///
/// # Errors
/// [`GeometryError::InvalidMesh`] when the nodes span no range in u.
pub fn module_u_range(module: &ModuleMesh) -> Result<(f64, f64), EelError> {
    let (lo, hi) =
        module.params.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[0]), b.max(p[0])));
    if !(hi > lo) {
        return Err(
            GeometryError::InvalidMesh(format!("dynamic geometry: the module's nodes span u ∈ [{lo}, {hi}]")).into()
        );
    }
    Ok((lo, hi))
}

/// The constant least-squares map `(NᵀN)⁻¹Nᵀ` (shape (5, n_nodes)) from the module's nodal
/// displacements to the 5 control vectors, `N` the quadratic B-spline basis at each node's û
/// (every node weighted equally, as the reference fit does).
///
/// # Errors
/// [`GeometryError::InvalidMesh`] when the nodes do not determine the 5 control vectors.
// Index loops follow the normal equations' index notation.
#[allow(clippy::needless_range_loop)]
pub fn displacement_fit_matrix(module: &ModuleMesh) -> Result<SparseMatrix, EelError> {
    let (lo, hi) = module_u_range(module)?;
    let rows: Vec<[f64; N_CONTROL_VECTORS]> =
        module.params.iter().map(|p| displacement_basis(((p[0] - lo) / (hi - lo)).clamp(0.0, 1.0))).collect();
    const K: usize = N_CONTROL_VECTORS;
    let mut ntn = [[0.0; K]; K];
    for r in &rows {
        for a in 0..K {
            for b in 0..K {
                ntn[a][b] += r[a] * r[b];
            }
        }
    }
    let inv = invert_small(ntn).ok_or_else(|| {
        GeometryError::InvalidMesh("dynamic geometry: the module's nodes do not determine 5 control vectors".into())
    })?;
    let mut t = Vec::with_capacity(K * rows.len());
    for (n, r) in rows.iter().enumerate() {
        for a in 0..K {
            let v: f64 = (0..K).map(|b| inv[a][b] * r[b]).sum();
            t.push((a, n, v));
        }
    }
    Ok(SparseMatrix::from_triplets(K, rows.len(), &t)?)
}

/// Inverse of a small symmetric positive definite matrix by Gauss–Jordan with partial pivoting.
fn invert_small<const K: usize>(a: [[f64; K]; K]) -> Option<[[f64; K]; K]> {
    let mut m = a;
    let mut inv = [[0.0; K]; K];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale_ref = a.iter().flatten().fold(0.0_f64, |s, v| s.max(v.abs()));
    for c in 0..K {
        let p = (c..K).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if !(m[p][c].abs() > 1e-12 * scale_ref) {
            return None;
        }
        m.swap(c, p);
        inv.swap(c, p);
        let d = m[c][c];
        for k in 0..K {
            m[c][k] /= d;
            inv[c][k] /= d;
        }
        for r in 0..K {
            if r != c {
                let f = m[r][c];
                for k in 0..K {
                    m[r][k] -= f * m[c][k];
                    inv[r][k] -= f * inv[c][k];
                }
            }
        }
    }
    Some(inv)
}

/// The full nodal displacement (m, shape (n_nodes, 3), clamped components zero) from the
/// structure's free displacements `u_free` (shape (n_free,)), by a constant sparse product.
///
/// # Errors
/// Shape errors from the graph.
#[track_caller]
pub fn nodal_displacement(g: &mut Graph, asm: &Assembly, u_free: VarId) -> Result<VarId, EelError> {
    let t: Vec<(usize, usize, f64)> = asm.free_dofs.iter().enumerate().map(|(k, &d)| (d as usize, k, 1.0)).collect();
    let expand = SparseMatrix::from_triplets(3 * asm.n_nodes(), asm.n_free(), &t)?;
    let full = sparse_mat_vec(g, &expand, u_free)?;
    Ok(reshape(g, full, [asm.n_nodes(), 3])?)
}

/// The 5 control vectors (m, shape (5, 3), module frame = body axes) of the least-squares fit
/// of `nodal_displacement` (shape (n_nodes, 3), the module mesh's nodes in order).
///
/// # Errors
/// As [`displacement_fit_matrix`]; shape errors.
#[track_caller]
pub fn displacement_fit(g: &mut Graph, module: &ModuleMesh, nodal_displacement: VarId) -> Result<VarId, EelError> {
    let f = displacement_fit_matrix(module)?;
    Ok(sparse_mat_vec(g, &f, nodal_displacement)?)
}

/// The constant data of the dynamic geometry on one body: each module's parametric extent,
/// the control-point slabs' parameters and the signed time weights.
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicGeometry {
    /// The options it was built with.
    pub options: DynamicOptions,
    /// Each module's parametric extent `(u_rear, u_front)` in the body's u.
    pub module_u: Vec<(f64, f64)>,
    /// The body's u parameter of each control-point slab (Greville abscissae), `n_u` values.
    pub slab_u: Vec<f64>,
    /// Control points per slab (`n_v·n_w`).
    pub slab_size: usize,
    /// `s[k][m] = sin(2π k/N − φ_m)` at each instant `k = 0..=N`.
    pub weights: Vec<Vec<f64>>,
}

impl DynamicGeometry {
    /// The dynamic geometry of `geo`'s body; module extents are found by projecting
    /// `(x, 0, 0)` at each module end into the baseline body.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] for no module, zero steps, an odd step count, or a
    /// module with `x_front ≤ x_rear`; projection errors.
    pub fn new(geo: &EelGeometry, options: &DynamicOptions) -> Result<Self, EelError> {
        let n = options.steps_per_cycle;
        if options.modules.is_empty() || n == 0 || n % 2 == 1 {
            return Err(GeometryError::InvalidInput(format!(
                "dynamic geometry: needs at least one module and an even, positive number of steps per cycle \
                 (the opposite stroke is half a cycle later), got {} modules and {n} steps",
                options.modules.len()
            ))
            .into());
        }
        let mut points = Vec::new();
        for (m, s) in options.modules.iter().enumerate() {
            if !(s.x_front_m > s.x_rear_m) || !s.phase_rad.is_finite() {
                return Err(GeometryError::InvalidInput(format!(
                    "dynamic geometry: module {} spans x ∈ [{}, {}] m with phase {} rad; needs front > rear",
                    m + 1,
                    s.x_rear_m,
                    s.x_front_m,
                    s.phase_rad
                ))
                .into());
            }
            points.push([s.x_rear_m, 0.0, 0.0]);
            points.push([s.x_front_m, 0.0, 0.0]);
        }
        let (params, _) = geo.embed_points(&points)?;
        let module_u = params.chunks_exact(2).map(|p| (p[0][0], p[1][0])).collect();
        let volume = &geo.body.volume;
        let counts = volume.counts();
        let weights = (0..=n)
            .map(|k| options.modules.iter().map(|s| (2.0 * PI * k as f64 / n as f64 - s.phase_rad).sin()).collect())
            .collect();
        Ok(DynamicGeometry {
            options: options.clone(),
            module_u,
            slab_u: volume.knots()[0].greville(),
            slab_size: counts[1] * counts[2],
            weights,
        })
    }

    /// Number of geometry instants, `N + 1`.
    pub fn n_instants(&self) -> usize {
        self.options.steps_per_cycle + 1
    }

    /// Module `m`'s normalized parameter û at body parameter `u`.
    pub fn u_hat(&self, m: usize, u: f64) -> f64 {
        let (a, b) = self.module_u[m];
        (u - a) / (b - a)
    }

    /// The displacement at body parameter `u` and instant `k` as weights on the stacked control
    /// vectors `[D⁺; D⁻]` (10 values): `Σ_m |s_km|·e(û_m(u))` in the columns of the stroke
    /// `sign s_km` selects.
    pub fn row(&self, k: usize, u: f64) -> [f64; 2 * N_CONTROL_VECTORS] {
        let mut row = [0.0; 2 * N_CONTROL_VECTORS];
        for (m, &s) in self.weights[k].iter().enumerate() {
            let e = displacement_basis(self.u_hat(m, u));
            let off = if s >= 0.0 { 0 } else { N_CONTROL_VECTORS };
            for c in 0..N_CONTROL_VECTORS {
                row[off + c] += s.abs() * e[c];
            }
        }
        row
    }

    /// The constant map from the stacked control vectors (10, 3) to the slab displacements at
    /// every instant, rows `k·n_u + i`.
    fn slab_matrix(&self) -> Result<SparseMatrix, GraphError> {
        let n_u = self.slab_u.len();
        let mut t = Vec::new();
        for k in 0..self.n_instants() {
            for (i, &u) in self.slab_u.iter().enumerate() {
                for (c, v) in self.row(k, u).into_iter().enumerate() {
                    if v != 0.0 {
                        t.push((k * n_u + i, c, v));
                    }
                }
            }
        }
        SparseMatrix::from_triplets(self.n_instants() * n_u, 2 * N_CONTROL_VECTORS, &t)
    }

    /// The constant map from the stacked control vectors to the displacements of mesh nodes
    /// `X = B·P` (`basis` over the body's control points) at every instant, rows
    /// `k·n_nodes + n`: node `n` moves by `Σ_i (Σ_{slab i} B_n,·)·d_i`.
    fn mesh_matrix(&self, basis: &BasisMatrix) -> Result<SparseMatrix, GraphError> {
        let n_u = self.slab_u.len();
        let n_nodes = basis.n_rows();
        // Per node, the weight of each slab (the u basis, by partition of unity in v, w).
        let node_slabs: Vec<Vec<(usize, f64)>> = (0..n_nodes)
            .map(|n| {
                let (cols, vals) = basis.row(n);
                let mut w: Vec<(usize, f64)> = Vec::new();
                for (&c, &v) in cols.iter().zip(vals) {
                    let i = c / self.slab_size;
                    match w.iter_mut().find(|e| e.0 == i) {
                        Some(e) => e.1 += v,
                        None => w.push((i, v)),
                    }
                }
                w
            })
            .collect();
        let mut t = Vec::new();
        for k in 0..self.n_instants() {
            let slab_rows: Vec<[f64; 2 * N_CONTROL_VECTORS]> = self.slab_u.iter().map(|&u| self.row(k, u)).collect();
            debug_assert_eq!(slab_rows.len(), n_u);
            for (n, slabs) in node_slabs.iter().enumerate() {
                let mut row = [0.0; 2 * N_CONTROL_VECTORS];
                for &(i, w) in slabs {
                    for c in 0..2 * N_CONTROL_VECTORS {
                        row[c] += w * slab_rows[i][c];
                    }
                }
                for (c, v) in row.into_iter().enumerate() {
                    if v != 0.0 {
                        t.push((k * n_nodes + n, c, v));
                    }
                }
            }
        }
        SparseMatrix::from_triplets(self.n_instants() * n_nodes, 2 * N_CONTROL_VECTORS, &t)
    }
}

/// The stacked control vectors `[D⁺; D⁻]` (10, 3): the fitted ones and their mirror (z negated).
fn stacked_strokes(g: &mut Graph, control_vectors: VarId) -> Result<VarId, GraphError> {
    let mirror = g.constant(Array::new([1, 3], vec![1.0, 1.0, -1.0]));
    let opposite = mul(g, control_vectors, mirror)?;
    concat(g, &[control_vectors, opposite], 0)
}

/// The body's control points at every geometry instant (m, shape (N + 1, n_ctrl, 3)) from the
/// static control points `body_points` (n_ctrl, 3) and the module's control vectors
/// `control_vectors` (5, 3).
///
/// # Errors
/// Shape errors when `body_points` does not have the body's control-point count.
#[track_caller]
pub fn dynamic_body_points(
    g: &mut Graph,
    dynamic: &DynamicGeometry,
    body_points: VarId,
    control_vectors: VarId,
) -> Result<VarId, EelError> {
    let (n_k, n_u) = (dynamic.n_instants(), dynamic.slab_u.len());
    let n_ctrl = n_u * dynamic.slab_size;
    let strokes = stacked_strokes(g, control_vectors)?;
    let slabs = sparse_mat_vec(g, &dynamic.slab_matrix()?, strokes)?;
    let slabs = reshape(g, slabs, [n_k, n_u, 3])?;
    let of_slab: Vec<usize> = (0..n_ctrl).map(|c| c / dynamic.slab_size).collect();
    let moved = gather(g, slabs, 1, &Indices::vector(of_slab))?;
    let base = reshape(g, body_points, [1, n_ctrl, 3])?;
    let base = broadcast_to(g, base, [n_k, n_ctrl, 3])?;
    Ok(add(g, base, moved)?)
}

/// The nodes `X_k = B·P_k` (m, shape (N + 1, n_nodes, 3)) of a mesh stored as constant
/// parametric coordinates (`basis` over the body's control points, e.g. of
/// [`PanelMesh::params`](crate::geometry::PanelMesh::params)) at every geometry instant, by one
/// composed constant map: equal to `B` applied to [`dynamic_body_points`] at each instant.
///
/// # Errors
/// Shape errors when `body_points` or `basis` do not fit the body.
#[track_caller]
pub fn dynamic_mesh_nodes(
    g: &mut Graph,
    dynamic: &DynamicGeometry,
    basis: &BasisMatrix,
    body_points: VarId,
    control_vectors: VarId,
) -> Result<VarId, EelError> {
    let (n_k, n) = (dynamic.n_instants(), basis.n_rows());
    let strokes = stacked_strokes(g, control_vectors)?;
    let d = sparse_mat_vec(g, &dynamic.mesh_matrix(basis)?, strokes)?;
    let d = reshape(g, d, [n_k, n, 3])?;
    let base = sparse_mat_vec(g, &basis_sparse(basis)?, body_points)?;
    let base = reshape(g, base, [1, n, 3])?;
    let base = broadcast_to(g, base, [n_k, n, 3])?;
    Ok(add(g, base, d)?)
}

/// A mesh's motion over one cycle, as graph variables.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Kinematics {
    /// Nodes at the instants `τ_k = k/N` (m), shape (N + 1, n_nodes, 3).
    pub positions: VarId,
    /// Mid-step nodes `(X_k + X_{k+1})/2` (m), shape (N, n_nodes, 3).
    pub mid_positions: VarId,
    /// Node velocities over each step `(X_{k+1} − X_k)·f·N` (m/s), shape (N, n_nodes, 3).
    pub velocities_m_s: VarId,
}

/// Mid-step positions and velocities from positions at the instants (shape (N + 1, n, 3)) and
/// the frequency `frequency_hz` (scalar): the step is `Δt = 1/(f·N)`.
///
/// # Errors
/// Shape errors.
#[track_caller]
pub fn kinematics(g: &mut Graph, positions: VarId, frequency_hz: VarId) -> Result<Kinematics, EelError> {
    let n_k = g.shape(positions).dims()[0];
    let n = n_k - 1;
    let next = slice(g, positions, 0, 1, n_k, 1)?;
    let prev = slice(g, positions, 0, 0, n, 1)?;
    let sum = add(g, next, prev)?;
    let mid_positions = scale(g, sum, 0.5)?;
    let diff = sub(g, next, prev)?;
    let per_step = scale(g, diff, n as f64)?;
    let shape = g.shape(per_step).clone();
    let f = reshape(g, frequency_hz, [1, 1, 1])?;
    let f = broadcast_to(g, f, shape)?;
    let velocities_m_s = mul(g, per_step, f)?;
    Ok(Kinematics { positions, mid_positions, velocities_m_s })
}

/// The instants of `positions` (shape (K, n, 3)) as a list of K variables of shape (n, 3).
///
/// # Errors
/// Shape errors.
#[track_caller]
pub fn split_instants(g: &mut Graph, positions: VarId) -> Result<Vec<VarId>, EelError> {
    let dims = g.shape(positions).dims().to_vec();
    let parts = split(g, positions, 0, &vec![1; dims[0]])?;
    let mut out = Vec::with_capacity(parts.len());
    for p in parts {
        out.push(reshape(g, p, [dims[1], dims[2]])?);
    }
    Ok(out)
}
