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

/// Runs the TNT cube (the built-in case) for `steps` steps with charges of 343, 1331 and 3375 (`--set charge=N`)
/// particles at each thread count, without output.
pub fn tnt_cube_scaling(
    threads: &[usize],
    steps: u64,
    mut each: impl FnMut(&ScalingRun),
) -> Result<Vec<ScalingRun>> {
    let mut runs = Vec::new();
    for charge in [343usize, 1331, 3375] {
        let sets = vec![format!("charge={charge}"), "output.vtk=false".to_string()];
        let case =
            Case::from_str_with("tnt_cube.toml (built-in)", crate::DEFAULT_CASE_TEXT, &sets)?;
        for &t in threads {
            let opts = RunOptions {
                threads: Some(t),
                max_steps: Some(steps),
                ..RunOptions::default()
            };
            let rep = run_case(&case, "tnt_cube.toml (built-in)", &opts, &mut |_| {})?;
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
