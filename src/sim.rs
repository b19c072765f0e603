//! The simulation: state, the velocity–Verlet step of Fig. 3, stability checks, global sums.
//! The step and its order: docs/method.md §6; the sums: §7.

use crate::coupling::{self, Coupling};
use crate::error::Result;
use crate::exec::{self, ExecSettings};
use crate::linalg::Vector;
use crate::material::soil::SoilMaterial;
use crate::neighbour::{make_search, SearchMethod, VerletList};
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sph::eos::GasEos;
use crate::sph::rates::{rate_of, SphView, SphWork};
use crate::sph::{kernel, SphParams, SphRate};
use crate::timing::{Stopwatch, Timings};

mod checks;
mod footprint;
mod hook;
mod summary;
pub use footprint::{release_free_memory, vec_bytes, Footprint};
pub use hook::{NoHook, StepHook, Then};
pub use summary::Summary;

/// An entry of the material table.
#[derive(Clone, Debug)]
pub enum Material<T: Real> {
    /// Explosive gas (SPH) with its equation of state.
    Gas {
        /// Name in the case.
        name: String,
        /// Its equation of state.
        eos: GasEos<T>,
    },
    /// Soil (PD).
    Soil(Box<SoilMaterial<T>>),
}

impl<T: Real> Material<T> {
    /// The material's name.
    pub fn name(&self) -> &str {
        match self {
            Material::Gas { name, .. } => name,
            Material::Soil(s) => &s.name,
        }
    }
}

/// Run settings.
#[derive(Clone, Debug)]
pub struct Settings<T: Real> {
    /// Time step.
    pub dt: T,
    /// End time (s).
    pub end: f64,
    /// CFL number.
    pub cfl: f64,
    /// Adapt dt to the CFL limit instead of stopping.
    pub adapt_dt: bool,
    /// SPH parameters.
    pub sph: SphParams<T>,
    /// Variable smoothing length.
    pub variable_h: bool,
    /// Verlet skin as a fraction of the smallest initial h.
    pub skin: f64,
    /// Neighbour search structure.
    pub search: SearchMethod,
    /// Candidate search of the PD family build.
    pub family_search: crate::bonds::FamilySearch,
    /// When the PD families keep a table of their distinct bond geometries.
    pub bond_table: crate::bonds::BondTable,
    /// The peridynamic–SPH coupling (`coupling`, docs/method.md §5).
    pub coupling: Coupling,
    /// Gravity, geostatic stress and boundaries ([`crate::boundary`]; none by default).
    pub boundaries: crate::boundary::Boundaries,
    /// The programmed burn of the JWL explosives ([`crate::sph::burn`]; none by default:
    /// all burnt at t = 0).
    pub burn: crate::sph::burn::Burn,
    /// Contact between unbonded soil particles ([`crate::contact`]; off by default).
    pub contact: Option<crate::contact::Contact>,
}

/// A coupled PD–SPH simulation in D dimensions and precision T.
pub struct Simulation<T: Real, const D: usize> {
    /// Particle state.
    pub particles: Particles<T, D>,
    /// Material table (indexed by `particles.material`).
    pub materials: Vec<Material<T>>,
    /// Settings.
    pub settings: Settings<T>,
    /// Steps taken.
    pub step: u64,
    /// Current time (s).
    pub time: f64,
    /// Current time step.
    pub dt: T,
    /// Acceleration at the current time level.
    pub acc: Vec<Vector<T, D>>,
    /// dρ/dt at the current time level.
    pub drho: Vec<T>,
    /// de/dt at the current time level.
    pub de: Vec<T>,
    /// Wall-clock breakdown.
    pub timings: Timings,
    /// Gas particles that used the plain gradient at the last rate evaluation.
    pub guarded: usize,
    neighbours: VerletList<T, D>,
    x: Vec<Vector<T, D>>,
    v_pred: Vec<Vector<T, D>>,
    rho_pred: Vec<T>,
    e_pred: Vec<T>,
    /// The SPH rates of the SPH work's active range (`sph::rates::rate_of` reads them by
    /// particle index).
    rate: Vec<SphRate<T, D>>,
    /// Gathered fields, kernel factors and M⁻ᵀ of the SPH rates (reused every step).
    sph_work: SphWork<T, D>,
    reach: Vec<T>,
    query: Vec<bool>,
    member: Vec<bool>,
    gas_eos: Vec<Option<GasEos<T>>>,
    /// The soil's peridynamic state (None without soil).
    pub pd: Option<crate::pd::solver::PdState<T, D>>,
    /// Neighbour statistics summed over every rate evaluation (for ns per neighbour-step).
    pub neighbour_stats: NeighbourStats,
    /// Part of a distributed run ([`crate::dist`]): [`Simulation::step`] leaves the state
    /// checks to the collective ones of the distributed runner.
    pub(crate) distributed: bool,
    /// The execution settings put in force for each step: those in force where the
    /// simulation was built ([`ExecSettings::current`]) unless changed here.
    pub exec: ExecSettings,
    /// The boundaries' energy terms ([`crate::boundary`]).
    pub boundary: crate::boundary::BoundaryState,
    /// Symmetry planes: the mirror images after the own particles ([`crate::symmetry`]).
    pub(crate) mirror: Option<crate::symmetry::Mirror>,
    /// The own particles' count with symmetry planes (the mirror is out of `self` during a
    /// step, as its hook, so this is kept apart).
    own: Option<usize>,
    /// Contact between unbonded soil particles, when the case switches it on.
    pub contact: Option<crate::contact::ContactState<T, D>>,
}

/// Figures of a whole distributed run that a rank's part of the particles cannot compute
/// from its own particles alone; [`Simulation::new_with`] uses them in place of its own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartGlobals {
    /// Smallest initial h over all particles (sets the Verlet skin).
    pub hmin: f64,
    /// Whether the whole run has any gas particle (then every particle joins the SPH search).
    pub any_gas: bool,
}

/// Neighbour-list statistics summed over the rate evaluations of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NeighbourStats {
    /// Rate evaluations counted.
    pub evaluations: u64,
    /// Σ directed neighbour entries (each pair counts twice).
    pub entries: u64,
    /// Σ members entered in the search structure at the builds.
    pub members: u64,
    /// Largest row seen.
    pub max_row: usize,
    /// Σ directed entries inside the support (F_AB ≠ 0), the pairs the rates evaluate.
    pub inside: u64,
}

impl<T: Real, const D: usize> Simulation<T, D> {
    /// A simulation of the given particles, with the first rates computed (Initialize).
    pub fn new(
        particles: Particles<T, D>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
    ) -> Result<Self> {
        Self::new_with(particles, materials, settings, None)
    }

    /// The figures of the whole run that [`Simulation::new`] takes from its own particles.
    pub fn globals_of(particles: &Particles<T, D>, settings: &Settings<T>) -> PartGlobals {
        PartGlobals {
            hmin: particles
                .spacing
                .iter()
                .map(|h| h.to_f64())
                .fold(f64::INFINITY, f64::min)
                * settings.sph.eta.to_f64(),
            any_gas: particles.kind.contains(&Kind::Gas),
        }
    }

    /// [`Simulation::new`] of a part of a run's particles: `globals` (when given) are the
    /// whole run's figures, so that the part builds what the whole run would have built.
    pub fn new_with(
        particles: Particles<T, D>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
        globals: Option<PartGlobals>,
    ) -> Result<Self> {
        Self::new_inner(particles, materials, settings, globals, None)
    }

    /// [`Simulation::new`] of particles whose last ones are the mirror images of `mirror`
    /// (built by [`crate::symmetry::Mirror::build`]).
    pub fn new_mirrored(
        particles: Particles<T, D>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
        mirror: crate::symmetry::Mirror,
    ) -> Result<Self> {
        Self::new_inner(particles, materials, settings, None, Some(mirror))
    }

    pub(crate) fn new_inner(
        mut particles: Particles<T, D>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
        globals: Option<PartGlobals>,
        mirror: Option<crate::symmetry::Mirror>,
    ) -> Result<Self> {
        let n = particles.len();
        let gas_eos = materials
            .iter()
            .map(|m| match m {
                Material::Gas { eos, .. } => Some(*eos),
                _ => None,
            })
            .collect();
        let g = globals.unwrap_or_else(|| Self::globals_of(&particles, &settings));
        let skin = T::lit(settings.skin * g.hmin);
        let query: Vec<bool> = particles.kind.iter().map(|&k| k == Kind::Gas).collect();
        let any_gas = g.any_gas;
        let member: Vec<bool> = particles
            .kind
            .iter()
            .map(|&k| k == Kind::Gas || any_gas)
            .collect();
        let mut sw = Stopwatch::start();
        let mut linklist = 0.0;
        let inc = vec![[0.0; 2]; n];
        crate::boundary::constrain_initial(&settings.boundaries, &mut particles);
        // every particle starts at the case's α (the viscosity switch's α_max)
        particles.alpha.fill(settings.sph.alpha);
        let mut contact = None;
        let pd = if particles.kind.contains(&Kind::Soil) {
            let soils: Vec<Option<&SoilMaterial<T>>> = materials
                .iter()
                .map(|m| match m {
                    Material::Soil(s) => Some(&**s),
                    _ => None,
                })
                .collect();
            contact = settings.contact.map(|c| {
                let pt = crate::contact::contact_points(&c, &particles, &soils);
                let member = particles.kind.iter().map(|&k| k == Kind::Soil).collect();
                crate::contact::ContactState::new(c, pt, member, settings.search)
            });
            let mut pd = crate::pd::solver::PdState::new(
                &particles,
                &soils,
                settings.coupling,
                settings.family_search,
                settings.bond_table,
            );
            crate::boundary::set_geostatic(&settings.boundaries, &particles, &mut pd);
            sw.lap(&mut linklist);
            Some(pd)
        } else {
            None
        };
        let mut sim = Simulation {
            exec: ExecSettings::current(),
            neighbours: VerletList::new(make_search::<T, D>(settings.search), skin),
            dt: settings.dt,
            settings,
            materials,
            step: 0,
            time: 0.0,
            acc: vec![Vector::<T, D>::zeros(); n],
            drho: vec![T::zero(); n],
            de: vec![T::zero(); n],
            timings: Timings::default(),
            guarded: 0,
            x: vec![Vector::<T, D>::zeros(); n],
            v_pred: particles.v.clone(),
            rho_pred: particles.rho.clone(),
            e_pred: particles.e.clone(),
            rate: Vec::new(),
            sph_work: SphWork::default(),
            reach: vec![T::zero(); n],
            query,
            member,
            gas_eos,
            particles,
            pd,
            neighbour_stats: NeighbourStats::default(),
            distributed: false,
            boundary: crate::boundary::BoundaryState {
                inc,
                weights: mirror
                    .as_ref()
                    .map(|m| (m.n_real, std::sync::Arc::clone(&m.weight))),
                ..Default::default()
            },
            own: mirror.as_ref().map(|m| m.n_real),
            mirror,
            contact,
        };
        if let (Some(m), Some(pd)) = (sim.mirror.as_ref(), sim.pd.as_mut()) {
            pd.sum_weights = Some(std::sync::Arc::clone(&m.weight));
            pd.centroid0 = m.centroid(&sim.particles);
        }
        sim.update_state_fields(false, sim.time);
        sim.compute_rates();
        sim.timings = Timings::default();
        sim.neighbour_stats = NeighbourStats::default();
        sim.timings.linklist = linklist;
        sw.lap(&mut sim.timings.initialize);
        Ok(sim)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Number of the model's own particles: the first `n_real` of [`Simulation::particles`].
    /// Whole-model sums, outputs, gauges and boundary bookkeeping count these only; any
    /// particles after them are images that the step refreshes from their sources.
    pub fn n_real(&self) -> usize {
        self.own.unwrap_or(self.particles.len())
    }

    /// The symmetry planes' mirror images, when the run has symmetry planes.
    pub fn mirror(&self) -> Option<&crate::symmetry::Mirror> {
        self.mirror.as_ref()
    }

    /// Runs `f` with a distributed run's ghost exchange `ghosts` as the step hook, followed
    /// at each point by this simulation's own (the mirror images' refresh, from sources the
    /// exchange has just brought up to date).
    pub(crate) fn with_ghost_hook<R>(
        &mut self,
        ghosts: &mut dyn StepHook<T, D>,
        f: impl FnOnce(&mut Self, &mut dyn StepHook<T, D>) -> R,
    ) -> R {
        match self.mirror.take() {
            Some(mut m) => {
                let r = f(self, &mut Then(ghosts, &mut m));
                self.mirror = Some(m);
                r
            }
            None => f(self, ghosts),
        }
    }

    /// Runs `f` with the step hook of this simulation: the mirror images' refresh with
    /// symmetry planes, else [`NoHook`].
    fn with_own_hook<R>(&mut self, f: impl FnOnce(&mut Self, &mut dyn StepHook<T, D>) -> R) -> R {
        match self.mirror.take() {
            Some(mut m) => {
                let r = f(self, &mut m);
                self.mirror = Some(m);
                r
            }
            None => f(self, &mut NoHook),
        }
    }

    /// `true` with no particles.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// The SPH neighbour list in use.
    pub fn neighbour_list(&self) -> &crate::neighbour::NeighbourList {
        &self.neighbours.list
    }

    /// Number of neighbour-list builds so far.
    pub fn neighbour_builds(&self) -> usize {
        self.neighbours.builds
    }

    /// Recomputes p, c and h from ρ and e (or from the predicted ρ*, e* when `predicted`) at
    /// time `t`: a JWL explosive under a programmed burn carries F p_JWL (its burn fraction F
    /// at `t`, [`crate::sph::burn`]); its c is the products' c(ρ, e).
    fn update_state_fields(&mut self, predicted: bool, t: f64) {
        let p = &mut self.particles;
        let rho: &[T] = if predicted { &self.rho_pred } else { &p.rho };
        let e: &[T] = if predicted { &self.e_pred } else { &p.e };
        let eta = self.settings.sph.eta;
        let variable_h = self.settings.variable_h;
        let inv_d = T::one() / T::count(D);
        let eos = &self.gas_eos;
        let burn = &self.settings.burn;
        let (kind, mat, mass, spacing) = (&p.kind, &p.material, &p.mass, &p.spacing);
        let x0 = &p.x0;
        exec::for_each_mut2(&mut p.p, &mut p.c, |i, pi, ci| {
            if kind[i] == Kind::Gas {
                let g = eos[mat[i] as usize].expect("gas material");
                *pi = g.pressure(rho[i], e[i]);
                *ci = g.sound_speed(rho[i], e[i], *pi);
                if let (true, Some(d)) = (burn.is_on(), g.detonation_velocity()) {
                    let d = d.to_f64();
                    let h0 = (eta * spacing[i]).to_f64();
                    let f = burn.fraction(t, burn.lighting_time(&x0[i], d), d, h0);
                    if f < 1.0 {
                        *pi *= T::lit(f);
                    }
                }
            }
        });
        exec::for_each_mut(&mut p.h, |i, hi| {
            if kind[i] == Kind::Gas {
                *hi = if variable_h {
                    eta * (mass[i] / rho[i]).powf(inv_d)
                } else {
                    eta * spacing[i]
                };
            }
        });
    }

    /// The rates at the new time level (Fig. 3): SPH link list, SPH rates, PD acceleration.
    fn compute_rates(&mut self) {
        self.with_own_hook(|s, h| s.compute_rates_with(h))
    }

    /// [`Simulation::compute_rates`] with the ghost hooks of a distributed run.
    pub(crate) fn compute_rates_with(&mut self, hook: &mut dyn StepHook<T, D>) {
        let mut sw = Stopwatch::start();
        let p = &self.particles;
        let (x0, u) = (&p.x0, &p.u);
        exec::for_each_mut(&mut self.x, |i, xi| *xi = x0[i] + u[i]);
        sw.lap(&mut self.timings.solve_others);
        if let Some(pd) = self.pd.as_mut() {
            pd.update_kinematics(&self.particles, self.dt);
            coupling::soil_seen_as_sph(pd, &mut self.particles, self.settings.sph.eta);
            hook.after_kinematics(&mut self.particles, &mut pd.point);
            pd.update_forces(&self.particles);
            // the soil's SPH view at the new level (its ρ is ρ⁰/J, Eq. 23)
            let p = &self.particles;
            coupling::soil_density_into(&p.kind, &p.rho, &mut self.rho_pred);
            sw.lap(&mut self.timings.pd_acceleration);
        }
        let two = T::lit(kernel::SUPPORT);
        let h = &self.particles.h;
        exec::for_each_mut(&mut self.reach, |i, r| *r = two * h[i]);
        self.neighbours
            .update(&self.x, &self.reach, &self.query, &self.member);
        sw.lap(&mut self.timings.sph_link);
        {
            let l = &self.neighbours.list;
            let st = &mut self.neighbour_stats;
            st.evaluations += 1;
            st.entries += l.len() as u64;
            st.members += self.neighbours.active_members as u64;
            let max_row = (0..l.rows())
                .map(|i| l.offsets[i + 1] - l.offsets[i])
                .max()
                .unwrap_or(0);
            st.max_row = st.max_row.max(max_row);
        }
        let p = &self.particles;
        let view = SphView {
            x: &self.x,
            v: &self.v_pred,
            mass: &p.mass,
            rho: &self.rho_pred,
            p: &p.p,
            c: &p.c,
            h: &p.h,
            kind: &p.kind,
            e: &self.e_pred,
            alpha: &p.alpha,
        };
        self.guarded = self
            .sph_work
            .prepare(&view, &self.neighbours.list, &self.settings.sph);
        self.neighbour_stats.inside += self.sph_work.inside_entries() as u64;
        hook.after_prepare(&mut self.sph_work.correction());
        self.sph_work.rates(
            &self.neighbours.list,
            &self.settings.sph,
            self.settings.coupling,
            &mut self.rate,
        );
        let (rate, lo) = (&self.rate, self.sph_work.range().0);
        coupling::merge_accelerations(
            self.settings.coupling,
            &self.particles.kind,
            self.pd.as_ref().map(|pd| &pd.acc[..]),
            |i| rate_of(rate, lo, i).acc,
            &mut self.acc,
        );
        if let (Some(c), Some(pd)) = (self.contact.as_mut(), self.pd.as_ref()) {
            c.update(&self.x, &self.particles, &pd.families);
            let ca = &c.acc;
            exec::for_each_mut(&mut self.acc, |i, a| *a += ca[i]);
        }
        self.settings.boundaries.add_gravity(&mut self.acc);
        exec::for_each_mut2(&mut self.drho, &mut self.de, |i, dr, de| {
            let r = rate_of(rate, lo, i);
            *dr = r.drho;
            *de = r.de;
        });
        hook.after_rates(&mut self.acc);
        sw.lap(&mut self.timings.sph_rates);
    }

    /// One velocity–Verlet step (Fig. 3): half kick, drift, new rates at the predicted
    /// state, half kick. ρ and e of the gas are kicked like v.
    pub fn step(&mut self) -> Result<()> {
        self.with_own_hook(|s, h| s.step_with(h))
    }

    /// [`Simulation::step`] with the ghost hooks of a distributed run.
    pub(crate) fn step_with(&mut self, hook: &mut dyn StepHook<T, D>) -> Result<()> {
        let exec = self.exec;
        exec.install(|| self.step_in_force(hook))
    }

    /// [`Simulation::step_with`] under the execution settings in force.
    fn step_in_force(&mut self, hook: &mut dyn StepHook<T, D>) -> Result<()> {
        let mut sw = Stopwatch::start();
        let dt = self.dt;
        let half = T::lit(0.5) * dt;
        if let Some(pd) = self.pd.as_mut() {
            pd.begin_step(&self.particles.u);
        }
        let bounds = &self.settings.boundaries;
        self.boundary
            .begin_step(bounds, &mut self.particles, half.to_f64());
        {
            let p = &mut self.particles;
            let acc = &self.acc;
            exec::for_each_mut2(&mut p.v, &mut self.v_pred, |i, v, vp| {
                *v += acc[i] * half;
                *vp = *v + acc[i] * half;
            });
            self.boundary.after_first_kick(bounds, p, &mut self.v_pred);
            let v = &p.v;
            exec::for_each_mut(&mut p.u, |i, u| *u += v[i] * dt);
            let (drho, de) = (&self.drho, &self.de);
            exec::for_each_mut2(&mut p.rho, &mut self.rho_pred, |i, r, rp| {
                *r += drho[i] * half;
                *rp = *r + drho[i] * half;
            });
            exec::for_each_mut2(&mut p.e, &mut self.e_pred, |i, e, ep| {
                *e += de[i] * half;
                *ep = *e + de[i] * half;
            });
        }
        hook.after_drift(
            &mut self.particles,
            &mut self.v_pred,
            &mut self.rho_pred,
            &mut self.e_pred,
        );
        // catch a bad state before the rates spread it to the neighbours (a distributed run
        // checks collectively after the step instead: one rank alone must not stop)
        if !self.distributed {
            self.check_fields(self.step + 1, self.time + dt.to_f64())?;
        }
        self.update_state_fields(true, self.time + dt.to_f64());
        sw.lap(&mut self.timings.solve_others);
        self.compute_rates_with(hook);
        let mut sw = Stopwatch::start();
        {
            let p = &mut self.particles;
            let acc = &self.acc;
            exec::for_each_mut(&mut p.v, |i, v| *v += acc[i] * half);
            let bounds = &self.settings.boundaries;
            self.boundary.end_step(bounds, p, half.to_f64());
            let drho = &self.drho;
            exec::for_each_mut(&mut p.rho, |i, r| *r += drho[i] * half);
            let de = &self.de;
            exec::for_each_mut(&mut p.e, |i, e| *e += de[i] * half);
        }
        let every = self.settings.sph.shepard_steps;
        if every > 0 && (self.step + 1) % every == 0 {
            // the images' kicked ρ came from their own, discarded rates: their sources' first
            hook.refresh_density(&mut self.particles.rho);
            self.shepard_filter();
            hook.refresh_density(&mut self.particles.rho);
        }
        self.update_state_fields(false, self.time + dt.to_f64());
        self.update_viscosity_switch();
        self.step += 1;
        self.time += dt.to_f64();
        let r = if self.distributed {
            Ok(())
        } else {
            self.check_state()
        };
        sw.lap(&mut self.timings.solve_others);
        r
    }

    /// The periodic Shepard filter of the gas density (docs/method.md §4.4b): each own gas
    /// particle's ρ replaced by its Shepard summation over the neighbour list of the rates
    /// just evaluated (positions x_{n+1}, the h they were built with); e, m and v are kept,
    /// so the energy and momentum sums are unchanged. The step's hook gives the mirror
    /// images their sources' ρ before and after it. `rho_pred`, rewritten at the next drift,
    /// holds the result.
    fn shepard_filter(&mut self) {
        let n_real = self.n_real();
        let p = &self.particles;
        crate::sph::summation::shepard_filter_into(
            &self.x,
            &p.mass,
            &p.rho,
            &p.h,
            &p.kind,
            |a| a < n_real,
            &self.neighbours.list,
            &mut self.rho_pred,
        );
        let out = &self.rho_pred;
        exec::for_each_mut(&mut self.particles.rho, |i, r| *r = out[i]);
    }

    /// The viscosity switch's step of each gas particle's α (docs/method.md §4.7b), with
    /// ∇·v = −ρ̇/ρ of the rates at the new level (the continuity sum is −ρ ∇̃·v) and the new
    /// level's h and c. Nothing without a switch.
    fn update_viscosity_switch(&mut self) {
        let Some(sw) = self.settings.sph.switch else {
            return;
        };
        let dt = self.dt;
        let p = &mut self.particles;
        let (kind, rho, h, c) = (&p.kind, &p.rho, &p.h, &p.c);
        let drho = &self.drho;
        exec::for_each_mut(&mut p.alpha, |i, a| {
            if kind[i] == Kind::Gas {
                *a = sw.step(*a, -drho[i] / rho[i], h[i], c[i], dt);
            }
        });
    }

    /// Runs steps until `end` (within half a step), calling `each` after every step.
    pub fn run_until(&mut self, end: f64, mut each: impl FnMut(&Self) -> Result<()>) -> Result<()> {
        while self.time + 0.5 * self.dt.to_f64() < end {
            self.step()?;
            each(self)?;
        }
        Ok(())
    }
}
