//! Sparsity detection (propagating each operation's declared element dependence) and column
//! coloring, so Jacobians of residuals are assembled with one forward run per color.

use crate::error::GraphError;
use crate::graph::Graph;
use crate::ids::{IdVec, VarId};
use crate::linear::SparsityPattern;
use crate::op::Dependence;

/// Per-element dependence sets of one variable, in CSR form (one row per element).
#[derive(Clone, Debug, Default)]
struct Deps {
    starts: Vec<usize>,
    cols: Vec<u32>,
}

impl Deps {
    fn row(&self, k: usize) -> &[u32] {
        &self.cols[self.starts[k]..self.starts[k + 1]]
    }
    fn len(&self) -> usize {
        self.starts.len() - 1
    }
}

/// The structural pattern of `∂outputs/∂wrt` (rows: output elements concatenated; columns:
/// `wrt` elements concatenated), found by propagating `Op::dependence` through the graph.
/// Operations that declare nothing are treated as dense, so the pattern is always a superset
/// of the true one.
///
/// # Errors
/// If a variable does not belong to the graph.
pub fn detect_sparsity(g: &Graph, outputs: &[VarId], wrt: &[VarId]) -> Result<SparsityPattern, GraphError> {
    for &v in outputs.iter().chain(wrt) {
        g.check_var(v)?;
    }
    let active = g.descendants(wrt);
    let needed = g.ancestors(outputs);
    let mut deps: IdVec<VarId, Option<Deps>> = IdVec::filled(g.n_vars(), None);
    let mut offset = 0u32;
    for &w in wrt {
        let n = g.shape(w).size();
        deps[w] = Some(Deps { starts: (0..=n).collect(), cols: (offset..offset + n as u32).collect() });
        offset += n as u32;
    }
    let n_cols = offset as usize;
    let mut row: Vec<u32> = Vec::new();
    for op in g.op_ids().filter(|&op| active.ops[op] && needed.ops[op]) {
        let inputs = g.op_inputs(op).to_vec();
        let shapes: Vec<_> = inputs.iter().map(|&i| g.shape(i).clone()).collect();
        for (oi, &o) in g.op_outputs(op).to_vec().iter().enumerate() {
            if deps[o].is_some() {
                continue; // a wrt variable that is itself computed keeps its own identity
            }
            let n_out = g.shape(o).size();
            let rules: Vec<(usize, Dependence)> = inputs
                .iter()
                .enumerate()
                .filter(|(_, i)| deps[**i].is_some())
                .map(|(ii, _)| (ii, g.op(op).dependence(oi, ii, &shapes)))
                .collect();
            // The union of all of an input's sets, for dense dependence.
            let unions: Vec<Option<Vec<u32>>> = rules
                .iter()
                .map(|(ii, rule)| {
                    matches!(rule, Dependence::Dense).then(|| {
                        let d = deps[inputs[*ii]].as_ref().expect("filtered");
                        let mut all = d.cols.clone();
                        all.sort_unstable();
                        all.dedup();
                        all
                    })
                })
                .collect();
            let mut out = Deps { starts: Vec::with_capacity(n_out + 1), cols: Vec::new() };
            out.starts.push(0);
            for k in 0..n_out {
                row.clear();
                for ((ii, rule), union) in rules.iter().zip(&unions) {
                    let d = deps[inputs[*ii]].as_ref().expect("filtered");
                    match rule {
                        Dependence::Independent => {}
                        Dependence::Diagonal => {
                            if k < d.len() {
                                row.extend_from_slice(d.row(k));
                            }
                        }
                        Dependence::Dense => row.extend_from_slice(union.as_ref().expect("dense has a union")),
                        Dependence::Pattern { row_starts, cols } => {
                            for &c in &cols[row_starts[k]..row_starts[k + 1]] {
                                row.extend_from_slice(d.row(c));
                            }
                        }
                    }
                }
                row.sort_unstable();
                row.dedup();
                out.cols.extend_from_slice(&row);
                out.starts.push(out.cols.len());
            }
            deps[o] = Some(out);
        }
    }
    let n_rows: usize = outputs.iter().map(|&o| g.shape(o).size()).sum();
    let mut entries = Vec::new();
    let mut r0 = 0;
    for &o in outputs {
        if let Some(d) = &deps[o] {
            for k in 0..d.len() {
                for &c in d.row(k) {
                    entries.push((r0 + k, c as usize));
                }
            }
        }
        r0 += g.shape(o).size();
    }
    Ok(SparsityPattern::from_entries(n_rows, n_cols, &entries))
}

/// Greedy column coloring: columns of one color share no row, so one forward run seeded with
/// the sum of their unit vectors recovers all their entries. Returns the columns of each color.
pub fn color_columns(p: &SparsityPattern) -> Vec<Vec<usize>> {
    // Row-wise view of the pattern.
    let mut row_starts = vec![0usize; p.nrows + 1];
    for &r in &p.row_indices {
        row_starts[r + 1] += 1;
    }
    for r in 0..p.nrows {
        row_starts[r + 1] += row_starts[r];
    }
    let mut fill = row_starts.clone();
    let mut row_cols = vec![0usize; p.nnz()];
    for c in 0..p.ncols {
        for &r in &p.row_indices[p.col_starts[c]..p.col_starts[c + 1]] {
            row_cols[fill[r]] = c;
            fill[r] += 1;
        }
    }
    let mut color_of = vec![usize::MAX; p.ncols];
    let mut forbidden: Vec<usize> = Vec::new(); // forbidden[color] == c means taken for column c
    let mut colors: Vec<Vec<usize>> = Vec::new();
    for c in 0..p.ncols {
        for &r in &p.row_indices[p.col_starts[c]..p.col_starts[c + 1]] {
            for &other in &row_cols[row_starts[r]..row_starts[r + 1]] {
                let k = color_of[other];
                if k != usize::MAX {
                    forbidden[k] = c;
                }
            }
        }
        let k = (0..colors.len()).find(|&k| forbidden[k] != c).unwrap_or(colors.len());
        if k == colors.len() {
            colors.push(Vec::new());
            forbidden.push(usize::MAX);
        }
        color_of[c] = k;
        colors[k].push(c);
    }
    colors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coloring_of_a_tridiagonal_pattern_needs_three_colors() {
        let n: usize = 10;
        let mut e = Vec::new();
        for i in 0..n {
            for j in i.saturating_sub(1)..(i + 2).min(n) {
                e.push((i, j));
            }
        }
        let p = SparsityPattern::from_entries(n, n, &e);
        let colors = color_columns(&p);
        assert_eq!(colors.len(), 3);
        for cols in &colors {
            for (a, &c1) in cols.iter().enumerate() {
                for &c2 in &cols[a + 1..] {
                    let rows = |c: usize| p.row_indices[p.col_starts[c]..p.col_starts[c + 1]].to_vec();
                    assert!(rows(c1).iter().all(|r| !rows(c2).contains(r)), "columns {c1} and {c2} share a row");
                }
            }
        }
    }
}
