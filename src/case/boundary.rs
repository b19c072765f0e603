//! The case keys of gravity, geostatic stress and boundaries (`[gravity]`, a region's
//! `geostatic`, `[[boundary]]`; docs/cases.md), their range checks, and their resolution into
//! [`crate::boundary::Boundaries`] once the particles exist (a selection that picks no
//! particle, a layer thinner than the horizon or a geostatic state outside the yield surface
//! is refused there, naming the key).

use super::{Case, ShapeKind};
use crate::boundary::{Boundaries, Constraint, Face, Geostatic};
use crate::error::{Error, Result};
use crate::geometry::Shape;
use crate::linalg::pad3;
use crate::material::SoilModel;
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sim::Material;
use serde::{Deserialize, Serialize};

/// `[gravity]`.
#[derive(Clone, Debug, Deserialize, Serialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GravitySpec {
    /// The body force (m/s², D components), e.g. `[0.0, 0.0, -9.81]`.
    pub g: Vec<f64>,
}

/// A region's `geostatic = { surface, k0 }`.
#[derive(Clone, Debug, Deserialize, Serialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GeostaticSpec {
    /// The free surface's coordinate along −ĝ (the up axis).
    pub surface: f64,
    /// K₀ = σ_h/σ_v, in (0, 10] (default 1 − sin φ′ of the region's material; an elastic
    /// material, which has no φ′, needs it given).
    #[serde(default)]
    pub k0: Option<f64>,
}

/// `[[boundary]] kind`.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryKind {
    /// Zero velocity on the selected particles (the prescribed components).
    Fixed,
    /// A prescribed constant velocity on the selected particles.
    Velocity,
    /// A graded damping layer along faces of the soil's initial bounding box.
    Absorbing,
}

/// The default dimensionless strength η_max L / c_p of the absorbing layer (docs/method.md).
pub const DEFAULT_STRENGTH: f64 = 4.0;
/// The default grading exponent of the absorbing layer.
pub const DEFAULT_POWER: f64 = 2.0;

/// `[[boundary]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    /// `"fixed"`, `"velocity"` or `"absorbing"`.
    pub kind: BoundaryKind,
    /// Fixed/velocity: `"box"`, `"sphere"` or `"cylinder"`, selecting by reference position.
    #[serde(default)]
    pub shape: Option<ShapeKind>,
    /// Box corner.
    #[serde(default)]
    pub min: Option<Vec<f64>>,
    /// Box corner.
    #[serde(default)]
    pub max: Option<Vec<f64>>,
    /// Sphere/cylinder centre.
    #[serde(default)]
    pub center: Option<Vec<f64>>,
    /// Sphere/cylinder radius.
    #[serde(default)]
    pub radius: Option<f64>,
    /// Cylinder length.
    #[serde(default)]
    pub length: Option<f64>,
    /// Cylinder axis (0, 1, 2).
    #[serde(default)]
    pub axis: Option<usize>,
    /// Fixed/velocity: only particles of this material.
    #[serde(default)]
    pub material: Option<String>,
    /// Velocity: the prescribed velocity (m/s, D components).
    #[serde(default)]
    pub velocity: Option<Vec<f64>>,
    /// Fixed/velocity: the prescribed components (default all), e.g. `["x"]` for a roller
    /// on an x face.
    #[serde(default)]
    pub components: Option<Vec<String>>,
    /// Absorbing: faces of the soil's initial bounding box, any of `"x-"`, `"x+"`, `"y-"`,
    /// `"y+"`, `"z-"`, `"z+"`.
    #[serde(default)]
    pub faces: Option<Vec<String>>,
    /// Absorbing: layer thickness L (m), ≥ the soil's largest horizon.
    #[serde(default)]
    pub thickness: Option<f64>,
    /// Absorbing: η_max L / c_p, the damping rate at the face in units of the P-wave transit
    /// time of the layer (default [`DEFAULT_STRENGTH`]).
    #[serde(default)]
    pub strength: Option<f64>,
    /// Absorbing: the grading exponent n of η(d) = η_max (d/L)^n (default [`DEFAULT_POWER`]).
    #[serde(default)]
    pub power: Option<f64>,
}

const AXES: [&str; 3] = ["x", "y", "z"];

fn axis_of(name: &str, d: usize) -> Option<usize> {
    AXES[..d].iter().position(|a| *a == name)
}

impl Case {
    /// The range checks of `[gravity]`, `[[boundary]]` and the regions' `geostatic`.
    pub(crate) fn validate_boundaries(&self, file: &str) -> Result<()> {
        let d = self.dimension;
        let vec_ok = |k: &str, v: &[f64]| -> Result<()> {
            if v.len() != d {
                return Err(Error::invalid(
                    file,
                    k,
                    format!("{v:?}"),
                    format!("must have {d} components (dimension = {d})"),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid(file, k, format!("{v:?}"), "must be finite"));
            }
            Ok(())
        };
        if let Some(g) = &self.gravity {
            vec_ok("gravity.g", &g.g)?;
            if g.g.iter().all(|&x| x == 0.0) {
                return Err(Error::invalid(
                    file,
                    "gravity.g",
                    format!("{:?}", g.g),
                    "must not be zero (leave [gravity] out for no gravity)",
                ));
            }
        }
        for (r, reg) in self.regions.iter().enumerate() {
            let Some(gs) = &reg.geostatic else { continue };
            let key = format!("region[{r}].geostatic");
            if self.gravity.is_none() {
                return Err(Error::invalid(
                    file,
                    key,
                    "(given)",
                    "needs [gravity] (the stress is ρ g × depth)",
                ));
            }
            if reg.shape == ShapeKind::Mesh {
                return Err(Error::invalid(
                    file,
                    key,
                    "(given)",
                    "applies to box, sphere and cylinder regions only",
                ));
            }
            let mat = self.materials.iter().find(|m| m.name == reg.material);
            if mat.is_some_and(|m| m.model.is_gas()) {
                return Err(Error::invalid(
                    file,
                    key,
                    format!("(on the gas material {:?})", reg.material),
                    "applies to a soil region only",
                ));
            }
            if !gs.surface.is_finite() {
                return Err(Error::invalid(
                    file,
                    format!("{key}.surface"),
                    gs.surface,
                    "must be finite",
                ));
            }
            match gs.k0 {
                Some(k) if !(k > 0.0 && k <= 10.0) => {
                    return Err(Error::invalid(
                        file,
                        format!("{key}.k0"),
                        k,
                        "must be in (0, 10]",
                    ))
                }
                None if mat.is_some_and(|m| m.friction_angle.is_none()) => {
                    return Err(Error::invalid(
                        file,
                        format!("{key}.k0"),
                        "(missing)",
                        format!(
                            "is required: material {:?} has no friction_angle for the default 1 − sin φ′",
                            reg.material
                        ),
                    ))
                }
                _ => {}
            }
        }
        let names: Vec<&str> = self.materials.iter().map(|m| m.name.as_str()).collect();
        for (b, spec) in self.boundaries.iter().enumerate() {
            let key = |k: &str| format!("boundary[{b}].{k}");
            let bad = |k: &str, v: &dyn std::fmt::Display, e: &str| {
                Err(Error::invalid(file, key(k), v, e))
            };
            let absorbing = spec.kind == BoundaryKind::Absorbing;
            let only = |k: &str, given: bool, what: &str| -> Result<()> {
                if given {
                    return bad(k, &"(given)", &format!("applies to {what} only"));
                }
                Ok(())
            };
            only(
                "velocity",
                spec.velocity.is_some() && spec.kind != BoundaryKind::Velocity,
                "kind = \"velocity\"",
            )?;
            for (k, given) in [
                ("faces", spec.faces.is_some()),
                ("thickness", spec.thickness.is_some()),
                ("strength", spec.strength.is_some()),
                ("power", spec.power.is_some()),
            ] {
                only(k, given && !absorbing, "kind = \"absorbing\"")?;
            }
            for (k, given) in [
                ("shape", spec.shape.is_some()),
                ("min", spec.min.is_some()),
                ("max", spec.max.is_some()),
                ("center", spec.center.is_some()),
                ("radius", spec.radius.is_some()),
                ("length", spec.length.is_some()),
                ("axis", spec.axis.is_some()),
                ("material", spec.material.is_some()),
                ("components", spec.components.is_some()),
            ] {
                only(k, given && absorbing, "kind = \"fixed\" or \"velocity\"")?;
            }
            if absorbing {
                let faces = spec.faces.as_deref().unwrap_or_default();
                if faces.is_empty() {
                    return bad("faces", &"[]", "must list at least one face");
                }
                for f in faces {
                    let ok = f.len() == 2
                        && axis_of(&f[..1], d).is_some()
                        && matches!(&f[1..], "-" | "+");
                    if !ok {
                        let allowed: Vec<String> = AXES[..d]
                            .iter()
                            .flat_map(|a| [format!("{a}-"), format!("{a}+")])
                            .collect();
                        return bad(
                            "faces",
                            &format!("{f:?}"),
                            &format!("each face must be one of {allowed:?}"),
                        );
                    }
                }
                let t = spec.thickness.ok_or_else(|| {
                    Error::invalid(file, key("thickness"), "(missing)", "is required")
                })?;
                if !(t > 0.0 && t.is_finite()) {
                    return bad("thickness", &t, "must be > 0");
                }
                if let Some(s) = spec.strength {
                    if !(s > 0.0 && s <= 1000.0) {
                        return bad("strength", &s, "must be in (0, 1000]");
                    }
                }
                if let Some(n) = spec.power {
                    if !(0.0..=8.0).contains(&n) {
                        return bad("power", &n, "must be in [0, 8]");
                    }
                }
                continue;
            }
            if let Some(m) = &spec.material {
                if !names.contains(&m.as_str()) {
                    return bad(
                        "material",
                        &format!("{m:?}"),
                        &format!("is not a material of this case (one of {names:?})"),
                    );
                }
            }
            if let Some(c) = &spec.components {
                if c.is_empty() {
                    return bad("components", &"[]", "must list at least one component");
                }
                for a in c {
                    if axis_of(a, d).is_none() {
                        return bad(
                            "components",
                            &format!("{a:?}"),
                            &format!("each component must be one of {:?}", &AXES[..d]),
                        );
                    }
                }
            }
            match (&spec.velocity, spec.kind) {
                (Some(v), _) => vec_ok(&key("velocity"), v)?,
                (None, BoundaryKind::Velocity) => {
                    return bad(
                        "velocity",
                        &"(missing)",
                        "is required for kind = \"velocity\"",
                    )
                }
                _ => {}
            }
            self.boundary_shape(file, b)?;
        }
        Ok(())
    }

    /// The selection shape of fixed/velocity boundary `b`.
    fn boundary_shape(&self, file: &str, b: usize) -> Result<Shape> {
        let spec = &self.boundaries[b];
        let d = self.dimension;
        let key = |k: &str| format!("boundary[{b}].{k}");
        let kind = spec.shape.ok_or_else(|| {
            Error::invalid(
                file,
                key("shape"),
                "(missing)",
                "is required: \"box\", \"sphere\" or \"cylinder\"",
            )
        })?;
        let need_v = |k: &str, v: &Option<Vec<f64>>| -> Result<Vec<f64>> {
            let v = v.clone().ok_or_else(|| {
                Error::invalid(
                    file,
                    key(k),
                    "(missing)",
                    format!("is required for shape = \"{kind}\""),
                )
            })?;
            if v.len() != d || v.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    file,
                    key(k),
                    format!("{v:?}"),
                    format!("must have {d} finite components (dimension = {d})"),
                ));
            }
            Ok(v)
        };
        let need_f = |k: &str, v: Option<f64>| -> Result<f64> {
            match v {
                Some(x) if x > 0.0 && x.is_finite() => Ok(x),
                Some(x) => Err(Error::invalid(file, key(k), x, "must be > 0")),
                None => Err(Error::invalid(
                    file,
                    key(k),
                    "(missing)",
                    format!("is required for shape = \"{kind}\""),
                )),
            }
        };
        match kind {
            ShapeKind::Box => {
                let (min, max) = (need_v("min", &spec.min)?, need_v("max", &spec.max)?);
                if (0..d).any(|k| !(max[k] >= min[k])) {
                    return Err(Error::invalid(
                        file,
                        key("max"),
                        format!("{max:?}"),
                        format!("must be ≥ min = {min:?} in every component"),
                    ));
                }
                Ok(Shape::Box { min, max })
            }
            ShapeKind::Sphere => Ok(Shape::Sphere {
                center: need_v("center", &spec.center)?,
                radius: need_f("radius", spec.radius)?,
            }),
            ShapeKind::Cylinder => {
                let axis = spec.axis.unwrap_or(d - 1);
                if axis >= d {
                    return Err(Error::invalid(
                        file,
                        key("axis"),
                        axis,
                        format!("must be < dimension = {d}"),
                    ));
                }
                Ok(Shape::Cylinder {
                    center: need_v("center", &spec.center)?,
                    radius: need_f("radius", spec.radius)?,
                    length: need_f("length", spec.length)?,
                    axis,
                })
            }
            ShapeKind::Mesh => Err(Error::invalid(
                file,
                key("shape"),
                "\"mesh\"",
                "must be \"box\", \"sphere\" or \"cylinder\"",
            )),
        }
    }

    /// Resolves the boundary keys of a validated case against its particles and material
    /// table: each selection must pick a particle, a layer must be at least the soil's
    /// largest horizon thick, and a geostatic state must lie inside the Drucker–Prager yield
    /// surface (checked at every particle; refused naming the region and the shallowest depth
    /// outside it).
    pub fn resolve_boundaries<T: Real, const D: usize>(
        &self,
        file: &str,
        p: &Particles<T, D>,
        materials: &[Material<T>],
    ) -> Result<Boundaries> {
        let mut out = Boundaries {
            gravity: self.gravity.as_ref().map(|g| {
                let mut a = [0.0; 3];
                a[..D].copy_from_slice(&g.g);
                a
            }),
            ..Default::default()
        };
        let mat_index = |name: &str| self.materials.iter().position(|m| m.name == name);
        let soil_of = |m: u16| match &materials[m as usize] {
            Material::Soil(s) => Some(&**s),
            Material::Gas { .. } => None,
        };
        // the soil's bounding box, largest horizon and P-wave speed
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        let (mut horizon, mut cp) = (0.0f64, 0.0f64);
        for i in 0..p.len() {
            if p.kind[i] != Kind::Soil {
                continue;
            }
            let x = pad3(&p.x0[i]);
            for k in 0..D {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
            if let Some(s) = soil_of(p.material[i]) {
                horizon = horizon.max(s.horizon_factor * p.spacing[i].to_f64());
                cp = cp.max(s.p_wave_speed());
            }
        }
        for (b, spec) in self.boundaries.iter().enumerate() {
            let key = |k: &str| format!("boundary[{b}].{k}");
            if spec.kind == BoundaryKind::Absorbing {
                if cp == 0.0 {
                    return Err(Error::invalid(
                        file,
                        key("kind"),
                        "\"absorbing\"",
                        "needs soil (the layer damps the soil only)",
                    ));
                }
                let t = spec.thickness.expect("validated");
                if t < horizon * (1.0 - 1e-12) {
                    return Err(Error::invalid(
                        file,
                        key("thickness"),
                        t,
                        format!("must be ≥ the soil's largest horizon δ = {horizon:.6e} m"),
                    ));
                }
                let strength = spec.strength.unwrap_or(DEFAULT_STRENGTH);
                for f in spec.faces.as_deref().unwrap_or_default() {
                    let axis = axis_of(&f[..1], D).expect("validated");
                    let plus = &f[1..] == "+";
                    let face = Face {
                        axis,
                        plus,
                        plane: if plus { hi[axis] } else { lo[axis] },
                        thickness: t,
                        eta_max: strength * cp / t,
                        power: spec.power.unwrap_or(DEFAULT_POWER),
                    };
                    out.faces.push(face);
                }
                continue;
            }
            let shape = self.boundary_shape(file, b)?;
            let material = spec
                .material
                .as_deref()
                .map(|m| mat_index(m).expect("validated") as u16);
            let mut velocity = [0.0; 3];
            if let Some(v) = &spec.velocity {
                velocity[..D].copy_from_slice(v);
            }
            let mut components = [false; 3];
            match &spec.components {
                None => components[..D].fill(true),
                Some(c) => {
                    for a in c {
                        components[axis_of(a, D).expect("validated")] = true;
                    }
                }
            }
            let c = Constraint {
                shape,
                material,
                velocity,
                components,
            };
            if !(0..p.len()).any(|i| c.selects(p, i)) {
                return Err(Error::invalid(
                    file,
                    key("shape"),
                    format!("\"{}\"", spec.shape.expect("validated")),
                    match &spec.material {
                        Some(m) => {
                            format!("selects no particle of material {m:?} (by initial position)")
                        }
                        None => "selects no particle (by initial position)".to_string(),
                    },
                ));
            }
            out.constraints.push(c);
        }
        for (r, reg) in self.regions.iter().enumerate() {
            let Some(gs) = &reg.geostatic else { continue };
            let key = format!("region[{r}].geostatic");
            let m = mat_index(&reg.material).expect("validated") as u16;
            let soil = soil_of(m).expect("validated: soil");
            let k0 = gs.k0.unwrap_or_else(|| {
                let phi = self.materials[m as usize]
                    .friction_angle
                    .expect("validated");
                1.0 - phi.to_radians().sin()
            });
            let entry = Geostatic {
                shape: self.region_shape(file, r)?,
                material: m,
                surface: gs.surface,
                k0,
            };
            let g = out.gravity.expect("validated");
            let mut worst: Option<f64> = None;
            let mut any = false;
            for i in 0..p.len() {
                let x = pad3(&p.x0[i]);
                if p.material[i] != m || !entry.shape.contains(&x[..D]) {
                    continue;
                }
                any = true;
                let s =
                    crate::boundary::geostatic_tensor(g, gs.surface, k0, p.rho0[i].to_f64(), &x);
                if let SoilModel::DruckerPrager(dp) = &soil.model {
                    let s3 = s.map(T::lit);
                    let f = crate::material::drucker_prager::yield_function(
                        &s3,
                        dp.cohesion,
                        dp.friction,
                        dp.beta,
                    )
                    .to_f64();
                    // a small tolerance relative to the stress (round-off at the surface)
                    if f > 1e-9 * s.norm() {
                        let dep = crate::boundary::depth(g, gs.surface, &x);
                        worst = Some(worst.map_or(dep, |w: f64| w.min(dep)));
                    }
                }
            }
            if !any {
                return Err(Error::invalid(
                    file,
                    key,
                    "(given)",
                    "holds no particle of the region's material",
                ));
            }
            if let Some(dep) = worst {
                return Err(Error::invalid(
                    file,
                    key,
                    format!("{{ surface = {}, k0 = {k0} }}", gs.surface),
                    format!(
                        "lies outside the Drucker–Prager yield surface of material {:?} from depth {dep:.4e} m down (K₀ too far from 1 for its c′ and φ′; choose k0 nearer 1)",
                        reg.material
                    ),
                ));
            }
            out.geostatic.push(entry);
        }
        Ok(out)
    }
}
