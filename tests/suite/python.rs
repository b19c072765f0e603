//! The Python package (`python/`): built with maturin into a virtual environment under
//! `target/python` (made on first use, with maturin, NumPy and pytest from PyPI), installed
//! there, and its pytest suite run against this build's `pdsph` binary.
//!
//! `PDSPH_PYTHON` names the interpreter that makes the environment (default `python3`).
//! Where Python 3, its `venv` module or the packages are missing the test says so and
//! passes, unless `PDSPH_REQUIRE_PYTHON` is set (CI sets it), so the default `cargo test`
//! works on a machine without Python and CI runs the Python tests for real. The extension is
//! built with the `test-bins` profile into `target/test-bins`, where the MPI tests build their
//! binary: the two builds share their dependencies, and a second run is incremental.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `target/python` (beside the test binaries' `target/debug`, `target/tmp`).
fn python_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("target dir")
        .join("python")
}

/// `target/test-bins`, where the MPI tests build their binary too (tests/suite/mpi.rs), with
/// the same profile: the extension's build reuses the dependencies built there.
fn test_bins_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("target dir")
        .join("test-bins")
}

fn run(cmd: &mut Command) -> Result<Output, String> {
    let shown = format!("{cmd:?}");
    let o = cmd
        .output()
        .map_err(|e| format!("{shown} did not start: {e}"))?;
    if o.status.success() {
        Ok(o)
    } else {
        Err(format!(
            "{shown} failed ({}):\n{}\n{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ))
    }
}

/// The virtual environment's interpreter, with maturin, NumPy and pytest installed; `Err`
/// says what is missing.
fn venv() -> Result<PathBuf, String> {
    let dir = python_dir().join("venv");
    let py = dir.join("bin/python");
    let works = |p: &Path| {
        Command::new(p)
            .args(["-c", "import numpy, pytest"])
            .output()
            .is_ok_and(|o| o.status.success())
            && Command::new(dir.join("bin/maturin"))
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
    };
    if works(&py) {
        return Ok(py);
    }
    let python = std::env::var_os("PDSPH_PYTHON").unwrap_or_else(|| "python3".into());
    run(Command::new(&python).arg("--version"))
        .map_err(|e| format!("no Python 3 interpreter ({e})"))?;
    let _ = std::fs::remove_dir_all(&dir);
    run(Command::new(&python).args(["-m", "venv"]).arg(&dir)).map_err(|e| {
        format!("python3 -m venv failed (on Debian: apt-get install python3-venv): {e}")
    })?;
    run(Command::new(&py).args([
        "-m",
        "pip",
        "install",
        "--quiet",
        "--disable-pip-version-check",
        "maturin>=1.5,<2",
        "numpy",
        "pytest",
    ]))
    .map_err(|e| format!("pip could not install maturin, numpy and pytest: {e}"))?;
    if works(&py) {
        Ok(py)
    } else {
        Err("the virtual environment lacks maturin, numpy or pytest after pip".into())
    }
}

/// `PATH` with the directory of the cargo running this test first (maturin calls `cargo`).
fn path_with_cargo() -> std::ffi::OsString {
    let cargo_dir = Path::new(env!("CARGO")).parent().map(Path::to_path_buf);
    let rest = std::env::var_os("PATH").unwrap_or_default();
    std::env::join_paths(cargo_dir.into_iter().chain(std::env::split_paths(&rest))).unwrap_or(rest)
}

/// Builds the wheel and installs it into the virtual environment.
fn build_and_install(py: &Path) -> Result<(), String> {
    let dir = python_dir();
    let wheels = dir.join("wheels");
    let _ = std::fs::remove_dir_all(&wheels);
    run(Command::new(dir.join("venv/bin/maturin"))
        .args([
            "build",
            "--profile",
            "test-bins",
            "--quiet",
            "--manifest-path",
        ])
        .arg(repo().join("python/Cargo.toml"))
        .arg("--interpreter")
        .arg(py)
        .arg("--out")
        .arg(&wheels)
        .env("CARGO_TARGET_DIR", test_bins_dir())
        .env("PATH", path_with_cargo()))?;
    let wheel = std::fs::read_dir(&wheels)
        .map_err(|e| format!("{}: {e}", wheels.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .ok_or("maturin wrote no wheel")?;
    run(Command::new(py)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-deps",
            "--force-reinstall",
        ])
        .arg(&wheel))?;
    Ok(())
}

#[test]
fn python_package_builds_and_its_pytest_suite_passes() {
    let required = std::env::var_os("PDSPH_REQUIRE_PYTHON").is_some();
    let t0 = Instant::now();
    let py = match venv() {
        Ok(p) => p,
        Err(e) => {
            assert!(!required, "PDSPH_REQUIRE_PYTHON is set but {e}");
            eprintln!("the Python package tests are skipped: {e}");
            return;
        }
    };
    let t_env = t0.elapsed();
    if let Err(e) = build_and_install(&py) {
        // a build failure of the package is a failure wherever the tools are there
        panic!("the Python package does not build or install:\n{e}");
    }
    let t_build = t0.elapsed() - t_env;
    let o = Command::new(&py)
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-rs",
            "python/tests",
        ])
        .current_dir(repo())
        .env("PDSPH_BIN", env!("CARGO_BIN_EXE_pdsph"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("pytest starts");
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!(
        "python: environment {:.1} s, build {:.1} s, pytest {:.1} s\n{out}",
        t_env.as_secs_f64(),
        t_build.as_secs_f64(),
        (t0.elapsed() - t_env - t_build).as_secs_f64()
    );
    assert!(o.status.success(), "pytest failed:\n{out}\n{err}");
    let last = out
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    assert!(
        last.contains(" passed") && !last.contains("failed") && !last.contains("skipped"),
        "every Python test must run and pass: {last}"
    );
}
