//! State-based correspondence peridynamics for the soil (Fan & Li 2016, §2.1, §3.2, §4.1).
//!
//! - [`kinematics`](mod@kinematics): shape tensor (5), deformation gradient (8)–(9), Hughes–Winget midpoint
//!   kinematics (42)–(47), free-particle detection;
//! - [`force`]: the force gather (10)/(25), zero-energy-mode stabilisation, bond failure;
//! - [`bondloop`]: the packed (and SIMD) bond loops of the solver's update;
//! - [`family`]: the families (bond lists, CSR) and their queries, built by [`family_build`]
//!   from the horizon search ([`crate::neighbour::horizon`]) and the bond geometry table
//!   ([`bond_geometry`]).
//!
//! The influence function and the public paths of the families are in [`crate::bonds`].

pub mod bond_geometry;
pub mod bondloop;
#[cfg(target_arch = "x86_64")]
mod bondloop_sse2;
pub mod family;
pub mod family_build;
#[cfg(test)]
mod family_tests;
pub mod force;
pub mod influence;
pub mod kinematics;
pub mod solver;
#[cfg(test)]
pub(crate) mod test_lattice;

pub use force::{
    bond_overstretched, bond_stretch, break_bonds, critical_stretch_from_energy_release,
    micro_modulus, pd_acceleration, pd_acceleration_stabilised, pd_accelerations,
    pd_accelerations_stabilised, stabilisation_coefficient, Stabilisation,
};
pub use kinematics::{
    deformation_gradient, deformation_gradients, kinematics_from_sums, shape_inverse, shape_of,
    shape_tensor, step_kinematics, step_kinematics_all, Kinematics, ShapeState, FREE_THRESHOLD,
};
