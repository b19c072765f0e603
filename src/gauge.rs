//! Gauges: the values of a run at the points a case names (`[[gauge]]`, docs/cases.md
//! "Gauges"; the method in docs/method.md "Gauges"), sampled every `output.gauge_every`
//! steps, at step 0 and at the last step into `gauges.csv`, with each field's peak.
//!
//! A point samples the phase of the particle nearest to it (ties by the smaller id). In the
//! gas the value is the Shepard-normalised kernel interpolation
//! f(x) = Σ_b V_b W(|x − x_b|, h_b) f_b / Σ_b V_b W(|x − x_b|, h_b) over the gas particles
//! (V_b = m_b/ρ_b); in the soil it is the nearest soil particle's own value. A gauge that
//! follows the material is attached at t = 0 to the particle nearest to its point and
//! reports that particle's own values as it moves.
//!
//! The evaluation is split so that a distributed run gives the single-process bits: each
//! process encodes its candidates ([`Gauges::local`]: the nearest of its particles, the gas
//! terms of the interpolation, keyed by particle id), and [`Gauges::sample`] combines the
//! messages of all processes: the nearest by (distance², id), the interpolation summed in f64
//! in the order of the particle ids.

use crate::case::gauge::{Follow, GaugeField, GaugeSpec};
use crate::case::Case;
use crate::error::{Error, Result};
use crate::io::codec::{DecodeError, Reader, Writer};
use crate::linalg::pad3;
use crate::particles::Kind;
use crate::real::Real;
use crate::sim::Simulation;
use std::path::Path;

/// The per-particle quantities a gauge value is made of: p, σ (xx, yy, zz, xy, yz, xz),
/// v (3), u (3), ρ, damage.
const BASE: usize = 15;

/// The peak of one field of one gauge: the sample of largest magnitude (its sign kept; the
/// first such sample on a tie) and when it was taken.
#[derive(Clone, Debug, PartialEq)]
pub struct GaugePeak {
    /// The gauge's name.
    pub gauge: String,
    /// The field.
    pub field: GaugeField,
    /// The value of largest magnitude.
    pub value: f64,
    /// Its time (s).
    pub time: f64,
    /// Its step.
    pub step: u64,
}

/// The gauges of a run: their points, what they record, the rows sampled so far and the
/// peaks.
#[derive(Clone, Debug)]
pub struct Gauges {
    specs: Vec<GaugeSpec>,
    /// The points, padded to three components.
    points: Vec<[f64; 3]>,
    every: u64,
    /// The particle id each `follow = "material"` gauge is attached to.
    attached: Vec<Option<u32>>,
    rows: Vec<String>,
    /// (value, time, step) per gauge and field.
    peaks: Vec<Vec<(f64, f64, u64)>>,
    /// The step of the last sample.
    last: Option<u64>,
}

/// One process's candidate for one gauge.
struct Part {
    /// (distance², id, kind code, the particle's values) of the nearest particle.
    nearest: Option<(f64, u32, u8, [f64; BASE])>,
    /// The smallest distance / spacing over the particles (at t = 0, from X).
    ratio: f64,
    /// (id, V W, values) of the gas particles whose support holds the point.
    gas: Vec<(u32, f64, [f64; BASE])>,
}

/// One gauge's combined candidates: the base quantities at its point, the id of the nearest
/// particle and the smallest distance/spacing ratio.
type Combined = ([f64; BASE], Option<u32>, f64);

/// The values of particle `i`: the soil's stress, −tr σ/3 and damage; the gas's p, −p δ, 0.
fn values_of<T: Real, const D: usize>(sim: &Simulation<T, D>, i: usize) -> [f64; BASE] {
    let p = &sim.particles;
    let (dmg, s) = sim.soil_state_of(i);
    let (pressure, s) = if p.kind[i] == Kind::Soil {
        (-(s[0] + s[1] + s[2]) / 3.0, s)
    } else {
        let q = p.p[i].to_f64();
        (q, [-q, -q, -q, 0.0, 0.0, 0.0])
    };
    let v = pad3(&p.v[i]);
    let u = pad3(&p.u[i]);
    let mut out = [0.0; BASE];
    out[0] = pressure;
    out[1..7].copy_from_slice(&s);
    out[7..10].copy_from_slice(&v);
    out[10..13].copy_from_slice(&u);
    out[13] = p.rho[i].to_f64();
    out[14] = if p.kind[i] == Kind::Soil { dmg } else { 0.0 };
    out
}

/// The value of `field` from the base quantities `b`.
fn field_value(field: GaugeField, b: &[f64; BASE]) -> f64 {
    use GaugeField::*;
    match field {
        Pressure => b[0],
        Sxx => b[1],
        Syy => b[2],
        Szz => b[3],
        Sxy => b[4],
        Syz => b[5],
        Sxz => b[6],
        Vx => b[7],
        Vy => b[8],
        Vz => b[9],
        Speed => (b[7] * b[7] + b[8] * b[8] + b[9] * b[9]).sqrt(),
        Ux => b[10],
        Uy => b[11],
        Uz => b[12],
        Density => b[13],
        Damage => b[14],
    }
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum()
}

/// Whether candidate `a` (distance², id) is nearer than `b`.
fn nearer(a: (f64, u32), b: (f64, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

impl Gauges {
    /// The gauges of `case` (`None` without any), not yet attached or checked against the
    /// particles (that is [`Gauges::start`]).
    pub fn of_case(case: &Case) -> Option<Self> {
        if case.gauges.is_empty() {
            return None;
        }
        let points = case
            .gauges
            .iter()
            .map(|g| std::array::from_fn(|k| g.position.get(k).copied().unwrap_or(0.0)))
            .collect();
        Some(Gauges {
            specs: case.gauges.clone(),
            points,
            every: case.gauge_every(),
            attached: vec![None; case.gauges.len()],
            rows: Vec::new(),
            peaks: case
                .gauges
                .iter()
                .map(|g| vec![(0.0, 0.0, 0); g.fields.len()])
                .collect(),
            last: None,
        })
    }

    /// The header of `gauges.csv`: `step,time`, then `<name>.<field>` for every gauge's
    /// fields in order.
    pub fn header(&self) -> String {
        let mut h = String::from("step,time");
        for g in &self.specs {
            for f in &g.fields {
                h.push_str(&format!(",{}.{}", g.name, f.name()));
            }
        }
        h
    }

    /// The rows sampled so far (without the header).
    pub fn rows(&self) -> &[String] {
        &self.rows
    }

    /// Every gauge's peak of each field, gauge by gauge in the case's order.
    pub fn peaks(&self) -> Vec<GaugePeak> {
        let mut out = Vec::new();
        for (g, spec) in self.specs.iter().enumerate() {
            for (k, &field) in spec.fields.iter().enumerate() {
                let (value, time, step) = self.peaks[g][k];
                out.push(GaugePeak {
                    gauge: spec.name.clone(),
                    field,
                    value,
                    time,
                    step,
                });
            }
        }
        out
    }

    /// Whether a sample is due after `step` (every `gauge_every` steps).
    pub fn due(&self, step: u64) -> bool {
        step % self.every == 0 && self.last != Some(step)
    }

    /// Whether `step` has been sampled already.
    pub fn sampled(&self, step: u64) -> bool {
        self.last == Some(step)
    }

    /// This process's candidates for every gauge, encoded: its particles are those below
    /// `sim.n_real()` where `owned` is `None`, else those marked in `owned`. `initial`: the
    /// reference positions X (the attachment and the check at t = 0), else x = X + u.
    pub fn local<T: Real, const D: usize>(
        &self,
        sim: &Simulation<T, D>,
        owned: Option<&[bool]>,
        initial: bool,
    ) -> Vec<u8> {
        let p = &sim.particles;
        let n = owned.map_or(sim.n_real(), |o| o.len());
        let mine = |i: usize| owned.is_none_or(|o| o[i]);
        let pos = |i: usize| {
            if initial {
                pad3(&p.x0[i])
            } else {
                pad3(&p.x(i))
            }
        };
        let mut w = Writer::new();
        for (g, x) in self.points.iter().enumerate() {
            let mut nearest: Option<(f64, u32, usize)> = None;
            let mut ratio = f64::INFINITY;
            let mut gas = Vec::new();
            let attached = self.attached[g];
            for i in (0..n).filter(|&i| mine(i)) {
                if let Some(id) = attached {
                    if p.id[i] == id {
                        nearest = Some((0.0, id, i));
                    }
                    continue;
                }
                let xi = pos(i);
                let d2 = dist2(x, &xi);
                if nearest.is_none_or(|(d, id, _)| nearer((d2, p.id[i]), (d, id))) {
                    nearest = Some((d2, p.id[i], i));
                }
                if initial {
                    let s = p.volume0[i].to_f64().powf(1.0 / D as f64);
                    ratio = ratio.min(d2.sqrt() / s);
                }
                if p.kind[i] == Kind::Gas {
                    let h = p.h[i].to_f64();
                    let r = d2.sqrt();
                    if r < crate::sph::kernel::SUPPORT * h {
                        let vol = p.mass[i].to_f64() / p.rho[i].to_f64();
                        let wt = vol * crate::sph::kernel::w::<f64, D>(r, h);
                        if wt > 0.0 {
                            gas.push((p.id[i], wt, i));
                        }
                    }
                }
            }
            match nearest {
                None => w.u8(0),
                Some((d2, id, i)) => {
                    w.u8(1);
                    w.f64(d2);
                    w.u32(id);
                    w.u8(p.kind[i] as u8);
                    w.f64s(&values_of(sim, i));
                }
            }
            w.f64(ratio);
            w.u64(gas.len() as u64);
            for (id, wt, i) in gas {
                w.u32(id);
                w.f64(wt);
                w.f64s(&values_of(sim, i));
            }
        }
        w.into_bytes()
    }

    /// The candidates of every process, per gauge.
    fn decode(&self, parts: &[Vec<u8>]) -> std::result::Result<Vec<Vec<Part>>, DecodeError> {
        let mut out: Vec<Vec<Part>> = (0..self.specs.len()).map(|_| Vec::new()).collect();
        for b in parts {
            let mut r = Reader::new(b);
            for per in out.iter_mut() {
                let nearest = match r.u8()? {
                    0 => None,
                    _ => {
                        let d2 = r.f64()?;
                        let id = r.u32()?;
                        let kind = r.u8()?;
                        let mut v = [0.0; BASE];
                        r.f64s(&mut v)?;
                        Some((d2, id, kind, v))
                    }
                };
                let ratio = r.f64()?;
                let n = r.u64()? as usize;
                let mut gas = Vec::with_capacity(n.min(r.remaining()));
                for _ in 0..n {
                    let id = r.u32()?;
                    let wt = r.f64()?;
                    let mut v = [0.0; BASE];
                    r.f64s(&mut v)?;
                    gas.push((id, wt, v));
                }
                per.push(Part {
                    nearest,
                    ratio,
                    gas,
                });
            }
        }
        Ok(out)
    }

    /// The base quantities of every gauge from the candidates of all processes, and the
    /// nearest particle's id and the smallest distance/spacing ratio.
    fn combine(&self, parts: &[Vec<u8>]) -> Result<Vec<Combined>> {
        let per = self
            .decode(parts)
            .map_err(|e| Error::Output(format!("gauge message: {e}")))?;
        let mut out = Vec::with_capacity(per.len());
        for (g, cands) in per.iter().enumerate() {
            let mut best: Option<&(f64, u32, u8, [f64; BASE])> = None;
            let mut ratio = f64::INFINITY;
            for c in cands {
                ratio = ratio.min(c.ratio);
                if let Some(n) = &c.nearest {
                    if best.is_none_or(|b| nearer((n.0, n.1), (b.0, b.1))) {
                        best = Some(n);
                    }
                }
            }
            let Some(&(_, id, kind, own)) = best else {
                out.push(([f64::NAN; BASE], None, ratio));
                continue;
            };
            let interpolate = self.attached[g].is_none()
                && kind == Kind::Gas as u8
                && self.specs[g].follow == Follow::Space;
            let mut value = own;
            if interpolate {
                let mut terms: Vec<&(u32, f64, [f64; BASE])> =
                    cands.iter().flat_map(|c| c.gas.iter()).collect();
                terms.sort_unstable_by_key(|t| t.0);
                let mut sw = 0.0;
                let mut sf = [0.0; BASE];
                for (_, wt, v) in terms {
                    sw += wt;
                    for k in 0..BASE {
                        sf[k] += wt * v[k];
                    }
                }
                if sw > 0.0 {
                    value = sf.map(|x| x / sw);
                }
            }
            out.push((value, Some(id), ratio));
        }
        Ok(out)
    }

    /// Attaches the `follow = "material"` gauges to their particles and checks that every
    /// gauge lies in the model (within one spacing V⁰^{1/D} of some particle's X), from the
    /// candidates ([`Gauges::local`] with `initial`) of every process. `file` names the case
    /// in the error.
    pub fn start(&mut self, parts: &[Vec<u8>], file: &str) -> Result<()> {
        let got = self.combine(parts)?;
        for (g, (_, id, ratio)) in got.into_iter().enumerate() {
            if !(ratio <= 1.0) {
                return Err(Error::invalid(
                    file,
                    format!("gauge[{g}].position"),
                    format!("{:?}", self.specs[g].position),
                    format!(
                        "lies outside the model: the nearest particle is {ratio:.3} of its spacing away (at most 1 at t = 0)"
                    ),
                ));
            }
            if self.specs[g].follow == Follow::Material {
                self.attached[g] = id;
            }
        }
        Ok(())
    }

    /// Takes the sample of `step` at `time` from the candidates ([`Gauges::local`]) of every
    /// process: one row, and the peaks.
    pub fn sample(&mut self, parts: &[Vec<u8>], step: u64, time: f64) -> Result<()> {
        use std::fmt::Write;
        let got = self.combine(parts)?;
        let mut row = format!("{step},{time:e}");
        for (g, (b, _, _)) in got.iter().enumerate() {
            for (k, &f) in self.specs[g].fields.iter().enumerate() {
                let v = field_value(f, b);
                let _ = write!(row, ",{v:e}");
                let peak = &mut self.peaks[g][k];
                if self.last.is_none() || v.abs() > peak.0.abs() {
                    *peak = (v, time, step);
                }
            }
        }
        self.rows.push(row);
        self.last = Some(step);
        Ok(())
    }

    /// Attaches and checks the gauges of a single-process simulation at t = 0
    /// ([`Gauges::start`]).
    pub fn start_single<T: Real, const D: usize>(
        &mut self,
        sim: &Simulation<T, D>,
        file: &str,
    ) -> Result<()> {
        let parts = [self.local(sim, None, true)];
        self.start(&parts, file)
    }

    /// Samples a single-process simulation's current state ([`Gauges::sample`]).
    pub fn sample_single<T: Real, const D: usize>(&mut self, sim: &Simulation<T, D>) -> Result<()> {
        let parts = [self.local(sim, None, false)];
        self.sample(&parts, sim.step, sim.time)
    }

    /// Writes `gauges.csv` (the header and every row so far) in `dir`, atomically.
    pub fn write_csv(&self, dir: &Path) -> Result<()> {
        crate::io::gauges::write_gauges_csv(&dir.join("gauges.csv"), &self.header(), &self.rows)
    }

    /// The state a checkpoint carries: the header (what the gauges record), the attached
    /// particles, the rows, the peaks and the last sampled step.
    pub fn state_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.str(&self.header());
        w.u64(self.every);
        for a in &self.attached {
            match a {
                None => w.u8(0),
                Some(id) => {
                    w.u8(1);
                    w.u32(*id);
                }
            }
        }
        w.u64(self.rows.len() as u64);
        for r in &self.rows {
            w.str(r);
        }
        for per in &self.peaks {
            for &(v, t, s) in per {
                w.f64(v);
                w.f64(t);
                w.u64(s);
            }
        }
        match self.last {
            None => w.u8(0),
            Some(s) => {
                w.u8(1);
                w.u64(s);
            }
        }
        w.into_bytes()
    }

    /// Continues from the state of a checkpoint ([`Gauges::state_bytes`]). Returns `false`
    /// (and keeps the fresh state) when the checkpoint's gauges record something else.
    pub fn resume(&mut self, bytes: &[u8]) -> Result<bool> {
        let bad = |e: DecodeError| Error::Output(format!("checkpoint's gauge state: {e}"));
        let mut r = Reader::new(bytes);
        let header = r.str().map_err(bad)?;
        let every = r.u64().map_err(bad)?;
        if header != self.header() || every != self.every {
            return Ok(false);
        }
        let mut next = self.clone();
        for a in next.attached.iter_mut() {
            *a = match r.u8().map_err(bad)? {
                0 => None,
                _ => Some(r.u32().map_err(bad)?),
            };
        }
        let n = r.u64().map_err(bad)? as usize;
        next.rows.clear();
        for _ in 0..n.min(r.remaining()) {
            next.rows.push(r.str().map_err(bad)?);
        }
        for per in next.peaks.iter_mut() {
            for pk in per.iter_mut() {
                *pk = (
                    r.f64().map_err(bad)?,
                    r.f64().map_err(bad)?,
                    r.u64().map_err(bad)?,
                );
            }
        }
        next.last = match r.u8().map_err(bad)? {
            0 => None,
            _ => Some(r.u64().map_err(bad)?),
        };
        *self = next;
        Ok(true)
    }
}

/// Continues `g` from the gauge state of the checkpoint `ck` (read as `st`) and returns
/// `true`; a checkpoint without one (format 1 or 2, or written by a run with other gauges)
/// leaves `g` fresh, with a warning, and returns `false`: the caller samples the restart's
/// state, the first row of the new file.
pub(crate) fn resume_or_warn(
    g: &mut Gauges,
    st: &crate::checkpoint::OutputState,
    ck: &Path,
) -> Result<bool> {
    if st.gauges.is_empty() || !g.resume(&st.gauges)? {
        log::warn!(
            "{}: the checkpoint holds no state of these gauges; gauges.csv starts at the restart",
            ck.display()
        );
        return Ok(false);
    }
    Ok(true)
}
