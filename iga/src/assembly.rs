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

/// Basis and geometry of one element at its quadrature points.
#[derive(Clone, Debug)]
pub struct ElementEval {
    patch: usize,
    deg: [usize; 3],
    nloc: usize,
    rules: [GaussLegendre; 3],
    basis: [BasisEval; 3],
    q1: [Vec<f64>; 3],
    w1: [Vec<f64>; 3],
    b1: [Vec<f64>; 3],
    d1: [Vec<f64>; 3],
    ctrl: Vec<[f64; 3]>,
    wts: Vec<f64>,
    nodes: Vec<usize>,
    dn: Vec<[f64; 4]>,
    // Per quadrature point.
    nq: usize,
    xi: Vec<[f64; 3]>,
    x: Vec<[f64; 3]>,
    jac: Vec<[[f64; 3]; 3]>,
    dx: Vec<f64>,
    val: Vec<f64>,
    grad: Vec<[f64; 3]>,
    /// Gradients by component: gsoa[q 3 n + c n + a].
    gsoa: Vec<f64>,
    element: Option<Element>,
    face_dir: Option<usize>,
    /// Second parametric derivatives of the 1-D bases, when Hessians are wanted.
    d2: Option<[Vec<f64>; 3]>,
    /// Physical Hessians hess[q nloc + a] = (xx, yy, zz, xy, xz, yz).
    hess: Vec<[f64; 6]>,
    /// Per local function: weighted tensor-product derivatives (value, 3 first, 6 second).
    hess_scratch: Vec<[f64; 10]>,
}

impl ElementEval {
    /// A workspace for the elements of patch `patch` with `quad` Gauss points per direction.
    pub fn new(mp: &Multipatch, patch: usize, quad: [usize; 3]) -> Self {
        let p = &mp.patches()[patch];
        let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
        let nloc = (deg[0] + 1) * (deg[1] + 1) * (deg[2] + 1);
        let nq = quad[0] * quad[1] * quad[2];
        Self {
            patch,
            deg,
            nloc,
            rules: quad.map(GaussLegendre::new),
            basis: std::array::from_fn(|d| BasisEval::new(&p.knots()[d], 1)),
            q1: quad.map(|n| vec![0.0; n]),
            w1: quad.map(|n| vec![0.0; n]),
            b1: std::array::from_fn(|d| vec![0.0; quad[d] * (deg[d] + 1)]),
            d1: std::array::from_fn(|d| vec![0.0; quad[d] * (deg[d] + 1)]),
            ctrl: vec![[0.0; 3]; nloc],
            wts: vec![0.0; nloc],
            nodes: Vec::with_capacity(nloc),
            dn: vec![[0.0; 4]; nloc],
            nq,
            xi: vec![[0.0; 3]; nq],
            x: vec![[0.0; 3]; nq],
            jac: vec![[[0.0; 3]; 3]; nq],
            dx: vec![0.0; nq],
            val: vec![0.0; nq * nloc],
            grad: vec![[0.0; 3]; nq * nloc],
            gsoa: vec![0.0; nq * 3 * nloc],
            element: None,
            face_dir: None,
            d2: None,
            hess: Vec::new(),
            hess_scratch: Vec::new(),
        }
    }

    /// The same workspace that also evaluates the physical Hessians of the local functions
    /// (see [`hessians`](Self::hessians)); volume evaluations only.
    pub fn with_hessians(mp: &Multipatch, patch: usize, quad: [usize; 3]) -> Self {
        let mut ev = Self::new(mp, patch, quad);
        let p = &mp.patches()[patch];
        ev.basis = std::array::from_fn(|d| BasisEval::new(&p.knots()[d], 2));
        ev.d2 = Some(std::array::from_fn(|d| {
            vec![0.0; quad[d] * (ev.deg[d] + 1)]
        }));
        ev.hess = vec![[0.0; 6]; ev.nq * ev.nloc];
        ev.hess_scratch = vec![[0.0; 10]; ev.nloc];
        ev
    }

    /// The patch this workspace serves.
    pub fn patch(&self) -> usize {
        self.patch
    }

    /// Evaluates everything at the Gauss points of `el`.
    ///
    /// # Errors
    /// [`IgaError::Jacobian`] at a point where det J is zero, not finite, or negligible against
    /// |J|³.
    ///
    /// # Panics
    /// If `el` belongs to another patch than the workspace.
    pub fn compute(&mut self, mp: &Multipatch, el: &Element) -> Result<(), IgaError> {
        assert_eq!(el.patch, self.patch, "element of another patch");
        for d in 0..3 {
            let (nodes, weights) = (&mut self.q1[d], &mut self.w1[d]);
            self.rules[d].map_into(el.lo[d], el.hi[d], nodes, weights);
        }
        self.fill(mp, el, false)
    }

    /// Evaluates at the Gauss points of the face `face` of `el` (its parametric coordinate in
    /// the face's direction fixed at the end knot). [`dx`](Self::dx) then holds the area weight
    /// |∂x/∂ξₐ × ∂x/∂ξ_b| wₐ w_b, and [`normal`](Self::normal) the outward unit normal.
    ///
    /// # Errors
    /// As [`compute`](Self::compute).
    pub fn compute_face(
        &mut self,
        mp: &Multipatch,
        el: &Element,
        face: crate::multipatch::Face,
    ) -> Result<(), IgaError> {
        assert_eq!(el.patch, self.patch, "element of another patch");
        for d in 0..3 {
            if d == face.dir {
                let t = if face.upper { el.hi[d] } else { el.lo[d] };
                self.q1[d].iter_mut().for_each(|q| *q = t);
                // One node carries the face; the rest get weight 0.
                self.w1[d].iter_mut().for_each(|w| *w = 0.0);
                self.w1[d][0] = 1.0;
            } else {
                let (nodes, weights) = (&mut self.q1[d], &mut self.w1[d]);
                self.rules[d].map_into(el.lo[d], el.hi[d], nodes, weights);
            }
        }
        self.fill(mp, el, true)?;
        let (a, b) = face.free_dirs();
        let sign = if face.upper { 1.0 } else { -1.0 };
        for q in 0..self.nq {
            let j = &self.jac[q];
            let ta = [j[0][a], j[1][a], j[2][a]];
            let tb = [j[0][b], j[1][b], j[2][b]];
            let tn = [j[0][face.dir], j[1][face.dir], j[2][face.dir]];
            let n = cross(ta, tb);
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let outward = if dot(n, tn) * sign >= 0.0 { 1.0 } else { -1.0 };
            // Weight of this node: product of the in-face weights (the face node's is 1 or 0).
            self.dx[q] *= len;
            // Store the normal in the Jacobian's place of the face direction.
            self.jac[q][0][face.dir] = outward * n[0] / len;
            self.jac[q][1][face.dir] = outward * n[1] / len;
            self.jac[q][2][face.dir] = outward * n[2] / len;
        }
        self.face_dir = Some(face.dir);
        Ok(())
    }

    fn fill(&mut self, mp: &Multipatch, el: &Element, face: bool) -> Result<(), IgaError> {
        self.face_dir = None;
        let p: &NurbsVolume = &mp.patches()[el.patch];
        let deg = self.deg;
        for d in 0..3 {
            let n = deg[d] + 1;
            for (k, &t) in self.q1[d].iter().enumerate() {
                // The element's own span: at its closed ends (faces, or a point evaluated on a
                // knot) the span search would pick a neighbour's functions.
                self.basis[d].eval_span(&p.knots()[d], t, el.span[d]);
                self.b1[d][k * n..(k + 1) * n].copy_from_slice(self.basis[d].derivative(0));
                self.d1[d][k * n..(k + 1) * n].copy_from_slice(self.basis[d].derivative(1));
                if let Some(d2) = self.d2.as_mut() {
                    d2[d][k * n..(k + 1) * n].copy_from_slice(self.basis[d].derivative(2));
                }
            }
        }
        element_nodes(mp, el, &mut self.nodes);
        let nb = p.num_basis();
        let mut a = 0;
        for r2 in 0..=deg[2] {
            for r1 in 0..=deg[1] {
                for r0 in 0..=deg[0] {
                    let c = [
                        el.span[0] - deg[0] + r0,
                        el.span[1] - deg[1] + r1,
                        el.span[2] - deg[2] + r2,
                    ];
                    let i = local_index(c, nb);
                    self.ctrl[a] = p.points()[i];
                    self.wts[a] = p.weights()[i];
                    a += 1;
                }
            }
        }
        let nq = [self.q1[0].len(), self.q1[1].len(), self.q1[2].len()];
        let n = [deg[0] + 1, deg[1] + 1, deg[2] + 1];
        let nloc = self.nloc;
        let mut q = 0;
        for k2 in 0..nq[2] {
            for k1 in 0..nq[1] {
                for k0 in 0..nq[0] {
                    let wq = self.w1[0][k0] * self.w1[1][k1] * self.w1[2][k2];
                    let (b0, b1, b2) = (
                        &self.b1[0][k0 * n[0]..],
                        &self.b1[1][k1 * n[1]..],
                        &self.b1[2][k2 * n[2]..],
                    );
                    let (d0, d1, d2) = (
                        &self.d1[0][k0 * n[0]..],
                        &self.d1[1][k1 * n[1]..],
                        &self.d1[2][k2 * n[2]..],
                    );
                    let mut w = [0.0; 4];
                    let mut a = 0;
                    for r2 in 0..n[2] {
                        for r1 in 0..n[1] {
                            let (v12, d1v2, v1d2) =
                                (b1[r1] * b2[r2], d1[r1] * b2[r2], b1[r1] * d2[r2]);
                            for r0 in 0..n[0] {
                                let wt = self.wts[a];
                                let t = [
                                    wt * b0[r0] * v12,
                                    wt * d0[r0] * v12,
                                    wt * b0[r0] * d1v2,
                                    wt * b0[r0] * v1d2,
                                ];
                                for c in 0..4 {
                                    w[c] += t[c];
                                }
                                self.dn[a] = t;
                                a += 1;
                            }
                        }
                    }
                    let inv_w = 1.0 / w[0];
                    let mut x = [0.0; 3];
                    let mut jac = [[0.0; 3]; 3];
                    let val = &mut self.val[q * nloc..(q + 1) * nloc];
                    let grad = &mut self.grad[q * nloc..(q + 1) * nloc];
                    for a in 0..nloc {
                        let t = self.dn[a];
                        let r = t[0] * inv_w;
                        let dr = [
                            (t[1] - r * w[1]) * inv_w,
                            (t[2] - r * w[2]) * inv_w,
                            (t[3] - r * w[3]) * inv_w,
                        ];
                        val[a] = r;
                        grad[a] = dr;
                        let pa = self.ctrl[a];
                        for c in 0..3 {
                            x[c] += r * pa[c];
                            for k in 0..3 {
                                jac[c][k] += pa[c] * dr[k];
                            }
                        }
                    }
                    let (det, inv) = det_inv(&jac);
                    let scale = jac.iter().flatten().map(|v| v * v).sum::<f64>();
                    let singular = !det.is_finite() || det.abs() <= 1e-14 * scale.powf(1.5);
                    if singular && !face {
                        return Err(IgaError::Jacobian {
                            patch: el.patch,
                            element: el.span,
                            xi: [self.q1[0][k0], self.q1[1][k1], self.q1[2][k2]],
                            det,
                        });
                    }
                    if !singular {
                        let soa = &mut self.gsoa[q * 3 * nloc..(q + 1) * 3 * nloc];
                        for (a, g) in grad.iter_mut().enumerate() {
                            let dr = *g;
                            *g = std::array::from_fn(|c| {
                                dr[0] * inv[0][c] + dr[1] * inv[1][c] + dr[2] * inv[2][c]
                            });
                            for c in 0..3 {
                                soa[c * nloc + a] = g[c];
                            }
                        }
                    }
                    self.xi[q] = [self.q1[0][k0], self.q1[1][k1], self.q1[2][k2]];
                    self.x[q] = x;
                    self.jac[q] = jac;
                    self.dx[q] = if face { wq } else { det.abs() * wq };
                    q += 1;
                }
            }
        }
        self.element = Some(*el);
        if !face && self.d2.is_some() {
            self.fill_hessians();
        }
        Ok(())
    }

    /// Physical Hessians from the parametric ones: with R the rational functions,
    /// ∂²R/∂xₖ∂xₗ = Σᵢⱼ (∂²R/∂ξᵢ∂ξⱼ − Σₘ ∂R/∂xₘ ∂²xₘ/∂ξᵢ∂ξⱼ) ∂ξᵢ/∂xₖ ∂ξⱼ/∂xₗ, where
    /// ∂²R/∂ξᵢ∂ξⱼ = (∂²N/∂ξᵢ∂ξⱼ − ∂R/∂ξᵢ ∂W/∂ξⱼ − ∂R/∂ξⱼ ∂W/∂ξᵢ − R ∂²W/∂ξᵢ∂ξⱼ)/W for the
    /// weighted B-splines N = w B and their sum W.
    fn fill_hessians(&mut self) {
        let d2 = self.d2.as_ref().expect("Hessian workspace");
        let deg = self.deg;
        let n = [deg[0] + 1, deg[1] + 1, deg[2] + 1];
        let nq = [self.q1[0].len(), self.q1[1].len(), self.q1[2].len()];
        let nloc = self.nloc;
        // Pairs (i, j) of the six second derivatives in the order xx, yy, zz, xy, xz, yz.
        const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
        let t = &mut self.hess_scratch;
        let mut q = 0;
        for k2 in 0..nq[2] {
            for k1 in 0..nq[1] {
                for k0 in 0..nq[0] {
                    let o = [k0 * n[0], k1 * n[1], k2 * n[2]];
                    let b = |d: usize, r: usize| self.b1[d][o[d] + r];
                    let db = |d: usize, r: usize| self.d1[d][o[d] + r];
                    let ddb = |d: usize, r: usize| d2[d][o[d] + r];
                    let mut w = [0.0; 10];
                    let mut a = 0;
                    for r2 in 0..n[2] {
                        for r1 in 0..n[1] {
                            for r0 in 0..n[0] {
                                let wt = self.wts[a];
                                let (u0, u1, u2) = (b(0, r0), b(1, r1), b(2, r2));
                                let (g0, g1, g2) = (db(0, r0), db(1, r1), db(2, r2));
                                let v = [
                                    u0 * u1 * u2,
                                    g0 * u1 * u2,
                                    u0 * g1 * u2,
                                    u0 * u1 * g2,
                                    ddb(0, r0) * u1 * u2,
                                    u0 * ddb(1, r1) * u2,
                                    u0 * u1 * ddb(2, r2),
                                    g0 * g1 * u2,
                                    g0 * u1 * g2,
                                    u0 * g1 * g2,
                                ];
                                for c in 0..10 {
                                    t[a][c] = wt * v[c];
                                    w[c] += wt * v[c];
                                }
                                a += 1;
                            }
                        }
                    }
                    let inv_w = 1.0 / w[0];
                    // Parametric first and second derivatives of R, and of x.
                    let mut xpp = [[0.0; 3]; 6];
                    let jac = self.jac[q];
                    let (_, inv) = det_inv(&jac);
                    for a in 0..nloc {
                        let ta = t[a];
                        let r = ta[0] * inv_w;
                        let r1 = [
                            (ta[1] - r * w[1]) * inv_w,
                            (ta[2] - r * w[2]) * inv_w,
                            (ta[3] - r * w[3]) * inv_w,
                        ];
                        let mut r2 = [0.0; 6];
                        for (m, &(i, j)) in PAIRS.iter().enumerate() {
                            r2[m] =
                                (ta[4 + m] - r1[i] * w[1 + j] - r1[j] * w[1 + i] - r * w[4 + m])
                                    * inv_w;
                        }
                        // Keep the parametric second derivatives in t for the second pass.
                        t[a][4..10].copy_from_slice(&r2);
                        let pa = self.ctrl[a];
                        for m in 0..6 {
                            for c in 0..3 {
                                xpp[m][c] += pa[c] * r2[m];
                            }
                        }
                    }
                    let grad = &self.grad[q * nloc..(q + 1) * nloc];
                    let hess = &mut self.hess[q * nloc..(q + 1) * nloc];
                    for a in 0..nloc {
                        let g = grad[a];
                        // Parametric Hessian corrected by the geometry's curvature, as a
                        // symmetric 3 × 3 matrix H[i][j].
                        let mut h = [[0.0; 3]; 3];
                        for (m, &(i, j)) in PAIRS.iter().enumerate() {
                            let v = t[a][4 + m]
                                - g[0] * xpp[m][0]
                                - g[1] * xpp[m][1]
                                - g[2] * xpp[m][2];
                            h[i][j] = v;
                            h[j][i] = v;
                        }
                        for (m, &(k, l)) in PAIRS.iter().enumerate() {
                            let mut s = 0.0;
                            for i in 0..3 {
                                for j in 0..3 {
                                    s += h[i][j] * inv[i][k] * inv[j][l];
                                }
                            }
                            hess[a][m] = s;
                        }
                    }
                    q += 1;
                }
            }
        }
    }

    /// Number of local functions (control points of the element).
    pub fn num_local(&self) -> usize {
        self.nloc
    }

    /// Number of quadrature points.
    pub fn num_points(&self) -> usize {
        self.nq
    }

    /// The element last evaluated.
    pub fn element(&self) -> Option<&Element> {
        self.element.as_ref()
    }

    /// Global control-point index of each local function.
    pub fn nodes(&self) -> &[usize] {
        &self.nodes
    }

    /// Parametric coordinates of quadrature point q.
    pub fn xi(&self, q: usize) -> [f64; 3] {
        self.xi[q]
    }

    /// Physical point of quadrature point q.
    pub fn x(&self, q: usize) -> [f64; 3] {
        self.x[q]
    }

    /// Jacobian ∂x/∂ξ at q (for a face: its face-direction column replaced by the normal).
    pub fn jacobian(&self, q: usize) -> &[[f64; 3]; 3] {
        &self.jac[q]
    }

    /// Quadrature weight at q: |det J| w (volume) or the area weight (face).
    pub fn dx(&self, q: usize) -> f64 {
        self.dx[q]
    }

    /// Outward unit normal at q after [`compute_face`](Self::compute_face).
    ///
    /// # Panics
    /// After a volume evaluation.
    pub fn normal(&self, q: usize) -> [f64; 3] {
        let d = self.face_dir.expect("normal of a face evaluation");
        let j = &self.jac[q];
        [j[0][d], j[1][d], j[2][d]]
    }

    /// Values of the local functions at q.
    pub fn values(&self, q: usize) -> &[f64] {
        &self.val[q * self.nloc..(q + 1) * self.nloc]
    }

    /// Physical gradients of the local functions at q (in a face evaluation: the gradient of
    /// the volume functions, valid where the face Jacobian is regular).
    pub fn gradients(&self, q: usize) -> &[[f64; 3]] {
        &self.grad[q * self.nloc..(q + 1) * self.nloc]
    }

    /// The same gradients by component: (∂ₓRₐ)ₐ, (∂ᵧRₐ)ₐ, (∂_zRₐ)ₐ (contiguous, for kernels
    /// whose inner loops run over a).
    pub fn gradients_by_component(&self, q: usize) -> [&[f64]; 3] {
        let n = self.nloc;
        let s = &self.gsoa[q * 3 * n..(q + 1) * 3 * n];
        [&s[..n], &s[n..2 * n], &s[2 * n..]]
    }

    /// Physical Hessians of the local functions at q, each as (xx, yy, zz, xy, xz, yz), after a
    /// volume evaluation of a workspace made [`with_hessians`](Self::with_hessians).
    ///
    /// # Panics
    /// If the workspace computes no Hessians.
    pub fn hessians(&self, q: usize) -> &[[f64; 6]] {
        assert!(self.d2.is_some(), "workspace made without Hessians");
        &self.hess[q * self.nloc..(q + 1) * self.nloc]
    }

    /// Σₐ Rₐ(x_q) c[nodes[a]·nc + comp]: a field with coefficients `c` at q.
    pub fn interpolate(&self, q: usize, c: &[f64], nc: usize, comp: usize) -> f64 {
        self.values(q)
            .iter()
            .zip(&self.nodes)
            .map(|(r, &g)| r * c[g * nc + comp])
            .sum()
    }

    /// ∇ of a field with coefficients `c` at q.
    pub fn interpolate_gradient(&self, q: usize, c: &[f64], nc: usize, comp: usize) -> [f64; 3] {
        let mut g = [0.0; 3];
        for (dr, &node) in self.gradients(q).iter().zip(&self.nodes) {
            let v = c[node * nc + comp];
            for k in 0..3 {
                g[k] += dr[k] * v;
            }
        }
        g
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

/// The dof-level pattern coupling every pair of nodes that share a list (an element's nodes, a
/// contact pair), `nc` components per node interleaved (dof = node·nc + c).
pub fn pattern_from_lists<'a>(
    num_nodes: usize,
    nc: usize,
    lists: impl IntoIterator<Item = &'a [usize]>,
) -> Arc<SymbolicSparseColMat<usize>> {
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); num_nodes];
    for list in lists {
        for &a in list {
            nbr[a].extend_from_slice(list);
        }
    }
    let n = num_nodes * nc;
    let mut col_ptr = Vec::with_capacity(n + 1);
    col_ptr.push(0);
    let mut row_idx = Vec::new();
    for row in &mut nbr {
        row.sort_unstable();
        row.dedup();
        for _c in 0..nc {
            for &m in row.iter() {
                for cm in 0..nc {
                    row_idx.push(m * nc + cm);
                }
            }
            col_ptr.push(row_idx.len());
        }
    }
    // SAFETY: per column the rows are sorted and unique (sorted unique nodes, contiguous
    // components), col_ptr is non-decreasing and ends at row_idx.len(), rows < n.
    Arc::new(unsafe { SymbolicSparseColMat::new_unchecked(n, n, col_ptr, None, row_idx) })
}

/// A sparse matrix in faer's compressed-column layout over a shared, fixed pattern.
#[derive(Clone, Debug)]
pub struct SparseMatrix {
    pattern: Arc<SymbolicSparseColMat<usize>>,
    values: Vec<f64>,
}

impl SparseMatrix {
    /// A zero matrix over `pattern`.
    pub fn zeros(pattern: Arc<SymbolicSparseColMat<usize>>) -> Self {
        let values = vec![0.0; pattern.row_idx().len()];
        Self { pattern, values }
    }

    /// Order of the (square) matrix.
    pub fn nrows(&self) -> usize {
        self.pattern.nrows()
    }

    /// The shared pattern.
    pub fn pattern(&self) -> &Arc<SymbolicSparseColMat<usize>> {
        &self.pattern
    }

    /// The stored values, in pattern order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The stored values, mutable.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// A faer view.
    pub fn as_faer(&self) -> SparseColMatRef<'_, usize, f64> {
        SparseColMatRef::new((*self.pattern).as_ref(), &self.values)
    }

    /// y = A x.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        let cp = self.pattern.col_ptr();
        let ri = self.pattern.row_idx();
        for (j, xj) in x.iter().enumerate() {
            for k in cp[j]..cp[j + 1] {
                y[ri[k]] += self.values[k] * xj;
            }
        }
    }

    /// Adds the dense block `ke` (row-major over `dofs`, global indices) into the matrix: the
    /// generic scatter (a binary search per column) for assemblers without a structured
    /// pattern, e.g. shells and contact pairs.
    ///
    /// # Panics
    /// If an entry lies outside the pattern.
    pub fn add_dense(&mut self, dofs: &[usize], ke: &[f64]) {
        let n = dofs.len();
        assert_eq!(ke.len(), n * n, "element matrix size");
        let cp = self.pattern.col_ptr();
        let ri = self.pattern.row_idx();
        for (b, &j) in dofs.iter().enumerate() {
            let rows = &ri[cp[j]..cp[j + 1]];
            for (a, &i) in dofs.iter().enumerate() {
                let v = ke[a * n + b];
                if v != 0.0 {
                    let k = rows
                        .binary_search(&i)
                        .unwrap_or_else(|_| panic!("entry ({i}, {j}) outside the pattern"));
                    self.values[cp[j] + k] += v;
                }
            }
        }
    }

    /// Entry (i, j), zero outside the pattern.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let cp = self.pattern.col_ptr();
        let rows = &self.pattern.row_idx()[cp[j]..cp[j + 1]];
        rows.binary_search(&i)
            .map(|k| self.values[cp[j] + k])
            .unwrap_or(0.0)
    }
}

/// Raw pointers shared by the threads of one colour; each writes entries no other touches.
#[derive(Clone, Copy)]
struct Shared {
    matrix: *mut f64,
    vector: *mut f64,
}
// SAFETY: used only within one colour, whose element blocks share no degree of freedom, so
// the entries each block writes (rows and columns among its own dofs) are disjoint.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

/// Serial or parallel assembly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One thread, elements in order.
    Serial,
    /// rayon over the element blocks of each colour.
    Parallel,
}

/// Elements, their colouring and the sparsity pattern of a multipatch space with `components`
/// unknowns per control point.
#[derive(Debug)]
pub struct Assembler {
    elements: Vec<Element>,
    colors: Vec<Vec<std::ops::Range<usize>>>,
    /// Per node, its sorted neighbour nodes (the node-level pattern).
    nbr_ptr: Vec<usize>,
    nbr: Vec<usize>,
    pattern: Arc<SymbolicSparseColMat<usize>>,
    components: usize,
    num_nodes: usize,
}

impl Assembler {
    /// The pattern of `mp` with `components` unknowns per control point, and a greedy colouring
    /// of its elements.
    pub fn new(mp: &Multipatch, components: usize) -> Self {
        let elements = elements(mp);
        let nn = mp.num_global();
        // Node → elements.
        let mut el_nodes: Vec<Vec<usize>> = Vec::with_capacity(elements.len());
        let mut count = vec![0usize; nn + 1];
        let mut buf = Vec::new();
        for el in &elements {
            element_nodes(mp, el, &mut buf);
            buf.sort_unstable();
            buf.dedup();
            for &g in &buf {
                count[g + 1] += 1;
            }
            el_nodes.push(buf.clone());
        }
        for i in 0..nn {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut node_els = vec![0usize; count[nn]];
        for (e, nodes) in el_nodes.iter().enumerate() {
            for &g in nodes {
                node_els[fill[g]] = e;
                fill[g] += 1;
            }
        }
        // Node neighbours by marking.
        let mut mark = vec![usize::MAX; nn];
        let mut nbr_ptr = Vec::with_capacity(nn + 1);
        nbr_ptr.push(0);
        let mut nbr = Vec::new();
        let mut row = Vec::new();
        for g in 0..nn {
            row.clear();
            for &e in &node_els[count[g]..count[g + 1]] {
                for &m in &el_nodes[e] {
                    if mark[m] != g {
                        mark[m] = g;
                        row.push(m);
                    }
                }
            }
            row.sort_unstable();
            nbr.extend_from_slice(&row);
            nbr_ptr.push(nbr.len());
        }
        // Dof-level pattern.
        let nc = components;
        let n = nn * nc;
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::with_capacity(nbr.len() * nc * nc);
        for g in 0..nn {
            for _c in 0..nc {
                for &m in &nbr[nbr_ptr[g]..nbr_ptr[g + 1]] {
                    for cm in 0..nc {
                        row_idx.push(m * nc + cm);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        // SAFETY: columns are sorted and unique (sorted unique neighbours, contiguous
        // components), col_ptr is non-decreasing and ends at row_idx.len(), rows < n.
        let pattern = unsafe { SymbolicSparseColMat::new_unchecked(n, n, col_ptr, None, row_idx) };
        // Blocks: runs of consecutive elements of one patch and one w-layer spanning up to
        // BLOCK_ROWS rows of v (u fastest inside), kept whole so each thread walks neighbouring
        // elements in serial order (cache reuse). Greedy colouring of the blocks: lowest colour
        // not used by any block sharing a node (a structured patch needs about 3 × 2 colours).
        const BLOCK_ROWS: usize = 8;
        let key = |el: &Element| (el.patch, el.span[2], el.span[1] / BLOCK_ROWS);
        let mut blocks: Vec<std::ops::Range<usize>> = Vec::new();
        for (e, el) in elements.iter().enumerate() {
            match blocks.last_mut() {
                Some(b) if key(&elements[b.end - 1]) == key(el) => b.end = e + 1,
                _ => blocks.push(e..e + 1),
            }
        }
        let mut used: Vec<Vec<u64>> = vec![Vec::new(); nn];
        let mut colors: Vec<Vec<std::ops::Range<usize>>> = Vec::new();
        let mut nodes: Vec<usize> = Vec::new();
        for block in blocks {
            nodes.clear();
            for e in block.clone() {
                nodes.extend_from_slice(&el_nodes[e]);
            }
            nodes.sort_unstable();
            nodes.dedup();
            let mut forbidden: Vec<u64> = Vec::new();
            for &g in &nodes {
                for (w, bits) in used[g].iter().enumerate() {
                    if forbidden.len() <= w {
                        forbidden.resize(w + 1, 0);
                    }
                    forbidden[w] |= bits;
                }
            }
            let mut c = 0;
            while forbidden
                .get(c / 64)
                .is_some_and(|w| w & (1 << (c % 64)) != 0)
            {
                c += 1;
            }
            for &g in &nodes {
                if used[g].len() <= c / 64 {
                    used[g].resize(c / 64 + 1, 0);
                }
                used[g][c / 64] |= 1 << (c % 64);
            }
            if colors.len() <= c {
                colors.resize(c + 1, Vec::new());
            }
            colors[c].push(block);
        }
        Self {
            elements,
            colors,
            nbr_ptr,
            nbr,
            pattern: Arc::new(pattern),
            components,
            num_nodes: nn,
        }
    }

    /// The elements, in assembly order of [`Mode::Serial`].
    pub fn elements(&self) -> &[Element] {
        &self.elements
    }

    /// An element of `patch` whose closed parameter box holds ξ (None outside the patch's
    /// domain). On a knot any of the elements that meet there serves: [`ElementEval`] evaluates
    /// each in its own span, so all give the same point.
    pub fn element_containing(&self, patch: usize, xi: [f64; 3]) -> Option<Element> {
        self.elements
            .iter()
            .filter(|e| e.patch == patch)
            .find(|e| (0..3).all(|d| xi[d] >= e.lo[d] && xi[d] <= e.hi[d]))
            .copied()
    }

    /// Basis and geometry at the one parametric point ξ of `patch` (a degenerate element
    /// [ξ, ξ] puts the single Gauss point there), e.g. for probes and point evaluations.
    ///
    /// # Errors
    /// [`IgaError::Format`] for ξ outside the patch; a degenerate geometry there.
    pub fn point_eval(
        &self,
        mp: &Multipatch,
        patch: usize,
        xi: [f64; 3],
    ) -> Result<ElementEval, IgaError> {
        let mut e = self
            .element_containing(patch, xi)
            .ok_or_else(|| IgaError::Format {
                what: format!("parametric point {xi:?} of patch {patch}"),
                detail: "outside the patch's parameter domain".into(),
            })?;
        e.lo = xi;
        e.hi = xi;
        let mut ev = ElementEval::new(mp, patch, [1; 3]);
        ev.compute(mp, &e)?;
        Ok(ev)
    }

    /// Number of colours of element blocks.
    pub fn num_colors(&self) -> usize {
        self.colors.len()
    }

    /// Number of unknowns.
    pub fn num_dofs(&self) -> usize {
        self.num_nodes * self.components
    }

    /// A zero matrix over the pattern.
    pub fn matrix(&self) -> SparseMatrix {
        SparseMatrix::zeros(self.pattern.clone())
    }

    /// The pattern.
    pub fn pattern(&self) -> &Arc<SymbolicSparseColMat<usize>> {
        &self.pattern
    }

    /// Position in the value array of the block (row node `r`, column node `c`), component 0, 0:
    /// entry (r·n_c + i, c·n_c + j) is at this + (c-column j offset) + i.
    fn position(&self, r: usize, c: usize) -> usize {
        let nbrs = &self.nbr[self.nbr_ptr[c]..self.nbr_ptr[c + 1]];
        let k = nbrs
            .binary_search(&r)
            .expect("pattern covers every element pair");
        self.pattern.col_ptr()[c * self.components] + k * self.components
    }

    /// Assembles `kernel` over the elements of `mp` (the same numbering as at construction;
    /// the control points may have moved) into `matrix` and/or `vector`, which are overwritten.
    ///
    /// # Errors
    /// [`IgaError::Jacobian`] from an element's geometry.
    ///
    /// # Panics
    /// If the kernel's components, the domain's size or the vector's length differ from the
    /// assembler's.
    pub fn assemble(
        &self,
        mp: &Multipatch,
        kernel: &impl Kernel,
        mut matrix: Option<&mut SparseMatrix>,
        mut vector: Option<&mut [f64]>,
        mode: Mode,
    ) -> Result<(), IgaError> {
        let nc = self.components;
        assert_eq!(
            kernel.components(),
            nc,
            "kernel and assembler components differ"
        );
        assert_eq!(mp.num_global(), self.num_nodes, "another domain");
        if let Some(m) = matrix.as_deref_mut() {
            assert!(
                Arc::ptr_eq(&m.pattern, &self.pattern),
                "matrix of another pattern"
            );
            m.values.iter_mut().for_each(|v| *v = 0.0);
        }
        if let Some(v) = vector.as_deref_mut() {
            assert_eq!(v.len(), self.num_dofs(), "vector length");
            v.iter_mut().for_each(|x| *x = 0.0);
        }
        let shared = Shared {
            matrix: matrix
                .as_mut()
                .map_or(std::ptr::null_mut(), |m| m.values.as_mut_ptr()),
            vector: vector
                .as_mut()
                .map_or(std::ptr::null_mut(), |v| v.as_mut_ptr()),
        };
        let want = (!shared.matrix.is_null(), !shared.vector.is_null());
        let new_local = || Local {
            ev: None,
            ke: Vec::new(),
            fe: Vec::new(),
        };
        match mode {
            Mode::Serial => {
                let mut local = new_local();
                for el in &self.elements {
                    // SAFETY: one thread.
                    unsafe { self.one(mp, kernel, el, &mut local, shared, want)? };
                }
            }
            Mode::Parallel => {
                for color in &self.colors {
                    color
                        .par_iter()
                        .try_for_each_init(new_local, |local, block| {
                            for el in &self.elements[block.clone()] {
                                // SAFETY: blocks of one colour share no dof (see `Shared`).
                                unsafe { self.one(mp, kernel, el, local, shared, want)? };
                            }
                            Ok::<(), IgaError>(())
                        })?;
                }
            }
        }
        Ok(())
    }

    /// Adds one element's matrix `ke` (row-major, local dof a·n_c + c over `nodes`) into
    /// `matrix` and its vector `fe` into `vector`: the scatter of [`assemble`](Self::assemble),
    /// for terms a caller integrates itself (face loads, point constraints).
    ///
    /// # Panics
    /// If a pair of `nodes` is outside the pattern (nodes of no common element) or the sizes
    /// differ.
    pub fn add_local(
        &self,
        matrix: Option<&mut SparseMatrix>,
        vector: Option<&mut [f64]>,
        nodes: &[usize],
        ke: &[f64],
        fe: &[f64],
    ) {
        let nc = self.components;
        let n = nodes.len() * nc;
        if let Some(m) = matrix {
            assert!(
                Arc::ptr_eq(&m.pattern, &self.pattern),
                "matrix of another pattern"
            );
            assert_eq!(ke.len(), n * n, "element matrix size");
            // SAFETY: `m` is borrowed exclusively and has this pattern.
            unsafe { self.scatter_matrix(m.values.as_mut_ptr(), nodes, ke) };
        }
        if let Some(v) = vector {
            assert_eq!(fe.len(), n, "element vector size");
            assert_eq!(v.len(), self.num_dofs(), "vector length");
            // SAFETY: `v` is borrowed exclusively and has one entry per dof.
            unsafe { self.scatter_vector(v.as_mut_ptr(), nodes, fe) };
        }
    }

    /// Adds `ke` (row-major over the dofs of `nodes`) into the value array at `dst`.
    ///
    /// # Safety
    /// `dst` points to the values of a matrix of this pattern that no other thread writes at
    /// these nodes' entries meanwhile; every pair of `nodes` shares an element.
    unsafe fn scatter_matrix(&self, dst: *mut f64, nodes: &[usize], ke: &[f64]) {
        let nc = self.components;
        let n = nodes.len() * nc;
        let cp = self.pattern.col_ptr();
        for (b, &gb) in nodes.iter().enumerate() {
            for (a, &ga) in nodes.iter().enumerate() {
                let pos = self.position(ga, gb);
                for cb in 0..nc {
                    let col_len = cp[gb * nc + cb] - cp[gb * nc];
                    for ca in 0..nc {
                        // SAFETY: within the pattern; exclusive per the caller.
                        unsafe {
                            *dst.add(pos + col_len + ca) += ke[(a * nc + ca) * n + b * nc + cb]
                        };
                    }
                }
            }
        }
    }

    /// Adds `fe` (over the dofs of `nodes`) into the vector at `dst`.
    ///
    /// # Safety
    /// `dst` has one entry per dof, and no other thread writes these nodes' entries meanwhile.
    unsafe fn scatter_vector(&self, dst: *mut f64, nodes: &[usize], fe: &[f64]) {
        let nc = self.components;
        for (a, &ga) in nodes.iter().enumerate() {
            for ca in 0..nc {
                // SAFETY: in range; exclusive per the caller.
                unsafe { *dst.add(ga * nc + ca) += fe[a * nc + ca] };
            }
        }
    }

    /// Evaluates, integrates and scatters one element.
    ///
    /// # Safety
    /// No other thread may write the entries of this element's dofs meanwhile.
    unsafe fn one(
        &self,
        mp: &Multipatch,
        kernel: &impl Kernel,
        el: &Element,
        local: &mut Local,
        shared: Shared,
        want: (bool, bool),
    ) -> Result<(), IgaError> {
        let nc = self.components;
        if local.ev.as_ref().is_none_or(|ev| ev.patch != el.patch) {
            let p = &mp.patches()[el.patch];
            let deg = std::array::from_fn(|d| p.knots()[d].degree());
            local.ev = Some(if kernel.hessians() {
                ElementEval::with_hessians(mp, el.patch, kernel.quadrature(deg))
            } else {
                ElementEval::new(mp, el.patch, kernel.quadrature(deg))
            });
        }
        let ev = local.ev.as_mut().expect("set above");
        ev.compute(mp, el)?;
        let n = ev.num_local() * nc;
        local.ke.resize(n * n, 0.0);
        local.fe.resize(n, 0.0);
        local.ke.iter_mut().for_each(|v| *v = 0.0);
        local.fe.iter_mut().for_each(|v| *v = 0.0);
        kernel.element(
            ev,
            want.0.then_some(&mut local.ke[..]),
            want.1.then_some(&mut local.fe[..]),
        );
        let nodes = ev.nodes();
        if want.0 {
            // SAFETY: exclusive per the caller.
            unsafe { self.scatter_matrix(shared.matrix, nodes, &local.ke) };
        }
        if want.1 {
            // SAFETY: as above.
            unsafe { self.scatter_vector(shared.vector, nodes, &local.fe) };
        }
        Ok(())
    }
}

struct Local {
    ev: Option<ElementEval>,
    ke: Vec<f64>,
    fe: Vec<f64>,
}

/// Imposes u_d = g_d for the dofs `dofs` by elimination with lifting, keeping the pattern:
/// b_i −= A_id g_d for every other row, then row and column d are zeroed, A_dd = 1, b_d = g_d.
/// A symmetric matrix stays symmetric (Cholesky still applies).
///
/// # Panics
/// If `values` and `dofs` differ in length or a dof is out of range.
pub fn apply_dirichlet(matrix: &mut SparseMatrix, rhs: &mut [f64], dofs: &[usize], values: &[f64]) {
    assert_eq!(dofs.len(), values.len(), "one value per constrained dof");
    let n = matrix.nrows();
    let mut fixed = vec![f64::NAN; n];
    for (&d, &g) in dofs.iter().zip(values) {
        fixed[d] = g;
    }
    let cp = matrix.pattern.col_ptr().to_vec();
    let ri = matrix.pattern.row_idx().to_vec();
    for j in 0..n {
        let gj = fixed[j];
        for k in cp[j]..cp[j + 1] {
            let i = ri[k];
            if !gj.is_nan() {
                if fixed[i].is_nan() {
                    rhs[i] -= matrix.values[k] * gj;
                }
                matrix.values[k] = if i == j { 1.0 } else { 0.0 };
            } else if !fixed[i].is_nan() {
                matrix.values[k] = 0.0;
            }
        }
    }
    for (&d, &g) in dofs.iter().zip(values) {
        rhs[d] = g;
    }
}

/// Face elements of a boundary: (face, element) pairs, the element being the one of its patch
/// adjacent to the face.
pub fn face_elements(mp: &Multipatch, faces: &[PatchFace]) -> Vec<(PatchFace, Element)> {
    let all = elements(mp);
    let mut out = Vec::new();
    for pf in faces {
        let kv = &mp.patches()[pf.patch].knots()[pf.face.dir];
        let (a, b) = kv.domain();
        for el in all.iter().filter(|e| e.patch == pf.patch) {
            let at = if pf.face.upper {
                el.hi[pf.face.dir]
            } else {
                el.lo[pf.face.dir]
            };
            if at == if pf.face.upper { b } else { a } {
                out.push((*pf, *el));
            }
        }
    }
    out
}

/// L² projection of boundary data g onto the trace space of the named boundaries (their union,
/// so shared edges get one value): find gₕ = Σ_d g_d R_d over the control points on those faces
/// with ∫_Γ R_c gₕ dΓ = ∫_Γ R_c g dΓ for every such c. Returns the constrained dofs
/// (node·n_c + comp, sorted) and their values, ready for [`apply_dirichlet`].
///
/// # Errors
/// [`IgaError::Boundary`] for an unknown name; [`IgaError::Factorization`] if the boundary
/// mass matrix is singular.
pub fn project_boundary(
    mp: &Multipatch,
    names: &[&str],
    components: usize,
    g: impl Fn([f64; 3]) -> Vec<f64>,
) -> Result<(Vec<usize>, Vec<f64>), IgaError> {
    let mut faces = Vec::new();
    let mut nodes = Vec::new();
    for name in names {
        faces.extend_from_slice(mp.boundary(name)?);
        nodes.extend(mp.boundary_nodes(name)?);
    }
    nodes.sort_unstable();
    nodes.dedup();
    let mut local = vec![usize::MAX; mp.num_global()];
    for (k, &g) in nodes.iter().enumerate() {
        local[g] = k;
    }
    let nb = nodes.len();
    let mut trip = Vec::new();
    let mut rhs = faer::Mat::<f64>::zeros(nb, components);
    let mut evs: Vec<Option<ElementEval>> = vec![None; mp.patches().len()];
    for (pf, el) in face_elements(mp, &faces) {
        let ev = evs[pf.patch].get_or_insert_with(|| {
            let p = &mp.patches()[pf.patch];
            let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
            ElementEval::new(mp, pf.patch, deg.map(|p| p + 2))
        });
        ev.compute_face(mp, &el, pf.face)?;
        for q in 0..ev.num_points() {
            let w = ev.dx(q);
            if w == 0.0 {
                continue;
            }
            let gv = g(ev.x(q));
            let vals = ev.values(q);
            for (a, &ga) in ev.nodes().iter().enumerate() {
                let la = local[ga];
                if la == usize::MAX || vals[a] == 0.0 {
                    continue;
                }
                for c in 0..components {
                    rhs[(la, c)] += w * vals[a] * gv[c];
                }
                for (b, &gb) in ev.nodes().iter().enumerate() {
                    let lb = local[gb];
                    if lb != usize::MAX && vals[b] != 0.0 {
                        trip.push(Triplet::new(la, lb, w * vals[a] * vals[b]));
                    }
                }
            }
        }
    }
    let m = SparseColMat::<usize, f64>::try_new_from_triplets(nb, nb, &trip).map_err(|e| {
        IgaError::Factorization {
            what: "boundary mass assembly",
            detail: format!("{e:?}"),
        }
    })?;
    let llt = m
        .sp_cholesky(faer::Side::Lower)
        .map_err(|e| IgaError::Factorization {
            what: "boundary mass Cholesky",
            detail: format!("{e:?}"),
        })?;
    use faer::linalg::solvers::SolveCore;
    llt.solve_in_place_with_conj(faer::Conj::No, rhs.as_mut());
    let mut dofs = Vec::with_capacity(nb * components);
    let mut vals = Vec::with_capacity(nb * components);
    for (k, &g) in nodes.iter().enumerate() {
        for c in 0..components {
            dofs.push(g * components + c);
            vals.push(rhs[(k, c)]);
        }
    }
    Ok((dofs, vals))
}

/// Ready-made kernels (used by the verification tests and benchmarks, and as examples).
pub mod kernels {
    use super::{ElementEval, Kernel};

    /// The L² projection of a function f: ∫ Rₐ R_b dx (mass) and ∫ Rₐ f dx.
    pub struct Mass<F> {
        /// The function projected.
        pub f: F,
    }

    impl<F: Fn([f64; 3]) -> f64 + Sync> Kernel for Mass<F> {
        fn element(
            &self,
            ev: &ElementEval,
            mut ke: Option<&mut [f64]>,
            mut fe: Option<&mut [f64]>,
        ) {
            let n = ev.num_local();
            for q in 0..ev.num_points() {
                let (dx, r) = (ev.dx(q), ev.values(q));
                if let Some(ke) = ke.as_deref_mut() {
                    for a in 0..n {
                        let ra = r[a] * dx;
                        for b in 0..n {
                            ke[a * n + b] += ra * r[b];
                        }
                    }
                }
                if let Some(fe) = fe.as_deref_mut() {
                    let f = (self.f)(ev.x(q)) * dx;
                    for a in 0..n {
                        fe[a] += r[a] * f;
                    }
                }
            }
        }
    }

    /// Poisson's problem −Δu = f: a(u, v) = ∫ ∇u·∇v dx, ℓ(v) = ∫ f v dx.
    ///
    /// The stiffness is formed as one dense product Kₑ = Gᵀ G with G the (3 n_q × n) matrix of
    /// rows √dx_q ∂_c R_a(x_q): the quadrature sum Σ_q dx_q ∇Rₐ·∇R_b as a GEMM (faer), which
    /// runs near dense-matrix speed instead of a scalar triple loop.
    pub struct Laplace<F> {
        /// The source f.
        pub f: F,
    }

    thread_local! {
        static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
    }

    impl<F: Fn([f64; 3]) -> f64 + Sync> Kernel for Laplace<F> {
        fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
            let (n, nq) = (ev.num_local(), ev.num_points());
            if let Some(ke) = ke {
                SCRATCH.with_borrow_mut(|g| {
                    // Column-major (3 nq) × n.
                    let rows = 3 * nq;
                    g.clear();
                    g.resize(rows * n, 0.0);
                    for q in 0..nq {
                        let s = ev.dx(q).sqrt();
                        let comps = ev.gradients_by_component(q);
                        for (c, gc) in comps.iter().enumerate() {
                            for a in 0..n {
                                g[a * rows + 3 * q + c] = s * gc[a];
                            }
                        }
                    }
                    let gm = faer::MatRef::from_column_major_slice(&g[..], rows, n);
                    let k = faer::MatMut::from_column_major_slice_mut(ke, n, n);
                    faer::linalg::matmul::matmul(
                        k,
                        faer::Accum::Add,
                        gm.transpose(),
                        gm,
                        1.0,
                        faer::Par::Seq,
                    );
                    crate::clear_upper_simd_state();
                });
            }
            if let Some(fe) = fe {
                for q in 0..nq {
                    let f = (self.f)(ev.x(q)) * ev.dx(q);
                    for (fa, r) in fe.iter_mut().zip(ev.values(q)) {
                        *fa += r * f;
                    }
                }
            }
        }
    }

    /// Steady convection–diffusion with SUPG stabilization (a nonsymmetric model of the
    /// fluid's systems):
    /// a(u, v) = ∫ κ ∇u·∇v + (b·∇u) v + τ (b·∇u)(b·∇v) dx, ℓ(v) = ∫ f (v + τ b·∇v) dx,
    /// τ = (bᵀ G b + C_I κ² G:G)^{−1/2}, G = (∂ξ̂/∂x)ᵀ ∂ξ̂/∂x the element metric (ξ̂ ∈ [−1, 1]³),
    /// C_I = 36. The diffusive part of the strong residual is dropped from the SUPG term.
    pub struct ConvectionDiffusion<B, F> {
        /// Diffusivity κ.
        pub kappa: f64,
        /// Convective velocity b(x).
        pub velocity: B,
        /// Source f(x).
        pub f: F,
    }

    impl<B, F> Kernel for ConvectionDiffusion<B, F>
    where
        B: Fn([f64; 3]) -> [f64; 3] + Sync,
        F: Fn([f64; 3]) -> f64 + Sync,
    {
        fn element(
            &self,
            ev: &ElementEval,
            mut ke: Option<&mut [f64]>,
            mut fe: Option<&mut [f64]>,
        ) {
            let n = ev.num_local();
            let el = ev.element().expect("evaluated");
            let mut bg = vec![0.0; n];
            for q in 0..ev.num_points() {
                let (dx, r, g) = (ev.dx(q), ev.values(q), ev.gradients(q));
                let b = (self.velocity)(ev.x(q));
                let (_, inv) = super::det_inv(ev.jacobian(q));
                let mut gm = [[0.0; 3]; 3];
                for k in 0..3 {
                    let s = 2.0 / (el.hi[k] - el.lo[k]);
                    for c in 0..3 {
                        for d in 0..3 {
                            gm[c][d] += s * s * inv[k][c] * inv[k][d];
                        }
                    }
                }
                let mut bgb = 0.0;
                let mut gg = 0.0;
                for c in 0..3 {
                    for d in 0..3 {
                        bgb += b[c] * gm[c][d] * b[d];
                        gg += gm[c][d] * gm[c][d];
                    }
                }
                let tau = 1.0 / (bgb + 36.0 * self.kappa * self.kappa * gg).sqrt();
                for a in 0..n {
                    bg[a] = b[0] * g[a][0] + b[1] * g[a][1] + b[2] * g[a][2];
                }
                if let Some(ke) = ke.as_deref_mut() {
                    for a in 0..n {
                        let (wa, sa) = (r[a] + tau * bg[a], g[a]);
                        for c in 0..n {
                            let diff = sa[0] * g[c][0] + sa[1] * g[c][1] + sa[2] * g[c][2];
                            ke[a * n + c] += (self.kappa * diff + wa * bg[c]) * dx;
                        }
                    }
                }
                if let Some(fe) = fe.as_deref_mut() {
                    let f = (self.f)(ev.x(q)) * dx;
                    for a in 0..n {
                        fe[a] += (r[a] + tau * bg[a]) * f;
                    }
                }
            }
        }
    }

    /// Linear elastodynamics' operator for a 3-vector u: ρ/Δt² mass plus isotropic stiffness,
    /// a(u, v) = ∫ (m u·v + λ (∇·u)(∇·v) + 2μ ε(u):ε(v)) dx.
    ///
    /// For u = R_b e_j, v = Rₐ eᵢ the integrand is m Rₐ R_b δᵢⱼ + λ ∂ᵢRₐ ∂ⱼR_b +
    /// μ (∂ⱼRₐ ∂ᵢR_b + δᵢⱼ ∇Rₐ·∇R_b). With G = [G₀ G₁ G₂] (n_q × 3n), G_c[q, a] = √dx_q ∂_cRₐ,
    /// all nine products P_ij = G_iᵀ G_j come from one GEMM P = Gᵀ G, the mass from
    /// M = R̃ᵀ R̃ (R̃[q, a] = √dx_q Rₐ), and the element matrix is
    /// K[3a+i, 3b+j] = λ P_ij[a, b] + μ P_ji[a, b] + δᵢⱼ (μ Σ_c P_cc[a, b] + m M[a, b]).
    pub struct MassElasticity {
        /// Mass coefficient m (ρ/Δt²).
        pub mass: f64,
        /// Lamé λ.
        pub lambda: f64,
        /// Lamé μ.
        pub mu: f64,
    }

    /// Per-thread buffers of the elasticity kernel: G, R̃, P, M.
    type Buffers = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

    thread_local! {
        static ELASTIC: std::cell::RefCell<Buffers> =
            const { std::cell::RefCell::new((Vec::new(), Vec::new(), Vec::new(), Vec::new())) };
    }

    impl Kernel for MassElasticity {
        fn components(&self) -> usize {
            3
        }

        fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, _fe: Option<&mut [f64]>) {
            let Some(ke) = ke else { return };
            let (n, nq) = (ev.num_local(), ev.num_points());
            let nd = 3 * n;
            ELASTIC.with_borrow_mut(|(g, r, p, m)| {
                g.clear();
                g.resize(nq * nd, 0.0);
                r.clear();
                r.resize(nq * n, 0.0);
                // Column-major: G (nq × 3n), R̃ (nq × n).
                for q in 0..nq {
                    let s = ev.dx(q).sqrt();
                    for (c, gc) in ev.gradients_by_component(q).iter().enumerate() {
                        for a in 0..n {
                            g[(c * n + a) * nq + q] = s * gc[a];
                        }
                    }
                    for (a, v) in ev.values(q).iter().enumerate() {
                        r[a * nq + q] = s * v;
                    }
                }
                p.clear();
                p.resize(nd * nd, 0.0);
                m.clear();
                m.resize(n * n, 0.0);
                let gm = faer::MatRef::from_column_major_slice(&g[..], nq, nd);
                let rm = faer::MatRef::from_column_major_slice(&r[..], nq, n);
                faer::linalg::matmul::matmul(
                    faer::MatMut::from_column_major_slice_mut(&mut p[..], nd, nd),
                    faer::Accum::Replace,
                    gm.transpose(),
                    gm,
                    1.0,
                    faer::Par::Seq,
                );
                faer::linalg::matmul::matmul(
                    faer::MatMut::from_column_major_slice_mut(&mut m[..], n, n),
                    faer::Accum::Replace,
                    rm.transpose(),
                    rm,
                    1.0,
                    faer::Par::Seq,
                );
                crate::clear_upper_simd_state();
                // P is symmetric: P[(i n + a), (j n + b)] = P_ij[a, b] = P_ji[b, a].
                let at = |i: usize, a: usize, j: usize, b: usize| p[(j * n + b) * nd + i * n + a];
                for a in 0..n {
                    for b in 0..n {
                        let lap = at(0, a, 0, b) + at(1, a, 1, b) + at(2, a, 2, b);
                        let diag = self.mu * lap + self.mass * m[b * n + a];
                        for i in 0..3 {
                            let row = (3 * a + i) * nd + 3 * b;
                            for j in 0..3 {
                                let mut v = self.lambda * at(i, a, j, b) + self.mu * at(j, a, i, b);
                                if i == j {
                                    v += diag;
                                }
                                ke[row + j] += v;
                            }
                        }
                    }
                }
            });
        }
    }
}

/// Errors of a discrete field against an exact solution: returns (‖u − uₕ‖_L², |u − uₕ|_H¹) with
/// `quad_extra` more Gauss points per direction than the degree needs (p + 1 + extra), for a
/// scalar field with coefficients `c` (one per control point).
///
/// # Errors
/// [`IgaError::Jacobian`].
pub fn error_norms(
    mp: &Multipatch,
    c: &[f64],
    quad_extra: usize,
    exact: impl Fn([f64; 3]) -> (f64, [f64; 3]),
) -> Result<(f64, f64), IgaError> {
    let (mut l2, mut h1) = (0.0, 0.0);
    let mut ev: Option<ElementEval> = None;
    for el in elements(mp) {
        if ev.as_ref().is_none_or(|e| e.patch() != el.patch) {
            let p = &mp.patches()[el.patch];
            let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
            ev = Some(ElementEval::new(
                mp,
                el.patch,
                deg.map(|p| p + 1 + quad_extra),
            ));
        }
        let e = ev.as_mut().expect("set");
        e.compute(mp, &el)?;
        for q in 0..e.num_points() {
            let (u, g) = exact(e.x(q));
            let uh = e.interpolate(q, c, 1, 0);
            let gh = e.interpolate_gradient(q, c, 1, 0);
            l2 += (u - uh).powi(2) * e.dx(q);
            h1 += ((g[0] - gh[0]).powi(2) + (g[1] - gh[1]).powi(2) + (g[2] - gh[2]).powi(2))
                * e.dx(q);
        }
    }
    Ok((l2.sqrt(), h1.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multipatch::{ogrid_cylinder, ring_tube};
    use crate::solve::Cholesky;

    fn linear(x: [f64; 3]) -> f64 {
        1.0 + 2.0 * x[0] - x[1] + 0.5 * x[2]
    }

    /// A kernel with `extra` more Gauss points per direction.
    struct Finer<K>(K, usize);

    impl<K: Kernel> Kernel for Finer<K> {
        fn components(&self) -> usize {
            self.0.components()
        }
        fn quadrature(&self, degree: [usize; 3]) -> [usize; 3] {
            degree.map(|p| p + 1 + self.1)
        }
        fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
            self.0.element(ev, ke, fe)
        }
    }

    /// Point evaluation on faces, edges and corners that sit on knots (the domain's ends and
    /// the interior knots in every direction, combined with mid-span values) gives the
    /// volume's own point and Jacobian on a curved patch refined 8 × 8 × 1: the basis must be
    /// the evaluated element's (its span), not the span search's, which at an interior knot is
    /// the next element's and belongs to other control points ([1, 0.5, 0.5] landed one span
    /// away).
    #[test]
    fn point_eval_on_knots_matches_the_volume() {
        let mp = ring_tube(1.0, 1.5, 1.0)
            .refined_with(|_| ([2, 2, 2], [8, 8, 1]))
            .unwrap();
        let asm = Assembler::new(&mp, 1);
        let vol = &mp.patches()[0];
        let mut ws = vol.workspace();
        let values = |d: usize| {
            let mut k: Vec<f64> = vol.knots()[d].knots().to_vec();
            k.dedup();
            let mids: Vec<f64> = k.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
            (k, mids)
        };
        let (mut worst, mut count) = (0.0f64, 0);
        let (v0, v1, v2) = (values(0), values(1), values(2));
        let all = |v: &(Vec<f64>, Vec<f64>)| {
            let mut a = v.0.clone();
            a.extend(&v.1);
            a
        };
        for &a in &all(&v0) {
            for &b in &all(&v1) {
                for &c in &all(&v2) {
                    let on_knot = v0.0.contains(&a) || v1.0.contains(&b) || v2.0.contains(&c);
                    if !on_knot {
                        continue;
                    }
                    let xi = [a, b, c];
                    let ev = asm.point_eval(&mp, 0, xi).unwrap();
                    let (x, j) = vol.eval(xi, &mut ws);
                    let je = ev.jacobian(0);
                    for r in 0..3 {
                        worst = worst.max((ev.x(0)[r] - x[r]).abs());
                        for c in 0..3 {
                            worst = worst.max((je[r][c] - j[r][c]).abs());
                        }
                    }
                    count += 1;
                }
            }
        }
        assert!(count > 300, "{count} points");
        assert!(worst < 1e-12, "largest difference {worst:e}");
        // Outside the domain: refused.
        assert!(asm.point_eval(&mp, 0, [1.5, 0.5, 0.5]).is_err());
    }

    #[test]
    fn hessians_are_exact_for_quadratics_and_vanish_for_the_geometry() {
        // Affinely sheared quadratic B-spline block: the space holds every quadratic
        // polynomial, whose coefficients are its blossoms, so Σ c_a ∇²R_a is the polynomial's
        // Hessian 2Q exactly.
        let mp = crate::multipatch::block([0.0; 3], [1.0; 3])
            .refined(2, 3)
            .unwrap();
        let a_map = [[1.2, 0.3, -0.1], [0.2, 0.9, 0.25], [-0.15, 0.1, 1.4]];
        let b = [0.3, -0.2, 0.5];
        let (p0, _) = mp.global_points();
        let x: Vec<[f64; 3]> = p0
            .iter()
            .map(|p| {
                std::array::from_fn(|i| b[i] + (0..3).map(|j| a_map[i][j] * p[j]).sum::<f64>())
            })
            .collect();
        let mpd = mp.deformed(&x);
        let q = [[0.7, -0.4, 0.2], [-0.4, 1.1, 0.35], [0.2, 0.35, -0.6]];
        let l = [0.5, -1.0, 2.0];
        // g(ξ) = f(Aξ + b) = ξᵀ M ξ + m·ξ + const with M = AᵀQA, m = 2AᵀQb + Aᵀl.
        let mut m2 = [[0.0; 3]; 3];
        let mut m1 = [0.0; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    for r in 0..3 {
                        m2[i][j] += a_map[k][i] * q[k][r] * a_map[r][j];
                    }
                }
            }
            for k in 0..3 {
                m1[i] += a_map[k][i] * l[k];
                for r in 0..3 {
                    m1[i] += 2.0 * a_map[k][i] * q[k][r] * b[r];
                }
            }
        }
        let patch = &mpd.patches()[0];
        let nb = patch.num_basis();
        let kv = patch.knots();
        let mut c = vec![0.0; mpd.num_global()];
        for i2 in 0..nb[2] {
            for i1 in 0..nb[1] {
                for i0 in 0..nb[0] {
                    let idx = [i0, i1, i2];
                    let t = |d: usize, k: usize| kv[d].knots()[idx[d] + k];
                    let g: [f64; 3] = std::array::from_fn(|d| 0.5 * (t(d, 1) + t(d, 2)));
                    let mut v = (0..3)
                        .map(|i| l[i] * b[i] + (0..3).map(|j| q[i][j] * b[i] * b[j]).sum::<f64>())
                        .sum::<f64>();
                    for i in 0..3 {
                        v += m1[i] * g[i];
                        for j in 0..3 {
                            v += m2[i][j]
                                * if i == j {
                                    t(i, 1) * t(i, 2)
                                } else {
                                    g[i] * g[j]
                                };
                        }
                    }
                    c[mpd.global(0)[local_index(idx, nb)]] = v;
                }
            }
        }
        let want = [
            2.0 * q[0][0],
            2.0 * q[1][1],
            2.0 * q[2][2],
            2.0 * q[0][1],
            2.0 * q[0][2],
            2.0 * q[1][2],
        ];
        let mut worst = 0.0f64;
        for el in elements(&mpd) {
            let mut ev = ElementEval::with_hessians(&mpd, 0, [3; 3]);
            ev.compute(&mpd, &el).unwrap();
            for qp in 0..ev.num_points() {
                // The coefficients reproduce f itself.
                let xq = ev.x(qp);
                let f: f64 = (0..3)
                    .map(|i| l[i] * xq[i] + (0..3).map(|j| q[i][j] * xq[i] * xq[j]).sum::<f64>())
                    .sum();
                let fh: f64 = ev
                    .values(qp)
                    .iter()
                    .zip(ev.nodes())
                    .map(|(r, &g)| r * c[g])
                    .sum();
                assert!((f - fh).abs() < 1e-12, "{f} vs {fh}");
                for m in 0..6 {
                    let h: f64 = ev
                        .hessians(qp)
                        .iter()
                        .zip(ev.nodes())
                        .map(|(h, &g)| h[m] * c[g])
                        .sum();
                    worst = worst.max((h - want[m]).abs());
                }
            }
        }
        assert!(worst < 1e-11, "{worst}");
        // Curved rational patches: the functions sum to one and reproduce x, so Σ ∇²R_a and
        // Σ x_a ∇²R_a vanish; this exercises the geometric correction of the Hessian.
        let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2).unwrap();
        let (x, _) = mp.global_points();
        let mut worst = 0.0f64;
        let mut scale = 0.0f64;
        for el in elements(&mp) {
            let mut ev = ElementEval::with_hessians(&mp, el.patch, [3; 3]);
            ev.compute(&mp, &el).unwrap();
            for qp in 0..ev.num_points() {
                for m in 0..6 {
                    let mut s = [0.0; 4];
                    for (h, &g) in ev.hessians(qp).iter().zip(ev.nodes()) {
                        s[0] += h[m];
                        for k in 0..3 {
                            s[k + 1] += h[m] * x[g][k];
                        }
                        scale = scale.max(h[m].abs());
                    }
                    worst = s.iter().fold(worst, |w, v| w.max(v.abs()));
                }
            }
        }
        assert!(worst < 1e-10 * scale, "{worst} against {scale}");
    }

    #[test]
    fn patch_test_linear_fields_are_exact() {
        // Isoparametric NURBS reproduce linear fields, so the L²-projected boundary data are
        // the nodal values and the Laplace solution with f = 0 is the linear field itself (up
        // to quadrature error).
        let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2).unwrap();
        let asm = Assembler::new(&mp, 1);
        let mut a = asm.matrix();
        let mut b = vec![0.0; asm.num_dofs()];
        // The integrands are rational: with the default p + 1 Gauss points the quadrature error
        // alone leaves 4e-4 here (2 elements per patch), with p + 5 it is at round-off.
        let extra = 4;
        asm.assemble(
            &mp,
            &Finer(kernels::Laplace { f: |_| 0.0 }, extra),
            Some(&mut a),
            Some(&mut b),
            Mode::Serial,
        )
        .unwrap();
        let (dofs, vals) =
            project_boundary(&mp, &["inlet", "outlet", "lumen"], 1, |x| vec![linear(x)]).unwrap();
        let (x, _) = mp.global_points();
        for (&d, v) in dofs.iter().zip(&vals) {
            assert!((v - linear(x[d])).abs() < 1e-12, "boundary dof {d}: {v}");
        }
        apply_dirichlet(&mut a, &mut b, &dofs, &vals);
        Cholesky::new(&a).unwrap().solve_in_place(&mut b);
        let worst = b
            .iter()
            .zip(&x)
            .map(|(u, p)| (u - linear(*p)).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-11, "{worst}");
    }

    fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
        let scale = a.iter().map(|v| v.abs()).fold(0.0, f64::max);
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
            / scale
    }

    #[test]
    fn parallel_assembly_equals_serial() {
        let mp = ogrid_cylinder(1.0, 2.0, 0.45, Some(0.2))
            .refined(2, 3)
            .unwrap();
        // Scalar Laplacian with a source.
        let asm = Assembler::new(&mp, 1);
        // The colouring's invariant: no node in two blocks of one colour.
        let mut owner = vec![usize::MAX; mp.num_global()];
        let mut nodes = Vec::new();
        for (c, color) in asm.colors.iter().enumerate() {
            for (b, block) in color.iter().enumerate() {
                for el in &asm.elements[block.clone()] {
                    element_nodes(&mp, el, &mut nodes);
                    for &g in &nodes {
                        let tag = c * 1_000_000 + b;
                        assert!(
                            owner[g] == usize::MAX || owner[g] == tag || owner[g] / 1_000_000 != c
                        );
                        owner[g] = tag;
                    }
                }
            }
        }
        assert!(asm.num_colors() >= 2, "{} colours", asm.num_colors());
        let k = kernels::Laplace {
            f: |x: [f64; 3]| x[0].sin() + x[2],
        };
        let (mut a1, mut a2) = (asm.matrix(), asm.matrix());
        let (mut b1, mut b2) = (vec![0.0; asm.num_dofs()], vec![0.0; asm.num_dofs()]);
        asm.assemble(&mp, &k, Some(&mut a1), Some(&mut b1), Mode::Serial)
            .unwrap();
        asm.assemble(&mp, &k, Some(&mut a2), Some(&mut b2), Mode::Parallel)
            .unwrap();
        assert!(max_rel_diff(a1.values(), a2.values()) < 1e-13);
        assert!(max_rel_diff(&b1, &b2) < 1e-13);
        // Row sums of the stiffness vanish (constants are in the space).
        let mut y = vec![0.0; asm.num_dofs()];
        a1.mul_vec(&vec![1.0; asm.num_dofs()], &mut y);
        let diag = (0..asm.num_dofs())
            .map(|i| a1.get(i, i))
            .fold(0.0, f64::max);
        assert!(y.iter().all(|v| v.abs() < 1e-12 * diag));
        // Vector mass + elasticity.
        let asm3 = Assembler::new(&mp, 3);
        let k3 = kernels::MassElasticity {
            mass: 2.0,
            lambda: 3.0,
            mu: 1.5,
        };
        let (mut m1, mut m2) = (asm3.matrix(), asm3.matrix());
        asm3.assemble(&mp, &k3, Some(&mut m1), None, Mode::Serial)
            .unwrap();
        asm3.assemble(&mp, &k3, Some(&mut m2), None, Mode::Parallel)
            .unwrap();
        assert!(max_rel_diff(m1.values(), m2.values()) < 1e-13);
        // The mass part integrates the volume: 1ᵀ M 1 over one component = m · |Ω|.
        let mut ones = vec![0.0; asm3.num_dofs()];
        for i in 0..mp.num_global() {
            ones[3 * i] = 1.0;
        }
        let mut y = vec![0.0; asm3.num_dofs()];
        m1.mul_vec(&ones, &mut y);
        let vol: f64 = ones.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>() / 2.0;
        let exact = std::f64::consts::PI * 1.2f64.powi(2) * 2.0;
        assert!((vol / exact - 1.0).abs() < 1e-5, "{vol} vs {exact}");
    }

    #[test]
    fn elasticity_kernel_has_rigid_modes_and_the_energy_of_uniform_strain() {
        let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2).unwrap();
        let asm = Assembler::new(&mp, 3);
        let (lambda, mu) = (3.0, 1.5);
        let k = kernels::MassElasticity {
            mass: 0.0,
            lambda,
            mu,
        };
        let mut a = asm.matrix();
        asm.assemble(&mp, &k, Some(&mut a), None, Mode::Parallel)
            .unwrap();
        let (x, _) = mp.global_points();
        let field = |f: &dyn Fn([f64; 3]) -> [f64; 3]| -> Vec<f64> {
            x.iter().flat_map(|p| f(*p)).collect()
        };
        let scale = (0..asm.num_dofs()).map(|i| a.get(i, i)).fold(0.0, f64::max);
        let mut y = vec![0.0; asm.num_dofs()];
        // Translations and infinitesimal rotations ω × x carry no strain: K u = 0.
        let modes: [&dyn Fn([f64; 3]) -> [f64; 3]; 4] = [
            &|_| [1.0, 0.0, 0.0],
            &|_| [0.0, 0.0, 1.0],
            &|p| [-p[1], p[0], 0.0],
            &|p| [p[2], 0.0, -p[0]],
        ];
        for (m, f) in modes.iter().enumerate() {
            a.mul_vec(&field(f), &mut y);
            let worst = y.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(worst < 1e-12 * scale, "mode {m}: {worst}");
        }
        // u = E x with E symmetric: uᵀ K u = |Ω| (λ (tr E)² + 2μ E:E).
        let e = [[0.3, 0.1, -0.2], [0.1, -0.4, 0.05], [-0.2, 0.05, 0.25]];
        let u =
            field(&|p| std::array::from_fn(|i| e[i][0] * p[0] + e[i][1] * p[1] + e[i][2] * p[2]));
        a.mul_vec(&u, &mut y);
        let energy: f64 = u.iter().zip(&y).map(|(p, q)| p * q).sum();
        let tr = e[0][0] + e[1][1] + e[2][2];
        let ee: f64 = e.iter().flatten().map(|v| v * v).sum();
        let vol = std::f64::consts::PI * 2.0;
        let exact = vol * (lambda * tr * tr + 2.0 * mu * ee);
        // |Ω| by Gauss quadrature of the rational map: accurate to ~1e-5 at this mesh.
        assert!((energy / exact - 1.0).abs() < 1e-4, "{energy} vs {exact}");
    }

    #[test]
    fn face_normals_point_outward_and_areas_add_up() {
        let mp = ring_tube(0.5, 1.0, 2.0).refined(2, 2).unwrap();
        let pi = std::f64::consts::PI;
        for (name, area, radial_sign) in [
            ("inner", 2.0 * pi * 0.5 * 2.0, -1.0),
            ("outer", 2.0 * pi * 1.0 * 2.0, 1.0),
            ("inlet", pi * 0.75, 0.0),
        ] {
            let mut total = 0.0;
            for (pf, el) in face_elements(&mp, mp.boundary(name).unwrap()) {
                let mut ev = ElementEval::new(&mp, pf.patch, [4, 4, 4]);
                ev.compute_face(&mp, &el, pf.face).unwrap();
                for q in 0..ev.num_points() {
                    total += ev.dx(q);
                    if ev.dx(q) == 0.0 {
                        continue;
                    }
                    let (x, n) = (ev.x(q), ev.normal(q));
                    let r = x[0].hypot(x[1]);
                    let nr = (n[0] * x[0] + n[1] * x[1]) / r;
                    if radial_sign != 0.0 {
                        assert!((nr - radial_sign).abs() < 1e-12, "{name}: n·e_r = {nr}");
                    } else {
                        assert!((n[2] + 1.0).abs() < 1e-12, "{name}: n = {n:?}");
                    }
                }
            }
            assert!(
                (total / area - 1.0).abs() < 1e-6,
                "{name}: {total} vs {area}"
            );
        }
    }
}
