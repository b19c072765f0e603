//! Wall-clock timing of a run in the paper's Table 1 categories.

use std::time::{Duration, Instant};

/// Accumulated times (s) in the categories of the paper's Table 1.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timings {
    /// Preprocess — Linklist: PD family construction.
    pub linklist: f64,
    /// Preprocess — Others: reading the case, generating particles.
    pub preprocess_others: f64,
    /// Initialize: shape tensors, first neighbour list and rates.
    pub initialize: f64,
    /// Solve — SPHlink: SPH neighbour-list updates.
    pub sph_link: f64,
    /// Solve — SPH rates: correction matrices and SPH rates.
    pub sph_rates: f64,
    /// Solve — PD acceleration: kinematics, stress, viscosity, force, bond failure.
    pub pd_acceleration: f64,
    /// Solve — Others: time integration, checks, output.
    pub solve_others: f64,
}

impl Timings {
    /// The seven categories in Table 1 order (Linklist, Preprocess others, Initialize,
    /// SPHlink, SPH rates, PD acceleration, Solve others).
    pub fn parts(&self) -> [f64; 7] {
        [
            self.linklist,
            self.preprocess_others,
            self.initialize,
            self.sph_link,
            self.sph_rates,
            self.pd_acceleration,
            self.solve_others,
        ]
    }

    /// The timings of [`Timings::parts`].
    pub fn from_parts(p: [f64; 7]) -> Timings {
        let [linklist, preprocess_others, initialize, sph_link, sph_rates, pd_acceleration, solve_others] =
            p;
        Timings {
            linklist,
            preprocess_others,
            initialize,
            sph_link,
            sph_rates,
            pd_acceleration,
            solve_others,
        }
    }

    /// Solve total.
    pub fn solve(&self) -> f64 {
        self.sph_link + self.sph_rates + self.pd_acceleration + self.solve_others
    }

    /// Total.
    pub fn total(&self) -> f64 {
        self.linklist + self.preprocess_others + self.initialize + self.solve()
    }

    /// The breakdown as CSV (header + one row).
    pub fn csv(&self) -> String {
        format!(
            "linklist,preprocess_others,initialize,sph_link,sph_rates,pd_acceleration,solve_others,solve,total\n{},{:.6},{:.6}\n",
            self.parts().map(|x| format!("{x:.6}")).join(","),
            self.solve(),
            self.total()
        )
    }

    /// A printable table in the layout of the paper's Table 1.
    pub fn table(&self) -> String {
        format!(
            "  Preprocess  Linklist        {:>10.4} s\n              Others          {:>10.4} s\n  Initialize                  {:>10.4} s\n  Solve       SPHlink         {:>10.4} s\n              SPH rates       {:>10.4} s\n              PD acceleration {:>10.4} s\n              Others          {:>10.4} s\n  Total                       {:>10.4} s\n",
            self.linklist,
            self.preprocess_others,
            self.initialize,
            self.sph_link,
            self.sph_rates,
            self.pd_acceleration,
            self.solve_others,
            self.total()
        )
    }
}

/// A stopwatch adding elapsed time into a slot.
pub struct Stopwatch(Instant);

impl Stopwatch {
    /// Starts timing.
    pub fn start() -> Self {
        Stopwatch(Instant::now())
    }
    /// Adds the time since start (or the last lap) to `slot` and restarts.
    pub fn lap(&mut self, slot: &mut f64) {
        let now = Instant::now();
        *slot += (now - self.0).as_secs_f64();
        self.0 = now;
    }
    /// Elapsed time.
    pub fn elapsed(&self) -> Duration {
        self.0.elapsed()
    }
}
