//! An analytic tricuspid leaflet set clamped to a rigid cylinder: the shell's valve test
//! until the geometry pipeline supplies patient-specific leaflets.
//!
//! Leaflet k (k = 0, 1, 2) spans the azimuth θ_k ± 60° of a cylinder of radius R. With
//! s ∈ [−1, 1] across and t ∈ [0, 1] from the attachment to the free edge:
//! ```text
//! attachment  A(s) = (R cos θ, R sin θ, (H − δ) s²),   θ = θ_k + 60° s  (a U from commissure to commissure)
//! free edge   F(s): the quadratic Bézier from commissure C₋ through g (cos θ_k, sin θ_k, H) at s = 0 to C₊
//! surface     S(s, t) = (1 − t) A(s) + t F(s) − 4 D t (1 − t)(1 − s²) e_z   (a belly of depth D)
//! ```
//! so the free edges stop a gap g short of the axis. The cubic B-spline leaflet takes the
//! samples of S at the Greville abscissae of its basis as control points (the spline is the
//! geometry). The edges s = ±1 are segments of length δ along the cylinder at the
//! commissures (a lens-shaped leaflet whose corners collapse would put quadrature points where
//! the metric degenerates and the Kirchhoff–Love strain through the thickness is meaningless).
//! The attachment (v0) and the commissure edges (u0, u1) are clamped; the aortic pressure acts
//! on the side that faces +z.
//!
//! [`design_leaflets`] gives the leaflets of a valve design instead (the geometry pipeline,
//! paper §2.1.3: the Gordon surfaces through the attachment, commissure lines, belly curve and
//! free edge, on the default root), with the same parametrization and edge names, so the same
//! [`clamped_leaflets`] constraints hold them to the (rigid) root.

use std::collections::BTreeMap;
use std::f64::consts::PI;

use iga::knots::KnotVector;
use iga::multipatch::Face;
use iga::surface::NurbsSurface;

use crate::ShellError;
use crate::contact::ContactParams;
use crate::kinematics::Section;
use crate::kinematics::V3;
use crate::material::Material;
use crate::shell::{Constraint, Patch, Shell};

/// Dimensions of the analytic valve (cm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveGeometry {
    /// Cylinder radius R (annulus radius).
    pub radius: f64,
    /// Commissure height H above the bottom of the attachment.
    pub height: f64,
    /// Distance g of each free edge's midpoint from the axis.
    pub gap: f64,
    /// Belly depth D.
    pub belly: f64,
    /// Length δ of the commissure edges.
    pub commissure: f64,
}

impl Default for ValveGeometry {
    /// A 26 mm annulus: R = 1.3, H = 1.2, g = 0.1, D = 0.3, δ = 0.15.
    fn default() -> Self {
        Self {
            radius: 1.3,
            height: 1.2,
            gap: 0.1,
            belly: 0.3,
            commissure: 0.15,
        }
    }
}

impl ValveGeometry {
    /// The point S(s, t) of leaflet k.
    pub fn point(&self, k: usize, s: f64, t: f64) -> V3 {
        let (r, h) = (self.radius, self.height);
        let tk = 2.0 * PI * k as f64 / 3.0;
        let th = tk + PI / 3.0 * s;
        let a = [r * th.cos(), r * th.sin(), (h - self.commissure) * s * s];
        let cm = [r * (tk - PI / 3.0).cos(), r * (tk - PI / 3.0).sin(), h];
        let cp = [r * (tk + PI / 3.0).cos(), r * (tk + PI / 3.0).sin(), h];
        let mid = [self.gap * tk.cos(), self.gap * tk.sin(), h];
        // Bézier control point through `mid` at the parameter midpoint.
        let p: V3 = std::array::from_fn(|c| 2.0 * mid[c] - 0.5 * (cm[c] + cp[c]));
        let b = 0.5 * (s + 1.0);
        let f: V3 = std::array::from_fn(|c| {
            (1.0 - b) * (1.0 - b) * cm[c] + 2.0 * b * (1.0 - b) * p[c] + b * b * cp[c]
        });
        let mut x: V3 = std::array::from_fn(|c| (1.0 - t) * a[c] + t * f[c]);
        x[2] -= 4.0 * self.belly * t * (1.0 - t) * (1.0 - s * s);
        x
    }

    /// The three cubic leaflets with `nu` × `nv` elements (across × attachment-to-free-edge).
    pub fn leaflets(&self, nu: usize, nv: usize) -> Vec<Patch> {
        let (ku, kv) = (KnotVector::uniform(3, nu), KnotVector::uniform(3, nv));
        let (gu, gv) = (ku.greville(), kv.greville());
        (0..3)
            .map(|k| {
                let mut pts = Vec::new();
                for &v in &gv {
                    for &u in &gu {
                        pts.push(self.point(k, 2.0 * u - 1.0, v));
                    }
                }
                let n = pts.len();
                let surface =
                    NurbsSurface::new(ku.clone(), kv.clone(), pts, vec![1.0; n]).expect("valid");
                leaflet_patch(format!("leaflet-{}", k + 1), surface)
            })
            .collect()
    }

    /// Clamped attachment and commissure edges of every leaflet ([`clamped_leaflets`]).
    pub fn constraints(&self) -> Vec<Constraint> {
        clamped_leaflets()
    }
}

/// Clamped attachment and commissure edges of the three leaflets `leaflet-1..3`.
pub fn clamped_leaflets() -> Vec<Constraint> {
    (1..=3)
        .flat_map(|k| {
            ["attached", "commissures"].map(|e| Constraint::Clamped {
                patch: format!("leaflet-{k}"),
                edge: e.into(),
            })
        })
        .collect()
}

/// The three leaflets `leaflets` (`leaflet-1..3`) as one shell with the paper's material (Fung
/// c₀ 2e6, c₁ 2e5, c₂ 100 dyn/cm², thickness 0.0386 cm, ρ 1), [`clamped_leaflets`], mass-
/// proportional `damping` and `contact`.
///
/// # Errors
/// Bad patches or constraints.
pub fn valve_shell(
    leaflets: Vec<Patch>,
    damping: f64,
    contact: ContactParams,
) -> Result<Shell, ShellError> {
    let mut shell = Shell::new(
        leaflets,
        Section::new(Material::fung(2.0e6, 2.0e5, 100.0)?, 0.0386, 3),
        1.0,
        damping,
        &clamped_leaflets(),
    )?;
    shell.set_contact(Some(contact))?;
    Ok(shell)
}

/// Per-patch follower pressures of magnitude `p` (dyn/cm²) acting on each leaflet's aortic
/// side, the side its reference normals face +z on average: the pressure pushes away from it.
pub fn aortic_pressure(shell: &Shell, p: f64) -> Vec<f64> {
    let zero = vec![0.0; 3 * shell.num_nodes()];
    let (normals, _) = shell.quadrature_normals(&zero);
    let mut sign = vec![0.0; shell.patches().len()];
    for (q, (patch, _, _)) in shell.quadrature_points().enumerate() {
        sign[patch] += normals[q][2];
    }
    sign.iter().map(|s: &f64| -s.signum() * p).collect()
}

/// The leaflet `name` on `surface` (s across, t from the attachment to the free edge), with
/// the edges `attached` (v0), `commissures` (u0, u1) and `free` (v1).
fn leaflet_patch(name: String, surface: NurbsSurface<3>) -> Patch {
    let mut edges = BTreeMap::new();
    edges.insert("attached".into(), vec![Face::new(1, false)]);
    edges.insert(
        "commissures".into(),
        vec![Face::new(0, false), Face::new(0, true)],
    );
    edges.insert("free".into(), vec![Face::new(1, true)]);
    Patch {
        name,
        surface,
        edges,
    }
}

/// The three cubic leaflets (`nu` × `nv` elements, across × attachment-to-free-edge) of the
/// valve design `design` (its `leaflet_elements` are replaced; no volumes are built), named
/// `leaflet-1..3` with the edges of [`ValveGeometry::leaflets`].
///
/// # Errors
/// [`ShellError::Parameter`] (`design`) with the geometry pipeline's refusal.
pub fn design_leaflets(
    design: &geometry::design::DesignCase,
    nu: usize,
    nv: usize,
) -> Result<Vec<Patch>, ShellError> {
    let case = geometry::design::DesignCase {
        leaflet_elements: [nu, nv],
        volumes: false,
        ..design.clone()
    };
    let built =
        geometry::design::build(&case).map_err(|e| ShellError::param("design", e.to_string()))?;
    Ok(built
        .leaflets
        .into_iter()
        .enumerate()
        .map(|(k, (_, s))| leaflet_patch(format!("leaflet-{}", k + 1), s))
        .collect())
}
