//! Fill-reducing orderings for the symmetric factorizations: nested dissection by level-set
//! separators, with approximate minimum degree (faer's AMD) on the small pieces.
//!
//! Why: AMD alone is a local, greedy ordering; on 3-D finite-element patterns its fill grows
//! faster with the mesh than a dissection's, whose separators are cross-sections of the body.
//! The dissection here needs only the pattern (no coordinates): a breadth-first level
//! structure from a pseudo-peripheral vertex, cut at the level that halves the vertices, the
//! separator being the vertices of that level with a neighbour beyond it; the two halves are
//! ordered recursively and the separator last. Pieces up to [`LEAF`] vertices are ordered by
//! AMD on their induced pattern. The symmetric factorization computes the symbolic
//! factorization for both this ordering and plain AMD and keeps the one with the smaller
//! factor, so the dissection can only help.

use anguilla_graph::SparsityPattern;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMat;
use faer::sparse::linalg::amd;

/// Pieces of at most this many vertices are ordered by AMD.
pub(crate) const LEAF: usize = 4096;

/// The adjacency of `A + Aᵀ` without the diagonal, in compressed form.
struct Adjacency {
    starts: Vec<usize>,
    neighbours: Vec<usize>,
}

impl Adjacency {
    fn of(pattern: &SparsityPattern) -> Self {
        let n = pattern.ncols;
        let mut lists: Vec<Vec<usize>> = vec![Vec::new(); n];
        for c in 0..n {
            for &r in &pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]] {
                if r != c {
                    lists[c].push(r);
                    lists[r].push(c);
                }
            }
        }
        let mut starts = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::new();
        starts.push(0);
        for mut l in lists {
            l.sort_unstable();
            l.dedup();
            neighbours.extend(l);
            starts.push(neighbours.len());
        }
        Adjacency { starts, neighbours }
    }

    fn of_vertex(&self, v: usize) -> &[usize] {
        &self.neighbours[self.starts[v]..self.starts[v + 1]]
    }
}

/// Working marks shared by the recursion: `piece[v]` names the piece a vertex belongs to, and
/// `level[v]` its breadth-first level in the current search.
struct Work<'a> {
    adj: &'a Adjacency,
    piece: Vec<usize>,
    level: Vec<usize>,
    next_piece: usize,
    order: Vec<usize>,
}

/// A nested-dissection ordering of a square, structurally symmetric or not, pattern (of
/// `A + Aᵀ`): `order[k]` is the original index eliminated `k`-th.
pub(crate) fn nested_dissection(pattern: &SparsityPattern) -> Vec<usize> {
    let n = pattern.ncols;
    let adj = Adjacency::of(pattern);
    let mut work = Work { adj: &adj, piece: vec![0; n], level: vec![usize::MAX; n], next_piece: 1, order: Vec::new() };
    work.order.reserve(n);
    work.dissect((0..n).collect(), 0);
    work.order
}

impl Work<'_> {
    /// Appends an ordering of `vertices` (all marked with piece `id`).
    fn dissect(&mut self, vertices: Vec<usize>, id: usize) {
        if vertices.len() <= LEAF {
            self.order_leaf(&vertices, id);
            return;
        }
        // Breadth-first search within the piece from a pseudo-peripheral vertex.
        let start = self.pseudo_peripheral(vertices[0], id, &vertices);
        let levels = self.levels(start, id, &vertices);
        let reached: usize = levels.iter().map(Vec::len).sum();
        if reached < vertices.len() {
            // Disconnected: order the component found, then the rest, independently.
            let component: Vec<usize> = levels.into_iter().flatten().collect();
            let (a, b) = (self.fresh(&component), self.next_piece);
            self.next_piece += 1;
            let rest: Vec<usize> = vertices.iter().copied().filter(|&v| self.piece[v] == id).collect();
            rest.iter().for_each(|&v| self.piece[v] = b);
            self.dissect(component, a);
            self.dissect(rest, b);
            return;
        }
        if levels.len() < 3 {
            self.order_leaf(&vertices, id);
            return;
        }
        // Among the levels whose cut leaves between 35 % and 65 % of the vertices before it,
        // the one with the fewest vertices (a smaller separator); kept off the first and last.
        let total = vertices.len();
        let mut count = 0;
        let mut cut = 0;
        let mut best = usize::MAX;
        let mut half_level = 1;
        for (l, lv) in levels.iter().enumerate().take(levels.len() - 1) {
            if count < total / 2 {
                half_level = l.max(1);
            }
            let before = count;
            count += lv.len();
            if l >= 1 && 20 * before >= 7 * total && 20 * count <= 13 * total && lv.len() < best {
                best = lv.len();
                cut = l;
            }
        }
        if cut == 0 {
            cut = half_level.clamp(1, levels.len() - 2);
        }
        let mut separator = Vec::new();
        let mut first = Vec::new();
        for (l, lv) in levels.iter().enumerate() {
            for &v in lv {
                if l < cut {
                    first.push(v);
                } else if l == cut {
                    if self.adj.of_vertex(v).iter().any(|&w| self.piece[w] == id && self.level[w] == cut + 1) {
                        separator.push(v);
                    } else {
                        first.push(v);
                    }
                }
            }
        }
        let second: Vec<usize> = levels[cut + 1..].iter().flatten().copied().collect();
        let a = self.fresh(&first);
        let b = self.fresh(&second);
        separator.iter().for_each(|&v| self.piece[v] = usize::MAX);
        self.dissect(first, a);
        self.dissect(second, b);
        self.order.extend_from_slice(&separator);
    }

    /// Marks `vertices` with a new piece id and returns it.
    fn fresh(&mut self, vertices: &[usize]) -> usize {
        let id = self.next_piece;
        self.next_piece += 1;
        vertices.iter().for_each(|&v| self.piece[v] = id);
        id
    }

    /// Breadth-first levels from `start` within piece `id`, whose vertices are `vertices`
    /// (sets their `level`; unreached ones keep `usize::MAX`).
    fn levels(&mut self, start: usize, id: usize, vertices: &[usize]) -> Vec<Vec<usize>> {
        vertices.iter().for_each(|&v| self.level[v] = usize::MAX);
        let mut levels: Vec<Vec<usize>> = vec![vec![start]];
        self.level[start] = 0;
        loop {
            let l = levels.len();
            let mut next = Vec::new();
            for &v in &levels[l - 1] {
                for &w in self.adj.of_vertex(v) {
                    if self.piece[w] == id && self.level[w] == usize::MAX {
                        self.level[w] = l;
                        next.push(w);
                    }
                }
            }
            if next.is_empty() {
                break;
            }
            levels.push(next);
        }
        levels
    }

    /// A vertex far from `v`: the least-degree vertex of the deepest level, twice.
    fn pseudo_peripheral(&mut self, v: usize, id: usize, vertices: &[usize]) -> usize {
        let mut far = v;
        for _ in 0..2 {
            let levels = self.levels(far, id, vertices);
            let last = levels.last().expect("at least the start");
            far = *last.iter().min_by_key(|&&w| self.adj.of_vertex(w).len()).expect("non-empty");
        }
        far
    }

    /// Appends `vertices` in AMD order of their induced pattern.
    fn order_leaf(&mut self, vertices: &[usize], id: usize) {
        let m = vertices.len();
        if m <= 2 {
            self.order.extend_from_slice(vertices);
            return;
        }
        let mut local = std::collections::HashMap::with_capacity(m);
        for (k, &v) in vertices.iter().enumerate() {
            local.insert(v, k);
        }
        let mut col_starts = Vec::with_capacity(m + 1);
        let mut rows = Vec::new();
        col_starts.push(0usize);
        for &v in vertices {
            let mut col: Vec<usize> = std::iter::once(local[&v])
                .chain(self.adj.of_vertex(v).iter().filter(|&&w| self.piece[w] == id).map(|w| local[w]))
                .collect();
            col.sort_unstable();
            rows.extend(col);
            col_starts.push(rows.len());
        }
        let nnz = rows.len();
        let symbolic = SymbolicSparseColMat::new_checked(m, m, col_starts, None, rows);
        let mut perm = vec![0usize; m];
        let mut perm_inv = vec![0usize; m];
        let mut buffer = MemBuffer::new(amd::order_scratch::<usize>(m, nnz));
        match amd::order(
            &mut perm,
            &mut perm_inv,
            symbolic.as_ref(),
            amd::Control::default(),
            MemStack::new(&mut buffer),
        ) {
            Ok(_) => self.order.extend(perm.iter().map(|&k| vertices[k])),
            Err(_) => self.order.extend_from_slice(vertices),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linear::symmetric::SparseLblt;
    use anguilla_graph::Factorization;
    use std::sync::Arc;
    use std::sync::atomic::AtomicUsize;

    /// The pattern of the 7-point Laplacian on an `n³` grid.
    fn grid(n: usize) -> SparsityPattern {
        let id = |i: usize, j: usize, k: usize| (i * n + j) * n + k;
        let mut e = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let a = id(i, j, k);
                    e.push((a, a));
                    if i + 1 < n {
                        e.extend([(a, id(i + 1, j, k)), (id(i + 1, j, k), a)]);
                    }
                    if j + 1 < n {
                        e.extend([(a, id(i, j + 1, k)), (id(i, j + 1, k), a)]);
                    }
                    if k + 1 < n {
                        e.extend([(a, id(i, j, k + 1)), (id(i, j, k + 1), a)]);
                    }
                }
            }
        }
        SparsityPattern::from_entries(n * n * n, n * n * n, &e)
    }

    #[test]
    fn nested_dissection_is_a_permutation_on_connected_and_disconnected_patterns() {
        let p = grid(16);
        let mut order = nested_dissection(&p);
        assert_eq!(order.len(), p.ncols);
        order.sort_unstable();
        assert!(order.iter().enumerate().all(|(k, &v)| k == v));
        // Two disconnected copies of the grid.
        let n = p.ncols;
        let mut e: Vec<(usize, usize)> = Vec::new();
        for c in 0..n {
            for &r in &p.row_indices[p.col_starts[c]..p.col_starts[c + 1]] {
                e.extend([(r, c), (r + n, c + n)]);
            }
        }
        let two = SparsityPattern::from_entries(2 * n, 2 * n, &e);
        let mut order = nested_dissection(&two);
        order.sort_unstable();
        assert!(order.iter().enumerate().all(|(k, &v)| k == v));
    }

    /// Above `LEAF` unknowns the factorization analyses the dissection too: an indefinite
    /// shifted grid Laplacian (whichever ordering wins) is still solved to a small residual.
    #[test]
    fn lblt_solves_a_large_indefinite_grid_through_the_ordering_choice() {
        let n1 = 18;
        let p = grid(n1);
        let n = p.ncols;
        assert!(n > LEAF);
        let values: Vec<f64> = (0..n)
            .flat_map(|c| {
                p.row_indices[p.col_starts[c]..p.col_starts[c + 1]]
                    .iter()
                    .map(move |&r| if r == c { 6.0 - 0.7 } else { -1.0 })
            })
            .collect();
        let mut lblt = SparseLblt::new(&p, Arc::new(AtomicUsize::new(0))).unwrap();
        lblt.factor(&values).unwrap();
        let b: Vec<f64> = (0..n).map(|i| ((i * 37 % 101) as f64) / 101.0 - 0.5).collect();
        let mut x = b.clone();
        lblt.solve_in_place(&mut x).unwrap();
        let mut r = b.clone();
        for (c, xc) in x.iter().enumerate() {
            for k in p.col_starts[c]..p.col_starts[c + 1] {
                r[p.row_indices[k]] -= values[k] * xc;
            }
        }
        let rn = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        let bn = b.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(rn < 1e-10 * bn, "residual {rn:e} of {bn:e}");
    }
}
