//! Non-associative Drucker–Prager plasticity with independent linear hardening of the
//! cohesion, friction angle and dilation angle, Eqs. (26)–(41) (docs/method.md §3.6).
//!
//! Conventions: Cauchy stress, tension positive, `p = tr σ / 3` (so `p < 0` in compression),
//! `s = dev σ`, `‖s‖` the Frobenius norm. The yield function (26),
//! `f = ‖s‖ − (A(φ) c − B(φ) p)`, is weaker in tension and stronger in compression; `β = −1`
//! matches the Mohr–Coulomb triaxial-compression corners, `β = +1` the extension corners.
//!
//! The return map (39)–(41) uses the paper's explicit Δγ (39) only as the first guess, then
//! solves the scalar consistency condition `f(σ_{n+1}(Δγ), q_{n+1}(Δγ)) = 0` by a safeguarded
//! Newton iteration (bisection fallback inside a bracket). See [`return_map`] for the
//! discretisation choices.

use super::elastic::{deviator, mean_stress, ElasticParams};
use super::{check, Compaction, MaterialError};
use crate::real::Real;
use nalgebra::Matrix3;

/// Cap on the hardened friction and dilation angles (degrees): hardening never drives an angle
/// above it (nor below 0).
pub const MAX_ANGLE_DEG: f64 = 89.0;

/// Drucker–Prager parameters as a user writes them (f64, angles in degrees). The defaults are
/// the reference sand of docs/method.md §9 (c′ = 5 kPa, φ′ = 30°, ψ′ = 5°, β = 0, no hardening).
#[derive(Clone, Debug, PartialEq)]
pub struct DruckerPragerInput {
    /// `cohesion` c′ (Pa), `≥ 0`.
    pub cohesion: f64,
    /// `friction_angle` φ′ (degrees), `0 < φ′ < 90`.
    pub friction_angle: f64,
    /// `dilation_angle` ψ′ (degrees), `0 ≤ ψ′ < 90` (normally `≤ φ′`; a larger value is
    /// accepted with a logged warning, since then the plastic work can become negative).
    pub dilation_angle: f64,
    /// `beta` β in `[−1, 1]` (26): −1 triaxial-compression corners, +1 extension corners.
    pub beta: f64,
    /// `hardening_cohesion` Hᶜ (Pa), any finite value (negative = softening).
    pub hardening_cohesion: f64,
    /// `hardening_friction` Hᵠ (rad/Pa: φ̇ = γ̇ Hᵠ hᵠ with hᵠ in Pa), any finite value.
    pub hardening_friction: f64,
    /// `hardening_dilation` Hᵠ (rad/Pa), any finite value.
    pub hardening_dilation: f64,
}

impl Default for DruckerPragerInput {
    fn default() -> Self {
        Self {
            cohesion: 5e3,
            friction_angle: 30.0,
            dilation_angle: 5.0,
            beta: 0.0,
            hardening_cohesion: 0.0,
            hardening_friction: 0.0,
            hardening_dilation: 0.0,
        }
    }
}

/// Validated Drucker–Prager parameters (angles in radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DruckerPragerParams<T: Real> {
    /// Elastic moduli `K₀`, `μ`.
    pub elastic: ElasticParams<T>,
    /// Initial cohesion c′ (Pa).
    pub cohesion: T,
    /// Initial friction angle φ′ (rad).
    pub friction: T,
    /// Initial dilation angle ψ′ (rad).
    pub dilation: T,
    /// Corner parameter β of (26)–(27).
    pub beta: T,
    /// Hᶜ (Pa), Eq. (31).
    pub h_c: T,
    /// Hᵠ (rad/Pa), Eq. (31).
    pub h_phi: T,
    /// Hᵠ for the dilation angle (rad/Pa), Eq. (31).
    pub h_psi: T,
    /// Bulk stiffening under compaction (docs/method.md §3.5).
    pub compaction: Compaction<T>,
}

impl<T: Real> DruckerPragerParams<T> {
    /// Validates `input` (see [`DruckerPragerInput`] for the keys and ranges) and converts the
    /// angles to radians.
    pub fn new(
        elastic: ElasticParams<T>,
        input: &DruckerPragerInput,
        compaction: Compaction<T>,
    ) -> Result<Self, MaterialError> {
        let i = input;
        check(
            "cohesion",
            i.cohesion,
            "[0, inf)",
            i.cohesion >= 0.0 && i.cohesion.is_finite(),
        )?;
        check(
            "friction_angle",
            i.friction_angle,
            "(0, 90) degrees",
            i.friction_angle > 0.0 && i.friction_angle < 90.0,
        )?;
        check(
            "dilation_angle",
            i.dilation_angle,
            "[0, 90) degrees",
            i.dilation_angle >= 0.0 && i.dilation_angle < 90.0,
        )?;
        check("beta", i.beta, "[-1, 1]", (-1.0..=1.0).contains(&i.beta))?;
        for (key, v) in [
            ("hardening_cohesion", i.hardening_cohesion),
            ("hardening_friction", i.hardening_friction),
            ("hardening_dilation", i.hardening_dilation),
        ] {
            check(key, v, "(-inf, inf)", v.is_finite())?;
        }
        if i.dilation_angle > i.friction_angle {
            log::warn!(
                "dilation_angle = {} exceeds friction_angle = {}: the plastic work may become negative",
                i.dilation_angle,
                i.friction_angle
            );
        }
        Ok(Self {
            elastic,
            cohesion: T::lit(i.cohesion),
            friction: T::lit(i.friction_angle.to_radians()),
            dilation: T::lit(i.dilation_angle.to_radians()),
            beta: T::lit(i.beta),
            h_c: T::lit(i.hardening_cohesion),
            h_phi: T::lit(i.hardening_friction),
            h_psi: T::lit(i.hardening_dilation),
            compaction,
        })
    }
}

#[inline]
fn two_sqrt6<T: Real>() -> T {
    T::lit(2.0 * 6f64.sqrt())
}

/// `A(x) = 2√6 cos x / (3 + β sin x)`, Eqs. (26)–(27) (x = φ′ or ψ′, radians).
#[inline]
pub fn coefficient_a<T: Real>(angle: T, beta: T) -> T {
    two_sqrt6::<T>() * angle.cos() / (T::lit(3.0) + beta * angle.sin())
}

/// `B(x) = 2√6 sin x / (3 + β sin x)`, Eqs. (26)–(27).
#[inline]
pub fn coefficient_b<T: Real>(angle: T, beta: T) -> T {
    two_sqrt6::<T>() * angle.sin() / (T::lit(3.0) + beta * angle.sin())
}

/// `dA/dx = −2√6 (3 sin x + β) / (3 + β sin x)²`, used in the hardening function (35).
#[inline]
pub fn coefficient_a_derivative<T: Real>(angle: T, beta: T) -> T {
    let d = T::lit(3.0) + beta * angle.sin();
    -two_sqrt6::<T>() * (T::lit(3.0) * angle.sin() + beta) / (d * d)
}

/// `dB/dx = 6√6 cos x / (3 + β sin x)²`, used in the hardening function (35).
#[inline]
pub fn coefficient_b_derivative<T: Real>(angle: T, beta: T) -> T {
    let d = T::lit(3.0) + beta * angle.sin();
    T::lit(3.0) * two_sqrt6::<T>() * angle.cos() / (d * d)
}

/// Yield function `f = ‖s‖ − (A(φ) c − B(φ) p)`, Eq. (26).
#[inline]
pub fn yield_function<T: Real>(sigma: &Matrix3<T>, cohesion: T, friction: T, beta: T) -> T {
    deviator(sigma).norm()
        - (coefficient_a(friction, beta) * cohesion
            - coefficient_b(friction, beta) * mean_stress(sigma))
}

/// Plastic potential `g = ‖s‖ − (A(ψ) c − B(ψ) p)`, Eq. (27).
#[inline]
pub fn plastic_potential<T: Real>(sigma: &Matrix3<T>, cohesion: T, dilation: T, beta: T) -> T {
    yield_function(sigma, cohesion, dilation, beta)
}

/// Flow direction `∂g/∂σ = s/‖s‖ + ⅓ B(ψ) I`, Eq. (32). At the apex (`s = 0`) only the
/// volumetric part is returned.
#[inline]
pub fn flow_direction<T: Real>(sigma: &Matrix3<T>, dilation: T, beta: T) -> Matrix3<T> {
    let s = deviator(sigma);
    let ns = s.norm();
    let mut m = if ns > T::zero() {
        s / ns
    } else {
        Matrix3::zeros()
    };
    let b3 = coefficient_b(dilation, beta) / T::lit(3.0);
    for i in 0..3 {
        m[(i, i)] += b3;
    }
    m
}

/// Hardening function `h = −∂f/∂q` of Eq. (35), for `q = (c′, φ′, ψ′)`:
/// `(A(φ), A′(φ) c − B′(φ) p, A′(ψ) c − B′(ψ) p)`.
#[inline]
pub fn hardening_function<T: Real>(cohesion: T, friction: T, dilation: T, p: T, beta: T) -> [T; 3] {
    [
        coefficient_a(friction, beta),
        coefficient_a_derivative(friction, beta) * cohesion
            - coefficient_b_derivative(friction, beta) * p,
        coefficient_a_derivative(dilation, beta) * cohesion
            - coefficient_b_derivative(dilation, beta) * p,
    ]
}

/// Result of one Drucker–Prager return map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReturnMap<T: Real> {
    /// `σ_{n+1}`.
    pub stress: Matrix3<T>,
    /// `c′_{n+1}` (Pa).
    pub cohesion: T,
    /// `φ′_{n+1}` (rad).
    pub friction: T,
    /// `ψ′_{n+1}` (rad).
    pub dilation: T,
    /// Plastic multiplier Δγ (0 when elastic). At the apex: `‖s_tr‖/(2μ)`, the magnitude of
    /// the deviatoric plastic strain.
    pub delta_gamma: T,
    /// Plastic strain increment `Δεᵖ = Dᵉ⁻¹:(σ_tr − σ_{n+1})`.
    pub plastic_strain: Matrix3<T>,
    /// The trial stress was outside the yield surface.
    pub plastic: bool,
    /// Returned to the apex of the cone (s = 0).
    pub apex: bool,
    /// Newton/bisection iterations used.
    pub iterations: u32,
}

/// Most iterations of the scalar consistency solve.
const MAX_ITERATIONS: u32 = 100;

/// Return map of the Drucker–Prager model, Eqs. (37)–(41), from the trial stress `trial`
/// (already rotated and incremented, (49)) and the internal variables `(c_n, φ_n, ψ_n)`,
/// with the bulk modulus `bulk` in force for this step (the compaction tangent `K_t(J)`).
///
/// * Elastic if `f_tr ≤ 0` (38).
/// * Otherwise, since `Dᵉ` is isotropic the deviatoric direction `n̂ = s_tr/‖s_tr‖` is kept,
///   `σ_{n+1} = σ_tr − Δγ (K B(ψ_{n+1}) I + 2μ n̂)` (40), i.e. `‖s_{n+1}‖ = ‖s_tr‖ − 2μΔγ`,
///   `p_{n+1} = p_tr − K B(ψ_{n+1}) Δγ`: the flow (32) is evaluated at the end of the step
///   (backward Euler).
/// * The internal variables evolve by (41), `q_{n+1} = q_n + Δγ H h`, with the hardening
///   function `h` (35) evaluated at the trial state `(p_tr, q_n)` (explicit in `h`, so
///   `q_{n+1}` is linear in Δγ); `c ≥ 0` and `0 ≤ φ, ψ ≤` [`MAX_ANGLE_DEG`] are enforced by
///   clipping. With only Hᶜ non-zero this makes (39) exact.
/// * Δγ solves `f(σ_{n+1}(Δγ), q_{n+1}(Δγ)) = 0` by Newton with the analytic derivative,
///   started from (39) and safeguarded by bisection in the bracket `[0, ‖s_tr‖/(2μ)]`, to a
///   relative residual of 64 ε (ε the machine epsilon) of `‖s_tr‖ + A c + |B p_tr|`.
/// * Apex: if even `Δγ = ‖s_tr‖/(2μ)` (which makes `s = 0`) leaves `f > 0`, the cone cannot be
///   reached; the stress returns to the apex, `s = 0`, `p = A(φ_{n+1}) c_{n+1} / B(φ_{n+1})`
///   (a pure volumetric return, which also acts as the tension cut-off), with `q_{n+1}` taken
///   at `Δγ = ‖s_tr‖/(2μ)`.
pub fn return_map<T: Real>(
    params: &DruckerPragerParams<T>,
    bulk: T,
    trial: &Matrix3<T>,
    cohesion: T,
    friction: T,
    dilation: T,
) -> ReturnMap<T> {
    let beta = params.beta;
    let mu = params.elastic.shear;
    let two_mu = T::lit(2.0) * mu;
    let p_tr = mean_stress(trial);
    let s_tr = deviator(trial);
    let ns = s_tr.norm();
    let a_n = coefficient_a(friction, beta);
    let b_n = coefficient_b(friction, beta);
    let f_tr = ns - (a_n * cohesion - b_n * p_tr);

    let elastic = ReturnMap {
        stress: *trial,
        cohesion,
        friction,
        dilation,
        delta_gamma: T::zero(),
        plastic_strain: Matrix3::zeros(),
        plastic: false,
        apex: false,
        iterations: 0,
    };
    // a non-finite trial passes through unchanged (the caller's NaN checks see it)
    if f_tr <= T::zero() || !f_tr.finite() {
        return elastic;
    }

    // q_{n+1}(Δγ) = clip(q_n + Δγ H h(p_tr, q_n)), Eq. (41)
    let h = hardening_function(cohesion, friction, dilation, p_tr, beta);
    let rate = [params.h_c * h[0], params.h_phi * h[1], params.h_psi * h[2]];
    let cap = T::lit(MAX_ANGLE_DEG.to_radians());
    // value and d/dΔγ of one clipped linear internal variable
    let clip = |q0: T, r: T, x: T, lo: T, hi: T| -> (T, T) {
        let v = q0 + r * x;
        if v < lo {
            (lo, T::zero())
        } else if v > hi {
            (hi, T::zero())
        } else {
            (v, r)
        }
    };
    let big = T::lit(f64::MAX);
    // everything that depends on Δγ = x: (f, df/dx, c, φ, ψ)
    let eval = |x: T| -> (T, T, T, T, T) {
        let (c, dc) = clip(cohesion, rate[0], x, T::zero(), big);
        let (phi, dphi) = clip(friction, rate[1], x, T::zero(), cap);
        let (psi, dpsi) = clip(dilation, rate[2], x, T::zero(), cap);
        let a = coefficient_a(phi, beta);
        let b = coefficient_b(phi, beta);
        let bpsi = coefficient_b(psi, beta);
        let p = p_tr - bulk * bpsi * x;
        let dp = -bulk * (coefficient_b_derivative(psi, beta) * dpsi * x + bpsi);
        let f = ns - two_mu * x - a * c + b * p;
        let df = -two_mu - coefficient_a_derivative(phi, beta) * dphi * c - a * dc
            + coefficient_b_derivative(phi, beta) * dphi * p
            + b * dp;
        (f, df, c, phi, psi)
    };

    let scale = ns + a_n * cohesion + (b_n * p_tr).abs();
    let tol = scale * T::EPSILON * T::lit(64.0);
    let x_max = ns / two_mu;
    let (f_max, _, c_max, phi_max, psi_max) = eval(x_max);

    if f_max > T::zero() {
        // apex: s = 0, p such that f(σ, q_{n+1}) = 0
        let b = coefficient_b(phi_max, beta);
        let p_apex = if b > T::zero() {
            coefficient_a(phi_max, beta) * c_max / b
        } else {
            p_tr
        };
        let p_apex = if p_apex < p_tr { p_apex } else { p_tr };
        let stress = Matrix3::identity() * p_apex;
        let mut ep = s_tr / two_mu;
        let vol = (p_tr - p_apex) / (T::lit(3.0) * bulk);
        for i in 0..3 {
            ep[(i, i)] += vol;
        }
        return ReturnMap {
            stress,
            cohesion: c_max,
            friction: phi_max,
            dilation: psi_max,
            delta_gamma: x_max,
            plastic_strain: ep,
            plastic: true,
            apex: true,
            iterations: 0,
        };
    }

    // bracket: f(lo) > 0 ≥ f(hi)
    let mut lo = T::zero();
    let mut hi = x_max;
    let denom = two_mu + bulk * b_n * coefficient_b(dilation, beta) + params.h_c * a_n * a_n;
    let mut x = if denom > T::zero() {
        f_tr / denom
    } else {
        T::lit(0.5) * x_max
    };
    if !(x > lo && x <= hi) {
        x = T::lit(0.5) * (lo + hi);
    }
    let mut iterations = 0;
    let mut state = eval(x);
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let (f, df, ..) = state;
        if f.abs() <= tol {
            break;
        }
        if f > T::zero() {
            lo = x;
        } else {
            hi = x;
        }
        let newton = if df < T::zero() {
            x - f / df
        } else {
            T::lit(-1.0)
        };
        let next = if newton > lo && newton < hi {
            newton
        } else {
            T::lit(0.5) * (lo + hi)
        };
        if hi - lo <= T::EPSILON * hi {
            x = next;
            state = eval(x);
            break;
        }
        x = next;
        state = eval(x);
    }
    let (_, _, c, phi, psi) = state;
    let n_hat = s_tr / ns;
    let bpsi = coefficient_b(psi, beta);
    let mut ep = n_hat * x;
    for i in 0..3 {
        ep[(i, i)] += x * bpsi / T::lit(3.0);
    }
    let mut stress = trial - n_hat * (two_mu * x);
    let dp = bulk * bpsi * x;
    for i in 0..3 {
        stress[(i, i)] -= dp;
    }
    ReturnMap {
        stress,
        cohesion: c,
        friction: phi,
        dilation: psi,
        delta_gamma: x,
        plastic_strain: ep,
        plastic: true,
        apex: false,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficient_derivatives_match_finite_differences() {
        for &beta in &[-1.0, -0.3, 0.0, 0.7, 1.0] {
            for &deg in &[5.0f64, 30.0, 60.0] {
                let x = deg.to_radians();
                let h = 1e-6;
                let da = (coefficient_a(x + h, beta) - coefficient_a(x - h, beta)) / (2.0 * h);
                let db = (coefficient_b(x + h, beta) - coefficient_b(x - h, beta)) / (2.0 * h);
                assert!((da - coefficient_a_derivative(x, beta)).abs() < 1e-8);
                assert!((db - coefficient_b_derivative(x, beta)).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn beta_minus_one_matches_mohr_coulomb_compression_meridian() {
        // triaxial compression: σ₁ = −(σc + q), σ₂ = σ₃ = −σc, limit q_MC = 2(c cos φ + σc sin φ)/(1 − sin φ)
        let (c, phi, sc) = (5e3f64, 30f64.to_radians(), 1e5);
        let q_mc = 2.0 * (c * phi.cos() + sc * phi.sin()) / (1.0 - phi.sin());
        let s = Matrix3::from_diagonal(&nalgebra::Vector3::new(-(sc + q_mc), -sc, -sc));
        let f = yield_function(&s, c, phi, -1.0);
        assert!(f.abs() < 1e-9 * q_mc, "{f}");
    }

    #[test]
    fn validation_of_drucker_prager_keys() {
        let el = ElasticParams::<f64>::from_young_poisson(150e6, 0.3).unwrap();
        let mk = |i: DruckerPragerInput| {
            DruckerPragerParams::new(el, &i, Compaction::default()).map_err(|e| e.to_string())
        };
        assert!(mk(DruckerPragerInput::default()).is_ok());
        let d = DruckerPragerInput::default;
        let e = mk(DruckerPragerInput {
            friction_angle: 0.0,
            ..d()
        })
        .unwrap_err();
        assert!(e.contains("friction_angle") && e.contains("(0, 90)"), "{e}");
        let e = mk(DruckerPragerInput {
            friction_angle: 90.0,
            ..d()
        })
        .unwrap_err();
        assert!(e.contains("friction_angle = 90"), "{e}");
        let e = mk(DruckerPragerInput {
            cohesion: -1.0,
            ..d()
        })
        .unwrap_err();
        assert!(e.contains("cohesion"), "{e}");
        let e = mk(DruckerPragerInput {
            dilation_angle: -1.0,
            ..d()
        })
        .unwrap_err();
        assert!(e.contains("dilation_angle"), "{e}");
        let e = mk(DruckerPragerInput { beta: 1.5, ..d() }).unwrap_err();
        assert!(e.contains("beta"), "{e}");
        let e = mk(DruckerPragerInput {
            hardening_friction: f64::NAN,
            ..d()
        })
        .unwrap_err();
        assert!(e.contains("hardening_friction"), "{e}");
        assert!(mk(DruckerPragerInput {
            hardening_cohesion: -1e6,
            ..d()
        })
        .is_ok());
        let p = mk(DruckerPragerInput::default()).unwrap();
        assert!((p.friction - 30f64.to_radians()).abs() < 1e-15);
    }
}
