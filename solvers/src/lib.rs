//! Solvers for Anguilla graphs: linear solvers (faer dense and sparse), nonlinear solvers for
//! implicit operations, SQP on clarabel QPs, and Levenberg–Marquardt least squares.
#![warn(missing_docs)]
