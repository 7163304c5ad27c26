//! `anguilla geometry`: evaluates the eel geometry for a design (height, four width deltas) and
//! writes `geometry.json`, `module.vtu`, `body_panels.vtu` and `cross_sections.svg` (CLI.md).

use super::CliError;
use anguilla::models::geometry::{GeometryRun, run_geometry};
use anguilla::models::io::{write_atomic, write_vtu};
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `anguilla geometry`.
#[derive(Debug, Args)]
pub struct GeometryArgs {
    /// Output directory (created if missing). On error it holds only error.txt.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Target mid-section height H* in metres, 0.6·H₀ ≤ H ≤ 2.0·H₀ (H₀ = 0.0667 m measured on
    /// the baseline body) [default: H₀].
    #[arg(long = "height-m", value_name = "H", allow_hyphen_values = true)]
    pub height_m: Option<f64>,
    /// The paper's width variables d1,d2,d3,d4 in metres: translations of the outer FFD width
    /// sections (d1 the top/bottom rows, d4 mid-height, mirrored to 7 rows), each within
    /// −0.4·w₀/2 ≤ dᵢ ≤ w₀/2 (w₀ = 0.0402 m) [default: 0,0,0,0].
    #[arg(long = "width-deltas-m", value_name = "D1,D2,D3,D4", allow_hyphen_values = true, value_parser = parse_deltas)]
    pub width_deltas_m: Option<[f64; 4]>,
    /// FEM mesh refinement level: 0 coarsest, each level halving every element edge (1: ~8.4k
    /// nodes, 2.5e4 unknowns; 2: ~6e4 nodes, 1.8e5 unknowns); geometry.json lists every level.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub refine: u32,
    /// Memory budget for the FEM mesh and its geometry, in MiB; a level whose estimate exceeds
    /// it is refused before anything is allocated.
    #[arg(long = "max-memory-mib", value_name = "MIB", default_value_t = 2048.0)]
    pub max_memory_mib: f64,
}

fn parse_deltas(text: &str) -> Result<[f64; 4], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().map_err(|_| format!("'{}' is not a number", s.trim())))
        .collect::<Result<_, _>>()?;
    values.try_into().map_err(|v: Vec<f64>| format!("expected 4 comma-separated values, got {}", v.len()))
}

/// The files this command writes into `--out`.
const OUTPUTS: [&str; 4] = ["geometry.json", "module.vtu", "body_panels.vtu", "cross_sections.svg"];

/// Runs the command.
///
/// # Errors
/// Bad design values, a refinement over the memory budget, failed solves or unwritable files,
/// as exit code 1 with `DIR/error.txt` holding the message.
pub fn run(args: GeometryArgs) -> Result<(), CliError> {
    let start = Instant::now();
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CliError::error(format!("--out {}: cannot create the directory: {e}", args.out.display())))?;
    match produce(&args) {
        Ok(run) => {
            let _ = std::fs::remove_file(args.out.join("error.txt"));
            eprintln!(
                "geometry: {} FEM nodes ({} unknowns, level {}), {} panels; wrote {} in {:.2} s",
                run.summary.n_fem_nodes,
                run.summary.n_fem_dofs,
                run.summary.refine,
                run.summary.n_panels,
                args.out.display(),
                start.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Err(message) => {
            for f in OUTPUTS {
                let _ = std::fs::remove_file(args.out.join(f));
            }
            let _ = write_atomic(&args.out.join("error.txt"), format!("{message}\n").as_bytes());
            Err(CliError::error(message))
        }
    }
}

fn produce(args: &GeometryArgs) -> Result<GeometryRun, String> {
    if !(args.max_memory_mib.is_finite() && args.max_memory_mib > 0.0) {
        return Err(format!("--max-memory-mib = {}: expected a positive number", args.max_memory_mib));
    }
    let run = run_geometry(
        args.height_m,
        args.width_deltas_m.unwrap_or([0.0; 4]),
        args.refine,
        args.max_memory_mib * 1048576.0,
    )
    .map_err(|e| e.to_string())?;
    write_outputs(&args.out, &run).map_err(|e| e.to_string())?;
    Ok(run)
}

fn write_outputs(dir: &Path, run: &GeometryRun) -> Result<(), anguilla::models::io::IoError> {
    write_vtu(&dir.join("module.vtu"), &run.module_grid)?;
    write_vtu(&dir.join("body_panels.vtu"), &run.panel_grid)?;
    run.cross_sections.write(&dir.join("cross_sections.svg"))?;
    let mut json = serde_json::to_value(&run.summary).expect("the summary serializes");
    let command: Vec<String> = std::env::args().collect();
    json["provenance"] = serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "command": command.join(" "),
        "seed": 0,
    });
    let text = serde_json::to_string_pretty(&json).expect("a JSON value prints");
    write_atomic(&dir.join("geometry.json"), format!("{text}\n").as_bytes())
}
