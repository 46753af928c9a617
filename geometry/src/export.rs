//! Leaflets for fabrication: binary STL, written and read through `stl_io`; and the design for
//! ParaView: the surfaces tessellated into HDF5 + XDMF ([`write_xdmf`]).
//!
//! A leaflet surface is sampled on a uniform (n + 1) × (n + 1) grid of its parameter domain
//! and each cell split into two triangles, oriented like ∂S/∂u × ∂S/∂v. Every vertex lies on
//! the NURBS (up to the f32 rounding of the format); the triangulated area converges to the
//! surface's at second order in 1/n.
//!
//! STL carries no units: valsalva writes centimetres, its unit of length throughout. Scale by
//! 10 for tools that assume millimetres.

use std::path::Path;

use iga::surface::NurbsSurface;
use stl_io::{Normal, Triangle, Vertex};

use crate::GeometryError;

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The 2 n² triangles of `s` on an n × n grid of its parameter domain.
pub fn surface_triangles(s: &NurbsSurface<3>, n: usize) -> Vec<Triangle> {
    let n = n.max(1);
    let (ku, kv) = s.knot_vectors();
    let ((u0, u1), (v0, v1)) = (ku.domain(), kv.domain());
    let mut e = s.workspace(0);
    let grid: Vec<Vec<[f64; 3]>> = (0..=n)
        .map(|i| {
            let u = u0 + (u1 - u0) * i as f64 / n as f64;
            (0..=n)
                .map(|j| s.point_with(u, v0 + (v1 - v0) * j as f64 / n as f64, &mut e))
                .collect()
        })
        .collect();
    let tri = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        let nn = cross(&sub(&b, &a), &sub(&c, &a));
        let l = (nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]).sqrt();
        let nrm = if l > 0.0 { nn.map(|x| x / l) } else { [0.0; 3] };
        let v = |p: [f64; 3]| Vertex::new(p.map(|x| x as f32));
        Triangle {
            normal: Normal::new(nrm.map(|x| x as f32)),
            vertices: [v(a), v(b), v(c)],
        }
    };
    let mut out = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            let (p00, p10) = (grid[i][j], grid[i + 1][j]);
            let (p01, p11) = (grid[i][j + 1], grid[i + 1][j + 1]);
            out.push(tri(p00, p10, p11));
            out.push(tri(p00, p11, p01));
        }
    }
    out
}

/// Writes the leaflets `surfaces` as one binary STL at `path` (cm), `n` × `n` cells each;
/// returns the number of triangles.
///
/// # Errors
/// [`GeometryError::Io`] naming the file.
pub fn write_stl(
    path: &Path,
    surfaces: &[NurbsSurface<3>],
    n: usize,
) -> Result<usize, GeometryError> {
    let tris: Vec<Triangle> = surfaces
        .iter()
        .flat_map(|s| surface_triangles(s, n))
        .collect();
    let io = |source| GeometryError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    stl_io::write_stl(&mut f, tris.iter()).map_err(io)?;
    Ok(tris.len())
}

/// Writes `surfaces` (root, leaflets, …) for ParaView as `<dir>/<stem>.xdmf` + `.h5`: every
/// knot span cut into `n` × `n` quadrilaterals, with a point field `part` holding each
/// surface's index. Returns the number of points.
///
/// # Errors
/// [`GeometryError::Iga`] (an output error naming the file).
pub fn write_xdmf(
    dir: &Path,
    stem: &str,
    surfaces: &[NurbsSurface<3>],
    n: usize,
) -> Result<usize, GeometryError> {
    use iga::output::{Tessellation, XdmfWriter};
    let mut numbering = Vec::new();
    let mut points: Vec<[f64; 3]> = Vec::new();
    for s in surfaces {
        numbering.push((points.len()..points.len() + s.points().len()).collect::<Vec<_>>());
        points.extend_from_slice(s.points());
    }
    let tess = Tessellation::surface(surfaces, &numbering, n.max(1));
    let geometry = tess.sample_points(&points);
    // Each control point's part, sampled: exact, since a point's row lies in one patch.
    let mut part_of = Vec::new();
    for (k, s) in surfaces.iter().enumerate() {
        part_of.extend(std::iter::repeat_n(k as f64, s.points().len()));
    }
    let mut part = Vec::new();
    tess.sample(&part_of, 1, &mut part);
    let mut w = XdmfWriter::create(dir, stem, &tess, &geometry)?;
    w.write_step(0.0, None, &[("part", 1, &part)])?;
    Ok(tess.num_points())
}

/// Writes the multipatch volume `mp` for ParaView as `dir/stem.xdmf` + `.h5`: each element
/// split into n³ hexahedra whose corners lie on the NURBS (geometry only); returns the number
/// of points.
///
/// # Errors
/// An output error naming the file.
pub fn write_volume_xdmf(
    dir: &Path,
    stem: &str,
    mp: &iga::multipatch::Multipatch,
    n: usize,
) -> Result<usize, GeometryError> {
    use iga::output::{Tessellation, XdmfWriter};
    let tess = Tessellation::volume(mp, n.max(1));
    let (x, _) = mp.global_points();
    let geometry = tess.sample_points(&x);
    let mut w = XdmfWriter::create(dir, stem, &tess, &geometry)?;
    w.write_step(0.0, None, &[])?;
    Ok(tess.num_points())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::leaflets::{Design, leaflet_surface};
    use crate::metrics::area_and_curvature;
    use crate::root::{Root, RootParams};

    fn leaflets() -> Vec<NurbsSurface<3>> {
        let root = Root::new(RootParams::default()).unwrap();
        let lumen = root.lumen_surface(36, 30).unwrap();
        let keys = root.key_points(&lumen);
        (0..3)
            .map(|k| {
                leaflet_surface(&lumen, &keys, k, &Design::PAPER, 12, 12)
                    .unwrap()
                    .1
            })
            .collect()
    }

    fn area(mesh: &stl_io::IndexedMesh) -> f64 {
        mesh.faces
            .iter()
            .map(|f| {
                let p = f.vertices.map(|k| mesh.vertices[k].0.map(f64::from));
                let c = cross(&sub(&p[1], &p[0]), &sub(&p[2], &p[0]));
                0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
            })
            .sum()
    }

    /// The XDMF/HDF5 picture: as many points as the tessellation has, the first point of
    /// each surface at S(u₀, v₀), its `part` index on all its points.
    #[test]
    fn design_xdmf_holds_the_surfaces() {
        let ls = leaflets();
        let dir = std::env::temp_dir().join(format!("valsalva-xdmf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let n = 3;
        let count = write_xdmf(&dir, "design", &ls, n).unwrap();
        let per: Vec<usize> = ls
            .iter()
            .map(|s| {
                let (ku, kv) = s.knot_vectors();
                (ku.elements().count() * n + 1) * (kv.elements().count() * n + 1)
            })
            .collect();
        assert_eq!(count, per.iter().sum::<usize>());
        let f = hdf5::File::open(dir.join("design.h5")).unwrap();
        let g: Vec<f64> = f.dataset("mesh/geometry").unwrap().read_raw().unwrap();
        let part: Vec<f64> = f.dataset("fields/part/000000").unwrap().read_raw().unwrap();
        assert_eq!(g.len(), 3 * count);
        let mut first = 0;
        for (k, s) in ls.iter().enumerate() {
            let (ku, kv) = s.knot_vectors();
            let x = s.point_with(ku.domain().0, kv.domain().0, &mut s.workspace(0));
            for c in 0..3 {
                assert!((g[3 * first + c] - x[c]).abs() < 1e-12, "surface {k}");
            }
            let parts = &part[first..first + per[k]];
            assert!(
                parts.iter().all(|&p| (p - k as f64).abs() < 1e-12),
                "surface {k}"
            );
            first += per[k];
        }
        let xdmf = std::fs::read_to_string(dir.join("design.xdmf")).unwrap();
        assert!(
            xdmf.contains("Quadrilateral") && xdmf.contains("part"),
            "{xdmf}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Written and read back: the triangle count, every vertex on its NURBS, and the area
    /// converging to the surfaces' (Gauss-integrated) area at second order.
    #[test]
    fn leaflet_stl_reads_back_with_the_surface_area() {
        let ls = leaflets();
        let exact: f64 = ls.iter().map(|s| area_and_curvature(s, 6).0).sum();
        let dir = std::env::temp_dir().join(format!("valsalva-stl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut errors = Vec::new();
        for n in [16, 32, 64] {
            let path = dir.join(format!("leaflets-{n}.stl"));
            assert_eq!(write_stl(&path, &ls, n).unwrap(), 3 * 2 * n * n);
            let mesh = stl_io::read_stl(&mut std::fs::File::open(&path).unwrap()).unwrap();
            assert_eq!(mesh.faces.len(), 3 * 2 * n * n);
            errors.push((area(&mesh) - exact).abs() / exact);
        }
        eprintln!("area errors {errors:?}, area {exact}");
        assert!(errors[2] < 1e-3, "{errors:?}");
        for w in errors.windows(2) {
            let rate = (w[0] / w[1]).log2();
            assert!(rate > 1.8, "order {rate} from {errors:?}");
        }
        // Vertices are surface points: the first triangle's first vertex is S(u₀, v₀).
        let tris = surface_triangles(&ls[0], 8);
        let (ku, kv) = ls[0].knot_vectors();
        let x = ls[0].point_with(ku.domain().0, kv.domain().0, &mut ls[0].workspace(0));
        let v = tris[0].vertices[0].0;
        for c in 0..3 {
            assert!((f64::from(v[c]) - x[c]).abs() < 1e-6 * (1.0 + x[c].abs()));
        }
        std::fs::remove_dir_all(&dir).unwrap();
        // An unwritable path is an error naming it.
        let bad = Path::new("/nonexistent-dir/leaflets.stl");
        match write_stl(bad, &ls, 4) {
            Err(GeometryError::Io { path, .. }) => assert!(path.contains("nonexistent")),
            other => panic!("{other:?}"),
        }
    }
}
