//! The one uniform cell grid of the crate, shared by the SPH support search ([`super::CellGrid`])
//! and the PD horizon search ([`super::horizon`]).
//!
//! The particles entered are sorted by cell (a stable counting sort, so by index within a
//! cell) with axis 0 varying fastest, so that a row of cells along axis 0 is one contiguous
//! range of the sorted particles. Two ways to enumerate the cells near a place:
//! [`Cells::for_runs`] gives, for a point and a radius, the rows of cells that meet the ball;
//! [`stencil`] gives, for a block of cells and a reach, the rows of cells within reach of
//! the block. The cells only choose the candidates: every search applies its own exact pair
//! test and sorts its rows by index, so the results do not depend on the binning. The buffers
//! are reused between builds (no allocation once the sizes have settled).

use std::ops::Range;

/// A dense grid of cells and the particles entered in it, sorted by cell.
#[derive(Clone, Debug)]
pub struct Cells<const D: usize> {
    /// Lower corner of cell 0 (the entered particles' lower bound).
    pub lo: [f64; D],
    /// Cell side.
    pub side: f64,
    /// Cells per axis.
    pub dims: [usize; D],
    /// Linear-index stride of each axis (axis 0 fastest).
    pub stride: [usize; D],
    /// Per cell `c`, its particles are `ids[start[c]..start[c + 1]]`.
    pub start: Vec<u32>,
    /// The entered particles' indices in cell order (by index within a cell).
    pub ids: Vec<u32>,
    /// Scratch: each particle's cell (or `u32::MAX` when not entered).
    cell_of: Vec<u32>,
}

/// The number of cells of side `side` along an axis spanning `lo..=hi`:
/// ⌊(hi − lo) / side⌋ + 1 (not finite for a zero or non-finite side).
#[inline]
pub fn axis_cells(lo: f64, hi: f64, side: f64) -> f64 {
    ((hi - lo) / side).floor() + 1.0
}

impl<const D: usize> Default for Cells<D> {
    fn default() -> Self {
        Cells {
            lo: [0.0; D],
            side: 1.0,
            dims: [1; D],
            stride: [1; D],
            start: vec![0; 2],
            ids: Vec::new(),
            cell_of: Vec::new(),
        }
    }
}

impl<const D: usize> Cells<D> {
    /// Rebuilds the grid with corner `lo`, cell side `side` and `dims` cells per axis (each at
    /// least 1; fewer than 2³² cells in all), entering the particles `i < n` with
    /// `enter(i)`, at position `pos(i)` (points outside the grid go to its edge cells).
    pub fn rebuild(
        &mut self,
        lo: [f64; D],
        side: f64,
        dims: [usize; D],
        n: usize,
        enter: impl Fn(usize) -> bool + Sync,
        pos: impl Fn(usize) -> [f64; D] + Sync,
    ) {
        assert!(dims.iter().all(|&d| d >= 1), "at least one cell per axis");
        self.lo = lo;
        self.side = side;
        self.dims = dims;
        let mut stride = [1usize; D];
        for k in 1..D {
            stride[k] = stride[k - 1] * dims[k - 1];
        }
        self.stride = stride;
        let ncell: usize = dims.iter().product();
        assert!(ncell < u32::MAX as usize, "too many cells");
        // counting sort by cell (stable: by index within a cell)
        self.cell_of.clear();
        self.cell_of.resize(n, u32::MAX);
        {
            let mut cell_of = std::mem::take(&mut self.cell_of);
            let this = &*self;
            let (enter, pos) = (&enter, &pos);
            crate::exec::for_each_mut(&mut cell_of, |i, c| {
                if enter(i) {
                    *c = this.cell_index(&this.cell(&pos(i))) as u32;
                }
            });
            self.cell_of = cell_of;
        }
        self.start.clear();
        self.start.resize(ncell + 1, 0);
        for &c in &self.cell_of {
            if c != u32::MAX {
                self.start[c as usize + 1] += 1;
            }
        }
        for c in 0..ncell {
            self.start[c + 1] += self.start[c];
        }
        let total = self.start[ncell] as usize;
        self.ids.clear();
        self.ids.resize(total, 0);
        // the fill cursors live in `start` shifted by one cell: after the fill, start[c + 1]
        // has advanced to the end of cell c, i.e. the start of cell c + 1 again
        for (i, &c) in self.cell_of.iter().enumerate() {
            if c != u32::MAX {
                let s = &mut self.start[c as usize];
                self.ids[*s as usize] = i as u32;
                *s += 1;
            }
        }
        // start[c] is now the end of cell c: shift back
        for c in (1..=ncell).rev() {
            self.start[c] = self.start[c - 1];
        }
        self.start[0] = 0;
    }

    /// The cell coordinate of `v` on axis `k` (clamped into the grid).
    #[inline(always)]
    pub fn coord(&self, k: usize, v: f64) -> usize {
        let c = ((v - self.lo[k]) / self.side).max(0.0) as usize;
        c.min(self.dims[k] - 1)
    }

    /// The cell coordinates of point `p` (clamped into the grid).
    #[inline(always)]
    pub fn cell(&self, p: &[f64; D]) -> [usize; D] {
        std::array::from_fn(|k| self.coord(k, p[k]))
    }

    /// The linear index of cell `c`.
    #[inline(always)]
    pub fn cell_index(&self, c: &[usize; D]) -> usize {
        (0..D).map(|k| c[k] * self.stride[k]).sum()
    }

    /// The ranks (in [`Self::ids`]) of the particles of the cells `x0..=x1` along axis 0 at
    /// the outer cell coordinates `o` (entry 0 unused), clipped to the grid; `None` when the
    /// row is outside the grid or empty of cells.
    #[inline(always)]
    pub fn row(&self, o: &[i64; D], x0: i64, x1: i64) -> Option<Range<usize>> {
        let mut base = 0usize;
        for k in 1..D {
            if o[k] < 0 || o[k] >= self.dims[k] as i64 {
                return None;
            }
            base += o[k] as usize * self.stride[k];
        }
        let x0 = x0.max(0) as usize;
        let x1 = x1.min(self.dims[0] as i64 - 1);
        if x1 < x0 as i64 {
            return None;
        }
        let x1 = x1 as usize;
        Some(self.start[base + x0] as usize..self.start[base + x1 + 1] as usize)
    }

    /// Distance from `v` to the cell interval `c` on axis `k` (0 inside); the edge cells
    /// extend to infinity, as [`Self::coord`] clamps into them.
    #[inline]
    fn gap(&self, k: usize, v: f64, c: usize) -> f64 {
        let a = self.lo[k] + c as f64 * self.side;
        let b = a + self.side;
        if v < a && c > 0 {
            a - v
        } else if v > b && c + 1 < self.dims[k] {
            v - b
        } else {
            0.0
        }
    }

    /// Calls `f(ranks)` with the ranks (in [`Self::ids`]) of the particles of each row of
    /// cells along axis 0 that meets the ball of radius `l` about `p`.
    #[inline]
    pub fn for_runs(&self, p: &[f64; D], l: f64, mut f: impl FnMut(Range<usize>)) {
        let mut c0 = [0usize; D];
        let mut c1 = [0usize; D];
        for k in 1..D {
            c0[k] = self.coord(k, p[k] - l);
            c1[k] = self.coord(k, p[k] + l);
        }
        let l2 = l * l;
        let mut idx = c0;
        loop {
            let mut d2 = 0.0;
            let mut base = 0;
            for k in 1..D {
                let g = self.gap(k, p[k], idx[k]);
                d2 += g * g;
                base += idx[k] * self.stride[k];
            }
            if d2 < l2 {
                let h = (l2 - d2).sqrt();
                let z0 = self.coord(0, p[0] - h);
                let z1 = self.coord(0, p[0] + h);
                f(self.start[base + z0] as usize..self.start[base + z1 + 1] as usize);
            }
            // next row of the outer axes
            let mut k = 1;
            loop {
                if k >= D {
                    return;
                }
                if idx[k] < c1[k] {
                    idx[k] += 1;
                    break;
                }
                idx[k] = c0[k];
                k += 1;
            }
        }
    }
}

/// The stencil of a block of `block`^D cells (cells 0..block on every axis) in a grid whose
/// reach is `r` cell sides: every cell o with Σ_k g_k² ≤ r², where g_k is the number of
/// cells between o_k and the block (so that the closest approach between the block and cell
/// o, in cell sides, is within r). Returned as rows of cells along axis 0: for every outer
/// offset (o₁, …, o_{D−1}) (entry 0 unused), the e such that the row's cells are
/// o₀ = −e ..= block − 1 + e; rows with no such cell are left out. Rows are in increasing
/// order of their linear offset.
pub fn stencil<const D: usize>(r: f64, block: usize) -> Vec<([i64; D], i64)> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Random points, some not entered: each cell lists its particles in index order, every
    /// entered particle once, and the runs of a ball of any radius about any point cover
    /// every entered particle inside the ball (the exact test is the caller's).
    fn check<const D: usize>(seed: u64) {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = 500;
        let pts: Vec<[f64; D]> = (0..n)
            .map(|_| std::array::from_fn(|k| (1.0 + k as f64) * rnd()))
            .collect();
        let enter = |i: usize| i % 5 != 1;
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for p in pts
            .iter()
            .enumerate()
            .filter(|(i, _)| enter(*i))
            .map(|e| e.1)
        {
            for k in 0..D {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let side = 0.07;
        let dims = std::array::from_fn(|k| axis_cells(lo[k], hi[k], side) as usize);
        let mut cells = Cells::default();
        // twice, to check that a rebuild reuses the buffers cleanly
        for _ in 0..2 {
            cells.rebuild(lo, side, dims, n, enter, |i| pts[i]);
        }
        let ncell: usize = dims.iter().product();
        let mut seen = vec![0; n];
        for c in 0..ncell {
            let ids = &cells.ids[cells.start[c] as usize..cells.start[c + 1] as usize];
            assert!(ids.windows(2).all(|w| w[0] < w[1]), "cell {c} sorted");
            for &i in ids {
                assert_eq!(cells.cell_index(&cells.cell(&pts[i as usize])), c);
                seen[i as usize] += 1;
            }
        }
        assert!((0..n).all(|i| seen[i] == enter(i) as usize));
        for q in 0..60 {
            let p: [f64; D] = std::array::from_fn(|k| (1.0 + k as f64) * (1.2 * rnd() - 0.1));
            let l = 0.3 * rnd() + if q % 7 == 0 { 2.0 } else { 0.0 };
            let mut got = vec![false; n];
            cells.for_runs(&p, l, |r| {
                for &i in &cells.ids[r] {
                    assert!(!got[i as usize], "particle {i} in two runs");
                    got[i as usize] = true;
                }
            });
            for i in (0..n).filter(|&i| enter(i)) {
                let d2: f64 = (0..D).map(|k| (pts[i][k] - p[k]).powi(2)).sum();
                if d2 < l * l {
                    assert!(
                        got[i],
                        "particle {i} at {} from the centre, radius {l}",
                        d2.sqrt()
                    );
                }
            }
        }
    }

    #[test]
    fn cells_sort_by_cell_and_runs_cover_the_ball_in_1d_2d_3d() {
        check::<1>(1);
        check::<2>(2);
        check::<3>(3);
    }
}
