//! The whole-model sums of a simulation's state (docs/method.md §7): energies, momentum,
//! broken bonds, the boundaries' and the contact's terms, each summed over the own particles in
//! a fixed order (symmetry planes: on-plane particles weighted ½ per plane, images not at all).

use super::Simulation;
use crate::exec;
use crate::particles::Kind;
use crate::real::Real;

/// Global sums of one state (all in f64, summed in a fixed order).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Summary {
    /// Step number.
    pub step: u64,
    /// Time (s).
    pub time: f64,
    /// Kinetic energy Σ ½ m v².
    pub kinetic: f64,
    /// SPH internal energy Σ m e.
    pub internal: f64,
    /// Total linear momentum Σ m v (unused components 0).
    pub momentum: [f64; 3],
    /// Σ m |v| (scale for judging momentum round-off).
    pub momentum_scale: f64,
    /// Largest speed.
    pub max_speed: f64,
    /// PD stored (elastic) energy.
    pub stored: f64,
    /// Energy dissipated by plasticity and artificial viscosity.
    pub dissipated: f64,
    /// Broken bonds (undirected).
    pub broken_bonds: u64,
    /// PD particles set free (singular shape tensor).
    pub free_particles: u64,
    /// Largest distance of a soil particle from the soil's initial centroid.
    pub soil_extent: f64,
    /// Gravitational potential energy relative to t = 0, −Σ m g·u.
    pub potential: f64,
    /// Work done on the model by the prescribed motion of its boundaries.
    pub boundary_work: f64,
    /// Energy taken out by the absorbing layer.
    pub absorbed: f64,
    /// Potential energy of the contact forces, Σ over pairs of φ_ab ([`crate::contact`]).
    pub contact: f64,
}

impl Summary {
    /// The energy whose constancy is the balance: kinetic + internal + stored + dissipated
    /// + potential + absorbed + contact − the boundaries' work.
    pub fn total_energy(&self) -> f64 {
        self.kinetic
            + self.internal
            + self.stored
            + self.dissipated
            + self.potential
            + self.absorbed
            + self.contact
            - self.boundary_work
    }
}

#[derive(Clone, Copy)]
struct Sums([f64; 8]);
impl std::ops::Add for Sums {
    type Output = Sums;
    fn add(self, o: Sums) -> Sums {
        Sums(std::array::from_fn(|k| self.0[k] + o.0[k]))
    }
}

impl<T: Real, const D: usize> Simulation<T, D> {
    /// Global sums of the current state.
    pub fn summary(&self) -> Summary {
        let p = &self.particles;
        let b = &self.settings.boundaries;
        let w = |i: usize| self.mirror.as_ref().map_or(1.0, |m| m.weight(i));
        let contact = self.contact.as_ref().map(|c| &c.energy[..]);
        let s = exec::sum_ordered(self.n_real(), Sums([0.0; 8]), |i| {
            let m = p.mass[i].to_f64() * w(i);
            let v = crate::linalg::pad3(&p.v[i]);
            let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            let e = if p.kind[i] == Kind::Gas {
                m * p.e[i].to_f64()
            } else {
                0.0
            };
            Sums([
                0.5 * m * v2,
                e,
                m * v[0],
                m * v[1],
                m * v[2],
                m * v2.sqrt(),
                b.potential(p, i) * w(i),
                contact.map_or(0.0, |c| c[i] * w(i)),
            ])
        });
        let vmax = exec::max_ordered(self.n_real(), |i| p.v[i].norm().to_f64());
        let mut momentum = [s.0[2], s.0[3], s.0[4]];
        if let Some(m) = self.mirror.as_ref() {
            // the whole model's momentum over 2^k: its components normal to a plane vanish
            for (k, c) in momentum.iter_mut().enumerate() {
                if m.normal_axes >> k & 1 == 1 {
                    *c = 0.0;
                }
            }
        }
        Summary {
            step: self.step,
            time: self.time,
            kinetic: s.0[0],
            internal: s.0[1],
            momentum,
            momentum_scale: s.0[5],
            max_speed: vmax.max(0.0),
            potential: s.0[6],
            boundary_work: self.boundary.work,
            absorbed: self.boundary.absorbed,
            contact: s.0[7],
            ..self.pd_summary()
        }
    }
}

impl<T: Real, const D: usize> Simulation<T, D> {
    /// PD terms of the summary (zero without soil).
    fn pd_summary(&self) -> Summary {
        let Some(pd) = self.pd.as_ref() else {
            return Summary::default();
        };
        let p = &self.particles;
        let plastic = pd.plastic(p);
        let c = pd.centroid0;
        let extent = exec::max_ordered(self.n_real(), |i| {
            if p.kind[i] != Kind::Soil {
                return 0.0;
            }
            let x = crate::linalg::pad3(&p.x(i));
            ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2)).sqrt()
        });
        Summary {
            stored: pd.work - plastic,
            dissipated: plastic + pd.viscous,
            broken_bonds: match self.mirror.as_ref() {
                Some(m) => m.broken_bonds(pd),
                None => pd.broken as u64,
            },
            free_particles: match self.mirror.as_ref() {
                Some(m) => m.free_particles(pd),
                None => pd.shape.n_free() as u64,
            },
            soil_extent: extent,
            ..Summary::default()
        }
    }

    /// Damage and Cauchy stress (xx, yy, zz, xy, yz, xz) of particle `i` (zero for gas).
    pub fn soil_state_of(&self, i: usize) -> (f64, [f64; 6]) {
        match self.pd.as_ref() {
            Some(pd) if pd.member[i] => {
                let s = &pd.state[i].stress;
                (
                    pd.families.damage(i).to_f64(),
                    [
                        s[(0, 0)],
                        s[(1, 1)],
                        s[(2, 2)],
                        s[(0, 1)],
                        s[(1, 2)],
                        s[(0, 2)],
                    ]
                    .map(|x| x.to_f64()),
                )
            }
            _ => (0.0, [0.0; 6]),
        }
    }
}
