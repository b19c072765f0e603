//! Monaghan's cubic spline kernel W(r, h) with support κh = 2h, normalised in D = 1, 2, 3
//! (docs/method.md §4.1).

use crate::linalg::Vector;
use crate::real::Real;

/// Support radius in units of h (κ).
pub const SUPPORT: f64 = 2.0;

/// Normalisation σ_D / h^D of the cubic spline: 2/3, 10/(7π), 1/π for D = 1, 2, 3.
#[inline]
pub fn norm<T: Real, const D: usize>(h: T) -> T {
    let s = match D {
        1 => 2.0 / 3.0,
        2 => 10.0 / (7.0 * std::f64::consts::PI),
        3 => 1.0 / std::f64::consts::PI,
        _ => panic!("dimension {D} is not supported"),
    };
    let mut hd = h;
    for _ in 1..D {
        hd *= h;
    }
    T::lit(s) / hd
}

/// W(r, h) = σ_D/h^D · {1 − 3/2 q² + 3/4 q³ (q < 1); ¼(2 − q)³ (1 ≤ q < 2); 0}, q = r/h.
#[inline]
pub fn w<T: Real, const D: usize>(r: T, h: T) -> T {
    let q = r / h;
    let one = T::one();
    let two = T::lit(2.0);
    let f = if q < one {
        one - T::lit(1.5) * q * q + T::lit(0.75) * q * q * q
    } else if q < two {
        let t = two - q;
        T::lit(0.25) * t * t * t
    } else {
        T::zero()
    };
    norm::<T, D>(h) * f
}

/// ∂W/∂r (r, h).
#[inline]
pub fn dw_dr<T: Real, const D: usize>(r: T, h: T) -> T {
    let q = r / h;
    let one = T::one();
    let two = T::lit(2.0);
    let f = if q < one {
        T::lit(-3.0) * q + T::lit(2.25) * q * q
    } else if q < two {
        let t = two - q;
        T::lit(-0.75) * t * t
    } else {
        T::zero()
    };
    norm::<T, D>(h) * f / h
}

/// (∂W/∂r)/r at r² = `r2` for the pair smoothing length of inverse `inv_h`, so that
/// ∇_A W_AB = F · (x_A − x_B): σ_D h^−(D+2) · {−3 + 9/4 q (q < 1); −¾ (2 − q)²/q (1 ≤ q < 2); 0},
/// q = r/h. One square root, and one division in the outer shell only; the power of 1/h is
/// formed by products. Agrees with [`dw_dr`]`/r` to round-off.
#[inline(always)]
pub fn grad_factor<T: Real, const D: usize>(r2: T, inv_h: T) -> T {
    let q = r2.sqrt() * inv_h;
    let one = T::one();
    let two = T::lit(2.0);
    let g = if q < one {
        T::lit(-3.0) + T::lit(2.25) * q
    } else if q < two {
        let t = two - q;
        T::lit(-0.75) * t * t / q
    } else {
        return T::zero();
    };
    let s = match D {
        1 => 2.0 / 3.0,
        2 => 10.0 / (7.0 * std::f64::consts::PI),
        3 => 1.0 / std::f64::consts::PI,
        _ => panic!("dimension {D} is not supported"),
    };
    // h^−(D+2)
    let ih2 = inv_h * inv_h;
    let mut p = ih2;
    for _ in 0..D {
        p *= inv_h;
    }
    T::lit(s) * p * g
}

/// ∇_A W_AB = ∂W/∂r · (x_A − x_B)/r, with `xab` = x_A − x_B and r = |xab| > 0.
#[inline]
pub fn grad_w<T: Real, const D: usize>(xab: &Vector<T, D>, r: T, h: T) -> Vector<T, D> {
    xab * (dw_dr::<T, D>(r, h) / r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫W dV by a midpoint rule on a fine lattice.
    fn integral<T: Real, const D: usize>(h: f64, n: usize) -> f64 {
        let dx = 4.0 * h / n as f64;
        let total = n.pow(D as u32);
        let mut s = 0.0;
        for k in 0..total {
            let mut t = k;
            let mut r2 = 0.0;
            for _ in 0..D {
                let c = -2.0 * h + (t % n) as f64 * dx + 0.5 * dx;
                t /= n;
                r2 += c * c;
            }
            s += w::<T, D>(T::lit(r2.sqrt()), T::lit(h)).to_f64();
        }
        s * dx.powi(D as i32)
    }

    #[test]
    fn kernel_is_normalised_in_1d_2d_3d_f32_f64() {
        assert!((integral::<f64, 1>(0.7, 4000) - 1.0).abs() < 1e-6);
        assert!((integral::<f64, 2>(0.7, 800) - 1.0).abs() < 1e-5);
        assert!((integral::<f64, 3>(0.7, 160) - 1.0).abs() < 1e-4);
        assert!((integral::<f32, 1>(0.7, 4000) - 1.0).abs() < 1e-4);
        assert!((integral::<f32, 2>(0.7, 800) - 1.0).abs() < 1e-4);
        assert!((integral::<f32, 3>(0.7, 160) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn derivative_matches_finite_difference_and_is_continuous() {
        let h = 0.3;
        for &r in &[0.05, 0.2, 0.29, 0.31, 0.45, 0.59] {
            let e = 1e-6;
            let fd = (w::<f64, 3>(r + e, h) - w::<f64, 3>(r - e, h)) / (2.0 * e);
            assert!((fd - dw_dr::<f64, 3>(r, h)).abs() < 1e-6 * (1.0 + fd.abs()));
        }
        for &r in &[0.01, 0.05, 0.2, 0.29, 0.3, 0.31, 0.45, 0.59] {
            let want = dw_dr::<f64, 3>(r, h) / r;
            let got = grad_factor::<f64, 3>(r * r, 1.0 / h);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "{r}: {got} vs {want}"
            );
            let got2 = grad_factor::<f64, 2>(r * r, 1.0 / h);
            let want2 = dw_dr::<f64, 2>(r, h) / r;
            assert!((got2 - want2).abs() <= 1e-12 * want2.abs());
        }
        assert_eq!(grad_factor::<f64, 3>(0.36, 1.0 / 0.3), 0.0);
        assert_eq!(w::<f64, 2>(0.6, 0.3), 0.0);
        assert_eq!(dw_dr::<f64, 2>(0.6, 0.3), 0.0);
    }
}
