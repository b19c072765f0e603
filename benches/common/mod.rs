//! Pieces shared by the benchmark binaries (`mod common;` in each).

use divan::counter::ItemsCount;
use divan::Bencher;
use pdsph::{Real, Simulation};

/// Benchmarks the full PD update of the simulation `make` builds (bond failure, kinematics, constitutive update,
/// viscosity, PK1, force) per directed bond at SIMD `level` ("scalar", "avx2", "avx512");
/// skipped when the CPU lacks the level or the build lacks the `simd` feature. The level is
/// capped through the process-wide `pdsph::simd::set_level`, restored to the default after.
pub fn pd_update<T: Real, const D: usize>(
    bencher: Bencher,
    level: &str,
    make: impl FnOnce() -> Simulation<T, D>,
) {
    use pdsph::simd::{detected, set_level, SimdLevel};
    let level = SimdLevel::parse(level).unwrap();
    if level > detected() || (level > SimdLevel::Scalar && !cfg!(feature = "simd")) {
        return;
    }
    let mut sim = make();
    let v = sim.particles.v.clone();
    let eta = sim.settings.sph.eta;
    let Simulation { pd, particles, .. } = &mut sim;
    let pd = pd.as_mut().unwrap();
    set_level(level);
    bencher
        .counter(ItemsCount::new(pd.families.n_bonds()))
        .bench_local(|| pd.update(particles, &v, eta));
    set_level(SimdLevel::Avx2); // the default cap
}
