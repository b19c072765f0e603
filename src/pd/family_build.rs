//! The build of the PD families (the paper's §2.1 and "Linklist"; docs/method.md §2.3): the
//! horizon search ([`crate::neighbour::horizon`]), the bond geometry
//! ([`super::bond_geometry`]), and the initial family sizes.

use super::bond_geometry::{geo_table, BondGeometry, BondTable};
use super::family::Families;
use crate::bonds::Influence;
use crate::exec::for_each_mut;
use crate::linalg::Vector;
use crate::neighbour::{horizon_rows, split_rows, FamilySearch, NeighbourList};
use crate::real::Real;

/// Builds the PD families (the paper's §2.1 and "Linklist"; docs/method.md §2.3) with [`FamilySearch::Auto`].
///
/// A bond A–B exists when both are members, A ≠ B, X_A ≠ X_B and
/// |X_B − X_A| ≤ ½(δ_A + δ_B)(1 + [`HORIZON_TOLERANCE`](crate::neighbour::HORIZON_TOLERANCE)); its weight is ω(|ξ|, δ_AB) V_B.
/// Non-members get empty families; coincident particles are not bonded (a zero-length bond
/// has no direction). See [`build_families_with`].
pub fn build_families<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    horizon: &[T],
    member: &[bool],
    influence: Influence,
) -> Families<T, D> {
    build_families_with(
        x0,
        volume,
        horizon,
        member,
        influence,
        FamilySearch::Auto,
        BondTable::Lattice,
    )
}

/// Builds the PD families as [`build_families`] defines them, finding the candidates with
/// `search`.
///
/// The horizon search ([`horizon_rows`]: the cell grid or the R-tree) gives each member its
/// row sorted by neighbour index, as one CSR list, the bond geometry goes straight into the table of distinct (ξ, ω V_B) (parallel per block
/// of particles, merged in block order; see [`Families::geo_table`]). No reverse-bond index
/// is stored ([`Families::reverse_slot`] finds a reverse bond by binary search).
/// The result does not depend on the search, the binning or the thread count.
/// `RUST_LOG=debug` prints the time of each phase.
pub fn build_families_with<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    horizon: &[T],
    member: &[bool],
    influence: Influence,
    search: FamilySearch,
    table: BondTable,
) -> Families<T, D> {
    let n = x0.len();
    assert_eq!(volume.len(), n, "volume: one entry per particle");
    assert_eq!(horizon.len(), n, "horizon: one entry per particle");
    assert_eq!(member.len(), n, "member: one entry per particle");
    assert!(n < u32::MAX as usize, "too many particles for u32 indices");
    let t0 = std::time::Instant::now();

    let pts: Vec<[f64; D]> = x0
        .iter()
        .map(|x| std::array::from_fn(|k| x[k].to_f64()))
        .collect();
    let h: Vec<f64> = horizon.iter().map(|d| d.to_f64()).collect();

    // Passes 1 and 2: the rows (the horizon search, then a parallel copy out of its lists).
    let (rows, used) = horizon_rows(&pts, &h, member, search);
    let NeighbourList {
        offsets,
        index: neighbour,
        ..
    } = rows;
    let nb = offsets[n];
    let t_rows = t0.elapsed();

    // Pass 3: the bond geometry, straight into the table of distinct (ξ, ω V_B) when it fits
    // (the per-bond ξ and ω V_B are then never stored), else into per-bond arrays.
    let geom = BondGeometry {
        x0,
        volume,
        pts: &pts,
        h: &h,
        influence,
    };
    let (geo_table, geo, xi, weight) = match geo_table(&geom, &offsets, &neighbour, table) {
        Some((table, geo)) => (table, geo, Vec::new(), Vec::new()),
        None => {
            let mut xi = vec![Vector::<T, D>::zeros(); nb];
            let mut weight = vec![T::zero(); nb];
            let mut rows: Vec<(&mut [Vector<T, D>], &mut [T])> = split_rows(&mut xi, &offsets)
                .into_iter()
                .zip(split_rows(&mut weight, &offsets))
                .collect();
            let (offsets, neighbour) = (&offsets, &neighbour);
            for_each_mut(&mut rows, |a, (xir, wr)| {
                for (k, &b) in neighbour[offsets[a]..offsets[a + 1]].iter().enumerate() {
                    (xir[k], wr[k]) = geom.bond(a, b as usize);
                }
            });
            (Vec::new(), super::family::GeoIds::None, xi, weight)
        }
    };
    let t_geo = t0.elapsed();

    let initial_count = offsets.windows(2).map(|w| (w[1] - w[0]) as u32).collect();
    // the search's per-block lists and the table's block tables are freed: give their pages
    // back, or they stay resident for the whole run
    crate::sim::release_free_memory();
    log::debug!(
        "family build: {} bonds, search ({}) and rows {:.1} ms, geometry {:.1} ms ({} distinct (ξ, ωV))",
        nb,
        used,
        1e3 * t_rows.as_secs_f64(),
        1e3 * (t_geo - t_rows).as_secs_f64(),
        geo_table.len(),
    );
    Families {
        offsets,
        neighbour,
        xi,
        weight,
        broken: vec![false; nb],
        initial_count,
        geo_table,
        geo,
    }
}
