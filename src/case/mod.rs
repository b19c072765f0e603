//! The case stage: a TOML case file read with serde (every key documented in
//! `docs/cases.md`), checked, resolved into the typed values the solver takes, and turned into
//! particles.
//!
//! - this module: the spec, the structs and enums the file is read into (every choice is an
//!   enum with the file's spelling; unknown keys and values are errors naming the file, the
//!   key and the allowed values);
//! - [`choices`]: the enums of the keys that name a choice, and [`crate::dispatch_case!`];
//! - [`overrides`]: `--set key=value` and `[aliases]`, applied to the TOML tree before it is
//!   read, so that an override is checked exactly like a key in the file;
//! - [`validate`](mod@validate): the range checks of the regions and the run settings;
//! - [`model`]: each material resolved into its typed model (the soil's [`SoilModel`] with its
//!   peridynamic parameters, the gas's equation of state);
//! - [`generate`]: the particles of the regions, and [`crate::Simulation::from_case`];
//! - [`grading`], [`mesh`]: graded lattices and the FEM-mesh readers that regions fill from.
//!
//! [`SoilModel`]: crate::material::SoilModel

use crate::error::{Error, Result};
use crate::exec::Schedule;
use crate::geometry::Lattice;
use crate::neighbour::SearchMethod;
use serde::{Deserialize, Serialize};

pub mod boundary;
pub mod choices;
pub mod contact;
pub mod gauge;
pub mod generate;
pub mod grading;
pub mod jwl;
pub mod memory;
pub mod mesh;
pub mod model;
pub mod overrides;
pub mod symmetry;
pub mod validate;

pub use crate::coupling::Coupling;
pub use choices::{Layers, Model, Precision, RegionMode, ShapeKind};
pub use overrides::apply_override;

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
    #[serde(default)]
    pub precision: Precision,
    /// PD–SPH coupling: `"pair"` (default, docs/method.md §5.2) or `"paper"` (the literal scheme).
    #[serde(default)]
    pub coupling: Coupling,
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
    /// Gauges: points whose values are recorded in `gauges.csv` (none by default).
    #[serde(rename = "gauge", default, skip_serializing_if = "Vec::is_empty")]
    pub gauges: Vec<gauge::GaugeSpec>,
    /// `[gravity]`: a body force on every particle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity: Option<boundary::GravitySpec>,
    /// `[[boundary]]`: fixed, prescribed-velocity and absorbing boundaries.
    #[serde(rename = "boundary", default, skip_serializing_if = "Vec::is_empty")]
    pub boundaries: Vec<boundary::BoundarySpec>,
    /// `[contact]`: contact between soil particles that are not bonded (off by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<contact::ContactSpec>,
    /// Symmetry planes (`[[symmetry]]`, [`symmetry::SymmetrySpec`]): the model is the part on
    /// one side of each, its mirror images stand for the rest.
    #[serde(rename = "symmetry", default)]
    pub symmetry: Vec<symmetry::SymmetrySpec>,
    /// `[detonation]`: the programmed burn of the JWL explosives (none: all burnt at t = 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detonation: Option<jwl::DetonationSpec>,
    /// Short names for keys a case is meant to be swept over: `charge = "region.1.particles"`
    /// lets `--set charge=1331` stand for `--set region.1.particles=1331`.
    #[serde(default)]
    pub aliases: std::collections::BTreeMap<String, Alias>,
    /// The directory relative mesh paths (`region.file`) resolve against: the case file's
    /// directory when read by [`Case::load`], else `None` (the working directory).
    #[serde(skip)]
    pub base_dir: Option<std::path::PathBuf>,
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
    /// Steps between gauge samples (default [`gauge::DEFAULT_GAUGE_EVERY`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gauge_every: Option<u64>,
    /// How the frames' arrays are compressed (zlib by default).
    #[serde(default)]
    pub compression: crate::io::Compression,
}

impl Default for OutputControl {
    fn default() -> Self {
        Self {
            interval: 0.0,
            vtk: true,
            gauge_every: None,
            compression: crate::io::Compression::default(),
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
    /// α_u of the artificial conductivity between gas particles (0: none).
    #[serde(default)]
    pub conductivity: f64,
    /// Its signal speed: `"velocity"` (default) or `"pressure"`.
    #[serde(default)]
    pub conductivity_signal: crate::sph::ConductivitySignal,
    /// The viscosity switch: `"none"` (default, α and β constant) or `"morris_monaghan"`.
    #[serde(default)]
    pub viscosity_switch: crate::sph::SwitchKind,
    /// The switch's floor α_min (its ceiling is `alpha`).
    #[serde(default = "default_alpha_min")]
    pub alpha_min: f64,
    /// The switch's ℓ in the decay time τ = h/(ℓ c).
    #[serde(default = "default_switch_decay")]
    pub switch_decay: f64,
    /// The gas's initial density: `"given"` (default, the regions' densities) or
    /// `"shepard"` (their Shepard-normalised summation, smoothing the jumps).
    #[serde(default)]
    pub initial_density: crate::sph::InitialDensity,
    /// Every this many steps the gas density is replaced by its Shepard summation (0: never).
    #[serde(default)]
    pub shepard_steps: u64,
}

fn default_alpha_min() -> f64 {
    0.1
}
fn default_switch_decay() -> f64 {
    0.2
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
            conductivity: 0.0,
            conductivity_signal: Default::default(),
            viscosity_switch: Default::default(),
            alpha_min: default_alpha_min(),
            switch_decay: default_switch_decay(),
            initial_density: Default::default(),
            shepard_steps: 0,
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
    /// When the PD families keep a table of their distinct bond geometries: `"lattice"`
    /// (default) or `"compact"`. The results do not depend on it.
    #[serde(default)]
    pub bond_table: crate::bonds::BondTable,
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
            bond_table: crate::bonds::BondTable::default(),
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
    pub layers: Option<Layers>,
}

/// `[[material]]`: one flat table; `model` says which keys apply.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Name regions refer to.
    pub name: String,
    /// `"ideal_gas"` or `"jwl"` (SPH), `"elastic"` or `"drucker_prager"` (PD soil).
    pub model: Model,
    /// Reference density ρ⁰ (kg/m³).
    pub density: f64,
    /// Ideal gas: adiabatic index γ.
    #[serde(default)]
    pub gamma: Option<f64>,
    /// Ideal gas and JWL: specific internal energy e₀ (J/kg; for JWL the detonation energy
    /// per unit mass, E₀/ρ₀).
    #[serde(default)]
    pub energy: Option<f64>,
    /// JWL: a shipped parameter set (`"tnt"`) filling the JWL keys not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// JWL: A (Pa).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<f64>,
    /// JWL: B (Pa).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    /// JWL: R₁.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r1: Option<f64>,
    /// JWL: R₂.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r2: Option<f64>,
    /// JWL: ω.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// JWL: detonation velocity D (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detonation_velocity: Option<f64>,
    /// JWL: Chapman–Jouguet pressure P_CJ (Pa).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cj_pressure: Option<f64>,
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
    pub influence: Option<crate::pd::influence::Influence>,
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
    pub shape: ShapeKind,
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
    pub shared_nodes: Option<mesh::SharedNodes>,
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
    pub grading: Option<grading::GradingSpec>,
    /// `"fill"` (default): remove earlier particles inside the shape and fill it;
    /// `"modify"`: change the initial fields of the particles already inside.
    #[serde(default)]
    pub mode: Option<RegionMode>,
    /// Initial velocity.
    #[serde(default)]
    pub velocity: Option<Vec<f64>>,
    /// Initial rigid rotation rate ω (rad/s) about the z axis through `center` (default: the
    /// shape's centre), added to `velocity`: v = velocity + ω ẑ × (X − c). Dimension ≥ 2.
    #[serde(default)]
    pub angular_velocity: Option<f64>,
    /// Initial radial velocity v_r (m/s) from `center` (default: the shape's centre), added to
    /// `velocity`: v = velocity + v_r (X − c)/|X − c| (zero at c); negative converges, as in
    /// the cylindrical and spherical Noh problems.
    #[serde(default)]
    pub radial_velocity: Option<f64>,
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
    /// Soil: a geostatic initial stress `{ surface, k0 }` (needs `[gravity]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geostatic: Option<boundary::GeostaticSpec>,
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
            model: Model::DruckerPrager,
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
            model: Model::IdealGas,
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
            shape: ShapeKind::Box,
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
            shape: ShapeKind::Box,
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
            precision: Precision::F64,
            coupling: Coupling::Pair,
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
            gauges: Vec::new(),
            gravity: None,
            boundaries: Vec::new(),
            contact: None,
            symmetry: Vec::new(),
            detonation: None,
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
        let case: Case = match Case::deserialize(tree.clone()) {
            Ok(c) => c,
            Err(e) => return Err(de_error(file, &tree, e)),
        };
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
}

/// The error of a case tree that does not deserialize, naming the key: the entry of
/// `[[material]]` or `[[region]]` that fails is found and named (`region[1].mode`), and an
/// unknown choice is reported as `key = "value" must be "a", "b" or "c"`.
fn de_error(file: &str, tree: &toml::Value, e: toml::de::Error) -> Error {
    // toml ends a message with ` in `dotted.key`` where it knows the key
    let split = |m: &str| -> (String, Option<String>) {
        let m = one_line(m);
        match m.rfind(" in `") {
            Some(at) if m.ends_with('`') && at + 5 < m.len() => (
                m[..at].to_string(),
                Some(m[at + 5..m.len() - 1].to_string()),
            ),
            _ => (m, None),
        }
    };
    let (mut what, mut key) = split(&e.to_string());
    for table in ["material", "region", "boundary"] {
        let Some(toml::Value::Array(entries)) = tree.get(table) else {
            continue;
        };
        let failing = entries.iter().enumerate().find_map(|(i, v)| {
            let e = match table {
                "material" => MaterialSpec::deserialize(v.clone()).err(),
                "region" => RegionSpec::deserialize(v.clone()).err(),
                _ => boundary::BoundarySpec::deserialize(v.clone()).err(),
            };
            e.map(|e| (i, e))
        });
        if let Some((i, e)) = failing {
            let (w, k) = split(&e.to_string());
            let inner = k.or_else(|| {
                key.as_deref()
                    .and_then(|k| k.strip_prefix(&format!("{table}.")))
                    .map(str::to_string)
            });
            what = w;
            key = Some(match inner {
                Some(k) => format!("{table}[{i}].{k}"),
                None => format!("{table}[{i}]"),
            });
            break;
        }
    }
    if let (Some(key), Some(rest)) = (&key, what.strip_prefix("unknown variant `")) {
        if let Some((value, expected)) = rest.split_once("`, expected ") {
            let names: Vec<&str> = expected
                .trim_start_matches("one of ")
                .split(['`', ',', ' '])
                .filter(|w| !w.is_empty() && *w != "or")
                .collect();
            return Error::invalid(
                file,
                key.as_str(),
                format!("{value:?}"),
                format!("must be {}", one_of(&names)),
            );
        }
    }
    Error::Case {
        file: file.into(),
        message: match key {
            Some(key) => format!("{what} in `{key}`"),
            None => what,
        },
    }
}

/// `"a"`, `"a" or "b"`, `"a", "b" or "c"`.
pub(crate) fn one_of(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
    match quoted.split_last() {
        None => String::new(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

pub(crate) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests;
