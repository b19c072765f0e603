//! FEM-mesh import: the shipped mesh case, `.msh` against `.vtu`, tag
//! selection, mixing mesh and lattice regions, and bad mesh input through the CLI.

use crate::bad_input::expect_error;
use crate::common::*;
use pdsph::{Kind, Simulation};

const L: f64 = 0.03;
const H: f64 = 0.003;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn volume(sim: &Simulation<f64, 3>, kind: Option<Kind>) -> f64 {
    let p = &sim.particles;
    (0..p.len())
        .filter(|&i| kind.is_none_or(|k| p.kind[i] == k))
        .map(|i| p.volume0[i])
        .sum()
}

#[test]
fn shipped_mesh_case_counts_volumes_and_runs() {
    let mut sim = sim::<3>("mesh_block.toml", &[]);
    let p = &sim.particles;
    assert_eq!(p.len(), 1331);
    assert_eq!(p.count(Kind::Gas), 27);
    assert_eq!(p.count(Kind::Soil), 1304);
    // the node volumes sum to the mesh volume; the spacing is the element size everywhere
    let v = volume(&sim, None);
    assert!(rel(v, L * L * L) < 1e-12, "{v}");
    assert!(p.spacing.iter().all(|&s| rel(s, H) < 1e-12));
    // the 27 charge nodes: 8 elements' worth of volume at their own node shares (each node of
    // the 3³ block is interior to the mesh: volume h³)
    let vg = volume(&sim, Some(Kind::Gas));
    assert!(rel(vg, 27.0 * H * H * H) < 1e-12, "{vg}");
    let e0 = sim.summary().internal;
    assert!(rel(e0, 27.0 * H * H * H * 1630.0 * 4.69e6) < 1e-12, "{e0}");
    for _ in 0..5 {
        sim.step().unwrap();
    }
    let p = &sim.particles;
    assert!(p
        .u
        .iter()
        .chain(p.v.iter())
        .all(|v| v.iter().all(|x| x.is_finite())));
    assert!(p.rho.iter().chain(p.e.iter()).all(|x| x.is_finite()));
    let s = sim.summary();
    assert!(s.max_speed > 1.0, "the charge pushes: {}", s.max_speed);
    eprintln!(
        "mesh_block: 5 steps, max speed {:.3e} m/s, internal {:.6e} J",
        s.max_speed, s.internal
    );
}

#[test]
fn vtu_and_msh_give_the_same_particles() {
    let a = sim::<3>("mesh_block.toml", &[]);
    let b = sim::<3>("mesh_block.toml", &["region.0.file=\"meshes/block.vtu\""]);
    let (p, q) = (&a.particles, &b.particles);
    assert_eq!(p.len(), q.len());
    assert_eq!(p.kind, q.kind);
    assert_eq!(p.material, q.material);
    assert_eq!(p.x0, q.x0);
    for i in 0..p.len() {
        assert!(rel(q.volume0[i], p.volume0[i]) < 1e-12);
    }
}

#[test]
fn shared_node_rules_and_tag_selection() {
    // majority (ties to the lowest tag): only the centre node of the charge is TNT
    let s = sim::<3>("mesh_block.toml", &["region.0.shared_nodes=\"majority\""]);
    assert_eq!(s.particles.count(Kind::Gas), 1);
    assert!(rel(volume(&s, None), L * L * L) < 1e-12);
    // physical names as keys
    let s = sim::<3>(
        "mesh_block.toml",
        &["region.0.tags={ soil = \"sand\", tnt = \"tnt\" }"],
    );
    assert_eq!(s.particles.count(Kind::Gas), 27);
    // one material, the soil elements only: every node but the charge's centre, with the
    // volume of the soil elements
    let mut c = case("mesh_block.toml", &[]);
    c.regions[0].tags = None;
    c.regions[0].material = "sand".into();
    c.regions[0].tag = Some(pdsph::case::TagRef::Name("soil".into()));
    c.validate("mesh_block.toml").unwrap();
    let s: Simulation<f64, 3> = Simulation::from_case(&c, "mesh_block.toml").unwrap();
    assert_eq!(s.particles.len(), 1330);
    assert_eq!(s.particles.count(Kind::Gas), 0);
    let v = volume(&s, None);
    assert!(rel(v, L * L * L - 8.0 * H * H * H) < 1e-12, "{v}");
}

#[test]
fn mesh_and_lattice_regions_mix() {
    // the whole mesh as sand, then a lattice charge box of 3³ nodes carving the mesh nodes
    // it covers; scale and offset move the mesh (mm → m is scale = 0.001)
    let mut c = case("mesh_block.toml", &[]);
    c.regions[0].tags = None;
    c.regions[0].material = "sand".into();
    c.regions.push(pdsph::case::RegionSpec::centred_cube(
        "tnt",
        &[0.0, 0.0, 0.0],
        3,
        H,
    ));
    c.validate("mesh_block.toml").unwrap();
    let s: Simulation<f64, 3> = Simulation::from_case(&c, "mesh_block.toml").unwrap();
    let p = &s.particles;
    assert_eq!(p.len(), 1331);
    assert_eq!(p.count(Kind::Gas), 27);
    // the lattice particles have the lattice volume h³; the carved mesh nodes had h³ too
    assert!(rel(volume(&s, None), L * L * L) < 1e-12);
    // scale and offset
    let c = case(
        "mesh_block.toml",
        &["region.0.scale=2.0", "region.0.offset=[1.0, 0.0, 0.0]"],
    );
    let s: Simulation<f64, 3> = Simulation::from_case(&c, "mesh_block.toml").unwrap();
    assert!(rel(volume(&s, None), 8.0 * L * L * L) < 1e-12);
    let xmin = s.particles.x0.iter().map(|x| x[0]).fold(f64::MAX, f64::min);
    assert!((xmin - (1.0 - L)).abs() < 1e-12, "{xmin}");
    assert!(s.particles.spacing.iter().all(|&h| rel(h, 2.0 * H) < 1e-12));
}

fn mesh_case(file: &str, region_extra: &str) -> String {
    format!(
        r#"
version = 1
dimension = 3
[time]
dt = 5e-8
end = 1e-7
[[material]]
name = "sand"
model = "elastic"
density = 1900.0
youngs_modulus = 150e6
poisson_ratio = 0.3
[[region]]
material = "sand"
shape = "mesh"
file = "{file}"
{region_extra}
"#
    )
}

#[test]
fn bad_mesh_input_is_reported() {
    let block = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/meshes/block.msh");
    let good = std::fs::read_to_string(&block).unwrap();
    let dir = scratch("bad-mesh-files");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    // a garbled node coordinate: the case file, the key, the mesh file and the line
    let f = write(
        "garbled.msh",
        &good.replacen("\n-0.015 -0.015 -0.012\n", "\n-0.015 x -0.012\n", 1),
    );
    expect_error(
        "mesh_garbled",
        &mesh_case(&f, ""),
        &[],
        &[
            "region[0].file",
            "garbled.msh",
            "line 1349 ($Nodes)",
            "\"x\"",
        ],
    );
    // truncated
    let f = write("short.msh", &good[..good.len() / 2]);
    expect_error(
        "mesh_truncated",
        &mesh_case(&f, ""),
        &[],
        &[
            "region[0].file",
            "short.msh",
            "$Elements has no $EndElements",
        ],
    );
    // missing
    expect_error(
        "mesh_missing",
        &mesh_case("no/such.msh", ""),
        &[],
        &["region[0].file", "no/such.msh", "cannot read"],
    );
    // a tag the mesh does not have
    let ok = block.display().to_string();
    expect_error(
        "mesh_tag",
        &mesh_case(&ok, "tag = 7"),
        &[],
        &["region[0].tag", "no element", "[1, 2]"],
    );
    expect_error(
        "mesh_name",
        &mesh_case(&ok, "tag = \"rock\""),
        &[],
        &["region[0].tag", "\"rock\"", "physical name", "soil"],
    );
    // lattice keys on a mesh region, mesh keys on a box
    expect_error(
        "mesh_spacing",
        &mesh_case(&ok, "spacing = 0.001"),
        &[],
        &["region[0].spacing", "does not apply to shape = \"mesh\""],
    );
    expect_error(
        "box_file",
        &mesh_case(
            &ok,
            "min = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 1.0]\nspacing = 0.1",
        )
        .replace("shape = \"mesh\"", "shape = \"box\""),
        &[],
        &["region[0].file", "applies to shape = \"mesh\" only"],
    );
    expect_error(
        "mesh_rule",
        &mesh_case(&ok, "shared_nodes = \"most\""),
        &[],
        &["region[0].shared_nodes", "\"majority\""],
    );
    // a 3D mesh in a 2D case
    expect_error(
        "mesh_dim",
        &mesh_case(&ok, "").replace("dimension = 3", "dimension = 2"),
        &[],
        &["region[0].file", "is a 3D mesh, but dimension = 2"],
    );
}

#[test]
fn the_mesh_case_runs_from_the_cli() {
    let (code, err) = crate::bad_input::run_text(
        "mesh_cli",
        &std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/mesh_block.toml"),
        )
        .unwrap()
        .replace(
            "file = \"meshes/block.msh\"",
            &format!(
                "file = {:?}",
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("cases/meshes/block.vtu")
                    .display()
                    .to_string()
            ),
        ),
        &["--set", "time.end=1e-7"],
    );
    assert_eq!(code, 0, "{err}");
}

/// The paper's graded cube two ways: the built-in case's graded lattice (`grading` on a box
/// region, the core's nodes turned into TNT by a `modify` region) and the same mesh as a Gmsh
/// file (`cases/meshes/paper_cube_343.msh`, 27,000 hexahedra, the charge's 216 elements
/// tagged TNT, its surface nodes TNT by `shared_nodes = "highest"`). Both routes give the
/// same particles: positions bitwise, kinds and materials equal, volumes (the mesh's from
/// the hexahedron volumes, the lattice's from products of half intervals) and spacings to
/// 1e-12 relative, and so the same explosive energy.
#[test]
fn graded_lattice_and_the_paper_mesh_give_the_same_particles() {
    let text = pdsph::DEFAULT_CASE_TEXT;
    let head = &text[..text
        .find("# the sand cube")
        .expect("the case's region block")];
    let mesh_text = format!(
        "{head}[[region]]\nshape = \"mesh\"\nfile = \"meshes/paper_cube_343.msh\"\n\
         tags = {{ 1 = \"sand\", 2 = \"tnt\" }}\nshared_nodes = \"highest\"\n"
    );
    let graded = sim::<3>("tnt_cube.toml", &[]);
    let mut mc = pdsph::Case::from_str_with("paper_cube_343 (mesh)", &mesh_text, &[]).unwrap();
    mc.base_dir = Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases"));
    let meshed = Simulation::<f64, 3>::from_case(&mc, "paper_cube_343 (mesh)").unwrap();
    let (a, b) = (&graded.particles, &meshed.particles);
    assert_eq!(a.len(), 29_791);
    assert_eq!(b.len(), 29_791);
    assert_eq!(a.count(Kind::Gas), 343);
    assert_eq!(b.count(Kind::Gas), 343);
    // match by position (both stores are in Morton order of the same positions)
    let key = |p: &pdsph::Particles<f64, 3>, i: usize| {
        [
            p.x0[i][0].to_bits(),
            p.x0[i][1].to_bits(),
            p.x0[i][2].to_bits(),
        ]
    };
    let mut ia: Vec<usize> = (0..a.len()).collect();
    let mut ib: Vec<usize> = (0..b.len()).collect();
    ia.sort_by_key(|&i| key(a, i));
    ib.sort_by_key(|&i| key(b, i));
    let (mut dv, mut ds) = (0.0f64, 0.0f64);
    for (&i, &j) in ia.iter().zip(&ib) {
        assert_eq!(
            key(a, i),
            key(b, j),
            "positions differ: {:?} {:?}",
            a.x0[i],
            b.x0[j]
        );
        assert_eq!(a.kind[i], b.kind[j]);
        assert_eq!(a.material[i], b.material[j]);
        dv = dv.max(rel(a.volume0[i], b.volume0[j]));
        ds = ds.max(rel(a.spacing[i], b.spacing[j]));
    }
    assert!(
        dv < 1e-12 && ds < 1e-12,
        "volume {dv:.2e}, spacing {ds:.2e}"
    );
    let (ea, eb) = (graded.summary().internal, meshed.summary().internal);
    assert!(rel(ea, eb) < 1e-12, "{ea} {eb}");
    // the explosive: the 7³ core nodes with their shares of the adjacent hexahedra,
    // (a + Δx_out)³ = (4 + 26/24 mm)³ of TNT at 1630 kg/m³ and 4.69 MJ/kg
    let side = 0.004 + 0.026 / 24.0;
    assert!(
        rel(ea, side * side * side * 1630.0 * 4.69e6) < 1e-12,
        "{ea}"
    );
    assert!(rel(volume(&graded, None), L * L * L) < 1e-12);
    eprintln!("paper cube: E0 = {ea:.6e} J; mesh vs lattice: volume {dv:.1e}, spacing {ds:.1e}");
}
