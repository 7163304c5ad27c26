//! Where the time of the B1 gradient program goes: per-step timings of the compiled program.
//!
//! `cargo run --release --example profile_b1 [NX NY NZ]`

use anguilla::graph::Program;
use anguilla::models::bench::build_b1;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let size = if args.len() == 3 { [args[0], args[1], args[2]] } else { [40, 20, 20] };
    let b = build_b1(size)?;
    let mut p = Program::compile(&b.graph, &[b.energy, b.gradient])?;
    p.run()?;
    let mut total = std::collections::BTreeMap::new();
    for _ in 0..10 {
        for (label, d) in p.profile()? {
            *total.entry(label).or_insert(0.0) += d.as_secs_f64() * 1e3 / 10.0;
        }
    }
    let mut rows: Vec<_> = total.into_iter().collect();
    rows.sort_by(|a, b| b.1.total_cmp(&a.1));
    let sum: f64 = rows.iter().map(|r| r.1).sum();
    println!("total {sum:.2} ms over {} steps", rows.len());
    for (label, ms) in rows {
        println!("{ms:8.3} ms  {label}");
    }
    Ok(())
}
