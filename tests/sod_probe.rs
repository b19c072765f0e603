use pdsph::*;
#[test]
fn probe() {
    for (dx, eta, a) in [
        (1.0 / 1280.0, 1.2, 1.0),
        (1.0 / 1280.0, 1.5, 1.0),
        (1.0 / 1280.0, 1.3, 0.5),
    ] {
        let sets = vec![
            format!("region.0.spacing={dx}"),
            format!("region.1.spacing={}", 8.0 * dx),
            format!("sph.eta={eta}"),
            format!("sph.alpha={a}"),
            "time.dt=1.25e-4".into(),
        ];
        let case = Case::load(std::path::Path::new("cases/sod_1d.toml"), &sets).unwrap();
        let mut sim = Simulation::<f64, 1>::from_case(&case, "sod").unwrap();
        let s0 = sim.summary();
        sim.run_until(0.2, |_| Ok(())).unwrap();
        let s1 = sim.summary();
        let ex = exact::Riemann::new((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4);
        let p = &sim.particles;
        let mut l1 = 0.0;
        let mut n = 0;
        for i in 0..p.len() {
            let x = p.x(i)[0];
            if x.abs() <= 0.5 {
                l1 += (p.rho[i] - ex.sample(x / sim.time).0).abs();
                n += 1;
            }
        }
        eprintln!(
            "dx={dx} eta={eta} a={a} N={} steps={} L1={:.4e} dE={:.3e} p={:.3e} guarded={}",
            p.len(),
            sim.step,
            l1 / n as f64,
            (s1.kinetic + s1.internal) / (s0.kinetic + s0.internal) - 1.0,
            s1.momentum[0],
            sim.guarded
        );
    }
}
