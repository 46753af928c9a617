//! Surface metrics of a design: area and the range of Gaussian curvature (how far a leaflet is
//! from a developable sheet cut from flat pericardium), by Gauss quadrature over the knot spans
//! with K = (LN − M²)/(EG − F²) from the first and second fundamental forms.

use iga::quadrature::GaussLegendre;

use crate::leaflets::LeafletCurves;
use iga::surface::NurbsSurface;

/// Area (cm²) and (min, max) Gaussian curvature (1/cm²) of `s`, with `n` Gauss points per span
/// direction (curvature sampled at those points).
pub fn area_and_curvature(s: &NurbsSurface<3>, n: usize) -> (f64, (f64, f64)) {
    let (ku, kv) = s.knot_vectors();
    let g = GaussLegendre::new(n.max(1));
    let mut e = s.workspace(2);
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (mut area, mut kmin, mut kmax) = (0.0, f64::INFINITY, f64::NEG_INFINITY);
    let spans_v: Vec<_> = kv.elements().collect();
    for (_, u0, u1) in ku.elements() {
        for &(_, v0, v1) in &spans_v {
            for (&xu, &wu) in g.nodes.iter().zip(&g.weights) {
                for (&xv, &wv) in g.nodes.iter().zip(&g.weights) {
                    let u = u0 + 0.5 * (xu + 1.0) * (u1 - u0);
                    let v = v0 + 0.5 * (xv + 1.0) * (v1 - v0);
                    let d = s.derivatives_with(u, v, &mut e);
                    let (su, sv) = (d.d1[0], d.d1[1]);
                    let nn = [
                        su[1] * sv[2] - su[2] * sv[1],
                        su[2] * sv[0] - su[0] * sv[2],
                        su[0] * sv[1] - su[1] * sv[0],
                    ];
                    let j = dot(&nn, &nn).sqrt();
                    let nrm = nn.map(|x| x / j);
                    let (ee, ff, gg) = (dot(&su, &su), dot(&su, &sv), dot(&sv, &sv));
                    let (l, m, nn2) = (
                        dot(&d.d2[0], &nrm),
                        dot(&d.d2[1], &nrm),
                        dot(&d.d2[2], &nrm),
                    );
                    let k = (l * nn2 - m * m) / (ee * gg - ff * ff);
                    kmin = kmin.min(k);
                    kmax = kmax.max(k);
                    area += j * wu * wv * 0.25 * (u1 - u0) * (v1 - v0);
                }
            }
        }
    }
    (area, (kmin, kmax))
}

/// The design metrics of one leaflet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeafletMetrics {
    /// Free-edge length (cm).
    pub free_edge_length: f64,
    /// Height along the valve axis −n_p: the extent of the leaflet from its lowest to its
    /// highest point (cm).
    pub height: f64,
    /// Surface area (cm²).
    pub area: f64,
    /// Belly depth (cm), as [`LeafletCurves::belly_depth`].
    pub belly_depth: f64,
    /// (min, max) Gaussian curvature (1/cm²).
    pub gaussian_curvature: (f64, f64),
}

/// The metrics of the leaflet `s` built on `curves`; the height from a 64 × 64 parameter grid
/// (which contains the corners, the free edge's ends and the belly's ends), area and curvature
/// with 4 Gauss points per span.
pub fn leaflet_metrics(curves: &LeafletCurves, s: &NurbsSurface<3>) -> LeafletMetrics {
    let axis = curves.frame[2].map(|c| -c);
    let (ku, kv) = s.knot_vectors();
    let ((u0, u1), (v0, v1)) = (ku.domain(), kv.domain());
    let mut e = s.workspace(0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..=64 {
        for j in 0..=64 {
            let x = s.point_with(
                u0 + (u1 - u0) * i as f64 / 64.0,
                v0 + (v1 - v0) * j as f64 / 64.0,
                &mut e,
            );
            let h = x[0] * axis[0] + x[1] * axis[1] + x[2] * axis[2];
            lo = lo.min(h);
            hi = hi.max(h);
        }
    }
    let (area, gaussian_curvature) = area_and_curvature(s, 4);
    LeafletMetrics {
        free_edge_length: curves.free_edge_length(),
        height: hi - lo,
        area,
        belly_depth: curves.belly_depth(),
        gaussian_curvature,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At x* the leaflet reaches from its sinus bottom p₄ (lowest) to its commissure tops p₁,
    /// p₂ (highest): the height is their distance along the axis; the other metrics are the
    /// curves' and the surface's own.
    #[test]
    fn leaflet_height_spans_sinus_bottom_to_commissure_top() {
        use crate::leaflets::{Design, leaflet_surface};
        use crate::root::{Root, RootParams};
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(36, 30).unwrap();
        let keys = root.key_points(&lumen);
        for k in 0..3 {
            let (c, s) = leaflet_surface(&lumen, &keys, k, &Design::PAPER, 12, 12).unwrap();
            let m = leaflet_metrics(&c, &s);
            eprintln!("leaflet {k}: {m:?}");
            let a = c.frame[2].map(|x| -x);
            let along = |x: &[f64; 3]| x[0] * a[0] + x[1] * a[1] + x[2] * a[2];
            let want = along(&c.p[0]).max(along(&c.p[1])) - along(&c.p[3]);
            assert!((m.height - want).abs() < 1e-9, "{} vs {want}", m.height);
            assert_eq!(m.free_edge_length, c.free_edge_length());
            assert_eq!(m.belly_depth, c.belly_depth());
            assert!((m.area - area_and_curvature(&s, 6).0).abs() < 1e-6 * m.area);
        }
    }

    /// The exact NURBS sphere: area 4πR² and K = 1/R² everywhere.
    #[test]
    fn sphere_has_its_area_and_curvature() {
        let r = 1.7;
        let s = iga::surface::sphere(r).subdivide(0, 4).subdivide(1, 4);
        let (a, (kmin, kmax)) = area_and_curvature(&s, 6);
        let want = 4.0 * std::f64::consts::PI * r * r;
        assert!(((a - want) / want).abs() < 1e-8, "area {a} vs {want}");
        assert!(
            (kmin * r * r - 1.0).abs() < 1e-9 && (kmax * r * r - 1.0).abs() < 1e-9,
            "{kmin} {kmax}"
        );
    }
}
