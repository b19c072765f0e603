//! Turning a [`Case`] into a [`Simulation`]: the material table (resolved by
//! [`super::model`]), particle generation from the regions in order, and the run settings.

use crate::case::{Case, MaterialSpec, RegionMode, RegionSpec, ShapeKind};
use crate::error::{Error, Result};
use crate::geometry::Lattice;
use crate::linalg::Vector;
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sim::{Material, Settings, Simulation};
use crate::sph::SphParams;

/// The kind, reference density and initial specific internal energy of the particles of
/// material `spec` made by region `reg` (the region's `density`, `energy`, `pressure` override
/// the material's).
fn initial_state(reg: &RegionSpec, spec: &MaterialSpec) -> (Kind, f64, f64) {
    let is_gas = spec.model.is_gas();
    let rho0 = reg.density.unwrap_or(spec.density);
    let gamma = spec.gamma.unwrap_or(1.4);
    let energy_of = |e: Option<f64>, pr: Option<f64>| -> Option<f64> {
        e.or(pr.map(|pr| pr / ((gamma - 1.0) * rho0)))
    };
    if let Some(e_jwl) = super::jwl::jwl_energy(spec) {
        // a JWL explosive starts at its detonation energy per unit mass (or the region's)
        (Kind::Gas, rho0, reg.energy.unwrap_or(e_jwl))
    } else if is_gas {
        let e0 = energy_of(reg.energy, reg.pressure)
            .or(energy_of(
                spec.energy,
                spec.pressure.map(|pr| pr * rho0 / spec.density),
            ))
            .unwrap_or(0.0);
        (Kind::Gas, rho0, e0)
    } else {
        (Kind::Soil, rho0, 0.0)
    }
}

/// v(X) = velocity + ω ẑ × (X − c) + v_r (X − c)/|X − c|: the region's velocity plus the
/// rigid rotation field of `angular_velocity` about the axis through `axis` (= c) and the
/// radial field of `radial_velocity` from c (zero at c).
fn velocity_field<T: Real, const D: usize>(
    reg: &RegionSpec,
    velocity: Vector<T, D>,
    axis: Vec<f64>,
) -> impl Fn(&Vector<T, D>) -> Vector<T, D> {
    let omega = reg.angular_velocity.unwrap_or(0.0);
    let radial = reg.radial_velocity.unwrap_or(0.0);
    move |x0: &Vector<T, D>| -> Vector<T, D> {
        let mut v = velocity;
        if radial != 0.0 {
            let d: Vec<f64> = (0..D).map(|k| x0[k].to_f64() - axis[k]).collect();
            let r = d.iter().map(|a| a * a).sum::<f64>().sqrt();
            if r > 0.0 {
                for k in 0..D {
                    v[k] += T::lit(radial * d[k] / r);
                }
            }
        }
        if omega != 0.0 && D >= 2 {
            let dx = x0[0].to_f64() - axis[0];
            let dy = x0[1].to_f64() - axis[1];
            v[0] += T::lit(-omega * dy);
            v[1] += T::lit(omega * dx);
        }
        v
    }
}

/// A `shape = "mesh"` region: reads the mesh and adds one particle per node of the selected
/// elements (no carving: earlier particles are kept; a later lattice region can carve these).
fn add_mesh_region<T: Real, const D: usize>(
    case: &Case,
    file: &str,
    r: usize,
    p: &mut Particles<T, D>,
) -> Result<()> {
    use crate::case::mesh::Mesh;
    use crate::case::TagRef;
    let reg = &case.regions[r];
    let key = |k: &str| format!("region[{r}].{k}");
    let rel = reg.file.as_deref().expect("validated");
    let path = case.mesh_path(rel);
    let mesh = Mesh::read(&path, reg.tag_array.as_deref()).map_err(|e| {
        Error::invalid(
            file,
            key("file"),
            format!("{rel:?}"),
            format!("cannot be used: {e}"),
        )
    })?;
    if mesh.dim != D {
        return Err(Error::invalid(
            file,
            key("file"),
            format!("{rel:?}"),
            format!("is a {}D mesh, but dimension = {D}", mesh.dim),
        ));
    }
    let present = mesh.tags();
    let names: Vec<&str> = mesh.physical_names.iter().map(|n| n.1.as_str()).collect();
    let resolve = |k: &str, t: &TagRef| -> Result<i64> {
        let tag = match t {
            TagRef::Id(i) => Some(*i),
            TagRef::Name(n) => n.trim().parse::<i64>().ok().or(mesh.tag_of_name(n)),
        };
        let Some(tag) = tag else {
            return Err(Error::invalid(
                file,
                key(k),
                t,
                format!(
                    "is neither a tag number nor a physical name of the mesh (names: {names:?})"
                ),
            ));
        };
        if !present.contains(&tag) {
            return Err(Error::invalid(
                file,
                key(k),
                t,
                format!("has no element in {rel:?} (its tags are {present:?})"),
            ));
        }
        Ok(tag)
    };
    let mat_index = |name: &str| {
        case.materials
            .iter()
            .position(|m| m.name == name)
            .expect("validated")
    };
    // tag → material index; `None` key: every element
    let mut map: Vec<(Option<i64>, usize)> = Vec::new();
    match &reg.tags {
        Some(tags) => {
            for (k, m) in tags {
                let tag = resolve(&format!("tags.{k}"), &TagRef::Name(k.clone()))?;
                if map.iter().any(|(t, _)| *t == Some(tag)) {
                    return Err(Error::invalid(
                        file,
                        key(&format!("tags.{k}")),
                        tag,
                        "names a tag given twice",
                    ));
                }
                map.push((Some(tag), mat_index(m)));
            }
        }
        None => {
            let tag = match &reg.tag {
                Some(t) => Some(resolve("tag", t)?),
                None => None,
            };
            map.push((tag, mat_index(&reg.material)));
        }
    }
    let material_of = |tag: i64| -> Option<usize> {
        map.iter()
            .find(|(t, _)| t.is_none_or(|t| t == tag))
            .map(|m| m.1)
    };
    let rule = reg.shared_nodes.unwrap_or_default();
    let nodes = mesh.particles(|t| material_of(t).is_some(), rule);
    let scale = reg.scale.unwrap_or(1.0);
    let offset = reg.offset.clone().unwrap_or_else(|| vec![0.0; D]);
    let place = |x: &[f64; 3]| Vector::<T, D>::from_fn(|k, _| T::lit(scale * x[k] + offset[k]));
    let axis: Vec<f64> = match &reg.center {
        Some(c) => c.clone(),
        None => (0..D)
            .map(|k| {
                let (lo, hi) = nodes.iter().fold((f64::MAX, f64::MIN), |(lo, hi), n| {
                    (lo.min(n.x[k]), hi.max(n.x[k]))
                });
                scale * 0.5 * (lo + hi) + offset[k]
            })
            .collect(),
    };
    let velocity = reg
        .velocity
        .as_ref()
        .map(|v| Vector::<T, D>::from_fn(|k, _| T::lit(v[k])))
        .unwrap_or_else(Vector::<T, D>::zeros);
    let velocity_at = velocity_field::<T, D>(reg, velocity, axis);
    let vscale = scale.powi(D as i32);
    for n in &nodes {
        let mi = material_of(n.tag).expect("selected");
        let (kind, rho0, e0) = initial_state(reg, &case.materials[mi]);
        let x0 = place(&n.x);
        p.push(
            kind,
            mi as u16,
            x0,
            T::lit(n.volume * vscale),
            T::lit(rho0),
            T::lit(n.spacing * scale),
            velocity_at(&x0),
            T::lit(e0),
        );
    }
    log::info!(
        "region[{r}]: {} particles from the {} nodes and {} elements of {}",
        nodes.len(),
        mesh.nodes.len(),
        mesh.elements.len(),
        path.display()
    );
    Ok(())
}

/// The Shepard start of the gas density (`sph.initial_density = "shepard"`, docs/method.md
/// §4.4a): every gas particle's ρ replaced by Σ m W / Σ (m/ρ) W over the given densities.
/// With symmetry planes the sums run over the mirror images too (so that a particle by a
/// plane sees the whole model's neighbours), and each image then takes its source's result.
fn shepard_start<T: Real, const D: usize>(
    case: &Case,
    p: &mut Particles<T, D>,
    mirror: Option<&crate::symmetry::Mirror>,
) {
    let s = &case.sph;
    if s.initial_density != crate::sph::InitialDensity::Shepard {
        return;
    }
    let rho = crate::sph::summation::shepard_density(p, T::lit(s.eta), case.neighbour.method);
    p.rho.copy_from_slice(&rho);
    if let Some(m) = mirror {
        for (k, &(source, _)) in m.images.iter().enumerate() {
            p.rho[m.n_real + k] = rho[source as usize];
        }
    }
}

/// What a simulation is built from: the particles (in storage order), the material table
/// and the settings ([`Simulation::case_parts`]).
pub type CaseParts<T, const D: usize> = (Particles<T, D>, Vec<Material<T>>, Settings<T>);

impl<T: Real, const D: usize> Simulation<T, D> {
    /// Builds the simulation of a validated case (`file` is used in messages).
    pub fn from_case(case: &Case, file: &str) -> Result<Self> {
        let mut sim = Self::from_parts(case, file, Self::case_parts(case, file)?)?;
        sim.check_initial_cfl()
            .map_err(|msg| Error::invalid(file, "time.dt", case.time.dt, &msg))?;
        Ok(sim)
    }

    /// The simulation of a case's parts ([`Simulation::case_parts`]): with `[[symmetry]]`
    /// planes, checked against the particles and their mirror images appended
    /// ([`crate::symmetry::Mirror::build`]).
    pub fn from_parts(case: &Case, file: &str, parts: CaseParts<T, D>) -> Result<Self> {
        let ((p, materials, settings), mirror) = Self::mirrored_parts(case, file, parts)?;
        match mirror {
            None => Simulation::new(p, materials, settings),
            Some(m) => Simulation::new_mirrored(p, materials, settings, m),
        }
    }

    /// A case's parts ([`Simulation::case_parts`]) with its `[[symmetry]]` planes checked
    /// against the particles and their mirror images appended
    /// ([`crate::symmetry::Mirror::build`]), and the Shepard start of the gas density
    /// ([`shepard_start`], over the images too); without planes, the parts with the Shepard
    /// start and `None`.
    pub fn mirrored_parts(
        case: &Case,
        file: &str,
        parts: CaseParts<T, D>,
    ) -> Result<(CaseParts<T, D>, Option<crate::symmetry::Mirror>)> {
        let (mut p, materials, settings) = parts;
        if case.symmetry.is_empty() {
            shepard_start(case, &mut p, None);
            return Ok(((p, materials, settings), None));
        }
        let planes = super::symmetry::planes_of(case, file, &p)?;
        let band = case.symmetry.iter().filter_map(|s| s.band).fold(
            crate::symmetry::image_band(&p, &materials, &settings),
            f64::max,
        );
        super::symmetry::check_widths(case, file, &planes, band)?;
        let mirror = crate::symmetry::Mirror::build(&mut p, &planes, band);
        shepard_start(case, &mut p, Some(&mirror));
        Ok(((p, materials, settings), Some(mirror)))
    }

    /// The particles (in storage order, with their given densities), material table and
    /// settings of a validated case: what [`Simulation::from_case`] builds its simulation from,
    /// through [`Simulation::mirrored_parts`].
    pub fn case_parts(case: &Case, file: &str) -> Result<CaseParts<T, D>> {
        assert_eq!(case.dimension, D, "dimension dispatch");
        let mut materials = Vec::new();
        for (m, spec) in case.materials.iter().enumerate() {
            materials.push(super::model::resolve_material::<T>(file, m, spec, D)?);
        }
        let mut p = Particles::<T, D>::default();
        for (r, reg) in case.regions.iter().enumerate() {
            if reg.shape == ShapeKind::Mesh {
                add_mesh_region(case, file, r, &mut p)?;
                continue;
            }
            let shape = case.region_shape(file, r)?;
            let mi = case
                .materials
                .iter()
                .position(|m| m.name == reg.material)
                .expect("validated");
            let spec = &case.materials[mi];
            if let (crate::case::Model::Jwl, Some(pr)) = (spec.model, reg.pressure) {
                return Err(Error::invalid(
                    file,
                    format!("region[{r}].pressure"),
                    pr,
                    "does not apply to a model = \"jwl\" material (give its energy instead)",
                ));
            }
            let is_gas = spec.model.is_gas();
            let kind = if is_gas { Kind::Gas } else { Kind::Soil };
            let velocity = reg
                .velocity
                .as_ref()
                .map(|v| Vector::<T, D>::from_fn(|k, _| T::lit(v[k])))
                .unwrap_or_else(Vector::<T, D>::zeros);
            // v = velocity + ω ẑ × (X − c) + v_r (X − c)/|X − c|: `angular_velocity`, `radial_velocity`
            let axis: Vec<f64> = match (&reg.center, &shape) {
                (Some(c), _) => c.clone(),
                (None, crate::geometry::Shape::Box { min, max }) => {
                    min.iter().zip(max).map(|(a, b)| 0.5 * (a + b)).collect()
                }
                (None, crate::geometry::Shape::Sphere { center, .. })
                | (None, crate::geometry::Shape::Cylinder { center, .. }) => center.clone(),
            };
            let velocity_at = velocity_field::<T, D>(reg, velocity, axis);
            let has_velocity = reg.velocity.is_some()
                || reg.angular_velocity.is_some()
                || reg.radial_velocity.is_some();
            let (_, rho0, e0) = initial_state(reg, spec);
            let gamma = spec.gamma.unwrap_or(1.4);
            let energy_of = |e: Option<f64>, pr: Option<f64>| -> Option<f64> {
                e.or(pr.map(|pr| pr / ((gamma - 1.0) * rho0)))
            };
            let inside: Vec<bool> = (0..p.len())
                .map(|i| {
                    let xi: Vec<f64> = (0..D).map(|k| p.x0[i][k].to_f64()).collect();
                    shape.contains(&xi)
                })
                .collect();
            if reg.mode == Some(RegionMode::Modify) {
                let mass_in: f64 = (0..p.len())
                    .filter(|&i| inside[i])
                    .map(|i| p.mass[i].to_f64())
                    .sum();
                if mass_in == 0.0 {
                    return Err(Error::invalid(
                        file,
                        format!("region[{r}].shape"),
                        format!("\"{}\"", reg.shape),
                        "contains no particle of the earlier regions (mode = \"modify\")",
                    ));
                }
                let old_material: Vec<u16> = p.material.clone();
                let changes_material = |i: usize| old_material[i] != mi as u16;
                for i in 0..p.len() {
                    if !inside[i] {
                        continue;
                    }
                    p.material[i] = mi as u16;
                    p.kind[i] = kind;
                    if has_velocity {
                        p.v[i] = velocity_at(&p.x0[i]);
                    }
                    if let Some(d) = reg.density {
                        p.rho0[i] = T::lit(d);
                        p.rho[i] = T::lit(d);
                        p.mass[i] = T::lit(d) * p.volume0[i];
                    } else if changes_material(i) {
                        // a particle turned into another material takes its density
                        p.rho0[i] = T::lit(rho0);
                        p.rho[i] = T::lit(rho0);
                        p.mass[i] = T::lit(rho0) * p.volume0[i];
                    }
                    if let Some(et) = reg.total_energy {
                        p.e[i] = T::lit(et / mass_in);
                    } else if let Some(e) = energy_of(reg.energy, reg.pressure) {
                        p.e[i] = T::lit(e);
                    } else if reg.density.is_some() || changes_material(i) {
                        p.e[i] = T::lit(e0);
                    }
                }
                continue;
            }
            // fill: carve out the earlier particles inside the shape, then add the lattice
            let keep: Vec<bool> = inside.iter().map(|&b| !b).collect();
            p.retain(&keep);
            if let (Some(g), crate::geometry::Shape::Box { min, max }) = (&reg.grading, &shape) {
                let outer = g.validate(min, max).expect("validated");
                for n in crate::case::grading::graded_nodes::<T, D>(&g.axes(min, max, outer)) {
                    p.push(
                        kind,
                        mi as u16,
                        n.x0,
                        n.volume,
                        T::lit(rho0),
                        n.spacing,
                        velocity_at(&n.x0),
                        T::lit(e0),
                    );
                }
                continue;
            }
            let dx = reg.spacing.expect("validated");
            let lattice = reg.lattice.unwrap_or(Lattice::Nodes);
            let vol = T::lit(dx.powi(D as i32));
            for x0 in shape.lattice::<T, D>(dx, lattice) {
                p.push(
                    kind,
                    mi as u16,
                    x0,
                    vol,
                    T::lit(rho0),
                    T::lit(dx),
                    velocity_at(&x0),
                    T::lit(e0),
                );
            }
        }
        if p.is_empty() {
            return Err(Error::Case {
                file: file.into(),
                message: "the regions generate no particle".into(),
            });
        }
        p.renumber();
        // ids are the generation order; the storage order follows a space-filling curve so
        // that family and neighbour rows touch nearby memory (before families and lists are
        // built)
        if case.neighbour.reorder == crate::particles::Reorder::Morton {
            let perm = p.morton_order();
            p.permute(&perm);
        }
        let s = &case.sph;
        let settings = Settings {
            dt: T::lit(case.time.dt),
            end: case.time.end,
            cfl: case.time.cfl,
            adapt_dt: case.time.adapt_dt,
            sph: SphParams {
                alpha: T::lit(s.alpha),
                beta: T::lit(s.beta),
                epsilon: T::lit(s.epsilon),
                corrected_gradient: s.corrected_gradient,
                guard: T::lit(s.guard),
                eta: T::lit(s.eta),
                conductivity: T::lit(s.conductivity),
                conductivity_signal: s.conductivity_signal,
                switch: match s.viscosity_switch {
                    crate::sph::SwitchKind::None => None,
                    crate::sph::SwitchKind::MorrisMonaghan => Some(crate::sph::ViscositySwitch {
                        alpha_min: T::lit(s.alpha_min),
                        alpha_max: T::lit(s.alpha),
                        decay: T::lit(s.switch_decay),
                    }),
                },
                shepard_steps: s.shepard_steps,
            },
            variable_h: s.variable_h,
            skin: case.neighbour.skin,
            search: case.neighbour.method,
            family_search: case.neighbour.families,
            bond_table: case.neighbour.bond_table,
            coupling: case.coupling,
            boundaries: case.resolve_boundaries(file, &p, &materials)?,
            burn: case.resolve_burn(file, &p, &materials)?,
            contact: case.resolve_contact(),
        };
        Ok((p, materials, settings))
    }
}
