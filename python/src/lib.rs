//! The native part of the `pdsph` Python package: [`pdsph::session::Session`] and
//! [`pdsph::run::run_case`] behind a small pyo3 interface. The Python side (`pysrc/pdsph`)
//! wraps it in typed classes, NumPy arrays and the output readers.

use pdsph::case::Case;
use pdsph::run::{run_case, RunOptions, RunReport};
use pdsph::session::{Column, Session};
use pdsph::sim::Summary;
use pyo3::create_exception;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyDict, PyList};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

create_exception!(
    _native,
    PdsphError,
    PyRuntimeError,
    "An error reported by pdsph: a bad case (the message names the file, the key and the \
     allowed range), an unreadable mesh or checkpoint, an unstable run, or output that could \
     not be written. `kind` is one of \"case\", \"invalid\", \"mesh\", \"unstable\", \"output\"."
);

/// pdsph's error as a `PdsphError` carrying its message and kind.
fn py_err(e: pdsph::Error) -> PyErr {
    let kind = match &e {
        pdsph::Error::Case { .. } => "case",
        pdsph::Error::Invalid { .. } => "invalid",
        pdsph::Error::Mesh { .. } => "mesh",
        pdsph::Error::Unstable(_) => "unstable",
        pdsph::Error::Output(_) => "output",
    };
    let err = PdsphError::new_err(e.to_string());
    Python::with_gil(|py| {
        // a failure to set the attribute leaves the message, which is what matters
        let _ = err.value(py).setattr("kind", kind);
    });
    err
}

/// The case from a file (with its directory as the base of mesh paths) or from TOML text.
fn load_case(
    path: Option<PathBuf>,
    text: Option<String>,
    name: Option<String>,
    overrides: &[String],
) -> PyResult<(Case, String)> {
    let name = name.unwrap_or_else(|| "<string>".to_string());
    match (path, text) {
        (Some(p), None) => {
            let case = Case::load(&p, overrides).map_err(py_err)?;
            Ok((case, p.display().to_string()))
        }
        (None, Some(t)) => {
            let case = Case::from_str_with(&name, &t, overrides).map_err(py_err)?;
            Ok((case, name))
        }
        _ => Err(pyo3::exceptions::PyValueError::new_err(
            "give exactly one of path and text",
        )),
    }
}

fn summary_dict<'py>(py: Python<'py>, s: &Summary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", s.step)?;
    d.set_item("time", s.time)?;
    d.set_item("kinetic", s.kinetic)?;
    d.set_item("internal", s.internal)?;
    d.set_item("stored", s.stored)?;
    d.set_item("dissipated", s.dissipated)?;
    d.set_item("total_energy", s.total_energy())?;
    d.set_item("momentum", s.momentum.to_vec())?;
    d.set_item("momentum_scale", s.momentum_scale)?;
    d.set_item("max_speed", s.max_speed)?;
    d.set_item("broken_bonds", s.broken_bonds)?;
    d.set_item("free_particles", s.free_particles)?;
    d.set_item("soil_extent", s.soil_extent)?;
    d.set_item("potential", s.potential)?;
    d.set_item("boundary_work", s.boundary_work)?;
    d.set_item("absorbed", s.absorbed)?;
    d.set_item("contact", s.contact)?;
    Ok(d)
}

const TIMING_NAMES: [&str; 7] = [
    "linklist",
    "preprocess_others",
    "initialize",
    "sph_link",
    "sph_rates",
    "pd_acceleration",
    "solve_others",
];

fn report_dict<'py>(py: Python<'py>, r: &RunReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("particles", r.particles.0)?;
    d.set_item("gas_particles", r.particles.1)?;
    d.set_item("soil_particles", r.particles.2)?;
    d.set_item("steps", r.steps)?;
    d.set_item("first", summary_dict(py, &r.first)?)?;
    d.set_item("last", summary_dict(py, &r.last)?)?;
    let t = PyDict::new(py);
    for (name, x) in TIMING_NAMES.iter().zip(r.timings.parts()) {
        t.set_item(name, x)?;
    }
    t.set_item("solve", r.timings.solve())?;
    t.set_item("total", r.timings.total())?;
    d.set_item("timings", t)?;
    d.set_item("frames", r.frames)?;
    d.set_item("out", r.out.as_ref().map(|p| p.display().to_string()))?;
    d.set_item("threads", r.threads)?;
    d.set_item("interrupted", r.interrupted)?;
    let n = PyDict::new(py);
    n.set_item("evaluations", r.neighbours.evaluations)?;
    n.set_item("entries", r.neighbours.entries)?;
    n.set_item("members", r.neighbours.members)?;
    n.set_item("max_row", r.neighbours.max_row)?;
    n.set_item("inside", r.neighbours.inside)?;
    d.set_item("neighbours", n)?;
    let gauges = PyList::empty(py);
    for pk in &r.gauges {
        let g = PyDict::new(py);
        g.set_item("gauge", &pk.gauge)?;
        g.set_item("field", pk.field.name())?;
        g.set_item("value", pk.value)?;
        g.set_item("time", pk.time)?;
        g.set_item("step", pk.step)?;
        gauges.append(g)?;
    }
    d.set_item("gauges", gauges)?;
    Ok(d)
}

/// Runs a case end to end as `pdsph run` does, with the GIL released; returns the report
/// as a dict. Ctrl-C stops the run after the current step (writing the checkpoint when
/// there is an output directory) and raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (path=None, text=None, name=None, overrides=Vec::new(), out=None,
    final_csv=None, threads=None, steps=None, checkpoint_every=None, restart=None,
    overwrite=false, restart_with_changes=false))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    text: Option<String>,
    name: Option<String>,
    overrides: Vec<String>,
    out: Option<PathBuf>,
    final_csv: Option<PathBuf>,
    threads: Option<usize>,
    steps: Option<u64>,
    checkpoint_every: Option<u64>,
    restart: Option<PathBuf>,
    overwrite: bool,
    restart_with_changes: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (case, file) = load_case(path, text, name, &overrides)?;
    let stop = Arc::new(AtomicBool::new(false));
    let opts = RunOptions {
        out,
        final_csv,
        threads,
        max_steps: steps,
        checkpoint_every,
        restart,
        stop: Some(stop.clone()),
        overwrite,
        restart_with_changes,
        ..RunOptions::default()
    };
    // the run goes on a thread of its own; this one (Python's main thread, where signal
    // handlers run) waits without the GIL and looks for Ctrl-C every 20 ms
    let (report, signal) = std::thread::scope(|scope| {
        let handle = scope.spawn(|| run_case(&case, &file, &opts, &mut |_| {}));
        let mut signal = None;
        while !handle.is_finished() {
            py.allow_threads(|| std::thread::sleep(std::time::Duration::from_millis(20)));
            if signal.is_none() {
                if let Err(e) = py.check_signals() {
                    signal = Some(e);
                    stop.store(true, Ordering::Relaxed);
                }
            }
        }
        (handle.join(), signal)
    });
    let report = match report {
        Ok(r) => r,
        Err(_) => {
            return Err(PyRuntimeError::new_err(
                "pdsph panicked during the run (a bug)",
            ))
        }
    };
    if let Some(e) = signal {
        return Err(e);
    }
    report_dict(py, &report.map_err(py_err)?)
}

/// A case's simulation, stepped from Python (`pdsph.Simulation` wraps it).
#[pyclass(module = "pdsph._native", name = "Session")]
struct PySession {
    inner: Mutex<Session>,
}

impl PySession {
    fn lock(&self) -> std::sync::MutexGuard<'_, Session> {
        // a panic inside pdsph while holding the lock is a bug; its state is kept as it was
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PySession {
    /// Sets up a case from a file or TOML text, optionally restarted from a checkpoint.
    #[new]
    #[pyo3(signature = (path=None, text=None, name=None, overrides=Vec::new(),
        threads=None, restart=None))]
    fn new(
        py: Python<'_>,
        path: Option<PathBuf>,
        text: Option<String>,
        name: Option<String>,
        overrides: Vec<String>,
        threads: Option<usize>,
        restart: Option<PathBuf>,
    ) -> PyResult<Self> {
        let (case, file) = load_case(path, text, name, &overrides)?;
        let s = py
            .allow_threads(|| match &restart {
                Some(ck) => Session::restart(case, &file, threads, ck),
                None => Session::new(case, &file, threads),
            })
            .map_err(py_err)?;
        Ok(PySession {
            inner: Mutex::new(s),
        })
    }

    /// Takes `n` steps (the GIL released; Ctrl-C is noticed between steps).
    fn step(&self, py: Python<'_>, n: u64) -> PyResult<()> {
        for _ in 0..n {
            py.allow_threads(|| self.lock().step(1)).map_err(py_err)?;
            py.check_signals()?;
        }
        Ok(())
    }

    /// Steps until `t` (within half a step).
    fn run_until(&self, py: Python<'_>, t: f64) -> PyResult<()> {
        while !self.lock().reached(t) {
            py.allow_threads(|| self.lock().step(1)).map_err(py_err)?;
            py.check_signals()?;
        }
        Ok(())
    }

    /// Current time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.lock().sim().time()
    }

    /// The case's end time (s).
    #[getter]
    fn end_time(&self) -> f64 {
        self.lock().end_time()
    }

    /// Steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.lock().sim().steps()
    }

    /// Current time step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.lock().sim().dt()
    }

    /// The dimension (1, 2 or 3).
    #[getter]
    fn dimension(&self) -> usize {
        self.lock().sim().dimension()
    }

    /// `"f32"` or `"f64"`.
    #[getter]
    fn precision(&self) -> &'static str {
        self.lock().sim().precision()
    }

    /// Number of particles.
    #[getter]
    fn particles(&self) -> usize {
        self.lock().sim().len()
    }

    /// Threads the loops run on.
    #[getter]
    fn threads(&self) -> usize {
        self.lock().threads()
    }

    /// The case's name in messages (its path, or the name given with the text).
    #[getter]
    fn file(&self) -> String {
        self.lock().file().to_string()
    }

    /// Global sums of the current state as a dict.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = py.allow_threads(|| self.lock().summary());
        summary_dict(py, &s)
    }

    /// The final-CSV columns as a list of (name, dtype, little-endian bytes), in particle-id
    /// order: `"<i8"` for `id` and `kind`, `"<f8"` for the others.
    fn columns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let cols = py.allow_threads(|| self.lock().columns());
        let list = PyList::empty(py);
        for (name, c) in cols {
            let (dtype, bytes): (&str, Vec<u8>) = match c {
                Column::Int(v) => ("<i8", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                Column::Real(v) => ("<f8", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
            };
            list.append((name, dtype, PyByteArray::new(py, &bytes)))?;
        }
        Ok(list)
    }

    /// Writes a VTK frame into `dir` and returns the frame's path.
    fn write_frame(&self, py: Python<'_>, dir: PathBuf) -> PyResult<PathBuf> {
        py.allow_threads(|| self.lock().write_frame(&dir))
            .map_err(py_err)
    }

    /// Writes a checkpoint.
    fn checkpoint(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.allow_threads(|| self.lock().checkpoint(&path))
            .map_err(py_err)
    }

    /// Writes the final CSV of the current state (as `pdsph run --final-csv`).
    fn write_final_csv(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.allow_threads(|| self.lock().write_final_csv(Path::new(&path)))
            .map_err(py_err)
    }
}

/// The Sedov–Taylor shock radius R = ξ₀ (E t²/ρ)^{1/(D+2)} for γ = 1.4
/// ([`pdsph::exact::sedov_radius`]); NaN outside D = 2, 3.
#[pyfunction]
fn sedov_radius(dim: usize, energy: f64, rho: f64, t: f64) -> f64 {
    pdsph::exact::sedov_radius(dim, energy, rho, t)
}

/// The native module `pdsph._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PdsphError", m.py().get_type::<PdsphError>())?;
    m.add("FINAL_CSV_HEADER", pdsph::output::FINAL_CSV_HEADER)?;
    m.add("SUMMARY_HEADER", pdsph::output::SUMMARY_HEADER)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<PySession>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sedov_radius, m)?)?;
    Ok(())
}
