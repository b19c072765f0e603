//! The accuracy figures (Sod L1, Sedov shock radii, planar, cylindrical and spherical Noh, the
//! 3D P-wave front) of the shipped cases with `--set` overrides: `cargo run --release
//! --example accuracy -- TEST [KEY=VALUE ...]`, TEST one of sod, sod-coarse, sod-fine,
//! sedov2, sedov3, sedov3-fine, noh1, noh2, noh3, pwave.

use pdsph::exact::{sedov_radius, Riemann};
use pdsph::session::{Column, DynSimulation};
use pdsph::Case;
use std::path::Path;

/// The positions and densities of a state (the final CSV's columns, in particle-id order).
struct State {
    x: Vec<[f64; 3]>,
    rho: Vec<f64>,
    time: f64,
}

impl State {
    fn of(sim: &DynSimulation) -> Self {
        let cols = sim.columns();
        let real = |name: &str| match cols.iter().find(|c| c.0 == name) {
            Some((_, Column::Real(v))) => v.clone(),
            _ => unreachable!("the final CSV has a real column {name}"),
        };
        let (x, y, z) = (real("x"), real("y"), real("z"));
        State {
            x: (0..x.len()).map(|i| [x[i], y[i], z[i]]).collect(),
            rho: real("rho"),
            time: sim.time(),
        }
    }

    fn len(&self) -> usize {
        self.rho.len()
    }

    /// |x| of particle i.
    fn r(&self, i: usize) -> f64 {
        self.x[i].iter().map(|c| c * c).sum::<f64>().sqrt()
    }
}

/// Runs a shipped case (with overrides) to `end` and returns its state.
fn run(name: &str, sets: &[String], end: f64) -> (DynSimulation, State) {
    let mut sim = DynSimulation::from_case(&case(name, sets), name).unwrap();
    sim.run_until(end).unwrap();
    let st = State::of(&sim);
    (sim, st)
}

fn case(name: &str, sets: &[String]) -> Case {
    Case::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("cases")
            .join(name),
        sets,
    )
    .unwrap()
}

/// L1 of ρ over |x| < 0.5 weighted by half the neighbour distance, over x_last − x_first.
fn sod(sets: &[String]) {
    let (_, p) = run("sod_1d.toml", sets, 0.15);
    let ex = Riemann::new((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4);
    let mut pts: Vec<(f64, f64)> = (0..p.len())
        .map(|i| (p.x[i][0], p.rho[i]))
        .filter(|(x, _)| x.abs() < 0.5)
        .collect();
    let n = pts.len();
    let l1 = pdsph::exact::spacing_weighted_l1(&mut pts, |x| ex.sample(x / p.time).0);
    println!("sod t={:.4} n={n} L1w={l1:.4e}", p.time);
}

fn shock_radius(p: &State) -> f64 {
    let r: Vec<f64> = (0..p.len()).map(|i| p.r(i)).collect();
    pdsph::exact::density_peak_radius(&r, &p.rho, 0.5)
}

fn sedov(d: usize, sets: &[String], end: f64) {
    let name = if d == 2 {
        "sedov_2d.toml"
    } else {
        "sedov_3d.toml"
    };
    let mut sim = DynSimulation::from_case(&case(name, sets), name).unwrap();
    let e0 = sim.summary();
    sim.run_until(end).unwrap();
    let p = State::of(&sim);
    let r = shock_radius(&p);
    let exact = sedov_radius(d, 1.0, 1.0, p.time);
    let e1 = sim.summary();
    let t0 = e0.kinetic + e0.internal;
    let t1 = e1.kinetic + e1.internal;
    println!(
        "sedov{d} t={:.4} R={r:.4} exact={exact:.4} err={:+.3}% energy {:+.2e}",
        p.time,
        100.0 * (r / exact - 1.0),
        (t1 - t0) / t0
    );
}

/// Planar Noh: ρ = 1, v = ∓1 towards x = 0, γ = 5/3, to t = 0.6: plateau 4 inside |x| < 0.2.
fn noh1(sets: &[String]) {
    let (_, p) = run("noh_1d.toml", sets, 0.6);
    let (mut s, mut n, mut cmin, mut cs, mut cn) = (0.0, 0, f64::INFINITY, 0.0, 0);
    for i in 0..p.len() {
        let x = p.x[i][0].abs();
        if x > 0.05 && x < 0.15 {
            s += p.rho[i];
            n += 1;
        }
        if x < 0.02 {
            cmin = cmin.min(p.rho[i]);
        }
        if x < 0.005 {
            cs += p.rho[i];
            cn += 1;
        }
    }
    println!(
        "noh1 plateau(0.05<|x|<0.15)={:.4} ({:+.2}%) centre(|x|<0.005)={:.4} ({:+.2}%) min(|x|<0.02)={cmin:.4}",
        s / n as f64,
        100.0 * (s / n as f64 / 4.0 - 1.0),
        cs / cn as f64,
        100.0 * (cs / cn as f64 / 4.0 - 1.0)
    );
}

fn noh2(sets: &[String]) {
    let (_, p) = run("noh_2d.toml", sets, 0.6);
    let t = p.time;
    let band = |lo: f64, hi: f64| -> f64 {
        let (mut got, mut n) = (0.0, 0);
        for i in 0..p.len() {
            let r = p.r(i);
            if r > lo && r < hi {
                got += p.rho[i];
                n += 1;
            }
        }
        got / n as f64
    };
    let pre = band(0.25, 0.35);
    let mut want = 0.0;
    let mut n = 0;
    for i in 0..p.len() {
        let r = p.r(i);
        if r > 0.25 && r < 0.35 {
            want += 1.0 + t / r;
            n += 1;
        }
    }
    println!(
        "noh2 pre={:+.2}% plateau={:.3} ({:+.2}%) centre(r<0.04)={:.3}",
        100.0 * (pre / (want / n as f64) - 1.0),
        band(0.06, 0.18),
        100.0 * (band(0.06, 0.18) / 16.0 - 1.0),
        band(0.0, 0.04)
    );
}

/// Spherical Noh (`cases/noh_3d.toml`): γ = 5/3, v₀ = 1, to t = 0.6; exact ρ = 64 inside
/// r_s = 0.2, (1 + t/r)² outside, and the mass inside any r ≥ r_s that of the initial ball
/// of radius r + t.
fn noh3(sets: &[String]) {
    let (_, p) = run("noh_3d.toml", sets, 0.6);
    let t = p.time;
    // every particle of the ρ₀ = 1 lattice has the mass Δx³
    let dx = case("noh_3d.toml", sets).regions[0].spacing.unwrap();
    let m = dx.powi(3);
    let band = |lo: f64, hi: f64, f: &dyn Fn(f64) -> f64| -> (f64, f64) {
        let (mut got, mut want, mut n) = (0.0, 0.0, 0);
        for i in 0..p.len() {
            let r = p.r(i);
            if r > lo && r < hi {
                got += p.rho[i];
                want += f(r);
                n += 1;
            }
        }
        (got / n as f64, want / n as f64)
    };
    let (pre, want) = band(0.34, 0.40, &|r| (1.0 + t / r).powi(2));
    let (plateau, _) = band(0.06, 0.18, &|_| 64.0);
    let (centre, _) = band(0.0, 0.04, &|_| 64.0);
    let inside = |r0: f64| -> f64 { m * (0..p.len()).filter(|&i| p.r(i) < r0).count() as f64 };
    let exact = |r0: f64| 4.0 / 3.0 * std::f64::consts::PI * (r0 + t).powi(3);
    println!(
        "noh3 pre(0.34<r<0.40)={:+.2}% plateau(0.06<r<0.18)={plateau:.2} ({:+.1}%) centre(r<0.04)={centre:.2} mass(r<0.3)={:+.2}% mass(r<0.4)={:+.2}%",
        100.0 * (pre / want - 1.0),
        100.0 * (plateau / 64.0 - 1.0),
        100.0 * (inside(0.3) / exact(0.3) - 1.0),
        100.0 * (inside(0.4) / exact(0.4) - 1.0),
    );
}

/// The 3D P-wave: the front speed on the slab's axis (`cases/pd_wave_bar_3d.toml`), the
/// arrival at half the 0.05 m/s plateau at the stations x = 8, 12, ..., 24 mm (the measure of
/// `tests/suite/pd_validation.rs`; `PWAVE_STATIONS=x1,x2,...` moves them), against
/// √((K + 4G/3)/ρ).
fn pwave(sets: &[String]) {
    let stations: Vec<f64> = std::env::var("PWAVE_STATIONS")
        .map(|v| v.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or_else(|_| vec![0.008, 0.012, 0.016, 0.020, 0.024]);
    let case = case("pd_wave_bar_3d.toml", sets);
    let mut sim = pdsph::Simulation::<f64, 3>::from_case(&case, "pd_wave_bar_3d.toml").unwrap();
    let p = &sim.particles;
    let dist =
        |i: usize, x: f64| (p.x0[i][0] - x).powi(2) + p.x0[i][1].powi(2) + p.x0[i][2].powi(2);
    let station: Vec<usize> = stations
        .iter()
        .map(|&x| {
            (0..p.len())
                .min_by(|&a, &b| dist(a, x).total_cmp(&dist(b, x)))
                .unwrap()
        })
        .collect();
    let xs: Vec<f64> = station.iter().map(|&i| p.x0[i][0]).collect();
    let mut hist = vec![vec![(0.0, 0.0)]; xs.len()];
    let end = sim.settings.end;
    sim.run_until(end, |s| {
        for (k, &i) in station.iter().enumerate() {
            hist[k].push((s.time, s.particles.v[i][0]));
        }
        Ok(())
    })
    .unwrap();
    // half the 0.05 m/s plateau, as the test
    let Some(speed) = pdsph::exact::front_speed(&xs, &hist, 0.025) else {
        println!("pwave: the front does not reach half its plateau at every station");
        return;
    };
    let (e, nu, rho): (f64, f64, f64) = (150e6, 0.3, 1900.0);
    let c = (e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu)) / rho).sqrt();
    println!(
        "pwave speed={speed:.2} exact={c:.2} err={:+.2}%",
        100.0 * (speed / c - 1.0)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sets: Vec<String> = args[1..].to_vec();
    let with = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        v.extend(sets.iter().cloned());
        v
    };
    match args[0].as_str() {
        "sod" => sod(&sets),
        "sod-coarse" => sod(&with(&[
            "region.0.spacing=0.0015625",
            "region.1.spacing=0.0125",
            "time.dt=2.5e-4",
        ])),
        "sod-fine" => sod(&with(&[
            "region.0.spacing=0.000390625",
            "region.1.spacing=0.003125",
            "time.dt=6.25e-5",
        ])),
        "sedov2" => sedov(2, &sets, 0.1),
        "sedov3" => sedov(3, &sets, 0.05),
        "sedov3-fine" => sedov(
            3,
            &with(&[
                "region.0.spacing=0.020833333333333332",
                "region.0.min=[-0.42,-0.42,-0.42]",
                "region.0.max=[0.42,0.42,0.42]",
                "region.1.radius=0.03125",
            ]),
            0.05,
        ),
        "noh1" => noh1(&sets),
        "noh2" => noh2(&sets),
        "noh3" => noh3(&sets),
        "pwave" => pwave(&sets),
        t => panic!("unknown test {t}"),
    }
}
