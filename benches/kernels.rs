//! Kernel benchmarks on the paper's TNT cube (31³ = 29,791 particles, 343 of them TNT,
//! ~3.2 M directed bonds), f32 and f64, D = 3.
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo bench --bench kernels      # one thread
//! RAYON_NUM_THREADS=2 cargo bench --bench kernels      # two threads
//! cargo bench --features simd --bench kernels -- pd_update   # the SIMD levels too
//! cargo bench --features simd --bench kernels -- sph_rates   # SPH rates per level
//! ```
//!
//! Each benchmark sets an items counter, so divan prints the throughput; the time per item
//! (ns per directed bond-step, per neighbour-step or per particle-step) is its inverse, and
//! the `kernels` binary also prints the counts it divides by once at start.

use divan::counter::ItemsCount;
use divan::Bencher;
use pdsph::bonds::{build_families, Influence};
use pdsph::linalg::Vector;
use pdsph::neighbour::{make_search, SearchMethod, VerletList};
use pdsph::sph::rates::{SphRate, SphView, SphWork};
use pdsph::{Case, Kind, Real, Simulation};

mod common;

fn main() {
    let sim = tnt::<f64>(0);
    let pd = sim.pd.as_ref().unwrap();
    let (nb, nn) = neighbour_count(&sim);
    eprintln!(
        "TNT cube: {} particles, {} directed bonds, {} SPH neighbour entries (after 3 steps)",
        sim.len(),
        pd.families.n_bonds(),
        nn
    );
    let _ = nb;
    divan::main();
}

/// The TNT cube after `steps` steps (bonds near the charge broken, gas expanding).
fn tnt<T: Real>(steps: usize) -> Simulation<T, 3> {
    let overrides = vec![
        format!("precision=\"{}\"", T::NAME),
        "output.vtk=false".to_string(),
    ];
    let case = Case::from_str_with(
        "tnt_cube_uniform.toml",
        pdsph::UNIFORM_CASE_TEXT,
        &overrides,
    )
    .expect("case");
    let mut sim = Simulation::<T, 3>::from_case(&case, "tnt_cube_uniform.toml").expect("sim");
    for _ in 0..steps {
        sim.step().expect("step");
    }
    sim
}

struct SphInputs<T: Real> {
    x: Vec<Vector<T, 3>>,
    reach: Vec<T>,
    query: Vec<bool>,
    member: Vec<bool>,
}

fn sph_inputs<T: Real>(sim: &Simulation<T, 3>) -> SphInputs<T> {
    let p = &sim.particles;
    SphInputs {
        x: (0..p.len()).map(|i| p.x0[i] + p.u[i]).collect(),
        reach: p.h.iter().map(|&h| h + h).collect(),
        query: p.kind.iter().map(|&k| k == Kind::Gas).collect(),
        member: vec![true; p.len()],
    }
}

fn neighbour_count<T: Real>(sim: &Simulation<T, 3>) -> (usize, usize) {
    let s = sph_inputs(sim);
    let mut v = VerletList::new(make_search::<T, 3>(SearchMethod::Grid), T::zero());
    v.update(&s.x, &s.reach, &s.query, &s.member);
    (v.active_members, v.list.len())
}

/// Family build (the paper's "Linklist"), per particle.
#[divan::bench(types = [f32, f64], sample_count = 10, sample_size = 1)]
fn family_build<T: Real>(bencher: Bencher) {
    let sim = tnt::<T>(0);
    let p = &sim.particles;
    let member: Vec<bool> = p.kind.iter().map(|&k| k == Kind::Soil).collect();
    let horizon: Vec<T> = p.spacing.iter().map(|&s| T::lit(3.015) * s).collect();
    bencher
        .counter(ItemsCount::new(p.len()))
        .bench_local(|| build_families(&p.x0, &p.volume0, &horizon, &member, Influence::Constant));
}

/// SPH neighbour list rebuild (cell grid, no skin), per neighbour entry.
#[divan::bench(types = [f32, f64], args = ["grid", "rtree"], sample_count = 20, sample_size = 1)]
fn sph_neighbour_update<T: Real>(bencher: Bencher, method: &str) {
    let sim = tnt::<T>(3);
    let s = sph_inputs(&sim);
    let m = if method == "grid" {
        SearchMethod::Grid
    } else {
        SearchMethod::Rtree
    };
    let mut v = VerletList::new(make_search::<T, 3>(m), T::zero());
    v.update(&s.x, &s.reach, &s.query, &s.member);
    bencher
        .counter(ItemsCount::new(v.list.len()))
        .bench_local(|| v.update(&s.x, &s.reach, &s.query, &s.member));
}

/// SPH rates (correction matrices + continuity, momentum, energy), per neighbour entry, on
/// the TNT cube at each SIMD level the CPU has (`scalar` only without the `simd` feature;
/// the level is passed to `prepare_at` / `rates_at`, no process-wide state).
#[divan::bench(types = [f32, f64], args = ["scalar", "avx2", "avx512"], sample_count = 20, sample_size = 1)]
fn sph_rates<T: Real>(bencher: Bencher, level: &str) {
    let Some(level) = bench_level(level) else {
        return;
    };
    sph_rates_on(bencher, &tnt::<T>(3), level);
}

/// SPH rates per neighbour entry on the 3D gas cube (`cases/gas_ball_3d.toml`, 1331 gas
/// particles, after 20 steps), at each SIMD level the CPU has: the "ns per
/// neighbour-step" figure of BENCHMARKS.md.
#[divan::bench(types = [f32, f64], args = ["scalar", "avx2", "avx512"], sample_count = 20, sample_size = 5)]
fn sph_rates_gas_cube<T: Real>(bencher: Bencher, level: &str) {
    let Some(level) = bench_level(level) else {
        return;
    };
    let overrides = vec![
        format!("precision=\"{}\"", T::NAME),
        "output.vtk=false".to_string(),
    ];
    let case = Case::from_str_with(
        "gas_ball_3d.toml",
        include_str!("../cases/gas_ball_3d.toml"),
        &overrides,
    )
    .expect("case");
    let mut sim = Simulation::<T, 3>::from_case(&case, "gas_ball_3d.toml").expect("sim");
    for _ in 0..20 {
        sim.step().expect("step");
    }
    sph_rates_on(bencher, &sim, level);
}

/// The level named by a bench argument, `None` where this CPU or build has no such path.
fn bench_level(name: &str) -> Option<pdsph::simd::SimdLevel> {
    use pdsph::simd::{detected, SimdLevel};
    let level = SimdLevel::parse(name).unwrap();
    (level <= detected() && (level == SimdLevel::Scalar || cfg!(feature = "simd"))).then_some(level)
}

fn sph_rates_on<T: Real>(bencher: Bencher, sim: &Simulation<T, 3>, level: pdsph::simd::SimdLevel) {
    let s = sph_inputs(sim);
    let mut v = VerletList::new(make_search::<T, 3>(SearchMethod::Grid), T::zero());
    v.update(&s.x, &s.reach, &s.query, &s.member);
    let p = &sim.particles;
    let view = SphView {
        x: &s.x,
        v: &p.v,
        mass: &p.mass,
        rho: &p.rho,
        p: &p.p,
        c: &p.c,
        h: &p.h,
        kind: &p.kind,
        e: &p.e,
        alpha: &p.alpha,
    };
    let mut work = SphWork::<T, 3>::default();
    let mut out: Vec<SphRate<T, 3>> = Vec::new();
    let params = sim.settings.sph;
    bencher
        .counter(ItemsCount::new(v.list.len()))
        .bench_local(|| {
            work.prepare_at(level, &view, &v.list, &params);
            work.rates_at(
                level,
                &v.list,
                &params,
                pdsph::coupling::Coupling::Pair,
                &mut out,
            );
        });
}

/// Full PD update (bond failure, kinematics, Drucker–Prager, viscosity, PK1, force), per
/// directed bond, at each SIMD level the CPU has (`scalar` only without the `simd` feature:
/// the level is capped by the execution settings in force for the benchmark).
#[divan::bench(types = [f32, f64], args = ["scalar", "avx2", "avx512"], sample_count = 20, sample_size = 1)]
fn pd_update<T: Real>(bencher: Bencher, level: &str) {
    common::pd_update(bencher, level, || tnt::<T>(3));
}

/// One full coupled velocity–Verlet step, per particle.
#[divan::bench(types = [f32, f64], sample_count = 10, sample_size = 1)]
fn coupled_step<T: Real>(bencher: Bencher) {
    let mut sim = tnt::<T>(3);
    bencher
        .counter(ItemsCount::new(sim.len()))
        .bench_local(|| sim.step().expect("step"));
}

/// One VTK frame (all fields, zlib), per particle.
#[divan::bench(types = [f32, f64], sample_count = 10, sample_size = 1)]
fn vtk_frame_write<T: Real>(bencher: Bencher) {
    let sim = tnt::<T>(3);
    let dir = std::env::temp_dir().join(format!("pdsph-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("frame_{}.vtu", T::NAME));
    bencher.counter(ItemsCount::new(sim.len())).bench_local(|| {
        let f = pdsph::output::frame(&sim);
        pdsph::io::write_vtu(&path, &f, T::NAME == "f32", pdsph::io::Compression::Zlib).unwrap();
    });
    let _ = std::fs::remove_dir_all(&dir);
}
