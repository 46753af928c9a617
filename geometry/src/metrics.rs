//! Surface metrics of a design: area and the range of Gaussian curvature (how far a leaflet is
//! from a developable sheet cut from flat pericardium), by Gauss quadrature over the knot spans
//! with K = (LN − M²)/(EG − F²) from the first and second fundamental forms.

use iga::quadrature::GaussLegendre;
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

#[cfg(test)]
mod tests {
    use super::*;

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
