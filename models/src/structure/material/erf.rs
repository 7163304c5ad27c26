//! The error function, for the Ogden–Roxburgh softening variable (std has none).

use std::f64::consts::PI;

/// `erf(x)` to about 1e-15: the Maclaurin series for `|x| ≤ 2`, a continued fraction for
/// `erfc` beyond.
pub(crate) fn erf(x: f64) -> f64 {
    let a = x.abs();
    let value = if a <= 2.0 {
        let mut term = a;
        let mut sum = a;
        let x2 = a * a;
        let mut n = 0.0;
        while term.abs() > 1e-17 * sum.abs() {
            n += 1.0;
            term *= -x2 / n;
            sum += term / (2.0 * n + 1.0);
        }
        2.0 / PI.sqrt() * sum
    } else {
        1.0 - erfc_large(a)
    };
    value.copysign(x)
}

/// `erfc(a)` for `a > 2` by the Lentz evaluation of its continued fraction
/// `erfc(a) = e^{−a²}/√π · 1/(a + (1/2)/(a + 1/(a + (3/2)/(a + …))))`.
fn erfc_large(a: f64) -> f64 {
    let tiny = 1e-300;
    let mut f = a;
    let mut c = a;
    let mut d = 0.0;
    for k in 1..200 {
        let an = k as f64 / 2.0;
        d = a + an * d;
        d = if d.abs() < tiny { tiny } else { d };
        c = a + an / c;
        c = if c.abs() < tiny { tiny } else { c };
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (-a * a).exp() / PI.sqrt() / f
}

/// `erf′(x) = 2/√π e^{−x²}`.
pub(crate) fn erf_prime(x: f64) -> f64 {
    2.0 / PI.sqrt() * (-x * x).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erf_matches_tabulated_values() {
        // Abramowitz & Stegun table 7.1 and high-precision values.
        for (x, want) in [
            (0.0, 0.0),
            (0.1, 0.1124629160182849),
            (0.5, 0.5204998778130465),
            (1.0, 0.8427007929497149),
            (2.0, 0.9953222650189527),
            (2.5, 0.9995930479825550),
            (3.0, 0.9999779095030014),
            (4.0, 0.9999999845827421),
        ] {
            assert!((erf(x) - want).abs() < 4e-15, "erf({x}) = {} vs {want}", erf(x));
            assert!((erf(-x) + want).abs() < 4e-15);
        }
    }
}
