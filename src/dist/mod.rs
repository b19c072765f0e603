//! Distributed runs: the particles split among ranks by space (recursive coordinate
//! bisection), each rank a [`DistSim`] holding its owned particles and ghost layers (thin, the
//! default, with three exchanges inside a step, or deep, with one after it), migration and rebalancing by redistribution. See
//! [`runner`] for the scheme and ARCHITECTURE.md for the choices.
//!
//! The ranks talk through [`Comm`]: the MPI world with the `mpi` feature, or threads of one
//! process ([`LocalComm`]) in the default build and its tests.

pub mod comm;
pub mod decomp;
pub mod model;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod run;
pub mod runner;

pub use comm::{Comm, LocalComm};
pub use decomp::{ghost_stats, Aabb, GhostStats, Rcb};
pub use run::run_distributed;
pub use runner::{DistOptions, DistSim, DistStats, Snapshot};
