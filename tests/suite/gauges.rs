//! Gauges (`[[gauge]]`, `gauges.csv`): values against the exact Sod solution and a rigid
//! translation, bitwise the same for every thread count, across a restart and on two ranks,
//! and the case checks.

use crate::bad_input::run_text;
use crate::common::*;
use pdsph::exact::Riemann;
use pdsph::io::gauges::{read_gauges_csv, GaugesCsv};
use pdsph::run::{run_case, RunOptions};
use pdsph::Case;
use std::path::Path;

/// The shipped case `name` with `extra` TOML appended (gauges) and the `--set` overrides.
fn case_with(name: &str, extra: &str, sets: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join(name);
    let text = std::fs::read_to_string(path).unwrap() + extra;
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Case::from_str_with(name, &text, &sets).expect("case loads")
}

fn run_to(case: &Case, dir: &Path, opts: RunOptions) -> (pdsph::run::RunReport, GaugesCsv) {
    let opts = RunOptions {
        out: Some(dir.to_path_buf()),
        ..opts
    };
    let r = run_case(case, "case", &opts, &mut |_| {}).expect("run");
    (r, read_gauges_csv(&dir.join("gauges.csv")).unwrap())
}

/// A pressure gauge at x = 0.2 in the Sod tube (shipped resolution, sampled every step):
/// the shock arrives within 2 post-shock smoothing lengths of the exact arrival x/S
/// (measured: 0.37 h, 0.7 % late), and the pressure behind it is the exact p* = 0.30313
/// within 1 % (measured 0.16 %). The report's peak is the largest sample of the file.
#[test]
fn a_sod_gauge_records_the_shock_arrival_and_the_post_shock_pressure() {
    let x_g = 0.2;
    let gauge = format!(
        "\n[[gauge]]\nname = \"g\"\nposition = [{x_g}]\nfields = [\"pressure\", \"density\", \"vx\"]\n"
    );
    let c = case_with(
        "sod_1d.toml",
        &gauge,
        &["time.end=0.16", "output.vtk=false", "output.gauge_every=1"],
    );
    let dir = scratch("gauge-sod");
    let (rep, g) = run_to(&c, &dir, RunOptions::default());
    let ex = Riemann::new((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4);
    // the shock speed S from the Rankine–Hugoniot mass balance across it
    let (rho_s, u_s, p_s) = ex.sample(1.0); // x/t = 1 lies between the contact and the shock
    let shock = rho_s * u_s / (rho_s - 0.125);
    let t_exact = x_g / shock;
    let p = g.column("g.pressure").unwrap();
    let mid = 0.5 * (0.1 + p_s);
    let k = p.iter().position(|&v| v > mid).expect("the shock arrives");
    // linear interpolation of the crossing between the samples k − 1 and k
    let (t0, t1) = (g.times[k - 1], g.times[k]);
    let t_arr = t0 + (mid - p[k - 1]) / (p[k] - p[k - 1]) * (t1 - t0);
    // the post-shock smoothing length: η times the spacing 0.00625 compressed by ρ*/ρ_R
    let h = 1.3 * 0.00625 * 0.125 / rho_s;
    let lag = (t_arr - t_exact).abs() * shock / h;
    // the pressure behind the shock: the mean over the samples from 0.125 to 0.16 (the
    // contact reaches the gauge only at x/u* = 0.216)
    let behind: Vec<f64> = (0..p.len())
        .filter(|&i| g.times[i] >= 0.125)
        .map(|i| p[i])
        .collect();
    let p_mean = behind.iter().sum::<f64>() / behind.len() as f64;
    let err = (p_mean / p_s - 1.0).abs();
    eprintln!(
        "Sod gauge at x = {x_g}: shock at t = {t_arr:.5} (exact {t_exact:.5}, {lag:.2} h), p behind {p_mean:.5} (exact {p_s:.5}, {:.2} %)",
        100.0 * err
    );
    assert!(lag < 2.0, "arrival {t_arr} against {t_exact}: {lag} h");
    assert!(err < 0.01, "post-shock pressure {p_mean} against {p_s}");
    // before the shock the gauge reads the right state
    assert!((p[0] - 0.1).abs() < 1e-9, "{}", p[0]);
    // the peak reported is the file's largest pressure, with its time
    let pk = rep
        .gauges
        .iter()
        .find(|p| p.field.name() == "pressure")
        .unwrap();
    let (imax, vmax) = p
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |a, (i, &v)| if v > a.1 { (i, v) } else { a });
    assert_eq!((pk.value, pk.time), (vmax, g.times[imax]));
    // sampled at step 0 and every step to the last
    assert_eq!(g.steps[0], 0);
    assert_eq!(*g.steps.last().unwrap(), rep.steps);
    assert_eq!(g.steps.len() as u64, rep.steps + 1);
}

/// A block translating rigidly: a gauge that follows the material reports its particle's
/// own displacement and velocity (bitwise those of the final CSV's particle, and u = v t),
/// while a gauge fixed in space at the same point sees the block move past it.
#[test]
fn a_material_gauge_moves_with_its_particle_in_a_translating_block() {
    let text = r#"
version = 1
dimension = 2
[time]
dt = 5e-7
end = 5e-4
[output]
gauge_every = 7
vtk = false
[[material]]
name = "sand"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
[[region]]
material = "sand"
shape = "box"
min = [0.0, 0.0]
max = [0.02, 0.02]
spacing = 0.001
lattice = "cells"
velocity = [3.0, -2.0]
[[gauge]]
name = "m"
position = [0.0102, 0.0098]
fields = ["ux", "uy", "vx", "vy", "speed", "pressure"]
follow = "material"
[[gauge]]
name = "s"
position = [0.0102, 0.0098]
fields = ["ux", "vx"]
"#;
    let c = Case::from_str_with("block", text, &[]).unwrap();
    let dir = scratch("gauge-material");
    let csv = dir.join("final.csv");
    let (rep, g) = run_to(
        &c,
        &dir.join("out"),
        RunOptions {
            final_csv: Some(csv.clone()),
            ..Default::default()
        },
    );
    assert_eq!(rep.steps, 1000);
    // the particle nearest (0.0102, 0.0098) at t = 0: the cell centre (0.0105, 0.0095)
    let fin = std::fs::read_to_string(&csv).unwrap();
    let row: Vec<f64> = fin
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().unwrap())
                .collect::<Vec<f64>>()
        })
        .find(|r| {
            // X = x − u
            ((r[2] - r[12]) - 0.0105).abs() < 1e-12 && ((r[3] - r[13]) - 0.0095).abs() < 1e-12
        })
        .expect("the particle");
    let last = g.values.last().unwrap();
    let col = |n: &str| g.columns.iter().position(|c| c == n).unwrap();
    assert_eq!(last[col("m.ux")], row[12]);
    assert_eq!(last[col("m.uy")], row[13]);
    assert_eq!(last[col("m.vx")], row[5]);
    assert_eq!(last[col("m.vy")], row[6]);
    let t = *g.times.last().unwrap();
    assert!(
        (last[col("m.ux")] - 3.0 * t).abs() < 1e-12,
        "{}",
        last[col("m.ux")]
    );
    assert!((last[col("m.uy")] + 2.0 * t).abs() < 1e-12);
    assert!((last[col("m.speed")] - 13f64.sqrt()).abs() < 1e-12);
    assert!(
        last[col("m.pressure")].abs() < 1e-3,
        "no stress in a rigid motion"
    );
    for r in &g.values {
        assert_eq!(r[col("m.vx")], 3.0);
    }
    // the block has moved 1.5 mm past the fixed point: the nearest particle there is another,
    // with the same velocity and displacement (a rigid motion), and the point is still inside
    assert_eq!(last[col("s.vx")], 3.0);
    // samples at 0, 7, 14, …, 994 and the last step 1000
    assert_eq!(g.steps[1], 7);
    assert_eq!(&g.steps[g.steps.len() - 2..], &[994, 1000]);
}

/// The coupled 2D charge (coarse): a gas gauge, a soil gauge and a material gauge.
fn coupled() -> Case {
    case_with(
        "buried_charge_2d.toml",
        r#"
[[gauge]]
name = "gas"
position = [0.0, -0.015]
fields = ["pressure", "density", "vy", "sxx"]
[[gauge]]
name = "soil"
position = [0.008, -0.024]
fields = ["pressure", "syy", "sxy", "vy", "damage", "speed"]
[[gauge]]
name = "top"
position = [0.0, -0.006]
fields = ["uy", "vy", "pressure"]
follow = "material"
"#,
        &[
            "region.0.spacing=0.004",
            "output.vtk=false",
            "output.gauge_every=3",
            "output.interval=1e-6",
        ],
    )
}

/// gauges.csv of the coupled charge is bitwise the same at 1 and 2 threads, on the serial
/// backend, across a restart from a checkpoint, and on two ranks (LocalComm); it records
/// the blast (the gas gauge's pressure falls as the gas expands, the material gauge moves up).
#[test]
fn gauges_are_bitwise_the_same_for_threads_serial_restart_and_two_ranks() {
    let c = coupled();
    let dir = scratch("gauge-bitwise");
    let base = RunOptions {
        max_steps: Some(40),
        threads: Some(1),
        ..Default::default()
    };
    let (rep, g1) = run_to(&c, &dir.join("t1"), base.clone());
    assert_eq!(rep.steps, 40);
    let file = |d: &str| std::fs::read(dir.join(d).join("gauges.csv")).unwrap();
    let one = file("t1");
    let (_, g2) = run_to(
        &c,
        &dir.join("t2"),
        RunOptions {
            threads: Some(2),
            ..base.clone()
        },
    );
    assert_eq!(g2, g1);
    run_to(
        &c,
        &dir.join("serial"),
        RunOptions {
            serial: true,
            ..base.clone()
        },
    );
    assert!(file("t2") == one && file("serial") == one);
    // stopped at step 22 with a checkpoint at step 22, then restarted to step 40
    run_to(
        &c,
        &dir.join("re"),
        RunOptions {
            max_steps: Some(22),
            checkpoint_every: Some(11),
            ..base.clone()
        },
    );
    let (rep_re, _) = run_to(
        &c,
        &dir.join("re"),
        RunOptions {
            restart: Some(dir.join("re/checkpoint.ckpt")),
            ..base.clone()
        },
    );
    assert!(
        file("re") == one,
        "the restart's gauges.csv is the uninterrupted one"
    );
    assert_eq!(rep_re.gauges, rep.gauges, "peaks carried by the checkpoint");
    let out = dir.join("ranks");
    let reps = pdsph::dist::LocalComm::run(2, |comm| {
        let opts = RunOptions {
            out: Some(out.clone()),
            ..base.clone()
        };
        pdsph::dist::run_distributed(&c, "case", &opts, comm, &mut |_| {})
            .unwrap()
            .gauges
    });
    assert!(
        file("ranks") == one,
        "two ranks write the single-process file"
    );
    assert_eq!(reps[0], rep.gauges);
    assert_eq!(reps[1], rep.gauges);
    // samples at 0, 3, …, 39 and 40; the blast pushes the soil above the charge up
    assert_eq!(g1.steps.len(), 15);
    let uy = g1.column("top.uy").unwrap();
    let p = g1.column("gas.pressure").unwrap();
    assert!(uy[14] > 0.0, "{uy:?}");
    assert!(p[14] < p[0], "{p:?}");
    // a gas point's stress is −p δ
    assert_eq!(g1.column("gas.sxx").unwrap()[5], -p[5]);
}

/// A restart whose case records other gauges (accepted: gauges do not change the state)
/// starts a fresh gauges.csv at the restart step, and its values there are those the
/// uninterrupted run with these gauges records.
#[test]
fn a_restart_with_other_gauges_starts_a_fresh_file_at_the_restart() {
    let c = coupled();
    let dir = scratch("gauge-other");
    let base = RunOptions {
        max_steps: Some(30),
        threads: Some(1),
        ..Default::default()
    };
    let (_, whole) = run_to(&c, &dir.join("whole"), base.clone());
    let mut first = c.clone();
    first.gauges.truncate(1);
    run_to(
        &first,
        &dir.join("re"),
        RunOptions {
            max_steps: Some(10),
            checkpoint_every: Some(10),
            ..base.clone()
        },
    );
    let (_, g) = run_to(
        &c,
        &dir.join("re"),
        RunOptions {
            restart: Some(dir.join("re/checkpoint.ckpt")),
            ..base.clone()
        },
    );
    assert_eq!(g.columns, whole.columns);
    assert_eq!(g.steps, vec![10, 12, 15, 18, 21, 24, 27, 30]);
    // the restart is bitwise the uninterrupted run: the rows both have agree
    for (k, s) in g.steps.iter().enumerate() {
        if let Some(w) = whole.steps.iter().position(|x| x == s) {
            assert_eq!(g.values[k], whole.values[w], "step {s}");
        }
    }
}

/// Bad gauges are refused through the CLI with the file, the key and the reason.
#[test]
fn bad_gauges_are_refused_naming_the_key() {
    let base = r#"
version = 1
dimension = 2
[time]
dt = 1e-4
end = 1e-3
[[material]]
name = "gas"
model = "ideal_gas"
density = 1.0
energy = 1.0
[[region]]
material = "gas"
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.1]
spacing = 0.01
"#;
    let gauge = |name: &str, pos: &str, fields: &str| {
        format!("[[gauge]]\nname = \"{name}\"\nposition = {pos}\nfields = {fields}\n")
    };
    let cases = [
        (
            "gauge-field",
            gauge("a", "[0.05, 0.05]", "[\"presure\"]"),
            vec!["gauge", "presure", "pressure"],
        ),
        (
            "gauge-outside",
            gauge("a", "[0.05, 0.2]", "[\"pressure\"]"),
            vec!["gauge[0].position", "outside the model"],
        ),
        (
            "gauge-duplicate",
            gauge("a", "[0.05, 0.05]", "[\"pressure\"]") + &gauge("a", "[0.02, 0.05]", "[\"vx\"]"),
            vec!["gauge[1].name", "already the name of gauge[0]"],
        ),
        (
            "gauge-every",
            "[output]\ngauge_every = 0\n".to_string() + &gauge("a", "[0.05, 0.05]", "[\"vx\"]"),
            vec!["output.gauge_every", "≥ 1"],
        ),
        (
            "gauge-dimension",
            gauge("a", "[0.05]", "[\"vx\"]"),
            vec!["gauge[0].position", "2 finite components"],
        ),
        (
            "gauge-follow",
            gauge("a", "[0.05, 0.05]", "[\"vx\"]") + "follow = \"body\"\n",
            vec!["follow", "material"],
        ),
    ];
    for (name, extra, want) in cases {
        // [output] must come before the arrays of tables
        let text = if extra.starts_with("[output]") {
            let (o, g) = extra.split_at(extra.find("[[gauge]]").unwrap());
            base.replacen("[[material]]", &format!("{o}[[material]]"), 1) + g
        } else {
            format!("{base}{extra}")
        };
        let (code, err) = run_text(name, &text, &[]);
        assert_ne!(code, 0, "{name}: accepted");
        assert!(err.contains(&format!("{name}.toml")), "{name}: {err}");
        for w in want {
            assert!(err.contains(w), "{name}: no {w:?} in {err}");
        }
    }
}
