//! B5 of BENCHMARKS.md: the unsteady panel method on the eel body — the travelling-wave
//! swimmer over one cycle from rest (30 steps by default), its mean pressure thrust and net
//! force with the boundary layer's friction, the time of the forward run and of the gradient of
//! the net force with respect to every reference node coordinate and (U, f, a_tail), and the
//! peak resident memory.
//!
//! The graph is the one the eel co-design differentiates: [`fluid::eel_body`] at the paper's
//! 456 panels, [`fluid::travelling_wave`] kinematics, [`fluid::unsteady_flow`] (prescribed
//! wake, Morino Kutta condition), [`fluid::friction`] (Thwaites) and [`fluid::total_force`]
//! with unit scales. The reverse sweep of the march keeps [`B5Options::checkpoints`] carried
//! states and recomputes the rest, so its memory does not grow with the number of steps
//! beyond the carried wake.

use crate::error::ModelError;
use crate::fluid::{
    self, FluidError, UnsteadyOptions, eel_body, friction, step_meshes, total_force, travelling_wave, unsteady_flow,
};
use crate::geometry::PanelMeshOptions;
use anguilla_graph::{Array, Graph, Program, VarId, derivative};
use anguilla_ops::{Indices, gather, mul};
use serde::Serialize;
use std::time::Instant;

/// Options of the B5 workload (defaults: BENCHMARKS.md's).
#[derive(Clone, Debug, PartialEq)]
pub struct B5Options {
    /// The panel mesh (default: 15 × 11 side panels, 456 panels).
    pub mesh: PanelMeshOptions,
    /// Solver steps per actuation cycle (default 30).
    pub steps_per_cycle: usize,
    /// Cycles from rest (default 1).
    pub cycles: usize,
    /// Swimming speed U (m/s; default 0.297).
    pub speed_m_s: f64,
    /// Actuation frequency f (Hz; default 0.7).
    pub frequency_hz: f64,
    /// Tail amplitude as a fraction of the body length (default 0.1).
    pub a_tail_fraction: f64,
    /// Kinematic viscosity ν (m²/s; default 1e-6).
    pub viscosity_m2_s: f64,
    /// Carried states the reverse sweep stores at once (default 64: every step at 30 steps, with
    /// the steps' factorizations; a bounded number beyond, each a few hundred kB).
    pub checkpoints: usize,
}

impl Default for B5Options {
    fn default() -> Self {
        B5Options {
            mesh: PanelMeshOptions::default(),
            steps_per_cycle: 30,
            cycles: 1,
            speed_m_s: 0.297,
            frequency_hz: 0.7,
            a_tail_fraction: 0.1,
            viscosity_m2_s: 1.0e-6,
            checkpoints: 64,
        }
    }
}

/// The B5 graph: inputs, and the two cycle-mean forces along +x.
#[derive(Clone, Debug)]
pub struct B5Graph {
    /// The graph.
    pub graph: Graph,
    /// Reference node coordinates `[n_nodes, 3]` (m), every node its own input.
    pub nodes: VarId,
    /// Swimming speed U (scalar, m/s).
    pub speed_m_s: VarId,
    /// Frequency f (scalar, Hz).
    pub frequency_hz: VarId,
    /// Tail amplitude a_tail (scalar, m).
    pub a_tail_m: VarId,
    /// Mean pressure force along +x `[1]` (N).
    pub thrust_pressure_mean_n: VarId,
    /// Mean total force (pressure + friction) along +x `[1]` (N).
    pub net_force_mean_n: VarId,
    /// Pressure force of every step `[n_steps, 3]` (N).
    pub pressure_force_n: VarId,
    /// Live panels.
    pub panels: usize,
    /// Solver steps.
    pub steps: usize,
}

impl B5Graph {
    /// The inputs the gradient is taken with respect to: nodes, U, f, a_tail.
    pub fn inputs(&self) -> [VarId; 4] {
        [self.nodes, self.speed_m_s, self.frequency_hz, self.a_tail_m]
    }
}

/// One B5 measurement, with the field names BENCHMARKS.md fixes (and the run's settings).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct B5Report {
    /// Always `"B5"`.
    pub bench: &'static str,
    /// Live panels.
    pub panels: usize,
    /// Solver steps (steps per cycle × cycles).
    pub steps: usize,
    /// Steps per cycle.
    pub steps_per_cycle: usize,
    /// Cycles.
    pub cycles: usize,
    /// Mean net force along +x (pressure + friction, N).
    pub net_force_mean_n: f64,
    /// Mean pressure force along +x (N).
    pub thrust_pressure_mean_n: f64,
    /// Wall time of the forward run (s).
    pub t_forward_s: f64,
    /// Wall time of the run giving the net force and its gradient (s).
    pub t_gradient_s: f64,
    /// `t_gradient_s / t_forward_s`.
    pub gradient_ratio: f64,
    /// Peak resident memory of the process (MB), from `/proc/self/status` (0 where absent).
    pub peak_rss_mb: f64,
    /// Euclidean norm of the gradient with respect to the node coordinates (N/m), a check that
    /// the gradient ran.
    pub gradient_nodes_norm_n_m: f64,
    /// Carried states the reverse sweep stored at once.
    pub checkpoints: usize,
    /// The pressure force along +x at every step (N), to compare step by step with a peer.
    pub thrust_pressure_per_step_n: Vec<f64>,
}

fn fluid_error(e: FluidError) -> ModelError {
    match e {
        FluidError::Graph(g) => ModelError::Graph(g),
        other => ModelError::InvalidOption { option: "B5 workload".into(), message: other.to_string() },
    }
}

/// Builds the B5 graph for `options`.
///
/// # Errors
/// [`ModelError::InvalidOption`] for zero steps, cycles or checkpoints; errors of the eel
/// surface or the graph build otherwise.
pub fn build_b5(options: &B5Options) -> Result<B5Graph, ModelError> {
    for (option, value) in [
        ("--steps-per-cycle", options.steps_per_cycle),
        ("--cycles", options.cycles),
        ("--checkpoints", options.checkpoints),
    ] {
        if value == 0 {
            return Err(ModelError::InvalidOption {
                option: option.into(),
                message: "B5 needs a positive whole number".into(),
            });
        }
    }
    let (surface, x, _) = eel_body(options.mesh).map_err(fluid_error)?;
    let xs: Vec<f64> = x.chunks(3).map(|p| p[0]).collect();
    let x_nose = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let length = x_nose - xs.iter().copied().fold(f64::INFINITY, f64::min);
    let mut g = Graph::new();
    let nodes = fluid::node_input(&mut g, "reference_nodes_m", &x);
    let speed = g.input_with("speed_m_s", Array::scalar(options.speed_m_s));
    let f = g.input_with("frequency_hz", Array::scalar(options.frequency_hz));
    let a_tail = g.input_with("a_tail_m", Array::scalar(options.a_tail_fraction * length));
    let kin = travelling_wave(&mut g, nodes, x_nose, length, 1.0, f, a_tail, options.steps_per_cycle, options.cycles)?;
    let meshes = step_meshes(&mut g, &kin)?;
    let ex = g.constant(Array::vector(vec![-1.0, 0.0, 0.0]));
    let v = mul(&mut g, ex, speed)?;
    let unsteady = UnsteadyOptions { checkpoints: options.checkpoints, ..UnsteadyOptions::default() };
    let flow = unsteady_flow(&mut g, &surface, &x, &meshes, v, &unsteady).map_err(fluid_error)?;
    let nu = g.constant(Array::scalar(options.viscosity_m2_s));
    let fr = friction(&mut g, &surface, &meshes, &flow, nu, unsteady.density_kg_m3).map_err(fluid_error)?;
    let one = g.constant(Array::scalar(1.0));
    let (_, mean_total) = total_force(&mut g, flow.pressure_force_n, fr.force_n, one, one).map_err(fluid_error)?;
    let fx = Indices::vector(vec![0]);
    let thrust_pressure_mean_n = gather(&mut g, flow.mean_pressure_force_n, 0, &fx)?;
    let net_force_mean_n = gather(&mut g, mean_total, 0, &fx)?;
    Ok(B5Graph {
        graph: g,
        nodes,
        speed_m_s: speed,
        frequency_hz: f,
        a_tail_m: a_tail,
        thrust_pressure_mean_n,
        net_force_mean_n,
        pressure_force_n: flow.pressure_force_n,
        panels: surface.n_panels(),
        steps: meshes.n_steps,
    })
}

/// The process's peak resident memory (MB), `VmHWM` of `/proc/self/status`; 0 where absent.
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// Runs B5: builds the graph, times one forward run and one gradient run (each after its own
/// compilation, which is not timed).
///
/// # Errors
/// As [`build_b5`]; errors of the runs (a singular system or a non-finite value, naming the
/// step).
pub fn run_b5(options: &B5Options) -> Result<B5Report, ModelError> {
    let mut b5 = build_b5(options)?;
    let inputs = b5.inputs();
    let grads = derivative(&mut b5.graph, b5.net_force_mean_n, &inputs)?;
    let mut forward =
        Program::compile(&b5.graph, &[b5.thrust_pressure_mean_n, b5.net_force_mean_n, b5.pressure_force_n])?;
    let start = Instant::now();
    forward.run()?;
    let t_forward_s = start.elapsed().as_secs_f64();
    let thrust_pressure_mean_n = forward.get(b5.thrust_pressure_mean_n)?[0];
    let net_force_mean_n = forward.get(b5.net_force_mean_n)?[0];
    let thrust_pressure_per_step_n = forward.get(b5.pressure_force_n)?.chunks(3).map(|f| f[0]).collect();
    drop(forward);
    let mut outs = vec![b5.net_force_mean_n];
    outs.extend(&grads);
    let mut gradient = Program::compile(&b5.graph, &outs)?;
    let start = Instant::now();
    gradient.run()?;
    let t_gradient_s = start.elapsed().as_secs_f64();
    let gradient_nodes_norm_n_m = gradient.get(grads[0])?.iter().map(|v| v * v).sum::<f64>().sqrt();
    Ok(B5Report {
        bench: "B5",
        panels: b5.panels,
        steps: b5.steps,
        steps_per_cycle: options.steps_per_cycle,
        cycles: options.cycles,
        net_force_mean_n,
        thrust_pressure_mean_n,
        t_forward_s,
        t_gradient_s,
        gradient_ratio: t_gradient_s / t_forward_s,
        peak_rss_mb: peak_rss_mb(),
        gradient_nodes_norm_n_m,
        checkpoints: options.checkpoints,
        thrust_pressure_per_step_n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> B5Options {
        B5Options {
            mesh: PanelMeshOptions { n_side_chordwise: 3, n_side_spanwise: 3 },
            steps_per_cycle: 3,
            ..B5Options::default()
        }
    }

    #[test]
    fn a_tiny_b5_gives_finite_forces_and_a_gradient_that_matches_the_forward_run() {
        let r = run_b5(&tiny()).unwrap();
        assert_eq!((r.bench, r.steps, r.steps_per_cycle, r.cycles), ("B5", 3, 3, 1));
        assert!(r.net_force_mean_n.is_finite() && r.thrust_pressure_mean_n.is_finite(), "{r:?}");
        // The friction only pulls back: the net force is below the pressure force.
        assert!(r.net_force_mean_n < r.thrust_pressure_mean_n, "{r:?}");
        assert!(r.gradient_nodes_norm_n_m.is_finite() && r.gradient_nodes_norm_n_m > 0.0, "{r:?}");
        let per_step = &r.thrust_pressure_per_step_n;
        let mean = per_step.iter().sum::<f64>() / per_step.len() as f64;
        assert_eq!(per_step.len(), 3);
        assert!((mean - r.thrust_pressure_mean_n).abs() <= 1e-12 * mean.abs().max(1e-12), "{mean} vs {r:?}");
        let line = serde_json::to_string(&r).unwrap();
        for field in [
            "\"bench\":\"B5\"",
            "\"panels\":",
            "\"steps\":3",
            "\"net_force_mean_n\":",
            "\"thrust_pressure_mean_n\":",
            "\"t_forward_s\":",
            "\"t_gradient_s\":",
            "\"gradient_ratio\":",
            "\"peak_rss_mb\":",
        ] {
            assert!(line.contains(field), "{field} missing from {line}");
        }
        // Two cycles of the same steps: twice the steps.
        let two = build_b5(&B5Options { cycles: 2, ..tiny() }).unwrap();
        assert_eq!(two.steps, 6);
    }

    #[test]
    fn zero_steps_or_cycles_are_invalid_options_naming_the_flag() {
        for (options, flag) in [
            (B5Options { steps_per_cycle: 0, ..tiny() }, "--steps-per-cycle"),
            (B5Options { cycles: 0, ..tiny() }, "--cycles"),
        ] {
            let e = build_b5(&options).unwrap_err();
            assert!(e.to_string().starts_with(flag), "{e}");
        }
    }
}
