//! Graded lattices through the peridynamic solver (docs/method.md, "Graded lattices: what the
//! tests measure"): the patch test (F exact for a uniform deformation on both sides of a
//! resolution change, K symmetric positive definite, no force at rest) in 2D and 3D for
//! piecewise-uniform and geometric gradings; the force of a uniform pre-stress near the
//! resolution change (the "ghost force" of a varying horizon) against a uniform lattice; a
//! P-wave crossing a resolution change of ratio 2 (its reflected energy against a uniform
//! bar); momentum and energy of a graded block hit by a velocity pulse; bitwise determinism
//! and checkpoint restart of the graded TNT cube.

use pdsph::linalg::{det, Matrix, Vector};
use pdsph::pd::shape_tensor;
use pdsph::{Case, Simulation};
use std::collections::HashSet;

/// The horizon factor m of every test material (δ_i = m Δx_i).
const M: f64 = 3.015;

fn sim_of<const D: usize>(text: &str, name: &str) -> Simulation<f64, D> {
    let case = Case::from_str_with(name, text, &[]).expect("case parses");
    Simulation::from_case(&case, name).expect("set-up")
}

/// `[a, a, …]` with `d` components.
fn rep(a: f64, d: usize) -> String {
    format!("[{}]", vec![format!("{a:e}"); d].join(", "))
}

/// The `grading` of a box whose centred core [−core, core]^D holds `nodes` nodes per axis,
/// the outer sides given by `outer` (`outer_intervals = 12`, `ratio = 1.15`, …).
fn centred_grading(d: usize, core: f64, nodes: usize, outer: &str) -> String {
    format!(
        "grading = {{ core_min = {}, core_max = {}, core_nodes = {nodes}, {outer} }}",
        rep(-core, d),
        rep(core, d)
    )
}

/// An elastic soil cube [−half, half]^D discretised by `lattice` (a `grading = …` or
/// `spacing = …` line), with the extra material lines `extra` and extra regions `regions`.
fn block(d: usize, half: f64, lattice: &str, extra: &str, regions: &str) -> String {
    format!(
        r#"
version = 1
dimension = {d}
[time]
dt = 1e-7
end = 6e-5
cfl = 0.5
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
horizon_factor = {M}
{extra}
[[region]]
material = "soil"
shape = "box"
min = {}
max = {}
{lattice}
{regions}
"#,
        rep(-half, d),
        rep(half, d)
    )
}

/// The initial stress of the ghost-force measurement (Pa): shear and unequal normal
/// components; the out-of-plane shears are zero in plane strain.
fn prestress(d: usize) -> [f64; 6] {
    if d == 3 {
        [-1.0e5, -2.0e5, -1.5e5, 4.0e4, -2.5e4, 3.0e4]
    } else {
        [-1.0e5, -2.0e5, -1.5e5, 4.0e4, 0.0, 0.0]
    }
}

/// A deformation gradient with shear and stretch, not a multiple of the identity.
fn deformation<const D: usize>() -> Matrix<f64, D> {
    let g = [
        [1.012, 0.0041, -0.0023],
        [-0.0032, 0.9935, 0.0057],
        [0.0015, 0.0026, 1.0078],
    ];
    Matrix::<f64, D>::from_fn(|i, j| g[i][j])
}

/// Leading principal minors of a symmetric D×D matrix, divided by tr^k (all positive ⇔
/// positive definite, Sylvester's criterion).
fn scaled_minors<const D: usize>(k: &Matrix<f64, D>) -> f64 {
    let t = k.trace();
    let mut worst = f64::INFINITY;
    for n in 1..=D {
        let sub = Matrix::<f64, D>::from_fn(|i, j| {
            if i < n && j < n {
                k[(i, j)] / t
            } else if i == j {
                1.0
            } else {
                0.0
            }
        });
        worst = worst.min(det(&sub));
    }
    worst
}

/// What [`patch`] measured on one lattice.
#[derive(Debug)]
struct Patch {
    particles: usize,
    /// Interior particles (complete families, and complete families of all their
    /// neighbours) at the finest spacing and at coarser spacings.
    interior: (usize, usize),
    /// max |F_i − F| over all particles (every component).
    f_err: f64,
    /// max |K − Kᵀ| / max |K|.
    k_asym: f64,
    /// Smallest leading principal minor of K / tr K (> 0: positive definite).
    k_minor: f64,
    /// Largest |a_i| ρ Δx_i / max|σ₀| at interior particles under the uniform pre-stress,
    /// at the finest spacing and at coarser ones; and the spacing where the largest sits.
    ghost: (f64, f64, f64),
}

/// The patch test of the `lattice` of an elastic cube [−half, half]^D:
/// 1. at rest without stress, two full solver steps leave every u, v and acceleration
///    exactly 0;
/// 2. K_i = Σ ω V ξ⊗ξ symmetric, positive definite; the families symmetric;
/// 3. u = (F − I) X with [`deformation`]: F_i from the solver's kinematics at every particle;
/// 4. under the uniform [`prestress`] at u = 0 (a new simulation with `initial_stress`),
///    the accelerations at interior particles, in units of σ / (ρ Δx).
fn patch<const D: usize>(half: f64, lattice: &str) -> Patch {
    let text = block(D, half, lattice, "", "");
    let mut sim = sim_of::<D>(&text, "graded-patch");
    let n = sim.len();
    // 1. at rest
    for _ in 0..2 {
        sim.step().unwrap();
    }
    {
        let p = &sim.particles;
        let pd = sim.pd.as_ref().unwrap();
        let z = Vector::<f64, D>::zeros();
        for i in 0..n {
            assert!(p.u[i] == z && p.v[i] == z, "particle {i} moved at rest");
            assert_eq!(pd.acc[i], z, "force at rest on {i}");
            assert_eq!(sim.acc[i], z, "acceleration at rest on {i}");
        }
    }
    // 2. shape tensors and family symmetry
    let pd = sim.pd.as_ref().unwrap();
    let fam = &pd.families;
    let (mut k_asym, mut k_minor) = (0.0f64, f64::INFINITY);
    let mut pairs = HashSet::new();
    for i in 0..n {
        assert!(
            pd.member[i] && !pd.shape.free[i],
            "particle {i} not a PD member"
        );
        let k = shape_tensor(fam, i);
        k_asym = k_asym.max((k - k.transpose()).amax() / k.amax());
        k_minor = k_minor.min(scaled_minors(&k));
        for b in fam.bonds(i) {
            pairs.insert((i as u32, fam.neighbour[b]));
        }
    }
    for &(a, b) in &pairs {
        assert!(pairs.contains(&(b, a)), "bond {a}→{b} without {b}→{a}");
    }
    // interior: farther than 2 δ from every face, δ the largest horizon in the family
    let spacing = sim.particles.spacing.clone();
    let x0 = sim.particles.x0.clone();
    let delta = |i: usize| M * spacing[i];
    let face = |i: usize| {
        (0..D)
            .map(|k| half - x0[i][k].abs())
            .fold(f64::INFINITY, f64::min)
    };
    let interior: Vec<bool> = (0..n)
        .map(|i| {
            let dmax = fam
                .bonds(i)
                .map(|b| delta(fam.neighbour[b] as usize))
                .fold(delta(i), f64::max);
            face(i) > 2.0 * dmax
        })
        .collect();
    let fine = spacing.iter().copied().fold(f64::INFINITY, f64::min);
    let is_fine = |i: usize| spacing[i] < fine * (1.0 + 1e-9);
    let counts = (
        (0..n).filter(|&i| interior[i] && is_fine(i)).count(),
        (0..n).filter(|&i| interior[i] && !is_fine(i)).count(),
    );
    // 3. the uniform deformation
    let f = deformation::<D>();
    let id = Matrix::<f64, D>::identity();
    let zeros = vec![Vector::<f64, D>::zeros(); n];
    let eta = sim.settings.sph.eta;
    let u: Vec<Vector<f64, D>> = x0.iter().map(|x| (f - id) * x).collect();
    let pd = sim.pd.as_mut().unwrap();
    pd.begin_step(&zeros);
    sim.particles.u = u;
    pd.update(&mut sim.particles, sim.dt, eta);
    let f_err = (0..n)
        .map(|i| (pd.point[i].f - f).amax())
        .fold(0.0, f64::max);
    // 4. the uniform pre-stress at rest
    let s0 = prestress(D);
    let extra = format!("initial_stress = {s0:?}");
    let mut sim = sim_of::<D>(&block(D, half, lattice, &extra, ""), "graded-ghost");
    let pd = sim.pd.as_mut().unwrap();
    pd.begin_step(&zeros);
    pd.update(&mut sim.particles, sim.dt, eta);
    let scale = s0.iter().map(|s| s.abs()).fold(0.0, f64::max);
    let p = &sim.particles;
    assert_eq!(p.x0, x0, "the pre-stressed block has other particles");
    let (mut gf, mut gc, mut at) = (0.0f64, 0.0f64, 0.0);
    for i in (0..n).filter(|&i| interior[i]) {
        let g = pd.acc[i].norm() * p.rho0[i] * spacing[i] / scale;
        if g > gf.max(gc) {
            at = spacing[i];
        }
        if is_fine(i) {
            gf = gf.max(g);
        } else {
            gc = gc.max(g);
        }
    }
    Patch {
        particles: n,
        interior: counts,
        f_err,
        k_asym,
        k_minor,
        ghost: (gf, gc, at),
    }
}

/// Runs the patch test of each lattice and checks what holds exactly; returns the reports.
fn patch_all<const D: usize>(lattices: &[(&str, f64, String)]) -> Vec<Patch> {
    lattices
        .iter()
        .map(|(name, half, lattice)| {
            let r = patch::<D>(*half, lattice);
            eprintln!(
                "{D}D patch, {name}: {} particles, interior {} fine + {} coarser; max |F − F_exact| = {:.2e}; \
                 K: asymmetry {:.1e}, min scaled minor {:.2e}; uniform pre-stress: max |a| ρ Δx / σ = {:.2e} (finest), \
                 {:.2e} (coarser), largest at Δx = {:.3} mm",
                r.particles,
                r.interior.0,
                r.interior.1,
                r.f_err,
                r.k_asym,
                r.k_minor,
                r.ghost.0,
                r.ghost.1,
                1e3 * r.ghost.2
            );
            assert!(r.f_err < 1e-13, "{name}: F error {:e}", r.f_err);
            assert!(r.k_asym < 1e-14, "{name}: K not symmetric: {:e}", r.k_asym);
            assert!(r.k_minor > 0.0, "{name}: K not positive definite");
            r
        })
        .collect()
}

/// 2D (plane strain) patch test on the ±15 mm square: the paper's grading (a 4 mm core of
/// 7 nodes at 0.667 mm, 12 intervals of 1.083 mm outside: ratio 1.625), ratio 2 (9 core
/// nodes at 0.5 mm, 13 intervals of 1 mm) and geometric (9 core nodes at 0.5 mm, intervals
/// growing by 1.15); and the uniform 1 mm lattice. Exact (measured): F to < 1e-13 at every
/// particle, interior particles on both sides of the change included; K symmetric (to 1e-14)
/// and positive definite; at rest every force exactly 0. The force of a uniform pre-stress
/// at interior particles is at round-off on the uniform lattice (< 1e-11 σ/(ρΔx)) but not on
/// the graded ones: the ghost force of a varying horizon, reported and bounded by what was
/// measured.
#[test]
fn patch_test_2d_graded_lattices() {
    let h = 0.015;
    let lattices = [
        (
            "paper (ratio 1.625)",
            h,
            centred_grading(2, 0.002, 7, "outer_intervals = 12"),
        ),
        (
            "ratio 2",
            h,
            centred_grading(2, 0.002, 9, "outer_intervals = 13"),
        ),
        (
            "geometric 1.15",
            h,
            centred_grading(2, 0.002, 9, "ratio = 1.15"),
        ),
        ("uniform 1 mm", h, "spacing = 0.001".to_string()),
    ];
    let r = patch_all::<2>(&lattices);
    for x in &r[..3] {
        assert!(x.interior.0 > 0 && x.interior.1 > 0, "{x:?}");
    }
    let gu = r[3].ghost.0.max(r[3].ghost.1);
    assert!(gu < 1e-11, "uniform lattice: ghost {gu:e}");
    for (x, bound) in r[..3].iter().zip(GHOST_BOUND_2D) {
        let g = x.ghost.0.max(x.ghost.1);
        assert!(g < bound, "ghost force {g:e} ≥ {bound:e}");
    }
}

/// Measured ghost forces (max |a| ρ Δx / σ at interior particles) rounded up: paper,
/// ratio 2, geometric 1.15 (2D).
const GHOST_BOUND_2D: [f64; 3] = [0.15, 0.32, 0.22];

/// 3D patch test: the paper's 343 cube (±15 mm, 4 mm core of 7 nodes, 12 outer intervals:
/// 29,791 particles), ratio 2 on ±10 mm (9 core nodes at 0.5 mm, 8 intervals of 1 mm) and
/// geometric 1.15 on ±10 mm; the uniform 1 mm lattice on ±10 mm. As in 2D.
#[test]
fn patch_test_3d_graded_lattices() {
    let lattices = [
        (
            "paper 343 (ratio 1.625)",
            0.015,
            centred_grading(3, 0.002, 7, "outer_intervals = 12"),
        ),
        (
            "ratio 2",
            0.01,
            centred_grading(3, 0.002, 9, "outer_intervals = 8"),
        ),
        (
            "geometric 1.15",
            0.01,
            centred_grading(3, 0.002, 9, "ratio = 1.15"),
        ),
        ("uniform 1 mm", 0.01, "spacing = 0.001".to_string()),
    ];
    let r = patch_all::<3>(&lattices);
    for x in &r[..3] {
        assert!(x.interior.0 > 0 && x.interior.1 > 0, "{x:?}");
    }
    let gu = r[3].ghost.0.max(r[3].ghost.1);
    assert!(gu < 1e-11, "uniform lattice: ghost {gu:e}");
    for (x, bound) in r[..3].iter().zip(GHOST_BOUND_3D) {
        let g = x.ghost.0.max(x.ghost.1);
        assert!(g < bound, "ghost force {g:e} ≥ {bound:e}");
    }
}

/// Measured ghost forces rounded up (3D): paper, ratio 2, geometric 1.15.
const GHOST_BOUND_3D: [f64; 3] = [0.24, 0.19, 0.19];

/// The P-wave speed √((K + 4G/3)/ρ) of the test soil (E = 150 MPa, ν = 0.3, ρ = 1900), and
/// the modulus M = K + 4G/3.
fn p_wave() -> (f64, f64) {
    let (e, nu, rho): (f64, f64, f64) = (150e6, 0.3, 1900.0);
    let m = e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    ((m / rho).sqrt(), m)
}

/// An elastic bar (no viscosity, no compaction) of the regions `regions` (TOML).
fn bar(d: usize, dt: f64, regions: &str) -> String {
    format!(
        r#"
version = 1
dimension = {d}
[time]
dt = {dt:e}
end = 1e-3
cfl = 0.5
[[material]]
name = "soil"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
horizon_factor = {M}
compaction_exponent = 0.0
viscosity_quadratic = 0.0
viscosity_linear = 0.0
{regions}
"#
    )
}

/// What [`p_wave_reflection`] measured.
#[derive(Debug)]
struct Reflection {
    /// (kinetic + elastic energy at X < X_I after the pulse crossed) / incident energy.
    energy: f64,
    /// Largest |v| at X < X_I − 2 δ_fine then, over the pulse's peak velocity.
    amplitude: f64,
    /// (total kinetic + elastic energy then) / E₀ − 1.
    balance: f64,
}

/// A smooth pulse v_x = v₀ cos²(π X / 2w) on X < w at the free face X = 0 of a bar (its
/// mirror image makes it a single right-going pulse of length 2w and peak v₀/2… v₀, carrying
/// all of E₀ = Σ ½ m v²), run until its tail is `after` past the interface X_I (at the
/// speed c). Energies are summed over the particles with |y| < `strip` (all in 1D): kinetic
/// ½ m v² and elastic ½ V σ:ε with ε = sym(F) − I (small strain).
fn p_wave_reflection<const D: usize>(
    text: &str,
    w: f64,
    x_i: f64,
    after: f64,
    strip: f64,
) -> Reflection {
    let (c, _) = p_wave();
    let mut sim = sim_of::<D>(text, "graded-p-wave");
    let n = sim.len();
    let v0 = 0.1;
    let in_strip = |x: &Vector<f64, D>| D == 1 || x[1].abs() < strip;
    for i in 0..n {
        let x = sim.particles.x0[i][0];
        if x < w {
            sim.particles.v[i][0] = v0 * (0.5 * std::f64::consts::PI * x / w).cos().powi(2);
        }
    }
    let fine = sim
        .particles
        .spacing
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let energy_in =
        |s: &Simulation<f64, D>, strip_only: bool, sel: &dyn Fn(usize) -> bool| -> f64 {
            let p = &s.particles;
            let pd = s.pd.as_ref().unwrap();
            (0..n)
                .filter(|&i| (!strip_only || in_strip(&p.x0[i])) && sel(i))
                .map(|i| {
                    let f = pd.point[i].f;
                    let eps = (f + f.transpose()) * 0.5 - Matrix::<f64, D>::identity();
                    let sig = Matrix::<f64, D>::from_fn(|a, b| pd.state[i].stress[(a, b)]);
                    0.5 * p.mass[i] * p.v[i].norm_squared() + 0.5 * p.volume0[i] * sig.dot(&eps)
                })
                .sum()
        };
    let energy = |s: &Simulation<f64, D>, sel: &dyn Fn(usize) -> bool| energy_in(s, true, sel);
    let e0 = energy(&sim, &|_| true);
    let energy0_all: f64 = (0..n)
        .map(|i| 0.5 * sim.particles.mass[i] * sim.particles.v[i].norm_squared())
        .sum();
    let end = (x_i + w + after) / c;
    sim.run_until(end, |_| Ok(())).unwrap();
    let p = &sim.particles;
    let behind = energy(&sim, &|i| p.x0[i][0] < x_i);
    let total = energy_in(&sim, false, &|_| true) / energy0_all;
    let vmax = (0..n)
        .filter(|&i| in_strip(&p.x0[i]) && p.x0[i][0] < x_i - 2.0 * M * fine)
        .map(|i| p.v[i].norm())
        .fold(0.0, f64::max);
    Reflection {
        energy: behind / e0,
        amplitude: vmax / v0,
        balance: total - 1.0,
    }
}

/// 1D bars on [0, 100] mm: graded (`grading`, core [0, 40] mm of 81 nodes at 0.5 mm on the
/// free face, 60 intervals of 1 mm to the right: a resolution change of ratio 2 at
/// X_I = 40 mm) and uniform (0.5 mm throughout). Same material both sides: the exact
/// reflection is 0.
fn bars_1d() -> (String, String) {
    let dt = 2.5e-7;
    let graded = bar(
        1,
        dt,
        r#"[[region]]
material = "soil"
shape = "box"
min = [0.0]
max = [0.1]
grading = { core_min = [0.0], core_max = [0.04], core_nodes = 81, outer_intervals = 60 }"#,
    );
    let uniform = bar(
        1,
        dt,
        r#"[[region]]
material = "soil"
shape = "box"
min = [0.0]
max = [0.1]
grading = { core_min = [0.0], core_max = [0.1], core_nodes = 201, outer_intervals = 1 }"#,
    );
    (graded, uniform)
}

/// 2D plane-strain slabs x ∈ [0, 80] mm, |y| ≤ 15 mm: fine (0.5 mm) cells on x < 40 mm and
/// coarse (1 mm) cells beyond (two uniform `cells` regions: a graded box has one core node
/// count for all axes, so it cannot refine one side of a slab isotropically), and uniform
/// 0.5 mm cells throughout.
fn slabs_2d() -> (String, String) {
    let dt = 2.5e-7;
    let region = |lo: f64, hi: f64, dx: f64| {
        format!(
            "[[region]]\nmaterial = \"soil\"\nshape = \"box\"\nmin = [{lo:e}, -0.015]\nmax = [{hi:e}, 0.015]\nspacing = {dx:e}\nlattice = \"cells\"\n"
        )
    };
    let graded = bar(
        2,
        dt,
        &(region(0.0, 0.04, 0.0005) + &region(0.04, 0.08, 0.001)),
    );
    let uniform = bar(2, dt, &region(0.0, 0.08, 0.0005));
    (graded, uniform)
}

/// The bar `text` with the zero-energy-mode stabilisation (docs/method.md §3.11) at `c`.
fn stabilised(text: &str, c: f64) -> String {
    text.replace(
        "viscosity_linear = 0.0",
        &format!("viscosity_linear = 0.0\nstabilisation = {c:e}"),
    )
}

/// A P-wave crossing a resolution change of ratio 2 (fine → coarse), against the same
/// measurement on a uniform bar (which reads the dispersive wake the fine lattice leaves
/// behind the pulse as "reflection"), and on the graded bar with the zero-energy-mode
/// stabilisation (c_stab = 0.5, 2D only). Pulse half-widths w = 4 and 8 mm in 1D (16 and 32 fine
/// spacings over the pulse), 4 mm in 2D (energies over the central strip |y| < 7.5 mm).
/// Measured figures in docs/graded.md; asserted: the graded reflection below the bound
/// measured, the energy balance of the whole unstabilised bar within 1e-3 (the force is
/// variational).
#[test]
fn p_wave_crossing_a_resolution_change() {
    let (g1, u1) = bars_1d();
    let (g2, u2) = slabs_2d();
    let mut rows = Vec::new();
    for (name, w, d) in [
        ("1D, w = 4 mm", 0.004, 1),
        ("1D, w = 8 mm", 0.008, 1),
        ("1D, w = 16 mm", 0.016, 1),
        ("2D, w = 8 mm", 0.008, 2),
    ] {
        let run = |text: &str| {
            if d == 1 {
                p_wave_reflection::<1>(text, w, 0.04, 0.01, 0.0)
            } else {
                p_wave_reflection::<2>(text, w, 0.04, 0.006, 0.0075)
            }
        };
        let (g, u) = if d == 1 { (&g1, &u1) } else { (&g2, &u2) };
        // the stabilisation has no 1D micro-modulus
        let r = (run(g), run(u), (d > 1).then(|| run(&stabilised(g, 0.5))));
        let stab = r.2.as_ref().map_or("-".to_string(), |s| {
            let su = run(&stabilised(u, 0.5));
            format!(
                "{:.3e} (peak |v| {:.3e} v₀; uniform stabilised {:.3e}, {:.3e} v₀)",
                s.energy, s.amplitude, su.energy, su.amplitude
            )
        });
        eprintln!(
            "P-wave across Δx 0.5 → 1 mm, {name}: reflected energy {:.3e} (uniform bar {:.3e}), \
             peak |v| behind {:.3e} v₀ (uniform {:.3e}); graded stabilised: {stab}; energy balance {:+.2e} (uniform {:+.2e})",
            r.0.energy, r.1.energy, r.0.amplitude, r.1.amplitude, r.0.balance, r.1.balance
        );
        rows.push((name, r));
    }
    for ((name, (g, u, _)), bound) in rows.iter().zip(REFLECTION_BOUND) {
        assert!(g.energy < bound, "{name}: reflected energy {:e}", g.energy);
        assert!(
            g.balance.abs() < 1e-3 && u.balance.abs() < 1e-3,
            "{name}: balance {g:?} {u:?}"
        );
    }
}

/// Measured reflected-energy fractions rounded up: 1D w = 4, 8 and 16 mm, 2D w = 8 mm.
const REFLECTION_BOUND: [f64; 4] = [0.34, 0.14, 0.13, 0.70];

/// What [`pulse_run`] measured over the run.
#[derive(Debug)]
struct Pulse {
    /// max over steps of |Σ m v − P₀| / Σ m |v| (every component).
    momentum: f64,
    /// max over steps of |K + stored + dissipated − E₀| / E₀.
    balance: f64,
    /// Final (K + stored) / E₀ and dissipated / E₀.
    mech: f64,
    dissipated: f64,
}

/// A 2D block [−15, 15]² mm (`lattice`) of `material` lines, whose part
/// [−4, 0] × [−3, 1] mm is given v = (6, −2) m/s (an off-centre, oblique pulse, so the total
/// momentum is not zero), run for 60 µs (600 steps).
fn pulse_run(lattice: &str, material: &str) -> Pulse {
    let kick = r#"[[region]]
material = "soil"
shape = "box"
mode = "modify"
min = [-0.004, -0.003]
max = [0.0, 0.001]
velocity = [6.0, -2.0]"#;
    let text = block(2, 0.015, lattice, material, kick).replace(
        "model = \"elastic\"",
        if material.contains("friction_angle") {
            "model = \"drucker_prager\""
        } else {
            "model = \"elastic\""
        },
    );
    let mut sim = sim_of::<2>(&text, "graded-pulse");
    let s0 = sim.summary();
    let e0 = s0.kinetic + s0.stored + s0.dissipated;
    assert!(s0.momentum[0] > 0.0 && s0.momentum[1] < 0.0);
    let (mut mom, mut bal) = (0.0f64, 0.0f64);
    sim.run_until(6e-5, |s| {
        let su = s.summary();
        for k in 0..3 {
            mom = mom.max((su.momentum[k] - s0.momentum[k]).abs() / su.momentum_scale);
        }
        bal = bal.max(((su.kinetic + su.stored + su.dissipated) / e0 - 1.0).abs());
        Ok(())
    })
    .unwrap();
    assert_eq!(sim.step, 600);
    let s1 = sim.summary();
    Pulse {
        momentum: mom,
        balance: bal,
        mech: (s1.kinetic + s1.stored) / e0,
        dissipated: s1.dissipated / e0,
    }
}

/// Momentum and energy of a graded block (the paper's grading in 2D: 0.667 mm core, 1.083 mm
/// outside) hit by an oblique velocity pulse straddling the resolution change, elastic
/// without viscosity and Drucker–Prager with the default viscosity, side by side with the
/// uniform 1 mm block: Σ m v at round-off (< 1e-12 Σ m|v|) on both; the energy balance
/// K + stored + dissipated = E₀ closes on the graded lattice as on the uniform one (the
/// largest deviation over the 600 steps below the bound measured, and within 3 times the
/// uniform lattice's).
#[test]
fn graded_block_hit_by_a_pulse_conserves_momentum_and_energy() {
    let graded = centred_grading(2, 0.002, 7, "outer_intervals = 12");
    let uniform = "spacing = 0.001".to_string();
    let elastic = "compaction_exponent = 0.0\nviscosity_quadratic = 0.0\nviscosity_linear = 0.0";
    let dp = "friction_angle = 30.0\ncohesion = 5e3\ndilation_angle = 5.0";
    for (name, material, bound) in [
        ("elastic", elastic, PULSE_BOUND[0]),
        ("Drucker–Prager", dp, PULSE_BOUND[1]),
    ] {
        let g = pulse_run(&graded, material);
        let u = pulse_run(&uniform, material);
        eprintln!(
            "pulse, {name}: graded: |ΔP|/Σm|v| ≤ {:.2e}, max |E/E₀ − 1| = {:.2e}, final K + W = {:.4} E₀, dissipated {:.4} E₀; \
             uniform: |ΔP| ≤ {:.2e}, max |E/E₀ − 1| = {:.2e}, final K + W = {:.4} E₀, dissipated {:.4} E₀",
            g.momentum, g.balance, g.mech, g.dissipated, u.momentum, u.balance, u.mech, u.dissipated
        );
        assert!(
            g.momentum < 1e-12 && u.momentum < 1e-12,
            "{name}: momentum {g:?} {u:?}"
        );
        assert!(
            g.balance < bound,
            "{name}: graded energy balance {:e}",
            g.balance
        );
        assert!(
            g.balance < 3.0 * u.balance.max(1e-6),
            "{name}: graded {g:?} vs uniform {u:?}"
        );
    }
}

/// Measured largest energy-balance deviations of the graded block rounded up: elastic, DP.
const PULSE_BOUND: [f64; 2] = [4e-5, 5e-5];

/// The graded TNT cube (the built-in main job, 29,791 particles, 343 TNT) for 3 steps is
/// bitwise the same on the serial backend, at 1, 2 and 3 threads and with the static
/// schedule (`--final-csv`).
#[test]
fn graded_tnt_cube_is_bitwise_identical_serial_1_2_3_threads() {
    crate::determinism::check_deterministic("cases/tnt_cube.toml", &["time.end=1.5e-7"]);
}

/// The graded TNT cube restarted from a checkpoint after 3 of 6 steps ends bitwise as the
/// uninterrupted run (final fields, summary, frame series).
#[test]
fn graded_tnt_cube_restart_is_bitwise() {
    crate::robustness::restart_is_bitwise("cases/tnt_cube.toml", "3e-7", 3);
}

/// The same 1D pulse (w = 8 and 16 mm) leaving the 0.5 mm core into intervals that grow
/// geometrically (ratio 1.02 and 1.05 per interval) instead of jumping to 1 mm: a gradual
/// change of resolution reflects far less than the abrupt 2 : 1 change. Figures in
/// docs/graded.md; asserted: below the bounds measured, and below a tenth of the abrupt
/// change's.
#[test]
fn p_wave_crossing_a_geometric_transition() {
    let dt = 2.5e-7;
    let graded = |r: f64| {
        bar(
            1,
            dt,
            &format!(
                "[[region]]\nmaterial = \"soil\"\nshape = \"box\"\nmin = [0.0]\nmax = [0.1]\n\
                 grading = {{ core_min = [0.0], core_max = [0.04], core_nodes = 81, ratio = {r:?} }}"
            ),
        )
    };
    let (abrupt, _) = bars_1d();
    for (w, bound) in [(0.008, GEOMETRIC_BOUND[0]), (0.016, GEOMETRIC_BOUND[1])] {
        let a = p_wave_reflection::<1>(&abrupt, w, 0.04, 0.01, 0.0);
        for (k, r) in [1.02, 1.05].into_iter().enumerate() {
            let g = p_wave_reflection::<1>(&graded(r), w, 0.04, 0.01, 0.0);
            eprintln!(
                "P-wave, 1D, w = {:.0} mm, 0.5 mm core then ratio {r}: reflected energy {:.3e} \
                 (abrupt 2:1 {:.3e}), peak |v| behind {:.3e} v₀, energy balance {:+.2e}",
                w * 1e3,
                g.energy,
                a.energy,
                g.amplitude,
                g.balance
            );
            assert!(g.energy < bound[k], "ratio {r}: {g:?}");
            assert!(
                g.energy < 0.1 * a.energy,
                "ratio {r}: {g:?} vs abrupt {a:?}"
            );
            assert!(g.balance.abs() < 1e-3, "{g:?}");
        }
    }
}

/// Measured reflected-energy fractions of the geometric transitions, rounded up: for
/// w = 8 mm and 16 mm, ratios 1.02 and 1.05.
const GEOMETRIC_BOUND: [[f64; 2]; 2] = [[9.4e-3, 1.12e-2], [7.2e-4, 1.95e-3]];

/// `[neighbour] bond_table = "compact"` on the paper's graded cube: the families keep the
/// table of their 264,785 distinct (ξ, ω V_B) with a 4-byte id per bond instead of ξ and
/// ω V_B per bond, the table is one entry per more than 4 bonds, each bond's arrays drop
/// from 37 to 9 bytes, every bond reads back the (ξ, ω V_B) the default build stores, and
/// the run is bitwise the default one (bond failure included).
#[test]
fn compact_bond_table_on_the_graded_cube_is_bitwise_the_per_bond_geometry() {
    use pdsph::pd::family::GeoIds;
    let sims: Vec<Simulation<f64, 3>> = ["lattice", "compact"]
        .iter()
        .map(|t| {
            let sets = [format!("neighbour.bond_table=\"{t}\"")];
            let case = Case::load(
                &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/tnt_cube.toml"),
                &sets,
            )
            .unwrap();
            Simulation::from_case(&case, "tnt_cube.toml").unwrap()
        })
        .collect();
    let (per_bond, compact) = (
        &sims[0].pd.as_ref().unwrap().families,
        &sims[1].pd.as_ref().unwrap().families,
    );
    assert!(per_bond.geo.is_empty() && per_bond.geo_table.is_empty());
    assert!(
        matches!(compact.geo, GeoIds::Wide(_)),
        "{:?}",
        compact.geo_table.len()
    );
    let nb = compact.n_bonds();
    assert_eq!(nb, per_bond.n_bonds());
    assert!(compact.geo_table.len() > 65_536 && 4 * compact.geo_table.len() <= nb);
    assert!(compact.xi.is_empty() && compact.weight.is_empty());
    for b in 0..nb {
        let (x, w) = compact.xw(b);
        let (y, v) = per_bond.xw(b);
        assert!(x == y && w.to_bits() == v.to_bits(), "bond {b}");
    }
    let (f0, f1) = (sims[0].footprint(), sims[1].footprint());
    assert!(
        f0.per_bond() >= 37.0 && f1.per_bond() < 10.0,
        "{} {}",
        f0.per_bond(),
        f1.per_bond()
    );
    assert!(f1.total() < f0.total());
    // the runs: 30 steps of the blast, through the first broken bonds
    let mut sims = sims;
    for s in sims.iter_mut() {
        for _ in 0..30 {
            s.step().unwrap();
        }
    }
    assert!(sims[0].summary().broken_bonds > 0);
    let rows = |s: &Simulation<f64, 3>| -> Vec<String> {
        (0..s.n_real())
            .map(|i| pdsph::output::final_csv_row(s, i))
            .collect()
    };
    assert!(rows(&sims[0]) == rows(&sims[1]), "the runs differ");
    assert_eq!(sims[0].summary(), sims[1].summary());
}
