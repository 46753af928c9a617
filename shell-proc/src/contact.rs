//! Frictionless penalty contact between patches (Kamensky et al. 2015 §5.2): pairs of
//! quadrature points A, B of different patches closer than the contact radius r_c in the
//! current configuration repel with the smooth potential
//! ```text
//! Ψ = Σ_pairs (k_c/3) (r_c − d)³ w_A w_B,   d = |x_A − x_B| < r_c,
//! ```
//! (w the reference area weights), so the force f_A = k_c (r_c − d)² e w_A w_B (e = (x_A −
//! x_B)/d) and its derivative vanish as a pair enters (Newton does not chatter on the active
//! set), and ∂²Ψ/∂x_A² = k_c w_A w_B [2(r_c − d) e⊗e − ((r_c − d)²/d)(I − e⊗e)] =
//! −∂²Ψ/∂x_A∂x_B. Pairs closer than `exclude` in the reference configuration never interact
//! (points near a shared commissure). The pairs are searched anew at every residual
//! evaluation with a uniform grid of cell r_c. The coaptation area CA of a patch is the sum of
//! the area weights of its quadrature points in at least one active pair (paper §3.2:
//! "summing over the quadrature points where contact occurs").

use std::collections::HashMap;

use crate::kinematics::V3;

/// Contact parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Contact radius r_c, cm.
    pub radius: f64,
    /// Penalty k_c, dyn/cm⁶ (force per unit area per unit area per squared penetration).
    pub stiffness: f64,
    /// Reference distance below which pairs are excluded, cm.
    pub exclude: f64,
}

/// A pair (A, B) of quadrature points with A on a lower patch than B, and their distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// Quadrature point A.
    pub a: usize,
    /// Quadrature point B.
    pub b: usize,
    /// Current distance.
    pub d: f64,
}

/// The active pairs among points `x` (current), with patches `patch` and reference positions
/// `x_ref`.
pub fn find_pairs(x: &[V3], patch: &[usize], x_ref: &[V3], p: &ContactParams) -> Vec<Pair> {
    let grid = Grid::new(x, p.radius);
    let mut pairs = Vec::new();
    for (a, y) in x.iter().enumerate() {
        for b in grid.near(y) {
            if patch[b] <= patch[a] {
                continue;
            }
            let d = dist(y, &x[b]);
            if d < p.radius && d > 0.0 && dist(&x_ref[a], &x_ref[b]) >= p.exclude {
                pairs.push(Pair { a, b, d });
            }
        }
    }
    pairs.sort_by_key(|q| (q.a, q.b));
    pairs
}

/// Which points lie within r_c of another patch's *surface*, given their [`Near`] points from
/// [`nearest_on_surfaces`] with reach r_c: point A is in contact when some
/// point B of another patch (not excluded in the reference) has A's projection onto B's
/// tangent plane within B's cell (tangential offset below `cell[B]`, the cell's reach: the
/// half-diagonal √(w_B/2) of a square of B's area weight w_B) and the normal distance |(x_A − x_B)·n_B| below r_c. Among the candidates the B
/// with the smallest tangential offset decides (the cell A projects into).
///
/// The pair test of [`find_pairs`] asks for a quadrature point of the other surface within
/// r_c, so it undercounts where the other surface's points are spaced more widely than the
/// window √(r_c² − g²) left at gap g; this test measures the distance to the surface
/// (to first order in the cell size), and converges with the surface.
pub fn near_surface(near: &[Option<Near>], p: &ContactParams) -> Vec<bool> {
    near.iter()
        .map(|n| n.is_some_and(|n| n.tangential < n.cell && n.normal.abs() < p.radius))
        .collect()
}

/// Where a point lies against the surface of another patch: the point B of that surface it
/// projects nearest to (the smallest tangential offset), the offset, the signed normal distance
/// (x_A − x_B)·n_B and B's cell reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Near {
    /// Quadrature point B.
    pub b: usize,
    /// Tangential offset of A from B, cm.
    pub tangential: f64,
    /// Signed normal distance (x_A − x_B)·n_B, cm.
    pub normal: f64,
    /// B's cell reach, cm.
    pub cell: f64,
}

/// For every point A, the [`Near`] point of another patch (not excluded in the reference)
/// within `reach` plus the largest cell reach, chosen by the smallest tangential offset
/// ([`near_surface`]'s test); `None` where there is none.
pub fn nearest_on_surfaces(
    x: &[V3],
    normal: &[V3],
    cell: &[f64],
    patch: &[usize],
    x_ref: &[V3],
    p: &ContactParams,
    reach: f64,
) -> Vec<Option<Near>> {
    let smax = cell.iter().fold(0.0f64, |m, c| m.max(*c));
    let h = reach + smax;
    let grid = Grid::new(x, h);
    x.iter()
        .enumerate()
        .map(|(a, y)| {
            let mut best: Option<Near> = None;
            for b in grid.near(y) {
                if patch[b] == patch[a] || dist(&x_ref[a], &x_ref[b]) < p.exclude {
                    continue;
                }
                let r: V3 = std::array::from_fn(|k| y[k] - x[b][k]);
                let d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                if d2 >= h * h {
                    continue;
                }
                let dn = r[0] * normal[b][0] + r[1] * normal[b][1] + r[2] * normal[b][2];
                let dt = (d2 - dn * dn).max(0.0).sqrt();
                if best.is_none_or(|n| dt < n.tangential) {
                    best = Some(Near {
                        b,
                        tangential: dt,
                        normal: dn,
                        cell: cell[b],
                    });
                }
            }
            best
        })
        .collect()
}

/// Points binned on a uniform grid of cell `h`: the points within `h` of a place are in its
/// cell and the 26 around it.
struct Grid {
    h: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl Grid {
    fn new(x: &[V3], h: f64) -> Self {
        let mut g = Self {
            h,
            cells: HashMap::new(),
        };
        for (i, y) in x.iter().enumerate() {
            g.cells.entry(g.key(y)).or_default().push(i);
        }
        g
    }

    fn key(&self, y: &V3) -> [i64; 3] {
        y.map(|c| (c / self.h).floor() as i64)
    }

    /// The points of the cells around `y` (a superset of those within `h`).
    fn near(&self, y: &V3) -> impl Iterator<Item = usize> + '_ {
        let c = self.key(y);
        (-1..=1)
            .flat_map(move |dx| (-1..=1).flat_map(move |dy| (-1..=1).map(move |dz| [dx, dy, dz])))
            // (Saturating: a Newton trial far out, which the line search is about to refuse,
            // has keys at the ends of i64.)
            .filter_map(move |d| {
                self.cells.get(&[
                    c[0].saturating_add(d[0]),
                    c[1].saturating_add(d[1]),
                    c[2].saturating_add(d[2]),
                ])
            })
            .flatten()
            .copied()
    }
}

fn dist(a: &V3, b: &V3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Ψ, the force on A (−∂Ψ/∂x_A; B gets the opposite) and ∂²Ψ/∂x_A² of one pair with weights
/// w_A w_B = `ww`.
pub fn pair_response(xa: &V3, xb: &V3, ww: f64, p: &ContactParams) -> (f64, V3, [[f64; 3]; 3]) {
    let r: V3 = std::array::from_fn(|c| xa[c] - xb[c]);
    let d = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let e = r.map(|x| x / d);
    let g = p.radius - d;
    let k = p.stiffness * ww;
    let psi = k * g * g * g / 3.0;
    let f = e.map(|x| k * g * g * x);
    let h = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let eij = e[i] * e[j];
            k * (2.0 * g * eij - g * g / d * (f64::from(u8::from(i == j)) - eij))
        })
    });
    (psi, f, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Newton trial far out (coordinates near f64::MAX, keys at the ends of i64) finds no
    /// neighbours instead of overflowing; the points near the origin still find theirs.
    #[test]
    fn points_far_out_have_no_neighbours_and_do_not_overflow() {
        let x = vec![
            [0.0, 0.0, 0.0],
            [0.01, 0.0, 0.0],
            [f64::MAX, -f64::MAX, 1e300],
        ];
        let g = Grid::new(&x, 0.05);
        let mut near0: Vec<usize> = g.near(&x[0]).collect();
        near0.sort_unstable();
        assert_eq!(near0, vec![0, 1]);
        // (At the saturated ends a cell may be visited more than once: harmless for the
        // nearest-point search.)
        assert!(g.near(&x[2]).all(|b| b == 2));
        assert_eq!(g.near(&[-f64::MAX, f64::MAX, -1e300]).count(), 0);
    }

    /// Cell-centred points of an `n` × `m` grid over [x0, x0 + a] × [0, 1] at height z, with
    /// their normals (+z), reaches and patch.
    fn plate(x0: f64, a: f64, n: usize, m: usize, z: f64) -> Vec<(V3, f64)> {
        let (hx, hy) = (a / n as f64, 1.0 / m as f64);
        let mut out = Vec::new();
        for j in 0..m {
            for i in 0..n {
                let x = [x0 + hx * (i as f64 + 0.5), hy * (j as f64 + 0.5), z];
                out.push((x, (hx * hx + hy * hy).sqrt() / 2.0));
            }
        }
        out
    }

    /// Plate A over [0, 1]² (40 × 40 points) under plate B over [0.5, 1.5] × [0, 1] at a gap
    /// of 0.04 (r_c 0.05), B's points n × n: the area of A within r_c of B's surface is the
    /// overlap 0.5, to within the reach of B's cells, whatever B's spacing; the pair test
    /// (a point of B within r_c) misses most of it once B's spacing exceeds the window
    /// √(r_c² − g²) = 0.03.
    #[test]
    fn near_surface_measures_the_overlap_of_offset_plates() {
        let p = ContactParams {
            radius: 0.05,
            stiffness: 1.0,
            exclude: 0.0,
        };
        let a = plate(0.0, 1.0, 40, 40, 0.0);
        let wa = 1.0 / 1600.0;
        let mut errors = Vec::new();
        for n in [10, 20, 40] {
            let b = plate(0.5, 1.0, n, n, 0.04);
            let pts: Vec<(V3, f64, usize)> = a
                .iter()
                .map(|&(x, c)| (x, c, 0))
                .chain(b.iter().map(|&(x, c)| (x, c, 1)))
                .collect();
            let x: Vec<V3> = pts.iter().map(|q| q.0).collect();
            let cell: Vec<f64> = pts.iter().map(|q| q.1).collect();
            let patch: Vec<usize> = pts.iter().map(|q| q.2).collect();
            let normals = vec![[0.0, 0.0, 1.0]; x.len()];
            let near = nearest_on_surfaces(&x, &normals, &cell, &patch, &x, &p, p.radius);
            let on = near_surface(&near, &p);
            let area = on[..a.len()].iter().filter(|&&c| c).count() as f64 * wa;
            let pairs = find_pairs(&x, &patch, &x, &p);
            let mut paired = vec![false; a.len()];
            pairs.iter().for_each(|q| paired[q.a] = true);
            let pair_area = paired.iter().filter(|&&c| c).count() as f64 * wa;
            let reach = (2.0f64).sqrt() / (2.0 * n as f64);
            eprintln!(
                "B {n}×{n}: near-surface area {area:.4}, pair area {pair_area:.4} (overlap 0.5)"
            );
            // Never less than the overlap, at most the reach of B's cells (and A's spacing) more.
            assert!(area >= 0.5 - 1e-12, "{area}");
            assert!(area <= 0.5 + reach + 1.0 / 40.0, "{area}");
            if n == 10 {
                assert!(pair_area < 0.3, "{pair_area}");
            }
            errors.push(area - 0.5);
        }
        assert!(errors[2] <= errors[0], "{errors:?}");
    }
}
