//! `anguilla geometry`: evaluates the eel geometry for a design (height, four width deltas) and
//! writes `geometry.json`, `module.vtu`, `body_panels.vtu` and `cross_sections.svg` (CLI.md).

use super::CliError;
use super::run_dir::{CommonArgs, RunDir, log_line, physical_memory_bytes, provenance, run_in};
use anguilla::models::geometry::{GeometryRun, run_geometry};
use anguilla::models::io::write_vtu;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `anguilla geometry`.
#[derive(Debug, Args)]
pub struct GeometryArgs {
    /// Output directory (created if missing). On error it is left as it was, plus error.txt.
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
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

fn parse_deltas(text: &str) -> Result<[f64; 4], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().map_err(|_| format!("'{}' is not a number", s.trim())))
        .collect::<Result<_, _>>()?;
    values.try_into().map_err(|v: Vec<f64>| format!("expected 4 comma-separated values, got {}", v.len()))
}

/// Runs the command.
///
/// # Errors
/// Bad design values, a refinement over the memory budget, failed solves or unwritable files,
/// as exit code 1; `--out` is left as it was, plus `error.txt` holding the message.
pub fn run(args: GeometryArgs) -> Result<(), CliError> {
    let start = Instant::now();
    run_in(&args.out, |out| {
        args.common.threads()?;
        let run = produce(&args, out).map_err(CliError::error)?;
        log_line(&format!(
            "geometry: {} FEM nodes ({} unknowns, level {}), {} panels; wrote {} in {:.2} s",
            run.summary.n_fem_nodes,
            run.summary.n_fem_dofs,
            run.summary.refine,
            run.summary.n_panels,
            args.out.display(),
            start.elapsed().as_secs_f64()
        ));
        Ok(())
    })
}

fn produce(args: &GeometryArgs, out: &mut RunDir) -> Result<GeometryRun, String> {
    if !(args.max_memory_mib.is_finite() && args.max_memory_mib > 0.0) {
        return Err(format!("--max-memory-mib = {}: expected a positive number", args.max_memory_mib));
    }
    // A budget beyond the machine would let a huge --refine through to the allocator.
    if let Some(physical) = physical_memory_bytes()
        && args.max_memory_mib * 1048576.0 > physical
    {
        return Err(format!(
            "--max-memory-mib = {:?}: more than this machine's {:.0} MiB of memory",
            args.max_memory_mib,
            physical / 1048576.0
        ));
    }
    let run = run_geometry(
        args.height_m,
        args.width_deltas_m.unwrap_or([0.0; 4]),
        args.refine,
        args.max_memory_mib * 1048576.0,
    )
    .map_err(|e| e.to_string())?;
    write_outputs(out, &run)?;
    Ok(run)
}

fn write_outputs(out: &mut RunDir, run: &GeometryRun) -> Result<(), String> {
    let io = |e: anguilla::models::io::IoError| e.to_string();
    write_vtu(&out.staged_path("module.vtu").map_err(|e| e.message)?, &run.module_grid).map_err(io)?;
    write_vtu(&out.staged_path("body_panels.vtu").map_err(|e| e.message)?, &run.panel_grid).map_err(io)?;
    run.cross_sections.write(&out.staged_path("cross_sections.svg").map_err(|e| e.message)?).map_err(io)?;
    let mut json = serde_json::to_value(&run.summary).map_err(|e| e.to_string())?;
    json["frames"] = serde_json::json!({
        "module.vtu": "module (as solved, and as simulate bending's peak.vtu)",
        "body_panels.vtu": "body",
    });
    json["provenance"] = provenance(0);
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    out.write("geometry.json", format!("{text}\n")).map_err(|e| e.message)
}
