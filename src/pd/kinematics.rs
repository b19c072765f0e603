//! Correspondence kinematics: shape tensor (5), deformation gradient (8)–(9), and the
//! Hughes–Winget midpoint quantities (42)–(47) of Fan & Li 2016 (docs/method.md §3.1–§3.3).
//!
//! Every routine is a per-particle gather over the particle's own unbroken bonds, written on
//! slices so that any solver can call it; the `*_all` variants run it for every particle
//! through [`crate::exec`] (bitwise identical for any thread count and the serial build).
//!
//! Displacements, not positions, are the input: η = ξ + (u_B − u_A), and the gradients are
//! formed as F = I + (Σ ω V_B (u_B − u_A)⊗ξ) K⁻¹, which equals (Σ ω V_B η⊗ξ) K⁻¹ (Eq. (9))
//! exactly in exact arithmetic (Σ ω V_B ξ⊗ξ K⁻¹ = I) but does not lose the small displacement
//! differences to cancellation against ξ. This needs K⁻¹ built from the same bond set: call
//! [`ShapeState::compute_shape`] after bonds break.

use crate::bonds::Families;
use crate::exec::{for_each_mut, for_each_mut2, for_each_mut3, sum_ordered};
use crate::linalg::{inverse, sym_min_eigenvalue, Matrix, Vector};
use crate::real::Real;

/// Default free-particle threshold: a particle is free when λ_min(K) falls below this fraction
/// of its own intact λ_min(K) (docs/method.md §3.10; 0.05 left stray fast particles in the prototype).
pub const FREE_THRESHOLD: f64 = 0.25;

/// Shape tensor K_A = Σ_B ω V_B ξ⊗ξ over the unbroken bonds of `i` (Eq. (5)).
pub fn shape_tensor<T: Real, const D: usize>(fam: &Families<T, D>, i: usize) -> Matrix<T, D> {
    let mut k = Matrix::<T, D>::zeros();
    for b in fam.bonds(i) {
        if fam.broken[b] {
            continue;
        }
        let (xi, w) = fam.xw(b);
        k += (xi * w) * xi.transpose();
    }
    k
}

/// Inverse and smallest eigenvalue of a symmetric positive (semi-)definite K, computed on
/// K/s with s = tr K / D so that neither the determinant nor the eigen-solve under- or
/// overflows (K ~ 1e-13 m⁵ for a 1 mm lattice: det K would be subnormal in `f32`).
/// Returns `(K⁻¹, λ_min(K))`, with `None` for the inverse when K/s is singular.
pub fn shape_inverse<T: Real, const D: usize>(k: &Matrix<T, D>) -> (Option<Matrix<T, D>>, T) {
    let s = k.trace() / T::lit(D as f64);
    if s <= T::zero() || !s.finite() {
        return (None, T::zero());
    }
    let ks = k / s;
    let lambda = sym_min_eigenvalue(&ks) * s;
    (inverse(&ks).map(|m| m / s), lambda)
}

/// Deformation gradient F_A = (Σ_B ω V_B η⊗ξ) K_A⁻¹, η = ξ + u_B − u_A (Eqs. (8)–(9)),
/// evaluated as I + (Σ_B ω V_B (u_B − u_A)⊗ξ) K_A⁻¹ over the unbroken bonds of `i`.
/// A free particle (K⁻¹ = 0) gets F = I.
pub fn deformation_gradient<T: Real, const D: usize>(
    fam: &Families<T, D>,
    i: usize,
    u: &[Vector<T, D>],
    k_inv: &Matrix<T, D>,
) -> Matrix<T, D> {
    let ua = u[i];
    let mut n = Matrix::<T, D>::zeros();
    for b in fam.bonds(i) {
        if fam.broken[b] {
            continue;
        }
        let du = u[fam.neighbour[b] as usize] - ua;
        n += du * (fam.xw(b).0 * fam.xw(b).1).transpose();
    }
    Matrix::<T, D>::identity() + n * k_inv
}

/// The per-step kinematics of a particle (Eqs. (42)–(45) with α = ½). The rate of
/// deformation of the step is D_{n+½} = sym G / Δt (Eq. (46)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics<T: Real, const D: usize> {
    /// F_{n+1} (Eq. (9) at the end-of-step configuration).
    pub f: Matrix<T, D>,
    /// F_{n+½} at x_{n+½} = X + ½(u_n + u_{n+1}) (Eqs. (42)–(43)).
    pub f_half: Matrix<T, D>,
    /// ∇_X Δu, Δu = u_{n+1} − u_n (Eq. (44)).
    pub grad_du: Matrix<T, D>,
    /// G = ∇_X Δu · F_{n+½}⁻¹ (Eq. (45)); its symmetric and skew parts are (46)–(47).
    /// Zero when F_{n+½} is singular.
    pub g: Matrix<T, D>,
}

impl<T: Real, const D: usize> Kinematics<T, D> {
    /// The state of an undeformed, resting particle (F = I, all increments and rates zero).
    pub fn identity() -> Self {
        Kinematics {
            f: Matrix::identity(),
            f_half: Matrix::identity(),
            grad_du: Matrix::zeros(),
            g: Matrix::zeros(),
        }
    }
}

impl<T: Real, const D: usize> Default for Kinematics<T, D> {
    fn default() -> Self {
        Self::identity()
    }
}

/// Fused per-particle kinematics of a time step, one pass over the unbroken bonds of `i`:
/// F_{n+1}, F_{n+½} (42)–(43), ∇Δu (44) and G = ∇Δu F_{n+½}⁻¹ (45).
///
/// `u_n`, `u_np1` are the displacements at the start and end of the step. Δu_B − Δu_A is
/// formed from per-particle increments, not as a difference of two gradients, so that ∇Δu
/// keeps its precision when Δu ≪ u.
pub fn step_kinematics<T: Real, const D: usize>(
    fam: &Families<T, D>,
    i: usize,
    k_inv: &Matrix<T, D>,
    u_n: &[Vector<T, D>],
    u_np1: &[Vector<T, D>],
) -> Kinematics<T, D> {
    let u1a = u_np1[i];
    let dua = u_np1[i] - u_n[i];
    let mut a1 = Matrix::<T, D>::zeros(); // Σ w (u1_B − u1_A)⊗ξ
    let mut ad = Matrix::<T, D>::zeros(); // Σ w (Δu_B − Δu_A)⊗ξ
    for b in fam.bonds(i) {
        if fam.broken[b] {
            continue;
        }
        let j = fam.neighbour[b] as usize;
        let wxi = (fam.xw(b).0 * fam.xw(b).1).transpose();
        a1 += (u_np1[j] - u1a) * wxi;
        ad += ((u_np1[j] - u_n[j]) - dua) * wxi;
    }
    kinematics_from_sums(&a1, &ad, k_inv).0
}

/// The end of [`step_kinematics`]: from the bond sums a1 = Σ w (u_B − u_A)⊗ξ and
/// ad = Σ w (Δu_B − Δu_A)⊗ξ, the kinematics and F_{n+1}⁻¹ (`None` when F_{n+1} is
/// singular).
#[inline]
pub fn kinematics_from_sums<T: Real, const D: usize>(
    a1: &Matrix<T, D>,
    ad: &Matrix<T, D>,
    k_inv: &Matrix<T, D>,
) -> (Kinematics<T, D>, Option<Matrix<T, D>>) {
    let id = Matrix::<T, D>::identity();
    let grad_du = ad * k_inv;
    let f = id + a1 * k_inv;
    let f_half = f - grad_du * T::lit(0.5);
    let g = inverse(&f_half).map_or_else(Matrix::zeros, |fi| grad_du * fi);
    let f_inv = inverse(&f);
    (
        Kinematics {
            f,
            f_half,
            grad_du,
            g,
        },
        f_inv,
    )
}

/// K⁻¹ and the free flag of one member from its shape tensor K over the unbroken bonds, its
/// number of intact bonds, its intact λ_min and the free threshold (the rule of
/// [`ShapeState::compute_shape`]): `(K⁻¹ or 0, free)`.
#[inline]
pub fn shape_of<T: Real, const D: usize>(
    k: &Matrix<T, D>,
    intact: usize,
    lambda_min_intact: T,
    threshold: T,
) -> (Matrix<T, D>, bool) {
    let (inv, lam) = shape_inverse(k);
    shape_of_inverse(k, inv, lam, intact, lambda_min_intact, threshold)
}

/// [`shape_of`] with K⁻¹ and λ_min(K) already computed by [`shape_inverse`].
#[inline]
fn shape_of_inverse<T: Real, const D: usize>(
    k: &Matrix<T, D>,
    inv: Option<Matrix<T, D>>,
    lam: T,
    intact: usize,
    lambda_min_intact: T,
    threshold: T,
) -> (Matrix<T, D>, bool) {
    let sing = T::EPSILON.sqrt();
    let scale = k.trace() / T::lit(D as f64);
    let ok = intact >= D && lam > sing * scale && lam >= threshold * lambda_min_intact;
    match inv {
        Some(m) if ok => (m, false),
        _ => (Matrix::zeros(), true),
    }
}

/// Per-particle shape data: K⁻¹, the intact λ_min(K), and the free flags (docs/method.md §3.10).
#[derive(Clone, Debug)]
pub struct ShapeState<T: Real, const D: usize> {
    /// K_A⁻¹ over the unbroken bonds (zero for free particles and non-members).
    pub k_inv: Vec<Matrix<T, D>>,
    /// λ_min of the intact (initial) shape tensor, per particle.
    pub lambda_min_intact: Vec<T>,
    /// `true` for a PD particle whose family is torn apart: it moves ballistically, and the
    /// caller must zero its stress (K⁻¹ = 0 already removes its own force-state term).
    pub free: Vec<bool>,
    /// Free when λ_min(K) < `free_threshold` · λ_min(K_intact) (default [`FREE_THRESHOLD`]).
    pub free_threshold: T,
}

impl<T: Real, const D: usize> ShapeState<T, D> {
    /// Set-up: intact λ_min(K) of every member, then K⁻¹ and the free flags by the rule of
    /// [`Self::compute_shape`] with the default threshold. The intact K (Eq. (5)) comes from
    /// [`Families::intact_shape_tensors`] (the geometry table's terms); a row without broken
    /// bonds reuses it and its inverse (bitwise what `compute_shape` would give), a row with
    /// broken bonds (a restart) sums its unbroken bonds.
    pub fn new(fam: &Families<T, D>, member: &[bool]) -> Self {
        let n = fam.len();
        assert_eq!(member.len(), n);
        let k0 = fam.intact_shape_tensors(member);
        let thr = T::lit(FREE_THRESHOLD);
        let mut lambda_min_intact = vec![T::zero(); n];
        let mut k_inv = vec![Matrix::zeros(); n];
        let mut free = vec![false; n];
        for_each_mut3(
            &mut lambda_min_intact,
            &mut k_inv,
            &mut free,
            |i, l, ki, fr| {
                if !member[i] {
                    return;
                }
                let (inv, lam) = shape_inverse(&k0[i]);
                *l = lam;
                let intact = fam.intact_count(i);
                (*ki, *fr) = if intact == fam.bonds(i).len() {
                    shape_of_inverse(&k0[i], inv, lam, intact, lam, thr)
                } else {
                    shape_of(&shape_tensor(fam, i), intact, lam, thr)
                };
            },
        );
        ShapeState {
            k_inv,
            lambda_min_intact,
            free,
            free_threshold: thr,
        }
    }

    /// Recomputes K⁻¹ over the unbroken bonds (at set-up and after bonds break) and the free
    /// flags; returns the number of free particles.
    ///
    /// A member is free when it has fewer than D intact bonds, when K is (numerically)
    /// singular — λ_min(K) ≤ √ε · tr K / D or the inverse fails — or when
    /// λ_min(K) < `free_threshold` · λ_min(K_intact). Free particles and non-members get
    /// K⁻¹ = 0; non-members are never counted as free.
    pub fn compute_shape(&mut self, fam: &Families<T, D>, member: &[bool]) -> usize {
        assert_eq!(member.len(), fam.len());
        let lam0 = &self.lambda_min_intact;
        let thr = self.free_threshold;
        for_each_mut2(&mut self.k_inv, &mut self.free, |i, ki, fr| {
            *ki = Matrix::zeros();
            *fr = false;
            if !member[i] {
                return;
            }
            let k = shape_tensor(fam, i);
            (*ki, *fr) = shape_of(&k, fam.intact_count(i), lam0[i], thr);
        });
        self.n_free()
    }

    /// Number of free particles.
    pub fn n_free(&self) -> usize {
        let free = &self.free;
        sum_ordered(free.len(), 0usize, |i| free[i] as usize)
    }
}

/// [`deformation_gradient`] for every particle (F = I for non-members).
pub fn deformation_gradients<T: Real, const D: usize>(
    fam: &Families<T, D>,
    shape: &ShapeState<T, D>,
    u: &[Vector<T, D>],
    member: &[bool],
    out: &mut [Matrix<T, D>],
) {
    for_each_mut(out, |i, f| {
        *f = if member[i] {
            deformation_gradient(fam, i, u, &shape.k_inv[i])
        } else {
            Matrix::identity()
        };
    });
}

/// [`step_kinematics`] for every particle ([`Kinematics::identity`] for non-members).
pub fn step_kinematics_all<T: Real, const D: usize>(
    fam: &Families<T, D>,
    shape: &ShapeState<T, D>,
    u_n: &[Vector<T, D>],
    u_np1: &[Vector<T, D>],
    member: &[bool],
    out: &mut [Kinematics<T, D>],
) {
    for_each_mut(out, |i, k| {
        *k = if member[i] {
            step_kinematics(fam, i, &shape.k_inv[i], u_n, u_np1)
        } else {
            Kinematics::identity()
        };
    });
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::bonds::lattice::{Lattice, Rng};
    use crate::bonds::Influence;

    fn rot2(a: f64) -> Matrix<f64, 2> {
        Matrix::<f64, 2>::new(a.cos(), -a.sin(), a.sin(), a.cos())
    }

    fn rot3(a: f64) -> Matrix<f64, 3> {
        // rotation about the axis (1, 2, 2)/3
        let n = nalgebra::Vector3::new(1.0, 2.0, 2.0) / 3.0;
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(n), a).into_inner()
    }

    fn cases2() -> Vec<Matrix<f64, 2>> {
        let stretch = Matrix::<f64, 2>::new(1.2, 0.0, 0.0, 0.9);
        let shear = Matrix::<f64, 2>::new(1.0, 0.3, 0.0, 1.0);
        let rot = rot2(0.5);
        vec![stretch, shear, rot, rot * shear * stretch]
    }

    fn cases3() -> Vec<Matrix<f64, 3>> {
        let stretch = Matrix::<f64, 3>::new(1.2, 0.0, 0.0, 0.0, 0.9, 0.0, 0.0, 0.0, 1.05);
        let shear = Matrix::<f64, 3>::new(1.0, 0.3, -0.1, 0.0, 1.0, 0.2, 0.0, 0.0, 1.0);
        let rot = rot3(0.5);
        vec![stretch, shear, rot, rot * shear * stretch]
    }

    fn affine<T: Real, const D: usize>(
        lat: &Lattice<T, D>,
        f: &Matrix<f64, D>,
    ) -> Vec<Vector<T, D>> {
        let h = f - Matrix::<f64, D>::identity();
        lat.x0
            .iter()
            .map(|x| (h * x.map(|c| c.to_f64())).map(T::lit))
            .collect()
    }

    fn patch<T: Real, const D: usize>(n: [usize; D], cases: &[Matrix<f64, D>], tol: f64) {
        for infl in [Influence::Constant, Influence::Linear, Influence::Inverse] {
            let lat = Lattice::<T, D>::new(n, 1e-3, 3.015);
            let fam = lat.families(infl);
            let member = vec![true; lat.len()];
            let shape = ShapeState::new(&fam, &member);
            assert_eq!(shape.n_free(), 0);
            let mut fs = vec![Matrix::<T, D>::zeros(); lat.len()];
            for fm in cases {
                let u = affine(&lat, fm);
                deformation_gradients(&fam, &shape, &u, &member, &mut fs);
                let mut worst: f64 = 0.0;
                let mut worst_all: f64 = 0.0;
                for (i, fi) in fs.iter().enumerate() {
                    let e = (fi.map(|c| c.to_f64()) - fm).abs().max();
                    worst_all = worst_all.max(e);
                    if lat.depth(i) > 3 {
                        worst = worst.max(e);
                    }
                }
                assert!(
                    worst <= tol,
                    "{} D={D} {infl:?}: interior error {worst:e}",
                    T::NAME
                );
                // the correspondence F reproduces an affine field with any invertible family
                assert!(
                    worst_all <= 10.0 * tol,
                    "{} D={D}: boundary error {worst_all:e}",
                    T::NAME
                );
            }
        }
    }

    #[test]
    fn patch_test_affine_f_exact_2d_3d_f64_f32() {
        patch::<f64, 2>([21, 19], &cases2(), 1e-12);
        patch::<f64, 3>([11, 10, 9], &cases3(), 1e-12);
        patch::<f32, 2>([21, 19], &cases2(), 1e-5);
        patch::<f32, 3>([11, 10, 9], &cases3(), 1e-5);
    }

    fn fused<T: Real, const D: usize>(n: [usize; D], cases: &[Matrix<f64, D>], tol: f64) {
        let lat = Lattice::<T, D>::new(n, 1e-3, 3.015);
        let fam = lat.families(Influence::Constant);
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let f0 = cases[1];
        let f1 = cases[3];
        let u0 = affine(&lat, &f0);
        let u1 = affine(&lat, &f1);
        let mut out = vec![Kinematics::<T, D>::identity(); lat.len()];
        step_kinematics_all(&fam, &shape, &u0, &u1, &member, &mut out);
        let fh = (f0 + f1) * 0.5;
        let g = (f1 - f0) * fh.try_inverse().unwrap();
        let d = |a: &Matrix<T, D>, b: &Matrix<f64, D>| (a.map(|c| c.to_f64()) - b).abs().max();
        for (i, k) in out.iter().enumerate() {
            if lat.depth(i) <= 3 {
                continue;
            }
            assert!(d(&k.f, &f1) <= tol);
            assert!(d(&k.f_half, &fh) <= tol);
            assert!(d(&k.grad_du, &(f1 - f0)) <= tol);
            assert!(d(&k.g, &g) <= tol, "G error {:e}", d(&k.g, &g));
        }
        // agrees with the single-purpose routine
        for (i, k) in out.iter().enumerate() {
            let f = deformation_gradient(&fam, i, &u1, &shape.k_inv[i]);
            assert!(d(&k.f, &f.map(|c| c.to_f64())) <= tol);
        }
    }

    #[test]
    fn fused_kinematics_gives_exact_g_and_l_for_affine_states() {
        fused::<f64, 2>([17, 16], &cases2(), 1e-12);
        fused::<f64, 3>([10, 10, 10], &cases3(), 1e-12);
        fused::<f32, 2>([17, 16], &cases2(), 1e-5);
        fused::<f32, 3>([10, 10, 10], &cases3(), 1e-5);
    }

    #[test]
    fn shape_tensor_of_interior_2d_particle_is_isotropic() {
        // Σ over |n| ≤ 3.015 of n_x² = 2(1·5 + 4·5 + 9·1) = 68 per axis, times dx² V
        let lat = Lattice::<f64, 2>::new([13, 13], 0.1, 3.015);
        let fam = lat.families(Influence::Constant);
        let k = shape_tensor(&fam, 6 + 13 * 6);
        let expect = 68.0 * 0.01 * 0.01;
        assert!((k[(0, 0)] - expect).abs() < 1e-15);
        assert!((k[(1, 1)] - expect).abs() < 1e-15);
        assert!(k[(0, 1)].abs() < 1e-17);
    }

    #[test]
    fn free_particle_detection() {
        let lat = Lattice::<f64, 3>::new([9, 9, 9], 1e-3, 3.015);
        let mut fam = lat.families(Influence::Constant);
        let member = vec![true; lat.len()];
        let mut shape = ShapeState::new(&fam, &member);
        assert_eq!(shape.n_free(), 0);
        // all bonds of the centre particle broken
        let c = 4 + 9 * (4 + 9 * 4);
        for b in fam.bonds(c) {
            fam.break_pair(b);
        }
        assert_eq!(shape.compute_shape(&fam, &member), 1);
        assert!(shape.free[c]);
        assert_eq!(shape.k_inv[c], Matrix::<f64, 3>::zeros());
        assert_eq!(fam.damage(c), 1.0);
        // a particle left with bonds in one plane only (singular K) is free too
        let p = 2 + 9 * (4 + 9 * 4);
        for b in fam.bonds(p) {
            if fam.xw(b).0[0] != 0.0 {
                fam.break_pair(b);
            }
        }
        assert_eq!(shape.compute_shape(&fam, &member), 2);
        assert!(shape.free[p]);
        // a particle that lost one half-space keeps λ_min ≥ 0.25 of its intact value
        let q = 6 + 9 * (4 + 9 * 4);
        for b in fam.bonds(q) {
            if fam.xw(b).0[0] > 0.0 && !fam.broken[b] {
                fam.break_pair(b);
            }
        }
        let k = shape_tensor(&fam, q);
        let lam = shape_inverse(&k).1;
        assert!(lam >= 0.25 * shape.lambda_min_intact[q]);
        assert_eq!(shape.compute_shape(&fam, &member), 2);
        assert!(!shape.free[q]);
        // non-members are not free and have K⁻¹ = 0
        let mut m2 = member.clone();
        m2[0] = false;
        let fam2 = build_from(&lat, &m2);
        let s2 = ShapeState::new(&fam2, &m2);
        assert_eq!(s2.n_free(), 0);
        assert!(!s2.free[0]);
        assert_eq!(s2.k_inv[0], Matrix::<f64, 3>::zeros());
    }

    fn build_from(lat: &Lattice<f64, 3>, member: &[bool]) -> Families<f64, 3> {
        crate::bonds::build_families(
            &lat.x0,
            &lat.volume,
            &lat.horizon,
            member,
            Influence::Constant,
        )
    }

    #[test]
    fn kinematics_parallel_equals_serial_bitwise() {
        let lat = Lattice::<f64, 3>::new([12, 11, 10], 1e-3, 3.015);
        let fam = lat.families(Influence::Linear);
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let mut rng = Rng(7);
        let mut rv = |s: f64| -> Vec<Vector<f64, 3>> {
            (0..lat.len())
                .map(|_| Vector::<f64, 3>::from_fn(|_, _| s * rng.next()))
                .collect()
        };
        let u0 = rv(1e-5);
        let u1 = rv(1e-5);
        let mut par = vec![Kinematics::identity(); lat.len()];
        crate::exec::with_threads(Some(3), || {
            step_kinematics_all(&fam, &shape, &u0, &u1, &member, &mut par)
        });
        for (i, p) in par.iter().enumerate() {
            let s = step_kinematics(&fam, i, &shape.k_inv[i], &u0, &u1);
            assert_eq!(*p, s);
        }
    }
}
