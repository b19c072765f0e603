//! The memory a case's run will take, estimated from the case alone before any particle is
//! generated, and the refusal of a case that would not fit in the memory the machine has
//! available (Linux `MemAvailable`). The estimate follows what the run allocates per
//! particle: the particle fields and the step's work arrays, and for a soil particle its PD
//! family (one record per directed bond, ≈ the lattice points within the horizon: the volume
//! of the ball of radius m = δ/Δx in units of Δx^D) and its point state (docs/method.md §2).

use super::{Case, Precision};
use crate::error::{Error, Result};

/// Bytes per particle of a material, in a case of dimension `d` and precision `precision`:
/// (8D + 11) reals and 7 bytes of identity for every particle; a soil particle adds its
/// directed bonds, 5 bytes and 3 reals each (the neighbour and the broken flag; the bond's
/// geometry and the packed kinematic record), ≈ the volume of the ball of radius `m` = δ/Δx of them, and its
/// point state (14 f64 and 2D² + 2 reals); a gas particle adds its share of the SPH
/// neighbour list (≈ 130 entries of 4 bytes). For the uniform TNT cube (29,448 soil and 343
/// gas particles, f64) this gives 114.8 MB against a measured peak RSS of 92.4 MB (frames
/// off; the frames' copy and encoding add to it).
pub fn bytes_per_particle(d: usize, precision: Precision, soil: Option<f64>) -> f64 {
    let real = match precision {
        Precision::F32 => 4.0,
        Precision::F64 => 8.0,
    };
    let d_f = d as f64;
    let base = (8.0 * d_f + 11.0) * real + 7.0;
    match soil {
        Some(m) => {
            let ball = [2.0, std::f64::consts::PI, 4.0 / 3.0 * std::f64::consts::PI][d - 1];
            let bonds = ball * m.powi(d as i32);
            let per_bond = 5.0 + 3.0 * real;
            base + bonds * per_bond + 14.0 * 8.0 + (2.0 * d_f * d_f + 2.0) * real
        }
        None => base + 130.0 * 4.0,
    }
}

/// The memory available to a new process (bytes): `MemAvailable` of `/proc/meminfo`, `None`
/// where it cannot be read (then nothing is refused).
pub fn available_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Refuses a case whose estimated memory exceeds `available` bytes, naming the spacing of the
/// region that takes the most. `estimates[r]` is region `r`'s estimated particle count (0 for
/// regions that add none or whose count is not known before generation, such as meshes).
pub fn check(case: &Case, file: &str, estimates: &[f64], available: Option<f64>) -> Result<()> {
    let Some(available) = available else {
        return Ok(());
    };
    let d = case.dimension;
    let per_region: Vec<f64> = case
        .regions
        .iter()
        .zip(estimates)
        .map(|(reg, &n)| {
            let mat = case.materials.iter().find(|m| m.name == reg.material);
            let soil = mat
                .filter(|m| !m.model.is_gas())
                .map(|m| m.horizon_factor.unwrap_or(3.015));
            n * bytes_per_particle(d, case.precision, soil)
        })
        .collect();
    let total: f64 = per_region.iter().sum();
    if total <= available {
        return Ok(());
    }
    let (r, _) = per_region
        .iter()
        .enumerate()
        .fold(
            (0, f64::NEG_INFINITY),
            |a, (r, &b)| if b > a.1 { (r, b) } else { a },
        );
    let particles: f64 = estimates.iter().sum();
    let spacing = case.regions[r]
        .spacing
        .map_or("(graded)".to_string(), |s| format!("{s:e}"));
    Err(Error::invalid(
        file,
        format!("region[{r}].spacing"),
        spacing,
        format!(
            "makes the case take about {:.1} GB ({particles:.3e} particles, {:.1} kB each on average), more than the {:.1} GB of memory available on this machine: use a coarser spacing or a smaller region",
            total / 1e9,
            total / particles.max(1.0) / 1e3,
            available / 1e9
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_per_particle_by_hand() {
        // 3D f64 soil, m = 3.015: 35 reals + 7 B = 287 B; (4π/3) 3.015³ = 114.80 bonds of
        // 29 B (5 B + 3 reals) = 3329.3 B; point 112 + 20·8 = 272 B
        let soil = bytes_per_particle(3, Precision::F64, Some(3.015));
        let bonds = 4.0 / 3.0 * std::f64::consts::PI * 3.015f64.powi(3);
        assert!((soil - (287.0 + 29.0 * bonds + 272.0)).abs() < 1e-9);
        assert!((3850.0..3950.0).contains(&soil), "{soil}");
        // 2D f32 gas: 27 reals of 4 B + 7 B + 520 B
        assert_eq!(
            bytes_per_particle(2, Precision::F32, None),
            108.0 + 7.0 + 520.0
        );
    }
}
