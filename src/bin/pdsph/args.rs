//! The command line of `pdsph`: its subcommands, their options and the closed choices
//! (`clap::ValueEnum`, so that `--help` lists the values).

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Peridynamics–SPH simulation of explosions in soil.
#[derive(Parser)]
#[command(
    name = "pdsph",
    version,
    about,
    long_about = "Peridynamics–SPH simulation of explosions in soil.\n\n\
        Without a subcommand, `pdsph` is `pdsph run`: it runs the built-in TNT-cube case \
        (cases/tnt_cube.toml, the paper's benchmark on its graded mesh: 29,791 particles to 60 µs) into ./out.\n\n\
        Log messages go to standard error at level info; -q shows warnings and errors only, \
        -v adds debug messages (-vv trace); RUST_LOG (e.g. RUST_LOG=pdsph=debug), when set, \
        takes precedence."
)]
pub struct Cli {
    /// Only warnings and errors on standard error.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// More log messages: -v debug, -vv trace.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run a case file (the default command).
    Run(RunArgs),
    /// Set up a case without running it: particle and bond counts, the estimated memory,
    /// the CFL time step, the frames and output size of a run, and the first problem found
    /// (exit status 1 when there is one).
    Check(CheckArgs),
    /// The scaling study: the TNT cube with the paper's three charges at each thread count;
    /// prints the Table 1 breakdown, Sp and Ep, writes DIR/scaling.csv and DIR/scaling.png.
    Bench(BenchArgs),
    /// The communication model of distributed runs: the RCB and ghost layers of a cube
    /// lattice of N particles at each rank count (the decomposition code itself), with the
    /// bytes of the per-step ghost exchange. Writes DIR/comm_model.csv.
    CommModel(CommModelArgs),
    /// Render PNGs (or a GIF) of a cross-section of a finished run coloured by a field (like
    /// the paper's Fig. 8), from the frames listed in OUT_DIR/series.pvd, into OUT_DIR/render/.
    Render(RenderArgs),
}

/// The loop schedule of `--schedule`.
#[derive(Clone, Copy, ValueEnum)]
pub enum ScheduleArg {
    /// Equal blocks per thread.
    Static,
    /// Work stealing (the default).
    Dynamic,
}

/// The SIMD levels of `--simd`.
#[derive(Clone, Copy, ValueEnum)]
pub enum SimdArg {
    /// Plain scalar code.
    Scalar,
    /// AVX2 + FMA (256-bit vectors).
    Avx2,
    /// AVX-512F (512-bit vectors).
    Avx512,
}

/// The studies of `pdsph bench`.
#[derive(Clone, Copy, ValueEnum)]
pub enum BenchWhat {
    /// The paper's TNT cube on its graded mesh (the built-in case) with its three charges
    /// (Table 1, Figs. 6–7).
    TntCube,
    /// The same study on the uniform 1 mm lattice (`cases/tnt_cube_uniform.toml`).
    TntCubeUniform,
    /// The SPH speed benchmark (`cases/gas_blast_3d.toml`): an ideal-gas blast on a 31³
    /// lattice, the set-up of LAMMPS's `sph/idealgas` deck; prints the SPH time per
    /// particle-step and per interaction, writes DIR/gas_blast.csv.
    GasBlast,
    /// The cost against the problem size: the uniform TNT cube on each lattice of `--nodes`
    /// (31³ = 29,791 particles to 170³ ≈ 4.9 M, the paper's size), the charge and dt scaled
    /// with Δx; prints the time per step and per particle-step, writes DIR/size.csv and
    /// DIR/size.png (time per step against particles).
    Size,
}

/// The fields `pdsph render` can colour by (vectors by their magnitude).
#[derive(Clone, Copy, ValueEnum)]
pub enum RenderField {
    /// |v| (m/s), as in the paper's Fig. 8.
    Speed,
    /// Pressure (Pa).
    Pressure,
    /// Density (kg/m³).
    Density,
    /// Specific internal energy (J/kg).
    Energy,
    /// Soil damage (broken fraction of each family).
    Damage,
    /// Sound speed (m/s).
    SoundSpeed,
    /// Smoothing length (m).
    SmoothingLength,
    /// |u|, the displacement magnitude (m).
    Displacement,
    /// Soil equivalent plastic strain.
    EqPlasticStrain,
    /// Soil volume ratio J = det F.
    J,
    /// Soil artificial-viscosity pressure (Pa).
    ViscousPressure,
    /// Material index.
    Material,
    /// Particle kind (0 gas, 1 soil).
    Kind,
}

impl RenderField {
    /// The VTK point-field name.
    pub fn vtk_name(self) -> &'static str {
        match self {
            RenderField::Speed => "speed",
            RenderField::Pressure => "pressure",
            RenderField::Density => "density",
            RenderField::Energy => "energy",
            RenderField::Damage => "damage",
            RenderField::SoundSpeed => "sound_speed",
            RenderField::SmoothingLength => "smoothing_length",
            RenderField::Displacement => "displacement",
            RenderField::EqPlasticStrain => "eq_plastic_strain",
            RenderField::J => "J",
            RenderField::ViscousPressure => "viscous_pressure",
            RenderField::Material => "material",
            RenderField::Kind => "kind",
        }
    }
}

#[derive(Args)]
pub struct RunArgs {
    /// The case file (TOML). Without it the built-in TNT-cube case runs.
    pub case: Option<PathBuf>,
    /// Output directory (frames/*.vtu, series.pvd, summary.csv, timings.csv, case.toml).
    /// One holding an earlier run's results is refused unless --overwrite.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Remove pdsph's own files of an earlier run from the output directory first (other
    /// files are left alone).
    #[arg(long)]
    pub overwrite: bool,
    /// Number of threads (default: all cores; at most 64 per core).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// Override a case key, e.g. --set time.end=1e-5 --set region.0.spacing=0.002.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Write one CSV row per particle of the final state.
    #[arg(long, value_name = "FILE")]
    pub final_csv: Option<PathBuf>,
    /// Loop schedule (results are identical).
    #[arg(long, value_enum)]
    pub schedule: Option<ScheduleArg>,
    /// Stop after this many steps.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Run every loop on the serial backend (the code of the --no-default-features build).
    #[arg(long)]
    pub serial: bool,
    /// Write OUT/checkpoint.ckpt every this many steps (and at Ctrl-C).
    #[arg(long, value_name = "STEPS")]
    pub checkpoint_every: Option<u64>,
    /// Continue a run from a checkpoint (give the same case and overrides; a change of the
    /// physics is refused, naming the first differing key).
    #[arg(long, value_name = "FILE")]
    pub restart: Option<PathBuf>,
    /// Accept a restart whose case changes the physics of the checkpoint (the changes are
    /// logged and recorded in OUT/restarts.txt).
    #[arg(long, requires = "restart")]
    pub restart_with_changes: bool,
    /// Cap the SIMD level of the bond and neighbour loops (default: avx2 where the CPU has
    /// it; only with the `simd` feature, otherwise always scalar).
    #[arg(long, value_enum)]
    pub simd: Option<SimdArg>,
    /// Add to the report what the solver's structures hold in memory (each structure, per
    /// particle and per directed bond) and the process's peak resident set.
    #[arg(long)]
    pub memory: bool,
}

impl Default for RunArgs {
    fn default() -> Self {
        RunArgs {
            case: None,
            out: PathBuf::from("out"),
            overwrite: false,
            threads: None,
            set: Vec::new(),
            final_csv: None,
            schedule: None,
            steps: None,
            serial: false,
            checkpoint_every: None,
            restart: None,
            restart_with_changes: false,
            simd: None,
            memory: false,
        }
    }
}

#[derive(Args)]
pub struct CheckArgs {
    /// The case file (TOML). Without it the built-in TNT-cube case.
    pub case: Option<PathBuf>,
    /// Override a case key, as for `pdsph run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(Args)]
pub struct BenchArgs {
    /// The study to run.
    #[arg(value_enum)]
    pub what: BenchWhat,
    /// Thread counts, e.g. 1,2,4.
    #[arg(long, value_delimiter = ',', default_value = "1,2", value_parser = parse_threads)]
    pub threads: Vec<usize>,
    /// Steps per run (default 100, the paper's; 10 for `size`).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Lattice nodes per axis of the `size` study's runs (each at least 11).
    #[arg(long, value_delimiter = ',', default_value = "31,47,67,101,135,170")]
    pub nodes: Vec<usize>,
    /// Where the study's CSV and PNG go.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Cap the SIMD level of the bond and neighbour loops (as for `pdsph run`).
    #[arg(long, value_enum)]
    pub simd: Option<SimdArg>,
}

#[derive(Args)]
pub struct CommModelArgs {
    /// Particle counts (default: the paper's largest run and 100 M).
    #[arg(long, value_delimiter = ',', default_value = "4891414,100000000")]
    pub particles: Vec<usize>,
    /// Rank counts.
    #[arg(long, value_delimiter = ',', default_value = "16,64,256,1024")]
    pub ranks: Vec<usize>,
    /// Ghost margin in units of the neighbour reach (the `[parallel] ghost_margin` key).
    #[arg(long, default_value_t = 0.5)]
    pub margin: f64,
    /// Where comm_model.csv goes.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct RenderArgs {
    /// The run's output directory (holding series.pvd).
    pub out_dir: PathBuf,
    /// Only the frames at these times (s), e.g. --times 5e-6,2e-5.
    #[arg(long, value_delimiter = ',')]
    pub times: Vec<f64>,
    /// The field to colour by.
    #[arg(long, value_enum, default_value = "speed")]
    pub field: RenderField,
    /// The section drawn (3D runs): the particles whose reference position lies within half
    /// a lattice spacing of the plane, e.g. z=0, x=0.01, y=-0.002.
    #[arg(long, default_value = "z=0", value_parser = parse_plane)]
    pub plane: (usize, f64),
    /// Also write OUT_DIR/render/FIELD.gif, an animation of the frames.
    #[arg(long)]
    pub gif: bool,
}

/// `--threads N`: at least 1 and at most 64 per available core.
pub fn parse_threads(s: &str) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a thread count"))?;
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    if n == 0 {
        return Err("0 threads: give at least 1".into());
    }
    if n > 64 * cores {
        return Err(format!(
            "{n} threads on {cores} core(s): at most 64 per core ({}) are allowed",
            64 * cores
        ));
    }
    Ok(n)
}

/// `--plane x=V`, `y=V` or `z=V`: the axis and the value.
pub fn parse_plane(s: &str) -> Result<(usize, f64), String> {
    let (axis, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected x=VALUE, y=VALUE or z=VALUE"))?;
    let axis = match axis.trim() {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        a => return Err(format!("{a:?}: the axis must be x, y or z")),
    };
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("{v:?} is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{v}: the plane must be at a finite position"));
    }
    Ok((axis, v))
}
