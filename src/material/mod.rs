//! Constitutive models of the soil: isotropic elasticity with a compaction response, and
//! non-associative Drucker–Prager plasticity with linear hardening (Fan & Li 2016, §4.1,
//! Eqs. (26)–(51)), updated with the incrementally objective Hughes–Winget scheme.
//!
//! Everything here is a pure function on 3×3 tensors (`nalgebra::Matrix3<T>`) of Cauchy
//! stress, **tension positive**, generic over `T: Real` (f32 and f64). In plane strain the
//! caller passes increments whose zz row and column are zero; `σ_zz` lives in the 3×3 state.
//! The library never prints (a questionable parameter is reported through `log`).
//!
//! The entry point is [`update_stress`]: Hughes–Winget rotation (corrected Eq. (50)), elastic
//! trial with the compaction tangent `K_t(J)` (48)–(49), Drucker–Prager return map (38)–(41).
//!
//! # Decisions where the paper is silent (or wrong)
//!
//! * **Rotation** (Eq. (50)): `σ̂ = Q σ Qᵀ`, `Q = (I − ½ω)⁻¹(I + ½ω)`. The printed `Ωᵀ σ Ω`
//!   rotates backwards (docs/method.md §3.4); see [`hughes_winget`].
//! * **Sign convention**: `p = tr σ / 3`, tension positive; (26) then reads
//!   `f = ‖s‖ − (A c − B p)`, stronger in compression. `‖s‖` is the Frobenius norm
//!   (`‖s‖ = √(2 J₂)`), with which `β = −1` reproduces the Mohr–Coulomb triaxial-compression
//!   meridian exactly (tested).
//! * **Return map**: (39) is only the first guess; Δγ is iterated (safeguarded Newton) until
//!   `f(σ_{n+1}, q_{n+1}) = 0` to 64 ε relative. The flow direction (32) uses `ψ_{n+1}`
//!   (backward Euler); the hardening function `h` (35) is evaluated at the trial state
//!   `(p_tr, q_n)`, so that `q_{n+1} = q_n + Δγ H h` is linear in Δγ and (39) is exact when
//!   only Hᶜ is non-zero. For `ψ′` the paper's third row of (35), `A′(ψ)c − B′(ψ)p`, is used
//!   as printed.
//! * **Limits on the internal variables**: hardening/softening is clipped to `c′ ≥ 0` and
//!   `0 ≤ φ′, ψ′ ≤ 89°` ([`drucker_prager::MAX_ANGLE_DEG`]).
//! * **Units of the angle moduli**: `Hᵠ`, `Hᵠ(ψ)` are in rad/Pa (φ̇ = γ̇ Hᵠ hᵠ, hᵠ in Pa),
//!   even though the angles themselves are given in degrees.
//! * **Apex / tension cut-off**: when `Δγ = ‖s_tr‖/(2μ)` (which removes the whole deviator)
//!   still leaves `f > 0`, the stress goes to the apex `s = 0`, `p = A c / B` under the
//!   hardened `q`, with `q_{n+1}` taken at that Δγ (Δγ is then the magnitude of the
//!   deviatoric plastic strain) and the plastic strain `Δεᵖ = Dᵉ⁻¹:(σ_tr − σ_{n+1})`. This is
//!   the only tension cut-off. The update is flagged [`UpdateInfo::apex`].
//! * **Strong softening**: if `f(Δγ)` is not monotone, the first root in `[0, ‖s_tr‖/(2μ)]`
//!   that the bracketed iteration finds is taken; if `f > 0` at the bracket's end, the apex.
//! * **Equivalent plastic strain**: `ε̄ᵖ += √(2/3) ‖Δεᵖ‖`, which on the cone is
//!   `Δγ ‖∂g/∂σ‖ √(2/3) = Δγ √(1 + B(ψ)²/3) √(2/3)` (for ψ = 0 the von Mises measure).
//! * **Plastic work**: `wᵖ += σ_{n+1} : Δεᵖ` (J/m³ of the current volume, per update; the
//!   dissipated energy density). It is `≥ 0` whenever `ψ ≤ φ`.
//! * **Compaction**: the tangent `K_t(J) = K₀ max(J, j_min)⁻ⁿ` (J < 1) is used both in the
//!   trial increment and in the return map of that step (one consistent `Dᵉ` per step); it
//!   applies to both soil models. The shear modulus is not stiffened.
//! * **Parameters**: validated from f64 user input (degrees for angles); `dilation_angle` is
//!   accepted in `[0, 90)` and a value above `friction_angle` only logs a warning.

pub mod drucker_prager;
pub mod elastic;
pub mod hughes_winget;
pub mod soil;

#[cfg(test)]
mod tests;

pub use drucker_prager::{return_map, DruckerPragerInput, DruckerPragerParams, ReturnMap};
pub use elastic::{p_wave_modulus, sound_speed, trial_increment, Compaction, ElasticParams};
pub use hughes_winget::{rate_and_spin, rotate, rotation_increment};

use crate::real::Real;
use nalgebra::Matrix3;

/// A parameter outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MaterialError {
    /// `key = value is outside range`, e.g. `poisson_ratio = 0.5 is outside (-1, 0.5)`.
    #[error("{key} = {value} is outside {range}")]
    OutOfRange {
        /// The case-file key.
        key: &'static str,
        /// The offending value.
        value: f64,
        /// The allowed range, in interval notation.
        range: &'static str,
    },
}

/// Returns the range error for `key` unless `ok` (a NaN makes every comparison false).
pub(crate) fn check(
    key: &'static str,
    value: f64,
    range: &'static str,
    ok: bool,
) -> Result<(), MaterialError> {
    if ok && !value.is_nan() {
        Ok(())
    } else {
        Err(MaterialError::OutOfRange { key, value, range })
    }
}

/// The constitutive model of a soil particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SoilModel<T: Real> {
    /// Isotropic linear elasticity (with the compaction tangent).
    Elastic {
        /// Moduli `K₀`, `μ`.
        elastic: ElasticParams<T>,
        /// Bulk stiffening under compaction.
        compaction: Compaction<T>,
    },
    /// Drucker–Prager elastoplasticity, Eqs. (26)–(41).
    DruckerPrager(DruckerPragerParams<T>),
}

impl<T: Real> SoilModel<T> {
    /// Elastic model with the default compaction (n = 4, j_min = 0.05).
    pub fn elastic(elastic: ElasticParams<T>) -> Self {
        Self::Elastic {
            elastic,
            compaction: Compaction::default(),
        }
    }

    /// The elastic moduli (`K₀`, `μ`).
    pub fn elastic_params(&self) -> &ElasticParams<T> {
        match self {
            Self::Elastic { elastic, .. } => elastic,
            Self::DruckerPrager(p) => &p.elastic,
        }
    }

    /// The compaction response.
    pub fn compaction(&self) -> &Compaction<T> {
        match self {
            Self::Elastic { compaction, .. } => compaction,
            Self::DruckerPrager(p) => &p.compaction,
        }
    }

    /// Tangent bulk modulus `K_t(J)` at the current volume ratio `J = det F`.
    pub fn tangent_bulk(&self, j: T) -> T {
        self.compaction()
            .tangent_bulk(self.elastic_params().bulk, j)
    }

    /// P-wave speed `√((K_t(J) + 4μ/3)/ρ)` at density `rho` and volume ratio `j` (for the
    /// CFL condition).
    pub fn sound_speed(&self, rho: T, j: T) -> T {
        sound_speed(self.tangent_bulk(j), self.elastic_params().shear, rho)
    }
}

/// The constitutive state of a soil particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoilState<T: Real> {
    /// Cauchy stress σ (Pa, tension positive; 3×3 also in plane strain).
    pub stress: Matrix3<T>,
    /// Current cohesion c′ (Pa).
    pub cohesion: T,
    /// Current friction angle φ′ (rad).
    pub friction: T,
    /// Current dilation angle ψ′ (rad).
    pub dilation: T,
    /// Equivalent plastic strain, `Σ √(2/3) ‖Δεᵖ‖`.
    pub eq_plastic_strain: T,
    /// Plastic work per unit volume, `Σ σ_{n+1} : Δεᵖ` (J/m³).
    pub plastic_work: T,
}

impl<T: Real> SoilState<T> {
    /// Number of values of [`SoilState::values`].
    pub const N_VALUES: usize = 14;

    /// The state as numbers, in the order checkpoints and distributed runs store it: σ
    /// (9, column-major), c′, φ′, ψ′, equivalent plastic strain, plastic work.
    pub fn values(&self) -> [f64; 14] {
        let mut v = [0.0; 14];
        for (k, x) in self.stress.iter().enumerate() {
            v[k] = x.to_f64();
        }
        v[9..].copy_from_slice(
            &[
                self.cohesion,
                self.friction,
                self.dilation,
                self.eq_plastic_strain,
                self.plastic_work,
            ]
            .map(|x| x.to_f64()),
        );
        v
    }

    /// Sets the state from [`SoilState::values`].
    pub fn set_values(&mut self, v: &[f64; 14]) {
        self.stress = Matrix3::from_iterator(v[..9].iter().map(|&x| T::lit(x)));
        [
            self.cohesion,
            self.friction,
            self.dilation,
            self.eq_plastic_strain,
            self.plastic_work,
        ] = [v[9], v[10], v[11], v[12], v[13]].map(T::lit);
    }

    /// Unstressed virgin state of `model` (its initial c′, φ′, ψ′; zeros for elasticity).
    pub fn new(model: &SoilModel<T>) -> Self {
        Self::with_stress(model, Matrix3::zeros())
    }

    /// Virgin state of `model` under the initial stress `stress` (e.g. geostatic).
    pub fn with_stress(model: &SoilModel<T>, stress: Matrix3<T>) -> Self {
        let (cohesion, friction, dilation) = match model {
            SoilModel::Elastic { .. } => (T::zero(), T::zero(), T::zero()),
            SoilModel::DruckerPrager(p) => (p.cohesion, p.friction, p.dilation),
        };
        Self {
            stress,
            cohesion,
            friction,
            dilation,
            eq_plastic_strain: T::zero(),
            plastic_work: T::zero(),
        }
    }
}

/// What happened in one [`update_stress`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UpdateInfo {
    /// The trial stress violated the yield condition and was returned.
    pub plastic: bool,
    /// The return went to the apex of the cone (s = 0; tension cut-off).
    pub apex: bool,
}

/// One objective stress update, Eqs. (45)–(51) and (37)–(41).
///
/// `g` is the spatial increment gradient `G = ∇Δu · F_{n+½}⁻¹` (45), `j = det F` the current
/// volume ratio (for the compaction tangent `K_t(J)`). Steps: `γ = sym G`, `ω = skew G`;
/// `σ̂ = Q σ_n Qᵀ` (corrected (50)); `σ_tr = σ̂ + K_t tr γ I + 2μ dev γ` (48)–(49); for
/// Drucker–Prager the return map [`return_map`], then `ε̄ᵖ` and `wᵖ` are accumulated.
pub fn update_stress<T: Real>(
    model: &SoilModel<T>,
    state: &mut SoilState<T>,
    g: &Matrix3<T>,
    j: T,
) -> UpdateInfo {
    let (gamma, omega) = rate_and_spin(g);
    let q = rotation_increment(&omega);
    let hat = rotate(&q, &state.stress);
    let hat = (hat + hat.transpose()) * T::lit(0.5);
    let el = model.elastic_params();
    let bulk = model.tangent_bulk(j);
    let trial = hat + trial_increment(bulk, el.shear, &gamma);
    match model {
        SoilModel::Elastic { .. } => {
            state.stress = trial;
            UpdateInfo::default()
        }
        SoilModel::DruckerPrager(p) => {
            let r = return_map(
                p,
                bulk,
                &trial,
                state.cohesion,
                state.friction,
                state.dilation,
            );
            state.stress = r.stress;
            state.cohesion = r.cohesion;
            state.friction = r.friction;
            state.dilation = r.dilation;
            if r.plastic {
                state.eq_plastic_strain += T::lit((2.0f64 / 3.0).sqrt()) * r.plastic_strain.norm();
                state.plastic_work += r.stress.dot(&r.plastic_strain);
            }
            UpdateInfo {
                plastic: r.plastic,
                apex: r.apex,
            }
        }
    }
}
