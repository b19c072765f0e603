//! The whole run's sums from the ranks' owned particles: the per-step increments (PD work,
//! viscous dissipation, broken bonds, the boundaries' work and absorbed energy) and the
//! summary. With symmetry planes each owned particle counts with its weight (2^−m on m
//! planes) and the momentum normal to a plane is zero, as in the single-process sums
//! ([`crate::sim::Summary`]).

use super::DistSim;
use crate::linalg::pad3;
use crate::particles::Kind;
use crate::real::Real;
use crate::sim::Summary;

impl<T: Real, const D: usize> DistSim<'_, T, D> {
    /// Adds this step's PD work, viscous dissipation and newly broken bonds of all ranks.
    pub(super) fn accumulate(&mut self) {
        let w = &self.weight;
        if self.settings.boundaries.acts() {
            let inc = &self.sim.boundary.inc;
            let mut s = [0.0; 2];
            for i in 0..self.owned.len() {
                if self.owned[i] {
                    s[0] += inc[i][0] * w[i];
                    s[1] += inc[i][1] * w[i];
                }
            }
            self.comm.allreduce_sum(&mut s);
            self.boundary[0] += s[0];
            self.boundary[1] += s[1];
        }
        let Some(pd) = self.sim.pd.as_ref() else {
            return;
        };
        let mut s = [0.0; 3];
        for i in 0..self.owned.len() {
            if self.owned[i] {
                s[0] += w[i] * pd.point[i].work;
                s[1] += w[i] * pd.point[i].viscous;
                s[2] += pd.point[i].newly as f64;
            }
        }
        self.comm.allreduce_sum(&mut s);
        self.work += s[0];
        self.viscous += s[1];
        self.broken += s[2] as u64;
    }

    /// The global sums of the whole run (every rank gets the same).
    pub fn summary(&self) -> Summary {
        let p = &self.sim.particles;
        let mut s = [0.0; 11];
        let mut mx = [0.0f64, 0.0];
        let b = &self.settings.boundaries;
        let pd = self.sim.pd.as_ref();
        let contact = self.sim.contact.as_ref().map(|c| &c.energy[..]);
        for i in 0..p.len() {
            if !self.owned[i] {
                continue;
            }
            let w = self.weight[i];
            let m = p.mass[i].to_f64() * w;
            let v = pad3(&p.v[i]);
            let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            s[0] += 0.5 * m * v2;
            if p.kind[i] == Kind::Gas {
                s[1] += m * p.e[i].to_f64();
            }
            for k in 0..3 {
                s[2 + k] += m * v[k];
            }
            s[5] += m * v2.sqrt();
            s[8] += b.potential(p, i) * w;
            s[9] += contact.map_or(0.0, |c| c[i] * w);
            mx[0] = mx[0].max(p.v[i].norm().to_f64());
            if let Some(pd) = pd {
                if pd.member[i] {
                    s[6] += w
                        * (p.volume0[i] * pd.point[i].j).to_f64()
                        * pd.state[i].plastic_work.to_f64();
                }
                if pd.shape.free[i] {
                    s[7] += w;
                }
                if self.mirror.is_some() {
                    let f = &pd.families;
                    let nb = f.broken[f.bonds(i)].iter().filter(|&&b| b).count();
                    s[10] += w * nb as f64;
                }
                if p.kind[i] == Kind::Soil {
                    let x = pad3(&p.x(i));
                    let c = self.centroid0;
                    let d = ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2))
                        .sqrt();
                    mx[1] = mx[1].max(d);
                }
            }
        }
        self.comm.allreduce_sum(&mut s);
        self.comm.allreduce_max(&mut mx);
        let plastic = s[6];
        let mut momentum = [s[2], s[3], s[4]];
        if let Some(m) = self.mirror.as_ref() {
            // the whole model's momentum over 2^k: its components normal to a plane vanish
            for (k, c) in momentum.iter_mut().enumerate() {
                if m.normal_axes >> k & 1 == 1 {
                    *c = 0.0;
                }
            }
        }
        Summary {
            step: self.sim.step,
            time: self.sim.time,
            kinetic: s[0],
            internal: s[1],
            momentum,
            momentum_scale: s[5],
            max_speed: mx[0],
            stored: if pd.is_some() {
                self.work - plastic
            } else {
                0.0
            },
            dissipated: if pd.is_some() {
                plastic + self.viscous
            } else {
                0.0
            },
            // with symmetry planes, the broken bonds of the simulated part (as
            // `Mirror::broken_bonds` counts them)
            broken_bonds: if self.mirror.is_some() {
                (0.5 * s[10]).round() as u64
            } else {
                self.broken
            },
            free_particles: s[7].round() as u64,
            soil_extent: if pd.is_some() { mx[1] } else { 0.0 },
            potential: s[8],
            boundary_work: self.boundary[0],
            absorbed: self.boundary[1],
            contact: s[9],
        }
    }
}
