//! Tests of the mesh readers and of the node particles.

use super::*;
use testmesh::grid_msh;

/// Test helpers: structured meshes written as Gmsh 4.1 text (so the tests go through the
/// reader).
#[cfg(test)]
pub(crate) mod testmesh {
    use crate::case::mesh::ElementKind;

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
