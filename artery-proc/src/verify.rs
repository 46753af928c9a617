//! The artery's rungs of the verification ladder, each against a reference nobody on the
//! project wrote: closed-form elasticity, a radial equilibrium ODE integrated here to 1e-10,
//! the analytic breathing frequency and damping rate. Every check has a quick version (the
//! tests) and a full one (`artery-proc verify`, run by `valsalva verify`).
//!
//! | check | asserts |
//! |---|---|
//! | `lame` | small-load thick cylinder (plane strain): u_r at a and b within 0.5 %, σ_θθ(a) within 1 % |
//! | `inflation` | finite inflation to 30 % stretch: inner radius against the radial equilibrium ODE within 0.5 % |
//! | `sliding` | sliding ends under pressure (dynamic, no other constraint): ends stay in their planes to 1e-10 cm |
//! | `prestress` | S₀ for 100 mmHg: the loaded prestressed tube moves < 1e-3 of the unprestressed displacement; unloading shrinks it |
//! | `breathing` | undamped breathing mode of a thin tube at the analytic frequency within 1 %; damped decay rate within 1 % |

use timeint::GenAlpha;

use crate::ArteryError;
use crate::material::NeoHookean;
use crate::prestress::{PrestressParams, compute_prestress};
use iga::newton::{LoadPath, LoadPathParams};

use crate::wall::{Constraint, Loads, NewtonParams, State, Wall, predict};

/// 1 mmHg in dyn/cm².
pub const MMHG: f64 = 1333.22;

pub use protocol::verify::Check;

/// Names of the checks, in ladder order.
pub const CHECKS: &[&str] = &["lame", "inflation", "sliding", "prestress", "breathing"];

/// Runs the check `name` (quick or full).
///
/// # Errors
/// An unknown name; solver failures.
pub fn run(name: &str, quick: bool) -> Result<Vec<Check>, ArteryError> {
    match name {
        "lame" => lame(quick),
        "inflation" => inflation(quick),
        "sliding" => sliding(quick),
        "prestress" => prestress(quick),
        "breathing" => breathing(quick),
        _ => Err(ArteryError::param(
            "check",
            format!("unknown check `{name}` (known: {})", CHECKS.join(", ")),
        )),
    }
}

/// `artery-proc verify [CHECK…] [--quick] [--json]`: runs the checks, prints a table (or one
/// JSON array of [`Check`]s), exits non-zero if one fails or errs.
pub fn main(args: &[String]) -> std::process::ExitCode {
    protocol::verify::main("artery-proc", args, CHECKS, run)
}

/// The ring tube refined uniformly (see [`ring_tube_mesh`]).
pub use iga::multipatch::ring_tube_mesh as tube;

/// Plane strain with the two symmetry planes that remove the rigid modes.
fn plane_strain() -> Vec<Constraint> {
    vec![
        Constraint::Sliding("inlet".into()),
        Constraint::Sliding("outlet".into()),
        Constraint::Symmetry { axis: 0, at: 0.0 },
        Constraint::Symmetry { axis: 1, at: 0.0 },
    ]
}

/// Radial displacement and hoop Cauchy stress on the mid-line of patch 0 at u = `s`
/// (0 inner, 1 outer): (reference radius, u_r, σ_θθ).
fn radial_probe(wall: &Wall, u: &[f64], s: f64) -> Result<(f64, f64, f64), ArteryError> {
    let kv = wall.mesh().patches()[0].knots();
    let at = |d: usize, t: f64| {
        let (lo, hi) = kv[d].domain();
        lo + t * (hi - lo)
    };
    let pe = wall.evaluate(u, 0, [at(0, s), at(1, 0.5), at(2, 0.5)])?;
    let r = pe.x[0].hypot(pe.x[1]);
    let er = [pe.x[0] / r, pe.x[1] / r, 0.0];
    let et = [-er[1], er[0], 0.0];
    let ur = pe.displacement[0] * er[0] + pe.displacement[1] * er[1];
    let sigma = wall.material().cauchy(&pe.f, &[0.0; 6]);
    // Hoop direction in the current configuration: F e_θ, normalized.
    let mut t = [0.0; 3];
    for i in 0..3 {
        t[i] = (0..3).map(|j| pe.f[i][j] * et[j]).sum();
    }
    let tn = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
    let mut s_tt = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            s_tt += t[i] * sigma[i][j] * t[j] / (tn * tn);
        }
    }
    Ok((r, ur, s_tt))
}

/// Lamé: a = 1, b = 1.5, E = 1e7, ν = 0.45, p = 100 dyn/cm² (strains ~3e-5, so the
/// geometric nonlinearity stays near 1e-5 of the result).
fn lame(quick: bool) -> Result<Vec<Check>, ArteryError> {
    let (a, b, e, nu, p) = (1.0, 1.5, 1e7, 0.45, 100.0);
    // (radial, around per patch, checked): the coarse meshes of the table are reported only.
    let meshes: &[(usize, usize, bool)] = if quick {
        &[(12, 3, true)]
    } else {
        &[(3, 1, false), (6, 3, false), (12, 5, true), (24, 5, true)]
    };
    let mat = NeoHookean::from_young_poisson(e, nu)?;
    let big_a = p * a * a / (b * b - a * a);
    let big_b = p * a * a * b * b / (b * b - a * a);
    let ur = |r: f64| (1.0 + nu) / e * ((1.0 - 2.0 * nu) * big_a * r + big_b / r);
    let mut out = Vec::new();
    for &(nr, nt, checked) in meshes {
        let (tol_u, tol_s) = if checked {
            (5e-3, 1e-2)
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        let mut wall = Wall::new(tube(a, b, 0.25, nr, nt, 1), mat, 1.0, 0.0, &plane_strain())?;
        let mut u = vec![0.0; wall.num_dofs()];
        let loads = Loads {
            pressure: vec![("inner".into(), p)],
            ..Loads::default()
        };
        wall.solve_static(&mut u, &loads, &NewtonParams::default())?;
        let (ra, ua, sa) = radial_probe(&wall, &u, 0.0)?;
        let (rb, ub, _) = radial_probe(&wall, &u, 1.0)?;
        let mesh = format!(
            "{nr} x {nt} x 1 per patch, {} elements",
            wall.num_elements()
        );
        // Reached on the checked meshes: u_r within 4.7e-5–8.0e-5 (the plane-strain model's
        // small geometric nonlinearity), σ_θθ(a) 2.6e-3 at 12 radial elements, 7.0e-4 at 24:
        // guards about 3 × that.
        let (guard_u, guard_s) = (2.5e-4, if nr >= 24 { 2.1e-3 } else { 8e-3 });
        let guarded = |c: Check, g: f64| if checked { c.guard(g) } else { c };
        out.push(guarded(
            Check::new("lame", format!("u_r(a) [{mesh}]"), ua, ur(ra), tol_u),
            guard_u,
        ));
        out.push(guarded(
            Check::new("lame", format!("u_r(b) [{mesh}]"), ub, ur(rb), tol_u),
            guard_u,
        ));
        out.push(guarded(
            Check::new(
                "lame",
                format!("sigma_tt(a) [{mesh}]"),
                sa,
                big_a + big_b / (ra * ra),
                tol_s,
            ),
            guard_s,
        ));
    }
    Ok(out)
}

/// The plane-strain inflation of a compressible neo-Hookean tube A ≤ R ≤ B by the radial
/// equilibrium equation in the reference configuration,
/// ```text
/// dP_r/dR + (P_r − P_θ)/R = 0,   P_r = λ_θ σ_r,  P_θ = λ_r σ_θ,
/// σ_i = μ J^{-5/3} (λ_i² − I₁/3) + κ/2 (J − 1/J),  J = λ_r λ_θ, λ_z = 1,
/// ```
/// with r(R), λ_r = r′, λ_θ = r/R, written as a first-order system in (r, λ_r),
/// λ_r′ = −[(P_r − P_θ) + ∂P_r/∂λ_θ (λ_r − λ_θ)] / (R ∂P_r/∂λ_r), integrated by RK4 over
/// `steps` steps and shot on λ_r(A) (secant) until P_r(B) = 0. Returns the inner pressure
/// p = −σ_r(A) that holds the inner radius at `stretch` · A.
pub fn inflation_pressure(m: &NeoHookean, a: f64, b: f64, stretch: f64, steps: usize) -> f64 {
    let sigma = |l1: f64, l2: f64| {
        let j = l1 * l2;
        let i1 = l1 * l1 + l2 * l2 + 1.0;
        let vol = 0.5 * m.kappa * (j - 1.0 / j);
        let dev = m.mu * j.powf(-5.0 / 3.0);
        (
            dev * (l1 * l1 - i1 / 3.0) + vol,
            dev * (l2 * l2 - i1 / 3.0) + vol,
        )
    };
    let pr = |lr: f64, lt: f64| lt * sigma(lr, lt).0;
    let pt = |lr: f64, lt: f64| lr * sigma(lr, lt).1;
    let rhs = |big_r: f64, y: [f64; 2]| {
        let (r, lr) = (y[0], y[1]);
        let lt = r / big_r;
        let h = 1e-5;
        let dpr_dlr = (pr(lr + h, lt) - pr(lr - h, lt)) / (2.0 * h);
        let dpr_dlt = (pr(lr, lt + h) - pr(lr, lt - h)) / (2.0 * h);
        let dlr = -((pr(lr, lt) - pt(lr, lt)) + dpr_dlt * (lr - lt)) / (big_r * dpr_dlr);
        [lr, dlr]
    };
    let shoot = |lr0: f64| {
        let mut y = [stretch * a, lr0];
        let h = (b - a) / steps as f64;
        for k in 0..steps {
            let x = a + k as f64 * h;
            let k1 = rhs(x, y);
            let k2 = rhs(
                x + h / 2.0,
                [y[0] + h / 2.0 * k1[0], y[1] + h / 2.0 * k1[1]],
            );
            let k3 = rhs(
                x + h / 2.0,
                [y[0] + h / 2.0 * k2[0], y[1] + h / 2.0 * k2[1]],
            );
            let k4 = rhs(x + h, [y[0] + h * k3[0], y[1] + h * k3[1]]);
            for i in 0..2 {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        pr(y[1], y[0] / b)
    };
    // Secant on λ_r(A), starting near incompressible thinning (λ_r ≈ 1/λ_θ).
    let (mut x0, mut x1) = (1.0 / stretch, 1.0 / stretch + 1e-3);
    let (mut f0, mut f1) = (shoot(x0), shoot(x1));
    for _ in 0..60 {
        if f1 == f0 {
            break;
        }
        let x2 = x1 - f1 * (x1 - x0) / (f1 - f0);
        (x0, f0) = (x1, f1);
        x1 = x2;
        f1 = shoot(x1);
        if (x1 - x0).abs() < 1e-15 {
            break;
        }
    }
    -sigma(x1, stretch).0
}

/// Finite inflation of a neo-Hookean tube (a = 1, b = 1.25, E = 1e7, ν = 0.45) to inner
/// stretches 1.1, 1.2, 1.3 under follower pressure, against [`inflation_pressure`].
fn inflation(quick: bool) -> Result<Vec<Check>, ArteryError> {
    let (a, b) = (1.0, 1.25);
    let mat = NeoHookean::from_young_poisson(1e7, 0.45)?;
    let (nr, nt) = if quick { (3, 3) } else { (6, 5) };
    let mut wall = Wall::new(tube(a, b, 0.25, nr, nt, 1), mat, 1.0, 0.0, &plane_strain())?;
    let mut u = vec![0.0; wall.num_dofs()];
    let mut out = Vec::new();
    let mut p_prev = 0.0;
    for stretch in [1.1, 1.2, 1.3] {
        let p = inflation_pressure(&mat, a, b, stretch, 4000);
        // The load path from the previous converged state, in quarters of the increment (a
        // quarter whose Newton fails is halved and retried).
        let path = LoadPath {
            params: LoadPathParams {
                first: 0.25,
                max: 0.25,
                ..LoadPathParams::default()
            },
        };
        path.run(
            &mut u,
            |f, u| {
                let loads = Loads {
                    pressure: vec![("inner".into(), p_prev + (p - p_prev) * f)],
                    ..Loads::default()
                };
                wall.solve_static(u, &loads, &NewtonParams::default())
                    .map(|i| iga::newton::NewtonInfo {
                        iterations: i.residuals.len().saturating_sub(1),
                        ..Default::default()
                    })
            },
            |_, _| {},
        )
        .map_err(|(e, _)| e)?;
        p_prev = p;
        let (ra, ua, _) = radial_probe(&wall, &u, 0.0)?;
        // The error on the displacement u_r(a) = (λ − 1) a, not on the stretch. Reached:
        // 1.2e-6, 9e-7, 7.4e-7 (120 elements), 2.4e-5, 1.9e-5, 1.7e-5 (36, quick).
        out.push(
            Check::new(
                "inflation",
                format!(
                    "u_r(a) at p = {:.1} mmHg (inner stretch {stretch}) [{} elements]",
                    p / MMHG,
                    wall.num_elements()
                ),
                ua,
                (stretch - 1.0) * ra,
                5e-3,
            )
            .guard(if quick { 7e-5 } else { 4e-6 }),
        );
    }
    Ok(out)
}

/// A full tube (no symmetry planes) with sliding ends under a pressure ramp, in dynamic steps:
/// the ends stay in their planes and the tube expands.
fn sliding(quick: bool) -> Result<Vec<Check>, ArteryError> {
    let (a, b, len) = (1.0, 1.25, 1.0);
    let mat = NeoHookean::from_young_poisson(1e7, 0.45)?;
    let (nt, nz, steps) = if quick { (2, 2, 10) } else { (4, 6, 40) };
    let constraints = [
        Constraint::Sliding("inlet".into()),
        Constraint::Sliding("outlet".into()),
    ];
    let mut wall = Wall::new(tube(a, b, len, 2, nt, nz), mat, 1.0, 1e4, &constraints)?;
    let n = wall.num_dofs();
    // The parameters every process runs under the coupler.
    let alpha = GenAlpha::from_rho_inf(0.5);
    let dt = 1e-4;
    let mut state = State::zeros(n);
    for s in 0..steps {
        let t = (s as f64 + alpha.alpha_f) * dt;
        let p = 100.0 * MMHG * (t / (steps as f64 * dt)).min(1.0);
        let mut next = predict(&state, dt, alpha);
        let loads = Loads {
            pressure: vec![("inner".into(), p)],
            ..Loads::default()
        };
        wall.step(
            &state,
            &mut next,
            dt,
            alpha,
            &loads,
            &NewtonParams::default(),
        )?;
        state = next;
    }
    // Sample both end faces densely (not only at control points).
    let mut worst: f64 = 0.0;
    let mut expansion = f64::INFINITY;
    for patch in 0..4 {
        let kv = wall.mesh().patches()[patch].knots();
        let dom: Vec<(f64, f64)> = (0..3).map(|d| kv[d].domain()).collect();
        for w in [dom[2].0, dom[2].1] {
            for i in 0..=6 {
                for j in 0..=10 {
                    let xi = [
                        dom[0].0 + (dom[0].1 - dom[0].0) * i as f64 / 6.0,
                        dom[1].0 + (dom[1].1 - dom[1].0) * j as f64 / 10.0,
                        w,
                    ];
                    let pe = wall.evaluate(&state.u, patch, xi)?;
                    worst = worst.max(pe.displacement[2].abs());
                    let r = pe.x[0].hypot(pe.x[1]);
                    let ur = (pe.displacement[0] * pe.x[0] + pe.displacement[1] * pe.x[1]) / r;
                    expansion = expansion.min(ur);
                }
            }
        }
    }
    Ok(vec![
        Check::new(
            "sliding",
            "max |u_z| on the end faces, cm",
            worst,
            0.0,
            1e-10,
        ),
        Check::new(
            "sliding",
            "min radial displacement on the ends > 0 (reported 0 = pass)",
            if expansion > 0.0 { 0.0 } else { 1.0 },
            0.0,
            0.0,
        ),
    ])
}

/// Prestress for 100 mmHg on a tube: the prestressed tube under the same load moves < 1e-3
/// of the unprestressed tube's displacement; unloading then shrinks it.
fn prestress(quick: bool) -> Result<Vec<Check>, ArteryError> {
    let (a, b) = (1.0, 1.25);
    let mat = NeoHookean::from_young_poisson(1e7, 0.45)?;
    let (nr, nt, nz) = if quick { (2, 3, 1) } else { (4, 5, 4) };
    let mut wall = Wall::new(tube(a, b, 1.0, nr, nt, nz), mat, 1.0, 0.0, &plane_strain())?;
    let n = wall.num_dofs();
    let loads = Loads {
        pressure: vec![("inner".into(), 100.0 * MMHG)],
        ..Loads::default()
    };
    let mut u0 = vec![0.0; n];
    wall.solve_static(&mut u0, &loads, &NewtonParams::default())?;
    let max_abs = |u: &[f64]| {
        u.chunks(3)
            .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
            .fold(0.0, f64::max)
    };
    let free = max_abs(&u0);
    let info = compute_prestress(&mut wall, &loads, &PrestressParams::default())?;
    let mut u1 = vec![0.0; n];
    wall.solve_static(&mut u1, &loads, &NewtonParams::default())?;
    let loaded = max_abs(&u1);
    let mut u2 = vec![0.0; n];
    wall.solve_static(&mut u2, &Loads::default(), &NewtonParams::default())?;
    let (_, shrink, _) = radial_probe(&wall, &u2, 0.0)?;
    Ok(vec![
        Check::new(
            "prestress",
            format!(
                "max |y| loaded prestressed / unprestressed ({} fixed-point iterations)",
                info.history.len()
            ),
            loaded / free,
            0.0,
            1e-3,
        )
        // Reached: 2.4e-7, 7.4e-7 (quick).
        .guard(if quick { 2.2e-6 } else { 7e-7 }),
        Check::new(
            "prestress",
            "inner radial displacement after unloading < 0 (reported 0 = pass)",
            if shrink < 0.0 { 0.0 } else { 1.0 },
            0.0,
            0.0,
        ),
    ])
}

/// Breathing mode of a thin tube (R = 1, h = 0.02, plane strain by sliding ends): ω² =
/// E/(ρ(1 − ν²)R²); with mass-proportional damping c the amplitude decays as e^{−ct/2}.
/// The quick and the full versions are one: four periods at T/120 (with fewer periods the
/// beating of the other modes the initial velocity excites biases the fitted decay rate by 1–2 %).
fn breathing(_quick: bool) -> Result<Vec<Check>, ArteryError> {
    let tube = ThinTube {
        radius: 1.0,
        thickness: 0.02,
        young: 1e7,
        poisson: 0.3,
        density: 1.0,
        damping: 0.0,
    };
    let (e, nu, rho) = (tube.young, tube.poisson, tube.density);
    let omega = (e / (rho * (1.0 - nu * nu))).sqrt() / tube.radius;
    let period = 2.0 * std::f64::consts::PI / omega;
    let per_period = 120;
    let periods = 4.0;
    let mut out = Vec::new();
    for c in [0.0, 0.2 * omega] {
        let t = ThinTube { damping: c, ..tube };
        let (hist, dt) =
            breathing_run(&t, period / per_period as f64, periods * per_period as f64)?;
        if c == 0.0 {
            // Half periods between zero crossings (linear interpolation).
            let mut crossings = Vec::new();
            for k in 2..hist.len() {
                if (hist[k - 1] < 0.0) != (hist[k] < 0.0) {
                    let f = hist[k - 1] / (hist[k - 1] - hist[k]);
                    crossings.push((k as f64 - 1.0 + f) * dt);
                }
            }
            let n = crossings.len();
            let measured = if n >= 2 {
                std::f64::consts::PI * (n - 1) as f64 / (crossings[n - 1] - crossings[0])
            } else {
                0.0
            };
            out.push(
                Check::new(
                    "breathing",
                    format!("undamped frequency, rad/s (Δt = T/{per_period})"),
                    measured,
                    omega,
                    1e-2,
                )
                // Reached: 6.0e-4.
                .guard(1.8e-3),
            );
        } else {
            // Successive maxima (parabolic interpolation): ratio e^{−c T_d/2}.
            let mut peaks = Vec::new();
            for k in 1..hist.len() - 1 {
                if hist[k] > hist[k - 1] && hist[k] >= hist[k + 1] && hist[k] > 0.0 {
                    let (y0, y1, y2) = (hist[k - 1], hist[k], hist[k + 1]);
                    let d = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2);
                    peaks.push(((k as f64 + d) * dt, y1 - 0.25 * (y0 - y2) * d));
                }
            }
            // Least-squares slope of ln(peak) against time, over every peak.
            let rate = if peaks.len() >= 2 {
                let m = peaks.len() as f64;
                let tm = peaks.iter().map(|p| p.0).sum::<f64>() / m;
                let lm = peaks.iter().map(|p| p.1.ln()).sum::<f64>() / m;
                let num: f64 = peaks.iter().map(|p| (p.0 - tm) * (p.1.ln() - lm)).sum();
                let den: f64 = peaks.iter().map(|p| (p.0 - tm).powi(2)).sum();
                -num / den
            } else {
                0.0
            };
            out.push(
                Check::new(
                    "breathing",
                    format!("decay rate with C_damp = {c:.0} 1/s, 1/s"),
                    rate,
                    c / 2.0,
                    1e-2,
                )
                // Reached: 4.0e-4.
                .guard(1.2e-3),
            );
        }
    }
    Ok(out)
}

/// A thin tube of the breathing check (CGS).
#[derive(Clone, Copy, Debug)]
struct ThinTube {
    /// Mid-surface radius.
    radius: f64,
    thickness: f64,
    young: f64,
    poisson: f64,
    density: f64,
    /// Mass-proportional damping, s⁻¹.
    damping: f64,
}

/// Mean radial displacement history at the mid-surface probe over `steps` steps of `dt`
/// from a uniform radial velocity of 1 cm/s, and Δt.
fn breathing_run(t: &ThinTube, dt: f64, steps: f64) -> Result<(Vec<f64>, f64), ArteryError> {
    let ThinTube {
        radius: rm,
        thickness: h,
        young: e,
        poisson: nu,
        density: rho,
        damping: c_damp,
    } = *t;
    let mat = NeoHookean::from_young_poisson(e, nu)?;
    let constraints = [
        Constraint::Sliding("inlet".into()),
        Constraint::Sliding("outlet".into()),
    ];
    let mesh = tube(rm - h / 2.0, rm + h / 2.0, 0.05, 1, 4, 1);
    let mut wall = Wall::new(mesh, mat, rho, c_damp, &constraints)?;
    let n = wall.num_dofs();
    let (pts, _) = wall.mesh().global_points();
    let mut state = State::zeros(n);
    let v0 = 1.0;
    for (g, p) in pts.iter().enumerate() {
        let r = p[0].hypot(p[1]);
        state.v[3 * g] = v0 * p[0] / r;
        state.v[3 * g + 1] = v0 * p[1] / r;
    }
    let alpha = GenAlpha::from_rho_inf(1.0);
    let steps = steps.round() as usize;
    let mut hist = vec![0.0];
    let params = NewtonParams::default();
    for _ in 0..steps {
        let mut next = predict(&state, dt, alpha);
        wall.step(&state, &mut next, dt, alpha, &Loads::default(), &params)?;
        state = next;
        hist.push(radial_probe(&wall, &state.u, 0.5)?.1);
    }
    Ok((hist, dt))
}
