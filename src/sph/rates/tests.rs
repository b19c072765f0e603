//! Tests of the SPH rates: the SIMD levels against the scalar one, thread-count independence.

#![allow(clippy::needless_range_loop)]

use super::*;
use crate::bonds::lattice::Rng;
use crate::exec::with_threads;
use crate::simd::supported_levels as levels;

/// A perturbed lattice of `n`^D particles (spacing 1 mm, positions jittered by ±0.3 Δx),
/// smoothing lengths 1.0–1.6 Δx, random velocities, densities, pressures and sound
/// speeds, every 7th particle soil; the brute-force list of all pairs within 1.15 (h_A +
/// h_B) (so the support test drops a skin of entries).
struct Set<T: Real, const D: usize> {
    x: Vec<Vector<T, D>>,
    v: Vec<Vector<T, D>>,
    mass: Vec<T>,
    rho: Vec<T>,
    p: Vec<T>,
    c: Vec<T>,
    h: Vec<T>,
    e: Vec<T>,
    /// The viscosity α of each particle (as the viscosity switch leaves them): random in
    /// [0.1, 1] for gas, the case's 1 for soil.
    alpha: Vec<T>,
    kind: Vec<Kind>,
    list: NeighbourList,
}

fn set<T: Real, const D: usize>(n: usize, skin: f64) -> Set<T, D> {
    let dx = 1e-3;
    let total = n.pow(D as u32);
    let mut r = Rng(7);
    let mut x = Vec::new();
    for k in 0..total {
        let mut t = k;
        let mut p = Vector::<T, D>::zeros();
        for c in 0..D {
            p[c] = T::lit(((t % n) as f64 + 0.3 * r.next()) * dx);
            t /= n;
        }
        x.push(p);
    }
    let mut rv = |lo: f64, hi: f64| -> Vec<T> {
        (0..total)
            .map(|_| T::lit(lo + (hi - lo) * 0.5 * (r.next() + 1.0)))
            .collect()
    };
    let h = rv(1.0 * dx, 1.6 * dx);
    let rho = rv(1400.0, 1800.0);
    let p = rv(1e8, 3e9);
    let c = rv(1500.0, 5000.0);
    let e = rv(1e5, 5e6);
    let vel = rv(-300.0, 300.0);
    let v = (0..total)
        .map(|i| Vector::<T, D>::from_fn(|c, _| vel[(i + 17 * c) % total]))
        .collect();
    let mass = rho.iter().map(|&r| r * T::lit(dx.powi(D as i32))).collect();
    let kind: Vec<Kind> = (0..total)
        .map(|i| if i % 7 == 3 { Kind::Soil } else { Kind::Gas })
        .collect();
    let alpha = rv(0.1, 1.0)
        .into_iter()
        .zip(&kind)
        .map(|(a, &k)| if k == Kind::Gas { a } else { T::one() })
        .collect();
    let mut offsets = vec![0];
    let mut index = Vec::new();
    for i in 0..total {
        for j in 0..total {
            let reach = T::lit(skin) * (h[i] + h[j]);
            if j != i && (x[i] - x[j]).norm_squared() < reach * reach {
                index.push(j as u32);
            }
        }
        offsets.push(index.len());
    }
    Set {
        x,
        v,
        mass,
        rho,
        p,
        c,
        h,
        e,
        alpha,
        kind,
        list: NeighbourList::new(offsets, index),
    }
}

/// Guarded count, M⁻ᵀ, rates, live entries per row, and the kept (F, B) of every row.
type Out<T, const D: usize> = (
    usize,
    Vec<Matrix<T, D>>,
    Vec<SphRate<T, D>>,
    Vec<u32>,
    Vec<(T, u32)>,
);

/// The fields of a set as the rates read them.
fn view<T: Real, const D: usize>(s: &Set<T, D>) -> SphView<'_, T, D> {
    SphView {
        x: &s.x,
        v: &s.v,
        mass: &s.mass,
        rho: &s.rho,
        p: &s.p,
        c: &s.c,
        h: &s.h,
        kind: &s.kind,
        e: &s.e,
        alpha: &s.alpha,
    }
}

/// The tests' SPH parameters, with the artificial conductivity of signal `cond` (α_u = 1) or
/// without it.
fn params<T: Real>(cond: Option<ConductivitySignal>) -> SphParams<T> {
    SphParams {
        alpha: T::lit(1.0),
        beta: T::lit(2.0),
        epsilon: T::lit(0.01),
        corrected_gradient: true,
        guard: T::lit(0.3),
        eta: T::lit(1.3),
        conductivity: T::lit(if cond.is_some() { 1.0 } else { 0.0 }),
        conductivity_signal: cond.unwrap_or_default(),
        switch: None,
        shepard_steps: 0,
    }
}

fn eval<T: Real, const D: usize>(
    s: &Set<T, D>,
    level: SimdLevel,
    threads: usize,
    paper: bool,
    cond: Option<ConductivitySignal>,
) -> Out<T, D> {
    let view = view(s);
    let params = params::<T>(cond);
    let mut w = SphWork::<T, D>::default();
    let mut local = Vec::new();
    let g = with_threads(Some(threads), || {
        let g = w.prepare_at(level, &view, &s.list, &params);
        let coupling = if paper {
            crate::coupling::Coupling::Paper
        } else {
            crate::coupling::Coupling::Pair
        };
        w.rates_at(level, &s.list, &params, coupling, &mut local);
        g
    });
    let out = (0..s.x.len())
        .map(|i| rate_of(&local, w.range().0, i))
        .collect();
    // the kept (F, B) with B as a particle index (the work stores it local to the range)
    let lo = w.range.0;
    let kept = (0..w.live.len())
        .flat_map(|k| {
            let a = s.list.offsets[lo + k];
            (a..a + w.live[k] as usize).map(|e| (w.fac[e], w.nbr[e] + lo as u32))
        })
        .collect();
    let minv_t = (0..s.x.len()).map(|i| w.correction().get(i)).collect();
    (g, minv_t, out, w.live.clone(), kept)
}

fn bits<T: Real, const D: usize>(o: &Out<T, D>) -> Vec<u64> {
    let mut b = vec![o.0 as u64];
    for m in &o.1 {
        b.extend(m.iter().map(|x| x.to_f64().to_bits()));
    }
    for r in &o.2 {
        b.extend(r.acc.iter().map(|x| x.to_f64().to_bits()));
        b.push(r.drho.to_f64().to_bits());
        b.push(r.de.to_f64().to_bits());
    }
    b.extend(o.3.iter().map(|&k| k as u64));
    b
}

/// Max-norm of a field over the particles.
fn max_abs<T: Real>(it: impl Iterator<Item = T>) -> f64 {
    it.map(|x| x.to_f64().abs()).fold(0.0, f64::max)
}

/// Every SIMD level the CPU has against the scalar level: the same entries kept and
/// guarded particles, and every rate within `tol` × the field's max-norm; each level
/// bitwise the same on 1 and 2 threads and with a wider skin in the list.
fn agree<T: Real, const D: usize>(n: usize, tol: f64) {
    let s = set::<T, D>(n, 1.15);
    // the same particles with a wider skin in the list
    let wide = set::<T, D>(n, 1.4);
    assert!(wide.list.len() > s.list.len());
    let combos = [
        (false, None),
        (true, None),
        (false, Some(ConductivitySignal::Velocity)),
        (false, Some(ConductivitySignal::Pressure)),
    ];
    for (paper, cond) in combos {
        let reference = eval(&s, SimdLevel::Scalar, 1, paper, cond);
        assert!(D == 1 || reference.0 > 0, "some particles are guarded");
        let live: usize = reference.3.iter().map(|&k| k as usize).sum();
        assert!(live < s.list.len(), "the support test drops the skin");
        let scale = [
            max_abs(reference.2.iter().flat_map(|r| r.acc.iter().copied())),
            max_abs(reference.2.iter().map(|r| r.drho)),
            max_abs(reference.2.iter().map(|r| r.de)),
        ];
        assert!(scale.iter().all(|&s| s > 0.0));
        for level in levels() {
            let a = eval(&s, level, 1, paper, cond);
            let b = eval(&s, level, 2, paper, cond);
            assert_eq!(
                bits(&a),
                bits(&b),
                "{} D={D} {level:?}: 1 vs 2 threads",
                T::NAME
            );
            // the skin entries of a list change nothing (a Verlet list is rebuilt at
            // different steps, e.g. after a restart)
            let c = eval(&wide, level, 1, paper, cond);
            assert_eq!(bits(&a), bits(&c), "{} D={D} {level:?}: skin", T::NAME);
            assert_eq!(a.0, reference.0, "guarded count");
            assert_eq!(a.3, reference.3, "entries kept");
            // the kernel factors are bitwise those of the scalar loop
            assert!(
                a.4 == reference.4,
                "{} D={D} {level:?}: kernel factors",
                T::NAME
            );
            let mut worst = [0.0f64; 4];
            for i in 0..s.x.len() {
                let (p, q) = (&a.2[i], &reference.2[i]);
                for c in 0..D {
                    let e = (p.acc[c] - q.acc[c]).to_f64().abs() / scale[0];
                    worst[0] = worst[0].max(e);
                }
                worst[1] = worst[1].max((p.drho - q.drho).to_f64().abs() / scale[1]);
                worst[2] = worst[2].max((p.de - q.de).to_f64().abs() / scale[2]);
                let mn = max_abs(reference.1[i].iter().copied());
                for (x, y) in a.1[i].iter().zip(reference.1[i].iter()) {
                    worst[3] = worst[3].max((*x - *y).to_f64().abs() / mn);
                }
            }
            assert!(
                worst.iter().all(|&w| w <= tol),
                "{} D={D} {level:?}: acc/drho/de/M⁻ᵀ relative differences {worst:?} > {tol:e}",
                T::NAME
            );
            if level == SimdLevel::Scalar {
                assert_eq!(bits(&a), bits(&reference));
            }
        }
    }
}

#[test]
fn simd_and_scalar_sph_rates_agree_on_a_perturbed_set() {
    agree::<f64, 3>(9, 1e-12);
    agree::<f32, 3>(9, 1e-5);
    agree::<f64, 2>(24, 1e-12);
    agree::<f32, 2>(24, 1e-5);
    agree::<f64, 1>(60, 1e-12);
    agree::<f32, 1>(60, 1e-5);
}

/// The artificial conductivity moves internal energy between gas particles without creating
/// any: Σ_A m_A ė_A of its terms is zero to round-off (each pair's flux is antisymmetric),
/// at each signal speed and SIMD level, while the terms themselves are not small; energy
/// flows from the hotter particle to the colder one.
#[test]
fn artificial_conductivity_conserves_energy_and_flows_down_the_gradient() {
    fn check<const D: usize>(n: usize) {
        let s = set::<f64, D>(n, 1.15);
        for level in levels() {
            let off = eval(&s, level, 1, false, None);
            for sig in [ConductivitySignal::Velocity, ConductivitySignal::Pressure] {
                let on = eval(&s, level, 1, false, Some(sig));
                let (mut sum, mut abs) = (0.0, 0.0);
                for i in 0..s.x.len() {
                    let d = s.mass[i] * (on.2[i].de - off.2[i].de);
                    sum += d;
                    abs += d.abs();
                    // the momentum and continuity are untouched
                    assert_eq!(on.2[i].acc, off.2[i].acc);
                    assert_eq!(on.2[i].drho, off.2[i].drho);
                }
                assert!(abs > 0.0);
                assert!(
                    sum.abs() < 1e-12 * abs,
                    "D={D} {level:?} {sig:?}: {sum:e} of {abs:e}"
                );
                // the hottest gas particle loses energy to its neighbours
                let hot = (0..s.x.len())
                    .filter(|&i| s.kind[i] == Kind::Gas && on.3[i] > 0)
                    .max_by(|&a, &b| s.e[a].partial_cmp(&s.e[b]).unwrap())
                    .unwrap();
                assert!(on.2[hot].de < off.2[hot].de, "D={D} {level:?} {sig:?}");
            }
        }
    }
    check::<1>(60);
    check::<2>(24);
    check::<3>(9);
}

/// The conduction's diagonal coefficient D_A (`SphRate::conduction`, the time-step bound's
/// rate) is −∂ė_A/∂e_A: the conduction term is linear in e_A at fixed p (both signals), so
/// raising one particle's e by δ lowers its ė by D_A δ to round-off, at each signal speed and
/// SIMD level; D_A is 0 without the conductivity and for the soil.
#[test]
fn conduction_coefficient_is_minus_the_derivative_of_the_energy_rate() {
    fn check<const D: usize>(n: usize) {
        let s = set::<f64, D>(n, 1.15);
        let gas: Vec<usize> = (0..s.x.len()).filter(|&i| s.kind[i] == Kind::Gas).collect();
        for level in levels() {
            let off = eval(&s, level, 1, false, None);
            assert!(off.2.iter().all(|r| r.conduction == 0.0));
            for sig in [ConductivitySignal::Velocity, ConductivitySignal::Pressure] {
                let on = eval(&s, level, 1, false, Some(sig));
                let mut tested = 0;
                for &a in gas.iter().step_by(3) {
                    let mut t = set::<f64, D>(n, 1.15);
                    let delta = 1e-3 * s.e[a].abs().max(1.0);
                    t.e[a] += delta;
                    let up = eval(&t, level, 1, false, Some(sig));
                    let slope = -(up.2[a].de - on.2[a].de) / delta;
                    let d = on.2[a].conduction;
                    assert!(
                        (slope - d).abs() <= 1e-6 * d,
                        "D={D} {level:?} {sig:?} particle {a}: D_A {d:e}, -de/de_A {slope:e}"
                    );
                    tested += (d > 0.0) as usize;
                }
                assert!(
                    tested > 0,
                    "D={D}: no particle with a conduction coefficient"
                );
                for i in 0..s.x.len() {
                    assert!(on.2[i].conduction >= 0.0);
                    if s.kind[i] != Kind::Gas {
                        assert_eq!(on.2[i].conduction, 0.0);
                    }
                }
            }
        }
    }
    check::<1>(60);
    check::<2>(24);
    check::<3>(9);
}

/// Each pair's kernel factor computed once, by the row of its smaller index, and written into
/// both entries (through the list's mirror) gives bitwise the rates, M⁻ᵀ and kept entries of
/// every row computing its own factors, at every SIMD level and on 1 and 2 threads; the
/// mirror is consistent (the entry (B, A) in row B, its own mirror the entry (A, B)).
#[test]
fn pair_once_kernel_factors_are_bitwise_the_per_row_ones() {
    fn check<T: Real, const D: usize>(n: usize) {
        let plain = set::<T, D>(n, 1.15);
        assert!(plain.list.mirror().is_none());
        let mut mirrored = set::<T, D>(n, 1.15);
        mirrored.list.fill_mirror();
        // a symmetric list: every entry has its mirror
        let listed = crate::neighbour::assert_mirror_consistent(&mirrored.list);
        assert_eq!(listed, mirrored.list.len());
        for level in levels() {
            for threads in [1, 2] {
                for cond in [None, Some(ConductivitySignal::Velocity)] {
                    let a = eval(&plain, level, threads, false, cond);
                    let b = eval(&mirrored, level, threads, false, cond);
                    assert_eq!(bits(&a), bits(&b), "{} D={D} {level:?}", T::NAME);
                    assert!(a.4 == b.4, "kernel factors");
                }
            }
        }
        // a row listing its neighbour twice has no mirror for that pair
        let mut twice = set::<T, D>(n, 1.15);
        let j = twice.list.index[0];
        twice.list.index.insert(1, j);
        for o in &mut twice.list.offsets[1..] {
            *o += 1;
        }
        twice.list.fill_mirror();
        let m = twice.list.mirror().expect("filled");
        assert_eq!(m[0], crate::neighbour::NO_MIRROR);
        assert_eq!(m[1], crate::neighbour::NO_MIRROR);
    }
    check::<f64, 3>(7);
    check::<f32, 3>(7);
    check::<f64, 2>(16);
    check::<f64, 1>(40);
}

/// The set with `pad` particles before it and `pad` after it that have no neighbour (far
/// away, empty rows): the active range is then pad..pad + n.
fn padded<T: Real, const D: usize>(s: &Set<T, D>, pad: usize) -> Set<T, D> {
    let far = |k: usize| Vector::<T, D>::from_element(T::lit(1.0 + k as f64));
    let ext = |v: &[T]| -> Vec<T> {
        let mut o = vec![v[0]; pad];
        o.extend_from_slice(v);
        o.extend(std::iter::repeat_n(v[0], pad));
        o
    };
    let mut x: Vec<Vector<T, D>> = (0..pad).map(far).collect();
    x.extend_from_slice(&s.x);
    x.extend((pad..2 * pad).map(far));
    let mut v = vec![Vector::<T, D>::zeros(); pad];
    v.extend_from_slice(&s.v);
    v.extend(std::iter::repeat_n(Vector::<T, D>::zeros(), pad));
    let mut kind = vec![Kind::Gas; pad];
    kind.extend_from_slice(&s.kind);
    kind.extend(std::iter::repeat_n(Kind::Gas, pad));
    let mut offsets = vec![0; pad];
    offsets.extend(s.list.offsets.iter().copied());
    let end = *offsets.last().unwrap();
    offsets.extend(std::iter::repeat_n(end, pad));
    let index = s.list.index.iter().map(|&j| j + pad as u32).collect();
    Set {
        x,
        v,
        mass: ext(&s.mass),
        rho: ext(&s.rho),
        p: ext(&s.p),
        c: ext(&s.c),
        h: ext(&s.h),
        e: ext(&s.e),
        alpha: ext(&s.alpha),
        kind,
        list: NeighbourList::new(offsets, index),
    }
}

/// The work arrays cover only the particles the list touches: padding the set with
/// particles that have no neighbour leaves every rate, M⁻ᵀ and kept entry of the set
/// bitwise as they were and the work's gathered records as many as before, the padding
/// gets zero rates and the identity M⁻ᵀ; a later list that touches nothing leaves M⁻ᵀ the
/// identity everywhere.
#[test]
fn work_covers_the_active_range_only() {
    fn check<T: Real, const D: usize>(n: usize) {
        let s = set::<T, D>(n, 1.15);
        let pad = 5;
        let p = padded(&s, pad);
        let total = s.x.len();
        for cond in [None, Some(ConductivitySignal::Velocity)] {
            for level in levels() {
                let a = eval(&s, level, 2, false, cond);
                let b = eval(&p, level, 2, false, cond);
                assert_eq!(a.0, b.0, "guarded");
                assert_eq!(a.3, b.3, "live entries per row");
                let shifted: Vec<(T, u32)> =
                    a.4.iter().map(|&(f, j)| (f, j + pad as u32)).collect();
                assert_eq!(shifted, b.4, "kept entries");
                for i in 0..total {
                    assert_eq!(a.1[i], b.1[pad + i], "M⁻ᵀ of {i}");
                    let (ra, rb) = (&a.2[i], &b.2[pad + i]);
                    assert!(ra.acc == rb.acc && ra.drho == rb.drho && ra.de == rb.de);
                    assert_eq!(ra.conduction, rb.conduction);
                }
                for i in (0..pad).chain(pad + total..total + 2 * pad) {
                    assert_eq!(b.1[i], Matrix::<T, D>::identity());
                    assert_eq!(b.2[i].acc, Vector::<T, D>::zeros());
                    assert_eq!(b.2[i].drho, T::zero());
                }
            }
        }
        // the records: as many as the set's particles, not the padded count
        let params = params::<T>(None);
        let mut w = SphWork::<T, D>::default();
        w.prepare(&view(&p), &p.list, &params);
        assert_eq!(w.range, (pad, pad + total));
        assert_eq!(w.part.len(), total);
        assert_eq!(w.minv_t.len(), total);
        assert!(w.minv_t.iter().any(|m| *m != Matrix::<T, D>::identity()));
        // outside the range M⁻ᵀ reads as the identity and a write is dropped
        let mut c = w.correction();
        c.set(0, Matrix::<T, D>::zeros());
        assert_eq!(c.get(0), Matrix::<T, D>::identity());
        c.set(pad, Matrix::<T, D>::zeros());
        assert_eq!(c.get(pad), Matrix::<T, D>::zeros());
        // a list without entries: nothing active, M⁻ᵀ the identity everywhere again
        let empty = NeighbourList::new(vec![0; p.x.len() + 1], Vec::new());
        w.prepare(&view(&p), &empty, &params);
        assert_eq!(w.range, (0, 0));
        assert!((0..p.x.len()).all(|i| w.correction().get(i) == Matrix::<T, D>::identity()));
        let mut out = vec![SphRate::default(); p.x.len()];
        w.rates(&empty, &params, crate::coupling::Coupling::Pair, &mut out);
        assert!(out.is_empty(), "the output covers the active range");
    }
    check::<f64, 2>(7);
    check::<f64, 3>(4);
    check::<f32, 3>(4);
}
