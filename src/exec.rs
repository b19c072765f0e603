//! Serial and rayon backends behind one loop body (determinism: docs/method.md §8).
//!
//! Every kernel is a *gather*: particle `i` computes its own output slot from read-only
//! inputs, so the result does not depend on how the index range is split among threads.
//! Reductions are done in fixed-size chunks whose partial sums are combined in a fixed
//! pairwise tree, so they too are bitwise identical for any thread count and for the serial
//! build.

use crate::simd::SimdLevel;
use std::cell::Cell;

/// How a parallel loop hands particles to threads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// Fixed contiguous chunks, one run of chunks per thread (OpenMP `schedule(static)`).
    Static,
    /// Small blocks taken by work stealing (OpenMP `schedule(dynamic)`).
    Dynamic,
}

/// How a run executes: its worker threads, the loops' schedule, the serial switch and the
/// cap on the SIMD level. None of them changes a result (docs/method.md §8); they change
/// only how fast it comes.
///
/// A value, not a process-wide setting: a run carries one (built from the case and the
/// command line by [`ExecSettings::of_run`]) and runs under it ([`ExecSettings::run`]); a
/// [`crate::Simulation`] keeps the settings in force when it was built and puts them in force
/// again for each of its steps, so two simulations of one process may differ. "In force"
/// means installed on the calling thread for the duration of a call
/// ([`ExecSettings::install`]), which is where the loops of this module and the kernels'
/// SIMD dispatch read them; nothing outlives the call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExecSettings {
    /// Worker threads (rayon's default when `None`; ignored by the serial backend).
    pub threads: Option<usize>,
    /// How the loops hand out particles (default: dynamic).
    pub schedule: Schedule,
    /// Run every loop on the serial backend (the plain loops of the `--no-default-features`
    /// build) even in a rayon build; used to check that both backends agree bitwise.
    pub serial: bool,
    /// The widest SIMD level the kernels may use (`--simd`; default AVX2, see
    /// [`crate::simd::DEFAULT_CAP`]); lowered to what the CPU supports.
    pub simd_cap: SimdLevel,
}

impl ExecSettings {
    /// The defaults: rayon's thread count, dynamic schedule, the rayon backend, AVX2 cap.
    pub const DEFAULT: ExecSettings = ExecSettings {
        threads: None,
        schedule: Schedule::Dynamic,
        serial: false,
        simd_cap: crate::simd::DEFAULT_CAP,
    };

    /// The settings of a run: `threads`, the case's `parallel.schedule` unless `schedule`
    /// overrides it, `serial`, and the SIMD cap if one is given.
    pub fn of_run(
        threads: Option<usize>,
        case_schedule: Option<Schedule>,
        schedule: Option<Schedule>,
        serial: bool,
        simd_cap: Option<SimdLevel>,
    ) -> Self {
        ExecSettings {
            threads,
            schedule: schedule.or(case_schedule).unwrap_or(Schedule::Dynamic),
            serial,
            simd_cap: simd_cap.unwrap_or(crate::simd::DEFAULT_CAP),
        }
    }

    /// The settings in force on this thread ([`ExecSettings::DEFAULT`] outside any
    /// [`ExecSettings::install`]).
    pub fn current() -> Self {
        CURRENT.with(|c| c.get())
    }

    /// Runs `f` with these settings in force on the calling thread, restoring the previous
    /// ones afterwards (also when `f` panics). Does not change the thread count: see
    /// [`ExecSettings::run`].
    pub fn install<R>(&self, f: impl FnOnce() -> R) -> R {
        struct Restore(ExecSettings);
        impl Drop for Restore {
            fn drop(&mut self) {
                CURRENT.with(|c| c.set(self.0));
            }
        }
        let _restore = Restore(CURRENT.with(|c| c.replace(*self)));
        f()
    }

    /// Runs `f` on a pool of [`ExecSettings::threads`] workers ([`with_threads`]) with these
    /// settings in force.
    pub fn run<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        let s = *self;
        with_threads(self.threads, move || s.install(f))
    }

    /// As [`ExecSettings::run`], through [`with_threads_here`] (for the ranks of a
    /// [`crate::dist::LocalComm`]).
    pub fn run_here<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        let s = *self;
        with_threads_here(self.threads, move || s.install(f))
    }
}

impl Default for ExecSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

thread_local! {
    static CURRENT: Cell<ExecSettings> = const { Cell::new(ExecSettings::DEFAULT) };
}

/// `true` when loops run on the serial backend: always without the `rayon` feature, and
/// where the settings in force say so.
pub fn serial() -> bool {
    !cfg!(feature = "rayon") || ExecSettings::current().serial
}

/// The schedule in force.
pub fn schedule() -> Schedule {
    ExecSettings::current().schedule
}

/// Block length of the dynamic schedule and of ordered reductions.
pub const BLOCK: usize = 256;

/// Flush-to-zero and denormals-are-zero (x86-64 MXCSR bits FTZ and DAZ) for the life of the
/// guard, restoring the thread's previous mode on drop. Every loop of this module runs its
/// body under it, on whichever thread executes the chunk, so the mode is the same for any
/// thread count and for the serial backend.
///
/// Why: in f32 the far field of a blast carries exponentially small precursors (soil
/// displacements of 1e-43 m at 5 µs in the 2D buried charge) that become subnormal numbers;
/// each operation on one takes a microcode assist, and the PD update of that run took 4.4×
/// as long in f32 as in f64 (0.98 s against 0.22 s to 5 µs). Compilers for the field's
/// Fortran codes flush subnormals by default at optimisation levels (Intel `-ftz`). A no-op on
/// other architectures.
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
    /// The mode belongs to the thread that set it: the guard must not move.
    _not_send: std::marker::PhantomData<*const ()>,
}

/// The MXCSR bits flush-to-zero (15) and denormals-are-zero (6).
#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = (1 << 15) | (1 << 6);

impl FlushDenormals {
    /// Switches the current thread to flush-to-zero, denormals-are-zero.
    #[inline]
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let mut saved: u32 = 0;
            // SAFETY: stmxcsr/ldmxcsr read and write the SSE control register of this thread
            // only; every x86-64 CPU has SSE, and the written value differs from the read one
            // only in the FTZ and DAZ bits, which are defined on every such CPU.
            unsafe {
                core::arch::asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack));
                let set = saved | FTZ_DAZ;
                if set != saved {
                    core::arch::asm!("ldmxcsr [{}]", in(reg) &set, options(nostack, readonly));
                }
            }
            Self {
                saved,
                _not_send: std::marker::PhantomData,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Self {
                _not_send: std::marker::PhantomData,
            }
        }
    }
}

impl Default for FlushDenormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushDenormals {
    #[inline]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if self.saved & FTZ_DAZ != FTZ_DAZ {
            // SAFETY: restores the value read in `new` on the same thread (the guard is !Send).
            unsafe {
                core::arch::asm!("ldmxcsr [{}]", in(reg) &self.saved, options(nostack, readonly));
            }
        }
    }
}

/// Number of worker threads the loops run on (1 in the serial build).
pub fn num_threads() -> usize {
    #[cfg(feature = "rayon")]
    {
        rayon::current_num_threads()
    }
    #[cfg(not(feature = "rayon"))]
    {
        1
    }
}

/// The chunk length of a parallel loop over `n` items under the current schedule: one
/// contiguous run per thread (static) or blocks of [`BLOCK`] (dynamic).
#[cfg(feature = "rayon")]
fn chunk_len(n: usize) -> usize {
    match schedule() {
        Schedule::Static => n.div_ceil(num_threads().max(1)).max(1),
        Schedule::Dynamic => BLOCK,
    }
}

/// Runs `f(i, &mut out[i])` for every `i`, in parallel when the `rayon` feature is on.
pub fn for_each_mut<O, F>(out: &mut [O], f: F)
where
    O: Send,
    F: Fn(usize, &mut O) + Sync + Send,
{
    #[cfg(feature = "rayon")]
    if !serial() {
        use rayon::prelude::*;
        let n = out.len();
        let chunk = chunk_len(n);
        out.par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(c, block)| {
                let _ftz = FlushDenormals::new();
                let base = c * chunk;
                for (k, o) in block.iter_mut().enumerate() {
                    f(base + k, o);
                }
            });
        return;
    }
    let _ftz = FlushDenormals::new();
    for (i, o) in out.iter_mut().enumerate() {
        f(i, o);
    }
}

/// Runs `f(i, &mut out[i])` for every `i` with each element its own task: for loops over a
/// few coarse work items (blocks of particles, cells), where the per-particle chunking of
/// [`for_each_mut`] would put them all in one chunk. Each task writes only its own element, so
/// the result does not depend on the thread count.
pub fn for_each_task_mut<O, F>(out: &mut [O], f: F)
where
    O: Send,
    F: Fn(usize, &mut O) + Sync + Send,
{
    #[cfg(feature = "rayon")]
    if !serial() {
        use rayon::prelude::*;
        out.par_iter_mut()
            .with_max_len(1)
            .enumerate()
            .for_each(|(i, o)| {
                let _ftz = FlushDenormals::new();
                f(i, o)
            });
        return;
    }
    let _ftz = FlushDenormals::new();
    for (i, o) in out.iter_mut().enumerate() {
        f(i, o);
    }
}

/// Runs `f(i, &mut a[i], &mut b[i])` for every `i` (two output arrays of equal length).
pub fn for_each_mut2<A, B, F>(a: &mut [A], b: &mut [B], f: F)
where
    A: Send,
    B: Send,
    F: Fn(usize, &mut A, &mut B) + Sync + Send,
{
    assert_eq!(a.len(), b.len());
    #[cfg(feature = "rayon")]
    if !serial() {
        use rayon::prelude::*;
        let n = a.len();
        let chunk = chunk_len(n);
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks_mut(chunk))
            .enumerate()
            .for_each(|(c, (ba, bb))| {
                let _ftz = FlushDenormals::new();
                let base = c * chunk;
                for (k, (oa, ob)) in ba.iter_mut().zip(bb.iter_mut()).enumerate() {
                    f(base + k, oa, ob);
                }
            });
        return;
    }
    let _ftz = FlushDenormals::new();
    for (i, (oa, ob)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
        f(i, oa, ob);
    }
}

/// Runs `f(i, &mut a[i], &mut b[i], &mut c[i])` for every `i` (three output arrays of equal
/// length).
pub fn for_each_mut3<A, B, C, F>(a: &mut [A], b: &mut [B], c: &mut [C], f: F)
where
    A: Send,
    B: Send,
    C: Send,
    F: Fn(usize, &mut A, &mut B, &mut C) + Sync + Send,
{
    assert_eq!(a.len(), b.len());
    assert_eq!(a.len(), c.len());
    #[cfg(feature = "rayon")]
    if !serial() {
        use rayon::prelude::*;
        let n = a.len();
        let chunk = chunk_len(n);
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks_mut(chunk))
            .zip(c.par_chunks_mut(chunk))
            .enumerate()
            .for_each(|(k0, ((ba, bb), bc))| {
                let _ftz = FlushDenormals::new();
                let base = k0 * chunk;
                for (k, ((oa, ob), oc)) in ba
                    .iter_mut()
                    .zip(bb.iter_mut())
                    .zip(bc.iter_mut())
                    .enumerate()
                {
                    f(base + k, oa, ob, oc);
                }
            });
        return;
    }
    let _ftz = FlushDenormals::new();
    for (i, ((oa, ob), oc)) in a.iter_mut().zip(b.iter_mut()).zip(c.iter_mut()).enumerate() {
        f(i, oa, ob, oc);
    }
}

/// A shared view of an exclusively borrowed `bool` slice as atomics, for gathers in which
/// each particle writes only its own slots (relaxed loads and stores: no ordering is needed
/// since no slot is written by two particles).
pub fn as_atomic(b: &mut [bool]) -> &[std::sync::atomic::AtomicBool] {
    // SAFETY: `AtomicBool` has the same size, alignment and bit validity as `bool`, and the
    // exclusive borrow guarantees no other access for the lifetime of the view.
    unsafe { &*(b as *mut [bool] as *const [std::sync::atomic::AtomicBool]) }
}

/// Deterministic parallel reduction of `f(i)` for `i in 0..n` with the operation `op` and
/// its identity `id`: fixed blocks of [`BLOCK`] indices are reduced in order, then the block
/// results in a fixed pairwise tree (halves split at the midpoint), so the result does not
/// depend on the number of threads, and nothing is allocated.
pub fn reduce_ordered<A, F, O>(n: usize, id: A, f: F, op: O) -> A
where
    A: Copy + Send + Sync,
    F: Fn(usize) -> A + Sync + Send,
    O: Fn(A, A) -> A + Sync + Send,
{
    let nblocks = n.div_ceil(BLOCK);
    let block = |b: usize| {
        let _ftz = FlushDenormals::new();
        let mut s = id;
        for i in b * BLOCK..((b + 1) * BLOCK).min(n) {
            s = op(s, f(i));
        }
        s
    };
    if nblocks == 0 {
        return id;
    }
    reduce_blocks(0, nblocks, &block, &op)
}

/// The fixed pairwise tree of [`reduce_ordered`] over blocks `lo..hi`: halves split at the
/// midpoint whatever the thread count, so the combination order is fixed, and nothing is
/// allocated (rayon's `join` keeps its two jobs on the stack).
fn reduce_blocks<A, B, O>(lo: usize, hi: usize, block: &B, op: &O) -> A
where
    A: Copy + Send + Sync,
    B: Fn(usize) -> A + Sync + Send,
    O: Fn(A, A) -> A + Sync + Send,
{
    if hi - lo == 1 {
        return block(lo);
    }
    let mid = lo + (hi - lo) / 2;
    let left = || reduce_blocks(lo, mid, block, op);
    let right = || reduce_blocks(mid, hi, block, op);
    // the same tree either way; below 8 blocks (2048 indices) a join costs more than it gives
    #[cfg(feature = "rayon")]
    if !serial() && hi - lo > 8 {
        let (a, b) = rayon::join(left, right);
        return op(a, b);
    }
    op(left(), right())
}

/// Deterministic parallel sum of `f(i)` for `i in 0..n` (see [`reduce_ordered`]).
pub fn sum_ordered<A, F>(n: usize, zero: A, f: F) -> A
where
    A: Copy + Send + Sync + std::ops::Add<Output = A>,
    F: Fn(usize) -> A + Sync + Send,
{
    reduce_ordered(n, zero, f, |a, b| a + b)
}

/// Deterministic parallel maximum of `f(i)` (NaN-propagating: a NaN anywhere gives NaN).
pub fn max_ordered<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    reduce_ordered(n, f64::NEG_INFINITY, f, |a: f64, b: f64| {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    })
}

/// Runs `f` on a worker of a pool of `threads` workers, or of the global pool for `None`
/// (`f` itself in the serial build). On a worker, the loops' jobs go to that worker's own
/// deque; called from outside a pool, each loop's jobs are injected into the pool's shared
/// queue, which allocates a block for every 63 of them.
pub fn with_threads<R: Send, F: FnOnce() -> R + Send>(threads: Option<usize>, f: F) -> R {
    #[cfg(feature = "rayon")]
    if threads.is_none() {
        return rayon::scope(|_| f());
    }
    with_threads_here(threads, f)
}

/// As [`with_threads`], but for `None` runs `f` on the calling thread, which then injects
/// its loops into the global pool: for callers that block on each other, such as the ranks
/// of a [`crate::dist::LocalComm`], which must not wait for one another from inside the
/// pool's workers.
pub fn with_threads_here<R: Send, F: FnOnce() -> R + Send>(threads: Option<usize>, f: F) -> R {
    #[cfg(feature = "rayon")]
    if let Some(n) = threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .expect("thread pool");
        return pool.install(f);
    }
    let _ = threads;
    f()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hint::black_box;

    /// 1e-30 × 1e-10 = 1e-40 is subnormal in f32: flushed to zero inside every loop of this
    /// module (FTZ), a subnormal input reads as zero (DAZ), and the caller's mode is restored.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn loops_flush_subnormals_and_restore_the_mode() {
        let tiny = || black_box(1e-30f32) * black_box(1e-10f32);
        assert!(
            tiny() > 0.0 && tiny() < f32::MIN_POSITIVE,
            "default mode keeps subnormals"
        );
        let sub = black_box(tiny());
        for threads in [1, 2] {
            with_threads(Some(threads), || {
                let mut out = vec![(1.0f32, 1.0f32); 1000];
                for_each_mut(&mut out, |_, o| {
                    *o = (tiny(), black_box(sub) * black_box(2.0f32))
                });
                assert!(out.iter().all(|&(a, b)| a == 0.0 && b == 0.0));
                let mut a = vec![1.0f32; 600];
                let mut b = vec![1.0f32; 600];
                for_each_mut2(&mut a, &mut b, |_, x, y| (*x, *y) = (tiny(), tiny()));
                assert!(a.iter().chain(&b).all(|&v| v == 0.0));
                let s = sum_ordered(1000, 0.0f32, |_| tiny());
                assert_eq!(s, 0.0);
            });
        }
        assert!(
            tiny() > 0.0,
            "the caller's mode is restored after the loops"
        );
    }

    /// The reduction combines neighbouring ranges only, left before right, whatever the
    /// thread count: an operation that checks adjacency (and so is not commutative) sees
    /// every index once, in order, for n around and across block and join boundaries.
    #[test]
    fn reductions_combine_neighbours_in_order_for_any_thread_count() {
        // (non-empty, first, last, every combination was of adjacent ranges)
        type Run = (bool, usize, usize, bool);
        let op = |a: Run, b: Run| -> Run {
            match (a.0, b.0) {
                (false, _) => b,
                (_, false) => a,
                _ => (true, a.1, b.2, a.3 && b.3 && a.2 + 1 == b.1),
            }
        };
        for n in [1, 255, 256, 257, 2048, 2049, 9 * 256 + 3, 100_000] {
            for threads in [1, 2, 3] {
                let r = with_threads(Some(threads), || {
                    reduce_ordered(n, (false, 0, 0, true), |i| (true, i, i, true), op)
                });
                assert_eq!(r, (true, 0, n - 1, true), "n = {n}, {threads} threads");
            }
        }
        assert_eq!(
            reduce_ordered(0, (false, 7, 7, true), |i| (true, i, i, true), op),
            (false, 7, 7, true)
        );
    }

    /// Records the execution settings in force at one point of every step.
    struct Seen(Vec<ExecSettings>);

    impl<const D: usize> crate::sim::StepHook<f64, D> for Seen {
        fn after_drift(
            &mut self,
            _: &mut crate::particles::Particles<f64, D>,
            _: &mut [crate::linalg::Vector<f64, D>],
            _: &mut [f64],
            _: &mut [f64],
        ) {
        }
        fn after_kinematics(
            &mut self,
            _: &mut crate::particles::Particles<f64, D>,
            _: &mut [crate::pd::solver::PdPoint<f64, D>],
        ) {
        }
        fn after_prepare(&mut self, _: &mut crate::sph::rates::Correction<'_, f64, D>) {
            self.0.push(ExecSettings::current());
        }
    }

    /// Two simulations of one process, built under different execution settings and stepped
    /// in turn on one thread, each step under its own settings, nothing left in force after
    /// a step, and (the settings changing no result) the same state bit for bit. Both use the
    /// default SIMD cap: with the `simd` feature the levels differ by round-off by design
    /// (features.md), so only the settings that change no bit differ here.
    #[test]
    fn two_simulations_in_one_process_keep_their_own_settings() {
        let text = include_str!("../cases/buried_charge_2d.toml");
        let case = crate::Case::from_str_with("buried_charge_2d.toml", text, &[]).unwrap();
        let a_exec = ExecSettings {
            threads: Some(1),
            schedule: Schedule::Static,
            serial: true,
            simd_cap: crate::simd::DEFAULT_CAP,
        };
        let build = || crate::Simulation::<f64, 2>::from_case(&case, "buried_charge_2d.toml");
        let mut a = a_exec.install(build).unwrap();
        let mut b = build().unwrap();
        assert_eq!(a.exec, a_exec);
        assert_eq!(b.exec, ExecSettings::DEFAULT);
        let (mut seen_a, mut seen_b) = (Seen(vec![]), Seen(vec![]));
        for _ in 0..4 {
            a.step_with(&mut seen_a).unwrap();
            assert_eq!(ExecSettings::current(), ExecSettings::DEFAULT);
            b.step_with(&mut seen_b).unwrap();
        }
        assert!(seen_a.0.iter().all(|s| *s == a_exec), "{:?}", seen_a.0);
        assert!(
            seen_b.0.iter().all(|s| *s == ExecSettings::DEFAULT),
            "{:?}",
            seen_b.0
        );
        assert_eq!(seen_a.0.len(), 4);
        // a different setting changes no bit
        let bits = |s: &crate::Simulation<f64, 2>| {
            let p = &s.particles;
            (0..p.len())
                .flat_map(|i| [p.u[i][0], p.u[i][1], p.v[i][0], p.v[i][1], p.rho[i], p.e[i]])
                .map(f64::to_bits)
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
    }

    #[test]
    fn install_restores_the_previous_settings_after_a_panic() {
        let s = ExecSettings {
            serial: true,
            ..ExecSettings::DEFAULT
        };
        let r = std::panic::catch_unwind(|| s.install(|| panic!("inside")));
        assert!(r.is_err());
        assert_eq!(ExecSettings::current(), ExecSettings::DEFAULT);
        assert!(s.install(serial));
        assert_eq!(serial(), !cfg!(feature = "rayon"));
    }
}
