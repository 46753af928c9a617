//! Output for ParaView: spline fields sampled on a tessellation of every element (n × n × n
//! sub-hexahedra per volume element, n × n quadrilaterals per surface element), written as HDF5
//! datasets with an XDMF 3 index (a temporal collection; a moving geometry gets one dataset per
//! step, since ParaView's XDMF3 reader ignores hyperslabs).
//!
//! The tessellation stores, per sample point, the non-zero rational basis values Rₐ(ξ) and the
//! global indices a, so that sampling a field with coefficients c is one sparse product
//! Σₐ Rₐ c_a. The basis does not depend on the control points, so a deformed geometry is
//! sampled the same way from the deformed control points (or reference + displacement).
//!
//! Files: `<stem>.h5` holds `/mesh/topology` (cells × 8 or 4, 0-based), `/mesh/geometry`
//! (points × 3, reference), `/geometry/<step>` (moved points) and `/fields/<name>/<step>`;
//! `<stem>.xdmf` is rewritten (to a temporary file, then renamed) after every step, and the HDF5
//! file flushed, so a run that stops keeps every step written so far.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::basis::BasisEval;
use crate::knots::{IgaError, KnotVector};
use crate::multipatch::{Multipatch, local_index};
use crate::surface::NurbsSurface;

/// Cell type of a tessellation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellKind {
    /// 8-node hexahedra (VTK/XDMF node order).
    Hexahedron,
    /// 4-node quadrilaterals.
    Quadrilateral,
}

impl CellKind {
    fn nodes(self) -> usize {
        match self {
            Self::Hexahedron => 8,
            Self::Quadrilateral => 4,
        }
    }

    fn xdmf(self) -> &'static str {
        match self {
            Self::Hexahedron => "Hexahedron",
            Self::Quadrilateral => "Quadrilateral",
        }
    }
}

/// Sample points of a spline space with their basis rows, and the cells joining them.
#[derive(Clone, Debug)]
pub struct Tessellation {
    kind: CellKind,
    row_ptr: Vec<usize>,
    nodes: Vec<u32>,
    values: Vec<f64>,
    cells: Vec<i64>,
}

/// Parameter values of a direction: every knot span cut into `n` equal parts.
fn params(kv: &KnotVector, n: usize) -> Vec<f64> {
    let mut t = Vec::new();
    for (_, a, b) in kv.elements() {
        for k in 0..n {
            t.push(a + (b - a) * k as f64 / n as f64);
        }
    }
    t.push(kv.domain().1);
    t
}

/// Basis values of every function at every parameter, as (first index, values).
fn rows_1d(kv: &KnotVector, t: &[f64]) -> Vec<(usize, Vec<f64>)> {
    let mut e = BasisEval::new(kv, 0);
    let p = kv.degree();
    t.iter()
        .map(|&u| {
            let s = e.eval(kv, u);
            (s - p, e.derivative(0).to_vec())
        })
        .collect()
}

impl Tessellation {
    /// Every element of every patch of `mp` cut into n³ sub-hexahedra (points are shared
    /// within a patch, repeated across patch interfaces).
    ///
    /// # Panics
    /// If `n` is 0.
    pub fn volume(mp: &Multipatch, n: usize) -> Self {
        assert!(n > 0, "at least one subdivision");
        let mut t = Self {
            kind: CellKind::Hexahedron,
            row_ptr: vec![0],
            nodes: Vec::new(),
            values: Vec::new(),
            cells: Vec::new(),
        };
        for (pi, p) in mp.patches().iter().enumerate() {
            let nb = p.num_basis();
            let g = mp.global(pi);
            let par: Vec<Vec<f64>> = (0..3).map(|d| params(&p.knots()[d], n)).collect();
            let rows: Vec<_> = (0..3).map(|d| rows_1d(&p.knots()[d], &par[d])).collect();
            let first = (t.row_ptr.len() - 1) as i64;
            let m = [par[0].len(), par[1].len(), par[2].len()];
            for (s2, r2) in &rows[2] {
                for (s1, r1) in &rows[1] {
                    for (s0, r0) in &rows[0] {
                        let (mut num, mut w) = (Vec::new(), 0.0);
                        for (c, b2) in r2.iter().enumerate() {
                            for (bq, b1) in r1.iter().enumerate() {
                                for (a, b0) in r0.iter().enumerate() {
                                    let i = local_index([s0 + a, s1 + bq, s2 + c], nb);
                                    let v = b0 * b1 * b2 * p.weights()[i];
                                    if v != 0.0 {
                                        num.push((g[i], v));
                                        w += v;
                                    }
                                }
                            }
                        }
                        for (node, v) in num {
                            t.nodes.push(node as u32);
                            t.values.push(v / w);
                        }
                        t.row_ptr.push(t.nodes.len());
                    }
                }
            }
            let id = |i: usize, j: usize, k: usize| first + (i + m[0] * (j + m[1] * k)) as i64;
            for k in 0..m[2] - 1 {
                for j in 0..m[1] - 1 {
                    for i in 0..m[0] - 1 {
                        t.cells.extend_from_slice(&[
                            id(i, j, k),
                            id(i + 1, j, k),
                            id(i + 1, j + 1, k),
                            id(i, j + 1, k),
                            id(i, j, k + 1),
                            id(i + 1, j, k + 1),
                            id(i + 1, j + 1, k + 1),
                            id(i, j + 1, k + 1),
                        ]);
                    }
                }
            }
        }
        t
    }

    /// Every element of every surface patch cut into n² quadrilaterals; `numbering[p][i]` is
    /// the global index of control point i of patch p.
    ///
    /// # Panics
    /// If `n` is 0 or a numbering does not fit its patch.
    pub fn surface(patches: &[NurbsSurface<3>], numbering: &[Vec<usize>], n: usize) -> Self {
        assert!(n > 0, "at least one subdivision");
        let mut t = Self {
            kind: CellKind::Quadrilateral,
            row_ptr: vec![0],
            nodes: Vec::new(),
            values: Vec::new(),
            cells: Vec::new(),
        };
        for (p, g) in patches.iter().zip(numbering) {
            let (ku, kv) = p.knot_vectors();
            assert_eq!(g.len(), p.weights().len(), "numbering of the patch");
            let nu = ku.num_basis();
            let (pu, pv) = (params(ku, n), params(kv, n));
            let (ru, rv) = (rows_1d(ku, &pu), rows_1d(kv, &pv));
            let first = (t.row_ptr.len() - 1) as i64;
            for (s1, r1) in &rv {
                for (s0, r0) in &ru {
                    let (mut num, mut w) = (Vec::new(), 0.0);
                    for (bq, b1) in r1.iter().enumerate() {
                        for (a, b0) in r0.iter().enumerate() {
                            let i = (s0 + a) + nu * (s1 + bq);
                            let v = b0 * b1 * p.weights()[i];
                            if v != 0.0 {
                                num.push((g[i], v));
                                w += v;
                            }
                        }
                    }
                    for (node, v) in num {
                        t.nodes.push(node as u32);
                        t.values.push(v / w);
                    }
                    t.row_ptr.push(t.nodes.len());
                }
            }
            let mu = pu.len();
            let id = |i: usize, j: usize| first + (i + mu * j) as i64;
            for j in 0..pv.len() - 1 {
                for i in 0..mu - 1 {
                    t.cells.extend_from_slice(&[
                        id(i, j),
                        id(i + 1, j),
                        id(i + 1, j + 1),
                        id(i, j + 1),
                    ]);
                }
            }
        }
        t
    }

    /// A tessellation from explicit sample rows (global indices and basis values of each
    /// point, e.g. of points located in a mesh; an empty row samples to zero) and cells
    /// (flat, `kind`'s node count per cell, 0-based point indices).
    ///
    /// # Panics
    /// If a row's indices and values differ in length, or a cell is incomplete or names a
    /// point that does not exist.
    pub fn from_rows(kind: CellKind, rows: &[(Vec<usize>, Vec<f64>)], cells: Vec<i64>) -> Self {
        assert!(
            cells.len().is_multiple_of(kind.nodes()),
            "whole cells of {} nodes",
            kind.nodes()
        );
        assert!(
            cells.iter().all(|&c| c >= 0 && (c as usize) < rows.len()),
            "cells name existing points"
        );
        let mut t = Self {
            kind,
            row_ptr: vec![0],
            nodes: Vec::new(),
            values: Vec::new(),
            cells,
        };
        for (nodes, values) in rows {
            assert_eq!(nodes.len(), values.len(), "one value per index");
            t.nodes.extend(nodes.iter().map(|&a| a as u32));
            t.values.extend_from_slice(values);
            t.row_ptr.push(t.nodes.len());
        }
        t
    }

    /// The tessellation of `mp` with `n` subdivisions per element edge ([`volume`](Self::volume))
    /// and its points' reference positions (points × 3), what an [`XdmfWriter`] is created
    /// with.
    pub fn volume_with_geometry(mp: &Multipatch, n: usize) -> (Self, Vec<f64>) {
        let tess = Self::volume(mp, n);
        let (pts, _) = mp.global_points();
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        let mut geom = Vec::new();
        tess.sample(&flat, 3, &mut geom);
        (tess, geom)
    }

    /// Number of sample points.
    pub fn num_points(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Number of cells.
    pub fn num_cells(&self) -> usize {
        self.cells.len() / self.kind.nodes()
    }

    /// The cell type.
    pub fn kind(&self) -> CellKind {
        self.kind
    }

    /// Cell connectivity, flat.
    pub fn cells(&self) -> &[i64] {
        &self.cells
    }

    /// Samples a field with `nc` components per control point (interleaved) into `out`
    /// (points × nc, interleaved).
    pub fn sample(&self, c: &[f64], nc: usize, out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.num_points() * nc, 0.0);
        for i in 0..self.num_points() {
            for k in self.row_ptr[i]..self.row_ptr[i + 1] {
                let (a, v) = (self.nodes[k] as usize, self.values[k]);
                for comp in 0..nc {
                    out[i * nc + comp] += v * c[a * nc + comp];
                }
            }
        }
    }

    /// Samples control points (e.g. the deformed ones) into points × 3.
    pub fn sample_points(&self, x: &[[f64; 3]]) -> Vec<f64> {
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let mut out = Vec::new();
        self.sample(&flat, 3, &mut out);
        out
    }
}

fn h5(path: &Path) -> impl Fn(hdf5::Error) -> IgaError + '_ {
    move |e| IgaError::Output {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

struct Step {
    time: f64,
    geometry: String,
    attributes: Vec<(String, usize, String)>,
}

/// The dataset of the output times (one per `write_step`).
const TIMES: &str = "times";

/// An HDF5 + XDMF time series over one tessellation.
pub struct XdmfWriter {
    h5_path: PathBuf,
    xdmf_path: PathBuf,
    file: hdf5::File,
    kind: CellKind,
    points: usize,
    cells: usize,
    steps: Vec<Step>,
}

impl XdmfWriter {
    /// Creates `<dir>/<stem>.h5` and `<dir>/<stem>.xdmf` with the mesh of `tess` and the
    /// reference geometry `geometry` (points × 3, e.g. [`Tessellation::sample_points`]).
    ///
    /// # Errors
    /// [`IgaError::Output`] naming the file.
    ///
    /// # Panics
    /// If `geometry` does not have points × 3 entries.
    pub fn create(
        dir: &Path,
        stem: &str,
        tess: &Tessellation,
        geometry: &[f64],
    ) -> Result<Self, IgaError> {
        assert_eq!(
            geometry.len(),
            tess.num_points() * 3,
            "points × 3 coordinates"
        );
        let h5_path = dir.join(format!("{stem}.h5"));
        let xdmf_path = dir.join(format!("{stem}.xdmf"));
        let path_for_errors = h5_path.clone();
        let e = h5(&path_for_errors);
        let file = hdf5::File::create(&h5_path).map_err(&e)?;
        let mesh = file.create_group("mesh").map_err(&e)?;
        mesh.new_dataset::<i64>()
            .shape((tess.num_cells(), tess.kind.nodes()))
            .create("topology")
            .map_err(&e)?
            .write_raw(tess.cells())
            .map_err(&e)?;
        mesh.new_dataset::<f64>()
            .shape((tess.num_points(), 3))
            .create("geometry")
            .map_err(&e)?
            .write_raw(geometry)
            .map_err(&e)?;
        file.create_group("geometry").map_err(&e)?;
        file.create_group("fields").map_err(&e)?;
        file.new_dataset::<f64>()
            .chunk(64)
            .shape(0..)
            .create(TIMES)
            .map_err(&e)?;
        file.flush().map_err(&e)?;
        Ok(Self {
            h5_path,
            xdmf_path,
            file,
            kind: tess.kind,
            points: tess.num_points(),
            cells: tess.num_cells(),
            steps: Vec::new(),
        })
    }

    /// Opens the series `<dir>/<stem>.h5` of a run being resumed from a checkpoint at time
    /// `t`: its output times up to `t` are kept, the later ones (written after the
    /// checkpoint by the run that stopped) dropped, and the index rewritten; the next
    /// [`write_step`](Self::write_step) appends. `None` when there is no such file (the
    /// run had written nothing yet).
    ///
    /// # Errors
    /// [`IgaError::Output`] naming the file: unreadable, or not a series this writer wrote.
    pub fn reopen(dir: &Path, stem: &str, t: f64) -> Result<Option<Self>, IgaError> {
        let h5_path = dir.join(format!("{stem}.h5"));
        let xdmf_path = dir.join(format!("{stem}.xdmf"));
        if !h5_path.is_file() {
            return Ok(None);
        }
        let path_for_errors = h5_path.clone();
        let e = h5(&path_for_errors);
        let bad = |detail: String| IgaError::Output {
            path: path_for_errors.display().to_string(),
            detail,
        };
        let file = hdf5::File::open_rw(&h5_path).map_err(&e)?;
        let topo = file.dataset("mesh/topology").map_err(&e)?.shape();
        let points = file.dataset("mesh/geometry").map_err(&e)?.shape()[0];
        let kind = match topo.get(1) {
            Some(8) => CellKind::Hexahedron,
            Some(4) => CellKind::Quadrilateral,
            n => return Err(bad(format!("cells of {n:?} nodes"))),
        };
        let times_ds = file
            .dataset(TIMES)
            .map_err(|_| bad("no output times: written by an older valsalva".into()))?;
        let times: Vec<f64> = times_ds.read_raw().map_err(&e)?;
        let keep = times
            .iter()
            .take_while(|&&x| x <= t + 1e-12 * t.abs())
            .count();
        let geometry = file.group("geometry").map_err(&e)?;
        let fields = file.group("fields").map_err(&e)?;
        let names = fields.member_names().map_err(&e)?;
        for k in keep..times.len() {
            let step = format!("{k:06}");
            if geometry.link_exists(&step) {
                geometry.unlink(&step).map_err(&e)?;
            }
            for n in &names {
                let g = fields.group(n).map_err(&e)?;
                if g.link_exists(&step) {
                    g.unlink(&step).map_err(&e)?;
                }
            }
        }
        times_ds.resize(keep).map_err(&e)?;
        let mut steps = Vec::with_capacity(keep);
        for (k, &time) in times.iter().take(keep).enumerate() {
            let step = format!("{k:06}");
            let geometry_path = if geometry.link_exists(&step) {
                format!("/geometry/{step}")
            } else {
                "/mesh/geometry".to_owned()
            };
            let mut attributes = Vec::new();
            for n in &names {
                let g = fields.group(n).map_err(&e)?;
                if g.link_exists(&step) {
                    let nc = g.dataset(&step).map_err(&e)?.shape().get(1).copied();
                    attributes.push((n.clone(), nc.unwrap_or(1), format!("/fields/{n}/{step}")));
                }
            }
            attributes.sort();
            steps.push(Step {
                time,
                geometry: geometry_path,
                attributes,
            });
        }
        file.flush().map_err(&e)?;
        let w = Self {
            h5_path,
            xdmf_path,
            file,
            kind,
            points,
            cells: topo[0],
            steps,
        };
        w.write_index()?;
        Ok(Some(w))
    }

    /// The output times written.
    pub fn times(&self) -> Vec<f64> {
        self.steps.iter().map(|s| s.time).collect()
    }

    /// The XDMF index file.
    pub fn xdmf_path(&self) -> &Path {
        &self.xdmf_path
    }

    /// The HDF5 file.
    pub fn h5_path(&self) -> &Path {
        &self.h5_path
    }

    /// Writes one output time: the moved geometry (None: the reference) and the fields, each
    /// (name, components 1/3/6/9, points × components values); then flushes and rewrites the
    /// index.
    ///
    /// # Errors
    /// [`IgaError::Output`], also for a field of the wrong length or component count, or a
    /// name that is not a plain identifier.
    pub fn write_step(
        &mut self,
        time: f64,
        geometry: Option<&[f64]>,
        fields: &[(&str, usize, &[f64])],
    ) -> Result<(), IgaError> {
        let e = h5(&self.h5_path);
        let bad = |detail: String| IgaError::Output {
            path: self.h5_path.display().to_string(),
            detail,
        };
        let k = self.steps.len();
        let step = format!("{k:06}");
        let geometry_path = match geometry {
            None => "/mesh/geometry".to_owned(),
            Some(g) => {
                if g.len() != self.points * 3 {
                    return Err(bad(format!(
                        "geometry of step {k}: {} values for {} points",
                        g.len(),
                        self.points
                    )));
                }
                let g_grp = self.file.group("geometry").map_err(&e)?;
                g_grp
                    .new_dataset::<f64>()
                    .shape((self.points, 3))
                    .create(step.as_str())
                    .map_err(&e)?
                    .write_raw(g)
                    .map_err(&e)?;
                format!("/geometry/{step}")
            }
        };
        let mut attributes = Vec::new();
        for &(name, nc, values) in fields {
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(bad(format!(
                    "field name {name:?} is not a plain identifier"
                )));
            }
            if ![1, 3, 6, 9].contains(&nc) || values.len() != self.points * nc {
                return Err(bad(format!(
                    "field {name} of step {k}: {} values, {nc} components for {} points",
                    values.len(),
                    self.points
                )));
            }
            let fg = self.file.group("fields").map_err(&e)?;
            let grp = match fg.group(name) {
                Ok(g) => g,
                Err(_) => fg.create_group(name).map_err(&e)?,
            };
            grp.new_dataset::<f64>()
                .shape((self.points, nc))
                .create(step.as_str())
                .map_err(&e)?
                .write_raw(values)
                .map_err(&e)?;
            attributes.push((name.to_owned(), nc, format!("/fields/{name}/{step}")));
        }
        let times = self.file.dataset(TIMES).map_err(&e)?;
        times.resize(k + 1).map_err(&e)?;
        times.write_slice(&[time][..], k..k + 1).map_err(&e)?;
        self.file.flush().map_err(&e)?;
        // Named order, so that an index rebuilt by `reopen` reads the same.
        attributes.sort();
        self.steps.push(Step {
            time,
            geometry: geometry_path,
            attributes,
        });
        self.write_index()
    }

    fn write_index(&self) -> Result<(), IgaError> {
        let h5name = self
            .h5_path
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let nn = self.kind.nodes();
        let mut x = String::new();
        x.push_str("<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\" xmlns:xi=\"http://www.w3.org/2001/XInclude\">\n  <Domain>\n    <Grid Name=\"TimeSeries\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
        for (k, s) in self.steps.iter().enumerate() {
            let _ = write!(
                x,
                "      <Grid Name=\"mesh_{k}\" GridType=\"Uniform\">\n        <Time Value=\"{:e}\"/>\n        <Topology TopologyType=\"{}\" NumberOfElements=\"{}\">\n          <DataItem Dimensions=\"{} {nn}\" NumberType=\"Int\" Precision=\"8\" Format=\"HDF\">{h5name}:/mesh/topology</DataItem>\n        </Topology>\n        <Geometry GeometryType=\"XYZ\">\n          <DataItem Dimensions=\"{} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{h5name}:{}</DataItem>\n        </Geometry>\n",
                s.time,
                self.kind.xdmf(),
                self.cells,
                self.cells,
                self.points,
                s.geometry
            );
            for (name, nc, path) in &s.attributes {
                let ty = match nc {
                    1 => "Scalar",
                    3 => "Vector",
                    6 => "Tensor6",
                    _ => "Tensor",
                };
                let _ = write!(
                    x,
                    "        <Attribute Name=\"{name}\" AttributeType=\"{ty}\" Center=\"Node\">\n          <DataItem Dimensions=\"{} {nc}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{h5name}:{path}</DataItem>\n        </Attribute>\n",
                    self.points
                );
            }
            x.push_str("      </Grid>\n");
        }
        x.push_str("    </Grid>\n  </Domain>\n</Xdmf>\n");
        let tmp = self.xdmf_path.with_extension("xdmf.tmp");
        let io = |err: std::io::Error| IgaError::Output {
            path: self.xdmf_path.display().to_string(),
            detail: err.to_string(),
        };
        std::fs::write(&tmp, x).map_err(io)?;
        std::fs::rename(&tmp, &self.xdmf_path).map_err(io)
    }
}

/// A series written by an [`XdmfWriter`], read back: its mesh, output times and moved
/// geometry (for post-processing a run's results, e.g. `shell-proc open-area`).
///
/// The file is opened read-only without HDF5's file lock, so a series a run is still writing
/// can be read, at best effort (not HDF5's single-writer/multiple-reader mode): its times are
/// those flushed when it was opened, and an output being written may be missing.
pub struct SeriesReader {
    path: PathBuf,
    file: hdf5::File,
    kind: CellKind,
    cells: Vec<i64>,
    points: usize,
    times: Vec<f64>,
}

impl SeriesReader {
    /// Opens `<stem>.h5` at `path`.
    ///
    /// # Errors
    /// [`IgaError::Output`] naming the file: absent, unreadable, or not a series an
    /// [`XdmfWriter`] wrote.
    pub fn open(path: &Path) -> Result<Self, IgaError> {
        let e = h5(path);
        let bad = |detail: String| IgaError::Output {
            path: path.display().to_string(),
            detail,
        };
        if !path.is_file() {
            return Err(bad("no such file".into()));
        }
        let file = hdf5::File::with_options()
            .with_fapl(|p| p.file_locking(false))
            .open(path)
            .map_err(&e)?;
        let topology = file
            .dataset("mesh/topology")
            .map_err(|_| bad("no /mesh/topology: not a series valsalva wrote".into()))?;
        let kind = match topology.shape().get(1) {
            Some(8) => CellKind::Hexahedron,
            Some(4) => CellKind::Quadrilateral,
            n => return Err(bad(format!("cells of {n:?} nodes"))),
        };
        let cells: Vec<i64> = topology.read_raw().map_err(&e)?;
        let points = file
            .dataset("mesh/geometry")
            .map_err(|_| bad("no /mesh/geometry: not a series valsalva wrote".into()))?
            .shape()[0];
        if let Some(c) = cells.iter().find(|&&c| c < 0 || c as usize >= points) {
            return Err(bad(format!(
                "a cell's point {c} outside the {points} points"
            )));
        }
        let times: Vec<f64> = file
            .dataset(TIMES)
            .map_err(|_| bad("no output times: written by an older valsalva".into()))?
            .read_raw()
            .map_err(&e)?;
        Ok(Self {
            path: path.to_owned(),
            file,
            kind,
            cells,
            points,
            times,
        })
    }

    /// The cells' kind.
    pub fn kind(&self) -> CellKind {
        self.kind
    }

    /// The cells, [`CellKind`]'s node count indices each (0-based).
    pub fn cells(&self) -> &[i64] {
        &self.cells
    }

    /// The number of points.
    pub fn num_points(&self) -> usize {
        self.points
    }

    /// The output times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The points at output `k` (points × 3: the moved geometry, or the reference one where
    /// that output wrote none).
    ///
    /// # Errors
    /// [`IgaError::Output`] naming the file, also for `k` past the last output.
    pub fn geometry(&self, k: usize) -> Result<Vec<f64>, IgaError> {
        let e = h5(&self.path);
        if k >= self.times.len() {
            return Err(IgaError::Output {
                path: self.path.display().to_string(),
                detail: format!(
                    "output {k}: the series has {} outputs (0 to {})",
                    self.times.len(),
                    self.times.len().saturating_sub(1)
                ),
            });
        }
        let step = format!("{k:06}");
        let group = self.file.group("geometry").map_err(&e)?;
        let set = if group.link_exists(&step) {
            group.dataset(&step)
        } else {
            self.file.dataset("mesh/geometry")
        };
        let g: Vec<f64> = set.map_err(&e)?.read_raw().map_err(&e)?;
        if g.len() != 3 * self.points {
            return Err(IgaError::Output {
                path: self.path.display().to_string(),
                detail: format!("output {k}: {} values for {} points", g.len(), self.points),
            });
        }
        Ok(g)
    }
}

/// Writes `<dir>/<name>`, one XDMF temporal collection of the series `<dir>/<stem>.xdmf`
/// (each written by an [`XdmfWriter`]; absent ones skipped) in which every output time of the
/// first series is a spatial collection of every series' grid at that time (those without
/// one there are left out of it): the fluid, the wall and the leaflets open in ParaView as one
/// multiblock data set over time. The grids point at the series' own HDF5 files. Returns the
/// file written, or `None` when no series exists.
///
/// # Errors
/// [`IgaError::Output`] naming the file that cannot be read or written.
pub fn write_collection(
    dir: &Path,
    stems: &[&str],
    name: &str,
) -> Result<Option<PathBuf>, IgaError> {
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |e: std::io::Error| IgaError::Output {
            path: p.clone(),
            detail: e.to_string(),
        }
    };
    // (stem, [(time, grid text without its Time)]).
    let mut series: Vec<(String, Vec<(f64, String)>)> = Vec::new();
    for stem in stems {
        let path = dir.join(format!("{stem}.xdmf"));
        if !path.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let mut grids = Vec::new();
        let open = "      <Grid Name=\"mesh_";
        let close = "      </Grid>\n";
        let mut rest = text.as_str();
        while let Some(a) = rest.find(open) {
            let block = &rest[a..];
            let Some(b) = block.find(close) else { break };
            let grid = &block[..b + close.len()];
            rest = &block[b + close.len()..];
            let time = grid
                .split("<Time Value=\"")
                .nth(1)
                .and_then(|t| t.split('"').next())
                .and_then(|t| t.parse::<f64>().ok())
                .ok_or_else(|| IgaError::Output {
                    path: path.display().to_string(),
                    detail: "a grid without its time".into(),
                })?;
            let body: String = grid
                .lines()
                .filter(|l| !l.trim_start().starts_with("<Time "))
                .skip(1)
                .map(|l| format!("  {l}\n"))
                .collect();
            grids.push((
                time,
                format!("        <Grid Name=\"{stem}\" GridType=\"Uniform\">\n{body}"),
            ));
        }
        series.push(((*stem).to_owned(), grids));
    }
    let Some((_, first)) = series.first() else {
        return Ok(None);
    };
    let mut x = String::from(
        "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\" xmlns:xi=\"http://www.w3.org/2001/XInclude\">\n  <Domain>\n    <Grid Name=\"results\" GridType=\"Collection\" CollectionType=\"Temporal\">\n",
    );
    for (k, (t, _)) in first.iter().enumerate() {
        let _ = writeln!(
            x,
            "      <Grid Name=\"t_{k}\" GridType=\"Collection\" CollectionType=\"Spatial\">\n        <Time Value=\"{t:e}\"/>"
        );
        for (_, grids) in &series {
            if let Some((_, g)) = grids
                .iter()
                .find(|(s, _)| (s - t).abs() <= 1e-9 * t.abs().max(1.0))
            {
                x.push_str(g);
            }
        }
        x.push_str("      </Grid>\n");
    }
    x.push_str("    </Grid>\n  </Domain>\n</Xdmf>\n");
    let path = dir.join(name);
    let tmp = path.with_extension("xdmf.tmp");
    std::fs::write(&tmp, x).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))?;
    Ok(Some(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One quadrilateral of four points, its rows the identity.
    fn quad() -> Tessellation {
        let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..4).map(|i| (vec![i], vec![1.0])).collect();
        Tessellation::from_rows(CellKind::Quadrilateral, &rows, vec![0, 1, 2, 3])
    }

    #[test]
    fn a_reopened_series_keeps_the_steps_up_to_the_checkpoint_and_appends() {
        let dir = std::env::temp_dir().join(format!("xdmf-reopen-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let geom = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        let write = |w: &mut XdmfWriter, t: f64| {
            let moved: Vec<f64> = geom.iter().map(|x| x + t).collect();
            let p = [t; 4];
            let u = [t; 12];
            w.write_step(t, Some(&moved), &[("velocity", 3, &u), ("pressure", 1, &p)])
                .unwrap();
        };
        // The uninterrupted series, 0.1 … 0.4.
        let mut whole = XdmfWriter::create(&dir, "whole", &quad(), &geom).unwrap();
        for k in 1..=4 {
            write(&mut whole, f64::from(k) * 0.1);
        }
        // A run that wrote 0.1 … 0.3, stopped, and resumes from a checkpoint at 0.2.
        let mut cut = XdmfWriter::create(&dir, "cut", &quad(), &geom).unwrap();
        for k in 1..=3 {
            write(&mut cut, f64::from(k) * 0.1);
        }
        drop(cut);
        let mut cut = XdmfWriter::reopen(&dir, "cut", 0.2)
            .unwrap()
            .expect("the file");
        assert_eq!(cut.times(), vec![0.1, 0.2]);
        write(&mut cut, 0.30000000000000004);
        write(&mut cut, 0.4);
        drop(cut);
        drop(whole);
        let read = |stem: &str, path: &str| -> Vec<f64> {
            let f = hdf5::File::open(dir.join(format!("{stem}.h5"))).unwrap();
            f.dataset(path).unwrap().read_raw().unwrap()
        };
        for path in [
            "times",
            "geometry/000003",
            "fields/pressure/000002",
            "fields/velocity/000003",
        ] {
            assert_eq!(read("whole", path), read("cut", path), "{path}");
        }
        let index = |stem: &str| std::fs::read_to_string(dir.join(format!("{stem}.xdmf"))).unwrap();
        assert_eq!(index("whole").replace("whole.h5", "cut.h5"), index("cut"));
        // Read back: the times, and each output's moved points.
        let r = SeriesReader::open(&dir.join("cut.h5")).unwrap();
        assert_eq!(r.kind(), CellKind::Quadrilateral);
        assert_eq!((r.cells(), r.num_points()), (&[0, 1, 2, 3][..], 4));
        assert_eq!(r.times(), &[0.1, 0.2, 0.30000000000000004, 0.4]);
        let moved: Vec<f64> = geom.iter().map(|x| x + 0.4).collect();
        assert_eq!(r.geometry(3).unwrap(), moved);
        let e = r.geometry(4).unwrap_err().to_string();
        assert!(e.contains("cut.h5") && e.contains("output 4"), "{e}");
        let e = SeriesReader::open(&dir.join("absent.h5"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("absent.h5") && e.contains("no such file"), "{e}");
        // No file: nothing to reopen.
        assert!(XdmfWriter::reopen(&dir, "absent", 0.2).unwrap().is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_collection_holds_every_series_at_each_time_of_the_first() {
        let dir = std::env::temp_dir().join(format!("xdmf-collection-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let geom = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        let mut a = XdmfWriter::create(&dir, "fluid", &quad(), &geom).unwrap();
        let mut b = XdmfWriter::create(&dir, "shell", &quad(), &geom).unwrap();
        for k in 0..3 {
            let t = f64::from(k) * 0.1;
            a.write_step(t, None, &[("pressure", 1, &[t; 4])]).unwrap();
            // The shell writes every other time only.
            if k != 1 {
                b.write_step(t, Some(&geom), &[("displacement", 3, &[t; 12])])
                    .unwrap();
            }
        }
        let path = write_collection(&dir, &["fluid", "artery", "shell"], "results.xdmf")
            .unwrap()
            .unwrap();
        let x = std::fs::read_to_string(&path).unwrap();
        assert_eq!(x.matches("CollectionType=\"Spatial\"").count(), 3);
        assert_eq!(x.matches("<Grid Name=\"fluid\"").count(), 3);
        assert_eq!(x.matches("<Grid Name=\"shell\"").count(), 2);
        assert_eq!(
            x.matches("<Time ").count(),
            3,
            "one time per spatial collection"
        );
        assert!(x.contains("shell.h5:/fields/displacement/000001"));
        assert!(x.contains("fluid.h5:/fields/pressure/000002"));
        // Balanced: every opened grid closed.
        assert_eq!(x.matches("<Grid ").count(), x.matches("</Grid>").count());
        assert!(
            write_collection(&dir, &["absent"], "none.xdmf")
                .unwrap()
                .is_none()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
