//! `anguilla simulate flow`: potential flow about a rigid body (with `--viscous` also the
//! boundary layer and skin friction) as CLI.md fixes it — the body and motion strings, the
//! per-panel `surface.csv`, the per-step `forces.csv`, `summary.json`, the ParaView series
//! `flow.pvd` + `frames/flow_KKKK.vtu` and `forces.svg`. The cases themselves are
//! `models::fluid::run_flow_case`; this file parses, checks and writes.

use super::CliError;
use super::run_dir::{CommonArgs, RunDir, physical_memory_bytes, provenance, run_in, stderr_is_terminal};
use anguilla::models::ModelError;
use anguilla::models::fluid::{
    FlowBody, FlowCase, FlowMotion, FlowRun, force_history_plot, run_flow_case_with, write_time_series_with,
};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `anguilla simulate flow`.
#[derive(Debug, Args)]
pub struct FlowArgs {
    /// The body: sphere:D (diameter D m, centred at the origin, free stream along +x);
    /// spheroid:L:D (prolate, length L along x, diameter D, free stream along −x from the nose
    /// at +x); wing:AR:T (rectangular wing, chord --chord-m along x with the leading edge at
    /// x = 0, span AR·chord along y, symmetric NACA 4-digit section T % thick, free stream
    /// along +x); eel (the baseline robot's body, rigid, nose at +x, free stream along −x).
    #[arg(long, value_name = "BODY")]
    pub body: String,
    /// The motion: steady; alpha:DEG (steady at incidence, wings); heave:H:K
    /// (z = H·chord·sin ωt, K = ω·chord/(2U), wings); pitch:DEG:K (θ = DEG·sin ωt about the quarter chord,
    /// nose up positive, wings); impulsive:DEG (from rest to U at incidence DEG at t = 0,
    /// wings); accelerate:A (constant acceleration A m/s² along the free stream from U, sphere
    /// and spheroid).
    #[arg(long, value_name = "MOTION", default_value = "steady", allow_hyphen_values = true)]
    pub motion: String,
    /// The panel count aimed at (the mesh used is reported): sphere and spheroid ≈ 2n² panels
    /// with n meridional stations; wing n panels per section side and 2n spanwise, 4n² in all
    /// (n raised where a coarser leading edge would fold); eel the paper's 15 × 11 mesh (456
    /// panels) scaled to it.
    #[arg(long, value_name = "N", default_value_t = 400)]
    pub panels: usize,
    /// Free-stream speed U (m/s).
    #[arg(long = "speed-m-s", value_name = "U", default_value_t = 1.0, allow_hyphen_values = true)]
    pub speed_m_s: f64,
    /// Also Thwaites' laminar boundary layer (two stations per panel) and the skin friction:
    /// surface.csv gains theta_m, cf, separated, summary.json's separation one entry per strip
    /// and side (per meridian on the sphere and spheroid).
    #[arg(long)]
    pub viscous: bool,
    /// The wing's chord (m).
    #[arg(long = "chord-m", value_name = "C", default_value_t = 1.0, allow_hyphen_values = true)]
    pub chord_m: f64,
    /// Cycles of heave and pitch (means in summary.json are over the last cycle).
    #[arg(long, value_name = "C", default_value_t = 3)]
    pub cycles: usize,
    /// Steps per cycle of heave and pitch.
    #[arg(long = "steps-per-cycle", value_name = "S", default_value_t = 40)]
    pub steps_per_cycle: usize,
    /// Chords travelled by an impulsive start.
    #[arg(long = "chords-travelled", value_name = "X", default_value_t = 10.0, allow_hyphen_values = true)]
    pub chords_travelled: f64,
    /// Steps per chord travelled of an impulsive start (Δt = chord/(n·U)).
    #[arg(long = "steps-per-chord", value_name = "N", default_value_t = 8)]
    pub steps_per_chord: usize,
    /// Steps of accelerate:A (Δt = L/(8U), L the body's reference length).
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub steps: usize,
    /// Fluid density (kg/m³).
    #[arg(long = "density-kg-m3", value_name = "RHO", default_value_t = 1000.0, allow_hyphen_values = true)]
    pub density_kg_m3: f64,
    /// Kinematic viscosity (m²/s), for --viscous.
    #[arg(long = "viscosity-m2-s", value_name = "NU", default_value_t = 1.0e-6, allow_hyphen_values = true)]
    pub viscosity_m2_s: f64,
    /// Memory budget of the run in MiB (at most the machine's); a mesh and step count whose
    /// estimate exceeds it are refused before anything large is allocated.
    #[arg(long = "max-memory-mib", value_name = "MIB", default_value_t = 4096.0, allow_hyphen_values = true)]
    pub max_memory_mib: f64,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

/// The numbers after `name:` in `text`, exactly `count` of them, each finite.
fn numbers(flag: &str, text: &str, name: &str, form: &str, count: usize) -> Result<Vec<f64>, CliError> {
    let rest = text.strip_prefix(name).and_then(|r| if count == 0 { Some(r) } else { r.strip_prefix(':') });
    let Some(rest) = rest else {
        return Err(CliError::error(format!("{flag}: expected {form}, got '{text}'")));
    };
    let parts: Vec<&str> = if count == 0 { Vec::new() } else { rest.split(':').collect() };
    if parts.len() != count || (count == 0 && !rest.is_empty()) {
        return Err(CliError::error(format!("{flag}: expected {form}, got '{text}'")));
    }
    parts
        .iter()
        .map(|p| match p.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(CliError::error(format!("{flag}: '{p}' in '{text}' is not a finite number (expected {form})"))),
        })
        .collect()
}

/// Parses `--body` (`chord_m` from `--chord-m`).
fn parse_body(text: &str, chord_m: f64) -> Result<FlowBody, CliError> {
    let head = text.split(':').next().unwrap_or("");
    Ok(match head {
        "sphere" => FlowBody::Sphere { diameter_m: numbers("--body", text, "sphere", "sphere:D", 1)?[0] },
        "spheroid" => {
            let v = numbers("--body", text, "spheroid", "spheroid:L:D", 2)?;
            FlowBody::Spheroid { length_m: v[0], diameter_m: v[1] }
        }
        "wing" => {
            let v = numbers("--body", text, "wing", "wing:AR:T", 2)?;
            FlowBody::Wing { aspect_ratio: v[0], thickness_percent: v[1], chord_m }
        }
        "eel" => {
            numbers("--body", text, "eel", "eel", 0)?;
            FlowBody::Eel
        }
        _ => {
            return Err(CliError::error(format!(
                "--body: unknown body '{text}' (expected sphere:D, spheroid:L:D, wing:AR:T or eel)"
            )));
        }
    })
}

/// Parses `--motion`.
fn parse_motion(text: &str) -> Result<FlowMotion, CliError> {
    let head = text.split(':').next().unwrap_or("");
    let m = |name: &str, form: &str, count: usize| numbers("--motion", text, name, form, count);
    Ok(match head {
        "steady" => {
            m("steady", "steady", 0)?;
            FlowMotion::Steady
        }
        "alpha" => FlowMotion::Alpha { deg: m("alpha", "alpha:DEG", 1)?[0] },
        "heave" => {
            let v = m("heave", "heave:H:K", 2)?;
            FlowMotion::Heave { amplitude_chords: v[0], reduced_frequency: v[1] }
        }
        "pitch" => {
            let v = m("pitch", "pitch:DEG:K", 2)?;
            FlowMotion::Pitch { amplitude_deg: v[0], reduced_frequency: v[1] }
        }
        "impulsive" => FlowMotion::Impulsive { deg: m("impulsive", "impulsive:DEG", 1)?[0] },
        "accelerate" => FlowMotion::Accelerate { acceleration_m_s2: m("accelerate", "accelerate:A", 1)?[0] },
        _ => {
            return Err(CliError::error(format!(
                "--motion: unknown motion '{text}' (expected steady, alpha:DEG, heave:H:K, pitch:DEG:K, impulsive:DEG or accelerate:A)"
            )));
        }
    })
}

/// The case the arguments describe, checked (sizes, memory, motion against body).
fn case_of(args: &FlowArgs) -> Result<FlowCase, CliError> {
    if !(args.max_memory_mib.is_finite() && args.max_memory_mib > 0.0) {
        return Err(CliError::error(format!("--max-memory-mib = {}: expected a positive number", args.max_memory_mib)));
    }
    if let Some(physical) = physical_memory_bytes()
        && args.max_memory_mib * 1048576.0 > physical
    {
        return Err(CliError::error(format!(
            "--max-memory-mib = {:?}: more than this machine's {:.0} MiB of memory",
            args.max_memory_mib,
            physical / 1048576.0
        )));
    }
    let case = FlowCase {
        body: parse_body(&args.body, args.chord_m)?,
        motion: parse_motion(&args.motion)?,
        panels: args.panels,
        speed_m_s: args.speed_m_s,
        viscous: args.viscous,
        cycles: args.cycles,
        steps_per_cycle: args.steps_per_cycle,
        chords_travelled: args.chords_travelled,
        steps_per_chord: args.steps_per_chord,
        accelerate_steps: args.steps,
        density_kg_m3: args.density_kg_m3,
        viscosity_m2_s: args.viscosity_m2_s,
        max_memory_bytes: args.max_memory_mib * 1048576.0,
    };
    if args.chord_m != 1.0 && !matches!(case.body, FlowBody::Wing { .. }) {
        return Err(CliError::error(format!("--chord-m: only for wing:AR:T, the body is '{}'", args.body)));
    }
    case.check().map_err(model_error)?;
    Ok(case)
}

fn model_error(e: ModelError) -> CliError {
    CliError::error(match e {
        ModelError::InvalidOption { .. } | ModelError::NonFiniteOutput { .. } => e.to_string(),
        other => format!("simulate flow: {other}"),
    })
}

/// Rows of a CSV, every value checked finite (a non-finite one names the file, column and row).
struct Csv {
    file: &'static str,
    columns: Vec<&'static str>,
    text: String,
    rows: usize,
}

impl Csv {
    fn new(file: &'static str, columns: &[&'static str]) -> Self {
        Csv { file, columns: columns.to_vec(), text: format!("{}\n", columns.join(",")), rows: 0 }
    }
    fn row(&mut self, values: &[f64]) -> Result<(), CliError> {
        debug_assert_eq!(values.len(), self.columns.len());
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(CliError::error(format!(
                "{}: column {} of row {} is {}: not finite, nothing written",
                self.file,
                self.columns[k],
                self.rows + 1,
                values[k]
            )));
        }
        let cells: Vec<String> = values.iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(self.text, "{}", cells.join(","));
        self.rows += 1;
        Ok(())
    }
}

/// A spinner over the run's stages and a bar over the frames, on stderr when it is a
/// terminal; hidden otherwise.
fn progress_bar() -> ProgressBar {
    if !stderr_is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{spinner} simulate flow: {msg} [{elapsed}]").expect("a valid template"),
    );
    bar.enable_steady_tick(Duration::from_millis(120));
    bar
}

/// Runs `anguilla simulate flow`.
///
/// # Errors
/// Exit code 1 for bad input (an unknown or malformed body or motion, a size that is not
/// positive, a motion that does not fit the body, a mesh over the memory budget) or a failed
/// model; the message also goes to `DIR/error.txt`.
pub fn run(args: FlowArgs) -> Result<(), CliError> {
    run_in(&args.out.clone(), |out| flow_in(&args, out))
}

fn flow_in(args: &FlowArgs, out: &mut RunDir) -> Result<(), CliError> {
    args.common.threads()?;
    let case = case_of(args)?;
    let bar = progress_bar();
    let run = run_flow_case_with(&case, &mut |stage| {
        bar.set_message(match stage {
            "mesh" => "panel mesh".to_string(),
            "build" => "building the graph".to_string(),
            "compile" => "compiling".to_string(),
            "march" => "solving (the time march)".to_string(),
            other => other.to_string(),
        })
    })
    .map_err(model_error)?;
    write_results(args, &case, &run, out, &bar)?;
    bar.finish_and_clear();
    Ok(())
}

/// The steps the summary's means run over: the last cycle of a periodic motion, else all.
fn mean_steps(case: &FlowCase, n_steps: usize) -> std::ops::Range<usize> {
    match case.motion {
        FlowMotion::Heave { .. } | FlowMotion::Pitch { .. } => n_steps - case.steps_per_cycle..n_steps,
        _ => 0..n_steps,
    }
}

fn write_results(
    args: &FlowArgs,
    case: &FlowCase,
    run: &FlowRun,
    out: &mut RunDir,
    bar: &ProgressBar,
) -> Result<(), CliError> {
    let n_steps = run.t_s.len();
    let q_area = run.dynamic_pressure_pa * run.reference_area_m2;
    // forces.csv
    let mut forces = Csv::new(
        "forces.csv",
        &["t_s", "fx_n", "fy_n", "fz_n", "drag_n", "lift_n", "cd", "cl", "drag_pressure_n", "drag_friction_n"],
    );
    let total = run.force_n();
    let (mut drags, mut lifts) = (Vec::with_capacity(n_steps), Vec::with_capacity(n_steps));
    for (k, &f) in total.iter().enumerate() {
        let (drag, lift) = run.drag_lift(f);
        let (drag_p, _) = run.drag_lift(run.pressure_force_n[k]);
        let (drag_f, _) = run.drag_lift(run.friction_force_n[k]);
        forces.row(&[run.t_s[k], f[0], f[1], f[2], drag, lift, drag / q_area, lift / q_area, drag_p, drag_f])?;
        drags.push(drag);
        lifts.push(lift);
    }
    // surface.csv
    let t = &run.last_step;
    let mut columns = vec!["x_m", "y_m", "z_m", "nx", "ny", "nz", "area_m2", "cp", "mu", "sigma", "ue_m_s"];
    if run.viscous.is_some() {
        columns.extend(["theta_m", "cf", "separated", "bl_line"]);
    }
    columns.extend(["panel_i", "panel_j"]);
    let mut surface = Csv::new("surface.csv", &columns);
    for p in 0..run.surface.n_panels() {
        let (c, nrm) = (t.centres_m[p], t.normals[p]);
        let mut row = vec![
            c[0],
            c[1],
            c[2],
            nrm[0],
            nrm[1],
            nrm[2],
            t.areas_m2[p],
            t.cp[p],
            t.mu_m2_s[p],
            t.sigma_m_s[p],
            t.ue_m_s[p],
        ];
        if let Some(v) = &run.viscous {
            row.extend([
                v.theta_m[p],
                v.cf[p],
                if v.separated[p] { 1.0 } else { 0.0 },
                v.line[p].map_or(-1.0, |l| l as f64),
            ]);
        }
        let (i, j) = run.surface.grid_index(p);
        row.extend([i as f64, j as f64]);
        surface.row(&row)?;
    }
    // summary.json
    let range = mean_steps(case, n_steps);
    let mean = |v: &[f64]| v[range.clone()].iter().sum::<f64>() / range.len() as f64;
    let (drag_mean, lift_mean) = (mean(&drags), mean(&lifts));
    let volume = run.surface.reference_volume_m3();
    let added_mass_coefficient = match (run.added_mass_kg, volume) {
        (Some(m), Some(v)) => Some(m / (case.density_kg_m3 * v)),
        _ => None,
    };
    for (name, v) in [("drag_mean_n", drag_mean), ("lift_mean_n", lift_mean)]
        .into_iter()
        .chain(run.added_mass_kg.map(|m| ("added_mass_kg", m)))
    {
        if !v.is_finite() {
            return Err(CliError::error(format!("summary.json: {name} is {v}: not finite, nothing written")));
        }
    }
    let summary = json!({
        "body": args.body,
        "motion": args.motion,
        "panels": run.surface.n_panels(),
        "steps": n_steps,
        "speed_m_s": case.speed_m_s,
        "reference_area_m2": run.reference_area_m2,
        "reference_length_m": run.reference_length_m,
        "drag_mean_n": drag_mean,
        "lift_mean_n": lift_mean,
        "cd_mean": drag_mean / q_area,
        "cl_mean": lift_mean / q_area,
        "added_mass_kg": run.added_mass_kg,
        "separation": run.viscous.as_ref().map(|v| &v.separation),
        "t_solve_s": run.t_solve_s,
        "panels_requested": case.panels,
        "mesh": run.mesh,
        "nodes": run.surface.n_nodes(),
        "dt_s": run.dt_s,
        "mean_over_steps": [range.start, range.end],
        "free_stream_direction": run.free_stream_direction,
        "lift_direction": run.lift_direction,
        "density_kg_m3": case.density_kg_m3,
        "viscosity_m2_s": case.viscosity_m2_s,
        "viscous": case.viscous,
        "volume_m3": volume,
        "added_mass_coefficient": added_mass_coefficient,
        "friction_drag_mean_n": mean(&run.friction_force_n.iter().map(|f| run.drag_lift(*f).0).collect::<Vec<_>>()),
        "provenance": provenance(0),
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError::error(format!("summary.json: {e}")))?;
    // forces.svg
    let side: Vec<f64> = total.iter().map(|f| f[1]).collect();
    let series =
        [("drag (N)", drags.as_slice()), ("lift (N)", lifts.as_slice()), ("side force fy (N)", side.as_slice())];
    let plot =
        force_history_plot(&format!("simulate flow: {} in {}", args.body, args.motion), &run.t_s, &series, "force (N)")
            .map_err(model_error)?;
    // The ParaView series goes into the staging directory as frames/ and flow.pvd.
    let staged_pvd = out.staged_path("flow.pvd")?;
    out.staged_path("frames")?;
    let staging = staged_pvd.parent().expect("a staged file has a directory").to_path_buf();
    bar.set_message("writing frames");
    bar.set_length(run.frames.len() as u64);
    if stderr_is_terminal() {
        bar.set_style(
            ProgressStyle::with_template("simulate flow: writing frames {bar:30} {pos}/{len} [{elapsed}]")
                .expect("a valid template"),
        );
    }
    write_time_series_with(&staging, "flow", &run.surface, &run.frames, &mut |k| bar.set_position(k as u64 + 1))
        .map_err(model_error)?;
    out.write("forces.csv", forces.text)?;
    out.write("surface.csv", surface.text)?;
    out.write("summary.json", format!("{text}\n"))?;
    out.write("forces.svg", plot.to_svg())?;
    // An earlier run's frames/ is replaced as a whole (a longer run's frames would linger).
    let old_frames = out.path().join("frames");
    if old_frames.is_dir() {
        std::fs::remove_dir_all(&old_frames)
            .map_err(|e| CliError::error(format!("{}: cannot replace: {e}", old_frames.display())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_and_motion_strings_parse_or_name_the_flag() {
        assert_eq!(parse_body("sphere:2", 1.0).unwrap(), FlowBody::Sphere { diameter_m: 2.0 });
        assert_eq!(
            parse_body("wing:6:12", 0.5).unwrap(),
            FlowBody::Wing { aspect_ratio: 6.0, thickness_percent: 12.0, chord_m: 0.5 }
        );
        assert_eq!(parse_body("eel", 1.0).unwrap(), FlowBody::Eel);
        assert_eq!(
            parse_motion("heave:0.1:0.5").unwrap(),
            FlowMotion::Heave { amplitude_chords: 0.1, reduced_frequency: 0.5 }
        );
        assert_eq!(parse_motion("alpha:-4").unwrap(), FlowMotion::Alpha { deg: -4.0 });
        for bad in [
            "cube:1",
            "sphere",
            "sphere:",
            "sphere:1:2",
            "sphere:x",
            "eel:3",
            "spheroid:6",
            "sphere:nan",
            "wing:inf:12",
        ] {
            let e = parse_body(bad, 1.0).unwrap_err();
            assert!(e.message.starts_with("--body: "), "{bad}: {}", e.message);
        }
        for bad in ["wobble", "alpha", "heave:0.1", "pitch:a:b", "steady:1", "accelerate:"] {
            let e = parse_motion(bad).unwrap_err();
            assert!(e.message.starts_with("--motion: "), "{bad}: {}", e.message);
        }
    }
}
