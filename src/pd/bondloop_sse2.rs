//! The scalar level's kinematics bond loop for `f64` in 3D, written with SSE2 pairs (part of every
//! x86-64 CPU, so no run-time check): the same lanes, products and sums as the portable loops
//! of [`super::bondloop`] at [`SimdLevel::Scalar`](crate::simd::SimdLevel), each lane
//! rounded as there (a multiply, then an add; never fused), so the results are bitwise those
//! of the portable loops. The compiler's own vectorisation of the portable loops shuffled
//! the lanes between pairs and spilled accumulators to the stack at every bond; here the
//! record difference of a kinematics bond is three pairs, (u₀,u₁), (u₂,Δu₀), (Δu₁,Δu₂),
//! and its 3 × 3 accumulator pairs stay in registers.
//!
//! Called only with `T = f64` and `D = 3` (checked by the caller at compile time through
//! `TypeId`); every other case runs the portable loop. (The force loop was written the same
//! way and measured: it took more instructions than the compiler's form of the portable
//! loop, which already keeps its five accumulator pairs in registers, so it is not used.)

use super::bondloop::{overstretched, GeoEntry, KinAcc, Rows, KIN, REC};
use crate::real::Real;
use core::arch::x86_64::{
    _mm_add_pd, _mm_loadu_pd, _mm_mul_pd, _mm_set1_pd, _mm_setzero_pd, _mm_storeu_pd, _mm_sub_pd,
};
use std::sync::atomic::{AtomicBool, Ordering};

/// Whether `T` is `f64` (folded at compile time).
#[inline(always)]
pub(super) fn is_f64<T: Real>() -> bool {
    std::any::TypeId::of::<T>() == std::any::TypeId::of::<f64>()
}

/// The record of particle `j` as `f64` values (`T = f64`), bounds-checked.
#[inline(always)]
fn rec_ptr<T: Real>(rows: &Rows<'_, T>, j: usize) -> *const f64 {
    rows.rec[j].0.as_ptr() as *const f64
}

/// The geometry entry of bond `b` as `f64` values (`T = f64`).
#[inline(always)]
unsafe fn entry<T: Real, G: Fn(usize) -> GeoEntry<T>>(geo: &G, b: usize) -> [f64; 8] {
    core::mem::transmute_copy::<[T; 8], [f64; 8]>(&geo(b).0)
}

/// The kinematics loop of [`super::bondloop`] (`kin_impl` at the scalar level) for `f64`
/// in 3D: the failure test of [`overstretched`] (the same function as the portable loop's),
/// and the sums Σ ω V_B ξ_k d_l of the record differences d over the bonds left intact.
///
/// # Safety
/// `T` is `f64`; the row of `i` lies within `flags` and `neighbour`, and `geo` is valid for
/// every bond of the row (the checks of `kin_row`).
#[inline(always)]
pub(super) unsafe fn kin<T: Real, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinAcc<T> {
    debug_assert!(is_f64::<T>());
    let (lo, hi) = (
        *rows.offsets.get_unchecked(i),
        *rows.offsets.get_unchecked(i + 1),
    );
    let pi = rec_ptr(rows, i);
    let ri_values = *(pi as *const [f64; REC]);
    let ri = [
        _mm_loadu_pd(pi),
        _mm_loadu_pd(pi.add(2)),
        _mm_loadu_pd(pi.add(4)),
    ];
    let tci = ri_values[6];
    let mut acc = [[_mm_setzero_pd(); 3]; 3];
    let mut broke = false;
    for b in lo..hi {
        if flags.get_unchecked(b).load(Ordering::Relaxed) {
            continue;
        }
        let j = *rows.neighbour.get_unchecked(b) as usize;
        let g = entry(geo, b);
        let pj = rec_ptr(rows, j);
        if overstretched::<f64, 3>(&ri_values, &*(pj as *const [f64; REC]), &g, tci, 2.0) {
            broke = true;
            continue;
        }
        let d = [
            _mm_sub_pd(_mm_loadu_pd(pj), ri[0]),
            _mm_sub_pd(_mm_loadu_pd(pj.add(2)), ri[1]),
            _mm_sub_pd(_mm_loadu_pd(pj.add(4)), ri[2]),
        ];
        for (k, acc_k) in acc.iter_mut().enumerate() {
            let w = _mm_set1_pd(g[4 + k]);
            for (a, dp) in acc_k.iter_mut().zip(&d) {
                *a = _mm_add_pd(*a, _mm_mul_pd(*dp, w));
            }
        }
    }
    let mut out = [[0.0f64; KIN]; 3];
    for (o, a) in out.iter_mut().zip(&acc) {
        for (p, pair) in a.iter().enumerate() {
            _mm_storeu_pd(o.as_mut_ptr().add(2 * p), *pair);
        }
    }
    KinAcc {
        acc: core::mem::transmute_copy::<[[f64; KIN]; 3], [[T; KIN]; 3]>(&out),
        broke,
    }
}
