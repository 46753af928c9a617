//! # fluid-proc: the fluid participant
//!
//! Blood flow in the lumen (paper §2.4): incompressible Newtonian Navier–Stokes in ALE form,
//! residual-based VMS, equal-order quadratic NURBS for velocity and pressure on the
//! multipatch lumen mesh of the spline core. The binary `fluid-proc` is the
//! [participant loop](protocol::participant) over [`build`]: kind `solver` is this crate's
//! physics, every other kind a [stub](stubs).
//!
//! Layers:
//! - [`vms`]: the weak form (written out there), τ_M and τ_C, the element residual and its
//!   exact tangent;
//! - [`solver`]: boundary conditions (velocity, traction, resistance, backflow), Newton with a
//!   direct or GMRES with node-block ILU(0) linear solver, steady solves and generalized-α steps, flow rates and
//!   probes;
//! - [`mesh_motion`]: the ALE mesh displacement from the boundary's, by Jacobian-stiffened
//!   linear elasticity factored once;
//! - [`participant`]: the case parameters (mesh, boundaries, outlets, immersed points), the
//!   fields, the results;
//!
//! The immersed shell (paper eqs. 13–16, Kamensky et al. 2015): at each shell quadrature point
//! x_k (weight w_k, normal n_k, velocity u_s) the fluid's momentum residual gains
//! Σ_k w_k N_A(x_k) [β_NOR ((u − u_s)·n) n + β_TAN (u − u_s)_t + λ_k n]: the augmented
//! Lagrangian with the tangential multiplier eliminated into β_TAN and the normal multiplier λ
//! held by the coupler for the step. The force on the shell is the reaction,
//! F_k = G_k − w_k C_k u_s with G_k = w_k (C_k u + λ_k n_k), C = β_TAN I + (β_NOR − β_TAN) n nᵀ;
//! the fluid writes G (`qp_force`) and the shell takes the rest implicitly.
//! - [`waveform`]: a traction face's pressure as a table of time (the LV pressure);
//! - [`sampling`]: cutting planes (velocity on a grid, flow rate through the section);
//! - [`schafer_turek`]: the 3D-1Z cylinder benchmark's multipatch mesh and measurements;
//! - [`verify`]: the verification checks (`fluid-proc verify`, `valsalva verify fluid-*`).
#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

pub use iga::mesh_motion;
pub mod participant;
pub mod sampling;
pub mod schafer_turek;
pub mod solver;
pub mod verify;
pub mod vms;
pub mod waveform;

use protocol::message::Configure;
use protocol::{SolverResult, Subsolver};

/// Errors of the fluid solver; each names what failed and where.
#[derive(Debug, thiserror::Error)]
pub enum FluidError {
    /// A parameter out of range or inconsistent (the field is named).
    #[error("fluid parameter `{field}`: {detail}")]
    Parameter {
        /// The case field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// The mesh or the spline core refused (e.g. a non-positive Jacobian, a singular matrix).
    #[error("fluid mesh or linear algebra: {0}")]
    Mesh(iga::IgaError),
    /// Newton did not converge.
    #[error("fluid Newton failed after {iterations} iterations ({detail}); residual history {}", fmt_history(.residuals))]
    Newton {
        /// Iterations done.
        iterations: usize,
        /// Residual norms per iteration.
        residuals: Vec<f64>,
        /// Why it stopped.
        detail: String,
    },
}

impl FluidError {
    /// A parameter error for `field`.
    pub fn parameter(field: &str, detail: impl Into<String>) -> Self {
        Self::Parameter {
            field: field.to_string(),
            detail: detail.into(),
        }
    }
}

fn fmt_history(r: &[f64]) -> String {
    r.iter()
        .map(|v| format!("{v:.3e}"))
        .collect::<Vec<_>>()
        .join(" → ")
}

/// Builds the solver participant (kind `solver`; stubs run as `valsalva-stub`).
///
/// # Errors
/// Another kind, or bad parameters.
pub fn build(cfg: &Configure) -> SolverResult<Box<dyn Subsolver>> {
    protocol::subsolver::require_solver(cfg, "fluid-proc")?;
    Ok(Box::new(participant::FluidParticipant::new(cfg)?))
}
