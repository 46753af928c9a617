//! The immersed (fluid–shell) coupling across processes: fluid-proc and shell-proc under the
//! coupler with the dynamic augmented Lagrangian's multiplier.

use valsalva_tests::assert_verify;

/// `valsalva verify immersed-sealed-disk` (quick: the case's 2 × 8 fluid mesh):
/// `cases/immersed/sealed-disk.toml`, a clamped disk sealing a pipe against 100 dyn/cm²
/// (fluid μ 10 P; disk E 1e7, ν 0.3, h 0.05 cm; β_N/β_T 1e4/1e3), as a user runs it. In the
/// steady state the disk deflects as the shell alone does (`cases/immersed/disk-alone.toml`,
/// within 4e-4 of Kirchhoff) under the jump across it (reached 1.9 %), λ's area mean is that
/// jump (3.6 %), the normal mismatch at the quadrature points is 7.8e-7 cm/s, the leak 6.7 % of
/// the open pipe's Poiseuille flow, with 5.7 block passes per step; the energy balance closes
/// to 2.8e-5 of the inlet's work (of which the stabilization dissipates 72 %: the leak).
#[test]
fn a_clamped_disk_seals_a_pipe_and_carries_the_pressure_jump() {
    assert_verify("immersed-sealed-disk", Some(8));
}

/// `valsalva verify immersed-leaflets-in-channel` (quick: N = 4 and 8 over 0.75 s):
/// `cases/immersed/leaflets-in-channel.toml`, the two flexible leaflets of Kamensky et al. 2015
/// §4.7 in a pulsatile channel flow, as a user runs it. The outflow equals the prescribed inflow
/// to 1.5e-10 of its peak, the leaflets mirror each other to 5e-12, the block iteration takes
/// 3.2–3.6 passes per step, and the tip histories of N = 4 and 8 differ by 0.32 of the largest
/// displacement (guarded; the full check adds N = 16 and asserts that they draw together).
#[test]
fn two_leaflets_in_a_pulsatile_channel_pass_the_flow_and_mirror_each_other() {
    assert_verify("immersed-leaflets-in-channel", Some(10));
}

/// `valsalva verify immersed-valve` (quick: three steps of `cases/immersed/opening-valve-m0.toml`
/// and two of `cases/immersed/closing-valve-m0-deforming.toml`): the valve x* in the rigid M0
/// root under 120 mmHg against p0 + RQ, fluid and shell as processes with the leaflets'
/// extension into the wall; then closing in the deforming root, fluid, artery and shell as
/// three processes, the leaflets held to the wall by the eq. 12 penalty. The flow into the
/// lumen leaves it (through the moving wall too) at every step to the solver's tolerance, the
/// leaflets' bands stay within a small fraction of their thickness of the wall, and the
/// coupling passes stay under their cap; the Gorlin EOA and the lumen's growth are reported.
#[test]
fn the_valve_keeps_the_lumen_mass_balance_and_its_attachment() {
    assert_verify("immersed-valve", Some(7));
}

/// `valsalva check` prints the lengths the run's handshake will give the fields that follow
/// the shell's quadrature points: with n points (`qp_weight`, n values) the fluid's `qp_force`
/// and `qp_fluid_velocity` are 3n and the coupler's multiplier n.
#[test]
fn check_resolves_the_lengths_that_follow_the_shell_quadrature_points() {
    use valsalva_tests::{repo, valsalva};
    let o = valsalva()
        .arg("check")
        .arg(repo().join("cases/immersed/sealed-disk.toml"))
        .output()
        .expect("valsalva");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let len = |participant: &str, field: &str| -> usize {
        let line = text
            .lines()
            .find(|l| l.contains(&format!("participant `{participant}` ok:")))
            .unwrap_or_else(|| panic!("no line for `{participant}` in {text}"));
        let at = line
            .find(&format!(" {field} ("))
            .unwrap_or_else(|| panic!("no length of `{field}` in {line}"));
        let rest = &line[at + field.len() + 3..];
        rest[..rest.find(')').expect("(n)")]
            .parse()
            .expect("a length")
    };
    let n = len("disk", "qp_weight");
    assert!(n > 0);
    assert_eq!(len("fluid", "qp_weight"), n);
    assert_eq!(len("fluid", "qp_force"), 3 * n);
    assert_eq!(len("fluid", "qp_fluid_velocity"), 3 * n);
    assert_eq!(len("fluid", "lambda"), n);
}

/// `valsalva bench valve-step`, fast (one step of the closing valve on the case's own 6 × 8
/// leaflet mesh instead of the paper's 21 × 29): the benchmark's account of the wall time
/// closes — each participant's physics, the coupler's compute, the exchange, the coupler's
/// waiting beyond the physics and the start-up add up to the run's wall time within a few
/// per cent (the parts are measured by different processes), and its step row is the run's
/// own (passes and Newton corrections).
#[test]
fn the_valve_step_benchmark_accounts_for_the_wall_time() {
    use valsalva_tests::{repo, scratch, valsalva};
    let out = scratch("bench-valve-step");
    let o = valsalva()
        .args([
            "bench",
            "valve-step",
            "--case-mesh",
            "--steps",
            "1",
            "--json",
            "--case",
        ])
        .arg(repo().join("cases/immersed/closing-valve-m0.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .expect("valsalva");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value = serde_json::from_str(&text).expect("JSON report");
    assert_eq!(r["leaflet_elements"], serde_json::json!([6, 8]));
    let steps = r["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 1);
    let s = &steps[0];
    let passes = s["passes"].as_u64().expect("passes");
    assert!((2..=12).contains(&passes), "{s}");
    assert!(
        s["fluid_newton"].as_f64().expect("Newton") >= passes as f64,
        "{s}"
    );
    let split = &r["split"];
    let physics: f64 = split["solve"]
        .as_array()
        .expect("solve")
        .iter()
        .map(|p| p[1].as_f64().expect("share"))
        .sum();
    let total = physics
        + ["coupler", "exchange", "waiting", "startup"]
            .iter()
            .map(|k| split[*k].as_f64().expect("share"))
            .sum::<f64>();
    // The participants predict side by side and initialize before the run's clock starts, so
    // the shares may pass 1 a little (1.026 on the paper's mesh over 2 steps).
    assert!(
        (0.95..=1.05).contains(&total),
        "the shares add to {total}: {split}"
    );
    assert!(physics > 0.8, "{split}");
    let _ = std::fs::remove_dir_all(&out);
}

/// `valsalva verify valve-cycle` (quick: the first three steps of `cases/valve/demo.toml`, the
/// README's main job): the valve starting to open under the LV waveform against p0 + RQ, fluid
/// and shell as processes; the lumen's mass balance at every step and the coupling passes.
#[test]
fn the_demo_valve_starts_its_cycle_with_the_lumen_mass_balance() {
    assert_verify("valve-cycle", Some(3));
}
