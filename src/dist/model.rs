//! The communication model of distributed runs, from the decomposition code itself: the
//! RCB and ghost layers ([`super::decomp::plan`]) of a cube lattice of N particles at a given
//! rank count, and the bytes the per-step ghost exchange then moves.

use super::decomp::ghost_stats;

/// Bytes one ghost's state takes in the per-step exchange in 3D f64: u, v and the
/// acceleration (3 each), ρ, e, p, c, h, dρ/dt, de/dt (see [`super::DistSim::exchange`]).
pub const GHOST_BYTES_3D: usize = (3 * 3 + 7) * 8;

/// The TNT cube's interaction radii in lattice spacings: the neighbour reach R = 2h + skin
/// with h = 1.3 Δx and a skin of 0.5 h, and the PD horizon δ = 3.015 Δx.
pub const REACH: f64 = 2.0 * 1.3 + 0.5 * 1.3;
/// The PD horizon in lattice spacings.
pub const HORIZON: f64 = 3.015;

/// One row of the model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelRow {
    /// Particles (a cube lattice of side ⌊N^⅓⌉).
    pub particles: usize,
    /// Ranks.
    pub ranks: usize,
    /// Mean owned particles per rank.
    pub owned: f64,
    /// Ghosts per rank of this code's deep layers where every rank is at the gas (mean,
    /// max): the SPH chains everywhere.
    pub ghosts: (f64, usize),
    /// Bytes received per step by the most loaded rank (deep layers, one exchange).
    pub bytes_per_step: usize,
    /// Ranks one rank receives from (max).
    pub peers: usize,
    /// Ghosts per rank of the thin layers (one reach plus the margin, one horizon) (mean,
    /// max), with three exchanges inside each step (u, v, ρ, e; P K⁻¹, F, ρ, h, p, c; M⁻ᵀ).
    pub thin_ghosts: (f64, usize),
    /// Ghosts per rank of this code's layers for ranks away from the gas (soil only: two
    /// horizons) (mean, max).
    pub soil_ghosts: (f64, usize),
}

/// The model for `particles` particles on `ranks` ranks with ghost margin `margin` (in R).
pub fn comm_model(particles: usize, ranks: usize, margin: f64) -> ModelRow {
    let side = (particles as f64).cbrt().round() as usize;
    let mut x = Vec::with_capacity(side * side * side);
    for i in 0..side {
        for j in 0..side {
            for k in 0..side {
                x.push([i as f64, j as f64, k as f64]);
            }
        }
    }
    // the worst case: every rank at the gas (the SPH chains everywhere)
    let gas = vec![true; x.len()];
    let deep = ghost_stats(&x, &gas, 3, ranks, (2.0 + margin) * REACH, HORIZON, false);
    let thin = ghost_stats(&x, &gas, 3, ranks, (1.0 + margin) * REACH, HORIZON, true);
    // soil only: two horizons
    let soil = ghost_stats(&x, &vec![false; x.len()], 3, ranks, 0.0, HORIZON, false);
    ModelRow {
        particles: x.len(),
        ranks,
        owned: deep.mean_owned,
        ghosts: (deep.mean_ghosts, deep.max_ghosts),
        bytes_per_step: deep.max_ghosts * GHOST_BYTES_3D,
        peers: deep.max_peers,
        thin_ghosts: (thin.mean_ghosts, thin.max_ghosts),
        soil_ghosts: (soil.mean_ghosts, soil.max_ghosts),
    }
}
