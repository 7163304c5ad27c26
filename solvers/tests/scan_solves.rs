//! Solves inside time loops: a dense linear solve and an implicit operation in a `scan` body,
//! derivatives through the whole loop in both modes against central finite differences, the
//! number of factorizations the reverse sweep performs, and a growing buffer carried with a
//! mask (a wake that gains one row per step, with static shapes).

use anguilla_graph::{
    Array, CheckOptions, Graph, GraphError, JacobianProgram, Mode, Program, ScanOptions, StepOutputs, VarId,
    check_derivatives, derivative, implicit, scan,
};
use anguilla_ops::{add, exp, expand_dims, mat_vec, mul, outer, powi, scale, sin, solve, square, sub, sum_all, tanh};
use anguilla_solvers::implicit_options;

fn values(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

/// A dense, well-conditioned influence-like matrix `n·I/2 + s·exp(−(c_i − c_j)²)` built on the
/// graph from coordinates `c` (n,) and a scalar `s`.
fn influence(g: &mut Graph, c: VarId, s: VarId, n: usize) -> Result<VarId, GraphError> {
    let ci = expand_dims(g, c, 1)?;
    let cj = expand_dims(g, c, 0)?;
    let d = sub(g, ci, cj)?;
    let d2 = square(g, d)?;
    let nd2 = scale(g, d2, -1.0)?;
    let k = exp(g, nd2)?;
    let sk = mul(g, k, s)?;
    let mut eye = vec![0.0; n * n];
    for i in 0..n {
        eye[i * n + i] = 0.5 * n as f64 + 1.0;
    }
    let diag = g.constant(Array::new([n, n], eye));
    add(g, sk, diag)
}

/// A loop whose step solves `A(c, s_t)·q_next = q + s_t·sin(c)` densely; per-step output `Σ q²`.
/// Returns the graph, its inputs (q0, s, c) and the outputs (final q, stacked Σ q²).
fn dense_solve_loop(n: usize, steps: usize, options: ScanOptions) -> (Graph, [VarId; 3], Vec<VarId>) {
    let mut g = Graph::new();
    let q0 = g.input_with("q0", Array::vector(values(n, 1)));
    let s = g.input_with("s", Array::vector((0..steps).map(|t| 1.0 + 0.3 * (t as f64).sin()).collect()));
    let c = g.input_with("c", Array::vector(values(n, 2).iter().map(|v| 1.5 * v).collect()));
    let outs = scan(
        &mut g,
        &[q0],
        &[s],
        &[c],
        steps,
        |g, carry, x, p| {
            let (q, s, c) = (carry[0], x[0], p[0]);
            let a = influence(g, c, s, n)?;
            let sc = sin(g, c)?;
            let f = mul(g, sc, s)?;
            let b = add(g, q, f)?;
            let q_next = solve(g, a, b)?;
            let q2 = square(g, q_next)?;
            let y = sum_all(g, q2)?;
            Ok(StepOutputs { carry: vec![q_next], outputs: vec![y] })
        },
        options,
    )
    .unwrap();
    (g, [q0, s, c], outs)
}

#[test]
fn a_dense_solve_in_a_loop_has_correct_derivatives_in_both_modes() {
    for checkpoints in [usize::MAX, 2] {
        let (g, inputs, outs) = dense_solve_loop(5, 6, ScanOptions::new("dense", checkpoints));
        let r = check_derivatives(&g, &outs, &inputs, &[], &CheckOptions::rtol(1e-6)).unwrap();
        assert!(r.passed, "checkpoints {checkpoints}\n{r}");
    }
}

/// `linear_solve_factorizations` of one run of a program computing `of`.
fn factorizations(g: &Graph, of: &[VarId]) -> (u64, Program) {
    let mut p = Program::compile(g, of).unwrap();
    p.run().unwrap();
    (p.counter("linear_solve_factorizations"), p)
}

#[test]
fn the_reverse_sweep_reuses_the_forward_factorizations_when_every_step_is_stored() {
    let steps = 7;
    // Every step stored, states kept: the gradient costs the forward sweep's factorizations only.
    let (mut g, [_, _, c], outs) = dense_solve_loop(6, steps, ScanOptions::new("stored", usize::MAX));
    let j = sum_all(&mut g, outs[1]).unwrap();
    let grad = derivative(&mut g, j, &[c]).unwrap()[0];
    let (forward, _) = factorizations(&g, &[j]);
    assert_eq!(forward, steps as u64, "one factorization per step");
    let (gradient, p) = factorizations(&g, &[j, grad]);
    assert_eq!(gradient, steps as u64, "the reverse sweep factorizes nothing");
    assert_eq!(p.counter("scan_recomputed_steps"), 0, "nor recomputes a step");
    // Primal solve and adjoint solve of every reverse step reuse the forward sweep's factors.
    assert_eq!(p.counter("linear_solve_reuses"), 2 * steps as u64);
    // Only the gradient requested: the reverse sweep runs its own forward sweep first.
    let (alone, p) = factorizations(&g, &[grad]);
    assert_eq!(alone, steps as u64);
    assert_eq!(p.counter("scan_recomputed_steps"), steps as u64);

    // States not kept: one factorization per reverse step, which its adjoint solve shares.
    let (mut g, [_, _, c], outs) =
        dense_solve_loop(6, steps, ScanOptions { keep_step_states: false, ..ScanOptions::new("carries", usize::MAX) });
    let j = sum_all(&mut g, outs[1]).unwrap();
    let grad = derivative(&mut g, j, &[c]).unwrap()[0];
    let (gradient, _) = factorizations(&g, &[j, grad]);
    assert_eq!(gradient, 2 * steps as u64);

    // Checkpointed: forward, the recomputed steps, and one per reverse step.
    let (mut g, [_, _, c], outs) = dense_solve_loop(6, steps, ScanOptions::new("checkpointed", 2));
    let j = sum_all(&mut g, outs[1]).unwrap();
    let grad = derivative(&mut g, j, &[c]).unwrap()[0];
    let (gradient, p) = factorizations(&g, &[j, grad]);
    let recomputed = p.counter("scan_recomputed_steps");
    assert!(recomputed > 0);
    assert_eq!(gradient, steps as u64 + recomputed + steps as u64);
}

#[test]
fn stored_and_recomputed_reverse_sweeps_agree_bitwise_and_across_runs() {
    let gradient_of = |options: ScanOptions| {
        let (mut g, [_, _, c], outs) = dense_solve_loop(6, 5, options);
        let j = sum_all(&mut g, outs[1]).unwrap();
        let grad = derivative(&mut g, j, &[c]).unwrap()[0];
        let mut p = Program::compile(&g, &[j, grad]).unwrap();
        p.run().unwrap();
        let first = p.get(grad).unwrap().to_vec();
        // A second run with a changed coordinate must not reuse the first run's factors.
        let c_values: Vec<f64> = values(6, 2).iter().map(|v| 1.5 * v + 0.01).collect();
        p.set(c, &c_values).unwrap();
        p.run().unwrap();
        let second = p.get(grad).unwrap().to_vec();
        (first, second)
    };
    let stored = gradient_of(ScanOptions::new("stored", usize::MAX));
    let carries = gradient_of(ScanOptions { keep_step_states: false, ..ScanOptions::new("carries", usize::MAX) });
    let checkpointed = gradient_of(ScanOptions::new("checkpointed", 2));
    assert_eq!(stored, carries);
    assert_eq!(stored, checkpointed);
    assert_ne!(stored.0, stored.1);
}

#[test]
fn a_reverse_jacobian_program_over_the_loop_reuses_the_forward_sweep_for_every_row() {
    let steps = 4;
    let (g, [q0, s, c], outs) = dense_solve_loop(5, steps, ScanOptions::new("rows", usize::MAX));
    let mut jac = JacobianProgram::new(&g, &outs[1..], &[q0, s, c], Mode::Reverse).unwrap();
    let j = jac.evaluate().unwrap();
    assert_eq!(j.rows, steps);
    assert_eq!(jac.program_mut().counter("linear_solve_factorizations"), steps as u64);
}

/// A loop whose step solves the implicit, dense, nonlinear system
/// `A(c)·y + 0.1·y³ − (q + s_t·tanh(c)) = 0` for `y` by Newton and carries `q ← y/2`.
fn implicit_loop(n: usize, steps: usize, checkpoints: usize) -> (Graph, [VarId; 3], Vec<VarId>) {
    let mut g = Graph::new();
    let q0 = g.input_with("q0", Array::vector(values(n, 3)));
    let s = g.input_with("s", Array::vector((0..steps).map(|t| 0.8 + 0.2 * (t as f64).cos()).collect()));
    let c = g.input_with("c", Array::vector(values(n, 4)));
    let outs = scan(
        &mut g,
        &[q0],
        &[s],
        &[c],
        steps,
        |g, carry, x, p| {
            let one = g.scalar(1.0);
            let a = influence(g, p[0], one, n)?;
            let tc = tanh(g, p[0])?;
            let f = mul(g, tc, x[0])?;
            let b = add(g, carry[0], f)?;
            let y = implicit(
                g,
                &[a, b],
                &[Array::zeros([n])],
                |r, y, p| {
                    let ay = mat_vec(r, p[0], y[0])?;
                    let y3 = powi(r, y[0], 3)?;
                    let cubic = scale(r, y3, 0.1)?;
                    let lhs = add(r, ay, cubic)?;
                    Ok(vec![sub(r, lhs, p[1])?])
                },
                implicit_options("dense_cubic"),
            )?[0];
            let next = scale(g, y, 0.5)?;
            let y2 = square(g, y)?;
            let out = sum_all(g, y2)?;
            Ok(StepOutputs { carry: vec![next], outputs: vec![out] })
        },
        ScanOptions::new("implicit_loop", checkpoints),
    )
    .unwrap();
    (g, [q0, s, c], outs)
}

#[test]
fn an_implicit_operation_in_a_loop_has_correct_derivatives_in_both_modes() {
    for checkpoints in [usize::MAX, 2] {
        let (g, inputs, outs) = implicit_loop(4, 5, checkpoints);
        let r = check_derivatives(&g, &outs, &inputs, &[], &CheckOptions::rtol(1e-5)).unwrap();
        assert!(r.passed, "checkpoints {checkpoints}\n{r}");
    }
}

#[test]
fn a_dense_implicit_residual_assembles_its_jacobian_from_local_einsum_jacobians() {
    let (mut g, [_, _, c], outs) = implicit_loop(6, 3, usize::MAX);
    let j = sum_all(&mut g, outs[1]).unwrap();
    let grad = derivative(&mut g, j, &[c]).unwrap()[0];
    let mut p = Program::compile(&g, &[j, grad]).unwrap();
    p.run().unwrap();
    assert!(p.counter("newton_iterations") > 0);
    assert_eq!(p.counter("jacobian_colors"), 0, "no tangent runs: mat_vec provides its local jacobian");
    // The adjoint of every step reuses the factorization at its solution.
    assert_eq!(p.counter("factorizations_in_adjoint"), 0);
}

/// A wake-like buffer: `n_max` rows of `k` values, row `t` written at step `t` by a one-hot
/// outer product, older rows (masked) convected by a nonlinear velocity; per-step output the
/// masked sum of `sin` of the buffer, so rows not yet written must not contribute.
fn growing_buffer_loop(n_max: usize, k: usize, steps: usize, checkpoints: usize) -> (Graph, [VarId; 2], Vec<VarId>) {
    let mut g = Graph::new();
    let w0 = g.input_with("w0", Array::new([n_max, k], values(n_max * k, 7)));
    let p = g.input_with("p", Array::vector(values(k, 8)));
    let mut onehot = vec![0.0; steps * n_max];
    let mut mask = vec![0.0; steps * n_max];
    for t in 0..steps {
        onehot[t * n_max + t] = 1.0;
        for r in 0..=t {
            mask[t * n_max + r] = 1.0;
        }
    }
    let onehot = g.constant(Array::new([steps, n_max], onehot));
    let mask = g.constant(Array::new([steps, n_max], mask));
    let outs = scan(
        &mut g,
        &[w0],
        &[onehot, mask],
        &[p],
        steps,
        |g, carry, x, params| {
            let (w, e_t, m_t, p) = (carry[0], x[0], x[1], params[0]);
            let m_col = expand_dims(g, m_t, 1)?;
            // Rows already shed move with a velocity depending on themselves and p.
            let v = mul(g, w, p)?;
            let v = tanh(g, v)?;
            let dv = mul(g, v, m_col)?;
            let dv = scale(g, dv, 0.1)?;
            let moved = add(g, w, dv)?;
            // Row t (zero before, as the buffer starts with rows the mask hides) is replaced by
            // the new row: w ← w·(1 − e_t) + e_t ⊗ row.
            let row = sin(g, p)?;
            let keep = scale(g, e_t, -1.0)?;
            let keep = anguilla_ops::shift(g, keep, 1.0)?;
            let keep = expand_dims(g, keep, 1)?;
            let kept = mul(g, moved, keep)?;
            let written = outer(g, e_t, row)?;
            let next = add(g, kept, written)?;
            let m_after = expand_dims(g, m_t, 1)?;
            let s = sin(g, next)?;
            let masked = mul(g, s, m_after)?;
            let out = sum_all(g, masked)?;
            Ok(StepOutputs { carry: vec![next], outputs: vec![out] })
        },
        ScanOptions::new("wake", checkpoints),
    )
    .unwrap();
    (g, [w0, p], outs)
}

#[test]
fn a_preallocated_masked_buffer_grows_one_row_per_step_with_correct_derivatives() {
    let (n_max, k, steps) = (6, 3, 5);
    let (g, inputs, outs) = growing_buffer_loop(n_max, k, steps, usize::MAX);
    let mut p = Program::compile(&g, &outs).unwrap();
    p.run().unwrap();
    let w = p.get(outs[0]).unwrap().to_vec();
    // Rows never written keep their initial values; written rows start at sin(p).
    let w0 = values(n_max * k, 7);
    for r in steps..n_max {
        assert_eq!(&w[r * k..(r + 1) * k], &w0[r * k..(r + 1) * k], "row {r} was never written");
    }
    let pv = values(k, 8);
    for j in 0..k {
        assert_eq!(w[(steps - 1) * k + j], pv[j].sin(), "the last row is exactly the new one");
    }
    for checkpoints in [usize::MAX, 2] {
        let (g, inputs, outs) = growing_buffer_loop(n_max, k, steps, checkpoints);
        let r = check_derivatives(&g, &outs, &inputs, &[], &CheckOptions::rtol(1e-6)).unwrap();
        assert!(r.passed, "checkpoints {checkpoints}\n{r}");
        // Every row an output sees was written before it was seen: the initial buffer does
        // not reach the outputs at all, and reaches the final buffer only in rows never written.
        let jac = JacobianProgram::new(&g, &outs, &inputs[..1], Mode::Reverse).unwrap().evaluate().unwrap();
        for i in 0..jac.rows {
            for j in 0..jac.cols {
                let want = if i < n_max * k && i == j && i >= steps * k { 1.0 } else { 0.0 };
                assert_eq!(jac.get(i, j), want, "d output[{i}] / d w0[{j}]");
            }
        }
    }
    let _ = inputs;
}
