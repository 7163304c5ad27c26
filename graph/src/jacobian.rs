//! Jacobian programs: a derivative graph with its seed as an input, compiled once and run once
//! per seed, in the direction that needs fewer runs.

use crate::Array;
use crate::autodiff::{jvp, vjp};
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::op::{RunSettings, Tangent};
use crate::program::{CompileOptions, Program};

/// Which derivative direction a Jacobian program uses.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum Mode {
    /// Forward when there are no more inputs than outputs, reverse otherwise.
    #[default]
    Auto,
    /// One forward (`jvp`) run per input element.
    Forward,
    /// One reverse (`vjp`) run per output element.
    Reverse,
}

/// A dense Jacobian, row-major: rows are output elements (outputs concatenated in order),
/// columns are input elements.
#[derive(Clone, Debug, PartialEq)]
pub struct Jacobian {
    /// Number of output elements.
    pub rows: usize,
    /// Number of input elements.
    pub cols: usize,
    /// `rows × cols` values, row-major.
    pub data: Vec<f64>,
}

impl Jacobian {
    /// Entry (i, j).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.cols + j]
    }
    /// Row i.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }
}

/// A compiled program for the Jacobian of `of` with respect to `wrt`.
///
/// The derivative nodes are added to a private copy of the graph, so the caller's graph is not
/// changed; variable ids of the original graph stay valid for [`set`](Self::set).
#[derive(Debug)]
pub struct JacobianProgram {
    program: Program,
    forward: bool,
    of: Vec<VarId>,
    seeds: Vec<VarId>,
    results: Vec<Option<VarId>>,
    rows: usize,
    cols: usize,
    seed_sizes: Vec<usize>,
    result_sizes: Vec<usize>,
    seed_buf: Vec<f64>,
}

impl JacobianProgram {
    /// Builds and compiles the derivative program.
    ///
    /// # Errors
    /// If a variable is not in the graph or a rule fails.
    pub fn new(g: &Graph, of: &[VarId], wrt: &[VarId], mode: Mode) -> Result<Self, GraphError> {
        Self::with_settings(g, of, wrt, mode, RunSettings::default())
    }

    /// As [`new`](Self::new), with run settings for the program.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_settings(
        g: &Graph,
        of: &[VarId],
        wrt: &[VarId],
        mode: Mode,
        settings: RunSettings,
    ) -> Result<Self, GraphError> {
        for &v in of.iter().chain(wrt) {
            g.check_var(v)?;
        }
        let rows: usize = of.iter().map(|&o| g.shape(o).size()).sum();
        let cols: usize = wrt.iter().map(|&w| g.shape(w).size()).sum();
        let forward = match mode {
            Mode::Forward => true,
            Mode::Reverse => false,
            Mode::Auto => cols <= rows,
        };
        let mut h = g.clone();
        let seed_of: &[VarId] = if forward { wrt } else { of };
        let seeds: Vec<VarId> = seed_of
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let shape = h.shape(v).clone();
                h.input_with(&format!("seed{k}"), Array::zeros(shape))
            })
            .collect();
        let results: Vec<Tangent> = if forward { jvp(&mut h, of, wrt, &seeds)? } else { vjp(&mut h, of, &seeds, wrt)? };
        let mut outputs: Vec<VarId> = of.to_vec();
        outputs.extend(results.iter().flatten());
        let program = Program::compile_with(&h, &outputs, CompileOptions { seeds: seeds.clone(), settings })?;
        let seed_len = if forward { cols } else { rows };
        let sizes = |vs: &[VarId]| vs.iter().map(|&v| g.shape(v).size()).collect::<Vec<_>>();
        let (seed_sizes, result_sizes) = if forward { (sizes(wrt), sizes(of)) } else { (sizes(of), sizes(wrt)) };
        Ok(JacobianProgram {
            program,
            forward,
            of: of.to_vec(),
            seeds,
            results,
            rows,
            cols,
            seed_sizes,
            result_sizes,
            seed_buf: vec![0.0; seed_len],
        })
    }

    /// Whether this program runs forward mode.
    pub fn is_forward(&self) -> bool {
        self.forward
    }

    /// Number of output elements (rows).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of input elements (columns).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The underlying program (settings, state reset, input queries).
    pub fn program_mut(&mut self) -> &mut Program {
        &mut self.program
    }

    /// Sets an input of the original graph.
    ///
    /// # Errors
    /// As [`Program::set`]; setting an input the outputs do not depend on is allowed and ignored.
    pub fn set(&mut self, v: VarId, values: &[f64]) -> Result<(), EvalError> {
        if self.program.has_input(v) { self.program.set(v, values) } else { Ok(()) }
    }

    /// The value of output `k` of `of` after the last evaluation.
    ///
    /// # Errors
    /// Never for `k < of.len()`.
    pub fn value(&self, k: usize) -> Result<&[f64], EvalError> {
        self.program.get(self.of[k])
    }

    /// Evaluates the outputs (primal part) once; needed before [`apply`](Self::apply).
    ///
    /// # Errors
    /// As [`Program::run`].
    pub fn run_primal(&mut self) -> Result<(), EvalError> {
        self.seed_buf.fill(0.0);
        self.write_seed()?;
        self.program.run()
    }

    fn write_seed(&mut self) -> Result<(), EvalError> {
        let mut at = 0;
        for (&s, &n) in self.seeds.iter().zip(&self.seed_sizes) {
            if self.program.has_input(s) {
                self.program.set(s, &self.seed_buf[at..at + n])?;
            }
            at += n;
        }
        Ok(())
    }

    /// One directional derivative at the point of the last [`run_primal`](Self::run_primal):
    /// `J·v` in forward mode (`v` has `cols` entries, the result `rows`), `Jᵀ·v` in reverse
    /// mode (`v` has `rows` entries, the result `cols`).
    ///
    /// # Errors
    /// If `v` has the wrong length, or a run fails.
    pub fn apply(&mut self, v: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        let (n_in, n_out) = if self.forward { (self.cols, self.rows) } else { (self.rows, self.cols) };
        if v.len() != n_in || out.len() != n_out {
            return Err(EvalError::input(format!(
                "jacobian apply: direction has {} entries (expected {n_in}), result {} (expected {n_out})",
                v.len(),
                out.len()
            )));
        }
        self.seed_buf.copy_from_slice(v);
        self.write_seed()?;
        self.program.run_seeded()?;
        self.read_result(out)
    }

    fn read_result(&self, out: &mut [f64]) -> Result<(), EvalError> {
        let mut at = 0;
        for (r, &n) in self.results.iter().zip(&self.result_sizes) {
            match r {
                Some(v) => out[at..at + n].copy_from_slice(self.program.get(*v)?),
                None => out[at..at + n].fill(0.0),
            }
            at += n;
        }
        Ok(())
    }

    /// The full Jacobian at the current inputs: one seeded run per column (forward) or row
    /// (reverse) after one primal run.
    ///
    /// # Errors
    /// As [`Program::run`].
    pub fn evaluate(&mut self) -> Result<Jacobian, EvalError> {
        self.run_primal()?;
        let mut data = vec![0.0; self.rows * self.cols];
        let n_seed = if self.forward { self.cols } else { self.rows };
        let n_res = if self.forward { self.rows } else { self.cols };
        let mut e = vec![0.0; n_seed];
        let mut res = vec![0.0; n_res];
        for j in 0..n_seed {
            e[j] = 1.0;
            self.apply(&e, &mut res)?;
            e[j] = 0.0;
            for (i, &r) in res.iter().enumerate() {
                if self.forward {
                    data[i * self.cols + j] = r;
                } else {
                    data[j * self.cols + i] = r;
                }
            }
        }
        Ok(Jacobian { rows: self.rows, cols: self.cols, data })
    }
}
