//! State-based correspondence peridynamics for the soil (Fan & Li 2016, §2.1, §3.2, §4.1).
//!
//! - [`kinematics`](mod@kinematics): shape tensor (5), deformation gradient (8)–(9), Hughes–Winget midpoint
//!   kinematics (42)–(47), free-particle detection;
//! - [`force`]: the force gather (10)/(25), zero-energy-mode stabilisation, bond failure;
//! - [`bondloop`]: the packed (and SIMD) bond loops of the solver's update.
//!
//! Families (bonds) live in [`crate::bonds`].

pub mod bondloop;
pub mod force;
pub mod influence;
pub mod kinematics;
pub mod solver;

pub use force::{
    bond_overstretched, bond_stretch, break_bonds, critical_stretch_from_energy_release,
    micro_modulus, pd_acceleration, pd_acceleration_stabilised, pd_accelerations,
    pd_accelerations_stabilised, stabilisation_coefficient, Stabilisation,
};
pub use kinematics::{
    deformation_gradient, deformation_gradients, kinematics_from_sums, shape_inverse, shape_of,
    shape_tensor, step_kinematics, step_kinematics_all, Kinematics, ShapeState, FREE_THRESHOLD,
};
