//! The VTK reader ([`Mesh::parse_vtk`]): XML UnstructuredGrid `.vtu` and legacy `.vtk`
//! unstructured grids through vtkio.

use super::{err, Element, ElementKind, Mesh};
use crate::error::Result;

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
