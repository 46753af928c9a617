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
    let h = p.radius;
    let cell = |y: &V3| {
        [
            (y[0] / h).floor() as i64,
            (y[1] / h).floor() as i64,
            (y[2] / h).floor() as i64,
        ]
    };
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, y) in x.iter().enumerate() {
        grid.entry(cell(y)).or_default().push(i);
    }
    let mut pairs = Vec::new();
    for (a, y) in x.iter().enumerate() {
        let c = cell(y);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &b in list {
                        if patch[b] <= patch[a] {
                            continue;
                        }
                        let d = dist(y, &x[b]);
                        if d < p.radius && d > 0.0 && dist(&x_ref[a], &x_ref[b]) >= p.exclude {
                            pairs.push(Pair { a, b, d });
                        }
                    }
                }
            }
        }
    }
    pairs.sort_by_key(|q| (q.a, q.b));
    pairs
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
