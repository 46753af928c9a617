//! [`ElementEval`]: basis and geometry at the Gauss points of an element (volume or face), or
//! at one parametric point, into the workspace's own buffers.

use super::*;

/// Basis and geometry of one element at its quadrature points.
#[derive(Clone, Debug)]
pub struct ElementEval {
    pub(super) patch: usize,
    pub(super) deg: [usize; 3],
    pub(super) nloc: usize,
    pub(super) rules: [GaussLegendre; 3],
    pub(super) basis: [BasisEval; 3],
    pub(super) q1: [Vec<f64>; 3],
    pub(super) w1: [Vec<f64>; 3],
    pub(super) b1: [Vec<f64>; 3],
    pub(super) d1: [Vec<f64>; 3],
    pub(super) ctrl: Vec<[f64; 3]>,
    pub(super) wts: Vec<f64>,
    pub(super) nodes: Vec<usize>,
    pub(super) dn: Vec<[f64; 4]>,
    // Per quadrature point.
    pub(super) nq: usize,
    pub(super) xi: Vec<[f64; 3]>,
    pub(super) x: Vec<[f64; 3]>,
    pub(super) jac: Vec<[[f64; 3]; 3]>,
    pub(super) dx: Vec<f64>,
    pub(super) val: Vec<f64>,
    pub(super) grad: Vec<[f64; 3]>,
    /// Gradients by component: gsoa[q 3 n + c n + a].
    pub(super) gsoa: Vec<f64>,
    pub(super) element: Option<Element>,
    pub(super) face_dir: Option<usize>,
    /// Second parametric derivatives of the 1-D bases, when Hessians are wanted.
    pub(super) d2: Option<[Vec<f64>; 3]>,
    /// Physical Hessians hess[q nloc + a] = (xx, yy, zz, xy, xz, yz).
    pub(super) hess: Vec<[f64; 6]>,
    /// Per local function: weighted tensor-product derivatives (value, 3 first, 6 second).
    pub(super) hess_scratch: Vec<[f64; 10]>,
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

    /// The memory its buffers hold, bytes.
    pub fn heap_bytes(&self) -> usize {
        let f = std::mem::size_of::<f64>();
        let v = |x: &[f64]| std::mem::size_of_val(x);
        let v3 = |x: &[[f64; 3]]| std::mem::size_of_val(x);
        [&self.q1, &self.w1, &self.b1, &self.d1]
            .iter()
            .flat_map(|a| a.iter())
            .map(|x| v(x))
            .sum::<usize>()
            + self.d2.as_ref().map_or(0, |d| d.iter().map(|x| v(x)).sum())
            + v3(&self.ctrl)
            + v(&self.wts)
            + self.nodes.len() * std::mem::size_of::<usize>()
            + self.dn.len() * 4 * f
            + v3(&self.xi)
            + v3(&self.x)
            + self.jac.len() * 9 * f
            + v(&self.dx)
            + v(&self.val)
            + v3(&self.grad)
            + v(&self.gsoa)
            + self.hess.len() * 6 * f
            + self.hess_scratch.len() * 10 * f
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
