//! The message passing a distributed run needs, behind one small trait: the MPI world
//! (feature `mpi`, module `dist::mpi`) or ranks that are threads of one process ([`LocalComm`],
//! used by the tests of the default build, which need no MPI).
//!
//! Every collective is deterministic: reductions gather the ranks' values and add them in
//! rank order on every rank, so all ranks hold the same bits.

use crate::io::codec::{bytes_to_f64s, f64s_to_bytes};
use std::sync::{Arc, Barrier, Mutex};

/// The numbers of every rank's message of a reduction (each rank sends whole `f64`s).
fn numbers(b: &[u8]) -> Vec<f64> {
    bytes_to_f64s(b).expect("a reduction message of whole f64s")
}

/// A communicator over `size()` ranks.
pub trait Comm: Send + Sync {
    /// This rank (0-based).
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Sends `send[r]` to rank `r` for every r; returns what each rank sent to this one.
    fn alltoallv(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>>;
    /// Every rank's bytes, in rank order, on every rank.
    fn allgather(&self, mine: Vec<u8>) -> Vec<Vec<u8>>;
    /// Ends the whole job at once (after `message` is printed by the caller).
    fn abort(&self, code: i32) -> !;

    /// Σ over ranks of each entry, added in rank order.
    fn allreduce_sum(&self, x: &mut [f64]) {
        let all = self.allgather(f64s_to_bytes(x));
        x.iter_mut().for_each(|v| *v = 0.0);
        for b in &all {
            for (v, y) in x.iter_mut().zip(numbers(b)) {
                *v += y;
            }
        }
    }

    /// Largest value over ranks of each entry.
    fn allreduce_max(&self, x: &mut [f64]) {
        let all = self.allgather(f64s_to_bytes(x));
        x.iter_mut().for_each(|v| *v = f64::NEG_INFINITY);
        for b in &all {
            for (v, y) in x.iter_mut().zip(numbers(b)) {
                *v = v.max(y);
            }
        }
    }
}

/// The first non-empty message of all ranks (by rank) and the rank that sent it, on every
/// rank: how one rank's error becomes every rank's.
pub fn first_message(comm: &dyn Comm, mine: String) -> Option<(usize, String)> {
    comm.allgather(mine.into_bytes())
        .into_iter()
        .enumerate()
        .find(|(_, b)| !b.is_empty())
        .map(|(r, b)| (r, String::from_utf8_lossy(&b).into_owned()))
}

struct Shared {
    size: usize,
    barrier: Barrier,
    /// mailbox[from * size + to]
    mail: Mutex<Vec<Vec<u8>>>,
}

/// Ranks that are threads of one process: [`LocalComm::run`] starts `size` threads, each
/// with its own communicator, and returns their results in rank order.
pub struct LocalComm {
    rank: usize,
    shared: Arc<Shared>,
}

impl LocalComm {
    /// Runs `f(comm)` on `size` threads (ranks) and returns the results by rank. A panic on
    /// one rank is re-raised here after the others have finished or panicked too.
    pub fn run<R: Send>(size: usize, f: impl Fn(&LocalComm) -> R + Sync) -> Vec<R> {
        assert!(size >= 1);
        let shared = Arc::new(Shared {
            size,
            barrier: Barrier::new(size),
            mail: Mutex::new(vec![Vec::new(); size * size]),
        });
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..size)
                .map(|rank| {
                    let shared = shared.clone();
                    let f = &f;
                    std::thread::Builder::new()
                        .name(format!("rank {rank}"))
                        .stack_size(64 << 20)
                        .spawn_scoped(s, move || f(&LocalComm { rank, shared }))
                        .expect("thread")
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                .collect()
        })
    }
}

impl Comm for LocalComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.shared.size
    }
    fn alltoallv(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let n = self.shared.size;
        assert_eq!(send.len(), n);
        {
            let mut m = self.shared.mail.lock().expect("mailbox");
            for (to, b) in send.into_iter().enumerate() {
                m[self.rank * n + to] = b;
            }
        }
        self.shared.barrier.wait();
        let out = {
            let mut m = self.shared.mail.lock().expect("mailbox");
            (0..n)
                .map(|from| std::mem::take(&mut m[from * n + self.rank]))
                .collect()
        };
        self.shared.barrier.wait();
        out
    }
    fn allgather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let n = self.shared.size;
        self.alltoallv(vec![mine; n])
    }
    fn abort(&self, code: i32) -> ! {
        panic!("rank {} aborted the job (code {code})", self.rank)
    }
}
