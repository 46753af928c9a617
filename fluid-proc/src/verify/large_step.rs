//! Large time steps: pulsatile pipe flow from rest stepped at Δt = 0.1 s, the size the coarse
//! demo and the quasi-steady valve runs take.

use super::*;

/// What a large-step run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct LargeStep {
    /// Steps completed (of those asked).
    pub steps: usize,
    /// Centreline axial velocity at the mid-length probe at the end (cm/s).
    pub centreline: f64,
    /// Largest |inflow + outflow| over the steps / largest |outflow| (mass conservation).
    pub mass_defect: f64,
    /// Newton iterations per time step (whole or sub-stepped), the mean.
    pub newton_per_step: f64,
    /// Largest GMRES iteration count of a linear solve (0: a direct solve).
    pub max_gmres: usize,
    /// Steps that were split, and the sub-steps they took.
    pub split: (usize, usize),
}

/// Pipe R 0.5, L 5 (`m` × `m` × `nz` per patch), blood at rest, no slip, both ends
/// traction-free with backflow stabilization, driven by the body force
/// f_z = `amplitude` sin(2πt/0.86 s) (dyn/cm³), `steps` steps of `dt` at ρ∞ 0.5; a failing
/// step may be halved `substeps` times ([`NewtonParams::substeps`]).
///
/// # Errors
/// Solver failures (a step that fails after its halvings).
pub fn large_step(
    m: usize,
    nz: usize,
    dt: f64,
    steps: usize,
    amplitude: f64,
    substeps: usize,
) -> Result<LargeStep, FluidError> {
    let mut s = FluidSolver::new(
        pipe(0.5, 5.0, m, nz),
        Fluid::BLOOD,
        Stabilization::default(),
    )?;
    s.set_velocity(&["lumen"], |_| [0.0; 3])?;
    s.add_traction("inlet", 0.0, 0.5)?;
    s.add_traction("outlet", 0.0, 0.5)?;
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let params = NewtonParams {
        substeps,
        ..NewtonParams::default()
    };
    let mut out = LargeStep {
        steps: 0,
        centreline: 0.0,
        mass_defect: 0.0,
        newton_per_step: 0.0,
        max_gmres: 0,
        split: (0, 0),
    };
    let (mut newton, mut defect, mut q_max) = (0, 0.0f64, 0.0f64);
    for n in 0..steps {
        let t = (n as f64 + ga.alpha_f) * dt;
        let f = amplitude * (2.0 * std::f64::consts::PI * t / 0.86).sin();
        s.set_body_force([0.0, 0.0, f]);
        let info = s.step(dt, ga, &params)?;
        newton += info.iterations;
        out.max_gmres = out
            .max_gmres
            .max(info.linear_iterations.iter().copied().max().unwrap_or(0));
        if info.substeps > 0 {
            out.split.0 += 1;
            out.split.1 += info.substeps;
        }
        let (qi, qo) = (s.flow_rate("inlet")?, s.flow_rate("outlet")?);
        defect = defect.max((qi + qo).abs());
        q_max = q_max.max(qo.abs());
        out.steps = n + 1;
    }
    out.centreline = s.probe([0.0, 0.0, 2.5]).expect("the axis is inside").0[2];
    out.newton_per_step = newton as f64 / steps as f64;
    out.mass_defect = defect / q_max.max(f64::MIN_POSITIVE);
    Ok(out)
}

pub(super) fn large_step_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    // From rest to a peak centreline velocity of ≈ 135 cm/s (Re ≈ 4,500) in 0.3 s.
    let (m, nz, amplitude, t_end) = (2, 4, 2000.0, 0.8);
    let coarse = large_step(m, nz, 0.1, 8, amplitude, 3)?;
    let fine_dt = if quick { 0.025 } else { 0.0125 };
    let fine = large_step(
        m,
        nz,
        fine_dt,
        (t_end / fine_dt).round() as usize,
        amplitude,
        3,
    )?;
    let mesh = format!("{m}×{m}×{nz} per patch, f_z = {amplitude} sin(2πt/0.86)");
    Ok(vec![
        Check::new(
            "large-step",
            format!("Δt 0.1 s from rest: steps completed of 8 ({mesh})"),
            coarse.steps as f64,
            8.0,
            0.0,
        ),
        // Measured 3.3 % against Δt 0.025 s, 3.9 % against 0.0125 s (the time error at
        // Δt 0.1 s); a quarter of the steps needed halving.
        Check::new(
            "large-step",
            format!("u_c(0.8 s) at Δt 0.1 s against Δt {fine_dt} s ({mesh})"),
            coarse.centreline,
            fine.centreline,
            0.06,
        ),
        // Measured 5.5e-5, and 5.5e-5 at Δt 0.025 s: the coarse mesh's discrete mass defect
        // (it grows with the flow, the same at every step size), not the large step's.
        Check::at_most(
            "large-step",
            format!(
                "Δt 0.1 s: max |Q_in + Q_out| / max |Q_out| (Δt {fine_dt} s: {:.2e})",
                fine.mass_defect
            ),
            coarse.mass_defect,
            2e-4,
        ),
        // Measured 6.75: mostly whole steps of 3–5 iterations, the start from rest split.
        Check::at_most(
            "large-step",
            "Δt 0.1 s: Newton iterations per step, mean",
            coarse.newton_per_step,
            12.0,
        ),
        // Measured 132 (a solve in a split step); a stale ILU(0) taken for a fresh one ran
        // every solve after a first failure to the 2,000-iteration cap.
        Check::at_most(
            "large-step",
            "Δt 0.1 s: largest GMRES iteration count of a solve (0: direct)",
            coarse.max_gmres as f64,
            400.0,
        ),
        Check::reported(
            "large-step",
            "Δt 0.1 s: steps split (sub-steps taken)",
            coarse.split.0 as f64,
            coarse.split.1 as f64,
        ),
    ])
}
