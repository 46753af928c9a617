//! The artery wall's outer surface: the lumen surface offset along its outward normal by the
//! wall thickness (paper §2.1.2; default 0.25 cm).
//!
//! The exact offset S + t n of a NURBS surface is not a NURBS. It is interpolated at the
//! Greville abscissae of the lumen's own knot vectors, so that the wall's inner and outer
//! surfaces share their parametrization (the wall volume is then ruled between them). The
//! interpolation error falls as h³ on smooth surfaces; the default root is only C¹ (its
//! curvature jumps at the sinus edges), and there the offset converges at order 1 in the
//! largest error and 1.5 in the mean: 0.047 / 0.025 / 0.0073 cm and 7.3e-3 / 2.4e-3 / 7.7e-4
//! cm on 18 × 15, 36 × 30 and 72 × 60 elements for t = 0.25 cm.

use iga::surface::NurbsSurface;

use crate::GeometryError;

/// The unit normal ∂S/∂u × ∂S/∂v / |…| of `s` at (u, v) and the point.
pub(crate) fn point_and_normal(
    s: &NurbsSurface<3>,
    u: f64,
    v: f64,
    e: &mut iga::surface::SurfaceEval,
) -> ([f64; 3], [f64; 3]) {
    let d = s.derivatives_with(u, v, e);
    let (a, b) = (d.d1[0], d.d1[1]);
    let n = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    (d.x, n.map(|c| c / l))
}

/// The surface at distance `thickness` from the lumen surface `lumen` (u around, v along, so
/// that ∂S/∂u × ∂S/∂v points out of the lumen), on the lumen's knot vectors.
///
/// # Errors
/// [`GeometryError::Parameter`] (`wall.thickness`) for a thickness that is not positive and
/// finite, or so large that the offset folds (its normal turns against the lumen's somewhere:
/// a thickness beyond a concave radius of curvature).
pub fn offset_surface(
    lumen: &NurbsSurface<3>,
    thickness: f64,
) -> Result<NurbsSurface<3>, GeometryError> {
    if !(thickness.is_finite() && thickness > 0.0) {
        return Err(GeometryError::param(
            "wall.thickness",
            format!("must be a positive length (cm), got {thickness}"),
        ));
    }
    let (ku, kv) = lumen.knot_vectors();
    let e = std::cell::RefCell::new(lumen.workspace(2));
    let wall = NurbsSurface::interpolate(ku.clone(), kv.clone(), |u, v| {
        let (x, n) = point_and_normal(lumen, u, v, &mut e.borrow_mut());
        [
            x[0] + thickness * n[0],
            x[1] + thickness * n[1],
            x[2] + thickness * n[2],
        ]
    })?;
    // The offset must not fold: its normal keeps the lumen's orientation everywhere sampled.
    let (mut ew, mut el) = (wall.workspace(2), lumen.workspace(2));
    let ((u0, u1), (v0, v1)) = (ku.domain(), kv.domain());
    let m = 4 * ku.elements().count().max(kv.elements().count());
    for i in 0..=m {
        for j in 0..=m {
            let u = u0 + (u1 - u0) * (i as f64 + 0.5) / (m as f64 + 1.0);
            let v = v0 + (v1 - v0) * (j as f64 + 0.5) / (m as f64 + 1.0);
            let (_, nw) = point_and_normal(&wall, u, v, &mut ew);
            let (_, nl) = point_and_normal(lumen, u, v, &mut el);
            let c = nw[0] * nl[0] + nw[1] * nl[1] + nw[2] * nl[2];
            if c.is_nan() || c <= 0.0 {
                return Err(GeometryError::param(
                    "wall.thickness",
                    format!(
                        "{thickness} cm folds the wall's outer surface at (u, v) = ({u:.3}, {v:.3}): thinner than the lumen's radius of curvature is needed"
                    ),
                ));
            }
        }
    }
    Ok(wall)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::root::{Root, RootParams};

    /// The largest and the root-mean-square |W(u, v) − S(u, v) − t n(u, v)| on a 121 × 121
    /// grid.
    fn offset_error(lumen: &NurbsSurface<3>, wall: &NurbsSurface<3>, t: f64) -> (f64, f64) {
        let (mut el, mut ew) = (lumen.workspace(2), wall.workspace(0));
        let (mut worst, mut sum) = (0.0f64, 0.0);
        for i in 0..=120 {
            for j in 0..=120 {
                let (u, v) = (i as f64 / 120.0, j as f64 / 120.0);
                let (x, n) = point_and_normal(lumen, u, v, &mut el);
                let w = wall.point_with(u, v, &mut ew);
                let d: f64 = (0..3).map(|c| (w[c] - x[c] - t * n[c]).powi(2)).sum();
                worst = worst.max(d.sqrt());
                sum += d;
            }
        }
        (worst, (sum / 121.0f64.powi(2)).sqrt())
    }

    /// The default root's wall at 0.25 cm: outward, within the interpolation error of the
    /// exact offset, converging at third order; bad thicknesses refused with the field named.
    #[test]
    fn wall_offset_converges_to_the_exact_offset() {
        let root = Root::new(RootParams::default()).unwrap();
        let t = 0.25;
        let mut errors = Vec::new();
        for (around, along) in [(18, 15), (36, 30), (72, 60)] {
            let lumen = root.lumen_surface(around, along).unwrap();
            let wall = offset_surface(&lumen, t).unwrap();
            errors.push(offset_error(&lumen, &wall, t));
            // Outward: the wall's mid-height point lies t further from the axis.
            let x = lumen.point_with(0.1, 0.5, &mut lumen.workspace(0));
            let w = wall.point_with(0.1, 0.5, &mut wall.workspace(0));
            assert!(w[0].hypot(w[1]) > x[0].hypot(x[1]) + 0.5 * t, "{x:?} {w:?}");
        }
        eprintln!("offset errors (max, rms) {errors:?}");
        // The default root is C¹ with curvature jumps (its sin² profiles), so the exact offset's
        // slope jumps along lines: interpolation then converges at order 1 in the largest
        // error and 1.5 in the mean square, the orders asserted (less a margin).
        for w in errors.windows(2) {
            let (max_rate, rms_rate) = ((w[0].0 / w[1].0).log2(), (w[0].1 / w[1].1).log2());
            assert!(
                max_rate > 0.8 && rms_rate > 1.3,
                "orders {max_rate}, {rms_rate}: {errors:?}"
            );
        }
        let lumen = root.lumen_surface(18, 15).unwrap();
        for bad in [0.0, -0.1, f64::NAN, 5.0] {
            match offset_surface(&lumen, bad) {
                Err(GeometryError::Parameter { field, .. }) => assert_eq!(field, "wall.thickness"),
                other => panic!("{bad}: {other:?}"),
            }
        }
    }
}
