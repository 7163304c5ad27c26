//! Mesh convergence of the module's bending angle at one pressure on the geometry model's
//! module mesh, with the observed order and the Richardson estimate of the limit for every
//! three successive meshes (unequal refinement ratios allowed, see
//! `anguilla::models::observed_order`).
//!
//! ```sh
//! cargo run --release --example module_convergence            # levels 0 1 2 at 20 kPa
//! cargo run --release --example module_convergence -- 20 0 1  # pressure (kPa), then meshes
//! cargo run --release --example module_convergence -- 20 d1 d2 d3   # 1, 2, 3 divisions
//! cargo run --release --example module_convergence -- 20 d1=a/bending.csv d2=b/bending.csv d3=c/bending.csv
//! STEPS=1 cargo run --release --example module_convergence -- 2 0 1 2  # one load step
//! CONTACT=0 cargo run --release --example module_convergence   # without the contact fill
//! ELEMENT=hex8 cargo run --release --example module_convergence  # full integration
//! ONE_CHAMBER=1 UNIFORM=1 cargo run --release --example module_convergence  # +P only; the
//! # septum and end walls of the soft material too, to isolate what the results depend on
//! ```
//! A mesh is a level `L` (`2^L` elements per block edge) or `dK` (`K` elements per block
//! edge). `MESH=FILE` reads the angle at the pressure from a `bending.csv` that
//! `anguilla simulate bending` wrote for that mesh (with `--seek-stable` for states proven
//! stable) instead of solving again; the mesh sizes are `1/divisions`.
//! The chambers carry the contact fill by default: without it the level-1 state at 20 kPa is
//! an unstable equilibrium (the tangent has a negative eigenvalue, see
//! `examples/module_tangent_modes.rs`), which is no state to converge to.
//! Progress (per pressure point: pressure, angle, load steps, Newton iterations, elapsed
//! time) goes to stderr, the table to stdout.

use anguilla::models::{BendingOptions, observed_order, simulate_bending};

/// One mesh of the study and where its angle comes from.
struct Mesh {
    name: String,
    divisions: usize,
    csv: Option<String>,
}

fn parse_mesh(spec: &str) -> Result<Mesh, Box<dyn std::error::Error>> {
    let (mesh, csv) = match spec.split_once('=') {
        Some((m, f)) => (m, Some(f.to_string())),
        None => (spec, None),
    };
    let divisions = match mesh.strip_prefix('d') {
        Some(k) => k.parse()?,
        None => 1usize << mesh.parse::<u32>()?,
    };
    Ok(Mesh { name: mesh.to_string(), divisions, csv })
}

/// The angle (degrees) at `kpa` in a `bending.csv` (`pressure_kpa,angle_deg,work_j`).
fn angle_from_csv(path: &str, kpa: f64) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    for (n, line) in text.lines().enumerate().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let parse = |i: usize| -> Result<f64, Box<dyn std::error::Error>> {
            Ok(cols.get(i).ok_or_else(|| format!("{path}:{}: missing column {i}", n + 1))?.trim().parse()?)
        };
        if (parse(0)? - kpa).abs() < 1e-9 {
            return Ok((parse(1)?, parse(2)?));
        }
    }
    Err(format!("{path}: no row at {kpa} kPa").into())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kpa: f64 = args.first().map(|a| a.parse()).transpose()?.unwrap_or(20.0);
    let meshes: Vec<Mesh> = if args.len() > 1 {
        args[1..].iter().map(|a| parse_mesh(a)).collect::<Result<_, _>>()?
    } else {
        ["0", "1", "2"].iter().map(|a| parse_mesh(a)).collect::<Result<_, _>>()?
    };
    // Load points per run (the last one is the pressure studied); `STEPS=1` solves it at once.
    let n_steps: usize = std::env::var("STEPS").ok().map(|v| v.parse()).transpose()?.unwrap_or(4);
    let contact = std::env::var("CONTACT").map_or(true, |v| v != "0");
    let element = std::env::var("ELEMENT").unwrap_or_else(|_| "hex8-mean-dilatation".into()).parse()?;
    let one_chamber = std::env::var("ONE_CHAMBER").is_ok_and(|v| v == "1");
    let uniform = std::env::var("UNIFORM").is_ok_and(|v| v == "1");
    let mut rows = Vec::new();
    for mesh in &meshes {
        if let Some(csv) = &mesh.csv {
            let (angle, work) = angle_from_csv(csv, kpa)?;
            rows.push((mesh.name.clone(), mesh.divisions, None, angle, work, None));
            continue;
        }
        let started = std::time::Instant::now();
        let defaults = BendingOptions::default();
        let options = BendingOptions {
            // Intermediate points keep each load step's start close to its target.
            pressures_pa: (1..=n_steps).map(|k| kpa * 1e3 * k as f64 / n_steps as f64).collect(),
            divisions: Some(mesh.divisions),
            element,
            progress: true,
            contact,
            push_pull: !one_chamber,
            stiff: if uniform { defaults.soft.clone() } else { defaults.stiff.clone() },
            ..defaults
        };
        let r = simulate_bending(&options)?;
        let last = r.points.last().expect("one point");
        let secs = started.elapsed().as_secs_f64();
        eprintln!("mesh {}: {:.6} deg in {secs:.1} s", mesh.name, last.angle_rad.to_degrees());
        rows.push((
            mesh.name.clone(),
            mesh.divisions,
            Some(r.asm.n_free()),
            last.angle_rad.to_degrees(),
            last.work_j,
            Some(secs),
        ));
    }
    println!("mesh,divisions,unknowns,angle_deg,work_j,time_s");
    let or_dash = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for (name, k, n, a, w, t) in &rows {
        println!(
            "{name},{k},{},{a:.6},{w:.6e},{}",
            or_dash(n.map(|n| n.to_string())),
            or_dash(t.map(|t| format!("{t:.1}")))
        );
    }
    for w in rows.windows(3) {
        let sizes = [w[0].1, w[1].1, w[2].1].map(|k| 1.0 / k as f64);
        let values = [w[0].3, w[1].3, w[2].3];
        let names = format!("{}-{}-{}", w[0].0, w[1].0, w[2].0);
        match observed_order(sizes, values) {
            Ok(o) => println!(
                "meshes {names}: differences {:.6} / {:.6} deg, observed order p = {:.3}{}, Richardson limit {:.4} deg \
                 (finest {:.2} % from it)",
                values[1] - values[0],
                values[2] - values[1],
                o.order,
                if o.oscillatory { " (oscillatory)" } else { "" },
                o.limit,
                100.0 * o.finest_relative_error
            ),
            Err(e) => println!("meshes {names}: {e}"),
        }
    }
    if rows.len() == 2 {
        println!("meshes {}-{}: difference {:.6} deg", rows[0].0, rows[1].0, rows[1].3 - rows[0].3);
    }
    Ok(())
}
