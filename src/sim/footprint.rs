//! What a simulation holds in memory, structure by structure (`pdsph run --memory`): the
//! bytes of each structure's buffers (their capacities, which is what the allocator holds),
//! per particle and per directed bond, to set against the estimate made from the case
//! before the run ([`crate::case::memory`]) and the process's peak resident set.
//!
//! Counted are the buffers the solver keeps between steps. Not counted: the neighbour
//! search's cell grid (rebuilt at each list build), the frame copy in flight, the
//! checkpoint of the last good frame and the contact's state.

use super::Simulation;
use crate::real::Real;

/// Bytes held by a vector's buffer: its capacity, not its length.
#[inline]
pub fn vec_bytes<X>(v: &Vec<X>) -> usize {
    v.capacity() * std::mem::size_of::<X>()
}

/// The bytes each structure of a simulation holds, with the counts that make them per
/// particle and per bond.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Footprint {
    /// (structure, bytes), in the order of the step.
    pub parts: Vec<(&'static str, usize)>,
    /// Particles (own and images).
    pub particles: usize,
    /// PD particles.
    pub soil: usize,
    /// Directed PD bonds (each bond A–B is two: A→B and B→A).
    pub bonds: usize,
    /// Bytes of the arrays with one entry per directed bond (neighbour, broken flag,
    /// geometry), the bulk of the `"PD bonds"` part.
    pub bond_bytes: usize,
}

impl Footprint {
    /// All the structures' bytes.
    pub fn total(&self) -> usize {
        self.parts.iter().map(|p| p.1).sum()
    }

    /// Bytes per particle.
    pub fn per_particle(&self) -> f64 {
        self.total() as f64 / self.particles.max(1) as f64
    }

    /// Bytes per directed bond of the bonds' own arrays (0 without bonds).
    pub fn per_bond(&self) -> f64 {
        if self.bonds == 0 {
            0.0
        } else {
            self.bond_bytes as f64 / self.bonds as f64
        }
    }

    /// One line: the total, per particle and per bond, then each structure.
    pub fn line(&self) -> String {
        let mb = |b: usize| b as f64 / 1e6;
        let mut s = format!(
            "{:.1} MB in the solver's structures, {:.0} B per particle",
            mb(self.total()),
            self.per_particle()
        );
        if self.bonds > 0 {
            s.push_str(&format!(
                " ({} directed bonds, {:.1} B each, {:.0} per PD particle)",
                self.bonds,
                self.per_bond(),
                self.bonds as f64 / self.soil.max(1) as f64
            ));
        }
        s.push(':');
        for (k, (name, b)) in self.parts.iter().enumerate() {
            let sep = if k == 0 { " " } else { ", " };
            s.push_str(&format!("{sep}{name} {:.1} MB", mb(*b)));
        }
        s
    }
}

impl<T: Real, const D: usize> Simulation<T, D> {
    /// The bytes each structure of the simulation holds now.
    pub fn footprint(&self) -> Footprint {
        let step_arrays = vec_bytes(&self.acc)
            + vec_bytes(&self.drho)
            + vec_bytes(&self.de)
            + vec_bytes(&self.x)
            + vec_bytes(&self.v_pred)
            + vec_bytes(&self.rho_pred)
            + vec_bytes(&self.e_pred)
            + vec_bytes(&self.rate)
            + vec_bytes(&self.reach)
            + vec_bytes(&self.query)
            + vec_bytes(&self.member)
            + vec_bytes(&self.gas_eos);
        let mut parts = vec![
            ("particle fields", self.particles.heap_bytes()),
            ("step arrays", step_arrays),
            ("SPH neighbour list", self.neighbours.heap_bytes()),
            ("SPH work", self.sph_work.heap_bytes()),
        ];
        let (mut soil, mut bonds, mut bond_bytes) = (0, 0, 0);
        if let Some(pd) = &self.pd {
            let fam = &pd.families;
            bonds = fam.neighbour.len();
            bond_bytes = fam.bond_bytes();
            soil = pd.member.iter().filter(|&&m| m).count();
            parts.push(("PD bonds", fam.heap_bytes()));
            parts.push(("PD point state", pd.point_bytes()));
        }
        Footprint {
            parts,
            particles: self.particles.len(),
            soil,
            bonds,
            bond_bytes,
        }
    }
}

/// Hands the allocator's free pages back to the system (glibc `malloc_trim(0)`; a no-op
/// elsewhere). The family build frees its search's per-block bond lists (about the size of
/// the bonds' neighbour array) once the rows are copied out; glibc keeps such small freed
/// blocks in its arenas, so without this the resident set of a large run stays that much
/// above what its structures hold for the whole run.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn malloc_trim(pad: usize) -> std::ffi::c_int;
        }
        // SAFETY: malloc_trim only returns whole free pages of the heap to the kernel; it
        // takes the arenas' locks and touches no live allocation.
        unsafe {
            malloc_trim(0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vec_bytes_counts_the_capacity() {
        let mut v: Vec<f64> = Vec::with_capacity(10);
        v.push(1.0);
        assert_eq!(vec_bytes(&v), 80);
        let w: Vec<[u32; 3]> = vec![[0; 3]; 7];
        assert_eq!(vec_bytes(&w), w.capacity() * 12);
    }
}
