use super::*;
use crate::verify::pipe;

/// Probes at parametric points on faces, edges and corners that sit on knots give a
/// linear velocity field exactly at the geometry's own point there.
#[test]
fn probes_on_knots_are_exact_for_linear_fields() {
    let mut s =
        FluidSolver::new(pipe(0.5, 1.0, 2, 4), Fluid::BLOOD, Stabilization::default()).unwrap();
    let lin = |x: [f64; 3]| [0.3 - x[2], 2.0 * x[0], 1.0 + x[1] - 0.5 * x[2]];
    s.set_initial(lin, |_| [0.0; 3]).unwrap();
    let mut worst = 0.0f64;
    for patch in [0, 1] {
        let vol = &s.mesh().patches()[patch];
        let mut ws = vol.workspace();
        let (lo, hi) = vol.knots()[2].domain();
        let mid = |a: f64, b: f64| 0.5 * (a + b);
        for xi in [
            [1.0, 0.5, mid(lo, hi)],
            [0.5, 1.0, hi],
            [0.0, 0.0, lo],
            [1.0, 1.0, mid(lo, hi)],
        ] {
            let (x, _) = vol.eval(xi, &mut ws);
            let (u, _) = s.probe_parametric(patch, xi).unwrap();
            let want = lin(x);
            for c in 0..3 {
                worst = worst.max((u[c] - want[c]).abs());
            }
        }
    }
    assert!(worst < 1e-9, "{worst:e}");
}

/// Mass conservation of a generalized-α step at the level the residual is taken at:
/// ∮ u_{n+αf}·n = 0 (the pressure test function 1 annihilates every stabilization term),
/// with a radial wall velocity imposed by coefficients and both ends traction-free.
#[test]
fn a_step_conserves_mass_at_n_plus_alpha_f() {
    let mut s =
        FluidSolver::new(pipe(0.5, 1.0, 2, 4), Fluid::BLOOD, Stabilization::default()).unwrap();
    let wall = s.mesh().boundary_nodes("lumen").unwrap();
    let (x, _) = s.mesh().global_points();
    s.add_traction("inlet", 0.0, 0.5).unwrap();
    s.add_traction("outlet", 0.0, 0.5).unwrap();
    let ga = GenAlpha::from_rho_inf(0.5);
    let af = ga.alpha_f;
    let mut un = s.state().to_vec();
    for step in 0..3 {
        let v = 0.1 * (step + 1) as f64;
        let vals: Vec<[f64; 3]> = wall
            .iter()
            .map(|&a| {
                let want = [v * x[a][0] / 0.5, v * x[a][1] / 0.5, 0.0];
                std::array::from_fn(|c| un[4 * a + c] + (want[c] - un[4 * a + c]) / af)
            })
            .collect();
        s.set_velocity_values(&wall, &vals).unwrap();
        s.step(0.005, ga, &NewtonParams::default()).unwrap();
        let blend: Vec<f64> = un
            .iter()
            .zip(s.state())
            .map(|(a, b)| a + af * (b - a))
            .collect();
        let ends =
            s.flow_rate_of("inlet", &blend).unwrap() + s.flow_rate_of("outlet", &blend).unwrap();
        let side = s.flow_rate_of("lumen", &blend).unwrap();
        // (Gauss quadrature of the rational circle: 3e-7.)
        assert!(
            (side / (v * std::f64::consts::PI) - 1.0).abs() < 1e-6,
            "{side}"
        );
        // Exact up to the Gauss quadrature of the rational geometry (the divergence
        // theorem between volume and face rules): 3e-6 here.
        assert!(
            (ends + side).abs() < 1e-4 * side.abs(),
            "ends {ends}, wall {side}"
        );
        un = s.state().to_vec();
    }
}

/// A coarse pipe (s_shell = 1: the volume terms do not depend on the surface) and a disk of
/// immersed points with tilted normals and nonzero multipliers.
fn tilted_disk() -> (FluidSolver, Immersed) {
    let stab = Stabilization {
        s_shell: 1.0,
        ..Stabilization::default()
    };
    let s = FluidSolver::new(pipe(0.5, 1.0, 2, 2), Fluid::BLOOD, stab).unwrap();
    let mut pts = crate::verify::disk_points(0.4, 0.45, 3, 8, [0.05, -0.02, 0.1]);
    for (k, (n, l)) in pts.n.iter_mut().zip(&mut pts.lambda).enumerate() {
        let t = k as f64;
        let v = [0.4 * (0.7 * t).sin(), 0.3 * (1.3 * t).cos(), 1.0];
        let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        *n = v.map(|c| c / norm);
        *l = 5.0 * (0.9 * t).sin();
    }
    (s, pts)
}

/// The immersed terms' tangent (the two GEMMs per cut element) is the derivative of their
/// residual: K v against central differences of R along v, for tilted normals and nonzero
/// multipliers (with s_shell = 1 the volume terms do not depend on the surface, so the
/// difference with and without it isolates the immersed part).
#[test]
fn immersed_tangent_matches_finite_differences() {
    let (mut s, pts) = tilted_disk();
    let nd = s.num_dofs();
    let up: Vec<f64> = (0..nd).map(|k| 0.3 * (0.37 * k as f64).sin()).collect();
    let v: Vec<f64> = (0..nd).map(|k| (1.1 * k as f64).cos()).collect();
    let eps = 1e-6;
    let shifted =
        |sign: f64| -> Vec<f64> { up.iter().zip(&v).map(|(a, b)| a + sign * eps * b).collect() };
    // (K v, central difference) of the full residual, with or without the surface.
    let measure = |s: &FluidSolver| -> (Vec<f64>, Vec<f64>) {
        let mut k = s.asm.matrix();
        let mut r = vec![0.0; nd];
        s.residual(&Levels::steady(up.clone()), Some(&mut k), &mut r)
            .unwrap();
        let mut kv = vec![0.0; nd];
        k.mul_vec(&v, &mut kv);
        let (mut rp, mut rm) = (vec![0.0; nd], vec![0.0; nd]);
        s.residual(&Levels::steady(shifted(1.0)), None, &mut rp)
            .unwrap();
        s.residual(&Levels::steady(shifted(-1.0)), None, &mut rm)
            .unwrap();
        let fd = rp
            .iter()
            .zip(&rm)
            .map(|(a, b)| (a - b) / (2.0 * eps))
            .collect();
        (kv, fd)
    };
    let (kv0, fd0) = measure(&s);
    assert!(
        s.set_immersed_multipliers(&[0.0]).is_err(),
        "no surface yet"
    );
    let np = pts.x.len();
    assert_eq!(s.set_immersed(pts, false).unwrap(), 0);
    assert!(s.set_immersed_multipliers(&vec![0.0; np + 1]).is_err());
    assert!(s.set_immersed_multipliers(&vec![f64::NAN; np]).is_err());
    let (kv1, fd1) = measure(&s);
    let kv: Vec<f64> = kv1.iter().zip(&kv0).map(|(a, b)| a - b).collect();
    let fd: Vec<f64> = fd1.iter().zip(&fd0).map(|(a, b)| a - b).collect();
    let norm = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
    let diff: Vec<f64> = kv.iter().zip(&fd).map(|(a, b)| a - b).collect();
    assert!(norm(&kv) > 1.0, "the surface contributes: {}", norm(&kv));
    assert!(
        norm(&diff) < 1e-6 * norm(&kv),
        "{} against {}",
        norm(&diff),
        norm(&kv)
    );
}

/// The force the fluid writes for the shell (`immersed_force_of`: G, with F = G − w C u_s on
/// a shell point moving at u_s) is the reaction of the immersed terms in its residual: by the
/// partition of unity the terms' sum over the control points, per velocity component, equals
/// the sum of the point forces F (the momentum the two sides exchange balances), and each F is
/// w (β_N (Δu·n) n + β_T Δu_t + λ n).
#[test]
fn the_force_on_the_shell_balances_the_immersed_terms_of_the_fluid() {
    let (mut s, mut pts) = tilted_disk();
    for (k, u) in pts.u.iter_mut().enumerate() {
        let t = k as f64;
        *u = [0.2 * t.cos(), -0.1, 0.3 * (0.5 * t).sin()];
    }
    let nd = s.num_dofs();
    let up: Vec<f64> = (0..nd).map(|k| 0.3 * (0.37 * k as f64).sin()).collect();
    let lv = Levels::steady(up.clone());
    let mut r0 = vec![0.0; nd];
    s.residual(&lv, None, &mut r0).unwrap();
    let np = pts.x.len();
    let (beta_n, beta_t) = (pts.beta_nor, pts.beta_tan);
    assert!(beta_n > beta_t && beta_t > 0.0);
    assert_eq!(s.set_immersed(pts.clone(), false).unwrap(), 0);
    let mut r1 = vec![0.0; nd];
    s.residual(&lv, None, &mut r1).unwrap();
    let f = s.immersed_force_of(&up);
    assert_eq!(f.len(), np);
    let uf = s.immersed_velocity_of(&up);
    let mut total = [0.0; 3];
    let mut scale = 0.0f64;
    for k in 0..np {
        let n = pts.n[k];
        let du: [f64; 3] = std::array::from_fn(|c| uf[k][c] - pts.u[k][c]);
        let dn: f64 = (0..3).map(|c| du[c] * n[c]).sum();
        let us = pts.u[k];
        let usn: f64 = (0..3).map(|c| us[c] * n[c]).sum();
        for c in 0..3 {
            let expect = pts.w[k]
                * (beta_n * dn * n[c] + beta_t * (du[c] - dn * n[c]) + pts.lambda[k] * n[c]);
            // F = G − w C u_s.
            let fc = f[k][c] - pts.w[k] * (beta_t * us[c] + (beta_n - beta_t) * usn * n[c]);
            assert!(
                (fc - expect).abs() <= 1e-12 * expect.abs().max(1e-3),
                "point {k} component {c}: {fc} against {expect}"
            );
            total[c] += fc;
            scale = scale.max(fc.abs());
        }
    }
    for c in 0..3 {
        let terms: f64 = (0..nd / 4).map(|a| r1[4 * a + c] - r0[4 * a + c]).sum();
        assert!(
            (terms - total[c]).abs() <= 1e-10 * scale * np as f64,
            "component {c}: the fluid's immersed terms sum to {terms}, the shell's forces to {}",
            total[c]
        );
    }
    assert!(scale > 1e-3, "the forces are not trivial: {scale}");
}

/// A coupling iteration's warm start: a step started from the solution of the same step under
/// slightly different data (the previous iteration's) reaches the cold step's solution under
/// the new data to the cold step's accuracy in fewer Newton iterations, from the accepted
/// state.
#[test]
fn a_warm_started_step_matches_the_cold_step_in_fewer_iterations() {
    let mut s =
        FluidSolver::new(pipe(0.5, 2.0, 2, 6), Fluid::BLOOD, Stabilization::default()).unwrap();
    s.set_velocity(&["lumen"], |_| [0.0; 3]).unwrap();
    let inlet = s.add_traction("inlet", 0.0, 0.5).unwrap();
    s.add_traction("outlet", 0.0, 0.5).unwrap();
    let ga = GenAlpha::from_rho_inf(0.5);
    let (dt, p) = (1e-2, 1333.2);
    // A developing flow (about 1 m/s): convection makes the step nonlinear.
    s.set_pressure(inlet, p);
    for _ in 0..3 {
        s.step(dt, ga, &NewtonParams::default()).unwrap();
    }
    let accepted = s.save();
    // The previous coupling iteration: 1 % less pressure.
    s.set_pressure(inlet, 0.99 * p);
    let prev = s.step(dt, ga, &NewtonParams::default()).unwrap();
    let warm = WarmStart {
        x: s.state().to_vec(),
        scale: prev.residuals[0],
    };
    // The cold step under the new data.
    s.restore(&accepted).unwrap();
    s.set_pressure(inlet, p);
    let cold = s.step(dt, ga, &NewtonParams::default()).unwrap();
    let x_cold = s.state().to_vec();
    // The warm one.
    s.restore(&accepted).unwrap();
    s.warm_start(warm).unwrap();
    let hot = s.step(dt, ga, &NewtonParams::default()).unwrap();
    let x_hot = s.state().to_vec();
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let diff: Vec<f64> = x_hot.iter().zip(&x_cold).map(|(a, b)| a - b).collect();
    let rel = norm(&diff) / norm(&x_cold);
    assert!(cold.iterations >= 3, "{cold:?}");
    assert!(
        hot.iterations >= 1 && hot.iterations < cold.iterations,
        "warm {} vs cold {}",
        hot.iterations,
        cold.iterations
    );
    // Both converged to rtol 1e-8 of the predictor residual.
    assert!(
        *hot.residuals.last().unwrap() <= 1e-8 * cold.residuals[0] * 1.5,
        "{hot:?}"
    );
    // (1.7e-11 measured.)
    assert!(rel < 1e-9, "warm vs cold: {rel:e}");
    eprintln!(
        "warm start: {} vs {} Newton iterations, difference {rel:.2e}",
        hot.iterations, cold.iterations
    );
    // A warm start of the wrong length is refused.
    assert!(
        s.warm_start(WarmStart {
            x: vec![0.0; 3],
            scale: 1.0
        })
        .is_err()
    );
}

/// A step taken in halves from the start (`halvings`, as a coupling window that once needed
/// sub-steps takes its later iterations) is the two half steps it stands for, and says so.
#[test]
fn a_step_halved_from_the_start_is_its_two_half_steps() {
    let mut s =
        FluidSolver::new(pipe(0.5, 2.0, 2, 6), Fluid::BLOOD, Stabilization::default()).unwrap();
    s.set_velocity(&["lumen"], |_| [0.0; 3]).unwrap();
    let inlet = s.add_traction("inlet", 0.0, 0.5).unwrap();
    s.add_traction("outlet", 0.0, 0.5).unwrap();
    s.set_pressure(inlet, 1333.2);
    let ga = GenAlpha::from_rho_inf(0.5);
    let dt = 1e-2;
    s.step(dt, ga, &NewtonParams::default()).unwrap();
    let start = s.save();
    let whole = s.step(dt, ga, &NewtonParams::default()).unwrap();
    let x_whole = s.state().to_vec();
    s.restore(&start).unwrap();
    let forced = NewtonParams {
        halvings: 1,
        ..NewtonParams::default()
    };
    let split = s.step(dt, ga, &forced).unwrap();
    let x_split = s.state().to_vec();
    s.restore(&start).unwrap();
    for _ in 0..2 {
        s.step(0.5 * dt, ga, &NewtonParams::default()).unwrap();
    }
    let x_halves = s.state().to_vec();
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let diff = |a: &[f64], b: &[f64]| {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        norm(&d) / norm(b)
    };
    assert_eq!((whole.substeps, whole.halvings()), (0, 0));
    assert_eq!((split.substeps, split.halvings()), (2, 1), "{split:?}");
    // The same two half steps (roundoff), and not the whole step: the time error differs.
    let same = diff(&x_split, &x_halves);
    let other = diff(&x_split, &x_whole);
    assert!(
        same < 1e-12,
        "forced halving against two half steps: {same:e}"
    );
    assert!(
        other > 1e3 * same.max(1e-15),
        "the whole step differs by only {other:e}"
    );
    // The split's depth as the coupling window keeps it.
    let info = |substeps| NewtonInfo {
        substeps,
        ..NewtonInfo::default()
    };
    let depth: Vec<usize> = [0, 2, 3, 4, 5, 8].map(|n| info(n).halvings()).to_vec();
    assert_eq!(depth, [0, 1, 2, 2, 3, 3]);
}

/// A window's later coupling iterations keep the elements its first iteration's points cut
/// (where τ_M is scaled): moving the points into other elements changes their own rows but not
/// the scaled set until the hold is released.
#[test]
fn held_cut_elements_stay_through_a_window() {
    let (mut s, pts) = tilted_disk();
    let cut_of = |s: &FluidSolver| s.immersed.as_ref().expect("set").2.clone();
    s.set_immersed(pts.clone(), false).unwrap();
    let first = cut_of(&s);
    let mut moved = pts.clone();
    for x in &mut moved.x {
        x[2] += 0.5;
    }
    s.hold_cut_elements(true);
    s.set_immersed(moved.clone(), false).unwrap();
    assert_eq!(cut_of(&s), first, "held");
    let rows_moved: Vec<_> = s.immersed.as_ref().unwrap().1.clone();
    s.hold_cut_elements(false);
    s.set_immersed(moved, false).unwrap();
    let second = cut_of(&s);
    assert_ne!(second, first, "the moved points cut other elements");
    // The rows follow the points whether held or not (to round-off: the hints differ).
    let rows = &s.immersed.as_ref().unwrap().1;
    for (a, b) in rows.iter().zip(&rows_moved) {
        let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
        assert!(a.nodes == b.nodes, "the rows follow the points");
        assert!(
            a.values
                .iter()
                .zip(&b.values)
                .all(|(x, y)| (x - y).abs() < 1e-12)
        );
    }
}

/// The energy of Poiseuille flow u = U(1 − r²/a²) e_z in a pipe of radius a and length L:
/// kinetic ½∫ρ|u|² = πρU²a²L/6 and viscous dissipation ∫2μ ε:ε = 2πμU²L (= Δp Q), for the
/// profile's L² projection, converging with the mesh.
#[test]
fn energy_of_poiseuille_flow_matches_the_closed_form() {
    use std::f64::consts::PI;
    let (a, l, u0) = (0.5, 1.0, 20.0);
    let fluid = Fluid::BLOOD;
    let kinetic = PI * fluid.density * u0 * u0 * a * a * l / 6.0;
    let viscous = 2.0 * PI * fluid.viscosity * u0 * u0 * l;
    let mut errors = Vec::new();
    for n in [2, 4] {
        let mut s = FluidSolver::new(pipe(a, l, n, 2), fluid, Stabilization::default()).unwrap();
        s.set_initial(
            |x| [0.0, 0.0, u0 * (1.0 - (x[0] * x[0] + x[1] * x[1]) / (a * a))],
            |_| [0.0; 3],
        )
        .unwrap();
        let (k, d) = s.energy_of(s.state(), s.state()).unwrap();
        let e = (
            ((k - kinetic) / kinetic).abs(),
            ((d - viscous) / viscous).abs(),
        );
        eprintln!(
            "{n} per patch: kinetic {k:.6e} ({:.2e}), viscous {d:.6e} ({:.2e})",
            e.0, e.1
        );
        errors.push(e);
    }
    // Reached: 2.5e-4 / 6.9e-4 at 2 per patch, 8.3e-7 / 1.4e-5 at 4.
    assert!(errors[1].0 < 2.5e-6 && errors[1].1 < 4.3e-5, "{errors:?}");
    assert!(
        errors[1].0 < errors[0].0 && errors[1].1 < errors[0].1,
        "{errors:?}"
    );
}

/// The fastest point beyond a plane, on fields the isoparametric mesh reproduces exactly: with
/// u = (0, 0, c z) and p = k z (coefficients c z_i and k z_i of the control points) in a pipe of
/// length 1 cut into two elements along z, the fastest point beyond z = 0.3 is the highest
/// quadrature point, z = 1/2 + (1 + √(3/5))/4 (3-point Gauss in the upper element), where
/// |u| = c z and p = k z; beyond z = 2 there is none.
#[test]
fn the_fastest_point_beyond_a_plane_is_the_highest_quadrature_point_of_a_linear_flow() {
    let s = FluidSolver::new(pipe(0.5, 1.0, 2, 2), Fluid::BLOOD, Stabilization::default()).unwrap();
    let (c, k) = (30.0, -50.0);
    let (x, _) = s.mesh().global_points();
    let mut up = vec![0.0; 4 * x.len()];
    for (a, xa) in x.iter().enumerate() {
        up[4 * a + 2] = c * xa[2];
        up[4 * a + 3] = k * xa[2];
    }
    let jet = s
        .fastest_point_of(&up, [0.0, 0.0, 0.3], [0.0, 0.0, 1.0])
        .unwrap()
        .expect("points beyond z = 0.3");
    let z = 0.5 + (1.0 + (0.6f64).sqrt()) / 4.0;
    assert!((jet.x[2] - z).abs() < 1e-12, "{jet:?} against z = {z}");
    assert!((jet.speed - c * z).abs() < 1e-10, "{jet:?}");
    assert!((jet.pressure - k * z).abs() < 1e-10, "{jet:?}");
    assert!(
        s.fastest_point_of(&up, [0.0, 0.0, 2.0], [0.0, 0.0, 1.0])
            .unwrap()
            .is_none()
    );
}
