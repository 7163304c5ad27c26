//! The influence-coefficient model operation: the potentials of unit-strength constant
//! doublet and source panels at a set of field points, with hand-derived forward and reverse
//! rules that are model operations too (declining second derivatives).
//!
//! [`influence`] serves body panels (closed surfaces, field points = collocation points) and
//! wake sheets (open surfaces, field points = the body's collocation points) alike: a
//! [`PanelTopology`] is only a list of quadrilaterals over a node array.
//!
//! [`doublet_potential`] is the wake's form: the potential `Σ_j D_ij μ_j` of doublet panels
//! with given strengths, over the first `n_live` panels only, without forming the matrix or
//! the source coefficients. A growing wake in a preallocated buffer passes the number of rows
//! shed so far, so the rows that carry no strength yet cost nothing.

use super::kernel::{Frame, FrameBar, V3, doublet, doublet_jvp, doublet_vjp, pair, pair_jvp, pair_vjp};
use anguilla_graph::{
    ArrayMut, ArrayRef, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId, materialize,
};
use std::sync::Arc;

/// Quadrilateral panels over a node array `[n_nodes, 3]`: the four corner node indices of
/// each panel in kernel order (counter-clockwise seen from the side its normal points to, so
/// `n = (R3 − R1) × (R4 − R2)/‖…‖`). Two equal consecutive corners (or two coincident corner
/// positions) make a triangle.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PanelTopology {
    n_nodes: usize,
    corners: Vec<[usize; 4]>,
}

impl PanelTopology {
    /// Panels with the given corners over `n_nodes` nodes.
    ///
    /// # Errors
    /// A corner index out of range (naming the panel).
    pub fn new(n_nodes: usize, corners: Vec<[usize; 4]>) -> Result<Self, super::FluidError> {
        for (p, c) in corners.iter().enumerate() {
            if let Some(&bad) = c.iter().find(|&&k| k >= n_nodes) {
                return Err(super::FluidError::InvalidInput(format!(
                    "panel {p}: corner node {bad} is out of range ({n_nodes} nodes)"
                )));
            }
        }
        Ok(PanelTopology { n_nodes, corners })
    }
    /// Number of nodes the panels index.
    pub fn n_nodes(&self) -> usize {
        self.n_nodes
    }
    /// Number of panels.
    pub fn n_panels(&self) -> usize {
        self.corners.len()
    }
    /// Corner node indices of each panel, kernel order.
    pub fn corners(&self) -> &[[usize; 4]] {
        &self.corners
    }
    fn corners_of(&self, nodes: &[f64], p: usize) -> [V3; 4] {
        self.corners[p].map(|k| [nodes[3 * k], nodes[3 * k + 1], nodes[3 * k + 2]])
    }
    /// The kernel frame of panel `p` at node coordinates `nodes` (row-major `[n_nodes, 3]`).
    pub(crate) fn frame(&self, nodes: &[f64], p: usize) -> Frame {
        Frame::new(self.corners_of(nodes, p))
    }
}

fn declined(op: &str, at: &Site) -> GraphError {
    GraphError::NotDifferentiable {
        op: op.to_string(),
        op_id: Some(at.op()),
        reason: "a derivative operation of the panel influence model declines second derivatives".into(),
    }
}

fn check_primal(topo: &PanelTopology, name: &str, nodes: &Shape, points: &Shape) -> Result<usize, ShapeError> {
    if nodes.dims() != [topo.n_nodes, 3] {
        return Err(ShapeError::new(format!("{name}: nodes must have shape ({}, 3), found {nodes}", topo.n_nodes)));
    }
    match points.dims() {
        [m, 3] => Ok(*m),
        _ => Err(ShapeError::new(format!("{name}: field points must have shape (M, 3), found {points}"))),
    }
}

fn point(x: &[f64], i: usize) -> V3 {
    [x[3 * i], x[3 * i + 1], x[3 * i + 2]]
}

/// Potentials of unit-strength panels: `doublet[i, j]` is the potential at field point `i` of
/// panel `j` carrying a unit doublet (`μ = 1`, K&P sign: the potential jumps by `−μ` from the
/// panel's inner to its outer side, so it is `+½` just behind the panel's centre and `−½` just
/// in front), `source[i, j]` that of a unit source (`σ = 1`, outflow: `−(1/4π)∫dS/r`).
///
/// # Rules
/// - inputs: nodes `[n_nodes, 3]` (m), field points `[M, 3]` (m); outputs: doublet `[M, N]`
///   and source `[M, N]` (source in m; doublet dimensionless);
/// - jvp: [`InfluenceJvp`]; vjp: [`InfluenceVjp`] (both decline further derivatives).
#[derive(Clone, Debug)]
pub struct Influence {
    topology: Arc<PanelTopology>,
}

impl Influence {
    /// The operation for `topology` (as [`influence`] adds it).
    pub fn new(topology: Arc<PanelTopology>) -> Self {
        Influence { topology }
    }
}

impl Op for Influence {
    fn name(&self) -> &'static str {
        "influence"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [nodes, points] = anguilla_graph::arity::<2>(self, inputs)?;
        let m = check_primal(&self.topology, self.name(), nodes, points)?;
        let out = Shape::from([m, self.topology.n_panels()]);
        Ok(vec![out.clone(), out])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let topo = &self.topology;
        let (nodes, points) = (x[0].data, x[1].data);
        let n = topo.n_panels();
        let m = points.len() / 3;
        let (d_out, s_out) = y.split_at_mut(1);
        let (d_out, s_out) = (&mut *d_out[0].data, &mut *s_out[0].data);
        for j in 0..n {
            let f = topo.frame(nodes, j);
            for i in 0..m {
                let (d, s) = pair(point(points, i), &f);
                d_out[i * n + j] = d;
                s_out[i * n + j] = s;
            }
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None, None]);
        }
        let nodes_dot = materialize(g, x_dot[0], at.input(0));
        let points_dot = materialize(g, x_dot[1], at.input(1));
        let outs = g.apply(
            InfluenceJvp { topology: self.topology.clone() },
            &[at.input(0), at.input(1), nodes_dot, points_dot],
        )?;
        Ok(outs.into_iter().map(Some).collect())
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if y_bar.iter().all(Option::is_none) || !wanted.iter().any(|w| *w) {
            return Ok(vec![None; wanted.len()]);
        }
        let d_bar = materialize(g, y_bar[0], at.output(0));
        let s_bar = materialize(g, y_bar[1], at.output(1));
        let want = [wanted[0], wanted[1]];
        let outs = g.apply(
            InfluenceVjp { topology: self.topology.clone(), wanted: want },
            &[at.input(0), at.input(1), d_bar, s_bar],
        )?;
        let mut it = outs.into_iter();
        Ok(want.iter().map(|&w| if w { it.next() } else { None }).collect())
    }
    fn describe(&self) -> String {
        format!("{} panels over {} nodes", self.topology.n_panels(), self.topology.n_nodes)
    }
}

/// Forward rule of [`Influence`]: `(ḋ, ṡ)` from node and field-point tangents.
///
/// # Rules
/// - inputs: nodes, field points, their tangents (same shapes); outputs: doublet and source
///   tangents `[M, N]`;
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Clone, Debug)]
pub struct InfluenceJvp {
    topology: Arc<PanelTopology>,
}

impl Op for InfluenceJvp {
    fn name(&self) -> &'static str {
        "influence_jvp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [nodes, points, nodes_dot, points_dot] = anguilla_graph::arity::<4>(self, inputs)?;
        let m = check_primal(&self.topology, self.name(), nodes, points)?;
        if nodes_dot != nodes || points_dot != points {
            return Err(ShapeError::new("influence_jvp: tangents must have the shapes of nodes and field points"));
        }
        let out = Shape::from([m, self.topology.n_panels()]);
        Ok(vec![out.clone(), out])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let topo = &self.topology;
        let (nodes, points, nodes_dot, points_dot) = (x[0].data, x[1].data, x[2].data, x[3].data);
        let n = topo.n_panels();
        let m = points.len() / 3;
        let (d_out, s_out) = y.split_at_mut(1);
        let (d_out, s_out) = (&mut *d_out[0].data, &mut *s_out[0].data);
        for j in 0..n {
            let f = topo.frame(nodes, j);
            let fd = f.jvp(topo.corners_of(nodes_dot, j));
            for i in 0..m {
                let (d, s) = pair_jvp(point(points, i), point(points_dot, i), &f, &fd);
                d_out[i * n + j] = d;
                s_out[i * n + j] = s;
            }
        }
        Ok(())
    }
    fn jvp(&self, _g: &mut Graph, at: &Site, _x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _g: &mut Graph, at: &Site, _y_bar: &[Tangent], _wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Reverse rule of [`Influence`]: node and field-point cotangents from `(d̄, s̄)`.
///
/// # Rules
/// - inputs: nodes, field points, `d̄` and `s̄` `[M, N]`; outputs: the wanted ones of the
///   node cotangent `[n_nodes, 3]` and the field-point cotangent `[M, 3]`;
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Clone, Debug)]
pub struct InfluenceVjp {
    topology: Arc<PanelTopology>,
    wanted: [bool; 2],
}

impl Op for InfluenceVjp {
    fn name(&self) -> &'static str {
        "influence_vjp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [nodes, points, d_bar, s_bar] = anguilla_graph::arity::<4>(self, inputs)?;
        let m = check_primal(&self.topology, self.name(), nodes, points)?;
        let out = Shape::from([m, self.topology.n_panels()]);
        if *d_bar != out || *s_bar != out {
            return Err(ShapeError::new(format!("influence_vjp: cotangents must have shape {out}")));
        }
        Ok([nodes, points].iter().zip(self.wanted).filter(|(_, w)| *w).map(|(s, _)| (*s).clone()).collect())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let (nodes_bar, points_bar) = influence_vjp_values(&self.topology, x[0].data, x[1].data, x[2].data, x[3].data);
        let mut outs = y.iter_mut();
        if self.wanted[0] {
            outs.next().expect("an output per wanted input").data.copy_from_slice(&nodes_bar);
        }
        if self.wanted[1] {
            outs.next().expect("an output per wanted input").data.copy_from_slice(&points_bar);
        }
        Ok(())
    }
    fn jvp(&self, _g: &mut Graph, at: &Site, _x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _g: &mut Graph, at: &Site, _y_bar: &[Tangent], _wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Adds the influence matrices `(doublet [M, N], source [M, N])` of the panels `topology` over
/// `nodes` `[n_nodes, 3]` at `field_points` `[M, 3]` to `g` (see [`Influence`] for the signs).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not fit the topology.
#[track_caller]
pub fn influence(
    g: &mut Graph,
    topology: &Arc<PanelTopology>,
    nodes: VarId,
    field_points: VarId,
) -> Result<(VarId, VarId), GraphError> {
    let outs = g.apply(Influence { topology: topology.clone() }, &[nodes, field_points])?;
    Ok((outs[0], outs[1]))
}

/// The influence matrices evaluated directly (no graph), row-major `[M, N]` each: for
/// diagnostics, timings and tests.
pub fn influence_values(topology: &PanelTopology, nodes: &[f64], field_points: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = topology.n_panels();
    let m = field_points.len() / 3;
    let (mut d, mut s) = (vec![0.0; m * n], vec![0.0; m * n]);
    for j in 0..n {
        let f = topology.frame(nodes, j);
        for i in 0..m {
            let (dv, sv) = pair(point(field_points, i), &f);
            d[i * n + j] = dv;
            s[i * n + j] = sv;
        }
    }
    (d, s)
}

/// The reverse rule of the influence matrices evaluated directly: node and field-point
/// cotangents `(X̄ [n_nodes·3], P̄ [M·3])` for cotangents `d̄`, `s̄` `[M, N]` (row-major).
pub fn influence_vjp_values(
    topology: &PanelTopology,
    nodes: &[f64],
    field_points: &[f64],
    d_bar: &[f64],
    s_bar: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let n = topology.n_panels();
    let m = field_points.len() / 3;
    let mut nodes_bar = vec![0.0; nodes.len()];
    let mut points_bar = vec![0.0; field_points.len()];
    for j in 0..n {
        let f = topology.frame(nodes, j);
        let mut fb = FrameBar::default();
        for i in 0..m {
            let (db, sb) = (d_bar[i * n + j], s_bar[i * n + j]);
            if db == 0.0 && sb == 0.0 {
                continue;
            }
            let mut pb = point(&points_bar, i);
            pair_vjp(point(field_points, i), &f, db, sb, &mut pb, &mut fb);
            points_bar[3 * i..3 * i + 3].copy_from_slice(&pb);
        }
        let rb = f.vjp(&fb);
        for (c, &k) in topology.corners[j].iter().enumerate() {
            for d in 0..3 {
                nodes_bar[3 * k + d] += rb[c][d];
            }
        }
    }
    (nodes_bar, points_bar)
}

/// The potential at field points of doublet panels with strengths `μ`, counting only the first
/// `n_live` panels: `φ_i = Σ_{j < n_live} D_ij μ_j` with `D` the doublet matrix of
/// [`Influence`] (the panels from `n_live` on are taken to carry no strength).
///
/// # Rules
/// - inputs: nodes `[n_nodes, 3]` (m), field points `[M, 3]` (m), strengths `[N]` (m²/s),
///   `n_live` a scalar holding a whole number in `0..=N` (rounded; a count, so its derivative
///   is zero); output: potential `[M]` (m²/s);
/// - jvp: [`DoubletPotentialJvp`]; vjp: [`DoubletPotentialVjp`] (both decline further
///   derivatives); no cotangent for `n_live`.
#[derive(Clone, Debug)]
pub struct DoubletPotential {
    topology: Arc<PanelTopology>,
}

impl DoubletPotential {
    /// The operation for `topology` (as [`doublet_potential`] adds it).
    pub fn new(topology: Arc<PanelTopology>) -> Self {
        DoubletPotential { topology }
    }
}

fn check_potential(
    topo: &PanelTopology,
    name: &str,
    nodes: &Shape,
    points: &Shape,
    strengths: &Shape,
    live: &Shape,
) -> Result<usize, ShapeError> {
    let m = check_primal(topo, name, nodes, points)?;
    if strengths.dims() != [topo.n_panels()] {
        return Err(ShapeError::new(format!(
            "{name}: strengths must have shape ({},), found {strengths}",
            topo.n_panels()
        )));
    }
    if live.rank() != 0 {
        return Err(ShapeError::new(format!("{name}: the live panel count must be a scalar, found {live}")));
    }
    Ok(m)
}

/// The live panel count of a `n_live` input: rounded and kept within `0..=n`.
fn live_count(value: f64, n: usize) -> Result<usize, EvalError> {
    if !(value.is_finite() && (-0.5..=n as f64 + 0.5).contains(&value)) {
        return Err(EvalError::domain(format!("doublet potential: live panel count {value} is not in 0..={n}")));
    }
    Ok(value.round() as usize)
}

impl Op for DoubletPotential {
    fn name(&self) -> &'static str {
        "doublet_potential"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [nodes, points, strengths, live] = anguilla_graph::arity::<4>(self, inputs)?;
        let m = check_potential(&self.topology, self.name(), nodes, points, strengths, live)?;
        Ok(vec![Shape::from([m])])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let topo = &self.topology;
        let (nodes, points, mu) = (x[0].data, x[1].data, x[2].data);
        let live = live_count(x[3].data[0], topo.n_panels())?;
        let out = &mut *y[0].data;
        out.fill(0.0);
        for (j, &mu_j) in mu.iter().enumerate().take(live) {
            // A panel without strength adds exactly nothing (its influence is finite).
            if mu_j == 0.0 {
                continue;
            }
            let f = topo.frame(nodes, j);
            for (i, o) in out.iter_mut().enumerate() {
                *o += mu_j * doublet(point(points, i), &f);
            }
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if x_dot[..3].iter().all(Option::is_none) {
            return Ok(vec![None]);
        }
        let dots: Vec<VarId> = (0..3).map(|k| materialize(g, x_dot[k], at.input(k))).collect();
        let outs = g.apply(
            DoubletPotentialJvp { topology: self.topology.clone() },
            &[at.input(0), at.input(1), at.input(2), at.input(3), dots[0], dots[1], dots[2]],
        )?;
        Ok(vec![Some(outs[0])])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let want = [wanted[0], wanted[1], wanted[2]];
        if y_bar[0].is_none() || !want.iter().any(|w| *w) {
            return Ok(vec![None; wanted.len()]);
        }
        let phi_bar = materialize(g, y_bar[0], at.output(0));
        let outs = g.apply(
            DoubletPotentialVjp { topology: self.topology.clone(), wanted: want },
            &[at.input(0), at.input(1), at.input(2), at.input(3), phi_bar],
        )?;
        let mut it = outs.into_iter();
        let mut bars: Vec<Tangent> = want.iter().map(|&w| if w { it.next() } else { None }).collect();
        bars.push(None);
        Ok(bars)
    }
    fn describe(&self) -> String {
        format!("{} doublet panels over {} nodes", self.topology.n_panels(), self.topology.n_nodes)
    }
}

/// Forward rule of [`DoubletPotential`]: `φ̇_i = Σ_{j < n_live} (Ḋ_ij μ_j + D_ij μ̇_j)`.
///
/// # Rules
/// - inputs: nodes, field points, strengths, `n_live`, and the tangents of the first three;
///   output: the potential's tangent `[M]`;
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Clone, Debug)]
pub struct DoubletPotentialJvp {
    topology: Arc<PanelTopology>,
}

impl Op for DoubletPotentialJvp {
    fn name(&self) -> &'static str {
        "doublet_potential_jvp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [nodes, points, strengths, live, nodes_dot, points_dot, strengths_dot] =
            anguilla_graph::arity::<7>(self, inputs)?;
        let m = check_potential(&self.topology, self.name(), nodes, points, strengths, live)?;
        if nodes_dot != nodes || points_dot != points || strengths_dot != strengths {
            return Err(ShapeError::new("doublet_potential_jvp: tangents must have the shapes of their inputs"));
        }
        Ok(vec![Shape::from([m])])
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let topo = &self.topology;
        let (nodes, points, mu) = (x[0].data, x[1].data, x[2].data);
        let live = live_count(x[3].data[0], topo.n_panels())?;
        let (nodes_dot, points_dot, mu_dot) = (x[4].data, x[5].data, x[6].data);
        let out = &mut *y[0].data;
        out.fill(0.0);
        for (j, (&mu_j, &mu_dot_j)) in mu.iter().zip(mu_dot).enumerate().take(live) {
            let f = topo.frame(nodes, j);
            let fd = f.jvp(topo.corners_of(nodes_dot, j));
            for (i, o) in out.iter_mut().enumerate() {
                let p = point(points, i);
                let mut v = mu_dot_j * doublet(p, &f);
                if mu_j != 0.0 {
                    v += mu_j * doublet_jvp(p, point(points_dot, i), &f, &fd);
                }
                *o += v;
            }
        }
        Ok(())
    }
    fn jvp(&self, _g: &mut Graph, at: &Site, _x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _g: &mut Graph, at: &Site, _y_bar: &[Tangent], _wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Reverse rule of [`DoubletPotential`]: node, field-point and strength cotangents from `φ̄`.
///
/// # Rules
/// - inputs: nodes, field points, strengths, `n_live`, `φ̄` `[M]`; outputs: the wanted ones of
///   the node cotangent `[n_nodes, 3]`, the field-point cotangent `[M, 3]` and the strength
///   cotangent `[N]` (zero from `n_live` on);
/// - jvp, vjp: declined ([`GraphError::NotDifferentiable`]).
#[derive(Clone, Debug)]
pub struct DoubletPotentialVjp {
    topology: Arc<PanelTopology>,
    wanted: [bool; 3],
}

impl Op for DoubletPotentialVjp {
    fn name(&self) -> &'static str {
        "doublet_potential_vjp"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let [nodes, points, strengths, live, phi_bar] = anguilla_graph::arity::<5>(self, inputs)?;
        let m = check_potential(&self.topology, self.name(), nodes, points, strengths, live)?;
        if phi_bar.dims() != [m] {
            return Err(ShapeError::new(format!("doublet_potential_vjp: the cotangent must have shape ({m},)")));
        }
        Ok([nodes, points, strengths].iter().zip(self.wanted).filter(|(_, w)| *w).map(|(s, _)| (*s).clone()).collect())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], _ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let topo = &self.topology;
        let (nodes, points, mu, phi_bar) = (x[0].data, x[1].data, x[2].data, x[4].data);
        let live = live_count(x[3].data[0], topo.n_panels())?;
        let mut nodes_bar = vec![0.0; nodes.len()];
        let mut points_bar = vec![0.0; points.len()];
        let mut mu_bar = vec![0.0; mu.len()];
        let geometry_wanted = self.wanted[0] || self.wanted[1];
        for (j, (&mu_j, mu_bar_j)) in mu.iter().zip(mu_bar.iter_mut()).enumerate().take(live) {
            let f = topo.frame(nodes, j);
            let mut fb = FrameBar::default();
            for (i, &pb_i) in phi_bar.iter().enumerate() {
                if pb_i == 0.0 {
                    continue;
                }
                let p = point(points, i);
                if self.wanted[2] {
                    *mu_bar_j += pb_i * doublet(p, &f);
                }
                let d_bar = pb_i * mu_j;
                if geometry_wanted && d_bar != 0.0 {
                    let mut pb = point(&points_bar, i);
                    doublet_vjp(p, &f, d_bar, &mut pb, &mut fb);
                    points_bar[3 * i..3 * i + 3].copy_from_slice(&pb);
                }
            }
            if self.wanted[0] && mu_j != 0.0 {
                let rb = f.vjp(&fb);
                for (c, &k) in topo.corners[j].iter().enumerate() {
                    for d in 0..3 {
                        nodes_bar[3 * k + d] += rb[c][d];
                    }
                }
            }
        }
        let mut outs = y.iter_mut();
        for (w, bar) in self.wanted.iter().zip([nodes_bar, points_bar, mu_bar]) {
            if *w {
                outs.next().expect("an output per wanted input").data.copy_from_slice(&bar);
            }
        }
        Ok(())
    }
    fn jvp(&self, _g: &mut Graph, at: &Site, _x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
    fn vjp(&self, _g: &mut Graph, at: &Site, _y_bar: &[Tangent], _wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(declined(self.name(), at))
    }
}

/// Adds the potential `[M]` at `field_points` `[M, 3]` of the doublet panels `topology` over
/// `nodes` with strengths `strengths` `[N]`, counting the first `n_live` panels (a scalar
/// graph value holding a whole number), to `g` (see [`DoubletPotential`]).
///
/// # Errors
/// [`GraphError::Shape`] when the shapes do not fit the topology.
#[track_caller]
pub fn doublet_potential(
    g: &mut Graph,
    topology: &Arc<PanelTopology>,
    nodes: VarId,
    field_points: VarId,
    strengths: VarId,
    n_live: VarId,
) -> Result<VarId, GraphError> {
    Ok(g.apply(DoubletPotential { topology: topology.clone() }, &[nodes, field_points, strengths, n_live])?[0])
}
