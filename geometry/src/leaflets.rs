//! The parametric leaflet curves of paper §2.1.3 (Figure 4).
//!
//! For leaflet k, p₁ and p₂ are the tops of its two commissure lines, p₃ the third commissure
//! top and p₄ the bottom of its sinus. With p_c the centroid of the triangle p₁p₂p₃, p_n the
//! midpoint of p₁p₂, t_p = (p_n − p_c)/|p_n − p_c| and n_p the unit normal of the triangle
//! pointing downwards (towards the ventricle):
//! ```text
//! free edge    quadratic B-spline with control points p₁, p_f, p₂,   p_f = p_c + x₁ t_p + x₂ n_p
//! belly curve  quadratic B-spline with control points p_m, p_b, p₄,  p_b = p_o + x₃ n_p
//! ```
//! where p_m is the midpoint of the free edge (its value at the middle parameter) and p_o the
//! projection of p_m onto the triangle's plane along n_p. Raising x₁ pulls the free edge
//! towards its own sinus (shorter), raising x₂ lowers it, raising x₃ deepens the belly.

use iga::curve::NurbsCurve;
use iga::knots::KnotVector;

use crate::GeometryError;
use crate::root::KeyPoints;

type V3 = [f64; 3];

fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn unit(a: &V3) -> V3 {
    let l = dot(a, a).sqrt();
    a.map(|x| x / l)
}
fn axpy(a: &V3, s: f64, b: &V3) -> V3 {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

/// The design variables (cm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Design {
    /// x₁: p_f's offset along t_p.
    pub x1: f64,
    /// x₂: p_f's offset along n_p.
    pub x2: f64,
    /// x₃: p_b's depth below the commissure plane.
    pub x3: f64,
}

impl Design {
    /// The paper's best compromise x* = (0.05, 0.1, 0.8) cm.
    pub const PAPER: Design = Design {
        x1: 0.05,
        x2: 0.1,
        x3: 0.8,
    };
}

/// The curves of one leaflet and the frame they were built in.
#[derive(Clone, Debug)]
pub struct LeafletCurves {
    /// p₁, p₂ (its commissure tops), p₃, p₄ (its sinus bottom).
    pub p: [V3; 4],
    /// p_c, t_p, n_p.
    pub frame: [V3; 3],
    /// p_f.
    pub pf: V3,
    /// p_b.
    pub pb: V3,
    /// p_m, the free edge's midpoint.
    pub pm: V3,
    /// The free edge (p₁ → p₂).
    pub free_edge: NurbsCurve<3>,
    /// The belly curve (p_m → p₄).
    pub belly: NurbsCurve<3>,
}

fn quadratic(points: [V3; 3]) -> NurbsCurve<3> {
    NurbsCurve::new(
        KnotVector::new(2, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]).expect("valid"),
        points.to_vec(),
        vec![1.0; 3],
    )
    .expect("valid")
}

/// The curves of leaflet k (0, 1, 2: between commissures k and k + 1, over sinus k).
///
/// # Errors
/// Non-finite design variables; coincident commissure tops.
pub fn leaflet_curves(
    keys: &KeyPoints,
    k: usize,
    d: &Design,
) -> Result<LeafletCurves, GeometryError> {
    for (name, v) in [("x1", d.x1), ("x2", d.x2), ("x3", d.x3)] {
        if !v.is_finite() {
            return Err(GeometryError::param(name, format!("{v} is not finite")));
        }
    }
    let tops = &keys.commissure_tops;
    let (p1, p2, p3) = (tops[k % 3].x, tops[(k + 1) % 3].x, tops[(k + 2) % 3].x);
    let p4 = keys.sinus_bottoms[k % 3].x;
    let pc: V3 = std::array::from_fn(|c| (p1[c] + p2[c] + p3[c]) / 3.0);
    let pn: V3 = std::array::from_fn(|c| 0.5 * (p1[c] + p2[c]));
    let tn = sub(&pn, &pc);
    if dot(&tn, &tn).sqrt() < 1e-9 {
        return Err(GeometryError::param(
            "key points",
            "coincident commissure tops".into(),
        ));
    }
    let tp = unit(&tn);
    let (e1, e2) = (sub(&p2, &p1), sub(&p3, &p1));
    let mut np = unit(&[
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ]);
    if np[2] > 0.0 {
        np = np.map(|x| -x);
    }
    let pf = axpy(&axpy(&pc, d.x1, &tp), d.x2, &np);
    let free_edge = quadratic([p1, pf, p2]);
    let pm: V3 = std::array::from_fn(|c| 0.25 * (p1[c] + 2.0 * pf[c] + p2[c]));
    let po = axpy(&pm, -dot(&sub(&pm, &pc), &np), &np);
    let pb = axpy(&po, d.x3, &np);
    let belly = quadratic([pm, pb, p4]);
    Ok(LeafletCurves {
        p: [p1, p2, p3, p4],
        frame: [pc, tp, np],
        pf,
        pb,
        pm,
        free_edge,
        belly,
    })
}

impl LeafletCurves {
    /// Arc length of the free edge (Gauss, 64 points).
    pub fn free_edge_length(&self) -> f64 {
        arc_length(&self.free_edge)
    }

    /// Height of the free edge: the distance of its midpoint p_m below the commissure plane
    /// (along n_p).
    pub fn free_edge_drop(&self) -> f64 {
        dot(&sub(&self.pm, &self.frame[0]), &self.frame[2])
    }

    /// Belly depth: the sagitta of the belly curve, the distance of its midpoint from the
    /// chord p_m p₄, signed positive towards the ventricle (along the chord's normal in the
    /// plane of the chord and n_p, oriented with n_p).
    pub fn belly_depth(&self) -> f64 {
        let np = self.frame[2];
        let chord = unit(&sub(&self.p[3], &self.pm));
        let nc = unit(&axpy(&np, -dot(&np, &chord), &chord));
        let mid = self.belly.point(0.5);
        let cmid: V3 = std::array::from_fn(|c| 0.5 * (self.pm[c] + self.p[3][c]));
        dot(&sub(&mid, &cmid), &nc)
    }
}

/// Arc length of a quadratic Bézier curve (Gauss, 64 points): x′(t) = 2(1 − t)(P₁ − P₀) + 2t(P₂ − P₁).
fn arc_length(c: &NurbsCurve<3>) -> f64 {
    let p = c.points();
    let (d0, d1) = (sub(&p[1], &p[0]), sub(&p[2], &p[1]));
    let g = iga::quadrature::GaussLegendre::new(64);
    g.nodes
        .iter()
        .zip(&g.weights)
        .map(|(&x, &w)| {
            let t = 0.5 * (x + 1.0);
            let d: V3 = std::array::from_fn(|c| 2.0 * (1.0 - t) * d0[c] + 2.0 * t * d1[c]);
            0.5 * w * dot(&d, &d).sqrt()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::root::{Root, RootParams};

    fn keys() -> KeyPoints {
        let root = Root::new(RootParams::default()).unwrap();
        let s = root.lumen_surface(36, 30).unwrap();
        root.key_points(&s)
    }

    /// Each free edge passes through p₁ and p₂; p_f and p_b sit at the prescribed offsets.
    #[test]
    fn curves_meet_the_paper_construction() {
        let keys = keys();
        for k in 0..3 {
            let c = leaflet_curves(&keys, k, &Design::PAPER).unwrap();
            let (a, b) = (c.free_edge.point(0.0), c.free_edge.point(1.0));
            assert!(dot(&sub(&a, &c.p[0]), &sub(&a, &c.p[0])).sqrt() < 1e-12);
            assert!(dot(&sub(&b, &c.p[1]), &sub(&b, &c.p[1])).sqrt() < 1e-12);
            let [pc, tp, np] = c.frame;
            let off = sub(&c.pf, &pc);
            assert!((dot(&off, &tp) - 0.05).abs() < 1e-12 && (dot(&off, &np) - 0.1).abs() < 1e-12);
            assert!(
                (dot(&tp, &np)).abs() < 1e-12 && np[2] < 0.0,
                "t_p ⊥ n_p, n_p down"
            );
            // p_b lies x₃ below the plane, above (along n_p) the projection of p_m.
            assert!((dot(&sub(&c.pb, &pc), &np) - 0.8).abs() < 1e-12);
            let lateral = axpy(&sub(&c.pb, &c.pm), -dot(&sub(&c.pb, &c.pm), &np), &np);
            assert!(dot(&lateral, &lateral).sqrt() < 1e-12);
            let (m, q) = (c.belly.point(0.0), c.belly.point(1.0));
            assert!(dot(&sub(&m, &c.pm), &sub(&m, &c.pm)).sqrt() < 1e-12);
            assert!(dot(&sub(&q, &c.p[3]), &sub(&q, &c.p[3])).sqrt() < 1e-12);
        }
    }

    /// Over the paper's 36 designs: raising x₁ shortens the free edge, raising x₂ lowers it,
    /// raising x₃ deepens the belly, monotonically for every leaflet.
    #[test]
    fn design_trends_are_monotone_over_the_paper_space() {
        let keys = keys();
        let (x1s, x2s, x3s) = ([0.05, 0.25, 0.45], [0.1, 0.3, 0.5], [0.5, 0.8, 1.1, 1.4]);
        let m = |d: Design, k: usize| leaflet_curves(&keys, k, &d).unwrap();
        for k in 0..3 {
            let c = m(Design::PAPER, k);
            eprintln!(
                "leaflet {k} at x*: free edge {:.4} cm, drop {:.4} cm, belly sagitta {:.4} cm",
                c.free_edge_length(),
                c.free_edge_drop(),
                c.belly_depth()
            );
        }
        for k in 0..3 {
            for &x2 in &x2s {
                for &x3 in &x3s {
                    let l: Vec<f64> = x1s
                        .iter()
                        .map(|&x1| m(Design { x1, x2, x3 }, k).free_edge_length())
                        .collect();
                    assert!(
                        l.windows(2).all(|w| w[1] < w[0]),
                        "free edge length vs x1: {l:?}"
                    );
                }
            }
            for &x1 in &x1s {
                for &x3 in &x3s {
                    let h: Vec<f64> = x2s
                        .iter()
                        .map(|&x2| m(Design { x1, x2, x3 }, k).free_edge_drop())
                        .collect();
                    assert!(
                        h.windows(2).all(|w| w[1] > w[0]),
                        "free edge drop vs x2: {h:?}"
                    );
                }
                for &x2 in &x2s {
                    let b: Vec<f64> = x3s
                        .iter()
                        .map(|&x3| m(Design { x1, x2, x3 }, k).belly_depth())
                        .collect();
                    assert!(
                        b.windows(2).all(|w| w[1] > w[0]),
                        "belly depth vs x3: {b:?}"
                    );
                }
            }
        }
    }
}
