//! The ghost exchanges: the owners' values sent to the ranks that hold their particles as
//! ghosts, after the step (deep layers, [`DistSim::exchange`]) or three times inside it, and
//! around the Shepard filter (thin layers, [`Exchanger`] as the step's [`crate::sim::StepHook`]).

use super::DistSim;
use crate::dist::comm::Comm;
use crate::dist::DistStats;
use crate::io::codec::{Reader, Writer};
use crate::linalg::{Matrix, Vector};
use crate::particles::Particles;
use crate::real::Real;
use crate::sph::rates::Correction;

impl<T: Real, const D: usize> DistSim<'_, T, D> {
    /// Overwrites every ghost's state with its owner's (the per-step exchange).
    pub fn exchange(&mut self) {
        let t = std::time::Instant::now();
        let per = 3 * D + 8;
        let (p, acc, drho, de) = (
            &self.sim.particles,
            &self.sim.acc,
            &self.sim.drho,
            &self.sim.de,
        );
        let bufs = pack(&self.send, per, |i, b| {
            for k in 0..D {
                b.extend([p.u[i][k], p.v[i][k], acc[i][k]].map(|x| x.to_f64()));
            }
            b.extend(
                [
                    p.rho[i], p.e[i], p.p[i], p.c[i], p.h[i], p.alpha[i], drho[i], de[i],
                ]
                .map(|x| x.to_f64()),
            );
        });
        let got = self.comm.alltoallv(bufs);
        let sim = &mut self.sim;
        let p = &mut sim.particles;
        self.stats.exchange_bytes += unpack(&got, &self.recv, per, |i, it| {
            for k in 0..D {
                p.u[i][k] = next(it);
                p.v[i][k] = next(it);
                sim.acc[i][k] = next(it);
            }
            p.rho[i] = next(it);
            p.e[i] = next(it);
            p.p[i] = next(it);
            p.c[i] = next(it);
            p.h[i] = next(it);
            p.alpha[i] = next(it);
            sim.drho[i] = next(it);
            sim.de[i] = next(it);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }
}

/// The owner's side of a ghost exchange of `per` numbers per particle: `put` packs each of
/// its particles on each rank's list (in increasing global index).
fn pack(send: &[Vec<u32>], per: usize, put: impl Fn(usize, &mut Vec<f64>)) -> Vec<Vec<u8>> {
    send.iter()
        .map(|rows| {
            let mut v = Vec::with_capacity(rows.len() * per);
            for &i in rows {
                put(i as usize, &mut v);
            }
            let mut w = Writer::to(Vec::with_capacity(8 * v.len()));
            w.f64s(&v);
            w.into_bytes()
        })
        .collect()
}

/// The receiver's side: `get` unpacks each ghost from its owner's message. Returns the bytes
/// received.
fn unpack(
    got: &[Vec<u8>],
    recv: &[Vec<u32>],
    per: usize,
    mut get: impl FnMut(usize, &mut dyn Iterator<Item = f64>),
) -> u64 {
    let mut bytes = 0;
    for (from, b) in got.iter().enumerate() {
        assert_eq!(
            b.len(),
            recv[from].len() * per * 8,
            "ghost exchange size from rank {from}"
        );
        bytes += b.len() as u64;
        let mut r = Reader::new(b);
        let mut it = std::iter::from_fn(|| r.f64().ok());
        for &i in &recv[from] {
            get(i as usize, &mut it);
        }
    }
    bytes
}

fn next<T: Real>(it: &mut dyn Iterator<Item = f64>) -> T {
    T::lit(it.next().expect("length checked"))
}

/// The three exchanges inside a step with thin ghost layers ([`crate::sim::StepHook`]).
pub(super) struct Exchanger<'a> {
    pub comm: &'a dyn Comm,
    pub send: &'a [Vec<u32>],
    pub recv: &'a [Vec<u32>],
    pub stats: &'a mut DistStats,
}

impl Exchanger<'_> {
    fn all_to_all(&mut self, bufs: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        self.comm.alltoallv(bufs)
    }
}

impl<T: Real, const D: usize> crate::sim::StepHook<T, D> for Exchanger<'_> {
    fn after_drift(
        &mut self,
        p: &mut Particles<T, D>,
        v_pred: &mut [Vector<T, D>],
        rho_pred: &mut [T],
        e_pred: &mut [T],
    ) {
        let t = std::time::Instant::now();
        let per = 3 * D + 5;
        let bufs = pack(self.send, per, |i, b| {
            for k in 0..D {
                b.extend([p.u[i][k], p.v[i][k], v_pred[i][k]].map(|x| x.to_f64()));
            }
            b.extend([p.rho[i], rho_pred[i], p.e[i], e_pred[i], p.alpha[i]].map(|x| x.to_f64()));
        });
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, per, |i, it| {
            for k in 0..D {
                p.u[i][k] = next(it);
                p.v[i][k] = next(it);
                v_pred[i][k] = next(it);
            }
            p.rho[i] = next(it);
            rho_pred[i] = next(it);
            p.e[i] = next(it);
            e_pred[i] = next(it);
            p.alpha[i] = next(it);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }

    fn after_kinematics(
        &mut self,
        p: &mut Particles<T, D>,
        point: &mut [crate::pd::solver::PdPoint<T, D>],
    ) {
        let t = std::time::Instant::now();
        let per = 2 * D * D + 4;
        let bufs = pack(self.send, per, |i, b| {
            b.extend(point[i].pk_inv.iter().map(|x| x.to_f64()));
            b.extend(point[i].f.iter().map(|x| x.to_f64()));
            b.extend([p.rho[i], p.h[i], p.p[i], p.c[i]].map(|x| x.to_f64()));
        });
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, per, |i, it| {
            for x in point[i].pk_inv.iter_mut() {
                *x = next(it);
            }
            for x in point[i].f.iter_mut() {
                *x = next(it);
            }
            p.rho[i] = next(it);
            p.h[i] = next(it);
            p.p[i] = next(it);
            p.c[i] = next(it);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }

    /// Around the periodic Shepard filter: the ghosts' ρ from their owners (the kicked ρ
    /// before it, the filtered ρ after it).
    fn refresh_density(&mut self, rho: &mut [T]) {
        let t = std::time::Instant::now();
        let bufs = pack(self.send, 1, |i, b| b.push(rho[i].to_f64()));
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, 1, |i, it| rho[i] = next(it));
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }

    fn after_prepare(&mut self, minv_t: &mut Correction<'_, T, D>) {
        let t = std::time::Instant::now();
        let per = D * D;
        let bufs = pack(self.send, per, |i, b| {
            b.extend(minv_t.get(i).iter().map(|x| x.to_f64()));
        });
        let got = self.all_to_all(bufs);
        self.stats.exchange_bytes += unpack(&got, self.recv, per, |i, it| {
            let mut m = Matrix::<T, D>::zeros();
            for x in m.iter_mut() {
                *x = next(it);
            }
            minv_t.set(i, m);
        });
        self.stats.exchange_seconds += t.elapsed().as_secs_f64();
    }
}
