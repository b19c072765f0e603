//! Output files: VTK frames read back with the same point count and fields, the series and
//! the CSVs.

use crate::common::*;
use pdsph::io::{read_vtu, FieldData};
use std::process::Command;

#[test]
fn frames_read_back_with_all_fields_and_series_lists_them() {
    let dir = scratch("vtk-sod");
    let csv = dir.join("final.csv");
    let st = run_cli(
        &[
            "cases/sod_1d.toml",
            "--set",
            "time.end=0.01",
            "--set",
            "output.interval=0.005",
            "--final-csv",
            csv.to_str().unwrap(),
        ],
        &dir,
    );
    assert_ok(&st);
    let frames: Vec<_> = std::fs::read_dir(dir.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(frames.len(), 3, "frames at t = 0, 0.005, 0.01");
    let f = read_vtu(&dir.join("frames/frame_000002.vtu")).unwrap();
    assert_eq!(f.points.len(), 1440);
    for name in [
        "id",
        "kind",
        "velocity",
        "displacement",
        "density",
        "pressure",
        "energy",
        "smoothing_length",
    ] {
        assert!(
            f.fields.iter().any(|x| x.name == name),
            "field {name} missing"
        );
    }
    let rho = f.fields.iter().find(|x| x.name == "density").unwrap();
    let FieldData::F64(r) = &rho.data else {
        panic!("density is f64")
    };
    assert!(r.iter().all(|&x| x > 0.0 && x < 1.1));
    assert!((f.time - 0.01).abs() < 1e-9);
    // the final CSV has one row per particle with the same densities
    let csv = std::fs::read_to_string(dir.join("final.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("id,kind,x,y,z,vx,vy,vz,rho,p,e,h"));
    let rows: Vec<_> = lines.collect();
    assert_eq!(rows.len(), 1440);
    let rho0: f64 = rows[0].split(',').nth(8).unwrap().parse().unwrap();
    assert_eq!(rho0, r[0]);
    let pvd = std::fs::read_to_string(dir.join("series.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 3);
    let summary = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    assert_eq!(summary.lines().count(), 4);
    assert!(dir.join("timings.csv").exists());
    // no temporary file left behind
    for e in std::fs::read_dir(&dir).unwrap() {
        let n = e.unwrap().file_name().into_string().unwrap();
        assert!(!n.contains(".tmp-"), "temporary file {n} left");
    }
}

#[test]
fn render_writes_one_png_per_selected_frame() {
    let dir = scratch("render-2d");
    assert_ok(&run_cli(
        &[
            "cases/buried_charge_2d.toml",
            "--set",
            "time.end=2e-6",
            "--set",
            "output.interval=1e-6",
        ],
        &dir,
    ));
    let st = Command::new(bin())
        .arg("render")
        .arg(&dir)
        .args(["--times", "1e-6,2e-6"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let listed: Vec<String> = String::from_utf8_lossy(&st.stdout)
        .lines()
        .map(|l| l.to_string())
        .collect();
    assert_eq!(listed.len(), 2, "{listed:?}");
    for f in &listed {
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR width and height: 1000 × 800
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 1000);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 800);
    }
}
