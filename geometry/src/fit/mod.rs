//! Image-based roots (paper §2.1.1; Morganti et al. 2015): a segmented lumen surface, as a
//! triangulation (STL, or VTK PolyData as vmtk writes it: legacy `.vtk` or XML `.vtp`, through
//! `vtkio`; polygons are split into fans), fitted by a least-squares quadratic NURBS obtained by
//! mapping a primitive tube onto it.
//!
//! **Checks and repairs.** [`TriMesh::read`] welds the file's vertices (within 1e-7 of the
//! bounding box), and [`TriMesh::prepare`] then:
//! - drops degenerate (zero-area) triangles (a repair, reported);
//! - refuses a non-manifold surface (an edge of more than two triangles), naming the edge;
//! - orients the triangles consistently (a repair when some are flipped, reported) and refuses
//!   a surface that cannot be oriented;
//! - turns the normals outward when they all point into the lumen (a repair, reported);
//! - removes flat end caps of a closed (capped) surface (a repair, reported), and refuses any
//!   other hole: a tube has exactly two open ends;
//! - refuses a surface whose mean radius is not an aortic root's (0.3–3 cm), naming the likely
//!   units (a file in mm or m read as cm): give `units` to scale it.
//!
//! **Axis.** The tube's axis is given (two points, inlet to outlet) or computed: the line
//! through the centroids of the two rims (their vertices' mean), pointing from the end nearer
//! the widest part (the sinuses, next to the annulus) to the other. (Caps are found with the
//! principal direction of the area-weighted triangle centroids.) A straight centerline suits
//! a root (its length is about two diameters); the fitted surface is expressed in the axis frame
//! ([`Frame`]), z along the axis, the annulus at z = 0 when the inlet end lies `inlet_length`
//! below it.
//!
//! **Fit.** Each vertex is mapped to the tube's parameters by cylindrical projection,
//! u = θ/2π, v = (z − z_lo)/(z_hi − z_lo), where [z_lo, z_hi] is the height range that both rims
//! cover. The surface is quadratic with `elements` = (around, along) uniform elements, a C⁰ seam
//! at u = 0 (the first and last columns of control points are one unknown) and z linear in v
//! (planar ends, as the volumes need). Its x and y control coordinates minimise
//! ```text
//! Σ_i |S(u_i, v_i) − x_i|² + ε Σ |ΔP|²       (ε = 1e-9 · N/n: only where no vertex is)
//! ```
//! (normal equations, dense LU). [`Fit`] reports the RMS and largest distance from the vertices
//! to the fitted surface, each by Newton's closest-point projection from its parameters.

use std::collections::HashMap;
use std::path::Path;

use iga::basis::BasisEval;
use iga::knots::KnotVector;
use iga::surface::NurbsSurface;
use serde::{Deserialize, Serialize};

use crate::GeometryError;

mod mesh_io;
mod prepare;
#[cfg(test)]
mod tests;

/// A triangulated surface (cm).
#[derive(Clone, Debug, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, counter-clockwise seen from outside the lumen (after [`TriMesh::prepare`]).
    pub triangles: Vec<[usize; 3]>,
}

/// The options of a fit (`[design.image]` in a case).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitParams {
    /// The STL (relative to the case file's directory).
    pub file: Option<std::path::PathBuf>,
    /// Units of the file: `cm`, `mm` or `m`.
    pub units: String,
    /// The axis, from a point of the inlet end to one of the outlet end (file units); computed
    /// when absent.
    pub axis: Option<[[f64; 3]; 2]>,
    /// Distance from the inlet rim to the annulus (cm): z = 0 of the axis frame.
    pub inlet_length: f64,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            file: None,
            units: "cm".into(),
            axis: None,
            inlet_length: 0.6,
        }
    }
}

/// An orthonormal frame: world x = origin + Σ_k X_k axes[k].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Frame {
    /// Origin (cm).
    pub origin: [f64; 3],
    /// Unit axes; the third along the tube.
    pub axes: [[f64; 3]; 3],
}

impl Frame {
    /// Coordinates in the frame of the world point `x`.
    pub fn local(&self, x: &[f64; 3]) -> [f64; 3] {
        let d = sub(x, &self.origin);
        self.axes.map(|a| dot(&a, &d))
    }

    /// The world point of frame coordinates `y`.
    pub fn world(&self, y: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|c| {
            self.origin[c] + (0..3).map(|k| y[k] * self.axes[k][c]).sum::<f64>()
        })
    }
}

/// A fitted root.
#[derive(Clone, Debug)]
pub struct Fit {
    /// The lumen surface in the axis frame (u = θ/2π, v along z, planar ends), like
    /// [`crate::root::Root::lumen_surface`]'s.
    pub surface: NurbsSurface<3>,
    /// The axis frame.
    pub frame: Frame,
    /// RMS distance from the vertices used to the surface (cm).
    pub rms: f64,
    /// Largest distance (cm).
    pub max: f64,
    /// Vertices used (those between the rims).
    pub points: usize,
    /// The repairs made, in words.
    pub repairs: Vec<String>,
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: &[f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn bad(detail: String) -> GeometryError {
    GeometryError::param("image", detail)
}

fn unit_scale(units: &str) -> Result<f64, GeometryError> {
    match units {
        "cm" => Ok(1.0),
        "mm" => Ok(0.1),
        "m" => Ok(100.0),
        u => Err(GeometryError::param(
            "image.units",
            format!("unknown unit {u:?}: give \"cm\", \"mm\" or \"m\""),
        )),
    }
}

/// Closest point on `s` to `x` by Gauss–Newton from `uv` (u periodic in [0, 1), v clamped):
/// the parameters and the distance.
pub fn closest_point(
    s: &NurbsSurface<3>,
    x: &[f64; 3],
    uv: [f64; 2],
    e: &mut iga::surface::SurfaceEval,
) -> ([f64; 2], f64) {
    let (mut u, mut v) = (uv[0], uv[1]);
    for _ in 0..8 {
        let d = s.derivatives_with(u, v, e);
        let r = sub(&d.x, x);
        let (su, sv) = (d.d1[0], d.d1[1]);
        let (a11, a12, a22) = (dot(&su, &su), dot(&su, &sv), dot(&sv, &sv));
        let (g1, g2) = (dot(&r, &su), dot(&r, &sv));
        let det = a11 * a22 - a12 * a12;
        if det.is_nan() || det <= 0.0 {
            break;
        }
        let du = (a22 * g1 - a12 * g2) / det;
        let dv = (a11 * g2 - a12 * g1) / det;
        u = (u - du).rem_euclid(1.0);
        v = (v - dv).clamp(0.0, 1.0);
        if du.abs() + dv.abs() < 1e-13 {
            break;
        }
    }
    let p = s.point_with(u, v, e);
    ([u, v], norm(&sub(&p, x)))
}

/// Fits the prepared surface `mesh` (see [`TriMesh::prepare`]) in the frame `frame` with
/// `elements` = (around, along) elements.
///
/// # Errors
/// `image.elements` for fewer than 6 × 3 elements; `image` when the rims leave no height
/// range or the normal equations are singular.
pub fn fit(
    mesh: &TriMesh,
    frame: &Frame,
    elements: [usize; 2],
    p: &FitParams,
    repairs: Vec<String>,
) -> Result<Fit, GeometryError> {
    let [around, along] = elements;
    if around < 6 || along < 3 {
        return Err(GeometryError::param(
            "image.elements",
            format!("need ≥ 6 around and ≥ 3 along, got {around} × {along}"),
        ));
    }
    let local: Vec<[f64; 3]> = mesh.vertices.iter().map(|x| frame.local(x)).collect();
    // The height range both rims cover.
    let loops = mesh.boundary_loops();
    if loops.len() != 2 {
        return Err(bad(format!(
            "{} boundary loops: fit a tube with its two open ends (see TriMesh::prepare)",
            loops.len()
        )));
    }
    let zs: Vec<(f64, f64)> = loops
        .iter()
        .map(|l| {
            l.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
                    (a.min(local[i][2]), b.max(local[i][2]))
                })
        })
        .collect();
    let (lo_rim, hi_rim) = if zs[0].0 < zs[1].0 {
        (zs[0], zs[1])
    } else {
        (zs[1], zs[0])
    };
    let (z_lo, z_hi) = (lo_rim.1, hi_rim.0);
    if z_hi.is_nan() || z_hi <= z_lo {
        return Err(bad(format!(
            "the rims overlap in height ({z_lo:.3} … {z_hi:.3} cm along the axis): is the axis right?"
        )));
    }
    let len = z_hi - z_lo;
    let used: Vec<usize> = (0..local.len())
        .filter(|&i| local[i][2] >= z_lo - 1e-9 * len && local[i][2] <= z_hi + 1e-9 * len)
        .collect();
    let param = |y: &[f64; 3]| {
        [
            (y[1].atan2(y[0]) / (2.0 * std::f64::consts::PI)).rem_euclid(1.0),
            ((y[2] - z_lo) / len).clamp(0.0, 1.0),
        ]
    };
    let ku = KnotVector::uniform(2, around);
    let kv = KnotVector::uniform(2, along);
    let (nu, nv) = (ku.num_basis(), kv.num_basis());
    // Unknown of control point (i, j): column i mod (nu − 1) (the seam's two columns are one).
    let cols = nu - 1;
    let n = cols * nv;
    let unknown = |i: usize, j: usize| (i % cols) + cols * j;
    let mut ata = faer::Mat::<f64>::zeros(n, n);
    let mut atb = faer::Mat::<f64>::zeros(n, 2);
    let (mut eu, mut ev) = (BasisEval::new(&ku, 0), BasisEval::new(&kv, 0));
    let mut idx = Vec::with_capacity(9);
    let mut val = Vec::with_capacity(9);
    for &k in &used {
        let [u, v] = param(&local[k]);
        let su = eu.eval(&ku, u);
        let sv = ev.eval(&kv, v);
        idx.clear();
        val.clear();
        for (b, bv) in ev.derivative(0).iter().enumerate() {
            for (a, av) in eu.derivative(0).iter().enumerate() {
                idx.push(unknown(su - 2 + a, sv - 2 + b));
                val.push(av * bv);
            }
        }
        for (r, &ir) in idx.iter().enumerate() {
            atb[(ir, 0)] += val[r] * local[k][0];
            atb[(ir, 1)] += val[r] * local[k][1];
            for (c, &ic) in idx.iter().enumerate() {
                ata[(ir, ic)] += val[r] * val[c];
            }
        }
    }
    // A faint membrane term: it fixes control points no vertex reaches, and moves the others
    // by ~1e-9 of the data.
    let eps = 1e-9 * used.len() as f64 / n as f64;
    for j in 0..nv {
        for i in 0..cols {
            for (a, b) in [
                (unknown(i, j), unknown(i + 1, j)),
                (unknown(i, j), unknown(i, (j + 1).min(nv - 1))),
            ] {
                if a != b {
                    ata[(a, a)] += eps;
                    ata[(b, b)] += eps;
                    ata[(a, b)] -= eps;
                    ata[(b, a)] -= eps;
                }
            }
        }
    }
    let xy = {
        use faer::linalg::solvers::Solve;
        ata.partial_piv_lu().solve(&atb)
    };
    iga::clear_upper_simd_state();
    let gv = kv.greville();
    let mut points = vec![[0.0; 3]; nu * nv];
    for j in 0..nv {
        for i in 0..nu {
            let k = unknown(i, j);
            points[i + nu * j] = [xy[(k, 0)], xy[(k, 1)], z_lo + len * gv[j]];
        }
    }
    if points.iter().flatten().any(|x: &f64| !x.is_finite()) {
        return Err(bad("the fit's normal equations are singular".into()));
    }
    // z = 0 at the annulus, `inlet_length` above the inlet rim.
    if !(p.inlet_length.is_finite() && p.inlet_length >= 0.0 && p.inlet_length < len) {
        return Err(GeometryError::param(
            "image.inlet_length",
            format!(
                "{} cm: the annulus must lie between the rims, 0 … {len:.3} cm above the inlet rim",
                p.inlet_length
            ),
        ));
    }
    let shift = z_lo + p.inlet_length;
    points.iter_mut().for_each(|q| q[2] -= shift);
    let frame = Frame {
        origin: frame.world(&[0.0, 0.0, shift]),
        axes: frame.axes,
    };
    let surface = NurbsSurface::new(ku, kv, points, vec![1.0; nu * nv])?;
    // Distances.
    let mut e = surface.workspace(2);
    let mut sum = 0.0;
    let mut max = 0.0f64;
    for &k in &used {
        let y = local[k];
        let y = [y[0], y[1], y[2] - shift];
        let uv = param(&[y[0], y[1], y[2] + shift]);
        let (_, d) = closest_point(&surface, &y, uv, &mut e);
        sum += d * d;
        max = max.max(d);
    }
    Ok(Fit {
        surface,
        frame,
        rms: (sum / used.len() as f64).sqrt(),
        max,
        points: used.len(),
        repairs,
    })
}

/// Reads, checks, repairs and fits the surface at `path` (STL or VTK PolyData) with
/// `elements` = (around, along).
///
/// # Errors
/// As [`TriMesh::read`], [`TriMesh::prepare`] and [`fit`].
pub fn fit_file(path: &Path, elements: [usize; 2], p: &FitParams) -> Result<Fit, GeometryError> {
    let mut mesh = TriMesh::read(path, &p.units)?;
    let scale = unit_scale(&p.units)?;
    let axis = p.axis.map(|a| a.map(|q| q.map(|x| x * scale)));
    let (repairs, frame) = mesh.prepare(axis)?;
    fit(&mesh, &frame, elements, p, repairs)
}
