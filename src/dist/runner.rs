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

//!
//! The code is split by what it holds: the set-up, the step, the collective checks, the
//! summary and the redistribution here; the ghost exchanges in [`exchange`]; the one-particle
//! records sent between ranks in [`records`]; the whole run's state gathered from the ranks
//! (checkpoints, final CSV) in [`gather`].

mod exchange;
mod gather;
mod records;
mod setup;
mod sums;

use self::exchange::Exchanger;
use self::records::{build_from, read_records, write_record, Record};
use self::setup::{
    check_supported, contact_reach_of, horizon_max, plan, points_of, subset, width_of,
};
use super::comm::Comm;
use super::decomp::{Plan, Points, Rcb, NO_SOURCE};
use crate::error::{Error, Result};
use crate::io::codec::{Reader, Writer};
use crate::linalg::pad3;
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sim::{Material, PartGlobals, Settings, Simulation};
use crate::symmetry::Mirror;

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
    /// The boundaries' (work, absorbed energy) of the whole run so far.
    boundary: [f64; 2],
    /// The symmetry planes' mirror of the whole run (its images are the last particles).
    mirror: Option<Mirror>,
    /// The largest contact distance (0 without contact): the current-position reach of the
    /// soil's contact pairs.
    contact_reach: f64,
    /// Weight of each local particle in the whole-model sums (2^−m on m symmetry planes).
    weight: Vec<f64>,
    /// Counters.
    pub stats: DistStats,
}

/// The parts of a rank's [`DistSim`] that stay fixed between redistributions (the RCB and
/// the width change only there).
struct Fixed<T: Real> {
    n_global: usize,
    opts: DistOptions,
    materials: Vec<Material<T>>,
    settings: Settings<T>,
    globals: PartGlobals,
    centroid0: [f64; 3],
    delta: f64,
    rcb: Rcb,
    width: f64,
    mirror: Option<Mirror>,
    contact_reach: f64,
}

/// One rank's share of a run's state at one step, kept by [`DistSim::snapshot`]: its owned
/// particles' records, (step, time, dt) and the global (plastic work, viscous work, broken
/// bonds).
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    records: Vec<u8>,
    clock: (u64, f64, f64),
    accumulators: (f64, f64, u64),
    boundary: [f64; 2],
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
        Self::new_mirrored(comm, full, None, materials, settings, opts)
    }

    /// This rank's part of the run of a validated case (`file` in messages), with its
    /// symmetry planes' mirror images if it has any.
    pub fn from_case(
        comm: &'c dyn Comm,
        case: &crate::Case,
        file: &str,
        opts: DistOptions,
    ) -> Result<Self> {
        let parts = Simulation::<T, D>::case_parts(case, file)?;
        let ((p, m, s), mirror) = Simulation::<T, D>::mirrored_parts(case, file, parts)?;
        Self::new_mirrored(comm, p, mirror, m, s, opts)
    }

    /// [`DistSim::new`] of particles whose last ones are the mirror images of `mirror`
    /// (built by [`Mirror::build`]; `None`: no symmetry planes). An image is owned by no
    /// rank: each rank holding one holds its source and refreshes the image from it after
    /// each ghost exchange of the step.
    pub fn new_mirrored(
        comm: &'c dyn Comm,
        full: Particles<T, D>,
        mirror: Option<Mirror>,
        materials: Vec<Material<T>>,
        settings: Settings<T>,
        opts: DistOptions,
    ) -> Result<Self> {
        check_supported(mirror.as_ref(), &opts, &settings)?;
        let globals = Simulation::<T, D>::globals_of(&full, &settings);
        let n = full.len();
        // the soil's initial centroid, summed as the single-process build sums it
        let c = match mirror.as_ref() {
            Some(m) => m.centroid(&full),
            None => {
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
                c
            }
        };
        let coupling = settings.coupling;
        let delta = horizon_max(&full, &materials, coupling);
        let contact_reach = contact_reach_of(&full, &settings);
        let g = points_of(&full, coupling, settings.contact.is_some(), mirror.as_ref());
        let rcb = g.rcb(D, comm.size());
        let reach = reach_of(full.h.iter().copied(), globals.hmin * settings.skin);
        let width = width_of(&opts, reach.max(contact_reach));
        let pl = plan::<D>(&g, &rcb, width, delta, opts.thin);
        let me = comm.rank();
        let local = subset(&full, &pl.local[me]);
        let local_mirror = mirror.as_ref().map(|m| m.restricted(&pl.local[me]));
        let mut sim = Simulation::new_inner(
            local,
            materials.clone(),
            settings.clone(),
            Some(globals),
            local_mirror,
        )?;
        sim.distributed = true;
        if let Some(pd) = sim.pd.as_mut() {
            pd.centroid0 = c;
        }
        let fixed = Fixed {
            n_global: n,
            opts,
            materials,
            settings,
            globals,
            centroid0: c,
            delta,
            rcb,
            width,
            mirror,
            contact_reach,
        };
        let mut d = DistSim::assemble(comm, sim, &pl, fixed, (0.0, 0.0, 0));
        if d.opts.thin {
            // the first rates again, with the ghosts' P K⁻¹ and M⁻ᵀ from their owners (the
            // state is the initial one everywhere, so the second evaluation only replaces the
            // rates; its PD work is zero, Δu being zero)
            d.with_exchanger(|sim, ex| sim.with_ghost_hook(ex, |s, h| s.compute_rates_with(h)));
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
    /// parts and the global (work, viscous, broken) sums so far.
    fn assemble(
        comm: &'c dyn Comm,
        sim: Simulation<T, D>,
        pl: &Plan,
        fixed: Fixed<T>,
        sums: (f64, f64, u64),
    ) -> Self {
        let mut d = DistSim {
            comm,
            sim,
            gidx: Vec::new(),
            owned: Vec::new(),
            n_global: fixed.n_global,
            opts: fixed.opts,
            materials: fixed.materials,
            settings: fixed.settings,
            globals: fixed.globals,
            centroid0: fixed.centroid0,
            delta: fixed.delta,
            rcb: fixed.rcb,
            width: fixed.width,
            send: Vec::new(),
            recv: Vec::new(),
            x_cut: Vec::new(),
            work: sums.0,
            viscous: sums.1,
            broken: sums.2,
            boundary: [0.0; 2],
            mirror: fixed.mirror,
            contact_reach: fixed.contact_reach,
            weight: Vec::new(),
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
        self.weight = self
            .gidx
            .iter()
            .map(|&g| match self.mirror.as_ref() {
                Some(m) if (g as usize) < m.n_real => m.weight[g as usize],
                Some(_) => 0.0,
                None => 1.0,
            })
            .collect();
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

    /// One step of the whole run: the local step, the ghost exchange, the collective checks
    /// (fields, CFL) and, when the layers no longer cover the dependencies, a redistribution.
    pub fn step(&mut self) -> Result<()> {
        if self.opts.thin {
            self.with_exchanger(|sim, ex| sim.with_ghost_hook(ex, |s, h| s.step_with(h)))?;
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
            reach_of(h_owned, self.globals.hmin * self.settings.skin).max(self.contact_reach),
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

    /// Moves particles to the ranks whose regions now hold them (rebuilding the RCB when the
    /// work is out of balance) and cuts the ghost layers again.
    pub fn redistribute(&mut self) -> Result<()> {
        let t = std::time::Instant::now();
        let me = self.comm.rank();
        let ranks = self.comm.size();
        // every rank learns every particle's position, reference position and work
        let p = &self.sim.particles;
        let coupling = self.settings.coupling;
        let pd = self.sim.pd.as_ref();
        // per owned particle: global index, work, x, X and the flags (1: family member,
        // 2: gas, 4: its current-position neighbourhood held, the soil with contact)
        let contact = self.settings.contact.is_some();
        let mut mine = Writer::new();
        for i in 0..p.len() {
            if !self.owned[i] {
                continue;
            }
            let work = 1.0
                + pd.map_or(0, |pd| pd.families.offsets[i + 1] - pd.families.offsets[i]) as f64
                + self.sim.neighbour_list().row(i).len() as f64;
            mine.u32(self.gidx[i]);
            mine.f64(work);
            mine.f64s(&pad3(&p.x(i)));
            mine.f64s(&pad3(&p.x0[i]));
            mine.u8(coupling.family_member(p.kind[i]) as u8
                + 2 * (p.kind[i] == Kind::Gas) as u8
                + 4 * (contact && p.kind[i] == Kind::Soil) as u8);
        }
        let all = self.comm.allgather(mine.into_bytes());
        let n = self.n_global;
        let mut g = Points {
            gas: vec![false; n],
            x: vec![[0.0; 3]; n],
            x0: vec![[0.0; 3]; n],
            family_member: vec![false; n],
            current: vec![false; n],
            source: Vec::new(),
            weight: vec![0.0; n],
        };
        let mut rank_work = vec![0.0; ranks];
        for (r, b) in all.iter().enumerate() {
            let mut rd = Reader::new(b);
            while !rd.is_done() {
                let mut read = || -> std::result::Result<(), crate::io::codec::DecodeError> {
                    let k = rd.u32()? as usize;
                    if k >= n {
                        return Err(rd.invalid(format!("particle index {k} of {n}")));
                    }
                    g.weight[k] = rd.f64()?;
                    rd.f64s(&mut g.x[k])?;
                    rd.f64s(&mut g.x0[k])?;
                    let flags = rd.u8()?;
                    g.family_member[k] = flags & 1 != 0;
                    g.gas[k] = flags & 2 != 0;
                    g.current[k] = flags & 4 != 0;
                    rank_work[r] += g.weight[k];
                    Ok(())
                };
                read().map_err(|e| {
                    Error::Output(format!("redistribution: positions from rank {r}: {e}"))
                })?;
            }
        }
        if let Some(m) = self.mirror.as_ref() {
            // the images, owned by no rank, where their sources now are
            g.source = vec![NO_SOURCE; n];
            for (k, &(src, set)) in m.images.iter().enumerate() {
                let (i, src) = (m.n_real + k, src as usize);
                g.source[i] = src as u32;
                g.x[i] = m.reflect_point(set, &g.x[src]);
                g.x0[i] = m.reflect_point(set, &g.x0[src]);
                (g.gas[i], g.family_member[i]) = (g.gas[src], g.family_member[src]);
            }
        }
        let mean = rank_work.iter().sum::<f64>() / ranks as f64;
        let most = rank_work.iter().copied().fold(0.0, f64::max);
        if most > self.opts.rebalance * mean {
            self.rcb = g.rcb(D, ranks);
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
        self.width = width_of(&self.opts, reach.max(self.contact_reach));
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
        let mut recs = read_records::<T, D>(&got)?;
        recs.sort_by_key(|r| r.gidx);
        let rows = &pl.local[me];
        if let Some(m) = self.mirror.as_ref() {
            // the images held here, from their sources' records (the images come last)
            for &gi in rows.iter().filter(|&&gi| gi as usize >= m.n_real) {
                let (src, set) = m.images[gi as usize - m.n_real];
                let k = recs.binary_search_by_key(&src, |r| r.gidx).map_err(|_| {
                    Error::Output(format!(
                        "rank {me}: redistribution holds image {gi} without its source {src}"
                    ))
                })?;
                let image = Record::image_of(&recs[k], gi, set, &m.planes);
                recs.push(image);
            }
        }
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
        let mut sim = self.build_from(&recs, &pl.local[me])?;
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

    /// A simulation of the particles of `recs` (sorted by global index, the run's particles
    /// `gidx`) in their states.
    fn build_from(&self, recs: &[Record<T, D>], gidx: &[u32]) -> Result<Simulation<T, D>> {
        build_from(
            recs,
            &self.materials,
            &self.settings,
            (self.globals, self.centroid0),
            self.mirror.as_ref().map(|m| m.restricted(gidx)),
            (self.sim.step, self.sim.time, self.sim.dt),
        )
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
        let o = pl.owner[gi as usize];
        // a mirror image is refreshed from its source here, not received
        if o != NO_SOURCE && o as usize != me {
            recv[o as usize].push(k as u32);
        }
    }
    (send, recv)
}
