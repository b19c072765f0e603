//! Single-point driver tests of the full update (rotation + trial + return map).

use super::drucker_prager::{coefficient_b, yield_function};
use super::elastic::{compliance, deviator, mean_stress};
use super::*;
use nalgebra::{Matrix3, Vector3};

const E: f64 = 150e6;
const NU: f64 = 0.3;

fn dp_model(input: DruckerPragerInput) -> SoilModel<f64> {
    let el = ElasticParams::from_young_poisson(E, NU).unwrap();
    SoilModel::DruckerPrager(DruckerPragerParams::new(el, &input, Compaction::default()).unwrap())
}

fn dp_params(model: &SoilModel<f64>) -> &DruckerPragerParams<f64> {
    match model {
        SoilModel::DruckerPrager(p) => p,
        _ => unreachable!(),
    }
}

/// `|f(σ, q)| / (A c + |B p| + ‖s‖)`.
fn f_rel(model: &SoilModel<f64>, st: &SoilState<f64>) -> f64 {
    let p = dp_params(model);
    let f = yield_function(&st.stress, st.cohesion, st.friction, p.beta);
    let a = super::drucker_prager::coefficient_a(st.friction, p.beta);
    let b = coefficient_b(st.friction, p.beta);
    let scale = a * st.cohesion + (b * mean_stress(&st.stress)).abs() + deviator(&st.stress).norm();
    f.abs() / scale
}

fn sym(a: [[f64; 3]; 3]) -> Matrix3<f64> {
    let m = Matrix3::from_fn(|i, j| a[i][j]);
    (m + m.transpose()) * 0.5
}

/// Trial increment directions (strain increments, also with spin).
fn directions() -> Vec<(&'static str, Matrix3<f64>)> {
    vec![
        (
            "shear",
            sym([[0.0, 4e-3, 0.0], [4e-3, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        ),
        (
            "shear+compression",
            sym([[-1e-3, 3e-3, 1e-3], [3e-3, 0.0, 0.0], [1e-3, 0.0, -5e-4]]),
        ),
        (
            "shear+spin",
            Matrix3::new(1e-3, 3e-3, 0.0, -1e-3, -2e-3, 5e-4, 2e-4, 0.0, 5e-4),
        ),
        (
            "plane strain deviatoric",
            sym([[-5e-3, 1e-3, 0.0], [1e-3, 4e-3, 0.0], [0.0, 0.0, 0.0]]),
        ),
        (
            "triaxial extension",
            sym([[2e-3, 0.0, 0.0], [0.0, -1e-3, 0.0], [0.0, 0.0, -1e-3]]),
        ),
    ]
}

fn hardening_cases() -> Vec<(&'static str, DruckerPragerInput)> {
    let d = DruckerPragerInput::default;
    vec![
        ("perfect", d()),
        (
            "c-hardening",
            DruckerPragerInput {
                hardening_cohesion: 2e6,
                ..d()
            },
        ),
        (
            "all hardening",
            DruckerPragerInput {
                hardening_cohesion: 2e6,
                hardening_friction: 2e-6,
                hardening_dilation: 1e-6,
                ..d()
            },
        ),
        (
            "all softening",
            DruckerPragerInput {
                hardening_cohesion: -1e6,
                hardening_friction: -1e-6,
                hardening_dilation: -2e-6,
                ..d()
            },
        ),
        (
            "mixed, beta = -1",
            DruckerPragerInput {
                beta: -1.0,
                dilation_angle: 12.0,
                hardening_cohesion: -5e5,
                hardening_friction: 3e-6,
                hardening_dilation: -1e-6,
                ..d()
            },
        ),
        (
            "associative, beta = 1",
            DruckerPragerInput {
                beta: 1.0,
                dilation_angle: 30.0,
                hardening_friction: 1e-6,
                ..d()
            },
        ),
    ]
}

fn confined(model: &SoilModel<f64>, sc: f64) -> SoilState<f64> {
    SoilState::with_stress(model, Matrix3::identity() * -sc)
}

#[test]
fn elastic_below_yield_is_exactly_de_gamma() {
    let model = dp_model(DruckerPragerInput::default());
    let el = *model.elastic_params();
    let mut st = SoilState::new(&model);
    let gam = sym([[-1e-6, 2e-7, 0.0], [2e-7, -5e-7, 1e-7], [0.0, 1e-7, -2e-7]]);
    let info = update_stress(&model, &mut st, &gam, 1.0);
    assert_eq!(info, UpdateInfo::default());
    let lambda = el.bulk - 2.0 / 3.0 * el.shear;
    let expect = Matrix3::identity() * (lambda * gam.trace()) + gam * (2.0 * el.shear);
    assert!((st.stress - expect).norm() <= 1e-14 * expect.norm());
    assert_eq!(st.stress, trial_increment(el.bulk, el.shear, &gam));
    assert_eq!(st.eq_plastic_strain, 0.0);
    assert_eq!(st.plastic_work, 0.0);
    assert_eq!(st.cohesion, 5e3);
}

#[test]
fn plane_strain_carries_sigma_zz() {
    let model = dp_model(DruckerPragerInput::default());
    let el = *model.elastic_params();
    let lambda = el.bulk - 2.0 / 3.0 * el.shear;
    let mut st = SoilState::new(&model);
    // elastic: σ_zz = λ (ε_xx + ε_yy) with ε_zz = 0
    let g = sym([[-2e-6, 1e-7, 0.0], [1e-7, -1e-6, 0.0], [0.0, 0.0, 0.0]]);
    assert!(!update_stress(&model, &mut st, &g, 1.0).plastic);
    assert!((st.stress[(2, 2)] - lambda * -3e-6).abs() <= 1e-13 * lambda * 3e-6);
    // plastic: still f = 0 with σ_zz from the state and no out-of-plane shear
    let mut st = confined(&model, 1e5);
    let g = sym([[-5e-3, 2e-3, 0.0], [2e-3, 4e-3, 0.0], [0.0, 0.0, 0.0]]);
    assert!(update_stress(&model, &mut st, &g, 1.0).plastic);
    assert!(f_rel(&model, &st) <= 1e-10);
    assert_eq!(st.stress[(0, 2)], 0.0);
    assert_eq!(st.stress[(1, 2)], 0.0);
    assert!(st.stress[(2, 2)] != -1e5);
}

#[test]
fn elastic_below_yield_f32() {
    let el = ElasticParams::<f32>::from_young_poisson(E, NU).unwrap();
    let model = SoilModel::DruckerPrager(
        DruckerPragerParams::new(el, &DruckerPragerInput::default(), Compaction::default())
            .unwrap(),
    );
    let mut st = SoilState::new(&model);
    let gam = Matrix3::<f32>::new(-1e-6, 2e-7, 0.0, 2e-7, -5e-7, 1e-7, 0.0, 1e-7, -2e-7);
    let info = update_stress(&model, &mut st, &gam, 1.0);
    assert!(!info.plastic);
    let lambda = el.bulk - 2.0 / 3.0 * el.shear;
    let expect = Matrix3::identity() * (lambda * gam.trace()) + gam * (2.0 * el.shear);
    assert!((st.stress - expect).norm() <= 1e-6 * expect.norm());
}

#[test]
fn plastic_step_satisfies_consistency_for_all_hardening_cases() {
    for (hname, input) in hardening_cases() {
        let model = dp_model(input.clone());
        for (dname, g) in directions() {
            let mut st = confined(&model, 1e5);
            let info = update_stress(&model, &mut st, &g, 1.0);
            assert!(info.plastic, "{hname}/{dname}: expected plastic");
            let r = f_rel(&model, &st);
            assert!(
                r <= 1e-10,
                "{hname}/{dname}: f/scale = {r:e}, apex {}",
                info.apex
            );
            if input.hardening_friction != 0.0 && !info.apex {
                assert!(
                    st.friction != model_friction(&model),
                    "{hname}/{dname}: φ did not evolve"
                );
            }
            if input.hardening_cohesion != 0.0 {
                assert!(st.cohesion != 5e3, "{hname}/{dname}: c did not evolve");
            }
            assert!(st.eq_plastic_strain > 0.0);
        }
    }
}

fn model_friction(model: &SoilModel<f64>) -> f64 {
    dp_params(model).friction
}

#[test]
fn plastic_step_consistency_f32() {
    let el = ElasticParams::<f32>::from_young_poisson(E, NU).unwrap();
    for (hname, input) in hardening_cases() {
        let model = SoilModel::DruckerPrager(
            DruckerPragerParams::new(el, &input, Compaction::default()).unwrap(),
        );
        for (dname, g) in directions() {
            let mut st = SoilState::<f32>::with_stress(&model, Matrix3::identity() * -1e5);
            let g32 = g.map(|x| x as f32);
            let info = update_stress(&model, &mut st, &g32, 1.0);
            assert!(info.plastic);
            let p = match &model {
                SoilModel::DruckerPrager(p) => p,
                _ => unreachable!(),
            };
            let f = yield_function(&st.stress, st.cohesion, st.friction, p.beta);
            let scale = deviator(&st.stress).norm()
                + (coefficient_b(st.friction, p.beta) * mean_stress(&st.stress)).abs()
                + super::drucker_prager::coefficient_a(st.friction, p.beta) * st.cohesion;
            assert!(
                f.abs() <= 2e-5 * scale,
                "{hname}/{dname}: f/scale = {:e}",
                f / scale
            );
        }
    }
}

#[test]
fn plastic_strain_follows_the_dilation_angle() {
    for (hname, mut input) in hardening_cases() {
        for psi in [None, Some(0.0)] {
            if let Some(p) = psi {
                input.dilation_angle = p;
                input.hardening_dilation = 0.0;
            }
            let model = dp_model(input.clone());
            let p = dp_params(&model);
            for (dname, g) in directions() {
                let st0 = confined(&model, 1e5);
                let mut st = st0;
                let info = update_stress(&model, &mut st, &g, 1.0);
                if info.apex {
                    continue;
                }
                let (gamma, omega) = rate_and_spin(&g);
                let hat = rotate(&rotation_increment(&omega), &st0.stress);
                let el = model.elastic_params();
                let dep = gamma - compliance(el.bulk, el.shear, &(st.stress - hat));
                let dev = deviator(&dep).norm();
                let ratio = dep.trace() / dev;
                let b = coefficient_b(st.dilation, p.beta);
                assert!(
                    (ratio - b).abs() <= 1e-10 * (1.0 + b),
                    "{hname}/{dname}/ψ={:?}: ratio {ratio} vs B(ψ) {b}",
                    psi
                );
                if psi == Some(0.0) {
                    assert!(
                        dep.trace().abs() <= 1e-10 * dev,
                        "{hname}/{dname}: plastic volume change"
                    );
                }
                // deviatoric plastic flow is parallel to s_{n+1}
                let s = deviator(&st.stress);
                let cosang = deviator(&dep).dot(&s) / (dev * s.norm());
                assert!((cosang - 1.0).abs() < 1e-10);
            }
        }
    }
}

#[test]
fn eq_plastic_strain_is_dgamma_times_norm_of_flow() {
    let model = dp_model(DruckerPragerInput {
        hardening_dilation: 1e-6,
        ..Default::default()
    });
    let p = dp_params(&model);
    let (g, _) = rate_and_spin(&directions()[1].1);
    let st0 = confined(&model, 1e5);
    let k = model.tangent_bulk(1.0);
    let trial = st0.stress + trial_increment(k, p.elastic.shear, &g);
    let r = return_map(p, k, &trial, st0.cohesion, st0.friction, st0.dilation);
    assert!(r.plastic && !r.apex);
    let mut st = st0;
    update_stress(&model, &mut st, &g, 1.0);
    let b = coefficient_b(r.dilation, p.beta);
    let expect = r.delta_gamma * (1.0 + b * b / 3.0).sqrt() * (2.0f64 / 3.0).sqrt();
    assert!((st.eq_plastic_strain - expect).abs() <= 1e-13 * expect);
}

/// Tiny deterministic pseudo-random generator for load paths.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

#[test]
fn plastic_work_is_nonnegative_along_random_paths() {
    let d = DruckerPragerInput::default;
    let cases = [
        d(),
        DruckerPragerInput {
            hardening_cohesion: 1e6,
            hardening_friction: 1e-6,
            hardening_dilation: 1e-7,
            ..d()
        },
        DruckerPragerInput {
            hardening_cohesion: -2e5,
            hardening_friction: -1e-7,
            hardening_dilation: -1e-7,
            ..d()
        },
        DruckerPragerInput {
            dilation_angle: 30.0,
            beta: -1.0,
            ..d()
        },
        DruckerPragerInput {
            dilation_angle: 0.0,
            beta: 1.0,
            ..d()
        },
    ];
    for (ci, input) in cases.into_iter().enumerate() {
        let model = dp_model(input);
        let mut rng = Lcg(12345 + ci as u64);
        let mut st = confined(&model, 5e4);
        let mut n_plastic = 0;
        let mut n_apex = 0;
        let p_target = if ci == 4 { 0.0 } else { -5e4 };
        for _ in 0..2000 {
            let r = Matrix3::from_fn(|_, _| 4e-4 * rng.next());
            // volumetric part: noise plus a pull back towards p = −50 kPa
            // (the low target crosses into tension and visits the apex)
            let pull =
                (p_target - mean_stress(&st.stress)) / (3.0 * model.tangent_bulk(1.0)) * 0.05;
            let g = deviator(&r) + Matrix3::identity() * (2e-5 * rng.next() + pull);
            let w0 = st.plastic_work;
            let info = update_stress(&model, &mut st, &g, 1.0);
            let dw = st.plastic_work - w0;
            let scale = 1e-12 * (1.0 + st.stress.norm() * 1e-3);
            assert!(
                dw >= -scale,
                "case {ci}: negative plastic work increment {dw:e}"
            );
            n_plastic += info.plastic as usize;
            n_apex += info.apex as usize;
            if info.plastic {
                assert!(f_rel(&model, &st) <= 1e-10);
            }
            assert!(st.dilation <= st.friction + 1e-12);
        }
        if ci == 4 {
            assert!(n_apex > 0, "case {ci}: the apex was never visited");
        }
        assert!(n_plastic > 200, "case {ci}: only {n_plastic} plastic steps");
        assert!(st.plastic_work > 0.0);
    }
}

#[test]
fn tension_returns_to_the_apex() {
    let model = dp_model(DruckerPragerInput {
        hardening_cohesion: 1e6,
        ..Default::default()
    });
    let p = *dp_params(&model);
    let mut st = SoilState::new(&model);
    let g = sym([[1e-3, 1e-5, 0.0], [1e-5, 1e-3, 0.0], [0.0, 0.0, 1e-3]]);
    let info = update_stress(&model, &mut st, &g, 1.0);
    assert!(info.plastic && info.apex);
    assert!(deviator(&st.stress).norm() <= 1e-12 * st.stress.norm());
    let a = super::drucker_prager::coefficient_a(st.friction, p.beta);
    let b = coefficient_b(st.friction, p.beta);
    let p_apex = a * st.cohesion / b;
    assert!((mean_stress(&st.stress) - p_apex).abs() <= 1e-12 * p_apex);
    assert!(st.cohesion > p.cohesion, "c hardened at the apex");
    assert!(st.plastic_work > 0.0);
    // pure isotropic tension (s_tr = 0) also goes to the apex, without hardening
    let mut st = SoilState::new(&model);
    let info = update_stress(&model, &mut st, &(Matrix3::identity() * 1e-3), 1.0);
    assert!(info.apex);
    assert_eq!(st.cohesion, p.cohesion);
    let p_apex = super::drucker_prager::coefficient_a(p.friction, p.beta) * p.cohesion
        / coefficient_b(p.friction, p.beta);
    assert!((mean_stress(&st.stress) - p_apex).abs() <= 1e-12 * p_apex);
}

#[test]
fn rigid_rotation_through_update_stress_is_objective() {
    let model = dp_model(DruckerPragerInput::default());
    let s0 = sym([[-1e5, 1e4, 2e3], [1e4, -1.2e5, 3e3], [2e3, 3e3, -0.9e5]]);
    let mut st = SoilState::with_stress(&model, s0);
    let n = 200;
    let rot = |t: f64| {
        let (s, c) = t.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    };
    let total = 30f64.to_radians();
    for k in 0..n {
        let f0 = rot(total * k as f64 / n as f64);
        let f1 = rot(total * (k + 1) as f64 / n as f64);
        let g = (f1 - f0) * crate::linalg::inverse(&((f0 + f1) * 0.5)).unwrap();
        let info = update_stress(&model, &mut st, &g, 1.0);
        assert!(!info.plastic);
    }
    let r = rot(total);
    let exact = r * s0 * r.transpose();
    assert!((st.stress - exact).norm() <= 1e-12 * exact.norm());
}

#[test]
fn compaction_stiffens_the_bulk_response() {
    let el = ElasticParams::<f64>::from_young_poisson(E, NU).unwrap();
    let model = SoilModel::elastic(el);
    let mut st = SoilState::new(&model);
    let g = Matrix3::identity() * -1e-6;
    update_stress(&model, &mut st, &g, 0.5);
    let expect = 16.0 * el.bulk * -3e-6;
    assert!((mean_stress(&st.stress) - expect).abs() <= 1e-13 * expect.abs());
    assert_eq!(model.tangent_bulk(0.5), 16.0 * el.bulk);
    let clip = el.bulk * 0.05f64.powi(-4);
    assert!((model.tangent_bulk(0.001) - clip).abs() <= 1e-12 * clip);
    let cp = model.sound_speed(1900.0, 1.0);
    assert!((cp - el.sound_speed(1900.0)).abs() < 1e-12);
    assert!(model.sound_speed(1900.0, 0.5) > cp);
    // and in the Drucker–Prager model, trial and return use the same K_t
    let model = dp_model(DruckerPragerInput::default());
    let mut st = confined(&model, 1e5);
    let info = update_stress(&model, &mut st, &directions()[0].1, 0.5);
    assert!(info.plastic && f_rel(&model, &st) <= 1e-10);
}

#[test]
fn validation_errors_name_the_key() {
    let e = ElasticParams::<f64>::from_young_poisson(E, 0.5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("poisson_ratio") && e.contains("0.5"), "{e}");
    let e = ElasticParams::<f64>::from_young_poisson(-E, NU)
        .unwrap_err()
        .to_string();
    assert!(e.contains("youngs_modulus"), "{e}");
    let e = ElasticParams::<f64>::from_bulk_shear(1e8, -1.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("shear_modulus"), "{e}");
    let el = ElasticParams::<f64>::from_young_poisson(E, NU).unwrap();
    for phi in [0.0, 90.0] {
        let i = DruckerPragerInput {
            friction_angle: phi,
            dilation_angle: 0.0,
            ..Default::default()
        };
        let e = DruckerPragerParams::new(el, &i, Compaction::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("friction_angle"), "{e}");
    }
}

// ---------------------------------------------------------------------------------------
// Triaxial compression: confining σ₃, then axial compression at constant lateral stress.

/// One point of a triaxial curve: axial strain, q = σ_r − σ_a (> 0 in compression), c′.
type Point = (f64, f64, f64);

/// Drives `update_stress`: isotropic confinement `−sc` in one step, then `n` axial strain
/// increments `de_a` (< 0) with the lateral strain solved (secant) so that σ_yy = σ_zz = −sc.
fn triaxial_driver(model: &SoilModel<f64>, sc: f64, de_a: f64, n: usize) -> Vec<Point> {
    let el = *model.elastic_params();
    let mut st = SoilState::new(model);
    let e_iso = -sc / (3.0 * el.bulk);
    let info = update_stress(model, &mut st, &(Matrix3::identity() * e_iso), 1.0);
    assert!(!info.plastic);
    assert!((mean_stress(&st.stress) + sc).abs() < 1e-9 * sc);
    let mut out = Vec::with_capacity(n);
    let mut eps_a = 0.0;
    for _ in 0..n {
        let run = |e: f64| {
            let mut s = st;
            update_stress(
                model,
                &mut s,
                &Matrix3::from_diagonal(&Vector3::new(de_a, e, e)),
                1.0,
            );
            (s, s.stress[(1, 1)] + sc)
        };
        let mut e0 = -NU * de_a;
        let mut e1 = e0 * 1.5;
        let (_, mut r0) = run(e0);
        let (mut s1, mut r1) = run(e1);
        for _ in 0..60 {
            if r1.abs() <= 1e-12 * sc || r1 == r0 {
                break;
            }
            let e2 = e1 - r1 * (e1 - e0) / (r1 - r0);
            e0 = e1;
            r0 = r1;
            e1 = e2;
            (s1, r1) = run(e1);
        }
        assert!(r1.abs() <= 1e-9 * sc, "lateral stress not controlled: {r1}");
        st = s1;
        eps_a += de_a;
        out.push((eps_a, st.stress[(1, 1)] - st.stress[(0, 0)], st.cohesion));
    }
    out
}

/// Independent reference: forward Euler of the continuum elastoplastic tangent (36) in
/// principal stresses, in `sub` sub-steps per driver step, with the elastic–plastic transition
/// located exactly. Only c′ hardens (φ, ψ constant).
#[allow(clippy::too_many_arguments)]
fn triaxial_reference(
    e: f64,
    nu: f64,
    c0: f64,
    phi: f64,
    psi: f64,
    beta: f64,
    hc: f64,
    sc: f64,
    de_a: f64,
    n: usize,
    sub: usize,
) -> Vec<Point> {
    let k = e / (3.0 * (1.0 - 2.0 * nu));
    let mu = e / (2.0 * (1.0 + nu));
    let r6 = 2.0 * 6f64.sqrt();
    let a_phi = r6 * phi.cos() / (3.0 + beta * phi.sin());
    let b_phi = r6 * phi.sin() / (3.0 + beta * phi.sin());
    let b_psi = r6 * psi.sin() / (3.0 + beta * psi.sin());
    let yield_f = |s: &[f64; 3], c: f64| {
        let p = (s[0] + s[1] + s[2]) / 3.0;
        let dev = [s[0] - p, s[1] - p, s[2] - p];
        (dev[0] * dev[0] + dev[1] * dev[1] + dev[2] * dev[2]).sqrt() - (a_phi * c - b_phi * p)
    };
    // stress rate for strain rate (ea, er, er); plastic if `plastic`
    let rate = |s: &[f64; 3], ea: f64, er: f64, plastic: bool| -> ([f64; 3], f64) {
        let de = [ea, er, er];
        let tr = ea + 2.0 * er;
        let mut ds = [0.0; 3];
        for i in 0..3 {
            ds[i] = (k - 2.0 / 3.0 * mu) * tr + 2.0 * mu * de[i];
        }
        if !plastic {
            return (ds, 0.0);
        }
        let p = (s[0] + s[1] + s[2]) / 3.0;
        let dev = [s[0] - p, s[1] - p, s[2] - p];
        let nrm = (dev[0] * dev[0] + dev[1] * dev[1] + dev[2] * dev[2]).sqrt();
        let nh = [dev[0] / nrm, dev[1] / nrm, dev[2] / nrm];
        // ∂f/∂σ : Dᵉ : ε̇ = 2μ n̂:ε̇ + K B(φ) tr ε̇
        let num = 2.0 * mu * (nh[0] * de[0] + nh[1] * de[1] + nh[2] * de[2]) + k * b_phi * tr;
        let chi = 2.0 * mu + k * b_phi * b_psi + hc * a_phi * a_phi;
        // (no loading check here: the lateral solve needs the rate to be linear in er; the
        // caller checks dg > 0 at the solution)
        let dg = num / chi;
        for i in 0..3 {
            ds[i] -= dg * (2.0 * mu * nh[i] + k * b_psi);
        }
        (ds, dg)
    };
    let mut s = [-sc; 3];
    let mut c = c0;
    let mut plastic = false;
    let mut out = Vec::with_capacity(n);
    let h = de_a / sub as f64;
    for step in 0..n {
        for _ in 0..sub {
            // lateral strain so that dσ_r = 0 (linear in er)
            let lateral = |s: &[f64; 3], pl: bool| {
                let (d0, _) = rate(s, h, 0.0, pl);
                let (d1, _) = rate(s, h, 1.0, pl);
                let er = -d0[1] / (d1[1] - d0[1]);
                let (ds, dg) = rate(s, h, er, pl);
                assert!(dg >= 0.0, "unloading in the reference");
                (ds, dg)
            };
            if !plastic {
                let (ds, _) = lateral(&s, false);
                let trial = [s[0] + ds[0], s[1] + ds[1], s[2] + ds[2]];
                let f0 = yield_f(&s, c);
                let f1 = yield_f(&trial, c);
                if f1 <= 0.0 {
                    s = trial;
                    continue;
                }
                // elastic up to the surface (f is linear along this elastic path)
                let alpha = -f0 / (f1 - f0);
                for i in 0..3 {
                    s[i] += alpha * ds[i];
                }
                plastic = true;
                let (ds, dg) = lateral(&s, true);
                for i in 0..3 {
                    s[i] += (1.0 - alpha) * ds[i];
                }
                c += (1.0 - alpha) * dg * hc * a_phi;
            } else {
                let (ds, dg) = lateral(&s, true);
                for i in 0..3 {
                    s[i] += ds[i];
                }
                c += dg * hc * a_phi;
            }
        }
        out.push(((step + 1) as f64 * de_a, s[1] - s[0], c));
    }
    out
}

#[test]
fn triaxial_perfect_plasticity_matches_closed_form_limit() {
    let sc = 1e5;
    for beta in [-1.0, 0.0, 1.0] {
        let input = DruckerPragerInput {
            beta,
            ..Default::default()
        };
        let model = dp_model(input.clone());
        let curve = triaxial_driver(&model, sc, -2e-5, 400);
        let (c, phi) = (input.cohesion, input.friction_angle.to_radians());
        let a = 2.0 * 6f64.sqrt() * phi.cos() / (3.0 + beta * phi.sin());
        let b = 2.0 * 6f64.sqrt() * phi.sin() / (3.0 + beta * phi.sin());
        // ‖s‖ = √(2/3) q, p = −sc − q/3:  √(2/3) q = A c + B (sc + q/3)
        let q_dp = (a * c + b * sc) / ((2.0f64 / 3.0).sqrt() - b / 3.0);
        let (_, q_end, _) = *curve.last().unwrap();
        assert!(
            (q_end - q_dp).abs() <= 1e-9 * q_dp,
            "β = {beta}: q = {q_end}, closed form {q_dp}"
        );
        if beta == -1.0 {
            // β = −1 is the Mohr–Coulomb compression meridian
            let q_mc = 2.0 * (c * phi.cos() + sc * phi.sin()) / (1.0 - phi.sin());
            assert!((q_end - q_mc).abs() <= 1e-9 * q_mc, "MC: {q_end} vs {q_mc}");
        }
        // the curve is elastic (q = 3μ·(−ε_a)·… linear) before, flat after the limit
        let (_, q_mid, _) = curve[300];
        assert!((q_mid - q_dp).abs() <= 1e-9 * q_dp);
    }
}

#[test]
fn triaxial_cohesion_hardening_matches_continuum_reference() {
    let sc = 1e5;
    let input = DruckerPragerInput {
        hardening_cohesion: 5e6,
        beta: -1.0,
        ..Default::default()
    };
    let model = dp_model(input.clone());
    let (n, de_a) = (400, -2e-5);
    let curve = triaxial_driver(&model, sc, de_a, n);
    let reference = triaxial_reference(
        E,
        NU,
        input.cohesion,
        input.friction_angle.to_radians(),
        input.dilation_angle.to_radians(),
        input.beta,
        input.hardening_cohesion,
        sc,
        de_a,
        n,
        50,
    );
    let q_ref_end = reference.last().unwrap().1;
    let mut max_err: f64 = 0.0;
    for (got, want) in curve.iter().zip(&reference) {
        max_err = max_err.max((got.1 - want.1).abs() / q_ref_end);
        assert!(
            (got.2 - want.2).abs() <= 1e-7 * want.2,
            "c: {} vs {}",
            got.2,
            want.2
        );
    }
    assert!(max_err <= 1e-8, "max relative q error {max_err:e}");
    // hardening is really active: c grew, q keeps rising
    let (_, q_end, c_end) = *curve.last().unwrap();
    assert!(c_end > 2.0 * input.cohesion, "c = {c_end}");
    assert!(q_end > curve[n / 2].1 * 1.01);
}

#[test]
fn explicit_eq39_is_exact_only_when_only_cohesion_hardens() {
    use super::drucker_prager::{coefficient_a, hardening_function};
    for (hname, input) in hardening_cases() {
        let model = dp_model(input.clone());
        let p = dp_params(&model);
        let (k, mu) = (p.elastic.bulk, p.elastic.shear);
        for (dname, g) in directions() {
            let (gam, _) = rate_and_spin(&g);
            let st0 = confined(&model, 1e5);
            let trial = st0.stress + trial_increment(k, mu, &gam);
            let r = return_map(p, k, &trial, st0.cohesion, st0.friction, st0.dilation);
            assert!(r.plastic && !r.apex);
            // the paper's explicit update (39)–(41) alone
            let (c, phi, psi) = (st0.cohesion, st0.friction, st0.dilation);
            let (a, b, bpsi) = (
                coefficient_a(phi, p.beta),
                coefficient_b(phi, p.beta),
                coefficient_b(psi, p.beta),
            );
            let s_tr = deviator(&trial);
            let p_tr = mean_stress(&trial);
            let f_tr = s_tr.norm() - (a * c - b * p_tr);
            let dg = f_tr / (2.0 * mu + k * b * bpsi + p.h_c * a * a);
            let sig =
                trial - (Matrix3::identity() * (k * bpsi) + s_tr / s_tr.norm() * (2.0 * mu)) * dg;
            let h = hardening_function(c, phi, psi, p_tr, p.beta);
            let c1 = c + dg * p.h_c * h[0];
            let phi1 = phi + dg * p.h_phi * h[1];
            let f39 = yield_function(&sig, c1, phi1, p.beta).abs() / s_tr.norm();
            let only_c = input.hardening_friction == 0.0 && input.hardening_dilation == 0.0;
            if only_c {
                assert_eq!(r.iterations, 1, "{hname}/{dname}");
                assert!(
                    f39 <= 1e-13,
                    "{hname}/{dname}: (39) should be exact, {f39:e}"
                );
                assert!((r.delta_gamma - dg).abs() <= 1e-13 * dg);
            } else {
                assert!(
                    f39 > 1e-7,
                    "{hname}/{dname}: (39) unexpectedly exact, {f39:e}"
                );
                assert!(
                    r.iterations <= 5,
                    "{hname}/{dname}: {} iterations",
                    r.iterations
                );
            }
        }
    }
}
