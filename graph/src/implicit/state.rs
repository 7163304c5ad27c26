//! The run state of an implicit operation inside one program: its compiled residual and
//! Jacobian programs, the factorization of `∂R/∂y` (kept for the adjoint), and the warm start.

use super::ImplicitDef;
use super::assemble::JacobianAssembler;
use crate::error::EvalError;
use crate::linear::{Factorization, Inertia, LinearError, SparsityPattern};
use crate::nonlinear::{JacobianError, NonlinearSystem};
use crate::op::OpState;
use crate::program::Program;
use std::any::Any;
use std::ops::Range;
use std::sync::Arc;

/// A diagonal block of `∂R/∂y` for block solvers: its pattern, where its values sit in the
/// full value array, and its own factorization.
struct Block {
    positions: Vec<usize>,
    values: Vec<f64>,
    factorization: Box<dyn Factorization>,
}

pub(crate) struct ImplicitState {
    pub(crate) def: Arc<ImplicitDef>,
    residual: Program,
    jacobian: JacobianAssembler,
    factorization: Option<Box<dyn Factorization>>,
    blocks: Vec<Option<Block>>,
    values: Vec<f64>,
    /// The state and parameters at which `factorization` was computed (valid when
    /// `factored_valid`; kept as buffers so runs do not allocate).
    factored_y: Vec<f64>,
    factored_params: Vec<f64>,
    factored_valid: bool,
    pub(crate) params: Vec<f64>,
    /// The last converged state and its parameters, when `has_warm`.
    pub(crate) warm: Vec<f64>,
    warm_params: Vec<f64>,
    pub(crate) has_warm: bool,
    /// The converged state before `warm` (at other parameters) and its parameters, when
    /// `has_previous`: the secant predictor's second point.
    previous: Vec<f64>,
    previous_params: Vec<f64>,
    has_previous: bool,
    /// `‖R(guess)‖₂` at `reference_params`, the reference of relative tolerances for warm
    /// starts.
    reference: Option<f64>,
    reference_params: Vec<f64>,
    /// Work buffers: the iterate, a residual, and the right-hand side of linear solves.
    pub(crate) y: Vec<f64>,
    r: Vec<f64>,
    pub(crate) rhs: Vec<f64>,
    pub(crate) adjoint_attached: bool,
    pub(crate) solves: u64,
    pub(crate) iterations: u64,
    pub(crate) solve_factorizations: u64,
    pub(crate) adjoint_factorizations: u64,
    pub(crate) adjoint_solves: u64,
}

impl ImplicitState {
    pub(crate) fn new(def: Arc<ImplicitDef>) -> Self {
        let (residual, jacobian) = def.programs();
        let nnz = jacobian.pattern.nnz();
        let n_blocks = def.states.len();
        ImplicitState {
            def,
            residual,
            jacobian,
            factorization: None,
            blocks: (0..n_blocks).map(|_| None).collect(),
            values: vec![0.0; nnz],
            factored_y: Vec::new(),
            factored_params: Vec::new(),
            factored_valid: false,
            params: Vec::new(),
            warm: Vec::new(),
            warm_params: Vec::new(),
            has_warm: false,
            previous: Vec::new(),
            previous_params: Vec::new(),
            has_previous: false,
            reference: None,
            reference_params: Vec::new(),
            y: Vec::new(),
            r: Vec::new(),
            rhs: Vec::new(),
            adjoint_attached: false,
            solves: 0,
            iterations: 0,
            solve_factorizations: 0,
            adjoint_factorizations: 0,
            adjoint_solves: 0,
        }
    }

    /// Sets the parameter values (the implicit operation's inputs) in both programs.
    pub(crate) fn set_params(&mut self, params: &[&[f64]], tight: bool) -> Result<(), EvalError> {
        self.params.clear();
        for (k, p) in params.iter().enumerate() {
            self.params.extend_from_slice(p);
            let v = self.def.params[k];
            if self.residual.has_input(v) {
                self.residual.set(v, p)?;
            }
            self.jacobian.set_param(k, p)?;
        }
        self.set_tight(tight);
        Ok(())
    }

    /// Converge nested solves tightly (derivative checks) or not.
    pub(crate) fn set_tight(&mut self, tight: bool) {
        self.residual.settings_mut().tight_solves = tight;
        self.jacobian.set_tight(tight);
    }

    /// Whether the kept factorization was computed at `y` and the current parameters.
    pub(crate) fn factored_here(&self, y: &[f64]) -> bool {
        self.factored_valid && bitwise_eq(&self.factored_y, y) && bitwise_eq(&self.factored_params, &self.params)
    }

    /// Whether `params` (the operation's inputs, concatenated in order) equal the parameters
    /// last set, bitwise.
    pub(crate) fn params_equal(&self, params: &[&[f64]]) -> bool {
        let mut at = 0;
        for p in params {
            if at + p.len() > self.params.len() || !bitwise_eq(&self.params[at..at + p.len()], p) {
                return false;
            }
            at += p.len();
        }
        at == self.params.len()
    }

    /// `‖R(guess)‖₂` at the current parameters (cached per parameter values), or `None` when
    /// the residual cannot be evaluated at the guess.
    pub(crate) fn reference_norm(&mut self) -> Option<f64> {
        if self.reference.is_some() && bitwise_eq(&self.reference_params, &self.params) {
            return self.reference;
        }
        let mut y = std::mem::take(&mut self.y);
        y.clear();
        y.extend_from_slice(&self.def.guess);
        let mut r = std::mem::take(&mut self.r);
        r.resize(y.len(), 0.0);
        let ok = System { st: self }.residual(&y, &mut r).is_ok();
        let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        self.y = y;
        self.r = r;
        self.reference = (ok && norm.is_finite()).then_some(norm);
        self.reference_params.clear();
        self.reference_params.extend_from_slice(&self.params);
        self.reference
    }

    /// Remembers `y` (converged at the current parameters) as the warm start; the former warm
    /// start becomes the secant's second point unless it was at the same parameters.
    pub(crate) fn keep_warm(&mut self, y: &[f64]) {
        if self.has_warm && !bitwise_eq(&self.warm_params, &self.params) {
            std::mem::swap(&mut self.previous, &mut self.warm);
            std::mem::swap(&mut self.previous_params, &mut self.warm_params);
            self.has_previous = true;
        }
        self.warm.clear();
        self.warm.extend_from_slice(y);
        self.warm_params.clear();
        self.warm_params.extend_from_slice(&self.params);
        self.has_warm = true;
    }

    /// Overwrites `y` with the secant predictor at the current parameters
    /// ([`Predictor::Secant`](super::Predictor::Secant)); returns false, leaving `y` alone, when
    /// it does not apply.
    pub(crate) fn secant(&self, y: &mut [f64]) -> bool {
        if !(self.has_warm && self.has_previous) || self.previous_params.len() != self.params.len() {
            return false;
        }
        let (p, p1, p0) = (&self.params, &self.warm_params, &self.previous_params);
        let (mut d0d0, mut d1d0, mut d1d1) = (0.0, 0.0, 0.0);
        for k in 0..p.len() {
            let (d0, d1) = (p1[k] - p0[k], p[k] - p1[k]);
            d0d0 += d0 * d0;
            d1d0 += d1 * d0;
            d1d1 += d1 * d1;
        }
        if !(d0d0 > 0.0 && d1d1 > 0.0) {
            return false;
        }
        let t = d1d0 / d0d0;
        // On the line through the last two parameter vectors (up to rounding)?
        let off: f64 = (0..p.len()).map(|k| ((p[k] - p1[k]) - t * (p1[k] - p0[k])).powi(2)).sum();
        if off.is_nan() || off > 1e-18 * d1d1 || !(-1.0..=4.0).contains(&t) {
            return false;
        }
        for ((yk, &w), &v) in y.iter_mut().zip(&self.warm).zip(&self.previous) {
            *yk = w + t * (w - v);
        }
        true
    }

    fn assemble(&mut self, y: &[f64]) -> Result<(), EvalError> {
        let def = &*self.def;
        self.jacobian.assemble(&def.sub, (&def.states, &def.params, &def.residuals), y, &mut self.values)
    }

    pub(crate) fn factor(&mut self, y: &[f64]) -> Result<(), JacobianError> {
        self.assemble(y)?;
        if self.factorization.is_none() {
            self.factorization = Some(self.def.options.linear.analyze(&self.jacobian.pattern)?);
        }
        self.factored_valid = false;
        self.factorization.as_mut().expect("analysed above").factor(&self.values)?;
        self.factored_y.clear();
        self.factored_y.extend_from_slice(y);
        self.factored_params.clear();
        self.factored_params.extend_from_slice(&self.params);
        self.factored_valid = true;
        Ok(())
    }

    /// Factorizes `∂R/∂y + shift·I` at `y` (see [`NonlinearSystem::factor_jacobian_shifted`]).
    /// The factorization is marked as not the Jacobian's, so the adjoint refactorizes.
    pub(crate) fn factor_shifted(&mut self, y: &[f64], shift: f64) -> Result<(), JacobianError> {
        if !shift.is_finite() {
            return Err(JacobianError::Linear(LinearError::Dimension(format!(
                "{}: the shift {shift} of the Jacobian is not finite",
                self.def.label
            ))));
        }
        self.assemble(y)?;
        let pattern = &self.jacobian.pattern;
        for c in 0..pattern.ncols {
            let Some(at) = pattern.position(c, c) else {
                return Err(JacobianError::Linear(LinearError::Unsupported(format!(
                    "{}: shifting a Jacobian whose pattern lacks the diagonal entry ({c}, {c})",
                    self.def.label
                ))));
            };
            self.values[at] += shift;
        }
        if self.factorization.is_none() {
            self.factorization = Some(self.def.options.linear.analyze(&self.jacobian.pattern)?);
        }
        self.factored_valid = false;
        self.factorization.as_mut().expect("analysed above").factor(&self.values)?;
        Ok(())
    }

    pub(crate) fn solve_transpose(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.adjoint_solves += 1;
        match self.factorization.as_mut() {
            Some(f) => f.solve_transpose_in_place(rhs),
            None => Err(LinearError::Singular("no factorization of the Jacobian is available".into())),
        }
    }

    pub(crate) fn solve_forward(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.adjoint_solves += 1;
        match self.factorization.as_mut() {
            Some(f) => f.solve_in_place(rhs),
            None => Err(LinearError::Singular("no factorization of the Jacobian is available".into())),
        }
    }

    pub(crate) fn n(&self) -> usize {
        self.def.state_sizes.iter().sum()
    }

    pub(crate) fn block_ranges(&self) -> Vec<Range<usize>> {
        let mut at = 0;
        self.def
            .state_sizes
            .iter()
            .map(|&n| {
                at += n;
                at - n..at
            })
            .collect()
    }
}

fn bitwise_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl OpState for ImplicitState {
    fn reset(&mut self) {
        self.has_warm = false;
        self.has_previous = false;
        self.factored_valid = false;
        self.reference = None;
        self.residual.reset_state();
        self.jacobian.reset_state();
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
    fn attach(&mut self, op: &'static str) {
        if op != super::op::IMPLICIT {
            self.adjoint_attached = true;
        }
    }
    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("implicit_solves", self.solves),
            ("newton_iterations", self.iterations),
            ("factorizations_in_solve", self.solve_factorizations),
            ("factorizations_in_adjoint", self.adjoint_factorizations),
            ("adjoint_solves", self.adjoint_solves),
            ("jacobian_colors", self.jacobian.n_colors() as u64),
        ]
    }
    fn warm_start_label(&self) -> Option<&str> {
        Some(&self.def.label)
    }
    fn set_warm_start(&mut self, y: &[f64]) -> Result<(), String> {
        if y.len() != self.def.guess.len() {
            return Err(format!("{} states expected, got {}", self.def.guess.len(), y.len()));
        }
        self.warm.clear();
        self.warm.extend_from_slice(y);
        // Its parameters are unknown here: the secant predictor needs two states at known
        // parameters and starts again from this one.
        self.warm_params.clear();
        self.has_warm = true;
        self.has_previous = false;
        self.factored_valid = false;
        Ok(())
    }
}

/// The implicit operation's residual system as the nonlinear solver sees it.
pub(crate) struct System<'a> {
    pub(crate) st: &'a mut ImplicitState,
}

impl NonlinearSystem for System<'_> {
    fn len(&self) -> usize {
        self.st.n()
    }

    fn label(&self) -> &str {
        &self.st.def.label
    }

    fn residual(&mut self, y: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        let st = &mut *self.st;
        let mut at = 0;
        for (k, &s) in st.def.states.iter().enumerate() {
            let n = st.def.state_sizes[k];
            if st.residual.has_input(s) {
                st.residual.set(s, &y[at..at + n])?;
            }
            at += n;
        }
        st.residual.run()?;
        let mut at = 0;
        for &rv in &st.def.residuals {
            let values = st.residual.get(rv)?;
            r[at..at + values.len()].copy_from_slice(values);
            at += values.len();
        }
        Ok(())
    }

    fn factor_jacobian(&mut self, y: &[f64]) -> Result<(), JacobianError> {
        if self.st.factored_here(y) {
            return Ok(());
        }
        self.st.solve_factorizations += 1;
        self.st.factor(y)
    }

    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        match self.st.factorization.as_mut() {
            Some(f) => f.solve_in_place(rhs),
            None => Err(LinearError::Singular("solve called before factor_jacobian".into())),
        }
    }

    fn factor_jacobian_shifted(&mut self, y: &[f64], shift: f64) -> Result<(), JacobianError> {
        self.st.solve_factorizations += 1;
        self.st.factor_shifted(y, shift)
    }

    fn inertia(&self) -> Option<Inertia> {
        self.st.factorization.as_ref().and_then(|f| f.inertia())
    }

    fn blocks(&self) -> Vec<Range<usize>> {
        self.st.block_ranges()
    }

    fn factor_block(&mut self, b: usize, y: &[f64]) -> Result<(), JacobianError> {
        let st = &mut *self.st;
        st.assemble(y)?;
        st.solve_factorizations += 1;
        let ranges = st.block_ranges();
        let range = ranges[b].clone();
        if st.blocks[b].is_none() {
            let p = &st.jacobian.pattern;
            let mut entries = Vec::new();
            for c in range.clone() {
                for pos in p.col_starts[c]..p.col_starts[c + 1] {
                    let r = p.row_indices[pos];
                    if range.contains(&r) {
                        entries.push((r - range.start, c - range.start));
                    }
                }
            }
            let n = range.len();
            let block_pattern = SparsityPattern::from_entries(n, n, &entries);
            let mut positions = Vec::with_capacity(block_pattern.nnz());
            for c in 0..n {
                for &r in &block_pattern.row_indices[block_pattern.col_starts[c]..block_pattern.col_starts[c + 1]] {
                    positions.push(p.position(r + range.start, c + range.start).expect("entry of the full pattern"));
                }
            }
            let factorization = st.def.options.linear.analyze(&block_pattern)?;
            let values = vec![0.0; positions.len()];
            st.blocks[b] = Some(Block { positions, values, factorization });
        }
        let block = st.blocks[b].as_mut().expect("created above");
        for (v, &pos) in block.values.iter_mut().zip(&block.positions) {
            *v = st.values[pos];
        }
        block.factorization.factor(&block.values)?;
        Ok(())
    }

    fn solve_block(&mut self, b: usize, rhs: &mut [f64]) -> Result<(), LinearError> {
        match self.st.blocks[b].as_mut() {
            Some(block) => block.factorization.solve_in_place(rhs),
            None => Err(LinearError::Singular(format!("solve_block({b}) called before factor_block"))),
        }
    }

    fn lower_bounds(&self) -> Option<&[f64]> {
        self.st.def.lower.as_deref()
    }

    fn upper_bounds(&self) -> Option<&[f64]> {
        self.st.def.upper.as_deref()
    }
}
