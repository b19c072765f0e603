//! The crate's spatial search: the fixed-radius search in the current configuration for the
//! SPH support S_A (docs/method.md §2.4; this module, [`CellGrid`], [`RTreeSearch`]) and
//! the fixed-horizon search in the reference configuration for the PD families
//! ([`horizon`], docs/method.md §2.3), on one cell grid ([`cells`]) and one rstar point
//! adapter ([`TreePoint`]), both giving their rows as one CSR type ([`NeighbourList`]).
//!
//! For the SPH support, a pair (A, B), A ≠ B, is a neighbour pair when |x_A − x_B| < ½ (r_A + r_B), with r the
//! particle's *reach* (κ h, plus the Verlet skin when one is used). The criterion is
//! symmetric, so B ∈ S_A ⇔ A ∈ S_B and SPH pair forces stay antisymmetric.
//!
//! Rows are built for the *query* particles (the gas); the rows of the other particles (soil
//! seen as SPH) are the transpose, so each of them lists the query particles that see it.
//! Every row is sorted by particle index, which makes all sums over it deterministic.

pub mod cells;
pub(crate) mod distance;
mod grid;
pub mod horizon;
mod rtree;

pub use cells::Cells;
pub use grid::CellGrid;
pub use horizon::{horizon_rows, FamilySearch, HORIZON_TOLERANCE};
pub use rtree::{RTreeSearch, TreePoint};

use crate::linalg::Vector;
use crate::real::Real;

/// A neighbour list in compressed-row (CSR) form.
#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    /// Row `i` is `index[offsets[i]..offsets[i + 1]]`.
    pub offsets: Vec<usize>,
    /// Neighbour indices, each row sorted ascending. Changing `offsets` or `index` after
    /// [`Self::fill_mirror`] requires filling (or clearing) the mirror again.
    pub index: Vec<u32>,
    /// For each entry (A, B) the position of (B, A) in row B, or [`NO_MIRROR`]; empty until
    /// [`Self::fill_mirror`] (see [`Self::mirror`]).
    mirror: Vec<u32>,
}

/// The mirror of an entry whose reverse pair is not in the list.
pub const NO_MIRROR: u32 = u32::MAX;

/// A raw pointer to the mirror buffer, written row by row from the parallel loop.
struct MirrorPtr(*mut u32);
// SAFETY: each row writes only its own range of entries, and the ranges are disjoint.
unsafe impl Sync for MirrorPtr {}
unsafe impl Send for MirrorPtr {}

impl NeighbourList {
    /// Bytes held by the list's arrays.
    pub fn heap_bytes(&self) -> usize {
        use crate::sim::vec_bytes;
        vec_bytes(&self.offsets) + vec_bytes(&self.index) + vec_bytes(&self.mirror)
    }

    /// A list of the given rows (no mirror).
    pub fn new(offsets: Vec<usize>, index: Vec<u32>) -> Self {
        Self {
            offsets,
            index,
            mirror: Vec::new(),
        }
    }

    /// Drops the mirror (after the rows were changed in place).
    pub fn clear_mirror(&mut self) {
        self.mirror.clear();
    }

    /// Fills the mirror of every entry: the position of (B, A) in row B (a binary search of
    /// the sorted row, from the row of the smaller index, which writes both entries), or
    /// [`NO_MIRROR`]. It lets a pair's symmetric values (the kernel factor
    /// F_AB = F_BA) be computed once, by the row of the smaller index. Called by
    /// [`VerletList::update`] at each build; a list changed afterwards must call it again.
    pub fn fill_mirror(&mut self) {
        let (offsets, index) = (&self.offsets, &self.index);
        let rows = offsets.len().saturating_sub(1);
        self.mirror.clear();
        self.mirror.resize(index.len(), NO_MIRROR);
        let mirror = MirrorPtr(self.mirror.as_mut_ptr());
        let mirror = &mirror;
        // a zero-sized item per row (no allocation): the parallel loop over the rows
        let mut each_row = vec![(); rows];
        crate::exec::for_each_mut(&mut each_row, |i, _| {
            let (a, b) = (offsets[i], offsets[i + 1]);
            for e in a..b {
                let j = index[e] as usize;
                // each pair from its smaller index, which writes both entries
                if j <= i || j >= rows {
                    continue;
                }
                // j listed once in row i, and i once in row j: then the mirror of the mirror
                // is e (rows are sorted, so a repeat would be adjacent)
                let once_here = (e == a || index[e - 1] as usize != j)
                    && (e + 1 == b || index[e + 1] as usize != j);
                if !once_here {
                    continue;
                }
                let (ja, jb) = (offsets[j], offsets[j + 1]);
                if let Ok(k) = index[ja..jb].binary_search(&(i as u32)) {
                    let m = ja + k;
                    let once_there = (k == 0 || index[m - 1] as usize != i)
                        && (m + 1 == jb || index[m + 1] as usize != i);
                    if once_there {
                        // SAFETY: e < index.len() = mirror.len() lies in row i's range, m in
                        // row j's with index[m] = i < j: row i is the only row that writes
                        // an entry of another row whose value is i, and row j writes only
                        // its entries of values above j
                        unsafe {
                            *mirror.0.add(e) = m as u32;
                            *mirror.0.add(m) = e as u32;
                        }
                    }
                }
            }
        });
    }

    /// The mirror of every entry after [`Self::fill_mirror`], if it was filled for the
    /// present rows (else `None`): for an entry e = (A, B), `mirror[e]` is the position of
    /// (B, A) in row B, and `mirror[mirror[e]] = e` (a pair listed more than once in a row has
    /// no mirror). Parallel loops rely on this to let one row write a pair's values into both
    /// entries, so a list whose `offsets` or `index` are changed after the fill must be filled
    /// again (or cleared with [`Self::clear_mirror`]).
    pub fn mirror(&self) -> Option<&[u32]> {
        (self.mirror.len() == self.index.len() && !self.index.is_empty())
            .then_some(&self.mirror[..])
    }

    /// The neighbours of particle `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.index[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Total number of (directed) entries.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// `true` when the list holds no pair.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
}

/// Splits a per-entry array of CSR rows with row starts `offsets` into one mutable slice per
/// row.
pub(crate) fn split_rows<'a, X>(mut data: &'a mut [X], offsets: &[usize]) -> Vec<&'a mut [X]> {
    let mut rows = Vec::with_capacity(offsets.len().saturating_sub(1));
    for w in offsets.windows(2) {
        let (head, tail) = std::mem::take(&mut data).split_at_mut(w[1] - w[0]);
        rows.push(head);
        data = tail;
    }
    rows
}

/// A fixed-radius search structure. Implementations fill the rows of the query particles;
/// [`complete_transpose`] then adds the rows of the others.
pub trait NeighbourSearch<T: Real, const D: usize>: Send + Sync {
    /// Short name (`"grid"`, `"rtree"`).
    fn name(&self) -> &'static str;
    /// Builds the rows of every `query[i] == true` particle against all `member` particles
    /// (rows of non-query particles are left empty).
    fn build(
        &mut self,
        x: &[Vector<T, D>],
        reach: &[T],
        query: &[bool],
        member: &[bool],
        out: &mut NeighbourList,
    );
}

/// Adds to the (empty) rows of non-query particles the query particles that list them, in
/// ascending order, so that every pair appears in both rows.
/// `buffers` keeps the buffers between calls (the old list's arrays are swapped into it), so a
/// rebuild allocates nothing once the sizes have settled.
pub fn complete_transpose(
    query: &[bool],
    list: &mut NeighbourList,
    buffers: &mut TransposeBuffers,
) {
    let TransposeBuffers {
        counts: scratch,
        offsets: new_offsets,
        index,
    } = buffers;
    let n = query.len();
    if query.iter().all(|&q| q) {
        return;
    }
    // count transposed entries per non-query row
    scratch.clear();
    scratch.resize(n + 1, 0);
    for i in 0..n {
        if !query[i] {
            continue;
        }
        for &j in list.row(i) {
            if !query[j as usize] {
                scratch[j as usize] += 1;
            }
        }
    }
    // new offsets: query rows keep their length, non-query rows get their counts
    new_offsets.clear();
    new_offsets.push(0usize);
    for i in 0..n {
        let len = if query[i] {
            list.offsets[i + 1] - list.offsets[i]
        } else {
            scratch[i]
        };
        new_offsets.push(new_offsets[i] + len);
    }
    let total = new_offsets[n];
    index.clear();
    index.resize(total, 0);
    // copy query rows, and prepare fill cursors of non-query rows
    for i in 0..n {
        if query[i] {
            let src = list.row(i);
            index[new_offsets[i]..new_offsets[i] + src.len()].copy_from_slice(src);
        } else {
            scratch[i] = new_offsets[i];
        }
    }
    for i in 0..n {
        if !query[i] {
            continue;
        }
        for k in list.offsets[i]..list.offsets[i + 1] {
            let j = list.index[k] as usize;
            if !query[j] {
                index[scratch[j]] = i as u32;
                scratch[j] += 1;
            }
        }
    }
    std::mem::swap(&mut list.offsets, new_offsets);
    std::mem::swap(&mut list.index, index);
}

/// Reused buffers of [`complete_transpose`].
#[derive(Clone, Debug, Default)]
pub struct TransposeBuffers {
    counts: Vec<usize>,
    offsets: Vec<usize>,
    index: Vec<u32>,
}

/// Which search structure a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SearchMethod {
    /// Uniform cell grid (counting sort), the default.
    Grid,
    /// rstar R-tree rebuilt at each list update.
    Rtree,
}

/// Makes the search structure of a method.
pub fn make_search<T: Real, const D: usize>(m: SearchMethod) -> Box<dyn NeighbourSearch<T, D>> {
    match m {
        SearchMethod::Grid => Box::new(CellGrid::<T, D>::default()),
        SearchMethod::Rtree => Box::new(RTreeSearch::default()),
    }
}

/// Checks the mirror of a list (every listed mirror of an entry (A, B) is the entry (B, A) in
/// row B, whose own mirror is the entry (A, B)) and returns how many entries have one.
#[cfg(test)]
pub(crate) fn assert_mirror_consistent(l: &NeighbourList) -> usize {
    let m = l.mirror().expect("a mirror");
    let mut listed = 0;
    for i in 0..l.rows() {
        for e in l.offsets[i]..l.offsets[i + 1] {
            if m[e] == NO_MIRROR {
                continue;
            }
            let k = m[e] as usize;
            let j = l.index[e] as usize;
            assert!(l.offsets[j] <= k && k < l.offsets[j + 1], "in row B");
            assert_eq!(l.index[k] as usize, i);
            assert_eq!(m[k] as usize, e);
            listed += 1;
        }
    }
    listed
}

/// The number of updates a list must have lasted for the next build to fill its mirror
/// ([`NeighbourList::fill_mirror`]).
pub const MIRROR_MIN_AGE: usize = 4;

/// A neighbour list with an optional Verlet skin: the list is built with reach r + skin and
/// rebuilt only when some particle has moved, or grown its reach, by more than half the
/// skin since the last build (docs/method.md §2.4).
pub struct VerletList<T: Real, const D: usize> {
    search: Box<dyn NeighbourSearch<T, D>>,
    /// The list (pairs within ½(r_A + r_B) + skin at the last build).
    pub list: NeighbourList,
    skin: T,
    x_built: Vec<Vector<T, D>>,
    reach_built: Vec<T>,
    reach_skin: Vec<T>,
    scratch: TransposeBuffers,
    active: Vec<bool>,
    /// Number of builds so far.
    pub builds: usize,
    /// Updates since the last build (the age of the list).
    since_build: usize,
    /// Members entered in the search structure at the last build (see [`Self::update`]).
    pub active_members: usize,
}

impl<T: Real, const D: usize> VerletList<T, D> {
    /// Bytes held by the list and its build state (the search structure's cells not
    /// counted).
    pub fn heap_bytes(&self) -> usize {
        use crate::sim::vec_bytes;
        let t = &self.scratch;
        self.list.heap_bytes()
            + vec_bytes(&self.x_built)
            + vec_bytes(&self.reach_built)
            + vec_bytes(&self.reach_skin)
            + vec_bytes(&self.active)
            + vec_bytes(&t.counts)
            + vec_bytes(&t.offsets)
            + vec_bytes(&t.index)
    }

    /// A list using `search` with Verlet skin `skin` (0 rebuilds every step).
    pub fn new(search: Box<dyn NeighbourSearch<T, D>>, skin: T) -> Self {
        Self {
            search,
            list: NeighbourList::default(),
            skin,
            x_built: Vec::new(),
            reach_built: Vec::new(),
            reach_skin: Vec::new(),
            scratch: TransposeBuffers::default(),
            active: Vec::new(),
            builds: 0,
            since_build: 0,
            active_members: 0,
        }
    }

    /// Name of the search structure.
    pub fn method(&self) -> &'static str {
        self.search.name()
    }

    /// Brings the list up to date for positions `x` and reaches `reach`; returns `true` when
    /// it was rebuilt.
    ///
    /// Only pairs with at least one query particle are wanted, so at a build the non-query
    /// members whose half-reach box [x ± r/2] (r with the skin) misses the bounding box of the
    /// query particles' half-reach boxes cannot be in any pair and are left out of the search
    /// structure (in a blast case: the soil far from the charge). The list is the same; the
    /// rebuild test still watches every member.
    pub fn update(
        &mut self,
        x: &[Vector<T, D>],
        reach: &[T],
        query: &[bool],
        member: &[bool],
    ) -> bool {
        let n = x.len();
        let need = if self.x_built.len() != n || self.skin <= T::zero() {
            true
        } else {
            let half = self.skin.to_f64() * 0.5;
            let xb = &self.x_built;
            let rb = &self.reach_built;
            let worst = crate::exec::max_ordered(n, |i| {
                if !member[i] {
                    return 0.0;
                }
                let d = (x[i] - xb[i]).norm().to_f64();
                let g = (reach[i] - rb[i]).to_f64().max(0.0);
                d + 0.5 * g
            });
            !(worst < half)
        };
        if need {
            self.x_built.clear();
            self.x_built.extend_from_slice(x);
            self.reach_built.clear();
            self.reach_built.extend_from_slice(reach);
            self.reach_skin.clear();
            // reach + skin lists the pairs within ½(r_A + r_B) + skin; until the next build
            // each member moves (plus half its reach growth) less than skin/2, so a pair
            // can close by less than the skin and none is missed
            let skin = self.skin;
            self.reach_skin.extend(reach.iter().map(|&r| r + skin));
            // bounding box of the query particles' half-reach boxes (min/max: exact, any order)
            let rs = &self.reach_skin;
            let mut lo = [f64::INFINITY; D];
            let mut hi = [f64::NEG_INFINITY; D];
            let mut hmax = 0.0f64;
            for i in 0..n {
                if query[i] && member[i] {
                    let h = 0.5 * rs[i].to_f64();
                    hmax = hmax.max(h);
                    for k in 0..D {
                        let v = x[i][k].to_f64();
                        lo[k] = lo[k].min(v - h);
                        hi[k] = hi[k].max(v + h);
                    }
                }
            }
            // a margin for the pair test's round-off in T (f32)
            let margin = 1e-4 * hmax;
            for k in 0..D {
                lo[k] -= margin;
                hi[k] += margin;
            }
            self.active.clear();
            self.active.resize(n, false);
            crate::exec::for_each_mut(&mut self.active, |i, a| {
                *a = member[i]
                    && (query[i] || {
                        let h = 0.5 * rs[i].to_f64();
                        (0..D).all(|k| {
                            let v = x[i][k].to_f64();
                            // ≤ / ≥ keep touching boxes: the pair test itself is strict
                            v - h <= hi[k] && v + h >= lo[k]
                        })
                    });
            });
            self.active_members = self.active.iter().filter(|&&a| a).count();
            self.search
                .build(x, &self.reach_skin, query, &self.active, &mut self.list);
            complete_transpose(query, &mut self.list, &mut self.scratch);
            // the mirror pays for itself when the list is used for a few steps (its fill
            // costs about what two steps of the pair-once kernel factors save), so a list
            // rebuilt within MIRROR_MIN_AGE updates of the last build goes without one (the
            // rates are bitwise the same either way)
            if self.builds == 0 || self.since_build >= MIRROR_MIN_AGE {
                self.list.fill_mirror();
            } else {
                self.list.clear_mirror();
            }
            self.builds += 1;
            self.since_build = 0;
        }
        self.since_build += 1;
        need
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute<const D: usize>(x: &[Vector<f64, D>], r: &[f64], query: &[bool]) -> Vec<Vec<u32>> {
        let n = x.len();
        (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| {
                        j != i
                            && (query[i] || query[j])
                            && (x[i] - x[j]).norm() < 0.5 * (r[i] + r[j])
                    })
                    .map(|j| j as u32)
                    .collect()
            })
            .collect()
    }

    fn cloud<const D: usize>(n: usize) -> (Vec<Vector<f64, D>>, Vec<f64>, Vec<bool>) {
        // deterministic pseudo-random points (LCG)
        let mut s: u64 = 12345;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let x: Vec<_> = (0..n)
            .map(|_| Vector::<f64, D>::from_fn(|_, _| rnd()))
            .collect();
        let r: Vec<_> = (0..n).map(|_| 0.05 + 0.15 * rnd()).collect();
        let q: Vec<_> = (0..n).map(|i| i % 3 != 0).collect();
        (x, r, q)
    }

    fn check<const D: usize>(m: SearchMethod) {
        let (x, r, q) = cloud::<D>(700);
        let member = vec![true; x.len()];
        let mut v = VerletList::new(make_search::<f64, D>(m), 0.0);
        v.update(&x, &r, &q, &member);
        let b = brute(&x, &r, &q);
        for (i, row) in b.iter().enumerate() {
            assert_eq!(v.list.row(i), &row[..], "row {i} differs ({m:?}, D = {D})");
        }
    }

    #[test]
    fn grid_and_rtree_match_brute_force_in_1d_2d_3d() {
        for m in [SearchMethod::Grid, SearchMethod::Rtree] {
            check::<1>(m);
            check::<2>(m);
            check::<3>(m);
        }
    }

    #[test]
    fn far_members_are_pruned_without_changing_the_list() {
        // query particles in one corner of the cloud: most members cannot pair with them
        for m in [SearchMethod::Grid, SearchMethod::Rtree] {
            let (x, r, _) = cloud::<3>(900);
            let q: Vec<bool> = x.iter().map(|p| p[0] < 0.2 && p[1] < 0.3).collect();
            let member = vec![true; x.len()];
            let mut v = VerletList::new(make_search::<f64, 3>(m), 0.0);
            v.update(&x, &r, &q, &member);
            assert!(v.active_members < x.len() / 2, "{}", v.active_members);
            let b = brute(&x, &r, &q);
            for (i, row) in b.iter().enumerate() {
                assert_eq!(v.list.row(i), &row[..], "row {i} differs ({m:?})");
            }
        }
    }

    #[test]
    fn verlet_skin_keeps_every_pair_until_rebuild() {
        let (mut x, r, q) = cloud::<3>(500);
        let member = vec![true; x.len()];
        let mut v = VerletList::new(make_search::<f64, 3>(SearchMethod::Grid), 0.02);
        v.update(&x, &r, &q, &member);
        let mut rebuilds = 0;
        for step in 0..40 {
            for (i, p) in x.iter_mut().enumerate() {
                p[0] += 0.001 * ((i + step) % 5) as f64;
            }
            if v.update(&x, &r, &q, &member) {
                rebuilds += 1;
            }
            let b = brute(&x, &r, &q);
            for (i, row) in b.iter().enumerate() {
                for j in row {
                    assert!(
                        v.list.row(i).contains(j),
                        "pair {i}-{j} lost at step {step}"
                    );
                }
            }
        }
        assert!(rebuilds > 0 && rebuilds < 40, "rebuilds = {rebuilds}");
    }

    /// The mirror of a built list is consistent (the entry (B, A) in row B, whose mirror is
    /// the entry (A, B)); the first build fills it, a rebuild within MIRROR_MIN_AGE updates
    /// of the last one leaves it empty, a rebuild after a longer-lived list fills it again.
    #[test]
    fn verlet_builds_fill_a_consistent_mirror_when_the_list_lasts() {
        let (mut x, r, q) = cloud::<3>(400);
        let member = vec![true; x.len()];
        let consistent = |l: &NeighbourList| {
            // the criterion is symmetric: every entry has its mirror
            assert_eq!(assert_mirror_consistent(l), l.len());
        };
        // no skin: a build at every update
        let mut v = VerletList::new(make_search::<f64, 3>(SearchMethod::Grid), 0.0);
        assert!(v.update(&x, &r, &q, &member));
        consistent(&v.list);
        assert!(v.update(&x, &r, &q, &member));
        assert!(v.list.mirror().is_none(), "rebuilt after one update");
        // a skin: the list lasts, the next build fills the mirror
        let mut v = VerletList::new(make_search::<f64, 3>(SearchMethod::Grid), 0.02);
        assert!(v.update(&x, &r, &q, &member));
        for _ in 0..MIRROR_MIN_AGE {
            assert!(!v.update(&x, &r, &q, &member));
        }
        for p in x.iter_mut() {
            p[0] += 0.02;
        }
        assert!(v.update(&x, &r, &q, &member));
        consistent(&v.list);
    }
}
