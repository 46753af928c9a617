//! The analysis volumes (paper §2.1.2): multipatch trivariate quadratic NURBS for the lumen
//! (the fluid's background mesh) and the artery wall, without polar degeneracy, C⁰ at the
//! fluid–solid interface and sharing its control points there.
//!
//! The construction follows the paper:
//! 1. **Circular cross sections.** An O-grid tube ([`iga::multipatch::ogrid_cylinder`]: a
//!    square core, four ring patches out to the circle, four wall patches) whose cross section
//!    at height z is the circle of the root's effective radius r_eff(z) = √(A(z)/π), A(z) the
//!    area the lumen surface encloses at z (A = ½∮(x y_u − y x_u) du). Axial knots are spaced
//!    `sinus_refinement` times closer over the sinuses than in the outflow tract and the aorta.
//! 2. **Morphing.** At a coarse resolution (`morph_around` elements per quarter turn,
//!    `morph_axial` along), the control points of the lumen's boundary are placed so that it
//!    interpolates the root surface at its Greville points (rational collocation with the
//!    O-grid's weights, [`NurbsSurface::interpolate_weighted`]), and those of the wall's outer
//!    surface so that it interpolates the offset x + t n. The interior follows by the linear
//!    elastostatic problem with Jacobian-based stiffening of [`iga::mesh_motion`]:
//!    ```text
//!    find d, d = g on the lumen and outer surfaces:
//!    ∫ s_e (λ (∇·d)(∇·w) + 2μ ε(d):ε(w)) dx = 0  ∀ w vanishing there,  s_e = (V̄/V_e)^χ
//!    ```
//!    then the inlet and outlet control points are put back on their planes.
//! 3. **Refinement.** Knot insertion, which keeps the morphed geometry exactly: every coarse
//!    span split into `around / morph_around` around and `axial / morph_axial` along, the lumen's
//!    ring split into `radial` elements graded towards the wall (the last `boundary_layer` times
//!    thinner than the first), the wall into `wall` elements.
//!
//! The defaults are the paper's resolution: lumen (12² + 4·12·12)·93 = 66,960 elements, wall
//! 4·12·2·93 = 8,928. [`VolumeStats`] reports the checks the issue asks for: the minimum scaled
//! Jacobian det J / (|∂x/∂ξ₁| |∂x/∂ξ₂| |∂x/∂ξ₃|) over the Gauss points of every element, the gap
//! between the lumen's outer and the wall's inner control points (0: they are the same
//! points), and the lumen volume against the volume the root surface encloses (by the
//! divergence theorem, V = ½∮(x n_x + y n_y) dA over the lateral surface; the end caps are
//! planar z = const, where the field (x, y, 0)/2 has no flux).

use std::collections::BTreeMap;

use iga::assembly::{ElementEval, det_inv, elements};
use iga::mesh_motion::MeshMotion;
use iga::multipatch::{Interface, Multipatch, PatchFace, local_index, ogrid_cylinder, pf};
use iga::quadrature::GaussLegendre;
use iga::surface::NurbsSurface;
use iga::volume::NurbsVolume;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::GeometryError;
use crate::wall::point_and_normal;

/// The resolution and construction of the volumes (`[design.volume]` in a case).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct VolumeParams {
    /// Elements per quarter turn (the core is `around` × `around`).
    pub around: usize,
    /// Elements across the lumen's ring, from the core to the wall.
    pub radial: usize,
    /// Elements through the wall.
    pub wall: usize,
    /// Elements along the axis.
    pub axial: usize,
    /// Elements per quarter turn of the morphed coarse mesh (divides `around`).
    pub morph_around: usize,
    /// Axial elements of the morphed coarse mesh (divides `axial`).
    pub morph_axial: usize,
    /// Half-width of the core square / the radius.
    pub core: f64,
    /// Thickness of the first ring element (at the core) / that of the last (at the wall).
    pub boundary_layer: f64,
    /// Axial element density over the sinuses / elsewhere.
    pub sinus_refinement: f64,
    /// Jacobian stiffening exponent χ of the morphing.
    pub stiffening: f64,
}

impl Default for VolumeParams {
    fn default() -> Self {
        Self {
            around: 12,
            radial: 12,
            wall: 2,
            axial: 93,
            morph_around: 6,
            morph_axial: 31,
            core: 0.4,
            boundary_layer: 3.0,
            sinus_refinement: 2.0,
            stiffening: 1.0,
        }
    }
}

/// What the construction measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VolumeStats {
    /// Lumen elements.
    pub lumen_elements: usize,
    /// Wall elements.
    pub wall_elements: usize,
    /// Control points of the lumen and wall together (shared ones once).
    pub control_points: usize,
    /// Minimum scaled Jacobian over the lumen's Gauss points (3 per direction).
    pub min_scaled_jacobian_lumen: f64,
    /// Minimum scaled Jacobian over the wall's.
    pub min_scaled_jacobian_wall: f64,
    /// Volume of the lumen mesh (cm³).
    pub lumen_volume: f64,
    /// Volume enclosed by the root surface (cm³).
    pub enclosed_volume: f64,
    /// (lumen − enclosed) / enclosed.
    pub volume_error: f64,
    /// Largest distance between a control point of the lumen's outer surface and its
    /// partner on the wall's inner surface (cm). Zero by construction (both are cut from
    /// one morphed O-grid with the same knots); measured so that a change which breaks the
    /// sharing shows.
    pub interface_gap: f64,
    /// Wall-clock seconds of the whole construction.
    pub seconds: f64,
}

/// The volumes of a root.
#[derive(Clone, Debug)]
pub struct Volumes {
    /// Lumen (patches 0–4) and wall (5–8) as one multipatch: regions `lumen`, `wall`;
    /// boundaries `inlet`, `outlet`, `lumen` (the interface), `wall_inlet`, `wall_outlet`,
    /// `outer`.
    pub mesh: Multipatch,
    /// The measurements.
    pub stats: VolumeStats,
}

fn bad(field: &str, detail: String) -> GeometryError {
    GeometryError::param(&format!("volume.{field}"), detail)
}

impl VolumeParams {
    fn check(&self) -> Result<(), GeometryError> {
        for (name, v) in [
            ("around", self.around),
            ("radial", self.radial),
            ("wall", self.wall),
            ("axial", self.axial),
            ("morph_around", self.morph_around),
            ("morph_axial", self.morph_axial),
        ] {
            if v == 0 {
                return Err(bad(name, "must be at least 1".into()));
            }
        }
        if !self.around.is_multiple_of(self.morph_around) {
            return Err(bad(
                "morph_around",
                format!(
                    "{} does not divide around = {}",
                    self.morph_around, self.around
                ),
            ));
        }
        if !self.axial.is_multiple_of(self.morph_axial) {
            return Err(bad(
                "morph_axial",
                format!(
                    "{} does not divide axial = {}",
                    self.morph_axial, self.axial
                ),
            ));
        }
        if !(self.core > 0.0 && self.core < 0.7) {
            return Err(bad(
                "core",
                format!(
                    "must lie in (0, 0.7) (a square inside the circle), got {}",
                    self.core
                ),
            ));
        }
        for (name, v) in [
            ("boundary_layer", self.boundary_layer),
            ("sinus_refinement", self.sinus_refinement),
        ] {
            if !(v.is_finite() && v >= 1.0) {
                return Err(bad(name, format!("must be a ratio ≥ 1, got {v}")));
            }
        }
        if !(self.stiffening.is_finite() && self.stiffening >= 0.0) {
            return Err(bad(
                "stiffening",
                format!("must be ≥ 0, got {}", self.stiffening),
            ));
        }
        Ok(())
    }
}

/// Area enclosed by the v-isoline of `lumen` (½∮(x y_u − y x_u) du, 4 Gauss points per span).
fn section_area(lumen: &NurbsSurface<3>, v: f64, e: &mut iga::surface::SurfaceEval) -> f64 {
    let g = GaussLegendre::new(4);
    let (mut q, mut w) = ([0.0; 4], [0.0; 4]);
    let mut a = 0.0;
    for (_, lo, hi) in lumen.knot_vectors().0.elements() {
        g.map_into(lo, hi, &mut q, &mut w);
        for (u, wt) in q.iter().zip(&w) {
            let d = lumen.derivatives_with(*u, v, e);
            a += 0.5 * wt * (d.x[0] * d.d1[0][1] - d.x[1] * d.d1[0][0]);
        }
    }
    a
}

/// Volume enclosed by the lateral surface `lumen` between its planar ends:
/// ½∮(x n_x + y n_y) dA (4 × 4 Gauss points per element).
pub fn enclosed_volume(lumen: &NurbsSurface<3>) -> f64 {
    let g = GaussLegendre::new(4);
    let (ku, kv) = lumen.knot_vectors();
    let mut e = lumen.workspace(2);
    let (mut qu, mut wu, mut qv, mut wv) = ([0.0; 4], [0.0; 4], [0.0; 4], [0.0; 4]);
    let mut vol = 0.0;
    for (_, v0, v1) in kv.elements() {
        g.map_into(v0, v1, &mut qv, &mut wv);
        for (_, u0, u1) in ku.elements() {
            g.map_into(u0, u1, &mut qu, &mut wu);
            for (v, wtv) in qv.iter().zip(&wv) {
                for (u, wtu) in qu.iter().zip(&wu) {
                    let d = lumen.derivatives_with(*u, *v, &mut e);
                    let (a, b) = (d.d1[0], d.d1[1]);
                    let nx = a[1] * b[2] - a[2] * b[1];
                    let ny = a[2] * b[0] - a[0] * b[2];
                    vol += 0.5 * wtu * wtv * (d.x[0] * nx + d.x[1] * ny);
                }
            }
        }
    }
    vol
}

/// The `n − 1` interior knots in (0, 1) of `n` elements whose sizes follow 1/`rho`
/// (equidistribution of ∫ρ, sampled on 4096 intervals).
fn equidistributed(n: usize, rho: impl Fn(f64) -> f64) -> Vec<f64> {
    let m = 4096;
    let mut cum = vec![0.0; m + 1];
    for i in 0..m {
        let t = (i as f64 + 0.5) / m as f64;
        cum[i + 1] = cum[i] + rho(t) / m as f64;
    }
    let total = cum[m];
    (1..n)
        .map(|k| {
            let target = total * k as f64 / n as f64;
            let i = cum.partition_point(|c| *c < target).clamp(1, m);
            let f = (target - cum[i - 1]) / (cum[i] - cum[i - 1]);
            (i as f64 - 1.0 + f) / m as f64
        })
        .collect()
}

/// The same multipatch topology over new patches (interfaces matched again).
fn with_patches(mp: &Multipatch, patches: Vec<NurbsVolume>) -> Result<Multipatch, GeometryError> {
    let mut out = Multipatch::new(
        patches,
        mp.interfaces().to_vec(),
        mp.boundaries().clone(),
        1e-9,
    )?;
    for (name, p) in mp.regions() {
        out = out.with_region(name, p.clone());
    }
    Ok(out)
}

/// Builds the lumen and wall volumes of the root whose lumen surface is `lumen` (u = θ/2π
/// around the z axis, v along it, planar ends, as [`crate::root::Root::lumen_surface`] makes
/// it), with the sinuses over `sinus` = (z_bottom, z_top) and a wall `thickness` thick.
///
/// # Errors
/// [`GeometryError::Parameter`] naming the `volume.*` field at fault (a resolution, a ratio),
/// `wall.thickness` (also when the morphing inverts a wall element: the offset folds), or
/// `volume.morph_around` when it inverts a lumen element (with the patch, element and place).
pub fn build(
    lumen: &NurbsSurface<3>,
    sinus: (f64, f64),
    thickness: f64,
    p: &VolumeParams,
) -> Result<Volumes, GeometryError> {
    let start = std::time::Instant::now();
    p.check()?;
    if !(sinus.0.is_finite() && sinus.1.is_finite() && sinus.1 > sinus.0) {
        return Err(GeometryError::param(
            "root.sinus_height",
            format!(
                "the sinus band must run upwards, got z = {} .. {} cm",
                sinus.0, sinus.1
            ),
        ));
    }
    if !(thickness.is_finite() && thickness > 0.0) {
        return Err(GeometryError::param(
            "wall.thickness",
            format!("must be a positive length (cm), got {thickness}"),
        ));
    }
    let mut e = lumen.workspace(2);
    let z0 = lumen.point_with(0.0, 0.0, &mut e)[2];
    let z1 = lumen.point_with(0.0, 1.0, &mut e)[2];
    let len = z1 - z0;
    // 1. The coarse O-grid tube, axially graded towards the sinuses.
    let mean_r = (section_area(lumen, 0.5, &mut e) / std::f64::consts::PI).sqrt();
    let ma = p.morph_around;
    let tube = ogrid_cylinder(1.0, len, p.core, Some(thickness / mean_r))
        .refined_with(|patch| ([2; 3], if patch == 0 { [ma, ma, 1] } else { [1, ma, 1] }))?;
    let ramp = 0.25 * (sinus.1 - sinus.0);
    let rho = |t: f64| {
        let z = z0 + len * t;
        let inside = ((z - sinus.0 + ramp) / ramp).min((sinus.1 + ramp - z) / ramp);
        1.0 + (p.sinus_refinement - 1.0) * inside.clamp(0.0, 1.0)
    };
    let knots = equidistributed(p.morph_axial, rho);
    let mut patches = Vec::with_capacity(tube.patches().len());
    for patch in tube.patches() {
        let mut v = patch.clone();
        for &t in &knots {
            v = v.insert_knot(2, t)?;
        }
        patches.push(v);
    }
    // Circular cross sections of the effective radius: layer l (z = len · Greville_l, by
    // linear precision) scaled by r_eff(z).
    let greville = patches[0].knots()[2].greville();
    let radius: Vec<f64> = greville
        .iter()
        .map(|g| (section_area(lumen, *g, &mut e) / std::f64::consts::PI).sqrt())
        .collect();
    for v in &mut patches {
        let n = v.num_basis();
        let mut pts = v.points().to_vec();
        for l in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let x = &mut pts[local_index([i, j, l], n)];
                    *x = [x[0] * radius[l], x[1] * radius[l], x[2] + z0];
                }
            }
        }
        *v = v.with_points(pts)?;
    }
    let coarse = with_patches(&tube, patches)?;
    // 2. Boundary targets: the lumen interpolates the root, the outer surface its offset.
    let (x, _) = coarse.global_points();
    let mut target: Vec<Option<[f64; 3]>> = vec![None; x.len()];
    let el = std::cell::RefCell::new(lumen.workspace(2));
    for (name, offset) in [("lumen", 0.0), ("outer", thickness)] {
        let (faces, numbering) = coarse.boundary_surfaces(name)?;
        for (face, nodes) in faces.iter().zip(&numbering) {
            let (ka, kb) = face.knot_vectors();
            let (na, nb) = (ka.num_basis(), kb.num_basis());
            let w = face.weights();
            let wa: Vec<f64> = w[..na].to_vec();
            let wb: Vec<f64> = (0..nb).map(|j| w[na * j] / w[0]).collect();
            debug_assert!(
                (0..na * nb).all(|k| (w[k] - wa[k % na] * wb[k / na]).abs() < 1e-12),
                "O-grid face weights are a tensor product"
            );
            let ef = std::cell::RefCell::new(face.workspace(0));
            let s =
                NurbsSurface::interpolate_weighted(ka.clone(), kb.clone(), &wa, &wb, |a, b| {
                    let y = face.point_with(a, b, &mut ef.borrow_mut());
                    let u = (y[1].atan2(y[0]) / (2.0 * std::f64::consts::PI)).rem_euclid(1.0);
                    let v = ((y[2] - z0) / len).clamp(0.0, 1.0);
                    let (q, n) = point_and_normal(lumen, u, v, &mut el.borrow_mut());
                    std::array::from_fn(|c| q[c] + offset * n[c])
                })?;
            for (k, &g) in nodes.iter().enumerate() {
                let t = s.points()[k];
                target[g] = Some(match target[g] {
                    // A seam node is interpolated by both faces: the edge data alone fix it,
                    // so both agree to round-off.
                    Some(o) => std::array::from_fn(|c| 0.5 * (o[c] + t[c])),
                    None => t,
                });
            }
        }
    }
    let motion = MeshMotion::new(&coarse, &["lumen", "outer"], p.stiffening)?;
    let g: Vec<[f64; 3]> = motion
        .given_nodes()
        .iter()
        .map(|&n| {
            let t = target[n].expect("every given node is on a face interpolated above");
            std::array::from_fn(|c| t[c] - x[n][c])
        })
        .collect();
    let d = motion.solve(&g)?;
    let mut moved: Vec<[f64; 3]> = x
        .iter()
        .zip(&d)
        .map(|(a, b)| std::array::from_fn(|c| a[c] + b[c]))
        .collect();
    for (names, z) in [
        (["inlet", "wall_inlet"], z0),
        (["outlet", "wall_outlet"], z1),
    ] {
        for name in names {
            for n in coarse.boundary_nodes(name)? {
                moved[n][2] = z;
            }
        }
    }
    let morphed = coarse.deformed(&moved);
    classified_quality(&morphed, thickness)?;
    // 3. Refinement by knot insertion.
    let (ka, kz) = (p.around / ma, p.axial / p.morph_axial);
    let q = p.boundary_layer.powf(-1.0 / (p.radial.max(2) - 1) as f64);
    let sizes: Vec<f64> = (0..p.radial).map(|i| q.powi(i as i32)).collect();
    let total: f64 = sizes.iter().sum();
    let radial_knots: Vec<f64> = sizes[..p.radial - 1]
        .iter()
        .scan(0.0, |acc, h| {
            *acc += h / total;
            Some(*acc)
        })
        .collect();
    let mut patches = Vec::with_capacity(9);
    for (k, patch) in morphed.patches().iter().enumerate() {
        let mut v = patch.subdivide(1, ka).subdivide(2, kz);
        v = match k {
            0 => v.subdivide(0, ka),
            1..=4 => {
                for &t in &radial_knots {
                    v = v.insert_knot(0, t)?;
                }
                v
            }
            _ => v.subdivide(0, p.wall),
        };
        patches.push(v);
    }
    let mesh = with_patches(&morphed, patches)?;
    let stats = statistics(&mesh, lumen, thickness, start)?;
    Ok(Volumes { mesh, stats })
}

/// Minimum scaled Jacobian over the Gauss points (3 per direction) of the elements of
/// `patches`, and the lumen volume of patches 0–4.
///
/// # Errors
/// The first non-positive Jacobian, with its patch, element and place.
fn quality(mp: &Multipatch, patches: &[usize]) -> Result<(f64, f64), iga::IgaError> {
    let els: Vec<_> = elements(mp)
        .into_iter()
        .filter(|e| patches.contains(&e.patch))
        .collect();
    els.par_iter()
        .map_init(
            || (usize::MAX, None::<ElementEval>),
            |(patch, ev), el| {
                if *patch != el.patch || ev.is_none() {
                    *ev = Some(ElementEval::new(mp, el.patch, [3; 3]));
                    *patch = el.patch;
                }
                let ev = ev.as_mut().expect("set above");
                ev.compute(mp, el)?;
                let mut worst = f64::INFINITY;
                for q in 0..ev.num_points() {
                    let j = ev.jacobian(q);
                    let (det, _) = det_inv(j);
                    let col =
                        |k: usize| (j[0][k].powi(2) + j[1][k].powi(2) + j[2][k].powi(2)).sqrt();
                    let scaled = det / (col(0) * col(1) * col(2));
                    if scaled.is_nan() || scaled <= 0.0 {
                        return Err(iga::IgaError::Jacobian {
                            patch: el.patch,
                            element: el.span,
                            xi: ev.xi(q),
                            det,
                        });
                    }
                    worst = worst.min(scaled);
                }
                let vol = if el.patch < 5 {
                    (0..ev.num_points()).map(|q| ev.dx(q)).sum()
                } else {
                    0.0
                };
                Ok((worst, vol))
            },
        )
        .try_reduce(
            || (f64::INFINITY, 0.0),
            |a, b| Ok((a.0.min(b.0), a.1 + b.1)),
        )
}

/// [`quality`] of the lumen (patches 0–4) and then of the wall (5–8), an inverted element
/// turned into the parameter at fault: `volume.morph_around` in the lumen (the coarse mesh
/// is too coarse for the root, or the core too large), `wall.thickness` in the wall (the
/// outer surface folds where the lumen is concave). The lumen goes first, so that the
/// error names the same cause however the threads interleave.
///
/// Returns (min scaled Jacobian of the lumen, lumen volume, min scaled Jacobian of the wall).
fn classified_quality(mp: &Multipatch, thickness: f64) -> Result<(f64, f64, f64), GeometryError> {
    let (sj_lumen, volume) = quality(mp, &[0, 1, 2, 3, 4]).map_err(|e| {
        bad(
            "morph_around",
            format!(
                "the morphing onto the root inverts a lumen element ({e}): refine the coarse mesh (morph_around, morph_axial) or shrink the core"
            ),
        )
    })?;
    let (sj_wall, _) = quality(mp, &[5, 6, 7, 8]).map_err(|e| {
        GeometryError::param(
            "wall.thickness",
            format!(
                "{thickness} cm: the morphing onto the root inverts a wall element ({e}): the wall's outer surface folds where the lumen is concave; a thinner wall is needed"
            ),
        )
    })?;
    Ok((sj_lumen, volume, sj_wall))
}

fn statistics(
    mesh: &Multipatch,
    lumen: &NurbsSurface<3>,
    thickness: f64,
    start: std::time::Instant,
) -> Result<VolumeStats, GeometryError> {
    let count = |range: std::ops::Range<usize>| -> usize {
        mesh.patches()[range]
            .iter()
            .map(|v| {
                v.knots()
                    .iter()
                    .map(|k| k.elements().count())
                    .product::<usize>()
            })
            .sum()
    };
    let (sj_lumen, lumen_volume, sj_wall) = classified_quality(mesh, thickness)?;
    let enclosed = enclosed_volume(lumen);
    // The lumen's outer face (ring u1) against the wall's inner face (wall u0), point by point.
    let mut gap = 0.0f64;
    for k in 0..4 {
        let (a, b) = (&mesh.patches()[1 + k], &mesh.patches()[5 + k]);
        let (na, nb) = (a.num_basis(), b.num_basis());
        for l in 0..na[2] {
            for j in 0..na[1] {
                let pa = a.points()[local_index([na[0] - 1, j, l], na)];
                let pb = b.points()[local_index([0, j, l], nb)];
                gap = gap.max((0..3).map(|c| (pa[c] - pb[c]).abs()).fold(0.0, f64::max));
            }
        }
    }
    Ok(VolumeStats {
        lumen_elements: count(0..5),
        wall_elements: count(5..9),
        control_points: mesh.num_global(),
        min_scaled_jacobian_lumen: sj_lumen,
        min_scaled_jacobian_wall: sj_wall,
        lumen_volume,
        enclosed_volume: enclosed,
        volume_error: (lumen_volume - enclosed) / enclosed,
        interface_gap: gap,
        seconds: start.elapsed().as_secs_f64(),
    })
}

impl Volumes {
    /// The lumen alone (the fluid's mesh): patches 0–4, boundaries `inlet`, `outlet` and
    /// `lumen` (the fluid–solid interface).
    ///
    /// # Errors
    /// Interface errors of the spline core (none arise from [`build`]).
    pub fn lumen(&self) -> Result<Multipatch, GeometryError> {
        let b = self.mesh.boundaries();
        self.part(
            0..5,
            ["inlet", "outlet", "lumen"]
                .into_iter()
                .map(|n| (n, b[n].clone()))
                .collect(),
        )
    }

    /// The wall alone (the artery's mesh): patches 5–8, boundaries `inner` (the fluid–solid
    /// interface), `outer`, `inlet`, `outlet`.
    ///
    /// # Errors
    /// As [`lumen`](Self::lumen).
    pub fn wall(&self) -> Result<Multipatch, GeometryError> {
        let b = self.mesh.boundaries();
        self.part(
            5..9,
            vec![
                ("inner", (5..9).map(|k| pf(k, 0, false)).collect()),
                ("outer", b["outer"].clone()),
                ("inlet", b["wall_inlet"].clone()),
                ("outlet", b["wall_outlet"].clone()),
            ],
        )
    }

    /// Patches `range` with the boundaries `boundaries` (faces numbered in the whole mesh).
    fn part(
        &self,
        range: std::ops::Range<usize>,
        boundaries: Vec<(&str, Vec<PatchFace>)>,
    ) -> Result<Multipatch, GeometryError> {
        let off = range.start;
        let inside = |pf: &PatchFace| range.contains(&pf.patch);
        let shift = |pf: &PatchFace| PatchFace {
            patch: pf.patch - off,
            face: pf.face,
        };
        let patches = self.mesh.patches()[range.clone()].to_vec();
        let interfaces = self
            .mesh
            .interfaces()
            .iter()
            .filter(|i| inside(&i.a) && inside(&i.b))
            .map(|i| Interface {
                a: shift(&i.a),
                b: shift(&i.b),
            })
            .collect();
        let boundaries = boundaries
            .into_iter()
            .map(|(name, faces)| (name.to_string(), faces.iter().map(shift).collect()))
            .collect::<BTreeMap<_, _>>();
        Ok(Multipatch::new(patches, interfaces, boundaries, 1e-9)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::root::{Root, RootParams};

    fn root_volumes(p: &VolumeParams) -> (Root, NurbsSurface<3>, Volumes) {
        root_volumes_on(p, [36, 30])
    }

    /// The volumes morphed onto the default root's lumen surface of `n` elements.
    fn root_volumes_on(p: &VolumeParams, n: [usize; 2]) -> (Root, NurbsSurface<3>, Volumes) {
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(n[0], n[1]).unwrap();
        let v = build(&lumen, (0.0, root.sinus_height()), 0.25, p).unwrap();
        (root, lumen, v)
    }

    fn small() -> VolumeParams {
        VolumeParams {
            around: 6,
            radial: 4,
            wall: 1,
            axial: 31,
            ..VolumeParams::default()
        }
    }

    /// Largest |r − r_root(θ, z)| over samples of the volume's boundary `name` (the lumen
    /// boundaries only: the root's radius is that of the lumen surface).
    fn boundary_error(root: &Root, mp: &Multipatch, name: &str) -> f64 {
        let (faces, _) = mp.boundary_surfaces(name).unwrap();
        let mut worst = 0.0f64;
        for f in &faces {
            let mut e = f.workspace(0);
            for i in 0..=20 {
                for j in 0..=60 {
                    let x = f.point_with(i as f64 / 20.0, j as f64 / 60.0, &mut e);
                    let r = x[0].hypot(x[1]);
                    worst = worst.max((r - root.radius(x[1].atan2(x[0]), x[2])).abs());
                }
            }
        }
        worst
    }

    /// The volumes of the default root at a reduced resolution: valid, matching at the
    /// interface, of the root's volume, with the lumen on the root and planar ends.
    #[test]
    fn volumes_of_the_default_root() {
        let p = small();
        let (root, lumen, v) = root_volumes(&p);
        let s = &v.stats;
        eprintln!("{s:?}");
        assert_eq!(s.lumen_elements, (6 * 6 + 4 * 6 * 4) * 31);
        assert_eq!(s.wall_elements, 4 * 6 * 31);
        // The targets (scaled Jacobian ≥ 0.2, volume within 5e-3), and guards near what is
        // reached: 0.646 / 0.966, −3.5e-5.
        assert!(s.min_scaled_jacobian_lumen > 0.2, "{s:?}");
        assert!(s.min_scaled_jacobian_wall > 0.2, "{s:?}");
        assert!(s.min_scaled_jacobian_lumen > 0.6, "{s:?}");
        assert!(s.min_scaled_jacobian_wall > 0.9, "{s:?}");
        assert!(s.interface_gap <= 1e-12, "{s:?}");
        assert!(s.volume_error.abs() < 5e-3, "{s:?}");
        assert!(s.volume_error.abs() < 1.1e-4, "{s:?}");
        // The enclosed volume is the root's: ∫∫ ½ r² dθ dz, to the surface's accuracy.
        let (z0, z1) = root.z_range();
        let g = GaussLegendre::new(8);
        let (mut qt, mut wt, mut qz, mut wz) = ([0.0; 8], [0.0; 8], [0.0; 8], [0.0; 8]);
        let mut analytic = 0.0;
        for a in 0..60 {
            let t0 = 2.0 * std::f64::consts::PI * a as f64 / 60.0;
            g.map_into(t0, t0 + 2.0 * std::f64::consts::PI / 60.0, &mut qt, &mut wt);
            for b in 0..60 {
                let za = z0 + (z1 - z0) * b as f64 / 60.0;
                g.map_into(za, za + (z1 - z0) / 60.0, &mut qz, &mut wz);
                for (t, w1) in qt.iter().zip(&wt) {
                    for (z, w2) in qz.iter().zip(&wz) {
                        analytic += 0.5 * w1 * w2 * root.radius(*t, *z).powi(2);
                    }
                }
            }
        }
        let enclosed = enclosed_volume(&lumen);
        assert!(
            ((enclosed - analytic) / analytic).abs() < 1e-3,
            "enclosed {enclosed} against ∫½r² {analytic}"
        );
        // The lumen lies on the root to the coarse interpolation's accuracy.
        let err = boundary_error(&root, &v.mesh, "lumen");
        assert!(err < 0.02, "lumen {err} cm off the root");
        // Planar ends.
        for (name, z) in [
            ("inlet", z0),
            ("outlet", z1),
            ("wall_inlet", z0),
            ("wall_outlet", z1),
        ] {
            let (x, _) = v.mesh.global_points();
            for n in v.mesh.boundary_nodes(name).unwrap() {
                assert!(
                    (x[n][2] - z).abs() < 1e-12,
                    "{name} node {n}: z = {}",
                    x[n][2]
                );
            }
        }
        // The two volumes apart, as the solvers read them: the same interface points.
        let (fluid, wall) = (v.lumen().unwrap(), v.wall().unwrap());
        let (xf, _) = fluid.global_points();
        let (xw, _) = wall.global_points();
        let a: Vec<[f64; 3]> = fluid
            .boundary_nodes("lumen")
            .unwrap()
            .iter()
            .map(|&n| xf[n])
            .collect();
        let b: Vec<[f64; 3]> = wall
            .boundary_nodes("inner")
            .unwrap()
            .iter()
            .map(|&n| xw[n])
            .collect();
        assert_eq!(a.len(), b.len());
        for p in &a {
            let d = b
                .iter()
                .map(|q| (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f64::max))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d < 1e-12,
                "interface point {p:?}: nearest wall point {d:e} away"
            );
        }
        assert_eq!(fluid.num_elements(), s.lumen_elements);
        assert_eq!(wall.num_elements(), s.wall_elements);
    }

    /// Morphing at a finer coarse level puts the lumen closer to the root: the boundary error
    /// falls by at least 2.5× when the morphed mesh is refined 2× (quadratic interpolation of a
    /// C¹ surface), morphing onto a lumen surface fine enough (144 × 120) not to limit it.
    #[test]
    fn the_lumen_converges_to_the_root() {
        let coarse = VolumeParams {
            around: 3,
            morph_around: 3,
            axial: 15,
            morph_axial: 15,
            radial: 1,
            wall: 1,
            ..VolumeParams::default()
        };
        let fine = VolumeParams {
            around: 6,
            morph_around: 6,
            axial: 30,
            morph_axial: 30,
            ..coarse.clone()
        };
        let (root, _, a) = root_volumes_on(&coarse, [144, 120]);
        let (_, _, b) = root_volumes_on(&fine, [144, 120]);
        let (ea, eb) = (
            boundary_error(&root, &a.mesh, "lumen"),
            boundary_error(&root, &b.mesh, "lumen"),
        );
        eprintln!("lumen error {ea:.3e} → {eb:.3e}");
        assert!(ea / eb > 2.5, "{ea} → {eb}");
    }

    #[test]
    fn bad_volume_parameters_are_refused_with_the_field_named() {
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(36, 30).unwrap();
        let h = (0.0, root.sinus_height());
        for (p, field) in [
            (
                VolumeParams {
                    morph_around: 5,
                    ..small()
                },
                "volume.morph_around",
            ),
            (
                VolumeParams {
                    axial: 0,
                    ..small()
                },
                "volume.axial",
            ),
            (
                VolumeParams {
                    core: 0.8,
                    ..small()
                },
                "volume.core",
            ),
        ] {
            let e = build(&lumen, h, 0.25, &p).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        let e = build(&lumen, h, -0.1, &small()).unwrap_err().to_string();
        assert!(e.contains("wall.thickness"), "{e}");
    }

    /// A morphing that inverts an element is refused before any refinement, naming the
    /// parameter: a wall as thick as the sinuses are deep folds its outer surface at the
    /// commissures, where the lumen is concave (`wall.thickness`; an inverted lumen element
    /// names the coarse mesh, `volume.morph_around`).
    #[test]
    fn an_inverting_morph_is_refused() {
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(36, 30).unwrap();
        let mut first_bad = None;
        for t in [0.25, 0.5, 0.75, 1.0, 1.5] {
            match build(&lumen, (0.0, root.sinus_height()), t, &small()) {
                Ok(_) => {}
                Err(GeometryError::Parameter { field, detail }) => {
                    assert_eq!(field, "wall.thickness", "{detail}");
                    assert!(detail.contains("inverts a wall element"), "{detail}");
                    first_bad = Some(t);
                    break;
                }
                Err(e) => panic!("{e}"),
            }
        }
        eprintln!("first refused wall thickness: {first_bad:?} cm");
        assert!(first_bad.is_some_and(|t| t > 0.25), "{first_bad:?}");
    }

    /// The paper's resolution (lumen 66,960 and wall 8,928 elements): `cargo test -p geometry
    /// --release -- --ignored paper_resolution`.
    #[test]
    #[ignore = "paper resolution: seconds in release"]
    fn paper_resolution_volumes() {
        let (_, _, v) = root_volumes(&VolumeParams::default());
        let s = &v.stats;
        eprintln!("{s:#?}");
        assert_eq!(s.lumen_elements, 66_960);
        assert_eq!(s.wall_elements, 8_928);
        assert!(s.min_scaled_jacobian_lumen >= 0.2, "{s:?}");
        assert!(s.min_scaled_jacobian_wall >= 0.2, "{s:?}");
        assert!(s.volume_error.abs() < 5e-3, "{s:?}");
        // Guards near what is reached: 0.619 / 0.957, −3.5e-5.
        assert!(s.min_scaled_jacobian_lumen > 0.58, "{s:?}");
        assert!(s.min_scaled_jacobian_wall > 0.9, "{s:?}");
        assert!(s.volume_error.abs() < 1.1e-4, "{s:?}");
    }
}
