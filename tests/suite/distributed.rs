//! Distributed runs (ranks as threads of this process, `LocalComm`): the final state is
//! bitwise the single-process one for 2 and 3 ranks, global sums agree to round-off, and
//! particles migrate between ranks.

use crate::common::case;
use pdsph::dist::{Comm, DistOptions, DistSim, DistStats, LocalComm};
use pdsph::output::{final_csv_row, FINAL_CSV_HEADER};
use pdsph::{Case, Simulation, Summary};

fn serial<const D: usize>(name: &str, sets: &[&str], steps: u64) -> (String, Summary) {
    serial_case::<D>(&case(name, sets), name, steps)
}

/// The final CSV and the sums of the single-process run of `c` after `steps` steps.
fn serial_case<const D: usize>(c: &Case, name: &str, steps: u64) -> (String, Summary) {
    let mut sim: Simulation<f64, D> = Simulation::from_case(c, name).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    let mut rows: Vec<usize> = (0..sim.n_real()).collect();
    rows.sort_by_key(|&i| p.id[i]);
    let mut s = format!("{FINAL_CSV_HEADER}\n");
    for i in rows {
        s.push_str(&final_csv_row(&sim, i));
        s.push('\n');
    }
    (s, sim.summary())
}

fn distributed<const D: usize>(
    c: &Case,
    name: &str,
    steps: u64,
    ranks: usize,
    opts: DistOptions,
) -> (String, Summary, Vec<DistStats>) {
    let out = LocalComm::run(ranks, |comm| {
        assert_eq!(comm.size(), ranks);
        let mut d = DistSim::<f64, D>::from_case(comm, c, name, opts).unwrap();
        for _ in 0..steps {
            d.step().unwrap();
        }
        (d.final_csv(), d.summary(), d.stats)
    });
    let csv = out[0].0.clone().expect("rank 0 gathers");
    let sum = out[0].1;
    for o in &out {
        assert_eq!(o.1, sum, "every rank has the same global sums");
    }
    (csv, sum, out.into_iter().map(|o| o.2).collect())
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-12 * scale.max(a.abs()).max(1e-300)
}

fn assert_sums_agree(a: &Summary, b: &Summary) {
    let e = a.kinetic + a.internal + a.stored.abs() + a.dissipated;
    for (x, y, what) in [
        (a.kinetic, b.kinetic, "kinetic"),
        (a.internal, b.internal, "internal"),
        (a.stored, b.stored, "stored"),
        (a.dissipated, b.dissipated, "dissipated"),
        (a.max_speed, b.max_speed, "max speed"),
        (a.soil_extent, b.soil_extent, "soil extent"),
    ] {
        assert!(close(x, y, e.max(x.abs())), "{what}: {x:e} vs {y:e}");
    }
    // momentum is round-off itself: compare on the scale Σ m|v|
    for k in 0..3 {
        assert!(
            close(a.momentum[k], b.momentum[k], a.momentum_scale),
            "momentum {k}: {:e} vs {:e} (scale {:e})",
            a.momentum[k],
            b.momentum[k],
            a.momentum_scale
        );
    }
    for (x, y, what) in [
        (a.potential, b.potential, "potential"),
        (a.boundary_work, b.boundary_work, "boundary work"),
        (a.absorbed, b.absorbed, "absorbed"),
        (a.contact, b.contact, "contact"),
    ] {
        assert!(close(x, y, e.max(x.abs())), "{what}: {x:e} vs {y:e}");
    }
    assert_eq!(a.broken_bonds, b.broken_bonds);
    assert_eq!(a.free_particles, b.free_particles);
}

pub(crate) fn check<const D: usize>(
    name: &str,
    sets: &[&str],
    steps: u64,
    opts: DistOptions,
) -> Vec<DistStats> {
    // both ghost-layer schemes
    check_case::<D>(&case(name, sets), name, steps, opts, &[false, true]).1
}

/// Runs `c` for `steps` steps on one process and on 2 and 3 ranks with each ghost-layer
/// scheme of `thin` (true: thin layers) and asserts that the final state is bitwise the
/// single-process one and the sums agree to round-off; returns the single-process sums and
/// the ranks' counters.
pub(crate) fn check_case<const D: usize>(
    c: &Case,
    name: &str,
    steps: u64,
    opts: DistOptions,
    thin: &[bool],
) -> (Summary, Vec<DistStats>) {
    let (want, sum) = serial_case::<D>(c, name, steps);
    let mut stats = Vec::new();
    for &thin in thin {
        let opts = DistOptions { thin, ..opts };
        for ranks in [2, 3] {
            let (got, dsum, st) = distributed::<D>(c, name, steps, ranks, opts);
            assert!(
                got == want,
                "{name}, {ranks} ranks, thin layers {thin}: the final state differs from the single-process run"
            );
            assert_sums_agree(&sum, &dsum);
            stats.extend(st);
        }
    }
    (sum, stats)
}

/// The periodic Shepard filter (every 7 steps, so 40 steps hold five) on 2 and 3 ranks with
/// the thin ghost layers, on the 2D Sedov blast, whose rank cuts run through the moving gas:
/// the run is bitwise the single-process one. Around each filter the exchanger gives the
/// ghosts their owners' density (here it changes 52 to 106 of 505 to 606 ghosts' values, the
/// outer ones, whose own rows are cut by the layer; the own particles' sums do not reach
/// them on this run, so the bits would agree without it too, but no layer depth is assumed).
#[test]
fn sedov_with_the_shepard_filter_is_bitwise_the_single_process_run_on_2_and_3_ranks() {
    let c = case("sedov_2d.toml", &["sph.shepard_steps=7"]);
    let (_, st) = check_case::<2>(&c, "sedov_2d.toml", 40, DistOptions::default(), &[true]);
    assert!(st.iter().all(|s| s.ghosts > 0));
}

#[test]
fn sph_sedov_2d_is_bitwise_the_single_process_run_on_2_and_3_ranks() {
    let st = check::<2>("sedov_2d.toml", &[], 40, DistOptions::default());
    assert!(st.iter().all(|s| s.ghosts > 0));
}

#[test]
fn pd_buried_charge_with_bond_failure_across_ranks_is_bitwise() {
    // the charge straddles x = 0, where the 2-rank RCB cuts: bonds break across the cut
    let (_, sum) = serial::<2>("buried_charge_2d.toml", &[], 150);
    assert!(sum.broken_bonds > 0, "the test needs broken bonds");
    check::<2>("buried_charge_2d.toml", &[], 150, DistOptions::default());
}

#[test]
fn gas_migrates_between_ranks_and_stays_bitwise() {
    // the blast drifts across the RCB cuts (6 Δx in 60 steps) and a thin margin makes the
    // ghosts run out often: redistributions with migration, and with the RCB rebuilt at each
    // (rebalance threshold 1) so that the weighted rebuild is exercised too
    let opts = DistOptions {
        margin: 0.2,
        rebalance: 1.0,
        thin: false,
    };
    let st = check::<2>("sedov_2d.toml", &["region.0.velocity=[3.0, 0.0]"], 60, opts);
    assert!(st.iter().any(|s| s.rebalances > 0), "no rebalance: {st:?}");
    assert!(
        st.iter().any(|s| s.redistributions > 0),
        "no redistribution: {st:?}"
    );
    assert!(st.iter().any(|s| s.migrated > 0), "no migration: {st:?}");
}

#[test]
fn coupled_tnt_cube_is_bitwise_on_2_and_3_ranks() {
    // the graded cube (the main job: variable horizons, no bond geometry table) …
    check::<3>("tnt_cube.toml", &["charge=343"], 6, DistOptions::default());
    // … and the uniform lattice
    check::<3>(
        "tnt_cube_uniform.toml",
        &["charge=343"],
        6,
        DistOptions::default(),
    );
}

#[test]
fn paper_coupling_with_gas_in_the_families_is_bitwise() {
    check::<2>(
        "buried_charge_2d.toml",
        &["coupling=\"paper\""],
        60,
        DistOptions::default(),
    );
}

/// A distributed run that goes unstable stops on every rank with the diagnostic and keeps
/// the last good output, as a single-process run does: its frames, each rank's piece of the
/// failed state with a `failed.pvtu`, and the checkpoint of the last good frame, from which
/// a single-process restart runs on to the same diagnostic at the same step.
#[test]
fn unstable_distributed_run_keeps_the_last_good_frame_and_checkpoint() {
    use pdsph::run::{run_case, RunOptions};
    // the --set values of the single-process instability test
    let sets: Vec<&str> = crate::common::CFL_VIOLATING_RUN[2..]
        .iter()
        .step_by(2)
        .copied()
        .collect();
    let c = case("gas_ball_3d.toml", &sets);
    let dir = crate::common::scratch("dist-cfl");
    let opts = RunOptions {
        out: Some(dir.clone()),
        threads: Some(1),
        ..Default::default()
    };
    let errs = LocalComm::run(2, |comm| {
        pdsph::dist::run_distributed(&c, "gas_ball_3d.toml", &opts, comm, &mut |_| {})
            .err()
            .map(|e| (matches!(e, pdsph::Error::Unstable(_)), e.to_string()))
    });
    let step_of = |m: &str| {
        let at = m.find("at step ").expect("the diagnostic names the step") + 8;
        m[at..]
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .to_string()
    };
    let mut step = None;
    for e in &errs {
        let (unstable, m) = e.as_ref().expect("every rank stops");
        assert!(*unstable && m.contains("CFL violated at step"), "{m}");
        step.get_or_insert(step_of(m));
        assert_eq!(step.as_deref(), Some(step_of(m).as_str()), "{m}");
    }
    let frames = dir.join("frames");
    for f in [
        "frame_000000.pvtu",
        "failed.pvtu",
        "failed_r0.vtu",
        "failed_r1.vtu",
    ] {
        assert!(frames.join(f).exists(), "{f}");
    }
    let failed: usize = ["failed_r0.vtu", "failed_r1.vtu"]
        .iter()
        .map(|f| pdsph::io::read_vtu(&frames.join(f)).unwrap().points.len())
        .sum();
    let n = Simulation::<f64, 3>::from_case(&c, "gas_ball_3d.toml")
        .unwrap()
        .len();
    assert_eq!(failed, n, "the failed pieces hold every particle once");
    let ck = dir.join("checkpoint.ckpt");
    assert!(ck.exists(), "no checkpoint of the last good frame");
    let again = run_case(
        &c,
        "gas_ball_3d.toml",
        &RunOptions {
            out: Some(dir.join("again")),
            restart: Some(ck),
            ..Default::default()
        },
        &mut |_| {},
    );
    let m = again.expect_err("the restart stops again").to_string();
    assert!(m.contains("CFL violated at step"), "{m}");
    assert_eq!(step.as_deref(), Some(step_of(&m).as_str()), "{m}");
}

/// Ctrl-C (the run's stop flag) seen on one rank stops every rank after the same step with
/// the checkpoint written; a single-process restart from it ends bitwise where the
/// uninterrupted run ends.
#[test]
fn interrupted_distributed_run_checkpoints_and_the_restart_finishes_identically() {
    use pdsph::run::{run_case, RunOptions};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let name = "buried_charge_2d.toml";
    let c = case(name, &[]);
    let dir = crate::common::scratch("dist-stop");
    let whole = RunOptions {
        final_csv: Some(dir.join("whole.csv")),
        threads: Some(1),
        max_steps: Some(40),
        ..Default::default()
    };
    run_case(&c, name, &whole, &mut |_| {}).unwrap();
    let reports = LocalComm::run(2, |comm| {
        // each rank has its own flag, and rank 0 alone sees the signal, after step 15
        // (progress is reported after the step's checks), so every rank stops after step 16
        let stop = Arc::new(AtomicBool::new(false));
        let opts = RunOptions {
            out: Some(dir.join("stopped")),
            threads: Some(1),
            max_steps: Some(40),
            stop: Some(stop.clone()),
            ..Default::default()
        };
        let mut progress = |p: pdsph::run::Progress| {
            if p.step == 15 {
                stop.store(true, Ordering::Relaxed);
            }
        };
        let r = pdsph::dist::run_distributed(&c, name, &opts, comm, &mut progress).unwrap();
        (r.interrupted, r.steps)
    });
    assert_eq!(
        reports,
        vec![(true, 16), (true, 16)],
        "every rank stops after step 16"
    );
    let ck = dir.join("stopped/checkpoint.ckpt");
    assert!(ck.exists());
    let again = RunOptions {
        out: Some(dir.join("again")),
        final_csv: Some(dir.join("again.csv")),
        threads: Some(1),
        max_steps: Some(40),
        restart: Some(ck),
        ..Default::default()
    };
    let r = run_case(&c, name, &again, &mut |_| {}).unwrap();
    assert_eq!(r.steps, 40);
    assert!(
        std::fs::read(dir.join("whole.csv")).unwrap()
            == std::fs::read(dir.join("again.csv")).unwrap(),
        "the restarted run ends where the uninterrupted one does"
    );
}

/// The frames of a distributed run, its pieces written on each rank's writer thread (here
/// LZ4-compressed, with checkpoints in between): `series.pvd` names every frame's `.pvtu`,
/// each names one piece per rank, and the pieces together hold the single-process frame of
/// the same time, bitwise, particle by particle; `summary.csv` has a row per frame.
#[test]
fn distributed_frames_written_in_the_background_are_the_single_process_frames() {
    use pdsph::io::{read_vtu, Frame};
    use pdsph::run::{run_case, RunOptions};
    let name = "buried_charge_2d.toml";
    let c = case(
        name,
        &["output.interval=5e-7", "output.compression=\"lz4\""],
    );
    let dir = crate::common::scratch("dist-frames");
    let opts = |sub: &str| RunOptions {
        out: Some(dir.join(sub)),
        threads: Some(1),
        max_steps: Some(34),
        checkpoint_every: Some(15),
        ..Default::default()
    };
    run_case(&c, name, &opts("single"), &mut |_| {}).unwrap();
    let reports = LocalComm::run(2, |comm| {
        pdsph::dist::run_distributed(&c, name, &opts("ranks"), comm, &mut |_| {})
            .unwrap()
            .frames
    });
    // the frames at steps 0, 10, 20, 30 and the last one, 34
    assert_eq!(reports, vec![5, 5]);
    let listed = |sub: &str| -> Vec<String> {
        let pvd = std::fs::read_to_string(dir.join(sub).join("series.pvd")).unwrap();
        pvd.split("file=\"")
            .skip(1)
            .map(|x| x.split('"').next().unwrap().to_string())
            .collect()
    };
    let single = listed("single");
    let ranked = listed("ranks");
    assert_eq!(single.len(), 5);
    assert_eq!(ranked.len(), 5);
    // a frame's rows sorted by particle id
    let by_id = |f: &Frame| -> Vec<String> {
        let ids = match &f.fields.iter().find(|x| x.name == "id").unwrap().data {
            pdsph::io::FieldData::I32(v) => v.clone(),
            _ => panic!("id is Int32"),
        };
        let mut rows: Vec<(i32, String)> = (0..f.points.len())
            .map(|i| {
                let mut row = format!("{:?}", f.points[i]);
                for x in &f.fields {
                    let c = x.components;
                    let v = match &x.data {
                        pdsph::io::FieldData::F64(v) => format!("{:?}", &v[i * c..(i + 1) * c]),
                        pdsph::io::FieldData::F32(v) => format!("{:?}", &v[i * c..(i + 1) * c]),
                        pdsph::io::FieldData::I32(v) => format!("{:?}", &v[i * c..(i + 1) * c]),
                    };
                    row.push_str(&format!(" {}={v}", x.name));
                }
                (ids[i], row)
            })
            .collect();
        rows.sort_by_key(|r| r.0);
        rows.into_iter().map(|r| r.1).collect()
    };
    for (k, (s, r)) in single.iter().zip(&ranked).enumerate() {
        assert_eq!(*r, format!("frames/frame_{k:06}.pvtu"));
        let whole = read_vtu(&dir.join("single").join(s)).unwrap();
        let pvtu = std::fs::read_to_string(dir.join("ranks").join(r)).unwrap();
        let mut merged = Frame {
            time: whole.time,
            ..Default::default()
        };
        for rank in 0..2 {
            let piece = format!("frame_{k:06}_r{rank}.vtu");
            assert!(pvtu.contains(&format!("Source=\"{piece}\"")), "{pvtu}");
            let path = dir.join("ranks/frames").join(&piece);
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.contains("vtkLZ4DataCompressor"), "{piece}");
            let p = read_vtu(&path).unwrap();
            assert_eq!(p.time, whole.time, "{piece}");
            merged.points.extend(&p.points);
            if merged.fields.is_empty() {
                merged.fields = p.fields;
            } else {
                for (m, x) in merged.fields.iter_mut().zip(p.fields) {
                    match (&mut m.data, x.data) {
                        (pdsph::io::FieldData::F64(a), pdsph::io::FieldData::F64(b)) => a.extend(b),
                        (pdsph::io::FieldData::F32(a), pdsph::io::FieldData::F32(b)) => a.extend(b),
                        (pdsph::io::FieldData::I32(a), pdsph::io::FieldData::I32(b)) => a.extend(b),
                        _ => panic!("the pieces' arrays differ in type"),
                    }
                }
            }
        }
        assert_eq!(merged.points.len(), whole.points.len(), "frame {k}");
        assert!(by_id(&merged) == by_id(&whole), "frame {k} differs");
    }
    for sub in ["single", "ranks"] {
        let rows = std::fs::read_to_string(dir.join(sub).join("summary.csv"))
            .unwrap()
            .lines()
            .count();
        assert_eq!(rows, 1 + 5, "{sub}");
    }
}
