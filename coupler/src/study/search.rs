//! Design search beyond the paper's grid: a multi-objective search over the admissible
//! (x1, x2, x3) box for the designs that open widest (EOA), seal best (CA) and are easiest to
//! make (the smallest largest |Gaussian curvature| K of a leaflet: 0 for a developable
//! surface, one cut from a flat sheet of pericardium without stretching).
//!
//! ```toml
//! [search]
//! x1 = [0.05, 0.45]              # the box, cm (default: the range of the study's designs)
//! x2 = [0.1, 0.5]
//! x3 = [0.5, 1.4]
//! manufacturability = "objective"  # K as a third objective (default), or "constraint":
//! # max_gaussian_curvature = 20.0  # K ≤ this, 1/cm², and two objectives
//! population = 40                # NSGA-II's (even)
//! generations = 50
//! seed = 1
//! ```
//!
//! **How.** An FSI evaluation costs minutes, and NSGA-II needs thousands, so the search runs on
//! response surfaces ([`super::surrogate`]): a quadratic of EOA and one of CA fitted to the
//! study's evaluated designs (at least 11), their leave-one-out errors reported beside the
//! front. K and admissibility are not modelled: each candidate's leaflets are built
//! ([`super::space::admissible`], milliseconds), so a candidate the geometry refuses is
//! infeasible (constraint violation 1, Deb's constrained domination keeps it off the front)
//! and its K is exact. [`super::nsga2`] then returns the Pareto set. The front is a
//! prediction; its designs can be added to the study's list and run to check it.
//!
//! **Output** (`valsalva study STUDY --out DIR --search`, and once a study's designs are all
//! done without failures, whichever executor ran them): `DIR/search/search.json` (the settings, both fits and their quality, the front),
//! `DIR/search/front.csv` and `DIR/search/front.png` (the front's EOA against CA beside the
//! evaluated designs, and its CA against K).

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::nsga2::{self, Evaluation, Nsga2Params};
use super::surrogate::{self, Fit};
use super::{Study, results};
use crate::CouplerError;
use crate::plot::{ScatterPanel, scatter};

/// How manufacturability enters the search.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Manufacturability {
    /// The largest |K| is a third objective, minimized.
    #[default]
    Objective,
    /// The largest |K| is bounded by `max_gaussian_curvature`.
    Constraint,
}

/// `[search]` of a study file (module docs).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SearchSpec {
    /// Bounds of x1, cm.
    pub x1: Option<[f64; 2]>,
    /// Bounds of x2, cm.
    pub x2: Option<[f64; 2]>,
    /// Bounds of x3, cm.
    pub x3: Option<[f64; 2]>,
    /// How manufacturability enters.
    #[serde(default)]
    pub manufacturability: Manufacturability,
    /// The bound of the largest |K|, 1/cm² (with `manufacturability = "constraint"`).
    pub max_gaussian_curvature: Option<f64>,
    /// Population (even, at least 4).
    #[serde(default = "default_population")]
    pub population: usize,
    /// Generations.
    #[serde(default = "default_generations")]
    pub generations: usize,
    /// Seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_population() -> usize {
    40
}
fn default_generations() -> usize {
    50
}
fn default_seed() -> u64 {
    1
}

impl SearchSpec {
    /// Checks the table against itself: `Err((entry, what is wrong))`.
    pub fn check(&self) -> Result<(), (String, String)> {
        for (name, b) in [("x1", self.x1), ("x2", self.x2), ("x3", self.x3)] {
            if let Some([lo, hi]) = b
                && !(lo.is_finite() && hi.is_finite() && lo < hi)
            {
                return Err((
                    format!("search.{name}"),
                    format!("[{lo}, {hi}] is not an interval"),
                ));
            }
        }
        match (self.manufacturability, self.max_gaussian_curvature) {
            (Manufacturability::Constraint, None) => {
                return Err((
                    "search.max_gaussian_curvature".into(),
                    "manufacturability = \"constraint\" needs the bound".into(),
                ));
            }
            (Manufacturability::Objective, Some(_)) => {
                return Err((
                    "search.max_gaussian_curvature".into(),
                    "a bound is for manufacturability = \"constraint\"".into(),
                ));
            }
            (_, Some(k)) if !(k > 0.0 && k.is_finite()) => {
                return Err((
                    "search.max_gaussian_curvature".into(),
                    format!("{k} must be positive"),
                ));
            }
            _ => {}
        }
        if self.population < 4 || self.population % 2 == 1 {
            return Err((
                "search.population".into(),
                format!("{} must be even and at least 4", self.population),
            ));
        }
        Ok(())
    }
}

/// A design of the front found.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct FrontDesign {
    /// x1, cm.
    pub x1: f64,
    /// x2, cm.
    pub x2: f64,
    /// x3, cm.
    pub x3: f64,
    /// Predicted EOA, cm².
    pub eoa: f64,
    /// Predicted CA, cm².
    pub ca: f64,
    /// The largest |Gaussian curvature| of its leaflets, 1/cm² (from its geometry).
    pub max_gaussian_curvature: f64,
}

/// What a search found (`search.json`).
#[derive(Clone, Debug, Deserialize, Serialize)]
pub struct SearchReport {
    /// The settings.
    pub spec: SearchSpec,
    /// The box searched, (lo, hi) per parameter, cm.
    pub bounds: [[f64; 2]; 3],
    /// The EOA surface and its quality.
    pub eoa_fit: Fit,
    /// The CA surface and its quality.
    pub ca_fit: Fit,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// Of those, refused by the geometry.
    pub inadmissible: usize,
    /// The Pareto set found, by increasing CA.
    pub front: Vec<FrontDesign>,
    /// Wall time of the search, s.
    pub wall_time: f64,
}

fn out_err(path: &Path, e: impl std::fmt::Display) -> CouplerError {
    CouplerError::Output {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

/// Runs the study's `[search]` on the results in `out` and writes `out/search/`.
///
/// # Errors
/// The study has no `[search]`; too few evaluated designs for the surfaces (named); output
/// errors.
pub fn run(study: &Study, out: &Path) -> Result<SearchReport, CouplerError> {
    let t0 = std::time::Instant::now();
    let spec = study
        .search
        .clone()
        .ok_or_else(|| super::bad(&study.file, "search", "the study has no [search] table"))?;
    let rows = results::rows(study, out);
    let ok: Vec<&results::DesignResult> = rows
        .iter()
        .map(|r| &r.result)
        .filter(|r| {
            r.status == "ok"
                && r.eoa.is_some_and(f64::is_finite)
                && r.ca.is_some_and(f64::is_finite)
        })
        .collect();
    let range = |k: usize| -> [f64; 2] {
        let v = study.designs.iter().map(|d| d.x[k]);
        [
            v.clone().fold(f64::INFINITY, f64::min),
            v.fold(f64::NEG_INFINITY, f64::max),
        ]
    };
    let bounds = [
        spec.x1.unwrap_or_else(|| range(0)),
        spec.x2.unwrap_or_else(|| range(1)),
        spec.x3.unwrap_or_else(|| range(2)),
    ];
    for (k, b) in bounds.iter().enumerate() {
        if b[0] >= b[1] {
            return Err(super::bad(
                &study.file,
                &format!("search.x{}", k + 1),
                format!(
                    "the study's designs do not span x{}: give its bounds",
                    k + 1
                ),
            ));
        }
    }
    let xs: Vec<[f64; 3]> = ok.iter().map(|r| [r.x1, r.x2, r.x3]).collect();
    let (lo, hi) = (bounds.map(|b| b[0]), bounds.map(|b| b[1]));
    let fit = |what: &str, y: Vec<f64>| {
        surrogate::fit(&xs, &y, lo, hi).map_err(|e| {
            super::bad(
                &study.file,
                "search",
                format!(
                    "the {what} surface from the {} designs evaluated in {}: {e}",
                    xs.len(),
                    out.display()
                ),
            )
        })
    };
    let eoa_fit = fit(
        "EOA",
        ok.iter().map(|r| r.eoa.unwrap_or(f64::NAN)).collect(),
    )?;
    let ca_fit = fit("CA", ok.iter().map(|r| r.ca.unwrap_or(f64::NAN)).collect())?;
    let design = study.base_design();
    let dir = study.runs[0].1.dir.clone();
    let inadmissible = std::sync::atomic::AtomicUsize::new(0);
    let over_bound = std::sync::atomic::AtomicUsize::new(0);
    let first_reason = std::sync::Mutex::new(None::<String>);
    // Each admissible candidate's largest |K|, by its parameters' bits: the front's designs
    // report it without building their geometry again.
    let curvature = std::sync::Mutex::new(std::collections::HashMap::<[u64; 3], f64>::new());
    let key = |p: [f64; 3]| p.map(f64::to_bits);
    let evaluate = |x: &Vec<f64>| -> Evaluation {
        let p = [x[0], x[1], x[2]];
        let built = match super::space::admissible(&design, p, &dir) {
            Ok(b) => b,
            Err(reason) => {
                inadmissible.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if let Ok(mut r) = first_reason.lock() {
                    r.get_or_insert(reason);
                }
                let m = if spec.manufacturability == Manufacturability::Objective {
                    3
                } else {
                    2
                };
                // Worse than any buildable design, however far over the curvature bound.
                return Evaluation {
                    objectives: vec![f64::NAN; m],
                    violation: f64::MAX,
                };
            }
        };
        let k = results::max_gaussian_curvature(&built.metrics);
        if let Ok(mut c) = curvature.lock() {
            c.insert(key(p), k);
        }
        let (eoa, ca) = (
            eoa_fit.model.eval(p).max(0.0),
            ca_fit.model.eval(p).max(0.0),
        );
        match (spec.manufacturability, spec.max_gaussian_curvature) {
            (Manufacturability::Objective, _) => Evaluation::feasible(vec![-eoa, -ca, k]),
            (Manufacturability::Constraint, bound) => {
                // Relative excess over the bound.
                let violation = (k / bound.unwrap_or(f64::INFINITY) - 1.0).max(0.0);
                if violation > 0.0 {
                    over_bound.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                Evaluation {
                    objectives: vec![-eoa, -ca],
                    violation,
                }
            }
        }
    };
    let params = Nsga2Params {
        population: spec.population,
        generations: spec.generations,
        seed: spec.seed,
        ..Default::default()
    };
    let info = nsga2::nsga2(
        &bounds.map(|b| (b[0], b[1])),
        |xs: &[Vec<f64>]| xs.par_iter().map(evaluate).collect(),
        &params,
    )
    .map_err(|e| super::bad(&study.file, "search", e))?;
    if info.front.is_empty() {
        let refused = inadmissible.load(std::sync::atomic::Ordering::Relaxed);
        let over = over_bound.load(std::sync::atomic::Ordering::Relaxed);
        let mut why = Vec::new();
        if refused > 0 {
            let first = first_reason.lock().ok().and_then(|r| r.clone());
            why.push(format!(
                "the geometry refused {refused} of the {} candidates (the first with: {})",
                info.evaluations,
                first.unwrap_or_default()
            ));
        }
        if over > 0 {
            why.push(format!(
                "{over} exceeded max_gaussian_curvature = {} 1/cm²",
                spec.max_gaussian_curvature.unwrap_or(f64::INFINITY)
            ));
        }
        return Err(super::bad(
            &study.file,
            "search",
            format!("no candidate of the box is admissible: {}", why.join("; ")),
        ));
    }
    let curvature = curvature.into_inner().unwrap_or_default();
    let mut front: Vec<FrontDesign> = info
        .front
        .iter()
        .map(|i| {
            let p = [i.x[0], i.x[1], i.x[2]];
            FrontDesign {
                x1: p[0],
                x2: p[1],
                x3: p[2],
                eoa: -i.eval.objectives[0],
                ca: -i.eval.objectives[1],
                max_gaussian_curvature: curvature.get(&key(p)).copied().unwrap_or(f64::NAN),
            }
        })
        .collect();
    front.sort_by(|a, b| a.ca.total_cmp(&b.ca));
    let report = SearchReport {
        spec,
        bounds,
        eoa_fit,
        ca_fit,
        evaluations: info.evaluations,
        inadmissible: inadmissible.into_inner(),
        front,
        wall_time: t0.elapsed().as_secs_f64(),
    };
    write(&report, &ok, &out.join("search"))?;
    Ok(report)
}

/// Writes `search.json`, `front.csv` and `front.png` into `dir`.
fn write(
    report: &SearchReport,
    evaluated: &[&results::DesignResult],
    dir: &Path,
) -> Result<(), CouplerError> {
    std::fs::create_dir_all(dir).map_err(|e| out_err(dir, e))?;
    let json = dir.join("search.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| out_err(&json, e))?;
    results::write_atomic(&json, text.as_bytes()).map_err(|e| out_err(&json, e))?;
    let csv = dir.join("front.csv");
    let mut s = String::from("x1,x2,x3,eoa,ca,max_gaussian_curvature,units\n");
    for (k, f) in report.front.iter().enumerate() {
        s += &format!(
            "{},{},{},{},{},{},{}\n",
            f.x1,
            f.x2,
            f.x3,
            f.eoa,
            f.ca,
            f.max_gaussian_curvature,
            if k == 0 { "cm; cm²; 1/cm²" } else { "" }
        );
    }
    results::write_atomic(&csv, s.as_bytes()).map_err(|e| out_err(&csv, e))?;
    let front: Vec<(f64, f64)> = report.front.iter().map(|f| (f.ca, f.eoa)).collect();
    let runs: Vec<(f64, f64)> = evaluated
        .iter()
        .map(|r| (r.ca.unwrap_or(f64::NAN), r.eoa.unwrap_or(f64::NAN)))
        .collect();
    let ca_k: Vec<(f64, f64)> = report
        .front
        .iter()
        .map(|f| (f.max_gaussian_curvature, f.ca))
        .collect();
    scatter(
        &dir.join("front.png"),
        2,
        &[
            ScatterPanel {
                title: "EOA against CA: the front predicted",
                x_label: "CA, cm²",
                y_label: "EOA, cm²",
                sets: vec![
                    ("front (surfaces)", front, false),
                    ("designs run", runs, false),
                ],
                notes: Vec::new(),
            },
            ScatterPanel {
                title: "The front: CA against the largest |K|",
                x_label: "max |Gaussian curvature|, 1/cm²",
                y_label: "CA, cm²",
                sets: vec![("front (surfaces)", ca_k, false)],
                notes: Vec::new(),
            },
        ],
    )
}
