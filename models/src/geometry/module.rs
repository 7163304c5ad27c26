//! The actuator module's dimensions, in one documented place with their sources, and the
//! analytic geometry of its two PneuNet-style chambers.
//!
//! Module frame: x ∈ [0, 80 mm] along the body (the middle module sits at body x ∈ [0.04,
//! 0.12] m), y height, z width; the outer surface is the body's elliptical mid-section.
//! Each chamber (left z < 0, right z > 0) is a plenum plus nine rib cavities:
//! - plenum: `z_s < |z| < z_p`, `|y| < h_p`, over the chamber length x ∈ [10, 70] mm;
//! - ribs: `|z| > z_p`, `|y| < y_r`, inside the inner skin surface (the outer ellipse offset
//!   inwards by the skin thickness along its normals), in nine slots 2.9 mm wide in x.
//!
//! The plenum and the ribs meet on the planes |z| = z_p (for |y| < h_p), so each chamber is
//! one connected cavity.

use std::f64::consts::FRAC_PI_2;

/// Every dimension of the actuator module (m), with its source.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModuleDimensions {
    /// Module length along the body: 80 mm (`module_v1.msh`, reference study §1).
    pub length_m: f64,
    /// Outer height: the body's mid-section height, 66.7 mm (paper: 6.67 cm).
    pub height_m: f64,
    /// Outer width: the body's mid-section width, 40.2 mm (reference study §1).
    pub width_m: f64,
    /// End caps: 10 mm solid at each end (x 0–10 and 70–80 mm in `module_v1.msh`). The caps'
    /// pass-through and groove ring are not modelled.
    pub end_cap_m: f64,
    /// Stiff end walls: |x| ≤ 6 mm and |x − 80 mm| ≤ 6 mm (the reference FEM's DG0 marking).
    pub stiff_end_wall_m: f64,
    /// Septum half-thickness: 1.5 mm (3 mm septum, |z| < 1.5 mm, holding the FR-4 layer).
    pub septum_half_thickness_m: f64,
    /// Plenum/rib boundary |z| = 8 mm (plenum 1.5 < |z| < 8 mm, `module_v1.msh`).
    pub plenum_outer_z_m: f64,
    /// Plenum half-height `h_p`. **Not pinned by the sources**: chosen (9.884 mm) so that
    /// each chamber's volume is the 17.8 cm³ measured on the public mesh.
    pub plenum_half_height_m: f64,
    /// Number of rib cavities per chamber: 9 (`module_v1.msh`).
    pub n_ribs: usize,
    /// Rib cavity width in x: 2.9 mm (`module_v1.msh`, "~2.9 mm").
    pub rib_width_m: f64,
    /// Rib cavity half-height `y_r`: 23.7 mm ("at z = ±10 the cavities span y ±23.7 mm"); the
    /// reported overall chamber extent of ±31.1 mm is not reproduced.
    pub rib_half_height_m: f64,
    /// Outer skin thickness: 2 mm (20 − 18 in z, 33.3 − 31.1 in y); the ribs end on the inner
    /// skin surface, at |z| = 18.1 mm on the mid-height line ("ribs to |z| = 18 mm").
    pub skin_m: f64,
    /// The clamp plane (the module mid-plane) x = 40 mm.
    pub clamp_x_m: f64,
    /// The clamp region |z| ≤ 10 mm on the clamp plane (the paper's); the mesh clamps out to
    /// the nearest block line inside it ([`clamp_edge_z_m`](super::mesh_fem::clamp_edge_z_m)).
    pub clamp_half_width_m: f64,
}

impl Default for ModuleDimensions {
    fn default() -> Self {
        ModuleDimensions {
            length_m: 0.080,
            height_m: 0.0667,
            width_m: 0.0402,
            end_cap_m: 0.010,
            stiff_end_wall_m: 0.006,
            septum_half_thickness_m: 0.0015,
            plenum_outer_z_m: 0.008,
            plenum_half_height_m: PLENUM_HALF_HEIGHT_M,
            n_ribs: 9,
            rib_width_m: 0.0029,
            rib_half_height_m: 0.0237,
            skin_m: 0.002,
            clamp_x_m: 0.040,
            clamp_half_width_m: 0.010,
        }
    }
}

/// The measured chamber volume on the public mesh (reference study §1): 17.8 cm³.
pub const MEASURED_CHAMBER_VOLUME_M3: f64 = 17.8e-6;

/// The plenum half-height that makes each chamber 17.8 cm³ with the other dimensions
/// (solved once from [`ModuleDimensions::chamber_volume_m3`]; a test checks it).
const PLENUM_HALF_HEIGHT_M: f64 = 0.009_884;

impl ModuleDimensions {
    /// Outer half-height `a` (m).
    pub fn half_height_m(&self) -> f64 {
        0.5 * self.height_m
    }

    /// Outer half-width `b` (m).
    pub fn half_width_m(&self) -> f64 {
        0.5 * self.width_m
    }

    /// The chamber's x-range: `[end_cap, length − end_cap]` (m).
    pub fn chamber_x_m(&self) -> (f64, f64) {
        (self.end_cap_m, self.length_m - self.end_cap_m)
    }

    /// Rib pitch (m): the nine slots fill the chamber length exactly, first at its start,
    /// last at its end: (60 − 2.9)/8 = 7.1375 mm (the sources give "≈ 7.125 mm").
    pub fn rib_pitch_m(&self) -> f64 {
        let (x0, x1) = self.chamber_x_m();
        (x1 - x0 - self.rib_width_m) / (self.n_ribs.max(2) - 1) as f64
    }

    /// The rib slots `[x_start, x_end]` (m).
    pub fn rib_slots_m(&self) -> Vec<(f64, f64)> {
        let (x0, _) = self.chamber_x_m();
        let p = self.rib_pitch_m();
        (0..self.n_ribs).map(|k| (x0 + k as f64 * p, x0 + k as f64 * p + self.rib_width_m)).collect()
    }

    /// The outer ellipse at angle ψ from the width axis (ψ = 0 on +z, π/2 on +y): `[y, z]`.
    pub fn outer(&self, psi: f64) -> [f64; 2] {
        [self.half_height_m() * psi.sin(), self.half_width_m() * psi.cos()]
    }

    /// The inner skin surface: the outer ellipse moved inwards by the skin thickness along its
    /// normal, at the same ψ: `[y, z]`.
    pub fn inner(&self, psi: f64) -> [f64; 2] {
        let [y, z] = self.outer(psi);
        let (a, b) = (self.half_height_m(), self.half_width_m());
        let n = [psi.sin() / a, psi.cos() / b];
        let len = (n[0] * n[0] + n[1] * n[1]).sqrt();
        [y - self.skin_m * n[0] / len, z - self.skin_m * n[1] / len]
    }

    /// The outer surface's half-height at width coordinate `z` (m).
    pub fn outer_half_height_m(&self, z: f64) -> f64 {
        let (a, b) = (self.half_height_m(), self.half_width_m());
        a * (1.0 - (z / b).powi(2)).max(0.0).sqrt()
    }

    /// The angle ψ where the inner skin surface reaches height `y` (bisection; `y` between 0 and
    /// the inner surface's top).
    pub fn inner_angle_at_height(&self, y: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, FRAC_PI_2);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.inner(mid)[0] < y {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// The angle ψ where the outer ellipse reaches width coordinate `z`.
    pub fn outer_angle_at_width(&self, z: f64) -> f64 {
        (z / self.half_width_m()).clamp(-1.0, 1.0).acos()
    }

    /// Cross-section area of one rib cavity (m²): `{z > z_p, |y| < y_r, inside the inner skin}`.
    pub fn rib_area_m2(&self) -> f64 {
        // Upper half: the rectangle z_p..z_t under y = y_r, then the region under the inner
        // curve from ψ_t to ψ = 0: ∫ y dz along the curve (Gauss–Legendre, 64 points).
        let psi_t = self.inner_angle_at_height(self.rib_half_height_m);
        let z_t = self.inner(psi_t)[1];
        let rect = self.rib_half_height_m * (z_t - self.plenum_outer_z_m);
        let (x, w) = super::bspline::gauss_legendre(64);
        let h = 1e-7;
        let mut curve = 0.0;
        for (xi, wi) in x.iter().zip(&w) {
            let psi = 0.5 * psi_t * (1.0 + xi);
            let [y, _] = self.inner(psi);
            // dz/dψ by central differences of the closed form (step error ~1e-14 relative).
            let dz = (self.inner(psi + h)[1] - self.inner(psi - h)[1]) / (2.0 * h);
            curve += 0.5 * psi_t * wi * y * (-dz);
        }
        2.0 * (rect + curve)
    }

    /// Analytic volume of one chamber (m³): plenum box plus the rib cavities.
    pub fn chamber_volume_m3(&self) -> f64 {
        let (x0, x1) = self.chamber_x_m();
        let plenum =
            (x1 - x0) * (self.plenum_outer_z_m - self.septum_half_thickness_m) * 2.0 * self.plenum_half_height_m;
        plenum + self.n_ribs as f64 * self.rib_width_m * self.rib_area_m2()
    }

    /// Analytic solid volume of the module (m³): the elliptical prism minus both chambers.
    pub fn solid_volume_m3(&self) -> f64 {
        std::f64::consts::PI * self.half_height_m() * self.half_width_m() * self.length_m
            - 2.0 * self.chamber_volume_m3()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chamber_volume_matches_the_measured_volume_and_the_layout_is_consistent() {
        let d = ModuleDimensions::default();
        let v = d.chamber_volume_m3();
        assert!((v - MEASURED_CHAMBER_VOLUME_M3).abs() < 0.001 * MEASURED_CHAMBER_VOLUME_M3, "{v}");
        let slots = d.rib_slots_m();
        assert_eq!(slots.len(), 9);
        assert!((slots[0].0 - 0.010).abs() < 1e-15 && (slots[8].1 - 0.070).abs() < 1e-12);
        assert!((d.rib_pitch_m() - 0.0071375).abs() < 1e-12);
        // The inner skin is 2 mm from the outer surface along the normal, and the ribs reach
        // |z| = b − skin on the mid-height line.
        assert!((d.inner(0.0)[1] - 0.0181).abs() < 1e-12);
        let psi = 0.7;
        let (o, i) = (d.outer(psi), d.inner(psi));
        assert!((((o[0] - i[0]).powi(2) + (o[1] - i[1]).powi(2)).sqrt() - 0.002).abs() < 1e-15);
        // The rib top meets the inner skin beyond the plenum boundary.
        let psi_t = d.inner_angle_at_height(d.rib_half_height_m);
        assert!(d.inner(psi_t)[1] > d.plenum_outer_z_m);
        assert!((d.inner(psi_t)[0] - d.rib_half_height_m).abs() < 1e-12);
    }
}
