//! Peridynamic soil through the whole solver (docs/method.md §3): P-wave speed, objectivity of the
//! stress update under a prescribed rigid rotation, viscous dissipation, compaction under the
//! TNT gas, bond failure of a bar pulled apart, bad soil input through the CLI, the soil
//! columns of `--final-csv`, and the three shipped soil cases.

use crate::bad_input::expect_error;
use crate::common::*;
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use pdsph::linalg::{pad3, Vector};
use pdsph::{Case, Kind, Simulation};
use std::process::Command;

/// The P-wave speed √((K + 4G/3)/ρ) of the test soil (E = 150 MPa, ν = 0.3, ρ = 1900).
fn p_wave_speed() -> f64 {
    let (e, nu, rho): (f64, f64, f64) = (150e6, 0.3, 1900.0);
    let m = e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    (m / rho).sqrt()
}

fn sim_of<const D: usize>(text: &str, name: &str) -> Simulation<f64, D> {
    let case = Case::from_str_with(name, text, &[]).expect("case parses");
    Simulation::from_case(&case, name).expect("set-up")
}

/// Runs `sim` to `end` and returns the speed of the front along the line y = z = 0 fitted
/// through the stations `xs` (m): at each station (the particle nearest to (x_s, 0, 0)) the
/// arrival time is the first time v_x reaches half of the plateau [`PLATEAU`] behind the
/// front, linearly interpolated between steps; the speed is 1/slope of the least-squares line
/// t(X) through the stations' X. (Half the plateau, not half the local peak: dispersion makes
/// the front overshoot by a growing amount, which would bias a peak-relative level late.)
fn front_speed<const D: usize>(mut sim: Simulation<f64, D>, xs: &[f64], end: f64) -> f64 {
    let half = 0.5 * PLATEAU;
    let p = &sim.particles;
    // the particle nearest to (x_s, 0, 0); its own X is used in the fit
    let dist = |i: usize, x: f64| {
        (p.x0[i][0] - x).powi(2) + (1..D).map(|k| p.x0[i][k].powi(2)).sum::<f64>()
    };
    let station: Vec<usize> = xs
        .iter()
        .map(|&x| {
            (0..sim.n_real())
                .min_by(|&a, &b| dist(a, x).total_cmp(&dist(b, x)))
                .unwrap()
        })
        .collect();
    let xs: Vec<f64> = station.iter().map(|&i| p.x0[i][0]).collect();
    let mut hist: Vec<Vec<(f64, f64)>> = vec![vec![(0.0, 0.0)]; xs.len()];
    sim.run_until(end, |s| {
        for (k, &i) in station.iter().enumerate() {
            hist[k].push((s.time, s.particles.v[i][0]));
        }
        Ok(())
    })
    .unwrap();
    pdsph::exact::front_speed(&xs, &hist, half).expect("the front arrives")
}

/// The particle velocity behind the front: the driven layer (0.1 m/s) and the rest have the
/// same impedance, so the interface moves at half the layer's velocity.
const PLATEAU: f64 = 0.05;

const STATIONS: [f64; 5] = [0.008, 0.012, 0.016, 0.020, 0.024];

/// 3D: `cases/pd_wave_bar_3d.toml` (a 40 × 20 × 20 mm elastic slab, the 4 mm at x = 0 given
/// v_x = 0.1 m/s) at Δx = 1.5 mm and 1 mm (as shipped; at 2 mm the 4 mm pulse is not resolved
/// and decays below half its plateau). Measured: the front speed on the
/// central axis between x = 8 and 24 mm (where the front is still locally uniaxial) against
/// √((K + 4G/3)/ρ) = 326.0 m/s: within 5 % at Δx = 1 mm, and closer than at Δx = 2 mm.
#[test]
fn p_wave_speed_3d_within_5_percent_and_converging() {
    let c = p_wave_speed();
    let mut errs = Vec::new();
    for (dx, dt) in [(0.0015, 1.5e-6), (0.001, 1e-6)] {
        let sets = [format!("region.0.spacing={dx}"), format!("time.dt={dt}")];
        let sim = sim::<3>("pd_wave_bar_3d.toml", &[&sets[0], &sets[1]]);
        let end = sim.settings.end;
        let speed = front_speed(sim, &STATIONS, end);
        let err = speed / c - 1.0;
        eprintln!(
            "3D P-wave: Δx = {dx}: front speed {speed:.2} m/s vs {c:.2} m/s: error {:+.2} %",
            100.0 * err
        );
        errs.push(err.abs());
    }
    assert!(
        errs[1] < 0.05,
        "3D P-wave error {:.3} at Δx = 1 mm",
        errs[1]
    );
    assert!(errs[1] < errs[0], "3D P-wave error does not fall: {errs:?}");
}

/// The undamped elastic soil of the wave tests (ρ⁰ = 1900 kg/m³, E = 150 MPa, ν = 0.3, no
/// compaction, no viscosity), as a `[[material]]` table.
const ELASTIC_SOIL: &str = r#"[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
compaction_exponent = 0.0
viscosity_quadratic = 0.0
viscosity_linear = 0.0"#;

/// A plane-strain elastic block x ∈ [0, 40] mm, y ∈ [−20, 20] mm, the layer x ≤ 3.5 mm given
/// v_x = 0.1 m/s.
fn slab_2d(dx: f64) -> String {
    format!(
        r#"
version = 1
dimension = 2
[time]
dt = {dt:e}
end = 9e-5
cfl = 0.5
{ELASTIC_SOIL}
[[region]]
material = "soil"
shape = "box"
min = [0.0, -0.02]
max = [0.04, 0.02]
spacing = {dx:e}
[[region]]
material = "soil"
shape = "box"
mode = "modify"
min = [0.0, -0.02]
max = [0.0035, 0.02]
velocity = [0.1, 0.0]
"#,
        dt = dx * 1e-3
    )
}

/// 2D (plane strain, ε_zz = 0): the P-wave modulus and hence the speed of a uniaxial-strain
/// front are those of 3D, √((K + 4G/3)/ρ). Measured as in 3D on a 40 × 40 mm block at
/// Δx = 1.5, 1 and 0.5 mm; within 5 % at 1 mm and 0.5 mm, the error falling with Δx.
#[test]
fn p_wave_speed_2d_plane_strain_within_5_percent_and_converging() {
    let c = p_wave_speed();
    let mut errs = Vec::new();
    for dx in [0.0015, 0.001, 0.0005] {
        let sim = sim_of::<2>(&slab_2d(dx), "slab_2d");
        let speed = front_speed(sim, &STATIONS, 9e-5);
        let err = speed / c - 1.0;
        eprintln!(
            "2D P-wave: Δx = {dx}: front speed {speed:.2} m/s vs {c:.2} m/s: error {:+.2} %",
            100.0 * err
        );
        errs.push(err.abs());
    }
    assert!(
        errs[1] < 0.05 && errs[2] < 0.05,
        "2D P-wave errors {errs:?}"
    );
    assert!(
        errs[2] < errs[1] && errs[1] < errs[0],
        "2D P-wave error does not fall: {errs:?}"
    );
}

/// A pre-stressed elastic block (`initial_stress` with shear) driven through a rigid rotation
/// about `axis` by prescribing u = (R(θ_n) − I) X at every step and running the soil update
/// (`PdState::begin_step` + `update`, as `Simulation::step` does). Returns the largest
/// |σ − R σ₀ Rᵀ| over all components and all particles, relative to max |σ₀|.
fn rotated_stress_error<const D: usize>(axis: Vector3<f64>, s0: [f64; 6], steps: usize) -> f64 {
    let (lo, hi) = ("0.0", "0.006");
    let b = |x: &str| vec![x; D].join(", ");
    let text = format!(
        r#"
version = 1
dimension = {D}
[time]
dt = 1e-7
end = 1e-5
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
initial_stress = {s0:?}
[[region]]
material = "soil"
shape = "box"
min = [{}]
max = [{}]
spacing = 0.001
"#,
        b(lo),
        b(hi)
    );
    let mut sim = sim_of::<D>(&text, "objectivity");
    let n = sim.len();
    let x0: Vec<Vector3<f64>> = (0..n).map(|i| pad3(&sim.particles.x0[i]).into()).collect();
    let eta = sim.settings.sph.eta;
    let axis = Unit::new_normalize(axis);
    let dtheta = 70f64.to_radians() / steps as f64;
    let sigma0 = Matrix3::new(
        s0[0], s0[3], s0[5], s0[3], s0[1], s0[4], s0[5], s0[4], s0[2],
    );
    let to_d = |w: Vector3<f64>| Vector::<f64, D>::from_fn(|k, _| w[k]);
    let mut r = Matrix3::identity();
    for step in 1..=steps {
        r = Rotation3::from_axis_angle(&axis, step as f64 * dtheta).into_inner();
        let pd = sim.pd.as_mut().unwrap();
        pd.begin_step(&sim.particles.u);
        for (u, x0) in sim.particles.u.iter_mut().zip(&x0) {
            *u = to_d(r * x0 - x0);
        }
        pd.update(&mut sim.particles, 1e-7, eta);
    }
    let expect = r * sigma0 * r.transpose();
    let scale = sigma0.amax();
    let pd = sim.pd.as_ref().unwrap();
    (0..n)
        .map(|i| (pd.state[i].stress - expect).amax() / scale)
        .fold(0.0, f64::max)
}

/// Objectivity through the solver: after 200 steps of a prescribed rigid rotation by 70° in
/// total (0.35° a step), the whole Cauchy tensor at every particle equals R σ₀ Rᵀ to 1e-10
/// relative: in 3D about the axis (1, 2, 3)/√14 with all six components non-zero, and in 2D
/// about z with σ_xy and σ_zz. (The misprinted Eq. (50), Ωᵀ σ Ω, misses by O(1).)
#[test]
fn rigid_rotation_rotates_the_whole_prestress_tensor() {
    let e3 = rotated_stress_error::<3>(
        Vector3::new(1.0, 2.0, 3.0),
        [-1.0e5, -2.0e5, -1.5e5, 4.0e4, -2.5e4, 3.0e4],
        200,
    );
    let e2 = rotated_stress_error::<2>(
        Vector3::new(0.0, 0.0, 1.0),
        [-1.0e5, -2.0e5, -1.5e5, 4.0e4, 0.0, 0.0],
        200,
    );
    eprintln!("objectivity: max |σ − R σ₀ Rᵀ| / max |σ₀| = {e3:.2e} (3D), {e2:.2e} (2D)");
    assert!(e3 < 1e-10, "3D rotated stress error {e3:e}");
    assert!(e2 < 1e-10, "2D rotated stress error {e2:e}");
}

/// Two halves of a plane-strain elastic block driven into each other at ±5 m/s
/// (x ∈ [−20, 20] mm, y ∈ [−10, 10] mm, Δx = 1 mm, compaction off).
fn collision_2d(cq: f64, cl: f64) -> String {
    format!(
        r#"
version = 1
dimension = 2
[time]
dt = 2e-7
end = 6e-5
cfl = 0.5
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
compaction_exponent = 0.0
viscosity_quadratic = {cq:e}
viscosity_linear = {cl:e}
[[region]]
material = "soil"
shape = "box"
min = [-0.02, -0.01]
max = [0.02, 0.01]
spacing = 0.001
lattice = "cells"
velocity = [-5.0, 0.0]
[[region]]
material = "soil"
shape = "box"
mode = "modify"
min = [-0.02, -0.01]
max = [0.0, 0.01]
velocity = [5.0, 0.0]
"#
    )
}

/// Runs a collision; returns (largest step-to-step rise of K + stored relative to E₀,
/// final K + stored relative to E₀, final (K + stored + dissipated)/E₀ − 1, final K/E₀).
fn collide(cq: f64, cl: f64) -> (f64, f64, f64, f64) {
    let mut sim = sim_of::<2>(&collision_2d(cq, cl), "collision");
    let s0 = sim.summary();
    let e0 = s0.kinetic + s0.stored;
    let mut last = e0;
    let mut rise: f64 = 0.0;
    sim.run_until(6e-5, |s| {
        let su = s.summary();
        let mech = su.kinetic + su.stored;
        rise = rise.max((mech - last) / e0);
        last = mech;
        Ok(())
    })
    .unwrap();
    let s1 = sim.summary();
    (
        rise,
        (s1.kinetic + s1.stored) / e0,
        (s1.kinetic + s1.stored + s1.dissipated) / e0 - 1.0,
        s1.kinetic / e0,
    )
}

/// Viscosity: two halves of a block driven into each other at ±5 m/s for 60 µs (300 steps).
/// With the default viscosity (C_q = 1.5, C_l = 0.06) the mechanical energy K + stored never
/// rises from one step to the next by more than 1e-9 E₀, ends measurably below E₀, and the loss
/// is the viscous dissipation (K + stored + dissipated = E₀ within 0.2 %); with the viscosity
/// off the mechanical energy stays within 0.2 % of E₀ (so the loss is the viscous term's).
#[test]
fn colliding_blocks_lose_energy_to_viscosity_and_never_gain() {
    let (rise, mech, balance, kin) = collide(1.5, 0.06);
    let (rise0, mech0, _, kin0) = collide(0.0, 0.0);
    eprintln!(
        "collision, viscosity on: max rise {rise:.2e} E₀, final K + W = {mech:.5} E₀ (K = {kin:.4} E₀), balance {balance:+.2e}; \
         viscosity off: max rise {rise0:.2e} E₀, final K + W = {mech0:.5} E₀ (K = {kin0:.4} E₀)"
    );
    assert!(
        rise < 1e-9,
        "mechanical energy rose by {rise:e} E₀ in a step"
    );
    assert!(mech < 0.99, "viscosity dissipated only {:e} E₀", 1.0 - mech);
    assert!(balance.abs() < 2e-3, "energy balance {balance:e}");
    assert!(
        (mech0 - 1.0).abs() < 2e-3,
        "inviscid energy drift {:e}",
        mech0 - 1.0
    );
    assert!(kin < kin0, "viscosity did not lower the kinetic energy");
}

/// Compaction: the 3 GPa TNT gas (27 particles, ±1 mm) in an 11³ sand block (±5 mm) of
/// `cases/tnt_cube_uniform.toml`, 15 µs (300 steps). With the default compaction (K_t = K₀ J⁻⁴) J > 0
/// at every soil particle after every step (measured min J reported); without it J falls
/// further (or the run fails).
#[test]
fn soil_under_tnt_gas_keeps_positive_jacobian() {
    let run = |extra: Option<&str>| -> (f64, bool) {
        let mut sets = vec![
            "region.0.min=[-0.005,-0.005,-0.005]",
            "region.0.max=[0.005,0.005,0.005]",
            "charge=27",
        ];
        sets.extend(extra);
        let mut sim = sim::<3>("tnt_cube_uniform.toml", &sets);
        assert_eq!(sim.particles.count(Kind::Gas), 27);
        let mut min_j = f64::INFINITY;
        let ok = sim
            .run_until(1.5e-5, |s| {
                let pd = s.pd.as_ref().unwrap();
                for i in 0..s.len() {
                    if pd.member[i] {
                        min_j = min_j.min(pd.point[i].j);
                    }
                }
                Ok(())
            })
            .is_ok();
        (min_j, ok)
    };
    let (j_on, ok_on) = run(None);
    let (j_off, ok_off) = run(Some("material.0.compaction_exponent=0"));
    eprintln!("TNT-driven block to 15 µs: min J = {j_on:.4} with compaction (run ok: {ok_on}), {j_off:.4} without (run ok: {ok_off})");
    assert!(ok_on, "the run with compaction failed");
    assert!(j_on > 0.0, "J = {j_on} with compaction");
    assert!(
        !ok_off || j_off < j_on,
        "compaction did not stiffen: {j_on} vs {j_off}"
    );
}

/// Failure: `cases/plane_strain_block_2d.toml` (a 60 × 20 mm Drucker–Prager sand block, the
/// halves at ∓10 m/s, s_c = 0.02, δ = 3.015 mm) to 20 µs. Every bond crossing x = 0 is broken
/// (the block separates: a gap opens between the halves), the broken-bond count of the
/// summary equals the broken flags, and damage is exactly 0 at every particle farther than 2δ
/// from the cut; the numbers of broken bonds (crossing and not) are reported.
#[test]
fn bar_pulled_apart_breaks_only_near_the_middle() {
    let mut sim = sim::<2>("plane_strain_block_2d.toml", &[]);
    let end = sim.settings.end;
    sim.run_until(end, |_| Ok(())).unwrap();
    let pd = sim.pd.as_ref().unwrap();
    let fam = &pd.families;
    let p = &sim.particles;
    let delta = 3.015e-3;
    let (mut crossing, mut crossing_broken, mut other_broken, mut directed) = (0, 0, 0, 0);
    let mut far_broken: f64 = 0.0;
    for a in 0..p.len() {
        for b in fam.bonds(a) {
            let j = fam.neighbour[b] as usize;
            let cross = (p.x0[a][0] < 0.0) != (p.x0[j][0] < 0.0);
            if fam.broken[b] {
                directed += 1;
                far_broken = far_broken.max(p.x0[a][0].abs());
            }
            if a < j {
                if cross {
                    crossing += 1;
                    crossing_broken += fam.broken[b] as usize;
                } else {
                    other_broken += fam.broken[b] as usize;
                }
            }
        }
    }
    let far_damage = (0..p.len())
        .filter(|&i| p.x0[i][0].abs() > 2.0 * delta)
        .map(|i| fam.damage(i))
        .fold(0.0, f64::max);
    let gap = (0..p.len())
        .filter(|&i| p.x0[i][0] > 0.0)
        .map(|i| p.x(i)[0])
        .fold(f64::INFINITY, f64::min)
        - (0..p.len())
            .filter(|&i| p.x0[i][0] < 0.0)
            .map(|i| p.x(i)[0])
            .fold(f64::NEG_INFINITY, f64::max);
    eprintln!(
        "pulled apart: {crossing_broken}/{crossing} crossing bonds broken, {other_broken} others; broken particles within {:.2} mm of the cut; damage beyond 2δ: {far_damage}; gap {:.3} mm; summary: {} broken, {} free",
        1e3 * far_broken,
        1e3 * gap,
        pd.broken,
        pd.shape.n_free()
    );
    assert_eq!(crossing_broken, crossing, "the block did not separate");
    assert_eq!(pd.broken, crossing_broken + other_broken);
    assert_eq!(directed, 2 * pd.broken);
    assert_eq!(far_damage, 0.0, "damage away from the cut");
    assert!(far_broken < 2.0 * delta);
    assert!(gap > 1.2e-3, "gap {gap:e} m");
}

const SOIL: &str = r#"
version = 1
dimension = 2
[time]
dt = 1e-7
end = 1e-6
[[material]]
name = "sand"
model = "drucker_prager"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
friction_angle = 30.0
horizon_factor = 3.015
[[region]]
material = "sand"
shape = "box"
min = [0.0, 0.0]
max = [0.01, 0.01]
spacing = 0.001
"#;

/// Bad soil input through the CLI: a one-line error naming the file, the key and the range,
/// a non-zero exit, no panic; the unchanged soil case runs.
#[test]
fn bad_soil_parameters_are_reported_with_the_key() {
    let (code, err) = crate::bad_input::run_text("soil_good", SOIL, &[]);
    assert_eq!(code, 0, "{err}");
    let cases: [(&str, &str, &str, &[&str]); 8] = [
        (
            "nu_half",
            "poisson_ratio = 0.3",
            "poisson_ratio = 0.5",
            &["material[0].poisson_ratio", "0.5"],
        ),
        (
            "nu_big",
            "poisson_ratio = 0.3",
            "poisson_ratio = 0.7",
            &["material[0].poisson_ratio", "(-1, 0.5)"],
        ),
        (
            "neg_e",
            "youngs_modulus = 150e6",
            "youngs_modulus = -150e6",
            &["material[0].youngs_modulus", "> 0"],
        ),
        (
            "phi_0",
            "friction_angle = 30.0",
            "friction_angle = 0.0",
            &["material[0].friction_angle", "(0, 90)"],
        ),
        (
            "phi_90",
            "friction_angle = 30.0",
            "friction_angle = 90.0",
            &["material[0].friction_angle", "(0, 90)"],
        ),
        (
            "horizon",
            "horizon_factor = 3.015",
            "horizon_factor = 0.9",
            &["material[0].horizon_factor", "[1, 6]"],
        ),
        (
            "stress5",
            "horizon_factor = 3.015",
            "initial_stress = [1.0, 2.0, 3.0, 4.0, 5.0]",
            &["material[0].initial_stress", "6"],
        ),
        (
            "stress2d",
            "horizon_factor = 3.015",
            "initial_stress = [1.0, 2.0, 3.0, 0.0, 5.0, 0.0]",
            &["material[0].initial_stress", "plane strain"],
        ),
    ];
    for (name, from, to, keys) in cases {
        assert!(SOIL.contains(from));
        expect_error(name, &SOIL.replace(from, to), &[], keys);
    }
    // the rotation key needs a plane
    let one_d = SOIL
        .replace("dimension = 2", "dimension = 1")
        .replace("[0.0, 0.0]", "[0.0]")
        .replace("[0.01, 0.01]", "[0.01]")
        .replace("spacing = 0.001", "spacing = 0.001\nangular_velocity = 1.0");
    expect_error("omega_1d", &one_d, &[], &["region[0].angular_velocity"]);
}

/// `--final-csv` soil columns: `pdsph run cases/plane_strain_block_2d.toml --steps 20` and
/// the same 20 steps in-process give the same ux, uy, uz, damage, sxx … sxz bit for bit
/// (so the columns are the particle state), ux = x − X to round-off, damage in [0, 1] with
/// some bonds broken, stresses finite and the in-process tensor symmetric.
#[test]
fn final_csv_soil_columns_match_the_particle_state() {
    let dir = scratch("pd-final-csv");
    let csv = dir.join("final.csv");
    let out = Command::new(bin())
        .args([
            "run",
            "cases/plane_strain_block_2d.toml",
            "--steps",
            "20",
            "--out",
        ])
        .arg(dir.join("out"))
        .arg("--final-csv")
        .arg(&csv)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |k: &str| header.iter().position(|h| *h == k).unwrap();
    let soil_cols = [
        "ux", "uy", "uz", "damage", "sxx", "syy", "szz", "sxy", "syz", "sxz",
    ];
    let mut sim = sim::<2>("plane_strain_block_2d.toml", &[]);
    for _ in 0..20 {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    let pd = sim.pd.as_ref().unwrap();
    let (mut rows, mut damaged) = (0, 0);
    for line in lines {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        // the storage slot of this id (storage follows a Morton curve, ids are generation order)
        let id = f[col("id")] as u32;
        let i = p.id.iter().position(|&d| d == id).unwrap();
        let u = pad3(&p.u[i]);
        let (dmg, s) = sim.soil_state_of(i);
        let want = [u[0], u[1], u[2], dmg, s[0], s[1], s[2], s[3], s[4], s[5]];
        for (k, name) in soil_cols.iter().enumerate() {
            assert_eq!(f[col(name)], want[k], "particle {i}: {name}");
            assert!(f[col(name)].is_finite());
        }
        let x0 = pad3(&p.x0[i]);
        for (k, (xc, uc)) in [("x", "ux"), ("y", "uy"), ("z", "uz")].iter().enumerate() {
            assert!(
                (f[col(xc)] - x0[k] - f[col(uc)]).abs() <= 1e-15,
                "particle {i}: {uc} ≠ {xc} − X"
            );
        }
        let d = f[col("damage")];
        assert!((0.0..=1.0).contains(&d));
        damaged += (d > 0.0) as usize;
        let st = pd.state[i].stress;
        assert_eq!(st, st.transpose(), "particle {i}: stress not symmetric");
        rows += 1;
    }
    assert_eq!(rows, p.len());
    assert!(damaged > 0, "no damage after 20 steps");
    assert!(p.u.iter().any(|u| u[0] != 0.0));
    assert!((0..p.len()).any(|i| sim.soil_state_of(i).1[0] != 0.0));
}

/// `cases/pd_rigid_spin_3d.toml`: the region's `angular_velocity` gives v = ω ẑ × (X − c)
/// and the material's `initial_stress` the stress at every particle; over the whole run
/// (1000 steps, 0.5 rad) the total linear momentum stays at round-off and the angular
/// momentum Σ m x × v changes by less than 1e-10 of its initial value (a symmetric Cauchy
/// stress exerts no net torque through the correspondence forces).
#[test]
fn rigid_spin_case_conserves_angular_momentum() {
    let mut sim = sim::<3>("pd_rigid_spin_3d.toml", &[]);
    let omega = 500.0;
    let want = Matrix3::new(
        -1.0e5, 4.0e4, 3.0e4, 4.0e4, -2.0e5, -2.5e4, 3.0e4, -2.5e4, -1.5e5,
    );
    {
        let p = &sim.particles;
        let pd = sim.pd.as_ref().unwrap();
        for i in 0..p.len() {
            let x = p.x0[i];
            assert!((p.v[i][0] + omega * x[1]).abs() < 1e-12);
            assert!((p.v[i][1] - omega * x[0]).abs() < 1e-12);
            assert_eq!(p.v[i][2], 0.0);
            assert!((pd.state[i].stress - want).amax() < 1e-6, "initial stress");
        }
    }
    let ang = |s: &Simulation<f64, 3>| -> Vector3<f64> {
        let p = &s.particles;
        (0..p.len())
            .map(|i| p.x(i).cross(&p.v[i]) * p.mass[i])
            .fold(Vector3::zeros(), |a, b| a + b)
    };
    let l0 = ang(&sim);
    let end = sim.settings.end;
    let mut worst: f64 = 0.0;
    let mut worst_p: f64 = 0.0;
    sim.run_until(end, |s| {
        worst = worst.max((ang(s) - l0).norm() / l0.norm());
        let su = s.summary();
        let pm = su.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max);
        worst_p = worst_p.max(pm / su.momentum_scale);
        Ok(())
    })
    .unwrap();
    eprintln!(
        "rigid spin: {} steps, |ΔL|/|L₀| ≤ {worst:.2e}, |P|/Σm|v| ≤ {worst_p:.2e}",
        sim.step
    );
    assert_eq!(sim.step, 1000);
    assert!(worst < 1e-10, "angular momentum drift {worst:e}");
    assert!(worst_p < 1e-12, "linear momentum drift {worst_p:e}");
}

/// The long-wave speed from the fundamental longitudinal mode of a free–free bar of length L:
/// the two halves start at ±v₀ (towards each other), the mean x-displacement of the left half
/// rises and returns to zero at t = L/c (every odd mode vanishes there in a non-dispersive
/// bar; the fundamental carries all but 1/27 of the third harmonic's share).
fn mode_speed<const D: usize>(mut sim: Simulation<f64, D>, dx: f64, end: f64) -> (f64, f64) {
    let n = sim.n_real();
    let p = &sim.particles;
    let (lo, hi) = (0..n).fold((f64::MAX, f64::MIN), |(a, b), i| {
        (a.min(p.x0[i][0]), b.max(p.x0[i][0]))
    });
    let mid = 0.5 * (lo + hi);
    let left: Vec<usize> = (0..n).filter(|&i| p.x0[i][0] < mid - 0.25 * dx).collect();
    let len = hi - lo + dx;
    let mut hist = vec![(0.0, 0.0)];
    sim.run_until(end, |s| {
        let u: f64 = left.iter().map(|&i| s.particles.u[i][0]).sum::<f64>() / left.len() as f64;
        hist.push((s.time, u));
        Ok(())
    })
    .unwrap();
    let k = hist
        .iter()
        .skip(2)
        .position(|&(_, u)| u <= 0.0)
        .expect("the half returns")
        + 2;
    let ((t0, u0), (t1, u1)) = (hist[k - 1], hist[k]);
    let t = t0 + (t1 - t0) * u0 / (u0 - u1);
    (len / t, len)
}

/// A free–free elastic bar in 1D, x ∈ [0, 40] mm, the halves x < 20 mm and x > 20 mm given
/// v_x = ±0.05 m/s towards each other (the middle particle at rest).
fn bar_1d_halves(dx: f64) -> String {
    format!(
        r#"
version = 1
dimension = 1
[time]
dt = {dt:e}
end = 1.6e-4
cfl = 0.5
{ELASTIC_SOIL}
[[region]]
material = "soil"
shape = "box"
min = [0.0]
max = [0.04]
spacing = {dx:e}
[[region]]
material = "soil"
shape = "box"
mode = "modify"
min = [-1.0]
max = [0.0199]
velocity = [0.05]
[[region]]
material = "soil"
shape = "box"
mode = "modify"
min = [0.0201]
max = [1.0]
velocity = [-0.05]
"#,
        dt = dx * 1e-3
    )
}

/// The long-wave P-wave speed, free of the front's dispersion: the fundamental mode of a
/// free–free 1D bar ([`mode_speed`]) at Δx = 2, 1 and 0.5 mm (δ = 3.015 Δx) against
/// √((K + 4G/3)/ρ) = 326.0 m/s, L the lattice's length plus one spacing. Measured: −4.96 %,
/// −1.56 %, −0.52 %: within 2 % at 1 mm and falling about as Δx^1.6.
#[test]
fn p_wave_long_wave_speed_1d_mode_within_2_percent_at_1_mm_and_converging() {
    mode_speed_converges("1D mode", |dx| sim_of::<1>(&bar_1d_halves(dx), "bar_1d"));
}

/// The fundamental-mode speed ([`mode_speed`], to the case's end) of `sim_at(Δx)` at Δx = 2,
/// 1 and 0.5 mm against √((K + 4G/3)/ρ): within 2 % at 1 mm, and the error at least halving
/// with each halving of Δx.
fn mode_speed_converges<const D: usize>(label: &str, sim_at: impl Fn(f64) -> Simulation<f64, D>) {
    let c = p_wave_speed();
    let mut errs = Vec::new();
    for dx in [0.002, 0.001, 0.0005] {
        let sim = sim_at(dx);
        let end = sim.settings.end;
        let (speed, len) = mode_speed(sim, dx, end);
        let err = speed / c - 1.0;
        eprintln!(
            "{label}: Δx = {dx}, L = {len:.4} m: speed {speed:.2} m/s vs {c:.2} m/s: error {:+.2} %",
            100.0 * err
        );
        errs.push(err.abs());
    }
    assert!(
        errs[1] < 0.02,
        "{label}: long-wave speed error {:.4} at Δx = 1 mm",
        errs[1]
    );
    assert!(
        errs[2] < 0.5 * errs[1] && errs[1] < 0.5 * errs[0],
        "{label}: long-wave speed error does not halve with Δx: {errs:?}"
    );
}

/// The long-wave P-wave speed of the 3D lattice: the fundamental mode ([`mode_speed`]) of
/// `cases/pd_wave_column_3d.toml` (a free–free column x ∈ [0, 40] mm whose 8 Δx × 8 Δx section
/// lies between symmetry planes at y = ±4 Δx and z = ±4 Δx, so that it is in uniaxial strain
/// with whole families) at Δx = 2, 1 (as shipped) and 0.5 mm, the section and dt scaled with
/// Δx, against √((K + 4G/3)/ρ) = 326.0 m/s. Measured: −1.90 %, −0.87 %, −0.32 %: within 2 % at
/// 1 mm and falling about as Δx^1.3 (the free slab's section, whose truncated side families
/// soften it, gave −7.1 % with rollers and −16 % free).
#[test]
fn p_wave_long_wave_speed_3d_confined_column_within_2_percent_at_1_mm_and_converging() {
    mode_speed_converges("3D confined column mode", |dx| {
        let w = 4.0 * dx;
        let sets = [
            format!("region.0.spacing={dx:e}"),
            format!("region.0.min=[0.0,{:e},{:e}]", -w, -w),
            format!("region.0.max=[0.04,{w:e},{w:e}]"),
            format!("symmetry.0.at={:e}", -w),
            format!("symmetry.1.at={w:e}"),
            format!("symmetry.2.at={:e}", -w),
            format!("symmetry.3.at={w:e}"),
            format!("time.dt={:e}", dx * 1e-3),
        ];
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        sim::<3>("pd_wave_column_3d.toml", &sets)
    });
}
