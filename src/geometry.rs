//! Shapes that regions fill with particles, and lattice generation (docs/method.md §2.2).

use crate::linalg::Vector;
use crate::real::Real;

/// A region's shape in D dimensions (coordinates in f64, converted when particles are made).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box [min, max].
    Box {
        /// Lower corner (D coordinates).
        min: Vec<f64>,
        /// Upper corner (D coordinates).
        max: Vec<f64>,
    },
    /// Ball |x − c| ≤ r.
    Sphere {
        /// Centre c (D coordinates).
        center: Vec<f64>,
        /// Radius r.
        radius: f64,
    },
    /// Cylinder along coordinate `axis` (3D; in 2D a box-like strip is not needed): distance
    /// from the axis line through `center` ≤ radius and |x_axis − c_axis| ≤ length/2.
    Cylinder {
        /// A point c of the axis line, the middle of the cylinder (D coordinates).
        center: Vec<f64>,
        /// Radius.
        radius: f64,
        /// Length along the axis.
        length: f64,
        /// The coordinate the axis is parallel to (0, 1 or 2).
        axis: usize,
    },
}

/// Where lattice points sit relative to the shape's bounding box.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Lattice {
    /// Points at min + i Δx, i = 0..=n, both ends included (the nodes of a uniform mesh:
    /// a box of side L holds L/Δx + 1 points per axis).
    Nodes,
    /// Points at cell centres min + (i + ½) Δx (a box of side L holds L/Δx points per axis).
    Cells,
}

impl Shape {
    /// `true` when the point lies in the shape (with a small tolerance on the boundary).
    pub fn contains(&self, x: &[f64]) -> bool {
        let tol = 1e-9;
        match self {
            Shape::Box { min, max } => {
                x.iter().zip(min.iter().zip(max)).all(|(&xi, (&lo, &hi))| {
                    xi >= lo - tol * (1.0 + lo.abs()) && xi <= hi + tol * (1.0 + hi.abs())
                })
            }
            Shape::Sphere { center, radius } => {
                let d2: f64 = x.iter().zip(center).map(|(a, b)| (a - b) * (a - b)).sum();
                d2.sqrt() <= radius * (1.0 + tol) + tol
            }
            Shape::Cylinder {
                center,
                radius,
                length,
                axis,
            } => {
                let mut d2 = 0.0;
                for (k, (a, b)) in x.iter().zip(center).enumerate() {
                    if k != *axis {
                        d2 += (a - b) * (a - b);
                    }
                }
                d2.sqrt() <= radius * (1.0 + tol) + tol
                    && (x[*axis] - center[*axis]).abs() <= 0.5 * length * (1.0 + tol) + tol
            }
        }
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        match self {
            Shape::Box { min, max } => (min.clone(), max.clone()),
            Shape::Sphere { center, radius } => (
                center.iter().map(|c| c - radius).collect(),
                center.iter().map(|c| c + radius).collect(),
            ),
            Shape::Cylinder {
                center,
                radius,
                length,
                axis,
            } => {
                let ext = |k: usize| if k == *axis { 0.5 * length } else { *radius };
                (
                    center.iter().enumerate().map(|(k, c)| c - ext(k)).collect(),
                    center.iter().enumerate().map(|(k, c)| c + ext(k)).collect(),
                )
            }
        }
    }

    /// Lattice points of spacing `dx` inside the shape. Boxes are sampled from their own
    /// corner; spheres and cylinders on a lattice through their centre (so that a symmetric
    /// shape gets a symmetric set of points).
    pub fn lattice<T: Real, const D: usize>(&self, dx: f64, lattice: Lattice) -> Vec<Vector<T, D>> {
        let (lo, hi) = self.bounds();
        let mut start = [0.0f64; D];
        let mut count = [0usize; D];
        for k in 0..D {
            let len = hi[k] - lo[k];
            match (self, lattice) {
                (Shape::Box { .. }, Lattice::Nodes) => {
                    count[k] = (len / dx + 1e-6).floor() as usize + 1;
                    start[k] = lo[k];
                }
                (Shape::Box { .. }, Lattice::Cells) => {
                    count[k] = ((len / dx) + 1e-6).floor().max(0.0) as usize;
                    start[k] = lo[k] + 0.5 * dx;
                }
                (_, Lattice::Nodes) => {
                    let c = 0.5 * (lo[k] + hi[k]);
                    let n = ((0.5 * len) / dx + 1e-6).floor() as usize;
                    start[k] = c - n as f64 * dx;
                    count[k] = 2 * n + 1;
                }
                (_, Lattice::Cells) => {
                    let c = 0.5 * (lo[k] + hi[k]);
                    let n = ((0.5 * len) / dx - 0.5 + 1e-6).floor().max(0.0) as usize;
                    start[k] = c - (n as f64 + 0.5) * dx;
                    count[k] = 2 * n + 2;
                }
            }
        }
        let total: usize = count.iter().product();
        let mut out = Vec::new();
        let mut idx = [0usize; D];
        let mut p = [0.0f64; D];
        for _ in 0..total {
            for k in 0..D {
                p[k] = start[k] + idx[k] as f64 * dx;
            }
            if self.contains(&p) {
                out.push(Vector::<T, D>::from_fn(|k, _| T::lit(p[k])));
            }
            // odometer, last axis fastest
            for k in (0..D).rev() {
                idx[k] += 1;
                if idx[k] < count[k] {
                    break;
                }
                idx[k] = 0;
            }
        }
        out
    }

    /// Number of lattice points the shape would generate (without making them), for the
    /// size check before generation.
    pub fn lattice_estimate(&self, dim: usize, dx: f64) -> f64 {
        let (lo, hi) = self.bounds();
        (0..dim)
            .map(|k| ((hi[k] - lo[k]) / dx).max(0.0) + 1.0)
            .product()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_box_counts_include_both_ends() {
        let s = Shape::Box {
            min: vec![-0.015; 3],
            max: vec![0.015; 3],
        };
        let p = s.lattice::<f64, 3>(0.001, Lattice::Nodes);
        assert_eq!(p.len(), 31 * 31 * 31);
        let c = s.lattice::<f64, 3>(0.001, Lattice::Cells);
        assert_eq!(c.len(), 30 * 30 * 30);
    }

    #[test]
    fn sphere_lattice_is_symmetric() {
        let s = Shape::Sphere {
            center: vec![0.0, 0.0],
            radius: 1.0,
        };
        let p = s.lattice::<f64, 2>(0.1, Lattice::Nodes);
        let sx: f64 = p.iter().map(|v| v[0]).sum();
        let sy: f64 = p.iter().map(|v| v[1]).sum();
        assert!(sx.abs() < 1e-10 && sy.abs() < 1e-10);
        // every point inside, the count close to π r² / Δx²
        assert!(p.iter().all(|v| v.norm() <= 1.0 + 1e-9));
        let ratio = p.len() as f64 / (std::f64::consts::PI * 100.0);
        assert!((ratio - 1.0).abs() < 0.03, "{ratio}");
    }
}
