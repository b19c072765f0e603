//! The MPI world as a [`Comm`] (feature `mpi`, through rsmpi). Only the thread that
//! initialised MPI calls it; rayon's threads never do.

use super::comm::Comm;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;

/// The MPI world communicator (MPI is finalised when it is dropped).
pub struct MpiComm {
    world: SimpleCommunicator,
    _universe: mpi::environment::Universe,
}

// The communicator is only used from the thread that initialised MPI (the run's main
// thread); `Comm` asks for Send + Sync so that a `&dyn Comm` can sit in the run's state.
unsafe impl Send for MpiComm {}
unsafe impl Sync for MpiComm {}

impl MpiComm {
    /// Initialises MPI (`None` when it already was).
    pub fn init() -> Option<MpiComm> {
        let universe = mpi::initialize()?;
        Some(MpiComm {
            world: universe.world(),
            _universe: universe,
        })
    }
}

fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect()
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }
    fn size(&self) -> usize {
        self.world.size() as usize
    }
    fn alltoallv(&self, mut send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let n = self.size();
        let me = self.rank();
        assert_eq!(send.len(), n);
        // this rank's own message does not go through MPI (at a redistribution it is most
        // of the data); every message carries one leading byte, so that no buffer MPI sees
        // is empty
        let own = std::mem::take(&mut send[me]);
        let scounts: Vec<Count> = send.iter().map(|b| b.len() as Count + 1).collect();
        let mut rcounts = vec![0 as Count; n];
        self.world.all_to_all_into(&scounts[..], &mut rcounts[..]);
        let sdispl = displacements(&scounts);
        let rdispl = displacements(&rcounts);
        let mut flat: Vec<u8> = Vec::with_capacity(scounts.iter().map(|&c| c as usize).sum());
        for b in &send {
            flat.push(0);
            flat.extend_from_slice(b);
        }
        drop(send);
        let total: usize = rcounts.iter().map(|&c| c as usize).sum();
        let mut buf = vec![0u8; total];
        {
            let sp = Partition::new(&flat[..], &scounts[..], &sdispl[..]);
            let mut rp = PartitionMut::new(&mut buf[..], &rcounts[..], &rdispl[..]);
            self.world.all_to_all_varcount_into(&sp, &mut rp);
        }
        drop(flat);
        let mut own = Some(own);
        (0..n)
            .map(|r| {
                if r == me {
                    return own.take().expect("once");
                }
                let a = rdispl[r] as usize;
                buf[a + 1..a + rcounts[r] as usize].to_vec()
            })
            .collect()
    }
    fn allgather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let n = self.size();
        let mut padded = Vec::with_capacity(mine.len() + 1);
        padded.push(0u8);
        padded.extend_from_slice(&mine);
        drop(mine);
        let mine = padded;
        let mut counts = vec![0 as Count; n];
        self.world
            .all_gather_into(&(mine.len() as Count), &mut counts[..]);
        let displ = displacements(&counts);
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let mut buf = vec![0u8; total];
        {
            let mut rp = PartitionMut::new(&mut buf[..], &counts[..], &displ[..]);
            self.world.all_gather_varcount_into(&mine[..], &mut rp);
        }
        (0..n)
            .map(|r| {
                let a = displ[r] as usize;
                buf[a + 1..a + counts[r] as usize].to_vec()
            })
            .collect()
    }
    fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

/// Aborts every rank of the MPI world (from a panic hook: MPI is initialised).
pub fn abort_world(code: i32) -> ! {
    SimpleCommunicator::world().abort(code)
}
