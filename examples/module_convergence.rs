//! Mesh convergence of the module's bending angle at one pressure on the geometry model's
//! module mesh, with the observed order and the Richardson estimate of the limit for every
//! three successive meshes (unequal refinement ratios allowed, see
//! `anguilla::models::structure::observed_order`).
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
//! STIFF=3700000,0.499 SOFT=220000,0.45 cargo run --release --example module_convergence
//! # other stiff and soft E, ν
//! SOFT_REGIONS=septum cargo run --release --example module_convergence  # septum (or
//! # end-walls; none: as they are) of the soft material, solved on the geometry's module
//! # mesh directly, printing also the volume-weighted angle and the end face's rotation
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

use anguilla::models::eel::{BendingOptions, SOFT_REGION, hex_mesh_problem, simulate_bending};
use anguilla::models::geometry::{CellTag, DEFAULT_MESH_BUDGET_BYTES, ModuleDimensions, module_mesh_divided};
use anguilla::models::structure::{
    Assembly, ElementKind, OutputKind, SolveOptions, StepOptions, StructureGraph, observed_order, step_to,
};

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

/// Settings of a direct solve on the geometry's module mesh, bypassing the design graph.
struct Direct {
    soft_tags: Vec<CellTag>,
    element: ElementKind,
    contact: bool,
    one_chamber: bool,
    params: Vec<Vec<f64>>,
}

/// What a direct solve reports at the last pressure.
struct DirectResult {
    unknowns: usize,
    angle_deg: f64,
    work_j: f64,
    volume_weighted_angle_deg: f64,
    end_face_angle_deg: f64,
}

/// Twice the rotation (degrees) of the `x = 0` end face about y, from the least-squares plane
/// `x = c₀ + c₁y + c₂z` through its deformed nodes (the end face's tilt, positive toward `+z`
/// as the bending angle): a local measure of the end's rotation beside the paper's fit.
fn end_face_angle_deg(nodes: &[[f64; 3]], u: &[f64]) -> f64 {
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for (n, x) in nodes.iter().enumerate().filter(|(_, x)| x[0].abs() < 1e-12) {
        let d = [x[0] + u[3 * n], x[1] + u[3 * n + 1], x[2] + u[3 * n + 2]];
        let row = nalgebra::Vector3::new(1.0, d[1], d[2]);
        ata += row * row.transpose();
        atb += row * d[0];
    }
    // Fewer than three independent end-face nodes leave the plane undetermined: NaN, not 0.
    ata.lu().solve(&atb).map_or(f64::NAN, |c| 2.0 * c[2].atan().to_degrees())
}

/// The outputs at the last of `pressures_pa` on `divisions`, with the cells tagged
/// `soft_tags` given the soft material.
fn solve_direct(
    d: &Direct,
    divisions: usize,
    pressures_pa: &[f64],
) -> Result<DirectResult, Box<dyn std::error::Error>> {
    let mesh = module_mesh_divided(&ModuleDimensions::default(), divisions, DEFAULT_MESH_BUDGET_BYTES, d.contact)?;
    let mut problem = hex_mesh_problem(&mesh, d.element)?;
    for (region, tag) in problem.mesh.regions.iter_mut().zip(&mesh.cell_tags) {
        if d.soft_tags.contains(tag) {
            *region = SOFT_REGION;
        }
    }
    if d.one_chamber {
        problem.loads.retain(|l| l.sign > 0.0);
    }
    let asm = std::sync::Arc::new(Assembly::new(problem)?);
    let mut sg = StructureGraph::new(asm.clone(), &d.params, 0.0, &SolveOptions::default())?;
    let angle = sg.output(&OutputKind::BendingAngle)?;
    let work = sg.output(&OutputKind::AppliedWork)?;
    let angle_vw = sg.output(&OutputKind::BendingAngleVolumeWeighted)?;
    let mut program = anguilla::graph::Program::compile(&sg.graph, &[sg.u, angle, work, angle_vw])?;
    let mut at = 0.0;
    for &p in pressures_pa {
        step_to(&mut program, sg.pressure, at, p, &StepOptions::default())?;
        at = p;
        eprintln!("  {divisions} divisions: {:.2} kPa  {:.6} deg", p / 1e3, program.get(angle)?[0].to_degrees());
    }
    Ok(DirectResult {
        unknowns: asm.n_free(),
        angle_deg: program.get(angle)?[0].to_degrees(),
        work_j: program.get(work)?[0],
        volume_weighted_angle_deg: program.get(angle_vw)?[0].to_degrees(),
        end_face_angle_deg: {
            let mut u = vec![0.0; 3 * asm.n_nodes()];
            asm.expand(program.get(sg.u)?, &mut u);
            end_face_angle_deg(&asm.problem().mesh.nodes_m, &u)
        },
    })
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
    // `STIFF=E,nu` (Pa, –) replaces the septum's and end walls' neo-Hookean parameters.
    let stiff_params: Option<Vec<f64>> = std::env::var("STIFF")
        .ok()
        .map(|v| v.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>())
        .transpose()?;
    // `SOFT_REGIONS=none` solves directly with the regions as they are (to compare the paths).
    let soft_tags: Option<Vec<CellTag>> = match std::env::var("SOFT_REGIONS").as_deref() {
        Err(_) => None,
        Ok("none") => Some(vec![]),
        Ok(list) => Some(
            list.split(',')
                .map(|t| match t.trim() {
                    "septum" => Ok(CellTag::Septum),
                    "end-walls" => Ok(CellTag::EndWall),
                    other => Err(format!("SOFT_REGIONS: unknown region {other:?} (septum, end-walls, none)")),
                })
                .collect::<Result<_, _>>()?,
        ),
    };
    let mut defaults = BendingOptions::default();
    // `SOFT=E,nu` (Pa, –) replaces the soft elastomer's neo-Hookean parameters.
    if let Ok(v) = std::env::var("SOFT") {
        defaults.soft.1 = v.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>()?;
    }
    let stiff = match (&stiff_params, uniform) {
        (Some(p), _) => (defaults.stiff.0, p.clone()),
        (None, true) => defaults.soft.clone(),
        (None, false) => defaults.stiff.clone(),
    };
    let direct = soft_tags.map(|soft_tags| Direct {
        soft_tags,
        element,
        contact,
        one_chamber,
        params: vec![defaults.soft.1.clone(), stiff.1.clone()],
    });
    let mut rows = Vec::new();
    let mut volume_weighted = Vec::new();
    let mut end_face = Vec::new();
    for mesh in &meshes {
        if let Some(csv) = &mesh.csv {
            let (angle, work) = angle_from_csv(csv, kpa)?;
            rows.push((mesh.name.clone(), mesh.divisions, None, angle, work, None));
            continue;
        }
        let started = std::time::Instant::now();
        // Intermediate points keep each load step's start close to its target.
        let pressures_pa: Vec<f64> = (1..=n_steps).map(|k| kpa * 1e3 * k as f64 / n_steps as f64).collect();
        if let Some(d) = &direct {
            let r = solve_direct(d, mesh.divisions, &pressures_pa)?;
            let secs = started.elapsed().as_secs_f64();
            eprintln!("mesh {}: {:.6} deg in {secs:.1} s", mesh.name, r.angle_deg);
            rows.push((mesh.name.clone(), mesh.divisions, Some(r.unknowns), r.angle_deg, r.work_j, Some(secs)));
            volume_weighted.push(r.volume_weighted_angle_deg);
            end_face.push(r.end_face_angle_deg);
            continue;
        }
        let options = BendingOptions {
            pressures_pa,
            divisions: Some(mesh.divisions),
            element,
            progress: true,
            contact,
            push_pull: !one_chamber,
            stiff: stiff.clone(),
            ..defaults.clone()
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
    let with_vw = volume_weighted.len() == rows.len();
    println!(
        "mesh,divisions,unknowns,angle_deg,work_j,time_s{}",
        if with_vw { ",angle_volume_weighted_deg,angle_end_face_deg" } else { "" }
    );
    let or_dash = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for (i, (name, k, n, a, w, t)) in rows.iter().enumerate() {
        println!(
            "{name},{k},{},{a:.6},{w:.6e},{}{}",
            or_dash(n.map(|n| n.to_string())),
            or_dash(t.map(|t| format!("{t:.1}"))),
            if with_vw { format!(",{:.6},{:.6}", volume_weighted[i], end_face[i]) } else { String::new() }
        );
    }
    let mut studies = vec![("angle", rows.iter().map(|r| r.3).collect::<Vec<_>>())];
    studies.push(("work", rows.iter().map(|r| r.4).collect()));
    if with_vw {
        studies.push(("volume-weighted angle", volume_weighted.clone()));
        studies.push(("end-face angle", end_face.clone()));
    }
    for (what, values) in &studies {
        for (i, w) in rows.windows(3).enumerate() {
            let sizes = [w[0].1, w[1].1, w[2].1].map(|k| 1.0 / k as f64);
            let v = [values[i], values[i + 1], values[i + 2]];
            let names = format!("{}-{}-{}", w[0].0, w[1].0, w[2].0);
            match observed_order(sizes, v) {
                Ok(o) => println!(
                    "{what}, meshes {names}: differences {:.6e} / {:.6e}, observed order p = {:.3}{}, Richardson \
                     limit {:.6e} (finest {:.2} % from it)",
                    v[1] - v[0],
                    v[2] - v[1],
                    o.order,
                    if o.oscillatory { " (oscillatory)" } else { "" },
                    o.limit,
                    100.0 * o.finest_relative_error
                ),
                Err(e) => println!("{what}, meshes {names}: {e}"),
            }
        }
    }
    if rows.len() == 2 {
        println!("meshes {}-{}: difference {:.6} deg", rows[0].0, rows[1].0, rows[1].3 - rows[0].3);
    }
    Ok(())
}
