//! The immersed (fluid–shell) coupling across processes: fluid-proc and shell-proc under the
//! coupler with the dynamic augmented Lagrangian's multiplier.

use valsalva_tests::verify_setup;

/// `valsalva verify immersed-sealed-disk` (quick: the case's 2 × 8 fluid mesh):
/// `cases/immersed/sealed-disk.toml`, a clamped disk sealing a pipe against 100 dyn/cm²
/// (fluid μ 10 P; disk E 1e7, ν 0.3, h 0.05 cm; β_N/β_T 1e4/1e3), as a user runs it. In the
/// steady state the disk deflects as the shell alone does (`cases/immersed/disk-alone.toml`,
/// within 4e-4 of Kirchhoff) under the jump across it (reached 1.9 %), λ's area mean is that
/// jump (3.6 %), the normal mismatch at the quadrature points is 7.8e-7 cm/s, the leak 6.7 % of
/// the open pipe's Poiseuille flow, with 5.7 block passes per step.
#[test]
fn a_clamped_disk_seals_a_pipe_and_carries_the_pressure_jump() {
    let name = "immersed-sealed-disk";
    let rows = coupler::verify::check(name, true, &verify_setup(name))
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(
        rows.len(),
        7,
        "the shell alone and six rows of the coupled run"
    );
    for r in &rows {
        eprintln!("{}", r.line());
    }
    for r in &rows {
        assert!(r.pass(), "{}", r.line());
    }
}
