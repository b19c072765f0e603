//! One rank's part of a distributed run: its owned particles, the ghosts it needs, and the
//! exchanges that keep the ghosts equal to their owners' particles.
//!
//! A rank runs the unchanged single-process step on its owned particles and ghosts. Owned
//! particles come out exactly as in a single-process run (rows are sorted by index and local
//! indices keep the global order); a ghost whose neighbourhood is cut off comes out wrong,
//! and its owner's value replaces it before an owned particle reads it. Two schemes:
//!
//! - **Thin layers** (default): one neighbour reach R = 2h + skin (current positions, around
//!   the owned SPH-active particles) and one horizon δ (reference positions, around the owned
//!   family members); three exchanges inside the step ([`crate::sim::StepHook`]): u, v, ρ, e
//!   and their predictions after the drift; P K⁻¹, F and the soil's SPH view after the PD
//!   kinematics; M⁻ᵀ after the SPH correction matrices.
//! - **Deep layers**: two reaches and two horizons, plus the families of the soil within the
//!   first layer, so that every value an owned particle reads is computed on the rank; one
//!   exchange after the step (u, v, ρ, e, p, c, h and the next half kick's rates). History a
//!   ghost keeps (stress, broken bonds) is right wherever an owned particle reads it: a bond's
//!   failure depends only on its two ends' positions, exact after each exchange.
//!
//! The layers are cut with a margin (R/2 by default) so that the same ghosts serve many steps;
//! when the largest displacement since the last cut could have carried a dependency outside
//! them (R_now (thin) or 2 R_now (deep) + 2 max|x − x_cut| > width), the particles are
//! redistributed: each moves to the rank whose RCB region now holds it (migration), the RCB is
//! rebuilt when the most loaded rank carries more than `rebalance` × the mean work, and the
//! layers are cut again.

use super::comm::Comm;
use super::decomp::{Plan, Rcb};
use crate::error::{Error, Result};
use crate::linalg::{pad3, Matrix, Vector};
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sim::{Material, PartGlobals, Settings, Simulation, Summary};

/// Settings of the decomposition.
#[derive(Clone, Copy, Debug)]
pub struct DistOptions {
    /// Extra ghost width beyond the two interaction radii, as a multiple of R = 2h + skin
    /// (default 0.5).
    pub margin: f64,
    /// Rebuild the RCB when the most loaded rank's work exceeds this multiple of the mean.
    pub rebalance: f64,
    /// Thin ghost layers (one interaction radius, three exchanges inside each step; the
    /// default) instead of the deep ones (two radii, one exchange after the step).
    pub thin: bool,
}

impl Default for DistOptions {
    fn default() -> Self {
        DistOptions {
            margin: 0.5,
            rebalance: 1.2,
            thin: true,
        }
    }
}

/// Counters of the decomposition over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DistStats {
    /// Redistributions after the initial one.
    pub redistributions: u64,
    /// Of them, the ones that rebuilt the RCB.
    pub rebalances: u64,
    /// Particles that changed owner (summed over redistributions; this rank's arrivals).
    pub migrated: u64,
    /// Ghost states received per step (this rank, current decomposition).
    pub ghosts: u64,
    /// Ghost states sent per step (this rank, current decomposition).
    pub sent: u64,
    /// Bytes received by the per-step exchanges so far.
    pub exchange_bytes: u64,
    /// Seconds in the per-step exchanges.
    pub exchange_seconds: f64,
    /// Seconds in the redistributions.
    pub redistribute_seconds: f64,
}

/// One rank's part of a distributed simulation.
pub struct DistSim<'c, T: Real, const D: usize> {
    comm: &'c dyn Comm,
    /// The rank's particles: owned and ghosts, in increasing global index.
    pub sim: Simulation<T, D>,
    /// Global index (the single-process storage index) of each local particle.
    pub gidx: Vec<u32>,
    /// Whether this rank owns each local particle.
    pub owned: Vec<bool>,
    /// Particles in the whole run.
    pub n_global: usize,
    opts: DistOptions,
    materials: Vec<Material<T>>,
    settings: Settings<T>,
    globals: PartGlobals,
    centroid0: [f64; 3],
    delta: f64,
    rcb: Rcb,
    width: f64,
    send: Vec<Vec<u32>>,
    recv: Vec<Vec<u32>>,
    x_cut: Vec<[f64; 3]>,
    work: f64,
    viscous: f64,
    broken: u64,
    /// Counters.
    pub stats: DistStats,
}

/// One rank's share of a run's state at one step, kept by [`DistSim::snapshot`]: its owned
/// particles' records, (step, time, dt) and the global (plastic work, viscous work, broken
/// bonds).
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    records: Vec<u8>,
    clock: (u64, f64, f64),
    accumulators: (f64, f64, u64),
}

/// What every rank knows of every particle when it cuts the layers.
struct Global {
    gas: Vec<bool>,
    x: Vec<[f64; 3]>,
    x0: Vec<[f64; 3]>,
    family_member: Vec<bool>,
    weight: Vec<f64>,
}

fn plan<const D: usize>(g: &Global, rcb: &Rcb, width: f64, delta: f64, thin: bool) -> Plan {
    super::decomp::plan(
        &g.x,
        &g.x0,
        &g.family_member,
        &g.gas,
        rcb,
        D,
        width,
        delta,
        thin,
    )
}

/// The current-position ghost width for the reach `reach`: one radius (thin) or two, plus
/// the margin.
fn width_of(opts: &DistOptions, reach: f64) -> f64 {
    (if opts.thin { 1.0 } else { 2.0 } + opts.margin) * reach
}

/// The largest PD horizon of the particles (0 without families).
fn horizon_max<T: Real, const D: usize>(
    p: &Particles<T, D>,
    materials: &[Material<T>],
    paper: bool,
) -> f64 {
    let first = materials.iter().find_map(|m| match m {
        Material::Soil(s) => Some(s.horizon_factor),
        _ => None,
    });
    let Some(first) = first else { return 0.0 };
    (0..p.len())
        .map(|i| match &materials[p.material[i] as usize] {
            Material::Soil(s) => s.horizon_factor * p.spacing[i].to_f64(),
            Material::Gas { .. } if paper => first * p.spacing[i].to_f64(),
            _ => 0.0,
        })
        .fold(0.0, f64::max)
}

fn global_of<T: Real, const D: usize>(p: &Particles<T, D>, paper: bool) -> Global {
    Global {
        gas: p.kind.iter().map(|&k| k == Kind::Gas).collect(),
        x: (0..p.len()).map(|i| pad3(&p.x(i))).collect(),
        x0: p.x0.iter().map(pad3).collect(),
        family_member: p.kind.iter().map(|&k| k == Kind::Soil || paper).collect(),
        weight: vec![1.0; p.len()],
    }
}

fn read_records<const D: usize>(bufs: &[Vec<u8>]) -> Vec<Record> {
    let mut recs = Vec::new();
    for b in bufs {
        let mut at = 0;
        while at < b.len() {
            recs.push(Record::read::<D>(b, &mut at));
        }
    }
    recs
}

fn subset<T: Real, const D: usize>(p: &Particles<T, D>, rows: &[u32]) -> Particles<T, D> {
    let mut keep = vec![false; p.len()];
    for &i in rows {
        keep[i as usize] = true;
    }
    let mut q = p.clone();
    q.retain(&keep);
    q
}

impl<'c, T: Real, const D: usize> DistSim<'c, T, D> {
    /// Sets up this rank's part of the run of `full` (every rank passes the same particles,
    /// in single-process storage order, e.g. from [`Simulation::case_parts`]).
    pub fn new(
        comm: &'c dyn Comm,
        full: Particles<T, D>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
        opts: DistOptions,
    ) -> Result<Self> {
        let globals = Simulation::<T, D>::globals_of(&full, &settings);
        let n = full.len();
        // the soil's initial centroid, summed as the single-process build sums it
        let (mut c, mut m) = ([0.0; 3], 0.0);
        for i in 0..n {
            if full.kind[i] == Kind::Soil {
                let x = pad3(&full.x0[i]);
                let w = full.mass[i].to_f64();
                for k in 0..3 {
                    c[k] += w * x[k];
                }
                m += w;
            }
        }
        if m > 0.0 {
            c = c.map(|x| x / m);
        }
        let paper = settings.coupling.gas_in_families();
        let delta = horizon_max(&full, &materials, paper);
        let g = global_of(&full, paper);
        let rcb = Rcb::build(&g.x, &g.weight, D, comm.size());
        let reach = reach_of(full.h.iter().copied(), globals.hmin * settings.skin);
        let width = width_of(&opts, reach);
        let pl = plan::<D>(&g, &rcb, width, delta, opts.thin);
        let me = comm.rank();
        let local = subset(&full, &pl.local[me]);
        let mut sim =
            Simulation::new_with(local, materials.clone(), settings.clone(), Some(globals))?;
        sim.distributed = true;
        if let Some(pd) = sim.pd.as_mut() {
            pd.centroid0 = c;
        }
        let mut d = DistSim::assemble(
            comm,
            sim,
            &pl,
            (n, opts, materials, settings, globals, c, delta, rcb, width),
            (0.0, 0.0, 0),
        );
        if d.opts.thin {
            // the first rates again, with the ghosts' P K⁻¹ and M⁻ᵀ from their owners (the
            // state is the initial one everywhere, so the second evaluation only replaces the
            // rates; its PD work is zero, Δu being zero)
            d.with_exchanger(|sim, ex| sim.compute_rates_with(ex));
        } else {
            d.exchange();
        }
        d.accumulate();
        // the initial CFL check, over all ranks
        let (worst, _) = d.sim.cfl_rate_of(Some(&d.owned));
        let mut w = [worst];
        d.comm.allreduce_max(&mut w);
        let limit = if w[0] <= 0.0 {
            f64::INFINITY
        } else {
            d.settings.cfl / w[0]
        };
        if d.sim.dt.to_f64() > limit {
            if d.settings.adapt_dt {
                d.sim.dt = T::lit(limit);
            } else {
                return Err(Error::Unstable(format!(
                    "time.dt = {:e} s exceeds the CFL limit {limit:.3e} s of the initial state; reduce it or set time.adapt_dt = true",
                    d.sim.dt.to_f64()
                )));
            }
        }
        Ok(d)
    }

    /// A rank's part from its simulation `sim` of the local set of `pl`, the run's fixed
    /// parts (particle count, options, materials, settings, globals, centroid, horizon, RCB,
    /// width) and the global (work, viscous, broken) sums so far.
    #[allow(clippy::type_complexity)]
    fn assemble(
        comm: &'c dyn Comm,
        sim: Simulation<T, D>,
        pl: &Plan,
        fixed: (
            usize,
            DistOptions,
            Vec<Material<T>>,
            Settings<T>,
            PartGlobals,
            [f64; 3],
            f64,
            Rcb,
            f64,
        ),
        sums: (f64, f64, u64),
    ) -> Self {
        let (n_global, opts, materials, settings, globals, centroid0, delta, rcb, width) = fixed;
        let mut d = DistSim {
            comm,
            sim,
            gidx: Vec::new(),
            owned: Vec::new(),
            n_global,
            opts,
            materials,
            settings,
            globals,
            centroid0,
            delta,
            rcb,
            width,
            send: Vec::new(),
            recv: Vec::new(),
            x_cut: Vec::new(),
            work: sums.0,
            viscous: sums.1,
            broken: sums.2,
            stats: DistStats::default(),
        };
        d.set_lists(pl);
        d
    }

    /// Takes `sim` (of this rank's local set of `pl`) as the rank's part.
    fn install(&mut self, sim: Simulation<T, D>, pl: &Plan) {
        self.sim = sim;
        self.set_lists(pl);
    }

    /// The global indices, owned flags, exchange lists and positions of the cut of this
    /// rank's local set of `pl` (which the simulation holds).
    fn set_lists(&mut self, pl: &Plan) {
        let me = self.comm.rank();
        self.gidx = pl.local[me].clone();
        self.owned = self
            .gidx
            .iter()
            .map(|&i| pl.owner[i as usize] as usize == me)
            .collect();
        (self.send, self.recv) = lists(pl, me, &self.gidx);
        self.x_cut = (0..self.gidx.len())
            .map(|i| pad3(&self.sim.particles.x(i)))
            .collect();
        self.stats.ghosts = self.recv.iter().map(|r| r.len() as u64).sum();
        self.stats.sent = self.send.iter().map(|r| r.len() as u64).sum();
    }

    /// Runs `f` on the simulation with the thin layers' exchanger.
    fn with_exchanger<R>(
        &mut self,
        f: impl FnOnce(&mut Simulation<T, D>, &mut Exchanger<'_>) -> R,
    ) -> R {
        let mut ex = Exchanger {
            comm: self.comm,
            send: &self.send,
            recv: &self.recv,
            stats: &mut self.stats,
        };
        f(&mut self.sim, &mut ex)
    }

    /// The communicator.
    pub fn comm(&self) -> &dyn Comm {
        self.comm
    }

    /// Number of owned particles.
    pub fn n_owned(&self) -> usize {
        self.owned.iter().filter(|&&o| o).count()
    }

    /// Overwrites every ghost's state with its owner's (the per-step exchange).
    pub fn exchange(&mut self) {
        let t = std::time::Instant::now();
        let per = 3 * D + 7;
        let (p, acc, drho, de) = (
            &self.sim.particles,
            &self.sim.acc,
            &self.sim.drho,
            &self.sim.de,
        );
        let bufs = pack(&self.send, per, |i, b| {
            for k in 0..D {
                b.extend([p.u[i][k], p.v[i][k], acc[i][k]].map(|x| x.to_f64()));
            }
            b.extend(
                [p.rho[i], p.e[i], p.p[i], p.c[i], p.h[i], drho[i], de[i]].map(|x| x.to_f64()),
            );
        });
        let got = self.comm.alltoallv(bufs);
        let sim = &mut self.sim;
        let p = &mut sim.particles;
        self.stats.exchange_bytes += unpack(&got, &self.recv, per, |i, it| {
            for k in 0..D {
                p.u[i][k] = next(it);
                p.v[i][k] = next(it);
                sim.acc[i][k] = next(it);
            }
            p.rho[i] = next(it);
            p.e[i] = next(it);
            p.p[i] = next(it);
            p.c[i] = next(it);
            p.h[i] = next(it);
            sim.drho[i] = next(it);
            sim.de[i] = next(it);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }

    /// Adds this step's PD work, viscous dissipation and newly broken bonds of all ranks.
    fn accumulate(&mut self) {
        let Some(pd) = self.sim.pd.as_ref() else {
            return;
        };
        let mut s = [0.0; 3];
        for i in 0..self.owned.len() {
            if self.owned[i] {
                s[0] += pd.point[i].work;
                s[1] += pd.point[i].viscous;
                s[2] += pd.point[i].newly as f64;
            }
        }
        self.comm.allreduce_sum(&mut s);
        self.work += s[0];
        self.viscous += s[1];
        self.broken += s[2] as u64;
    }

    /// One step of the whole run: the local step, the ghost exchange, the collective checks
    /// (fields, CFL) and, when the layers no longer cover the dependencies, a redistribution.
    pub fn step(&mut self) -> Result<()> {
        if self.opts.thin {
            self.with_exchanger(|sim, ex| sim.step_with(ex))?;
        } else {
            self.sim.step()?;
            self.exchange();
        }
        self.accumulate();
        self.check()?;
        // do the layers still hold every dependency of the owned particles?
        let mut d_max: f64 = 0.0;
        for i in 0..self.owned.len() {
            if self.owned[i] {
                let x = pad3(&self.sim.particles.x(i));
                let c = &self.x_cut[i];
                let d2 = (0..3).map(|k| (x[k] - c[k]).powi(2)).sum::<f64>();
                d_max = d_max.max(d2.sqrt());
            }
        }
        let h = &self.sim.particles.h;
        let h_owned = (0..self.owned.len())
            .filter(|&i| self.owned[i])
            .map(|i| h[i]);
        let mut m = [
            d_max,
            reach_of(h_owned, self.globals.hmin * self.settings.skin),
        ];
        self.comm.allreduce_max(&mut m);
        // a dependency chain spans one (thin) or two (deep) reaches of the current positions;
        // each end may have moved by the largest displacement
        let chain = if self.opts.thin { 1.0 } else { 2.0 } * m[1];
        if chain + 2.0 * m[0] > self.width {
            self.redistribute()?;
        }
        Ok(())
    }

    /// Runs until `end` (within half a step) or `max_steps`, calling `each` after each step.
    pub fn run_until(
        &mut self,
        end: f64,
        max_steps: u64,
        mut each: impl FnMut(&mut Self) -> Result<()>,
    ) -> Result<()> {
        while self.sim.time + 0.5 * self.sim.dt.to_f64() < end && self.sim.step < max_steps {
            self.step()?;
            each(self)?;
        }
        Ok(())
    }

    /// The first non-empty message of all ranks (by rank), with its rank, on every rank.
    fn first_message(&self, mine: String) -> Option<String> {
        super::comm::first_message(self.comm, mine).map(|(r, m)| format!("{m} (rank {r})"))
    }

    fn check(&mut self) -> Result<()> {
        let sim = &self.sim;
        let mine = match sim.check_fields_of(sim.step, sim.time, Some(&self.owned)) {
            Err(Error::Unstable(m)) => m,
            Err(e) => e.to_string(),
            Ok(()) => String::new(),
        };
        if let Some(m) = self.first_message(mine) {
            return Err(Error::Unstable(m));
        }
        let (worst, i) = self.sim.cfl_rate_of(Some(&self.owned));
        let mut w = [worst];
        self.comm.allreduce_max(&mut w);
        let limit = if w[0] <= 0.0 {
            f64::INFINITY
        } else {
            self.settings.cfl / w[0]
        };
        if self.settings.adapt_dt {
            return self.sim.apply_cfl(limit, i);
        }
        let mine = if self.sim.dt.to_f64() > limit && worst == w[0] {
            self.sim.cfl_message(limit, i)
        } else {
            String::new()
        };
        match self.first_message(mine) {
            Some(m) => Err(Error::Unstable(m)),
            None => Ok(()),
        }
    }

    /// The global sums of the whole run (every rank gets the same).
    pub fn summary(&self) -> Summary {
        let p = &self.sim.particles;
        let mut s = [0.0; 8];
        let mut mx = [0.0f64, 0.0];
        let pd = self.sim.pd.as_ref();
        for i in 0..p.len() {
            if !self.owned[i] {
                continue;
            }
            let m = p.mass[i].to_f64();
            let v = pad3(&p.v[i]);
            let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            s[0] += 0.5 * m * v2;
            if p.kind[i] == Kind::Gas {
                s[1] += m * p.e[i].to_f64();
            }
            for k in 0..3 {
                s[2 + k] += m * v[k];
            }
            s[5] += m * v2.sqrt();
            mx[0] = mx[0].max(p.v[i].norm().to_f64());
            if let Some(pd) = pd {
                if pd.member[i] {
                    s[6] +=
                        (p.volume0[i] * pd.point[i].j).to_f64() * pd.state[i].plastic_work.to_f64();
                }
                if pd.shape.free[i] {
                    s[7] += 1.0;
                }
                if p.kind[i] == Kind::Soil {
                    let x = pad3(&p.x(i));
                    let c = self.centroid0;
                    let d = ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2))
                        .sqrt();
                    mx[1] = mx[1].max(d);
                }
            }
        }
        self.comm.allreduce_sum(&mut s);
        self.comm.allreduce_max(&mut mx);
        let plastic = s[6];
        Summary {
            step: self.sim.step,
            time: self.sim.time,
            kinetic: s[0],
            internal: s[1],
            momentum: [s[2], s[3], s[4]],
            momentum_scale: s[5],
            max_speed: mx[0],
            stored: if pd.is_some() {
                self.work - plastic
            } else {
                0.0
            },
            dissipated: if pd.is_some() {
                plastic + self.viscous
            } else {
                0.0
            },
            broken_bonds: self.broken,
            free_particles: s[7] as u64,
            soil_extent: if pd.is_some() { mx[1] } else { 0.0 },
        }
    }

    /// Moves particles to the ranks whose regions now hold them (rebuilding the RCB when the
    /// work is out of balance) and cuts the ghost layers again.
    pub fn redistribute(&mut self) -> Result<()> {
        let t = std::time::Instant::now();
        let me = self.comm.rank();
        let ranks = self.comm.size();
        // every rank learns every particle's position, reference position and work
        let p = &self.sim.particles;
        let paper = self.settings.coupling.gas_in_families();
        let pd = self.sim.pd.as_ref();
        let mut mine = Vec::new();
        for i in 0..p.len() {
            if !self.owned[i] {
                continue;
            }
            let work = 1.0
                + pd.map_or(0, |pd| pd.families.offsets[i + 1] - pd.families.offsets[i]) as f64
                + self.sim.neighbour_list().row(i).len() as f64;
            let rec = [self.gidx[i] as f64, work]
                .into_iter()
                .chain(pad3(&p.x(i)))
                .chain(pad3(&p.x0[i]))
                .chain([((p.kind[i] == Kind::Soil || paper) as u8
                    + 2 * (p.kind[i] == Kind::Gas) as u8) as f64]);
            mine.extend(rec);
        }
        let all = self.comm.allgather(super::comm::f64s_to_bytes(&mine));
        let n = self.n_global;
        let mut g = Global {
            gas: vec![false; n],
            x: vec![[0.0; 3]; n],
            x0: vec![[0.0; 3]; n],
            family_member: vec![false; n],
            weight: vec![0.0; n],
        };
        let mut rank_work = vec![0.0; ranks];
        for (r, b) in all.iter().enumerate() {
            let v: Vec<f64> = super::comm::bytes_to_f64s(b).collect();
            for c in v.chunks_exact(9) {
                let k = c[0] as usize;
                g.weight[k] = c[1];
                g.x[k] = [c[2], c[3], c[4]];
                g.x0[k] = [c[5], c[6], c[7]];
                g.family_member[k] = (c[8] as u8) & 1 != 0;
                g.gas[k] = (c[8] as u8) & 2 != 0;
                rank_work[r] += c[1];
            }
        }
        let mean = rank_work.iter().sum::<f64>() / ranks as f64;
        let most = rank_work.iter().copied().fold(0.0, f64::max);
        if most > self.opts.rebalance * mean {
            self.rcb = Rcb::build(&g.x, &g.weight, D, ranks);
            self.stats.rebalances += 1;
        }
        let reach = {
            let h_owned: Vec<T> = (0..self.owned.len())
                .filter(|&i| self.owned[i])
                .map(|i| self.sim.particles.h[i])
                .collect();
            let mut r = [reach_of(
                h_owned.iter().copied(),
                self.globals.hmin * self.settings.skin,
            )];
            self.comm.allreduce_max(&mut r);
            r[0]
        };
        self.width = width_of(&self.opts, reach);
        log::debug!(
            "redistribute: positions gathered at {:.3} s",
            t.elapsed().as_secs_f64()
        );
        let pl = plan::<D>(&g, &self.rcb, self.width, self.delta, self.opts.thin);
        // the owners send each particle's whole state to every rank that will hold it
        let mut send = vec![Vec::new(); ranks];
        for (r, rows) in pl.local.iter().enumerate() {
            let mut k = 0;
            for &gi in rows {
                // local rows are sorted by global index: walk them alongside
                while k < self.gidx.len() && self.gidx[k] < gi {
                    k += 1;
                }
                if k < self.gidx.len() && self.gidx[k] == gi && self.owned[k] {
                    write_record(&self.sim, &self.gidx, k, &mut send[r]);
                }
            }
        }
        log::debug!(
            "redistribute: records written at {:.3} s",
            t.elapsed().as_secs_f64()
        );
        let got = self.comm.alltoallv(send);
        let mut recs = read_records::<D>(&got);
        recs.sort_by_key(|r| r.gidx);
        let rows = &pl.local[me];
        if recs.len() != rows.len() || recs.iter().zip(rows).any(|(r, &g)| r.gidx != g) {
            return Err(Error::Output(format!(
                "rank {me}: redistribution received {} particle states for {} local particles",
                recs.len(),
                rows.len()
            )));
        }
        let arrived = recs
            .iter()
            .filter(|r| {
                pl.owner[r.gidx as usize] as usize == me
                    && self
                        .gidx
                        .binary_search(&r.gidx)
                        .map_or(true, |k| !self.owned[k])
            })
            .count();
        self.stats.migrated += arrived as u64;
        log::debug!(
            "redistribute: records exchanged and read at {:.3} s",
            t.elapsed().as_secs_f64()
        );
        let mut sim = self.build_from(&recs)?;
        sim.timings = self.sim.timings;
        sim.neighbour_stats = self.sim.neighbour_stats;
        self.install(sim, &pl);
        self.stats.redistributions += 1;
        self.stats.redistribute_seconds += t.elapsed().as_secs_f64();
        log::debug!(
            "redistribute: rank {me} rebuilt ({} owned, {} ghosts) in {:.3} s",
            self.n_owned(),
            self.stats.ghosts,
            t.elapsed().as_secs_f64()
        );
        Ok(())
    }

    /// A simulation of the particles of `recs` (sorted by global index) in their states.
    fn build_from(&self, recs: &[Record]) -> Result<Simulation<T, D>> {
        build_from(
            recs,
            &self.materials,
            &self.settings,
            self.globals,
            self.centroid0,
            (self.sim.step, self.sim.time, self.sim.dt),
        )
    }
}

/// A simulation of the particles of `recs` (sorted by global index) in their states, at
/// (step, time, dt) `at`.
fn build_from<T: Real, const D: usize>(
    recs: &[Record],
    materials: &[Material<T>],
    settings: &Settings<T>,
    globals: PartGlobals,
    centroid0: [f64; 3],
    at: (u64, f64, T),
) -> Result<Simulation<T, D>> {
    {
        let mut p = Particles::<T, D>::default();
        let vec = |v: &[f64]| Vector::<T, D>::from_fn(|k, _| T::lit(v[k]));
        for r in recs {
            let s = &r.scalars;
            p.push(
                if r.kind == 0 { Kind::Gas } else { Kind::Soil },
                r.material,
                vec(&r.x0),
                T::lit(s[0]),
                T::lit(s[1]),
                T::lit(s[8]),
                vec(&r.v),
                T::lit(s[4]),
            );
        }
        let fill = |p: &mut Particles<T, D>| {
            for (i, r) in recs.iter().enumerate() {
                let s = &r.scalars;
                p.id[i] = r.id;
                p.u[i] = vec(&r.u);
                p.v[i] = vec(&r.v);
                p.mass[i] = T::lit(s[2]);
                p.rho[i] = T::lit(s[3]);
                p.e[i] = T::lit(s[4]);
                p.p[i] = T::lit(s[5]);
                p.c[i] = T::lit(s[6]);
                p.h[i] = T::lit(s[7]);
            }
        };
        fill(&mut p);
        let mut sim = Simulation::new_with(p, materials.to_vec(), settings.clone(), Some(globals))?;
        sim.distributed = true;
        // the first rates of `new_with` changed fields: put the states back
        fill(&mut sim.particles);
        for (i, r) in recs.iter().enumerate() {
            sim.acc[i] = vec(&r.acc);
            sim.drho[i] = T::lit(r.scalars[9]);
            sim.de[i] = T::lit(r.scalars[10]);
        }
        (sim.step, sim.time, sim.dt) = at;
        if let Some(pd) = sim.pd.as_mut() {
            pd.centroid0 = centroid0;
            let gidx: Vec<u32> = recs.iter().map(|r| r.gidx).collect();
            for (i, r) in recs.iter().enumerate() {
                let pr = r.pd.as_ref().expect("PD state in every record of a PD run");
                let f = &mut pd.families;
                // the local row is the part of the owner's row whose ends are here
                let mut k = 0;
                for b in f.offsets[i]..f.offsets[i + 1] {
                    let g = gidx[f.neighbour[b] as usize] as u64;
                    while k < pr.row.len() && pr.row[k] / 2 < g {
                        k += 1;
                    }
                    assert!(
                        k < pr.row.len() && pr.row[k] / 2 == g,
                        "bond {} → {g} of the local family is not in its owner's",
                        r.gidx
                    );
                    f.broken[b] = pr.row[k] % 2 == 1;
                }
                pd.state[i].set_values(&pr.state);
                let pt = &mut pd.point[i];
                pt.f = Matrix::<T, D>::from_iterator(pr.f.iter().map(|&x| T::lit(x)));
                pt.j = T::lit(pr.j);
                pt.q = T::lit(pr.q);
            }
            pd.refresh_shape();
        }
        Ok(sim)
    }
}

impl<'c, T: Real, const D: usize> DistSim<'c, T, D> {
    /// This rank's part of the run whose whole state is `full` (every rank passes the same,
    /// e.g. a single-process simulation restored from a checkpoint).
    pub fn from_full(
        comm: &'c dyn Comm,
        full: &Simulation<T, D>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
        opts: DistOptions,
    ) -> Result<Self> {
        let p = &full.particles;
        let n = p.len();
        let globals = Simulation::<T, D>::globals_of(p, &settings);
        let paper = settings.coupling.gas_in_families();
        let delta = horizon_max(p, &materials, paper);
        let g = global_of(p, paper);
        let rcb = Rcb::build(&g.x, &g.weight, D, comm.size());
        let width = width_of(
            &opts,
            reach_of(p.h.iter().copied(), globals.hmin * settings.skin),
        );
        let pl = plan::<D>(&g, &rcb, width, delta, opts.thin);
        let me = comm.rank();
        let ident: Vec<u32> = (0..n as u32).collect();
        let mut buf = Vec::new();
        for &i in &pl.local[me] {
            write_record(full, &ident, i as usize, &mut buf);
        }
        let recs = read_records::<D>(&[buf]);
        let centroid0 = full.pd.as_ref().map_or([0.0; 3], |pd| pd.centroid0);
        let sim = build_from(
            &recs,
            &materials,
            &settings,
            globals,
            centroid0,
            (full.step, full.time, full.dt),
        )?;
        let sums = full
            .pd
            .as_ref()
            .map_or((0.0, 0.0, 0), |pd| (pd.work, pd.viscous, pd.broken as u64));
        Ok(DistSim::assemble(
            comm,
            sim,
            &pl,
            (
                n, opts, materials, settings, globals, centroid0, delta, rcb, width,
            ),
            sums,
        ))
    }

    /// Writes a checkpoint of the whole run in the single-process format (collective: rank 0
    /// gathers the states and writes; the others only send). It restarts on any number of
    /// ranks.
    pub fn write_checkpoint(
        &self,
        path: &std::path::Path,
        st: &crate::checkpoint::OutputState,
    ) -> Result<()> {
        let mut snap = Snapshot::default();
        self.snapshot(&mut snap);
        self.write_snapshot(&snap, path, st)
    }

    /// Keeps this rank's owned particle states and the run's clock and global accumulators
    /// in `into` (its buffer reused), so that the checkpoint of this state can still be
    /// written after a later step has gone unstable. Local: no communication.
    pub fn snapshot(&self, into: &mut Snapshot) {
        into.records.clear();
        for i in 0..self.owned.len() {
            if self.owned[i] {
                write_record(&self.sim, &self.gidx, i, &mut into.records);
            }
        }
        into.clock = (self.sim.step, self.sim.time, self.sim.dt.to_f64());
        into.accumulators = (self.work, self.viscous, self.broken);
    }

    /// Writes the checkpoint of the state kept by [`DistSim::snapshot`] (collective; every
    /// rank passes its own snapshot of the same step).
    pub fn write_snapshot(
        &self,
        snap: &Snapshot,
        path: &std::path::Path,
        st: &crate::checkpoint::OutputState,
    ) -> Result<()> {
        let mut send = vec![Vec::new(); self.comm.size()];
        send[0].extend_from_slice(&snap.records);
        let got = self.comm.alltoallv(send);
        if self.comm.rank() != 0 {
            return Ok(());
        }
        let mut recs = read_records::<D>(&got);
        recs.sort_by_key(|r| r.gidx);
        if recs.len() != self.n_global {
            return Err(Error::Output(format!(
                "checkpoint: gathered {} particle states of {}",
                recs.len(),
                self.n_global
            )));
        }
        let (step, time, dt) = snap.clock;
        let mut full = build_from::<T, D>(
            &recs,
            &self.materials,
            &self.settings,
            self.globals,
            self.centroid0,
            (step, time, T::lit(dt)),
        )?;
        if let Some(pd) = full.pd.as_mut() {
            (pd.work, pd.viscous) = (snap.accumulators.0, snap.accumulators.1);
            pd.broken = snap.accumulators.2 as usize;
        }
        full.write_checkpoint(path, st)
    }

    /// The rows of the final CSV of this rank's owned particles, keyed by id.
    pub fn final_rows(&self) -> Vec<(u32, String)> {
        (0..self.owned.len())
            .filter(|&i| self.owned[i])
            .map(|i| {
                (
                    self.sim.particles.id[i],
                    crate::output::final_csv_row(&self.sim, i),
                )
            })
            .collect()
    }

    /// The final CSV of the whole run, gathered on rank 0 (`None` on the others): the
    /// same bytes as [`crate::output::write_final_csv`] of a single-process run.
    pub fn final_csv(&self) -> Option<String> {
        let mut mine = Vec::new();
        for (id, row) in self.final_rows() {
            mine.extend_from_slice(&id.to_le_bytes());
            mine.extend_from_slice(&(row.len() as u32).to_le_bytes());
            mine.extend_from_slice(row.as_bytes());
        }
        let all = self.comm.allgather(mine);
        if self.comm.rank() != 0 {
            return None;
        }
        let mut rows = Vec::new();
        for b in &all {
            let mut at = 0;
            while at < b.len() {
                let id = u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
                let len = u32::from_le_bytes(b[at + 4..at + 8].try_into().unwrap()) as usize;
                rows.push((
                    id,
                    String::from_utf8_lossy(&b[at + 8..at + 8 + len]).into_owned(),
                ));
                at += 8 + len;
            }
        }
        rows.sort_by_key(|r| r.0);
        let mut s = String::from(crate::output::FINAL_CSV_HEADER);
        s.push('\n');
        for (_, r) in rows {
            s.push_str(&r);
            s.push('\n');
        }
        Some(s)
    }
}

/// Appends the whole state of local particle `i` of `sim` (global indices `gidx`) to `b`.
fn write_record<T: Real, const D: usize>(
    sim: &Simulation<T, D>,
    gidx: &[u32],
    i: usize,
    b: &mut Vec<u8>,
) {
    let p = &sim.particles;
    let mut w = |x: f64| b.extend_from_slice(&x.to_le_bytes());
    w(gidx[i] as f64);
    w(p.id[i] as f64);
    w(p.kind[i].code() as f64);
    w(p.material[i] as f64);
    for k in 0..D {
        for a in [&p.x0, &p.u, &p.v, &sim.acc] {
            w(a[i][k].to_f64());
        }
    }
    for a in [
        &p.volume0, &p.rho0, &p.mass, &p.rho, &p.e, &p.p, &p.c, &p.h, &p.spacing, &sim.drho,
        &sim.de,
    ] {
        w(a[i].to_f64());
    }
    match sim.pd.as_ref() {
        None => w(-1.0),
        Some(pd) => {
            let f = &pd.families;
            let (lo, hi) = (f.offsets[i], f.offsets[i + 1]);
            w((hi - lo) as f64);
            for b in lo..hi {
                let j = f.neighbour[b] as usize;
                // the global index and the flag in one number: 2 g + broken
                w((2 * gidx[j] as u64 + f.broken[b] as u64) as f64);
            }
            for x in pd.state[i].values() {
                w(x);
            }
            let pt = &pd.point[i];
            for x in pt.f.iter() {
                w(x.to_f64());
            }
            w(pt.j.to_f64());
            w(pt.q.to_f64());
        }
    }
}

/// The owner's side of a ghost exchange of `per` numbers per particle: `put` packs each of
/// its particles on each rank's list (in increasing global index).
fn pack(send: &[Vec<u32>], per: usize, put: impl Fn(usize, &mut Vec<f64>)) -> Vec<Vec<u8>> {
    send.iter()
        .map(|rows| {
            let mut v = Vec::with_capacity(rows.len() * per);
            for &i in rows {
                put(i as usize, &mut v);
            }
            super::comm::f64s_to_bytes(&v)
        })
        .collect()
}

/// The receiver's side: `get` unpacks each ghost from its owner's message. Returns the bytes
/// received.
fn unpack(
    got: &[Vec<u8>],
    recv: &[Vec<u32>],
    per: usize,
    mut get: impl FnMut(usize, &mut dyn Iterator<Item = f64>),
) -> u64 {
    let mut bytes = 0;
    for (from, b) in got.iter().enumerate() {
        assert_eq!(
            b.len(),
            recv[from].len() * per * 8,
            "ghost exchange size from rank {from}"
        );
        bytes += b.len() as u64;
        let mut it = super::comm::bytes_to_f64s(b);
        for &i in &recv[from] {
            get(i as usize, &mut it);
        }
    }
    bytes
}

fn next<T: Real>(it: &mut dyn Iterator<Item = f64>) -> T {
    T::lit(it.next().expect("length checked"))
}

/// The three exchanges inside a step with thin ghost layers ([`crate::sim::StepHook`]).
struct Exchanger<'a> {
    comm: &'a dyn Comm,
    send: &'a [Vec<u32>],
    recv: &'a [Vec<u32>],
    stats: &'a mut DistStats,
}

impl Exchanger<'_> {
    fn all_to_all(&mut self, bufs: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        self.comm.alltoallv(bufs)
    }
}

impl<T: Real, const D: usize> crate::sim::StepHook<T, D> for Exchanger<'_> {
    fn after_drift(
        &mut self,
        p: &mut Particles<T, D>,
        v_pred: &mut [Vector<T, D>],
        rho_pred: &mut [T],
        e_pred: &mut [T],
    ) {
        let t = std::time::Instant::now();
        let per = 3 * D + 4;
        let bufs = pack(self.send, per, |i, b| {
            for k in 0..D {
                b.extend([p.u[i][k], p.v[i][k], v_pred[i][k]].map(|x| x.to_f64()));
            }
            b.extend([p.rho[i], rho_pred[i], p.e[i], e_pred[i]].map(|x| x.to_f64()));
        });
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, per, |i, it| {
            for k in 0..D {
                p.u[i][k] = next(it);
                p.v[i][k] = next(it);
                v_pred[i][k] = next(it);
            }
            p.rho[i] = next(it);
            rho_pred[i] = next(it);
            p.e[i] = next(it);
            e_pred[i] = next(it);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }

    fn after_kinematics(
        &mut self,
        p: &mut Particles<T, D>,
        point: &mut [crate::pd::solver::PdPoint<T, D>],
    ) {
        let t = std::time::Instant::now();
        let per = 2 * D * D + 4;
        let bufs = pack(self.send, per, |i, b| {
            b.extend(point[i].pk_inv.iter().map(|x| x.to_f64()));
            b.extend(point[i].f.iter().map(|x| x.to_f64()));
            b.extend([p.rho[i], p.h[i], p.p[i], p.c[i]].map(|x| x.to_f64()));
        });
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, per, |i, it| {
            for x in point[i].pk_inv.iter_mut() {
                *x = next(it);
            }
            for x in point[i].f.iter_mut() {
                *x = next(it);
            }
            p.rho[i] = next(it);
            p.h[i] = next(it);
            p.p[i] = next(it);
            p.c[i] = next(it);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }

    fn after_prepare(&mut self, minv_t: &mut [Matrix<T, D>]) {
        let t = std::time::Instant::now();
        let per = D * D;
        let bufs = pack(self.send, per, |i, b| {
            b.extend(minv_t[i].iter().map(|x| x.to_f64()));
        });
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, per, |i, it| {
            for x in minv_t[i].iter_mut() {
                *x = next(it);
            }
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }
}

/// The largest 2h over `h` plus the skin: the reach of a neighbour row.
fn reach_of<T: Real>(h: impl IntoIterator<Item = T>, skin: f64) -> f64 {
    h.into_iter()
        .map(|h| crate::sph::kernel::SUPPORT * h.to_f64())
        .fold(0.0, f64::max)
        + skin
}

/// Per rank, the local indices this rank sends (its owned particles in that rank's set) and
/// receives (its ghosts owned by that rank), both in increasing global index.
fn lists(pl: &Plan, me: usize, gidx: &[u32]) -> (Vec<Vec<u32>>, Vec<Vec<u32>>) {
    let ranks = pl.local.len();
    let mut send = vec![Vec::new(); ranks];
    for (r, rows) in pl.local.iter().enumerate() {
        if r == me {
            continue;
        }
        let mut k = 0;
        for &gi in rows {
            if pl.owner[gi as usize] as usize != me {
                continue;
            }
            while gidx[k] < gi {
                k += 1;
            }
            send[r].push(k as u32);
        }
    }
    let mut recv = vec![Vec::new(); ranks];
    for (k, &gi) in gidx.iter().enumerate() {
        let o = pl.owner[gi as usize] as usize;
        if o != me {
            recv[o].push(k as u32);
        }
    }
    (send, recv)
}

struct PdRecord {
    row: Vec<u64>,
    /// [`crate::material::SoilState::values`].
    state: [f64; 14],
    f: Vec<f64>,
    j: f64,
    q: f64,
}

struct Record {
    gidx: u32,
    id: u32,
    kind: u8,
    material: u16,
    x0: [f64; 3],
    u: [f64; 3],
    v: [f64; 3],
    acc: [f64; 3],
    /// volume0, rho0, mass, rho, e, p, c, h, spacing, drho, de
    scalars: [f64; 11],
    pd: Option<PdRecord>,
}

impl Record {
    fn read<const D: usize>(b: &[u8], at: &mut usize) -> Record {
        let mut r = || {
            let x = f64::from_le_bytes(b[*at..*at + 8].try_into().unwrap());
            *at += 8;
            x
        };
        let gidx = r() as u32;
        let id = r() as u32;
        let kind = r() as u8;
        let material = r() as u16;
        let (mut x0, mut u, mut v, mut acc) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
        for k in 0..D {
            x0[k] = r();
            u[k] = r();
            v[k] = r();
            acc[k] = r();
        }
        let scalars = std::array::from_fn(|_| r());
        let nb = r();
        let pd = (nb >= 0.0).then(|| {
            let row = (0..nb as usize).map(|_| r() as u64).collect();
            let state = std::array::from_fn(|_| r());
            let f = (0..D * D).map(|_| r()).collect();
            let j = r();
            let q = r();
            PdRecord {
                row,
                state,
                f,
                j,
                q,
            }
        });
        Record {
            gidx,
            id,
            kind,
            material,
            x0,
            u,
            v,
            acc,
            scalars,
            pd,
        }
    }
}
