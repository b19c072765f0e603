//! A soil material as the solver takes it: the constitutive model ([`SoilModel`]) with the
//! peridynamic parameters of its particles (horizon, influence function, bond failure,
//! artificial viscosity, stabilisation, initial stress). Built and range-checked by the case
//! stage (`case/model.rs`); nothing here knows the case format.

use crate::material::SoilModel;
use crate::pd::influence::Influence;
use crate::real::Real;

/// When a bond of this material breaks (docs/method.md §2.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BondFailure {
    /// At the critical stretch s_c (`f64::INFINITY`: never).
    CriticalStretch(f64),
    /// At the critical stretch derived from the energy release rate G_c (J/m²) and the
    /// particle's horizon.
    EnergyReleaseRate(f64),
}

/// A soil material, resolved and range-checked (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct SoilMaterial<T: Real> {
    /// Material name.
    pub name: String,
    /// Reference density ρ⁰.
    pub density: f64,
    /// Young's modulus E.
    pub youngs_modulus: f64,
    /// Poisson's ratio ν.
    pub poisson_ratio: f64,
    /// The constitutive model with its parameters in the run's precision.
    pub model: SoilModel<T>,
    /// Bond failure.
    pub failure: BondFailure,
    /// Horizon factor m, δ = m Δx.
    pub horizon_factor: f64,
    /// Influence function ω.
    pub influence: Influence,
    /// Artificial viscosity C_q.
    pub viscosity_quadratic: f64,
    /// Artificial viscosity C_l.
    pub viscosity_linear: f64,
    /// Zero-energy-mode stabilisation coefficient (0: off).
    pub stabilisation: f64,
    /// Initial Cauchy stress `[xx, yy, zz, xy, yz, xz]` (Pa, tension positive).
    pub initial_stress: [f64; 6],
}

impl<T: Real> SoilMaterial<T> {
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
}
