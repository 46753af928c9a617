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

/// The test: the default root as a dense STL with Gaussian noise (σ = 0.01 cm) along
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
