use pdsph::{Case, Simulation};
use std::path::{Path, PathBuf};

pub fn case(name: &str, sets: &[&str]) -> Case {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Case::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("cases")
            .join(name),
        &sets,
    )
    .expect("case loads")
}

pub fn sim<const D: usize>(name: &str, sets: &[&str]) -> Simulation<f64, D> {
    let c = case(name, sets);
    Simulation::from_case(&c, name).expect("set-up")
}

pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_pdsph"))
}

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `pdsph run ARGS --out OUT`, run from the crate root; returns the finished process.
pub fn run_cli(args: &[&str], out: &Path) -> std::process::Output {
    cli(args, out).output().unwrap()
}

/// `pdsph run ARGS --out OUT`, started in the background with the given standard streams
/// (for the signal tests).
pub fn spawn_cli(args: &[&str], out: &Path, piped: bool) -> std::process::Child {
    let stream = || {
        if piped {
            std::process::Stdio::piped()
        } else {
            std::process::Stdio::null()
        }
    };
    cli(args, out)
        .stdout(stream())
        .stderr(stream())
        .spawn()
        .unwrap()
}

fn cli(args: &[&str], out: &Path) -> std::process::Command {
    let mut c = std::process::Command::new(bin());
    c.arg("run")
        .args(args)
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Asserts a CLI run succeeded, showing its standard error otherwise.
pub fn assert_ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The gas ball run with a dt inside its initial CFL limit, which the expanding gas
/// violates later (the instability tests), as `pdsph run` arguments.
pub const CFL_VIOLATING_RUN: [&str; 7] = [
    "cases/gas_ball_3d.toml",
    "--set",
    "time.dt=2.3e-7",
    "--set",
    "time.end=2e-5",
    "--set",
    "output.interval=1e-6",
];
