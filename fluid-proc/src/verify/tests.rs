use super::*;

#[test]
fn poiseuille_pressure_drop_and_profile() {
    let r = poiseuille(
        3,
        5,
        100.0,
        PipeOutlet::TractionFree,
        &NewtonParams::default(),
    )
    .unwrap();
    eprintln!("{r:?}");
    let e_dp = (r.pressure_drop / r.pressure_drop_exact - 1.0).abs();
    let e_u = (r.centreline / r.centreline_exact - 1.0).abs();
    assert!(
        e_dp < 5e-3,
        "Δp {} vs {}: {e_dp:e}",
        r.pressure_drop,
        r.pressure_drop_exact
    );
    assert!(
        e_u < 5e-3,
        "u_c {} vs {}: {e_u:e}",
        r.centreline,
        r.centreline_exact
    );
    assert!(
        (r.outflow / r.inflow - 1.0).abs() < 1e-6,
        "mass: {} vs {}",
        r.outflow,
        r.inflow
    );
    assert!(r.newton <= 6, "Newton iterations {}", r.newton);
}

/// 10 mmHg across the disk, held by the multiplier as in a coupled run: the leak stays far
/// below 1 % of the open-pipe flow.
#[test]
fn immersed_disk_holds_10_mmhg_with_multiplier_updates() {
    let d = immersed_disk_transient(3, 10, 10.0 * MMHG, 1e-4, 30, 2e-3).unwrap();
    eprintln!("{d:?}");
    assert!(d.largest_leak < 1e-2 * d.open, "{d:?}");
    assert!(d.newton <= 2 * d.steps, "{d:?}");
}

/// Backflow stabilization keeps a flow reversal at the outlet stable; without it the run
/// blows up.
#[test]
fn backflow_diverges_without_stabilization_only() {
    let checks = backflow_check(true).unwrap();
    for c in &checks {
        eprintln!("{c:?}");
    }
    assert!(checks.iter().all(|c| c.pass()), "{checks:?}");
}

/// Pulsatile pipe flow from rest at Δt = 0.1 s: every step completes (failing ones halved),
/// conserving mass and agreeing with Δt = 0.025 s within 6 %.
#[test]
fn large_time_steps_complete_and_agree_with_small_ones() {
    let rows = large_step_check(true).unwrap();
    for r in &rows {
        eprintln!("{}", r.line());
    }
    assert!(rows.iter().all(|r| r.pass()), "{rows:#?}");
}

/// With an outlet Poiseuille flow satisfies, the end effect of the traction-free outlet
/// is gone: every unit slab's mean ∂p/∂z is within DOLFINx's pressure-drop error at
/// 39,000 unknowns (3.7e-4) on 3,808 unknowns.
#[test]
fn poiseuille_with_a_parallel_outlet_has_no_end_effect() {
    let r = poiseuille(4, 5, 100.0, PipeOutlet::Parallel, &NewtonParams::default()).unwrap();
    eprintln!("{r:?}");
    assert!(r.slab_error < 3.7e-4, "{r:?}");
    assert!(
        (r.pressure_drop / r.pressure_drop_exact - 1.0).abs() < 3.7e-4,
        "{r:?}"
    );
    assert!((r.outflow / r.inflow - 1.0).abs() < 1e-6, "{r:?}");
}

#[test]
fn resistance_outlet_flow_and_quadratic_newton() {
    let r = resistance(3, 10, 2.0, 20.0, &NewtonParams::default()).unwrap();
    assert!((r.flow / r.flow_exact - 1.0).abs() < 1e-2, "{r:?}");
    assert!(r.newton <= 6, "{r:?}");
    // The same with sparse LU and the Woodbury identity for the outlet's rank-one term.
    let direct = NewtonParams {
        linear: crate::solver::LinearSolver::Direct,
        ..NewtonParams::default()
    };
    let d = resistance(3, 10, 2.0, 20.0, &direct).unwrap();
    assert!((d.flow / r.flow - 1.0).abs() < 1e-7, "{d:?} vs {r:?}");
    assert!(d.newton <= 6, "{d:?}");
}

#[test]
fn windkessel_matches_the_closed_form_response() {
    let e = windkessel(200, 20, 1.0);
    assert!(e < 5e-3, "{e:e}");
    // Second order at αf = 1/2: halving Δt quarters the error (the transient is gone).
    let e2 = windkessel(400, 20, 1.0);
    assert!(e / e2 > 3.5, "{e:e} → {e2:e}");
}

#[test]
fn immersed_disk_blocks_the_pipe_and_drags_the_fluid() {
    let d = immersed_disk(4, 10, 10.0).unwrap();
    eprintln!("{d:?}");
    assert!(d.blocked.abs() < 1e-2 * d.open, "{d:?}");
    assert!((d.dragged.0 / d.dragged.1 - 1.0).abs() < 1e-2, "{d:?}");
}

/// The band of `shell_band`: the steady penalty-only leak past the disk is the pressure
/// stabilization's flux through the elements next to it (module docs of `vms`), so scaling
/// τ_M by s_band = 0.1 in a band one element (0.5 cm) either side of the disk, not only in
/// the elements it cuts, must cut that leak, by the factor it reaches here (see the
/// assertion), and still drag the fluid with a moving disk. (Steady, τ_M is the viscous
/// one here; in a time step the band's effect is larger.)
#[test]
fn a_band_around_the_disk_cuts_the_stabilizations_leak() {
    use crate::vms::Stabilization;
    let cut = immersed_disk(3, 10, 10.0).unwrap();
    let band = immersed_disk_with(
        3,
        10,
        10.0,
        Stabilization {
            shell_band: 0.5,
            s_band: 0.1,
            ..Stabilization::default()
        },
    )
    .unwrap();
    let (a, b) = (cut.blocked / cut.open, band.blocked / band.open);
    eprintln!(
        "leak / open flow: cut elements {a:.3e}, with the band {b:.3e}: {:.1}×",
        a / b
    );
    // 1.26× here (on the valve closing, coupled, 60 ms: 125 → 42.5 mL/s, README).
    assert!(a / b > 1.2, "{a} {b}");
    assert!(
        (band.dragged.0 / band.dragged.1 - 1.0).abs() < 1e-2,
        "{band:?}"
    );
}

#[test]
fn schafer_turek_drag_and_pressure_drop_on_the_coarse_mesh() {
    let rows = run("schafer-turek", true).unwrap();
    for r in &rows {
        eprintln!("{r:?}");
    }
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r.pass()), "{rows:#?}");
    // The drag lies within 1 % of Braack & Richter's 6.18533 already here.
    assert!(
        (rows[0].computed / 6.18533 - 1.0).abs() < 1e-2,
        "{:?}",
        rows[0]
    );
}

#[test]
fn uniform_flow_stays_uniform_on_a_moving_mesh() {
    let (du, dp) = uniform_on_moving_mesh(2, 5).unwrap();
    assert!(du < 1e-10 && dp < 1e-10, "{du:e} {dp:e}");
}

#[test]
fn womersley_on_a_moving_mesh_matches_the_fixed_mesh() {
    let fixed = womersley_on(3, 32, 1, 0.0).unwrap();
    let moving = womersley_on(3, 32, 1, 0.1).unwrap();
    eprintln!("fixed {fixed:?}\nmoving {moving:?}");
    let (e_fixed, e_moving) = (fixed.complex_error(), moving.complex_distance(&fixed));
    assert!(
        e_moving <= e_fixed,
        "{e_moving:e} vs {e_fixed:e}: {fixed:?} {moving:?}"
    );
}

#[test]
fn bessel_j0_matches_tables() {
    // Real axis: J₀(2.404825557695773) = 0 (first zero), J₀(1) = 0.7651976865579666.
    assert!(bessel_j0((2.404825557695773, 0.0)).0.abs() < 1e-14);
    assert!((bessel_j0((1.0, 0.0)).0 - 0.765_197_686_557_966_6).abs() < 1e-15);
    // Imaginary axis: J₀(i x) = I₀(x), I₀(8) = 427.5641157218047.
    let i0 = bessel_j0((0.0, 8.0));
    assert!(
        (i0.0 / 427.564_115_721_804_7 - 1.0).abs() < 1e-13 && i0.1.abs() < 1e-10,
        "{i0:?}"
    );
}

#[test]
fn womersley_amplitude_and_phase() {
    let r = womersley(3, 32, 1).unwrap();
    eprintln!("{r:?}");
    assert!(
        (r.amplitude.0 / r.amplitude.1 - 1.0).abs() < 2e-2,
        "{:?}",
        r.amplitude
    );
    assert!((r.phase.0 - r.phase.1).abs() < 3.0, "{:?}", r.phase);
}
