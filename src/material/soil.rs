//! Soil material of a case: the constitutive model plus the peridynamic parameters
//! (horizon, influence function, failure, viscosity), checked key by key.

use crate::case::MaterialSpec;
use crate::error::{Error, Result};

/// A soil material as read from a case (SI units, angles in degrees as in the file).
#[derive(Clone, Debug)]
pub struct SoilMaterial {
    /// Material name.
    pub name: String,
    /// `"elastic"` or `"drucker_prager"`.
    pub model: String,
    /// Reference density ρ⁰.
    pub density: f64,
    /// Young's modulus E.
    pub youngs_modulus: f64,
    /// Poisson's ratio ν.
    pub poisson_ratio: f64,
    /// Cohesion c′.
    pub cohesion: f64,
    /// Friction angle φ′ (degrees).
    pub friction_angle: f64,
    /// Dilation angle ψ′ (degrees).
    pub dilation_angle: f64,
    /// β of Eq. (26).
    pub beta: f64,
    /// Hardening moduli H^c, H^φ, H^ψ (Eq. 31).
    pub hardening: [f64; 3],
    /// Compaction exponent n (0: off).
    pub compaction_exponent: f64,
    /// J floor of the compaction stiffening.
    pub compaction_j_min: f64,
    /// Bond critical stretch s_c (∞: no failure).
    pub critical_stretch: f64,
    /// Horizon factor m, δ = m Δx.
    pub horizon_factor: f64,
    /// Influence function name.
    pub influence: String,
    /// Artificial viscosity C_q.
    pub viscosity_quadratic: f64,
    /// Artificial viscosity C_l.
    pub viscosity_linear: f64,
    /// Zero-energy-mode stabilisation coefficient.
    pub stabilisation: f64,
    /// Energy release rate G_c, when s_c is derived from it.
    pub energy_release_rate: Option<f64>,
    /// Initial Cauchy stress `[xx, yy, zz, xy, yz, xz]` (Pa, tension positive).
    pub initial_stress: [f64; 6],
}

impl SoilMaterial {
    /// Bulk modulus K = E / (3(1 − 2ν)).
    pub fn bulk(&self) -> f64 {
        self.youngs_modulus / (3.0 * (1.0 - 2.0 * self.poisson_ratio))
    }
    /// Shear modulus G = E / (2(1 + ν)).
    pub fn shear(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }
    /// P-wave speed √((K + 4G/3)/ρ).
    pub fn p_wave_speed(&self) -> f64 {
        ((self.bulk() + 4.0 * self.shear() / 3.0) / self.density).sqrt()
    }

    /// Reads and checks material `m` of a case.
    pub fn from_spec(file: &str, m: usize, s: &MaterialSpec, dim: usize) -> Result<Self> {
        validate_soil(file, m, s)?;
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
        let dp = s.model == "drucker_prager";
        Ok(SoilMaterial {
            name: s.name.clone(),
            model: s.model.clone(),
            density: s.density,
            youngs_modulus: s.youngs_modulus.unwrap_or(0.0),
            poisson_ratio: s.poisson_ratio.unwrap_or(0.0),
            cohesion: s.cohesion.unwrap_or(0.0),
            friction_angle: s.friction_angle.unwrap_or(if dp { 30.0 } else { 0.0 }),
            dilation_angle: s.dilation_angle.unwrap_or(0.0),
            beta: s.beta.unwrap_or(0.0),
            hardening: [
                s.hardening_cohesion.unwrap_or(0.0),
                s.hardening_friction.unwrap_or(0.0),
                s.hardening_dilation.unwrap_or(0.0),
            ],
            compaction_exponent: s.compaction_exponent.unwrap_or(4.0),
            compaction_j_min: s.compaction_j_min.unwrap_or(0.05),
            critical_stretch: s.critical_stretch.unwrap_or(f64::INFINITY),
            horizon_factor: s.horizon_factor.unwrap_or(3.015),
            influence: s.influence.clone().unwrap_or_else(|| "constant".into()),
            viscosity_quadratic: s.viscosity_quadratic.unwrap_or(1.5),
            viscosity_linear: s.viscosity_linear.unwrap_or(0.06),
            stabilisation: s.stabilisation.unwrap_or(0.0),
            energy_release_rate: s.energy_release_rate,
            initial_stress,
        })
    }
}

/// Checks the soil keys of material `m`, naming the key and its allowed range.
pub fn validate_soil(file: &str, m: usize, s: &MaterialSpec) -> Result<()> {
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
    if s.model == "drucker_prager" {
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
    if let Some(inf) = &s.influence {
        if !["constant", "linear", "inverse"].contains(&inf.as_str()) {
            return Err(Error::invalid(
                file,
                key("influence"),
                format!("{inf:?}"),
                "must be \"constant\", \"linear\" or \"inverse\"",
            ));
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
