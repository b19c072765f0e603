//! Contact between soil particles that are not bonded (never bonded, or whose bond broke): the
//! peridynamic short-range force (Silling & Askari 2005, §"short-range forces"; LAMMPS
//! `pair peri/pmb`; Peridigm's `ShortRangeForceContactModel`, Parks, Littlewood, Mitchell &
//! Silling 2012; docs/method.md, "Contact between soil particles").
//!
//! A pair (a, b) of soil particles without an unbroken bond between them repels along the
//! line of centres when its current distance r = |y_a − y_b| falls below the contact distance
//!
//! d_ab = min(f_X |X_a − X_b|, ½ (d_a + d_b)),   d_a = s_d Δx_a,
//!
//! with the force on a (on b the exact negative)
//!
//! f_ab = c_ab V_a V_b (d_ab − r)/δ_ab · (y_a − y_b)/r,
//!
//! c_ab = ½ (c_a + c_b), c_a = k_c β_D K_a / δ_a^{D+1} (β₃ = 18/π, β₂ = 12/π, β₁ = 2: the
//! bond-based micromodulus), δ_ab = ½ (δ_a + δ_b). It derives from the pair potential
//!
//! φ_ab = c_ab V_a V_b (d_ab − r)² / (2 δ_ab),
//!
//! which [`ContactState::energy`] carries (½ φ_ab to each end) into the energy balance.
//!
//! The pairs are found with the crate's one neighbour search (a [`VerletList`] over the soil,
//! reach d_a plus a skin of half the smallest contact distance). Each particle gathers its own
//! force over its row; the pair's force is computed from the lower index to the higher with
//! the same operations in both rows, so action and reaction are exact negatives and the
//! result does not depend on the thread count. The state is a function of the positions and
//! the broken flags alone (nothing for a checkpoint to carry).

use crate::exec;
use crate::linalg::Vector;
use crate::material::soil::SoilMaterial;
use crate::neighbour::{make_search, SearchMethod, VerletList};
use crate::particles::{Kind, Particles};
use crate::pd::family::Families;
use crate::real::Real;

/// The contact parameters of a run (the `[contact]` keys, docs/cases.md).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// The contact-stiffness factor k_c on the bond-based micromodulus (15 in LAMMPS, after
    /// the EMU manual).
    pub stiffness: f64,
    /// The contact distance s_d in units of the particle spacing (d_a = s_d Δx_a; 1.35 in
    /// LAMMPS).
    pub distance: f64,
    /// The fraction f_X of the reference distance that caps the contact distance of a pair
    /// (0.9 in LAMMPS): neighbours in the reference lattice whose bond breaks are pushed only
    /// once they come closer than f_X |X_a − X_b|.
    pub reference_fraction: f64,
}

/// The micromodulus factor β_D of the bond-based model in D dimensions (c = β_D K/δ^{D+1}).
pub fn micromodulus_factor(d: usize) -> f64 {
    match d {
        1 => 2.0,
        2 => 12.0 / std::f64::consts::PI,
        _ => 18.0 / std::f64::consts::PI,
    }
}

/// A particle's contact constants: (k_c β_D K/δ^{D+1}, δ, s_d Δx); for a non-soil particle
/// unused.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactPoint<T> {
    /// c_a = k_c β_D K_a / δ_a^{D+1}.
    pub modulus: T,
    /// δ_a.
    pub horizon: T,
    /// d_a = s_d Δx_a.
    pub distance: T,
}

/// The contact constants of each particle: those of its soil material (`soils[material]`)
/// and spacing, the default for the others.
pub fn contact_points<T: Real, const D: usize>(
    params: &Contact,
    p: &Particles<T, D>,
    soils: &[Option<&SoilMaterial<T>>],
) -> Vec<ContactPoint<T>> {
    let beta = micromodulus_factor(D);
    (0..p.len())
        .map(
            |i| match soils.get(p.material[i] as usize).copied().flatten() {
                Some(s) if p.kind[i] == Kind::Soil => {
                    let dx = p.spacing[i].to_f64();
                    let delta = s.horizon_factor * dx;
                    ContactPoint {
                        modulus: T::lit(
                            params.stiffness * beta * s.bulk() / delta.powi(D as i32 + 1),
                        ),
                        horizon: T::lit(delta),
                        distance: T::lit(params.distance * dx),
                    }
                }
                _ => ContactPoint::default(),
            },
        )
        .collect()
}

/// The contact state of a run: the pair search and this evaluation's accelerations and pair
/// energies.
pub struct ContactState<T: Real, const D: usize> {
    /// The parameters.
    pub params: Contact,
    point: Vec<ContactPoint<T>>,
    member: Vec<bool>,
    reach: Vec<T>,
    list: VerletList<T, D>,
    /// Contact acceleration of each particle at the last evaluation.
    pub acc: Vec<Vector<T, D>>,
    /// ½ Σ_b φ_ab of each particle at the last evaluation (J).
    pub energy: Vec<f64>,
}

impl<T: Real, const D: usize> ContactState<T, D> {
    /// The contact state for the soil particles (`member[i]`) with constants `point` (see
    /// [`ContactPoint`]); `search` is the run's neighbour search structure.
    pub fn new(
        params: Contact,
        point: Vec<ContactPoint<T>>,
        member: Vec<bool>,
        search: SearchMethod,
    ) -> Self {
        let n = point.len();
        let dmin = (0..n)
            .filter(|&i| member[i])
            .map(|i| point[i].distance.to_f64())
            .fold(f64::INFINITY, f64::min);
        let skin = if dmin.is_finite() { 0.5 * dmin } else { 0.0 };
        ContactState {
            params,
            reach: point.iter().map(|c| c.distance).collect(),
            point,
            member,
            list: VerletList::new(make_search::<T, D>(search), T::lit(skin)),
            acc: vec![Vector::<T, D>::zeros(); n],
            energy: vec![0.0; n],
        }
    }

    /// Number of neighbour-list builds so far.
    pub fn builds(&self) -> usize {
        self.list.builds
    }

    /// Evaluates the contact forces at the current positions `x` (= X + u): brings the pair
    /// list up to date and gathers each particle's acceleration and its share of the pair
    /// energies.
    pub fn update(&mut self, x: &[Vector<T, D>], p: &Particles<T, D>, families: &Families<T, D>) {
        // the list holds the pairs within ½ (d_a + d_b) + skin, which every pair with
        // r < d_ab is
        self.list.update(x, &self.reach, &self.member, &self.member);
        let (point, member, list) = (&self.point, &self.member, &self.list.list);
        let frac = T::lit(self.params.reference_fraction);
        let half = T::lit(0.5);
        let (x0, vol, mass) = (&p.x0, &p.volume0, &p.mass);
        exec::for_each_mut2(&mut self.acc, &mut self.energy, |i, acc, energy| {
            let mut f = Vector::<T, D>::zeros();
            let mut e = 0.0f64;
            if member[i] {
                let bonds = families.bonds(i);
                let fam = &families.neighbour[bonds.clone()];
                for &j in list.row(i) {
                    let j = j as usize;
                    if !member[j] {
                        continue;
                    }
                    if let Ok(k) = fam.binary_search(&(j as u32)) {
                        if !families.broken[bonds.start + k] {
                            continue;
                        }
                    }
                    // the pair from its lower index: the same operations in both rows
                    let (a, b) = if i < j { (i, j) } else { (j, i) };
                    let dv = x[a] - x[b];
                    let r2 = dv.norm_squared();
                    let cap = frac * (x0[a] - x0[b]).norm();
                    let dab = half * (point[a].distance + point[b].distance);
                    let d = if cap < dab { cap } else { dab };
                    if !(r2 < d * d) || r2 <= T::zero() {
                        continue;
                    }
                    let r = r2.sqrt();
                    let c = half * (point[a].modulus + point[b].modulus);
                    let delta = half * (point[a].horizon + point[b].horizon);
                    let over = d - r;
                    let cvv = c * vol[a] * vol[b];
                    let s = cvv * over / (delta * r);
                    if i == a {
                        f += dv * s;
                    } else {
                        f -= dv * s;
                    }
                    // ½ φ_ab = ½ c V_a V_b (d − r)²/(2δ) to each end
                    e += 0.25 * (cvv * over * over / delta).to_f64();
                }
            }
            *acc = f / mass[i];
            *energy = e;
        });
    }
}

impl<T: Real, const D: usize> crate::sim::Simulation<T, D> {
    /// Re-evaluates the contact forces' pair energies at the current state (after a
    /// checkpoint is restored: the accelerations come from the checkpoint, the energies,
    /// a function of the positions and broken bonds alone, are recomputed bitwise).
    pub(crate) fn refresh_contact(&mut self) {
        let (Some(c), Some(pd)) = (self.contact.as_mut(), self.pd.as_ref()) else {
            return;
        };
        let p = &self.particles;
        let x: Vec<Vector<T, D>> = (0..p.len()).map(|i| p.x0[i] + p.u[i]).collect();
        let exec = self.exec;
        exec.install(|| c.update(&x, p, &pd.families));
    }
}
