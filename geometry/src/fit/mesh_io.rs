//! Triangle meshes in and out: STL (binary or ASCII, through `stl_io`), VTK PolyData (legacy
//! `.vtk` and XML `.vtp`, through `vtkio`; polygons split into fans), and a tessellated
//! surface.

use super::*;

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
}
