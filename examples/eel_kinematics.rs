//! The swimming eel's body over one actuation cycle, from the module's static solution at the
//! peak pump pressure: writes the panel mesh at every geometry instant as VTU (with the node
//! displacement from the static body and the node velocity over the following step) and a
//! `.pvd` time series for ParaView, and prints the applied work W and the energy cost
//! CoT = W·f/U.
//!
//! ```sh
//! cargo run --release --example eel_kinematics -- 0 25 0.7 0.2974 mean out/kinematics
//! #   level, pressure (kPa), frequency (Hz), speed (m/s), element (mean | hex8), output directory
//! ```
//!
//! A pressure the module cannot carry (a limit point, an inverted element) is reported with
//! the structure's typed error, and the run continues at the highest pressure the load stepping
//! reached.

use anguilla::graph::Program;
use anguilla::models::eel::{ModuleDesign, SwimGraph, SwimPoint, SwimSetup};
use anguilla::models::io::{CellType, DataArray, DataValues, UnstructuredGrid, write_vtu};
use anguilla::models::structure::{ElementKind, StepOptions, StructureError, step_to};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, default: f64| -> Result<f64, Box<dyn std::error::Error>> {
        Ok(args.get(i).map(|a| a.parse()).transpose()?.unwrap_or(default))
    };
    let level = num(0, 0.0)? as usize;
    let pressure_pa = num(1, 25.0)? * 1e3;
    let frequency_hz = num(2, 0.7)?;
    let speed_m_s = num(3, 0.2974)?;
    let element = match args.get(4).map(String::as_str).unwrap_or("mean") {
        "mean" => ElementKind::Hex8MeanDilatation,
        "hex8" => ElementKind::Hex8Full,
        other => return Err(format!("element: `{other}` is not `mean` or `hex8`").into()),
    };
    let out = PathBuf::from(args.get(5).map(String::as_str).unwrap_or("out/eel_kinematics"));
    std::fs::create_dir_all(&out)?;

    let setup = SwimSetup { level, element, ..SwimSetup::default() };
    let point = SwimPoint { design: ModuleDesign::baseline_design()?, pressure_pa, frequency_hz, speed_m_s };
    let started = std::time::Instant::now();
    let sg = SwimGraph::new(&setup, &point)?;
    let k = sg.panels;
    let graph = &sg.design.structure.graph;
    let mut prog = Program::compile(graph, &[k.positions, k.velocities_m_s, sg.work, sg.cost_of_transport])?;
    let pressure = sg.design.structure.pressure;
    let reached_pa = match step_to(&mut prog, pressure, 0.0, pressure_pa, &StepOptions::default()) {
        Ok(_) => pressure_pa,
        Err(StructureError::LoadNotCarried { reached_pa, .. }) if reached_pa > 0.0 => {
            let e = step_to(&mut prog, pressure, 0.0, pressure_pa, &StepOptions::default()).unwrap_err();
            eprintln!("the module does not carry {:.1} kPa: {e}", pressure_pa * 1e-3);
            // Solve again from rest to the last pressure reached, so the program holds it.
            step_to(&mut prog, pressure, 0.0, reached_pa, &StepOptions::default())?;
            eprintln!("continuing at {:.3} kPa", reached_pa * 1e-3);
            reached_pa
        }
        Err(e) => return Err(e.into()),
    };
    let (w, cot) = (prog.get(sg.work)?[0], prog.get(sg.cost_of_transport)?[0]);
    let positions = prog.get(k.positions)?.to_vec();
    let velocities = prog.get(k.velocities_m_s)?.to_vec();
    let n_nodes = sg.panel_mesh.params().len();
    let n = sg.dynamic.options.steps_per_cycle;
    let rest = &positions[..3 * n_nodes];
    let mut pvd =
        String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n");
    for step in 0..=n {
        let x = &positions[step * 3 * n_nodes..(step + 1) * 3 * n_nodes];
        let v = &velocities[step.min(n - 1) * 3 * n_nodes..(step.min(n - 1) + 1) * 3 * n_nodes];
        let mut grid =
            UnstructuredGrid { points: x.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(), ..Default::default() };
        for p in sg.panel_mesh.panels() {
            grid.push_cell(CellType::Quad, &p);
        }
        // Lateral offset from the first instant τ = 0 (not the static body: there module 1's
        // weight sin(0) is zero but modules 2 and 3 are bent, sin(−2π/3) and sin(−4π/3)).
        let dz: Vec<f64> = x.chunks_exact(3).zip(rest.chunks_exact(3)).map(|(a, b)| a[2] - b[2]).collect();
        grid.point_data.push(DataArray {
            name: "velocity_m_s".into(),
            components: 3,
            values: DataValues::Float64(v.to_vec()),
        });
        grid.point_data.push(DataArray {
            name: "lateral_from_first_instant_m".into(),
            components: 1,
            values: DataValues::Float64(dz),
        });
        let name = format!("body_{step:03}.vtu");
        write_vtu(&out.join(&name), &grid)?;
        let t_s = step as f64 / (n as f64 * frequency_hz);
        pvd.push_str(&format!("<DataSet timestep=\"{t_s:.9}\" file=\"{name}\"/>\n"));
    }
    pvd.push_str("</Collection>\n</VTKFile>\n");
    std::fs::write(out.join("body.pvd"), pvd)?;
    println!(
        "level {level}, {element}, p = {:.3} kPa, f = {frequency_hz} Hz, U = {speed_m_s} m/s: \
         W = {w:.6e} J, CoT = {cot:.6e} J/m; {} instants of {} panels in {} ({:.1} s)",
        reached_pa * 1e-3,
        n + 1,
        sg.panel_mesh.n_panels(),
        out.join("body.pvd").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
