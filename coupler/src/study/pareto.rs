//! The Pareto front of designs under objectives to maximize (EOA, CA, and any other): a design
//! is dominated when another is at least as good in every objective and better in one; the
//! front is the designs that no other dominates. Designs with a non-finite objective (not
//! evaluated, failed) are on no front.

/// Whether `a` dominates `b` (every objective maximized).
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    debug_assert_eq!(a.len(), b.len());
    a.iter().zip(b).all(|(x, y)| x >= y) && a.iter().zip(b).any(|(x, y)| x > y)
}

/// The indices of the non-dominated points among `points` (each a vector of objectives to
/// maximize), in their order. O(n²) comparisons: a study has tens to hundreds of designs.
pub fn front(points: &[Vec<f64>]) -> Vec<usize> {
    let ok = |p: &[f64]| !p.is_empty() && p.iter().all(|v| v.is_finite());
    (0..points.len())
        .filter(|&i| {
            ok(&points[i])
                && !points
                    .iter()
                    .any(|q| ok(q) && q.len() == points[i].len() && dominates(q, &points[i]))
        })
        .collect()
}

/// Non-dominated sorting (NSGA-II's fronts): rank 0 is [`front`], rank 1 the front of the
/// rest, and so on; `None` for points with a non-finite objective.
pub fn ranks(points: &[Vec<f64>]) -> Vec<Option<usize>> {
    let ok = |p: &[f64]| !p.is_empty() && p.iter().all(|v| v.is_finite());
    let mut rank: Vec<Option<usize>> = vec![None; points.len()];
    let mut left: Vec<usize> = (0..points.len()).filter(|&i| ok(&points[i])).collect();
    let mut r = 0;
    while !left.is_empty() {
        let now: Vec<usize> = left
            .iter()
            .copied()
            .filter(|&i| !left.iter().any(|&j| dominates(&points[j], &points[i])))
            .collect();
        for &i in &now {
            rank[i] = Some(r);
        }
        left.retain(|i| !now.contains(i));
        r += 1;
    }
    rank
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Schaffer's problem N.1 turned to maximization, f = (−x², −(x − 2)²) on a grid of x in
    /// [−1, 3]: its Pareto set is exactly x ∈ [0, 2] (a known front), so the front of the grid
    /// is the grid points in [0, 2] and nothing else; the second rank is the nearest points on
    /// either side.
    #[test]
    fn the_front_of_schaffers_problem_is_its_known_pareto_set() {
        let xs: Vec<f64> = (0..=40).map(|k| -1.0 + 0.1 * k as f64).collect();
        let f: Vec<Vec<f64>> = xs
            .iter()
            .map(|x| vec![-x * x, -(x - 2.0).powi(2)])
            .collect();
        let on: Vec<usize> = front(&f);
        let expected: Vec<usize> = (0..xs.len())
            .filter(|&k| xs[k] >= -1e-12 && xs[k] <= 2.0 + 1e-12)
            .collect();
        assert_eq!(on, expected);
        assert_eq!(on.len(), 21);
        let r = ranks(&f);
        for &k in &on {
            assert_eq!(r[k], Some(0));
        }
        // x = −0.1 and x = 2.1 are dominated only by front points: rank 1.
        assert_eq!(r[9], Some(1));
        assert_eq!(r[31], Some(1));
        assert_eq!(r[0], Some(10));
        assert_eq!(r[40], Some(10));
    }

    /// Ties and failures: equal points do not dominate each other; a NaN is on no front and
    /// dominates nothing.
    #[test]
    fn equal_points_share_the_front_and_failed_ones_are_on_none() {
        let f = vec![
            vec![1.0, 2.0],
            vec![1.0, 2.0],
            vec![0.5, 1.0],
            vec![f64::NAN, 9.0],
            vec![2.0, 0.0],
        ];
        assert_eq!(front(&f), vec![0, 1, 4]);
        assert_eq!(ranks(&f), vec![Some(0), Some(0), Some(1), None, Some(0)]);
    }
}
