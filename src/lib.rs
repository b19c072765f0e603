#![doc = include_str!("../README.md")]
//!
//! # Crate layout
//! See `ARCHITECTURE.md`. The library never prints; it logs through `log`.

// `!(x > 0.0)` is used on purpose in the validators: it also rejects NaN. Index loops run
// over several structure-of-arrays fields at once, which reads better than zipped iterators.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::manual_range_contains
)]

pub mod bench;
pub mod bonds;
pub mod case;
pub mod checkpoint;
pub mod dist;
pub mod error;
pub mod exact;
pub mod exec;
pub mod geometry;
pub mod io;
pub mod linalg;
pub mod material;
pub mod mesh;
pub mod neighbour;
pub mod output;
pub mod particles;
pub mod pd;
pub mod real;
pub mod render;
pub mod run;
pub mod session;
pub mod setup;
pub mod sim;
pub mod simd;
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

/// The text of the built-in default case (the paper's TNT cube).
pub const DEFAULT_CASE_TEXT: &str = include_str!("../cases/tnt_cube.toml");
