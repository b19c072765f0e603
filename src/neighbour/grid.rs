//! Uniform cell grid for particles of *different* reaches.
//!
//! Each member particle is entered once, in the cell of its position, and its position and
//! reach are copied in cell order, so a query scans contiguous memory. The cell side is the
//! median reach (grown so the grid has at most ~4 cells per member). A query i looks in the
//! cells that meet the box x_i ± (r_i + R)/2, R the largest reach (a pair needs
//! |x_i − x_j| < (r_i + r_j)/2 ≤ (r_i + R)/2), and skips a cell whose nearest point is beyond
//! (r_i + R_cell)/2, R_cell the largest reach in that cell; so a few particles with a very
//! large h (a gas front expanding into vacuum) slow down only the cells they sit in.
//! The pair test is the exact one of the module docs, in `T`. Buffers are reused between
//! builds.

use super::{NeighbourList, NeighbourSearch};
use crate::linalg::Vector;
use crate::real::Real;

/// Cell-grid search.
pub struct CellGrid<T: Real, const D: usize> {
    cell_start: Vec<usize>,
    cursor: Vec<usize>,
    reaches: Vec<f64>,
    cell_of: Vec<usize>,
    cell_rmax: Vec<f64>,
    /// Positions, reaches and particle indices in cell order.
    sx: Vec<Vector<T, D>>,
    sr: Vec<T>,
    sid: Vec<u32>,
    rows: Vec<Vec<u32>>,
}

impl<T: Real, const D: usize> Default for CellGrid<T, D> {
    fn default() -> Self {
        Self {
            cell_start: Vec::new(),
            cursor: Vec::new(),
            reaches: Vec::new(),
            cell_of: Vec::new(),
            cell_rmax: Vec::new(),
            sx: Vec::new(),
            sr: Vec::new(),
            sid: Vec::new(),
            rows: Vec::new(),
        }
    }
}

struct Grid<const D: usize> {
    lo: [f64; D],
    cell: f64,
    dims: [usize; D],
}

impl<const D: usize> Grid<D> {
    #[inline]
    fn coord(&self, k: usize, v: f64) -> usize {
        let f = ((v - self.lo[k]) / self.cell).floor();
        (f.max(0.0) as usize).min(self.dims[k] - 1)
    }
    /// Flat index of the cell holding a point.
    #[inline]
    fn flat(&self, p: &[f64; D]) -> usize {
        let mut flat = 0;
        for k in 0..D {
            flat = flat * self.dims[k] + self.coord(k, p[k]);
        }
        flat
    }
    /// Calls `f(flat cell, cell coordinates)` for each cell overlapped by the box [a, b].
    #[inline]
    fn for_cells_idx(&self, a: &[f64; D], b: &[f64; D], mut f: impl FnMut(usize, &[usize; D])) {
        let mut c0 = [0usize; D];
        let mut c1 = [0usize; D];
        for k in 0..D {
            c0[k] = self.coord(k, a[k]);
            c1[k] = self.coord(k, b[k]);
        }
        let mut idx = c0;
        loop {
            let mut flat = 0;
            for k in 0..D {
                flat = flat * self.dims[k] + idx[k];
            }
            f(flat, &idx);
            let mut k = D;
            loop {
                if k == 0 {
                    return;
                }
                k -= 1;
                if idx[k] < c1[k] {
                    idx[k] += 1;
                    break;
                }
                idx[k] = c0[k];
            }
        }
    }
    /// Squared distance from `p` to the cell with coordinates `idx` (0 inside it); the edge
    /// cells extend to infinity, as the coordinate map clamps into them.
    #[inline]
    fn dist2(&self, p: &[f64; D], idx: &[usize; D]) -> f64 {
        let mut d2 = 0.0;
        for k in 0..D {
            let a = self.lo[k] + idx[k] as f64 * self.cell;
            let b = a + self.cell;
            let d = if p[k] < a && idx[k] > 0 {
                a - p[k]
            } else if p[k] > b && idx[k] + 1 < self.dims[k] {
                p[k] - b
            } else {
                0.0
            };
            d2 += d * d;
        }
        d2
    }
}

/// The output index array, written row by row from the parallel copy.
struct IndexPtr(*mut u32);
// SAFETY: see the one use: each row writes only its own disjoint range.
unsafe impl Sync for IndexPtr {}
unsafe impl Send for IndexPtr {}

/// Relative safety margin of the f64 cell bounds against the pair test's round-off in `T`.
const MARGIN: f64 = 1e-5;

impl<T: Real, const D: usize> NeighbourSearch<T, D> for CellGrid<T, D> {
    fn name(&self) -> &'static str {
        "grid"
    }

    fn build(
        &mut self,
        x: &[Vector<T, D>],
        reach: &[T],
        query: &[bool],
        member: &[bool],
        out: &mut NeighbourList,
    ) {
        let n = x.len();
        out.offsets.clear();
        out.offsets.resize(n + 1, 0);
        out.index.clear();
        let pos = |i: usize| -> [f64; D] { std::array::from_fn(|k| x[i][k].to_f64()) };
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        self.reaches.clear();
        let mut rmax = 0.0f64;
        for i in 0..n {
            if !member[i] {
                continue;
            }
            for k in 0..D {
                let v = x[i][k].to_f64();
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
            let r = reach[i].to_f64();
            rmax = rmax.max(r);
            self.reaches.push(r);
        }
        let nmem = self.reaches.len();
        if nmem == 0 {
            return;
        }
        let mid = nmem / 2;
        self.reaches.select_nth_unstable_by(mid, |a, b| {
            a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal)
        });
        let median = self.reaches[mid];
        let mut cell = median.max(1e-300);
        let mut dims = [1usize; D];
        loop {
            let mut total = 1usize;
            for k in 0..D {
                dims[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).max(1);
                total = total.saturating_mul(dims[k]);
            }
            if total <= 4 * nmem + 64 {
                break;
            }
            cell *= 1.5;
        }
        let g = Grid { lo, cell, dims };
        let ncell: usize = dims.iter().product();
        // counting sort of the members by cell, particles ascending inside each cell
        self.cell_of.clear();
        self.cell_of.resize(n, 0);
        let cell_of = &mut self.cell_of;
        crate::exec::for_each_mut(cell_of, |i, c| {
            if member[i] {
                *c = g.flat(&pos(i));
            }
        });
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        self.cell_rmax.clear();
        self.cell_rmax.resize(ncell, 0.0);
        for i in 0..n {
            if member[i] {
                let c = self.cell_of[i];
                self.cell_start[c + 1] += 1;
                let r = reach[i].to_f64();
                if r > self.cell_rmax[c] {
                    self.cell_rmax[c] = r;
                }
            }
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.cell_start[..ncell]);
        self.sx.clear();
        self.sx.resize(nmem, Vector::<T, D>::zeros());
        self.sr.clear();
        self.sr.resize(nmem, T::zero());
        self.sid.clear();
        self.sid.resize(nmem, 0);
        for i in 0..n {
            if member[i] {
                let c = self.cell_of[i];
                let s = self.cursor[c];
                self.cursor[c] += 1;
                self.sx[s] = x[i];
                self.sr[s] = reach[i];
                self.sid[s] = i as u32;
            }
        }
        let (cell_start, cell_rmax) = (&self.cell_start, &self.cell_rmax);
        let (sx, sr, sid) = (&self.sx, &self.sr, &self.sid);
        let g = &g;
        let half = T::lit(0.5);
        let visit = |i: usize, row: &mut Vec<u32>| {
            let p = pos(i);
            let xi = x[i];
            let ri = reach[i];
            let rif = ri.to_f64();
            let w = 0.5 * (rif + rmax) * (1.0 + MARGIN);
            let a: [f64; D] = std::array::from_fn(|k| p[k] - w);
            let b: [f64; D] = std::array::from_fn(|k| p[k] + w);
            g.for_cells_idx(&a, &b, |c, idx| {
                let (s0, s1) = (cell_start[c], cell_start[c + 1]);
                if s0 == s1 {
                    return;
                }
                let lim_c = 0.5 * (rif + cell_rmax[c]) * (1.0 + MARGIN);
                if g.dist2(&p, idx) >= lim_c * lim_c {
                    return;
                }
                let (cx, cr, cid) = (&sx[s0..s1], &sr[s0..s1], &sid[s0..s1]);
                for ((xj, &rj), &j) in cx.iter().zip(cr).zip(cid) {
                    let lim = half * (ri + rj);
                    if (xj - xi).norm_squared() < lim * lim && j as usize != i {
                        row.push(j);
                    }
                }
            });
        };
        // one visit per query into its own reusable row buffer, then a prefix sum and copy
        let mut bufs = std::mem::take(&mut self.rows);
        bufs.resize_with(n, Vec::new);
        crate::exec::for_each_mut(&mut bufs, |i, row| {
            row.clear();
            if query[i] && member[i] {
                visit(i, row);
                row.sort_unstable();
            }
        });
        for i in 0..n {
            out.offsets[i + 1] = out.offsets[i] + bufs[i].len();
        }
        out.index.resize(out.offsets[n], 0);
        let offsets = &out.offsets;
        let dst = IndexPtr(out.index.as_mut_ptr());
        let dst = &dst;
        crate::exec::for_each_mut(&mut bufs, |i, row| {
            debug_assert_eq!(offsets[i + 1] - offsets[i], row.len());
            // SAFETY: row i goes to its own range offsets[i]..offsets[i + 1] of out.index
            // (length offsets[n]); the ranges of different rows are disjoint.
            unsafe {
                std::ptr::copy_nonoverlapping(row.as_ptr(), dst.0.add(offsets[i]), row.len());
            }
        });
        self.rows = bufs;
    }
}
