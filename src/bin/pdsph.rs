//! The `pdsph` command-line program.

use clap::{Parser, Subcommand};
use pdsph::run::{run_file, Progress, RunOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// Peridynamics–SPH simulation of explosions in soil.
#[derive(Parser)]
#[command(name = "pdsph", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case file.
    Run {
        /// The case file (TOML). Without it the built-in TNT-cube case runs.
        case: Option<PathBuf>,
        /// Output directory (frames/*.vtu, series.pvd, summary.csv, timings.csv).
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Number of threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Override a case key, e.g. --set time.end=1e-5 --set region.0.spacing=0.002.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Write one CSV row per particle of the final state.
        #[arg(long, value_name = "FILE")]
        final_csv: Option<PathBuf>,
        /// Loop schedule: static or dynamic (results are identical).
        #[arg(long)]
        schedule: Option<String>,
        /// Stop after this many steps.
        #[arg(long)]
        steps: Option<u64>,
        /// Run every loop on the serial backend (the code of the --no-default-features build).
        #[arg(long)]
        serial: bool,
        /// Write OUT/checkpoint.ckpt every this many steps (and at Ctrl-C).
        #[arg(long, value_name = "STEPS")]
        checkpoint_every: Option<u64>,
        /// Continue a run from a checkpoint (give the same case and overrides).
        #[arg(long, value_name = "FILE")]
        restart: Option<PathBuf>,
        /// Cap the SIMD level of the bond and neighbour loops: scalar, avx2 or avx512
        /// (default: avx2 where the CPU has it; only with the `simd` feature, otherwise
        /// always scalar).
        #[arg(long, value_name = "LEVEL")]
        simd: Option<String>,
    },
    /// The scaling study: the TNT cube with the paper's three charges at each thread count;
    /// prints the Table 1 breakdown, Sp and Ep, writes DIR/scaling.csv and DIR/scaling.png.
    Bench {
        /// `tnt-cube` (the paper's graded mesh, the built-in case) or `tnt-cube-uniform`
        /// (the uniform 1 mm lattice).
        what: String,
        /// Thread counts, e.g. 1,2,4.
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        threads: Vec<usize>,
        /// Steps per run (the paper: 100).
        #[arg(long, default_value_t = 100)]
        steps: u64,
        /// Where scaling.csv and scaling.png go.
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
        /// Cap the SIMD level of the bond and neighbour loops: scalar, avx2 or avx512
        /// (default: avx2 where the CPU has it; only with the `simd` feature, otherwise
        /// always scalar).
        #[arg(long, value_name = "LEVEL")]
        simd: Option<String>,
    },
    /// The communication model of distributed runs: the RCB and ghost layers of a cube
    /// lattice of N particles at each rank count (the decomposition code itself), with the
    /// bytes of the per-step ghost exchange. Writes DIR/comm_model.csv.
    CommModel {
        /// Particle counts (default: the paper's largest run and 100 M).
        #[arg(long, value_delimiter = ',', default_value = "4891414,100000000")]
        particles: Vec<usize>,
        /// Rank counts.
        #[arg(long, value_delimiter = ',', default_value = "16,64,256,1024")]
        ranks: Vec<usize>,
        /// Ghost margin in units of the neighbour reach (the `[parallel] ghost_margin` key).
        #[arg(long, default_value_t = 0.5)]
        margin: f64,
        /// Where comm_model.csv goes.
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
    /// Render PNGs of the mid-plane cross-section coloured by |v| (like the paper's Fig. 8)
    /// from the frames of a finished run, into OUT_DIR/render/.
    Render {
        /// The run's output directory.
        out_dir: PathBuf,
        /// Only the frames at these times (s), e.g. --times 5e-6,2e-5.
        #[arg(long, value_delimiter = ',')]
        times: Vec<f64>,
    },
}

/// Applies `--simd LEVEL` (a cap on the SIMD level of the bond loops) and logs the level in
/// force; `false` (after an error message) for an unknown level.
fn set_simd(level: Option<&str>) -> bool {
    if let Some(s) = level {
        match pdsph::simd::SimdLevel::parse(s) {
            Some(l) => pdsph::simd::set_level(l),
            None => {
                eprintln!("error: --simd {s:?}: must be \"scalar\", \"avx2\" or \"avx512\"");
                return false;
            }
        }
        if !cfg!(feature = "simd") {
            log::warn!("--simd {s}: this build has no SIMD paths (feature `simd`); running scalar");
        }
    }
    log::debug!(
        "SIMD level: {} (CPU: {})",
        pdsph::simd::active().name(),
        pdsph::simd::detected().name()
    );
    true
}

/// The MPI world when this process was started by an MPI launcher (feature `mpi`): MPI is
/// initialised, and a panic on any rank aborts the whole job with the rank named.
#[cfg(feature = "mpi")]
fn mpi_world() -> Option<Box<dyn pdsph::dist::Comm>> {
    let launched = [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_RANK",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .any(|v| std::env::var_os(v).is_some());
    if !launched {
        return None;
    }
    let world = pdsph::dist::mpi::MpiComm::init()?;
    use pdsph::dist::Comm;
    let (rank, size) = (world.rank(), world.size());
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        eprintln!("pdsph: rank {rank} of {size} failed; aborting the job");
        default_hook(info);
        pdsph::dist::mpi::abort_world(101);
    }));
    // a test hook: PDSPH_FAIL_RANK=R makes rank R panic after start-up
    if std::env::var("PDSPH_FAIL_RANK")
        .ok()
        .and_then(|r| r.parse::<usize>().ok())
        == Some(rank)
    {
        panic!("PDSPH_FAIL_RANK={rank}: this rank fails on purpose");
    }
    Some(Box::new(world))
}

#[cfg(not(feature = "mpi"))]
fn mpi_world() -> Option<Box<dyn pdsph::dist::Comm>> {
    None
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info"))
        .format_timestamp(None)
        .init();
    let cli = Cli::parse();
    let cmd = cli.command.unwrap_or(Command::Run {
        case: None,
        out: PathBuf::from("out"),
        threads: None,
        set: Vec::new(),
        final_csv: None,
        schedule: None,
        steps: None,
        serial: false,
        checkpoint_every: None,
        restart: None,
        simd: None,
    });
    match cmd {
        Command::Bench {
            what,
            threads,
            steps,
            out,
            simd,
        } => {
            if !set_simd(simd.as_deref()) {
                return ExitCode::from(2);
            }
            let lattice = match what.as_str() {
                "tnt-cube" => pdsph::bench::TntLattice::Graded,
                "tnt-cube-uniform" => pdsph::bench::TntLattice::Uniform,
                _ => {
                    eprintln!("error: bench {what:?}: the known studies are \"tnt-cube\" (the paper's graded mesh) and \"tnt-cube-uniform\"");
                    return ExitCode::from(2);
                }
            };
            if threads.contains(&0) || threads.is_empty() {
                eprintln!("error: --threads: give thread counts of at least 1");
                return ExitCode::from(2);
            }
            let (case_name, _) = lattice.case();
            let r = pdsph::bench::tnt_cube_scaling_on(lattice, &threads, steps, |r| {
                println!(
                    "{case_name}, charge {} SPH particles, {} thread(s), {steps} steps:\n{}",
                    r.charge,
                    r.threads,
                    r.timings.table()
                );
            });
            let runs = match r {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::FAILURE;
                }
            };
            println!("charge  threads  total (s)  Sp     Ep");
            for ((c, t, sp, ep), r) in pdsph::bench::speedups(&runs).into_iter().zip(&runs) {
                println!(
                    "{c:>6}  {t:>7}  {:>9.3}  {sp:>5.2}  {ep:>5.2}",
                    r.timings.total()
                );
            }
            if let Err(e) = std::fs::create_dir_all(&out) {
                eprintln!("error: cannot create {}: {e}", out.display());
                return ExitCode::FAILURE;
            }
            let csv = pdsph::bench::scaling_csv(&runs);
            if let Err(e) =
                pdsph::io::write_atomic(&out.join("scaling.csv"), |w| w.write_all(csv.as_bytes()))
            {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            let sp = pdsph::bench::speedups(&runs);
            let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
            for c in [343usize, 1331, 3375] {
                series.push((
                    format!("Sp, {c} SPH"),
                    sp.iter()
                        .filter(|x| x.0 == c)
                        .map(|x| (x.1 as f64, x.2))
                        .collect(),
                ));
            }
            for c in [343usize, 1331, 3375] {
                series.push((
                    format!("Ep, {c} SPH"),
                    sp.iter()
                        .filter(|x| x.0 == c)
                        .map(|x| (x.1 as f64, x.3))
                        .collect(),
                ));
            }
            series.push((
                "ideal Sp".into(),
                threads.iter().map(|&t| (t as f64, t as f64)).collect(),
            ));
            let refs: Vec<(&str, Vec<(f64, f64)>)> = series
                .iter()
                .map(|(n, v)| (n.as_str(), v.clone()))
                .collect();
            if let Err(e) = pdsph::io::render_lines_png(
                &out.join("scaling.png"),
                &format!("TNT cube, {steps} steps: speed-up Sp and efficiency Ep"),
                "threads N",
                "Sp, Ep",
                &refs,
            ) {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            println!(
                "wrote {} and {}",
                out.join("scaling.csv").display(),
                out.join("scaling.png").display()
            );
            ExitCode::SUCCESS
        }
        Command::CommModel {
            particles,
            ranks,
            margin,
            out,
        } => {
            if ranks.contains(&0) || particles.contains(&0) || !(0.0..=10.0).contains(&margin) {
                eprintln!("error: --ranks and --particles must be ≥ 1 and --margin in 0 ..= 10");
                return ExitCode::from(2);
            }
            if let Err(e) = std::fs::create_dir_all(&out) {
                eprintln!("error: cannot create {}: {e}", out.display());
                return ExitCode::FAILURE;
            }
            println!("particles   ranks  owned/rank  ghosts/rank at the gas (mean, max)  ghosts/owned  MB/step (max rank)  peers  soil-only ghosts (mean, max)  thin-layer ghosts (mean, max)");
            let mut csv = String::from("particles,ranks,owned_per_rank,ghosts_mean,ghosts_max,bytes_per_step_max,peers,soil_ghosts_mean,soil_ghosts_max,thin_ghosts_mean,thin_ghosts_max\n");
            for &n in &particles {
                for &r in &ranks {
                    let m = pdsph::dist::model::comm_model(n, r, margin);
                    println!(
                        "{:>10} {:>6} {:>11.0} {:>16.0} {:>10} {:>20.2} {:>18.2} {:>6} {:>14.0} {:>10} {:>16.0} {:>10}",
                        m.particles,
                        m.ranks,
                        m.owned,
                        m.ghosts.0,
                        m.ghosts.1,
                        m.ghosts.0 / m.owned,
                        m.bytes_per_step as f64 / 1e6,
                        m.peers,
                        m.soil_ghosts.0,
                        m.soil_ghosts.1,
                        m.thin_ghosts.0,
                        m.thin_ghosts.1
                    );
                    csv.push_str(&format!(
                        "{},{},{},{},{},{},{},{},{},{},{}\n",
                        m.particles,
                        m.ranks,
                        m.owned,
                        m.ghosts.0,
                        m.ghosts.1,
                        m.bytes_per_step,
                        m.peers,
                        m.soil_ghosts.0,
                        m.soil_ghosts.1,
                        m.thin_ghosts.0,
                        m.thin_ghosts.1
                    ));
                }
            }
            let path = out.join("comm_model.csv");
            if let Err(e) = pdsph::io::write_atomic(&path, |w| w.write_all(csv.as_bytes())) {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            println!("wrote {}", path.display());
            ExitCode::SUCCESS
        }
        Command::Render { out_dir, times } => match pdsph::render::render_run(&out_dir, &times) {
            Ok(files) => {
                for f in &files {
                    println!("{}", f.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Run {
            case,
            out,
            threads,
            set,
            final_csv,
            schedule,
            steps,
            serial,
            checkpoint_every,
            restart,
            simd,
        } => {
            if !set_simd(simd.as_deref()) {
                return ExitCode::from(2);
            }
            pdsph::exec::set_serial(serial);
            if let Some(s) = schedule {
                match s.as_str() {
                    "static" => pdsph::exec::set_schedule(pdsph::exec::Schedule::Static),
                    "dynamic" => pdsph::exec::set_schedule(pdsph::exec::Schedule::Dynamic),
                    other => {
                        eprintln!("error: --schedule {other:?}: must be \"static\" or \"dynamic\"");
                        return ExitCode::from(2);
                    }
                }
            }
            if threads == Some(0) {
                eprintln!("error: --threads 0: must be at least 1");
                return ExitCode::from(2);
            }
            // Ctrl-C: finish the step, write a checkpoint, exit cleanly
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            {
                let stop = stop.clone();
                let _ = ctrlc::set_handler(move || {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed)
                });
            }
            let builtin = case.is_none();
            let case = case.unwrap_or_else(|| PathBuf::from(pdsph::DEFAULT_CASE));
            let opts = RunOptions {
                out: Some(out.clone()),
                final_csv,
                threads,
                max_steps: steps,
                checkpoint_every,
                restart,
                stop: Some(stop.clone()),
            };
            let bar = if std::io::stderr().is_terminal() {
                let b = indicatif::ProgressBar::new(1);
                b.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{bar:40} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}",
                    )
                    .unwrap(),
                );
                Some(b)
            } else {
                None
            };
            let start = std::time::Instant::now();
            let mut last_log = std::time::Instant::now();
            let mut progress = |p: Progress| {
                if let Some(b) = &bar {
                    b.set_length(p.total_steps);
                    b.set_position(p.step);
                    b.set_message(format!("t = {:.3e} s", p.time));
                } else if last_log.elapsed().as_secs_f64() > 5.0 {
                    last_log = std::time::Instant::now();
                    let rate = p.step as f64 / start.elapsed().as_secs_f64();
                    eprintln!(
                        "step {}/{}  t = {:.3e} s  {:.1} steps/s  ETA {:.0} s",
                        p.step,
                        p.total_steps,
                        p.time,
                        rate,
                        (p.total_steps.saturating_sub(p.step)) as f64 / rate.max(1e-9)
                    );
                }
            };
            // under an MPI launcher (feature `mpi`), the run is distributed over its ranks
            let world = mpi_world();
            let root = world.as_ref().is_none_or(|w| w.rank() == 0);
            let r = if builtin {
                // the TNT cube is built in, so the main command works from any directory
                pdsph::Case::from_str_with(
                    "tnt_cube.toml (built-in)",
                    pdsph::DEFAULT_CASE_TEXT,
                    &set,
                )
                .and_then(|c| match &world {
                    Some(w) => pdsph::dist::run_distributed(
                        &c,
                        "tnt_cube.toml (built-in)",
                        &opts,
                        w.as_ref(),
                        &mut progress,
                    ),
                    None => {
                        pdsph::run::run_case(&c, "tnt_cube.toml (built-in)", &opts, &mut progress)
                    }
                })
            } else {
                match &world {
                    Some(w) => pdsph::Case::load(&case, &set).and_then(|c| {
                        pdsph::dist::run_distributed(
                            &c,
                            &case.display().to_string(),
                            &opts,
                            w.as_ref(),
                            &mut progress,
                        )
                    }),
                    None => run_file(&case, &set, &opts, &mut progress),
                }
            };
            if !root {
                // rank 0 reports for the whole job
                return if r.is_ok() {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::FAILURE
                };
            }
            let ranks = world.as_ref().map_or(1, |w| w.size());
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            match r {
                Ok(rep) => {
                    if rep.interrupted {
                        println!(
                            "interrupted at step {} (t = {:.6e} s); continue with --restart {}",
                            rep.steps,
                            rep.last.time,
                            out.join("checkpoint.ckpt").display()
                        );
                    }
                    if ranks > 1 {
                        println!(
                            "{}: {} particles ({} gas, {} soil), {} steps on {} MPI ranks × {} thread(s)",
                            case.display(),
                            rep.particles.0,
                            rep.particles.1,
                            rep.particles.2,
                            rep.steps,
                            ranks,
                            rep.threads
                        );
                    } else {
                        println!(
                            "{}: {} particles ({} gas, {} soil), {} steps on {} thread(s)",
                            case.display(),
                            rep.particles.0,
                            rep.particles.1,
                            rep.particles.2,
                            rep.steps,
                            rep.threads
                        );
                    }
                    let e0 = rep.first.kinetic
                        + rep.first.internal
                        + rep.first.stored
                        + rep.first.dissipated;
                    let e1 = rep.last.kinetic
                        + rep.last.internal
                        + rep.last.stored
                        + rep.last.dissipated;
                    println!(
                        "energy: initial {:.6e} J, final {:.6e} J (kinetic {:.4e}, internal {:.4e}, stored {:.4e}, dissipated {:.4e}), balance {:+.3e}",
                        e0,
                        e1,
                        rep.last.kinetic,
                        rep.last.internal,
                        rep.last.stored,
                        rep.last.dissipated,
                        if e0 != 0.0 { e1 / e0 - 1.0 } else { 0.0 }
                    );
                    println!(
                        "momentum: [{:.3e}, {:.3e}, {:.3e}] kg m/s (Σ m|v| = {:.3e})",
                        rep.last.momentum[0],
                        rep.last.momentum[1],
                        rep.last.momentum[2],
                        rep.last.momentum_scale
                    );
                    let nb = rep.neighbours;
                    if nb.evaluations > 0 {
                        let ev = nb.evaluations as f64;
                        println!(
                            "SPH neighbours: {:.0} directed entries per step (largest row {}), {:.0} search members per step, {} evaluations",
                            nb.entries as f64 / ev,
                            nb.max_row,
                            nb.members as f64 / ev,
                            nb.evaluations
                        );
                    }
                    println!(
                        "timing (the paper's Table 1 categories):\n{}",
                        rep.timings.table()
                    );
                    println!(
                        "ParaView series: {} ({} frames); also summary.csv and timings.csv there",
                        out.join("series.pvd").display(),
                        rep.frames
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
