//! Case files: the TOML schema, validated up front with errors that name the file and field.
//!
//! ```toml
//! [case]
//! name = "elastic-tube-1d"
//!
//! [time]
//! dt = 0.01          # s
//! steps = 100        # or: end = 1.0 (s)
//! rho_inf = 1.0      # spectral radius at infinity of generalized-α
//!
//! [[participant]]
//! name = "fluid"
//! role = "fluid"             # fluid | artery | shell
//! kind = "tube1d-fluid"      # "solver" (runs <role>-proc) or a stub kind (runs valsalva-stub)
//! reads = ["area"]
//! writes = ["pressure"]
//! [participant.params]       # handed to the participant as it is
//!
//! [coupling]
//! scheme = "serial"          # serial (Gauss–Seidel, in `order`) | parallel (Jacobi)
//! max_iterations = 40
//! on_max_iterations = "fail" # fail (default) | continue (accept, listed in summary.json)
//! [[coupling.convergence]]
//! field = "pressure"
//! relative = 1e-5            # and/or absolute, residual_relative (to the first iteration)
//! [[coupling.acceleration]]
//! fields = ["area"]
//! method = "iqn-ils"         # constant | aitken | iqn-ils
//! initial_relaxation = 0.01
//! # reused_windows = 4       # IQN-ILS: past windows whose columns are reused (default 0)
//! # stalled_after = 8        # IQN-ILS: a window unconverged after 8 iterations drops them
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// A bad case: the file, the field (a TOML path), and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {field}: {message}", file.display())]
pub struct CaseError {
    /// The case file.
    pub file: PathBuf,
    /// The field at fault, e.g. `time.dt` or `participant[1].kind`.
    pub field: String,
    /// What is wrong and what was expected.
    pub message: String,
}

/// The roles, and the program that plays each.
pub const ROLES: &[(&str, &str)] = &[
    ("fluid", "fluid-proc"),
    ("artery", "artery-proc"),
    ("shell", "shell-proc"),
];

/// The whole case file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Name and description.
    pub case: CaseInfo,
    /// Time stepping.
    pub time: Time,
    /// Supervision.
    #[serde(default)]
    pub run: RunSection,
    /// The participants.
    pub participant: Vec<Participant>,
    /// The coupling scheme.
    pub coupling: Coupling,
    /// The dynamic augmented Lagrangian multiplier, if any.
    pub multiplier: Option<Multiplier>,
    /// What to write.
    #[serde(default)]
    pub output: Output,
    /// Verification metadata (read by `valsalva verify`, ignored by `run`).
    pub verify: Option<toml::Table>,
    /// A valve design built once before the run (`[design]`, as `valsalva design` reads it):
    /// its files go to `<out>/design/`, and a participant's string parameter `"$design/NAME"`
    /// names the file NAME there (e.g. `mesh.file = "$design/geometry.json"`), so that every
    /// process reads the one geometry and none rebuilds it.
    pub design: Option<geometry::design::DesignCase>,
    /// The valve over a cardiac cycle (`[cycle]`): the figures read off the run's series
    /// into `summary.json`'s `cycle`, and `cycle.png` ([`crate::cycle`]).
    pub cycle: Option<crate::cycle::CycleSpec>,
    /// The artery's prestress S₀ computed inside the run (`[prestress]`, [`PrestressSpec`]):
    /// the rigid-wall flow first, then S₀ for its lumen traction, then the run with it
    /// ([`crate::prestress::prepare`]).
    pub prestress: Option<PrestressSpec>,
    /// The case as given, before [`build_design`](Self::build_design) and
    /// [`crate::prestress::prepare`] resolved its files (not in the file): what a checkpoint
    /// keeps and a resumed run is compared with ([`freeze_as_given`](Self::freeze_as_given)).
    #[serde(skip)]
    pub as_given: Option<toml::Value>,
    /// Directory of the case file (not in the file).
    #[serde(skip)]
    pub dir: PathBuf,
    /// The case file (not in the file).
    #[serde(skip)]
    pub file: PathBuf,
}

/// `[prestress]`: S₀ of the artery computed inside the run, before its first step (paper
/// §2.3.1: the imaged wall is loaded by the flow it carries). Into `<out>/prestress/`:
/// the rigid-wall flow of `case` (its artery held at the reference, its fluid under its own
/// loads for its own steps: `s0-rigid-flow/`), its last lumen traction
/// (`s0-lumen_force.h5`), and S₀ for that traction (`s0.h5`), which the run's artery then
/// reads as its `prestress`. The one command does what `valsalva prestress FLOW --from-fluid`
/// and a run naming its file do. A resumed run reads the S₀ its first start wrote.
///
/// ```toml
/// [prestress]
/// case = "x-star-prestress.toml"   # the flow (default: this case itself), its [design] this one's
/// artery = "artery"                # the artery participant, in both cases (default: the only one)
/// tolerance = 1e-3                 # S₀'s fixed point: max |y| ≤ tolerance × its first (default 1e-4)
/// max_iterations = 40              # (default 40)
/// ```
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PrestressSpec {
    /// The rigid-wall flow's case file, relative to this one (default: this case).
    pub case: Option<PathBuf>,
    /// The artery participant whose S₀ it is (default: the only one).
    pub artery: Option<String>,
    /// Stop S₀'s fixed point when max |y| ≤ tolerance × max |y| of its first iteration.
    #[serde(default = "prestress_tolerance")]
    pub tolerance: f64,
    /// Fixed-point iterations allowed.
    #[serde(default = "forty")]
    pub max_iterations: usize,
}

fn prestress_tolerance() -> f64 {
    1e-4
}

fn forty() -> usize {
    40
}

/// `[case]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CaseInfo {
    /// Short name.
    pub name: String,
    /// What the case is.
    #[serde(default)]
    pub description: String,
}

/// `[time]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Time {
    /// Δt in s.
    pub dt: f64,
    /// Number of steps (or give `end`).
    pub steps: Option<u64>,
    /// End time in s (or give `steps`).
    pub end: Option<f64>,
    /// ρ∞ of generalized-α, in [0, 1].
    #[serde(default = "one")]
    pub rho_inf: f64,
}

fn one() -> f64 {
    1.0
}

impl Time {
    /// The number of steps.
    pub fn n_steps(&self) -> u64 {
        match (self.steps, self.end) {
            (Some(n), _) => n,
            (None, Some(end)) => (end / self.dt - 1e-9).ceil().max(0.0) as u64,
            (None, None) => 0,
        }
    }
}

/// `[run]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Longest a participant may take to answer, in s, before the run is stopped.
    #[serde(default = "default_timeout")]
    pub timeout: f64,
    /// Longest a participant may take to start and connect, in s.
    #[serde(default = "default_startup")]
    pub startup_timeout: f64,
}

fn default_timeout() -> f64 {
    600.0
}
fn default_startup() -> f64 {
    30.0
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            timeout: default_timeout(),
            startup_timeout: default_startup(),
        }
    }
}

/// `[[participant]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Participant {
    /// Name, unique in the case.
    pub name: String,
    /// fluid | artery | shell.
    pub role: String,
    /// `solver` or a stub kind.
    #[serde(default = "solver")]
    pub kind: String,
    /// Program to run instead of `<role>-proc`.
    pub program: Option<PathBuf>,
    /// Fields read.
    #[serde(default)]
    pub reads: Vec<String>,
    /// Fields written.
    #[serde(default)]
    pub writes: Vec<String>,
    /// Parameters handed to the participant.
    #[serde(default)]
    pub params: toml::Table,
}

fn solver() -> String {
    "solver".into()
}

/// `[coupling]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    /// serial | parallel.
    #[serde(default)]
    pub scheme: Scheme,
    /// Order of the serial scheme (default: the participants' order).
    pub order: Option<Vec<String>>,
    /// Coupling iterations per step at most.
    #[serde(default = "default_max_it")]
    pub max_iterations: u32,
    /// Coupling iterations per step at least.
    #[serde(default = "one_u32")]
    pub min_iterations: u32,
    /// What to do when `max_iterations` is reached without convergence: fail (default: the
    /// error names the step, the field and its residual history) or continue (the step is
    /// accepted, and summary.json lists it).
    #[serde(default)]
    pub on_max_iterations: OnMax,
    /// Convergence measures; the step converges when all hold.
    #[serde(default)]
    pub convergence: Vec<Convergence>,
    /// Acceleration groups.
    #[serde(default)]
    pub acceleration: Vec<Acceleration>,
    /// A relative residual above this ends the run as diverged.
    #[serde(default = "default_divergence")]
    pub divergence_limit: f64,
    /// The first iterate of a window for the accelerated fields: 0 keeps the previous
    /// window's value, 1 extrapolates linearly from the last two (x⁰ = 2xⁿ − xⁿ⁻¹; preCICE's
    /// extrapolation order).
    #[serde(default)]
    pub extrapolation: u32,
}

fn default_max_it() -> u32 {
    50
}
fn one_u32() -> u32 {
    1
}
fn default_divergence() -> f64 {
    1e8
}

/// Coupling iteration ordering.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// Gauss–Seidel: one participant after the other, each with the newest data.
    #[default]
    Serial,
    /// Jacobi: all participants at once with the previous iterate.
    Parallel,
}

/// Behaviour at the iteration limit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OnMax {
    /// End the run with an error.
    #[default]
    Fail,
    /// Accept the step anyway (listed in the summary).
    Continue,
}

/// `[[coupling.convergence]]`: a field's convergence measure (preCICE's relative, absolute and
/// residual-relative measures, summed into one limit). With x̃ᵏ the new output and xᵏ what was
/// sent before it (the accelerated value, or the previous output), iteration k of a window
/// converges for this field when
///
/// ‖x̃ᵏ − xᵏ‖₂ ≤ relative ‖x̃ᵏ‖₂ + absolute + residual_relative ‖x̃¹ − x¹‖₂,
///
/// the last term relative to the change of the window's first iteration.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Convergence {
    /// The field.
    pub field: String,
    /// Limit relative to the field's norm.
    #[serde(default)]
    pub relative: f64,
    /// Absolute limit.
    #[serde(default)]
    pub absolute: f64,
    /// Limit relative to the change of the window's first coupling iteration.
    #[serde(default)]
    pub residual_relative: f64,
}

/// `[[coupling.acceleration]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Acceleration {
    /// Fields of the group.
    pub fields: Vec<String>,
    /// constant | aitken | iqn-ils.
    pub method: Method,
    /// ω of constant relaxation, and the first relaxation of Aitken and IQN-ILS.
    #[serde(default = "half")]
    pub initial_relaxation: f64,
    /// IQN-ILS: columns kept at most.
    #[serde(default = "default_cols")]
    pub max_used_iterations: usize,
    /// IQN-ILS: past time windows whose columns are reused.
    #[serde(default)]
    pub reused_windows: usize,
    /// IQN-ILS: QR2 filter limit (a column is dropped when its part orthogonal to the newer
    /// ones is below this fraction of its norm); 0 disables the filter.
    #[serde(default = "default_filter")]
    pub filter: f64,
    /// IQN-ILS with reused windows: a window not converged after this many iterations is
    /// stalled; it drops the columns of the earlier windows there and passes none of its own
    /// on, so the next window starts without reused columns (default: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stalled_after: Option<usize>,
}

fn half() -> f64 {
    0.5
}
fn default_cols() -> usize {
    100
}
fn default_filter() -> f64 {
    1e-3
}

/// Acceleration methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// x ← ω x̃ + (1 − ω) x.
    Constant,
    /// Aitken's dynamic relaxation.
    Aitken,
    /// Interface quasi-Newton with inverse least-squares Jacobian.
    IqnIls,
}

/// `[multiplier]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Multiplier {
    /// Name of the field the coupler produces.
    pub field: String,
    /// The fluid velocity at the constraint points (dim values per point).
    pub fluid_velocity: String,
    /// The structure velocity at the constraint points.
    pub structure_velocity: String,
    /// Unit normals at the constraint points (optional when dim = 1: n = 1).
    pub normal: Option<String>,
    /// Area weights of the constraint points (one per point, optional): the recorded mean of
    /// λ is then the area mean Σ w λ / Σ w, the mean traction the constraint carries.
    pub weight: Option<String>,
    /// Components per point.
    #[serde(default = "one_usize")]
    pub dim: usize,
    /// β.
    pub beta: f64,
    /// r ≥ 0.
    #[serde(default)]
    pub r: f64,
}

fn one_usize() -> usize {
    1
}

/// `[output]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Write the interface history (interface.h5).
    #[serde(default = "yes")]
    pub history: bool,
    /// Record every this many steps.
    #[serde(default = "one_u64")]
    pub every: u64,
    /// Write the coupler's state (`coupler.ckpt`: step, time, every interface field, the
    /// penalty dissipation) every this many steps, replacing the previous one; 0: never.
    #[serde(default)]
    pub checkpoint_every: u64,
}

fn yes() -> bool {
    true
}
fn one_u64() -> u64 {
    1
}

impl Default for Output {
    fn default() -> Self {
        Self {
            history: true,
            every: 1,
            checkpoint_every: 0,
        }
    }
}

/// Where a field comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Producer {
    /// Participant index.
    Participant(usize),
    /// The coupler (the multiplier).
    Coupler,
}

impl Case {
    /// Reads and validates a case file.
    ///
    /// # Errors
    /// [`CaseError`] naming the file and field.
    pub fn load(path: &Path) -> Result<Self, CaseError> {
        let err = |field: &str, message: String| CaseError {
            file: path.into(),
            field: field.into(),
            message,
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| err("(file)", format!("cannot read: {e}")))?;
        Self::parse(&text, path)
    }

    /// Parses and validates case text; `path` names it in errors and resolves relative paths.
    ///
    /// # Errors
    /// [`CaseError`] naming the file and field.
    pub fn parse(text: &str, path: &Path) -> Result<Self, CaseError> {
        let mut case: Case = toml::from_str(text).map_err(|e| {
            let field = e
                .span()
                .map(|s| {
                    let line = text[..s.start].matches('\n').count() + 1;
                    format!("line {line}")
                })
                .unwrap_or_else(|| "(toml)".into());
            CaseError {
                file: path.into(),
                field,
                message: e.message().to_string(),
            }
        })?;
        case.file = path.into();
        case.dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        if case.dir.as_os_str().is_empty() {
            case.dir = PathBuf::from(".");
        }
        case.validate()?;
        Ok(case)
    }

    fn err(&self, field: impl Into<String>, message: impl Into<String>) -> CaseError {
        CaseError {
            file: self.file.clone(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// Builds the case's `[design]` (files relative to the case file) into `dir` and points
    /// every participant parameter `"$design/NAME"` at `dir/NAME`; the case then holds no
    /// `[design]`, so that a later call (a run of the built case) does not build it again.
    /// Without a `[design]` nothing happens (a `"$design/…"` parameter is refused by
    /// [`validate`](Self::validate)).
    ///
    /// # Errors
    /// [`CaseError`] naming the design field at fault (e.g. `design.x1/x2/x3` for leaflets
    /// that would intersect) or the file that could not be written.
    pub fn build_design(
        &mut self,
        dir: &Path,
    ) -> Result<Option<geometry::design::DesignOutput>, CaseError> {
        let Some(d) = &self.design else {
            return Ok(None);
        };
        let d = d.clone();
        self.freeze_as_given();
        let built = {
            let geo = |e: geometry::GeometryError| match e {
                geometry::GeometryError::Parameter { field, detail } => self.err(field, detail),
                e => self.err("design", e.to_string()),
            };
            let built = geometry::design::build_in(&d, &self.dir).map_err(geo)?;
            // A fresh directory: no file of an earlier design may be read by mistake.
            if dir.exists() {
                std::fs::remove_dir_all(dir)
                    .map_err(|e| self.err("design", format!("{}: {e}", dir.display())))?;
            }
            geometry::design::write(&built, dir).map_err(geo)?;
            built
        };
        self.use_design(dir)?;
        Ok(Some(built))
    }

    /// Keeps the case as it is now as the case as given ([`Case::as_given`]), unless it is
    /// kept already: called before a run resolves its files.
    pub fn freeze_as_given(&mut self) {
        if self.as_given.is_none() {
            self.as_given = toml::Value::try_from(&*self).ok();
        }
    }

    /// Points every participant parameter `"$design/NAME"` at `dir/NAME`, a design built
    /// already (by [`build_design`](Self::build_design) of this case or of another with the
    /// same `[design]`); the case then holds no `[design]`.
    ///
    /// # Errors
    /// [`CaseError`] naming the parameter whose file `dir` does not hold.
    pub fn use_design(&mut self, dir: &Path) -> Result<(), CaseError> {
        self.freeze_as_given();
        let abs = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        /// Points `"$design/NAME"` at `dir/NAME`; returns the first that names no file.
        fn point(v: &mut toml::Value, dir: &Path) -> Option<String> {
            match v {
                toml::Value::String(s) => {
                    let rest = s.strip_prefix("$design/")?.to_string();
                    let full = dir.join(&rest);
                    *s = full.display().to_string();
                    (!full.is_file()).then_some(rest)
                }
                toml::Value::Array(a) => a.iter_mut().filter_map(|x| point(x, dir)).next(),
                toml::Value::Table(t) => t.iter_mut().filter_map(|(_, x)| point(x, dir)).next(),
                _ => None,
            }
        }
        for i in 0..self.participant.len() {
            let mut missing = None;
            for (k, v) in self.participant[i].params.iter_mut() {
                if let Some(name) = point(v, &abs) {
                    missing.get_or_insert((k.clone(), name));
                }
            }
            if let Some((k, name)) = missing {
                return Err(self.err(
                    format!("participant[{i}].params.{k}"),
                    format!(
                        "\"$design/{name}\": the design wrote no such file (it wrote: {})",
                        std::fs::read_dir(dir)
                            .map(|d| d
                                .filter_map(|e| e
                                    .ok()
                                    .map(|e| e.file_name().to_string_lossy().into_owned()))
                                .collect::<Vec<_>>()
                                .join(", "))
                            .unwrap_or_default()
                    ),
                ));
            }
        }
        self.design = None;
        Ok(())
    }

    /// Refuses a participant parameter that still names a `"$design/…"` file (before
    /// [`build_design`](Self::build_design), or without a `[design]` table).
    ///
    /// # Errors
    /// [`CaseError`] naming `participant[i].params.KEY`.
    pub fn check_design_resolved(&self) -> Result<(), CaseError> {
        fn refers(v: &toml::Value) -> bool {
            match v {
                toml::Value::String(s) => s.starts_with("$design/"),
                toml::Value::Array(a) => a.iter().any(refers),
                toml::Value::Table(t) => t.values().any(refers),
                _ => false,
            }
        }
        for (i, p) in self.participant.iter().enumerate() {
            if let Some((k, _)) = p.params.iter().find(|(_, v)| refers(v)) {
                return Err(self.err(
                    format!("participant[{i}].params.{k}"),
                    "names a \"$design/…\" file the design was not built for (run it through `valsalva run` or `valsalva check`)",
                ));
            }
        }
        Ok(())
    }

    /// Every field name with its producer.
    pub fn fields(&self) -> BTreeMap<String, Producer> {
        let mut f = BTreeMap::new();
        for (i, p) in self.participant.iter().enumerate() {
            for w in &p.writes {
                f.insert(w.clone(), Producer::Participant(i));
            }
        }
        if let Some(m) = &self.multiplier {
            f.insert(m.field.clone(), Producer::Coupler);
        }
        f
    }

    /// Index of the participant called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.participant.iter().position(|p| p.name == name)
    }

    /// The serial order as participant indices.
    pub fn order(&self) -> Vec<usize> {
        match &self.coupling.order {
            Some(o) => o.iter().filter_map(|n| self.index_of(n)).collect(),
            None => (0..self.participant.len()).collect(),
        }
    }

    /// Applies `--stub ROLE=KIND` overrides (ROLE a role or a participant name).
    ///
    /// # Errors
    /// If nothing matches ROLE, or KIND is unknown.
    pub fn apply_stub(&mut self, spec: &str) -> Result<(), CaseError> {
        let (who, kind) = spec
            .split_once('=')
            .ok_or_else(|| self.err("--stub", format!("`{spec}`: expected ROLE=KIND")))?;
        let mut hit = false;
        for p in &mut self.participant {
            if p.role == who || p.name == who {
                p.kind = kind.into();
                hit = true;
            }
        }
        if !hit {
            return Err(self.err(
                "--stub",
                format!("`{who}` is neither a role nor a participant of this case"),
            ));
        }
        self.validate()
    }

    /// Full validation, run by [`load`](Self::load) and after every change.
    ///
    /// # Errors
    /// The first problem found.
    pub fn validate(&self) -> Result<(), CaseError> {
        if self.design.is_none() {
            self.check_design_resolved().map_err(|e| {
                self.err(
                    e.field,
                    "names a \"$design/…\" file, but the case has no [design] table",
                )
            })?;
        }
        let t = &self.time;
        if !(t.dt.is_finite() && t.dt > 0.0) {
            return Err(self.err(
                "time.dt",
                format!("{}: must be a positive number of seconds", t.dt),
            ));
        }
        match (t.steps, t.end) {
            (Some(_), Some(_)) => {
                return Err(self.err("time", "give either steps or end, not both"));
            }
            (None, None) => return Err(self.err("time", "give steps or end")),
            (None, Some(e)) if !(e.is_finite() && e > 0.0) => {
                return Err(self.err("time.end", format!("{e}: must be a positive time in s")));
            }
            (Some(0), _) => return Err(self.err("time.steps", "must be at least 1")),
            _ => {}
        }
        if !(0.0..=1.0).contains(&t.rho_inf) {
            return Err(self.err("time.rho_inf", format!("{}: must be in [0, 1]", t.rho_inf)));
        }
        if let Some(c) = &self.cycle {
            c.validate().map_err(|m| self.err("cycle", m))?;
        }
        if let Some(p) = &self.prestress {
            if !(p.tolerance.is_finite() && p.tolerance > 0.0 && p.tolerance < 1.0) {
                return Err(self.err(
                    "prestress.tolerance",
                    format!("{}: must be in (0, 1)", p.tolerance),
                ));
            }
            if p.max_iterations == 0 {
                return Err(self.err("prestress.max_iterations", "must be at least 1"));
            }
            if let Some(c) = &p.case
                && !self.dir.join(c).is_file()
            {
                return Err(self.err(
                    "prestress.case",
                    format!("{}: no such file", self.dir.join(c).display()),
                ));
            }
            if let Some(i) = self.participant.iter().position(|q| {
                q.role == "artery"
                    && p.artery.as_ref().is_none_or(|a| *a == q.name)
                    && q.params.contains_key("prestress")
            }) {
                return Err(self.err(
                    format!("participant[{i}].params.prestress"),
                    "the case's [prestress] computes S₀ inside the run: name no file as well",
                ));
            }
        }
        for (name, v) in [
            ("run.timeout", self.run.timeout),
            ("run.startup_timeout", self.run.startup_timeout),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.err(name, format!("{v}: must be a positive number of seconds")));
            }
        }
        if self.participant.is_empty() {
            return Err(self.err("participant", "a case needs at least one [[participant]]"));
        }
        let roles: Vec<&str> = ROLES.iter().map(|r| r.0).collect();
        let mut written: BTreeMap<&str, usize> = BTreeMap::new();
        for (i, p) in self.participant.iter().enumerate() {
            let at = |f: &str| format!("participant[{i}] ({}).{f}", p.name);
            if p.name.is_empty()
                || !p
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(self.err(
                    at("name"),
                    format!("`{}`: use ASCII letters, digits, '-' and '_'", p.name),
                ));
            }
            if self.participant[..i].iter().any(|q| q.name == p.name) {
                return Err(self.err(at("name"), format!("`{}` is used twice", p.name)));
            }
            if !roles.contains(&p.role.as_str()) {
                return Err(self.err(
                    at("role"),
                    format!("`{}`: expected one of {}", p.role, roles.join(", ")),
                ));
            }
            if p.kind != "solver" && !stubs::KINDS.iter().any(|k| k.0 == p.kind) {
                return Err(self.err(at("kind"), stubs::unknown_kind(&p.kind)));
            }
            if let Some(prog) = &p.program {
                let full = self.dir.join(prog);
                if !full.is_file() {
                    return Err(
                        self.err(at("program"), format!("{}: no such file", full.display()))
                    );
                }
            }
            for (k, w) in p.writes.iter().enumerate() {
                if let Some(j) = written.insert(w, i) {
                    return Err(self.err(
                        at(&format!("writes[{k}]")),
                        format!(
                            "field `{w}` is already written by `{}`",
                            self.participant[j].name
                        ),
                    ));
                }
            }
            if p.kind != "solver" {
                let params = toml::to_string(&p.params).unwrap_or_default();
                stubs::validate(&p.kind, &params, &p.writes)
                    .map_err(|m| self.err(at("params"), m))?;
                if p.kind == "replay"
                    && let Some(toml::Value::String(f)) = p.params.get("file")
                    && !f.starts_with("$design/")
                    && !self.dir.join(f).is_file()
                {
                    return Err(self.err(
                        at("params.file"),
                        format!("{}: no such file", self.dir.join(f).display()),
                    ));
                }
            }
        }
        let fields = self.fields();
        if let Some(m) = &self.multiplier {
            if written.contains_key(m.field.as_str()) {
                return Err(self.err(
                    "multiplier.field",
                    format!(
                        "`{}` is written by a participant; the coupler produces it",
                        m.field
                    ),
                ));
            }
            for (f, name) in [
                ("multiplier.fluid_velocity", &m.fluid_velocity),
                ("multiplier.structure_velocity", &m.structure_velocity),
            ] {
                if !written.contains_key(name.as_str()) {
                    return Err(self.err(f, format!("no participant writes `{name}`")));
                }
            }
            if let Some(n) = &m.normal
                && !written.contains_key(n.as_str())
            {
                return Err(self.err("multiplier.normal", format!("no participant writes `{n}`")));
            }
            if let Some(w) = &m.weight
                && !fields.contains_key(w.as_str())
            {
                return Err(self.err(
                    "multiplier.weight",
                    format!("`{w}` is not a field a participant writes and another reads"),
                ));
            }
            if m.normal.is_none() && m.dim != 1 {
                return Err(self.err("multiplier.normal", "needed when dim > 1"));
            }
            if !(m.beta.is_finite() && m.beta > 0.0) {
                return Err(self.err("multiplier.beta", format!("{}: must be positive", m.beta)));
            }
            if !(m.r.is_finite() && m.r >= 0.0) {
                return Err(self.err("multiplier.r", format!("{}: must be non-negative", m.r)));
            }
        }
        let names: Vec<&str> = fields.keys().map(String::as_str).collect();
        for (i, p) in self.participant.iter().enumerate() {
            for (k, r) in p.reads.iter().enumerate() {
                if !fields.contains_key(r) {
                    return Err(self.err(
                        format!("participant[{i}] ({}).reads[{k}]", p.name),
                        format!(
                            "no participant writes field `{r}` (fields: {})",
                            names.join(", ")
                        ),
                    ));
                }
                if written.get(r.as_str()) == Some(&i) {
                    return Err(self.err(
                        format!("participant[{i}] ({}).reads[{k}]", p.name),
                        format!("`{r}` is its own output"),
                    ));
                }
            }
        }
        let c = &self.coupling;
        if c.max_iterations == 0 || c.min_iterations > c.max_iterations {
            return Err(self.err(
                "coupling.max_iterations",
                "need 1 ≤ min_iterations ≤ max_iterations",
            ));
        }
        if let Some(o) = &c.order {
            for (k, n) in o.iter().enumerate() {
                if self.index_of(n).is_none() {
                    return Err(self.err(
                        format!("coupling.order[{k}]"),
                        format!("no participant `{n}`"),
                    ));
                }
            }
            if o.len() != self.participant.len() || (0..o.len()).any(|k| o[..k].contains(&o[k])) {
                return Err(self.err("coupling.order", "must name every participant once"));
            }
        }
        for (k, cv) in c.convergence.iter().enumerate() {
            if !fields.contains_key(&cv.field) {
                return Err(self.err(
                    format!("coupling.convergence[{k}].field"),
                    format!("no field `{}`", cv.field),
                ));
            }
            let limits = [cv.relative, cv.absolute, cv.residual_relative];
            if !(limits.iter().all(|l| *l >= 0.0) && limits.iter().sum::<f64>() > 0.0) {
                return Err(self.err(
                    format!("coupling.convergence[{k}]"),
                    "give a positive relative, absolute or residual_relative limit (none negative)",
                ));
            }
        }
        if c.convergence.is_empty() && c.max_iterations > 1 {
            return Err(self.err(
                "coupling.convergence",
                "iterating needs at least one convergence measure (or max_iterations = 1)",
            ));
        }
        let order = self.order();
        let pos = |i: usize| order.iter().position(|&o| o == i).unwrap_or(0);
        let mut grouped: Vec<&str> = Vec::new();
        for (k, a) in c.acceleration.iter().enumerate() {
            let at = |f: &str| format!("coupling.acceleration[{k}].{f}");
            if a.fields.is_empty() {
                return Err(self.err(at("fields"), "empty"));
            }
            for f in &a.fields {
                match fields.get(f) {
                    None => return Err(self.err(at("fields"), format!("no field `{f}`"))),
                    Some(Producer::Coupler) => {
                        return Err(self.err(at("fields"), format!("`{f}` is the multiplier")));
                    }
                    Some(Producer::Participant(p)) => {
                        if c.scheme == Scheme::Serial {
                            // A serial scheme accelerates data that flow backwards in the order.
                            let forward = self
                                .participant
                                .iter()
                                .enumerate()
                                .any(|(q, part)| part.reads.contains(f) && pos(q) > pos(*p));
                            if forward {
                                return Err(self.err(at("fields"), format!(
                                    "`{f}` is read by a participant after its producer in the serial order; a serial scheme accelerates the data sent back to earlier participants"
                                )));
                            }
                        }
                    }
                }
                if grouped.contains(&f.as_str()) {
                    return Err(self.err(at("fields"), format!("`{f}` is in two groups")));
                }
                grouped.push(f);
            }
            if !(a.initial_relaxation > 0.0 && a.initial_relaxation <= 1.0)
                && a.method != Method::Constant
            {
                return Err(self.err(
                    at("initial_relaxation"),
                    format!("{}: must be in (0, 1]", a.initial_relaxation),
                ));
            }
            if !(a.initial_relaxation > 0.0 && a.initial_relaxation.is_finite()) {
                return Err(self.err(
                    at("initial_relaxation"),
                    format!("{}: must be positive", a.initial_relaxation),
                ));
            }
            if a.method == Method::IqnIls && a.max_used_iterations == 0 {
                return Err(self.err(at("max_used_iterations"), "must be at least 1"));
            }
            if !(0.0..1.0).contains(&a.filter) {
                return Err(self.err(at("filter"), format!("{}: must be in [0, 1)", a.filter)));
            }
        }
        if c.extrapolation > 1 {
            return Err(self.err(
                "coupling.extrapolation",
                format!("{}: must be 0 (none) or 1 (linear)", c.extrapolation),
            ));
        }
        if self.output.every == 0 {
            return Err(self.err("output.every", "must be at least 1"));
        }
        Ok(())
    }
}
