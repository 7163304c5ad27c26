//! Prescribed kinematics of a panel surface as graph values: the node positions at every
//! geometry instant `t_k = k·Δt` (`[n_steps + 1, n_nodes, 3]`), and from them the mid-step
//! meshes `(X_k + X_{k+1})/2` and node velocities `(X_{k+1} − X_k)/Δt` the time march runs on.
//!
//! Every generator is built from graph operations of its parameters (reference nodes, speed,
//! frequency, amplitude), so derivatives with respect to them flow through the whole unsteady
//! simulation. The motions are given in the body frame of the free stream: a rigid body held
//! in a steady free stream (which is also the impulsive start, the free stream switched on at
//! `t = 0` with a wake that starts from nothing), heave, pitch about a point, constant
//! acceleration from rest in still fluid, and the B5 travelling wave of the eel.

use anguilla_graph::{Array, Graph, GraphError, VarId, scale};
use anguilla_ops::{add, expand_dims, mul, reciprocal, reshape, slice, sub};
use std::f64::consts::PI;

/// Node positions at the `n_steps + 1` geometry instants and the time step.
#[derive(Copy, Clone, Debug)]
pub struct Kinematics {
    /// Node positions `[n_steps + 1, n_nodes, 3]` (m).
    pub positions_m: VarId,
    /// Time step `Δt`, a scalar (s).
    pub dt_s: VarId,
    /// Number of solver steps.
    pub n_steps: usize,
}

/// What the time march runs on: one mesh and one set of node velocities per step.
#[derive(Copy, Clone, Debug)]
pub struct StepMeshes {
    /// Mid-step node positions `(X_k + X_{k+1})/2`, `[n_steps, n_nodes, 3]` (m).
    pub nodes_m: VarId,
    /// Node velocities `(X_{k+1} − X_k)/Δt`, `[n_steps, n_nodes, 3]` (m/s).
    pub velocities_m_s: VarId,
    /// Time step, a scalar (s).
    pub dt_s: VarId,
    /// Number of steps.
    pub n_steps: usize,
}

/// The mid-step meshes and node velocities of `kinematics`.
///
/// # Errors
/// [`GraphError::Shape`] when the positions are not `[n_steps + 1, n_nodes, 3]`.
pub fn step_meshes(g: &mut Graph, kinematics: &Kinematics) -> Result<StepMeshes, GraphError> {
    let Kinematics { positions_m, dt_s, n_steps } = *kinematics;
    let early = slice(g, positions_m, 0, 0, n_steps, 1)?;
    let late = slice(g, positions_m, 0, 1, n_steps + 1, 1)?;
    let sum = add(g, early, late)?;
    let nodes_m = scale(g, sum, 0.5)?;
    let diff = sub(g, late, early)?;
    let inv_dt = reciprocal(g, dt_s)?;
    let velocities_m_s = mul(g, diff, inv_dt)?;
    Ok(StepMeshes { nodes_m, velocities_m_s, dt_s, n_steps })
}

/// `X_k = X_ref + Σ_c w_c(k)·d_c`: the reference nodes `[n, 3]` plus, per instant, a
/// combination of per-node displacement fields `d_c` `[n, 3]` with constant weights.
fn superpose(g: &mut Graph, nodes_ref: VarId, fields: &[(VarId, Vec<f64>)]) -> Result<VarId, GraphError> {
    let n_instants = fields.first().map_or(1, |(_, w)| w.len());
    let base = expand_dims(g, nodes_ref, 0)?;
    let mut total = None;
    for (field, weights) in fields {
        let w = g.constant(Array::new([n_instants, 1, 1], weights.clone()));
        let f = expand_dims(g, *field, 0)?;
        let term = mul(g, w, f)?;
        total = Some(match total {
            None => term,
            Some(t) => add(g, t, term)?,
        });
    }
    match total {
        Some(t) => add(g, base, t),
        None => Ok(base),
    }
}

/// A constant time step `dt_s` as a graph constant.
fn constant_dt(g: &mut Graph, dt_s: f64) -> VarId {
    g.constant(Array::scalar(dt_s))
}

/// A rigid body at rest in the body frame for `n_steps` steps of `dt_s`: with a free stream
/// switched on at `t = 0` this is the impulsive start.
///
/// # Errors
/// [`GraphError`] from building.
pub fn rigid_steady(g: &mut Graph, nodes_ref: VarId, dt_s: f64, n_steps: usize) -> Result<Kinematics, GraphError> {
    let zero = scale(g, nodes_ref, 0.0)?;
    let positions_m = superpose(g, nodes_ref, &[(zero, vec![0.0; n_steps + 1])])?;
    Ok(Kinematics { positions_m, dt_s: constant_dt(g, dt_s), n_steps })
}

/// Unit displacement field along `direction` at every one of the nodes of `nodes_ref`.
fn uniform_field(g: &mut Graph, nodes_ref: VarId, direction: [f64; 3]) -> Result<VarId, GraphError> {
    let zero = scale(g, nodes_ref, 0.0)?;
    let d = g.constant(Array::vector(direction.to_vec()));
    add(g, zero, d)
}

/// Heave along `direction` (unit): `X_k = X_ref + amplitude_m·sin(ω t_k)·direction`, with
/// `ω = 2π·frequency_hz` and `t_k = k·dt_s`.
///
/// # Errors
/// [`GraphError`] from building.
pub fn heave(
    g: &mut Graph,
    nodes_ref: VarId,
    direction: [f64; 3],
    amplitude_m: f64,
    frequency_hz: f64,
    dt_s: f64,
    n_steps: usize,
) -> Result<Kinematics, GraphError> {
    let field = uniform_field(g, nodes_ref, direction)?;
    let w: Vec<f64> = (0..=n_steps).map(|k| amplitude_m * (2.0 * PI * frequency_hz * k as f64 * dt_s).sin()).collect();
    let positions_m = superpose(g, nodes_ref, &[(field, w)])?;
    Ok(Kinematics { positions_m, dt_s: constant_dt(g, dt_s), n_steps })
}

/// Pitch about the axis through `pivot_m` along `axis` (unit): the rotation by
/// `θ_k = amplitude_rad·sin(ω t_k)`, exact (not linearized):
/// `X = p + cos θ·r + sin θ·(a × r) + (1 − cos θ)(a·r)a` with `r = X_ref − p`.
///
/// # Errors
/// [`GraphError`] from building.
#[allow(clippy::too_many_arguments)]
pub fn pitch(
    g: &mut Graph,
    nodes_ref: VarId,
    pivot_m: [f64; 3],
    axis: [f64; 3],
    amplitude_rad: f64,
    frequency_hz: f64,
    dt_s: f64,
    n_steps: usize,
) -> Result<Kinematics, GraphError> {
    let p = g.constant(Array::vector(pivot_m.to_vec()));
    let r = sub(g, nodes_ref, p)?;
    let a = g.constant(Array::vector(axis.to_vec()));
    let a_row = expand_dims(g, a, 0)?;
    let zero = scale(g, nodes_ref, 0.0)?;
    let a_rows = add(g, zero, a_row)?;
    let a_cross_r = anguilla_ops::cross(g, a_rows, r)?;
    let a_dot_r = anguilla_ops::einsum(g, "nd,d->n", &[r, a])?;
    let a_dot_r_col = expand_dims(g, a_dot_r, 1)?;
    let axial = mul(g, a_dot_r_col, a_row)?;
    let radial = sub(g, r, axial)?;
    let thetas: Vec<f64> =
        (0..=n_steps).map(|k| amplitude_rad * (2.0 * PI * frequency_hz * k as f64 * dt_s).sin()).collect();
    // X_k − X_ref = (cos θ − 1)·(r − (a·r)a) + sin θ·(a × r).
    let fields = [
        (radial, thetas.iter().map(|t| t.cos() - 1.0).collect()),
        (a_cross_r, thetas.iter().map(|t| t.sin()).collect()),
    ];
    let positions_m = superpose(g, nodes_ref, &fields)?;
    Ok(Kinematics { positions_m, dt_s: constant_dt(g, dt_s), n_steps })
}

/// Constant acceleration from rest along `direction` (unit): `X_k = X_ref + ½·a·t_k²·direction`
/// (run it in still fluid, a zero free stream).
///
/// # Errors
/// [`GraphError`] from building.
pub fn constant_acceleration(
    g: &mut Graph,
    nodes_ref: VarId,
    direction: [f64; 3],
    acceleration_m_s2: f64,
    dt_s: f64,
    n_steps: usize,
) -> Result<Kinematics, GraphError> {
    let field = uniform_field(g, nodes_ref, direction)?;
    let w: Vec<f64> = (0..=n_steps).map(|k| 0.5 * acceleration_m_s2 * (k as f64 * dt_s).powi(2)).collect();
    let positions_m = superpose(g, nodes_ref, &[(field, w)])?;
    Ok(Kinematics { positions_m, dt_s: constant_dt(g, dt_s), n_steps })
}

/// The B5 travelling wave on a body along x (nose at +x): every node moves laterally,
/// `z ← z + a(ξ)·sin(2π(ξ/λ − f t_k))` with `ξ = (x_nose − x)/L`, `a(ξ) = a_tail·(ξ + 0.03125)/1.03125`,
/// `λ = wavelength_body_lengths`, `t_k = k/(S·f)` over `cycles·S` steps (`S` steps per cycle).
/// `x_nose_m` and `length_m` are fixed numbers (taken from the reference mesh); `nodes_ref`
/// `[n, 3]`, `frequency_hz` and `a_tail_m` are graph scalars. Since `f t_k = k/S`, the positions
/// depend on `f` only through the time step `Δt = 1/(S f)`.
///
/// # Errors
/// [`GraphError`] from building.
#[allow(clippy::too_many_arguments)]
pub fn travelling_wave(
    g: &mut Graph,
    nodes_ref: VarId,
    x_nose_m: f64,
    length_m: f64,
    wavelength_body_lengths: f64,
    frequency_hz: VarId,
    a_tail_m: VarId,
    steps_per_cycle: usize,
    cycles: usize,
) -> Result<Kinematics, GraphError> {
    let n_steps = steps_per_cycle * cycles;
    let n = g.shape(nodes_ref)[0];
    let x = slice(g, nodes_ref, 1, 0, 1, 1)?;
    let x = reshape(g, x, [n])?;
    let minus_x = scale(g, x, -1.0 / length_m)?;
    let xi = anguilla_ops::shift(g, minus_x, x_nose_m / length_m)?;
    let xi_shift = anguilla_ops::shift(g, xi, 0.03125)?;
    let envelope = scale(g, xi_shift, 1.0 / 1.03125)?;
    let amplitude = mul(g, envelope, a_tail_m)?;
    // Phase 2π(ξ/λ − k/S) per instant and node: [n_instants, n].
    let phase_xi = scale(g, xi, 2.0 * PI / wavelength_body_lengths)?;
    let phase_xi = expand_dims(g, phase_xi, 0)?;
    let phase_t = g.constant(Array::new(
        [n_steps + 1, 1],
        (0..=n_steps).map(|k| -2.0 * PI * k as f64 / steps_per_cycle as f64).collect(),
    ));
    let phase = add(g, phase_xi, phase_t)?;
    let wave = anguilla_ops::sin(g, phase)?;
    let amp_row = expand_dims(g, amplitude, 0)?;
    let h = mul(g, wave, amp_row)?;
    let h = expand_dims(g, h, 2)?;
    let ez = g.constant(Array::new([1, 1, 3], vec![0.0, 0.0, 1.0]));
    let dz = mul(g, h, ez)?;
    let base = expand_dims(g, nodes_ref, 0)?;
    let positions_m = add(g, base, dz)?;
    let s_f = scale(g, frequency_hz, steps_per_cycle as f64)?;
    let dt_s = reciprocal(g, s_f)?;
    Ok(Kinematics { positions_m, dt_s, n_steps })
}
