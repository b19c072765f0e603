//! Checking a case without running it (`pdsph check`): the particles and bonds it sets up,
//! the memory they take, the CFL time step, the frames and output size a run would write,
//! and the first problem found.

use crate::case::Case;
use crate::error::Result;
use crate::real::Real;
use crate::sim::Simulation;

/// What `pdsph check` reports.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckReport {
    /// Particles: total, gas, soil.
    pub particles: (usize, usize, usize),
    /// PD bonds (each pair once).
    pub bonds: usize,
    /// The case's time step (s).
    pub dt: f64,
    /// The CFL limit C min h/(c + |v|) of the initial state (s).
    pub cfl_dt: f64,
    /// Steps to the end time at dt.
    pub steps: u64,
    /// Frames a run writes (the first, one per interval, the last).
    pub frames: u64,
    /// Estimated bytes of one VTK frame before compression.
    pub frame_bytes: u64,
    /// Estimated bytes of the simulation's arrays after set-up (particles, bonds, PD state),
    /// not counting the SPH neighbour list built in the first step.
    pub memory_bytes: u64,
    /// Estimated bytes of the SPH neighbour list (gas pairs within the kernel support).
    pub neighbour_bytes: u64,
    /// The first problem found (the run would stop with it), if any.
    pub problem: Option<String>,
}

/// Sets up `case` (`file` names it in messages) and reports on it. A case that cannot be set
/// up is an error; a case that sets up but would not run (dt above the CFL limit) is
/// reported in [`CheckReport::problem`].
pub fn check_case(case: &Case, file: &str) -> Result<CheckReport> {
    crate::dispatch_case!(case, |T, D| check_generic::<T, D>(case, file))
}

/// The number of frames a run to `end` with frames every `interval` writes: the initial
/// one, one each time the interval is passed, and the final state when it is not on the
/// schedule (with `interval = 0`: the first and the last).
pub fn frame_count(end: f64, dt: f64, interval: f64) -> u64 {
    if !(interval > 0.0) {
        return 2;
    }
    let steps = ((end / dt).round() as u64).max(1);
    let periodic = ((end + 0.5 * dt) / interval).floor() as u64;
    let last_on_schedule = {
        // the step of the last periodic frame is the last step when end is a multiple
        let t_last = periodic as f64 * interval;
        (t_last / dt).round() as u64 >= steps
    };
    1 + periodic + u64::from(!last_on_schedule)
}

fn check_generic<T: Real, const D: usize>(case: &Case, file: &str) -> Result<CheckReport> {
    let parts = Simulation::<T, D>::case_parts(case, file)?;
    let mut sim = Simulation::from_parts(case, file, parts)?;
    let p = &sim.particles;
    let n = sim.n_real();
    let own = |k: crate::Kind| p.kind[..n].iter().filter(|&&x| x == k).count();
    let gas = own(crate::Kind::Gas);
    let soil = own(crate::Kind::Soil);
    let (cfl_dt, _) = sim.cfl_limit();
    let dt = case.time.dt;
    let mut problem = None;
    if n == 0 {
        problem = Some("the case generates no particles".to_string());
    } else if let Err(m) = sim.check_initial_cfl() {
        problem = Some(format!("{file}: time.dt = {dt:e} {m}"));
    } else if case.time.end < dt {
        problem = Some(format!(
            "{file}: time.end = {:e} is shorter than one step (time.dt = {dt:e})",
            case.time.end
        ));
    }
    let real = std::mem::size_of::<T>() as u64;
    let d = D as u64;
    let (bonds, bond_bytes, point_bytes) = match &sim.pd {
        Some(pd) => {
            let f = &pd.families;
            let directed = f.neighbour.len() as u64;
            let per_bond = 4
                + 1
                + match f.geo {
                    crate::pd::family::GeoIds::None => (d + 1) * real,
                    crate::pd::family::GeoIds::Narrow(_) => 2,
                    crate::pd::family::GeoIds::Wide(_) => 4,
                };
            // per soil point: the state (14 f64), F (D×D), J, the viscous pressure, K⁻¹
            let per_point = 14 * 8 + (2 * d * d + 2) * real;
            (
                (directed / 2) as usize,
                // the table's (ξ, ω V_B) and the bond loops' 8-real entry of each
                directed * per_bond + f.geo_table.len() as u64 * (d + 9) * real,
                soil as u64 * per_point,
            )
        }
        None => (0, 0, 0),
    };
    // per particle: x0, u, v, acc (D each), 9 scalars of Particles, drho, de, rates and the
    // step's work arrays (about 4 D more), id, kind, material
    let per_particle = (8 * d + 11) * real + 4 + 1 + 2;
    let memory_bytes = n as u64 * per_particle + bond_bytes + point_bytes;
    // a gas particle's neighbours within 2h, h ≈ η Δx: the unit ball's volume × (2η)^D
    let eta = case.sph.eta;
    let ball = [2.0, std::f64::consts::PI, 4.0 / 3.0 * std::f64::consts::PI][D - 1];
    let per_gas = ball * (2.0 * eta * (1.0 + case.neighbour.skin / 2.0)).powi(D as i32);
    let neighbour_bytes = (gas as f64 * per_gas * 4.0) as u64;
    // VTK point fields: 3 ints, 2 vectors, 7 scalars, points; soil adds damage, stress and F
    // (9 each), J, plastic strain, viscous pressure, free
    let frame_real: u64 = if T::NAME == "f32" { 4 } else { 8 };
    let per_point_frame = 3 * 4 + (3 + 2 * 3 + 7) * frame_real;
    let soil_frame = (1 + 9 + 9 + 4) * frame_real;
    let frame_bytes = n as u64 * per_point_frame + soil as u64 * soil_frame;
    Ok(CheckReport {
        particles: (n, gas, soil),
        bonds,
        dt,
        cfl_dt,
        steps: ((case.time.end / dt).round() as u64).max(1),
        frames: frame_count(case.time.end, dt, case.output.interval),
        frame_bytes: if case.output.vtk { frame_bytes } else { 0 },
        memory_bytes,
        neighbour_bytes,
        problem,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_counts_follow_the_run_loop() {
        // 60 µs at 50 ns with frames every 5 µs: the first and 12 more, the last on schedule
        assert_eq!(frame_count(6e-5, 5e-8, 5e-6), 13);
        // an end off the schedule adds the final state
        assert_eq!(frame_count(6.2e-5, 5e-8, 5e-6), 14);
        assert_eq!(frame_count(1e-3, 1e-6, 0.0), 2);
    }
}
