//! Peridynamic families (bond lists) in compressed-row (CSR) form, with a reverse-bond index.
//!
//! The family H_A of a PD particle A (Fan & Li 2016, §2.1) holds the PD particles B with
//! |ξ| ≤ δ_AB, ξ = X_B − X_A (Eq. (1)), in the reference configuration. The horizon of a
//! pair is the symmetric δ_AB = ½(δ_A + δ_B), so that the bond set is symmetric
//! (B ∈ H_A ⇔ A ∈ H_B, DESIGN §2) and pair forces are action–reaction.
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

/// The influence function ω(|ξ|) of a bond (Eq. (4)), evaluated with the pair horizon δ_AB.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Influence {
    /// ω = 1 (the default, DESIGN §2).
    #[default]
    Constant,
    /// ω = 1 − r/δ (clipped at 0).
    Linear,
    /// ω = δ/r.
    Inverse,
}

impl Influence {
    /// ω(r) for a bond of reference length `r` and pair horizon `delta`.
    #[inline]
    pub fn eval(self, r: f64, delta: f64) -> f64 {
        match self {
            Influence::Constant => 1.0,
            Influence::Linear => (1.0 - r / delta).max(0.0),
            Influence::Inverse => delta / r,
        }
    }
}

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
#[inline]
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

/// Sorts distinct indices: through a bitmap over their range when it is at most 64 times
/// their number (a cell neighbourhood of a lattice in row-major or Morton order: a few words
/// per index), else by a comparison sort.
fn sort_distinct(v: &mut [u32]) {
    let (Some(&lo), Some(&hi)) = (v.iter().min(), v.iter().max()) else {
        return;
    };
    let span = (hi - lo) as usize + 1;
    if span > 64 * v.len() {
        v.sort_unstable();
        return;
    }
    let mut bits = vec![0u64; span.div_ceil(64)];
    for &i in v.iter() {
        let o = (i - lo) as usize;
        bits[o / 64] |= 1 << (o % 64);
    }
    let mut k = 0;
    for (w, &word) in bits.iter().enumerate() {
        let mut word = word;
        while word != 0 {
            v[k] = lo + (64 * w) as u32 + word.trailing_zeros();
            word &= word - 1;
            k += 1;
        }
    }
    debug_assert_eq!(k, v.len(), "indices must be distinct");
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

/// Builds the PD families (§2.1; the paper's "Linklist").
///
/// A bond A–B exists when both are members, A ≠ B, X_A ≠ X_B and
/// |X_B − X_A| ≤ ½(δ_A + δ_B)(1 + [`HORIZON_TOLERANCE`]); its weight is ω(|ξ|, δ_AB) V_B.
/// Non-members get empty families; coincident particles are not bonded (a zero-length bond
/// has no direction).
///
/// The members are binned into cells of side δ_max; an rstar R-tree is bulk-loaded once over
/// the cells' bounding boxes (a bucket R-tree: ~1,000 boxes for the TNT cube instead of
/// 29,448 points). Each cell makes one envelope query (its box grown by its largest pair
/// horizon) that returns the ~27 cells around it; their members, sorted by index, are the
/// candidates, which are tested for every member of the cell with a vectorisable distance
/// loop and then the exact symmetric test, so the rows come out sorted by neighbour index.
/// Cells are processed in parallel, the rows are copied out in parallel after a prefix sum
/// of the counts, the bond geometry goes straight into the table of distinct (ξ, ω V_B)
/// (parallel per block of particles, merged in block order; see [`Families::geo_table`]),
/// and the reverse index is a serial CSR transpose (O(bonds)). The result does not depend on
/// the binning or the thread count. `RUST_LOG=debug` prints the time of each phase.
pub fn build_families<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    horizon: &[T],
    member: &[bool],
    influence: Influence,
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
    let tol = 1.0 + HORIZON_TOLERANCE;

    let mut groups_out: Vec<GroupOut> = Vec::new();
    let mut src = vec![(0u32, 0u32, 0u32); n]; // (group, start, count) per particle
    if !members.is_empty() && hmax > 0.0 && hmax.is_finite() {
        // bin the members into cells of side δ_max (only for locality of the queries)
        let cell = hmax * tol;
        let mut lo = [f64::INFINITY; D];
        for &i in &members {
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
        groups_out = (0..ranges.len()).map(|_| GroupOut::default()).collect();
        let (tree, pts, h, order, ranges, bbox) = (&tree, &pts, &h, &order, &ranges, &bbox);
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
            for c in tree.locate_in_envelope_intersecting(&env) {
                let (s, e) = ranges[c.data as usize];
                cand.extend_from_slice(&order[s..e]);
            }
            sort_distinct(&mut cand);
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
            for &a in ids {
                let before = out.flat.len();
                let pa = &pts[a as usize];
                let ha = h[a as usize];
                let rmax = 0.5 * (ha + hmax) * tol; // bound on every pair horizon of a
                let rmax2 = rmax * rmax;
                // |ξ|² as `dist2` sums it ((b − a)² is (a − b)² bitwise), against the bound
                distance_test(&cs, pa, rmax2, &mut d2s, &mut hit);
                // the exact symmetric test on the few that pass, in candidate (index) order
                for (w, bytes) in hit.chunks_exact(8).enumerate() {
                    let mut word = u64::from_le_bytes(bytes.try_into().unwrap());
                    while word != 0 {
                        let byte = word.trailing_zeros() / 8;
                        word &= !(0xff_u64 << (8 * byte));
                        let k = 8 * w + byte as usize;
                        let d2 = d2s[k];
                        let rab = 0.5 * (ha + ch[k]) * tol;
                        if d2 > 0.0 && d2 <= rab * rab && cand[k] != a {
                            out.flat.push(cand[k]);
                        }
                    }
                }
                out.counts.push((out.flat.len() - before) as u32);
            }
        });
        for (g, r) in ranges.iter().enumerate() {
            let mut st = 0u32;
            for (k, &a) in order[r.0..r.1].iter().enumerate() {
                let c = groups_out[g].counts[k];
                src[a as usize] = (g as u32, st, c);
                st += c;
            }
        }
    }

    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0usize);
    for s in &src {
        offsets.push(offsets.last().unwrap() + s.2 as usize);
    }
    let nb = offsets[n];
    assert!(nb < u32::MAX as usize, "too many bonds for u32 indices");
    let t_search = t0.elapsed();

    // Pass 2: the neighbour rows (a parallel copy out of the cells' lists).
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

    // Pass 4: reverse index, a CSR transpose. Rows are sorted, so visiting the particles A in
    // increasing order meets each B's neighbours in the order of B's row: the bond B→A is at
    // offsets[B] + (number of times B was met so far). Serial, O(bonds), cache-friendly.
    let mut reverse = vec![0u32; nb];
    let mut cursor: Vec<u32> = offsets[..n].iter().map(|&o| o as u32).collect();
    for a in 0..n {
        for b in offsets[a]..offsets[a + 1] {
            let j = neighbour[b] as usize;
            reverse[b] = cursor[j];
            cursor[j] += 1;
        }
    }
    debug_assert!((0..n).all(|j| cursor[j] as usize == offsets[j + 1]));
    let initial_count = src.iter().map(|s| s.2).collect();
    let t_rev = t0.elapsed();
    log::debug!(
        "family build: {} bonds, search {:.1} ms, rows {:.1} ms, geometry {:.1} ms ({} distinct (ξ, ωV)), reverse {:.1} ms",
        nb,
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

    #[inline(always)]
    fn slot(shift: u32, key: &[u64; 4]) -> usize {
        const C: u64 = 0x9E37_79B9_7F4A_7C15;
        let h = (key[0] ^ key[1].rotate_left(21) ^ key[2].rotate_left(42)).wrapping_mul(C);
        let h = (h ^ key[3]).wrapping_mul(C);
        (h >> shift) as usize
    }

    /// The id of `key`, inserting it (as the next id) when absent; `true` when new.
    #[inline(always)]
    fn id(&mut self, key: [u64; 4]) -> (u32, bool) {
        let mask = self.slots.len() - 1;
        let mut s = Self::slot(self.shift, &key);
        loop {
            let (k, id) = &self.slots[s];
            if *id == Self::EMPTY {
                break;
            }
            if *k == key {
                return (*id, false);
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
            let mut s = Self::slot(self.shift, key);
            while self.slots[s].1 != Self::EMPTY {
                s = (s + 1) & mask;
            }
            self.slots[s] = (*key, id as u32);
        }
    }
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
        check_symmetry(&f);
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
        for n in [0usize, 1, 5, 300] {
            for spread in [1u32, 10, 100_000] {
                let mut v: Vec<u32> = (0..n as u32).map(|i| 7 + i * spread).collect();
                for i in (1..v.len()).rev() {
                    let j = ((rng.next() + 1.0) * 0.5 * (i + 1) as f64) as usize;
                    v.swap(i, j.min(i));
                }
                let mut want = v.clone();
                want.sort_unstable();
                sort_distinct(&mut v);
                assert_eq!(v, want);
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
