//! Regression hashes of the shipped cases: the final CSV (`--final-csv`, every particle's
//! state to 17 significant digits) after a fixed number of steps, hashed (FNV-1a, 64 bit),
//! must equal the hash recorded when the results were last meant to change. A change that
//! alters any bit of any particle's state in these runs fails here; one that is meant to
//! change them updates the table, and says why in its commit.
//!
//! Each run is made with one thread, with two, and on the serial backend: all three give
//! the same bits (docs/method.md §8), so all three must match the one recorded hash.

use crate::common::{case, scratch};
use pdsph::run::{run_case, RunOptions};

/// FNV-1a, 64 bit.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// (case file, `--set` overrides, steps, FNV-1a of the final CSV). Recorded with the
/// release binary's `pdsph run CASE --steps N --final-csv F` at 1 and 2 threads and
/// `--serial`, which agree.
const RECORDED: &[(&str, &[&str], u64, u64)] = &[
    ("sod_1d.toml", &[], 30, 0xb3cc_bf0a_3b79_1fec),
    ("buried_charge_2d.toml", &[], 30, 0xbacf_d867_9eaf_b729),
    ("tnt_cube.toml", &[], 10, 0x56ee_1fef_a587_3b0b),
    (
        "tnt_cube.toml",
        &["precision=f32"],
        10,
        0x971d_01dd_fcdf_1cce,
    ),
    ("pd_wave_bar_3d.toml", &[], 30, 0xa22e_1208_275c_6702),
    ("pd_wave_column_3d.toml", &[], 30, 0xc35c_1bfa_7a8d_ceb9),
    ("sedov_2d.toml", &[], 30, 0xb7ae_ad79_5411_4baa),
    ("mesh_block.toml", &[], 30, 0x7d86_695f_59f9_647b),
    ("plane_strain_block_2d.toml", &[], 30, 0x0b17_3a71_3d7d_b7db),
];

#[test]
fn shipped_cases_reproduce_their_recorded_final_state_hashes() {
    let dir = scratch("regression_hashes");
    let mut wrong = Vec::new();
    for (k, &(file, sets, steps, want)) in RECORDED.iter().enumerate() {
        let c = case(file, sets);
        for (mode, threads, serial) in [
            ("1 thread", 1, false),
            ("2 threads", 2, false),
            ("serial", 1, true),
        ] {
            let csv = dir.join(format!("{k}.csv"));
            let opts = RunOptions {
                final_csv: Some(csv.clone()),
                threads: Some(threads),
                serial,
                max_steps: Some(steps),
                ..RunOptions::default()
            };
            run_case(&c, file, &opts, &mut |_| {}).expect("run");
            let got = fnv1a(&std::fs::read(&csv).expect("final CSV"));
            if got != want {
                wrong.push(format!(
                    "{file} {sets:?} {steps} steps, {mode}: {got:016x}, recorded {want:016x}"
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "final-state hashes changed:\n{}",
        wrong.join("\n")
    );
}
