//! SPH validation against exact solutions and conservation laws (docs/method.md §4).

use crate::common::*;
use pdsph::exact::{sedov_radius, Riemann};
use pdsph::linalg::{Matrix, Vector};
use pdsph::neighbour::{make_search, SearchMethod, VerletList};
use pdsph::sph::kernel;
use pdsph::sph::rates::{correction_matrices, SphView};
use pdsph::{Kind, Real, Simulation};

/// Mean |ρ − ρ_exact| over the particles in [−0.5, 0.5] at the end of the Sod case.
fn sod_l1(sets: &[&str]) -> f64 {
    let mut sim = sim::<1>("sod_1d.toml", sets);
    sim.run_until(0.2, |_| Ok(())).unwrap();
    let ex = Riemann::new((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4);
    let p = &sim.particles;
    let (mut l1, mut n) = (0.0, 0);
    for i in 0..p.len() {
        let x = p.x(i)[0];
        if x.abs() <= 0.5 {
            l1 += (p.rho[i] - ex.sample(x / sim.time).0).abs();
            n += 1;
        }
    }
    l1 / n as f64
}

#[test]
fn sod_density_l1_error_is_below_5e_3_and_falls_with_resolution() {
    let shipped = sod_l1(&[]);
    let coarse = sod_l1(&SOD_COARSE);
    let fine = sod_l1(&SOD_FINE);
    eprintln!("Sod density L1: coarse {coarse:.3e}, shipped {shipped:.3e}, fine {fine:.3e}");
    assert!(shipped <= 5e-3, "L1 = {shipped}");
    assert!(shipped < 0.8 * coarse, "coarse {coarse} shipped {shipped}");
    assert!(fine < 0.8 * shipped, "shipped {shipped} fine {fine}");
}

/// The L1 density error of the Sod case at t = 0.15 in the measure PySPH's figure uses: over
/// the particles with |x| < 0.5, sorted by x, Σ |ρ_i − ρ_exact| w_i / (x_last − x_first),
/// w_i half the distance between particle i's two neighbours (the whole distance to the one
/// neighbour at the ends).
fn sod_l1_weighted(sets: &[&str]) -> f64 {
    let mut sim = sim::<1>("sod_1d.toml", sets);
    sim.run_until(0.15, |_| Ok(())).unwrap();
    let ex = Riemann::new((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4);
    let p = &sim.particles;
    let mut pts: Vec<(f64, f64)> = (0..p.len())
        .map(|i| (p.x(i)[0], p.rho[i]))
        .filter(|(x, _)| x.abs() < 0.5)
        .collect();
    pdsph::exact::spacing_weighted_l1(&mut pts, |x| ex.sample(x / sim.time).0)
}

/// The Sod tube in PySPH's measure (720 particles in (−0.5, 0.5) at the shipped spacing)
/// under the paper's scheme (the given initial density, no filter): 3.70e-3, level with
/// PySPH's 3.73e-3, and first order under refinement (7.29e-3 at 360, 1.91e-3 at 1440).
/// Half of it is the contact, where the particle that started at the interface keeps the
/// density of the start (0.81 against 0.43): its density is integrated by the continuity
/// equation and no velocity gradient corrects it later. The artificial conductivity does not
/// remove that particle's excess and smears the contact further (5.30e-3 at α_u = 2,
/// pressure signal), so the Sod case runs without it.
#[test]
fn sod_l1_in_the_spacing_weighted_measure_at_t_0_15() {
    let shipped = sod_l1_weighted(&SOD_PAPER);
    let coarse = sod_l1_weighted(&[&SOD_COARSE[..], &SOD_PAPER].concat());
    let with_conductivity = sod_l1_weighted(&[
        SOD_PAPER[0],
        SOD_PAPER[1],
        "sph.conductivity=2.0",
        "sph.conductivity_signal=\"pressure\"",
    ]);
    eprintln!(
        "Sod L1 (spacing-weighted, t = 0.15, the paper's scheme): 360 particles {coarse:.3e}, 720 {shipped:.3e}, 720 with conductivity {with_conductivity:.3e}"
    );
    assert!(shipped < 3.8e-3, "{shipped}");
    assert!(shipped < 0.6 * coarse, "{coarse} {shipped}");
    assert!(with_conductivity > shipped);
}

/// The paper's scheme on the Sod tube: the given initial density and no Shepard filter (the
/// shipped case sets both, docs/method.md §4.4a, §4.4b).
const SOD_PAPER: [&str; 2] = ["sph.initial_density=\"given\"", "sph.shepard_steps=0"];

/// The Sod tube at half the shipped resolution (360 particles in (−0.5, 0.5)), Δt doubled.
const SOD_COARSE: [&str; 3] = [
    "region.0.spacing=0.0015625",
    "region.1.spacing=0.0125",
    "time.dt=2.5e-4",
];

/// The Sod tube at twice the shipped resolution (1,440 particles), Δt halved.
const SOD_FINE: [&str; 3] = [
    "region.0.spacing=0.000390625",
    "region.1.spacing=0.003125",
    "time.dt=6.25e-5",
];

/// The Sod tube started from the Shepard-normalised summation density
/// (`sph.initial_density = "shepard"`, docs/method.md §4.4a): the jump at the contact is
/// smoothed over the kernel at t = 0, so the particles there do not carry the start-up's
/// density excess. The L1 error (PySPH's measure) falls by about a fifth at each of three
/// resolutions (360: 7.29e-3 to 5.70e-3; 720: 3.70e-3 to 2.99e-3; 1440: 1.91e-3 to
/// 1.53e-3), and the scheme stays first order.
#[test]
fn sod_from_the_shepard_summation_density_lowers_the_l1_error_at_three_resolutions() {
    let shepard = ["sph.initial_density=\"shepard\"", "sph.shepard_steps=0"];
    let mut errors = Vec::new();
    for sets in [&SOD_COARSE[..], &[], &SOD_FINE[..]] {
        let given = sod_l1_weighted(&[sets, &SOD_PAPER].concat());
        errors.push((given, sod_l1_weighted(&[sets, &shepard].concat())));
    }
    eprintln!("Sod L1 (given; shepard) at 360, 720, 1440 particles: {errors:?}");
    for &(given, summed) in &errors {
        assert!(summed < 0.85 * given, "{summed} against {given}");
    }
    assert!(errors[1].1 < 3.05e-3, "{}", errors[1].1);
    assert!(errors[1].1 < 0.6 * errors[0].1 && errors[2].1 < 0.6 * errors[1].1);
}

/// The Sod tube as shipped: the periodic Shepard filter of the density (`sph.shepard_steps`,
/// docs/method.md §4.4b) on top of the Shepard start: the density is re-summed every 110
/// steps (every 0.01375 at the shipped Δt; the interval in steps is kept under refinement of
/// Δx and Δt together), which takes out the contact's start-up excess that the continuity
/// equation otherwise carries to the end. Measured (PySPH's measure, t = 0.15): 4.48e-3,
/// 2.46e-3, 1.35e-3 at 360, 720, 1440 particles, against 5.70e-3, 2.99e-3, 1.53e-3 with the
/// Shepard start alone: below 2.5e-3 at 720 (PySPH 3.73e-3), lower at each resolution, and
/// first order.
#[test]
fn sod_as_shipped_with_the_periodic_shepard_filter_is_below_2_5e_3_at_720_particles() {
    let mut errors = Vec::new();
    for sets in [&SOD_COARSE[..], &[], &SOD_FINE[..]] {
        let start = [sets, &["sph.shepard_steps=0"]].concat();
        errors.push((sod_l1_weighted(&start), sod_l1_weighted(sets)));
    }
    eprintln!("Sod L1 (Shepard start; and the filter every 110 steps) at 360, 720, 1440 particles: {errors:?}");
    for &(start, filtered) in &errors {
        assert!(filtered < 0.93 * start, "{filtered} against {start}");
    }
    assert!(errors[1].1 <= 2.5e-3, "{}", errors[1].1);
    assert!(errors[1].1 < 0.6 * errors[0].1 && errors[2].1 < 0.6 * errors[1].1);
}

/// The shock radius: the density peak's ([`pdsph::exact::density_peak_radius`]).
fn shock_radius<const D: usize>(sim: &Simulation<f64, D>) -> f64 {
    let p = &sim.particles;
    let r: Vec<f64> = (0..p.len()).map(|i| p.x(i).norm()).collect();
    pdsph::exact::density_peak_radius(&r, &p.rho, 0.5)
}

fn sedov<const D: usize>(sets: &[&str], end: f64) -> f64 {
    let case = if D == 2 {
        "sedov_2d.toml"
    } else {
        "sedov_3d.toml"
    };
    let mut sim = sim::<D>(case, sets);
    sim.run_until(end, |_| Ok(())).unwrap();
    let r = shock_radius(&sim);
    let exact = sedov_radius(D, 1.0, 1.0, sim.time);
    let e = r / exact - 1.0;
    eprintln!(
        "Sedov {D}D {sets:?}: R = {r:.4}, exact {exact:.4}, error {:+.2} %",
        100.0 * e
    );
    e
}

/// The shipped Sedov cases carry the artificial conductivity (α_u = 2, pressure signal;
/// docs/method.md §4.7a) and its time-step bound: the shock radius is within 1 % of the exact
/// one in 2D at the shipped spacing and twice it, and in 3D at the shipped spacing, where the
/// paper's scheme (`sph.conductivity = 0`) is +2.6 % (2D) and −2.0 % (3D) off. Measured: 2D
/// +0.11 % (Δx = 0.02), +0.06 % (0.01), −0.51 % (0.005); 3D −0.51 % (1/30).
#[test]
fn sedov_as_shipped_within_1_percent_where_the_paper_s_scheme_is_not() {
    let coarse = sedov::<2>(&["region.0.spacing=0.02", "region.1.radius=0.04"], 0.1);
    let shipped = sedov::<2>(&[], 0.1);
    let three = sedov::<3>(&[], 0.05);
    for e in [coarse, shipped, three] {
        assert!(e.abs() < 0.01, "error {e}");
    }
    let paper = sedov::<2>(&["sph.conductivity=0"], 0.1);
    assert!(paper.abs() > 0.02, "the paper's scheme: {paper}");
    let paper = sedov::<3>(&["sph.conductivity=0"], 0.05);
    assert!(paper.abs() > 0.015, "the paper's scheme: {paper}");
}

/// The paper's scheme (no conductivity) on the shipped 2D case: within 3 %.
#[test]
fn sedov_2d_shock_radius_in_the_paper_s_scheme_within_3_percent() {
    let e = sedov::<2>(&["sph.conductivity=0"], 0.1);
    assert!(e.abs() < 0.03, "error {e}");
}

/// The shipped 3D case (Δx = 1/30, R ≈ 9 Δx) at Δx = 1/48 (R ≈ 15 Δx) in a box of ±0.42 (the
/// shock is at 0.31), with the energy deposited within 1.5 Δx as in the shipped case: within
/// 1 % (measured +0.40 %; +0.30 % at 1/60, −0.51 % at 1/30). Without the conductivity's
/// time-step bound this run goes unstable at its fifth step (dt D_A reached ≈ 1).
#[test]
fn sedov_3d_shock_radius_at_1_48_within_1_percent() {
    let e = sedov::<3>(
        &[
            "region.0.spacing=0.020833333333333332",
            "region.0.min=[-0.42,-0.42,-0.42]",
            "region.0.max=[0.42,0.42,0.42]",
            "region.1.radius=0.03125",
        ],
        0.05,
    );
    assert!(e.abs() < 0.01, "error {e}");
}

#[test]
fn isolated_gas_conserves_momentum_to_round_off_and_energy_to_1e_3() {
    let mut sim = sim::<3>("gas_ball_3d.toml", &["time.end=5e-6"]);
    let s0 = sim.summary();
    let mut worst_p: f64 = 0.0;
    sim.run_until(5e-6, |s| {
        let su = s.summary();
        let p = su.momentum.iter().map(|x| x.abs()).fold(0.0, f64::max);
        worst_p = worst_p.max(p / su.momentum_scale.max(1e-300));
        Ok(())
    })
    .unwrap();
    let s1 = sim.summary();
    let e0 = s0.kinetic + s0.internal;
    let e1 = s1.kinetic + s1.internal;
    eprintln!(
        "gas ball: |Σ m v| / Σ m|v| ≤ {worst_p:.2e}, energy drift {:.3e}, KE fraction {:.3}",
        e1 / e0 - 1.0,
        s1.kinetic / e1
    );
    assert!(worst_p < 1e-13, "momentum drift {worst_p}");
    assert!(
        (e1 / e0 - 1.0).abs() < 1e-3,
        "energy drift {}",
        e1 / e0 - 1.0
    );
    // the gas really expanded: a good part of the energy is kinetic by now
    assert!(s1.kinetic > 0.2 * e1);
}

/// Uniform compression v = −c x gives ρ̇ = D c ρ at interior particles, and the corrected
/// gradient of a linear field is exact there.
fn linear_fields<T: Real, const D: usize>(tol: f64) {
    let n = [21usize, 13, 9][D - 1];
    let dx = 0.1;
    let mut x = Vec::new();
    let total = n.pow(D as u32);
    for k in 0..total {
        let mut t = k;
        let mut v = Vector::<T, D>::zeros();
        for d in 0..D {
            // a slightly irregular lattice
            let j = t % n;
            t /= n;
            v[d] = T::lit(
                (j as f64 - (n / 2) as f64) * dx + 0.013 * dx * ((k * 7 + d * 3) % 5) as f64,
            );
        }
        x.push(v);
    }
    let m = x.len();
    let h = vec![T::lit(1.3 * dx); m];
    let mass = vec![T::lit(dx.powi(D as i32)); m];
    let rho = vec![T::one(); m];
    let kind = vec![Kind::Gas; m];
    let reach: Vec<T> = h.iter().map(|&h| h * T::lit(2.0)).collect();
    let all = vec![true; m];
    let mut list = VerletList::new(make_search::<T, D>(SearchMethod::Grid), T::zero());
    list.update(&x, &reach, &all, &all);
    let z = vec![T::zero(); m];
    let v0 = vec![Vector::<T, D>::zeros(); m];
    let view = SphView {
        x: &x,
        v: &v0,
        mass: &mass,
        rho: &rho,
        p: &z,
        c: &z,
        h: &h,
        kind: &kind,
        e: &z,
        alpha: &vec![T::one(); m],
    };
    let params = pdsph::sph::SphParams {
        alpha: T::one(),
        beta: T::lit(2.0),
        epsilon: T::lit(0.01),
        corrected_gradient: true,
        guard: T::lit(0.3),
        eta: T::lit(1.3),
        conductivity: T::zero(),
        conductivity_signal: Default::default(),
        switch: None,
        shepard_steps: 0,
    };
    let mut minv = vec![Matrix::<T, D>::identity(); m];
    correction_matrices(&view, &list.list, &params, &mut minv);
    let g = Vector::<T, D>::from_fn(|d, _| T::lit([3.0, -2.0, 0.5][d]));
    let f = |p: &Vector<T, D>| g.dot(p) + T::one();
    let mut checked = 0;
    for i in 0..m {
        if x[i]
            .iter()
            .any(|c| c.to_f64().abs() > ((n / 2) as f64 - 2.5) * dx)
        {
            continue;
        }
        let mut grad = Vector::<T, D>::zeros();
        for &j in list.list.row(i) {
            let j = j as usize;
            let xij = x[i] - x[j];
            let r = xij.norm();
            let gw = kernel::grad_w::<T, D>(&xij, r, h[i]);
            grad += minv[i] * gw * ((f(&x[j]) - f(&x[i])) * mass[j] / rho[j]);
        }
        let err = (grad - g).norm().to_f64() / g.norm().to_f64();
        assert!(
            err < tol,
            "particle {i}: corrected gradient {grad:?} vs {g:?} (rel. error {err:e})"
        );
        checked += 1;
    }
    assert!(checked > 0);
}

#[test]
fn corrected_gradient_of_linear_fields_is_exact_in_1d_2d_3d() {
    linear_fields::<f64, 1>(1e-12);
    linear_fields::<f64, 2>(1e-12);
    linear_fields::<f64, 3>(1e-12);
    linear_fields::<f32, 1>(2e-4);
    linear_fields::<f32, 2>(2e-4);
    linear_fields::<f32, 3>(2e-4);
}

#[test]
fn uniform_compression_gives_d_c_rho_and_a_blob_edge_accelerates_outward() {
    // v = −c x on the gas ball lattice: interior ρ̇ = D c ρ
    let mut s = sim::<3>("gas_ball_3d.toml", &[]);
    let c = 1000.0;
    for i in 0..s.particles.len() {
        s.particles.v[i] = -s.particles.x0[i] * c;
    }
    let s = Simulation::new(s.particles.clone(), s.materials.clone(), s.settings.clone()).unwrap();
    let p = &s.particles;
    let mut checked = 0;
    for i in 0..p.len() {
        let xi = p.x0[i];
        if xi.iter().all(|v| v.abs() < 0.0015) {
            let rate = s.drho[i] / (3.0 * c * p.rho[i]);
            assert!((rate - 1.0).abs() < 1e-10, "ρ̇/(Dcρ) = {rate}");
            checked += 1;
        }
        // a corner particle is pushed outward
        if xi.iter().all(|v| v.abs() > 0.0049) {
            assert!(s.acc[i].dot(&xi) > 0.0, "corner acceleration points inward");
        }
    }
    assert!(checked >= 8);
}

/// A gas box graded 2 : 1 (docs/method.md §2.2): `core_nodes` nodes at spacing Δx over the
/// core, intervals of 2Δx outside it on every side.
fn graded_gas_case(d: usize) -> String {
    let (n, dx) = ([0, 0, 13, 9][d], 0.001);
    let half = 0.5 * (n - 1) as f64 * dx; // the core's half side
    let outer = 4; // intervals of 2Δx between the core and each face
    let l = half + outer as f64 * 2.0 * dx;
    let v = |x: f64| format!("[{}]", vec![format!("{x:?}"); d].join(", "));
    format!(
        "version = 1\ndimension = {d}\n[time]\ndt = 1e-9\nend = 1e-8\n\
         [[material]]\nname = \"gas\"\nmodel = \"ideal_gas\"\ndensity = 1.2\ngamma = 1.4\npressure = 1e5\n\
         [[region]]\nmaterial = \"gas\"\nshape = \"box\"\nmin = {}\nmax = {}\n\
         grading = {{ core_min = {}, core_max = {}, core_nodes = {n}, outer_intervals = {outer} }}\n",
        v(-l),
        v(l),
        v(-half),
        v(half)
    )
}

/// SPH on graded particles: the initial smoothing length follows the local spacing,
/// h = η V^{1/D} with the node's volume, and the corrected gradient (16)–(17) of a linear
/// field is exact to round-off at every particle whose support lies inside the box, on both
/// sides of a 2 : 1 change of spacing (2D and 3D), as on a uniform lattice.
#[test]
fn graded_gas_smoothing_lengths_and_corrected_gradient() {
    // the loops index several particle arrays at once
    #[allow(clippy::needless_range_loop)]
    fn check<const D: usize>() {
        let text = graded_gas_case(D);
        let case = pdsph::Case::from_str_with("graded gas", &text, &[]).unwrap();
        let sim = Simulation::<f64, D>::from_case(&case, "graded gas").unwrap();
        let p = &sim.particles;
        // the initial h from the local volume
        for i in 0..p.len() {
            let want = 1.3 * p.volume0[i].powf(1.0 / D as f64);
            assert!(
                (p.h[i] - want).abs() <= 1e-15 * want,
                "h[{i}] = {} vs {want}",
                p.h[i]
            );
        }
        let (hmin, hmax) =
            p.h.iter()
                .fold((f64::MAX, 0.0f64), |(a, b), &h| (a.min(h), b.max(h)));
        assert!(
            hmax > 1.9 * hmin,
            "the lattice is graded: h in {hmin:e} .. {hmax:e}"
        );
        let list = sim.neighbour_list();
        let vol: Vec<f64> = (0..p.len()).map(|i| p.mass[i] / p.rho[i]).collect();
        let view = SphView {
            x: &p.x0,
            v: &p.v,
            mass: &p.mass,
            rho: &p.rho,
            p: &p.p,
            c: &p.c,
            h: &p.h,
            kind: &p.kind,
            e: &p.e,
            alpha: &p.alpha,
        };
        let params = pdsph::sph::SphParams {
            alpha: 1.0,
            beta: 2.0,
            epsilon: 0.01,
            corrected_gradient: true,
            guard: 0.3,
            eta: 1.3,
            conductivity: 0.0,
            conductivity_signal: Default::default(),
            switch: None,
            shepard_steps: 0,
        };
        let mut minv = vec![Matrix::<f64, D>::identity(); p.len()];
        correction_matrices(&view, list, &params, &mut minv);
        let g = Vector::<f64, D>::from_fn(|d, _| [3.0, -2.0, 0.5][d]);
        let f = |x: &Vector<f64, D>| g.dot(x) + 1.0;
        let lmax = p.x0.iter().map(|x| x.amax()).fold(0.0, f64::max);
        let (mut fine, mut coarse, mut worst) = (0, 0, 0.0f64);
        for i in 0..p.len() {
            // a support of 2 h_AB ≤ h_i + h_max inside the box
            if p.x0[i].amax() + p.h[i] + hmax > lmax {
                continue;
            }
            let mut grad = Vector::<f64, D>::zeros();
            for &j in list.row(i) {
                let j = j as usize;
                let xij = p.x0[i] - p.x0[j];
                let r = xij.norm();
                let hab = 0.5 * (p.h[i] + p.h[j]);
                if r == 0.0 || r >= 2.0 * hab {
                    continue;
                }
                let gw = kernel::grad_w::<f64, D>(&xij, r, hab);
                grad += minv[i] * gw * ((f(&p.x0[j]) - f(&p.x0[i])) * vol[j]);
            }
            worst = worst.max((grad - g).norm() / g.norm());
            if p.h[i] < 1.2 * hmin {
                fine += 1;
            } else {
                coarse += 1;
            }
        }
        assert!(
            fine > 0 && coarse > 0,
            "both sides checked: {fine} fine, {coarse} coarse"
        );
        assert!(worst < 1e-12, "{D}D: corrected gradient error {worst:e}");
        eprintln!("graded gas {D}D: {fine} fine and {coarse} other particles, worst {worst:.1e}");
    }
    check::<2>();
    check::<3>();
}

/// The planar Noh case's densities at `t`: the mean over the plateau 0.05 < |x| < 0.15
/// (exact 4) and over the centre |x| < 0.005 (two spacings each side at the shipped
/// Δx = 0.0025; exact 4).
fn planar_noh(sets: &[&str]) -> (f64, f64) {
    let mut sim = sim::<1>("noh_1d.toml", sets);
    sim.run_until(0.6, |_| Ok(())).unwrap();
    let p = &sim.particles;
    let mean = |lo: f64, hi: f64| {
        let (mut s, mut n) = (0.0, 0);
        for i in 0..p.len() {
            let x = p.x(i)[0].abs();
            if x >= lo && x < hi {
                s += p.rho[i];
                n += 1;
            }
        }
        assert!(n >= 4, "{n} particles in [{lo}, {hi})");
        s / n as f64
    };
    let (plateau, centre) = (mean(0.05, 0.15), mean(0.0, 0.005));
    eprintln!("planar Noh {sets:?}: plateau {plateau:.4}, centre {centre:.4} (exact 4)");
    (plateau, centre)
}

/// The planar Noh problem (`cases/noh_1d.toml`, γ = 5/3, streams at ±1, t = 0.6,
/// Δx = 0.0025): with the case's artificial conductivity the plateau is within 2 % of 4
/// (measured +1.95 %) and the centre within 5 % (−4.1 %); the paper's scheme (no
/// conductivity) over-shoots the plateau by 5.3 % and its wall heating takes the centre's
/// smallest density to 2.2. With Δx and dt halved the discrete problem is self-similar, so
/// the plateau is the same and the centre's dip narrower (−1.8 % over the same |x|).
#[test]
fn planar_noh_with_conductivity_plateau_within_2_and_centre_within_5_percent() {
    let (plateau, centre) = planar_noh(&[]);
    assert!((plateau / 4.0 - 1.0).abs() < 0.02, "plateau {plateau}");
    assert!((centre / 4.0 - 1.0).abs() < 0.05, "centre {centre}");
    let (paper, _) = planar_noh(&["sph.conductivity=0"]);
    assert!(paper / 4.0 - 1.0 > 0.04, "the paper's scheme: {paper}");
    let (fine, fine_centre) = planar_noh(&["region.0.spacing=0.00125", "time.dt=1.25e-4"]);
    assert!((fine / plateau - 1.0).abs() < 1e-3, "{fine} {plateau}");
    assert!(
        (fine_centre / 4.0 - 1.0).abs() < (centre / 4.0 - 1.0).abs(),
        "{fine_centre} {centre}"
    );
}

/// The Noh problems' initial velocity is the converging field v = −v₀ (X − c)/|X − c| with
/// v₀ = 1 and c the origin, exactly (zero at the centre).
fn assert_converging_field<const D: usize>(p: &pdsph::Particles<f64, D>) {
    for i in 0..p.len() {
        let x = p.x0[i];
        let r = x.norm();
        if r == 0.0 {
            assert_eq!(p.v[i], Vector::<f64, D>::zeros());
        } else {
            assert!((p.v[i] + x / r).norm() < 1e-15, "{:?} at {x:?}", p.v[i]);
        }
    }
}

/// The exact cylindrical Noh density at radius `r` and time `t` (γ = 5/3, ρ₀ = 1, v₀ = 1):
/// 16 inside the shock r_s = t/3, ρ₀ (1 + t/r) outside it (Noh 1987).
fn noh_cylindrical_density(r: f64, t: f64) -> f64 {
    if r < t / 3.0 {
        16.0
    } else {
        1.0 + t / r
    }
}

/// The shipped cylindrical Noh case (`cases/noh_2d.toml`): the initial velocity is the
/// converging field v = −v₀ (X − c)/|X − c| exactly (zero at the centre); at t = 0.6 the
/// pre-shock gas follows ρ₀ (1 + t/r) within 2 % (measured +0.26 % over 0.25 < r < 0.35) and
/// the plateau inside the shock is 16 within 10 % (measured +8.4 % over 0.06 < r < 0.18; the
/// centre's wall heating takes the mean density over r < 0.04 to 11.9). These are the present
/// scheme's figures: the accuracy targets (plateau within 2 %, centre within 5 %) are not
/// reached yet.
#[test]
fn cylindrical_noh_converging_flow_and_its_pre_shock_and_plateau_densities() {
    let mut sim = sim::<2>("noh_2d.toml", &[]);
    assert_converging_field(&sim.particles);
    sim.run_until(0.6, |_| Ok(())).unwrap();
    let t = sim.time;
    let p = &sim.particles;
    let band = |lo: f64, hi: f64| -> (f64, f64) {
        let (mut got, mut want, mut n) = (0.0, 0.0, 0);
        for i in 0..p.len() {
            let r = p.x(i).norm();
            if r > lo && r < hi {
                got += p.rho[i];
                want += noh_cylindrical_density(r, t);
                n += 1;
            }
        }
        assert!(n > 100, "{n} particles in ({lo}, {hi})");
        (got / n as f64, want / n as f64)
    };
    let (pre, pre_exact) = band(0.25, 0.35);
    let (plateau, _) = band(0.06, 0.18);
    let (centre, _) = band(0.0, 0.04);
    eprintln!(
        "cylindrical Noh at t = {t}: pre-shock ρ {pre:.4} against {pre_exact:.4}, plateau {plateau:.3} against 16, r < 0.04: {centre:.3}"
    );
    assert!((pre / pre_exact - 1.0).abs() < 0.02, "{pre} {pre_exact}");
    assert!((plateau / 16.0 - 1.0).abs() < 0.10, "{plateau}");
    // with the artificial conductivity the plateau is within 2 % (measured +0.18 %)
    let mut cond = crate::common::sim::<2>(
        "noh_2d.toml",
        &[
            "sph.conductivity=2.0",
            "sph.conductivity_signal=\"pressure\"",
        ],
    );
    cond.run_until(0.6, |_| Ok(())).unwrap();
    let p = &cond.particles;
    let (mut s, mut n) = (0.0, 0);
    for i in 0..p.len() {
        let r = p.x(i).norm();
        if r > 0.06 && r < 0.18 {
            s += p.rho[i];
            n += 1;
        }
    }
    let plateau = s / n as f64;
    eprintln!("cylindrical Noh with conductivity: plateau {plateau:.3} against 16");
    assert!((plateau / 16.0 - 1.0).abs() < 0.02, "{plateau}");
}

/// The spherical Noh problem (`cases/noh_3d.toml`, γ = 5/3, v₀ = 1) at Δx = 0.075 (13,205
/// particles): the initial velocity is −(X − c)/|X − c| exactly; at t = 0.6 the pre-shock gas
/// over 0.34 < r < 0.40 follows ρ₀ (1 + t/r)² within 5 % (measured +3.0 %) and the mass
/// inside r = 0.4 is that of the initial ball of radius 0.4 + t within 3 % (measured −1.6 %;
/// inside r = 0.3, −8.6 %, and −2.4 % at the shipped Δx = 0.05). The shocked gas falls far
/// short of the exact 64: over 0.06 < r < 0.18 its mean density is 20.9 here and 35.5 at
/// Δx = 0.05, with wall heating at the centre (docs/method.md §9 has the figures).
#[test]
fn spherical_noh_converging_flow_its_pre_shock_density_and_the_mass_it_brings_in() {
    let mut sim = sim::<3>("noh_3d.toml", &["region.0.spacing=0.075"]);
    let p = &sim.particles;
    assert_converging_field(p);
    let m = p.mass[0];
    assert!(p.mass.iter().all(|&x| x == m));
    sim.run_until(0.6, |_| Ok(())).unwrap();
    let t = sim.time;
    let p = &sim.particles;
    let r: Vec<f64> = (0..p.len()).map(|i| p.x(i).norm()).collect();
    let (mut got, mut want, mut n) = (0.0, 0.0, 0);
    for (&ri, &rho) in r.iter().zip(&p.rho) {
        if ri > 0.34 && ri < 0.40 {
            got += rho;
            want += (1.0 + t / ri).powi(2);
            n += 1;
        }
    }
    assert!(n > 500, "{n} particles in the pre-shock band");
    let pre = got / want - 1.0;
    let inside = |r0: f64| m * r.iter().filter(|&&x| x < r0).count() as f64;
    let ball = |r0: f64| 4.0 / 3.0 * std::f64::consts::PI * (r0 + t).powi(3);
    let mass = inside(0.4) / ball(0.4) - 1.0;
    let shocked: Vec<f64> = (0..p.len())
        .filter(|&i| r[i] > 0.06 && r[i] < 0.18)
        .map(|i| p.rho[i])
        .collect();
    let plateau = shocked.iter().sum::<f64>() / shocked.len() as f64;
    eprintln!(
        "spherical Noh at t = {t}, Δx = 0.075: pre-shock ρ {:+.2} % of exact, mass inside r = 0.4 {:+.2} %, inside 0.3 {:+.2} %; mean ρ over 0.06 < r < 0.18 {plateau:.2} against 64",
        100.0 * pre,
        100.0 * mass,
        100.0 * (inside(0.3) / ball(0.3) - 1.0)
    );
    assert!(pre.abs() < 0.05, "pre-shock {pre}");
    assert!(mass.abs() < 0.03, "mass {mass}");
}

/// The SPH speed benchmark counts exactly the pairs inside the support: on the 31³ lattice of
/// `cases/gas_blast_3d.toml` (h = 1.3 Δx, support 2.6 Δx) the pairs inside are the lattice
/// offsets n with 0 < |n|² ≤ 6 (|n|² = 7 is no sum of three squares, 8 lies outside), so each
/// evaluation has Σ_n Π_k (31 − |n_k|) directed entries inside while h stays within
/// (√6/2, √8/2) Δx, as it does over the first steps. Energy and momentum hold as for the other
/// gas cases.
#[test]
fn gas_blast_benchmark_counts_the_lattice_pairs_inside_the_support() {
    let runs = pdsph::bench::gas_blast(&[1], 3, None, |_| {}).unwrap();
    let r = &runs[0];
    assert_eq!(r.particles, 31 * 31 * 31);
    assert_eq!(r.evaluations, 3, "one per step");
    let mut per_eval: u64 = 0;
    for a in -2i64..=2 {
        for b in -2i64..=2 {
            for c in -2i64..=2 {
                let n2 = a * a + b * b + c * c;
                if n2 > 0 && n2 <= 6 {
                    per_eval += [a, b, c]
                        .iter()
                        .map(|k| (31 - k.abs()) as u64)
                        .product::<u64>();
                }
            }
        }
    }
    assert_eq!(r.inside, 3 * per_eval);
    assert!(r.per_interaction_ns() > 0.0 && r.per_particle_step_us() > 0.0);
    let csv = pdsph::bench::gas_blast_csv(&runs);
    assert_eq!(csv.lines().count(), 2);
    assert!(csv.lines().nth(1).unwrap().starts_with("1,3,29791,"));
}
