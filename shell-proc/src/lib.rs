//! # shell-proc: the shell participant
//!
//! The valve leaflets of paper §2.3.2: isogeometric Kirchhoff–Love shells (Kiendl et al. 2009,
//! 2015) on C¹ NURBS patches, displacement only, total Lagrangian and geometrically nonlinear,
//! with St. Venant–Kirchhoff, incompressible neo-Hookean and the Fung-type material of eq. 10.
//! The binary `shell-proc` is the [participant loop](protocol::participant) over [`build`]:
//! kind `solver` is this crate's physics, every other kind a [stub](stubs).
//!
//! Layers:
//! - [`material`]: S^αβ and ℂ^αβγδ in curvilinear coordinates (plane stress; the
//!   incompressible pressure eliminated analytically);
//! - [`kinematics`]: membrane strain and curvature change at a point, the through-thickness
//!   resultants, and the energy density's gradient and Hessian in the point's tangents and
//!   second derivatives (the weak form is written out there);
//! - [`contact`]: penalty contact between leaflets and the coaptation area;
//! - [`shell`]: patches, degrees of freedom, boundary conditions, loads, assembly, Newton; the
//!   immersed fluid's force F = G − w C u_s at the quadrature points, G given (`qp_force`) and
//!   −w C u_s taken implicitly in the shell's velocity (`shell::ImmersedPenalty`);
//! - [`participant`]: the case parameters, the fields, the results (kind `solver`);
//! - [`verify`]: the verification checks (`shell-proc verify`, `valsalva verify shell-*`).
#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

use protocol::message::Configure;
use protocol::{SolverResult, Subsolver};

pub mod contact;
pub mod kinematics;
pub mod material;
pub mod orifice;
pub mod participant;
pub mod shell;
pub mod valve;
pub mod verify;

/// Errors of the shell solver; each names what failed and where.
#[derive(Debug, thiserror::Error)]
pub enum ShellError {
    /// A parameter out of range or inconsistent (the field is named).
    #[error("shell parameter `{field}`: {detail}")]
    Parameter {
        /// The case field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// A degenerate point (parallel tangents, a metric that is not positive definite).
    #[error("degenerate shell point: {detail}")]
    Degenerate {
        /// What and where.
        detail: String,
    },
    /// A degenerate or inverted element.
    #[error("patch `{patch}`, element (knot spans) {element:?}: {detail}")]
    Element {
        /// Patch name.
        patch: String,
        /// Knot-span indices.
        element: [usize; 2],
        /// What happened there.
        detail: String,
    },
    /// Newton did not converge.
    #[error("Newton failed after {iterations} iterations ({detail}); residual history {}", fmt_history(.residuals))]
    Newton {
        /// Iterations done.
        iterations: usize,
        /// Residual norms per iteration.
        residuals: Vec<f64>,
        /// Why it stopped.
        detail: String,
    },
    /// A dynamic step failed from its guess (the predictor) and again from the last accepted
    /// displacement ([`Shell::step`](shell::Shell::step)).
    #[error(
        "the step failed from its predictor ({guess}) and from the last accepted displacement ({accepted})"
    )]
    Step {
        /// The failure from the guess.
        guess: Box<ShellError>,
        /// The failure from the accepted displacement.
        accepted: Box<ShellError>,
    },
    /// Contact failed: a leaflet passed through another.
    #[error("contact failed: {detail}")]
    Contact {
        /// Which point, where, through which surface, and what to change.
        detail: String,
    },
    /// A failure of the spline core (geometry, factorization).
    #[error(transparent)]
    Iga(#[from] iga::IgaError),
}

/// A history as `[1.234e0, …]`.
fn fmt_history(h: &[f64]) -> String {
    let v: Vec<String> = h.iter().map(|x| format!("{x:.3e}")).collect();
    format!("[{}]", v.join(", "))
}

impl ShellError {
    pub(crate) fn param(field: &str, detail: String) -> Self {
        Self::Parameter {
            field: field.to_string(),
            detail,
        }
    }
}

/// Builds the solver participant (kind `solver`; stubs run as `valsalva-stub`).
///
/// # Errors
/// Another kind, or bad parameters.
pub fn build(cfg: &Configure) -> SolverResult<Box<dyn Subsolver>> {
    protocol::subsolver::require_solver(cfg, "shell-proc")?;
    Ok(Box::new(participant::ShellParticipant::new(cfg)?))
}
