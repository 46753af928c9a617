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
use iga::surface::NurbsSurface;

use crate::GeometryError;
use crate::root::KeyPoints;

type V3 = [f64; 3];

fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[cfg(test)]
fn norm(a: &V3) -> f64 {
    dot(a, a).sqrt()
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
            return Err(GeometryError::param(
                &format!("design.{name}"),
                format!("{v} cm is not finite"),
            ));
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

/// The leaflet surface of leaflet k: a Gordon surface through its five curves, interpolated by
/// a cubic B-spline with `nu` × `nv` elements (s across from commissure k to k + 1, t from the
/// attachment to the free edge).
///
/// The curves: at t = 0 the sinus attachment (on the root surface, from the bottom of
/// commissure line k through the sinus bottom p₄ to the bottom of line k + 1); at t = 1 the free
/// edge; at s = 0 and s = 1 the commissure lines (on the root surface, bottom to top); at s = ½
/// the belly curve (p₄ to p_m). With Lagrange weights φᵢ(s) at s = 0, ½, 1 and ψ₀ = 1 − t,
/// ψ₁ = t, S = Σᵢ φᵢ Cᵢ(t) + Σⱼ ψⱼ Dⱼ(s) − Σᵢⱼ φᵢ ψⱼ Cᵢ(tⱼ) (the curves meet at the nine
/// corners by construction).
///
/// # Errors
/// As [`leaflet_curves`]; fewer than 2 elements a direction.
pub fn leaflet_surface(
    lumen: &iga::surface::NurbsSurface<3>,
    keys: &KeyPoints,
    k: usize,
    d: &Design,
    nu: usize,
    nv: usize,
) -> Result<(LeafletCurves, iga::surface::NurbsSurface<3>), GeometryError> {
    if nu < 2 || nv < 2 {
        return Err(GeometryError::param(
            "leaflet elements",
            format!("need ≥ 2 × 2, got {nu} × {nv}"),
        ));
    }
    let c = leaflet_curves(keys, k, d)?;
    let uc0 = keys.commissure_bottoms[k % 3].uv;
    let uc1 = keys.commissure_bottoms[(k + 1) % 3].uv;
    let top_v = keys.commissure_tops[k % 3].uv[1];
    let bottom_v = keys.sinus_bottoms[k % 3].uv[1];
    // u across the sinus, unwrapped so that it increases from commissure k to k + 1.
    let (u0, mut u1) = (uc0[0], uc1[0]);
    if u1 < u0 {
        u1 += 1.0;
    }
    let on_root = |u: f64, v: f64| lumen.point_with(u.rem_euclid(1.0), v, &mut lumen.workspace(0));
    let lines = |s: f64, t: f64, on: &dyn Fn(f64, f64) -> V3| -> V3 {
        let u = if s < 0.5 { u0 } else { u1 };
        on(u, uc0[1] + t * (top_v - uc0[1]))
    };
    let gordon = |s: f64, t: f64, on: &dyn Fn(f64, f64) -> V3| -> V3 {
        let c0 = lines(0.0, t, on);
        let c2 = lines(1.0, t, on);
        let c1 = c.belly.point(1.0 - t);
        let a = on(
            u0 + s * (u1 - u0),
            bottom_v + (uc0[1] - bottom_v) * (2.0 * s - 1.0).powi(2),
        );
        let f = c.free_edge.point(s);
        let phi = [
            2.0 * (s - 0.5) * (s - 1.0),
            -4.0 * s * (s - 1.0),
            2.0 * s * (s - 0.5),
        ];
        let psi = [1.0 - t, t];
        let corners = [
            [lines(0.0, 0.0, on), lines(0.0, 1.0, on)],
            [c.belly.point(1.0), c.belly.point(0.0)],
            [lines(1.0, 0.0, on), lines(1.0, 1.0, on)],
        ];
        std::array::from_fn(|q| {
            let mut x =
                phi[0] * c0[q] + phi[1] * c1[q] + phi[2] * c2[q] + psi[0] * a[q] + psi[1] * f[q];
            for i in 0..3 {
                for j in 0..2 {
                    x -= phi[i] * psi[j] * corners[i][j][q];
                }
            }
            x
        })
    };
    let surface = iga::surface::NurbsSurface::interpolate(
        KnotVector::uniform(3, nu),
        KnotVector::uniform(3, nv),
        |s, t| gordon(s, t, &on_root),
    )?;
    Ok((c, surface))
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

/// The fictitious smooth extension of a leaflet surface `s` (s across, t from the attachment
/// to the free edge, on [0, 1]²) beyond its attached edges s = 0, s = 1 and t = 0 into the
/// artery wall, whose inner surface is `lumen` (paper §2.2, Fig. 8: the penalty coupling of
/// eq. 12 is integrated where the extended mid-surface lies in the wall; the extension is not
/// part of the leaflet).
///
/// The leaflet often leaves the wall nearly tangentially (at the commissures), so continuing
/// it straight would skim along the lumen. The extension therefore starts tangent to the
/// leaflet and bends into the wall: with (s̄, t̄) the nearest point of [0, 1]² and
/// (Δs, Δt) = (s − s̄, t − t̄),
/// ```text
/// F = S + Δs S_s + Δt S_t + Δs Δt S_st                         (first-order continuation)
///   + Δs² (A(t̄) + Δt A′(t̄)) + Δt² (B(s̄) + Δs B′(s̄))          (bending),
/// A = (d N − δ S_s)/δ² at s = 1, (d N + δ S_s)/δ² at s = 0,  B = (d N + δ S_t)/δ² at t = 0,
/// ```
/// all at (s̄, t̄), with N the lumen's outward unit normal at the edge (interpolated along it in
/// the leaflet's own spline space) and δ the parametric width of the extension element (`depth`
/// over the edge's mean parametric speed); in the two corners a biquadratic term
/// (Δs/δ)²(Δt/δ_b)² C removes what the two bendings add beyond S + d N there. The far rims sit
/// at S + d N: `depth` deep in the wall along its normal, corners included. F is C¹ across the edges and, on knot vectors extended by one element at
/// each attached side with double knots at 0 and 1, lies in the spline space; its interpolant
/// at the Greville points is F itself, so the extended surface equals the leaflet on [0, 1]².
///
/// # Errors
/// [`GeometryError::Parameter`] (`design.leaflet_extension`) for a depth that is not
/// positive; interpolation errors.
pub fn extended_leaflet(
    s: &NurbsSurface<3>,
    lumen: &NurbsSurface<3>,
    depth: f64,
) -> Result<NurbsSurface<3>, GeometryError> {
    use std::f64::consts::PI;
    if s.knot_vectors().0.degree() < 2 || s.knot_vectors().1.degree() < 2 {
        return Err(GeometryError::param(
            "design.leaflet_extension",
            "a C¹ extension needs a leaflet of degree ≥ 2 both ways".into(),
        ));
    }
    if !(depth.is_finite() && depth > 0.0) {
        return Err(GeometryError::param(
            "design.leaflet_extension",
            format!("must be a positive length (cm), got {depth}"),
        ));
    }
    let (ku, kv) = s.knot_vectors();
    let (p, q) = (ku.degree(), kv.degree());
    let es = std::cell::RefCell::new(s.workspace(2));
    let deriv = |u: f64, v: f64| s.derivatives_with(u, v, &mut es.borrow_mut());
    let speed = |uv: &dyn Fn(f64) -> (f64, f64), dir: usize| -> f64 {
        (0..=32)
            .map(|k| {
                let (u, v) = uv(k as f64 / 32.0);
                let d = deriv(u, v).d1[dir];
                dot(&d, &d).sqrt()
            })
            .sum::<f64>()
            / 33.0
    };
    let dl = depth / speed(&|t| (0.0, t), 0);
    let dr = depth / speed(&|t| (1.0, t), 0);
    let db = depth / speed(&|t| (t, 0.0), 1);
    // The lumen's outward normal at a point of it (closest-point projection).
    let el = std::cell::RefCell::new(lumen.workspace(2));
    let mut le = lumen.workspace(0);
    let (z0, z1) = (
        lumen.point_with(0.0, 0.0, &mut le)[2],
        lumen.point_with(0.0, 1.0, &mut le)[2],
    );
    let normal = |x: &V3| -> V3 {
        let guess = [
            (x[1].atan2(x[0]) / (2.0 * PI)).rem_euclid(1.0),
            ((x[2] - z0) / (z1 - z0)).clamp(0.0, 1.0),
        ];
        let mut e = el.borrow_mut();
        let (uv, _) = crate::fit::closest_point(lumen, x, guess, &mut e);
        crate::wall::point_and_normal(lumen, uv[0], uv[1], &mut e).1
    };
    // A bending coefficient along an edge, interpolated in the edge's spline space (a surface
    // of one linear element across, evaluated on its first edge).
    let line = KnotVector::uniform(1, 1);
    let bend = |k: &KnotVector, f: &dyn Fn(f64) -> V3| {
        NurbsSurface::interpolate(k.clone(), line.clone(), |t, _| f(t))
    };
    let a_left = bend(kv, &|t| {
        let d = deriv(0.0, t);
        let n = normal(&d.x);
        std::array::from_fn(|c| (depth * n[c] + dl * d.d1[0][c]) / (dl * dl))
    })?;
    let a_right = bend(kv, &|t| {
        let d = deriv(1.0, t);
        let n = normal(&d.x);
        std::array::from_fn(|c| (depth * n[c] - dr * d.d1[0][c]) / (dr * dr))
    })?;
    let b_bottom = bend(ku, &|t| {
        let d = deriv(t, 0.0);
        let n = normal(&d.x);
        std::array::from_fn(|c| (depth * n[c] + db * d.d1[1][c]) / (db * db))
    })?;
    let extend = |k: &KnotVector, deg: usize, lo: f64, hi: Option<f64>| {
        let inner = &k.knots()[deg + 1..k.knots().len() - deg - 1];
        let mut out = Vec::new();
        out.extend(std::iter::repeat_n(-lo, deg + 1));
        out.extend(std::iter::repeat_n(0.0, deg - 1));
        out.extend_from_slice(inner);
        if let Some(d) = hi {
            out.extend(std::iter::repeat_n(1.0, deg - 1));
            out.extend(std::iter::repeat_n(1.0 + d, deg + 1));
        } else {
            out.extend(std::iter::repeat_n(1.0, deg + 1));
        }
        KnotVector::new(deg, out)
    };
    let kue = extend(ku, p, dl, Some(dr))?;
    let kve = extend(kv, q, db, None)?;
    let (ea, eb) = (
        std::cell::RefCell::new(a_left.workspace(2)),
        std::cell::RefCell::new(b_bottom.workspace(2)),
    );
    let raw = |u: f64, v: f64| -> V3 {
        let (ub, vb) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
        let (du, dv) = (u - ub, v - vb);
        let d = deriv(ub, vb);
        let mut f: V3 = std::array::from_fn(|c| {
            d.x[c] + du * d.d1[0][c] + dv * d.d1[1][c] + du * dv * d.d2[1][c]
        });
        if du != 0.0 {
            let a = if du < 0.0 { &a_left } else { &a_right };
            let g = a.derivatives_with(vb, 0.0, &mut ea.borrow_mut());
            for (c, fc) in f.iter_mut().enumerate() {
                *fc += du * du * (g.x[c] + dv * g.d1[0][c]);
            }
        }
        if dv != 0.0 {
            let g = b_bottom.derivatives_with(ub, 0.0, &mut eb.borrow_mut());
            for (c, fc) in f.iter_mut().enumerate() {
                *fc += dv * dv * (g.x[c] + du * g.d1[0][c]);
            }
        }
        f
    };
    // In a corner both bendings add: the biquadratic (Δs/δ)²(Δt/δ_b)² term, flat to first
    // order along both edges, takes the surplus off so that the far corner too lands at S + d N.
    let surplus = |u: f64, du: f64| -> V3 {
        let x = deriv(u, 0.0).x;
        let n = normal(&x);
        let f = raw(u + du, -db);
        std::array::from_fn(|c| f[c] - (x[c] + depth * n[c]))
    };
    let (sl, sr) = (surplus(0.0, -dl), surplus(1.0, dr));
    let ext = NurbsSurface::interpolate(kue, kve, |u, v| {
        let mut f = raw(u, v);
        if v < 0.0 && !(0.0..=1.0).contains(&u) {
            let (s, w) = if u < 0.0 {
                (&sl, u / dl)
            } else {
                (&sr, (u - 1.0) / dr)
            };
            let k = (w * w) * (v / db).powi(2);
            for (c, fc) in f.iter_mut().enumerate() {
                *fc -= k * s[c];
            }
        }
        f
    })?;
    Ok(ext)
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

    /// The extension equals the leaflet on [0, 1]², leaves the attachment C¹ (one-sided
    /// difference quotients match ∂S/∂s), and reaches into the wall: its outer rims lie
    /// `depth` beyond the lumen (radially, to 10 %: the normal is not quite radial).
    #[test]
    fn the_extension_continues_the_leaflet_into_the_wall() {
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(36, 30).unwrap();
        let keys = root.key_points(&lumen);
        let (_, s) = leaflet_surface(&lumen, &keys, 0, &Design::PAPER, 21, 29).unwrap();
        let depth = 0.125;
        let x = extended_leaflet(&s, &lumen, depth).unwrap();
        let (mut es, mut ex) = (s.workspace(2), x.workspace(2));
        let mut same = 0.0f64;
        for i in 0..=20 {
            for j in 0..=20 {
                let (u, v) = (i as f64 / 20.0, j as f64 / 20.0);
                let (a, b) = (s.point_with(u, v, &mut es), x.point_with(u, v, &mut ex));
                same = same.max(norm(&sub(&a, &b)));
            }
        }
        assert!(
            same < 1e-10,
            "extension differs from the leaflet by {same:e}"
        );
        let h = 1e-6;
        for j in 1..10 {
            let v = j as f64 / 10.0;
            let d = s.derivatives_with(0.0, v, &mut es).d1[0];
            let fd = sub(
                &x.point_with(0.0, v, &mut ex),
                &x.point_with(-h, v, &mut ex),
            )
            .map(|c| c / h);
            assert!(
                norm(&sub(&fd, &d)) < 1e-4 * norm(&d),
                "C¹ at s = 0, t = {v}"
            );
        }
        // The far rims, corners included: s at the first knot, s at the last, t at the first.
        let (ku, kv) = x.knot_vectors();
        let ((u0, u1), (v0, _)) = (ku.domain(), kv.domain());
        let mut rims = Vec::new();
        for k in 0..=40 {
            let t = k as f64 / 40.0;
            rims.push(x.point_with(u0, v0 + (1.0 - v0) * t, &mut ex));
            rims.push(x.point_with(u1, v0 + (1.0 - v0) * t, &mut ex));
            rims.push(x.point_with(u0 + (u1 - u0) * t, v0, &mut ex));
        }
        let depths: Vec<f64> = rims
            .iter()
            .map(|p| p[0].hypot(p[1]) - root.radius(p[1].atan2(p[0]), p[2]))
            .collect();
        let (lo, hi) = depths
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), d| {
                (a.min(*d), b.max(*d))
            });
        // Half way out the extension bends in: it does not cut back into the lumen.
        let half = (0..=40)
            .flat_map(|k| {
                let t = k as f64 / 40.0;
                [(0.5 * u0, t), (0.5 * (1.0 + u1), t), (t, 0.5 * v0)]
            })
            .map(|(u, v)| {
                let p = x.point_with(u, v, &mut ex);
                p[0].hypot(p[1]) - root.radius(p[1].atan2(p[0]), p[2])
            })
            .fold(f64::INFINITY, f64::min);
        eprintln!("half way: depth ≥ {half:.4} cm");
        assert!(
            half > 0.0,
            "half way out the extension is {half} cm inside the lumen"
        );
        eprintln!("extension rims: radial depth into the wall {lo:.4} … {hi:.4} cm");
        assert!(
            (lo - depth).abs() < 0.1 * depth && (hi - depth).abs() < 0.1 * depth,
            "rims {lo} … {hi} cm beyond the lumen"
        );
        assert!(extended_leaflet(&s, &lumen, 0.0).is_err());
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

    /// The leaflet surface at x*: its free edge ends at p₁ and p₂ exactly, its attachment and
    /// commissure edges lie on the root (within the interpolation error), its free edge and
    /// belly follow their curves, and no point leaves the lumen.
    #[test]
    fn leaflet_surface_interpolates_its_curves_inside_the_lumen() {
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(36, 30).unwrap();
        let keys = root.key_points(&lumen);
        for k in 0..3 {
            let (c, s) = leaflet_surface(&lumen, &keys, k, &Design::PAPER, 21, 29).unwrap();
            let mut e = s.workspace(0);
            let d = |a: &V3, b: &V3| dot(&sub(a, b), &sub(a, b)).sqrt();
            assert!(d(&s.point_with(0.0, 1.0, &mut e), &c.p[0]) < 1e-12);
            assert!(d(&s.point_with(1.0, 1.0, &mut e), &c.p[1]) < 1e-12);
            let (mut on_edge, mut on_curves, mut outside) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..=100 {
                let t = i as f64 / 100.0;
                for x in [
                    s.point_with(t, 0.0, &mut e),
                    s.point_with(0.0, t, &mut e),
                    s.point_with(1.0, t, &mut e),
                ] {
                    let th = x[1].atan2(x[0]);
                    on_edge = on_edge.max((x[0].hypot(x[1]) - root.radius(th, x[2])).abs());
                }
                on_curves = on_curves.max(d(&s.point_with(t, 1.0, &mut e), &c.free_edge.point(t)));
                on_curves =
                    on_curves.max(d(&s.point_with(0.5, t, &mut e), &c.belly.point(1.0 - t)));
                for j in 0..=20 {
                    let x = s.point_with(t, j as f64 / 20.0, &mut e);
                    let th = x[1].atan2(x[0]);
                    outside = outside.max(x[0].hypot(x[1]) - root.radius(th, x[2]));
                }
            }
            eprintln!(
                "leaflet {k}: attachment {on_edge:.2e} cm off the root, {on_curves:.2e} off its curves, {outside:.2e} outside"
            );
            assert!(
                on_edge < 5e-3,
                "leaflet {k}: attachment {on_edge} cm off the root"
            );
            assert!(
                on_curves < 1e-3,
                "leaflet {k}: {on_curves} cm off its curves"
            );
            let (area, (kmin, kmax)) = crate::metrics::area_and_curvature(&s, 4);
            let h = keys.commissure_tops[k % 3].x[2] - keys.sinus_bottoms[k % 3].x[2];
            eprintln!(
                "leaflet {k} at x*: area {area:.4} cm², height {h:.4} cm, free edge {:.4} cm, belly sagitta {:.4} cm, Gaussian curvature [{kmin:.3}, {kmax:.3}] 1/cm²",
                c.free_edge_length(),
                c.belly_depth()
            );
            assert!(
                outside < 5e-3,
                "leaflet {k}: {outside} cm outside the lumen"
            );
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
