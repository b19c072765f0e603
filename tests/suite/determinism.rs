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
