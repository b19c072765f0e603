//! Contact between unbonded soil particles (`[contact]`, docs/method.md "Contact between soil
//! particles"): two blocks driven into each other (closest approach against the energy
//! bound, momentum, energy balance; without contact they interpenetrate), a block dropped on
//! another under gravity comes to rest, bitwise runs (threads, serial, restart, 2 and 3
//! ranks), and the refused inputs.

use crate::bad_input::expect_error;
use pdsph::{Case, Simulation};

const DX: f64 = 0.001;

/// Two 2D elastic blocks of 11 × 11 nodes (Δx = 1 mm), 5 Δx apart (no bonds between them: δ = 3.015 Δx),
/// moving at ±`v` m/s along x towards each other; `contact` is the `[contact]` text.
fn blocks(v: f64, contact: &str) -> String {
    blocks_at(v, 0.015, contact)
}

/// [`blocks`] with the second block's lower x face at `bx`.
fn blocks_at(v: f64, bx: f64, contact: &str) -> String {
    let bx1 = bx + 0.01;
    format!(
        r#"version = 1
dimension = 2
[time]
dt = 1e-6
end = 1.6e-3
cfl = 0.5
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
compaction_exponent = 0.0
viscosity_quadratic = 0.0
viscosity_linear = 0.0
[[region]]
material = "soil"
shape = "box"
min = [0.0, 0.0]
max = [0.01, 0.01]
spacing = {DX}
velocity = [{v}, 0.0]
[[region]]
material = "soil"
shape = "box"
min = [{bx}, 0.0]
max = [{bx1}, 0.01]
spacing = {DX}
velocity = [-{v}, 0.0]
{contact}
"#
    )
}

const ON: &str = "[contact]\nenabled = true\n";

fn sim_of(text: &str) -> Simulation<f64, 2> {
    sim_with(text, &[])
}

fn sim_with(text: &str, sets: &[String]) -> Simulation<f64, 2> {
    let c = Case::from_str_with("contact.toml", text, sets).expect("case parses");
    Simulation::from_case(&c, "contact.toml").expect("set-up")
}

/// The smallest distance between particles of different blocks (split at x0 = 12.5 mm).
fn closest_across(s: &Simulation<f64, 2>) -> f64 {
    let p = &s.particles;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for i in 0..p.len() {
        if p.x0[i][0] < 0.0125 {
            a.push(p.x(i));
        } else {
            b.push(p.x(i));
        }
    }
    let mut m = f64::INFINITY;
    for x in &a {
        for y in &b {
            m = m.min((x - y).norm());
        }
    }
    m
}

/// The blocks at ±`v` run for `steps` steps of `dt`: (closest approach across, largest
/// |E − E₀|/E₀, largest |Σ m v|/Σ m|v|, peak contact energy, E₀, block A's mean v_x, broken
/// bonds).
fn collide(v: f64, dt: f64, steps: usize) -> (f64, f64, f64, f64, f64, f64, u64) {
    let mut s = sim_with(&blocks(v, ON), &[format!("time.dt={dt:e}")]);
    let pd = s.pd.as_ref().unwrap();
    // no bond joins the blocks
    let p = &s.particles;
    for i in 0..p.len() {
        for b in pd.families.bonds(i) {
            let j = pd.families.neighbour[b] as usize;
            assert_eq!(
                p.x0[i][0] < 0.0125,
                p.x0[j][0] < 0.0125,
                "a bond across the gap"
            );
        }
    }
    let s0 = s.summary();
    let e0 = s0.total_energy();
    assert!((e0 - s0.kinetic).abs() < 1e-15 * e0 && s0.contact == 0.0);
    let (mut rmin, mut worst_e, mut worst_p, mut peak) = (f64::INFINITY, 0.0f64, 0.0f64, 0.0f64);
    for _ in 0..steps {
        s.step().unwrap();
        rmin = rmin.min(closest_across(&s));
        let m = s.summary();
        worst_e = worst_e.max((m.total_energy() - e0).abs() / e0);
        let pn = (m.momentum[0].powi(2) + m.momentum[1].powi(2)).sqrt();
        worst_p = worst_p.max(pn / s0.momentum_scale);
        peak = peak.max(m.contact);
    }
    let p = &s.particles;
    let (mut pa, mut ma) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.x0[i][0] < 0.0125 {
            pa += p.mass[i] * p.v[i][0];
            ma += p.mass[i];
        }
    }
    (
        rmin,
        worst_e,
        worst_p,
        peak,
        e0,
        pa / ma,
        s.summary().broken_bonds,
    )
}

#[test]
fn blocks_driven_into_each_other_stay_apart_conserve_momentum_and_energy() {
    let v = 5.0;
    let (rmin, worst_e, worst_p, peak, e0, va, broken) = collide(v, 1e-6, 1600);
    let (rmin2, worst_e2, worst_p2, _, _, va2, _) = collide(v, 5e-7, 3200);
    // the energy bound: a pair's φ = c V² (d − r)²/(2δ) cannot exceed the whole energy, so
    // r ≥ d − √(2 δ E₀/(c V²)) (d = 1.35 Δx, c = k_c (12/π) K/δ³, V = Δx²)
    let k = 150e6 / (3.0 * (1.0 - 2.0 * 0.3));
    let delta = 3.015 * DX;
    let c = 15.0 * 12.0 / std::f64::consts::PI * k / delta.powi(3);
    let vol = DX * DX;
    let bound = 1.35 * DX - (2.0 * delta * e0 / (c * vol * vol)).sqrt();
    eprintln!(
        "contact, two 2D blocks at ±{v} m/s, dt = 1e-6 s (5e-7 s): closest approach {:.4} ({:.4}) Δx (energy bound {:.4} Δx, contact distance 1.35 Δx), peak contact energy {peak:.4e} of E₀ = {e0:.4e} J/m, block A's mean v_x at 1.6 ms {va:.4} ({va2:.4}) m/s, largest |ΣmV|/Σm|v| {worst_p:.3e} ({worst_p2:.3e}), largest |E − E₀|/E₀ {worst_e:.3e} ({worst_e2:.3e}, ratio {:.2}), broken bonds {broken}",
        rmin / DX,
        rmin2 / DX,
        bound / DX,
        worst_e / worst_e2,
    );
    assert!(peak > 0.05 * e0, "the blocks met: {peak:e}");
    assert!(
        rmin >= bound && rmin2 >= bound,
        "closest {rmin:e}, {rmin2:e} below the bound {bound:e}"
    );
    assert!(va < -0.5 * v, "block A rebounds: {va}");
    assert!(
        worst_p < 1e-13 && worst_p2 < 1e-13,
        "momentum {worst_p:e} {worst_p2:e}"
    );
    // the velocity–Verlet error of a conservative force: second order in dt
    assert!(worst_e < 5e-3, "energy balance {worst_e:e}");
    assert!(
        worst_e / worst_e2 > 3.0,
        "balance {worst_e:e} → {worst_e2:e} at dt/2"
    );
}

#[test]
fn without_contact_the_blocks_pass_into_each_other() {
    let mut s = sim_of(&blocks(5.0, ""));
    let mut rmin = f64::INFINITY;
    for _ in 0..1000 {
        s.step().unwrap();
        rmin = rmin.min(closest_across(&s));
    }
    eprintln!("no contact: closest approach {:.4} Δx", rmin / DX);
    assert!(rmin < 0.5 * DX, "closest {rmin:e}");
}

/// A 2D block 11 × 11 nodes (Δx = 1 mm) dropped under gravity G = 500 m/s² onto a block
/// 21 × 11 nodes on a fixed base (three rows held, an absorbing layer along its bottom face),
/// from 3.2 Δx above it (beyond the horizon δ = 3.015 Δx: no bond joins them) at 0.5 m/s. The
/// upper block falls through a uniform mass-proportional damping η = 1000 s⁻¹ (the absorbing
/// layer along the top face,
/// grading power 0, strength η L/c_p; its terminal speed G/η is the initial 0.5 m/s), so
/// that it settles in milliseconds instead of bouncing on the elastic contact for seconds;
/// the contact itself has no damping.
fn drop_case() -> String {
    let cp = (150e6 * 0.7 / (1.3 * 0.4) / 1900.0f64).sqrt();
    let strength = 1000.0 * 0.012 / cp;
    format!(
        r#"version = 1
dimension = 2
[time]
dt = 1e-6
end = 1.0
cfl = 0.5
[gravity]
g = [0.0, -500.0]
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
[[region]]
material = "soil"
shape = "box"
min = [0.0, 0.0]
max = [0.02, 0.01]
spacing = {DX}
[[region]]
material = "soil"
shape = "box"
min = [0.005, 0.0132]
max = [0.015, 0.0232]
spacing = {DX}
velocity = [0.0, -0.5]
[[boundary]]
kind = "fixed"
shape = "box"
min = [-1.0, -1.0]
max = [1.0, 0.0025]
[[boundary]]
kind = "absorbing"
faces = ["y-"]
thickness = 0.006
[[boundary]]
kind = "absorbing"
faces = ["y+"]
thickness = 0.012
power = 0.0
strength = {strength}
{ON}"#
    )
}

#[test]
fn a_block_dropped_on_another_under_gravity_comes_to_rest_on_it() {
    let v0 = 0.5;
    let g = 500.0;
    let mut s = sim_of(&drop_case());
    let upper: Vec<bool> = (0..s.len()).map(|i| s.particles.x0[i][1] > 0.012).collect();
    // (largest speed of the upper block, its mean v_y, gap to the lower block, Σ contact
    // force on it / its weight)
    let stats = |s: &Simulation<f64, 2>| {
        let p = &s.particles;
        let c = s.contact.as_ref().unwrap();
        let (mut vmax, mut m, mut mv, mut fy) = (0.0f64, 0.0, 0.0, 0.0);
        let (mut ymin, mut lower_top) = (f64::INFINITY, f64::NEG_INFINITY);
        for (i, &up) in upper.iter().enumerate() {
            if up {
                vmax = vmax.max(p.v[i].norm());
                m += p.mass[i];
                mv += p.mass[i] * p.v[i][1];
                fy += p.mass[i] * c.acc[i][1];
                ymin = ymin.min(p.x(i)[1]);
            } else {
                lower_top = lower_top.max(p.x(i)[1]);
            }
        }
        (vmax, mv / m, ymin - lower_top, fy / (m * g))
    };
    let e0 = s.summary().total_energy();
    let (mut min_gap, mut worst_e, mut vpeak) = (f64::INFINITY, 0.0f64, 0.0f64);
    let steps = 15000;
    for k in 0..steps {
        s.step().unwrap();
        let st = stats(&s);
        min_gap = min_gap.min(st.2);
        if k % 100 == 0 {
            let m = s.summary();
            worst_e = worst_e.max((m.total_energy() - e0).abs() / e0);
        }
        if st.2 < 1.35 * DX {
            vpeak = vpeak.max(st.0);
        }
    }
    let (vmax, vmean, gap, load) = stats(&s);
    let m = s.summary();
    eprintln!(
        "contact, block dropped at {v0} m/s under gravity {g} m/s²: largest speed in contact {vpeak:.3e} m/s; after {:.0} ms the upper block's largest speed {vmax:.3e} m/s, mean v_y {vmean:.3e} m/s, gap to the lower block {:.4} Δx (smallest {:.4} Δx), contact force on it {load:.5} of its weight, whole model's largest speed {:.3e} m/s; absorbed {:.4e} J/m, contact energy {:.4e} J/m, largest |E − E₀|/E₀ {worst_e:.3e}",
        steps as f64 * 1e-3,
        gap / DX,
        min_gap / DX,
        m.max_speed,
        m.absorbed,
        m.contact
    );
    assert!(vpeak > 0.2 * v0, "the block hit the other: {vpeak:e}");
    assert!(
        min_gap > 0.5 * DX,
        "the block went into the other: {min_gap:e}"
    );
    assert!(gap < 1.35 * DX, "the block rests in contact: {gap:e}");
    assert!(vmax < 1e-2 * v0, "largest speed {vmax:e}");
    assert!((load - 1.0).abs() < 0.01, "contact force / weight {load}");
    assert!(worst_e < 1e-2, "energy balance {worst_e:e}");
}

fn blocks_file(tag: &str) -> String {
    let dir = crate::common::scratch(&format!("contact-{tag}"));
    let path = dir.join("blocks.toml");
    // 20 m/s from 3.2 Δx apart: in contact from step ~90 on
    let text = blocks_at(20.0, 0.0132, ON).replace("end = 1.6e-3", "end = 2.5e-4");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn contact_is_bitwise_on_threads_and_serial_and_across_a_restart() {
    let f = blocks_file("threads");
    let mut s = sim_with(&std::fs::read_to_string(&f).unwrap(), &[]);
    let mut peak = 0.0f64;
    while s.time < 2.5e-4 - 5e-7 {
        s.step().unwrap();
        peak = peak.max(s.summary().contact);
    }
    assert!(peak > 0.0, "the blocks are in contact in this run");
    crate::determinism::check_deterministic(&f, &[]);
    crate::robustness::restart_is_bitwise(&blocks_file("restart"), "2.5e-4", 200);
}

#[test]
fn contact_on_2_and_3_ranks_is_bitwise_the_single_process_run() {
    // the blocks of the bitwise test, 20 m/s from 3.2 Δx apart: in contact from step ~90 on,
    // across the RCB cut between them; the approach carries them past the ghost margin, so
    // the ranks redistribute while the blocks are in contact
    let text = blocks_at(20.0, 0.0132, ON);
    let c = Case::from_str_with("blocks.toml", &text, &[]).unwrap();
    let (sum, stats) = crate::distributed::check_case::<2>(
        &c,
        "blocks.toml",
        140,
        pdsph::dist::DistOptions::default(),
        &[false, true],
    );
    assert!(sum.contact > 0.0, "the blocks are in contact at the end");
    assert!(
        stats.iter().any(|s| s.redistributions > 0),
        "no redistribution: {stats:?}"
    );
}

#[test]
fn bad_contact_keys_are_refused_naming_the_key() {
    let base = blocks(5.0, "");
    let with = |c: &str| format!("{base}[contact]\nenabled = true\n{c}\n");
    for (name, key, want) in [
        (
            "contact_stiffness",
            "stiffness = 0.0",
            ["contact.stiffness", "(0, 10000]"],
        ),
        (
            "contact_distance",
            "distance = 4.0",
            ["contact.distance", "(0, 3]"],
        ),
        (
            "contact_fraction",
            "reference_fraction = 1.5",
            ["contact.reference_fraction", "(0, 1]"],
        ),
    ] {
        expect_error(name, &with(key), &[], &want);
    }
    expect_error(
        "contact_unknown",
        &with("friction = 0.3"),
        &[],
        &["friction"],
    );
    let gas = r#"version = 1
dimension = 2
[time]
dt = 1e-7
end = 1e-6
[[material]]
name = "tnt"
model = "ideal_gas"
density = 1630.0
gamma = 1.4
energy = 4.69e6
[[region]]
material = "tnt"
shape = "box"
min = [0.0, 0.0]
max = [0.01, 0.01]
spacing = 0.001
[contact]
enabled = true
"#;
    expect_error(
        "contact_gas",
        gas,
        &[],
        &["contact.enabled", "needs a soil material"],
    );
}

#[test]
fn cubes_driven_into_each_other_in_3d_stay_apart_and_conserve_momentum() {
    // two cubes of 7³ nodes (Δx = 1 mm) 4.2 Δx apart at ±10 m/s along x
    let text = blocks_at(10.0, 0.0132, ON)
        .replace("dimension = 2", "dimension = 3")
        .replace("min = [0.0, 0.0]", "min = [0.0, 0.0, 0.0]")
        .replace("max = [0.01, 0.01]", "max = [0.006, 0.006, 0.006]")
        .replace("min = [0.0132, 0.0]", "min = [0.0102, 0.0, 0.0]")
        .replace("max = [0.0232, 0.01]", "max = [0.0162, 0.006, 0.006]")
        .replace("velocity = [10, 0.0]", "velocity = [10, 0.0, 0.0]")
        .replace("velocity = [-10, 0.0]", "velocity = [-10, 0.0, 0.0]");
    let c = Case::from_str_with("contact.toml", &text, &[]).expect("case parses");
    let mut s = Simulation::<f64, 3>::from_case(&c, "contact.toml").expect("set-up");
    let s0 = s.summary();
    let e0 = s0.total_energy();
    assert!(s0.contact == 0.0);
    let split = 0.0082;
    let closest = |s: &Simulation<f64, 3>| {
        let p = &s.particles;
        let mut m = f64::INFINITY;
        for i in 0..p.len() {
            for j in 0..p.len() {
                if p.x0[i][0] < split && p.x0[j][0] > split {
                    m = m.min((p.x(i) - p.x(j)).norm());
                }
            }
        }
        m
    };
    let (mut rmin, mut worst_e, mut worst_p, mut peak) = (f64::INFINITY, 0.0f64, 0.0f64, 0.0f64);
    for _ in 0..700 {
        s.step().unwrap();
        rmin = rmin.min(closest(&s));
        let m = s.summary();
        worst_e = worst_e.max((m.total_energy() - e0).abs() / e0);
        worst_p =
            worst_p.max(m.momentum.iter().map(|x| x * x).sum::<f64>().sqrt() / s0.momentum_scale);
        peak = peak.max(m.contact);
    }
    // (the pair energy bound of the 2D test is void here: one pair could take E₀ and still
    // be apart only for E₀ < c V² d²/(2δ), V = Δx³ being small; the 2D runs show that
    // without contact the blocks reach r = 0)
    eprintln!(
        "contact, two 3D cubes at ±10 m/s: closest approach {:.4} Δx, peak contact energy {peak:.4e} of E₀ = {e0:.4e} J, largest |ΣmV|/Σm|v| {worst_p:.3e}, largest |E − E₀|/E₀ {worst_e:.3e}",
        rmin / DX,
    );
    assert!(peak > 0.05 * e0, "the cubes met: {peak:e}");
    assert!(rmin > 0.5 * DX, "closest {rmin:e}");
    assert!(worst_p < 1e-13, "momentum {worst_p:e}");
    assert!(worst_e < 5e-3, "energy balance {worst_e:e}");
}
