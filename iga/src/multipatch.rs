//! Multipatch volumes: trivariate NURBS patches joined C⁰ across declared interfaces, the
//! global numbering of control points (= scalar degrees of freedom, isoparametric) that merges
//! the control points two patches share, named boundaries, and the O-grid tube and cylinder.
//!
//! A face of a patch is one of `u0, u1, v0, v1, w0, w1` (direction and side). An
//! [`Interface`] declares that a face of one patch coincides with a face of another (or of the
//! same patch, for a periodic seam): the constructor matches their control points by position
//! and weight (any orientation), fails with [`IgaError::Interface`] if they do not match, and
//! merges each matched pair into one global index (union–find, so corners shared by three or
//! more patches become one index).

use std::collections::BTreeMap;
use std::fmt;

use crate::curve::NurbsCurve;
use crate::knots::{IgaError, KnotVector};
use crate::surface::NurbsSurface;
use crate::volume::NurbsVolume;

/// One of the six faces of a patch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Face {
    /// The direction normal to the face (0 = u, 1 = v, 2 = w).
    pub dir: usize,
    /// The side: `false` at the first knot, `true` at the last.
    pub upper: bool,
}

impl Face {
    /// All six faces.
    pub const ALL: [Face; 6] = [
        Face::new(0, false),
        Face::new(0, true),
        Face::new(1, false),
        Face::new(1, true),
        Face::new(2, false),
        Face::new(2, true),
    ];

    /// The face normal to `dir` on the given side.
    pub const fn new(dir: usize, upper: bool) -> Self {
        Self { dir, upper }
    }

    /// The two directions along the face, in increasing order.
    pub fn free_dirs(self) -> (usize, usize) {
        let (a, b) = ((self.dir + 1) % 3, (self.dir + 2) % 3);
        (a.min(b), a.max(b))
    }
}

impl fmt::Display for Face {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", ["u", "v", "w"][self.dir], u8::from(self.upper))
    }
}

/// A face of a given patch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PatchFace {
    /// Patch index.
    pub patch: usize,
    /// The face.
    pub face: Face,
}

/// Two faces that coincide (C⁰ interface or periodic seam).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Interface {
    /// One side.
    pub a: PatchFace,
    /// The other side.
    pub b: PatchFace,
}

/// Index of control point (i, j, k) of a patch with `n` functions per direction.
pub fn local_index(c: [usize; 3], n: [usize; 3]) -> usize {
    c[0] + n[0] * (c[1] + n[1] * c[2])
}

/// Local indices of the control points on a face, the first free direction fastest.
pub fn face_points(n: [usize; 3], face: Face) -> Vec<usize> {
    let (a, b) = face.free_dirs();
    let fixed = if face.upper { n[face.dir] - 1 } else { 0 };
    let mut out = Vec::with_capacity(n[a] * n[b]);
    for ib in 0..n[b] {
        for ia in 0..n[a] {
            let mut c = [0; 3];
            c[face.dir] = fixed;
            c[a] = ia;
            c[b] = ib;
            out.push(local_index(c, n));
        }
    }
    out
}

/// Patches, their interfaces, the global control-point numbering and named boundaries.
#[derive(Clone, Debug)]
pub struct Multipatch {
    patches: Vec<NurbsVolume>,
    interfaces: Vec<Interface>,
    boundaries: BTreeMap<String, Vec<PatchFace>>,
    regions: BTreeMap<String, Vec<usize>>,
    /// Per patch, the global index of each local control point.
    global: Vec<Vec<usize>>,
    num_global: usize,
}

/// The root of `i` in a union–find forest stored as parent links (with path halving): how
/// coincident control points (and tied unknowns) merge into one index.
pub fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

impl Multipatch {
    /// Joins `patches` across `interfaces`. Control points match if they are within
    /// `tol` × (size of the domain's bounding box) of each other with weights equal to 1e-12
    /// relative. `boundaries` names sets of faces (inlet, outlet, wall, …).
    ///
    /// # Errors
    /// [`IgaError::Interface`] for a face pair whose control points differ in number, position or
    /// weight, or an interface or boundary naming a patch that does not exist.
    pub fn new(
        patches: Vec<NurbsVolume>,
        interfaces: Vec<Interface>,
        boundaries: BTreeMap<String, Vec<PatchFace>>,
        tol: f64,
    ) -> Result<Self, IgaError> {
        let offsets: Vec<usize> = patches
            .iter()
            .scan(0, |acc, p| {
                let o = *acc;
                *acc += p.points().len();
                Some(o)
            })
            .collect();
        let total: usize = patches.iter().map(|p| p.points().len()).sum();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for x in patches.iter().flat_map(|p| p.points()) {
            for d in 0..3 {
                lo[d] = lo[d].min(x[d]);
                hi[d] = hi[d].max(x[d]);
            }
        }
        let size = (0..3)
            .map(|d| hi[d] - lo[d])
            .fold(0.0, f64::max)
            .max(1e-300);
        let eps = tol * size;
        let mut parent: Vec<usize> = (0..total).collect();
        for ifc in &interfaces {
            let err = |detail: String| IgaError::Interface {
                patch_a: ifc.a.patch,
                face_a: ifc.a.face.to_string(),
                patch_b: ifc.b.patch,
                face_b: ifc.b.face.to_string(),
                detail,
            };
            let (Some(pa), Some(pb)) = (patches.get(ifc.a.patch), patches.get(ifc.b.patch)) else {
                return Err(err(format!("the domain has {} patches", patches.len())));
            };
            let fa = face_points(pa.num_basis(), ifc.a.face);
            let fb = face_points(pb.num_basis(), ifc.b.face);
            if fa.len() != fb.len() {
                return Err(err(format!(
                    "{} control points against {}",
                    fa.len(),
                    fb.len()
                )));
            }
            let mut used = vec![false; fb.len()];
            for &ia in &fa {
                let xa = pa.points()[ia];
                let hit = fb.iter().enumerate().position(|(k, &ib)| {
                    let xb = pb.points()[ib];
                    !used[k] && (0..3).all(|d| (xa[d] - xb[d]).abs() <= eps)
                });
                let Some(k) = hit else {
                    return Err(err(format!(
                        "control point {ia} at {xa:?} has no partner on the other face"
                    )));
                };
                let ib = fb[k];
                let (wa, wb) = (pa.weights()[ia], pb.weights()[ib]);
                if (wa - wb).abs() > 1e-12 * wa.abs().max(wb.abs()) {
                    return Err(err(format!(
                        "control point {ia} at {xa:?} has weight {wa}, its partner {ib} has {wb}"
                    )));
                }
                used[k] = true;
                let (ra, rb) = (
                    find(&mut parent, offsets[ifc.a.patch] + ia),
                    find(&mut parent, offsets[ifc.b.patch] + ib),
                );
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
        for (name, faces) in &boundaries {
            if let Some(f) = faces.iter().find(|f| f.patch >= patches.len()) {
                return Err(IgaError::Interface {
                    patch_a: f.patch,
                    face_a: f.face.to_string(),
                    patch_b: f.patch,
                    face_b: f.face.to_string(),
                    detail: format!(
                        "boundary {name:?} names patch {} of {}",
                        f.patch,
                        patches.len()
                    ),
                });
            }
        }
        let mut number = vec![usize::MAX; total];
        let mut next = 0;
        let mut global = Vec::with_capacity(patches.len());
        for (p, patch) in patches.iter().enumerate() {
            let mut g = Vec::with_capacity(patch.points().len());
            for i in 0..patch.points().len() {
                let r = find(&mut parent, offsets[p] + i);
                if number[r] == usize::MAX {
                    number[r] = next;
                    next += 1;
                }
                g.push(number[r]);
            }
            global.push(g);
        }
        Ok(Self {
            patches,
            interfaces,
            boundaries,
            regions: BTreeMap::new(),
            global,
            num_global: next,
        })
    }

    /// Names a set of patches (e.g. "lumen", "wall").
    pub fn with_region(mut self, name: &str, patches: Vec<usize>) -> Self {
        self.regions.insert(name.to_owned(), patches);
        self
    }

    /// The patches.
    pub fn patches(&self) -> &[NurbsVolume] {
        &self.patches
    }

    /// The declared interfaces.
    pub fn interfaces(&self) -> &[Interface] {
        &self.interfaces
    }

    /// Global index of every local control point of `patch`.
    pub fn global(&self, patch: usize) -> &[usize] {
        &self.global[patch]
    }

    /// Number of distinct control points (scalar degrees of freedom).
    pub fn num_global(&self) -> usize {
        self.num_global
    }

    /// The named boundaries.
    pub fn boundaries(&self) -> &BTreeMap<String, Vec<PatchFace>> {
        &self.boundaries
    }

    /// The named regions.
    pub fn regions(&self) -> &BTreeMap<String, Vec<usize>> {
        &self.regions
    }

    /// The faces of boundary `name`.
    ///
    /// # Errors
    /// [`IgaError::Boundary`] if there is none of that name.
    pub fn boundary(&self, name: &str) -> Result<&[PatchFace], IgaError> {
        self.boundaries
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| IgaError::Boundary {
                name: name.to_owned(),
                known: self
                    .boundaries
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Sorted global indices of the control points on the faces of boundary `name`.
    ///
    /// # Errors
    /// [`IgaError::Boundary`].
    pub fn boundary_nodes(&self, name: &str) -> Result<Vec<usize>, IgaError> {
        let mut out = Vec::new();
        for pf in self.boundary(name)? {
            let n = self.patches[pf.patch].num_basis();
            out.extend(
                face_points(n, pf.face)
                    .into_iter()
                    .map(|i| self.global[pf.patch][i]),
            );
        }
        out.sort_unstable();
        out.dedup();
        Ok(out)
    }

    /// The faces of boundary `name` as surface patches (u, v the face's free directions in
    /// increasing order, as in [`face_points`]) with the global index of each of their control
    /// points: what [`crate::output::Tessellation::surface`] samples boundary fields on.
    ///
    /// # Errors
    /// [`IgaError::Boundary`].
    pub fn boundary_surfaces(
        &self,
        name: &str,
    ) -> Result<(Vec<NurbsSurface<3>>, Vec<Vec<usize>>), IgaError> {
        let mut surfaces = Vec::new();
        let mut numbering = Vec::new();
        for pf in self.boundary(name)? {
            let v = &self.patches[pf.patch];
            let n = v.num_basis();
            let local = face_points(n, pf.face);
            let (a, b) = pf.face.free_dirs();
            let pts = local.iter().map(|&i| v.points()[i]).collect();
            let ws = local.iter().map(|&i| v.weights()[i]).collect();
            surfaces.push(NurbsSurface::new(
                v.knots()[a].clone(),
                v.knots()[b].clone(),
                pts,
                ws,
            )?);
            numbering.push(local.iter().map(|&i| self.global[pf.patch][i]).collect());
        }
        Ok((surfaces, numbering))
    }

    /// Global control points (the geometry's coefficients) and weights, one per global index.
    pub fn global_points(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut x = vec![[0.0; 3]; self.num_global];
        let mut w = vec![0.0; self.num_global];
        for (p, patch) in self.patches.iter().enumerate() {
            for (i, &g) in self.global[p].iter().enumerate() {
                x[g] = patch.points()[i];
                w[g] = patch.weights()[i];
            }
        }
        (x, w)
    }

    /// The same domain with the global control points moved to `x` (a deformed configuration;
    /// numbering, weights and knots kept).
    ///
    /// # Panics
    /// If `x` does not have [`num_global`](Self::num_global) entries.
    pub fn deformed(&self, x: &[[f64; 3]]) -> Self {
        assert_eq!(x.len(), self.num_global, "one point per global index");
        let patches = self
            .patches
            .iter()
            .enumerate()
            .map(|(p, patch)| {
                let pts = self.global[p].iter().map(|&g| x[g]).collect();
                patch.with_points(pts).expect("same count")
            })
            .collect();
        Self {
            patches,
            ..self.clone()
        }
    }

    /// Every patch raised to degree `degree` in every direction (degree elevation), then every
    /// knot span split into `parts` (knot insertion): k-refinement that keeps the geometry
    /// exactly. Interfaces are matched again.
    ///
    /// # Errors
    /// [`IgaError::InvalidKnots`] if a patch already has a higher degree; interface errors as in
    /// [`new`](Self::new) (they cannot arise when every patch is refined alike).
    pub fn refined(&self, degree: usize, parts: usize) -> Result<Self, IgaError> {
        self.refined_with(|_| ([degree; 3], [parts; 3]))
    }

    /// As [`refined`](Self::refined) with degrees and span splits chosen per patch and
    /// direction; the caller keeps matching directions of neighbouring patches alike.
    ///
    /// # Errors
    /// As [`refined`](Self::refined).
    pub fn refined_with(
        &self,
        plan: impl Fn(usize) -> ([usize; 3], [usize; 3]),
    ) -> Result<Self, IgaError> {
        let mut patches = Vec::with_capacity(self.patches.len());
        for (p, patch) in self.patches.iter().enumerate() {
            let (degree, parts) = plan(p);
            let mut v = patch.clone();
            for d in 0..3 {
                let have = v.knots()[d].degree();
                if have > degree[d] {
                    return Err(IgaError::InvalidKnots {
                        degree: have,
                        index: d,
                        detail: format!(
                            "patch {p} has degree {have} in direction {d}, above the {} asked for",
                            degree[d]
                        ),
                    });
                }
                for _ in have..degree[d] {
                    v = v.elevate_degree(d);
                }
                if parts[d] > 1 {
                    v = v.subdivide(d, parts[d]);
                }
            }
            patches.push(v);
        }
        let mp = Self::new(
            patches,
            self.interfaces.clone(),
            self.boundaries.clone(),
            1e-9,
        )?;
        Ok(Self {
            regions: self.regions.clone(),
            ..mp
        })
    }

    /// Number of elements (non-empty knot spans) of every patch together.
    pub fn num_elements(&self) -> usize {
        self.patches
            .iter()
            .map(|p| {
                p.knots()
                    .iter()
                    .map(|k| k.elements().count())
                    .product::<usize>()
            })
            .sum()
    }
}

/// The box [lo, hi] as one trilinear patch (refine with [`Multipatch::refined`]); boundaries
/// `x0, x1, y0, y1, z0, z1` (the faces at the low and high end of each axis).
pub fn block(lo: [f64; 3], hi: [f64; 3]) -> Multipatch {
    let lin = KnotVector::uniform(1, 1);
    let mut pts = Vec::with_capacity(8);
    for z in [lo[2], hi[2]] {
        for y in [lo[1], hi[1]] {
            for x in [lo[0], hi[0]] {
                pts.push([x, y, z]);
            }
        }
    }
    let v =
        NurbsVolume::new([lin.clone(), lin.clone(), lin], pts, vec![1.0; 8]).expect("valid box");
    let mut bnd = BTreeMap::new();
    for f in Face::ALL {
        bnd.insert(
            format!("{}{}", ["x", "y", "z"][f.dir], u8::from(f.upper)),
            vec![PatchFace { patch: 0, face: f }],
        );
    }
    Multipatch::new(vec![v], Vec::new(), bnd, 1e-12).expect("a box has no interfaces")
}

/// A quadratic 90° arc about the origin from angle `a0` to `a0 + π/2` at radius `r`: three
/// control points and weights (1, √2/2, 1).
pub fn arc(r: f64, a0: f64) -> [([f64; 2], f64); 3] {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let mid = a0 + std::f64::consts::FRAC_PI_4;
    let at = |a: f64, s: f64| [s * a.cos(), s * a.sin()];
    [
        (at(a0, r), 1.0),
        (at(mid, r * std::f64::consts::SQRT_2), h),
        (at(a0 + std::f64::consts::FRAC_PI_2, r), 1.0),
    ]
}

/// The straight side of the O-grid's core square facing angle `a0 + π/4`, parametrized like
/// the arc beside it (same weights), so that core and ring match along it.
fn square_side(s: f64, a0: f64) -> [([f64; 2], f64); 3] {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let mid = a0 + std::f64::consts::FRAC_PI_4;
    let c = std::f64::consts::SQRT_2 * s;
    let at = |a: f64, r: f64| [r * a.cos(), r * a.sin()];
    [
        (at(a0, c), 1.0),
        (at(mid, s), h),
        (at(a0 + std::f64::consts::FRAC_PI_2, c), 1.0),
    ]
}

/// A ring patch between an inner and an outer three-point edge: u radial (linear), v along the
/// edges (quadratic), w axial (linear) — positive Jacobian for counter-clockwise edges.
pub fn ring_patch(
    inner: [([f64; 2], f64); 3],
    outer: [([f64; 2], f64); 3],
    length: f64,
) -> NurbsVolume {
    let lin = KnotVector::uniform(1, 1);
    let quad = KnotVector::uniform(2, 1);
    let mut pts = Vec::with_capacity(12);
    let mut ws = Vec::with_capacity(12);
    for z in [0.0, length] {
        for j in 0..3 {
            for edge in [&inner, &outer] {
                let (p, w) = edge[j];
                pts.push([p[0], p[1], z]);
                ws.push(w);
            }
        }
    }
    NurbsVolume::new([lin.clone(), quad, lin], pts, ws).expect("valid ring patch")
}

/// Face `dir` (upper or lower side) of patch `patch`.
pub fn pf(patch: usize, dir: usize, upper: bool) -> PatchFace {
    PatchFace {
        patch,
        face: Face::new(dir, upper),
    }
}

/// The thick-walled tube a ≤ r ≤ b, 0 ≤ z ≤ `length` as four 90° ring patches (u radial, v
/// around, w axial; degrees 1, 2, 1), joined at the four seams. Boundaries `inner`, `outer`,
/// `inlet` (z = 0), `outlet` (z = `length`).
pub fn ring_tube(a: f64, b: f64, length: f64) -> Multipatch {
    let a0 = -std::f64::consts::FRAC_PI_4;
    let patches: Vec<NurbsVolume> = (0..4)
        .map(|k| {
            let t = a0 + k as f64 * std::f64::consts::FRAC_PI_2;
            ring_patch(arc(a, t), arc(b, t), length)
        })
        .collect();
    let interfaces = (0..4)
        .map(|k| Interface {
            a: pf(k, 1, true),
            b: pf((k + 1) % 4, 1, false),
        })
        .collect();
    let mut bnd = BTreeMap::new();
    bnd.insert("inner".into(), (0..4).map(|k| pf(k, 0, false)).collect());
    bnd.insert("outer".into(), (0..4).map(|k| pf(k, 0, true)).collect());
    bnd.insert("inlet".into(), (0..4).map(|k| pf(k, 2, false)).collect());
    bnd.insert("outlet".into(), (0..4).map(|k| pf(k, 2, true)).collect());
    Multipatch::new(patches, interfaces, bnd, 1e-12).expect("the ring tube matches")
}

/// [`ring_tube`] refined to `nr` × `nt` × `nz` quadratic elements per patch (the built-in
/// mesh of the artery's cases and checks).
pub fn ring_tube_mesh(a: f64, b: f64, length: f64, nr: usize, nt: usize, nz: usize) -> Multipatch {
    ring_tube(a, b, length)
        .refined_with(|_| ([2, 2, 2], [nr, nt, nz]))
        .expect("uniform refinement of the ring tube")
}

/// The O-grid pipe ([`ogrid_cylinder`] with a core of 0.45 × `radius`, no wall) refined to
/// `m` × `m` × `nz` quadratic elements per patch (the built-in mesh of the fluid's cases and
/// checks).
pub fn ogrid_pipe(radius: f64, length: f64, m: usize, nz: usize) -> Multipatch {
    ogrid_cylinder(radius, length, 0.45, None)
        .refined_with(|_| ([2, 2, 2], [m, m, nz]))
        .expect("uniform refinement of the O-grid pipe")
}

/// An O-grid cylinder r ≤ `radius`, 0 ≤ z ≤ `length` without polar degeneracy: a core patch
/// over the square of half-width `core` × `radius` (patch 0; u = x, v = y, w = z) and four ring
/// patches out to the circle (1–4; u radial, v around). With `wall` = Some(t) four more ring
/// patches (5–8) carry a wall `radius` ≤ r ≤ `radius` + t, sharing their control points with
/// the lumen on r = `radius`. Degrees (1–2, 2, 1); refine with [`Multipatch::refined`].
///
/// Boundaries: `inlet`, `outlet` (all patches of the lumen), `lumen` (r = `radius`: the lumen's
/// outer surface, the fluid–solid interface when there is a wall), and with a wall
/// `wall_inlet`, `wall_outlet`, `outer`. Regions `lumen` (0–4) and, with a wall, `wall` (5–8).
///
/// # Panics
/// If `core` is not in (0, 1/√2) (the square must lie inside the circle).
pub fn ogrid_cylinder(radius: f64, length: f64, core: f64, wall: Option<f64>) -> Multipatch {
    assert!(
        core > 0.0 && core < std::f64::consts::FRAC_1_SQRT_2,
        "core half-width ratio {core} must lie in (0, 1/√2)"
    );
    let s = core * radius;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    // Core: tensor product of the segment [−s, s] parametrized like the square's sides.
    let seg = NurbsCurve::<1>::new(
        KnotVector::uniform(2, 1),
        vec![[-s], [0.0], [s]],
        vec![1.0, h, 1.0],
    )
    .expect("valid");
    let lin = KnotVector::uniform(1, 1);
    let mut pts = Vec::new();
    let mut ws = Vec::new();
    for z in [0.0, length] {
        for (y, wy) in seg.points().iter().zip(seg.weights()) {
            for (x, wx) in seg.points().iter().zip(seg.weights()) {
                pts.push([x[0], y[0], z]);
                ws.push(wx * wy);
            }
        }
    }
    let core_patch = NurbsVolume::new([seg.knots().clone(), seg.knots().clone(), lin], pts, ws)
        .expect("valid core");
    let a0 = -std::f64::consts::FRAC_PI_4;
    let angle = |k: usize| a0 + k as f64 * std::f64::consts::FRAC_PI_2;
    let mut patches = vec![core_patch];
    for k in 0..4 {
        patches.push(ring_patch(
            square_side(s, angle(k)),
            arc(radius, angle(k)),
            length,
        ));
    }
    // The core's faces facing angles 0, π/2, π, 3π/2: u1, v1, u0, v0.
    let core_faces = [
        pf(0, 0, true),
        pf(0, 1, true),
        pf(0, 0, false),
        pf(0, 1, false),
    ];
    let mut interfaces = Vec::new();
    for k in 0..4 {
        interfaces.push(Interface {
            a: core_faces[k],
            b: pf(1 + k, 0, false),
        });
        interfaces.push(Interface {
            a: pf(1 + k, 1, true),
            b: pf(1 + (k + 1) % 4, 1, false),
        });
    }
    let mut bnd = BTreeMap::new();
    bnd.insert("inlet".into(), (0..5).map(|k| pf(k, 2, false)).collect());
    bnd.insert("outlet".into(), (0..5).map(|k| pf(k, 2, true)).collect());
    bnd.insert("lumen".into(), (1..5).map(|k| pf(k, 0, true)).collect());
    let mut regions = vec![("lumen", (0..5).collect::<Vec<_>>())];
    if let Some(t) = wall {
        for k in 0..4 {
            patches.push(ring_patch(
                arc(radius, angle(k)),
                arc(radius + t, angle(k)),
                length,
            ));
            interfaces.push(Interface {
                a: pf(1 + k, 0, true),
                b: pf(5 + k, 0, false),
            });
            interfaces.push(Interface {
                a: pf(5 + k, 1, true),
                b: pf(5 + (k + 1) % 4, 1, false),
            });
        }
        bnd.insert(
            "wall_inlet".into(),
            (5..9).map(|k| pf(k, 2, false)).collect(),
        );
        bnd.insert(
            "wall_outlet".into(),
            (5..9).map(|k| pf(k, 2, true)).collect(),
        );
        bnd.insert("outer".into(), (5..9).map(|k| pf(k, 0, true)).collect());
        regions.push(("wall", (5..9).collect()));
    }
    let mut mp = Multipatch::new(patches, interfaces, bnd, 1e-12).expect("the O-grid matches");
    for (name, p) in regions {
        mp = mp.with_region(name, p);
    }
    mp
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(n: usize) -> impl Iterator<Item = [f64; 3]> {
        (0..n).map(|k| {
            let k = k as f64;
            [
                (k * 0.618_033_988_749_895).fract(),
                (k * 0.754_877_666_246_693).fract(),
                (k * 0.569_840_290_998_053).fract(),
            ]
        })
    }

    #[test]
    fn ring_tube_numbering_merges_the_seams() {
        let t = ring_tube(0.5, 1.0, 2.0);
        // 4 patches × (2 × 3 × 2) control points, 4 seams × (2 × 2) shared.
        assert_eq!(t.num_global(), 4 * 12 - 4 * 4);
        let r = t.refined(2, 3).unwrap();
        // Per patch 5 (radial) × 5 (around) × 5 (axial); seams share 5 × 5.
        assert_eq!(r.num_global(), 4 * 5 * 5 * 5 - 4 * 25);
        assert_eq!(r.num_elements(), 4 * 27);
        assert_eq!(r.boundary_nodes("inner").unwrap().len(), 4 * 5 * 5 - 4 * 5);
        assert!(matches!(
            r.boundary("nowhere"),
            Err(IgaError::Boundary { .. })
        ));
    }

    #[test]
    fn ogrid_cylinder_fills_the_disc_exactly() {
        let (radius, length) = (1.3, 4.0);
        let c = ogrid_cylinder(radius, length, 0.45, Some(0.2))
            .refined(2, 2)
            .unwrap();
        // Radius of the lumen surface and of the outer wall.
        for (faces, r) in [("lumen", radius), ("outer", radius + 0.2)] {
            for f in c.boundary(faces).unwrap() {
                let p = &c.patches()[f.patch];
                let mut e = p.workspace();
                for xi in samples(200) {
                    let mut xi = xi;
                    xi[f.face.dir] = if f.face.upper { 1.0 } else { 0.0 };
                    let (x, _) = p.eval(xi, &mut e);
                    let got = x[0].hypot(x[1]);
                    assert!((got - r).abs() < 1e-13, "{faces}: {got} vs {r}");
                }
            }
        }
        // Volume of the lumen and the wall by Gauss quadrature of det J.
        let g = crate::quadrature::GaussLegendre::new(4);
        let vol = |patches: &[usize]| -> f64 {
            let mut v = 0.0;
            for &pi in patches {
                let p = &c.patches()[pi];
                let mut e = p.workspace();
                let spans: Vec<Vec<(f64, f64)>> = (0..3)
                    .map(|d| p.knots()[d].elements().map(|(_, a, b)| (a, b)).collect())
                    .collect();
                let (mut nodes, mut weights) = (vec![0.0; 4], vec![0.0; 4]);
                for &(a0, b0) in &spans[0] {
                    for &(a1, b1) in &spans[1] {
                        for &(a2, b2) in &spans[2] {
                            let mut q = [[0.0; 4]; 3];
                            let mut qw = [[0.0; 4]; 3];
                            for (d, (a, b)) in
                                [(a0, b0), (a1, b1), (a2, b2)].into_iter().enumerate()
                            {
                                g.map_into(a, b, &mut nodes, &mut weights);
                                q[d].copy_from_slice(&nodes);
                                qw[d].copy_from_slice(&weights);
                            }
                            for i in 0..4 {
                                for j in 0..4 {
                                    for k in 0..4 {
                                        let (_, jac) = p.eval([q[0][i], q[1][j], q[2][k]], &mut e);
                                        let det = jac[0][0]
                                            * (jac[1][1] * jac[2][2] - jac[1][2] * jac[2][1])
                                            - jac[0][1]
                                                * (jac[1][0] * jac[2][2] - jac[1][2] * jac[2][0])
                                            + jac[0][2]
                                                * (jac[1][0] * jac[2][1] - jac[1][1] * jac[2][0]);
                                        assert!(det > 0.0, "patch {pi}: det {det}");
                                        v += det * qw[0][i] * qw[1][j] * qw[2][k];
                                    }
                                }
                            }
                        }
                    }
                }
            }
            v
        };
        let pi = std::f64::consts::PI;
        let lumen = vol(&c.regions()["lumen"]);
        let wall = vol(&c.regions()["wall"]);
        // The rational maps are not polynomial: 4-point Gauss is accurate to ~1e-6 here.
        assert!(
            (lumen / (pi * radius * radius * length) - 1.0).abs() < 1e-6,
            "{lumen}"
        );
        let exact = pi * ((radius + 0.2).powi(2) - radius * radius) * length;
        assert!((wall / exact - 1.0).abs() < 1e-6, "{wall}");
    }

    #[test]
    fn boundary_surfaces_lie_on_the_boundary() {
        let c = ogrid_cylinder(0.7, 2.0, 0.45, None).refined(2, 2).unwrap();
        let (surfaces, numbering) = c.boundary_surfaces("lumen").unwrap();
        assert_eq!(surfaces.len(), 4);
        let (x, _) = c.global_points();
        for (s, g) in surfaces.iter().zip(&numbering) {
            // Control points are those of the global numbering …
            for (p, &i) in s.points().iter().zip(g) {
                assert!(
                    (0..3).all(|d| (p[d] - x[i][d]).abs() < 1e-14),
                    "{p:?} {:?}",
                    x[i]
                );
            }
            // … and the surface lies on the cylinder r = 0.7.
            let (ku, kv) = s.knot_vectors();
            let mut e = s.workspace(0);
            for k in 0..20 {
                let t = (k as f64 + 0.5) / 20.0;
                let u = ku.domain().0 + t * (ku.domain().1 - ku.domain().0);
                let v = kv.domain().0 + (1.0 - t) * (kv.domain().1 - kv.domain().0);
                let y = s.point_with(u, v, &mut e);
                assert!((y[0].hypot(y[1]) - 0.7).abs() < 1e-13, "{y:?}");
            }
        }
    }

    #[test]
    fn mismatched_interfaces_are_reported() {
        let t = ring_tube(0.5, 1.0, 2.0);
        let mut patches = t.patches().to_vec();
        // Move one seam point of patch 2.
        let mut pts = patches[2].points().to_vec();
        let n = patches[2].num_basis();
        pts[local_index([0, n[1] - 1, 0], n)][0] += 0.01;
        patches[2] = patches[2].with_points(pts).unwrap();
        let err =
            Multipatch::new(patches, t.interfaces().to_vec(), BTreeMap::new(), 1e-12).unwrap_err();
        match err {
            IgaError::Interface {
                patch_a, patch_b, ..
            } => assert_eq!((patch_a, patch_b), (2, 3)),
            e => panic!("{e}"),
        }
        // Different refinements of neighbours do not match either.
        let fine = t.patches()[1].subdivide(2, 2);
        let mut patches = t.patches().to_vec();
        patches[1] = fine;
        let err =
            Multipatch::new(patches, t.interfaces().to_vec(), BTreeMap::new(), 1e-12).unwrap_err();
        assert!(err.to_string().contains("control points against"), "{err}");
    }
}
