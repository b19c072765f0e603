//! The range checks of a parsed case: every key against its allowed range, naming the file,
//! the key and the range. The materials are checked by resolving them ([`super::model`]).

use super::{Alias, Case, RegionMode, RegionSpec, ShapeKind, VERSION};
use crate::error::{Error, Result};
use crate::geometry::{Lattice, Shape};

impl Case {
    /// Checks every value against its allowed range.
    pub fn validate(&self, file: &str) -> Result<()> {
        let bad = |k: &str, v: &dyn std::fmt::Display, e: &str| Err(Error::invalid(file, k, v, e));
        if self.version != VERSION {
            return bad(
                "version",
                &self.version,
                "is not supported (this build reads version 1)",
            );
        }
        if !(1..=3).contains(&self.dimension) {
            return bad("dimension", &self.dimension, "must be 1, 2 or 3");
        }
        const TOP: [&str; 18] = [
            "detonation",
            "gravity",
            "contact",
            "boundary",
            "version",
            "name",
            "dimension",
            "precision",
            "coupling",
            "time",
            "output",
            "sph",
            "neighbour",
            "parallel",
            "material",
            "region",
            "gauge",
            "symmetry",
        ];
        for (short, full) in &self.aliases {
            let empty = match full {
                Alias::Key(k) => k.is_empty(),
                Alias::Choices(c) => c.is_empty() || c.values().any(|t| t.is_empty()),
            };
            if short.contains('.') || TOP.contains(&short.as_str()) || empty {
                return bad(
                    &format!("aliases.{short}"),
                    full,
                    "an alias is a plain name (no dots, not a top-level key) for a non-empty dotted key or for non-empty tables of choices",
                );
            }
        }
        if let Some(m) = self.parallel.ghost_margin {
            if !(0.0..=10.0).contains(&m) {
                return bad("parallel.ghost_margin", &m, "must be in 0 ..= 10");
            }
        }
        if let Some(r) = self.parallel.rebalance {
            if !(r >= 1.0 && r.is_finite()) {
                return bad("parallel.rebalance", &r, "must be ≥ 1");
            }
        }
        let t = &self.time;
        if !(t.dt > 0.0 && t.dt.is_finite()) {
            return bad("time.dt", &t.dt, "must be > 0");
        }
        if !(t.end >= 0.0 && t.end.is_finite()) {
            return bad("time.end", &t.end, "must be ≥ 0");
        }
        if !(t.cfl > 0.0 && t.cfl <= 1.0) {
            return bad("time.cfl", &t.cfl, "must be in (0, 1]");
        }
        if t.end / t.dt > 1e9 {
            return bad("time.dt", &t.dt, "gives more than 10⁹ steps to time.end");
        }
        if !(self.output.interval >= 0.0) {
            return bad("output.interval", &self.output.interval, "must be ≥ 0");
        }
        let s = &self.sph;
        if !(s.eta > 0.5 && s.eta <= 3.0) {
            return bad("sph.eta", &s.eta, "must be in (0.5, 3]");
        }
        for (k, v) in [
            ("sph.alpha", s.alpha),
            ("sph.beta", s.beta),
            ("sph.epsilon", s.epsilon),
            ("sph.guard", s.guard),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(k, &v, "must be ≥ 0");
            }
        }
        if s.shepard_steps > 1_000_000 {
            return bad(
                "sph.shepard_steps",
                &s.shepard_steps,
                "must be in [0, 1000000] (steps between density filters; 0: none)",
            );
        }
        if !(s.conductivity >= 0.0 && s.conductivity <= 4.0) {
            return bad("sph.conductivity", &s.conductivity, "must be in [0, 4]");
        }
        if s.viscosity_switch != crate::sph::SwitchKind::None {
            if !(s.alpha > 0.0) {
                return bad(
                    "sph.alpha",
                    &s.alpha,
                    "must be > 0 with a viscosity switch (it is the switch's α_max)",
                );
            }
            if !(s.alpha_min >= 0.0 && s.alpha_min <= s.alpha) {
                return bad(
                    "sph.alpha_min",
                    &s.alpha_min,
                    &format!("must be in [0, sph.alpha = {}]", s.alpha),
                );
            }
            if !(s.switch_decay > 0.0 && s.switch_decay <= 1.0) {
                return bad("sph.switch_decay", &s.switch_decay, "must be in (0, 1]");
            }
        }
        if !(self.neighbour.skin >= 0.0 && self.neighbour.skin <= 2.0) {
            return bad(
                "neighbour.skin",
                &self.neighbour.skin,
                "must be in [0, 2] (a fraction of h)",
            );
        }
        if self.materials.is_empty() {
            return Err(Error::Case {
                file: file.into(),
                message: "no [[material]] is given".into(),
            });
        }
        for (m, mat) in self.materials.iter().enumerate() {
            super::model::validate_material(file, m, mat, self.dimension)?;
        }
        if self.regions.is_empty() {
            return Err(Error::Case {
                file: file.into(),
                message: "no [[region]] is given".into(),
            });
        }
        let mut estimates = Vec::with_capacity(self.regions.len());
        for (r, reg) in self.regions.iter().enumerate() {
            estimates.push(self.validate_region(file, r, reg)?);
        }
        super::memory::check(self, file, &estimates, super::memory::available_bytes())?;
        self.validate_boundaries(file)?;
        self.validate_contact(file)?;
        self.validate_gauges(file)?;
        super::symmetry::validate(self, file)?;
        self.validate_detonation(file)?;
        Ok(())
    }

    /// The checks of region `r`; returns its estimated particle count (0 where it adds none
    /// or where the count is not known before generation: meshes, `mode = "modify"`).
    fn validate_region(&self, file: &str, r: usize, reg: &RegionSpec) -> Result<f64> {
        let mut estimate = 0.0;
        let key = |k: &str| format!("region[{r}].{k}");
        let bad =
            |k: &str, v: &dyn std::fmt::Display, e: &str| Err(Error::invalid(file, key(k), v, e));
        let d = self.dimension;
        let is_mesh = reg.shape == ShapeKind::Mesh;
        let names: Vec<_> = self.materials.iter().map(|m| m.name.as_str()).collect();
        let material_ok = |k: &str, name: &str| -> Result<()> {
            if names.contains(&name) {
                Ok(())
            } else {
                Err(Error::invalid(
                    file,
                    key(k),
                    format!("{name:?}"),
                    format!("is not a material of this case (one of {names:?})"),
                ))
            }
        };
        if let (true, Some(tags)) = (is_mesh, &reg.tags) {
            if !reg.material.is_empty() {
                return bad(
                    "material",
                    &format!("{:?}", reg.material),
                    "cannot be given together with tags (tags name the materials)",
                );
            }
            if tags.is_empty() {
                return bad("tags", &"{}", "must map at least one tag to a material");
            }
            for (t, m) in tags {
                material_ok(&format!("tags.{t}"), m)?;
            }
        } else if reg.material.is_empty() {
            return bad(
                "material",
                &"(missing)",
                if is_mesh {
                    "is required (or tags, for shape = \"mesh\")"
                } else {
                    "is required"
                },
            );
        } else {
            material_ok("material", &reg.material)?;
        }
        let mode = reg.mode.unwrap_or_default();
        let vec_ok = |k: &str, v: &Option<Vec<f64>>| -> Result<()> {
            if let Some(v) = v {
                if v.len() != d {
                    return Err(Error::invalid(
                        file,
                        key(k),
                        format!("{v:?}"),
                        format!("must have {d} components (dimension = {d})"),
                    ));
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(Error::invalid(
                        file,
                        key(k),
                        format!("{v:?}"),
                        "must be finite",
                    ));
                }
            }
            Ok(())
        };
        vec_ok("min", &reg.min)?;
        vec_ok("max", &reg.max)?;
        vec_ok("center", &reg.center)?;
        vec_ok("velocity", &reg.velocity)?;
        vec_ok("offset", &reg.offset)?;
        if let Some(w) = reg.radial_velocity {
            if !w.is_finite() {
                return bad("radial_velocity", &w, "must be finite");
            }
        }
        if let Some(w) = reg.angular_velocity {
            if !w.is_finite() {
                return bad("angular_velocity", &w, "must be finite");
            }
            if d < 2 {
                return bad(
                    "angular_velocity",
                    &w,
                    "needs dimension 2 or 3 (a rotation about z)",
                );
            }
        }
        if is_mesh {
            self.validate_mesh_region(file, r, reg)?;
        } else {
            for (k, given) in [
                ("file", reg.file.is_some()),
                ("tag", reg.tag.is_some()),
                ("tags", reg.tags.is_some()),
                ("tag_array", reg.tag_array.is_some()),
                ("shared_nodes", reg.shared_nodes.is_some()),
                ("scale", reg.scale.is_some()),
                ("offset", reg.offset.is_some()),
            ] {
                if given {
                    return bad(
                        k,
                        &"(given)",
                        &format!(
                            "applies to shape = \"mesh\" only (this region is \"{}\")",
                            reg.shape
                        ),
                    );
                }
            }
        }
        let shape = if is_mesh {
            None
        } else {
            Some(self.region_shape(file, r)?)
        };
        if let Some(g) = &reg.grading {
            let Some(Shape::Box { min, max }) = &shape else {
                return bad("grading", &"(given)", "applies to shape = \"box\" only");
            };
            if mode != RegionMode::Fill {
                return bad("grading", &"(given)", "applies to mode = \"fill\" only");
            }
            for (k, given) in [
                ("spacing", reg.spacing.is_some()),
                ("lattice", reg.lattice.is_some()),
                ("count", reg.count.is_some()),
                ("particles", reg.particles.is_some()),
            ] {
                if given {
                    return bad(k, &"(given)", "cannot be given together with grading");
                }
            }
            let outer = g.validate(min, max).map_err(|(k, v, e)| {
                Error::invalid(file, format!("region[{r}].grading.{k}"), v, e)
            })?;
            let est: f64 = g
                .axes(min, max, outer)
                .iter()
                .map(|a| a.len() as f64)
                .product();
            estimate = est;
            if est > 2e8 {
                return bad(
                    "grading",
                    &"(given)",
                    &format!("would generate {est:.3e} particles; the limit is 2·10⁸"),
                );
            }
        } else if let (Some(shape), RegionMode::Fill) = (shape, mode) {
            let Some(dx) = reg.spacing else {
                return bad("spacing", &"(missing)", "is required for mode = \"fill\"");
            };
            if !(dx > 0.0 && dx.is_finite()) {
                return bad("spacing", &dx, "must be > 0");
            }
            let est = shape.lattice_estimate(d, dx);
            estimate = est;
            if est > 2e8 {
                return bad(
                    "spacing",
                    &dx,
                    &format!(
                        "would generate about {est:.3e} particles (≈ {:.1} GB); the limit is 2·10⁸",
                        est * 600.0 / 1e9
                    ),
                );
            }
            let lat = reg.lattice.unwrap_or(Lattice::Nodes);
            // the exact emptiness check only where the bounding-box estimate is small (a
            // large estimate cannot be empty, and generating it here would be wasted work)
            let n = if est > 1e6 {
                est as usize
            } else {
                match d {
                    1 => shape.lattice::<f64, 1>(dx, lat).len(),
                    2 => shape.lattice::<f64, 2>(dx, lat).len(),
                    _ => shape.lattice::<f64, 3>(dx, lat).len(),
                }
            };
            if n == 0 {
                return bad(
                    "spacing",
                    &dx,
                    "leaves the region empty (no lattice point inside the shape)",
                );
            }
        }
        for (k, v) in [
            ("energy", reg.energy),
            ("pressure", reg.pressure),
            ("total_energy", reg.total_energy),
            ("density", reg.density),
        ] {
            if let Some(v) = v {
                if !(v >= 0.0 && v.is_finite()) {
                    return bad(k, &v, "must be ≥ 0");
                }
            }
        }
        if reg.density == Some(0.0) {
            return bad("density", &0.0, "must be > 0");
        }
        Ok(estimate)
    }

    /// The keys of a `shape = "mesh"` region (the mesh itself is read by
    /// `Simulation::from_case`).
    fn validate_mesh_region(&self, file: &str, r: usize, reg: &RegionSpec) -> Result<()> {
        let key = |k: &str| format!("region[{r}].{k}");
        let bad =
            |k: &str, v: &dyn std::fmt::Display, e: &str| Err(Error::invalid(file, key(k), v, e));
        if self.dimension < 2 {
            return bad(
                "shape",
                &"\"mesh\"",
                "needs dimension 2 (triangles, quadrilaterals) or 3 (tetrahedra, hexahedra)",
            );
        }
        match reg.file.as_deref() {
            None => return bad("file", &"(missing)", "is required for shape = \"mesh\""),
            Some("") => return bad("file", &"\"\"", "must name a mesh file"),
            Some(_) => {}
        }
        if let (Some(tag), Some(_)) = (&reg.tag, &reg.tags) {
            return bad("tag", tag, "cannot be given together with tags");
        }
        if let Some(mode @ RegionMode::Modify) = reg.mode {
            return bad(
                "mode",
                &format!("\"{mode}\""),
                "must be \"fill\" for shape = \"mesh\" (a mesh region adds its nodes)",
            );
        }
        for (k, given) in [
            ("min", reg.min.is_some()),
            ("max", reg.max.is_some()),
            ("count", reg.count.is_some()),
            ("particles", reg.particles.is_some()),
            ("radius", reg.radius.is_some()),
            ("length", reg.length.is_some()),
            ("axis", reg.axis.is_some()),
            ("spacing", reg.spacing.is_some()),
            ("lattice", reg.lattice.is_some()),
            ("grading", reg.grading.is_some()),
            ("total_energy", reg.total_energy.is_some()),
        ] {
            if given {
                return bad(
                    k,
                    &"(given)",
                    "does not apply to shape = \"mesh\" (positions, volumes and spacings come from the mesh)",
                );
            }
        }
        if let Some(s) = reg.scale {
            if !(s > 0.0 && s.is_finite()) {
                return bad("scale", &s, "must be > 0");
            }
        }
        Ok(())
    }

    /// The shape of region `r` (validated).
    pub fn region_shape(&self, file: &str, r: usize) -> Result<Shape> {
        let reg = &self.regions[r];
        let key = |k: &str| format!("region[{r}].{k}");
        let need_v = |k: &str, v: &Option<Vec<f64>>| -> Result<Vec<f64>> {
            v.clone().ok_or_else(|| {
                Error::invalid(
                    file,
                    key(k),
                    "(missing)",
                    format!("is required for shape = \"{}\"", reg.shape),
                )
            })
        };
        let need_f = |k: &str, v: Option<f64>| -> Result<f64> {
            let x = v.ok_or_else(|| {
                Error::invalid(
                    file,
                    key(k),
                    "(missing)",
                    format!("is required for shape = \"{}\"", reg.shape),
                )
            })?;
            if !(x > 0.0 && x.is_finite()) {
                return Err(Error::invalid(file, key(k), x, "must be > 0"));
            }
            Ok(x)
        };
        match reg.shape {
            ShapeKind::Box if reg.count.is_some() || reg.particles.is_some() => {
                if let (Some(_), Some(total)) = (reg.count, reg.particles) {
                    return Err(Error::invalid(
                        file,
                        key("particles"),
                        total,
                        "cannot be given together with count",
                    ));
                }
                let n = match reg.particles {
                    None => reg.count.unwrap_or(0),
                    Some(total) => {
                        let d = self.dimension as u32;
                        let n = (total as f64).powf(1.0 / d as f64).round() as usize;
                        if total == 0 || n.checked_pow(d) != Some(total) {
                            return Err(Error::invalid(
                                file,
                                key("particles"),
                                total,
                                format!(
                                    "must be a perfect {} (n^{d}: e.g. {}, {}, {})",
                                    if d == 2 { "square" } else { "cube" },
                                    7usize.pow(d),
                                    11usize.pow(d),
                                    15usize.pow(d)
                                ),
                            ));
                        }
                        n
                    }
                };
                if n == 0 || n > 100_000 {
                    return Err(Error::invalid(
                        file,
                        key("count"),
                        n,
                        "must be in [1, 100000]",
                    ));
                }
                if reg.min.is_some() || reg.max.is_some() {
                    return Err(Error::invalid(
                        file,
                        key("count"),
                        n,
                        "cannot be given together with min/max",
                    ));
                }
                let dx = reg.spacing.ok_or_else(|| {
                    Error::invalid(file, key("spacing"), "(missing)", "is required with count")
                })?;
                let c = reg
                    .center
                    .clone()
                    .unwrap_or_else(|| vec![0.0; self.dimension]);
                let half = 0.5 * (n as f64 - 1.0) * dx;
                Ok(Shape::Box {
                    min: c.iter().map(|x| x - half).collect(),
                    max: c.iter().map(|x| x + half).collect(),
                })
            }
            ShapeKind::Box => {
                let min = need_v("min", &reg.min)?;
                let max = need_v("max", &reg.max)?;
                for k in 0..min.len().min(max.len()) {
                    if !(max[k] >= min[k]) {
                        return Err(Error::invalid(
                            file,
                            key("max"),
                            format!("{max:?}"),
                            format!("must be ≥ min = {min:?} in every component"),
                        ));
                    }
                }
                Ok(Shape::Box { min, max })
            }
            ShapeKind::Sphere => Ok(Shape::Sphere {
                center: need_v("center", &reg.center)?,
                radius: need_f("radius", reg.radius)?,
            }),
            ShapeKind::Cylinder => {
                let axis = reg.axis.unwrap_or(self.dimension - 1);
                if axis >= self.dimension {
                    return Err(Error::invalid(
                        file,
                        key("axis"),
                        axis,
                        format!("must be < dimension = {}", self.dimension),
                    ));
                }
                Ok(Shape::Cylinder {
                    center: need_v("center", &reg.center)?,
                    radius: need_f("radius", reg.radius)?,
                    length: need_f("length", reg.length)?,
                    axis,
                })
            }
            ShapeKind::Mesh => Err(Error::invalid(
                file,
                key("shape"),
                "\"mesh\"",
                "has no lattice shape (its particles are the nodes of its mesh)",
            )),
        }
    }
}
