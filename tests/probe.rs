use pdsph::*;
fn r<const D: usize>(sim: &Simulation<f64, D>) -> f64 {
    let p = &sim.particles;
    let (nb, rmax) = (100, 0.5);
    let mut s = vec![0.0; nb];
    let mut c = vec![0.0; nb];
    for i in 0..p.len() {
        let b = (p.x(i).norm() / rmax * nb as f64) as usize;
        if b < nb {
            s[b] += p.rho[i];
            c[b] += 1.0;
        }
    }
    let prof: Vec<f64> = (0..nb)
        .map(|b| if c[b] > 0.0 { s[b] / c[b] } else { 0.0 })
        .collect();
    let bp = (0..nb)
        .max_by(|&a, &b| prof[a].partial_cmp(&prof[b]).unwrap())
        .unwrap();
    (bp as f64 + 0.5) * rmax / nb as f64
}
#[test]
fn p3() {
    for sets in [
        vec![
            "sph.corrected_gradient=false",
            "region.0.spacing=0.03333333333333333",
        ],
        vec![
            "region.0.spacing=0.03333333333333333",
            "sph.alpha=0.5",
            "sph.beta=1.0",
        ],
    ] {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let case = Case::load(std::path::Path::new("cases/sedov_3d.toml"), &sets).unwrap();
        let mut sim = Simulation::<f64, 3>::from_case(&case, "s").unwrap();
        sim.run_until(0.05, |_| Ok(())).unwrap();
        eprintln!(
            "{sets:?} R={:.4} exact={:.4}",
            r(&sim),
            exact::sedov_radius(3, 1.0, 1.0, sim.time)
        );
    }
}
