//! The typed boundary of a case: choices read into enums, materials resolved into typed
//! models, and the messages of values that are not allowed.

use super::model::resolve_material;
use super::*;
use crate::material::soil::BondFailure;
use crate::material::SoilModel;
use crate::pd::influence::Influence;
use crate::sim::Material;

const BASE: &str = r#"
version = 1
dimension = 2
[time]
dt = 1e-7
end = 1e-6
[[material]]
name = "sand"
model = "drucker_prager"
density = 1900.0
youngs_modulus = 1.5e8
poisson_ratio = 0.3
cohesion = 7e3
friction_angle = 35.0
dilation_angle = 4.0
beta = -0.5
hardening_cohesion = 1e5
hardening_friction = 2e-6
hardening_dilation = 3e-7
compaction_exponent = 3.0
compaction_j_min = 0.1
energy_release_rate = 12.5
horizon_factor = 2.5
influence = "linear"
[[material]]
name = "tnt"
model = "ideal_gas"
density = 1630.0
gamma = 1.3
energy = 4.69e6
[[region]]
material = "sand"
shape = "box"
min = [0.0, 0.0]
max = [0.01, 0.01]
spacing = 0.001
[[region]]
material = "tnt"
shape = "sphere"
center = [0.005, 0.005]
radius = 0.002
mode = "modify"
"#;

fn parse(text: &str, sets: &[&str]) -> Result<Case> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Case::from_str_with("typed.toml", text, &sets)
}

fn error(text: &str, sets: &[&str]) -> String {
    parse(text, sets).unwrap_err().to_string()
}

#[test]
fn choices_are_read_into_their_enums() {
    let c = parse(
        BASE,
        &[
            "precision=\"f32\"",
            "coupling=\"paper\"",
            "parallel.layers=\"deep\"",
        ],
    )
    .unwrap();
    assert_eq!(c.precision, Precision::F32);
    assert_eq!(c.coupling, Coupling::Paper);
    assert_eq!(c.parallel.layers, Some(Layers::Deep));
    assert_eq!(c.materials[0].model, Model::DruckerPrager);
    assert_eq!(c.materials[0].influence, Some(Influence::Linear));
    assert_eq!(c.materials[1].model, Model::IdealGas);
    assert_eq!(c.regions[0].shape, ShapeKind::Box);
    assert_eq!(c.regions[1].shape, ShapeKind::Sphere);
    assert_eq!(c.regions[1].mode, Some(RegionMode::Modify));
    // the defaults
    let d = parse(BASE, &[]).unwrap();
    assert_eq!((d.precision, d.coupling), (Precision::F64, Coupling::Pair));
    // written back with the file's spellings, and read back to the same values
    let text = crate::provenance::case_toml(&c).unwrap();
    for line in [
        "precision = \"f32\"",
        "coupling = \"paper\"",
        "model = \"drucker_prager\"",
        "influence = \"linear\"",
        "mode = \"modify\"",
        "layers = \"deep\"",
    ] {
        assert!(text.contains(line), "{line:?} not in\n{text}");
    }
    let back = parse(&text, &[]).unwrap();
    assert_eq!(crate::provenance::case_toml(&back).unwrap(), text);
}

#[test]
fn a_drucker_prager_soil_resolves_to_its_typed_model_exactly() {
    let c = parse(BASE, &[]).unwrap();
    let Material::Soil(s) = resolve_material::<f64>("typed.toml", 0, &c.materials[0], 2).unwrap()
    else {
        panic!("a soil material")
    };
    let SoilModel::DruckerPrager(p) = s.model else {
        panic!("the Drucker–Prager model, got {:?}", s.model)
    };
    let (e, nu) = (1.5e8f64, 0.3f64);
    assert_eq!(p.elastic.bulk, e / (3.0 * (1.0 - 2.0 * nu)));
    assert_eq!(p.elastic.shear, e / (2.0 * (1.0 + nu)));
    assert_eq!(p.cohesion, 7e3);
    assert_eq!(p.friction, 35f64.to_radians());
    assert_eq!(p.dilation, 4f64.to_radians());
    assert_eq!(p.beta, -0.5);
    assert_eq!((p.h_c, p.h_phi, p.h_psi), (1e5, 2e-6, 3e-7));
    // K_t(J) = K₀ J⁻ⁿ with n = 3, frozen below j_min = 0.1
    let k0 = p.elastic.bulk;
    assert_eq!(p.compaction.tangent_bulk(k0, 0.5), k0 * 0.5f64.powf(-3.0));
    assert_eq!(p.compaction.tangent_bulk(k0, 0.01), k0 * 0.1f64.powf(-3.0));
    assert_eq!(s.failure, BondFailure::EnergyReleaseRate(12.5));
    assert_eq!(s.influence, Influence::Linear);
    assert_eq!(s.horizon_factor, 2.5);
    assert_eq!((s.youngs_modulus, s.poisson_ratio), (e, nu));
    // the defaults of the keys not given
    assert_eq!(
        (s.viscosity_quadratic, s.viscosity_linear, s.stabilisation),
        (1.5, 0.06, 0.0)
    );
    assert_eq!(s.initial_stress, [0.0; 6]);
    // in f32 every parameter is the f64 value rounded once
    let Material::Soil(s32) = resolve_material::<f32>("typed.toml", 0, &c.materials[0], 2).unwrap()
    else {
        panic!("a soil material")
    };
    let SoilModel::DruckerPrager(p32) = s32.model else {
        panic!("the Drucker–Prager model")
    };
    assert_eq!(p32.friction, 35f64.to_radians() as f32);
    assert_eq!(p32.elastic.bulk, (e / (3.0 * (1.0 - 2.0 * nu))) as f32);
}

#[test]
fn an_elastic_soil_and_a_gas_resolve_to_their_variants() {
    let text = BASE
        .replace("model = \"drucker_prager\"", "model = \"elastic\"")
        .replace("energy_release_rate = 12.5", "critical_stretch = 0.04");
    let c = parse(&text, &["material.0.compaction_exponent=0.0"]).unwrap();
    let Material::Soil(s) = resolve_material::<f64>("typed.toml", 0, &c.materials[0], 2).unwrap()
    else {
        panic!("a soil material")
    };
    let SoilModel::Elastic {
        elastic,
        compaction,
    } = s.model
    else {
        panic!("the elastic model, got {:?}", s.model)
    };
    assert_eq!(elastic.bulk, 1.5e8 / (3.0 * (1.0 - 2.0 * 0.3)));
    // compaction off: K_t = K₀ at any J
    assert_eq!(compaction.tangent_bulk(elastic.bulk, 0.2), elastic.bulk);
    assert_eq!(s.failure, BondFailure::CriticalStretch(0.04));
    let Material::Gas { name, eos } =
        resolve_material::<f64>("typed.toml", 1, &c.materials[1], 2).unwrap()
    else {
        panic!("a gas material")
    };
    assert_eq!(name, "tnt");
    // p = (γ − 1) ρ e with γ = 1.3
    assert_eq!(eos.pressure(2.0, 5.0), (1.3 - 1.0) * 2.0 * 5.0);
}

#[test]
fn an_unknown_choice_names_the_file_the_key_and_the_allowed_values() {
    for (set, key, value, allowed) in [
        (
            "material.0.model=\"mie_gruneisen\"",
            "material[0].model",
            "\"mie_gruneisen\"",
            "must be \"ideal_gas\", \"elastic\", \"drucker_prager\" or \"jwl\"",
        ),
        (
            "precision=\"f16\"",
            "precision",
            "\"f16\"",
            "must be \"f32\" or \"f64\"",
        ),
        (
            "coupling=\"both\"",
            "coupling",
            "\"both\"",
            "must be \"pair\" or \"paper\"",
        ),
        (
            "region.1.mode=\"carve\"",
            "region[1].mode",
            "\"carve\"",
            "must be \"fill\" or \"modify\"",
        ),
        (
            "region.1.shape=\"torus\"",
            "region[1].shape",
            "\"torus\"",
            "must be \"box\", \"sphere\", \"cylinder\" or \"mesh\"",
        ),
        (
            "material.0.influence=\"gauss\"",
            "material[0].influence",
            "\"gauss\"",
            "must be \"constant\", \"linear\" or \"inverse\"",
        ),
        (
            "parallel.layers=\"wide\"",
            "parallel.layers",
            "\"wide\"",
            "must be \"thin\" or \"deep\"",
        ),
    ] {
        let e = error(BASE, &[set]);
        assert_eq!(e, format!("typed.toml: {key} = {value} {allowed}"), "{set}");
    }
}

#[test]
fn other_errors_of_an_entry_name_its_index() {
    let e = error(BASE, &["region.1.radius=\"big\""]);
    assert!(e.starts_with("typed.toml: "), "{e}");
    assert!(e.contains("region[1].radius"), "{e}");
    let e = error(BASE, &["material.1.colour=1"]);
    assert!(e.contains("material[1]") && e.contains("colour"), "{e}");
}

#[test]
fn the_dispatch_picks_the_precision_and_the_dimension() {
    for (d, p) in [
        (1, "f32"),
        (1, "f64"),
        (2, "f32"),
        (2, "f64"),
        (3, "f32"),
        (3, "f64"),
    ] {
        let mut c = Case::new(d, 1e-6, 1e-5);
        c.precision = if p == "f32" {
            Precision::F32
        } else {
            Precision::F64
        };
        let (name, dim) = crate::dispatch_case!(c, |T, D| (<T as crate::Real>::NAME, D));
        assert_eq!((name, dim), (p, d));
    }
}
