//! Bitwise-identical results for the serial backend, 1 thread and 2 threads, and both
//! schedules.

use crate::common::*;

fn final_csv(case: &str, extra: &[&str], tag: &str) -> Vec<u8> {
    let dir = scratch(&format!("det-{}-{tag}", case.replace('/', "_")));
    let csv = dir.join("final.csv");
    let mut args = vec![case, "--final-csv", csv.to_str().unwrap()];
    args.extend_from_slice(extra);
    assert_ok(&run_cli(&args, &dir.join("out")));
    std::fs::read(csv).unwrap()
}

pub fn check_deterministic(case: &str, sets: &[&str]) {
    let mut base: Vec<&str> = Vec::new();
    for s in sets {
        base.push("--set");
        base.push(s);
    }
    let serial = final_csv(case, &[&base[..], &["--serial"]].concat(), "serial");
    let one = final_csv(case, &[&base[..], &["--threads", "1"]].concat(), "t1");
    let two = final_csv(case, &[&base[..], &["--threads", "2"]].concat(), "t2");
    let two_static = final_csv(
        case,
        &[&base[..], &["--threads", "2", "--schedule", "static"]].concat(),
        "t2s",
    );
    let three = final_csv(case, &[&base[..], &["--threads", "3"]].concat(), "t3");
    assert!(serial.len() > 100);
    assert!(serial == one, "serial and 1 thread differ");
    assert!(serial == two, "serial and 2 threads differ");
    assert!(serial == two_static, "dynamic and static schedules differ");
    assert!(serial == three, "serial and 3 threads differ");
}

#[test]
fn sph_gas_ball_is_bitwise_identical_serial_1_2_3_threads() {
    check_deterministic("cases/gas_ball_3d.toml", &["time.end=1e-6"]);
}

#[test]
fn the_periodic_shepard_filter_is_bitwise_identical_serial_1_2_3_threads() {
    check_deterministic(
        "cases/gas_ball_3d.toml",
        &["time.end=1e-6", "sph.shepard_steps=3"],
    );
}

/// The Morton storage order (`neighbour.reorder`, the default) changes only the order of
/// floating-point sums: the `--final-csv` rows (sorted by id) match the generation order's
/// to round-off, column by column.
fn check_reorder_matches_generation_order(case: &str, end: &str) {
    let parse = |b: Vec<u8>| -> Vec<Vec<f64>> {
        String::from_utf8(b)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
            .collect()
    };
    let t = format!("time.end={end}");
    let morton = parse(final_csv(case, &["--set", &t], "morton"));
    let none = parse(final_csv(
        case,
        &["--set", &t, "--set", "neighbour.reorder=\"none\""],
        "none",
    ));
    assert_eq!(morton.len(), none.len());
    assert!(morton.len() > 10);
    let cols = morton[0].len();
    for c in 0..cols {
        let scale = none.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
        for (i, (a, b)) in morton.iter().zip(&none).enumerate() {
            if c < 2 {
                assert_eq!(a[c], b[c], "row {i}: id and kind");
            } else {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-8 * scale,
                    "row {i} column {c}: {} vs {}",
                    a[c],
                    b[c]
                );
            }
        }
    }
}

#[test]
fn morton_order_matches_generation_order_gas_ball() {
    check_reorder_matches_generation_order("cases/gas_ball_3d.toml", "1e-6");
}

#[test]
fn morton_order_matches_generation_order_pd_wave_bar() {
    check_reorder_matches_generation_order("cases/pd_wave_bar_3d.toml", "2e-6");
}

/// `neighbour.families` picks the candidate search of the family build; the families, and so
/// the whole run, are the same for the grid and the R-tree (bitwise: every bond, its order
/// and its geometry).
#[test]
fn family_search_grid_and_rtree_give_the_same_run() {
    let run = |search: &str| {
        let set = format!("neighbour.families=\"{search}\"");
        let mut s = sim::<2>("buried_charge_2d.toml", &[&set, "time.end=5e-7"]);
        let pd = s.pd.as_ref().unwrap();
        let fam = (pd.families.n_bonds(), pd.families.neighbour.clone());
        s.run_until(5e-7, |_| Ok(())).unwrap();
        let bits: Vec<u64> = s
            .particles
            .u
            .iter()
            .flat_map(|u| u.iter().map(|x| x.to_bits()))
            .collect();
        (fam, bits)
    };
    let grid = run("grid");
    let rtree = run("rtree");
    let auto = run("auto");
    assert!(grid.0 .0 > 0);
    assert_eq!(grid, rtree);
    assert_eq!(grid, auto);
}
