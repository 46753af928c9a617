//! Element iteration, basis and geometry at quadrature points, and assembly into a sparse
//! pattern computed once.
//!
//! ## The pieces
//! - [`elements`]: every non-empty knot span of every patch, as an [`Element`].
//! - [`ElementEval`]: for one element, at every tensor Gauss point, the rational basis
//!   Rₐ = wₐ Nₐ / W, its physical gradient ∇Rₐ = J⁻ᵀ ∂Rₐ/∂ξ, the point x, the Jacobian J =
//!   ∂x/∂ξ and the weight dx = |det J| w_q. Built once per patch (degrees and rule), refilled
//!   per element into its own buffers (no allocation per element).
//! - [`Kernel`]: the weak form. The assembler zeroes the local matrix and vector, calls
//!   [`Kernel::element`] with the evaluated element, and scatters the result.
//! - [`Assembler`]: the sparsity pattern (a degree of freedom couples with every one whose
//!   support meets its own), computed once; serial assembly in element order, and parallel
//!   assembly with rayon over coloured blocks of elements (a block is a run of elements along u;
//!   no two blocks of one colour share a degree of freedom, so each thread adds into disjoint
//!   entries without locks, and walks neighbouring elements as the serial order does).
//! - [`apply_dirichlet`] (elimination with lifting) and [`project_boundary`] (L²-projected
//!   boundary data).
//!
//! Degrees of freedom are interleaved: component c of global control point g is g·n_c + c.
//! Local matrices are row-major over local dofs a·n_c + c, a the element's local function
//! (u index fastest).

use std::sync::Arc;

use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat, Triplet};
use rayon::prelude::*;

use crate::basis::BasisEval;
use crate::knots::IgaError;
use crate::multipatch::{Multipatch, PatchFace, local_index};
use crate::quadrature::GaussLegendre;
use crate::volume::NurbsVolume;

mod assembler;
mod boundary;
mod eval;
mod norms;
mod sparse;
#[cfg(test)]
mod tests;

pub use assembler::{Assembler, Mode};
pub use boundary::{apply_dirichlet, face_elements, project_boundary};
pub use eval::ElementEval;
pub use norms::error_norms;
pub use sparse::{SparseMatrix, pattern_from_lists};

/// One element: a non-empty knot span of a patch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Element {
    /// Patch index.
    pub patch: usize,
    /// Knot-span index (into the knot vector) in u, v, w.
    pub span: [usize; 3],
    /// Parametric lower corner.
    pub lo: [f64; 3],
    /// Parametric upper corner.
    pub hi: [f64; 3],
}

/// Every element of every patch, patch by patch, u fastest.
pub fn elements(mp: &Multipatch) -> Vec<Element> {
    let mut out = Vec::with_capacity(mp.num_elements());
    for (patch, p) in mp.patches().iter().enumerate() {
        let spans: Vec<Vec<(usize, f64, f64)>> =
            (0..3).map(|d| p.knots()[d].elements().collect()).collect();
        for &(s2, a2, b2) in &spans[2] {
            for &(s1, a1, b1) in &spans[1] {
                for &(s0, a0, b0) in &spans[0] {
                    out.push(Element {
                        patch,
                        span: [s0, s1, s2],
                        lo: [a0, a1, a2],
                        hi: [b0, b1, b2],
                    });
                }
            }
        }
    }
    out
}

/// Writes the global control-point indices of an element's local functions into `out`.
pub fn element_nodes(mp: &Multipatch, el: &Element, out: &mut Vec<usize>) {
    let p = &mp.patches()[el.patch];
    let n = p.num_basis();
    let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
    let g = mp.global(el.patch);
    out.clear();
    for r2 in 0..=deg[2] {
        for r1 in 0..=deg[1] {
            for r0 in 0..=deg[0] {
                let c = [
                    el.span[0] - deg[0] + r0,
                    el.span[1] - deg[1] + r1,
                    el.span[2] - deg[2] + r2,
                ];
                out.push(g[local_index(c, n)]);
            }
        }
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Determinant and inverse of a 3 × 3 matrix (inverse meaningless when det = 0).
pub fn det_inv(m: &[[f64; 3]; 3]) -> (f64, [[f64; 3]; 3]) {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    let id = 1.0 / det;
    let inv = [
        [
            c00 * id,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * id,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * id,
        ],
        [
            c01 * id,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * id,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * id,
        ],
        [
            c02 * id,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * id,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * id,
        ],
    ];
    (det, inv)
}

/// A weak form, evaluated element by element.
pub trait Kernel: Sync {
    /// Unknowns per control point (1 scalar, 3 displacement, 4 velocity + pressure).
    fn components(&self) -> usize {
        1
    }

    /// Gauss points per direction for a patch of degrees `degree` (default p + 1).
    fn quadrature(&self, degree: [usize; 3]) -> [usize; 3] {
        degree.map(|p| p + 1)
    }

    /// Whether the kernel reads [`ElementEval::hessians`] (default false).
    fn hessians(&self) -> bool {
        false
    }

    /// Adds the element's contributions: `ke` (row-major, n × n, n = `ev.num_local()` ×
    /// components, local dof a·n_c + c) and `fe` (n), each `None` when the caller does not
    /// want it. Both arrive zeroed.
    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>);
}

pub mod kernels;
