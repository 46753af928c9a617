//! # iga: the spline and assembly core shared by the three solvers
//!
//! Every solver in valsalva is isogeometric: geometry and unknowns live in the same NURBS
//! spaces. This crate is that space, layered knots → basis → geometry → quadrature → assembly →
//! solve → output, and knows nothing of processes or protocol.
//!
//! | layer | module | what it holds |
//! |---|---|---|
//! | knots | [`knots`] | validated open knot vectors, span search; the crate's one error type [`IgaError`] |
//! | basis | [`basis`] | B-spline functions and derivatives (any order) evaluated into caller buffers |
//! | geometry | [`curve`], [`surface`], [`volume`] | NURBS curves, surfaces, volumes; exact circles, cylinders, tori, tubes; knot insertion, degree elevation, subdivision |
//! | domains | [`multipatch`] | patches joined C⁰ across checked interfaces, global numbering, named boundaries and regions, O-grid cylinder (with wall), ring tube, box |
//! | quadrature | [`quadrature`] | Gauss–Legendre rules |
//! | assembly | [`assembly`] | elements, basis and geometry at quadrature points (volume and face), the [`assembly::Kernel`] trait, pattern once, serial and coloured-parallel assembly, Dirichlet elimination, L²-projected boundary data, error norms, example kernels |
//! | solve | [`solve`], [`krylov`], [`stale`] | sparse Cholesky/LU with reused symbolic analysis; restarted right-preconditioned GMRES with ILU(0)/Jacobi, Params/Info/Error; the stale-factor policy (an earlier tangent's factor preconditions GMRES, refreshed when it slows) |
//! | nonlinear | [`newton`] | the one Newton driver (Armijo or growth line search, Params/Info/Error) and the static load path that cuts failed increments |
//! | search | [`locate`] | physical point → (patch, ξ) in a deformed volume |
//! | motion | [`mesh_motion`] | control-point displacement from the boundary's by Jacobian-stiffened linear elastostatics, factored once (ALE mesh motion, morphing) |
//! | output | [`output`] | fields sampled on a tessellation of each element, HDF5 + XDMF for ParaView, read back by `SeriesReader` |
//!
//! ## Conventions
//! - Control points are stored u fastest, then v, then w. Global index g of a control point is
//!   the scalar degree of freedom; a field with n_c components has unknown g·n_c + c.
//! - Local matrices are row-major over local dofs a·n_c + c (a the element's local function,
//!   u fastest). Hot paths write into buffers owned by workspaces ([`basis::BasisEval`],
//!   [`assembly::ElementEval`], [`volume::VolumeEval`]) and never allocate per point.
//! - A [`multipatch::Multipatch`] can be deformed (new control points, same numbering); the
//!   [`assembly::Assembler`] built once for its pattern serves every configuration.
//!
//! ## Worked example: Poisson's problem on an O-grid cylinder
//! Find u ∈ Vₕ with u = g on ∂Ω such that ∫ ∇u·∇v dx = ∫ f v dx for every v ∈ Vₕ vanishing on
//! ∂Ω. Here u = 1 + x − 2z is linear, which the isoparametric space contains, so the discrete
//! solution reproduces it up to the quadrature error of the rational integrands.
//! ```
//! use iga::assembly::{apply_dirichlet, kernels, project_boundary, Assembler, Mode};
//! use iga::multipatch::ogrid_cylinder;
//! use iga::solve::Cholesky;
//!
//! // Five patches (core square + four rings), quadratic, 2 × 2 × 2 elements per patch.
//! let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2)?;
//! let asm = Assembler::new(&mp, 1); // pattern and element colouring, once
//! let mut a = asm.matrix();
//! let mut b = vec![0.0; asm.num_dofs()];
//! asm.assemble(&mp, &kernels::Laplace { f: |_x| 0.0 }, Some(&mut a), Some(&mut b), Mode::Parallel)?;
//! let g = |x: [f64; 3]| 1.0 + x[0] - 2.0 * x[2];
//! let (dofs, values) = project_boundary(&mp, &["inlet", "outlet", "lumen"], 1, |x| vec![g(x)])?;
//! apply_dirichlet(&mut a, &mut b, &dofs, &values);
//! Cholesky::new(&a)?.solve_in_place(&mut b);
//! let (x, _) = mp.global_points();
//! let worst = b.iter().zip(&x).map(|(u, p)| (u - g(*p)).abs()).fold(0.0, f64::max);
//! assert!(worst < 1e-3, "{worst}");
//! # Ok::<(), iga::IgaError>(())
//! ```
//!
//! ## Basis functions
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
pub mod io;
pub mod knots;
pub mod krylov;
pub mod locate;
pub mod mesh_motion;
pub mod multipatch;
pub mod newton;
pub mod output;
pub mod quadrature;
pub mod solve;
pub mod stale;
pub mod surface;
pub mod volume;

pub use knots::{IgaError, KnotVector};

/// Clears the upper halves of the vector registers (`vzeroupper`) after a call into faer's
/// runtime-dispatched AVX/AVX-512 kernels. Without it, the SSE-encoded code that follows (ours,
/// compiled for baseline x86-64) pays the dirty-upper-state penalty: measured here, element
/// evaluation ran 2.5× and the vector kernel 3.4× slower after one faer GEMM in the same thread.
#[inline]
pub fn clear_upper_simd_state() {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx")]
        fn zero_upper() {
            std::arch::x86_64::_mm256_zeroupper()
        }
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: AVX is present.
            unsafe { zero_upper() }
        }
    }
}
