//! Elementwise operations: arithmetic with numpy broadcasting, functions of one array, and
//! functions of two arrays including explicit smooth max/min.

mod arith;
mod special;
mod unary;

pub use arith::{Div, Mul, Shift, Sub, TiledAdd, add, div, mul, neg, shift, sub};
pub use special::{Atan2, Pow, Sigmoid, Softplus, atan2, pow, sigmoid, smooth_max, smooth_min, softplus};
pub use unary::{
    Abs, Atan, Cos, Exp, Log, PowF, PowI, Sign, Sin, Sqrt, Tan, Tanh, abs, atan, cos, exp, log, powf, powi, reciprocal,
    sign, sin, sqrt, square, tan, tanh,
};
