//! Bad input: a one-line error naming the file and the key, a non-zero exit, no panic.

use crate::common::*;
use std::process::Command;

const GOOD: &str = r#"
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

/// Runs `pdsph run` on the given text; returns (exit code, stderr).
pub(crate) fn run_text(name: &str, text: &str, extra: &[&str]) -> (i32, String) {
    let dir = scratch(&format!("bad-{name}"));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let out = Command::new(bin())
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(dir.join("out"))
        .args(extra)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "{name}: panicked: {err}");
    (out.status.code().unwrap_or(-1), err)
}

pub(crate) fn expect_error(name: &str, text: &str, extra: &[&str], must_contain: &[&str]) {
    let (code, err) = run_text(name, text, extra);
    assert_ne!(code, 0, "{name}: exit code 0");
    let line = err
        .lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_else(|| panic!("{name}: no error line in {err}"));
    assert!(
        line.contains(&format!("{name}.toml")),
        "{name}: file not named in {line:?}"
    );
    for m in must_contain {
        assert!(line.contains(m), "{name}: {m:?} not in {line:?}");
    }
}

#[test]
fn the_good_case_runs() {
    let (code, err) = run_text("good", GOOD, &[]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn malformed_toml_is_reported() {
    expect_error(
        "malformed",
        &GOOD.replace("dt = 1e-4", "dt = = 1e-4"),
        &[],
        &["dt"],
    );
}

#[test]
fn unknown_key_is_reported() {
    expect_error(
        "unknown",
        &GOOD.replace("end = 1e-3", "end = 1e-3\nendd = 2"),
        &[],
        &["endd"],
    );
}

#[test]
fn zero_spacing_is_reported() {
    expect_error(
        "zero_spacing",
        &GOOD.replace("spacing = 0.01", "spacing = 0.0"),
        &[],
        &["region[0].spacing", "> 0"],
    );
}

#[test]
fn negative_spacing_is_reported() {
    expect_error(
        "neg_spacing",
        &GOOD.replace("spacing = 0.01", "spacing = -0.01"),
        &[],
        &["region[0].spacing"],
    );
}

#[test]
fn empty_region_is_reported() {
    expect_error(
        "empty_region",
        &GOOD.replace(
            "max = [0.1, 0.1]",
            "max = [0.005, 0.005]\nlattice = \"cells\"",
        ),
        &[],
        &["region[0]", "empty"],
    );
}

#[test]
fn dt_above_the_cfl_limit_is_reported() {
    expect_error(
        "cfl",
        &GOOD.replace("dt = 1e-4", "dt = 1e-1"),
        &[],
        &["time.dt", "CFL"],
    );
}

/// With the artificial conductivity the initial limit can be its 2C/D_A (the hot core of the
/// 3D Sedov blast at Δx = 1/48: 7.0e-5 s there, below C h/(c + |v|) ≈ 1.1e-4 s and the case's
/// dt of 2e-4 s): the message names that bound.
#[test]
fn dt_above_the_conductivity_s_bound_is_reported_as_that_bound() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/sedov_3d.toml"))
        .unwrap()
        .replace("adapt_dt = true", "adapt_dt = false")
        .replace(
            "spacing = 0.03333333333333333",
            "spacing = 0.020833333333333332",
        )
        .replace("radius = 0.05", "radius = 0.03125")
        .replace("min = [-0.5, -0.5, -0.5]", "min = [-0.42, -0.42, -0.42]")
        .replace("max = [0.5, 0.5, 0.5]", "max = [0.42, 0.42, 0.42]");
    expect_error(
        "conduction_cfl",
        &text,
        &[],
        &["time.dt", "CFL limit", "artificial conductivity's 2C/D_A"],
    );
}

#[test]
fn missing_case_file_is_reported() {
    let out = Command::new(bin())
        .args(["run", "no/such/case.toml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("no/such/case.toml") && err.contains("cannot read"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn bad_override_is_reported() {
    expect_error("bad_set", GOOD, &["--set", "time.dt=-1"], &["time.dt"]);
    expect_error("bad_set_key", GOOD, &["--set", "time.foo=1"], &["foo"]);
}

#[test]
fn wrong_vector_length_is_reported() {
    expect_error(
        "veclen",
        &GOOD.replace("max = [0.1, 0.1]", "max = [0.1, 0.1, 0.1]"),
        &[],
        &["region[0].max", "2 components"],
    );
}

#[test]
fn charge_alias_selects_the_tnt_charge_and_a_non_cube_count_is_rejected() {
    // `--set charge=N` is the uniform cube's alias for region.1.particles
    let c = pdsph::Case::from_str_with(
        "tnt_cube_uniform.toml",
        pdsph::UNIFORM_CASE_TEXT,
        &["charge=1331".to_string()],
    )
    .unwrap();
    assert_eq!(c.regions[1].particles, Some(1331));
    // and the graded cube's choice of count and side together
    let c = pdsph::Case::from_str_with(
        "tnt_cube.toml",
        pdsph::DEFAULT_CASE_TEXT,
        &["charge=1331".to_string()],
    )
    .unwrap();
    let g = c.regions[0].grading.as_ref().unwrap();
    assert_eq!((g.core_nodes, g.outer_intervals), (11, Some(10)));
    assert_eq!(g.core_min, vec![-0.003; 3]);
    assert_eq!(c.regions[1].max, Some(vec![0.003; 3]));
    let err = pdsph::Case::from_str_with(
        "tnt_cube.toml",
        pdsph::DEFAULT_CASE_TEXT,
        &["charge=1000".to_string()],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("charge") && err.contains("1331, 3375, 343"),
        "{err}"
    );
    let text = format!(
        "{GOOD}[[region]]\nmaterial = \"gas\"\nshape = \"box\"\nparticles = 50\nspacing = 0.01\ncenter = [0.05, 0.05]\n"
    );
    expect_error(
        "particles_not_square",
        &text,
        &[],
        &["region[1].particles", "50", "perfect square"],
    );
    let text = format!("{GOOD}[aliases]\n\"a.b\" = \"time.end\"\n");
    expect_error("alias_with_dot", &text, &[], &["aliases.a.b"]);
}

#[test]
fn a_key_of_the_other_model_is_reported() {
    // a soil key on a gas material would otherwise be silently ignored
    expect_error(
        "soil_key_on_gas",
        GOOD,
        &["--set", "material.0.stabilisation=1.0"],
        &["material[0].stabilisation", "soil model"],
    );
}

/// A graded box is checked like any other region: a core outside the box, a missing or
/// doubled outer rule, and `spacing` beside `grading` are refused naming the key; a 1D soil
/// with the zero-energy-mode stabilisation (defined for 2D and 3D only) is refused rather
/// than stopping the run.
#[test]
fn bad_gradings_and_1d_stabilisation_are_reported() {
    let graded = |g: &str| {
        GOOD.replace(
            "spacing = 0.01",
            &format!("grading = {{ core_min = [0.02, 0.02], core_max = [0.06, 0.06], core_nodes = 5, {g} }}"),
        )
    };
    // the good one runs
    let (code, err) = run_text("graded_ok", &graded("outer_intervals = 3"), &[]);
    assert_eq!(code, 0, "{err}");
    expect_error(
        "grading_outside",
        &graded("outer_intervals = 3").replace("core_max = [0.06, 0.06]", "core_max = [0.06, 0.2]"),
        &[],
        &["region[0].grading.core_min", "inside the box"],
    );
    expect_error(
        "grading_two_rules",
        &graded("outer_intervals = 3, ratio = 1.1"),
        &[],
        &["region[0].grading.outer_intervals", "exactly one"],
    );
    expect_error(
        "grading_ratio",
        &graded("ratio = 2.5"),
        &[],
        &["region[0].grading.ratio", "[1, 2]"],
    );
    expect_error(
        "grading_and_spacing",
        &graded("outer_intervals = 3").replace("[[region]]", "[[region]]\nspacing = 0.01"),
        &[],
        &["region[0].spacing", "grading"],
    );
    let soil_1d = r#"
version = 1
dimension = 1
[time]
dt = 1e-7
end = 1e-6
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
stabilisation = 0.5
[[region]]
material = "soil"
shape = "box"
min = [0.0]
max = [0.01]
spacing = 0.001
"#;
    expect_error(
        "stabilisation_1d",
        soil_1d,
        &[],
        &["material[0].stabilisation", "dimension 2 or 3"],
    );
}

/// A case too large for the machine is refused before anything is allocated, with its
/// estimate and the memory available (a 1 m cube of soil at 2.5 mm: 6.4·10⁷ particles,
/// ≈ 250 GB; the 2·10⁸ particle limit alone would let it through).
#[test]
fn a_case_too_large_for_the_memory_is_refused_with_its_estimate() {
    if pdsph::case::memory::available_bytes().is_none_or(|a| a > 2e11) {
        return; // no MemAvailable, or a machine where such a case fits
    }
    let text = r#"
version = 1
dimension = 3
[time]
dt = 1e-7
end = 1e-6
[[material]]
name = "sand"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
[[region]]
material = "sand"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [1.0, 1.0, 1.0]
spacing = 0.0025
"#;
    expect_error(
        "too_large",
        text,
        &[],
        &["region[0].spacing", "GB", "memory available", "6.4"],
    );
}

#[test]
fn a_non_finite_radial_velocity_is_reported() {
    expect_error(
        "radial_nan",
        &format!("{GOOD}radial_velocity = nan\n"),
        &[],
        &["region[0].radial_velocity", "must be finite"],
    );
}

#[test]
fn bad_artificial_conductivity_is_reported() {
    for v in ["-0.5", "5.0", "nan"] {
        expect_error(
            "bad_conductivity",
            GOOD,
            &["--set", &format!("sph.conductivity={v}")],
            &["sph.conductivity", "[0, 4]"],
        );
    }
    expect_error(
        "bad_conductivity_signal",
        GOOD,
        &["--set", "sph.conductivity_signal=\"entropy\""],
        &["conductivity_signal"],
    );
}

#[test]
fn bad_viscosity_switch_settings_are_reported() {
    const MM: &str = "sph.viscosity_switch=\"morris_monaghan\"";
    for (set, want) in [
        (
            "sph.alpha_min=1.5",
            &["sph.alpha_min", "[0, sph.alpha = 1]"][..],
        ),
        (
            "sph.alpha_min=-0.1",
            &["sph.alpha_min", "[0, sph.alpha = 1]"][..],
        ),
        ("sph.switch_decay=0", &["sph.switch_decay", "(0, 1]"][..]),
        ("sph.alpha=0", &["sph.alpha", "α_max"][..]),
    ] {
        expect_error("bad_switch", GOOD, &["--set", MM, "--set", set], want);
    }
    expect_error(
        "bad_switch_kind",
        GOOD,
        &["--set", "sph.viscosity_switch=\"cullen\""],
        &["viscosity_switch"],
    );
}

#[test]
fn an_unknown_initial_density_is_reported_with_the_choices() {
    expect_error(
        "bad_initial_density",
        GOOD,
        &["--set", "sph.initial_density=\"summed\""],
        &["initial_density", "summed", "given", "shepard"],
    );
}

#[test]
fn a_bad_shepard_filter_interval_is_reported_with_its_range_and_refused_on_ranks() {
    expect_error(
        "bad_shepard_steps",
        GOOD,
        &["--set", "sph.shepard_steps=2000000"],
        &["sph.shepard_steps", "2000000", "[0, 1000000]"],
    );
    expect_error(
        "negative_shepard_steps",
        GOOD,
        &["--set", "sph.shepard_steps=-3"],
        &["shepard_steps"],
    );
    // on ranks the filter needs the thin ghost layers (their exchanger refreshes the
    // neighbours' densities around it); the deep layers are refused, naming both keys
    let c = crate::common::case(
        "sod_1d.toml",
        &["sph.shepard_steps=10", "parallel.layers=\"deep\""],
    );
    let opts = pdsph::run::RunOptions {
        out: Some(crate::common::scratch("shepard-ranks")),
        threads: Some(1),
        ..Default::default()
    };
    let errs = pdsph::dist::LocalComm::run(2, |comm| {
        pdsph::dist::run_distributed(&c, "sod_1d.toml", &opts, comm, &mut |_| {})
            .err()
            .map(|e| e.to_string())
    });
    for e in errs {
        let e = e.expect("refused");
        assert!(
            e.contains("sod_1d.toml")
                && e.contains("parallel.layers")
                && e.contains("sph.shepard_steps")
                && e.contains("\"thin\""),
            "{e}"
        );
    }
    // the library's distributed simulation refuses it too
    let deep = pdsph::dist::DistOptions {
        thin: false,
        ..Default::default()
    };
    let errs = pdsph::dist::LocalComm::run(2, |comm| {
        pdsph::dist::DistSim::<f64, 1>::from_case(comm, &c, "sod_1d.toml", deep)
            .err()
            .map(|e| e.to_string())
    });
    for e in errs {
        let e = e.expect("refused");
        assert!(
            e.contains("sph.shepard_steps") && e.contains("thin ghost layers"),
            "{e}"
        );
    }
}
