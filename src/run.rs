//! Running a case end to end: set-up, the time loop with output frames, the final CSV and
//! the timing breakdown. Dispatches the case's dimension and precision to the generic
//! [`Simulation`].

use crate::case::Case;
use crate::checkpoint::OutputState;
use crate::driver::{drive, FrameSchedule, Stepper};
use crate::error::{Error, Result};
use crate::output::{write_final_csv, OutputDir};
use crate::real::Real;
use crate::sim::{Simulation, Summary};
use crate::timing::{Stopwatch, Timings};
use std::path::PathBuf;

/// Options of a run that are not part of the case.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output directory (no output when `None`).
    pub out: Option<PathBuf>,
    /// Per-particle CSV of the final state.
    pub final_csv: Option<PathBuf>,
    /// Number of threads (rayon's default when `None`).
    pub threads: Option<usize>,
    /// The loops' schedule, overriding the case's `parallel.schedule`.
    pub schedule: Option<crate::exec::Schedule>,
    /// Run the loops on the serial backend (results are the same bitwise).
    pub serial: bool,
    /// Cap on the SIMD level of the kernels (default [`crate::simd::DEFAULT_CAP`]).
    pub simd: Option<crate::simd::SimdLevel>,
    /// Stop after this many steps (for benchmarks), whatever the end time.
    pub max_steps: Option<u64>,
    /// Write `checkpoint.ckpt` in the output directory every this many steps.
    pub checkpoint_every: Option<u64>,
    /// Continue from this checkpoint.
    pub restart: Option<PathBuf>,
    /// Set from outside (Ctrl-C) to finish the current step, write a checkpoint and stop.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Remove pdsph's files of an earlier run from the output directory first (otherwise a
    /// directory holding them is refused, except by a restart from a checkpoint inside it).
    pub overwrite: bool,
    /// Accept a restart whose case changes the physics of its checkpoint (recorded in
    /// `restarts.txt` of the output directory and logged as a warning).
    pub restart_with_changes: bool,
}

impl RunOptions {
    /// The execution settings of a run of `case` with these options.
    pub fn exec_settings(&self, case: &Case) -> crate::exec::ExecSettings {
        crate::exec::ExecSettings::of_run(
            self.threads,
            case.parallel.schedule,
            self.schedule,
            self.serial,
            self.simd,
        )
    }
}

/// Progress of a running case, passed to the caller's callback after every step.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps taken.
    pub step: u64,
    /// Estimated total number of steps.
    pub total_steps: u64,
    /// Current time (s).
    pub time: f64,
    /// End time (s).
    pub end: f64,
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// Particles (total, gas, soil).
    pub particles: (usize, usize, usize),
    /// Steps taken.
    pub steps: u64,
    /// First and last summary.
    pub first: Summary,
    /// Last summary.
    pub last: Summary,
    /// Timing breakdown.
    pub timings: Timings,
    /// Frames written.
    pub frames: usize,
    /// The output directory.
    pub out: Option<PathBuf>,
    /// Threads used.
    pub threads: usize,
    /// The run was interrupted (stop flag) and checkpointed before its end time.
    pub interrupted: bool,
    /// SPH neighbour statistics of the run.
    pub neighbours: crate::sim::NeighbourStats,
    /// Each gauge's peak of every field it records (empty without gauges).
    pub gauges: Vec<crate::gauge::GaugePeak>,
    /// What the solver's structures held at the end (single-process runs; `None` on ranks).
    pub memory: Option<crate::sim::Footprint>,
}

/// Runs a case (`file` names it in messages).
pub fn run_case(
    case: &Case,
    file: &str,
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunReport> {
    opts.exec_settings(case)
        .run(|| crate::dispatch_case!(case, |T, D| run_generic::<T, D>(case, file, opts, progress)))
}

fn run_generic<T: Real, const D: usize>(
    case: &Case,
    file: &str,
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunReport> {
    let mut sw = Stopwatch::start();
    let record = crate::provenance::CaseRecord::of(case)?;
    let mut out = match &opts.out {
        Some(d) => {
            crate::output::prepare_dir(d, opts.overwrite, opts.restart.as_deref())?;
            let mut o = OutputDir::create(d, case.output.vtk)?;
            o.case = Some(record.clone());
            o.compression = case.output.compression;
            Some(o)
        }
        None => None,
    };
    let mut pre = 0.0;
    sw.lap(&mut pre);
    let mut sim = Simulation::<T, D>::from_case(case, file)?;
    let mut timings = sim.timings;
    timings.preprocess_others += pre;
    sim.timings = timings;
    log::info!(
        "{}: {} particles ({} gas, {} soil), D = {}, {}, dt = {:.3e} s, end = {:.3e} s, {} threads",
        file,
        sim.len(),
        sim.particles.count(crate::Kind::Gas),
        sim.particles.count(crate::Kind::Soil),
        D,
        T::NAME,
        sim.dt.to_f64(),
        case.time.end,
        crate::exec::num_threads()
    );
    let first = sim.summary();
    let end = case.time.end;
    let interval = case.output.interval;
    let mut sw = Stopwatch::start();
    let mut sched = FrameSchedule::new(interval);
    let mut gauges = crate::gauge::Gauges::of_case(case);
    if let Some(g) = gauges.as_mut() {
        g.start_single(&sim, file)?;
    }
    if let Some(ck) = &opts.restart {
        let st = sim.restore_checkpoint(ck)?;
        restart_changes(&st, &record, opts, ck, sim.step, sim.time)?;
        if let Some(g) = gauges.as_mut() {
            if !crate::gauge::resume_or_warn(g, &st, ck)? {
                g.sample_single(&sim)?;
            }
        }
        if let Some(o) = out.as_mut() {
            o.resume(&st);
        }
        sched = FrameSchedule::resumed(interval, &st);
        log::info!(
            "{}: restarted at step {} (t = {:.6e} s)",
            ck.display(),
            sim.step,
            sim.time
        );
    } else {
        if let Some(g) = gauges.as_mut() {
            g.sample_single(&sim)?;
        }
        if let Some(o) = out.as_mut() {
            o.write_frame(&sim)?;
            if let Some(g) = gauges.as_ref() {
                g.write_csv(o.path())?;
            }
        }
    }
    if let Some(d) = &opts.out {
        crate::output::write_case_toml(d, case, file)?;
    }
    let first = if opts.restart.is_some() {
        sim.summary()
    } else {
        first
    };
    sw.lap(&mut sim.timings.solve_others);
    let mut run = Single {
        sim,
        out,
        last_good: None,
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
    let Single {
        mut sim,
        out,
        gauges,
        ..
    } = run;
    let mut gauges = gauges;
    if let Some(g) = gauges.as_mut() {
        if !interrupted && !g.sampled(sim.step) {
            g.sample_single(&sim)?;
        }
        if let Some(o) = out.as_ref() {
            g.write_csv(o.path())?;
        }
    }
    let mut sw = Stopwatch::start();
    if let Some(path) = &opts.final_csv {
        write_final_csv(&sim, path)?;
    }
    sw.lap(&mut sim.timings.solve_others);
    if let Some(o) = out.as_ref() {
        o.write_timings(&sim.timings)?;
    }
    let memory = sim.footprint();
    log::debug!("memory: {}", memory.line());
    let p = &sim.particles;
    let own = |k: crate::Kind| p.kind[..sim.n_real()].iter().filter(|&&x| x == k).count();
    Ok(RunReport {
        particles: (sim.n_real(), own(crate::Kind::Gas), own(crate::Kind::Soil)),
        steps: sim.step,
        first,
        last: sim.summary(),
        timings: sim.timings,
        frames: out.as_ref().map(|o| o.frames).unwrap_or(0),
        out: opts.out.clone(),
        threads: crate::exec::num_threads(),
        interrupted,
        neighbours: sim.neighbour_stats,
        gauges: gauges.map(|g| g.peaks()).unwrap_or_default(),
        memory: Some(memory),
    })
}

/// A single-process run as the driver steps it.
struct Single<T: Real, const D: usize> {
    sim: Simulation<T, D>,
    out: Option<OutputDir>,
    /// The checkpoint of the last good frame.
    last_good: Option<Vec<u8>>,
    /// The run's gauges (`None` without any).
    gauges: Option<crate::gauge::Gauges>,
}

impl<T: Real, const D: usize> Single<T, D> {
    /// The end of the driven run: on an error, the last good frame (and checkpoint, if any)
    /// is already on disk; the failed state is added for diagnosis with the checkpoint of
    /// the last good frame and the timing breakdown, and the error returned.
    /// Waits for the frames still being written first (their time counts as Solve —
    /// Others).
    fn finish(&mut self, result: Result<bool>) -> Result<bool> {
        let mut sw = Stopwatch::start();
        let written = self.out.as_mut().map_or(Ok(()), |o| o.wait());
        sw.lap(&mut self.sim.timings.solve_others);
        if let Some(o) = self.out.as_ref() {
            log::debug!(
                "frames: {:.3} s encoding and writing on the writer thread",
                o.writer_seconds()
            );
        }
        let e = match (result, written) {
            (Ok(interrupted), Ok(())) => return Ok(interrupted),
            (Err(e), _) | (Ok(_), Err(e)) => e,
        };
        if let Some(o) = self.out.as_mut() {
            if matches!(e, Error::Unstable(_)) {
                let _ = o.write_failed(&self.sim);
                let path = o.path().join("checkpoint.ckpt");
                if let Some(bytes) = &self.last_good {
                    let _ = crate::io::write_atomic(&path, |w| w.write_all(bytes));
                    log::info!(
                        "checkpoint of the last good frame written to {}",
                        path.display()
                    );
                }
            }
            let _ = o.write_timings(&self.sim.timings);
        }
        Err(e)
    }
}

impl<T: Real, const D: usize> Stepper for Single<T, D> {
    fn clock(&self) -> (u64, f64, f64) {
        (self.sim.step, self.sim.time, self.sim.dt.to_f64())
    }
    fn has_output(&self) -> bool {
        self.out.is_some()
    }
    fn is_root(&self) -> bool {
        true
    }
    fn step(&mut self) -> Result<()> {
        self.sim.step()?;
        match self.gauges.as_mut() {
            Some(g) if g.due(self.sim.step) => g.sample_single(&self.sim),
            _ => Ok(()),
        }
    }
    fn write_frame(&mut self) -> Result<()> {
        match self.out.as_mut() {
            Some(o) => {
                o.write_frame(&self.sim)?;
                match self.gauges.as_ref() {
                    Some(g) => g.write_csv(o.path()),
                    None => Ok(()),
                }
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
        self.last_good = Some(self.sim.checkpoint_bytes(&st));
    }
    fn write_checkpoint(&mut self, path: &std::path::Path, st: &OutputState) -> Result<()> {
        // the checkpoint names the frames written so far: they are on disk first
        if let Some(o) = self.out.as_mut() {
            o.wait()?;
        }
        self.sim.write_checkpoint(path, st)
    }
    fn stop_seen(&self, set: bool) -> bool {
        set
    }
    fn solve_others(&mut self) -> &mut f64 {
        &mut self.sim.timings.solve_others
    }
}

/// Checks a restart's case against its checkpoint's ([`crate::checkpoint::check_restart`]);
/// accepted changes are logged as warnings and recorded in the output directory.
pub(crate) fn restart_changes(
    st: &crate::checkpoint::OutputState,
    record: &crate::provenance::CaseRecord,
    opts: &RunOptions,
    ck: &std::path::Path,
    step: u64,
    time: f64,
) -> Result<()> {
    let changes = crate::checkpoint::check_restart(
        st,
        record,
        opts.restart_with_changes,
        &ck.display().to_string(),
    )?;
    for c in &changes {
        log::warn!("restart with changed physics (--restart-with-changes): {c}");
    }
    if let (Some(d), false) = (&opts.out, changes.is_empty()) {
        crate::output::record_restart_changes(d, ck, step, time, &changes)?;
    }
    Ok(())
}

/// Loads a case file with overrides and runs it.
pub fn run_file(
    path: &std::path::Path,
    overrides: &[String],
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunReport> {
    let case = Case::load(path, overrides)?;
    run_case(&case, &path.display().to_string(), opts, progress)
}

impl From<crate::io::OutputError> for Error {
    fn from(e: crate::io::OutputError) -> Self {
        Error::Output(e.to_string())
    }
}
