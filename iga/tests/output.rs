//! The XDMF/HDF5 output of a tube, read back: the XML index (parsed), the datasets it points
//! to, and what they hold.

use iga::multipatch::ring_tube;
use iga::output::{Tessellation, XdmfWriter};

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("iga-out-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Signed volume of a hexahedron (VTK order) by splitting it into six tetrahedra.
fn hex_volume(p: &[[f64; 3]; 8]) -> f64 {
    let tet = |a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]| {
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
        (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
            + u[2] * (v[0] * w[1] - v[1] * w[0]))
            / 6.0
    };
    [
        [0, 1, 2, 6],
        [0, 2, 3, 6],
        [0, 3, 7, 6],
        [0, 7, 4, 6],
        [0, 4, 5, 6],
        [0, 5, 1, 6],
    ]
    .iter()
    .map(|t| tet(p[t[0]], p[t[1]], p[t[2]], p[t[3]]))
    .sum()
}

#[test]
fn xdmf_of_a_moving_tube_reads_back() {
    let dir = scratch("tube");
    let (a, b, l) = (0.5, 1.0, 2.0);
    let mp = ring_tube(a, b, l).refined(2, 2).unwrap();
    let tess = Tessellation::volume(&mp, 3);
    // 4 patches × (2 elements × 3)³ cells, (6 + 1)³ points per patch.
    assert_eq!(tess.num_cells(), 4 * 216);
    assert_eq!(tess.num_points(), 4 * 343);
    let (x, _) = mp.global_points();
    let geo = tess.sample_points(&x);
    let mut w = XdmfWriter::create(&dir, "tube", &tess, &geo).unwrap();
    // A scalar field whose coefficients are the control points' x: sampled, it is x itself.
    let cx: Vec<f64> = x.iter().map(|p| p[0]).collect();
    let mut fx = Vec::new();
    tess.sample(&cx, 1, &mut fx);
    let times = [0.0, 0.25, 0.5];
    for (k, &t) in times.iter().enumerate() {
        let s = 1.0 + 0.1 * k as f64;
        let moved: Vec<[f64; 3]> = x.iter().map(|p| [s * p[0], s * p[1], p[2]]).collect();
        let g = tess.sample_points(&moved);
        let disp: Vec<f64> = g.iter().zip(&geo).map(|(p, q)| p - q).collect();
        w.write_step(
            t,
            (k > 0).then_some(&g[..]),
            &[("x", 1, &fx), ("displacement", 3, &disp)],
        )
        .unwrap();
    }
    // Bad input is refused, naming the field; the files stay valid.
    let err = w.write_step(1.0, None, &[("x", 1, &fx[1..])]).unwrap_err();
    assert!(err.to_string().contains("field x"), "{err}");

    let xml = std::fs::read_to_string(dir.join("tube.xdmf")).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap();
    let file = hdf5::File::open(dir.join("tube.h5")).unwrap();
    let grids: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("Grid") && n.attribute("GridType") == Some("Uniform"))
        .collect();
    assert_eq!(grids.len(), times.len());
    let read = |item: roxmltree::Node| -> (Vec<usize>, Vec<f64>) {
        let text = item.text().unwrap().trim();
        let (h5name, path) = text.split_once(':').unwrap();
        assert_eq!(h5name, "tube.h5");
        let ds = file.dataset(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let dims: Vec<usize> = item
            .attribute("Dimensions")
            .unwrap()
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(ds.shape(), dims, "{path}");
        let values = if item.attribute("NumberType") == Some("Int") {
            ds.read_raw::<i64>()
                .unwrap()
                .into_iter()
                .map(|v| v as f64)
                .collect()
        } else {
            ds.read_raw::<f64>().unwrap()
        };
        (dims, values)
    };
    for (k, g) in grids.iter().enumerate() {
        let time: f64 = g
            .children()
            .find(|n| n.has_tag_name("Time"))
            .unwrap()
            .attribute("Value")
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(time, times[k]);
        let topo = g.children().find(|n| n.has_tag_name("Topology")).unwrap();
        assert_eq!(topo.attribute("TopologyType"), Some("Hexahedron"));
        let (tdims, cells) = read(topo.first_element_child().unwrap());
        assert_eq!(tdims, [tess.num_cells(), 8]);
        let geom = g.children().find(|n| n.has_tag_name("Geometry")).unwrap();
        let (_, pts) = read(geom.first_element_child().unwrap());
        let s = 1.0 + 0.1 * k as f64;
        // Every sample point lies in the (scaled) tube, and the hexahedra fill its volume up to
        // the polygonal approximation of the circles (24 sides).
        let mut vol = 0.0;
        for c in cells.chunks(8) {
            let p: [[f64; 3]; 8] = std::array::from_fn(|i| {
                let j = c[i] as usize;
                [pts[3 * j], pts[3 * j + 1], pts[3 * j + 2]]
            });
            vol += hex_volume(&p).abs();
        }
        for q in pts.chunks(3) {
            let r = q[0].hypot(q[1]) / s;
            assert!(r > a - 1e-12 && r < b + 1e-12, "r = {r}");
        }
        let exact = std::f64::consts::PI * (b * b - a * a) * s * s * l;
        assert!((vol / exact - 1.0).abs() < 0.02, "volume {vol} vs {exact}");
        let attrs: Vec<_> = g
            .children()
            .filter(|n| n.has_tag_name("Attribute"))
            .collect();
        assert_eq!(attrs.len(), 2);
        for at in attrs {
            let (dims, v) = read(at.first_element_child().unwrap());
            match at.attribute("Name").unwrap() {
                "x" => {
                    assert_eq!(at.attribute("AttributeType"), Some("Scalar"));
                    // Isoparametric: the field with coefficients x is x at the reference points.
                    for (i, xi) in v.iter().enumerate() {
                        assert!((xi - geo[3 * i]).abs() < 1e-13);
                    }
                }
                "displacement" => {
                    assert_eq!(at.attribute("AttributeType"), Some("Vector"));
                    assert_eq!(dims[1], 3);
                    for (i, d) in v.iter().enumerate() {
                        let expect = pts[i] - geo[i];
                        assert!((d - expect).abs() < 1e-13);
                    }
                }
                other => panic!("unexpected attribute {other}"),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// ParaView's own XDMF3 reader on the same series (outside CI: needs Debian's `paraview`).
#[test]
#[ignore = "needs pvpython (apt-get install paraview)"]
fn paraview_reads_the_tube() {
    let dir = scratch("pv");
    let (a, b, l) = (0.5, 1.0, 2.0);
    let mp = ring_tube(a, b, l).refined(2, 2).unwrap();
    let tess = Tessellation::volume(&mp, 3);
    let (x, _) = mp.global_points();
    let geo = tess.sample_points(&x);
    let mut w = XdmfWriter::create(&dir, "tube", &tess, &geo).unwrap();
    let cx: Vec<f64> = x.iter().map(|p| p[0]).collect();
    let mut fx = Vec::new();
    tess.sample(&cx, 1, &mut fx);
    for (k, t) in [0.0, 0.25, 0.5].into_iter().enumerate() {
        let s = 1.0 + 0.1 * k as f64;
        let moved: Vec<[f64; 3]> = x.iter().map(|p| [s * p[0], s * p[1], p[2]]).collect();
        let g = tess.sample_points(&moved);
        let disp: Vec<f64> = g.iter().zip(&geo).map(|(p, q)| p - q).collect();
        w.write_step(t, Some(&g), &[("x", 1, &fx), ("displacement", 3, &disp)])
            .unwrap();
    }
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/paraview/read_xdmf.py");
    let xdmf = w.xdmf_path().canonicalize().unwrap();
    drop(w);
    let out = std::process::Command::new("pvpython")
        // ParaView's reader opens the file more than once; HDF5 1.10's locks refuse that.
        .env("HDF5_USE_FILE_LOCKING", "FALSE")
        .arg(&script)
        .arg(&xdmf)
        .output()
        .expect("pvpython not found: apt-get install paraview");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("VALSALVA_JSON "))
        .unwrap_or_else(|| {
            panic!(
                "pvpython said:\n{stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    let times: Vec<f64> = v["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    assert_eq!(times, [0.0, 0.25, 0.5]);
    for (k, s) in v["steps"].as_array().unwrap().iter().enumerate() {
        assert_eq!(s["cells"].as_u64().unwrap(), tess.num_cells() as u64);
        assert_eq!(s["points"].as_u64().unwrap(), tess.num_points() as u64);
        assert_eq!(s["cell_type"].as_u64().unwrap(), 12, "VTK_HEXAHEDRON");
        assert_eq!(s["arrays"]["x"], serde_json::json!([tess.num_points(), 1]));
        assert_eq!(
            s["arrays"]["displacement"],
            serde_json::json!([tess.num_points(), 3])
        );
        let bounds: Vec<f64> = s["bounds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect();
        let r = b * (1.0 + 0.1 * k as f64);
        assert!(
            (bounds[1] - r).abs() < 1e-12 && (bounds[0] + r).abs() < 1e-12,
            "{bounds:?}"
        );
        assert!((bounds[5] - l).abs() < 1e-12, "{bounds:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
