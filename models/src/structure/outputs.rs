//! Outputs of a solved structure as differentiable graph operations — applied work, chamber
//! volume change, bending angle, mean nodal displacement — and post-processed fields
//! (maximum principal stretch, reaction forces).
//!
//! - **Applied work** (paper §3.1): `W = Σ_loads ∫ −p u·n da` with `p = sign·P` and the
//!   deformed normal (follower) or the reference one (dead load): the work of the pressure
//!   tractions `t = −p n` over the displacement at peak load, `P` times the volume swept by the
//!   loaded walls (J). It is not `½PΔV`.
//! - **Chamber volume change** `ΔV = −(1/3)∮(x·n da − X·N dA)` over one load's facets (m³;
//!   positive when the cavity grows; the facet normals point into the cavity).
//! - **Bending angle** (paper §3.1): a degree-(2,2,2) B-spline with 7×3×3 coefficients is fitted
//!   by least squares to the deformed node positions at the nodes' normalized reference
//!   coordinates (over the mesh's bounding box), its tangent `t = ∂x/∂u` is taken at
//!   `(0, ½, ½)`, and the angle is `2(φ(t) − φ(t₀))` with `φ(t) = atan2(−t_z, t_x)` (rad),
//!   `t₀` the tangent of the reference mesh. The fit is linear in the positions, so
//!   `t = Σ_n L_n x_n` with constant weights `L_n`. Sign: positive when the `u = 0` end turns
//!   toward `+z` (the end is at the module's `x = min` face).
//! - **Volume-weighted bending angle**: the same fit with each node weighted by its lumped
//!   share of the reference volume (an eighth of each solid hexahedron it belongs to, a
//!   quarter of each tetrahedron), a quadrature of `∫ |x − S(X)|² dV`. The paper's fit counts
//!   every node once, so its value depends on where a mesh puts its nodes (a structured block
//!   gets as many nodes whatever its size) and changes with the mesh at first order even for an
//!   exact displacement field; the volume-weighted angle is a quadrature of one integral and
//!   converges at second order, which is what a mesh convergence study of the displacement
//!   field needs.

use super::assemble::Assembly;
use super::element::shape::{MAX_NODES, cell_rule, facet_rule};
use super::loads::flux;
use super::op::{declined, eval_error};
use super::{DomainViolation, StructureError};
use anguilla_graph::materialize;
use anguilla_graph::{
    ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
};
use nalgebra::{DMatrix, DVector};
use std::fmt::Debug;
use std::sync::Arc;

/// A scalar output `f(u, X, P)` with its gradient.
pub(crate) trait Functional: Debug + Send + Sync + 'static {
    /// The op name.
    fn name(&self) -> &'static str;
    /// `f` at the full displacement `u` (3·n_nodes), coordinates `x` and pressure `p`.
    fn value(&self, asm: &Assembly, u: &[f64], x: &[f64], p: f64) -> Result<f64, StructureError>;
    /// Adds `∂f/∂u` (full dofs) into `gu`, `∂f/∂X` into `gx`; returns `∂f/∂P`.
    fn gradient(
        &self,
        asm: &Assembly,
        u: &[f64],
        x: &[f64],
        p: f64,
        gu: &mut [f64],
        gx: &mut [f64],
    ) -> Result<f64, StructureError>;
}

/// The mean of one displacement component over a node set (m).
#[derive(Debug)]
pub(crate) struct NodalMean {
    pub(crate) nodes: Vec<u32>,
    pub(crate) component: usize,
}

impl Functional for NodalMean {
    fn name(&self) -> &'static str {
        "mean_displacement"
    }
    fn value(&self, _: &Assembly, u: &[f64], _: &[f64], _: f64) -> Result<f64, StructureError> {
        Ok(self.nodes.iter().map(|&n| u[3 * n as usize + self.component]).sum::<f64>() / self.nodes.len() as f64)
    }
    fn gradient(
        &self,
        _: &Assembly,
        _: &[f64],
        _: &[f64],
        _: f64,
        gu: &mut [f64],
        _: &mut [f64],
    ) -> Result<f64, StructureError> {
        let w = 1.0 / self.nodes.len() as f64;
        for &n in &self.nodes {
            gu[3 * n as usize + self.component] += w;
        }
        Ok(0.0)
    }
}

fn facet_nodes(f: &[u32], x: &[f64], u: &[f64], follower: bool) -> ([[f64; 3]; 4], [[f64; 3]; 4]) {
    let mut pos = [[0.0; 3]; 4];
    let mut disp = [[0.0; 3]; 4];
    for (a, &n) in f.iter().enumerate() {
        let b = 3 * n as usize;
        for i in 0..3 {
            disp[a][i] = u[b + i];
            pos[a][i] = x[b + i] + if follower { u[b + i] } else { 0.0 };
        }
    }
    (pos, disp)
}

/// The applied work of the pressure loads (J).
#[derive(Debug)]
pub(crate) struct AppliedWork;

impl Functional for AppliedWork {
    fn name(&self) -> &'static str {
        "applied_work"
    }
    fn value(&self, asm: &Assembly, u: &[f64], x: &[f64], p: f64) -> Result<f64, StructureError> {
        let mut w = 0.0;
        for load in &asm.problem().loads {
            for f in &load.facets {
                let (pos, disp) = facet_nodes(f, x, u, load.follower);
                w += flux(&facet_rule(f.len()), &pos[..f.len()], &disp[..f.len()], -load.sign * p, None, None);
            }
        }
        Ok(w)
    }
    fn gradient(
        &self,
        asm: &Assembly,
        u: &[f64],
        x: &[f64],
        p: f64,
        gu: &mut [f64],
        gx: &mut [f64],
    ) -> Result<f64, StructureError> {
        let mut dp = 0.0;
        let mut gw = [0.0; 12];
        let mut gpos = [0.0; 12];
        for load in &asm.problem().loads {
            for f in &load.facets {
                let m = f.len();
                let (pos, disp) = facet_nodes(f, x, u, load.follower);
                gw.iter_mut().for_each(|v| *v = 0.0);
                gpos.iter_mut().for_each(|v| *v = 0.0);
                dp += flux(&facet_rule(m), &pos[..m], &disp[..m], -load.sign, Some(&mut gw), Some(&mut gpos));
                for (a, &n) in f.iter().enumerate() {
                    for i in 0..3 {
                        let d = 3 * n as usize + i;
                        gu[d] += p * (gw[3 * a + i] + if load.follower { gpos[3 * a + i] } else { 0.0 });
                        gx[d] += p * gpos[3 * a + i];
                    }
                }
            }
        }
        Ok(dp)
    }
}

/// The volume change of the cavity bounded by load `load`'s facets (m³).
#[derive(Debug)]
pub(crate) struct ChamberVolumeChange {
    pub(crate) load: usize,
}

impl Functional for ChamberVolumeChange {
    fn name(&self) -> &'static str {
        "chamber_volume_change"
    }
    fn value(&self, asm: &Assembly, u: &[f64], x: &[f64], _: f64) -> Result<f64, StructureError> {
        let load = &asm.problem().loads[self.load];
        let mut v = 0.0;
        for f in &load.facets {
            let m = f.len();
            let rule = facet_rule(m);
            let (pos, _) = facet_nodes(f, x, u, true);
            let (refp, _) = facet_nodes(f, x, u, false);
            v += flux(&rule, &pos[..m], &pos[..m], -1.0 / 3.0, None, None)
                - flux(&rule, &refp[..m], &refp[..m], -1.0 / 3.0, None, None);
        }
        Ok(v)
    }
    fn gradient(
        &self,
        asm: &Assembly,
        u: &[f64],
        x: &[f64],
        _: f64,
        gu: &mut [f64],
        gx: &mut [f64],
    ) -> Result<f64, StructureError> {
        let load = &asm.problem().loads[self.load];
        let mut g1 = [0.0; 12];
        let mut g2 = [0.0; 12];
        for f in &load.facets {
            let m = f.len();
            let rule = facet_rule(m);
            let (pos, _) = facet_nodes(f, x, u, true);
            let (refp, _) = facet_nodes(f, x, u, false);
            g1.iter_mut().for_each(|v| *v = 0.0);
            g2.iter_mut().for_each(|v| *v = 0.0);
            // x appears both as the field and as the surface: add both gradients.
            let mut gr1 = [0.0; 12];
            let mut gr2 = [0.0; 12];
            flux(&rule, &pos[..m], &pos[..m], -1.0 / 3.0, Some(&mut g1), Some(&mut g2));
            flux(&rule, &refp[..m], &refp[..m], -1.0 / 3.0, Some(&mut gr1), Some(&mut gr2));
            for (a, &n) in f.iter().enumerate() {
                for i in 0..3 {
                    let d = 3 * n as usize + i;
                    let cur = g1[3 * a + i] + g2[3 * a + i];
                    gu[d] += cur;
                    gx[d] += cur - gr1[3 * a + i] - gr2[3 * a + i];
                }
            }
        }
        Ok(0.0)
    }
}

/// The paper's bending angle (rad) through the tangent weights `L_n`.
#[derive(Debug)]
pub(crate) struct BendingAngle {
    pub(crate) weights: Vec<f64>,
}

/// Open-uniform B-spline basis values and derivatives of degree 2 with `n` functions at `s`.
fn bspline2(n: usize, s: f64) -> (Vec<f64>, Vec<f64>) {
    let inner = n - 2;
    let mut knots = vec![0.0, 0.0, 0.0];
    for k in 1..inner {
        knots.push(k as f64 / inner as f64);
    }
    knots.extend_from_slice(&[1.0, 1.0, 1.0]);
    let s = s.clamp(0.0, 1.0);
    let span = (2..n).find(|&i| s >= knots[i] && s < knots[i + 1]).unwrap_or(n - 1);
    // Cox–de Boor for degree 0..2 on the span, with derivatives of the degree-2 functions.
    let mut b0 = vec![0.0; knots.len() - 1];
    b0[span] = 1.0;
    let level = |prev: &[f64], deg: usize| -> Vec<f64> {
        let mut out = vec![0.0; prev.len() - 1];
        for i in 0..out.len() {
            let (a, b) = (knots[i + deg] - knots[i], knots[i + deg + 1] - knots[i + 1]);
            let l = if a > 0.0 { (s - knots[i]) / a * prev[i] } else { 0.0 };
            let r = if b > 0.0 { (knots[i + deg + 1] - s) / b * prev[i + 1] } else { 0.0 };
            out[i] = l + r;
        }
        out
    };
    let b1 = level(&b0, 1);
    let b2 = level(&b1, 2);
    let mut d = vec![0.0; n];
    for i in 0..n {
        let (a, b) = (knots[i + 2] - knots[i], knots[i + 3] - knots[i + 1]);
        d[i] = if a > 0.0 { 2.0 * b1[i] / a } else { 0.0 } - if b > 0.0 { 2.0 * b1[i + 1] / b } else { 0.0 };
    }
    (b2[..n].to_vec(), d)
}

impl BendingAngle {
    /// Weights for the reference mesh of `asm`: `L = W B (BᵀWB)⁺ b′`, the minimum-norm weighted
    /// least-squares fit (eigenvalues of `BᵀWB` below 1e-12 of the largest are dropped, so the
    /// fit is defined on coarse meshes too); `W` is the identity on the structure's nodes (the
    /// paper's fit) or, with `volume_weighted`, their lumped reference volumes.
    pub(crate) fn new(asm: &Assembly, volume_weighted: bool) -> Self {
        let problem = asm.problem();
        let mesh = &problem.mesh;
        let nodes = &mesh.nodes_m;
        // The fit is to the structure's nodes: those of constant-material cells only (the
        // contact fill inside the chambers) get weight zero.
        let mut node_weight = vec![0.0; nodes.len()];
        let rule = cell_rule(mesh.shape);
        let n_cell_nodes = mesh.shape.n_nodes();
        for c in 0..mesh.n_cells() {
            if (mesh.regions[c] as usize) < problem.materials.len() {
                let share = if volume_weighted {
                    reference_volume(&rule, mesh.cell(c).iter().map(|&n| nodes[n as usize])) / n_cell_nodes as f64
                } else {
                    1.0
                };
                for &n in mesh.cell(c) {
                    node_weight[n as usize] = if volume_weighted { node_weight[n as usize] + share } else { 1.0 };
                }
            }
        }
        let solid: Vec<bool> = node_weight.iter().map(|&w| w > 0.0).collect();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for x in nodes.iter().zip(&solid).filter(|(_, s)| **s).map(|(x, _)| x) {
            for i in 0..3 {
                lo[i] = lo[i].min(x[i]);
                hi[i] = hi[i].max(x[i]);
            }
        }
        let dims = [7usize, 3, 3];
        let nb = dims.iter().product::<usize>();
        let basis = |x: &[f64; 3]| {
            let s: Vec<f64> = (0..3).map(|i| (x[i] - lo[i]) / (hi[i] - lo[i])).collect();
            let (bu, du) = bspline2(dims[0], s[0]);
            let (bv, _) = bspline2(dims[1], s[1]);
            let (bw, _) = bspline2(dims[2], s[2]);
            (bu, du, bv, bw)
        };
        let mut b = DMatrix::<f64>::zeros(nodes.len(), nb);
        for (r, x) in nodes.iter().enumerate().filter(|(r, _)| solid[*r]) {
            let (bu, _, bv, bw) = basis(x);
            for i in 0..dims[0] {
                for j in 0..dims[1] {
                    for k in 0..dims[2] {
                        b[(r, (i * dims[1] + j) * dims[2] + k)] = bu[i] * bv[j] * bw[k];
                    }
                }
            }
        }
        let (_, du, bv, bw) = basis(&[lo[0], 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])]);
        let mut bp = DVector::<f64>::zeros(nb);
        for i in 0..dims[0] {
            for j in 0..dims[1] {
                for k in 0..dims[2] {
                    // ∂/∂u of the parametric coordinate; the 1/(hi − lo) factor cancels in the angle.
                    bp[(i * dims[1] + j) * dims[2] + k] = du[i] * bv[j] * bw[k];
                }
            }
        }
        // Minimum-norm least squares through the eigen-decomposition of BᵀB, dropping
        // directions the nodes do not determine (coarse meshes have fewer nodes than basis
        // functions in some direction).
        let wb = DMatrix::<f64>::from_fn(nodes.len(), nb, |r, c| node_weight[r] * b[(r, c)]);
        let btb = b.transpose() * &wb;
        let eig = nalgebra::SymmetricEigen::new(btb);
        let top = eig.eigenvalues.iter().fold(0.0f64, |a, &v| a.max(v));
        let mut z = DVector::<f64>::zeros(nb);
        for k in 0..nb {
            let s = eig.eigenvalues[k];
            if s > 1e-12 * top {
                let v = eig.eigenvectors.column(k);
                z += v * (v.dot(&bp) / s);
            }
        }
        let l = &wb * z;
        BendingAngle { weights: l.iter().copied().collect() }
    }

    fn tangent(&self, x: &[f64], u: Option<&[f64]>) -> [f64; 3] {
        let mut t = [0.0; 3];
        for (n, &w) in self.weights.iter().enumerate() {
            for i in 0..3 {
                t[i] += w * (x[3 * n + i] + u.map_or(0.0, |u| u[3 * n + i]));
            }
        }
        t
    }
}

/// The volume of a cell with nodes `xe` by the cell's quadrature rule.
fn reference_volume(rule: &[super::element::shape::QuadPoint], xe: impl Iterator<Item = [f64; 3]>) -> f64 {
    let xe: Vec<[f64; 3]> = xe.collect();
    rule.iter()
        .map(|q| {
            let j = nalgebra::Matrix3::<f64>::from_fn(|i, k| xe.iter().zip(&q.dn).map(|(x, dn)| x[i] * dn[k]).sum());
            j.determinant().abs() * q.weight
        })
        .sum()
}

fn phi(t: &[f64; 3]) -> (f64, f64, f64) {
    let r2 = t[0] * t[0] + t[2] * t[2];
    ((-t[2]).atan2(t[0]), t[2] / r2, -t[0] / r2)
}

impl Functional for BendingAngle {
    fn name(&self) -> &'static str {
        "bending_angle"
    }
    fn value(&self, _: &Assembly, u: &[f64], x: &[f64], _: f64) -> Result<f64, StructureError> {
        let (a, _, _) = phi(&self.tangent(x, Some(u)));
        let (a0, _, _) = phi(&self.tangent(x, None));
        Ok(2.0 * (a - a0))
    }
    fn gradient(
        &self,
        _: &Assembly,
        u: &[f64],
        x: &[f64],
        _: f64,
        gu: &mut [f64],
        gx: &mut [f64],
    ) -> Result<f64, StructureError> {
        let (_, dx, dz) = phi(&self.tangent(x, Some(u)));
        let (_, dx0, dz0) = phi(&self.tangent(x, None));
        for (n, &w) in self.weights.iter().enumerate() {
            gu[3 * n] += 2.0 * w * dx;
            gu[3 * n + 2] += 2.0 * w * dz;
            gx[3 * n] += 2.0 * w * (dx - dx0);
            gx[3 * n + 2] += 2.0 * w * (dz - dz0);
        }
        Ok(0.0)
    }
}

/// A scalar output of the solved structure.
///
/// # Rules
/// - inputs `u` (free dofs), `X`, `P`; output the functional's value (scalar);
/// - jvp: `StructureOutputJvp` (`⟨∇f, (u̇, Ẋ, Ṗ)⟩`); vjp: `StructureOutputVjp` (`ȳ·∇f`); both
///   decline further derivatives.
#[derive(Debug, Clone)]
pub struct StructureOutput {
    asm: Arc<Assembly>,
    f: Arc<dyn Functional>,
}

fn check_uxp(asm: &Assembly, name: &str, s: &[Shape]) -> Result<(), ShapeError> {
    if s.len() < 3 || s[0].dims() != [asm.n_free()] || s[1].dims() != [asm.n_nodes(), 3] || s[2].size() != 1 {
        return Err(ShapeError::new(format!(
            "{name} takes u ({},), X ({}, 3) and a scalar P",
            asm.n_free(),
            asm.n_nodes()
        )));
    }
    Ok(())
}

impl Op for StructureOutput {
    fn name(&self) -> &'static str {
        self.f.name()
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        check_uxp(&self.asm, self.name(), inputs)?;
        Ok(vec![Shape::scalar()])
    }
    fn scratch_len(&self, _: &[Shape]) -> usize {
        3 * self.asm.n_nodes()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        self.asm.expand(x[0].data, ctx.scratch);
        y[0].data[0] = self.f.value(&self.asm, ctx.scratch, x[1].data, x[2].data[0]).map_err(eval_error)?;
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let mut inputs = at.inputs().to_vec();
        for (t, &v) in x_dot.iter().zip(at.inputs()) {
            inputs.push(materialize(g, *t, v));
        }
        Ok(vec![Some(g.apply1(StructureOutputJvp { asm: self.asm.clone(), f: self.f.clone() }, &inputs)?)])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(yb) = y_bar[0] else { return Ok(vec![None; 3]) };
        let mut inputs = at.inputs().to_vec();
        inputs.push(yb);
        let outs = g.apply(StructureOutputVjp { asm: self.asm.clone(), f: self.f.clone() }, &inputs)?;
        Ok((0..3).map(|k| wanted[k].then_some(outs[k])).collect())
    }
}

fn gradient_into(
    op_asm: &Assembly,
    f: &dyn Functional,
    x: &[ArrayRef<'_>],
    scratch: &mut [f64],
    gu_free: &mut [f64],
    gx: &mut [f64],
) -> Result<f64, EvalError> {
    let nn = 3 * op_asm.n_nodes();
    let (u_full, gu) = scratch.split_at_mut(nn);
    op_asm.expand(x[0].data, u_full);
    gu.iter_mut().for_each(|v| *v = 0.0);
    gx.iter_mut().for_each(|v| *v = 0.0);
    let dp = f.gradient(op_asm, u_full, x[1].data, x[2].data[0], gu, gx).map_err(eval_error)?;
    for (k, &d) in op_asm.free_dofs.iter().enumerate() {
        gu_free[k] = gu[d as usize];
    }
    Ok(dp)
}

/// Forward rule of [`StructureOutput`].
#[derive(Debug, Clone)]
pub struct StructureOutputJvp {
    asm: Arc<Assembly>,
    f: Arc<dyn Functional>,
}

impl Op for StructureOutputJvp {
    fn name(&self) -> &'static str {
        "structure_output_jvp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        if inputs.len() != 6 || inputs[..3] != inputs[3..] {
            return Err(ShapeError::new("structure_output_jvp takes u, X, P and their tangents"));
        }
        check_uxp(&self.asm, self.name(), inputs)?;
        Ok(vec![Shape::scalar()])
    }
    fn scratch_len(&self, _: &[Shape]) -> usize {
        6 * self.asm.n_nodes() + self.asm.n_free() + 3 * self.asm.n_nodes()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let nn = 3 * self.asm.n_nodes();
        let (scratch, rest) = ctx.scratch.split_at_mut(2 * nn);
        let (gu, gx) = rest.split_at_mut(self.asm.n_free());
        let dp = gradient_into(&self.asm, &*self.f, x, scratch, gu, &mut gx[..nn])?;
        let dot_u: f64 = gu.iter().zip(x[3].data).map(|(a, b)| a * b).sum();
        let dot_x: f64 = gx[..nn].iter().zip(x[4].data).map(|(a, b)| a * b).sum();
        y[0].data[0] = dot_u + dot_x + dp * x[5].data[0];
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, at: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _: &mut Graph, at: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Reverse rule of [`StructureOutput`]: `(ū, X̄, P̄) = ȳ ∇f`.
#[derive(Debug, Clone)]
pub struct StructureOutputVjp {
    asm: Arc<Assembly>,
    f: Arc<dyn Functional>,
}

impl Op for StructureOutputVjp {
    fn name(&self) -> &'static str {
        "structure_output_vjp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        if inputs.len() != 4 || inputs[3].size() != 1 {
            return Err(ShapeError::new("structure_output_vjp takes u, X, P and a scalar cotangent"));
        }
        check_uxp(&self.asm, self.name(), inputs)?;
        Ok(inputs[..3].to_vec())
    }
    fn scratch_len(&self, _: &[Shape]) -> usize {
        6 * self.asm.n_nodes()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let yb = x[3].data[0];
        let (a, rest) = y.split_at_mut(1);
        let (b, c) = rest.split_at_mut(1);
        let dp = gradient_into(&self.asm, &*self.f, x, ctx.scratch, a[0].data, b[0].data)?;
        a[0].data.iter_mut().for_each(|v| *v *= yb);
        b[0].data.iter_mut().for_each(|v| *v *= yb);
        c[0].data[0] = dp * yb;
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, at: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _: &mut Graph, at: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Which scalar output to build.
#[derive(Clone, Debug, PartialEq)]
pub enum OutputKind {
    /// The applied work of the pressure loads (J), `∫ p u·n da` (see the module docs).
    AppliedWork,
    /// The bending angle (rad), positive toward `+z` at the `x = min` end.
    BendingAngle,
    /// The bending angle (rad) with the fit weighted by the nodes' lumped reference volumes, a
    /// measure that depends far less on where the mesh puts its nodes (see the module docs).
    BendingAngleVolumeWeighted,
    /// The volume change of the cavity of load `index` (m³).
    ChamberVolumeChange {
        /// Index of the load.
        index: usize,
    },
    /// The mean of displacement component `component` (0 = x) over `nodes` (m).
    MeanDisplacement {
        /// Node indices.
        nodes: Vec<u32>,
        /// 0, 1 or 2.
        component: usize,
    },
}

/// Adds a scalar output of the structure to `g`.
///
/// # Errors
/// [`GraphError::Shape`] when the inputs do not fit; [`GraphError::Invalid`] for an unknown
/// load index, an empty node set or a component above 2.
#[track_caller]
pub fn structure_output(
    g: &mut Graph,
    asm: &Arc<Assembly>,
    kind: &OutputKind,
    u: VarId,
    x: VarId,
    pressure: VarId,
) -> Result<VarId, GraphError> {
    let f: Arc<dyn Functional> = match kind {
        OutputKind::AppliedWork => Arc::new(AppliedWork),
        OutputKind::BendingAngle => Arc::new(BendingAngle::new(asm, false)),
        OutputKind::BendingAngleVolumeWeighted => Arc::new(BendingAngle::new(asm, true)),
        OutputKind::ChamberVolumeChange { index } => {
            if *index >= asm.problem().loads.len() {
                return Err(GraphError::Invalid(format!("chamber_volume_change: no load {index}")));
            }
            Arc::new(ChamberVolumeChange { load: *index })
        }
        OutputKind::MeanDisplacement { nodes, component } => {
            if nodes.is_empty() || *component > 2 || nodes.iter().any(|&n| n as usize >= asm.n_nodes()) {
                return Err(GraphError::Invalid(
                    "mean_displacement: needs a non-empty node set of the mesh and a component 0..=2".into(),
                ));
            }
            Arc::new(NodalMean { nodes: nodes.clone(), component: *component })
        }
    };
    g.apply1(StructureOutput { asm: asm.clone(), f }, &[u, x, pressure])
}

/// Per-cell fields of a solution: the largest principal stretch over the cell's points.
///
/// # Errors
/// [`StructureError::Domain`] for an inverted cell.
pub fn max_principal_stretch(asm: &Assembly, u_free: &[f64]) -> Result<Vec<f64>, StructureError> {
    let mesh = &asm.problem().mesh;
    let mut u = vec![0.0; 3 * mesh.n_nodes()];
    asm.expand(u_free, &mut u);
    let rule = cell_rule(mesh.shape);
    let n = mesh.shape.n_nodes();
    let mut out = Vec::with_capacity(mesh.n_cells());
    for c in 0..mesh.n_cells() {
        let mut xe = [[0.0; 3]; MAX_NODES];
        let mut ue = [[0.0; 3]; MAX_NODES];
        for (a, &node) in mesh.cell(c).iter().enumerate() {
            xe[a] = mesh.nodes_m[node as usize];
            let b = 3 * node as usize;
            ue[a] = [u[b], u[b + 1], u[b + 2]];
        }
        let mut best = 0.0f64;
        for q in &rule {
            let mut j0 = nalgebra::Matrix3::<f64>::zeros();
            for a in 0..n {
                for i in 0..3 {
                    for k in 0..3 {
                        j0[(i, k)] += xe[a][i] * q.dn[a][k];
                    }
                }
            }
            let inv_t = j0
                .try_inverse()
                .ok_or(StructureError::Domain { cell: Some(c), violation: DomainViolation::SingularReference })?
                .transpose();
            let mut f = nalgebra::Matrix3::<f64>::identity();
            for a in 0..n {
                let g = inv_t * nalgebra::Vector3::new(q.dn[a][0], q.dn[a][1], q.dn[a][2]);
                for i in 0..3 {
                    for k in 0..3 {
                        f[(i, k)] += ue[a][i] * g[k];
                    }
                }
            }
            let c_mat = f.transpose() * f;
            let e = c_mat.symmetric_eigenvalues();
            best = best.max(e.max().max(0.0).sqrt());
        }
        out.push(best);
    }
    Ok(out)
}

/// Reaction forces per constrained node `(node, [f_x, f_y, f_z])` (N) and their sum (N).
pub type Reactions = (Vec<(u32, [f64; 3])>, [f64; 3]);

/// Reaction forces (N) at the constrained nodes: the negated internal-plus-load force on each
/// fixed component, per node `(node, [f_x, f_y, f_z])`, and their sum.
///
/// # Errors
/// As the residual.
pub fn reaction_forces(
    asm: &Assembly,
    u_free: &[f64],
    x: &[f64],
    pressure_pa: f64,
    params: &[&[f64]],
) -> Result<Reactions, StructureError> {
    let nn = 3 * asm.n_nodes();
    let mut u = vec![0.0; nn];
    let mut r = vec![0.0; nn];
    let inp = super::assemble::Inputs { u: u_free, x, pressure_pa, params };
    asm.full_residual(&inp, &mut u, &mut r)?;
    let mut total = [0.0; 3];
    let mut out = Vec::new();
    let mut nodes: Vec<u32> = asm.problem().clamped_nodes.clone();
    nodes.extend(asm.problem().fixed_dofs.iter().map(|d| d / 3));
    nodes.sort_unstable();
    nodes.dedup();
    for n in nodes {
        let b = 3 * n as usize;
        // Only constrained components carry a reaction; free ones are in equilibrium.
        let mut f = [0.0; 3];
        for i in 0..3 {
            if asm.free_of[b + i] == u32::MAX {
                f[i] = -r[b + i];
            }
        }
        for i in 0..3 {
            total[i] += f[i];
        }
        out.push((n, f));
    }
    Ok((out, total))
}

/// Strain energy of a solution (J).
///
/// # Errors
/// As the residual.
pub fn strain_energy(asm: &Assembly, u_free: &[f64], x: &[f64], params: &[&[f64]]) -> Result<f64, StructureError> {
    let mut u = vec![0.0; 3 * asm.n_nodes()];
    let inp = super::assemble::Inputs { u: u_free, x, pressure_pa: 0.0, params };
    asm.energy(&inp, &mut u)
}
