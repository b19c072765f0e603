//! Correspondence force gather (Eqs. (10)/(25), Fig. 4), optional zero-energy-mode
//! stabilisation, and bond failure by critical stretch (docs/method.md §3.8, §3.11, §3.9).
//!
//! The force state of the correspondence model is T_A⟨ξ⟩ = ω P_A K_A⁻¹ ξ (Eq. (4)); the
//! acceleration (25) is the gather
//!
//! ü_A = (1/ρ⁰_A) Σ_B ω V_B (P_A K_A⁻¹ + P_B K_B⁻¹) ξ_AB
//!
//! over A's own unbroken bonds (T_B⟨ξ_BA⟩ = −ω P_B K_B⁻¹ ξ_AB). Each particle writes only its
//! own output slot, so the result is independent of the thread count. With symmetric bonds and
//! weights (ω_AB = ω_BA), Σ_A m_A ü_A = 0 to round-off.

use crate::bonds::Families;
use crate::exec::as_atomic;
use crate::exec::{for_each_mut, sum_ordered};
use crate::linalg::{Matrix, Vector};
use crate::real::Real;
use std::sync::atomic::Ordering;

/// Acceleration of PD particle `i` from the force states (Eqs. (10), (25); Fig. 4 lines 27–53
/// without the nested parallel region):
/// (1/ρ⁰_A) Σ_B ω V_B (P_A K_A⁻¹ + P_B K_B⁻¹) ξ over the unbroken bonds.
///
/// `pk_inv[j]` = P_j K_j⁻¹ is precomputed once per particle by the caller (D×D; in plane
/// strain the D×D block of the 3×3 PK1 stress, including any viscous part −J q F⁻ᵀ). It is zero
/// for free particles (K⁻¹ = 0): their own force state vanishes, while the force states of
/// their remaining intact neighbours still act through the remaining bonds, which keeps every
/// pair action–reaction (break those bonds too for a strictly ballistic particle). Body forces
/// are not included.
#[inline]
pub fn pd_acceleration<T: Real, const D: usize>(
    fam: &Families<T, D>,
    i: usize,
    pk_inv: &[Matrix<T, D>],
    rho0: T,
) -> Vector<T, D> {
    let mut s_wxi = Vector::<T, D>::zeros(); // Σ ω V_B ξ
    let mut s_b = Vector::<T, D>::zeros(); // Σ ω V_B P_B K_B⁻¹ ξ
    for b in fam.bonds(i) {
        if fam.broken[b] {
            continue;
        }
        let (x, w) = fam.xw(b);
        let wxi = x * w;
        s_wxi += wxi;
        s_b += pk_inv[fam.neighbour[b] as usize] * wxi;
    }
    (pk_inv[i] * s_wxi + s_b) / rho0
}

/// [`pd_acceleration`] for every particle, in parallel; `out[i]` = 0 for non-members.
pub fn pd_accelerations<T: Real, const D: usize>(
    fam: &Families<T, D>,
    pk_inv: &[Matrix<T, D>],
    rho0: &[T],
    member: &[bool],
    out: &mut [Vector<T, D>],
) {
    for_each_mut(out, |i, a| {
        *a = if member[i] {
            pd_acceleration(fam, i, pk_inv, rho0[i])
        } else {
            Vector::zeros()
        };
    });
}

/// Inputs of the bond-level zero-energy-mode stabilisation (after Silling 2017, "Stability of
/// peridynamic correspondence material models and their particle discretizations").
///
/// The force state gets a penalty on the non-affine part of the bond deformation,
///
/// T_s,A⟨ξ⟩ = g_A ω z_A⟨ξ⟩,  z_A⟨ξ⟩ = η − F_A ξ = (u_B − u_A) − (F_A − I) ξ,
///
/// added as T_A⟨ξ_AB⟩ − T_B⟨ξ_BA⟩, which gives the pair term
/// ω V_B [(g_A + g_B)(u_B − u_A) − (g_A (F_A − I) + g_B (F_B − I)) ξ]: antisymmetric in A, B
/// (linear momentum is conserved) and zero whenever both ends reproduce η = F ξ (affine
/// deformation). g has units of force per volume² per length, N/m⁷ in 3D (N/m⁵ per unit
/// thickness in 2D), like ω P K⁻¹ ξ / |ξ|; take it from [`stabilisation_coefficient`] and set
/// it to zero for free particles (whose F = I would otherwise make their bonds springs).
#[derive(Clone, Copy, Debug)]
pub struct Stabilisation<'a, T: Real, const D: usize> {
    /// Displacements of the configuration the force is evaluated in.
    pub u: &'a [Vector<T, D>],
    /// Deformation gradients F of that configuration (e.g. [`super::Kinematics::f`]).
    pub f: &'a [Matrix<T, D>],
    /// Penalty coefficient g per particle (0: off for that particle).
    pub coef: &'a [T],
}

/// [`pd_acceleration`] plus the stabilisation force of [`Stabilisation`].
#[inline]
pub fn pd_acceleration_stabilised<T: Real, const D: usize>(
    fam: &Families<T, D>,
    i: usize,
    pk_inv: &[Matrix<T, D>],
    stab: &Stabilisation<'_, T, D>,
    rho0: T,
) -> Vector<T, D> {
    let id = Matrix::<T, D>::identity();
    let ga = stab.coef[i];
    let ua = stab.u[i];
    let mut s_wxi = Vector::<T, D>::zeros(); // Σ ω V_B ξ
    let mut s_b = Vector::<T, D>::zeros(); // Σ ω V_B P_B K_B⁻¹ ξ
    let mut s_s = Vector::<T, D>::zeros(); // Σ ω V_B [(g_A + g_B) du − g_B (F_B − I) ξ]
    for b in fam.bonds(i) {
        if fam.broken[b] {
            continue;
        }
        let j = fam.neighbour[b] as usize;
        let (x, w) = fam.xw(b);
        let wxi = x * w;
        s_wxi += wxi;
        s_b += pk_inv[j] * wxi;
        let gb = stab.coef[j];
        if ga != T::zero() || gb != T::zero() {
            let du = stab.u[j] - ua;
            s_s += du * ((ga + gb) * w) - (stab.f[j] - id) * (wxi * gb);
        }
    }
    let ha = stab.f[i] - id;
    (pk_inv[i] * s_wxi + s_b + s_s - ha * (s_wxi * ga)) / rho0
}

/// [`pd_acceleration_stabilised`] for every particle, in parallel; 0 for non-members.
pub fn pd_accelerations_stabilised<T: Real, const D: usize>(
    fam: &Families<T, D>,
    pk_inv: &[Matrix<T, D>],
    stab: &Stabilisation<'_, T, D>,
    rho0: &[T],
    member: &[bool],
    out: &mut [Vector<T, D>],
) {
    for_each_mut(out, |i, a| {
        *a = if member[i] {
            pd_acceleration_stabilised(fam, i, pk_inv, stab, rho0[i])
        } else {
            Vector::zeros()
        };
    });
}

/// Young's modulus from bulk and shear moduli, E = 9KG/(3K + G).
fn young<T: Real>(bulk: T, shear: T) -> T {
    T::lit(9.0) * bulk * shear / (T::lit(3.0) * bulk + shear)
}

/// Bond-based micro-modulus c (force per volume² per unit stretch) for ω = 1, the usual scale
/// of bond stiffness: 3D c = 18K/(πδ⁴) (Silling & Askari 2005); 2D plane strain, per unit
/// thickness, c = 48E/(5πδ³) (Ha & Bobaru 2010), E = 9KG/(3K + G).
///
/// # Panics
/// When `dim` is not 2 or 3.
pub fn micro_modulus<T: Real>(bulk: T, shear: T, horizon: T, dim: usize) -> T {
    let pi = T::pi();
    match dim {
        3 => T::lit(18.0) * bulk / (pi * horizon.powi(4)),
        2 => T::lit(48.0) * young(bulk, shear) / (T::lit(5.0) * pi * horizon.powi(3)),
        _ => panic!("micro_modulus: dimension {dim} is not supported (2 or 3)"),
    }
}

/// Stabilisation coefficient g = c_stab · c/δ of [`Stabilisation`] (c from [`micro_modulus`]);
/// c/δ turns the per-stretch micro-modulus into a per-length stiffness. c_stab is
/// dimensionless (Silling 2017 uses values of order 0.1–1); 0 turns the penalty off.
pub fn stabilisation_coefficient<T: Real>(
    c_stab: T,
    bulk: T,
    shear: T,
    horizon: T,
    dim: usize,
) -> T {
    c_stab * micro_modulus(bulk, shear, horizon, dim) / horizon
}

/// Critical bond stretch from the energy release rate G_c (the energy to break all bonds
/// crossing a unit fracture surface, ω = 1):
/// 3D s_c = √(5 G_c / (9 K δ)) (Silling & Askari 2005);
/// 2D plane strain s_c = √(5π G_c / (12 E δ)) (Ha & Bobaru 2010, from c = 48E/(5πδ³)),
/// E = 9KG/(3K + G). (Their plane-stress form is √(4π G_c / (9 E δ)).)
///
/// # Panics
/// When `dim` is not 2 or 3.
pub fn critical_stretch_from_energy_release<T: Real>(
    g_c: T,
    bulk: T,
    shear: T,
    horizon: T,
    dim: usize,
) -> T {
    match dim {
        3 => (T::lit(5.0) * g_c / (T::lit(9.0) * bulk * horizon)).sqrt(),
        2 => (T::lit(5.0) * T::pi() * g_c / (T::lit(12.0) * young(bulk, shear) * horizon)).sqrt(),
        _ => panic!("critical_stretch_from_energy_release: dimension {dim} is not supported"),
    }
}

/// Bond stretch s = (|η| − |ξ|)/|ξ|, η = ξ + du, evaluated as
/// du·(2ξ + du) / (|ξ| (|η| + |ξ|)) (no cancellation for small strains). Bitwise symmetric:
/// (−ξ, −du) gives the same value, so both directions of a bond decide identically.
#[inline]
pub fn bond_stretch<T: Real, const D: usize>(xi: &Vector<T, D>, du: &Vector<T, D>) -> T {
    let l0 = xi.norm();
    let eta = xi + du;
    let num = du.dot(&(xi * T::lit(2.0) + du));
    num / (l0 * (eta.norm() + l0))
}

/// `true` when the bond ξ with end displacement difference du = u_B − u_A is stretched beyond
/// `sc`: s = (|η| − |ξ|)/|ξ| > sc ⇔ |η|² − |ξ|² = du·(2ξ + du) > sc (2 + sc) |ξ|² (η = ξ + du),
/// evaluated without square roots or division. Bitwise symmetric in (ξ, du) → (−ξ, −du).
#[inline(always)]
pub fn bond_overstretched<T: Real, const D: usize>(
    xi: &Vector<T, D>,
    du: &Vector<T, D>,
    sc: T,
) -> bool {
    let num = du.dot(&(xi * T::lit(2.0) + du));
    num > sc * (T::lit(2.0) + sc) * xi.norm_squared()
}

/// Breaks every unbroken bond whose stretch s = (|η| − |ξ|)/|ξ| exceeds the critical stretch
/// min(s_c,A, s_c,B) (tension only), and returns the number of newly broken bonds, each
/// undirected bond counted once. Call [`super::ShapeState::compute_shape`] afterwards.
///
/// Each particle decides and writes only its own bond slots; since the stretch and the
/// threshold are bitwise symmetric, A→B and B→A break together (checked against the reverse
/// bond in debug builds), so the result is deterministic and race-free for any thread count.
pub fn break_bonds<T: Real, const D: usize>(
    fam: &mut Families<T, D>,
    u: &[Vector<T, D>],
    critical_stretch: &[T],
) -> usize {
    let n = fam.len();
    assert_eq!(u.len(), n);
    assert_eq!(critical_stretch.len(), n);
    let Families {
        offsets,
        neighbour,
        xi,
        broken,
        geo_table,
        geo,
        ..
    } = fam;
    let (offsets, neighbour, xi) = (&*offsets, &*neighbour, &*xi);
    let (geo_table, geo) = (&*geo_table, &*geo);
    // ξ of a bond, as `Families::xw`
    let xb = |b: usize| {
        if geo.is_empty() {
            xi[b]
        } else {
            geo_table[geo.id(b)].0
        }
    };
    let flags = as_atomic(broken);
    sum_ordered(n, 0usize, |a| {
        let mut newly = 0usize;
        for b in offsets[a]..offsets[a + 1] {
            if flags[b].load(Ordering::Relaxed) {
                continue;
            }
            let j = neighbour[b] as usize;
            let sc = critical_stretch[a].min(critical_stretch[j]);
            let over = bond_overstretched(&xb(b), &(u[j] - u[a]), sc);
            debug_assert!({
                // the reverse bond sees the same stretch and threshold
                let r = crate::pd::family::slot_in_row(offsets, neighbour, j, a);
                neighbour[r] as usize == a
                    && bond_overstretched(
                        &xb(r),
                        &(u[a] - u[j]),
                        critical_stretch[j].min(critical_stretch[a]),
                    ) == over
            });
            if over {
                flags[b].store(true, Ordering::Relaxed);
                if a < j {
                    newly += 1;
                }
            }
        }
        newly
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::bonds::lattice::{Lattice, Rng};
    use crate::bonds::Influence;
    use crate::pd::kinematics::{deformation_gradients, ShapeState};

    fn random_mats<T: Real, const D: usize>(n: usize, seed: u64, s: f64) -> Vec<Matrix<T, D>> {
        let mut r = Rng(seed);
        (0..n)
            .map(|_| Matrix::<T, D>::from_fn(|_, _| T::lit(s * r.next())))
            .collect()
    }

    /// Σ_B |ω V_B (pk_A + pk_B) ξ| per particle, the scale of the round-off.
    fn term_scale<T: Real, const D: usize>(
        fam: &Families<T, D>,
        i: usize,
        pk: &[Matrix<T, D>],
    ) -> f64 {
        fam.bonds(i)
            .map(|b| {
                let j = fam.neighbour[b] as usize;
                ((pk[i] + pk[j]) * fam.xw(b).0 * fam.xw(b).1)
                    .map(|c| c.to_f64())
                    .norm()
            })
            .sum()
    }

    fn uniform_stress<T: Real, const D: usize>(n: [usize; D], tol: f64) {
        let lat = Lattice::<T, D>::new(n, 1e-3, 3.015);
        let fam = lat.families(Influence::Constant);
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let p = Matrix::<T, D>::from_fn(|i, j| T::lit(1e6 * (1.0 + i as f64 + 2.0 * j as f64)));
        let pk: Vec<_> = shape.k_inv.iter().map(|k| p * k).collect();
        let rho = vec![T::lit(1900.0); lat.len()];
        let mut acc = vec![Vector::<T, D>::zeros(); lat.len()];
        pd_accelerations(&fam, &pk, &rho, &member, &mut acc);
        let mut checked = 0;
        for i in 0..lat.len() {
            if lat.depth(i) >= 6 {
                let scale = term_scale(&fam, i, &pk) / 1900.0;
                let a = acc[i].map(|c| c.to_f64()).norm();
                assert!(
                    a <= tol * scale,
                    "{} D={D}: |a| = {a:e}, scale {scale:e}",
                    T::NAME
                );
                checked += 1;
            }
        }
        assert!(checked > 0);
    }

    #[test]
    fn uniform_stress_gives_zero_interior_force() {
        uniform_stress::<f64, 2>([20, 20], 1e-13);
        uniform_stress::<f64, 3>([15, 15, 14], 1e-13);
        uniform_stress::<f32, 2>([20, 20], 1e-5);
        uniform_stress::<f32, 3>([15, 15, 14], 1e-5);
    }

    #[test]
    fn linear_stress_gives_divergence_in_the_interior() {
        // P(X) = P0 + (∇P)·X ⇒ ü = div P / ρ exactly where K is uniform (two horizons deep)
        let lat = Lattice::<f64, 3>::new([15, 15, 15], 1e-3, 3.015);
        let fam = lat.families(Influence::Linear);
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let grad = |i: usize, j: usize, k: usize| 1e8 * ((i + 2 * j + 3 * k) as f64 - 4.0);
        let pk: Vec<Matrix<f64, 3>> = (0..lat.len())
            .map(|a| {
                let x = lat.x0[a];
                let p = Matrix::<f64, 3>::from_fn(|i, j| {
                    1e5 + (0..3).map(|k| grad(i, j, k) * x[k]).sum::<f64>()
                });
                p * shape.k_inv[a]
            })
            .collect();
        let div = Vector::<f64, 3>::from_fn(|i, _| (0..3).map(|j| grad(i, j, j)).sum::<f64>());
        let rho = vec![2000.0; lat.len()];
        let mut acc = vec![Vector::zeros(); lat.len()];
        pd_accelerations(&fam, &pk, &rho, &member, &mut acc);
        for i in 0..lat.len() {
            if lat.depth(i) >= 6 {
                let e = (acc[i] - div / 2000.0).norm() / (div.norm() / 2000.0);
                assert!(e < 1e-10, "relative error {e:e}");
            }
        }
    }

    fn momentum<T: Real, const D: usize>(n: [usize; D], tol: f64, stabilised: bool) {
        let lat = Lattice::<T, D>::new(n, 1e-3, 3.015);
        let mut fam = lat.families(Influence::Inverse);
        // some broken bonds too (pairs)
        for b in (0..fam.n_bonds()).step_by(17) {
            fam.break_pair(b);
        }
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let pk = random_mats::<T, D>(lat.len(), 11, 1e6);
        let pk: Vec<_> = pk.iter().zip(&shape.k_inv).map(|(p, k)| p * k).collect();
        let mut r = Rng(5);
        let rho: Vec<T> = (0..lat.len())
            .map(|_| T::lit(1900.0 + 300.0 * r.next()))
            .collect();
        let u: Vec<Vector<T, D>> = (0..lat.len())
            .map(|_| Vector::<T, D>::from_fn(|_, _| T::lit(1e-5 * r.next())))
            .collect();
        let mut f = vec![Matrix::<T, D>::zeros(); lat.len()];
        deformation_gradients(&fam, &shape, &u, &member, &mut f);
        let g0 = stabilisation_coefficient(
            T::lit(0.5),
            T::lit(1.25e8),
            T::lit(5.8e7),
            T::lit(3.015e-3),
            D,
        );
        let coef: Vec<T> = (0..lat.len())
            .map(|_| g0 * T::lit(1.0 + 0.5 * r.next()))
            .collect();
        let stab = Stabilisation {
            u: &u,
            f: &f,
            coef: &coef,
        };
        let mut acc = vec![Vector::<T, D>::zeros(); lat.len()];
        if stabilised {
            pd_accelerations_stabilised(&fam, &pk, &stab, &rho, &member, &mut acc);
        } else {
            pd_accelerations(&fam, &pk, &rho, &member, &mut acc);
        }
        let mut p = Vector::<f64, D>::zeros();
        let mut scale = 0.0;
        for i in 0..lat.len() {
            let m = (rho[i] * lat.volume[i]).to_f64();
            p += acc[i].map(|c| c.to_f64()) * m;
            scale += m * acc[i].map(|c| c.to_f64()).norm();
        }
        assert!(scale > 0.0);
        assert!(
            p.norm() <= tol * scale,
            "{} D={D}: |Σ m a| = {:e}, Σ m |a| = {scale:e}",
            T::NAME,
            p.norm()
        );
    }

    #[test]
    fn linear_momentum_is_conserved_for_random_stress() {
        momentum::<f64, 2>([19, 13], 1e-14, false);
        momentum::<f64, 3>([9, 8, 7], 1e-14, false);
        momentum::<f32, 2>([19, 13], 1e-6, false);
        momentum::<f32, 3>([9, 8, 7], 1e-6, false);
    }

    #[test]
    fn stabilisation_conserves_momentum() {
        momentum::<f64, 2>([19, 13], 1e-14, true);
        momentum::<f64, 3>([9, 8, 7], 1e-14, true);
        momentum::<f32, 3>([9, 8, 7], 1e-6, true);
    }

    fn stab_affine<T: Real, const D: usize>(n: [usize; D], fm: Matrix<f64, D>, tol: f64) {
        let lat = Lattice::<T, D>::new(n, 1e-3, 3.015);
        let fam = lat.families(Influence::Constant);
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let h = fm - Matrix::<f64, D>::identity();
        let u: Vec<Vector<T, D>> = lat
            .x0
            .iter()
            .map(|x| (h * x.map(|c| c.to_f64())).map(T::lit))
            .collect();
        let mut f = vec![Matrix::<T, D>::zeros(); lat.len()];
        deformation_gradients(&fam, &shape, &u, &member, &mut f);
        let g =
            stabilisation_coefficient(T::one(), T::lit(1.25e8), T::lit(5.8e7), T::lit(3.015e-3), D);
        let coef = vec![g; lat.len()];
        let pk = vec![Matrix::<T, D>::zeros(); lat.len()];
        let rho = vec![T::lit(1900.0); lat.len()];
        let stab = Stabilisation {
            u: &u,
            f: &f,
            coef: &coef,
        };
        let zero_f = vec![Matrix::<T, D>::identity(); lat.len()];
        let stab_wrong = Stabilisation {
            u: &u,
            f: &zero_f,
            coef: &coef,
        };
        for i in 0..lat.len() {
            let a = pd_acceleration_stabilised(&fam, i, &pk, &stab, rho[i]).map(|c| c.to_f64());
            // the same penalty with F = I (non-affine reference) sets the scale
            let s =
                pd_acceleration_stabilised(&fam, i, &pk, &stab_wrong, rho[i]).map(|c| c.to_f64());
            let scale: f64 = fam
                .bonds(i)
                .map(|b| {
                    (fam.xw(b).1 * g / rho[i]).to_f64()
                        * (u[fam.neighbour[b] as usize] - u[i])
                            .map(|c| c.to_f64())
                            .norm()
                })
                .sum();
            assert!(
                a.norm() <= tol * scale,
                "{} D={D} particle {i}: {:e} vs {scale:e}",
                T::NAME,
                a.norm()
            );
            if lat.depth(i) == 0 {
                assert!(s.norm() > 1e-3 * scale);
            }
        }
    }

    #[test]
    fn stabilisation_vanishes_for_affine_deformation() {
        let f2 = Matrix::<f64, 2>::new(1.1, 0.3, -0.2, 0.95);
        let f3 = Matrix::<f64, 3>::new(1.1, 0.3, 0.0, -0.2, 0.95, 0.1, 0.05, 0.0, 1.02);
        stab_affine::<f64, 2>([14, 12], f2, 1e-12);
        stab_affine::<f64, 3>([9, 9, 8], f3, 1e-12);
        stab_affine::<f32, 3>([9, 9, 8], f3, 1e-4);
    }

    #[test]
    fn stabilisation_resists_a_non_affine_mode() {
        // checkerboard (hourglass-like) displacement in 2D: the penalty pulls it back
        let lat = Lattice::<f64, 2>::new([16, 16], 1e-3, 3.015);
        let fam = lat.families(Influence::Constant);
        let member = vec![true; lat.len()];
        let shape = ShapeState::new(&fam, &member);
        let u: Vec<Vector<f64, 2>> = (0..lat.len())
            .map(|i| {
                let s = if (lat.ijk[i][0] + lat.ijk[i][1]) & 1 == 0 {
                    1.0
                } else {
                    -1.0
                };
                Vector::<f64, 2>::new(1e-6 * s, 0.0)
            })
            .collect();
        let mut f = vec![Matrix::zeros(); lat.len()];
        deformation_gradients(&fam, &shape, &u, &member, &mut f);
        let g = stabilisation_coefficient(0.5, 1.25e8, 5.8e7, 3.015e-3, 2);
        let coef = vec![g; lat.len()];
        let pk = vec![Matrix::zeros(); lat.len()];
        let stab = Stabilisation {
            u: &u,
            f: &f,
            coef: &coef,
        };
        for i in 0..lat.len() {
            if lat.depth(i) > 3 {
                let a = pd_acceleration_stabilised(&fam, i, &pk, &stab, 1900.0);
                assert!(a.dot(&u[i]) < 0.0, "restoring");
            }
        }
    }

    #[test]
    fn critical_stretch_formulas() {
        // 3D: s_c = sqrt(5 G / (9 K δ))
        let s = critical_stretch_from_energy_release(10.0, 1.25e8, 5.77e7, 3e-3, 3);
        assert!((s - (50.0f64 / (9.0 * 1.25e8 * 3e-3)).sqrt()).abs() < 1e-15);
        // 2D plane strain: s_c = sqrt(5 π G / (12 E δ)), E = 9KG/(3K + G)
        let (k, g): (f64, f64) = (1.25e8, 5.769_230_769e7);
        let e = 9.0 * k * g / (3.0 * k + g);
        assert!((e - 1.5e8).abs() < 10.0);
        let s2 = critical_stretch_from_energy_release(10.0, k, g, 3e-3, 2);
        assert!(
            (s2 - (5.0 * std::f64::consts::PI * 10.0 / (12.0 * e * 3e-3)).sqrt()).abs() < 1e-15
        );
        assert!(
            (micro_modulus(1.0f64, 1.0, 2.0, 3) - 18.0 / (std::f64::consts::PI * 16.0)).abs()
                < 1e-15
        );
    }

    fn bar<const D: usize>(n: [usize; D]) {
        let dx = 1e-3;
        let lat = Lattice::<f64, D>::new(n, dx, 3.015);
        let mut fam = lat.families(Influence::Constant);
        let xc = (n[0] as f64 / 2.0 - 0.5) * dx; // the plane between two lattice layers
        let jump = 0.5 * dx;
        let u: Vec<Vector<f64, D>> = lat
            .x0
            .iter()
            .map(|x| {
                let mut v = Vector::<f64, D>::zeros();
                if x[0] > xc {
                    v[0] = jump;
                }
                v
            })
            .collect();
        let sc = vec![0.02; lat.len()];
        let newly = break_bonds(&mut fam, &u, &sc);
        let mut crossing = 0;
        for a in 0..lat.len() {
            for b in fam.bonds(a) {
                let j = fam.neighbour[b] as usize;
                let crosses = (lat.x0[a][0] < xc) != (lat.x0[j][0] < xc);
                assert_eq!(fam.broken[b], crosses, "bond {a}->{j}");
                if crosses && a < j {
                    crossing += 1;
                }
            }
        }
        assert!(crossing > 0);
        assert_eq!(newly, crossing);
        assert_eq!(fam.n_broken(), crossing);
        for a in 0..lat.len() {
            let d = fam.damage(a);
            if (lat.x0[a][0] - xc).abs() > 3.015 * dx {
                assert_eq!(d, 0.0);
            } else {
                assert!(d > 0.0);
            }
        }
        // nothing more breaks, and a rigid translation breaks nothing
        assert_eq!(break_bonds(&mut fam, &u, &sc), 0);
        let mut fresh = lat.families(Influence::Constant);
        let t = vec![Vector::<f64, D>::from_element(0.3); lat.len()];
        assert_eq!(break_bonds(&mut fresh, &t, &sc), 0);
    }

    #[test]
    fn bond_failure_breaks_exactly_the_bonds_crossing_a_plane() {
        bar::<2>([30, 8]);
        bar::<3>([16, 7, 7]);
        // crossing bonds of a 1-wide 2D layer: count through the plane per row pair
        let lat = Lattice::<f64, 2>::new([12, 1], 1.0, 3.015);
        let mut fam = lat.families(Influence::Constant);
        let u: Vec<_> = lat
            .x0
            .iter()
            .map(|x| Vector::<f64, 2>::new(if x[0] > 5.5 { 0.5 } else { 0.0 }, 0.0))
            .collect();
        // bonds (5,6) (4,6) (5,7) (3,6) (4,7) (5,8): 6 undirected
        assert_eq!(break_bonds(&mut fam, &u, &[0.02; 12]), 6);
    }

    #[test]
    fn bond_stretch_is_exact_and_symmetric() {
        let xi = Vector::<f64, 3>::new(1.0, 2.0, 2.0);
        let du = Vector::<f64, 3>::new(0.5, -0.1, 0.3);
        let s = bond_stretch(&xi, &du);
        assert!((s - ((xi + du).norm() - 3.0) / 3.0).abs() < 1e-15);
        assert_eq!(s.to_bits(), bond_stretch(&-xi, &-du).to_bits());
        // (a zero increment may give −0 one way and +0 the other; both compare equal)
        assert_eq!(
            bond_stretch(&xi, &Vector::zeros()),
            bond_stretch(&-xi, &Vector::zeros())
        );
    }

    #[test]
    fn parallel_force_equals_serial_loop_bitwise() {
        let lat = Lattice::<f64, 3>::new([14, 13, 12], 1e-3, 3.015);
        let mut fam = lat.families(Influence::Linear);
        for b in (0..fam.n_bonds()).step_by(23) {
            fam.break_pair(b);
        }
        let member: Vec<bool> = (0..lat.len()).map(|i| i % 31 != 0).collect();
        let pk = random_mats::<f64, 3>(lat.len(), 3, 1e19);
        let rho = vec![1900.0; lat.len()];
        let mut par = vec![Vector::zeros(); lat.len()];
        crate::exec::with_threads(Some(4), || {
            pd_accelerations(&fam, &pk, &rho, &member, &mut par)
        });
        let mut ser = vec![Vector::zeros(); lat.len()];
        for i in 0..lat.len() {
            if member[i] {
                ser[i] = pd_acceleration(&fam, i, &pk, rho[i]);
            }
        }
        assert_eq!(par, ser);
        // stabilised variant
        let mut r = Rng(9);
        let u: Vec<Vector<f64, 3>> = (0..lat.len())
            .map(|_| Vector::from_fn(|_, _| 1e-6 * r.next()))
            .collect();
        let f = random_mats::<f64, 3>(lat.len(), 4, 0.01)
            .iter()
            .map(|m| m + Matrix::identity())
            .collect::<Vec<_>>();
        let coef = vec![1e20; lat.len()];
        let stab = Stabilisation {
            u: &u,
            f: &f,
            coef: &coef,
        };
        crate::exec::with_threads(Some(3), || {
            pd_accelerations_stabilised(&fam, &pk, &stab, &rho, &member, &mut par)
        });
        for i in 0..lat.len() {
            let s = if member[i] {
                pd_acceleration_stabilised(&fam, i, &pk, &stab, rho[i])
            } else {
                Vector::zeros()
            };
            assert_eq!(par[i], s);
        }
        // bond breaking is thread-count independent too
        let mut f1 = lat.families(Influence::Linear);
        let mut f2 = f1.clone();
        let u: Vec<Vector<f64, 3>> = (0..lat.len())
            .map(|_| Vector::from_fn(|_, _| 1e-4 * r.next()))
            .collect();
        let sc = vec![0.05; lat.len()];
        let n1 = crate::exec::with_threads(Some(1), || break_bonds(&mut f1, &u, &sc));
        let n2 = crate::exec::with_threads(Some(4), || break_bonds(&mut f2, &u, &sc));
        assert!(n1 > 0);
        assert_eq!(n1, n2);
        assert_eq!(f1.broken, f2.broken);
        for b in 0..f1.n_bonds() {
            assert_eq!(f1.broken[b], f1.broken[f1.reverse_slot(b)]);
        }
    }
}
