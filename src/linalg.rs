//! The few dense-matrix operations that differ by dimension (D = 1, 2, 3), written out in
//! closed form so that they are fast, allocation-free and need no extra trait bounds.

use crate::real::Real;
use nalgebra::{Matrix3, SMatrix, SVector};

/// A D-vector.
pub type Vector<T, const D: usize> = SVector<T, D>;
/// A D×D matrix.
pub type Matrix<T, const D: usize> = SMatrix<T, D, D>;

/// Determinant of a D×D matrix, D ∈ {1, 2, 3}.
#[inline]
pub fn det<T: Real, const D: usize>(m: &Matrix<T, D>) -> T {
    match D {
        1 => m[(0, 0)],
        2 => m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)],
        3 => {
            m[(0, 0)] * (m[(1, 1)] * m[(2, 2)] - m[(1, 2)] * m[(2, 1)])
                - m[(0, 1)] * (m[(1, 0)] * m[(2, 2)] - m[(1, 2)] * m[(2, 0)])
                + m[(0, 2)] * (m[(1, 0)] * m[(2, 1)] - m[(1, 1)] * m[(2, 0)])
        }
        _ => panic!("dimension {D} is not supported (1, 2 or 3)"),
    }
}

/// Inverse of a D×D matrix by the adjugate, or `None` when the determinant is zero or not
/// finite.
#[inline]
pub fn inverse<T: Real, const D: usize>(m: &Matrix<T, D>) -> Option<Matrix<T, D>> {
    let d = det(m);
    if d == T::zero() || !d.finite() {
        return None;
    }
    let id = T::one() / d;
    let mut r = Matrix::<T, D>::zeros();
    match D {
        1 => r[(0, 0)] = id,
        2 => {
            r[(0, 0)] = m[(1, 1)] * id;
            r[(0, 1)] = -m[(0, 1)] * id;
            r[(1, 0)] = -m[(1, 0)] * id;
            r[(1, 1)] = m[(0, 0)] * id;
        }
        3 => {
            r[(0, 0)] = (m[(1, 1)] * m[(2, 2)] - m[(1, 2)] * m[(2, 1)]) * id;
            r[(0, 1)] = (m[(0, 2)] * m[(2, 1)] - m[(0, 1)] * m[(2, 2)]) * id;
            r[(0, 2)] = (m[(0, 1)] * m[(1, 2)] - m[(0, 2)] * m[(1, 1)]) * id;
            r[(1, 0)] = (m[(1, 2)] * m[(2, 0)] - m[(1, 0)] * m[(2, 2)]) * id;
            r[(1, 1)] = (m[(0, 0)] * m[(2, 2)] - m[(0, 2)] * m[(2, 0)]) * id;
            r[(1, 2)] = (m[(0, 2)] * m[(1, 0)] - m[(0, 0)] * m[(1, 2)]) * id;
            r[(2, 0)] = (m[(1, 0)] * m[(2, 1)] - m[(1, 1)] * m[(2, 0)]) * id;
            r[(2, 1)] = (m[(0, 1)] * m[(2, 0)] - m[(0, 0)] * m[(2, 1)]) * id;
            r[(2, 2)] = (m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)]) * id;
        }
        _ => panic!("dimension {D} is not supported (1, 2 or 3)"),
    }
    Some(r)
}

/// Smallest eigenvalue of a symmetric D×D matrix (closed form; the trigonometric solution
/// of the characteristic cubic for D = 3).
pub fn sym_min_eigenvalue<T: Real, const D: usize>(s: &Matrix<T, D>) -> T {
    match D {
        1 => s[(0, 0)],
        2 => {
            let a = s[(0, 0)];
            let b = s[(0, 1)];
            let c = s[(1, 1)];
            let half = T::lit(0.5);
            let mean = half * (a + c);
            let dif = half * (a - c);
            mean - (dif * dif + b * b).sqrt()
        }
        3 => {
            let p1 = s[(0, 1)] * s[(0, 1)] + s[(0, 2)] * s[(0, 2)] + s[(1, 2)] * s[(1, 2)];
            let q = (s[(0, 0)] + s[(1, 1)] + s[(2, 2)]) / T::lit(3.0);
            let d0 = s[(0, 0)] - q;
            let d1 = s[(1, 1)] - q;
            let d2 = s[(2, 2)] - q;
            let p2 = d0 * d0 + d1 * d1 + d2 * d2 + T::lit(2.0) * p1;
            if p2 <= T::zero() {
                return q;
            }
            let p = (p2 / T::lit(6.0)).sqrt();
            let mut b = *s;
            for i in 0..3 {
                b[(i, i)] -= q;
            }
            let b = b / p;
            let r = det(&b) * T::lit(0.5);
            let r = if r <= -T::one() {
                -T::one()
            } else if r >= T::one() {
                T::one()
            } else {
                r
            };
            let phi = r.acos() / T::lit(3.0);
            // eigenvalues q + 2p cos(phi + 2πk/3); the smallest is k = 1
            q + T::lit(2.0) * p * (phi + T::lit(2.0 * std::f64::consts::PI / 3.0)).cos()
        }
        _ => panic!("dimension {D} is not supported (1, 2 or 3)"),
    }
}

/// Smallest singular value of a D×D matrix, σ_min(M) = √λ_min(MᵀM).
pub fn min_singular_value<T: Real, const D: usize>(m: &Matrix<T, D>) -> T {
    let mtm = m.transpose() * m;
    let l = sym_min_eigenvalue(&mtm);
    if l <= T::zero() {
        T::zero()
    } else {
        l.sqrt()
    }
}

/// Embeds a D×D tensor in 3×3, filling the unused diagonal with `fill` (1 for a deformation
/// gradient in plane strain, 0 for a rate).
#[inline]
pub fn embed3<T: Real, const D: usize>(m: &Matrix<T, D>, fill: T) -> Matrix3<T> {
    let mut r = Matrix3::<T>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            r[(i, j)] = if i < D && j < D {
                m[(i, j)]
            } else if i == j {
                fill
            } else {
                T::zero()
            };
        }
    }
    r
}

/// The upper-left D×D block of a 3×3 tensor.
#[inline]
pub fn project<T: Real, const D: usize>(m: &Matrix3<T>) -> Matrix<T, D> {
    Matrix::<T, D>::from_fn(|i, j| m[(i, j)])
}

/// A D-vector padded with zeros to three components (for output).
#[inline]
pub fn pad3<T: Real, const D: usize>(v: &Vector<T, D>) -> [f64; 3] {
    let mut r = [0.0; 3];
    for i in 0..D {
        r[i] = v[i].to_f64();
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_det_match_nalgebra_3d() {
        let m = Matrix::<f64, 3>::new(2.0, 0.3, -0.1, 0.4, 1.5, 0.2, -0.3, 0.1, 3.0);
        let inv = inverse(&m).unwrap();
        let id = m * inv;
        assert!((id - Matrix::<f64, 3>::identity()).norm() < 1e-14);
        assert!((det(&m) - m.determinant()).abs() < 1e-13);
    }

    #[test]
    fn min_eigenvalue_matches_nalgebra() {
        let a = Matrix::<f64, 3>::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 1.0);
        let e = a.symmetric_eigenvalues();
        let lmin = e.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!((sym_min_eigenvalue(&a) - lmin).abs() < 1e-12);
        let b = Matrix::<f64, 2>::new(2.0, 0.7, 0.7, 1.0);
        let e = b.symmetric_eigenvalues();
        assert!((sym_min_eigenvalue(&b) - e.min()).abs() < 1e-14);
    }
}
