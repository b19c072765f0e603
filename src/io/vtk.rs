//! Particle frames as compressed VTK XML UnstructuredGrid files (`.vtu`) and ParaView `.pvd`
//! time series.
//!
//! Each particle is a `VTK_VERTEX` cell; every field is point data. Arrays are written inline
//! as base64 binary with a `UInt64` header, compressed in 32 KiB blocks by zlib
//! (`compressor="vtkZLibDataCompressor"`, the default) or LZ4 (`vtkLZ4DataCompressor`), or
//! not compressed ([`Compression`]); ParaView's "XML Unstructured Grid Reader" and VTK's
//! `vtkXMLUnstructuredGridReader` read all three (`python/tests/vtk_reader_check.py`).
//! The frame time is stored as the VTK field-data array `TimeValue`, which ParaView shows as
//! the dataset time when a single file is opened.

use super::atomic::write_atomic;
use super::OutputError;
use std::path::Path;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataArray, DataSet, ElementType, Piece,
    UnstructuredGridPiece, Version, VertexNumbers,
};
use vtkio::xml::Compressor;
use vtkio::{IOBuffer, Vtk};

/// zlib level used for `.vtu` arrays (1 = fastest … 9 = smallest): 1, which on a frame of the
/// running TNT cube writes 6.86 MB in 152 ms against 6.28 MB in 364 ms at level 6
/// (`examples/frame_write.rs`, BENCHMARKS.md "Frames").
const ZLIB_LEVEL: u32 = 1;

/// How the arrays of a `.vtu` file are compressed (`[output] compression`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// zlib at level 1 (`vtkZLibDataCompressor`), the default.
    #[default]
    Zlib,
    /// LZ4 block compression (`vtkLZ4DataCompressor`; VTK 8.0 and ParaView 5.4 or later).
    Lz4,
    /// Uncompressed: the base64 of the raw bytes.
    None,
}

impl Compression {
    fn compressor(self) -> Compressor {
        match self {
            Compression::Zlib => Compressor::ZLib,
            Compression::Lz4 => Compressor::LZ4,
            Compression::None => Compressor::None,
        }
    }
}

/// Values of one per-point field, stored in the given precision.
#[derive(Clone, Debug, PartialEq)]
pub enum FieldData {
    /// Single precision (`Float32` in the file).
    F32(Vec<f32>),
    /// Double precision (`Float64` in the file).
    F64(Vec<f64>),
    /// 32-bit integers (`Int32` in the file), e.g. ids, flags, material tags.
    I32(Vec<i32>),
}

impl FieldData {
    /// Number of stored values (`components * npoints`).
    pub fn len(&self) -> usize {
        match self {
            FieldData::F32(v) => v.len(),
            FieldData::F64(v) => v.len(),
            FieldData::I32(v) => v.len(),
        }
    }

    /// `true` when no values are stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn to_io_buffer(&self) -> IOBuffer {
        match self {
            FieldData::F32(v) => IOBuffer::F32(v.clone()),
            FieldData::F64(v) => IOBuffer::F64(v.clone()),
            FieldData::I32(v) => IOBuffer::I32(v.clone()),
        }
    }
}

/// One named per-point field. `data.len() == components * npoints`, interleaved per point
/// (`x0 y0 z0 x1 y1 z1 …`). Three components are shown by ParaView as a vector, nine as a
/// tensor (row-major `xx xy xz yx … zz`).
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// Array name as shown in ParaView.
    pub name: String,
    /// Components per point (1 scalar, 3 vector, 9 tensor, or any other count).
    pub components: usize,
    /// The values.
    pub data: FieldData,
}

impl Field {
    /// A field from its parts.
    pub fn new(name: impl Into<String>, components: usize, data: FieldData) -> Self {
        Field {
            name: name.into(),
            components,
            data,
        }
    }
}

/// One output frame: particle positions, their fields, and the simulation time.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Frame {
    /// Particle positions.
    pub points: Vec<[f64; 3]>,
    /// Per-point fields.
    pub fields: Vec<Field>,
    /// Simulation time of the frame (seconds).
    pub time: f64,
}

impl Frame {
    /// Checks that every field has a name, at least one component, the right length, and
    /// that names are unique.
    fn validate(&self) -> Result<(), String> {
        let n = self.points.len();
        for (i, f) in self.fields.iter().enumerate() {
            if f.name.is_empty() {
                return Err(format!("field #{i} has an empty name"));
            }
            if f.components == 0 {
                return Err(format!("field '{}' has zero components", f.name));
            }
            if f.data.len() != f.components * n {
                return Err(format!(
                    "field '{}' has {} values, expected {} components x {} points = {}",
                    f.name,
                    f.data.len(),
                    f.components,
                    n,
                    f.components * n
                ));
            }
            if self.fields[..i].iter().any(|g| g.name == f.name) {
                return Err(format!("field name '{}' is used twice", f.name));
            }
        }
        Ok(())
    }
}

/// Builds the vtkio model of `frame`.
fn to_model(frame: &Frame, f32_points: bool) -> Vtk {
    let n = frame.points.len();
    let points = if f32_points {
        IOBuffer::F32(
            frame
                .points
                .iter()
                .flat_map(|p| p.map(|c| c as f32))
                .collect(),
        )
    } else {
        IOBuffer::F64(frame.points.iter().flatten().copied().collect())
    };
    let cells = Cells {
        cell_verts: VertexNumbers::XML {
            connectivity: (0..n as u64).collect(),
            offsets: (1..=n as u64).collect(),
        },
        types: vec![CellType::Vertex; n],
    };
    let point_attrs = frame
        .fields
        .iter()
        .map(|f| {
            let elem = match f.components {
                3 => ElementType::Vectors,
                9 => ElementType::Tensors,
                c => ElementType::Generic(c as u32),
            };
            Attribute::DataArray(DataArray {
                name: f.name.clone(),
                elem,
                data: f.data.to_io_buffer(),
            })
        })
        .collect();
    Vtk {
        version: Version::new_xml(1, 0),
        title: String::new(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::UnstructuredGrid {
            meta: None,
            pieces: vec![Piece::Inline(Box::new(UnstructuredGridPiece {
                points,
                cells,
                data: Attributes {
                    point: point_attrs,
                    cell: Vec::new(),
                },
            }))],
        },
    }
}

/// Serializes `frame` to the bytes of a `.vtu` file.
fn encode_vtu(
    frame: &Frame,
    f32_points: bool,
    compression: Compression,
) -> Result<Vec<u8>, String> {
    frame.validate()?;
    let xml = to_model(frame, f32_points)
        .try_into_xml_format(compression.compressor(), ZLIB_LEVEL)
        .map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    xml.write(&mut bytes).map_err(|e| e.to_string())?;
    patch_xml(bytes, frame.time, frame.points.len())
}

/// Position just after the first occurrence of `tag` in `bytes`.
fn find_after(bytes: &[u8], tag: &[u8]) -> Option<usize> {
    bytes
        .windows(tag.len())
        .position(|w| w == tag)
        .map(|p| p + tag.len())
}

/// Patches vtkio's output: adds `<FieldData>` with the `TimeValue` array right after the
/// `<UnstructuredGrid>` tag (vtkio's model has no dataset field data), and for an empty frame
/// writes the `NumberOfPoints="0" NumberOfCells="0"` that vtkio omits but VTK requires.
fn patch_xml(mut bytes: Vec<u8>, time: f64, npoints: usize) -> Result<Vec<u8>, String> {
    if npoints == 0 {
        const EMPTY_PIECE: &[u8] = b"<Piece>";
        if let Some(end) = find_after(&bytes, EMPTY_PIECE) {
            let start = end - EMPTY_PIECE.len();
            bytes.splice(
                start..end,
                b"<Piece NumberOfPoints=\"0\" NumberOfCells=\"0\">"
                    .iter()
                    .copied(),
            );
        }
    }
    let at = find_after(&bytes, b"<UnstructuredGrid>")
        .ok_or_else(|| "internal error: no <UnstructuredGrid> tag in vtkio output".to_string())?;
    let time = if time.is_finite() { time } else { 0.0 };
    let field_data = format!(
        "<FieldData><DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" \
         format=\"ascii\">{time:e}</DataArray></FieldData>"
    );
    bytes.splice(at..at, field_data.bytes());
    bytes.push(b'\n');
    Ok(bytes)
}

/// Reads the `TimeValue` field-data entry written by [`write_vtu`], if any.
fn extract_time_value(text: &str) -> Option<f64> {
    let fd_start = text.find("<FieldData")?;
    let fd_end = fd_start + text[fd_start..].find("</FieldData>")?;
    let fd = &text[fd_start..fd_end];
    let name_at = fd.find("Name=\"TimeValue\"")?;
    let content_start = name_at + fd[name_at..].find('>')? + 1;
    let content_end = content_start + fd[content_start..].find('<')?;
    fd[content_start..content_end]
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Writes `frame` as a VTK XML UnstructuredGrid (`.vtu`) file, atomically, its arrays
/// compressed as `compression` says.
///
/// Points are stored as `Float32` when `f32_points` is set (half the size, ~7 digits), else
/// `Float64`. Fails when a field's length is not `components * npoints`, when a name is empty
/// or repeated, or when the file cannot be written.
pub fn write_vtu(
    path: &Path,
    frame: &Frame,
    f32_points: bool,
    compression: Compression,
) -> Result<(), OutputError> {
    let bytes = encode_vtu(frame, f32_points, compression)
        .map_err(|m| OutputError::format("write", path, m))?;
    write_atomic(path, |w| w.write_all(&bytes))
}

fn points_from_buffer(buf: IOBuffer) -> Option<Vec<[f64; 3]>> {
    let flat: Vec<f64> = match buf {
        IOBuffer::F64(v) => v,
        IOBuffer::F32(v) => v.into_iter().map(f64::from).collect(),
        other => other.cast_into::<f64>()?,
    };
    let triples = flat.chunks_exact(3);
    if !triples.remainder().is_empty() {
        return None;
    }
    Some(triples.map(|c| [c[0], c[1], c[2]]).collect())
}

fn field_data_from_buffer(buf: IOBuffer) -> Result<FieldData, String> {
    Ok(match buf {
        IOBuffer::F32(v) => FieldData::F32(v),
        IOBuffer::F64(v) => FieldData::F64(v),
        IOBuffer::I32(v) => FieldData::I32(v),
        other => match other.cast_into::<f64>() {
            Some(v) => FieldData::F64(v),
            None => return Err(format!("unsupported array type {:?}", other.scalar_type())),
        },
    })
}

/// Reads a `.vtu` file (as written by [`write_vtu`], or any single-piece serial
/// UnstructuredGrid): the points, every point-data array and the `TimeValue` (0 if absent).
///
/// `Float32`, `Float64` and `Int32` arrays keep their type; other numeric types are widened to
/// `Float64`. Cells are not returned.
pub fn read_vtu(path: &Path) -> Result<Frame, OutputError> {
    let bytes = std::fs::read(path).map_err(|e| OutputError::io("read", path, e))?;
    let bad = |m: String| OutputError::format("read", path, m);
    let time = std::str::from_utf8(&bytes)
        .ok()
        .and_then(extract_time_value)
        .unwrap_or(0.0);
    let vtk = Vtk::parse_xml(&bytes[..]).map_err(|e| bad(e.to_string()))?;
    let pieces = match vtk.data {
        DataSet::UnstructuredGrid { pieces, .. } => pieces,
        _ => return Err(bad("not an UnstructuredGrid file".into())),
    };
    if pieces.len() != 1 {
        return Err(bad(format!("expected 1 piece, found {}", pieces.len())));
    }
    let piece = match pieces.into_iter().next() {
        Some(Piece::Inline(p)) => *p,
        _ => return Err(bad("the piece is not stored inline".into())),
    };
    let points =
        points_from_buffer(piece.points).ok_or_else(|| bad("unreadable point array".into()))?;
    let n = points.len();
    let mut fields = Vec::new();
    for attr in piece.data.point {
        if let Attribute::DataArray(a) = attr {
            let components = a.elem.num_comp() as usize;
            let data =
                field_data_from_buffer(a.data).map_err(|m| bad(format!("{}: {m}", a.name)))?;
            if components == 0 || data.len() != components * n {
                return Err(bad(format!(
                    "array '{}' has {} values for {components} components x {n} points",
                    a.name,
                    data.len()
                )));
            }
            fields.push(Field {
                name: a.name,
                components,
                data,
            });
        }
    }
    Ok(Frame {
        points,
        fields,
        time,
    })
}

impl Frame {
    /// The frame of the points with `keep[i]` (fields cut alike).
    pub fn select(&self, keep: &[bool]) -> Frame {
        assert_eq!(keep.len(), self.points.len());
        fn pick<X: Clone>(v: &[X], c: usize, keep: &[bool]) -> Vec<X> {
            v.chunks(c.max(1))
                .zip(keep)
                .filter(|(_, &k)| k)
                .flat_map(|(x, _)| x.iter().cloned())
                .collect()
        }
        Frame {
            points: pick(&self.points, 1, keep),
            fields: self
                .fields
                .iter()
                .map(|f| {
                    let c = f.components;
                    let data = match &f.data {
                        FieldData::F32(v) => FieldData::F32(pick(v, c, keep)),
                        FieldData::F64(v) => FieldData::F64(pick(v, c, keep)),
                        FieldData::I32(v) => FieldData::I32(pick(v, c, keep)),
                    };
                    Field::new(f.name.clone(), c, data)
                })
                .collect(),
            time: self.time,
        }
    }
}

/// The parallel `.pvtu` file of a frame split into `pieces` (`.vtu` files relative to the
/// `.pvtu`'s directory, each written by [`write_vtu`] from a [`Frame::select`] of `frame`):
/// ParaView opens it as one dataset with every field.
pub fn pvtu_xml(frame: &Frame, pieces: &[String], f32_points: bool) -> String {
    let ty = |d: &FieldData| match d {
        FieldData::F32(_) => "Float32",
        FieldData::F64(_) => "Float64",
        FieldData::I32(_) => "Int32",
    };
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n\
         <VTKFile type=\"PUnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         \x20 <PUnstructuredGrid GhostLevel=\"0\">\n\
         \x20   <PPointData>\n",
    );
    for f in &frame.fields {
        s.push_str(&format!(
            "      <PDataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\"/>\n",
            ty(&f.data),
            xml_escape(&f.name),
            f.components
        ));
    }
    s.push_str(&format!(
        "    </PPointData>\n    <PPoints>\n      <PDataArray type=\"{}\" NumberOfComponents=\"3\"/>\n    </PPoints>\n",
        if f32_points { "Float32" } else { "Float64" }
    ));
    for p in pieces {
        s.push_str(&format!("    <Piece Source=\"{}\"/>\n", xml_escape(p)));
    }
    s.push_str("  </PUnstructuredGrid>\n</VTKFile>\n");
    s
}

/// A ParaView collection (`.pvd`): the list of frame files with their times, so ParaView
/// opens the whole series with a time slider.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PvdSeries {
    entries: Vec<(f64, String)>,
}

impl PvdSeries {
    /// An empty series.
    pub fn new() -> Self {
        PvdSeries::default()
    }

    /// Adds a frame at `time`, with its file name relative to the `.pvd` file's directory
    /// (e.g. `frames/frame_000010.vtu`; use `/` as separator).
    pub fn push(&mut self, time: f64, relative_file_name: impl Into<String>) {
        self.entries.push((time, relative_file_name.into()));
    }

    /// The frames added so far, in order.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// `true` when no frame was added.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The `.pvd` XML text. Times are printed with round-trip precision.
    pub fn to_xml(&self) -> String {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n\
             <VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n\
             \x20 <Collection>\n",
        );
        for (t, file) in &self.entries {
            s.push_str(&format!(
                "    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
                xml_escape(file)
            ));
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        s
    }

    /// Writes the collection to `path` atomically (rewrite it after every frame so that an
    /// interrupted run still has a usable series).
    pub fn write(&self, path: &Path) -> Result<(), OutputError> {
        let xml = self.to_xml();
        write_atomic(path, |w| w.write_all(xml.as_bytes()))
    }
}

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_util::TempDir;

    fn test_frame(n: usize) -> Frame {
        let points = (0..n)
            .map(|i| {
                let t = i as f64;
                [0.1 * t, (0.37 * t).sin(), 1.0 / (1.0 + t) + 1e-12 * t]
            })
            .collect();
        let f32s = |c: usize| -> Vec<f32> {
            (0..c * n)
                .map(|k| (k as f32 * 0.731).sin() * 1e3 + 1e-4)
                .collect()
        };
        let f64s = |c: usize| -> Vec<f64> {
            (0..c * n)
                .map(|k| (k as f64 * 0.113).cos() * std::f64::consts::PI + 1e-15 * k as f64)
                .collect()
        };
        let i32s = |c: usize| -> Vec<i32> {
            (0..c * n)
                .map(|k| (k as i32).wrapping_mul(7919) - 123_456)
                .collect()
        };
        let mut fields = Vec::new();
        for c in [1usize, 3, 9] {
            fields.push(Field::new(format!("f32_{c}"), c, FieldData::F32(f32s(c))));
            fields.push(Field::new(format!("f64_{c}"), c, FieldData::F64(f64s(c))));
            fields.push(Field::new(format!("i32_{c}"), c, FieldData::I32(i32s(c))));
        }
        Frame {
            points,
            fields,
            time: 2.0e-5 / 3.0,
        }
    }

    #[test]
    fn vtu_roundtrip_1000_points_all_types() {
        let dir = TempDir::new("vtu-roundtrip");
        let frame = test_frame(1000);
        let path = dir.0.join("frame_000000.vtu");
        write_vtu(&path, &frame, false, Compression::Zlib).unwrap();
        let back = read_vtu(&path).unwrap();
        assert_eq!(back.points.len(), 1000);
        assert_eq!(back.points, frame.points);
        assert_eq!(back.fields.len(), frame.fields.len());
        for (a, b) in frame.fields.iter().zip(&back.fields) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.components, b.components, "{}", a.name);
            assert_eq!(a.data, b.data, "{}", a.name);
        }
        assert_eq!(back.time, frame.time);
        assert_eq!(back, frame);
    }

    #[test]
    fn vtu_f32_points_are_rounded_to_f32() {
        let dir = TempDir::new("vtu-f32");
        let frame = test_frame(50);
        let path = dir.0.join("f.vtu");
        write_vtu(&path, &frame, true, Compression::Zlib).unwrap();
        let back = read_vtu(&path).unwrap();
        let expected: Vec<[f64; 3]> = frame
            .points
            .iter()
            .map(|p| p.map(|c| c as f32 as f64))
            .collect();
        assert_eq!(back.points, expected);
        assert_eq!(back.fields, frame.fields);
    }

    #[test]
    fn vtu_header_is_zlib_compressed_vertices() {
        let dir = TempDir::new("vtu-header");
        let path = dir.0.join("f.vtu");
        write_vtu(&path, &test_frame(1000), false, Compression::Zlib).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("compressor=\"vtkZLibDataCompressor\""));
        assert!(text.contains("header_type=\"UInt64\""));
        assert!(text.contains("type=\"UnstructuredGrid\""));
        assert!(text.contains("byte_order=\"LittleEndian\""));
        assert!(text.contains("NumberOfPoints=\"1000\""));
        assert!(text.contains("NumberOfCells=\"1000\""));
        assert!(text.contains("Name=\"TimeValue\""));
        assert!(text.contains("NumberOfComponents=\"9\""));
        // Compressed: far below the ~ (1000 * 3 * 8 * 3 * 13) bytes of raw base64 data.
        assert!(text.len() < 700_000, "{}", text.len());
        let back = read_vtu(&path).unwrap();
        assert_eq!(back.points.len(), 1000);
    }

    #[test]
    fn vtu_sizes_at_compression_block_boundaries() {
        // 4096 f64 = 32768 bytes = exactly one 32 KiB block; also 0 and 1 points; each
        // compression
        let dir = TempDir::new("vtu-blocks");
        let cases = [0usize, 1, 4095, 4096, 4097, 8192]
            .into_iter()
            .flat_map(|n| [Compression::Zlib, Compression::Lz4, Compression::None].map(|c| (n, c)));
        for (n, compression) in cases {
            let frame = Frame {
                points: (0..n).map(|i| [i as f64, 0.5, -1.0]).collect(),
                fields: vec![
                    Field::new("s", 1, FieldData::F64((0..n).map(|i| i as f64).collect())),
                    Field::new("k", 1, FieldData::I32((0..n as i32).collect())),
                ],
                time: 1.5,
            };
            let path = dir.0.join(format!("n{n}_{compression:?}.vtu"));
            write_vtu(&path, &frame, false, compression).unwrap();
            assert_eq!(read_vtu(&path).unwrap(), frame, "n = {n}, {compression:?}");
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.contains(&format!("NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\"")));
            match compression {
                Compression::Zlib => assert!(text.contains("compressor=\"vtkZLibDataCompressor\"")),
                Compression::Lz4 => assert!(text.contains("compressor=\"vtkLZ4DataCompressor\"")),
                Compression::None => assert!(!text.contains("compressor="), "{text}"),
            }
        }
    }

    #[test]
    fn vtu_rejects_inconsistent_fields_and_leaves_no_file() {
        let dir = TempDir::new("vtu-bad");
        let path = dir.0.join("bad.vtu");
        let mut frame = test_frame(10);
        frame.fields[1].components = 2;
        let msg = write_vtu(&path, &frame, false, Compression::Zlib)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("bad.vtu"), "{msg}");
        assert!(msg.contains("f64_1"), "{msg}");
        assert!(!path.exists());
        let mut frame = test_frame(10);
        frame.fields[2].name = "f32_1".into();
        assert!(write_vtu(&path, &frame, false, Compression::Zlib).is_err());
    }

    #[test]
    fn read_vtu_reports_missing_and_garbage_files() {
        let dir = TempDir::new("vtu-read-err");
        let missing = dir.0.join("missing.vtu");
        let msg = read_vtu(&missing).unwrap_err().to_string();
        assert!(msg.starts_with("cannot read "), "{msg}");
        assert!(msg.contains("missing.vtu"), "{msg}");
        let garbage = dir.0.join("garbage.vtu");
        std::fs::write(&garbage, b"this is not xml").unwrap();
        assert!(read_vtu(&garbage).is_err());
    }

    #[test]
    fn pvd_lists_every_dataset_with_full_precision_times() {
        let dir = TempDir::new("pvd");
        let mut pvd = PvdSeries::new();
        let times: Vec<f64> = (0..7).map(|i| i as f64 * 1.0e-6 / 3.0).collect();
        for (i, &t) in times.iter().enumerate() {
            pvd.push(t, format!("frames/frame_{:06}.vtu", i * 10));
        }
        let path = dir.0.join("series.pvd");
        pvd.write(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("<?xml version=\"1.0\"?>"));
        assert!(text
            .contains("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">"));
        assert!(text.contains("<Collection>") && text.contains("</Collection>"));
        let datasets: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| l.starts_with("<DataSet "))
            .collect();
        assert_eq!(datasets.len(), times.len());
        let attr = |line: &str, key: &str| -> String {
            let start = line.find(&format!("{key}=\"")).unwrap() + key.len() + 2;
            let len = line[start..].find('"').unwrap();
            line[start..start + len].to_string()
        };
        for (i, line) in datasets.iter().enumerate() {
            assert_eq!(attr(line, "timestep").parse::<f64>().unwrap(), times[i]);
            assert_eq!(
                attr(line, "file"),
                format!("frames/frame_{:06}.vtu", i * 10)
            );
            assert_eq!(attr(line, "part"), "0");
            assert_eq!(attr(line, "group"), "");
        }
        // Special characters in names are escaped.
        let mut odd = PvdSeries::new();
        odd.push(0.0, "a&b\"c.vtu");
        assert!(odd.to_xml().contains("file=\"a&amp;b&quot;c.vtu\""));
    }
}
