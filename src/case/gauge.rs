//! `[[gauge]]`: points at which a run records what an experiment's gauges would, sampled
//! every `output.gauge_every` steps into `gauges.csv` (docs/cases.md, "Gauges"). The spec
//! and its validation; the evaluation is [`crate::gauge`].

use super::choices::choice;
use super::Case;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

choice! {
    /// A quantity a gauge records.
    GaugeField {
        /// Pressure: the gas's p; the soil's −tr σ/3.
        Pressure = "pressure",
        /// σ_xx (the soil's Cauchy stress; −p for the gas).
        Sxx = "sxx",
        /// σ_yy.
        Syy = "syy",
        /// σ_zz.
        Szz = "szz",
        /// σ_xy (0 for the gas).
        Sxy = "sxy",
        /// σ_yz.
        Syz = "syz",
        /// σ_xz.
        Sxz = "sxz",
        /// Velocity, x component.
        Vx = "vx",
        /// Velocity, y component.
        Vy = "vy",
        /// Velocity, z component.
        Vz = "vz",
        /// |v|.
        Speed = "speed",
        /// Displacement, x component.
        Ux = "ux",
        /// Displacement, y component.
        Uy = "uy",
        /// Displacement, z component.
        Uz = "uz",
        /// Density ρ.
        Density = "density",
        /// The soil's damage (0 for the gas).
        Damage = "damage",
    } default Pressure
}

choice! {
    /// What a gauge's point follows.
    Follow {
        /// A fixed point in space (default).
        Space = "space",
        /// The particle nearest to the point at t = 0, as it moves.
        Material = "material",
    } default Space
}

/// The default of `output.gauge_every` (steps).
pub const DEFAULT_GAUGE_EVERY: u64 = 10;

/// One `[[gauge]]` table.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GaugeSpec {
    /// The gauge's name: its columns in `gauges.csv` are `<name>.<field>`.
    pub name: String,
    /// The point (D components, m).
    pub position: Vec<f64>,
    /// The quantities recorded, in this order.
    pub fields: Vec<GaugeField>,
    /// `"space"` (default) or `"material"`.
    #[serde(default)]
    pub follow: Follow,
}

impl Case {
    /// The gauge sampling interval in steps (`output.gauge_every`, default
    /// [`DEFAULT_GAUGE_EVERY`]).
    pub fn gauge_every(&self) -> u64 {
        self.output.gauge_every.unwrap_or(DEFAULT_GAUGE_EVERY)
    }

    /// Checks `output.gauge_every` and every `[[gauge]]` (names, positions, fields); whether a
    /// gauge lies in the model is checked against the particles ([`crate::gauge::Gauges`]).
    pub fn validate_gauges(&self, file: &str) -> Result<()> {
        if self.output.gauge_every == Some(0) {
            return Err(Error::invalid(
                file,
                "output.gauge_every",
                0,
                "must be ≥ 1 (steps between gauge samples)",
            ));
        }
        let d = self.dimension;
        for (g, spec) in self.gauges.iter().enumerate() {
            let key = |k: &str| format!("gauge[{g}].{k}");
            let ok_name = !spec.name.is_empty()
                && spec
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !ok_name {
                return Err(Error::invalid(
                    file,
                    key("name"),
                    format!("{:?}", spec.name),
                    "must be a non-empty name of letters, digits, '_' and '-' (it heads the gauge's columns)",
                ));
            }
            if let Some(h) = self.gauges[..g].iter().position(|o| o.name == spec.name) {
                return Err(Error::invalid(
                    file,
                    key("name"),
                    format!("{:?}", spec.name),
                    format!("is already the name of gauge[{h}] (gauge names must differ)"),
                ));
            }
            if spec.position.len() != d || spec.position.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    file,
                    key("position"),
                    format!("{:?}", spec.position),
                    format!("must have {d} finite components (dimension = {d})"),
                ));
            }
            if spec.fields.is_empty() {
                return Err(Error::invalid(
                    file,
                    key("fields"),
                    "[]",
                    format!("must name at least one of {:?}", GaugeField::NAMES),
                ));
            }
            for (k, f) in spec.fields.iter().enumerate() {
                if spec.fields[..k].contains(f) {
                    return Err(Error::invalid(
                        file,
                        key("fields"),
                        format!("{:?}", f.name()),
                        "is listed twice",
                    ));
                }
            }
        }
        Ok(())
    }
}
