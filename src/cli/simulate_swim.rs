//! `anguilla simulate swim … --out DIR`: the robot swimming along +x for one design and
//! control (CLI.md): the dynamic geometry from the module's deformation at the peak pressure,
//! the unsteady panel method with its boundary layer, forces per step, the energy cost, a
//! ParaView time series and the force history.

use super::run_dir::{CommonArgs, RunDir, log_line, provenance, run_in};
use super::swim_output::{evaluate_swim, write_swim_files};
use super::swim_settings::SwimSettingsArgs;
use super::{CliError, print_line};
use anguilla::models::eel::{ModuleDesign, SwimPoint};
use anguilla::models::geometry::{Design, EelGeometry};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `anguilla simulate swim`.
#[derive(Debug, Args)]
pub struct SwimArgs {
    /// The body's motion: fem (the dynamic geometry from the module's deformation at the peak
    /// pressure; the only kinematics of this implementation).
    #[arg(long, default_value = "fem")]
    pub kinematics: String,
    /// Swimming speed (m/s) [default: 0.66 body lengths per second, 0.2974 m/s].
    #[arg(long, allow_hyphen_values = true)]
    pub speed_m_s: Option<f64>,
    /// Actuation frequency (Hz).
    #[arg(long, default_value_t = 0.7, allow_hyphen_values = true)]
    pub frequency_hz: f64,
    /// Peak pump pressure (kPa).
    #[arg(long, default_value_t = 25.0, allow_hyphen_values = true)]
    pub pressure_kpa: f64,
    /// Target mid-section height H* (m) [default: the baseline's measured height].
    #[arg(long, allow_hyphen_values = true)]
    pub height_m: Option<f64>,
    /// Width deltas d1,d2,d3,d4 (m).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,0,0,0")]
    pub width_deltas_m: Vec<f64>,
    /// Actuation cycles from rest (this implementation runs one).
    #[arg(long, default_value_t = 1)]
    pub cycles: usize,
    /// The swimming body (shared with codesign).
    #[command(flatten)]
    pub swim: SwimSettingsArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Runs the command.
///
/// # Errors
/// Bad input or a failed model (exit 1), leaving `--out` as it was plus `error.txt`.
pub fn run(args: SwimArgs) -> Result<(), CliError> {
    run_in(&args.out, |out| execute(&args, out))
}

fn execute(args: &SwimArgs, out: &mut RunDir) -> Result<(), CliError> {
    args.common.threads()?;
    if args.kinematics != "fem" {
        return Err(CliError::error(format!(
            "--kinematics: '{}' is not available (expected fem; B5's travelling wave runs as `anguilla bench B5`)",
            args.kinematics
        )));
    }
    if args.cycles != 1 {
        return Err(CliError::error(format!(
            "--cycles: {} cycles are not available (one cycle from rest)",
            args.cycles
        )));
    }
    let setup = args.swim.setup()?;
    let geo = EelGeometry::baseline().map_err(|e| CliError::error(format!("simulate swim: {e}")))?;
    let width_deltas_m: [f64; 4] = args.width_deltas_m.as_slice().try_into().map_err(|_| {
        CliError::error(format!(
            "--width-deltas-m: expected four values D1,D2,D3,D4, got {}",
            args.width_deltas_m.len()
        ))
    })?;
    let height_m = match args.height_m {
        Some(h) => h,
        None => ModuleDesign::baseline_design().map_err(|e| CliError::error(e.to_string()))?.height_m,
    };
    let design = Design { height_m, width_deltas_m };
    geo.check_design(&design).map_err(|e| CliError::error(e.to_string()))?;
    let speed_m_s = args.speed_m_s.unwrap_or(anguilla::models::eel::BODY_LENGTHS_PER_SECOND * geo.baseline.length_m);
    if !(speed_m_s > 0.0 && speed_m_s <= 5.0) {
        return Err(CliError::error(format!("--speed-m-s: {speed_m_s} m/s is not a swimming speed (0 < U ≤ 5)")));
    }
    if !(args.frequency_hz > 0.0 && args.frequency_hz <= 20.0) {
        return Err(CliError::error(format!("--frequency-hz: {} Hz is outside (0, 20]", args.frequency_hz)));
    }
    if !(args.pressure_kpa.is_finite() && args.pressure_kpa >= 0.0) {
        return Err(CliError::error(format!("--pressure-kpa: {} kPa must be finite and ≥ 0", args.pressure_kpa)));
    }
    let point = SwimPoint { design, pressure_pa: args.pressure_kpa * 1e3, frequency_hz: args.frequency_hz, speed_m_s };
    let started = Instant::now();
    log_line(&format!(
        "simulate swim: module level {}, {} element, {} steps at {speed_m_s} m/s, {} Hz, {} kPa",
        setup.level, setup.element, setup.dynamic.steps_per_cycle, args.frequency_hz, args.pressure_kpa
    ));
    let r = evaluate_swim(&setup, &point).map_err(|e| CliError::error(format!("simulate swim: {}", e.message)))?;
    let t_s = started.elapsed().as_secs_f64();
    let summary = json!({
        "speed_m_s": speed_m_s,
        "frequency_hz": args.frequency_hz,
        "pressure_kpa": args.pressure_kpa,
        "net_force_mean_n": r.net_force_mean_n,
        "thrust_pressure_mean_n": r.thrust_pressure_mean_n,
        "drag_friction_mean_n": r.drag_friction_mean_n,
        "work_j": r.work_j,
        "cost_of_transport_j_per_m": r.cost_of_transport_j_per_m,
        "panels": r.panels,
        "steps": r.steps,
        "inviscid_scale": setup.fluid.inviscid_scale,
        "friction_scale": setup.fluid.friction_scale,
        "height_m": height_m,
        "width_deltas_m": width_deltas_m,
        "settings": args.swim.to_json(&setup),
        "t_solve_s": t_s,
        "provenance": provenance(0),
    });
    write_swim_files(out, &point, &r)?;
    let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError::error(format!("summary.json: {e}")))?;
    out.write("summary.json", format!("{text}\n"))?;
    out.commit()?;
    log_line(&format!(
        "simulate swim: net force {:+.4e} N, CoT {:.4} J/m, {t_s:.1} s",
        r.net_force_mean_n, r.cost_of_transport_j_per_m
    ));
    print_line(&summary.to_string())
}
