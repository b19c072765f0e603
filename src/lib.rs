#![doc = include_str!("../README.md")]
//!
//! # Crate layout
//! See `ARCHITECTURE.md`. The library never prints; it logs through `log`.

pub mod bonds;
pub mod case;
pub mod error;
pub mod exact;
pub mod exec;
pub mod geometry;
pub mod io;
pub mod linalg;
pub mod material;
pub mod neighbour;
pub mod output;
pub mod particles;
pub mod pd;
pub mod real;
pub mod run;
pub mod setup;
pub mod sim;
pub mod soil;
pub mod sph;
pub mod timing;

pub use case::Case;
pub use error::{Error, Result};
pub use particles::{Kind, Particles};
pub use real::Real;
pub use sim::{Simulation, Summary};

/// The case `pdsph run` runs without an argument (the README's main command).
pub const DEFAULT_CASE: &str = "cases/tnt_cube.toml";
