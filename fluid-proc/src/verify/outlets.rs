//! Outlets: the resistance and the RCR Windkessel, and backflow stabilization through a flow
//! reversal.

use super::*;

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

pub(super) fn resistance_check(quick: bool) -> Result<Vec<Check>, FluidError> {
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
        out.push(
            Check::new(
                "resistance",
                format!("steady Q, cm³/s ({m}×{m}×{nz} per patch)"),
                r.flow,
                r.flow_exact,
                1e-2,
            )
            // Reached: 1.0e-3 (3 × 3 × 10), 2.2e-3 (4 × 4 × 20).
            .guard(if m <= 3 { 3e-3 } else { 6.6e-3 }),
        );
        out.push(Check::at_most(
            "resistance",
            "Newton iterations (at most 6)",
            r.newton as f64,
            6.0,
        ));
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

pub(super) fn windkessel_check(quick: bool) -> Result<Vec<Check>, FluidError> {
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
            // Reached: 6.4e-5 (T/200, ρ∞ 1: second order's constant), 4.0e-3 (T/200, ρ∞ 0.5),
            // 9.5e-5 (T/8600, ρ∞ 0.5).
            .guard(if rho == 1.0 {
                2e-4
            } else if steps >= 8600 {
                3e-4
            } else {
                5e-3
            })
        })
        .collect())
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

pub(super) fn backflow_check(_quick: bool) -> Result<Vec<Check>, FluidError> {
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
