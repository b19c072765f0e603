//! Distributed runs under a real MPI launcher: `mpirun -np 2` and `-np 3` of the binary
//! built with the `mpi` feature (built here, into `target/test-bins`, on first use, beside the Python extension of
//! tests/suite/python.rs, so that the two builds share their dependencies).
//!
//! Where `mpirun` or the MPI development files are missing the tests say so and pass,
//! unless `PDSPH_REQUIRE_MPI` is set (CI sets it after installing OpenMPI), so the default
//! `cargo test` works on a machine without MPI and CI runs every MPI test for real.

use crate::common::{bin, scratch};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn mpi_bin() -> Option<PathBuf> {
    static BIN: OnceLock<Option<PathBuf>> = OnceLock::new();
    BIN.get_or_init(|| {
        let required = std::env::var_os("PDSPH_REQUIRE_MPI").is_some();
        let have = Command::new("mpirun")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        if !have {
            assert!(
                !required,
                "PDSPH_REQUIRE_MPI is set but mpirun is not available"
            );
            eprintln!("mpirun not found: the MPI tests are skipped");
            return None;
        }
        let target = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .parent()
            .expect("target dir")
            .join("test-bins");
        let out = Command::new(env!("CARGO"))
            .args([
                "build",
                "--profile",
                "test-bins",
                "--features",
                "mpi",
                "--bin",
                "pdsph",
            ])
            .arg("--target-dir")
            .arg(&target)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("cargo runs");
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!required, "the mpi build failed:\n{err}");
            eprintln!(
                "the mpi feature does not build here (no MPI library?): MPI tests skipped\n{err}"
            );
            return None;
        }
        Some(target.join("test-bins/pdsph"))
    })
    .clone()
}

/// `mpirun -np N pdsph run ARGS`, killed after `limit`.
fn mpirun(np: usize, args: &[&str], env: &[(&str, &str)], limit: Duration) -> Output {
    let b = mpi_bin().expect("checked by the caller");
    let mut c = Command::new("mpirun");
    c.args([
        "--allow-run-as-root",
        "--oversubscribe",
        "--bind-to",
        "none",
        "-np",
    ])
    .arg(np.to_string())
    .arg(&b)
    .arg("run")
    .args(args)
    .current_dir(env!("CARGO_MANIFEST_DIR"))
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    let mut child = c.spawn().expect("mpirun starts");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().expect("output");
            panic!(
                "mpirun -np {np} {args:?} did not finish in {limit:?}:\n{}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn ok(o: &Output, np: usize) -> String {
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "mpirun -np {np} failed:\n{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // a binary started by another MPI's launcher runs as independent single ranks: the
    // report must name the world size asked for
    assert!(
        out.contains(&format!("on {np} MPI ranks")),
        "the job did not run on {np} ranks:\n{out}"
    );
    out
}

fn serial_csv(case: &str, sets: &[&str], steps: &str, dir: &Path) -> Vec<u8> {
    let csv = dir.join("serial.csv");
    let mut c = Command::new(bin());
    c.args(["run", case, "--steps", steps, "--threads", "1", "--out"])
        .arg(dir.join("serial"))
        .arg("--final-csv")
        .arg(&csv)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    for s in sets {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(csv).unwrap()
}

fn mpi_csv(np: usize, case: &str, sets: &[&str], steps: &str, dir: &Path) -> (Vec<u8>, PathBuf) {
    let out = dir.join(format!("np{np}"));
    let csv = dir.join(format!("np{np}.csv"));
    let mut args: Vec<String> = vec![
        case.into(),
        "--steps".into(),
        steps.into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        out.display().to_string(),
        "--final-csv".into(),
        csv.display().to_string(),
    ];
    for s in sets {
        args.push("--set".into());
        args.push(s.to_string());
    }
    let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    ok(&mpirun(np, &a, &[], Duration::from_secs(300)), np);
    (std::fs::read(csv).unwrap(), out)
}

fn bitwise(case: &str, sets: &[&str], steps: &str, tag: &str) -> Vec<PathBuf> {
    let dir = scratch(tag);
    let want = serial_csv(case, sets, steps, &dir);
    let mut outs = Vec::new();
    for np in [2, 3] {
        let (got, out) = mpi_csv(np, case, sets, steps, &dir);
        assert!(
            got == want,
            "{case}: -np {np} differs from the single-process run"
        );
        outs.push(out);
    }
    outs
}

/// A column of the `max` row of `timings_ranks.csv`.
fn ranks_max(out: &Path, column: &str) -> f64 {
    let t = std::fs::read_to_string(out.join("timings_ranks.csv")).unwrap();
    let mut lines = t.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = head.iter().position(|h| *h == column).expect("column");
    let max = lines.find(|l| l.starts_with("max,")).expect("max row");
    max.split(',').nth(k).unwrap().parse().unwrap()
}

#[test]
fn mpi_sph_sedov_is_bitwise_the_single_process_run() {
    if mpi_bin().is_none() {
        return;
    }
    let outs = bitwise("cases/sedov_2d.toml", &[], "40", "mpi_sph");
    let rows = std::fs::read_to_string(outs[0].parent().unwrap().join("serial.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    // the parallel VTK: one .pvtu per frame naming one piece per rank, pieces readable,
    // their points adding up to the run's particles
    let out = &outs[1];
    let pvd = std::fs::read_to_string(out.join("series.pvd")).unwrap();
    assert!(pvd.contains("frames/frame_000000.pvtu"));
    let pvtu = std::fs::read_to_string(out.join("frames/frame_000000.pvtu")).unwrap();
    let mut n = 0;
    for r in 0..3 {
        let piece = format!("frame_000000_r{r}.vtu");
        assert!(pvtu.contains(&format!("Source=\"{piece}\"")));
        n += pdsph::io::read_vtu(&out.join("frames").join(piece))
            .unwrap()
            .points
            .len();
    }
    assert_eq!(n, rows);
}

#[test]
fn mpi_pd_bond_failure_across_ranks_is_bitwise() {
    if mpi_bin().is_none() {
        return;
    }
    let outs = bitwise("cases/buried_charge_2d.toml", &[], "150", "mpi_pd");
    let s = std::fs::read_to_string(outs[0].join("summary.csv")).unwrap();
    let last = s.lines().last().unwrap();
    let broken: u64 = last.split(',').nth(11).unwrap().parse().unwrap();
    assert!(broken > 0, "bonds must break: {last}");
}

#[test]
fn mpi_coupled_tnt_cube_is_bitwise() {
    if mpi_bin().is_none() {
        return;
    }
    bitwise(
        "cases/tnt_cube_uniform.toml",
        &["output.vtk=false"],
        "8",
        "mpi_tnt",
    );
    // the graded cube of the main job
    bitwise(
        "cases/tnt_cube.toml",
        &["output.vtk=false"],
        "8",
        "mpi_tnt_graded",
    );
}

#[test]
fn mpi_particles_migrate_and_the_run_stays_bitwise() {
    if mpi_bin().is_none() {
        return;
    }
    // the blast drifts at 3 units/s (6 Δx in 60 steps) across the RCB cuts; a thin margin
    // makes the ghosts run out often; the RCB is never rebuilt, so the owners change only by
    // migration
    let outs = bitwise(
        "cases/sedov_2d.toml",
        &[
            "region.0.velocity=[3.0, 0.0]",
            "parallel.ghost_margin=0.2",
            "parallel.rebalance=10",
        ],
        "60",
        "mpi_migrate",
    );
    for out in &outs {
        assert!(ranks_max(out, "redistributions") > 0.0);
        assert_eq!(ranks_max(out, "rebalances"), 0.0);
        assert!(ranks_max(out, "migrated") > 0.0, "no particle migrated");
    }
}

#[test]
fn mpi_restarts_on_a_different_number_of_ranks() {
    if mpi_bin().is_none() {
        return;
    }
    let dir = scratch("mpi_restart");
    let case = "cases/buried_charge_2d.toml";
    let want = serial_csv(case, &[], "100", &dir);
    // 2 ranks to step 60 with a checkpoint there, then 3 ranks from it to step 100
    let first = dir.join("first");
    let a = first.display().to_string();
    ok(
        &mpirun(
            2,
            &[
                case,
                "--steps",
                "60",
                "--checkpoint-every",
                "60",
                "--threads",
                "1",
                "--out",
                &a,
            ],
            &[],
            Duration::from_secs(300),
        ),
        2,
    );
    let ck = first.join("checkpoint.ckpt").display().to_string();
    let csv = dir.join("restarted.csv").display().to_string();
    let b = dir.join("second").display().to_string();
    ok(
        &mpirun(
            3,
            &[
                case,
                "--restart",
                &ck,
                "--steps",
                "100",
                "--threads",
                "1",
                "--out",
                &b,
                "--final-csv",
                &csv,
            ],
            &[],
            Duration::from_secs(300),
        ),
        3,
    );
    assert!(
        std::fs::read(&csv).unwrap() == want,
        "3 ranks from a 2-rank checkpoint differ"
    );
    // and the single-process build continues the 2-rank checkpoint alike
    let csv1 = dir.join("serial_restart.csv");
    let o = Command::new(bin())
        .args([
            "run",
            case,
            "--restart",
            &ck,
            "--steps",
            "100",
            "--threads",
            "1",
            "--out",
        ])
        .arg(dir.join("third"))
        .arg("--final-csv")
        .arg(&csv1)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(csv1).unwrap() == want);
}

#[test]
fn mpi_a_failing_rank_ends_the_job_with_its_name() {
    if mpi_bin().is_none() {
        return;
    }
    let dir = scratch("mpi_fail");
    let d = dir.display().to_string();
    let t0 = Instant::now();
    let o = mpirun(
        3,
        &[
            "cases/buried_charge_2d.toml",
            "--steps",
            "2000",
            "--threads",
            "1",
            "--out",
            &d,
        ],
        &[("PDSPH_FAIL_RANK", "1")],
        Duration::from_secs(120),
    );
    assert!(!o.status.success(), "the job must fail");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("rank 1 of 3 failed"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(60),
        "the job took {:?} to end",
        t0.elapsed()
    );
}

/// An MPI run that goes unstable ends with the diagnostic and a non-zero exit, and keeps the
/// last good output: the failed state in pieces and the checkpoint of the last good frame.
#[test]
fn mpi_unstable_run_stops_with_the_diagnostic_and_keeps_the_last_good_checkpoint() {
    if mpi_bin().is_none() {
        return;
    }
    let dir = scratch("mpi_cfl");
    let d = dir.display().to_string();
    let o = mpirun(
        2,
        &[
            &crate::common::CFL_VIOLATING_RUN[..],
            &["--threads", "1", "--out", &d],
        ]
        .concat(),
        &[],
        Duration::from_secs(120),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the run should stop");
    assert!(err.contains("CFL violated at step"), "{err}");
    assert!(
        !err.contains("failed; aborting"),
        "a clean stop, not an abort: {err}"
    );
    for f in [
        "frames/failed.pvtu",
        "frames/failed_r0.vtu",
        "frames/failed_r1.vtu",
        "checkpoint.ckpt",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
}

/// Ctrl-C on `mpirun` (which passes the job a SIGTERM): every rank stops after the same
/// step, rank 0 writes the checkpoint and says where to continue, and the single-process
/// build continues it bitwise to where an uninterrupted run gets.
#[test]
fn mpi_ctrl_c_checkpoints_and_the_restart_continues_bitwise() {
    let Some(b) = mpi_bin() else {
        return;
    };
    let dir = scratch("mpi_ctrl_c");
    let case = "cases/buried_charge_2d.toml";
    let out = dir.join("run");
    let mut child = Command::new("mpirun")
        .args([
            "--allow-run-as-root",
            "--oversubscribe",
            "--bind-to",
            "none",
            "-np",
            "2",
        ])
        .arg(&b)
        .args(["run", case, "--threads", "1", "--out"])
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mpirun starts");
    // once the run is stepping (its first frame is written), interrupt the launcher
    let t0 = Instant::now();
    while !out.join("summary.csv").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let t1 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            t1.elapsed() < Duration::from_secs(60),
            "the job did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let at = text.find("interrupted at step ").unwrap_or_else(|| {
        panic!(
            "no interruption reported:\n{text}\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    }) + 20;
    let step: u64 = text[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(step < 2000, "stopped before the end: step {step}");
    let ck = out.join("checkpoint.ckpt");
    assert!(ck.exists(), "no checkpoint");
    let to = (step + 20).to_string();
    let want = serial_csv(case, &[], &to, &dir);
    let csv = dir.join("continued.csv");
    let c = Command::new(bin())
        .args(["run", case, "--threads", "1", "--steps", &to, "--restart"])
        .arg(&ck)
        .arg("--out")
        .arg(dir.join("continued"))
        .arg("--final-csv")
        .arg(&csv)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    assert!(
        std::fs::read(&csv).unwrap() == want,
        "the continued run differs from the uninterrupted one"
    );
}

/// Gauges under `mpirun -np 2` and `-np 3`: rank 0 writes the single-process `gauges.csv`
/// bit for bit (a gas, a soil and a material gauge of the coarse 2D charge).
#[test]
fn mpi_gauges_are_the_single_process_file() {
    if mpi_bin().is_none() {
        return;
    }
    let dir = scratch("mpi_gauges_case");
    let case = dir.join("charge_gauges.toml");
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/buried_charge_2d.toml"),
    )
    .unwrap();
    let gauges = r#"
[[gauge]]
name = "gas"
position = [0.0, -0.015]
fields = ["pressure", "density", "vy"]
[[gauge]]
name = "soil"
position = [0.008, -0.024]
fields = ["pressure", "syy", "damage"]
[[gauge]]
name = "top"
position = [0.0, -0.006]
fields = ["uy", "vy"]
follow = "material"
"#;
    std::fs::write(&case, base + gauges).unwrap();
    let sets = [
        "region.0.spacing=0.004",
        "output.gauge_every=3",
        "output.vtk=false",
    ];
    let outs = bitwise(case.to_str().unwrap(), &sets, "40", "mpi_gauges");
    let want = std::fs::read(outs[0].parent().unwrap().join("serial/gauges.csv")).unwrap();
    assert_eq!(String::from_utf8_lossy(&want).lines().count(), 1 + 15);
    for out in &outs {
        assert!(
            std::fs::read(out.join("gauges.csv")).unwrap() == want,
            "{}: gauges.csv differs from the single-process file",
            out.display()
        );
    }
}

/// Gravity, a geostatic column, a prescribed-velocity plate and absorbing sides under
/// `mpirun -np 2` and `-np 3`: the final state is the single-process run's bit for bit, and
/// rank 0's summary carries the same boundary work, absorbed and potential energy to
/// round-off (each rank sums its own particles, as for every whole-model sum of a
/// distributed run).
#[test]
fn mpi_boundaries_and_gravity_are_bitwise() {
    if mpi_bin().is_none() {
        return;
    }
    let case = crate::boundaries::mixed_file("mpi");
    let outs = bitwise(&case, &["output.interval=1e-4"], "40", "mpi_boundaries");
    let last = |dir: &Path| {
        let s = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
        let head: Vec<String> = s
            .lines()
            .next()
            .unwrap()
            .split(',')
            .map(String::from)
            .collect();
        let row: Vec<String> = s
            .lines()
            .last()
            .unwrap()
            .split(',')
            .map(String::from)
            .collect();
        let col = |name: &str| -> f64 {
            row[head.iter().position(|h| h == name).unwrap()]
                .parse()
                .unwrap()
        };
        [col("boundary_work"), col("absorbed"), col("potential")]
    };
    let want = last(&outs[0].parent().unwrap().join("serial"));
    assert!(want.iter().all(|&x| x != 0.0), "{want:?}");
    for out in &outs {
        let got = last(out);
        for (a, b) in got.iter().zip(&want) {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs(),
                "{}: {got:?} vs {want:?}",
                out.display()
            );
        }
    }
}

/// The JWL detonation tube under `mpirun -np 2` and `-np 3`, run to its end (the front at
/// 55 mm, past every rank's cut): the programmed burn (lighting times from the reference positions) and the
/// JWL pressure give the single-process state bit for bit.
#[test]
fn mpi_jwl_detonation_is_bitwise() {
    if mpi_bin().is_none() {
        return;
    }
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/detonation_tube_1d.toml");
    bitwise(
        case.to_str().unwrap(),
        &["output.vtk=false"],
        "2000",
        "mpi_jwl",
    );
}

/// The shipped 2D half-space (a symmetry plane through the charge, absorbing sides and base,
/// gravity and geostatic stress, gauges), with contact between the soil particles on, under
/// `mpirun -np 2` and `-np 3`: the mirror images are held by the ranks that hold their
/// sources (and refreshed from them after each ghost exchange), the soil's current-position
/// layers are cut for the contact pairs, and the final state is the single-process run's bit
/// for bit. (Contact pairs across the ranks' cuts are tested in `contact.rs`.)
#[test]
fn mpi_symmetry_plane_and_contact_are_bitwise() {
    if mpi_bin().is_none() {
        return;
    }
    bitwise(
        "cases/buried_charge_half_space_2d.toml",
        &["output.vtk=false", "contact.enabled=true"],
        "60",
        "mpi_symmetry",
    );
}
