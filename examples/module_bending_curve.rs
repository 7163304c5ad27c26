//! The baseline bending curve of the module (paper's baseline materials, push–pull, locking-
//! free hex8 mean dilatation) on the geometry model's module mesh.
//!
//! ```sh
//! cargo run --release --example module_bending_curve              # level 1, 0–45 kPa, 5 kPa steps
//! cargo run --release --example module_bending_curve -- 0 45 5    # level, stop (kPa), step (kPa)
//! ELEMENT=hex8 ONE_CHAMBER=1 cargo run --release --example module_bending_curve -- 0 45 5
//! ```
//! `ELEMENT` picks the element (`hex8` is full integration, which locks at ν = 0.499, like
//! the paper's P1 tetrahedra); `ONE_CHAMBER=1` drops the vacuum (−P) chamber.

use anguilla::models::eel::{BendingOptions, simulate_bending};
use anguilla::models::structure::ElementKind;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let level = args.first().copied().unwrap_or(1.0) as usize;
    let stop = args.get(1).copied().unwrap_or(45.0);
    let step = args.get(2).copied().unwrap_or(5.0);
    let n = (stop / step).round() as usize;
    let options = BendingOptions {
        pressures_pa: (0..=n).map(|k| k as f64 * step * 1e3).collect(),
        refine: level,
        progress: true,
        element: std::env::var("ELEMENT").map(|e| e.parse()).unwrap_or(Ok(ElementKind::Hex8MeanDilatation))?,
        push_pull: std::env::var("ONE_CHAMBER").map(|v| v != "1").unwrap_or(true),
        ..BendingOptions::default()
    };
    let started = std::time::Instant::now();
    let r = simulate_bending(&options)?;
    println!("pressure_kpa,angle_deg,work_j");
    for p in &r.points {
        println!("{},{:.4},{:.6e}", p.pressure_pa / 1e3, p.angle_rad.to_degrees(), p.work_j);
    }
    eprintln!(
        "level {level}: {} unknowns, {} load steps, {:.1} s",
        r.asm.n_free(),
        r.steps,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
