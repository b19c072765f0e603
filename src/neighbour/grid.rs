//! Uniform cell grid for particles of *different* reaches.
//!
//! Each member particle is entered once, in the cell of its position, and its position and
//! reach are copied in cell order (SoA), so a query scans contiguous memory. The cell side
//! is half the median reach (grown so the grid has at most ~4 cells per member). The grid is
//! the crate's one cell grid ([`Cells`]), whose cells along axis 0 are contiguous, so a query
//! walks *rows*: for each row of cells along axis 0 within the query radius L it scans the
//! one run of cells that meets the ball of radius L ([`Cells::for_runs`]),
//! L = (r_i + R)/2 with R the largest reach of the
//! grid members (a pair needs |x_i − x_j| < (r_i + r_j)/2 ≤ L). Members with a reach above
//! twice the median (a few front particles of a gas expanding into vacuum) are kept out of
//! the grid, so they do not widen every query; every query tests them directly. The pair test
//! is the exact one of the module docs, in `T`. Buffers are reused between builds.

use super::cells::{axis_cells, Cells};
use super::{NeighbourList, NeighbourSearch};
use crate::linalg::Vector;
use crate::real::Real;

/// Cell-grid search.
pub struct CellGrid<T: Real, const D: usize> {
    /// The grid members in their cells.
    cells: Cells<D>,
    reaches: Vec<f64>,
    /// Positions and reaches of the grid members in cell order (their indices are
    /// `cells.ids`).
    sx: Vec<Vector<T, D>>,
    sr: Vec<T>,
    /// Members with a reach above [`BIG`] × the median, ascending.
    big: Vec<u32>,
    rows: Vec<Vec<u32>>,
}

impl<T: Real, const D: usize> Default for CellGrid<T, D> {
    fn default() -> Self {
        Self {
            cells: Cells::default(),
            reaches: Vec::new(),
            sx: Vec::new(),
            sr: Vec::new(),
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
                dims[k] = (axis_cells(lo[k], hi[k], cell) as usize).max(1);
                total = total.saturating_mul(dims[k]);
            }
            if total <= 4 * ngrid + 64 {
                break;
            }
            cell *= 1.5;
        }
        // the grid members by cell, particles ascending inside each cell
        self.cells.rebuild(lo, cell, dims, n, in_grid, pos);
        let cells = &self.cells;
        self.sx.clear();
        self.sx.extend(cells.ids.iter().map(|&i| x[i as usize]));
        self.sr.clear();
        self.sr.extend(cells.ids.iter().map(|&i| reach[i as usize]));
        let (sx, sr, sid, big) = (&self.sx, &self.sr, &cells.ids, &self.big);
        let half = T::lit(0.5);
        let visit = |i: usize, row: &mut Vec<u32>| {
            let p = pos(i);
            let xi = x[i];
            let ri = reach[i];
            let l = 0.5 * (ri.to_f64() + rmax) * (1.0 + MARGIN);
            cells.for_runs(&p, l, |r| {
                let (cx, cr, cid) = (&sx[r.clone()], &sr[r.clone()], &sid[r]);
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
