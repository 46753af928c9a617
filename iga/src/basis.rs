//! B-spline basis functions and derivatives (The NURBS Book, algorithms A2.2 and A2.3):
//! at a point u in span s, the p+1 non-zero functions N_{s−p,p} … N_{s,p} and their derivatives
//! up to order k, by the Cox–de Boor recursion
//! N_{i,0} = [ξᵢ ≤ u < ξᵢ₊₁], N_{i,p} = (u − ξᵢ)/(ξ_{i+p} − ξᵢ) N_{i,p−1} + (ξ_{i+p+1} − u)/(ξ_{i+p+1} − ξ_{i+1}) N_{i+1,p−1},
//! and N′_{i,p} = p (N_{i,p−1}/(ξ_{i+p} − ξᵢ) − N_{i+1,p−1}/(ξ_{i+p+1} − ξ_{i+1})).
//! Evaluation writes into buffers owned by a [`BasisEval`], so the hot path never allocates.

use crate::knots::KnotVector;

/// Workspace and result of one basis evaluation: derivatives 0 … k of the p+1 non-zero
/// functions at the last point evaluated.
#[derive(Clone, Debug)]
pub struct BasisEval {
    p: usize,
    k: usize,
    /// ders[j (p+1) + r]: j-th derivative of N_{s−p+r}.
    ders: Vec<f64>,
    ndu: Vec<f64>,
    left: Vec<f64>,
    right: Vec<f64>,
    a: Vec<f64>,
}

impl BasisEval {
    /// A workspace for `kv`'s degree and derivatives up to order `k` (k ≤ p is meaningful; higher
    /// derivatives are zero).
    pub fn new(kv: &KnotVector, k: usize) -> Self {
        let p = kv.degree();
        let n = p + 1;
        Self {
            p,
            k,
            ders: vec![0.0; (k + 1) * n],
            ndu: vec![0.0; n * n],
            left: vec![0.0; n],
            right: vec![0.0; n],
            a: vec![0.0; 2 * n],
        }
    }

    /// Evaluates at u; returns the span s (the functions are N_{s−p} … N_s).
    ///
    /// # Panics
    /// If `kv` has another degree than the workspace.
    pub fn eval(&mut self, kv: &KnotVector, u: f64) -> usize {
        assert_eq!(kv.degree(), self.p, "workspace made for another degree");
        let s = kv.find_span(u);
        let (a, b) = kv.domain();
        self.eval_in_span(kv.knots(), s, u.clamp(a, b));
        s
    }

    /// Evaluates at u the functions of the given non-empty span s (N_{s−p} … N_s, the
    /// polynomial pieces of [ξₛ, ξₛ₊₁] continued to its closed ends; u is clamped to them).
    /// At a knot u = ξₛ₊₁ this gives the limit from the left, which is what an element that
    /// ends there must see: [`eval`](Self::eval) would pick the next span, whose functions
    /// belong to other control points.
    ///
    /// # Panics
    /// If `kv` has another degree than the workspace, or s is not a non-empty span.
    pub fn eval_span(&mut self, kv: &KnotVector, u: f64, s: usize) {
        assert_eq!(kv.degree(), self.p, "workspace made for another degree");
        let k = kv.knots();
        assert!(
            s >= self.p && s + 1 < k.len() - self.p && k[s] < k[s + 1],
            "span {s} is not a non-empty span of the knot vector"
        );
        self.eval_in_span(k, s, u.clamp(k[s], k[s + 1]));
    }

    /// The highest derivative order the workspace computes.
    pub fn num_derivatives(&self) -> usize {
        self.k
    }

    /// The j-th derivatives of the p+1 non-zero functions at the last point.
    pub fn derivative(&self, j: usize) -> &[f64] {
        let n = self.p + 1;
        &self.ders[j * n..(j + 1) * n]
    }

    fn eval_in_span(&mut self, knots: &[f64], s: usize, u: f64) {
        let p = self.p;
        let n = p + 1;
        let (ndu, left, right) = (&mut self.ndu, &mut self.left, &mut self.right);
        // ndu[j n + r]: upper triangle holds basis values, lower triangle knot differences.
        ndu[0] = 1.0;
        for j in 1..=p {
            left[j] = u - knots[s + 1 - j];
            right[j] = knots[s + j] - u;
            let mut saved = 0.0;
            for r in 0..j {
                // Lower triangle.
                ndu[j * n + r] = right[r + 1] + left[j - r];
                let temp = ndu[r * n + (j - 1)] / ndu[j * n + r];
                // Upper triangle.
                ndu[r * n + j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j * n + j] = saved;
        }
        self.ders.iter_mut().for_each(|d| *d = 0.0);
        for j in 0..=p {
            self.ders[j] = ndu[j * n + p];
        }
        let a = &mut self.a;
        for r in 0..=p {
            // a holds two rows, s1 and s2, of the coefficients.
            let (mut s1, mut s2) = (0usize, 1usize);
            a[0] = 1.0;
            for kk in 1..=self.k.min(p) {
                let mut d = 0.0;
                let rk = r as isize - kk as isize;
                let pk = p - kk;
                if r >= kk {
                    a[s2 * n] = a[s1 * n] / ndu[(pk + 1) * n + rk as usize];
                    d = a[s2 * n] * ndu[rk as usize * n + pk];
                }
                let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
                let j2 = if r as isize - 1 <= pk as isize {
                    kk - 1
                } else {
                    p - r
                };
                for j in j1..=j2 {
                    let idx = (rk + j as isize) as usize;
                    a[s2 * n + j] = (a[s1 * n + j] - a[s1 * n + j - 1]) / ndu[(pk + 1) * n + idx];
                    d += a[s2 * n + j] * ndu[idx * n + pk];
                }
                if r <= pk {
                    a[s2 * n + kk] = -a[s1 * n + kk - 1] / ndu[(pk + 1) * n + r];
                    d += a[s2 * n + kk] * ndu[r * n + pk];
                }
                self.ders[kk * n + r] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        // Multiply by p!/(p−k)!.
        let mut f = p as f64;
        for kk in 1..=self.k.min(p) {
            for r in 0..=p {
                self.ders[kk * n + r] *= f;
            }
            f *= (p - kk) as f64;
        }
    }
}

/// All n basis values at u, as a dense vector (allocating convenience for tests and tools).
pub fn values(kv: &KnotVector, u: f64) -> Vec<f64> {
    let mut e = BasisEval::new(kv, 0);
    let s = e.eval(kv, u);
    let mut out = vec![0.0; kv.num_basis()];
    let p = kv.degree();
    out[s - p..=s].copy_from_slice(e.derivative(0));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A random open knot vector: degree 0–5, 1–8 elements with random lengths, some interior
    /// knots repeated up to p times.
    fn knot_vector() -> impl Strategy<Value = KnotVector> {
        (
            0usize..=5,
            prop::collection::vec((0.05f64..1.0, 1usize..=5), 1..8),
        )
            .prop_map(|(p, elems)| {
                let mut k = vec![0.0; p + 1];
                let mut t = 0.0;
                let last = elems.len() - 1;
                for (e, (len, mult)) in elems.into_iter().enumerate() {
                    t += len;
                    if e < last {
                        k.extend(std::iter::repeat_n(t, mult.min(p.max(1))));
                    }
                }
                k.extend(std::iter::repeat_n(t, p + 1));
                KnotVector::new(p, k).expect("constructed valid")
            })
    }

    proptest! {
        #[test]
        fn partition_of_unity_and_non_negativity(kv in knot_vector(), x in 0.0f64..=1.0) {
            let (a, b) = kv.domain();
            let v = values(&kv, a + x * (b - a));
            let sum: f64 = v.iter().sum();
            prop_assert!((sum - 1.0).abs() < 1e-13, "sum {}", sum);
            prop_assert!(v.iter().all(|n| *n >= -1e-15));
        }

        /// At an interior knot, the functions of the span that ends there are its left
        /// limits: continuous ones agree with the next span's functions of the same index.
        #[test]
        fn a_span_evaluated_at_its_closed_end_is_its_left_limit(kv in knot_vector(), x in 0.0f64..=1.0) {
            let p = kv.degree();
            let (a, b) = kv.domain();
            let s = kv.find_span(a + x * (b - a));
            let (start, end) = (kv.knots()[s], kv.knots()[s + 1]);
            let mut e = BasisEval::new(&kv, 0);
            e.eval_span(&kv, end, s);
            let mut l = BasisEval::new(&kv, 0);
            l.eval(&kv, end - 1e-12 * (end - start));
            for r in 0..=p {
                prop_assert!((e.derivative(0)[r] - l.derivative(0)[r]).abs() < 1e-9,
                    "r {r}: {} vs {}", e.derivative(0)[r], l.derivative(0)[r]);
            }
        }

        #[test]
        fn derivatives_match_finite_differences(kv in knot_vector(), x in 0.02f64..0.98) {
            let p = kv.degree();
            let (a, b) = kv.domain();
            let u = a + x * (b - a);
            let s = kv.find_span(u);
            let (ka, kb) = (kv.knots()[s], kv.knots()[s + 1]);
            // Stay inside the span so the functions are polynomials on both sides. Steps:
            // rounding ~ε/h for the first difference, ~ε/h² for the second, whose O(h²)
            // truncation Richardson extrapolation removes (degree 5 on a short span needs it).
            let (h, h2) = (1e-5 * (kb - ka), 1e-3 * (kb - ka));
            prop_assume!(u - 2.0 * h2 > ka && u + 2.0 * h2 < kb);
            let mut e = BasisEval::new(&kv, 2);
            e.eval(&kv, u);
            let (d1, d2) = (e.derivative(1).to_vec(), e.derivative(2).to_vec());
            let val = |t: f64| { let mut w = BasisEval::new(&kv, 0); w.eval(&kv, t); w.derivative(0).to_vec() };
            let (vp, vm, v0) = (val(u + h), val(u - h), val(u));
            let (vp2, vm2) = (val(u + h2), val(u - h2));
            let (vp4, vm4) = (val(u + h2 / 2.0), val(u - h2 / 2.0));
            let scale1 = d1.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            let scale2 = d2.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            for r in 0..=p {
                let fd1 = (vp[r] - vm[r]) / (2.0 * h);
                let dh = (vp2[r] - 2.0 * v0[r] + vm2[r]) / (h2 * h2);
                let dh2 = (vp4[r] - 2.0 * v0[r] + vm4[r]) / (h2 * h2 / 4.0);
                let fd2 = (4.0 * dh2 - dh) / 3.0;
                prop_assert!((fd1 - d1[r]).abs() <= 1e-6 * scale1, "N'{}: {} vs {}", r, d1[r], fd1);
                if p >= 2 {
                    prop_assert!((fd2 - d2[r]).abs() <= 1e-6 * scale2, "N''{}: {} vs {}", r, d2[r], fd2);
                }
            }
            // Derivatives of a partition of unity sum to zero.
            prop_assert!(d1.iter().sum::<f64>().abs() <= 1e-10 * scale1);
        }
    }

    #[test]
    fn quadratic_bernstein_values() {
        // One element, p = 2: Bernstein polynomials (1−u)², 2u(1−u), u².
        let kv = KnotVector::uniform(2, 1);
        let mut e = BasisEval::new(&kv, 2);
        e.eval(&kv, 0.3);
        let v = e.derivative(0);
        assert!(
            (v[0] - 0.49).abs() < 1e-15
                && (v[1] - 0.42).abs() < 1e-15
                && (v[2] - 0.09).abs() < 1e-15
        );
        let d = e.derivative(1);
        assert!(
            (d[0] + 1.4).abs() < 1e-14 && (d[1] - 0.8).abs() < 1e-14 && (d[2] - 0.6).abs() < 1e-14
        );
        assert_eq!(e.derivative(2), &[2.0, -4.0, 2.0]);
    }
}
