//! Times the linear-algebra kernels B1 leans on, through compiled programs (run with
//! `cargo run --release -p anguilla-ops --example linalg_timing`): the deformation-gradient
//! contraction `"eai,eqaj->eqij"`, its transpose `"eqij,eqaj->eai"`, and `det3` (with its
//! gradient) on 16 000 × 8 matrices. Prints medians of several runs; nothing is asserted.

use anguilla_graph::{Array, Graph, Program, VarId, derivative};
use anguilla_ops::{det3, einsum};
use std::time::{Duration, Instant};

const ELEMENTS: usize = 16_000;
const POINTS: usize = 8;
const NODES: usize = 8;

fn values(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

fn median_run(p: &mut Program, reps: usize) -> Duration {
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

fn report(name: &str, t: Duration, bytes: usize) {
    let ms = t.as_secs_f64() * 1e3;
    let gbps = bytes as f64 / t.as_secs_f64() / 1e9;
    println!("{name:<34} {ms:8.3} ms   {gbps:6.2} GB/s of operands");
}

/// Median time of one streaming pass that reads `inputs` once and writes `out` once (the memory
/// floor a kernel over the same operands cannot beat).
fn memory_floor(inputs: &[&[f64]], out: &mut [f64], reps: usize) -> Duration {
    let mut t: Vec<Duration> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            let mut acc = [0.0f64; 8];
            for x in inputs {
                for c in x.chunks_exact(8) {
                    for (a, v) in acc.iter_mut().zip(c) {
                        *a += v;
                    }
                }
            }
            let s: f64 = acc.iter().sum();
            out.fill(s);
            std::hint::black_box(&mut *out);
            start.elapsed()
        })
        .collect();
    t.sort();
    t[reps / 2]
}

fn main() {
    let (e, q, a) = (ELEMENTS, POINTS, NODES);
    let mut g = Graph::new();
    let u = g.input_with("u", Array::new([e, a, 3], values(e * a * 3, 1)));
    let dn = g.input_with("dn", Array::new([e, q, a, 3], values(e * q * a * 3, 2)));
    let cbar = g.input_with("cbar", Array::new([e, q, 3, 3], values(e * q * 9, 3)));
    let f = einsum(&mut g, "eai,eqaj->eqij", &[u, dn]).expect("valid einsum");
    let ubar = einsum(&mut g, "eqij,eqaj->eai", &[cbar, dn]).expect("valid einsum");
    let fmat = g.input_with(
        "F",
        Array::new(
            [e, q, 3, 3],
            values(e * q * 9, 4)
                .iter()
                .enumerate()
                .map(|(k, v)| v * 0.1 + if k % 4 == 0 { 1.0 } else { 0.0 })
                .collect(),
        ),
    );
    let det = det3(&mut g, fmat).expect("valid det3");
    let total = g.apply1(anguilla_ops::SumTo { shape: anguilla_graph::Shape::scalar() }, &[det]).expect("valid sum");
    let grad: Vec<VarId> = derivative(&mut g, total, &[fmat]).expect("differentiable");

    let reps = 21;
    let (uv, dv, cv) = (values(e * a * 3, 1), values(e * q * a * 3, 2), values(e * q * 9, 3));
    let mut out = vec![0.0; e * q * 9];
    let floor = memory_floor(&[&uv, &dv], &mut out, reps);
    report("memory floor (read u, dn; write F)", floor, 8 * (e * a * 3 + e * q * a * 3 + e * q * 9));
    let mut out = vec![0.0; e * a * 3];
    let floor = memory_floor(&[&cv, &dv], &mut out, reps);
    report("memory floor (read F, dn; write u)", floor, 8 * (e * a * 3 + e * q * a * 3 + e * q * 9));
    let bytes_f = 8 * (e * a * 3 + e * q * a * 3 + e * q * 9);
    let mut p = Program::compile(&g, &[f]).expect("compiles");
    report("einsum eai,eqaj->eqij", median_run(&mut p, reps), bytes_f);
    let mut p = Program::compile(&g, &[ubar]).expect("compiles");
    report("einsum eqij,eqaj->eai", median_run(&mut p, reps), bytes_f);
    let mut p = Program::compile(&g, &[det]).expect("compiles");
    report("det3 (128000 matrices)", median_run(&mut p, reps), 8 * (e * q * 10));
    let mut p = Program::compile(&g, &[grad[0]]).expect("compiles");
    report("d sum(det3)/dF (128000 matrices)", median_run(&mut p, reps), 8 * (e * q * 19));
}
