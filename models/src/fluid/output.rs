//! What a panel-method run writes: a ParaView time series of the body surface and its wake
//! sheet with per-panel data, a force-history plot, and the extraction of per-step frames
//! from a compiled [`unsteady_flow`](super::unsteady_flow) run. `simulate flow` and
//! `simulate swim` both write through it.
//!
//! # Time series
//! [`write_time_series`]`(dir, stem, surface, frames)` writes `dir/STEM.pvd` (a ParaView
//! collection, one `DataSet` per frame at its time) and `dir/frames/STEM_KKKK.vtu` (`KKKK` the
//! frame index, zero-padded to four digits or more). Each frame file holds one unstructured
//! grid: the live panels of `surface` as quads over the frame's node positions
//! ([`FlowFrame::nodes_m`], in [`Surface::topology`]'s kernel order, so ParaView's normals
//! point out of the body), followed, when the frame has a [`WakeSheet`], by the wake panels
//! shed so far. Cell data: every [`CellField`] of the frame (zero on wake cells, except a
//! field named `mu`, which carries the wake's doublet strength there), and `part` (Int32: 0 on
//! body panels, 1 on wake panels). Every value is checked finite before anything is written;
//! a NaN or infinity fails the write naming the frame, the field and the panel
//! ([`ModelError::NonFiniteOutput`]).
//!
//! # Frames of an unsteady run
//! Register [`frame_variables`]`(meshes, flow, free_stream)` among a program's outputs, run
//! it, then [`unsteady_frames`]`(program, surface, meshes, flow, free_stream, dynamic_pressure_pa)`
//! returns one [`FlowFrame`] per step at the mid-step time `(k + ½)Δt`, with the fields `cp`
//! (`(p − p∞)/q`, `q` the dynamic pressure given), `mu` (m²/s), `pressure_pa` and
//! `velocity_m_s` (3 components), and the wake as it stood after that step. The march keeps
//! only the last step's wake (its carried state); the earlier sheets are rebuilt from it by
//! the prescribed-wake rule of [`super::unsteady_flow`]: line 0 is the step's trailing edge,
//! a line `r ≥ 1` of step `k` is line `r + (n − 1 − k)` of the last step moved back by
//! `(n − 1 − k)·V∞Δt`, and row `r` of step `k`'s strengths is row `r + (n − 1 − k)` of the
//! last step's; step `k` has shed `k + 1` rows.
//!
//! # Plot
//! [`force_history_plot`] draws force components against time as a [`LinePlot`].

use super::kinematics::StepMeshes;
use super::surface::Surface;
use super::unsteady::UnsteadyFlow;
use crate::error::ModelError;
use crate::io::{CellType, DataArray, DataValues, LinePlot, Series, UnstructuredGrid, write_atomic, write_vtu};
use anguilla_graph::{Program, VarId};
use std::fmt::Write as _;
use std::path::Path;

/// A per-panel data array of a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CellField {
    /// Its name in the VTU file (`cp`, `mu`, `velocity_m_s`, ...).
    pub name: String,
    /// Values, panel-major: `components` per live panel.
    pub values: Vec<f64>,
    /// Values per panel (1 for scalars, 3 for vectors).
    pub components: usize,
}

impl CellField {
    /// A scalar field.
    pub fn scalar(name: &str, values: Vec<f64>) -> Self {
        CellField { name: name.to_string(), values, components: 1 }
    }
    /// A 3-vector field (`values` `[N, 3]` row-major).
    pub fn vector(name: &str, values: Vec<f64>) -> Self {
        CellField { name: name.to_string(), values, components: 3 }
    }
}

/// A wake sheet: `n_lines` lines of `n_span` nodes (the trailing edge's nodes, line 0 at the
/// trailing edge) and one panel per pair of consecutive lines and shedding strip.
#[derive(Clone, Debug, PartialEq)]
pub struct WakeSheet {
    /// Node positions `[n_lines, n_span, 3]` row-major (m).
    pub nodes_m: Vec<f64>,
    /// Lines in the sheet (≥ 2).
    pub n_lines: usize,
    /// Nodes per line.
    pub n_span: usize,
    /// The spanwise strips `j` that shed (panel `(r, s)` spans nodes `j = strips[s]` and
    /// `j + 1` of lines `r` and `r + 1`).
    pub strips: Vec<usize>,
    /// Doublet strength of every panel `[n_lines − 1, strips.len()]` (m²/s).
    pub mu_m2_s: Vec<f64>,
}

/// One instant of a run: the surface's node positions and per-panel data, and the wake.
#[derive(Clone, Debug, PartialEq)]
pub struct FlowFrame {
    /// Time (s).
    pub t_s: f64,
    /// Node positions `[n_nodes, 3]` row-major (m).
    pub nodes_m: Vec<f64>,
    /// Per-panel data on the live panels.
    pub cell_data: Vec<CellField>,
    /// The wake sheet, for a body that sheds one.
    pub wake: Option<WakeSheet>,
}

fn check_finite(values: &[f64], components: usize, what: impl Fn(usize) -> String) -> Result<(), ModelError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(ModelError::NonFiniteOutput { what: what(k / components.max(1)), value: values[k] }),
    }
}

/// The frame as an unstructured grid (body panels, then wake panels).
///
/// # Errors
/// [`ModelError::InvalidOption`] for sizes that do not fit the surface;
/// [`ModelError::NonFiniteOutput`] naming the field and panel of a NaN or infinite value.
pub fn frame_grid(surface: &Surface, frame: &FlowFrame, label: &str) -> Result<UnstructuredGrid, ModelError> {
    let n = surface.n_panels();
    let bad = |message: String| ModelError::InvalidOption { option: label.to_string(), message };
    if frame.nodes_m.len() != 3 * surface.n_nodes() {
        return Err(bad(format!("{} node coordinates for {} nodes", frame.nodes_m.len(), surface.n_nodes())));
    }
    check_finite(&frame.nodes_m, 3, |k| format!("{label}: node {k}'s position"))?;
    let mut grid = UnstructuredGrid {
        points: frame.nodes_m.chunks(3).map(|p| [p[0], p[1], p[2]]).collect(),
        ..Default::default()
    };
    for c in surface.topology().corners() {
        grid.push_cell(CellType::Quad, c);
    }
    let mut n_wake = 0;
    let mut wake_mu = Vec::new();
    if let Some(w) = &frame.wake {
        let n_wake_panels = w.n_lines.saturating_sub(1) * w.strips.len();
        if w.n_lines < 2 || w.nodes_m.len() != 3 * w.n_lines * w.n_span || w.mu_m2_s.len() != n_wake_panels {
            return Err(bad(format!(
                "a wake of {} lines of {} nodes with {} strips has {} coordinates and {} strengths",
                w.n_lines,
                w.n_span,
                w.strips.len(),
                w.nodes_m.len(),
                w.mu_m2_s.len()
            )));
        }
        if let Some(&j) = w.strips.iter().find(|&&j| j + 1 >= w.n_span) {
            return Err(bad(format!("wake strip {j} needs node {} of {} per line", j + 1, w.n_span)));
        }
        check_finite(&w.nodes_m, 3, |k| format!("{label}: wake node {k}'s position"))?;
        check_finite(&w.mu_m2_s, 1, |k| format!("{label}: field mu on wake panel {k}"))?;
        let base = grid.points.len();
        grid.points.extend(w.nodes_m.chunks(3).map(|p| [p[0], p[1], p[2]]));
        for r in 0..w.n_lines - 1 {
            for &j in &w.strips {
                let id = |line: usize, jj: usize| base + line * w.n_span + jj;
                grid.push_cell(CellType::Quad, &[id(r, j), id(r + 1, j), id(r + 1, j + 1), id(r, j + 1)]);
            }
        }
        n_wake = n_wake_panels;
        wake_mu = w.mu_m2_s.clone();
    }
    for f in &frame.cell_data {
        if f.components == 0 || f.values.len() != f.components * n {
            return Err(bad(format!(
                "field {} has {} values for {n} panels of {} components",
                f.name,
                f.values.len(),
                f.components
            )));
        }
        check_finite(&f.values, f.components, |p| {
            let (i, j) = surface.grid_index(p);
            format!("{label}: field {} on panel {p} (grid ({i}, {j}))", f.name)
        })?;
        let mut values = f.values.clone();
        if f.name == "mu" && f.components == 1 {
            values.extend_from_slice(&wake_mu);
        } else {
            values.resize(f.values.len() + f.components * n_wake, 0.0);
        }
        grid.cell_data.push(DataArray {
            name: f.name.clone(),
            components: f.components,
            values: DataValues::Float64(values),
        });
    }
    let mut part = vec![0i32; n];
    part.resize(n + n_wake, 1);
    grid.cell_data.push(DataArray { name: "part".into(), components: 1, values: DataValues::Int32(part) });
    Ok(grid)
}

/// The file name of frame `k` of `stem` (inside `frames/`), zero-padded to `digits` digits.
fn frame_name(stem: &str, k: usize, digits: usize) -> String {
    format!("{stem}_{k:0digits$}.vtu")
}

/// Writes `dir/STEM.pvd` and `dir/frames/STEM_KKKK.vtu` for `frames` (see the module docs).
/// Every frame is checked (finite, sizes) before the first file is written.
///
/// # Errors
/// As [`frame_grid`]; [`ModelError::Io`] when a file cannot be written;
/// [`ModelError::NonFiniteOutput`] for a non-finite time.
pub fn write_time_series(dir: &Path, stem: &str, surface: &Surface, frames: &[FlowFrame]) -> Result<(), ModelError> {
    write_time_series_with(dir, stem, surface, frames, &mut |_| {})
}

/// [`write_time_series`], calling `progress(k)` after frame `k` is written (a progress bar).
///
/// # Errors
/// As [`write_time_series`].
pub fn write_time_series_with(
    dir: &Path,
    stem: &str,
    surface: &Surface,
    frames: &[FlowFrame],
    progress: &mut dyn FnMut(usize),
) -> Result<(), ModelError> {
    let digits = frames.len().saturating_sub(1).to_string().len().max(4);
    let mut grids = Vec::with_capacity(frames.len());
    for (k, f) in frames.iter().enumerate() {
        let label = format!("{stem}.pvd frame {k}");
        if !f.t_s.is_finite() {
            return Err(ModelError::NonFiniteOutput { what: format!("{label}: time"), value: f.t_s });
        }
        grids.push(frame_grid(surface, f, &label)?);
    }
    let frames_dir = dir.join("frames");
    std::fs::create_dir_all(&frames_dir)
        .map_err(|e| crate::io::IoError::Io { path: frames_dir.display().to_string(), message: e.to_string() })?;
    let mut pvd = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (k, (grid, f)) in grids.iter().zip(frames).enumerate() {
        let name = frame_name(stem, k, digits);
        write_vtu(&frames_dir.join(&name), grid)?;
        let _ = writeln!(pvd, "    <DataSet timestep=\"{:?}\" group=\"\" part=\"0\" file=\"frames/{name}\"/>", f.t_s);
        progress(k);
    }
    pvd.push_str("  </Collection>\n</VTKFile>\n");
    write_atomic(&dir.join(format!("{stem}.pvd")), pvd.as_bytes())?;
    Ok(())
}

/// A force-history plot: one series per `(name, values)` against `t_s`.
///
/// # Errors
/// [`ModelError::InvalidOption`] for a series whose length differs from `t_s`'s;
/// [`ModelError::NonFiniteOutput`] naming the series and step of a non-finite value.
pub fn force_history_plot(
    title: &str,
    t_s: &[f64],
    series: &[(&str, &[f64])],
    y_label: &str,
) -> Result<LinePlot, ModelError> {
    const COLOURS: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "gray"];
    check_finite(t_s, 1, |k| format!("{title}: time of step {k}"))?;
    let mut out = Vec::new();
    for (s, (name, values)) in series.iter().enumerate() {
        if values.len() != t_s.len() {
            return Err(ModelError::InvalidOption {
                option: title.to_string(),
                message: format!("series {name} has {} values for {} times", values.len(), t_s.len()),
            });
        }
        check_finite(values, 1, |k| format!("{title}: {name} at step {k}"))?;
        out.push(Series {
            name: name.to_string(),
            points: t_s.iter().zip(values.iter()).map(|(&t, &v)| [t, v]).collect(),
            color: COLOURS[s % COLOURS.len()].to_string(),
            width: 2.0,
            dashed: s >= COLOURS.len(),
            closed: false,
        });
    }
    Ok(LinePlot {
        title: title.to_string(),
        x_label: "time t (s)".into(),
        y_label: y_label.to_string(),
        series: out,
        equal_aspect: false,
    })
}

/// The variables [`unsteady_frames`] reads: register them among the program's outputs.
pub fn frame_variables(meshes: &StepMeshes, flow: &UnsteadyFlow, free_stream_m_s: VarId) -> Vec<VarId> {
    let mut v =
        vec![meshes.nodes_m, meshes.dt_s, free_stream_m_s, flow.mu_m2_s, flow.pressure_pa, flow.surface_velocity_m_s];
    v.extend(flow.wake_mu_m2_s);
    v.extend(flow.wake_lines_m);
    v
}

/// One [`FlowFrame`] per step of a run whose program has computed [`frame_variables`] (see
/// the module docs): fields `cp` (`(p − p∞)/dynamic_pressure_pa`), `mu`, `pressure_pa`,
/// `velocity_m_s`, and the wake sheet as it stood after each step.
///
/// # Errors
/// [`ModelError::Eval`] when a variable was not computed; [`ModelError::InvalidOption`] for a
/// dynamic pressure that is not positive or sizes that do not fit the surface.
pub fn unsteady_frames(
    program: &Program,
    surface: &Surface,
    meshes: &StepMeshes,
    flow: &UnsteadyFlow,
    free_stream_m_s: VarId,
    dynamic_pressure_pa: f64,
) -> Result<Vec<FlowFrame>, ModelError> {
    if !(dynamic_pressure_pa.is_finite() && dynamic_pressure_pa > 0.0) {
        return Err(ModelError::InvalidOption {
            option: "dynamic pressure".into(),
            message: format!("{dynamic_pressure_pa} Pa: expected a positive number"),
        });
    }
    let n_steps = meshes.n_steps;
    let (n_nodes, n) = (surface.n_nodes(), surface.n_panels());
    let nodes = program.get(meshes.nodes_m)?;
    let dt = program.get(meshes.dt_s)?[0];
    let v_inf = program.get(free_stream_m_s)?;
    let mu = program.get(flow.mu_m2_s)?;
    let pressure = program.get(flow.pressure_pa)?;
    let velocity = program.get(flow.surface_velocity_m_s)?;
    if nodes.len() != n_steps * n_nodes * 3 || mu.len() != n_steps * n || velocity.len() != 3 * n_steps * n {
        return Err(ModelError::InvalidOption {
            option: "unsteady frames".into(),
            message: format!("the run's arrays do not fit {n_steps} steps of {n_nodes} nodes and {n} panels"),
        });
    }
    let wake = match (flow.wake_mu_m2_s, flow.wake_lines_m, surface.trailing_edge()) {
        (Some(wm), Some(wl), Some(te)) => Some((program.get(wm)?, program.get(wl)?, te)),
        _ => None,
    };
    let n_span = surface.n_span();
    let mut frames = Vec::with_capacity(n_steps);
    for k in 0..n_steps {
        let pk = &pressure[k * n..(k + 1) * n];
        let nodes_k = nodes[k * n_nodes * 3..(k + 1) * n_nodes * 3].to_vec();
        let cell_data = vec![
            CellField::scalar("cp", pk.iter().map(|p| p / dynamic_pressure_pa).collect()),
            CellField::scalar("mu", mu[k * n..(k + 1) * n].to_vec()),
            CellField::scalar("pressure_pa", pk.to_vec()),
            CellField::vector("velocity_m_s", velocity[3 * k * n..3 * (k + 1) * n].to_vec()),
        ];
        let sheet = wake.map(|(wake_mu, lines, te)| {
            let n_strips = te.strips.len();
            let back = n_steps - 1 - k;
            let shift: [f64; 3] = std::array::from_fn(|d| back as f64 * v_inf[d] * dt);
            let n_lines = k + 2;
            let mut wake_nodes = Vec::with_capacity(3 * n_lines * n_span);
            for &node in &te.nodes {
                wake_nodes.extend_from_slice(&nodes_k[3 * node..3 * node + 3]);
            }
            for r in 1..n_lines {
                let line = &lines[3 * (r + back) * n_span..3 * (r + back + 1) * n_span];
                wake_nodes.extend(line.chunks(3).flat_map(|p| (0..3).map(move |d| p[d] - shift[d])));
            }
            let strengths = wake_mu[back * n_strips..(back + k + 1) * n_strips].to_vec();
            WakeSheet { nodes_m: wake_nodes, n_lines, n_span, strips: te.strips.clone(), mu_m2_s: strengths }
        });
        frames.push(FlowFrame { t_s: (k as f64 + 0.5) * dt, nodes_m: nodes_k, cell_data, wake: sheet });
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fluid::{WingOptions, node_input, rectangular_wing, rigid_steady, step_meshes, unsteady_flow};
    use crate::io::read_vtu;
    use anguilla_graph::{Array, Graph};

    /// Frames of an impulsive start of a small wing at 4° over `n_steps` steps of 0.1 s.
    fn impulsive_frames(n_steps: usize) -> (Surface, Vec<FlowFrame>) {
        let (surface, x) = rectangular_wing(&WingOptions {
            aspect_ratio: 4.0,
            chord_m: 1.0,
            thickness_ratio: 0.12,
            n_chordwise: 6,
            n_spanwise: 4,
        })
        .unwrap();
        let mut g = Graph::new();
        let nodes = node_input(&mut g, "nodes", &x);
        let kin = rigid_steady(&mut g, nodes, 0.1, n_steps).unwrap();
        let meshes = step_meshes(&mut g, &kin).unwrap();
        let a = 4f64.to_radians();
        let v = g.constant(Array::vector(vec![a.cos(), 0.0, a.sin()]));
        let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &Default::default()).unwrap();
        let mut p = Program::compile(&g, &frame_variables(&meshes, &flow, v)).unwrap();
        p.run().unwrap();
        let frames = unsteady_frames(&p, &surface, &meshes, &flow, v, 500.0).unwrap();
        (surface, frames)
    }

    #[test]
    fn rebuilt_wake_sheets_match_the_last_step_of_a_shorter_run() {
        let (_, long) = impulsive_frames(4);
        let (_, short) = impulsive_frames(3);
        assert_eq!(long.len(), 4);
        let (a, b) = (&long[2], &short[2]);
        let (wa, wb) = (a.wake.as_ref().unwrap(), b.wake.as_ref().unwrap());
        assert_eq!((wa.n_lines, wb.n_lines), (4, 4));
        assert_eq!(wa.strips, wb.strips);
        for (x, y) in wa.nodes_m.iter().zip(&wb.nodes_m) {
            assert!((x - y).abs() < 1e-12, "wake node {x} against {y}");
        }
        for (x, y) in wa.mu_m2_s.iter().zip(&wb.mu_m2_s) {
            assert!((x - y).abs() < 1e-12 * (1.0 + y.abs()), "wake strength {x} against {y}");
        }
        assert!(wa.mu_m2_s.iter().any(|m| m.abs() > 1e-4), "a lifting wing sheds vorticity");
        for (fa, fb) in a.cell_data.iter().zip(&b.cell_data) {
            assert_eq!(fa.name, fb.name);
            for (x, y) in fa.values.iter().zip(&fb.values) {
                assert!((x - y).abs() <= 1e-10 * (1.0 + y.abs()), "{}: {x} against {y}", fa.name);
            }
        }
        assert!((a.t_s - 0.25).abs() < 1e-15);
        // Frame 0 has shed one row: two lines, the first the trailing edge.
        assert_eq!(long[0].wake.as_ref().unwrap().n_lines, 2);
    }

    #[test]
    fn time_series_reads_back_and_refuses_a_nan_naming_the_field_and_panel() {
        let (surface, mut frames) = impulsive_frames(2);
        let dir = std::env::temp_dir().join(format!("anguilla-flow-output-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        write_time_series(&dir, "wing", &surface, &frames).unwrap();
        let pvd = std::fs::read_to_string(dir.join("wing.pvd")).unwrap();
        assert_eq!(pvd.matches("<DataSet").count(), 2);
        assert!(pvd.contains("file=\"frames/wing_0001.vtu\""));
        let grid = read_vtu(&dir.join("frames/wing_0001.vtu")).unwrap();
        let n = surface.n_panels();
        let n_wake = 2 * surface.trailing_edge().unwrap().strips.len();
        assert_eq!(grid.cell_types.len(), n + n_wake);
        let Some(DataValues::Int32(part)) = grid.cell_array("part").map(|a| a.values.clone()) else { panic!() };
        assert_eq!(part.iter().filter(|&&p| p == 1).count(), n_wake);
        let Some(DataValues::Float64(mu)) = grid.cell_array("mu").map(|a| a.values.clone()) else { panic!() };
        assert_eq!(&mu[n..], &frames[1].wake.as_ref().unwrap().mu_m2_s[..]);
        let Some(DataValues::Float64(v)) = grid.cell_array("velocity_m_s").map(|a| a.values.clone()) else { panic!() };
        assert_eq!(v.len(), 3 * (n + n_wake));
        frames[1].cell_data[0].values[5] = f64::NAN;
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let e = write_time_series(&dir, "wing", &surface, &frames).unwrap_err();
        let message = e.to_string();
        assert!(message.contains("frame 1") && message.contains("field cp on panel 5"), "{message}");
        assert!(!dir.join("wing.pvd").exists() && !dir.join("frames").exists(), "nothing is written");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn force_plot_names_a_non_finite_value() {
        let t = [0.0, 1.0];
        let plot = force_history_plot("forces", &t, &[("drag (N)", &[1.0, 2.0])], "force (N)").unwrap();
        assert!(plot.to_svg().contains("drag (N)"));
        let e = force_history_plot("forces", &t, &[("lift (N)", &[1.0, f64::INFINITY])], "N").unwrap_err();
        assert!(e.to_string().contains("lift (N) at step 1"), "{e}");
    }
}
