//! The peridynamic–SPH coupling (docs/method.md §5; the paper's §2.1, (11), (23)–(24)): how
//! the soil is seen by the gas, how the gas is seen by the soil, and how the two solvers'
//! accelerations are merged into one per particle.
//!
//! Two couplings are offered ([`Coupling`]):
//!
//! - **pair** (the default, §5.2): PD families hold soil–soil bonds only; a soil particle
//!   inside a gas support is seen as SPH ([`soil_seen_as_sph`]) and takes the exact reaction
//!   of every gas–soil pair force of the SPH rates (§5.3), so its acceleration is the PD one
//!   plus the SPH one of its transposed row ([`merge_accelerations`]); the gas takes the whole
//!   pair work into its internal energy ([`Coupling::gas_work_share`] = 1).
//! - **paper** (§5.4): the paper's literal scheme: gas particles join the PD families
//!   ([`Coupling::gas_in_families`]) and are seen as PD with P = −J p F⁻ᵀ (11)
//!   ([`gas_seen_as_pd`]); the soil's acceleration is its PD one only, and the gas takes half
//!   the pair work, as the symmetric (20) reads.
//!
//! The pair force itself (the volume form of §5.3) is evaluated in the SPH rate loop
//! (`sph::rates`), where the gas–soil pairs are met; this module says what each coupling
//! does with it.

use crate::linalg::{det, Matrix, Vector};
use crate::particles::Kind;
use crate::real::Real;

/// Which peridynamic–SPH coupling a run uses (the case's `coupling` key).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Coupling {
    /// Soil–soil families; the soil takes the SPH reaction of the gas–soil pair forces
    /// (docs/method.md §5.2).
    #[default]
    Pair,
    /// The paper's literal scheme: gas particles in the PD families with (11) (§5.4).
    Paper,
}

impl Coupling {
    /// Every spelling a case may use, in order.
    pub const NAMES: &'static [&'static str] = &["pair", "paper"];

    /// The case-file spelling.
    pub fn name(self) -> &'static str {
        match self {
            Coupling::Pair => "pair",
            Coupling::Paper => "paper",
        }
    }

    /// Whether gas particles join the PD families (and get K, F and (11)).
    pub fn gas_in_families(self) -> bool {
        self == Coupling::Paper
    }

    /// Whether particle of `kind` is a PD family member under this coupling: the soil, and
    /// the gas too under the paper's coupling.
    pub fn family_member(self, kind: Kind) -> bool {
        kind == Kind::Soil || self.gas_in_families()
    }

    /// The share of a gas–soil pair's work m_B S_AB (v_A − v_B)·Ĝ_AB that goes into the gas
    /// particle's internal energy (§5.3): all of it under `pair`, where the soil receives the
    /// reaction and the work is the gas's alone; half under `paper`, as (20) reads.
    pub fn gas_work_share<T: Real>(self) -> T {
        match self {
            Coupling::Pair => T::one(),
            Coupling::Paper => T::lit(0.5),
        }
    }
}

impl std::fmt::Display for Coupling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// J used in the soil's SPH view: J itself where positive, 10⁻³ where the particle has
/// inverted (a guard against a negative density, §5.1).
#[inline]
fn guarded_j<T: Real>(j: T) -> T {
    if j > T::zero() {
        j
    } else {
        T::lit(1e-3)
    }
}

/// The soil seen as SPH (§5.1, the paper's (23)–(24)): for every soil particle
/// ρ = ρ⁰/J (23), h = η (V⁰ J)^{1/D}, p = −tr σ / 3 + q (24, with the viscous pressure q of
/// §3.7) and c = the soil model's c_p (§3.5), from the particle's J, σ and q of this step's
/// PD update. Gas particles are left as they are.
pub fn soil_seen_as_sph<T: Real, const D: usize>(
    pd: &crate::pd::solver::PdState<T, D>,
    p: &mut crate::particles::Particles<T, D>,
    eta: T,
) {
    let point = &pd.point;
    let state = &pd.state;
    let models = &pd.models;
    let inv_d = T::one() / T::count(D);
    let (kind, rho0, vol0, mat) = (&p.kind, &p.rho0, &p.volume0, &p.material);
    crate::exec::for_each_mut2(&mut p.rho, &mut p.h, |i, rho, h| {
        if kind[i] == Kind::Soil {
            let j = guarded_j(point[i].j);
            *rho = rho0[i] / j;
            *h = eta * (vol0[i] * j).powf(inv_d);
        }
    });
    let rho = &p.rho;
    crate::exec::for_each_mut2(&mut p.p, &mut p.c, |i, pi, ci| {
        if kind[i] == Kind::Soil {
            let j = guarded_j(point[i].j);
            *pi = -(state[i].stress.trace() / T::lit(3.0)) + point[i].q;
            *ci = models[mat[i] as usize]
                .as_ref()
                .map(|m| m.sound_speed(rho[i], j))
                .unwrap_or(T::zero());
        }
    });
}

/// The soil's density at the new level as the SPH rates read it: the soil's ρ⁰/J of
/// [`soil_seen_as_sph`] copied into the predicted densities (the gas keeps its own ρ*).
pub fn soil_density_into<T: Real>(kind: &[Kind], rho: &[T], rho_pred: &mut [T]) {
    for i in 0..kind.len() {
        if kind[i] == Kind::Soil {
            rho_pred[i] = rho[i];
        }
    }
}

/// The gas seen as PD under the paper's coupling (11): a gas particle in a PD family gets its
/// own F from its reference family and the force-state factor P K⁻¹ with P = −J p F⁻ᵀ (the
/// D×D block; F_zz = 1 in plane strain). Takes F and F⁻¹ (None if singular), K⁻¹ and the gas
/// pressure; returns (P K⁻¹, J).
#[inline]
pub fn gas_seen_as_pd<T: Real, const D: usize>(
    f: &Matrix<T, D>,
    f_inv: Option<Matrix<T, D>>,
    k_inv: &Matrix<T, D>,
    pressure: T,
) -> (Matrix<T, D>, T) {
    let j = det(f);
    let finv_t = f_inv.map_or_else(Matrix::<T, D>::zeros, |m| m.transpose());
    ((finv_t * (-(j * pressure))) * *k_inv, j)
}

/// One acceleration per particle from the two solvers (§5.2, §5.4): under `pair` the PD
/// acceleration plus the SPH one (for the soil, the reaction of its gas–soil pairs; for the
/// gas, its SPH acceleration, the PD one being zero); under `paper` the soil's PD one alone
/// and the gas's SPH one. Without soil (`pd_acc` None) the SPH acceleration.
pub fn merge_accelerations<T: Real, const D: usize>(
    coupling: Coupling,
    kind: &[Kind],
    pd_acc: Option<&[Vector<T, D>]>,
    sph_acc: impl Fn(usize) -> Vector<T, D> + Sync,
    acc: &mut [Vector<T, D>],
) {
    match (pd_acc, coupling) {
        (Some(pacc), Coupling::Paper) => crate::exec::for_each_mut(acc, |i, a| {
            *a = if kind[i] == Kind::Soil {
                pacc[i]
            } else {
                sph_acc(i)
            }
        }),
        (Some(pacc), Coupling::Pair) => {
            crate::exec::for_each_mut(acc, |i, a| *a = sph_acc(i) + pacc[i])
        }
        (None, _) => crate::exec::for_each_mut(acc, |i, a| *a = sph_acc(i)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn work_shares_and_membership_follow_the_coupling() {
        assert_eq!(Coupling::Pair.gas_work_share::<f64>(), 1.0);
        assert_eq!(Coupling::Paper.gas_work_share::<f64>(), 0.5);
        assert!(Coupling::Pair.family_member(Kind::Soil));
        assert!(!Coupling::Pair.family_member(Kind::Gas));
        assert!(Coupling::Paper.family_member(Kind::Gas));
        assert_eq!(Coupling::default(), Coupling::Pair);
    }

    #[test]
    fn gas_seen_as_pd_is_minus_j_p_f_inverse_transpose_k_inverse() {
        // F = diag(2, 1, 1): J = 2, F⁻ᵀ = diag(1/2, 1, 1); K⁻¹ = 3 I; p = 5:
        // P K⁻¹ = −J p F⁻ᵀ K⁻¹ = diag(−15, −30, −30)
        let f = Matrix::<f64, 3>::from_diagonal(&Vector::<f64, 3>::new(2.0, 1.0, 1.0));
        let k_inv = Matrix::<f64, 3>::identity() * 3.0;
        let (pk, j) = gas_seen_as_pd(&f, f.try_inverse(), &k_inv, 5.0);
        assert_eq!(j, 2.0);
        let want = Matrix::<f64, 3>::from_diagonal(&Vector::<f64, 3>::new(-15.0, -30.0, -30.0));
        assert_eq!(pk, want);
        // a singular F carries no force
        let (pk0, _) = gas_seen_as_pd(&Matrix::<f64, 3>::zeros(), None, &k_inv, 5.0);
        assert_eq!(pk0, Matrix::<f64, 3>::zeros());
    }

    #[test]
    fn merged_acceleration_is_the_sum_under_pair_and_the_pd_one_for_paper_soil() {
        let kind = [Kind::Soil, Kind::Gas];
        let pd = [Vector::<f64, 1>::new(1.0), Vector::<f64, 1>::new(0.0)];
        let sph = [Vector::<f64, 1>::new(10.0), Vector::<f64, 1>::new(20.0)];
        let mut acc = [Vector::<f64, 1>::zeros(); 2];
        merge_accelerations(Coupling::Pair, &kind, Some(&pd), |i| sph[i], &mut acc);
        assert_eq!((acc[0][0], acc[1][0]), (11.0, 20.0));
        merge_accelerations(Coupling::Paper, &kind, Some(&pd), |i| sph[i], &mut acc);
        assert_eq!((acc[0][0], acc[1][0]), (1.0, 20.0));
        merge_accelerations(Coupling::Pair, &kind, None, |i| sph[i], &mut acc);
        assert_eq!((acc[0][0], acc[1][0]), (10.0, 20.0));
    }
}
