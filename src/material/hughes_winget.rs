//! Hughes–Winget incrementally objective stress update, Eqs. (42)–(51), α = ½
//! (docs/method.md §3.3–§3.4).
//!
//! With the deformation gradient at the midpoint configuration `F_{n+½}` (43) and the
//! referential gradient of the displacement increment `∇Δu` (44), the caller forms the
//! spatial increment gradient `G = ∇Δu · F_{n+½}⁻¹` (45). It splits into the strain increment
//! `γ = sym G` (46) and the spin increment `ω = skew G` (47). The stress of the previous step
//! is rotated with the Cayley transform of the spin,
//!
//! ```text
//! Q = (I − ½ω)⁻¹ (I + ½ω),        σ̂_n = Q σ_n Qᵀ,
//! ```
//!
//! and the trial stress is `σ̂_n + Dᵉ:γ` (48)–(49).
//!
//! **Correction of the paper.** The printed Eq. (50), `σ̂ = Ωᵀ σ Ω` with
//! `Ω = I + (I − ½ω)⁻¹ ω` (51), is wrong: since `(I − ½ω)⁻¹(I + ½ω) = I + (I − ½ω)⁻¹ω`, its
//! `Ω` *is* `Q`, and `Ωᵀ σ Ω = Qᵀ σ Q` rotates the stress by the inverse rotation. Its trace
//! (and every invariant) is exact, but the tensor is not: for a 30° rigid rotation of a stress
//! with shear it is off by MPa. The corrected form `Q σ Qᵀ` is implemented here; for a rigid
//! rotation it reproduces `R σ₀ Rᵀ` to round-off (see the tests).

use crate::linalg::inverse;
use crate::real::Real;
use nalgebra::Matrix3;

/// Splits the increment gradient `G` into the strain increment `γ = ½(G + Gᵀ)` (46) and the
/// spin increment `ω = ½(G − Gᵀ)` (47).
#[inline]
pub fn rate_and_spin<T: Real>(g: &Matrix3<T>) -> (Matrix3<T>, Matrix3<T>) {
    let half = T::lit(0.5);
    let gt = g.transpose();
    ((g + gt) * half, (g - gt) * half)
}

/// Incremental rotation `Q = (I − ½ω)⁻¹ (I + ½ω)` of the Hughes–Winget algorithm (the
/// corrected Eqs. (50)–(51)); `omega` is the skew spin increment (47).
///
/// `Q` is orthogonal for any skew `ω` (it is the Cayley transform), and `I − ½ω` is always
/// invertible since the eigenvalues of a skew matrix are imaginary. Should `omega` not be
/// finite, the identity is returned.
#[inline]
pub fn rotation_increment<T: Real>(omega: &Matrix3<T>) -> Matrix3<T> {
    let half = T::lit(0.5);
    let id = Matrix3::<T>::identity();
    match inverse(&(id - omega * half)) {
        Some(inv) => inv * (id + omega * half),
        None => id,
    }
}

/// Rotated stress `σ̂ = Q σ Qᵀ` (the corrected Eq. (50)).
#[inline]
pub fn rotate<T: Real>(q: &Matrix3<T>, sigma: &Matrix3<T>) -> Matrix3<T> {
    q * sigma * q.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_z(theta: f64) -> Matrix3<f64> {
        let (s, c) = theta.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    fn sigma0() -> Matrix3<f64> {
        // MPa
        Matrix3::new(1.0, 0.5, 0.2, 0.5, -2.0, 0.3, 0.2, 0.3, 0.7)
    }

    /// The misprinted Eq. (50)–(51): `Ωᵀ σ Ω`, `Ω = I + (I − ½ω)⁻¹ ω`. Test only.
    fn misprinted(omega: &Matrix3<f64>, sigma: &Matrix3<f64>) -> Matrix3<f64> {
        let id = Matrix3::identity();
        let big_omega = id + inverse(&(id - omega * 0.5)).unwrap() * omega;
        big_omega.transpose() * sigma * big_omega
    }

    /// Runs the 30° rigid rotation in `n` increments, returning (corrected, misprinted, max |γ|).
    fn rigid_rotation(n: usize) -> (Matrix3<f64>, Matrix3<f64>, f64) {
        let total = 30f64.to_radians();
        let mut s_ok = sigma0();
        let mut s_bad = sigma0();
        let mut max_gamma: f64 = 0.0;
        for k in 0..n {
            let f_n = rot_z(total * k as f64 / n as f64);
            let f_n1 = rot_z(total * (k + 1) as f64 / n as f64);
            let f_half = (f_n + f_n1) * 0.5;
            let grad_du = f_n1 - f_n;
            let g = grad_du * inverse(&f_half).unwrap();
            let (gamma, omega) = rate_and_spin(&g);
            max_gamma = max_gamma.max(gamma.abs().max());
            let q = rotation_increment(&omega);
            s_ok = rotate(&q, &s_ok);
            s_bad = misprinted(&omega, &s_bad);
        }
        (s_ok, s_bad, max_gamma)
    }

    #[test]
    fn rigid_rotation_30deg_is_objective_whole_tensor() {
        let (s_ok, _, max_gamma) = rigid_rotation(200);
        let r = rot_z(30f64.to_radians());
        let exact = r * sigma0() * r.transpose();
        let rel = (s_ok - exact).norm() / exact.norm();
        assert!(rel <= 1e-12, "relative error {rel:e}");
        assert!(
            max_gamma <= 1e-15,
            "strain increment of a rigid rotation {max_gamma:e}"
        );
    }

    #[test]
    fn misprinted_eq50_is_wrong_but_keeps_the_trace() {
        let (_, s_bad, _) = rigid_rotation(200);
        let r = rot_z(30f64.to_radians());
        let exact = r * sigma0() * r.transpose();
        let err = (s_bad - exact).norm();
        // off by MPa (it rotates by −30° instead of +30°)
        assert!(err > 1.0, "misprinted form unexpectedly close: {err}");
        let rt = r.transpose();
        let backwards = rt * sigma0() * rt.transpose();
        assert!((s_bad - backwards).norm() < 1e-12);
        assert!((s_bad.trace() - exact.trace()).abs() < 1e-12);
    }

    #[test]
    fn rotation_increment_is_orthogonal_f32() {
        let omega = Matrix3::<f32>::new(0.0, -0.3, 0.1, 0.3, 0.0, -0.2, -0.1, 0.2, 0.0);
        let q = rotation_increment(&omega);
        let err = (q * q.transpose() - Matrix3::identity()).norm();
        assert!(err < 1e-6, "{err}");
        assert!((q.determinant() - 1.0).abs() < 1e-6);
    }
}
