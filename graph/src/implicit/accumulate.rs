//! Sparse Jacobian assembly from the operations' own local Jacobians: forward accumulation
//! of `∂v/∂y` through the residual graph, with the sparsity and the multiply-add plan worked
//! out once, so each assembly is one residual-graph run plus the plan.
//!
//! This is the path model operations take (a finite-element residual provides its tangent
//! stiffness as its local Jacobian). When some operation on the way from the states to the
//! residuals does not provide local values, the assembler falls back to colored forward runs.

use crate::array::ArrayRef;
use crate::error::{EvalError, GraphError};
use crate::graph::Graph;
use crate::ids::{IdVec, OpId, VarId};
use crate::linear::SparsityPattern;
use crate::op::{Dependence, RunSettings};
use crate::program::{CompileOptions, Program};
use std::sync::Arc;

/// One local Jacobian block `∂(output o of op)/∂(input i of op)`.
struct LocalBlock {
    /// Index into `LocalJacobian::ops`.
    op: usize,
    output: usize,
    input: usize,
    /// Offset of its values in the local-values buffer, and how many.
    offset: usize,
    len: usize,
}

/// The plan for one variable on the path: its Jacobian entries and how to compute them.
struct VarPlan {
    /// Offset of this variable's Jacobian values in the global value buffer.
    offset: usize,
    /// `value[entry] += local[l] · value[j]`, in order.
    terms: Vec<(u32, u32, u32)>,
    nnz: usize,
}

/// An operation on the path from the states to the residuals, with its inputs and outputs.
type PathOp = (Arc<dyn crate::op::Op>, Vec<VarId>, Vec<VarId>);

/// Forward accumulation of `∂R/∂y` from local Jacobians.
pub(crate) struct LocalJacobian {
    program: Program,
    ops: Vec<PathOp>,
    blocks: Vec<LocalBlock>,
    plans: Vec<VarPlan>,
    local: Vec<f64>,
    values: Vec<f64>,
    states: Vec<VarId>,
    params: Vec<VarId>,
    state_sizes: Vec<usize>,
    /// For each CSC position of the final pattern, the index in `values`.
    csc_from: Vec<usize>,
}

impl std::fmt::Debug for LocalJacobian {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalJacobian").field("blocks", &self.blocks.len()).field("values", &self.values.len()).finish()
    }
}

/// A row-compressed pattern: row k holds `cols[starts[k]..starts[k + 1]]`.
#[derive(Clone)]
struct Csr {
    starts: Vec<usize>,
    cols: Vec<u32>,
}

/// Rows of a local dependence as (row → input elements) lists, expanded.
fn local_rows(dep: &Dependence, n_out: usize, n_in: usize) -> Option<Vec<Vec<usize>>> {
    Some(match dep {
        Dependence::Independent => return None,
        Dependence::Diagonal => (0..n_out).map(|k| vec![k]).collect(),
        Dependence::Dense => (0..n_out).map(|_| (0..n_in).collect()).collect(),
        Dependence::Pattern { row_starts, cols } => {
            (0..n_out).map(|k| cols[row_starts[k]..row_starts[k + 1]].to_vec()).collect()
        }
    })
}

impl LocalJacobian {
    /// Works out the accumulation plan; the pattern returned equals the one
    /// [`detect_sparsity`](super::sparsity::detect_sparsity) finds.
    pub(crate) fn new(
        sub: &Graph,
        states: &[VarId],
        params: &[VarId],
        residuals: &[VarId],
        settings: RunSettings,
    ) -> Result<(Self, SparsityPattern), GraphError> {
        let active = sub.descendants(states);
        let needed = sub.ancestors(residuals);
        let path_ops: Vec<OpId> = sub.op_ids().filter(|&op| active.ops[op] && needed.ops[op]).collect();
        // Every variable whose values a local Jacobian may read must survive the run.
        let mut keep: Vec<VarId> = residuals.to_vec();
        for &op in &path_ops {
            keep.extend(sub.op_inputs(op));
            keep.extend(sub.op_outputs(op));
        }
        keep.sort_unstable();
        keep.dedup();
        let program = Program::compile_with(sub, &keep, CompileOptions { seeds: vec![], settings })?;

        let n_y: usize = states.iter().map(|&s| sub.shape(s).size()).sum();
        // Row patterns (CSR, sorted columns) of every Jacobian on the path; a variable's
        // values start at `offsets[v]` in the global value buffer, in CSR order.
        let mut rows: IdVec<VarId, Option<Csr>> = IdVec::filled(sub.n_vars(), None);
        let mut offsets: IdVec<VarId, usize> = IdVec::filled(sub.n_vars(), 0);
        let mut plans = Vec::new();
        let mut total = 0usize;
        let mut col0 = 0u32;
        let mut identity_terms = Vec::new();
        for &s in states {
            let n = sub.shape(s).size();
            rows[s] = Some(Csr { starts: (0..=n).collect(), cols: (col0..col0 + n as u32).collect() });
            offsets[s] = total;
            identity_terms.push((total, n));
            total += n;
            col0 += n as u32;
        }
        let mut blocks = Vec::new();
        let mut local_len = 0usize;
        let mut ops = Vec::new();
        for &op in &path_ops {
            let inputs = sub.op_inputs(op).to_vec();
            let outputs = sub.op_outputs(op).to_vec();
            let op_index = ops.len();
            ops.push((sub.op_arc(op), inputs.clone(), outputs.clone()));
            let shapes: Vec<_> = inputs.iter().map(|&i| sub.shape(i).clone()).collect();
            for (oi, &o) in outputs.iter().enumerate() {
                if rows[o].is_some() {
                    continue;
                }
                let n_out = sub.shape(o).size();
                // For each output row: (column, local index, input value index) triples.
                let mut row_terms: Vec<Vec<(u32, u32, u32)>> = vec![Vec::new(); n_out];
                for (ii, &i) in inputs.iter().enumerate() {
                    let Some(in_rows) = rows[i].as_ref() else { continue };
                    let dep = sub.op(op).dependence(oi, ii, &shapes);
                    let Some(local) = local_rows(&dep, n_out, shapes[ii].size()) else { continue };
                    let n_local: usize = local.iter().map(Vec::len).sum();
                    blocks.push(LocalBlock { op: op_index, output: oi, input: ii, offset: local_len, len: n_local });
                    let mut l = local_len;
                    for (k, cs) in local.iter().enumerate() {
                        for &c in cs {
                            let (a, b) = (in_rows.starts[c], in_rows.starts[c + 1]);
                            for (q, &col) in in_rows.cols[a..b].iter().enumerate() {
                                row_terms[k].push((col, l as u32, (offsets[i] + a + q) as u32));
                            }
                            l += 1;
                        }
                    }
                    local_len += n_local;
                }
                let mut csr = Csr { starts: Vec::with_capacity(n_out + 1), cols: Vec::new() };
                csr.starts.push(0);
                let mut terms = Vec::new();
                let offset = total;
                for mut rt in row_terms {
                    rt.sort_unstable();
                    let row_begin = csr.cols.len();
                    for (col, l, j) in rt {
                        if csr.cols.len() == row_begin || csr.cols.last() != Some(&col) {
                            csr.cols.push(col);
                        }
                        terms.push(((offset + csr.cols.len() - 1) as u32, l, j));
                    }
                    csr.starts.push(csr.cols.len());
                }
                let nnz = csr.cols.len();
                offsets[o] = offset;
                total += nnz;
                rows[o] = Some(csr);
                plans.push(VarPlan { offset, terms, nnz });
            }
        }
        if total > u32::MAX as usize || local_len > u32::MAX as usize {
            return Err(GraphError::Invalid("jacobian accumulation: more than 2^32 entries".into()));
        }
        // The final pattern: residual rows concatenated, and where each CSC entry comes from.
        let mut entries: Vec<(usize, usize, usize)> = Vec::new();
        let mut r0 = 0;
        for &r in residuals {
            let n = sub.shape(r).size();
            if let Some(rr) = rows[r].as_ref() {
                for k in 0..n {
                    for at in rr.starts[k]..rr.starts[k + 1] {
                        entries.push((r0 + k, rr.cols[at] as usize, offsets[r] + at));
                    }
                }
            }
            r0 += n;
        }
        let pairs: Vec<(usize, usize)> = entries.iter().map(|&(r, c, _)| (r, c)).collect();
        let pattern = SparsityPattern::from_entries(r0, n_y, &pairs);
        let mut csc_from = vec![0usize; pattern.nnz()];
        for &(r, c, at) in &entries {
            let pos = pattern.position(r, c).expect("entry of the pattern");
            csc_from[pos] = at;
        }
        let mut values = vec![0.0; total];
        for (off, n) in identity_terms {
            values[off..off + n].fill(1.0);
        }
        Ok((
            LocalJacobian {
                program,
                ops,
                blocks,
                plans,
                local: vec![0.0; local_len],
                values,
                states: states.to_vec(),
                params: params.to_vec(),
                state_sizes: states.iter().map(|&s| sub.shape(s).size()).collect(),
                csc_from,
            },
            pattern,
        ))
    }

    pub(crate) fn set_param(&mut self, k: usize, values: &[f64]) -> Result<(), EvalError> {
        let p = self.params[k];
        if self.program.has_input(p) { self.program.set(p, values) } else { Ok(()) }
    }

    pub(crate) fn settings_mut(&mut self) -> &mut RunSettings {
        self.program.settings_mut()
    }

    pub(crate) fn reset_state(&mut self) {
        self.program.reset_state();
    }

    /// Assembles the CSC values at `y`. Returns `Ok(false)` when an operation on the path does
    /// not provide local Jacobian values (the caller falls back to colored assembly).
    pub(crate) fn assemble(&mut self, y: &[f64], csc: &mut [f64]) -> Result<bool, EvalError> {
        let mut at = 0;
        for (k, &s) in self.states.iter().enumerate() {
            let n = self.state_sizes[k];
            if self.program.has_input(s) {
                self.program.set(s, &y[at..at + n])?;
            }
            at += n;
        }
        self.program.run()?;
        let program = &self.program;
        for b in &self.blocks {
            let (rule, inputs, outputs) = &self.ops[b.op];
            let x: Vec<ArrayRef<'_>> = inputs.iter().map(|&i| view(program, i)).collect::<Result<_, _>>()?;
            let yv: Vec<ArrayRef<'_>> = outputs.iter().map(|&o| view(program, o)).collect::<Result<_, _>>()?;
            match rule.local_jacobian(b.output, b.input, &x, &yv, &mut self.local[b.offset..b.offset + b.len]) {
                None => return Ok(false),
                Some(r) => r?,
            }
        }
        for plan in &self.plans {
            let v = &mut self.values;
            v[plan.offset..plan.offset + plan.nnz].fill(0.0);
            for &(e, l, j) in &plan.terms {
                v[e as usize] += self.local[l as usize] * v[j as usize];
            }
        }
        for (c, &from) in csc.iter_mut().zip(&self.csc_from) {
            *c = self.values[from];
        }
        Ok(true)
    }
}

fn view<'p>(program: &'p Program, v: VarId) -> Result<ArrayRef<'p>, EvalError> {
    Ok(ArrayRef { data: program.get(v)?, shape: program.shape_of(v).expect("kept variables have shapes") })
}
