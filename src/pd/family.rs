//! The PD families (bond lists) in compressed-row (CSR) form and their queries (bonds of a
//! particle, the reverse bond, bond geometry, damage, intact shape tensors).
//!
//! The family H_A of a PD particle A (Fan & Li 2016, §2.1) holds the PD particles B with
//! |ξ| ≤ δ_AB, ξ = X_B − X_A (Eq. (1)), in the reference configuration. The horizon of a
//! pair is the symmetric δ_AB = ½(δ_A + δ_B), so that the bond set is symmetric
//! (B ∈ H_A ⇔ A ∈ H_B, docs/method.md §2.3) and pair forces are action–reaction.
//!
//! Bonds of particle `i` occupy the slots `offsets[i]..offsets[i + 1]` of every per-bond array;
//! within a family the neighbours are sorted by index, so the layout is deterministic. The
//! families are built by [`super::family_build`].

use crate::exec::for_each_mut;
use crate::linalg::{Matrix, Vector};
use crate::real::Real;
use std::ops::Range;

/// Where A = `a` stands, or would stand, in the sorted CSR row of `j`: `offsets[j]` plus the
/// number of j's neighbours below `a` (the slot of the bond j→a when the bond exists).
#[inline]
pub(crate) fn slot_in_row(offsets: &[usize], neighbour: &[u32], j: usize, a: usize) -> usize {
    let row = &neighbour[offsets[j]..offsets[j + 1]];
    offsets[j] + row.partition_point(|&i| (i as usize) < a)
}

/// All PD families, one CSR row per particle (non-members have empty rows).
#[derive(Clone, Debug)]
pub struct Families<T: Real, const D: usize> {
    /// Row starts, `n + 1` entries; the bonds of `i` are `offsets[i]..offsets[i + 1]`.
    pub offsets: Vec<usize>,
    /// For each bond A→B, the index of B.
    pub neighbour: Vec<u32>,
    /// For each bond A→B, the reference bond ξ = X_B − X_A (Eq. (1)). Empty once the
    /// geometry table is built (see [`Self::geo_table`]): read bonds through [`Self::xw`].
    pub xi: Vec<Vector<T, D>>,
    /// For each bond A→B, ω(|ξ|) V_B (influence times the neighbour's reference volume).
    /// Empty once the geometry table is built: read bonds through [`Self::xw`].
    pub weight: Vec<T>,
    /// For each bond, whether it is broken (always equal for A→B and B→A).
    pub broken: Vec<bool>,
    /// Family size at construction, per particle (for the damage).
    pub initial_count: Vec<u32>,
    /// The distinct (ξ, ω V_B) pairs of the bonds (bitwise), in order of first appearance,
    /// when there are at most a quarter as many as bonds (a lattice: a few per lattice
    /// offset; the paper's graded cube: one per 12 bonds); empty otherwise. The bond loops
    /// then stream a 2- or 4-byte index per bond instead of 4–8 values.
    pub geo_table: Vec<(Vector<T, D>, T)>,
    /// Per bond, the index of its (ξ, ω V_B) in `geo_table` ([`GeoIds::None`] when the table
    /// is unused).
    pub geo: GeoIds,
}

/// Per bond, the index of its (ξ, ω V_B) in [`Families::geo_table`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum GeoIds {
    /// No table: the bonds store ξ and ω V_B ([`Families::xi`], [`Families::weight`]).
    #[default]
    None,
    /// 2-byte ids, for a table of at most 65,536 entries (a lattice).
    Narrow(Vec<u16>),
    /// 4-byte ids, for a larger table (a graded mesh).
    Wide(Vec<u32>),
}

impl GeoIds {
    /// `true` when there is no table.
    #[inline]
    pub fn is_empty(&self) -> bool {
        matches!(self, GeoIds::None)
    }

    /// The table index of bond `b`.
    ///
    /// # Panics
    /// Without a table, or when `b` is out of range.
    #[inline(always)]
    pub fn id(&self, b: usize) -> usize {
        match self {
            GeoIds::Narrow(g) => g[b] as usize,
            GeoIds::Wide(g) => g[b] as usize,
            GeoIds::None => panic!("the families have no geometry table"),
        }
    }

    /// Bytes held by the ids.
    pub fn heap_bytes(&self) -> usize {
        match self {
            GeoIds::None => 0,
            GeoIds::Narrow(g) => crate::sim::vec_bytes(g),
            GeoIds::Wide(g) => crate::sim::vec_bytes(g),
        }
    }
}

impl<T: Real, const D: usize> Families<T, D> {
    /// Bytes held by the arrays with one entry per directed bond.
    pub fn bond_bytes(&self) -> usize {
        use crate::sim::vec_bytes;
        vec_bytes(&self.neighbour)
            + vec_bytes(&self.xi)
            + vec_bytes(&self.weight)
            + vec_bytes(&self.broken)
            + self.geo.heap_bytes()
    }

    /// Bytes held by all the families' arrays.
    pub fn heap_bytes(&self) -> usize {
        use crate::sim::vec_bytes;
        self.bond_bytes()
            + vec_bytes(&self.offsets)
            + vec_bytes(&self.initial_count)
            + vec_bytes(&self.geo_table)
    }

    /// Number of particles (rows).
    #[inline]
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// `true` when there are no particles.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of directed bonds (each pair counts twice).
    #[inline]
    pub fn n_bonds(&self) -> usize {
        self.neighbour.len()
    }

    /// (ξ, ω V_B) of bond `b`, bitwise equal to `(xi[b], weight[b])`.
    #[inline(always)]
    pub fn xw(&self, b: usize) -> (Vector<T, D>, T) {
        match &self.geo {
            GeoIds::None => (self.xi[b], self.weight[b]),
            GeoIds::Narrow(g) => self.geo_table[g[b] as usize],
            GeoIds::Wide(g) => self.geo_table[g[b] as usize],
        }
    }

    /// The intact shape tensors K_A = Σ_B ω V_B ξ⊗ξ over every bond of each row, broken or
    /// not (Eq. (5) of the initial family; zero for non-members and empty rows), in parallel.
    ///
    /// With the geometry table, each distinct (ξ, ω V_B) gets its term (ξ ω V_B) ξᵀ once and a
    /// row sums the terms of its bonds; the terms and their order are those of the per-bond
    /// sum `k += (ξ w) ξᵀ`, so the result is bitwise the same.
    pub fn intact_shape_tensors(&self, member: &[bool]) -> Vec<Matrix<T, D>> {
        let n = self.len();
        assert_eq!(member.len(), n);
        let terms: Vec<Matrix<T, D>> = self
            .geo_table
            .iter()
            .map(|(x, w)| (x * *w) * x.transpose())
            .collect();
        let mut k = vec![Matrix::<T, D>::zeros(); n];
        for_each_mut(&mut k, |i, ki| {
            if !member[i] {
                return;
            }
            let mut s = Matrix::<T, D>::zeros();
            let bonds = self.bonds(i);
            if self.geo.is_empty() {
                for b in bonds {
                    let (x, w) = (self.xi[b], self.weight[b]);
                    s += (x * w) * x.transpose();
                }
            } else {
                for b in bonds {
                    s += terms[self.geo.id(b)];
                }
            }
            *ki = s;
        });
        k
    }

    /// The bond slots of particle `i`.
    #[inline]
    pub fn bonds(&self, i: usize) -> Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    /// Number of unbroken bonds of particle `i`.
    pub fn intact_count(&self, i: usize) -> usize {
        self.broken[self.bonds(i)].iter().filter(|&&b| !b).count()
    }

    /// Damage of particle `i`: the broken fraction of its initial family (0 for an empty one).
    pub fn damage(&self, i: usize) -> T {
        let n0 = self.initial_count[i] as usize;
        if n0 == 0 {
            return T::zero();
        }
        T::lit((n0 - self.intact_count(i)) as f64) / T::lit(n0 as f64)
    }

    /// The slot of the reverse bond B→A of bond `b` = A→B: A's position in B's row, found by
    /// binary search since the rows are sorted (no per-bond index is stored: the bond loops
    /// never need one, as A→B and B→A break together by the symmetric failure test).
    ///
    /// # Panics
    /// When `b` is out of range.
    pub fn reverse_slot(&self, b: usize) -> usize {
        let a = self.offsets.partition_point(|&o| o <= b) - 1;
        slot_in_row(
            &self.offsets,
            &self.neighbour,
            self.neighbour[b] as usize,
            a,
        )
    }

    /// Breaks bond `b` and its reverse (keeps the bond set symmetric).
    pub fn break_pair(&mut self, b: usize) {
        self.broken[b] = true;
        let r = self.reverse_slot(b);
        self.broken[r] = true;
    }

    /// Number of broken undirected bonds.
    pub fn n_broken(&self) -> usize {
        self.broken.iter().filter(|&&b| b).count() / 2
    }
}
