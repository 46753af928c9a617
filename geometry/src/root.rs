//! The idealized default aortic root.
//!
//! The lumen is a surface of radius r(θ, z) about the z axis (the annulus at z = 0, blood
//! flowing towards +z), built from a base radius and three sinus bulges:
//! ```text
//! r(θ, z) = s · [ r_b(z) + Σ_k b_k(z) w_k(θ) ],
//! r_b(z) = R_a                                         z ≤ 0        (left-ventricular outflow tract)
//!        = R_a + (R_j − R_a) σ(z/H)                    0 ≤ z ≤ H    (σ the smoothstep 3ζ² − 2ζ³)
//!        = R_j                                         z ≥ H        (ascending aorta)
//! b_k(z) = (R_k − r_b(z_k)) sin²(π z/H),               w_k(θ) = sin²(3(θ − θ_c)/2) on sinus k
//! ```
//! with R_a = D/2 the annulus radius, R_j the sinotubular-junction radius, H the sinus height,
//! R_k the largest radius of sinus k (at mid-height z_k = H/2), θ_c the first commissure and s
//! the radial scale to the peak-systolic reference configuration (§2.1.1: 1.1). The sinus
//! bulges vanish with their first derivatives at the commissures, the annulus and the
//! junction, so the surface is C¹ everywhere. Defaults (for a 26 mm annulus), from the aortic-root morphometry of Swanson & Clark
//! (1974) and Reul et al. (1990), which put the sinus height near 0.7–0.8 D, the sinus diameter
//! near 1.4–1.5 D and the sinotubular junction near 1.1–1.2 D: H = 0.75 D, R_j = 1.1 R_a, and
//! sinus radii 1.46, 1.42, 1.38 R_a (real roots are asymmetric: the non-coronary sinus is
//! usually the largest).
//!
//! The NURBS lumen surface interpolates r(θ, z) at the Greville abscissae of a quadratic
//! spline (u = θ/2π around, v along z; a C⁰ seam at θ = 0). The nine key points are on it by
//! construction: per commissure the top (at the sinotubular junction) and the bottom of its
//! commissure line, and per sinus its bottom (the annulus at mid-sinus).

use std::f64::consts::PI;

use iga::knots::KnotVector;
use iga::surface::NurbsSurface;

use crate::GeometryError;

/// The root's parameters (cm, rad).
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct RootParams {
    /// Annulus diameter D.
    pub annulus_diameter: f64,
    /// Sinus height H / D.
    pub sinus_height_ratio: f64,
    /// Sinotubular-junction radius / annulus radius.
    pub stj_ratio: f64,
    /// Largest radius of each sinus / annulus radius.
    pub sinus_ratios: [f64; 3],
    /// Azimuth of the first commissure θ_c (the others at +120°, +240°).
    pub first_commissure: f64,
    /// Height of the commissure-line bottoms / H.
    pub commissure_bottom_ratio: f64,
    /// Length of the outflow tract below the annulus.
    pub lvot_length: f64,
    /// Length of the ascending aorta above the sinotubular junction.
    pub aorta_length: f64,
    /// Radial scale to the peak-systolic reference configuration.
    pub systolic_scale: f64,
}

impl Default for RootParams {
    fn default() -> Self {
        Self {
            annulus_diameter: 2.6,
            sinus_height_ratio: 0.75,
            stj_ratio: 1.1,
            sinus_ratios: [1.46, 1.42, 1.38],
            first_commissure: PI / 2.0,
            commissure_bottom_ratio: 0.4,
            lvot_length: 0.6,
            aorta_length: 3.0,
            systolic_scale: 1.1,
        }
    }
}

/// The analytic root.
#[derive(Clone, Debug, PartialEq)]
pub struct Root {
    params: RootParams,
}

/// One of the nine key points: where, and its (u, v) on the lumen surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyPoint {
    /// Position, cm.
    pub x: [f64; 3],
    /// Parameters on the lumen surface.
    pub uv: [f64; 2],
}

/// The nine key points.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyPoints {
    /// Commissure-line tops (at the sinotubular junction), commissure k at θ_c + 120° k.
    pub commissure_tops: [KeyPoint; 3],
    /// Commissure-line bottoms.
    pub commissure_bottoms: [KeyPoint; 3],
    /// Sinus bottoms (the annulus at mid-sinus), sinus k between commissures k and k + 1.
    pub sinus_bottoms: [KeyPoint; 3],
}

impl Root {
    /// A root with `params`.
    ///
    /// # Errors
    /// A non-positive length or ratio, sinuses not wider than the base, a junction narrower
    /// than half the annulus.
    pub fn new(params: RootParams) -> Result<Self, GeometryError> {
        let p = &params;
        for (name, v) in [
            ("annulus_diameter", p.annulus_diameter),
            ("sinus_height_ratio", p.sinus_height_ratio),
            ("lvot_length", p.lvot_length),
            ("aorta_length", p.aorta_length),
            ("systolic_scale", p.systolic_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(GeometryError::param(
                    name,
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if !(p.stj_ratio > 0.5 && p.stj_ratio.is_finite()) {
            return Err(GeometryError::param(
                "stj_ratio",
                format!("must exceed 0.5, got {}", p.stj_ratio),
            ));
        }
        if !(p.commissure_bottom_ratio > 0.0 && p.commissure_bottom_ratio < 1.0) {
            return Err(GeometryError::param(
                "commissure_bottom_ratio",
                format!("must lie in (0, 1), got {}", p.commissure_bottom_ratio),
            ));
        }
        let mid_base = 1.0 + (p.stj_ratio - 1.0) * 0.5;
        for (k, r) in p.sinus_ratios.iter().enumerate() {
            if !(r.is_finite() && *r > mid_base) {
                return Err(GeometryError::param(
                    &format!("sinus_ratios[{k}]"),
                    format!(
                        "{r}: a sinus must bulge beyond the base radius {mid_base:.3} at mid-height"
                    ),
                ));
            }
        }
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &RootParams {
        &self.params
    }

    /// Sinus height H.
    pub fn sinus_height(&self) -> f64 {
        self.params.sinus_height_ratio * self.params.annulus_diameter
    }

    /// Axial extent [z₀, z₁].
    pub fn z_range(&self) -> (f64, f64) {
        (
            -self.params.lvot_length,
            self.sinus_height() + self.params.aorta_length,
        )
    }

    /// Azimuth of commissure k.
    pub fn commissure_angle(&self, k: usize) -> f64 {
        (self.params.first_commissure + 2.0 * PI * k as f64 / 3.0).rem_euclid(2.0 * PI)
    }

    fn base(&self, z: f64) -> f64 {
        let ra = 0.5 * self.params.annulus_diameter;
        let rj = self.params.stj_ratio * ra;
        let h = self.sinus_height();
        if z <= 0.0 {
            ra
        } else if z >= h {
            rj
        } else {
            let t = z / h;
            ra + (rj - ra) * t * t * (3.0 - 2.0 * t)
        }
    }

    /// r(θ, z) of the reference (scaled) configuration.
    pub fn radius(&self, theta: f64, z: f64) -> f64 {
        let p = &self.params;
        let h = self.sinus_height();
        let ra = 0.5 * p.annulus_diameter;
        let mut r = self.base(z);
        if z > 0.0 && z < h {
            let rel = (theta - p.first_commissure).rem_euclid(2.0 * PI);
            let k = ((rel / (2.0 * PI / 3.0)).floor() as usize).min(2);
            let w = (1.5 * rel).sin().powi(2);
            let amp = p.sinus_ratios[k] * ra - self.base(0.5 * h);
            r += amp * (PI * z / h).sin().powi(2) * w;
        }
        p.systolic_scale * r
    }

    /// The point at (θ, z).
    pub fn point(&self, theta: f64, z: f64) -> [f64; 3] {
        let r = self.radius(theta, z);
        [r * theta.cos(), r * theta.sin(), z]
    }

    /// The quadratic NURBS lumen surface with `around` × `along` elements (u = θ/2π, v along z),
    /// interpolating r(θ, z) at its Greville abscissae.
    ///
    /// # Errors
    /// Fewer than 6 elements around or 3 along.
    pub fn lumen_surface(
        &self,
        around: usize,
        along: usize,
    ) -> Result<NurbsSurface<3>, GeometryError> {
        if around < 6 || along < 3 {
            return Err(GeometryError::param(
                "lumen elements",
                format!("need ≥ 6 around and ≥ 3 along, got {around} × {along}"),
            ));
        }
        let (z0, z1) = self.z_range();
        let s = NurbsSurface::interpolate(
            KnotVector::uniform(2, around),
            KnotVector::uniform(2, along),
            |u, v| self.point(2.0 * PI * u, z0 + (z1 - z0) * v),
        )?;
        Ok(s)
    }

    /// The nine key points on `surface` (made by [`lumen_surface`](Self::lumen_surface), or a
    /// fitted one of the same parametrization: u = θ/2π, z linear in v), at this root's
    /// commissure azimuths and heights.
    pub fn key_points(&self, surface: &NurbsSurface<3>) -> KeyPoints {
        let mut e = surface.workspace(0);
        // The surface's own axial range (z linear in v), the root's for its own surface.
        let (z0, z1) = (
            surface.point_with(0.0, 0.0, &mut e)[2],
            surface.point_with(0.0, 1.0, &mut e)[2],
        );
        let h = self.sinus_height();
        let v_of = |z: f64| (z - z0) / (z1 - z0);
        let mut at = |u: f64, v: f64| KeyPoint {
            x: surface.point_with(u, v, &mut e),
            uv: [u, v],
        };
        let uc = |k: usize| self.commissure_angle(k) / (2.0 * PI);
        let um = |k: usize| (self.commissure_angle(k) + PI / 3.0).rem_euclid(2.0 * PI) / (2.0 * PI);
        let cb = self.params.commissure_bottom_ratio * h;
        KeyPoints {
            commissure_tops: std::array::from_fn(|k| at(uc(k), v_of(h))),
            commissure_bottoms: std::array::from_fn(|k| at(uc(k), v_of(cb))),
            sinus_bottoms: std::array::from_fn(|k| at(um(k), v_of(0.0))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> impl Iterator<Item = (f64, f64)> {
        (0..2000).map(|k| {
            (
                (k as f64 * 0.618_033_988_749_895).fract(),
                (k as f64 * 0.754_877_666_246_693).fract(),
            )
        })
    }

    /// The NURBS surface follows the analytic root: its radius error falls at least 3× per
    /// halving (quadratic interpolation of a C¹ surface) and is below 2e-3 cm on 48 × 48
    /// elements.
    #[test]
    fn lumen_surface_converges_to_the_analytic_root() {
        let root = Root::new(RootParams::default()).unwrap();
        let (z0, z1) = root.z_range();
        let err = |n: usize| {
            let s = root.lumen_surface(n, n).unwrap();
            let mut e = s.workspace(0);
            samples()
                .map(|(u, v)| {
                    let x = s.point_with(u, v, &mut e);
                    let theta = x[1].atan2(x[0]);
                    (x[0].hypot(x[1]) - root.radius(theta, x[2])).abs()
                })
                .fold(0.0, f64::max)
                .max((s.point_with(0.3, 1.0, &mut e)[2] - z1).abs())
                .max((s.point_with(0.3, 0.0, &mut e)[2] - z0).abs())
        };
        let (e24, e48) = (err(24), err(48));
        assert!(e48 < 2e-3, "radius error {e48} cm on 48 × 48");
        assert!(e24 / e48 > 3.0, "rate: {e24} → {e48}");
    }

    /// Key points lie on the lumen surface (distance < 1e-9 cm, by closest-point projection
    /// from a perturbed start), at the heights and azimuths that define them.
    #[test]
    fn key_points_lie_on_the_surface() {
        let root = Root::new(RootParams::default()).unwrap();
        let s = root.lumen_surface(36, 30).unwrap();
        let kp = root.key_points(&s);
        let h = root.sinus_height();
        let all: Vec<KeyPoint> = kp
            .commissure_tops
            .iter()
            .chain(&kp.commissure_bottoms)
            .chain(&kp.sinus_bottoms)
            .copied()
            .collect();
        let mut e = s.workspace(2);
        for p in &all {
            // Newton on the squared distance from (u, v) + 1e-3.
            let (mut u, mut v) = (p.uv[0] + 1e-3, p.uv[1] - 1e-3);
            for _ in 0..30 {
                let d = s.derivatives_with(u, v, &mut e);
                let r: [f64; 3] = std::array::from_fn(|c| d.x[c] - p.x[c]);
                let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                let (su, sv) = (d.d1[0], d.d1[1]);
                let g = [dot(&r, &su), dot(&r, &sv)];
                let a11 = dot(&su, &su) + dot(&r, &d.d2[0]);
                let a12 = dot(&su, &sv) + dot(&r, &d.d2[1]);
                let a22 = dot(&sv, &sv) + dot(&r, &d.d2[2]);
                let det = a11 * a22 - a12 * a12;
                u -= (a22 * g[0] - a12 * g[1]) / det;
                v -= (a11 * g[1] - a12 * g[0]) / det;
            }
            let x = s.point_with(u, v, &mut e);
            let dist =
                ((x[0] - p.x[0]).powi(2) + (x[1] - p.x[1]).powi(2) + (x[2] - p.x[2]).powi(2))
                    .sqrt();
            assert!(
                dist < 1e-9,
                "key point {:?} is {dist} cm off the surface",
                p.x
            );
        }
        for k in 0..3 {
            assert!((kp.commissure_tops[k].x[2] - h).abs() < 1e-12);
            assert!(kp.sinus_bottoms[k].x[2].abs() < 1e-12);
            let th = kp.commissure_tops[k].x[1]
                .atan2(kp.commissure_tops[k].x[0])
                .rem_euclid(2.0 * PI);
            assert!(
                (th - root.commissure_angle(k)).abs() < 1e-4, // the surface interpolates the root: the azimuth is exact to its accuracy
                "commissure {k} at {th}"
            );
        }
        // The sinuses differ: their mid-height radii follow the ratios.
        let r: Vec<f64> = (0..3)
            .map(|k| root.radius(root.commissure_angle(k) + PI / 3.0, 0.5 * h))
            .collect();
        assert!(r[0] > r[1] && r[1] > r[2], "{r:?}");
        assert!((r[0] - 1.1 * 1.46 * 1.3).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn bad_parameters_are_refused_with_the_field_named() {
        let bad = RootParams {
            sinus_ratios: [1.46, 1.0, 1.38],
            ..RootParams::default()
        };
        let e = Root::new(bad).unwrap_err().to_string();
        assert!(e.contains("sinus_ratios[1]"), "{e}");
        let bad = RootParams {
            annulus_diameter: -2.6,
            ..RootParams::default()
        };
        assert!(
            Root::new(bad)
                .unwrap_err()
                .to_string()
                .contains("annulus_diameter")
        );
    }
}
