//! Shows what the nonlinear solvers print and return: a verbose Newton log (with damped steps
//! and a failed trial evaluation), and the `Display` of typical failures.
//!
//! ```text
//! cargo run -p anguilla-solvers --example solver_messages
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use anguilla_graph::{EvalError, NonlinearSolver, SolveContext};
use anguilla_solvers::{Bracket, BracketOptions, BracketedSearch, LineSearch, Newton, NewtonOptions};
use common::{DenseSystem, scalar};

fn main() {
    let verbose = NewtonOptions { verbose: true, ..Default::default() };

    eprintln!("--- arctan(y) = 1 from y = 10, with the Armijo line search");
    let mut arctan = scalar("eel.pitch_trim", |y| Ok(y.atan() - 1.0), |y| 1.0 / (1.0 + y * y));
    Newton::new(verbose.clone()).solve(&mut arctan, &mut [10.0], &mut SolveContext::quiet(false)).unwrap();

    eprintln!("\n--- ln(y) = 1 from y = 10: the full step leaves the domain");
    let mut log = scalar(
        "fluid.wake_length",
        |y| if y > 0.0 { Ok(y.ln() - 1.0) } else { Err(EvalError::domain(format!("log of {y:.3}"))) },
        |y| 1.0 / y,
    );
    Newton::new(verbose.clone()).solve(&mut log, &mut [10.0], &mut SolveContext::quiet(false)).unwrap();

    println!("--- failures (Display)");
    let undamped = NewtonOptions { line_search: LineSearch::None, max_iterations: 6, ..Default::default() };
    let mut arctan = scalar("eel.pitch_trim", |y| Ok(y.atan() - 1.0), |y| 1.0 / (1.0 + y * y));
    let e = Newton::new(undamped).solve(&mut arctan, &mut [10.0], &mut SolveContext::quiet(false)).unwrap_err();
    println!("{e}\n");

    let mut twice = DenseSystem::new(
        "structure.chamber_pressure",
        2,
        |y, r| {
            r[0] = y[0] + y[1] - 1.0;
            r[1] = 2.0 * (y[0] + y[1] - 1.0);
            Ok(())
        },
        |_, j| j.copy_from_slice(&[1.0, 2.0, 1.0, 2.0]),
    );
    let e = Newton::default().solve(&mut twice, &mut [0.0, 0.0], &mut SolveContext::quiet(false)).unwrap_err();
    println!("{e}\n");

    let mut slow = scalar("geometry.ffd_fit", |y| Ok(y.powi(5)), |y| 5.0 * y.powi(4));
    let limited = NewtonOptions { max_iterations: 5, ..Default::default() };
    let e = Newton::new(limited).solve(&mut slow, &mut [1.0], &mut SolveContext::quiet(false)).unwrap_err();
    println!("{e}\n");

    let mut cliff = scalar(
        "structure.neo_hookean",
        |y| if y < 1.5 { Ok(y - 2.0) } else { Err(EvalError::domain("element 17 inverted (det F = -0.02)")) },
        |_| 1.0,
    );
    let e = Newton::default().solve(&mut cliff, &mut [1.0], &mut SolveContext::quiet(false)).unwrap_err();
    println!("{e}\n");

    let mut cubics = DenseSystem::new(
        "fluid.skin_friction",
        3,
        |y, r| {
            for (i, p) in [1.0, 100.0, 0.5].into_iter().enumerate() {
                r[i] = y[i].powi(3) + y[i] - p;
            }
            Ok(())
        },
        |_, _| {},
    );
    let options = BracketOptions { bracket: Bracket::Uniform { lo: 0.0, hi: 2.0 }, ..Default::default() };
    let e =
        BracketedSearch::new(options).solve(&mut cubics, &mut [1.0; 3], &mut SolveContext::quiet(false)).unwrap_err();
    println!("{e}");
}
