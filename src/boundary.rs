//! Gravity, geostatic initial stress and the boundaries of a model (docs/method.md, "Gravity,
//! geostatic stress and boundaries"): prescribed-velocity constraints (`fixed`, `velocity`,
//! rollers by component), the absorbing layer of the soil (a graded mass-proportional damping
//! layer, Israeli & Orszag 1981; Semblat, Lenti & Gandomzadeh 2011), and their energy terms.
//!
//! Everything here is a function of a particle's reference position X, kind and material, so
//! that no per-particle field is needed and a distributed run's ranks (which hold their part
//! of the particles, ghosts included) select exactly what the single-process run selects.
//!
//! The step ([`crate::sim`]) calls, in order: [`Boundaries::damp`] (half a step of the layer's
//! damping, as the exact factor e^{−η dt/2}), the first half kick, [`Boundaries::constrain`]
//! (v and the predicted v* set to the prescribed components, so u follows them exactly), the
//! drift and the rates (to which [`Boundaries::add_gravity`] adds g), the second half kick,
//! [`Boundaries::constrain`] again and [`Boundaries::damp`]. Each writes its per-particle
//! energy increments of the step (the constraint forces' work, the energy the layer took), which
//! the caller sums over its own particles in a fixed order.

use crate::geometry::Shape;
use crate::linalg::{pad3, Vector};
use crate::particles::{Kind, Particles};
use crate::real::Real;
use nalgebra::Matrix3;

/// A prescribed velocity on the particles whose reference position X lies in `shape` (and,
/// with `material`, whose material is that one).
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    /// The selection in the reference configuration.
    pub shape: Shape,
    /// Only particles of this material (index into the material table).
    pub material: Option<u16>,
    /// The prescribed velocity (m/s; unused components 0).
    pub velocity: [f64; 3],
    /// Which components are prescribed (x, y, z).
    pub components: [bool; 3],
}

impl Constraint {
    /// Whether particle `i` is held by this constraint.
    #[inline]
    pub fn selects<T: Real, const D: usize>(&self, p: &Particles<T, D>, i: usize) -> bool {
        self.material.is_none_or(|m| m == p.material[i])
            && self.shape.contains(&pad3(&p.x0[i])[..D])
    }
}

/// One face of the absorbing layer: the particles within `thickness` of the plane
/// X_axis = `plane` on the inner side are damped with η(d) = η_max (d/L)^n, d the depth into
/// the layer (0 at its inner edge, L = `thickness` at the face).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Face {
    /// The axis the face is normal to (0, 1, 2).
    pub axis: usize,
    /// The face is the upper (`+`) side of the bounding box.
    pub plus: bool,
    /// The face's coordinate.
    pub plane: f64,
    /// Layer thickness L (m).
    pub thickness: f64,
    /// Damping rate at the face η_max (1/s).
    pub eta_max: f64,
    /// Grading exponent n.
    pub power: f64,
}

impl Face {
    /// η at reference position `x` (0 outside the layer).
    #[inline]
    pub fn eta(&self, x: &[f64; 3]) -> f64 {
        let inside = if self.plus {
            x[self.axis] - (self.plane - self.thickness)
        } else {
            (self.plane + self.thickness) - x[self.axis]
        };
        if inside <= 0.0 {
            return 0.0;
        }
        let s = (inside / self.thickness).min(1.0);
        self.eta_max * s.powf(self.power)
    }
}

/// A geostatic initial stress on the soil particles of `material` whose X lies in `shape`:
/// σ_v = −ρ⁰ |g| d along the up axis −ĝ, σ_h = K₀ σ_v across it, d = `surface` − X·(−ĝ) (zero
/// above the surface). Tension is positive.
#[derive(Clone, Debug, PartialEq)]
pub struct Geostatic {
    /// The region's shape.
    pub shape: Shape,
    /// The region's material.
    pub material: u16,
    /// The free surface's coordinate along the up axis.
    pub surface: f64,
    /// K₀ = σ_h / σ_v.
    pub k0: f64,
}

/// The resolved `[gravity]`, `[[boundary]]` and region `geostatic` keys of a case (all off
/// by default).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Boundaries {
    /// The body force g (m/s²), if any.
    pub gravity: Option<[f64; 3]>,
    /// Prescribed velocities, in case order (a later one wins on a component both prescribe).
    pub constraints: Vec<Constraint>,
    /// The absorbing layer's faces (η is the largest over the faces at a corner).
    pub faces: Vec<Face>,
    /// Geostatic initial stresses, in region order (a later one wins).
    pub geostatic: Vec<Geostatic>,
}

/// The accumulated energy terms of the boundaries and this step's per-particle increments.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BoundaryState {
    /// Work done on the model by the prescribed motion so far (J).
    pub work: f64,
    /// Energy taken out by the absorbing layer so far (J).
    pub absorbed: f64,
    /// This step's (constraint work, absorbed energy) per particle.
    pub inc: Vec<[f64; 2]>,
    /// The own particles (the first `n_real`) and their weights in the whole-model sums,
    /// for a model with symmetry planes (on-plane particles count ½ per plane; the images
    /// after them not at all); `None`: every particle with weight 1.
    pub weights: Option<(usize, std::sync::Arc<[f64]>)>,
}

impl BoundaryState {
    /// The start of a step of `n` particles: clears the increments, then half a step of the
    /// layer's damping (before the first half kick).
    pub fn begin_step<T: Real, const D: usize>(
        &mut self,
        b: &Boundaries,
        p: &mut Particles<T, D>,
        half: f64,
    ) {
        if !b.acts() {
            return;
        }
        self.inc.clear();
        self.inc.resize(p.len(), [0.0; 2]);
        let mut v = std::mem::take(&mut p.v);
        b.damp(p, &mut v, half, &mut self.inc);
        p.v = v;
    }

    /// After the first half kick: the held components of v and of the predicted `v_pred`.
    pub fn after_first_kick<T: Real, const D: usize>(
        &mut self,
        b: &Boundaries,
        p: &mut Particles<T, D>,
        v_pred: &mut [Vector<T, D>],
    ) {
        if !b.acts() {
            return;
        }
        let mut v = std::mem::take(&mut p.v);
        b.constrain(p, &mut v, Some(v_pred), &mut self.inc);
        p.v = v;
    }

    /// After the second half kick: the held components of v, half a step of damping, and
    /// the step's increments of the own particles added (in a fixed order), each times its
    /// weight in the whole-model sums ([`BoundaryState::weights`]).
    pub fn end_step<T: Real, const D: usize>(
        &mut self,
        b: &Boundaries,
        p: &mut Particles<T, D>,
        half: f64,
    ) {
        if !b.acts() {
            return;
        }
        let mut v = std::mem::take(&mut p.v);
        b.constrain(p, &mut v, None, &mut self.inc);
        b.damp(p, &mut v, half, &mut self.inc);
        p.v = v;
        let inc = &self.inc;
        let weight = self.weights.as_ref();
        let n_real = weight.map_or(p.len(), |w| w.0);
        let s = crate::exec::sum_ordered(n_real, Pair([0.0; 2]), |i| {
            let w = weight.map_or(1.0, |w| w.1[i]);
            Pair([inc[i][0] * w, inc[i][1] * w])
        });
        self.work += s.0[0];
        self.absorbed += s.0[1];
    }
}

/// Two sums reduced together.
#[derive(Clone, Copy)]
struct Pair([f64; 2]);
impl std::ops::Add for Pair {
    type Output = Pair;
    fn add(self, o: Pair) -> Pair {
        Pair([self.0[0] + o.0[0], self.0[1] + o.0[1]])
    }
}

impl Boundaries {
    /// Whether any boundary, gravity or geostatic stress is set.
    pub fn any(&self) -> bool {
        self.gravity.is_some()
            || !self.constraints.is_empty()
            || !self.faces.is_empty()
            || !self.geostatic.is_empty()
    }

    /// Whether the step has anything to do (constraints or a layer).
    pub fn acts(&self) -> bool {
        !self.constraints.is_empty() || !self.faces.is_empty()
    }

    /// The prescribed velocity and component mask of particle `i` (None: free).
    #[inline]
    pub fn prescribed<T: Real, const D: usize>(
        &self,
        p: &Particles<T, D>,
        i: usize,
    ) -> Option<([f64; 3], [bool; 3])> {
        let mut out: Option<([f64; 3], [bool; 3])> = None;
        for c in &self.constraints {
            if c.selects(p, i) {
                let (v, m) = out.get_or_insert(([0.0; 3], [false; 3]));
                for k in 0..D {
                    if c.components[k] {
                        v[k] = c.velocity[k];
                        m[k] = true;
                    }
                }
            }
        }
        out
    }

    /// The layer's damping rate η at particle `i` (0 for gas and outside the layer).
    #[inline]
    pub fn eta<T: Real, const D: usize>(&self, p: &Particles<T, D>, i: usize) -> f64 {
        if self.faces.is_empty() || p.kind[i] != Kind::Soil {
            return 0.0;
        }
        let x = pad3(&p.x0[i]);
        self.faces.iter().map(|f| f.eta(&x)).fold(0.0, f64::max)
    }

    /// Sets the prescribed components of the velocities `v` (and of `v_pred`, when given) of
    /// every particle, adding to `inc[i][0]` the constraint force's work over the half step
    /// `half`: the impulse m (v_set − v) times v_set per prescribed component.
    pub fn constrain<T: Real, const D: usize>(
        &self,
        p: &Particles<T, D>,
        v: &mut [Vector<T, D>],
        v_pred: Option<&mut [Vector<T, D>]>,
        inc: &mut [[f64; 2]],
    ) {
        if self.constraints.is_empty() {
            return;
        }
        crate::exec::for_each_mut2(v, inc, |i, vi, w| {
            if let Some((vs, mask)) = self.prescribed(p, i) {
                let m = p.mass[i].to_f64();
                for k in 0..D {
                    if mask[k] {
                        w[0] += m * (vs[k] - vi[k].to_f64()) * vs[k];
                        vi[k] = T::lit(vs[k]);
                    }
                }
            }
        });
        if let Some(vp) = v_pred {
            crate::exec::for_each_mut(vp, |i, vi| {
                if let Some((vs, mask)) = self.prescribed(p, i) {
                    for k in 0..D {
                        if mask[k] {
                            vi[k] = T::lit(vs[k]);
                        }
                    }
                }
            });
        }
    }

    /// Half a step `half` of the layer's damping a = −η v as the exact factor e^{−η half}
    /// on the free components of the soil's velocities `v`, adding the kinetic energy taken
    /// to `inc[i][1]`. Unconditionally stable, and each particle's own (so the same for any
    /// thread count).
    pub fn damp<T: Real, const D: usize>(
        &self,
        p: &Particles<T, D>,
        v: &mut [Vector<T, D>],
        half: f64,
        inc: &mut [[f64; 2]],
    ) {
        if self.faces.is_empty() {
            return;
        }
        crate::exec::for_each_mut2(v, inc, |i, vi, w| {
            let eta = self.eta(p, i);
            if eta <= 0.0 {
                return;
            }
            let mask = self.prescribed(p, i).map_or([false; 3], |c| c.1);
            let f = T::lit((-eta * half).exp());
            let m = p.mass[i].to_f64();
            for k in 0..D {
                if !mask[k] {
                    let before = vi[k].to_f64();
                    vi[k] *= f;
                    let after = vi[k].to_f64();
                    w[1] += 0.5 * m * (before * before - after * after);
                }
            }
        });
    }

    /// Adds g to every acceleration.
    pub fn add_gravity<T: Real, const D: usize>(&self, acc: &mut [Vector<T, D>]) {
        if let Some(g) = self.gravity {
            let g = Vector::<T, D>::from_fn(|k, _| T::lit(g[k]));
            crate::exec::for_each_mut(acc, |_, a| *a += g);
        }
    }

    /// Gravitational potential energy relative to t = 0 of particle `i`: −m g·u.
    #[inline]
    pub fn potential<T: Real, const D: usize>(&self, p: &Particles<T, D>, i: usize) -> f64 {
        match self.gravity {
            None => 0.0,
            Some(g) => {
                let u = pad3(&p.u[i]);
                -p.mass[i].to_f64() * (g[0] * u[0] + g[1] * u[1] + g[2] * u[2])
            }
        }
    }

    /// The geostatic initial Cauchy stress of particle `i` (None where no geostatic region
    /// holds it), from ρ⁰ of the particle and the gravity of the case.
    pub fn geostatic_stress<T: Real, const D: usize>(
        &self,
        p: &Particles<T, D>,
        i: usize,
    ) -> Option<Matrix3<f64>> {
        let g = self.gravity?;
        let x = pad3(&p.x0[i]);
        let gs = self
            .geostatic
            .iter()
            .rev()
            .find(|s| s.material == p.material[i] && s.shape.contains(&x[..D]))?;
        Some(geostatic_tensor(
            g,
            gs.surface,
            gs.k0,
            p.rho0[i].to_f64(),
            &x,
        ))
    }
}

/// Sets the prescribed components of the initial velocities (so the first kick starts from
/// them; a restored state already has them).
pub fn constrain_initial<T: Real, const D: usize>(b: &Boundaries, p: &mut Particles<T, D>) {
    if b.constraints.is_empty() {
        return;
    }
    let mut v = std::mem::take(&mut p.v);
    let mut inc = vec![[0.0; 2]; v.len()];
    b.constrain(p, &mut v, None, &mut inc);
    p.v = v;
}

/// Replaces the initial stress of every soil particle of a geostatic region by its
/// geostatic stress ([`Boundaries::geostatic_stress`]); called where the PD state is built,
/// which the single-process and the distributed runs share.
pub fn set_geostatic<T: Real, const D: usize>(
    b: &Boundaries,
    p: &Particles<T, D>,
    pd: &mut crate::pd::solver::PdState<T, D>,
) {
    if b.geostatic.is_empty() {
        return;
    }
    for i in 0..p.len() {
        if !pd.member[i] {
            continue;
        }
        if let Some(s) = b.geostatic_stress(p, i) {
            if let Some(model) = pd.models[p.material[i] as usize].as_ref() {
                pd.state[i] = crate::material::SoilState::with_stress(model, s.map(T::lit));
            }
        }
    }
}

/// The geostatic stress σ = σ_h I + (σ_v − σ_h) n̂ n̂ᵀ at `x` under gravity `g`, n̂ = −ĝ the
/// up direction, σ_v = −ρ |g| d, σ_h = K₀ σ_v, d = max(0, `surface` − x·n̂).
pub fn geostatic_tensor(
    g: [f64; 3],
    surface: f64,
    k0: f64,
    rho: f64,
    x: &[f64; 3],
) -> Matrix3<f64> {
    let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let n = [-g[0] / gn, -g[1] / gn, -g[2] / gn];
    let depth = (surface - (x[0] * n[0] + x[1] * n[1] + x[2] * n[2])).max(0.0);
    let sv = -rho * gn * depth;
    let sh = k0 * sv;
    Matrix3::from_fn(|a, b| {
        let id = if a == b { sh } else { 0.0 };
        id + (sv - sh) * n[a] * n[b]
    })
}

/// Depth below the surface along −ĝ of `x`.
pub fn depth(g: [f64; 3], surface: f64, x: &[f64; 3]) -> f64 {
    let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    surface + (x[0] * g[0] + x[1] * g[1] + x[2] * g[2]) / gn
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geostatic_tensor_is_rho_g_depth_vertically_and_k0_times_it_across() {
        // g = −9.81 ẑ, surface z = 1, a point at z = −1: d = 2 m, ρ = 2000
        let s = geostatic_tensor([0.0, 0.0, -9.81], 1.0, 0.5, 2000.0, &[0.3, 0.2, -1.0]);
        let sv = -2000.0 * 9.81 * 2.0;
        assert!((s[(2, 2)] - sv).abs() < 1e-9 * sv.abs());
        assert!((s[(0, 0)] - 0.5 * sv).abs() < 1e-9 * sv.abs());
        assert!((s[(1, 1)] - 0.5 * sv).abs() < 1e-9 * sv.abs());
        assert_eq!(s[(0, 1)], 0.0);
        // above the surface: no stress; an oblique g is the same tensor rotated
        assert_eq!(
            geostatic_tensor([0.0, -9.81, 0.0], 0.0, 0.5, 1.0, &[0.0, 1.0, 0.0]),
            Matrix3::zeros()
        );
        let s = geostatic_tensor([-1.0, -1.0, 0.0], 0.0, 1.0, 1.0, &[-1.0, -1.0, 0.0]);
        // K₀ = 1: isotropic −ρ|g|d with d = √2, |g| = √2
        assert!((s[(0, 0)] + 2.0).abs() < 1e-12 && s[(0, 1)].abs() < 1e-12);
        assert!((depth([0.0, 0.0, -9.81], 1.0, &[0.0, 0.0, -1.0]) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn layer_grades_from_zero_at_its_inner_edge_to_eta_max_at_the_face() {
        let f = Face {
            axis: 0,
            plus: true,
            plane: 1.0,
            thickness: 0.2,
            eta_max: 100.0,
            power: 2.0,
        };
        assert_eq!(f.eta(&[0.7, 0.0, 0.0]), 0.0);
        assert!((f.eta(&[0.9, 0.0, 0.0]) - 25.0).abs() < 1e-9);
        assert!((f.eta(&[1.0, 0.0, 0.0]) - 100.0).abs() < 1e-9);
        let g = Face {
            plus: false,
            plane: 0.0,
            ..f
        };
        assert!((g.eta(&[0.1, 0.0, 0.0]) - 25.0).abs() < 1e-9);
        assert_eq!(g.eta(&[0.3, 0.0, 0.0]), 0.0);
    }
}
