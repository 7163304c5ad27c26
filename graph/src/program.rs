//! Compiled programs: a graph pruned to the requested outputs, in a fixed order, with every
//! buffer preallocated, run many times with new input values.
//!
//! Compiling decides everything once: which operations run (ancestors of the outputs only),
//! which are constant (evaluated at compile time), and where each value lives in one arena
//! (buffers are reused once a value has no more readers). A run walks a flat list of steps and
//! allocates nothing.

use crate::array::{Array, ArrayMut, ArrayRef};
use crate::error::{EvalError, GraphError, OpContext};
use crate::graph::{Graph, VarSource};
use crate::ids::{IdVec, OpId, VarId};
use crate::op::{EvalCtx, FiniteCheck, Op, OpState, RunSettings, StateKey};
use crate::shape::Shape;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

/// Options for [`Program::compile_with`].
#[derive(Clone, Debug, Default)]
pub struct CompileOptions {
    /// Inputs whose dependent steps form a second phase that [`Program::run_seeded`] repeats
    /// alone (derivative seeds: the primal part runs once, the seeded part once per seed).
    pub seeds: Vec<VarId>,
    /// Settings for every run.
    pub settings: RunSettings,
}

#[derive(Copy, Clone, Debug)]
struct Slot {
    offset: usize,
    len: usize,
    shape: usize,
}

struct Step {
    op: Arc<dyn Op>,
    context: OpContext,
    outputs: Vec<VarId>,
    ins: Vec<Slot>,
    outs: Vec<Slot>,
    scratch_len: usize,
    state: Option<usize>,
}

/// A graph compiled for repeated evaluation of some of its variables.
pub struct Program {
    steps: Vec<Step>,
    /// Constant steps come first and run only at compile time.
    static_len: usize,
    seeded_from: usize,
    arena: Vec<f64>,
    shapes: Vec<Shape>,
    slots: IdVec<VarId, Option<Slot>>,
    labels: IdVec<VarId, String>,
    inputs: Vec<VarId>,
    input_set: Vec<bool>,
    outputs: Vec<VarId>,
    scratch: Vec<f64>,
    states: Vec<Box<dyn OpState>>,
    state_keys: Vec<StateKey>,
    settings: RunSettings,
    in_views: Vec<ArrayRef<'static>>,
    out_views: Vec<ArrayMut<'static>>,
    runs: u64,
}

impl std::fmt::Debug for Program {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Program")
            .field("steps", &self.steps.len())
            .field("arena_len", &self.arena.len())
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .finish()
    }
}

impl Program {
    /// Compiles the part of `g` needed for `outputs`.
    ///
    /// # Errors
    /// If an output is not in the graph, or evaluating the graph's constant part fails.
    pub fn compile(g: &Graph, outputs: &[VarId]) -> Result<Program, GraphError> {
        Self::compile_with(g, outputs, CompileOptions::default())
    }

    /// Compiles with options (seed phase, run settings).
    ///
    /// # Errors
    /// As [`compile`](Self::compile).
    pub fn compile_with(g: &Graph, outputs: &[VarId], options: CompileOptions) -> Result<Program, GraphError> {
        for &o in outputs {
            g.check_var(o)?;
        }
        let needed = g.ancestors(outputs);
        let seeded = g.descendants(&options.seeds);

        // Constant folding: operations whose inputs are all constant (and that keep no state)
        // run once, here.
        let mut is_static: IdVec<VarId, bool> = IdVec::filled(g.n_vars(), false);
        let mut static_ops = Vec::new();
        let mut dynamic_ops = Vec::new();
        for op in g.op_ids().filter(|&op| needed.ops[op]) {
            let rule = g.op(op);
            let ins = g.op_inputs(op);
            if rule.state_key().is_none() && ins.iter().all(|&i| is_static[i]) {
                for &o in g.op_outputs(op) {
                    is_static[o] = true;
                }
                static_ops.push(op);
            } else {
                dynamic_ops.push(op);
            }
        }
        let (phase_a, phase_b): (Vec<OpId>, Vec<OpId>) = dynamic_ops.iter().partition(|&&op| !seeded.ops[op]);
        let order: Vec<OpId> = static_ops.iter().chain(&phase_a).chain(&phase_b).copied().collect();
        let seeded_from = static_ops.len() + phase_a.len();

        // Inputs the outputs depend on, in id order.
        let inputs: Vec<VarId> = g.var_ids().filter(|&v| needed.vars[v] && g.is_input(v)).collect();

        // Values that must survive the whole run: inputs, outputs, constants, and primal values
        // read by the seeded phase.
        let mut pinned: IdVec<VarId, bool> = IdVec::filled(g.n_vars(), false);
        for &v in inputs.iter().chain(outputs) {
            pinned[v] = true;
        }
        for v in g.var_ids() {
            if is_static[v] {
                pinned[v] = true;
            }
        }
        for &op in &phase_b {
            for &i in g.op_inputs(op) {
                if !seeded.vars[i] {
                    pinned[i] = true;
                }
            }
        }
        let mut last_use: IdVec<VarId, usize> = IdVec::filled(g.n_vars(), 0);
        for (k, &op) in order.iter().enumerate() {
            for &i in g.op_inputs(op) {
                last_use[i] = k;
            }
            for &o in g.op_outputs(op) {
                last_use[o] = last_use[o].max(k);
            }
        }

        let mut planner = Planner::default();
        let mut slots: IdVec<VarId, Option<Slot>> = IdVec::filled(g.n_vars(), None);
        let mut freed: IdVec<VarId, bool> = IdVec::filled(g.n_vars(), false);
        let mut shapes = Vec::new();
        let new_slot = |planner: &mut Planner, shapes: &mut Vec<Shape>, v: VarId| {
            let shape = g.shape(v).clone();
            let len = shape.size();
            shapes.push(shape);
            Slot { offset: planner.take(len), len, shape: shapes.len() - 1 }
        };
        for &v in &inputs {
            slots[v] = Some(new_slot(&mut planner, &mut shapes, v));
        }
        let mut steps = Vec::with_capacity(order.len());
        let mut state_index: BTreeMap<StateKey, usize> = BTreeMap::new();
        let mut states: Vec<Box<dyn OpState>> = Vec::new();
        let mut state_keys: Vec<StateKey> = Vec::new();
        let mut max_scratch = 0;
        for (k, &op) in order.iter().enumerate() {
            let rule = g.op_arc(op);
            let in_ids = g.op_inputs(op).to_vec();
            let out_ids = g.op_outputs(op).to_vec();
            let ins: Vec<Slot> = in_ids.iter().map(|&i| slots[i].expect("inputs are planned before use")).collect();
            let mut outs = Vec::with_capacity(out_ids.len());
            for &o in &out_ids {
                let s = new_slot(&mut planner, &mut shapes, o);
                slots[o] = Some(s);
                outs.push(s);
            }
            for &v in in_ids.iter().chain(&out_ids) {
                // `freed` guards against an operation reading one variable twice (x · x).
                if let Some(s) = slots[v].filter(|_| !pinned[v] && !freed[v] && last_use[v] == k) {
                    freed[v] = true;
                    planner.give_back(s.offset, s.len);
                }
            }
            let in_shapes: Vec<Shape> = in_ids.iter().map(|&i| g.shape(i).clone()).collect();
            let scratch_len = rule.scratch_len(&in_shapes);
            max_scratch = max_scratch.max(scratch_len);
            let state = match rule.state_key() {
                None => None,
                Some(key) => match state_index.get(&key) {
                    Some(&i) => Some(i),
                    None => match rule.new_state() {
                        Some(s) => {
                            states.push(s);
                            state_keys.push(key);
                            state_index.insert(key, states.len() - 1);
                            Some(states.len() - 1)
                        }
                        None => None,
                    },
                },
            };
            if let Some(i) = state {
                states[i].attach(rule.name());
            }
            steps.push(Step { op: rule, context: g.op_context(op), outputs: out_ids, ins, outs, scratch_len, state });
        }

        let mut labels: IdVec<VarId, String> = IdVec::filled(g.n_vars(), String::new());
        for v in g.var_ids() {
            if needed.vars[v] {
                labels[v] = g.label(v);
            }
        }
        let mut program = Program {
            steps,
            static_len: static_ops.len(),
            seeded_from,
            arena: vec![0.0; planner.high_water],
            shapes,
            slots,
            labels,
            inputs: inputs.clone(),
            input_set: vec![false; inputs.len()],
            outputs: outputs.to_vec(),
            scratch: vec![0.0; max_scratch],
            states,
            state_keys,
            settings: options.settings,
            in_views: Vec::with_capacity(16),
            out_views: Vec::with_capacity(16),
            runs: 0,
        };
        for (k, &v) in inputs.iter().enumerate() {
            if let VarSource::Input { default: Some(value) } = g.source(v) {
                let s = program.slots[v].expect("inputs have slots");
                program.arena[s.offset..s.offset + s.len].copy_from_slice(&value.data);
                program.input_set[k] = true;
            }
        }
        let max_arity = program.steps.iter().map(|s| s.ins.len().max(s.outs.len())).max().unwrap_or(0);
        program.in_views.reserve(max_arity);
        program.out_views.reserve(max_arity);
        for k in 0..static_ops.len() {
            program.exec(k, true)?;
        }
        Ok(program)
    }

    /// The input leaves the outputs depend on, in id order.
    pub fn inputs(&self) -> &[VarId] {
        &self.inputs
    }

    /// The requested outputs.
    pub fn outputs(&self) -> &[VarId] {
        &self.outputs
    }

    /// Number of steps a full run executes (constant steps excluded).
    pub fn n_steps(&self) -> usize {
        self.steps.len() - self.n_static()
    }

    fn n_static(&self) -> usize {
        self.static_len
    }

    /// Length of the value arena in `f64`s (peak memory of values, constants included).
    pub fn arena_len(&self) -> usize {
        self.arena.len()
    }

    /// A listing of the steps with the arena offsets of their inputs and outputs (for
    /// diagnosing a program: which phase, which buffer).
    pub fn layout(&self) -> String {
        let mut s = String::new();
        for (k, step) in self.steps.iter().enumerate() {
            let phase = if k < self.static_len {
                "const"
            } else if k < self.seeded_from {
                "primal"
            } else {
                "seeded"
            };
            let ins: Vec<String> = step.ins.iter().map(|s| format!("@{}+{}", s.offset, s.len)).collect();
            let outs: Vec<String> = step.outs.iter().map(|s| format!("@{}+{}", s.offset, s.len)).collect();
            s.push_str(&format!("{k:>4} {phase:<6} {} ({}) -> {}\n", step.context, ins.join(", "), outs.join(", ")));
        }
        s
    }

    /// How many times the program has run.
    pub fn runs(&self) -> u64 {
        self.runs
    }

    /// The run settings (tight solves for derivative checks, finiteness checks, threads).
    pub fn settings_mut(&mut self) -> &mut RunSettings {
        &mut self.settings
    }

    /// Counters reported by stateful operations (implicit solves: solves, iterations,
    /// factorizations in the solve and in the adjoint), summed over operations by name.
    pub fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut total: BTreeMap<&'static str, u64> = BTreeMap::new();
        for s in &self.states {
            for (name, v) in s.counters() {
                *total.entry(name).or_insert(0) += v;
            }
        }
        total.into_iter().collect()
    }

    /// The value of one counter (0 when no operation reports it).
    pub fn counter(&self, name: &str) -> u64 {
        self.counters().into_iter().find(|(n, _)| *n == name).map(|(_, v)| v).unwrap_or(0)
    }

    /// Makes `y` the warm start of the implicit operation labelled `label` for the next run:
    /// a converged state saved from an earlier program (with the same graph), so a long load
    /// path resumes where it stopped instead of starting again from the initial guess.
    ///
    /// # Errors
    /// [`EvalError`] (input) when no operation of this program has that label, or `y` has the
    /// wrong length.
    pub fn set_warm_start(&mut self, label: &str, y: &[f64]) -> Result<(), EvalError> {
        let mut labels = Vec::new();
        for s in &mut self.states {
            match s.warm_start_label() {
                Some(l) if l == label => {
                    return s.set_warm_start(y).map_err(|e| EvalError::input(format!("warm start of {label:?}: {e}")));
                }
                Some(l) => labels.push(l.to_string()),
                None => {}
            }
        }
        Err(EvalError::input(format!(
            "warm start of {label:?}: no implicit operation has this label (the program has [{}])",
            labels.join(", ")
        )))
    }

    /// Copies of the run states of this program that can be copied ([`OpState::snapshot`]:
    /// dense factorizations), with their keys: what a later program with the same operations
    /// needs to reuse this run's work (see [`swap_state`](Self::swap_state)).
    pub fn snapshot_states(&self) -> Vec<(StateKey, Box<dyn OpState>)> {
        self.state_keys.iter().zip(&self.states).filter_map(|(&k, s)| s.snapshot().map(|c| (k, c))).collect()
    }

    /// Puts `state` in place of this program's state with `key` and returns the one it
    /// replaces; hands `state` back as `Err` when no operation of this program has that key.
    /// The state must be of the type the operations with that key create (they find no state
    /// otherwise and report an error).
    ///
    /// # Errors
    /// `Err(state)` when the key is not this program's.
    pub fn swap_state(&mut self, key: StateKey, state: Box<dyn OpState>) -> Result<Box<dyn OpState>, Box<dyn OpState>> {
        match self.state_keys.iter().position(|&k| k == key) {
            Some(i) => Ok(std::mem::replace(&mut self.states[i], state)),
            None => Err(state),
        }
    }

    /// This program's state with `key`, if it has one.
    pub fn state_mut(&mut self, key: StateKey) -> Option<&mut dyn OpState> {
        let i = self.state_keys.iter().position(|&k| k == key)?;
        Some(&mut *self.states[i])
    }

    /// Forgets warm starts and other state carried between runs, so the next run depends on
    /// its inputs alone.
    pub fn reset_state(&mut self) {
        for s in &mut self.states {
            s.reset();
        }
    }

    /// Sets the value of input `v`.
    ///
    /// # Errors
    /// If `v` is not an input of this program or `values` has the wrong length.
    pub fn set(&mut self, v: VarId, values: &[f64]) -> Result<(), EvalError> {
        let k = self
            .inputs
            .iter()
            .position(|&i| i == v)
            .ok_or_else(|| EvalError::input(format!("{} is not an input of this program", self.label(v))))?;
        let s = self.slots[v].expect("inputs have slots");
        if values.len() != s.len {
            return Err(EvalError::input(format!(
                "{}: {} values given for shape {}",
                self.label(v),
                values.len(),
                self.shapes[s.shape]
            )));
        }
        self.arena[s.offset..s.offset + s.len].copy_from_slice(values);
        self.input_set[k] = true;
        Ok(())
    }

    /// Whether `v` is an input of this program.
    pub fn has_input(&self, v: VarId) -> bool {
        self.inputs.contains(&v)
    }

    /// The current value of an input or output.
    ///
    /// # Errors
    /// If `v` is neither (intermediate buffers are reused and hold other values).
    pub fn get(&self, v: VarId) -> Result<&[f64], EvalError> {
        if !self.outputs.contains(&v) && !self.inputs.contains(&v) {
            return Err(EvalError::input(format!("{} is not an input or output of this program", self.label(v))));
        }
        let s = self.slots.get(v).copied().flatten().expect("outputs have slots");
        Ok(&self.arena[s.offset..s.offset + s.len])
    }

    /// The shape of an input or output.
    pub fn shape_of(&self, v: VarId) -> Option<&[usize]> {
        self.slots.get(v).copied().flatten().map(|s| self.shapes[s.shape].dims())
    }

    /// The current value of an input or output as an owned array.
    ///
    /// # Errors
    /// As [`get`](Self::get).
    pub fn get_array(&self, v: VarId) -> Result<Array, EvalError> {
        let data = self.get(v)?.to_vec();
        let s = self.slots[v].expect("checked by get");
        Ok(Array { data, shape: self.shapes[s.shape].clone() })
    }

    /// Runs every step.
    ///
    /// # Errors
    /// If an input was never set, or an operation fails; the error names the operation and the
    /// line that built it.
    pub fn run(&mut self) -> Result<(), EvalError> {
        let from = self.n_static();
        self.run_from(from)
    }

    /// Runs only the steps that depend on the seeds given at compile time, reusing the primal
    /// values of the last [`run`](Self::run).
    ///
    /// # Errors
    /// As [`run`](Self::run).
    pub fn run_seeded(&mut self) -> Result<(), EvalError> {
        let from = self.seeded_from.max(self.n_static());
        self.run_from(from)
    }

    /// Runs every step once and returns how long each took, slowest first (where the time of
    /// a program goes).
    ///
    /// # Errors
    /// As [`run`](Self::run).
    pub fn profile(&mut self) -> Result<Vec<(String, std::time::Duration)>, EvalError> {
        let mut times = Vec::with_capacity(self.steps.len());
        for k in self.n_static()..self.steps.len() {
            let start = std::time::Instant::now();
            self.exec(k, false)?;
            let d = start.elapsed();
            let step = &self.steps[k];
            times.push((format!("{} -> {:?}", step.context, step.outs.iter().map(|s| s.len).collect::<Vec<_>>()), d));
        }
        times.sort_by_key(|t| std::cmp::Reverse(t.1));
        Ok(times)
    }

    fn run_from(&mut self, from: usize) -> Result<(), EvalError> {
        if let Some(k) = self.input_set.iter().position(|s| !s) {
            return Err(EvalError::input(format!("input {} was never set", self.label(self.inputs[k]))));
        }
        self.runs += 1;
        let check_each = self.settings.check_finite == FiniteCheck::EveryOp;
        for k in from..self.steps.len() {
            self.exec(k, check_each)?;
        }
        if self.settings.check_finite == FiniteCheck::Outputs {
            let bad = self.outputs.iter().any(|&o| {
                let s = self.slots[o].expect("outputs have slots");
                self.arena[s.offset..s.offset + s.len].iter().any(|x| !x.is_finite())
            });
            if bad {
                // Repeat with every step checked, so the error names the operation at fault.
                for k in from..self.steps.len() {
                    self.exec(k, true)?;
                }
                let o = self.outputs.iter().copied().find(|&o| {
                    let s = self.slots[o].expect("outputs have slots");
                    self.arena[s.offset..s.offset + s.len].iter().any(|x| !x.is_finite())
                });
                if let Some(o) = o {
                    return Err(EvalError::non_finite(format!("output {} is not finite", self.label(o))));
                }
            }
        }
        Ok(())
    }

    fn label(&self, v: VarId) -> String {
        match self.labels.get(v) {
            Some(l) if !l.is_empty() => l.clone(),
            _ => v.to_string(),
        }
    }

    fn exec(&mut self, k: usize, check_finite: bool) -> Result<(), EvalError> {
        let Program { steps, arena, shapes, scratch, states, settings, in_views, out_views, .. } = self;
        let step = &steps[k];
        let base = arena.as_mut_ptr();
        let ins = recycle_refs(in_views);
        let outs = recycle_muts(out_views);
        for s in &step.ins {
            // SAFETY: slots lie inside the arena, which is never resized after compile; the
            // planner never gives an output of a step memory that an input of the same step
            // still occupies, so the shared input views and the mutable output views below do
            // not overlap.
            let data = unsafe { std::slice::from_raw_parts(base.add(s.offset), s.len) };
            ins.push(ArrayRef { data, shape: &shapes[s.shape] });
        }
        for s in &step.outs {
            // SAFETY: as above; outputs of one step are distinct slots.
            let data = unsafe { std::slice::from_raw_parts_mut(base.add(s.offset), s.len) };
            outs.push(ArrayMut { data, shape: &shapes[s.shape] });
        }
        let state = step.state.map(|i| &mut *states[i] as &mut dyn OpState);
        let mut ctx = EvalCtx { scratch: &mut scratch[..step.scratch_len], settings, state };
        let result = step.op.evaluate(ins, outs, &mut ctx);
        ins.clear();
        outs.clear();
        result.map_err(|e| e.with_context(step.context.clone()))?;
        if check_finite {
            for (s, &v) in step.outs.iter().zip(&step.outputs) {
                if let Some(i) = arena[s.offset..s.offset + s.len].iter().position(|x| !x.is_finite()) {
                    let value = arena[s.offset + i];
                    let label = match self.labels.get(v) {
                        Some(l) if !l.is_empty() => l.clone(),
                        _ => v.to_string(),
                    };
                    return Err(EvalError::non_finite(format!("{label}[{i}] = {value}"))
                        .with_context(self.steps[k].context.clone()));
                }
            }
        }
        Ok(())
    }

    /// Sets inputs, runs, and returns copies of the outputs (a convenience that allocates).
    ///
    /// # Errors
    /// As [`set`](Self::set) and [`run`](Self::run).
    pub fn call(&mut self, inputs: &[(VarId, &[f64])]) -> Result<Vec<Vec<f64>>, EvalError> {
        for &(v, x) in inputs {
            self.set(v, x)?;
        }
        self.run()?;
        self.outputs.clone().iter().map(|&o| self.get(o).map(|x| x.to_vec())).collect()
    }
}

/// Buffer placement in the arena: exact-size free lists, bump allocation otherwise.
#[derive(Default)]
struct Planner {
    free: HashMap<usize, Vec<usize>>,
    high_water: usize,
}

impl Planner {
    fn take(&mut self, len: usize) -> usize {
        if let Some(offset) = self.free.get_mut(&len).and_then(Vec::pop) {
            return offset;
        }
        let offset = self.high_water;
        self.high_water += len;
        offset
    }
    fn give_back(&mut self, offset: usize, len: usize) {
        if len > 0 {
            self.free.entry(len).or_default().push(offset);
        }
    }
}

/// Reuses an empty vector of input views for a shorter lifetime, so runs do not allocate.
fn recycle_refs<'a, 'b>(v: &'a mut Vec<ArrayRef<'static>>) -> &'a mut Vec<ArrayRef<'b>> {
    debug_assert!(v.is_empty());
    // SAFETY: the two types differ only in lifetime and so share a layout. The vector is empty
    // here and `exec` clears it before the views' borrow ends (errors included), so it never
    // holds a view beyond the lifetime it was created with.
    unsafe { &mut *(v as *mut Vec<ArrayRef<'static>>).cast::<Vec<ArrayRef<'b>>>() }
}

/// Reuses an empty vector of output views for a shorter lifetime (see [`recycle_refs`]).
fn recycle_muts<'a, 'b>(v: &'a mut Vec<ArrayMut<'static>>) -> &'a mut Vec<ArrayMut<'b>> {
    debug_assert!(v.is_empty());
    // SAFETY: as in `recycle_refs`.
    unsafe { &mut *(v as *mut Vec<ArrayMut<'static>>).cast::<Vec<ArrayMut<'b>>>() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structural::{add, scale};

    #[test]
    fn a_variable_read_twice_is_freed_once() {
        // t is read twice by one step; freeing its buffer twice would hand it to both v and w.
        let mut g = Graph::new();
        let x = g.input_with("x", Array::vector(vec![1.0, 2.0]));
        let t = add(&mut g, x, x).unwrap();
        let u = add(&mut g, t, t).unwrap();
        let v = scale(&mut g, x, 3.0).unwrap();
        let w = scale(&mut g, x, 5.0).unwrap();
        let uv = add(&mut g, u, v).unwrap();
        let out = add(&mut g, uv, w).unwrap();
        let mut p = Program::compile(&g, &[out]).unwrap();
        p.run().unwrap();
        assert_eq!(p.get(out).unwrap(), &[12.0, 24.0]);
    }

    #[test]
    fn outputs_only_run_what_they_need_and_constants_fold() {
        let mut g = Graph::new();
        let x = g.input_with("x", Array::scalar(2.0));
        let c = g.scalar(3.0);
        let c2 = add(&mut g, c, c).unwrap();
        let y = add(&mut g, x, c2).unwrap();
        let _unused = scale(&mut g, x, 7.0).unwrap();
        let mut p = Program::compile(&g, &[y]).unwrap();
        assert_eq!(p.n_steps(), 1, "the constant part is folded and the unused scale pruned");
        p.run().unwrap();
        assert_eq!(p.get(y).unwrap(), &[8.0]);
        p.set(x, &[5.0]).unwrap();
        p.run().unwrap();
        assert_eq!(p.get(y).unwrap(), &[11.0]);
        assert!(p.get(c2).is_err(), "intermediates are not readable");
    }
}
