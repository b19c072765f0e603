//! Structure-of-arrays particle storage (DESIGN §2).
//!
//! Every field is its own contiguous array indexed by particle, so a kernel reads only the
//! arrays it needs and a later distributed backend can own a contiguous sub-range.

use crate::linalg::Vector;
use crate::real::Real;

/// What a particle discretises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Kind {
    /// An SPH particle of explosive gas.
    Gas = 0,
    /// A peridynamic particle of soil.
    Soil = 1,
}

impl Kind {
    /// The integer written to output files (0 gas, 1 soil).
    pub fn code(self) -> i32 {
        self as i32
    }
}

/// The particle state of a run: reference configuration, motion and the SPH fields.
#[derive(Clone, Debug, Default)]
pub struct Particles<T: Real, const D: usize> {
    /// Stable particle id (generation order), written to output.
    pub id: Vec<u32>,
    /// Gas (SPH) or soil (PD).
    pub kind: Vec<Kind>,
    /// Index into the run's material table.
    pub material: Vec<u16>,
    /// Reference position X.
    pub x0: Vec<Vector<T, D>>,
    /// Displacement u (current position x = X + u; u is stored, not x, for precision).
    pub u: Vec<Vector<T, D>>,
    /// Velocity v.
    pub v: Vec<Vector<T, D>>,
    /// Reference volume V⁰.
    pub volume0: Vec<T>,
    /// Reference density ρ⁰.
    pub rho0: Vec<T>,
    /// Mass m = ρ⁰ V⁰.
    pub mass: Vec<T>,
    /// Current density ρ (SPH: evolved by continuity; PD: ρ⁰/J, Eq. 23).
    pub rho: Vec<T>,
    /// Specific internal energy e (SPH gas).
    pub e: Vec<T>,
    /// Pressure p (SPH: equation of state; PD: −tr σ / 3, Eq. 24).
    pub p: Vec<T>,
    /// Sound speed c.
    pub c: Vec<T>,
    /// Smoothing length h (SPH, and PD particles when they are seen as SPH).
    pub h: Vec<T>,
    /// Lattice spacing Δx the particle was generated with.
    pub spacing: Vec<T>,
}

impl<T: Real, const D: usize> Particles<T, D> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x0.len()
    }

    /// `true` when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.x0.is_empty()
    }

    /// Current position x = X + u of particle `i`.
    #[inline]
    pub fn x(&self, i: usize) -> Vector<T, D> {
        self.x0[i] + self.u[i]
    }

    /// Number of particles of a kind.
    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Appends one particle at rest with the given reference state.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        kind: Kind,
        material: u16,
        x0: Vector<T, D>,
        volume: T,
        rho0: T,
        spacing: T,
        v: Vector<T, D>,
        e: T,
    ) {
        self.id.push(self.x0.len() as u32);
        self.kind.push(kind);
        self.material.push(material);
        self.x0.push(x0);
        self.u.push(Vector::<T, D>::zeros());
        self.v.push(v);
        self.volume0.push(volume);
        self.rho0.push(rho0);
        self.mass.push(rho0 * volume);
        self.rho.push(rho0);
        self.e.push(e);
        self.p.push(T::zero());
        self.c.push(T::zero());
        self.h.push(spacing);
        self.spacing.push(spacing);
    }

    /// Keeps only the particles for which `keep[i]` is true (ids are kept).
    pub fn retain(&mut self, keep: &[bool]) {
        fn filt<X: Clone>(v: &mut Vec<X>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap());
        }
        filt(&mut self.id, keep);
        filt(&mut self.kind, keep);
        filt(&mut self.material, keep);
        filt(&mut self.x0, keep);
        filt(&mut self.u, keep);
        filt(&mut self.v, keep);
        filt(&mut self.volume0, keep);
        filt(&mut self.rho0, keep);
        filt(&mut self.mass, keep);
        filt(&mut self.rho, keep);
        filt(&mut self.e, keep);
        filt(&mut self.p, keep);
        filt(&mut self.c, keep);
        filt(&mut self.h, keep);
        filt(&mut self.spacing, keep);
    }

    /// Renumbers ids 0..n in storage order.
    pub fn renumber(&mut self) {
        for (i, id) in self.id.iter_mut().enumerate() {
            *id = i as u32;
        }
    }
}
