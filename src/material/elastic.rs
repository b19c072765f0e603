//! Isotropic linear elasticity (the `Dᵉ` of Eqs. (29), (37), (48)) and the compaction
//! (bulk-stiffening) response of the soil (docs/method.md §3.5).

use super::{check, MaterialError};
use crate::real::Real;
use nalgebra::Matrix3;

/// Isotropic elastic moduli: bulk modulus `K` and shear modulus `μ` (Pa).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticParams<T: Real> {
    /// Bulk modulus `K` (Pa), `> 0`.
    pub bulk: T,
    /// Shear modulus `μ = G` (Pa), `> 0`.
    pub shear: T,
}

impl<T: Real> ElasticParams<T> {
    /// From Young's modulus `E > 0` (key `youngs_modulus`) and Poisson's ratio
    /// `−1 < ν < 0.5` (key `poisson_ratio`): `K = E / (3(1 − 2ν))`, `μ = E / (2(1 + ν))`.
    pub fn from_young_poisson(
        youngs_modulus: f64,
        poisson_ratio: f64,
    ) -> Result<Self, MaterialError> {
        check(
            "youngs_modulus",
            youngs_modulus,
            "(0, inf)",
            youngs_modulus > 0.0 && youngs_modulus.is_finite(),
        )?;
        check(
            "poisson_ratio",
            poisson_ratio,
            "(-1, 0.5)",
            poisson_ratio > -1.0 && poisson_ratio < 0.5,
        )?;
        let bulk = youngs_modulus / (3.0 * (1.0 - 2.0 * poisson_ratio));
        let shear = youngs_modulus / (2.0 * (1.0 + poisson_ratio));
        Ok(Self {
            bulk: T::lit(bulk),
            shear: T::lit(shear),
        })
    }

    /// From the bulk modulus `K > 0` (key `bulk_modulus`) and the shear modulus `μ > 0`
    /// (key `shear_modulus`).
    pub fn from_bulk_shear(bulk_modulus: f64, shear_modulus: f64) -> Result<Self, MaterialError> {
        check(
            "bulk_modulus",
            bulk_modulus,
            "(0, inf)",
            bulk_modulus > 0.0 && bulk_modulus.is_finite(),
        )?;
        check(
            "shear_modulus",
            shear_modulus,
            "(0, inf)",
            shear_modulus > 0.0 && shear_modulus.is_finite(),
        )?;
        Ok(Self {
            bulk: T::lit(bulk_modulus),
            shear: T::lit(shear_modulus),
        })
    }

    /// Young's modulus `E = 9Kμ / (3K + μ)`.
    pub fn youngs_modulus(&self) -> T {
        T::lit(9.0) * self.bulk * self.shear / (T::lit(3.0) * self.bulk + self.shear)
    }

    /// Poisson's ratio `ν = (3K − 2μ) / (2(3K + μ))`.
    pub fn poisson_ratio(&self) -> T {
        let three_k = T::lit(3.0) * self.bulk;
        (three_k - T::lit(2.0) * self.shear) / (T::lit(2.0) * (three_k + self.shear))
    }

    /// P-wave (constrained) modulus `K + 4μ/3`.
    pub fn p_wave_modulus(&self) -> T {
        p_wave_modulus(self.bulk, self.shear)
    }

    /// P-wave speed `√((K + 4μ/3)/ρ)` at density `rho`.
    pub fn sound_speed(&self, rho: T) -> T {
        sound_speed(self.bulk, self.shear, rho)
    }
}

/// P-wave (constrained) modulus `K + 4μ/3`.
#[inline]
pub fn p_wave_modulus<T: Real>(bulk: T, shear: T) -> T {
    bulk + T::lit(4.0 / 3.0) * shear
}

/// P-wave speed `c_p = √((K + 4μ/3)/ρ)` (docs/method.md §3.5).
#[inline]
pub fn sound_speed<T: Real>(bulk: T, shear: T, rho: T) -> T {
    (p_wave_modulus(bulk, shear) / rho).sqrt()
}

/// Compaction response: the tangent bulk modulus stiffens under volumetric compression,
/// `K_t = K₀ J⁻ⁿ` for `J < 1` (with `J` clipped below at `j_min`) and `K_t = K₀` for `J ≥ 1`
/// (docs/method.md §3.5). `n = 0` switches it off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compaction<T: Real> {
    /// Exponent `n ≥ 0` (key `compaction_exponent`; 0 = off).
    pub exponent: T,
    /// Lower clip of `J`, in `(0, 1)` (key `compaction_j_min`).
    pub j_min: T,
}

impl<T: Real> Default for Compaction<T> {
    /// `n = 4`, `j_min = 0.05` (docs/method.md §3.5: on by default for soil).
    fn default() -> Self {
        Self {
            exponent: T::lit(4.0),
            j_min: T::lit(0.05),
        }
    }
}

impl<T: Real> Compaction<T> {
    /// Validated compaction parameters: `compaction_exponent ≥ 0`, `compaction_j_min ∈ (0, 1)`.
    pub fn new(compaction_exponent: f64, compaction_j_min: f64) -> Result<Self, MaterialError> {
        check(
            "compaction_exponent",
            compaction_exponent,
            "[0, inf)",
            compaction_exponent >= 0.0 && compaction_exponent.is_finite(),
        )?;
        check(
            "compaction_j_min",
            compaction_j_min,
            "(0, 1)",
            compaction_j_min > 0.0 && compaction_j_min < 1.0,
        )?;
        Ok(Self {
            exponent: T::lit(compaction_exponent),
            j_min: T::lit(compaction_j_min),
        })
    }

    /// No compaction (`K_t = K₀` always).
    pub fn off() -> Self {
        Self {
            exponent: T::zero(),
            j_min: T::lit(0.05),
        }
    }

    /// Tangent bulk modulus `K_t(J) = K₀ max(J, j_min)⁻ⁿ` for `J < 1`, `K₀` otherwise.
    /// A non-finite `J` is treated like `j_min` (the stiffest response).
    #[inline]
    pub fn tangent_bulk(&self, k0: T, j: T) -> T {
        if self.exponent == T::zero() || (j.finite() && j >= T::one()) {
            return k0;
        }
        let jc = if j.finite() && j > self.j_min {
            j
        } else {
            self.j_min
        };
        k0 * jc.powf(-self.exponent)
    }
}

/// Mean stress `p = tr σ / 3` (tension positive).
#[inline]
pub fn mean_stress<T: Real>(sigma: &Matrix3<T>) -> T {
    sigma.trace() / T::lit(3.0)
}

/// Deviatoric part `dev a = a − (tr a / 3) I`.
#[inline]
pub fn deviator<T: Real>(a: &Matrix3<T>) -> Matrix3<T> {
    let m = mean_stress(a);
    let mut d = *a;
    for i in 0..3 {
        d[(i, i)] -= m;
    }
    d
}

/// Elastic stress increment `Δσ = Dᵉ:γ = K tr(γ) I + 2μ dev(γ)` (48), with the bulk modulus
/// given explicitly (pass the compaction tangent `K_t(J)`).
#[inline]
pub fn trial_increment<T: Real>(bulk: T, shear: T, gamma: &Matrix3<T>) -> Matrix3<T> {
    let tr = gamma.trace();
    let mut ds = deviator(gamma) * (T::lit(2.0) * shear);
    for i in 0..3 {
        ds[(i, i)] += bulk * tr;
    }
    ds
}

/// Inverse of [`trial_increment`]: the strain `Dᵉ⁻¹:Δσ = tr(Δσ)/(9K) I + dev(Δσ)/(2μ)`.
#[inline]
pub fn compliance<T: Real>(bulk: T, shear: T, dsigma: &Matrix3<T>) -> Matrix3<T> {
    let tr = dsigma.trace();
    let mut e = deviator(dsigma) / (T::lit(2.0) * shear);
    for i in 0..3 {
        e[(i, i)] += tr / (T::lit(9.0) * bulk);
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn young_poisson_roundtrip() {
        let p = ElasticParams::<f64>::from_young_poisson(150e6, 0.3).unwrap();
        assert!((p.bulk - 125e6).abs() < 1e-6);
        assert!((p.shear - 150e6 / 2.6).abs() < 1e-6);
        assert!((p.youngs_modulus() - 150e6).abs() < 1e-6);
        assert!((p.poisson_ratio() - 0.3).abs() < 1e-14);
        // reference sand of docs/method.md §9: c_p ≈ 330 m/s
        let cp = p.sound_speed(1900.0);
        let expect = ((125e6 + 4.0 / 3.0 * 150e6 / 2.6) / 1900.0f64).sqrt();
        assert!((cp - expect).abs() < 1e-12);
        assert!((cp - 330.0).abs() < 5.0, "{cp}");
    }

    #[test]
    fn trial_increment_matches_lame_form() {
        let p = ElasticParams::<f64>::from_young_poisson(150e6, 0.3).unwrap();
        let gam = Matrix3::new(1e-4, 2e-5, -3e-5, 2e-5, -5e-5, 1e-5, -3e-5, 1e-5, 2e-5);
        let lambda = p.bulk - 2.0 / 3.0 * p.shear;
        let lame = Matrix3::identity() * (lambda * gam.trace()) + gam * (2.0 * p.shear);
        let d = trial_increment(p.bulk, p.shear, &gam);
        assert!((d - lame).norm() <= 1e-14 * lame.norm());
        let back = compliance(p.bulk, p.shear, &d);
        assert!((back - gam).norm() <= 1e-14 * gam.norm());
    }

    #[test]
    fn compaction_tangent_bulk() {
        let c = Compaction::<f64>::default();
        let k0 = 1e8;
        assert_eq!(c.tangent_bulk(k0, 0.5), 16.0 * k0);
        assert_eq!(c.tangent_bulk(k0, 1.0), k0);
        assert_eq!(c.tangent_bulk(k0, 1.7), k0);
        // clipped at j_min = 0.05
        let clip = k0 * 0.05f64.powi(-4);
        assert!((c.tangent_bulk(k0, 0.01) - clip).abs() <= 1e-12 * clip);
        assert!((c.tangent_bulk(k0, -0.3) - clip).abs() <= 1e-12 * clip);
        assert!((c.tangent_bulk(k0, f64::NAN) - clip).abs() <= 1e-12 * clip);
        assert_eq!(Compaction::<f64>::off().tangent_bulk(k0, 0.5), k0);
        let c32 = Compaction::<f32>::default();
        assert!((c32.tangent_bulk(1.0, 0.5) - 16.0).abs() < 1e-5);
    }

    #[test]
    fn validation_messages_name_the_key() {
        let e = ElasticParams::<f64>::from_young_poisson(150e6, 0.5)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "poisson_ratio = 0.5 is outside (-1, 0.5)");
        let e = ElasticParams::<f64>::from_young_poisson(150e6, -1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("poisson_ratio"), "{e}");
        let e = ElasticParams::<f64>::from_young_poisson(-1.0, 0.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("youngs_modulus") && e.contains("-1"), "{e}");
        let e = ElasticParams::<f64>::from_bulk_shear(-5.0, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bulk_modulus"), "{e}");
        let e = ElasticParams::<f64>::from_bulk_shear(5.0, 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("shear_modulus"), "{e}");
        let e = ElasticParams::<f64>::from_young_poisson(f64::NAN, 0.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("youngs_modulus"), "{e}");
        let e = Compaction::<f64>::new(-1.0, 0.05).unwrap_err().to_string();
        assert!(e.contains("compaction_exponent"), "{e}");
        let e = Compaction::<f64>::new(4.0, 1.0).unwrap_err().to_string();
        assert!(e.contains("compaction_j_min"), "{e}");
    }
}
