//! SPH rates (docs/method.md §4): corrected gradient (16)–(17), continuity (18) in volume form,
//! momentum (19) and energy (20) with a pair-antisymmetric gradient, Monaghan viscosity.
//!
//! Each particle's rates are a gather over its own row of the neighbour list, so the result
//! is the same for any number of threads. Soil particles seen as SPH (pair coupling, docs/method.md
//! §5.2) have rows listing the gas particles that see them; they receive the exact reaction of
//! each pair force and no density or energy rate.

use crate::linalg::{inverse, min_singular_value, Matrix, Vector};
use crate::neighbour::NeighbourList;
use crate::particles::Kind;
use crate::real::Real;
use crate::simd::SimdLevel;
use crate::sph::kernel;

/// Parameters of the SPH discretisation.
#[derive(Clone, Copy, Debug)]
pub struct SphParams<T> {
    /// Monaghan viscosity α (linear term).
    pub alpha: T,
    /// Monaghan viscosity β (quadratic term).
    pub beta: T,
    /// ε in μ_AB = h v·x / (r² + ε h²).
    pub epsilon: T,
    /// Use the corrected gradient M⁻ᵀ ∇W (16)–(17).
    pub corrected_gradient: bool,
    /// Fall back to the plain gradient where σ_min(M) is below this.
    pub guard: T,
    /// h = η (m/ρ)^{1/D}.
    pub eta: T,
}

/// The rates of one particle.
#[derive(Clone, Copy, Debug)]
pub struct SphRate<T: Real, const D: usize> {
    /// Acceleration from SPH pair forces.
    pub acc: Vector<T, D>,
    /// dρ/dt (gas only).
    pub drho: T,
    /// de/dt (gas only).
    pub de: T,
}

impl<T: Real, const D: usize> Default for SphRate<T, D> {
    fn default() -> Self {
        Self {
            acc: Vector::<T, D>::zeros(),
            drho: T::zero(),
            de: T::zero(),
        }
    }
}

/// Read-only particle fields the SPH kernels need.
pub struct SphView<'a, T: Real, const D: usize> {
    /// Current positions.
    pub x: &'a [Vector<T, D>],
    /// Velocities (the predicted v at the new time level).
    pub v: &'a [Vector<T, D>],
    /// Masses.
    pub mass: &'a [T],
    /// Densities (PD particles: ρ⁰/J, Eq. 23).
    pub rho: &'a [T],
    /// Pressures (PD particles: Eq. 24).
    pub p: &'a [T],
    /// Sound speeds.
    pub c: &'a [T],
    /// Smoothing lengths.
    pub h: &'a [T],
    /// Particle kinds.
    pub kind: &'a [Kind],
}

/// The fields of one particle that a neighbour's row reads, packed so that a gather touches
/// one or two cache lines (V = m/ρ and p/ρ² are formed once per particle, not once per pair).
#[derive(Clone, Copy, Debug)]
struct Packed<T: Real, const D: usize> {
    x: Vector<T, D>,
    v: Vector<T, D>,
    h: T,
    m: T,
    /// V = m/ρ.
    vol: T,
    /// p/ρ².
    pr2: T,
    /// p V², the pressure weight of a gas–soil pair (volume form).
    pv2: T,
    /// 1/m.
    inv_m: T,
    c: T,
    rho: T,
    gas: bool,
}

impl<T: Real, const D: usize> Packed<T, D> {
    fn zero() -> Self {
        Self {
            x: Vector::<T, D>::zeros(),
            v: Vector::<T, D>::zeros(),
            h: T::zero(),
            m: T::zero(),
            vol: T::zero(),
            pr2: T::zero(),
            pv2: T::zero(),
            inv_m: T::zero(),
            c: T::zero(),
            rho: T::zero(),
            gas: false,
        }
    }
}

/// A raw pointer to the per-entry buffer, written row by row from the parallel loop.
struct RowsPtr<T>(*mut T);
// SAFETY: every row index i writes only its own range offsets[i]..offsets[i + 1], and the
// ranges of different rows are disjoint.
unsafe impl<T: Send> Sync for RowsPtr<T> {}
unsafe impl<T: Send> Send for RowsPtr<T> {}

/// The reusable state of the SPH rate evaluation: the gathered particle fields, the kernel
/// factor F_AB = (∂W/∂r)/r of every list entry (so that ∇_A W_AB = F_AB x_AB), and the
/// correction matrices M_A⁻ᵀ (17). Kept between steps, so an evaluation allocates nothing
/// once the sizes have settled.
pub struct SphWork<T: Real, const D: usize> {
    /// M_A⁻ᵀ of every particle (identity where not corrected), after [`Self::prepare`].
    pub minv_t: Vec<Matrix<T, D>>,
    /// Kernel factors of the entries inside the support, compacted to the front of each
    /// row's range of the list.
    fac: Vec<T>,
    /// The neighbour index of each `fac` entry.
    nbr: Vec<u32>,
    /// Number of entries of each row inside the support (a Verlet skin lists more).
    live: Vec<u32>,
    /// `true` for a gas particle whose M was not inverted (σ_min(M) < guard).
    guarded: Vec<bool>,
    /// Position and smoothing length (the support test reads only these).
    xh: Vec<(Vector<T, D>, T)>,
    part: Vec<Packed<T, D>>,
}

impl<T: Real, const D: usize> Default for SphWork<T, D> {
    fn default() -> Self {
        Self {
            minv_t: Vec::new(),
            fac: Vec::new(),
            nbr: Vec::new(),
            live: Vec::new(),
            guarded: Vec::new(),
            xh: Vec::new(),
            part: Vec::new(),
        }
    }
}

impl<T: Real, const D: usize> SphWork<T, D> {
    /// Gathers the particle fields, forms the kernel factor of every entry and the correction
    /// matrices: M_A = Σ_B (x_B − x_A) ⊗ ∇_A W_AB V_B (17) = −Σ_B F_AB V_B x_AB ⊗ x_AB is
    /// symmetric, so only its upper triangle is summed; ∇̃ = M⁻ᵀ∇W (docs/method.md §4.3: the printed
    /// (16), −M⁻¹∇W, has the wrong sign and transpose). Where σ_min(M) < guard: (tr M / D)⁻¹ I,
    /// the kernel-deficiency normalisation without the ill-conditioned inverse (the plain
    /// gradient when tr M / D < [`GUARD_MIN_TRACE`]); for a soil particle the identity.
    /// Returns the number of guarded gas particles.
    ///
    /// Runs at [`crate::simd::active`]; see [`Self::prepare_at`].
    pub fn prepare(
        &mut self,
        s: &SphView<T, D>,
        list: &NeighbourList,
        params: &SphParams<T>,
    ) -> usize {
        self.prepare_at(crate::simd::active(), s, list, params)
    }

    /// [`Self::prepare`] at a given SIMD level (lowered to [`crate::simd::detected`]; scalar
    /// without the `simd` feature). The kernel factors and the entries kept are bitwise the
    /// same at every level; M is summed in lanes at the SIMD levels (round-off).
    pub fn prepare_at(
        &mut self,
        level: SimdLevel,
        s: &SphView<T, D>,
        list: &NeighbourList,
        params: &SphParams<T>,
    ) -> usize {
        let level = level.min(crate::simd::detected());
        let n = s.x.len();
        assert_eq!(list.rows(), n, "one neighbour row per particle");
        assert!(
            list.index.iter().all(|&j| (j as usize) < n),
            "neighbour index out of range"
        );
        assert!(s.v.len() == n && s.mass.len() == n && s.rho.len() == n);
        assert!(s.p.len() == n && s.c.len() == n && s.h.len() == n && s.kind.len() == n);
        self.part.resize(n, Packed::zero());
        crate::exec::for_each_mut(&mut self.part, |i, o| {
            let rho = s.rho[i];
            let vol = s.mass[i] / rho;
            *o = Packed {
                x: s.x[i],
                v: s.v[i],
                h: s.h[i],
                m: s.mass[i],
                vol,
                pr2: s.p[i] / (rho * rho),
                pv2: s.p[i] * vol * vol,
                inv_m: T::one() / s.mass[i],
                c: s.c[i],
                rho,
                gas: s.kind[i] == Kind::Gas,
            };
        });
        self.xh.resize(n, (Vector::<T, D>::zeros(), T::zero()));
        crate::exec::for_each_mut(&mut self.xh, |i, o| *o = (s.x[i], s.h[i]));
        self.minv_t.resize(n, Matrix::<T, D>::identity());
        self.live.resize(n, 0);
        self.guarded.resize(n, false);
        self.fac.resize(list.len(), T::zero());
        self.nbr.resize(list.len(), 0);
        let (part, xh) = (&self.part, &self.xh);
        let fac = RowsPtr(self.fac.as_mut_ptr());
        let nbr = RowsPtr(self.nbr.as_mut_ptr());
        let (fac, nbr) = (&fac, &nbr);
        let lists = (&mut self.minv_t, &mut self.live, &mut self.guarded);
        crate::exec::for_each_mut3(lists.0, lists.1, lists.2, |i, m_out, live, guarded| {
            *m_out = Matrix::<T, D>::identity();
            *live = 0;
            *guarded = false;
            let (a, b) = (list.offsets[i], list.offsets[i + 1]);
            if a == b {
                return;
            }
            let row = &list.index[a..b];
            // SAFETY: a..b is row i's own range of the entry buffers (length list.len()).
            let (f_row, n_row) = unsafe {
                (
                    std::slice::from_raw_parts_mut(fac.0.add(a), b - a),
                    std::slice::from_raw_parts_mut(nbr.0.add(a), b - a),
                )
            };
            let corr = params.corrected_gradient && part[i].gas;
            let pr = PrepRow { xh, part, row, i };
            // SAFETY: every index was checked < n above, f_row and n_row have the row's
            // length; the SIMD paths run only at a level ≤ detected()
            let (k, mut m) = unsafe { prep_level(level, &pr, corr, f_row, n_row) };
            *live = k as u32;
            if !corr {
                return;
            }
            for a in 0..D {
                for b in 0..a {
                    m[(a, b)] = m[(b, a)];
                }
            }
            if min_singular_value(&m) >= params.guard {
                if let Some(inv) = inverse(&m) {
                    *m_out = inv.transpose();
                }
            } else {
                *guarded = true;
                // Guarded: normalise by the mean eigenvalue of M instead of inverting it. The
                // plain gradient (the identity) fails where the support is deficient rather
                // than lopsided: in the hot, rarefied centre of a 3D Sedov blast M ≈ 0.15–0.24 I,
                // so the plain gradient under-estimates the forces and ∇·v there 4–7-fold; the
                // centre kept 25–47 % of the blast energy (exact: ≈ 7 %) and the shock radius
                // error grew with refinement (−5.3 % at Δx = 1/36, −7.7 % at 1/48).
                let tr = m.trace() / T::count(D);
                if tr > T::lit(GUARD_MIN_TRACE) {
                    *m_out = Matrix::<T, D>::identity() * (T::one() / tr);
                }
            }
        });
        self.guarded.iter().filter(|&&g| g).count()
    }

    /// The SPH rates of every particle with a row in `list` (the list and fields given to
    /// the last [`Self::prepare`]):
    /// - continuity ρ̇_A = ρ_A Σ_B V_B (v_A − v_B)·∇̃_A W_AB, V_B = m_B/ρ_B (docs/method.md §4.4);
    /// - momentum a_A = −Σ_B m_B (p_A/ρ_A² + p_B/ρ_B² + Π_AB) Ĝ_AB (19), with the
    ///   pair-antisymmetric Ĝ_AB = ½(M_A⁻ᵀ + M_B⁻ᵀ) ∇_A W_AB, so Σ m a = 0 to round-off;
    /// - energy ė_A = Σ_B m_B (p_A/ρ_A² + ½Π_AB)(v_A − v_B)·Ĝ_AB for gas–gas pairs (the pair
    ///   sum of this is the symmetric (20), so Σ m (e + ½v²) is conserved exactly by the
    ///   semi-discrete equations, and an expanding particle's e falls as −p dV/m); for a
    ///   gas–soil pair the gas takes the whole pair work m_B S_AB (v_A − v_B)·Ĝ_AB (docs/method.md §5.3;
    ///   half of it under the paper's literal coupling, where the soil does not receive the
    ///   reaction);
    /// - a gas–soil pair weighs the pressures in volume form, m_B S_AB =
    ///   (p_A V_A² + p_B V_B²)/m_A + m_B Π_AB, with the gas particle's corrected gradient
    ///   Ĝ_AB = M_gas⁻ᵀ ∇_A W_AB seen from both ends (the soil has no M): at equal pressure it
    ///   weighs what a gas–gas pair does whatever the density jump, so a gas next to soil at
    ///   its pressure is at rest to round-off (ARCHITECTURE.md).
    ///
    /// Monaghan viscosity: Π_AB = (−α c̄ μ + β μ²)/ρ̄ for v_AB·x_AB < 0,
    /// μ = h v_AB·x_AB/(r² + εh²).
    ///
    /// With ∇_A W_AB = F_AB x_AB, M_A⁻ᵀ ∇W = F_AB (M_A⁻ᵀ x_AB): two mat-vecs and no
    /// division per pair, except in Π_AB for an approaching pair (the scalar level; the SIMD
    /// levels form Π_AB on every lane and keep it where v_AB·x_AB < 0).
    ///
    /// Runs at [`crate::simd::active`]; see [`Self::rates_at`].
    pub fn rates(
        &self,
        list: &NeighbourList,
        params: &SphParams<T>,
        paper_coupling: bool,
        out: &mut [SphRate<T, D>],
    ) {
        self.rates_at(crate::simd::active(), list, params, paper_coupling, out);
    }

    /// [`Self::rates`] at a given SIMD level (lowered to [`crate::simd::detected`]; scalar
    /// without the `simd` feature). The scalar level sums each row in list order, one pair
    /// after the other; the SIMD levels in lanes of 4–16 entries with fused multiply-adds
    /// (see `row_lanes`), so they agree with it to round-off. At every level a particle's
    /// rates depend only on its row, not on the number of threads.
    pub fn rates_at(
        &self,
        level: SimdLevel,
        list: &NeighbourList,
        params: &SphParams<T>,
        paper_coupling: bool,
        out: &mut [SphRate<T, D>],
    ) {
        let level = level.min(crate::simd::detected());
        let n = self.part.len();
        assert!(out.len() == n && self.minv_t.len() == n && list.rows() == n);
        assert!(self.live.len() == n && self.fac.len() == list.len());
        assert!(
            (0..n).all(|i| list.offsets[i] + self.live[i] as usize <= list.offsets[i + 1]),
            "prepare() was given another list"
        );
        let half = T::lit(0.5);
        // share of a gas–soil pair's work the gas takes: all of it (pair coupling, docs/method.md §5.3)
        // or half, as the symmetric (20) reads (the paper's literal coupling)
        let soil_share = if paper_coupling { half } else { T::one() };
        let (part, minv) = (&self.part, &self.minv_t);
        let (fac, nbr, live) = (&self.fac, &self.nbr, &self.live);
        let k = Consts {
            alpha: params.alpha,
            beta: params.beta,
            eps: params.epsilon,
            soil_share,
        };
        crate::exec::for_each_mut(out, |i, o| {
            *o = SphRate::default();
            let a = list.offsets[i];
            let b = a + live[i] as usize;
            if a == b {
                return;
            }
            let row = Row {
                part,
                minv,
                f: &fac[a..b],
                j: &nbr[a..b],
                i,
            };
            // SAFETY: prepare() checked every neighbour index < n = part.len() = minv.len();
            // the SIMD paths run only at a level ≤ detected() (lowered above)
            let (acc, drho, de) = unsafe { row_level(level, &row, &k) };
            o.acc = acc;
            if part[i].gas {
                o.drho = part[i].rho * drho;
                o.de = de;
            }
        });
    }
}

/// One row of the kernel-factor and correction-matrix pass of [`SphWork::prepare`].
struct PrepRow<'a, T: Real, const D: usize> {
    xh: &'a [(Vector<T, D>, T)],
    part: &'a [Packed<T, D>],
    row: &'a [u32],
    i: usize,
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
unsafe fn prep_level<T: Real, const D: usize>(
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

/// The per-call constants of the rates loop.
#[derive(Clone, Copy)]
struct Consts<T> {
    alpha: T,
    beta: T,
    eps: T,
    /// Share of a gas–soil pair's work the gas takes.
    soil_share: T,
}

/// One row of the rates loop: the particle, its in-support entries (F_AB, B) and the
/// gathered fields.
struct Row<'a, T: Real, const D: usize> {
    part: &'a [Packed<T, D>],
    minv: &'a [Matrix<T, D>],
    f: &'a [T],
    j: &'a [u32],
    i: usize,
}

/// Σ_B of the momentum (19), continuity and energy (20) sums of one row at `level`
/// (continuity not yet multiplied by ρ_A): the scalar loop, or the lane loop of
/// [`row_lanes`] compiled for AVX2 / AVX-512.
///
/// # Safety
/// Every neighbour index of the row and `row.i` index `row.part` and `row.minv`; `level`
/// does not exceed [`crate::simd::detected`].
#[inline(always)]
unsafe fn row_level<T: Real, const D: usize>(
    level: SimdLevel,
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T) {
    debug_assert!(level <= crate::simd::detected());
    match level {
        #[cfg(all(feature = "simd", target_arch = "x86_64"))]
        SimdLevel::Avx512 => row_avx512(row, k),
        #[cfg(all(feature = "simd", target_arch = "x86_64"))]
        SimdLevel::Avx2 => row_avx2(row, k),
        _ => row_scalar(row, k),
    }
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
unsafe fn row_avx2<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T) {
    // SAFETY: the caller's contract (row_level): indices in range, AVX2 + FMA present
    row_lanes_gas::<T, D, 4, 8>(row, k)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn row_avx512<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T) {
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
) -> (Vector<T, D>, T, T) {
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

/// The scalar rates loop of one row (see [`SphWork::rates`]): the pairs in row order, each
/// product rounded.
///
/// # Safety
/// As [`row_level`].
#[inline(always)]
unsafe fn row_scalar<T: Real, const D: usize>(
    row: &Row<'_, T, D>,
    k: &Consts<T>,
) -> (Vector<T, D>, T, T) {
    let half = T::lit(0.5);
    let (alpha, beta, eps, soil_share) = (k.alpha, k.beta, k.eps, k.soil_share);
    let (part, minv) = (row.part, row.minv);
    let pi = *part.get_unchecked(row.i);
    let mi = *minv.get_unchecked(row.i);
    let mut acc = Vector::<T, D>::zeros();
    let mut drho = T::zero();
    let mut de = T::zero();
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
            (-alpha * cbar * mu + beta * mu * mu) / rhobar
        } else {
            T::zero()
        };
        // m_B S_AB; a gas–soil pair weighs the pressures in volume form,
        // (p_A V_A² + p_B V_B²)/m_A: at equal pressures the same pair weight as a gas–gas
        // pair whatever the density jump
        let ms = if cross {
            (pi.pv2 + pj.pv2) * pi.inv_m + pj.m * visc
        } else {
            pj.m * (pi.pr2 + pj.pr2 + visc)
        };
        acc -= gpair * ms;
        if pi.gas {
            drho += pj.vol * vij.dot(&gi);
            let w = vij.dot(&gpair);
            if pj.gas {
                de += pj.m * (pi.pr2 + half * visc) * w;
            } else {
                de += soil_share * ms * w;
            }
        }
    }
    (acc, drho, de)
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
) -> (Vector<T, D>, T, T) {
    let zero = T::zero();
    let (part, minv) = (row.part, row.minv);
    let pi = *part.get_unchecked(row.i);
    let mi = *minv.get_unchecked(row.i);
    let mut lanes = Lanes {
        acc: [[zero; W]; D],
        drho: [zero; W],
        de: [zero; W],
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
    let (mut dr, mut e) = (zero, zero);
    for l in 0..W {
        for r in 0..D {
            a[r] += lanes.acc[r][l];
        }
        dr += lanes.drho[l];
        e += lanes.de[l];
    }
    (a, dr, e)
}

/// The per-lane partial sums of [`row_lanes`].
#[cfg(all(feature = "simd", target_arch = "x86_64"))]
struct Lanes<T, const D: usize, const W: usize> {
    acc: [[T; W]; D],
    drho: [T; W],
    de: [T; W],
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
        let pv = (k.beta * mu).mul_add(mu, -k.alpha * cbar * mu) / rhobar;
        let visc = if vdotx < zero { pv } else { zero };
        // a gas–soil pair (as `row_scalar`: pi.gas != pj.gas)
        let cross = GAS != pj.gas;
        // m_B S_AB, in volume form for a gas–soil pair (as `row_scalar`)
        let ms_gas = pj.m * (pi.pr2 + pj.pr2 + visc);
        let ms_cross = (pi.pv2 + pj.pv2).mul_add(pi.inv_m, pj.m * visc);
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
        }
    }
}

/// Below this mean eigenvalue tr(M)/D of a guarded M (an almost isolated particle) the plain
/// gradient is used rather than the tr(M)/D normalisation.
pub const GUARD_MIN_TRACE: f64 = 0.1;

/// M_A⁻ᵀ of the corrected gradient (17) into `out`; see [`SphWork::prepare`]. Returns the
/// number of guarded gas particles. A convenience that allocates its work buffers: the
/// time loop keeps a [`SphWork`] instead.
pub fn correction_matrices<T: Real, const D: usize>(
    s: &SphView<T, D>,
    list: &NeighbourList,
    params: &SphParams<T>,
    out: &mut [Matrix<T, D>],
) -> usize {
    let mut w = SphWork::default();
    let g = w.prepare(s, list, params);
    out.copy_from_slice(&w.minv_t);
    g
}

/// The SPH rates of every particle with a row in `list`, with the given M⁻ᵀ; see
/// [`SphWork::rates`]. A convenience that allocates its work buffers: the time loop keeps a
/// [`SphWork`] instead.
pub fn rates<T: Real, const D: usize>(
    s: &SphView<T, D>,
    list: &NeighbourList,
    minv_t: &[Matrix<T, D>],
    params: &SphParams<T>,
    paper_coupling: bool,
    out: &mut [SphRate<T, D>],
) {
    let mut w = SphWork::default();
    w.prepare(s, list, params);
    w.minv_t.copy_from_slice(minv_t);
    w.rates(list, params, paper_coupling, out);
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::bonds::lattice::Rng;
    use crate::exec::with_threads;
    use crate::simd::supported_levels as levels;

    /// A perturbed lattice of `n`^D particles (spacing 1 mm, positions jittered by ±0.3 Δx),
    /// smoothing lengths 1.0–1.6 Δx, random velocities, densities, pressures and sound
    /// speeds, every 7th particle soil; the brute-force list of all pairs within 1.15 (h_A +
    /// h_B) (so the support test drops a skin of entries).
    struct Set<T: Real, const D: usize> {
        x: Vec<Vector<T, D>>,
        v: Vec<Vector<T, D>>,
        mass: Vec<T>,
        rho: Vec<T>,
        p: Vec<T>,
        c: Vec<T>,
        h: Vec<T>,
        kind: Vec<Kind>,
        list: NeighbourList,
    }

    fn set<T: Real, const D: usize>(n: usize, skin: f64) -> Set<T, D> {
        let dx = 1e-3;
        let total = n.pow(D as u32);
        let mut r = Rng(7);
        let mut x = Vec::new();
        for k in 0..total {
            let mut t = k;
            let mut p = Vector::<T, D>::zeros();
            for c in 0..D {
                p[c] = T::lit(((t % n) as f64 + 0.3 * r.next()) * dx);
                t /= n;
            }
            x.push(p);
        }
        let mut rv = |lo: f64, hi: f64| -> Vec<T> {
            (0..total)
                .map(|_| T::lit(lo + (hi - lo) * 0.5 * (r.next() + 1.0)))
                .collect()
        };
        let h = rv(1.0 * dx, 1.6 * dx);
        let rho = rv(1400.0, 1800.0);
        let p = rv(1e8, 3e9);
        let c = rv(1500.0, 5000.0);
        let vel = rv(-300.0, 300.0);
        let v = (0..total)
            .map(|i| Vector::<T, D>::from_fn(|c, _| vel[(i + 17 * c) % total]))
            .collect();
        let mass = rho.iter().map(|&r| r * T::lit(dx.powi(D as i32))).collect();
        let kind = (0..total)
            .map(|i| if i % 7 == 3 { Kind::Soil } else { Kind::Gas })
            .collect();
        let mut offsets = vec![0];
        let mut index = Vec::new();
        for i in 0..total {
            for j in 0..total {
                let reach = T::lit(skin) * (h[i] + h[j]);
                if j != i && (x[i] - x[j]).norm_squared() < reach * reach {
                    index.push(j as u32);
                }
            }
            offsets.push(index.len());
        }
        Set {
            x,
            v,
            mass,
            rho,
            p,
            c,
            h,
            kind,
            list: NeighbourList { offsets, index },
        }
    }

    /// Guarded count, M⁻ᵀ, rates, live entries per row, and the kept (F, B) of every row.
    type Out<T, const D: usize> = (
        usize,
        Vec<Matrix<T, D>>,
        Vec<SphRate<T, D>>,
        Vec<u32>,
        Vec<(T, u32)>,
    );

    fn eval<T: Real, const D: usize>(
        s: &Set<T, D>,
        level: SimdLevel,
        threads: usize,
        paper: bool,
    ) -> Out<T, D> {
        let view = SphView {
            x: &s.x,
            v: &s.v,
            mass: &s.mass,
            rho: &s.rho,
            p: &s.p,
            c: &s.c,
            h: &s.h,
            kind: &s.kind,
        };
        let params = SphParams {
            alpha: T::lit(1.0),
            beta: T::lit(2.0),
            epsilon: T::lit(0.01),
            corrected_gradient: true,
            guard: T::lit(0.3),
            eta: T::lit(1.3),
        };
        let mut w = SphWork::<T, D>::default();
        let mut out = vec![SphRate::default(); s.x.len()];
        let g = with_threads(Some(threads), || {
            let g = w.prepare_at(level, &view, &s.list, &params);
            w.rates_at(level, &s.list, &params, paper, &mut out);
            g
        });
        let kept = (0..s.x.len())
            .flat_map(|i| {
                let a = s.list.offsets[i];
                (a..a + w.live[i] as usize).map(|e| (w.fac[e], w.nbr[e]))
            })
            .collect();
        (g, w.minv_t.clone(), out, w.live.clone(), kept)
    }

    fn bits<T: Real, const D: usize>(o: &Out<T, D>) -> Vec<u64> {
        let mut b = vec![o.0 as u64];
        for m in &o.1 {
            b.extend(m.iter().map(|x| x.to_f64().to_bits()));
        }
        for r in &o.2 {
            b.extend(r.acc.iter().map(|x| x.to_f64().to_bits()));
            b.push(r.drho.to_f64().to_bits());
            b.push(r.de.to_f64().to_bits());
        }
        b.extend(o.3.iter().map(|&k| k as u64));
        b
    }

    /// Max-norm of a field over the particles.
    fn max_abs<T: Real>(it: impl Iterator<Item = T>) -> f64 {
        it.map(|x| x.to_f64().abs()).fold(0.0, f64::max)
    }

    /// Every SIMD level the CPU has against the scalar level: the same entries kept and
    /// guarded particles, and every rate within `tol` × the field's max-norm; each level
    /// bitwise the same on 1 and 2 threads and with a wider skin in the list.
    fn agree<T: Real, const D: usize>(n: usize, tol: f64) {
        let s = set::<T, D>(n, 1.15);
        // the same particles with a wider skin in the list
        let wide = set::<T, D>(n, 1.4);
        assert!(wide.list.len() > s.list.len());
        for paper in [false, true] {
            let reference = eval(&s, SimdLevel::Scalar, 1, paper);
            assert!(D == 1 || reference.0 > 0, "some particles are guarded");
            let live: usize = reference.3.iter().map(|&k| k as usize).sum();
            assert!(live < s.list.len(), "the support test drops the skin");
            let scale = [
                max_abs(reference.2.iter().flat_map(|r| r.acc.iter().copied())),
                max_abs(reference.2.iter().map(|r| r.drho)),
                max_abs(reference.2.iter().map(|r| r.de)),
            ];
            assert!(scale.iter().all(|&s| s > 0.0));
            for level in levels() {
                let a = eval(&s, level, 1, paper);
                let b = eval(&s, level, 2, paper);
                assert_eq!(
                    bits(&a),
                    bits(&b),
                    "{} D={D} {level:?}: 1 vs 2 threads",
                    T::NAME
                );
                // the skin entries of a list change nothing (a Verlet list is rebuilt at
                // different steps, e.g. after a restart)
                let c = eval(&wide, level, 1, paper);
                assert_eq!(bits(&a), bits(&c), "{} D={D} {level:?}: skin", T::NAME);
                assert_eq!(a.0, reference.0, "guarded count");
                assert_eq!(a.3, reference.3, "entries kept");
                // the kernel factors are bitwise those of the scalar loop
                assert!(
                    a.4 == reference.4,
                    "{} D={D} {level:?}: kernel factors",
                    T::NAME
                );
                let mut worst = [0.0f64; 4];
                for i in 0..s.x.len() {
                    let (p, q) = (&a.2[i], &reference.2[i]);
                    for c in 0..D {
                        let e = (p.acc[c] - q.acc[c]).to_f64().abs() / scale[0];
                        worst[0] = worst[0].max(e);
                    }
                    worst[1] = worst[1].max((p.drho - q.drho).to_f64().abs() / scale[1]);
                    worst[2] = worst[2].max((p.de - q.de).to_f64().abs() / scale[2]);
                    let mn = max_abs(reference.1[i].iter().copied());
                    for (x, y) in a.1[i].iter().zip(reference.1[i].iter()) {
                        worst[3] = worst[3].max((*x - *y).to_f64().abs() / mn);
                    }
                }
                assert!(
                    worst.iter().all(|&w| w <= tol),
                    "{} D={D} {level:?}: acc/drho/de/M⁻ᵀ relative differences {worst:?} > {tol:e}",
                    T::NAME
                );
                if level == SimdLevel::Scalar {
                    assert_eq!(bits(&a), bits(&reference));
                }
            }
        }
    }

    #[test]
    fn simd_and_scalar_sph_rates_agree_on_a_perturbed_set() {
        agree::<f64, 3>(9, 1e-12);
        agree::<f32, 3>(9, 1e-5);
        agree::<f64, 2>(24, 1e-12);
        agree::<f32, 2>(24, 1e-5);
        agree::<f64, 1>(60, 1e-12);
        agree::<f32, 1>(60, 1e-5);
    }
}
