//! Symmetry planes by mirror images (docs/method.md, "Symmetry planes").
//!
//! A model that is symmetric about planes `x_k = c` (one or two per axis: two, one at each
//! face, make the model the cell of a stack of mirrored copies, a column in uniaxial strain
//! or a layer) is run as the part on one side of them. At set-up [`Mirror::build`] appends,
//! after the model's own particles, the mirror images of those within reach of the planes
//! (the PD horizon and the SPH support, with room for h to grow), images of images included
//! for planes on two or three axes. Each image is
//! the reflection `R` (a diagonal of ±1) of its source: X' = R X, u' = R u, v' = R v, the
//! scalars copied, a tensor A' = R A R. The step refreshes the images from their sources
//! at the three points where a distributed run refreshes its ghosts ([`StepHook`]), so the
//! PD families and SPH supports of the own particles reach across the planes exactly as in
//! the whole model, and nothing crosses a plane. Own particles on a plane have no image
//! across it; the normal components of their acceleration (hence of v and u) are held at
//! zero, and whole-model sums count them with weight ½ per plane they lie on.

use crate::exec;
use crate::linalg::{Matrix, Vector};
use crate::particles::{Kind, Particles};
use crate::pd::solver::{PdPoint, PdState};
use crate::real::Real;
use crate::sim::StepHook;
use crate::sph::rates::Correction;

/// A symmetry plane `x[axis] = at` with the model on its `side` (+1: x ≥ at, −1: x ≤ at).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// The axis index (0, 1, 2).
    pub axis: usize,
    /// The plane's coordinate (m).
    pub at: f64,
    /// +1 when the model lies at x ≥ at, −1 when at x ≤ at.
    pub side: f64,
    /// A particle within this distance of the plane lies on it.
    pub tol: f64,
}

/// The mirror images of a run and the own particles on the planes.
#[derive(Clone, Debug)]
pub struct Mirror {
    /// The planes.
    pub planes: Vec<Plane>,
    /// The number of own particles (the images follow them).
    pub n_real: usize,
    /// Per image (index `n_real + k`): its source (an own particle) and the planes it is
    /// reflected in (bit b: `planes[b]`; at most one plane per axis).
    pub images: Vec<(u32, u8)>,
    /// The axes reflected by each set of planes (bit k: axis k), indexed by the set.
    set_axes: Vec<u8>,
    /// Own particles on planes: the index and the axes of the planes it lies on.
    pub on_plane: Vec<(u32, u8)>,
    /// Weight of each own particle in whole-model sums: 2^−m on m planes, else 1. One copy,
    /// shared with `PdState::sum_weights` and `BoundaryState::weights`, which sum inside a
    /// step while the mirror is out of the simulation as the step's hook.
    pub weight: std::sync::Arc<[f64]>,
    /// Axes normal to a plane (bit k: axis k).
    pub normal_axes: u8,
    /// The band (m) within which an own soil particle is imaged ([`image_band`]).
    pub band: f64,
    /// The band check's warning, when it has warned (once per run).
    warned: Option<String>,
}

/// The sign of component `k` under the reflections `mask`.
#[inline]
fn sign(mask: u8, k: usize) -> bool {
    mask >> k & 1 == 1
}

/// `R v` for the reflections `mask`.
#[inline]
pub(crate) fn reflect<T: Real, const D: usize>(mask: u8, v: &Vector<T, D>) -> Vector<T, D> {
    Vector::<T, D>::from_fn(|k, _| if sign(mask, k) { -v[k] } else { v[k] })
}

/// The axes (bit k: axis k) that the planes `set` (bit b: `planes[b]`) reflect.
pub(crate) fn axes_of(planes: &[Plane], set: u8) -> u8 {
    planes
        .iter()
        .enumerate()
        .filter(|&(b, _)| set >> b & 1 == 1)
        .fold(0, |m, (_, pl)| m | 1 << pl.axis)
}

/// The record of the image `id` of the particle of `r`, reflected in the planes `set` of
/// `planes` (bit b: `planes[b]`): X' = R X about the planes, u' = R u, v' = R v, the rest
/// copied.
pub(crate) fn image_record<T: Real, const D: usize>(
    planes: &[Plane],
    set: u8,
    mut r: crate::particles::ParticleRecord<T, D>,
    id: u32,
) -> crate::particles::ParticleRecord<T, D> {
    r.id = id;
    for (b, pl) in planes.iter().enumerate() {
        if set >> b & 1 == 1 {
            r.x0[pl.axis] = T::lit(2.0 * pl.at) - r.x0[pl.axis];
        }
    }
    let mask = axes_of(planes, set);
    r.u = reflect(mask, &r.u);
    r.v = reflect(mask, &r.v);
    r
}

/// `R A R` for the reflections `mask`.
#[inline]
pub(crate) fn reflect_tensor<T: Real, const D: usize>(mask: u8, a: &Matrix<T, D>) -> Matrix<T, D> {
    Matrix::<T, D>::from_fn(|r, c| {
        if sign(mask, r) != sign(mask, c) {
            -a[(r, c)]
        } else {
            a[(r, c)]
        }
    })
}

impl Mirror {
    /// Appends to `p` (the model's own particles) the images of the particles within `band`
    /// of the planes (measured from X; every gas particle is imaged, whatever its distance,
    /// since the gas moves far and its support grows), and returns their table. Own particles
    /// on a plane are moved exactly onto it (X, within the plane's tolerance), and their
    /// velocity's normal components set to zero.
    pub fn build<T: Real, const D: usize>(
        p: &mut Particles<T, D>,
        planes: &[Plane],
        band: f64,
    ) -> Mirror {
        assert!(planes.len() <= 6, "at most two planes per axis");
        let n = p.len();
        let mut on_plane = Vec::new();
        let mut weight = vec![1.0; n];
        let mut normal_axes = 0u8;
        for pl in planes {
            normal_axes |= 1 << pl.axis;
        }
        // on-plane masks and distances
        let mut on = vec![0u8; n];
        for i in 0..n {
            for pl in planes {
                let d = (p.x0[i][pl.axis].to_f64() - pl.at).abs();
                if d <= pl.tol {
                    on[i] |= 1 << pl.axis;
                    p.x0[i][pl.axis] = T::lit(pl.at);
                    p.v[i][pl.axis] = T::zero();
                    p.u[i][pl.axis] = T::zero();
                    weight[i] *= 0.5;
                }
            }
            if on[i] != 0 {
                on_plane.push((i as u32, on[i]));
            }
        }
        let mut images = Vec::new();
        // every non-empty subset of the planes with at most one plane per axis, in
        // increasing order (two parallel planes' images of images lie a cell width or more
        // beyond the model, out of reach when the width exceeds the band)
        let k = planes.len();
        let set_axes: Vec<u8> = (0..1u32 << k)
            .map(|set| axes_of(planes, set as u8))
            .collect();
        for set in 1u8..(1u32 << k) as u8 {
            let mask = set_axes[set as usize];
            if mask.count_ones() != set.count_ones() {
                continue;
            }
            for i in 0..n {
                if on[i] & mask != 0 {
                    continue;
                }
                let near = p.kind[i] == Kind::Gas
                    || planes.iter().enumerate().all(|(b, pl)| {
                        set >> b & 1 == 0 || (p.x0[i][pl.axis].to_f64() - pl.at).abs() < band
                    });
                if near {
                    images.push((i as u32, set));
                }
            }
        }
        for &(s, set) in &images {
            let s = s as usize;
            let r = image_record(planes, set, p.record(s), p.len() as u32);
            p.push_record(r);
        }
        log::info!(
            "symmetry: {} plane(s), {} own particles ({} on planes), {} mirror images (band {band:.3e} m)",
            planes.len(),
            n,
            on_plane.len(),
            images.len()
        );
        Mirror {
            planes: planes.to_vec(),
            n_real: n,
            images,
            set_axes,
            on_plane,
            weight: weight.into(),
            normal_axes,
            band,
            warned: None,
        }
    }

    /// Warns (once) when the images miss a pair: an own soil particle with no image across a
    /// plane (it started a band or more from it) whose image would pair with an own gas
    /// particle (r < h_gas + h_soil, the pair reach of the SPH search). Every gas particle is imaged, and the PD families
    /// are exact whatever the motion (they are built over X), so this is the one pair the
    /// band can miss. Only the gas whose supports cross the plane and the soil nearer the
    /// plane than they reach across it are paired.
    fn check_band<T: Real, const D: usize>(&mut self, p: &Particles<T, D>) {
        if self.warned.is_some() {
            return;
        }
        let n = self.n_real;
        let h_soil = exec::max_ordered(n, |i| {
            if p.kind[i] == Kind::Soil {
                p.h[i].to_f64()
            } else {
                0.0
            }
        });
        let x = |i: usize| -> [f64; 3] { crate::linalg::pad3(&(p.x0[i] + p.u[i])) };
        for pl in &self.planes {
            let (k, at, band) = (pl.axis, pl.at, self.band);
            let crossing: Vec<(usize, f64)> = (0..n)
                .filter(|&i| p.kind[i] == Kind::Gas)
                .map(|i| (i, p.h[i].to_f64() + h_soil))
                .filter(|&(i, r)| r > (x(i)[k] - at).abs())
                .collect();
            let across = crossing
                .iter()
                .map(|&(i, r)| r - (x(i)[k] - at).abs())
                .fold(0.0, f64::max);
            if across <= 0.0 {
                continue;
            }
            let missed = (0..n).find_map(|s| {
                if p.kind[s] != Kind::Soil || (p.x0[s][k].to_f64() - at).abs() < band {
                    return None;
                }
                let mut xs = x(s);
                if (xs[k] - at).abs() >= across {
                    return None;
                }
                xs[k] = 2.0 * at - xs[k];
                let hs = p.h[s].to_f64();
                crossing.iter().find_map(|&(g, _)| {
                    let xg = x(g);
                    let d2: f64 = (0..3).map(|c| (xg[c] - xs[c]).powi(2)).sum();
                    let r = p.h[g].to_f64() + hs;
                    (d2 < r * r).then_some((s, g))
                })
            });
            if let Some((s, g)) = missed {
                let w = format!(
                    "soil particle {} has no image across the plane {} = {at}, and its image would pair with gas particle {}",
                    p.id[s],
                    ["x", "y", "z"][k],
                    p.id[g]
                );
                log::warn!("symmetry: {w}; from here on the run may differ from the whole model's (a wider model of the soil near the plane, or a smaller charge, avoids it)");
                self.warned = Some(w);
                return;
            }
        }
    }

    /// The band check's finding, when it found a support the images may not cover (it is
    /// logged as a warning once).
    pub fn band_warning(&self) -> Option<&str> {
        self.warned.as_deref()
    }

    /// The weight of own particle `i` in whole-model sums.
    #[inline]
    pub fn weight(&self, i: usize) -> f64 {
        self.weight[i]
    }

    /// The mirror of a distributed rank's particles, the run's particles `gidx` (sorted; the
    /// images among them last, each with its source): the same planes and band, the images
    /// and on-plane particles that are here, with local indices, and the weights of the
    /// own particles here.
    pub fn restricted(&self, gidx: &[u32]) -> Mirror {
        let n_real = gidx.partition_point(|&g| (g as usize) < self.n_real);
        let own = &gidx[..n_real];
        let images = gidx[n_real..]
            .iter()
            .map(|&g| {
                let (s, m) = self.images[g as usize - self.n_real];
                let ls = own
                    .binary_search(&s)
                    .expect("a rank holding an image holds its source");
                (ls as u32, m)
            })
            .collect();
        let on_plane = own
            .iter()
            .enumerate()
            .filter_map(|(l, &g)| {
                self.on_plane
                    .binary_search_by_key(&g, |&(i, _)| i)
                    .ok()
                    .map(|k| (l as u32, self.on_plane[k].1))
            })
            .collect();
        Mirror {
            planes: self.planes.clone(),
            n_real,
            images,
            set_axes: self.set_axes.clone(),
            on_plane,
            weight: own.iter().map(|&g| self.weight[g as usize]).collect(),
            normal_axes: self.normal_axes,
            band: self.band,
            warned: None,
        }
    }

    /// `x` of a source reflected in the planes `set` (bit b: `planes[b]`).
    pub fn reflect_point(&self, set: u8, x: &[f64; 3]) -> [f64; 3] {
        let mut y = *x;
        for (b, pl) in self.planes.iter().enumerate() {
            if set >> b & 1 == 1 {
                y[pl.axis] = 2.0 * pl.at - y[pl.axis];
            }
        }
        y
    }

    /// Calls `f(image, source, axes)` for every image, `axes` the axes it is reflected in.
    fn each(&self, mut f: impl FnMut(usize, usize, u8)) {
        for (k, &(s, set)) in self.images.iter().enumerate() {
            f(self.n_real + k, s as usize, self.set_axes[set as usize]);
        }
    }

    /// Broken bonds of the simulated part: Σ over own particles of weight × (broken bonds
    /// in its family) / 2, rounded to the nearest integer (2^k times it is the whole
    /// model's count within 2^(k−1)).
    pub fn broken_bonds<T: Real, const D: usize>(&self, pd: &PdState<T, D>) -> u64 {
        let f = &pd.families;
        let half = exec::sum_ordered(self.n_real, 0.0, |i| {
            let nb = f.broken[f.offsets[i]..f.offsets[i + 1]]
                .iter()
                .filter(|&&b| b)
                .count();
            self.weight[i] * nb as f64
        });
        (0.5 * half).round() as u64
    }

    /// Free PD particles of the simulated part (weighted as the sums, rounded).
    pub fn free_particles<T: Real, const D: usize>(&self, pd: &PdState<T, D>) -> u64 {
        let free = &pd.shape.free;
        exec::sum_ordered(
            self.n_real,
            0.0,
            |i| {
                if free[i] {
                    self.weight[i]
                } else {
                    0.0
                }
            },
        )
        .round() as u64
    }

    /// The whole model's soil centroid at set-up: the own soil's (weighted), on the planes
    /// along their normals.
    pub fn centroid<T: Real, const D: usize>(&self, p: &Particles<T, D>) -> [f64; 3] {
        let (mut c, mut m) = ([0.0; 3], 0.0);
        for i in 0..self.n_real {
            if p.kind[i] == Kind::Soil {
                let x = crate::linalg::pad3(&p.x0[i]);
                let w = p.mass[i].to_f64() * self.weight[i];
                for k in 0..3 {
                    c[k] += w * x[k];
                }
                m += w;
            }
        }
        if m > 0.0 {
            c = c.map(|x| x / m);
        }
        for pl in &self.planes {
            // an axis with two planes keeps the part's centroid (the cell's)
            if self.planes.iter().filter(|o| o.axis == pl.axis).count() == 1 {
                c[pl.axis] = pl.at;
            }
        }
        c
    }

    /// Sets the components normal to the planes of the on-plane own particles' `a` to zero.
    pub fn constrain<T: Real, const D: usize>(&self, a: &mut [Vector<T, D>]) {
        for &(i, m) in &self.on_plane {
            for k in 0..D {
                if sign(m, k) {
                    a[i as usize][k] = T::zero();
                }
            }
        }
    }
}

/// The step hook of a run with symmetry planes: the images' fields copied (reflected) from
/// their sources at the points where a distributed run refreshes its ghosts.
impl<T: Real, const D: usize> StepHook<T, D> for Mirror {
    fn after_drift(
        &mut self,
        p: &mut Particles<T, D>,
        v_pred: &mut [Vector<T, D>],
        rho_pred: &mut [T],
        e_pred: &mut [T],
    ) {
        self.each(|i, s, m| {
            p.u[i] = reflect(m, &p.u[s]);
            p.v[i] = reflect(m, &p.v[s]);
            v_pred[i] = reflect(m, &v_pred[s]);
            p.rho[i] = p.rho[s];
            p.e[i] = p.e[s];
            p.alpha[i] = p.alpha[s];
            rho_pred[i] = rho_pred[s];
            e_pred[i] = e_pred[s];
        });
    }

    fn after_kinematics(&mut self, p: &mut Particles<T, D>, point: &mut [PdPoint<T, D>]) {
        self.check_band(p);
        self.each(|i, s, m| {
            let src = point[s];
            let pt = &mut point[i];
            pt.pk_inv = reflect_tensor(m, &src.pk_inv);
            pt.f = reflect_tensor(m, &src.f);
            pt.j = src.j;
            pt.q = src.q;
            p.rho[i] = p.rho[s];
            p.h[i] = p.h[s];
            p.p[i] = p.p[s];
            p.c[i] = p.c[s];
        });
    }

    fn after_prepare(&mut self, minv_t: &mut Correction<'_, T, D>) {
        self.each(|i, s, m| minv_t.set(i, reflect_tensor(m, &minv_t.get(s))));
    }

    fn after_rates(&mut self, acc: &mut [Vector<T, D>]) {
        self.constrain(acc);
    }

    fn refresh_density(&mut self, rho: &mut [T]) {
        self.each(|i, s, _| rho[i] = rho[s]);
    }
}

/// How far from a plane (in X) an own soil particle gets an image: the largest PD horizon,
/// or the SPH support 2h of the largest initial h with room for h to double, whichever is
/// larger, plus the Verlet skin. (Every gas particle is imaged.)
pub fn image_band<T: Real, const D: usize>(
    p: &Particles<T, D>,
    materials: &[crate::sim::Material<T>],
    settings: &crate::sim::Settings<T>,
) -> f64 {
    let eta = settings.sph.eta.to_f64();
    let (mut horizon, mut hmax, mut hmin) = (0.0f64, 0.0f64, f64::INFINITY);
    for i in 0..p.len() {
        let dx = p.spacing[i].to_f64();
        if let crate::sim::Material::Soil(s) = &materials[p.material[i] as usize] {
            horizon = horizon.max(s.horizon_factor * dx);
        }
        hmax = hmax.max(eta * dx);
        hmin = hmin.min(eta * dx);
    }
    horizon.max(2.0 * crate::sph::kernel::SUPPORT * hmax) + settings.skin * hmin
}
