//! Pictures of a finished run like the paper's Fig. 8: the mid-plane cross-section (z ≈ 0 in
//! 3D, the whole section in 2D) coloured by velocity magnitude, one PNG per frame.

use crate::error::{Error, Result};
use crate::io::{read_vtu, render_scatter_png, FieldData};
use std::path::{Path, PathBuf};

/// Renders every `frames/*.vtu` of `out_dir` (or those whose time is within 1 % of one of
/// `times`, when given) to `out_dir/render/frame_NNNNNN.png`; returns the files written.
pub fn render_run(out_dir: &Path, times: &[f64]) -> Result<Vec<PathBuf>> {
    let frames_dir = out_dir.join("frames");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&frames_dir)
        .map_err(|e| Error::Output(format!("cannot read {}: {e}", frames_dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "vtu"))
        .collect();
    frames.sort();
    let dir = out_dir.join("render");
    std::fs::create_dir_all(&dir)
        .map_err(|e| Error::Output(format!("cannot create {}: {e}", dir.display())))?;
    let mut written = Vec::new();
    // one colour scale for the whole series
    let mut loaded = Vec::new();
    let mut vmax: f64 = 0.0;
    for f in &frames {
        let fr = read_vtu(f)?;
        if !times.is_empty()
            && !times
                .iter()
                .any(|&t| (fr.time - t).abs() <= 0.01 * t.abs().max(1e-30))
        {
            continue;
        }
        let speed: Vec<f64> = match fr
            .fields
            .iter()
            .find(|x| x.name == "speed")
            .map(|x| &x.data)
        {
            Some(FieldData::F64(v)) => v.clone(),
            Some(FieldData::F32(v)) => v.iter().map(|&x| x as f64).collect(),
            _ => return Err(Error::Output(format!("{}: no speed field", f.display()))),
        };
        // reference z = current z − u_z, so the slab follows the material
        let uz: Vec<f64> = match fr
            .fields
            .iter()
            .find(|x| x.name == "displacement")
            .map(|x| &x.data)
        {
            Some(FieldData::F64(v)) => v.chunks(3).map(|c| c[2]).collect(),
            Some(FieldData::F32(v)) => v.chunks(3).map(|c| c[2] as f64).collect(),
            _ => vec![0.0; fr.points.len()],
        };
        let zs: Vec<f64> = fr.points.iter().zip(&uz).map(|(p, u)| p[2] - u).collect();
        let three_d = zs.iter().any(|&z| z != 0.0);
        // mid-plane slab: the particles nearest z = 0 in reference (|z| below half the lattice
        // spacing, estimated from the smallest non-zero |z| of the frame)
        let dz = zs
            .iter()
            .map(|z| z.abs())
            .filter(|&z| z > 0.0)
            .fold(f64::INFINITY, f64::min);
        let keep: Vec<usize> = (0..fr.points.len())
            .filter(|&i| !three_d || zs[i].abs() <= 0.5 * dz.max(1e-12) * 1.01)
            .collect();
        vmax = keep.iter().map(|&i| speed[i]).fold(vmax, f64::max);
        loaded.push((f.clone(), fr, speed, keep));
    }
    for (f, fr, speed, keep) in loaded {
        let xs: Vec<f64> = keep.iter().map(|&i| fr.points[i][0]).collect();
        let ys: Vec<f64> = keep.iter().map(|&i| fr.points[i][1]).collect();
        let vs: Vec<f64> = keep.iter().map(|&i| speed[i]).collect();
        let name = f.file_stem().unwrap().to_string_lossy().to_string();
        let png = dir.join(format!("{name}.png"));
        let title = format!("t = {:.1} µs   |v| on the mid-plane", fr.time * 1e6);
        render_scatter_png(
            &png,
            &xs,
            &ys,
            &vs,
            &title,
            "|v| (m/s)",
            0.0,
            vmax.max(1e-30),
            0.0,
        )?;
        written.push(png);
    }
    Ok(written)
}
