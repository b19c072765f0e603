//! The scaling study of the paper's §4.2 (Table 1, Figs. 6–7): the TNT cube with the three
//! charges at several thread counts, the Table 1 breakdown of each run, the speed-up
//! Sp = T₁/T_N (53) and the efficiency Ep = Sp/N (54).

use crate::case::Case;
use crate::error::Result;
use crate::run::{run_case, RunOptions};
use crate::timing::Timings;

/// One run of the study.
#[derive(Clone, Debug)]
pub struct ScalingRun {
    /// SPH particles in the charge (343, 1331, 3375).
    pub charge: usize,
    /// Threads.
    pub threads: usize,
    /// The breakdown.
    pub timings: Timings,
}

/// Which TNT cube a scaling study runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TntLattice {
    /// The paper's graded mesh (`cases/tnt_cube.toml`, the built-in case): 4, 6 and 8 mm
    /// charges.
    Graded,
    /// The uniform 1 mm lattice (`cases/tnt_cube_uniform.toml`): 7, 11 and 15 mm charges.
    Uniform,
}

impl TntLattice {
    /// The case file's name and text.
    pub fn case(self) -> (&'static str, &'static str) {
        match self {
            TntLattice::Graded => ("tnt_cube.toml (built-in)", crate::DEFAULT_CASE_TEXT),
            TntLattice::Uniform => ("tnt_cube_uniform.toml (built-in)", crate::UNIFORM_CASE_TEXT),
        }
    }
}

/// Runs the built-in TNT cube (the paper's graded mesh) for `steps` steps with charges of
/// 343, 1331 and 3375 particles (`--set charge=N`) at each thread count, without output.
pub fn tnt_cube_scaling(
    threads: &[usize],
    steps: u64,
    each: impl FnMut(&ScalingRun),
) -> Result<Vec<ScalingRun>> {
    tnt_cube_scaling_on(TntLattice::Graded, threads, steps, None, each)
}

/// [`tnt_cube_scaling`] on either lattice, with a cap on the SIMD level (`None`: the
/// default, [`crate::simd::DEFAULT_CAP`]).
pub fn tnt_cube_scaling_on(
    lattice: TntLattice,
    threads: &[usize],
    steps: u64,
    simd: Option<crate::simd::SimdLevel>,
    mut each: impl FnMut(&ScalingRun),
) -> Result<Vec<ScalingRun>> {
    let (file, text) = lattice.case();
    let mut runs = Vec::new();
    for charge in [343usize, 1331, 3375] {
        let sets = vec![format!("charge={charge}"), "output.vtk=false".to_string()];
        let case = Case::from_str_with(file, text, &sets)?;
        for &t in threads {
            let rep = run_without_output(&case, file, t, steps, simd)?;
            let r = ScalingRun {
                charge,
                threads: t,
                timings: rep.timings,
            };
            each(&r);
            runs.push(r);
        }
    }
    Ok(runs)
}

/// One benchmark run of `case`: `steps` steps on `threads` threads at the SIMD cap `simd`,
/// with no output directory.
fn run_without_output(
    case: &Case,
    file: &str,
    threads: usize,
    steps: u64,
    simd: Option<crate::simd::SimdLevel>,
) -> Result<crate::run::RunReport> {
    let opts = RunOptions {
        threads: Some(threads),
        simd,
        max_steps: Some(steps),
        ..RunOptions::default()
    };
    run_case(case, file, &opts, &mut |_| {})
}

/// Speed-up Sp = T₁/T_N (53) and efficiency Ep = Sp/N (54) of each run against the
/// single-thread (or smallest thread count) run of the same charge.
pub fn speedups(runs: &[ScalingRun]) -> Vec<(usize, usize, f64, f64)> {
    runs.iter()
        .map(|r| {
            let base = runs
                .iter()
                .filter(|b| b.charge == r.charge)
                .min_by_key(|b| b.threads)
                .expect("a run of the same charge");
            let sp = base.timings.total() * base.threads as f64 / r.timings.total();
            (r.charge, r.threads, sp, sp / r.threads as f64)
        })
        .collect()
}

/// The study as CSV: one row per run with the breakdown, Sp and Ep.
pub fn scaling_csv(runs: &[ScalingRun]) -> String {
    let mut s = String::from("charge,threads,linklist,preprocess_others,initialize,sph_link,sph_rates,pd_acceleration,solve_others,total,speedup,efficiency\n");
    for (r, (_, _, sp, ep)) in runs.iter().zip(speedups(runs)) {
        let t = &r.timings;
        s += &format!(
            "{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3}\n",
            r.charge,
            r.threads,
            t.linklist,
            t.preprocess_others,
            t.initialize,
            t.sph_link,
            t.sph_rates,
            t.pd_acceleration,
            t.solve_others,
            t.total(),
            sp,
            ep
        );
    }
    s
}

/// One run of the SPH speed benchmark ([`gas_blast`]).
#[derive(Clone, Debug)]
pub struct GasBlastRun {
    /// Threads.
    pub threads: usize,
    /// Steps taken.
    pub steps: u64,
    /// Particles (all gas).
    pub particles: usize,
    /// Σ directed entries inside the support over the rate evaluations.
    pub inside: u64,
    /// Rate evaluations counted (one per step).
    pub evaluations: u64,
    /// The breakdown.
    pub timings: Timings,
}

impl GasBlastRun {
    /// The SPH time: the link list and the rates (s).
    pub fn sph_time(&self) -> f64 {
        self.timings.sph_link + self.timings.sph_rates
    }

    /// SPH time per particle and rate evaluation (µs), the figure LAMMPS's "Loop time" per
    /// atom-step compares with.
    pub fn per_particle_step_us(&self) -> f64 {
        self.sph_time() / (self.particles as f64 * self.evaluations as f64) * 1e6
    }

    /// SPH time per directed entry inside the support (ns).
    pub fn per_interaction_ns(&self) -> f64 {
        self.sph_time() / self.inside as f64 * 1e9
    }
}

/// The SPH speed benchmark: `cases/gas_blast_3d.toml` (LAMMPS's `sph/idealgas` blast deck
/// on the same 31³ lattice; `shared/peers/in.sph_blast`) for `steps` steps at each thread
/// count, without output, with a cap on the SIMD level (`None`: the default).
pub fn gas_blast(
    threads: &[usize],
    steps: u64,
    simd: Option<crate::simd::SimdLevel>,
    mut each: impl FnMut(&GasBlastRun),
) -> Result<Vec<GasBlastRun>> {
    let file = "gas_blast_3d.toml (built-in)";
    let case = Case::from_str_with(file, crate::GAS_BLAST_CASE_TEXT, &[])?;
    let mut runs = Vec::new();
    for &t in threads {
        let rep = run_without_output(&case, file, t, steps, simd)?;
        let r = GasBlastRun {
            threads: t,
            steps: rep.steps,
            particles: rep.particles.0,
            inside: rep.neighbours.inside,
            evaluations: rep.neighbours.evaluations,
            timings: rep.timings,
        };
        each(&r);
        runs.push(r);
    }
    Ok(runs)
}

/// The SPH loops' speed-up Sp (53) and efficiency Ep (54) of each run against the run on the
/// fewest threads, from the SPH time (link and rates).
pub fn gas_blast_speedups(runs: &[GasBlastRun]) -> Vec<(f64, f64)> {
    let base = runs.iter().min_by_key(|r| r.threads);
    runs.iter()
        .map(|r| {
            let sp = base.map_or(1.0, |b| b.sph_time() * b.threads as f64 / r.sph_time());
            (sp, sp / r.threads as f64)
        })
        .collect()
}

/// The SPH benchmark as CSV: one row per run, with the SPH loops' speed-up and efficiency
/// against the run on the fewest threads.
pub fn gas_blast_csv(runs: &[GasBlastRun]) -> String {
    let mut s = String::from(
        "threads,steps,particles,sph_link,sph_rates,total,us_per_particle_step,ns_per_interaction,sph_speedup,sph_efficiency\n",
    );
    for (r, (sp, ep)) in runs.iter().zip(gas_blast_speedups(runs)) {
        s += &format!(
            "{},{},{},{:.4},{:.4},{:.4},{:.4},{:.2},{:.3},{:.3}\n",
            r.threads,
            r.steps,
            r.particles,
            r.timings.sph_link,
            r.timings.sph_rates,
            r.timings.total(),
            r.per_particle_step_us(),
            r.per_interaction_ns(),
            sp,
            ep
        );
    }
    s
}

/// One run of the size study ([`size_study`]).
#[derive(Clone, Debug)]
pub struct SizeRun {
    /// Lattice nodes per axis of the soil cube.
    pub nodes: usize,
    /// Particles (soil and gas).
    pub particles: usize,
    /// SPH particles in the charge.
    pub gas: usize,
    /// Directed PD bonds of the intact families.
    pub bonds: usize,
    /// Threads.
    pub threads: usize,
    /// Steps taken.
    pub steps: u64,
    /// The breakdown.
    pub timings: Timings,
}

impl SizeRun {
    /// The step loop's time per step (s): Solve over the steps, without the set-up.
    pub fn per_step(&self) -> f64 {
        self.timings.solve() / self.steps.max(1) as f64
    }

    /// The step loop's time per particle-step (µs).
    pub fn per_particle_step_us(&self) -> f64 {
        self.per_step() / self.particles.max(1) as f64 * 1e6
    }

    /// The PD update's time per directed bond-step (ns), threads not counted (wall time).
    pub fn per_bond_step_ns(&self) -> f64 {
        self.timings.pd_acceleration / (self.bonds.max(1) as f64 * self.steps.max(1) as f64) * 1e9
    }
}

/// The `--set`s of the uniform TNT cube (`cases/tnt_cube_uniform.toml`, a 0.03 m cube) on
/// `nodes`³ lattice nodes: Δx = 0.03/(nodes − 1) for the soil and the charge, the charge the
/// odd k³ with k Δx nearest 7 mm (7³ on the shipped 31³ lattice, 39³ on 170³), dt = 50 ns ×
/// Δx/1 mm (the shipped step scaled with the CFL limit), no frames.
pub fn size_sets(nodes: usize) -> Vec<String> {
    let dx = 0.03 / (nodes.max(2) - 1) as f64;
    let mut k = (0.007 / dx).round().max(1.0) as usize;
    if k % 2 == 0 {
        k += 1;
    }
    vec![
        format!("region.0.spacing={dx:e}"),
        format!("region.1.spacing={dx:e}"),
        format!("charge={}", k * k * k),
        format!("time.dt={:e}", 5e-8 * dx / 1e-3),
        "output.vtk=false".to_string(),
    ]
}

/// The cost against the problem size: the uniform TNT cube of [`size_sets`] on each lattice
/// of `nodes` (in ascending order, so that a process's peak memory after a run is that run's)
/// for `steps` steps at each thread count. The paper's size is `nodes` = 170 (4.9 M
/// particles). A lattice too large for the machine is refused before it is allocated.
pub fn size_study(
    nodes: &[usize],
    threads: &[usize],
    steps: u64,
    simd: Option<crate::simd::SimdLevel>,
    mut each: impl FnMut(&SizeRun),
) -> Result<Vec<SizeRun>> {
    let (file, text) = TntLattice::Uniform.case();
    let mut sorted = nodes.to_vec();
    sorted.sort_unstable();
    let mut runs = Vec::new();
    for &n in &sorted {
        let case = Case::from_str_with(file, text, &size_sets(n))?;
        for &t in threads {
            let rep = run_without_output(&case, file, t, steps, simd)?;
            let r = SizeRun {
                nodes: n,
                particles: rep.particles.0,
                gas: rep.particles.1,
                bonds: rep.memory.as_ref().map_or(0, |m| m.bonds),
                threads: t,
                steps: rep.steps,
                timings: rep.timings,
            };
            each(&r);
            runs.push(r);
        }
    }
    Ok(runs)
}

/// The size study as CSV: one row per run, with the time per step, per particle-step and per
/// directed bond-step of the PD update.
pub fn size_csv(runs: &[SizeRun]) -> String {
    let mut s = String::from("nodes,particles,gas,bonds,threads,steps,linklist,initialize,solve,per_step,per_particle_step_us,pd_per_bond_step_ns\n");
    for r in runs {
        s += &format!(
            "{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.6},{:.4},{:.3}\n",
            r.nodes,
            r.particles,
            r.gas,
            r.bonds,
            r.threads,
            r.steps,
            r.timings.linklist,
            r.timings.initialize,
            r.timings.solve(),
            r.per_step(),
            r.per_particle_step_us(),
            r.per_bond_step_ns()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::size_sets;

    /// The value of `key=` in `sets`.
    fn value(sets: &[String], key: &str) -> f64 {
        let s = sets
            .iter()
            .find_map(|s| s.strip_prefix(&format!("{key}=")))
            .unwrap_or_else(|| panic!("no {key} in {sets:?}"));
        s.parse().unwrap()
    }

    /// On 31³ nodes the size study's lattice is the shipped cube (Δx = 1 mm, the 7³ charge,
    /// dt = 50 ns); on 170³ it is the paper's size with the 39³ charge of about 7 mm.
    #[test]
    fn the_size_study_lattices_scale_the_shipped_cube() {
        let s = size_sets(31);
        assert!((value(&s, "region.0.spacing") - 1e-3).abs() < 1e-18);
        assert_eq!(value(&s, "region.1.spacing"), value(&s, "region.0.spacing"));
        assert_eq!(value(&s, "charge"), 343.0);
        assert!((value(&s, "time.dt") - 5e-8).abs() < 1e-22);
        let s = size_sets(170);
        let dx = value(&s, "region.0.spacing");
        assert!((dx - 0.03 / 169.0).abs() < 1e-18);
        assert_eq!(value(&s, "charge"), 59_319.0);
        assert!((value(&s, "time.dt") / dx - 5e-5).abs() < 1e-12);
        // the charge is always an odd cube, centred on a node
        for n in [11, 47, 67, 101, 135] {
            let k = value(&size_sets(n), "charge").cbrt().round() as usize;
            assert_eq!(k * k * k, value(&size_sets(n), "charge") as usize);
            assert_eq!(k % 2, 1, "{n} nodes: charge {k}³");
        }
    }
}
