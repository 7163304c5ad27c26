//! Times a time loop whose body does one dense linear solve per step, the shape of an unsteady
//! panel method: an `n × n` influence-like matrix built from coordinates `c` (a parameter) and a
//! per-step factor, `A = n·I + s_t·exp(−(c_i − c_j)²)`, the carried state solved
//! `q ← A⁻¹(q + s_t·sin c)`, and the objective `Σ_t Σ_i q_i²`. Prints the forward time, the
//! gradient time (objective and `∂J/∂c` in one program) and their ratio, for all steps stored
//! and for a few checkpoints, with the factorization counters where the program reports them.
//!
//! Run with `cargo run --release -p anguilla-ops --example scan_solve_timing [n] [steps]`
//! (defaults 456 and 30). Nothing is asserted.

use anguilla_graph::{Array, Graph, GraphError, Program, ScanOptions, StepOutputs, VarId, derivative, scan};
use anguilla_ops::{add, exp, expand_dims, mul, sin, solve, square, sub, sum_all};
use std::time::{Duration, Instant};

fn values(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

/// One step: `q ← A(c, s)⁻¹ (q + s·sin c)`, output `Σ q²`.
fn body(g: &mut Graph, carry: &[VarId], x: &[VarId], p: &[VarId], n: usize) -> Result<StepOutputs, GraphError> {
    let (q, s, c) = (carry[0], x[0], p[0]);
    let ci = expand_dims(g, c, 1)?;
    let cj = expand_dims(g, c, 0)?;
    let d = sub(g, ci, cj)?;
    let d2 = square(g, d)?;
    let nd2 = anguilla_ops::scale(g, d2, -1.0)?;
    let k = exp(g, nd2)?;
    let sk = mul(g, k, s)?;
    let mut eye = vec![0.0; n * n];
    for i in 0..n {
        eye[i * n + i] = n as f64;
    }
    let diag = g.constant(Array::new([n, n], eye));
    let a = add(g, sk, diag)?;
    let sc = sin(g, c)?;
    let f = mul(g, sc, s)?;
    let b = add(g, q, f)?;
    let q_next = solve(g, a, b)?;
    let q2 = square(g, q_next)?;
    let y = sum_all(g, q2)?;
    Ok(StepOutputs { carry: vec![q_next], outputs: vec![y] })
}

fn median(p: &mut Program, reps: usize) -> Duration {
    p.run().expect("program runs");
    let mut t: Vec<Duration> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            p.run().expect("program runs");
            start.elapsed()
        })
        .collect();
    t.sort();
    t[reps / 2]
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().expect("n and steps are integers")).collect();
    let n = args.first().copied().unwrap_or(456);
    let steps = args.get(1).copied().unwrap_or(30);
    for checkpoints in [usize::MAX, 6] {
        let mut g = Graph::new();
        let q0 = g.input_with("q0", Array::vector(values(n, 1)));
        let s = g.input_with("s", Array::vector((0..steps).map(|t| 1.0 + 0.1 * (t as f64).sin()).collect()));
        let c = g.input_with("c", Array::vector(values(n, 2).iter().map(|v| 3.0 * v).collect()));
        let outs = scan(
            &mut g,
            &[q0],
            &[s],
            &[c],
            steps,
            |g, carry, x, p| body(g, carry, x, p, n),
            ScanOptions::new("loop", checkpoints),
        )
        .expect("loop builds");
        let j = sum_all(&mut g, outs[1]).expect("objective builds");
        let grad = derivative(&mut g, j, &[c]).expect("gradient builds")[0];
        let mut forward = Program::compile(&g, &[j]).expect("forward compiles");
        let mut gradient = Program::compile(&g, &[j, grad]).expect("gradient compiles");
        let reps = 3;
        let tf = median(&mut forward, reps);
        let tg = median(&mut gradient, reps);

        let label = if checkpoints == usize::MAX {
            "all steps stored".to_string()
        } else {
            format!("{checkpoints} checkpoints")
        };
        println!(
            "n = {n}, {steps} steps, {label}: forward {:.1} ms, gradient {:.1} ms, ratio {:.2}",
            tf.as_secs_f64() * 1e3,
            tg.as_secs_f64() * 1e3,
            tg.as_secs_f64() / tf.as_secs_f64()
        );
        // Counters of one run (a fresh program: they sum over runs).
        let mut once = Program::compile(&g, &[j, grad]).expect("gradient compiles");
        once.run().expect("program runs");
        let counters: Vec<String> = once.counters().iter().map(|(k, v)| format!("{k} {v}")).collect();
        println!("  gradient program counters of one run: {}", counters.join(", "));
        let mut fwd_once = Program::compile(&g, &[j]).expect("forward compiles");
        fwd_once.run().expect("program runs");
        let counters: Vec<String> = fwd_once.counters().iter().map(|(k, v)| format!("{k} {v}")).collect();
        println!("  forward program counters of one run: {}", counters.join(", "));
    }
}
