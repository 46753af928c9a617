//! The shell solver as a process under the coupler, loaded by a prescribed-pressure stub.

use valsalva_tests::*;

fn run_case(dir: &std::path::Path, text: &str, cmd: &str) -> std::process::Output {
    let case = dir.join("case.toml");
    std::fs::write(&case, text).unwrap();
    let mut c = valsalva();
    c.arg(cmd).arg(&case);
    if cmd == "run" {
        c.arg("--out").arg(dir.join("out")).arg("--quiet");
    }
    c.output().unwrap()
}

/// `cases/shell/balloon.toml`: an eighth of a neo-Hookean balloon under 4000 dyn/cm²
/// (prescribed ramp, damped): the equator settles at the static stretch of
/// p = 2(t/R)μ(λ⁻¹ − λ⁻⁷) (inverted here by bisection on the stable branch) within 1e-4.
#[test]
fn prescribed_pressure_inflates_the_balloon_to_the_static_solution() {
    let dir = scratch("shell-balloon");
    let text = std::fs::read_to_string(repo().join("cases/shell/balloon.toml")).unwrap();
    let o = run_case(&dir, &text, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&dir.join("out"));
    let ux = s["series"]["balloon.equator_ux"].as_array().unwrap();
    let computed = ux.last().unwrap().as_f64().unwrap();
    let (t, r, mu, p) = (0.1, 10.0, 4.225e5, 4000.0);
    let f = |l: f64| 2.0 * t / r * mu * (1.0 / l - l.powi(-7)) - p;
    let (mut lo, mut hi) = (1.0, 7f64.powf(1.0 / 6.0));
    for _ in 0..100 {
        let m = 0.5 * (lo + hi);
        if f(m) < 0.0 {
            lo = m;
        } else {
            hi = m;
        }
    }
    let reference = (lo - 1.0) * r;
    eprintln!("equator u_x {computed} vs {reference}");
    assert!(
        ((computed - reference) / reference).abs() < 1e-4,
        "u_x {computed} vs {reference}"
    );
    assert!(dir.join("out/shell.xdmf").is_file() && dir.join("out/shell.h5").is_file());
}

/// `valsalva check` refuses bad shell parameters with the field named.
#[test]
fn bad_shell_parameters_are_refused_at_check_with_the_field_named() {
    let good = std::fs::read_to_string(repo().join("cases/shell/balloon.toml")).unwrap();
    let dir = scratch("shell-check");
    let o = run_case(&dir, &good, "check");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cases: [(String, &[&str]); 5] = [
        (
            good.replace("edge = \"pole\"", "edge = \"apex\""),
            &["constraint[0].edge", "apex"],
        ),
        (
            good.replace("shear_modulus = 4.225e5", "shear_modulus = -1.0"),
            &["shear_modulus"],
        ),
        (
            good.replace("material = \"neo-hookean\"", "material = \"rubber\""),
            &["material", "rubber"],
        ),
        (
            good.replace("uv = [0.0, 0.0]", "uv = [2.0, 0.0]"),
            &["monitor[0].uv"],
        ),
        (
            good.replace("weights = [\n  1.0,", "weights = [\n  -1.0,"),
            &["patch[0]", "weight"],
        ),
    ];
    for (text, expect) in &cases {
        assert_ne!(text, &good);
        let o = run_case(&dir, text, "check");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "accepted {expect:?}");
        for e in *expect {
            assert!(err.contains(e), "`{e}` missing from: {err}");
        }
    }
}
