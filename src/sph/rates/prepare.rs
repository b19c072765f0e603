//! The two passes of [`super::SphWork::prepare`]: the kernel factors F_AB = (∂W/∂r)/r of
//! every list entry, each pair's once ([`kernel_row`]), then per row the in-support entries
//! compacted with the upper triangle of M_A (17), in a scalar loop or in SIMD lanes.

use super::Packed;
use crate::linalg::{Matrix, Vector};
#[cfg(doc)]
use crate::neighbour::NeighbourList;
use crate::neighbour::NO_MIRROR;
use crate::real::Real;
use crate::simd::SimdLevel;
use crate::sph::kernel;

/// The kernel factor F_AB of every entry of row `i` that this row owns, into `fac` at the
/// entry's position (zero outside the support 2 h_AB = h_A + h_B and at r = 0), and into the
/// mirror entry (B, A) when B > A. F_AB = F_BA bitwise (r² and h_A + h_B are formed
/// symmetrically), so a pair's factor is computed once, by the row of its smaller index; an
/// entry (A, B) with B < A whose mirror is listed is left to row B, an entry without a mirror
/// is computed by its own row. Since `mirror[m] = e` for every listed mirror, the owner
/// writes exactly the entries the other row leaves.
///
/// `i` is the row's particle and `base` the active range's start ([`super::SphWork`]): `xh` is
/// indexed by the local index, a listed particle's index less `base`.
///
/// # Safety
/// `fac` points to a buffer of the list's length; every index of the row less `base` indexes
/// `xh`;
/// `mirror` is [`crate::neighbour::NeighbourList::mirror`] of the list (its entries are in
/// range and consistent), so that no two rows write the same entry when they run
/// concurrently.
#[inline(always)]
pub(super) unsafe fn kernel_row<T: Real, const D: usize>(
    xh: &[(Vector<T, D>, T)],
    index: &[u32],
    mirror: Option<&[u32]>,
    (i, base, a, b): (usize, usize, usize, usize),
    fac: *mut T,
) {
    let two = T::lit(2.0);
    let (xi, hi) = *xh.get_unchecked(i);
    for e in a..b {
        let j = *index.get_unchecked(e) as usize - base;
        // the mirror (B, A), if listed: [`NeighbourList::mirror`] guarantees mirror[m] = e
        let m = match mirror {
            Some(mr) => *mr.get_unchecked(e) as usize,
            None => NO_MIRROR as usize,
        };
        if j < i && m != NO_MIRROR as usize {
            continue;
        }
        let (xj, hj) = *xh.get_unchecked(j);
        let xij = xi - xj;
        let r2 = xij.norm_squared();
        let hsum = hi + hj;
        // q < 2 ⇔ r < 2 h_AB = h_A + h_B
        let f = if r2 > T::zero() && r2 < hsum * hsum {
            kernel::grad_factor::<T, D>(r2, two / hsum)
        } else {
            T::zero()
        };
        *fac.add(e) = f;
        if j > i && m != NO_MIRROR as usize {
            *fac.add(m) = f;
        }
    }
}

/// One row of the kernel-factor and correction-matrix pass of [`super::SphWork::prepare`].
/// `xh` and `part` are indexed by the local index (a particle's index less `base`); `row`
/// holds particle indices, `i` is the row's local index.
pub(super) struct PrepRow<'a, T: Real, const D: usize> {
    pub(super) xh: &'a [(Vector<T, D>, T)],
    pub(super) part: &'a [Packed<T, D>],
    pub(super) row: &'a [u32],
    pub(super) i: usize,
    pub(super) base: usize,
}

/// The in-support entries of a row (F_AB ≠ 0; `f_row` holds the factors of [`kernel_row`] for
/// the whole row) compacted in place to the front of (`f_row`, `n_row`) without a branch,
/// with the neighbours' local indices, and (when `corr`) the upper triangle of
/// M_A = −Σ_B F_AB V_B x_AB ⊗ x_AB (17); returns the number of entries kept and M. The
/// scalar loop, or the lane loop of [`prep_lanes`] at the SIMD levels.
///
/// # Safety
/// Every index of the row less `pr.base`, and `pr.i`, index `pr.xh` and `pr.part`; `f_row`
/// and `n_row` have the row's length; `level` does not exceed [`crate::simd::detected`].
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
        #[cfg(target_arch = "x86_64")]
        _ if crate::simd::has_avx() => prep_scalar_vex(pr, corr, f_row, n_row),
        _ => prep_scalar(pr, corr, f_row, n_row),
    }
}

/// [`prep_scalar`] in the VEX encoding (AVX, no FMA): bitwise the same results.
///
/// # Safety
/// As [`prep_level`]; the CPU has AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn prep_scalar_vex<T: Real, const D: usize>(
    pr: &PrepRow<'_, T, D>,
    corr: bool,
    f_row: &mut [T],
    n_row: &mut [u32],
) -> (usize, Matrix<T, D>) {
    prep_scalar(pr, corr, f_row, n_row)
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
    let (xh, part) = (pr.xh, pr.part);
    let (xi, _) = *xh.get_unchecked(pr.i);
    let mut m = Matrix::<T, D>::zeros();
    let mut k = 0;
    for (t, &j) in pr.row.iter().enumerate() {
        // branch-free compaction in place (whether a skin's entry is in the support follows
        // no pattern a branch predictor learns): write at k ≤ t, advance past those kept
        let f = *f_row.get_unchecked(t);
        *f_row.get_unchecked_mut(k) = f;
        *n_row.get_unchecked_mut(k) = j - pr.base as u32;
        k += (f != T::zero()) as usize;
    }
    if corr {
        // the kept entries in row order: term by term the sum of one pass that skipped
        // the others
        for (&f, &j) in f_row
            .get_unchecked(..k)
            .iter()
            .zip(n_row.get_unchecked(..k))
        {
            let (xj, _) = *xh.get_unchecked(j as usize);
            let xij = xi - xj;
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

/// The lane loop of [`prep_level`]: a branch-free compaction of the row's factors, then
/// per-lane partial sums of M over the compacted entries in chunks of `W` (fused, added in
/// lane order at the end; the last chunk is padded with the particle itself, r = 0, F = 0),
/// so that M does not depend on the skin entries of the list.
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
    let (xi, _) = *xh.get_unchecked(pr.i);
    let mut ms = [[[zero; W]; D]; D];
    let mut k = 0usize;
    for t in 0..pr.row.len() {
        // branch-free compaction in place: write at k ≤ t, advance past the entries kept
        let f = *f_row.get_unchecked(t);
        *f_row.get_unchecked_mut(k) = f;
        *n_row.get_unchecked_mut(k) = *pr.row.get_unchecked(t) - pr.base as u32;
        k += (f != zero) as usize;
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
