//! Mesh convergence of the module's bending angle at one pressure on the geometry model's
//! module mesh, levels 0, 1, 2 (each halves every element edge), with the observed order
//! `p = log2((θ₁ − θ₀)/(θ₂ − θ₁))` and the Richardson estimate of the limit.
//!
//! ```sh
//! cargo run --release --example module_convergence            # levels 0 1 2 at 20 kPa
//! cargo run --release --example module_convergence -- 20 0 1  # pressure (kPa), then levels
//! STEPS=1 cargo run --release --example module_convergence -- 2 0 1 2  # one load step
//! CONTACT=0 cargo run --release --example module_convergence   # without the contact fill
//! ```
//! The chambers carry the contact fill by default: without it the level-1 state at 20 kPa is
//! an unstable equilibrium (the tangent has a negative eigenvalue, see
//! `examples/module_tangent_modes.rs`), which is no state to converge to.
//! Progress (per pressure point: pressure, angle, load steps, Newton iterations, elapsed
//! time) goes to stderr, the table to stdout.

use anguilla::models::{BendingOptions, simulate_bending};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kpa: f64 = args.first().map(|a| a.parse()).transpose()?.unwrap_or(20.0);
    let levels: Vec<usize> =
        if args.len() > 1 { args[1..].iter().map(|a| a.parse()).collect::<Result<_, _>>()? } else { vec![0, 1, 2] };
    // Load points per run (the last one is the pressure studied); `STEPS=1` solves it at once.
    let n_steps: usize = std::env::var("STEPS").ok().map(|v| v.parse()).transpose()?.unwrap_or(4);
    let contact = std::env::var("CONTACT").map_or(true, |v| v != "0");
    let mut rows = Vec::new();
    for &level in &levels {
        let started = std::time::Instant::now();
        let options = BendingOptions {
            // Intermediate points keep each load step's start close to its target.
            pressures_pa: (1..=n_steps).map(|k| kpa * 1e3 * k as f64 / n_steps as f64).collect(),
            refine: level,
            progress: true,
            contact,
            ..BendingOptions::default()
        };
        let r = simulate_bending(&options)?;
        let last = r.points.last().expect("one point");
        let secs = started.elapsed().as_secs_f64();
        eprintln!("level {level}: {:.6} deg in {secs:.1} s", last.angle_rad.to_degrees());
        rows.push((level, r.asm.n_free(), last.angle_rad.to_degrees(), last.work_j, secs));
    }
    println!("level,unknowns,angle_deg,work_j,time_s");
    for (level, n, a, w, t) in &rows {
        println!("{level},{n},{a:.6},{w:.6e},{t:.1}");
    }
    if rows.len() >= 3 {
        for w in rows.windows(3) {
            let (a0, a1, a2) = (w[0].2, w[1].2, w[2].2);
            let p = ((a1 - a0) / (a2 - a1)).abs().log2();
            let limit = a2 + (a2 - a1) / (2f64.powf(p) - 1.0);
            println!(
                "levels {}-{}-{}: differences {:.6} / {:.6} deg, observed order p = {p:.3}, Richardson limit {limit:.4} deg",
                w[0].0,
                w[1].0,
                w[2].0,
                a1 - a0,
                a2 - a1
            );
        }
    } else if rows.len() == 2 {
        println!("levels {}-{}: difference {:.6} deg", rows[0].0, rows[1].0, rows[1].2 - rows[0].2);
    }
    Ok(())
}
