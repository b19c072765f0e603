//! SPH rates (docs/method.md §4): corrected gradient (16)–(17), continuity (18) in volume form,
//! momentum (19) and energy (20) with a pair-antisymmetric gradient, Monaghan viscosity.
//!
//! Each particle's rates are a gather over its own row of the neighbour list, so the result
//! is the same for any number of threads. Soil particles seen as SPH (pair coupling, docs/method.md
//! §5.2) have rows listing the gas particles that see them; they receive the exact reaction of
//! each pair force and no density or energy rate.

use crate::coupling::Coupling;
use crate::linalg::{inverse, min_singular_value, Matrix, Vector};
use crate::neighbour::NeighbourList;
use crate::particles::Kind;
use crate::real::Real;
use crate::simd::SimdLevel;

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
    /// α_u of the artificial conductivity between gas particles (Price 2008; 0: none, the
    /// paper's scheme).
    pub conductivity: T,
    /// The conductivity's signal speed.
    pub conductivity_signal: ConductivitySignal,
    /// The viscosity switch (docs/method.md §4.7b; `None`: α and β constant, the paper's
    /// scheme). Its α_max is `alpha`.
    pub switch: Option<crate::sph::ViscositySwitch<T>>,
    /// Steps between Shepard density filters (docs/method.md §4.4b; 0: none, the paper's
    /// scheme).
    pub shepard_steps: u64,
}

/// The signal speed v_sig of the artificial conductivity (docs/method.md, "Artificial
/// conductivity").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ConductivitySignal {
    /// v_sig = |v_AB · x̂_AB| (Wadsley, Veeravalli & Couchman 2008; Price et al. 2018): acts
    /// where the flow converges or diverges, at shocks and walls.
    #[default]
    Velocity,
    /// v_sig = (|p_A − p_B|/ρ̄_AB)^{1/2} (Price 2008): acts at pressure jumps, not at
    /// contact discontinuities in pressure equilibrium.
    Pressure,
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
    /// The artificial conductivity's coefficient of −e_A in de/dt (gas only; 0 without the
    /// conductivity): D_A = Σ_B m_B α_u v_sig |x̂_AB·∇_A W_AB|/ρ̄_AB, so that the explicit
    /// conduction step stays monotone for dt D_A ≤ 1 (docs/method.md §4.7a).
    pub conduction: T,
}

impl<T: Real, const D: usize> Default for SphRate<T, D> {
    fn default() -> Self {
        Self {
            acc: Vector::<T, D>::zeros(),
            drho: T::zero(),
            de: T::zero(),
            conduction: T::zero(),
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
    /// Specific internal energies (the predicted e at the new time level; read by the
    /// artificial conductivity only).
    pub e: &'a [T],
    /// Each particle's viscosity α (the case's α without the viscosity switch).
    pub alpha: &'a [T],
}

/// The fields of one particle that a neighbour's row reads, packed so that a gather touches
/// two cache lines (one in f32; aligned to a line), and V = m/ρ and p/ρ² are formed once per
/// particle, not once per pair. What only the artificial conductivity reads is apart, in
/// [`SphWork`]'s `pe`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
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
    c: T,
    rho: T,
    /// The particle's viscosity α and β = β_case α/α_case (the viscosity switch; the case's
    /// α and β exactly without it).
    alpha: T,
    beta: T,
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
            c: T::zero(),
            rho: T::zero(),
            alpha: T::zero(),
            beta: T::zero(),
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
///
/// The per-particle arrays cover only the *active range*: the particles from the lowest to
/// the highest index that has a row or is listed in one (in a blast the charge and the soil
/// around it, not the whole half-space); within them the local index is the particle's
/// index less the range's start.
pub struct SphWork<T: Real, const D: usize> {
    /// M_A⁻ᵀ of the active range (identity where not corrected), after [`Self::prepare`];
    /// [`Self::correction`] reads it by particle index.
    minv_t: Vec<Matrix<T, D>>,
    /// The active range's first particle and its end, after [`Self::prepare`].
    range: (usize, usize),
    /// Kernel factors of the entries inside the support, compacted to the front of each
    /// row's range of the list.
    fac: Vec<T>,
    /// The neighbour of each `fac` entry (local index).
    nbr: Vec<u32>,
    /// Number of entries of each row inside the support (a Verlet skin lists more).
    live: Vec<u32>,
    /// `true` for a gas particle whose M was not inverted (σ_min(M) < guard).
    guarded: Vec<bool>,
    /// Position and smoothing length (the support test reads only these).
    xh: Vec<(Vector<T, D>, T)>,
    part: Vec<Packed<T, D>>,
    /// Pressure and specific internal energy (the artificial conductivity; empty without it).
    pe: Vec<(T, T)>,
}

impl<T: Real, const D: usize> Default for SphWork<T, D> {
    fn default() -> Self {
        Self {
            minv_t: Vec::new(),
            range: (0, 0),
            fac: Vec::new(),
            nbr: Vec::new(),
            live: Vec::new(),
            guarded: Vec::new(),
            xh: Vec::new(),
            part: Vec::new(),
            pe: Vec::new(),
        }
    }
}

impl<T: Real, const D: usize> SphWork<T, D> {
    /// Bytes held by the work arrays.
    pub fn heap_bytes(&self) -> usize {
        use crate::sim::vec_bytes;
        vec_bytes(&self.minv_t)
            + vec_bytes(&self.fac)
            + vec_bytes(&self.nbr)
            + vec_bytes(&self.live)
            + vec_bytes(&self.guarded)
            + vec_bytes(&self.xh)
            + vec_bytes(&self.part)
            + vec_bytes(&self.pe)
    }

    /// M⁻ᵀ by particle index after [`Self::prepare`], to read or replace (the step's hooks).
    pub fn correction(&mut self) -> Correction<'_, T, D> {
        Correction {
            base: self.range.0,
            minv_t: &mut self.minv_t,
        }
    }

    /// The number of directed entries inside the support after the last [`Self::prepare`]
    /// (the pairs [`Self::rates`] evaluates, each counted from both ends).
    pub fn inside_entries(&self) -> usize {
        self.live.iter().map(|&k| k as usize).sum()
    }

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
        assert!(s.v.len() == n && s.mass.len() == n && s.rho.len() == n);
        assert!(s.p.len() == n && s.c.len() == n && s.h.len() == n && s.kind.len() == n);
        assert_eq!(s.e.len(), n);
        assert_eq!(s.alpha.len(), n);
        let (lo, hi) = active_range(list);
        assert!(hi <= n, "neighbour index out of range");
        self.range = (lo, hi);
        let m = hi - lo;
        self.minv_t.resize(m, Matrix::<T, D>::identity());
        self.part.resize(m, Packed::zero());
        let (alpha, beta) = (params.alpha, params.beta);
        crate::exec::for_each_mut(&mut self.part, |k, o| {
            let i = lo + k;
            let rho = s.rho[i];
            let vol = s.mass[i] / rho;
            // β_A = β α_A/α: exactly β where α_A = α (α_A/α is then exactly 1)
            let beta_i = if alpha > T::zero() {
                beta * (s.alpha[i] / alpha)
            } else {
                beta
            };
            *o = Packed {
                x: s.x[i],
                v: s.v[i],
                h: s.h[i],
                m: s.mass[i],
                vol,
                pr2: s.p[i] / (rho * rho),
                pv2: s.p[i] * vol * vol,
                c: s.c[i],
                rho,
                alpha: s.alpha[i],
                beta: beta_i,
                gas: s.kind[i] == Kind::Gas,
            };
        });
        self.pe.clear();
        if params.conductivity > T::zero() {
            self.pe.resize(m, (T::zero(), T::zero()));
            crate::exec::for_each_mut(&mut self.pe, |k, o| *o = (s.p[lo + k], s.e[lo + k]));
        }
        self.xh.resize(m, (Vector::<T, D>::zeros(), T::zero()));
        crate::exec::for_each_mut(&mut self.xh, |k, o| *o = (s.x[lo + k], s.h[lo + k]));
        self.live.resize(m, 0);
        self.guarded.resize(m, false);
        self.fac.resize(list.len(), T::zero());
        self.nbr.resize(list.len(), 0);
        let (part, xh) = (&self.part, &self.xh);
        let fac = RowsPtr(self.fac.as_mut_ptr());
        let nbr = RowsPtr(self.nbr.as_mut_ptr());
        let (fac, nbr) = (&fac, &nbr);
        // the kernel factor of every entry, each pair's once (its mirror is the reverse entry)
        let mirror = list.mirror();
        crate::exec::for_each_mut(&mut self.live, |k, _| {
            let i = lo + k;
            // SAFETY: fac has the list's length, every index lies in lo..hi (active_range)
            // and hi ≤ n was checked above, and by kernel_row's rule no two rows write the
            // same entry
            unsafe {
                kernel_row(
                    xh,
                    &list.index,
                    mirror,
                    (k, lo, list.offsets[i], list.offsets[i + 1]),
                    fac.0,
                )
            };
        });
        let lists = (&mut self.minv_t, &mut self.live, &mut self.guarded);
        crate::exec::for_each_mut3(lists.0, lists.1, lists.2, |k, m_out, live, guarded| {
            *m_out = Matrix::<T, D>::identity();
            *live = 0;
            *guarded = false;
            let i = lo + k;
            let (a, b) = (list.offsets[i], list.offsets[i + 1]);
            if a == b {
                return;
            }
            let row = &list.index[a..b];
            // SAFETY: a..b is row i's own range of the entry buffers (length list.len()); the
            // kernel pass above has finished writing them.
            let (f_row, n_row) = unsafe {
                (
                    std::slice::from_raw_parts_mut(fac.0.add(a), b - a),
                    std::slice::from_raw_parts_mut(nbr.0.add(a), b - a),
                )
            };
            let corr = params.corrected_gradient && part[k].gas;
            let pr = PrepRow {
                xh,
                part,
                row,
                i: k,
                base: lo,
            };
            // SAFETY: every index lies in lo..hi (active_range), f_row and n_row have the
            // row's length; the SIMD paths run only at a level ≤ detected()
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
    /// the last [`Self::prepare`]), into `out` resized to the active range ([`Self::range`]):
    /// `out[k]` holds particle `range().0 + k`, and a particle outside it has zero rates
    /// ([`SphRate::default`]; [`rate_of`] reads by particle index):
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
    /// - artificial conductivity between gas particles (Price 2008), with α_u > 0:
    ///   ė_A += Σ_B m_B α_u v_sig (e_A − e_B)/ρ̄_AB x̂_AB·∇_A W_AB, the plain ∇W (so each pair's
    ///   flux is exactly antisymmetric and Σ m e is unchanged by it);
    ///   v_sig x̂·∇W = |v_AB·x_AB| F_AB for the velocity signal.
    ///
    /// Monaghan viscosity: Π_AB = (−α_AB c̄ μ + β_AB μ²)/ρ̄ for v_AB·x_AB < 0,
    /// μ = h v_AB·x_AB/(r² + εh²), α_AB and β_AB the pair means of the particles' α and β
    /// (the case's α and β without the viscosity switch).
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
        coupling: Coupling,
        out: &mut Vec<SphRate<T, D>>,
    ) {
        self.rates_at(crate::simd::active(), list, params, coupling, out);
    }

    /// The active range lo..hi of the last [`Self::prepare`] (see [`SphWork`]).
    pub fn range(&self) -> (usize, usize) {
        self.range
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
        coupling: Coupling,
        out: &mut Vec<SphRate<T, D>>,
    ) {
        let level = level.min(crate::simd::detected());
        let n = list.rows();
        let (lo, hi) = self.range;
        let m = hi - lo;
        assert!(hi <= n, "prepare() was given another list");
        out.resize(m, SphRate::default());
        assert!(self.part.len() == m && self.minv_t.len() == m && self.live.len() == m);
        assert_eq!(self.fac.len(), list.len());
        assert!(
            (0..m)
                .all(|k| list.offsets[lo + k] + self.live[k] as usize <= list.offsets[lo + k + 1]),
            "prepare() was given another list"
        );
        // share of a gas–soil pair's work the gas takes (docs/method.md §5.3)
        let soil_share = coupling.gas_work_share::<T>();
        let (part, minv, pe) = (&self.part, &self.minv_t, &self.pe);
        assert!(params.conductivity <= T::zero() || pe.len() == m);
        let (fac, nbr, live) = (&self.fac, &self.nbr, &self.live);
        let consts = Consts {
            eps: params.epsilon,
            soil_share,
            cond: params.conductivity,
            cond_velocity: params.conductivity_signal == ConductivitySignal::Velocity,
        };
        crate::exec::for_each_mut(out, |k, o| {
            *o = SphRate::default();
            let i = lo + k;
            let a = list.offsets[i];
            let b = a + live[k] as usize;
            if a == b {
                return;
            }
            let row = Row {
                part,
                minv,
                pe,
                f: &fac[a..b],
                j: &nbr[a..b],
                i: k,
            };
            // SAFETY: prepare() stored every neighbour as a local index < m = part.len() =
            // minv.len(); the SIMD paths run only at a level ≤ detected() (lowered above)
            let (acc, drho, de, conduction) = unsafe { row_level(level, &row, &consts) };
            o.acc = acc;
            if part[k].gas {
                o.drho = part[k].rho * drho;
                o.de = de;
                o.conduction = conduction;
            }
        });
    }
}

/// The index range lo..hi of the particles a list's sums touch: every particle with a
/// non-empty row and every particle listed (the smallest and largest entry of the whole
/// list, so that the unchecked gathers need no sorted rows); (0, 0) for a list without
/// entries.
fn active_range(list: &NeighbourList) -> (usize, usize) {
    let (mut lo, mut hi) = (usize::MAX, 0);
    for (i, w) in list.offsets.windows(2).enumerate() {
        if w[0] < w[1] {
            lo = lo.min(i);
            hi = hi.max(i + 1);
        }
    }
    if hi == 0 {
        return (0, 0);
    }
    let (jmin, jmax) = list
        .index
        .iter()
        .fold((u32::MAX, 0), |(a, b), &j| (a.min(j), b.max(j)));
    (lo.min(jmin as usize), hi.max(jmax as usize + 1))
}

mod prepare;
mod rows;
#[cfg(test)]
mod tests;

use prepare::{kernel_row, prep_level, PrepRow};
use rows::{row_level, Consts, Row};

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
    for (i, o) in out.iter_mut().enumerate() {
        *o = w.correction().get(i);
    }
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
    coupling: Coupling,
    out: &mut [SphRate<T, D>],
) {
    let mut w = SphWork::default();
    w.prepare(s, list, params);
    let mut c = w.correction();
    for (i, m) in minv_t.iter().enumerate() {
        c.set(i, *m);
    }
    let mut local = Vec::new();
    w.rates(list, params, coupling, &mut local);
    let lo = w.range().0;
    for (i, o) in out.iter_mut().enumerate() {
        *o = rate_of(&local, lo, i);
    }
}

/// The rates of particle `i` in the output of [`SphWork::rates`] for the active range
/// starting at `lo` (zero outside it).
#[inline]
pub fn rate_of<T: Real, const D: usize>(
    out: &[SphRate<T, D>],
    lo: usize,
    i: usize,
) -> SphRate<T, D> {
    i.checked_sub(lo)
        .and_then(|k| out.get(k))
        .copied()
        .unwrap_or_default()
}

/// The correction matrices M⁻ᵀ of a [`SphWork`] by particle index, for the step's hooks (a
/// distributed run's ghost exchange, the images of symmetry planes). Outside the active
/// range M⁻ᵀ reads as the identity and a write is dropped: a particle there has no row and
/// is in none, so no rate reads its M⁻ᵀ.
pub struct Correction<'a, T: Real, const D: usize> {
    base: usize,
    minv_t: &'a mut [Matrix<T, D>],
}

impl<T: Real, const D: usize> Correction<'_, T, D> {
    /// M⁻ᵀ of particle `i`.
    pub fn get(&self, i: usize) -> Matrix<T, D> {
        i.checked_sub(self.base)
            .and_then(|k| self.minv_t.get(k))
            .copied()
            .unwrap_or_else(Matrix::<T, D>::identity)
    }

    /// Sets M⁻ᵀ of particle `i` (dropped outside the active range).
    pub fn set(&mut self, i: usize, m: Matrix<T, D>) {
        if let Some(slot) = i
            .checked_sub(self.base)
            .and_then(|k| self.minv_t.get_mut(k))
        {
            *slot = m;
        }
    }
}
