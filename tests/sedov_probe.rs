use pdsph::*;
fn radius<const D: usize>(sim: &Simulation<f64, D>) -> (f64, f64) {
    let p = &sim.particles;
    let nb = 100;
    let rmax = 0.5;
    let mut s = vec![0.0; nb];
    let mut c = vec![0.0; nb];
    for i in 0..p.len() {
        let r = p.x(i).norm();
        let b = ((r / rmax) * nb as f64) as usize;
        if b < nb {
            s[b] += p.rho[i];
            c[b] += 1.0;
        }
    }
    let prof: Vec<f64> = (0..nb)
        .map(|b| if c[b] > 0.0 { s[b] / c[b] } else { 0.0 })
        .collect();
    let (bp, &peak) = prof
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.partial_cmp(b.1).unwrap())
        .unwrap();
    let half = 0.5 * (1.0 + peak);
    let mut rh = 0.0;
    for b in bp..nb - 1 {
        if prof[b] >= half && prof[b + 1] < half {
            let t = (prof[b] - half) / (prof[b] - prof[b + 1]);
            rh = (b as f64 + 0.5 + t) * rmax / nb as f64;
            break;
        }
    }
    ((bp as f64 + 0.5) * rmax / nb as f64, rh)
}
#[test]
fn probe2() {
    let case = Case::load(std::path::Path::new("cases/sedov_2d.toml"), &[]).unwrap();
    let mut sim = Simulation::<f64, 2>::from_case(&case, "s").unwrap();
    let s0 = sim.summary();
    let t0 = std::time::Instant::now();
    sim.run_until(case.time.end, |_| Ok(())).unwrap();
    let s1 = sim.summary();
    let (rp, rh) = radius(&sim);
    eprintln!(
        "{:?} builds={} nlist={}",
        sim.timings,
        sim.neighbour_builds(),
        sim.neighbour_list().len()
    );
    eprintln!(
        "2D steps={} t={} peak r={rp:.4} half r={rh:.4} exact={:.4} dE={:.2e} {:?}",
        sim.step,
        sim.time,
        exact::sedov_radius(2, 1.0, 1.0, sim.time),
        (s1.kinetic + s1.internal) / (s0.kinetic + s0.internal) - 1.0,
        t0.elapsed()
    );
}
#[test]
fn probe3() {
    let case = Case::load(std::path::Path::new("cases/sedov_3d.toml"), &[]).unwrap();
    let mut sim = Simulation::<f64, 3>::from_case(&case, "s").unwrap();
    let s0 = sim.summary();
    let t0 = std::time::Instant::now();
    sim.run_until(case.time.end, |_| Ok(())).unwrap();
    let s1 = sim.summary();
    let (rp, rh) = radius(&sim);
    eprintln!(
        "3D steps={} t={} peak r={rp:.4} half r={rh:.4} exact={:.4} dE={:.2e} {:?}",
        sim.step,
        sim.time,
        exact::sedov_radius(3, 1.0, 1.0, sim.time),
        (s1.kinetic + s1.internal) / (s0.kinetic + s0.internal) - 1.0,
        t0.elapsed()
    );
}
