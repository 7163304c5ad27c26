//! Finite elements: trilinear hexahedra with full 2×2×2 integration (for comparison with other
//! codes; they lock as ν → 0.5), trilinear hexahedra with the locking-free mean-dilatation
//! (Q1/P0) formulation, and linear tetrahedra with one point (for imported meshes; they lock
//! as ν → 0.5 like the paper's P1 elements, with which `E_s = 0.22 MPa` was calibrated).

pub(crate) mod kernel;
pub(crate) mod shape;

pub use shape::CellShape;
use std::fmt;
use std::str::FromStr;

/// An element technology.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum ElementKind {
    /// Hex8, full 2×2×2 Gauss integration (locks at ν → 0.5).
    Hex8Full,
    /// Hex8 with mean dilatation (Q1/P0, energy-consistent F-bar): locking free.
    #[default]
    Hex8MeanDilatation,
    /// Tet4, one point (locks at ν → 0.5).
    Tet4,
}

impl ElementKind {
    /// The cell shape it is defined on.
    pub fn shape(self) -> CellShape {
        match self {
            ElementKind::Hex8Full | ElementKind::Hex8MeanDilatation => CellShape::Hex8,
            ElementKind::Tet4 => CellShape::Tet4,
        }
    }
    /// Whether the volume change is the cell mean.
    pub fn mean_dilatation(self) -> bool {
        self == ElementKind::Hex8MeanDilatation
    }
    /// A short name (`hex8`, `hex8-mean-dilatation`, `tet4`).
    pub fn name(self) -> &'static str {
        match self {
            ElementKind::Hex8Full => "hex8",
            ElementKind::Hex8MeanDilatation => "hex8-mean-dilatation",
            ElementKind::Tet4 => "tet4",
        }
    }
}

impl fmt::Display for ElementKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ElementKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "hex8" | "hex8-full" => Ok(ElementKind::Hex8Full),
            "hex8-mean-dilatation" | "hex8-md" | "q1p0" => Ok(ElementKind::Hex8MeanDilatation),
            "tet4" => Ok(ElementKind::Tet4),
            _ => Err(format!("unknown element '{s}' (hex8, hex8-mean-dilatation, tet4)")),
        }
    }
}

#[cfg(test)]
mod tests;
