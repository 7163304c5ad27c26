// The numbers of the rod's conduction operation: the face flux with its partial derivatives,
// and the loops over faces that the operation and its rule operations run. Nothing here knows
// about graphs except the shapes it checks and the dependence it declares.

use anguilla_graph::{Dependence, EvalError, Shape, ShapeError};

/// Temperature-dependent conductivity `k(T) = k0·(1 + β·T)`, `T` the temperature rise (K).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conductivity {
    /// Conductivity at zero rise, W/(m·K).
    pub k0_w_per_m_k: f64,
    /// Relative growth of the conductivity per kelvin of rise, 1/K.
    pub beta_per_k: f64,
}

/// The flux through one face and its partial derivatives.
pub struct FaceFlux {
    /// Flux from the left node to the right one, W.
    pub q_w: f64,
    /// `∂q/∂T_left`, W/K.
    pub dq_dleft: f64,
    /// `∂q/∂T_right`, W/K.
    pub dq_dright: f64,
    /// `∂q/∂A`, W/m².
    pub dq_darea: f64,
}

/// The flux `q_f = k(T̄)·A_f·(T_f − T_{f+1})/Δx` through face `f`, `T̄` the mean of its two
/// nodes, with its partials.
///
/// # Errors
/// A domain error naming the face when the conductivity there is not positive.
pub fn face_flux(law: Conductivity, dx_m: f64, t_k: &[f64], area_m2: &[f64], f: usize) -> Result<FaceFlux, EvalError> {
    let Conductivity { k0_w_per_m_k: k0, beta_per_k: beta } = law;
    let (left, right) = (t_k[f], t_k[f + 1]);
    let k = k0 * (1.0 + beta * 0.5 * (left + right));
    if k.is_nan() || k <= 0.0 {
        return Err(EvalError::domain(format!(
            "face {f}: conductivity {k:e} W/(m·K) at rises {left} K and {right} K is not positive"
        )));
    }
    let dk_dt = 0.5 * k0 * beta; // the same for both nodes of the face
    let g_m = area_m2[f] / dx_m;
    let drop_k = left - right;
    Ok(FaceFlux {
        q_w: k * g_m * drop_k,
        dq_dleft: (dk_dt * drop_k + k) * g_m,
        dq_dright: (dk_dt * drop_k - k) * g_m,
        dq_darea: k * drop_k / dx_m,
    })
}

/// `c_i = q_{i−1} − q_i`: the net heat conducted into each node, W.
///
/// # Errors
/// As [`face_flux`].
pub fn conduction(
    law: Conductivity,
    dx_m: f64,
    t_k: &[f64],
    area_m2: &[f64],
    c_w: &mut [f64],
) -> Result<(), EvalError> {
    c_w.fill(0.0);
    for f in 0..area_m2.len() {
        let q_w = face_flux(law, dx_m, t_k, area_m2, f)?.q_w;
        c_w[f] -= q_w;
        c_w[f + 1] += q_w;
    }
    Ok(())
}

/// `ċ_i = q̇_{i−1} − q̇_i` with `q̇_f = ∂q/∂T_f·Ṫ_f + ∂q/∂T_{f+1}·Ṫ_{f+1} + ∂q/∂A_f·Ȧ_f`.
///
/// # Errors
/// As [`face_flux`].
pub fn conduction_jvp(
    law: Conductivity,
    dx_m: f64,
    t_k: &[f64],
    area_m2: &[f64],
    t_dot: &[f64],
    area_dot: &[f64],
    c_dot: &mut [f64],
) -> Result<(), EvalError> {
    c_dot.fill(0.0);
    for f in 0..area_m2.len() {
        let q = face_flux(law, dx_m, t_k, area_m2, f)?;
        let q_dot = q.dq_dleft * t_dot[f] + q.dq_dright * t_dot[f + 1] + q.dq_darea * area_dot[f];
        c_dot[f] -= q_dot;
        c_dot[f + 1] += q_dot;
    }
    Ok(())
}

/// With `q̄_f = c̄_{f+1} − c̄_f`: `T̄_f += ∂q/∂T_f·q̄_f`, `T̄_{f+1} += ∂q/∂T_{f+1}·q̄_f`,
/// `Ā_f = ∂q/∂A_f·q̄_f` (each only when asked for; both are overwritten).
///
/// # Errors
/// As [`face_flux`].
pub fn conduction_vjp(
    law: Conductivity,
    dx_m: f64,
    t_k: &[f64],
    area_m2: &[f64],
    c_bar: &[f64],
    mut t_bar: Option<&mut [f64]>,
    mut area_bar: Option<&mut [f64]>,
) -> Result<(), EvalError> {
    if let Some(t_bar) = t_bar.as_deref_mut() {
        t_bar.fill(0.0);
    }
    for f in 0..area_m2.len() {
        let q = face_flux(law, dx_m, t_k, area_m2, f)?;
        let q_bar = c_bar[f + 1] - c_bar[f];
        if let Some(t_bar) = t_bar.as_deref_mut() {
            t_bar[f] += q.dq_dleft * q_bar;
            t_bar[f + 1] += q.dq_dright * q_bar;
        }
        if let Some(area_bar) = area_bar.as_deref_mut() {
            area_bar[f] = q.dq_darea * q_bar;
        }
    }
    Ok(())
}

/// Checks `T` is `(n,)` with n ≥ 2 and `A` is `(n − 1,)`; returns n.
///
/// # Errors
/// A shape error saying what was expected and what was found.
pub fn rod_shapes(t: &Shape, area: &Shape) -> Result<usize, ShapeError> {
    let n = match t.dims() {
        [n] if *n >= 2 => *n,
        _ => return Err(ShapeError::new(format!("T must have shape (n,) with n ≥ 2, found {t}"))),
    };
    if area.dims() != [n - 1] {
        return Err(ShapeError::new(format!("A must have shape ({},) for {n} nodes, found {area}", n - 1)));
    }
    Ok(n)
}

/// Which elements each `c_i` depends on: nodes `i − 1..=i + 1` of `T` (`input` 0), faces
/// `i − 1` and `i` of `A` (`input` 1).
pub fn rod_pattern(input: usize, n: usize) -> Dependence {
    let (mut row_starts, mut cols) = (vec![0], Vec::new());
    for i in 0..n {
        let last = if input == 0 { (i + 1).min(n - 1) } else { i.min(n - 2) };
        cols.extend(i.saturating_sub(1)..=last);
        row_starts.push(cols.len());
    }
    Dependence::Pattern { row_starts, cols }
}

/// The values of `∂c/∂T` (`input` 0) or `∂c/∂A` (`input` 1), row by row in the order of
/// [`rod_pattern`].
///
/// # Errors
/// As [`face_flux`].
pub fn conduction_local_jacobian(
    law: Conductivity,
    dx_m: f64,
    input: usize,
    t_k: &[f64],
    area_m2: &[f64],
    values: &mut [f64],
) -> Result<(), EvalError> {
    let n = t_k.len();
    let mut k = 0;
    let mut push = |v: f64| {
        values[k] = v;
        k += 1;
    };
    for i in 0..n {
        let before = if i > 0 { Some(face_flux(law, dx_m, t_k, area_m2, i - 1)?) } else { None };
        let after = if i + 1 < n { Some(face_flux(law, dx_m, t_k, area_m2, i)?) } else { None };
        if input == 0 {
            if let Some(b) = &before {
                push(b.dq_dleft);
            }
            push(before.as_ref().map_or(0.0, |b| b.dq_dright) - after.as_ref().map_or(0.0, |a| a.dq_dleft));
            if let Some(a) = &after {
                push(-a.dq_dright);
            }
        } else {
            if let Some(b) = &before {
                push(b.dq_darea);
            }
            if let Some(a) = &after {
                push(-a.dq_darea);
            }
        }
    }
    Ok(())
}
