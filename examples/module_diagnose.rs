//! Diagnoses the module's load limit: runs the baseline push–pull module up to a pressure in
//! small steps and prints, per step, the bending angle, both chambers' volume changes, and
//! the cells with the smallest deformed corner Jacobian (where, which region, which side).
//!
//! ```sh
//! cargo run --release --example module_diagnose -- 0 45 2.5 1  # level, stop (kPa), step (kPa), contact fill (0/1)
//! ```

use anguilla::graph::Program;
use anguilla::models::eel::{ModuleDesign, ModuleOptions, baseline_parameters, module_design_graph};
use anguilla::models::geometry::{CellTag, FacetTag};
use anguilla::models::structure::{ElementKind, Material, OutputKind, SolveOptions, StepOptions, step_to};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let level = args.first().copied().unwrap_or(0.0) as usize;
    let stop = args.get(1).copied().unwrap_or(45.0) * 1e3;
    let step = args.get(2).copied().unwrap_or(2.5) * 1e3;
    let contact = args.get(3).copied().unwrap_or(0.0) != 0.0;
    let design = ModuleDesign::baseline_design()?;
    let md = ModuleDesign::with_options(
        level,
        ElementKind::Hex8MeanDilatation,
        [Material::NEO_HOOKEAN; 2],
        &design,
        &ModuleOptions { push_pull: true, contact, divisions: None },
    )?;
    let hex = &md.module.mesh;
    let v0 = [
        hex.enclosed_volume_m3_at(&hex.nodes, FacetTag::LeftChamber),
        hex.enclosed_volume_m3_at(&hex.nodes, FacetTag::RightChamber),
    ];
    let mut dg = module_design_graph(&md, &baseline_parameters(), 0.0, &SolveOptions::default())?;
    let sg = &mut dg.structure;
    let angle = sg.output(&OutputKind::BendingAngle)?;
    let dvl = sg.output(&OutputKind::ChamberVolumeChange { index: 0 })?;
    let dvr = sg.output(&OutputKind::ChamberVolumeChange { index: 1 })?;
    let mut prog = Program::compile(&sg.graph, &[sg.u, sg.x, angle, dvl, dvr])?;
    println!("chamber volumes {:.3} / {:.3} cm3", v0[0] * 1e6, v0[1] * 1e6);
    let mut at = 0.0;
    while at < stop {
        let next = (at + step).min(stop);
        let r = step_to(&mut prog, sg.pressure, at, next, &StepOptions::default());
        let reached = match &r {
            Ok(_) => next,
            Err(anguilla::models::structure::StructureError::LoadNotCarried { reached_pa, .. }) => *reached_pa,
            Err(e) => return Err(e.to_string().into()),
        };
        // The program holds the last converged state.
        let u = prog.get(sg.u)?.to_vec();
        let x: Vec<f64> = prog.get(sg.x)?.to_vec();
        let mut full = vec![0.0; 3 * md.asm.n_nodes()];
        md.asm.expand(&u, &mut full);
        let xd: Vec<[f64; 3]> =
            (0..md.asm.n_nodes()).map(|n| std::array::from_fn(|i| x[3 * n + i] + full[3 * n + i])).collect();
        let mut worst: Vec<(f64, usize)> = Vec::new();
        let one = |c: usize| {
            let sub = anguilla::models::geometry::HexMesh {
                nodes: vec![],
                cells: vec![hex.cells[c]],
                cell_tags: vec![hex.cell_tags[c]],
                facets: vec![],
                clamp_nodes: vec![],
                fill_cells: vec![],
                divisions: 1,
            };
            sub.min_corner_jacobian_at(&xd).0
        };
        for c in 0..hex.n_cells() {
            worst.push((one(c), c));
        }
        worst.sort_by(|a, b| a.0.total_cmp(&b.0));
        println!(
            "P {:7.3} kPa  angle {:8.3} deg  dV left {:+8.3} cm3  dV right {:+8.3} cm3 {}",
            reached / 1e3,
            prog.get(angle)?[0].to_degrees(),
            prog.get(dvl)?[0] * 1e6,
            prog.get(dvr)?[0] * 1e6,
            if r.is_err() { "(last converged)" } else { "" }
        );
        for &(j, c) in worst.iter().take(4) {
            let cen: [f64; 3] =
                std::array::from_fn(|k| hex.cells[c].iter().map(|&n| hex.nodes[n][k]).sum::<f64>() / 8.0 * 1e3);
            let tag = match hex.cell_tags[c] {
                CellTag::Soft => "soft",
                CellTag::Septum => "septum",
                CellTag::EndWall => "end wall",
            };
            println!(
                "    cell {c:6} scaled corner J {j:+.3}  at ({:.2}, {:.2}, {:.2}) mm  {tag}",
                cen[0], cen[1], cen[2]
            );
        }
        if let Err(e) = r {
            println!("{e}");
            break;
        }
        at = next;
    }
    Ok(())
}
