//! Sparse assembly of `∂R/∂y`: from the operations' local Jacobians where they provide them
//! (forward accumulation), otherwise by column coloring of the detected pattern and one
//! seeded forward-mode run of a compiled tangent program per color.

use super::accumulate::LocalJacobian;
use super::sparsity::color_columns;
use crate::array::Array;
use crate::autodiff::jvp;
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::linear::SparsityPattern;
use crate::op::{RunSettings, Tangent};
use crate::program::{CompileOptions, Program};

/// Assembles the Jacobian of a residual sub-graph with respect to its states.
pub(crate) struct ColoredJacobian {
    pub(crate) pattern: SparsityPattern,
    n_colors: usize,
    program: Program,
    states: Vec<VarId>,
    params: Vec<VarId>,
    seeds: Vec<VarId>,
    tangents: Vec<Tangent>,
    /// Per color: (row, position in the CSC value array) of every entry it recovers.
    extraction: Vec<Vec<(usize, usize)>>,
    /// Per color: the seed vector (ones on the color's columns).
    seed_values: Vec<Vec<f64>>,
    tangent_buf: Vec<f64>,
    zero_seed: Vec<f64>,
    state_sizes: Vec<usize>,
    residual_sizes: Vec<usize>,
}

impl std::fmt::Debug for ColoredJacobian {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColoredJacobian").field("nnz", &self.pattern.nnz()).field("colors", &self.n_colors).finish()
    }
}

impl ColoredJacobian {
    /// Colors `pattern` (of `∂residuals/∂states` in `sub`) and compiles the tangent program.
    pub(crate) fn new(
        sub: &Graph,
        states: &[VarId],
        params: &[VarId],
        residuals: &[VarId],
        pattern: SparsityPattern,
        settings: RunSettings,
    ) -> Result<Self, GraphError> {
        let colors = color_columns(&pattern);
        let mut h = sub.clone();
        let seeds: Vec<VarId> = states
            .iter()
            .enumerate()
            .map(|(k, &s)| {
                let shape = h.shape(s).clone();
                h.input_with(&format!("jacobian_seed{k}"), Array::zeros(shape))
            })
            .collect();
        let tangents = jvp(&mut h, residuals, states, &seeds)?;
        let outputs: Vec<VarId> = tangents.iter().flatten().copied().collect();
        let program = Program::compile_with(&h, &outputs, CompileOptions { seeds: seeds.clone(), settings })?;
        // Which column of each color touches each row (unique by construction).
        let n_cols = pattern.ncols;
        let mut color_of = vec![0usize; n_cols];
        for (k, cols) in colors.iter().enumerate() {
            for &c in cols {
                color_of[c] = k;
            }
        }
        let mut extraction: Vec<Vec<(usize, usize)>> = vec![Vec::new(); colors.len()];
        for c in 0..n_cols {
            for pos in pattern.col_starts[c]..pattern.col_starts[c + 1] {
                extraction[color_of[c]].push((pattern.row_indices[pos], pos));
            }
        }
        let seed_values: Vec<Vec<f64>> = colors
            .iter()
            .map(|cols| {
                let mut v = vec![0.0; n_cols];
                for &c in cols {
                    v[c] = 1.0;
                }
                v
            })
            .collect();
        let n_rows = pattern.nrows;
        Ok(ColoredJacobian {
            n_colors: colors.len(),
            pattern,
            program,
            states: states.to_vec(),
            params: params.to_vec(),
            seeds,
            tangents,
            extraction,
            seed_values,
            tangent_buf: vec![0.0; n_rows],
            zero_seed: vec![0.0; n_cols],
            state_sizes: states.iter().map(|&s| sub.shape(s).size()).collect(),
            residual_sizes: residuals.iter().map(|&r| sub.shape(r).size()).collect(),
        })
    }

    /// Number of forward runs per assembly.
    pub(crate) fn n_colors(&self) -> usize {
        self.n_colors
    }

    /// Sets parameter `k` (concatenated values of the implicit operation's inputs).
    pub(crate) fn set_param(&mut self, k: usize, values: &[f64]) -> Result<(), EvalError> {
        let p = self.params[k];
        if self.program.has_input(p) { self.program.set(p, values) } else { Ok(()) }
    }

    /// The program's settings (tight solves for nested implicit operations).
    pub(crate) fn settings_mut(&mut self) -> &mut RunSettings {
        self.program.settings_mut()
    }

    /// Forgets warm starts of nested implicit operations.
    pub(crate) fn reset_state(&mut self) {
        self.program.reset_state();
    }

    /// Assembles the CSC values of `∂R/∂y` at the concatenated state `y`.
    pub(crate) fn assemble(&mut self, y: &[f64], values: &mut [f64]) -> Result<(), EvalError> {
        let mut at = 0;
        for (k, &s) in self.states.iter().enumerate() {
            let n = self.state_sizes[k];
            if self.program.has_input(s) {
                self.program.set(s, &y[at..at + n])?;
            }
            at += n;
        }
        self.write_seed(usize::MAX)?;
        self.program.run()?;
        values.fill(0.0);
        for color in 0..self.n_colors {
            self.write_seed(color)?;
            self.program.run_seeded()?;
            let mut at = 0;
            for (k, t) in self.tangents.iter().enumerate() {
                let n = self.residual_sizes[k];
                match t {
                    Some(v) => self.tangent_buf[at..at + n].copy_from_slice(self.program.get(*v)?),
                    None => self.tangent_buf[at..at + n].fill(0.0),
                }
                at += n;
            }
            for &(row, pos) in &self.extraction[color] {
                values[pos] = self.tangent_buf[row];
            }
        }
        Ok(())
    }

    fn write_seed(&mut self, color: usize) -> Result<(), EvalError> {
        let mut at = 0;
        for (k, &s) in self.seeds.iter().enumerate() {
            let n = self.state_sizes[k];
            if self.program.has_input(s) {
                let source = if color == usize::MAX { &self.zero_seed } else { &self.seed_values[color] };
                self.program.set(s, &source[at..at + n])?;
            }
            at += n;
        }
        Ok(())
    }
}

/// Assembles `∂R/∂y` by local accumulation, falling back to colored forward runs the first time
/// an operation on the path provides no local values. Both use the same pattern.
pub(crate) struct JacobianAssembler {
    pub(crate) pattern: SparsityPattern,
    local: Option<LocalJacobian>,
    colored: Option<ColoredJacobian>,
    params: Vec<Vec<f64>>,
    tight: bool,
}

impl std::fmt::Debug for JacobianAssembler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JacobianAssembler")
            .field("nnz", &self.pattern.nnz())
            .field("local", &self.local.is_some())
            .field("colors", &self.colored.as_ref().map(|c| c.n_colors()))
            .finish()
    }
}

impl JacobianAssembler {
    pub(crate) fn new(
        sub: &Graph,
        states: &[VarId],
        params: &[VarId],
        residuals: &[VarId],
    ) -> Result<Self, GraphError> {
        let (local, pattern) = LocalJacobian::new(sub, states, params, residuals, RunSettings::default())?;
        Ok(JacobianAssembler {
            pattern,
            local: Some(local),
            colored: None,
            params: vec![Vec::new(); params.len()],
            tight: false,
        })
    }

    /// Forward runs per assembly (0 while local accumulation is used).
    pub(crate) fn n_colors(&self) -> usize {
        self.colored.as_ref().map(|c| c.n_colors()).unwrap_or(0)
    }

    pub(crate) fn set_param(&mut self, k: usize, values: &[f64]) -> Result<(), EvalError> {
        self.params[k].clear();
        self.params[k].extend_from_slice(values);
        if let Some(l) = &mut self.local {
            l.set_param(k, values)?;
        }
        if let Some(c) = &mut self.colored {
            c.set_param(k, values)?;
        }
        Ok(())
    }

    pub(crate) fn set_tight(&mut self, tight: bool) {
        self.tight = tight;
        if let Some(l) = &mut self.local {
            l.settings_mut().tight_solves = tight;
        }
        if let Some(c) = &mut self.colored {
            c.settings_mut().tight_solves = tight;
        }
    }

    pub(crate) fn reset_state(&mut self) {
        if let Some(l) = &mut self.local {
            l.reset_state();
        }
        if let Some(c) = &mut self.colored {
            c.reset_state();
        }
    }

    /// Assembles the CSC values of `∂R/∂y` at `y`; `sub` and the variable lists are the
    /// residual sub-graph's, for building the colored fallback.
    pub(crate) fn assemble(
        &mut self,
        sub: &Graph,
        vars: (&[VarId], &[VarId], &[VarId]),
        y: &[f64],
        values: &mut [f64],
    ) -> Result<(), EvalError> {
        if let Some(local) = &mut self.local {
            if local.assemble(y, values)? {
                return Ok(());
            }
            self.local = None;
        }
        if self.colored.is_none() {
            let (states, params, residuals) = vars;
            let settings = RunSettings { tight_solves: self.tight, ..RunSettings::default() };
            let mut c = ColoredJacobian::new(sub, states, params, residuals, self.pattern.clone(), settings)
                .map_err(|e| EvalError::input(format!("building the colored jacobian: {e}")))?;
            for (k, p) in self.params.iter().enumerate() {
                c.set_param(k, p)?;
            }
            self.colored = Some(c);
        }
        self.colored.as_mut().expect("built above").assemble(y, values)
    }
}
