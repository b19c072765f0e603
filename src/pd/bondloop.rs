//! The two bond loops of the PD update in packed form, with explicit SIMD variants chosen at
//! run time (Cargo feature `simd`, [`crate::simd`]).
//!
//! - [`kin_row`]: bond failure (the critical-stretch test of [`super::bond_overstretched`])
//!   and the two kinematic bond sums of a particle, Σ ω V_B (u_B − u_A)⊗ξ (for F, Eq. (9))
//!   and Σ ω V_B (Δu_B − Δu_A)⊗ξ (for ∇Δu, Eq. (44));
//! - [`force_row`]: the force gather of Eq. (25), Σ ω V_B ξ and Σ ω V_B P_B K_B⁻¹ ξ.
//!
//! Both loops read a bond's geometry from a [`GeoEntry`] (ξ, |ξ|², ω V_B ξ; one per entry of
//! the families' geometry table) and the neighbour's fields from one [`Rec`] per particle:
//! (u, Δu, s_c(2 + s_c)) for the kinematics pass (2D + 1 values), P K⁻¹ by columns for the
//! force pass (D² values). A kinematics bond then costs one record load, one record
//! subtraction and D multiply-adds of the record's 2D sum lanes by the broadcast ω V_B ξ_k —
//! each lane is one entry of the sums — instead of 2 × D² scalar products (the force bond:
//! one multiply-add of the record by (ω V ξ_c) spread over the columns); the lanes map onto
//! SSE2 pairs in the scalar build and onto AVX2/AVX-512 registers in the SIMD paths. The
//! kinematics pass's 3 × 2D accumulators fit the 16 vector registers of SSE2 and AVX2 (with
//! a third, velocity sum they did not, and the scalar build spilled them to the stack at
//! every bond).
//!
//! Within one level the bonds are summed in row order, one bond after the other, so the
//! result does not depend on the number of threads. The scalar level rounds each product
//! (bitwise the arithmetic of the plain loops); the SIMD levels fuse the multiply-adds, so
//! they agree with it to round-off (tested). The failure test is the same unfused arithmetic
//! at every level, bitwise symmetric in (ξ, du) → (−ξ, −du), so A→B and B→A break together.

#[cfg(target_arch = "x86_64")]
use super::bondloop_sse2 as sse2;
use crate::linalg::{Matrix, Vector};
use crate::real::Real;
use crate::simd::SimdLevel;
use std::sync::atomic::{AtomicBool, Ordering};

/// Width of a [`Rec`] (values): D² + 1 for D = 3 (the force record, with one spare lane).
pub const REC: usize = 10;

/// Lanes of the kinematic sums: 2D (u and Δu) for D = 3, rounded up to a vector width.
pub(super) const KIN: usize = 8;

// the kinematics record's failure factor (lane 2D) and its sum lanes fit the record
const _: () = assert!(2 * 3 < REC && KIN <= REC);

/// A per-particle record of the bond loops (10 values; no padding, so that the records of
/// the neighbours of a row, which are mostly runs of consecutive particles, share cache
/// lines).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Rec<T>(pub [T; REC]);

impl<T: Real> Default for Rec<T> {
    fn default() -> Self {
        Rec([T::zero(); REC])
    }
}

impl<T: Real> Rec<T> {
    /// The kinematics record of a particle: u (lanes 0..D), Δu (D..2D) and the failure
    /// factor s_c (2 + s_c) (lane 2D).
    #[inline]
    pub fn kin<const D: usize>(u: &Vector<T, D>, du: &Vector<T, D>, critical_stretch: T) -> Self {
        let mut r = [T::zero(); REC];
        for c in 0..D {
            r[c] = u[c];
            r[D + c] = du[c];
        }
        r[2 * D] = stretch_factor(critical_stretch);
        Rec(r)
    }

    /// The force record of a particle: P K⁻¹ by columns (lane r + D c holds entry (r, c)).
    #[inline]
    pub fn force<const D: usize>(pk_inv: &Matrix<T, D>) -> Self {
        let mut r = [T::zero(); REC];
        for c in 0..D {
            for k in 0..D {
                r[k + D * c] = pk_inv[(k, c)];
            }
        }
        Rec(r)
    }
}

/// s_c (2 + s_c): a bond A–B is over-stretched when du·(2ξ + du) > s (2 + s) |ξ|² with
/// s = min(s_c,A, s_c,B) (see [`super::bond_overstretched`]). For s_c ≥ 0 the factor is a
/// non-decreasing function of s_c also in floating point, so the minimum of the factors is
/// bitwise the factor of the minimum.
#[inline]
pub fn stretch_factor<T: Real>(critical_stretch: T) -> T {
    critical_stretch * (T::lit(2.0) + critical_stretch)
}

/// The geometry of a bond as the loops read it: ξ (slots 0..D), |ξ|² (slot D) and ω V_B ξ
/// (slots D+1..2D+1).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct GeoEntry<T>(pub [T; 8]);

impl<T: Real> GeoEntry<T> {
    /// From (ξ, ω V_B).
    #[inline]
    pub fn new<const D: usize>(xi: &Vector<T, D>, w: T) -> Self {
        let mut g = [T::zero(); 8];
        let mut n2 = T::zero();
        for c in 0..D {
            g[c] = xi[c];
            n2 += xi[c] * xi[c];
            g[D + 1 + c] = xi[c] * w;
        }
        g[D] = n2;
        GeoEntry(g)
    }
}

/// The kinematic bond sums of one particle and its bond-failure count (see [`kin_row`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KinSums<T: Real, const D: usize> {
    /// Σ ω V_B (u_B − u_A)⊗ξ over the bonds left intact.
    pub a1: Matrix<T, D>,
    /// Σ ω V_B (Δu_B − Δu_A)⊗ξ.
    pub ad: Matrix<T, D>,
    /// Bonds broken in this pass with this particle the lower index.
    pub newly: u32,
    /// Whether any bond of this particle broke in this pass.
    pub broke: bool,
    /// Σ ω V_B (u_B − u_A)⊗ξ over the bonds that broke in this pass (zero when none did):
    /// with `a1` it gives the sum over the family of the step before.
    pub lost_a1: Matrix<T, D>,
    /// Σ ω V_B (Δu_B − Δu_A)⊗ξ over the bonds that broke in this pass.
    pub lost_ad: Matrix<T, D>,
}

/// The shared inputs of [`kin_row`] and [`force_row`].
#[derive(Clone, Copy)]
pub struct Rows<'a, T> {
    /// CSR row starts of the families.
    pub offsets: &'a [usize],
    /// Neighbour index per bond.
    pub neighbour: &'a [u32],
    /// One record per particle ([`Rec::kin`] or [`Rec::force`]).
    pub rec: &'a [Rec<T>],
}

/// Where the loops find a bond's [`GeoEntry`].
#[derive(Clone, Copy)]
pub enum Geo<'a, T: Real, const D: usize> {
    /// Through the families' geometry table: `table[id[b]]`.
    Table {
        /// Entry per distinct (ξ, ω V_B), in the order of `Families::geo_table`.
        table: &'a [GeoEntry<T>],
        /// Entry index per bond (`Families::geo`, 2-byte ids).
        id: &'a [u16],
    },
    /// The same with 4-byte ids, for a table of more than 65,536 entries (`bond_table =
    /// "compact"`).
    WideTable {
        /// Entry per distinct (ξ, ω V_B), in the order of `Families::geo_table`.
        table: &'a [GeoEntry<T>],
        /// Entry index per bond.
        id: &'a [u32],
    },
    /// Per bond (no table): (ξ, ω V_B) from `Families::xi` and `Families::weight`.
    PerBond {
        /// ξ per bond.
        xi: &'a [Vector<T, D>],
        /// ω V_B per bond.
        weight: &'a [T],
    },
}

/// Number of record lanes a loop must process at `level`: the `used` lanes, rounded up to
/// the vector width of the level for `T` and capped at the `most` lanes the loop holds (the
/// extra lanes are zero or not read).
#[inline(always)]
const fn lanes(used: usize, size: usize, level: SimdLevel, most: usize) -> usize {
    let width = match level {
        SimdLevel::Scalar => 1,
        SimdLevel::Avx2 => 32 / size,
        SimdLevel::Avx512 => 64 / size,
    };
    let n = used.div_ceil(width) * width;
    if n > most {
        most
    } else {
        n
    }
}

/// Bond failure and kinematic sums over the row of particle `i` (the kinematics pass of
/// [`super::solver::PdState::update`]): every unbroken bond whose stretch exceeds the
/// critical stretch (the test of [`super::bond_overstretched`] with min(s_c,A, s_c,B)) is
/// flagged broken in `flags` (only this row's slots are written) and left out; the others
/// add to the two sums of [`KinSums`]. `rows.rec` holds [`Rec::kin`] records.
///
/// `level` must not exceed [`crate::simd::detected`] (take it from [`crate::simd::active`]);
/// a level the build has no path for runs the scalar one.
///
/// # Panics
/// When the row of `i` is out of range of `flags`/`neighbour`, or a neighbour or geometry
/// id is out of range.
#[inline]
pub fn kin_row<T: Real, const D: usize>(
    level: SimdLevel,
    rows: &Rows<'_, T>,
    geo: &Geo<'_, T, D>,
    flags: &[AtomicBool],
    i: usize,
) -> KinSums<T, D> {
    check(rows, flags.len(), geo, i);
    match *geo {
        Geo::Table { table, id } => {
            kin_level(level, rows, &|b| table_entry(table, id, b), flags, i)
        }
        Geo::WideTable { table, id } => {
            kin_level(level, rows, &|b| wide_entry(table, id, b), flags, i)
        }
        Geo::PerBond { xi, weight } => {
            kin_level(level, rows, &|b| per_bond_entry(xi, weight, b), flags, i)
        }
    }
}

/// Σ ω V_B ξ and Σ ω V_B P_B K_B⁻¹ ξ over the unbroken bonds of particle `i` (the force
/// gather of Eq. (25); [`super::pd_acceleration`] is (P_A K_A⁻¹ · first + second) / ρ⁰_A).
/// `rows.rec` holds [`Rec::force`] records; `broken` is read only.
///
/// `level` must not exceed [`crate::simd::detected`].
///
/// # Panics
/// As [`kin_row`].
#[inline]
pub fn force_row<T: Real, const D: usize>(
    level: SimdLevel,
    rows: &Rows<'_, T>,
    geo: &Geo<'_, T, D>,
    broken: &[bool],
    i: usize,
) -> (Vector<T, D>, Vector<T, D>) {
    check(rows, broken.len(), geo, i);
    match *geo {
        Geo::Table { table, id } => {
            force_level(level, rows, &|b| table_entry(table, id, b), broken, i)
        }
        Geo::WideTable { table, id } => {
            force_level(level, rows, &|b| wide_entry(table, id, b), broken, i)
        }
        Geo::PerBond { xi, weight } => {
            force_level(level, rows, &|b| per_bond_entry(xi, weight, b), broken, i)
        }
    }
}

/// The range checks that make the unchecked row accesses of the loops sound (neighbour and
/// geometry ids stay checked per bond).
#[inline(always)]
fn check<T: Real, const D: usize>(
    rows: &Rows<'_, T>,
    nflags: usize,
    geo: &Geo<'_, T, D>,
    i: usize,
) {
    assert!(D <= 3, "dimension {D} is not supported");
    let hi = rows.offsets[i + 1];
    assert!(rows.offsets[i] <= hi && hi <= nflags && hi <= rows.neighbour.len());
    assert!(i < rows.rec.len());
    match *geo {
        Geo::Table { id, .. } => assert!(hi <= id.len()),
        Geo::WideTable { id, .. } => assert!(hi <= id.len()),
        Geo::PerBond { xi, weight } => assert!(hi <= xi.len() && hi <= weight.len()),
    }
}

/// `table[id[b]]`, `b` in range (checked by [`check`]).
#[inline(always)]
fn table_entry<T: Copy>(table: &[GeoEntry<T>], id: &[u16], b: usize) -> GeoEntry<T> {
    // SAFETY: b < id.len() by `check`
    table[unsafe { *id.get_unchecked(b) } as usize]
}

/// `table[id[b]]` with 4-byte ids, `b` in range (checked by [`check`]).
#[inline(always)]
fn wide_entry<T: Copy>(table: &[GeoEntry<T>], id: &[u32], b: usize) -> GeoEntry<T> {
    // SAFETY: b < id.len() by `check`
    table[unsafe { *id.get_unchecked(b) } as usize]
}

impl<'a, T: Real, const D: usize> Geo<'a, T, D> {
    /// Where the bond loops find the geometry of `fam`'s bonds: its table (whose entries the
    /// caller made into `table`, [`GeoEntry::new`] of each in order), else its per-bond
    /// arrays.
    pub fn of(fam: &'a crate::bonds::Families<T, D>, table: &'a [GeoEntry<T>]) -> Self {
        use crate::pd::family::GeoIds;
        match &fam.geo {
            GeoIds::None => Geo::PerBond {
                xi: &fam.xi,
                weight: &fam.weight,
            },
            GeoIds::Narrow(id) => Geo::Table { table, id },
            GeoIds::Wide(id) => Geo::WideTable { table, id },
        }
    }
}

/// The entry of bond `b` from (ξ, ω V_B), `b` in range (checked by [`check`]).
#[inline(always)]
fn per_bond_entry<T: Real, const D: usize>(
    xi: &[Vector<T, D>],
    weight: &[T],
    b: usize,
) -> GeoEntry<T> {
    // SAFETY: b < xi.len(), weight.len() by `check`
    unsafe { GeoEntry::new(xi.get_unchecked(b), *weight.get_unchecked(b)) }
}

#[inline(always)]
fn kin_level<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    level: SimdLevel,
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinSums<T, D> {
    // SAFETY: `check` ran; the SIMD paths need `level` ≤ `detected()` (the caller's contract,
    // also checked in debug builds)
    debug_assert!(level <= crate::simd::detected());
    let acc = unsafe {
        match level {
            #[cfg(all(feature = "simd", target_arch = "x86_64"))]
            SimdLevel::Avx512 => kin_avx512::<T, D, G>(rows, geo, flags, i),
            #[cfg(all(feature = "simd", target_arch = "x86_64"))]
            SimdLevel::Avx2 => kin_avx2::<T, D, G>(rows, geo, flags, i),
            #[cfg(target_arch = "x86_64")]
            _ if crate::simd::has_avx() => kin_scalar_vex::<T, D, G>(rows, geo, flags, i),
            _ => kin_scalar::<T, D, G>(rows, geo, flags, i),
        }
    };
    let mut sums = acc.sums::<D>();
    if sums.broke {
        // SAFETY: as above
        (sums.newly, sums.lost_a1, sums.lost_ad) = unsafe { break_row(rows, geo, flags, i) };
    }
    sums
}

#[inline(always)]
fn force_level<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    level: SimdLevel,
    rows: &Rows<'_, T>,
    geo: &G,
    broken: &[bool],
    i: usize,
) -> (Vector<T, D>, Vector<T, D>) {
    debug_assert!(level <= crate::simd::detected());
    // SAFETY: as in `kin_level`
    let acc = unsafe {
        match level {
            #[cfg(all(feature = "simd", target_arch = "x86_64"))]
            SimdLevel::Avx512 => force_avx512::<T, D, G>(rows, geo, broken, i),
            #[cfg(all(feature = "simd", target_arch = "x86_64"))]
            SimdLevel::Avx2 => force_avx2::<T, D, G>(rows, geo, broken, i),
            #[cfg(target_arch = "x86_64")]
            _ if crate::simd::has_avx() => force_scalar_vex::<T, D, G>(rows, geo, broken, i),
            _ => force_impl::<T, D, false, G>(SimdLevel::Scalar, rows, geo, broken, i),
        }
    };
    force_sums::<T, D>(&acc)
}

/// The scalar level's kinematics loop: the SSE2 form for `f64` in 3D, else the portable one.
///
/// # Safety
/// As [`kin_impl`].
#[inline(always)]
unsafe fn kin_scalar<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinAcc<T> {
    #[cfg(target_arch = "x86_64")]
    if D == 3 && sse2::is_f64::<T>() {
        return sse2::kin(rows, geo, flags, i);
    }
    kin_impl::<T, D, false, G>(SimdLevel::Scalar, rows, geo, flags, i)
}

/// [`kin_scalar`] in the VEX encoding (AVX, no FMA): the same operations, bitwise the same
/// sums, without the register copies of the two-operand SSE2 encoding.
///
/// # Safety
/// As [`kin_impl`]; the CPU has AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn kin_scalar_vex<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinAcc<T> {
    kin_scalar::<T, D, G>(rows, geo, flags, i)
}

/// The scalar level's force gather in the VEX encoding (AVX, no FMA), bitwise the portable
/// loop's sums.
///
/// # Safety
/// As [`force_impl`]; the CPU has AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn force_scalar_vex<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    broken: &[bool],
    i: usize,
) -> ([T; REC], [T; 3]) {
    force_impl::<T, D, false, G>(SimdLevel::Scalar, rows, geo, broken, i)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
unsafe fn kin_avx2<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinAcc<T> {
    kin_impl::<T, D, true, G>(SimdLevel::Avx2, rows, geo, flags, i)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn kin_avx512<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinAcc<T> {
    kin_impl::<T, D, true, G>(SimdLevel::Avx512, rows, geo, flags, i)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
unsafe fn force_avx2<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    broken: &[bool],
    i: usize,
) -> ([T; REC], [T; 3]) {
    force_impl::<T, D, true, G>(SimdLevel::Avx2, rows, geo, broken, i)
}

#[cfg(all(feature = "simd", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn force_avx512<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    broken: &[bool],
    i: usize,
) -> ([T; REC], [T; 3]) {
    force_impl::<T, D, true, G>(SimdLevel::Avx512, rows, geo, broken, i)
}

/// The kinematics loop; `FMA` fuses the multiply-adds of the sums (never the failure test).
/// It leaves an overstretched bond out of the sums and reports that it did (`broke`); it
/// writes no flag, so that [`break_row`] can tell this pass's breaks from earlier ones.
///
/// # Safety
/// The row of `i` lies within `flags` and `neighbour`, every neighbour indexes `rec`, and
/// `geo` is valid for every bond of the row (the checks of [`kin_row`]).
#[inline(always)]
unsafe fn kin_impl<T: Real, const D: usize, const FMA: bool, G: Fn(usize) -> GeoEntry<T>>(
    level: SimdLevel,
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> KinAcc<T> {
    let nl = lanes(2 * D, std::mem::size_of::<T>(), level, KIN);
    let two = T::lit(2.0);
    let (lo, hi) = (
        *rows.offsets.get_unchecked(i),
        *rows.offsets.get_unchecked(i + 1),
    );
    let ri = rows.rec.get_unchecked(i).0;
    let tci = ri[2 * D];
    let mut acc = [[T::zero(); KIN]; 3];
    let mut broke = false;
    for b in lo..hi {
        let flag = flags.get_unchecked(b);
        if flag.load(Ordering::Relaxed) {
            continue;
        }
        let j = *rows.neighbour.get_unchecked(b) as usize;
        let g = geo(b).0;
        let rj = &rows.rec[j].0;
        if overstretched::<T, D>(&ri, rj, &g, tci, two) {
            // left out here and flagged by `break_row`, which finds it again by the same test
            broke = true;
            continue;
        }
        let mut d = [T::zero(); KIN];
        for l in 0..nl {
            d[l] = rj[l] - ri[l];
        }
        for k in 0..D {
            let w = g[D + 1 + k];
            for l in 0..nl {
                acc[k][l] = if FMA {
                    d[l].mul_add(w, acc[k][l])
                } else {
                    acc[k][l] + d[l] * w
                };
            }
        }
    }
    // all lanes are returned (the unused ones are zero), so that the compiler keeps the
    // record-shaped vectors instead of splitting them by the lanes read later
    KinAcc { acc, broke }
}

/// The failure test of [`kin_row`]: du·(2ξ + du) > min(s_c(2 + s_c)) |ξ|², unfused at every
/// level (the loop's record difference for the sums is formed apart from it). [`kin_impl`],
/// the SSE2 loop and [`break_row`] all call it, so that they decide on the same bonds bit for
/// bit.
#[inline(always)]
pub(super) fn overstretched<T: Real, const D: usize>(
    ri: &[T; REC],
    rj: &[T; REC],
    g: &[T; 8],
    tci: T,
    two: T,
) -> bool {
    let mut num = T::zero();
    for c in 0..D {
        let dc = rj[c] - ri[c];
        num += dc * (g[c] * two + dc);
    }
    let tcj = rj[2 * D];
    let tc = if tcj < tci { tcj } else { tci };
    num > tc * g[D]
}

/// The cold part of [`kin_row`], for a row in which [`kin_impl`] left bonds out: flags each
/// unbroken bond that fails the test (the same test, so the same bonds) and sums over them
/// what the family before this pass had and this one lacks, (Σ ω V_B (u_B − u_A)⊗ξ,
/// Σ ω V_B (Δu_B − Δu_A)⊗ξ), with the count of them whose other end has the higher index.
///
/// # Safety
/// As [`kin_impl`].
#[cold]
#[inline(never)]
unsafe fn break_row<T: Real, const D: usize, G: Fn(usize) -> GeoEntry<T>>(
    rows: &Rows<'_, T>,
    geo: &G,
    flags: &[AtomicBool],
    i: usize,
) -> (u32, Matrix<T, D>, Matrix<T, D>) {
    let two = T::lit(2.0);
    let (lo, hi) = (
        *rows.offsets.get_unchecked(i),
        *rows.offsets.get_unchecked(i + 1),
    );
    let ri = rows.rec.get_unchecked(i).0;
    let tci = ri[2 * D];
    let (mut newly, mut a1, mut ad) = (0u32, Matrix::<T, D>::zeros(), Matrix::<T, D>::zeros());
    for b in lo..hi {
        let flag = flags.get_unchecked(b);
        if flag.load(Ordering::Relaxed) {
            continue;
        }
        let j = *rows.neighbour.get_unchecked(b) as usize;
        let g = geo(b).0;
        let rj = &rows.rec[j].0;
        if !overstretched::<T, D>(&ri, rj, &g, tci, two) {
            continue;
        }
        flag.store(true, Ordering::Relaxed);
        newly += (i < j) as u32;
        for c in 0..D {
            for k in 0..D {
                let w = g[D + 1 + k];
                a1[(c, k)] += (rj[c] - ri[c]) * w;
                ad[(c, k)] += (rj[D + c] - ri[D + c]) * w;
            }
        }
    }
    (newly, a1, ad)
}

/// The raw lanes of the kinematic sums: lane l of `acc[k]` is Σ ω V_B ξ_k d_l, d the record
/// difference.
pub(super) struct KinAcc<T> {
    pub(super) acc: [[T; KIN]; 3],
    pub(super) broke: bool,
}

impl<T: Real> KinAcc<T> {
    #[inline(always)]
    fn sums<const D: usize>(&self) -> KinSums<T, D> {
        let m = |off: usize| Matrix::<T, D>::from_fn(|c, k| self.acc[k][off + c]);
        KinSums {
            a1: m(0),
            ad: m(D),
            newly: 0,
            broke: self.broke,
            lost_a1: Matrix::zeros(),
            lost_ad: Matrix::zeros(),
        }
    }
}

/// The force loop; `FMA` fuses the multiply-adds.
///
/// # Safety
/// As [`kin_impl`], with `broken` for the flags.
#[inline(always)]
unsafe fn force_impl<T: Real, const D: usize, const FMA: bool, G: Fn(usize) -> GeoEntry<T>>(
    level: SimdLevel,
    rows: &Rows<'_, T>,
    geo: &G,
    broken: &[bool],
    i: usize,
) -> ([T; REC], [T; 3]) {
    let nl = lanes(D * D, std::mem::size_of::<T>(), level, REC);
    let (lo, hi) = (
        *rows.offsets.get_unchecked(i),
        *rows.offsets.get_unchecked(i + 1),
    );
    let mut acc = [T::zero(); REC];
    let mut sw = [T::zero(); 3];
    for b in lo..hi {
        if *broken.get_unchecked(b) {
            continue;
        }
        let j = *rows.neighbour.get_unchecked(b) as usize;
        let g = geo(b).0;
        let rj = &rows.rec[j].0;
        // lane r + D c of the record is (P K⁻¹)_rc: it multiplies (ω V ξ)_c
        let mut e = [T::zero(); REC];
        for l in 0..D * D {
            e[l] = g[D + 1 + l / D];
        }
        for c in 0..D {
            sw[c] += g[D + 1 + c];
        }
        for l in 0..nl {
            acc[l] = if FMA {
                rj[l].mul_add(e[l], acc[l])
            } else {
                acc[l] + rj[l] * e[l]
            };
        }
    }
    (acc, sw)
}

/// Σ ω V_B ξ and Σ ω V_B P_B K_B⁻¹ ξ from the lanes of the force loop.
#[inline(always)]
fn force_sums<T: Real, const D: usize>(
    (acc, sw): &([T; REC], [T; 3]),
) -> (Vector<T, D>, Vector<T, D>) {
    let s_wxi = Vector::<T, D>::from_fn(|c, _| sw[c]);
    let s_b = Vector::<T, D>::from_fn(|r, _| {
        let mut s = acc[r];
        for c in 1..D {
            s += acc[r + D * c];
        }
        s
    });
    (s_wxi, s_b)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::bonds::lattice::{Lattice, Rng};
    use crate::bonds::{Families, Influence};
    use crate::exec::{as_atomic, for_each_mut, with_threads};
    use crate::simd::supported_levels as levels;

    fn table<T: Real, const D: usize>(fam: &Families<T, D>) -> Vec<GeoEntry<T>> {
        fam.geo_table
            .iter()
            .map(|(x, w)| GeoEntry::new(x, *w))
            .collect()
    }

    type Out<T, const D: usize> = Vec<(KinSums<T, D>, Vector<T, D>, Vector<T, D>)>;

    /// A deformed block: random u, Δu (a few bonds overstretched), the kinematic sums and
    /// the force gather of every particle at `level` on `threads` threads; returns them and
    /// the broken flags.
    fn run<T: Real, const D: usize>(
        fam0: &Families<T, D>,
        level: SimdLevel,
        threads: usize,
    ) -> (Out<T, D>, Vec<bool>) {
        let n = fam0.len();
        let mut r = Rng(42);
        let mut rv = |s: f64| -> Vec<Vector<T, D>> {
            (0..n)
                .map(|_| Vector::<T, D>::from_fn(|_, _| T::lit(s * r.next())))
                .collect()
        };
        let (u, du) = (rv(2e-5), rv(1e-7));
        let pk: Vec<Matrix<T, D>> = (0..n)
            .map(|_| Matrix::<T, D>::from_fn(|_, _| T::lit(1e12 * r.next())))
            .collect();
        let sc = T::lit(0.012);
        let rec: Vec<Rec<T>> = (0..n).map(|i| Rec::kin(&u[i], &du[i], sc)).collect();
        let tab = table(fam0);
        let geo = Geo::of(fam0, &tab);
        let mut fam = fam0.clone();
        let mut out = vec![
            (
                KinSums {
                    a1: Matrix::zeros(),
                    ad: Matrix::zeros(),
                    newly: 0,
                    broke: false,
                    lost_a1: Matrix::zeros(),
                    lost_ad: Matrix::zeros(),
                },
                Vector::zeros(),
                Vector::zeros(),
            );
            n
        ];
        with_threads(Some(threads), || {
            let flags = as_atomic(&mut fam.broken);
            let rows = Rows {
                offsets: &fam.offsets,
                neighbour: &fam.neighbour,
                rec: &rec,
            };
            for_each_mut(&mut out, |i, o| o.0 = kin_row(level, &rows, &geo, flags, i));
        });
        let frec: Vec<Rec<T>> = pk.iter().map(Rec::force).collect();
        let rows = Rows {
            offsets: &fam.offsets,
            neighbour: &fam.neighbour,
            rec: &frec,
        };
        let broken = &fam.broken;
        with_threads(Some(threads), || {
            for_each_mut(&mut out, |i, o| {
                (o.1, o.2) = force_row(level, &rows, &geo, broken, i);
            })
        });
        // reference: the plain loops of the solver and of `pd_acceleration`, with the sums
        // of the absolute terms for the round-off bound
        let eps = T::EPSILON.to_f64();
        for i in 0..n {
            let mut a1 = Matrix::<T, D>::zeros();
            let mut ad = Matrix::<T, D>::zeros();
            let mut s_wxi = Vector::<T, D>::zeros();
            let mut s_b = Vector::<T, D>::zeros();
            let mut scale = [Matrix::<f64, D>::zeros(); 4];
            let abs = |m: Matrix<T, D>| m.map(|c| c.to_f64().abs());
            let (mut lost_a1, mut lost_ad) = (Matrix::<T, D>::zeros(), Matrix::<T, D>::zeros());
            let mut broke = false;
            for b in fam.bonds(i) {
                if fam.broken[b] && !fam0.broken[b] {
                    broke = true;
                    // broken in this pass: the sums of the family before it
                    let j = fam.neighbour[b] as usize;
                    let (x, w) = fam.xw(b);
                    let wxi = (x * w).transpose();
                    lost_a1 += (u[j] - u[i]) * wxi;
                    lost_ad += (du[j] - du[i]) * wxi;
                }
                if fam.broken[b] {
                    continue;
                }
                let j = fam.neighbour[b] as usize;
                let (x, w) = fam.xw(b);
                let wxi = x * w;
                let t = [
                    (u[j] - u[i]) * wxi.transpose(),
                    (du[j] - du[i]) * wxi.transpose(),
                ];
                a1 += t[0];
                ad += t[1];
                s_wxi += wxi;
                s_b += pk[j] * wxi;
                for k in 0..2 {
                    scale[k] += abs(t[k]);
                }
                scale[2] += abs(Matrix::<T, D>::from_fn(|r, _| wxi[r]));
                scale[3] += abs(pk[j]) * abs(Matrix::<T, D>::from_fn(|r, _| wxi[r]));
            }
            // |SIMD − plain| ≤ 128 ε Σ|terms| per entry (≤ 122 bonds per row)
            let close = |a: &Matrix<T, D>, b: &Matrix<T, D>, s: &Matrix<f64, D>, what: &str| {
                for (e, (x, y)) in s.iter().zip(a.iter().zip(b.iter())) {
                    let err = (x.to_f64() - y.to_f64()).abs();
                    assert!(
                        err <= 128.0 * eps * e,
                        "{} D={D} {level:?} particle {i} {what}: {x} vs {y}, bound {:e}",
                        T::NAME,
                        128.0 * eps * e
                    );
                }
            };
            let k = &out[i].0;
            if level == SimdLevel::Scalar {
                // the scalar level is the arithmetic of the plain loop
                assert_eq!((k.a1, k.ad), (a1, ad), "particle {i}");
            }
            close(&k.a1, &a1, &scale[0], "a1");
            close(&k.ad, &ad, &scale[1], "ad");
            // the bonds broken in this pass are summed by the same scalar code at every level
            assert_eq!(
                (k.lost_a1, k.lost_ad),
                (lost_a1, lost_ad),
                "particle {i} lost"
            );
            assert_eq!(k.broke, broke, "particle {i} broke");
            let as_m = |x: &Vector<T, D>| Matrix::<T, D>::from_fn(|r, _| x[r]);
            close(&as_m(&out[i].1), &as_m(&s_wxi), &scale[2], "Σ ωVξ");
            let s4 = Matrix::<f64, D>::from_fn(|r, _| scale[3].row(r).sum());
            close(&as_m(&out[i].2), &as_m(&s_b), &s4, "Σ ωV PK⁻¹ξ");
        }
        (out, fam.broken)
    }

    fn agree<T: Real, const D: usize>(n: [usize; D]) {
        let lat = Lattice::<T, D>::new(n, 1e-3, 3.015);
        let fam = lat.families(Influence::Linear);
        assert!(!fam.geo.is_empty());
        let (s, flags_s) = run::<T, D>(&fam, SimdLevel::Scalar, 1);
        let newly: u32 = s.iter().map(|o| o.0.newly).sum();
        assert!(newly > 0, "the deformed block breaks some bonds");
        for level in levels() {
            let (a, flags_a) = run::<T, D>(&fam, level, 1);
            // the failure test is the same arithmetic at every level
            assert_eq!(flags_a, flags_s, "{level:?}");
            // bitwise across thread counts within a level
            let (b, flags_b) = run::<T, D>(&fam, level, 3);
            assert_eq!(flags_b, flags_a);
            for i in 0..a.len() {
                assert_eq!(a[i], b[i], "{} {level:?} particle {i}", T::NAME);
            }
        }
    }

    #[test]
    fn simd_and_scalar_bond_loops_agree_on_a_deformed_block() {
        agree::<f64, 3>([11, 10, 9]);
        agree::<f32, 3>([11, 10, 9]);
        agree::<f64, 2>([17, 15]);
        agree::<f32, 2>([17, 15]);
    }

    #[test]
    fn lanes_cover_the_used_values() {
        assert_eq!(lanes(10, 8, SimdLevel::Scalar, REC), 10);
        assert_eq!(lanes(9, 8, SimdLevel::Avx2, REC), 10);
        assert_eq!(lanes(7, 8, SimdLevel::Avx512, REC), 8);
        assert_eq!(lanes(4, 4, SimdLevel::Avx2, REC), 8);
        assert_eq!(lanes(7, 4, SimdLevel::Avx512, REC), 10);
        assert_eq!(lanes(4, 8, SimdLevel::Avx2, REC), 4);
        // the kinematics lanes: 2D sum lanes
        assert_eq!(lanes(6, 8, SimdLevel::Scalar, KIN), 6);
        assert_eq!(lanes(6, 8, SimdLevel::Avx2, KIN), 8);
        assert_eq!(lanes(6, 8, SimdLevel::Avx512, KIN), 8);
        assert_eq!(lanes(6, 4, SimdLevel::Avx512, KIN), 8);
        assert_eq!(lanes(4, 8, SimdLevel::Avx2, KIN), 4);
    }
}
