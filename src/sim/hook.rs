//! The points inside a step where the ghosts of a distributed run and the mirror images of
//! symmetry planes are refreshed ([`StepHook`]), and the hooks' composition.

use crate::linalg::Vector;
use crate::particles::Particles;
use crate::pd::solver::PdPoint;
use crate::real::Real;
use crate::sph::rates::Correction;

/// Points inside a step where a distributed run with thin ghost layers replaces the ghosts'
/// values by their owners' ([`crate::dist`]); the single-process step uses [`NoHook`].
pub trait StepHook<T: Real, const D: usize> {
    /// After the drift: u, v, the predicted v*, ρ*, e* and ρ, e.
    fn after_drift(
        &mut self,
        p: &mut Particles<T, D>,
        v_pred: &mut [Vector<T, D>],
        rho_pred: &mut [T],
        e_pred: &mut [T],
    );
    /// After the PD kinematics: P K⁻¹ and F, and the SPH view of the soil (ρ, h, p, c).
    fn after_kinematics(&mut self, p: &mut Particles<T, D>, point: &mut [PdPoint<T, D>]);
    /// After the SPH correction matrices: M⁻ᵀ.
    fn after_prepare(&mut self, minv_t: &mut Correction<'_, T, D>);
    /// After the accelerations at the new level (symmetry planes hold the normal components
    /// of their particles at zero); nothing by default.
    fn after_rates(&mut self, _acc: &mut [Vector<T, D>]) {}
    /// Around the periodic Shepard filter: the density (mirror images take their sources');
    /// nothing by default.
    fn refresh_density(&mut self, _rho: &mut [T]) {}
}

/// The hook of a single-process step: nothing to replace.
pub struct NoHook;

impl<T: Real, const D: usize> StepHook<T, D> for NoHook {
    fn after_drift(
        &mut self,
        _: &mut Particles<T, D>,
        _: &mut [Vector<T, D>],
        _: &mut [T],
        _: &mut [T],
    ) {
    }
    fn after_kinematics(&mut self, _: &mut Particles<T, D>, _: &mut [PdPoint<T, D>]) {}
    fn after_prepare(&mut self, _: &mut Correction<'_, T, D>) {}
}

/// Two hooks in turn at each point: `.0` (a distributed run's ghost exchange), then `.1`
/// (the mirror images' refresh, from sources the exchange has just refreshed).
pub struct Then<'a, T: Real, const D: usize>(
    pub &'a mut dyn StepHook<T, D>,
    pub &'a mut dyn StepHook<T, D>,
);

impl<T: Real, const D: usize> StepHook<T, D> for Then<'_, T, D> {
    fn after_drift(
        &mut self,
        p: &mut Particles<T, D>,
        v_pred: &mut [Vector<T, D>],
        rho_pred: &mut [T],
        e_pred: &mut [T],
    ) {
        self.0.after_drift(p, v_pred, rho_pred, e_pred);
        self.1.after_drift(p, v_pred, rho_pred, e_pred);
    }
    fn after_kinematics(&mut self, p: &mut Particles<T, D>, point: &mut [PdPoint<T, D>]) {
        self.0.after_kinematics(p, point);
        self.1.after_kinematics(p, point);
    }
    fn after_prepare(&mut self, minv_t: &mut Correction<'_, T, D>) {
        self.0.after_prepare(minv_t);
        self.1.after_prepare(minv_t);
    }
    fn after_rates(&mut self, acc: &mut [Vector<T, D>]) {
        self.0.after_rates(acc);
        self.1.after_rates(acc);
    }
    fn refresh_density(&mut self, rho: &mut [T]) {
        self.0.refresh_density(rho);
        self.1.refresh_density(rho);
    }
}
