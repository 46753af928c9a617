//! Trivariate NURBS volumes V(u, v, w) with their Jacobian ∂x/∂(u, v, w), and the exact
//! thick-walled tube (annulus × length) built from quadratic circles.
//!
//! Control points are stored with u fastest, then v, then w: index i + nᵤ (j + n_v k).

use crate::basis::BasisEval;
use crate::curve::{NurbsCurve, circle};
use crate::knots::{IgaError, KnotVector};

/// A trivariate NURBS volume in 3-D.
#[derive(Clone, Debug, PartialEq)]
pub struct NurbsVolume {
    knots: [KnotVector; 3],
    points: Vec<[f64; 3]>,
    weights: Vec<f64>,
}

/// Workspaces of a volume evaluation (first derivatives in each direction).
#[derive(Clone, Debug)]
pub struct VolumeEval {
    e: [BasisEval; 3],
}

impl NurbsVolume {
    /// A volume from knot vectors, control points (u fastest) and weights.
    ///
    /// # Errors
    /// [`IgaError::ControlPoints`], [`IgaError::Weight`].
    pub fn new(
        knots: [KnotVector; 3],
        points: Vec<[f64; 3]>,
        weights: Vec<f64>,
    ) -> Result<Self, IgaError> {
        let n: usize = knots.iter().map(KnotVector::num_basis).product();
        for got in [points.len(), weights.len()] {
            if got != n {
                return Err(IgaError::ControlPoints {
                    what: "NURBS volume".into(),
                    expected: n,
                    got,
                });
            }
        }
        if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(IgaError::Weight {
                what: "NURBS volume".into(),
                index: i,
                value: weights[i],
            });
        }
        Ok(Self {
            knots,
            points,
            weights,
        })
    }

    /// A workspace.
    pub fn workspace(&self) -> VolumeEval {
        VolumeEval {
            e: [0, 1, 2].map(|d| BasisEval::new(&self.knots[d], 1)),
        }
    }

    /// The point x(u, v, w) and the Jacobian J[a][b] = ∂x_a/∂ξ_b (quotient rule on the rational
    /// map: x = A/W, ∂x = (∂A − x ∂W)/W).
    pub fn eval(&self, xi: [f64; 3], e: &mut VolumeEval) -> ([f64; 3], [[f64; 3]; 3]) {
        let spans: [usize; 3] = std::array::from_fn(|d| e.e[d].eval(&self.knots[d], xi[d]));
        let deg: [usize; 3] = std::array::from_fn(|d| self.knots[d].degree());
        let n = [self.knots[0].num_basis(), self.knots[1].num_basis()];
        let (mut a, mut w) = ([0.0; 3], 0.0);
        let (mut da, mut dw) = ([[0.0; 3]; 3], [0.0; 3]);
        let (b0, b1, b2) = (
            e.e[0].derivative(0),
            e.e[1].derivative(0),
            e.e[2].derivative(0),
        );
        let (d0, d1, d2) = (
            e.e[0].derivative(1),
            e.e[1].derivative(1),
            e.e[2].derivative(1),
        );
        for r in 0..=deg[2] {
            let k = spans[2] - deg[2] + r;
            for q in 0..=deg[1] {
                let j = spans[1] - deg[1] + q;
                for p in 0..=deg[0] {
                    let i = spans[0] - deg[0] + p;
                    let idx = i + n[0] * (j + n[1] * k);
                    let wt = self.weights[idx];
                    let val = b0[p] * b1[q] * b2[r] * wt;
                    let grad = [
                        d0[p] * b1[q] * b2[r] * wt,
                        b0[p] * d1[q] * b2[r] * wt,
                        b0[p] * b1[q] * d2[r] * wt,
                    ];
                    w += val;
                    for c in 0..3 {
                        dw[c] += grad[c];
                    }
                    for (comp, x) in self.points[idx].iter().enumerate() {
                        a[comp] += val * x;
                        for c in 0..3 {
                            da[comp][c] += grad[c] * x;
                        }
                    }
                }
            }
        }
        let x = a.map(|v| v / w);
        let jac = std::array::from_fn(|comp| {
            std::array::from_fn(|c| (da[comp][c] - x[comp] * dw[c]) / w)
        });
        (x, jac)
    }
}

impl NurbsVolume {
    /// The knot vectors in u, v, w.
    pub fn knots(&self) -> &[KnotVector; 3] {
        &self.knots
    }

    /// The control points (u fastest).
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// The weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Number of basis functions in each direction.
    pub fn num_basis(&self) -> [usize; 3] {
        std::array::from_fn(|d| self.knots[d].num_basis())
    }

    /// The same volume with other control points (e.g. displaced), weights and knots kept.
    ///
    /// # Errors
    /// [`IgaError::ControlPoints`] if the count differs.
    pub fn with_points(&self, points: Vec<[f64; 3]>) -> Result<Self, IgaError> {
        Self::new(self.knots.clone(), points, self.weights.clone())
    }

    /// Applies a curve operation to every line of control points along `dir`.
    fn map_lines(
        &self,
        dir: usize,
        op: impl Fn(NurbsCurve<3>) -> Result<NurbsCurve<3>, IgaError>,
    ) -> Result<Self, IgaError> {
        assert!(dir < 3, "a volume has directions 0, 1, 2");
        let n = self.num_basis();
        let (a, b) = ((dir + 1) % 3, (dir + 2) % 3);
        let index = |c: [usize; 3], n: [usize; 3]| c[0] + n[0] * (c[1] + n[1] * c[2]);
        type Lines = (KnotVector, [usize; 3], Vec<[f64; 3]>, Vec<f64>);
        let mut out: Option<Lines> = None;
        for ia in 0..n[a] {
            for ib in 0..n[b] {
                let at = |k: usize| {
                    let mut c = [0; 3];
                    c[dir] = k;
                    c[a] = ia;
                    c[b] = ib;
                    c
                };
                let line_p: Vec<[f64; 3]> =
                    (0..n[dir]).map(|k| self.points[index(at(k), n)]).collect();
                let line_w: Vec<f64> = (0..n[dir]).map(|k| self.weights[index(at(k), n)]).collect();
                let refined = op(NurbsCurve::new(self.knots[dir].clone(), line_p, line_w)?)?;
                let (_, m, pts, ws) = out.get_or_insert_with(|| {
                    let mut m = n;
                    m[dir] = refined.points().len();
                    let len = m[0] * m[1] * m[2];
                    (
                        refined.knots().clone(),
                        m,
                        vec![[0.0; 3]; len],
                        vec![0.0; len],
                    )
                });
                for k in 0..m[dir] {
                    let idx = index(at(k), *m);
                    pts[idx] = refined.points()[k];
                    ws[idx] = refined.weights()[k];
                }
            }
        }
        let (kv, _, pts, ws) = out.expect("at least one line");
        let mut knots = self.knots.clone();
        knots[dir] = kv;
        Self::new(knots, pts, ws)
    }

    /// The same volume with the knot `t` inserted once in direction `dir` (0, 1, 2): Boehm's
    /// insertion on every line of control points along that direction.
    ///
    /// # Errors
    /// [`IgaError::InvalidKnots`] if the multiplicity would exceed the degree.
    ///
    /// # Panics
    /// If `dir` > 2.
    pub fn insert_knot(&self, dir: usize, t: f64) -> Result<Self, IgaError> {
        self.map_lines(dir, |c| c.insert_knot(t))
    }

    /// The same volume one degree higher in direction `dir`, every multiplicity raised by one
    /// (continuity kept), by [`NurbsCurve::elevate_degree`] on each line of control points.
    ///
    /// # Panics
    /// If `dir` > 2.
    pub fn elevate_degree(&self, dir: usize) -> Self {
        self.map_lines(dir, |c| Ok(c.elevate_degree()))
            .expect("degree elevation of a valid volume is valid")
    }

    /// Uniform h-refinement: every knot span in direction `dir` split into `parts` equal spans.
    ///
    /// # Panics
    /// If `dir` > 2 or `parts` is 0.
    pub fn subdivide(&self, dir: usize, parts: usize) -> Self {
        assert!(parts > 0, "at least one part per span");
        let spans: Vec<(f64, f64)> = self.knots[dir].elements().map(|(_, a, b)| (a, b)).collect();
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

/// The thick-walled tube a ≤ r ≤ b, 0 ≤ z ≤ `length`: u around (quadratic circle), v radial
/// (linear from a to b), w axial (linear). A single patch with the seam at u = 0 ≡ 1 (the
/// O-grid multipatch tube of the spline core issue avoids the polar degeneracy of the lumen;
/// the annulus has none).
pub fn thick_tube(a: f64, b: f64, length: f64) -> NurbsVolume {
    let c: NurbsCurve<2> = circle(1.0);
    let lin = KnotVector::uniform(1, 1);
    let mut pts = Vec::new();
    let mut ws = Vec::new();
    for z in [0.0, length] {
        for r in [a, b] {
            for (p, w) in c.points().iter().zip(c.weights()) {
                pts.push([r * p[0], r * p[1], z]);
                ws.push(*w);
            }
        }
    }
    NurbsVolume::new([c.knots().clone(), lin.clone(), lin], pts, ws).expect("valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> impl Iterator<Item = [f64; 3]> {
        (0..1000).map(|k| {
            let k = k as f64;
            [
                (k * 0.618_033_988_749_895).fract(),
                (k * 0.754_877_666_246_693).fract(),
                (k * 0.569_840_290_998_053).fract(),
            ]
        })
    }

    #[test]
    fn thick_tube_maps_the_radius_exactly() {
        let (a, b, l) = (0.5, 0.75, 5.0);
        let t = thick_tube(a, b, l);
        let mut e = t.workspace();
        let mut worst: f64 = 0.0;
        for xi in samples() {
            let (x, _) = t.eval(xi, &mut e);
            let r = (x[0] * x[0] + x[1] * x[1]).sqrt();
            worst = worst
                .max((r - (a + (b - a) * xi[1])).abs())
                .max((x[2] - l * xi[2]).abs());
        }
        assert!(worst < 1e-13, "{worst}");
    }

    #[test]
    fn knot_insertion_in_every_direction_preserves_the_volume() {
        // A tube with its control points perturbed (a generic rational volume), refined in all
        // three directions at awkward places.
        let t = thick_tube(0.5, 0.75, 5.0);
        let mut pts = t.points.clone();
        for (i, p) in pts.iter_mut().enumerate() {
            let s = (i as f64 * 0.37).sin();
            p[0] += 0.05 * s;
            p[2] += 0.1 * (i as f64 * 0.91).cos();
        }
        let ws: Vec<f64> = t
            .weights
            .iter()
            .enumerate()
            .map(|(i, w)| w * (1.0 + 0.2 * (i as f64 * 1.3).sin().abs()))
            .collect();
        let v = NurbsVolume::new(t.knots.clone(), pts, ws).unwrap();
        let r = v
            .insert_knot(0, 0.3)
            .unwrap()
            .insert_knot(1, 0.41)
            .unwrap()
            .insert_knot(2, 0.77)
            .unwrap()
            .insert_knot(0, 0.3)
            .unwrap();
        assert_eq!(r.knots()[0].num_basis(), 11);
        assert_eq!(r.knots()[1].num_basis(), 3);
        // Degree elevation in every direction, then a uniform subdivision.
        let r = r
            .elevate_degree(0)
            .elevate_degree(1)
            .elevate_degree(2)
            .elevate_degree(1)
            .subdivide(2, 3);
        assert_eq!(r.knots()[1].degree(), 3);
        assert_eq!(r.knots()[2].elements().count(), 6);
        let (mut e1, mut e2) = (v.workspace(), r.workspace());
        let mut worst: f64 = 0.0;
        for xi in samples() {
            let (a, _) = v.eval(xi, &mut e1);
            let (b, _) = r.eval(xi, &mut e2);
            for d in 0..3 {
                worst = worst.max((a[d] - b[d]).abs());
            }
        }
        assert!(worst < 1e-12, "{worst}");
        // A third copy of 0.3 would exceed the quadratic degree's C⁰ limit.
        assert!(matches!(
            r.insert_knot(0, 0.3),
            Err(IgaError::InvalidKnots { .. })
        ));
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let t = thick_tube(0.5, 0.75, 5.0);
        let mut e = t.workspace();
        let h = 1e-6;
        for xi in samples().take(200) {
            // Keep away from element boundaries (the map is only C⁰ across u = ¼, ½, ¾).
            let frac = (xi[0] * 4.0).fract();
            if !(0.01..0.99).contains(&frac)
                || !(0.01..0.99).contains(&xi[1])
                || !(0.01..0.99).contains(&xi[2])
            {
                continue;
            }
            let (_, jac) = t.eval(xi, &mut e);
            for c in 0..3 {
                let (mut p, mut m) = (xi, xi);
                p[c] += h;
                m[c] -= h;
                let (xp, _) = t.eval(p, &mut e);
                let (xm, _) = t.eval(m, &mut e);
                for comp in 0..3 {
                    let fd = (xp[comp] - xm[comp]) / (2.0 * h);
                    assert!(
                        (fd - jac[comp][c]).abs() <= 1e-6 * (1.0 + jac[comp][c].abs()),
                        "∂x{comp}/∂ξ{c}: {} vs {fd}",
                        jac[comp][c]
                    );
                }
            }
            // ∂x/∂u is tangent to the circle, ∂x/∂v = (b − a) e_r, ∂x/∂w = L e_z: the columns are
            // orthogonal and det J = |∂x/∂u| (b − a) L.
            let d = jac[0][0] * (jac[1][1] * jac[2][2] - jac[1][2] * jac[2][1])
                - jac[0][1] * (jac[1][0] * jac[2][2] - jac[1][2] * jac[2][0])
                + jac[0][2] * (jac[1][0] * jac[2][1] - jac[1][1] * jac[2][0]);
            let du = (jac[0][0].powi(2) + jac[1][0].powi(2) + jac[2][0].powi(2)).sqrt();
            let expect = du * 0.25 * 5.0;
            assert!(
                (d.abs() - expect).abs() <= 1e-12 * expect,
                "det J {d} against {expect}"
            );
        }
    }
}
