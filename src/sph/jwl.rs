//! The Jones–Wilkins–Lee equation of state of detonation products (docs/method.md, "JWL
//! detonation products and the programmed burn"; Lee, Hornig & Kury 1968; Menikoff 2016,
//! LA-UR-15-29536):
//!
//! p(ρ, e) = A (1 − ω/(R₁V)) e^{−R₁V} + B (1 − ω/(R₂V)) e^{−R₂V} + ω ρ e,  V = ρ₀/ρ,
//!
//! with e the specific internal energy (J/kg, the convention of every gas in pdsph; the
//! volumetric form's E = ρ₀ e). Its sound speed is c² = (∂p/∂ρ)_e + (p/ρ²)(∂p/∂e)_ρ with
//! analytic derivatives, and the isentrope through the Chapman–Jouguet point is
//! p_s(V) = A e^{−R₁V} + B e^{−R₂V} + C V^{−(1+ω)}.

use crate::real::Real;

/// JWL parameters of one explosive (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jwl<T> {
    /// A (Pa).
    pub a: T,
    /// B (Pa).
    pub b: T,
    /// R₁ (dimensionless).
    pub r1: T,
    /// R₂ (dimensionless).
    pub r2: T,
    /// ω, the Grüneisen coefficient of the products.
    pub omega: T,
    /// ρ₀, the density of the unreacted explosive (kg/m³).
    pub rho0: T,
    /// Detonation velocity D (m/s) of the programmed burn.
    pub detonation_velocity: T,
    /// Chapman–Jouguet pressure P_CJ (Pa).
    pub cj_pressure: T,
}

impl<T: Real> Jwl<T> {
    /// The two exponential terms of p at density `rho` (V = ρ₀/ρ),
    /// Σ Aᵢ (1 − ω/(RᵢV)) e^{−RᵢV}, and their ∂/∂ρ, (V/ρ) Σ Aᵢ e^{−RᵢV} (Rᵢ − ω/V − ω/(RᵢV²)).
    #[inline]
    fn terms(&self, rho: T) -> (T, T) {
        let v = self.rho0 / rho;
        let w = self.omega;
        let one = T::one();
        let mut p = T::zero();
        let mut dp = T::zero();
        for (a, r) in [(self.a, self.r1), (self.b, self.r2)] {
            let x = a * (-(r * v)).exp();
            p += x * (one - w / (r * v));
            dp += x * (r - w / v - w / (r * v * v));
        }
        (p, dp * v / rho)
    }

    /// Pressure p(ρ, e) (the module's equation).
    #[inline]
    pub fn pressure(&self, rho: T, e: T) -> T {
        self.terms(rho).0 + self.omega * rho * e
    }

    /// c² = (∂p/∂ρ)_e + (p/ρ²)(∂p/∂e)_ρ
    ///    = (V/ρ) Σ Aᵢ e^{−RᵢV} (Rᵢ − ω/V − ω/(RᵢV²)) + ω e + ω p/ρ,
    /// unclamped (may be ≤ 0 outside the products' domain).
    #[inline]
    pub fn sound_speed_squared(&self, rho: T, e: T) -> T {
        let (p0, dp) = self.terms(rho);
        let p = p0 + self.omega * rho * e;
        dp + self.omega * e + self.omega * p / rho
    }

    /// Sound speed: √c² with c² floored at ω(1 + ω) max(e, 0), the products' ideal-gas
    /// limit V → ∞ (c² = γ(γ − 1)e, γ = 1 + ω), so that a state outside the products'
    /// domain still gets a positive signal speed for the CFL limit and the viscosity. For the
    /// shipped TNT the floor is never active for V in [0.5, 100] and e ≥ 0 (unit-tested).
    #[inline]
    pub fn sound_speed(&self, rho: T, e: T) -> T {
        if !(rho > T::zero()) {
            return T::zero();
        }
        let floor = self.omega * (T::one() + self.omega) * e.max(T::zero());
        self.sound_speed_squared(rho, e).max(floor).sqrt()
    }

    /// Relative volume of the CJ state on the Rayleigh line, V_CJ = 1 − P_CJ/(ρ₀ D²).
    pub fn cj_volume(&self) -> T {
        let d = self.detonation_velocity;
        T::one() - self.cj_pressure / (self.rho0 * d * d)
    }

    /// C of the isentrope through the CJ point: (P_CJ − A e^{−R₁V_CJ} − B e^{−R₂V_CJ}) V_CJ^{1+ω}.
    pub fn isentrope_constant(&self) -> T {
        let v = self.cj_volume();
        (self.cj_pressure - self.a * (-(self.r1 * v)).exp() - self.b * (-(self.r2 * v)).exp())
            * v.powf(T::one() + self.omega)
    }

    /// Pressure on the CJ isentrope, p_s(V) = A e^{−R₁V} + B e^{−R₂V} + C V^{−(1+ω)}.
    pub fn isentrope_pressure(&self, v: T) -> T {
        self.a * (-(self.r1 * v)).exp()
            + self.b * (-(self.r2 * v)).exp()
            + self.isentrope_constant() * v.powf(-(T::one() + self.omega))
    }

    /// Specific internal energy on the CJ isentrope (J/kg),
    /// e_s(V) = [A/R₁ e^{−R₁V} + B/R₂ e^{−R₂V} + C/(ω V^ω)] / ρ₀ (de_s = −p_s dV/ρ₀).
    pub fn isentrope_energy(&self, v: T) -> T {
        (self.a / self.r1 * (-(self.r1 * v)).exp()
            + self.b / self.r2 * (-(self.r2 * v)).exp()
            + self.isentrope_constant() / (self.omega * v.powf(self.omega)))
            / self.rho0
    }
}

/// A named parameter set shipped with pdsph (`preset = "..."` of a `model = "jwl"` material).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JwlPreset {
    /// The preset's name in a case file.
    pub name: &'static str,
    /// ρ₀ (kg/m³).
    pub density: f64,
    /// A (Pa).
    pub a: f64,
    /// B (Pa).
    pub b: f64,
    /// R₁.
    pub r1: f64,
    /// R₂.
    pub r2: f64,
    /// ω.
    pub omega: f64,
    /// Detonation energy per unit mass e₀ = E₀/ρ₀ (J/kg).
    pub energy: f64,
    /// D (m/s).
    pub detonation_velocity: f64,
    /// P_CJ (Pa).
    pub cj_pressure: f64,
}

/// TNT, ρ₀ = 1630 kg/m³ (Dobratz & Crawford 1985, LLNL Explosives Handbook, UCRL-52997;
/// the set of the LS-DYNA and Radioss TNT examples): A = 371.2 GPa, B = 3.231 GPa,
/// R₁ = 4.15, R₂ = 0.95, ω = 0.30, E₀ = 7.0 GJ/m³ (e₀ = E₀/ρ₀ = 4.294 MJ/kg),
/// D = 6930 m/s, P_CJ = 21 GPa.
pub const TNT: JwlPreset = JwlPreset {
    name: "tnt",
    density: 1630.0,
    a: 371.2e9,
    b: 3.231e9,
    r1: 4.15,
    r2: 0.95,
    omega: 0.30,
    energy: 7.0e9 / 1630.0,
    detonation_velocity: 6930.0,
    cj_pressure: 21.0e9,
};

/// The shipped presets.
pub const PRESETS: &[JwlPreset] = &[TNT];

impl JwlPreset {
    /// The preset's parameters in precision `T`.
    pub fn jwl<T: Real>(&self) -> Jwl<T> {
        Jwl {
            a: T::lit(self.a),
            b: T::lit(self.b),
            r1: T::lit(self.r1),
            r2: T::lit(self.r2),
            omega: T::lit(self.omega),
            rho0: T::lit(self.density),
            detonation_velocity: T::lit(self.detonation_velocity),
            cj_pressure: T::lit(self.cj_pressure),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tnt() -> Jwl<f64> {
        TNT.jwl()
    }

    #[test]
    fn pressure_matches_hand_computed_values() {
        let j = tnt();
        // V = 1, e = e₀: the volumetric form A(1 − ω/R₁)e^{−R₁} + B(1 − ω/R₂)e^{−R₂} + ωE₀/V,
        // each factor written out: e^{−4.15} = 0.015764416, e^{−0.95} = 0.386741023
        let hand = 371.2e9 * (1.0 - 0.3 / 4.15) * 0.015_764_416
            + 3.231e9 * (1.0 - 0.3 / 0.95) * 0.386_741_023
            + 0.3 * 7.0e9;
        let p = j.pressure(1630.0, TNT.energy);
        assert!((p - hand).abs() < 1e-6 * hand, "{p} vs {hand}");
        assert!((p - 8.384e9).abs() < 0.001e9, "{p}");
        // V = 2 (ρ = 815), e = 1 MJ/kg: e^{−8.3} = 2.4852e-4, e^{−1.9} = 0.1495686
        let hand = 371.2e9 * (1.0 - 0.3 / 8.3) * 2.485_168_3e-4
            + 3.231e9 * (1.0 - 0.3 / 1.9) * 0.149_568_62
            + 0.3 * 815.0 * 1.0e6;
        let p = j.pressure(815.0, 1.0e6);
        assert!((p - hand).abs() < 1e-6 * hand, "{p} vs {hand}");
    }

    #[test]
    fn sound_speed_matches_the_finite_difference_derivatives() {
        let j = tnt();
        for (rho, e) in [
            (1630.0, 4.3e6),
            (2200.0, 6.0e6),
            (400.0, 1.0e6),
            (20.0, 2e5),
        ] {
            let (dr, de) = (rho * 1e-6, e * 1e-6);
            let dpdr = (j.pressure(rho + dr, e) - j.pressure(rho - dr, e)) / (2.0 * dr);
            let dpde = (j.pressure(rho, e + de) - j.pressure(rho, e - de)) / (2.0 * de);
            let c2 = dpdr + j.pressure(rho, e) / (rho * rho) * dpde;
            let got = j.sound_speed(rho, e);
            assert!(
                (got * got - c2).abs() < 1e-6 * c2,
                "{rho} {e}: {got}² vs {c2}"
            );
        }
    }

    #[test]
    fn large_expansion_is_the_omega_rho_e_gas() {
        let j = tnt();
        let e = 1.0e6;
        for v in [20.0, 50.0, 100.0] {
            let rho = 1630.0 / v;
            let ideal = 0.3 * rho * e;
            let p = j.pressure(rho, e);
            // the B term decays like e^{−0.95 V}: below 1e-6 of ωρe from V = 20 on
            assert!((p - ideal).abs() < 1e-6 * ideal, "V = {v}: {p} vs {ideal}");
            let c = j.sound_speed(rho, e);
            let c_ideal = (1.3 * 0.3 * e).sqrt();
            assert!(
                (c - c_ideal).abs() < 1e-5 * c_ideal,
                "V = {v}: {c} vs {c_ideal}"
            );
        }
    }

    #[test]
    fn sound_speed_squared_is_positive_unclamped_for_v_from_half_to_100() {
        let j = tnt();
        for k in 0..=400 {
            let v = 0.5 * (200.0f64).powf(k as f64 / 400.0);
            let rho = 1630.0 / v;
            // at zero energy, on the CJ isentrope and at the CJ energy
            for e in [0.0, j.isentrope_energy(v), 6.0e6] {
                let c2 = j.sound_speed_squared(rho, e);
                assert!(c2 > 0.0, "V = {v}, e = {e}: c² = {c2}");
            }
        }
    }

    #[test]
    fn closed_form_isentrope_is_the_eos_isentrope_through_cj() {
        let j = tnt();
        let vcj = j.cj_volume();
        assert!((vcj - (1.0 - 21e9 / (1630.0 * 6930.0f64.powi(2)))).abs() < 1e-15);
        // the closed form passes through (V_CJ, P_CJ) …
        assert!((j.isentrope_pressure(vcj) - 21e9).abs() < 1e-3);
        // … and p(ρ₀/V, e_s(V)) is p_s(V): the EOS evaluated on the closed-form energy
        for v in [vcj, 1.0, 2.0, 5.0, 10.0] {
            let p = j.pressure(1630.0 / v, j.isentrope_energy(v));
            let ps = j.isentrope_pressure(v);
            assert!((p - ps).abs() < 1e-9 * ps, "V = {v}: {p} vs {ps}");
        }
        // independently: de/dV = −p(ρ₀/V, e) V₀ (per unit mass, V₀ = 1/ρ₀) integrated
        // with RK4 from the CJ state, where e is the energy with p(ρ_CJ, e) = P_CJ
        let rcj = 1630.0 / vcj;
        let mut e = (21e9 - j.pressure(rcj, 0.0)) / (0.3 * rcj);
        let f = |v: f64, e: f64| -j.pressure(1630.0 / v, e) / 1630.0;
        let (mut v, n) = (vcj, 20_000);
        let dv = (10.0 - vcj) / n as f64;
        let mut worst: f64 = 0.0;
        for k in 0..n {
            let k1 = f(v, e);
            let k2 = f(v + 0.5 * dv, e + 0.5 * dv * k1);
            let k3 = f(v + 0.5 * dv, e + 0.5 * dv * k2);
            let k4 = f(v + dv, e + dv * k3);
            e += dv / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            v = vcj + (k + 1) as f64 * dv;
            let p = j.pressure(1630.0 / v, e);
            worst = worst.max((p - j.isentrope_pressure(v)).abs() / j.isentrope_pressure(v));
        }
        assert!(worst < 1e-9, "integrated isentrope departs by {worst}");
    }

    #[test]
    fn cj_state_of_the_tnt_set_is_on_its_hugoniot() {
        // the products' Hugoniot from the unreacted state (V = 1, p = 0, e₀):
        // e_H = e₀ + ½ P (1 − V)/ρ₀; at V_CJ the EOS must give P_CJ (the set is consistent)
        let j = tnt();
        let vcj = j.cj_volume();
        let e_h = TNT.energy + 0.5 * 21e9 * (1.0 - vcj) / 1630.0;
        let p = j.pressure(1630.0 / vcj, e_h);
        assert!((p - 21e9).abs() < 0.01 * 21e9, "p(V_CJ, e_H) = {p}");
    }
}
