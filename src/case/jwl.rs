//! The case keys of a `model = "jwl"` explosive and of `[detonation]` (docs/cases.md): the
//! JWL parameters (or a `preset` that fills the ones not given), their range checks, and the
//! detonation points resolved into the programmed burn ([`crate::sph::burn::Burn`]), a point
//! outside every explosive particle refused.

use super::{Case, MaterialSpec, Model};
use crate::error::{Error, Result};
use crate::particles::Particles;
use crate::real::Real;
use crate::sim::Material;
use crate::sph::burn::{Burn, DEFAULT_WIDTH};
use crate::sph::jwl::{Jwl, JwlPreset, PRESETS};
use serde::{Deserialize, Serialize};

/// `[detonation]`: where and when the JWL explosives are lit.
#[derive(Clone, Debug, Deserialize, Serialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DetonationSpec {
    /// Detonation points (D components each, m): each explosive particle is lit from the
    /// nearest one.
    pub points: Vec<Vec<f64>>,
    /// Detonation time t_det (s, default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<f64>,
    /// Ramp width k of the burn fraction in initial smoothing lengths (default 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
}

/// The JWL keys of a material, named as in the case file, with their values (the spec's, or
/// else its preset's).
struct JwlKeys {
    a: f64,
    b: f64,
    r1: f64,
    r2: f64,
    omega: f64,
    energy: f64,
    detonation_velocity: f64,
    cj_pressure: f64,
}

/// The preset a material names (None without `preset`).
fn preset_of(file: &str, m: usize, s: &MaterialSpec) -> Result<Option<&'static JwlPreset>> {
    let Some(name) = s.preset.as_deref() else {
        return Ok(None);
    };
    let names: Vec<&str> = PRESETS.iter().map(|p| p.name).collect();
    let p = PRESETS.iter().find(|p| p.name == name).ok_or_else(|| {
        Error::invalid(
            file,
            format!("material[{m}].preset"),
            format!("{name:?}"),
            format!("must be {}", super::one_of(&names)),
        )
    })?;
    if s.density != p.density {
        return Err(Error::invalid(
            file,
            format!("material[{m}].density"),
            s.density,
            format!(
                "must be {} kg/m³ with preset = {name:?} (its parameters hold for that density; give every JWL key instead of the preset for another)",
                p.density
            ),
        ));
    }
    Ok(Some(p))
}

/// The keys of a `model = "jwl"` material, filled from its preset, each checked against its
/// range.
fn jwl_keys(file: &str, m: usize, s: &MaterialSpec) -> Result<JwlKeys> {
    let preset = preset_of(file, m, s)?;
    let key = |k: &str| format!("material[{m}].{k}");
    let get = |k: &str, v: Option<f64>, from: Option<f64>| -> Result<f64> {
        v.or(from).ok_or_else(|| {
            Error::invalid(
                file,
                key(k),
                "(missing)",
                "is required for model = \"jwl\" (or give preset = \"tnt\")",
            )
        })
    };
    let p = |f: fn(&JwlPreset) -> f64| preset.map(f);
    let k = JwlKeys {
        a: get("a", s.a, p(|p| p.a))?,
        b: get("b", s.b, p(|p| p.b))?,
        r1: get("r1", s.r1, p(|p| p.r1))?,
        r2: get("r2", s.r2, p(|p| p.r2))?,
        omega: get("omega", s.omega, p(|p| p.omega))?,
        energy: get("energy", s.energy, p(|p| p.energy))?,
        detonation_velocity: get(
            "detonation_velocity",
            s.detonation_velocity,
            p(|p| p.detonation_velocity),
        )?,
        cj_pressure: get("cj_pressure", s.cj_pressure, p(|p| p.cj_pressure))?,
    };
    let bad = |k: &str, v: f64, e: &str| Err(Error::invalid(file, key(k), v, e));
    let positive = |v: f64| v > 0.0 && v.is_finite();
    for (name, v) in [
        ("a", k.a),
        ("b", k.b),
        ("r2", k.r2),
        ("energy", k.energy),
        ("detonation_velocity", k.detonation_velocity),
        ("cj_pressure", k.cj_pressure),
    ] {
        if !positive(v) {
            return bad(name, v, "must be > 0");
        }
    }
    if !(k.r1 > k.r2 && k.r1.is_finite()) {
        return bad("r1", k.r1, &format!("must be > r2 = {}", k.r2));
    }
    if !(k.omega > 0.0 && k.omega < 1.0) {
        return bad("omega", k.omega, "is outside (0, 1)");
    }
    let rayleigh = s.density * k.detonation_velocity * k.detonation_velocity;
    if k.cj_pressure >= rayleigh {
        return bad(
            "cj_pressure",
            k.cj_pressure,
            &format!(
                "must be < ρ₀ D² = {rayleigh:.4e} Pa (the CJ volume 1 − P_CJ/(ρ₀D²) must be > 0)"
            ),
        );
    }
    for (name, v) in [("gamma", s.gamma), ("pressure", s.pressure)] {
        if let Some(v) = v {
            return bad(name, v, "applies only to model = \"ideal_gas\"");
        }
    }
    Ok(k)
}

/// A `model = "jwl"` material resolved into its [`Jwl`] parameters.
pub(super) fn resolve_jwl<T: Real>(file: &str, m: usize, s: &MaterialSpec) -> Result<Jwl<T>> {
    let k = jwl_keys(file, m, s)?;
    Ok(Jwl {
        a: T::lit(k.a),
        b: T::lit(k.b),
        r1: T::lit(k.r1),
        r2: T::lit(k.r2),
        omega: T::lit(k.omega),
        rho0: T::lit(s.density),
        detonation_velocity: T::lit(k.detonation_velocity),
        cj_pressure: T::lit(k.cj_pressure),
    })
}

/// The initial specific internal energy e₀ of a JWL material (its `energy`, else its
/// preset's); None for another model or a key that does not resolve.
pub(super) fn jwl_energy(s: &MaterialSpec) -> Option<f64> {
    if s.model != Model::Jwl {
        return None;
    }
    s.energy.or_else(|| {
        let name = s.preset.as_deref()?;
        PRESETS.iter().find(|p| p.name == name).map(|p| p.energy)
    })
}

/// The JWL keys given on a material of another model (`Some((key, value))` of the first).
pub(super) fn stray_jwl_key(s: &MaterialSpec) -> Option<(&'static str, String)> {
    if let Some(p) = &s.preset {
        return Some(("preset", format!("{p:?}")));
    }
    [
        ("a", s.a),
        ("b", s.b),
        ("r1", s.r1),
        ("r2", s.r2),
        ("omega", s.omega),
        ("detonation_velocity", s.detonation_velocity),
        ("cj_pressure", s.cj_pressure),
    ]
    .into_iter()
    .find_map(|(k, v)| v.map(|v| (k, v.to_string())))
}

impl Case {
    /// The range checks of `[detonation]` (the points' place in the charge is checked on
    /// the particles, [`Case::resolve_burn`]).
    pub(super) fn validate_detonation(&self, file: &str) -> Result<()> {
        let Some(det) = &self.detonation else {
            return Ok(());
        };
        let bad = |k: &str, v: &dyn std::fmt::Display, e: &str| Err(Error::invalid(file, k, v, e));
        if !self.materials.iter().any(|m| m.model == Model::Jwl) {
            return bad(
                "detonation",
                &"[..]",
                "needs a material of model = \"jwl\" (the ideal gas is all burnt at t = 0)",
            );
        }
        if det.points.is_empty() {
            return bad("detonation.points", &"[]", "must list at least one point");
        }
        for (k, pt) in det.points.iter().enumerate() {
            if pt.len() != self.dimension || pt.iter().any(|x| !x.is_finite()) {
                return bad(
                    &format!("detonation.points[{k}]"),
                    &format!("{pt:?}"),
                    &format!("must have {} finite components", self.dimension),
                );
            }
        }
        if let Some(t) = det.time {
            if !(t >= 0.0 && t.is_finite()) {
                return bad("detonation.time", &t, "must be ≥ 0");
            }
        }
        if let Some(w) = det.width {
            if !(w > 0.0 && w <= 10.0) {
                return bad(
                    "detonation.width",
                    &w,
                    "is outside (0, 10] smoothing lengths",
                );
            }
        }
        Ok(())
    }

    /// The programmed burn of the case ([`Burn`], off without `[detonation]`). Each point
    /// must lie within one lattice spacing Δx of some JWL particle's reference position (a
    /// point outside every explosive particle would light nothing where it stands).
    pub(super) fn resolve_burn<T: Real, const D: usize>(
        &self,
        file: &str,
        p: &Particles<T, D>,
        materials: &[Material<T>],
    ) -> Result<Burn> {
        let Some(det) = &self.detonation else {
            return Ok(Burn::default());
        };
        let is_jwl = |i: usize| {
            matches!(
                &materials[p.material[i] as usize],
                Material::Gas {
                    eos: crate::sph::eos::GasEos::Jwl(_),
                    ..
                }
            )
        };
        let mut points = Vec::new();
        for (k, pt) in det.points.iter().enumerate() {
            let inside = (0..p.len()).any(|i| {
                let r2: f64 = (0..D).map(|a| (p.x0[i][a].to_f64() - pt[a]).powi(2)).sum();
                is_jwl(i) && r2.sqrt() <= p.spacing[i].to_f64()
            });
            if !inside {
                return Err(Error::invalid(
                    file,
                    format!("detonation.points[{k}]"),
                    format!("{pt:?}"),
                    "lies outside every explosive (model = \"jwl\") particle: it must be within one lattice spacing of one",
                ));
            }
            let mut x = [0.0; 3];
            x[..D].copy_from_slice(&pt[..D]);
            points.push(x);
        }
        Ok(Burn {
            points,
            time: det.time.unwrap_or(0.0),
            width: det.width.unwrap_or(DEFAULT_WIDTH),
        })
    }
}
