//! The PD bonds: the influence function, and the public paths of the PD families
//! ([`crate::pd::family`]), their build ([`crate::pd::family_build`]) and the horizon search
//! ([`crate::neighbour::horizon`]).

pub use crate::neighbour::horizon::{
    FamilySearch, GRID_CELLS_PER_MEMBER, GRID_REACH, HORIZON_TOLERANCE,
};
pub use crate::pd::bond_geometry::BondTable;
pub use crate::pd::family::Families;
pub use crate::pd::family_build::{build_families, build_families_with};

/// Regular lattices for the tests of the PD modules.
#[cfg(test)]
pub(crate) use crate::pd::test_lattice as lattice;

pub use crate::pd::influence::Influence;
