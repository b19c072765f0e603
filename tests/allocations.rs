//! "Hot loops allocate nothing per step": a counting global allocator around the steps of
//! coupled runs. This is its own test binary with one test, so that nothing else allocates
//! beside it. Only the threads that step count (the caller and the thread pool's workers),
//! so a frame being written on the background writer thread meanwhile does not.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// This thread steps the simulation: its allocations count.
    static STEPPING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if STEPPING.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Marks the calling thread, and every worker of the current thread pool, as stepping.
fn mark_stepping_threads() {
    STEPPING.set(true);
    #[cfg(feature = "rayon")]
    rayon::broadcast(|_| STEPPING.set(true));
}

// SAFETY: forwards every call to the system allocator unchanged; it only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        System.alloc(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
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
/// 0 runs them on the serial backend. With `frame`, a frame is handed to the output
/// directory's background writer after the warm steps, so that it is being written while the
/// counted steps run.
fn steps<const D: usize>(
    name: &str,
    sets: &[&str],
    threads: usize,
    warm: usize,
    counted: usize,
    frame: bool,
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
        let mut out = frame.then(|| {
            let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
                "alloc_frames_{}_{threads}",
                name.trim_end_matches(".toml")
            ));
            let _ = std::fs::remove_dir_all(&dir);
            let mut o = pdsph::output::OutputDir::create(&dir, true).unwrap();
            o.write_frame(&sim).unwrap();
            (o, dir)
        });
        mark_stepping_threads();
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
        if let Some((o, dir)) = out.as_mut() {
            o.wait().unwrap();
            let frame = dir.join("frames/frame_000000.vtu");
            assert!(frame.is_file(), "{} written", frame.display());
        }
        eprintln!(
            "{name} {sets:?}, {threads} threads, {counted} steps after {warm}{}: {plain} \
             allocations in steps without a neighbour rebuild, {rebuild} in the {rebuilds} \
             with one ({} particles)",
            if frame { ", a frame being written" } else { "" },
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
        runs.push(steps::<2>(
            "buried_charge_2d.toml",
            &[],
            threads,
            20,
            60,
            false,
        ));
        runs.push(steps::<3>(
            "tnt_cube_uniform.toml",
            &["charge=343"],
            threads,
            5,
            10,
            threads == 2,
        ));
    }
    runs.push(steps::<2>("buried_charge_2d.toml", &[], 0, 20, 60, true));
    // the periodic Shepard filter of the gas density, every other step
    runs.push(steps::<2>(
        "buried_charge_2d.toml",
        &["sph.shepard_steps=2"],
        2,
        20,
        60,
        false,
    ));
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
