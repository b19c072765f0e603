//! The programmed burn of the JWL explosives (docs/method.md, "JWL detonation products and
//! the programmed burn"; Wilkins 1964; the time-based burn fraction of LS-DYNA's
//! `*MAT_HIGH_EXPLOSIVE_BURN`): each explosive particle is lit at
//!
//! t_L = t_det + min_k |X − X_k| / D
//!
//! (its reference position X, the detonation points X_k, the material's detonation velocity
//! D), and its products' pressure is F p_JWL with the burn fraction
//!
//! F = clamp((t − t_L) D / (k h₀), 0, 1),
//!
//! h₀ = η Δx its initial smoothing length and k the ramp width in smoothing lengths. t_L is
//! a function of the reference position alone, evaluated where it is needed: nothing of the
//! burn is stored, so a checkpoint restart, any thread count or rank split, and the storage
//! order give the same bits.

use crate::linalg::Vector;
use crate::real::Real;

/// The ramp width k of the burn fraction (in initial smoothing lengths) by default.
pub const DEFAULT_WIDTH: f64 = 2.0;

/// The detonation of a run: its points, time and ramp width (none: every explosive is all
/// burnt from t = 0, the paper's instantaneous detonation).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Burn {
    /// Detonation points X_k (unused components 0).
    pub points: Vec<[f64; 3]>,
    /// Detonation time t_det (s).
    pub time: f64,
    /// Ramp width k (initial smoothing lengths).
    pub width: f64,
}

impl Burn {
    /// Whether a detonation is set (else F = 1 everywhere).
    pub fn is_on(&self) -> bool {
        !self.points.is_empty()
    }

    /// Lighting time t_L = t_det + min_k |X − X_k| / D of a particle at reference position
    /// `x0` in an explosive of detonation velocity `d` (f64, the same bits for any precision
    /// of the run's state).
    pub fn lighting_time<T: Real, const D: usize>(&self, x0: &Vector<T, D>, d: f64) -> f64 {
        let r = self
            .points
            .iter()
            .map(|pk| {
                (0..D)
                    .map(|a| (x0[a].to_f64() - pk[a]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        self.time + r / d
    }

    /// Burn fraction F = clamp((t − t_L) D / (k h₀), 0, 1) at time `t` of a particle lit at
    /// `t_l`, with detonation velocity `d` and initial smoothing length `h0`.
    pub fn fraction(&self, t: f64, t_l: f64, d: f64, h0: f64) -> f64 {
        ((t - t_l) * d / (self.width * h0)).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lighting_time_is_the_nearest_point_over_d_and_the_fraction_ramps() {
        let b = Burn {
            points: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            time: 1e-6,
            width: 2.0,
        };
        let x = Vector::<f64, 2>::new(0.7, 0.4);
        // nearer to the second point: √(0.09 + 0.16) = 0.5
        assert_eq!(b.lighting_time(&x, 5000.0), 1e-6 + 0.5 / 5000.0);
        let (tl, h0) = (1e-4, 1e-3);
        assert_eq!(b.fraction(tl - 1e-9, tl, 5000.0, h0), 0.0);
        assert_eq!(b.fraction(tl, tl, 5000.0, h0), 0.0);
        // a quarter of the ramp: (t − t_L) D = ½ h₀ = ¼ of k h₀
        let f = b.fraction(tl + 0.5 * h0 / 5000.0, tl, 5000.0, h0);
        assert!((f - 0.25).abs() < 1e-12, "{f}");
        assert_eq!(b.fraction(tl + 1.0, tl, 5000.0, h0), 1.0);
    }
}
