//! Uniform cell grid for particles of *different* reaches.
//!
//! Each member particle j is entered in every cell its half-reach box [x_j ± r_j/2] overlaps
//! (the balls of radius r/2 of a neighbour pair overlap, see the module docs). A query scans
//! the cells of its own half-reach box and keeps a pair only in the one cell that holds the
//! lower corner of the intersection of the two boxes, so no pair is found twice. The cell
//! side is the median reach (bounded so the grid has at most ~4 cells per particle), so a
//! few particles with a very large h (a gas front expanding into vacuum) do not slow down
//! the queries of all the others. Buffers are reused between builds.

use super::{NeighbourList, NeighbourSearch};
use crate::linalg::Vector;
use crate::real::Real;

/// Cell-grid search.
#[derive(Default)]
pub struct CellGrid {
    cell_start: Vec<usize>,
    entries: Vec<u32>,
    cursor: Vec<usize>,
    reaches: Vec<f64>,
    lo_cell: Vec<[u32; 3]>,
    rows: Vec<Vec<u32>>,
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
    /// Cell coordinates of a point.
    #[inline]
    fn coords(&self, p: &[f64; D]) -> [u32; 3] {
        let mut c = [0u32; 3];
        for k in 0..D {
            c[k] = self.coord(k, p[k]) as u32;
        }
        c
    }
    /// Calls `f(flat cell)` for each cell overlapped by the box [a, b].
    #[inline]
    fn for_cells(&self, a: &[f64; D], b: &[f64; D], mut f: impl FnMut(usize)) {
        self.for_cells_idx(a, b, |c, _| f(c));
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
}

impl<T: Real, const D: usize> NeighbourSearch<T, D> for CellGrid {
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
        let half = |i: usize| 0.5 * reach[i].to_f64();
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        self.reaches.clear();
        for i in 0..n {
            if !member[i] {
                continue;
            }
            for k in 0..D {
                let v = x[i][k].to_f64();
                lo[k] = lo[k].min(v - half(i));
                hi[k] = hi[k].max(v + half(i));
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
        let mut cell = self.reaches[mid].max(1e-300);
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
        let bx = |i: usize| -> ([f64; D], [f64; D]) {
            let r = half(i);
            (
                std::array::from_fn(|k| x[i][k].to_f64() - r),
                std::array::from_fn(|k| x[i][k].to_f64() + r),
            )
        };
        // counting sort of (cell, particle) entries, particles ascending inside each cell
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for i in 0..n {
            if member[i] {
                let (a, b) = bx(i);
                g.for_cells(&a, &b, |c| self.cell_start[c + 1] += 1);
            }
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.cell_start[..ncell]);
        self.entries.clear();
        self.entries.resize(self.cell_start[ncell], 0);
        for i in 0..n {
            if member[i] {
                let (a, b) = bx(i);
                let cursor = &mut self.cursor;
                let entries = &mut self.entries;
                g.for_cells(&a, &b, |c| {
                    entries[cursor[c]] = i as u32;
                    cursor[c] += 1;
                });
            }
        }
        // cell coordinates of each member's lower box corner: the coordinate map is
        // monotone, so the cell of the lower corner of the intersection of two boxes is the
        // per-axis maximum of the two corners' cells (integer work in the queries)
        let mut lo_cell = std::mem::take(&mut self.lo_cell);
        lo_cell.clear();
        lo_cell.resize(n, [0; 3]);
        crate::exec::for_each_mut(&mut lo_cell, |i, c| {
            if member[i] {
                *c = g.coords(&bx(i).0);
            }
        });
        let cell_start = &self.cell_start;
        let entries = &self.entries;
        let g = &g;
        let lo_cell_ref = &lo_cell;
        let visit = |i: usize, f: &mut dyn FnMut(u32)| {
            let (a, b) = bx(i);
            let xi = x[i];
            let ri = reach[i];
            let ci = g.coords(&a);
            g.for_cells_idx(&a, &b, |c, idx| {
                for &j in &entries[cell_start[c]..cell_start[c + 1]] {
                    let ju = j as usize;
                    if ju == i {
                        continue;
                    }
                    // keep the pair only in the cell of the intersection's lower corner
                    let cj = &lo_cell_ref[ju];
                    if (0..D).any(|k| ci[k].max(cj[k]) as usize != idx[k]) {
                        continue;
                    }
                    let lim = T::lit(0.5) * (ri + reach[ju]);
                    if (x[ju] - xi).norm_squared() < lim * lim {
                        f(j);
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
                visit(i, &mut |j| row.push(j));
                row.sort_unstable();
            }
        });
        for i in 0..n {
            out.offsets[i + 1] = out.offsets[i] + bufs[i].len();
        }
        out.index.resize(out.offsets[n], 0);
        let offsets = &out.offsets;
        let mut rows: Vec<&mut [u32]> = Vec::with_capacity(n);
        let mut rest: &mut [u32] = &mut out.index;
        for i in 0..n {
            let (a, b) = rest.split_at_mut(offsets[i + 1] - offsets[i]);
            rows.push(a);
            rest = b;
        }
        let bufs_ref = &bufs;
        crate::exec::for_each_mut(&mut rows, |i, row| row.copy_from_slice(&bufs_ref[i]));
        drop(rows);
        self.rows = bufs;
        self.lo_cell = lo_cell;
    }
}
