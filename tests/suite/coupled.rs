//! PD soil and PD–SPH coupling: conservation, determinism and the paper's TNT cube.

use crate::common::*;
use pdsph::{Kind, Simulation};

#[test]
fn tnt_cube_three_charges_run_100_steps_with_finite_fields() {
    for n_gas in [343, 1331, 3375] {
        let c = format!("charge={n_gas}");
        let mut sim = sim::<3>("tnt_cube_uniform.toml", &[&c]);
        assert_eq!(sim.len(), 29_791);
        assert_eq!(sim.particles.count(Kind::Gas), n_gas);
        let bonds = sim.pd.as_ref().unwrap().families.n_bonds();
        assert!(
            bonds > 2_500_000 && bonds < 3_244_494,
            "{bonds} directed soil bonds"
        );
        for _ in 0..100 {
            sim.step().unwrap();
        }
        let p = &sim.particles;
        assert!(p
            .u
            .iter()
            .chain(p.v.iter())
            .all(|v| v.iter().all(|x| x.is_finite())));
        assert!(p.rho.iter().all(|r| *r > 0.0 && r.is_finite()));
        let s = sim.summary();
        let mom = s.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max);
        assert!(
            mom < 1e-12 * s.momentum_scale,
            "momentum {mom:e} vs {:e}",
            s.momentum_scale
        );
    }
}

/// The paper's three charges on its graded mesh (the main job, `cases/tnt_cube.toml`):
/// 29,791 particles with 343, 1331 and 3375 SPH particles in charges of side 4, 6 and 8 mm,
/// the explosive energy that of the charge nodes' volume shares, (a + Δx_out)³ ρ e; 100
/// steps with finite fields, momentum at round-off and the energy balance within 0.5 %.
#[test]
fn graded_tnt_cube_three_charges_run_100_steps() {
    for (n_gas, a, outer) in [(343, 0.004, 12), (1331, 0.006, 10), (3375, 0.008, 8)] {
        let c = format!("charge={n_gas}");
        let mut sim = sim::<3>("tnt_cube.toml", &[&c]);
        assert_eq!(sim.len(), 29_791);
        assert_eq!(sim.particles.count(Kind::Gas), n_gas);
        let side = a + (0.03 - a) / (2 * outer) as f64;
        let s0 = sim.summary();
        let want = side * side * side * 1630.0 * 4.69e6;
        assert!(
            (s0.internal / want - 1.0).abs() < 1e-12,
            "E0 {} vs {want}",
            s0.internal
        );
        let e0 = s0.kinetic + s0.internal + s0.stored + s0.dissipated;
        for _ in 0..100 {
            sim.step().unwrap();
        }
        let p = &sim.particles;
        assert!(p
            .u
            .iter()
            .chain(p.v.iter())
            .all(|v| v.iter().all(|x| x.is_finite())));
        let s = sim.summary();
        let mom = s.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max);
        assert!(mom < 1e-12 * s.momentum_scale, "momentum {mom:e}");
        let e = s.kinetic + s.internal + s.stored + s.dissipated;
        let balance = e / e0 - 1.0;
        eprintln!("graded cube, charge {n_gas}: E0 {e0:.4e} J, balance after 100 steps {balance:+.3e}, momentum {mom:.1e}");
        assert!(balance.abs() < 5e-3, "energy balance {balance:e}");
    }
}

/// The uniform cube cut to a 15³ block (±7 mm) around a 27-particle charge, with one more
/// `--set`.
fn small_block_sim(extra: &str) -> Simulation<f64, 3> {
    sim(
        "tnt_cube_uniform.toml",
        &[
            "region.0.min=[-0.007,-0.007,-0.007]",
            "region.0.max=[0.007,0.007,0.007]",
            "charge=27",
            extra,
        ],
    )
}

/// A small charge in a soil block: outward radial momentum, momentum at round-off, energy
/// balance within 0.5 % to 60 µs, centred and off-centre.
fn small_block(offset: f64) {
    let mut sim = small_block_sim(&format!("region.1.center=[{offset},0.0,0.0]"));
    assert_eq!(sim.particles.count(Kind::Gas), 27);
    let s0 = sim.summary();
    let e0 = s0.kinetic + s0.internal + s0.stored + s0.dissipated;
    let mut worst_e: f64 = 0.0;
    let mut worst_p: f64 = 0.0;
    sim.run_until(6e-5, |s| {
        let su = s.summary();
        let e = su.kinetic + su.internal + su.stored + su.dissipated;
        worst_e = worst_e.max((e / e0 - 1.0).abs());
        let p = su.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max);
        worst_p = worst_p.max(p / su.momentum_scale.max(1e-300));
        Ok(())
    })
    .unwrap();
    // radial momentum of the soil about the charge centre
    let p = &sim.particles;
    let mut radial = 0.0;
    for i in 0..p.len() {
        if p.kind[i] == Kind::Soil {
            let mut r = p.x0[i];
            r[0] -= offset;
            if r.norm() > 0.0 {
                radial += p.mass[i] * p.v[i].dot(&r) / r.norm();
            }
        }
    }
    eprintln!("small block (offset {offset}): energy balance ≤ {worst_e:.3e}, momentum ≤ {worst_p:.2e}, soil radial momentum {radial:.3e}");
    assert!(radial > 0.0);
    assert!(worst_p < 1e-12, "momentum drift {worst_p:e}");
    assert!(worst_e < 5e-3, "energy balance {worst_e:e}");
}

#[test]
fn tnt_cube_runs_in_f32() {
    let mut sim: Simulation<f32, 3> = {
        let c = case("tnt_cube_uniform.toml", &["precision=\"f32\""]);
        Simulation::from_case(&c, "tnt_cube_uniform.toml").unwrap()
    };
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    assert!(p
        .u
        .iter()
        .chain(p.v.iter())
        .all(|v| v.iter().all(|x| x.is_finite())));
    let s = sim.summary();
    assert!(
        s.max_speed > 10.0,
        "the charge pushed the soil: max speed {}",
        s.max_speed
    );
}

#[test]
fn small_charge_centred_balances_energy_and_momentum() {
    small_block(0.0);
}

#[test]
fn small_charge_off_centre_balances_energy_and_momentum() {
    small_block(0.003);
}

/// The energy balance of the coupled step is second order in Δt, bonds breaking included:
/// the small charge to 5 µs (25,212 bonds broken at either step here) at Δt = 50 and
/// 25 ns. Velocity Verlet's own error falls by 4 when Δt halves; a work term taken at the
/// wrong time level, a viscous pressure of one level only or a bond's work after it broke,
/// leaves an O(Δt) error (the balance fell only by 1.9, +2.43e-3 → +1.27e-3, when the
/// viscous work took q_{n+1} alone and the work of the step's first half kick was taken on
/// the family after that step's breaks; docs/method.md §7).
#[test]
fn coupled_energy_balance_is_second_order_in_the_time_step_with_bonds_breaking() {
    let run = |dt: &str| {
        let mut sim = small_block_sim(&format!("time.dt={dt}"));
        let s0 = sim.summary();
        let e0 = s0.kinetic + s0.internal + s0.stored + s0.dissipated;
        sim.run_until(5e-6, |_| Ok(())).unwrap();
        let s = sim.summary();
        let e = s.kinetic + s.internal + s.stored + s.dissipated;
        (e / e0 - 1.0, s.broken_bonds)
    };
    let (b1, n1) = run("5e-8");
    let (b2, n2) = run("2.5e-8");
    eprintln!("energy balance at 5 µs: {b1:+.3e} (dt = 50 ns, {n1} broken), {b2:+.3e} (25 ns, {n2} broken), ratio {:.2}", b1 / b2);
    assert!(n1 > 10_000 && n2 > 10_000, "bonds broken: {n1}, {n2}");
    assert!(b1.abs() < 5e-4, "balance {b1:e}");
    assert!(b2.abs() < 1.5e-4, "balance {b2:e}");
    assert!(
        b1 / b2 > 3.5,
        "not second order: {b1:e} at dt, {b2:e} at dt/2"
    );
}

/// The main job (`cases/tnt_cube.toml` as shipped: the paper's cube with its 4 mm charge,
/// 1200 steps to 60 µs) closes its energy balance K + U + stored + dissipated = E₀ within
/// 0.1 % at every step (measured −0.030 % at 60 µs, −0.029 % at 5 µs: most of it is the
/// detonation's first microseconds) with Σ m v at round-off.
#[test]
fn the_main_job_closes_its_energy_balance_within_0_1_percent_to_60_us() {
    let mut sim = sim::<3>("tnt_cube.toml", &[]);
    let s0 = sim.summary();
    let e0 = s0.kinetic + s0.internal + s0.stored + s0.dissipated;
    let (mut worst, mut mom) = (0.0f64, 0.0f64);
    sim.run_until(6e-5, |s| {
        let su = s.summary();
        let e = su.kinetic + su.internal + su.stored + su.dissipated;
        worst = worst.max((e / e0 - 1.0).abs());
        mom = mom.max(su.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max) / su.momentum_scale);
        Ok(())
    })
    .unwrap();
    assert_eq!(sim.step, 1200);
    let s = sim.summary();
    let last = (s.kinetic + s.internal + s.stored + s.dissipated) / e0 - 1.0;
    eprintln!("the main job: energy balance at 60 µs {last:+.3e}, largest {worst:.3e}; momentum ≤ {mom:.1e} of Σ m|v|");
    assert!(worst < 1e-3, "energy balance {worst:e}");
    assert!(mom < 1e-12, "momentum {mom:e}");
}

#[test]
fn coupled_run_is_bitwise_identical_serial_1_2_3_threads() {
    crate::determinism::check_deterministic("cases/buried_charge_2d.toml", &["time.end=2e-6"]);
}

#[test]
fn pd_only_block_conserves_momentum_and_viscosity_dissipates() {
    // a soil block with a non-uniform initial velocity: PD forces only
    let sets = [
        "region.1.material=\"sand\"",
        "region.1.mode=\"modify\"",
        "region.1.velocity=[5.0,-3.0]",
        "time.end=5e-5",
    ];
    let mut sim = sim::<2>("buried_charge_2d.toml", &sets);
    assert_eq!(sim.particles.count(Kind::Gas), 0);
    let s0 = sim.summary();
    let mut last_mech = f64::INFINITY;
    let mut monotone = true;
    sim.run_until(5e-5, |s| {
        let su = s.summary();
        let mech = su.kinetic + su.stored;
        if mech > last_mech * (1.0 + 1e-9) {
            monotone = false;
        }
        last_mech = mech;
        for k in 0..2 {
            assert!((su.momentum[k] - s0.momentum[k]).abs() < 1e-12 * s0.momentum_scale);
        }
        Ok(())
    })
    .unwrap();
    let s1 = sim.summary();
    assert!(s1.dissipated > 0.0);
    assert!(s1.kinetic < s0.kinetic);
    assert!(
        monotone,
        "mechanical energy grew in a freely vibrating block"
    );
}

/// The paper's literal coupling (gas in PD families, P = −J p F⁻ᵀ) is available for
/// comparison; unlike the pair coupling its interface forces are not action–reaction, so the
/// total momentum drifts and the energy balance does not close (measured and documented in
/// ARCHITECTURE.md).
#[test]
fn paper_coupling_runs_but_does_not_conserve_like_the_pair_coupling() {
    let run = |scheme: &str| {
        let set = format!("coupling=\"{scheme}\"");
        let mut s = sim::<2>("buried_charge_2d.toml", &[&set, "time.end=5e-6"]);
        let s0 = s.summary();
        s.run_until(5e-6, |_| Ok(())).unwrap();
        let s1 = s.summary();
        let e0 = s0.kinetic + s0.internal + s0.stored + s0.dissipated;
        let e1 = s1.kinetic + s1.internal + s1.stored + s1.dissipated;
        let p = s1.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max) / s1.momentum_scale;
        (p, (e1 / e0 - 1.0).abs())
    };
    let (p_pair, e_pair) = run("pair");
    let (p_paper, e_paper) = run("paper");
    eprintln!("5 µs: pair |Σmv|/Σm|v| = {p_pair:.1e}, |ΔE/E| = {e_pair:.2e}; paper {p_paper:.1e}, {e_paper:.2e}");
    assert!(p_pair < 1e-12);
    assert!(e_pair < 5e-3);
    assert!(
        p_paper > 1e-11,
        "the literal coupling is not action–reaction"
    );
    assert!(e_paper > e_pair);
}

/// A 20 × 20 mm soil block pre-stressed to σ = −p₀ I (1900 kg/m³, Δx = 1 mm), inside a
/// 40 × 40 mm gas at pressure p₀ (1630 kg/m³) when `with_gas`, else alone in vacuum.
fn interface_block(coupling: &str, with_gas: bool) -> Simulation<f64, 2> {
    let gas = if with_gas {
        r#"
[[region]]
material = "gas"
shape = "box"
min = [-0.02, -0.02]
max = [0.02, 0.02]
spacing = 0.001
"#
    } else {
        ""
    };
    let text = format!(
        r#"
version = 1
dimension = 2
[time]
dt = 1e-8
end = 1e-8
[[material]]
name = "sand"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
compaction_exponent = 0.0
initial_stress = [-1e6, -1e6, -1e6, 0.0, 0.0, 0.0]
[[material]]
name = "gas"
model = "ideal_gas"
density = 1630.0
pressure = 1e6
{gas}
[[region]]
material = "sand"
shape = "box"
min = [-0.01, -0.01]
max = [0.01, 0.01]
spacing = 0.001
"#
    );
    let set = format!("coupling=\"{coupling}\"");
    let c = pdsph::Case::from_str_with("interface", &text, &[set]).unwrap();
    Simulation::from_case(&c, "interface").unwrap()
}

/// The unit of the interface tests' accelerations, p₀/(ρ Δx) of the soil.
const INTERFACE_SCALE: f64 = 1e6 / (1900.0 * 0.001);

/// The largest initial accelerations, in units of p₀/(ρ Δx), of the block of
/// [`interface_block`] in its gas, over the particles away from the gas's outer free edge:
/// (gas, soil within 2δ of the interface, soil deeper than 2δ).
fn interface_accelerations(coupling: &str) -> (f64, f64, f64) {
    let sim = interface_block(coupling, true);
    let p = &sim.particles;
    // a soil particle deeper than 2δ has only complete families around it
    let deep = 0.01 - 2.0 * 3.015 * 0.001;
    let (mut gas, mut surface, mut interior) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..p.len() {
        let x = p.x0[i];
        if !x.iter().all(|v| v.abs() <= 0.0145) {
            continue; // away from the outer free edge of the gas
        }
        let a = sim.acc[i].norm() / INTERFACE_SCALE;
        match p.kind[i] {
            Kind::Gas => gas = gas.max(a),
            Kind::Soil if x.iter().all(|v| v.abs() < deep) => interior = interior.max(a),
            Kind::Soil => surface = surface.max(a),
        }
    }
    eprintln!(
        "interface at rest ({coupling}): max |a| / (p₀/(ρΔx)): gas {gas:.3e}, \
         soil surface layer {surface:.3e}, soil interior {interior:.3e}"
    );
    (gas, surface, interior)
}

/// A coupled interface at rest stays at rest. The gas side holds to round-off under both
/// couplings: a gas–soil pair weighs (p_A V_A² + p_B V_B²) with the gas particle's corrected
/// gradient, the same as a gas–gas pair at equal pressure whatever the density jump. Under
/// the paper's coupling the soil family includes the gas, so the soil holds to round-off too.
/// Under the pair coupling the soil's surface layer balances a PD surface force (its family
/// is cut at the interface) against SPH pair forces, two different discretisations of the
/// same traction, so only the soil deeper than 2δ is at round-off there; the next test shows
/// that part of that residual lies out of reach of every gas pair (ARCHITECTURE.md).
#[test]
fn coupled_interface_at_rest() {
    let (gas, surface, interior) = interface_accelerations("paper");
    assert!(gas < 1e-12, "paper coupling: gas {gas:e}");
    assert!(surface < 1e-12, "paper coupling: soil surface {surface:e}");
    assert!(
        interior < 1e-12,
        "paper coupling: soil interior {interior:e}"
    );
    let (gas, _surface, interior) = interface_accelerations("pair");
    assert!(gas < 1e-12, "pair coupling: gas {gas:e}");
    assert!(
        interior < 1e-12,
        "pair coupling: soil interior {interior:e}"
    );
}

/// Why the pair coupling cannot hold the soil's surface layer at rest. The residual there is
/// the PD free-surface force of the soil's own families, cut at the interface: a soil particle
/// whose family holds a truncated one feels it down to 2δ = 6 Δx, while the gas reaches the
/// soil only within its support 2h = 2.6 Δx. A soil particle with no gas particle in its
/// neighbour row (which includes the Verlet skin, so it is a superset of its gas pairs) feels
/// exactly what it feels in vacuum, and that is not small: no gas–soil pair force, of any
/// form, acts on it. Under `paper` the gas completes the soil's families and the same
/// particles are at round-off (ARCHITECTURE.md, "Interface at rest").
#[test]
fn pair_coupling_interface_residual_is_the_pd_free_surface_force() {
    let in_gas = interface_block("pair", true);
    let vacuum = interface_block("pair", false);
    let paper = interface_block("paper", true);
    let p = &in_gas.particles;
    let list = in_gas.neighbour_list();
    // the soil particles of the vacuum block, by reference position
    let key = |s: &Simulation<f64, 2>, j: usize| {
        let x = s.particles.x0[j];
        ((x[0] * 1e4).round() as i64, (x[1] * 1e4).round() as i64)
    };
    let find = |s: &Simulation<f64, 2>, at: (i64, i64)| {
        (0..s.len())
            .find(|&j| s.particles.kind[j] == Kind::Soil && key(s, j) == at)
            .unwrap()
    };
    let (mut unreached, mut largest, mut differ, mut paper_max) = (0, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Soil || list.row(i).iter().any(|&j| p.kind[j as usize] == Kind::Gas) {
            continue;
        }
        unreached += 1;
        let x = key(&in_gas, i);
        let a = in_gas.acc[i];
        let b = vacuum.acc[find(&vacuum, x)];
        differ = differ.max((a - b).norm() / INTERFACE_SCALE);
        largest = largest.max(a.norm() / INTERFACE_SCALE);
        paper_max = paper_max.max(paper.acc[find(&paper, x)].norm() / INTERFACE_SCALE);
    }
    eprintln!(
        "pair coupling: {unreached} soil particles out of every gas pair; max |a| there {largest:.3e} \
         p₀/(ρΔx), differs from the block in vacuum by {differ:.1e}; paper {paper_max:.1e}"
    );
    assert!(unreached > 0 && unreached < p.count(Kind::Soil));
    assert!(
        differ < 1e-13,
        "out of the gas's reach the soil feels what it feels in vacuum"
    );
    assert!(
        largest > 0.1,
        "the PD free-surface force reaches past the gas: {largest:e}"
    );
    assert!(paper_max < 1e-12, "paper coupling: {paper_max:e}");
}
