//! rstar R-tree search, bulk-loaded at each build.

use super::{NeighbourList, NeighbourSearch};
use crate::linalg::Vector;
use crate::real::Real;
use rstar::{
    primitives::{GeomWithData, Rectangle},
    RTree, AABB,
};

/// The crate's one rstar point (used by the SPH search here and by the PD horizon search,
/// [`super::horizon`]): always 3 components in f64 with unused dimensions zero (rstar needs at
/// least 2 dimensions, and its number trait conflicts with nalgebra's, so the tree is kept in
/// f64 whatever the run's precision; the conversion is exact).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreePoint(pub [f64; 3]);

impl TreePoint {
    /// Pads a D-vector.
    pub fn of<T: Real, const D: usize>(v: &Vector<T, D>) -> Self {
        TreePoint(crate::linalg::pad3(v))
    }

    /// Pads D coordinates (unused axes zero).
    #[inline]
    pub fn of_array<const D: usize>(c: &[f64; D]) -> Self {
        TreePoint(std::array::from_fn(|k| if k < D { c[k] } else { 0.0 }))
    }
}

impl rstar::Point for TreePoint {
    type Scalar = f64;
    const DIMENSIONS: usize = 3;
    fn generate(mut generator: impl FnMut(usize) -> f64) -> Self {
        TreePoint(std::array::from_fn(&mut generator))
    }
    fn nth(&self, index: usize) -> f64 {
        self.0[index]
    }
    fn nth_mut(&mut self, index: usize) -> &mut f64 {
        &mut self.0[index]
    }
}

/// R-tree search over the half-reach boxes [x ± r/2] of the members: a query returns the
/// boxes that intersect its own, then the exact criterion is applied, so particles with a
/// very large reach do not widen every query.
#[derive(Default)]
pub struct RTreeSearch {
    rows: Vec<Vec<u32>>,
}

impl<T: Real, const D: usize> NeighbourSearch<T, D> for RTreeSearch {
    fn name(&self) -> &'static str {
        "rtree"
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
        let aabb = |i: usize| {
            let c = TreePoint::of(&x[i]).0;
            let r = 0.5 * reach[i].to_f64();
            let lo: [f64; 3] = std::array::from_fn(|k| if k < D { c[k] - r } else { 0.0 });
            let hi: [f64; 3] = std::array::from_fn(|k| if k < D { c[k] + r } else { 0.0 });
            AABB::from_corners(TreePoint(lo), TreePoint(hi))
        };
        let boxes: Vec<GeomWithData<Rectangle<TreePoint>, u32>> = (0..n)
            .filter(|&i| member[i])
            .map(|i| GeomWithData::new(Rectangle::from_aabb(aabb(i)), i as u32))
            .collect();
        let tree = RTree::bulk_load(boxes);
        self.rows.resize_with(n, Vec::new);
        crate::exec::for_each_mut(&mut self.rows, |i, row| {
            row.clear();
            if !(query[i] && member[i]) {
                return;
            }
            let ri = reach[i];
            for p in tree.locate_in_envelope_intersecting(&aabb(i)) {
                let j = p.data as usize;
                if j == i {
                    continue;
                }
                let lim = T::lit(0.5) * (ri + reach[j]);
                if (x[j] - x[i]).norm_squared() < lim * lim {
                    row.push(p.data);
                }
            }
            row.sort_unstable();
        });
        out.offsets.clear();
        out.offsets.push(0);
        out.index.clear();
        for row in &self.rows {
            out.index.extend_from_slice(row);
            out.offsets.push(out.index.len());
        }
    }
}
