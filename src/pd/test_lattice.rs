//! Regular lattices and a small random generator for the tests of the PD modules.

#![allow(clippy::needless_range_loop)]

use crate::bonds::{build_families, Families, Influence};
use crate::linalg::Vector;
use crate::real::Real;

/// A lattice of `n[0] × … × n[D-1]` points of spacing `dx` (x fastest), with its integer
/// coordinates, volumes dx^D and horizons `m dx`.
pub struct Lattice<T: Real, const D: usize> {
    pub n: [usize; D],
    pub x0: Vec<Vector<T, D>>,
    pub ijk: Vec<[usize; D]>,
    pub volume: Vec<T>,
    pub horizon: Vec<T>,
}

impl<T: Real, const D: usize> Lattice<T, D> {
    pub fn new(n: [usize; D], dx: f64, m: f64) -> Self {
        let total: usize = n.iter().product();
        let mut x0 = Vec::with_capacity(total);
        let mut ijk = Vec::with_capacity(total);
        for lin in 0..total {
            let mut rem = lin;
            let mut c = [0usize; D];
            for k in 0..D {
                c[k] = rem % n[k];
                rem /= n[k];
            }
            x0.push(Vector::<T, D>::from_fn(|k, _| T::lit(c[k] as f64 * dx)));
            ijk.push(c);
        }
        Lattice {
            n,

            x0,
            ijk,
            volume: vec![T::lit(dx.powi(D as i32)); total],
            horizon: vec![T::lit(m * dx); total],
        }
    }

    pub fn len(&self) -> usize {
        self.x0.len()
    }

    /// Lattice distance (in spacings) to the nearest face.
    pub fn depth(&self, i: usize) -> usize {
        (0..D)
            .map(|k| self.ijk[i][k].min(self.n[k] - 1 - self.ijk[i][k]))
            .min()
            .unwrap()
    }

    pub fn families(&self, influence: Influence) -> Families<T, D> {
        let member = vec![true; self.len()];
        build_families(&self.x0, &self.volume, &self.horizon, &member, influence)
    }
}

/// A small deterministic pseudo-random generator (SplitMix64) in [-1, 1).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}
