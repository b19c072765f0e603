//! Graded lattices: boxes whose nodes are fine in a core and coarser outside it, each node
//! carrying the volume and spacing a node of the equivalent structured hexahedral
//! (quadrilateral) mesh gets on import (docs/method.md, "Graded lattices").
//!
//! Along each axis the nodes are the core's `core_nodes` evenly spaced points, both ends
//! included, and on each side outside the core either `outer_intervals` equal intervals, or
//! intervals close to `outer_spacing`, or intervals growing geometrically by `ratio` from the
//! core spacing (scaled so that the last node lies on the box face). The D-dimensional
//! lattice is the tensor product of the axes. A node's volume is its share Σ V_e / 2^D of
//! the 2^D (fewer on the box boundary) adjacent cells, V = Π_k ½(a_k + b_k) with a_k, b_k the
//! intervals on either side of it along axis k (one of them zero on a face), so the volumes
//! sum exactly to the box volume; its spacing is the D-th root of the mean volume of its
//! adjacent cells, Δx = (Π_k m_k)^{1/D} with m_k the mean of its adjacent intervals (the rule
//! of mesh import, `crate::case::mesh`), from which the horizon δ = m Δx and the smoothing length
//! follow. A uniform box (`core` = the whole box) gives the mesh-import volumes: Δx^D inside,
//! halved on each face.

use crate::linalg::Vector;
use crate::real::Real;
use serde::{Deserialize, Serialize};

/// `grading` of a box region (all lengths in m).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GradingSpec {
    /// Lower corner of the fine core (D components, inside the box).
    pub core_min: Vec<f64>,
    /// Upper corner of the fine core.
    pub core_max: Vec<f64>,
    /// Nodes across the core along each axis, both ends included (≥ 2): the core spacing is
    /// (core_max − core_min) / (core_nodes − 1).
    pub core_nodes: usize,
    /// Piecewise uniform outside: this many equal intervals between the core and each face.
    #[serde(default)]
    pub outer_intervals: Option<usize>,
    /// Piecewise uniform outside: equal intervals as close to this spacing as fits.
    #[serde(default)]
    pub outer_spacing: Option<f64>,
    /// Geometric outside: each interval `ratio` times the one nearer the core, starting from
    /// the core spacing, all scaled so that the last node lies on the face.
    #[serde(default)]
    pub ratio: Option<f64>,
}

/// How the intervals outside the core are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outer {
    /// This many equal intervals on each side.
    Intervals(usize),
    /// Equal intervals of about this length.
    Spacing(f64),
    /// Intervals growing geometrically by this ratio.
    Ratio(f64),
}

impl GradingSpec {
    /// Checks the keys against the box `[min, max]`; the message names the key (relative to
    /// the grading table) and the allowed range.
    pub fn validate(&self, min: &[f64], max: &[f64]) -> Result<Outer, (String, String, String)> {
        let bad = |k: &str, v: String, e: String| Err((k.to_string(), v, e));
        let d = min.len();
        for (k, v) in [("core_min", &self.core_min), ("core_max", &self.core_max)] {
            if v.len() != d {
                return bad(
                    k,
                    format!("{v:?}"),
                    format!("must have {d} components (dimension = {d})"),
                );
            }
            if v.iter().any(|x| !x.is_finite()) {
                return bad(k, format!("{v:?}"), "must be finite".into());
            }
        }
        for k in 0..d {
            let tol = 1e-12 * (max[k] - min[k]).abs().max(1e-300);
            if !(self.core_min[k] < self.core_max[k]) {
                return bad(
                    "core_max",
                    format!("{:?}", self.core_max),
                    format!("must exceed core_min on every axis (axis {k})"),
                );
            }
            if self.core_min[k] < min[k] - tol || self.core_max[k] > max[k] + tol {
                return bad(
                    "core_min",
                    format!("{:?} .. {:?}", self.core_min, self.core_max),
                    format!(
                        "the core must lie inside the box (axis {k}: {} .. {})",
                        min[k], max[k]
                    ),
                );
            }
        }
        if !(2..=100_000).contains(&self.core_nodes) {
            return bad(
                "core_nodes",
                self.core_nodes.to_string(),
                "must be in [2, 100000]".into(),
            );
        }
        let outer = match (self.outer_intervals, self.outer_spacing, self.ratio) {
            (Some(n), None, None) => {
                if !(1..=100_000).contains(&n) {
                    return bad(
                        "outer_intervals",
                        n.to_string(),
                        "must be in [1, 100000]".into(),
                    );
                }
                Outer::Intervals(n)
            }
            (None, Some(s), None) => {
                if !(s > 0.0 && s.is_finite()) {
                    return bad("outer_spacing", s.to_string(), "must be > 0".into());
                }
                Outer::Spacing(s)
            }
            (None, None, Some(r)) => {
                if !(r >= 1.0 && r <= 2.0) {
                    return bad("ratio", r.to_string(), "must be in [1, 2]".into());
                }
                Outer::Ratio(r)
            }
            _ => {
                return bad(
                    "outer_intervals",
                    "(outer_intervals, outer_spacing, ratio)".into(),
                    "exactly one of outer_intervals, outer_spacing and ratio must be given".into(),
                )
            }
        };
        for k in 0..d {
            let ax = self.axis(k, min, max, outer);
            if ax.len() > 1_000_000 {
                return bad(
                    "outer_spacing",
                    format!("{:?}", self.outer_spacing),
                    format!("gives {} nodes on axis {k}; at most 10⁶ per axis", ax.len()),
                );
            }
        }
        Ok(outer)
    }

    /// The node positions along axis `k` of the box `[min, max]`.
    fn axis(&self, k: usize, min: &[f64], max: &[f64], outer: Outer) -> Vec<f64> {
        axis_nodes(
            min[k],
            max[k],
            self.core_min[k],
            self.core_max[k],
            self.core_nodes,
            outer,
        )
    }

    /// The node positions along each axis of the box `[min, max]` (validated).
    pub fn axes(&self, min: &[f64], max: &[f64], outer: Outer) -> Vec<Vec<f64>> {
        (0..min.len())
            .map(|k| self.axis(k, min, max, outer))
            .collect()
    }
}

/// Intervals of one outer side of length `len`, listed from the core outward.
fn outer_intervals(len: f64, core_dx: f64, outer: Outer) -> Vec<f64> {
    // a side thinner than a millionth of the core spacing is the core's own face
    if len <= 1e-9 * core_dx {
        return Vec::new();
    }
    match outer {
        Outer::Intervals(n) => vec![len / n as f64; n],
        Outer::Spacing(s) => {
            let n = ((len / s) - 1e-9).ceil().max(1.0) as usize;
            vec![len / n as f64; n]
        }
        Outer::Ratio(r) => {
            // the fewest intervals core_dx·r, core_dx·r², … reaching the face, then all
            // scaled by len / Σ so that the last node lies on it
            let mut iv = Vec::new();
            let mut sum = 0.0;
            let mut s = core_dx;
            while sum < len * (1.0 - 1e-9) && iv.len() < 1_000_001 {
                s *= r;
                iv.push(s);
                sum += s;
            }
            // drop a last interval that overshoots by more than half of itself
            if iv.len() > 1 && sum - len > 0.5 * iv[iv.len() - 1] {
                sum -= iv.pop().unwrap();
            }
            let scale = len / sum;
            iv.iter().map(|x| x * scale).collect()
        }
    }
}

/// The nodes of one axis: the outer side below the core, the core, the side above.
pub fn axis_nodes(
    lo: f64,
    hi: f64,
    core_lo: f64,
    core_hi: f64,
    core_nodes: usize,
    outer: Outer,
) -> Vec<f64> {
    let n = core_nodes - 1;
    let core_dx = (core_hi - core_lo) / n as f64;
    let below = outer_intervals(core_lo - lo, core_dx, outer);
    let above = outer_intervals(hi - core_hi, core_dx, outer);
    let mut x = Vec::with_capacity(below.len() + core_nodes + above.len());
    // below the core, from the face inward: the face is exact, each node the next interval on
    let mut acc = lo;
    if !below.is_empty() {
        x.push(lo);
        for iv in below.iter().rev().take(below.len() - 1) {
            acc += iv;
            x.push(acc);
        }
    }
    for i in 0..=n {
        // both core ends exact
        x.push(if i == n {
            core_hi
        } else {
            core_lo + i as f64 * core_dx
        });
    }
    let mut acc = core_hi;
    for (j, iv) in above.iter().enumerate() {
        acc += iv;
        x.push(if j + 1 == above.len() { hi } else { acc });
    }
    x
}

/// One node of a graded lattice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradedNode<T: Real, const D: usize> {
    /// Reference position.
    pub x0: Vector<T, D>,
    /// Volume: the node's share of its adjacent cells.
    pub volume: T,
    /// Spacing: the D-th root of the mean volume of its adjacent cells.
    pub spacing: T,
}

/// The tensor-product nodes of per-axis node positions, last axis fastest (the order of the
/// uniform lattices), with their volumes and spacings.
pub fn graded_nodes<T: Real, const D: usize>(axes: &[Vec<f64>]) -> Vec<GradedNode<T, D>> {
    assert_eq!(axes.len(), D, "one node list per axis");
    // per axis: the node's share ½(a + b) and the mean of its adjacent intervals
    let per_axis: Vec<Vec<(f64, f64)>> = axes
        .iter()
        .map(|x| {
            let n = x.len();
            (0..n)
                .map(|i| {
                    let a = if i > 0 { x[i] - x[i - 1] } else { 0.0 };
                    let b = if i + 1 < n { x[i + 1] - x[i] } else { 0.0 };
                    let count = (i > 0) as usize + (i + 1 < n) as usize;
                    (0.5 * (a + b), (a + b) / count.max(1) as f64)
                })
                .collect()
        })
        .collect();
    let count: Vec<usize> = axes.iter().map(|x| x.len()).collect();
    let total: usize = count.iter().product();
    let inv_d = 1.0 / D as f64;
    let mut out = Vec::with_capacity(total);
    let mut idx = [0usize; D];
    for _ in 0..total {
        let mut vol = 1.0;
        let mut mean = 1.0;
        for k in 0..D {
            let (share, m) = per_axis[k][idx[k]];
            vol *= share;
            mean *= m;
        }
        out.push(GradedNode {
            x0: Vector::<T, D>::from_fn(|k, _| T::lit(axes[k][idx[k]])),
            volume: T::lit(vol),
            spacing: T::lit(mean.powf(inv_d)),
        });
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's cube: 31 nodes per axis, `core_nodes` of them across the charge of side a.
    fn paper(core_nodes: usize, a: f64) -> GradingSpec {
        GradingSpec {
            core_min: vec![-0.5 * a; 3],
            core_max: vec![0.5 * a; 3],
            core_nodes,
            outer_intervals: Some((31 - core_nodes.min(31)) / 2),
            outer_spacing: None,
            ratio: None,
        }
    }

    #[test]
    fn paper_cube_has_31_nodes_per_axis_and_the_charge_spacing() {
        let (lo, hi) = (vec![-0.015; 3], vec![0.015; 3]);
        for (n, a) in [(7, 0.004), (11, 0.006), (15, 0.008)] {
            let g = paper(n, a);
            let outer = g.validate(&lo, &hi).unwrap();
            let axes = g.axes(&lo, &hi, outer);
            for x in &axes {
                assert_eq!(x.len(), 31);
                let m = (31 - n) / 2;
                assert_eq!(x[0], -0.015);
                assert_eq!(x[x.len() - 1], 0.015);
                // strictly increasing; the core spacing a/(n−1), the outer (L − a)/24
                for w in x.windows(2) {
                    assert!(w[1] > w[0]);
                }
                let core = &x[m..m + n];
                assert_eq!(core[0], -0.5 * a);
                assert_eq!(core[n - 1], 0.5 * a);
                for w in core.windows(2) {
                    assert!(((w[1] - w[0]) - a / (n - 1) as f64).abs() < 1e-15);
                }
                for w in x[..=m].windows(2).chain(x[m + n - 1..].windows(2)) {
                    assert!(((w[1] - w[0]) - (0.03 - a) / (2 * m) as f64).abs() < 1e-15);
                }
            }
        }
    }

    #[test]
    fn volumes_sum_to_the_box_and_uniform_boxes_match_mesh_nodes() {
        // graded 3D: Σ V = box volume to round-off
        let (lo, hi) = (vec![-0.015; 3], vec![0.015; 3]);
        let g = paper(7, 0.004);
        let outer = g.validate(&lo, &hi).unwrap();
        let nodes = graded_nodes::<f64, 3>(&g.axes(&lo, &hi, outer));
        assert_eq!(nodes.len(), 29_791);
        let v: f64 = nodes.iter().map(|n| n.volume).sum();
        assert!((v - 0.03f64.powi(3)).abs() < 1e-15, "{v}");
        // a uniform 2D box (the core is the whole box): Δx² inside, ½Δx² on an edge,
        // ¼Δx² at a corner, spacing Δx everywhere
        let g = GradingSpec {
            core_min: vec![0.0, 0.0],
            core_max: vec![0.01, 0.01],
            core_nodes: 11,
            outer_intervals: Some(3),
            outer_spacing: None,
            ratio: None,
        };
        let (lo, hi) = (vec![0.0; 2], vec![0.01; 2]);
        let outer = g.validate(&lo, &hi).unwrap();
        let nodes = graded_nodes::<f64, 2>(&g.axes(&lo, &hi, outer));
        assert_eq!(nodes.len(), 121);
        let dx = 0.001;
        for n in &nodes {
            let on = |c: f64| (c.abs() < 1e-12 || (c - 0.01).abs() < 1e-12) as i32;
            let faces = on(n.x0[0]) + on(n.x0[1]);
            let want = dx * dx / 2f64.powi(faces);
            assert!((n.volume - want).abs() < 1e-18, "{n:?}");
            assert!((n.spacing - dx).abs() < 1e-15, "{n:?}");
        }
    }

    #[test]
    fn interior_node_volume_is_the_product_of_half_intervals_and_spacing_its_root() {
        let axes = vec![vec![0.0, 1.0, 3.0], vec![0.0, 2.0, 3.0]];
        let nodes = graded_nodes::<f64, 2>(&axes);
        // the middle node (1, 2): intervals 1 | 2 and 2 | 1 → shares 1.5 × 1.5
        let mid = nodes[4];
        assert_eq!(mid.x0[0], 1.0);
        assert_eq!(mid.x0[1], 2.0);
        assert!((mid.volume - 2.25).abs() < 1e-15);
        assert!((mid.spacing - 1.5).abs() < 1e-15);
        // the corner (0, 0): share ½·1 × ½·2, mean cell 1 × 2
        assert!((nodes[0].volume - 0.5).abs() < 1e-15);
        assert!((nodes[0].spacing - 2f64.sqrt()).abs() < 1e-15);
        let total: f64 = nodes.iter().map(|n| n.volume).sum();
        assert!((total - 9.0).abs() < 1e-14);
    }

    #[test]
    fn geometric_and_spacing_outer_sides_end_on_the_face() {
        for outer in [Outer::Ratio(1.2), Outer::Ratio(1.0), Outer::Spacing(0.0013)] {
            let x = axis_nodes(-0.02, 0.05, -0.002, 0.002, 5, outer);
            assert_eq!(x[0], -0.02);
            assert_eq!(*x.last().unwrap(), 0.05);
            let iv: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
            assert!(iv.iter().all(|&d| d > 0.0));
            if let Outer::Ratio(r) = outer {
                // above the core the intervals grow by exactly r outward
                let core_end = 4 + x.iter().position(|&c| c == -0.002).unwrap();
                for w in iv[core_end..].windows(2) {
                    assert!((w[1] / w[0] - r).abs() < 1e-9, "{w:?}");
                }
            }
        }
        // a core on the box face has no outer side there
        let x = axis_nodes(0.0, 0.01, 0.0, 0.004, 5, Outer::Intervals(3));
        assert_eq!(x.len(), 5 + 3);
        assert_eq!(x[0], 0.0);
    }

    #[test]
    fn bad_gradings_are_refused_with_the_key() {
        let (lo, hi) = (vec![-0.015; 3], vec![0.015; 3]);
        let mut g = paper(7, 0.004);
        g.core_max = vec![0.02; 3];
        assert_eq!(g.validate(&lo, &hi).unwrap_err().0, "core_min");
        let mut g = paper(1, 0.004);
        assert_eq!(g.validate(&lo, &hi).unwrap_err().0, "core_nodes");
        g = paper(7, 0.004);
        g.ratio = Some(1.1);
        assert_eq!(g.validate(&lo, &hi).unwrap_err().0, "outer_intervals");
        g.outer_intervals = None;
        g.ratio = Some(3.0);
        assert_eq!(g.validate(&lo, &hi).unwrap_err().0, "ratio");
        g.ratio = None;
        g.outer_spacing = Some(-1.0);
        assert_eq!(g.validate(&lo, &hi).unwrap_err().0, "outer_spacing");
        g.outer_spacing = None;
        g.core_min = vec![0.0; 2];
        assert_eq!(g.validate(&lo, &hi).unwrap_err().0, "core_min");
    }
}
