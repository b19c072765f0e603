//! The 2D plane-strain prototype built in code: a sand section with a charge buried 15 mm
//! below the free top surface.
//!
//! ```sh
//! cargo run --release --example buried_charge_2d
//! ```
//! Writes `out/example_buried_charge/series.pvd`.

use pdsph::case::{Case, MaterialSpec, RegionSpec};
use pdsph::output::OutputDir;
use pdsph::session::{Column, DynSimulation};

fn main() -> Result<(), pdsph::Error> {
    let mut case = Case::new(2, 5e-8, 1e-4);
    case.materials.push(MaterialSpec::sand("sand"));
    case.materials.push(MaterialSpec::tnt("tnt"));
    // 100 mm wide, 60 mm deep, top surface at y = 0
    case.regions.push(RegionSpec::boxed(
        "sand",
        &[-0.05, -0.06],
        &[0.05, 0.0],
        0.001,
    ));
    // a 7 × 7 charge centred 15 mm deep
    case.regions
        .push(RegionSpec::centred_cube("tnt", &[0.0, -0.015], 7, 0.001));

    let mut sim = DynSimulation::from_case(&case, "buried_charge_2d example")?;
    let mut out = OutputDir::create(std::path::Path::new("out/example_buried_charge"), true)?;
    sim.write_frame_to(&mut out)?;
    while sim.time() < 1e-4 - 2.5e-8 {
        sim.step()?;
        if sim.steps() % 200 == 0 {
            sim.write_frame_to(&mut out)?; // every 10 µs
        }
    }
    out.wait()?; // the last frame is on disk
    let s = sim.summary();
    // the mound above the charge: the highest soil particle (the final CSV's columns)
    let cols = sim.columns();
    let col = |name: &str| cols.iter().find(|c| c.0 == name).map(|c| &c.1);
    let (Some(Column::Int(kind)), Some(Column::Real(y))) = (col("kind"), col("y")) else {
        unreachable!("the final CSV has kind and y columns")
    };
    let soil = pdsph::Kind::Soil.code() as i64;
    let top = kind
        .iter()
        .zip(y)
        .filter(|(&k, _)| k == soil)
        .map(|(_, &y)| y)
        .fold(f64::NEG_INFINITY, f64::max);
    println!(
        "t = {:.0} µs: soil surface raised to {:.1} mm, {} bonds broken, kinetic energy {:.3e} J/m",
        sim.time() * 1e6,
        top * 1e3,
        s.broken_bonds,
        s.kinetic
    );
    println!(
        "ParaView series: {}",
        out.path().join("series.pvd").display()
    );
    Ok(())
}
