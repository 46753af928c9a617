//! Design studies: `valsalva study STUDY.toml --out DIR` runs one evaluation per leaflet
//! design (x1, x2, x3) of a design space and gathers the EOA/CA table and its plots (the
//! paper's §3.4 study of 36 designs, Figs. 11–13).
//!
//! A study file names a base case per evaluation and the designs:
//!
//! ```toml
//! [study]
//! name = "paper-36"
//! mode = "quasi-steady"      # or "cycle"
//! jobs = 1                   # designs at once (default: what the cores and memory allow)
//!
//! [quasi_steady]             # the paper's Appendix A pair, in the rigid (or deforming) root
//! closing = "../immersed/closing-valve-m0.toml"   # inlet 0 mmHg: CA
//! opening = "../immersed/opening-valve-m0.toml"   # inlet 120 mmHg: EOA
//! average = 10               # the figures are medians over the last `average` steps
//! # steps = 30               # both runs' steps (default: the cases')
//! # closing_steps = 60       # the closing run's (default: `steps`), likewise `opening_steps`
//!
//! # [cycle]
//! # case = "../valve/demo.toml"   # the valve over a cardiac cycle: summary.json's `cycle`
//!
//! [design]                   # merged over each base case's [design] (e.g. its resolution)
//! volume = { radial = 3 }
//!
//! [space]                    # study::space
//! x1 = [0.05, 0.25, 0.45]
//! x2 = [0.1, 0.3, 0.5]
//! x3 = [0.5, 0.8, 1.1, 1.4]
//! ```
//!
//! **What a design gets.** Its geometry is built first (leaflets only, [`space::admissible`]):
//! a design the geometry refuses is listed as inadmissible with the reason and not run. An
//! admissible one is run as `valsalva run` runs a case, with the base case's `[design]` set to
//! it, into `DIR/designs/design-NNN/<run>/`, and its figures go to
//! `DIR/designs/design-NNN/result.json` ([`DesignResult`]):
//! - quasi-steady: the closing run's CA (surface measure, `valve.ca`, and the paper's pair
//!   count, `valve.ca_pairs`) and regurgitant flow, the opening run's Gorlin EOA and forward
//!   flow, and the leaflets' geometric open area (`valve.open_area`, when the opening
//!   case's shell has an `[orifice]`), each the median over the last `average` steps
//!   ([`crate::cycle::median_last`]: one step's pressure spike at the jet probe must not move
//!   a design's EOA);
//! - cycle: the run's cycle figures ([`crate::cycle::CycleFigures`]: the EOA and the open
//!   area at peak systole, the largest CA over diastole, opening and closing times, volumes);
//! - both: the leaflet metrics of the geometry (area, free-edge length, height, belly depth,
//!   the largest |Gaussian curvature|: how far the leaflet is from developable, a measure of
//!   how hard it is to cut from a flat sheet), the status and the wall time; quasi-steady,
//!   the spread of EOA and CA over their last steps (the range of their middle half over the
//!   median: a run that had not settled is reported, [`caveats`]), and the count of coupling
//!   windows its runs accepted at the pass cap (reported too).
//!
//! **Executors.** Every design is one process, `valsalva study STUDY --out DIR --design N`
//! (what a Slurm array task runs); the local executor starts `jobs` of them at once and waits.
//! A study is resumable: a design with a `result.json` is done and skipped (a failed one is
//! run again with `--retry-failed`), its figures read again off its runs' `summary.json`
//! ([`refresh_figures`]), unless one of its runs has fewer steps than the study now asks
//! ([`Study::short_run`]: that run goes on from its last checkpoint); a design whose process was stopped resumes its runs from
//! their checkpoints, if the base cases write them. Stopping the study (SIGINT/SIGTERM) stops
//! its designs; if it is killed outright, its designs are killed with it (their results so far
//! stay).
//!
//! **Checks and search.** `[trends]` ([`trends`]) names the signs EOA and CA are expected to
//! change with, per parameter, and designs expected among the widest: checked on the results
//! into `DIR/trends.json`. `[search]` ([`search`]) searches the box beyond the grid on
//! response surfaces of the results, into `DIR/search/`.
//!
//! **Results.** `DIR/study.csv` and `DIR/study.json` (one row per design, the Pareto rank of
//! (EOA, CA) among the designs evaluated), `DIR/eoa-ca.png` (EOA against CA, the front
//! marked) and `DIR/parameters.png` (EOA and CA against each parameter: the paper's trends),
//! written again after each design completes.

pub mod nsga2;
pub mod pareto;
pub mod results;
pub mod search;
pub mod slurm;
pub mod space;
pub mod surrogate;
pub mod trends;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::CouplerError;
use crate::case::Case;
pub use results::DesignResult;
use space::{DesignPoint, SpaceSpec};

/// How each design is evaluated.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The closing and the opening run (paper Appendix A).
    QuasiSteady,
    /// The valve over a cardiac cycle.
    Cycle,
}

/// `[study]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudyInfo {
    /// Its name.
    pub name: String,
    /// What it is for.
    #[serde(default)]
    pub description: String,
    /// The evaluation.
    pub mode: Mode,
    /// Designs at once on this machine (default: [`default_jobs`]).
    pub jobs: Option<usize>,
}

/// `[quasi_steady]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct QuasiSteadySpec {
    /// The closing run (inlet at 0 mmHg): CA.
    pub closing: PathBuf,
    /// The opening run (inlet at 120 mmHg): EOA.
    pub opening: PathBuf,
    /// Steps averaged at the end of each run.
    #[serde(default = "default_average")]
    pub average: usize,
    /// Steps of both runs (default: the cases').
    pub steps: Option<u64>,
    /// Steps of the closing run (default: `steps`).
    pub closing_steps: Option<u64>,
    /// Steps of the opening run (default: `steps`).
    pub opening_steps: Option<u64>,
}

fn default_average() -> usize {
    10
}

/// `[cycle]` of a study.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CycleMode {
    /// The valve-cycle case.
    pub case: PathBuf,
    /// Its steps (default: the case's).
    pub steps: Option<u64>,
}

/// The study file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    study: StudyInfo,
    quasi_steady: Option<QuasiSteadySpec>,
    cycle: Option<CycleMode>,
    design: Option<toml::Table>,
    space: SpaceSpec,
    #[serde(default)]
    slurm: slurm::SlurmSpec,
    search: Option<search::SearchSpec>,
    trends: Option<trends::TrendSpec>,
}

/// A loaded study: its file, the base cases and the designs.
#[derive(Clone, Debug)]
pub struct Study {
    /// `[study]`.
    pub info: StudyInfo,
    /// The study file.
    pub file: PathBuf,
    /// The base cases by run name (`closing`, `opening`; or `cycle`), the study's `[design]`
    /// merged into theirs, and their step counts set.
    pub runs: Vec<(String, Case)>,
    /// Steps averaged (quasi-steady).
    pub average: usize,
    /// The designs.
    pub designs: Vec<DesignPoint>,
    /// `[slurm]`: what each design asks of a cluster.
    pub slurm: slurm::SlurmSpec,
    /// `[search]`: the design search on the study's results.
    pub search: Option<search::SearchSpec>,
    /// `[trends]`: the trends the results are checked against.
    pub trends: Option<trends::TrendSpec>,
}

/// An error of a study file: the file, the entry and what is wrong.
fn bad(file: &Path, field: &str, detail: impl std::fmt::Display) -> CouplerError {
    CouplerError::Case(crate::case::CaseError {
        file: file.into(),
        field: field.into(),
        message: detail.to_string(),
    })
}

/// Merges `over` into `base`, tables key by key (recursively), anything else replaced.
fn merge(base: &mut toml::Value, over: &toml::Table) {
    if let toml::Value::Table(b) = base {
        for (k, v) in over {
            match (b.get_mut(k), v) {
                (Some(bv @ toml::Value::Table(_)), toml::Value::Table(ov)) => merge(bv, ov),
                _ => {
                    b.insert(k.clone(), v.clone());
                }
            }
        }
    }
}

impl Study {
    /// Reads a study file, its base cases and its designs.
    ///
    /// # Errors
    /// [`CouplerError::Case`] naming the study file (or a base case) and the entry.
    pub fn load(path: &Path) -> Result<Self, CouplerError> {
        let text = std::fs::read_to_string(path).map_err(|e| bad(path, "(file)", e))?;
        let f: StudyFile = toml::from_str(&text).map_err(|e| {
            let at = e.span().map_or("(toml)".into(), |s| {
                format!("line {}", text[..s.start].matches('\n').count() + 1)
            });
            bad(path, &at, e.message())
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let load = |field: &str, rel: &Path, steps: Option<u64>| -> Result<Case, CouplerError> {
            let file = dir.join(rel);
            if !file.is_file() {
                return Err(bad(
                    path,
                    field,
                    format!("no such file: {}", file.display()),
                ));
            }
            let mut case = Case::load(&file)?;
            let Some(d) = &case.design else {
                return Err(bad(
                    path,
                    field,
                    format!(
                        "{} has no [design] table: a study sets the design of its base cases",
                        file.display()
                    ),
                ));
            };
            if let Some(over) = &f.design {
                let mut v = toml::Value::try_from(d).map_err(|e| bad(path, "design", e))?;
                merge(&mut v, over);
                case.design =
                    Some(v.try_into().map_err(|e: toml::de::Error| {
                        bad(path, "design", e.message().to_string())
                    })?);
            }
            if let Some(n) = steps {
                case.time.steps = Some(n);
                case.time.end = None;
            }
            Ok(case)
        };
        let (runs, average) = match f.study.mode {
            Mode::QuasiSteady => {
                let q = f.quasi_steady.as_ref().ok_or_else(|| {
                    bad(
                        path,
                        "quasi_steady",
                        "mode \"quasi-steady\" needs [quasi_steady]",
                    )
                })?;
                if q.average == 0 {
                    return Err(bad(path, "quasi_steady.average", "must be at least 1"));
                }
                let runs = vec![
                    (
                        "closing".to_owned(),
                        load(
                            "quasi_steady.closing",
                            &q.closing,
                            q.closing_steps.or(q.steps),
                        )?,
                    ),
                    (
                        "opening".to_owned(),
                        load(
                            "quasi_steady.opening",
                            &q.opening,
                            q.opening_steps.or(q.steps),
                        )?,
                    ),
                ];
                for (name, c) in &runs {
                    if (c.time.n_steps() as usize) < q.average {
                        return Err(bad(
                            path,
                            "quasi_steady.average",
                            format!(
                                "{} steps averaged, but the {name} run has {}",
                                q.average,
                                c.time.n_steps()
                            ),
                        ));
                    }
                }
                (runs, q.average)
            }
            Mode::Cycle => {
                let c = f
                    .cycle
                    .as_ref()
                    .ok_or_else(|| bad(path, "cycle", "mode \"cycle\" needs [cycle]"))?;
                let case = load("cycle.case", &c.case, c.steps)?;
                if case.cycle.is_none() {
                    return Err(bad(
                        path,
                        "cycle.case",
                        format!("{} has no [cycle] table", c.case.display()),
                    ));
                }
                (vec![("cycle".to_owned(), case)], 1)
            }
        };
        if f.study.jobs == Some(0) {
            return Err(bad(path, "study.jobs", "must be at least 1"));
        }
        if let Some(s) = &f.search {
            s.check()
                .map_err(|(field, detail)| bad(path, &field, detail))?;
        }
        let designs = f
            .space
            .designs()
            .map_err(|(field, detail)| bad(path, &field, detail))?;
        if let Some(t) = &f.trends {
            let xs: Vec<[f64; 3]> = designs.iter().map(|d| d.x).collect();
            t.check(&xs)
                .map_err(|(field, detail)| bad(path, &field, detail))?;
        }
        Ok(Self {
            info: f.study,
            file: path.into(),
            runs,
            average,
            designs,
            slurm: f.slurm,
            search: f.search,
            trends: f.trends,
        })
    }

    /// The base `[design]` the designs are set in (the first run's; the others' must agree
    /// on everything but what the runs differ in, which the geometry does not read).
    pub fn base_design(&self) -> geometry::design::DesignCase {
        self.runs[0].1.design.clone().unwrap_or_default()
    }

    /// The designs not done in `out` ([`DesignResult::done`]).
    pub fn todo(&self, out: &Path, retry_failed: bool) -> Vec<DesignPoint> {
        self.designs
            .iter()
            .filter(|d| {
                !DesignResult::read(&self.design_dir(out, d))
                    .is_some_and(|r| r.done(retry_failed) && self.short_run(out, d).is_none())
            })
            .cloned()
            .collect()
    }

    /// The first run of design `d` in `out` that stopped short of the steps this study asks
    /// of it (the study asks more than when it ran), as "`name` run: K of N steps": the
    /// design is not done, and its run goes on from its last checkpoint if it has one (a
    /// checkpoint does not hold the step count), or runs again.
    pub fn short_run(&self, out: &Path, d: &DesignPoint) -> Option<String> {
        let dir = self.design_dir(out, d);
        self.runs.iter().find_map(|(name, case)| {
            let text = std::fs::read_to_string(dir.join(name).join("summary.json")).ok()?;
            let sum: crate::output::Summary = serde_json::from_str(&text).ok()?;
            let asked = case.time.n_steps();
            (sum.status == "ok" && sum.steps < asked)
                .then(|| format!("`{name}` run: {} of {asked} steps", sum.steps))
        })
    }

    /// The designs that failed in `out`, with their status.
    pub fn failed(&self, out: &Path) -> Vec<(usize, String)> {
        self.designs
            .iter()
            .filter_map(|d| {
                let r = DesignResult::read(&self.design_dir(out, d))?;
                r.status.starts_with("failed").then_some((d.id, r.status))
            })
            .collect()
    }

    /// Design `id`'s directory in `out`.
    /// Removes design `d`'s result in `out` before it runs again (`--retry-failed`): its old
    /// failure must not stand for the new run's result.
    pub fn forget_result(&self, out: &Path, d: &DesignPoint) {
        let _ = std::fs::remove_file(self.design_dir(out, d).join(results::FILE));
    }

    /// The directory of design `d` in `out`.
    pub fn design_dir(&self, out: &Path, d: &DesignPoint) -> PathBuf {
        out.join("designs").join(d.dir_name())
    }
}

/// Designs at once on this machine: one per core, at most one per 4 GiB of memory, at least
/// one. A design keeps about one core busy: its fluid and shell take turns within a coupling
/// iteration (measured here: fluid 75 % and shell 21 % of a core), so two designs on two
/// cores evaluated the paper's designs 1.3–1.5 times faster than one at a time (with one
/// thread each, [`threads_per_design`], over the closing runs' steps 20–29: 3.2 and 3.4 s
/// per coupling pass against 2.37 s alone with two threads, 1.4 times the passes a second).
pub fn default_jobs() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(4.0, |kb| kb / (1024.0 * 1024.0));
    cores.min((mem_gib / 4.0) as usize).max(1)
}

/// Evaluates design `d` of `study` into its directory in `out`: its geometry, its runs (each
/// resumed from its checkpoint if it has one) and its figures, written as `result.json`.
/// Returns the result (also when a run failed: its status says why).
///
/// # Errors
/// [`CouplerError::Interrupted`] when a signal stopped it (no result is written: the design
/// is not done); when the result cannot be written.
pub fn evaluate(
    study: &Study,
    d: &DesignPoint,
    out: &Path,
    bin_dir: Option<PathBuf>,
) -> Result<DesignResult, CouplerError> {
    let t0 = std::time::Instant::now();
    let dir = study.design_dir(out, d);
    std::fs::create_dir_all(&dir).map_err(|e| CouplerError::Output {
        path: dir.display().to_string(),
        detail: e.to_string(),
    })?;
    let mut r = DesignResult::new(d);
    let mut runs = (0.0, 0.0);
    match space::admissible(&study.base_design(), d.x, &study.runs[0].1.dir) {
        Err(reason) => r.status = format!("inadmissible: {reason}"),
        Ok(built) => {
            r.set_metrics(&built.metrics);
            match run_design(study, d, &dir, bin_dir, &mut r) {
                Ok(RunTimes { here, total }) => {
                    r.status = "ok".into();
                    runs = (here, total);
                }
                Err(e) => {
                    // Stopped by a signal (the study was stopped): not done, no result; the
                    // next start runs it again, resuming its runs from their checkpoints.
                    crate::signals::check()?;
                    r.status = format!("failed: {e}");
                }
            }
        }
    }
    // The runs' wall times from their summaries count every process that worked on them, so
    // a design resumed after a stop reports all of its cost.
    r.wall_time = t0.elapsed().as_secs_f64() - runs.0 + runs.1;
    r.write(&dir)?;
    Ok(r)
}

/// The wall time of a design's runs, s: in this process, and over every process that worked
/// on them (their summaries' `wall_time`, which a resumed run carries on).
struct RunTimes {
    here: f64,
    total: f64,
}

/// The runs of design `d` into `dir`, their figures into `r`.
fn run_design(
    study: &Study,
    d: &DesignPoint,
    dir: &Path,
    bin_dir: Option<PathBuf>,
    r: &mut DesignResult,
) -> Result<RunTimes, String> {
    let mut times = RunTimes {
        here: 0.0,
        total: 0.0,
    };
    for (name, base) in &study.runs {
        let mut case = base.clone();
        let design = case.design.as_mut().expect("checked at load");
        [design.x1, design.x2, design.x3] = d.x;
        let out_dir = dir.join(name);
        let resume = crate::checkpoint::latest(&out_dir).is_some()
            && crate::run::load_checkpoint(&case, &out_dir).is_ok();
        let opts = crate::run::RunOptions {
            out_dir,
            run_id: None,
            progress: false,
            timeout: None,
            resume,
        };
        let t = std::time::Instant::now();
        let sum = crate::run::run_loaded(case, &opts, bin_dir.clone())
            .map_err(|(e, _)| format!("{name} run: {e}"))?;
        times.here += t.elapsed().as_secs_f64();
        times.total += sum.wall_time;
        figures(study, name, &sum, r)?;
    }
    Ok(times)
}

/// The figures of run `name` of a design, read off its summary into `r`: quasi-steady, the
/// medians of the last `average` steps ([`crate::cycle::median_last`]); cycle, the run's
/// cycle figures.
fn figures(
    study: &Study,
    name: &str,
    sum: &crate::output::Summary,
    r: &mut DesignResult,
) -> Result<(), String> {
    let get = |k: &str| -> Result<&[f64], String> {
        sum.series
            .get(k)
            .map(Vec::as_slice)
            .ok_or_else(|| format!("{name} run: no series `{k}`"))
    };
    r.unconverged = Some(r.unconverged.unwrap_or(0) + sum.unconverged_steps);
    let n = study.average;
    let median = crate::cycle::median_last;
    let spread = crate::cycle::spread_last;
    match name {
        "closing" => {
            r.ca = Some(median(get("valve.ca")?, n));
            r.ca_spread = Some(spread(get("valve.ca")?, n));
            r.ca_pairs = Some(median(get("valve.ca_pairs")?, n));
            r.regurgitant_flow = Some(-median(get("fluid.outlet_flow_rate")?, n));
        }
        "opening" => {
            r.eoa = Some(median(get("fluid.gorlin_eoa")?, n));
            r.eoa_spread = Some(spread(get("fluid.gorlin_eoa")?, n));
            r.forward_flow = Some(median(get("fluid.outlet_flow_rate")?, n));
            // Only a case whose shell measures it (`[orifice]`).
            r.open_area = sum.series.get("valve.open_area").map(|a| median(a, n));
        }
        _ => {
            let f = sum.cycle.clone().ok_or("cycle run: no cycle figures")?;
            r.eoa = f.eoa_peak_systole;
            r.ca = f.ca_max_diastole;
            r.ca_pairs = f.ca_pairs_max_diastole;
            r.t_open = f.t_open;
            r.t_close = f.t_close;
            r.forward_volume = Some(f.forward_volume);
            r.regurgitant_volume = Some(f.regurgitant_volume);
            r.open_area = f.open_area_peak_systole;
        }
    }
    Ok(())
}

/// Reads the figures of every design done in `out` again off its runs' `summary.json`, and
/// rewrites its `result.json` where they changed: the table always holds what the runs'
/// series give by this version's rule (a study resumed after the rule changed is not a
/// mixture). A design whose runs' summaries are gone keeps its result.
///
/// # Errors
/// When a result cannot be written.
pub fn refresh_figures(study: &Study, out: &Path) -> Result<usize, CouplerError> {
    let mut changed = 0;
    for d in &study.designs {
        let dir = study.design_dir(out, d);
        let Some(old) = DesignResult::read(&dir) else {
            continue;
        };
        if old.status != "ok" {
            continue;
        }
        let mut r = DesignResult {
            unconverged: None,
            ..old.clone()
        };
        let mut runs_total = 0.0;
        let fresh = study.runs.iter().all(|(name, _)| {
            std::fs::read_to_string(dir.join(name).join("summary.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<crate::output::Summary>(&t).ok())
                .is_some_and(|sum| {
                    runs_total += sum.wall_time;
                    figures(study, name, &sum, &mut r).is_ok()
                })
        });
        // A result written before the runs' own times were summed counted only its last
        // process's share of them (a design resumed after a stop): the runs' total is the
        // lower bound, short of the geometry check's second or so.
        r.wall_time = r.wall_time.max(runs_total);
        if fresh && r != old {
            r.write(&dir)?;
            changed += 1;
        }
    }
    Ok(changed)
}

/// What [`run`] did.
#[derive(Clone, Debug, Default)]
pub struct StudyInfoOut {
    /// Designs evaluated by this call.
    pub evaluated: usize,
    /// Designs skipped as done.
    pub skipped: usize,
    /// Designs that failed (this call or before), with their status.
    pub failed: Vec<(usize, String)>,
}

/// Runs the designs of `study` that are not done (a `result.json` with status `ok` or
/// `inadmissible`, or any status unless `retry_failed`), `jobs` at once, each as a process
/// `exe study FILE --out OUT --design N` (with `--bin-dir`, if given); then writes the table
/// and plots.
///
/// # Errors
/// [`CouplerError::Interrupted`] if a signal stopped the study (its designs are stopped);
/// [`CouplerError::Spawn`]; output errors.
pub fn run(
    study: &Study,
    out: &Path,
    jobs: usize,
    retry_failed: bool,
    exe: &Path,
    bin_dir: Option<&Path>,
) -> Result<StudyInfoOut, CouplerError> {
    let mut info = StudyInfoOut::default();
    let todo = study.todo(out, retry_failed);
    info.skipped = study.designs.len() - todo.len();
    for d in &todo {
        if let Some(short) = study.short_run(out, d) {
            eprintln!("valsalva study: design {} is run again: its {short}", d.id);
        }
    }
    let changed = refresh_figures(study, out)?;
    if changed > 0 {
        eprintln!("valsalva study: {changed} done designs' figures read again off their runs");
    }
    results::write_table(study, out)?;
    let mut running: Vec<(DesignPoint, std::process::Child)> = Vec::new();
    let mut next = 0;
    loop {
        if let Err(e) = crate::signals::check() {
            for (_, c) in &mut running {
                // SAFETY: plain kill(2) of our own child.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            }
            for (_, c) in &mut running {
                let _ = c.wait();
            }
            results::write_table(study, out)?;
            return Err(e);
        }
        while running.len() < jobs.max(1) && next < todo.len() {
            let d = todo[next].clone();
            next += 1;
            if retry_failed {
                study.forget_result(out, &d);
            }
            let child = spawn_design(study, out, &d, exe, bin_dir, threads_per_design(jobs))?;
            eprintln!(
                "valsalva study: design {} (x1, x2, x3) = ({}, {}, {}) started",
                d.id, d.x[0], d.x[1], d.x[2]
            );
            running.push((d, child));
        }
        if running.is_empty() {
            break;
        }
        let mut k = 0;
        while k < running.len() {
            if let Some(st) = running[k].1.try_wait().map_err(|e| CouplerError::Spawn {
                participant: format!("study design {}", running[k].0.id),
                program: exe.display().to_string(),
                detail: e.to_string(),
            })? {
                let (d, _) = running.remove(k);
                info.evaluated += 1;
                let r = DesignResult::read(&study.design_dir(out, &d));
                let status = r.as_ref().map_or_else(
                    || format!("failed: its process exited with {st} before writing result.json"),
                    |r| r.status.clone(),
                );
                if r.is_none() {
                    DesignResult {
                        status: status.clone(),
                        ..DesignResult::new(&d)
                    }
                    .write(&study.design_dir(out, &d))?;
                }
                let caveats = r.as_ref().map_or_else(String::new, caveats);
                eprintln!("valsalva study: design {}: {status}{caveats}", d.id);
                results::write_table(study, out)?;
            } else {
                k += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    info.failed = study.failed(out);
    results::write_table(study, out)?;
    Ok(info)
}

/// The relative spread of a figure over its last steps above which the run is reported as
/// not steady.
pub const UNSTEADY: f64 = 0.1;

/// What to say of `r`'s figures beside its status: "; not steady: …" naming each figure
/// whose spread over its last steps exceeds [`UNSTEADY`], and "; N coupling windows accepted
/// at the pass cap" when its runs accepted any; or nothing.
pub fn caveats(r: &DesignResult) -> String {
    let mut s = unsteady(r);
    if let Some(n) = r.unconverged.filter(|&n| n > 0) {
        let windows = if n == 1 { "window" } else { "windows" };
        s.push_str(&format!(
            "; {n} coupling {windows} accepted at the pass cap"
        ));
    }
    s
}

/// "; not steady: …" naming each figure of `r` whose spread over its last steps exceeds
/// [`UNSTEADY`], or nothing.
pub fn unsteady(r: &DesignResult) -> String {
    let moving: Vec<String> = [("EOA", r.eoa_spread), ("CA", r.ca_spread)]
        .into_iter()
        .filter_map(|(name, s)| {
            s.filter(|s| s.is_nan() || *s > UNSTEADY)
                .map(|s| format!("{name} moves by {:.0} % over the last steps", 100.0 * s))
        })
        .collect();
    if moving.is_empty() {
        String::new()
    } else {
        format!("; not steady: {}", moving.join(", "))
    }
}

/// The threads each of `jobs` designs at once is given (its solvers' `RAYON_NUM_THREADS`):
/// the cores shared out, at least one; None when the user set `RAYON_NUM_THREADS` (theirs
/// is kept). Measured here, two designs at once on two cores: one thread each took 7 % less
/// time per coupling pass than rayon's default of two each (the closing run's closure, the
/// same fluid Newton iterations per pass: 3.2 against 3.4 s and 3.4 against 3.7 s).
pub fn threads_per_design(jobs: usize) -> Option<usize> {
    if std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return None;
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Some((cores / jobs.max(1)).max(1))
}

/// Starts `exe study FILE --out OUT --design N [--bin-dir DIR]` for design `d` (with
/// `RAYON_NUM_THREADS = threads`, if given), killed if this process dies.
fn spawn_design(
    study: &Study,
    out: &Path,
    d: &DesignPoint,
    exe: &Path,
    bin_dir: Option<&Path>,
    threads: Option<usize>,
) -> Result<std::process::Child, CouplerError> {
    use std::os::unix::process::CommandExt;
    let dir = study.design_dir(out, d);
    std::fs::create_dir_all(&dir).map_err(|e| CouplerError::Output {
        path: dir.display().to_string(),
        detail: e.to_string(),
    })?;
    let log = std::fs::File::create(dir.join("study.log")).map_err(|e| CouplerError::Output {
        path: dir.join("study.log").display().to_string(),
        detail: e.to_string(),
    })?;
    let mut cmd = std::process::Command::new(exe);
    cmd.arg("study")
        .arg(&study.file)
        .arg("--out")
        .arg(out)
        .arg("--design")
        .arg(d.id.to_string())
        .args(
            bin_dir
                .iter()
                .flat_map(|b| [std::ffi::OsStr::new("--bin-dir"), b.as_os_str()]),
        )
        .stdin(std::process::Stdio::null())
        .stdout(log.try_clone().map_err(|e| CouplerError::Output {
            path: "study.log".into(),
            detail: e.to_string(),
        })?)
        .stderr(log);
    if let Some(n) = threads {
        cmd.env("RAYON_NUM_THREADS", n.to_string());
    }
    // SAFETY: async-signal-safe calls only, between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
    cmd.spawn().map_err(|e| CouplerError::Spawn {
        participant: format!("study design {}", d.id),
        program: exe.display().to_string(),
        detail: e.to_string(),
    })
}

#[cfg(test)]
mod tests;
