//! The per-step peridynamic update of the soil (Fig. 3, "PD stress and viscosity" and "PD
//! acceleration"): bond failure, kinematics, objective stress update, artificial viscosity,
//! Cauchy → PK1, and the force gather, plus the energy bookkeeping (docs/method.md §3, §7).

use crate::bonds::{build_families_with, Families, FamilySearch};
use crate::coupling::Coupling;
use crate::exec;
use crate::linalg::{det, embed3, project, Matrix, Vector};
use crate::material::soil::{BondFailure, SoilMaterial};
use crate::material::{update_stress, ElasticParams, SoilModel, SoilState};
use crate::particles::{Kind, Particles};
use crate::pd::bondloop::{force_row, kin_row, Geo, GeoEntry, KinSums, Rec, Rows};
use crate::pd::family::GeoIds;
use crate::pd::influence::Influence;
use crate::pd::{
    critical_stretch_from_energy_release, kinematics_from_sums, pd_accelerations_stabilised,
    shape_of, stabilisation_coefficient, ShapeState, Stabilisation,
};
use crate::real::Real;
use nalgebra::Matrix3;
use std::sync::atomic::Ordering;

/// Per-particle results of the kinematics + stress pass.
#[derive(Clone, Copy, Debug)]
pub struct PdPoint<T: Real, const D: usize> {
    /// Deformation gradient F_{n+1}.
    pub f: Matrix<T, D>,
    /// J = det F (with F_zz = 1 in plane strain).
    pub j: T,
    /// Viscous pressure q ≥ 0.
    pub q: T,
    /// P K⁻¹ (D×D block), the force-state factor.
    pub pk_inv: Matrix<T, D>,
    /// Internal work increment of this step (J), V⁰ J σ̄ : γ; where bonds broke in the step,
    /// ½ V⁰ (J⁽ⁿ⁾ σ_n : γ⁽ⁿ⁾ + J σ_{n+1} : γ) with the family before the breaks for the first
    /// half, and the first half only for a particle freed in it (docs/method.md §7).
    pub work: f64,
    /// Viscous dissipation increment (J).
    pub viscous: f64,
    /// Undirected bonds newly broken this step with this particle the lower index.
    pub newly: u32,
}

/// The soil's peridynamic state.
pub struct PdState<T: Real, const D: usize> {
    /// Bond families (reference configuration, soil–soil bonds only).
    pub families: Families<T, D>,
    /// K⁻¹ and free flags.
    pub shape: ShapeState<T, D>,
    /// Constitutive state per particle (gas particles carry an unused default).
    pub state: Vec<SoilState<T>>,
    /// Per-particle kinematic results.
    pub point: Vec<PdPoint<T, D>>,
    /// Constitutive model per material (None for gas).
    pub models: Vec<Option<SoilModel<T>>>,
    /// Per-material (C_q, C_l, stabilisation coefficient).
    pub viscosity: Vec<(T, T, T)>,
    /// Critical stretch per particle.
    pub critical_stretch: Vec<T>,
    /// Soil membership (the particles that get PD forces and a stress state).
    pub member: Vec<bool>,
    /// Family membership: the soil, plus the gas under the paper's literal coupling.
    pub family_member: Vec<bool>,
    /// The coupling: under `paper` gas particles are in PD families with P = −J p F⁻ᵀ (11).
    pub coupling: Coupling,
    /// Displacement at the start of the step (u_n).
    pub u_prev: Vec<Vector<T, D>>,
    /// Stabilisation coefficient per particle (0: off).
    pub stab: Vec<T>,
    /// Accumulated internal work (J): stored + plastic.
    pub work: f64,
    /// Accumulated plastic dissipation is Σ V⁰ J wᵖ (read from the state); viscous (J):
    pub viscous: f64,
    /// Total broken (undirected) bonds.
    pub broken: usize,
    /// PD accelerations (before the SPH reaction is added).
    pub acc: Vec<Vector<T, D>>,
    /// Soil centroid at set-up.
    pub centroid0: [f64; 3],
    /// With symmetry planes, the weights of the own particles in the sums of work, viscous
    /// dissipation, plastic dissipation and broken bonds (the images after them count 0);
    /// `None`: every particle with weight 1.
    pub sum_weights: Option<std::sync::Arc<[f64]>>,
    fs: Vec<Matrix<T, D>>,
    fcur: Vec<Matrix<T, D>>,
    /// Per-particle records of the bond loops (kinematics, then force; see `bondloop`).
    rec: Vec<Rec<T>>,
    /// The bond loops' form of the families' geometry table (rebuilt each update).
    geo: Vec<GeoEntry<T>>,
    any_stab: bool,
}

impl<T: Real, const D: usize> PdState<T, D> {
    /// Bytes held by the per-particle state (everything but the families).
    pub fn point_bytes(&self) -> usize {
        use crate::sim::vec_bytes;
        let sh = &self.shape;
        vec_bytes(&sh.k_inv)
            + vec_bytes(&sh.lambda_min_intact)
            + vec_bytes(&sh.free)
            + vec_bytes(&self.state)
            + vec_bytes(&self.point)
            + vec_bytes(&self.critical_stretch)
            + vec_bytes(&self.member)
            + vec_bytes(&self.family_member)
            + vec_bytes(&self.u_prev)
            + vec_bytes(&self.stab)
            + vec_bytes(&self.acc)
            + vec_bytes(&self.fs)
            + vec_bytes(&self.fcur)
            + vec_bytes(&self.rec)
            + vec_bytes(&self.geo)
            + self.sum_weights.as_ref().map_or(0, |w| 8 * w.len())
    }

    /// Builds the families (the paper's "Linklist") and the initial shape tensors.
    /// Under the paper's coupling the gas particles join the families (the paper's literal
    /// scheme, docs/method.md §5.4), with the horizon factor of the first soil material. `search` picks
    /// the candidate search of the family build (the families do not depend on it).
    pub fn new(
        p: &Particles<T, D>,
        soils: &[Option<&SoilMaterial<T>>],
        coupling: Coupling,
        search: FamilySearch,
        table: crate::bonds::BondTable,
    ) -> Self {
        let n = p.len();
        let member: Vec<bool> = p.kind.iter().map(|&k| k == Kind::Soil).collect();
        let family_member: Vec<bool> = p.kind.iter().map(|&k| coupling.family_member(k)).collect();
        let mat = |i: usize| soils[p.material[i] as usize];
        let gas_factor = soils
            .iter()
            .flatten()
            .next()
            .map(|s| s.horizon_factor)
            .unwrap_or(3.015);
        let horizon: Vec<T> = (0..n)
            .map(|i| match mat(i) {
                Some(s) => T::lit(s.horizon_factor) * p.spacing[i],
                None if coupling.gas_in_families() => T::lit(gas_factor) * p.spacing[i],
                None => T::zero(),
            })
            .collect();
        let influence = soils
            .iter()
            .flatten()
            .next()
            .map(|s| s.influence)
            .unwrap_or(Influence::Constant);
        let families = build_families_with(
            &p.x0,
            &p.volume0,
            &horizon,
            &family_member,
            influence,
            search,
            table,
        );
        let shape = ShapeState::new(&families, &family_member);
        let models: Vec<Option<SoilModel<T>>> = soils.iter().map(|s| s.map(|s| s.model)).collect();
        let viscosity = soils
            .iter()
            .map(|s| match s {
                Some(s) => (
                    T::lit(s.viscosity_quadratic),
                    T::lit(s.viscosity_linear),
                    T::lit(s.stabilisation),
                ),
                None => (T::zero(), T::zero(), T::zero()),
            })
            .collect::<Vec<_>>();
        let default_model =
            SoilModel::elastic(ElasticParams::<T>::from_young_poisson(1.0, 0.0).unwrap());
        let state = (0..n)
            .map(|i| {
                let model = models[p.material[i] as usize]
                    .as_ref()
                    .unwrap_or(&default_model);
                match mat(i) {
                    Some(s) if member[i] => {
                        let [xx, yy, zz, xy, yz, xz] = s.initial_stress.map(T::lit);
                        SoilState::with_stress(
                            model,
                            Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz),
                        )
                    }
                    _ => SoilState::new(model),
                }
            })
            .collect();
        let critical_stretch = (0..n)
            .map(|i| match mat(i) {
                Some(s) => match s.failure {
                    BondFailure::EnergyReleaseRate(g) => critical_stretch_from_energy_release(
                        T::lit(g),
                        T::lit(s.bulk()),
                        T::lit(s.shear()),
                        horizon[i],
                        D,
                    ),
                    BondFailure::CriticalStretch(sc) => T::lit(sc.min(1e30)),
                },
                None => T::lit(1e30),
            })
            .collect();
        let stab: Vec<T> = (0..n)
            .map(|i| match mat(i) {
                Some(s) if s.stabilisation > 0.0 => stabilisation_coefficient(
                    T::lit(s.stabilisation),
                    T::lit(s.bulk()),
                    T::lit(s.shear()),
                    horizon[i],
                    D,
                ),
                _ => T::zero(),
            })
            .collect();
        let any_stab = stab.iter().any(|&s| s > T::zero());
        let (mut c, mut m) = ([0.0; 3], 0.0);
        for i in 0..n {
            if member[i] {
                let x = crate::linalg::pad3(&p.x0[i]);
                let w = p.mass[i].to_f64();
                for k in 0..3 {
                    c[k] += w * x[k];
                }
                m += w;
            }
        }
        if m > 0.0 {
            c = c.map(|x| x / m);
        }
        let point = PdPoint {
            f: Matrix::<T, D>::identity(),
            j: T::one(),
            q: T::zero(),
            pk_inv: Matrix::<T, D>::zeros(),
            work: 0.0,
            viscous: 0.0,
            newly: 0,
        };
        PdState {
            families,
            shape,
            state,
            point: vec![point; n],
            models,
            viscosity,
            critical_stretch,
            member,
            family_member,
            coupling,
            u_prev: p.u.clone(),
            stab,
            work: 0.0,
            viscous: 0.0,
            broken: 0,
            acc: vec![Vector::<T, D>::zeros(); n],
            centroid0: c,
            sum_weights: None,
            fs: Vec::new(),
            fcur: Vec::new(),
            rec: vec![Rec::default(); n],
            geo: Vec::new(),
            any_stab,
        }
    }

    /// Bond failure, kinematics, stress and viscosity for the step u_prev → p.u of length
    /// `dt`; then updates the soil's SPH view ([`crate::coupling::soil_seen_as_sph`]:
    /// ρ = ρ⁰/J (23), p = −tr σ/3 (24), c, h) and computes the PD accelerations.
    pub fn update(&mut self, p: &mut Particles<T, D>, dt: T, eta: T) {
        self.update_kinematics(p, dt);
        crate::coupling::soil_seen_as_sph(self, p, eta);
        self.update_forces(p);
    }

    /// The first part of [`PdState::update`]: bond failure, kinematics, stress, viscosity
    /// and P K⁻¹ (the soil's SPH view is [`crate::coupling::soil_seen_as_sph`]), for the
    /// step u_prev → p.u of length `dt` (the viscosity's rate of deformation is that of the
    /// step, sym G / dt).
    pub fn update_kinematics(&mut self, p: &Particles<T, D>, dt: T) {
        // One fused pass per particle over its own bonds (each particle writes only its own
        // bond slots, K⁻¹ and free flag, so the pass is a gather): bond failure on the new
        // configuration (the bitwise-symmetric test, so A→B and B→A break together), the
        // kinematic bond sums over the remaining bonds, K⁻¹ again when a bond of this particle
        // broke, then kinematics, stress, viscosity and P K⁻¹.
        //
        // The bond loops are the packed ones of `bondloop` at the SIMD level in force: one
        // record (u, Δu, s_c(2 + s_c)) per particle, one geometry entry per distinct bond.
        let level = crate::simd::active();
        let u = &p.u;
        {
            let (up, cs) = (&self.u_prev, &self.critical_stretch);
            exec::for_each_mut(&mut self.rec, |i, r| {
                *r = Rec::kin(&u[i], &(u[i] - up[i]), cs[i]);
            });
        }
        let crate::bonds::Families {
            offsets,
            neighbour,
            xi,
            weight,
            broken,
            geo_table,
            geo,
            ..
        } = &mut self.families;
        let (offsets, neighbour, xi, weight) = (&*offsets, &*neighbour, &*xi, &*weight);
        let (geo_table, geo) = (&*geo_table, &*geo);
        self.geo.clear();
        self.geo
            .extend(geo_table.iter().map(|(x, w)| GeoEntry::new(x, *w)));
        let geo_src = match geo {
            GeoIds::None => Geo::PerBond { xi, weight },
            GeoIds::Narrow(id) => Geo::Table {
                table: &self.geo,
                id,
            },
            GeoIds::Wide(id) => Geo::WideTable {
                table: &self.geo,
                id,
            },
        };
        let rows = Rows {
            offsets,
            neighbour,
            rec: &self.rec,
        };
        // (ξ, ω V_B) of a bond, as `Families::xw`
        let xw = |b: usize| {
            if geo.is_empty() {
                (xi[b], weight[b])
            } else {
                geo_table[geo.id(b)]
            }
        };
        let flags = exec::as_atomic(broken);
        let ShapeState {
            k_inv,
            lambda_min_intact,
            free,
            free_threshold,
        } = &mut self.shape;
        let (lam0, thr) = (&*lambda_min_intact, *free_threshold);
        let free = exec::as_atomic(free);
        let member = &self.member;
        let family_member = &self.family_member;
        let gas_p = &p.p;
        let (models, visc) = (&self.models, &self.viscosity);
        let (mat, rho0, vol0, spacing) = (&p.material, &p.rho0, &p.volume0, &p.spacing);
        let half = T::lit(0.5);
        exec::for_each_mut3(&mut self.point, &mut self.state, k_inv, |i, pt, st, ki| {
            let q_n = pt.q;
            pt.work = 0.0;
            pt.viscous = 0.0;
            pt.newly = 0;
            if !family_member[i] {
                return;
            }
            let (lo, hi) = (offsets[i], offsets[i + 1]);
            let sums = kin_row::<T, D>(level, &rows, &geo_src, flags, i);
            let (a1, ad) = (sums.a1, sums.ad);
            let (newly, broke) = (sums.newly, sums.broke);
            pt.newly = newly;
            // the family of the step's first half kick (before this pass's breaks): its K⁻¹,
            // free flag and kinematics, for the work of that kick (docs/method.md §7)
            let (k_inv_n, was_free) = (*ki, free[i].load(Ordering::Relaxed));
            if broke {
                // K over the remaining bonds (this particle's flags only: written above)
                let mut k = Matrix::<T, D>::zeros();
                let mut intact = 0usize;
                for b in lo..hi {
                    if flags[b].load(Ordering::Relaxed) {
                        continue;
                    }
                    intact += 1;
                    let (x, w) = xw(b);
                    k += (x * w) * x.transpose();
                }
                let (kk, fr) = shape_of(&k, intact, lam0[i], thr);
                *ki = kk;
                free[i].store(fr, Ordering::Relaxed);
            }
            if free[i].load(Ordering::Relaxed) {
                if broke && !was_free && member[i] {
                    // freed in this pass: the first half kick's force did work on γ_n
                    let (gamma_n, j_half_n) = strain_before_breaks(&sums, &k_inv_n);
                    let v = (vol0[i] * j_half_n * half).to_f64();
                    pt.work = v * st.stress.dot(&gamma_n).to_f64();
                    pt.viscous = -v * q_n.to_f64() * gamma_n.trace().to_f64();
                }
                st.stress = Matrix3::zeros();
                pt.pk_inv = Matrix::<T, D>::zeros();
                pt.q = T::zero();
                return;
            }
            if !member[i] {
                // a gas particle seen as PD (paper coupling, `coupling::gas_seen_as_pd`)
                let (k, f_inv) = kinematics_from_sums(&a1, &ad, ki);
                let (pk_inv, j) = crate::coupling::gas_seen_as_pd(&k.f, f_inv, ki, gas_p[i]);
                pt.pk_inv = pk_inv;
                pt.f = k.f;
                pt.j = j;
                return;
            }
            let model = models[mat[i] as usize].as_ref().expect("soil model");
            let (k, f_inv) = kinematics_from_sums(&a1, &ad, ki);
            let j = det(&k.f);
            let g3 = embed3(&k.g, T::zero());
            let sigma_n = st.stress;
            let j_half = det(&k.f_half);
            update_stress(model, st, &g3, j);
            let gamma = (g3 + g3.transpose()) * half;
            let sbar = (sigma_n + st.stress) * half;
            pt.work = (vol0[i] * j_half).to_f64() * sbar.dot(&gamma).to_f64();
            let broke_n = (broke && !was_free).then(|| strain_before_breaks(&sums, &k_inv_n));
            // artificial bulk viscosity (docs/method.md §3.7): q = ρ (C_q² l² trD² − C_l l c trD),
            // trD < 0, with the step's rate of deformation D_{n+½} = sym G / dt (Eq. (46))
            let trd = k.g.trace() / dt;
            let (cq, cl, _) = visc[mat[i] as usize];
            let rho = rho0[i] / j;
            let l = spacing[i];
            pt.q = if trd < T::zero() && j > T::zero() {
                let c = model.sound_speed(rho, j);
                rho * (cq * cq * l * l * trd * trd - cl * l * c * trd)
            } else {
                T::zero()
            };
            // Cauchy → PK1: P = J (σ − q I) F⁻ᵀ, force factor P K⁻¹ (D×D block). With
            // F_zz = 1 in plane strain, F⁻ᵀ is block diagonal, so the D×D block of P is the
            // D×D block of σ − q I times the D×D F⁻ᵀ: no 3×3 inverse is needed.
            let total = project::<T, D>(&st.stress) - Matrix::<T, D>::identity() * pt.q;
            let finv_t = f_inv.map_or_else(Matrix::<T, D>::zeros, |m| m.transpose());
            pt.pk_inv = (total * finv_t) * (*ki * j);
            // the step's two half kicks used q_n and q_{n+1}: the viscous work is their mean
            // on γ, as the elastic work takes σ̄ (docs/method.md §7)
            let q_bar = (q_n + pt.q) * half;
            pt.viscous = -(vol0[i] * j_half).to_f64() * q_bar.to_f64() * gamma.trace().to_f64();
            if let Some((gamma_n, j_half_n)) = broke_n {
                // bonds broke in this pass: the first half kick's force (σ_n, q_n) acted
                // through the family before the breaks, so its half of the work is taken on
                // that family's γ_n, the second half on this one's γ
                let (vn, v1) = (
                    (vol0[i] * j_half_n * half).to_f64(),
                    (vol0[i] * j_half * half).to_f64(),
                );
                pt.work = vn * sigma_n.dot(&gamma_n).to_f64() + v1 * st.stress.dot(&gamma).to_f64();
                pt.viscous = -vn * q_n.to_f64() * gamma_n.trace().to_f64()
                    - v1 * pt.q.to_f64() * gamma.trace().to_f64();
            }
            pt.f = k.f;
            pt.j = j;
        });
        let (n, w) = summed(self.sum_weights.as_deref(), p.len());
        let point = &self.point;
        let newly = exec::sum_ordered(n, 0usize, |i| point[i].newly as usize);
        let work = exec::sum_ordered(n, 0.0, |i| w(i) * point[i].work);
        let viscous = exec::sum_ordered(n, 0.0, |i| w(i) * point[i].viscous);
        self.broken += newly;
        self.work += work;
        self.viscous += viscous;
    }

    /// The second part of [`PdState::update`]: the PD accelerations (25) from the P K⁻¹ and
    /// F of [`PdState::update_kinematics`].
    pub fn update_forces(&mut self, p: &Particles<T, D>) {
        let level = crate::simd::active();
        let point = &self.point;
        // PD accelerations (Eq. (25))
        if self.any_stab {
            self.fs.resize(p.len(), Matrix::<T, D>::zeros());
            self.fcur.resize(p.len(), Matrix::<T, D>::identity());
            exec::for_each_mut(&mut self.fs, |i, m| *m = point[i].pk_inv);
            exec::for_each_mut(&mut self.fcur, |i, m| *m = point[i].f);
            let stab = Stabilisation {
                u: &p.u,
                f: &self.fcur,
                coef: &self.stab,
            };
            pd_accelerations_stabilised(
                &self.families,
                &self.fs,
                &stab,
                &p.rho0,
                &self.member,
                &mut self.acc,
            );
        } else {
            exec::for_each_mut(&mut self.rec, |i, r| *r = Rec::force(&point[i].pk_inv));
            let fam = &self.families;
            let geo_src = Geo::of(fam, &self.geo);
            let rows = Rows {
                offsets: &fam.offsets,
                neighbour: &fam.neighbour,
                rec: &self.rec,
            };
            let (member, rho0, broken) = (&self.member, &p.rho0, &fam.broken);
            exec::for_each_mut(&mut self.acc, |i, a| {
                *a = if member[i] {
                    let (s_wxi, s_b) = force_row::<T, D>(level, &rows, &geo_src, broken, i);
                    (point[i].pk_inv * s_wxi + s_b) / rho0[i]
                } else {
                    Vector::zeros()
                };
            });
        }
    }

    /// Recomputes K⁻¹ and the free flags from the broken-bond flags (after a restart).
    pub fn refresh_shape(&mut self) {
        self.shape
            .compute_shape(&self.families, &self.family_member);
    }

    /// Called at the start of each step: remember u_n.
    pub fn begin_step(&mut self, u: &[Vector<T, D>]) {
        self.u_prev.copy_from_slice(u);
    }

    /// Σ V⁰ J wᵖ: plastic dissipation (J).
    pub fn plastic(&self, p: &Particles<T, D>) -> f64 {
        let (n, w) = summed(self.sum_weights.as_deref(), p.len());
        exec::sum_ordered(n, 0.0, |i| {
            if self.member[i] {
                w(i) * (p.volume0[i] * self.point[i].j).to_f64()
                    * self.state[i].plastic_work.to_f64()
            } else {
                0.0
            }
        })
    }
}

/// The particles the whole-model sums run over (the first `n` of `len`) and their weights
/// ([`PdState::sum_weights`]).
fn summed(w: Option<&[f64]>, len: usize) -> (usize, impl Fn(usize) -> f64 + Sync + '_) {
    (w.map_or(len, |w| w.len()), move |i: usize| {
        w.map_or(1.0, |w| w[i])
    })
}

/// γ = sym G and J_{n+½} of the family a particle had before the bonds that broke in this
/// pass (their sums put back into `sums`, with the K⁻¹ `k_inv_n` of that family): the strain
/// increment through which the step's first half kick did its work (docs/method.md §7). Out
/// of line: it runs only where bonds broke.
#[cold]
#[inline(never)]
fn strain_before_breaks<T: Real, const D: usize>(
    sums: &KinSums<T, D>,
    k_inv_n: &Matrix<T, D>,
) -> (Matrix3<T>, T) {
    let (a1, ad) = (sums.a1 + sums.lost_a1, sums.ad + sums.lost_ad);
    let (k, _) = kinematics_from_sums(&a1, &ad, k_inv_n);
    let g3 = embed3(&k.g, T::zero());
    ((g3 + g3.transpose()) * T::lit(0.5), det(&k.f_half))
}
