//! A second derivative of a 20-variable scalar function built from the operations, against a
//! hand-written Hessian.

use anguilla_graph::{Array, Graph, JacobianProgram, Mode, VarId, derivative};
use anguilla_ops as ops;

const N: usize = 20;

/// f(x) = Σ_{i<19} [100 (x_{i+1} − x_i²)² + (1 − x_i)²] + Σ_i exp(x_i x_{i+1 mod 20} / 10),
/// built from scalar inputs.
fn build(g: &mut Graph, x0: &[f64]) -> (Vec<VarId>, VarId) {
    let x: Vec<VarId> = (0..N).map(|i| g.input_with(&format!("x{i}"), Array::scalar(x0[i]))).collect();
    let mut terms = Vec::new();
    for i in 0..N - 1 {
        let xi2 = ops::square(g, x[i]).unwrap();
        let d = ops::sub(g, x[i + 1], xi2).unwrap();
        let d2 = ops::square(g, d).unwrap();
        let a = ops::scale(g, d2, 100.0).unwrap();
        let one = g.scalar(1.0);
        let e = ops::sub(g, one, x[i]).unwrap();
        let e2 = ops::square(g, e).unwrap();
        terms.push(ops::add(g, a, e2).unwrap());
    }
    for i in 0..N {
        let p = ops::mul(g, x[i], x[(i + 1) % N]).unwrap();
        let q = ops::scale(g, p, 0.1).unwrap();
        terms.push(ops::exp(g, q).unwrap());
    }
    let mut f = terms[0];
    for &t in &terms[1..] {
        f = ops::add(g, f, t).unwrap();
    }
    (x, f)
}

fn hand_hessian(x: &[f64]) -> Vec<f64> {
    let mut h = vec![0.0; N * N];
    let mut add = |i: usize, j: usize, v: f64| h[i * N + j] += v;
    for i in 0..N - 1 {
        // 100 (x_{i+1} − x_i²)²: ∂²/∂x_i² = 1200 x_i² − 400 x_{i+1}, ∂²/∂x_i∂x_{i+1} = −400 x_i,
        // ∂²/∂x_{i+1}² = 200; (1 − x_i)²: ∂²/∂x_i² = 2.
        add(i, i, 1200.0 * x[i] * x[i] - 400.0 * x[i + 1] + 2.0);
        add(i, i + 1, -400.0 * x[i]);
        add(i + 1, i, -400.0 * x[i]);
        add(i + 1, i + 1, 200.0);
    }
    for i in 0..N {
        let j = (i + 1) % N;
        // exp(x_i x_j / 10): ∂²/∂x_i² = e (x_j/10)², ∂²/∂x_i∂x_j = e (1/10 + x_i x_j/100).
        let e = (x[i] * x[j] / 10.0).exp();
        add(i, i, e * (x[j] / 10.0).powi(2));
        add(j, j, e * (x[i] / 10.0).powi(2));
        add(i, j, e * (0.1 + x[i] * x[j] / 100.0));
        add(j, i, e * (0.1 + x[i] * x[j] / 100.0));
    }
    h
}

#[test]
fn hessian_of_a_twenty_variable_function_matches_the_hand_written_one() {
    let x0: Vec<f64> = (0..N).map(|i| 0.3 + 0.8 * ((i as f64) * 1.7).sin()).collect();
    let mut g = Graph::new();
    let (x, f) = build(&mut g, &x0);
    let grad = derivative(&mut g, f, &x).unwrap();
    // Forward over reverse: a forward-mode Jacobian of the reverse-mode gradient.
    let mut hess = JacobianProgram::new(&g, &grad, &x, Mode::Forward).unwrap();
    let h = hess.evaluate().unwrap();
    let exact = hand_hessian(&x0);
    let scale = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..N {
        for j in 0..N {
            let (a, b) = (h.get(i, j), exact[i * N + j]);
            assert!((a - b).abs() <= 1e-8 * b.abs().max(1e-3 * scale), "H[{i}][{j}] = {a}, hand-written {b}");
        }
    }
    // Reverse over reverse gives the same matrix.
    let mut hess_rev = JacobianProgram::new(&g, &grad, &x, Mode::Reverse).unwrap();
    let hr = hess_rev.evaluate().unwrap();
    for (a, b) in h.data.iter().zip(&hr.data) {
        assert!((a - b).abs() <= 1e-12 * scale, "{a} vs {b}");
    }
}
