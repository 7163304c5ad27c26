//! Derivative transforms: reverse mode (`vjp`, `derivative`), forward mode (`jvp`) and
//! Hessian-vector products, all producing new graph nodes so they can be applied again.

use crate::error::GraphError;
use crate::graph::Graph;
use crate::ids::{IdVec, VarId};
use crate::op::Tangent;
use crate::structural::{add_tangents, materialize};

/// Reverse mode: the cotangents of `wrt` for cotangent `seeds` on `outputs`.
///
/// Returns one entry per `wrt`; `None` means the outputs do not depend on it (symbolic zero).
/// The sweep visits only operations that lie between `wrt` and `outputs`, in reverse id order.
/// Each `wrt` variable counts as independent: when one is computed from another, the result
/// holds partial derivatives (as forward mode does).
///
/// # Errors
/// If a seed's shape differs from its output's, or a rule fails (for example
/// [`GraphError::NotDifferentiable`] from a model operation that declines second derivatives).
pub fn vjp(g: &mut Graph, outputs: &[VarId], seeds: &[VarId], wrt: &[VarId]) -> Result<Vec<Tangent>, GraphError> {
    vjp_blocked(g, outputs, seeds, wrt, &[])
}

/// Reverse mode holding the `blocked` variables fixed: no cotangent flows through them to
/// whatever they are computed from, which gives partial derivatives (used by the rules of
/// implicit operations).
///
/// # Errors
/// As [`vjp`].
pub fn vjp_blocked(
    g: &mut Graph,
    outputs: &[VarId],
    seeds: &[VarId],
    wrt: &[VarId],
    blocked: &[VarId],
) -> Result<Vec<Tangent>, GraphError> {
    check_pairs(g, "vjp", outputs, seeds)?;
    for &w in wrt.iter().chain(blocked) {
        g.check_var(w)?;
    }
    let active = g.descendants_blocked(wrt, blocked);
    let needed = g.ancestors_blocked(outputs, blocked);
    // The operations to visit are fixed before seeding: an output listed twice sums its seeds
    // with a new operation, which must not be visited (nor indexed in `active`/`needed`).
    let relevant: Vec<_> = g.op_ids().filter(|&op| active.ops[op] && needed.ops[op]).collect();
    let mut cot: IdVec<VarId, Tangent> = IdVec::filled(g.n_vars(), None);
    for (&o, &s) in outputs.iter().zip(seeds) {
        if active.vars[o] {
            cot[o] = add_tangents(g, cot[o], Some(s))?;
        }
    }
    // Every `wrt` variable is an independent variable: cotangents stop there and do not flow
    // on to whatever computes it (so several related `wrt` give partial derivatives).
    let mut is_wrt: IdVec<VarId, bool> = IdVec::filled(g.n_vars(), false);
    for &w in wrt {
        is_wrt[w] = true;
    }
    for &op in relevant.iter().rev() {
        let site = g.site(op);
        let y_bar: Vec<Tangent> = site.outputs.iter().map(|&o| if is_wrt[o] { None } else { cot[o] }).collect();
        if y_bar.iter().all(Option::is_none) {
            continue;
        }
        let wanted: Vec<bool> = site.inputs.iter().map(|&i| active.vars[i]).collect();
        let rule = g.op_arc(op);
        let x_bar = g.with_origin(op, |g| rule.vjp(g, &site, &y_bar, &wanted))?;
        if x_bar.len() != site.inputs.len() {
            return Err(GraphError::Invalid(format!(
                "{}: vjp returned {} cotangents for {} inputs",
                g.op_context(op),
                x_bar.len(),
                site.inputs.len()
            )));
        }
        for (k, (&i, t)) in site.inputs.iter().zip(x_bar).enumerate() {
            let Some(t) = t else { continue };
            if !wanted[k] {
                continue;
            }
            check_rule_shape(g, op, i, t)?;
            let sum = g.with_origin(op, |g| add_tangents(g, cot[i], Some(t)))?;
            cot[i] = sum;
        }
    }
    Ok(wrt.iter().map(|&w| cot[w]).collect())
}

/// Forward mode: the tangents of `outputs` for tangent `seeds` on `wrt`.
///
/// Returns one entry per output; `None` means it does not depend on `wrt`. A `wrt` variable that
/// is itself computed is treated as perturbed by its seed alone.
///
/// # Errors
/// As [`vjp`].
pub fn jvp(g: &mut Graph, outputs: &[VarId], wrt: &[VarId], seeds: &[VarId]) -> Result<Vec<Tangent>, GraphError> {
    jvp_blocked(g, outputs, wrt, seeds, &[])
}

/// Forward mode holding the `blocked` variables fixed (their tangents are zero whatever they
/// are computed from), for partial derivatives.
///
/// # Errors
/// As [`vjp`].
pub fn jvp_blocked(
    g: &mut Graph,
    outputs: &[VarId],
    wrt: &[VarId],
    seeds: &[VarId],
    blocked: &[VarId],
) -> Result<Vec<Tangent>, GraphError> {
    check_pairs(g, "jvp", wrt, seeds)?;
    for &o in outputs.iter().chain(blocked) {
        g.check_var(o)?;
    }
    let active = g.descendants_blocked(wrt, blocked);
    let needed = g.ancestors_blocked(outputs, blocked);
    let n_before = g.n_vars();
    let mut tan: IdVec<VarId, Tangent> = IdVec::filled(n_before, None);
    let mut seeded: IdVec<VarId, bool> = IdVec::filled(n_before, false);
    for (&w, &s) in wrt.iter().zip(seeds) {
        tan[w] = add_tangents(g, tan[w], Some(s))?;
        seeded[w] = true;
    }
    let relevant: Vec<_> = g.op_ids().filter(|&op| active.ops[op] && needed.ops[op]).collect();
    for op in relevant {
        let site = g.site(op);
        let x_dot: Vec<Tangent> = site.inputs.iter().map(|&i| tan[i]).collect();
        if x_dot.iter().all(Option::is_none) || site.outputs.iter().all(|&o| seeded[o] || !active.vars[o]) {
            continue;
        }
        let rule = g.op_arc(op);
        let y_dot = g.with_origin(op, |g| rule.jvp(g, &site, &x_dot))?;
        if y_dot.len() != site.outputs.len() {
            return Err(GraphError::Invalid(format!(
                "{}: jvp returned {} tangents for {} outputs",
                g.op_context(op),
                y_dot.len(),
                site.outputs.len()
            )));
        }
        for (&o, t) in site.outputs.iter().zip(y_dot) {
            if seeded[o] || !active.vars[o] {
                continue;
            }
            if let Some(t) = t {
                check_rule_shape(g, op, o, t)?;
            }
            tan[o] = t;
        }
    }
    Ok(outputs.iter().map(|&o| tan[o]).collect())
}

/// The gradient of the one-element variable `of` with respect to each of `wrt` (reverse mode),
/// as variables of the shapes of `wrt` (zeros where `of` does not depend on one).
///
/// # Errors
/// [`GraphError::Invalid`] if `of` has more than one element (use [`vjp`] with a seed, or a
/// Jacobian program); rule errors as in [`vjp`].
#[track_caller]
pub fn derivative(g: &mut Graph, of: VarId, wrt: &[VarId]) -> Result<Vec<VarId>, GraphError> {
    g.check_var(of)?;
    if g.shape(of).size() != 1 {
        return Err(GraphError::Invalid(format!(
            "derivative: {} has shape {}; derivative needs one element (use vjp with a seed or a jacobian program)",
            g.label(of),
            g.shape(of)
        )));
    }
    let shape = g.shape(of).clone();
    let seed = g.constant(crate::Array::filled(shape, 1.0));
    let bars = vjp(g, &[of], &[seed], wrt)?;
    Ok(bars.into_iter().zip(wrt).map(|(t, &w)| materialize(g, t, w)).collect())
}

/// Hessian-vector product of the one-element `of`: `H·v` for directions `v` (one per `wrt`),
/// computed forward-over-reverse (a `jvp` of the reverse-mode gradient).
///
/// # Errors
/// As [`derivative`] and [`jvp`].
#[track_caller]
pub fn hvp(g: &mut Graph, of: VarId, wrt: &[VarId], v: &[VarId]) -> Result<Vec<VarId>, GraphError> {
    let grads = derivative(g, of, wrt)?;
    let tangents = jvp(g, &grads, wrt, v)?;
    Ok(tangents.into_iter().zip(wrt).map(|(t, &w)| materialize(g, t, w)).collect())
}

fn check_pairs(g: &Graph, what: &str, vars: &[VarId], seeds: &[VarId]) -> Result<(), GraphError> {
    if vars.len() != seeds.len() {
        return Err(GraphError::Invalid(format!("{what}: {} variables but {} seeds", vars.len(), seeds.len())));
    }
    for (&v, &s) in vars.iter().zip(seeds) {
        g.check_var(v)?;
        g.check_var(s)?;
        if g.shape(v) != g.shape(s) {
            return Err(GraphError::Invalid(format!(
                "{what}: seed {} has shape {} but {} has shape {}",
                g.label(s),
                g.shape(s),
                g.label(v),
                g.shape(v)
            )));
        }
    }
    Ok(())
}

fn check_rule_shape(g: &Graph, op: crate::OpId, primal: VarId, t: VarId) -> Result<(), GraphError> {
    g.check_var(t)?;
    if g.shape(primal) != g.shape(t) {
        return Err(GraphError::RuleShape {
            context: g.op_context(op),
            expected: g.shape(primal).to_string(),
            found: g.shape(t).to_string(),
        });
    }
    Ok(())
}
