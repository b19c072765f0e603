//! The paper's TNT cube built in code, without a case file.
//!
//! ```sh
//! cargo run --release --example tnt_cube_3d            # parallel (rayon)
//! cargo run --release --no-default-features --example tnt_cube_3d   # the serial baseline
//! ```
//! Writes `out/example_tnt_cube/series.pvd` for ParaView.
//!
//! It steps a [`DynSimulation`], the simulation of whatever dimension and precision the case
//! names; `pdsph::Simulation::<f64, 3>` is the same solver with its type fixed, and gives
//! direct access to the particle arrays.

use pdsph::case::{Case, MaterialSpec, RegionSpec};
use pdsph::output::OutputDir;
use pdsph::session::DynSimulation;

fn main() -> Result<(), pdsph::Error> {
    // 5e-8 s steps to 60 µs (the paper's Fig. 8 run)
    let mut case = Case::new(3, 5e-8, 6e-5);
    case.materials.push(MaterialSpec::sand("sand")); // reference sand (docs/method.md §9), Drucker–Prager
    case.materials.push(MaterialSpec::tnt("tnt")); // ideal gas, 4.69 MJ/kg
                                                   // a 31³ node lattice of sand (Δx = 1 mm, L = 30 mm) ...
    case.regions
        .push(RegionSpec::boxed("sand", &[-0.015; 3], &[0.015; 3], 0.001));
    // ... with a centred 7³ = 343-particle charge carved out of it (11 or 15 for the others)
    case.regions
        .push(RegionSpec::centred_cube("tnt", &[0.0; 3], 7, 0.001));

    let mut sim = DynSimulation::from_case(&case, "tnt_cube_3d example")?;
    let mut out = OutputDir::create(std::path::Path::new("out/example_tnt_cube"), true)?;
    sim.write_frame_to(&mut out)?;
    let start = std::time::Instant::now();
    while sim.time() < 6e-5 - 2.5e-8 {
        sim.step()?; // velocity–Verlet step of Fig. 3 (stops with a diagnostic if unstable)
        if sim.steps() % 100 == 0 {
            sim.write_frame_to(&mut out)?; // a frame every 5 µs
            let s = sim.summary();
            println!(
                "t = {:5.1} µs  kinetic {:.3e} J  internal {:.3e} J  broken bonds {}",
                sim.time() * 1e6,
                s.kinetic,
                s.internal,
                s.broken_bonds
            );
        }
    }
    out.wait()?; // the last frame is on disk
    out.write_timings(&sim.timings())?;
    println!(
        "{} steps in {:.1} s\n{}",
        sim.steps(),
        start.elapsed().as_secs_f64(),
        sim.timings().table()
    );
    println!(
        "ParaView series: {}",
        out.path().join("series.pvd").display()
    );
    Ok(())
}
