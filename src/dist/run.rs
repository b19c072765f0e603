//! A case run end to end on several ranks: the distributed counterpart of
//! [`crate::run::run_case`], with parallel VTK output (one `.vtu` piece per rank, written on
//! that rank's writer thread, and a `.pvtu` per frame, referenced from `series.pvd` once
//! every piece is on disk), `summary.csv` of the global sums,
//! `timings.csv` (the largest time over the ranks per category; Solve — Others includes the
//! ghost exchange and the redistributions) with `timings_ranks.csv`
//! (every rank, with its exchange and redistribution times), the final CSV and checkpoints
//! in the single-process format (so a run restarts on any number of ranks, or on none).

use super::comm::Comm;
use super::runner::{DistOptions, DistSim};
use crate::case::Case;
use crate::checkpoint::OutputState;
use crate::driver::{drive, FrameSchedule, Stepper};
use crate::error::{Error, Result};
use crate::io;
use crate::output::{frame, summary_row};
use crate::real::Real;
use crate::run::{Progress, RunOptions, RunReport};
use crate::sim::Simulation;
use crate::timing::{Stopwatch, Timings};
use std::path::Path;

fn out_err(e: io::OutputError) -> Error {
    Error::Output(e.to_string())
}

/// Runs a case on the ranks of `comm` (every rank calls this with the same arguments).
/// Progress is reported on rank 0 only.
pub fn run_distributed(
    case: &Case,
    file: &str,
    opts: &RunOptions,
    comm: &dyn Comm,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunReport> {
    if let (Some(s), Some(crate::case::Layers::Deep)) =
        (case.symmetry.first(), case.parallel.layers)
    {
        return Err(Error::invalid(
            file,
            "parallel.layers",
            "\"deep\"",
            format!(
                "\"thin\" with symmetry planes (symmetry[0].axis = \"{}\"): the mirror images are refreshed after each of the thin layers' exchanges",
                s.axis
            ),
        ));
    }
    if let (true, Some(crate::case::Layers::Deep)) =
        (case.sph.shepard_steps > 0, case.parallel.layers)
    {
        return Err(Error::invalid(
            file,
            "parallel.layers",
            "\"deep\"",
            format!(
                "\"thin\" with sph.shepard_steps = {}: the Shepard filter reads the neighbours' densities at the step's end, which the thin layers' exchanger refreshes",
                case.sph.shepard_steps
            ),
        ));
    }
    // the ranks block on each other: keep them off the pool's workers (LocalComm)
    opts.exec_settings(case).run_here(|| {
        crate::dispatch_case!(case, |T, D| run_generic::<T, D>(
            case, file, opts, comm, progress
        ))
    })
}

/// The first error of any rank (by rank), on every rank; `Ok` when no rank has one.
fn collective(comm: &dyn Comm, r: Result<()>) -> Result<()> {
    let mine = match &r {
        Ok(()) => String::new(),
        Err(e) => e.to_string(),
    };
    match super::comm::first_message(comm, mine) {
        None => Ok(()),
        Some((rank, m)) => match r {
            // a rank keeps its own error; the others report the first one
            Err(e) if rank == comm.rank() => Err(e),
            _ => Err(Error::Output(format!("rank {rank}: {m}"))),
        },
    }
}

struct Output {
    dir: std::path::PathBuf,
    vtk: bool,
    series: io::PvdSeries,
    summary: Vec<String>,
    frames: usize,
    case: Option<crate::provenance::CaseRecord>,
    compression: io::Compression,
    /// Encodes and writes this rank's pieces off the solver's thread.
    writer: io::writer::BackgroundWriter,
    /// The frame whose pieces are in flight, settled at the next frame, checkpoint or end.
    pending: Option<Pending>,
    /// An error of handing a piece to the writer, reported when the frame is settled.
    deferred: Option<Error>,
}

/// A frame whose pieces are in flight: on rank 0 its `.pvtu` (file, XML), written once
/// every rank's piece is on disk, before `series.pvd` and `summary.csv` (whose entries for
/// the frame are already in [`Output::series`] and [`Output::summary`]: nothing is added to
/// them until the frame is settled).
struct Pending {
    pvtu: Option<(String, String)>,
}

impl Output {
    /// The frame bookkeeping a checkpoint carries.
    fn state(&self, next_frame: f64, last_frame_step: u64) -> crate::checkpoint::OutputState {
        crate::checkpoint::OutputState::written(
            self.series.entries(),
            &self.summary,
            (next_frame, last_frame_step),
            self.case.as_ref(),
        )
    }

    /// Each rank's piece of the state that failed the checks, `frames/failed_rR.vtu`, and on
    /// rank 0 `frames/failed.pvtu` (not in `series.pvd`); not collective.
    fn write_failed<T: Real, const D: usize>(&self, d: &DistSim<'_, T, D>) -> Result<()> {
        if !self.vtk {
            return Ok(());
        }
        let comm = d.comm();
        let f32s = T::NAME == "f32";
        let fr = frame(&d.sim);
        let piece = format!("failed_r{}.vtu", comm.rank());
        io::write_vtu(
            &self.dir.join("frames").join(&piece),
            &fr.select(&d.owned[..d.sim.n_real()]),
            f32s,
            self.compression,
        )
        .map_err(out_err)?;
        if comm.rank() == 0 {
            let pieces: Vec<String> = (0..comm.size())
                .map(|r| format!("failed_r{r}.vtu"))
                .collect();
            let xml = io::pvtu_xml(&fr, &pieces, f32s);
            io::write_atomic(&self.dir.join("frames/failed.pvtu"), |w| {
                w.write_all(xml.as_bytes())
            })
            .map_err(out_err)?;
        }
        Ok(())
    }

    /// Copies out this rank's piece of a frame and hands it to the writer thread, after
    /// settling the previous frame. Collective.
    fn write_frame<T: Real, const D: usize>(&mut self, d: &DistSim<'_, T, D>) -> Result<()> {
        let comm = d.comm();
        self.settle(comm)?;
        let root = comm.rank() == 0;
        self.summary.push(summary_row(&d.summary()));
        let f32s = T::NAME == "f32";
        let mut pvtu = None;
        if self.vtk {
            let name = format!("frame_{:06}", self.frames);
            let fr = frame(&d.sim);
            if root {
                let pieces: Vec<String> = (0..comm.size())
                    .map(|r| format!("{name}_r{r}.vtu"))
                    .collect();
                let file = format!("frames/{name}.pvtu");
                pvtu = Some((file.clone(), io::pvtu_xml(&fr, &pieces, f32s)));
                self.series.push(d.sim.time, file);
            }
            let mine = fr.select(&d.owned[..d.sim.n_real()]);
            let path = self
                .dir
                .join("frames")
                .join(format!("{name}_r{}.vtu", comm.rank()));
            let compression = self.compression;
            let job = move || io::write_vtu(&path, &mine, f32s, compression).map_err(out_err);
            if let Err(e) = self.writer.submit(Box::new(job)) {
                self.deferred = Some(e);
            }
        }
        self.pending = Some(Pending { pvtu });
        self.frames += 1;
        Ok(())
    }

    /// Waits for this rank's piece in flight; once every rank's piece is on disk (a
    /// collective check, so that the series never names a frame with a piece missing),
    /// rank 0 writes the frame's `.pvtu`, `series.pvd` and `summary.csv`. Collective; does
    /// nothing when no frame is pending (on every rank alike).
    fn settle(&mut self, comm: &dyn Comm) -> Result<()> {
        let Some(p) = self.pending.take() else {
            return Ok(());
        };
        let r = match self.deferred.take() {
            Some(e) => Err(e),
            None => self.writer.wait(),
        };
        collective(comm, r)?;
        let r = if comm.rank() == 0 {
            self.write_index(p)
        } else {
            Ok(())
        };
        collective(comm, r)
    }

    /// Rank 0's files of a settled frame: its `.pvtu`, then `series.pvd` and `summary.csv`.
    fn write_index(&self, p: Pending) -> Result<()> {
        let dir = &self.dir;
        if let Some((file, xml)) = &p.pvtu {
            io::write_atomic(&dir.join(file), |w| w.write_all(xml.as_bytes())).map_err(out_err)?;
        }
        if self.vtk {
            self.series
                .write(&dir.join("series.pvd"))
                .map_err(out_err)?;
        }
        crate::output::write_summary_csv(&dir.join("summary.csv"), &self.summary)
    }
}

/// Per rank: the Table 1 categories, then exchange and redistribution seconds.
fn timings_rows(
    comm: &dyn Comm,
    t: &Timings,
    st: &super::DistStats,
    owned: usize,
) -> Vec<[f64; 15]> {
    let [a, b, c, d, e, f, g] = t.parts();
    let mine = [
        a,
        b,
        c,
        d,
        e,
        f,
        g,
        st.exchange_seconds,
        st.redistribute_seconds,
        owned as f64,
        st.ghosts as f64,
        st.redistributions as f64,
        st.migrated as f64,
        st.exchange_bytes as f64,
        st.rebalances as f64,
    ];
    comm.allgather(crate::io::codec::f64s_to_bytes(&mine))
        .iter()
        .map(|b| {
            let v = crate::io::codec::bytes_to_f64s(b).expect("whole f64s");
            std::array::from_fn(|k| v[k])
        })
        .collect()
}

fn write_timings(dir: &Path, rows: &[[f64; 15]]) -> Result<Timings> {
    let max = |k: usize| rows.iter().map(|r| r[k]).fold(0.0, f64::max);
    let mut parts: [f64; 7] = std::array::from_fn(max);
    // the ghost exchange and the redistributions count as Solve — Others
    parts[6] = rows.iter().map(|r| r[6] + r[7] + r[8]).fold(0.0, f64::max);
    let t = Timings::from_parts(parts);
    let text = t.csv();
    io::write_atomic(&dir.join("timings.csv"), |w| w.write_all(text.as_bytes()))
        .map_err(out_err)?;
    io::write_atomic(&dir.join("timings_ranks.csv"), |w| {
        // times (s), then the decomposition's counters: owned particles, ghosts held now,
        // redistributions, particles that arrived by migration, bytes received by the ghost
        // exchanges, RCB rebuilds
        writeln!(w, "rank,linklist,preprocess_others,initialize,sph_link,sph_rates,pd_acceleration,solve_others,exchange,redistribute,total,owned,ghosts,redistributions,migrated,exchange_bytes,rebalances")?;
        let total = |v: &[f64; 15]| v[..9].iter().sum::<f64>();
        for (r, v) in rows.iter().enumerate() {
            write!(w, "{r}")?;
            for x in &v[..9] {
                write!(w, ",{x:.6}")?;
            }
            write!(w, ",{:.6}", total(v))?;
            for x in &v[9..] {
                write!(w, ",{x}")?;
            }
            writeln!(w)?;
        }
        write!(w, "max")?;
        for k in 0..9 {
            write!(w, ",{:.6}", max(k))?;
        }
        write!(w, ",{:.6}", rows.iter().map(total).fold(0.0, f64::max))?;
        for k in 9..15 {
            write!(w, ",{}", max(k))?;
        }
        writeln!(w)
    })
    .map_err(out_err)?;
    Ok(t)
}

/// One rank's part of a distributed run as the driver steps it.
struct Ranked<'c, T: Real, const D: usize> {
    d: DistSim<'c, T, D>,
    out: Option<Output>,
    /// This rank's share of the state of the last good frame, and its bookkeeping.
    last_good: super::runner::Snapshot,
    last_good_state: Option<OutputState>,
    /// The run's gauges, the same on every rank (`None` without any).
    gauges: Option<crate::gauge::Gauges>,
}

/// Samples the gauges of the distributed state `d` (collective: every rank's candidates are
/// gathered on every rank and combined as a single process combines its own).
fn sample_gauges<T: Real, const D: usize>(
    g: &mut crate::gauge::Gauges,
    d: &DistSim<'_, T, D>,
) -> Result<()> {
    let parts = d.comm().allgather(g.local(&d.sim, Some(&d.owned), false));
    g.sample(&parts, d.sim.step, d.sim.time)
}

/// Writes `gauges.csv` on rank 0 (collective: every rank gets rank 0's error).
fn write_gauges(g: Option<&crate::gauge::Gauges>, dir: &Path, comm: &dyn Comm) -> Result<()> {
    match g {
        Some(g) => collective(
            comm,
            if comm.rank() == 0 {
                g.write_csv(dir)
            } else {
                Ok(())
            },
        ),
        None => Ok(()),
    }
}

impl<T: Real, const D: usize> Ranked<'_, T, D> {
    /// The end of the driven run. An instability is found by a collective check, so every
    /// rank is here with it: the last good frame is on disk; each rank's piece of the failed
    /// state, the checkpoint of the last good frame and the timings are added, and the
    /// error returned.
    fn finish(&mut self, result: Result<bool>) -> Result<bool> {
        let d = &mut self.d;
        // the run's end and an instability are collective: settle the frame in flight (on
        // any other error each rank only waits for its own piece, as the writer drops)
        let mut sw = Stopwatch::start();
        let settled = match (self.out.as_mut(), &result) {
            (Some(o), Ok(_) | Err(Error::Unstable(_))) => o.settle(d.comm()),
            _ => Ok(()),
        };
        sw.lap(&mut d.sim.timings.solve_others);
        let e = match (result, settled) {
            (Ok(interrupted), Ok(())) => return Ok(interrupted),
            (Err(e), _) | (Ok(_), Err(e)) => e,
        };
        let d = &self.d;
        if let (Some(o), Error::Unstable(_)) = (self.out.as_ref(), &e) {
            let _ = o.write_failed(d);
            let path = o.dir.join("checkpoint.ckpt");
            if let Some(st) = &self.last_good_state {
                if d.write_snapshot(&self.last_good, &path, st).is_ok() && d.comm().rank() == 0 {
                    log::info!(
                        "checkpoint of the last good frame written to {}",
                        path.display()
                    );
                }
            }
            let rows = timings_rows(d.comm(), &d.sim.timings, &d.stats, d.n_owned());
            if d.comm().rank() == 0 {
                let _ = write_timings(&o.dir, &rows);
            }
        }
        Err(e)
    }
}

impl<T: Real, const D: usize> Stepper for Ranked<'_, T, D> {
    fn clock(&self) -> (u64, f64, f64) {
        (self.d.sim.step, self.d.sim.time, self.d.sim.dt.to_f64())
    }
    fn has_output(&self) -> bool {
        self.out.is_some()
    }
    fn is_root(&self) -> bool {
        self.d.comm().rank() == 0
    }
    fn step(&mut self) -> Result<()> {
        self.d.step()?;
        match self.gauges.as_mut() {
            Some(g) if g.due(self.d.sim.step) => sample_gauges(g, &self.d),
            _ => Ok(()),
        }
    }
    fn write_frame(&mut self) -> Result<()> {
        match self.out.as_mut() {
            Some(o) => {
                o.write_frame(&self.d)?;
                write_gauges(self.gauges.as_ref(), &o.dir, self.d.comm())
            }
            None => Ok(()),
        }
    }
    fn output_state(&self, sched: &FrameSchedule) -> OutputState {
        let mut st = match self.out.as_ref() {
            Some(o) => o.state(sched.next, sched.last_step),
            None => OutputState::default(),
        };
        if let Some(g) = self.gauges.as_ref() {
            st.gauges = g.state_bytes();
        }
        st
    }
    fn keep_good(&mut self, st: OutputState) {
        self.d.snapshot(&mut self.last_good);
        self.last_good_state = Some(st);
    }
    fn write_checkpoint(&mut self, path: &Path, st: &OutputState) -> Result<()> {
        // the checkpoint names the frames so far: they are on disk first
        if let Some(o) = self.out.as_mut() {
            o.settle(self.d.comm())?;
        }
        let r = self.d.write_checkpoint(path, st);
        collective(self.d.comm(), r)
    }
    /// Ctrl-C (or SIGTERM) on any rank stops every rank after the same step.
    fn stop_seen(&self, set: bool) -> bool {
        let mut seen = [f64::from(u8::from(set))];
        self.d.comm().allreduce_max(&mut seen);
        seen[0] > 0.0
    }
    fn solve_others(&mut self) -> &mut f64 {
        &mut self.d.sim.timings.solve_others
    }
}

fn run_generic<T: Real, const D: usize>(
    case: &Case,
    file: &str,
    opts: &RunOptions,
    comm: &dyn Comm,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunReport> {
    let mut sw = Stopwatch::start();
    let root = comm.rank() == 0;
    let record = crate::provenance::CaseRecord::of(case)?;
    let mut out = match &opts.out {
        Some(dir) => {
            let r = if root {
                crate::output::prepare_dir(dir, opts.overwrite, opts.restart.as_deref()).and_then(
                    |_| {
                        io::check_writable_dir(dir)
                            .and_then(|_| {
                                if case.output.vtk {
                                    io::check_writable_dir(&dir.join("frames"))
                                } else {
                                    Ok(())
                                }
                            })
                            .map_err(out_err)
                    },
                )
            } else {
                Ok(())
            };
            collective(comm, r)?;
            Some(Output {
                dir: dir.clone(),
                vtk: case.output.vtk,
                series: io::PvdSeries::new(),
                summary: Vec::new(),
                frames: 0,
                case: Some(record.clone()),
                compression: case.output.compression,
                writer: io::writer::BackgroundWriter::new(),
                pending: None,
                deferred: None,
            })
        }
        None => None,
    };
    let parts = Simulation::<T, D>::case_parts(case, file)?;
    let counts = (
        parts.0.len(),
        parts.0.count(crate::Kind::Gas),
        parts.0.count(crate::Kind::Soil),
    );
    let ((p, materials, settings), mirror) = Simulation::<T, D>::mirrored_parts(case, file, parts)?;
    let mut pre = 0.0;
    sw.lap(&mut pre);
    let def = DistOptions::default();
    let dopts = DistOptions {
        margin: case.parallel.ghost_margin.unwrap_or(def.margin),
        rebalance: case.parallel.rebalance.unwrap_or(def.rebalance),
        thin: case
            .parallel
            .layers
            .map_or(def.thin, |l| l == crate::case::Layers::Thin),
    };
    let mut gauges = crate::gauge::Gauges::of_case(case);
    let mut resumed = None;
    let mut d = match &opts.restart {
        None => DistSim::new_mirrored(comm, p, mirror, materials, settings, dopts)?,
        Some(ck) => {
            let mut full = match mirror {
                None => Simulation::new(p, materials.clone(), settings.clone())?,
                Some(m) => Simulation::new_mirrored(p, materials.clone(), settings.clone(), m)?,
            };
            let st = full.restore_checkpoint(ck)?;
            // every rank checks (the same answer); rank 0 records accepted changes
            let mut quiet = opts.clone();
            if !root {
                quiet.out = None;
            }
            crate::run::restart_changes(&st, &record, &quiet, ck, full.step, full.time)?;
            resumed = Some(st.clone());
            if let Some(o) = out.as_mut() {
                for (t, f) in &st.frames {
                    o.series.push(*t, f.clone());
                }
                o.summary = st.summary.clone();
                o.frames = st.frames.len().max(st.summary.len());
                if root {
                    crate::output::remove_frames_from(&o.dir, o.frames);
                }
            }
            log::info!(
                "{}: restarted at step {} (t = {:.6e} s) on {} ranks",
                ck.display(),
                full.step,
                full.time,
                comm.size()
            );
            DistSim::from_full(comm, &full, materials, settings, dopts)?
        }
    };
    d.sim.timings.preprocess_others += pre;
    if let Some(g) = gauges.as_mut() {
        let parts = comm.allgather(g.local(&d.sim, Some(&d.owned), true));
        g.start(&parts, file)?;
        match (&resumed, &opts.restart) {
            (Some(st), Some(ck)) if crate::gauge::resume_or_warn(g, st, ck)? => {}
            _ => sample_gauges(g, &d)?,
        }
    }
    if let Some(dir) = &opts.out {
        let r = if root {
            crate::output::write_case_toml(dir, case, file)
        } else {
            Ok(())
        };
        collective(comm, r)?;
    }
    if root {
        log::info!(
            "{}: {} particles ({} gas, {} soil) on {} ranks, D = {}, {}, dt = {:.3e} s, end = {:.3e} s, {} threads per rank",
            file,
            counts.0,
            counts.1,
            counts.2,
            comm.size(),
            D,
            T::NAME,
            d.sim.dt.to_f64(),
            case.time.end,
            crate::exec::num_threads()
        );
    }
    let first = d.summary();
    let end = case.time.end;
    let mut sched = FrameSchedule::new(case.output.interval);
    if let (Some(o), None) = (out.as_mut(), &opts.restart) {
        o.write_frame(&d)?;
        write_gauges(gauges.as_ref(), &o.dir, comm)?;
    } else if opts.restart.is_some() {
        // continue the frame schedule of the checkpointed run
        sched.pass(d.sim.time, d.sim.dt.to_f64());
        sched.last_step = d.sim.step;
    }
    let mut run = Ranked {
        d,
        out,
        last_good: super::runner::Snapshot::default(),
        last_good_state: None,
        gauges,
    };
    let result = drive(
        &mut run,
        &mut sched,
        opts,
        end,
        opts.restart.is_some(),
        progress,
    );
    let interrupted = run.finish(result)?;
    let Ranked { d, out, gauges, .. } = run;
    let mut gauges = gauges;
    if let Some(g) = gauges.as_mut() {
        if !interrupted && !g.sampled(d.sim.step) {
            sample_gauges(g, &d)?;
        }
        if let Some(o) = out.as_ref() {
            write_gauges(Some(g), &o.dir, comm)?;
        }
    }
    if let Some(path) = &opts.final_csv {
        let csv = d.final_csv();
        let r = match csv {
            Some(text) => io::write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(out_err),
            None => Ok(()),
        };
        collective(comm, r)?;
    }
    let rows = timings_rows(comm, &d.sim.timings, &d.stats, d.n_owned());
    let timings = match (&out, root) {
        (Some(o), true) => {
            let r = write_timings(&o.dir, &rows);
            let t = r.as_ref().ok().copied();
            collective(comm, r.map(|_| ()))?;
            t.expect("written")
        }
        (Some(_), false) => {
            collective(comm, Ok(()))?;
            d.sim.timings
        }
        (None, _) => d.sim.timings,
    };
    let last = d.summary();
    let mut nb = [
        d.sim.neighbour_stats.evaluations as f64,
        d.sim.neighbour_stats.entries as f64,
        d.sim.neighbour_stats.members as f64,
        d.sim.neighbour_stats.inside as f64,
    ];
    comm.allreduce_max(&mut nb[..1]);
    comm.allreduce_sum(&mut nb[1..]);
    Ok(RunReport {
        particles: counts,
        steps: d.sim.step,
        first,
        last,
        timings,
        frames: out.as_ref().map_or(0, |o| o.frames),
        out: opts.out.clone(),
        threads: crate::exec::num_threads(),
        interrupted,
        neighbours: crate::sim::NeighbourStats {
            evaluations: nb[0] as u64,
            entries: nb[1] as u64,
            members: nb[2] as u64,
            max_row: d.sim.neighbour_stats.max_row,
            inside: nb[3] as u64,
        },
        gauges: gauges.map(|g| g.peaks()).unwrap_or_default(),
        memory: None,
    })
}
