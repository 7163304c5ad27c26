//! B1: the neo-Hookean energy of a structured Q1 hex mesh and its gradient, built from
//! fine-grained graph operations (gather, einsum, det3, log, sums — no model operation), timed
//! from compiled programs.
//!
//! The mesh, node and corner numbering, quadrature and displacement field are those of the
//! JAX peer program in BENCHMARKS.md, so the energies compare digit for digit.

use crate::error::ModelError;
use anguilla_graph::{Array, Graph, Program, VarId, derivative};
use anguilla_ops::{self as ops, Indices};
use serde::Serialize;
use std::time::Instant;

/// Box extents (m).
const LENGTH_X_M: f64 = 0.1;
const LENGTH_Y_M: f64 = 0.02;
const LENGTH_Z_M: f64 = 0.02;
/// Material: Young's modulus (Pa) and Poisson's ratio.
const YOUNGS_MODULUS_PA: f64 = 0.22e6;
const POISSON_RATIO: f64 = 0.45;

/// Options of B1.
#[derive(Clone, Debug, PartialEq)]
pub struct B1Options {
    /// Mesh sizes (elements along x, y, z) to run, each one record.
    pub sizes: Vec<[usize; 3]>,
    /// Timed repetitions per program (the median is reported).
    pub repetitions: usize,
}

impl Default for B1Options {
    fn default() -> Self {
        B1Options { sizes: vec![[20, 10, 10], [40, 20, 20]], repetitions: 21 }
    }
}

/// One record of B1 (field names fixed by BENCHMARKS.md; extra fields added).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct B1Report {
    /// Always `"B1"`.
    pub bench: &'static str,
    /// Number of hexahedra.
    pub elements: usize,
    /// Number of displacement unknowns.
    pub dofs: usize,
    /// Π (J).
    pub energy: f64,
    /// Median time of one energy evaluation (ms).
    pub t_energy_ms: f64,
    /// Median time of one gradient evaluation (energy included) (ms).
    pub t_grad_ms: f64,
    /// `t_grad_ms / t_energy_ms`.
    pub ratio: f64,
    /// The published reference energy for this size, when there is one.
    pub energy_reference: Option<f64>,
    /// Relative difference from the reference.
    pub energy_rel_error: Option<f64>,
    /// Fastest gradient evaluation (ms).
    pub t_grad_min_ms: f64,
    /// Steps in the compiled gradient program.
    pub grad_steps: usize,
    /// Value memory of the gradient program (MB).
    pub grad_arena_mb: f64,
}

/// The B1 graph: displacement input, energy and its gradient.
pub struct B1Graph {
    /// The graph.
    pub graph: Graph,
    /// Displacements (n_nodes, 3), with the benchmark's field as default value.
    pub u: VarId,
    /// Π.
    pub energy: VarId,
    /// ∂Π/∂u.
    pub gradient: VarId,
    /// Number of elements.
    pub elements: usize,
}

/// The reference energies of BENCHMARKS.md.
pub fn reference_energy(size: [usize; 3]) -> Option<f64> {
    match size {
        [20, 10, 10] => Some(1.4634017204e-02),
        [40, 20, 20] => Some(1.5139715088e-02),
        _ => None,
    }
}

/// Builds the energy and gradient of a `size[0] × size[1] × size[2]` mesh.
///
/// # Errors
/// [`ModelError::InvalidOption`] for an empty mesh; graph errors otherwise.
pub fn build_b1(size: [usize; 3]) -> Result<B1Graph, ModelError> {
    let [nx, ny, nz] = size;
    if nx == 0 || ny == 0 || nz == 0 {
        return Err(ModelError::InvalidOption {
            option: "--size".into(),
            message: format!("B1 needs at least one element along each axis, got {nx}x{ny}x{nz}"),
        });
    }
    let (px, py, pz) = (nx + 1, ny + 1, nz + 1);
    let n_nodes = px * py * pz;
    let node = |i: usize, j: usize, k: usize| (i * py + j) * pz + k;
    let coord = |i: usize, n: usize, l: f64| l * i as f64 / n as f64;
    // Corner order of the peer program.
    const CORNERS: [[usize; 3]; 8] =
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]];
    let n_el = nx * ny * nz;
    let mut connectivity = Vec::with_capacity(n_el * 8);
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                for c in CORNERS {
                    connectivity.push(node(i + c[0], j + c[1], k + c[2]));
                }
            }
        }
    }
    // Reference coordinates and the closed-form displacement.
    let mut x = vec![0.0; n_nodes * 3];
    let mut u0 = vec![0.0; n_nodes * 3];
    for i in 0..px {
        for j in 0..py {
            for k in 0..pz {
                let n = node(i, j, k);
                let p = [coord(i, nx, LENGTH_X_M), coord(j, ny, LENGTH_Y_M), coord(k, nz, LENGTH_Z_M)];
                x[3 * n..3 * n + 3].copy_from_slice(&p);
                let (xi, eta, zeta) = (p[0] / LENGTH_X_M, p[1] / LENGTH_Y_M, p[2] / LENGTH_Z_M);
                u0[3 * n] = 1e-4 * (11.0 * xi + 3.0 * eta + 1.0).sin();
                u0[3 * n + 1] = 1e-4 * (7.0 * eta + 2.0 * zeta + 2.0).cos();
                u0[3 * n + 2] = 1e-4 * (5.0 * zeta + 4.0 * xi + 3.0).sin();
            }
        }
    }
    // Shape-function gradients at the 2×2×2 Gauss points, per element (as the peer does, so
    // nothing here relies on the mesh being regular): dN/dX = dN/dξ · J₀⁻¹, weights det J₀.
    let g = 1.0 / 3f64.sqrt();
    let mut qp = Vec::new();
    for a in [-g, g] {
        for b in [-g, g] {
            for c in [-g, g] {
                qp.push([a, b, c]);
            }
        }
    }
    let signs: [[f64; 3]; 8] = CORNERS.map(|c| c.map(|v| if v == 0 { -1.0 } else { 1.0 }));
    let mut dn_dxi = [[[0.0; 3]; 8]; 8];
    for (q, point) in qp.iter().enumerate() {
        for (a, s) in signs.iter().enumerate() {
            for d in 0..3 {
                let (d1, d2) = ((d + 1) % 3, (d + 2) % 3);
                dn_dxi[q][a][d] = s[d] * (1.0 + s[d1] * point[d1]) * (1.0 + s[d2] * point[d2]) / 8.0;
            }
        }
    }
    let mut dn_dx = vec![0.0; n_el * 8 * 8 * 3];
    let mut weights = vec![0.0; n_el * 8];
    for e in 0..n_el {
        let nodes = &connectivity[8 * e..8 * e + 8];
        for q in 0..8 {
            let mut j0 = nalgebra::Matrix3::<f64>::zeros();
            for (a, &n) in nodes.iter().enumerate() {
                for i in 0..3 {
                    for jj in 0..3 {
                        j0[(i, jj)] += x[3 * n + i] * dn_dxi[q][a][jj];
                    }
                }
            }
            let inv = j0.try_inverse().ok_or_else(|| ModelError::InvalidOption {
                option: "--size".into(),
                message: format!("element {e} is degenerate"),
            })?;
            weights[e * 8 + q] = j0.determinant();
            for a in 0..8 {
                for jj in 0..3 {
                    let mut v = 0.0;
                    for kk in 0..3 {
                        v += dn_dxi[q][a][kk] * inv[(kk, jj)];
                    }
                    dn_dx[((e * 8 + q) * 8 + a) * 3 + jj] = v;
                }
            }
        }
    }
    let mu = YOUNGS_MODULUS_PA / (2.0 * (1.0 + POISSON_RATIO));
    let lambda = YOUNGS_MODULUS_PA * POISSON_RATIO / ((1.0 + POISSON_RATIO) * (1.0 - 2.0 * POISSON_RATIO));

    let mut graph = Graph::new();
    let gr = &mut graph;
    let u = gr.input_with("u", Array::new([n_nodes, 3], u0));
    let dn = gr.constant(Array::new([n_el, 8, 8, 3], dn_dx));
    let w = gr.constant(Array::new([n_el, 8], weights));
    let identity = gr.constant(Array::new([3, 3], vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]));
    // u_e = u[connectivity]: (E, 8, 3); F = I + Σ_a u_e[a, i] · dN/dX[q, a, j]: (E, 8, 3, 3).
    let ue = ops::gather(gr, u, 0, &Indices::new([n_el, 8], connectivity))?;
    let grad_u = ops::einsum(gr, "eai,eqaj->eqij", &[ue, dn])?;
    let f = ops::add(gr, grad_u, identity)?;
    let det = ops::det3(gr, f)?;
    let i1 = ops::einsum(gr, "eqij,eqij->eq", &[f, f])?;
    let ln_j = ops::log(gr, det)?;
    // ψ = μ/2 (I₁ − 3) − μ ln J + λ/2 (ln J)²
    let a = ops::shift(gr, i1, -3.0)?;
    let a = ops::scale(gr, a, 0.5 * mu)?;
    let b = ops::scale(gr, ln_j, -mu)?;
    let c = ops::square(gr, ln_j)?;
    let c = ops::scale(gr, c, 0.5 * lambda)?;
    let psi = ops::add(gr, a, b)?;
    let psi = ops::add(gr, psi, c)?;
    let energy = ops::einsum(gr, "eq,eq->", &[psi, w])?;
    gr.set_name(energy, "energy");
    let gradient = derivative(gr, energy, &[u])?[0];
    Ok(B1Graph { graph, u, energy, gradient, elements: n_el })
}

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// Runs B1 for one mesh size.
///
/// # Errors
/// As [`build_b1`], and evaluation errors.
pub fn run_b1_size(size: [usize; 3], repetitions: usize) -> Result<B1Report, ModelError> {
    let b = build_b1(size)?;
    let mut energy_program = Program::compile(&b.graph, &[b.energy])?;
    let mut gradient_program = Program::compile(&b.graph, &[b.energy, b.gradient])?;
    let time = |p: &mut Program| -> Result<Vec<f64>, ModelError> {
        p.run()?; // warm-up
        let mut t = Vec::with_capacity(repetitions);
        for _ in 0..repetitions.max(1) {
            let start = Instant::now();
            p.run()?;
            t.push(start.elapsed().as_secs_f64() * 1e3);
        }
        Ok(t)
    };
    let te = time(&mut energy_program)?;
    let tg = time(&mut gradient_program)?;
    let energy = energy_program.get(b.energy)?[0];
    let reference = reference_energy(size);
    let t_energy_ms = median(te);
    let t_grad_min_ms = tg.iter().copied().fold(f64::INFINITY, f64::min);
    let t_grad_ms = median(tg);
    let n_nodes = (size[0] + 1) * (size[1] + 1) * (size[2] + 1);
    Ok(B1Report {
        bench: "B1",
        elements: b.elements,
        dofs: 3 * n_nodes,
        energy,
        t_energy_ms,
        t_grad_ms,
        ratio: t_grad_ms / t_energy_ms,
        energy_reference: reference,
        energy_rel_error: reference.map(|r| (energy - r).abs() / r.abs()),
        t_grad_min_ms,
        grad_steps: gradient_program.n_steps(),
        grad_arena_mb: gradient_program.arena_len() as f64 * 8.0 / 1e6,
    })
}

/// Parses `--size` for B1: `NXxNYxNZ`, several separated by commas.
///
/// # Errors
/// [`ModelError::InvalidOption`] naming what could not be read.
pub fn parse_b1_sizes(text: &str) -> Result<Vec<[usize; 3]>, ModelError> {
    text.split(',')
        .map(|part| {
            let dims: Vec<usize> = part.trim().split('x').filter_map(|d| d.trim().parse().ok()).collect();
            match dims[..] {
                [a, b, c] if a > 0 && b > 0 && c > 0 => Ok([a, b, c]),
                _ => Err(ModelError::InvalidOption {
                    option: "--size".into(),
                    message: format!("B1 takes mesh sizes like 40x20x20 (comma-separated), got '{part}'"),
                }),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::{CheckOptions, check_derivatives};

    #[test]
    fn energy_matches_the_reference_to_ten_digits() {
        let b = build_b1([20, 10, 10]).unwrap();
        let mut p = Program::compile(&b.graph, &[b.energy]).unwrap();
        p.run().unwrap();
        let e = p.get(b.energy).unwrap()[0];
        let r = reference_energy([20, 10, 10]).unwrap();
        assert!((e - r).abs() <= 1e-10 * r, "energy {e:.12e}, reference {r:.12e}");
    }

    #[test]
    fn gradient_passes_a_derivative_check_on_a_small_mesh() {
        // Displacements are ~1e-4 m but the energy's curvature scale is the element size, so the
        // finite-difference step uses a typical magnitude of 1e-2 m (a step of ~1e-10 m would
        // drown in the round-off of I₁ − 3).
        let b = build_b1([2, 1, 1]).unwrap();
        let opts = CheckOptions { typical: Some(1e-2), ..CheckOptions::default() };
        let r = check_derivatives(&b.graph, &[b.energy], &[b.u], &[], &opts).unwrap();
        assert!(r.passed, "{r}");
    }

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_b1_sizes("40x20x20").unwrap(), vec![[40, 20, 20]]);
        assert_eq!(parse_b1_sizes("2x1x1,4x2x2").unwrap(), vec![[2, 1, 1], [4, 2, 2]]);
        assert!(parse_b1_sizes("40x20").is_err());
    }
}
