//! The fixed-horizon search in the reference configuration, for the PD families
//! (docs/method.md §2.3; the paper's §2.1 and "Linklist").
//!
//! The rows are the members B ≠ A of each member A with X_B ≠ X_A and
//! |X_B − X_A| ≤ ½(δ_A + δ_B)(1 + [`HORIZON_TOLERANCE`]), sorted by index, as one
//! [`NeighbourList`]. The candidates come from the crate's one cell grid ([`Cells`], blocks
//! of cells and their [`stencil`]) or from an rstar R-tree over cells (the one point adapter
//! [`TreePoint`]); either way every member is tested against its candidates by the same
//! exact test on the same `f64` squared distance, so the rows do not depend on the search,
//! the binning or the thread count.

use super::cells::{axis_cells, stencil, Cells};
pub(crate) use super::distance::dist2;
use super::distance::{distance_test_best, sort_distinct, SortScratch};
use super::rtree::TreePoint;
use super::{split_rows, NeighbourList};
use crate::exec::{for_each_mut, for_each_task_mut};
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::RTree;

/// Relative tolerance on the horizon test |ξ| ≤ δ_AB (absorbs lattice round-off, so that a
/// lattice point at exactly δ is either in or out independently of the coordinates' rounding).
pub const HORIZON_TOLERANCE: f64 = 1e-9;

/// How the horizon search ([`horizon_rows`], hence the family build) finds the candidate
/// neighbours of each member (the bonds do not depend on it).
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

/// The exact bond test of a candidate `b` of `a` at squared distance `d2` (as [`dist2`]
/// sums it): not coincident, and within the pair horizon ½(δ_A + δ_B)(1 + tolerance).
#[inline(always)]
pub(crate) fn in_horizon(d2: f64, ha: f64, hb: f64) -> bool {
    let rab = 0.5 * (ha + hb) * (1.0 + HORIZON_TOLERANCE);
    d2 > 0.0 && d2 <= rab * rab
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
    grid: &Cells<D>,
    pts: &[[f64; D]],
    h: &[f64],
    hmax: f64,
) -> (Vec<GroupOut>, Vec<(u32, u32, u32)>) {
    let n = pts.len();
    let ng: [usize; D] = std::array::from_fn(|k| grid.dims[k].div_ceil(GROUP));
    let ngroups: usize = ng.iter().product();
    let mut out: Vec<GroupOut> = (0..ngroups).map(|_| GroupOut::default()).collect();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); ngroups];
    let stencil = stencil::<D>(grid_reach_cells(hmax), GROUP);
    let row = |o: &[i64; D], x0: i64, x1: i64| grid.row(o, x0, x1);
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
            for (so, e) in &stencil {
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
                GeomWithData::new(
                    Rectangle::from_corners(TreePoint::of_array(blo), TreePoint::of_array(bhi)),
                    c as u32,
                )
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
            TreePoint::of_array::<D>(&std::array::from_fn(|k| blo[k] - rq)),
            TreePoint::of_array::<D>(&std::array::from_fn(|k| bhi[k] + rq)),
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
    let avx2 = crate::simd::has_avx2();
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

/// Output of one cell of the neighbour search: per-member counts and their concatenated rows.
#[derive(Default)]
struct GroupOut {
    counts: Vec<u32>,
    flat: Vec<u32>,
}

/// The reach of the grid search in cell sides: δ_max (1 + tolerance) (1 + 10⁻⁶) over the
/// cell side δ_max (1 + tolerance) / [`GRID_REACH`] (the stencil holds every cell within it).
fn grid_reach_cells(hmax: f64) -> f64 {
    let reach = hmax * (1.0 + HORIZON_TOLERANCE);
    reach * (1.0 + 1e-6) / (reach / GRID_REACH)
}

/// The grid of the search: the members in cells of side δ_max (1 + tolerance) /
/// [`GRID_REACH`] over their bounding box, or `None` when it would have more than
/// `per_member` cells per member (at least 4,096 cells are always allowed) or 2³² cells.
pub(crate) fn horizon_cells<const D: usize>(
    pts: &[[f64; D]],
    member: &[bool],
    members: &[u32],
    hmax: f64,
    per_member: usize,
) -> Option<Cells<D>> {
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
    let mut dims = [1usize; D];
    for k in 0..D {
        let c = axis_cells(lo[k], hi[k], side);
        if !c.is_finite() {
            return None;
        }
        total *= c;
        dims[k] = c as usize;
    }
    let limit = (per_member as f64 * members.len() as f64).max(4096.0);
    if total > limit || total >= u32::MAX as f64 {
        return None;
    }
    let mut cells = Cells::default();
    cells.rebuild(lo, side, dims, pts.len(), |i| member[i], |i| pts[i]);
    Some(cells)
}

/// The rows of the members (every other particle's row is empty) found with `search`, and
/// the name of the search used (`"grid"`, `"R-tree"`, or `"none"` when no member has a
/// positive finite horizon). `pts` are the reference positions and `h` the horizons, in
/// `f64`; each row is sorted by index.
///
/// The search gives each group of members (a block of cells, or an R-tree cell) its rows;
/// the rows are copied out in parallel after a prefix sum of the counts.
pub fn horizon_rows<const D: usize>(
    pts: &[[f64; D]],
    h: &[f64],
    member: &[bool],
    search: FamilySearch,
) -> (NeighbourList, &'static str) {
    let n = pts.len();
    assert_eq!(h.len(), n, "horizon: one entry per particle");
    assert_eq!(member.len(), n, "member: one entry per particle");
    assert!(n < u32::MAX as usize, "too many particles for u32 indices");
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
            FamilySearch::Grid => horizon_cells(pts, member, &members, hmax, usize::MAX),
            FamilySearch::Auto => horizon_cells(pts, member, &members, hmax, GRID_CELLS_PER_MEMBER),
        };
        (groups_out, src) = match grid {
            Some(grid) => {
                used = "grid";
                search_grid(&grid, pts, h, hmax)
            }
            None => {
                used = "R-tree";
                search_rtree(pts, h, &members, hmax)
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
    // the rows: a parallel copy out of the groups' lists
    let mut index = vec![0u32; nb];
    {
        let mut rows = split_rows(&mut index, &offsets);
        let (groups_out, src) = (&groups_out, &src);
        for_each_mut(&mut rows, |a, row| {
            let (g, st, c) = src[a];
            if c > 0 {
                row.copy_from_slice(&groups_out[g as usize].flat[st as usize..(st + c) as usize]);
            }
        });
    }
    (NeighbourList::new(offsets, index), used)
}
