//! Peridynamic families (bond lists) in compressed-row (CSR) form, with a reverse-bond index.
//!
//! The family H_A of a PD particle A (Fan & Li 2016, §2.1) holds the PD particles B with
//! |ξ| ≤ δ_AB, ξ = X_B − X_A (Eq. (1)), in the reference configuration. The horizon of a
//! pair is the symmetric δ_AB = ½(δ_A + δ_B), so that the bond set is symmetric
//! (B ∈ H_A ⇔ A ∈ H_B, docs/method.md §2.3) and pair forces are action–reaction.
//!
//! Bonds of particle `i` occupy the slots `offsets[i]..offsets[i + 1]` of every per-bond array;
//! within a family the neighbours are sorted by index, so the layout is deterministic.

use crate::exec::{for_each_mut, for_each_task_mut};
use crate::linalg::{Matrix, Vector};
use crate::real::Real;
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{Point, RTree};
use std::ops::Range;

/// Relative tolerance on the horizon test |ξ| ≤ δ_AB (absorbs lattice round-off, so that a
/// lattice point at exactly δ is either in or out independently of the coordinates' rounding).
pub const HORIZON_TOLERANCE: f64 = 1e-9;

pub use crate::pd::influence::Influence;

/// All PD families, one CSR row per particle (non-members have empty rows).
#[derive(Clone, Debug)]
pub struct Families<T: Real, const D: usize> {
    /// Row starts, `n + 1` entries; the bonds of `i` are `offsets[i]..offsets[i + 1]`.
    pub offsets: Vec<usize>,
    /// For each bond A→B, the index of B.
    pub neighbour: Vec<u32>,
    /// For each bond A→B, the slot of the bond B→A in B's row.
    pub reverse: Vec<u32>,
    /// For each bond A→B, the reference bond ξ = X_B − X_A (Eq. (1)). Empty once the
    /// geometry table is built (see [`Self::geo_table`]): read bonds through [`Self::xw`].
    pub xi: Vec<Vector<T, D>>,
    /// For each bond A→B, ω(|ξ|) V_B (influence times the neighbour's reference volume).
    /// Empty once the geometry table is built: read bonds through [`Self::xw`].
    pub weight: Vec<T>,
    /// For each bond, whether it is broken (always equal for A→B and B→A).
    pub broken: Vec<bool>,
    /// Family size at construction, per particle (for the damage).
    pub initial_count: Vec<u32>,
    /// The distinct (ξ, ω V_B) pairs of the bonds (bitwise), in order of first appearance,
    /// when there are at most 65,536 of them (a lattice: a few per lattice offset); empty
    /// otherwise. The bond loops then stream a 2-byte index per bond instead of 4–8 values.
    pub geo_table: Vec<(Vector<T, D>, T)>,
    /// Per bond, the index of its (ξ, ω V_B) in `geo_table` (empty when the table is unused).
    pub geo: Vec<u16>,
}

impl<T: Real, const D: usize> Families<T, D> {
    /// Number of particles (rows).
    #[inline]
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// `true` when there are no particles.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of directed bonds (each pair counts twice).
    #[inline]
    pub fn n_bonds(&self) -> usize {
        self.neighbour.len()
    }

    /// (ξ, ω V_B) of bond `b`, bitwise equal to `(xi[b], weight[b])`.
    #[inline(always)]
    pub fn xw(&self, b: usize) -> (Vector<T, D>, T) {
        if self.geo.is_empty() {
            (self.xi[b], self.weight[b])
        } else {
            self.geo_table[self.geo[b] as usize]
        }
    }

    /// The intact shape tensors K_A = Σ_B ω V_B ξ⊗ξ over every bond of each row, broken or
    /// not (Eq. (5) of the initial family; zero for non-members and empty rows), in parallel.
    ///
    /// With the geometry table, each distinct (ξ, ω V_B) gets its term (ξ ω V_B) ξᵀ once and a
    /// row sums the terms of its bonds; the terms and their order are those of the per-bond
    /// sum `k += (ξ w) ξᵀ`, so the result is bitwise the same.
    pub fn intact_shape_tensors(&self, member: &[bool]) -> Vec<Matrix<T, D>> {
        let n = self.len();
        assert_eq!(member.len(), n);
        let terms: Vec<Matrix<T, D>> = self
            .geo_table
            .iter()
            .map(|(x, w)| (x * *w) * x.transpose())
            .collect();
        let mut k = vec![Matrix::<T, D>::zeros(); n];
        for_each_mut(&mut k, |i, ki| {
            if !member[i] {
                return;
            }
            let mut s = Matrix::<T, D>::zeros();
            let bonds = self.bonds(i);
            if self.geo.is_empty() {
                for b in bonds {
                    let (x, w) = (self.xi[b], self.weight[b]);
                    s += (x * w) * x.transpose();
                }
            } else {
                for &g in &self.geo[bonds] {
                    s += terms[g as usize];
                }
            }
            *ki = s;
        });
        k
    }

    /// The bond slots of particle `i`.
    #[inline]
    pub fn bonds(&self, i: usize) -> Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    /// Number of unbroken bonds of particle `i`.
    pub fn intact_count(&self, i: usize) -> usize {
        self.broken[self.bonds(i)].iter().filter(|&&b| !b).count()
    }

    /// Damage of particle `i`: the broken fraction of its initial family (0 for an empty one).
    pub fn damage(&self, i: usize) -> T {
        let n0 = self.initial_count[i] as usize;
        if n0 == 0 {
            return T::zero();
        }
        T::lit((n0 - self.intact_count(i)) as f64) / T::lit(n0 as f64)
    }

    /// Breaks bond `b` and its reverse (keeps the bond set symmetric).
    pub fn break_pair(&mut self, b: usize) {
        self.broken[b] = true;
        let r = self.reverse[b] as usize;
        self.broken[r] = true;
    }

    /// Number of broken undirected bonds.
    pub fn n_broken(&self) -> usize {
        self.broken.iter().filter(|&&b| b).count() / 2
    }
}

/// A point of the R-tree: reference coordinates in `f64` (rstar's `RTreeNum` bound does not
/// combine with nalgebra's `RealField`, so the tree is kept in `f64` for either precision).
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct P<const D: usize>(pub [f64; D]);

impl<const D: usize> Point for P<D> {
    type Scalar = f64;
    const DIMENSIONS: usize = D;

    fn generate(mut generator: impl FnMut(usize) -> f64) -> Self {
        let mut c = [0.0; D];
        for (k, ck) in c.iter_mut().enumerate() {
            *ck = generator(k);
        }
        P(c)
    }

    #[inline]
    fn nth(&self, index: usize) -> f64 {
        self.0[index]
    }

    #[inline]
    fn nth_mut(&mut self, index: usize) -> &mut f64 {
        &mut self.0[index]
    }
}

#[inline]
fn dist2<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for k in 0..D {
        let d = a[k] - b[k];
        s += d * d;
    }
    s
}

/// |c_k − p|² of every candidate k, summed as [`dist2`] sums it ((c − p)² is (p − c)²
/// bitwise), into `d2`, and whether it is ≤ `r2` into `hit`; written as one flat loop over
/// equal-length slices so that it vectorises.
#[inline(always)]
fn distance_test<const D: usize>(
    c: &[Vec<f64>; D],
    p: &[f64; D],
    r2: f64,
    d2: &mut [f64],
    hit: &mut [u8],
) {
    let n = d2.len();
    assert!(hit.len() == n && c.iter().all(|c| c.len() == n));
    let c: [&[f64]; D] = std::array::from_fn(|d| &c[d][..n]);
    for k in 0..n {
        let mut s = 0.0;
        for d in 0..D {
            let t = c[d][k] - p[d];
            s += t * t;
        }
        d2[k] = s;
        hit[k] = (s <= r2) as u8;
    }
}

/// [`distance_test`] compiled for AVX2 (four candidates per instruction instead of SSE2's
/// two). The same IEEE subtractions, products, sums (no FMA: Rust never contracts) and
/// comparisons in the same order, so the results are bitwise those of [`distance_test`];
/// that is why it needs no `simd` feature.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn distance_test_avx2<const D: usize>(
    c: &[Vec<f64>; D],
    p: &[f64; D],
    r2: f64,
    d2: &mut [f64],
    hit: &mut [u8],
) {
    distance_test(c, p, r2, d2, hit)
}

/// [`distance_test`] through [`distance_test_avx2`] when `avx2` (the CPU supports it).
#[inline(always)]
fn distance_test_best<const D: usize>(
    avx2: bool,
    c: &[Vec<f64>; D],
    p: &[f64; D],
    r2: f64,
    d2: &mut [f64],
    hit: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is only true when the CPU supports AVX2 (see `has_avx2`)
        unsafe { distance_test_avx2(c, p, r2, d2, hit) };
        return;
    }
    let _ = avx2;
    distance_test(c, p, r2, d2, hit)
}

/// Whether this CPU supports AVX2 (false off x86-64).
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Scratch bitmaps of [`sort_distinct`], all zero between calls (each call clears what it set).
#[derive(Default)]
struct SortScratch {
    /// One bit per index of the range.
    words: Vec<u64>,
    /// One bit per word of `words` (whether it has a bit set).
    summary: Vec<u64>,
}

/// Sorts distinct indices: through a two-level bitmap over their range (a bit per index and
/// a summary bit per 64-index word, so the scan touches only the words that hold indices)
/// when the range is at most 32,768 times their number (a horizon's neighbourhood in
/// row-major or Morton order), else by a comparison sort. The bitmaps live in `s`.
fn sort_distinct(v: &mut [u32], s: &mut SortScratch) {
    let (Some(&lo), Some(&hi)) = (v.iter().min(), v.iter().max()) else {
        return;
    };
    sort_distinct_in(v, lo, hi, s);
}

/// [`sort_distinct`] of indices known to lie in `lo..=hi` (anything when `v` is empty).
fn sort_distinct_in(v: &mut [u32], lo: u32, hi: u32, s: &mut SortScratch) {
    if v.len() < 2 {
        return;
    }
    assert!(lo <= hi);
    let span = (hi - lo) as usize + 1;
    if span > 32_768 * v.len() {
        v.sort_unstable();
        return;
    }
    let nw = span.div_ceil(64);
    let ns = nw.div_ceil(64);
    if s.words.len() < nw {
        s.words.resize(nw, 0);
    }
    if s.summary.len() < ns {
        s.summary.resize(ns, 0);
    }
    let (words, summary) = (&mut s.words[..nw], &mut s.summary[..ns]);
    for &i in v.iter() {
        assert!(i >= lo && i <= hi, "index out of the given range");
        let o = (i - lo) as usize;
        // SAFETY: o < span, so o / 64 < nw and o / 4096 < ns
        unsafe {
            *words.get_unchecked_mut(o / 64) |= 1 << (o % 64);
            *summary.get_unchecked_mut(o / 4096) |= 1 << ((o / 64) % 64);
        }
    }
    let mut k = 0;
    for (si, sw) in summary.iter_mut().enumerate() {
        let mut sw = std::mem::take(sw);
        while sw != 0 {
            let wi = 64 * si + sw.trailing_zeros() as usize;
            sw &= sw - 1;
            let mut word = std::mem::take(&mut words[wi]);
            while word != 0 {
                v[k] = lo + (64 * wi) as u32 + word.trailing_zeros();
                word &= word - 1;
                k += 1;
            }
        }
    }
    assert_eq!(k, v.len(), "indices must be distinct");
}

/// Splits a per-bond array into one mutable row per particle.
fn split_rows<'a, X>(mut data: &'a mut [X], offsets: &[usize]) -> Vec<&'a mut [X]> {
    let mut rows = Vec::with_capacity(offsets.len().saturating_sub(1));
    for w in offsets.windows(2) {
        let (head, tail) = std::mem::take(&mut data).split_at_mut(w[1] - w[0]);
        rows.push(head);
        data = tail;
    }
    rows
}

/// How [`build_families_with`] finds the candidate neighbours of each member (the bonds do
/// not depend on it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FamilySearch {
    /// The cell grid when its dense cell array is small (at most [`GRID_CELLS_PER_MEMBER`]
    /// cells per member, as for any filled body), else the R-tree (sparse clouds).
    #[default]
    Auto,
    /// A dense grid of cells of side δ_max / [`GRID_REACH`] and a stencil of the cell rows
    /// within reach (`search_grid`).
    Grid,
    /// An rstar R-tree over the bounding boxes of cells of side δ_max (`search_rtree`).
    RTree,
}

/// Cell sides per horizon of the grid search: cells of side δ_max (1 + tolerance) / 2.99,
/// just over a third of the reach, so that cells three sides away from a block are out of
/// reach. The stencil of a block of 3³ cells is then 697 cells in 3D (the R-tree search's
/// 27 cells of side δ are 729 such cells, plus the boxes' overlaps).
pub const GRID_REACH: f64 = 2.99;

/// Largest ratio of grid cells to members for which [`FamilySearch::Auto`] uses the grid.
pub const GRID_CELLS_PER_MEMBER: usize = 16;

/// Builds the PD families (the paper's §2.1 and "Linklist"; docs/method.md §2.3) with [`FamilySearch::Auto`].
///
/// A bond A–B exists when both are members, A ≠ B, X_A ≠ X_B and
/// |X_B − X_A| ≤ ½(δ_A + δ_B)(1 + [`HORIZON_TOLERANCE`]); its weight is ω(|ξ|, δ_AB) V_B.
/// Non-members get empty families; coincident particles are not bonded (a zero-length bond
/// has no direction). See [`build_families_with`].
pub fn build_families<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    horizon: &[T],
    member: &[bool],
    influence: Influence,
) -> Families<T, D> {
    build_families_with(x0, volume, horizon, member, influence, FamilySearch::Auto)
}

/// Builds the PD families as [`build_families`] defines them, finding the candidates with
/// `search`.
///
/// The search (`search_grid` or `search_rtree`) gives each member its row sorted by
/// neighbour index; the rows are copied out in parallel after a prefix sum of the counts,
/// the bond geometry goes straight into the table of distinct (ξ, ω V_B) (parallel per block
/// of particles, merged in block order; see [`Families::geo_table`]), and the reverse index
/// is a CSR transpose run in parallel over contiguous blocks of rows (`reverse_index`).
/// The result does not depend on the search, the binning or the thread count.
/// `RUST_LOG=debug` prints the time of each phase.
pub fn build_families_with<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    horizon: &[T],
    member: &[bool],
    influence: Influence,
    search: FamilySearch,
) -> Families<T, D> {
    let n = x0.len();
    assert_eq!(volume.len(), n, "volume: one entry per particle");
    assert_eq!(horizon.len(), n, "horizon: one entry per particle");
    assert_eq!(member.len(), n, "member: one entry per particle");
    assert!(n < u32::MAX as usize, "too many particles for u32 indices");
    let t0 = std::time::Instant::now();

    let pts: Vec<[f64; D]> = x0
        .iter()
        .map(|x| std::array::from_fn(|k| x[k].to_f64()))
        .collect();
    let h: Vec<f64> = horizon.iter().map(|d| d.to_f64()).collect();
    let members: Vec<u32> = (0..n as u32).filter(|&i| member[i as usize]).collect();
    let hmax = members
        .iter()
        .map(|&i| h[i as usize])
        .fold(0.0_f64, f64::max);

    let mut groups_out: Vec<GroupOut> = Vec::new();
    let mut src = vec![(0u32, 0u32, 0u32); n]; // (group, start, count) per particle
    let mut used = "none";
    if !members.is_empty() && hmax > 0.0 && hmax.is_finite() {
        let grid = match search {
            FamilySearch::RTree => None,
            FamilySearch::Grid => Grid::new(&pts, &h, &members, hmax, usize::MAX),
            FamilySearch::Auto => Grid::new(&pts, &h, &members, hmax, GRID_CELLS_PER_MEMBER),
        };
        (groups_out, src) = match grid {
            Some(grid) => {
                used = "grid";
                search_grid(&grid, &pts, &h, hmax)
            }
            None => {
                used = "R-tree";
                search_rtree(&pts, &h, &members, hmax)
            }
        };
    }

    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0usize);
    for s in &src {
        offsets.push(offsets.last().unwrap() + s.2 as usize);
    }
    let nb = offsets[n];
    assert!(nb < u32::MAX as usize, "too many bonds for u32 indices");
    let t_search = t0.elapsed();

    // Pass 2: the neighbour rows (a parallel copy out of the search's lists).
    let mut neighbour = vec![0u32; nb];
    {
        let mut rows = split_rows(&mut neighbour, &offsets);
        let (groups_out, src) = (&groups_out, &src);
        for_each_mut(&mut rows, |a, row| {
            let (g, st, c) = src[a];
            if c > 0 {
                row.copy_from_slice(&groups_out[g as usize].flat[st as usize..(st + c) as usize]);
            }
        });
    }
    drop(groups_out);
    let t_rows = t0.elapsed();

    // Pass 3: the bond geometry, straight into the table of distinct (ξ, ω V_B) when it fits
    // (the per-bond ξ and ω V_B are then never stored), else into per-bond arrays.
    let geom = BondGeometry {
        x0,
        volume,
        pts: &pts,
        h: &h,
        influence,
    };
    let (geo_table, geo, xi, weight) = match geo_table(&geom, &offsets, &neighbour) {
        Some((table, geo)) => (table, geo, Vec::new(), Vec::new()),
        None => {
            let mut xi = vec![Vector::<T, D>::zeros(); nb];
            let mut weight = vec![T::zero(); nb];
            let mut rows: Vec<(&mut [Vector<T, D>], &mut [T])> = split_rows(&mut xi, &offsets)
                .into_iter()
                .zip(split_rows(&mut weight, &offsets))
                .collect();
            let (offsets, neighbour) = (&offsets, &neighbour);
            for_each_mut(&mut rows, |a, (xir, wr)| {
                for (k, &b) in neighbour[offsets[a]..offsets[a + 1]].iter().enumerate() {
                    (xir[k], wr[k]) = geom.bond(a, b as usize);
                }
            });
            (Vec::new(), Vec::new(), xi, weight)
        }
    };
    let t_geo = t0.elapsed();

    // Pass 4: the reverse index.
    let reverse = reverse_index(&offsets, &neighbour);
    let initial_count = src.iter().map(|s| s.2).collect();
    let t_rev = t0.elapsed();
    log::debug!(
        "family build: {} bonds, search ({}) {:.1} ms, rows {:.1} ms, geometry {:.1} ms ({} distinct (ξ, ωV)), reverse {:.1} ms",
        nb,
        used,
        1e3 * t_search.as_secs_f64(),
        1e3 * (t_rows - t_search).as_secs_f64(),
        1e3 * (t_geo - t_rows).as_secs_f64(),
        geo_table.len(),
        1e3 * (t_rev - t_geo).as_secs_f64(),
    );
    Families {
        offsets,
        neighbour,
        reverse,
        xi,
        weight,
        broken: vec![false; nb],
        initial_count,
        geo_table,
        geo,
    }
}

/// The exact bond test of a candidate `b` of `a` at squared distance `d2` (as [`dist2`]
/// sums it): not coincident, and within the pair horizon ½(δ_A + δ_B)(1 + tolerance).
#[inline(always)]
fn in_horizon(d2: f64, ha: f64, hb: f64) -> bool {
    let rab = 0.5 * (ha + hb) * (1.0 + HORIZON_TOLERANCE);
    d2 > 0.0 && d2 <= rab * rab
}

/// A dense grid of cells over the members' bounding box, the members sorted by cell (axis 0
/// fastest; by index within a cell), and the stencil of the cell rows within reach.
struct Grid<const D: usize> {
    /// Reference corner (the members' lower bound).
    lo: [f64; D],
    /// Cell side: δ_max (1 + tolerance) / [`GRID_REACH`].
    side: f64,
    /// Cells per axis.
    nc: [usize; D],
    /// Linear-index stride of each axis (axis 0 fastest).
    stride: [usize; D],
    /// Per cell `c`, its members are `start[c]..start[c + 1]` of the sorted arrays.
    start: Vec<u32>,
    /// The members' coordinates in cell order, one array per axis.
    xs: [Vec<f64>; D],
    /// Their horizons and indices, in cell order.
    hs: Vec<f64>,
    ids: Vec<u32>,
    /// The stencil: per row of cells along axis 0, its offset on the other axes (entry 0
    /// unused) and its half-length e along axis 0 (cells c₀ − e ..= c₀ + e). It holds every
    /// cell whose closest approach to the centre cell is within δ_max (1 + tolerance)
    /// (1 + 10⁻⁶).
    stencil: Vec<([i64; D], i64)>,
}

impl<const D: usize> Grid<D> {
    /// The grid of the members, or `None` when it would have more than `per_member` cells
    /// per member (or more than 2³² cells).
    fn new(
        pts: &[[f64; D]],
        h: &[f64],
        members: &[u32],
        hmax: f64,
        per_member: usize,
    ) -> Option<Self> {
        let reach = hmax * (1.0 + HORIZON_TOLERANCE);
        // just over reach / 3: the cells three sides away are out of reach
        let side = reach / GRID_REACH;
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for &i in members {
            for k in 0..D {
                lo[k] = lo[k].min(pts[i as usize][k]);
                hi[k] = hi[k].max(pts[i as usize][k]);
            }
        }
        let mut total = 1.0_f64;
        let mut nc = [1usize; D];
        for k in 0..D {
            let c = ((hi[k] - lo[k]) / side).floor() + 1.0;
            if !c.is_finite() {
                return None;
            }
            total *= c;
            nc[k] = c as usize;
        }
        let limit = (per_member as f64 * members.len() as f64).max(4096.0);
        if total > limit || total >= u32::MAX as f64 {
            return None;
        }
        let mut stride = [1usize; D];
        for k in 1..D {
            stride[k] = stride[k - 1] * nc[k - 1];
        }
        let ncell = total as usize;
        let mut grid = Grid {
            lo,
            side,
            nc,
            stride,
            start: vec![0u32; ncell + 1],
            xs: std::array::from_fn(|_| vec![0.0; members.len()]),
            hs: vec![0.0; members.len()],
            ids: vec![0; members.len()],
            stencil: Vec::new(),
        };
        // counting sort of the members by cell (stable: by index within a cell)
        let cells: Vec<u32> = members
            .iter()
            .map(|&i| grid.cell_index(&grid.cell(&pts[i as usize])) as u32)
            .collect();
        for &c in &cells {
            grid.start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            grid.start[c + 1] += grid.start[c];
        }
        let mut fill = grid.start[..ncell].to_vec();
        for (&i, &c) in members.iter().zip(&cells) {
            let r = fill[c as usize] as usize;
            fill[c as usize] += 1;
            for k in 0..D {
                grid.xs[k][r] = pts[i as usize][k];
            }
            grid.hs[r] = h[i as usize];
            grid.ids[r] = i;
        }
        grid.stencil = stencil::<D>(reach * (1.0 + 1e-6) / side, GROUP);
        Some(grid)
    }

    /// The cell coordinates of point `p` (clamped into the grid).
    #[inline(always)]
    fn cell(&self, p: &[f64; D]) -> [usize; D] {
        std::array::from_fn(|k| {
            let c = ((p[k] - self.lo[k]) / self.side).max(0.0) as usize;
            c.min(self.nc[k] - 1)
        })
    }

    /// The linear index of cell `c`.
    #[inline(always)]
    fn cell_index(&self, c: &[usize; D]) -> usize {
        (0..D).map(|k| c[k] * self.stride[k]).sum()
    }
}

/// The stencil of a block of `block`^D cells (cells 0..block on every axis) in a grid whose
/// reach is `r` cell sides: every cell o with Σ_k g_k² ≤ r², where g_k is the number of
/// cells between o_k and the block (so that the closest approach between the block and cell
/// o, in cell sides, is within r). Returned as rows of cells along axis 0: for every outer
/// offset (o₁, …, o_{D−1}) (entry 0 unused), the e such that the row's cells are
/// o₀ = −e ..= block − 1 + e; rows with no such cell are left out. Rows are in increasing
/// order of their linear offset.
fn stencil<const D: usize>(r: f64, block: usize) -> Vec<([i64; D], i64)> {
    let m = r.ceil() as i64 + 1;
    let nb = block as i64;
    let r2 = r * r;
    // cells between cell o and the block 0..nb along one axis
    let gap = |o: i64| ((-o - 1).max(o - nb).max(0) as f64).powi(2);
    let mut out = Vec::new();
    let mut o = [0i64; D];
    for k in 1..D {
        o[k] = -m;
    }
    loop {
        let g: f64 = (1..D).map(|k| gap(o[k])).sum();
        if g <= r2 {
            // at most √(r² − g) cells between o₀ and the block
            let e = 1 + (r2 - g).sqrt().floor() as i64;
            out.push((o, e));
        }
        // next offset, axis 1 fastest
        let mut k = 1;
        while k < D {
            o[k] += 1;
            if o[k] <= nb - 1 + m {
                break;
            }
            o[k] = -m;
            k += 1;
        }
        if k >= D {
            break;
        }
    }
    out.sort_by_key(|(o, _)| {
        let mut lin = 0i64;
        for k in (1..D).rev() {
            lin = lin * (nb + 2 * m) + o[k];
        }
        lin
    });
    out
}

/// Fine cells per axis of a group of the grid search: the members of a block of 3 × 3 × 3
/// cells (about a horizon wide) share one sorted candidate list.
const GROUP: usize = 3;

/// The grid search: the members are grouped by blocks of [`GROUP`]^D cells, one task per
/// group. A group's candidates are the members of the cells of its stencil (each row of
/// cells a contiguous range of the cell-sorted members), sorted by index
/// ([`sort_distinct`]), and [`filter_group`] gives its members' rows. Returns the groups'
/// rows with (group, start, count) per particle.
#[allow(clippy::type_complexity)]
fn search_grid<const D: usize>(
    grid: &Grid<D>,
    pts: &[[f64; D]],
    h: &[f64],
    hmax: f64,
) -> (Vec<GroupOut>, Vec<(u32, u32, u32)>) {
    let n = pts.len();
    let ng: [usize; D] = std::array::from_fn(|k| grid.nc[k].div_ceil(GROUP));
    let ngroups: usize = ng.iter().product();
    let mut out: Vec<GroupOut> = (0..ngroups).map(|_| GroupOut::default()).collect();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); ngroups];
    // the ranks of the cell-sorted members in rows of cells [x0, x1] at the outer cell
    // coordinates `o` (entry 0 unused), or `None` when the row is outside the grid
    let row = |o: &[i64; D], x0: i64, x1: i64| -> Option<std::ops::Range<usize>> {
        let mut base = 0usize;
        for k in 1..D {
            if o[k] < 0 || o[k] >= grid.nc[k] as i64 {
                return None;
            }
            base += o[k] as usize * grid.stride[k];
        }
        let x0 = x0.max(0) as usize;
        let x1 = x1.min(grid.nc[0] as i64 - 1);
        if x1 < x0 as i64 {
            return None;
        }
        let x1 = x1 as usize;
        Some(grid.start[base + x0] as usize..grid.start[base + x1 + 1] as usize)
    };
    {
        let row = &row;
        let mut tasks: Vec<(&mut GroupOut, &mut Vec<u32>)> =
            out.iter_mut().zip(members.iter_mut()).collect();
        for_each_task_mut(&mut tasks, |g, (out, ids)| {
            // the group's block of cells
            let mut rem = g;
            let b: [i64; D] = std::array::from_fn(|k| {
                let c = rem % ng[k];
                rem /= ng[k];
                (c * GROUP) as i64
            });
            let g0 = GROUP as i64;
            // its members, row by row
            let mut t = [0i64; D];
            loop {
                let o: [i64; D] = std::array::from_fn(|k| b[k] + t[k]);
                if let Some(r) = row(&o, b[0], b[0] + g0 - 1) {
                    ids.extend_from_slice(&grid.ids[r]);
                }
                let mut k = 1;
                while k < D {
                    t[k] += 1;
                    if t[k] < g0 {
                        break;
                    }
                    t[k] = 0;
                    k += 1;
                }
                if k >= D {
                    break;
                }
            }
            if ids.is_empty() {
                return;
            }
            // its candidates: the rows of the stencil
            let mut cand: Vec<u32> = Vec::new();
            for (so, e) in &grid.stencil {
                let o: [i64; D] = std::array::from_fn(|k| b[k] + so[k]);
                if let Some(r) = row(&o, b[0] - e, b[0] + g0 - 1 + e) {
                    cand.extend_from_slice(&grid.ids[r]);
                }
            }
            let mut scratch = SortScratch::default();
            sort_distinct(&mut cand, &mut scratch);
            filter_group(ids, &cand, pts, h, hmax, out);
        });
    }
    let mut src = vec![(0u32, 0u32, 0u32); n];
    for (g, (o, ids)) in out.iter().zip(&members).enumerate() {
        let mut st = 0u32;
        for (&a, &c) in ids.iter().zip(&o.counts) {
            src[a as usize] = (g as u32, st, c);
            st += c;
        }
    }
    (out, src)
}

/// The R-tree search. The members are binned into cells of side δ_max; an rstar R-tree is
/// bulk-loaded once over the cells' bounding boxes (a bucket R-tree: ~1,000 boxes for the
/// TNT cube instead of 29,448 points). Each cell makes one envelope query (its box grown by
/// its largest pair horizon) that returns the ~27 cells around it; their members, sorted by
/// index, are the candidates, which are tested for every member of the cell with a
/// vectorisable distance loop and then the exact test [`in_horizon`], so the rows come out
/// sorted by neighbour index. Cells are processed in parallel; returns each cell's rows with
/// (cell, start, count) per particle.
#[allow(clippy::type_complexity)]
fn search_rtree<const D: usize>(
    pts: &[[f64; D]],
    h: &[f64],
    members: &[u32],
    hmax: f64,
) -> (Vec<GroupOut>, Vec<(u32, u32, u32)>) {
    let n = pts.len();
    let tol = 1.0 + HORIZON_TOLERANCE;
    let mut src = vec![(0u32, 0u32, 0u32); n];
    // bin the members into cells of side δ_max (only for locality of the queries)
    let cell = hmax * tol;
    let mut lo = [f64::INFINITY; D];
    for &i in members {
        for k in 0..D {
            lo[k] = lo[k].min(pts[i as usize][k]);
        }
    }
    let mut keyed: Vec<([u64; D], u32)> = members
        .iter()
        .map(|&i| {
            let p = &pts[i as usize];
            let mut key = [0u64; D];
            for k in 0..D {
                // reversed axes: the slowest lattice axis first
                key[D - 1 - k] = ((p[k] - lo[k]) / cell) as u64;
            }
            (key, i)
        })
        .collect();
    keyed.sort_unstable();
    let mut ranges = Vec::new();
    let mut start = 0;
    for k in 1..=keyed.len() {
        if k == keyed.len() || keyed[k].0 != keyed[start].0 {
            ranges.push((start, k));
            start = k;
        }
    }
    let order: Vec<u32> = keyed.iter().map(|e| e.1).collect();
    drop(keyed);
    // the R-tree indexes the cells by the bounding boxes of their members (a bucket
    // R-tree: a query returns ~27 cells instead of ~700 points)
    let bbox: Vec<([f64; D], [f64; D])> = ranges
        .iter()
        .map(|&(s, e)| {
            let mut blo = [f64::INFINITY; D];
            let mut bhi = [f64::NEG_INFINITY; D];
            for &a in &order[s..e] {
                let p = &pts[a as usize];
                for k in 0..D {
                    blo[k] = blo[k].min(p[k]);
                    bhi[k] = bhi[k].max(p[k]);
                }
            }
            (blo, bhi)
        })
        .collect();
    let tree = RTree::bulk_load(
        bbox.iter()
            .enumerate()
            .map(|(c, (blo, bhi))| {
                GeomWithData::new(Rectangle::from_corners(P(*blo), P(*bhi)), c as u32)
            })
            .collect(),
    );

    // Pass 1: one envelope query per cell, exact filtering per member.
    let mut groups_out: Vec<GroupOut> = (0..ranges.len()).map(|_| GroupOut::default()).collect();
    let (tree, order, ranges, bbox) = (&tree, &order, &ranges, &bbox);
    for_each_task_mut(&mut groups_out, |g, out| {
        let ids = &order[ranges[g].0..ranges[g].1];
        let (blo, bhi) = bbox[g];
        let rq = ids
            .iter()
            .map(|&a| 0.5 * (h[a as usize] + hmax))
            .fold(0.0_f64, f64::max);
        // generous margin; the exact symmetric test is applied below
        let rq = rq * tol * (1.0 + 1e-6);
        let env = rstar::AABB::from_corners(
            P(std::array::from_fn(|k| blo[k] - rq)),
            P(std::array::from_fn(|k| bhi[k] + rq)),
        );
        // every member inside the envelope is in a cell whose box meets it
        let mut cand: Vec<u32> = Vec::new();
        let mut scratch = SortScratch::default();
        for c in tree.locate_in_envelope_intersecting(&env) {
            let (s, e) = ranges[c.data as usize];
            cand.extend_from_slice(&order[s..e]);
        }
        sort_distinct(&mut cand, &mut scratch);
        filter_group(ids, &cand, pts, h, hmax, out);
    });
    for (g, r) in ranges.iter().enumerate() {
        let mut st = 0u32;
        for (k, &a) in order[r.0..r.1].iter().enumerate() {
            let c = groups_out[g].counts[k];
            src[a as usize] = (g as u32, st, c);
            st += c;
        }
    }
    (groups_out, src)
}

/// The rows of the members `ids` of a group whose candidates (every member within reach of
/// any of them, and maybe more) are `cand`, sorted by index: for each member, a vectorisable
/// distance loop against the bound ½(δ_A + δ_max)(1 + tolerance) over all candidates, then
/// the exact test [`in_horizon`] on the few that pass, in candidate (index) order, so the
/// rows come out sorted. Appends the rows to `out.flat` and their lengths to `out.counts`.
fn filter_group<const D: usize>(
    ids: &[u32],
    cand: &[u32],
    pts: &[[f64; D]],
    h: &[f64],
    hmax: f64,
    out: &mut GroupOut,
) {
    let tol = 1.0 + HORIZON_TOLERANCE;
    // the candidates' coordinates by axis (structure of arrays, padded to whole
    // words with +∞, which no test accepts), so that the distance test vectorises
    let nc = cand.len();
    let ncp = nc.next_multiple_of(8);
    let cs: [Vec<f64>; D] = std::array::from_fn(|k| {
        let mut c: Vec<f64> = cand.iter().map(|&j| pts[j as usize][k]).collect();
        c.resize(ncp, f64::INFINITY);
        c
    });
    let ch: Vec<f64> = cand.iter().map(|&j| h[j as usize]).collect();
    let mut d2s = vec![0.0_f64; ncp];
    let mut hit = vec![0u8; ncp];
    out.counts.reserve(ids.len());
    // a ball fills ≥ 15 % of its bounding cube of side 3r (3D; 35 % in 2D)
    out.flat.reserve(ids.len() * (nc / 5 + 1));
    let avx2 = has_avx2();
    // one member's row, written through a local slice (room for every candidate)
    let mut row = vec![0u32; nc];
    for &a in ids {
        let mut m = 0;
        let pa = &pts[a as usize];
        let ha = h[a as usize];
        let rmax = 0.5 * (ha + hmax) * tol; // bound on every pair horizon of a
        let rmax2 = rmax * rmax;
        // |ξ|² as `dist2` sums it ((b − a)² is (a − b)² bitwise), against the bound
        distance_test_best(avx2, &cs, pa, rmax2, &mut d2s, &mut hit);
        // the exact symmetric test on the few that pass, in candidate (index) order
        for (w, bytes) in hit.chunks_exact(8).enumerate() {
            let mut word = u64::from_le_bytes(bytes.try_into().unwrap());
            while word != 0 {
                let byte = word.trailing_zeros() / 8;
                word &= !(0xff_u64 << (8 * byte));
                let k = 8 * w + byte as usize;
                let d2 = d2s[k];
                if in_horizon(d2, ha, ch[k]) && cand[k] != a {
                    row[m] = cand[k];
                    m += 1;
                }
            }
        }
        out.flat.extend_from_slice(&row[..m]);
        out.counts.push(m as u32);
    }
}

/// The inputs of the per-bond geometry.
struct BondGeometry<'a, T: Real, const D: usize> {
    x0: &'a [Vector<T, D>],
    volume: &'a [T],
    pts: &'a [[f64; D]],
    h: &'a [f64],
    influence: Influence,
}

impl<T: Real, const D: usize> BondGeometry<'_, T, D> {
    /// (ξ, ω(|ξ|, δ_AB) V_B) of the bond a→b (Eqs. (1), (4)); ω = 1 needs no |ξ|.
    #[inline(always)]
    fn bond(&self, a: usize, b: usize) -> (Vector<T, D>, T) {
        self.bond_from(a, &self.x0[a], b)
    }

    /// [`Self::bond`] with X_A at hand.
    #[inline(always)]
    fn bond_from(&self, a: usize, xa: &Vector<T, D>, b: usize) -> (Vector<T, D>, T) {
        let xi = self.x0[b] - xa;
        let v = self.volume[b].to_f64();
        let w = match self.influence {
            // 1 · V_B is V_B exactly
            Influence::Constant => v,
            inf => {
                let r = dist2(&self.pts[a], &self.pts[b]).sqrt();
                inf.eval(r, 0.5 * (self.h[a] + self.h[b])) * v
            }
        };
        (xi, T::lit(w))
    }
}

/// The bit pattern of (ξ, ω V_B) that identifies a table entry.
#[inline(always)]
fn geo_key<T: Real, const D: usize>(x: &Vector<T, D>, w: T) -> [u64; 4] {
    let mut key = [0u64; 4];
    for d in 0..D {
        key[d] = x[d].to_f64().to_bits();
    }
    key[3] = w.to_f64().to_bits();
    key
}

/// Open-addressing map from a bit key to a dense id (ids in order of first insertion). A
/// slot holds its key, so a probe reads one place.
struct KeyIds {
    /// Per slot, the key and its id ([`KeyIds::EMPTY`]: free).
    slots: Vec<([u64; 4], u32)>,
    /// The keys in id order.
    keys: Vec<[u64; 4]>,
    shift: u32,
}

impl KeyIds {
    const EMPTY: u32 = u32::MAX;

    fn new() -> Self {
        let bits = 10;
        KeyIds {
            slots: vec![([0; 4], Self::EMPTY); 1 << bits],
            keys: Vec::new(),
            shift: 64 - bits,
        }
    }

    /// The home slot of `key`: a multiplicative hash of its words, rotated apart.
    #[inline(always)]
    fn slot(shift: u32, key: &[u64; 4]) -> usize {
        const C: u64 = 0x9E37_79B9_7F4A_7C15;
        let h = key[0] ^ key[1].rotate_left(21) ^ key[2].rotate_left(42) ^ key[3].rotate_left(11);
        (h.wrapping_mul(C) >> shift) as usize
    }

    /// The id of `key`, inserting it (as the next id) when absent; `true` when new. The key
    /// must not be all zero (a free slot's key): a bond's ξ is never zero.
    #[inline(always)]
    fn id(&mut self, key: [u64; 4]) -> (u32, bool) {
        debug_assert!(key != [0; 4]);
        let mask = self.slots.len() - 1;
        let mut s = Self::slot(self.shift, &key) & mask;
        loop {
            let (k, id) = &self.slots[s];
            // branch-free comparison of the four words (a free slot never matches)
            if (k[0] ^ key[0]) | (k[1] ^ key[1]) | (k[2] ^ key[2]) | (k[3] ^ key[3]) == 0 {
                return (*id, false);
            }
            if *id == Self::EMPTY {
                break;
            }
            s = (s + 1) & mask;
        }
        let id = self.keys.len() as u32;
        self.keys.push(key);
        self.slots[s] = (key, id);
        if 2 * self.keys.len() > self.slots.len() {
            self.grow();
        }
        (id, true)
    }

    fn grow(&mut self) {
        let bits = 64 - self.shift + 1;
        self.shift = 64 - bits;
        self.slots = vec![([0; 4], Self::EMPTY); 1 << bits];
        let mask = self.slots.len() - 1;
        for (id, key) in self.keys.iter().enumerate() {
            let mut s = Self::slot(self.shift, key) & mask;
            while self.slots[s].1 != Self::EMPTY {
                s = (s + 1) & mask;
            }
            self.slots[s] = (*key, id as u32);
        }
    }
}

/// The reverse index of sorted, symmetric CSR rows: for each bond a→j, the slot of j→a in
/// j's row, i.e. `offsets[j]` plus the number of j's neighbours below a.
///
/// A CSR transpose over contiguous blocks of rows, one task per block (one block per thread,
/// bonds balanced): visiting the rows a of a block in increasing order meets each j's
/// neighbours of that block in the order of j's row, so the bond j→a is at the block's cursor
/// of j, which starts at `offsets[j]` plus the number of j's neighbours below the block's
/// first row (a binary search in j's sorted row). The result is unique, so it does not depend
/// on the blocking or the thread count.
fn reverse_index(offsets: &[usize], neighbour: &[u32]) -> Vec<u32> {
    let nblk = if crate::exec::serial() {
        1
    } else {
        crate::exec::num_threads().clamp(1, 64)
    };
    reverse_index_blocks(offsets, neighbour, nblk)
}

/// [`reverse_index`] over `nblk` blocks of rows.
fn reverse_index_blocks(offsets: &[usize], neighbour: &[u32], nblk: usize) -> Vec<u32> {
    let n = offsets.len() - 1;
    let nb = neighbour.len();
    let mut reverse = vec![0u32; nb];
    let nblk = nblk.max(1);
    // block k holds the rows first[k]..first[k + 1], with about nb / nblk bonds each
    let mut first: Vec<usize> = (0..nblk)
        .map(|k| offsets.partition_point(|&o| o < k * nb / nblk).min(n))
        .collect();
    first[0] = 0;
    first.push(n);
    for k in 1..=nblk {
        first[k] = first[k].max(first[k - 1]);
    }
    let blk_off: Vec<usize> = first.iter().map(|&a| offsets[a]).collect();
    let mut blocks = split_rows(&mut reverse, &blk_off);
    let first = &first;
    for_each_task_mut(&mut blocks, |k, rev| {
        let (a0, a1) = (first[k], first[k + 1]);
        if a0 == a1 {
            return;
        }
        let mut cursor: Vec<u32> = (0..n)
            .map(|j| {
                let row = &neighbour[offsets[j]..offsets[j + 1]];
                (offsets[j] + row.partition_point(|&i| (i as usize) < a0)) as u32
            })
            .collect();
        let base = offsets[a0];
        for (b, &j) in neighbour[base..offsets[a1]].iter().enumerate() {
            let c = &mut cursor[j as usize];
            rev[b] = *c;
            *c += 1;
        }
    });
    reverse
}

/// Largest number of distinct (ξ, ω V_B) the table holds (the ids are `u16`).
const GEO_TABLE_MAX: usize = u16::MAX as usize + 1;

/// Particles per block of the parallel table build (fixed, so the result does not depend on
/// the thread count).
const GEO_BLOCK: usize = 1024;

/// Builds the bond geometry table: the distinct (ξ, ω V_B) (bitwise) in order of first
/// appearance in bond order, and one `u16` id per bond; `None` when there are more than
/// [`GEO_TABLE_MAX`]. Each block of [`GEO_BLOCK`] particles dedups its bonds into its own
/// table in parallel; the block tables are then merged in block order (so the global order is
/// the first appearance in bond order, as a serial pass would give), and the bond ids are
/// remapped in parallel.
#[allow(clippy::type_complexity)]
fn geo_table<T: Real, const D: usize>(
    geom: &BondGeometry<'_, T, D>,
    offsets: &[usize],
    neighbour: &[u32],
) -> Option<(Vec<(Vector<T, D>, T)>, Vec<u16>)> {
    let n = offsets.len() - 1;
    let nb = neighbour.len();
    let nblk = n.div_ceil(GEO_BLOCK);
    let blk_off: Vec<usize> = (0..=nblk)
        .map(|c| offsets[(c * GEO_BLOCK).min(n)])
        .collect();
    let mut geo = vec![0u16; nb];
    struct Block<'a, T: Real, const D: usize> {
        geo: &'a mut [u16],
        ids: Option<KeyIds>,
        values: Vec<(Vector<T, D>, T)>,
    }
    let mut blocks: Vec<Block<'_, T, D>> = split_rows(&mut geo, &blk_off)
        .into_iter()
        .map(|geo| Block {
            geo,
            ids: None,
            values: Vec::new(),
        })
        .collect();
    for_each_task_mut(&mut blocks, |c, blk| {
        let mut ids = KeyIds::new();
        let (a0, a1) = (c * GEO_BLOCK, ((c + 1) * GEO_BLOCK).min(n));
        let base = offsets[a0];
        for a in a0..a1 {
            let (r0, r1) = (offsets[a], offsets[a + 1]);
            let out = &mut blk.geo[r0 - base..r1 - base];
            let xa = geom.x0[a];
            for (g, &b) in out.iter_mut().zip(&neighbour[r0..r1]) {
                let (x, w) = geom.bond_from(a, &xa, b as usize);
                let (id, new) = ids.id(geo_key(&x, w));
                if new {
                    if ids.keys.len() > GEO_TABLE_MAX {
                        return; // the merge sees the overflow
                    }
                    blk.values.push((x, w));
                }
                *g = id as u16;
            }
        }
        blk.ids = Some(ids);
    });
    // merge in block order
    let mut global = KeyIds::new();
    let mut table: Vec<(Vector<T, D>, T)> = Vec::new();
    let mut maps: Vec<Vec<u16>> = Vec::with_capacity(nblk);
    for blk in &blocks {
        let ids = blk.ids.as_ref()?;
        if ids.keys.len() > GEO_TABLE_MAX {
            return None;
        }
        let mut map = Vec::with_capacity(ids.keys.len());
        for (key, v) in ids.keys.iter().zip(&blk.values) {
            let (id, new) = global.id(*key);
            if new {
                if table.len() == GEO_TABLE_MAX {
                    return None;
                }
                table.push(*v);
            }
            map.push(id as u16);
        }
        maps.push(map);
    }
    let maps = &maps;
    for_each_task_mut(&mut blocks, |c, blk| {
        let map = &maps[c];
        for g in blk.geo.iter_mut() {
            *g = map[*g as usize];
        }
    });
    drop(blocks);
    log::debug!(
        "bond geometry table: {} distinct (ξ, ωV) pairs for {} bonds",
        table.len(),
        nb
    );
    Some((table, geo))
}

/// Output of one cell of the neighbour search: per-member counts and their concatenated rows.
#[derive(Default)]
struct GroupOut {
    counts: Vec<u32>,
    flat: Vec<u32>,
}

/// Regular lattices for the tests of the PD modules.
#[cfg(test)]
#[allow(clippy::needless_range_loop)]
pub(crate) mod lattice {
    use super::*;

    /// A lattice of `n[0] × … × n[D-1]` points of spacing `dx` (x fastest), with its integer
    /// coordinates, volumes dx^D and horizons `m dx`.
    pub struct Lattice<T: Real, const D: usize> {
        pub n: [usize; D],
        pub x0: Vec<Vector<T, D>>,
        pub ijk: Vec<[usize; D]>,
        pub volume: Vec<T>,
        pub horizon: Vec<T>,
    }

    impl<T: Real, const D: usize> Lattice<T, D> {
        pub fn new(n: [usize; D], dx: f64, m: f64) -> Self {
            let total: usize = n.iter().product();
            let mut x0 = Vec::with_capacity(total);
            let mut ijk = Vec::with_capacity(total);
            for lin in 0..total {
                let mut rem = lin;
                let mut c = [0usize; D];
                for k in 0..D {
                    c[k] = rem % n[k];
                    rem /= n[k];
                }
                x0.push(Vector::<T, D>::from_fn(|k, _| T::lit(c[k] as f64 * dx)));
                ijk.push(c);
            }
            Lattice {
                n,

                x0,
                ijk,
                volume: vec![T::lit(dx.powi(D as i32)); total],
                horizon: vec![T::lit(m * dx); total],
            }
        }

        pub fn len(&self) -> usize {
            self.x0.len()
        }

        /// Lattice distance (in spacings) to the nearest face.
        pub fn depth(&self, i: usize) -> usize {
            (0..D)
                .map(|k| self.ijk[i][k].min(self.n[k] - 1 - self.ijk[i][k]))
                .min()
                .unwrap()
        }

        pub fn families(&self, influence: Influence) -> Families<T, D> {
            let member = vec![true; self.len()];
            build_families(&self.x0, &self.volume, &self.horizon, &member, influence)
        }
    }

    /// A small deterministic pseudo-random generator (SplitMix64) in [-1, 1).
    pub struct Rng(pub u64);
    impl Rng {
        pub fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::lattice::Lattice;
    use super::*;

    /// Lattice points with |n| ≤ r, excluding the origin.
    fn lattice_count(d: usize, r: f64) -> usize {
        let m = r.floor() as i64;
        let mut c = 0;
        let rng = -m..=m;
        if d == 2 {
            for i in rng.clone() {
                for j in rng.clone() {
                    if (i * i + j * j) as f64 <= r * r && (i, j) != (0, 0) {
                        c += 1;
                    }
                }
            }
        } else {
            for i in rng.clone() {
                for j in rng.clone() {
                    for k in rng.clone() {
                        if (i * i + j * j + k * k) as f64 <= r * r && (i, j, k) != (0, 0, 0) {
                            c += 1;
                        }
                    }
                }
            }
        }
        c
    }

    fn check_symmetry<T: Real, const D: usize>(f: &Families<T, D>) {
        assert_eq!(f.offsets.len(), f.len() + 1);
        for a in 0..f.len() {
            let row = &f.neighbour[f.bonds(a)];
            assert!(row.windows(2).all(|w| w[0] < w[1]), "row {a} sorted");
            for b in f.bonds(a) {
                let r = f.reverse[b] as usize;
                let nb = f.neighbour[b] as usize;
                assert_ne!(nb, a);
                assert!(f.bonds(nb).contains(&r));
                assert_eq!(f.neighbour[r] as usize, a);
                assert_eq!(f.reverse[r] as usize, b);
                assert_eq!(f.xw(r).0, -f.xw(b).0);
                assert_eq!(f.xw(b).1.to_f64() / f.xw(r).1.to_f64(), 1.0);
            }
        }
    }

    #[test]
    fn lattice_31_cubed_has_3244494_bonds() {
        let lat = Lattice::<f64, 3>::new([31; 3], 1e-3, 3.015);
        let f = lat.families(Influence::Constant);
        assert_eq!(f.len(), 29_791);
        assert_eq!(f.n_bonds(), 3_244_494);
        assert_eq!(lattice_count(3, 3.015), 122);
        let centre = 15 + 31 * (15 + 31 * 15);
        assert_eq!(f.bonds(centre).len(), 122);
        for i in 0..lat.len() {
            if lat.depth(i) >= 3 {
                assert_eq!(f.bonds(i).len(), 122, "interior particle {i}");
            }
        }
        assert!(f.bonds(0).len() < 122);
        check_symmetry(&f);
        assert!(f
            .initial_count
            .iter()
            .zip(f.offsets.windows(2))
            .all(|(&c, w)| c as usize == w[1] - w[0]));
    }

    #[test]
    fn lattice_2d_interior_has_28_bonds_and_is_symmetric() {
        let lat = Lattice::<f64, 2>::new([20, 17], 0.5, 3.015);
        let f = lat.families(Influence::Linear);
        assert_eq!(lattice_count(2, 3.015), 28);
        for i in 0..lat.len() {
            if lat.depth(i) >= 3 {
                assert_eq!(f.bonds(i).len(), 28);
            }
        }
        check_symmetry(&f);
        // ω = 1 − r/δ times V = 0.25 for a bond of length dx
        let i = 5 + 20 * 5;
        let b = f
            .bonds(i)
            .find(|&b| f.neighbour[b] as usize == i + 1)
            .unwrap();
        assert!((f.xw(b).1 - (1.0 - 1.0 / 3.015) * 0.25).abs() < 1e-15);
    }

    #[test]
    fn f32_lattice_and_variable_horizon_are_symmetric() {
        let lat = Lattice::<f32, 3>::new([9, 8, 7], 1e-3, 3.015);
        let f = lat.families(Influence::Inverse);
        check_symmetry(&f);
        for i in 0..lat.len() {
            if lat.depth(i) >= 3 {
                assert_eq!(f.bonds(i).len(), 122);
            }
        }
        // variable horizons: pair horizon ½(δ_A + δ_B)
        let lat = Lattice::<f64, 2>::new([15, 15], 1.0, 2.0);
        let h: Vec<f64> = (0..lat.len()).map(|i| 1.5 + (i % 5) as f64 * 0.4).collect();
        let member: Vec<bool> = (0..lat.len()).map(|i| i % 7 != 3).collect();
        let f = build_families(&lat.x0, &lat.volume, &h, &member, Influence::Constant);
        check_symmetry(&f);
        for a in 0..lat.len() {
            if !member[a] {
                assert!(f.bonds(a).is_empty());
                continue;
            }
            let expect = (0..lat.len())
                .filter(|&b| {
                    b != a
                        && member[b]
                        && (lat.x0[b] - lat.x0[a]).norm() <= 0.5 * (h[a] + h[b]) * (1.0 + 1e-9)
                })
                .count();
            assert_eq!(f.bonds(a).len(), expect);
        }
    }

    /// (ξ, ω V_B) of every bond as the per-bond build computed it before the table existed.
    fn reference_geometry<T: Real, const D: usize>(
        x0: &[Vector<T, D>],
        volume: &[T],
        h: &[T],
        inf: Influence,
        a: usize,
        b: usize,
    ) -> (Vector<T, D>, T) {
        let pa: [f64; D] = std::array::from_fn(|k| x0[a][k].to_f64());
        let pb: [f64; D] = std::array::from_fn(|k| x0[b][k].to_f64());
        let r = dist2(&pa, &pb).sqrt();
        let w = inf.eval(r, 0.5 * (h[a].to_f64() + h[b].to_f64()));
        (x0[b] - x0[a], T::lit(w * volume[b].to_f64()))
    }

    /// Every bond's (ξ, ω V_B) is bitwise the reference; with the table, its ids are in order
    /// of first appearance; the intact shape tensors are bitwise the per-bond sums.
    fn check_geometry<T: Real, const D: usize>(
        x0: &[Vector<T, D>],
        volume: &[T],
        h: &[T],
        member: &[bool],
        inf: Influence,
        table: bool,
    ) {
        let f = build_families(x0, volume, h, member, inf);
        assert_eq!(!f.geo.is_empty(), table);
        assert_eq!(f.geo_table.is_empty(), !table);
        assert_eq!(f.xi.is_empty(), table);
        let bits = |x: T| x.to_f64().to_bits();
        let mut next = 0usize;
        let kt = f.intact_shape_tensors(member);
        for a in 0..f.len() {
            let mut k = Matrix::<T, D>::zeros();
            for b in f.bonds(a) {
                let (rx, rw) = reference_geometry(x0, volume, h, inf, a, f.neighbour[b] as usize);
                let (x, w) = f.xw(b);
                assert!((0..D).all(|d| bits(x[d]) == bits(rx[d])), "ξ of bond {b}");
                assert_eq!(bits(w), bits(rw), "ω V of bond {b}");
                if table {
                    let g = f.geo[b] as usize;
                    assert!(g <= next, "ids in order of first appearance");
                    next = next.max(g + 1);
                }
                k += (rx * rw) * rx.transpose();
            }
            assert!(kt[a]
                .iter()
                .zip(k.iter())
                .all(|(p, q)| bits(*p) == bits(*q)));
        }
        if table {
            assert_eq!(next, f.geo_table.len());
        }
        if volume.windows(2).all(|w| w[0] == w[1]) {
            check_symmetry(&f);
        }
    }

    #[test]
    fn geometry_table_is_bitwise_the_per_bond_geometry() {
        for inf in [Influence::Constant, Influence::Linear, Influence::Inverse] {
            let lat = Lattice::<f64, 3>::new([9, 8, 7], 1e-3, 3.015);
            let m = vec![true; lat.len()];
            check_geometry(&lat.x0, &lat.volume, &lat.horizon, &m, inf, true);
            let lat = Lattice::<f32, 3>::new([8, 9, 10], 1e-3, 3.015);
            let m = vec![true; lat.len()];
            check_geometry(&lat.x0, &lat.volume, &lat.horizon, &m, inf, true);
            let lat = Lattice::<f64, 2>::new([15, 15], 1.0, 2.0);
            let h: Vec<f64> = (0..lat.len()).map(|i| 1.5 + (i % 5) as f64 * 0.4).collect();
            let m: Vec<bool> = (0..lat.len()).map(|i| i % 7 != 3).collect();
            check_geometry(&lat.x0, &lat.volume, &h, &m, inf, true);
        }
    }

    #[test]
    fn sort_distinct_sorts_by_bitmap_and_by_comparison() {
        let mut rng = super::lattice::Rng(3);
        let mut scratch = SortScratch::default();
        for n in [0usize, 1, 5, 300] {
            // 1 000: a span of 64 summary bits and more; 100 000: the comparison sort
            for spread in [1u32, 10, 1_000, 100_000] {
                let mut v: Vec<u32> = (0..n as u32).map(|i| 7 + i * spread).collect();
                for i in (1..v.len()).rev() {
                    let j = ((rng.next() + 1.0) * 0.5 * (i + 1) as f64) as usize;
                    v.swap(i, j.min(i));
                }
                let mut want = v.clone();
                want.sort_unstable();
                sort_distinct(&mut v, &mut scratch);
                assert_eq!(v, want);
                assert!(scratch
                    .words
                    .iter()
                    .chain(&scratch.summary)
                    .all(|&w| w == 0));
            }
        }
    }

    #[test]
    fn irregular_cloud_falls_back_to_per_bond_geometry() {
        // 4,000 jittered points with ~60 bonds each: far more than 65,536 distinct (ξ, ωV)
        // (equal volumes: `check_symmetry` compares ω V of A→B and B→A)
        let lat = Lattice::<f64, 3>::new([20, 20, 10], 1.0, 2.5);
        let mut rng = super::lattice::Rng(7);
        let x0: Vec<Vector<f64, 3>> = lat
            .x0
            .iter()
            .map(|x| x + Vector::<f64, 3>::from_fn(|_, _| 0.3 * rng.next()))
            .collect();
        let m = vec![true; lat.len()];
        check_geometry(&x0, &lat.volume, &lat.horizon, &m, Influence::Linear, false);
    }

    #[test]
    fn stencil_holds_exactly_the_cells_within_reach() {
        fn check<const D: usize>(r: f64, nb: i64) {
            let st = stencil::<D>(r, nb as usize);
            let m = r.ceil() as i64 + 2;
            // closest approach between the unit cell o and the block [0, nb)^D, brute force
            let gap = |o: i64| {
                let (lo, hi) = (o as f64, o as f64 + 1.0);
                let d = (0.0 - hi).max(lo - nb as f64).max(0.0);
                d * d
            };
            let w = nb + 2 * m;
            let total = w.pow(D as u32);
            let mut want = 0;
            for lin in 0..total {
                let mut rem = lin;
                let o: [i64; D] = std::array::from_fn(|_| {
                    let v = rem % w - m;
                    rem /= w;
                    v
                });
                let near = (0..D).map(|k| gap(o[k])).sum::<f64>() <= r * r;
                let found = st
                    .iter()
                    .any(|(s, e)| (1..D).all(|k| s[k] == o[k]) && o[0] >= -e && o[0] <= nb - 1 + e);
                assert_eq!(near, found, "offset {o:?}, reach {r}, block {nb}");
                want += near as usize;
            }
            let cells: i64 = st.iter().map(|(_, e)| 2 * e + nb).sum();
            assert_eq!(cells as usize, want);
        }
        for r in [0.5, 1.0, 2.0, 2.990003, 3.000003, 4.7] {
            for nb in [1, 2, 3] {
                check::<1>(r, nb);
                check::<2>(r, nb);
                check::<3>(r, nb);
            }
        }
        // the grid search's stencils: 480 cells around a block of 2³, 697 around 3³
        for (nb, cells) in [(2, 480), (3, 697)] {
            let st = stencil::<3>(GRID_REACH * (1.0 + 1e-6), nb as usize);
            assert_eq!(st.iter().map(|(_, e)| 2 * e + nb).sum::<i64>(), cells);
        }
    }

    /// Brute-force families: every member pair within the pair horizon, sorted rows.
    fn brute_rows<const D: usize>(
        x0: &[Vector<f64, D>],
        h: &[f64],
        member: &[bool],
    ) -> Vec<Vec<u32>> {
        let n = x0.len();
        (0..n)
            .map(|a| {
                if !member[a] {
                    return Vec::new();
                }
                (0..n as u32)
                    .filter(|&b| {
                        let b = b as usize;
                        let pa: [f64; D] = std::array::from_fn(|k| x0[a][k]);
                        let pb: [f64; D] = std::array::from_fn(|k| x0[b][k]);
                        b != a && member[b] && in_horizon(dist2(&pa, &pb), h[a], h[b])
                    })
                    .collect()
            })
            .collect()
    }

    /// Grid and R-tree searches give bitwise the same families as brute force.
    fn check_searches<const D: usize>(
        x0: &[Vector<f64, D>],
        v: &[f64],
        h: &[f64],
        member: &[bool],
        inf: Influence,
    ) {
        let want = brute_rows(x0, h, member);
        let fs: Vec<Families<f64, D>> =
            [FamilySearch::Grid, FamilySearch::RTree, FamilySearch::Auto]
                .iter()
                .map(|&s| build_families_with(x0, v, h, member, inf, s))
                .collect();
        for f in &fs {
            for a in 0..x0.len() {
                assert_eq!(&f.neighbour[f.bonds(a)], &want[a][..], "row {a}");
            }
            assert_eq!(f.offsets, fs[0].offsets);
            assert_eq!(f.reverse, fs[0].reverse);
            assert_eq!(f.geo, fs[0].geo);
            for b in 0..f.n_bonds() {
                let (x, w) = f.xw(b);
                let (y, u) = fs[0].xw(b);
                assert!((0..D).all(|k| x[k].to_bits() == y[k].to_bits()));
                assert_eq!(w.to_bits(), u.to_bits());
            }
            check_symmetry(f);
        }
    }

    #[test]
    fn grid_and_rtree_searches_match_brute_force_on_random_clouds() {
        let mut rng = super::lattice::Rng(11);
        // 3D: uniform random points (no lattice), variable horizons, some non-members and
        // a coincident pair
        let n = 1500;
        let mut x0: Vec<Vector<f64, 3>> = (0..n)
            .map(|_| Vector::<f64, 3>::from_fn(|k, _| (1.0 + k as f64) * rng.next()))
            .collect();
        x0[7] = x0[3];
        let h: Vec<f64> = (0..n).map(|_| 0.35 + 0.1 * rng.next()).collect();
        // equal volumes: `check_symmetry` compares ω V of A→B and B→A
        let v = vec![1.3; n];
        let member: Vec<bool> = (0..n).map(|i| i % 11 != 5).collect();
        check_searches(&x0, &v, &h, &member, Influence::Linear);
        let hu = vec![0.4; n];
        check_searches(&x0, &v, &hu, &vec![true; n], Influence::Constant);
        // 2D: a jittered lattice in shuffled order, and a thin strip
        let lat = Lattice::<f64, 2>::new([30, 25], 1.0, 3.015);
        let mut x0: Vec<Vector<f64, 2>> = lat
            .x0
            .iter()
            .map(|x| x + Vector::<f64, 2>::from_fn(|_, _| 0.2 * rng.next()))
            .collect();
        for i in (1..x0.len()).rev() {
            let j = ((rng.next() + 1.0) * 0.5 * (i + 1) as f64) as usize;
            x0.swap(i, j.min(i));
        }
        let m = lat.len();
        let h: Vec<f64> = (0..m).map(|_| 3.015 + rng.next()).collect();
        check_searches(&x0, &lat.volume, &h, &vec![true; m], Influence::Inverse);
        let strip: Vec<Vector<f64, 2>> = (0..400)
            .map(|i| Vector::<f64, 2>::new(0.1 * i as f64, 0.01 * rng.next()))
            .collect();
        check_searches(
            &strip,
            &vec![1.0; 400],
            &vec![0.3; 400],
            &vec![true; 400],
            Influence::Constant,
        );
    }

    #[test]
    fn sparse_cloud_uses_the_rtree_and_matches_the_grid() {
        // two far-apart clusters: the dense grid would have far too many cells
        let mut rng = super::lattice::Rng(5);
        let x0: Vec<Vector<f64, 3>> = (0..400)
            .map(|i| {
                let c = if i % 2 == 0 { 0.0 } else { 1e4 };
                Vector::<f64, 3>::from_fn(|_, _| c + rng.next())
            })
            .collect();
        let member = vec![true; 400];
        let (v, h) = (vec![1.0; 400], vec![0.5; 400]);
        let pts: Vec<[f64; 3]> = x0.iter().map(|x| [x[0], x[1], x[2]]).collect();
        let members: Vec<u32> = (0..400).collect();
        assert!(Grid::new(&pts, &h, &members, 0.5, GRID_CELLS_PER_MEMBER).is_none());
        check_searches(&x0, &v, &h, &member, Influence::Constant);
    }

    #[test]
    fn reverse_index_is_the_same_for_any_blocking() {
        let lat = Lattice::<f64, 3>::new([12, 11, 10], 1.0, 3.015);
        let f = lat.families(Influence::Constant);
        for nblk in [1, 2, 3, 7, 64, 5000] {
            let rev = reverse_index_blocks(&f.offsets, &f.neighbour, nblk);
            assert_eq!(rev, f.reverse, "{nblk} blocks");
        }
        for a in 0..f.len() {
            for b in f.bonds(a) {
                let r = f.reverse[b] as usize;
                assert_eq!(f.reverse[r] as usize, b);
                assert_eq!(f.neighbour[r] as usize, a);
            }
        }
    }

    #[test]
    fn avx2_distance_test_is_bitwise_the_scalar_one() {
        let mut rng = super::lattice::Rng(17);
        for n in [0usize, 1, 7, 8, 33, 700] {
            let c: [Vec<f64>; 3] = std::array::from_fn(|_| (0..n).map(|_| rng.next()).collect());
            let p = [rng.next(), rng.next(), rng.next()];
            let (mut d1, mut h1) = (vec![0.0; n], vec![0u8; n]);
            let (mut d2, mut h2) = (vec![0.0; n], vec![0u8; n]);
            distance_test(&c, &p, 0.5, &mut d1, &mut h1);
            distance_test_best(has_avx2(), &c, &p, 0.5, &mut d2, &mut h2);
            assert_eq!(h1, h2);
            assert!(d1.iter().zip(&d2).all(|(a, b)| a.to_bits() == b.to_bits()));
            for k in 0..n {
                let ck = [c[0][k], c[1][k], c[2][k]];
                assert_eq!(d1[k].to_bits(), dist2(&p, &ck).to_bits());
            }
        }
    }

    #[test]
    fn geometry_table_with_unequal_volumes_and_negative_zeros() {
        // ωV of A→B and B→A differ with unequal volumes, and −0 coordinates give other ξ
        // bit patterns: the table must still be bitwise the per-bond geometry
        for inf in [Influence::Constant, Influence::Linear] {
            let lat = Lattice::<f64, 3>::new([9, 8, 7], 1.0, 3.015);
            let m = vec![true; lat.len()];
            let v: Vec<f64> = (0..lat.len())
                .map(|i| 1.0 + (i % 3) as f64 * 0.25)
                .collect();
            check_geometry(&lat.x0, &v, &lat.horizon, &m, inf, true);
            let mut x0 = lat.x0.clone();
            x0[0] = Vector::<f64, 3>::new(-0.0, -0.0, -0.0);
            x0[1][1] = -0.0;
            check_geometry(&x0, &lat.volume, &lat.horizon, &m, inf, true);
            let lat = Lattice::<f32, 2>::new([15, 14], 0.5, 3.015);
            let m = vec![true; lat.len()];
            let v: Vec<f32> = (0..lat.len())
                .map(|i| if i % 5 == 0 { 0.3 } else { 0.25 })
                .collect();
            check_geometry(&lat.x0, &v, &lat.horizon, &m, inf, true);
        }
    }

    #[test]
    fn damage_and_intact_count() {
        let lat = Lattice::<f64, 2>::new([10, 10], 1.0, 3.015);
        let mut f = lat.families(Influence::Constant);
        let i = 4 + 10 * 4;
        assert_eq!(f.intact_count(i), 28);
        assert_eq!(f.damage(i), 0.0);
        let b0 = f.offsets[i];
        f.break_pair(b0);
        f.break_pair(b0 + 1);
        assert_eq!(f.intact_count(i), 26);
        assert!((f.damage(i) - 2.0 / 28.0).abs() < 1e-15);
        assert_eq!(f.n_broken(), 2);
        let j = f.neighbour[b0] as usize;
        assert_eq!(f.intact_count(j), f.bonds(j).len() - 1);
    }
}
