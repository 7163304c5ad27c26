//! Test support for operation authors: `check_op` runs every check an operation must pass.

use crate::array::{Array, ArrayMut, ArrayRef};
use crate::autodiff::{jvp, vjp};
use crate::check::{CheckOptions, SplitMix, check_derivatives};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::op::{EvalCtx, Op, RunSettings};
use crate::program::Program;
use std::sync::Arc;

/// Tolerances for [`check_op`].
#[derive(Clone, Debug, PartialEq)]
pub struct Tol {
    /// Relative tolerance of the finite-difference comparisons.
    pub rtol: f64,
    /// Also check second derivatives (the rules' own rules); off for model operations that
    /// decline them.
    pub second_order: bool,
    /// Seed of the random seeds and directions.
    pub seed: u64,
}

impl Default for Tol {
    fn default() -> Self {
        Tol { rtol: 1e-6, second_order: true, seed: 7 }
    }
}

/// Random values in [-1, 1] from a seed, for test inputs.
pub fn random_values(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix(seed);
    (0..n).map(|_| rng.next_signed()).collect()
}

/// Checks an operation at the given input values:
/// - the compiled program gives bitwise the same outputs as calling `evaluate` directly, with
///   the shapes `infer` promised;
/// - `jvp` and `vjp` against central finite differences, and against each other by the
///   dot-product test;
/// - second order: the Jacobians of `vjp(ȳ)` and `jvp(ẋ)` for fixed random seeds against
///   finite differences of those first derivatives.
///
/// # Errors
/// A readable report of the first failing check.
pub fn check_op<O: Op>(op: O, inputs: &[Array], tol: Tol) -> Result<(), String> {
    let op: Arc<dyn Op> = Arc::new(op);
    let name = op.name();
    let mut g = Graph::new();
    let xs: Vec<VarId> = inputs.iter().enumerate().map(|(k, a)| g.input_with(&format!("x{k}"), a.clone())).collect();
    let ys = g.apply_shared(op.clone(), &xs).map_err(|e| format!("{name}: building failed: {e}"))?;

    // Program against a direct call of `evaluate`.
    let mut program = Program::compile(&g, &ys).map_err(|e| format!("{name}: compile failed: {e}"))?;
    program.run().map_err(|e| format!("{name}: run failed: {e}"))?;
    let settings = RunSettings::default();
    let in_shapes: Vec<_> = inputs.iter().map(|a| a.shape.clone()).collect();
    let mut scratch = vec![0.0; op.scratch_len(&in_shapes)];
    let mut direct: Vec<Array> = ys.iter().map(|&y| Array::zeros(g.shape(y).clone())).collect();
    {
        let views: Vec<ArrayRef<'_>> = inputs.iter().map(|a| a.view()).collect();
        let mut outs: Vec<ArrayMut<'_>> =
            direct.iter_mut().map(|a| ArrayMut { data: &mut a.data, shape: &a.shape }).collect();
        let mut state = op.new_state();
        let mut ctx = match state.as_deref_mut() {
            Some(s) => EvalCtx::with_state(&settings, &mut scratch, s),
            None => EvalCtx::detached(&settings, &mut scratch),
        };
        op.evaluate(&views, &mut outs, &mut ctx).map_err(|e| format!("{name}: evaluate failed: {e}"))?;
    }
    for (k, &y) in ys.iter().enumerate() {
        let p = program.get(y).map_err(|e| e.to_string())?;
        if p.iter().zip(&direct[k].data).any(|(a, b)| a.to_bits() != b.to_bits()) {
            return Err(format!("{name}: output {k} of the program differs from a direct evaluate"));
        }
    }

    let opts = CheckOptions { rtol: tol.rtol, seed: tol.seed, ..CheckOptions::default() };
    let at: Vec<(VarId, &[f64])> = xs.iter().zip(inputs).map(|(&x, a)| (x, a.data.as_slice())).collect();
    let report = check_derivatives(&g, &ys, &xs, &at, &opts).map_err(|e| format!("{name}: check failed: {e}"))?;
    if !report.passed {
        return Err(format!("{name}: first derivatives\n{report}"));
    }
    if !tol.second_order {
        return Ok(());
    }

    // Second order through the reverse rule: d/dx of vjp(x; ȳ) for a fixed ȳ.
    let mut seed = tol.seed.wrapping_mul(31).wrapping_add(1);
    let ybars: Vec<VarId> = ys
        .iter()
        .map(|&y| {
            seed = seed.wrapping_add(1);
            let shape = g.shape(y).clone();
            let values = random_values(shape.size(), seed);
            g.constant(Array::new(shape, values))
        })
        .collect();
    let xbars = vjp(&mut g, &ys, &ybars, &xs).map_err(|e| format!("{name}: vjp failed: {e}"))?;
    let xbars: Vec<VarId> = xbars.into_iter().flatten().collect();
    if !xbars.is_empty() {
        let report = check_derivatives(&g, &xbars, &xs, &at, &opts)
            .map_err(|e| format!("{name}: second-order check failed: {e}"))?;
        if !report.passed {
            return Err(format!("{name}: second derivatives through vjp\n{report}"));
        }
    }
    // Second order through the forward rule: d/dx of jvp(x; ẋ) for a fixed ẋ.
    let xdots: Vec<VarId> = xs
        .iter()
        .map(|&x| {
            seed = seed.wrapping_add(1);
            let shape = g.shape(x).clone();
            let values = random_values(shape.size(), seed);
            g.constant(Array::new(shape, values))
        })
        .collect();
    let ydots = jvp(&mut g, &ys, &xs, &xdots).map_err(|e| format!("{name}: jvp failed: {e}"))?;
    let ydots: Vec<VarId> = ydots.into_iter().flatten().collect();
    if !ydots.is_empty() {
        let report = check_derivatives(&g, &ydots, &xs, &at, &opts)
            .map_err(|e| format!("{name}: second-order check failed: {e}"))?;
        if !report.passed {
            return Err(format!("{name}: second derivatives through jvp\n{report}"));
        }
    }
    Ok(())
}
