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
use std::collections::{BTreeMap, HashMap};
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

/// The tag of a node shared by elements of different tags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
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

impl SharedNodes {
    /// From a case value: `"majority"`, `"lowest"` or `"highest"`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "majority" => Some(SharedNodes::Majority),
            "lowest" => Some(SharedNodes::Lowest),
            "highest" => Some(SharedNodes::Highest),
            _ => None,
        }
    }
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

// ---------------------------------------------------------------------------------------------
// Gmsh .msh 4.1 ASCII

/// Whitespace-separated tokens of one section, each with its line number.
struct Tokens<'a> {
    file: &'a str,
    section: &'a str,
    toks: Vec<(usize, &'a str)>,
    pos: usize,
    end_line: usize,
}

impl<'a> Tokens<'a> {
    fn err(&self, line: usize, m: impl std::fmt::Display) -> Error {
        err(self.file, format!("line {line} (${}): {m}", self.section))
    }

    /// The line of the next token (the section end when there is none).
    fn line(&self) -> usize {
        self.toks.get(self.pos).map_or(self.end_line, |t| t.0)
    }

    fn next(&mut self, what: &str) -> Result<(usize, &'a str)> {
        match self.toks.get(self.pos) {
            Some(&t) => {
                self.pos += 1;
                Ok(t)
            }
            None => Err(self.err(
                self.end_line,
                format!("the section ends where {what} was expected"),
            )),
        }
    }

    fn int<I: std::str::FromStr>(&mut self, what: &str) -> Result<I> {
        let (line, t) = self.next(what)?;
        t.parse::<I>().map_err(|_| {
            self.err(
                line,
                format!("expected {what} (an integer in range), found {t:?}"),
            )
        })
    }

    fn count(&mut self, what: &str) -> Result<usize> {
        let n: usize = self.int(what)?;
        // every item takes at least one token
        if n > MAX_ITEMS || n > self.toks.len() {
            let line = self.toks[self.pos - 1].0;
            return Err(self.err(
                line,
                format!("{what} = {n} is more than the section can hold"),
            ));
        }
        Ok(n)
    }

    fn float(&mut self, what: &str) -> Result<f64> {
        let (line, t) = self.next(what)?;
        t.parse::<f64>()
            .map_err(|_| self.err(line, format!("expected {what} (a number), found {t:?}")))
    }

    fn done(&self) -> Result<()> {
        match self.toks.get(self.pos) {
            None => Ok(()),
            Some(&(line, t)) => Err(self.err(
                line,
                format!("unexpected {t:?} before $End{}", self.section),
            )),
        }
    }
}

/// Gmsh element type → (kind, node count, dimension). `None` kind: a known element that is
/// skipped when of lower dimension and refused otherwise.
fn gmsh_type(t: u32) -> Option<(Option<ElementKind>, usize, usize)> {
    Some(match t {
        15 => (None, 1, 0),
        1 => (None, 2, 1),
        8 => (None, 3, 1),
        26 => (None, 4, 1),
        2 => (Some(ElementKind::Tri3), 3, 2),
        3 => (Some(ElementKind::Quad4), 4, 2),
        9 => (None, 6, 2),
        10 => (None, 9, 2),
        16 => (None, 8, 2),
        4 => (Some(ElementKind::Tet4), 4, 3),
        5 => (Some(ElementKind::Hex8), 8, 3),
        6 => (None, 6, 3),
        7 => (None, 5, 3),
        11 => (None, 10, 3),
        12 => (None, 27, 3),
        13 => (None, 18, 3),
        14 => (None, 14, 3),
        17 => (None, 20, 3),
        _ => return None,
    })
}

impl Mesh {
    /// Parses a Gmsh `.msh` file, format version 4.1 ASCII: `$MeshFormat`, `$PhysicalNames`
    /// (optional), `$Entities` (the physical tags of the entities; optional, without it every
    /// element has tag 0), `$Nodes`, `$Elements`; other sections are skipped. An element's
    /// tag is the first physical tag of its entity (0 when the entity has none). `file` is
    /// used in messages.
    pub fn parse_msh(file: &str, text: &str) -> Result<Mesh> {
        // split into sections
        let lines: Vec<&str> = text.lines().collect();
        let mut sections: Vec<(&str, usize, usize)> = Vec::new(); // name, first, end (exclusive)
        let mut i = 0;
        while i < lines.len() {
            let l = lines[i].trim();
            if l.is_empty() {
                i += 1;
                continue;
            }
            let Some(name) = l.strip_prefix('$') else {
                return Err(err(
                    file,
                    format!("line {}: expected a $Section, found {:?}", i + 1, clip(l)),
                ));
            };
            let end_tag = format!("$End{name}");
            let Some(j) = (i + 1..lines.len()).find(|&j| lines[j].trim() == end_tag) else {
                return Err(err(
                    file,
                    format!("line {}: ${name} has no {end_tag}", i + 1),
                ));
            };
            sections.push((name, i + 1, j));
            i = j + 1;
        }
        let tokens = |name: &'static str, a: usize, b: usize| Tokens {
            file,
            section: name,
            toks: (a..b)
                .flat_map(|k| lines[k].split_whitespace().map(move |t| (k + 1, t)))
                .collect(),
            pos: 0,
            end_line: b + 1,
        };
        let find = |name: &str| sections.iter().find(|s| s.0 == name).map(|s| (s.1, s.2));
        // $MeshFormat
        let Some((a, b)) = find("MeshFormat") else {
            return Err(err(file, "no $MeshFormat section (not a Gmsh .msh file)"));
        };
        let mut t = tokens("MeshFormat", a, b);
        let (line, version) = t.next("the version")?;
        if !version.starts_with("4.1") {
            return Err(t.err(
                line,
                format!("version {version} is not supported (save the mesh as Gmsh 4.1 ASCII)"),
            ));
        }
        let file_type: i64 = t.int("the file type")?;
        if file_type != 0 {
            return Err(t.err(line, "binary .msh files are not supported (save as ASCII)"));
        }
        let _data_size: i64 = t.int("the data size")?;
        // $PhysicalNames (kept for the mesh dimension once known)
        let mut names: Vec<(usize, i64, String)> = Vec::new();
        if let Some((a, b)) = find("PhysicalNames") {
            let hdr = lines[a..b].iter().position(|l| !l.trim().is_empty());
            if let Some(h) = hdr {
                let n: usize = lines[a + h].trim().parse().map_err(|_| {
                    err(
                        file,
                        format!(
                            "line {} ($PhysicalNames): expected the number of names",
                            a + h + 1
                        ),
                    )
                })?;
                let rest: Vec<(usize, &str)> = (a + h + 1..b)
                    .map(|k| (k + 1, lines[k].trim()))
                    .filter(|(_, l)| !l.is_empty())
                    .collect();
                if rest.len() != n {
                    return Err(err(
                        file,
                        format!(
                            "line {} ($PhysicalNames): {n} names announced, {} given",
                            a + h + 1,
                            rest.len()
                        ),
                    ));
                }
                for (line, l) in rest {
                    let bad = || {
                        err(
                            file,
                            format!(
                                "line {line} ($PhysicalNames): expected `dim tag \"name\"`, found {:?}",
                                clip(l)
                            ),
                        )
                    };
                    let mut it = l.splitn(3, char::is_whitespace);
                    let d: usize = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
                    let tag: i64 = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
                    let name = it.next().unwrap_or("").trim();
                    let name = name
                        .strip_prefix('"')
                        .and_then(|s| s.strip_suffix('"'))
                        .ok_or_else(bad)?;
                    names.push((d, tag, name.to_string()));
                }
            }
        }
        // $Entities: (dim, entity tag) → first physical tag
        let mut physical: HashMap<(usize, i64), i64> = HashMap::new();
        if let Some((a, b)) = find("Entities") {
            let mut t = tokens("Entities", a, b);
            let counts = [
                t.count("the number of points")?,
                t.count("the number of curves")?,
                t.count("the number of surfaces")?,
                t.count("the number of volumes")?,
            ];
            for (d, &n) in counts.iter().enumerate() {
                for _ in 0..n {
                    let tag: i64 = t.int("an entity tag")?;
                    let nbox = if d == 0 { 3 } else { 6 };
                    for _ in 0..nbox {
                        t.float("a bounding-box coordinate")?;
                    }
                    let np = t.count("the number of physical tags")?;
                    let mut first = None;
                    for _ in 0..np {
                        let p: i64 = t.int("a physical tag")?;
                        first.get_or_insert(p);
                    }
                    if let Some(p) = first {
                        physical.insert((d, tag), p.abs());
                    }
                    if d > 0 {
                        let nb = t.count("the number of bounding entities")?;
                        for _ in 0..nb {
                            let _: i64 = t.int("a bounding entity tag")?;
                        }
                    }
                }
            }
            t.done()?;
        }
        // $Nodes
        let Some((a, b)) = find("Nodes") else {
            return Err(err(file, "no $Nodes section"));
        };
        let mut t = tokens("Nodes", a, b);
        let blocks = t.count("the number of entity blocks")?;
        let total = t.count("the number of nodes")?;
        let _: u64 = t.int("the minimum node tag")?;
        let _: u64 = t.int("the maximum node tag")?;
        let mut nodes: Vec<[f64; 3]> = Vec::with_capacity(total);
        let mut index: HashMap<u64, usize> = HashMap::with_capacity(total);
        for _ in 0..blocks {
            let _: usize = t.int("the entity dimension")?;
            let _: i64 = t.int("the entity tag")?;
            let (pline, parametric) = t.next("the parametric flag")?;
            if parametric != "0" {
                return Err(t.err(pline, "parametric nodes are not supported"));
            }
            let n = t.count("the number of nodes in the block")?;
            let mut tags = Vec::with_capacity(n);
            for _ in 0..n {
                let line = t.line();
                let tag: u64 = t.int("a node tag")?;
                if index.insert(tag, nodes.len() + tags.len()).is_some() {
                    return Err(t.err(line, format!("node tag {tag} is given twice")));
                }
                tags.push(tag);
            }
            for _ in 0..n {
                nodes.push([
                    t.float("a node x")?,
                    t.float("a node y")?,
                    t.float("a node z")?,
                ]);
            }
        }
        t.done()?;
        if nodes.len() != total {
            return Err(err(
                file,
                format!(
                    "$Nodes announces {total} nodes, the blocks hold {}",
                    nodes.len()
                ),
            ));
        }
        // $Elements
        let Some((a, b)) = find("Elements") else {
            return Err(err(file, "no $Elements section"));
        };
        let mut t = tokens("Elements", a, b);
        let blocks = t.count("the number of entity blocks")?;
        let total = t.count("the number of elements")?;
        let _: u64 = t.int("the minimum element tag")?;
        let _: u64 = t.int("the maximum element tag")?;
        let mut elements = Vec::with_capacity(total);
        let mut seen = 0usize;
        for _ in 0..blocks {
            let edim: usize = t.int("the entity dimension")?;
            let etag: i64 = t.int("the entity tag")?;
            let tline = t.line();
            let ty: u32 = t.int("the element type")?;
            let n = t.count("the number of elements in the block")?;
            seen += n;
            let Some((kind, nn, d)) = gmsh_type(ty) else {
                return Err(t.err(tline, format!("unknown element type {ty}")));
            };
            if kind.is_none() && d >= 2 {
                return Err(t.err(
                    tline,
                    format!(
                        "element type {ty} ({d}D) is not supported (linear triangles 2, \
                         quadrilaterals 3, tetrahedra 4, hexahedra 5)"
                    ),
                ));
            }
            let tag = physical.get(&(edim, etag)).copied().unwrap_or(0);
            for _ in 0..n {
                let _: u64 = t.int("an element tag")?;
                let mut ids = Vec::with_capacity(nn);
                for _ in 0..nn {
                    let line = t.line();
                    let nt: u64 = t.int("a node tag")?;
                    let &k = index
                        .get(&nt)
                        .ok_or_else(|| t.err(line, format!("node tag {nt} is not in $Nodes")))?;
                    ids.push(k);
                }
                if let Some(kind) = kind {
                    elements.push(Element {
                        kind,
                        nodes: ids,
                        tag,
                    });
                }
            }
        }
        t.done()?;
        if seen != total {
            return Err(err(
                file,
                format!("$Elements announces {total} elements, the blocks hold {seen}"),
            ));
        }
        let mesh_dim = elements.iter().map(|e| e.kind.dim()).max().unwrap_or(0);
        let mesh = Mesh {
            dim: 0,
            nodes,
            elements,
            physical_names: names
                .into_iter()
                .filter(|(d, _, _)| *d == mesh_dim)
                .map(|(_, t, n)| (t, n))
                .collect(),
        };
        mesh.finish(file)
    }
}

fn clip(s: &str) -> String {
    s.chars().take(40).collect()
}

// ---------------------------------------------------------------------------------------------
// VTK (.vtu, legacy .vtk) through vtkio

/// Default cell-data arrays searched for the element tags, in order.
pub const DEFAULT_TAG_ARRAYS: [&str; 3] = ["material", "gmsh:physical", "CellEntityIds"];

impl Mesh {
    /// Parses a VTK unstructured grid: XML `.vtu` (any number of inline pieces) or legacy
    /// `.vtk` (ASCII or binary), detected from the content. Cells: triangle (5), pixel (8),
    /// quad (9), tetra (10), voxel (11), hexahedron (12); vertices, lines, poly-lines and
    /// polygons of a lower dimension than the mesh are skipped. Tags from the cell-data array
    /// `tag_array` (see [`Mesh::read`]). `file` is used in messages.
    pub fn parse_vtk(file: &str, bytes: &[u8], tag_array: Option<&str>) -> Result<Mesh> {
        use vtkio::model::DataSet;
        let legacy = bytes
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .is_some_and(|s| bytes[s..].starts_with(b"# vtk"));
        // vtkio is a third-party parser: make sure a bug in it cannot take the run down
        let parsed = std::panic::catch_unwind(|| {
            if legacy {
                vtkio::Vtk::parse_legacy_be(bytes)
            } else {
                vtkio::Vtk::parse_xml(bytes)
            }
        })
        .map_err(|_| err(file, "the VTK parser failed on this file (malformed)"))?;
        let vtk = parsed.map_err(|e| {
            err(
                file,
                format!(
                    "not a readable {} file: {}",
                    if legacy { "legacy VTK" } else { "VTK XML" },
                    one_line(&e.to_string())
                ),
            )
        })?;
        let pieces = match vtk.data {
            DataSet::UnstructuredGrid { pieces, .. } => pieces,
            _ => return Err(err(file, "is not an UnstructuredGrid")),
        };
        let mut mesh = Mesh::default();
        let mut polygons = false;
        for (pi, piece) in pieces.into_iter().enumerate() {
            let vtkio::model::Piece::Inline(piece) = piece else {
                return Err(err(
                    file,
                    format!("piece {pi} is not stored inline (parallel files are not supported)"),
                ));
            };
            let base = mesh.nodes.len();
            let pts: Vec<f64> = piece
                .points
                .cast_into::<f64>()
                .ok_or_else(|| err(file, format!("piece {pi}: unreadable points")))?;
            if pts.len() % 3 != 0 {
                return Err(err(
                    file,
                    format!("piece {pi}: {} point coordinates", pts.len()),
                ));
            }
            mesh.nodes
                .extend(pts.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
            let cells = cell_lists(&piece.cells.cell_verts)
                .map_err(|m| err(file, format!("piece {pi}: {m}")))?;
            if cells.len() != piece.cells.types.len() {
                return Err(err(
                    file,
                    format!(
                        "piece {pi}: {} cells but {} cell types",
                        cells.len(),
                        piece.cells.types.len()
                    ),
                ));
            }
            let tags = cell_tags(&piece.data.cell, tag_array, cells.len())
                .map_err(|m| err(file, format!("piece {pi}: {m}")))?;
            for (c, (verts, ty)) in cells.iter().zip(&piece.cells.types).enumerate() {
                use vtkio::model::CellType as C;
                let (kind, order): (ElementKind, &[usize]) = match ty {
                    C::Triangle => (ElementKind::Tri3, &[0, 1, 2]),
                    C::Quad => (ElementKind::Quad4, &[0, 1, 2, 3]),
                    C::Pixel => (ElementKind::Quad4, &[0, 1, 3, 2]),
                    C::Tetra => (ElementKind::Tet4, &[0, 1, 2, 3]),
                    C::Hexahedron => (ElementKind::Hex8, &[0, 1, 2, 3, 4, 5, 6, 7]),
                    C::Voxel => (ElementKind::Hex8, &[0, 1, 3, 2, 4, 5, 7, 6]),
                    C::Vertex | C::PolyVertex | C::Line | C::PolyLine => continue,
                    C::TriangleStrip | C::Polygon => {
                        polygons = true;
                        continue;
                    }
                    other => {
                        return Err(err(
                            file,
                            format!(
                                "piece {pi}, cell {c}: cell type {other:?} is not supported \
                                 (linear triangles, quads, tetrahedra, hexahedra)"
                            ),
                        ))
                    }
                };
                if verts.len() != order.len() {
                    return Err(err(
                        file,
                        format!(
                            "piece {pi}, cell {c}: {:?} with {} vertices",
                            ty,
                            verts.len()
                        ),
                    ));
                }
                let nodes = order
                    .iter()
                    .map(|&k| {
                        usize::try_from(verts[k])
                            .unwrap_or(usize::MAX)
                            .saturating_add(base)
                    })
                    .collect();
                mesh.elements.push(Element {
                    kind,
                    nodes,
                    tag: tags[c],
                });
            }
        }
        let dim = mesh
            .elements
            .iter()
            .map(|e| e.kind.dim())
            .max()
            .unwrap_or(0);
        if polygons && dim == 2 {
            return Err(err(
                file,
                "has polygon or triangle-strip cells, which are not supported",
            ));
        }
        mesh.finish(file)
    }
}

/// The vertex list of each cell, from either vtkio layout, checked (no panic on bad counts).
fn cell_lists(v: &vtkio::model::VertexNumbers) -> std::result::Result<Vec<Vec<u64>>, String> {
    use vtkio::model::VertexNumbers;
    let mut out = Vec::new();
    match v {
        VertexNumbers::Legacy {
            num_cells,
            vertices,
        } => {
            let mut k = 0usize;
            for c in 0..*num_cells as usize {
                let n = *vertices
                    .get(k)
                    .ok_or_else(|| format!("cell {c}: the cell list ends early"))?
                    as usize;
                let cell = vertices
                    .get(k + 1..k + 1 + n)
                    .ok_or_else(|| format!("cell {c}: the cell list ends early"))?;
                out.push(cell.iter().map(|&x| x as u64).collect());
                k += 1 + n;
            }
        }
        VertexNumbers::XML {
            connectivity,
            offsets,
        } => {
            let mut start = 0usize;
            for (c, &o) in offsets.iter().enumerate() {
                let end = usize::try_from(o).unwrap_or(usize::MAX);
                let cell = connectivity
                    .get(start..end)
                    .ok_or_else(|| format!("cell {c}: offset {o} is out of range"))?;
                out.push(cell.to_vec());
                start = end;
            }
        }
    }
    Ok(out)
}

/// Element tags from a cell-data array (integral values, one component).
fn cell_tags(
    attrs: &[vtkio::model::Attribute],
    tag_array: Option<&str>,
    n: usize,
) -> std::result::Result<Vec<i64>, String> {
    use vtkio::model::Attribute;
    let find = |name: &str| {
        attrs.iter().find_map(|a| match a {
            Attribute::DataArray(d) if d.name == name => Some(d),
            _ => None,
        })
    };
    let array = match tag_array {
        Some(name) => Some(find(name).ok_or_else(|| {
            let names: Vec<&str> = attrs.iter().map(|a| a.name()).collect();
            format!("no cell-data array {name:?} (the arrays are {names:?})")
        })?),
        None => DEFAULT_TAG_ARRAYS.iter().find_map(|name| find(name)),
    };
    let Some(a) = array else {
        return Ok(vec![0; n]);
    };
    let vals: Vec<f64> = a
        .data
        .cast_into::<f64>()
        .ok_or_else(|| format!("cell-data array {:?} is not numeric", a.name))?;
    if vals.len() != n {
        return Err(format!(
            "cell-data array {:?} has {} values for {n} cells (one component per cell expected)",
            a.name,
            vals.len()
        ));
    }
    vals.iter()
        .map(|&v| {
            if v.fract() == 0.0 && v.abs() < 9e15 {
                Ok(v as i64)
            } else {
                Err(format!(
                    "cell-data array {:?} holds {v}, not an integer tag",
                    a.name
                ))
            }
        })
        .collect()
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Counts of particles per tag (for reports and tests).
pub fn tag_counts(particles: &[NodeParticle]) -> BTreeMap<i64, usize> {
    let mut m = BTreeMap::new();
    for p in particles {
        *m.entry(p.tag).or_insert(0) += 1;
    }
    m
}

/// Test helpers: structured meshes written as Gmsh 4.1 text (so the tests go through the
/// reader).
#[cfg(test)]
pub(crate) mod testmesh {
    use super::ElementKind;

    /// A structured mesh of `n` cells per axis of size `h` (2D when `n.len() == 2`), split
    /// into `kind` elements (tets: 6 per cube, Kuhn split; tris: 2 per square). `tag(cell)`
    /// picks each cell's physical tag (1 or 2); `shift(node index, x)` moves nodes.
    pub fn grid_msh(
        n: &[usize],
        h: f64,
        kind: ElementKind,
        tag: impl Fn(&[usize]) -> i64,
        shift: impl Fn(&[usize], [f64; 3]) -> [f64; 3],
    ) -> String {
        let d = n.len();
        let np: Vec<usize> = n.iter().map(|k| k + 1).collect();
        let nid = |i: &[usize]| -> usize {
            let mut id = 0;
            for k in 0..d {
                id = id * np[k] + i[k];
            }
            id + 1
        };
        let mut nodes = Vec::new();
        let total: usize = np.iter().product();
        for lin in 0..total {
            let mut i = vec![0; d];
            let mut r = lin;
            for k in (0..d).rev() {
                i[k] = r % np[k];
                r /= np[k];
            }
            let mut x = [0.0; 3];
            for k in 0..d {
                x[k] = i[k] as f64 * h;
            }
            nodes.push((nid(&i), shift(&i, x)));
        }
        let mut blocks: std::collections::BTreeMap<i64, Vec<Vec<usize>>> = Default::default();
        let cells: usize = n.iter().product();
        for lin in 0..cells {
            let mut c = vec![0; d];
            let mut r = lin;
            for k in (0..d).rev() {
                c[k] = r % n[k];
                r /= n[k];
            }
            let corner = |o: &[usize]| -> usize {
                let i: Vec<usize> = (0..d).map(|k| c[k] + o[k]).collect();
                nid(&i)
            };
            let list: Vec<Vec<usize>> = match kind {
                ElementKind::Quad4 => vec![vec![
                    corner(&[0, 0]),
                    corner(&[1, 0]),
                    corner(&[1, 1]),
                    corner(&[0, 1]),
                ]],
                ElementKind::Tri3 => vec![
                    vec![corner(&[0, 0]), corner(&[1, 0]), corner(&[1, 1])],
                    vec![corner(&[0, 0]), corner(&[1, 1]), corner(&[0, 1])],
                ],
                ElementKind::Hex8 => vec![vec![
                    corner(&[0, 0, 0]),
                    corner(&[1, 0, 0]),
                    corner(&[1, 1, 0]),
                    corner(&[0, 1, 0]),
                    corner(&[0, 0, 1]),
                    corner(&[1, 0, 1]),
                    corner(&[1, 1, 1]),
                    corner(&[0, 1, 1]),
                ]],
                ElementKind::Tet4 => {
                    // Kuhn: the 6 paths from (0,0,0) to (1,1,1) along the axes
                    let perms = [
                        [0, 1, 2],
                        [0, 2, 1],
                        [1, 0, 2],
                        [1, 2, 0],
                        [2, 0, 1],
                        [2, 1, 0],
                    ];
                    perms
                        .iter()
                        .map(|p| {
                            let mut o = [0usize; 3];
                            let mut v = vec![corner(&o)];
                            for &k in p {
                                o[k] = 1;
                                v.push(corner(&o));
                            }
                            v
                        })
                        .collect()
                }
            };
            blocks.entry(tag(&c)).or_default().extend(list);
        }
        let ty = match kind {
            ElementKind::Tri3 => 2,
            ElementKind::Quad4 => 3,
            ElementKind::Tet4 => 4,
            ElementKind::Hex8 => 5,
        };
        let mut s = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
        s += "$PhysicalNames\n2\n";
        s += &format!("{d} 1 \"soil\"\n{d} 2 \"charge\"\n$EndPhysicalNames\n");
        s += "$Entities\n";
        let ents: Vec<i64> = blocks.keys().copied().collect();
        let counts = if d == 3 {
            [0, 0, 0, ents.len()]
        } else {
            [0, 0, ents.len(), 0]
        };
        s += &format!("{} {} {} {}\n", counts[0], counts[1], counts[2], counts[3]);
        for &t in &ents {
            // entity tag 10 + t, physical tag t, no bounding entities
            s += &format!("{} 0 0 0 1 1 1 1 {t} 0\n", 10 + t);
        }
        s += "$EndEntities\n$Nodes\n";
        s += &format!(
            "1 {} 1 {}\n{d} 1 0 {}\n",
            nodes.len(),
            nodes.len(),
            nodes.len()
        );
        for (id, _) in &nodes {
            s += &format!("{id}\n");
        }
        for (_, x) in &nodes {
            s += &format!("{:.17e} {:.17e} {:.17e}\n", x[0], x[1], x[2]);
        }
        s += "$EndNodes\n$Elements\n";
        let ne: usize = blocks.values().map(|v| v.len()).sum();
        s += &format!("{} {ne} 1 {ne}\n", blocks.len());
        let mut id = 1;
        for (t, list) in &blocks {
            s += &format!("{d} {} {ty} {}\n", 10 + t, list.len());
            for e in list {
                s += &id.to_string();
                for v in e {
                    s += &format!(" {v}");
                }
                s += "\n";
                id += 1;
            }
        }
        s += "$EndElements\n";
        s
    }
}

#[cfg(test)]
mod tests {
    use super::testmesh::grid_msh;
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// A deterministic pseudo-random number in [-1, 1) from a node index.
    fn jitter(i: &[usize], salt: usize) -> f64 {
        let mut z: u64 = 0x9E37_79B9_7F4A_7C15 ^ salt as u64;
        for &k in i {
            z = (z ^ k as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z ^= z >> 31;
        }
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Moves the interior nodes by up to 0.25 h per axis: a non-affine mesh of the same box.
    fn distort(n: &[usize], h: f64) -> impl Fn(&[usize], [f64; 3]) -> [f64; 3] + '_ {
        move |i, mut x| {
            if i.iter().zip(n).all(|(&a, &m)| a > 0 && a < m) {
                for k in 0..i.len() {
                    x[k] += 0.25 * h * jitter(i, k);
                }
            }
            x
        }
    }

    fn parse(text: &str) -> Mesh {
        Mesh::parse_msh("test.msh", text).unwrap()
    }

    fn check_volumes(n: &[usize], h: f64, kind: ElementKind, distorted: bool) -> Mesh {
        let text = if distorted {
            grid_msh(n, h, kind, |_| 1, distort(n, h))
        } else {
            grid_msh(n, h, kind, |_| 1, |_, x| x)
        };
        let m = parse(&text);
        assert_eq!(m.dim, n.len());
        let exact: f64 = n.iter().map(|&k| k as f64 * h).product();
        let pv: f64 = m
            .particles(|_| true, SharedNodes::Majority)
            .iter()
            .map(|p| p.volume)
            .sum();
        assert!(
            rel(m.volume(), exact) < 1e-12,
            "{kind:?}: {} vs {exact}",
            m.volume()
        );
        assert!(rel(pv, exact) < 1e-12, "{kind:?}: nodes {pv} vs {exact}");
        m
    }

    #[test]
    fn node_volumes_sum_to_the_mesh_volume() {
        check_volumes(&[4, 3, 5], 0.1, ElementKind::Hex8, false);
        check_volumes(&[4, 3, 5], 0.1, ElementKind::Tet4, false);
        check_volumes(&[6, 4], 0.2, ElementKind::Quad4, false);
        check_volumes(&[6, 4], 0.2, ElementKind::Tri3, false);
        // distorted (non-affine) elements: the box is unchanged, so the volume is exact
        let m = check_volumes(&[4, 4, 4], 0.5, ElementKind::Hex8, true);
        // really non-affine: the element volumes differ from h³
        let spread = m
            .elements
            .iter()
            .map(|e| (m.element_volume(e) - 0.125).abs())
            .fold(0.0, f64::max);
        assert!(spread > 0.01, "{spread}");
        check_volumes(&[4, 4, 4], 0.5, ElementKind::Tet4, true);
        check_volumes(&[5, 5], 0.5, ElementKind::Quad4, true);
        check_volumes(&[5, 5], 0.5, ElementKind::Tri3, true);
    }

    #[test]
    fn distorted_hex_volume_is_the_integral_of_det_j() {
        // one strongly non-affine hex: 2×2×2 Gauss against a fine midpoint rule of det J
        let x: Vec<[f64; 3]> = vec![
            [0.0, 0.0, 0.0],
            [1.2, 0.1, 0.0],
            [1.0, 1.1, 0.2],
            [-0.1, 0.9, 0.0],
            [0.1, 0.0, 1.0],
            [1.0, -0.2, 1.3],
            [1.3, 1.2, 0.9],
            [0.0, 1.0, 1.1],
        ];
        let hex = Element {
            kind: ElementKind::Hex8,
            nodes: (0..8).collect(),
            tag: 0,
        };
        let v = element_volume(&x, &hex);
        let mut fine = 0.0;
        let m = 40;
        let w = 2.0 / m as f64;
        for a in 0..m {
            for b in 0..m {
                for c in 0..m {
                    let q = [
                        -1.0 + (a as f64 + 0.5) * w,
                        -1.0 + (b as f64 + 0.5) * w,
                        -1.0 + (c as f64 + 0.5) * w,
                    ];
                    fine += jac_det(&x, q) * w * w * w;
                }
            }
        }
        // midpoint rule error O(w²) on a polynomial; 2×2×2 Gauss is exact
        assert!(rel(v, fine) < 1e-3, "{v} vs {fine}");
        assert!((v - 1.0).abs() > 0.05, "not a trivial hex: {v}");
    }

    fn jac_det(x: &[[f64; 3]], q: [f64; 3]) -> f64 {
        let mut j = [[0.0; 3]; 3];
        for (a, xa) in HEX8_XI.iter().enumerate() {
            let f = [1.0 + xa[0] * q[0], 1.0 + xa[1] * q[1], 1.0 + xa[2] * q[2]];
            let dn = [
                0.125 * xa[0] * f[1] * f[2],
                0.125 * xa[1] * f[0] * f[2],
                0.125 * xa[2] * f[0] * f[1],
            ];
            for k in 0..3 {
                for c in 0..3 {
                    j[k][c] += dn[k] * x[a][c];
                }
            }
        }
        det3(j[0], j[1], j[2])
    }

    #[test]
    fn uniform_hex_node_volumes_and_spacing() {
        let h = 0.003;
        let m = parse(&grid_msh(&[4, 4, 4], h, ElementKind::Hex8, |_| 1, |_, x| x));
        let ps = m.particles(|_| true, SharedNodes::Majority);
        assert_eq!(ps.len(), 125);
        let h3 = h * h * h;
        let at = |x: f64, y: f64, z: f64| {
            ps.iter()
                .find(|p| {
                    (p.x[0] - x).abs() < 1e-12
                        && (p.x[1] - y).abs() < 1e-12
                        && (p.x[2] - z).abs() < 1e-12
                })
                .unwrap()
        };
        let interior = at(2.0 * h, 2.0 * h, 2.0 * h);
        let corner = at(0.0, 0.0, 0.0);
        let edge = at(h, 0.0, 0.0);
        let face = at(h, h, 0.0);
        assert!(rel(interior.volume, h3) < 1e-12);
        assert!(rel(corner.volume, h3 / 8.0) < 1e-12);
        assert!(rel(edge.volume, h3 / 4.0) < 1e-12);
        assert!(rel(face.volume, h3 / 2.0) < 1e-12);
        // the local element size, boundary nodes included
        for p in &ps {
            assert!(rel(p.spacing, h) < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn tags_pick_the_shared_node_owner() {
        // 4×4×4 cells, the middle 2×2×2 tagged 2
        let mid = |c: &[usize]| {
            if c.iter().all(|&k| k == 1 || k == 2) {
                2
            } else {
                1
            }
        };
        let m = parse(&grid_msh(&[4, 4, 4], 1.0, ElementKind::Hex8, mid, |_, x| x));
        assert_eq!(m.tags(), vec![1, 2]);
        assert_eq!(m.tag_of_name("charge"), Some(2));
        assert_eq!(m.tag_of_name("soil"), Some(1));
        let count = |rule| tag_counts(&m.particles(|_| true, rule));
        // highest: the 3³ charge nodes, boundary included
        assert_eq!(count(SharedNodes::Highest)[&2], 27);
        assert_eq!(count(SharedNodes::Highest)[&1], 125 - 27);
        // lowest / majority: only the centre node is inside the charge
        assert_eq!(count(SharedNodes::Lowest)[&2], 1);
        assert_eq!(count(SharedNodes::Majority)[&2], 1);
        // selecting tag 2 alone: its 27 nodes with their share of the charge volume only
        let only = m.particles(|t| t == 2, SharedNodes::Majority);
        assert_eq!(only.len(), 27);
        let v: f64 = only.iter().map(|p| p.volume).sum();
        assert!(rel(v, 8.0) < 1e-12);
    }

    #[test]
    fn majority_rule_follows_the_volume() {
        // 2D: 4×4 quads, the lower-left 3×3 block tagged 2 — node (1,1) is inside; node (3,1)
        // has 2 of 4 cells tagged 2 (tie → lowest = 1), node (3,3) 1 of 4 → 1, (2,3) → tie
        let t = |c: &[usize]| if c[0] < 3 && c[1] < 3 { 2 } else { 1 };
        let m = parse(&grid_msh(&[4, 4], 1.0, ElementKind::Quad4, t, |_, x| x));
        let ps = m.particles(|_| true, SharedNodes::Majority);
        let tag_at = |x: f64, y: f64| ps.iter().find(|p| p.x[0] == x && p.x[1] == y).unwrap().tag;
        assert_eq!(tag_at(1.0, 1.0), 2);
        assert_eq!(tag_at(3.0, 1.0), 1);
        assert_eq!(tag_at(3.0, 3.0), 1);
        // boundary node (3, 0): cells (2,0) tagged 2 and (3,0) tagged 1, equal shares → 1
        assert_eq!(tag_at(3.0, 0.0), 1);
        // corner node (0, 0): one cell, tagged 2
        assert_eq!(tag_at(0.0, 0.0), 2);
    }

    #[test]
    fn lower_dimensional_elements_are_ignored() {
        let mut text = grid_msh(&[2, 2, 2], 1.0, ElementKind::Hex8, |_| 1, |_, x| x);
        // add a block of two boundary quads and one line on the surface z = 0
        text = text.replace(
            "$Elements\n1 8 1 8\n",
            "$Elements\n3 11 1 11\n2 5 3 2\n100 1 2 5 4\n101 2 3 6 5\n1 7 1 1\n102 1 2\n",
        );
        let m = parse(&text);
        assert_eq!(m.dim, 3);
        assert_eq!(m.elements.len(), 8);
        assert!(rel(m.volume(), 8.0) < 1e-12);
    }

    #[test]
    fn vtu_and_legacy_vtk_are_read() {
        use vtkio::model::*;
        // two hexes (tag 3 and 7) in x, a unit cube each, as a .vtu through vtkio
        let mut pts = Vec::new();
        for z in 0..2 {
            for y in 0..2 {
                for x in 0..3 {
                    pts.extend([x as f64, y as f64, z as f64]);
                }
            }
        }
        let id = |x: u64, y: u64, z: u64| z * 6 + y * 3 + x;
        let hex = |x: u64| {
            vec![
                id(x, 0, 0),
                id(x + 1, 0, 0),
                id(x + 1, 1, 0),
                id(x, 1, 0),
                id(x, 0, 1),
                id(x + 1, 0, 1),
                id(x + 1, 1, 1),
                id(x, 1, 1),
            ]
        };
        let mut conn = hex(0);
        conn.extend(hex(1));
        let vtk = Vtk {
            version: Version::new_xml(1, 0),
            byte_order: ByteOrder::LittleEndian,
            title: String::new(),
            file_path: None,
            data: DataSet::inline(UnstructuredGridPiece {
                points: IOBuffer::F64(pts),
                cells: Cells {
                    cell_verts: VertexNumbers::XML {
                        connectivity: conn,
                        offsets: vec![8, 16],
                    },
                    types: vec![CellType::Hexahedron; 2],
                },
                data: Attributes {
                    point: vec![],
                    cell: vec![Attribute::DataArray(DataArray {
                        name: "material".into(),
                        elem: ElementType::Scalars {
                            num_comp: 1,
                            lookup_table: None,
                        },
                        data: IOBuffer::I32(vec![3, 7]),
                    })],
                },
            }),
        };
        let dir = std::env::temp_dir().join(format!("pdsph-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("two.vtu");
        vtk.export(&path).unwrap();
        let m = Mesh::read(&path, None).unwrap();
        assert_eq!(m.dim, 3);
        assert_eq!(m.nodes.len(), 12);
        assert_eq!(m.tags(), vec![3, 7]);
        assert!(rel(m.volume(), 2.0) < 1e-12);
        let ps = m.particles(|_| true, SharedNodes::Highest);
        assert_eq!(tag_counts(&ps)[&7], 8);
        assert_eq!(tag_counts(&ps)[&3], 4);
        // a named array that is absent is an error naming it
        let e = Mesh::read(&path, Some("zone")).unwrap_err().to_string();
        assert!(e.contains("two.vtu") && e.contains("zone"), "{e}");

        // legacy ASCII: two triangles making the unit square, tags from CellEntityIds
        let legacy = "# vtk DataFile Version 2.0\nsquare\nASCII\nDATASET UNSTRUCTURED_GRID\n\
            POINTS 4 double\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
            CELLS 3 10\n3 0 1 2\n3 0 2 3\n1 0\nCELL_TYPES 3\n5\n5\n1\n\
            CELL_DATA 3\nSCALARS CellEntityIds int 1\nLOOKUP_TABLE default\n4\n5\n6\n";
        let lpath = dir.join("square.vtk");
        std::fs::write(&lpath, legacy).unwrap();
        let m = Mesh::read(&lpath, None).unwrap();
        assert_eq!(m.dim, 2);
        assert_eq!(m.elements.len(), 2);
        assert_eq!(m.tags(), vec![4, 5]);
        assert!(rel(m.volume(), 1.0) < 1e-12);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn malformed_msh_names_the_file_and_line() {
        let good = grid_msh(&[2, 2, 2], 1.0, ElementKind::Hex8, |_| 1, |_, x| x);
        let cases = [
            (good.replace("4.1 0 8", "2.2 0 8"), "version 2.2"),
            (good.replace("4.1 0 8", "4.1 1 8"), "binary"),
            (
                good.replacen("0.00000000000000000e0", "zero", 1),
                "found \"zero\"",
            ),
            (
                good.replace("$EndNodes", "$EndNode"),
                "$Nodes has no $EndNodes",
            ),
            (good.replace("\n1 1 10 ", "\n1 99 10 "), "node tag 99"),
            (good.replace(" 5 8\n", " 9 8\n"), "element type 9"),
            (good.replace(" 5 8\n", " 77 8\n"), "unknown element type 77"),
            (
                good.replace("$Elements\n1 8", "$Elements\n1 9"),
                "announces 9",
            ),
        ];
        for (text, want) in cases {
            assert_ne!(text, good, "{want}: the edit did not apply");
            let e = Mesh::parse_msh("bad.msh", &text).unwrap_err().to_string();
            assert!(e.starts_with("bad.msh: "), "{e}");
            assert!(e.contains(want), "{want:?} not in {e:?}");
        }
        let e = Mesh::parse_msh("bad.msh", &good.replace("1.00000000000000000e0 0", "1e0 x"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line ") && e.contains("($Nodes)"), "{e}");
    }

    /// A tiny xorshift generator (no dependency).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
    }

    #[test]
    fn garbled_input_never_panics() {
        let msh = grid_msh(
            &[2, 2, 2],
            1.0,
            ElementKind::Hex8,
            |c| 1 + c[0] as i64,
            |_, x| x,
        );
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let mut errors = 0;
        let mut runs = 0;
        // truncations at every 7th byte
        for cut in (0..msh.len()).step_by(7) {
            runs += 1;
            if Mesh::parse_msh("t.msh", &msh[..cut]).is_err() {
                errors += 1;
            }
        }
        assert!(
            errors >= runs - 2,
            "{errors} of {runs} truncations accepted"
        );
        // byte and token garbling
        let tokens: Vec<&str> = msh.split_inclusive(char::is_whitespace).collect();
        for _ in 0..3000 {
            let mut t: Vec<String> = tokens.iter().map(|s| s.to_string()).collect();
            for _ in 0..1 + rng.next() % 4 {
                let i = (rng.next() % t.len() as u64) as usize;
                match rng.next() % 5 {
                    0 => t[i] = format!("{} ", rng.next() as i64),
                    1 => t[i] = "-1 ".into(),
                    2 => t[i] = "99999999999 ".into(),
                    3 => t[i].clear(),
                    _ => t[i] = "nan ".into(),
                }
            }
            let s: String = t.concat();
            let _ = Mesh::parse_msh("g.msh", &s);
        }
        // random bytes, and random bytes after a valid header, through every reader
        for k in 0..500 {
            let len = (rng.next() % 600) as usize;
            let mut b: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            if k % 3 == 1 {
                b.splice(
                    0..0,
                    b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n"
                        .iter()
                        .copied(),
                );
            }
            if k % 3 == 2 {
                b.splice(
                    0..0,
                    b"# vtk DataFile Version 2.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                        .iter()
                        .copied(),
                );
            }
            assert!(Mesh::parse_msh("r.msh", &String::from_utf8_lossy(&b)).is_err());
            assert!(Mesh::parse_vtk("r.vtu", &b, None).is_err());
        }
    }

    #[test]
    fn garbled_vtu_never_panics() {
        let legacy = "# vtk DataFile Version 2.0\nsquare\nASCII\nDATASET UNSTRUCTURED_GRID\n\
            POINTS 4 double\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
            CELLS 2 8\n3 0 1 2\n3 0 2 3\nCELL_TYPES 2\n5\n5\n";
        assert!(Mesh::parse_vtk("ok.vtk", legacy.as_bytes(), None).is_ok());
        let mut rng = Rng(42);
        for cut in 0..legacy.len() {
            let _ = Mesh::parse_vtk("t.vtk", &legacy.as_bytes()[..cut], None);
        }
        let xml = r#"<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian"><UnstructuredGrid><Piece NumberOfPoints="4" NumberOfCells="1"><Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0 0 0 1</DataArray></Points><Cells><DataArray type="Int64" Name="connectivity" format="ascii">0 1 2 3</DataArray><DataArray type="Int64" Name="offsets" format="ascii">4</DataArray><DataArray type="UInt8" Name="types" format="ascii">10</DataArray></Cells></Piece></UnstructuredGrid></VTKFile>"#;
        let m = Mesh::parse_vtk("ok.vtu", xml.as_bytes(), None).unwrap();
        assert!(rel(m.volume(), 1.0 / 6.0) < 1e-12);
        for cut in 0..xml.len() {
            let _ = Mesh::parse_vtk("t.vtu", &xml.as_bytes()[..cut], None);
        }
        for _ in 0..2000 {
            let mut b = xml.as_bytes().to_vec();
            for _ in 0..1 + rng.next() % 3 {
                let i = (rng.next() % b.len() as u64) as usize;
                b[i] = b"0123456789 -x\"<>/"[(rng.next() % 17) as usize];
            }
            let _ = Mesh::parse_vtk("g.vtu", &b, None);
        }
        // the tet's connectivity pointing past the points
        let bad = xml.replace(">0 1 2 3<", ">0 1 2 9<");
        let e = Mesh::parse_vtk("bad.vtu", bad.as_bytes(), None)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("bad.vtu: ") && e.contains("node #9"), "{e}");
    }
}
