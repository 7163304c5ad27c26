//! The numeric kernels of the constant-strength quadrilateral source and doublet panels
//! (Katz & Plotkin §10.4 / VSAERO form, planar-panel approximation), with hand-derived
//! forward (tangent) and reverse (adjoint) rules.
//!
//! The work splits in two stages so that the reverse rule costs a small multiple of the
//! primal: [`Frame::new`] computes a panel's centre, frame and projected edges once per panel;
//! [`pair`] evaluates one (field point, panel) pair from it. The reverse rule of a pair
//! ([`pair_vjp`]) accumulates cotangents of the frame quantities ([`FrameBar`]) over all field
//! points, and [`Frame::vjp`] then sends them to the corners once per panel.
//!
//! Corners are in *kernel order*: counter-clockwise seen from the side the normal points to,
//! so that `n = (R3 − R1) × (R4 − R2)/‖…‖` (outward on a body surface).
//!
//! Per edge `k → k+1` with `a_k = P − R_k`, `A_k = ‖a_k‖`, `AL_k, AM_k` its projections on
//! `l̂, m̂`, `PN = (P − R_c)·n̂`, `S_k, SL_k, SM_k` the edge length and projections:
//! `A1 = AM_k·SL_k − AL_k·SM_k`, `PA = PN²·SL_k + A1·AM_k`, `PB = PN²·SL_k + A1·AM_{k+1}`,
//! `RNUM = SM_k·PN·(A_{k+1}·PA − A_k·PB)`, `DNOM = PA·PB + PN²·A_k·A_{k+1}·SM_k²`,
//! `T_k = atan2(RNUM, DNOM)`, `G_k = ln((A_k + A_{k+1} + S_k)/(A_k + A_{k+1} − S_k))`, and
//! - doublet potential of unit μ: `−(1/4π)·Σ T_k`,
//! - source potential of unit σ: `−(1/4π)·Σ (A1·G_k/S_k − PN·T_k)`.
//!
//! Robustness: an edge shorter than `1e-12` of the panel's longest edge (the collapsed edge of
//! a triangular panel) contributes nothing; a field point within `1e-12` panel sizes of the
//! panel's plane is taken on its inner side (`PN = −0`, the limit from behind the normal, which
//! gives the Dirichlet self-influence `+½`); on an edge line (`A1 = 0` with the point between
//! the corners) the logarithm's term is its limit 0, and `atan2(0, 0)` is 0. No input that is
//! finite gives a NaN.

use std::f64::consts::PI;

pub(crate) type V3 = [f64; 3];

const INV_4PI: f64 = 0.25 / PI;
/// Edges shorter than this fraction of the panel's longest edge are collapsed.
const COLLAPSED_EDGE: f64 = 1e-12;
/// Field points closer than this fraction of the panel size to its plane are on the plane.
const ON_PLANE: f64 = 1e-12;

#[inline]
pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub(crate) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub(crate) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
fn axpy(y: &mut V3, s: f64, x: V3) {
    y[0] += s * x[0];
    y[1] += s * x[1];
    y[2] += s * x[2];
}
/// The part of `x` perpendicular to the unit vector `u`, divided by `len`: the tangent (or
/// cotangent) of `v/‖v‖` for `u = v/‖v‖`, `len = ‖v‖`.
#[inline]
fn unit_tangent(x: V3, u: V3, len: f64) -> V3 {
    let p = dot(x, u);
    [(x[0] - p * u[0]) / len, (x[1] - p * u[1]) / len, (x[2] - p * u[2]) / len]
}

/// Per-panel quantities of the planar approximation.
#[derive(Clone, Debug)]
pub(crate) struct Frame {
    pub r: [V3; 4],
    pub rc: V3,
    pub l: V3,
    pub m: V3,
    pub n: V3,
    /// Edge vectors `R_{k+1} − R_k`.
    pub e: [V3; 4],
    pub s: [f64; 4],
    pub sl: [f64; 4],
    pub sm: [f64; 4],
    /// Whether edge k is live (not collapsed).
    pub live: [bool; 4],
    /// `‖(R3 − R1) × (R4 − R2)‖ = 2·area`.
    c_norm: f64,
    /// `‖R3 − R1 + R4 − R2‖`.
    v_norm: f64,
    /// Longest edge (m), the panel size for the on-plane test.
    pub size: f64,
}

/// Tangents of the frame quantities.
#[derive(Clone, Debug, Default)]
pub(crate) struct FrameDot {
    pub r: [V3; 4],
    pub rc: V3,
    pub l: V3,
    pub m: V3,
    pub n: V3,
    pub s: [f64; 4],
    pub sl: [f64; 4],
    pub sm: [f64; 4],
}

/// Cotangents of the frame quantities, accumulated over field points.
pub(crate) type FrameBar = FrameDot;

impl Frame {
    /// The frame of the panel with corners `r` (kernel order). A panel with a zero normal or
    /// zero diagonal sum gets the frame of its nearest valid limit only through the guards:
    /// callers validate areas first ([`crate::fluid::surface`]).
    pub fn new(r: [V3; 4]) -> Frame {
        let rc = scale(add(add(r[0], r[1]), add(r[2], r[3])), 0.25);
        let d1 = sub(r[2], r[0]);
        let d2 = sub(r[3], r[1]);
        let c = cross(d1, d2);
        let c_norm = norm(c);
        let n = if c_norm > 0.0 { scale(c, 1.0 / c_norm) } else { [0.0, 0.0, 1.0] };
        let v = add(d1, d2);
        let v_norm = norm(v);
        let m = if v_norm > 0.0 { scale(v, 1.0 / v_norm) } else { [1.0, 0.0, 0.0] };
        let l = cross(m, n);
        let e = [sub(r[1], r[0]), sub(r[2], r[1]), sub(r[3], r[2]), sub(r[0], r[3])];
        let s = e.map(norm);
        let size = s.iter().fold(0.0f64, |a, &b| a.max(b));
        let live = s.map(|sk| sk > COLLAPSED_EDGE * size);
        let sl = e.map(|ek| dot(ek, l));
        let sm = e.map(|ek| dot(ek, m));
        Frame { r, rc, l, m, n, e, s, sl, sm, live, c_norm, v_norm, size }
    }

    /// Twice the panel area, `‖(R3 − R1) × (R4 − R2)‖`.
    #[cfg(test)]
    pub fn twice_area(&self) -> f64 {
        self.c_norm
    }

    /// Tangents of the frame for corner tangents `r_dot`.
    pub fn jvp(&self, r_dot: [V3; 4]) -> FrameDot {
        let rc = scale(add(add(r_dot[0], r_dot[1]), add(r_dot[2], r_dot[3])), 0.25);
        let d1 = sub(self.r[2], self.r[0]);
        let d2 = sub(self.r[3], self.r[1]);
        let d1_dot = sub(r_dot[2], r_dot[0]);
        let d2_dot = sub(r_dot[3], r_dot[1]);
        let c_dot = add(cross(d1_dot, d2), cross(d1, d2_dot));
        let n = if self.c_norm > 0.0 { unit_tangent(c_dot, self.n, self.c_norm) } else { [0.0; 3] };
        let v_dot = add(d1_dot, d2_dot);
        let m = if self.v_norm > 0.0 { unit_tangent(v_dot, self.m, self.v_norm) } else { [0.0; 3] };
        let l = add(cross(m, self.n), cross(self.m, n));
        let mut out = FrameDot { r: r_dot, rc, l, m, n, ..Default::default() };
        for k in 0..4 {
            let e_dot = sub(r_dot[(k + 1) % 4], r_dot[k]);
            let ek = self.e[k];
            out.s[k] = if self.s[k] > 0.0 { dot(ek, e_dot) / self.s[k] } else { 0.0 };
            out.sl[k] = dot(e_dot, self.l) + dot(ek, l);
            out.sm[k] = dot(e_dot, self.m) + dot(ek, m);
        }
        out
    }

    /// Corner cotangents from the cotangents of the frame quantities (`bar.r` included).
    pub fn vjp(&self, bar: &FrameBar) -> [V3; 4] {
        let mut r_bar = bar.r;
        let mut l_bar = bar.l;
        let mut m_bar = bar.m;
        let mut n_bar = bar.n;
        for k in 0..4 {
            let ek = self.e[k];
            let mut e_bar = [0.0; 3];
            axpy(&mut e_bar, bar.sl[k], self.l);
            axpy(&mut e_bar, bar.sm[k], self.m);
            if self.s[k] > 0.0 {
                axpy(&mut e_bar, bar.s[k] / self.s[k], ek);
            }
            axpy(&mut l_bar, bar.sl[k], ek);
            axpy(&mut m_bar, bar.sm[k], ek);
            let k1 = (k + 1) % 4;
            r_bar[k1] = add(r_bar[k1], e_bar);
            r_bar[k] = sub(r_bar[k], e_bar);
        }
        // l = m × n.
        m_bar = add(m_bar, cross(self.n, l_bar));
        n_bar = add(n_bar, cross(l_bar, self.m));
        let v_bar = if self.v_norm > 0.0 { unit_tangent(m_bar, self.m, self.v_norm) } else { [0.0; 3] };
        let c_bar = if self.c_norm > 0.0 { unit_tangent(n_bar, self.n, self.c_norm) } else { [0.0; 3] };
        let d1 = sub(self.r[2], self.r[0]);
        let d2 = sub(self.r[3], self.r[1]);
        let d1_bar = add(cross(d2, c_bar), v_bar);
        let d2_bar = add(cross(c_bar, d1), v_bar);
        r_bar[2] = add(r_bar[2], d1_bar);
        r_bar[0] = sub(r_bar[0], d1_bar);
        r_bar[3] = add(r_bar[3], d2_bar);
        r_bar[1] = sub(r_bar[1], d2_bar);
        let rc4 = scale(bar.rc, 0.25);
        for rb in &mut r_bar {
            *rb = add(*rb, rc4);
        }
        r_bar
    }
}

/// Per-pair intermediates shared by the primal and the derivative rules.
///
/// For a point on the panel's plane the edge terms reduce to a crossing count along the
/// in-plane line through the point in the `l̂` direction, which is degenerate when that line
/// passes through a corner (the apex of a symmetric triangle does, from its centroid). Such
/// points use the frame turned by 90° about `n̂`, `(l̂', m̂') = (m̂, −l̂)`, when its line keeps
/// farther from the corners: the sum over edges is the same for any in-plane frame.
struct PairGeometry {
    a: [V3; 4],
    a_len: [f64; 4],
    al: [f64; 4],
    am: [f64; 4],
    sl: [f64; 4],
    sm: [f64; 4],
    pn: f64,
    /// `P − R_c`.
    pc: V3,
    /// Whether the turned frame is used.
    turned: bool,
}

#[inline]
fn pair_geometry(p: V3, f: &Frame) -> PairGeometry {
    let a = f.r.map(|rk| sub(p, rk));
    let pc = sub(p, f.rc);
    let mut pn = dot(pc, f.n);
    let al = a.map(|ak| dot(ak, f.l));
    let am = a.map(|ak| dot(ak, f.m));
    let mut turned = false;
    if pn.abs() <= ON_PLANE * f.size {
        pn = -0.0;
        let min_abs = |x: &[f64; 4]| x.iter().fold(f64::INFINITY, |acc, v| acc.min(v.abs()));
        turned = min_abs(&al) > min_abs(&am);
    }
    let (al, am, sl, sm) = if turned { (am, al.map(|v| -v), f.sm, f.sl.map(|v| -v)) } else { (al, am, f.sl, f.sm) };
    PairGeometry { a_len: a.map(norm), al, am, sl, sm, a, pn, pc, turned }
}

/// One edge's intermediates.
struct Edge {
    a1: f64,
    pa: f64,
    pb: f64,
    w: f64,
    rn: f64,
    dn: f64,
    t: f64,
    /// `ln(...)` or 0 where the point is on the edge segment.
    gl: f64,
    gl_live: bool,
    u: f64,
}

/// One edge's intermediates; the logarithm of the source term only when `logarithm`.
#[inline]
fn edge(g: &PairGeometry, f: &Frame, k: usize, logarithm: bool) -> Edge {
    let k1 = (k + 1) % 4;
    let (sl, sm, s) = (g.sl[k], g.sm[k], f.s[k]);
    let pn = g.pn;
    let pn2 = pn * pn;
    let a1 = g.am[k] * sl - g.al[k] * sm;
    let pa = pn2 * sl + a1 * g.am[k];
    let pb = pn2 * sl + a1 * g.am[k1];
    let w = g.a_len[k1] * pa - g.a_len[k] * pb;
    let rn = sm * pn * w;
    let dn = pa * pb + pn2 * g.a_len[k] * g.a_len[k1] * sm * sm;
    let t = if rn == 0.0 && dn == 0.0 { 0.0 } else { rn.atan2(dn) };
    let u = g.a_len[k] + g.a_len[k1];
    let den = u - s;
    let gl_live = logarithm && den > 1e-14 * u;
    let gl = if gl_live { ((u + s) / den).ln() } else { 0.0 };
    Edge { a1, pa, pb, w, rn, dn, t, gl, gl_live, u }
}

/// `(doublet, source)` potentials at `p` of panel `f` with unit strengths.
#[inline]
pub(crate) fn pair(p: V3, f: &Frame) -> (f64, f64) {
    let g = pair_geometry(p, f);
    let (mut tsum, mut gsum) = (0.0, 0.0);
    for k in 0..4 {
        if !f.live[k] {
            continue;
        }
        let e = edge(&g, f, k, true);
        tsum += e.t;
        gsum += e.a1 * e.gl / f.s[k];
    }
    (-INV_4PI * tsum, -INV_4PI * (gsum - g.pn * tsum))
}

/// The doublet potential at `p` of panel `f` with unit strength (the first value of [`pair`],
/// without the source's logarithms).
#[inline]
pub(crate) fn doublet(p: V3, f: &Frame) -> f64 {
    let g = pair_geometry(p, f);
    let mut tsum = 0.0;
    for k in 0..4 {
        if f.live[k] {
            tsum += edge(&g, f, k, false).t;
        }
    }
    -INV_4PI * tsum
}

/// Tangents `(doublet_dot, source_dot)` of [`pair`] for the point tangent `p_dot` and the
/// frame tangent `fd`.
#[inline]
pub(crate) fn pair_jvp(p: V3, p_dot: V3, f: &Frame, fd: &FrameDot) -> (f64, f64) {
    pair_jvp_with(p, p_dot, f, fd, true)
}

/// The tangent of [`doublet`] (the first value of [`pair_jvp`]).
#[inline]
pub(crate) fn doublet_jvp(p: V3, p_dot: V3, f: &Frame, fd: &FrameDot) -> f64 {
    pair_jvp_with(p, p_dot, f, fd, false).0
}

/// [`pair_jvp`]; without `source` the second value is not the source's tangent.
#[inline]
fn pair_jvp_with(p: V3, p_dot: V3, f: &Frame, fd: &FrameDot, source: bool) -> (f64, f64) {
    let g = pair_geometry(p, f);
    let mut a_len_dot = [0.0; 4];
    let mut al_dot = [0.0; 4];
    let mut am_dot = [0.0; 4];
    for k in 0..4 {
        let a_dot = sub(p_dot, fd.r[k]);
        a_len_dot[k] = if g.a_len[k] > 0.0 { dot(g.a[k], a_dot) / g.a_len[k] } else { 0.0 };
        al_dot[k] = dot(a_dot, f.l) + dot(g.a[k], fd.l);
        am_dot[k] = dot(a_dot, f.m) + dot(g.a[k], fd.m);
    }
    let (mut fsl_dot, mut fsm_dot) = (fd.sl, fd.sm);
    if g.turned {
        (al_dot, am_dot) = (am_dot, al_dot.map(|v| -v));
        (fsl_dot, fsm_dot) = (fsm_dot, fsl_dot.map(|v| -v));
    }
    let pn_dot = dot(sub(p_dot, fd.rc), f.n) + dot(g.pc, fd.n);
    let pn = g.pn;
    let pn2 = pn * pn;
    let pn2_dot = 2.0 * pn * pn_dot;
    let (mut tsum, mut tsum_dot, mut gsum_dot) = (0.0, 0.0, 0.0);
    for k in 0..4 {
        if !f.live[k] {
            continue;
        }
        let k1 = (k + 1) % 4;
        let e = edge(&g, f, k, source);
        let (sl, sm, s) = (g.sl[k], g.sm[k], f.s[k]);
        let (sl_dot, sm_dot, s_dot) = (fsl_dot[k], fsm_dot[k], fd.s[k]);
        let a1_dot = am_dot[k] * sl + g.am[k] * sl_dot - al_dot[k] * sm - g.al[k] * sm_dot;
        let pa_dot = pn2_dot * sl + pn2 * sl_dot + a1_dot * g.am[k] + e.a1 * am_dot[k];
        let pb_dot = pn2_dot * sl + pn2 * sl_dot + a1_dot * g.am[k1] + e.a1 * am_dot[k1];
        let w_dot = a_len_dot[k1] * e.pa + g.a_len[k1] * pa_dot - a_len_dot[k] * e.pb - g.a_len[k] * pb_dot;
        let rn_dot = sm_dot * pn * e.w + sm * pn_dot * e.w + sm * pn * w_dot;
        let aa = g.a_len[k] * g.a_len[k1];
        let aa_dot = a_len_dot[k] * g.a_len[k1] + g.a_len[k] * a_len_dot[k1];
        let dn_dot = pa_dot * e.pb
            + e.pa * pb_dot
            + pn2_dot * aa * sm * sm
            + pn2 * aa_dot * sm * sm
            + pn2 * aa * 2.0 * sm * sm_dot;
        let q = e.rn * e.rn + e.dn * e.dn;
        let t_dot = if q > 0.0 { (e.dn * rn_dot - e.rn * dn_dot) / q } else { 0.0 };
        tsum += e.t;
        tsum_dot += t_dot;
        let mut gl_dot = 0.0;
        if e.gl_live {
            let u_dot = a_len_dot[k] + a_len_dot[k1];
            let d = e.u * e.u - s * s;
            gl_dot = (-2.0 * s * u_dot + 2.0 * e.u * s_dot) / d;
        }
        // A1·G/S.
        gsum_dot += (a1_dot * e.gl + e.a1 * gl_dot) / s - e.a1 * e.gl * s_dot / (s * s);
    }
    (-INV_4PI * tsum_dot, -INV_4PI * (gsum_dot - pn_dot * tsum - pn * tsum_dot))
}

/// Reverse rule of [`pair`]: adds `d_bar·∂doublet + s_bar·∂source` to `p_bar` and `fb`.
#[inline]
pub(crate) fn pair_vjp(p: V3, f: &Frame, d_bar: f64, s_bar: f64, p_bar: &mut V3, fb: &mut FrameBar) {
    pair_vjp_with(p, f, d_bar, s_bar, p_bar, fb, true);
}

/// Reverse rule of [`doublet`]: adds `d_bar·∂doublet` to `p_bar` and `fb`.
#[inline]
pub(crate) fn doublet_vjp(p: V3, f: &Frame, d_bar: f64, p_bar: &mut V3, fb: &mut FrameBar) {
    pair_vjp_with(p, f, d_bar, 0.0, p_bar, fb, false);
}

#[inline]
fn pair_vjp_with(p: V3, f: &Frame, d_bar: f64, s_bar: f64, p_bar: &mut V3, fb: &mut FrameBar, source: bool) {
    let g = pair_geometry(p, f);
    let pn = g.pn;
    let pn2 = pn * pn;
    // doublet = −T/4π, source = −(G − PN·T)/4π with T = ΣT_k, G = ΣA1·G_k/S_k.
    let mut tsum = 0.0;
    let edges: [Option<Edge>; 4] = std::array::from_fn(|k| {
        if f.live[k] {
            let e = edge(&g, f, k, source);
            tsum += e.t;
            Some(e)
        } else {
            None
        }
    });
    let t_bar = -INV_4PI * d_bar + INV_4PI * s_bar * pn;
    let mut pn_bar = INV_4PI * s_bar * tsum;
    let g_bar = -INV_4PI * s_bar;
    let mut pn2_bar = 0.0;
    let mut a_len_bar = [0.0; 4];
    let mut al_bar = [0.0; 4];
    let mut am_bar = [0.0; 4];
    let mut gsl_bar = [0.0; 4];
    let mut gsm_bar = [0.0; 4];
    for (k, e) in edges.iter().enumerate() {
        let Some(e) = e else { continue };
        let k1 = (k + 1) % 4;
        let (sl, sm, s) = (g.sl[k], g.sm[k], f.s[k]);
        let (mut sl_bar, mut sm_bar, mut s_bar_k) = (0.0, 0.0, 0.0);
        // G term: A1·gl/S.
        let mut a1_bar = g_bar * e.gl / s;
        s_bar_k -= g_bar * e.a1 * e.gl / (s * s);
        if e.gl_live {
            let gl_bar = g_bar * e.a1 / s;
            let d = e.u * e.u - s * s;
            let u_bar = gl_bar * (-2.0 * s / d);
            s_bar_k += gl_bar * 2.0 * e.u / d;
            a_len_bar[k] += u_bar;
            a_len_bar[k1] += u_bar;
        }
        // T_k = atan2(rn, dn).
        let q = e.rn * e.rn + e.dn * e.dn;
        let (rn_bar, dn_bar) = if q > 0.0 { (t_bar * e.dn / q, -t_bar * e.rn / q) } else { (0.0, 0.0) };
        let aa = g.a_len[k] * g.a_len[k1];
        let (mut pa_bar, mut pb_bar) = (dn_bar * e.pb, dn_bar * e.pa);
        pn2_bar += dn_bar * aa * sm * sm;
        a_len_bar[k] += dn_bar * pn2 * g.a_len[k1] * sm * sm;
        a_len_bar[k1] += dn_bar * pn2 * g.a_len[k] * sm * sm;
        sm_bar += dn_bar * pn2 * aa * 2.0 * sm;
        // rn = sm·pn·w.
        sm_bar += rn_bar * pn * e.w;
        pn_bar += rn_bar * sm * e.w;
        let w_bar = rn_bar * sm * pn;
        // w = A_{k+1}·pa − A_k·pb.
        a_len_bar[k1] += w_bar * e.pa;
        pa_bar += w_bar * g.a_len[k1];
        a_len_bar[k] -= w_bar * e.pb;
        pb_bar -= w_bar * g.a_len[k];
        // pb = pn²·sl + a1·AM_{k+1}; pa = pn²·sl + a1·AM_k.
        pn2_bar += (pa_bar + pb_bar) * sl;
        sl_bar += (pa_bar + pb_bar) * pn2;
        a1_bar += pb_bar * g.am[k1] + pa_bar * g.am[k];
        am_bar[k1] += pb_bar * e.a1;
        am_bar[k] += pa_bar * e.a1;
        // a1 = AM_k·sl − AL_k·sm.
        am_bar[k] += a1_bar * sl;
        sl_bar += a1_bar * g.am[k];
        al_bar[k] -= a1_bar * sm;
        sm_bar -= a1_bar * g.al[k];
        gsl_bar[k] += sl_bar;
        gsm_bar[k] += sm_bar;
        fb.s[k] += s_bar_k;
    }
    pn_bar += pn2_bar * 2.0 * pn;
    // Back from the turned frame: al' = am, am' = −al, sl' = sm, sm' = −sl.
    if g.turned {
        (al_bar, am_bar) = (am_bar.map(|v| -v), al_bar);
        (gsl_bar, gsm_bar) = (gsm_bar.map(|v| -v), gsl_bar);
    }
    for k in 0..4 {
        fb.sl[k] += gsl_bar[k];
        fb.sm[k] += gsm_bar[k];
    }
    for k in 0..4 {
        let mut a_bar = [0.0; 3];
        if g.a_len[k] > 0.0 {
            axpy(&mut a_bar, a_len_bar[k] / g.a_len[k], g.a[k]);
        }
        axpy(&mut a_bar, al_bar[k], f.l);
        axpy(&mut a_bar, am_bar[k], f.m);
        axpy(&mut fb.l, al_bar[k], g.a[k]);
        axpy(&mut fb.m, am_bar[k], g.a[k]);
        *p_bar = add(*p_bar, a_bar);
        fb.r[k] = sub(fb.r[k], a_bar);
    }
    axpy(p_bar, pn_bar, f.n);
    axpy(&mut fb.rc, -pn_bar, f.n);
    axpy(&mut fb.n, pn_bar, g.pc);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(z: f64) -> Frame {
        Frame::new([[0.0, 0.0, z], [1.0, 0.0, z], [1.0, 1.0, z], [0.0, 1.0, z]])
    }

    #[test]
    fn doublet_jumps_by_minus_one_across_the_panel_and_is_half_on_its_inner_side() {
        let f = square(0.0);
        let (d_out, _) = pair([0.5, 0.5, 1e-9], &f);
        let (d_in, _) = pair([0.5, 0.5, -1e-9], &f);
        let (d_on, _) = pair([0.5, 0.5, 0.0], &f);
        assert!((d_out + 0.5).abs() < 1e-8, "{d_out}");
        assert!((d_in - 0.5).abs() < 1e-8, "{d_in}");
        assert_eq!(d_on, 0.5);
    }

    #[test]
    fn far_field_matches_point_source_and_doublet() {
        // Point source of strength σA: φ = −σA/(4πr); point doublet along n of strength μA:
        // the limit of the sheet, φ = −μA·(P − R_c)·n/(4πr³) with μ = −φ-jump convention.
        let f = Frame::new([[0.0, 0.0, 0.0], [0.1, 0.0, 0.01], [0.1, 0.1, 0.0], [0.0, 0.1, -0.01]]);
        let area = 0.5 * f.twice_area();
        for p in [[3.0, 1.0, 2.0], [-2.0, 0.5, -4.0], [0.05, 0.05, 5.0]] {
            let (d, s) = pair(p, &f);
            let rv = sub(p, f.rc);
            let r = norm(rv);
            let s_point = -area / (4.0 * PI * r);
            let d_point = -area * dot(rv, f.n) / (4.0 * PI * r * r * r);
            assert!((s - s_point).abs() < 1e-3 * s_point.abs(), "{s} vs {s_point}");
            assert!((d - d_point).abs() < 2e-3 * d_point.abs(), "{d} vs {d_point}");
        }
    }

    #[test]
    fn triangles_and_points_on_edges_give_finite_values() {
        let tri = Frame::new([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        assert!(!tri.live[0]);
        for p in [[0.2, 0.2, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.3, 0.3, 0.4]] {
            let (d, s) = pair(p, &tri);
            assert!(d.is_finite() && s.is_finite(), "{p:?}: {d} {s}");
            let mut pb = [0.0; 3];
            let mut fb = FrameBar::default();
            pair_vjp(p, &tri, 1.0, 1.0, &mut pb, &mut fb);
            let rb = tri.vjp(&fb);
            assert!(pb.iter().chain(rb.iter().flatten()).all(|v| v.is_finite()), "{p:?}");
        }
        let (d, _) = pair([0.2, 0.2, 0.0], &tri);
        assert_eq!(d, 0.5);
        // An isosceles triangle seen from its centroid: the l̂ line passes through the apex.
        let iso = Frame::new([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, -0.5, 0.0], [1.0, 0.5, 0.0]]);
        let c = scale(add(add(iso.r[0], iso.r[1]), add(iso.r[2], iso.r[3])), 0.25);
        assert_eq!(pair(c, &iso).0, 0.5);
    }

    #[test]
    fn on_plane_derivatives_match_differences_along_the_plane() {
        // Points on the panel plane (the self-influence case; the isosceles triangle's uses the
        // turned frame): in-plane motions keep them on it, where the potentials are smooth.
        let iso = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, -0.5, 0.0], [1.0, 0.5, 0.0]];
        let quad = [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0], [1.2, 1.0, 0.0], [-0.1, 0.9, 0.0]];
        for (r, p) in [(iso, [0.55, 0.05, 0.0]), (quad, [0.5, 0.45, 0.0]), (quad, [2.0, 0.3, 0.0])] {
            let f = Frame::new(r);
            for (db, sb) in [(1.0, 0.0), (0.0, 1.0)] {
                let mut pb = [0.0; 3];
                let mut fb = FrameBar::default();
                pair_vjp(p, &f, db, sb, &mut pb, &mut fb);
                let rb = f.vjp(&fb);
                let value = |p: V3, r: [V3; 4]| {
                    let (d, s) = pair(p, &Frame::new(r));
                    db * d + sb * s
                };
                let h = 1e-6;
                for d in 0..2 {
                    let (mut pp, mut pm) = (p, p);
                    pp[d] += h;
                    pm[d] -= h;
                    let fd = (value(pp, r) - value(pm, r)) / (2.0 * h);
                    assert!((fd - pb[d]).abs() < 1e-7 * (1.0 + fd.abs()), "P[{d}]: {fd} vs {}", pb[d]);
                    // Moving a corner (a whole collapsed pair together) in the plane.
                    let group: &[usize] = if r[0] == r[1] { &[0, 1] } else { &[0] };
                    let (mut rp, mut rm) = (r, r);
                    for &c in group {
                        rp[c][d] += h;
                        rm[c][d] -= h;
                    }
                    let fd = (value(p, rp) - value(p, rm)) / (2.0 * h);
                    let an: f64 = group.iter().map(|&c| rb[c][d]).sum();
                    assert!((fd - an).abs() < 1e-7 * (1.0 + fd.abs()), "R[{group:?}][{d}]: {fd} vs {an}");
                }
                // Forward rule agrees with the reverse one (a dot-product test).
                let p_dot = [0.3, -0.2, 0.1];
                let r_dot = [[0.1, 0.2, -0.1], [0.1, 0.2, -0.1], [0.0, -0.3, 0.2], [0.2, 0.1, 0.3]];
                let (dd, sd) = pair_jvp(p, p_dot, &f, &f.jvp(r_dot));
                let rev = dot(pb, p_dot) + (0..4).map(|c| dot(rb[c], r_dot[c])).sum::<f64>();
                assert!((db * dd + sb * sd - rev).abs() < 1e-12 * (1.0 + rev.abs()), "{} vs {rev}", db * dd + sb * sd);
            }
        }
    }
}
