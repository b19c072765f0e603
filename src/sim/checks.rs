//! The checks after a step (docs/method.md §6.3): NaN, infinite or unphysical fields, and
//! the CFL limit of the SPH and PD particles (with the artificial conductivity's bound), which
//! either lowers dt (`adapt_dt`) or stops the run with a diagnostic.

use super::Simulation;
use crate::error::{Error, Result};
use crate::exec;
use crate::particles::Kind;
use crate::real::Real;
use crate::sph::rates::rate_of;
use crate::sph::SphRate;

impl<T: Real, const D: usize> Simulation<T, D> {
    /// Detects NaN/infinite or unphysical fields and CFL violations after a step.
    pub(super) fn check_state(&mut self) -> Result<()> {
        self.check_fields(self.step, self.time)?;
        let (limit, i) = self.cfl_limit();
        self.apply_cfl(limit, i)
    }

    /// With `adapt_dt`, lowers dt to the CFL limit `limit`; otherwise an error when dt
    /// exceeds it (`i` is the particle that sets it).
    pub(crate) fn apply_cfl(&mut self, limit: f64, i: usize) -> Result<()> {
        if self.settings.adapt_dt {
            // the case's dt is the largest step; the CFL limit may lower it
            self.dt = T::lit(limit.min(self.settings.dt.to_f64()));
        } else if self.dt.to_f64() > limit {
            return Err(Error::Unstable(self.cfl_message(limit, i)));
        }
        Ok(())
    }

    /// The SPH rates of particle `i` from the last rates pass (zero outside the SPH work's
    /// active range, and before the first pass).
    fn sph_rate(&self, i: usize) -> SphRate<T, D> {
        rate_of(&self.rate, self.sph_work.range().0, i)
    }

    /// Which bound sets the CFL limit `limit` at particle `i`: C h/(c + |v|), or the
    /// artificial conductivity's 2C/D_A (docs/method.md §6.3).
    fn cfl_bound(&self, limit: f64, i: usize) -> String {
        let p = &self.particles;
        let conduction = self.sph_rate(i).conduction.to_f64();
        if 0.5 * conduction * p.h[i].to_f64() > p.c[i].to_f64() + p.v[i].norm().to_f64() {
            format!(
                "the artificial conductivity's 2C/D_A = {limit:.3e} s (D_A = {conduction:.3e} /s)"
            )
        } else {
            format!("C h/(c + |v|) = {limit:.3e} s")
        }
    }

    /// The message of a CFL violation at particle `i` with limit `limit`.
    pub(crate) fn cfl_message(&self, limit: f64, i: usize) -> String {
        let p = &self.particles;
        let bound = self.cfl_bound(limit, i);
        format!(
            "CFL violated at step {} (t = {:.6e} s): dt = {:.3e} s exceeds {bound} at particle {} ({:?}) at {:?} (h = {:.3e}, c = {:.3e}, |v| = {:.3e}); reduce time.dt or set time.adapt_dt = true",
            self.step,
            self.time,
            self.dt.to_f64(),
            p.id[i],
            p.kind[i],
            crate::linalg::pad3(&p.x(i)),
            p.h[i].to_f64(),
            p.c[i].to_f64(),
            p.v[i].norm().to_f64()
        )
    }

    /// Detects NaN or infinite motion and non-positive density or negative internal energy
    /// of the gas; names the lowest-index offending particle, its field and the number of
    /// bad particles. `step` is the step the state belongs to.
    pub(super) fn check_fields(&self, step: u64, time: f64) -> Result<()> {
        self.check_fields_of(step, time, None)
    }

    /// [`Simulation::check_fields`] over the particles with `of[i]` (all with `None`).
    pub(crate) fn check_fields_of(&self, step: u64, time: f64, of: Option<&[bool]>) -> Result<()> {
        let p = &self.particles;
        let n = self.n_real();
        let is_bad = |i: usize| {
            of.is_none_or(|o| o[i])
                && !(p.u[i].iter().all(|x| x.finite())
                    && p.v[i].iter().all(|x| x.finite())
                    && (p.kind[i] != Kind::Gas
                        || (p.rho[i] > T::zero() && p.e[i] >= T::zero() && p.e[i].finite())))
        };
        // the largest (n − i) over bad particles gives the lowest bad index
        let worst = exec::max_ordered(n, |i| if is_bad(i) { (n - i) as f64 } else { -1.0 });
        if worst < 0.0 {
            return Ok(());
        }
        let i = n - worst as usize;
        let count = exec::sum_ordered(n, 0usize, |i| is_bad(i) as usize);
        let field = if !p.v[i].iter().all(|x| x.finite()) {
            "velocity is not finite"
        } else if !p.u[i].iter().all(|x| x.finite()) {
            "displacement is not finite"
        } else if !(p.rho[i] > T::zero()) {
            "density is not positive"
        } else {
            "internal energy is negative or not finite"
        };
        Err(Error::Unstable(format!(
            "unstable at step {step} (t = {time:.6e} s): particle {} ({:?}) at {:?}: {field} (ρ = {}, e = {}, v = {:?}); {count} particle(s) affected",
            p.id[i],
            p.kind[i],
            crate::linalg::pad3(&p.x(i)),
            p.rho[i],
            p.e[i],
            crate::linalg::pad3(&p.v[i]),
        )))
    }

    /// The CFL limit over the particles and the particle that sets it: C min h/(c + |v|),
    /// and with the artificial conductivity also 2C min 1/D_A (docs/method.md §4.7a).
    pub fn cfl_limit(&self) -> (f64, usize) {
        let (worst, i) = self.cfl_rate_of(None);
        if worst <= 0.0 {
            (f64::INFINITY, i)
        } else {
            (self.settings.cfl / worst, i)
        }
    }

    /// The largest max((c + |v|)/h, D_A/2) over the particles with `of[i]` (all with `None`)
    /// and the first particle reaching it; D_A is the conductivity's diagonal coefficient of
    /// the last rates (`SphRate::conduction`, 0 without the conductivity).
    pub(crate) fn cfl_rate_of(&self, of: Option<&[bool]>) -> (f64, usize) {
        let p = &self.particles;
        let rate = |i: usize| -> f64 {
            if of.is_some_and(|o| !o[i]) {
                return -1.0;
            }
            let s = p.c[i].to_f64() + p.v[i].norm().to_f64();
            let h = if p.kind[i] == Kind::Gas {
                p.h[i]
            } else {
                p.spacing[i]
            };
            // the artificial conductivity's D_A/2: dt ≤ 2C/D_A (docs/method.md §4.7a)
            let conduction = 0.5 * self.sph_rate(i).conduction.to_f64();
            (s / h.to_f64()).max(conduction)
        };
        let n = self.n_real();
        let worst = exec::max_ordered(n, rate);
        let i = (0..n).find(|&i| rate(i) == worst).unwrap_or(0);
        (worst, i)
    }

    /// Checks dt against the CFL limit of the initial state (a bad case is refused before
    /// it runs); returns the message naming the limit.
    pub fn check_initial_cfl(&mut self) -> std::result::Result<(), String> {
        let (limit, i) = self.cfl_limit();
        if self.dt.to_f64() > limit {
            if self.settings.adapt_dt {
                self.dt = T::lit(limit);
                return Ok(());
            }
            return Err(format!(
                "exceeds the CFL limit of the initial state, {} (particle {}: h = {:.3e} m, c = {:.3e} m/s); reduce it or set time.adapt_dt = true",
                self.cfl_bound(limit, i),
                self.particles.id[i],
                self.particles.h[i].to_f64(),
                self.particles.c[i].to_f64()
            ));
        }
        Ok(())
    }
}
