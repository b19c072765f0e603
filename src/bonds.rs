//! Peridynamic families (bond lists) in compressed-row (CSR) form, with a reverse-bond index.
//!
//! The family H_A of a PD particle A (Fan & Li 2016, §2.1) holds the PD particles B with
//! |ξ| ≤ δ_AB, ξ = X_B − X_A (Eq. (1)), in the reference configuration. The horizon of a
//! pair is the symmetric δ_AB = ½(δ_A + δ_B), so that the bond set is symmetric
//! (B ∈ H_A ⇔ A ∈ H_B, DESIGN §2) and pair forces are action–reaction.
//!
//! Bonds of particle `i` occupy the slots `offsets[i]..offsets[i + 1]` of every per-bond array;
//! within a family the neighbours are sorted by index, so the layout is deterministic.

use crate::exec::for_each_mut;
use crate::linalg::Vector;
use crate::real::Real;
use rstar::primitives::GeomWithData;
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

    /// Builds [`Self::geo_table`] and [`Self::geo`] (serial; deterministic order).
    pub fn build_geo_table(&mut self) {
        use std::collections::HashMap;
        use std::hash::{BuildHasherDefault, Hasher};
        #[derive(Default)]
        struct Fx(u64);
        impl Hasher for Fx {
            fn finish(&self) -> u64 {
                self.0
            }
            fn write(&mut self, bytes: &[u8]) {
                for &b in bytes {
                    self.write_u64(b as u64);
                }
            }
            fn write_u64(&mut self, v: u64) {
                self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
            }
        }
        let mut map: HashMap<[u64; 4], u16, BuildHasherDefault<Fx>> = HashMap::default();
        let mut table = Vec::new();
        let mut geo: Vec<u16> = Vec::with_capacity(self.n_bonds());
        let same = |a: &(Vector<T, D>, T), x: &Vector<T, D>, w: T| {
            (0..D).all(|k| a.0[k].to_f64().to_bits() == x[k].to_f64().to_bits())
                && a.1.to_f64().to_bits() == w.to_f64().to_bits()
        };
        let mut prev = 0..0;
        for i in 0..self.len() {
            let row = self.bonds(i);
            for (k, b) in row.clone().enumerate() {
                let (x, w) = (self.xi[b], self.weight[b]);
                // lattice families repeat the previous particle's bond pattern: reuse its id
                // when the key is bitwise equal (the map would return the same id)
                if k < prev.len() {
                    let cand = geo[prev.start + k];
                    if same(&table[cand as usize], &x, w) {
                        geo.push(cand);
                        continue;
                    }
                }
                let mut key = [0u64; 4];
                for d in 0..D {
                    key[d] = x[d].to_f64().to_bits();
                }
                key[3] = w.to_f64().to_bits();
                let next = table.len();
                let id = *map.entry(key).or_insert_with(|| {
                    table.push((x, w));
                    next.min(u16::MAX as usize + 1) as u16
                });
                if table.len() > u16::MAX as usize + 1 {
                    self.geo_table.clear();
                    self.geo.clear();
                    return;
                }
                geo.push(id);
            }
            if !row.is_empty() {
                prev = row;
            }
        }
        log::debug!(
            "bond geometry table: {} distinct (ξ, ωV) pairs for {} bonds",
            table.len(),
            geo.len()
        );
        self.geo_table = table;
        self.geo = geo;
        // the table now holds every (ξ, ω V): drop the per-bond copies (32 bytes per bond
        // in f64); read bonds through `xw`
        self.xi = Vec::new();
        self.weight = Vec::new();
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

type Row<'a, T, const D: usize> = (&'a mut [u32], &'a mut [Vector<T, D>], &'a mut [T]);

/// Builds the PD families (§2.1; the paper's "Linklist").
///
/// A bond A–B exists when both are members, A ≠ B, X_A ≠ X_B and
/// |X_B − X_A| ≤ ½(δ_A + δ_B)(1 + [`HORIZON_TOLERANCE`]); its weight is ω(|ξ|, δ_AB) V_B.
/// Non-members get empty families; coincident particles are not bonded (a zero-length bond
/// has no direction).
///
/// The neighbour search runs on an rstar R-tree over the members' reference positions. To
/// amortise the per-query cost of the tree, members are binned into cells of side δ_max and
/// each cell makes one envelope query (its bounding box grown by the largest pair horizon);
/// the cell's candidates, sorted by index, are then filtered exactly for each member, so the
/// rows come out sorted by neighbour index. Cells are processed in parallel, rows are filled
/// in parallel, and the reverse index is a serial CSR transpose (O(bonds)). The result does
/// not depend on the binning or the thread count.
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
        let tree = RTree::bulk_load(
            members
                .iter()
                .map(|&i| GeomWithData::new(P(pts[i as usize]), i))
                .collect(),
        );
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

        // Pass 1: one envelope query per cell, exact filtering per member.
        groups_out = (0..ranges.len()).map(|_| GroupOut::default()).collect();
        let (tree, pts, h, order, ranges) = (&tree, &pts, &h, &order, &ranges);
        for_each_mut(&mut groups_out, |g, out| {
            let ids = &order[ranges[g].0..ranges[g].1];
            let mut blo = [f64::INFINITY; D];
            let mut bhi = [f64::NEG_INFINITY; D];
            let mut rq = 0.0_f64;
            for &a in ids {
                let p = &pts[a as usize];
                for k in 0..D {
                    blo[k] = blo[k].min(p[k]);
                    bhi[k] = bhi[k].max(p[k]);
                }
                rq = rq.max(0.5 * (h[a as usize] + hmax));
            }
            // generous margin; the exact symmetric test is applied below
            let rq = rq * tol * (1.0 + 1e-6);
            let env = rstar::AABB::from_corners(
                P(std::array::from_fn(|k| blo[k] - rq)),
                P(std::array::from_fn(|k| bhi[k] + rq)),
            );
            let mut cand: Vec<u32> = tree.locate_in_envelope(&env).map(|e| e.data).collect();
            cand.sort_unstable();
            let cp: Vec<[f64; D]> = cand.iter().map(|&j| pts[j as usize]).collect();
            let ch: Vec<f64> = cand.iter().map(|&j| h[j as usize]).collect();
            out.counts.reserve(ids.len());
            // a ball fills ≥ 15 % of its bounding cube of side 3r (3D; 35 % in 2D)
            out.flat.reserve(ids.len() * (cand.len() / 5 + 1));
            for &a in ids {
                let before = out.flat.len();
                let pa = &pts[a as usize];
                let ha = h[a as usize];
                let rmax = 0.5 * (ha + hmax) * tol; // bound on every pair horizon of a
                let rmax2 = rmax * rmax;
                for k in 0..cand.len() {
                    let d2 = dist2(pa, &cp[k]);
                    if d2 <= rmax2 {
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

    // Pass 2: fill the rows.
    let mut neighbour = vec![0u32; nb];
    let mut xi = vec![Vector::<T, D>::zeros(); nb];
    let mut weight = vec![T::zero(); nb];
    {
        let mut rows: Vec<Row<'_, T, D>> = split_rows(&mut neighbour, &offsets)
            .into_iter()
            .zip(split_rows(&mut xi, &offsets))
            .zip(split_rows(&mut weight, &offsets))
            .map(|((a, b), c)| (a, b, c))
            .collect();
        let (groups_out, src, pts, h) = (&groups_out, &src, &pts, &h);
        let row_of = |a: usize| -> &[u32] {
            let (g, st, c) = src[a];
            if c == 0 {
                return &[];
            }
            &groups_out[g as usize].flat[st as usize..(st + c) as usize]
        };
        for_each_mut(&mut rows, |a, row| {
            let (nbr, xir, wr) = row;
            for (k, &b32) in row_of(a).iter().enumerate() {
                let b = b32 as usize;
                nbr[k] = b32;
                xir[k] = x0[b] - x0[a];
                let r = dist2(&pts[a], &pts[b]).sqrt();
                let w = influence.eval(r, 0.5 * (h[a] + h[b]));
                wr[k] = T::lit(w * volume[b].to_f64());
            }
        });
    }
    drop(groups_out);

    // Pass 3: reverse index, a CSR transpose. Rows are sorted, so visiting the particles A in
    // increasing order meets each B's neighbours in the order of B's row: the bond B→A is at
    // offsets[B] + (number of times B was met so far). Serial, O(bonds), cache-friendly.
    let mut reverse = vec![0u32; nb];
    let mut cursor: Vec<u32> = vec![0; n];
    for a in 0..n {
        for b in offsets[a]..offsets[a + 1] {
            let j = neighbour[b] as usize;
            reverse[b] = (offsets[j] + cursor[j] as usize) as u32;
            cursor[j] += 1;
        }
    }
    debug_assert!((0..n).all(|j| cursor[j] as usize == offsets[j + 1] - offsets[j]));
    let initial_count = src.iter().map(|s| s.2).collect();
    let mut f = Families {
        offsets,
        neighbour,
        reverse,
        xi,
        weight,
        broken: vec![false; nb],
        initial_count,
        geo_table: Vec::new(),
        geo: Vec::new(),
    };
    f.build_geo_table();
    f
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
