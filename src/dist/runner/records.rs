//! The whole state of one particle as a distributed run sends it when the particle moves to
//! another rank or is gathered for a checkpoint: its global index, its [`ParticleRecord`]
//! (every field of the particle list, [`crate::particles`]), the rates of the next half
//! kick and, in a run with soil, its bond row and PD state. Encoded with the byte codec
//! ([`crate::io::codec`]): integers as integers, reals as `f64` (exact for both precisions).

use crate::error::{Error, Result};
use crate::io::codec::{DecodeError, Reader, Writer};
use crate::linalg::{Matrix, Vector};
use crate::particles::{ParticleRecord, Particles};
use crate::real::Real;
use crate::sim::{Material, PartGlobals, Settings, Simulation};

/// The PD part of a [`Record`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PdRecord<T: Real, const D: usize> {
    /// The particle's bonds: (global index of the other end, broken), in the owner's order.
    pub row: Vec<(u32, bool)>,
    /// [`crate::material::SoilState::values`].
    pub state: [f64; 14],
    /// Deformation gradient F.
    pub f: Matrix<T, D>,
    /// J = det F.
    pub j: T,
    /// Viscous pressure q.
    pub q: T,
}

/// The whole state of one particle.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Record<T: Real, const D: usize> {
    /// Global index (the single-process storage index).
    pub gidx: u32,
    /// Every field of the particle list.
    pub particle: ParticleRecord<T, D>,
    /// Acceleration of the next half kick.
    pub acc: Vector<T, D>,
    /// dρ/dt of the next half kick.
    pub drho: T,
    /// de/dt of the next half kick.
    pub de: T,
    /// The PD state (`None` in a run without soil).
    pub pd: Option<PdRecord<T, D>>,
    /// A mirror image made on this rank from its source's record ([`Record::image_of`]),
    /// never sent: its bond row is empty.
    pub image: bool,
}

impl<T: Real, const D: usize> Record<T, D> {
    /// The record of local particle `i` of `sim` (global indices `gidx`).
    pub fn of(sim: &Simulation<T, D>, gidx: &[u32], i: usize) -> Self {
        let pd = sim.pd.as_ref().map(|pd| {
            let f = &pd.families;
            let row = (f.offsets[i]..f.offsets[i + 1])
                .map(|b| (gidx[f.neighbour[b] as usize], f.broken[b]))
                .collect();
            let pt = &pd.point[i];
            PdRecord {
                row,
                state: pd.state[i].values(),
                f: pt.f,
                j: pt.j,
                q: pt.q,
            }
        });
        Record {
            gidx: gidx[i],
            particle: sim.particles.record(i),
            acc: sim.acc[i],
            drho: sim.drho[i],
            de: sim.de[i],
            pd,
            image: false,
        }
    }

    /// The record of the mirror image `gidx` of the particle of `src`, reflected in the
    /// planes `set` (bit b: `planes[b]`) as [`crate::symmetry::Mirror::build`] reflects it: X, u, v
    /// and the next half kick's acceleration reflected, F as R F R, the scalars and the
    /// soil state copied. Its bonds are left unbroken ([`build_from`]): an image's own
    /// bonds, stress and rates are never read, since at every point of the step its u, v,
    /// ρ, e, P K⁻¹, F, J, q, h, p, c and M⁻ᵀ are its source's, reflected.
    pub fn image_of(src: &Self, gidx: u32, set: u8, planes: &[crate::symmetry::Plane]) -> Self {
        use crate::symmetry::{axes_of, image_record, reflect, reflect_tensor};
        let particle = image_record(planes, set, src.particle.clone(), gidx);
        let mask = axes_of(planes, set);
        Record {
            gidx,
            particle,
            acc: reflect(mask, &src.acc),
            drho: src.drho,
            de: src.de,
            pd: src.pd.as_ref().map(|pd| PdRecord {
                row: Vec::new(),
                state: pd.state,
                f: reflect_tensor(mask, &pd.f),
                j: pd.j,
                q: pd.q,
            }),
            image: true,
        }
    }

    /// Appends the record to `w`.
    pub fn encode(&self, w: &mut Writer) {
        w.u32(self.gidx);
        self.particle.encode(w);
        w.vector(&self.acc);
        w.real(self.drho);
        w.real(self.de);
        w.bool(self.pd.is_some());
        if let Some(pd) = &self.pd {
            w.u64(pd.row.len() as u64);
            for &(g, broken) in &pd.row {
                w.u32(g);
                w.bool(broken);
            }
            w.f64s(&pd.state);
            w.reals(pd.f.as_slice());
            w.real(pd.j);
            w.real(pd.q);
        }
    }

    /// Reads a record written by [`Record::encode`].
    pub fn decode(r: &mut Reader) -> std::result::Result<Self, DecodeError> {
        let gidx = r.u32()?;
        let particle = ParticleRecord::decode(r)?;
        let acc = r.vector()?;
        let drho = r.real()?;
        let de = r.real()?;
        let pd = if r.bool()? {
            let n = r.u64()?;
            // each bond takes 5 bytes: a longer row than the buffer is damage
            if n > (r.remaining() / 5) as u64 {
                return Err(r.invalid(format!("bond row of {n} beyond the end")));
            }
            let row = (0..n)
                .map(|_| Ok((r.u32()?, r.bool()?)))
                .collect::<std::result::Result<_, DecodeError>>()?;
            let mut state = [0.0; 14];
            r.f64s(&mut state)?;
            let mut f = Matrix::<T, D>::zeros();
            r.reals(f.as_mut_slice())?;
            Some(PdRecord {
                row,
                state,
                f,
                j: r.real()?,
                q: r.real()?,
            })
        } else {
            None
        };
        Ok(Record {
            gidx,
            particle,
            acc,
            drho,
            de,
            pd,
            image: false,
        })
    }
}

/// Appends the record of local particle `i` of `sim` (global indices `gidx`) to `b`.
pub(crate) fn write_record<T: Real, const D: usize>(
    sim: &Simulation<T, D>,
    gidx: &[u32],
    i: usize,
    b: &mut Vec<u8>,
) {
    let mut w = Writer::to(std::mem::take(b));
    Record::of(sim, gidx, i).encode(&mut w);
    *b = w.into_bytes();
}

/// The records of the messages `bufs` (each a run of records), in order.
pub(crate) fn read_records<T: Real, const D: usize>(bufs: &[Vec<u8>]) -> Result<Vec<Record<T, D>>> {
    let mut recs = Vec::new();
    for (from, b) in bufs.iter().enumerate() {
        let mut r = Reader::new(b);
        while !r.is_done() {
            recs.push(
                Record::decode(&mut r).map_err(|e| {
                    Error::Output(format!("particle records from rank {from}: {e}"))
                })?,
            );
        }
    }
    Ok(recs)
}

/// A simulation of the particles of `recs` (sorted by global index; the mirror images, if
/// any, last, as `mirror` lists them) in their states, at (step, time, dt) `at`.
pub(crate) fn build_from<T: Real, const D: usize>(
    recs: &[Record<T, D>],
    materials: &[Material<T>],
    settings: &Settings<T>,
    (globals, centroid0): (PartGlobals, [f64; 3]),
    mirror: Option<crate::symmetry::Mirror>,
    at: (u64, f64, T),
) -> Result<Simulation<T, D>> {
    let mut p = Particles::<T, D>::default();
    for r in recs {
        p.push_record(r.particle.clone());
    }
    let mut sim = Simulation::new_inner(
        p,
        materials.to_vec(),
        settings.clone(),
        Some(globals),
        mirror,
    )?;
    sim.distributed = true;
    // the first rates of `new_inner` changed fields: put the states back
    for (i, r) in recs.iter().enumerate() {
        sim.particles.set_record(i, r.particle.clone());
        sim.acc[i] = r.acc;
        sim.drho[i] = r.drho;
        sim.de[i] = r.de;
    }
    (sim.step, sim.time, sim.dt) = at;
    if let Some(pd) = sim.pd.as_mut() {
        pd.centroid0 = centroid0;
        let gidx: Vec<u32> = recs.iter().map(|r| r.gidx).collect();
        for (i, r) in recs.iter().enumerate() {
            let pr = r.pd.as_ref().ok_or_else(|| {
                Error::Output(format!(
                    "particle {} arrived without its PD state in a run with soil",
                    r.gidx
                ))
            })?;
            // the local row is the part of the owner's row whose ends are here (an image's
            // row stays unbroken)
            if !r.image {
                let f = &mut pd.families;
                let mut k = 0;
                for b in f.offsets[i]..f.offsets[i + 1] {
                    let g = gidx[f.neighbour[b] as usize];
                    while k < pr.row.len() && pr.row[k].0 < g {
                        k += 1;
                    }
                    assert!(
                        k < pr.row.len() && pr.row[k].0 == g,
                        "bond {} → {g} of the local family is not in its owner's",
                        r.gidx
                    );
                    f.broken[b] = pr.row[k].1;
                }
            }
            pd.state[i].set_values(&pr.state);
            let pt = &mut pd.point[i];
            pt.f = pr.f;
            pt.j = pr.j;
            pt.q = pr.q;
        }
        pd.refresh_shape();
    }
    // the contact's pair energies of these positions and broken bonds
    sim.refresh_contact();
    Ok(sim)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record of a soil particle of a real run goes through the codec and back bit for
    /// bit, and a cut record is an error naming the rank.
    #[test]
    fn a_particle_record_round_trips_bitwise_and_a_cut_one_is_refused() {
        let case = crate::Case::from_str_with(
            "buried_charge_2d",
            include_str!("../../../cases/buried_charge_2d.toml"),
            &["region.0.spacing=0.004".into()],
        )
        .unwrap();
        let mut sim = Simulation::<f64, 2>::from_case(&case, "tnt").unwrap();
        sim.step().unwrap();
        let gidx: Vec<u32> = (0..sim.len() as u32).map(|i| 7 * i + 3).collect();
        let soil = (0..sim.len())
            .find(|&i| sim.particles.kind[i] == crate::Kind::Soil)
            .unwrap();
        let gas = (0..sim.len())
            .find(|&i| sim.particles.kind[i] == crate::Kind::Gas)
            .unwrap();
        let mut bytes = Vec::new();
        for i in [soil, gas] {
            write_record(&sim, &gidx, i, &mut bytes);
        }
        let recs = read_records::<f64, 2>(std::slice::from_ref(&bytes)).unwrap();
        assert_eq!(recs.len(), 2);
        for (r, i) in recs.iter().zip([soil, gas]) {
            let want = Record::of(&sim, &gidx, i);
            assert_eq!(r, &want);
            // bitwise, not only equal as numbers
            let bits = |p: &ParticleRecord<f64, 2>| {
                let mut w = Writer::new();
                p.encode(&mut w);
                w.into_bytes()
            };
            assert_eq!(bits(&r.particle), bits(&want.particle));
            assert_eq!(r.gidx, 7 * i as u32 + 3);
            assert_eq!(r.particle.p.to_bits(), sim.particles.p[i].to_bits());
        }
        let row = &recs[0].pd.as_ref().unwrap().row;
        assert!(!row.is_empty() && row.windows(2).all(|w| w[0].0 < w[1].0));
        let e = read_records::<f64, 2>(&[Vec::new(), bytes[..bytes.len() - 3].to_vec()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("rank 1") && e.contains("truncated"), "{e}");
    }
}
