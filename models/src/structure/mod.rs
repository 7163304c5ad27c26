//! Nearly incompressible hyperelastic finite elements of the actuator module as an implicit
//! graph model, with a material library (paper §3, `reference/paper-model-chain.md`).
//!
//! - `material`: the laws of `CLI.md` (neo-Hookean as the paper's, Gent, Yeoh, Mooney–Rivlin,
//!   Ogden, Ogden–Roxburgh softening) and homogeneous coupon deformations.
mod error;
mod material;

pub use error::StructureError;
pub use material::homogeneous::{CouponMode, CouponPoint, coupon_curve};
pub use material::{Law, MAX_PARAMS, Material, Tangent9};
