//! What a distributed run's layers are cut from: the ghost widths, the largest horizon and
//! contact reach, the points every rank knows of every particle, and what a distributed run
//! refuses.

use super::DistOptions;
use crate::coupling::Coupling;
use crate::dist::decomp::{Plan, Points, Rcb, NO_SOURCE};
use crate::error::{Error, Result};
use crate::linalg::pad3;
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sim::{Material, Settings};
use crate::symmetry::Mirror;

pub(super) fn plan<const D: usize>(
    g: &Points,
    rcb: &Rcb,
    width: f64,
    delta: f64,
    thin: bool,
) -> Plan {
    crate::dist::decomp::plan(g, rcb, D, width, delta, thin)
}

/// The current-position ghost width for the reach `reach`: one radius (thin) or two, plus
/// the margin.
pub(super) fn width_of(opts: &DistOptions, reach: f64) -> f64 {
    (if opts.thin { 1.0 } else { 2.0 } + opts.margin) * reach
}

/// The largest PD horizon of the particles (0 without families).
pub(super) fn horizon_max<T: Real, const D: usize>(
    p: &Particles<T, D>,
    materials: &[Material<T>],
    coupling: Coupling,
) -> f64 {
    let first = materials.iter().find_map(|m| match m {
        Material::Soil(s) => Some(s.horizon_factor),
        _ => None,
    });
    let Some(first) = first else { return 0.0 };
    (0..p.len())
        .map(|i| match &materials[p.material[i] as usize] {
            Material::Soil(s) => s.horizon_factor * p.spacing[i].to_f64(),
            Material::Gas { .. } if coupling.gas_in_families() => first * p.spacing[i].to_f64(),
            _ => 0.0,
        })
        .fold(0.0, f64::max)
}

/// What every rank knows of every particle of `p` when it cuts the layers: with `contact`,
/// the soil's current-position neighbourhood is held; with `mirror`, its images (the last
/// particles) are owned by no rank.
pub(super) fn points_of<T: Real, const D: usize>(
    p: &Particles<T, D>,
    coupling: Coupling,
    contact: bool,
    mirror: Option<&Mirror>,
) -> Points {
    let mut source = Vec::new();
    if let Some(m) = mirror {
        source = vec![NO_SOURCE; p.len()];
        for (k, &(s, _)) in m.images.iter().enumerate() {
            source[m.n_real + k] = s;
        }
    }
    Points {
        gas: p.kind.iter().map(|&k| k == Kind::Gas).collect(),
        x: (0..p.len()).map(|i| pad3(&p.x(i))).collect(),
        x0: p.x0.iter().map(pad3).collect(),
        family_member: p.kind.iter().map(|&k| coupling.family_member(k)).collect(),
        current: if contact {
            p.kind.iter().map(|&k| k == Kind::Soil).collect()
        } else {
            Vec::new()
        },
        source,
        weight: vec![1.0; p.len()],
    }
}

/// The largest contact distance s_d Δx of the soil of `p` (0 without contact).
pub(super) fn contact_reach_of<T: Real, const D: usize>(
    p: &Particles<T, D>,
    settings: &Settings<T>,
) -> f64 {
    settings.contact.map_or(0.0, |c| {
        (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Soil)
            .map(|i| c.distance * p.spacing[i].to_f64())
            .fold(0.0, f64::max)
    })
}

/// Refuses what a distributed run cannot do: symmetry planes with deep layers (the images
/// are refreshed from sources that the thin layers' exchanges have just refreshed), and the
/// periodic Shepard filter (it reads the neighbours' end-of-step densities, which the ghost
/// layers do not hold).
pub(super) fn check_supported<T: Real>(
    mirror: Option<&Mirror>,
    opts: &DistOptions,
    settings: &Settings<T>,
) -> Result<()> {
    if mirror.is_some() && !opts.thin {
        return Err(Error::Output(
            "symmetry planes with ranks need the thin ghost layers (parallel.layers = \"thin\", the default)".into(),
        ));
    }
    if settings.sph.shepard_steps > 0 && !opts.thin {
        return Err(Error::Output(format!(
            "sph.shepard_steps = {} with ranks needs the thin ghost layers (parallel.layers = \"thin\", the default): the Shepard filter reads the neighbours' densities at the step's end, which the thin layers' exchanger refreshes",
            settings.sph.shepard_steps
        )));
    }
    Ok(())
}

pub(super) fn subset<T: Real, const D: usize>(
    p: &Particles<T, D>,
    rows: &[u32],
) -> Particles<T, D> {
    let mut keep = vec![false; p.len()];
    for &i in rows {
        keep[i as usize] = true;
    }
    let mut q = p.clone();
    q.retain(&keep);
    q
}
