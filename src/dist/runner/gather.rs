//! The whole run's state from the ranks' parts, and a rank's part from a whole state: a
//! rank's part of a run restored from a checkpoint ([`DistSim::from_full`]), the checkpoint
//! of the whole run gathered on rank 0 ([`DistSim::write_checkpoint`], from the
//! [`Snapshot`]s of the ranks) and the final CSV gathered on rank 0.

use super::records::{build_from, read_records, write_record, Record};
use super::{
    check_supported, contact_reach_of, horizon_max, plan, points_of, reach_of, width_of,
    DistOptions, DistSim, Fixed, Snapshot,
};
use crate::dist::comm::Comm;
use crate::error::{Error, Result};
use crate::io::codec::{DecodeError, Reader, Writer};
use crate::real::Real;
use crate::sim::{Material, Settings, Simulation};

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
        let mirror = full.mirror().cloned();
        check_supported(mirror.as_ref(), &opts, &settings)?;
        let globals = Simulation::<T, D>::globals_of(p, &settings);
        let coupling = settings.coupling;
        let delta = horizon_max(p, &materials, coupling);
        let contact_reach = contact_reach_of(p, &settings);
        let g = points_of(p, coupling, settings.contact.is_some(), mirror.as_ref());
        let rcb = g.rcb(D, comm.size());
        let width = width_of(
            &opts,
            reach_of(p.h.iter().copied(), globals.hmin * settings.skin).max(contact_reach),
        );
        let pl = plan::<D>(&g, &rcb, width, delta, opts.thin);
        let me = comm.rank();
        let ident: Vec<u32> = (0..n as u32).collect();
        let recs: Vec<Record<T, D>> = pl.local[me]
            .iter()
            .map(|&i| Record::of(full, &ident, i as usize))
            .collect();
        let centroid0 = full.pd.as_ref().map_or([0.0; 3], |pd| pd.centroid0);
        let sim = build_from(
            &recs,
            &materials,
            &settings,
            (globals, centroid0),
            mirror.as_ref().map(|m| m.restricted(&pl.local[me])),
            (full.step, full.time, full.dt),
        )?;
        let sums = full
            .pd
            .as_ref()
            .map_or((0.0, 0.0, 0), |pd| (pd.work, pd.viscous, pd.broken as u64));
        let fixed = Fixed {
            n_global: n,
            opts,
            materials,
            settings,
            globals,
            centroid0,
            delta,
            rcb,
            width,
            mirror,
            contact_reach,
        };
        let mut d = DistSim::assemble(comm, sim, &pl, fixed, sums);
        d.boundary = [full.boundary.work, full.boundary.absorbed];
        Ok(d)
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
        into.boundary = self.boundary;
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
        let mut recs = read_records::<T, D>(&got)?;
        recs.sort_by_key(|r| r.gidx);
        if let Some(m) = self.mirror.as_ref() {
            // the images, from their sources (the own particles, gathered in index order)
            if recs.len() == m.n_real {
                for (k, &(src, set)) in m.images.iter().enumerate() {
                    let image = Record::image_of(
                        &recs[src as usize],
                        (m.n_real + k) as u32,
                        set,
                        &m.planes,
                    );
                    recs.push(image);
                }
            }
        }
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
            (self.globals, self.centroid0),
            self.mirror.clone(),
            (step, time, T::lit(dt)),
        )?;
        if let Some(pd) = full.pd.as_mut() {
            (pd.work, pd.viscous) = (snap.accumulators.0, snap.accumulators.1);
            pd.broken = snap.accumulators.2 as usize;
        }
        (full.boundary.work, full.boundary.absorbed) = (snap.boundary[0], snap.boundary[1]);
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
        let mut mine = Writer::new();
        for (id, row) in self.final_rows() {
            mine.u32(id);
            mine.str(&row);
        }
        let all = self.comm.allgather(mine.into_bytes());
        if self.comm.rank() != 0 {
            return None;
        }
        let mut rows = Vec::new();
        for b in &all {
            let mut r = Reader::new(b);
            while !r.is_done() {
                let row = (|| Ok::<_, DecodeError>((r.u32()?, r.str()?)))();
                rows.push(row.expect("final-CSV rows as this build writes them"));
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
