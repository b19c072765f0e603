//! The rates pass of [`super::SphWork::rates`]: per row, the momentum (19), continuity and
//! energy (20) sums, in a scalar loop or in SIMD lanes.

use super::Packed;
use crate::linalg::{Matrix, Vector};
use crate::real::Real;
use crate::simd::SimdLevel;

/// The per-call constants of the rates loop.
#[derive(Clone, Copy)]
pub(super) struct Consts<T> {
    pub(super) eps: T,
    /// Share of a gas–soil pair's work the gas takes.
    pub(super) soil_share: T,
    /// α_u of the artificial conductivity (0: none).
    pub(super) cond: T,
    /// The conductivity's signal speed is |v_AB·x̂_AB| (else (|Δp|/ρ̄)^{1/2}).
    pub(super) cond_velocity: bool,
}

/// The artificial conductivity's v_sig r of a pair: |v_AB·x_AB| for the velocity signal,
/// (|Δp|/ρ̄)^{1/2} r for the pressure signal.
#[inline(always)]
fn conduction_signal<T: Real>(k: &Consts<T>, rhobar: T, vdotx: T, r2: T, dp: T) -> T {
    if k.cond_velocity {
        vdotx.abs()
    } else {
        (dp.abs() / rhobar).sqrt() * r2.sqrt()
    }
}

/// The artificial conductivity's pair term of ė_A, m_B α_u v_sig (e_A − e_B)/ρ̄ x̂·∇_A W_AB
/// with x̂·∇W = F r (docs/method.md §4.7a), and the pair's share of the diagonal coefficient
/// D_A (`SphRate::conduction`), m_B α_u v_sig |x̂·∇_A W_AB|/ρ̄ (F ≤ 0): the factor of e_A in
/// the negated term. The signal is evaluated once for both.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn conduction<T: Real>(
    k: &Consts<T>,
    mj: T,
    de: T,
    rhobar: T,
    vdotx: T,
    r2: T,
    f: T,
    dp: T,
) -> (T, T) {
    let flux = conduction_signal(k, rhobar, vdotx, r2, dp);
    let mf = mj * k.cond * flux;
    (mf * de / rhobar * f, -(mf / rhobar * f))
}

/// One row of the rates loop: the particle, its in-support entries (F_AB, B) and the
/// gathered fields.
pub(super) struct Row<'a, T: Real, const D: usize> {
    pub(super) part: &'a [Packed<T, D>],
    /// (p, e) of every particle, read by the artificial conductivity only.
    pub(super) pe: &'a [(T, T)],
    pub(super) minv: &'a [Matrix<T, D>],
    pub(super) f: &'a [T],
    pub(super) j: &'a [u32],
    pub(super) i: usize,
}

/// Σ_B of the momentum (19), continuity and energy (20) sums of one row at `level`
/// (continuity not yet multiplied by ρ_A): the scalar loop, or the lane loop of
/// [`row_lanes`] compiled for AVX2 / AVX-512.
///
/// # Safety
/// Every neighbour index of the row and `row.i` index `row.part` and `row.minv`; `level`
/// does not exceed [`crate::simd::detected`].
#[inline(always)]
pub(super) unsafe fn row_level<T: Real, const D: usize>(
    level: SimdLevel,
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    debug_assert!(level <= crate::simd::detected());
    match level {
        #[cfg(all(feature = "simd", target_arch = "x86_64"))]
        SimdLevel::Avx512 => row_avx512(row, k),
        #[cfg(all(feature = "simd", target_arch = "x86_64"))]
        SimdLevel::Avx2 => row_avx2(row, k),
        #[cfg(target_arch = "x86_64")]
        _ if crate::simd::has_avx() => row_scalar_vex(row, k),
        _ => row_scalar(row, k),
    }
}

/// [`row_scalar`] in the VEX encoding (AVX, no FMA): the same operations, bitwise the same
/// sums, without the register copies of the two-operand SSE2 encoding.
///
/// # Safety
/// As [`row_level`]; the CPU has AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn row_scalar_vex<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    row_scalar(row, k)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
unsafe fn row_avx2<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    // SAFETY: the caller's contract (row_level): indices in range, AVX2 + FMA present
    row_lanes_gas::<T, D, 4, 8>(row, k)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn row_avx512<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    // SAFETY: the caller's contract (row_level): indices in range, AVX-512F + FMA present
    row_lanes_gas::<T, D, 8, 16>(row, k)
}

/// [`row_lanes`] at the lane width of `T` (`W64` for f64, `W32` for f32) and with the row's
/// kind as a constant (the lane body has no branch on it).
///
/// # Safety
/// As [`row_level`].
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[inline(always)]
unsafe fn row_lanes_gas<T: Real, const D: usize, const W64: usize, const W32: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    match (
        std::mem::size_of::<T>() == 8,
        row.part.get_unchecked(row.i).gas,
    ) {
        (true, true) => row_lanes::<T, D, W64, true>(row, k),
        (true, false) => row_lanes::<T, D, W64, false>(row, k),
        (false, true) => row_lanes::<T, D, W32, true>(row, k),
        (false, false) => row_lanes::<T, D, W32, false>(row, k),
    }
}

/// The scalar rates loop of one row (see [`super::SphWork::rates`]): the pairs in row order, each
/// product rounded.
///
/// # Safety
/// As [`row_level`].
#[inline(always)]
unsafe fn row_scalar<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    let half = T::lit(0.5);
    let (eps, soil_share) = (k.eps, k.soil_share);
    let (part, minv) = (row.part, row.minv);
    let pi = *part.get_unchecked(row.i);
    // 1/m_A, the weight of a gas–soil pair's volume-form pressures
    let inv_mi = T::one() / pi.m;
    let mi = *minv.get_unchecked(row.i);
    let mut acc = Vector::<T, D>::zeros();
    let mut drho = T::zero();
    let mut de = T::zero();
    let mut diag = T::zero();
    for (&f, &j) in row.f.iter().zip(row.j) {
        let j = j as usize;
        let (pj, mj) = (part.get_unchecked(j), minv.get_unchecked(j));
        let xij = pi.x - pj.x;
        let mix = mi * xij;
        let gi = mix * f;
        let cross = pi.gas != pj.gas;
        let gpair = if cross {
            // gas–soil: the gas particle's corrected gradient, seen from both ends
            if pi.gas {
                gi
            } else {
                (*mj * xij) * f
            }
        } else {
            (mix + mj * xij) * (half * f)
        };
        let vij = pi.v - pj.v;
        let vdotx = vij.dot(&xij);
        let visc = if vdotx < T::zero() {
            let hij = half * (pi.h + pj.h);
            let r2 = xij.norm_squared();
            let mu = hij * vdotx / (r2 + eps * hij * hij);
            let cbar = half * (pi.c + pj.c);
            let rhobar = half * (pi.rho + pj.rho);
            let alpha = half * (pi.alpha + pj.alpha);
            let beta = half * (pi.beta + pj.beta);
            (-alpha * cbar * mu + beta * mu * mu) / rhobar
        } else {
            T::zero()
        };
        // m_B S_AB; a gas–soil pair weighs the pressures in volume form,
        // (p_A V_A² + p_B V_B²)/m_A: at equal pressures the same pair weight as a gas–gas
        // pair whatever the density jump
        let ms = if cross {
            (pi.pv2 + pj.pv2) * inv_mi + pj.m * visc
        } else {
            pj.m * (pi.pr2 + pj.pr2 + visc)
        };
        acc -= gpair * ms;
        if pi.gas {
            drho += pj.vol * vij.dot(&gi);
            let w = vij.dot(&gpair);
            if pj.gas {
                de += pj.m * (pi.pr2 + half * visc) * w;
                if k.cond > T::zero() {
                    let rhobar = half * (pi.rho + pj.rho);
                    let r2 = xij.norm_squared();
                    let (term, coefficient) = {
                        let ((p_i, e_i), (p_j, e_j)) =
                            (*row.pe.get_unchecked(row.i), *row.pe.get_unchecked(j));
                        conduction(k, pj.m, e_i - e_j, rhobar, vdotx, r2, f, p_i - p_j)
                    };
                    de += term;
                    diag += coefficient;
                }
            } else {
                de += soil_share * ms * w;
            }
        }
    }
    (acc, drho, de, diag)
}

/// The rates loop of one row in lanes of `W` entries (the SIMD levels): each chunk of `W`
/// list entries is gathered into structure-of-arrays lanes (x, v, h, m, V, p/ρ², c, ρ, kind,
/// M⁻ᵀ of each neighbour) and evaluated without branches: the viscosity of the approaching
/// pairs (v_AB·x_AB < 0) and the gas/soil share of the energy are selects, the last chunk is
/// padded with F = 0 entries (which add exact zeros). Every lane keeps its own partial sums,
/// added in lane order at the end, so the result depends only on the row (not on threads or
/// schedule); multiply-adds are fused, so it agrees with [`row_scalar`] to round-off.
///
/// # Safety
/// As [`row_level`], and the CPU has FMA (the caller is compiled with it).
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[inline(always)]
unsafe fn row_lanes<T: Real, const D: usize, const W: usize, const GAS: bool>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T, T) {
    let zero = T::zero();
    let (part, minv) = (row.part, row.minv);
    let pi = *part.get_unchecked(row.i);
    let mi = *minv.get_unchecked(row.i);
    let mut lanes = Lanes {
        acc: [[zero; W]; D],
        drho: [zero; W],
        de: [zero; W],
        diag: [zero; W],
    };
    let n = row.f.len();
    let full = n / W * W;
    let mut s = 0;
    while s < full {
        let fl: &[T; W] = &*(row.f.as_ptr().add(s) as *const [T; W]);
        let jl: &[u32; W] = &*(row.j.as_ptr().add(s) as *const [u32; W]);
        lane_chunk::<T, D, W, GAS>(&mut lanes, fl, jl, &pi, &mi, row, k);
        s += W;
    }
    if s < n {
        // the padding lanes repeat the first entry with F = 0: every term has a factor F
        let mut fl = [zero; W];
        let mut jl = [*row.j.get_unchecked(0); W];
        for l in 0..n - s {
            fl[l] = *row.f.get_unchecked(s + l);
            jl[l] = *row.j.get_unchecked(s + l);
        }
        lane_chunk::<T, D, W, GAS>(&mut lanes, &fl, &jl, &pi, &mi, row, k);
    }
    let mut a = Vector::<T, D>::zeros();
    let (mut dr, mut e, mut diag) = (zero, zero, zero);
    for l in 0..W {
        for r in 0..D {
            a[r] += lanes.acc[r][l];
        }
        dr += lanes.drho[l];
        e += lanes.de[l];
        diag += lanes.diag[l];
    }
    (a, dr, e, diag)
}

/// The per-lane partial sums of [`row_lanes`].
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
struct Lanes<T, const D: usize, const W: usize> {
    acc: [[T; W]; D],
    drho: [T; W],
    de: [T; W],
    diag: [T; W],
}

/// One chunk of `W` entries (F_AB, B) of the row of particle A = `pi`, `mi` = M_A⁻ᵀ, into
/// the lanes of `s`.
///
/// # Safety
/// As [`row_lanes`].
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn lane_chunk<T: Real, const D: usize, const W: usize, const GAS: bool>(
    s: &mut Lanes<T, D, W>,
    fl: &[T; W],
    jl: &[u32; W],
    pi: &Packed<T, D>,
    mi: &Matrix<T, D>,
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) {
    let zero = T::zero();
    let half = T::lit(0.5);
    let (part, minv) = (row.part, row.minv);
    // 1/m_A, the weight of a gas–soil pair's volume-form pressures
    let inv_mi = T::one() / pi.m;
    for l in 0..W {
        let f = fl[l];
        let j = jl[l] as usize;
        let pj = part.get_unchecked(j);
        let mj = minv.get_unchecked(j);
        let mut xij = [zero; D];
        let mut vij = [zero; D];
        for c in 0..D {
            xij[c] = pi.x[c] - pj.x[c];
            vij[c] = pi.v[c] - pj.v[c];
        }
        // M_A⁻ᵀ x_AB, M_B⁻ᵀ x_AB, v_AB·x_AB, r²
        let mut mix = [zero; D];
        let mut mjx = [zero; D];
        let mut vdotx = zero;
        let mut r2 = zero;
        for c in 0..D {
            vdotx = vij[c].mul_add(xij[c], vdotx);
            r2 = xij[c].mul_add(xij[c], r2);
            for r in 0..D {
                mix[r] = mi[(r, c)].mul_add(xij[c], mix[r]);
                mjx[r] = mj[(r, c)].mul_add(xij[c], mjx[r]);
            }
        }
        // Monaghan Π_AB, computed on every lane and kept where v_AB·x_AB < 0
        let hij = half * (pi.h + pj.h);
        let mu = hij * vdotx / (k.eps * hij).mul_add(hij, r2);
        let cbar = half * (pi.c + pj.c);
        let rhobar = half * (pi.rho + pj.rho);
        let alpha = half * (pi.alpha + pj.alpha);
        let beta = half * (pi.beta + pj.beta);
        let pv = (beta * mu).mul_add(mu, -alpha * cbar * mu) / rhobar;
        let visc = if vdotx < zero { pv } else { zero };
        // a gas–soil pair (as `row_scalar`: pi.gas != pj.gas)
        let cross = GAS != pj.gas;
        // m_B S_AB, in volume form for a gas–soil pair (as `row_scalar`)
        let ms_gas = pj.m * (pi.pr2 + pj.pr2 + visc);
        let ms_cross = (pi.pv2 + pj.pv2).mul_add(inv_mi, pj.m * visc);
        let ms = if cross { ms_cross } else { ms_gas };
        // Ĝ_AB = ½ F (M_A⁻ᵀ + M_B⁻ᵀ) x_AB for a gas–gas pair, F M_gas⁻ᵀ x_AB for a gas–soil
        // one; a_A −= m_B S_AB Ĝ_AB
        let hf = half * f;
        let mut gp = [zero; D];
        for r in 0..D {
            let g_gas = (mix[r] + mjx[r]) * hf;
            let g_cross = if GAS { mix[r] * f } else { mjx[r] * f };
            gp[r] = if cross { g_cross } else { g_gas };
            s.acc[r][l] = (-gp[r]).mul_add(ms, s.acc[r][l]);
        }
        if GAS {
            let mut vg = zero;
            let mut w = zero;
            for c in 0..D {
                vg = vij[c].mul_add(mix[c], vg);
                w = vij[c].mul_add(gp[c], w);
            }
            // V_B v_AB·∇̃_A W_AB, ∇̃_A W = F M_A⁻ᵀ x_AB
            s.drho[l] = pj.vol.mul_add(vg * f, s.drho[l]);
            let ew = if pj.gas {
                pj.m * half.mul_add(visc, pi.pr2)
            } else {
                k.soil_share * ms
            };
            s.de[l] = ew.mul_add(w, s.de[l]);
            if k.cond > zero && pj.gas {
                let (term, coefficient) = {
                    let ((p_i, e_i), (p_j, e_j)) =
                        (*row.pe.get_unchecked(row.i), *row.pe.get_unchecked(j));
                    conduction(k, pj.m, e_i - e_j, rhobar, vdotx, r2, f, p_i - p_j)
                };
                s.de[l] += term;
                s.diag[l] += coefficient;
            }
        }
    }
}
