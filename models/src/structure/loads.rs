//! Pressure on facets: the nodal force `f_a = ∫ N_a n da` with `n da = x_s × x_t ds dt`
//! (the deformed normal by Nanson's formula for a follower load; the reference one for a dead
//! load), its derivative with respect to the facet's node positions, and the facet integrals
//! used by the outputs (`∫ u·n da`, `∮ x·n da`).
//!
//! 2×2 Gauss points on quadrilaterals and one point on triangles integrate these exactly, so
//! on a closed chamber surface the follower force is the exact gradient of `P·V(x)` and the
//! load stiffness is symmetric.

use super::element::shape::FacetPoint;
use nalgebra::Vector3;

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// `x_s` and `x_t` at a point.
fn tangents(p: &FacetPoint, x: &[[f64; 3]]) -> (Vector3<f64>, Vector3<f64>) {
    let mut xs = Vector3::zeros();
    let mut xt = Vector3::zeros();
    for (a, xa) in x.iter().enumerate() {
        xs += v3(xa) * p.ds[a];
        xt += v3(xa) * p.dt[a];
    }
    (xs, xt)
}

/// Adds `scale · ∫ N_a n da` (node-major, `3a + i`) for the facet at positions `x` (m).
pub(crate) fn add_force(rule: &[FacetPoint], x: &[[f64; 3]], scale: f64, f: &mut [f64]) {
    for p in rule {
        let (xs, xt) = tangents(p, x);
        let n = xs.cross(&xt) * (p.weight * scale);
        for a in 0..x.len() {
            for i in 0..3 {
                f[3 * a + i] += p.n[a] * n[i];
            }
        }
    }
}

/// Adds `scale · ∂(∫ N_a n da)/∂x_b` into `k` (row `3a + i`, column `3b + k`, stride 12).
pub(crate) fn add_stiffness(rule: &[FacetPoint], x: &[[f64; 3]], scale: f64, k: &mut [f64; 144]) {
    let m = x.len();
    for p in rule {
        let (xs, xt) = tangents(p, x);
        for a in 0..m {
            let wa = p.weight * scale * p.n[a];
            for b in 0..m {
                // δn = N_b,s (δ × x_t) + N_b,t (x_s × δ) = (N_b,t [x_s]× − N_b,s [x_t]×) δ.
                let (cs, ct) = (p.dt[b], -p.ds[b]);
                let mat = cross_matrix(&xs) * cs + cross_matrix(&xt) * ct;
                for i in 0..3 {
                    for kk in 0..3 {
                        k[(3 * a + i) * 12 + 3 * b + kk] += wa * mat[(i, kk)];
                    }
                }
            }
        }
    }
}

/// `[v]×` with `[v]× w = v × w`.
fn cross_matrix(v: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

/// `∫ w·n da` for a field `w` (nodal values) on the facet at positions `x`, and its gradients
/// with respect to `w` and to `x` (added, scaled by `scale`).
pub(crate) fn flux(
    rule: &[FacetPoint],
    x: &[[f64; 3]],
    w: &[[f64; 3]],
    scale: f64,
    grad_w: Option<&mut [f64]>,
    grad_x: Option<&mut [f64]>,
) -> f64 {
    let m = x.len();
    let mut value = 0.0;
    let mut gw = grad_w;
    let mut gx = grad_x;
    for p in rule {
        let (xs, xt) = tangents(p, x);
        let n = xs.cross(&xt);
        let mut wq = Vector3::zeros();
        for a in 0..m {
            wq += v3(&w[a]) * p.n[a];
        }
        value += p.weight * wq.dot(&n);
        if let Some(g) = gw.as_deref_mut() {
            for a in 0..m {
                for i in 0..3 {
                    g[3 * a + i] += scale * p.weight * p.n[a] * n[i];
                }
            }
        }
        if let Some(g) = gx.as_deref_mut() {
            // ∂(w·n)/∂x_b = N_b,s (x_t × w) + N_b,t (w × x_s).
            let a_s = xt.cross(&wq);
            let a_t = wq.cross(&xs);
            for b in 0..m {
                let d = a_s * p.ds[b] + a_t * p.dt[b];
                for i in 0..3 {
                    g[3 * b + i] += scale * p.weight * d[i];
                }
            }
        }
    }
    value * scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::element::shape::facet_rule;

    #[test]
    fn facet_stiffness_and_flux_gradients_match_finite_differences() {
        for m in [3usize, 4] {
            let rule = facet_rule(m);
            let x0: Vec<[f64; 3]> = (0..m)
                .map(|a| {
                    let t = a as f64;
                    [0.01 * t.cos() + 0.001 * t, 0.012 * t.sin(), 0.002 * (1.3 * t).sin()]
                })
                .collect();
            let w: Vec<[f64; 3]> = (0..m).map(|a| [1e-3 * (a as f64).sin(), 2e-3, -1e-3 * a as f64]).collect();
            let mut k = [0.0; 144];
            add_stiffness(&rule, &x0, 1.0, &mut k);
            let mut gw = [0.0; 12];
            let mut gx = [0.0; 12];
            flux(&rule, &x0, &w, 1.0, Some(&mut gw), Some(&mut gx));
            let h = 1e-8;
            for c in 0..3 * m {
                let at = |s: f64| {
                    let mut x = x0.clone();
                    x[c / 3][c % 3] += s;
                    let mut f = [0.0; 12];
                    add_force(&rule, &x, 1.0, &mut f);
                    (f, flux(&rule, &x, &w, 1.0, None, None))
                };
                let ((fp, vp), (fm, vm)) = (at(h), at(-h));
                for r in 0..3 * m {
                    let d = (fp[r] - fm[r]) / (2.0 * h);
                    assert!((d - k[r * 12 + c]).abs() < 1e-8, "m={m}: K[{r},{c}] {} vs {d}", k[r * 12 + c]);
                }
                let d = (vp - vm) / (2.0 * h);
                assert!((d - gx[c]).abs() < 1e-9, "m={m}: dflux/dx[{c}] {} vs {d}", gx[c]);
                let mut w2 = w.clone();
                w2[c / 3][c % 3] += h;
                let mut w3 = w.clone();
                w3[c / 3][c % 3] -= h;
                let d = (flux(&rule, &x0, &w2, 1.0, None, None) - flux(&rule, &x0, &w3, 1.0, None, None)) / (2.0 * h);
                assert!((d - gw[c]).abs() < 1e-9, "m={m}: dflux/dw[{c}] {} vs {d}", gw[c]);
            }
        }
    }
}
