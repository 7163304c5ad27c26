//! A new discipline from scratch, as docs/model-authors.md teaches it: a heated rod with
//! temperature-dependent conductivity and a B-spline cross-section, solved by Newton in a time
//! loop, its derivatives checked end to end, and its volume minimized under a temperature limit.
//!
//! Prints the operation check, the derivative check table, the SQP history and the optimum
//! with its finite-difference stationarity test.
//!
//! ```text
//! cargo run --example new_discipline
//! ```

// The discipline's files, shared with tests/new_discipline.rs and the guide's doctests (which
// `include!` them, so they open with plain comments instead of `//!` docs).
/// The numbers: face fluxes, their partials and the loops over faces.
#[path = "new_discipline/kernel.rs"]
mod kernel;
/// The conduction operation.
#[path = "new_discipline/op.rs"]
mod op;
/// The model: rod data, time steps, time loop, geometry, checks, optimization.
#[path = "new_discipline/rod.rs"]
mod rod;
/// The conduction's derivative rules as operations.
#[path = "new_discipline/rules.rs"]
mod rules;

use rod::{Rod, build_rod, check_conduction_op, check_rod, optimize_rod, stationarity};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let setup = Rod::default();
    check_conduction_op(&setup)?;
    println!("check_op(rod_conduction): passed (program = evaluate, jvp and vjp against finite differences)");

    let model = build_rod(&setup)?;
    let report = check_rod(&model)?;
    println!("\n{report}");
    if !report.passed {
        return Err("the derivative check failed".into());
    }

    let end_s = setup.dt_s * setup.heat_w.len() as f64;
    println!("\nSQP: minimize the volume with the heated end at most {} K at t = {end_s} s", setup.max_rise_k);
    println!(
        "{:>4} {:>12} {:>14} {:>11} {:>11}  radii (mm)",
        "iter", "volume cm³", "heated end K", "optimality", "step"
    );
    let result = optimize_rod(&model, &mut |it| {
        let radii: Vec<String> = it.x.iter().map(|r| format!("{:.4}", r * 1e3)).collect();
        println!(
            "{:>4} {:>12.6} {:>14.6} {:>11.3e} {:>11.3e}  [{}]",
            it.iteration,
            it.f * 1e6,
            it.constraints[0],
            it.optimality,
            it.step,
            radii.join(", ")
        );
    })?;
    println!(
        "status: {} after {} iterations ({} function, {} gradient evaluations)",
        result.status, result.iterations, result.n_fev, result.n_gev
    );

    let check = stationarity(&model, &result.x)?;
    let radii: Vec<String> = result.x.iter().map(|r| format!("{:.5}", r * 1e3)).collect();
    println!("optimum: control radii [{}] mm", radii.join(", "));
    println!(
        "  volume {:.6} cm³, heated end {:.6} K (limit {} K)",
        check.volume_m3 * 1e6,
        check.final_heated_end_k,
        setup.max_rise_k
    );
    println!(
        "  finite-difference stationarity: λ = {:.6e} m³/K, ‖∇V + λ∇T‖/‖∇V‖ = {:.2e}",
        check.multiplier_m3_per_k, check.residual
    );

    // The constraint holds the final rise; the history shows it is also the peak.
    let mut program = anguilla_graph::Program::compile(&model.g, &[model.heated_end_k])?;
    program.set(model.radius_ctrl_m, &result.x)?;
    program.run()?;
    let history: Vec<String> = program.get(model.heated_end_k)?.iter().map(|t| format!("{t:.2}")).collect();
    println!("  heated end after each {} s step (K): {}", setup.dt_s, history.join(" "));
    Ok(())
}
