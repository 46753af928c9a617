//! The valve's geometric open area: the part of the orifice disk that no leaflet covers,
//! seen along the valve's axis (the projected, or geometric, orifice area GOA; the Gorlin
//! EOA is the fluid's figure of the same opening).
//!
//! The orifice is the disk of radius R about the axis through `origin` along `normal` (for
//! the default root, the annulus: R = half the annulus diameter). The leaflets' midsurfaces,
//! tessellated into triangles in their current configuration, are projected onto the disk's
//! plane; the disk is cut into n × n square cells of side h = 2R/n, and a cell whose centre
//! lies in the disk and in no projected triangle is open. The open area is h² times their
//! count: its error is of the order of the perimeters of the disk and of the leaflets'
//! shadows times h (first order in h), 2πR·h ≈ 0.03 cm² for R = 1.3 cm and n = 256.
//!
//! A run with `[participant.params.orifice]` records `open_area` at every step; for a run
//! without one, [`series_open_area`] (the command `shell-proc open-area shell.h5 --radius R`)
//! measures it afterwards at each output of `shell.h5`, on the same tessellation.

use std::path::Path;

use iga::output::{CellKind, SeriesReader};
use serde::Deserialize;

use crate::ShellError;

/// `[participant.params.orifice]`: the disk the open area is measured on.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OrificeSpec {
    /// A point on the valve's axis, cm.
    #[serde(default)]
    pub origin: [f64; 3],
    /// The axis (towards the aorta); normalized on use.
    #[serde(default = "axis")]
    pub normal: [f64; 3],
    /// The disk's radius, cm.
    pub radius: f64,
    /// Cells per side of the disk's square.
    #[serde(default = "cells")]
    pub cells: usize,
}

fn axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

fn cells() -> usize {
    256
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The disk, ready to measure.
#[derive(Clone, Debug)]
pub struct Orifice {
    origin: [f64; 3],
    e1: [f64; 3],
    e2: [f64; 3],
    radius: f64,
    n: usize,
    /// Per cell, covered by a leaflet (scratch of [`Orifice::open_area`]).
    covered: Vec<bool>,
}

impl Orifice {
    /// The disk of `spec`.
    ///
    /// # Errors
    /// [`ShellError::Parameter`] naming `orifice.*` for a zero or non-finite axis, a
    /// non-positive radius or fewer than 8 cells.
    pub fn new(spec: &OrificeSpec) -> Result<Self, ShellError> {
        let l = dot(spec.normal, spec.normal).sqrt();
        if !(l.is_finite() && l > 0.0) {
            return Err(ShellError::param(
                "orifice.normal",
                format!("{:?}: a non-zero finite vector", spec.normal),
            ));
        }
        if !(spec.radius.is_finite() && spec.radius > 0.0) {
            return Err(ShellError::param(
                "orifice.radius",
                format!("{}: a positive length in cm", spec.radius),
            ));
        }
        if spec.cells < 8 || spec.cells > 4096 {
            return Err(ShellError::param(
                "orifice.cells",
                format!("{}: between 8 and 4096", spec.cells),
            ));
        }
        if spec.origin.iter().any(|v| !v.is_finite()) {
            return Err(ShellError::param("orifice.origin", "must be finite".into()));
        }
        let n = spec.normal.map(|v| v / l);
        let k = (0..3)
            .min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
            .expect("three axes");
        let mut a = [0.0; 3];
        a[k] = 1.0;
        let d = dot(a, n);
        let e1 = [a[0] - d * n[0], a[1] - d * n[1], a[2] - d * n[2]];
        let le = dot(e1, e1).sqrt();
        let e1 = e1.map(|v| v / le);
        Ok(Self {
            origin: spec.origin,
            e1,
            e2: cross(n, e1),
            radius: spec.radius,
            n: spec.cells,
            covered: vec![false; spec.cells * spec.cells],
        })
    }

    /// The disk's area as the cells measure it (the open area with no leaflet), cm².
    pub fn disk_area(&self) -> f64 {
        let h = 2.0 * self.radius / self.n as f64;
        (0..self.n * self.n).filter(|&k| self.in_disk(k)).count() as f64 * h * h
    }

    fn centre(&self, k: usize) -> (f64, f64) {
        let h = 2.0 * self.radius / self.n as f64;
        let (i, j) = (k % self.n, k / self.n);
        (
            -self.radius + (i as f64 + 0.5) * h,
            -self.radius + (j as f64 + 0.5) * h,
        )
    }

    fn in_disk(&self, k: usize) -> bool {
        let (a, b) = self.centre(k);
        a * a + b * b <= self.radius * self.radius
    }

    /// The open area, cm², of the disk under the triangles `triangles` (each three indices
    /// into `points`, the surfaces' current points).
    pub fn open_area(&mut self, points: &[[f64; 3]], triangles: &[[usize; 3]]) -> f64 {
        let (r, n) = (self.radius, self.n);
        let h = 2.0 * r / n as f64;
        self.covered.iter_mut().for_each(|c| *c = false);
        let plane: Vec<(f64, f64)> = points
            .iter()
            .map(|&x| {
                let d = [
                    x[0] - self.origin[0],
                    x[1] - self.origin[1],
                    x[2] - self.origin[2],
                ];
                (dot(d, self.e1), dot(d, self.e2))
            })
            .collect();
        for t in triangles {
            let [p, q, s] = t.map(|i| plane[i]);
            let det = (q.0 - p.0) * (s.1 - p.1) - (s.0 - p.0) * (q.1 - p.1);
            if det.abs() < 1e-300 {
                continue;
            }
            // Cells whose centres may lie in the triangle.
            let cell = |v: f64| ((v + r) / h - 0.5).floor();
            let range = |a: f64, b: f64, c: f64| {
                let lo = cell(a.min(b).min(c)).max(0.0) as usize;
                let hi = (cell(a.max(b).max(c)) + 1.0).clamp(0.0, (n - 1) as f64) as usize;
                lo..=hi
            };
            for j in range(p.1, q.1, s.1) {
                for i in range(p.0, q.0, s.0) {
                    let k = i + n * j;
                    if self.covered[k] {
                        continue;
                    }
                    let (x, y) = self.centre(k);
                    // Barycentric coordinates of the centre.
                    let l1 = ((q.0 - x) * (s.1 - y) - (s.0 - x) * (q.1 - y)) / det;
                    let l2 = ((s.0 - x) * (p.1 - y) - (p.0 - x) * (s.1 - y)) / det;
                    let l3 = 1.0 - l1 - l2;
                    // (A centre on an edge shared by two triangles is in both.)
                    let eps = -1e-12;
                    if l1 >= eps && l2 >= eps && l3 >= eps {
                        self.covered[k] = true;
                    }
                }
            }
        }
        (0..n * n)
            .filter(|&k| !self.covered[k] && self.in_disk(k))
            .count() as f64
            * h
            * h
    }
}

/// The triangles of a tessellation's cells (`nodes` indices per cell; quadrilaterals are
/// split along a diagonal).
pub fn triangles(cells: &[i64], nodes: usize) -> Vec<[usize; 3]> {
    let mut out = Vec::new();
    for c in cells.chunks_exact(nodes) {
        let c: Vec<usize> = c.iter().map(|&i| i as usize).collect();
        match nodes {
            3 => out.push([c[0], c[1], c[2]]),
            4 => {
                out.push([c[0], c[1], c[2]]);
                out.push([c[0], c[2], c[3]]);
            }
            _ => {
                for k in 1..nodes - 1 {
                    out.push([c[0], c[k], c[k + 1]]);
                }
            }
        }
    }
    out
}

/// The open area at each output of the shell series `path` (a run's `shell.h5`): (output
/// time, cm²) per output, its quadrilaterals split into triangles as the participant does.
///
/// # Errors
/// [`ShellError::Parameter`] for a bad disk (as [`Orifice::new`]) or a series of volume
/// cells; [`ShellError::Iga`] naming the file when it cannot be read.
pub fn series_open_area(path: &Path, spec: &OrificeSpec) -> Result<Vec<(f64, f64)>, ShellError> {
    let mut orifice = Orifice::new(spec)?;
    let series = SeriesReader::open(path)?;
    if series.kind() != CellKind::Quadrilateral {
        return Err(ShellError::Iga(iga::IgaError::Output {
            path: path.display().to_string(),
            detail: "a series of volume cells: the open area needs a shell's surface series \
                     (shell.h5)"
                .into(),
        }));
    }
    let tri = triangles(series.cells(), 4);
    (0..series.times().len())
        .map(|k| {
            let flat = series.geometry(k)?;
            let points: Vec<[f64; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            Ok((series.times()[k], orifice.open_area(&points, &tri)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(normal: [f64; 3], cells: usize) -> OrificeSpec {
        OrificeSpec {
            origin: [0.2, -0.1, 0.5],
            normal,
            radius: 1.3,
            cells,
        }
    }

    /// A square of side `s` about the axis, at height `z` along it, tilted by nothing.
    fn square(o: &Orifice, s: f64, z: f64) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
        let n = cross(o.e1, o.e2);
        let at = |a: f64, b: f64| -> [f64; 3] {
            std::array::from_fn(|c| o.origin[c] + a * o.e1[c] + b * o.e2[c] + z * n[c])
        };
        let h = 0.5 * s;
        (
            vec![at(-h, -h), at(h, -h), at(h, h), at(-h, h)],
            triangles(&[0, 1, 2, 3], 4),
        )
    }

    #[test]
    fn an_empty_disk_is_open_and_the_cells_converge_to_its_area() {
        let exact = std::f64::consts::PI * 1.3 * 1.3;
        let mut errors = Vec::new();
        for cells in [64, 128, 256, 512] {
            let mut o = Orifice::new(&spec([0.3, 0.2, 1.0], cells)).unwrap();
            let a = o.open_area(&[], &[]);
            assert_eq!(a, o.disk_area());
            errors.push((a - exact).abs());
        }
        eprintln!("open area of the empty disk, error by cells 64..512: {errors:?}");
        // Within the boundary cells: 2πR h.
        for (e, cells) in errors.iter().zip([64, 128, 256, 512]) {
            let h = 2.6 / cells as f64;
            assert!(*e < 2.0 * std::f64::consts::PI * 1.3 * h, "{e} at {cells}");
        }
        // Reached at 256 cells: 4.0e-4 cm² of 5.31 (the cells cut by the circle, in and out,
        // cancel in part).
        assert!(errors[2] < 1e-3, "{errors:?}");
    }

    #[test]
    fn a_square_seen_along_the_axis_hides_its_area_at_any_height() {
        for normal in [[0.0, 0.0, 1.0], [0.3, 0.2, 1.0]] {
            let mut o = Orifice::new(&spec(normal, 256)).unwrap();
            let disk = o.disk_area();
            for z in [-0.7, 0.0, 2.0] {
                let (p, t) = square(&o, 1.2, z);
                let hidden = disk - o.open_area(&p, &t);
                let h = 2.6 / 256.0;
                // 1.44 cm², within its perimeter's cells.
                assert!((hidden - 1.44).abs() < 4.0 * 1.2 * h, "{hidden} at z = {z}");
            }
            // A square beyond the disk hides it all; two leaflets overlapping count once.
            let (p, t) = square(&o, 3.0, 0.1);
            assert_eq!(o.open_area(&p, &t), 0.0);
            let (mut p, mut t) = square(&o, 1.2, 0.0);
            let (q, u) = square(&o, 1.2, 0.4);
            t.extend(u.iter().map(|tr| tr.map(|i| i + p.len())));
            p.extend(q);
            let hidden = disk - o.open_area(&p, &t);
            assert!((hidden - 1.44).abs() < 4.0 * 1.2 * 2.6 / 256.0, "{hidden}");
        }
    }

    /// A series of a square that slides off the disk: its open area at each output is the
    /// disk less the square's part in it, as measured on the points directly.
    #[test]
    fn a_series_open_area_follows_its_outputs() {
        use iga::output::{Tessellation, XdmfWriter};
        let dir = std::env::temp_dir().join(format!("orifice-series-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let s = spec([0.0, 0.0, 1.0], 256);
        let mut o = Orifice::new(&s).unwrap();
        let (square, _) = square(&o, 1.2, 0.3);
        let flat: Vec<f64> = square.iter().flatten().copied().collect();
        let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..4).map(|i| (vec![i], vec![1.0])).collect();
        let tess = Tessellation::from_rows(CellKind::Quadrilateral, &rows, vec![0, 1, 2, 3]);
        let mut w = XdmfWriter::create(&dir, "shell", &tess, &flat).unwrap();
        // At rest (the reference geometry), then moved by 1 and by 3 cm along x.
        w.write_step(0.0, None, &[]).unwrap();
        let moved = |dx: f64| -> Vec<f64> {
            flat.chunks_exact(3)
                .flat_map(|c| [c[0] + dx, c[1], c[2]])
                .collect()
        };
        w.write_step(0.1, Some(&moved(1.0)), &[]).unwrap();
        w.write_step(0.2, Some(&moved(3.0)), &[]).unwrap();
        drop(w);
        let got = series_open_area(&dir.join("shell.h5"), &s).unwrap();
        let disk = o.disk_area();
        let mut at = |dx: f64| {
            let m = moved(dx);
            let p: Vec<[f64; 3]> = m.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            o.open_area(&p, &triangles(&[0, 1, 2, 3], 4))
        };
        assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), [0.0, 0.1, 0.2]);
        assert_eq!(got[0].1, at(0.0));
        assert_eq!(got[1].1, at(1.0));
        assert_eq!(got[2].1, disk, "the square off the disk");
        // At rest it hides its 1.44 cm² (within its perimeter's cells).
        assert!(
            (disk - got[0].1 - 1.44).abs() < 4.0 * 1.2 * 2.6 / 256.0,
            "{got:?}"
        );
        assert!(got[1].1 > got[0].1 && got[1].1 < disk, "{got:?}");
        // A file that is not there is named.
        let e = series_open_area(&dir.join("absent.h5"), &s)
            .unwrap_err()
            .to_string();
        assert!(e.contains("absent.h5"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_disks_are_refused_by_name() {
        let e = Orifice::new(&spec([0.0; 3], 256)).unwrap_err().to_string();
        assert!(e.contains("orifice.normal"), "{e}");
        let mut s = spec([0.0, 0.0, 1.0], 256);
        s.radius = -1.0;
        let e = Orifice::new(&s).unwrap_err().to_string();
        assert!(e.contains("orifice.radius"), "{e}");
        let e = Orifice::new(&spec([0.0, 0.0, 1.0], 4))
            .unwrap_err()
            .to_string();
        assert!(e.contains("orifice.cells"), "{e}");
    }
}
