//! The `[contact]` keys (docs/cases.md): contact between soil particles that are not bonded
//! ([`crate::contact`]), their range checks and their resolution into
//! [`crate::contact::Contact`]. Off unless `enabled = true`.

use super::Case;
use crate::contact::Contact;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The default contact-stiffness factor k_c (LAMMPS `pair peri`, after Silling's EMU manual).
pub const DEFAULT_STIFFNESS: f64 = 15.0;
/// The default contact distance s_d, in particle spacings (LAMMPS `pair peri`).
pub const DEFAULT_DISTANCE: f64 = 1.35;
/// The default cap f_X on the reference distance (LAMMPS `pair peri`).
pub const DEFAULT_REFERENCE_FRACTION: f64 = 0.9;

/// `[contact]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Switches the contact force on (default `false`).
    #[serde(default)]
    pub enabled: bool,
    /// k_c, the factor on the bond-based micromodulus β_D K/δ^{D+1}, in (0, 1e4].
    #[serde(default = "default_stiffness")]
    pub stiffness: f64,
    /// s_d, the contact distance in particle spacings, in (0, 3].
    #[serde(default = "default_distance")]
    pub distance: f64,
    /// f_X, the cap on a pair's contact distance as a fraction of its reference distance,
    /// in (0, 1].
    #[serde(default = "default_reference_fraction")]
    pub reference_fraction: f64,
}

fn default_stiffness() -> f64 {
    DEFAULT_STIFFNESS
}
fn default_distance() -> f64 {
    DEFAULT_DISTANCE
}
fn default_reference_fraction() -> f64 {
    DEFAULT_REFERENCE_FRACTION
}

impl Default for ContactSpec {
    fn default() -> Self {
        ContactSpec {
            enabled: false,
            stiffness: DEFAULT_STIFFNESS,
            distance: DEFAULT_DISTANCE,
            reference_fraction: DEFAULT_REFERENCE_FRACTION,
        }
    }
}

impl Case {
    /// Checks `[contact]`: the ranges and a soil material to act on.
    pub(crate) fn validate_contact(&self, file: &str) -> Result<()> {
        let Some(c) = &self.contact else {
            return Ok(());
        };
        let range = |k: &str, v: f64, lo: f64, hi: f64| -> Result<()> {
            if !(v > lo && v <= hi) {
                return Err(Error::invalid(
                    file,
                    format!("contact.{k}"),
                    v,
                    format!("must be in ({lo}, {hi}]"),
                ));
            }
            Ok(())
        };
        range("stiffness", c.stiffness, 0.0, 1e4)?;
        range("distance", c.distance, 0.0, 3.0)?;
        range("reference_fraction", c.reference_fraction, 0.0, 1.0)?;
        if !c.enabled {
            return Ok(());
        }
        if self.materials.iter().all(|m| m.model.is_gas()) {
            return Err(Error::invalid(
                file,
                "contact.enabled",
                true,
                "needs a soil material (contact acts between soil particles)",
            ));
        }
        Ok(())
    }

    /// The contact parameters of the run (`None` unless `[contact] enabled = true`).
    pub fn resolve_contact(&self) -> Option<Contact> {
        self.contact
            .as_ref()
            .filter(|c| c.enabled)
            .map(|c| Contact {
                stiffness: c.stiffness,
                distance: c.distance,
                reference_fraction: c.reference_fraction,
            })
    }
}
