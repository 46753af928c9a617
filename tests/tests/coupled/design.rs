//! `valsalva design`: the default design and a refused one, through the command.

use valsalva_tests::{last_field_value, run_case, scratch, valsalva};

/// The default design writes every file, and the geometry file's leaflets are the ones the
/// metrics describe (their area, from the surfaces read back, equals the printed metrics').
#[test]
fn the_default_design_writes_its_files() {
    let dir = scratch("design");
    let out = dir.join("out");
    let o = valsalva()
        .arg("design")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "geometry.json",
        "leaflets.stl",
        "design.igs",
        "design.xdmf",
        "design.h5",
        "design.png",
        "lumen.xdmf",
        "wall.h5",
        "metrics.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let g = iga::io::GeometryFile::read(&out.join("geometry.json")).unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    for k in 0..3 {
        let (s, _) = g.surfaces[&format!("leaflet_{}", k + 1)]
            .build("leaflet")
            .unwrap();
        let (area, _) = geometry::metrics::area_and_curvature(&s, 4);
        let want = m["leaflets"][k]["area_cm2"].as_f64().unwrap();
        assert!((area - want).abs() < 1e-12 * want, "{area} vs {want}");
    }
    assert_eq!(m["design"]["x3"].as_f64(), Some(0.8));
    // The solvers' case files consume the volumes: the fluid's mesh `file = "geometry.json"`
    // (volume `lumen` by default) and the artery's (volume `wall`), at the paper's resolution,
    // with the faces their cases name and the same interface control points.
    let fluid = fluid_proc::participant::MeshParams {
        file: Some("geometry.json".into()),
        ..Default::default()
    }
    .build(&out)
    .unwrap();
    let wall = artery_proc::participant::MeshParams {
        file: Some("geometry.json".into()),
        ..Default::default()
    }
    .build(&out)
    .unwrap();
    assert_eq!(fluid.num_elements(), 66_960);
    assert_eq!(wall.num_elements(), 8_928);
    for face in ["inlet", "outlet"] {
        assert!(
            fluid.boundary(face).is_ok() && wall.boundary(face).is_ok(),
            "{face}"
        );
    }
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
    let gap = a
        .iter()
        .map(|p| {
            b.iter()
                .map(|q| (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f64::max))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(gap < 1e-12, "interface control points {gap:e} apart");
    assert!(m["volumes"]["min_scaled_jacobian_lumen"].as_f64().unwrap() >= 0.2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A design whose free edges cross the axis into the neighbours' sectors is refused before
/// anything is written, with the parameter named, exit code 2.
#[test]
fn an_intersecting_design_is_refused() {
    let dir = scratch("design-bad");
    let case = dir.join("case.toml");
    std::fs::write(&case, "[design]\nx1 = -0.6\n").unwrap();
    let out = dir.join("out");
    let o = valsalva()
        .arg("design")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("design.x1/x2/x3") && err.contains("intersect"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written for a refused design");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The example case spells out the defaults.
#[test]
fn the_example_case_is_the_default_design() {
    let text =
        std::fs::read_to_string(valsalva_tests::repo().join("cases/design/x-star.toml")).unwrap();
    assert_eq!(
        geometry::design::DesignCase::parse(&text).unwrap(),
        geometry::design::DesignCase::default()
    );
}

/// An image-based root: the default root written as an STL in mm is fitted (units given),
/// and the design built on the fit, with its volumes; an STL with a hole is refused before
/// anything is written, naming the defect.
#[test]
fn a_design_from_an_stl() {
    use geometry::fit::TriMesh;
    let dir = scratch("design-stl");
    let root = geometry::root::Root::new(Default::default()).unwrap();
    let mut mesh = TriMesh::from_surface(&root.lumen_surface(72, 60).unwrap(), 160);
    mesh.vertices
        .iter_mut()
        .for_each(|x| *x = x.map(|c| 10.0 * c));
    mesh.write_stl(&dir.join("root.stl")).unwrap();
    let case = dir.join("case.toml");
    std::fs::write(
        &case,
        "[design.image]\nfile = \"root.stl\"\nunits = \"mm\"\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = valsalva()
        .arg("design")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("image fit:"), "{stdout}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let rms = m["image_fit"]["rms_distance_cm"].as_f64().unwrap();
    let max = m["image_fit"]["max_distance_cm"].as_f64().unwrap();
    // Without noise: the 36 × 30 surface's approximation error of the C¹ root.
    assert!(rms < 2e-3 && max < 5e-3, "rms {rms}, max {max}");
    // The leaflets on the fitted root are those on the default one to the fit's accuracy.
    let h = m["leaflets"][0]["height_cm"].as_f64().unwrap();
    assert!((h - 1.95).abs() < 5e-3, "height {h}");
    assert!(m["volumes"]["min_scaled_jacobian_lumen"].as_f64().unwrap() >= 0.2);
    // A hole in the wall.
    let n = mesh.triangles.len();
    mesh.triangles.drain(n / 2 + 2 * 80..n / 2 + 2 * 80 + 4);
    mesh.write_stl(&dir.join("root.stl")).unwrap();
    let out2 = dir.join("out2");
    let o = valsalva()
        .arg("design")
        .arg(&case)
        .arg("--out")
        .arg(&out2)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("design.image") && err.contains("open surface"),
        "{err}"
    );
    assert!(!out2.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `valsalva run` builds a case's `[design]` once into `out/design/` and the fluid reads its
/// lumen volume there (`mesh.file = "$design/geometry.json"`): pressure-driven flow through the
/// root into a resistance R = 2,000 dyn s/cm⁵ settles to Q = p_in/(R + R_root), R_root < 1e-4 R
/// (a Poiseuille estimate 8μL/(πr⁴) over the root's 5.55 cm at r ≥ 1.43 cm: 0.1 dyn s/cm⁵).
/// A `"$design/…"` file in a case without `[design]` is refused.
#[test]
fn a_run_builds_its_design_once_and_the_fluid_reads_it() {
    let dir = scratch("design-run");
    let out = dir.join("out");
    let case = r#"
[case]
name = "design-flow"
description = "Fluid through the design's lumen"

[time]
dt = 0.005
steps = 20
rho_inf = 0.5

[design]
x1 = 0.05
leaflet_elements = [8, 8]
[design.volume]
around = 3
morph_around = 3
radial = 1
wall = 1
axial = 15
morph_axial = 15

[[participant]]
name = "lv"
role = "artery"
kind = "prescribed"
writes = ["inlet_pressure"]
reads = ["outlet_flow_rate"]
[participant.params.outputs.inlet_pressure]
len = 1
table = [[0.0, 0.0], [0.02, 20.0]]

[[participant]]
name = "fluid"
role = "fluid"
kind = "solver"
reads = ["inlet_pressure"]
writes = ["outlet_flow_rate"]
[participant.params]
density = 1.0
viscosity = 0.03
output_every = 20
[participant.params.mesh]
file = "$design/geometry.json"
[[participant.params.boundary]]
face = "lumen"
kind = "noslip"
[[participant.params.boundary]]
face = "inlet"
kind = "pressure"
input = "inlet_pressure"
backflow = 0.0
[[participant.params.boundary]]
face = "outlet"
kind = "resistance"
r = 2000.0

[coupling]
max_iterations = 1
"#;
    let o = run_case(&dir, case, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["geometry.json", "metrics.json", "design.png"] {
        assert!(out.join("design").join(f).is_file(), "design/{f}");
    }
    let q = last_field_value(&out, "fluid", "outlet_flow_rate");
    let want = 20.0 / 2000.0;
    assert!((q / want - 1.0).abs() < 1e-3, "Q {q} against {want}");
    // Without the [design] table the reference is refused, naming the parameter.
    let start = case.find("[design]").unwrap();
    let end = case.find("[[participant]]").unwrap();
    let bare = format!("{}{}", &case[..start], &case[end..]);
    let o = run_case(&dir, &bare, "check");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("participant[1].params.mesh") && err.contains("$design"),
        "{err}"
    );
}

/// The paper's coarse background mesh M0: 9,360 elements in all (lumen 6,864, wall 2,496).
#[test]
fn the_m0_case_has_the_papers_coarse_resolution() {
    let text = std::fs::read_to_string(valsalva_tests::repo().join("cases/design/x-star-m0.toml"))
        .unwrap();
    let case = geometry::design::DesignCase::parse(&text).unwrap();
    let d = geometry::design::build(&case).unwrap();
    let s = &d.volumes.unwrap().stats;
    assert_eq!((s.lumen_elements, s.wall_elements), (6_864, 2_496));
    assert_eq!(s.lumen_elements + s.wall_elements, 9_360);
    assert!(
        s.min_scaled_jacobian_lumen >= 0.2 && s.volume_error.abs() < 5e-3,
        "{s:?}"
    );
}
