//! Open knot vectors Ξ = (ξ₀, …, ξ_{n+p}) of degree p with n basis functions: non-decreasing,
//! first and last knot repeated p+1 times, interior knots at most p times (multiplicity p gives
//! a C⁰ line, as at patch-internal material interfaces; degree 0 allows 1).

/// Errors of the spline core; every variant names what is wrong and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IgaError {
    /// A knot vector that is not a valid open knot vector of its degree.
    #[error("knot vector (degree {degree}): {detail} at knot index {index}")]
    InvalidKnots {
        /// Degree.
        degree: usize,
        /// Offending index.
        index: usize,
        /// What is wrong.
        detail: String,
    },
    /// The number of control points does not fit the basis.
    #[error("{what}: {got} control points, the basis needs {expected}")]
    ControlPoints {
        /// Which object, e.g. "curve".
        what: String,
        /// Number the basis needs.
        expected: usize,
        /// Number given.
        got: usize,
    },
    /// A weight that is not positive and finite.
    #[error("{what}: weight {value} of control point {index} is not positive")]
    Weight {
        /// Which object.
        what: String,
        /// Control point index.
        index: usize,
        /// The weight.
        value: f64,
    },
    /// Two patch faces declared as an interface that do not match.
    #[error("interface patch {patch_a} face {face_a} / patch {patch_b} face {face_b}: {detail}")]
    Interface {
        /// First patch.
        patch_a: usize,
        /// Its face (u0, u1, v0, v1, w0, w1).
        face_a: String,
        /// Second patch.
        patch_b: usize,
        /// Its face.
        face_b: String,
        /// What does not match.
        detail: String,
    },
    /// A geometry map whose Jacobian is singular or inverted at a quadrature point.
    #[error("patch {patch}, element {element:?}: Jacobian determinant {det:e} at ξ = {xi:?}")]
    Jacobian {
        /// Patch.
        patch: usize,
        /// Knot-span indices of the element in u, v, w.
        element: [usize; 3],
        /// Parametric point.
        xi: [f64; 3],
        /// The determinant.
        det: f64,
    },
    /// A boundary name the domain does not define.
    #[error("no boundary named {name:?} (the domain has {known})")]
    Boundary {
        /// The name asked for.
        name: String,
        /// The names that exist.
        known: String,
    },
    /// A direct factorization failed (e.g. the matrix is not positive definite).
    #[error("{what} factorization failed: {detail}")]
    Factorization {
        /// Which factorization.
        what: &'static str,
        /// faer's reason.
        detail: String,
    },
    /// An iterative method stopped before reaching its tolerance.
    #[error(
        "{method} did not converge: relative residual {residual:e} after {iterations} iterations (target {target:e})"
    )]
    NoConvergence {
        /// The method.
        method: &'static str,
        /// Iterations done.
        iterations: usize,
        /// Relative residual ‖b − Ax‖/‖b‖ reached.
        residual: f64,
        /// The tolerance asked for.
        target: f64,
    },
    /// A geometry description (file or case entry) that is malformed.
    #[error("{what}: {detail}")]
    Format {
        /// The entry (file, path inside it).
        what: String,
        /// What is wrong.
        detail: String,
    },
    /// Writing or reading output failed.
    #[error("output {path}: {detail}")]
    Output {
        /// The file.
        path: String,
        /// The cause.
        detail: String,
    },
}

/// A validated open knot vector.
#[derive(Clone, Debug, PartialEq)]
pub struct KnotVector {
    degree: usize,
    knots: Vec<f64>,
}

impl KnotVector {
    /// Validates `knots` as an open knot vector of degree `degree`.
    ///
    /// # Errors
    /// [`IgaError::InvalidKnots`]: a non-finite or decreasing knot, an end knot not repeated
    /// p+1 times, an interior knot repeated more than p times, or fewer than p+1 functions.
    pub fn new(degree: usize, knots: Vec<f64>) -> Result<Self, IgaError> {
        let p = degree;
        let err = |index: usize, detail: String| IgaError::InvalidKnots {
            degree: p,
            index,
            detail,
        };
        if knots.len() < 2 * (p + 1) {
            return Err(err(
                knots.len(),
                format!("{} knots, need at least {}", knots.len(), 2 * (p + 1)),
            ));
        }
        if let Some(i) = knots.iter().position(|k| !k.is_finite()) {
            return Err(err(i, format!("knot {} is not finite", knots[i])));
        }
        if let Some(i) = knots.windows(2).position(|w| w[1] < w[0]) {
            return Err(err(
                i + 1,
                format!("knots decrease ({} after {})", knots[i + 1], knots[i]),
            ));
        }
        let m = knots.len();
        if knots[m - 1] <= knots[0] {
            return Err(err(m - 1, "the knot vector spans no interval".into()));
        }
        for i in 0..=p {
            if knots[i] != knots[0] {
                return Err(err(
                    i,
                    format!("the first knot must be repeated {} times", p + 1),
                ));
            }
            if knots[m - 1 - i] != knots[m - 1] {
                return Err(err(
                    m - 1 - i,
                    format!("the last knot must be repeated {} times", p + 1),
                ));
            }
        }
        let mut i = p + 1;
        while i < m - p - 1 {
            let mut j = i;
            while j + 1 < m && knots[j + 1] == knots[i] {
                j += 1;
            }
            let mult = j - i + 1;
            // At most p (C⁰); degree 0 is discontinuous by nature.
            let most = p.max(1);
            if knots[i] != knots[m - 1] && mult > most {
                return Err(err(
                    i,
                    format!(
                        "interior knot {} repeated {mult} times, at most {most}",
                        knots[i]
                    ),
                ));
            }
            i = j + 1;
        }
        Ok(Self { degree, knots })
    }

    /// A uniform open knot vector on [0, 1] with `elements` elements and continuity C^{p−1}.
    ///
    /// # Panics
    /// If `elements` is 0.
    pub fn uniform(degree: usize, elements: usize) -> Self {
        assert!(elements > 0, "a knot vector needs at least one element");
        let mut k = vec![0.0; degree + 1];
        k.extend((1..elements).map(|e| e as f64 / elements as f64));
        k.extend(std::iter::repeat_n(1.0, degree + 1));
        Self::new(degree, k).expect("uniform knot vectors are valid")
    }

    /// Degree p.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The Greville abscissae ξᵢ = (t_{i+1} + … + t_{i+p})/p, one per basis function (the
    /// nodes at which interpolation with this basis is well posed).
    pub fn greville(&self) -> Vec<f64> {
        let p = self.degree;
        if p == 0 {
            return (0..self.num_basis())
                .map(|i| 0.5 * (self.knots[i] + self.knots[i + 1]))
                .collect();
        }
        (0..self.num_basis())
            .map(|i| self.knots[i + 1..=i + p].iter().sum::<f64>() / p as f64)
            .collect()
    }

    /// The knots.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Number of basis functions n = (number of knots) − p − 1.
    pub fn num_basis(&self) -> usize {
        self.knots.len() - self.degree - 1
    }

    /// The parametric domain [ξ₀, ξ_last].
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[0], self.knots[self.knots.len() - 1])
    }

    /// The span index s with ξₛ ≤ u < ξₛ₊₁ (the last non-empty span for u at the right end;
    /// u outside the domain is clamped to it). Basis functions s−p … s are non-zero there.
    pub fn find_span(&self, u: f64) -> usize {
        let p = self.degree;
        let n = self.num_basis();
        let (a, b) = self.domain();
        let u = u.clamp(a, b);
        if u >= self.knots[n] {
            // The last non-empty span.
            let mut s = n - 1;
            while self.knots[s] == self.knots[s + 1] {
                s -= 1;
            }
            return s;
        }
        // Binary search in [p, n).
        let (mut lo, mut hi) = (p, n);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if u < self.knots[mid] {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        lo
    }

    /// The non-empty spans (elements) as (span index, [ξₛ, ξₛ₊₁]).
    pub fn elements(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        (self.degree..self.num_basis()).filter_map(|s| {
            let (a, b) = (self.knots[s], self.knots[s + 1]);
            (b > a).then_some((s, a, b))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_knot_vectors_name_the_index() {
        let e = KnotVector::new(2, vec![0.0, 0.0, 0.0, 0.6, 0.4, 1.0, 1.0, 1.0]).unwrap_err();
        assert!(matches!(e, IgaError::InvalidKnots { index: 4, .. }), "{e}");
        let e = KnotVector::new(2, vec![0.0, 0.0, 0.5, 1.0, 1.0, 1.0]).unwrap_err();
        assert!(
            e.to_string()
                .contains("first knot must be repeated 3 times"),
            "{e}"
        );
        let e = KnotVector::new(1, vec![0.0, 0.0, 0.5, 0.5, 1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("repeated 2 times, at most 1"), "{e}");
        let e = KnotVector::new(2, vec![0.0, 0.0, 0.0, f64::NAN, 1.0, 1.0, 1.0]).unwrap_err();
        assert!(matches!(e, IgaError::InvalidKnots { index: 3, .. }), "{e}");
    }

    #[test]
    fn spans_and_elements() {
        let kv = KnotVector::new(2, vec![0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0]).unwrap();
        assert_eq!(kv.num_basis(), 5);
        assert_eq!(kv.find_span(0.0), 2);
        assert_eq!(kv.find_span(0.49), 2);
        assert_eq!(kv.find_span(0.5), 4);
        assert_eq!(kv.find_span(1.0), 4);
        assert_eq!(
            kv.elements().collect::<Vec<_>>(),
            vec![(2, 0.0, 0.5), (4, 0.5, 1.0)]
        );
    }
}
