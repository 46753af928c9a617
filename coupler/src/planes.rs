//! A run's cutting planes: PNG frames of the velocity through them ([`write_frames`], at the
//! end of every run that has planes), and `valsalva compare-plane`, the run's velocity on a
//! plane against a measured series of the same plane (paper §3.5: the PC-MRI slice of the
//! ascending aorta).
//!
//! The run's side is the fluid's `fluid_plane_<name>.h5` (a `[[participant.params.plane]]`):
//! an m × m square grid of points in the plane (`/mesh/geometry`, row by row, spacing h), the
//! output times (`/times`) and the velocity at each (`/fields/velocity/NNNNNN`, points × 3,
//! zero outside the lumen). The measured side is a velocity series given on its own points
//! (the measurement's grid, in cm, cm/s and s):
//! - HDF5: `/times` (nt), `/points` (np × 3) and `/velocity` (nt × np × 3);
//! - CSV: a header, then rows `t, x, y, z, u, v, w` (a row per time and point; the points of
//!   every time in the same order, `#` lines are comments).
//!
//! Each measured value u_m(x_k, t_j) is compared with the run's velocity at the same place
//! and time: x_k is projected onto the run's plane (points farther from it than h/2 are
//! counted as outside and left out, as are points off the grid), the run's field is
//! interpolated bilinearly on its grid and linearly between its two output times around
//! t_j + `time_offset` (times outside the run's are left out and counted). Both
//! interpolations are exact for fields linear in space and in time, and second order
//! otherwise. The figures, per measured time and over the whole series, are the RMS of
//! |u − u_m|, its largest value, the relative L² difference ‖u − u_m‖ / ‖u_m‖, and the mean
//! through-plane velocity of both (the run's plane normal).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::CouplerError;

/// A velocity series on a set of points.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneSeries {
    /// The times, s (increasing).
    pub times: Vec<f64>,
    /// The points, cm.
    pub points: Vec<[f64; 3]>,
    /// Per time, the velocity at each point (points × 3), cm/s.
    pub velocity: Vec<Vec<f64>>,
}

fn output_err(path: &Path, detail: impl Into<String>) -> CouplerError {
    CouplerError::Output {
        path: path.display().to_string(),
        detail: detail.into(),
    }
}

fn open(path: &Path) -> Result<hdf5::File, CouplerError> {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path)
        .map_err(|e| output_err(path, e.to_string()))
}

fn read_vec(
    f: &hdf5::File,
    path: &Path,
    name: &str,
) -> Result<(Vec<f64>, Vec<usize>), CouplerError> {
    let ds = f
        .dataset(name)
        .map_err(|e| output_err(path, format!("`{name}`: {e}")))?;
    let shape = ds.shape();
    let v = ds
        .read_raw()
        .map_err(|e| output_err(path, format!("`{name}`: {e}")))?;
    Ok((v, shape))
}

/// The points of a (np, 3) dataset.
fn read_points(f: &hdf5::File, path: &Path, name: &str) -> Result<Vec<[f64; 3]>, CouplerError> {
    let (v, shape) = read_vec(f, path, name)?;
    if shape.len() != 2 || shape[1] != 3 {
        return Err(output_err(
            path,
            format!("`/{name}` has shape {shape:?}, not (np, 3)"),
        ));
    }
    Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

impl PlaneSeries {
    /// Reads a run's plane file (`fluid_plane_<name>.h5`).
    ///
    /// # Errors
    /// [`CouplerError::Output`] naming the file and the dataset.
    pub fn read_run(path: &Path) -> Result<Self, CouplerError> {
        let f = open(path)?;
        let points = read_points(&f, path, "mesh/geometry")?;
        let (times, _) = read_vec(&f, path, "times")?;
        let mut velocity = Vec::with_capacity(times.len());
        for k in 0..times.len() {
            let name = format!("fields/velocity/{k:06}");
            let (v, _) = read_vec(&f, path, &name)?;
            if v.len() != 3 * points.len() {
                return Err(output_err(
                    path,
                    format!(
                        "`/{name}` has {} values for {} points",
                        v.len(),
                        points.len()
                    ),
                ));
            }
            velocity.push(v);
        }
        let s = Self {
            times,
            points,
            velocity,
        };
        s.check(path)?;
        Ok(s)
    }

    /// Reads a measured series, HDF5 (`.h5`, `.hdf5`) or CSV (any other name); see the
    /// module docs for the layouts.
    ///
    /// # Errors
    /// [`CouplerError::Output`] naming the file and the place (dataset, or line).
    pub fn read_measured(path: &Path) -> Result<Self, CouplerError> {
        let h5 = matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("h5" | "hdf5")
        );
        let s = if h5 {
            let f = open(path)?;
            let (times, _) = read_vec(&f, path, "times")?;
            let points = read_points(&f, path, "points")?;
            let (vel, vshape) = read_vec(&f, path, "velocity")?;
            let np = points.len();
            if vshape != [times.len(), np, 3] {
                return Err(output_err(
                    path,
                    format!(
                        "`/velocity` has shape {vshape:?}; {} times and {np} points need [{}, {np}, 3]",
                        times.len(),
                        times.len()
                    ),
                ));
            }
            Self {
                velocity: vel.chunks_exact(3 * np).map(<[f64]>::to_vec).collect(),
                times,
                points,
            }
        } else {
            read_csv(path)?
        };
        s.check(path)?;
        Ok(s)
    }

    fn check(&self, path: &Path) -> Result<(), CouplerError> {
        if self.times.is_empty() || self.points.is_empty() {
            return Err(output_err(path, "no time or no point"));
        }
        if self
            .times
            .windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(output_err(path, "the times must increase"));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&self.times) || self.points.iter().any(|p| !finite(p)) {
            return Err(output_err(path, "a time or a point is not finite"));
        }
        if let Some(k) = self.velocity.iter().position(|v| !finite(v)) {
            return Err(output_err(
                path,
                format!("a velocity at t = {} is not finite", self.times[k]),
            ));
        }
        Ok(())
    }
}

/// The CSV layout: `t, x, y, z, u, v, w` rows.
fn read_csv(path: &Path) -> Result<PlaneSeries, CouplerError> {
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| output_err(path, e.to_string()))?;
    let mut s = PlaneSeries {
        times: Vec::new(),
        points: Vec::new(),
        velocity: Vec::new(),
    };
    let mut first_points = true;
    let mut k = 0;
    for record in reader.records() {
        let record = record.map_err(|e| output_err(path, e.to_string()))?;
        let line = record.position().map_or(0, csv::Position::line);
        let at = |what: String| output_err(path, format!("line {line}: {what}"));
        if record.len() != 7 {
            return Err(at(format!(
                "a row is `t, x, y, z, u, v, w`; this one has {} columns",
                record.len()
            )));
        }
        let mut row = [0.0; 7];
        for (c, v) in row.iter_mut().enumerate() {
            *v = record[c]
                .parse()
                .map_err(|_| at(format!("`{}` is not a number", &record[c])))?;
        }
        let [t, x, y, z, u, v, w] = row;
        if s.times.last() != Some(&t) {
            if let Some(v) = s.velocity.last()
                && v.len() != 3 * s.points.len()
            {
                return Err(at(format!(
                    "t = {t} starts after {} points of the time before; every time needs the {} points of the first",
                    v.len() / 3,
                    s.points.len()
                )));
            }
            if !s.times.is_empty() {
                first_points = false;
            }
            s.times.push(t);
            s.velocity.push(Vec::new());
            k = 0;
        }
        if first_points {
            s.points.push([x, y, z]);
        } else {
            let p = s.points.get(k).ok_or_else(|| {
                at(format!(
                    "t = {t} has more points than the first time's {}",
                    s.points.len()
                ))
            })?;
            if p.iter()
                .zip([x, y, z])
                .any(|(a, b)| (a - b).abs() > 1e-9 * (1.0 + a.abs()))
            {
                return Err(at(format!(
                    "point {k} at t = {t} is ({x}, {y}, {z}), at the first time {p:?}"
                )));
            }
        }
        s.velocity.last_mut().expect("a time").extend([u, v, w]);
        k += 1;
    }
    if let Some(v) = s.velocity.last()
        && v.len() != 3 * s.points.len()
    {
        return Err(output_err(
            path,
            "the last time has fewer points than the first",
        ));
    }
    Ok(s)
}

/// The run's square grid, recovered from its points.
#[derive(Clone, Copy, Debug)]
struct Grid {
    origin: [f64; 3],
    e1: [f64; 3],
    e2: [f64; 3],
    normal: [f64; 3],
    h: f64,
    m: usize,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Grid {
    fn of(points: &[[f64; 3]], path: &Path) -> Result<Self, CouplerError> {
        let m = (points.len() as f64).sqrt().round() as usize;
        if m < 2 || m * m != points.len() {
            return Err(output_err(
                path,
                format!("{} points are not a square grid of a plane", points.len()),
            ));
        }
        let d1 = sub(points[1], points[0]);
        let d2 = sub(points[m], points[0]);
        let h = dot(d1, d1).sqrt();
        let e1 = d1.map(|v| v / h);
        let e2 = d2.map(|v| v / h);
        let normal = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let g = Self {
            origin: points[0],
            e1,
            e2,
            normal,
            h,
            m,
        };
        // Every point where the grid puts it.
        for (k, p) in points.iter().enumerate() {
            let (i, j) = ((k % m) as f64, (k / m) as f64);
            let q: [f64; 3] = std::array::from_fn(|c| g.origin[c] + h * (i * e1[c] + j * e2[c]));
            if dot(sub(*p, q), sub(*p, q)).sqrt() > 1e-6 * h {
                return Err(output_err(
                    path,
                    format!("point {k} is off the square grid of the first points"),
                ));
            }
        }
        Ok(g)
    }

    /// The bilinear weights of `x` on the grid: (the four points, their weights), or `None`
    /// off the grid or farther than h/2 from its plane.
    fn locate(&self, x: [f64; 3]) -> Option<([usize; 4], [f64; 4])> {
        let d = sub(x, self.origin);
        if dot(d, self.normal).abs() > 0.5 * self.h {
            return None;
        }
        let (a, b) = (dot(d, self.e1) / self.h, dot(d, self.e2) / self.h);
        let top = (self.m - 1) as f64;
        let eps = 1e-9;
        if !(a >= -eps && a <= top + eps && b >= -eps && b <= top + eps) {
            return None;
        }
        let (i, j) = (
            (a.floor().max(0.0) as usize).min(self.m - 2),
            (b.floor().max(0.0) as usize).min(self.m - 2),
        );
        let (s, t) = (a - i as f64, b - j as f64);
        let m = self.m;
        Some((
            [
                i + m * j,
                i + 1 + m * j,
                i + m * (j + 1),
                i + 1 + m * (j + 1),
            ],
            [(1.0 - s) * (1.0 - t), s * (1.0 - t), (1.0 - s) * t, s * t],
        ))
    }
}

/// How the series are lined up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompareParams {
    /// Added to the measured times to give the run's (s).
    pub time_offset: f64,
}

/// The difference at one measured time.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TimeRow {
    /// The measured time, s.
    pub t: f64,
    /// RMS of |u − u_m| over the points compared, cm/s.
    pub rms: f64,
    /// Largest |u − u_m|, cm/s.
    pub max: f64,
    /// ‖u − u_m‖ / ‖u_m‖.
    pub relative: f64,
    /// Mean through-plane velocity of the run, cm/s.
    pub mean_normal_run: f64,
    /// … and of the measurement.
    pub mean_normal_measured: f64,
}

/// The comparison of a run's plane with a measured series.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Comparison {
    /// The run's plane file.
    pub run: PathBuf,
    /// The measured file.
    pub measured: PathBuf,
    /// The run's grid: points per side and spacing (cm).
    pub grid: (usize, f64),
    /// Measured points compared (on the run's grid), and those left out.
    pub points_compared: usize,
    /// Measured points off the run's grid or plane.
    pub points_outside: usize,
    /// Measured times outside the run's.
    pub times_outside: usize,
    /// Per measured time inside the run's.
    pub rows: Vec<TimeRow>,
    /// Over all times and points: RMS of |u − u_m|, cm/s.
    pub rms: f64,
    /// … the largest |u − u_m|, cm/s.
    pub max: f64,
    /// … ‖u − u_m‖ / ‖u_m‖.
    pub relative: f64,
}

/// Compares the run's plane series `run` (from `run_path`) with `measured`.
///
/// # Errors
/// [`CouplerError::Output`] when the run's points are not a square grid, or when no measured
/// point or no measured time falls on the run's.
pub fn compare(
    run: &PlaneSeries,
    run_path: &Path,
    measured: &PlaneSeries,
    measured_path: &Path,
    params: CompareParams,
) -> Result<Comparison, CouplerError> {
    let grid = Grid::of(&run.points, run_path)?;
    let located: Vec<Option<([usize; 4], [f64; 4])>> =
        measured.points.iter().map(|&x| grid.locate(x)).collect();
    let compared = located.iter().filter(|l| l.is_some()).count();
    if compared == 0 {
        return Err(output_err(
            measured_path,
            format!(
                "no measured point lies on the run's plane grid ({} × {} points, spacing {} cm, from {:?})",
                grid.m, grid.m, grid.h, grid.origin
            ),
        ));
    }
    let mut rows = Vec::new();
    let (mut times_outside, mut e2, mut m2, mut max) = (0, 0.0, 0.0, 0.0_f64);
    let (t0, t1) = (run.times[0], *run.times.last().expect("checked"));
    for (j, &tm) in measured.times.iter().enumerate() {
        let t = tm + params.time_offset;
        let eps = 1e-9 * (1.0 + t.abs());
        if !(t >= t0 - eps && t <= t1 + eps) {
            times_outside += 1;
            continue;
        }
        // The run's outputs around t and the weight of the later.
        let k = run
            .times
            .partition_point(|&s| s <= t)
            .clamp(1, run.times.len())
            - 1;
        let (k, w) = if k + 1 < run.times.len() {
            (k, (t - run.times[k]) / (run.times[k + 1] - run.times[k]))
        } else {
            (k.saturating_sub(1), 1.0)
        };
        let at = |p: usize, c: usize| -> f64 {
            let a = run.velocity[k][3 * p + c];
            match run.velocity.get(k + 1) {
                Some(b) => (1.0 - w) * a + w * b[3 * p + c],
                None => a,
            }
        };
        let (mut se, mut sm, mut mx, mut nr, mut nm) = (0.0, 0.0, 0.0_f64, 0.0, 0.0);
        for (p, l) in located.iter().enumerate() {
            let Some((nodes, weights)) = l else { continue };
            let um: [f64; 3] = std::array::from_fn(|c| measured.velocity[j][3 * p + c]);
            let u: [f64; 3] = std::array::from_fn(|c| {
                nodes
                    .iter()
                    .zip(weights)
                    .map(|(&q, &wq)| wq * at(q, c))
                    .sum()
            });
            let d = sub(u, um);
            let d2 = dot(d, d);
            se += d2;
            sm += dot(um, um);
            mx = mx.max(d2.sqrt());
            nr += dot(u, grid.normal);
            nm += dot(um, grid.normal);
        }
        let n = compared as f64;
        rows.push(TimeRow {
            t: tm,
            rms: (se / n).sqrt(),
            max: mx,
            relative: if sm > 0.0 { (se / sm).sqrt() } else { f64::NAN },
            mean_normal_run: nr / n,
            mean_normal_measured: nm / n,
        });
        e2 += se;
        m2 += sm;
        max = max.max(mx);
    }
    if rows.is_empty() {
        return Err(output_err(
            measured_path,
            format!(
                "no measured time (offset by {} s) lies in the run's {t0}–{t1} s",
                params.time_offset
            ),
        ));
    }
    let n = (compared * rows.len()) as f64;
    Ok(Comparison {
        run: run_path.to_path_buf(),
        measured: measured_path.to_path_buf(),
        grid: (grid.m, grid.h),
        points_compared: compared,
        points_outside: measured.points.len() - compared,
        times_outside,
        rms: (e2 / n).sqrt(),
        max,
        relative: if m2 > 0.0 { (e2 / m2).sqrt() } else { f64::NAN },
        rows,
    })
}

/// PNG frames of a run's plane file `plane_file` (`fluid_plane_<name>.h5`): at each output
/// time the through-plane velocity u·n on the grid, blue (backward) to red (forward) on one
/// scale for the whole series (± its largest |u·n|), into `dir/frame_NNNNNN.png`. Returns
/// the number of frames.
///
/// # Errors
/// [`CouplerError::Output`] naming the plane file or the frame.
pub fn write_frames(plane_file: &Path, dir: &Path) -> Result<usize, CouplerError> {
    let run = PlaneSeries::read_run(plane_file)?;
    let grid = Grid::of(&run.points, plane_file)?;
    let normal: Vec<Vec<f64>> = run
        .velocity
        .iter()
        .map(|v| {
            v.chunks_exact(3)
                .map(|u| dot([u[0], u[1], u[2]], grid.normal))
                .collect()
        })
        .collect();
    let range = normal.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
    std::fs::create_dir_all(dir).map_err(|e| output_err(dir, e.to_string()))?;
    let name = plane_name(plane_file);
    for (k, (t, un)) in run.times.iter().zip(&normal).enumerate() {
        crate::plot::heat_map(
            &dir.join(format!("frame_{k:06}.png")),
            grid.m,
            un,
            range,
            &format!("plane {name}: u·n at t = {t:.4} s"),
            "cm/s",
        )?;
    }
    Ok(run.times.len())
}

/// Every plane of the run in `out`: its frames into `out/plane_<name>/` ([`write_frames`]).
/// Returns the planes drawn.
///
/// # Errors
/// The first plane's failure.
pub fn write_all_frames(out: &Path) -> Result<Vec<PathBuf>, CouplerError> {
    let mut drawn = Vec::new();
    for f in plane_files(out).unwrap_or_default() {
        let dir = out.join(format!("plane_{}", plane_name(&f)));
        write_frames(&f, &dir)?;
        drawn.push(dir);
    }
    Ok(drawn)
}

/// The plane files (`fluid_plane_<name>.h5`) of the run directory `dir`, by name.
fn plane_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("fluid_plane_") && n.ends_with(".h5"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The plane's name in a plane file's name.
fn plane_name(file: &Path) -> &str {
    file.file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.strip_prefix("fluid_plane_"))
        .unwrap_or("plane")
}

/// The run's plane file: `path` itself, or in a run directory its one
/// `fluid_plane_<name>.h5` (`plane` names it when there are several).
///
/// # Errors
/// [`CouplerError::Output`] when there is no such file, or several and no name.
pub fn run_plane_file(path: &Path, plane: Option<&str>) -> Result<PathBuf, CouplerError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    if let Some(name) = plane {
        let f = path.join(format!("fluid_plane_{name}.h5"));
        return if f.is_file() {
            Ok(f)
        } else {
            Err(output_err(&f, "no such plane file in the run"))
        };
    }
    let mut found = plane_files(path).map_err(|e| output_err(path, e.to_string()))?;
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(output_err(
            path,
            "the run wrote no plane (`[[participant.params.plane]]`)",
        )),
        _ => Err(output_err(
            path,
            format!(
                "the run wrote {} planes; name one with --plane ({})",
                found.len(),
                found
                    .iter()
                    .map(|p| plane_name(p))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

#[cfg(test)]
#[path = "planes_tests.rs"]
mod tests;
