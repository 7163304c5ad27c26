//! Derivative checking: the graph's forward- and reverse-mode Jacobians against central finite
//! differences, a table of the worst entries, and the dot-product test between the two modes.

use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::jacobian::{Jacobian, JacobianProgram, Mode};
use crate::op::{FiniteCheck, RunSettings};
use crate::program::{CompileOptions, Program};
use std::fmt;

/// Tolerances and steps for [`check_derivatives`].
///
/// `J_fd` is the Richardson extrapolation `(4·D(h) − D(2h))/3` of central differences `D`, so
/// its truncation error is O(h⁴). An entry passes when
/// `|J − J_fd| ≤ atol + rtol·(|J_fd| + 1e-6·max_col|J_fd|) + noise`, where
/// `noise = 12ε·max|f(x ± h), f(x ± 2h)|/(2h)` bounds the rounding error of the differences.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckOptions {
    /// Relative tolerance (1e-6 for explicit operations, 1e-5 through solvers).
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Typical magnitude of the inputs for the step `h = ε^{1/3}·max(|x|, typical)`; `None`
    /// uses the RMS of each input variable (or 1 when it is all zeros).
    pub typical: Option<f64>,
    /// Seed of the random directions of the dot-product test.
    pub seed: u64,
    /// How many of the worst entries the table shows.
    pub show: usize,
    /// Converge implicit solves tightly and reset warm starts before every evaluation.
    pub tight_solves: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions { rtol: 1e-6, atol: 0.0, typical: None, seed: 0, show: 8, tight_solves: true }
    }
}

impl CheckOptions {
    /// Default options with relative tolerance `rtol`.
    pub fn rtol(rtol: f64) -> Self {
        CheckOptions { rtol, ..Self::default() }
    }
}

/// One compared Jacobian entry.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckEntry {
    /// Output label and element index.
    pub of: (String, usize),
    /// Input label and element index.
    pub wrt: (String, usize),
    /// Forward-mode value.
    pub forward: f64,
    /// Reverse-mode value.
    pub reverse: f64,
    /// Central finite difference.
    pub finite_difference: f64,
    /// Allowed deviation for this entry.
    pub allowed: f64,
    /// Largest deviation of either mode from the finite difference, divided by `allowed`.
    pub violation: f64,
}

/// The outcome of a derivative check.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckReport {
    /// Whether every entry and the dot-product test passed.
    pub passed: bool,
    /// Number of Jacobian entries compared.
    pub n_entries: usize,
    /// Number of entries over tolerance.
    pub n_failed: usize,
    /// The worst entries, worst first.
    pub worst: Vec<CheckEntry>,
    /// Relative tolerance used.
    pub rtol: f64,
    /// `⟨ȳ, J ẋ⟩` from forward mode.
    pub dot_forward: f64,
    /// `⟨Jᵀ ȳ, ẋ⟩` from reverse mode.
    pub dot_reverse: f64,
    /// Whether the dot-product test passed (relative agreement 1e-10 of its scale).
    pub dot_passed: bool,
    /// Forward-mode Jacobian.
    pub forward: Jacobian,
    /// Reverse-mode Jacobian.
    pub reverse: Jacobian,
    /// Finite-difference Jacobian.
    pub finite_difference: Jacobian,
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "derivative check {}: {} entries, {} over tolerance (rtol {:e})",
            if self.passed { "passed" } else { "FAILED" },
            self.n_entries,
            self.n_failed,
            self.rtol
        )?;
        writeln!(
            f,
            "  {:<18} {:<18} {:>16} {:>16} {:>16} {:>10} {:>9}",
            "of", "wrt", "forward", "reverse", "finite diff", "allowed", "viol"
        )?;
        for e in &self.worst {
            writeln!(
                f,
                "  {:<18} {:<18} {:>16.9e} {:>16.9e} {:>16.9e} {:>10.2e} {:>9.3}",
                format!("{}[{}]", e.of.0, e.of.1),
                format!("{}[{}]", e.wrt.0, e.wrt.1),
                e.forward,
                e.reverse,
                e.finite_difference,
                e.allowed,
                e.violation
            )?;
        }
        write!(
            f,
            "  dot-product test {}: <ybar, J xdot> = {:.15e}, <J^T ybar, xdot> = {:.15e}",
            if self.dot_passed { "passed" } else { "FAILED" },
            self.dot_forward,
            self.dot_reverse
        )
    }
}

/// Compares the graph's derivatives of `of` with respect to `wrt` against central finite
/// differences at the point `at` (input values; other inputs keep their defaults).
///
/// # Errors
/// If building the derivative programs or evaluating the graph fails.
pub fn check_derivatives(
    g: &Graph,
    of: &[VarId],
    wrt: &[VarId],
    at: &[(VarId, &[f64])],
    options: &CheckOptions,
) -> Result<CheckReport, GraphError> {
    let settings =
        RunSettings { tight_solves: options.tight_solves, check_finite: FiniteCheck::Outputs, ..Default::default() };
    let mut fwd = JacobianProgram::with_settings(g, of, wrt, Mode::Forward, settings.clone())?;
    let mut rev = JacobianProgram::with_settings(g, of, wrt, Mode::Reverse, settings.clone())?;
    let mut primal = Program::compile_with(g, of, CompileOptions { seeds: vec![], settings })?;
    let mut x: Vec<Vec<f64>> = Vec::new();
    for &w in wrt {
        if !g.is_input(w) {
            return Err(GraphError::Invalid(format!("check_derivatives: {} is not an input", g.label(w))));
        }
        let value = at
            .iter()
            .find(|(v, _)| *v == w)
            .map(|(_, x)| x.to_vec())
            .or_else(|| g.input_default(w).map(|a| a.data.clone()))
            .ok_or_else(|| GraphError::Invalid(format!("check_derivatives: no value for {}", g.label(w))))?;
        x.push(value);
    }
    for &(v, values) in at {
        fwd.set(v, values)?;
        rev.set(v, values)?;
        if primal.has_input(v) {
            primal.set(v, values)?;
        }
    }
    fwd.program_mut().reset_state();
    rev.program_mut().reset_state();
    let jf = fwd.evaluate()?;
    let jr = rev.evaluate()?;

    // Central differences, column by column.
    let rows = jf.rows;
    let cols = jf.cols;
    let mut jd = Jacobian { rows, cols, data: vec![0.0; rows * cols] };
    let mut noise = vec![0.0; rows * cols];
    let eps = f64::EPSILON;
    let mut col = 0;
    for (k, &w) in wrt.iter().enumerate() {
        let rms = (x[k].iter().map(|v| v * v).sum::<f64>() / x[k].len().max(1) as f64).sqrt();
        let typical = options.typical.unwrap_or(if rms > 0.0 { rms } else { 1.0 });
        for j in 0..x[k].len() {
            let x0 = x[k][j];
            let h_target = eps.cbrt() * x0.abs().max(typical);
            let plus = x0 + h_target;
            let minus = x0 - h_target;
            let f_plus = eval_at(&mut primal, w, &x[k], j, plus, of)?;
            let f_minus = eval_at(&mut primal, w, &x[k], j, minus, of)?;
            let f_plus2 = eval_at(&mut primal, w, &x[k], j, x0 + 2.0 * h_target, of)?;
            let f_minus2 = eval_at(&mut primal, w, &x[k], j, x0 - 2.0 * h_target, of)?;
            let h2 = plus - minus;
            let h4 = (x0 + 2.0 * h_target) - (x0 - 2.0 * h_target);
            for i in 0..rows {
                // Richardson extrapolation of two central differences cancels the h² term, so
                // the truncation error (large when the step is big against |x|) drops out.
                let d1 = (f_plus[i] - f_minus[i]) / h2;
                let d2 = (f_plus2[i] - f_minus2[i]) / h4;
                jd.data[i * cols + col] = (4.0 * d1 - d2) / 3.0;
                let f_max = f_plus[i].abs().max(f_minus[i].abs()).max(f_plus2[i].abs()).max(f_minus2[i].abs());
                noise[i * cols + col] = 12.0 * eps * f_max / h2;
            }
            col += 1;
        }
        eval_at(&mut primal, w, &x[k], 0, x[k].first().copied().unwrap_or(0.0), of)?;
    }

    // Labels for every row and column.
    let mut row_labels = Vec::with_capacity(rows);
    for &o in of {
        for i in 0..g.shape(o).size() {
            row_labels.push((g.label(o), i));
        }
    }
    let mut col_labels = Vec::with_capacity(cols);
    for &w in wrt {
        for j in 0..g.shape(w).size() {
            col_labels.push((g.label(w), j));
        }
    }
    let mut col_max = vec![0.0f64; cols];
    for row in jd.data.chunks_exact(cols.max(1)) {
        for (m, v) in col_max.iter_mut().zip(row) {
            *m = m.max(v.abs());
        }
    }
    let mut entries = Vec::with_capacity(rows * cols);
    let mut allowed_all = vec![0.0; rows * cols];
    let mut n_failed = 0;
    for (i, row_label) in row_labels.iter().enumerate() {
        for j in 0..cols {
            let k = i * cols + j;
            let fd = jd.data[k];
            let allowed = options.atol + options.rtol * (fd.abs() + 1e-6 * col_max[j]) + noise[k];
            allowed_all[k] = allowed;
            let dev = (jf.data[k] - fd).abs().max((jr.data[k] - fd).abs());
            let violation = if dev == 0.0 {
                0.0
            } else if allowed > 0.0 {
                dev / allowed
            } else {
                f64::INFINITY
            };
            let violation = if violation.is_nan() { f64::INFINITY } else { violation };
            if violation > 1.0 {
                n_failed += 1;
            }
            entries.push(CheckEntry {
                of: row_label.clone(),
                wrt: col_labels[j].clone(),
                forward: jf.data[k],
                reverse: jr.data[k],
                finite_difference: fd,
                allowed,
                violation,
            });
        }
    }
    entries.sort_by(|a, b| b.violation.total_cmp(&a.violation));
    entries.truncate(options.show);

    // Dot-product test with seeded random directions.
    let mut rng = SplitMix(options.seed ^ 0x9e37_79b9_7f4a_7c15);
    let xdot: Vec<f64> = (0..cols).map(|_| rng.next_signed()).collect();
    let ybar: Vec<f64> = (0..rows).map(|_| rng.next_signed()).collect();
    let mut jx = vec![0.0; rows];
    let mut jty = vec![0.0; cols];
    fwd.apply(&xdot, &mut jx)?;
    rev.apply(&ybar, &mut jty)?;
    let dot_forward: f64 = ybar.iter().zip(&jx).map(|(a, b)| a * b).sum();
    let dot_reverse: f64 = jty.iter().zip(&xdot).map(|(a, b)| a * b).sum();
    // Relative agreement, plus what the entry tolerances already allow (a Jacobian that is
    // zero in exact arithmetic may come out as round-off in one mode and 0 in the other).
    let scale = norm(&ybar) * norm(&jx) + norm(&jty) * norm(&xdot);
    let mut entry_floor = 0.0;
    for (i, yb) in ybar.iter().enumerate() {
        for (j, xd) in xdot.iter().enumerate() {
            entry_floor += yb.abs() * allowed_all[i * cols + j] * xd.abs();
        }
    }
    let dot_passed = (dot_forward - dot_reverse).abs() <= 1e-10 * scale + entry_floor || scale == 0.0;

    Ok(CheckReport {
        passed: n_failed == 0 && dot_passed,
        n_entries: rows * cols,
        n_failed,
        worst: entries,
        rtol: options.rtol,
        dot_forward,
        dot_reverse,
        dot_passed,
        forward: jf,
        reverse: jr,
        finite_difference: jd,
    })
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn eval_at(
    primal: &mut Program,
    w: VarId,
    base: &[f64],
    j: usize,
    value: f64,
    of: &[VarId],
) -> Result<Vec<f64>, EvalError> {
    let mut x = base.to_vec();
    if !x.is_empty() {
        x[j] = value;
    }
    if primal.has_input(w) {
        primal.set(w, &x)?;
    }
    primal.reset_state();
    primal.run()?;
    let mut out = Vec::new();
    for &o in of {
        out.extend_from_slice(primal.get(o)?);
    }
    Ok(out)
}

/// A small deterministic generator for the test directions (SplitMix64), so the graph crate
/// needs no random-number dependency.
pub(crate) struct SplitMix(pub(crate) u64);

impl SplitMix {
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    pub(crate) fn next_signed(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
