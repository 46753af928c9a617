//! # iga: the spline and assembly core shared by the three solvers
//!
//! Knots → bases → geometry → quadrature → assembly → solve, knowing nothing of processes or
//! protocol. Its own issue (the spline core) fills it layer by layer; what is here:
//!
//! | module | what it holds |
//! |---|---|
//! | [`knots`] | validated open knot vectors, span search, multiplicities |
//! | [`basis`] | B-spline basis functions and their derivatives, evaluated into caller buffers |
//! | [`curve`] | NURBS curves, exact circles, knot insertion, degree elevation |
//! | [`quadrature`] | Gauss–Legendre rules on [−1, 1] and on elements |
//! | [`krylov`] | restarted right-preconditioned GMRES, ILU(0) and Jacobi preconditioners |
//! | [`solve`] | sparse Cholesky and LU with the symbolic analysis reused |
//! | [`surface`] | tensor-product NURBS surfaces, exact cylinders and tori |
//! | [`volume`] | trivariate NURBS volumes with Jacobians, h- and p-refinement, the exact thick-walled tube |
//! | [`assembly`] | elements, basis and geometry at quadrature points, kernels, parallel assembly, Dirichlet conditions |
//! | [`locate`] | physical point → (patch, ξ) in a deformed volume: spatial grid + Newton |
//! | [`multipatch`] | patches joined C⁰, global numbering, named boundaries, O-grid tube and cylinder |
//!
//! ## Example
//! ```
//! use iga::knots::KnotVector;
//! use iga::basis::BasisEval;
//! // Quadratic, three elements, C⁰ at 2/3.
//! let kv = KnotVector::new(2, vec![0.0, 0.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0, 1.0, 1.0, 1.0]).unwrap();
//! let mut eval = BasisEval::new(&kv, 2);
//! let span = eval.eval(&kv, 0.5);
//! let values = eval.derivative(0);
//! assert!((values.iter().sum::<f64>() - 1.0).abs() < 1e-15); // partition of unity
//! assert_eq!(span, 3);
//! ```
#![deny(missing_docs)]
// Index loops over small fixed dimensions read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod assembly;
pub mod basis;
pub mod curve;
pub mod knots;
pub mod krylov;
pub mod locate;
pub mod multipatch;
pub mod quadrature;
pub mod solve;
pub mod surface;
pub mod volume;

pub use knots::{IgaError, KnotVector};
