//! The kernel-factor and correction-matrix pass of [`super::SphWork::prepare`]: per row, the
//! in-support entries with their factors F_AB = (∂W/∂r)/r and the upper triangle of M_A (17),
//! in a scalar loop or in SIMD lanes.

use super::Packed;
use crate::linalg::{Matrix, Vector};
use crate::real::Real;
use crate::simd::SimdLevel;
use crate::sph::kernel;

/// One row of the kernel-factor and correction-matrix pass of [`super::SphWork::prepare`].
pub(super) struct PrepRow<'a, T: Real, const D: usize> {
    pub(super) xh: &'a [(Vector<T, D>, T)],
    pub(super) part: &'a [Packed<T, D>],
    pub(super) row: &'a [u32],
    pub(super) i: usize,
}

/// The in-support entries of a row compacted into (`f_row`, `n_row`) with their kernel
/// factors F_AB = (∂W/∂r)/r, and (when `corr`) the upper triangle of M_A = −Σ_B F_AB V_B
/// x_AB ⊗ x_AB (17); returns the number of entries kept and M. The scalar loop, or the lane
/// loop of [`prep_lanes`] at the SIMD levels.
///
/// # Safety
/// Every index of the row and `pr.i` index `pr.xh` and `pr.part`; `f_row` and `n_row` have
/// the row's length; `level` does not exceed [`crate::simd::detected`].
#[inline(always)]
pub(super) unsafe fn prep_level<T: Real, const D: usize>(
    level: SimdLevel,
    pr: &PrepRow<'_, T, D>,
    corr: bool,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    debug_assert!(level <= crate::simd::detected());
    match level {
        #[cfg(all(feature = "simd", target_arch = "x86_64"))]
        SimdLevel::Avx512 => prep_avx512(pr, corr, f_row, n_row),
        #[cfg(all(feature = "simd", target_arch = "x86_64"))]
        SimdLevel::Avx2 => prep_avx2(pr, corr, f_row, n_row),
        _ => prep_scalar(pr, corr, f_row, n_row),
    }
}

/// The scalar loop of [`prep_level`].
///
/// # Safety
/// As [`prep_level`].
#[inline(always)]
unsafe fn prep_scalar<T: Real, const D: usize>(
    pr: &PrepRow<'_, T, D>,
    corr: bool,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    let two = T::lit(2.0);
    let (xh, part) = (pr.xh, pr.part);
    let (xi, hi) = *xh.get_unchecked(pr.i);
    let mut m = Matrix::<T, D>::zeros();
    let mut k = 0;
    for &j in pr.row {
        let (xj, hj) = *xh.get_unchecked(j as usize);
        let xij = xi - xj;
        let r2 = xij.norm_squared();
        let hsum = hi + hj;
        // q < 2 ⇔ r < 2 h_AB = h_A + h_B
        if !(r2 > T::zero() && r2 < hsum * hsum) {
            continue;
        }
        let f = kernel::grad_factor::<T, D>(r2, two / hsum);
        if f == T::zero() {
            continue;
        }
        // k ≤ the number of entries read so far < the row length
        *f_row.get_unchecked_mut(k) = f;
        *n_row.get_unchecked_mut(k) = j;
        k += 1;
        if corr {
            let w = f * part.get_unchecked(j as usize).vol;
            for a in 0..D {
                let wa = w * xij[a];
                for b in a..D {
                    m[(a, b)] -= wa * xij[b];
                }
            }
        }
    }
    (k, m)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
unsafe fn prep_avx2<T: Real, const D: usize>(
    pr: &PrepRow<'_, T, D>,
    corr: bool,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    // SAFETY: the caller's contract (prep_level): indices in range, AVX2 + FMA present
    prep_widths::<T, D, 4, 8>(pr, corr, f_row, n_row)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn prep_avx512<T: Real, const D: usize>(
    pr: &PrepRow<'_, T, D>,
    corr: bool,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    // SAFETY: the caller's contract (prep_level): indices in range, AVX-512F + FMA present
    prep_widths::<T, D, 8, 16>(pr, corr, f_row, n_row)
}

/// [`prep_lanes`] at the lane width of `T` (`W64` for f64, `W32` for f32) and with the
/// correction as a constant, inlined into the `#[target_feature]` function that calls it.
///
/// # Safety
/// As [`prep_lanes`].
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[inline(always)]
unsafe fn prep_widths<T: Real, const D: usize, const W64: usize, const W32: usize>(
    pr: &PrepRow<'_, T, D>,
    corr: bool,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    match (std::mem::size_of::<T>() == 8, corr) {
        (true, true) => prep_lanes::<T, D, W64, true>(pr, f_row, n_row),
        (true, false) => prep_lanes::<T, D, W64, false>(pr, f_row, n_row),
        (false, true) => prep_lanes::<T, D, W32, true>(pr, f_row, n_row),
        (false, false) => prep_lanes::<T, D, W32, false>(pr, f_row, n_row),
    }
}

/// The lane loop of [`prep_level`]: chunks of `W` entries, the support test and the kernel
/// factor as selects (the same unfused arithmetic as [`kernel::grad_factor`], so the factors
/// and the entries kept are bitwise those of the scalar loop), a branch-free compaction (the
/// last chunk is padded with the particle itself, r = 0, F = 0), then per-lane partial sums
/// of M over the compacted entries (fused, added in lane order at the end), so that M does
/// not depend on the skin entries of the list.
///
/// # Safety
/// As [`prep_level`], and the CPU has FMA.
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[inline(always)]
unsafe fn prep_lanes<T: Real, const D: usize, const W: usize, const CORR: bool>(
    pr: &PrepRow<'_, T, D>,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    let zero = T::zero();
    let (xh, part) = (pr.xh, pr.part);
    let (xi, hi) = *xh.get_unchecked(pr.i);
    let mut ms = [[[zero; W]; D]; D];
    let mut k = 0usize;
    let n = pr.row.len();
    let mut s = 0;
    while s < n {
        // the padding lanes of the last chunk are the particle itself: r = 0, so F = 0
        let cnt = (n - s).min(W);
        let mut jl = [pr.i as u32; W];
        if cnt == W {
            jl = *(pr.row.as_ptr().add(s) as *const [u32; W]);
        } else {
            for l in 0..cnt {
                jl[l] = *pr.row.get_unchecked(s + l);
            }
        }
        let mut xl = [[zero; W]; D];
        let mut hl = [zero; W];
        for l in 0..W {
            let (xj, hj) = *xh.get_unchecked(jl[l] as usize);
            for c in 0..D {
                xl[c][l] = xi[c] - xj[c];
            }
            hl[l] = hi + hj;
        }
        let mut fl = [zero; W];
        for l in 0..W {
            let mut r2 = zero;
            for c in 0..D {
                r2 += xl[c][l] * xl[c][l];
            }
            fl[l] = grad_factor_lane::<T, D>(r2, hl[l]);
        }
        for l in 0..cnt {
            // branch-free compaction: write at k, advance past the entries kept; k ≤ s + l < n
            *f_row.get_unchecked_mut(k) = fl[l];
            *n_row.get_unchecked_mut(k) = jl[l];
            k += (fl[l] != zero) as usize;
        }
        s += W;
    }
    if CORR {
        // M over the kept entries only, in chunks of the compacted row, so that its lanes
        // (and its round-off) do not depend on the skin entries a Verlet list carries (the
        // list is rebuilt at different steps, e.g. after a restart); the padding lanes of
        // the last chunk are the particle itself with F = 0
        let mut s = 0;
        while s < k {
            let cnt = (k - s).min(W);
            let mut jl = [pr.i as u32; W];
            let mut fl = [zero; W];
            for l in 0..cnt {
                jl[l] = *n_row.get_unchecked(s + l);
                fl[l] = *f_row.get_unchecked(s + l);
            }
            let mut xl = [[zero; W]; D];
            let mut w = [zero; W];
            for l in 0..W {
                let (xj, _) = *xh.get_unchecked(jl[l] as usize);
                for c in 0..D {
                    xl[c][l] = xi[c] - xj[c];
                }
                w[l] = fl[l] * part.get_unchecked(jl[l] as usize).vol;
            }
            for l in 0..W {
                for a in 0..D {
                    let wa = w[l] * xl[a][l];
                    for b in a..D {
                        ms[a][b][l] = (-wa).mul_add(xl[b][l], ms[a][b][l]);
                    }
                }
            }
            s += W;
        }
    }
    let mut m = Matrix::<T, D>::zeros();
    if CORR {
        for l in 0..W {
            for a in 0..D {
                for b in a..D {
                    m[(a, b)] += ms[a][b][l];
                }
            }
        }
    }
    (k, m)
}

/// [`kernel::grad_factor`] at r² = `r2` for h_A + h_B = `hsum`, zero outside the support
/// and at r = 0; both branches of the spline are formed and one is selected, with the scalar
/// function's unfused arithmetic (bitwise the same factor).
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[inline(always)]
fn grad_factor_lane<T: Real, const D: usize>(r2: T, hsum: T) -> T {
    let (zero, one, two) = (T::zero(), T::one(), T::lit(2.0));
    let inside = (r2 > zero) & (r2 < hsum * hsum);
    let inv_h = two / hsum;
    let q = r2.sqrt() * inv_h;
    let inner = T::lit(-3.0) + T::lit(2.25) * q;
    let t = two - q;
    let outer = T::lit(-0.75) * t * t / q;
    let g = if q < one { inner } else { outer };
    let sd = match D {
        1 => 2.0 / 3.0,
        2 => 10.0 / (7.0 * std::f64::consts::PI),
        _ => 1.0 / std::f64::consts::PI,
    };
    let ih2 = inv_h * inv_h;
    let mut p = ih2;
    for _ in 0..D {
        p *= inv_h;
    }
    let f = T::lit(sd) * p * g;
    if inside & (q < two) {
        f
    } else {
        zero
    }
}
