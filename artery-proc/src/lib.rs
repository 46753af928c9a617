//! # artery-proc: the artery participant
//!
//! The artery wall of paper §2.3.1: a total-Lagrangian compressible neo-Hookean solid on
//! multipatch trivariate NURBS, with prestress, damping body force and the sliding end
//! conditions. The binary `artery-proc` is the [participant loop](protocol::participant) over
//! [`build`]: kind `solver` is this crate's physics, every other kind a [stub](stubs).
//!
//! Layers:
//! - [`material`]: the strain energy of eq. 4, S of eq. 5 and its tangent ℂ;
//! - [`wall`]: the discrete wall (weak form of eq. 3 written out there), constraints, follower
//!   pressure, Newton with a consistent tangent, generalized-α steps;
//! - [`prestress`]: the fixed-point procedure of eq. 6–7 for S₀ and its HDF5 storage;
//! - [`participant`]: the case parameters (mesh: a ring tube or a geometry file), the fields,
//!   the results, `artery-proc check` (what `valsalva check` asks);
//! - [`tool`]: `artery-proc prestress` (what `valsalva prestress` runs): S₀ for a case's wall;
//! - [`verify`]: the verification checks (`artery-proc verify`, `valsalva verify artery-*`).
#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

pub mod material;
pub mod participant;
pub mod prestress;
pub mod tool;
pub mod verify;
pub mod wall;

use protocol::message::Configure;
use protocol::{SolverResult, Subsolver};

/// Errors of the artery solver; each names what failed and where.
#[derive(Debug, thiserror::Error)]
pub enum ArteryError {
    /// A parameter out of range or inconsistent (the field is named).
    #[error("artery parameter `{field}`: {detail}")]
    Parameter {
        /// The case field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// An element turned inside out (det F ≤ 0 or not finite at a quadrature point).
    #[error("inverted element: patch {patch}, knot spans {element:?}, det F = {det:e}")]
    Inverted {
        /// Patch.
        patch: usize,
        /// Knot-span indices of the element.
        element: [usize; 3],
        /// det F found.
        det: f64,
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
    /// The prestress fixed point did not converge (S₀ of the last iteration is kept).
    #[error("prestress did not converge in {iterations} iterations; max |y| per iteration {}", fmt_history(.history))]
    Prestress {
        /// Iterations done.
        iterations: usize,
        /// Maximum displacement per iteration, cm.
        history: Vec<f64>,
    },
    /// A solve of the prestress fixed point failed even along the load path.
    #[error("prestress fixed-point iteration {iteration}: the load path stopped at factor {factor:.4} (max |y| of the iterations before: {}): {source}", fmt_history(.history))]
    PrestressSolve {
        /// The fixed-point iteration (from 1).
        iteration: usize,
        /// The load factor reached.
        factor: f64,
        /// Maximum displacement of the iterations before, cm.
        history: Vec<f64>,
        /// The failure of the last increment.
        source: Box<ArteryError>,
    },
    /// A failure of the spline core (geometry, factorization, GMRES).
    #[error(transparent)]
    Iga(#[from] iga::IgaError),
    /// Reading or writing a file.
    #[error("{path}: {detail}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        detail: String,
    },
}

/// A history as `[1.234e0, …]`.
fn fmt_history(h: &[f64]) -> String {
    let v: Vec<String> = h.iter().map(|x| format!("{x:.3e}")).collect();
    format!("[{}]", v.join(", "))
}

impl ArteryError {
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
    protocol::subsolver::require_solver(cfg, "artery-proc")?;
    Ok(Box::new(participant::ArteryParticipant::new(cfg)?))
}
