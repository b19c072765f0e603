//! Pictures of a finished run like the paper's Fig. 8: a cross-section (the plane z = 0 by
//! default in 3D, the whole section in 2D) coloured by a point field, one PNG per frame of
//! the run's `series.pvd` (single-process `.vtu` frames or the `.pvtu` frames of a
//! distributed run), or one animated GIF.

use crate::error::{Error, Result};
mod canvas;
mod font;
pub mod gif;
pub mod plot;
mod png;

pub use gif::write_gif;
pub use plot::{render_lines_png, render_scatter_png, render_scatter_rgb, Scatter};

use crate::io::{read_vtu, Field, FieldData, Frame};
use std::path::{Path, PathBuf};

/// What [`render_series`] draws.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Only the frames whose time is within 1 % of one of these (all frames when empty).
    pub times: Vec<f64>,
    /// The point field to colour by (its VTK name: `speed`, `pressure`, `damage`, …);
    /// vector fields are drawn by their magnitude.
    pub field: String,
    /// The section of a 3D run: (axis 0/1/2 for x/y/z, position): the particles whose
    /// reference position lies within half a lattice spacing of the plane.
    pub plane: (usize, f64),
    /// Write one animated `render/FIELD.gif` instead of one PNG per frame.
    pub gif: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            times: Vec::new(),
            field: "speed".into(),
            plane: (2, 0.0),
            gif: false,
        }
    }
}

/// A picture file written by [`render_series`] and the titles of its frames (one for a
/// PNG, one per frame for a GIF).
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    /// The file written.
    pub file: PathBuf,
    /// The title drawn on each of its frames, e.g. `t = 20.0 µs   speed on the plane z=0`.
    pub titles: Vec<String>,
}

/// Renders the frames of `out_dir/series.pvd` coloured by |v| on the plane z = 0 (or those
/// within 1 % of one of `times`) to `out_dir/render/frame_NNNNNN.png`; returns the files
/// written.
pub fn render_run(out_dir: &Path, times: &[f64]) -> Result<Vec<PathBuf>> {
    let opts = RenderOptions {
        times: times.to_vec(),
        ..Default::default()
    };
    Ok(render_series(out_dir, &opts)?
        .into_iter()
        .map(|r| r.file)
        .collect())
}

fn read_err(path: &Path, m: impl std::fmt::Display) -> Error {
    Error::Output(format!("cannot read {}: {m}", path.display()))
}

/// The value of attribute `name` in the XML tag text `tag` (unescaped).
fn attribute(tag: &str, name: &str) -> Option<String> {
    let pat = format!(" {name}=\"");
    let at = tag.find(&pat)? + pat.len();
    let end = tag[at..].find('"')? + at;
    Some(
        tag[at..end]
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&quot;", "\"")
            .replace("&apos;", "'")
            .replace("&amp;", "&"),
    )
}

/// The tags `<NAME …>` of an XML text.
fn tags<'a>(xml: &'a str, name: &str) -> Vec<&'a str> {
    let open = format!("<{name} ");
    xml.match_indices(&open)
        .filter_map(|(i, _)| xml[i..].find('>').map(|e| &xml[i..i + e]))
        .collect()
}

/// The (time, file) entries of a ParaView collection (`.pvd`), files resolved against its
/// directory, in file order.
pub fn read_series(pvd: &Path) -> Result<Vec<(f64, PathBuf)>> {
    let xml = std::fs::read_to_string(pvd).map_err(|e| read_err(pvd, e))?;
    let dir = pvd.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for t in tags(&xml, "DataSet") {
        let time = attribute(t, "timestep")
            .and_then(|s| s.trim().parse::<f64>().ok())
            .ok_or_else(|| read_err(pvd, format!("a DataSet without a numeric timestep: {t}>")))?;
        let file = attribute(t, "file")
            .ok_or_else(|| read_err(pvd, format!("a DataSet without a file: {t}>")))?;
        out.push((time, dir.join(file)));
    }
    if out.is_empty() {
        return Err(read_err(pvd, "the series lists no frames"));
    }
    Ok(out)
}

/// Reads one frame: a `.vtu` file, or a `.pvtu` file with its pieces joined (points and
/// fields in piece order).
pub fn read_frame(path: &Path) -> Result<Frame> {
    if path.extension().is_none_or(|x| x != "pvtu") {
        return Ok(read_vtu(path)?);
    }
    let xml = std::fs::read_to_string(path).map_err(|e| read_err(path, e))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut all: Option<Frame> = None;
    for t in tags(&xml, "Piece") {
        let src = attribute(t, "Source")
            .ok_or_else(|| read_err(path, format!("a Piece without a Source: {t}>")))?;
        let piece = read_vtu(&dir.join(src))?;
        match all.as_mut() {
            None => all = Some(piece),
            Some(a) => {
                a.points.extend_from_slice(&piece.points);
                for f in a.fields.iter_mut() {
                    let g = piece
                        .fields
                        .iter()
                        .find(|g| g.name == f.name)
                        .ok_or_else(|| {
                            read_err(path, format!("a piece lacks the field `{}`", f.name))
                        })?;
                    match (&mut f.data, &g.data) {
                        (FieldData::F64(a), FieldData::F64(b)) => a.extend_from_slice(b),
                        (FieldData::F32(a), FieldData::F32(b)) => a.extend_from_slice(b),
                        (FieldData::I32(a), FieldData::I32(b)) => a.extend_from_slice(b),
                        _ => {
                            return Err(read_err(
                                path,
                                format!("the pieces store `{}` with different types", f.name),
                            ))
                        }
                    }
                }
            }
        }
    }
    all.ok_or_else(|| read_err(path, "the parallel file names no piece"))
}

fn values(f: &Field) -> Vec<f64> {
    let flat: Vec<f64> = match &f.data {
        FieldData::F64(v) => v.clone(),
        FieldData::F32(v) => v.iter().map(|&x| x as f64).collect(),
        FieldData::I32(v) => v.iter().map(|&x| x as f64).collect(),
    };
    if f.components == 1 {
        return flat;
    }
    flat.chunks(f.components)
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect()
}

/// The colour-bar label of a field.
fn label(field: &str) -> String {
    match field {
        "speed" => "|v| (m/s)".into(),
        "pressure" => "pressure (Pa)".into(),
        "density" => "density (kg/m³)".into(),
        "energy" => "energy (J/kg)".into(),
        "sound_speed" => "sound speed (m/s)".into(),
        "smoothing_length" => "h (m)".into(),
        "displacement" => "|u| (m)".into(),
        "velocity" => "|v| (m/s)".into(),
        "viscous_pressure" => "viscous pressure (Pa)".into(),
        other => other.into(),
    }
}

/// The unit of the time labels of a series ending at `t_max`: the largest of s, ms, µs, ns
/// in which `t_max` is at least 0.1, and the decimals that resolve both `t_max` to three
/// digits and the smallest gap `dt_min` between frames.
pub fn time_unit(t_max: f64, dt_min: f64) -> (&'static str, f64, usize) {
    let units = [("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)];
    let (name, scale) = units
        .iter()
        .copied()
        .find(|&(_, s)| t_max / s >= 0.1)
        .unwrap_or(units[3]);
    let digits = |x: f64| -> usize {
        if x > 0.0 && x.is_finite() {
            (-x.log10().floor()).max(0.0) as usize
        } else {
            0
        }
    };
    let from_max = (2 + digits(t_max / scale)).saturating_sub(if t_max / scale >= 10.0 {
        (t_max / scale).log10().floor() as usize
    } else {
        0
    });
    let from_gap = if dt_min > 0.0 {
        digits(dt_min / scale * 1.0001)
    } else {
        0
    };
    (name, scale, from_max.max(from_gap).min(9))
}

/// Renders the frames of `out_dir/series.pvd` as [`RenderOptions`] says, into
/// `out_dir/render/`: `frame_NNNNNN.png` (speed) or `frame_NNNNNN_FIELD.png` per frame, or
/// `FIELD.gif`; returns the files written with their titles.
pub fn render_series(out_dir: &Path, opts: &RenderOptions) -> Result<Vec<Rendered>> {
    let pvd = out_dir.join("series.pvd");
    let series = read_series(&pvd)?;
    let picked: Vec<&(f64, PathBuf)> = series
        .iter()
        .filter(|(t, _)| {
            opts.times.is_empty()
                || opts
                    .times
                    .iter()
                    .any(|&w| (t - w).abs() <= 0.01 * w.abs().max(1e-30))
        })
        .collect();
    if picked.is_empty() {
        return Err(Error::Output(format!(
            "{}: no frame at the times {:?} (the series has {} frames from t = {:e} to {:e} s)",
            pvd.display(),
            opts.times,
            series.len(),
            series[0].0,
            series[series.len() - 1].0
        )));
    }
    let (axis, at) = opts.plane;
    let (ax, ay) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let mut sections = Vec::new();
    for (t, file) in &picked {
        let fr = read_frame(file)?;
        let f = fr
            .fields
            .iter()
            .find(|f| f.name == opts.field)
            .ok_or_else(|| {
                Error::Output(format!(
                    "{} has no point field `{}` (it has: {})",
                    file.display(),
                    opts.field,
                    fr.fields
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
        let v = values(f);
        // reference position = current − displacement, so the slab follows the material
        let disp = fr.fields.iter().find(|f| f.name == "displacement");
        let u = |i: usize, k: usize| -> f64 {
            match disp.map(|d| &d.data) {
                Some(FieldData::F64(d)) => d[3 * i + k],
                Some(FieldData::F32(d)) => d[3 * i + k] as f64,
                _ => 0.0,
            }
        };
        let n = fr.points.len();
        let r: Vec<f64> = (0..n).map(|i| fr.points[i][axis] - u(i, axis)).collect();
        let three_d = fr.points.iter().any(|p| p[2] != 0.0);
        // the lattice spacing across the plane: the smallest gap between distinct layers
        let mut layers = r.clone();
        layers.sort_by(f64::total_cmp);
        layers.dedup();
        let gap = layers
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|&g| g > 0.0)
            .fold(f64::INFINITY, f64::min);
        let keep: Vec<usize> = (0..n)
            .filter(|&i| !three_d || (r[i] - at).abs() <= 0.5 * gap.min(1e300) * 1.01)
            .collect();
        if keep.is_empty() {
            return Err(Error::Output(format!(
                "{}: no particle within half a lattice spacing of the plane {}={at}",
                file.display(),
                ["x", "y", "z"][axis]
            )));
        }
        let xs: Vec<f64> = keep.iter().map(|&i| fr.points[i][ax]).collect();
        let ys: Vec<f64> = keep.iter().map(|&i| fr.points[i][ay]).collect();
        let vs: Vec<f64> = keep.iter().map(|&i| v[i]).collect();
        sections.push((*t, file.clone(), xs, ys, vs, three_d));
    }
    // one colour scale for the whole series (from 0 for the speed)
    let finite = || {
        sections
            .iter()
            .flat_map(|s| s.4.iter().copied())
            .filter(|x| x.is_finite())
    };
    let vmax = finite().fold(f64::NEG_INFINITY, f64::max);
    let vmin = if opts.field == "speed" {
        0.0
    } else {
        finite().fold(f64::INFINITY, f64::min)
    };
    let t_max = series.iter().map(|s| s.0.abs()).fold(0.0, f64::max);
    let dt_min = series
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).abs())
        .filter(|&d| d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let (unit, scale, decimals) = time_unit(t_max, if dt_min.is_finite() { dt_min } else { 0.0 });
    let dir = out_dir.join("render");
    std::fs::create_dir_all(&dir)
        .map_err(|e| Error::Output(format!("cannot create {}: {e}", dir.display())))?;
    let where_ = |three_d: bool| {
        if three_d {
            format!("on the plane {}={at}", ["x", "y", "z"][axis])
        } else {
            "on the section".to_string()
        }
    };
    let mut written = Vec::new();
    let mut gif_frames = Vec::new();
    let mut gif_titles = Vec::new();
    let mut size = (0, 0);
    for (t, file, xs, ys, vs, three_d) in sections {
        let title = format!(
            "t = {:.*} {unit}   {} {}",
            decimals,
            t / scale,
            opts.field,
            where_(three_d)
        );
        let cb = label(&opts.field);
        let plot = Scatter {
            xs: &xs,
            ys: &ys,
            values: &vs,
            title: &title,
            colorbar_label: &cb,
            vmin,
            vmax,
            marker_px: 0.0,
        };
        if opts.gif {
            let (w, h, rgb) = render_scatter_rgb(&plot).map_err(Error::Output)?;
            size = (w, h);
            gif_frames.push(rgb);
            gif_titles.push(title);
            continue;
        }
        let stem = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "frame".into());
        let png = if opts.field == "speed" {
            dir.join(format!("{stem}.png"))
        } else {
            dir.join(format!("{stem}_{}.png", opts.field))
        };
        render_scatter_png(&png, &plot)?;
        written.push(Rendered {
            file: png,
            titles: vec![title],
        });
    }
    if opts.gif {
        let gif = dir.join(format!("{}.gif", opts.field));
        write_gif(&gif, size.0, size.1, &gif_frames, 50)?;
        written.push(Rendered {
            file: gif,
            titles: gif_titles,
        });
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_units_suit_the_run() {
        // Sod to 0.2 s with frames every 0.05 s
        let (u, s, d) = time_unit(0.2, 0.05);
        assert_eq!((u, s), ("s", 1.0));
        assert_eq!(format!("{:.*}", d, 0.2 / s), "0.200");
        // the TNT cube: 60 µs, frames every 5 µs
        let (u, s, d) = time_unit(6e-5, 5e-6);
        assert_eq!((u, s), ("µs", 1e-6));
        assert_eq!(format!("{:.*}", d, 2e-5 / s), "20.0");
        assert_eq!(time_unit(3e-3, 1e-3).0, "ms");
        assert_eq!(time_unit(5e-8, 1e-8).0, "ns");
        // frames closer than the default resolution get more decimals
        let (_, s, d) = time_unit(0.2, 1e-4);
        assert_ne!(
            format!("{:.*}", d, 0.1 / s),
            format!("{:.*}", d, 0.1001 / s)
        );
    }

    #[test]
    fn series_attributes_are_read_and_unescaped() {
        let t = r#"<DataSet timestep="2.5e-6" group="" part="0" file="frames/a&amp;b.vtu"/"#;
        assert_eq!(attribute(t, "timestep").as_deref(), Some("2.5e-6"));
        assert_eq!(attribute(t, "file").as_deref(), Some("frames/a&b.vtu"));
        assert_eq!(attribute(t, "missing"), None);
    }
}
