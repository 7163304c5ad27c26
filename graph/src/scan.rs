//! Time loops: a body sub-graph applied over steps with a loop-carried state and per-step
//! inputs and outputs (`scan`), whose reverse mode stores only checkpoints of the carried state
//! and recomputes the rest.
//!
//! Forward mode is another scan (the body's tangent graph carried alongside), so it can be
//! differentiated again. Reverse mode is a model operation: recursive bisection over the steps
//! with at most `checkpoints` stored carries, recomputing forward from the nearest one, so
//! stored memory grows like `min(checkpoints, log₂ n)` carries instead of `n`, at the price of
//! about `log₂ n` extra forward sweeps; a range whose carries all fit in the slots left is
//! swept forward once storing them, so with `checkpoints` near `√n` the reverse sweep
//! recomputes about two forward sweeps. It declines second derivatives (use forward mode over
//! it, or store every step).
//!
//! When every step is stored (`checkpoints ≥ n_steps`) and the program also runs the reverse
//! sweep, the forward sweep keeps each step's carry and a copy of each step's run states that
//! can be copied ([`OpState::snapshot`]: the factorizations of dense solves), and the reverse
//! sweep restores them step by step instead of recomputing: a body with one dense solve then
//! costs one factorization per step for the whole gradient (the forward sweep's), where a
//! recomputing sweep pays one more per step for the recomputation and the adjoint solve
//! together. The memory is the user's choice: `checkpoints` bounds the stored carries, and
//! [`ScanOptions::keep_step_states`] turns off the stored states (for a dense solve, `2·n²`
//! floats per step). With fewer checkpoints the sweep recomputes from them, reusing its two
//! compiled programs (forward step and reverse step) across steps and runs; each reverse
//! step's adjoint solve then shares the factorization its recomputed primal solve made.
//!
//! Counters (summed over runs): `scan_peak_stored_floats` (carries and stored states),
//! `scan_reverse_steps`, `scan_recomputed_steps` (forward steps run by the reverse sweep), and
//! the counters of the body's operations (for example `linear_solve_factorizations`) summed
//! over the forward and reverse step programs.

use crate::array::{Array, ArrayMut, ArrayRef};
use crate::autodiff::{jvp, vjp};
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::VarId;
use crate::op::{EvalCtx, Op, OpState, Site, StateKey, Tangent};
use crate::program::Program;
use crate::shape::{Shape, ShapeError};
use crate::structural::materialize;
use std::any::Any;
use std::sync::Arc;

/// Options of a [`scan`].
#[derive(Clone, Debug, PartialEq)]
pub struct ScanOptions {
    /// A name for messages.
    pub name: String,
    /// Most carried states the reverse sweep stores at once; `usize::MAX` stores every step.
    pub checkpoints: usize,
    /// When every step is stored, also keep each step's copyable run states (dense
    /// factorizations) from the forward sweep for the reverse sweep, so it factorizes nothing
    /// again. On by default; off trades one factorization per reverse step for the memory.
    pub keep_step_states: bool,
}

impl ScanOptions {
    /// Options with `checkpoints` stored carries (and step states kept when all are stored).
    pub fn new(name: &str, checkpoints: usize) -> Self {
        ScanOptions { name: name.to_string(), checkpoints, keep_step_states: true }
    }
}

/// What a body builder returns: the next carried state and the step's outputs.
pub struct StepOutputs {
    /// The carried state after the step, one per carried variable (same shapes).
    pub carry: Vec<VarId>,
    /// Per-step outputs, stacked along a new leading axis by the scan.
    pub outputs: Vec<VarId>,
}

#[derive(Debug)]
struct ScanDef {
    label: String,
    body: Graph,
    carry_in: Vec<VarId>,
    x_in: Vec<VarId>,
    param_in: Vec<VarId>,
    carry_out: Vec<VarId>,
    y_out: Vec<VarId>,
    n_steps: usize,
    checkpoints: usize,
    keep_step_states: bool,
    carry_shapes: Vec<Shape>,
    x_shapes: Vec<Shape>,
    param_shapes: Vec<Shape>,
    y_shapes: Vec<Shape>,
    key: StateKey,
}

impl ScanDef {
    fn n_carry(&self) -> usize {
        self.carry_shapes.iter().map(|s| s.size()).sum()
    }
    /// Whether the reverse sweep stores every step (no recomputation from checkpoints).
    fn stores_every_step(&self) -> bool {
        self.checkpoints >= self.n_steps
    }
    fn stacked(&self, s: &Shape) -> Shape {
        let mut d = vec![self.n_steps];
        d.extend_from_slice(s.dims());
        Shape::new(d)
    }
    fn check_inputs(&self, inputs: &[Shape]) -> Result<(), ShapeError> {
        let (c, x, p) = (self.carry_shapes.len(), self.x_shapes.len(), self.param_shapes.len());
        if inputs.len() != c + x + p {
            return Err(ShapeError::new(format!("{}: {} inputs, expected {}", self.label, inputs.len(), c + x + p)));
        }
        for (k, s) in self.carry_shapes.iter().enumerate() {
            if &inputs[k] != s {
                return Err(ShapeError::new(format!(
                    "{}: initial carry {k} has shape {}, expected {s}",
                    self.label, inputs[k]
                )));
            }
        }
        for (k, s) in self.x_shapes.iter().enumerate() {
            let want = self.stacked(s);
            if inputs[c + k] != want {
                return Err(ShapeError::new(format!(
                    "{}: per-step input {k} has shape {}, expected {want}",
                    self.label,
                    inputs[c + k]
                )));
            }
        }
        for (k, s) in self.param_shapes.iter().enumerate() {
            if &inputs[c + x + k] != s {
                return Err(ShapeError::new(format!(
                    "{}: parameter {k} has shape {}, expected {s}",
                    self.label,
                    inputs[c + x + k]
                )));
            }
        }
        Ok(())
    }
}

/// Adds a loop over `n_steps` steps.
///
/// `init` are the initial carried variables; `xs` per-step inputs with a leading axis of length
/// `n_steps`; `params` inputs used by every step. `body` receives a fresh sub-graph and, in it,
/// one variable per carried state, per-step input (one step's slice) and parameter, and
/// returns the next carry and the step's outputs. Returns the final carry followed by each
/// per-step output stacked along a new leading axis.
///
/// # Errors
/// If the body fails, returns a carry of the wrong number or shapes, or uses other inputs.
#[track_caller]
pub fn scan(
    g: &mut Graph,
    init: &[VarId],
    xs: &[VarId],
    params: &[VarId],
    n_steps: usize,
    body: impl FnOnce(&mut Graph, &[VarId], &[VarId], &[VarId]) -> Result<StepOutputs, GraphError>,
    options: ScanOptions,
) -> Result<Vec<VarId>, GraphError> {
    for &v in init.iter().chain(xs).chain(params) {
        g.check_var(v)?;
    }
    let label = options.name.clone();
    let invalid = |m: String| GraphError::Invalid(format!("scan {label}: {m}"));
    if n_steps == 0 {
        return Err(invalid("a loop needs at least one step".into()));
    }
    if options.checkpoints == 0 {
        return Err(invalid("checkpoints must be at least 1".into()));
    }
    let mut sub = Graph::new();
    let carry_shapes: Vec<Shape> = init.iter().map(|&v| g.shape(v).clone()).collect();
    let mut x_shapes = Vec::new();
    for &x in xs {
        let s = g.shape(x);
        if s.rank() == 0 || s[0] != n_steps {
            return Err(invalid(format!(
                "per-step input {} has shape {s}; its leading axis must be {n_steps}",
                g.label(x)
            )));
        }
        x_shapes.push(Shape::from(&s[1..]));
    }
    let param_shapes: Vec<Shape> = params.iter().map(|&v| g.shape(v).clone()).collect();
    let carry_in: Vec<VarId> =
        carry_shapes.iter().enumerate().map(|(k, s)| sub.input(&format!("carry{k}"), s.clone())).collect();
    let x_in: Vec<VarId> = x_shapes.iter().enumerate().map(|(k, s)| sub.input(&format!("x{k}"), s.clone())).collect();
    let param_in: Vec<VarId> =
        param_shapes.iter().enumerate().map(|(k, s)| sub.input(&format!("p{k}"), s.clone())).collect();
    let out = body(&mut sub, &carry_in, &x_in, &param_in)?;
    if out.carry.len() != carry_in.len() {
        return Err(invalid(format!("the body returns {} carried values for {}", out.carry.len(), carry_in.len())));
    }
    for (k, (&c, s)) in out.carry.iter().zip(&carry_shapes).enumerate() {
        if sub.shape(c) != s {
            return Err(invalid(format!("carry {k} changes shape from {s} to {}", sub.shape(c))));
        }
    }
    let mut outs: Vec<VarId> = out.carry.clone();
    outs.extend(&out.outputs);
    let needed = sub.ancestors(&outs);
    let leaves: Vec<VarId> = carry_in.iter().chain(&x_in).chain(&param_in).copied().collect();
    if let Some(v) = sub.var_ids().find(|&v| needed.vars[v] && sub.is_input(v) && !leaves.contains(&v)) {
        return Err(invalid(format!(
            "the body uses {}, which is not a carry, per-step input or parameter",
            sub.label(v)
        )));
    }
    // Compile once now so a body that cannot run is reported at build time.
    Program::compile(&sub, &outs)?;
    let def = ScanDef {
        label,
        y_shapes: out.outputs.iter().map(|&y| sub.shape(y).clone()).collect(),
        body: sub,
        carry_in,
        x_in,
        param_in,
        carry_out: out.carry,
        y_out: out.outputs,
        n_steps,
        checkpoints: options.checkpoints,
        keep_step_states: options.keep_step_states,
        carry_shapes,
        x_shapes,
        param_shapes,
        key: StateKey::fresh(),
    };
    let mut inputs: Vec<VarId> = init.to_vec();
    inputs.extend(xs);
    inputs.extend(params);
    g.apply(Scan { def: Arc::new(def) }, &inputs)
}

/// The loop itself: inputs (initial carry, per-step inputs, parameters), outputs (final
/// carry, stacked per-step outputs).
#[derive(Debug, Clone)]
struct Scan {
    def: Arc<ScanDef>,
}

/// The body's reverse program and the ids of its seeds and results.
struct ReverseStep {
    program: Program,
    carry_seeds: Vec<VarId>,
    y_seeds: Vec<VarId>,
    bars: Vec<Tangent>,
}

/// A forward sweep kept for the reverse sweep when every step is stored: the inputs it ran
/// from, the carry before each step, and each step's copied run states.
#[derive(Default)]
struct Recorded {
    valid: bool,
    inputs: Vec<f64>,
    carries: Vec<f64>,
    states: Vec<Vec<(StateKey, Box<dyn OpState>)>>,
}

impl Recorded {
    /// Starts a new recording from these inputs.
    fn start(&mut self, inputs: &[ArrayRef<'_>]) {
        self.valid = false;
        self.inputs.clear();
        for x in inputs {
            self.inputs.extend_from_slice(x.data);
        }
        self.carries.clear();
        self.states.clear();
    }
    /// Whether the recording is complete and was made from bitwise these inputs.
    fn matches(&self, inputs: &[ArrayRef<'_>]) -> bool {
        if !self.valid {
            return false;
        }
        let mut at = 0;
        for x in inputs {
            let n = x.data.len();
            if at + n > self.inputs.len()
                || !self.inputs[at..at + n].iter().zip(x.data).all(|(a, b)| a.to_bits() == b.to_bits())
            {
                return false;
            }
            at += n;
        }
        at == self.inputs.len()
    }
    /// Floats held: carries and states.
    fn stored_floats(&self) -> u64 {
        let states: usize = self.states.iter().flatten().map(|(_, s)| s.stored_len()).sum();
        (self.carries.len() + states) as u64
    }
}

struct ScanState {
    step: Program,
    reverse: Option<ReverseStep>,
    carry: Vec<f64>,
    /// Whether a reverse sweep of this loop runs in the same program (then a forward sweep
    /// that stores every step records itself for it).
    reverse_attached: bool,
    recorded: Recorded,
    peak_stored_floats: u64,
    reverse_steps: u64,
    recomputed_steps: u64,
}

impl OpState for ScanState {
    fn reset(&mut self) {
        self.step.reset_state();
        if let Some(r) = &mut self.reverse {
            r.program.reset_state();
        }
        self.recorded.valid = false;
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
    fn attach(&mut self, op: &'static str) {
        if op == "scan_reverse" {
            self.reverse_attached = true;
        }
    }
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut all = vec![
            ("scan_peak_stored_floats", self.peak_stored_floats),
            ("scan_reverse_steps", self.reverse_steps),
            ("scan_recomputed_steps", self.recomputed_steps),
        ];
        let mut inner = self.step.counters();
        if let Some(r) = &self.reverse {
            inner.extend(r.program.counters());
        }
        for (name, v) in inner {
            match all.iter_mut().find(|(n, _)| *n == name) {
                Some(entry) => entry.1 += v,
                None => all.push((name, v)),
            }
        }
        all
    }
}

fn new_state(def: &ScanDef) -> Box<dyn OpState> {
    let mut outs: Vec<VarId> = def.carry_out.clone();
    outs.extend(&def.y_out);
    let step = Program::compile(&def.body, &outs).expect("the loop body compiled when the scan was built");
    Box::new(ScanState {
        step,
        reverse: None,
        carry: vec![0.0; def.n_carry()],
        reverse_attached: false,
        recorded: Recorded::default(),
        peak_stored_floats: 0,
        reverse_steps: 0,
        recomputed_steps: 0,
    })
}

fn split_steps<'a>(
    inputs: &'a [ArrayRef<'a>],
    def: &ScanDef,
) -> (&'a [ArrayRef<'a>], &'a [ArrayRef<'a>], &'a [ArrayRef<'a>]) {
    let (c, x) = (def.carry_shapes.len(), def.x_shapes.len());
    (&inputs[..c], &inputs[c..c + x], &inputs[c + x..c + x + def.param_shapes.len()])
}

/// Runs one step of the body from `carry`, leaving the next carry in `carry`.
fn advance(
    def: &ScanDef,
    prog: &mut Program,
    carry: &mut [f64],
    xs: &[ArrayRef<'_>],
    t: usize,
) -> Result<(), EvalError> {
    let mut at = 0;
    for (k, &c) in def.carry_in.iter().enumerate() {
        let n = def.carry_shapes[k].size();
        if prog.has_input(c) {
            prog.set(c, &carry[at..at + n])?;
        }
        at += n;
    }
    for (k, &x) in def.x_in.iter().enumerate() {
        let n = def.x_shapes[k].size();
        if prog.has_input(x) {
            prog.set(x, &xs[k].data[t * n..(t + 1) * n])?;
        }
    }
    prog.run()?;
    let mut at = 0;
    for &c in &def.carry_out {
        let v = prog.get(c)?;
        carry[at..at + v.len()].copy_from_slice(v);
        at += v.len();
    }
    Ok(())
}

fn set_params(def: &ScanDef, prog: &mut Program, params: &[ArrayRef<'_>]) -> Result<(), EvalError> {
    for (k, &p) in def.param_in.iter().enumerate() {
        if prog.has_input(p) {
            prog.set(p, params[k].data)?;
        }
    }
    Ok(())
}

impl Op for Scan {
    fn name(&self) -> &'static str {
        "scan"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        self.def.check_inputs(inputs)?;
        let mut out = self.def.carry_shapes.clone();
        out.extend(self.def.y_shapes.iter().map(|s| self.def.stacked(s)));
        Ok(out)
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let def = &*self.def;
        let st =
            ctx.state::<ScanState>().ok_or_else(|| EvalError::input(format!("{}: run state missing", def.label)))?;
        let (init, xs, params) = split_steps(x, def);
        set_params(def, &mut st.step, params)?;
        let mut at = 0;
        for c in init {
            st.carry[at..at + c.data.len()].copy_from_slice(c.data);
            at += c.data.len();
        }
        // The reverse sweep of this program will want every step: keep them as they pass.
        let record = st.reverse_attached && def.stores_every_step();
        if record {
            st.recorded.start(x);
        }
        let n_c = def.carry_shapes.len();
        for t in 0..def.n_steps {
            if record {
                st.recorded.carries.extend_from_slice(&st.carry);
            }
            let mut carry = std::mem::take(&mut st.carry);
            let r = advance(def, &mut st.step, &mut carry, xs, t);
            st.carry = carry;
            r.map_err(|e| EvalError { message: format!("{} step {t}: {}", def.label, e), ..e })?;
            if record && def.keep_step_states {
                st.recorded.states.push(st.step.snapshot_states());
            }
            for (k, &yv) in def.y_out.iter().enumerate() {
                let v = st.step.get(yv)?;
                y[n_c + k].data[t * v.len()..(t + 1) * v.len()].copy_from_slice(v);
            }
        }
        if record {
            st.recorded.valid = true;
            st.peak_stored_floats = st.peak_stored_floats.max(st.recorded.stored_floats());
        }
        let mut at = 0;
        for out in y[..n_c].iter_mut() {
            let n = out.data.len();
            out.data.copy_from_slice(&st.carry[at..at + n]);
            at += n;
        }
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        let def = &self.def;
        if x_dot.iter().all(Option::is_none) {
            return Ok(vec![None; at.outputs().len()]);
        }
        let (c, xn) = (def.carry_shapes.len(), def.x_shapes.len());
        let ins = at.inputs();
        let dots: Vec<VarId> = ins.iter().zip(x_dot).map(|(&v, t)| materialize(g, *t, v)).collect();
        // The tangent loop carries (c, ċ), reads (x, ẋ) and uses (p, ṗ).
        let mut init: Vec<VarId> = ins[..c].to_vec();
        init.extend(&dots[..c]);
        let mut xs: Vec<VarId> = ins[c..c + xn].to_vec();
        xs.extend(&dots[c..c + xn]);
        let mut params: Vec<VarId> = ins[c + xn..].to_vec();
        params.extend(&dots[c + xn..]);
        let body_def = def.clone();
        let outs = scan(
            g,
            &init,
            &xs,
            &params,
            def.n_steps,
            move |s, carry, x, p| {
                let nc = body_def.carry_in.len();
                let nx = body_def.x_in.len();
                let np = body_def.param_in.len();
                let mut leaves: Vec<(VarId, VarId)> =
                    body_def.carry_in.iter().copied().zip(carry[..nc].iter().copied()).collect();
                leaves.extend(body_def.x_in.iter().copied().zip(x[..nx].iter().copied()));
                leaves.extend(body_def.param_in.iter().copied().zip(p[..np].iter().copied()));
                let mut prim: Vec<VarId> = body_def.carry_out.clone();
                prim.extend(&body_def.y_out);
                let primal = s.inline(&body_def.body, &leaves, &prim)?;
                let mut wrt: Vec<VarId> = carry[..nc].to_vec();
                wrt.extend(&x[..nx]);
                wrt.extend(&p[..np]);
                let mut seeds: Vec<VarId> = carry[nc..].to_vec();
                seeds.extend(&x[nx..]);
                seeds.extend(&p[np..]);
                let tangents = jvp(s, &primal, &wrt, &seeds)?;
                let tangents: Vec<VarId> =
                    tangents.into_iter().zip(&primal).map(|(t, &v)| materialize(s, t, v)).collect();
                let n_out = body_def.carry_out.len();
                let mut carry_next = primal[..n_out].to_vec();
                carry_next.extend(&tangents[..n_out]);
                let mut outputs = primal[n_out..].to_vec();
                outputs.extend(&tangents[n_out..]);
                Ok(StepOutputs { carry: carry_next, outputs })
            },
            ScanOptions {
                name: format!("{}_tangent", def.label),
                checkpoints: def.checkpoints,
                keep_step_states: def.keep_step_states,
            },
        )?;
        let n_y = def.y_shapes.len();
        let mut result: Vec<Tangent> = outs[c..2 * c].iter().map(|&v| Some(v)).collect();
        result.extend(outs[2 * c + n_y..].iter().map(|&v| Some(v)));
        Ok(result)
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        if y_bar.iter().all(Option::is_none) || !wanted.iter().any(|w| *w) {
            return Ok(vec![None; at.inputs().len()]);
        }
        let mut inputs: Vec<VarId> = at.inputs().to_vec();
        for (t, &o) in y_bar.iter().zip(at.outputs()) {
            inputs.push(materialize(g, *t, o));
        }
        let bars = g.apply(ScanReverse { def: self.def.clone() }, &inputs)?;
        Ok(bars.into_iter().zip(wanted).map(|(b, &w)| w.then_some(b)).collect())
    }
    fn state_key(&self) -> Option<StateKey> {
        Some(self.def.key)
    }
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        Some(new_state(&self.def))
    }
    fn describe(&self) -> String {
        format!("{} steps={}", self.def.label, self.def.n_steps)
    }
}

/// The reverse sweep of a scan: inputs (initial carry, per-step inputs, parameters, final-carry
/// cotangent, stacked output cotangents), outputs (cotangents of the initial carry, per-step
/// inputs and parameters).
#[derive(Debug, Clone)]
struct ScanReverse {
    def: Arc<ScanDef>,
}

/// The body's reverse program: inputs (carry, x, params, carry_bar_next, y_bar), outputs
/// (carry_bar, x_bar, p_bar).
fn reverse_program(def: &ScanDef) -> Result<ReverseStep, GraphError> {
    let mut h = def.body.clone();
    let carry_seeds: Vec<VarId> = def
        .carry_shapes
        .iter()
        .enumerate()
        .map(|(k, s)| h.input_with(&format!("carry_bar{k}"), Array::zeros(s.clone())))
        .collect();
    let y_seeds: Vec<VarId> = def
        .y_shapes
        .iter()
        .enumerate()
        .map(|(k, s)| h.input_with(&format!("y_bar{k}"), Array::zeros(s.clone())))
        .collect();
    let mut outs: Vec<VarId> = def.carry_out.clone();
    outs.extend(&def.y_out);
    let mut seeds = carry_seeds.clone();
    seeds.extend(&y_seeds);
    let mut wrt: Vec<VarId> = def.carry_in.clone();
    wrt.extend(&def.x_in);
    wrt.extend(&def.param_in);
    let bars = vjp(&mut h, &outs, &seeds, &wrt)?;
    let program_outputs: Vec<VarId> = bars.iter().flatten().copied().collect();
    let program = if program_outputs.is_empty() {
        Program::compile(&h, &def.carry_out)?
    } else {
        Program::compile(&h, &program_outputs)?
    };
    Ok(ReverseStep { program, carry_seeds, y_seeds, bars })
}

/// Runs the forward sweep from `carry0`, recording every step's carry and copyable run states
/// for a reverse sweep that stores every step.
fn record_forward(
    def: &ScanDef,
    st: &mut ScanState,
    inputs: &[ArrayRef<'_>],
    carry0: &[f64],
    xs: &[ArrayRef<'_>],
) -> Result<(), EvalError> {
    st.recorded.start(inputs);
    let mut c = carry0.to_vec();
    for t in 0..def.n_steps {
        st.recorded.carries.extend_from_slice(&c);
        if t + 1 == def.n_steps && !def.keep_step_states {
            break; // the last step's carry-out is not needed
        }
        advance(def, &mut st.step, &mut c, xs, t)
            .map_err(|e| EvalError { message: format!("{} step {t}: {}", def.label, e), ..e })?;
        st.recomputed_steps += 1;
        if def.keep_step_states {
            st.recorded.states.push(st.step.snapshot_states());
        }
    }
    st.recorded.valid = true;
    st.peak_stored_floats = st.peak_stored_floats.max(st.recorded.stored_floats());
    Ok(())
}

impl Op for ScanReverse {
    fn name(&self) -> &'static str {
        "scan_reverse"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let def = &self.def;
        let n_in = def.carry_shapes.len() + def.x_shapes.len() + def.param_shapes.len();
        if inputs.len() != n_in + def.carry_shapes.len() + def.y_shapes.len() {
            return Err(ShapeError::new(format!("{}: wrong number of inputs to its reverse sweep", def.label)));
        }
        def.check_inputs(&inputs[..n_in])?;
        Ok(inputs[..n_in].to_vec())
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let def = &*self.def;
        let st =
            ctx.state::<ScanState>().ok_or_else(|| EvalError::input(format!("{}: run state missing", def.label)))?;
        let (nc, nx, np) = (def.carry_shapes.len(), def.x_shapes.len(), def.param_shapes.len());
        let n_in = nc + nx + np;
        let (init, xs, params) = split_steps(&x[..n_in], def);
        let carry_bar_final = &x[n_in..n_in + nc];
        let ys_bar = &x[n_in + nc..];
        if st.reverse.is_none() {
            let r = reverse_program(def)
                .map_err(|e| EvalError::input(format!("{}: building the reverse step: {e}", def.label)))?;
            st.reverse = Some(r);
        }
        set_params(def, &mut st.step, params)?;
        set_params(def, &mut st.reverse.as_mut().expect("built above").program, params)?;
        for out in y.iter_mut() {
            out.data.fill(0.0);
        }
        let n_carry = def.n_carry();
        let mut carry0 = Vec::with_capacity(n_carry);
        for c in init {
            carry0.extend_from_slice(c.data);
        }
        let mut carry_bar = Vec::with_capacity(n_carry);
        for c in carry_bar_final {
            carry_bar.extend_from_slice(c.data);
        }
        if def.stores_every_step() && !st.recorded.matches(&x[..n_in]) {
            // No forward sweep of these inputs ran in this program (or it was not recorded):
            // run one now.
            record_forward(def, st, &x[..n_in], &carry0, xs)?;
        }
        let mut sweep = Sweep { def, st, xs, ys_bar, y, carry_bar, stored: 0 };
        if def.stores_every_step() {
            sweep.reverse_stored()?;
        } else {
            sweep.reverse(0, def.n_steps, def.checkpoints - 1, &carry0)?;
        }
        // The cotangent of the initial carry is what the sweep left.
        let Sweep { carry_bar, y, .. } = sweep;
        let mut at = 0;
        for out in y[..nc].iter_mut() {
            let n = out.data.len();
            out.data.copy_from_slice(&carry_bar[at..at + n]);
            at += n;
        }
        Ok(())
    }
    fn jvp(&self, _: &mut Graph, _: &Site, _: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        Err(GraphError::NotDifferentiable {
            op: "scan_reverse".into(),
            op_id: None,
            reason: format!(
                "the checkpointed reverse sweep of {} declines second derivatives; use forward mode over the loop",
                self.def.label
            ),
        })
    }
    fn vjp(&self, _: &mut Graph, _: &Site, _: &[Tangent], _: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        Err(GraphError::NotDifferentiable {
            op: "scan_reverse".into(),
            op_id: None,
            reason: format!(
                "the checkpointed reverse sweep of {} declines second derivatives; use forward mode over the loop",
                self.def.label
            ),
        })
    }
    fn state_key(&self) -> Option<StateKey> {
        Some(self.def.key)
    }
    fn new_state(&self) -> Option<Box<dyn OpState>> {
        Some(new_state(&self.def))
    }
}

/// The recursive checkpointed reverse sweep.
struct Sweep<'s, 'a, 'b> {
    def: &'s ScanDef,
    st: &'s mut ScanState,
    xs: &'s [ArrayRef<'a>],
    ys_bar: &'s [ArrayRef<'a>],
    y: &'s mut [ArrayMut<'b>],
    /// Cotangent of the carry at the current position of the sweep.
    carry_bar: Vec<f64>,
    /// Carried states currently stored, in floats.
    stored: u64,
}

impl Sweep<'_, '_, '_> {
    /// Reverses every step from the recorded forward sweep.
    fn reverse_stored(&mut self) -> Result<(), EvalError> {
        let m = self.def.n_carry();
        for t in (0..self.def.n_steps).rev() {
            let carry = std::mem::take(&mut self.st.recorded.carries);
            let r = self.reverse_step(t, &carry[t * m..(t + 1) * m]);
            self.st.recorded.carries = carry;
            r?;
        }
        Ok(())
    }

    /// Reverses steps `a..b` given the carry at step `a`, with `slots` more carries storable.
    fn reverse(&mut self, a: usize, b: usize, slots: usize, carry_a: &[f64]) -> Result<(), EvalError> {
        let n = carry_a.len() as u64;
        self.stored += n;
        self.st.peak_stored_floats = self.st.peak_stored_floats.max(self.stored);
        let result = self.reverse_inner(a, b, slots, carry_a);
        self.stored -= n;
        result
    }

    fn reverse_inner(&mut self, a: usize, b: usize, slots: usize, carry_a: &[f64]) -> Result<(), EvalError> {
        if b - a == 1 {
            return self.reverse_step(a, carry_a);
        }
        if slots == 0 {
            // No room left: recompute from `a` for every step, last step first.
            for t in (a..b).rev() {
                let mut c = carry_a.to_vec();
                for s in a..t {
                    advance(self.def, &mut self.st.step, &mut c, self.xs, s)?;
                    self.st.recomputed_steps += 1;
                }
                self.stored += c.len() as u64;
                self.st.peak_stored_floats = self.st.peak_stored_floats.max(self.stored);
                let r = self.reverse_step(t, &c);
                self.stored -= c.len() as u64;
                r?;
            }
            return Ok(());
        }
        if slots >= b - a - 1 {
            // Room for every carry of the range: one forward pass stores them, and each step is
            // reversed from its own (b − a − 1 recomputed steps instead of bisecting down to
            // single steps, which recomputes about ½(b − a)·log₂(b − a)).
            let n = carry_a.len();
            let mut stored = carry_a.to_vec();
            for s in a..b - 1 {
                let mut c = stored[stored.len() - n..].to_vec();
                advance(self.def, &mut self.st.step, &mut c, self.xs, s)?;
                self.st.recomputed_steps += 1;
                stored.extend_from_slice(&c);
            }
            let extra = (stored.len() - n) as u64;
            self.stored += extra;
            self.st.peak_stored_floats = self.st.peak_stored_floats.max(self.stored);
            let mut result = Ok(());
            for t in (a..b).rev() {
                let k = t - a;
                result = self.reverse_step(t, &stored[k * n..(k + 1) * n]);
                if result.is_err() {
                    break;
                }
            }
            self.stored -= extra;
            return result;
        }
        let m = a + (b - a) / 2;
        let mut c = carry_a.to_vec();
        for s in a..m {
            advance(self.def, &mut self.st.step, &mut c, self.xs, s)?;
            self.st.recomputed_steps += 1;
        }
        self.reverse(m, b, slots - 1, &c)?;
        drop(c);
        self.reverse_inner(a, m, slots, carry_a)
    }

    /// One reverse step at `t` from the carry at `t`: updates the carry cotangent and adds to
    /// the per-step input and parameter cotangents.
    fn reverse_step(&mut self, t: usize, carry_t: &[f64]) -> Result<(), EvalError> {
        let def = self.def;
        let ReverseStep { program: rev, carry_seeds, y_seeds, bars } =
            self.st.reverse.as_mut().expect("built before the sweep");
        let mut at = 0;
        for (k, &c) in def.carry_in.iter().enumerate() {
            let n = def.carry_shapes[k].size();
            if rev.has_input(c) {
                rev.set(c, &carry_t[at..at + n])?;
            }
            at += n;
        }
        for (k, &x) in def.x_in.iter().enumerate() {
            let n = def.x_shapes[k].size();
            if rev.has_input(x) {
                rev.set(x, &self.xs[k].data[t * n..(t + 1) * n])?;
            }
        }
        let mut at = 0;
        for (k, &s) in carry_seeds.iter().enumerate() {
            let n = def.carry_shapes[k].size();
            if rev.has_input(s) {
                rev.set(s, &self.carry_bar[at..at + n])?;
            }
            at += n;
        }
        for (k, &s) in y_seeds.iter().enumerate() {
            let n = def.y_shapes[k].size();
            if rev.has_input(s) {
                rev.set(s, &self.ys_bar[k].data[t * n..(t + 1) * n])?;
            }
        }
        // The forward sweep's run states of this step (its factorizations) stand in for the
        // reverse program's own while it runs, then go back to the recording.
        let recorded = if def.stores_every_step() { self.st.recorded.states.get_mut(t) } else { None };
        let mut swapped: Vec<(StateKey, Box<dyn OpState>)> = Vec::new();
        if let Some(states) = recorded {
            for (key, state) in states.drain(..) {
                match rev.swap_state(key, state) {
                    Ok(own) => swapped.push((key, own)),
                    Err(state) => swapped.push((key, state)),
                }
            }
        }
        let ran = rev.run();
        let mut back = Vec::with_capacity(swapped.len());
        for (key, mut own) in swapped {
            match rev.state_mut(key) {
                Some(used) => {
                    own.absorb_counters(used);
                    let used = rev.swap_state(key, own).unwrap_or_else(|own| own);
                    back.push((key, used));
                }
                // A state the reverse program has no operation for: kept as it was.
                None => back.push((key, own)),
            }
        }
        if let Some(states) = self.st.recorded.states.get_mut(t).filter(|_| def.stores_every_step()) {
            *states = back;
        }
        ran.map_err(|e| EvalError { message: format!("{} reverse step {t}: {}", def.label, e), ..e })?;
        self.st.reverse_steps += 1;
        let (nc, nx) = (def.carry_shapes.len(), def.x_shapes.len());
        let mut at = 0;
        for (k, bar) in bars[..nc].iter().enumerate() {
            let n = def.carry_shapes[k].size();
            match bar {
                Some(v) => self.carry_bar[at..at + n].copy_from_slice(rev.get(*v)?),
                None => self.carry_bar[at..at + n].fill(0.0),
            }
            at += n;
        }
        for k in 0..nx {
            if let Some(v) = bars[nc + k] {
                let n = def.x_shapes[k].size();
                self.y[nc + k].data[t * n..(t + 1) * n].copy_from_slice(rev.get(v)?);
            }
        }
        for k in 0..def.param_shapes.len() {
            if let Some(v) = bars[nc + nx + k] {
                for (o, d) in self.y[nc + nx + k].data.iter_mut().zip(rev.get(v)?) {
                    *o += d;
                }
            }
        }
        Ok(())
    }
}
