//! Running a case end to end: set-up, the time loop with output frames, the final CSV and
//! the timing breakdown. Dispatches the case's dimension and precision to the generic
//! [`Simulation`].

use crate::case::Case;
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
}

/// Runs a case (`file` names it in messages).
pub fn run_case(
    case: &Case,
    file: &str,
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunReport> {
    if let Some(s) = case.parallel.schedule {
        crate::exec::set_schedule(s);
    }
    crate::exec::with_threads(opts.threads, || {
        crate::dispatch_case!(case, |T, D| run_generic::<T, D>(case, file, opts, progress))
    })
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
    let mut last_frame_step = 0;
    let mut next_frame = if interval > 0.0 {
        interval
    } else {
        f64::INFINITY
    };
    if let Some(ck) = &opts.restart {
        let st = sim.restore_checkpoint(ck)?;
        restart_changes(&st, &record, opts, ck, sim.step, sim.time)?;
        if let Some(o) = out.as_mut() {
            o.resume(&st);
        }
        next_frame = st.next_frame;
        last_frame_step = st.last_frame_step;
        log::info!(
            "{}: restarted at step {} (t = {:.6e} s)",
            ck.display(),
            sim.step,
            sim.time
        );
    } else if let Some(o) = out.as_mut() {
        o.write_frame(&sim)?;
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
    let ckpt_path = opts.out.as_ref().map(|d| d.join("checkpoint.ckpt"));
    let mut last_good: Option<Vec<u8>> = match (out.as_ref(), opts.restart.is_none()) {
        (Some(o), true) => Some(sim.checkpoint_bytes(&o.state(next_frame, 0))),
        _ => None,
    };
    let mut interrupted = false;
    let total_steps = ((end / sim.dt.to_f64()).round() as u64).max(1);
    let max_steps = opts.max_steps.unwrap_or(u64::MAX);
    let result = (|| -> Result<()> {
        while sim.time + 0.5 * sim.dt.to_f64() < end && sim.step < max_steps {
            sim.step()?;
            let mut sw = Stopwatch::start();
            if sim.time + 0.5 * sim.dt.to_f64() >= next_frame {
                if let Some(o) = out.as_mut() {
                    o.write_frame(&sim)?;
                    last_frame_step = sim.step;
                }
                while next_frame <= sim.time + 0.5 * sim.dt.to_f64() {
                    next_frame += interval;
                }
                // the state of the last good frame, written as the checkpoint if a later step
                // goes unstable
                if let (Some(o), true) = (out.as_ref(), last_frame_step == sim.step) {
                    last_good = Some(sim.checkpoint_bytes(&o.state(next_frame, last_frame_step)));
                }
            }
            let stop = opts
                .stop
                .as_ref()
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed));
            let due = opts
                .checkpoint_every
                .is_some_and(|k| k > 0 && sim.step % k == 0);
            if due || stop {
                if let (Some(path), Some(o)) = (&ckpt_path, out.as_ref()) {
                    sim.write_checkpoint(path, &o.state(next_frame, last_frame_step))?;
                }
            }
            sw.lap(&mut sim.timings.solve_others);
            if stop {
                interrupted = true;
                log::info!(
                    "interrupted at step {} (t = {:.6e} s): checkpoint written",
                    sim.step,
                    sim.time
                );
                break;
            }
            progress(Progress {
                step: sim.step,
                total_steps,
                time: sim.time,
                end,
            });
        }
        Ok(())
    })();
    if let Err(e) = result {
        // the last good frame (and checkpoint, if any) is already on disk; add the failed
        // state for diagnosis and the timing breakdown, and stop
        if let Some(o) = out.as_ref() {
            if matches!(e, Error::Unstable(_)) {
                let _ = o.write_failed(&sim);
                if let (Some(bytes), Some(path)) = (&last_good, &ckpt_path) {
                    let _ = crate::io::write_atomic(path, |w| w.write_all(bytes));
                    log::info!(
                        "checkpoint of the last good frame written to {}",
                        path.display()
                    );
                }
            }
            let _ = o.write_timings(&sim.timings);
        }
        return Err(e);
    }
    let mut sw = Stopwatch::start();
    if let Some(o) = out.as_mut() {
        if last_frame_step != sim.step && !interrupted {
            o.write_frame(&sim)?;
        }
    }
    if let Some(path) = &opts.final_csv {
        write_final_csv(&sim, path)?;
    }
    sw.lap(&mut sim.timings.solve_others);
    if let Some(o) = out.as_ref() {
        o.write_timings(&sim.timings)?;
    }
    let p = &sim.particles;
    Ok(RunReport {
        particles: (
            p.len(),
            p.count(crate::Kind::Gas),
            p.count(crate::Kind::Soil),
        ),
        steps: sim.step,
        first,
        last: sim.summary(),
        timings: sim.timings,
        frames: out.as_ref().map(|o| o.frames).unwrap_or(0),
        out: opts.out.clone(),
        threads: crate::exec::num_threads(),
        interrupted,
        neighbours: sim.neighbour_stats,
    })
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
