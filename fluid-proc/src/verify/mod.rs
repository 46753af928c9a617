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
//! | `large-step` | pulsatile pipe flow from rest (2 × 2 × 4 per patch, body force 2000 sin(2πt/0.86) dyn/cm³, peak centreline velocity ≈ 135 cm/s) stepped at Δt = 0.1 s with failing steps halved ([`large_step`]): all 8 steps complete, conserve mass to the Newton tolerance, and give the centreline velocity at t = 0.8 s within 6 % of a run at Δt = 0.025 s (0.0125 s in the full check); Newton iterations per step and the largest GMRES count bounded |
//! | `schafer-turek` | the 3D-1Z benchmark (steady Re 20 past a cylinder spanning a channel of square section, [`crate::schafer_turek`]): c_D in [6.05, 6.25], c_L in [0.008, 0.010], Δp in [0.165, 0.175] (the benchmark's ranges; reference = the range's middle, tolerance = its half-width); full: three refinement levels (1,968, 6,696 and 23,940 elements), every value asserted on each except c_L on the coarsest; quick: the coarser level, c_D and Δp asserted, c_L reported |
//! | `poiseuille` | steady pipe flow at Re 100 (R 0.5, L 5, parabolic inflow), with a traction-free outlet and with a parallel-outflow one ([`PipeOutlet`]): drop of the section-mean pressure from z = 1 to z = 4 against 8μLQ/(πR⁴) within 0.5 %, centreline velocity against 2Q/(πR²) within 0.5 %, outflow = inflow to 1e-6 (the Newton tolerance); with the parallel outlet, which Poiseuille flow satisfies, the mean ∂p/∂z of every unit slab in 1 < z < 4 within 3.7e-4 (DOLFINx 0.11's pressure-drop error at 39,000 unknowns, P2–P1 + MUMPS, measured outside this repository) |

use timeint::multiplier::{Multiplier, normal_mismatch};

use crate::FluidError;
use crate::solver::{FluidSolver, NewtonParams};
use crate::vms::{Fluid, Stabilization};

pub use protocol::verify::Check;

mod benchmark;
mod immersed;
mod large_step;
mod outlets;
mod pipe;
#[cfg(test)]
mod tests;

use benchmark::*;
pub use immersed::*;
pub use large_step::*;
pub use outlets::*;
pub use pipe::*;

/// Names of the checks, in ladder order.
pub const CHECKS: &[&str] = &[
    "poiseuille",
    "womersley",
    "ale",
    "resistance",
    "windkessel",
    "immersed-disk",
    "backflow",
    "large-step",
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
        "large-step" => large_step_check(quick),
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

/// 1 mmHg in dyn/cm².
pub const MMHG: f64 = 1333.22;
