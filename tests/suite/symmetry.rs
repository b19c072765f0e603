//! Symmetry planes by mirror images: an eighth (3D) or a quarter (2D) of a symmetric coupled
//! problem against the whole one, nothing crossing a plane, bitwise determinism (threads,
//! serial, ranks) and restarts, and the validation of `[[symmetry]]`.

use pdsph::{Case, Simulation};

const SAND: &str = r#"
[[material]]
name = "sand"
model = "drucker_prager"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
cohesion = 5e3
friction_angle = 30.0
dilation_angle = 5.0
critical_stretch = CS
viscosity_quadratic = 1.5
viscosity_linear = 0.06

[[material]]
name = "tnt"
model = "ideal_gas"
density = 1630.0
gamma = 1.4
energy = 4.69e6
"#;

/// The lattice spacing: a power of two (≈ 1 mm), so that every lattice coordinate of the
/// whole model and of the part is exact and the two share their reference positions bitwise
/// (lattice ties, such as a shape tensor exactly at the free threshold, then fall alike).
const DX: f64 = 1.0 / 1024.0;

/// A sand box `[lo, hi]` per axis (Δx = [`DX`]) with a charge of cells in `[glo, ghi]`, in
/// `d` dimensions, with the given symmetry planes (`(axis, at)`) and critical stretch.
fn case_text(
    d: usize,
    lo: &[f64],
    hi: &[f64],
    glo: &[f64],
    ghi: &[f64],
    planes: &[(&str, f64)],
    cs: f64,
) -> String {
    let v = |x: &[f64]| {
        format!(
            "[{}]",
            x.iter()
                .map(|a| format!("{a:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let mut t = format!(
        "version = 1\ndimension = {d}\n[time]\ndt = 5e-8\nend = 1e-5\ncfl = 0.5\n{}",
        SAND.replace("CS", &format!("{cs:?}"))
    );
    t += &format!(
        "[[region]]\nmaterial = \"sand\"\nshape = \"box\"\nmin = {}\nmax = {}\nspacing = {DX:?}\n",
        v(lo),
        v(hi)
    );
    t += &format!(
        "[[region]]\nmaterial = \"tnt\"\nshape = \"box\"\nmin = {}\nmax = {}\nspacing = {DX:?}\nlattice = \"cells\"\n",
        v(glo),
        v(ghi)
    );
    for (a, at) in planes {
        t += &format!("[[symmetry]]\naxis = \"{a}\"\nat = {at:?}\n");
    }
    t
}

fn build<const D: usize>(text: &str) -> Simulation<f64, D> {
    let c = Case::from_str_with("sym.toml", text, &[]).expect("case parses");
    Simulation::from_case(&c, "sym.toml").expect("set-up")
}

/// The 3D cube: a sand cube of half-width `n` Δx with a 5³ charge, whole or as the eighth.
fn cube(n: usize, eighth: bool, cs: f64) -> String {
    let l = n as f64 * DX;
    let (g0, g1) = (-0.5 * DX, 2.5 * DX);
    if eighth {
        case_text(
            3,
            &[0.0; 3],
            &[l; 3],
            &[g0; 3],
            &[g1; 3],
            &[("x", 0.0), ("y", 0.0), ("z", 0.0)],
            cs,
        )
    } else {
        case_text(3, &[-l; 3], &[l; 3], &[-g1; 3], &[g1; 3], &[], cs)
    }
}

/// The 2D square: sand of half-width `n` Δx with a 7² charge, whole or as the quarter.
fn square(n: usize, quarter: bool, cs: f64) -> String {
    let l = n as f64 * DX;
    let (g0, g1) = (-0.5 * DX, 3.5 * DX);
    if quarter {
        case_text(
            2,
            &[0.0; 2],
            &[l; 2],
            &[g0; 2],
            &[g1; 2],
            &[("x", 0.0), ("y", 0.0)],
            cs,
        )
    } else {
        case_text(2, &[-l; 2], &[l; 2], &[-g1; 2], &[g1; 2], &[], cs)
    }
}

/// For each own particle of the part, the index of the whole model's particle at the same
/// reference position.
fn matching<const D: usize>(part: &Simulation<f64, D>, whole: &Simulation<f64, D>) -> Vec<usize> {
    let key = |x: &nalgebra::SVector<f64, D>| -> [i64; 3] {
        std::array::from_fn(|k| {
            if k < D {
                (x[k] * 1e7).round() as i64
            } else {
                0
            }
        })
    };
    let map: std::collections::HashMap<[i64; 3], usize> = (0..whole.n_real())
        .map(|i| (key(&whole.particles.x0[i]), i))
        .collect();
    (0..part.n_real())
        .map(|i| map[&key(&part.particles.x0[i])])
        .collect()
}

/// The largest differences of displacement, velocity and stress of the part's own
/// particles from the whole model's, each relative to the whole model's largest value.
fn differences<const D: usize>(
    part: &Simulation<f64, D>,
    whole: &Simulation<f64, D>,
    m: &[usize],
) -> [f64; 3] {
    let (mut du, mut dv, mut ds, mut su, mut sv, mut ss) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (i, &j) in m.iter().enumerate() {
        let (a, b) = (&part.particles, &whole.particles);
        du = du.max((a.u[i] - b.u[j]).norm());
        dv = dv.max((a.v[i] - b.v[j]).norm());
        su = su.max(b.u[j].norm());
        sv = sv.max(b.v[j].norm());
        let (_, sa) = part.soil_state_of(i);
        let (_, sb) = whole.soil_state_of(j);
        for k in 0..6 {
            ds = ds.max((sa[k] - sb[k]).abs());
            ss = ss.max(sb[k].abs());
        }
    }
    [du / su, dv / sv, ds / ss.max(1e-300)]
}

/// Runs the part and the whole in step: to round-off while no bond has broken, then the
/// summaries' energies (2^k × part against whole) over `steps` steps. Returns the round-off
/// figures, the steps compared to round-off, and the largest relative energy difference.
fn compare<const D: usize>(
    mut part: Simulation<f64, D>,
    mut whole: Simulation<f64, D>,
    k: i32,
    steps: usize,
) -> Comparison {
    let m = matching(&part, &whole);
    let scale = 2f64.powi(k);
    let mut worst = [0.0f64; 3];
    let mut worst_all = [0.0f64; 3];
    let mut intact = 0;
    let mut energy = 0.0f64;
    for s in 0..steps {
        part.step().unwrap();
        whole.step().unwrap();
        let (a, b) = (part.summary(), whole.summary());
        let d = differences(&part, &whole, &m);
        for q in 0..3 {
            if b.broken_bonds == 0 && a.broken_bonds == 0 {
                worst[q] = worst[q].max(d[q]);
                intact = s + 1;
            }
            worst_all[q] = worst_all[q].max(d[q]);
        }
        let total = |x: &pdsph::sim::Summary| x.kinetic + x.internal + x.stored + x.dissipated;
        let ref_e = total(&b);
        for (x, y) in [
            (a.kinetic, b.kinetic),
            (a.internal, b.internal),
            (a.stored + a.dissipated, b.stored + b.dissipated),
        ] {
            energy = energy.max((scale * x - y).abs() / ref_e);
        }
        // nothing crosses a plane: every own particle stays on its side, those on a plane
        // stay on it (their normal velocity exactly zero); the whole model's momentum
        // normal to the planes is zero
        for i in 0..part.n_real() {
            let x = part.particles.x(i);
            for c in 0..D {
                assert!(
                    x[c] >= 0.0,
                    "own particle {i} crossed the plane of axis {c}: {x:?}"
                );
            }
        }
        for &(i, mask) in &part.mirror().unwrap().on_plane {
            for c in 0..D {
                if mask >> c & 1 == 1 {
                    assert_eq!(part.particles.v[i as usize][c], 0.0);
                    assert_eq!(part.particles.x(i as usize)[c], 0.0);
                }
            }
        }
        assert_eq!(a.momentum, [0.0; 3]);
        assert!(b
            .momentum
            .iter()
            .all(|&p| p.abs() <= 1e-9 * b.momentum_scale));
    }
    assert_eq!(part.mirror().unwrap().band_warning(), None);
    let (a, b) = (part.summary(), whole.summary());
    Comparison {
        intact: worst,
        intact_steps: intact,
        all: worst_all,
        energy,
        broken: (scale * a.broken_bonds as f64, b.broken_bonds as f64),
    }
}

/// The figures of [`compare`].
struct Comparison {
    /// Largest relative differences of u, v, σ while no bond has broken.
    intact: [f64; 3],
    /// Steps compared while no bond had broken.
    intact_steps: usize,
    /// The same over the whole run.
    all: [f64; 3],
    /// Largest difference of the kinetic, internal and PD energies (2^k × part − whole),
    /// relative to the whole model's total energy.
    energy: f64,
    /// Broken bonds at the end: 2^k × part, whole.
    broken: (f64, f64),
}

#[test]
fn eighth_cube_matches_whole_cube() {
    let part = build::<3>(&cube(6, true, 0.02));
    let whole = build::<3>(&cube(6, false, 0.02));
    assert!(part.len() > part.n_real(), "images appended");
    assert_eq!(part.n_real(), 7 * 7 * 7);
    let c = compare(part, whole, 3, 300);
    eprintln!(
        "3D eighth vs whole: {} steps intact: max rel. diff u {:.2e} v {:.2e} σ {:.2e}; 300 steps: u {:.2e} v {:.2e} σ {:.2e}; energies {:.2e}; broken 8×part {} whole {}",
        c.intact_steps, c.intact[0], c.intact[1], c.intact[2], c.all[0], c.all[1], c.all[2], c.energy, c.broken.0, c.broken.1
    );
    check(&c, 8.0);
}

#[test]
fn quarter_square_matches_whole_square() {
    let part = build::<2>(&square(12, true, 0.02));
    let whole = build::<2>(&square(12, false, 0.02));
    assert_eq!(part.n_real(), 13 * 13);
    let c = compare(part, whole, 2, 600);
    eprintln!(
        "2D quarter vs whole: {} steps intact: max rel. diff u {:.2e} v {:.2e} σ {:.2e}; 600 steps: u {:.2e} v {:.2e} σ {:.2e}; energies {:.2e}; broken 4×part {} whole {}",
        c.intact_steps, c.intact[0], c.intact[1], c.intact[2], c.all[0], c.all[1], c.all[2], c.energy, c.broken.0, c.broken.1
    );
    check(&c, 4.0);
}

/// The boundaries' sums over a symmetric model: the quarter square with an absorbing layer
/// on its outer faces takes a quarter of what the whole square with the layer on all four
/// faces takes, to round-off (the on-plane particles of the layer count ½ per plane, the
/// images not at all), while the part matches the whole.
#[test]
fn quarter_square_absorbs_a_quarter_of_the_whole_squares_energy() {
    let layer = |faces: &str| {
        format!(
            "[[boundary]]\nkind = \"absorbing\"\nfaces = [{faces}]\nthickness = {:?}\n",
            8.0 * DX
        )
    };
    let mut part = build::<2>(&(square(12, true, 1.0) + &layer("\"x+\", \"y+\"")));
    let mut whole =
        build::<2>(&(square(12, false, 1.0) + &layer("\"x-\", \"x+\", \"y-\", \"y+\"")));
    let m = matching(&part, &whole);
    let mut worst = 0.0f64;
    for _ in 0..100 {
        part.step().unwrap();
        whole.step().unwrap();
        let (a, b) = (part.summary(), whole.summary());
        worst = worst.max((4.0 * a.absorbed - b.absorbed).abs() / b.absorbed.max(1e-300));
        assert!(differences(&part, &whole, &m).iter().all(|&d| d < 1e-12));
    }
    let (a, b) = (part.summary(), whole.summary());
    eprintln!(
        "quarter vs whole with absorbing faces, 100 steps: absorbed 4×part {:.6e} J, whole {:.6e} J (largest relative difference {worst:.2e}), of a total {:.4e} J",
        4.0 * a.absorbed,
        b.absorbed,
        b.total_energy()
    );
    assert!(
        b.absorbed > 1e-3 * b.total_energy(),
        "the layer takes energy"
    );
    assert!(worst < 1e-12, "{worst}");
}

/// Contact between unbonded soil particles across a symmetry plane: the quarter square with
/// `[contact]` on matches the whole square with it, the own particles meeting the images of
/// the fragments as the whole model's meet the fragments themselves; the contact energy of the
/// part (each pair's half to each end, on-plane particles weighted ½ per plane) is a quarter of
/// the whole's, and the other energies agree as without contact.
#[test]
fn quarter_square_with_contact_matches_whole_square() {
    let on = "[contact]\nenabled = true\n";
    let mut part = build::<2>(&(square(12, true, 0.02) + on));
    let mut whole = build::<2>(&(square(12, false, 0.02) + on));
    let m = matching(&part, &whole);
    let (mut worst, mut largest, mut energy) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..600 {
        part.step().unwrap();
        whole.step().unwrap();
        let (a, b) = (part.summary(), whole.summary());
        let total = b.kinetic + b.internal + b.stored + b.dissipated;
        worst = worst.max((4.0 * a.contact - b.contact).abs() / total);
        largest = largest.max(b.contact / total);
        energy = energy.max((4.0 * a.kinetic - b.kinetic).abs() / total);
    }
    let d = differences(&part, &whole, &m);
    let (a, b) = (part.summary(), whole.summary());
    eprintln!(
        "2D quarter vs whole with contact, 600 steps: contact energy 4×part − whole ≤ {worst:.2e} of the total (largest contact energy {largest:.3e} of it), kinetic ≤ {energy:.2e}; u, v, σ {d:?}; broken 4×part {} whole {}",
        4 * a.broken_bonds,
        b.broken_bonds
    );
    assert!(largest > 1e-6, "the fragments touch: {largest}");
    assert!(worst < 1e-12 && energy < 1e-12, "{worst} {energy}");
    assert!((4.0 * a.broken_bonds as f64 - b.broken_bonds as f64).abs() <= 2.0);
    assert_eq!(part.mirror().unwrap().band_warning(), None);
}

/// The quarter square against the whole one with the `[sph]` keys `sph` added, over `steps`
/// steps ([`compare`], [`check`]).
fn quarter_vs_whole_with(sph: &str, label: &str, steps: usize) {
    let on = format!("[sph]\n{sph}\n");
    let part = build::<2>(&(square(12, true, 0.02) + &on));
    let whole = build::<2>(&(square(12, false, 0.02) + &on));
    let c = compare(part, whole, 2, steps);
    eprintln!(
        "2D quarter vs whole with {label}: {} steps intact: max rel. diff u {:.2e} v {:.2e} σ {:.2e}; {steps} steps: u {:.2e} v {:.2e} σ {:.2e}; energies {:.2e}; broken 4×part {} whole {}",
        c.intact_steps, c.intact[0], c.intact[1], c.intact[2], c.all[0], c.all[1], c.all[2], c.energy, c.broken.0, c.broken.1
    );
    check(&c, 4.0);
}

/// The periodic Shepard filter (every 3 steps) across the planes: the images take their
/// sources' density before the filter, so the quarter is the whole square to round-off.
#[test]
fn quarter_square_with_the_shepard_filter_matches_whole_square() {
    quarter_vs_whole_with("shepard_steps = 3", "the Shepard filter", 600);
}

/// The Shepard start of the gas density across the planes: the charge's inner 3 × 3 cells
/// (whole model) start at half the density and twice the specific energy (the same pressure
/// and energy), so the summation differs from the given field
/// next to the jump, which touches both planes; the sums run over the images too, so the
/// quarter starts from the whole square's densities and stays its part to round-off.
#[test]
fn quarter_square_with_the_shepard_start_matches_whole_square() {
    let on = format!(
        "[sph]\ninitial_density = \"shepard\"\n[[region]]\nmaterial = \"tnt\"\nshape = \"box\"\nmode = \"modify\"\nmin = [{lo:?}, {lo:?}]\nmax = [{hi:?}, {hi:?}]\ndensity = 815.0\nenergy = 9.38e6\n",
        lo = -1.5 * DX,
        hi = 1.5 * DX
    );
    let part = build::<2>(&(square(12, true, 0.02) + &on));
    let whole = build::<2>(&(square(12, false, 0.02) + &on));
    // the start is the whole model's, and differs from the given field
    let m = matching(&part, &whole);
    let (mut diff, mut moved) = (0.0f64, 0.0f64);
    for (i, &j) in m.iter().enumerate() {
        if part.particles.kind[i] == pdsph::Kind::Gas {
            let (a, b) = (part.particles.rho[i], whole.particles.rho[j]);
            diff = diff.max((a - b).abs() / b);
            moved = moved.max((b / 1630.0 - 1.0).abs().min((b / 815.0 - 1.0).abs()));
        }
    }
    eprintln!("Shepard start, quarter vs whole: density {diff:.2e}; largest change from the given field {moved:.3}");
    assert!(moved > 0.05, "the start does not change the field: {moved}");
    assert!(diff < 1e-14, "{diff}");
    let c = compare(part, whole, 2, 600);
    eprintln!(
        "2D quarter vs whole with the Shepard start: {} steps intact: u {:.2e} v {:.2e} σ {:.2e}; 600 steps: u {:.2e} v {:.2e} σ {:.2e}; broken 4×part {} whole {}",
        c.intact_steps, c.intact[0], c.intact[1], c.intact[2], c.all[0], c.all[1], c.all[2], c.broken.0, c.broken.1
    );
    check(&c, 4.0);
}

/// With the viscosity switch on, the quarter still matches the whole square: each image
/// carries its source's α (copied with the other fields), so the gas's Π across the planes is
/// the whole model's. 500 steps: with the switch the charge throws a soil fragment (from
/// y⁰ = Δx, at 820 m/s) across the plane y = 0 at step 527, after which the quarter, which
/// holds nothing on the far side, is no longer the whole model's part.
#[test]
fn quarter_square_with_the_viscosity_switch_matches_whole_square() {
    quarter_vs_whole_with("viscosity_switch = \"morris_monaghan\"", "the switch", 500);
}

/// Round-off while intact, the energies within 10⁻¹² of the total and the broken bonds
/// within the rounding of the part's count (2^k / 2) over the run.
fn check(c: &Comparison, scale: f64) {
    assert!(c.intact_steps >= 5, "compared for {} steps", c.intact_steps);
    assert!(c.intact.iter().all(|&x| x < 1e-12), "{:?}", c.intact);
    assert!(c.energy < 1e-12, "{}", c.energy);
    assert!(c.broken.1 > 1000.0, "the run breaks bonds");
    assert!(
        (c.broken.0 - c.broken.1).abs() <= scale / 2.0,
        "{:?}",
        c.broken
    );
}

/// A small symmetric 2D case file (a quarter) for the CLI tests.
fn quarter_file(dir: &std::path::Path) -> std::path::PathBuf {
    let f = dir.join("quarter.toml");
    std::fs::write(&f, square(8, true, 0.02)).unwrap();
    f
}

fn cli_csv(case: &std::path::Path, dir: &std::path::Path, tag: &str, extra: &[&str]) -> Vec<u8> {
    let csv = dir.join(format!("{tag}.csv"));
    let mut args = vec![case.to_str().unwrap(), "--final-csv", csv.to_str().unwrap()];
    args.extend_from_slice(extra);
    crate::common::assert_ok(&crate::common::run_cli(&args, &dir.join(tag)));
    std::fs::read(csv).unwrap()
}

#[test]
fn symmetric_runs_are_bitwise_identical_on_threads_serial_and_across_a_restart() {
    let dir = crate::common::scratch("symmetry-bitwise");
    let case = quarter_file(&dir);
    let serial = cli_csv(&case, &dir, "serial", &["--serial", "--steps", "40"]);
    let one = cli_csv(&case, &dir, "t1", &["--threads", "1", "--steps", "40"]);
    let two = cli_csv(&case, &dir, "t2", &["--threads", "2", "--steps", "40"]);
    // the final CSV holds the own particles only
    let rows = String::from_utf8_lossy(&serial).lines().count() - 1;
    assert_eq!(rows, 9 * 9);
    assert!(serial == one, "serial and 1 thread differ");
    assert!(serial == two, "serial and 2 threads differ");
    let _ = cli_csv(
        &case,
        &dir,
        "first",
        &[
            "--threads",
            "2",
            "--steps",
            "20",
            "--checkpoint-every",
            "20",
        ],
    );
    let ck = dir.join("first").join("checkpoint.ckpt");
    let again = cli_csv(
        &case,
        &dir,
        "again",
        &[
            "--threads",
            "2",
            "--steps",
            "40",
            "--restart",
            ck.to_str().unwrap(),
        ],
    );
    assert!(serial == again, "the restarted run differs");
}

fn refused(text: &str) -> String {
    match Case::from_str_with("sym.toml", text, &[]) {
        Err(e) => e.to_string(),
        Ok(c) => match Simulation::<f64, 2>::from_case(&c, "sym.toml") {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted: {text}"),
        },
    }
}

#[test]
fn bad_symmetry_planes_are_refused_naming_file_key_and_reason() {
    let base = square(4, true, 0.02);
    let quarter = |planes: &str| {
        let head = &base[..base.find("[[symmetry]]").unwrap()];
        format!("{head}{planes}")
    };
    let cases = [
        (
            quarter("[[symmetry]]\naxis = \"z\"\nat = 0.0\n"),
            "symmetry[0].axis",
            "dimension 2",
        ),
        (
            quarter("[[symmetry]]\naxis = \"q\"\nat = 0.0\n"),
            "symmetry[0].axis",
            "must be one of",
        ),
        (
            quarter("[[symmetry]]\naxis = \"x\"\nat = 0.0\n[[symmetry]]\naxis = \"x\"\nat = 0.0\n"),
            "symmetry[1].at",
            "two planes on an axis must be at its two faces",
        ),
        (
            quarter(&format!(
                "[[symmetry]]\naxis = \"x\"\nat = 0.0\n[[symmetry]]\naxis = \"x\"\nat = {:?}\n",
                4.0 * DX
            )),
            "symmetry[1].at",
            "farther apart than the image band",
        ),
        (
            quarter(&"[[symmetry]]\naxis = \"y\"\nat = 0.0\n".repeat(3)),
            "symmetry[2].axis",
            "at most two planes per axis",
        ),
        (
            quarter("[[symmetry]]\naxis = \"x\"\nat = -0.01\n"),
            "symmetry[0].at",
            "touch the model",
        ),
        (
            quarter("[[symmetry]]\naxis = \"y\"\nat = 0.002\n"),
            "symmetry[0].at",
            "cuts the model",
        ),
        (
            quarter("[[symmetry]]\naxis = \"x\"\nat = 0.0\nband = -0.01\n"),
            "symmetry[0].band",
            "positive distance",
        ),
        (
            quarter("[[symmetry]]\naxis = \"x\"\nat = 0.0\nband = nan\n"),
            "symmetry[0].band",
            "positive distance",
        ),
        (
            quarter("[[symmetry]]\naxis = \"x\"\nat = 0.0\nside = 1\n"),
            "side",
            "",
        ),
    ];
    for (text, key, why) in &cases {
        let e = refused(text);
        assert!(
            e.contains("sym.toml") && e.contains(key) && e.contains(why),
            "{e}"
        );
    }
    // a plane one spacing off the model's face is accepted
    let ok = quarter(&format!("[[symmetry]]\naxis = \"x\"\nat = {:?}\n", -DX));
    let c = Case::from_str_with("sym.toml", &ok, &[]).unwrap();
    assert!(Simulation::<f64, 2>::from_case(&c, "sym.toml").is_ok());
}

/// Symmetric runs on 2 and 3 ranks (thin layers; ranks as threads): the final state is the
/// single-process run's bit for bit and the whole-model sums agree to round-off. The images
/// are owned by no rank: a rank holding one holds its source and refreshes the image after
/// each ghost exchange. The quarter square breaks bonds next to the planes and, with a thin
/// ghost margin, redistributes (the images re-made from their sources' records); it runs
/// with contact too; the eighth cube has three planes.
#[test]
fn symmetric_runs_on_2_and_3_ranks_are_bitwise_the_single_process_run() {
    use pdsph::dist::DistOptions;
    let thin_margin = DistOptions {
        margin: 0.2,
        ..Default::default()
    };
    let c = Case::from_str_with("sym.toml", &square(12, true, 0.02), &[]).unwrap();
    let (sum, st) = crate::distributed::check_case::<2>(&c, "sym.toml", 300, thin_margin, &[true]);
    assert!(sum.broken_bonds > 0, "bonds break");
    assert!(
        st.iter().any(|s| s.redistributions > 0),
        "no redistribution: {st:?}"
    );
    let on = "[contact]\nenabled = true\n";
    let c = Case::from_str_with("sym.toml", &(square(12, true, 0.02) + on), &[]).unwrap();
    crate::distributed::check_case::<2>(&c, "sym.toml", 300, thin_margin, &[true]);
    let c = Case::from_str_with("sym.toml", &cube(6, true, 0.02), &[]).unwrap();
    crate::distributed::check_case::<3>(&c, "sym.toml", 40, DistOptions::default(), &[true]);
    // two planes on one axis
    let c = Case::from_str_with("sym.toml", &strip(true), &[]).unwrap();
    crate::distributed::check_case::<2>(&c, "sym.toml", 60, DistOptions::default(), &[true]);
}

/// A symmetric run checkpointed on 2 ranks restarts on one process and on 3 ranks, and
/// both end bitwise where the uninterrupted single-process run ends.
#[test]
fn a_symmetric_checkpoint_from_ranks_restarts_on_one_process_and_on_ranks() {
    use pdsph::dist::{run_distributed, LocalComm};
    use pdsph::run::{run_case, RunOptions};
    let c = Case::from_str_with("sym.toml", &square(12, true, 0.02), &[]).unwrap();
    let dir = crate::common::scratch("symmetry-ranks-restart");
    let base = RunOptions {
        threads: Some(1),
        ..Default::default()
    };
    let csv = |tag: &str| dir.join(format!("{tag}.csv"));
    let whole = RunOptions {
        out: Some(dir.join("whole")),
        final_csv: Some(csv("whole")),
        max_steps: Some(200),
        ..base.clone()
    };
    run_case(&c, "sym.toml", &whole, &mut |_| {}).unwrap();
    let first = RunOptions {
        out: Some(dir.join("first")),
        max_steps: Some(100),
        checkpoint_every: Some(100),
        ..base.clone()
    };
    for r in LocalComm::run(2, |comm| {
        run_distributed(&c, "sym.toml", &first, comm, &mut |_| {}).map(|_| ())
    }) {
        r.unwrap();
    }
    let ck = dir.join("first").join("checkpoint.ckpt");
    let again = |tag: &str| RunOptions {
        out: Some(dir.join(tag)),
        final_csv: Some(csv(tag)),
        max_steps: Some(200),
        restart: Some(ck.clone()),
        ..base.clone()
    };
    run_case(&c, "sym.toml", &again("one"), &mut |_| {}).unwrap();
    let three = again("three");
    for r in LocalComm::run(3, |comm| {
        run_distributed(&c, "sym.toml", &three, comm, &mut |_| {}).map(|_| ())
    }) {
        r.unwrap();
    }
    let want = std::fs::read(csv("whole")).unwrap();
    assert!(
        std::fs::read(csv("one")).unwrap() == want,
        "restart on one process differs"
    );
    assert!(
        std::fs::read(csv("three")).unwrap() == want,
        "restart on 3 ranks differs"
    );
}

/// Symmetry planes with ranks need the thin ghost layers: the deep ones are refused naming
/// the key.
#[test]
fn symmetry_with_deep_ghost_layers_is_refused_naming_the_key() {
    let c = Case::from_str_with(
        "sym.toml",
        &square(4, true, 0.02),
        &["parallel.layers=\"deep\"".into()],
    )
    .unwrap();
    let dir = crate::common::scratch("symmetry-ranks");
    let opts = pdsph::run::RunOptions {
        out: Some(dir),
        threads: Some(1),
        ..Default::default()
    };
    let errs = pdsph::dist::LocalComm::run(2, |comm| {
        pdsph::dist::run_distributed(&c, "sym.toml", &opts, comm, &mut |_| {})
            .err()
            .map(|e| e.to_string())
    });
    for e in errs {
        let e = e.expect("refused");
        assert!(
            e.contains("sym.toml") && e.contains("parallel.layers") && e.contains("thin"),
            "{e}"
        );
    }
}

#[test]
fn a_too_narrow_image_band_is_detected() {
    // the quarter square with images of the gas only (band ½ Δx: no soil imaged): the gas
    // next to the planes pairs with soil whose images are missing, the check warns at the
    // first step, and the part departs from the whole model
    let text = square(12, true, 0.02);
    let c = Case::from_str_with("sym.toml", &text, &[]).unwrap();
    let (mut p, materials, settings) = Simulation::<f64, 2>::case_parts(&c, "sym.toml").unwrap();
    let planes = pdsph::case::symmetry::planes_of(&c, "sym.toml", &p).unwrap();
    let mirror = pdsph::symmetry::Mirror::build(&mut p, &planes, 0.5 * DX);
    let mut part = Simulation::new_mirrored(p, materials, settings, mirror).unwrap();
    let mut whole = build::<2>(&square(12, false, 0.02));
    let m = matching(&part, &whole);
    part.step().unwrap();
    whole.step().unwrap();
    let w = part
        .mirror()
        .unwrap()
        .band_warning()
        .expect("the check warns");
    assert!(
        w.contains("no image across the plane") && w.contains("gas particle"),
        "{w}"
    );
    let d = differences(&part, &whole, &m);
    assert!(d.iter().any(|&x| x > 1e-6), "{d:?}");
}

/// The 2D strip x ∈ [0, 20 Δx], y ∈ [0, 8 Δx] with planes at x = 0 and at both y = 0 and
/// y = 8 Δx (`part`), or the whole model it stands for, cut to x ∈ [−20, 20] Δx and a stack of
/// eleven cells y ∈ [−40, 48] Δx: sand at rest but for v_x = ±0.1 m/s for 0.5 ≤ ±x/Δx ≤ 3.5
/// and v_y = ±0.1 m/s where y/Δx mod 16 ∈ [0.5, 3.5] (+) or [12.5, 15.5] (−), so that the
/// field is mirror-symmetric about x = 0 and about every y = 8 k Δx.
fn strip(part: bool) -> String {
    let (x0, y0, y1) = if part {
        (0.0, 0.0, 8.0)
    } else {
        (-20.0, -40.0, 48.0)
    };
    let mut t = case_text(
        2,
        &[x0 * DX, y0 * DX],
        &[20.0 * DX, y1 * DX],
        &[],
        &[],
        &[],
        1.0,
    );
    let cut = t.find("[[region]]\nmaterial = \"tnt\"").unwrap();
    t.truncate(cut);
    let boxed = |lo: [f64; 2], hi: [f64; 2], v: [f64; 2]| {
        format!(
            "[[region]]\nmaterial = \"sand\"\nshape = \"box\"\nmode = \"modify\"\nmin = [{:?}, {:?}]\nmax = [{:?}, {:?}]\nvelocity = [{:?}, {:?}]\n",
            lo[0] * DX, lo[1] * DX, hi[0] * DX, hi[1] * DX, v[0], v[1]
        )
    };
    let mut xs = vec![(0.5, 3.5, 0.1)];
    if !part {
        xs.push((-3.5, -0.5, -0.1));
    }
    let ys: Vec<(f64, f64, f64)> = (-3..=3)
        .flat_map(|k| {
            let c = 16.0 * k as f64;
            [(c + 0.5, c + 3.5, 0.1), (c - 3.5, c - 0.5, -0.1)]
        })
        .filter(|&(a, b, _)| a >= y0 && b <= y1)
        .collect();
    for &(a, b, vx) in &xs {
        t += &boxed([a, -100.0], [b, 100.0], [vx, 0.0]);
    }
    for &(a, b, vy) in &ys {
        t += &boxed([-100.0, a], [100.0, b], [0.0, vy]);
    }
    for &(a, b, vx) in &xs {
        for &(c, d, vy) in &ys {
            t += &boxed([a, c], [b, d], [vx, vy]);
        }
    }
    if part {
        for (a, at) in [("x", 0.0), ("y", 0.0), ("y", 8.0 * DX)] {
            t += &format!("[[symmetry]]\naxis = \"{a}\"\nat = {at:?}\n");
        }
    }
    t
}

/// Two planes on one axis: the strip between y = 0 and y = 8 Δx (and x = 0) is the cell of
/// the whole mirrored stack ([`strip`]); over 100 steps its u, v and σ are the middle cell's
/// to round-off, and its particles on the planes stay on them. The cut stack's free ends,
/// 40 Δx away, are out of reach in 5 µs: with seven cells (24 Δx) their tail, which the
/// explicit step carries 2δ per step, showed in σ at 2·10⁻¹²; with eleven, 7·10⁻¹⁶.
#[test]
fn a_strip_between_two_parallel_planes_matches_the_whole_mirrored_stack() {
    let mut part = build::<2>(&strip(true));
    let mut whole = build::<2>(&strip(false));
    assert_eq!(part.n_real(), 21 * 9);
    let m = part.mirror().unwrap();
    // images across each y plane, across x = 0, and the corners of x = 0 with each y plane
    let sets: std::collections::BTreeSet<u8> = m.images.iter().map(|&(_, s)| s).collect();
    assert_eq!(sets.into_iter().collect::<Vec<_>>(), vec![1, 2, 3, 4, 5]);
    let map = matching(&part, &whole);
    let mut worst = [0.0f64; 3];
    for _ in 0..100 {
        part.step().unwrap();
        whole.step().unwrap();
        let d = differences(&part, &whole, &map);
        for q in 0..3 {
            worst[q] = worst[q].max(d[q]);
        }
        for &(i, mask) in &part.mirror().unwrap().on_plane {
            let (i, x) = (i as usize, part.particles.x(i as usize));
            if mask & 1 == 1 {
                assert_eq!((part.particles.v[i][0], x[0]), (0.0, 0.0));
            }
            if mask & 2 == 2 {
                assert_eq!(part.particles.v[i][1], 0.0);
                assert!(x[1] == 0.0 || x[1] == 8.0 * DX, "{x:?}");
            }
        }
    }
    let moved = (0..part.n_real())
        .map(|i| part.particles.u[i].norm())
        .fold(0.0, f64::max);
    eprintln!(
        "strip between two planes vs stack: 100 steps: max rel. diff u {:.2e} v {:.2e} σ {:.2e} (max |u| {moved:.2e} m)",
        worst[0], worst[1], worst[2]
    );
    assert!(moved > 1e-8, "the strip moves");
    assert!(worst.iter().all(|&x| x < 1e-12), "{worst:?}");
}
