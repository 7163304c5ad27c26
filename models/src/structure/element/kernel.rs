//! Element kernels: residual, tangent stiffness and directional derivatives (with respect to
//! displacements, node coordinates and material parameters) of one cell, for full integration
//! and for the mean-dilatation (Q1/P0) formulation.
//!
//! # Mean dilatation
//! The cell energy is `Π_e = Σ_q ω_q ψ(F̄_q)` with `F̄ = (θ/J)^{1/3} F` and `θ = v_e/V_e`
//! (deformed over reference cell volume). This is the energy-consistent F-bar form of the
//! Q1/P0 three-field formulation: the deviatoric part of `F` is kept at each point, the
//! volume change is the cell mean, so the `λ/2 (ln J)²` term constrains one mode per cell and
//! does not lock. Residual and tangent are the exact first and second derivatives of `Π_e`
//! (the tangent is symmetric). With `ψ̂(F, θ) = ψ((θ/J)^{1/3} F)`, `α = (θ/J)^{1/3}`,
//! `G = F⁻ᵀ`, `P̄ = P(F̄)`, `Ā = A(F̄)`, `s = P̄:F̄`, `m = Ā:F̄`, `c = F̄:Ā:F̄`:
//! - `ψ̂_F = αP̄ − (s/3)G`, `ψ̂_θ = s/(3θ)`,
//! - `ψ̂_FF = α²Ā − (α/3)(G⊗(m + P̄) + (m + P̄)⊗G) + (c + s)/9 G⊗G + (s/3) Q` with
//!   `Q_{iJkL} = G_iL G_kJ`,
//! - `ψ̂_Fθ = α/(3θ)(m + P̄) − (c + s)/(9θ) G`, `ψ̂_θθ = (c − 2s)/(9θ²)`;
//!
//! and with `P_θ = Σ_q ω_q ψ̂_θ`, `b_a = (1/V)Σ_q ω_q J_q G_q g_a`:
//! `R_a = Σ_q ω_q (ψ̂_F + (P_θ/V) J G) g_a`.
//!
//! # Shape sensitivity
//! For a change `δX` of the node coordinates, with `δH = Σ_b δX_b ⊗ g_b`:
//! `δg_a = −δHᵀ g_a`, `δω = ω tr δH`, `δF = −(F − I) δH`.

use super::shape::{MAX_NODES, MAX_QP, QuadPoint};
use crate::structure::material::{MAX_PARAMS, Material, Tangent9};
use crate::structure::{DomainViolation, StructureError};
use nalgebra::{Matrix3, Vector3};

/// Row-major flattening index of `(i, J)`.
#[inline]
fn idx(i: usize, j: usize) -> usize {
    3 * i + j
}

/// `D : X` for a 9×9 `D` and a 3×3 `X` (row-major pairing).
fn contract(d: &Tangent9, x: &Matrix3<f64>) -> Matrix3<f64> {
    let mut out = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            let mut s = 0.0;
            for k in 0..3 {
                for l in 0..3 {
                    s += d[(idx(i, j), idx(k, l))] * x[(k, l)];
                }
            }
            out[(i, j)] = s;
        }
    }
    out
}

/// Per-point data of a prepared cell.
#[derive(Copy, Clone)]
struct Point {
    omega: f64,
    g: [Vector3<f64>; MAX_NODES],
    f: Matrix3<f64>,
    j: f64,
    /// `F⁻ᵀ`.
    gm: Matrix3<f64>,
    psi: f64,
    psi_f: Matrix3<f64>,
    psi_ff: Tangent9,
    psi_t: f64,
    psi_ft: Matrix3<f64>,
    psi_tt: f64,
    /// `∂ψ̂_F/∂p_k` and `∂ψ̂_θ/∂p_k`.
    dpsi_f: [Matrix3<f64>; MAX_PARAMS],
    dpsi_t: [f64; MAX_PARAMS],
}

impl Default for Point {
    fn default() -> Self {
        Point {
            omega: 0.0,
            g: [Vector3::zeros(); MAX_NODES],
            f: Matrix3::identity(),
            j: 1.0,
            gm: Matrix3::identity(),
            psi: 0.0,
            psi_f: Matrix3::zeros(),
            psi_ff: Tangent9::zeros(),
            psi_t: 0.0,
            psi_ft: Matrix3::zeros(),
            psi_tt: 0.0,
            dpsi_f: [Matrix3::zeros(); MAX_PARAMS],
            dpsi_t: [0.0; MAX_PARAMS],
        }
    }
}

/// A cell with everything the residual, tangent and directional derivatives need, evaluated
/// once (reused across cells without allocating).
pub(crate) struct Prepared {
    n: usize,
    nq: usize,
    mean_dilatation: bool,
    n_params: usize,
    /// Whether second derivatives were evaluated.
    second: bool,
    pts: [Point; MAX_QP],
    volume: f64,
    theta: f64,
    /// `P_θ = Σ ω ψ̂_θ`.
    p_theta: f64,
}

impl Prepared {
    pub(crate) fn new() -> Self {
        Prepared {
            n: 0,
            nq: 0,
            mean_dilatation: false,
            n_params: 0,
            second: false,
            pts: [Point::default(); MAX_QP],
            volume: 0.0,
            theta: 1.0,
            p_theta: 0.0,
        }
    }
}

/// What [`prepare`] evaluates.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub(crate) enum Need {
    /// Energy and residual.
    Residual,
    /// Also the second derivatives (tangent and directional derivatives).
    Tangent,
    /// Also the parameter sensitivities.
    Sensitivity,
    /// Energy, residual and parameter sensitivities, without second derivatives (for
    /// directional derivatives along parameters only).
    SensitivityOnly,
}

/// Evaluates cell `x` (reference node coordinates, m) at displacement `u` (m).
///
/// # Errors
/// [`StructureError::Domain`] for a cell with non-positive reference Jacobian or deformed
/// `det F` at a point, or a state outside the material's domain.
#[allow(clippy::too_many_arguments)]
pub(crate) fn prepare(
    out: &mut Prepared,
    rule: &[QuadPoint],
    n: usize,
    mean_dilatation: bool,
    material: &Material,
    params: &[f64],
    x: &[[f64; 3]],
    u: &[[f64; 3]],
    need: Need,
) -> Result<(), StructureError> {
    out.n = n;
    out.nq = rule.len();
    out.mean_dilatation = mean_dilatation;
    out.n_params = if matches!(need, Need::Sensitivity | Need::SensitivityOnly) { material.n_params() } else { 0 };
    out.second = matches!(need, Need::Tangent | Need::Sensitivity);
    let mut volume = 0.0;
    let mut v_def = 0.0;
    for (q, qp) in rule.iter().enumerate() {
        let pt = &mut out.pts[q];
        let mut j0 = Matrix3::<f64>::zeros();
        for a in 0..n {
            for i in 0..3 {
                for k in 0..3 {
                    j0[(i, k)] += x[a][i] * qp.dn[a][k];
                }
            }
        }
        let det0 = j0.determinant();
        if !(det0 > 0.0) {
            return Err(StructureError::domain(DomainViolation::DegenerateReference { det_reference: det0 }));
        }
        let inv_t = j0.try_inverse().expect("det > 0").transpose();
        let mut f = Matrix3::<f64>::identity();
        for a in 0..n {
            let g = inv_t * Vector3::new(qp.dn[a][0], qp.dn[a][1], qp.dn[a][2]);
            pt.g[a] = g;
            for i in 0..3 {
                for k in 0..3 {
                    f[(i, k)] += u[a][i] * g[k];
                }
            }
        }
        let j = f.determinant();
        if !(j > 0.0) || !j.is_finite() {
            return Err(StructureError::domain(DomainViolation::InvertedElement { point: q, det_f: j }));
        }
        pt.omega = qp.weight * det0;
        pt.f = f;
        pt.j = j;
        pt.gm = f.try_inverse().expect("det F > 0").transpose();
        volume += pt.omega;
        v_def += pt.omega * j;
    }
    out.volume = volume;
    out.theta = v_def / volume;
    let second = out.second;
    let theta = out.theta;
    let mut p_theta = 0.0;
    let mut dp = [Matrix3::zeros(); MAX_PARAMS];
    let mut de = [0.0; MAX_PARAMS];
    let np = out.n_params;
    for q in 0..out.nq {
        let pt = &mut out.pts[q];
        if !mean_dilatation {
            let (psi, p, a) = material.evaluate(params, &pt.f, 0.0, second)?;
            pt.psi = psi;
            pt.psi_f = p;
            if let Some(a) = a {
                pt.psi_ff = a;
            }
            if np > 0 {
                material.sensitivity(params, &pt.f, 0.0, &mut dp[..np], &mut de[..np])?;
                pt.dpsi_f[..np].copy_from_slice(&dp[..np]);
            }
            continue;
        }
        let alpha = (theta / pt.j).cbrt();
        let fbar = pt.f * alpha;
        let (psi, pbar, abar) = material.evaluate(params, &fbar, 0.0, second)?;
        let s = pbar.dot(&fbar);
        let gm = pt.gm;
        pt.psi = psi;
        pt.psi_f = pbar * alpha - gm * (s / 3.0);
        pt.psi_t = s / (3.0 * theta);
        p_theta += pt.omega * pt.psi_t;
        if let Some(abar) = abar {
            let m = contract(&abar, &fbar);
            let c = m.dot(&fbar);
            let mp = m + pbar;
            let mut d = abar * (alpha * alpha);
            for i in 0..3 {
                for jj in 0..3 {
                    let r = idx(i, jj);
                    for k in 0..3 {
                        for l in 0..3 {
                            let col = idx(k, l);
                            d[(r, col)] += -(alpha / 3.0) * (gm[(i, jj)] * mp[(k, l)] + mp[(i, jj)] * gm[(k, l)])
                                + (c + s) / 9.0 * gm[(i, jj)] * gm[(k, l)]
                                + s / 3.0 * gm[(i, l)] * gm[(k, jj)];
                        }
                    }
                }
            }
            pt.psi_ff = d;
            pt.psi_ft = mp * (alpha / (3.0 * theta)) - gm * ((c + s) / (9.0 * theta));
            pt.psi_tt = (c - 2.0 * s) / (9.0 * theta * theta);
        }
        if np > 0 {
            material.sensitivity(params, &fbar, 0.0, &mut dp[..np], &mut de[..np])?;
            for k in 0..np {
                let sk = dp[k].dot(&fbar);
                pt.dpsi_f[k] = dp[k] * alpha - gm * (sk / 3.0);
                pt.dpsi_t[k] = sk / (3.0 * theta);
            }
        }
    }
    out.p_theta = p_theta;
    Ok(())
}

impl Prepared {
    /// Cell strain energy `Π_e` (J).
    pub(crate) fn energy(&self) -> f64 {
        self.pts[..self.nq].iter().map(|p| p.omega * p.psi).sum()
    }

    /// The effective stress `τ` at point `q` with `R_a = Σ ω τ g_a`.
    fn tau(&self, q: usize) -> Matrix3<f64> {
        let pt = &self.pts[q];
        if self.mean_dilatation { pt.psi_f + pt.gm * (self.p_theta / self.volume * pt.j) } else { pt.psi_f }
    }

    /// Adds the cell residual `∂Π_e/∂u` (N) into `r` (node-major, `3a + i`).
    pub(crate) fn residual(&self, r: &mut [f64]) {
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let t = self.tau(q) * pt.omega;
            for a in 0..self.n {
                let v = t * pt.g[a];
                for i in 0..3 {
                    r[3 * a + i] += v[i];
                }
            }
        }
    }

    /// Writes the cell tangent `∂²Π_e/∂u²` (N/m) into `k` (`3n × 3n`, row-major with stride 24).
    pub(crate) fn tangent(&self, k: &mut [f64; 576]) {
        let n = self.n;
        let nd = 3 * n;
        k.iter_mut().for_each(|v| *v = 0.0);
        let mut dg = [[0.0f64; 24]; 9];
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let d = &pt.psi_ff;
            for (r, row) in dg.iter_mut().enumerate() {
                for b in 0..n {
                    let g = &pt.g[b];
                    for kk in 0..3 {
                        let c = 3 * kk;
                        row[3 * b + kk] = pt.omega * (d[(r, c)] * g[0] + d[(r, c + 1)] * g[1] + d[(r, c + 2)] * g[2]);
                    }
                }
            }
            for a in 0..n {
                let g = &pt.g[a];
                for i in 0..3 {
                    let base = (3 * a + i) * 24;
                    let (r0, r1, r2) = (&dg[3 * i], &dg[3 * i + 1], &dg[3 * i + 2]);
                    for col in 0..nd {
                        k[base + col] += g[0] * r0[col] + g[1] * r1[col] + g[2] * r2[col];
                    }
                }
            }
        }
        if !self.mean_dilatation {
            return;
        }
        let v = self.volume;
        let mut h = [Vector3::zeros(); MAX_NODES];
        let mut b = [Vector3::zeros(); MAX_NODES];
        let mut k_tt = 0.0;
        for q in 0..self.nq {
            let pt = &self.pts[q];
            k_tt += pt.omega * pt.psi_tt;
            for a in 0..n {
                h[a] += pt.psi_ft * pt.g[a] * pt.omega;
                b[a] += pt.gm * pt.g[a] * (pt.omega * pt.j / v);
            }
        }
        let c = self.p_theta / v;
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let w = c * pt.omega * pt.j;
            let mut gg = [Vector3::zeros(); MAX_NODES];
            for a in 0..n {
                gg[a] = pt.gm * pt.g[a];
            }
            for a in 0..n {
                for bb in 0..n {
                    for i in 0..3 {
                        for kk in 0..3 {
                            k[(3 * a + i) * 24 + 3 * bb + kk] += w * (gg[a][i] * gg[bb][kk] - gg[bb][i] * gg[a][kk]);
                        }
                    }
                }
            }
        }
        for a in 0..n {
            for bb in 0..n {
                for i in 0..3 {
                    for kk in 0..3 {
                        k[(3 * a + i) * 24 + 3 * bb + kk] +=
                            h[a][i] * b[bb][kk] + b[a][i] * h[bb][kk] + k_tt * b[a][i] * b[bb][kk];
                    }
                }
            }
        }
    }

    /// The cell residual's parameter derivatives contracted with `r_bar` (node-major, `3a + i`):
    /// `out[k] = r_barᵀ ∂r_e/∂p_k`, what [`directional`](Self::directional) along each unit
    /// `dp` gives dotted with `r_bar`, in one pass: with `du = dx = 0` only the stress changes,
    /// so `out[k] = Σ_q ω_q δτ_k(q) : L_q` with `L_q = Σ_a r̄_a ⊗ ∇N_a`. Needs
    /// [`Need::Sensitivity`] or [`Need::SensitivityOnly`].
    pub(crate) fn parameter_vjp(&self, r_bar: &[f64], out: &mut [f64]) {
        let np = self.n_params.min(out.len());
        let mut d_pt = [0.0; MAX_PARAMS];
        for q in 0..self.nq {
            let pt = &self.pts[q];
            for (d, dpsi_t) in d_pt.iter_mut().zip(&pt.dpsi_t).take(np) {
                *d += pt.omega * dpsi_t;
            }
        }
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let mut l = Matrix3::zeros();
            for a in 0..self.n {
                let g = &pt.g[a];
                for i in 0..3 {
                    for k in 0..3 {
                        l[(i, k)] += r_bar[3 * a + i] * g[k];
                    }
                }
            }
            let gm_l = if self.mean_dilatation { pt.j * pt.gm.dot(&l) } else { 0.0 };
            for k in 0..np {
                let mut c = pt.dpsi_f[k].dot(&l);
                if self.mean_dilatation {
                    c += d_pt[k] / self.volume * gm_l;
                }
                out[k] += pt.omega * c;
            }
        }
    }

    /// Adds the directional derivative of the cell residual along `(du, dx, dp)` (changes of
    /// displacement, node coordinates and material parameters) into `dr`. Needs
    /// [`Need::Tangent`] (or [`Need::Sensitivity`] when `dp` is not all zeros, or
    /// [`Need::SensitivityOnly`] when `du` and `dx` are zero).
    pub(crate) fn directional(&self, du: &[[f64; 3]], dx: &[[f64; 3]], dp: &[f64], dr: &mut [f64]) {
        let n = self.n;
        let use_dp = dp.iter().any(|v| *v != 0.0) && self.n_params > 0;
        let use_dx = dx[..n].iter().any(|v| v.iter().any(|c| *c != 0.0));
        let mut d_f = [Matrix3::zeros(); MAX_QP];
        let mut d_omega = [0.0; MAX_QP];
        let mut dh = [Matrix3::zeros(); MAX_QP];
        let mut d_v = 0.0;
        let mut d_vol = 0.0;
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let mut df = Matrix3::zeros();
            let mut h = Matrix3::zeros();
            for b in 0..n {
                let g = &pt.g[b];
                for i in 0..3 {
                    for k in 0..3 {
                        df[(i, k)] += du[b][i] * g[k];
                        if use_dx {
                            h[(i, k)] += dx[b][i] * g[k];
                        }
                    }
                }
            }
            if use_dx {
                df -= (pt.f - Matrix3::identity()) * h;
            }
            d_omega[q] = pt.omega * h.trace();
            d_f[q] = df;
            dh[q] = h;
            d_vol += d_omega[q];
            d_v += d_omega[q] * pt.j + pt.omega * pt.j * pt.gm.dot(&df);
        }
        let v = self.volume;
        let d_theta = d_v / v - self.theta * d_vol / v;
        let mut d_pt = 0.0;
        let mut d_psi_f = [Matrix3::zeros(); MAX_QP];
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let mut x = Matrix3::zeros();
            let mut t = 0.0;
            if self.second {
                x = contract(&pt.psi_ff, &d_f[q]);
                if self.mean_dilatation {
                    x += pt.psi_ft * d_theta;
                    t = pt.psi_ft.dot(&d_f[q]) + pt.psi_tt * d_theta;
                }
            }
            if use_dp {
                for (k, &dpk) in dp.iter().enumerate().take(self.n_params) {
                    x += pt.dpsi_f[k] * dpk;
                    t += pt.dpsi_t[k] * dpk;
                }
            }
            d_psi_f[q] = x;
            d_pt += d_omega[q] * pt.psi_t + pt.omega * t;
        }
        for q in 0..self.nq {
            let pt = &self.pts[q];
            let tau = self.tau(q);
            let mut d_tau = d_psi_f[q];
            if self.mean_dilatation {
                let c = self.p_theta / v;
                let dc = d_pt / v - self.p_theta * d_vol / (v * v);
                let df = &d_f[q];
                let d_jg = pt.gm * (pt.j * pt.gm.dot(df)) - pt.gm * df.transpose() * pt.gm * pt.j;
                d_tau += pt.gm * (dc * pt.j) + d_jg * c;
            }
            for a in 0..n {
                let g = &pt.g[a];
                let mut val = tau * g * d_omega[q] + d_tau * g * pt.omega;
                if use_dx {
                    let dg = -(dh[q].transpose() * g);
                    val += tau * dg * pt.omega;
                }
                for i in 0..3 {
                    dr[3 * a + i] += val[i];
                }
            }
        }
    }
}
