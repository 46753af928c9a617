//! Pipe flows: Poiseuille (steady), Womersley (pulsatile, Bessel-function reference), and the
//! same on a moving mesh (ALE).

use super::*;

/// The outlet of the Poiseuille pipe.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PipeOutlet {
    /// σ n = 0 with backflow stabilization (γ = 0.5). Poiseuille flow does not satisfy it:
    /// its shear traction μ ∂u_z/∂r ≠ 0 on the outlet, so the outlet bends the flow there and
    /// the pressure gradient upstream carries that end effect.
    TractionFree,
    /// Parallel outflow: the tangential velocity is zero and the normal traction σ n · n = 0
    /// is natural, a condition Poiseuille flow satisfies exactly (the usual outlet of a
    /// developed-flow benchmark, equivalent here to the do-nothing condition of the gradient
    /// form μ ∇u n − p n = 0 that a DOLFINx user would get by default).
    Parallel,
}

/// What a Poiseuille run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Poiseuille {
    /// Unknowns.
    pub dofs: usize,
    /// Elements.
    pub elements: usize,
    /// Inflow rate Q (cm³/s).
    pub inflow: f64,
    /// Outflow rate (cm³/s).
    pub outflow: f64,
    /// Drop of the section-mean pressure from z = 1 to z = 4 (dyn/cm²), from the mean
    /// pressure gradient over the slab.
    pub pressure_drop: f64,
    /// 8μ·3·Q/(πR⁴).
    pub pressure_drop_exact: f64,
    /// The largest relative error of the mean pressure gradient over the unit slabs
    /// 1 < z < 2, 2 < z < 3, 3 < z < 4 (the spread that averaging over 1 < z < 4 hides).
    pub slab_error: f64,
    /// Axial velocity on the axis at z = 2.5.
    pub centreline: f64,
    /// 2Q/(πR²).
    pub centreline_exact: f64,
    /// Newton iterations.
    pub newton: usize,
    /// Seconds per Newton iteration (assembly and solve).
    pub seconds_per_iteration: f64,
}

/// Steady Poiseuille flow at Reynolds number `re` (on the diameter and mean velocity) in the
/// pipe R 0.5, L 5 with blood's ρ and μ: parabolic inflow (L²-projected on the inlet), no
/// slip, and the outlet `outlet`.
///
/// # Errors
/// Solver failures.
pub fn poiseuille(
    m: usize,
    nz: usize,
    re: f64,
    outlet: PipeOutlet,
    params: &NewtonParams,
) -> Result<Poiseuille, FluidError> {
    let (radius, length) = (0.5, 5.0);
    let fluid = Fluid::BLOOD;
    let mean = re * fluid.viscosity / (fluid.density * 2.0 * radius);
    let umax = 2.0 * mean;
    let mut s = FluidSolver::new(pipe(radius, length, m, nz), fluid, Stabilization::default())?;
    s.set_velocity(&["inlet"], |x| {
        let r2 = (x[0] * x[0] + x[1] * x[1]) / (radius * radius);
        [0.0, 0.0, umax * (1.0 - r2).max(0.0)]
    })?;
    match outlet {
        PipeOutlet::TractionFree => {
            s.add_traction("outlet", 0.0, 0.5)?;
        }
        PipeOutlet::Parallel => {
            // σn·n = 0 is the natural condition: no traction face is needed.
            s.set_velocity_components(&["outlet"], [true, true, false], |_| [0.0; 3])?;
        }
    }
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    let info = s.solve_steady(params)?;
    let inflow = -s.flow_rate("inlet")?;
    let outflow = s.flow_rate("outlet")?;
    let (_, grad) = s.mean_pressure_gradient(|x| x[2] > 1.0 && x[2] < 4.0)?;
    let uc = s.probe([0.0, 0.0, 2.5]).expect("inside").0[2];
    let r4 = radius.powi(4);
    let exact_gradient = 8.0 * fluid.viscosity * inflow / (std::f64::consts::PI * r4);
    let mut slab_error = 0.0f64;
    for lo in [1.0, 2.0, 3.0] {
        let (_, g) = s.mean_pressure_gradient(|x| x[2] > lo && x[2] < lo + 1.0)?;
        slab_error = slab_error.max((-g[2] / exact_gradient - 1.0).abs());
    }
    Ok(Poiseuille {
        slab_error,
        dofs: s.num_dofs(),
        elements: s.num_elements(),
        inflow,
        outflow,
        pressure_drop: -3.0 * grad[2],
        pressure_drop_exact: 3.0 * exact_gradient,
        centreline: uc,
        centreline_exact: 2.0 * inflow / (std::f64::consts::PI * radius * radius),
        newton: info.iterations,
        seconds_per_iteration: (info.assembly_seconds + info.solve_seconds)
            / info.iterations.max(1) as f64,
    })
}

pub(super) fn poiseuille_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    use PipeOutlet::{Parallel, TractionFree};
    // (across per patch, along, outlet, checked): the flow is uniform along z, so a few
    // elements along suffice (the slabs 1 < z < 4 must be unions of elements).
    let meshes: &[(usize, usize, PipeOutlet, bool)] = if quick {
        &[(3, 5, TractionFree, true), (4, 5, Parallel, true)]
    } else {
        &[
            (2, 10, TractionFree, false),
            (3, 15, TractionFree, true),
            (4, 20, TractionFree, true),
            (6, 30, TractionFree, true),
            (4, 5, Parallel, true),
            (4, 20, Parallel, true),
        ]
    };
    let mut out = Vec::new();
    for &(m, nz, outlet, checked) in meshes {
        let r = poiseuille(m, nz, 100.0, outlet, &NewtonParams::default())?;
        let tol = |t: f64| if checked { t } else { f64::INFINITY };
        // Regression guards, about 3 × the errors reached (Δp, u_c, slab ∂p/∂z); none where
        // that exceeds the tolerance (traction-free outlet at 3 × 3 × 5: 3.1e-3 and 3.1e-3).
        let (g_dp, g_u, g_slab) = match (m, outlet) {
            (3, TractionFree) if nz >= 15 => (3.2e-3, 4.3e-3, 1.0),
            (4, TractionFree) => (2.1e-3, 2.4e-3, 1.0),
            (6, TractionFree) => (1.1e-3, 4e-4, 1.0),
            (4, Parallel) if nz <= 5 => (1.7e-5, 2.2e-3, 3.7e-4),
            (4, Parallel) => (1.8e-4, 2.3e-3, 2.8e-4),
            _ => (1.0, 1.0, 1.0),
        };
        let mesh = format!(
            "{} elements, {} unknowns, {outlet:?} outlet",
            r.elements, r.dofs
        );
        out.push(
            Check::new(
                "poiseuille",
                format!("Δp(z 1→4), {mesh}"),
                r.pressure_drop,
                r.pressure_drop_exact,
                tol(5e-3),
            )
            .guard(g_dp),
        );
        out.push(
            Check::new(
                "poiseuille",
                format!("centreline u_z, {mesh}"),
                r.centreline,
                r.centreline_exact,
                tol(5e-3),
            )
            .guard(g_u),
        );
        out.push(
            Check::new(
                "poiseuille",
                format!("outflow, {mesh}"),
                r.outflow,
                r.inflow,
                tol(1e-6),
            )
            // Reached: at most 1.9e-8 (the Newton tolerance's share).
            .guard(6e-8),
        );
        if outlet == Parallel {
            // The DOLFINx pressure-drop error at 39,000 unknowns (measured with DOLFINx 0.11,
            // P2–P1 + MUMPS, outside this repository), on every unit slab.
            out.push(
                Check::new(
                    "poiseuille",
                    format!("largest unit-slab ∂p/∂z error, {mesh}"),
                    r.slab_error,
                    0.0,
                    tol(3.7e-4),
                )
                .guard(g_slab),
            );
        }
    }
    Ok(out)
}

/// Complex numbers as (re, im), for the Womersley solution.
pub(super) type C = (f64, f64);

pub(super) fn cmul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

pub(super) fn cdiv(a: C, b: C) -> C {
    let d = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
}

/// J₀(z) = Σₖ (−z²/4)ᵏ/(k!)², summed until the terms fall below 1e-17 of the largest (|z| ≲ 20).
pub fn bessel_j0(z: C) -> C {
    let q = cmul(z, z);
    let q = (-0.25 * q.0, -0.25 * q.1);
    let mut term: C = (1.0, 0.0);
    let mut sum: C = (1.0, 0.0);
    let mut big = 1.0f64;
    for k in 1..200 {
        term = cmul(term, q);
        let kk = (k * k) as f64;
        term = (term.0 / kk, term.1 / kk);
        sum = (sum.0 + term.0, sum.1 + term.1);
        let t = term.0.hypot(term.1);
        big = big.max(t);
        if t < 1e-17 * big {
            break;
        }
    }
    sum
}

/// The Womersley profile: for −∂p/∂z = Re(A e^{iωt}) in a rigid pipe of radius R,
/// u_z = Re(W(r) e^{iωt}) with W(r) = A/(iωρ) (1 − J₀(κ r/R)/J₀(κ)), κ = i^{3/2} α,
/// α = R √(ω/ν).
pub fn womersley_profile(a: f64, omega: f64, fluid: Fluid, radius: f64, r: f64) -> C {
    let alpha = radius * (omega * fluid.density / fluid.viscosity).sqrt();
    let phase = 0.75 * std::f64::consts::PI;
    let kappa = (alpha * phase.cos(), alpha * phase.sin());
    let s = r / radius;
    let ratio = cdiv(bessel_j0((kappa.0 * s, kappa.1 * s)), bessel_j0(kappa));
    // A/(iωρ) = −i A/(ωρ).
    let f = (0.0, -a / (omega * fluid.density));
    cmul(f, (1.0 - ratio.0, -ratio.1))
}

/// What a Womersley run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Womersley {
    /// Unknowns.
    pub dofs: usize,
    /// Womersley number.
    pub alpha: f64,
    /// Centreline velocity amplitude over the last period (cm/s) and the analytic one.
    pub amplitude: (f64, f64),
    /// Phase of the centreline velocity against the driving gradient (degrees), and analytic.
    pub phase: (f64, f64),
    /// Newton iterations per step (mean).
    pub newton_per_step: f64,
}

impl Womersley {
    /// |A_h e^{iφ_h} − A e^{iφ}|/A: the relative error of the computed centreline phasor.
    pub fn complex_error(&self) -> f64 {
        phasor_distance(
            self.amplitude.0,
            self.phase.0,
            self.amplitude.1,
            self.phase.1,
        ) / self.amplitude.1
    }

    /// The distance of this run's phasor from `other`'s, relative to the analytic amplitude.
    pub fn complex_distance(&self, other: &Womersley) -> f64 {
        phasor_distance(
            self.amplitude.0,
            self.phase.0,
            other.amplitude.0,
            other.phase.0,
        ) / self.amplitude.1
    }
}

pub(super) fn phasor_distance(a1: f64, p1: f64, a2: f64, p2: f64) -> f64 {
    let (s1, c1) = p1.to_radians().sin_cos();
    let (s2, c2) = p2.to_radians().sin_cos();
    (a1 * c1 - a2 * c2).hypot(a1 * s1 - a2 * s2)
}

/// Womersley flow at α = 8: pipe R 0.5, length 1 (the flow is uniform along z), `m` × `m`
/// elements per patch across and 2 along, blood; −∂p/∂z = A cos ωt as a body force, no slip,
/// the ends free in the normal direction (zero pressure) with the tangential velocity held at
/// zero, so that the exact solution satisfies every boundary condition; ρ∞ = 0.5.
///
/// # Errors
/// Solver failures.
pub fn womersley(
    m: usize,
    steps_per_period: usize,
    periods: usize,
) -> Result<Womersley, FluidError> {
    womersley_on(m, steps_per_period, periods, 0.0)
}

/// [`womersley`] on a mesh whose interior moves with the displacement
/// d = `amp` sin ωt (1 − r²/R²) sin(πz/L) (e_x/2 + e_z) at the control points (zero on the
/// boundary, whose control points lie on it).
///
/// # Errors
/// Solver failures.
pub fn womersley_on(
    m: usize,
    steps_per_period: usize,
    periods: usize,
    amp: f64,
) -> Result<Womersley, FluidError> {
    let (radius, length, alpha_w, a) = (0.5, 1.0, 8.0, 100.0);
    let fluid = Fluid::BLOOD;
    let omega = alpha_w * alpha_w * fluid.viscosity / (fluid.density * radius * radius);
    let period = 2.0 * std::f64::consts::PI / omega;
    let dt = period / steps_per_period as f64;
    let mut s = FluidSolver::new(pipe(radius, length, m, 2), fluid, Stabilization::default())?;
    s.set_velocity_components(&["inlet", "outlet"], [true, true, false], |_| [0.0; 3])?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    s.add_traction("inlet", 0.0, 0.0)?;
    s.add_traction("outlet", 0.0, 0.0)?;
    let exact = |x: [f64; 3]| womersley_profile(a, omega, fluid, radius, x[0].hypot(x[1]));
    // At t = 0: u = Re W, ∂u/∂t = Re(iω W) = −ω Im W.
    s.set_initial(
        |x| [0.0, 0.0, exact(x).0],
        |x| [0.0, 0.0, -omega * exact(x).1],
    )?;
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let params = NewtonParams {
        rtol: 1e-6,
        ..NewtonParams::default()
    };
    let steps = steps_per_period * periods;
    let mut hist = Vec::with_capacity(steps);
    let mut newton = 0;
    let probe = [0.0, 0.0, 0.5 * length];
    let (x0, _) = s.mesh().global_points();
    let shape: Vec<f64> = x0
        .iter()
        .map(|p| {
            let r2 = (p[0] * p[0] + p[1] * p[1]) / (radius * radius);
            let v = (1.0 - r2).max(0.0) * (std::f64::consts::PI * p[2] / length).sin();
            if v.abs() < 1e-12 { 0.0 } else { v }
        })
        .collect();
    for n in 0..steps {
        let t_af = (n as f64 + ga.alpha_f) * dt;
        s.set_body_force([0.0, 0.0, a * (omega * t_af).cos()]);
        if amp != 0.0 {
            let (sn, cs) = (omega * t_af).sin_cos();
            let x: Vec<[f64; 3]> = x0
                .iter()
                .zip(&shape)
                .map(|(p, f)| [p[0] + 0.5 * amp * sn * f, p[1], p[2] + amp * sn * f])
                .collect();
            let v: Vec<f64> = shape
                .iter()
                .flat_map(|f| [0.5 * amp * omega * cs * f, 0.0, amp * omega * cs * f])
                .collect();
            s.set_mesh_motion(&x, &v)?;
        }
        let info = s.step(dt, ga, &params)?;
        newton += info.iterations;
        let t = (n + 1) as f64 * dt;
        hist.push((t, s.probe(probe).expect("the axis is inside").0[2]));
    }
    // Least squares u ≈ c₀ + b cos ωt + c sin ωt over the last period.
    let last = &hist[hist.len() - steps_per_period..];
    let mut ata = [[0.0; 3]; 3];
    let mut atb = [0.0; 3];
    for &(t, u) in last {
        let row = [1.0, (omega * t).cos(), (omega * t).sin()];
        for i in 0..3 {
            atb[i] += row[i] * u;
            for j in 0..3 {
                ata[i][j] += row[i] * row[j];
            }
        }
    }
    let (_, inv) = iga::assembly::det_inv(&ata);
    let coef: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| inv[i][j] * atb[j]).sum());
    let w0 = exact([0.0; 3]);
    Ok(Womersley {
        dofs: s.num_dofs(),
        alpha: alpha_w,
        amplitude: (coef[1].hypot(coef[2]), w0.0.hypot(w0.1)),
        phase: (
            (-coef[2]).atan2(coef[1]).to_degrees(),
            w0.1.atan2(w0.0).to_degrees(),
        ),
        newton_per_step: newton as f64 / steps as f64,
    })
}

/// Uniform flow U = (0.3, −0.2, 1) on the pipe (`m` per patch, 2 along) whose control points
/// all move with d = A sin ωt (sin(2x + z), cos(y − z), sin(x + y)), A = 0.02 (boundary
/// included), U prescribed on every boundary, over `steps` generalized-α steps: the largest
/// deviation of any velocity coefficient from U, and of any pressure coefficient from 0.
///
/// # Errors
/// Solver failures.
pub fn uniform_on_moving_mesh(m: usize, steps: usize) -> Result<(f64, f64), FluidError> {
    let u0 = [0.3, -0.2, 1.0];
    let mut s = FluidSolver::new(pipe(0.5, 1.0, m, 2), Fluid::BLOOD, Stabilization::default())?;
    s.set_velocity(&["inlet", "outlet", "lumen"], |_| u0)?;
    s.set_initial(|_| u0, |_| [0.0; 3])?;
    let (x0, _) = s.mesh().global_points();
    let (omega, dt, amp) = (7.0, 0.01, 0.02);
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let params = NewtonParams {
        rtol: 1e-12,
        atol: 1e-13,
        ..NewtonParams::default()
    };
    let f = |p: &[f64; 3]| {
        [
            (2.0 * p[0] + p[2]).sin(),
            (p[1] - p[2]).cos(),
            (p[0] + p[1]).sin(),
        ]
    };
    let mut worst = (0.0f64, 0.0f64);
    for n in 0..steps {
        let t = (n as f64 + ga.alpha_f) * dt;
        let (sn, cs) = (omega * t).sin_cos();
        let x: Vec<[f64; 3]> = x0
            .iter()
            .map(|p| {
                let g = f(p);
                [
                    p[0] + amp * sn * g[0],
                    p[1] + amp * sn * g[1],
                    p[2] + amp * sn * g[2],
                ]
            })
            .collect();
        let v: Vec<f64> = x0
            .iter()
            .flat_map(|p| f(p).map(|g| amp * omega * cs * g))
            .collect();
        s.set_mesh_motion(&x, &v)?;
        s.step(dt, ga, &params)?;
        for (k, c) in s.state().iter().enumerate() {
            if k % 4 == 3 {
                worst.1 = worst.1.max(c.abs());
            } else {
                worst.0 = worst.0.max((c - u0[k % 4]).abs());
            }
        }
    }
    Ok(worst)
}

pub(super) fn ale_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    let (m, steps) = if quick { (3, 32) } else { (3, 64) };
    let fixed = womersley_on(m, steps, 1, 0.0)?;
    let moving = womersley_on(m, steps, 1, 0.1)?;
    let what = format!("{} unknowns, T/{steps}", fixed.dofs);
    // The moving-mesh phasor must lie within the fixed run's own error of the fixed one.
    let e_fixed = fixed.complex_error();
    let mut out = vec![Check::new(
        "ale",
        format!(
            "|moving − fixed| centreline phasor / amplitude ({what}); tolerance: the fixed run's error against Womersley"
        ),
        moving.complex_distance(&fixed),
        0.0,
        e_fixed,
    )
    // Reached: 5.9e-4 at T/64, 1.9e-3 at T/32.
    .guard(if steps >= 64 { 1.8e-3 } else { 5.8e-3 })];
    let (du, dp) = uniform_on_moving_mesh(2, if quick { 5 } else { 20 })?;
    out.push(
        Check::new(
            "ale",
            "uniform flow on a moving mesh: max |u − U|, cm/s",
            du,
            0.0,
            1e-10,
        )
        // Reached: 5.1e-14.
        .guard(2e-13),
    );
    out.push(Check::new(
        "ale",
        "uniform flow on a moving mesh: max |p|, dyn/cm²",
        dp,
        0.0,
        1e-10,
    ));
    Ok(out)
}

pub(super) fn womersley_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    let runs: &[(usize, usize, usize)] = if quick {
        &[(3, 32, 1)]
    } else {
        &[(3, 64, 2), (4, 64, 2)]
    };
    let mut out = Vec::new();
    for &(m, steps, periods) in runs {
        let r = womersley(m, steps, periods)?;
        let what = format!("{} unknowns, T/{steps}", r.dofs);
        // Reached: amplitude within 4.5e-3 (3 × 3 per patch, T/32), 3.7e-3 (T/64), 2.9e-3
        // (4 × 4, T/64); phase within 0.011°, 0.022°, 0.18°.
        let (g_amp, g_phase) = match (m, steps) {
            (3, 32) => (1.35e-2, 0.033),
            (3, _) => (1.1e-2, 0.066),
            _ => (8.6e-3, 0.55),
        };
        out.push(
            Check::new(
                "womersley",
                format!("centreline amplitude, cm/s, {what}"),
                r.amplitude.0,
                r.amplitude.1,
                2e-2,
            )
            .guard(g_amp),
        );
        // The phase error in degrees, as an absolute error against 0.
        out.push(
            Check::new(
                "womersley",
                format!(
                    "centreline phase error, degrees (analytic {:.2}°), {what}",
                    r.phase.1
                ),
                r.phase.0 - r.phase.1,
                0.0,
                3.0,
            )
            .guard(g_phase),
        );
    }
    Ok(out)
}
