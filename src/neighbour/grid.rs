//! Uniform cell grid for particles of *different* reaches.
//!
//! Each member particle is entered once, in the cell of its position, and its position and
//! reach are copied in cell order (SoA), so a query scans contiguous memory. The cell side
//! is half the median reach (grown so the grid has at most ~4 cells per member). The cells
//! along the last axis are contiguous, so a query walks *columns*: for each column of the
//! leading axes within the query radius L it scans the one run of cells, along the last
//! axis, that meets the ball of radius L, L = (r_i + R)/2 with R the largest reach of the
//! grid members (a pair needs |x_i − x_j| < (r_i + r_j)/2 ≤ L). Members with a reach above
//! twice the median (a few front particles of a gas expanding into vacuum) are kept out of
//! the grid, so they do not widen every query; every query tests them directly. The pair test
//! is the exact one of the module docs, in `T`. Buffers are reused between builds.

use super::{NeighbourList, NeighbourSearch};
use crate::linalg::Vector;
use crate::real::Real;

/// Cell-grid search.
pub struct CellGrid<T: Real, const D: usize> {
    cell_start: Vec<usize>,
    cursor: Vec<usize>,
    reaches: Vec<f64>,
    cell_of: Vec<usize>,
    /// Positions, reaches and particle indices of the grid members in cell order.
    sx: Vec<Vector<T, D>>,
    sr: Vec<T>,
    sid: Vec<u32>,
    /// Members with a reach above [`BIG`] × the median, ascending.
    big: Vec<u32>,
    rows: Vec<Vec<u32>>,
}

impl<T: Real, const D: usize> Default for CellGrid<T, D> {
    fn default() -> Self {
        Self {
            cell_start: Vec::new(),
            cursor: Vec::new(),
            reaches: Vec::new(),
            cell_of: Vec::new(),
            sx: Vec::new(),
            sr: Vec::new(),
            sid: Vec::new(),
            big: Vec::new(),
            rows: Vec::new(),
        }
    }
}

/// A member whose reach exceeds this multiple of the median reach is tested directly by
/// every query instead of being entered in the grid.
const BIG: f64 = 2.0;

/// Cell side as a fraction of the median reach.
const CELL: f64 = 0.5;

/// Relative safety margin of the f64 cell bounds against the pair test's round-off in `T`.
const MARGIN: f64 = 1e-5;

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
    /// Flat index of the cell holding a point (the last axis varies fastest).
    #[inline]
    fn flat(&self, p: &[f64; D]) -> usize {
        let mut flat = 0;
        for k in 0..D {
            flat = flat * self.dims[k] + self.coord(k, p[k]);
        }
        flat
    }
    /// Distance from `v` to the cell interval `c` on axis `k` (0 inside); the edge cells
    /// extend to infinity, as the coordinate map clamps into them.
    #[inline]
    fn gap(&self, k: usize, v: f64, c: usize) -> f64 {
        let a = self.lo[k] + c as f64 * self.cell;
        let b = a + self.cell;
        if v < a && c > 0 {
            a - v
        } else if v > b && c + 1 < self.dims[k] {
            v - b
        } else {
            0.0
        }
    }
    /// Calls `f(first flat cell, last flat cell)` for each run of cells along the last axis
    /// that meets the ball of radius `l` about `p`.
    #[inline]
    fn for_runs(&self, p: &[f64; D], l: f64, mut f: impl FnMut(usize, usize)) {
        let lead = D - 1;
        let mut c0 = [0usize; D];
        let mut c1 = [0usize; D];
        for k in 0..lead {
            c0[k] = self.coord(k, p[k] - l);
            c1[k] = self.coord(k, p[k] + l);
        }
        let l2 = l * l;
        let mut idx = c0;
        loop {
            let mut d2 = 0.0;
            let mut base = 0;
            for k in 0..lead {
                let g = self.gap(k, p[k], idx[k]);
                d2 += g * g;
                base = base * self.dims[k] + idx[k];
            }
            if d2 < l2 {
                let h = (l2 - d2).sqrt();
                let z0 = self.coord(lead, p[lead] - h);
                let z1 = self.coord(lead, p[lead] + h);
                let base = base * self.dims[lead];
                f(base + z0, base + z1);
            }
            // next column of the leading axes
            let mut k = lead;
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
}

/// The output index array, written row by row from the parallel copy.
struct IndexPtr(*mut u32);
// SAFETY: see the one use: each row writes only its own disjoint range.
unsafe impl Sync for IndexPtr {}
unsafe impl Send for IndexPtr {}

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
        for i in 0..n {
            if !member[i] {
                continue;
            }
            for k in 0..D {
                let v = x[i][k].to_f64();
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
            self.reaches.push(reach[i].to_f64());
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
        let rcap = BIG * median;
        let in_grid = |i: usize| member[i] && reach[i].to_f64() <= rcap;
        self.big.clear();
        let mut rmax = 0.0f64;
        for i in 0..n {
            if in_grid(i) {
                rmax = rmax.max(reach[i].to_f64());
            } else if member[i] {
                self.big.push(i as u32);
            }
        }
        let ngrid = nmem - self.big.len();
        let mut cell = (CELL * median).max(1e-300);
        let mut dims = [1usize; D];
        loop {
            let mut total = 1usize;
            for k in 0..D {
                dims[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).max(1);
                total = total.saturating_mul(dims[k]);
            }
            if total <= 4 * ngrid + 64 {
                break;
            }
            cell *= 1.5;
        }
        let g = Grid { lo, cell, dims };
        let ncell: usize = dims.iter().product();
        // counting sort of the grid members by cell, particles ascending inside each cell
        self.cell_of.clear();
        self.cell_of.resize(n, 0);
        crate::exec::for_each_mut(&mut self.cell_of, |i, c| {
            if in_grid(i) {
                *c = g.flat(&pos(i));
            }
        });
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for i in 0..n {
            if in_grid(i) {
                self.cell_start[self.cell_of[i] + 1] += 1;
            }
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.cell_start[..ncell]);
        self.sx.clear();
        self.sx.resize(ngrid, Vector::<T, D>::zeros());
        self.sr.clear();
        self.sr.resize(ngrid, T::zero());
        self.sid.clear();
        self.sid.resize(ngrid, 0);
        for i in 0..n {
            if in_grid(i) {
                let c = self.cell_of[i];
                let s = self.cursor[c];
                self.cursor[c] += 1;
                self.sx[s] = x[i];
                self.sr[s] = reach[i];
                self.sid[s] = i as u32;
            }
        }
        let cell_start = &self.cell_start;
        let (sx, sr, sid, big) = (&self.sx, &self.sr, &self.sid, &self.big);
        let g = &g;
        let half = T::lit(0.5);
        let visit = |i: usize, row: &mut Vec<u32>| {
            let p = pos(i);
            let xi = x[i];
            let ri = reach[i];
            let l = 0.5 * (ri.to_f64() + rmax) * (1.0 + MARGIN);
            g.for_runs(&p, l, |c0, c1| {
                let (s0, s1) = (cell_start[c0], cell_start[c1 + 1]);
                let (cx, cr, cid) = (&sx[s0..s1], &sr[s0..s1], &sid[s0..s1]);
                for ((xj, &rj), &j) in cx.iter().zip(cr).zip(cid) {
                    let lim = half * (ri + rj);
                    if (xj - xi).norm_squared() < lim * lim && j as usize != i {
                        row.push(j);
                    }
                }
            });
            for &j in big {
                let ju = j as usize;
                let lim = half * (ri + reach[ju]);
                if (x[ju] - xi).norm_squared() < lim * lim && ju != i {
                    row.push(j);
                }
            }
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
