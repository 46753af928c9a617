//! Quick versions of the artery's verification checks (`artery-proc verify` runs the full ones).

use artery_proc::material::NeoHookean;
use artery_proc::verify::{self, inflation_pressure};

fn assert_all_pass(name: &str, quick: bool) {
    let rows = verify::run(name, quick).unwrap();
    assert!(!rows.is_empty());
    for r in &rows {
        eprintln!("{}", r.line());
    }
    for r in &rows {
        assert!(r.pass(), "{}", r.line());
    }
}

#[test]
fn lame_thick_cylinder() {
    assert_all_pass("lame", true);
}

#[test]
fn finite_inflation_follows_the_radial_equilibrium_ode() {
    assert_all_pass("inflation", true);
}

#[test]
fn sliding_ends_stay_in_their_planes() {
    assert_all_pass("sliding", true);
}

#[test]
fn prestress_cancels_the_load_displacement() {
    assert_all_pass("prestress", true);
}

#[test]
fn breathing_mode_frequency_and_damping() {
    assert_all_pass("breathing", true);
}

/// The ODE reference itself: small stretch reproduces Lamé; RK4 at 4,000 and 8,000 steps agree
/// to 1e-10.
#[test]
fn inflation_reference_is_converged_and_matches_lame_at_small_stretch() {
    let (a, b, e, nu) = (1.0, 1.25, 1e7, 0.45);
    let m = NeoHookean::from_young_poisson(e, nu).unwrap();
    let p1 = inflation_pressure(&m, a, b, 1.3, 4000);
    let p2 = inflation_pressure(&m, a, b, 1.3, 8000);
    assert!(((p1 - p2) / p2).abs() < 1e-10, "{p1} vs {p2}");
    // Lamé, plane strain: u_r(a) = ((1+ν)/E)((1−2ν) A a + B/a).
    let s = 1.0 + 1e-6;
    let p = inflation_pressure(&m, a, b, s, 2000);
    let big_a = p * a * a / (b * b - a * a);
    let big_b = p * a * a * b * b / (b * b - a * a);
    let ur = (1.0 + nu) / e * ((1.0 - 2.0 * nu) * big_a * a + big_b / a);
    assert!(
        ((ur - (s - 1.0) * a) / ur).abs() < 1e-4,
        "{ur} vs {}",
        (s - 1.0) * a
    );
}

/// The full checks (as `artery-proc verify` runs them).
#[test]
#[ignore = "full verification: minutes; run by `valsalva verify`"]
fn full_checks() {
    for name in verify::CHECKS {
        assert_all_pass(name, false);
    }
}
