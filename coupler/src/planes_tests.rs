//! Tests of `compare-plane` on synthetic fields, the run's side written by the fluid's own
//! writer (`iga::output::XdmfWriter`), the measured side as HDF5 and CSV.

use super::*;
use iga::output::{CellKind, Tessellation, XdmfWriter};

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("compare-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The plane of the tests: through `O`, spanned by the unit vectors `E1`, `E2` (tilted).
const O: [f64; 3] = [0.1, -0.2, 1.5];

fn axes() -> ([f64; 3], [f64; 3]) {
    let n = {
        let v = [0.3, 0.2, 1.0];
        let l = dot(v, v).sqrt();
        v.map(|x| x / l)
    };
    let a = [1.0, 0.0, 0.0];
    let d = dot(a, n);
    let e1 = {
        let v = [a[0] - d * n[0], a[1] - d * n[1], a[2] - d * n[2]];
        let l = dot(v, v).sqrt();
        v.map(|x| x / l)
    };
    let e2 = [
        n[1] * e1[2] - n[2] * e1[1],
        n[2] * e1[0] - n[0] * e1[2],
        n[0] * e1[1] - n[1] * e1[0],
    ];
    (e1, e2)
}

fn at(a: f64, b: f64) -> [f64; 3] {
    let (e1, e2) = axes();
    std::array::from_fn(|c| O[c] + a * e1[c] + b * e2[c])
}

/// Writes the run's plane file: an m × m grid of half-width 1 cm, `nt` outputs over
/// [0, 0.1] s of the field `u`.
fn write_run(dir: &Path, m: usize, nt: usize, u: impl Fn([f64; 3], f64) -> [f64; 3]) -> PathBuf {
    let h = 2.0 / (m - 1) as f64;
    let mut points = Vec::new();
    for j in 0..m {
        for i in 0..m {
            points.push(at(-1.0 + i as f64 * h, -1.0 + j as f64 * h));
        }
    }
    let rows = vec![(Vec::new(), Vec::new()); points.len()];
    let mut cells = Vec::new();
    for j in 0..m - 1 {
        for i in 0..m - 1 {
            cells.extend(
                [
                    i + m * j,
                    i + 1 + m * j,
                    i + 1 + m * (j + 1),
                    i + m * (j + 1),
                ]
                .map(|k| k as i64),
            );
        }
    }
    let tess = Tessellation::from_rows(CellKind::Quadrilateral, &rows, cells);
    let geom: Vec<f64> = points.iter().flatten().copied().collect();
    let mut w = XdmfWriter::create(dir, "fluid_plane_ascending", &tess, &geom).unwrap();
    for k in 0..nt {
        let t = 0.1 * k as f64 / (nt - 1) as f64;
        let v: Vec<f64> = points.iter().flat_map(|&x| u(x, t)).collect();
        w.write_step(t, None, &[("velocity", 3, &v)]).unwrap();
    }
    dir.join("fluid_plane_ascending.h5")
}

/// A measured series of `u` on a rotated 5 × 5 grid inside the run's, at `times`.
fn measured(times: &[f64], u: impl Fn([f64; 3], f64) -> [f64; 3]) -> PlaneSeries {
    let mut points = Vec::new();
    for j in 0..5 {
        for i in 0..5 {
            let (a, b) = (-0.6 + 0.29 * i as f64, -0.55 + 0.27 * j as f64);
            let (c, s) = (0.3_f64.cos(), 0.3_f64.sin());
            points.push(at(c * a - s * b, s * a + c * b));
        }
    }
    PlaneSeries {
        times: times.to_vec(),
        velocity: times
            .iter()
            .map(|&t| points.iter().flat_map(|&x| u(x, t)).collect())
            .collect(),
        points,
    }
}

fn write_measured_h5(path: &Path, s: &PlaneSeries) {
    let f = hdf5::File::create(path).unwrap();
    f.new_dataset::<f64>()
        .shape(s.times.len())
        .create("times")
        .unwrap()
        .write_raw(&s.times)
        .unwrap();
    let p: Vec<f64> = s.points.iter().flatten().copied().collect();
    f.new_dataset::<f64>()
        .shape((s.points.len(), 3))
        .create("points")
        .unwrap()
        .write_raw(&p)
        .unwrap();
    let v: Vec<f64> = s.velocity.iter().flatten().copied().collect();
    f.new_dataset::<f64>()
        .shape((s.times.len(), s.points.len(), 3))
        .create("velocity")
        .unwrap()
        .write_raw(&v)
        .unwrap();
}

fn write_measured_csv(path: &Path, s: &PlaneSeries) {
    let mut text = String::from("# a synthetic measurement\nt,x,y,z,u,v,w\n");
    for (j, t) in s.times.iter().enumerate() {
        for (k, p) in s.points.iter().enumerate() {
            let v = &s.velocity[j][3 * k..3 * k + 3];
            text.push_str(&format!(
                "{t:e},{:e},{:e},{:e},{:e},{:e},{:e}\n",
                p[0], p[1], p[2], v[0], v[1], v[2]
            ));
        }
    }
    std::fs::write(path, text).unwrap();
}

fn linear(x: [f64; 3], t: f64) -> [f64; 3] {
    [
        10.0 + 3.0 * x[0] - 2.0 * x[1] + 40.0 * t,
        -5.0 + x[2] + 7.0 * x[0] - 90.0 * t,
        30.0 - 4.0 * x[1] + 0.5 * x[2] + 200.0 * t,
    ]
}

fn smooth(x: [f64; 3], t: f64) -> [f64; 3] {
    let s = 1.0 + 0.5 * (20.0 * t).sin();
    [
        s * 50.0 * (2.0 * x[0]).sin() * x[1].cos(),
        s * 20.0 * (x[0] + x[2]).cos(),
        s * 80.0 * (0.3 * x[1]).exp() * (1.0 - 0.3 * x[0] * x[0]),
    ]
}

#[test]
fn a_field_linear_in_space_and_time_is_matched_exactly_and_an_offset_is_its_rms() {
    let dir = scratch("linear");
    let run_path = write_run(&dir, 9, 11, linear);
    let run = PlaneSeries::read_run(&run_path).unwrap();
    assert_eq!((run.points.len(), run.times.len()), (81, 11));
    let mut m = measured(&[0.005, 0.025, 0.0733, 0.1, 0.5], linear);
    // A point off the plane (0.3 cm along its normal, h = 0.25) and one off the grid.
    let (e1, e2) = axes();
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    let off: [f64; 3] = std::array::from_fn(|c| O[c] + 0.3 * n[c]);
    for p in [off, at(1.2, 0.0)] {
        m.points.push(p);
        for (j, &t) in m.times.iter().enumerate() {
            m.velocity[j].extend(linear(p, t));
        }
    }
    let c = compare(
        &run,
        &run_path,
        &m,
        Path::new("m.h5"),
        CompareParams { time_offset: 0.0 },
    )
    .unwrap();
    assert_eq!(
        (c.points_compared, c.points_outside, c.times_outside),
        (25, 2, 1)
    );
    assert_eq!(c.rows.len(), 4);
    assert!(
        c.rms < 1e-12 && c.max < 1e-11,
        "rms {:e}, max {:e}",
        c.rms,
        c.max
    );
    // The through-plane mean of both: equal.
    for r in &c.rows {
        assert!((r.mean_normal_run - r.mean_normal_measured).abs() < 1e-11);
    }
    // A constant error d in the measurement is the RMS and the largest difference.
    let d = [0.3, -0.4, 1.2];
    let shifted = PlaneSeries {
        velocity: m
            .velocity
            .iter()
            .map(|v| v.iter().enumerate().map(|(i, x)| x + d[i % 3]).collect())
            .collect(),
        ..m.clone()
    };
    let c = compare(
        &run,
        &run_path,
        &shifted,
        Path::new("m.h5"),
        CompareParams { time_offset: 0.0 },
    )
    .unwrap();
    assert!(
        (c.rms - 1.3).abs() < 1e-12 && (c.max - 1.3).abs() < 1e-11,
        "{} {}",
        c.rms,
        c.max
    );
    // The time offset lines the series up: the measurement 0.02 s late.
    let late = PlaneSeries {
        times: m.times.iter().map(|t| t + 0.02).collect(),
        ..m.clone()
    };
    let c = compare(
        &run,
        &run_path,
        &late,
        Path::new("m.h5"),
        CompareParams { time_offset: -0.02 },
    )
    .unwrap();
    assert!(c.rms < 1e-12, "{:e}", c.rms);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_smooth_field_converges_at_second_order_in_space_and_time() {
    let dir = scratch("smooth");
    let m = measured(&[0.013, 0.041, 0.066, 0.092], smooth);
    let mut errors = Vec::new();
    for (k, (side, nt)) in [(11, 11), (21, 21), (41, 41)].into_iter().enumerate() {
        let sub = dir.join(format!("r{k}"));
        std::fs::create_dir_all(&sub).unwrap();
        let run_path = write_run(&sub, side, nt, smooth);
        let run = PlaneSeries::read_run(&run_path).unwrap();
        let c = compare(
            &run,
            &run_path,
            &m,
            Path::new("m"),
            CompareParams { time_offset: 0.0 },
        )
        .unwrap();
        errors.push(c.rms);
    }
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("compare-plane RMS against the exact field: {errors:?}, orders {orders:.3?}");
    for p in &orders {
        assert!((1.8..2.3).contains(p), "order {p} ({errors:?})");
    }
    // Reached: 0.0486 cm/s on the finest (h = 0.05 cm, Δt = 2.5 ms), of a field up to
    // about 150 cm/s.
    assert!(errors[2] < 0.06, "{:e}", errors[2]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn csv_and_hdf5_measurements_read_alike_and_bad_ones_are_named() {
    let dir = scratch("formats");
    let m = measured(&[0.01, 0.02], smooth);
    let (h5, csv) = (dir.join("m.h5"), dir.join("m.csv"));
    write_measured_h5(&h5, &m);
    write_measured_csv(&csv, &m);
    let a = PlaneSeries::read_measured(&h5).unwrap();
    let b = PlaneSeries::read_measured(&csv).unwrap();
    assert_eq!(a, m);
    assert_eq!((b.times.len(), b.points.len()), (2, 25));
    for (u, v) in a.velocity.iter().flatten().zip(b.velocity.iter().flatten()) {
        assert!((u - v).abs() <= 1e-14 * (1.0 + u.abs()), "{u} {v}");
    }
    // A row with a word in it, and a time with a point missing.
    let text = std::fs::read_to_string(&csv).unwrap();
    let bad = dir.join("bad.csv");
    let lines: Vec<&str> = text.lines().collect();
    let mut broken = lines.clone();
    broken[4] = "0.01,0,0,0,1,2,fast";
    std::fs::write(&bad, broken.join("\n")).unwrap();
    let e = PlaneSeries::read_measured(&bad).unwrap_err().to_string();
    assert!(
        e.contains("bad.csv") && e.contains("line 5") && e.contains("`fast`"),
        "{e}"
    );
    let mut short = lines.clone();
    short.remove(10);
    std::fs::write(&bad, short.join("\n")).unwrap();
    let e = PlaneSeries::read_measured(&bad).unwrap_err().to_string();
    assert!(
        e.contains("line 35: point 8 at t = 0.02") && e.contains("at the first time"),
        "{e}"
    );
    let mut short = lines.clone();
    short.pop();
    std::fs::write(&bad, short.join("\n")).unwrap();
    let e = PlaneSeries::read_measured(&bad).unwrap_err().to_string();
    assert!(
        e.contains("the last time has fewer points than the first"),
        "{e}"
    );
    // An HDF5 velocity of the wrong shape.
    let f = hdf5::File::open_rw(&h5).unwrap();
    f.unlink("velocity").unwrap();
    f.new_dataset::<f64>()
        .shape((2, 24, 3))
        .create("velocity")
        .unwrap();
    drop(f);
    let e = PlaneSeries::read_measured(&h5).unwrap_err().to_string();
    assert!(
        e.contains("m.h5") && e.contains("`/velocity` has shape [2, 24, 3]"),
        "{e}"
    );
    // A run's grid that no measured point falls on.
    let run_path = write_run(&dir, 5, 3, linear);
    let run = PlaneSeries::read_run(&run_path).unwrap();
    let far = PlaneSeries {
        points: m.points.iter().map(|p| [p[0] + 5.0, p[1], p[2]]).collect(),
        ..m.clone()
    };
    let e = compare(
        &run,
        &run_path,
        &far,
        &h5,
        CompareParams { time_offset: 0.0 },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no measured point lies on the run's plane grid"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn frames_are_drawn_one_per_output_time() {
    let dir = scratch("frames");
    write_run(&dir, 9, 4, smooth);
    let drawn = write_all_frames(&dir).unwrap();
    assert_eq!(drawn, vec![dir.join("plane_ascending")]);
    for k in 0..4 {
        let png = dir.join(format!("plane_ascending/frame_{k:06}.png"));
        let bytes = std::fs::read(&png).unwrap();
        // A PNG of 640 × 540 (its IHDR).
        assert_eq!(&bytes[1..4], b"PNG");
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 640);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 540);
    }
    assert!(!dir.join("plane_ascending/frame_000004.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
