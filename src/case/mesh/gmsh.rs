//! The Gmsh `.msh` version 4.1 ASCII reader ([`Mesh::parse_msh`]).

use super::{err, Element, ElementKind, Mesh, MAX_ITEMS};
use crate::error::{Error, Result};
use std::collections::HashMap;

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
