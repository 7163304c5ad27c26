//! Assembly over a fixed sparse pattern: the free-dof map (clamped dofs eliminated), the CSR
//! pattern of `∂R/∂u` with the value position of every cell and facet entry precomputed, and
//! the global residual, tangent and derivative products.
//!
//! Unknowns: the free displacement components (m), in increasing order of the full dof index
//! `3·node + component`. Residual: `R = ∂Π/∂u + Σ_loads sign·P ∫ N n da` (N), restricted to
//! the free dofs.

use super::element::kernel::{Need, Prepared, prepare};
use super::element::shape::{FacetPoint, MAX_NODES, QuadPoint, cell_rule, facet_rule};
use super::loads;
use super::mesh::StructureProblem;
use super::{MeshPart, StructureError};

const NONE: u32 = u32::MAX;

/// A problem prepared for repeated assembly.
#[derive(Debug)]
pub struct Assembly {
    pub(crate) problem: StructureProblem,
    rule: Vec<QuadPoint>,
    tri_rule: Vec<FacetPoint>,
    quad_rule: Vec<FacetPoint>,
    /// Free index of each full dof (`NONE` when clamped).
    pub(crate) free_of: Vec<u32>,
    /// Full dof of each free index.
    pub(crate) free_dofs: Vec<u32>,
    /// CSR pattern of `∂R/∂u` over the free dofs.
    pub(crate) row_starts: Vec<usize>,
    pub(crate) cols: Vec<usize>,
    /// Per cell, the value position of each `(3a + i, 3b + k)` entry (`NONE` if clamped).
    cell_pos: Vec<u32>,
    /// Per load, per facet, positions of `(3a + i, 3b + k)` (stride `(3m)²`, m = 4 reserved).
    facet_pos: Vec<Vec<u32>>,
    params_len: Vec<usize>,
}

/// Parameter values per region, and pressure, for one evaluation.
pub(crate) struct Inputs<'a> {
    pub(crate) u: &'a [f64],
    pub(crate) x: &'a [f64],
    pub(crate) pressure_pa: f64,
    pub(crate) params: &'a [&'a [f64]],
}

impl Assembly {
    /// Validates the problem and works out the free dofs, the pattern and the positions.
    ///
    /// # Errors
    /// [`StructureError::Mesh`] for an inconsistent problem or one with no free dof.
    pub fn new(problem: StructureProblem) -> Result<Self, StructureError> {
        problem.validate()?;
        let mesh = &problem.mesh;
        let n_nodes = mesh.n_nodes();
        let mut clamped = vec![false; n_nodes];
        for &c in &problem.clamped_nodes {
            clamped[c as usize] = true;
        }
        let mut fixed = vec![false; 3 * n_nodes];
        for &d in &problem.fixed_dofs {
            fixed[d as usize] = true;
        }
        let mut free_of = vec![NONE; 3 * n_nodes];
        let mut free_dofs = Vec::new();
        for node in 0..n_nodes {
            if !clamped[node] {
                for i in 0..3 {
                    if !fixed[3 * node + i] {
                        free_of[3 * node + i] = free_dofs.len() as u32;
                        free_dofs.push((3 * node + i) as u32);
                    }
                }
            }
        }
        if free_dofs.is_empty() {
            return Err(StructureError::mesh(MeshPart::Problem, "every node is clamped: no unknowns"));
        }
        // Node adjacency through cells and facets.
        let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n_nodes];
        let mut connect = |nodes: &[u32]| {
            for &a in nodes {
                for &b in nodes {
                    adj[a as usize].push(b);
                }
            }
        };
        for c in 0..mesh.n_cells() {
            connect(mesh.cell(c));
        }
        for load in &problem.loads {
            for f in &load.facets {
                connect(f);
            }
        }
        for a in adj.iter_mut() {
            a.sort_unstable();
            a.dedup();
        }
        let mut row_starts = Vec::with_capacity(free_dofs.len() + 1);
        let mut cols = Vec::new();
        row_starts.push(0);
        for &dof in &free_dofs {
            let node = dof as usize / 3;
            for &b in &adj[node] {
                for k in 0..3 {
                    let f = free_of[3 * b as usize + k];
                    if f != NONE {
                        cols.push(f as usize);
                    }
                }
            }
            row_starts.push(cols.len());
        }
        if cols.len() > NONE as usize {
            return Err(StructureError::mesh(MeshPart::Problem, "more than 2^32 tangent entries"));
        }
        let position = |ra: usize, cb: usize| -> u32 {
            let (r, c) = (free_of[ra], free_of[cb]);
            if r == NONE || c == NONE {
                return NONE;
            }
            let row = &cols[row_starts[r as usize]..row_starts[r as usize + 1]];
            (row_starts[r as usize] + row.binary_search(&(c as usize)).expect("entry of the pattern")) as u32
        };
        let n = mesh.shape.n_nodes();
        let mut cell_pos = Vec::with_capacity(mesh.n_cells() * 9 * n * n);
        for c in 0..mesh.n_cells() {
            let cell = mesh.cell(c);
            for a in 0..n {
                for i in 0..3 {
                    for b in 0..n {
                        for k in 0..3 {
                            cell_pos.push(position(3 * cell[a] as usize + i, 3 * cell[b] as usize + k));
                        }
                    }
                }
            }
        }
        let facet_pos = problem
            .loads
            .iter()
            .map(|load| {
                let mut pos = Vec::with_capacity(load.facets.len() * 144);
                for f in &load.facets {
                    for a in 0..4 {
                        for i in 0..3 {
                            for b in 0..4 {
                                for k in 0..3 {
                                    pos.push(if a < f.len() && b < f.len() {
                                        position(3 * f[a] as usize + i, 3 * f[b] as usize + k)
                                    } else {
                                        NONE
                                    });
                                }
                            }
                        }
                    }
                }
                pos
            })
            .collect();
        let params_len = problem.materials.iter().map(|m| m.n_params()).collect();
        Ok(Assembly {
            rule: cell_rule(mesh.shape),
            tri_rule: facet_rule(3),
            quad_rule: facet_rule(4),
            free_of,
            free_dofs,
            row_starts,
            cols,
            cell_pos,
            facet_pos,
            params_len,
            problem,
        })
    }

    /// Number of unknowns (free displacement components).
    pub fn n_free(&self) -> usize {
        self.free_dofs.len()
    }

    /// Number of mesh nodes.
    pub fn n_nodes(&self) -> usize {
        self.problem.mesh.n_nodes()
    }

    /// Number of stored entries of `∂R/∂u`.
    pub fn nnz(&self) -> usize {
        self.cols.len()
    }

    /// The problem.
    pub fn problem(&self) -> &StructureProblem {
        &self.problem
    }

    /// Parameter counts per region.
    pub fn params_len(&self) -> &[usize] {
        &self.params_len
    }

    /// The CSR pattern of `∂R/∂u` over the unknowns: row starts (`n_free + 1`) and column of
    /// each stored entry, in the order of [`tangent_values`](Self::tangent_values).
    pub fn tangent_pattern(&self) -> (&[usize], &[usize]) {
        (&self.row_starts, &self.cols)
    }

    /// The tangent `∂R/∂u` (N/m) at the unknowns `u_free`, node coordinates `x` (m, `3·n_nodes`),
    /// pressure and one parameter vector per region, in the CSR order of
    /// [`tangent_pattern`](Self::tangent_pattern). For diagnostics (stability, eigenmodes); the
    /// solve assembles into its own storage.
    ///
    /// # Errors
    /// [`StructureError::Mesh`] for wrong lengths; [`StructureError::Domain`] for an inverted
    /// cell; [`StructureError::InvalidParameter`] for invalid parameters.
    pub fn tangent_values(
        &self,
        u_free: &[f64],
        x: &[f64],
        pressure_pa: f64,
        params: &[&[f64]],
    ) -> Result<Vec<f64>, StructureError> {
        if u_free.len() != self.n_free() || x.len() != 3 * self.n_nodes() || params.len() != self.params_len.len() {
            return Err(StructureError::mesh(
                MeshPart::Problem,
                format!(
                    "tangent_values: {} unknowns, {} coordinates, {} parameter vectors for {} unknowns, {} nodes, {} regions",
                    u_free.len(),
                    x.len(),
                    params.len(),
                    self.n_free(),
                    self.n_nodes(),
                    self.params_len.len()
                ),
            ));
        }
        let inp = Inputs { u: u_free, x, pressure_pa, params };
        let mut u_full = vec![0.0; 3 * self.n_nodes()];
        let mut values = vec![0.0; self.nnz()];
        self.tangent(&inp, &mut u_full, &mut values)?;
        Ok(values)
    }

    /// The full nodal displacement (`3·n_nodes`, clamped components zero) from the unknowns.
    pub fn expand(&self, u_free: &[f64], full: &mut [f64]) {
        full.iter_mut().for_each(|v| *v = 0.0);
        for (k, &d) in self.free_dofs.iter().enumerate() {
            full[d as usize] = u_free[k];
        }
    }

    fn facet_rule(&self, m: usize) -> &[FacetPoint] {
        if m == 3 { &self.tri_rule } else { &self.quad_rule }
    }

    fn gather(
        &self,
        c: usize,
        x: &[f64],
        u_full: &[f64],
        xe: &mut [[f64; 3]; MAX_NODES],
        ue: &mut [[f64; 3]; MAX_NODES],
    ) {
        for (a, &node) in self.problem.mesh.cell(c).iter().enumerate() {
            let b = 3 * node as usize;
            xe[a] = [x[b], x[b + 1], x[b + 2]];
            ue[a] = [u_full[b], u_full[b + 1], u_full[b + 2]];
        }
    }

    fn prepare_cell(
        &self,
        c: usize,
        inp: &Inputs<'_>,
        u_full: &[f64],
        prep: &mut Prepared,
        need: Need,
    ) -> Result<(), StructureError> {
        let mut xe = [[0.0; 3]; MAX_NODES];
        let mut ue = [[0.0; 3]; MAX_NODES];
        self.gather(c, inp.x, u_full, &mut xe, &mut ue);
        let region = self.problem.mesh.regions[c] as usize;
        let n = self.problem.mesh.shape.n_nodes();
        let (material, params) = match self.problem.materials.get(region) {
            Some(m) => (m, inp.params[region]),
            None => {
                let (m, p) = &self.problem.constant_materials[region - self.problem.materials.len()];
                (m, p.as_slice())
            }
        };
        prepare(prep, &self.rule, n, self.problem.element.mean_dilatation(), material, params, &xe[..n], &ue[..n], need)
            .map_err(|e| e.in_cell(c))
    }

    /// Facet node positions: deformed for follower loads, reference for dead loads.
    fn facet_positions(&self, f: &[u32], follower: bool, x: &[f64], u_full: &[f64], out: &mut [[f64; 3]; 4]) {
        for (a, &node) in f.iter().enumerate() {
            let b = 3 * node as usize;
            for i in 0..3 {
                out[a][i] = x[b + i] + if follower { u_full[b + i] } else { 0.0 };
            }
        }
    }

    fn check_params(&self, params: &[&[f64]]) -> Result<(), StructureError> {
        for (r, m) in self.problem.materials.iter().enumerate() {
            m.validate(params[r])?;
        }
        Ok(())
    }

    /// Total strain energy `Π` (J).
    ///
    /// # Errors
    /// [`StructureError::Domain`] for an inverted cell, invalid parameters otherwise.
    pub(crate) fn energy(&self, inp: &Inputs<'_>, u_full: &mut [f64]) -> Result<f64, StructureError> {
        self.check_params(inp.params)?;
        self.expand(inp.u, u_full);
        let mut prep = Prepared::new();
        let mut total = 0.0;
        for c in 0..self.problem.mesh.n_cells() {
            self.prepare_cell(c, inp, u_full, &mut prep, Need::Residual)?;
            total += prep.energy();
        }
        Ok(total)
    }

    /// Internal plus load forces at every full dof (`3·n_nodes`), clamped dofs included (their
    /// entries are the reaction forces with opposite sign).
    ///
    /// # Errors
    /// As [`residual`](Self::residual).
    pub(crate) fn full_residual(
        &self,
        inp: &Inputs<'_>,
        u_full: &mut [f64],
        r_full: &mut [f64],
    ) -> Result<(), StructureError> {
        self.check_params(inp.params)?;
        self.expand(inp.u, u_full);
        r_full.iter_mut().for_each(|v| *v = 0.0);
        let mut prep = Prepared::new();
        let n = self.problem.mesh.shape.n_nodes();
        let mut re = [0.0; 3 * MAX_NODES];
        for c in 0..self.problem.mesh.n_cells() {
            self.prepare_cell(c, inp, u_full, &mut prep, Need::Residual)?;
            re.iter_mut().for_each(|v| *v = 0.0);
            prep.residual(&mut re);
            for (a, &node) in self.problem.mesh.cell(c).iter().enumerate().take(n) {
                for i in 0..3 {
                    r_full[3 * node as usize + i] += re[3 * a + i];
                }
            }
        }
        let mut xf = [[0.0; 3]; 4];
        let mut fe = [0.0; 12];
        for load in &self.problem.loads {
            for f in &load.facets {
                self.facet_positions(f, load.follower, inp.x, u_full, &mut xf);
                fe.iter_mut().for_each(|v| *v = 0.0);
                loads::add_force(self.facet_rule(f.len()), &xf[..f.len()], load.sign * inp.pressure_pa, &mut fe);
                for (a, &node) in f.iter().enumerate() {
                    for i in 0..3 {
                        r_full[3 * node as usize + i] += fe[3 * a + i];
                    }
                }
            }
        }
        Ok(())
    }

    /// `‖R(u = 0)‖₂` at the reference coordinates and default parameters of neo-Hookean type —
    /// the norm of the load vector (N) at pressure `pressure_pa` (internal forces vanish at
    /// `u = 0` for every stress-free law).
    ///
    /// # Errors
    /// [`StructureError::Domain`] or [`StructureError::InvalidParameter`], as the residual.
    pub fn load_norm(&self, pressure_pa: f64) -> Result<f64, StructureError> {
        let x: Vec<f64> = self.problem.mesh.nodes_m.iter().flatten().copied().collect();
        let nn = 3 * self.n_nodes();
        let (mut uf, mut rf) = (vec![0.0; nn], vec![0.0; nn]);
        let mut r = vec![0.0; self.n_free()];
        let u = vec![0.0; self.n_free()];
        // Stress-free laws give no internal force at u = 0, so any valid parameters do.
        let params: Vec<Vec<f64>> = self.problem.materials.iter().map(default_params).collect();
        let refs: Vec<&[f64]> = params.iter().map(|p| p.as_slice()).collect();
        let inp = Inputs { u: &u, x: &x, pressure_pa, params: &refs };
        self.residual(&inp, &mut uf, &mut rf, &mut r)?;
        Ok(r.iter().map(|v| v * v).sum::<f64>().sqrt())
    }

    /// The residual at the unknowns (`r`, length `n_free`).
    ///
    /// # Errors
    /// [`StructureError::Domain`] when a cell is inverted (`J ≤ 0`) or outside the material's
    /// domain; [`StructureError::InvalidParameter`] for invalid material parameters.
    pub(crate) fn residual(
        &self,
        inp: &Inputs<'_>,
        u_full: &mut [f64],
        r_full: &mut [f64],
        r: &mut [f64],
    ) -> Result<(), StructureError> {
        self.full_residual(inp, u_full, r_full)?;
        for (k, &d) in self.free_dofs.iter().enumerate() {
            r[k] = r_full[d as usize];
        }
        Ok(())
    }

    /// The tangent `∂R/∂u` values in CSR order (follower-load stiffness included).
    ///
    /// # Errors
    /// As [`residual`](Self::residual).
    pub(crate) fn tangent(
        &self,
        inp: &Inputs<'_>,
        u_full: &mut [f64],
        values: &mut [f64],
    ) -> Result<(), StructureError> {
        self.check_params(inp.params)?;
        self.expand(inp.u, u_full);
        values.iter_mut().for_each(|v| *v = 0.0);
        let mut prep = Prepared::new();
        let n = self.problem.mesh.shape.n_nodes();
        let nd = 3 * n;
        let mut ke = [0.0; 576];
        for c in 0..self.problem.mesh.n_cells() {
            self.prepare_cell(c, inp, u_full, &mut prep, Need::Tangent)?;
            prep.tangent(&mut ke);
            let pos = &self.cell_pos[c * nd * nd..(c + 1) * nd * nd];
            for r in 0..nd {
                for col in 0..nd {
                    let p = pos[r * nd + col];
                    if p != NONE {
                        values[p as usize] += ke[r * 24 + col];
                    }
                }
            }
        }
        let mut xf = [[0.0; 3]; 4];
        let mut kf = [0.0; 144];
        for (l, load) in self.problem.loads.iter().enumerate() {
            if !load.follower {
                continue;
            }
            for (fi, f) in load.facets.iter().enumerate() {
                self.facet_positions(f, true, inp.x, u_full, &mut xf);
                kf.iter_mut().for_each(|v| *v = 0.0);
                loads::add_stiffness(self.facet_rule(f.len()), &xf[..f.len()], load.sign * inp.pressure_pa, &mut kf);
                let pos = &self.facet_pos[l][fi * 144..(fi + 1) * 144];
                for (p, v) in pos.iter().zip(kf.iter()) {
                    if *p != NONE {
                        values[*p as usize] += v;
                    }
                }
            }
        }
        Ok(())
    }

    /// Forward derivative `Ṙ = ∂R/∂u·u̇ + ∂R/∂X·Ẋ + ∂R/∂P·Ṗ + Σ ∂R/∂θ·θ̇` into `r_dot`.
    ///
    /// # Errors
    /// As [`residual`](Self::residual).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn jvp(
        &self,
        inp: &Inputs<'_>,
        u_dot: &[f64],
        x_dot: &[f64],
        p_dot: f64,
        params_dot: &[&[f64]],
        u_full: &mut [f64],
        du_full: &mut [f64],
        r_full: &mut [f64],
        r_dot: &mut [f64],
    ) -> Result<(), StructureError> {
        self.check_params(inp.params)?;
        self.expand(inp.u, u_full);
        self.expand(u_dot, du_full);
        r_full.iter_mut().for_each(|v| *v = 0.0);
        let mesh = &self.problem.mesh;
        let n = mesh.shape.n_nodes();
        let mut prep = Prepared::new();
        let mut dre = [0.0; 3 * MAX_NODES];
        let mut due = [[0.0; 3]; MAX_NODES];
        let mut dxe = [[0.0; 3]; MAX_NODES];
        for c in 0..mesh.n_cells() {
            let region = mesh.regions[c] as usize;
            // Constant-material regions have no parameter tangents.
            let dp = params_dot.get(region).copied().unwrap_or(&[]);
            let need = if dp.iter().any(|v| *v != 0.0) { Need::Sensitivity } else { Need::Tangent };
            self.prepare_cell(c, inp, u_full, &mut prep, need)?;
            self.gather(c, x_dot, du_full, &mut dxe, &mut due);
            dre.iter_mut().for_each(|v| *v = 0.0);
            prep.directional(&due[..n], &dxe[..n], dp, &mut dre);
            for (a, &node) in mesh.cell(c).iter().enumerate() {
                for i in 0..3 {
                    r_full[3 * node as usize + i] += dre[3 * a + i];
                }
            }
        }
        let mut xf = [[0.0; 3]; 4];
        let mut fe = [0.0; 12];
        let mut kf = [0.0; 144];
        for load in &self.problem.loads {
            let p = load.sign * inp.pressure_pa;
            for f in &load.facets {
                let m = f.len();
                self.facet_positions(f, load.follower, inp.x, u_full, &mut xf);
                let rule = self.facet_rule(m);
                fe.iter_mut().for_each(|v| *v = 0.0);
                loads::add_force(rule, &xf[..m], load.sign * p_dot, &mut fe);
                kf.iter_mut().for_each(|v| *v = 0.0);
                loads::add_stiffness(rule, &xf[..m], p, &mut kf);
                for a in 0..m {
                    for i in 0..3 {
                        let mut v = fe[3 * a + i];
                        for b in 0..m {
                            let nb = 3 * f[b] as usize;
                            for k in 0..3 {
                                let mut dpos = x_dot[nb + k];
                                if load.follower {
                                    dpos += du_full[nb + k];
                                }
                                v += kf[(3 * a + i) * 12 + 3 * b + k] * dpos;
                            }
                        }
                        r_full[3 * f[a] as usize + i] += v;
                    }
                }
            }
        }
        for (k, &d) in self.free_dofs.iter().enumerate() {
            r_dot[k] = r_full[d as usize];
        }
        Ok(())
    }

    /// Reverse derivative: for the cotangent `r_bar` (free dofs), adds `(∂R/∂u)ᵀ r̄` into
    /// `u_bar`, `(∂R/∂X)ᵀ r̄` into `x_bar`, `(∂R/∂P)ᵀ r̄` into `p_bar` and `(∂R/∂θ)ᵀ r̄` into
    /// `params_bar` — each only when given.
    ///
    /// # Errors
    /// As [`residual`](Self::residual).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn vjp(
        &self,
        inp: &Inputs<'_>,
        r_bar: &[f64],
        u_bar: Option<&mut [f64]>,
        mut x_bar: Option<&mut [f64]>,
        mut p_bar: Option<&mut f64>,
        params_bar: &mut [Option<&mut [f64]>],
        u_full: &mut [f64],
        rb_full: &mut [f64],
        ub_full: &mut [f64],
    ) -> Result<(), StructureError> {
        self.check_params(inp.params)?;
        self.expand(inp.u, u_full);
        self.expand(r_bar, rb_full);
        ub_full.iter_mut().for_each(|v| *v = 0.0);
        let want_u = u_bar.is_some();
        let mesh = &self.problem.mesh;
        let n = mesh.shape.n_nodes();
        let nd = 3 * n;
        let mut prep = Prepared::new();
        let mut ke = [0.0; 576];
        let mut dre = [0.0; 3 * MAX_NODES];
        let zero = [[0.0; 3]; MAX_NODES];
        let mut unit = [[0.0; 3]; MAX_NODES];
        for c in 0..mesh.n_cells() {
            let region = mesh.regions[c] as usize;
            let want_p = params_bar.get(region).is_some_and(|p| p.is_some());
            let want_x = x_bar.is_some();
            if !(want_u || want_p || want_x) {
                continue;
            }
            let need = match (want_u || want_x, want_p) {
                (true, true) => Need::Sensitivity,
                (true, false) => Need::Tangent,
                _ => Need::SensitivityOnly,
            };
            self.prepare_cell(c, inp, u_full, &mut prep, need)?;
            let cell = mesh.cell(c);
            let mut rbe = [0.0; 3 * MAX_NODES];
            for (a, &node) in cell.iter().enumerate() {
                for i in 0..3 {
                    rbe[3 * a + i] = rb_full[3 * node as usize + i];
                }
            }
            if want_u {
                prep.tangent(&mut ke);
                for (b, &node) in cell.iter().enumerate() {
                    for k in 0..3 {
                        let col = 3 * b + k;
                        let mut s = 0.0;
                        for r in 0..nd {
                            s += ke[r * 24 + col] * rbe[r];
                        }
                        ub_full[3 * node as usize + k] += s;
                    }
                }
            }
            if let Some(xb) = x_bar.as_deref_mut() {
                for (b, &node) in cell.iter().enumerate() {
                    for k in 0..3 {
                        unit[b][k] = 1.0;
                        dre.iter_mut().for_each(|v| *v = 0.0);
                        prep.directional(&zero[..n], &unit[..n], &[], &mut dre);
                        unit[b][k] = 0.0;
                        xb[3 * node as usize + k] += dre[..nd].iter().zip(&rbe[..nd]).map(|(a, b)| a * b).sum::<f64>();
                    }
                }
            }
            if want_p && let Some(pb) = params_bar[region].as_deref_mut() {
                prep.parameter_vjp(&rbe[..nd], &mut pb[..self.params_len[region]]);
            }
        }
        let mut xf = [[0.0; 3]; 4];
        let mut fe = [0.0; 12];
        let mut kf = [0.0; 144];
        for load in &self.problem.loads {
            let p = load.sign * inp.pressure_pa;
            for f in &load.facets {
                let m = f.len();
                self.facet_positions(f, load.follower, inp.x, u_full, &mut xf);
                let rule = self.facet_rule(m);
                let mut rbf = [0.0; 12];
                for (a, &node) in f.iter().enumerate() {
                    for i in 0..3 {
                        rbf[3 * a + i] = rb_full[3 * node as usize + i];
                    }
                }
                if let Some(pb) = p_bar.as_deref_mut() {
                    fe.iter_mut().for_each(|v| *v = 0.0);
                    loads::add_force(rule, &xf[..m], load.sign, &mut fe);
                    *pb += fe[..3 * m].iter().zip(&rbf[..3 * m]).map(|(a, b)| a * b).sum::<f64>();
                }
                if want_u && load.follower || x_bar.is_some() {
                    kf.iter_mut().for_each(|v| *v = 0.0);
                    loads::add_stiffness(rule, &xf[..m], p, &mut kf);
                    for (b, &node) in f.iter().enumerate() {
                        for k in 0..3 {
                            let col = 3 * b + k;
                            let s: f64 = (0..3 * m).map(|r| kf[r * 12 + col] * rbf[r]).sum();
                            if want_u && load.follower {
                                ub_full[3 * node as usize + k] += s;
                            }
                            if let Some(xb) = x_bar.as_deref_mut() {
                                xb[3 * node as usize + k] += s;
                            }
                        }
                    }
                }
            }
        }
        if let Some(ub) = u_bar {
            for (k, &d) in self.free_dofs.iter().enumerate() {
                ub[k] += ub_full[d as usize];
            }
        }
        Ok(())
    }
}

/// Valid parameters of a material (for evaluations that do not depend on them).
fn default_params(m: &super::material::Material) -> Vec<f64> {
    use super::material::Law;
    let mut p = match m.law {
        Law::NeoHookean => vec![1e5, 0.3],
        Law::Gent => vec![1e5, 0.3, 10.0],
        Law::Yeoh => vec![1e4, 0.0, 0.0, 0.3],
        Law::MooneyRivlin => vec![1e4, 1e4, 0.3],
        Law::Ogden { terms } => {
            let mut v = Vec::new();
            for _ in 0..terms {
                v.extend_from_slice(&[1e4, 2.0]);
            }
            v.push(0.3);
            v
        }
    };
    if m.mullins {
        p.extend_from_slice(&[2.0, 1e3, 0.1]);
    }
    p
}
