//! Pieces shared by the benchmark binaries (`mod common;` in each).

use divan::counter::ItemsCount;
use divan::Bencher;
use pdsph::{Real, Simulation};

/// Benchmarks the full PD update of the simulation `make` builds (bond failure, kinematics, constitutive update,
/// viscosity, PK1, force) per directed bond at SIMD `level` ("scalar", "avx2", "avx512");
/// skipped when the CPU lacks the level or the build lacks the `simd` feature. The level is
/// capped by execution settings in force for the benchmark only.
pub fn pd_update<T: Real, const D: usize>(
    bencher: Bencher,
    level: &str,
    make: impl FnOnce() -> Simulation<T, D>,
) {
    use pdsph::simd::{detected, SimdLevel};
    let level = SimdLevel::parse(level).unwrap();
    if level > detected() || (level > SimdLevel::Scalar && !cfg!(feature = "simd")) {
        return;
    }
    let mut sim = make();
    let eta = sim.settings.sph.eta;
    let Simulation {
        pd, particles, dt, ..
    } = &mut sim;
    let dt = *dt;
    let pd = pd.as_mut().unwrap();
    let exec = pdsph::exec::ExecSettings {
        simd_cap: level,
        ..pdsph::exec::ExecSettings::current()
    };
    bencher
        .counter(ItemsCount::new(pd.families.n_bonds()))
        .bench_local(|| exec.install(|| pd.update(particles, dt, eta)));
}
