//! The `pdsph` command-line program: one function per subcommand; the library does the work.

mod args;

use args::*;
use clap::Parser;
use pdsph::run::{Progress, RunOptions};
use std::io::IsTerminal;
use std::process::ExitCode;

/// The log level of -q / -v (RUST_LOG, when set, takes precedence).
fn init_log(quiet: bool, verbose: u8) {
    let level = match (quiet, verbose) {
        (true, _) => "warn",
        (false, 0) => "info",
        (false, 1) => "debug",
        _ => "trace",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level))
        .format_timestamp(None)
        .init();
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_log(cli.quiet, cli.verbose);
    match cli.command.unwrap_or(Command::Run(RunArgs::default())) {
        Command::Run(a) => cmd_run(a, cli.quiet),
        Command::Check(a) => cmd_check(a),
        Command::Bench(a) => cmd_bench(a),
        Command::CommModel(a) => cmd_comm_model(a),
        Command::Render(a) => cmd_render(a),
    }
}

/// The cap on the SIMD level of the kernels that `--simd LEVEL` asks for (None: the
/// default); logs the level the run will use.
fn simd_cap(level: Option<SimdArg>) -> Option<pdsph::simd::SimdLevel> {
    let cap = level.map(|l| match l {
        SimdArg::Scalar => pdsph::simd::SimdLevel::Scalar,
        SimdArg::Avx2 => pdsph::simd::SimdLevel::Avx2,
        SimdArg::Avx512 => pdsph::simd::SimdLevel::Avx512,
    });
    if let Some(c) = cap {
        if !cfg!(feature = "simd") {
            log::warn!(
                "--simd {}: this build has no SIMD paths (feature `simd`); running scalar",
                c.name()
            );
        }
    }
    let used = if cfg!(feature = "simd") {
        pdsph::simd::detected().min(cap.unwrap_or(pdsph::simd::DEFAULT_CAP))
    } else {
        pdsph::simd::SimdLevel::Scalar
    };
    log::debug!(
        "SIMD level: {} (CPU: {})",
        used.name(),
        pdsph::simd::detected().name()
    );
    cap
}

/// The case of `pdsph run`/`check` (the built-in TNT cube without a file) and its name in
/// messages.
fn load_case(
    case: Option<&std::path::Path>,
    set: &[String],
) -> pdsph::Result<(pdsph::Case, String)> {
    match case {
        // the TNT cube is built in, so the main command works from any directory
        None => {
            let name = "tnt_cube.toml (built-in)";
            pdsph::Case::from_str_with(name, pdsph::DEFAULT_CASE_TEXT, set)
                .map(|c| (c, name.to_string()))
        }
        Some(p) => pdsph::Case::load(p, set).map(|c| (c, p.display().to_string())),
    }
}

/// Bytes in a short human form (kB, MB, GB).
fn human_bytes(b: u64) -> String {
    let b = b as f64;
    match b {
        x if x >= 1e9 => format!("{:.2} GB", x / 1e9),
        x if x >= 1e6 => format!("{:.1} MB", x / 1e6),
        x if x >= 1e3 => format!("{:.1} kB", x / 1e3),
        x => format!("{x:.0} B"),
    }
}

fn cmd_check(a: CheckArgs) -> ExitCode {
    let (case, name) = match load_case(a.case.as_deref(), &a.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let r = match pdsph::check::check_case(&case, &name) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    println!("{name}: {}D, {}", case.dimension, case.precision);
    println!(
        "particles: {} ({} gas, {} soil)",
        r.particles.0, r.particles.1, r.particles.2
    );
    println!("bonds: {}", r.bonds);
    println!(
        "memory: about {} after set-up, plus about {} for the SPH neighbour list",
        human_bytes(r.memory_bytes),
        human_bytes(r.neighbour_bytes)
    );
    println!(
        "time step: dt = {:e} s, CFL limit {:.3e} s (time.cfl = {}); {} steps to time.end = {:e} s",
        r.dt, r.cfl_dt, case.time.cfl, r.steps, case.time.end
    );
    if r.frame_bytes > 0 {
        println!(
            "output: {} frames of about {} each before compression (about {} in all)",
            r.frames,
            human_bytes(r.frame_bytes),
            human_bytes(r.frame_bytes * r.frames)
        );
    } else {
        println!(
            "output: {} summary rows (output.vtk = false: no frames)",
            r.frames
        );
    }
    match r.problem {
        Some(p) => {
            println!("problem: {p}");
            ExitCode::FAILURE
        }
        None => {
            println!("no problem found");
            ExitCode::SUCCESS
        }
    }
}

fn cmd_render(a: RenderArgs) -> ExitCode {
    let opts = pdsph::render::RenderOptions {
        times: a.times,
        field: a.field.vtk_name().to_string(),
        plane: a.plane,
        gif: a.gif,
    };
    match pdsph::render::render_series(&a.out_dir, &opts) {
        Ok(files) => {
            for f in &files {
                println!("{}", f.file.display());
                for t in &f.titles {
                    log::debug!("{}: {t}", f.file.display());
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `pdsph bench gas-blast`: the SPH speed benchmark at each thread count.
fn bench_gas_blast(
    threads: &[usize],
    steps: u64,
    out: &std::path::Path,
    simd: Option<pdsph::simd::SimdLevel>,
) -> ExitCode {
    let r = pdsph::bench::gas_blast(threads, steps, simd, |r| {
        println!(
            "gas_blast_3d.toml (built-in), {} particles, {} thread(s), {} steps:\n{}",
            r.particles,
            r.threads,
            r.steps,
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
    println!("threads  SPH link + rates (s)  µs per particle-step  ns per interaction  Sp     Ep");
    for (r, (sp, ep)) in runs.iter().zip(pdsph::bench::gas_blast_speedups(&runs)) {
        println!(
            "{:>7}  {:>20.3}  {:>20.3}  {:>18.2}  {sp:>5.2}  {ep:>5.2}",
            r.threads,
            r.sph_time(),
            r.per_particle_step_us(),
            r.per_interaction_ns(),
        );
    }
    let csv = pdsph::bench::gas_blast_csv(&runs);
    if let Err(code) = write_bench_file(out, "gas_blast.csv", &csv) {
        return code;
    }
    println!("wrote {}", out.join("gas_blast.csv").display());
    ExitCode::SUCCESS
}

/// `pdsph bench size`: the time per step against the problem size.
fn bench_size(
    nodes: &[usize],
    threads: &[usize],
    steps: u64,
    out: &std::path::Path,
    simd: Option<pdsph::simd::SimdLevel>,
) -> ExitCode {
    if nodes.is_empty() || nodes.iter().any(|&n| n < 11) {
        eprintln!("error: --nodes: give lattice sizes of at least 11 nodes per axis");
        return ExitCode::from(2);
    }
    let r = pdsph::bench::size_study(nodes, threads, steps, simd, |r| {
        println!(
            "tnt_cube_uniform.toml (built-in) on {n}³ nodes: {} particles ({} gas), {} directed bonds, {} thread(s), {} steps:\n{}",
            r.particles,
            r.gas,
            r.bonds,
            r.threads,
            r.steps,
            r.timings.table(),
            n = r.nodes,
        );
        if let Some(kb) = peak_rss_kb() {
            println!("peak resident set so far: {:.2} GB", kb * 1024.0 / 1e9);
        }
    });
    let runs = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    println!("nodes  particles  threads  per step (s)  µs per particle-step  PD ns per bond-step");
    for r in &runs {
        println!(
            "{:>5}  {:>9}  {:>7}  {:>12.4}  {:>20.3}  {:>19.2}",
            r.nodes,
            r.particles,
            r.threads,
            r.per_step(),
            r.per_particle_step_us(),
            r.per_bond_step_ns()
        );
    }
    if let Err(code) = write_bench_file(out, "size.csv", &pdsph::bench::size_csv(&runs)) {
        return code;
    }
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for &t in threads {
        series.push((
            format!("{t} thread(s)"),
            runs.iter()
                .filter(|r| r.threads == t)
                .map(|r| (r.particles as f64 / 1e6, r.per_step()))
                .collect(),
        ));
    }
    // c N: the line through the origin and the largest run on the fewest threads
    let t0 = threads.iter().min().copied().unwrap_or(1);
    if let Some(big) = runs
        .iter()
        .filter(|r| r.threads == t0)
        .max_by_key(|r| r.particles)
    {
        let slope = big.per_step() / big.particles as f64;
        series.push((
            format!("c N, {t0} thread(s)"),
            runs.iter()
                .filter(|r| r.threads == t0)
                .map(|r| (r.particles as f64 / 1e6, slope * r.particles as f64))
                .collect(),
        ));
    }
    write_plot(
        out,
        "size",
        &format!("uniform TNT cube, {steps} steps: time per step against size"),
        ("particles (millions)", "time per step (s)"),
        &series,
    )
}

/// Draws `series` as DIR/`name`.png and reports it with DIR/`name`.csv (written before).
fn write_plot(
    out: &std::path::Path,
    name: &str,
    title: &str,
    (xlabel, ylabel): (&str, &str),
    series: &[(String, Vec<(f64, f64)>)],
) -> ExitCode {
    let refs: Vec<(&str, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(n, v)| (n.as_str(), v.clone()))
        .collect();
    let png = out.join(format!("{name}.png"));
    if let Err(e) = pdsph::render::render_lines_png(&png, title, xlabel, ylabel, &refs) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    println!(
        "wrote {} and {}",
        out.join(format!("{name}.csv")).display(),
        png.display()
    );
    ExitCode::SUCCESS
}

/// The peak resident set of this process (kB, Linux `VmHWM`), where the system reports it.
fn peak_rss_kb() -> Option<f64> {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
}

/// Writes `text` to DIR/`name` atomically, creating DIR; on failure prints the error and
/// gives the exit code.
fn write_bench_file(out: &std::path::Path, name: &str, text: &str) -> Result<(), ExitCode> {
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("error: cannot create {}: {e}", out.display());
        return Err(ExitCode::FAILURE);
    }
    if let Err(e) = pdsph::io::write_atomic(&out.join(name), |w| w.write_all(text.as_bytes())) {
        eprintln!("error: {e}");
        return Err(ExitCode::FAILURE);
    }
    Ok(())
}

fn cmd_bench(a: BenchArgs) -> ExitCode {
    let BenchArgs {
        what,
        threads,
        steps,
        nodes,
        out,
        simd,
    } = a;
    let simd = simd_cap(simd);
    if threads.is_empty() {
        eprintln!("error: --threads: give thread counts of at least 1");
        return ExitCode::from(2);
    }
    let steps = steps.unwrap_or(match what {
        BenchWhat::Size => 10,
        _ => 100,
    });
    if steps == 0 {
        eprintln!("error: --steps: give at least 1 step");
        return ExitCode::from(2);
    }
    let lattice = match what {
        BenchWhat::TntCube => pdsph::bench::TntLattice::Graded,
        BenchWhat::TntCubeUniform => pdsph::bench::TntLattice::Uniform,
        BenchWhat::GasBlast => return bench_gas_blast(&threads, steps, &out, simd),
        BenchWhat::Size => return bench_size(&nodes, &threads, steps, &out, simd),
    };
    let (case_name, _) = lattice.case();
    let r = pdsph::bench::tnt_cube_scaling_on(lattice, &threads, steps, simd, |r| {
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
    let csv = pdsph::bench::scaling_csv(&runs);
    if let Err(code) = write_bench_file(&out, "scaling.csv", &csv) {
        return code;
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
    write_plot(
        &out,
        "scaling",
        &format!("TNT cube, {steps} steps: speed-up Sp and efficiency Ep"),
        ("threads N", "Sp, Ep"),
        &series,
    )
}

fn cmd_comm_model(a: CommModelArgs) -> ExitCode {
    let CommModelArgs {
        particles,
        ranks,
        margin,
        out,
    } = a;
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

fn cmd_run(a: RunArgs, quiet: bool) -> ExitCode {
    // Ctrl-C: finish the step, write a checkpoint, exit cleanly
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, std::sync::atomic::Ordering::Relaxed));
    }
    let out = a.out.clone();
    let memory = a.memory;
    let opts = RunOptions {
        out: Some(a.out),
        final_csv: a.final_csv,
        threads: a.threads,
        schedule: a.schedule.map(|s| match s {
            ScheduleArg::Static => pdsph::exec::Schedule::Static,
            ScheduleArg::Dynamic => pdsph::exec::Schedule::Dynamic,
        }),
        serial: a.serial,
        simd: simd_cap(a.simd),
        max_steps: a.steps,
        checkpoint_every: a.checkpoint_every,
        restart: a.restart,
        stop: Some(stop.clone()),
        overwrite: a.overwrite,
        restart_with_changes: a.restart_with_changes,
    };
    let bar = if !quiet && std::io::stderr().is_terminal() {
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
        } else if !quiet && last_log.elapsed().as_secs_f64() > 5.0 {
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
    let r = load_case(a.case.as_deref(), &a.set).and_then(|(c, name)| {
        let r = match &world {
            Some(w) => pdsph::dist::run_distributed(&c, &name, &opts, w.as_ref(), &mut progress),
            None => pdsph::run::run_case(&c, &name, &opts, &mut progress),
        };
        r.map(|rep| (rep, name))
    });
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
        Ok((rep, name)) => {
            print_report(&rep, &name, ranks, &out);
            if memory {
                print_memory(&rep);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Prints the end-of-run report of `pdsph run` (rank 0 of a distributed run).
/// The `--memory` lines: the solver's structures (single-process runs) and the peak
/// resident set of this process (Linux `VmHWM`).
fn print_memory(rep: &pdsph::run::RunReport) {
    match &rep.memory {
        Some(f) => println!("memory: {}", f.line()),
        None => println!("memory: the structures are counted in single-process runs only"),
    }
    match peak_rss_kb() {
        Some(kb) => println!(
            "peak resident set: {:.1} MB ({:.0} B per particle)",
            kb * 1024.0 / 1e6,
            kb * 1024.0 / rep.particles.0.max(1) as f64
        ),
        None => println!("peak resident set: not known on this system (no /proc/self/status)"),
    }
}

fn print_report(rep: &pdsph::run::RunReport, name: &str, ranks: usize, out: &std::path::Path) {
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
            name, rep.particles.0, rep.particles.1, rep.particles.2, rep.steps, ranks, rep.threads
        );
    } else {
        println!(
            "{}: {} particles ({} gas, {} soil), {} steps on {} thread(s)",
            name, rep.particles.0, rep.particles.1, rep.particles.2, rep.steps, rep.threads
        );
    }
    let (e0, e1) = (rep.first.total_energy(), rep.last.total_energy());
    let l = &rep.last;
    let ground = if l.potential != 0.0 || l.boundary_work != 0.0 || l.absorbed != 0.0 {
        format!(
            ", potential {:.4e}, absorbed {:.4e}, boundary work {:.4e}",
            l.potential, l.absorbed, l.boundary_work
        )
    } else {
        String::new()
    };
    let ground = if l.contact != 0.0 {
        format!("{ground}, contact {:.4e}", l.contact)
    } else {
        ground
    };
    // with boundaries the reference is the largest energy term seen, not the initial one
    // (a model at rest under gravity starts with none)
    let scale = [
        e0,
        l.kinetic,
        l.internal,
        l.stored,
        l.dissipated,
        l.potential,
        l.absorbed,
        l.boundary_work,
        l.contact,
    ]
    .iter()
    .fold(0.0f64, |m, x| m.max(x.abs()));

    println!(
        "energy: initial {:.6e} J, final {:.6e} J (kinetic {:.4e}, internal {:.4e}, stored {:.4e}, dissipated {:.4e}{ground}), balance {:+.3e}",
        e0,
        e1,
        l.kinetic,
        l.internal,
        l.stored,
        l.dissipated,
        if !ground.is_empty() && scale != 0.0 {
            (e1 - e0) / scale
        } else if e0 != 0.0 {
            e1 / e0 - 1.0
        } else {
            0.0
        }
    );
    println!(
        "momentum: [{:.3e}, {:.3e}, {:.3e}] kg m/s (Σ m|v| = {:.3e})",
        rep.last.momentum[0], rep.last.momentum[1], rep.last.momentum[2], rep.last.momentum_scale
    );
    let nb = rep.neighbours;
    if nb.evaluations > 0 {
        let ev = nb.evaluations as f64;
        println!(
            "SPH neighbours: {:.0} directed entries per step ({:.0} inside the support; largest row {}), {:.0} search members per step, {} evaluations",
            nb.entries as f64 / ev,
            nb.inside as f64 / ev,
            nb.max_row,
            nb.members as f64 / ev,
            nb.evaluations
        );
    }
    if !rep.gauges.is_empty() {
        println!(
            "gauge peaks (largest magnitude; samples in {}):",
            out.join("gauges.csv").display()
        );
        for pk in &rep.gauges {
            println!(
                "  {}.{}: {:.6e} at t = {:.6e} s (step {})",
                pk.gauge, pk.field, pk.value, pk.time, pk.step
            );
        }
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
    println!("resolved case: {}", out.join("case.toml").display());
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
