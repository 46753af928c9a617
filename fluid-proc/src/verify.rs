//! The fluid's rungs of the verification ladder, each against a reference nobody on the
//! project wrote. Every check has a quick version (the tests) and a full one
//! (`fluid-proc verify`, run by `valsalva verify`).
//!
//! | check | asserts |
//! |---|---|
//! | `womersley` | pipe flow driven by −∂p/∂z = A cos ωt at Womersley number 8 (R 0.5, blood, T = 0.82 s), started from the exact state: centreline velocity amplitude within 2 % and phase within 3° of the Bessel-function solution over the last period |
//! | `ale` | the Womersley flow on a mesh whose interior moves with d = A sin ωt (1 − r²/R²) sin(πz/L) (e_x/2 + e_z), A = 0.1, boundary fixed: the centreline phasor (amplitude and phase) against the fixed-mesh run's within that run's own error against the Bessel solution; uniform flow U on a mesh in arbitrary smooth motion with U on every boundary stays U to 1e-10 |
//! | `resistance` | pipe R 0.5, L 5 driven by an inlet pressure (Re ≈ 3) into a resistance outlet R = 20 (3.3 × the pipe's own, where a lagged outlet pressure diverges): steady Q against p_in/(R + 8μL/(πR⁴)) within 1 %, Newton quadratic (≤ 6 iterations) |
//! | `windkessel` | the RCR outlet's 0-D state under a prescribed sinusoidal flow, advanced as the fluid advances it (level n + αf): pressure against the closed-form periodic response within 0.5 % after the transient |
//! | `immersed-disk` | a rigid disk of shell points (a stub shell) across the pipe R 0.5, L 5 under Δp = 10 dyn/cm² (creeping flow): flow below 1 % of the open pipe's Δp/(8μL/(πR⁴)); a disk of radius 0.25 moving along the axis at 1 cm/s in a pipe open at both ends: mean fluid velocity at its points within 1 % of the disk's (β_NOR 2000, β_TAN 200 g/(cm² s), the paper's values on M1); and 10 mmHg ramped over 2 ms and held, stepped at Δt 1e-4 from rest with the coupler's multiplier update after every step ([`immersed_disk_transient`]): the largest |flow| after the ramp below 1 % of the open pipe's, the time-mean λ reported against Δp |
//! | `backflow` | flow reversal at a traction-free outlet ([`backflow`]: pipe from rest, inlet pressure 5000 sin(2πt/0.4 s), peak Re ≈ 1,100, Δt 4e-3, 100 steps on 2 × 2 × 10 per patch): with γ = 0.5 every step converges through the reversal; with γ = 0 the run fails before the end (the uncontrolled energy entering through the outlet) |
//! | `schafer-turek` | the 3D-1Z benchmark (steady Re 20 past a cylinder spanning a channel of square section, [`crate::schafer_turek`]): c_D in [6.05, 6.25], c_L in [0.008, 0.010], Δp in [0.165, 0.175] (the benchmark's ranges; reference = the range's middle, tolerance = its half-width); full: three refinement levels (1,968, 6,696 and 23,940 elements), every value asserted on each except c_L on the coarsest; quick: the coarser level, c_D and Δp asserted, c_L reported |
//! | `poiseuille` | steady pipe flow at Re 100 (R 0.5, L 5, parabolic inflow), with a traction-free outlet and with a parallel-outflow one ([`PipeOutlet`]): drop of the section-mean pressure from z = 1 to z = 4 against 8μLQ/(πR⁴) within 0.5 %, centreline velocity against 2Q/(πR²) within 0.5 %, outflow = inflow to 1e-6 (the Newton tolerance); with the parallel outlet, which Poiseuille flow satisfies, the mean ∂p/∂z of every unit slab in 1 < z < 4 within 3.7e-4 (DOLFINx's pressure-drop error at 39,000 unknowns in issue 5) |

use timeint::multiplier::{Multiplier, normal_mismatch};

use crate::FluidError;
use crate::solver::{FluidSolver, NewtonParams};
use crate::vms::{Fluid, Stabilization};

pub use protocol::verify::Check;

/// Names of the checks, in ladder order.
pub const CHECKS: &[&str] = &[
    "poiseuille",
    "womersley",
    "ale",
    "resistance",
    "windkessel",
    "immersed-disk",
    "backflow",
    "schafer-turek",
];

/// Runs the check `name` (quick or full).
///
/// # Errors
/// An unknown name; solver failures.
pub fn run(name: &str, quick: bool) -> Result<Vec<Check>, FluidError> {
    match name {
        "poiseuille" => poiseuille_check(quick),
        "womersley" => womersley_check(quick),
        "ale" => ale_check(quick),
        "resistance" => resistance_check(quick),
        "windkessel" => windkessel_check(quick),
        "immersed-disk" => disk_check(quick),
        "backflow" => backflow_check(quick),
        "schafer-turek" => schafer_turek_check(quick),
        _ => Err(FluidError::parameter(
            "check",
            format!("unknown check `{name}` (known: {})", CHECKS.join(", ")),
        )),
    }
}

/// `fluid-proc verify [CHECK…] [--quick] [--json]`: runs the checks, prints a table (or one
/// JSON array of [`Check`]s), exits non-zero if one fails or errs.
pub fn main(args: &[String]) -> std::process::ExitCode {
    protocol::verify::main("fluid-proc", args, CHECKS, run)
}

/// The O-grid pipe refined uniformly (see [`ogrid_pipe`]).
pub use iga::multipatch::ogrid_pipe as pipe;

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

fn poiseuille_check(quick: bool) -> Result<Vec<Check>, FluidError> {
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
        let mesh = format!(
            "{} elements, {} unknowns, {outlet:?} outlet",
            r.elements, r.dofs
        );
        out.push(Check::new(
            "poiseuille",
            format!("Δp(z 1→4), {mesh}"),
            r.pressure_drop,
            r.pressure_drop_exact,
            tol(5e-3),
        ));
        out.push(Check::new(
            "poiseuille",
            format!("centreline u_z, {mesh}"),
            r.centreline,
            r.centreline_exact,
            tol(5e-3),
        ));
        out.push(Check::new(
            "poiseuille",
            format!("outflow, {mesh}"),
            r.outflow,
            r.inflow,
            tol(1e-6),
        ));
        if outlet == Parallel {
            // The DOLFINx pressure-drop error at 39,000 unknowns (issue 5), on every unit slab.
            out.push(Check::new(
                "poiseuille",
                format!("largest unit-slab ∂p/∂z error, {mesh}"),
                r.slab_error,
                0.0,
                tol(3.7e-4),
            ));
        }
    }
    Ok(out)
}

/// Complex numbers as (re, im), for the Womersley solution.
type C = (f64, f64);

fn cmul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

fn cdiv(a: C, b: C) -> C {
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

fn phasor_distance(a1: f64, p1: f64, a2: f64, p2: f64) -> f64 {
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

fn ale_check(quick: bool) -> Result<Vec<Check>, FluidError> {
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
    )];
    let (du, dp) = uniform_on_moving_mesh(2, if quick { 5 } else { 20 })?;
    out.push(Check::new(
        "ale",
        "uniform flow on a moving mesh: max |u − U|, cm/s".into(),
        du,
        0.0,
        1e-10,
    ));
    out.push(Check::new(
        "ale",
        "uniform flow on a moving mesh: max |p|, dyn/cm²".into(),
        dp,
        0.0,
        1e-10,
    ));
    Ok(out)
}

fn womersley_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    let runs: &[(usize, usize, usize)] = if quick {
        &[(3, 32, 1)]
    } else {
        &[(3, 64, 2), (4, 64, 2)]
    };
    let mut out = Vec::new();
    for &(m, steps, periods) in runs {
        let r = womersley(m, steps, periods)?;
        let what = format!("{} unknowns, T/{steps}", r.dofs);
        out.push(Check::new(
            "womersley",
            format!("centreline amplitude, cm/s, {what}"),
            r.amplitude.0,
            r.amplitude.1,
            2e-2,
        ));
        // The phase error in degrees, as an absolute error against 0.
        out.push(Check::new(
            "womersley",
            format!(
                "centreline phase error, degrees (analytic {:.2}°), {what}",
                r.phase.1
            ),
            r.phase.0 - r.phase.1,
            0.0,
            3.0,
        ));
    }
    Ok(out)
}

/// What a resistance run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Resistance {
    /// Outflow rate (cm³/s).
    pub flow: f64,
    /// p_in/(R + R_pipe).
    pub flow_exact: f64,
    /// Newton iterations.
    pub newton: usize,
}

/// Steady flow through the pipe R 0.5, L 5 (blood) from an inlet at pressure `p_in` into a
/// resistance outlet p = R Q (backflow γ 0.5 there, none at the inlet).
///
/// # Errors
/// Solver failures.
pub fn resistance(
    m: usize,
    nz: usize,
    p_in: f64,
    r: f64,
    params: &NewtonParams,
) -> Result<Resistance, FluidError> {
    resistance_in(5.0, m, nz, p_in, r, params)
}

/// [`resistance`] in a pipe of length `length`.
///
/// # Errors
/// Solver failures.
pub fn resistance_in(
    length: f64,
    m: usize,
    nz: usize,
    p_in: f64,
    r: f64,
    params: &NewtonParams,
) -> Result<Resistance, FluidError> {
    let radius = 0.5;
    let fluid = Fluid::BLOOD;
    let mut s = FluidSolver::new(pipe(radius, length, m, nz), fluid, Stabilization::default())?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    s.add_traction("inlet", p_in, 0.0)?;
    let out = s.add_traction("outlet", 0.0, 0.5)?;
    s.set_resistance(out, 0.0, r);
    let info = s.solve_steady(params)?;
    let r_pipe = 8.0 * fluid.viscosity * length / (std::f64::consts::PI * radius.powi(4));
    Ok(Resistance {
        flow: s.flow_rate("outlet")?,
        flow_exact: p_in / (r + r_pipe),
        newton: info.iterations,
    })
}

fn resistance_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    let meshes: &[(usize, usize)] = if quick {
        &[(3, 10)]
    } else {
        &[(3, 10), (4, 20)]
    };
    let mut out = Vec::new();
    for &(m, nz) in meshes {
        // p_in such that Re ≈ 3 on the diameter (the entrance's kinetic-energy loss, of order
        // ρU², stays below 1e-3 of p_in).
        let r = resistance(m, nz, 2.0, 20.0, &NewtonParams::default())?;
        out.push(Check::new(
            "resistance",
            format!("steady Q, cm³/s ({m}×{m}×{nz} per patch)"),
            r.flow,
            r.flow_exact,
            1e-2,
        ));
        // An upper bound, not a reference value: the count itself is the error measure.
        let n = r.newton as f64;
        out.push(Check {
            case: "resistance".into(),
            quantity: "Newton iterations (at most 6)".into(),
            computed: n,
            reference: 6.0,
            error: n,
            tolerance: 6.0,
            pass: r.newton <= 6,
        });
    }
    Ok(out)
}

/// The RCR outlet under Q(t) = Q₀ sin ωt, advanced over `periods` periods at `steps` per period
/// with the generalized-α level αf of ρ∞ = `rho_inf`; returns the largest relative deviation of
/// the pressure at the levels n + αf over the last period from the closed-form periodic response
/// p = Re{(R_p + R_d/(1 + iωR_dC)) Q̂ e^{iωt}}, relative to its amplitude.
pub fn windkessel(steps: usize, periods: usize, rho_inf: f64) -> f64 {
    // Aortic values (CGS): R_p 100, R_d 1300 dyn s/cm⁵, C 1e-3 cm⁵/dyn (τ = R_d C = 1.3 s).
    let (rp, rd, c) = (100.0, 1300.0, 1e-3);
    let (q0, period) = (100.0, 0.86);
    let omega = 2.0 * std::f64::consts::PI / period;
    let mut w = crate::solver::Rcr {
        rp,
        c,
        rd,
        pd: 0.0,
        pc: 0.0,
    };
    let af = timeint::GenAlpha::from_rho_inf(rho_inf).alpha_f;
    let dt = period / steps as f64;
    // Z = R_p + R_d/(1 + iωR_dC).
    let den = 1.0 + (omega * rd * c).powi(2);
    let z = (rp + rd / den, -rd * omega * rd * c / den);
    let amp = q0 * z.0.hypot(z.1);
    let mut worst = 0.0f64;
    for n in 0..steps * periods {
        let t = (n as f64 + af) * dt;
        let q = q0 * (omega * t).sin();
        let (p, _) = w.pressure(q, Some(dt), af);
        // Re{Z Q̂ e^{iωt}} with Q̂ = −i Q₀ (Q₀ sin ωt = Re(−i Q₀ e^{iωt})).
        let exact = q0 * (z.0 * (omega * t).sin() + z.1 * (omega * t).cos());
        if n >= steps * (periods - 1) {
            worst = worst.max((p - exact).abs() / amp);
        }
        w.advance(q, dt, af);
    }
    worst
}

fn windkessel_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    // Twenty periods (≈ 13 R_dC): the transient decays to e^{−13} ≈ 2e-6 of its start.
    let runs: &[(usize, f64)] = if quick {
        &[(200, 1.0)]
    } else {
        &[(200, 1.0), (200, 0.5), (8600, 0.5)]
    };
    Ok(runs
        .iter()
        .map(|&(steps, rho)| {
            let e = windkessel(steps, 20, rho);
            Check::new(
                "windkessel",
                format!("max |p − p_exact|/amplitude over the 20th period (T/{steps}, ρ∞ {rho})"),
                e,
                0.0,
                5e-3,
            )
        })
        .collect())
}

/// Points of the disk r ≤ `radius` in the plane z = `z`: Gauss–Legendre in r (`nr`), uniform
/// in θ (`nt`), normals e_z, area weights r w_r Δθ, velocity `v`, λ = 0.
pub fn disk_points(
    radius: f64,
    z: f64,
    nr: usize,
    nt: usize,
    v: [f64; 3],
) -> crate::solver::Immersed {
    let rule = iga::quadrature::GaussLegendre::new(nr);
    let (mut rs, mut ws) = (vec![0.0; nr], vec![0.0; nr]);
    rule.map_into(0.0, radius, &mut rs, &mut ws);
    let mut pts = crate::solver::Immersed {
        beta_nor: 2000.0,
        beta_tan: 200.0,
        ..Default::default()
    };
    let dth = 2.0 * std::f64::consts::PI / nt as f64;
    for (r, wr) in rs.iter().zip(&ws) {
        for k in 0..nt {
            let th = (k as f64 + 0.5) * dth;
            pts.x.push([r * th.cos(), r * th.sin(), z]);
            pts.u.push(v);
            pts.n.push([0.0, 0.0, 1.0]);
            pts.w.push(r * wr * dth);
            pts.lambda.push(0.0);
        }
    }
    pts
}

/// What the immersed-disk runs measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Disk {
    /// Flow through the blocked pipe (cm³/s).
    pub blocked: f64,
    /// The open pipe's Poiseuille flow at the same Δp (cm³/s).
    pub open: f64,
    /// Mean axial fluid velocity at the moving disk's points, and the disk's.
    pub dragged: (f64, f64),
    /// Seconds per Newton iteration of the blocked run, and the share of the immersed terms
    /// in an assembly.
    pub seconds_per_iteration: f64,
}

/// The two immersed-disk runs on the pipe with `m` × `m` × `nz` elements per patch, the
/// blocked one under the pressure difference `dp` (dyn/cm²).
///
/// # Errors
/// Solver failures.
pub fn immersed_disk(m: usize, nz: usize, dp: f64) -> Result<Disk, FluidError> {
    let (radius, length) = (0.5, 5.0);
    let fluid = Fluid::BLOOD;
    // Points about four per element across.
    let (nr, nt) = (8 * m, 32 * m);
    let mut s = FluidSolver::new(pipe(radius, length, m, nz), fluid, Stabilization::default())?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    s.add_traction("inlet", dp, 0.0)?;
    s.add_traction("outlet", 0.0, 0.5)?;
    s.set_immersed(disk_points(radius, 0.5 * length, nr, nt, [0.0; 3]), false)?;
    let info = s.solve_steady(&NewtonParams::default())?;
    let blocked = s.flow_rate("outlet")?;
    let open = dp * std::f64::consts::PI * radius.powi(4) / (8.0 * fluid.viscosity * length);
    // The moving disk: both ends open at zero pressure.
    let mut s = FluidSolver::new(pipe(radius, length, m, nz), fluid, Stabilization::default())?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    s.add_traction("inlet", 0.0, 0.5)?;
    s.add_traction("outlet", 0.0, 0.5)?;
    let v = 1.0;
    s.set_immersed(
        disk_points(0.25, 0.5 * length, nr, nt, [0.0, 0.0, v]),
        false,
    )?;
    s.solve_steady(&NewtonParams::default())?;
    let uf = s.immersed_velocity();
    let pts = disk_points(0.25, 0.5 * length, nr, nt, [0.0, 0.0, v]);
    let area: f64 = pts.w.iter().sum();
    let mean = uf.iter().zip(&pts.w).map(|(u, w)| u[2] * w).sum::<f64>() / area;
    Ok(Disk {
        blocked,
        open,
        dragged: (mean, v),
        seconds_per_iteration: (info.assembly_seconds + info.solve_seconds)
            / info.iterations.max(1) as f64,
    })
}

/// What the immersed-disk transient at a physiological pressure difference measured.
#[derive(Clone, Debug, PartialEq)]
pub struct DiskTransient {
    /// The open pipe's Poiseuille flow at the final Δp (cm³/s).
    pub open: f64,
    /// The largest |outflow| once the pressure difference is fully applied (cm³/s).
    pub largest_leak: f64,
    /// The area-mean multiplier λ over the hold (the disk's share of the load; dyn/cm²),
    /// time-averaged over the steps after the ramp.
    pub mean_lambda: f64,
    /// Steps taken and the Newton iterations they needed.
    pub steps: usize,
    /// Newton iterations in all.
    pub newton: usize,
}

/// 1 mmHg in dyn/cm².
pub const MMHG: f64 = 1333.22;

/// The blocked pipe as an FSI run sees it: a rigid disk of shell points across the pipe
/// R 0.5, L 5 (`m` × `m` × `nz` per patch), an inlet pressure ramped linearly from 0 to `dp`
/// over `ramp` seconds then held, traction-free outlet with backflow stabilization, steps of
/// `dt` from rest (ρ∞ 0.5), and after every step the semi-implicit multiplier update of the
/// coupler, λ ← λ + β_NOR (u − u_s)·n at each point (Kamensky et al. 2015). The steady
/// problem at 10 mmHg has no converging Newton iteration here: what leaks past a disk held by
/// penalty alone forms jets at Reynolds numbers in the hundreds; the multiplier takes the
/// load instead, as in the coupled runs.
///
/// # Errors
/// Solver failures.
pub fn immersed_disk_transient(
    m: usize,
    nz: usize,
    dp: f64,
    dt: f64,
    steps: usize,
    ramp: f64,
) -> Result<DiskTransient, FluidError> {
    let (radius, length) = (0.5, 5.0);
    let fluid = Fluid::BLOOD;
    let mut s = FluidSolver::new(pipe(radius, length, m, nz), fluid, Stabilization::default())?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    let inlet = s.add_traction("inlet", 0.0, 0.5)?;
    s.add_traction("outlet", 0.0, 0.5)?;
    s.set_immersed(
        disk_points(radius, 0.5 * length, 8 * m, 32 * m, [0.0; 3]),
        false,
    )?;
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let params = NewtonParams {
        rtol: 1e-6,
        ..NewtonParams::default()
    };
    let open = dp * std::f64::consts::PI * radius.powi(4) / (8.0 * fluid.viscosity * length);
    let (mut largest_leak, mut lambda_sum, mut held, mut newton) = (0.0f64, 0.0, 0usize, 0);
    for n in 0..steps {
        let t = (n as f64 + ga.alpha_f) * dt;
        s.set_pressure(inlet, dp * (t / ramp).min(1.0));
        newton += s.step(dt, ga, &params)?.iterations;
        // The coupler's update (timeint::multiplier) with its default r = 0.
        let flat = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
        let uf = flat(&s.immersed_velocity());
        let pts = s.immersed().expect("the disk is set");
        let mismatch = normal_mismatch(&uf, &flat(&pts.u), Some(&flat(&pts.n)), 3);
        let mut lambda = pts.lambda.clone();
        Multiplier {
            beta: pts.beta_nor,
            r: 0.0,
        }
        .update(&mut lambda, &mismatch, dt);
        let area: f64 = pts.w.iter().sum();
        let mean = lambda.iter().zip(&pts.w).map(|(l, w)| l * w).sum::<f64>() / area;
        s.set_immersed_multipliers(&lambda)?;
        if n as f64 * dt >= ramp {
            largest_leak = largest_leak.max(s.flow_rate("outlet")?.abs());
            lambda_sum += mean;
            held += 1;
        }
    }
    Ok(DiskTransient {
        open,
        largest_leak,
        mean_lambda: lambda_sum / held.max(1) as f64,
        steps,
        newton,
    })
}

fn disk_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    // Steady, Δp = 10 dyn/cm²: creeping flow, where the blocked and the open flow are both
    // linear in Δp, so their ratio is that at any Δp for which the blocked flow stays
    // creeping; a penalty-only disk (λ = 0). At the 10 mmHg the steady Newton
    // iteration diverges: that case runs as a transient with multiplier updates.
    let meshes: &[(usize, usize)] = if quick {
        &[(4, 10)]
    } else {
        &[(3, 10), (4, 10), (5, 10)]
    };
    let mut out = Vec::new();
    // 10 mmHg as an FSI run applies it: ramped over 2 ms, held, Δt 1e-4, the multiplier
    // updated after every step.
    let transient: &[(usize, usize)] = if quick {
        &[(30, 3)]
    } else {
        &[(60, 3), (60, 4)]
    };
    for &(steps, m) in transient {
        let d = immersed_disk_transient(m, 10, 10.0 * MMHG, 1e-4, steps, 2e-3)?;
        let mesh = format!("{m}×{m}×10 per patch, {steps} steps of 1e-4 s");
        out.push(Check::new(
            "immersed-disk",
            format!("largest |flow| / open-pipe flow at 10 mmHg after the ramp (≤ 1 %), {mesh}"),
            d.largest_leak / d.open,
            0.0,
            1e-2,
        ));
        out.push(Check::new(
            "immersed-disk",
            format!("time-mean λ over the hold / Δp (reported), {mesh}"),
            d.mean_lambda / (10.0 * MMHG),
            1.0,
            f64::INFINITY,
        ));
    }
    for &(m, nz) in meshes {
        let d = immersed_disk(m, nz, 10.0)?;
        let mesh = format!("{m}×{m}×{nz} per patch");
        // The steady penalty-only leak is the PSPG flow through the cut elements, which
        // shrinks with h (1.34 %, 0.99 %, 0.65 % at 3, 4, 5 per patch): asserted from 4 per
        // patch on, the coarsest reported. The 10 mmHg criterion is the transient above.
        let tol = if m >= 4 { 1e-2 } else { f64::INFINITY };
        out.push(Check::new(
            "immersed-disk",
            format!("steady blocked flow / open-pipe flow at Δp 10 dyn/cm², λ = 0, {mesh}"),
            d.blocked / d.open,
            0.0,
            tol,
        ));
        out.push(Check::new(
            "immersed-disk",
            format!("fluid velocity at the moving disk, cm/s, {mesh}"),
            d.dragged.0,
            d.dragged.1,
            1e-2,
        ));
    }
    Ok(out)
}

/// What a backflow run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Backflow {
    /// The outlet's backflow coefficient γ.
    pub gamma: f64,
    /// Steps completed.
    pub steps: usize,
    /// The step whose Newton iteration failed, and the error, if one did.
    pub failed: Option<(usize, String)>,
    /// The largest outflow and the most negative one (the reversal) over the completed steps
    /// (cm³/s).
    pub outflow_range: (f64, f64),
    /// The largest velocity coefficient magnitude seen (cm/s).
    pub peak_velocity: f64,
}

/// Flow reversal at a traction-free outlet: the pipe R 0.5, L 5 (`m` × `m` × `nz` per
/// patch), from rest, driven by an inlet pressure 5000 sin(2πt/0.4 s) dyn/cm² (peak Reynolds
/// number ≈ 1,100 on the diameter), so that in the second half-period the flow enters through
/// the outlet. The inlet, through which flow enters in the first half, keeps γ = 0.5; the
/// outlet has `gamma`. Without backflow stabilization the kinetic energy that enters through
/// the outlet, −½ ∫ (u·n)⁻ |u|², is not controlled and the run blows up; with γ = 0.5 the
/// traction γ ρ (u·n)⁻ u bounds it (Esmaily-Moghadam et al. 2011). A failed step ends the
/// run and is recorded, not returned as an error.
///
/// # Errors
/// Set-up failures.
pub fn backflow(
    gamma: f64,
    m: usize,
    nz: usize,
    dt: f64,
    steps: usize,
) -> Result<Backflow, FluidError> {
    let mut s = FluidSolver::new(
        pipe(0.5, 5.0, m, nz),
        Fluid::BLOOD,
        Stabilization::default(),
    )?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    let inlet = s.add_traction("inlet", 0.0, 0.5)?;
    s.add_traction("outlet", 0.0, gamma)?;
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let params = NewtonParams {
        rtol: 1e-6,
        max_iter: 10,
        ..NewtonParams::default()
    };
    let mut out = Backflow {
        gamma,
        steps: 0,
        failed: None,
        outflow_range: (0.0, 0.0),
        peak_velocity: 0.0,
    };
    for n in 0..steps {
        let t = (n as f64 + ga.alpha_f) * dt;
        s.set_pressure(inlet, 5000.0 * (2.0 * std::f64::consts::PI * t / 0.4).sin());
        if let Err(e) = s.step(dt, ga, &params) {
            out.failed = Some((n, e.to_string()));
            break;
        }
        out.steps += 1;
        let q = s.flow_rate("outlet")?;
        out.outflow_range = (out.outflow_range.0.max(q), out.outflow_range.1.min(q));
        let peak = s
            .state()
            .chunks(4)
            .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
            .fold(0.0, f64::max);
        out.peak_velocity = out.peak_velocity.max(peak);
    }
    Ok(out)
}

fn backflow_check(_quick: bool) -> Result<Vec<Check>, FluidError> {
    // One size serves both: the divergence needs the 2 × 2 × 10 mesh and the reversal.
    let (m, nz, dt, steps) = (2, 10, 4e-3, 100);
    let mut out = Vec::new();
    let with = backflow(0.5, m, nz, dt, steps)?;
    let without = backflow(0.0, m, nz, dt, steps)?;
    let mesh = format!("{m}×{m}×{nz} per patch, {steps} steps of {dt} s");
    out.push(Check::new(
        "backflow",
        format!("γ 0.5: steps completed through the reversal, {mesh}"),
        with.steps as f64,
        steps as f64,
        1e-12,
    ));
    out.push(Check::new(
        "backflow",
        format!("γ 0.5: most negative / largest outflow (a reversal: < 0), {mesh}"),
        with.outflow_range.1 / with.outflow_range.0,
        -1.0,
        1.0,
    ));
    out.push(Check::new(
        "backflow",
        format!("γ 0: the run fails (1) before step {steps}, {mesh}"),
        if without.failed.is_some() { 1.0 } else { 0.0 },
        1.0,
        1e-12,
    ));
    out.push(Check::new(
        "backflow",
        format!("γ 0: peak velocity before failing / γ 0.5's (reported), {mesh}"),
        without.peak_velocity / with.peak_velocity,
        1.0,
        f64::INFINITY,
    ));
    Ok(out)
}

/// The benchmark's accepted ranges (low, high) of c_D, c_L and Δp.
const SCHAFER_TUREK_RANGES: [(&str, f64, f64); 3] = [
    ("c_D", 6.05, 6.25),
    ("c_L", 0.008, 0.010),
    ("Δp", 0.165, 0.175),
];

fn schafer_turek_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    use crate::schafer_turek::{Resolution, run};
    // (level, lift asserted)
    let levels: &[(u32, bool)] = if quick {
        &[(0, false)]
    } else {
        &[(0, false), (1, true), (2, true)]
    };
    let mut out = Vec::new();
    for &(level, lift) in levels {
        let r = run(Resolution::level(level), &NewtonParams::default())?;
        let mesh = format!("{} elements, {} unknowns", r.elements, r.dofs);
        for (k, (name, lo, hi)) in SCHAFER_TUREK_RANGES.into_iter().enumerate() {
            let value = [r.drag, r.lift, r.pressure_drop][k];
            let mid = 0.5 * (lo + hi);
            let tol = if k == 1 && !lift {
                f64::INFINITY
            } else {
                (hi - lo) / (2.0 * mid)
            };
            out.push(Check::new(
                "schafer-turek",
                format!("{name} in [{lo}, {hi}], {mesh}"),
                value,
                mid,
                tol,
            ));
        }
        out.push(Check::new(
            "schafer-turek",
            format!("outflow, {mesh}"),
            r.flow.1,
            r.flow.0,
            1e-6,
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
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
        assert!(checks.iter().all(|c| c.pass), "{checks:?}");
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

    #[test]
    fn schafer_turek_drag_and_pressure_drop_on_the_coarse_mesh() {
        let rows = run("schafer-turek", true).unwrap();
        for r in &rows {
            eprintln!("{r:?}");
        }
        assert_eq!(rows.len(), 4);
        assert!(rows.iter().all(|r| r.pass), "{rows:#?}");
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
}
