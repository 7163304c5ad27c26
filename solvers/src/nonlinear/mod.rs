//! Nonlinear solvers for implicit operations.
