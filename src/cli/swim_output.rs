//! One swimming-body evaluation and the files that show it (CLI.md `simulate swim`, and the
//! optimized design's swim of `codesign`): forces per step, the energy cost, a ParaView time
//! series of the body (Cp, μ, pressure and the surface velocity per panel, with the wake sheet
//! shed so far) and the force history, through the fluid's writers (`fluid::output`).

use super::CliError;
use super::run_dir::RunDir;
use anguilla::models::eel::{SwimGraph, SwimPoint, SwimSetup};
use anguilla::models::fluid::{
    FlowFrame, Surface, force_history_plot, frame_variables, unsteady_frames, write_time_series,
};

/// What one evaluation of the swimming body gives.
#[derive(Clone, Debug)]
pub struct SwimResult {
    /// Cycle-mean net force along +x (N, positive propulsive).
    pub net_force_mean_n: f64,
    /// Cycle-mean pressure force along +x, without its multiplier (N).
    pub thrust_pressure_mean_n: f64,
    /// Cycle-mean friction drag, without its multiplier (N, positive against the motion).
    pub drag_friction_mean_n: f64,
    /// The module's applied work at the peak pressure (J).
    pub work_j: f64,
    /// `W·f/U` (J/m).
    pub cost_of_transport_j_per_m: f64,
    /// Live panels.
    pub panels: usize,
    /// Solver steps.
    pub steps: usize,
    /// Per step: mid-step time (s), total force `[3]`, pressure force along x, friction force
    /// along x (N).
    pub forces: Vec<(f64, [f64; 3], f64, f64)>,
    /// The panel surface the frames are drawn on.
    pub surface: Surface,
    /// One frame per step (Cp, μ, pressure, surface velocity, the wake sheet shed so far).
    pub frames: Vec<FlowFrame>,
}

/// Evaluates the swimming body at `point`.
///
/// # Errors
/// A model that cannot be built or evaluated (a pressure the module cannot carry, naming it).
pub fn evaluate_swim(setup: &SwimSetup, point: &SwimPoint) -> Result<SwimResult, CliError> {
    let sg = SwimGraph::new(setup, point).map_err(|e| CliError::error(e.to_string()))?;
    let f = &sg.fluid;
    let mut outs = vec![
        f.net_force_n,
        f.thrust_pressure_n,
        f.friction_x_n,
        sg.work,
        sg.cost_of_transport,
        f.force_n,
        f.flow.pressure_force_n,
        f.friction.force_n,
    ];
    outs.extend(frame_variables(&f.meshes, &f.flow, f.free_stream_m_s));
    let prog = sg.run(&outs).map_err(|e| {
        CliError::error(format!("swimming body at {} kPa, {} Hz: {e}", point.pressure_pa / 1e3, point.frequency_hz))
    })?;
    let model = |e: anguilla::models::ModelError| CliError::error(format!("swimming body: {e}"));
    let get = |v| prog.get(v).map(<[f64]>::to_vec).map_err(|e| CliError::error(format!("swimming body: {e}")));
    let scalar = |v| get(v).map(|x| x[0]);
    let steps = f.meshes.n_steps;
    let dt_s = scalar(f.meshes.dt_s)?;
    let total = get(f.force_n)?;
    let pressure = get(f.flow.pressure_force_n)?;
    let friction = get(f.friction.force_n)?;
    let forces = (0..steps)
        .map(|k| {
            let t = (k as f64 + 0.5) * dt_s;
            (t, [total[3 * k], total[3 * k + 1], total[3 * k + 2]], pressure[3 * k], friction[3 * k])
        })
        .collect();
    let q = 0.5 * setup.fluid.unsteady.density_kg_m3 * point.speed_m_s * point.speed_m_s;
    let frames = unsteady_frames(&prog, &f.surface, &f.meshes, &f.flow, f.free_stream_m_s, q).map_err(model)?;
    let result = SwimResult {
        net_force_mean_n: scalar(f.net_force_n)?,
        thrust_pressure_mean_n: scalar(f.thrust_pressure_n)?,
        drag_friction_mean_n: -scalar(f.friction_x_n)?,
        work_j: scalar(sg.work)?,
        cost_of_transport_j_per_m: scalar(sg.cost_of_transport)?,
        panels: f.surface.n_panels(),
        steps,
        forces,
        surface: f.surface.clone(),
        frames,
    };
    check_finite(&result)?;
    Ok(result)
}

/// Every number written must be finite; a NaN names where it came from.
fn check_finite(r: &SwimResult) -> Result<(), CliError> {
    let scalars = [
        ("net_force_mean_n", r.net_force_mean_n),
        ("thrust_pressure_mean_n", r.thrust_pressure_mean_n),
        ("drag_friction_mean_n", r.drag_friction_mean_n),
        ("work_j", r.work_j),
        ("cost_of_transport_j_per_m", r.cost_of_transport_j_per_m),
    ];
    for (name, v) in scalars {
        if !v.is_finite() {
            return Err(CliError::error(format!("swimming body: {name} is not finite ({v})")));
        }
    }
    for (k, (_, f, p, fr)) in r.forces.iter().enumerate() {
        if !(f.iter().all(|v| v.is_finite()) && p.is_finite() && fr.is_finite()) {
            return Err(CliError::error(format!("swimming body: the force of step {k} is not finite")));
        }
    }
    Ok(())
}

/// Writes forces.csv, forces.svg, swim.pvd and frames/swim_KKKK.vtu (an earlier run's frames/
/// is replaced as a whole).
///
/// # Errors
/// A file that cannot be written.
pub fn write_swim_files(out: &mut RunDir, point: &SwimPoint, r: &SwimResult) -> Result<(), CliError> {
    let model = |e: anguilla::models::ModelError| CliError::error(format!("swim files: {e}"));
    let mut csv = String::from("t_s,fx_n,fy_n,fz_n,fx_pressure_n,fx_friction_n\n");
    for (t, f, px, fx) in &r.forces {
        csv.push_str(&format!("{t},{},{},{},{px},{fx}\n", f[0], f[1], f[2]));
    }
    out.write("forces.csv", csv)?;
    let t: Vec<f64> = r.forces.iter().map(|f| f.0).collect();
    let net: Vec<f64> = r.forces.iter().map(|f| f.1[0]).collect();
    let pressure: Vec<f64> = r.forces.iter().map(|f| f.2).collect();
    let friction: Vec<f64> = r.forces.iter().map(|f| f.3).collect();
    let title = format!(
        "Swimming at {:.4} m/s, {:.3} Hz, {:.1} kPa: mean net force {:+.4e} N",
        point.speed_m_s,
        point.frequency_hz,
        point.pressure_pa / 1e3,
        r.net_force_mean_n
    );
    let series =
        [("net (calibrated)", net.as_slice()), ("pressure", pressure.as_slice()), ("friction", friction.as_slice())];
    let plot = force_history_plot(&title, &t, &series, "force along +x (N)").map_err(model)?;
    out.write("forces.svg", plot.to_svg())?;
    let staged_pvd = out.staged_path("swim.pvd")?;
    out.staged_path("frames")?;
    let staging = staged_pvd.parent().expect("a staged file has a directory").to_path_buf();
    write_time_series(&staging, "swim", &r.surface, &r.frames).map_err(model)?;
    let old_frames = out.path().join("frames");
    if old_frames.is_dir() {
        std::fs::remove_dir_all(&old_frames)
            .map_err(|e| CliError::error(format!("{}: cannot replace: {e}", old_frames.display())))?;
    }
    Ok(())
}
