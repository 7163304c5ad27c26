//! Observed order of convergence and Richardson extrapolation from three meshes whose
//! refinement ratios need not be equal (Celik et al. 2008, "Procedure for estimation and
//! reporting of uncertainty due to discretization in CFD applications", J. Fluids Eng. 130).
//!
//! With mesh sizes `h₁ < h₂ < h₃` (finest first), values `φ₁, φ₂, φ₃`, ratios
//! `r₂₁ = h₂/h₁`, `r₃₂ = h₃/h₂` and differences `ε₂₁ = φ₂ − φ₁`, `ε₃₂ = φ₃ − φ₂`, the order
//! `p` solves `p ln r₂₁ = |ln|ε₃₂/ε₂₁| + q(p)|` with `q(p) = ln((r₂₁ᵖ − s)/(r₃₂ᵖ − s))`,
//! `s = sign(ε₃₂/ε₂₁)`. For equal ratios `q = 0` and `p = ln(ε₃₂/ε₂₁)/ln r`. A value
//! `φ = φ₀ + c hᵖ` gives back `p` and `φ₀` exactly.

use super::{MeshPart, StructureError};

/// The observed order and the extrapolated limit of three meshes.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ObservedOrder {
    /// The observed order `p`.
    pub order: f64,
    /// Richardson's estimate of the mesh-independent value, `(r₂₁ᵖ φ₁ − φ₂)/(r₂₁ᵖ − 1)`.
    pub limit: f64,
    /// Whether the differences change sign (oscillatory convergence, `s = −1`).
    pub oscillatory: bool,
    /// `|φ₁ − limit| / |limit|`: the finest mesh's relative distance to the limit.
    pub finest_relative_error: f64,
}

/// The observed order of `values` on meshes of sizes `sizes` (any measure proportional to the
/// element size, for instance `1/divisions`), both given from the coarsest mesh to the finest.
///
/// # Errors
/// [`StructureError::Mesh`] when the sizes do not strictly decrease or are not positive, a
/// value is not finite, the two finer values are equal (no order can be observed), or the
/// order's fixed-point iteration does not converge.
pub fn observed_order(sizes: [f64; 3], values: [f64; 3]) -> Result<ObservedOrder, StructureError> {
    let bad = |why: &str| {
        Err(StructureError::mesh(MeshPart::Inputs("observed order"), format!("{values:?} on sizes {sizes:?}: {why}")))
    };
    if !(sizes[2] > 0.0 && sizes[1] > sizes[2] && sizes[0] > sizes[1] && sizes[0].is_finite()) {
        return bad("the mesh sizes must be positive and decrease from the coarsest to the finest");
    }
    if values.iter().any(|v| !v.is_finite()) {
        return bad("a value is not finite");
    }
    // Finest first, as in Celik et al.
    let (h1, h2, h3) = (sizes[2], sizes[1], sizes[0]);
    let (phi1, phi2, phi3) = (values[2], values[1], values[0]);
    let (e21, e32) = (phi2 - phi1, phi3 - phi2);
    if e21 == 0.0 || e32 == 0.0 {
        return bad("two successive values are equal");
    }
    let (r21, r32) = (h2 / h1, h3 / h2);
    let ratio = e32 / e21;
    let s = ratio.signum();
    let q = |p: f64| ((r21.powf(p) - s) / (r32.powf(p) - s)).ln();
    let mut p = (ratio.abs().ln() / r21.ln()).abs();
    let mut converged = false;
    for _ in 0..500 {
        let next = (ratio.abs().ln() + q(p)).abs() / r21.ln();
        if !next.is_finite() {
            return bad("the fixed-point iteration for the order left the reals");
        }
        let change = (next - p).abs();
        p = next;
        if change <= 1e-13 * p.max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged {
        return bad("the fixed-point iteration for the order did not converge in 500 iterations");
    }
    // The absolute value in the iteration also "solves" differences that grow as the mesh is
    // refined; only a positive right-hand side is a convergent sequence.
    if ratio.abs().ln() + q(p) <= 0.0 || p <= 0.0 {
        return bad("the differences do not shrink as the mesh is refined (divergent or not yet asymptotic)");
    }
    let rp = r21.powf(p);
    let limit = (rp * phi1 - phi2) / (rp - 1.0);
    Ok(ObservedOrder { order: p, limit, oscillatory: s < 0.0, finest_relative_error: ((phi1 - limit) / limit).abs() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(h: f64) -> f64 {
        3.0 + 2.0 * h.powf(2.5)
    }

    #[test]
    fn recovers_order_and_limit_with_unequal_ratios() {
        // Divisions 1, 2, 3 per block edge: ratios 2 and 1.5.
        let sizes = [1.0, 0.5, 1.0 / 3.0];
        let o = observed_order(sizes, sizes.map(model)).unwrap();
        assert!((o.order - 2.5).abs() < 1e-10, "{o:?}");
        assert!((o.limit - 3.0).abs() < 1e-12, "{o:?}");
        assert!(!o.oscillatory);
        assert!((o.finest_relative_error - (model(1.0 / 3.0) - 3.0) / 3.0).abs() < 1e-12);
    }

    #[test]
    fn equal_ratios_give_the_two_level_formula() {
        let values = [13.0274, 21.8855, 23.3498];
        let o = observed_order([4.0, 2.0, 1.0], values).unwrap();
        let p = ((values[1] - values[0]) / (values[2] - values[1])).log2();
        assert!((o.order - p).abs() < 1e-12, "{} vs {p}", o.order);
        let limit = values[2] + (values[2] - values[1]) / (2f64.powf(p) - 1.0);
        assert!((o.limit - limit).abs() < 1e-10);
    }

    #[test]
    fn oscillatory_convergence_is_flagged() {
        // φ = 1 + (−1)^k c hᵖ along the three meshes.
        let o = observed_order([1.0, 0.5, 0.25], [1.0 + 0.4, 1.0 - 0.1, 1.0 + 0.025]).unwrap();
        assert!(o.oscillatory);
        assert!((o.order - 2.0).abs() < 1e-10, "{o:?}");
    }

    #[test]
    fn refuses_what_has_no_order() {
        let e = observed_order([1.0, 0.5, 0.5], [1.0, 2.0, 3.0]).unwrap_err();
        assert!(e.to_string().contains("decrease"), "{e}");
        let e = observed_order([1.0, 0.5, 0.25], [1.0, 2.0, 2.0]).unwrap_err();
        assert!(e.to_string().contains("equal"), "{e}");
        let e = observed_order([1.0, 0.5, 0.25], [1.0, f64::NAN, 2.0]).unwrap_err();
        assert!(e.to_string().contains("finite"), "{e}");
        // A finer difference larger than the coarser one: no positive order fits.
        let e = observed_order([0.5, 1.0 / 3.0, 0.25], [6.1824, 6.2888, 6.4896]).unwrap_err();
        assert!(e.to_string().contains("do not shrink"), "{e}");
    }
}
