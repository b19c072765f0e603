//! Gravity, geostatic stress and boundaries: the absorbing layer's reflection, a geostatic
//! column at rest, free fall, a block pushed by a moving plate, bitwise runs (threads,
//! restart, ranks), and the refused inputs.

use crate::bad_input::expect_error;
use pdsph::{Case, Simulation, Summary};

fn case_of(text: &str) -> Case {
    Case::from_str_with("ground.toml", text, &[]).expect("case parses")
}

fn sim_of<const D: usize>(text: &str) -> Simulation<f64, D> {
    Simulation::from_case(&case_of(text), "ground.toml").expect("set-up")
}

const SOIL: &str = r#"
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
compaction_exponent = 0.0
viscosity_quadratic = 0.0
viscosity_linear = 0.0
"#;

/// A 1D elastic bar of length `len` centred at x = 0.1 m (Δx = 1 mm) with a velocity pulse
/// of 10 mm in the middle; `ends` is the boundary text.
fn bar_1d(len: f64, ends: &str) -> String {
    let (lo, hi) = (0.1 - 0.5 * len, 0.1 + 0.5 * len);
    format!(
        r#"version = 1
dimension = 1
[time]
dt = 1e-6
end = 1.0
cfl = 0.5
{SOIL}
[[region]]
material = "soil"
shape = "box"
min = [{lo}]
max = [{hi}]
spacing = 0.001
[[region]]
material = "soil"
shape = "box"
mode = "modify"
min = [0.095]
max = [0.105]
velocity = [0.1]
{ends}
"#
    )
}

/// The velocities of the soil particles by lattice index round(X/Δx) (Δx = `dx`) at the end
/// of `steps` steps of `text` (with `sets`), the pulse's energy (the initial kinetic energy)
/// and the final summary.
fn run_pulse<const D: usize>(
    dx: f64,
    text: &str,
    sets: &[String],
    steps: usize,
) -> (
    std::collections::HashMap<[i64; D], nalgebra::SVector<f64, D>>,
    f64,
    Summary,
) {
    let c = Case::from_str_with("ground.toml", text, sets).unwrap();
    let mut sim = Simulation::<f64, D>::from_case(&c, "ground.toml").unwrap();
    let e0 = sim.summary().kinetic;
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    let map = (0..sim.n_real())
        .map(|i| {
            let k: [i64; D] = std::array::from_fn(|a| (p.x0[i][a] / dx).round() as i64);
            (k, p.v[i])
        })
        .collect();
    (map, e0, sim.summary())
}

/// The reflected energy in the window `inside` (lattice indices) as a fraction of `e0`: the
/// wave energy (2 × kinetic) of the difference between the bounded run's velocities and the
/// reference run's, in which no reflection has arrived (the problem is linear, so the
/// difference is the reflected wave).
fn reflected<const D: usize>(
    dx: f64,
    bounded: &std::collections::HashMap<[i64; D], nalgebra::SVector<f64, D>>,
    reference: &std::collections::HashMap<[i64; D], nalgebra::SVector<f64, D>>,
    e0: f64,
    inside: impl Fn(&[i64; D]) -> bool,
) -> f64 {
    let m = 1900.0 * dx.powi(D as i32);
    let mut e = 0.0;
    for (k, v) in bounded {
        if inside(k) {
            let r = reference[k];
            e += 0.5 * m * (v - r).norm_squared();
        }
    }
    2.0 * e / e0
}

/// The reflected fraction in the window [0.02, 0.18] m of a 1D bar [0, 0.2] with `ends`,
/// after the pulse's halves have run to the ends and back to 0.1 ± 0.04 m (t = 0.74 ms,
/// c_p = 326 m/s), against a 1 m bar; and the bounded run's summary.
fn bar_1d_reflected(ends: &str, sets: &[String]) -> (f64, Summary) {
    let (long, e0, _) = run_pulse::<1>(0.001, &bar_1d(1.0, ""), &[], 740);
    let (short, _, s) = run_pulse::<1>(0.001, &bar_1d(0.2, ends), sets, 740);
    (
        reflected(0.001, &short, &long, e0, |k| (20..=180).contains(&k[0])),
        s,
    )
}

const LAYER_1D: &str = r#"[[boundary]]
kind = "absorbing"
faces = ["x-", "x+"]
thickness = 0.04
"#;

#[test]
fn absorbing_ends_of_a_1d_bar_take_the_pulse_a_free_end_reflects_it() {
    let (free, _) = bar_1d_reflected("", &[]);
    let (absorbed, s) = bar_1d_reflected(LAYER_1D, &[]);
    let tuned = [
        "boundary.0.power=1".to_string(),
        "boundary.0.strength=8".to_string(),
    ];
    let (absorbed_linear, _) = bar_1d_reflected(LAYER_1D, &tuned);
    eprintln!(
        "1D bar, reflected fraction: free ends {free:.4}, layer of 40 Δx (defaults) {absorbed:.4}, linear grading strength 8 {absorbed_linear:.4}; absorbed {:.6e} J, balance {:.3e}",
        s.absorbed,
        s.total_energy() / (s.kinetic + s.stored + s.absorbed) - 1.0
    );
    assert!(free > 0.9, "a free end reflects the pulse: {free}");
    assert!(absorbed < 0.06, "reflected fraction {absorbed}");
    assert!(
        absorbed_linear < 0.015,
        "reflected fraction {absorbed_linear}"
    );
    // the layer took most of the pulse
    let e0 = s.total_energy();
    assert!(s.absorbed > 0.8 * e0, "absorbed {} of {e0}", s.absorbed);
}

/// A 2D elastic plate [lo, hi]² (Δx = 2 mm) with a disc of radius 6 mm at (0.06, 0.06) m
/// moving at (0.1, 0.05) m/s: P and S waves meet the faces at every angle.
fn plate_2d(lo: f64, hi: f64, faces: &str) -> String {
    format!(
        r#"version = 1
dimension = 2
[time]
dt = 2e-6
end = 1.0
cfl = 0.5
{SOIL}
[[region]]
material = "soil"
shape = "box"
min = [{lo}, {lo}]
max = [{hi}, {hi}]
spacing = 0.002
[[region]]
material = "soil"
shape = "sphere"
mode = "modify"
center = [0.06, 0.06]
radius = 0.006
velocity = [0.1, 0.05]
{faces}
"#
    )
}

#[test]
fn absorbing_faces_of_a_2d_plate_take_oblique_p_and_s_waves() {
    // the P wave (326 m/s) has gone to the faces and back past the centre and the S wave
    // (174 m/s) has met the faces at t = 0.44 ms; the reference plate is three times as wide
    let steps = 220;
    let layer = r#"[[boundary]]
kind = "absorbing"
faces = ["x-", "x+", "y-", "y+"]
thickness = 0.02
"#;
    let (reference, e0, _) = run_pulse::<2>(0.002, &plate_2d(-0.12, 0.24, ""), &[], steps);
    let window = |k: &[i64; 2]| k.iter().all(|&a| (10..=50).contains(&a));
    let (free, _, _) = run_pulse::<2>(0.002, &plate_2d(0.0, 0.12, ""), &[], steps);
    let (bounded, _, s) = run_pulse::<2>(0.002, &plate_2d(0.0, 0.12, layer), &[], steps);
    let r_free = reflected(0.002, &free, &reference, e0, window);
    let r_abs = reflected(0.002, &bounded, &reference, e0, window);
    eprintln!("2D plate, reflected fraction: free faces {r_free:.4}, layer of 10 Δx {r_abs:.4}; absorbed {:.4e} of {:.4e} J", s.absorbed, s.total_energy());
    assert!(r_free > 0.05, "free faces reflect: {r_free}");
    assert!(r_abs < 0.25 * r_free, "layer {r_abs} against free {r_free}");
}

/// A 2D plane-strain sand column [0, 0.24] × [0, 0.4] m (Δx = 1 cm) under g = 9.81 m/s² down,
/// on a fixed base band of height `band` and with side bands of width `band` whose
/// `sides` components are held (`["x"]`: rollers); `region_extra` adds keys to the column's
/// region (e.g. its geostatic stress), `extra` further tables.
fn column(band: f64, sides: &str, region_extra: &str, extra: &str) -> String {
    let right = 0.24 - band;
    format!(
        r#"version = 1
dimension = 2
[time]
dt = 1e-5
end = 1.0
cfl = 0.5
[gravity]
g = [0.0, -9.81]
[[material]]
name = "sand"
model = "drucker_prager"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
cohesion = 5e3
friction_angle = 30.0
dilation_angle = 5.0
critical_stretch = 1.0
[[region]]
material = "sand"
shape = "box"
min = [0.0, 0.0]
max = [0.24, 0.4]
spacing = 0.01
{region_extra}
[[boundary]]
kind = "fixed"
shape = "box"
min = [-1.0, -1.0]
max = [1.0, {band}]
[[boundary]]
kind = "fixed"
shape = "box"
min = [-1.0, -1.0]
max = [{band}, 1.0]
components = {sides}
[[boundary]]
kind = "fixed"
shape = "box"
min = [{right}, -1.0]
max = [1.0, 1.0]
components = {sides}
{extra}
"#
    )
}

/// Over the free particles at least `band` from the base and the sides: the largest
/// |σ_yy − (−ρ g d)| below the top horizon (d ≥ 3.5 cm) and within it, the largest speed, and
/// the mean σ_yy at mid-depth (y = 0.2 m).
fn column_state(sim: &Simulation<f64, 2>, band: f64) -> [f64; 4] {
    let p = &sim.particles;
    let (mut deep, mut top, mut vmax, mut mid, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0, 0);
    for i in 0..sim.n_real() {
        let x = p.x0[i];
        if x[0] < band || x[0] > 0.24 - band || x[1] < band {
            continue;
        }
        vmax = vmax.max(p.v[i].norm());
        let (_, s) = sim.soil_state_of(i);
        let want = -1900.0 * 9.81 * (0.4 - x[1]);
        if x[1] < 0.365 {
            deep = deep.max((s[1] - want).abs());
        } else {
            top = top.max((s[1] - want).abs());
        }
        if (x[1] - 0.2).abs() < 1e-9 {
            mid += s[1];
            n += 1;
        }
    }
    [deep, top, vmax, mid / n as f64]
}

/// Runs `steps` steps, returning the largest of each [`column_state`] figure over them (the
/// last for the mid-depth stress) and the final summary.
fn column_run(text: &str, band: f64, steps: usize) -> ([f64; 4], Summary) {
    let mut sim = sim_of::<2>(text);
    let mut worst = column_state(&sim, band);
    for _ in 0..steps {
        sim.step().unwrap();
        let s = column_state(&sim, band);
        for k in 0..3 {
            worst[k] = worst[k].max(s[k]);
        }
        worst[3] = s[3];
    }
    (worst, sim.summary())
}

#[test]
fn a_geostatic_column_under_gravity_stays_at_rest_and_one_without_settles_to_it() {
    let rho_g_h = 1900.0 * 9.81 * 0.4;
    let c = (150e6 * (1.0 - 0.3) / ((1.0 + 0.3) * (1.0 - 2.0 * 0.3)) / 1900.0f64).sqrt();
    let v_scale = 9.81 * 0.4 / c; // the speed of a column released without its stress
                                  // 1230 steps: ten P-wave transits of the column; the base and side bands are 6 layers
                                  // (≥ 2δ: the free particles' family sums then meet no truncated family)
    let band = 0.055;
    let text = column(band, "[\"x\"]", "geostatic = { surface = 0.4 }", "");
    let (w, s) = column_run(&text, band, 1230);
    eprintln!(
        "geostatic column, over 10 transits: largest σ_yy error {:.3e} ρgH below the top horizon, {:.3e} ρgH within it; largest speed {:.3e} gH/c; balance {:.3e} of the stored energy",
        w[0] / rho_g_h,
        w[1] / rho_g_h,
        w[2] / v_scale,
        s.total_energy() / s.stored
    );
    assert!(w[0] < 0.06 * rho_g_h, "σ_yy error {} ρgH", w[0] / rho_g_h);
    assert!(w[1] < 0.05 * rho_g_h, "σ_yy error {} ρgH", w[1] / rho_g_h);
    assert!(
        w[2] < 0.05 * v_scale,
        "largest speed {} gH/c",
        w[2] / v_scale
    );
    assert!(s.total_energy().abs() < 1e-4 * s.stored.abs());
    // without the initial stress, and a uniform damping over the whole column (η = c/H):
    // after ten transits the column has settled to the geostatic profile
    let damped = r#"[[boundary]]
kind = "absorbing"
faces = ["y+"]
thickness = 0.4
power = 0.0
strength = 1.0
"#;
    let mut sim = sim_of::<2>(&column(band, "[\"x\"]", "", damped));
    for _ in 0..1230 {
        sim.step().unwrap();
    }
    let [deep, _, vmax, mid] = column_state(&sim, band);
    let want = -1900.0 * 9.81 * 0.2;
    let s = sim.summary();
    eprintln!(
        "column released without its stress, after 10 transits: σ_yy at mid-depth {:.4} of ρ g d, largest σ_yy error {:.3e} ρgH below the top horizon, largest speed {:.3e} gH/c; absorbed {:.4e} J, balance {:.3e} of the potential energy",
        mid / want,
        deep / rho_g_h,
        vmax / v_scale,
        s.absorbed,
        s.total_energy() / s.potential.abs()
    );
    assert!(
        (mid / want - 1.0).abs() < 0.03,
        "mid-depth σ_yy {mid} against {want}"
    );
    assert!(deep < 0.1 * rho_g_h, "σ_yy error {} ρgH", deep / rho_g_h);
    assert!(
        vmax < 0.01 * v_scale,
        "largest speed {} gH/c",
        vmax / v_scale
    );
    assert!(
        s.total_energy().abs() < 1e-3 * s.potential.abs(),
        "balance {}",
        s.total_energy()
    );
}

#[test]
fn an_unconstrained_block_falls_freely_with_kinetic_plus_potential_conserved() {
    let text = format!(
        r#"version = 1
dimension = 2
[time]
dt = 5e-6
end = 1.0
[gravity]
g = [3.0, -9.81]
{SOIL}
[[region]]
material = "soil"
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.1]
spacing = 0.01
"#
    );
    let mut sim = sim_of::<2>(&text);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let t = sim.time;
    let p = &sim.particles;
    for i in 0..p.len() {
        assert_eq!(p.u[i], p.u[0], "the block falls as one");
    }
    let want = [0.5 * 3.0 * t * t, -0.5 * 9.81 * t * t];
    for k in 0..2 {
        assert!(
            (p.u[0][k] - want[k]).abs() < 1e-12 * want[k].abs(),
            "u = {:?} against ½ g t² = {want:?}",
            p.u[0]
        );
        assert!((p.v[0][k] - [3.0, -9.81][k] * t).abs() < 1e-12 * (9.81 * t));
    }
    let s = sim.summary();
    assert!(s.kinetic > 0.0 && s.stored.abs() < 1e-20);
    assert!(
        (s.kinetic + s.potential).abs() < 1e-12 * s.kinetic,
        "kinetic {} + potential {}",
        s.kinetic,
        s.potential
    );
}

/// A 2D elastic block [0, 0.1] × [0, 0.05] (Δx = 5 mm) pushed along x by a plate (its 3
/// columns at x ≤ 12.5 mm) at 1 m/s.
fn pushed_block() -> String {
    format!(
        r#"version = 1
dimension = 2
[time]
dt = 5e-6
end = 1.0
cfl = 0.5
{SOIL}
[[region]]
material = "soil"
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.05]
spacing = 0.005
[[boundary]]
kind = "velocity"
shape = "box"
min = [-1.0, -1.0]
max = [0.0125, 1.0]
velocity = [1.0, 0.0]
material = "soil"
"#
    )
}

#[test]
fn a_plate_pushes_a_block_at_exactly_its_speed_and_the_balance_closes_with_its_work() {
    let mut sim = sim_of::<2>(&pushed_block());
    let e0 = sim.summary().total_energy();
    let plate: Vec<usize> = (0..sim.n_real())
        .filter(|&i| sim.particles.x0[i][0] < 0.0125)
        .collect();
    assert_eq!(plate.len(), 3 * 11);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        sim.step().unwrap();
        let s = sim.summary();
        worst = worst.max((s.total_energy() - e0).abs() / s.boundary_work);
        for &i in &plate {
            assert_eq!(sim.particles.v[i][0], 1.0);
            assert_eq!(sim.particles.v[i][1], 0.0);
        }
    }
    let t = sim.time;
    for &i in &plate {
        let u = sim.particles.u[i];
        assert!(
            (u[0] - t).abs() < 1e-12 && u[1] == 0.0,
            "plate displacement {u:?} at t = {t}"
        );
    }
    let s = sim.summary();
    eprintln!(
        "pushed block: boundary work {:.4e} J, kinetic {:.4e}, stored {:.4e}; largest |ΔE| {:.3e} of the boundary work",
        s.boundary_work, s.kinetic, s.stored, worst
    );
    assert!(s.boundary_work > 0.0 && s.stored > 0.0);
    assert!(worst < 0.01, "balance {worst}");
}

/// A case of every boundary at once: a geostatic sand block under gravity on a fixed base,
/// absorbing sides and a plate pressing into its top.
fn mixed() -> String {
    column(
        0.025,
        "[\"x\"]",
        "geostatic = { surface = 0.4 }",
        r#"[[boundary]]
kind = "absorbing"
faces = ["x-", "x+"]
thickness = 0.04
[[boundary]]
kind = "velocity"
shape = "box"
min = [0.10, 0.375]
max = [0.14, 0.5]
velocity = [0.0, -0.5]
"#,
    )
}

pub(crate) fn mixed_file(tag: &str) -> String {
    let dir = crate::common::scratch(&format!("ground-{tag}"));
    let path = dir.join("mixed.toml");
    std::fs::write(&path, mixed().replace("end = 1.0", "end = 3e-4")).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn boundaries_and_gravity_are_bitwise_on_threads_and_serial_and_across_a_restart() {
    crate::determinism::check_deterministic(&mixed_file("threads"), &[]);
    crate::robustness::restart_is_bitwise(&mixed_file("restart"), "3e-4", 13);
}

#[test]
fn boundaries_and_gravity_are_bitwise_on_two_ranks() {
    use pdsph::dist::{DistOptions, DistSim, LocalComm};
    use pdsph::output::{final_csv_row, FINAL_CSV_HEADER};
    let c = case_of(&mixed());
    let steps = 30;
    let mut sim = Simulation::<f64, 2>::from_case(&c, "ground.toml").unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    let mut rows: Vec<usize> = (0..p.len()).collect();
    rows.sort_by_key(|&i| p.id[i]);
    let mut want = format!("{FINAL_CSV_HEADER}\n");
    for i in rows {
        want.push_str(&final_csv_row(&sim, i));
        want.push('\n');
    }
    let sum = sim.summary();
    assert!(sum.boundary_work != 0.0 && sum.absorbed > 0.0 && sum.potential != 0.0);
    for thin in [false, true] {
        let out = LocalComm::run(2, |comm| {
            let (p, m, s) = Simulation::<f64, 2>::case_parts(&c, "ground.toml").unwrap();
            let opts = DistOptions {
                thin,
                ..Default::default()
            };
            let mut d = DistSim::new(comm, p, m, s, opts).unwrap();
            for _ in 0..steps {
                d.step().unwrap();
            }
            (d.final_csv(), d.summary())
        });
        assert!(
            out[0].0.as_deref() == Some(want.as_str()),
            "2 ranks (thin {thin}) differ from one"
        );
        let d = out[0].1;
        for (a, b, what) in [
            (sum.boundary_work, d.boundary_work, "boundary work"),
            (sum.absorbed, d.absorbed, "absorbed"),
            (sum.potential, d.potential, "potential"),
        ] {
            assert!((a - b).abs() <= 1e-12 * a.abs(), "{what}: {a:e} vs {b:e}");
        }
    }
}

const SAND_2D: &str = r#"version = 1
dimension = 2
[time]
dt = 1e-5
end = 1e-4
[gravity]
g = [0.0, -9.81]
[[material]]
name = "sand"
model = "drucker_prager"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
cohesion = 0.0
friction_angle = 30.0
dilation_angle = 5.0
[[region]]
material = "sand"
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.1]
spacing = 0.01
"#;

#[test]
fn bad_gravity_geostatic_and_boundary_keys_are_refused_naming_the_key() {
    let with = |extra: &str| format!("{SAND_2D}{extra}");
    let cases: &[(&str, String, &[&str])] = &[
        ("g_length", SAND_2D.replace("g = [0.0, -9.81]", "g = [0.0, 0.0, -9.81]"), &["gravity.g", "2 components"]),
        ("g_zero", SAND_2D.replace("g = [0.0, -9.81]", "g = [0.0, 0.0]"), &["gravity.g", "must not be zero"]),
        (
            "geo_no_gravity",
            SAND_2D.replace("[gravity]\ng = [0.0, -9.81]\n", "")
                .replace("spacing = 0.01\n", "spacing = 0.01\ngeostatic = { surface = 0.1 }\n"),
            &["region[0].geostatic", "needs [gravity]"],
        ),
        (
            "geo_k0",
            SAND_2D.replace("spacing = 0.01\n", "spacing = 0.01\ngeostatic = { surface = 0.1, k0 = -1.0 }\n"),
            &["region[0].geostatic.k0", "(0, 10]"],
        ),
        (
            "geo_yield",
            SAND_2D.replace("spacing = 0.01\n", "spacing = 0.01\ngeostatic = { surface = 0.1, k0 = 0.1 }\n"),
            &["region[0].geostatic", "outside the Drucker–Prager yield surface", "from depth 1.0000e-2 m"],
        ),
        (
            "empty_selection",
            with("[[boundary]]\nkind = \"fixed\"\nshape = \"box\"\nmin = [0.5, 0.5]\nmax = [0.6, 0.6]\n"),
            &["boundary[0].shape", "selects no particle"],
        ),
        (
            "thin_layer",
            with("[[boundary]]\nkind = \"absorbing\"\nfaces = [\"x+\"]\nthickness = 0.02\n"),
            &["boundary[0].thickness", "largest horizon"],
        ),
        (
            "bad_face",
            with("[[boundary]]\nkind = \"absorbing\"\nfaces = [\"z+\"]\nthickness = 0.05\n"),
            &["boundary[0].faces", "\"z+\"", "\"y+\""],
        ),
        (
            "no_velocity",
            with("[[boundary]]\nkind = \"velocity\"\nshape = \"box\"\nmin = [0.0, 0.0]\nmax = [0.1, 0.0]\n"),
            &["boundary[0].velocity", "required"],
        ),
        (
            "bad_component",
            with("[[boundary]]\nkind = \"fixed\"\nshape = \"box\"\nmin = [0.0, 0.0]\nmax = [0.1, 0.0]\ncomponents = [\"q\"]\n"),
            &["boundary[0].components", "\"q\""],
        ),
        (
            "bad_kind",
            with("[[boundary]]\nkind = \"sticky\"\n"),
            &["boundary[0].kind", "\"sticky\"", "\"absorbing\""],
        ),
        (
            "bad_strength",
            with("[[boundary]]\nkind = \"absorbing\"\nfaces = [\"x+\"]\nthickness = 0.05\nstrength = 0.0\n"),
            &["boundary[0].strength", "(0, 1000]"],
        ),
        (
            "faces_on_fixed",
            with("[[boundary]]\nkind = \"fixed\"\nshape = \"box\"\nmin = [0.0, 0.0]\nmax = [0.1, 0.0]\nfaces = [\"x+\"]\n"),
            &["boundary[0].faces", "applies to kind = \"absorbing\" only"],
        ),
        (
            "wrong_material",
            with("[[boundary]]\nkind = \"fixed\"\nshape = \"box\"\nmin = [0.0, 0.0]\nmax = [0.1, 0.0]\nmaterial = \"clay\"\n"),
            &["boundary[0].material", "\"clay\""],
        ),
    ];
    for (name, text, want) in cases {
        expect_error(name, text, &[], want);
    }
}

/// A 3D gas cube (ρ = 1 kg/m³, p = 10⁵ Pa, 6³ particles) under g, with `extra` tables.
fn gas_cube(extra: &str) -> String {
    format!(
        r#"version = 1
dimension = 3
[time]
dt = 2e-6
end = 1.0
[gravity]
g = [0.0, 2.0, -9.81]
[[material]]
name = "gas"
model = "ideal_gas"
density = 1.0
gamma = 1.4
pressure = 1e5
[[region]]
material = "gas"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.05, 0.05, 0.05]
spacing = 0.01
{extra}
"#
    )
}

#[test]
fn gravity_moves_the_centre_of_a_3d_gas_cube_and_a_held_gas_layer_stays() {
    // free: the SPH forces sum to zero, so the centre of mass falls as ½ g t²
    let mut sim = sim_of::<3>(&gas_cube(""));
    let com = |sim: &Simulation<f64, 3>| {
        let p = &sim.particles;
        let m: f64 = p.mass.iter().sum();
        (0..p.len()).fold(nalgebra::Vector3::zeros(), |c, i| {
            c + p.u[i] * (p.mass[i] / m)
        })
    };
    for _ in 0..50 {
        sim.step().unwrap();
    }
    let t = sim.time;
    let c = com(&sim);
    let want = nalgebra::Vector3::new(0.0, 2.0, -9.81) * (0.5 * t * t);
    assert!(
        (c - want).norm() < 1e-7 * want.norm(),
        "centre of mass {c:?} against {want:?}"
    );
    // held: the bottom layer of gas does not move, and the layer's work is zero
    let held = r#"[[boundary]]
kind = "fixed"
shape = "box"
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 0.005]
material = "gas"
"#;
    let mut sim = sim_of::<3>(&gas_cube(held));
    for _ in 0..50 {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    let bottom: Vec<usize> = (0..p.len()).filter(|&i| p.x0[i][2] < 0.005).collect();
    assert_eq!(bottom.len(), 36);
    for &i in &bottom {
        assert_eq!(p.u[i], nalgebra::Vector3::zeros());
    }
    assert!((0..p.len()).any(|i| p.u[i].norm() > 0.0));
    assert_eq!(sim.summary().boundary_work, 0.0);
}
