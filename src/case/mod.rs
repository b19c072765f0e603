//! Case files: TOML, read with serde, every key documented in `docs/cases.md`.
//!
//! Unknown keys are errors. `--set key=value` overrides (see [`apply_override`]) are applied
//! to the parsed TOML tree before it is turned into a [`Case`], so they are checked exactly
//! like keys in the file.

use crate::error::{Error, Result};
use crate::exec::Schedule;
use crate::geometry::{Lattice, Shape};
use crate::neighbour::SearchMethod;
use serde::{Deserialize, Serialize};

pub mod generate;
pub mod grading;
pub mod mesh;

/// The case-file format version this build reads.
pub const VERSION: u32 = 1;

/// A whole case.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Format version (must be 1).
    pub version: u32,
    /// Human-readable name.
    #[serde(default)]
    pub name: Option<String>,
    /// Spatial dimension: 1, 2 (plane strain for soil) or 3.
    pub dimension: usize,
    /// `"f64"` (default) or `"f32"`.
    #[serde(default = "default_precision")]
    pub precision: String,
    /// PD–SPH coupling: `"pair"` (default, docs/method.md §5.2) or `"paper"` (the literal scheme).
    #[serde(default = "default_coupling")]
    pub coupling: String,
    /// Time control.
    pub time: TimeControl,
    /// Output control.
    #[serde(default)]
    pub output: OutputControl,
    /// SPH discretisation.
    #[serde(default)]
    pub sph: SphControl,
    /// Neighbour search.
    #[serde(default)]
    pub neighbour: NeighbourControl,
    /// Parallel execution.
    #[serde(default)]
    pub parallel: ParallelControl,
    /// Materials, referred to by name from regions.
    #[serde(rename = "material", default)]
    pub materials: Vec<MaterialSpec>,
    /// Regions filled with particles, in order.
    #[serde(rename = "region", default)]
    pub regions: Vec<RegionSpec>,
    /// Short names for keys a case is meant to be swept over: `charge = "region.1.particles"`
    /// lets `--set charge=1331` stand for `--set region.1.particles=1331`.
    #[serde(default)]
    pub aliases: std::collections::BTreeMap<String, Alias>,
    /// The directory relative mesh paths (`region.file`) resolve against: the case file's
    /// directory when read by [`Case::load`], else `None` (the working directory).
    #[serde(skip)]
    pub base_dir: Option<std::path::PathBuf>,
}

fn default_precision() -> String {
    "f64".into()
}

fn default_coupling() -> String {
    "pair".into()
}

/// One entry of `[aliases]`: a short name for one key, or named choices each setting
/// several keys (`[aliases.charge.343]` with `"region.1.min" = [...]`, …), so that
/// `--set charge=343` sets them all.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(untagged)]
pub enum Alias {
    /// `name = "dotted.key"`: `--set name=v` is `--set dotted.key=v`.
    Key(String),
    /// `[aliases.name.CHOICE]` tables of `"dotted.key" = value`: `--set name=CHOICE` applies
    /// each of them.
    Choices(std::collections::BTreeMap<String, toml::Table>),
}

impl std::fmt::Display for Alias {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Alias::Key(k) => write!(f, "{k:?}"),
            Alias::Choices(c) => {
                let names: Vec<&str> = c.keys().map(|s| s.as_str()).collect();
                write!(f, "choices {}", names.join(", "))
            }
        }
    }
}

/// `[time]`.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TimeControl {
    /// Time step (s).
    pub dt: f64,
    /// End time (s).
    pub end: f64,
    /// CFL number C in dt ≤ C h / (c + |v|).
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Adapt dt to the CFL limit instead of stopping when it is exceeded.
    #[serde(default)]
    pub adapt_dt: bool,
}

fn default_cfl() -> f64 {
    0.3
}

/// `[output]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputControl {
    /// Time between frames (s); 0 writes only the first and the last frame.
    #[serde(default)]
    pub interval: f64,
    /// Write VTK frames and the `.pvd` series.
    #[serde(default = "yes")]
    pub vtk: bool,
}

impl Default for OutputControl {
    fn default() -> Self {
        Self {
            interval: 0.0,
            vtk: true,
        }
    }
}

fn yes() -> bool {
    true
}

/// `[sph]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SphControl {
    /// h = η (m/ρ)^{1/D}.
    #[serde(default = "default_eta")]
    pub eta: f64,
    /// Keep h = η (m/ρ)^{1/D} up to date (variable smoothing length).
    #[serde(default = "yes")]
    pub variable_h: bool,
    /// Monaghan viscosity α.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// Monaghan viscosity β.
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// ε of the viscosity.
    #[serde(default = "default_eps")]
    pub epsilon: f64,
    /// Corrected gradient (16)–(17).
    #[serde(default = "yes")]
    pub corrected_gradient: bool,
    /// σ_min(M) below which the plain gradient is used.
    #[serde(default = "default_guard")]
    pub guard: f64,
}

fn default_eta() -> f64 {
    1.3
}
fn default_alpha() -> f64 {
    1.0
}
fn default_beta() -> f64 {
    2.0
}
fn default_eps() -> f64 {
    0.01
}
fn default_guard() -> f64 {
    0.3
}

impl Default for SphControl {
    fn default() -> Self {
        Self {
            eta: default_eta(),
            variable_h: true,
            alpha: default_alpha(),
            beta: default_beta(),
            epsilon: default_eps(),
            corrected_gradient: true,
            guard: default_guard(),
        }
    }
}

/// `[neighbour]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NeighbourControl {
    /// `"grid"` (default) or `"rtree"`.
    #[serde(default = "default_method")]
    pub method: SearchMethod,
    /// Verlet skin as a fraction of each particle's initial h (0: rebuild every step).
    #[serde(default = "default_skin")]
    pub skin: f64,
    /// Storage order of the particles after set-up: `"morton"` (default, along a Morton
    /// curve of X, so that neighbours sit close in memory) or `"none"` (generation order).
    #[serde(default)]
    pub reorder: crate::particles::Reorder,
    /// Candidate search of the PD family build: `"auto"` (default: the cell grid, or the
    /// R-tree for a sparse cloud), `"grid"` or `"rtree"`. The families do not depend on it.
    #[serde(default)]
    pub families: crate::bonds::FamilySearch,
}

fn default_method() -> SearchMethod {
    SearchMethod::Grid
}

/// The default Verlet skin (fraction of h): the fastest of those measured on the TNT cube
/// (BENCHMARKS.md); the results do not depend on it.
fn default_skin() -> f64 {
    0.5
}

impl Default for NeighbourControl {
    fn default() -> Self {
        Self {
            method: SearchMethod::Grid,
            skin: default_skin(),
            reorder: crate::particles::Reorder::default(),
            families: crate::bonds::FamilySearch::default(),
        }
    }
}

/// `[parallel]`.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ParallelControl {
    /// `"static"` or `"dynamic"` (default).
    #[serde(default)]
    pub schedule: Option<Schedule>,
    /// Distributed runs: ghost width beyond the two interaction radii, in units of the
    /// neighbour reach R = 2h + skin (default 0.5; 0 ≤ margin ≤ 10). A larger margin keeps the
    /// same ghosts for more steps at the cost of more ghosts.
    #[serde(default)]
    pub ghost_margin: Option<f64>,
    /// Distributed runs: rebuild the RCB at a redistribution when the most loaded rank has
    /// more than this multiple of the mean work (default 1.2; ≥ 1).
    #[serde(default)]
    pub rebalance: Option<f64>,
    /// Distributed runs: `"thin"` ghost layers (one interaction radius, three exchanges
    /// inside each step) or `"deep"` ones (two radii, one exchange after the step).
    #[serde(default)]
    pub layers: Option<String>,
}

/// `[[material]]`: one flat table; `model` says which keys apply.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Name regions refer to.
    pub name: String,
    /// `"ideal_gas"` (SPH), `"elastic"` or `"drucker_prager"` (PD soil).
    pub model: String,
    /// Reference density ρ⁰ (kg/m³).
    pub density: f64,
    /// Ideal gas: adiabatic index γ.
    #[serde(default)]
    pub gamma: Option<f64>,
    /// Ideal gas: specific internal energy e₀ (J/kg).
    #[serde(default)]
    pub energy: Option<f64>,
    /// Ideal gas: initial pressure (Pa), alternative to `energy`.
    #[serde(default)]
    pub pressure: Option<f64>,
    /// Soil: Young's modulus E (Pa).
    #[serde(default)]
    pub youngs_modulus: Option<f64>,
    /// Soil: Poisson's ratio ν.
    #[serde(default)]
    pub poisson_ratio: Option<f64>,
    /// Soil: effective cohesion c′ (Pa).
    #[serde(default)]
    pub cohesion: Option<f64>,
    /// Soil: friction angle φ′ (degrees).
    #[serde(default)]
    pub friction_angle: Option<f64>,
    /// Soil: dilation angle ψ′ (degrees).
    #[serde(default)]
    pub dilation_angle: Option<f64>,
    /// Soil: β of Eq. (26), in [−1, 1].
    #[serde(default)]
    pub beta: Option<f64>,
    /// Soil: linear hardening modulus of c′ (Pa).
    #[serde(default)]
    pub hardening_cohesion: Option<f64>,
    /// Soil: linear hardening modulus of φ′ (rad per unit plastic multiplier).
    #[serde(default)]
    pub hardening_friction: Option<f64>,
    /// Soil: linear hardening modulus of ψ′.
    #[serde(default)]
    pub hardening_dilation: Option<f64>,
    /// Soil: compaction exponent n of K_t = K₀ J⁻ⁿ (0 switches compaction off).
    #[serde(default)]
    pub compaction_exponent: Option<f64>,
    /// Soil: J below which the compaction stiffening is frozen.
    #[serde(default)]
    pub compaction_j_min: Option<f64>,
    /// Soil: bond critical stretch s_c.
    #[serde(default)]
    pub critical_stretch: Option<f64>,
    /// Soil: energy release rate G_c (J/m²), alternative to `critical_stretch`.
    #[serde(default)]
    pub energy_release_rate: Option<f64>,
    /// Soil: horizon δ = m Δx, this is m.
    #[serde(default)]
    pub horizon_factor: Option<f64>,
    /// Soil: influence function `"constant"`, `"linear"` (1 − r/δ) or `"inverse"` (δ/r).
    #[serde(default)]
    pub influence: Option<String>,
    /// Soil: artificial-viscosity quadratic coefficient C_q.
    #[serde(default)]
    pub viscosity_quadratic: Option<f64>,
    /// Soil: artificial-viscosity linear coefficient C_l.
    #[serde(default)]
    pub viscosity_linear: Option<f64>,
    /// Soil: zero-energy-mode stabilisation coefficient (0: off).
    #[serde(default)]
    pub stabilisation: Option<f64>,
    /// Soil: initial Cauchy stress (Pa, tension positive), six components
    /// `[xx, yy, zz, xy, yz, xz]` (the `--final-csv` order).
    #[serde(default)]
    pub initial_stress: Option<Vec<f64>>,
}

/// `[[region]]`.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// Material name (required, except for a mesh region with `tags`).
    #[serde(default)]
    pub material: String,
    /// `"box"`, `"sphere"`, `"cylinder"` or `"mesh"`.
    pub shape: String,
    /// Mesh: the mesh file (`.msh` Gmsh 4.1 ASCII, `.vtu`, `.vtk`), relative to the case
    /// file's directory.
    #[serde(default)]
    pub file: Option<String>,
    /// Mesh, with `material`: only the elements of this tag (an integer, or a Gmsh physical
    /// name).
    #[serde(default)]
    pub tag: Option<TagRef>,
    /// Mesh, instead of `material`: element tag (an integer or a Gmsh physical name, as a
    /// TOML key) → material name. Elements of other tags are skipped.
    #[serde(default)]
    pub tags: Option<std::collections::BTreeMap<String, String>>,
    /// Mesh (VTK only): the cell-data array holding the element tags (default: the first of
    /// `material`, `gmsh:physical`, `CellEntityIds`; tag 0 when none is present).
    #[serde(default)]
    pub tag_array: Option<String>,
    /// Mesh: the tag of a node shared by elements of different tags: `"majority"` (default:
    /// the tag holding most of its volume, a tie to the lowest), `"lowest"` or `"highest"`.
    #[serde(default)]
    pub shared_nodes: Option<String>,
    /// Mesh: coordinates are multiplied by `scale` (e.g. 0.001 for a mesh in mm) …
    #[serde(default)]
    pub scale: Option<f64>,
    /// … and then shifted by `offset` (D components).
    #[serde(default)]
    pub offset: Option<Vec<f64>>,
    /// Box corner.
    #[serde(default)]
    pub min: Option<Vec<f64>>,
    /// Box corner.
    #[serde(default)]
    pub max: Option<Vec<f64>>,
    /// Sphere/cylinder centre (and box centre with `count`).
    #[serde(default)]
    pub center: Option<Vec<f64>>,
    /// Box only, instead of `min`/`max`: the number of lattice points per axis of a box
    /// centred at `center` (default the origin) on a node lattice of `spacing`, e.g. 7, 11 or
    /// 15 for the paper's TNT charges of 343, 1331 and 3375 particles.
    #[serde(default)]
    pub count: Option<usize>,
    /// Box only, instead of `count`: the total number of particles of the centred cube (or
    /// square), a perfect D-th power n^D, e.g. 343, 1331 or 3375.
    #[serde(default)]
    pub particles: Option<usize>,
    /// Sphere/cylinder radius.
    #[serde(default)]
    pub radius: Option<f64>,
    /// Cylinder length.
    #[serde(default)]
    pub length: Option<f64>,
    /// Cylinder axis (0, 1, 2).
    #[serde(default)]
    pub axis: Option<usize>,
    /// Lattice spacing Δx (m). Required for `mode = "fill"`.
    #[serde(default)]
    pub spacing: Option<f64>,
    /// `"nodes"` (default) or `"cells"`.
    #[serde(default)]
    pub lattice: Option<Lattice>,
    /// Box only, instead of `spacing`: a graded node lattice, fine in a core and coarser
    /// outside (`crate::case::grading`).
    #[serde(default)]
    pub grading: Option<crate::case::grading::GradingSpec>,
    /// `"fill"` (default): remove earlier particles inside the shape and fill it;
    /// `"modify"`: change the initial fields of the particles already inside.
    #[serde(default)]
    pub mode: Option<String>,
    /// Initial velocity.
    #[serde(default)]
    pub velocity: Option<Vec<f64>>,
    /// Initial rigid rotation rate ω (rad/s) about the z axis through `center` (default: the
    /// shape's centre), added to `velocity`: v = velocity + ω ẑ × (X − c). Dimension ≥ 2.
    #[serde(default)]
    pub angular_velocity: Option<f64>,
    /// Gas: initial specific internal energy (J/kg), overriding the material's.
    #[serde(default)]
    pub energy: Option<f64>,
    /// Gas: initial pressure (Pa), overriding the material's.
    #[serde(default)]
    pub pressure: Option<f64>,
    /// Gas (`modify` only): total internal energy (J) shared by mass among the particles
    /// inside.
    #[serde(default)]
    pub total_energy: Option<f64>,
    /// Gas: initial density overriding the material's (kg/m³).
    #[serde(default)]
    pub density: Option<f64>,
}

/// An element tag in a case: an integer, or a Gmsh physical name.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum TagRef {
    /// A tag number.
    Id(i64),
    /// A physical name.
    Name(String),
}

impl std::fmt::Display for TagRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TagRef::Id(i) => write!(f, "{i}"),
            TagRef::Name(n) => write!(f, "{n:?}"),
        }
    }
}

impl MaterialSpec {
    /// The reference sand of docs/method.md §9: ρ⁰ = 1900 kg/m³, E = 150 MPa, ν = 0.3, c′ = 5 kPa, φ′ = 30°,
    /// ψ′ = 5°, β = 0, H = 0, s_c = 0.02, Drucker–Prager with compaction.
    pub fn sand(name: &str) -> Self {
        MaterialSpec {
            name: name.into(),
            model: "drucker_prager".into(),
            density: 1900.0,
            youngs_modulus: Some(150e6),
            poisson_ratio: Some(0.3),
            cohesion: Some(5e3),
            friction_angle: Some(30.0),
            dilation_angle: Some(5.0),
            beta: Some(0.0),
            critical_stretch: Some(0.02),
            ..Default::default()
        }
    }

    /// TNT detonation products as an ideal gas: ρ⁰ = 1630 kg/m³, γ = 1.4, e₀ = 4.69 MJ/kg.
    pub fn tnt(name: &str) -> Self {
        MaterialSpec {
            name: name.into(),
            model: "ideal_gas".into(),
            density: 1630.0,
            gamma: Some(1.4),
            energy: Some(4.69e6),
            ..Default::default()
        }
    }
}

impl RegionSpec {
    /// An axis-aligned box [min, max] filled on a node lattice of spacing `dx`.
    pub fn boxed(material: &str, min: &[f64], max: &[f64], dx: f64) -> Self {
        RegionSpec {
            material: material.into(),
            shape: "box".into(),
            min: Some(min.to_vec()),
            max: Some(max.to_vec()),
            spacing: Some(dx),
            ..Default::default()
        }
    }

    /// A box of `count` node-lattice points per axis centred at `center`.
    pub fn centred_cube(material: &str, center: &[f64], count: usize, dx: f64) -> Self {
        RegionSpec {
            material: material.into(),
            shape: "box".into(),
            center: Some(center.to_vec()),
            count: Some(count),
            spacing: Some(dx),
            ..Default::default()
        }
    }
}

impl Case {
    /// A case in code (no file): version 1, f64, the given dimension and time control, the
    /// default SPH, neighbour and output settings; add materials and regions, then build a
    /// [`crate::Simulation`] with `Simulation::from_case`.
    pub fn new(dimension: usize, dt: f64, end: f64) -> Self {
        Case {
            version: VERSION,
            name: None,
            dimension,
            precision: default_precision(),
            coupling: default_coupling(),
            time: TimeControl {
                dt,
                end,
                cfl: default_cfl(),
                adapt_dt: false,
            },
            output: OutputControl::default(),
            sph: SphControl::default(),
            neighbour: NeighbourControl::default(),
            parallel: ParallelControl::default(),
            materials: Vec::new(),
            regions: Vec::new(),
            aliases: Default::default(),
            base_dir: None,
        }
    }

    /// Parses a case from TOML text, applying `--set` overrides first. `file` is used in
    /// messages.
    pub fn from_str_with(file: &str, text: &str, overrides: &[String]) -> Result<Case> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| Error::Case {
            file: file.into(),
            message: one_line(&e.to_string()),
        })?;
        let mut tree = toml::Value::Table(table);
        for o in overrides {
            apply_override(&mut tree, o).map_err(|m| Error::Case {
                file: file.into(),
                message: m,
            })?;
        }
        let case: Case = tree.try_into().map_err(|e: toml::de::Error| Error::Case {
            file: file.into(),
            message: one_line(&e.to_string()),
        })?;
        case.validate(file)?;
        Ok(case)
    }

    /// Reads and parses a case file.
    pub fn load(path: &std::path::Path, overrides: &[String]) -> Result<Case> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| Error::Case {
            file: file.clone(),
            message: format!("cannot read the case file: {e}"),
        })?;
        let mut case = Self::from_str_with(&file, &text, overrides)?;
        case.base_dir = Some(path.parent().map(|p| p.to_path_buf()).unwrap_or_default());
        Ok(case)
    }

    /// The path of a region's mesh file: `file` resolved against [`Case::base_dir`].
    pub fn mesh_path(&self, file: &str) -> std::path::PathBuf {
        match &self.base_dir {
            Some(b) => b.join(file),
            None => std::path::PathBuf::from(file),
        }
    }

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
        const TOP: [&str; 12] = [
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
        if self.precision != "f64" && self.precision != "f32" {
            return bad(
                "precision",
                &format!("{:?}", self.precision),
                "must be \"f32\" or \"f64\"",
            );
        }
        if self.coupling != "pair" && self.coupling != "paper" {
            return bad(
                "coupling",
                &format!("{:?}", self.coupling),
                "must be \"pair\" or \"paper\"",
            );
        }
        if let Some(m) = self.parallel.ghost_margin {
            if !(0.0..=10.0).contains(&m) {
                return bad("parallel.ghost_margin", &m, "must be in 0 ..= 10");
            }
        }
        if let Some(l) = &self.parallel.layers {
            if l != "thin" && l != "deep" {
                return bad(
                    "parallel.layers",
                    &format!("{l:?}"),
                    "must be \"thin\" or \"deep\"",
                );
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
            crate::case::generate::validate_material(file, m, mat)?;
        }
        if self.regions.is_empty() {
            return Err(Error::Case {
                file: file.into(),
                message: "no [[region]] is given".into(),
            });
        }
        for (r, reg) in self.regions.iter().enumerate() {
            self.validate_region(file, r, reg)?;
        }
        Ok(())
    }

    fn validate_region(&self, file: &str, r: usize, reg: &RegionSpec) -> Result<()> {
        let key = |k: &str| format!("region[{r}].{k}");
        let bad =
            |k: &str, v: &dyn std::fmt::Display, e: &str| Err(Error::invalid(file, key(k), v, e));
        let d = self.dimension;
        let is_mesh = reg.shape == "mesh";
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
        let mode = reg.mode.as_deref().unwrap_or("fill");
        if mode != "fill" && mode != "modify" {
            return bad(
                "mode",
                &format!("{mode:?}"),
                "must be \"fill\" or \"modify\"",
            );
        }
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
                            "applies to shape = \"mesh\" only (this region is {:?})",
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
            if mode != "fill" {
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
            if est > 2e8 {
                return bad(
                    "grading",
                    &"(given)",
                    &format!("would generate {est:.3e} particles; the limit is 2·10⁸"),
                );
            }
        } else if let (Some(shape), "fill") = (shape, mode) {
            let Some(dx) = reg.spacing else {
                return bad("spacing", &"(missing)", "is required for mode = \"fill\"");
            };
            if !(dx > 0.0 && dx.is_finite()) {
                return bad("spacing", &dx, "must be > 0");
            }
            let est = shape.lattice_estimate(d, dx);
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
        Ok(())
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
        if reg.mode.as_deref().unwrap_or("fill") != "fill" {
            return bad(
                "mode",
                &format!("{:?}", reg.mode.as_deref().unwrap_or("")),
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
        if let Some(s) = &reg.shared_nodes {
            if crate::case::mesh::SharedNodes::parse(s).is_none() {
                return bad(
                    "shared_nodes",
                    &format!("{s:?}"),
                    "must be \"majority\", \"lowest\" or \"highest\"",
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
                    format!("is required for shape = {:?}", reg.shape),
                )
            })
        };
        let need_f = |k: &str, v: Option<f64>| -> Result<f64> {
            let x = v.ok_or_else(|| {
                Error::invalid(
                    file,
                    key(k),
                    "(missing)",
                    format!("is required for shape = {:?}", reg.shape),
                )
            })?;
            if !(x > 0.0 && x.is_finite()) {
                return Err(Error::invalid(file, key(k), x, "must be > 0"));
            }
            Ok(x)
        };
        match reg.shape.as_str() {
            "box" if reg.count.is_some() || reg.particles.is_some() => {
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
            "box" => {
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
            "sphere" => Ok(Shape::Sphere {
                center: need_v("center", &reg.center)?,
                radius: need_f("radius", reg.radius)?,
            }),
            "cylinder" => {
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
            other => Err(Error::invalid(
                file,
                key("shape"),
                format!("{other:?}"),
                "must be \"box\", \"sphere\", \"cylinder\" or \"mesh\"",
            )),
        }
    }
}

/// Applies one `key=value` override to a parsed case. Keys are dotted paths; a number
/// indexes an array of tables (`region.0.spacing=0.002`, `time.end=1e-5`). The value is read
/// as a TOML value (`1e-5`, `true`, `[0.0, 1.0]`, `"rtree"`), or as a bare string.
pub fn apply_override(tree: &mut toml::Value, set: &str) -> std::result::Result<(), String> {
    let (key, value) = set
        .split_once('=')
        .ok_or_else(|| format!("--set {set:?}: expected key=value"))?;
    let key = key.trim();
    let value = value.trim();
    let parsed: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(value.to_string()),
    };
    // a short name declared in the case's [aliases] table stands for its full key, or for
    // the keys of one of its choices
    let aliased = match tree.get("aliases").and_then(|a| a.get(key)) {
        Some(toml::Value::String(full)) if tree.get(key).is_none() => Some(full.clone()),
        Some(toml::Value::Table(choices)) if tree.get(key).is_none() => {
            let choice = match &parsed {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let Some(toml::Value::Table(sets)) = choices.get(&choice) else {
                let names: Vec<&str> = choices.keys().map(|s| s.as_str()).collect();
                return Err(format!(
                    "--set {key}={value}: {value:?} is not one of this case's choices for {key}: {}",
                    names.join(", ")
                ));
            };
            let sets: Vec<String> = sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
            for s in sets {
                apply_override(tree, &s).map_err(|e| format!("--set {key}={value}: {e}"))?;
            }
            return Ok(());
        }
        _ => None,
    };
    let key = aliased.as_deref().unwrap_or(key);
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("--set {set:?}: empty key segment"));
    }
    let mut cur: &mut toml::Value = tree;
    for (n, part) in parts.iter().enumerate() {
        let last = n + 1 == parts.len();
        match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), parsed);
                    return Ok(());
                }
                cur = t
                    .entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            }
            toml::Value::Array(a) => {
                let i: usize = part.parse().map_err(|_| {
                    format!("--set {key}: {part:?} must be an index into the array")
                })?;
                let len = a.len();
                let slot = a.get_mut(i).ok_or_else(|| {
                    format!("--set {key}: index {i} is out of range (the array has {len} entries)")
                })?;
                if last {
                    *slot = parsed;
                    return Ok(());
                }
                cur = slot;
            }
            _ => return Err(format!("--set {key}: {part:?} is not inside a table")),
        }
    }
    Ok(())
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
