//! The time loop of a run, shared by the single-process run ([`crate::run::run_case`]) and
//! each rank of a distributed one ([`crate::dist::run_distributed`]): the frame schedule,
//! the state of the last good frame (written as the checkpoint when a later step goes
//! unstable), the checkpoint cadence, the stop flag, the progress reports and the frame of
//! the final state. What differs between the two (how a step, a frame and a checkpoint are
//! made) is behind [`Stepper`].

use crate::checkpoint::OutputState;
use crate::error::Result;
use crate::run::{Progress, RunOptions};
use crate::timing::Stopwatch;
use std::path::Path;

/// When frames are written: every `interval` of simulated time, the frame taken after the
/// first step that reaches (within half a step) the next frame time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FrameSchedule {
    /// Time between frames (≤ 0: no frames but the first and the last).
    pub interval: f64,
    /// Time of the next frame.
    pub next: f64,
    /// Step of the last frame written.
    pub last_step: u64,
}

impl FrameSchedule {
    /// The schedule of a run starting at time 0 (its first frame written at step 0).
    pub fn new(interval: f64) -> Self {
        FrameSchedule {
            interval,
            next: if interval > 0.0 {
                interval
            } else {
                f64::INFINITY
            },
            last_step: 0,
        }
    }

    /// The schedule a checkpoint recorded.
    pub fn resumed(interval: f64, st: &OutputState) -> Self {
        FrameSchedule {
            interval,
            next: st.next_frame,
            last_step: st.last_frame_step,
        }
    }

    /// Whether a frame is due at `time` (steps of `dt`).
    pub fn due(&self, time: f64, dt: f64) -> bool {
        time + 0.5 * dt >= self.next
    }

    /// Moves the next frame time past `time` (within half a step).
    pub fn pass(&mut self, time: f64, dt: f64) {
        while self.next <= time + 0.5 * dt {
            self.next += self.interval;
        }
    }
}

/// One run as the driver sees it: a single-process simulation, or one rank's part of a
/// distributed one (then every method is called on every rank at the same step, and the
/// collective ones communicate).
pub(crate) trait Stepper {
    /// (step, time, dt) of the current state.
    fn clock(&self) -> (u64, f64, f64);
    /// Whether the run writes an output directory.
    fn has_output(&self) -> bool;
    /// Whether this process reports progress and log messages (rank 0).
    fn is_root(&self) -> bool;
    /// One time step.
    fn step(&mut self) -> Result<()>;
    /// Writes a frame of the current state (only called with an output directory).
    fn write_frame(&mut self) -> Result<()>;
    /// The checkpoint bookkeeping of the output directory for `sched`.
    fn output_state(&self, sched: &FrameSchedule) -> OutputState;
    /// Keeps the current state, with its bookkeeping `st`, as the last good one.
    fn keep_good(&mut self, st: OutputState);
    /// Writes a checkpoint of the current state to `path`.
    fn write_checkpoint(&mut self, path: &Path, st: &OutputState) -> Result<()>;
    /// Whether the stop flag is seen (on any rank: every rank stops after the same step).
    fn stop_seen(&self, set: bool) -> bool;
    /// The time spent outside the solver's own categories (Solve — Others).
    fn solve_others(&mut self) -> &mut f64;
}

/// Runs the time loop of `s` until the end time or `opts.max_steps`, then writes the frame
/// of the final state (when it is not the last frame written). `restarted`: the state came
/// from a checkpoint (its first frame is already written). Returns whether the stop flag
/// interrupted the run. On an error the error is returned at once, the output left as the
/// last step that went well wrote it.
pub(crate) fn drive<S: Stepper>(
    s: &mut S,
    sched: &mut FrameSchedule,
    opts: &RunOptions,
    end: f64,
    restarted: bool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<bool> {
    let ckpt = opts.out.as_ref().map(|d| d.join("checkpoint.ckpt"));
    if s.has_output() && !restarted {
        let st = s.output_state(sched);
        s.keep_good(st);
    }
    let (_, _, dt) = s.clock();
    let total_steps = ((end / dt).round() as u64).max(1);
    let max_steps = opts.max_steps.unwrap_or(u64::MAX);
    let mut interrupted = false;
    loop {
        let (step, time, dt) = s.clock();
        if !(time + 0.5 * dt < end && step < max_steps) {
            break;
        }
        s.step()?;
        let (step, time, dt) = s.clock();
        let mut sw = Stopwatch::start();
        if sched.due(time, dt) {
            if s.has_output() {
                s.write_frame()?;
                sched.last_step = step;
            }
            sched.pass(time, dt);
            if s.has_output() && sched.last_step == step {
                let st = s.output_state(sched);
                s.keep_good(st);
            }
        }
        let set = opts
            .stop
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed));
        let stop = opts.stop.is_some() && s.stop_seen(set);
        let due = opts
            .checkpoint_every
            .is_some_and(|k| k > 0 && step % k == 0);
        if due || stop {
            if let (Some(path), true) = (&ckpt, s.has_output()) {
                let st = s.output_state(sched);
                s.write_checkpoint(path, &st)?;
            }
        }
        sw.lap(s.solve_others());
        if stop {
            interrupted = true;
            if s.is_root() {
                log::info!("interrupted at step {step} (t = {time:.6e} s): checkpoint written");
            }
            break;
        }
        if s.is_root() {
            progress(Progress {
                step,
                total_steps,
                time,
                end,
            });
        }
    }
    let (step, _, _) = s.clock();
    if s.has_output() && sched.last_step != step && !interrupted {
        let mut sw = Stopwatch::start();
        s.write_frame()?;
        sw.lap(s.solve_others());
    }
    Ok(interrupted)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stepper that only counts: the frames, checkpoints and stops the driver asks for.
    struct Count {
        step: u64,
        dt: f64,
        frames: Vec<u64>,
        checkpoints: Vec<u64>,
        good: Vec<u64>,
        stop_at: u64,
        others: f64,
    }

    impl Stepper for Count {
        fn clock(&self) -> (u64, f64, f64) {
            (self.step, self.step as f64 * self.dt, self.dt)
        }
        fn has_output(&self) -> bool {
            true
        }
        fn is_root(&self) -> bool {
            true
        }
        fn step(&mut self) -> Result<()> {
            self.step += 1;
            Ok(())
        }
        fn write_frame(&mut self) -> Result<()> {
            self.frames.push(self.step);
            Ok(())
        }
        fn output_state(&self, sched: &FrameSchedule) -> OutputState {
            OutputState {
                next_frame: sched.next,
                last_frame_step: sched.last_step,
                ..Default::default()
            }
        }
        fn keep_good(&mut self, st: OutputState) {
            self.good.push(st.last_frame_step);
        }
        fn write_checkpoint(&mut self, _: &Path, _: &OutputState) -> Result<()> {
            self.checkpoints.push(self.step);
            Ok(())
        }
        fn stop_seen(&self, _: bool) -> bool {
            self.step == self.stop_at
        }
        fn solve_others(&mut self) -> &mut f64 {
            &mut self.others
        }
    }

    #[test]
    fn frames_follow_the_interval_checkpoints_the_cadence_and_a_stop_ends_the_loop() {
        // dt = 0.25, frames every 1.0 (each 4th step), end 2.6: a step is taken while
        // t + dt/2 < 2.6, so the last one starts at t = 2.25 and ends at 2.5 (step 10)
        let mut c = Count {
            step: 0,
            dt: 0.25,
            frames: Vec::new(),
            checkpoints: Vec::new(),
            good: Vec::new(),
            stop_at: u64::MAX,
            others: 0.0,
        };
        let opts = RunOptions {
            out: Some("unused".into()),
            checkpoint_every: Some(3),
            ..Default::default()
        };
        let mut sched = FrameSchedule::new(1.0);
        let stopped = drive(&mut c, &mut sched, &opts, 2.6, false, &mut |_| {}).unwrap();
        assert!(!stopped);
        assert_eq!(c.step, 10);
        // frames at t = 1 and 2, then the final state's
        assert_eq!(c.frames, vec![4, 8, 10]);
        assert_eq!(c.good, vec![0, 4, 8]);
        assert_eq!(c.checkpoints, vec![3, 6, 9]);
        assert_eq!(sched.next, 3.0);
        // a stop at step 5: a checkpoint there, no final frame
        let mut c = Count {
            step: 0,
            frames: Vec::new(),
            checkpoints: Vec::new(),
            good: Vec::new(),
            stop_at: 5,
            ..c
        };
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let opts = RunOptions {
            stop: Some(flag),
            ..opts
        };
        let mut sched = FrameSchedule::new(1.0);
        assert!(drive(&mut c, &mut sched, &opts, 2.6, false, &mut |_| {}).unwrap());
        assert_eq!((c.step, c.frames, c.checkpoints), (5, vec![4], vec![3, 5]));
    }
}
