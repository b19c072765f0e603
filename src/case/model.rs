//! Each `[[material]]` of a case resolved into the typed value the solver takes: a gas with
//! its equation of state ([`GasEos`]), or a soil ([`SoilMaterial`]: its [`SoilModel`] with
//! the peridynamic parameters), every key checked against its range on the way (the message
//! names the file, `material[m].key` and the range).
//!
//! Adding a model is a variant of [`Model`] (its spelling), its keys in [`MaterialSpec`], a
//! variant of [`GasEos`] or [`SoilModel`] with its module, and one arm in
//! [`resolve_material`].

use super::{MaterialSpec, Model};
use crate::error::{Error, Result};
use crate::material::soil::{BondFailure, SoilMaterial};
use crate::material::{
    Compaction, DruckerPragerInput, DruckerPragerParams, ElasticParams, MaterialError, SoilModel,
};
use crate::real::Real;
use crate::sim::Material;
use crate::sph::eos::{GasEos, IdealGas};

/// Checks material `m` of a case in `dim` dimensions: every key, by resolving it.
pub fn validate_material(file: &str, m: usize, mat: &MaterialSpec, dim: usize) -> Result<()> {
    resolve_material::<f64>(file, m, mat, dim).map(|_| ())
}

/// Material `m` of a case (`file` names it in messages) resolved for a run in precision `T`
/// and `dim` dimensions.
pub fn resolve_material<T: Real>(
    file: &str,
    m: usize,
    spec: &MaterialSpec,
    dim: usize,
) -> Result<Material<T>> {
    check_keys(file, m, spec)?;
    Ok(match spec.model {
        Model::IdealGas => Material::Gas {
            name: spec.name.clone(),
            eos: GasEos::IdealGas(IdealGas {
                gamma: T::lit(spec.gamma.unwrap_or(1.4)),
            }),
        },
        Model::Jwl => Material::Gas {
            name: spec.name.clone(),
            eos: GasEos::Jwl(super::jwl::resolve_jwl::<T>(file, m, spec)?),
        },
        Model::Elastic | Model::DruckerPrager => {
            Material::Soil(Box::new(resolve_soil::<T>(file, m, spec, dim)?))
        }
    })
}

/// A material parameter out of its range, as a case error naming `material[m].key`.
fn material_error(file: &str, m: usize) -> impl Fn(MaterialError) -> Error + '_ {
    move |e| match e {
        MaterialError::OutOfRange { key, value, range } => Error::invalid(
            file,
            format!("material[{m}].{key}"),
            value,
            format!("is outside {range}"),
        ),
    }
}

/// A soil material (`model = "elastic"` or `"drucker_prager"`), its keys checked.
fn resolve_soil<T: Real>(
    file: &str,
    m: usize,
    s: &MaterialSpec,
    dim: usize,
) -> Result<SoilMaterial<T>> {
    let mut initial_stress = [0.0; 6];
    if let Some(v) = &s.initial_stress {
        initial_stress.copy_from_slice(v);
        if dim < 3 && (initial_stress[4] != 0.0 || initial_stress[5] != 0.0) {
            return Err(Error::invalid(
                file,
                format!("material[{m}].initial_stress"),
                format!("{v:?}"),
                "must have yz = xz = 0 in plane strain (dimension 2)",
            ));
        }
    }
    if dim == 1 && s.stabilisation.is_some_and(|c| c > 0.0) {
        return Err(Error::invalid(
            file,
            format!("material[{m}].stabilisation"),
            s.stabilisation.unwrap_or(0.0),
            "needs dimension 2 or 3 (the stabilisation's micro-modulus is defined for plane strain and 3D only); use 0 in 1D",
        ));
    }
    let youngs_modulus = s.youngs_modulus.unwrap_or(0.0);
    let poisson_ratio = s.poisson_ratio.unwrap_or(0.0);
    let to_case = material_error(file, m);
    let elastic =
        ElasticParams::<T>::from_young_poisson(youngs_modulus, poisson_ratio).map_err(&to_case)?;
    let n = s.compaction_exponent.unwrap_or(4.0);
    let compaction = if n > 0.0 {
        Compaction::<T>::new(n, s.compaction_j_min.unwrap_or(0.05)).map_err(&to_case)?
    } else {
        Compaction::<T>::off()
    };
    let model = match s.model {
        Model::DruckerPrager => {
            let input = DruckerPragerInput {
                cohesion: s.cohesion.unwrap_or(0.0),
                friction_angle: s.friction_angle.unwrap_or(30.0),
                dilation_angle: s.dilation_angle.unwrap_or(0.0),
                beta: s.beta.unwrap_or(0.0),
                hardening_cohesion: s.hardening_cohesion.unwrap_or(0.0),
                hardening_friction: s.hardening_friction.unwrap_or(0.0),
                hardening_dilation: s.hardening_dilation.unwrap_or(0.0),
            };
            SoilModel::DruckerPrager(
                DruckerPragerParams::new(elastic, &input, compaction).map_err(&to_case)?,
            )
        }
        _ => SoilModel::Elastic {
            elastic,
            compaction,
        },
    };
    let failure = match s.energy_release_rate {
        Some(g) => BondFailure::EnergyReleaseRate(g),
        None => BondFailure::CriticalStretch(s.critical_stretch.unwrap_or(f64::INFINITY)),
    };
    Ok(SoilMaterial {
        name: s.name.clone(),
        density: s.density,
        youngs_modulus,
        poisson_ratio,
        model,
        failure,
        horizon_factor: s.horizon_factor.unwrap_or(3.015),
        influence: s.influence.unwrap_or_default(),
        viscosity_quadratic: s.viscosity_quadratic.unwrap_or(1.5),
        viscosity_linear: s.viscosity_linear.unwrap_or(0.06),
        stabilisation: s.stabilisation.unwrap_or(0.0),
        initial_stress,
    })
}

/// Checks the keys of material `m` that apply to its model (the ranges the resolution
/// itself does not check).
fn check_keys(file: &str, m: usize, mat: &MaterialSpec) -> Result<()> {
    let key = |k: &str| format!("material[{m}].{k}");
    let bad = |k: &str, v: &dyn std::fmt::Display, e: &str| Err(Error::invalid(file, key(k), v, e));
    if !(mat.density > 0.0 && mat.density.is_finite()) {
        return bad("density", &mat.density, "must be > 0");
    }
    if mat.model != Model::Jwl {
        if let Some((k, v)) = super::jwl::stray_jwl_key(mat) {
            return bad(k, &v, "applies only to model = \"jwl\"");
        }
    }
    match mat.model {
        Model::IdealGas | Model::Jwl => {
            let g = mat.gamma.unwrap_or(1.4);
            if mat.model == Model::IdealGas && !(g > 1.0 && g < 10.0) {
                return bad("gamma", &g, "must be in (1, 10)");
            }
            if let (Some(_), Some(pr)) = (mat.energy, mat.pressure) {
                return bad("pressure", &pr, "cannot be given together with energy");
            }
            for (k, v) in [("energy", mat.energy), ("pressure", mat.pressure)] {
                if let Some(v) = v {
                    if !(v >= 0.0 && v.is_finite()) {
                        return bad(k, &v, "must be ≥ 0");
                    }
                }
            }
            // a soil key on a gas material would be silently ignored: refuse it
            let soil_keys = [
                ("youngs_modulus", mat.youngs_modulus),
                ("poisson_ratio", mat.poisson_ratio),
                ("cohesion", mat.cohesion),
                ("friction_angle", mat.friction_angle),
                ("dilation_angle", mat.dilation_angle),
                ("beta", mat.beta),
                ("hardening_cohesion", mat.hardening_cohesion),
                ("hardening_friction", mat.hardening_friction),
                ("hardening_dilation", mat.hardening_dilation),
                ("compaction_exponent", mat.compaction_exponent),
                ("compaction_j_min", mat.compaction_j_min),
                ("critical_stretch", mat.critical_stretch),
                ("energy_release_rate", mat.energy_release_rate),
                ("horizon_factor", mat.horizon_factor),
                ("viscosity_quadratic", mat.viscosity_quadratic),
                ("viscosity_linear", mat.viscosity_linear),
                ("stabilisation", mat.stabilisation),
            ];
            let only_soil = "applies only to a soil model (\"elastic\" or \"drucker_prager\")";
            if let Some((k, Some(v))) = soil_keys.iter().find(|(_, v)| v.is_some()) {
                return bad(k, v, only_soil);
            }
            if let Some(s) = mat.influence {
                return bad("influence", &format!("{:?}", s.name()), only_soil);
            }
            if mat.initial_stress.is_some() {
                return bad("initial_stress", &"[..]", only_soil);
            }
            Ok(())
        }
        Model::Elastic | Model::DruckerPrager => check_soil_keys(file, m, mat),
    }
}

/// Checks the soil keys of material `m`, naming the key and its allowed range.
fn check_soil_keys(file: &str, m: usize, s: &MaterialSpec) -> Result<()> {
    let key = |k: &str| format!("material[{m}].{k}");
    let bad = |k: &str, v: f64, e: &str| Err(Error::invalid(file, key(k), v, e));
    let Some(e) = s.youngs_modulus else {
        return Err(Error::invalid(
            file,
            key("youngs_modulus"),
            "(missing)",
            "is required for a soil material",
        ));
    };
    if !(e > 0.0 && e.is_finite()) {
        return bad("youngs_modulus", e, "must be > 0");
    }
    let Some(nu) = s.poisson_ratio else {
        return Err(Error::invalid(
            file,
            key("poisson_ratio"),
            "(missing)",
            "is required for a soil material",
        ));
    };
    if !(nu > -1.0 && nu < 0.5) {
        return bad("poisson_ratio", nu, "is outside (-1, 0.5)");
    }
    if let Some(c) = s.cohesion {
        if !(c >= 0.0 && c.is_finite()) {
            return bad("cohesion", c, "must be ≥ 0");
        }
    }
    if s.model == Model::DruckerPrager {
        let phi = s.friction_angle.unwrap_or(30.0);
        if !(phi > 0.0 && phi < 90.0) {
            return bad("friction_angle", phi, "is outside (0, 90) degrees");
        }
        let psi = s.dilation_angle.unwrap_or(0.0);
        if !(psi >= 0.0 && psi <= phi) {
            return bad(
                "dilation_angle",
                psi,
                &format!("is outside [0, friction_angle = {phi}] degrees"),
            );
        }
        let beta = s.beta.unwrap_or(0.0);
        if !(-1.0..=1.0).contains(&beta) {
            return bad("beta", beta, "is outside [-1, 1]");
        }
    }
    for (k, v) in [
        ("hardening_cohesion", s.hardening_cohesion),
        ("hardening_friction", s.hardening_friction),
        ("hardening_dilation", s.hardening_dilation),
    ] {
        if let Some(v) = v {
            if !v.is_finite() {
                return bad(k, v, "must be finite");
            }
        }
    }
    if let Some(n) = s.compaction_exponent {
        if !(n >= 0.0 && n <= 20.0) {
            return bad("compaction_exponent", n, "is outside [0, 20]");
        }
    }
    if let Some(j) = s.compaction_j_min {
        if !(j > 0.0 && j < 1.0) {
            return bad("compaction_j_min", j, "is outside (0, 1)");
        }
    }
    if let Some(sc) = s.critical_stretch {
        if !(sc > 0.0) {
            return bad("critical_stretch", sc, "must be > 0");
        }
    }
    if let Some(g) = s.energy_release_rate {
        if !(g > 0.0 && g.is_finite()) {
            return bad("energy_release_rate", g, "must be > 0");
        }
        if s.critical_stretch.is_some() {
            return bad(
                "energy_release_rate",
                g,
                "cannot be given together with critical_stretch",
            );
        }
    }
    if let Some(mf) = s.horizon_factor {
        if !(mf >= 1.0 && mf <= 6.0) {
            return bad(
                "horizon_factor",
                mf,
                "is outside [1, 6] (the horizon must be at least one spacing)",
            );
        }
    }
    for (k, v) in [
        ("viscosity_quadratic", s.viscosity_quadratic),
        ("viscosity_linear", s.viscosity_linear),
        ("stabilisation", s.stabilisation),
    ] {
        if let Some(v) = v {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(k, v, "must be ≥ 0");
            }
        }
    }
    if let Some(v) = &s.initial_stress {
        if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
            return Err(Error::invalid(
                file,
                key("initial_stress"),
                format!("{v:?}"),
                "must be 6 finite components [xx, yy, zz, xy, yz, xz] (Pa)",
            ));
        }
    }
    for (k, v) in [
        ("gamma", s.gamma),
        ("energy", s.energy),
        ("pressure", s.pressure),
    ] {
        if let Some(v) = v {
            return bad(k, v, "applies only to model = \"ideal_gas\"");
        }
    }
    Ok(())
}
