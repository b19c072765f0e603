//! The initial gas density by Shepard-normalised summation (docs/method.md §4.4a):
//!
//! ρ_A = Σ_B m_B W(r_AB, h_AB) / Σ_B (m_B/ρ_B) W(r_AB, h_AB),   B over the gas, A included,
//!
//! with ρ_B the density the case gives and h_AB = ½(h_A + h_B), h = η (m/ρ)^{1/D}. Inside a
//! uniform region it returns the region's density (the two sums differ by the factor ρ); at a
//! free surface it does too (the kernel's missing part cancels in the ratio), so only the
//! particles within a kernel support of a density jump change: the jump is smoothed over the
//! support, as the continuity equation would see it from the second step on.
//!
//! The same summation, over the run's neighbour list at the current positions and h, is the
//! periodic density filter `sph.shepard_steps` ([`shepard_filter_into`]; docs/method.md
//! §4.4b).

use crate::linalg::Vector;
use crate::neighbour::{make_search, NeighbourList, SearchMethod};
use crate::particles::{Kind, Particles};
use crate::real::Real;
use crate::sph::kernel;

/// How a case sets the gas's initial density (`sph.initial_density`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialDensity {
    /// The density each region gives: the paper's scheme.
    #[default]
    Given,
    /// Its Shepard-normalised summation, [`shepard_density`]; each particle keeps the
    /// specific energy its region gave, so its pressure follows the summed density.
    Shepard,
}

/// The Shepard-normalised summation density of every gas particle of `p` (the others keep
/// their ρ), with smoothing lengths h = η (m/ρ)^{1/D} from the given densities.
pub fn shepard_density<T: Real, const D: usize>(
    p: &Particles<T, D>,
    eta: T,
    search: SearchMethod,
) -> Vec<T> {
    let n = p.len();
    let gas: Vec<bool> = p.kind.iter().map(|&k| k == Kind::Gas).collect();
    let inv_d = T::one() / T::count(D);
    let h: Vec<T> = (0..n)
        .map(|i| eta * (p.mass[i] / p.rho[i]).powf(inv_d))
        .collect();
    let x: Vec<Vector<T, D>> = (0..n).map(|i| p.x0[i] + p.u[i]).collect();
    let reach: Vec<T> = h.iter().map(|&h| T::lit(kernel::SUPPORT) * h).collect();
    let mut list = NeighbourList::default();
    make_search::<T, D>(search).build(&x, &reach, &gas, &gas, &mut list);
    let mut rho = vec![T::zero(); n];
    shepard_filter_into(&x, &p.mass, &p.rho, &h, &p.kind, |_| true, &list, &mut rho);
    rho
}

/// The Shepard summation, at set-up ([`shepard_density`]) and as the periodic filter
/// (docs/method.md §4.4b): for every gas particle A with
/// `filter[A]`, `out[A]` = Σ_B m_B W(r_AB, h_AB) / Σ_B (m_B/ρ_B) W(r_AB, h_AB) over A itself
/// and the gas of its row of `list` (pairs within the support at `x`, `h`; entries beyond it
/// add W = 0), h_AB = ½(h_A + h_B); every other particle's `out` is its ρ. A gather over each
/// row in order: the same bits for any number of threads.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shepard_filter_into<T: Real, const D: usize>(
    x: &[Vector<T, D>],
    mass: &[T],
    rho: &[T],
    h: &[T],
    kind: &[Kind],
    filter: impl Fn(usize) -> bool + Sync + Send,
    list: &NeighbourList,
    out: &mut [T],
) {
    let half = T::lit(0.5);
    crate::exec::for_each_mut(out, |a, o| {
        if kind[a] != Kind::Gas || !filter(a) {
            *o = rho[a];
            return;
        }
        let w0 = kernel::w::<T, D>(T::zero(), h[a]);
        let (mut mass_sum, mut volume_sum) = (mass[a] * w0, mass[a] / rho[a] * w0);
        for &b in list.row(a) {
            let b = b as usize;
            if b == a || kind[b] != Kind::Gas {
                continue;
            }
            let w = kernel::w::<T, D>((x[a] - x[b]).norm(), half * (h[a] + h[b]));
            mass_sum += mass[b] * w;
            volume_sum += mass[b] / rho[b] * w;
        }
        *o = mass_sum / volume_sum;
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1D row of equal-mass gas particles: dense (spacing `dl`) for x < 0, sparse (`dr`)
    /// beyond.
    fn tube(dl: f64, dr: f64, n: usize) -> Particles<f64, 1> {
        let mut p = Particles::<f64, 1>::default();
        let (rl, rr) = (1.0, dl / dr);
        for i in 0..n {
            let x = -(i as f64 + 0.5) * dl;
            p.push(
                Kind::Gas,
                0,
                Vector::from([x]),
                dl,
                rl,
                dl,
                Vector::zeros(),
                1.0,
            );
        }
        for i in 0..n {
            let x = (i as f64 + 0.5) * dr;
            p.push(
                Kind::Gas,
                0,
                Vector::from([x]),
                dr,
                rr,
                dr,
                Vector::zeros(),
                1.0,
            );
        }
        p
    }

    #[test]
    fn uniform_rows_and_free_ends_keep_their_density_and_a_jump_is_smoothed_monotonically() {
        let (dl, dr, n) = (0.01, 0.08, 40);
        let p = tube(dl, dr, n);
        let rho = shepard_density(&p, 1.3, SearchMethod::Grid);
        let x = |i: usize| p.x0[i][0];
        for i in 0..p.len() {
            let given = p.rho[i];
            // farther than a support (2 η Δx of the side, with the neighbour's h) from x = 0
            let far = x(i).abs() > 2.0 * 1.3 * dr;
            if far {
                assert!(
                    (rho[i] - given).abs() <= 1e-13 * given,
                    "x = {}: {} against {given}",
                    x(i),
                    rho[i]
                );
            }
            assert!(rho[i] <= 1.0 + 1e-13 && rho[i] >= dl / dr - 1e-13);
        }
        // the two free ends (x = ±(n − ½)Δx) are the first and last rows: untouched
        assert!((rho[n - 1] - 1.0).abs() < 1e-13);
        assert!((rho[2 * n - 1] - dl / dr).abs() < 1e-13);
        // across the jump ρ falls monotonically with x, and the particles next to it moved
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by(|&a, &b| x(a).total_cmp(&x(b)));
        for w in order.windows(2) {
            assert!(
                rho[w[1]] <= rho[w[0]] + 1e-13,
                "not monotone at x = {}",
                x(w[1])
            );
        }
        assert!(rho[0] < 0.99 && rho[n] > 1.01 * dl / dr);
    }

    /// Over a list with a skin (and soil in the rows) the filter is the set-up summation over
    /// the gas pairs inside the support, bit for bit (W = 0 beyond it); particles left out
    /// and non-gas particles keep their ρ.
    #[test]
    fn the_periodic_filter_is_the_initial_summation_and_leaves_the_others() {
        let (dl, dr, n) = (0.01, 0.08, 40);
        let mut p = tube(dl, dr, n);
        let skip = 3;
        p.kind[2 * n - 2] = Kind::Soil;
        let summed = shepard_density(&p, 1.3, SearchMethod::Grid);
        let h: Vec<f64> = (0..p.len())
            .map(|i| 1.3 * (p.mass[i] / p.rho[i]).powf(1.0))
            .collect();
        let reach: Vec<f64> = h.iter().map(|h| 2.5 * h).collect();
        let gas: Vec<bool> = p.kind.iter().map(|&k| k == Kind::Gas).collect();
        let all = vec![true; p.len()];
        let mut list = NeighbourList::default();
        make_search::<f64, 1>(SearchMethod::Grid).build(&p.x0, &reach, &all, &all, &mut list);
        assert!(!list.is_empty());
        let mut out = vec![0.0; p.len()];
        shepard_filter_into(
            &p.x0,
            &p.mass,
            &p.rho,
            &h,
            &p.kind,
            |a| a != skip,
            &list,
            &mut out,
        );
        for i in 0..p.len() {
            if i == skip || !gas[i] {
                assert_eq!(out[i], p.rho[i]);
            } else {
                assert_eq!(out[i], summed[i], "particle {i}");
            }
        }
    }
}
