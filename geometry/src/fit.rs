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

impl TriMesh {
    /// Reads a surface by its extension: `.stl` ([`read_stl`](Self::read_stl)), `.vtk` or
    /// `.vtp` ([`read_vtk`](Self::read_vtk)).
    ///
    /// # Errors
    /// As those; `image.file` for another extension.
    pub fn read(path: &Path, units: &str) -> Result<Self, GeometryError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("stl") => Self::read_stl(path, units),
            Some("vtk" | "vtp") => Self::read_vtk(path, units),
            _ => Err(GeometryError::param(
                "image.file",
                format!("{}: give an .stl, .vtk or .vtp surface", path.display()),
            )),
        }
    }

    /// Reads the polygons and triangle strips of VTK PolyData (legacy or XML, one or more
    /// pieces) in `units`, splitting each polygon into a fan of triangles and each strip into
    /// its triangles, and welding coincident vertices. Vertices and lines are ignored.
    ///
    /// # Errors
    /// [`GeometryError::Io`] for a file that cannot be read or is not PolyData with polygons.
    pub fn read_vtk(path: &Path, units: &str) -> Result<Self, GeometryError> {
        use vtkio::model::DataSet;
        let scale = unit_scale(units)?;
        let io = |detail: String| GeometryError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other(detail),
        };
        let mut vtk = vtkio::Vtk::import(path).map_err(|e| io(e.to_string()))?;
        vtk.load_all_pieces().map_err(|e| io(e.to_string()))?;
        let DataSet::PolyData { pieces, .. } = vtk.data else {
            return Err(io("not VTK PolyData (a surface)".into()));
        };
        let mut vertices: Vec<[f64; 3]> = Vec::new();
        let mut triangles = Vec::new();
        for piece in pieces {
            let p = piece
                .into_loaded_piece_data(None)
                .map_err(|e| io(e.to_string()))?;
            let off = vertices.len();
            let xyz: Vec<f64> = p
                .points
                .cast_into()
                .ok_or_else(|| io("points are not numbers".into()))?;
            vertices.extend(
                xyz.chunks_exact(3)
                    .map(|c| [c[0] * scale, c[1] * scale, c[2] * scale]),
            );
            // Each cell of a VertexNumbers as a slice of point indices.
            let cells = |v: vtkio::model::VertexNumbers| -> Vec<Vec<u64>> {
                let (conn, offsets) = v.into_xml();
                let mut start = 0usize;
                let mut out = Vec::new();
                for end in offsets {
                    let end = end as usize;
                    if end == 0 {
                        continue; // a leading zero
                    }
                    out.push(conn[start..end].to_vec());
                    start = end;
                }
                out
            };
            // Polygons as fans, triangle strips as alternating triangles (either may hold
            // the surface; vmtk writes polygons, some filters strips).
            for cell in p.polys.map(cells).unwrap_or_default() {
                for k in 1..cell.len().saturating_sub(1) {
                    triangles.push([cell[0], cell[k], cell[k + 1]].map(|i| off + i as usize));
                }
            }
            for strip in p.strips.map(cells).unwrap_or_default() {
                for k in 0..strip.len().saturating_sub(2) {
                    let t = if k % 2 == 0 {
                        [strip[k], strip[k + 1], strip[k + 2]]
                    } else {
                        [strip[k + 1], strip[k], strip[k + 2]]
                    };
                    triangles.push(t.map(|i| off + i as usize));
                }
            }
        }
        if let Some(bad) = triangles.iter().flatten().find(|&&i| i >= vertices.len()) {
            return Err(io(format!(
                "a polygon names point {bad} of {}",
                vertices.len()
            )));
        }
        Ok(Self {
            vertices,
            triangles,
        }
        .welded())
    }

    /// Writes legacy ASCII VTK PolyData (cm): the format vmtk reads and writes.
    ///
    /// # Errors
    /// [`GeometryError::Io`].
    pub fn write_vtk(&self, path: &Path) -> Result<(), GeometryError> {
        use vtkio::model::{ByteOrder, DataSet, PolyDataPiece, Version, VertexNumbers, Vtk};
        let vtk = Vtk {
            version: Version::new_legacy(4, 2),
            title: "valsalva lumen surface (cm)".into(),
            byte_order: ByteOrder::BigEndian,
            file_path: None,
            data: DataSet::inline(PolyDataPiece {
                points: self
                    .vertices
                    .iter()
                    .flatten()
                    .copied()
                    .collect::<Vec<f64>>()
                    .into(),
                polys: Some(VertexNumbers::Legacy {
                    num_cells: self.triangles.len() as u32,
                    vertices: self
                        .triangles
                        .iter()
                        .flat_map(|t| [3, t[0] as u32, t[1] as u32, t[2] as u32])
                        .collect(),
                }),
                ..Default::default()
            }),
        };
        vtk.export_ascii(path).map_err(|e| GeometryError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other(e.to_string()),
        })
    }

    /// Reads a binary or ASCII STL in `units` (`cm`, `mm`, `m`), welding coincident vertices.
    ///
    /// # Errors
    /// [`GeometryError::Io`] for a file that cannot be read or parsed; `image.units` for an
    /// unknown unit.
    pub fn read_stl(path: &Path, units: &str) -> Result<Self, GeometryError> {
        let scale = unit_scale(units)?;
        let io = |source| GeometryError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut f = std::fs::File::open(path).map_err(io)?;
        let m = stl_io::read_stl(&mut f).map_err(io)?;
        let vertices = m
            .vertices
            .iter()
            .map(|v| [0, 1, 2].map(|c| f64::from(v[c]) * scale))
            .collect();
        let triangles = m.faces.iter().map(|t| t.vertices).collect();
        Ok(Self {
            vertices,
            triangles,
        }
        .welded())
    }

    /// The surface `s` triangulated on an n × n grid of its parameters (welded), e.g. to
    /// write a root as an STL.
    pub fn from_surface(s: &NurbsSurface<3>, n: usize) -> Self {
        let tris = crate::export::surface_triangles(s, n);
        let mut vertices = Vec::with_capacity(3 * tris.len());
        let mut triangles = Vec::with_capacity(tris.len());
        for t in &tris {
            let k = vertices.len();
            for v in &t.vertices {
                vertices.push([0, 1, 2].map(|c| f64::from(v[c])));
            }
            triangles.push([k, k + 1, k + 2]);
        }
        Self {
            vertices,
            triangles,
        }
        .welded()
    }

    /// Writes a binary STL (cm).
    ///
    /// # Errors
    /// [`GeometryError::Io`].
    pub fn write_stl(&self, path: &Path) -> Result<(), GeometryError> {
        use stl_io::{Normal, Triangle, Vertex};
        let tris: Vec<Triangle> = self
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i]);
                let n = cross(&sub(&b, &a), &sub(&c, &a));
                let l = norm(&n).max(f64::MIN_POSITIVE);
                Triangle {
                    normal: Normal::new(n.map(|x| (x / l) as f32)),
                    vertices: [a, b, c].map(|p| Vertex::new(p.map(|x| x as f32))),
                }
            })
            .collect();
        let io = |source| GeometryError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut f = std::fs::File::create(path).map_err(io)?;
        stl_io::write_stl(&mut f, tris.iter()).map_err(io)
    }

    /// The same surface with vertices closer than 1e-7 of the bounding-box diagonal merged.
    pub fn welded(self) -> Self {
        let (lo, hi) = self.bounds();
        let tol = 1e-7 * norm(&sub(&hi, &lo)).max(f64::MIN_POSITIVE);
        let mut index = HashMap::new();
        let mut vertices = Vec::new();
        let map: Vec<usize> = self
            .vertices
            .iter()
            .map(|p| {
                let key = p.map(|x| (x / tol).round() as i64);
                *index.entry(key).or_insert_with(|| {
                    vertices.push(*p);
                    vertices.len() - 1
                })
            })
            .collect();
        let triangles = self.triangles.iter().map(|t| t.map(|i| map[i])).collect();
        Self {
            vertices,
            triangles,
        }
    }

    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.vertices {
            for c in 0..3 {
                lo[c] = lo[c].min(p[c]);
                hi[c] = hi[c].max(p[c]);
            }
        }
        (lo, hi)
    }

    fn area_normal(&self, t: &[usize; 3]) -> [f64; 3] {
        let [a, b, c] = t.map(|i| self.vertices[i]);
        cross(&sub(&b, &a), &sub(&c, &a)).map(|x| 0.5 * x)
    }

    /// Edges (sorted vertex pairs) → the triangles that have them.
    fn edges(&self) -> HashMap<(usize, usize), Vec<usize>> {
        let mut e: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
        for (k, t) in self.triangles.iter().enumerate() {
            for s in 0..3 {
                let (a, b) = (t[s], t[(s + 1) % 3]);
                e.entry((a.min(b), a.max(b))).or_default().push(k);
            }
        }
        e
    }

    /// The boundary loops (edges of one triangle), as vertex lists.
    fn boundary_loops(&self) -> Vec<Vec<usize>> {
        let mut next: HashMap<usize, Vec<usize>> = HashMap::new();
        for ((a, b), ts) in self.edges() {
            if ts.len() == 1 {
                next.entry(a).or_default().push(b);
                next.entry(b).or_default().push(a);
            }
        }
        let mut seen = std::collections::HashSet::new();
        let mut loops = Vec::new();
        let mut starts: Vec<usize> = next.keys().copied().collect();
        starts.sort_unstable();
        for s in starts {
            if !seen.insert(s) {
                continue;
            }
            let mut lp = vec![s];
            let mut stack = vec![s];
            while let Some(v) = stack.pop() {
                for &w in &next[&v] {
                    if seen.insert(w) {
                        lp.push(w);
                        stack.push(w);
                    }
                }
            }
            loops.push(lp);
        }
        loops
    }

    /// Checks the surface and repairs what can be repaired (see the module's documentation);
    /// returns the repairs made and the axis frame (origin at the centroid).
    ///
    /// # Errors
    /// `image` naming the defect and where it is.
    pub fn prepare(
        &mut self,
        axis: Option<[[f64; 3]; 2]>,
    ) -> Result<(Vec<String>, Frame), GeometryError> {
        let mut repairs = Vec::new();
        if self.triangles.is_empty() {
            return Err(bad("the surface has no triangles".into()));
        }
        let (lo, hi) = self.bounds();
        let size = norm(&sub(&hi, &lo));
        let before = self.triangles.len();
        let tiny = 1e-14 * size * size;
        let verts = &self.vertices;
        self.triangles.retain(|t| {
            let [a, b, c] = t.map(|i| verts[i]);
            t[0] != t[1]
                && t[1] != t[2]
                && t[0] != t[2]
                && norm(&cross(&sub(&b, &a), &sub(&c, &a))) > tiny
        });
        if self.triangles.len() < before {
            repairs.push(format!(
                "dropped {} degenerate triangles",
                before - self.triangles.len()
            ));
        }
        // Manifold: no edge of more than two triangles.
        let edges = self.edges();
        if let Some(((a, b), ts)) = edges.iter().find(|(_, ts)| ts.len() > 2) {
            let m: [f64; 3] =
                std::array::from_fn(|c| 0.5 * (self.vertices[*a][c] + self.vertices[*b][c]));
            return Err(bad(format!(
                "non-manifold surface: the edge at {m:.4?} belongs to {} triangles",
                ts.len()
            )));
        }
        // Consistent orientation, by a walk over the triangles' neighbours.
        let n = self.triangles.len();
        let mut flip = vec![None::<bool>; n];
        let mut flipped = 0;
        for seed in 0..n {
            if flip[seed].is_some() {
                continue;
            }
            flip[seed] = Some(false);
            let mut stack = vec![seed];
            while let Some(k) = stack.pop() {
                let t = self.oriented(k, flip[k].expect("set"));
                for s in 0..3 {
                    let (a, b) = (t[s], t[(s + 1) % 3]);
                    for &m in &edges[&(a.min(b), a.max(b))] {
                        if m == k {
                            continue;
                        }
                        // The neighbour must traverse the edge b → a.
                        let tm = self.triangles[m];
                        let same = (0..3).any(|r| tm[r] == a && tm[(r + 1) % 3] == b);
                        match flip[m] {
                            None => {
                                flip[m] = Some(same);
                                flipped += usize::from(same);
                                stack.push(m);
                            }
                            Some(f) if f != same => {
                                let p = self.vertices[a];
                                return Err(bad(format!(
                                    "the surface cannot be oriented (a Möbius-like fold) near {p:.4?}"
                                )));
                            }
                            Some(_) => {}
                        }
                    }
                }
            }
        }
        if flipped > 0 {
            for (k, f) in flip.iter().enumerate() {
                if *f == Some(true) {
                    self.triangles[k].swap(1, 2);
                }
            }
            repairs.push(format!(
                "reoriented {flipped} triangles to agree with their neighbours"
            ));
        }
        // Two open ends; a capped surface loses its caps (found with the principal axis).
        let mut loops = self.boundary_loops();
        if loops.is_empty() {
            let removed = self.remove_caps(&self.frame(axis, None)?);
            repairs.push(format!("removed {removed} triangles of flat end caps"));
        }
        // Only vertices of the remaining triangles are the surface (caps' and degenerate
        // triangles' vertices would pull the fit and bias the units check).
        let dropped = self.compact();
        if dropped > 0 {
            repairs.push(format!("dropped {dropped} vertices no triangle uses"));
            loops = self.boundary_loops();
        }
        if loops.len() != 2 {
            let holes: Vec<String> = loops
                .iter()
                .map(|l| format!("{:.3?}", self.vertices[l[0]]))
                .collect();
            return Err(bad(format!(
                "open surface: {} boundary loops where a tube has its two ends (loops at {})",
                loops.len(),
                holes.join(", ")
            )));
        }
        // The axis frame: through the rims' centroids unless given.
        let rims: Vec<[f64; 3]> = loops
            .iter()
            .map(|l| {
                std::array::from_fn(|d| {
                    l.iter().map(|&i| self.vertices[i][d]).sum::<f64>() / l.len() as f64
                })
            })
            .collect();
        let frame = self.frame(axis, Some([rims[0], rims[1]]))?;
        // Outward normals.
        let mut outward = 0.0;
        for t in &self.triangles {
            let an = self.area_normal(t);
            let c: [f64; 3] =
                std::array::from_fn(|d| t.iter().map(|&i| self.vertices[i][d]).sum::<f64>() / 3.0);
            let y = frame.local(&c);
            let radial = frame.world(&[y[0], y[1], 0.0]);
            let radial = sub(&radial, &frame.origin);
            outward += dot(&an, &radial);
        }
        if outward < 0.0 {
            self.triangles.iter_mut().for_each(|t| t.swap(1, 2));
            repairs.push("the normals pointed into the lumen: turned outward".into());
        }
        // Units: an aortic root's radius.
        let mean_r = self
            .vertices
            .iter()
            .map(|p| {
                let y = frame.local(p);
                y[0].hypot(y[1])
            })
            .sum::<f64>()
            / self.vertices.len() as f64;
        if !(0.3..=3.0).contains(&mean_r) {
            let hint = if mean_r > 3.0 {
                format!(
                    "is the file in mm (units = \"mm\" gives {:.3} cm) or m?",
                    mean_r / 10.0
                )
            } else {
                format!(
                    "is the file in m (units = \"m\" gives {:.3} cm)?",
                    mean_r * 100.0
                )
            };
            return Err(GeometryError::param(
                "image.units",
                format!(
                    "the mean lumen radius is {mean_r:.4} cm, not an aortic root's (0.3–3 cm): {hint}"
                ),
            ));
        }
        Ok((repairs, frame))
    }

    /// The principal direction of the weighted points `cents` about `c`.
    fn principal_direction(&self, cents: &[([f64; 3], f64)], c: &[f64; 3]) -> [f64; 3] {
        let mut cov = [[0.0; 3]; 3];
        for (x, a) in cents {
            let y = sub(x, c);
            for i in 0..3 {
                for j in 0..3 {
                    cov[i][j] += a * y[i] * y[j];
                }
            }
        }
        let mut v = [1.0, 0.7, 0.3];
        for _ in 0..200 {
            let w: [f64; 3] = std::array::from_fn(|i| dot(&cov[i], &v));
            let l = norm(&w);
            v = w.map(|x| x / l);
        }
        v
    }

    /// Drops the vertices no triangle uses (the others keep their order), renumbering the
    /// triangles; returns how many.
    fn compact(&mut self) -> usize {
        let mut used = vec![false; self.vertices.len()];
        self.triangles
            .iter()
            .flatten()
            .for_each(|&i| used[i] = true);
        let mut map = vec![usize::MAX; self.vertices.len()];
        let mut vertices = Vec::with_capacity(self.vertices.len());
        for (i, x) in self.vertices.iter().enumerate() {
            if used[i] {
                map[i] = vertices.len();
                vertices.push(*x);
            }
        }
        self.triangles
            .iter_mut()
            .flatten()
            .for_each(|i| *i = map[*i]);
        let dropped = self.vertices.len() - vertices.len();
        self.vertices = vertices;
        dropped
    }

    fn oriented(&self, k: usize, flip: bool) -> [usize; 3] {
        let t = self.triangles[k];
        if flip { [t[0], t[2], t[1]] } else { t }
    }

    /// Removes the triangles of flat caps: normal within 25° of the axis, within 2 % of the
    /// length of an end.
    fn remove_caps(&mut self, frame: &Frame) -> usize {
        let z: Vec<f64> = self.vertices.iter().map(|p| frame.local(p)[2]).collect();
        let (z0, z1) = z
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let tol = 0.02 * (z1 - z0);
        let before = self.triangles.len();
        let axis = frame.axes[2];
        let keep: Vec<bool> = self
            .triangles
            .iter()
            .map(|t| {
                let an = self.area_normal(t);
                let c = dot(&an, &axis).abs() / norm(&an);
                let zc = t.iter().map(|&i| z[i]).sum::<f64>() / 3.0;
                !(c > 25f64.to_radians().cos() && (zc - z0 < tol || z1 - zc < tol))
            })
            .collect();
        let mut k = 0;
        self.triangles.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        before - self.triangles.len()
    }

    /// The axis frame: given; else through the rims' centroids `rims`; else the principal
    /// direction of the triangle centroids (power iteration on their covariance). Computed
    /// axes point from the end nearer the widest part to the other.
    fn frame(
        &self,
        axis: Option<[[f64; 3]; 2]>,
        rims: Option<[[f64; 3]; 2]>,
    ) -> Result<Frame, GeometryError> {
        let mut area = 0.0;
        let mut c = [0.0; 3];
        let cents: Vec<([f64; 3], f64)> = self
            .triangles
            .iter()
            .map(|t| {
                let a = norm(&self.area_normal(t));
                let x: [f64; 3] = std::array::from_fn(|d| {
                    t.iter().map(|&i| self.vertices[i][d]).sum::<f64>() / 3.0
                });
                (x, a)
            })
            .collect();
        for (x, a) in &cents {
            area += a;
            for d in 0..3 {
                c[d] += a * x[d];
            }
        }
        let c = c.map(|v| v / area);
        let e3 = if let Some([p, q]) = axis {
            let d = sub(&q, &p);
            let l = norm(&d);
            if !(l > 0.0 && l.is_finite()) {
                return Err(GeometryError::param(
                    "image.axis",
                    "the two axis points must differ".into(),
                ));
            }
            d.map(|v| v / l)
        } else {
            let mut v = if let Some([p, q]) = rims {
                let d = sub(&q, &p);
                d.map(|x| x / norm(&d))
            } else {
                self.principal_direction(&cents, &c)
            };
            // From the end nearer the widest part (the sinuses, next to the annulus) to the
            // other.
            let zr: Vec<(f64, f64)> = self
                .vertices
                .iter()
                .map(|x| {
                    let y = sub(x, &c);
                    let z = dot(&y, &v);
                    (z, norm(&std::array::from_fn(|d| y[d] - z * v[d])))
                })
                .collect();
            let (z0, z1) = zr
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (z, _)| {
                    (a.min(*z), b.max(*z))
                });
            let mut by_r: Vec<&(f64, f64)> = zr.iter().collect();
            by_r.sort_by(|a, b| b.1.total_cmp(&a.1));
            let top = &by_r[..by_r.len().div_ceil(100)];
            let z_wide = top.iter().map(|(z, _)| z).sum::<f64>() / top.len() as f64;
            if z1 - z_wide < z_wide - z0 {
                v = v.map(|x| -x);
            }
            v
        };
        let helper = if e3[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let e1 = {
            let w = cross(&helper, &e3);
            let w = cross(&e3, &w);
            let l = norm(&w);
            w.map(|x| x / l)
        };
        let e2 = cross(&e3, &e1);
        // The axis passes through the given line's or the rims' first point.
        let origin = match (axis, rims) {
            (Some([p, _]), _) | (None, Some([p, _])) => p,
            (None, None) => c,
        };
        Ok(Frame {
            origin,
            axes: [e1, e2, e3],
        })
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::root::{Root, RootParams};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// The default root as a dense triangulation (the lumen surface on a 240 × 200 grid).
    fn root_mesh() -> (Root, TriMesh) {
        let root = Root::new(RootParams::default()).unwrap();
        let s = root.lumen_surface(72, 60).unwrap();
        (root, TriMesh::from_surface(&s, 240))
    }

    /// Area-weighted vertex normals.
    fn vertex_normals(m: &TriMesh) -> Vec<[f64; 3]> {
        let mut n = vec![[0.0; 3]; m.vertices.len()];
        for t in &m.triangles {
            let an = m.area_normal(t);
            for &i in t {
                for c in 0..3 {
                    n[i][c] += an[c];
                }
            }
        }
        n.iter().map(|v| v.map(|x| x / norm(v))).collect()
    }

    /// Largest |r − r_root(θ, z)| of the fitted surface (in the root's frame) on a grid.
    fn deviation(root: &Root, fit: &Fit) -> f64 {
        let mut e = fit.surface.workspace(0);
        let mut worst = 0.0f64;
        for i in 0..=200 {
            for j in 0..=100 {
                let y = fit
                    .surface
                    .point_with(i as f64 / 200.0, j as f64 / 100.0, &mut e);
                let x = fit.frame.world(&y);
                worst = worst.max((x[0].hypot(x[1]) - root.radius(x[1].atan2(x[0]), x[2])).abs());
            }
        }
        worst
    }

    /// The issue's test: the default root as a dense STL with Gaussian noise (σ = 0.01 cm) along
    /// the normal is fitted back with RMS distance ≤ 0.015 cm and a surface within 0.02 cm of
    /// the original everywhere; the axis is found, and the frame is the root's.
    #[test]
    fn a_noisy_stl_of_the_default_root_is_fitted_back() {
        let (root, mut mesh) = root_mesh();
        let normals = vertex_normals(&mesh);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.01).unwrap();
        for (x, n) in mesh.vertices.iter_mut().zip(&normals) {
            let d = noise.sample(&mut rng);
            for c in 0..3 {
                x[c] += d * n[c];
            }
        }
        let dir = std::env::temp_dir().join(format!("valsalva-fit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("root.stl");
        mesh.write_stl(&path).unwrap();
        let fit = fit_file(&path, [36, 30], &FitParams::default()).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let dev = deviation(&root, &fit);
        eprintln!(
            "fit of {} points: rms {:.4} cm, max {:.4} cm; deviation from the root {dev:.4} cm; frame {:?}; repairs {:?}",
            fit.points, fit.rms, fit.max, fit.frame, fit.repairs
        );
        assert!(fit.rms <= 0.015, "rms {}", fit.rms);
        assert!(dev <= 0.02, "deviation {dev}");
        assert!(fit.points > 40_000);
        // The axis is the z axis, pointing from the annulus end; z = 0 at the annulus.
        assert!(fit.frame.axes[2][2] > 1.0 - 1e-4, "{:?}", fit.frame);
        assert!(fit.frame.origin[2].abs() < 1e-3, "{:?}", fit.frame);
        assert!(fit.repairs.is_empty(), "{:?}", fit.repairs);
    }

    /// A VTK PolyData file (legacy ASCII, as vmtk writes it) reads back as the same surface as
    /// the STL of it, and fits alike.
    #[test]
    fn vtk_polydata_reads_like_the_stl() {
        let (_, mesh) = root_mesh();
        let dir = std::env::temp_dir().join(format!("valsalva-vtk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        mesh.write_vtk(&dir.join("root.vtk")).unwrap();
        mesh.write_stl(&dir.join("root.stl")).unwrap();
        let a = TriMesh::read(&dir.join("root.vtk"), "cm").unwrap();
        let b = TriMesh::read(&dir.join("root.stl"), "cm").unwrap();
        assert_eq!(a.triangles.len(), b.triangles.len());
        assert_eq!(a.vertices.len(), b.vertices.len());
        let p = FitParams::default();
        let fa = fit_file(&dir.join("root.vtk"), [36, 30], &p).unwrap();
        let fb = fit_file(&dir.join("root.stl"), [36, 30], &p).unwrap();
        assert!((fa.rms - fb.rms).abs() < 1e-6, "{} vs {}", fa.rms, fb.rms);
        let e = TriMesh::read(&dir.join("root.obj"), "cm")
            .unwrap_err()
            .to_string();
        assert!(e.contains("image.file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Without noise the fit's distances are the 36 × 30 surface's approximation error of the
    /// C¹ root, and they fall with refinement.
    #[test]
    fn the_fit_converges_without_noise() {
        let (_, mut mesh) = root_mesh();
        let (repairs, frame) = mesh.prepare(None).unwrap();
        let err = |n: [usize; 2]| {
            fit(&mesh, &frame, n, &FitParams::default(), repairs.clone())
                .unwrap()
                .max
        };
        let (a, b) = (err([18, 15]), err([36, 30]));
        eprintln!("max distance {a:.3e} → {b:.3e}");
        assert!(a / b > 2.5, "{a} → {b}");
        assert!(b < 5e-3, "{b}");
    }

    fn refusal(mut m: TriMesh) -> String {
        match m.prepare(None) {
            Err(GeometryError::Parameter { field, detail }) => format!("{field}: {detail}"),
            other => panic!("{other:?}"),
        }
    }

    /// Open, non-manifold and wrongly scaled surfaces are refused with the cause; inverted
    /// and capped ones repaired, and the repairs reported.
    #[test]
    fn bad_surfaces_are_refused_or_repaired() {
        let (_, mesh) = root_mesh();
        // A hole in the middle of the wall.
        let mut holed = mesh.clone();
        let mid = 2 * (120 * 240 + 120); // cell (120, 120) of the 240 × 240 grid
        holed.triangles.drain(mid..mid + 6);
        let e = refusal(holed);
        assert!(e.contains("open surface: 3 boundary loops"), "{e}");
        // A fin: a third triangle on an edge.
        let mut fin = mesh.clone();
        let t = fin.triangles[10];
        fin.vertices.push([5.0, 5.0, 5.0]);
        fin.triangles.push([t[0], t[1], fin.vertices.len() - 1]);
        let e = refusal(fin);
        assert!(e.contains("non-manifold"), "{e}");
        // In metres read as cm (radius ~ 150 cm) and in 1/100 of the size.
        for (s, want) in [(100.0, "mm"), (0.01, "\"m\"")] {
            let mut m = mesh.clone();
            m.vertices.iter_mut().for_each(|x| *x = x.map(|c| c * s));
            let e = refusal(m);
            assert!(e.starts_with("image.units") && e.contains(want), "{e}");
        }
        // Inverted normals, and a few triangles flipped: repaired.
        let mut inv = mesh.clone();
        inv.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        inv.triangles[3].swap(1, 2);
        let (repairs, _) = inv.prepare(None).unwrap();
        assert!(
            repairs.iter().any(|r| r.contains("reoriented 1 ")),
            "{repairs:?}"
        );
        assert!(
            repairs.iter().any(|r| r.contains("into the lumen")),
            "{repairs:?}"
        );
        let mut ok = mesh.clone();
        ok.prepare(None).unwrap();
        assert_eq!(inv.triangles, ok.triangles);
        // Capped: a fan over each rim.
        let mut capped = mesh.clone();
        let loops = capped.boundary_loops();
        for l in &loops {
            let c: [f64; 3] = std::array::from_fn(|d| {
                l.iter().map(|&i| capped.vertices[i][d]).sum::<f64>() / l.len() as f64
            });
            capped.vertices.push(c);
            let hub = capped.vertices.len() - 1;
            // Order the rim by angle about the hub.
            let mut rim = l.clone();
            rim.sort_by(|&a, &b| {
                let (pa, pb) = (capped.vertices[a], capped.vertices[b]);
                (pa[1] - c[1])
                    .atan2(pa[0] - c[0])
                    .total_cmp(&(pb[1] - c[1]).atan2(pb[0] - c[0]))
            });
            for k in 0..rim.len() {
                capped
                    .triangles
                    .push([hub, rim[k], rim[(k + 1) % rim.len()]]);
            }
        }
        let (repairs, frame) = capped.prepare(None).unwrap();
        assert!(
            repairs.iter().any(|r| r.contains("end caps")),
            "{repairs:?}"
        );
        assert!(
            repairs.iter().any(|r| r.contains("dropped 2 vertices")),
            "{repairs:?}"
        );
        assert_eq!(capped.boundary_loops().len(), 2);
        // The decapped surface fits as the open one: the hubs are gone.
        let f = fit(&capped, &frame, [36, 30], &FitParams::default(), repairs).unwrap();
        assert!(f.max < 5e-3, "max distance {} after decapping", f.max);
    }
}
