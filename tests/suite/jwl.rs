//! JWL detonation products and the programmed burn (docs/method.md, "JWL detonation products
//! and the programmed burn"): the 1D detonation tube (the front at D, the peak pressure
//! approaching P_CJ with refinement, the state at the front on the Rayleigh line and behind it
//! on the CJ isentrope), the burn (no pressure before the lighting time), refused inputs,
//! determinism, restart, and the TNT cube with `--set explosive=jwl`.

use crate::common::*;
use pdsph::sph::burn::Burn;
use pdsph::sph::jwl::TNT;
use pdsph::{Case, Simulation};

const TUBE: &str = "detonation_tube_1d.toml";
const D_TNT: f64 = 6930.0;
const P_CJ: f64 = 21e9;

/// (x, p, ρ) of every particle, sorted by x.
fn profile(sim: &Simulation<f64, 1>) -> Vec<(f64, f64, f64)> {
    let p = &sim.particles;
    let mut v: Vec<_> = (0..p.len())
        .map(|i| (p.x0[i][0] + p.u[i][0], p.p[i], p.rho[i]))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

/// Position of the pressure peak (the vertex of the parabola through the largest pressure
/// and its two neighbours) and the peak pressure and density.
fn peak(prof: &[(f64, f64, f64)]) -> (f64, f64, f64) {
    let k = (0..prof.len())
        .max_by(|&a, &b| prof[a].1.total_cmp(&prof[b].1))
        .unwrap();
    let (x0, p0, _) = prof[k - 1];
    let (x1, p1, r1) = prof[k];
    let (x2, p2, _) = prof[k + 1];
    // vertex of the parabola through three (x, p) points
    let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (p1 - p0) + x1 * (p0 - p2) + x0 * (p2 - p1)) / d;
    let b = (x2 * x2 * (p0 - p1) + x1 * x1 * (p2 - p0) + x0 * x0 * (p1 - p2)) / d;
    (-b / (2.0 * a), p1, r1)
}

struct Tube {
    /// Least-squares front speed over t in [4, 8] µs (m/s).
    speed: f64,
    /// Peak pressure at t = 8 µs (Pa) and its relative volume.
    peak: f64,
    peak_v: f64,
    /// Largest |p − p_s(V)| / p_s(V) of the fully burnt particles between 3 and 15 mm behind
    /// the front at 8 µs.
    isentrope: f64,
    /// total energy / initial − 1 at 8 µs.
    energy: f64,
}

fn tube(dx: f64, dt: f64) -> Tube {
    let sets = [format!("region.0.spacing={dx}"), format!("time.dt={dt}")];
    let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    let mut sim = sim::<1>(TUBE, &sets);
    let e0 = sim.summary().total_energy();
    let (mut ts, mut xs) = (Vec::new(), Vec::new());
    for k in 0..=16 {
        let t = 4e-6 + k as f64 * 0.25e-6;
        sim.run_until(t, |_| Ok(())).unwrap();
        ts.push(sim.time);
        xs.push(peak(&profile(&sim)).0);
    }
    let n = ts.len() as f64;
    let (mt, mx) = (ts.iter().sum::<f64>() / n, xs.iter().sum::<f64>() / n);
    let sxy: f64 = ts.iter().zip(&xs).map(|(t, x)| (t - mt) * (x - mx)).sum();
    let sxx: f64 = ts.iter().map(|t| (t - mt) * (t - mt)).sum();
    let prof = profile(&sim);
    let (xp, pp, rp) = peak(&prof);
    let j = TNT.jwl::<f64>();
    let isentrope = prof
        .iter()
        .filter(|(x, _, _)| *x < xp - 3e-3 && *x > xp - 15e-3)
        .map(|&(_, p, r)| {
            let ps = j.isentrope_pressure(1630.0 / r);
            (p - ps).abs() / ps
        })
        .fold(0.0, f64::max);
    Tube {
        speed: sxy / sxx,
        peak: pp,
        peak_v: 1630.0 / rp,
        isentrope,
        energy: sim.summary().total_energy() / e0 - 1.0,
    }
}

/// The detonation tube at Δx = 0.2, 0.1, 0.05 mm (dt = 40 ns per mm of Δx): the pressure
/// peak runs at D within 1 % over [4, 8] µs (the front builds up over a run length that
/// scales with Δx, no other length being in the problem: the peak at Δx, t equals the one at
/// Δx/2, t/2 to the digits printed; its speed approaches D from below), the peak pressure rises towards P_CJ with refinement, the peak
/// state lies on the Rayleigh line p = ρ₀D²(1 − V) within 1 % (mass and momentum across a
/// steady front moving at D), and behind the front the products follow the closed-form CJ
/// isentrope. The measured figures are printed for docs/method.md.
#[test]
fn detonation_tube_runs_at_d_and_its_peak_approaches_the_cj_state() {
    let runs: Vec<(f64, Tube)> = [(2e-4, 8e-9), (1e-4, 4e-9), (5e-5, 2e-9)]
        .into_iter()
        .map(|(dx, dt)| (dx, tube(dx, dt)))
        .collect();
    for (dx, r) in &runs {
        eprintln!(
            "detonation tube dx = {dx:e}: front speed {:.1} m/s ({:+.3} % of D), peak {:.3} GPa at V = {:.4}, isentrope {:.2} %, energy {:+.2e}",
            r.speed,
            100.0 * (r.speed / D_TNT - 1.0),
            r.peak / 1e9,
            r.peak_v,
            100.0 * r.isentrope,
            r.energy
        );
        assert!(
            (r.speed / D_TNT - 1.0).abs() < 0.01,
            "front speed {}",
            r.speed
        );
        let rayleigh = 1630.0 * D_TNT * D_TNT * (1.0 - r.peak_v);
        assert!(
            (r.peak / rayleigh - 1.0).abs() < 0.01,
            "peak {} off the Rayleigh line {rayleigh}",
            r.peak
        );
        assert!(r.peak < 1.02 * P_CJ, "peak {} above P_CJ", r.peak);
        assert!(r.isentrope < 0.01, "isentrope {}", r.isentrope);
        assert!(r.energy.abs() < 1e-3, "energy balance {}", r.energy);
    }
    let (c, m, f) = (&runs[0].1, &runs[1].1, &runs[2].1);
    assert!(c.peak < m.peak && m.peak < f.peak, "peaks do not rise");
    let gap = |r: &Tube| (P_CJ - r.peak).abs();
    assert!(gap(f) < 0.6 * gap(c), "the gap to P_CJ does not close");
    assert!(gap(f) < 0.05 * P_CJ, "finest peak {}", f.peak);
}

/// No particle carries pressure before its lighting time t_L = |X|/D, every particle lit
/// a ramp (2 h₀) earlier is fully burnt (p = p_JWL(ρ, e) > 0).
#[test]
fn an_unlit_particle_has_no_pressure_until_its_lighting_time() {
    let mut sim = sim::<1>(TUBE, &["time.end=1e-6"]);
    let burn = Burn {
        points: vec![[0.0; 3]],
        time: 0.0,
        width: 2.0,
    };
    let j = TNT.jwl::<f64>();
    let (mut unlit, mut burnt) = (0, 0);
    for _ in 0..5 {
        sim.run_until(sim.time + 0.2e-6, |_| Ok(())).unwrap();
        let p = &sim.particles;
        for i in 0..p.len() {
            let tl = burn.lighting_time(&p.x0[i], D_TNT);
            if tl >= sim.time {
                assert_eq!(
                    p.p[i], 0.0,
                    "particle {i} lit at {tl} has p at {}",
                    sim.time
                );
                unlit += 1;
            } else if tl + 2.0 * 1.3 * p.spacing[i] / D_TNT < sim.time {
                assert_eq!(p.p[i], j.pressure(p.rho[i], p.e[i]));
                assert!(p.p[i] > 0.0);
                burnt += 1;
            }
        }
    }
    assert!(unlit > 100 && burnt > 100, "{unlit} unlit, {burnt} burnt");
}

fn case_err(text: &str, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match Case::from_str_with("t.toml", text, &sets) {
        Err(e) => e.to_string(),
        Ok(c) => match Simulation::<f64, 1>::from_case(&c, "t.toml") {
            Err(e) => e.to_string(),
            Ok(_) => panic!("{sets:?} accepted"),
        },
    }
}

/// Refused inputs name the file, the key and the allowed range.
#[test]
fn bad_jwl_and_detonation_keys_are_refused_by_name() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("cases")
            .join(TUBE),
    )
    .unwrap();
    for (sets, want) in [
        (&["detonation.points=[[0.07]]"][..], "detonation.points[0]"),
        (&["detonation.points=[[-0.001]]"], "outside every explosive"),
        (&["detonation.points=[[0.0, 0.0]]"], "1 finite components"),
        (&["detonation.points=[]"], "at least one point"),
        (&["detonation.width=0"], "detonation.width"),
        (&["detonation.time=-1"], "detonation.time"),
        (&["material.0.omega=1.2"], "material[0].omega"),
        (&["material.0.r1=0.5"], "must be > r2"),
        (&["material.0.a=-1"], "material[0].a"),
        (&["material.0.cj_pressure=1e12"], "ρ₀ D²"),
        (&["material.0.preset=\"rdx\""], "material[0].preset"),
        (&["material.0.density=1700"], "with preset"),
        (&["material.0.gamma=1.4"], "material[0].gamma"),
        (&["region.0.pressure=1e9"], "region[0].pressure"),
    ] {
        let e = case_err(&text, sets);
        assert!(e.contains("t.toml") && e.contains(want), "{sets:?}: {e}");
    }
    // without a preset every key is required
    let e = case_err(
        &text,
        &["material.0={ name = \"tnt\", model = \"jwl\", density = 1630.0 }"],
    );
    assert!(e.contains("material[0].a") && e.contains("required"), "{e}");
    // JWL keys on an ideal gas, a detonation without a JWL material
    let sod = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/sod_1d.toml"),
    )
    .unwrap();
    let e = case_err(&sod, &["material.0.omega=0.3"]);
    assert!(e.contains("material[0].omega") && e.contains("jwl"), "{e}");
    let e = case_err(&sod, &["detonation.points=[[0.0]]"]);
    assert!(e.contains("detonation") && e.contains("jwl"), "{e}");
}

#[test]
fn detonation_tube_is_bitwise_identical_serial_1_2_3_threads() {
    crate::determinism::check_deterministic("cases/detonation_tube_1d.toml", &["time.end=1e-6"]);
}

#[test]
fn detonation_tube_restart_mid_burn_is_bitwise() {
    // the checkpoint at step 100 (0.4 µs) holds particles lit and unlit
    crate::robustness::restart_is_bitwise("cases/detonation_tube_1d.toml", "1e-6", 100);
}

/// The 2D buried charge as JWL TNT lit at its centre, over 60 steps of 25 ns (1.5 µs: the
/// charge's corners are lit at 0.61 µs, the burn runs through the rank cut at x = 0): the
/// distributed run is bitwise the single-process one on 2 and 3 ranks, both ghost schemes.
#[test]
fn buried_charge_with_jwl_is_bitwise_across_ranks() {
    crate::distributed::check::<2>(
        "buried_charge_2d.toml",
        &["explosive=jwl"],
        60,
        pdsph::dist::DistOptions::default(),
    );
}

/// `--set explosive=jwl` makes the paper's cube a JWL charge lit at its centre: a few steps
/// in, the centre burns while the corners of the charge (lit 2√3 mm/D = 0.5 µs later) carry no
/// pressure; momentum stays at round-off.
#[test]
fn tnt_cube_with_jwl_and_a_centre_detonation() {
    let mut sim = sim::<3>("tnt_cube.toml", &["explosive=jwl"]);
    assert!(matches!(
        &sim.materials[1],
        pdsph::sim::Material::Gas {
            eos: pdsph::sph::eos::GasEos::Jwl(_),
            ..
        }
    ));
    for _ in 0..6 {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    let r = |i: usize| p.x0[i].norm();
    let gas: Vec<usize> = (0..p.len()).filter(|&i| p.material[i] == 1).collect();
    assert!(gas.iter().any(|&i| r(i) < 1e-6 && p.p[i] > 1e9));
    assert!(gas.iter().filter(|&&i| r(i) > 3e-3).all(|&i| p.p[i] == 0.0));
    let s = sim.summary();
    let m = s.momentum.iter().map(|c| c.abs()).fold(0.0, f64::max);
    assert!(
        m < 1e-12 * s.momentum_scale.max(1e-30),
        "{m} vs {}",
        s.momentum_scale
    );
}
