//! One swimming-body evaluation and the files that show it (CLI.md `simulate swim`, and the
//! optimized design's swim of `codesign`): forces per step, the energy cost, a ParaView time
//! series of the body (Cp, μ and the surface velocity per panel; the wake sheet in the last
//! frame) and the force history.

use super::CliError;
use super::run_dir::RunDir;
use anguilla::models::eel::{SwimGraph, SwimPoint, SwimSetup};
use anguilla::models::io::{CellType, DataArray, DataValues, LinePlot, Series, UnstructuredGrid};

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
    /// Time step (s).
    pub dt_s: f64,
    /// Per step: total force `[3]`, pressure force along x, friction force along x (N).
    pub forces: Vec<([f64; 3], f64, f64)>,
    /// Per step: mid-step node positions (m, flattened).
    pub nodes_m: Vec<Vec<f64>>,
    /// Per step and live panel: gauge pressure (Pa), μ (m²/s), surface velocity (m/s, 3 per panel).
    pub pressure_pa: Vec<Vec<f64>>,
    /// Per step and live panel: doublet strength.
    pub mu_m2_s: Vec<Vec<f64>>,
    /// Per step and live panel: surface flow velocity.
    pub velocity_m_s: Vec<Vec<f64>>,
    /// Wake lines after the last step (m, flattened (lines, n_span, 3)).
    pub wake_lines_m: Option<Vec<f64>>,
    /// Wake strengths after the last step (rows × strips).
    pub wake_mu_m2_s: Option<Vec<f64>>,
    /// Corners (node indices) of every live panel, in the surface's live order.
    pub corners: Vec<[usize; 4]>,
    /// Spanwise nodes of the panel grid.
    pub n_span: usize,
    /// The wake's strips (spanwise index of each).
    pub wake_strips: Vec<usize>,
    /// Dynamic pressure of the swimming speed (Pa), for Cp.
    pub dynamic_pressure_pa: f64,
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
        f.meshes.nodes_m,
        f.meshes.dt_s,
        f.flow.pressure_pa,
        f.flow.mu_m2_s,
        f.flow.surface_velocity_m_s,
    ];
    outs.extend(f.flow.wake_lines_m);
    outs.extend(f.flow.wake_mu_m2_s);
    let prog = sg.run(&outs).map_err(|e| {
        CliError::error(format!("swimming body at {} kPa, {} Hz: {e}", point.pressure_pa / 1e3, point.frequency_hz))
    })?;
    let get = |v| prog.get(v).map(<[f64]>::to_vec).map_err(|e| CliError::error(format!("swimming body: {e}")));
    let scalar = |v| get(v).map(|x| x[0]);
    let steps = f.meshes.n_steps;
    let n_live = f.surface.n_panels();
    let total = get(f.force_n)?;
    let pressure = get(f.flow.pressure_force_n)?;
    let friction = get(f.friction.force_n)?;
    let forces = (0..steps)
        .map(|k| ([total[3 * k], total[3 * k + 1], total[3 * k + 2]], pressure[3 * k], friction[3 * k]))
        .collect();
    let split = |v: Vec<f64>, width: usize| v.chunks(width).map(<[f64]>::to_vec).collect::<Vec<_>>();
    let n_nodes = f.surface.n_nodes();
    let topology = f.surface.topology();
    let corners = topology.corners().to_vec();
    let result = SwimResult {
        net_force_mean_n: scalar(f.net_force_n)?,
        thrust_pressure_mean_n: scalar(f.thrust_pressure_n)?,
        drag_friction_mean_n: -scalar(f.friction_x_n)?,
        work_j: scalar(sg.work)?,
        cost_of_transport_j_per_m: scalar(sg.cost_of_transport)?,
        panels: n_live,
        steps,
        dt_s: scalar(f.meshes.dt_s)?,
        forces,
        nodes_m: split(get(f.meshes.nodes_m)?, 3 * n_nodes),
        pressure_pa: split(get(f.flow.pressure_pa)?, n_live),
        mu_m2_s: split(get(f.flow.mu_m2_s)?, n_live),
        velocity_m_s: split(get(f.flow.surface_velocity_m_s)?, 3 * n_live),
        wake_lines_m: f.flow.wake_lines_m.map(get).transpose()?,
        wake_mu_m2_s: f.flow.wake_mu_m2_s.map(get).transpose()?,
        corners,
        n_span: f.surface.n_span(),
        wake_strips: f.surface.trailing_edge().map(|te| te.strips.clone()).unwrap_or_default(),
        dynamic_pressure_pa: 0.5 * setup.fluid.unsteady.density_kg_m3 * point.speed_m_s * point.speed_m_s,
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
    for (k, p) in r.pressure_pa.iter().enumerate() {
        if let Some(j) = p.iter().position(|v| !v.is_finite()) {
            return Err(CliError::error(format!(
                "swimming body: step {k}: the pressure on live panel {j} is not finite"
            )));
        }
    }
    Ok(())
}

/// Writes forces.csv, forces.svg, swim.pvd and frames/swim_KKKK.vtu.
///
/// # Errors
/// A file that cannot be written.
pub fn write_swim_files(
    out: &mut RunDir,
    setup: &SwimSetup,
    point: &SwimPoint,
    r: &SwimResult,
) -> Result<(), CliError> {
    let _ = setup;
    let mut csv = String::from("t_s,fx_n,fy_n,fz_n,fx_pressure_n,fx_friction_n\n");
    for (k, (f, px, fx)) in r.forces.iter().enumerate() {
        let t = (k as f64 + 0.5) * r.dt_s;
        csv.push_str(&format!("{t},{},{},{},{px},{fx}\n", f[0], f[1], f[2]));
    }
    out.write("forces.csv", csv)?;
    out.write("forces.svg", force_plot(point, r).to_svg())?;
    let mut pvd = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for k in 0..r.steps {
        let name = format!("frames/swim_{k:04}.vtu");
        let grid = frame(r, k);
        let text = grid.to_vtu_string().map_err(|e| CliError::error(format!("{name}: {e}")))?;
        out.write(&name, text)?;
        pvd.push_str(&format!(
            "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{name}\"/>\n",
            (k as f64 + 0.5) * r.dt_s
        ));
    }
    pvd.push_str("  </Collection>\n</VTKFile>\n");
    out.write("swim.pvd", pvd)
}

/// Frame `k`: the live panels at the mid-step mesh with Cp, μ and the surface velocity; the
/// last frame also holds the wake sheet (cell data `wake` = 1 on its panels, μ its strengths).
fn frame(r: &SwimResult, k: usize) -> UnstructuredGrid {
    let nodes = &r.nodes_m[k];
    let mut grid =
        UnstructuredGrid { points: nodes.chunks(3).map(|p| [p[0], p[1], p[2]]).collect(), ..Default::default() };
    for c in &r.corners {
        grid.push_cell(CellType::Quad, c);
    }
    let mut cp: Vec<f64> = r.pressure_pa[k].iter().map(|p| p / r.dynamic_pressure_pa).collect();
    let mut mu = r.mu_m2_s[k].clone();
    let mut velocity = r.velocity_m_s[k].clone();
    let mut wake = vec![0; r.corners.len()];
    if k + 1 == r.steps
        && let (Some(lines), Some(strengths)) = (&r.wake_lines_m, &r.wake_mu_m2_s)
    {
        let base = grid.points.len();
        grid.points.extend(lines.chunks(3).map(|p| [p[0], p[1], p[2]]));
        let n_rows = strengths.len() / r.wake_strips.len().max(1);
        for row in 0..n_rows {
            for (s, &j) in r.wake_strips.iter().enumerate() {
                let a = base + row * r.n_span + j;
                let b = base + (row + 1) * r.n_span + j;
                grid.push_cell(CellType::Quad, &[a, b, b + 1, a + 1]);
                cp.push(0.0);
                mu.push(strengths[row * r.wake_strips.len() + s]);
                velocity.extend([0.0; 3]);
                wake.push(1);
            }
        }
    }
    grid.cell_data.push(DataArray { name: "cp".into(), components: 1, values: DataValues::Float64(cp) });
    grid.cell_data.push(DataArray { name: "mu_m2_s".into(), components: 1, values: DataValues::Float64(mu) });
    grid.cell_data.push(DataArray {
        name: "velocity_m_s".into(),
        components: 3,
        values: DataValues::Float64(velocity),
    });
    grid.cell_data.push(DataArray { name: "wake".into(), components: 1, values: DataValues::Int32(wake) });
    grid
}

fn force_plot(point: &SwimPoint, r: &SwimResult) -> LinePlot {
    let t = |k: usize| (k as f64 + 0.5) * r.dt_s;
    let series = |name: &str, color: &str, pick: &dyn Fn(&([f64; 3], f64, f64)) -> f64| Series {
        name: name.into(),
        points: r.forces.iter().enumerate().map(|(k, f)| [t(k), 1e3 * pick(f)]).collect(),
        color: color.into(),
        width: 2.0,
        dashed: false,
        closed: false,
    };
    LinePlot {
        title: format!(
            "Swimming at {:.4} m/s, {:.3} Hz, {:.1} kPa: force along +x (mean net {:+.3} mN)",
            point.speed_m_s,
            point.frequency_hz,
            point.pressure_pa / 1e3,
            1e3 * r.net_force_mean_n
        ),
        x_label: "t (s)".into(),
        y_label: "force along +x (mN)".into(),
        series: vec![
            series("net (calibrated)", "#d62728", &|f| f.0[0]),
            series("pressure", "#1f77b4", &|f| f.1),
            series("friction", "gray", &|f| f.2),
        ],
        equal_aspect: false,
    }
}
