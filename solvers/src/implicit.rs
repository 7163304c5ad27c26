//! One-line [`ImplicitOptions`] for model authors: the graph's implicit operations with this
//! crate's Newton solver and faer linear solvers.
//!
//! The implicit operation factorizes `∂R/∂y` at the converged state itself when (and only when)
//! the program differentiates through it (`implicit_adjoint` / `implicit_tangent` attached), so
//! the Newton options made here turn [`NewtonOptions::factor_at_solution`] off: a program that
//! only evaluates the states then saves one factorization per solve, and one that differentiates
//! still finds the factorization at the solution for its adjoint.

use crate::linear::linear_solver;
use crate::nonlinear::{Newton, NewtonOptions};
use anguilla_graph::{ImplicitOptions, LinearKind, NonlinearSolver};
use std::sync::Arc;

/// Options for an implicit operation named `name`: Newton with the default [`NewtonOptions`]
/// (Armijo line search, `atol = rtol = 1e-10`, at most 50 iterations) and
/// [`LinearKind::Auto`] (dense LU for small or half-filled Jacobians, sparse LU otherwise),
/// warm starts on, no log, no bounds.
///
/// Change a field to adjust one thing, for example the linear solver for a symmetric positive
/// definite `∂R/∂y`: `ImplicitOptions { linear: linear_solver(LinearKind::SparseLlt), ..options }`.
///
/// # Examples
/// ```
/// use anguilla_graph::{Array, Graph, Program, implicit};
/// use anguilla_ops::{mul, sub};
/// use anguilla_solvers::implicit_options;
///
/// // y² = p for y > 0.
/// let mut g = Graph::new();
/// let p = g.input_with("p", Array::scalar(2.0));
/// let y = implicit(
///     &mut g,
///     &[p],
///     &[Array::scalar(1.0)],
///     |s, y, p| {
///         let y2 = mul(s, y[0], y[0])?;
///         Ok(vec![sub(s, y2, p[0])?])
///     },
///     implicit_options("sqrt"),
/// )?[0];
/// let mut program = Program::compile(&g, &[y])?;
/// program.run()?;
/// // Converged to |y² − p| ≤ 1e-10.
/// assert!((program.get(y)?[0] - 2f64.sqrt()).abs() < 1e-10);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn implicit_options(name: &str) -> ImplicitOptions {
    implicit_options_with(name, NewtonOptions::default())
}

/// As [`implicit_options`], with Newton configured by `options` (except
/// [`factor_at_solution`](NewtonOptions::factor_at_solution), which is turned off: the implicit
/// operation does that factorization itself when a derivative needs it).
///
/// # Panics
/// If the options are out of range ([`NewtonOptions::validate`] says which).
#[track_caller]
pub fn implicit_options_with(name: &str, options: NewtonOptions) -> ImplicitOptions {
    let newton = Newton::new(NewtonOptions { factor_at_solution: false, ..options });
    implicit_options_using(name, Arc::new(newton))
}

/// As [`implicit_options`], with another nonlinear solver (Gauss–Seidel or Jacobi over the
/// state blocks, bracketed search, or a Newton configured by hand).
pub fn implicit_options_using(name: &str, solver: Arc<dyn NonlinearSolver>) -> ImplicitOptions {
    ImplicitOptions::new(name, solver, linear_solver(LinearKind::Auto))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nonlinear::GaussSeidel;

    #[test]
    fn options_carry_the_name_the_solver_and_auto_linear_solves() {
        let o = implicit_options("fem");
        assert_eq!(o.name, "fem");
        assert_eq!(o.solver.name(), "newton");
        assert_eq!(o.linear.name(), "auto");
        assert!(o.warm_start && !o.log && o.lower.is_none() && o.upper.is_none());
        let o = implicit_options_using("coupled", Arc::new(GaussSeidel::default()));
        assert_eq!(o.solver.name(), "gauss_seidel");
    }

    #[test]
    #[should_panic(expected = "newton: invalid options: rtol")]
    fn invalid_newton_options_panic_at_the_call() {
        implicit_options_with("bad", NewtonOptions { rtol: 2.0, ..Default::default() });
    }
}
