//! The expression graph: a bipartite DAG of variables and operations, with builders.

use crate::array::Array;
use crate::error::{GraphError, OpContext};
use crate::ids::{IdVec, OpId, VarId};
use crate::marks::Marks;
use crate::op::{Op, Site};
use crate::shape::Shape;
use crate::structural::Constant;
use petgraph::stable_graph::{NodeIndex, StableDiGraph};
use std::fmt::Write as _;
use std::panic::Location;
use std::sync::Arc;

/// A node of the underlying petgraph DAG.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Node {
    /// A variable node.
    Var(VarId),
    /// An operation node.
    Op(OpId),
}

/// How a variable gets its value.
#[derive(Clone, Debug, PartialEq)]
pub enum VarSource {
    /// A leaf set before each run (an input or design variable), with an optional default.
    Input {
        /// Value used when a run does not set it.
        default: Option<Arc<Array>>,
    },
    /// Output `index` of operation `op`.
    Computed {
        /// The producing operation.
        op: OpId,
        /// Which of its outputs.
        index: usize,
    },
}

#[derive(Clone, Debug)]
pub(crate) struct VarInfo {
    pub(crate) shape: Shape,
    pub(crate) source: VarSource,
    pub(crate) name: Option<String>,
    pub(crate) node: NodeIndex,
    pub(crate) location: &'static Location<'static>,
}

#[derive(Clone, Debug)]
pub(crate) struct OpInfo {
    pub(crate) op: Arc<dyn Op>,
    pub(crate) inputs: Vec<VarId>,
    pub(crate) outputs: Vec<VarId>,
    pub(crate) location: &'static Location<'static>,
    pub(crate) node: NodeIndex,
    /// The primal operation whose derivative rule built this one, if any.
    pub(crate) origin: Option<OpId>,
}

/// A computational graph: variables (n-d `f64` arrays with fixed shapes) produced by operations.
///
/// Every variable is produced by at most one operation; leaves are inputs. Ids follow creation
/// order, so ascending [`OpId`] order is a valid evaluation order and no pass needs to sort.
/// Builders take `&mut Graph`, check shapes at once, and record the caller's line.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    dag: StableDiGraph<Node, usize>,
    vars: IdVec<VarId, VarInfo>,
    ops: IdVec<OpId, OpInfo>,
    namespace: Vec<String>,
    pub(crate) marks: Marks,
    /// Set by the derivative transforms while a rule runs, so new nodes know their origin.
    pub(crate) origin: Option<OpId>,
}

impl Graph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of variables.
    pub fn n_vars(&self) -> usize {
        self.vars.len()
    }

    /// Number of operations.
    pub fn n_ops(&self) -> usize {
        self.ops.len()
    }

    /// All operation ids in creation (= evaluation) order.
    pub fn op_ids(&self) -> impl DoubleEndedIterator<Item = OpId> + ExactSizeIterator + use<> {
        (0..self.ops.len() as u32).map(OpId)
    }

    /// All variable ids in creation order.
    pub fn var_ids(&self) -> impl DoubleEndedIterator<Item = VarId> + ExactSizeIterator + use<> {
        (0..self.vars.len() as u32).map(VarId)
    }

    /// The id the next operation added will get.
    pub fn next_op_id(&self) -> OpId {
        OpId(self.ops.len() as u32)
    }

    /// A shape error for an operation a builder is about to add, naming the caller's line (for
    /// builders that check shapes before choosing which operations to add).
    #[track_caller]
    pub fn shape_error(&self, op: &'static str, message: impl Into<String>) -> GraphError {
        GraphError::Shape {
            context: OpContext { op, op_id: self.next_op_id(), location: Location::caller(), origin: None },
            message: message.into(),
        }
    }

    /// The underlying petgraph DAG (variable → operation → variable edges, weighted by position).
    pub fn dag(&self) -> &StableDiGraph<Node, usize> {
        &self.dag
    }

    /// Whether `v` belongs to this graph.
    pub fn contains(&self, v: VarId) -> bool {
        v.index() < self.vars.len()
    }

    /// `Ok` when `v` belongs to this graph.
    ///
    /// # Errors
    /// [`GraphError::UnknownVar`] otherwise.
    pub fn check_var(&self, v: VarId) -> Result<(), GraphError> {
        if self.contains(v) { Ok(()) } else { Err(GraphError::UnknownVar(v)) }
    }

    /// The shape of `v`.
    ///
    /// # Panics
    /// If `v` is not a variable of this graph.
    #[track_caller]
    pub fn shape(&self, v: VarId) -> &Shape {
        &self.vars[v].shape
    }

    /// Where `v`'s value comes from.
    pub fn source(&self, v: VarId) -> &VarSource {
        &self.vars[v].source
    }

    /// Whether `v` is an input leaf.
    pub fn is_input(&self, v: VarId) -> bool {
        matches!(self.vars[v].source, VarSource::Input { .. })
    }

    /// The operation producing `v` and the output position, or `None` for inputs.
    pub fn producer(&self, v: VarId) -> Option<(OpId, usize)> {
        match self.vars[v].source {
            VarSource::Computed { op, index } => Some((op, index)),
            VarSource::Input { .. } => None,
        }
    }

    /// The value of `v` if it is the output of a constant operation.
    pub fn constant_value(&self, v: VarId) -> Option<&Array> {
        let (op, _) = self.producer(v)?;
        self.ops[op].op.as_any().downcast_ref::<Constant>().map(|c| c.value())
    }

    /// The default value of an input leaf, if it has one.
    pub fn input_default(&self, v: VarId) -> Option<&Array> {
        match &self.vars[v].source {
            VarSource::Input { default } => default.as_deref(),
            _ => None,
        }
    }

    /// Sets the default value of an input leaf.
    ///
    /// # Errors
    /// If `v` is not an input or the value's shape differs.
    pub fn set_input_default(&mut self, v: VarId, value: Array) -> Result<(), GraphError> {
        self.check_var(v)?;
        if value.shape != self.vars[v].shape {
            return Err(GraphError::Invalid(format!(
                "{}: default value has shape {}, the input has shape {}",
                self.label(v),
                value.shape,
                self.vars[v].shape
            )));
        }
        match &mut self.vars[v].source {
            VarSource::Input { default } => {
                *default = Some(Arc::new(value));
                Ok(())
            }
            _ => Err(GraphError::Invalid(format!("{} is not an input", self.label(v)))),
        }
    }

    /// The line that created `v`.
    pub fn var_location(&self, v: VarId) -> &'static Location<'static> {
        self.vars[v].location
    }

    /// The operation `id`.
    pub fn op(&self, id: OpId) -> &dyn Op {
        &*self.ops[id].op
    }

    /// A shared handle to operation `id` (for copying it into another graph).
    pub fn op_arc(&self, id: OpId) -> Arc<dyn Op> {
        self.ops[id].op.clone()
    }

    /// Inputs of operation `id`.
    pub fn op_inputs(&self, id: OpId) -> &[VarId] {
        &self.ops[id].inputs
    }

    /// Outputs of operation `id`.
    pub fn op_outputs(&self, id: OpId) -> &[VarId] {
        &self.ops[id].outputs
    }

    /// The line that built operation `id`.
    pub fn op_location(&self, id: OpId) -> &'static Location<'static> {
        self.ops[id].location
    }

    /// Name, id and location of operation `id`, for messages.
    pub fn op_context(&self, id: OpId) -> OpContext {
        let info = &self.ops[id];
        let origin = info.origin.map(|o| {
            let root = self.root_origin(o);
            Box::new(OpContext {
                op: self.ops[root].op.name(),
                op_id: root,
                location: self.ops[root].location,
                origin: None,
            })
        });
        OpContext { op: info.op.name(), op_id: id, location: info.location, origin }
    }

    /// The primal operation whose derivative rule (transitively) built `id`; `id` itself for a
    /// primal operation.
    pub fn root_origin(&self, id: OpId) -> OpId {
        let mut at = id;
        while let Some(o) = self.ops[at].origin {
            at = o;
        }
        at
    }

    /// The operation whose derivative rule directly built `id`, if any.
    pub fn origin(&self, id: OpId) -> Option<OpId> {
        self.ops[id].origin
    }

    pub(crate) fn with_origin<R>(&mut self, origin: OpId, f: impl FnOnce(&mut Graph) -> R) -> R {
        let saved = self.origin.replace(origin);
        let r = f(self);
        self.origin = saved;
        r
    }

    /// What a derivative rule of operation `id` sees.
    pub fn site(&self, id: OpId) -> Site {
        let info = &self.ops[id];
        Site {
            op: id,
            inputs: info.inputs.clone(),
            outputs: info.outputs.clone(),
            input_shapes: info.inputs.iter().map(|&v| self.vars[v].shape.clone()).collect(),
            output_shapes: info.outputs.iter().map(|&v| self.vars[v].shape.clone()).collect(),
        }
    }

    /// The readable label of `v`: its namespaced name, or `v12` when unnamed.
    pub fn label(&self, v: VarId) -> String {
        match self.vars.get(v).and_then(|i| i.name.as_ref()) {
            Some(n) => n.clone(),
            None => v.to_string(),
        }
    }

    /// Names `v` (prefixed with the current namespace) and returns it, for chaining.
    pub fn set_name(&mut self, v: VarId, name: &str) -> VarId {
        let full = self.qualified(name);
        self.vars[v].name = Some(full);
        v
    }

    /// Finds a variable by its full (namespaced) name.
    pub fn find(&self, name: &str) -> Option<VarId> {
        self.var_ids().find(|&v| self.vars[v].name.as_deref() == Some(name))
    }

    fn qualified(&self, name: &str) -> String {
        if self.namespace.is_empty() { name.to_string() } else { format!("{}.{name}", self.namespace.join(".")) }
    }

    /// Runs `build` with `name` pushed onto the namespace, so names created inside read
    /// `outer.name.x`.
    pub fn namespace<R>(&mut self, name: &str, build: impl FnOnce(&mut Graph) -> R) -> R {
        self.namespace.push(name.to_string());
        let r = build(self);
        self.namespace.pop();
        r
    }

    /// The current namespace path, dot-separated.
    pub fn current_namespace(&self) -> String {
        self.namespace.join(".")
    }

    fn add_var(&mut self, shape: Shape, source: VarSource, location: &'static Location<'static>) -> VarId {
        let id = VarId(self.vars.len() as u32);
        let node = self.dag.add_node(Node::Var(id));
        self.vars.push(VarInfo { shape, source, name: None, node, location });
        id
    }

    /// Adds an input leaf whose value is set before each run.
    #[track_caller]
    pub fn input(&mut self, name: &str, shape: impl Into<Shape>) -> VarId {
        let v = self.add_var(shape.into(), VarSource::Input { default: None }, Location::caller());
        self.set_name(v, name)
    }

    /// Adds an input leaf with a default value (used when a run does not set it).
    #[track_caller]
    pub fn input_with(&mut self, name: &str, value: Array) -> VarId {
        let shape = value.shape.clone();
        let v = self.add_var(shape, VarSource::Input { default: Some(Arc::new(value)) }, Location::caller());
        self.set_name(v, name)
    }

    /// Adds a constant array.
    #[track_caller]
    pub fn constant(&mut self, value: Array) -> VarId {
        let op = Constant::new(value);
        self.apply1(op, &[]).expect("a constant has no inputs to reject")
    }

    /// Adds a constant scalar (shape `[]`).
    #[track_caller]
    pub fn scalar(&mut self, value: f64) -> VarId {
        self.constant(Array::scalar(value))
    }

    /// Adds operation `op` on `inputs`, checking shapes, and returns its outputs.
    ///
    /// # Errors
    /// [`GraphError::Shape`] naming the operation, the shapes and the caller's line when `infer`
    /// refuses the inputs; [`GraphError::UnknownVar`] for ids from elsewhere.
    #[track_caller]
    pub fn apply<O: Op>(&mut self, op: O, inputs: &[VarId]) -> Result<Vec<VarId>, GraphError> {
        self.apply_at(Arc::new(op), inputs, Location::caller())
    }

    /// Like [`apply`](Self::apply) for a single-output operation.
    ///
    /// # Errors
    /// As `apply`, and [`GraphError::Invalid`] if the operation has several outputs.
    #[track_caller]
    pub fn apply1<O: Op>(&mut self, op: O, inputs: &[VarId]) -> Result<VarId, GraphError> {
        let name = op.name();
        let outs = self.apply_at(Arc::new(op), inputs, Location::caller())?;
        match outs[..] {
            [y] => Ok(y),
            _ => Err(GraphError::Invalid(format!("{name} has {} outputs, apply1 expects one", outs.len()))),
        }
    }

    /// Adds a shared operation (for example one copied from another graph).
    ///
    /// # Errors
    /// As [`apply`](Self::apply).
    #[track_caller]
    pub fn apply_shared(&mut self, op: Arc<dyn Op>, inputs: &[VarId]) -> Result<Vec<VarId>, GraphError> {
        self.apply_at(op, inputs, Location::caller())
    }

    pub(crate) fn apply_at(
        &mut self,
        op: Arc<dyn Op>,
        inputs: &[VarId],
        location: &'static Location<'static>,
    ) -> Result<Vec<VarId>, GraphError> {
        for &v in inputs {
            self.check_var(v)?;
        }
        let id = OpId(self.ops.len() as u32);
        let shapes: Vec<Shape> = inputs.iter().map(|&v| self.vars[v].shape.clone()).collect();
        let out_shapes = op.infer(&shapes).map_err(|e| GraphError::Shape {
            context: OpContext { op: op.name(), op_id: id, location, origin: None },
            message: e.0,
        })?;
        let node = self.dag.add_node(Node::Op(id));
        for (pos, &v) in inputs.iter().enumerate() {
            self.dag.add_edge(self.vars[v].node, node, pos);
        }
        let mut outputs = Vec::with_capacity(out_shapes.len());
        for (index, shape) in out_shapes.into_iter().enumerate() {
            let v = self.add_var(shape, VarSource::Computed { op: id, index }, location);
            self.dag.add_edge(node, self.vars[v].node, index);
            outputs.push(v);
        }
        let origin = self.origin;
        self.ops.push(OpInfo { op, inputs: inputs.to_vec(), outputs: outputs.clone(), location, node, origin });
        Ok(outputs)
    }

    /// Copies the part of `sub` that computes `outputs` into this graph, with `sub`'s input
    /// leaves replaced by the variables in `leaves` (pairs of `(sub input, variable here)`).
    /// Constants of `sub` are copied; names are not.
    ///
    /// # Errors
    /// If an input of `sub` needed for `outputs` is not mapped, or shapes differ.
    pub fn inline(
        &mut self,
        sub: &Graph,
        leaves: &[(VarId, VarId)],
        outputs: &[VarId],
    ) -> Result<Vec<VarId>, GraphError> {
        let mut map: IdVec<VarId, Option<VarId>> = IdVec::filled(sub.n_vars(), None);
        for &(s, here) in leaves {
            sub.check_var(s)?;
            self.check_var(here)?;
            if sub.shape(s) != self.shape(here) {
                return Err(GraphError::Invalid(format!(
                    "inline: {} has shape {} in the subgraph but {} has shape {}",
                    sub.label(s),
                    sub.shape(s),
                    self.label(here),
                    self.shape(here)
                )));
            }
            map[s] = Some(here);
        }
        let needed = sub.ancestors(outputs);
        for op in sub.op_ids() {
            if !needed.ops[op] {
                continue;
            }
            let info = &sub.ops[op];
            let mut ins = Vec::with_capacity(info.inputs.len());
            for &i in &info.inputs {
                match map[i] {
                    Some(v) => ins.push(v),
                    None => {
                        return Err(GraphError::Invalid(format!(
                            "inline: subgraph input {} is not mapped to a variable",
                            sub.label(i)
                        )));
                    }
                }
            }
            let outs = self.apply_at(info.op.clone(), &ins, info.location)?;
            for (&o, &n) in info.outputs.iter().zip(&outs) {
                map[o] = Some(n);
            }
        }
        outputs
            .iter()
            .map(|&o| {
                map[o]
                    .ok_or_else(|| GraphError::Invalid(format!("inline: output {} is an unmapped input", sub.label(o))))
            })
            .collect()
    }

    /// Which variables and operations `outputs` depend on (including themselves).
    pub fn ancestors(&self, outputs: &[VarId]) -> Reach {
        self.ancestors_blocked(outputs, &[])
    }

    /// Like [`ancestors`](Self::ancestors), not looking past `blocked` variables (they are
    /// reached, what computes them is not).
    pub fn ancestors_blocked(&self, outputs: &[VarId], blocked: &[VarId]) -> Reach {
        let mut reach = Reach::new(self);
        let mut stop: IdVec<VarId, bool> = IdVec::filled(self.n_vars(), false);
        for &b in blocked {
            if self.contains(b) {
                stop[b] = true;
            }
        }
        for &o in outputs {
            if self.contains(o) {
                reach.vars[o] = true;
            }
        }
        for op in self.op_ids().rev() {
            let info = &self.ops[op];
            if info.outputs.iter().any(|&o| reach.vars[o] && !stop[o]) {
                reach.ops[op] = true;
                for &i in &info.inputs {
                    reach.vars[i] = true;
                }
            }
        }
        reach
    }

    /// Which variables and operations depend on `inputs` (including themselves).
    pub fn descendants(&self, inputs: &[VarId]) -> Reach {
        self.descendants_blocked(inputs, &[])
    }

    /// Like [`descendants`](Self::descendants), with dependence not passing through `blocked`
    /// variables (they and what depends only on them are not reached).
    pub fn descendants_blocked(&self, inputs: &[VarId], blocked: &[VarId]) -> Reach {
        let mut reach = Reach::new(self);
        let mut stop: IdVec<VarId, bool> = IdVec::filled(self.n_vars(), false);
        for &b in blocked {
            if self.contains(b) {
                stop[b] = true;
            }
        }
        for &i in inputs {
            if self.contains(i) && !stop[i] {
                reach.vars[i] = true;
            }
        }
        for op in self.op_ids() {
            let info = &self.ops[op];
            if info.inputs.iter().any(|&i| reach.vars[i]) {
                reach.ops[op] = true;
                for &o in &info.outputs {
                    if !stop[o] {
                        reach.vars[o] = true;
                    }
                }
            }
        }
        reach
    }

    /// Checks the graph's invariants: edges match the tables, every input id precedes its
    /// operation's outputs, shapes agree with `infer`, and the DAG is acyclic.
    ///
    /// # Errors
    /// A description of the first violated invariant.
    pub fn verify(&self) -> Result<(), GraphError> {
        let bad = |m: String| Err(GraphError::Invalid(format!("graph verification failed: {m}")));
        if petgraph::algo::is_cyclic_directed(&self.dag) {
            return bad("the DAG has a cycle".into());
        }
        for op in self.op_ids() {
            let info = &self.ops[op];
            let shapes: Vec<Shape> = info.inputs.iter().map(|&v| self.vars[v].shape.clone()).collect();
            let inferred = info.op.infer(&shapes).map_err(|e| GraphError::Invalid(e.0))?;
            for (k, &o) in info.outputs.iter().enumerate() {
                if self.vars[o].source != (VarSource::Computed { op, index: k }) {
                    return bad(format!("{o} does not name {op} as its producer"));
                }
                if inferred.get(k) != Some(&self.vars[o].shape) {
                    return bad(format!("{o}: stored shape differs from infer"));
                }
                if info.inputs.iter().any(|&i| i >= o) {
                    return bad(format!("{op}: an input id is not smaller than output {o}"));
                }
            }
            let n_in = self.dag.edges_directed(info.node, petgraph::Direction::Incoming).count();
            if n_in != info.inputs.len() {
                return bad(format!("{op}: {n_in} incoming edges for {} inputs", info.inputs.len()));
            }
        }
        Ok(())
    }

    /// A text listing of every operation: `op7 sin(v3) -> v4 (3, 4)  at src/x.rs:12`.
    pub fn dump(&self) -> String {
        let mut s = String::new();
        for v in self.var_ids() {
            if let VarSource::Input { .. } = self.vars[v].source {
                let _ = writeln!(s, "input {} {} {}", v, self.label(v), self.vars[v].shape);
            }
        }
        for op in self.op_ids() {
            let info = &self.ops[op];
            let ins: Vec<String> = info.inputs.iter().map(|v| v.to_string()).collect();
            let outs: Vec<String> =
                info.outputs.iter().map(|&v| format!("{} {}", self.label(v), self.vars[v].shape)).collect();
            let d = info.op.describe();
            let d = if d.is_empty() { d } else { format!("[{d}]") };
            let _ = writeln!(
                s,
                "{op} {}{d}({}) -> {}  at {}:{}",
                info.op.name(),
                ins.join(", "),
                outs.join(", "),
                info.location.file(),
                info.location.line()
            );
        }
        s
    }
}

/// Membership flags for the variables and operations of a graph (result of reachability).
#[derive(Clone, Debug)]
pub struct Reach {
    /// Per variable.
    pub vars: IdVec<VarId, bool>,
    /// Per operation.
    pub ops: IdVec<OpId, bool>,
}

impl Reach {
    fn new(g: &Graph) -> Self {
        Reach { vars: IdVec::filled(g.n_vars(), false), ops: IdVec::filled(g.n_ops(), false) }
    }
}
