//! Times the VTK frame write of the uniform TNT cube after N steps with each compression
//! (`cargo run --release --example frame_write -- N`).
fn main() {
    let c = pdsph::Case::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/tnt_cube_uniform.toml"),
        &[],
    )
    .unwrap();
    let mut sim = pdsph::session::DynSimulation::from_case(&c, "tnt").unwrap();
    // a frame of the running blast (its fields compress less than the initial state's)
    let steps: u64 = std::env::args().nth(1).map_or(0, |s| s.parse().unwrap());
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let dir = std::env::temp_dir().join("pdsph-frame-write");
    std::fs::create_dir_all(&dir).unwrap();
    use pdsph::io::Compression;
    for compression in [Compression::Zlib, Compression::Lz4, Compression::None] {
        let path = dir.join(format!("f_{compression:?}.vtu"));
        let mut t = Vec::new();
        for _ in 0..7 {
            let s = std::time::Instant::now();
            let fr = sim.frame();
            let copy = s.elapsed().as_secs_f64();
            pdsph::io::write_vtu(&path, &fr, false, compression).unwrap();
            t.push((copy, s.elapsed().as_secs_f64()));
        }
        t.sort_by(|a, b| a.1.total_cmp(&b.1));
        let size = std::fs::metadata(&path).unwrap().len();
        println!(
            "{compression:?}: {} particles: frame copy {:.1} ms, copy + encode + write {:.1} ms \
             (median of 7, range {:.1}-{:.1}), {:.2} MB",
            sim.len(),
            1e3 * t[3].0,
            1e3 * t[3].1,
            1e3 * t[0].1,
            1e3 * t[6].1,
            size as f64 / 1e6
        );
    }
}
