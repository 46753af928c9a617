//! A study's results: one [`DesignResult`] per design in its directory (`result.json`,
//! written through a temporary file: a reader never sees half of one), and the table of all
//! of them (`study.csv`, `study.json`) with the Pareto rank of (EOA, CA), and its plots.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Study;
use super::pareto;
use super::space::DesignPoint;
use crate::CouplerError;
use crate::plot::{ScatterPanel, scatter};

/// The file of a design's result in its directory.
pub const FILE: &str = "result.json";

/// One design's figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DesignResult {
    /// Its index in the study.
    pub id: usize,
    /// x1, cm.
    pub x1: f64,
    /// x2, cm.
    pub x2: f64,
    /// x3, cm.
    pub x3: f64,
    /// "ok", "inadmissible: why" or "failed: why".
    pub status: String,
    /// Gorlin EOA, cm² (quasi-steady: the opening run's; cycle: at peak systole).
    pub eoa: Option<f64>,
    /// Coaptation area against the surfaces, cm² (quasi-steady: the closing run's; cycle:
    /// the largest over diastole).
    pub ca: Option<f64>,
    /// CA by the paper's pair count, cm².
    pub ca_pairs: Option<f64>,
    /// Backflow through the closed valve (quasi-steady), mL/s.
    pub regurgitant_flow: Option<f64>,
    /// Flow through the open valve (quasi-steady), mL/s.
    pub forward_flow: Option<f64>,
    /// Opening time (cycle), s.
    pub t_open: Option<f64>,
    /// Closing time (cycle), s.
    pub t_close: Option<f64>,
    /// Forward volume (cycle), mL.
    pub forward_volume: Option<f64>,
    /// Regurgitant volume (cycle), mL.
    pub regurgitant_volume: Option<f64>,
    /// Leaflet area, the mean over the three, cm².
    pub leaflet_area: Option<f64>,
    /// Free-edge length, the mean, cm.
    pub free_edge_length: Option<f64>,
    /// Leaflet height, the mean, cm.
    pub leaflet_height: Option<f64>,
    /// Belly depth, the mean, cm.
    pub belly_depth: Option<f64>,
    /// The largest |Gaussian curvature| of the three leaflets, 1/cm² (0 for a developable
    /// surface, one cut from a flat sheet without stretching).
    pub max_gaussian_curvature: Option<f64>,
    /// Wall time of the evaluation, s: its geometry check and its runs, the runs' times
    /// summed over every process that worked on them (a design resumed after a stop).
    pub wall_time: f64,
    /// Quasi-steady: the spread of the EOA over the steps its median is taken of
    /// ([`crate::cycle::spread_last`]: the range of their middle half over the median): how
    /// far the opening run was from steady (0 when it is).
    #[serde(default)]
    pub eoa_spread: Option<f64>,
    /// Quasi-steady: the same of the CA over the closing run's last steps.
    #[serde(default)]
    pub ca_spread: Option<f64>,
    /// The leaflets' geometric open area, cm² (the orifice disk no leaflet covers, seen along
    /// the axis: the shell's `valve.open_area`, in a case whose shell has an `[orifice]`):
    /// quasi-steady, the median of the opening run's last steps; cycle, its mean over peak
    /// systole.
    #[serde(default)]
    pub open_area: Option<f64>,
    /// The coupling windows accepted at the pass cap over the design's runs (their
    /// summaries' `unconverged_steps`; a case with `on_max_iterations = "continue"`).
    #[serde(default)]
    pub unconverged: Option<u64>,
}

impl DesignResult {
    /// An empty result of design `d`.
    pub fn new(d: &DesignPoint) -> Self {
        Self {
            id: d.id,
            x1: d.x[0],
            x2: d.x[1],
            x3: d.x[2],
            ..Self::default()
        }
    }

    /// Sets the leaflet metrics from the geometry's.
    pub fn set_metrics(&mut self, m: &[geometry::metrics::LeafletMetrics]) {
        if m.is_empty() {
            return;
        }
        let mean = |f: &dyn Fn(&geometry::metrics::LeafletMetrics) -> f64| {
            Some(m.iter().map(f).sum::<f64>() / m.len() as f64)
        };
        self.leaflet_area = mean(&|l| l.area);
        self.free_edge_length = mean(&|l| l.free_edge_length);
        self.leaflet_height = mean(&|l| l.height);
        self.belly_depth = mean(&|l| l.belly_depth);
        self.max_gaussian_curvature = Some(max_gaussian_curvature(m));
    }

    /// Whether the design is done: evaluated, or inadmissible (a failed one only unless
    /// `retry_failed`).
    pub fn done(&self, retry_failed: bool) -> bool {
        self.status == "ok"
            || self.status.starts_with("inadmissible")
            || (self.status.starts_with("failed") && !retry_failed)
    }

    /// The result in design directory `dir`, if it has a readable one.
    pub fn read(dir: &Path) -> Option<Self> {
        let text = std::fs::read_to_string(dir.join(FILE)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Writes the result into design directory `dir`.
    ///
    /// # Errors
    /// [`CouplerError::Output`] naming the file.
    pub fn write(&self, dir: &Path) -> Result<(), CouplerError> {
        let path = dir.join(FILE);
        let err = |e: String| CouplerError::Output {
            path: path.display().to_string(),
            detail: e,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| err(e.to_string()))?;
        write_atomic(&path, text.as_bytes()).map_err(|e| err(e.to_string()))
    }
}

/// The largest |Gaussian curvature| of leaflets `m`, 1/cm² (0 for developable ones).
pub fn max_gaussian_curvature(m: &[geometry::metrics::LeafletMetrics]) -> f64 {
    m.iter().fold(0.0, |a, l| {
        a.max(l.gaussian_curvature.0.abs())
            .max(l.gaussian_curvature.1.abs())
    })
}

/// Writes `data` to `path` through a temporary file beside it: a reader (or a study killed
/// mid-write) sees the old file or the new one, never half of one.
pub(crate) fn write_atomic(path: &Path, data: &[u8]) -> std::io::Result<()> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    std::fs::write(&tmp, data).and_then(|()| std::fs::rename(&tmp, path))
}

/// A row of the table: a result with its Pareto rank of (EOA, CA) among the evaluated designs
/// (0: on the front).
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// The design's result.
    #[serde(flatten)]
    pub result: DesignResult,
    /// Its rank, if it has both figures.
    pub pareto_rank: Option<usize>,
}

/// The rows of the designs of `study` in `out` that have a result, with their ranks.
pub fn rows(study: &Study, out: &Path) -> Vec<Row> {
    let results: Vec<DesignResult> = study
        .designs
        .iter()
        .filter_map(|d| DesignResult::read(&study.design_dir(out, d)))
        .collect();
    let objectives: Vec<Vec<f64>> = results
        .iter()
        .map(|r| match (r.status.as_str(), r.eoa, r.ca) {
            ("ok", Some(e), Some(c)) => vec![e, c],
            _ => vec![f64::NAN, f64::NAN],
        })
        .collect();
    let ranks = pareto::ranks(&objectives);
    results
        .into_iter()
        .zip(ranks)
        .map(|(result, pareto_rank)| Row {
            result,
            pareto_rank,
        })
        .collect()
}

/// The CSV header.
const HEADER: [&str; 26] = [
    "design",
    "x1",
    "x2",
    "x3",
    "status",
    "eoa",
    "ca",
    "ca_pairs",
    "pareto_rank",
    "regurgitant_flow",
    "forward_flow",
    "t_open",
    "t_close",
    "forward_volume",
    "regurgitant_volume",
    "leaflet_area",
    "free_edge_length",
    "leaflet_height",
    "belly_depth",
    "max_gaussian_curvature",
    "wall_time",
    "eoa_spread",
    "ca_spread",
    "unconverged",
    "open_area",
    "units",
];

/// Writes `study.csv`, `study.json`, `eoa-ca.png` and `parameters.png` into `out` from the
/// results there (the plots once two designs have both figures).
///
/// # Errors
/// [`CouplerError::Output`] naming the file.
pub fn write_table(study: &Study, out: &Path) -> Result<(), CouplerError> {
    std::fs::create_dir_all(out).map_err(|e| CouplerError::Output {
        path: out.display().to_string(),
        detail: e.to_string(),
    })?;
    let rows = rows(study, out);
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    let mut csv = csv::Writer::from_writer(Vec::new());
    let w = |e: csv::Error| CouplerError::Output {
        path: out.join("study.csv").display().to_string(),
        detail: e.to_string(),
    };
    csv.write_record(HEADER).map_err(w)?;
    for (k, row) in rows.iter().enumerate() {
        let r = &row.result;
        csv.write_record([
            r.id.to_string(),
            r.x1.to_string(),
            r.x2.to_string(),
            r.x3.to_string(),
            r.status.clone(),
            opt(r.eoa),
            opt(r.ca),
            opt(r.ca_pairs),
            row.pareto_rank.map_or(String::new(), |p| p.to_string()),
            opt(r.regurgitant_flow),
            opt(r.forward_flow),
            opt(r.t_open),
            opt(r.t_close),
            opt(r.forward_volume),
            opt(r.regurgitant_volume),
            opt(r.leaflet_area),
            opt(r.free_edge_length),
            opt(r.leaflet_height),
            opt(r.belly_depth),
            opt(r.max_gaussian_curvature),
            format!("{:.1}", r.wall_time),
            opt(r.eoa_spread),
            opt(r.ca_spread),
            r.unconverged.map_or(String::new(), |n| n.to_string()),
            opt(r.open_area),
            if k == 0 {
                "cm, cm², mL/s, s, mL, 1/cm²".into()
            } else {
                String::new()
            },
        ])
        .map_err(w)?;
    }
    let bytes = csv.into_inner().map_err(|e| CouplerError::Output {
        path: out.join("study.csv").display().to_string(),
        detail: e.to_string(),
    })?;
    let json = serde_json::json!({
        "study": study.info.name,
        "mode": study.info.mode,
        "designs": study.designs.len(),
        "rows": rows,
    });
    let mut files = vec![
        ("study.csv", bytes),
        (
            "study.json",
            serde_json::to_vec_pretty(&json).unwrap_or_default(),
        ),
    ];
    if let Some(spec) = &study.trends {
        let results: Vec<DesignResult> = rows.iter().map(|r| r.result.clone()).collect();
        let designs: Vec<[f64; 3]> = study.designs.iter().map(|d| d.x).collect();
        let report = super::trends::check(spec, &results, &designs);
        files.push((
            "trends.json",
            serde_json::to_vec_pretty(&report).unwrap_or_default(),
        ));
    }
    for (name, data) in files {
        let path = out.join(name);
        write_atomic(&path, &data).map_err(|e| CouplerError::Output {
            path: path.display().to_string(),
            detail: e.to_string(),
        })?;
    }
    let ok: Vec<&DesignResult> = rows
        .iter()
        .map(|r| &r.result)
        .filter(|r| r.status == "ok" && r.eoa.is_some() && r.ca.is_some())
        .collect();
    if ok.len() >= 2 {
        plots(&rows, out)?;
    }
    Ok(())
}

/// `eoa-ca.png`: EOA against CA, the Pareto front joined; `parameters.png`: EOA and CA
/// against x1, x2 and x3.
fn plots(rows: &[Row], out: &Path) -> Result<(), CouplerError> {
    let point = |r: &DesignResult| (r.ca.unwrap_or(f64::NAN), r.eoa.unwrap_or(f64::NAN));
    let mut front: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.pareto_rank == Some(0))
        .map(|r| point(&r.result))
        .collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    let others: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.pareto_rank.is_some_and(|p| p > 0))
        .map(|r| point(&r.result))
        .collect();
    scatter(
        &out.join("eoa-ca.png"),
        1,
        &[ScatterPanel {
            title: "EOA against CA (the Pareto front joined)",
            x_label: "CA, cm²",
            y_label: "EOA, cm²",
            sets: vec![("Pareto front", front, true), ("dominated", others, false)],
            // Each dot named by its design's index (the table's `design`).
            notes: rows
                .iter()
                .filter(|r| r.pareto_rank.is_some())
                .map(|r| (point(&r.result), r.result.id.to_string()))
                .collect(),
        }],
    )?;
    let ok: Vec<&DesignResult> = rows
        .iter()
        .map(|r| &r.result)
        .filter(|r| r.status == "ok")
        .collect();
    let against = |x: &dyn Fn(&DesignResult) -> f64, y: &dyn Fn(&DesignResult) -> Option<f64>| {
        ok.iter()
            .map(|r| (x(r), y(r).unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
    };
    type Parameter<'a> = (&'a str, &'a dyn Fn(&DesignResult) -> f64);
    let params: [Parameter<'_>; 3] = [
        ("x1, cm", &|r| r.x1),
        ("x2, cm", &|r| r.x2),
        ("x3, cm", &|r| r.x3),
    ];
    let mut panels = Vec::new();
    for (what, y) in [
        (
            "EOA, cm²",
            &(|r: &DesignResult| r.eoa) as &dyn Fn(&DesignResult) -> Option<f64>,
        ),
        ("CA, cm²", &|r: &DesignResult| r.ca),
    ] {
        for (name, x) in params {
            panels.push(ScatterPanel {
                title: what,
                x_label: name,
                y_label: what,
                sets: vec![("designs", against(x, y), false)],
                notes: Vec::new(),
            });
        }
    }
    scatter(&out.join("parameters.png"), 3, &panels)
}
