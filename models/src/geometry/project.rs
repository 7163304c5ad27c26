//! Projection of physical points to parametric coordinates: a grid search for the starting
//! point, then damped Gauss–Newton on `½|x(u) − p|²` with the parameters clamped to [0, 1]³
//! (an active set keeps clamped coordinates fixed), as the reference's `Function.project`.

use super::bspline::BSplineVolume;
use super::error::GeometryError;
use serde::{Deserialize, Serialize};

/// Options of [`project_points`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProjectOptions {
    /// Grid samples per knot span in each direction for the starting guess (at least 1).
    pub grid_per_span: usize,
    /// Stop when the step in parameters is below this (dimensionless).
    pub step_tolerance: f64,
    /// Gauss–Newton iteration limit per point.
    pub max_iterations: usize,
    /// Try the previous point's solution first and keep it when it lands on the point (to within
    /// `warm_tolerance_m`); speeds up meshes whose nodes come in a coherent order.
    pub warm_start: bool,
    /// Distance (m) under which a warm-started projection is accepted without a grid search.
    pub warm_tolerance_m: f64,
}

impl Default for ProjectOptions {
    fn default() -> Self {
        ProjectOptions {
            grid_per_span: 1,
            step_tolerance: 1e-15,
            max_iterations: 60,
            warm_start: true,
            warm_tolerance_m: 1e-12,
        }
    }
}

/// A projected point: its parameters and the distance left to the given point.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Projection {
    /// Parametric coordinates in [0, 1]³.
    pub params: [f64; 3],
    /// `|x(params) − p|` (m): zero up to rounding for points inside the volume.
    pub distance_m: f64,
}

/// Projects each point onto `volume`, returning the nearest parametric point found.
///
/// # Errors
/// [`GeometryError::InvalidInput`] when a point is not finite.
pub fn project_points(
    volume: &BSplineVolume,
    points: &[[f64; 3]],
    options: &ProjectOptions,
) -> Result<Vec<Projection>, GeometryError> {
    if let Some(k) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(GeometryError::InvalidInput(format!("projection: point {k} is not finite: {:?}", points[k])));
    }
    let grid = Grid::new(volume, options.grid_per_span.max(1));
    let mut out = Vec::with_capacity(points.len());
    let mut last: Option<[f64; 3]> = None;
    for p in points {
        if options.warm_start
            && let Some(start) = last
        {
            let warm = newton(volume, *p, start, options);
            if warm.distance_m <= options.warm_tolerance_m.max(1e-14 * norm(*p)) {
                out.push(warm);
                last = Some(warm.params);
                continue;
            }
        }
        let start = grid.nearest(*p);
        let proj = newton(volume, *p, start, options);
        last = Some(proj.params);
        out.push(proj);
    }
    Ok(out)
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Samples of the volume at a tensor grid of parameters.
struct Grid {
    params: Vec<[f64; 3]>,
    points: Vec<[f64; 3]>,
}

impl Grid {
    fn new(volume: &BSplineVolume, per_span: usize) -> Grid {
        let axes: Vec<Vec<f64>> = volume
            .knots()
            .iter()
            .map(|kv| {
                let mut ks: Vec<f64> = kv.knots().to_vec();
                ks.dedup();
                let mut a = Vec::new();
                for w in ks.windows(2) {
                    for s in 0..per_span {
                        a.push(w[0] + (w[1] - w[0]) * (s as f64 + 0.5) / per_span as f64);
                    }
                }
                a.insert(0, 0.0);
                a.push(1.0);
                a
            })
            .collect();
        let mut params = Vec::new();
        for &u in &axes[0] {
            for &v in &axes[1] {
                for &w in &axes[2] {
                    params.push([u, v, w]);
                }
            }
        }
        let points = params.iter().map(|&p| volume.evaluate(p)).collect();
        Grid { params, points }
    }

    fn nearest(&self, p: [f64; 3]) -> [f64; 3] {
        let mut best = (f64::INFINITY, 0);
        for (k, x) in self.points.iter().enumerate() {
            let d = (x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2);
            if d < best.0 {
                best = (d, k);
            }
        }
        self.params[best.1]
    }
}

/// Damped, bound-constrained Gauss–Newton from `start`.
fn newton(volume: &BSplineVolume, p: [f64; 3], start: [f64; 3], options: &ProjectOptions) -> Projection {
    let mut u = start.map(|c| c.clamp(0.0, 1.0));
    let (mut x, mut jac) = volume.evaluate_with_derivatives(u);
    let mut r = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
    let mut f = 0.5 * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    let mut mu = 0.0;
    for _ in 0..options.max_iterations {
        // Gradient g = Jᵀr and Gauss–Newton matrix JᵀJ (jac[c] = ∂x/∂u_c).
        let g: [f64; 3] = std::array::from_fn(|c| (0..3).map(|d| jac[c][d] * r[d]).sum());
        let mut h = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                h[a][b] = (0..3).map(|d| jac[a][d] * jac[b][d]).sum();
            }
        }
        // Active set: clamped coordinates whose gradient pushes outwards stay fixed.
        let free: [bool; 3] = std::array::from_fn(|c| !((u[c] <= 0.0 && g[c] > 0.0) || (u[c] >= 1.0 && g[c] < 0.0)));
        let scale = (0..3).map(|c| h[c][c]).fold(0.0f64, f64::max).max(f64::MIN_POSITIVE);
        let mut accepted = false;
        for _ in 0..30 {
            let mut a = h;
            let mut rhs = g.map(|v| -v);
            for c in 0..3 {
                a[c][c] += mu * scale + 1e-14 * scale;
                if !free[c] {
                    a[c] = [0.0; 3];
                    for row in a.iter_mut() {
                        row[c] = 0.0;
                    }
                    a[c][c] = 1.0;
                    rhs[c] = 0.0;
                }
            }
            let Some(step) = solve3(a, rhs) else {
                mu = if mu == 0.0 { 1e-8 } else { mu * 10.0 };
                continue;
            };
            let trial: [f64; 3] = std::array::from_fn(|c| (u[c] + step[c]).clamp(0.0, 1.0));
            let (xt, jt) = volume.evaluate_with_derivatives(trial);
            let rt = [xt[0] - p[0], xt[1] - p[1], xt[2] - p[2]];
            let ft = 0.5 * (rt[0] * rt[0] + rt[1] * rt[1] + rt[2] * rt[2]);
            if ft <= f {
                let moved = (0..3).map(|c| (trial[c] - u[c]).abs()).fold(0.0, f64::max);
                u = trial;
                x = xt;
                jac = jt;
                r = rt;
                let improved = ft < f;
                f = ft;
                mu = if mu > 0.0 { mu / 10.0 } else { 0.0 };
                accepted = true;
                if moved <= options.step_tolerance || !improved && moved <= 1e-12 {
                    return Projection { params: u, distance_m: (2.0 * f).sqrt() };
                }
                break;
            }
            mu = if mu == 0.0 { 1e-8 } else { mu * 10.0 };
        }
        if !accepted || f == 0.0 {
            break;
        }
    }
    let _ = x;
    Projection { params: u, distance_m: (2.0 * f).sqrt() }
}

/// Solves a 3×3 system by Gaussian elimination with partial pivoting; `None` if singular.
fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> Option<[f64; 3]> {
    for c in 0..3 {
        let piv = (c..3).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[piv][c].abs() < 1e-300 || !a[piv][c].is_finite() {
            return None;
        }
        a.swap(c, piv);
        b.swap(c, piv);
        for r in c + 1..3 {
            let f = a[r][c] / a[c][c];
            let pivot_row = a[c];
            for (ark, ack) in a[r][c..].iter_mut().zip(&pivot_row[c..]) {
                *ark -= f * ack;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 3];
    for c in (0..3).rev() {
        let s: f64 = (c + 1..3).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::bspline::KnotVector;

    fn curved_volume() -> BSplineVolume {
        let knots = [
            KnotVector::open_uniform(2, 6).unwrap(),
            KnotVector::open_uniform(3, 5).unwrap(),
            KnotVector::open_uniform(2, 4).unwrap(),
        ];
        let g: Vec<Vec<f64>> = knots.iter().map(KnotVector::greville).collect();
        let mut ctrl = Vec::new();
        for &a in &g[0] {
            for &b in &g[1] {
                for &c in &g[2] {
                    // A bent, sheared box: x along a circular arc, y and z scaled.
                    let th = 0.8 * a;
                    let rad = 1.0 + 0.3 * b;
                    ctrl.push([rad * th.sin(), rad * th.cos() - 1.0, 0.5 * c + 0.1 * a * b]);
                }
            }
        }
        BSplineVolume::new(knots, ctrl).unwrap()
    }

    #[test]
    fn round_trip_inside_the_volume() {
        let vol = curved_volume();
        let mut params = Vec::new();
        for i in 0..7 {
            for j in 0..5 {
                for k in 0..4 {
                    params.push([i as f64 / 6.0, 0.05 + 0.9 * j as f64 / 4.0, k as f64 / 3.0]);
                }
            }
        }
        let points: Vec<[f64; 3]> = params.iter().map(|&p| vol.evaluate(p)).collect();
        for warm_start in [false, true] {
            let opts = ProjectOptions { warm_start, ..Default::default() };
            let proj = project_points(&vol, &points, &opts).unwrap();
            for (q, p) in proj.iter().zip(&params) {
                let err = (0..3).map(|d| (q.params[d] - p[d]).abs()).fold(0.0, f64::max);
                assert!(err <= 1e-10, "{p:?} -> {:?} ({err:e})", q.params);
                assert!(q.distance_m < 1e-12);
            }
        }
    }

    #[test]
    fn points_outside_are_clamped_to_the_nearest_boundary_point() {
        let vol = curved_volume();
        // Push a boundary point outwards along the face normal (w = 1 face: normal ≈ +z).
        let on = [0.4, 0.5, 1.0];
        let (x, d) = vol.evaluate_with_derivatives(on);
        let n = [
            d[0][1] * d[1][2] - d[0][2] * d[1][1],
            d[0][2] * d[1][0] - d[0][0] * d[1][2],
            d[0][0] * d[1][1] - d[0][1] * d[1][0],
        ];
        let nn = norm(n);
        let sign = if n[2] > 0.0 { 1.0 } else { -1.0 };
        let out = [x[0] + sign * 0.05 * n[0] / nn, x[1] + sign * 0.05 * n[1] / nn, x[2] + sign * 0.05 * n[2] / nn];
        let proj = project_points(&vol, &[out], &ProjectOptions::default()).unwrap();
        assert_eq!(proj[0].params[2], 1.0);
        assert!((proj[0].params[0] - 0.4).abs() < 1e-8 && (proj[0].params[1] - 0.5).abs() < 1e-8, "{:?}", proj[0]);
        assert!((proj[0].distance_m - 0.05).abs() < 1e-9);
        assert!(project_points(&vol, &[[f64::INFINITY, 0.0, 0.0]], &ProjectOptions::default()).is_err());
    }
}
