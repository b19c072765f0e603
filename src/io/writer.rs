//! Frames encoded and written off the solver's thread.
//!
//! A frame's data are copied out of the simulation on the solver's thread ([`super::frames::frame`]),
//! then compressed and written by one background thread while the solver steps on. The
//! writer holds at most one job: [`BackgroundWriter::submit`] first waits for the previous
//! job, so a run never holds more than one frame's copy, and the files of frame k are on
//! disk (or its error is known) before frame k + 1 is copied out. Jobs run in submission
//! order and write through [`super::write_atomic`], so a crash still never leaves a
//! half-written file and `series.pvd` never names a frame that is not complete.
//!
//! A job's error is returned by the next [`BackgroundWriter::submit`] or
//! [`BackgroundWriter::wait`]; dropping the writer waits for the job in flight (a run that
//! stops, by an error or Ctrl-C, keeps its last frame).

use crate::error::{Error, Result};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::Instant;

/// One frame's writes, run on the writer thread.
pub type Job = Box<dyn FnOnce() -> Result<()> + Send>;

/// The writer thread's end of the job queue.
struct Thread {
    jobs: SyncSender<Job>,
    /// Each job's result and the seconds it took.
    done: Receiver<(Result<()>, f64)>,
    handle: JoinHandle<()>,
}

/// A background thread that runs one write job at a time, in order.
#[derive(Default)]
pub struct BackgroundWriter {
    /// Started at the first job.
    thread: Option<Thread>,
    /// A job was submitted and its result not yet received.
    in_flight: bool,
    /// Seconds the jobs took on the writer thread, summed over the jobs finished.
    seconds: f64,
}

impl BackgroundWriter {
    /// A writer whose thread starts with its first job.
    pub fn new() -> Self {
        Self::default()
    }

    /// Waits for the job in flight, if any, and returns its result.
    pub fn wait(&mut self) -> Result<()> {
        if !std::mem::take(&mut self.in_flight) {
            return Ok(());
        }
        let Some(t) = self.thread.as_ref() else {
            return Ok(());
        };
        match t.done.recv() {
            Ok((r, s)) => {
                self.seconds += s;
                r
            }
            Err(_) => Err(Error::Output(
                "the frame writer thread stopped before finishing its frame".into(),
            )),
        }
    }

    /// Waits for the previous job (returning its error, if it failed, without running
    /// `job`), then hands `job` to the writer thread. Where no thread can be started, the
    /// job runs here.
    pub fn submit(&mut self, job: Job) -> Result<()> {
        self.wait()?;
        if self.thread.is_none() {
            match spawn() {
                Ok(t) => self.thread = Some(t),
                Err(e) => {
                    log::warn!(
                        "no frame writer thread ({e}): frames are written on the solver's thread"
                    );
                    let t0 = Instant::now();
                    let r = job();
                    self.seconds += t0.elapsed().as_secs_f64();
                    return r;
                }
            }
        }
        let t = self.thread.as_ref().expect("started above");
        match t.jobs.send(job) {
            Ok(()) => {
                self.in_flight = true;
                Ok(())
            }
            Err(std::sync::mpsc::SendError(job)) => {
                // the thread is gone (it cannot panic past a job, but be safe): write here
                self.thread = None;
                job()
            }
        }
    }

    /// Seconds the finished jobs took on the writer thread.
    pub fn seconds(&self) -> f64 {
        self.seconds
    }
}

impl Drop for BackgroundWriter {
    /// Waits for the job in flight (its error is logged: the run has already returned).
    fn drop(&mut self) {
        if let Err(e) = self.wait() {
            log::error!("{e}");
        }
        if let Some(t) = self.thread.take() {
            drop(t.jobs);
            let _ = t.handle.join();
        }
    }
}

fn spawn() -> std::io::Result<Thread> {
    let (jobs, rx) = sync_channel::<Job>(1);
    let (tx, done) = sync_channel(1);
    let handle = std::thread::Builder::new()
        .name("pdsph-frames".into())
        .spawn(move || {
            for job in rx {
                let t0 = Instant::now();
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job))
                    .unwrap_or_else(|_| Err(Error::Output("the frame writer panicked".into())));
                if tx.send((r, t0.elapsed().as_secs_f64())).is_err() {
                    break;
                }
            }
        })?;
    Ok(Thread { jobs, done, handle })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[test]
    fn jobs_run_in_order_one_at_a_time_and_errors_reach_the_next_call() {
        let log = Arc::new(Mutex::new(Vec::new()));
        let mut w = BackgroundWriter::new();
        for k in 0..5 {
            let log = log.clone();
            w.submit(Box::new(move || {
                // the previous job has finished before this one starts
                let mut l = log.lock().unwrap();
                assert_eq!(l.len(), k);
                l.push(k);
                Ok(())
            }))
            .unwrap();
        }
        w.wait().unwrap();
        assert_eq!(*log.lock().unwrap(), vec![0, 1, 2, 3, 4]);
        // a failing job: submit returns Ok, the next call returns its error and does not
        // run the next job
        w.submit(Box::new(|| Err(Error::Output("disk full".into()))))
            .unwrap();
        let ran = Arc::new(Mutex::new(false));
        let r = {
            let ran = ran.clone();
            w.submit(Box::new(move || {
                *ran.lock().unwrap() = true;
                Ok(())
            }))
        };
        assert!(matches!(r, Err(Error::Output(m)) if m == "disk full"));
        assert!(!*ran.lock().unwrap());
        // nothing is in flight after the error
        w.wait().unwrap();
        // a panicking job becomes an error, and the writer keeps working
        w.submit(Box::new(|| panic!("boom"))).unwrap();
        assert!(w.wait().is_err());
        // the writer thread's time is summed over the jobs: a job of 30 ms adds at least that
        let before = w.seconds();
        w.submit(Box::new(|| {
            std::thread::sleep(std::time::Duration::from_millis(30));
            Ok(())
        }))
        .unwrap();
        w.wait().unwrap();
        assert!(w.seconds() - before >= 0.03, "{}", w.seconds() - before);
    }

    #[test]
    fn dropping_the_writer_waits_for_the_job_in_flight() {
        let done = Arc::new(Mutex::new(false));
        {
            let mut w = BackgroundWriter::new();
            let done = done.clone();
            w.submit(Box::new(move || {
                std::thread::sleep(std::time::Duration::from_millis(50));
                *done.lock().unwrap() = true;
                Ok(())
            }))
            .unwrap();
        }
        assert!(*done.lock().unwrap());
    }
}
