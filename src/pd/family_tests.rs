//! Tests of the PD families: the horizon search against brute force, the bond geometry
//! table against the per-bond geometry, the reverse bond, the damage.

#![allow(clippy::needless_range_loop)]

use crate::bonds::lattice::{Lattice, Rng};
use crate::bonds::{build_families, build_families_with, Families, FamilySearch, Influence};
use crate::linalg::{Matrix, Vector};
use crate::neighbour::cells::stencil;
use crate::neighbour::distance::{distance_test, distance_test_best, sort_distinct, SortScratch};
use crate::neighbour::horizon::{
    dist2, horizon_cells, in_horizon, GRID_CELLS_PER_MEMBER, GRID_REACH,
};
use crate::real::Real;

/// Lattice points with |n| ≤ r, excluding the origin.
fn lattice_count(d: usize, r: f64) -> usize {
    let m = r.floor() as i64;
    let mut c = 0;
    let rng = -m..=m;
    if d == 2 {
        for i in rng.clone() {
            for j in rng.clone() {
                if (i * i + j * j) as f64 <= r * r && (i, j) != (0, 0) {
                    c += 1;
                }
            }
        }
    } else {
        for i in rng.clone() {
            for j in rng.clone() {
                for k in rng.clone() {
                    if (i * i + j * j + k * k) as f64 <= r * r && (i, j, k) != (0, 0, 0) {
                        c += 1;
                    }
                }
            }
        }
    }
    c
}

fn check_symmetry<T: Real, const D: usize>(f: &Families<T, D>) {
    assert_eq!(f.offsets.len(), f.len() + 1);
    for a in 0..f.len() {
        let row = &f.neighbour[f.bonds(a)];
        assert!(row.windows(2).all(|w| w[0] < w[1]), "row {a} sorted");
        for b in f.bonds(a) {
            let r = f.reverse_slot(b);
            let nb = f.neighbour[b] as usize;
            assert_ne!(nb, a);
            assert!(f.bonds(nb).contains(&r));
            assert_eq!(f.neighbour[r] as usize, a);
            assert_eq!(f.reverse_slot(r), b);
            assert_eq!(f.xw(r).0, -f.xw(b).0);
            assert_eq!(f.xw(b).1.to_f64() / f.xw(r).1.to_f64(), 1.0);
        }
    }
}

#[test]
fn lattice_31_cubed_has_3244494_bonds() {
    let lat = Lattice::<f64, 3>::new([31; 3], 1e-3, 3.015);
    let f = lat.families(Influence::Constant);
    assert_eq!(f.len(), 29_791);
    assert_eq!(f.n_bonds(), 3_244_494);
    assert_eq!(lattice_count(3, 3.015), 122);
    let centre = 15 + 31 * (15 + 31 * 15);
    assert_eq!(f.bonds(centre).len(), 122);
    for i in 0..lat.len() {
        if lat.depth(i) >= 3 {
            assert_eq!(f.bonds(i).len(), 122, "interior particle {i}");
        }
    }
    assert!(f.bonds(0).len() < 122);
    check_symmetry(&f);
    assert!(f
        .initial_count
        .iter()
        .zip(f.offsets.windows(2))
        .all(|(&c, w)| c as usize == w[1] - w[0]));
}

#[test]
fn lattice_2d_interior_has_28_bonds_and_is_symmetric() {
    let lat = Lattice::<f64, 2>::new([20, 17], 0.5, 3.015);
    let f = lat.families(Influence::Linear);
    assert_eq!(lattice_count(2, 3.015), 28);
    for i in 0..lat.len() {
        if lat.depth(i) >= 3 {
            assert_eq!(f.bonds(i).len(), 28);
        }
    }
    check_symmetry(&f);
    // ω = 1 − r/δ times V = 0.25 for a bond of length dx
    let i = 5 + 20 * 5;
    let b = f
        .bonds(i)
        .find(|&b| f.neighbour[b] as usize == i + 1)
        .unwrap();
    assert!((f.xw(b).1 - (1.0 - 1.0 / 3.015) * 0.25).abs() < 1e-15);
}

#[test]
fn f32_lattice_and_variable_horizon_are_symmetric() {
    let lat = Lattice::<f32, 3>::new([9, 8, 7], 1e-3, 3.015);
    let f = lat.families(Influence::Inverse);
    check_symmetry(&f);
    for i in 0..lat.len() {
        if lat.depth(i) >= 3 {
            assert_eq!(f.bonds(i).len(), 122);
        }
    }
    // variable horizons: pair horizon ½(δ_A + δ_B)
    let lat = Lattice::<f64, 2>::new([15, 15], 1.0, 2.0);
    let h: Vec<f64> = (0..lat.len()).map(|i| 1.5 + (i % 5) as f64 * 0.4).collect();
    let member: Vec<bool> = (0..lat.len()).map(|i| i % 7 != 3).collect();
    let f = build_families(&lat.x0, &lat.volume, &h, &member, Influence::Constant);
    check_symmetry(&f);
    for a in 0..lat.len() {
        if !member[a] {
            assert!(f.bonds(a).is_empty());
            continue;
        }
        let expect = (0..lat.len())
            .filter(|&b| {
                b != a
                    && member[b]
                    && (lat.x0[b] - lat.x0[a]).norm() <= 0.5 * (h[a] + h[b]) * (1.0 + 1e-9)
            })
            .count();
        assert_eq!(f.bonds(a).len(), expect);
    }
}

/// (ξ, ω V_B) of every bond as the per-bond build computed it before the table existed.
fn reference_geometry<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    h: &[T],
    inf: Influence,
    a: usize,
    b: usize,
) -> (Vector<T, D>, T) {
    let pa: [f64; D] = std::array::from_fn(|k| x0[a][k].to_f64());
    let pb: [f64; D] = std::array::from_fn(|k| x0[b][k].to_f64());
    let r = dist2(&pa, &pb).sqrt();
    let w = inf.eval(r, 0.5 * (h[a].to_f64() + h[b].to_f64()));
    (x0[b] - x0[a], T::lit(w * volume[b].to_f64()))
}

/// Every bond's (ξ, ω V_B) is bitwise the reference; with the table, its ids are in order
/// of first appearance; the intact shape tensors are bitwise the per-bond sums.
fn check_geometry<T: Real, const D: usize>(
    x0: &[Vector<T, D>],
    volume: &[T],
    h: &[T],
    member: &[bool],
    inf: Influence,
    table: bool,
) {
    let f = build_families(x0, volume, h, member, inf);
    assert_eq!(!f.geo.is_empty(), table);
    assert_eq!(f.geo_table.is_empty(), !table);
    assert_eq!(f.xi.is_empty(), table);
    let bits = |x: T| x.to_f64().to_bits();
    let mut next = 0usize;
    let kt = f.intact_shape_tensors(member);
    for a in 0..f.len() {
        let mut k = Matrix::<T, D>::zeros();
        for b in f.bonds(a) {
            let (rx, rw) = reference_geometry(x0, volume, h, inf, a, f.neighbour[b] as usize);
            let (x, w) = f.xw(b);
            assert!((0..D).all(|d| bits(x[d]) == bits(rx[d])), "ξ of bond {b}");
            assert_eq!(bits(w), bits(rw), "ω V of bond {b}");
            if table {
                let g = f.geo.id(b);
                assert!(g <= next, "ids in order of first appearance");
                next = next.max(g + 1);
            }
            k += (rx * rw) * rx.transpose();
        }
        assert!(kt[a]
            .iter()
            .zip(k.iter())
            .all(|(p, q)| bits(*p) == bits(*q)));
    }
    if table {
        assert_eq!(next, f.geo_table.len());
    }
    if volume.windows(2).all(|w| w[0] == w[1]) {
        check_symmetry(&f);
    }
}

#[test]
fn geometry_table_is_bitwise_the_per_bond_geometry() {
    for inf in [Influence::Constant, Influence::Linear, Influence::Inverse] {
        let lat = Lattice::<f64, 3>::new([9, 8, 7], 1e-3, 3.015);
        let m = vec![true; lat.len()];
        check_geometry(&lat.x0, &lat.volume, &lat.horizon, &m, inf, true);
        let lat = Lattice::<f32, 3>::new([8, 9, 10], 1e-3, 3.015);
        let m = vec![true; lat.len()];
        check_geometry(&lat.x0, &lat.volume, &lat.horizon, &m, inf, true);
        let lat = Lattice::<f64, 2>::new([15, 15], 1.0, 2.0);
        let h: Vec<f64> = (0..lat.len()).map(|i| 1.5 + (i % 5) as f64 * 0.4).collect();
        let m: Vec<bool> = (0..lat.len()).map(|i| i % 7 != 3).collect();
        check_geometry(&lat.x0, &lat.volume, &h, &m, inf, true);
    }
}

#[test]
fn sort_distinct_sorts_by_bitmap_and_by_comparison() {
    let mut rng = Rng(3);
    let mut scratch = SortScratch::default();
    for n in [0usize, 1, 5, 300] {
        // 1 000: a span of 64 summary bits and more; 100 000: the comparison sort
        for spread in [1u32, 10, 1_000, 100_000] {
            let mut v: Vec<u32> = (0..n as u32).map(|i| 7 + i * spread).collect();
            for i in (1..v.len()).rev() {
                let j = ((rng.next() + 1.0) * 0.5 * (i + 1) as f64) as usize;
                v.swap(i, j.min(i));
            }
            let mut want = v.clone();
            want.sort_unstable();
            sort_distinct(&mut v, &mut scratch);
            assert_eq!(v, want);
            assert!(scratch
                .words
                .iter()
                .chain(&scratch.summary)
                .all(|&w| w == 0));
        }
    }
}

#[test]
fn irregular_cloud_falls_back_to_per_bond_geometry() {
    // 4,000 jittered points with ~60 bonds each: far more than 65,536 distinct (ξ, ωV)
    // (equal volumes: `check_symmetry` compares ω V of A→B and B→A)
    let lat = Lattice::<f64, 3>::new([20, 20, 10], 1.0, 2.5);
    let mut rng = Rng(7);
    let x0: Vec<Vector<f64, 3>> = lat
        .x0
        .iter()
        .map(|x| x + Vector::<f64, 3>::from_fn(|_, _| 0.3 * rng.next()))
        .collect();
    let m = vec![true; lat.len()];
    check_geometry(&x0, &lat.volume, &lat.horizon, &m, Influence::Linear, false);
}

#[test]
fn stencil_holds_exactly_the_cells_within_reach() {
    fn check<const D: usize>(r: f64, nb: i64) {
        let st = stencil::<D>(r, nb as usize);
        let m = r.ceil() as i64 + 2;
        // closest approach between the unit cell o and the block [0, nb)^D, brute force
        let gap = |o: i64| {
            let (lo, hi) = (o as f64, o as f64 + 1.0);
            let d = (0.0 - hi).max(lo - nb as f64).max(0.0);
            d * d
        };
        let w = nb + 2 * m;
        let total = w.pow(D as u32);
        let mut want = 0;
        for lin in 0..total {
            let mut rem = lin;
            let o: [i64; D] = std::array::from_fn(|_| {
                let v = rem % w - m;
                rem /= w;
                v
            });
            let near = (0..D).map(|k| gap(o[k])).sum::<f64>() <= r * r;
            let found = st
                .iter()
                .any(|(s, e)| (1..D).all(|k| s[k] == o[k]) && o[0] >= -e && o[0] <= nb - 1 + e);
            assert_eq!(near, found, "offset {o:?}, reach {r}, block {nb}");
            want += near as usize;
        }
        let cells: i64 = st.iter().map(|(_, e)| 2 * e + nb).sum();
        assert_eq!(cells as usize, want);
    }
    for r in [0.5, 1.0, 2.0, 2.990003, 3.000003, 4.7] {
        for nb in [1, 2, 3] {
            check::<1>(r, nb);
            check::<2>(r, nb);
            check::<3>(r, nb);
        }
    }
    // the grid search's stencils: 480 cells around a block of 2³, 697 around 3³
    for (nb, cells) in [(2, 480), (3, 697)] {
        let st = stencil::<3>(GRID_REACH * (1.0 + 1e-6), nb as usize);
        assert_eq!(st.iter().map(|(_, e)| 2 * e + nb).sum::<i64>(), cells);
    }
}

/// Brute-force families: every member pair within the pair horizon, sorted rows.
fn brute_rows<const D: usize>(x0: &[Vector<f64, D>], h: &[f64], member: &[bool]) -> Vec<Vec<u32>> {
    let n = x0.len();
    (0..n)
        .map(|a| {
            if !member[a] {
                return Vec::new();
            }
            (0..n as u32)
                .filter(|&b| {
                    let b = b as usize;
                    let pa: [f64; D] = std::array::from_fn(|k| x0[a][k]);
                    let pb: [f64; D] = std::array::from_fn(|k| x0[b][k]);
                    b != a && member[b] && in_horizon(dist2(&pa, &pb), h[a], h[b])
                })
                .collect()
        })
        .collect()
}

/// Grid and R-tree searches give bitwise the same families as brute force.
fn check_searches<const D: usize>(
    x0: &[Vector<f64, D>],
    v: &[f64],
    h: &[f64],
    member: &[bool],
    inf: Influence,
) {
    let want = brute_rows(x0, h, member);
    let fs: Vec<Families<f64, D>> = [FamilySearch::Grid, FamilySearch::RTree, FamilySearch::Auto]
        .iter()
        .map(|&s| build_families_with(x0, v, h, member, inf, s, crate::bonds::BondTable::Lattice))
        .collect();
    for f in &fs {
        for a in 0..x0.len() {
            assert_eq!(&f.neighbour[f.bonds(a)], &want[a][..], "row {a}");
        }
        assert_eq!(f.offsets, fs[0].offsets);
        assert_eq!(f.geo, fs[0].geo);
        for b in 0..f.n_bonds() {
            let (x, w) = f.xw(b);
            let (y, u) = fs[0].xw(b);
            assert!((0..D).all(|k| x[k].to_bits() == y[k].to_bits()));
            assert_eq!(w.to_bits(), u.to_bits());
        }
        check_symmetry(f);
    }
}

#[test]
fn grid_and_rtree_searches_match_brute_force_on_random_clouds() {
    let mut rng = Rng(11);
    // 3D: uniform random points (no lattice), variable horizons, some non-members and
    // a coincident pair
    let n = 1500;
    let mut x0: Vec<Vector<f64, 3>> = (0..n)
        .map(|_| Vector::<f64, 3>::from_fn(|k, _| (1.0 + k as f64) * rng.next()))
        .collect();
    x0[7] = x0[3];
    let h: Vec<f64> = (0..n).map(|_| 0.35 + 0.1 * rng.next()).collect();
    // equal volumes: `check_symmetry` compares ω V of A→B and B→A
    let v = vec![1.3; n];
    let member: Vec<bool> = (0..n).map(|i| i % 11 != 5).collect();
    check_searches(&x0, &v, &h, &member, Influence::Linear);
    let hu = vec![0.4; n];
    check_searches(&x0, &v, &hu, &vec![true; n], Influence::Constant);
    // 2D: a jittered lattice in shuffled order, and a thin strip
    let lat = Lattice::<f64, 2>::new([30, 25], 1.0, 3.015);
    let mut x0: Vec<Vector<f64, 2>> = lat
        .x0
        .iter()
        .map(|x| x + Vector::<f64, 2>::from_fn(|_, _| 0.2 * rng.next()))
        .collect();
    for i in (1..x0.len()).rev() {
        let j = ((rng.next() + 1.0) * 0.5 * (i + 1) as f64) as usize;
        x0.swap(i, j.min(i));
    }
    let m = lat.len();
    let h: Vec<f64> = (0..m).map(|_| 3.015 + rng.next()).collect();
    check_searches(&x0, &lat.volume, &h, &vec![true; m], Influence::Inverse);
    let strip: Vec<Vector<f64, 2>> = (0..400)
        .map(|i| Vector::<f64, 2>::new(0.1 * i as f64, 0.01 * rng.next()))
        .collect();
    check_searches(
        &strip,
        &vec![1.0; 400],
        &vec![0.3; 400],
        &vec![true; 400],
        Influence::Constant,
    );
}

#[test]
fn sparse_cloud_uses_the_rtree_and_matches_the_grid() {
    // two far-apart clusters: the dense grid would have far too many cells
    let mut rng = Rng(5);
    let x0: Vec<Vector<f64, 3>> = (0..400)
        .map(|i| {
            let c = if i % 2 == 0 { 0.0 } else { 1e4 };
            Vector::<f64, 3>::from_fn(|_, _| c + rng.next())
        })
        .collect();
    let member = vec![true; 400];
    let (v, h) = (vec![1.0; 400], vec![0.5; 400]);
    let pts: Vec<[f64; 3]> = x0.iter().map(|x| [x[0], x[1], x[2]]).collect();
    let members: Vec<u32> = (0..400).collect();
    assert!(horizon_cells(&pts, &member, &members, 0.5, GRID_CELLS_PER_MEMBER).is_none());
    check_searches(&x0, &v, &h, &member, Influence::Constant);
}

#[test]
fn reverse_slot_is_the_only_bond_back() {
    // with empty rows (non-members) between the rows, which the row lookup must skip
    let lat = Lattice::<f64, 3>::new([12, 11, 10], 1.0, 3.015);
    let member: Vec<bool> = (0..lat.len()).map(|i| i % 7 != 3).collect();
    let f = build_families_with(
        &lat.x0,
        &lat.volume,
        &lat.horizon,
        &member,
        Influence::Constant,
        FamilySearch::Grid,
        crate::bonds::BondTable::Lattice,
    );
    for a in 0..f.len() {
        assert_eq!(f.bonds(a).is_empty(), !member[a]);
        for b in f.bonds(a) {
            let j = f.neighbour[b] as usize;
            let back: Vec<usize> = f
                .bonds(j)
                .filter(|&r| f.neighbour[r] as usize == a)
                .collect();
            assert_eq!(back, vec![f.reverse_slot(b)], "bond {b} = {a}→{j}");
            assert_eq!(f.reverse_slot(f.reverse_slot(b)), b);
        }
    }
}

#[test]
fn avx2_distance_test_is_bitwise_the_scalar_one() {
    let mut rng = Rng(17);
    for n in [0usize, 1, 7, 8, 33, 700] {
        let c: [Vec<f64>; 3] = std::array::from_fn(|_| (0..n).map(|_| rng.next()).collect());
        let p = [rng.next(), rng.next(), rng.next()];
        let (mut d1, mut h1) = (vec![0.0; n], vec![0u8; n]);
        let (mut d2, mut h2) = (vec![0.0; n], vec![0u8; n]);
        distance_test(&c, &p, 0.5, &mut d1, &mut h1);
        distance_test_best(crate::simd::has_avx2(), &c, &p, 0.5, &mut d2, &mut h2);
        assert_eq!(h1, h2);
        assert!(d1.iter().zip(&d2).all(|(a, b)| a.to_bits() == b.to_bits()));
        for k in 0..n {
            let ck = [c[0][k], c[1][k], c[2][k]];
            assert_eq!(d1[k].to_bits(), dist2(&p, &ck).to_bits());
        }
    }
}

#[test]
fn geometry_table_with_unequal_volumes_and_negative_zeros() {
    // ωV of A→B and B→A differ with unequal volumes, and −0 coordinates give other ξ
    // bit patterns: the table must still be bitwise the per-bond geometry
    for inf in [Influence::Constant, Influence::Linear] {
        let lat = Lattice::<f64, 3>::new([9, 8, 7], 1.0, 3.015);
        let m = vec![true; lat.len()];
        let v: Vec<f64> = (0..lat.len())
            .map(|i| 1.0 + (i % 3) as f64 * 0.25)
            .collect();
        check_geometry(&lat.x0, &v, &lat.horizon, &m, inf, true);
        let mut x0 = lat.x0.clone();
        x0[0] = Vector::<f64, 3>::new(-0.0, -0.0, -0.0);
        x0[1][1] = -0.0;
        check_geometry(&x0, &lat.volume, &lat.horizon, &m, inf, true);
        let lat = Lattice::<f32, 2>::new([15, 14], 0.5, 3.015);
        let m = vec![true; lat.len()];
        let v: Vec<f32> = (0..lat.len())
            .map(|i| if i % 5 == 0 { 0.3 } else { 0.25 })
            .collect();
        check_geometry(&lat.x0, &v, &lat.horizon, &m, inf, true);
    }
}

#[test]
fn damage_and_intact_count() {
    let lat = Lattice::<f64, 2>::new([10, 10], 1.0, 3.015);
    let mut f = lat.families(Influence::Constant);
    let i = 4 + 10 * 4;
    assert_eq!(f.intact_count(i), 28);
    assert_eq!(f.damage(i), 0.0);
    let b0 = f.offsets[i];
    f.break_pair(b0);
    f.break_pair(b0 + 1);
    assert_eq!(f.intact_count(i), 26);
    assert!((f.damage(i) - 2.0 / 28.0).abs() < 1e-15);
    assert_eq!(f.n_broken(), 2);
    let j = f.neighbour[b0] as usize;
    assert_eq!(f.intact_count(j), f.bonds(j).len() - 1);
}

#[test]
fn searches_match_brute_force_in_1d_and_on_graded_lattices_with_ties() {
    let mut rng = Rng(23);
    // 1D: random points with varying horizons, a coincident pair, some non-members
    let n = 600;
    let mut x0: Vec<Vector<f64, 1>> = (0..n)
        .map(|_| Vector::<f64, 1>::new(40.0 * rng.next()))
        .collect();
    x0[9] = x0[4];
    let h: Vec<f64> = (0..n).map(|_| 0.3 + 0.2 * rng.next()).collect();
    let member: Vec<bool> = (0..n).map(|i| i % 13 != 2).collect();
    check_searches(&x0, &vec![0.5; n], &h, &member, Influence::Linear);
    // 1D and 2D integer lattices with integer horizons: many pairs exactly at δ_AB (ties
    // decided by the tolerance, the same way by every search)
    let lat = Lattice::<f64, 1>::new([200], 1.0, 3.0);
    check_searches(
        &lat.x0,
        &lat.volume,
        &lat.horizon,
        &[true; 200],
        Influence::Constant,
    );
    let lat = Lattice::<f64, 2>::new([24, 21], 1.0, 2.0);
    let m = lat.len();
    let h: Vec<f64> = (0..m).map(|i| [2.0, 3.0, 2.0, 4.0][i % 4]).collect();
    check_searches(
        &lat.x0,
        &lat.volume,
        &h,
        &vec![true; m],
        Influence::Constant,
    );
    // graded lattices: the spacing grows by 6 % a cell along each axis, the horizon is
    // 3.015 local spacings (varying horizon, as the graded soil meshes)
    fn graded(n: usize) -> (Vec<f64>, Vec<f64>) {
        let mut x = vec![0.0];
        let mut dx = vec![1.0];
        for i in 1..n {
            let d = 1.06_f64.powi(i as i32);
            x.push(x[i - 1] + d);
            dx.push(d);
        }
        (x, dx)
    }
    let (gx, gd) = graded(30);
    let (gy, ge) = graded(22);
    let mut x0 = Vec::new();
    let mut h = Vec::new();
    for j in 0..gy.len() {
        for i in 0..gx.len() {
            x0.push(Vector::<f64, 2>::new(gx[i], gy[j]));
            h.push(3.015 * gd[i].max(ge[j]));
        }
    }
    let m = x0.len();
    check_searches(&x0, &vec![1.0; m], &h, &vec![true; m], Influence::Inverse);
    let (gz, gf) = graded(9);
    let mut x0 = Vec::new();
    let mut h = Vec::new();
    for k in 0..gz.len() {
        for j in 0..12 {
            for i in 0..gx.len() {
                x0.push(Vector::<f64, 3>::new(gx[i], j as f64, gz[k]));
                h.push(3.015 * gd[i].max(gf[k]));
            }
        }
    }
    let m = x0.len();
    check_searches(&x0, &vec![1.0; m], &h, &vec![true; m], Influence::Constant);
}
