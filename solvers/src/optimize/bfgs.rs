//! The damped BFGS approximation of the Lagrangian Hessian (Powell's damping keeps it positive
//! definite when the curvature along a step is negative or small, as it is away from a minimum
//! or across active constraints).

/// A dense symmetric positive-definite Hessian approximation, row-major `n × n`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct DampedBfgs {
    pub n: usize,
    pub b: Vec<f64>,
    /// Updates applied since the last reset.
    pub updates: usize,
    /// Scale the identity to `yᵀy / sᵀy` before the first update.
    pub scale_first: bool,
}

/// Powell's threshold: damp when `sᵀy < 0.2 sᵀBs`.
const DAMPING: f64 = 0.2;

impl DampedBfgs {
    /// The identity (scaled at the first update when `scale_first`).
    pub fn identity(n: usize, scale_first: bool) -> Self {
        let mut b = vec![0.0; n * n];
        for i in 0..n {
            b[i * n + i] = 1.0;
        }
        DampedBfgs { n, b, updates: 0, scale_first }
    }

    /// `B·v`.
    pub fn apply(&self, v: &[f64]) -> Vec<f64> {
        (0..self.n).map(|i| self.b[i * self.n..(i + 1) * self.n].iter().zip(v).map(|(a, x)| a * x).sum()).collect()
    }

    /// Largest diagonal entry (a scale for regularization).
    pub fn max_diagonal(&self) -> f64 {
        (0..self.n).map(|i| self.b[i * self.n + i]).fold(0.0, f64::max)
    }

    /// Updates with the step `s` and the change `y` of the Lagrangian gradient; returns
    /// whether the update was applied (it is skipped when `s` is negligible).
    ///
    /// With `scale_first`, the identity is scaled to `yᵀy / sᵀy` before the first update
    /// (Shanno–Phua), so the approximation starts with the curvature the step saw.
    pub fn update(&mut self, s: &[f64], y: &[f64]) -> bool {
        let bs = self.apply(s);
        let sbs: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
        let s_norm2: f64 = s.iter().map(|v| v * v).sum();
        if !(sbs > 1e-300 && s_norm2 > 0.0) {
            return false;
        }
        let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
        let yy: f64 = y.iter().map(|v| v * v).sum();
        if self.scale_first && self.updates == 0 && sy > 0.0 && yy > 0.0 {
            // Shanno–Phua scaling of the initial identity.
            let gamma = yy / sy;
            for v in &mut self.b {
                *v *= gamma;
            }
            return self.update_scaled(s, y);
        }
        self.update_scaled_with(s, y, &bs, sbs)
    }

    fn update_scaled(&mut self, s: &[f64], y: &[f64]) -> bool {
        let bs = self.apply(s);
        let sbs: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
        self.update_scaled_with(s, y, &bs, sbs)
    }

    fn update_scaled_with(&mut self, s: &[f64], y: &[f64], bs: &[f64], sbs: f64) -> bool {
        let n = self.n;
        let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
        let (r, sr) = if sy >= DAMPING * sbs {
            (y.to_vec(), sy)
        } else {
            let theta = (1.0 - DAMPING) * sbs / (sbs - sy);
            let r: Vec<f64> = y.iter().zip(bs).map(|(y, b)| theta * y + (1.0 - theta) * b).collect();
            let sr = s.iter().zip(&r).map(|(a, b)| a * b).sum();
            (r, sr)
        };
        // Also refuses a NaN curvature.
        if sr.is_nan() || sr <= 0.0 || !sr.is_finite() {
            return false;
        }
        for i in 0..n {
            for j in 0..n {
                self.b[i * n + j] += r[i] * r[j] / sr - bs[i] * bs[j] / sbs;
            }
        }
        // Keep exact symmetry against rounding.
        for i in 0..n {
            for j in 0..i {
                let v = 0.5 * (self.b[i * n + j] + self.b[j * n + i]);
                self.b[i * n + j] = v;
                self.b[j * n + i] = v;
            }
        }
        self.updates += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn satisfies_the_secant_condition_with_positive_curvature() {
        let mut h = DampedBfgs::identity(2, false);
        h.updates = 1; // no initial scaling
        let s = [1.0, 0.5];
        let y = [2.0, 0.3];
        assert!(h.update(&s, &y));
        let bs = h.apply(&s);
        assert!((bs[0] - y[0]).abs() < 1e-14 && (bs[1] - y[1]).abs() < 1e-14, "{bs:?}");
    }

    #[test]
    fn damping_keeps_negative_curvature_out() {
        let mut h = DampedBfgs::identity(2, false);
        h.updates = 1;
        assert!(h.update(&[1.0, 0.0], &[-1.0, 0.0]));
        // Still positive definite: both leading minors positive.
        let b = &h.b;
        assert!(b[0] > 0.0 && b[0] * b[3] - b[1] * b[2] > 0.0, "{b:?}");
    }
}
