//! SPH rates (DESIGN §4): corrected gradient (16)–(17), continuity (18) in volume form,
//! momentum (19) and energy (20) with a pair-antisymmetric gradient, Monaghan viscosity.
//!
//! Each particle's rates are a gather over its own row of the neighbour list, so the result
//! is the same for any number of threads. Soil particles seen as SPH (pair coupling, DESIGN
//! §5) have rows listing the gas particles that see them; they receive the exact reaction of
//! each pair force and no density or energy rate.

use crate::linalg::{inverse, min_singular_value, Matrix, Vector};
use crate::neighbour::NeighbourList;
use crate::particles::Kind;
use crate::real::Real;
use crate::sph::kernel;

/// Parameters of the SPH discretisation.
#[derive(Clone, Copy, Debug)]
pub struct SphParams<T> {
    /// Monaghan viscosity α (linear term).
    pub alpha: T,
    /// Monaghan viscosity β (quadratic term).
    pub beta: T,
    /// ε in μ_AB = h v·x / (r² + ε h²).
    pub epsilon: T,
    /// Use the corrected gradient M⁻ᵀ ∇W (16)–(17).
    pub corrected_gradient: bool,
    /// Fall back to the plain gradient where σ_min(M) is below this.
    pub guard: T,
    /// h = η (m/ρ)^{1/D}.
    pub eta: T,
}

/// The rates of one particle.
#[derive(Clone, Copy, Debug)]
pub struct SphRate<T: Real, const D: usize> {
    /// Acceleration from SPH pair forces.
    pub acc: Vector<T, D>,
    /// dρ/dt (gas only).
    pub drho: T,
    /// de/dt (gas only).
    pub de: T,
}

impl<T: Real, const D: usize> Default for SphRate<T, D> {
    fn default() -> Self {
        Self {
            acc: Vector::<T, D>::zeros(),
            drho: T::zero(),
            de: T::zero(),
        }
    }
}

/// Read-only particle fields the SPH kernels need.
pub struct SphView<'a, T: Real, const D: usize> {
    /// Current positions.
    pub x: &'a [Vector<T, D>],
    /// Velocities (the predicted v at the new time level).
    pub v: &'a [Vector<T, D>],
    /// Masses.
    pub mass: &'a [T],
    /// Densities (PD particles: ρ⁰/J, Eq. 23).
    pub rho: &'a [T],
    /// Pressures (PD particles: Eq. 24).
    pub p: &'a [T],
    /// Sound speeds.
    pub c: &'a [T],
    /// Smoothing lengths.
    pub h: &'a [T],
    /// Particle kinds.
    pub kind: &'a [Kind],
}

/// M_A⁻ᵀ of the corrected gradient, M_A = Σ_B (x_B − x_A) ⊗ ∇_A W_AB V_B (17), ∇̃ = M⁻ᵀ∇W
/// (DESIGN §4: the printed (16), −M⁻¹∇W, has the wrong sign and transpose). Where σ_min(M) <
/// guard, or for a soil particle, the identity (plain gradient) is used. Returns the number
/// of guarded gas particles.
pub fn correction_matrices<T: Real, const D: usize>(
    s: &SphView<T, D>,
    list: &NeighbourList,
    params: &SphParams<T>,
    out: &mut [Matrix<T, D>],
) -> usize {
    crate::exec::for_each_mut(out, |i, m_out| {
        *m_out = Matrix::<T, D>::identity();
        if s.kind[i] != Kind::Gas || !params.corrected_gradient {
            return;
        }
        let mut m = Matrix::<T, D>::zeros();
        for &j in list.row(i) {
            let j = j as usize;
            let xij = s.x[i] - s.x[j];
            let r = xij.norm();
            let hij = T::lit(0.5) * (s.h[i] + s.h[j]);
            if r <= T::zero() || r >= T::lit(kernel::SUPPORT) * hij {
                continue;
            }
            let gw = kernel::grad_w::<T, D>(&xij, r, hij);
            let vj = s.mass[j] / s.rho[j];
            // (x_B − x_A) ⊗ ∇_A W V_B
            m += (-xij) * (gw * vj).transpose();
        }
        if min_singular_value(&m) >= params.guard {
            if let Some(inv) = inverse(&m) {
                *m_out = inv.transpose();
            }
        }
    });
    out.iter()
        .zip(s.kind)
        .filter(|(m, k)| **k == Kind::Gas && **m == Matrix::<T, D>::identity())
        .count()
}

/// The SPH rates of every particle with a row in `list`:
/// - continuity ρ̇_A = ρ_A Σ_B V_B (v_A − v_B)·∇̃_A W_AB, V_B = m_B/ρ_B (DESIGN §4);
/// - momentum a_A = −Σ_B m_B (p_A/ρ_A² + p_B/ρ_B² + Π_AB) Ĝ_AB (19), with the
///   pair-antisymmetric Ĝ_AB = ½(M_A⁻ᵀ + M_B⁻ᵀ) ∇_A W_AB, so Σ m a = 0 to round-off;
/// - energy ė_A = Σ_B m_B (p_A/ρ_A² + ½Π_AB)(v_A − v_B)·Ĝ_AB for gas–gas pairs (the pair
///   sum of this is the symmetric (20), so Σ m (e + ½v²) is conserved exactly by the
///   semi-discrete equations, and an expanding particle's e falls as −p dV/m); for a gas–soil
///   pair the gas takes the whole pair work m_B S_AB (v_A − v_B)·Ĝ_AB (DESIGN §5; half of it
///   under the paper's literal coupling, where the soil does not receive the reaction).
///
/// Monaghan viscosity: Π_AB = (−α c̄ μ + β μ²)/ρ̄ for v_AB·x_AB < 0, μ = h v_AB·x_AB/(r² + εh²).
pub fn rates<T: Real, const D: usize>(
    s: &SphView<T, D>,
    list: &NeighbourList,
    minv_t: &[Matrix<T, D>],
    params: &SphParams<T>,
    paper_coupling: bool,
    out: &mut [SphRate<T, D>],
) {
    let half = T::lit(0.5);
    // share of a gas–soil pair's work the gas takes: all of it (pair coupling, DESIGN §5) or
    // half, as the symmetric (20) reads (the paper's literal coupling)
    let soil_share = if paper_coupling { half } else { T::one() };
    let two = T::lit(kernel::SUPPORT);
    crate::exec::for_each_mut(out, |i, o| {
        *o = SphRate::default();
        let row = list.row(i);
        if row.is_empty() {
            return;
        }
        let xi = s.x[i];
        let vi = s.v[i];
        let rhoi = s.rho[i];
        let pi_r2 = s.p[i] / (rhoi * rhoi);
        let gas_i = s.kind[i] == Kind::Gas;
        let mut acc = Vector::<T, D>::zeros();
        let mut drho = T::zero();
        let mut de = T::zero();
        for &j in row {
            let j = j as usize;
            let xij = xi - s.x[j];
            let r2 = xij.norm_squared();
            let hij = half * (s.h[i] + s.h[j]);
            let r = r2.sqrt();
            if r <= T::zero() || r >= two * hij {
                continue;
            }
            let gw = kernel::grad_w::<T, D>(&xij, r, hij);
            let gi = minv_t[i] * gw;
            let gpair = (gi + minv_t[j] * gw) * half;
            let vij = vi - s.v[j];
            let rhoj = s.rho[j];
            let vdotx = vij.dot(&xij);
            let visc = if vdotx < T::zero() {
                let mu = hij * vdotx / (r2 + params.epsilon * hij * hij);
                let cbar = half * (s.c[i] + s.c[j]);
                let rhobar = half * (rhoi + rhoj);
                (-params.alpha * cbar * mu + params.beta * mu * mu) / rhobar
            } else {
                T::zero()
            };
            let pj_r2 = s.p[j] / (rhoj * rhoj);
            let spair = pi_r2 + pj_r2 + visc;
            let mj = s.mass[j];
            acc -= gpair * (mj * spair);
            if gas_i {
                drho += mj / rhoj * vij.dot(&gi);
                let w = vij.dot(&gpair);
                if s.kind[j] == Kind::Gas {
                    de += mj * (pi_r2 + half * visc) * w;
                } else {
                    de += soil_share * mj * spair * w;
                }
            }
        }
        o.acc = acc;
        if gas_i {
            o.drho = rhoi * drho;
            o.de = de;
        }
    });
}
