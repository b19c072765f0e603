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
