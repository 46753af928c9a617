//! The immersed (fluid–shell) coupling across processes: fluid-proc and shell-proc under the
//! coupler with the dynamic augmented Lagrangian's multiplier.

use valsalva_tests::*;

fn last(s: &serde_json::Value, key: &str) -> f64 {
    s["series"][key]
        .as_array()
        .unwrap_or_else(|| panic!("no series `{key}`"))
        .last()
        .and_then(|v| v.as_f64())
        .unwrap_or_else(|| panic!("`{key}` is empty"))
}

/// `cases/immersed/sealed-disk.toml`: a clamped disk seals a pipe against 100 dyn/cm²
/// (fluid μ 10 P; disk E 1e7, ν 0.3, h 0.05 cm; β_N/β_T 1e4/1e3). In the steady state:
/// - the disk carries the pressure jump the fluid shows across it: its centre deflection is the
///   shell alone's (`cases/immersed/disk-alone.toml`, 8.535e-4 cm at 100 dyn/cm², Kirchhoff's
///   8.531e-4) scaled to that jump, within 3 % (measured 1.9 %), and the area mean of λ is the
///   jump within 5 % (measured 3.6 %);
/// - the normal velocity mismatch at the quadrature points is driven to zero by λ (below
///   1e-5 cm/s; measured 7.8e-7);
/// - the flow leaking past the disk on this coarse mesh (2 × 8 elements) is below 8 % of the
///   open pipe's Poiseuille flow at the same Δp, 0.1227 cm³/s (measured 6.7 %: the pressure
///   stabilization's flux across the cut elements; 4.9 % on 3 × 16);
/// - the IQN-ILS-accelerated block iteration takes at most 8 passes per step on average
///   (measured 5.7).
#[test]
fn a_clamped_disk_seals_a_pipe_and_carries_the_pressure_jump() {
    let dir = scratch("sealed-disk");
    let text = std::fs::read_to_string(repo().join("cases/immersed/sealed-disk.toml")).unwrap();
    let o = run_case(&dir, &text, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&dir.join("out"));
    let alone_dir = scratch("disk-alone");
    let alone = std::fs::read_to_string(repo().join("cases/immersed/disk-alone.toml")).unwrap();
    let o = run_case(&alone_dir, &alone, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w100 = last(&summary(&alone_dir.join("out")), "disk.centre_uz");
    let (e, nu, h, a) = (1e7, 0.3, 0.05, 0.5);
    let d = e * h * h * h / (12.0 * (1.0 - nu * nu));
    let kirchhoff = 100.0 * a * a * a * a / (64.0 * d);
    assert!(
        ((w100 - kirchhoff) / kirchhoff).abs() < 2e-3,
        "shell alone {w100:e} against Kirchhoff {kirchhoff:e}"
    );
    let jump = last(&s, "fluid.upstream_pressure") - last(&s, "fluid.downstream_pressure");
    let uz = last(&s, "disk.centre_uz");
    let lambda = last(&s, "coupler.lambda_mean");
    let leak = last(&s, "fluid.outlet_flow_rate");
    let mismatch = last(&s, "coupler.normal_mismatch_max");
    let poiseuille = std::f64::consts::PI * a.powi(4) * 100.0 / (8.0 * 10.0 * 2.0);
    let iterations = s["mean_iterations"].as_f64().expect("mean_iterations");
    eprintln!(
        "sealed disk: jump {jump:.3} dyn/cm², λ area mean {lambda:.3}, centre {uz:.4e} cm \
         (shell alone at the jump {:.4e}), leak {leak:.3e} cm³/s = {:.2} % of {poiseuille:.4}, \
         mismatch {mismatch:.2e} cm/s, {iterations} block passes per step",
        w100 * jump / 100.0,
        100.0 * leak / poiseuille
    );
    assert!(jump > 85.0 && jump < 100.0, "jump {jump}");
    let expect = w100 * jump / 100.0;
    assert!(
        ((uz - expect) / expect).abs() < 0.03,
        "centre {uz:e} against {expect:e}"
    );
    assert!(
        ((lambda - jump) / jump).abs() < 0.05,
        "λ {lambda} against {jump}"
    );
    assert!(mismatch < 1e-5, "normal mismatch {mismatch:e}");
    assert!(leak > 0.0 && leak < 0.08 * poiseuille, "leak {leak:e}");
    assert!(iterations <= 8.0, "{iterations} block passes per step");
}
