//! The command line as a user meets it: safe restarts, clean output directories, the saved
//! case, `pdsph check`, `pdsph render` over the series, bounded threads, log levels and the
//! values `--help` lists.

use crate::common::*;
use std::path::Path;
use std::process::{Command, Output};

fn pdsph(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .env_remove("RUST_LOG")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The frame files `series.pvd` lists, relative to the run directory.
fn series_files(dir: &Path) -> Vec<String> {
    let pvd = std::fs::read_to_string(dir.join("series.pvd")).unwrap();
    pvd.split("file=\"")
        .skip(1)
        .map(|x| x.split('"').next().unwrap().to_string())
        .collect()
}

const SOD: [&str; 5] = [
    "cases/sod_1d.toml",
    "--set",
    "time.end=0.01",
    "--set",
    "output.interval=0.0025",
];

#[test]
fn a_restart_with_changed_physics_is_refused_naming_the_key_unless_asked_for() {
    let dir = scratch("cli-restart-changes");
    let run = dir.join("run");
    let base = ["cases/buried_charge_2d.toml", "--threads", "1"];
    let first = [&base[..], &["--steps", "4", "--checkpoint-every", "4"]].concat();
    assert_ok(&run_cli(&first, &run));
    let ck = run.join("checkpoint.ckpt");
    let changed = [
        &base[..],
        &["--steps", "6", "--restart", s(&ck)],
        &["--set", "material.0.youngs_modulus=1e9"],
    ]
    .concat();
    let o = run_cli(&changed, &run);
    let err = stderr(&o);
    assert!(
        !o.status.success(),
        "a changed material was accepted: {err}"
    );
    assert!(
        err.contains("material.0.youngs_modulus")
            && err.contains("150000000.0")
            && err.contains("--restart-with-changes"),
        "{err}"
    );
    // the refused restart left the directory as it was
    let toml = std::fs::read_to_string(run.join("case.toml")).unwrap();
    assert!(toml.contains("youngs_modulus = 150000000.0"), "{toml}");
    // the end time and the output schedule are not physics: a longer run continues
    let longer = [
        &base[..],
        &[
            "--steps",
            "6",
            "--restart",
            s(&ck),
            "--set",
            "time.end=1e-4",
        ],
    ]
    .concat();
    assert_ok(&run_cli(&longer, &run));
    assert!(!run.join("restarts.txt").exists());
    // asked for: accepted, warned about and recorded, and the new case saved
    let o = run_cli(&[&changed[..], &["--restart-with-changes"]].concat(), &run);
    assert_ok(&o);
    assert!(
        stderr(&o).contains("WARN") && stderr(&o).contains("material.0.youngs_modulus"),
        "{}",
        stderr(&o)
    );
    let rec = std::fs::read_to_string(run.join("restarts.txt")).unwrap();
    assert!(
        rec.contains("material.0.youngs_modulus: 150000000.0 -> 1000000000.0")
            && rec.contains("at step 4"),
        "{rec}"
    );
    let toml = std::fs::read_to_string(run.join("case.toml")).unwrap();
    assert!(toml.contains("youngs_modulus = 1000000000.0"), "{toml}");
}

/// Checkpoints of format version 3 (before the particles' viscosity α) and 2 (before the
/// boundaries' sums and the gauge state) restart bitwise; one of
/// version 1 (written before checkpoints recorded their case) is refused with a message
/// naming the version, and with `--restart-with-changes` read and continued bitwise.
#[test]
fn a_version_1_checkpoint_is_refused_naming_its_version_and_read_when_asked() {
    let dir = scratch("cli-ckpt-v1");
    let case = "cases/gas_ball_3d.toml";
    let base = [case, "--threads", "1", "--steps", "8"];
    let whole = dir.join("whole.csv");
    assert_ok(&run_cli(
        &[&base[..], &["--final-csv", s(&whole)]].concat(),
        &dir.join("whole"),
    ));
    let part = dir.join("part");
    assert_ok(&run_cli(
        &[
            case,
            "--threads",
            "1",
            "--steps",
            "5",
            "--checkpoint-every",
            "5",
        ],
        &part,
    ));
    // rewrite the checkpoint as version 3 (without the particles' viscosity α, the last real
    // field of the particle section), as version 2 (without the boundaries' sums, 16 bytes
    // before the output bookkeeping, and the gauge state, here empty) and as version 1
    // (without the case record either): version field, a new checksum
    let v4 = std::fs::read(part.join("checkpoint.ckpt")).unwrap();
    assert_eq!(u32::from_le_bytes(v4[8..12].try_into().unwrap()), 4);
    let n = crate::common::sim::<3>("gas_ball_3d.toml", &[]).len();
    // magic, version, dimension, "f64", count, step, time, dt; then id, kind and material
    // (u64 each) per particle, then x0, u, v (3 each), volume0, rho0, mass, rho, e, p, c, h,
    // spacing and α over all particles
    let alpha_at = 8 + 4 + 4 + (8 + 3) + 4 * 8 + 3 * 8 * n + (9 + 9) * 8 * n;
    let alpha_block = &v4[alpha_at..alpha_at + 8 * n];
    assert!(alpha_block
        .chunks(8)
        .all(|b| f64::from_le_bytes(b.try_into().unwrap()) == 1.0));
    // `body` (without a checksum) as a checkpoint of format `version`, written as NAME.ckpt
    let older = |body: &[u8], version: u32, name: &str| {
        let mut b = body.to_vec();
        b[8..12].copy_from_slice(&version.to_le_bytes());
        let sum = pdsph::provenance::fnv1a(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        let path = dir.join(format!("{name}.ckpt"));
        std::fs::write(&path, &b).unwrap();
        (b, path)
    };
    // the restart from an older checkpoint finishes as the uninterrupted run
    let restarts_bitwise = |ckpt: &std::path::Path, name: &str| {
        let csv = dir.join(format!("{name}.csv"));
        assert_ok(&run_cli(
            &[&base[..], &["--restart", s(ckpt), "--final-csv", s(&csv)]].concat(),
            &dir.join(name),
        ));
        assert!(std::fs::read(&whole).unwrap() == std::fs::read(&csv).unwrap());
    };
    let (v3, older3) = older(
        &[&v4[..alpha_at], &v4[alpha_at + 8 * n..v4.len() - 8]].concat(),
        3,
        "v3",
    );
    restarts_bitwise(&older3, "again3");
    let record = pdsph::provenance::case_toml(&crate::common::case("gas_ball_3d.toml", &[]))
        .unwrap()
        .len();
    let case_end = v3.len() - 8 - 8;
    let body_end = case_end - (8 + 8 + record + 8);
    let st = crate::common::sim::<3>("gas_ball_3d.toml", &[])
        .restore_checkpoint(&part.join("checkpoint.ckpt"))
        .unwrap();
    let book = 8
        + st.frames.iter().map(|f| 16 + f.1.len()).sum::<usize>()
        + 8
        + st.summary.iter().map(|r| 8 + r.len()).sum::<usize>()
        + 16;
    let sums = body_end - book - 16;
    assert!(v3[sums..sums + 16].iter().all(|&b| b == 0));
    let (_, older2) = older(&[&v3[..sums], &v3[sums + 16..case_end]].concat(), 2, "v2");
    restarts_bitwise(&older2, "again2");
    let (_, old) = older(&[&v3[..sums], &v3[sums + 16..body_end]].concat(), 1, "old");
    let again = dir.join("again.csv");
    let restart = [&base[..], &["--restart", s(&old), "--final-csv", s(&again)]].concat();
    let o = run_cli(&restart, &dir.join("again"));
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("format version 1") && stderr(&o).contains("old.ckpt"),
        "{}",
        stderr(&o)
    );
    assert_ok(&run_cli(
        &[&restart[..], &["--restart-with-changes"]].concat(),
        &dir.join("again"),
    ));
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&again).unwrap());
    let rec = std::fs::read_to_string(dir.join("again/restarts.txt")).unwrap();
    assert!(rec.contains("format version 1"), "{rec}");
}

#[test]
fn a_rerun_into_a_used_directory_is_refused_and_overwrite_removes_only_the_old_results() {
    let dir = scratch("cli-overwrite");
    assert_ok(&run_cli(&SOD, &dir));
    assert_eq!(series_files(&dir).len(), 5);
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    // a second run with fewer frames into the same directory
    let fewer = [&SOD[..], &["--set", "time.end=0.005"]].concat();
    let o = run_cli(&fewer, &dir);
    assert!(!o.status.success(), "a used directory was written into");
    let err = stderr(&o);
    assert!(
        err.contains("frames/") && err.contains("series.pvd") && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(
        series_files(&dir).len(),
        5,
        "the refused run changed the series"
    );
    assert_ok(&run_cli(&[&fewer[..], &["--overwrite"]].concat(), &dir));
    let listed = series_files(&dir);
    assert_eq!(listed.len(), 3);
    let mut on_disk: Vec<String> = std::fs::read_dir(dir.join("frames"))
        .unwrap()
        .map(|e| format!("frames/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    on_disk.sort();
    assert_eq!(on_disk, listed, "old frames were left beside the new ones");
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "mine"
    );
    // a restart from a checkpoint inside the directory continues there
    let ck_run = [&SOD[..], &["--steps", "30", "--checkpoint-every", "30"]].concat();
    assert_ok(&run_cli(&[&ck_run[..], &["--overwrite"]].concat(), &dir));
    let ck = dir.join("checkpoint.ckpt");
    assert_ok(&run_cli(&[&SOD[..], &["--restart", s(&ck)]].concat(), &dir));
    assert_eq!(series_files(&dir).len(), 5);
}

#[test]
fn the_resolved_case_is_saved_beside_the_results_and_reruns_identically() {
    let dir = scratch("cli-case-toml");
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    let sets = [
        "cases/buried_charge_2d.toml",
        "--steps",
        "5",
        "--set",
        "material.0.cohesion=7.5e3",
        "--set",
        "region.1.pressure=2e8",
    ];
    assert_ok(&run_cli(
        &[&sets[..], &["--final-csv", s(&a)]].concat(),
        &dir.join("one"),
    ));
    let saved = dir.join("one/case.toml");
    let text = std::fs::read_to_string(&saved).unwrap();
    assert!(text.contains("cohesion = 7500.0"), "{text}");
    assert_ok(&run_cli(
        &[s(&saved), "--steps", "5", "--final-csv", s(&b)],
        &dir.join("two"),
    ));
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "the saved case.toml runs differently"
    );
    // no temporary file left behind
    for e in std::fs::read_dir(dir.join("one")).unwrap() {
        let n = e.unwrap().file_name().into_string().unwrap();
        assert!(!n.contains(".tmp-"), "{n}");
    }
}

#[test]
fn check_reports_counts_the_cfl_step_and_frames_and_fails_on_a_problem() {
    let o = pdsph(&["check", "cases/sod_1d.toml"]);
    assert_ok(&o);
    let out = stdout(&o);
    let sim = crate::common::sim::<1>("sod_1d.toml", &[]);
    assert!(
        out.contains(&format!(
            "particles: {} ({} gas, 0 soil)",
            sim.len(),
            sim.len()
        )),
        "{out}"
    );
    let (limit, _) = sim.cfl_limit();
    assert!(out.contains(&format!("CFL limit {limit:.3e} s")), "{out}");
    // the frames of an actual run of the same case
    let dir = scratch("cli-check");
    assert_ok(&run_cli(&SOD, &dir));
    let o = pdsph(&[
        "check",
        SOD[0],
        "--set",
        "time.end=0.01",
        "--set",
        "output.interval=0.0025",
    ]);
    let frames = series_files(&dir).len();
    assert!(
        stdout(&o).contains(&format!("output: {frames} frames")),
        "{}",
        stdout(&o)
    );
    // soil: the bonds of the set-up
    let o = pdsph(&["check", "cases/buried_charge_2d.toml"]);
    assert_ok(&o);
    let sim = crate::common::sim::<2>("buried_charge_2d.toml", &[]);
    let bonds = sim.pd.as_ref().unwrap().families.neighbour.len() / 2;
    assert!(
        stdout(&o).contains(&format!("bonds: {bonds}\n")),
        "{}",
        stdout(&o)
    );
    // a time step above the CFL limit is the problem found, with a non-zero exit
    let o = pdsph(&["check", "cases/sod_1d.toml", "--set", "time.dt=1e-2"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stdout(&o).contains("problem:") && stdout(&o).contains("CFL limit"),
        "{}",
        stdout(&o)
    );
    // a case that does not load is reported like `run` reports it
    let o = pdsph(&["check", "cases/sod_1d.toml", "--set", "time.dtt=1"]);
    assert!(
        !o.status.success() && stderr(&o).contains("dtt"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn render_draws_the_series_not_every_file_in_frames() {
    let dir = scratch("cli-render-series");
    assert_ok(&run_cli(&SOD, &dir));
    // strays a directory listing would pick up
    let f0 = dir.join("frames/frame_000000.vtu");
    std::fs::copy(&f0, dir.join("frames/frame_000099.vtu")).unwrap();
    std::fs::copy(&f0, dir.join("frames/failed.vtu")).unwrap();
    let o = pdsph(&["render", s(&dir)]);
    assert_ok(&o);
    let listed: Vec<String> = stdout(&o).lines().map(|l| l.to_string()).collect();
    assert_eq!(listed.len(), series_files(&dir).len(), "{listed:?}");
    assert!(listed
        .iter()
        .all(|l| !l.contains("000099") && !l.contains("failed")));
}

#[test]
fn render_labels_times_in_the_units_of_the_run_and_colours_the_chosen_field() {
    let dir = scratch("cli-render-units");
    assert_ok(&run_cli(&SOD, &dir));
    let opts = pdsph::render::RenderOptions {
        field: "pressure".into(),
        ..Default::default()
    };
    let r = pdsph::render::render_series(&dir, &opts).unwrap();
    let titles: Vec<&str> = r.iter().map(|x| x.titles[0].as_str()).collect();
    // Sod to 10 ms in frames of 2.5 ms: milliseconds
    assert!(titles[2].starts_with("t = 5.0"), "{titles:?}");
    assert!(titles.iter().all(|t| t.contains(" ms ")), "{titles:?}");
    assert!(titles.iter().all(|t| !t.contains("µs")), "{titles:?}");
    assert!(r[1].file.ends_with("render/frame_000001_pressure.png"));
    // a field the run does not have is named, with those it has
    let o = pdsph(&["render", s(&dir), "--field", "damage"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("`damage`") && stderr(&o).contains("pressure"),
        "{}",
        stderr(&o)
    );
}

/// The number of images in a GIF, walking its block structure.
fn gif_images(b: &[u8]) -> usize {
    assert_eq!(&b[..6], b"GIF89a");
    let mut at = 13
        + if b[10] & 0x80 != 0 {
            3 << ((b[10] & 7) + 1)
        } else {
            0
        };
    let skip_blocks = |at: &mut usize| {
        while b[*at] != 0 {
            *at += b[*at] as usize + 1;
        }
        *at += 1;
    };
    let mut n = 0;
    loop {
        match b[at] {
            0x21 => {
                at += 2;
                skip_blocks(&mut at);
            }
            0x2C => {
                assert_eq!(b[at + 9] & 0x80, 0, "no local colour table is written");
                at += 10 + 1; // descriptor, LZW minimum code size
                skip_blocks(&mut at);
                n += 1;
            }
            0x3B => return n,
            x => panic!("unexpected GIF block {x:#x} at {at}"),
        }
    }
}

#[test]
fn render_draws_a_plane_of_a_distributed_run_from_its_pieces_and_writes_a_gif() {
    use pdsph::dist::LocalComm;
    let dir = scratch("cli-render-pvtu");
    let c = case(
        "gas_ball_3d.toml",
        &["time.end=1e-6", "output.interval=5e-7"],
    );
    let opts = pdsph::run::RunOptions {
        out: Some(dir.clone()),
        threads: Some(1),
        ..Default::default()
    };
    LocalComm::run(2, |comm| {
        pdsph::dist::run_distributed(&c, "gas_ball_3d.toml", &opts, comm, &mut |_| {}).unwrap();
    });
    let files = series_files(&dir);
    assert!(files.iter().all(|f| f.ends_with(".pvtu")), "{files:?}");
    let n = pdsph::Simulation::<f64, 3>::from_case(&c, "gas_ball_3d.toml")
        .unwrap()
        .len();
    let fr = pdsph::render::read_frame(&dir.join(&files[0])).unwrap();
    assert_eq!(fr.points.len(), n, "the pieces hold every particle once");
    let o = pdsph(&[
        "render",
        s(&dir),
        "--plane",
        "x=0",
        "--gif",
        "--field",
        "density",
    ]);
    assert_ok(&o);
    let gif = dir.join("render/density.gif");
    assert_eq!(stdout(&o).trim(), s(&gif));
    assert_eq!(gif_images(&std::fs::read(&gif).unwrap()), files.len());
    // a plane outside the body has no particle on it
    let o = pdsph(&["render", s(&dir), "--plane", "y=5"]);
    assert!(
        !o.status.success() && stderr(&o).contains("y=5"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn thread_counts_are_bounded() {
    let cores = std::thread::available_parallelism().unwrap().get();
    let too_many = (64 * cores + 1).to_string();
    let dir = scratch("cli-threads");
    for bad in [too_many.as_str(), "100000", "0"] {
        let t0 = std::time::Instant::now();
        let o = run_cli(&["cases/sod_1d.toml", "--threads", bad], &dir.join("o"));
        assert!(!o.status.success(), "--threads {bad} accepted");
        assert!(t0.elapsed().as_secs() < 30);
        assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
        assert!(!dir.join("o").exists(), "--threads {bad}: the run started");
    }
    let o = run_cli(
        &["cases/sod_1d.toml", "--threads", "100000"],
        &dir.join("o"),
    );
    assert!(stderr(&o).contains("at most 64 per core"), "{}", stderr(&o));
}

#[test]
fn quiet_and_verbose_set_the_log_level() {
    let dir = scratch("cli-log");
    let run = |flag: &str, out: &str| {
        let mut args = vec![flag, "run"];
        args.extend_from_slice(&SOD);
        args.extend_from_slice(&["--steps", "2", "--out", out]);
        args.retain(|a| !a.is_empty());
        pdsph(&args)
    };
    let normal = run("", s(&dir.join("a")));
    assert_ok(&normal);
    assert!(stderr(&normal).contains("INFO"), "{}", stderr(&normal));
    assert!(!stderr(&normal).contains("DEBUG"));
    let quiet = run("-q", s(&dir.join("b")));
    assert_ok(&quiet);
    assert!(!stderr(&quiet).contains("INFO"), "{}", stderr(&quiet));
    let verbose = run("-v", s(&dir.join("c")));
    assert_ok(&verbose);
    assert!(stderr(&verbose).contains("DEBUG"), "{}", stderr(&verbose));
}

#[test]
fn help_lists_the_closed_choices_and_says_what_plain_pdsph_does() {
    let top = stdout(&pdsph(&["--help"]));
    assert!(
        top.contains("Without a subcommand") && top.contains("./out") && top.contains("RUST_LOG"),
        "{top}"
    );
    let run = stdout(&pdsph(&["run", "--help"]));
    for v in [
        "static",
        "dynamic",
        "scalar",
        "avx2",
        "avx512",
        "--overwrite",
    ] {
        assert!(run.contains(v), "run --help lacks {v}: {run}");
    }
    assert!(stdout(&pdsph(&["bench", "--help"])).contains("tnt-cube"));
    let render = stdout(&pdsph(&["render", "--help"]));
    for v in ["speed", "pressure", "damage", "density", "--plane", "--gif"] {
        assert!(render.contains(v), "render --help lacks {v}: {render}");
    }
    let o = pdsph(&["run", "--schedule", "fast"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("static") && stderr(&o).contains("dynamic"),
        "{}",
        stderr(&o)
    );
    let o = pdsph(&["bench", "tnt"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tnt-cube"), "{}", stderr(&o));
}

/// `pdsph bench size` runs each lattice in ascending order, writes one CSV row per run with
/// the lattice's particles (the soil nodes outside the charge and the charge's k³) and its
/// bonds, and the PNG plot; a lattice below 11 nodes is refused with exit code 2.
#[test]
fn bench_size_writes_a_row_per_lattice_and_the_plot() {
    let dir = scratch("bench_size");
    let o = pdsph(&[
        "bench",
        "size",
        "--nodes",
        "15,11",
        "--threads",
        "1",
        "--steps",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("size.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 2, "{csv}");
    for (row, n) in rows.iter().zip([11usize, 15]) {
        assert_eq!(row[0], n.to_string());
        let (particles, gas, bonds): (usize, usize, usize) = (
            row[1].parse().unwrap(),
            row[2].parse().unwrap(),
            row[3].parse().unwrap(),
        );
        // the charge: the odd k with k Δx nearest 7 mm, 3 at Δx = 3 and 2.14 mm
        assert_eq!(gas, 27, "{n} nodes");
        assert!(
            particles >= n * n * n - gas && particles <= n * n * n + gas,
            "{particles}"
        );
        assert!(bonds > 0 && row[5] == "2", "{row:?}");
        assert!(row[9].parse::<f64>().unwrap() > 0.0, "{row:?}");
    }
    let png = std::fs::read(dir.join("size.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let o = pdsph(&["bench", "size", "--nodes", "5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--nodes"), "{}", stderr(&o));
}

/// `--memory` adds what the solver's structures hold: the directed bonds counted there are
/// the lattice's (an independent count of the offsets within the horizon that stay inside
/// the slab), each bond's arrays take at least the 7 bytes of its record (4-byte neighbour,
/// broken flag, 2-byte geometry index on a lattice) and at most twice that (a vector's spare
/// capacity), and the peak resident set is reported.
#[test]
fn memory_report_counts_the_lattice_bonds_and_the_peak_resident_set() {
    let c = case("pd_wave_bar_3d.toml", &[]);
    let sim = pdsph::Simulation::<f64, 3>::from_case(&c, "pd_wave_bar_3d.toml").unwrap();
    let fp = sim.footprint();
    let p = &sim.particles;
    let dx = 1e-3;
    let cells: std::collections::HashSet<[i64; 3]> =
        p.x0.iter()
            .map(|x| [0, 1, 2].map(|k| (x[k] / dx).round() as i64))
            .collect();
    assert_eq!(cells.len(), p.len(), "a lattice: one particle per site");
    // δ = 3.015 Δx: the offsets with |n|² ≤ 9
    let mut bonds = 0;
    for s in &cells {
        for n in horizon_offsets() {
            if cells.contains(&[s[0] + n[0], s[1] + n[1], s[2] + n[2]]) {
                bonds += 1;
            }
        }
    }
    assert_eq!(fp.bonds, bonds);
    assert_eq!(fp.particles, p.len());
    assert_eq!(fp.soil, p.len());
    assert!(
        (7.0..=14.0).contains(&fp.per_bond()),
        "{} B per bond",
        fp.per_bond()
    );
    assert!(fp.total() > fp.bond_bytes && fp.bond_bytes >= 7 * bonds);

    let dir = scratch("cli-memory");
    let o = run_cli(
        &[
            "cases/pd_wave_bar_3d.toml",
            "--steps",
            "2",
            "--threads",
            "1",
            "--memory",
        ],
        &dir.join("run"),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains(&format!("({bonds} directed bonds,")), "{out}");
    let rss = out
        .lines()
        .find_map(|l| l.strip_prefix("peak resident set: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse::<f64>().ok())
        .expect("a peak resident set line");
    // the process holds at least the structures it reports
    assert!(rss * 1e6 >= fp.total() as f64, "{out}");
}

/// The lattice offsets n ≠ 0 with |n|² ≤ 9.
fn horizon_offsets() -> Vec<[i64; 3]> {
    let mut v = Vec::new();
    for i in -3i64..=3 {
        for j in -3i64..=3 {
            for k in -3i64..=3 {
                let r2 = i * i + j * j + k * k;
                if r2 > 0 && r2 <= 9 {
                    v.push([i, j, k]);
                }
            }
        }
    }
    v
}
