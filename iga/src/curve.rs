//! NURBS curves C(u) = Σᵢ Nᵢ(u) wᵢ Pᵢ / Σᵢ Nᵢ(u) wᵢ in D dimensions, exact conics, and knot
//! insertion (Boehm's algorithm in homogeneous coordinates), which changes the basis and not the
//! curve.

use crate::basis::BasisEval;
use crate::knots::{IgaError, KnotVector};

/// A NURBS curve in D dimensions.
#[derive(Clone, Debug, PartialEq)]
pub struct NurbsCurve<const D: usize> {
    kv: KnotVector,
    points: Vec<[f64; D]>,
    weights: Vec<f64>,
}

impl<const D: usize> NurbsCurve<D> {
    /// A curve from its knot vector, control points and weights.
    ///
    /// # Errors
    /// [`IgaError::ControlPoints`] if the counts do not fit the basis, [`IgaError::Weight`] for
    /// a weight that is not positive and finite.
    pub fn new(kv: KnotVector, points: Vec<[f64; D]>, weights: Vec<f64>) -> Result<Self, IgaError> {
        let n = kv.num_basis();
        for got in [points.len(), weights.len()] {
            if got != n {
                return Err(IgaError::ControlPoints {
                    what: "NURBS curve".into(),
                    expected: n,
                    got,
                });
            }
        }
        if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(IgaError::Weight {
                what: "NURBS curve".into(),
                index: i,
                value: weights[i],
            });
        }
        Ok(Self {
            kv,
            points,
            weights,
        })
    }

    /// The knot vector.
    pub fn knots(&self) -> &KnotVector {
        &self.kv
    }

    /// The control points.
    pub fn points(&self) -> &[[f64; D]] {
        &self.points
    }

    /// The weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// C(u), using `eval` as workspace (made for this curve's knot vector).
    pub fn point_with(&self, u: f64, eval: &mut BasisEval) -> [f64; D] {
        let p = self.kv.degree();
        let s = eval.eval(&self.kv, u);
        let n = eval.derivative(0);
        let mut x = [0.0; D];
        let mut w = 0.0;
        for (r, nr) in n.iter().enumerate() {
            let i = s - p + r;
            let nw = nr * self.weights[i];
            w += nw;
            for (xd, pd) in x.iter_mut().zip(&self.points[i]) {
                *xd += nw * pd;
            }
        }
        x.map(|v| v / w)
    }

    /// C(u) (allocates a workspace).
    pub fn point(&self, u: f64) -> [f64; D] {
        self.point_with(u, &mut BasisEval::new(&self.kv, 0))
    }

    /// The same curve with the knot `u` inserted once (Boehm): the new control points are
    /// convex combinations of the old ones in homogeneous coordinates (w P, w).
    ///
    /// # Errors
    /// [`IgaError::InvalidKnots`] if the insertion would exceed the allowed multiplicity.
    pub fn insert_knot(&self, u: f64) -> Result<Self, IgaError> {
        let p = self.kv.degree();
        let k = self.kv.knots();
        let s = self.kv.find_span(u);
        let mut knots = k.to_vec();
        knots.insert(s + 1, u);
        let kv = KnotVector::new(p, knots)?;
        let hom = |i: usize| -> ([f64; D], f64) {
            (self.points[i].map(|c| c * self.weights[i]), self.weights[i])
        };
        let n = self.points.len();
        let mut pts = Vec::with_capacity(n + 1);
        let mut ws = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let (q, w) = if i + p <= s {
                hom(i)
            } else if i > s {
                hom(i - 1)
            } else {
                let a = (u - k[i]) / (k[i + p] - k[i]);
                let (p1, w1) = hom(i);
                let (p0, w0) = hom(i - 1);
                let mut q = [0.0; D];
                for d in 0..D {
                    q[d] = a * p1[d] + (1.0 - a) * p0[d];
                }
                (q, a * w1 + (1.0 - a) * w0)
            };
            pts.push(q.map(|c| c / w));
            ws.push(w);
        }
        Self::new(kv, pts, ws)
    }
}

impl<const D: usize> NurbsCurve<D> {
    /// The same curve in degree p+1 (every knot's multiplicity raised by one, so the
    /// continuity is kept). The homogeneous curve (w C, w) is a spline of degree p, hence lies in
    /// the elevated space; its control points there are found by collocation at the Greville
    /// abscissae of the new basis (unisolvent by the Schoenberg–Whitney theorem), which recovers
    /// them exactly up to round-off.
    ///
    /// # Panics
    /// Never for a valid curve (the collocation matrix is regular).
    pub fn elevate_degree(&self) -> Self {
        let p = self.kv.degree();
        let k = self.kv.knots();
        // New knots: every distinct value once more.
        let mut knots = Vec::with_capacity(k.len() + k.len());
        let mut i = 0;
        while i < k.len() {
            let mut j = i;
            while j + 1 < k.len() && k[j + 1] == k[i] {
                j += 1;
            }
            knots.extend(std::iter::repeat_n(k[i], j - i + 2));
            i = j + 1;
        }
        let kv = KnotVector::new(p + 1, knots)
            .expect("raising every multiplicity keeps the vector valid");
        let q = p + 1;
        let n = kv.num_basis();
        let greville = kv.greville();
        // Collocation matrix of the new basis and the homogeneous curve at the abscissae.
        let mut a = faer::Mat::<f64>::zeros(n, n);
        let mut rhs = faer::Mat::<f64>::zeros(n, D + 1);
        let mut enew = BasisEval::new(&kv, 0);
        let mut eold = BasisEval::new(&self.kv, 0);
        for (row, &u) in greville.iter().enumerate() {
            let s = enew.eval(&kv, u);
            for (r, v) in enew.derivative(0).iter().enumerate() {
                a[(row, s - q + r)] = *v;
            }
            let so = eold.eval(&self.kv, u);
            for (r, v) in eold.derivative(0).iter().enumerate() {
                let i = so - p + r;
                let w = self.weights[i];
                for d in 0..D {
                    rhs[(row, d)] += v * w * self.points[i][d];
                }
                rhs[(row, D)] += v * w;
            }
        }
        use faer::linalg::solvers::Solve;
        let x = a.partial_piv_lu().solve(&rhs);
        let weights: Vec<f64> = (0..n).map(|i| x[(i, D)]).collect();
        let points: Vec<[f64; D]> = (0..n)
            .map(|i| std::array::from_fn(|d| x[(i, d)] / weights[i]))
            .collect();
        Self::new(kv, points, weights)
            .expect("elevated weights are convex combinations of positive ones")
    }
}

/// The full circle of radius `r` about the origin as a quadratic NURBS: four 90° arcs, nine
/// control points on the circumscribed square, weights 1 at the arc ends and √2/2 at the corners.
pub fn circle(r: f64) -> NurbsCurve<2> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let kv = KnotVector::new(
        2,
        vec![
            0.0, 0.0, 0.0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 1.0, 1.0, 1.0,
        ],
    )
    .expect("valid");
    let pts = vec![
        [r, 0.0],
        [r, r],
        [0.0, r],
        [-r, r],
        [-r, 0.0],
        [-r, -r],
        [0.0, -r],
        [r, -r],
        [r, 0.0],
    ];
    let w = vec![1.0, h, 1.0, h, 1.0, h, 1.0, h, 1.0];
    NurbsCurve::new(kv, pts, w).expect("valid")
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quadratic_nurbs_circle_is_exact() {
        let c = circle(2.5);
        let mut e = BasisEval::new(c.knots(), 0);
        // 1,000 points (a fixed low-discrepancy sequence in [0, 1]).
        let mut worst: f64 = 0.0;
        for k in 0..1000 {
            let u = (k as f64 * 0.618_033_988_749_895).fract();
            let [x, y] = c.point_with(u, &mut e);
            worst = worst.max(((x * x + y * y).sqrt() - 2.5).abs());
        }
        assert!(worst < 1e-13 * 2.5, "radius error {worst}");
    }

    #[test]
    fn bad_curves_are_typed_errors() {
        let kv = KnotVector::uniform(2, 2);
        let e = NurbsCurve::<2>::new(kv.clone(), vec![[0.0; 2]; 3], vec![1.0; 3]).unwrap_err();
        assert_eq!(
            e,
            IgaError::ControlPoints {
                what: "NURBS curve".into(),
                expected: 4,
                got: 3
            }
        );
        let e = NurbsCurve::<2>::new(kv, vec![[0.0; 2]; 4], vec![1.0, 0.0, 1.0, 1.0]).unwrap_err();
        assert!(matches!(e, IgaError::Weight { index: 1, .. }));
    }

    #[test]
    fn the_elevated_circle_is_still_exact() {
        let c = circle(1.5).elevate_degree();
        assert_eq!(c.knots().degree(), 3);
        let mut worst: f64 = 0.0;
        for k in 0..1000 {
            let u = (k as f64 * 0.618_033_988_749_895).fract();
            let [x, y] = c.point(u);
            worst = worst.max(((x * x + y * y).sqrt() - 1.5).abs());
        }
        // Elevation may move points by round-off of the collocation solve (the 1e-12 of the
        // property test below), on top of the circle's own 1e-13.
        assert!(worst < 1e-12, "radius error {worst}");
    }

    proptest! {
        /// Degree elevation changes no point of a random rational curve by more than 1e-12.
        #[test]
        fn degree_elevation_preserves_the_curve(
            p in 1usize..=4,
            elems in 1usize..=5,
            seed in prop::collection::vec(-1.0f64..1.0, 40),
            ws in prop::collection::vec(0.3f64..2.0, 10),
        ) {
            let kv = KnotVector::uniform(p, elems);
            let n = kv.num_basis();
            let pts: Vec<[f64; 3]> = (0..n).map(|i| [seed[3 * i], seed[3 * i + 1], seed[3 * i + 2]]).collect();
            let c = NurbsCurve::new(kv, pts, ws[..n].to_vec()).unwrap();
            let e = c.elevate_degree();
            prop_assert_eq!(e.knots().degree(), p + 1);
            prop_assert_eq!(e.points().len(), n + elems);
            for k in 0..=200 {
                let u = k as f64 / 200.0;
                let (a, b) = (c.point(u), e.point(u));
                for d in 0..3 {
                    prop_assert!((a[d] - b[d]).abs() < 1e-12, "u = {}: {:?} vs {:?}", u, a, b);
                }
            }
        }

        /// Knot insertion changes no point of a random rational curve by more than 1e-12.
        #[test]
        fn knot_insertion_preserves_the_curve(
            p in 1usize..=4,
            elems in 1usize..=5,
            seed in prop::collection::vec(-1.0f64..1.0, 40),
            ws in prop::collection::vec(0.3f64..2.0, 10),
            at in 0.01f64..0.99,
        ) {
            let kv = KnotVector::uniform(p, elems);
            let n = kv.num_basis();
            let pts: Vec<[f64; 3]> = (0..n).map(|i| [seed[3 * i], seed[3 * i + 1], seed[3 * i + 2]]).collect();
            let c = NurbsCurve::new(kv, pts, ws[..n].to_vec()).unwrap();
            let refined = c.insert_knot(at).unwrap();
            prop_assert_eq!(refined.points().len(), n + 1);
            for k in 0..=200 {
                let u = k as f64 / 200.0;
                let (a, b) = (c.point(u), refined.point(u));
                for d in 0..3 {
                    prop_assert!((a[d] - b[d]).abs() < 1e-12, "u = {}: {:?} vs {:?}", u, a, b);
                }
            }
        }
    }
}
