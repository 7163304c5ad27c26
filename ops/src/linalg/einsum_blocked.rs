//! Einsum fast path for tiny per-batch blocks: the operands and the output split into an outer
//! walk and row-major blocks small enough for register-sized products, so no element is copied
//! through a gather table.
//!
//! A label that is free in one operand but lies outside that operand's block (the quadrature
//! label `q` of `"eai,eqaj->eqij"`, absent from the left operand) becomes an outer axis of stride
//! 0, and one contracted label outside the blocks (`q` of `"eqij,eqaj->eai"`) is summed inside
//! the kernel, so each output block is written once. Batched elementwise products and
//! reductions (`"eqij,eqij->eq"`, `"eq,eqij->eqij"`) are the same scheme with one-element blocks
//! on one side, and run as one flat loop.
//!
//! # Summation order
//! Each output element sums its products one at a time from +0.0, over the contracted labels
//! in row-major order (the label outside the blocks first, then the block's), the order of the
//! general path's small-product loops. A block of one output element with no outer contracted
//! label is a dot product and uses the general path's four-way split ([`dot_product`]), so
//! batched dots agree with the general path bit for bit. Where the general path would have split
//! a longer contraction four ways (`"eqij,eqaj->eai"`), results agree with it to rounding only.
//! No fused multiply-add is used anywhere: results do not depend on the CPU's features.

#[cfg(target_arch = "x86_64")]
use super::einsum_avx2;
use super::einsum_kernel::{Axis, Walk, dot_product, label_stride};

/// Most output elements of one block (the accumulators live on the stack).
const MAX_BLOCK_OUTPUTS: usize = 64;

/// A contracted axis outside the blocks, summed innermost: count and strides in the left and
/// right operands (count 1 and strides 0 when there is none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Reduce {
    n: usize,
    l: usize,
    r: usize,
}

/// Evaluates all blocks (monomorphised per block shape).
type Driver = fn(&Blocked, &[f64], &[f64], &mut [f64]);

/// A blocked evaluation plan: `C[outer, M, N] = Σ_reduce Σ_K L[outer, reduce, block(M, K)] ·
/// R[outer, reduce, block(K, N)]`.
#[derive(Clone, Debug)]
pub(crate) struct Blocked {
    /// The second input plays the left role.
    swap: bool,
    /// Output blocks, outermost first (strides in left, right, output).
    walk: Walk,
    /// The walk is one axis, there is no outer contraction, and each operand's stride is either
    /// 0 or its block length, so blocks can be visited as plain chunks.
    flat: bool,
    reduce: Reduce,
    m: usize,
    n: usize,
    k: usize,
    /// The left block is stored K×M (otherwise M×K).
    l_t: bool,
    /// The right block is stored N×K (otherwise K×N).
    r_t: bool,
    driver: Driver,
    /// The driver is specialised to the block shape (not the run-time-size loops).
    specialised: bool,
    /// Operand lengths the plan was built for: left, right, output.
    lens: [usize; 3],
}

/// A candidate split of one operand: its contracted block labels, and whether they come before
/// the free block labels.
type KOption = (Vec<u8>, bool);

/// The ways the trailing labels of `x` can form a block of the free labels `free` (in this
/// order) and some contracted labels (those `is_k` accepts), contiguous on either side.
fn k_options(x: &[u8], free: &[u8], is_k: &dyn Fn(u8) -> bool) -> Vec<KOption> {
    let k_run_before = |end: usize| x[..end].iter().rev().take_while(|&&l| is_k(l)).count();
    if free.is_empty() {
        let run = k_run_before(x.len());
        return (0..=run).map(|n| (x[x.len() - n..].to_vec(), false)).collect();
    }
    let Some(t) = x.windows(free.len()).position(|w| w == free) else { return Vec::new() };
    let after = &x[t + free.len()..];
    if !after.is_empty() {
        return if after.iter().all(|&l| is_k(l)) { vec![(after.to_vec(), false)] } else { Vec::new() };
    }
    let run = k_run_before(t);
    (0..=run).map(|n| (x[t - n..t].to_vec(), n > 0)).collect()
}

impl Blocked {
    /// The blocked plan for two operands, or `None` when the einsum does not fit the scheme
    /// (a repeated label, a broadcast or single-operand label, blocks that are not row-major
    /// suffixes, more than one contracted axis outside the blocks, or a block of more than
    /// [`MAX_BLOCK_OUTPUTS`] outputs).
    pub(crate) fn new(operands: &[Vec<u8>], output: &[u8], size: &dyn Fn(u8) -> usize) -> Option<Blocked> {
        let [la, lb] = operands else { return None };
        let distinct = |l: &[u8]| (1..l.len()).all(|i| !l[..i].contains(&l[i]));
        if !distinct(la) || !distinct(lb) || !distinct(output) {
            return None;
        }
        // Size-1 labels move no offsets; blocks are judged on the others.
        let keep = |l: &[u8]| l.iter().copied().filter(|&x| size(x) > 1).collect::<Vec<u8>>();
        let (a, b, c) = (keep(la), keep(lb), keep(output));
        // Every label is in the output or in both operands, and every output label is in one.
        if a.iter().chain(&b).any(|l| !(c.contains(l) || a.contains(l) && b.contains(l)))
            || c.iter().any(|l| !a.contains(l) && !b.contains(l))
        {
            return None;
        }
        let dims = |l: &[u8]| l.iter().map(|&x| size(x)).collect::<Vec<usize>>();
        let (da, db, dc) = (dims(la), dims(lb), dims(output));
        let lens = [da.iter().product(), db.iter().product(), dc.iter().product()];
        let mut best: Option<(usize, Blocked)> = None;
        for swap in [false, true] {
            let (l, r) = if swap { (&b, &a) } else { (&a, &b) };
            let stride_l = |x: u8| if swap { label_stride(lb, &db, x) } else { label_stride(la, &da, x) };
            let stride_r = |x: u8| if swap { label_stride(la, &da, x) } else { label_stride(lb, &db, x) };
            let is_m = |x: &u8| l.contains(x) && !r.contains(x);
            let is_n = |x: &u8| r.contains(x) && !l.contains(x);
            let is_k = |x: u8| l.contains(&x) && r.contains(&x) && !c.contains(&x);
            let n_run = c.iter().rev().take_while(|x| is_n(x)).count();
            let m_run = c[..c.len() - n_run].iter().rev().take_while(|x| is_m(x)).count();
            for nn in 0..=n_run {
                for mm in 0..=(if nn == n_run { m_run } else { 0 }) {
                    let end = c.len();
                    let (bm, bn) = (&c[end - nn - mm..end - nn], &c[end - nn..]);
                    for (kl, l_kfirst) in k_options(l, bm, &is_k) {
                        for (kr, r_kfirst) in k_options(r, bn, &is_k) {
                            if kl != kr {
                                continue;
                            }
                            let prod = |ls: &[u8]| ls.iter().map(|&x| size(x)).product::<usize>();
                            let (m, n, k) = (prod(bm), prod(bn), prod(&kl));
                            if m * n > MAX_BLOCK_OUTPUTS {
                                continue;
                            }
                            // Outer axes with an output position, in output order.
                            let outer: Vec<Axis> = c
                                .iter()
                                .filter(|x| !bm.contains(x) && !bn.contains(x))
                                .map(|&x| Axis {
                                    size: size(x),
                                    a: stride_l(x),
                                    b: stride_r(x),
                                    c: label_stride(output, &dc, x),
                                })
                                .collect();
                            // Contracted labels outside the blocks: at most one axis once merged.
                            let mut red: Vec<(usize, usize, usize)> = l
                                .iter()
                                .filter(|&&x| is_k(x) && !kl.contains(&x))
                                .map(|&x| (size(x), stride_l(x), stride_r(x)))
                                .collect();
                            red.sort_by(|p, q| q.1.cmp(&p.1).then(q.2.cmp(&p.2)));
                            let mut merged: Vec<(usize, usize, usize)> = Vec::new();
                            for x in red {
                                match merged.last_mut() {
                                    Some(last) if last.1 == x.1 * x.0 && last.2 == x.2 * x.0 => {
                                        *last = (last.0 * x.0, x.1, x.2);
                                    }
                                    _ => merged.push(x),
                                }
                            }
                            let reduce = match merged[..] {
                                [] => Reduce { n: 1, l: 0, r: 0 },
                                // One output per block sums as a dot product; with an outer
                                // contracted axis that would change the general path's order.
                                [(n_red, l_red, r_red)] if m * n > 1 => Reduce { n: n_red, l: l_red, r: r_red },
                                _ => continue,
                            };
                            // Layouts coincide when a side has one row or one column; keep one.
                            let l_t = l_kfirst && m > 1 && k > 1;
                            let r_t = !r_kfirst && !kr.is_empty() && !bn.is_empty() && n > 1 && k > 1;
                            let walk = Walk::merged(&outer);
                            if walk.dims.len() > MAX_OUTER {
                                continue;
                            }
                            let score = m * n * k;
                            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                                let (driver, specialised) = pick(m, n, k, l_t, r_t, reduce, has_avx2());
                                let mut p = Blocked {
                                    swap,
                                    walk,
                                    flat: false,
                                    reduce,
                                    m,
                                    n,
                                    k,
                                    l_t,
                                    r_t,
                                    driver,
                                    specialised,
                                    lens: if swap { [lens[1], lens[0], lens[2]] } else { lens },
                                };
                                p.flat = p.is_flat();
                                best = Some((score, p));
                            }
                        }
                    }
                }
            }
        }
        best.map(|(_, p)| p)
    }

    fn is_flat(&self) -> bool {
        let (ml, mr, mc) = (self.m * self.k, self.k * self.n, self.m * self.n);
        self.walk.dims.len() == 1
            && self.reduce.n == 1
            && (self.walk.a[0] == 0 || self.walk.a[0] == ml)
            && (self.walk.b[0] == 0 || self.walk.b[0] == mr)
            && self.walk.c[0] == mc
    }

    /// Whether the kernel is specialised to the block shape. Otherwise it runs loops at sizes
    /// known only at run time, which only pay where the general path would copy blocks.
    pub(crate) fn specialised(&self) -> bool {
        self.specialised
    }

    /// Evaluates into `c` (every element is written). `a` and `b` are the einsum's operands in
    /// spec order.
    pub(crate) fn run(&self, a: &[f64], b: &[f64], c: &mut [f64]) {
        let (l, r) = if self.swap { (b, a) } else { (a, b) };
        assert!(
            l.len() == self.lens[0] && r.len() == self.lens[1] && c.len() == self.lens[2],
            "einsum blocked plan built for lengths {:?}, run on {}, {}, {}",
            self.lens,
            l.len(),
            r.len(),
            c.len()
        );
        (self.driver)(self, l, r, c);
    }

    /// Runs `kernel` on every output block. Blocks of the operands extend over the outer
    /// contracted axis.
    #[inline(always)]
    fn for_each_block<B: BlockKernel>(&self, l: &[f64], r: &[f64], c: &mut [f64], kernel: B) {
        let red = self.reduce;
        let (ml, mr, mc) = (self.m * self.k, self.k * self.n, self.m * self.n);
        let ext_l = (red.n - 1) * red.l + ml;
        let ext_r = (red.n - 1) * red.r + mr;
        if self.walk.dims.is_empty() {
            kernel.block(&l[..ext_l], &r[..ext_r], &mut c[..mc]);
            return;
        }
        if self.flat {
            // Four loops, so every one is a zip of chunk iterators (no index checks).
            match (self.walk.a[0] == 0, self.walk.b[0] == 0) {
                (false, false) => {
                    for ((cb, lb), rb) in c.chunks_exact_mut(mc).zip(l.chunks_exact(ml)).zip(r.chunks_exact(mr)) {
                        kernel.block_once(lb, rb, cb);
                    }
                }
                (true, false) => {
                    let lb = &l[..ml];
                    for (cb, rb) in c.chunks_exact_mut(mc).zip(r.chunks_exact(mr)) {
                        kernel.block_once(lb, rb, cb);
                    }
                }
                (false, true) => {
                    let rb = &r[..mr];
                    for (cb, lb) in c.chunks_exact_mut(mc).zip(l.chunks_exact(ml)) {
                        kernel.block_once(lb, rb, cb);
                    }
                }
                (true, true) => {
                    let (lb, rb) = (&l[..ml], &r[..mr]);
                    for cb in c.chunks_exact_mut(mc) {
                        kernel.block_once(lb, rb, cb);
                    }
                }
            }
            return;
        }
        // An iterator rather than `Walk::run`'s closure, which would not be inlined into the
        // AVX2 drivers.
        for (ol, or, oc) in Positions::new(&self.walk) {
            kernel.block(&l[ol..ol + ext_l], &r[or..or + ext_r], &mut c[oc..oc + mc]);
        }
    }
}

/// Whether the AVX2 versions of the drivers can run here (checked once per plan).
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The computation of one output block from the operands' blocks. A trait rather than a
/// closure so that `#[inline(always)]` carries the body into the AVX2 drivers.
trait BlockKernel: Copy {
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]);
    /// [`block`](Self::block) when there is no contracted axis outside the blocks.
    #[inline(always)]
    fn block_once(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        self.block(l, r, c)
    }
}

/// Defines a driver twice: `$name` for any CPU and `$avx2` compiled with AVX2 enabled (wider
/// vectors and more registers for the same operations in the same order, so the two give
/// identical results; FMA is deliberately not enabled).
macro_rules! versioned {
    ($name:ident, $avx2:ident, <$(const $c:ident: $t:ty),*>, |$p:ident| $kernel:expr) => {
        fn $name<$(const $c: $t),*>($p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
            $p.for_each_block(l, r, c, $kernel)
        }
        fn $avx2<$(const $c: $t),*>($p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn run<$(const $c: $t),*>($p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
                    $p.for_each_block(l, r, c, $kernel)
                }
                // SAFETY: `pick` hands out this driver only where `has_avx2()` holds.
                unsafe { run::<$($c),*>($p, l, r, c) }
            }
            #[cfg(not(target_arch = "x86_64"))]
            $p.for_each_block(l, r, c, $kernel)
        }
    };
}

versioned!(drive, drive_avx2, <const M: usize, const N: usize, const K: usize, const LT: bool, const RT: bool>,
    |p| Fixed::<M, N, K, LT, RT> { red: p.reduce });
versioned!(drive_any, drive_any_avx2, <>,
    |p| AnySize { m: p.m, n: p.n, k: p.k, l_t: p.l_t, r_t: p.r_t, red: p.reduce });
versioned!(drive_dot, drive_dot_avx2, <const K: usize>, |p| Dot::<K>);
versioned!(drive_dot_any, drive_dot_any_avx2, <>, |p| DotAny);

/// The hand-vectorised kernel of [`einsum_avx2::gradient_block`] (3×3 = 8×3ᵀ · 8×3).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct GradientAvx2;

#[cfg(target_arch = "x86_64")]
impl BlockKernel for GradientAvx2 {
    #[inline(always)]
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        // SAFETY: `pick` chooses this kernel only with AVX2 present and without an outer
        // contraction, so the blocks are exactly 24, 24 and 9 long.
        unsafe { einsum_avx2::gradient_block(l, r, c) }
    }
}

/// The hand-vectorised kernel of [`einsum_avx2::reverse_block`] (8×3 = Σ 8×3 · 3×3ᵀ).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct ReverseAvx2 {
    red: Reduce,
}

#[cfg(target_arch = "x86_64")]
impl BlockKernel for ReverseAvx2 {
    #[inline(always)]
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        // SAFETY: `pick` chooses this kernel only with AVX2 present; `for_each_block` passes
        // blocks extending over the outer contraction, the lengths `reverse_block` needs.
        unsafe { einsum_avx2::reverse_block(l, r, c, self.red.n, self.red.l, self.red.r) }
    }
    #[inline(always)]
    fn block_once(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        // SAFETY: as above, for one term.
        unsafe { einsum_avx2::reverse_block(l, r, c, 1, 0, 0) }
    }
}

#[cfg(target_arch = "x86_64")]
fn drive_gradient_avx2(p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
    #[target_feature(enable = "avx2")]
    fn run(p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
        p.for_each_block(l, r, c, GradientAvx2)
    }
    // SAFETY: `pick` hands out this driver only where `has_avx2()` holds.
    unsafe { run(p, l, r, c) }
}

#[cfg(target_arch = "x86_64")]
fn drive_reverse_avx2(p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
    #[target_feature(enable = "avx2")]
    fn run(p: &Blocked, l: &[f64], r: &[f64], c: &mut [f64]) {
        p.for_each_block(l, r, c, ReverseAvx2 { red: p.reduce })
    }
    // SAFETY: `pick` hands out this driver only where `has_avx2()` holds.
    unsafe { run(p, l, r, c) }
}

/// Most outer axes (a walk over more is not blocked).
const MAX_OUTER: usize = 16;

/// The offsets of every position of a walk (rank ≥ 1, no zero size), last axis fastest.
struct Positions<'w> {
    walk: &'w Walk,
    idx: [usize; MAX_OUTER],
    at: (usize, usize, usize),
    done: bool,
}

impl<'w> Positions<'w> {
    fn new(walk: &'w Walk) -> Self {
        debug_assert!(!walk.dims.is_empty() && walk.dims.len() <= MAX_OUTER && !walk.dims.contains(&0));
        Positions { walk, idx: [0; MAX_OUTER], at: (0, 0, 0), done: false }
    }
}

impl Iterator for Positions<'_> {
    type Item = (usize, usize, usize);
    #[inline(always)]
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let here = self.at;
        let w = self.walk;
        let mut ax = w.dims.len();
        loop {
            if ax == 0 {
                self.done = true;
                break;
            }
            ax -= 1;
            self.idx[ax] += 1;
            self.at.0 += w.a[ax];
            self.at.1 += w.b[ax];
            self.at.2 += w.c[ax];
            if self.idx[ax] < w.dims[ax] {
                break;
            }
            self.at.0 -= w.a[ax] * w.dims[ax];
            self.at.1 -= w.b[ax] * w.dims[ax];
            self.at.2 -= w.c[ax] * w.dims[ax];
            self.idx[ax] = 0;
        }
        Some(here)
    }
}

/// The driver for a block shape: specialised loops for the shapes batched 3×3 algebra and
/// hexahedral elements produce, general loops otherwise; AVX2 versions where the CPU has it.
/// Also says whether the driver is specialised.
fn pick(m: usize, n: usize, k: usize, l_t: bool, r_t: bool, reduce: Reduce, avx2: bool) -> (Driver, bool) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        match (m, n, k, l_t, r_t) {
            (3, 3, 8, true, false) if reduce.n == 1 => return (drive_gradient_avx2, true),
            (8, 3, 3, false, true) => return (drive_reverse_avx2, true),
            _ => {}
        }
    }
    macro_rules! either {
        ($portable:expr, $avx2:expr) => {
            if avx2 { $avx2 } else { $portable }
        };
    }
    if m == 1 && n == 1 && k > 1 {
        return match k {
            3 => (either!(drive_dot::<3>, drive_dot_avx2::<3>), true),
            4 => (either!(drive_dot::<4>, drive_dot_avx2::<4>), true),
            6 => (either!(drive_dot::<6>, drive_dot_avx2::<6>), true),
            8 => (either!(drive_dot::<8>, drive_dot_avx2::<8>), true),
            9 => (either!(drive_dot::<9>, drive_dot_avx2::<9>), true),
            _ => (either!(drive_dot_any, drive_dot_any_avx2), false),
        };
    }
    macro_rules! specialised {
        ($(($m:literal, $n:literal, $k:literal, $lt:literal, $rt:literal)),* $(,)?) => {
            match (m, n, k, l_t, r_t) {
                $(($m, $n, $k, $lt, $rt) => {
                    return (either!(drive::<$m, $n, $k, $lt, $rt>, drive_avx2::<$m, $n, $k, $lt, $rt>), true)
                })*
                _ => {}
            }
        };
    }
    specialised!(
        // Elementwise products and scalings of 3-vectors and 3×3 blocks.
        (1, 1, 1, false, false),
        (1, 3, 1, false, false),
        (3, 1, 1, false, false),
        (1, 9, 1, false, false),
        (9, 1, 1, false, false),
        // Q1 hexahedra: F = Σ_a u_a ⊗ ∇N_a (8 nodes) and its reverse.
        (3, 3, 8, true, false),
        (8, 3, 3, false, true),
        (3, 8, 3, false, true),
        // Batched 3×3 products in every storage order.
        (3, 3, 3, false, false),
        (3, 3, 3, true, false),
        (3, 3, 3, false, true),
        (3, 3, 3, true, true),
    );
    (either!(drive_any, drive_any_avx2), false)
}

/// One block at sizes fixed at compile time: `acc[mi][ni] = Σ_t Σ_kk L_t[mi, kk] · R_t[kk, ni]`
/// in that order, from +0.0.
#[derive(Clone, Copy)]
struct Fixed<const M: usize, const N: usize, const K: usize, const LT: bool, const RT: bool> {
    red: Reduce,
}

impl<const M: usize, const N: usize, const K: usize, const LT: bool, const RT: bool> BlockKernel
    for Fixed<M, N, K, LT, RT>
{
    #[inline(always)]
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        let red = self.red;
        let mut acc = [[0.0f64; N]; M];
        for t in 0..red.n {
            Self::accumulate(&mut acc, &l[t * red.l..], &r[t * red.r..]);
        }
        Self::store(&acc, c);
    }
    #[inline(always)]
    fn block_once(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        let mut acc = [[0.0f64; N]; M];
        Self::accumulate(&mut acc, l, r);
        Self::store(&acc, c);
    }
}

impl<const M: usize, const N: usize, const K: usize, const LT: bool, const RT: bool> Fixed<M, N, K, LT, RT> {
    #[inline(always)]
    fn accumulate(acc: &mut [[f64; N]; M], l: &[f64], r: &[f64]) {
        let (lb, rb) = (&l[..M * K], &r[..K * N]);
        for kk in 0..K {
            for (mi, row) in acc.iter_mut().enumerate() {
                let av = if LT { lb[kk * M + mi] } else { lb[mi * K + kk] };
                for (ni, s) in row.iter_mut().enumerate() {
                    let bv = if RT { rb[ni * K + kk] } else { rb[kk * N + ni] };
                    *s += av * bv;
                }
            }
        }
    }
    #[inline(always)]
    fn store(acc: &[[f64; N]; M], c: &mut [f64]) {
        for (crow, row) in c[..M * N].chunks_exact_mut(N).zip(acc) {
            crow.copy_from_slice(row);
        }
    }
}

/// [`Fixed`] at sizes known only at run time.
#[derive(Clone, Copy)]
struct AnySize {
    m: usize,
    n: usize,
    k: usize,
    l_t: bool,
    r_t: bool,
    red: Reduce,
}

impl BlockKernel for AnySize {
    #[inline(always)]
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        let AnySize { m, n, k, l_t, r_t, red } = self;
        let mut acc = [0.0f64; MAX_BLOCK_OUTPUTS];
        let acc = &mut acc[..m * n];
        for t in 0..red.n {
            let lb = &l[t * red.l..t * red.l + m * k];
            let rb = &r[t * red.r..t * red.r + k * n];
            for kk in 0..k {
                for (mi, row) in acc.chunks_exact_mut(n).enumerate() {
                    let av = if l_t { lb[kk * m + mi] } else { lb[mi * k + kk] };
                    for (ni, s) in row.iter_mut().enumerate() {
                        let bv = if r_t { rb[ni * k + kk] } else { rb[kk * n + ni] };
                        *s += av * bv;
                    }
                }
            }
        }
        c[..m * n].copy_from_slice(acc);
    }
}

/// A one-element block of a fixed-length contraction: the general path's dot product.
#[derive(Clone, Copy)]
struct Dot<const K: usize>;

impl<const K: usize> BlockKernel for Dot<K> {
    #[inline(always)]
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        c[0] = dot_product(&l[..K], &r[..K]);
    }
}

/// [`Dot`] at a length known only at run time.
#[derive(Clone, Copy)]
struct DotAny;

impl BlockKernel for DotAny {
    #[inline(always)]
    fn block(self, l: &[f64], r: &[f64], c: &mut [f64]) {
        c[0] = dot_product(l, r);
    }
}
#[cfg(test)]
mod tests {
    use super::super::einsum_kernel::Plan;
    use super::*;
    use anguilla_graph::testing::random_values;
    use proptest::prelude::*;

    /// Label sizes of a spec from the operand shapes.
    fn sizes_of(operands: &[Vec<u8>], shapes: &[&[usize]]) -> Vec<(u8, usize)> {
        let mut sizes = Vec::new();
        for (labels, shape) in operands.iter().zip(shapes) {
            for (&l, &d) in labels.iter().zip(*shape) {
                if !sizes.iter().any(|p: &(u8, usize)| p.0 == l) {
                    sizes.push((l, d));
                }
            }
        }
        sizes
    }

    fn parse(spec: &str) -> (Vec<Vec<u8>>, Vec<u8>) {
        let (lhs, out) = spec.split_once("->").unwrap();
        (lhs.split(',').map(|s| s.as_bytes().to_vec()).collect(), out.as_bytes().to_vec())
    }

    /// Sums each output one product at a time from +0.0, over the contracted labels in their
    /// row-major order in the first operand: the order the blocked path promises.
    fn sequential(operands: &[Vec<u8>], output: &[u8], sizes: &[(u8, usize)], a: &[f64], b: &[f64]) -> Vec<f64> {
        let size = |l: u8| sizes.iter().find(|p| p.0 == l).unwrap().1;
        // (Contracted labels of the second operand alone have size 1 and only pad the list.)
        let mut contracted: Vec<u8> = operands[0].iter().copied().filter(|l| !output.contains(l)).collect();
        contracted.extend(operands[1].iter().filter(|l| !output.contains(l) && !operands[0].contains(l)));
        let offset = |labels: &[u8], at: &dyn Fn(u8) -> usize| labels.iter().fold(0, |o, &l| o * size(l) + at(l));
        let n_out: usize = output.iter().map(|&l| size(l)).product();
        let n_k: usize = contracted.iter().map(|&l| size(l)).product();
        let digits = |mut t: usize, labels: &[u8]| {
            let mut d = vec![0; labels.len()];
            for i in (0..labels.len()).rev() {
                d[i] = t % size(labels[i]);
                t /= size(labels[i]);
            }
            d
        };
        let mut c = vec![0.0; n_out];
        for (o, cv) in c.iter_mut().enumerate() {
            let od = digits(o, output);
            let mut acc = 0.0;
            for t in 0..n_k {
                let kd = digits(t, &contracted);
                let at = |l: u8| match output.iter().position(|&x| x == l) {
                    Some(i) => od[i],
                    None => kd[contracted.iter().position(|&x| x == l).unwrap()],
                };
                acc += a[offset(&operands[0], &at)] * b[offset(&operands[1], &at)];
            }
            *cv = acc;
        }
        c
    }

    fn bits(x: &[f64]) -> Vec<u64> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    /// Cases the blocked path takes, with the block shape it should choose (m, n, k, outer
    /// contracted count).
    type Case = (&'static str, &'static [&'static [usize]], [usize; 4]);
    const BLOCKED: &[Case] = &[
        // B1: the F contraction, its reverse, I₁ and its reverse, the energy sum.
        ("eai,eqaj->eqij", &[&[5, 8, 3], &[5, 8, 8, 3]], [3, 3, 8, 1]),
        ("eqij,eqaj->eai", &[&[5, 8, 3, 3], &[5, 8, 8, 3]], [8, 3, 3, 8]),
        ("eqij,eqij->eq", &[&[5, 8, 3, 3], &[5, 8, 3, 3]], [1, 1, 9, 1]),
        ("eq,eqij->eqij", &[&[5, 8], &[5, 8, 3, 3]], [1, 9, 1, 1]),
        ("eqij,eq->eqij", &[&[5, 8, 3, 3], &[5, 8]], [9, 1, 1, 1]),
        ("eq,eq->", &[&[5, 8], &[5, 8]], [1, 1, 40, 1]),
        // Its forward derivative (u̇ in place of u) and the cotangent of the shape gradients.
        ("eqij,eai->eqaj", &[&[5, 8, 3, 3], &[5, 8, 3]], [8, 3, 3, 1]),
        // Batched 3×3 products in each storage order (inv3's rules).
        ("pij,pjk->pik", &[&[7, 3, 3], &[7, 3, 3]], [3, 3, 3, 1]),
        ("pij,pik->pjk", &[&[7, 3, 3], &[7, 3, 3]], [3, 3, 3, 1]),
        ("pjk,plk->pjl", &[&[7, 3, 3], &[7, 3, 3]], [3, 3, 3, 1]),
        ("pji,pkj->pik", &[&[7, 3, 3], &[7, 3, 3]], [3, 3, 3, 1]),
        // Elementwise, scalar and broadcast products.
        ("ij,ij->ij", &[&[4, 5], &[4, 5]], [1, 1, 1, 1]),
        ("i,->i", &[&[6], &[]], [6, 1, 1, 1]),
        ("e,eij->eij", &[&[4], &[4, 3, 3]], [1, 9, 1, 1]),
        ("eij,ij->eij", &[&[4, 2, 3], &[2, 3]], [1, 1, 1, 1]),
        ("ia,ib->iab", &[&[4, 2], &[4, 3]], [2, 3, 1, 1]),
        ("ij,jk->ijk", &[&[2, 3], &[3, 4]], [1, 4, 1, 1]),
        // A transposed output block (both operand blocks transposed too).
        ("eia,eqaj->eqji", &[&[2, 3, 4], &[2, 2, 4, 3]], [3, 3, 4, 1]),
        // Sizes without a specialised kernel, size-1 labels, an outer contraction.
        ("bij,bjk->bik", &[&[2, 5, 4], &[2, 4, 6]], [5, 6, 4, 1]),
        ("xeai,eqaj->eqij", &[&[1, 3, 4, 2], &[3, 2, 4, 2]], [2, 2, 4, 1]),
        ("qeij,qej->ei", &[&[4, 3, 2, 5], &[4, 3, 5]], [2, 1, 5, 4]),
        ("eqij,eqj->ei", &[&[3, 4, 2, 5], &[3, 4, 5]], [2, 1, 5, 4]),
        // One block with an outer contraction and no walk (a single element).
        ("qij,qaj->ai", &[&[4, 3, 3], &[4, 8, 3]], [8, 3, 3, 4]),
        ("eqij,eqaj->eai", &[&[1, 2, 3, 3], &[1, 2, 8, 3]], [8, 3, 3, 2]),
        ("qij,qj->i", &[&[4, 3, 5], &[4, 5]], [3, 1, 5, 4]),
    ];

    fn inputs(shapes: &[&[usize]], seed: u64) -> (Vec<f64>, Vec<f64>) {
        let n = |s: &[usize]| s.iter().product::<usize>();
        let mut a = random_values(n(shapes[0]), seed);
        let b = random_values(n(shapes[1]), seed + 1);
        // Signed zeros and exact cancellations exercise the +0.0 start of every sum.
        if let Some(first) = a.first_mut() {
            *first = -0.0;
        }
        (a, b)
    }

    #[test]
    fn blocked_plans_choose_the_expected_blocks() {
        for &(spec, shapes, [m, n, k, red]) in BLOCKED {
            let (operands, output) = parse(spec);
            let sizes = sizes_of(&operands, shapes);
            let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(1, |p| p.1);
            let p = Blocked::new(&operands, &output, &size).unwrap_or_else(|| panic!("{spec}: not blocked"));
            assert_eq!([p.m, p.n, p.k, p.reduce.n], [m, n, k, red], "{spec}");
            if p.specialised() {
                assert!(
                    Plan::new(&operands, &output, size).is_blocked(),
                    "{spec}: the plan should take the blocked path"
                );
            }
        }
        // Every batched einsum of the B1 gradient runs a specialised kernel (its final sum is
        // one long dot, which the general path hands to faer).
        for &(spec, shapes, _) in &BLOCKED[..5] {
            let (operands, output) = parse(spec);
            let sizes = sizes_of(&operands, shapes);
            let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(1, |p| p.1);
            assert!(Blocked::new(&operands, &output, &size).unwrap().specialised(), "{spec}");
        }
    }

    #[test]
    fn blocked_path_is_bitwise_the_sequential_sum_or_the_general_dot() {
        for (t, &(spec, shapes, [m, n, _, _])) in BLOCKED.iter().enumerate() {
            let (operands, output) = parse(spec);
            let sizes = sizes_of(&operands, shapes);
            let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(1, |p| p.1);
            let (a, b) = inputs(shapes, 10 * t as u64);
            let n_out: usize = output.iter().map(|&l| size(l)).product();
            let run = |plan: &Plan, a: &[f64], b: &[f64]| {
                let mut c = vec![f64::NAN; n_out];
                let mut scratch = vec![f64::NAN; plan.scratch_len()];
                plan.run(a, b, &mut c, &mut scratch);
                c
            };
            let general = Plan::general(&operands, &output, size);
            let mut got = vec![f64::NAN; n_out];
            Blocked::new(&operands, &output, &size).unwrap().run(&a, &b, &mut got);
            let want = if m * n == 1 { run(&general, &a, &b) } else { sequential(&operands, &output, &sizes, &a, &b) };
            assert_eq!(bits(&got), bits(&want), "{spec}");
            // Against the general path (whatever its order): within the rounding bound of two
            // summation orders, K·ε·Σ|products|.
            let k_total: usize = operands[0].iter().filter(|l| !output.contains(l)).map(|&l| size(l)).product();
            let abs = |x: &[f64]| x.iter().map(|v| v.abs()).collect::<Vec<_>>();
            let bound = run(&general, &abs(&a), &abs(&b));
            for ((g, w), s) in got.iter().zip(run(&general, &a, &b)).zip(bound) {
                assert!((g - w).abs() <= k_total as f64 * f64::EPSILON * s, "{spec}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn avx2_and_portable_drivers_agree_bitwise() {
        for (t, &(spec, shapes, _)) in BLOCKED.iter().enumerate() {
            let (operands, output) = parse(spec);
            let sizes = sizes_of(&operands, shapes);
            let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(1, |p| p.1);
            let (a, b) = inputs(shapes, 7 + t as u64);
            let p = Blocked::new(&operands, &output, &size).unwrap();
            let mut portable = p.clone();
            portable.driver = pick(p.m, p.n, p.k, p.l_t, p.r_t, p.reduce, false).0;
            let n_out: usize = output.iter().map(|&l| size(l)).product();
            let (mut x, mut y) = (vec![f64::NAN; n_out], vec![f64::NAN; n_out]);
            p.run(&a, &b, &mut x);
            portable.run(&a, &b, &mut y);
            assert_eq!(bits(&x), bits(&y), "{spec}");
        }
    }

    #[test]
    fn specialised_shapes_pass_check_op() {
        use super::super::Einsum;
        use anguilla_graph::testing::{Tol, check_op};
        use anguilla_graph::{Array, Shape};
        for (t, (spec, shapes)) in [
            ("eai,eqaj->eqij", &[&[1, 8, 3][..], &[1, 2, 8, 3]][..]),
            ("eqij,eqaj->eai", &[&[1, 2, 3, 3], &[1, 2, 8, 3]]),
            ("eqij,eqij->eq", &[&[2, 2, 3, 3], &[2, 2, 3, 3]]),
            ("eq,eqij->eqij", &[&[2, 2], &[2, 2, 3, 3]]),
            ("eqij,eq->eqij", &[&[2, 2, 3, 3], &[2, 2]]),
            ("pij,pjk->pik", &[&[2, 3, 3], &[2, 3, 3]]),
            ("pji,pkj->pik", &[&[2, 3, 3], &[2, 3, 3]]),
        ]
        .into_iter()
        .enumerate()
        {
            let shapes: Vec<Shape> = shapes.iter().map(|s| Shape::from(*s)).collect();
            let e = Einsum::new(spec, &shapes).unwrap();
            let inputs: Vec<Array> = shapes
                .iter()
                .enumerate()
                .map(|(k, s)| Array::new(s.clone(), random_values(s.size(), 40 + 2 * t as u64 + k as u64)))
                .collect();
            check_op(e, &inputs, Tol::default()).unwrap_or_else(|m| panic!("{spec}: {m}"));
        }
    }

    /// A random two-operand einsum over six labels of sizes 1 to 3 (distinct labels per
    /// operand; the output keeps some of them, in random order).
    fn random_case() -> impl Strategy<Value = (String, Vec<Vec<usize>>, u64)> {
        (
            prop::collection::vec(1usize..4, 6),
            Just((0..6).collect::<Vec<usize>>()).prop_shuffle(),
            Just((0..6).collect::<Vec<usize>>()).prop_shuffle(),
            0usize..5,
            0usize..5,
            prop::collection::vec(any::<bool>(), 6),
            Just((0..6).collect::<Vec<usize>>()).prop_shuffle(),
            any::<u64>(),
        )
            .prop_map(|(sizes, pa, pb, na, nb, keep, po, seed)| {
                let name = |i: usize| (b'a' + i as u8) as char;
                let (la, lb) = (&pa[..na.max(1)], &pb[..nb.max(1)]);
                let out: Vec<usize> =
                    po.iter().copied().filter(|&l| keep[l] && (la.contains(&l) || lb.contains(&l))).collect();
                let spec = format!(
                    "{},{}->{}",
                    la.iter().map(|&i| name(i)).collect::<String>(),
                    lb.iter().map(|&i| name(i)).collect::<String>(),
                    out.iter().map(|&i| name(i)).collect::<String>()
                );
                let shapes = vec![la.iter().map(|&i| sizes[i]).collect(), lb.iter().map(|&i| sizes[i]).collect()];
                (spec, shapes, seed)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]
        #[test]
        fn random_blocked_plans_are_bitwise_the_promised_order((spec, shapes, seed) in random_case()) {
            let (operands, output) = parse(&spec);
            let refs: Vec<&[usize]> = shapes.iter().map(|s| &s[..]).collect();
            let sizes = sizes_of(&operands, &refs);
            let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(1, |p| p.1);
            if let Some(p) = Blocked::new(&operands, &output, &size) {
                let (a, b) = inputs(&refs, seed % 1000);
                let n_out: usize = output.iter().map(|&l| size(l)).product();
                let mut got = vec![f64::NAN; n_out];
                p.run(&a, &b, &mut got);
                let want = if p.m * p.n == 1 {
                    let general = Plan::general(&operands, &output, size);
                    let mut c = vec![f64::NAN; n_out];
                    general.run(&a, &b, &mut c, &mut vec![0.0; general.scratch_len()]);
                    c
                } else {
                    sequential(&operands, &output, &sizes, &a, &b)
                };
                prop_assert_eq!(bits(&got), bits(&want), "{}", spec);
            }
        }
    }

    #[test]
    fn layouts_outside_the_scheme_use_the_general_path() {
        for (spec, shapes) in [
            ("ii,ij->j", &[&[3, 3][..], &[3, 2]][..]),              // a repeated label
            ("ij,k->i", &[&[2, 3], &[4]]),                          // a label of one operand summed
            ("pqeij,qpej->ei", &[&[2, 3, 4, 2, 5], &[3, 2, 4, 5]]), // two outer contractions
            ("pqej,pqej->e", &[&[2, 3, 4, 5], &[2, 3, 4, 5]]),      // a dot split around a batch label
        ] {
            let (operands, output) = parse(spec);
            let sizes = sizes_of(&operands, shapes);
            let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(1, |p| p.1);
            assert!(!Plan::new(&operands, &output, size).is_blocked(), "{spec}");
        }
    }
}
