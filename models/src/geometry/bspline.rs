//! B-spline volumes: open knot vectors on [0, 1], basis functions with derivatives
//! (Piegl & Tiller, *The NURBS Book*, A2.1 and A2.3), and trivariate evaluation.
//!
//! Control points are stored row-major over `(i, j, k)`: point `(i, j, k)` is at index
//! `(i * n_v + j) * n_w + k`, as in an `(n_u, n_v, n_w, 3)` array. Parametric coordinates are
//! `(u, v, w)` in `[0, 1]³`; evaluation clamps them to the domain.

use super::error::GeometryError;

/// A non-decreasing knot vector on [0, 1] that is open (clamped): the first and last
/// `degree + 1` knots are 0 and 1, so the spline interpolates its end control points.
#[derive(Clone, Debug, PartialEq)]
pub struct KnotVector {
    degree: usize,
    knots: Vec<f64>,
}

impl KnotVector {
    /// Open uniform knots for `n_ctrl` control points of degree `degree`: `degree + 1` zeros,
    /// `n_ctrl − degree − 1` equally spaced interior knots, `degree + 1` ones.
    ///
    /// # Errors
    /// [`GeometryError::InvalidSpline`] when `n_ctrl < degree + 1`.
    pub fn open_uniform(degree: usize, n_ctrl: usize) -> Result<Self, GeometryError> {
        if n_ctrl < degree + 1 {
            return Err(GeometryError::InvalidSpline(format!(
                "degree {degree} needs at least {} control points, got {n_ctrl}",
                degree + 1
            )));
        }
        let n_spans = n_ctrl - degree;
        let mut knots = vec![0.0; degree + 1];
        knots.extend((1..n_spans).map(|i| i as f64 / n_spans as f64));
        knots.extend(std::iter::repeat_n(1.0, degree + 1));
        Ok(KnotVector { degree, knots })
    }

    /// Open knots with the given interior knots (strictly inside (0, 1), non-decreasing, each
    /// repeated at most `degree` times).
    ///
    /// # Errors
    /// [`GeometryError::InvalidSpline`] when an interior knot is outside (0, 1), decreasing,
    /// not finite, or repeated more than `degree` times.
    pub fn open_with_interior(degree: usize, interior: &[f64]) -> Result<Self, GeometryError> {
        let mut knots = vec![0.0; degree + 1];
        for (k, &t) in interior.iter().enumerate() {
            if !(t > 0.0 && t < 1.0) || (k > 0 && t < interior[k - 1]) {
                return Err(GeometryError::InvalidSpline(format!(
                    "interior knot {k} is {t}; expected non-decreasing values strictly inside (0, 1)"
                )));
            }
            let mult = interior.iter().filter(|&&s| s == t).count();
            if mult > degree.max(1) {
                return Err(GeometryError::InvalidSpline(format!(
                    "interior knot {t} is repeated {mult} times; degree {degree} allows at most {}",
                    degree.max(1)
                )));
            }
            knots.push(t);
        }
        knots.extend(std::iter::repeat_n(1.0, degree + 1));
        Ok(KnotVector { degree, knots })
    }

    /// The polynomial degree.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The knots, `n_ctrl + degree + 1` of them.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Number of control points (basis functions).
    pub fn n_ctrl(&self) -> usize {
        self.knots.len() - self.degree - 1
    }

    /// The knot span index `s` with `knots[s] ≤ t < knots[s + 1]` (the last non-empty span for
    /// `t = 1`); `t` is clamped to [0, 1].
    pub fn span(&self, t: f64) -> usize {
        let p = self.degree;
        let n = self.n_ctrl();
        let t = t.clamp(0.0, 1.0);
        if t >= self.knots[n] {
            // The last non-empty span.
            let mut s = n - 1;
            while s > p && self.knots[s] == self.knots[s + 1] {
                s -= 1;
            }
            return s;
        }
        // Binary search in [p, n).
        let (mut lo, mut hi) = (p, n);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if t < self.knots[mid] {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        lo
    }

    /// Greville abscissae: the averages of `degree` consecutive knots, one per control point.
    /// Control points placed at these parameters reproduce the identity map `t ↦ t`.
    pub fn greville(&self) -> Vec<f64> {
        let p = self.degree;
        (0..self.n_ctrl())
            .map(|i| {
                if p == 0 {
                    0.5 * (self.knots[i] + self.knots[i + 1])
                } else {
                    self.knots[i + 1..=i + p].iter().sum::<f64>() / p as f64
                }
            })
            .collect()
    }

    /// The nonzero basis functions at `t` and their derivatives up to order `n_deriv`.
    ///
    /// Returns the span `s`; `out[d * (p + 1) + r]` is the `d`-th derivative of basis function
    /// `s − p + r` (`out` is resized). Derivatives of order above the degree are zero.
    pub fn basis_derivatives(&self, t: f64, n_deriv: usize, out: &mut Vec<f64>) -> usize {
        let p = self.degree;
        let s = self.span(t);
        let t = t.clamp(0.0, 1.0);
        let u = &self.knots;
        let w = p + 1;
        out.clear();
        out.resize((n_deriv + 1) * w, 0.0);
        // ndu[j][r]: basis functions (upper triangle incl. diagonal) and knot differences (lower).
        let mut ndu = vec![0.0; w * w];
        let mut left = vec![0.0; w];
        let mut right = vec![0.0; w];
        ndu[0] = 1.0;
        for j in 1..=p {
            left[j] = t - u[s + 1 - j];
            right[j] = u[s + j] - t;
            let mut saved = 0.0;
            for r in 0..j {
                ndu[j * w + r] = right[r + 1] + left[j - r];
                let temp = ndu[r * w + j - 1] / ndu[j * w + r];
                ndu[r * w + j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j * w + j] = saved;
        }
        for j in 0..=p {
            out[j] = ndu[j * w + p];
        }
        let nd = n_deriv.min(p);
        let mut a = vec![0.0; 2 * w];
        for r in 0..=p {
            let (mut s1, mut s2) = (0usize, 1usize);
            a.fill(0.0);
            a[0] = 1.0;
            for k in 1..=nd {
                let mut d = 0.0;
                let rk = r as isize - k as isize;
                let pk = p - k;
                if r >= k {
                    a[s2 * w] = a[s1 * w] / ndu[(pk + 1) * w + rk as usize];
                    d = a[s2 * w] * ndu[rk as usize * w + pk];
                }
                let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
                let j2 = if (r as isize - 1) <= pk as isize { k - 1 } else { p - r };
                for j in j1..=j2 {
                    let idx = (rk + j as isize) as usize;
                    a[s2 * w + j] = (a[s1 * w + j] - a[s1 * w + j - 1]) / ndu[(pk + 1) * w + idx];
                    d += a[s2 * w + j] * ndu[idx * w + pk];
                }
                if r <= pk {
                    a[s2 * w + k] = -a[s1 * w + k - 1] / ndu[(pk + 1) * w + r];
                    d += a[s2 * w + k] * ndu[r * w + pk];
                }
                out[k * w + r] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        let mut fac = p as f64;
        for k in 1..=nd {
            for r in 0..=p {
                out[k * w + r] *= fac;
            }
            fac *= (p - k) as f64;
        }
        s
    }
}

/// A trivariate B-spline volume `x(u, v, w) = Σ N_i(u) N_j(v) N_k(w) P_ijk` with open knot
/// vectors in each direction; control points in metres, stored row-major over `(i, j, k)`.
#[derive(Clone, Debug, PartialEq)]
pub struct BSplineVolume {
    knots: [KnotVector; 3],
    ctrl: Vec<[f64; 3]>,
}

/// The nonzero basis functions of one parametric point in one direction: first index and
/// values (and derivative values) of `degree + 1` consecutive functions.
struct Basis1 {
    first: usize,
    values: Vec<f64>,
}

impl BSplineVolume {
    /// A volume from its knot vectors (u, v, w) and control points (row-major over `(i, j, k)`).
    ///
    /// # Errors
    /// [`GeometryError::InvalidSpline`] when the number of control points differs from the
    /// product of the knot vectors' counts, or a control point is not finite.
    pub fn new(knots: [KnotVector; 3], ctrl: Vec<[f64; 3]>) -> Result<Self, GeometryError> {
        let n: usize = knots.iter().map(KnotVector::n_ctrl).product();
        if ctrl.len() != n {
            return Err(GeometryError::InvalidSpline(format!(
                "{} control points for a ({}, {}, {}) net",
                ctrl.len(),
                knots[0].n_ctrl(),
                knots[1].n_ctrl(),
                knots[2].n_ctrl()
            )));
        }
        if let Some(k) = ctrl.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(GeometryError::InvalidSpline(format!("control point {k} is not finite: {:?}", ctrl[k])));
        }
        Ok(BSplineVolume { knots, ctrl })
    }

    /// The knot vectors (u, v, w).
    pub fn knots(&self) -> &[KnotVector; 3] {
        &self.knots
    }

    /// Degrees (u, v, w).
    pub fn degree(&self) -> [usize; 3] {
        [self.knots[0].degree(), self.knots[1].degree(), self.knots[2].degree()]
    }

    /// Control point counts (u, v, w).
    pub fn counts(&self) -> [usize; 3] {
        [self.knots[0].n_ctrl(), self.knots[1].n_ctrl(), self.knots[2].n_ctrl()]
    }

    /// Number of control points.
    pub fn n_ctrl(&self) -> usize {
        self.ctrl.len()
    }

    /// Index of control point `(i, j, k)`.
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        let [_, nv, nw] = self.counts();
        (i * nv + j) * nw + k
    }

    /// The control points (m), row-major over `(i, j, k)`.
    pub fn control_points(&self) -> &[[f64; 3]] {
        &self.ctrl
    }

    /// A copy with other control points (same net).
    ///
    /// # Errors
    /// As [`BSplineVolume::new`].
    pub fn with_control_points(&self, ctrl: Vec<[f64; 3]>) -> Result<Self, GeometryError> {
        BSplineVolume::new(self.knots.clone(), ctrl)
    }

    fn basis1(&self, dir: usize, t: f64, n_deriv: usize) -> Basis1 {
        let mut values = Vec::new();
        let s = self.knots[dir].basis_derivatives(t, n_deriv, &mut values);
        Basis1 { first: s - self.knots[dir].degree(), values }
    }

    /// The nonzero weights of the point `uvw` (or of its partial derivative of orders
    /// `deriv = [du, dv, dw]`): `(control point index, weight)` pairs.
    pub fn basis_row(&self, uvw: [f64; 3], deriv: [usize; 3]) -> Vec<(usize, f64)> {
        let b: Vec<Basis1> = (0..3).map(|d| self.basis1(d, uvw[d], deriv[d])).collect();
        let w: Vec<usize> = (0..3).map(|d| self.knots[d].degree() + 1).collect();
        let [_, nv, nw] = self.counts();
        let mut row = Vec::with_capacity(w[0] * w[1] * w[2]);
        for a in 0..w[0] {
            let ba = b[0].values[deriv[0] * w[0] + a];
            let i = b[0].first + a;
            for c in 0..w[1] {
                let bc = b[1].values[deriv[1] * w[1] + c];
                let j = b[1].first + c;
                for e in 0..w[2] {
                    let be = b[2].values[deriv[2] * w[2] + e];
                    let k = b[2].first + e;
                    row.push(((i * nv + j) * nw + k, ba * bc * be));
                }
            }
        }
        row
    }

    /// The point `x(u, v, w)` (m); parameters are clamped to [0, 1].
    pub fn evaluate(&self, uvw: [f64; 3]) -> [f64; 3] {
        self.evaluate_with_derivatives(uvw).0
    }

    /// The point and its first partial derivatives `[∂x/∂u, ∂x/∂v, ∂x/∂w]` (m per unit
    /// parameter).
    pub fn evaluate_with_derivatives(&self, uvw: [f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
        let b: Vec<Basis1> = (0..3).map(|d| self.basis1(d, uvw[d], 1)).collect();
        let w: Vec<usize> = (0..3).map(|d| self.knots[d].degree() + 1).collect();
        let [_, nv, nw] = self.counts();
        let mut x = [0.0; 3];
        let mut dx = [[0.0; 3]; 3];
        for a in 0..w[0] {
            let (na, da) = (b[0].values[a], b[0].values.get(w[0] + a).copied().unwrap_or(0.0));
            let i = b[0].first + a;
            for c in 0..w[1] {
                let (nc, dc) = (b[1].values[c], b[1].values.get(w[1] + c).copied().unwrap_or(0.0));
                let j = b[1].first + c;
                for e in 0..w[2] {
                    let (ne, de) = (b[2].values[e], b[2].values.get(w[2] + e).copied().unwrap_or(0.0));
                    let p = &self.ctrl[(i * nv + j) * nw + b[2].first + e];
                    let weights = [na * nc * ne, da * nc * ne, na * dc * ne, na * nc * de];
                    for d in 0..3 {
                        x[d] += weights[0] * p[d];
                        dx[0][d] += weights[1] * p[d];
                        dx[1][d] += weights[2] * p[d];
                        dx[2][d] += weights[3] * p[d];
                    }
                }
            }
        }
        (x, dx)
    }

    /// The enclosed volume `∫ det(∂x/∂(u,v,w)) du dv dw` (m³), by Gauss–Legendre quadrature
    /// exact for the polynomial integrand on every knot span (negative for a left-handed map).
    pub fn volume_m3(&self) -> f64 {
        let degree = self.degree();
        let rules: Vec<(Vec<f64>, Vec<f64>)> = (0..3)
            .map(|d| {
                // det J has degree (p_d − 1) + 2 p_d in direction d: n points integrate 2n − 1.
                let order = (3 * degree[d]).div_ceil(2).max(1);
                gauss_legendre(order)
            })
            .collect();
        let spans: Vec<Vec<(f64, f64)>> = self
            .knots
            .iter()
            .map(|kv| kv.knots().windows(2).filter(|w| w[1] > w[0]).map(|w| (w[0], w[1])).collect())
            .collect();
        let mut total = 0.0;
        for &(a0, a1) in &spans[0] {
            for (xa, wa) in rules[0].0.iter().zip(&rules[0].1) {
                let u = 0.5 * (a0 + a1) + 0.5 * (a1 - a0) * xa;
                let fu = 0.5 * (a1 - a0) * wa;
                for &(b0, b1) in &spans[1] {
                    for (xb, wb) in rules[1].0.iter().zip(&rules[1].1) {
                        let v = 0.5 * (b0 + b1) + 0.5 * (b1 - b0) * xb;
                        let fv = 0.5 * (b1 - b0) * wb;
                        for &(c0, c1) in &spans[2] {
                            for (xc, wc) in rules[2].0.iter().zip(&rules[2].1) {
                                let w = 0.5 * (c0 + c1) + 0.5 * (c1 - c0) * xc;
                                let fw = 0.5 * (c1 - c0) * wc;
                                let (_, j) = self.evaluate_with_derivatives([u, v, w]);
                                total += fu * fv * fw * det3(j);
                            }
                        }
                    }
                }
            }
        }
        total
    }

    /// The bounding box of the control points (which contains the volume): `(min, max)` in m.
    pub fn control_bounds(&self) -> ([f64; 3], [f64; 3]) {
        bounds(&self.ctrl)
    }
}

/// The determinant of the 3×3 matrix with rows `j[0]`, `j[1]`, `j[2]`.
pub(crate) fn det3(j: [[f64; 3]; 3]) -> f64 {
    j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1]) - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
        + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0])
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on the Legendre polynomial).
pub(crate) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            if n == 1 {
                p1 = z;
                p0 = 1.0;
            }
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = -z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// The componentwise bounding box `(min, max)` of points.
pub(crate) fn bounds(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(knots: &[KnotVector; 3], f: impl Fn([f64; 3]) -> [f64; 3]) -> BSplineVolume {
        let g: Vec<Vec<f64>> = knots.iter().map(KnotVector::greville).collect();
        let mut ctrl = Vec::new();
        for &a in &g[0] {
            for &b in &g[1] {
                for &c in &g[2] {
                    ctrl.push(f([a, b, c]));
                }
            }
        }
        BSplineVolume::new(knots.clone(), ctrl).unwrap()
    }

    #[test]
    fn partition_of_unity_and_nonnegativity() {
        for (p, n) in [(0, 3), (1, 2), (2, 7), (3, 9), (4, 5)] {
            let kv = KnotVector::open_uniform(p, n).unwrap();
            let mut out = Vec::new();
            for k in 0..=200 {
                let t = k as f64 / 200.0;
                kv.basis_derivatives(t, 2, &mut out);
                let sum: f64 = out[..=p].iter().sum();
                assert!((sum - 1.0).abs() < 1e-14, "degree {p} t {t}: sum {sum}");
                assert!(out[..=p].iter().all(|&v| v >= -1e-15));
                if p >= 1 {
                    let dsum: f64 = out[p + 1..2 * (p + 1)].iter().sum();
                    assert!(dsum.abs() < 1e-11, "degree {p} t {t}: derivative sum {dsum}");
                }
            }
        }
    }

    #[test]
    fn reproduces_polynomials_up_to_the_degree() {
        // A spline of degree p reproduces every polynomial of degree ≤ p exactly: fit by
        // interpolation at Greville points is exact, so instead build the control points by
        // blossoming the monomial t^q: for open knots the coefficients of t^q are the symmetric
        // means of q knots out of the p knots knots[i+1..=i+p].
        fn blossom(kv: &KnotVector, q: usize) -> Vec<f64> {
            let p = kv.degree();
            (0..kv.n_ctrl())
                .map(|i| {
                    let ks = &kv.knots()[i + 1..=i + p];
                    // Elementary symmetric polynomial e_q(ks) / C(p, q).
                    let mut e = vec![0.0; q + 1];
                    e[0] = 1.0;
                    for &k in ks {
                        for j in (1..=q).rev() {
                            e[j] += e[j - 1] * k;
                        }
                    }
                    let binom = (0..q).fold(1.0, |acc, j| acc * (p - j) as f64 / (j + 1) as f64);
                    e[q] / binom
                })
                .collect()
        }
        for p in 1..=4 {
            let kv = KnotVector::open_with_interior(p, &[0.13, 0.4, 0.4, 0.77])
                .unwrap_or_else(|_| KnotVector::open_with_interior(p, &[0.13, 0.4, 0.77]).unwrap());
            for q in 0..=p {
                let c = blossom(&kv, q);
                let mut out = Vec::new();
                for k in 0..=50 {
                    let t = k as f64 / 50.0;
                    let s = kv.basis_derivatives(t, 1, &mut out);
                    let val: f64 = (0..=p).map(|r| out[r] * c[s - p + r]).sum();
                    let der: f64 = (0..=p).map(|r| out[p + 1 + r] * c[s - p + r]).sum();
                    assert!((val - t.powi(q as i32)).abs() < 1e-13, "p {p} q {q} t {t}");
                    let exact_der = if q == 0 { 0.0 } else { q as f64 * t.powi(q as i32 - 1) };
                    assert!((der - exact_der).abs() < 1e-11, "p {p} q {q} t {t}: {der} vs {exact_der}");
                }
            }
        }
    }

    #[test]
    fn volume_reproduces_affine_maps_and_derivatives_match_differences() {
        let knots = [
            KnotVector::open_uniform(2, 6).unwrap(),
            KnotVector::open_uniform(3, 5).unwrap(),
            KnotVector::open_uniform(1, 4).unwrap(),
        ];
        let a = [[1.0, 0.2, -0.3], [0.1, 2.0, 0.4], [-0.5, 0.3, 0.7]];
        let f = |t: [f64; 3]| {
            let mut x = [0.3, -1.0, 2.0];
            for (r, xr) in x.iter_mut().enumerate() {
                for c in 0..3 {
                    *xr += a[r][c] * t[c];
                }
            }
            x
        };
        let vol = lattice(&knots, f);
        for &t in &[[0.0, 0.0, 0.0], [0.31, 0.77, 0.5], [1.0, 0.2, 0.9], [0.5, 1.0, 1.0]] {
            let (x, dx) = vol.evaluate_with_derivatives(t);
            let e = f(t);
            for d in 0..3 {
                assert!((x[d] - e[d]).abs() < 1e-14);
                for c in 0..3 {
                    assert!((dx[c][d] - a[d][c]).abs() < 1e-12);
                }
            }
        }
        // Derivatives of a curved volume against central differences.
        let curved = lattice(&knots, |t| [t[0] * t[0] + t[1], (3.0 * t[1]).sin() * t[2], t[0] * t[1] * t[2]]);
        let curved = curved
            .with_control_points(
                curved
                    .control_points()
                    .iter()
                    .enumerate()
                    .map(|(k, p)| [p[0] + 0.01 * (k % 3) as f64, p[1], p[2]])
                    .collect(),
            )
            .unwrap();
        let t0 = [0.37, 0.52, 0.61];
        let (_, dx) = curved.evaluate_with_derivatives(t0);
        let h = 1e-6;
        for c in 0..3 {
            let (mut tp, mut tm) = (t0, t0);
            tp[c] += h;
            tm[c] -= h;
            let (xp, xm) = (curved.evaluate(tp), curved.evaluate(tm));
            for d in 0..3 {
                let fd = (xp[d] - xm[d]) / (2.0 * h);
                assert!((fd - dx[c][d]).abs() < 1e-8, "dir {c} comp {d}: {fd} vs {}", dx[c][d]);
            }
        }
        // basis_row with derivative orders agrees with evaluate_with_derivatives.
        for c in 0..3 {
            let mut deriv = [0; 3];
            deriv[c] = 1;
            let row = curved.basis_row(t0, deriv);
            let mut s = [0.0; 3];
            for (k, wgt) in row {
                for (sd, pd) in s.iter_mut().zip(curved.control_points()[k]) {
                    *sd += wgt * pd;
                }
            }
            for d in 0..3 {
                assert!((s[d] - dx[c][d]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn invalid_splines_are_errors() {
        assert!(KnotVector::open_uniform(3, 3).is_err());
        assert!(KnotVector::open_with_interior(2, &[0.5, 0.2]).is_err());
        assert!(KnotVector::open_with_interior(1, &[0.5, 0.5]).is_err());
        assert!(KnotVector::open_with_interior(2, &[1.0]).is_err());
        let k = KnotVector::open_uniform(1, 2).unwrap();
        let e = BSplineVolume::new([k.clone(), k.clone(), k.clone()], vec![[0.0; 3]; 7]).unwrap_err();
        assert!(e.to_string().contains("7 control points"), "{e}");
        let mut pts = vec![[0.0; 3]; 8];
        pts[3][1] = f64::NAN;
        assert!(BSplineVolume::new([k.clone(), k.clone(), k], pts).is_err());
    }

    #[test]
    fn gauss_rules_and_volume_of_a_box_and_a_sheared_cylinder_piece() {
        for n in 1..=6 {
            let (x, w) = gauss_legendre(n);
            for q in 0..2 * n {
                let exact = if q % 2 == 1 { 0.0 } else { 2.0 / (q + 1) as f64 };
                let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(q as i32)).sum();
                assert!((s - exact).abs() < 1e-14, "n {n} q {q}: {s} vs {exact}");
            }
        }
        let knots = [
            KnotVector::open_uniform(1, 2).unwrap(),
            KnotVector::open_uniform(2, 4).unwrap(),
            KnotVector::open_uniform(3, 5).unwrap(),
        ];
        let vol = lattice(&knots, |t| [2.0 * t[0], 3.0 * t[1] + 0.5 * t[0], 0.5 * t[2]]);
        assert!((vol.volume_m3() - 3.0).abs() < 1e-13);
        // x = (1 + u) cos-free quadratic taper: area (1+u)² · 1 → ∫₀¹ (1+u)² du = 7/3.
        let knots = [
            KnotVector::open_uniform(2, 3).unwrap(),
            KnotVector::open_uniform(1, 2).unwrap(),
            KnotVector::open_uniform(1, 2).unwrap(),
        ];
        let taper = lattice(&knots, |t| [t[0], (1.0 + t[0]) * t[1], t[2]]);
        let taper2 = taper
            .with_control_points(taper.control_points().iter().map(|p| [p[0], p[1], p[2] * (1.0 + p[0])]).collect())
            .unwrap();
        // Control points are (u, (1+u) v, (1+u) w) at Greville points of a degree-2 u basis:
        // the map (1+u) w is quadratic in u and reproduced exactly.
        assert!((taper2.volume_m3() - 7.0 / 3.0).abs() < 1e-13, "{}", taper2.volume_m3());
    }

    #[test]
    fn spans_and_greville() {
        let kv = KnotVector::open_with_interior(2, &[0.25, 0.5, 0.5]).unwrap();
        assert_eq!(kv.n_ctrl(), 6);
        assert_eq!(kv.span(0.0), 2);
        assert_eq!(kv.span(0.3), 3);
        assert_eq!(kv.span(0.5), 5);
        assert_eq!(kv.span(1.0), 5);
        assert_eq!(kv.span(1.5), 5);
        let g = kv.greville();
        assert_eq!(g.len(), 6);
        assert!((g[0]).abs() < 1e-15 && (g[5] - 1.0).abs() < 1e-15);
    }
}
