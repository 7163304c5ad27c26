//! Stability of the module's equilibria: loads the baseline push–pull module step by step and,
//! at each requested pressure, finds the tangent's eigenvalues nearest zero (subspace inverse
//! iteration with the `LBLᵀ` factor, Rayleigh–Ritz on the symmetric part) and describes their
//! modes: where they live, and how rough they are against the displacement field itself.
//!
//! Roughness is the mode-weighted share of each cell's nodal vector that no affine field
//! `a + B X` over the cell reproduces (least squares over its 8 nodes). A smooth field on this
//! mesh has a small share; an hourglass (checkerboard) mode of the element has a share near 1.
//!
//! ```sh
//! cargo run --release --example module_tangent_modes -- 1 nh 1 10,20,25,27  # level, law (nh|gent), contact (0/1), pressures kPa
//! cargo run --release --example module_tangent_modes -- 2 nh 1 1:18:1,18.5,19,19.5,20 18.5  # analyse from 18.5 kPa on
//! cargo run --release --example module_tangent_modes -- 2 nh 1 18 0 out/checkpoint.json  # from a checkpoint
//! ```
//! Pressures are a comma-separated list of values or `start:stop:step` ranges; the optional fifth
//! argument skips the analysis (but not the load step) below that pressure, so a fine load path
//! costs only its Newton solves. The optional sixth is a `simulate bending --checkpoint` file of
//! the same module (baseline design and materials): the load path starts from its state and
//! pressure instead of from zero. With a seventh, an amplitude in mm, and a negative eigenvalue
//! at the checkpoint's pressure, it writes `target/perturbed_<kPa>.json`: the checkpoint moved
//! along the mode of the most negative eigenvalue by that amplitude (largest nodal value), from
//! which `simulate bending --resume` continues on the branch the unstable state buckles onto.
//! Writes `target/tangent_mode_<kPa>.vtu` (the lowest mode as a displacement field, scaled to
//! 2 mm) for each pressure.

use anguilla::graph::{LinearKind, LinearSolver, Program, SparsityPattern};
use anguilla::models::eel::{BendingCheckpoint, ModuleDesign, ModuleOptions, baseline_parameters, module_design_graph};
use anguilla::models::geometry::CellTag;
use anguilla::models::structure::{
    ElementKind, Material, STRUCTURE_LABEL, SolveOptions, StepOptions, solution_vtu, step_to,
};
use anguilla::solvers::FaerLinearSolver;
use nalgebra::{DMatrix, SymmetricEigen};

const N_MODES: usize = 4;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let level: usize = args.first().map_or(Ok(1), |a| a.parse())?;
    let law = args.get(1).map_or("nh", String::as_str);
    let contact = args.get(2).is_some_and(|a| a != "0");
    let pressures = parse_pressures_kpa(args.get(3).map_or("10,20,25", String::as_str))?;
    let analyse_from_pa = args.get(4).map_or(Ok(0.0), |a| a.parse::<f64>().map(|v| v * 1e3))?;
    let started = std::time::Instant::now();
    let mut params = baseline_parameters();
    let soft = match law {
        "nh" => Material::NEO_HOOKEAN,
        "gent" => {
            let (m, p) = Material::from_params("gent", &[("E", 0.22e6), ("nu", 0.499), ("Jm", 10.0)])?;
            params[0] = p;
            m
        }
        other => return Err(format!("law {other:?}: expected nh or gent").into()),
    };
    let design = ModuleDesign::baseline_design()?;
    let md = ModuleDesign::with_options(
        level,
        ElementKind::Hex8MeanDilatation,
        [soft, Material::NEO_HOOKEAN],
        &design,
        &ModuleOptions { push_pull: true, contact, divisions: None },
    )?;
    let mut dg = module_design_graph(&md, &params, 0.0, &SolveOptions::default())?;
    let sg = &mut dg.structure;
    let mut prog = Program::compile(&sg.graph, &[sg.u, sg.x])?;
    let asm = md.asm.clone();
    let n = asm.n_free();
    let (row_starts, cols) = asm.tangent_pattern();
    let entries: Vec<(usize, usize)> =
        (0..n).flat_map(|r| cols[row_starts[r]..row_starts[r + 1]].iter().map(move |&c| (r, c))).collect();
    let pattern = SparsityPattern::from_entries(n, n, &entries);
    // CSC position of each CSR entry, to hand the symmetric part to the factorization.
    let csc_pos: Vec<usize> = entries.iter().map(|&(r, c)| pattern.position(r, c).expect("stored")).collect();
    let solver = FaerLinearSolver::new(LinearKind::SparseLblt);
    let mut factor = solver.analyze(&pattern)?;
    println!("level {level}, {law}, contact {contact}: {n} unknowns, {} cells", asm.problem().mesh.n_cells());
    let mut at = 0.0;
    if let Some(path) = args.get(5) {
        let saved = BendingCheckpoint::read(std::path::Path::new(path))?;
        if (saved.refine, saved.contact) != (level, contact) {
            return Err(
                format!("{path}: level {} contact {}, not {level} {contact}", saved.refine, saved.contact).into()
            );
        }
        prog.set_warm_start(STRUCTURE_LABEL, &saved.u)?;
        at = saved.pressure_pa;
        println!("resumed from {path} at {:.4} kPa", at / 1e3);
    }
    for &target in &pressures {
        let reached = match step_to(&mut prog, sg.pressure, at, target, &StepOptions::default()) {
            Ok(_) => target,
            Err(anguilla::models::structure::StructureError::LoadNotCarried { reached_pa, .. }) => {
                println!("load not carried beyond {:.3} kPa; analysing the last converged state", reached_pa / 1e3);
                reached_pa
            }
            Err(e) => return Err(e.to_string().into()),
        };
        println!("reached {:.4} kPa at {:.0} s", reached / 1e3, started.elapsed().as_secs_f64());
        if reached < analyse_from_pa && reached == target {
            at = reached;
            continue;
        }
        let u = prog.get(sg.u)?.to_vec();
        let x = prog.get(sg.x)?.to_vec();
        let param_values: Vec<Vec<f64>> =
            sg.params.iter().map(|&p| prog.get(p).map(|a| a.to_vec())).collect::<Result<_, _>>()?;
        let param_refs: Vec<&[f64]> = param_values.iter().map(Vec::as_slice).collect();
        let k = asm.tangent_values(&u, &x, reached, &param_refs)?;
        let mut sym = vec![0.0; pattern.nnz()];
        for (e, &(r, c)) in entries.iter().enumerate() {
            sym[csc_pos[e]] += 0.5 * k[e];
            sym[pattern.position(c, r).expect("symmetric pattern")] += 0.5 * k[e];
        }
        factor.factor(&sym)?;
        let spmv = |v: &[f64], out: &mut [f64]| {
            out.iter_mut().for_each(|o| *o = 0.0);
            for r in 0..n {
                for e in row_starts[r]..row_starts[r + 1] {
                    out[r] += 0.5 * k[e] * v[cols[e]];
                    out[cols[e]] += 0.5 * k[e] * v[r];
                }
            }
        };
        // Subspace inverse iteration from a seeded start; Rayleigh–Ritz each sweep.
        let mut basis: Vec<Vec<f64>> = (0..N_MODES)
            .map(|m| (0..n).map(|i| (((i * 7919 + m * 104_729) % 1000) as f64 / 1000.0) - 0.5).collect())
            .collect();
        let mut values = [0.0; N_MODES];
        let mut residuals = [0.0; N_MODES];
        for _sweep in 0..30 {
            for v in basis.iter_mut() {
                factor.solve_in_place(v)?;
            }
            orthonormalize(&mut basis);
            let mut kb = vec![vec![0.0; n]; N_MODES];
            for (v, out) in basis.iter().zip(kb.iter_mut()) {
                spmv(v, out);
            }
            let h = DMatrix::from_fn(N_MODES, N_MODES, |i, j| dot(&basis[i], &kb[j]));
            let eig = SymmetricEigen::new((&h + h.transpose()) * 0.5);
            let mut order: Vec<usize> = (0..N_MODES).collect();
            order.sort_by(|&a, &b| eig.eigenvalues[a].abs().total_cmp(&eig.eigenvalues[b].abs()));
            // Ritz vectors (and their products with K), nearest zero first.
            let rotate = |vectors: &[Vec<f64>]| -> Vec<Vec<f64>> {
                order
                    .iter()
                    .map(|&m| {
                        (0..n).map(|i| (0..N_MODES).map(|j| vectors[j][i] * eig.eigenvectors[(j, m)]).sum()).collect()
                    })
                    .collect()
            };
            let rotated = rotate(&basis);
            let krot = rotate(&kb);
            for (m, &o) in order.iter().enumerate() {
                values[m] = eig.eigenvalues[o];
                residuals[m] = (0..n).map(|i| (krot[m][i] - values[m] * rotated[m][i]).powi(2)).sum::<f64>().sqrt();
            }
            basis = rotated;
        }
        let norm_k = k.iter().map(|v| v.abs()).fold(0.0, f64::max);
        println!("\nP {:.3} kPa  (max |K_ij| {:.3e} N/m)", reached / 1e3, norm_k);
        let rough_u = roughness(&asm, &u);
        println!("  displacement field: roughness {:.3}", rough_u.0);
        for m in 0..N_MODES {
            let (rough, peak_cell, share) = roughness(&asm, &basis[m]);
            let c = asm.problem().mesh.cell(peak_cell);
            let cen: [f64; 3] = std::array::from_fn(|i| {
                c.iter().map(|&v| asm.problem().mesh.nodes_m[v as usize][i]).sum::<f64>() / c.len() as f64 * 1e3
            });
            let region = region_name(&md, peak_cell);
            println!(
                "  mode {m}: eigenvalue {:+.4e} N/m (residual {:.1e}), roughness {:.3}; largest in cell {peak_cell} ({region}) at ({:.2}, {:.2}, {:.2}) mm, {:.1} % of the mode in its 20 largest cells",
                values[m],
                residuals[m],
                rough,
                cen[0],
                cen[1],
                cen[2],
                100.0 * share
            );
        }
        if let (Some(path), Some(mm)) = (args.get(5), args.get(6)) {
            let lowest = (0..N_MODES).min_by(|&a, &b| values[a].total_cmp(&values[b])).expect("modes");
            if values[lowest] < 0.0 {
                let mut saved = BendingCheckpoint::read(std::path::Path::new(path))?;
                if saved.pressure_pa != reached {
                    return Err(format!("{path}: perturbing needs the analysis at its pressure").into());
                }
                let scale = mm.parse::<f64>()? * 1e-3 / basis[lowest].iter().map(|v| v.abs()).fold(0.0, f64::max);
                saved.u.iter_mut().zip(&basis[lowest]).for_each(|(u, m)| *u += scale * m);
                let out = format!("target/perturbed_{:.0}.json", reached / 1e3);
                saved.write(std::path::Path::new(&out))?;
                println!("  state moved {mm} mm along mode {lowest} ({:+.4e} N/m) written to {out}", values[lowest]);
            }
        }
        let scale = 2e-3 / basis[0].iter().map(|v| v.abs()).fold(0.0, f64::max);
        let mode: Vec<f64> = basis[0].iter().map(|v| v * scale).collect();
        let path = format!("target/tangent_mode_{:.0}.vtu", reached / 1e3);
        std::fs::write(&path, solution_vtu(&asm, &mode)?)?;
        println!("  lowest mode written to {path}");
        at = reached;
        if reached < target {
            break;
        }
    }
    Ok(())
}

/// `"1:3:1,3.5"` → [1, 2, 3, 3.5] kPa, in Pa.
fn parse_pressures_kpa(list: &str) -> Result<Vec<f64>, Box<dyn std::error::Error>> {
    let mut out = Vec::new();
    for item in list.split(',') {
        let parts: Vec<f64> = item.split(':').map(str::parse).collect::<Result<_, _>>()?;
        match parts[..] {
            [p] => out.push(p * 1e3),
            [start, stop, step] if step > 0.0 => {
                let count = ((stop - start) / step + 1e-9).floor() as usize;
                out.extend((0..=count).map(|i| (start + i as f64 * step) * 1e3));
            }
            _ => return Err(format!("pressure item {item:?}: expected a value or start:stop:step").into()),
        }
    }
    Ok(out)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn orthonormalize(basis: &mut [Vec<f64>]) {
    for m in 0..basis.len() {
        for j in 0..m {
            let d = dot(&basis[m], &basis[j]);
            let (head, tail) = basis.split_at_mut(m);
            tail[0].iter_mut().zip(&head[j]).for_each(|(v, w)| *v -= d * w);
        }
        let norm = dot(&basis[m], &basis[m]).sqrt();
        basis[m].iter_mut().for_each(|v| *v /= norm);
    }
}

fn region_name(md: &ModuleDesign, cell: usize) -> &'static str {
    let hex = &md.module.mesh;
    if cell >= hex.n_cells() {
        return "contact fill";
    }
    match hex.cell_tags[cell] {
        CellTag::Soft => "soft",
        CellTag::Septum => "septum",
        CellTag::EndWall => "end wall",
    }
}

/// Mode-weighted non-affine share of a nodal field over the cells, the cell where the field is
/// largest, and the share of `Σ‖φ_c‖²` in the 20 largest cells.
fn roughness(asm: &anguilla::models::structure::Assembly, u_free: &[f64]) -> (f64, usize, f64) {
    let mesh = &asm.problem().mesh;
    let mut full = vec![0.0; 3 * asm.n_nodes()];
    asm.expand(u_free, &mut full);
    let mut total = 0.0;
    let mut non_affine = 0.0;
    let mut per_cell: Vec<(f64, usize)> = Vec::with_capacity(mesh.n_cells());
    for c in 0..mesh.n_cells() {
        let nodes = mesh.cell(c);
        let centre: [f64; 3] = std::array::from_fn(|i| {
            nodes.iter().map(|&v| mesh.nodes_m[v as usize][i]).sum::<f64>() / nodes.len() as f64
        });
        // Least squares of each component on [1, X − X̄].
        let a = DMatrix::from_fn(nodes.len(), 4, |r, j| {
            if j == 0 { 1.0 } else { mesh.nodes_m[nodes[r] as usize][j - 1] - centre[j - 1] }
        });
        let svd = a.clone().svd(true, true);
        let mut cell_total = 0.0;
        let mut cell_rest = 0.0;
        for i in 0..3 {
            let b = nalgebra::DVector::from_fn(nodes.len(), |r, _| full[3 * nodes[r] as usize + i]);
            let coef = svd.solve(&b, 1e-12).expect("solvable");
            let rest = &b - &a * coef;
            cell_total += b.norm_squared();
            cell_rest += rest.norm_squared();
        }
        total += cell_total;
        non_affine += cell_rest;
        per_cell.push((cell_total, c));
    }
    per_cell.sort_by(|a, b| b.0.total_cmp(&a.0));
    let top: f64 = per_cell.iter().take(20).map(|p| p.0).sum();
    (non_affine / total, per_cell[0].1, top / total)
}
