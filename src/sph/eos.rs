//! Equations of state of the explosive gas (docs/method.md §4.8): [`GasEos`], one variant per
//! model: the ideal gas here, the JWL products in [`super::jwl`].

use crate::real::Real;
use crate::sph::jwl::Jwl;

/// Ideal-gas (γ-law) post-detonation gas, p = (γ − 1) ρ e (Eq. 22).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdealGas<T> {
    /// Adiabatic index γ.
    pub gamma: T,
}

impl<T: Real> IdealGas<T> {
    /// Pressure p = (γ − 1) ρ e (Eq. 22).
    #[inline]
    pub fn pressure(&self, rho: T, e: T) -> T {
        (self.gamma - T::one()) * rho * e
    }

    /// Sound speed c = √(γ p / ρ) (zero for non-positive pressure or density).
    #[inline]
    pub fn sound_speed(&self, rho: T, p: T) -> T {
        if rho > T::zero() && p > T::zero() {
            (self.gamma * p / rho).sqrt()
        } else {
            T::zero()
        }
    }

    /// Specific internal energy for a given pressure and density, e = p / ((γ − 1) ρ).
    pub fn energy_from_pressure(&self, rho: T, p: T) -> T {
        p / ((self.gamma - T::one()) * rho)
    }
}

/// The equation of state of a gas material, one variant per model (a new EOS is a variant
/// here and its own type beside [`IdealGas`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GasEos<T> {
    /// The γ-law gas (22).
    IdealGas(IdealGas<T>),
    /// Jones–Wilkins–Lee detonation products ([`Jwl`]), lit by the programmed burn
    /// ([`super::burn`]).
    Jwl(Jwl<T>),
}

impl<T: Real> GasEos<T> {
    /// Pressure at density `rho` and specific internal energy `e`.
    #[inline]
    pub fn pressure(&self, rho: T, e: T) -> T {
        match self {
            GasEos::IdealGas(g) => g.pressure(rho, e),
            GasEos::Jwl(j) => j.pressure(rho, e),
        }
    }

    /// Sound speed at density `rho`, specific internal energy `e` and pressure `p` (the
    /// ideal gas uses ρ and p, the JWL products ρ and e).
    #[inline]
    pub fn sound_speed(&self, rho: T, e: T, p: T) -> T {
        match self {
            GasEos::IdealGas(g) => g.sound_speed(rho, p),
            GasEos::Jwl(j) => j.sound_speed(rho, e),
        }
    }

    /// The detonation velocity of a burning explosive (None: lit at t = 0, all burnt).
    pub fn detonation_velocity(&self) -> Option<T> {
        match self {
            GasEos::IdealGas(_) => None,
            GasEos::Jwl(j) => Some(j.detonation_velocity),
        }
    }
}
