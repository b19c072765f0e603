//! FEM-mesh import (Fan & Li 2016 §3.2, §4.2): particle positions, volumes and horizons from
//! the nodes and elements of a finite-element mesh.
//!
//! Readers: Gmsh `.msh` version 4.1 ASCII ([`Mesh::parse_msh`]), VTK XML UnstructuredGrid
//! `.vtu` and legacy `.vtk` unstructured grids through vtkio ([`Mesh::parse_vtk`]). Linear
//! elements only: 3-node triangles and 4-node quadrilaterals (2D), 4-node tetrahedra and
//! 8-node hexahedra (3D). The mesh dimension is the highest dimension of its elements; lower
//! dimensional elements (points, lines, the boundary faces of a 3D mesh) are ignored.
//!
//! Nodes become particles ([`Mesh::particles`]): a node's volume is Σ over its adjacent
//! elements of V_e / (nodes of e), so the particle volumes sum exactly to the mesh volume; its
//! spacing Δx is the D-th root of the mean volume of its adjacent elements (the local element
//! size: Δx of a uniform mesh at every node, boundary nodes included), from which the horizon
//! δ = m Δx and the smoothing length h = η Δx follow. A node shared by elements of different
//! tags takes its tag by the [`SharedNodes`] rule.
//!
//! Every reader returns an [`Error::Mesh`] naming the file and the line or section for
//! malformed input; none panics on arbitrary bytes.

use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// A linear finite element.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ElementKind {
    /// 3-node triangle (2D).
    Tri3,
    /// 4-node quadrilateral (2D), nodes counter-clockwise or clockwise around the boundary.
    Quad4,
    /// 4-node tetrahedron (3D).
    Tet4,
    /// 8-node hexahedron (3D), VTK/Gmsh order: bottom face 0-1-2-3, top face 4-5-6-7 above it.
    Hex8,
}

impl ElementKind {
    /// Number of nodes.
    pub fn node_count(self) -> usize {
        match self {
            ElementKind::Tri3 => 3,
            ElementKind::Quad4 | ElementKind::Tet4 => 4,
            ElementKind::Hex8 => 8,
        }
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(self) -> usize {
        match self {
            ElementKind::Tri3 | ElementKind::Quad4 => 2,
            ElementKind::Tet4 | ElementKind::Hex8 => 3,
        }
    }
}

/// One element: its kind, node indices into [`Mesh::nodes`] and its tag (material id).
#[derive(Clone, Debug, PartialEq)]
pub struct Element {
    /// Element kind.
    pub kind: ElementKind,
    /// Node indices (0-based, into `Mesh::nodes`).
    pub nodes: Vec<usize>,
    /// Tag: the Gmsh physical group, or the VTK cell-data value; 0 when the file has none.
    pub tag: i64,
}

/// An imported mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// 2 or 3: the dimension of the elements kept.
    pub dim: usize,
    /// Node coordinates (z = 0, or ignored, in 2D).
    pub nodes: Vec<[f64; 3]>,
    /// Elements of dimension `dim`.
    pub elements: Vec<Element>,
    /// Gmsh physical names of dimension `dim`: (tag, name).
    pub physical_names: Vec<(i64, String)>,
}

/// The tag of a node shared by elements of different tags (`shared_nodes` of a mesh region).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SharedNodes {
    /// The tag holding the largest part of the node's volume; a tie (to 1e-9 relative) goes
    /// to the lowest tag.
    #[default]
    Majority,
    /// The lowest tag among the adjacent elements.
    Lowest,
    /// The highest tag among the adjacent elements (e.g. a charge tagged higher than the soil
    /// owns its boundary nodes, as the lattice `fill` of a charge box does).
    Highest,
}

/// One particle made from a mesh node.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeParticle {
    /// The node index in [`Mesh::nodes`].
    pub node: usize,
    /// Position.
    pub x: [f64; 3],
    /// Σ_e V_e / n_e over the adjacent (selected) elements.
    pub volume: f64,
    /// (mean V_e of the adjacent elements)^{1/D}.
    pub spacing: f64,
    /// The node's tag by the [`SharedNodes`] rule.
    pub tag: i64,
}

/// Refuse absurd sizes before allocating for them.
const MAX_ITEMS: usize = 200_000_000;

fn err(file: &str, message: impl Into<String>) -> Error {
    Error::Mesh {
        file: file.to_string(),
        message: message.into(),
    }
}

impl Mesh {
    /// Reads a mesh file: `.msh` (Gmsh 4.1 ASCII), `.vtu` (VTK XML) or `.vtk` (legacy VTK),
    /// chosen by the extension. `tag_array` names the VTK cell-data array holding the element
    /// tags (default: the first of `material`, `gmsh:physical`, `CellEntityIds`; tag 0 when
    /// none is present); it must be `None` for `.msh`.
    pub fn read(path: &Path, tag_array: Option<&str>) -> Result<Mesh> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| err(&file, format!("cannot read: {e}")))?;
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "msh" => {
                if tag_array.is_some() {
                    return Err(err(&file, "a tag array applies to VTK files only"));
                }
                let text = std::str::from_utf8(&bytes)
                    .map_err(|e| err(&file, format!("not a Gmsh ASCII file (not UTF-8: {e})")))?;
                Mesh::parse_msh(&file, text)
            }
            "vtu" | "vtk" => Mesh::parse_vtk(&file, &bytes, tag_array),
            _ => Err(err(
                &file,
                "unknown mesh format (the extension must be .msh, .vtu or .vtk)",
            )),
        }
    }

    /// Volume (area in 2D) of element `e`, > 0 for a valid element.
    pub fn element_volume(&self, e: &Element) -> f64 {
        element_volume(&self.nodes, e)
    }

    /// Total volume (area in 2D).
    pub fn volume(&self) -> f64 {
        self.elements.iter().map(|e| self.element_volume(e)).sum()
    }

    /// The distinct element tags, sorted.
    pub fn tags(&self) -> Vec<i64> {
        let mut t: Vec<i64> = self.elements.iter().map(|e| e.tag).collect();
        t.sort_unstable();
        t.dedup();
        t
    }

    /// The tag of a Gmsh physical name.
    pub fn tag_of_name(&self, name: &str) -> Option<i64> {
        self.physical_names
            .iter()
            .find(|(_, n)| n == name)
            .map(|(t, _)| *t)
    }

    /// Particles from the nodes of the elements whose tag passes `select`: one per node of a
    /// selected element, in node order, with its volume share, spacing and tag.
    pub fn particles(&self, select: impl Fn(i64) -> bool, rule: SharedNodes) -> Vec<NodeParticle> {
        let n = self.nodes.len();
        let mut volume = vec![0.0f64; n];
        let mut adjacent_volume = vec![0.0f64; n];
        let mut adjacent = vec![0usize; n];
        // per node: (tag, volume share) of its adjacent elements
        let mut shares: Vec<Vec<(i64, f64)>> = vec![Vec::new(); n];
        for e in self.elements.iter().filter(|e| select(e.tag)) {
            let ve = self.element_volume(e);
            let share = ve / e.nodes.len() as f64;
            for &a in &e.nodes {
                volume[a] += share;
                adjacent_volume[a] += ve;
                adjacent[a] += 1;
                match shares[a].iter_mut().find(|(t, _)| *t == e.tag) {
                    Some(s) => s.1 += share,
                    None => shares[a].push((e.tag, share)),
                }
            }
        }
        let inv_d = 1.0 / self.dim.max(1) as f64;
        (0..n)
            .filter(|&a| adjacent[a] > 0)
            .map(|a| {
                let s = &shares[a];
                let tag = match rule {
                    SharedNodes::Lowest => s.iter().map(|x| x.0).min(),
                    SharedNodes::Highest => s.iter().map(|x| x.0).max(),
                    SharedNodes::Majority => s
                        .iter()
                        .copied()
                        .reduce(|b, x| {
                            // shares equal to rounding are a tie
                            let tie = (x.1 - b.1).abs() <= 1e-9 * x.1.max(b.1);
                            if (!tie && x.1 > b.1) || (tie && x.0 < b.0) {
                                x
                            } else {
                                b
                            }
                        })
                        .map(|x| x.0),
                }
                .unwrap_or(0);
                NodeParticle {
                    node: a,
                    x: self.nodes[a],
                    volume: volume[a],
                    spacing: (adjacent_volume[a] / adjacent[a] as f64).powf(inv_d),
                    tag,
                }
            })
            .collect()
    }

    /// Checks node indices, coordinates and element volumes; sets `dim` and drops the elements
    /// of lower dimension.
    fn finish(mut self, file: &str) -> Result<Mesh> {
        if let Some(i) = self
            .nodes
            .iter()
            .position(|x| x.iter().any(|c| !c.is_finite()))
        {
            return Err(err(file, format!("node #{i} has a non-finite coordinate")));
        }
        self.dim = self
            .elements
            .iter()
            .map(|e| e.kind.dim())
            .max()
            .unwrap_or(0);
        if self.dim == 0 {
            return Err(err(
                file,
                "has no 2D or 3D element (triangle, quadrilateral, tetrahedron or hexahedron)",
            ));
        }
        let dim = self.dim;
        self.elements.retain(|e| e.kind.dim() == dim);
        for (k, e) in self.elements.iter().enumerate() {
            if let Some(&a) = e.nodes.iter().find(|&&a| a >= self.nodes.len()) {
                return Err(err(
                    file,
                    format!(
                        "element #{k} refers to node #{a}, but there are {} nodes",
                        self.nodes.len()
                    ),
                ));
            }
            let v = element_volume(&self.nodes, e);
            if !(v > 0.0 && v.is_finite()) {
                return Err(err(
                    file,
                    format!(
                        "element #{k} ({:?}, tag {}) has volume {v:e} (degenerate)",
                        e.kind, e.tag
                    ),
                ));
            }
        }
        Ok(self)
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn det3(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// Volume (area) of an element: triangle by the cross product, quadrilateral by the shoelace
/// formula (exact for the straight-edged bilinear quad), tetrahedron by the triple product,
/// hexahedron by 2×2×2 Gauss quadrature of det J (exact for the trilinear map, distorted
/// elements included). Orientation-independent (absolute value).
/// The reference nodes of an 8-node hexahedron (VTK/Gmsh order), which are also its 2×2×2
/// Gauss points scaled by √3.
const HEX8_XI: [[f64; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

fn element_volume(x: &[[f64; 3]], e: &Element) -> f64 {
    let p = |k: usize| x[e.nodes[k]];
    match e.kind {
        ElementKind::Tri3 => {
            let (a, b) = (sub(p(1), p(0)), sub(p(2), p(0)));
            0.5 * (a[0] * b[1] - a[1] * b[0]).abs()
        }
        ElementKind::Quad4 => {
            let mut s = 0.0;
            for k in 0..4 {
                let (a, b) = (p(k), p((k + 1) % 4));
                s += a[0] * b[1] - b[0] * a[1];
            }
            0.5 * s.abs()
        }
        ElementKind::Tet4 => det3(sub(p(1), p(0)), sub(p(2), p(0)), sub(p(3), p(0))).abs() / 6.0,
        ElementKind::Hex8 => {
            let g = 1.0 / 3.0f64.sqrt();
            let mut v = 0.0;
            for gp in HEX8_XI {
                let q = [gp[0] * g, gp[1] * g, gp[2] * g];
                // J = Σ_a x_a ⊗ ∇_ξ N_a, N_a = ⅛ Π (1 + ξ_a,k ξ_k)
                let mut jac = [[0.0f64; 3]; 3]; // jac[k] = ∂x/∂ξ_k
                for (a, xa) in HEX8_XI.iter().enumerate() {
                    let f = [1.0 + xa[0] * q[0], 1.0 + xa[1] * q[1], 1.0 + xa[2] * q[2]];
                    let dn = [
                        0.125 * xa[0] * f[1] * f[2],
                        0.125 * xa[1] * f[0] * f[2],
                        0.125 * xa[2] * f[0] * f[1],
                    ];
                    let xn = p(a);
                    for k in 0..3 {
                        for c in 0..3 {
                            jac[k][c] += dn[k] * xn[c];
                        }
                    }
                }
                v += det3(jac[0], jac[1], jac[2]);
            }
            v.abs()
        }
    }
}

/// Counts of particles per tag (for reports and tests).
pub fn tag_counts(particles: &[NodeParticle]) -> BTreeMap<i64, usize> {
    let mut m = BTreeMap::new();
    for p in particles {
        *m.entry(p.tag).or_insert(0) += 1;
    }
    m
}

mod gmsh;
mod vtk;

pub use vtk::DEFAULT_TAG_ARRAYS;

#[cfg(test)]
mod tests;
