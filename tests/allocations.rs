//! "Hot loops allocate nothing per step": a counting global allocator around the steps of
//! coupled runs. This is its own test binary with one test, so that nothing else allocates
//! beside it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; it only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        System.realloc(p, l, n)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations (and reallocations) in `counted` steps, after `warm` steps that let the
/// neighbour lists and work buffers reach their working sizes: (in steps without a
/// neighbour-list rebuild, in steps with one, the number of rebuilds). The steps run as
/// `pdsph run` runs them, on a worker of the thread pool (`ExecSettings::run`); `threads`
/// 0 runs them on the serial backend.
fn steps<const D: usize>(
    name: &str,
    sets: &[&str],
    threads: usize,
    warm: usize,
    counted: usize,
) -> (usize, usize, usize, usize) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join(name);
    let case = pdsph::Case::load(&path, &sets).unwrap();
    // 0 threads: the serial backend
    let exec = pdsph::exec::ExecSettings {
        threads: Some(threads.max(1)),
        serial: threads == 0,
        ..pdsph::exec::ExecSettings::DEFAULT
    };
    exec.run(|| {
        let mut sim: pdsph::Simulation<f64, D> = pdsph::Simulation::from_case(&case, name).unwrap();
        for _ in 0..warm {
            sim.step().unwrap();
        }
        let (mut plain, mut rebuild, mut rebuilds) = (0, 0, 0);
        for _ in 0..counted {
            let (before, builds) = (ALLOCATIONS.load(Ordering::Relaxed), sim.neighbour_builds());
            sim.step().unwrap();
            let n = ALLOCATIONS.load(Ordering::Relaxed) - before;
            if sim.neighbour_builds() == builds {
                plain += n;
            } else {
                rebuild += n;
                rebuilds += 1;
            }
        }
        eprintln!(
            "{name} {sets:?}, {threads} threads, {counted} steps after {warm}: {plain} \
             allocations in steps without a neighbour rebuild, {rebuild} in the {rebuilds} \
             with one ({} particles)",
            sim.len()
        );
        (plain, rebuild, rebuilds, sim.len())
    })
}

/// A step allocates nothing. A neighbour-list rebuild only grows buffers kept from build to
/// build (a particle's row buffer when it has more neighbours than ever before, the cell
/// table when the gas spreads over more cells): far fewer allocations than particles.
#[test]
fn steps_allocate_nothing() {
    let mut runs = vec![];
    for threads in [1, 2] {
        runs.push(steps::<2>("buried_charge_2d.toml", &[], threads, 20, 60));
        runs.push(steps::<3>(
            "tnt_cube_uniform.toml",
            &["charge=343"],
            threads,
            5,
            10,
        ));
    }
    runs.push(steps::<2>("buried_charge_2d.toml", &[], 0, 20, 60));
    assert!(
        runs.iter().any(|r| r.2 > 0),
        "the window holds neighbour rebuilds"
    );
    for (plain, rebuild, rebuilds, n) in runs {
        assert_eq!(plain, 0, "a step without a neighbour rebuild allocated");
        assert!(
            rebuild * 100 <= rebuilds * n,
            "{rebuild} allocations in {rebuilds} rebuilds of {n} particles"
        );
    }
}
