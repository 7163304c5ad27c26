//! The baseline eel body as a B-spline volume built from the published dimensions (reference
//! study §1): station-wise height and width (tail taper, uniform 66.7 × 40.2 mm mid-body, head
//! taper), an elliptical cross-section, and parametric directions u = length (tail tip → nose),
//! v = height (bottom → top), w = width (z < 0 → z > 0). Frame: x forward (nose at +x),
//! y height, z width, metres.
//!
//! Construction. The body is `X(u, v, w) = (x(u), a(x)·η(v, w), b(x)·ζ(v, w))` with `a`, `b`
//! the half-height and half-width profiles (monotone cubic interpolation of the stations) and
//! `(η, ζ)` a map of the unit square onto the unit disk. Both factors are fitted by the
//! regularized least squares of `fit` (the profiles as 1-D splines in u, the disk map as a
//! 2-D spline in (v, w)); the body's control points are their exact tensor product
//! `P_ijk = (x_i, a_i·η_jk, b_i·ζ_jk)`.
//!
//! The disk map. The side faces w = 0 and w = 1 cover the ellipse between ±75° from the width
//! axis (v uniform in angle), the top and bottom faces v = 1 and v = 0 the remaining ±15°
//! around the height axis (z linear in w). Inside a central band (|2w − 1| ≤ 0.53, |z| ≤ 2.7 mm
//! mid-body) the w-lines are straight lines of constant z, and the w knots put breakpoints at
//! |z| = 1.5 mm: the septum |z| ≤ 1.5 mm is then a band of knot spans whose control points all
//! lie within the FFD's inner layers at ±3 mm, so no width change moves the septum.

use super::bspline::{BSplineVolume, KnotVector};
use super::error::GeometryError;
use super::fit::{FitOptions, FitReport, fit_volume};

/// One published station of the body: position along the body and outer height and width.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct BodyStation {
    /// Position along the body (m, nose at +x).
    pub x_m: f64,
    /// Outer height (m).
    pub height_m: f64,
    /// Outer width (m).
    pub width_m: f64,
}

const fn station(x_m: f64, height_mm: f64, width_mm: f64) -> BodyStation {
    BodyStation { x_m, height_m: height_mm * 1e-3, width_m: width_mm * 1e-3 }
}

/// The stations of the baseline body (reference study §1, derived from the paper's B-spline
/// pickle): tail tip 17.3 × 5.9 mm at −0.1735 m, tail samples at −0.144…−0.080 m, the uniform
/// 66.7 × 40.2 mm mid-body from −0.057 to 0.23 m, the head sample at 0.25 m, and the nose face
/// 38.5 × 18.7 mm placed so that the body length is the measured 0.45059 m.
pub const BASELINE_STATIONS: [BodyStation; 9] = [
    station(-0.1735, 17.3, 5.9),
    station(-0.144, 35.0, 16.6),
    station(-0.122, 43.6, 22.5),
    station(-0.101, 52.2, 28.5),
    station(-0.080, 60.8, 34.3),
    station(-0.057, 66.7, 40.2),
    station(0.230, 66.7, 40.2),
    station(0.250, 59.9, 35.8),
    station(-0.1735 + 0.45059, 38.5, 18.7),
];

/// Angle (rad) from the width axis at which the side faces meet the top and bottom faces.
pub const CORNER_ANGLE_RAD: f64 = 75.0 * std::f64::consts::PI / 180.0;

/// Options of [`eel_body`].
#[derive(Clone, Debug, PartialEq)]
pub struct EelBodyOptions {
    /// Stations to interpolate, ordered by x.
    pub stations: Vec<BodyStation>,
    /// Control points in u (length), v (height), w (width).
    pub counts: [usize; 3],
    /// Degrees in u, v, w.
    pub degree: [usize; 3],
    /// Septum half-thickness (m) at which the w knots place breakpoints.
    pub septum_half_thickness_m: f64,
    /// Fit options for the profiles and the cross-section.
    pub fit: FitOptions,
}

impl Default for EelBodyOptions {
    fn default() -> Self {
        EelBodyOptions {
            stations: BASELINE_STATIONS.to_vec(),
            counts: [51, 15, 15],
            degree: [2, 2, 2],
            septum_half_thickness_m: 1.5e-3,
            fit: FitOptions::default(),
        }
    }
}

/// The body volume and how well its factors were fitted.
#[derive(Clone, Debug, PartialEq)]
pub struct EelBody {
    /// The B-spline volume (u = length, v = height, w = width).
    pub volume: BSplineVolume,
    /// Fit of the profiles `(x, a, b)` along u (m).
    pub profile_fit: FitReport,
    /// Fit of the unit cross-section map (dimensionless, as a fraction of the half-axes).
    pub section_fit: FitReport,
    /// Half-width of the band of straight w-lines of the cross-section map (in `2w − 1`).
    pub band: f64,
}

/// Monotone piecewise-cubic Hermite interpolation (Fritsch–Carlson) of `(xs, ys)`: no
/// overshoot, flat where the data are flat.
#[derive(Clone, Debug, PartialEq)]
pub struct Pchip {
    xs: Vec<f64>,
    ys: Vec<f64>,
    slopes: Vec<f64>,
}

impl Pchip {
    /// The interpolant of increasing `xs` and values `ys`.
    ///
    /// # Errors
    /// [`GeometryError::InvalidInput`] when there are fewer than two points, the lengths differ
    /// or `xs` is not increasing.
    pub fn new(xs: &[f64], ys: &[f64]) -> Result<Self, GeometryError> {
        if xs.len() < 2
            || xs.len() != ys.len()
            || xs.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(GeometryError::InvalidInput(
                "monotone interpolation needs at least two points with increasing x".into(),
            ));
        }
        let n = xs.len();
        let h: Vec<f64> = xs.windows(2).map(|w| w[1] - w[0]).collect();
        let d: Vec<f64> = (0..n - 1).map(|i| (ys[i + 1] - ys[i]) / h[i]).collect();
        let mut m = vec![0.0; n];
        m[0] = d[0];
        m[n - 1] = d[n - 2];
        for i in 1..n - 1 {
            if d[i - 1] * d[i] <= 0.0 {
                m[i] = 0.0;
            } else {
                let (w1, w2) = (2.0 * h[i] + h[i - 1], h[i] + 2.0 * h[i - 1]);
                m[i] = (w1 + w2) / (w1 / d[i - 1] + w2 / d[i]);
            }
        }
        Ok(Pchip { xs: xs.to_vec(), ys: ys.to_vec(), slopes: m })
    }

    /// The value at `x` (constant extrapolation of the end values).
    pub fn value(&self, x: f64) -> f64 {
        let n = self.xs.len();
        if x <= self.xs[0] {
            return self.ys[0];
        }
        if x >= self.xs[n - 1] {
            return self.ys[n - 1];
        }
        let i = self.xs.partition_point(|&xi| xi <= x) - 1;
        let h = self.xs[i + 1] - self.xs[i];
        let t = (x - self.xs[i]) / h;
        let (t2, t3) = (t * t, t * t * t);
        (2.0 * t3 - 3.0 * t2 + 1.0) * self.ys[i]
            + (t3 - 2.0 * t2 + t) * h * self.slopes[i]
            + (-2.0 * t3 + 3.0 * t2) * self.ys[i + 1]
            + (t3 - t2) * h * self.slopes[i + 1]
    }
}

/// The unit cross-section map `(v, w) ↦ (η, ζ)` onto the unit disk (η along the height, ζ along
/// the width) whose w-lines are straight for `|2w − 1| ≤ band` (`0 < band < 1`); see the
/// module docs.
pub fn unit_section(v: f64, w: f64, band: f64) -> [f64; 2] {
    let c = CORNER_ANGLE_RAD.cos();
    let sin_c = CORNER_ANGLE_RAD.sin();
    let s = 2.0 * v - 1.0;
    let t = 2.0 * w - 1.0;
    let phi = {
        let r = ((t.abs() - band) / (1.0 - band)).max(0.0);
        t.signum() * r * r
    };
    let psi = CORNER_ANGLE_RAD * s;
    let (zeta_side, eta_side) = (psi.cos(), psi.sin());
    let zeta = c * t + (zeta_side - c) * phi;
    let eta_top = (1.0 - c * c * t * t).sqrt();
    let eta = s * eta_top + (eta_side - s * sin_c) * phi.abs();
    [eta, zeta]
}

/// The w knots: breakpoints at the septum faces `|ζ| = ζ_s` (`t = ±ζ_s/cos 75°`), uniform spans
/// on either side; and the band half-width, placed on the second knot beyond the septum so
/// the map's one non-smooth line (a jump in its second derivative: the blend is quadratic in
/// w beyond the band) lies on a knot, where a quadratic spline reproduces it.
fn width_knots(degree: usize, n_ctrl: usize, zeta_septum: f64) -> Result<(KnotVector, f64), GeometryError> {
    let n_spans = n_ctrl.checked_sub(degree).filter(|&s| s >= 3 && s % 2 == 1).ok_or_else(|| {
        GeometryError::InvalidSpline(format!(
            "the width direction needs an odd number (≥ 3) of knot spans, got {n_ctrl} control points of degree {degree}"
        ))
    })?;
    let t_s = zeta_septum / CORNER_ANGLE_RAD.cos();
    let m = (n_spans - 1) / 2;
    if !(t_s > 0.0 && t_s < 1.0) || m < 3 {
        return Err(GeometryError::InvalidInput(format!(
            "the septum (ζ = {zeta_septum}) must lie inside the top face and the width direction needs at least 7 spans"
        )));
    }
    let wa = 0.5 * (1.0 - t_s);
    let band = t_s + (1.0 - t_s) * 2.0 / m as f64;
    // Exactly symmetric about ½: the right half is 1 − the left half.
    let left: Vec<f64> = (1..=m).map(|i| wa * i as f64 / m as f64).collect();
    let mut interior = left.clone();
    interior.extend(left.iter().rev().map(|&t| 1.0 - t));
    Ok((KnotVector::open_with_interior(degree, &interior)?, band))
}

/// Builds the body volume from its stations.
///
/// # Errors
/// [`GeometryError::InvalidInput`] for fewer than two stations, non-increasing x or
/// non-positive sizes; fit errors from [`fit_volume`].
pub fn eel_body(options: &EelBodyOptions) -> Result<EelBody, GeometryError> {
    let st = &options.stations;
    if st.iter().any(|s| !(s.height_m > 0.0 && s.width_m > 0.0)) {
        return Err(GeometryError::InvalidInput("body stations need positive heights and widths".into()));
    }
    let xs: Vec<f64> = st.iter().map(|s| s.x_m).collect();
    let half_h = Pchip::new(&xs, &st.iter().map(|s| 0.5 * s.height_m).collect::<Vec<_>>())?;
    let half_w = Pchip::new(&xs, &st.iter().map(|s| 0.5 * s.width_m).collect::<Vec<_>>())?;
    let (x0, x1) = (xs[0], xs[xs.len() - 1]);
    let [nu, nv, nw] = options.counts;
    let [pu, pv, pw] = options.degree;
    let ku = KnotVector::open_uniform(pu, nu)?;
    let kv = KnotVector::open_uniform(pv, nv)?;
    let b_mid = st.iter().map(|s| 0.5 * s.width_m).fold(0.0, f64::max);
    let (kw, band) = width_knots(pw, nw, options.septum_half_thickness_m / b_mid)?;
    let k0 = || KnotVector::open_uniform(0, 1).expect("one constant basis function");

    // Profiles along u: (x, a, b) as the three coordinates of a 1-D spline.
    let n_samples = 20 * nu;
    let params_u: Vec<[f64; 3]> = (0..=n_samples).map(|i| [i as f64 / n_samples as f64, 0.5, 0.5]).collect();
    let profile_points: Vec<[f64; 3]> = params_u
        .iter()
        .map(|p| {
            let x = x0 + (x1 - x0) * p[0];
            [x, half_h.value(x), half_w.value(x)]
        })
        .collect();
    let (profile, profile_fit) = fit_volume([ku.clone(), k0(), k0()], &params_u, &profile_points, &options.fit)?;

    // The unit cross-section on a grid denser near the faces.
    let n_vw = 8 * nv.max(nw) + 1;
    let axis: Vec<f64> = (0..n_vw).map(|i| i as f64 / (n_vw - 1) as f64).collect();
    let mut params_vw = Vec::with_capacity(n_vw * n_vw);
    let mut section_points = Vec::with_capacity(n_vw * n_vw);
    for &v in &axis {
        for &w in &axis {
            params_vw.push([0.5, v, w]);
            let [eta, zeta] = unit_section(v, w, band);
            section_points.push([0.0, eta, zeta]);
        }
    }
    let (section, section_fit) = fit_volume([k0(), kv.clone(), kw.clone()], &params_vw, &section_points, &options.fit)?;
    // The data are doubly symmetric; the solver's rounding is not. Average the mirror images so
    // the body is symmetric to the last bit (η odd in v and even in w, ζ the other way round).
    let s = section.control_points();
    let mut sym = s.to_vec();
    for j in 0..nv {
        for k in 0..nw {
            let (jm, km) = (nv - 1 - j, nw - 1 - k);
            let at = |j: usize, k: usize| s[j * nw + k];
            let (a, b, c, d) = (at(j, k), at(jm, k), at(j, km), at(jm, km));
            sym[j * nw + k] = [0.0, 0.25 * ((a[1] - b[1]) + (c[1] - d[1])), 0.25 * ((a[2] + b[2]) - (c[2] + d[2]))];
        }
    }
    let section = section.with_control_points(sym)?;

    let mut ctrl = Vec::with_capacity(nu * nv * nw);
    for prof in profile.control_points() {
        for sec in section.control_points() {
            ctrl.push([prof[0], prof[1] * sec[1], prof[2] * sec[2]]);
        }
    }
    let volume = BSplineVolume::new([ku, kv, kw], ctrl)?;
    Ok(EelBody { volume, profile_fit, section_fit, band })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_section_maps_the_square_onto_the_disk_without_folding() {
        // Boundary on the unit circle; Jacobian positive inside.
        for i in 0..=40 {
            let t = i as f64 / 40.0;
            for (v, w) in [(t, 0.0), (t, 1.0), (0.0, t), (1.0, t)] {
                let [e, z] = unit_section(v, w, 0.5);
                assert!((e * e + z * z - 1.0).abs() < 1e-14, "({v}, {w})");
            }
        }
        let h = 1e-6;
        for i in 1..60 {
            for j in 1..60 {
                let (v, w) = (i as f64 / 60.0, j as f64 / 60.0);
                let (a, b) = (unit_section(v + h, w, 0.5), unit_section(v - h, w, 0.5));
                let (c, d) = (unit_section(v, w + h, 0.5), unit_section(v, w - h, 0.5));
                let dv = [(a[0] - b[0]) / (2.0 * h), (a[1] - b[1]) / (2.0 * h)];
                let dw = [(c[0] - d[0]) / (2.0 * h), (c[1] - d[1]) / (2.0 * h)];
                // Orientation: v increases η (up), w increases ζ (right): det(∂(ζ,η)/∂(w,v)) > 0.
                let det = dw[1] * dv[0] - dw[0] * dv[1];
                assert!(det > 0.05, "({v}, {w}): det {det}");
            }
        }
        // Inside the band, w-lines are straight lines of constant ζ.
        let z1 = unit_section(0.1, 0.6, 0.5)[1];
        let z2 = unit_section(0.9, 0.6, 0.5)[1];
        assert_eq!(z1, z2);
    }

    #[test]
    fn pchip_is_monotone_and_flat_where_the_data_are() {
        let p = Pchip::new(&[0.0, 1.0, 2.0, 3.0], &[0.0, 1.0, 1.0, 3.0]).unwrap();
        for i in 0..=100 {
            let x = 1.0 + i as f64 / 100.0;
            assert_eq!(p.value(x), 1.0);
        }
        let mut last = -1.0;
        for i in 0..=300 {
            let v = p.value(i as f64 / 100.0);
            assert!(v >= last - 1e-15);
            last = v;
        }
        assert!(Pchip::new(&[0.0, 0.0], &[1.0, 2.0]).is_err());
    }
}
