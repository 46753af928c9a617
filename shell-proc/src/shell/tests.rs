use super::*;
use crate::contact::ContactParams;
use crate::material::Material;
use crate::verify::{arc, refine, segment};

fn curved_shell(material: Material, n: usize) -> Shell {
    // A perturbed rational cylinder section, cubic: a generic curved patch.
    let a = arc(2.0, 1.2);
    let line = segment(1.5);
    let s = NurbsSurface::tensor(&a, &line, |c, z| [c[0], c[1], z[0]]).unwrap();
    let s = refine(s, 3, n, n);
    let pts: Vec<V3> = s
        .points()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            [
                p[0] + 0.03 * (i as f64).sin(),
                p[1],
                p[2] + 0.02 * (1.7 * i as f64).cos(),
            ]
        })
        .collect();
    let (ku, kv) = s.knot_vectors();
    let s = NurbsSurface::new(ku.clone(), kv.clone(), pts, s.weights().to_vec()).unwrap();
    Shell::new(
        vec![Patch {
            name: "p".into(),
            surface: s,
            edges: BTreeMap::new(),
        }],
        Section::new(material, 0.05, 3),
        1.0,
        0.0,
        &[Constraint::Clamped {
            patch: "p".into(),
            edge: "u0".into(),
        }],
    )
    .unwrap()
}

/// K(u) δ against central differences (r(u + hδ) − r(u − hδ))/2h, every row within
/// `tol` × max |K δ|; the shell must have no ties (unknowns = node components).
fn assert_tangent_matches_fd(
    shell: &mut Shell,
    u: &[f64],
    dir: &[f64],
    loads: &Loads,
    h: f64,
    tol: f64,
) {
    let n = u.len();
    assert_eq!(shell.num_dofs(), n, "no ties: unknown space = node space");
    let k = shell.tangent(u, loads).unwrap().clone();
    let pairs = shell.contact_pairs().len();
    let up: Vec<f64> = u.iter().zip(dir).map(|(a, b)| a + h * b).collect();
    let um: Vec<f64> = u.iter().zip(dir).map(|(a, b)| a - h * b).collect();
    let rp = shell.residual(&up, loads).unwrap();
    assert_eq!(
        pairs,
        shell.contact_pairs().len(),
        "the active set changed under +hδ"
    );
    let rm = shell.residual(&um, loads).unwrap();
    assert_eq!(
        pairs,
        shell.contact_pairs().len(),
        "the active set changed under −hδ"
    );
    let mut kd = vec![0.0; n];
    k.mul_vec(dir, &mut kd);
    let scale = kd.iter().map(|x| x.abs()).fold(0.0, f64::max);
    for i in 0..n {
        let fd = (rp[i] - rm[i]) / (2.0 * h);
        assert!(
            (fd - kd[i]).abs() <= tol * scale,
            "row {i}: K δ {} vs FD {fd}",
            kd[i]
        );
    }
}

/// K δ against central differences of the residual, with a follower pressure, at a finite
/// displacement, for each material.
#[test]
fn tangent_matches_finite_differences_of_the_residual() {
    for m in [
        Material::st_venant_kirchhoff(1e6, 0.3).unwrap(),
        Material::neo_hookean(4e5).unwrap(),
        Material::fung(2.0e6, 2.0e5, 100.0).unwrap(),
    ] {
        let mut shell = curved_shell(m, 3);
        let nn = shell.num_nodes();
        let u: Vec<f64> = (0..3 * nn)
            .map(|i| 0.01 * ((0.37 * i as f64).sin()))
            .collect();
        let dir: Vec<f64> = (0..3 * nn).map(|i| (0.91 * i as f64).cos()).collect();
        let loads = Loads {
            pressure: vec![3e3],
            area_force: [10.0, -5.0, 2.0],
            moments: vec![EdgeMoment {
                patch: 0,
                edges: vec![Face::new(0, true)],
                axis: [0.0, 0.6, 0.8],
                moment: 40.0,
            }],
            ..Loads::default()
        };
        assert_tangent_matches_fd(&mut shell, &u, &dir, &loads, 1e-6, 1e-6);
    }
}

/// The residual is the gradient of the strain energy (no loads).
#[test]
fn residual_is_the_energy_gradient() {
    let mut shell = curved_shell(Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 2);
    let nn = shell.num_nodes();
    let u: Vec<f64> = (0..3 * nn)
        .map(|i| 0.02 * ((0.53 * i as f64).cos()))
        .collect();
    let r = shell.residual(&u, &Loads::default()).unwrap();
    let dir: Vec<f64> = (0..3 * nn).map(|i| (0.29 * i as f64).sin()).collect();
    let h = 1e-6;
    let up: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a + h * b).collect();
    let um: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a - h * b).collect();
    let fd = (shell.strain_energy(&up).unwrap() - shell.strain_energy(&um).unwrap()) / (2.0 * h);
    let rd: f64 = r.iter().zip(&dir).map(|(a, b)| a * b).sum();
    assert!((fd - rd).abs() <= 1e-6 * rd.abs(), "{rd} vs {fd}");
}

/// With contact active between two curved patches: K δ against central differences of
/// the residual (the pattern grows to the contact pairs on the first tangent).
#[test]
fn contact_tangent_matches_finite_differences() {
    let a = curved_shell(Material::neo_hookean(4e5).unwrap(), 3);
    let mut p2 = a.patches()[0].clone();
    p2.name = "q".into();
    let pts: Vec<V3> = p2
        .surface
        .points()
        .iter()
        .map(|p| [p[0] * 1.004, p[1] * 1.004, p[2] + 0.01])
        .collect();
    let (ku, kv) = p2.surface.knot_vectors();
    p2.surface =
        NurbsSurface::new(ku.clone(), kv.clone(), pts, p2.surface.weights().to_vec()).unwrap();
    let mut shell = Shell::new(
        vec![a.patches()[0].clone(), p2],
        Section::new(Material::neo_hookean(4e5).unwrap(), 0.05, 3),
        1.0,
        0.0,
        &[],
    )
    .unwrap();
    shell
        .set_contact(Some(ContactParams {
            radius: 0.05,
            stiffness: 1e9,
            exclude: 0.0,
        }))
        .unwrap();
    let nn = shell.num_nodes();
    let u: Vec<f64> = (0..3 * nn)
        .map(|i| 0.002 * ((0.37 * i as f64).sin()))
        .collect();
    let dir: Vec<f64> = (0..3 * nn).map(|i| (0.91 * i as f64).cos()).collect();
    let loads = Loads::default();
    shell.update_contact(&u);
    assert!(
        shell.contact_pairs().len() > 10,
        "{} pairs",
        shell.contact_pairs().len()
    );
    assert_tangent_matches_fd(&mut shell, &u, &dir, &loads, 1e-7, 1e-5);
}

/// A plate held only by the leaflet–wall penalty over a band at one end: a prescribed
/// rigid wall motion carries it along rigidly, and under an end load the wall forces
/// balance the load (their resultant equals it).
#[test]
fn wall_penalty_carries_the_leaflet_and_balances_the_load() {
    let s = NurbsSurface::tensor(&segment(2.0), &segment(1.0), |x, y| [x[0], y[0], 0.0]).unwrap();
    let s = refine(s, 3, 8, 4);
    let mut shell = Shell::new(
        vec![Patch {
            name: "p".into(),
            surface: s,
            edges: BTreeMap::new(),
        }],
        Section::new(Material::st_venant_kirchhoff(1e6, 0.3).unwrap(), 0.05, 1),
        1.0,
        0.0,
        &[],
    )
    .unwrap();
    shell
        .set_wall_penalty(&[WallPenalty {
            patch: 0,
            region: [[0.0, 0.25], [0.0, 1.0]],
            beta: 1e8,
        }])
        .unwrap();
    let np = shell.wall_points().len();
    assert!(np > 0 && shell.wall_points().iter().all(|x| x[0] <= 0.5 + 1e-12));
    // Rigid wall motion: the whole plate follows.
    let d = [0.01, -0.02, 0.03];
    let wall: Vec<f64> = (0..np).flat_map(|_| d).collect();
    let loads = Loads {
        wall: Some(wall.clone()),
        ..Loads::default()
    };
    let mut u = vec![0.0; 3 * shell.num_nodes()];
    shell
        .solve_static(&mut u, &loads, &NewtonParams::default())
        .unwrap();
    for (k, x) in u.iter().enumerate() {
        assert!(
            (x - d[k % 3]).abs() < 1e-10,
            "control point {} moved {x}",
            k / 3
        );
    }
    // No gap to the moving wall; against a fixed one the gap is |d| everywhere.
    assert!(shell.attachment_gap(&u, Some(&wall)).max < 1e-10);
    let dn = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let g = shell.attachment_gap(&u, None);
    assert!(
        (g.max - dn).abs() < 1e-10 && (g.mean - dn).abs() < 1e-10,
        "{g:?}"
    );
    // A transverse end load: the wall forces add up to it.
    let f = 0.5;
    let loads = Loads {
        wall: Some(vec![0.0; 3 * np]),
        edges: vec![EdgeLoad {
            patch: 0,
            edges: vec![Face::new(0, true)],
            force: [0.0, 0.0, f],
        }],
        ..Loads::default()
    };
    let mut u = vec![0.0; 3 * shell.num_nodes()];
    shell
        .solve_static(&mut u, &loads, &NewtonParams::default())
        .unwrap();
    let fw = shell.wall_forces(&u, None);
    let total: V3 = std::array::from_fn(|c| (0..np).map(|k| fw[3 * k + c]).sum());
    assert!(
        (total[2] - f).abs() < 1e-8 * f && total[0].abs() < 1e-8 && total[1].abs() < 1e-8,
        "{total:?}"
    );
    // The gap: its area mean at least f/(β A) over the band's area A = 0.5 (Σ β gap dA ≥ f),
    // its largest at the band's inner edge (x = 0.5), where the plate enters the wall.
    let g = shell.attachment_gap(&u, None);
    assert!(
        g.max >= g.mean && g.mean >= f / (1e8 * 0.5) * (1.0 - 1e-9),
        "{g:?}"
    );
    assert!(g.at[0] > 0.4, "{g:?}");
}

/// Uniaxial stretch λ = 2 of an incompressible neo-Hookean sheet (μ 1.5e6) with the
/// transverse stretch λ^(−1/2): the midsurface von Mises stress is the uniaxial Cauchy stress
/// μ(λ² − 1/λ) = 5.25e6 at every quadrature point.
#[test]
fn von_mises_of_uniaxial_tension() {
    let s = refine(
        NurbsSurface::tensor(&segment(2.0), &segment(1.0), |x, y| [x[0], y[0], 0.0]).unwrap(),
        3,
        3,
        2,
    );
    let shell = Shell::new(
        vec![Patch {
            name: "p".into(),
            surface: s,
            edges: BTreeMap::new(),
        }],
        Section::new(Material::neo_hookean(1.5e6).unwrap(), 0.01, 3),
        1.0,
        0.0,
        &[],
    )
    .unwrap();
    let lam: f64 = 2.0;
    let u: Vec<f64> = shell
        .reference_points()
        .iter()
        .flat_map(|x| [(lam - 1.0) * x[0], (lam.powf(-0.5) - 1.0) * x[1], 0.0])
        .collect();
    let vm = shell.von_mises(&u).unwrap();
    for v in &vm {
        assert!((v - 5.25e6).abs() < 1e-9 * 5.25e6, "{v}");
    }
    let lumped = shell.lump(&vm);
    assert!(lumped.iter().all(|v| (v - 5.25e6).abs() < 1e-9 * 5.25e6));
}

#[test]
fn bad_edges_and_c0_patches_are_refused() {
    let shell = |c: Constraint| {
        let a = arc(1.0, 1.0);
        let line = segment(1.0);
        let s = refine(
            NurbsSurface::tensor(&a, &line, |c, z| [c[0], c[1], z[0]]).unwrap(),
            2,
            2,
            2,
        );
        Shell::new(
            vec![Patch {
                name: "p".into(),
                surface: s,
                edges: BTreeMap::new(),
            }],
            Section::new(Material::neo_hookean(1e5).unwrap(), 0.01, 3),
            1.0,
            0.0,
            &[c],
        )
    };
    let e = shell(Constraint::Clamped {
        patch: "p".into(),
        edge: "free".into(),
    })
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("constraint[0].edge") && e.contains("free"),
        "{e}"
    );
    let e = shell(Constraint::Clamped {
        patch: "q".into(),
        edge: "u0".into(),
    })
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("no patch `q`"), "{e}");
    let e = shell(Constraint::Merge {
        patch: "p".into(),
        edge: "u0".into(),
    })
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("not degenerate"), "{e}");
    // A C⁰ knot (multiplicity = degree) inside a patch.
    let a = arc(1.0, 1.0)
        .insert_knot(0.5)
        .unwrap()
        .insert_knot(0.5)
        .unwrap();
    let line = segment(1.0);
    let s = NurbsSurface::tensor(&a, &line, |c, z| [c[0], c[1], z[0]])
        .unwrap()
        .elevate_degree(1);
    let e = Shell::new(
        vec![Patch {
            name: "p".into(),
            surface: s,
            edges: BTreeMap::new(),
        }],
        Section::new(Material::neo_hookean(1e5).unwrap(), 0.01, 3),
        1.0,
        0.0,
        &[],
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("C¹"), "{e}");
}

/// The shell's point evaluation on knot lines, edges and corners gives the surface's own
/// point (its span and its control points agree).
#[test]
fn point_evaluation_on_knots_is_the_surfaces() {
    let shell = curved_shell(Material::neo_hookean(4e5).unwrap(), 4);
    let s = &shell.patches()[0].surface;
    let mut ws = s.workspace(0);
    let u = vec![0.0; 3 * shell.num_nodes()];
    let mut worst = 0.0f64;
    let (ku, kv) = s.knot_vectors();
    let (a, b) = (ku.domain(), kv.domain());
    for &p in &[a.0, 0.25 * (a.0 + 3.0 * a.1), 0.5 * (a.0 + a.1), a.1] {
        for &q in &[b.0, 0.5 * (b.0 + b.1), 0.75 * b.1 + 0.25 * b.0, b.1] {
            let (x, _) = shell.point(0, [p, q], &u);
            let y = s.point_with(p, q, &mut ws);
            for c in 0..3 {
                worst = worst.max((x[c] - y[c]).abs());
            }
        }
    }
    assert!(worst < 1e-12, "{worst:e}");
}

/// A free plate dragged by a uniform fluid velocity U through the immersed penalty: the block
/// iteration (the "fluid" force F = w β_N ((U − ũ)·n) n for the last velocity ũ the shell gave,
/// then the shell's step) for `steps` steps of `dt`. Returns (the plate's velocity at each
/// t_{n+1}, the block passes of each step), or `None` if a step's passes did not converge in 30.
fn dragged_plate(
    beta: f64,
    dt: f64,
    steps: usize,
    implicit: bool,
) -> Option<(Vec<f64>, Vec<usize>)> {
    let s = NurbsSurface::tensor(&segment(1.0), &segment(1.0), |x, y| [x[0], y[0], 0.0]).unwrap();
    let s = refine(s, 3, 3, 3);
    let h = 0.0386;
    let mut shell = Shell::new(
        vec![Patch {
            name: "p".into(),
            surface: s,
            edges: BTreeMap::new(),
        }],
        Section::new(Material::st_venant_kirchhoff(1e6, 0.3).unwrap(), h, 1),
        1.0,
        0.0,
        &[],
    )
    .unwrap();
    let alpha = GenAlpha::from_rho_inf(0.5);
    let u_fluid = 10.0;
    let n_nodes = shell.num_nodes();
    let mut state = State::zeros(3 * n_nodes);
    let (normals, weights) = shell.quadrature_normals(&state.u);
    let mut sent = shell.quadrature_values(&state.v);
    // The consistent start: the acceleration in equilibrium with the drag at rest.
    let drag: Vec<f64> = (0..sent.len())
        .flat_map(|q| normals[q].map(|nc| weights[q] * beta * normals[q][2] * u_fluid * nc))
        .collect();
    let start = Loads {
        qp_forces: Some(drag),
        ..Loads::default()
    };
    state.a = shell
        .initial_acceleration(&state.u, &state.v, &start)
        .unwrap();
    let (mut history, mut passes) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        let mut converged = None;
        for pass in 1..=30 {
            // The fluid's part G = w β (U·n) n (β_N = β_T = β, λ = 0); as a dead load, the
            // whole force at the velocity the shell last gave.
            let forces: Vec<f64> = (0..sent.len())
                .flat_map(|q| {
                    let n = normals[q];
                    let seen = if implicit {
                        0.0
                    } else {
                        (0..3).map(|c| n[c] * sent[q][c]).sum::<f64>()
                    };
                    n.map(|nc| weights[q] * beta * (n[2] * u_fluid - seen) * nc)
                })
                .collect();
            let loads = Loads {
                qp_forces: Some(forces),
                immersed_penalty: implicit.then_some(ImmersedPenalty {
                    beta_nor: beta,
                    beta_tan: beta,
                }),
                ..Loads::default()
            };
            let mut next = predict(&state, dt, alpha);
            shell
                .step(
                    &state,
                    &mut next,
                    dt,
                    alpha,
                    &loads,
                    &NewtonParams::default(),
                )
                .ok()?;
            let vf: Vec<f64> = (0..state.v.len())
                .map(|i| state.v[i] + alpha.alpha_f * (next.v[i] - state.v[i]))
                .collect();
            let new = shell.quadrature_values(&vf);
            let change = new
                .iter()
                .zip(&sent)
                .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>())
                .sum::<f64>()
                .sqrt();
            sent = new;
            if !change.is_finite() || change > 1e6 * u_fluid {
                return None;
            }
            if change <= 1e-10 * u_fluid * (sent.len() as f64).sqrt() {
                converged = Some((pass, next));
                break;
            }
        }
        let (pass, next) = converged?;
        passes.push(pass);
        state = next;
        history.push(state.v[2]);
    }
    Some((history, passes))
}

/// The shell's implicit part of the fluid's force, −w C u_s ([`ImmersedPenalty`]): a free plate
/// (ρh = 0.0386 g/cm²) dragged by a uniform flow follows ρh v' = β (U − v),
/// v = U (1 − e^{−t/τ}), τ = ρh/β. At τ = 10 Δt the block iteration converges in 2 passes (the
/// shell's response depends on G alone: the second pass only confirms), the velocity is the
/// exponential's to second order in Δt; at the paper's β = 4000 (Δt = 1e-4 s, 10 Δt/τ) it still
/// takes 2 passes, where the whole force as a dead load at the last velocity diverges.
#[test]
fn the_implicit_penalty_converges_the_block_iteration_and_follows_the_drag_law() {
    let rho_h = 0.0386;
    let dt = 1e-4;
    let beta = rho_h / (10.0 * dt);
    let tau = rho_h / beta;
    let error = |dt: f64| -> f64 {
        let steps = (3e-3 / dt).round() as usize;
        let (v, passes) = dragged_plate(beta, dt, steps, true).expect("converges");
        assert!(passes.iter().all(|&p| p == 2), "{passes:?}");
        v.iter()
            .enumerate()
            .map(|(k, v)| {
                let t = (k + 1) as f64 * dt;
                (v - 10.0 * (1.0 - (-t / tau).exp())).abs()
            })
            .fold(0.0, f64::max)
    };
    let (e1, e2) = (error(dt), error(dt / 2.0));
    eprintln!(
        "drag law: max error {e1:.3e} at Δt, {e2:.3e} at Δt/2, ratio {:.2}",
        e1 / e2
    );
    // Measured: 3.17e-3 and 7.94e-4 (of U = 10), ratio 3.99.
    assert!(e1 < 6e-3 && e1 / e2 > 3.5, "{e1} {e2}");
    // The paper's penalty: the dead load diverges, the implicit correction does not.
    assert!(dragged_plate(4000.0, dt, 5, false).is_none());
    let (v, passes) = dragged_plate(4000.0, dt, 20, true).expect("converges");
    eprintln!("β 4000: passes {passes:?}, v {:.6e}", v.last().unwrap());
    assert!(passes.iter().all(|&p| p <= 2), "{passes:?}");
    assert!((v.last().unwrap() - 10.0).abs() < 1e-6, "{v:?}");
}

/// A free leaflet-like plate (Fung c₀ 2e6, c₁ 2e5, c₂ 100, ρ 1, 0.0386 cm) flat and at rest
/// in shape with a violent corrugating velocity: neighbouring columns of control points move up
/// and down at 300 cm/s, plus a drift (5, 0, 2) cm/s. Over Δt = 10 ms the same-velocity
/// predictor uₙ + Δt vₙ is inadmissible (the corrugation's stretch overflows Fung's
/// exponential), while the stiff bending modes of that wavelength (ω Δt ≈ 50, damped by
/// ρ∞ = 0.5) keep the true step near uₙ: [`Shell::step`] gives the predictor up, solves from
/// uₙ, and the step conserves the linear momentum (no loads: 1ᵀM v is kept by
/// generalized-α exactly) to round-off.
#[test]
fn a_step_whose_predictor_is_inadmissible_is_solved_from_the_accepted_displacement() {
    let s = NurbsSurface::tensor(&segment(1.0), &segment(1.0), |x, y| [x[0], y[0], 0.0]).unwrap();
    let s = refine(s, 3, 3, 3);
    let mut shell = Shell::new(
        vec![Patch {
            name: "p".into(),
            surface: s,
            edges: BTreeMap::new(),
        }],
        Section::new(Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 0.0386, 3),
        1.0,
        0.0,
        &[],
    )
    .unwrap();
    let nn = shell.num_nodes();
    let (dt, alpha) = (1e-2, GenAlpha::from_rho_inf(0.5));
    let mut prev = State::zeros(3 * nn);
    for i in 0..nn {
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        prev.v[3 * i] = 5.0;
        prev.v[3 * i + 2] = 300.0 * sign + 2.0;
    }
    // At rest in shape no force acts: a = 0 is the consistent start.
    let guess = predict(&prev, dt, alpha);
    let inadmissible = match shell.residual(&guess.u, &Loads::default()) {
        Err(e) => matches!(
            e,
            ShellError::Degenerate { .. } | ShellError::Element { .. }
        ),
        Ok(r) => r.iter().any(|x| !x.is_finite()),
    };
    assert!(
        inadmissible,
        "the predictor must be inadmissible for this test"
    );
    let mut next = guess.clone();
    let info = shell
        .step(
            &prev,
            &mut next,
            dt,
            alpha,
            &Loads::default(),
            &NewtonParams::default(),
        )
        .unwrap();
    assert!(info.restarted);
    let last = *info.residuals.last().unwrap();
    assert!(last <= 1e-8 * info.residuals[0], "{:?}", info.residuals);
    // Linear momentum, each component: 1ᵀ M v before and after.
    let momentum = |v: &[f64]| -> [f64; 3] {
        let mut mv = vec![0.0; v.len()];
        shell.mass.mul_vec(v, &mut mv);
        std::array::from_fn(|c| mv.iter().skip(c).step_by(3).sum())
    };
    let (p0, p1) = (momentum(&prev.v), momentum(&next.v));
    let scale = momentum(&prev.v.iter().map(|x| x.abs()).collect::<Vec<_>>())
        .into_iter()
        .fold(0.0, f64::max);
    for c in 0..3 {
        assert!(
            // Reached: 2.7e-17 of the scale.
            (p1[c] - p0[c]).abs() <= 1e-15 * scale,
            "component {c}: {} → {} (scale {scale})",
            p0[c],
            p1[c]
        );
    }
    // The drift (5, 0, 2) cm/s is the mass centre's velocity before and after.
    let mass = momentum(&vec![1.0; 3 * nn])[0];
    assert!((p0[0] / mass - 5.0).abs() < 1e-9 && (p0[2] / mass - 2.0).abs() < 1e-9);
    // The corrugating modes are stiff: the step stays near uₙ, far from the predictor
    // (reached: 1.68 cm against 18.0 in the node norm).
    let dist = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let moved = dist(&next.u, &prev.u);
    assert!(
        moved < 0.2 * dist(&guess.u, &prev.u),
        "moved {moved} against the predictor's {}",
        dist(&guess.u, &prev.u)
    );
}
