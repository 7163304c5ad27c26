//! The models of Anguilla, built on its graph: fixed benchmark workloads (`bench`), and later
//! geometry, structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `structure`: hyperelastic finite elements of the actuator module, materials, coupons.
#![warn(missing_docs)]

mod structure;

pub use structure::{CouponMode, CouponPoint, Law, MAX_PARAMS, Material, StructureError, Tangent9, coupon_curve};
