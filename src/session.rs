//! A simulation driven from outside, step by step: the case's dimension and precision are
//! chosen at run time ([`DynSimulation`]), and a [`Session`] adds what a script needs
//! around it (its own thread pool, frames written on request, checkpoints and restarts).
//! This is what the Python package drives; `pdsph run` uses [`crate::run::run_case`].

use crate::case::Case;
use crate::checkpoint::OutputState;
use crate::error::{Error, Result};
use crate::io::Frame;
use crate::output::OutputDir;
use crate::real::Real;
use crate::sim::{Simulation, Summary};
use std::path::{Path, PathBuf};

/// A [`Simulation`] of one of the six precision × dimension combinations a case can ask for.
pub enum DynSimulation {
    /// `precision = "f32"`, `dimension = 1`.
    F32D1(Simulation<f32, 1>),
    /// `precision = "f64"`, `dimension = 1`.
    F64D1(Simulation<f64, 1>),
    /// `precision = "f32"`, `dimension = 2`.
    F32D2(Simulation<f32, 2>),
    /// `precision = "f64"`, `dimension = 2`.
    F64D2(Simulation<f64, 2>),
    /// `precision = "f32"`, `dimension = 3`.
    F32D3(Simulation<f32, 3>),
    /// `precision = "f64"`, `dimension = 3`.
    F64D3(Simulation<f64, 3>),
}

macro_rules! from_simulation {
    ($($v:ident: $t:ty, $d:literal;)+) => {
        $(impl From<Simulation<$t, $d>> for DynSimulation {
            fn from(s: Simulation<$t, $d>) -> Self {
                DynSimulation::$v(s)
            }
        })+
    };
}

from_simulation! {
    F32D1: f32, 1;
    F64D1: f64, 1;
    F32D2: f32, 2;
    F64D2: f64, 2;
    F32D3: f32, 3;
    F64D3: f64, 3;
}

/// Runs `$body` with `$s` bound to the inner simulation, whatever its type.
macro_rules! each {
    ($self:expr, $s:ident => $body:expr) => {
        match $self {
            DynSimulation::F32D1($s) => $body,
            DynSimulation::F64D1($s) => $body,
            DynSimulation::F32D2($s) => $body,
            DynSimulation::F64D2($s) => $body,
            DynSimulation::F32D3($s) => $body,
            DynSimulation::F64D3($s) => $body,
        }
    };
}

/// One column of [`DynSimulation::columns`].
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// Integer values (`id`, `kind`).
    Int(Vec<i64>),
    /// Real values, as f64 (exact for both precisions).
    Real(Vec<f64>),
}

fn columns_of<T: Real, const D: usize>(sim: &Simulation<T, D>) -> Vec<(&'static str, Column)> {
    let p = &sim.particles;
    let mut rows: Vec<usize> = (0..sim.n_real()).collect();
    rows.sort_unstable_by_key(|&i| p.id[i]);
    let names: Vec<&'static str> = crate::output::FINAL_CSV_HEADER.split(',').collect();
    let mut real: Vec<Vec<f64>> = (0..crate::output::REAL_COLUMNS)
        .map(|_| Vec::with_capacity(rows.len()))
        .collect();
    for &i in &rows {
        for (c, x) in crate::output::final_csv_values(sim, i)
            .into_iter()
            .enumerate()
        {
            real[c].push(x);
        }
    }
    let mut out = vec![
        (
            names[0],
            Column::Int(rows.iter().map(|&i| p.id[i] as i64).collect()),
        ),
        (
            names[1],
            Column::Int(rows.iter().map(|&i| p.kind[i].code() as i64).collect()),
        ),
    ];
    out.extend(
        names[2..]
            .iter()
            .zip(real)
            .map(|(&n, v)| (n, Column::Real(v))),
    );
    out
}

impl DynSimulation {
    /// Sets up the simulation of a validated case (`file` names it in messages), with the
    /// same dispatch on `dimension` and `precision` as [`crate::run::run_case`].
    pub fn from_case(case: &Case, file: &str) -> Result<Self> {
        Ok(crate::dispatch_case!(case, |T, D| DynSimulation::from(
            Simulation::<T, D>::from_case(case, file)?
        )))
    }

    /// The dimension (1, 2 or 3).
    pub fn dimension(&self) -> usize {
        match self {
            DynSimulation::F32D1(_) | DynSimulation::F64D1(_) => 1,
            DynSimulation::F32D2(_) | DynSimulation::F64D2(_) => 2,
            DynSimulation::F32D3(_) | DynSimulation::F64D3(_) => 3,
        }
    }

    /// The precision, `"f32"` or `"f64"`.
    pub fn precision(&self) -> &'static str {
        match self {
            DynSimulation::F32D1(_) | DynSimulation::F32D2(_) | DynSimulation::F32D3(_) => "f32",
            _ => "f64",
        }
    }

    /// Number of the model's own particles (symmetry planes' mirror images excluded).
    pub fn len(&self) -> usize {
        each!(self, s => s.n_real())
    }

    /// `true` with no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        each!(self, s => s.step)
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        each!(self, s => s.time)
    }

    /// Current time step (s).
    pub fn dt(&self) -> f64 {
        each!(self, s => s.dt.to_f64())
    }

    /// One step ([`Simulation::step`]).
    pub fn step(&mut self) -> Result<()> {
        each!(self, s => s.step())
    }

    /// Steps until `end` within half a step ([`Simulation::run_until`]).
    pub fn run_until(&mut self, end: f64) -> Result<()> {
        each!(self, s => s.run_until(end, |_| Ok(())))
    }

    /// Global sums of the current state.
    pub fn summary(&self) -> Summary {
        each!(self, s => s.summary())
    }

    /// The time spent so far, in the paper's Table 1 categories.
    pub fn timings(&self) -> crate::timing::Timings {
        each!(self, s => s.timings)
    }

    /// The columns of the final CSV ([`crate::output::FINAL_CSV_HEADER`]), in particle-id
    /// order, with exactly the values `--final-csv` prints.
    pub fn columns(&self) -> Vec<(&'static str, Column)> {
        each!(self, s => columns_of(s))
    }

    /// The fields of the current state as a VTK frame ([`crate::output::frame`]).
    pub fn frame(&self) -> Frame {
        each!(self, s => crate::output::frame(s))
    }

    /// Writes the final CSV of the current state ([`crate::output::write_final_csv`]).
    pub fn write_final_csv(&self, path: &Path) -> Result<()> {
        each!(self, s => crate::output::write_final_csv(s, path))
    }

    /// Writes a checkpoint ([`Simulation::write_checkpoint`]).
    pub fn write_checkpoint(&self, path: &Path, out: &OutputState) -> Result<()> {
        each!(self, s => s.write_checkpoint(path, out))
    }

    /// Restores a checkpoint ([`Simulation::restore_checkpoint`]).
    pub fn restore_checkpoint(&mut self, path: &Path) -> Result<OutputState> {
        each!(self, s => s.restore_checkpoint(path))
    }

    /// Appends a frame of the current state to an output directory.
    pub fn write_frame_to(&self, out: &mut OutputDir) -> Result<()> {
        each!(self, s => out.write_frame(s))
    }
}

/// The threads a [`Session`] runs its loops on: a pool of its own for a given count, rayon's
/// global pool otherwise.
struct Pool {
    #[cfg(feature = "rayon")]
    own: Option<rayon::ThreadPool>,
    /// The session's execution settings, in force for every call.
    exec: crate::exec::ExecSettings,
}

impl Pool {
    fn new(exec: crate::exec::ExecSettings) -> Result<Self> {
        let threads = exec.threads;
        #[cfg(feature = "rayon")]
        {
            let own = match threads {
                Some(n) => Some(
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(n)
                        .build()
                        .map_err(|e| Error::invalid("threads", "threads", n, e.to_string()))?,
                ),
                None => None,
            };
            Ok(Pool { own, exec })
        }
        #[cfg(not(feature = "rayon"))]
        {
            let _ = threads;
            Ok(Pool { exec })
        }
    }

    fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        let exec = self.exec;
        #[cfg(feature = "rayon")]
        if let Some(p) = &self.own {
            return p.install(move || exec.install(f));
        }
        crate::exec::with_threads(None, move || exec.install(f))
    }
}

/// The largest thread count a [`Session`] accepts.
pub const MAX_THREADS: usize = 4096;

/// A case's simulation driven step by step, with its own threads, the frames written on
/// request and checkpoints.
pub struct Session {
    sim: DynSimulation,
    case: Case,
    file: String,
    pool: Pool,
    out: Option<OutputDir>,
    last_frame_step: u64,
}

impl Session {
    /// Sets up a validated case (`file` names it in messages) on `threads` threads (rayon's
    /// default when `None`), under the case's `parallel.schedule` (the session's own
    /// execution settings, [`crate::exec::ExecSettings`]).
    pub fn new(case: Case, file: &str, threads: Option<usize>) -> Result<Self> {
        if let Some(n) = threads {
            if n == 0 || n > MAX_THREADS {
                return Err(Error::invalid(
                    file,
                    "threads",
                    n,
                    format!("must be between 1 and {MAX_THREADS}"),
                ));
            }
        }
        let exec =
            crate::exec::ExecSettings::of_run(threads, case.parallel.schedule, None, false, None);
        let pool = Pool::new(exec)?;
        let sim = pool.install(|| DynSimulation::from_case(&case, file))?;
        Ok(Session {
            sim,
            case,
            file: file.to_string(),
            pool,
            out: None,
            last_frame_step: 0,
        })
    }

    /// [`Session::new`], continued from a checkpoint written by [`Session::checkpoint`] or
    /// by `pdsph run --checkpoint-every`. The state continues bit for bit; the checkpoint's
    /// output bookkeeping (frames, summary rows) is not carried on.
    pub fn restart(case: Case, file: &str, threads: Option<usize>, path: &Path) -> Result<Self> {
        let mut s = Session::new(case, file, threads)?;
        let Session { sim, pool, .. } = &mut s;
        let st = pool.install(|| sim.restore_checkpoint(path))?;
        let now = crate::provenance::CaseRecord::of(&s.case)?;
        crate::checkpoint::check_restart(&st, &now, false, &path.display().to_string())?;
        s.last_frame_step = s.sim.steps();
        Ok(s)
    }

    /// The simulation.
    pub fn sim(&self) -> &DynSimulation {
        &self.sim
    }

    /// The case (after overrides).
    pub fn case(&self) -> &Case {
        &self.case
    }

    /// The name of the case in messages.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The case's end time (s).
    pub fn end_time(&self) -> f64 {
        self.case.time.end
    }

    /// Threads the loops run on.
    pub fn threads(&self) -> usize {
        self.pool.install(crate::exec::num_threads)
    }

    /// Takes `n` steps, whatever the end time.
    pub fn step(&mut self, n: u64) -> Result<()> {
        let Session { sim, pool, .. } = self;
        pool.install(|| (0..n).try_for_each(|_| sim.step()))
    }

    /// Steps until `t` (within half a step, as [`Simulation::run_until`]); nothing when
    /// `t` is already reached.
    pub fn run_until(&mut self, t: f64) -> Result<()> {
        let Session { sim, pool, .. } = self;
        pool.install(|| sim.run_until(t))
    }

    /// Whether [`Session::run_until`] of `t` would take no step (the time is within half a
    /// step of `t`, or past it).
    pub fn reached(&self, t: f64) -> bool {
        // written as the negation of the stepping condition so that NaN takes no step either
        !(self.sim.time() + 0.5 * self.sim.dt() < t)
    }

    /// Global sums of the current state.
    pub fn summary(&self) -> Summary {
        let Session { sim, pool, .. } = self;
        pool.install(|| sim.summary())
    }

    /// The final-CSV columns of the current state ([`DynSimulation::columns`]).
    pub fn columns(&self) -> Vec<(&'static str, Column)> {
        self.sim.columns()
    }

    /// Writes the final CSV of the current state, as `pdsph run --final-csv` does at the end.
    pub fn write_final_csv(&self, path: &Path) -> Result<()> {
        self.sim.write_final_csv(path)
    }

    /// Writes a VTK frame of the current state into `dir` (`frames/frame_NNNNNN.vtu`,
    /// with `series.pvd` and `summary.csv` rewritten) and returns its path. Successive
    /// frames into the same directory form one series; another directory starts a new one.
    pub fn write_frame(&mut self, dir: &Path) -> Result<PathBuf> {
        if self.out.as_ref().is_none_or(|o| o.path() != dir) {
            let mut o = OutputDir::create(dir, true)?;
            o.compression = self.case.output.compression;
            self.out = Some(o);
        }
        let out = self.out.as_mut().expect("set above");
        let name = format!("frames/frame_{:06}.vtu", out.frames);
        self.sim.write_frame_to(out)?;
        // the caller may read the file at once: wait for the writer thread
        out.wait()?;
        self.last_frame_step = self.sim.steps();
        Ok(dir.join(name))
    }

    /// The output bookkeeping a checkpoint carries: the series written by
    /// [`Session::write_frame`] and the time of the next frame of the case's
    /// `output.interval` (as `pdsph run` counts it), so that `pdsph run --restart` continues
    /// the frames in step.
    fn output_state(&self) -> OutputState {
        let interval = self.case.output.interval;
        let mut next = if interval > 0.0 {
            interval
        } else {
            f64::INFINITY
        };
        let now = self.sim.time() + 0.5 * self.sim.dt();
        while next <= now {
            next += interval;
        }
        let mut st = match &self.out {
            Some(o) => o.state(next, self.last_frame_step),
            None => OutputState {
                next_frame: next,
                last_frame_step: self.last_frame_step,
                ..OutputState::default()
            },
        };
        // the resolved case and its physics fingerprint, so that a restart (here or by
        // `pdsph run --restart`) with other physics is refused
        st.case = crate::provenance::CaseRecord::of(&self.case).ok();
        st
    }

    /// Writes a checkpoint of the current state (atomically) for [`Session::restart`] or
    /// `pdsph run --restart`.
    pub fn checkpoint(&self, path: &Path) -> Result<()> {
        self.sim.write_checkpoint(path, &self.output_state())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Soil under a gas charge, small enough for a unit test.
    const COUPLED: &str = r#"
version = 1
name = "session test"
dimension = 2
[time]
dt = 5e-8
end = 1e-5
[[material]]
name = "sand"
model = "drucker_prager"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
cohesion = 5e3
friction_angle = 30.0
dilation_angle = 5.0
critical_stretch = 0.02
[[material]]
name = "tnt"
model = "ideal_gas"
density = 1630.0
gamma = 1.4
energy = 4.29e6
[[region]]
material = "sand"
shape = "box"
min = [-0.01, -0.012]
max = [0.01, 0.0]
spacing = 0.001
[[region]]
material = "tnt"
shape = "box"
min = [-0.003, -0.008]
max = [0.003, -0.004]
spacing = 0.001
"#;

    fn coupled(precision: &str) -> Session {
        let case = Case::from_str_with(
            "test.toml",
            COUPLED,
            &[format!("precision=\"{precision}\"")],
        )
        .unwrap();
        Session::new(case, "test.toml", Some(1)).unwrap()
    }

    /// The columns print, with the final CSV's `{:e}`, to exactly the rows of the final
    /// CSV, for both precisions and a state with gas and stressed soil.
    #[test]
    fn columns_are_the_final_csv_values() {
        for prec in ["f64", "f32"] {
            let mut s = coupled(prec);
            s.step(3).unwrap();
            let dir =
                std::env::temp_dir().join(format!("pdsph-session-{prec}-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("final.csv");
            s.write_final_csv(&path).unwrap();
            let text = std::fs::read_to_string(&path).unwrap();
            std::fs::remove_dir_all(&dir).unwrap();
            let cols = s.columns();
            let header: Vec<&str> = cols.iter().map(|(n, _)| *n).collect();
            let mut lines = text.lines();
            assert_eq!(lines.next().unwrap(), header.join(","));
            let n = s.sim().len();
            let mut gas = 0;
            let mut stressed = 0;
            for (row, line) in lines.enumerate() {
                let cells: Vec<String> = cols
                    .iter()
                    .map(|(_, c)| match c {
                        Column::Int(v) => v[row].to_string(),
                        Column::Real(v) => format!("{:e}", v[row]),
                    })
                    .collect();
                assert_eq!(line, cells.join(","), "{prec} row {row}");
                if let (_, Column::Int(k)) = &cols[1] {
                    gas += (k[row] == 0) as usize;
                }
                if let (_, Column::Real(sxx)) = &cols[16] {
                    stressed += (sxx[row] != 0.0) as usize;
                }
            }
            assert!(
                gas > 0 && stressed > 0 && gas < n,
                "{gas} gas, {stressed} stressed"
            );
        }
    }

    /// A session checkpointed after 2 steps and restarted continues bit for bit as the one
    /// that ran on (also with another thread count).
    #[test]
    fn restart_continues_bitwise() {
        let mut a = coupled("f64");
        a.step(2).unwrap();
        let path = std::env::temp_dir().join(format!("pdsph-session-{}.ckpt", std::process::id()));
        a.checkpoint(&path).unwrap();
        a.step(3).unwrap();
        let case = a.case().clone();
        let mut b = Session::restart(case, "test.toml", Some(2), &path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(b.sim().steps(), 2);
        b.step(3).unwrap();
        assert_eq!(a.sim().steps(), b.sim().steps());
        assert_eq!(a.columns(), b.columns());
        assert_eq!(a.summary(), b.summary());
    }

    #[test]
    fn zero_threads_is_refused_naming_the_key() {
        let case = Case::from_str_with("test.toml", COUPLED, &[]).unwrap();
        let e = Session::new(case, "test.toml", Some(0))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("threads") && e.contains("between 1 and"), "{e}");
    }
}
