//! Hand-vectorised AVX2 block kernels for the two contractions of a trilinear hexahedron
//! (8 nodes, 3×3 gradients): `F = Σ_a u_a ⊗ ∇N_a` and its reverse `ū_a = Σ_q F̄_q ∇N_{qa}`.
//!
//! Each keeps the portable kernel's arithmetic exactly: one product and one sum per term, in
//! the same order, from +0.0, with separate multiply and add instructions (no FMA), so the
//! results are bitwise those of [`Fixed`](super::einsum_blocked) on any CPU. Vectors run along
//! the last (3-long) axis of a block with the fourth lane unused; loads and stores that would
//! cross the end of a block are masked, so nothing outside the block is touched.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::{
    __m256d, __m256i, _mm256_add_pd, _mm256_broadcast_sd, _mm256_loadu_pd, _mm256_maskload_pd, _mm256_maskstore_pd,
    _mm256_mul_pd, _mm256_permute2f128_pd, _mm256_set_epi64x, _mm256_setzero_pd, _mm256_storeu_pd, _mm256_unpackhi_pd,
    _mm256_unpacklo_pd,
};

/// Lanes 0, 1 and 2 of a vector.
#[inline]
#[target_feature(enable = "avx2")]
fn first_three() -> __m256i {
    _mm256_set_epi64x(0, -1, -1, -1)
}

/// `C (3×3) = Lᵀ R` for `L` 8×3 and `R` 8×3, all row-major: `C[i][j] = Σ_a L[a][i] R[a][j]`.
///
/// # Safety
/// The CPU has AVX2; `l` and `r` hold at least 24 values and `c` at least 9.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn gradient_block(l: &[f64], r: &[f64], c: &mut [f64]) {
    debug_assert!(l.len() >= 24 && r.len() >= 24 && c.len() >= 9);
    let mask = first_three();
    let (lp, rp, cp) = (l.as_ptr(), r.as_ptr(), c.as_mut_ptr());
    // SAFETY: every offset below is inside the lengths the caller guarantees; the last row of
    // `r` is read with a mask, so its fourth lane (one past the block) is never loaded.
    unsafe {
        let mut acc = [_mm256_setzero_pd(); 3];
        for a in 0..8 {
            let row = if a < 7 { _mm256_loadu_pd(rp.add(3 * a)) } else { _mm256_maskload_pd(rp.add(21), mask) };
            for (i, s) in acc.iter_mut().enumerate() {
                *s = _mm256_add_pd(*s, _mm256_mul_pd(_mm256_broadcast_sd(&*lp.add(3 * a + i)), row));
            }
        }
        // Rows 0 and 1 spill one lane into the next row, which the next store overwrites.
        _mm256_storeu_pd(cp, acc[0]);
        _mm256_storeu_pd(cp.add(3), acc[1]);
        _mm256_maskstore_pd(cp.add(6), mask, acc[2]);
    }
}

/// `C (8×3) = Σ_t L_t R_tᵀ` for `L_t` 8×3 at `l[t·l_step..]` and `R_t` 3×3 at `r[t·r_step..]`,
/// all row-major: `C[a][i] = Σ_t Σ_j L_t[a][j] R_t[i][j]`.
///
/// # Safety
/// The CPU has AVX2; `l` holds `(n − 1)·l_step + 24` values, `r` holds `(n − 1)·r_step + 9`,
/// and `c` at least 24.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn reverse_block(l: &[f64], r: &[f64], c: &mut [f64], n: usize, l_step: usize, r_step: usize) {
    debug_assert!(n >= 1 && l.len() > (n - 1) * l_step + 23 && r.len() > (n - 1) * r_step + 8 && c.len() >= 24);
    let mask = first_three();
    let (lp, rp, cp) = (l.as_ptr(), r.as_ptr(), c.as_mut_ptr());
    // SAFETY: as for `gradient_block`; the last row of each `R_t` is read with a mask.
    unsafe {
        let mut acc: [__m256d; 8] = [_mm256_setzero_pd(); 8];
        for t in 0..n {
            let (lt, rt) = (lp.add(t * l_step), rp.add(t * r_step));
            // Columns of R_t (lane i = R_t[i][j]), from its rows by a 3×3 transpose.
            let (r0, r1, r2) = (_mm256_loadu_pd(rt), _mm256_loadu_pd(rt.add(3)), _mm256_maskload_pd(rt.add(6), mask));
            let (lo, hi) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
            let (c_lo, c_hi) = (_mm256_unpacklo_pd(r2, r2), _mm256_unpackhi_pd(r2, r2));
            let cols: [__m256d; 3] = [
                _mm256_permute2f128_pd::<0x20>(lo, c_lo),
                _mm256_permute2f128_pd::<0x20>(hi, c_hi),
                _mm256_permute2f128_pd::<0x31>(lo, c_lo),
            ];
            for (a, s) in acc.iter_mut().enumerate() {
                for (j, col) in cols.iter().enumerate() {
                    *s = _mm256_add_pd(*s, _mm256_mul_pd(_mm256_broadcast_sd(&*lt.add(3 * a + j)), *col));
                }
            }
        }
        // Each row spills one lane into the next row, which the next store overwrites.
        for (a, s) in acc.iter().enumerate().take(7) {
            _mm256_storeu_pd(cp.add(3 * a), *s);
        }
        _mm256_maskstore_pd(cp.add(21), mask, acc[7]);
    }
}
