//! Tensor-product NURBS surfaces S(u, v) = Σᵢⱼ Nᵢ(u) Mⱼ(v) wᵢⱼ Pᵢⱼ / Σᵢⱼ Nᵢ(u) Mⱼ(v) wᵢⱼ, with
//! the exact cylinder and torus pieces that quadratic NURBS represent.
//!
//! Control points are stored with i (the u direction) fastest: index i + n_u j.

use crate::basis::BasisEval;
use crate::curve::{NurbsCurve, circle};
use crate::knots::{IgaError, KnotVector};

/// A tensor-product NURBS surface in D dimensions.
#[derive(Clone, Debug, PartialEq)]
pub struct NurbsSurface<const D: usize> {
    ku: KnotVector,
    kv: KnotVector,
    points: Vec<[f64; D]>,
    weights: Vec<f64>,
}

/// Workspaces for evaluating a surface (one per direction).
#[derive(Clone, Debug)]
pub struct SurfaceEval {
    u: BasisEval,
    v: BasisEval,
}

/// The non-zero rational basis functions of a surface at one point and their derivatives
/// (see [`NurbsSurface::basis_with`]).
#[derive(Clone, Debug, Default)]
pub struct SurfaceBasis {
    /// The knot spans (u, v).
    pub span: [usize; 2],
    /// Control-point index of each function (u fastest).
    pub index: Vec<usize>,
    /// R, R_u, R_v, R_uu, R_vv, R_uv: one value per function each.
    pub d: [Vec<f64>; 6],
}

impl<const D: usize> NurbsSurface<D> {
    /// A surface from its knot vectors, control points (u fastest) and weights.
    ///
    /// # Errors
    /// [`IgaError::ControlPoints`], [`IgaError::Weight`].
    pub fn new(
        ku: KnotVector,
        kv: KnotVector,
        points: Vec<[f64; D]>,
        weights: Vec<f64>,
    ) -> Result<Self, IgaError> {
        let n = ku.num_basis() * kv.num_basis();
        for got in [points.len(), weights.len()] {
            if got != n {
                return Err(IgaError::ControlPoints {
                    what: "NURBS surface".into(),
                    expected: n,
                    got,
                });
            }
        }
        if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(IgaError::Weight {
                what: "NURBS surface".into(),
                index: i,
                value: weights[i],
            });
        }
        Ok(Self {
            ku,
            kv,
            points,
            weights,
        })
    }

    /// The tensor product of two curves' rational structure: points Pᵢⱼ = f(Aᵢ, Bⱼ), weights
    /// wᵢ wⱼ (a surface of revolution from a profile and a circle, a cylinder from a circle and
    /// a line, ...).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn tensor<const A: usize, const B: usize>(
        a: &NurbsCurve<A>,
        b: &NurbsCurve<B>,
        f: impl Fn(&[f64; A], &[f64; B]) -> [f64; D],
    ) -> Result<Self, IgaError> {
        let mut pts = Vec::new();
        let mut ws = Vec::new();
        for (pb, wb) in b.points().iter().zip(b.weights()) {
            for (pa, wa) in a.points().iter().zip(a.weights()) {
                pts.push(f(pa, pb));
                ws.push(wa * wb);
            }
        }
        Self::new(a.knots().clone(), b.knots().clone(), pts, ws)
    }

    /// The polynomial (unit-weight) B-spline surface over `ku` × `kv` that interpolates `f` at
    /// the tensor grid of Greville abscissae: control points P = B_u⁻¹ F B_vᵀ⁻¹ with B the
    /// collocation matrices (LU with partial pivoting, well posed at Greville nodes). Exact for
    /// any f in the spline space (e.g. polynomials up to the degrees).
    ///
    /// # Errors
    /// [`IgaError::Format`] if a collocation matrix is singular (non-finite control points).
    pub fn interpolate(
        ku: KnotVector,
        kv: KnotVector,
        f: impl Fn(f64, f64) -> [f64; D],
    ) -> Result<Self, IgaError> {
        let (nu, nv) = (ku.num_basis(), kv.num_basis());
        Self::interpolate_weighted(ku, kv, &vec![1.0; nu], &vec![1.0; nv], f)
    }

    /// As [`interpolate`](Self::interpolate) for the rational surface with the tensor-product
    /// weights w_ij = `wu`[i] · `wv`[j] (as an O-grid's faces have): its basis functions
    /// R_ij = (N_i w_i / Σ_k N_k w_k)(u) · (N_j w_j / Σ_k N_k w_k)(v) factor, so the collocation
    /// stays two one-dimensional solves.
    ///
    /// # Errors
    /// As [`interpolate`](Self::interpolate); [`IgaError::ControlPoints`] for weight lists of the
    /// wrong length, [`IgaError::Weight`] for a weight that is not positive.
    pub fn interpolate_weighted(
        ku: KnotVector,
        kv: KnotVector,
        wu: &[f64],
        wv: &[f64],
        f: impl Fn(f64, f64) -> [f64; D],
    ) -> Result<Self, IgaError> {
        use faer::linalg::solvers::Solve;
        let (gu, gv) = (ku.greville(), kv.greville());
        let (nu, nv) = (gu.len(), gv.len());
        for (w, n) in [(wu, nu), (wv, nv)] {
            if w.len() != n {
                return Err(IgaError::ControlPoints {
                    what: "surface interpolation weights".into(),
                    expected: n,
                    got: w.len(),
                });
            }
            if let Some(i) = w.iter().position(|x| !(*x > 0.0 && x.is_finite())) {
                return Err(IgaError::Weight {
                    what: "surface interpolation".into(),
                    index: i,
                    value: w[i],
                });
            }
        }
        let collocation = |k: &KnotVector, g: &[f64], w: &[f64]| {
            let n = g.len();
            let mut a = faer::Mat::<f64>::zeros(n, n);
            let mut e = BasisEval::new(k, 0);
            let p = k.degree();
            for (row, &t) in g.iter().enumerate() {
                let s = e.eval(k, t);
                let vals = e.derivative(0);
                let total: f64 = vals.iter().enumerate().map(|(r, v)| v * w[s - p + r]).sum();
                for (r, v) in vals.iter().enumerate() {
                    a[(row, s - p + r)] = v * w[s - p + r] / total;
                }
            }
            a
        };
        let (bu, bv) = (collocation(&ku, &gu, wu), collocation(&kv, &gv, wv));
        // Solve in u for every (v-node, component), then in v.
        let mut rhs = faer::Mat::<f64>::zeros(nu, nv * D);
        for (j, &v) in gv.iter().enumerate() {
            for (i, &u) in gu.iter().enumerate() {
                let x = f(u, v);
                for d in 0..D {
                    rhs[(i, j * D + d)] = x[d];
                }
            }
        }
        let c = bu.partial_piv_lu().solve(&rhs);
        let mut rhs2 = faer::Mat::<f64>::zeros(nv, nu * D);
        for j in 0..nv {
            for i in 0..nu {
                for d in 0..D {
                    rhs2[(j, i * D + d)] = c[(i, j * D + d)];
                }
            }
        }
        let q = bv.partial_piv_lu().solve(&rhs2);
        let mut points = vec![[0.0; D]; nu * nv];
        for j in 0..nv {
            for i in 0..nu {
                points[i + nu * j] = std::array::from_fn(|d| q[(j, i * D + d)]);
            }
        }
        crate::clear_upper_simd_state();
        if let Some(k) = points.iter().position(|p| p.iter().any(|x| !x.is_finite())) {
            return Err(IgaError::Format {
                what: "surface interpolation".into(),
                detail: format!("control point {k} is not finite (singular collocation)"),
            });
        }
        let weights = (0..nu * nv).map(|k| wu[k % nu] * wv[k / nu]).collect();
        Self::new(ku, kv, points, weights)
    }

    /// The knot vectors in u and v.
    pub fn knot_vectors(&self) -> (&KnotVector, &KnotVector) {
        (&self.ku, &self.kv)
    }

    /// The control points (u fastest).
    pub fn points(&self) -> &[[f64; D]] {
        &self.points
    }

    /// The weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// A workspace for `derivs` derivatives in each direction.
    pub fn workspace(&self, derivs: usize) -> SurfaceEval {
        SurfaceEval {
            u: BasisEval::new(&self.ku, derivs),
            v: BasisEval::new(&self.kv, derivs),
        }
    }

    /// The non-zero rational basis functions at (u, v) with their first and second derivatives,
    /// written into `out` (which keeps its allocations between calls): the shell's
    /// Kirchhoff–Love kinematics needs R, R_u, R_v, R_uu, R_vv, R_uv. With W = Σ Nᵢwᵢ,
    /// ```text
    /// R = Nw/W,  R_u = (N_u w − R W_u)/W,  R_uu = (N_uu w − 2 R_u W_u − R W_uu)/W,
    /// R_uv = (N_uv w − R_u W_v − R_v W_u − R W_uv)/W   (and likewise in v).
    /// ```
    /// `e` must come from [`workspace`](Self::workspace) with `derivs` ≥ 2.
    pub fn basis_with(&self, u: f64, v: f64, e: &mut SurfaceEval, out: &mut SurfaceBasis) {
        let (pu, pv) = (self.ku.degree(), self.kv.degree());
        let su = e.u.eval(&self.ku, u);
        let sv = e.v.eval(&self.kv, v);
        out.span = [su, sv];
        let nu = self.ku.num_basis();
        let n = (pu + 1) * (pv + 1);
        out.index.clear();
        for d in &mut out.d {
            d.clear();
        }
        let der = |b: &BasisEval, j: usize, a: usize| {
            if j < b.num_derivatives() + 1 {
                b.derivative(j)[a]
            } else {
                0.0
            }
        };
        let mut w = [0.0; 6];
        let mut nw = Vec::with_capacity(n);
        for b in 0..=pv {
            let j = sv - pv + b;
            for a in 0..=pu {
                let i = su - pu + a;
                let k = i + nu * j;
                let wk = self.weights[k];
                // N, N_u, N_v, N_uu, N_vv, N_uv times the weight.
                let t = [
                    der(&e.u, 0, a) * der(&e.v, 0, b),
                    der(&e.u, 1, a) * der(&e.v, 0, b),
                    der(&e.u, 0, a) * der(&e.v, 1, b),
                    der(&e.u, 2, a) * der(&e.v, 0, b),
                    der(&e.u, 0, a) * der(&e.v, 2, b),
                    der(&e.u, 1, a) * der(&e.v, 1, b),
                ]
                .map(|x| x * wk);
                for (wd, td) in w.iter_mut().zip(&t) {
                    *wd += td;
                }
                out.index.push(k);
                nw.push(t);
            }
        }
        let inv = 1.0 / w[0];
        for t in &nw {
            let r = t[0] * inv;
            let ru = (t[1] - r * w[1]) * inv;
            let rv = (t[2] - r * w[2]) * inv;
            let ruu = (t[3] - 2.0 * ru * w[1] - r * w[3]) * inv;
            let rvv = (t[4] - 2.0 * rv * w[2] - r * w[4]) * inv;
            let ruv = (t[5] - ru * w[2] - rv * w[1] - r * w[5]) * inv;
            for (d, x) in out.d.iter_mut().zip([r, ru, rv, ruu, rvv, ruv]) {
                d.push(x);
            }
        }
    }

    /// S(u, v).
    pub fn point_with(&self, u: f64, v: f64, e: &mut SurfaceEval) -> [f64; D] {
        let (pu, pv) = (self.ku.degree(), self.kv.degree());
        let su = e.u.eval(&self.ku, u);
        let sv = e.v.eval(&self.kv, v);
        let nu = self.ku.num_basis();
        let (bu, bv) = (e.u.derivative(0), e.v.derivative(0));
        let mut x = [0.0; D];
        let mut w = 0.0;
        for (b, mb) in bv.iter().enumerate() {
            let j = sv - pv + b;
            for (a, na) in bu.iter().enumerate() {
                let i = su - pu + a;
                let k = i + nu * j;
                let c = na * mb * self.weights[k];
                w += c;
                for (xd, pd) in x.iter_mut().zip(&self.points[k]) {
                    *xd += c * pd;
                }
            }
        }
        x.map(|c| c / w)
    }
}

impl<const D: usize> NurbsSurface<D> {
    /// Applies a curve operation to every line of control points along `dir` (0 = u, 1 = v).
    fn map_lines(
        &self,
        dir: usize,
        op: impl Fn(NurbsCurve<D>) -> Result<NurbsCurve<D>, IgaError>,
    ) -> Result<Self, IgaError> {
        assert!(dir < 2, "a surface has directions 0 and 1");
        let n = [self.ku.num_basis(), self.kv.num_basis()];
        let other = 1 - dir;
        let idx = |along: usize, across: usize, n: [usize; 2]| {
            if dir == 0 {
                along + n[0] * across
            } else {
                across + n[0] * along
            }
        };
        let mut lines = Vec::with_capacity(n[other]);
        for j in 0..n[other] {
            let p: Vec<[f64; D]> = (0..n[dir]).map(|i| self.points[idx(i, j, n)]).collect();
            let w: Vec<f64> = (0..n[dir]).map(|i| self.weights[idx(i, j, n)]).collect();
            let kv = if dir == 0 { &self.ku } else { &self.kv };
            lines.push(op(NurbsCurve::new(kv.clone(), p, w)?)?);
        }
        let mut m = n;
        m[dir] = lines[0].points().len();
        let mut pts = vec![[0.0; D]; m[0] * m[1]];
        let mut ws = vec![0.0; m[0] * m[1]];
        for (j, line) in lines.iter().enumerate() {
            for i in 0..m[dir] {
                pts[idx(i, j, m)] = line.points()[i];
                ws[idx(i, j, m)] = line.weights()[i];
            }
        }
        let kv = lines[0].knots().clone();
        let (ku, kvv) = if dir == 0 {
            (kv, self.kv.clone())
        } else {
            (self.ku.clone(), kv)
        };
        Self::new(ku, kvv, pts, ws)
    }

    /// The same surface with knot `t` inserted once in direction `dir` (0 = u, 1 = v).
    ///
    /// # Errors
    /// [`IgaError::InvalidKnots`] if the multiplicity would exceed the degree.
    pub fn insert_knot(&self, dir: usize, t: f64) -> Result<Self, IgaError> {
        self.map_lines(dir, |c| c.insert_knot(t))
    }

    /// The same surface one degree higher in direction `dir`, continuity kept.
    pub fn elevate_degree(&self, dir: usize) -> Self {
        self.map_lines(dir, |c| Ok(c.elevate_degree()))
            .expect("degree elevation of a valid surface is valid")
    }

    /// Every knot span in direction `dir` split into `parts` equal spans.
    ///
    /// # Panics
    /// If `parts` is 0.
    pub fn subdivide(&self, dir: usize, parts: usize) -> Self {
        assert!(parts > 0, "at least one part per span");
        let kv = if dir == 0 { &self.ku } else { &self.kv };
        let spans: Vec<(f64, f64)> = kv.elements().map(|(_, a, b)| (a, b)).collect();
        self.map_lines(dir, |mut c| {
            for &(a, b) in &spans {
                for k in 1..parts {
                    c = c.insert_knot(a + (b - a) * k as f64 / parts as f64)?;
                }
            }
            Ok(c)
        })
        .expect("interior insertion of new knots is valid")
    }
}

/// A surface point with its first and second derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint<const D: usize> {
    /// S.
    pub x: [f64; D],
    /// ∂S/∂u, ∂S/∂v.
    pub d1: [[f64; D]; 2],
    /// ∂²S/∂u², ∂²S/∂u∂v, ∂²S/∂v².
    pub d2: [[f64; D]; 3],
}

impl<const D: usize> NurbsSurface<D> {
    /// S and its derivatives to second order at (u, v), by the quotient rule on the homogeneous
    /// map A/W: S_u = (A_u − W_u S)/W, S_uv = (A_uv − W_u S_v − W_v S_u − W_uv S)/W,
    /// S_uu = (A_uu − 2 W_u S_u − W_uu S)/W. The workspace needs `derivs` ≥ 2.
    ///
    /// # Panics
    /// If the workspace was made for fewer than two derivatives.
    pub fn derivatives_with(&self, u: f64, v: f64, e: &mut SurfaceEval) -> SurfacePoint<D> {
        let (pu, pv) = (self.ku.degree(), self.kv.degree());
        let su = e.u.eval(&self.ku, u);
        let sv = e.v.eval(&self.kv, v);
        let nu = self.ku.num_basis();
        let du: [&[f64]; 3] = [e.u.derivative(0), e.u.derivative(1), e.u.derivative(2)];
        let dv: [&[f64]; 3] = [e.v.derivative(0), e.v.derivative(1), e.v.derivative(2)];
        // Homogeneous derivatives indexed (i, j) = ∂ᵤⁱ ∂ᵥʲ for i + j ≤ 2.
        let orders = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];
        let mut a = [[0.0; D]; 6];
        let mut w = [0.0; 6];
        for b in 0..=pv {
            let j = sv - pv + b;
            for c in 0..=pu {
                let i = su - pu + c;
                let k = i + nu * j;
                let wt = self.weights[k];
                for (o, &(oi, oj)) in orders.iter().enumerate() {
                    let f = du[oi][c] * dv[oj][b] * wt;
                    w[o] += f;
                    for d in 0..D {
                        a[o][d] += f * self.points[k][d];
                    }
                }
            }
        }
        let x: [f64; D] = std::array::from_fn(|d| a[0][d] / w[0]);
        let xu: [f64; D] = std::array::from_fn(|d| (a[1][d] - w[1] * x[d]) / w[0]);
        let xv: [f64; D] = std::array::from_fn(|d| (a[2][d] - w[2] * x[d]) / w[0]);
        let xuu: [f64; D] =
            std::array::from_fn(|d| (a[3][d] - 2.0 * w[1] * xu[d] - w[3] * x[d]) / w[0]);
        let xuv: [f64; D] =
            std::array::from_fn(|d| (a[4][d] - w[1] * xv[d] - w[2] * xu[d] - w[4] * x[d]) / w[0]);
        let xvv: [f64; D] =
            std::array::from_fn(|d| (a[5][d] - 2.0 * w[2] * xv[d] - w[5] * x[d]) / w[0]);
        SurfacePoint {
            x,
            d1: [xu, xv],
            d2: [xuu, xuv, xvv],
        }
    }
}

/// The sphere of radius `r` about the origin: a quadratic NURBS semicircle (south to north
/// pole, in the xz-plane) revolved by a quadratic NURBS circle; u along the meridian, v around.
/// The poles are degenerate edges (all their control points coincide).
pub fn sphere(r: f64) -> NurbsSurface<3> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let half = NurbsCurve::new(
        KnotVector::new(2, vec![0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0]).expect("valid"),
        vec![[0.0, -r], [r, -r], [r, 0.0], [r, r], [0.0, r]],
        vec![1.0, h, 1.0, h, 1.0],
    )
    .expect("valid");
    NurbsSurface::tensor(&half, &circle(1.0), |p, q| [p[0] * q[0], p[0] * q[1], p[1]])
        .expect("valid")
}

/// The full torus with major radius `big` (centre circle in the xy-plane) and minor radius
/// `small`: the tensor product of two quadratic NURBS circles.
pub fn torus(big: f64, small: f64) -> NurbsSurface<3> {
    let profile = circle(small);
    let around = circle(1.0);
    // Profile point (ρ, z) at angle φ around z: ((big + ρ) cos φ, (big + ρ) sin φ, z); on the
    // control net the circle's corner points scale the same way, which keeps it exact.
    NurbsSurface::tensor(&profile, &around, |p, q| {
        [(big + p[0]) * q[0], (big + p[0]) * q[1], p[1]]
    })
    .expect("valid")
}

/// A cylinder of radius `r` about the z axis from z = 0 to z = `length`.
pub fn cylinder(r: f64, length: f64) -> NurbsSurface<3> {
    let line = NurbsCurve::new(
        KnotVector::uniform(1, 1),
        vec![[0.0], [length]],
        vec![1.0, 1.0],
    )
    .expect("valid");
    NurbsSurface::tensor(&circle(r), &line, |c, z| [c[0], c[1], z[0]]).expect("valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> impl Iterator<Item = (f64, f64)> {
        (0..1000).map(|k| {
            (
                (k as f64 * 0.618_033_988_749_895).fract(),
                (k as f64 * 0.754_877_666_246_693).fract(),
            )
        })
    }

    #[test]
    fn quadratic_nurbs_cylinder_is_exact() {
        let c = cylinder(0.5, 5.0);
        let mut e = c.workspace(0);
        let mut worst: f64 = 0.0;
        for (u, v) in samples() {
            let [x, y, z] = c.point_with(u, v, &mut e);
            worst = worst.max(((x * x + y * y).sqrt() - 0.5).abs());
            assert!((z - 5.0 * v).abs() < 1e-13);
        }
        assert!(worst < 1e-13, "radius error {worst}");
    }

    #[test]
    fn quadratic_nurbs_sphere_is_exact() {
        let s = sphere(2.5);
        let mut e = s.workspace(0);
        let mut worst: f64 = 0.0;
        for (u, v) in samples() {
            let [x, y, z] = s.point_with(u, v, &mut e);
            worst = worst.max(((x * x + y * y + z * z).sqrt() - 2.5).abs());
        }
        assert!(worst < 1e-13 * 2.5, "radius error {worst}");
    }

    /// A rational surface lies in its own weighted space: interpolating the exact cylinder
    /// (refined, so that the weights vary) at its Greville points gives back its control
    /// points, and hence its circles, to round-off.
    #[test]
    fn weighted_interpolation_reproduces_a_rational_surface() {
        let c = cylinder(0.5, 2.0).subdivide(0, 3).subdivide(1, 2);
        let (ku, kv) = c.knot_vectors();
        let (nu, nv) = (ku.num_basis(), kv.num_basis());
        let w = c.weights();
        let wu: Vec<f64> = (0..nu).map(|i| w[i]).collect();
        let wv: Vec<f64> = (0..nv).map(|j| w[nu * j] / w[0]).collect();
        let e = std::cell::RefCell::new(c.workspace(0));
        let r = NurbsSurface::interpolate_weighted(ku.clone(), kv.clone(), &wu, &wv, |u, v| {
            c.point_with(u, v, &mut e.borrow_mut())
        })
        .unwrap();
        let worst = r
            .points()
            .iter()
            .zip(c.points())
            .flat_map(|(a, b)| (0..3).map(move |d| (a[d] - b[d]).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 1e-13, "control points off by {worst:e}");
        let worst_w = r
            .weights()
            .iter()
            .zip(w)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst_w < 1e-15, "weights off by {worst_w:e}");
        assert!(matches!(
            NurbsSurface::interpolate_weighted(ku.clone(), kv.clone(), &wu[1..], &wv, |_, _| [0.0;
                3]),
            Err(IgaError::ControlPoints { .. })
        ));
    }

    #[test]
    fn interpolation_reproduces_the_spline_space_and_hits_the_nodes() {
        // A bicubic polynomial lies in the cubic spline space: reproduced to round-off.
        let f = |u: f64, v: f64| {
            [
                u * u * u - 2.0 * u * v + 0.5,
                v * v * v + u * v * v,
                3.0 * u * u * v - v,
            ]
        };
        let (ku, kv) = (KnotVector::uniform(3, 5), KnotVector::uniform(3, 4));
        let s = NurbsSurface::<3>::interpolate(ku, kv, f).unwrap();
        let mut e = s.workspace(0);
        let mut worst: f64 = 0.0;
        for (u, v) in samples().take(300) {
            let x = s.point_with(u, v, &mut e);
            let y = f(u, v);
            for d in 0..3 {
                worst = worst.max((x[d] - y[d]).abs());
            }
        }
        assert!(worst < 1e-12, "bicubic reproduced to {worst}");
        // A transcendental function: matched exactly at the Greville nodes only.
        let g = |u: f64, v: f64| [(3.0 * u).sin(), (2.0 * v).cos() * u, (u + v).exp()];
        let (ku, kv) = (KnotVector::uniform(3, 6), KnotVector::uniform(2, 3));
        let (gu, gv) = (ku.greville(), kv.greville());
        let s = NurbsSurface::<3>::interpolate(ku, kv, g).unwrap();
        let mut e = s.workspace(0);
        for &v in &gv {
            for &u in &gu {
                let (x, y) = (s.point_with(u, v, &mut e), g(u, v));
                for d in 0..3 {
                    assert!((x[d] - y[d]).abs() < 1e-12, "node ({u}, {v})");
                }
            }
        }
    }

    #[test]
    fn rational_basis_reproduces_the_surface_and_its_derivatives() {
        // Σ R P with R from `basis_with` against the quotient-rule derivatives (FD-checked
        // below), on a torus with perturbed weights: a generic rational surface.
        let t = torus(3.0, 1.2);
        let ws: Vec<f64> = t
            .weights()
            .iter()
            .enumerate()
            .map(|(i, w)| w * (1.0 + 0.2 * (i as f64 * 1.3).sin().abs()))
            .collect();
        let (ku, kv) = t.knot_vectors();
        let t = NurbsSurface::new(ku.clone(), kv.clone(), t.points().to_vec(), ws).unwrap();
        let mut e = t.workspace(2);
        let mut b = SurfaceBasis::default();
        let mut worst: f64 = 0.0;
        for (u, v) in samples().take(200) {
            let p = t.derivatives_with(u, v, &mut e);
            t.basis_with(u, v, &mut e, &mut b);
            let sum: f64 = b.d[0].iter().sum();
            worst = worst.max((sum - 1.0).abs());
            let want = [p.x, p.d1[0], p.d1[1], p.d2[0], p.d2[2], p.d2[1]];
            for (k, w) in want.iter().enumerate() {
                for c in 0..3 {
                    let got: f64 = b
                        .index
                        .iter()
                        .zip(&b.d[k])
                        .map(|(&i, r)| r * t.points()[i][c])
                        .sum();
                    worst = worst.max((got - w[c]).abs() / (1.0 + w[c].abs()));
                }
            }
        }
        assert!(worst < 1e-12, "worst mismatch {worst}");
    }

    #[test]
    fn surface_derivatives_match_finite_differences() {
        // A perturbed torus: a generic rational surface.
        let t = torus(3.0, 1.2);
        let pts: Vec<[f64; 3]> = t
            .points()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                [
                    p[0] + 0.1 * (i as f64).sin(),
                    p[1],
                    p[2] + 0.05 * (i as f64 * 0.7).cos(),
                ]
            })
            .collect();
        let ws: Vec<f64> = t
            .weights()
            .iter()
            .enumerate()
            .map(|(i, w)| w * (1.0 + 0.3 * (i as f64 * 1.1).sin().abs()))
            .collect();
        let (ku, kv) = t.knot_vectors();
        let s = NurbsSurface::new(ku.clone(), kv.clone(), pts, ws).unwrap();
        let mut e = s.workspace(2);
        let h = 1e-5;
        for (u, v) in samples().take(300) {
            // Stay inside the spans (the surface is only C¹ across the knots at quarters).
            let inside = |t: f64| {
                let f = (t * 4.0).fract();
                (0.01..0.99).contains(&f)
            };
            if !inside(u) || !inside(v) {
                continue;
            }
            let d = s.derivatives_with(u, v, &mut e);
            let at = |du: f64, dv: f64, e: &mut SurfaceEval| s.derivatives_with(u + du, v + dv, e);
            let (pu, mu) = (at(h, 0.0, &mut e), at(-h, 0.0, &mut e));
            let (pv, mv) = (at(0.0, h, &mut e), at(0.0, -h, &mut e));
            for c in 0..3 {
                let checks = [
                    (d.d1[0][c], (pu.x[c] - mu.x[c]) / (2.0 * h)),
                    (d.d1[1][c], (pv.x[c] - mv.x[c]) / (2.0 * h)),
                    (d.d2[0][c], (pu.d1[0][c] - mu.d1[0][c]) / (2.0 * h)),
                    (d.d2[1][c], (pv.d1[0][c] - mv.d1[0][c]) / (2.0 * h)),
                    (d.d2[1][c], (pu.d1[1][c] - mu.d1[1][c]) / (2.0 * h)),
                    (d.d2[2][c], (pv.d1[1][c] - mv.d1[1][c]) / (2.0 * h)),
                ];
                for (k, (exact, fd)) in checks.iter().enumerate() {
                    assert!(
                        (exact - fd).abs() <= 1e-6 * (1.0 + exact.abs()),
                        "check {k} comp {c} at ({u}, {v}): {exact} vs {fd}"
                    );
                }
            }
        }
    }

    #[test]
    fn surface_refinement_preserves_the_geometry() {
        let t = torus(3.0, 1.2);
        let pts: Vec<[f64; 3]> = t
            .points()
            .iter()
            .enumerate()
            .map(|(i, p)| [p[0], p[1] + 0.2 * (i as f64 * 0.3).sin(), p[2]])
            .collect();
        let (ku, kv) = t.knot_vectors();
        let s = NurbsSurface::new(ku.clone(), kv.clone(), pts, t.weights().to_vec()).unwrap();
        let r = s
            .insert_knot(0, 0.13)
            .unwrap()
            .elevate_degree(1)
            .subdivide(0, 3)
            .elevate_degree(0)
            .insert_knot(1, 0.77)
            .unwrap();
        assert_eq!(r.knot_vectors().0.degree(), 3);
        assert_eq!(r.knot_vectors().1.degree(), 3);
        let (mut e1, mut e2) = (s.workspace(0), r.workspace(0));
        let mut worst: f64 = 0.0;
        for (u, v) in samples() {
            let a = s.point_with(u, v, &mut e1);
            let b = r.point_with(u, v, &mut e2);
            for d in 0..3 {
                worst = worst.max((a[d] - b[d]).abs());
            }
        }
        assert!(worst < 1e-12, "{worst}");
    }

    #[test]
    fn quadratic_nurbs_torus_is_exact() {
        let (big, small) = (3.0, 1.2);
        let t = torus(big, small);
        let mut e = t.workspace(0);
        let mut worst: f64 = 0.0;
        for (u, v) in samples() {
            let [x, y, z] = t.point_with(u, v, &mut e);
            // Distance from the centre circle of radius `big` in the xy-plane.
            let rho = (x * x + y * y).sqrt() - big;
            worst = worst.max(((rho * rho + z * z).sqrt() - small).abs());
        }
        assert!(worst < 1e-13 * big, "tube radius error {worst}");
    }
}
