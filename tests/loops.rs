//! Time loops (`scan`): values against a hand-written loop, derivatives against finite
//! differences in both modes, and checkpointed against full-storage reverse sweeps.

use anguilla::graph::{
    Array, CheckOptions, Graph, JacobianProgram, Mode, Program, ScanOptions, StepOutputs, VarId, check_derivatives,
    scan,
};
use anguilla::ops;

const DT: f64 = 0.01;

/// c ← c + dt·(sin(c)·p + x·c²), output y = c·c (per step).
fn build(n_steps: usize, checkpoints: usize) -> (Graph, VarId, VarId, VarId, Vec<VarId>) {
    let mut g = Graph::new();
    let c0 = g.input_with("c0", Array::vector(vec![0.3, -0.2, 0.5]));
    let xs_values: Vec<f64> = (0..n_steps * 3).map(|k| ((k as f64) * 0.37).sin() * 0.5).collect();
    let xs = g.input_with("xs", Array::new([n_steps, 3], xs_values));
    let p = g.input_with("p", Array::vector(vec![1.1, 0.9, -0.7]));
    let outs = scan(
        &mut g,
        &[c0],
        &[xs],
        &[p],
        n_steps,
        |s, c, x, p| {
            let sc = ops::sin(s, c[0])?;
            let a = ops::mul(s, sc, p[0])?;
            let c2 = ops::square(s, c[0])?;
            let b = ops::mul(s, x[0], c2)?;
            let f = ops::add(s, a, b)?;
            let step = ops::scale(s, f, DT)?;
            let next = ops::add(s, c[0], step)?;
            Ok(StepOutputs { carry: vec![next], outputs: vec![c2] })
        },
        ScanOptions::new("recurrence", checkpoints),
    )
    .unwrap();
    (g, c0, xs, p, outs)
}

#[test]
fn scan_matches_a_hand_written_loop() {
    let n = 50;
    let (g, _, _, _, outs) = build(n, 8);
    let mut prog = Program::compile(&g, &outs).unwrap();
    prog.run().unwrap();
    let mut c: [f64; 3] = [0.3, -0.2, 0.5];
    let p = [1.1, 0.9, -0.7];
    let mut ys = Vec::new();
    for t in 0..n {
        let mut next = c;
        for i in 0..3 {
            let x = ((3 * t + i) as f64 * 0.37).sin() * 0.5;
            ys.push(c[i] * c[i]);
            next[i] = c[i] + DT * (c[i].sin() * p[i] + x * c[i] * c[i]);
        }
        c = next;
    }
    let final_c = prog.get(outs[0]).unwrap();
    for i in 0..3 {
        assert!((final_c[i] - c[i]).abs() < 1e-14, "{} vs {}", final_c[i], c[i]);
    }
    let stacked = prog.get(outs[1]).unwrap();
    assert_eq!(stacked.len(), n * 3);
    for (a, b) in stacked.iter().zip(&ys) {
        assert!((a - b).abs() < 1e-14);
    }
}

#[test]
fn scan_derivatives_pass_in_both_modes() {
    for checkpoints in [1, 3, usize::MAX] {
        let (g, c0, xs, p, outs) = build(12, checkpoints);
        let r = check_derivatives(&g, &outs, &[c0, xs, p], &[], &CheckOptions::default()).unwrap();
        assert!(r.passed, "checkpoints {checkpoints}\n{r}");
    }
}

#[test]
fn forward_mode_over_a_scan_differentiates_again() {
    // The tangent of a scan is a scan, so its derivative can be checked too.
    let (mut g, c0, _, p, outs) = build(10, 4);
    let seed = g.constant(Array::vector(vec![1.0, -0.5, 0.25]));
    let t = anguilla::graph::jvp(&mut g, &[outs[0]], &[p], &[seed]).unwrap()[0].unwrap();
    let r = check_derivatives(&g, &[t], &[c0, p], &[], &CheckOptions::default()).unwrap();
    assert!(r.passed, "{r}");
}

/// Gradient of the final carry's sum of weights with respect to everything, by a reverse-mode
/// Jacobian program, and the peak stored floats of its reverse sweep.
fn reverse_gradient(n_steps: usize, checkpoints: usize) -> (Vec<f64>, u64, u64) {
    let (g, c0, xs, p, outs) = build(n_steps, checkpoints);
    let mut jac = JacobianProgram::new(&g, &outs[..1], &[c0, xs, p], Mode::Reverse).unwrap();
    jac.run_primal().unwrap();
    let mut grad = vec![0.0; jac.cols()];
    jac.apply(&[1.0, 2.0, -1.0], &mut grad).unwrap();
    let peak = jac.program_mut().counter("scan_peak_stored_floats");
    let recomputed = jac.program_mut().counter("scan_recomputed_steps");
    (grad, peak, recomputed)
}

#[test]
fn checkpointed_reverse_sweep_equals_full_storage_with_far_less_memory() {
    let n = 1000;
    let (full, full_peak, full_recomputed) = reverse_gradient(n, usize::MAX);
    let (ckpt, ckpt_peak, ckpt_recomputed) = reverse_gradient(n, 32);
    let scale = full.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = full.iter().zip(&ckpt).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!(
        "1000-step recurrence: full storage peak {full_peak} floats ({full_recomputed} recomputed steps), \
         32 checkpoints peak {ckpt_peak} floats ({ckpt_recomputed} recomputed steps), \
         memory ratio {:.1}, max gradient difference {:.3e} (relative {:.3e})",
        full_peak as f64 / ckpt_peak as f64,
        worst,
        worst / scale
    );
    assert!(worst <= 1e-12 * scale, "gradients differ by {worst} (scale {scale})");
    assert!(full_peak >= 10 * ckpt_peak, "peak memory {full_peak} vs {ckpt_peak}: less than 10x lower");
}

#[test]
fn second_reverse_derivative_through_the_checkpointed_sweep_is_declined_by_name() {
    let (mut g, c0, _, _, outs) = build(5, 2);
    let total = anguilla::ops::sum_all(&mut g, outs[0]).unwrap();
    let grad = anguilla::graph::derivative(&mut g, total, &[c0]).unwrap();
    let again = anguilla::ops::sum_all(&mut g, grad[0]).unwrap();
    let e = anguilla::graph::derivative(&mut g, again, &[c0]).unwrap_err().to_string();
    assert!(e.contains("scan_reverse") && e.contains("declines second derivatives"), "{e}");
}
