//! Structure-of-arrays particle storage (docs/method.md §2.1).
//!
//! Every field is its own contiguous array indexed by particle, so a kernel reads only the
//! arrays it needs; a rank of a distributed run ([`crate::dist`]) holds its part the same way.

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

/// The storage order of the particles after set-up (`[neighbour] reorder`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reorder {
    /// Along a Morton curve of the reference positions ([`Particles::morton_order`]).
    #[default]
    Morton,
    /// Generation order (the ids).
    None,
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

    /// Reorders the storage: the particle at new position `i` is the old `perm[i]` (ids move
    /// with their particles). `perm` must be a permutation of `0..len()`.
    pub fn permute(&mut self, perm: &[usize]) {
        assert_eq!(perm.len(), self.len());
        fn take<X: Clone>(v: &mut Vec<X>, perm: &[usize]) {
            *v = perm.iter().map(|&i| v[i].clone()).collect();
        }
        take(&mut self.id, perm);
        take(&mut self.kind, perm);
        take(&mut self.material, perm);
        take(&mut self.x0, perm);
        take(&mut self.u, perm);
        take(&mut self.v, perm);
        take(&mut self.volume0, perm);
        take(&mut self.rho0, perm);
        take(&mut self.mass, perm);
        take(&mut self.rho, perm);
        take(&mut self.e, perm);
        take(&mut self.p, perm);
        take(&mut self.c, perm);
        take(&mut self.h, perm);
        take(&mut self.spacing, perm);
    }

    /// The storage order along a Morton (Z-order) curve of the reference positions: X is
    /// quantised on a grid of the smallest lattice spacing (coarser if the extent needs more
    /// than the 64/D bits of a coordinate) and the coordinates' bits are interleaved; ties
    /// keep the storage order. Neighbours in space then sit close in memory.
    pub fn morton_order(&self) -> Vec<usize> {
        let n = self.len();
        let bits = (64 / D.max(1)).min(32) as u32;
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for x in &self.x0 {
            for k in 0..D {
                lo[k] = lo[k].min(x[k].to_f64());
                hi[k] = hi[k].max(x[k].to_f64());
            }
        }
        let extent = (0..D).map(|k| hi[k] - lo[k]).fold(0.0_f64, f64::max);
        let dx = self
            .spacing
            .iter()
            .map(|s| s.to_f64())
            .filter(|s| *s > 0.0)
            .fold(f64::INFINITY, f64::min);
        let max_q = ((1u64 << bits) - 1) as f64;
        let cell = dx.max(extent / max_q);
        if n < 2 || !(cell > 0.0 && cell.is_finite()) {
            return (0..n).collect();
        }
        let code = |x: &Vector<T, D>| -> u64 {
            let mut c = 0u64;
            let q: [u64; D] = std::array::from_fn(|k| {
                // round to the nearest grid point: lattice points land exactly on one
                (((x[k].to_f64() - lo[k]) / cell).round()).clamp(0.0, max_q) as u64
            });
            for b in 0..bits {
                for (k, qk) in q.iter().enumerate() {
                    c |= ((qk >> b) & 1) << (b as usize * D + k);
                }
            }
            c
        };
        let mut keyed: Vec<(u64, usize)> = self.x0.iter().map(code).zip(0..n).collect();
        keyed.sort_unstable();
        keyed.into_iter().map(|(_, i)| i).collect()
    }

    /// Renumbers ids 0..n in storage order.
    pub fn renumber(&mut self) {
        for (i, id) in self.id.iter_mut().enumerate() {
            *id = i as u32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_order_is_a_z_curve_and_permute_keeps_ids() {
        let mut p = Particles::<f64, 2>::default();
        for j in 0..4 {
            for i in 0..4 {
                let x = Vector::<f64, 2>::new(i as f64 * 0.1, j as f64 * 0.1);
                p.push(Kind::Soil, 0, x, 0.01, 1.0, 0.1, x, 0.0);
            }
        }
        let perm = p.morton_order();
        // the Z pattern of a 4 × 4 block (x fastest in the generation order)
        assert_eq!(
            perm,
            vec![0, 1, 4, 5, 2, 3, 6, 7, 8, 9, 12, 13, 10, 11, 14, 15]
        );
        p.permute(&perm);
        for (k, &i) in perm.iter().enumerate() {
            assert_eq!(p.id[k] as usize, i);
            assert_eq!(p.v[k], p.x0[k]);
            assert_eq!(p.x0[k][0], (i % 4) as f64 * 0.1);
        }
    }
}
