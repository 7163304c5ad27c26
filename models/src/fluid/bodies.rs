//! Panel surfaces of the validation bodies and the eel: a sphere, a prolate spheroid, a
//! rectangular wing with a symmetric NACA 4-digit section, and the eel's
//! `geometry::PanelMesh` evaluated on the baseline body.
//!
//! Each generator returns the validated [`Surface`] and its node coordinates (row-major
//! `[n_nodes, 3]`, m). Frames: bodies of revolution have their axis on x (nose at +x); the
//! wing has x chordwise (leading edge at x = 0, trailing edge at x = chord), y spanwise and z
//! normal to the chord plane; the eel has x forward (nose at +x), y height, z width.

use super::error::FluidError;
use super::surface::{Closure, Orientation, Surface, SurfaceOptions};
use crate::geometry::{EelGeometry, PanelMesh, PanelMeshOptions, basis_matrix};
use std::f64::consts::PI;

/// A body of revolution about x: azimuthal rings (closed, the seam duplicated) by meridional
/// stations from the nose pole (x = +L/2) to the tail pole, uniform in the parametric angle
/// (cosine spacing in x); the pole rows are collapsed (triangular panels).
fn revolution(name: &str, length_m: f64, diameter_m: f64, n_panels: usize) -> Result<(Surface, Vec<f64>), FluidError> {
    if !(length_m > 0.0 && diameter_m > 0.0) || n_panels < 8 {
        return Err(FluidError::InvalidInput(format!(
            "{name}: need positive length and diameter and at least 8 panels, got L = {length_m} m, D = {diameter_m} m, {n_panels} panels"
        )));
    }
    let n_meridian = ((n_panels as f64 / 2.0).sqrt().round() as usize).max(2);
    let n_azimuth = (n_panels as f64 / n_meridian as f64).round().max(4.0) as usize;
    let (a, b) = (0.5 * length_m, 0.5 * diameter_m);
    let n_span = n_meridian + 1;
    let mut x = Vec::with_capacity(3 * (n_azimuth + 1) * n_span);
    for i in 0..=n_azimuth {
        let phi = 2.0 * PI * (i % n_azimuth) as f64 / n_azimuth as f64;
        for j in 0..n_span {
            let theta = PI * j as f64 / n_meridian as f64;
            // Exact poles, so the collapsed rows coincide bitwise.
            let (st, ct) = if j == 0 {
                (0.0, 1.0)
            } else if j == n_meridian {
                (0.0, -1.0)
            } else {
                theta.sin_cos()
            };
            x.extend([a * ct, b * st * phi.cos(), b * st * phi.sin()]);
        }
    }
    let options = SurfaceOptions {
        name: name.to_string(),
        n_chord: n_azimuth + 1,
        n_span,
        orientation: Orientation::GridOrderInward,
        closure: Closure::Closed,
        trailing_edge: false,
    };
    Ok((Surface::new(options, &x)?, x))
}

/// A sphere of diameter `diameter_m` with about `n_panels` panels (`n_az ≈ 2·n_mer`,
/// `n_az·n_mer ≈ n_panels`), centred at the origin.
///
/// # Errors
/// [`FluidError::InvalidInput`] for a non-positive diameter or fewer than 8 panels.
pub fn sphere(diameter_m: f64, n_panels: usize) -> Result<(Surface, Vec<f64>), FluidError> {
    revolution("sphere", diameter_m, diameter_m, n_panels)
}

/// A prolate spheroid of length `length_m` (along x) and diameter `diameter_m`, with about
/// `n_panels` panels, centred at the origin.
///
/// # Errors
/// As [`sphere`].
pub fn prolate_spheroid(length_m: f64, diameter_m: f64, n_panels: usize) -> Result<(Surface, Vec<f64>), FluidError> {
    revolution("prolate spheroid", length_m, diameter_m, n_panels)
}

/// Options of [`rectangular_wing`].
#[derive(Clone, Debug, PartialEq)]
pub struct WingOptions {
    /// Span / chord.
    pub aspect_ratio: f64,
    /// Chord (m).
    pub chord_m: f64,
    /// Thickness / chord of the symmetric NACA 4-digit section (0.12 for NACA 0012).
    pub thickness_ratio: f64,
    /// Panels along each side of the section (cosine spacing, clustered at LE and TE).
    pub n_chordwise: usize,
    /// Panels across the span (cosine spacing, clustered at the tips).
    pub n_spanwise: usize,
}

/// Half-thickness of the symmetric NACA 4-digit section with the closed (sharp) trailing
/// edge, at `xi = x/c`, per unit chord.
pub fn naca_half_thickness(thickness_ratio: f64, xi: f64) -> f64 {
    5.0 * thickness_ratio
        * (0.2969 * xi.max(0.0).sqrt() - 0.1260 * xi - 0.3516 * xi * xi + 0.2843 * xi.powi(3) - 0.1036 * xi.powi(4))
}

/// A rectangular wing at zero incidence: a symmetric NACA section with a sharp closed trailing
/// edge, cosine chordwise and spanwise spacing, and flat tip caps (the section collapsed onto
/// its chord line at each tip, a zipped end row). The ring runs lower trailing edge → leading
/// edge → upper trailing edge; the seam is the trailing edge (see
/// [`super::surface::TrailingEdge`]).
///
/// # Errors
/// [`FluidError::InvalidInput`] for non-positive sizes or fewer than 2 panels per direction.
pub fn rectangular_wing(options: &WingOptions) -> Result<(Surface, Vec<f64>), FluidError> {
    let WingOptions { aspect_ratio, chord_m, thickness_ratio, n_chordwise, n_spanwise } = *options;
    if !(aspect_ratio > 0.0 && chord_m > 0.0 && thickness_ratio > 0.0) || n_chordwise < 2 || n_spanwise < 2 {
        return Err(FluidError::InvalidInput(format!("rectangular wing: invalid options {options:?}")));
    }
    let half_span = 0.5 * aspect_ratio * chord_m;
    let n_chord = 2 * n_chordwise + 1;
    let n_span = n_spanwise + 3;
    let mut x = Vec::with_capacity(3 * n_chord * n_span);
    for i in 0..n_chord {
        // k: 0 at the LE, n_chordwise at the TE; lower side for i < n_chordwise.
        let (k, side) = if i <= n_chordwise { (n_chordwise - i, -1.0) } else { (i - n_chordwise, 1.0) };
        let xi = 0.5 * (1.0 - (PI * k as f64 / n_chordwise as f64).cos());
        let xi = if k == n_chordwise { 1.0 } else { xi };
        let z =
            if k == 0 || k == n_chordwise { 0.0 } else { side * chord_m * naca_half_thickness(thickness_ratio, xi) };
        for j in 0..n_span {
            let (y, zj) = match j {
                0 => (-half_span, 0.0),
                _ if j == n_span - 1 => (half_span, 0.0),
                _ => (-half_span * (PI * (j - 1) as f64 / n_spanwise as f64).cos(), z),
            };
            let y = if j == 1 {
                -half_span
            } else if j == n_span - 2 {
                half_span
            } else {
                y
            };
            x.extend([xi * chord_m, y, zj]);
        }
    }
    let surface = Surface::new(
        SurfaceOptions {
            name: "rectangular wing".into(),
            n_chord,
            n_span,
            orientation: Orientation::GridOrderOutward,
            closure: Closure::Closed,
            trailing_edge: true,
        },
        &x,
    )?;
    Ok((surface, x))
}

/// The eel body's panel surface on the baseline geometry: `geometry::PanelMesh` (39 × 13
/// nodes by default) at its physical nodes. The ring's seam, the tail tip, is the trailing
/// edge.
///
/// # Errors
/// [`FluidError::InvalidInput`] when the geometry cannot be built; the surface checks.
pub fn eel_body(options: PanelMeshOptions) -> Result<(Surface, Vec<f64>, PanelMesh), FluidError> {
    let geo = EelGeometry::baseline().map_err(|e| FluidError::InvalidInput(format!("eel geometry: {e}")))?;
    let mesh = geo.panel_mesh(options).map_err(|e| FluidError::InvalidInput(format!("eel panel mesh: {e}")))?;
    let basis = basis_matrix(&geo.body.volume, mesh.params())
        .map_err(|e| FluidError::InvalidInput(format!("eel panel mesh basis: {e}")))?;
    let nodes = basis.apply(geo.body.volume.control_points());
    let x: Vec<f64> = nodes.iter().flatten().copied().collect();
    let surface = eel_surface(&mesh, &x)?;
    Ok((surface, x, mesh))
}

/// The panel surface of an eel body's `geometry::PanelMesh` at the node coordinates `x`
/// (flattened `[n_nodes, 3]`, m): closed, grid order inward, the ring's seam (the tail tip) the
/// trailing edge.
///
/// # Errors
/// The surface checks.
pub fn eel_surface(mesh: &PanelMesh, x: &[f64]) -> Result<Surface, FluidError> {
    Surface::new(
        SurfaceOptions {
            name: "eel body".into(),
            n_chord: mesh.n_chordwise(),
            n_span: mesh.n_spanwise(),
            orientation: Orientation::GridOrderInward,
            closure: Closure::Closed,
            trailing_edge: true,
        },
        x,
    )
}
