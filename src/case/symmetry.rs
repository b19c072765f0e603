//! `[[symmetry]]` tables of a case: planes `axis = c` by mirror images (docs/method.md,
//! "Symmetry planes"). The keys are checked here; the planes are checked against the
//! generated particles by [`planes_of`].

use super::Case;
use crate::error::{Error, Result};
use crate::particles::Particles;
use crate::real::Real;
use crate::symmetry::Plane;
use serde::Deserialize;

/// One `[[symmetry]]` table: the plane `axis = at`.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SymmetrySpec {
    /// `"x"`, `"y"` or `"z"` (the case's D axes only).
    pub axis: String,
    /// The plane's coordinate along the axis (m).
    pub at: f64,
    /// How far from the plane (m, in the reference configuration) an own soil particle gets
    /// an image, when wider than the default band ([`crate::symmetry::image_band`]): for gas
    /// whose smoothing length grows past twice its initial one near the plane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band: Option<f64>,
}

/// The axis index of a spelling (`"x"` → 0).
fn axis_index(a: &str) -> Option<usize> {
    ["x", "y", "z"].iter().position(|&s| s == a)
}

/// Checks the keys of every `[[symmetry]]` table of `case` (no particle needed): the axis is
/// one of the case's D axes, `at` is finite, and no three planes share an axis.
pub fn validate(case: &Case, file: &str) -> Result<()> {
    let d = case.dimension;
    let names = ["x", "y", "z"];
    for (s, spec) in case.symmetry.iter().enumerate() {
        let allowed = names[..d]
            .iter()
            .map(|a| format!("\"{a}\""))
            .collect::<Vec<_>>()
            .join(", ");
        let k = match axis_index(&spec.axis) {
            Some(k) if k < d => k,
            _ => {
                return Err(Error::invalid(
                    file,
                    format!("symmetry[{s}].axis"),
                    format!("\"{}\"", spec.axis),
                    format!("must be one of {allowed} (the axes of dimension {d})"),
                ))
            }
        };
        if !spec.at.is_finite() {
            return Err(Error::invalid(
                file,
                format!("symmetry[{s}].at"),
                spec.at,
                "must be a finite coordinate (m)",
            ));
        }
        if let Some(b) = spec.band {
            if !(b.is_finite() && b > 0.0) {
                return Err(Error::invalid(
                    file,
                    format!("symmetry[{s}].band"),
                    b,
                    "must be a positive distance (m)",
                ));
            }
        }
        let same: Vec<usize> = (0..s)
            .filter(|&t| axis_index(&case.symmetry[t].axis) == Some(k))
            .collect();
        if same.len() >= 2 {
            return Err(Error::invalid(
                file,
                format!("symmetry[{s}].axis"),
                format!("\"{}\"", spec.axis),
                format!(
                    "repeats the axis of symmetry[{}] and symmetry[{}]: at most two planes per axis (one at each face of the model)",
                    same[0], same[1]
                ),
            ));
        }
    }
    Ok(())
}

/// The planes of `case` checked against its generated particles (`p`, the model's own):
/// every particle lies on one side of each plane (on it within 10⁻⁹ of the smallest
/// spacing counts as on it), and the plane touches the model's bounding box within one
/// spacing. The side is the one the model lies on.
pub fn planes_of<T: Real, const D: usize>(
    case: &Case,
    file: &str,
    p: &Particles<T, D>,
) -> Result<Vec<Plane>> {
    let dx = p
        .spacing
        .iter()
        .map(|s| s.to_f64())
        .fold(f64::INFINITY, f64::min);
    let tol = 1e-9 * dx;
    let mut planes = Vec::new();
    for (s, spec) in case.symmetry.iter().enumerate() {
        let k = axis_index(&spec.axis).expect("validated");
        let (lo, hi) =
            p.x0.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    let v = x[k].to_f64();
                    (a.min(v), b.max(v))
                });
        let bad = |why: String| {
            Err(Error::invalid(
                file,
                format!("symmetry[{s}].at"),
                spec.at,
                why,
            ))
        };
        let side = if lo >= spec.at - tol {
            1.0
        } else if hi <= spec.at + tol {
            -1.0
        } else {
            return bad(format!(
                "cuts the model (its particles span {} = {lo:.6e} … {hi:.6e} m): the model must lie on one side of a symmetry plane",
                spec.axis
            ));
        };
        let gap = if side > 0.0 {
            lo - spec.at
        } else {
            spec.at - hi
        };
        if gap > dx * (1.0 + 1e-9) {
            return bad(format!(
                "is {gap:.3e} m from the model (its particles span {} = {lo:.6e} … {hi:.6e} m): a symmetry plane must touch the model's bounding box within one spacing ({dx:.3e} m)",
                spec.axis
            ));
        }
        if let Some(t) = planes
            .iter()
            .position(|o: &Plane| o.axis == k && o.side == side)
        {
            return bad(format!(
                "is on the same face of the model as symmetry[{t}] (its particles span {} = {lo:.6e} … {hi:.6e} m): two planes on an axis must be at its two faces",
                spec.axis
            ));
        }
        planes.push(Plane {
            axis: k,
            at: spec.at,
            side,
            tol,
        });
    }
    Ok(planes)
}

/// Checks that two planes on one axis are farther apart than the image band `band` (m):
/// an image across one plane then lies more than a band from every own particle near the
/// other, so the images of images across two parallel planes are never needed.
pub fn check_widths(case: &Case, file: &str, planes: &[Plane], band: f64) -> Result<()> {
    for (s, pl) in planes.iter().enumerate() {
        if let Some(o) = planes[..s].iter().find(|o| o.axis == pl.axis) {
            let width = (pl.at - o.at).abs();
            if width <= band {
                return Err(Error::invalid(
                    file,
                    format!("symmetry[{s}].at"),
                    case.symmetry[s].at,
                    format!(
                        "is {width:.3e} m from the other plane on axis {}: two planes on an axis must be farther apart than the image band ({band:.3e} m, the PD horizon or twice the SPH support, plus the skin)",
                        case.symmetry[s].axis
                    ),
                ));
            }
        }
    }
    Ok(())
}
