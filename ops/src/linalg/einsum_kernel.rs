//! Evaluation plans for einsum: labels sorted into batch, left-free, right-free and contracted
//! groups once, then tight loops per batch (packed small products, or faer for large ones).
//! Small products whose blocks are already row-major in memory (batched 3×3 algebra, element
//! kernels, batched elementwise products and dots) take the gather-free path of
//! `einsum_blocked` instead.

use super::einsum_blocked::Blocked;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Size of the packed per-batch operands (`M·K + K·N + M·N`) up to which the plan uses its own
/// gather tables and loops; above it each batch is one faer matrix product.
const SMALL_LIMIT: usize = 4096;

/// Labels of one operand with their sizes: the row-major stride of each label (the sum over its
/// positions for a repeated label), or 0 where the label does not occur.
pub(crate) fn label_stride(labels: &[u8], dims: &[usize], label: u8) -> usize {
    let mut stride = 1;
    let mut total = 0;
    for (&l, &d) in labels.iter().zip(dims).rev() {
        if l == label {
            total += stride;
        }
        stride *= d;
    }
    total
}

/// One label of a plan: its size and its stride in the left, right and output arrays.
#[derive(Clone, Copy, Debug)]
pub(super) struct Axis {
    pub(super) size: usize,
    pub(super) a: usize,
    pub(super) b: usize,
    pub(super) c: usize,
}

/// Reads one array's stride off an axis.
type StrideFn = fn(&Axis) -> usize;

/// An odometer over axes (outermost first) reading up to three arrays with their own strides.
#[derive(Clone, Debug, Default)]
pub(super) struct Walk {
    pub(super) dims: Vec<usize>,
    pub(super) a: Vec<usize>,
    pub(super) b: Vec<usize>,
    pub(super) c: Vec<usize>,
}

impl Walk {
    fn new(axes: &[Axis]) -> Self {
        Walk {
            dims: axes.iter().map(|x| x.size).collect(),
            a: axes.iter().map(|x| x.a).collect(),
            b: axes.iter().map(|x| x.b).collect(),
            c: axes.iter().map(|x| x.c).collect(),
        }
    }

    /// Merges neighbouring axes that are contiguous in all three arrays (fewer odometer steps).
    pub(super) fn merged(axes: &[Axis]) -> Self {
        let mut out: Vec<Axis> = Vec::with_capacity(axes.len());
        for &x in axes {
            if let Some(last) = out.last_mut()
                && last.a == x.a * x.size
                && last.b == x.b * x.size
                && last.c == x.c * x.size
            {
                *last = Axis { size: last.size * x.size, a: x.a, b: x.b, c: x.c };
                continue;
            }
            out.push(x);
        }
        Walk::new(&out)
    }

    /// Calls `f(offset_a, offset_b, offset_c)` for every position, last axis fastest.
    #[inline(always)]
    pub(super) fn run(&self, mut f: impl FnMut(usize, usize, usize)) {
        let rank = self.dims.len();
        if rank == 0 {
            f(0, 0, 0);
            return;
        }
        if self.dims.contains(&0) {
            return;
        }
        const MAX_RANK: usize = 64;
        debug_assert!(rank <= MAX_RANK);
        let mut idx = [0usize; MAX_RANK];
        let (inner, ia, ib, ic) = (self.dims[rank - 1], self.a[rank - 1], self.b[rank - 1], self.c[rank - 1]);
        let (mut oa, mut ob, mut oc) = (0usize, 0usize, 0usize);
        loop {
            let (mut pa, mut pb, mut pc) = (oa, ob, oc);
            for _ in 0..inner {
                f(pa, pb, pc);
                pa += ia;
                pb += ib;
                pc += ic;
            }
            let mut ax = rank - 1;
            loop {
                if ax == 0 {
                    return;
                }
                ax -= 1;
                idx[ax] += 1;
                oa += self.a[ax];
                ob += self.b[ax];
                oc += self.c[ax];
                if idx[ax] < self.dims[ax] {
                    break;
                }
                oa -= self.a[ax] * self.dims[ax];
                ob -= self.b[ax] * self.dims[ax];
                oc -= self.c[ax] * self.dims[ax];
                idx[ax] = 0;
            }
        }
    }
}

/// Offsets of a packed row-major array over `axes`, read through `stride`; `None` when the
/// operand is already laid out that way (no copy needed).
fn table(axes: &[Axis], stride: impl Fn(&Axis) -> usize) -> Option<Vec<usize>> {
    if is_row_major(axes, &stride) {
        return None;
    }
    let zeros = vec![0; axes.len()];
    let walk = Walk {
        dims: axes.iter().map(|x| x.size).collect(),
        a: axes.iter().map(&stride).collect(),
        b: zeros.clone(),
        c: zeros,
    };
    let mut t = Vec::with_capacity(walk.dims.iter().product());
    walk.run(|o, _, _| t.push(o));
    Some(t)
}

fn is_row_major(axes: &[Axis], stride: impl Fn(&Axis) -> usize) -> bool {
    let mut expect = 1;
    for x in axes.iter().rev() {
        if stride(x) != expect {
            return false;
        }
        expect *= x.size;
    }
    true
}

/// How one operand of a large product reaches faer.
#[derive(Clone, Debug)]
enum Layout {
    /// The per-batch block is the packed matrix, row-major.
    RowMajor,
    /// The per-batch block is the packed matrix, column-major.
    ColMajor,
    /// Copied into (or, for the output, out of) packed row-major scratch through this walk.
    Packed(Box<Walk>),
}

fn layout(rows: &[Axis], cols: &[Axis], stride: impl Fn(&Axis) -> usize + Copy) -> Layout {
    let row_major: Vec<Axis> = rows.iter().chain(cols).copied().collect();
    let col_major: Vec<Axis> = cols.iter().chain(rows).copied().collect();
    if is_row_major(&row_major, stride) {
        Layout::RowMajor
    } else if is_row_major(&col_major, stride) {
        Layout::ColMajor
    } else {
        let mut w = Walk::new(&row_major);
        w.a = row_major.iter().map(stride).collect();
        w.b = vec![0; row_major.len()];
        w.c = vec![0; row_major.len()];
        Layout::Packed(Box::new(w))
    }
}

#[derive(Clone, Debug)]
enum Path {
    /// Own loops over packed operands. `dot`: A is M×K and B is N×K (inner loop over K);
    /// otherwise A is K×M and B is K×N (inner loop over N). Tables gather A and B and scatter
    /// the M×N result; `None` means the block is already in that layout.
    Small { dot: bool, a: Option<Vec<usize>>, b: Option<Vec<usize>>, c: Option<Vec<usize>> },
    /// One faer product per batch: A is M×K, B is K×N, C is M×N.
    Large { a: Layout, b: Layout, c: Layout },
}

#[derive(Clone, Debug)]
struct Binary {
    /// The second input plays the left role (its free labels are the rows).
    swap: bool,
    batch: Walk,
    m: usize,
    n: usize,
    k: usize,
    path: Path,
}

#[derive(Clone, Debug)]
enum Kind {
    /// Some label has size 0: the output is all zeros (or empty).
    Zero,
    /// One operand: `c[..] += a[..]` over every label.
    Unary(Walk),
    /// Two operands: a batched product.
    Binary(Box<Binary>),
    /// Two operands whose blocks are already row-major: the fast path of `einsum_blocked`.
    Blocked(Box<Blocked>),
}

/// A precomputed way to evaluate one einsum at fixed label sizes.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    kind: Kind,
    /// The output has a repeated label, so positions off its diagonal must be zeroed.
    zero_out: bool,
    scratch: usize,
}

impl Plan {
    /// Builds the plan for operands labelled `operands` (one or two), output labels `output`,
    /// and label sizes from `size`.
    pub(crate) fn new(operands: &[Vec<u8>], output: &[u8], size: impl Fn(u8) -> usize) -> Plan {
        Self::build(operands, output, &size, true)
    }

    /// The plan without the blocked fast path (tests compare the two).
    #[cfg(test)]
    pub(crate) fn general(operands: &[Vec<u8>], output: &[u8], size: impl Fn(u8) -> usize) -> Plan {
        Self::build(operands, output, &size, false)
    }

    /// Whether the plan runs the blocked fast path.
    #[cfg(test)]
    pub(crate) fn is_blocked(&self) -> bool {
        matches!(self.kind, Kind::Blocked(_))
    }

    fn build(operands: &[Vec<u8>], output: &[u8], size: &dyn Fn(u8) -> usize, fast: bool) -> Plan {
        let dims = |labels: &[u8]| labels.iter().map(|&l| size(l)).collect::<Vec<_>>();
        let mut labels: Vec<u8> = Vec::new();
        for &l in output.iter().chain(operands.iter().flatten()) {
            if !labels.contains(&l) {
                labels.push(l);
            }
        }
        let zero_out = (1..output.len()).any(|i| output[..i].contains(&output[i]));
        if labels.iter().any(|&l| size(l) == 0) {
            return Plan { kind: Kind::Zero, zero_out, scratch: 0 };
        }
        let (la, da) = (&operands[0], dims(&operands[0]));
        let (lb, db) = operands.get(1).map(|l| (&l[..], dims(l))).unwrap_or((&[], Vec::new()));
        let dc = dims(output);
        let axis = |l: u8| Axis {
            size: size(l),
            a: label_stride(la, &da, l),
            b: label_stride(lb, &db, l),
            c: label_stride(output, &dc, l),
        };
        // Size-1 labels change no offsets; dropping them keeps the layout tests exact.
        let axes: Vec<(u8, Axis)> = labels.iter().map(|&l| (l, axis(l))).filter(|(_, x)| x.size > 1).collect();
        if operands.len() == 1 {
            let mut all: Vec<Axis> = axes.iter().map(|p| p.1).collect();
            // Innermost = the input's fastest axis.
            all.sort_by(|x, y| y.a.cmp(&x.a).then(y.c.cmp(&x.c)));
            return Plan { kind: Kind::Unary(Walk::new(&all)), zero_out: true, scratch: 0 };
        }
        let in_a = |l: u8| la.contains(&l);
        let in_b = |l: u8| lb.contains(&l);
        let in_c = |l: u8| output.contains(&l);
        let pick = |f: &dyn Fn(u8) -> bool| axes.iter().filter(|(l, _)| f(*l)).map(|p| p.1).collect::<Vec<_>>();
        let mut batch = pick(&|l| in_a(l) && in_b(l) && in_c(l));
        // Output-only labels (a broadcast) ride with the left-free ones, reading A with stride 0.
        let mut m_axes = pick(&|l| in_c(l) && !in_b(l));
        let mut n_axes = pick(&|l| in_c(l) && in_b(l) && !in_a(l));
        // Labels of one input only are summed like contracted ones (the other reads stride 0).
        let mut k_axes = pick(&|l| !in_c(l));
        for group in [&mut batch, &mut m_axes, &mut n_axes] {
            group.sort_by_key(|x| std::cmp::Reverse(x.c));
        }
        k_axes.sort_by(|x, y| y.b.cmp(&x.b).then(y.a.cmp(&x.a)));
        let prod = |g: &[Axis]| g.iter().map(|x| x.size).product::<usize>();
        let (m, n, k) = (prod(&m_axes), prod(&n_axes), prod(&k_axes));
        let batch = Walk::merged(&batch);

        if m * k + k * n + m * n > SMALL_LIMIT {
            let a = layout(&m_axes, &k_axes, |x| x.a);
            let b = layout(&k_axes, &n_axes, |x| x.b);
            let c = layout(&m_axes, &n_axes, |x| x.c);
            let packed = |l: &Layout, len: usize| if matches!(l, Layout::Packed(_)) { len } else { 0 };
            let scratch = packed(&a, m * k) + packed(&b, k * n) + packed(&c, m * n);
            let path = Path::Large { a, b, c };
            return Plan {
                kind: Kind::Binary(Box::new(Binary { swap: false, batch, m, n, k, path })),
                zero_out,
                scratch,
            };
        }

        // Small products: choose the loop order (and which input is the left one) that copies
        // least and keeps the inner loop long.
        let mut best: Option<(f64, bool, bool)> = None;
        for swap in [false, true] {
            let (ma, na) = if swap { (&n_axes, &m_axes) } else { (&m_axes, &n_axes) };
            let (sl, sr): (StrideFn, StrideFn) = if swap { (|x| x.b, |x| x.a) } else { (|x| x.a, |x| x.b) };
            let (mm, nn) = if swap { (n, m) } else { (m, n) };
            let sc = |x: &Axis| x.c;
            let out: Vec<Axis> = ma.iter().chain(na.iter()).copied().collect();
            let c_cost = if is_row_major(&out, sc) { 0 } else { mm * nn };
            for dot in [false, true] {
                let (left, right): (Vec<Axis>, Vec<Axis>) = if dot {
                    (ma.iter().chain(&k_axes).copied().collect(), na.iter().chain(&k_axes).copied().collect())
                } else {
                    (
                        k_axes.iter().chain(ma.iter()).copied().collect(),
                        k_axes.iter().chain(na.iter()).copied().collect(),
                    )
                };
                let a_cost = if is_row_major(&left, sl) { 0 } else { mm * k };
                let b_cost = if is_row_major(&right, sr) { 0 } else { k * nn };
                let inner = if dot { k } else { nn } as f64;
                let cost = (a_cost + b_cost + c_cost) as f64 + (mm * nn * k) as f64 * (0.5 + 2.0 / inner);
                if best.is_none_or(|(c, _, _)| cost < c) {
                    best = Some((cost, swap, dot));
                }
            }
        }
        let (_, swap, dot) = best.expect("two candidates were scored");
        let (ma, na) = if swap { (n_axes, m_axes) } else { (m_axes, n_axes) };
        let (mm, nn) = if swap { (n, m) } else { (m, n) };
        let (sl, sr): (StrideFn, StrideFn) = if swap { (|x| x.b, |x| x.a) } else { (|x| x.a, |x| x.b) };
        let (left, right): (Vec<Axis>, Vec<Axis>) = if dot {
            (ma.iter().chain(&k_axes).copied().collect(), na.iter().chain(&k_axes).copied().collect())
        } else {
            (k_axes.iter().chain(&ma).copied().collect(), k_axes.iter().chain(&na).copied().collect())
        };
        let out: Vec<Axis> = ma.iter().chain(&na).copied().collect();
        let (a, b, c) = (table(&left, sl), table(&right, sr), table(&out, |x| x.c));
        // Blocks already row-major in memory need no gather tables: take the blocked path where
        // it has a kernel specialised to the block shape, or where these loops would copy.
        if fast
            && let Some(blocked) = Blocked::new(operands, output, size)
            && (blocked.specialised() || a.is_some() || b.is_some() || c.is_some())
        {
            return Plan { kind: Kind::Blocked(Box::new(blocked)), zero_out: false, scratch: 0 };
        }
        let scratch =
            a.as_ref().map_or(0, |_| mm * k) + b.as_ref().map_or(0, |_| k * nn) + c.as_ref().map_or(0, |_| mm * nn);
        let mut batch = batch;
        if swap {
            std::mem::swap(&mut batch.a, &mut batch.b);
        }
        let path = Path::Small { dot, a, b, c };
        Plan { kind: Kind::Binary(Box::new(Binary { swap, batch, m: mm, n: nn, k, path })), zero_out, scratch }
    }

    /// Scratch `f64`s `run` needs.
    pub(crate) fn scratch_len(&self) -> usize {
        self.scratch
    }

    /// Evaluates into `c` (every element is written).
    /// `b` is ignored (and may be empty) for one operand.
    pub(crate) fn run(&self, a: &[f64], b: &[f64], c: &mut [f64], scratch: &mut [f64]) {
        if self.zero_out || matches!(self.kind, Kind::Zero) {
            c.fill(0.0);
        }
        match &self.kind {
            Kind::Zero => {}
            Kind::Unary(walk) => {
                walk.run(|oa, _, oc| c[oc] += a[oa]);
            }
            Kind::Blocked(p) => p.run(a, b, c),
            Kind::Binary(p) => {
                let (a, b) = if p.swap { (b, a) } else { (a, b) };
                match &p.path {
                    Path::Small { dot, a: ta, b: tb, c: tc } => run_small(p, *dot, (a, ta), (b, tb), (c, tc), scratch),
                    Path::Large { a: la, b: lb, c: lc } => {
                        p.batch.run(|ba, bb, bc| large_product(p, (a, ba, la), (b, bb, lb), (c, bc, lc), scratch))
                    }
                }
            }
        }
    }
}

type Operand<'a, 't> = (&'a [f64], &'t Option<Vec<usize>>);

/// All batches of a small product.
fn run_small(
    p: &Binary,
    dot: bool,
    (a, ta): Operand<'_, '_>,
    (b, tb): Operand<'_, '_>,
    (c, tc): (&mut [f64], &Option<Vec<usize>>),
    scratch: &mut [f64],
) {
    p.batch.run(|ba, bb, bc| small_product(p, dot, (a, ba, ta), (b, bb, tb), (c, bc, tc), scratch))
}

type Gather<'a, 't> = (&'a [f64], usize, &'t Option<Vec<usize>>);

/// Copies the block at `base` into `buf` through the table, or borrows it when it is already
/// packed.
#[inline(always)]
fn gathered<'a>(src: &'a [f64], base: usize, table: &Option<Vec<usize>>, len: usize, buf: &'a mut [f64]) -> &'a [f64] {
    match table {
        None => &src[base..base + len],
        Some(t) => {
            let src = &src[base..];
            for (d, &o) in buf.iter_mut().zip(t) {
                *d = src[o];
            }
            &buf[..len]
        }
    }
}

#[inline(always)]
fn small_product(
    p: &Binary,
    dot: bool,
    (a, ba, ta): Gather<'_, '_>,
    (b, bb, tb): Gather<'_, '_>,
    (c, bc, tc): (&mut [f64], usize, &Option<Vec<usize>>),
    scratch: &mut [f64],
) {
    let (m, n, k) = (p.m, p.n, p.k);
    let (buf_a, rest) = scratch.split_at_mut(if ta.is_some() { m * k } else { 0 });
    let (buf_b, buf_c) = rest.split_at_mut(if tb.is_some() { k * n } else { 0 });
    let ap = gathered(a, ba, ta, m * k, buf_a);
    let bp = gathered(b, bb, tb, k * n, buf_b);
    let cp: &mut [f64] = match tc {
        None => &mut c[bc..bc + m * n],
        Some(_) => &mut buf_c[..m * n],
    };
    if dot {
        for (arow, crow) in ap.chunks_exact(k).zip(cp.chunks_exact_mut(n)) {
            for (cv, brow) in crow.iter_mut().zip(bp.chunks_exact(k)) {
                *cv = dot_product(arow, brow);
            }
        }
    } else {
        // Each output row accumulates over k in registers, eight columns at a time.
        for (mi, crow) in cp.chunks_exact_mut(n).enumerate() {
            let mut n0 = 0;
            while n0 + 8 <= n {
                let mut acc = [0.0f64; 8];
                for kk in 0..k {
                    let av = ap[kk * m + mi];
                    let b = &bp[kk * n + n0..kk * n + n0 + 8];
                    for t in 0..8 {
                        acc[t] += av * b[t];
                    }
                }
                crow[n0..n0 + 8].copy_from_slice(&acc);
                n0 += 8;
            }
            for (nn, cv) in crow.iter_mut().enumerate().skip(n0) {
                let mut acc = 0.0;
                for kk in 0..k {
                    acc += ap[kk * m + mi] * bp[kk * n + nn];
                }
                *cv = acc;
            }
        }
    }
    if let Some(t) = tc {
        let c = &mut c[bc..];
        for (&o, &v) in t.iter().zip(buf_c.iter()) {
            c[o] = v;
        }
    }
}

/// `Σ x[i]·y[i]` with four partial sums (fixed order, so results are reproducible).
#[inline(always)]
pub(super) fn dot_product(x: &[f64], y: &[f64]) -> f64 {
    let mut s = [0.0f64; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (p, q) in xc.zip(yc) {
        for i in 0..4 {
            s[i] += p[i] * q[i];
        }
    }
    let mut tail = 0.0;
    for (p, q) in xr.iter().zip(yr) {
        tail += p * q;
    }
    (s[0] + s[2]) + (s[1] + s[3]) + tail
}

fn large_product(
    p: &Binary,
    (a, ba, la): (&[f64], usize, &Layout),
    (b, bb, lb): (&[f64], usize, &Layout),
    (c, bc, lc): (&mut [f64], usize, &Layout),
    scratch: &mut [f64],
) {
    let (m, n, k) = (p.m, p.n, p.k);
    let len = |l: &Layout, n: usize| if matches!(l, Layout::Packed(_)) { n } else { 0 };
    let (buf_a, rest) = scratch.split_at_mut(len(la, m * k));
    let (buf_b, buf_c) = rest.split_at_mut(len(lb, k * n));
    // Gather packed inputs.
    if let Layout::Packed(w) = la {
        pack(w, &a[ba..], buf_a);
    }
    if let Layout::Packed(w) = lb {
        pack(w, &b[bb..], buf_b);
    }
    let av = match la {
        Layout::Packed(_) => MatRef::from_row_major_slice(&buf_a[..], m, k),
        Layout::RowMajor => MatRef::from_row_major_slice(&a[ba..ba + m * k], m, k),
        Layout::ColMajor => MatRef::from_column_major_slice(&a[ba..ba + m * k], m, k),
    };
    let bv = match lb {
        Layout::Packed(_) => MatRef::from_row_major_slice(&buf_b[..], k, n),
        Layout::RowMajor => MatRef::from_row_major_slice(&b[bb..bb + k * n], k, n),
        Layout::ColMajor => MatRef::from_column_major_slice(&b[bb..bb + k * n], k, n),
    };
    {
        let cv: MatMut<'_, f64> = match lc {
            Layout::Packed(_) => MatMut::from_row_major_slice_mut(&mut buf_c[..m * n], m, n),
            Layout::RowMajor => MatMut::from_row_major_slice_mut(&mut c[bc..bc + m * n], m, n),
            Layout::ColMajor => MatMut::from_column_major_slice_mut(&mut c[bc..bc + m * n], m, n),
        };
        matmul(cv, Accum::Replace, av, bv, 1.0, Par::Seq);
    }
    if let Layout::Packed(w) = lc {
        let c = &mut c[bc..];
        let mut t = 0;
        w.run(|o, _, _| {
            c[o] = buf_c[t];
            t += 1;
        });
    }
}

fn pack(w: &Walk, src: &[f64], buf: &mut [f64]) {
    let mut t = 0;
    w.run(|o, _, _| {
        buf[t] = src[o];
        t += 1;
    });
}
