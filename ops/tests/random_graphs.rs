//! Property tests: random expression graphs over a few inputs, built from the elementwise
//! operations with broadcasting, checked against finite differences in first and second order.

use anguilla_graph::{Array, CheckOptions, Graph, VarId, check_derivatives, derivative, vjp};
use anguilla_ops as ops;
use proptest::prelude::*;

/// One step of a random expression: an operation applied to earlier nodes (indices modulo the
/// number of nodes so far). Every choice keeps values in the operations' domains.
#[derive(Clone, Debug)]
enum Step {
    Unary(u8, usize),
    Binary(u8, usize, usize),
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        (0u8..8, 0usize..64).prop_map(|(k, a)| Step::Unary(k, a)),
        (0u8..5, 0usize..64, 0usize..64).prop_map(|(k, a, b)| Step::Binary(k, a, b))
    ]
}

fn apply(g: &mut Graph, nodes: &[VarId], s: &Step) -> VarId {
    match *s {
        Step::Unary(k, a) => {
            let x = nodes[a % nodes.len()];
            match k {
                0 => ops::sin(g, x),
                1 => ops::tanh(g, x),
                2 => ops::atan(g, x),
                3 => {
                    // exp of a bounded value keeps magnitudes modest.
                    let t = ops::tanh(g, x).unwrap();
                    ops::exp(g, t)
                }
                4 => {
                    let sq = ops::square(g, x).unwrap();
                    let one = ops::shift(g, sq, 1.0).unwrap();
                    ops::log(g, one)
                }
                5 => {
                    let sq = ops::square(g, x).unwrap();
                    let one = ops::shift(g, sq, 1.0).unwrap();
                    ops::sqrt(g, one)
                }
                6 => ops::powi(g, x, 3),
                _ => ops::scale(g, x, -0.7),
            }
            .unwrap()
        }
        Step::Binary(k, a, b) => {
            let (x, y) = (nodes[a % nodes.len()], nodes[b % nodes.len()]);
            match k {
                0 => ops::add(g, x, y),
                1 => ops::sub(g, x, y),
                2 => ops::mul(g, x, y),
                3 => {
                    let sq = ops::square(g, y).unwrap();
                    let d = ops::shift(g, sq, 1.0).unwrap();
                    ops::div(g, x, d)
                }
                _ => {
                    let sq = ops::square(g, y).unwrap();
                    let r = ops::shift(g, sq, 0.5).unwrap();
                    ops::atan2(g, x, r)
                }
            }
            .unwrap()
        }
    }
}

fn values(seed: u64, n: usize) -> Vec<f64> {
    anguilla_graph::testing::random_values(n, seed).into_iter().map(|v| 1.5 * v).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(64), ..ProptestConfig::default() })]

    /// Inputs of shapes (3,), (2, 3) and () broadcast against each other.
    #[test]
    fn random_graphs_have_correct_first_and_second_derivatives(steps in prop::collection::vec(step(), 1..10), seed in 0u64..1000) {
        let mut g = Graph::new();
        let a = g.input_with("a", Array::new([3], values(seed, 3)));
        let b = g.input_with("b", Array::new([2, 3], values(seed + 1, 6)));
        let c = g.input_with("c", Array::scalar(values(seed + 2, 1)[0]));
        let mut nodes = vec![a, b, c];
        for s in &steps {
            let v = apply(&mut g, &nodes, s);
            nodes.push(v);
        }
        let out = *nodes.last().unwrap();
        let opts = CheckOptions { rtol: 1e-6, ..CheckOptions::default() };
        let r = check_derivatives(&g, &[out], &[a, b, c], &[], &opts).unwrap();
        prop_assert!(r.passed, "{}\n{}", g.dump(), r);
        // Second order: the reverse-mode cotangents for a fixed seed, differentiated again.
        let seed_values = values(seed + 3, g.shape(out).size());
        let shape = g.shape(out).clone();
        let ybar = g.constant(Array::new(shape, seed_values));
        let bars: Vec<VarId> = vjp(&mut g, &[out], &[ybar], &[a, b, c]).unwrap().into_iter().flatten().collect();
        if !bars.is_empty() {
            let r = check_derivatives(&g, &bars, &[a, b, c], &[], &opts).unwrap();
            prop_assert!(r.passed, "{}\n{}", g.dump(), r);
        }
        // And through `derivative` of a scalar output (the same path an optimizer uses).
        if g.shape(out).size() == 1 {
            let grads = derivative(&mut g, out, &[a, b, c]).unwrap();
            let r = check_derivatives(&g, &grads, &[a, b, c], &[], &opts).unwrap();
            prop_assert!(r.passed, "{}", r);
        }
    }
}
