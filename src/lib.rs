//! Explosions in soil: the soil as state-based (correspondence) peridynamic particles with
//! Drucker–Prager plasticity, the explosive gas as SPH particles, coupled both ways (Fan & Li
//! 2016, *Comp. Part. Mech.*), in parallel on one machine (rayon) or over MPI, written out as
//! VTK series for ParaView.
//!
//! The `pdsph` program (`cargo install --path .` in a checkout, or `target/release/pdsph`
//! after `cargo build --release`) runs TOML case files: `pdsph run CASE.toml --out DIR`, `pdsph check CASE.toml`,
//! `pdsph render DIR`; the repository's README lists the shipped cases and every output
//! file. This library is what it runs, for use from Rust:
//!
//! - [`Case`]: a case file (or one built in code with [`Case::new`]), with `--set`-style
//!   overrides ([`Case::load`], [`Case::from_str_with`]);
//! - [`Simulation`]: the state and the time integrator, generic over the precision
//!   ([`Real`]: `f32`, `f64`) and the dimension `D` = 1, 2, 3; [`Simulation::from_case`],
//!   [`Simulation::step`], [`Simulation::summary`];
//! - [`run::run_case`]: a whole run with its output directory ([`output`]), checkpoints
//!   ([`checkpoint`]) and the record of the case it ran ([`provenance`]);
//! - [`check::check_case`]: the counts, memory, time step and output size of a case without
//!   running it; [`render`]: cross-section pictures of a finished run.
//!
//! ```no_run
//! use pdsph::{Case, Simulation};
//! let case = Case::load(std::path::Path::new("cases/sod_1d.toml"), &["time.end=0.1".into()])?;
//! let mut sim = Simulation::<f64, 1>::from_case(&case, "sod_1d.toml")?;
//! while sim.time < case.time.end - 0.5 * sim.dt {
//!     sim.step()?;
//! }
//! println!("kinetic energy {:e} J", sim.summary().kinetic);
//! # Ok::<(), pdsph::Error>(())
//! ```
//!
//! Results are bitwise the same for any thread count, loop schedule and number of MPI ranks.
//! The library never prints; it logs through [`log`] (the program shows the messages on
//! standard error; set `RUST_LOG`, e.g. `RUST_LOG=pdsph=debug`, to choose them).
//!
//! # Crate layout
//! See the repository's `ARCHITECTURE.md`; the equations each module implements, with the paper's numbers and
//! its departures from the paper, are in `docs/method.md`.

#![warn(missing_docs)]
// `!(x > 0.0)` is used on purpose in the validators: it also rejects NaN. Index loops run
// over several structure-of-arrays fields at once, which reads better than zipped iterators.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::manual_range_contains
)]

pub mod bench;
pub mod bonds;
pub mod boundary;
pub mod case;
pub mod check;
pub mod contact;
pub mod coupling;
pub mod dist;
mod driver;
pub mod error;
pub mod exact;
pub mod exec;
pub mod gauge;
pub mod geometry;
pub mod io;
pub mod linalg;
pub mod material;
pub mod neighbour;
pub mod particles;
pub mod pd;
pub mod provenance;
pub mod real;
pub mod render;
pub mod run;
pub mod session;
pub mod sim;
pub mod simd;
pub mod sph;
pub mod symmetry;
pub mod timing;

/// Checkpoints ([`io::checkpoint`], kept at this path for callers of the library).
pub use io::checkpoint;
/// A run's output directory and frames ([`io::frames`], kept at this path for callers).
pub use io::frames as output;

pub use case::Case;
pub use error::{Error, Result};
pub use particles::{Kind, Particles};
pub use real::Real;
pub use sim::{Simulation, Summary};

/// The case `pdsph run` runs without an argument (the README's main command).
pub const DEFAULT_CASE: &str = "cases/tnt_cube.toml";

/// The text of the built-in default case (the paper's TNT cube on its graded mesh).
pub const DEFAULT_CASE_TEXT: &str = include_str!("../cases/tnt_cube.toml");

/// The text of the TNT cube on a uniform 1 mm lattice (`cases/tnt_cube_uniform.toml`).
pub const UNIFORM_CASE_TEXT: &str = include_str!("../cases/tnt_cube_uniform.toml");

/// The text of the SPH speed benchmark (`cases/gas_blast_3d.toml`): LAMMPS's `sph/idealgas`
/// blast set-up, run by `pdsph bench gas-blast`.
pub const GAS_BLAST_CASE_TEXT: &str = include_str!("../cases/gas_blast_3d.toml");
