//! The shipped buried-charge cases (`cases/buried_charge_half_space_2d.toml`,
//! `cases/buried_charge_3d.toml`): a charge below the free surface of a sand half-space with
//! absorbing sides and bottom, gravity, geostatic stress, a symmetry plane through the charge
//! and gauges. The 2D case runs to 100 µs (the ground shock past the deepest gauge); the 3D
//! quarter model runs its first steps.

use crate::common::*;
use pdsph::io::gauges::{read_gauges_csv, GaugesCsv};
use pdsph::run::{run_case, RunOptions, RunReport};
use pdsph::Simulation;

fn run_to(file: &str, sets: &[&str], steps: Option<u64>, tag: &str) -> (RunReport, GaugesCsv) {
    let dir = scratch(tag);
    let c = case(file, sets);
    let opts = RunOptions {
        out: Some(dir.clone()),
        overwrite: true,
        threads: Some(2),
        max_steps: steps,
        ..RunOptions::default()
    };
    let r = run_case(&c, file, &opts, &mut |_| {}).expect("run");
    (
        r,
        read_gauges_csv(&dir.join("gauges.csv")).expect("gauges.csv"),
    )
}

/// The time of the largest |value| of column `name`.
fn peak(g: &GaugesCsv, name: &str) -> (f64, f64) {
    let col = g.column(name).expect(name);
    let k = (0..col.len())
        .max_by(|&a, &b| col[a].abs().total_cmp(&col[b].abs()))
        .unwrap();
    (col[k].abs(), g.times[k])
}

/// The 2D half-space case to 100 µs: the gauges (attached to the soil) start at the
/// geostatic stress of their depth, the ground shock's peak pressure and particle velocity
/// fall with range below and beside the charge while its
/// arrival comes later, and between the two deepest gauges the peak travels at a speed between
/// the sand's elastic P-wave speed √(M/ρ) (the limit of a decaying shock) and twice it; the
/// mirror image band holds every soil–gas pair across the plane; the energy balance closes
/// within 1 % (measured −3.4e-4).
#[test]
fn buried_charge_2d_gauges_see_a_decaying_ground_shock_from_a_geostatic_start() {
    let file = "buried_charge_half_space_2d.toml";
    let (r, g) = run_to(file, &["time.end=1e-4"], None, "buried_2d");
    // geostatic start: σ_yy = −ρ⁰ g d at the gauges' particles (on lattice nodes at their depth)
    let (rho, grav) = (1900.0, 9.81);
    for (name, depth) in [("below_30", 0.03), ("below_45", 0.045), ("below_60", 0.06)] {
        let s0 = g.column(&format!("{name}.syy")).unwrap()[0];
        let want = -rho * grav * depth;
        assert!(
            (s0 - want).abs() < 1e-9 * want.abs(),
            "{name}: σ_yy(0) = {s0} against {want}"
        );
    }
    for (set, v) in [
        (["below_30", "below_45", "below_60"], "vy"),
        (["beside_20", "beside_35", "beside_50"], "vx"),
    ] {
        for field in ["pressure", v] {
            let p: Vec<(f64, f64)> = set
                .iter()
                .map(|n| peak(&g, &format!("{n}.{field}")))
                .collect();
            eprintln!("{set:?}: peak {field} and its time {p:?}");
            for w in p.windows(2) {
                assert!(w[1].0 < w[0].0, "the peak decays with range: {p:?}");
                assert!(w[1].1 > w[0].1, "and arrives later: {p:?}");
            }
        }
    }
    let (e, nu) = (150e6, 0.3);
    let m = e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    let c_p = (m / rho).sqrt();
    let speed = 0.015 / (peak(&g, "below_60.pressure").1 - peak(&g, "below_45.pressure").1);
    eprintln!("peak speed between 45 and 60 mm below: {speed:.1} m/s, c_p = {c_p:.1} m/s");
    assert!(
        speed > c_p && speed < 2.0 * c_p,
        "{speed} against c_p {c_p}"
    );
    let s = &r.last;
    let balance = s.total_energy() / r.first.total_energy() - 1.0;
    eprintln!(
        "balance at 100 µs {balance:.3e}, absorbed {:.4e} J",
        s.absorbed
    );
    assert!(balance.abs() < 1e-2, "balance {balance}");
    // the half model's momentum normal to the plane is zero by construction; the rest is the
    // blast's upward push on the ejecta, finite
    assert_eq!(s.momentum[0], 0.0);
    assert!(s.momentum[1].is_finite());
    let sim: Simulation<f64, 2> = sim(file, &[]);
    assert!(sim.mirror().unwrap().band >= 0.02);
}

/// The 2D case's wide image band is what keeps the soil–gas pairs across the plane: with the
/// default band the check warns once the gas near the plane has expanded, with the case's
/// band it stays silent over the same steps.
#[test]
fn buried_charge_2d_image_band_keeps_every_pair_across_the_plane() {
    let file = "buried_charge_half_space_2d.toml";
    let mut narrow: Simulation<f64, 2> = sim(file, &["symmetry.0.band=1e-3"]);
    let mut wide: Simulation<f64, 2> = sim(file, &[]);
    for _ in 0..700 {
        narrow.step().unwrap();
        wide.step().unwrap();
    }
    assert!(narrow.mirror().unwrap().band < wide.mirror().unwrap().band);
    assert!(narrow.mirror().unwrap().band_warning().is_some());
    assert_eq!(wide.mirror().unwrap().band_warning(), None);
}

/// The 3D quarter model: images across both planes, its first steps finite, the momentum
/// normal to the planes zero, the gauges at their geostatic start, and the balance closed.
#[test]
fn buried_charge_3d_quarter_model_runs_from_its_geostatic_state() {
    let file = "buried_charge_3d.toml";
    let (r, g) = run_to(file, &[], Some(20), "buried_3d");
    assert_eq!(r.particles.0, 46_656);
    let s0 = g.column("below_50.szz").unwrap()[0];
    let want = -1900.0 * 9.81 * 0.05;
    assert!((s0 - want).abs() < 1e-9 * want.abs(), "{s0} against {want}");
    let s = &r.last;
    assert_eq!(&s.momentum[..2], &[0.0, 0.0]);
    assert!(s.kinetic > 0.0 && s.max_speed.is_finite());
    let balance = s.total_energy() / r.first.total_energy() - 1.0;
    assert!(balance.abs() < 1e-2, "balance {balance}");
}
