//! Kernel benchmarks in plane strain (D = 2) on the shipped 2D prototype
//! `cases/buried_charge_2d.toml` (a 101 × 61 sand section, Δx = 1 mm, with a 7 × 7 TNT
//! charge), f32 and f64: the 2D counterparts of `benches/kernels.rs`.
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo bench --bench kernels_2d      # one thread
//! RAYON_NUM_THREADS=2 cargo bench --bench kernels_2d      # two threads
//! cargo bench --features simd --bench kernels_2d -- pd_update   # the SIMD levels too
//! ```
//!
//! Each benchmark sets an items counter (particles, directed bonds or neighbour entries), so
//! divan's throughput is per item and the time per item is its inverse.

use divan::counter::ItemsCount;
use divan::Bencher;
use pdsph::bonds::{build_families, Influence};
use pdsph::{Case, Kind, Real, Simulation};

mod common;

fn main() {
    let sim = buried::<f64>(3);
    let pd = sim.pd.as_ref().unwrap();
    eprintln!(
        "buried charge 2D: {} particles ({} gas), {} directed bonds",
        sim.len(),
        sim.particles.count(Kind::Gas),
        pd.families.n_bonds()
    );
    divan::main();
}

/// The 2D buried charge after `steps` steps.
fn buried<T: Real>(steps: usize) -> Simulation<T, 2> {
    let overrides = vec![
        format!("precision=\"{}\"", T::NAME),
        "output.vtk=false".to_string(),
    ];
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/buried_charge_2d.toml");
    let case = Case::load(&path, &overrides).expect("case");
    let mut sim = Simulation::<T, 2>::from_case(&case, "buried_charge_2d.toml").expect("sim");
    for _ in 0..steps {
        sim.step().expect("step");
    }
    sim
}

/// Family build (the paper's "Linklist"), per particle.
#[divan::bench(types = [f32, f64], sample_count = 20, sample_size = 1)]
fn family_build<T: Real>(bencher: Bencher) {
    let sim = buried::<T>(0);
    let p = &sim.particles;
    let member: Vec<bool> = p.kind.iter().map(|&k| k == Kind::Soil).collect();
    let horizon: Vec<T> = p.spacing.iter().map(|&s| T::lit(3.015) * s).collect();
    bencher
        .counter(ItemsCount::new(p.len()))
        .bench_local(|| build_families(&p.x0, &p.volume0, &horizon, &member, Influence::Constant));
}

/// Full PD update (bond failure, kinematics, Drucker–Prager in plane strain, viscosity, PK1,
/// force), per directed bond, at each SIMD level the CPU has.
#[divan::bench(types = [f32, f64], args = ["scalar", "avx2", "avx512"], sample_count = 20, sample_size = 1)]
fn pd_update<T: Real>(bencher: Bencher, level: &str) {
    common::pd_update(bencher, level, || buried::<T>(3));
}

/// One full coupled velocity–Verlet step (SPH link list and rates, PD update), per particle.
#[divan::bench(types = [f32, f64], sample_count = 20, sample_size = 1)]
fn coupled_step<T: Real>(bencher: Bencher) {
    let mut sim = buried::<T>(3);
    bencher
        .counter(ItemsCount::new(sim.len()))
        .bench_local(|| sim.step().expect("step"));
}
