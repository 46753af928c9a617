//! The driver of a coupled run (preCICE's participant loop, from the coupler's side): start
//! the participants, set them up (`handshake`), step the windows by the coupling scheme
//! (`scheme`), record the results, and stop every participant in order
//! on every path.
//!
//! One step, all participants in lock-step at the same generalized-α levels:
//! ```text
//! BeginStep(n, t, Δt, α)                  → every participant predicts
//! repeat k = 1, 2, …                      (coupling iterations, scheme)
//!   serial:   for p in order: inputs of p → p solves → outputs of p
//!   parallel: all participants solve with the inputs of iteration k
//!   convergence of every measured field   (convergence)
//!   acceleration of each group: xᵏ⁺¹ = A(xᵏ, x̃ᵏ)   (accel)
//! λⁿ⁺¹ = (λⁿ + β (u_f − u_s)ⁿ⁺ᵅᶠ · n)/(1 + r)     (multiplier)
//! AcceptStep(n)                           → every participant advances its state
//! ```
//!
//! | module | concern |
//! |---|---|
//! | `peers` | links, control messages, timeouts, liveness |
//! | `fields` | the interface fields and their exchange (headers checked) |
//! | `handshake` | handshake, configuration, field lengths, channels |
//! | `scheme` | one window: serial or parallel coupling iterations |
//! | `convergence` | convergence measures per field |
//! | [`crate::accel`] | constant, Aitken, IQN-ILS |
//! | `multiplier` | the semi-implicit multiplier update |
//! | `checkpoint` | the coupler's state at a step boundary (`output.checkpoint_every`) |
//! | [`crate::signals`], `progress` | stop signals; the progress display |

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use protocol::GenAlpha;
use protocol::message::{self, Configure, Down, MultiplierInfo, StepInfo, Up};

use crate::accel::Group;
use crate::case::{Case, OnMax, Producer};
use crate::convergence::Measures;
use crate::error::CouplerError;
use crate::fields::{self, Field};
use crate::output::{History, ParticipantSummary, Summary};
use crate::peers::{Peer, Peers};
use crate::progress::Progress;
use crate::supervisor::{Launcher, Status};

pub use crate::signals::{SIGNAL, install_signal_handlers};

/// Options of a run that do not belong in the case.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory.
    pub out_dir: PathBuf,
    /// Run id (default: made from the time and the process id).
    pub run_id: Option<String>,
    /// Show a progress bar on a terminal, or log lines.
    pub progress: bool,
    /// Override of `run.timeout`, in s.
    pub timeout: Option<f64>,
    /// Continue from the last complete checkpoint in `out_dir` (`--resume`).
    pub resume: bool,
}

/// True when `VALSALVA_TRACE` is set: every coupling iteration's residuals go to stderr.
pub(crate) fn trace() -> bool {
    static T: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *T.get_or_init(|| std::env::var_os("VALSALVA_TRACE").is_some())
}

/// A new run id: 12 hex digits from the clock and the process id.
pub fn new_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!(
        "{:08x}{:04x}",
        (nanos as u64) & 0xffff_ffff,
        std::process::id() & 0xffff
    )
}

/// The state of a run as the coupler holds it.
pub(crate) struct Engine<'c> {
    /// The case.
    pub case: &'c Case,
    /// The participants.
    pub peers: Peers,
    /// The interface fields.
    pub fields: Vec<Field>,
    /// The acceleration groups.
    pub groups: Vec<Group>,
    /// The convergence measures.
    pub measures: Measures,
    /// Version of each field each consumer last got: sent[peer][field].
    pub sent: Vec<Vec<u64>>,
    /// summary.json as it grows.
    pub summary: Summary,
    /// interface.h5.
    pub history: Option<History>,
    /// The multiplier field, if the case has one.
    pub multiplier: Option<usize>,
    /// Penalty dissipation so far.
    pub dissipation: f64,
    /// Wall time of the pieces before this one (a resumed run's, as its checkpoint has it),
    /// s: summary.json's wall time is of the whole run.
    pub wall_before: f64,
    /// Output directory.
    pub out_dir: PathBuf,
    /// The run resumes from a checkpoint.
    pub resume: bool,
}

impl Engine<'_> {
    /// The generalized-α parameters of the run, one set for every process.
    pub(crate) fn alpha(&self) -> GenAlpha {
        GenAlpha::from_rho_inf(self.case.time.rho_inf)
    }

    /// Writes a checkpoint of the state after step `n` (ending at `t`): every participant
    /// its file, then the coupler its own; then drops the acceleration history (the
    /// documented reset of [`crate::checkpoint`]).
    fn checkpoint(&mut self, n: u64, t: f64) -> Result<(), CouplerError> {
        use crate::checkpoint as ck;
        let dir = ck::begin(&self.out_dir)?;
        for i in 0..self.peers.len() {
            let path = dir.join(format!("{}.ckpt", self.peers.list[i].name));
            self.peers.send(
                i,
                &Down::WriteCheckpoint {
                    path: path.display().to_string(),
                },
                format!("step {n} (write checkpoint)"),
            )?;
        }
        for i in 0..self.peers.len() {
            match self.peers.wait(i)? {
                Up::CheckpointDone => {}
                u => return Err(self.peers.unexpected(i, &u, "CheckpointDone")),
            }
        }
        let records = self.history.as_ref().map_or(0, History::records);
        ck::Checkpoint::take(
            self.case,
            n,
            t,
            self.dissipation,
            &self.fields,
            &self.summary,
            records,
        )
        .write(&dir.join(ck::FILE))?;
        ck::commit(&self.out_dir)?;
        self.groups = self.new_groups();
        // The summary as of the checkpoint, so that a run killed past it leaves one too.
        self.sync_timings();
        self.update_cycle();
        self.summary.write(&self.out_dir)
    }

    /// The acceleration groups of the case, with empty histories.
    fn new_groups(&self) -> Vec<Group> {
        self.case
            .coupling
            .acceleration
            .iter()
            .map(|a| {
                let members = a
                    .fields
                    .iter()
                    .map(|f| fields::index(&self.fields, f).expect("validated"))
                    .collect();
                Group::new(a, members, &self.fields)
            })
            .collect()
    }

    /// Restores the run from the checkpoint `c` in `dir` ([`load_checkpoint`]): every
    /// participant reads its file, the coupler its fields, dissipation and summary.
    fn resume(
        &mut self,
        dir: &Path,
        c: crate::checkpoint::Checkpoint,
    ) -> Result<crate::checkpoint::Checkpoint, CouplerError> {
        for i in 0..self.peers.len() {
            let path = dir.join(format!("{}.ckpt", self.peers.list[i].name));
            if !path.is_file() {
                return Err(CouplerError::Checkpoint(format!(
                    "{} is missing: the checkpoint of step {} has no state of participant `{}`",
                    path.display(),
                    c.step,
                    self.peers.list[i].name
                )));
            }
            self.peers.send(
                i,
                &Down::ReadCheckpoint {
                    path: path.display().to_string(),
                },
                format!("resume from step {} (read checkpoint)", c.step),
            )?;
        }
        for i in 0..self.peers.len() {
            match self.peers.wait(i)? {
                Up::CheckpointDone => {}
                u => return Err(self.peers.unexpected(i, &u, "CheckpointDone")),
            }
        }
        c.restore(&mut self.fields)?;
        self.dissipation = c.dissipation;
        let s = &mut self.summary;
        let before = &c.summary;
        s.steps = before.steps;
        s.simulated_time = before.simulated_time;
        s.step_records = before.step_records.clone();
        s.series = before.series.clone();
        s.unconverged = before.unconverged.clone();
        s.unconverged_steps = before.unconverged_steps;
        s.resumed_from.push(c.step);
        self.wall_before = before.wall_time;
        Ok(c)
    }

    /// The cycle's figures from the series so far, into the summary ([`crate::cycle`]).
    fn update_cycle(&mut self) {
        if let Some(c) = &self.case.cycle {
            self.summary.cycle = Some(crate::cycle::CycleFigures::of(
                c,
                &self.summary.series,
                self.case.time.dt,
            ));
        }
    }

    /// `cycle.png` of the series so far, for a case with `[cycle]`.
    fn plot_cycle(&self) -> Result<(), CouplerError> {
        match &self.case.cycle {
            Some(c) => crate::cycle::plot(
                c,
                &self.summary.series,
                self.case.time.dt,
                &self.out_dir.join("cycle.png"),
            ),
            None => Ok(()),
        }
    }

    /// The coupler's exchange and waiting times into the summary.
    fn sync_timings(&mut self) {
        self.summary.coupler.exchange = self.peers.exchange;
        self.summary.coupler.waiting = self.peers.waiting;
    }
}

/// `results.xdmf` in `out`: every XDMF series the participants wrote there (the fluid's times
/// first, then the wall's and the leaflets', then the rest by name) as one temporal
/// collection ([`iga::output::write_collection`]).
///
/// # Errors
/// A series that cannot be read, or the file that cannot be written.
pub fn results_collection(out: &Path) -> Result<Option<PathBuf>, iga::IgaError> {
    let mut stems: Vec<String> = std::fs::read_dir(out)
        .map(|d| {
            d.filter_map(Result::ok)
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name.strip_suffix(".xdmf").map(str::to_owned)
                })
                .filter(|s| s != RESULTS_STEM)
                .collect()
        })
        .unwrap_or_default();
    let rank = |s: &str| match s {
        "fluid" => 0,
        "artery" => 1,
        "shell" => 2,
        _ => 3,
    };
    stems.sort_by(|a, b| rank(a).cmp(&rank(b)).then(a.cmp(b)));
    let refs: Vec<&str> = stems.iter().map(String::as_str).collect();
    iga::output::write_collection(out, &refs, &format!("{RESULTS_STEM}.xdmf"))
}

/// The stem of the results collection.
const RESULTS_STEM: &str = "results";

/// The last complete checkpoint in `out` and its directory, checked against `case` (which
/// may change iteration caps and the policy at the coupling's cap only:
/// [`crate::checkpoint::ITERATION_CAPS`], [`crate::checkpoint::CAP_POLICY`]).
///
/// # Errors
/// [`CouplerError::Checkpoint`]: none there, or of another case or version (the difference
/// named); [`CouplerError::Output`]: unreadable.
pub fn load_checkpoint(
    case: &Case,
    out: &Path,
) -> Result<(PathBuf, crate::checkpoint::Checkpoint), CouplerError> {
    use crate::checkpoint as ck;
    let dir = ck::latest(out).ok_or_else(|| {
        CouplerError::Checkpoint(format!(
            "--resume: no complete checkpoint in {} (a case needs `[output] \
             checkpoint_every = N`)",
            out.join(ck::DIR).display()
        ))
    })?;
    let c = ck::Checkpoint::read(&dir.join(ck::FILE))?;
    c.check_against(case)?;
    Ok((dir, c))
}

/// Runs a case to its end. The summary is written on every path, the history as it goes.
///
/// # Errors
/// The first failure, with the summary as far as the run got (its status names the error).
pub fn run_case(
    case: &Case,
    opts: &RunOptions,
    launcher: &mut dyn Launcher,
) -> Result<Summary, (CouplerError, Summary)> {
    let t_start = Instant::now();
    let run_id = opts.run_id.clone().unwrap_or_else(new_run_id);
    let mut summary = Summary {
        status: "running".into(),
        case: case.case.name.clone(),
        case_file: case.file.display().to_string(),
        run_id: run_id.clone(),
        steps_planned: case.time.n_steps(),
        ..Default::default()
    };
    if let Err(e) = case.check_design_resolved() {
        summary.status = e.to_string();
        return Err((e.into(), summary));
    }
    // A checkpoint that is not this run's is refused before anything starts, and before
    // anything in the directory (its summary first) is touched.
    let checkpoint = if opts.resume {
        match load_checkpoint(case, &opts.out_dir) {
            Ok(c) => Some(c),
            Err(e) => {
                summary.status = e.to_string();
                return Err((e, summary));
            }
        }
    } else {
        None
    };
    if let Err(e) = std::fs::create_dir_all(&opts.out_dir) {
        let err = CouplerError::Output {
            path: opts.out_dir.display().to_string(),
            detail: e.to_string(),
        };
        summary.status = err.to_string();
        return Err((err, summary));
    }
    let fields = fields::fields_of(case);
    let multiplier = case
        .multiplier
        .as_ref()
        .and_then(|m| fields.iter().position(|f| f.name == m.field));
    let n_fields = fields.len();
    summary.on_max_iterations = match case.coupling.on_max_iterations {
        OnMax::Fail => "fail",
        OnMax::Continue => "continue",
    }
    .into();
    let mut engine = Engine {
        case,
        peers: Peers::new(Duration::from_secs_f64(
            opts.timeout.unwrap_or(case.run.timeout),
        )),
        measures: Measures::new(case, &fields),
        fields,
        groups: Vec::new(),
        sent: vec![vec![0; n_fields]; case.participant.len()],
        summary,
        history: None,
        multiplier,
        dissipation: 0.0,
        wall_before: 0.0,
        out_dir: opts.out_dir.clone(),
        resume: opts.resume,
    };
    let result = drive(&mut engine, &run_id, opts, launcher, t_start, checkpoint);
    stop(&mut engine, result.is_ok());
    engine.sync_timings();
    for p in &engine.peers.list {
        let mut s = p.summary.clone();
        s.program = p.handle.program();
        engine.summary.participants.insert(p.name.clone(), s);
    }
    // Every child is gone: drop our ends of the links, then remove what the run left.
    engine.peers.list.clear();
    launcher.teardown(&run_id);
    engine.summary.wall_time = engine.wall_before + t_start.elapsed().as_secs_f64();
    let n = engine.summary.step_records.len();
    engine.summary.mean_iterations = if n > 0 {
        engine
            .summary
            .step_records
            .iter()
            .map(|r| f64::from(r.iterations))
            .sum::<f64>()
            / n as f64
    } else {
        0.0
    };
    engine.summary.max_iterations = engine
        .summary
        .step_records
        .iter()
        .map(|r| r.iterations)
        .max()
        .unwrap_or(0);
    engine.update_cycle();
    let plotted = engine.plot_cycle();
    // The participants' series as one ParaView collection (every exit path: they are
    // complete up to the last output written).
    if let Err(e) = results_collection(&opts.out_dir) {
        eprintln!("valsalva: results.xdmf not written: {e}");
    }
    // … and the frames of its cutting planes.
    if let Err(e) = crate::planes::write_all_frames(&opts.out_dir) {
        eprintln!("valsalva: plane frames not written: {e}");
    }
    let result = result.and(plotted);
    match result {
        Ok(()) => {
            engine.summary.status = "ok".into();
            match engine.summary.write(&opts.out_dir) {
                Ok(()) => Ok(engine.summary),
                Err(e) => Err((e, engine.summary)),
            }
        }
        Err(e) => {
            engine.summary.status = format!("error: {e}");
            let _ = engine.summary.write(&opts.out_dir);
            Err((e, engine.summary))
        }
    }
}

fn drive(
    e: &mut Engine<'_>,
    run_id: &str,
    opts: &RunOptions,
    launcher: &mut dyn Launcher,
    t_start: Instant,
    checkpoint: Option<(PathBuf, crate::checkpoint::Checkpoint)>,
) -> Result<(), CouplerError> {
    let case = e.case;
    for i in 0..case.participant.len() {
        let (ep, handle) = launcher.launch(case, i, run_id, &opts.out_dir)?;
        let p = &case.participant[i];
        let idx = |names: &[String]| -> Vec<usize> {
            names
                .iter()
                .filter_map(|n| e.fields.iter().position(|f| &f.name == n))
                .collect()
        };
        e.peers.list.push(Peer {
            name: p.name.clone(),
            ep,
            handle,
            stage: "start-up".into(),
            inputs: idx(&p.reads),
            outputs: idx(&p.writes),
            summary: ParticipantSummary {
                role: p.role.clone(),
                kind: p.kind.clone(),
                ..Default::default()
            },
            done: false,
        });
    }
    e.setup(run_id, Duration::from_secs_f64(case.run.startup_timeout))?;
    e.groups = e.new_groups();
    let resumed = match checkpoint {
        Some((dir, c)) => Some(e.resume(&dir, c)?),
        None => None,
    };
    if case.output.history {
        let t0 = Instant::now();
        let tracks: Vec<(String, String, &[f64])> = e
            .fields
            .iter()
            .map(|f| {
                let producer = match f.producer {
                    Producer::Participant(p) => case.participant[p].name.clone(),
                    Producer::Coupler => "coupler".into(),
                };
                (producer, f.name.clone(), f.value.as_slice())
            })
            .collect();
        let path = opts.out_dir.join(message::history::FILE);
        e.history = Some(match &resumed {
            Some(c) => History::reopen(&path, &tracks, c.history_records)?,
            None => History::create(&path, &tracks)?,
        });
        e.summary.coupler.output += t0.elapsed().as_secs_f64();
    }
    let steps = case.time.n_steps();
    let first = resumed.as_ref().map_or(0, |c| c.step + 1);
    let mut progress = Progress::new(steps, first, opts.progress);
    let mut last_summary = Instant::now();
    let mut last_plot = Instant::now();
    let alpha = e.alpha();
    let mut summary_every = Duration::from_secs(2);
    if let Some(c) = &resumed {
        eprintln!(
            "valsalva: resumed from the checkpoint of step {} (t = {:e} s)",
            c.step, c.t
        );
        let caps = c.check_against(case).unwrap_or_default();
        if !caps.is_empty() {
            eprintln!("valsalva: iteration caps changed: {}", caps.join(", "));
        }
    }
    for n in first..steps {
        crate::signals::check()?;
        let info = StepInfo {
            step: n,
            t: n as f64 * case.time.dt,
            dt: case.time.dt,
            alpha,
        };
        let rec = e.step(&info)?;
        let t0 = Instant::now();
        if let Some(h) = &mut e.history
            && (n % case.output.every == 0 || n + 1 == steps)
        {
            let values: Vec<&[f64]> = e.fields.iter().map(|f| f.consumed.as_slice()).collect();
            h.record(n, info.t_end(), rec.iterations, &values)?;
        }
        e.summary.steps = n + 1;
        e.summary.simulated_time = info.t_end();
        progress.step(&rec, t_start);
        e.summary.step_records.push(rec);
        let every = case.output.checkpoint_every;
        if every > 0 && ((n + 1) % every == 0 || n + 1 == steps) {
            e.summary.wall_time = e.wall_before + t_start.elapsed().as_secs_f64();
            e.checkpoint(n, info.t_end())?;
        }
        if last_summary.elapsed() > summary_every {
            let t1 = Instant::now();
            e.summary.wall_time = e.wall_before + t_start.elapsed().as_secs_f64();
            e.sync_timings();
            e.update_cycle();
            e.summary.write(&opts.out_dir)?;
            if last_plot.elapsed() > Duration::from_secs(60) {
                e.plot_cycle()?;
                last_plot = Instant::now();
            }
            // Keep the rewrites of a growing summary under ~5 % of the run.
            summary_every = summary_every.max(t1.elapsed() * 20);
            last_summary = Instant::now();
        }
        e.summary.coupler.output += t0.elapsed().as_secs_f64();
    }
    progress.finish();
    // Orderly end: every participant finalizes and says goodbye.
    e.peers.broadcast(&Down::Shutdown, "shutdown (finalize)")?;
    for i in 0..e.peers.len() {
        match e.peers.wait(i)? {
            Up::Bye {
                timings,
                quantities,
            } => {
                let s = &mut e.peers.list[i].summary;
                s.timings = timings;
                for q in quantities {
                    s.quantities.insert(q.name, q.value);
                }
                e.peers.list[i].done = true;
            }
            u => return Err(e.peers.unexpected(i, &u, "Bye")),
        }
    }
    Ok(())
}

/// Stops every participant: after a clean end they exit by themselves; otherwise those still
/// alive are told to shut down, given a moment, then killed. Every child is reaped.
fn stop(e: &mut Engine<'_>, clean: bool) {
    e.history = None; // closes interface.h5
    if !clean {
        for p in &mut e.peers.list {
            if p.handle.status() == Status::Alive {
                let _ = p.ep.send(&message::encode(&Down::Shutdown));
            }
        }
    }
    let grace = if clean {
        Duration::from_secs(10)
    } else {
        Duration::from_millis(500)
    };
    let t0 = Instant::now();
    for p in &mut e.peers.list {
        let left = grace.saturating_sub(t0.elapsed());
        if !p.handle.wait_for_exit(left) {
            p.handle.kill();
        }
    }
}

/// `valsalva run` in one call: load, apply stubs, run with processes. For the CLI and tests.
///
/// # Errors
/// As [`run_case`], or a bad case.
pub fn run_file(
    path: &Path,
    stubs: &[String],
    opts: &RunOptions,
    bin_dir: Option<PathBuf>,
) -> Result<Summary, (CouplerError, Option<Summary>)> {
    let mut case = Case::load(path).map_err(|e| (e.into(), None))?;
    for s in stubs {
        case.apply_stub(s).map_err(|e| (e.into(), None))?;
    }
    run_loaded(case, opts, bin_dir)
}

/// [`run_file`] of a case loaded already (and changed, e.g. by a study's design).
///
/// # Errors
/// As [`run_file`].
pub fn run_loaded(
    mut case: Case,
    opts: &RunOptions,
    bin_dir: Option<PathBuf>,
) -> Result<Summary, (CouplerError, Option<Summary>)> {
    // A resumed run's checkpoint is checked before the design is rebuilt over the old one.
    if opts.resume {
        load_checkpoint(&case, &opts.out_dir).map_err(|e| (e, None))?;
    }
    // Remains of runs whose coupler was killed outright (nobody left to clean up after them).
    protocol::ipc::purge_stale_runs(&protocol::ipc::default_root());
    let mut launcher =
        crate::supervisor::ProcessLauncher::new(bin_dir, protocol::ipc::default_root());
    launcher.participant_timeout = opts.timeout.unwrap_or(case.run.timeout).max(60.0) * 2.0;
    prepare(&mut case, opts, &mut launcher).map_err(|e| (e, None))?;
    run_case(&case, opts, &mut launcher).map_err(|(e, s)| (e, Some(s)))
}

/// What a run does before any of its processes starts: the design, once, into
/// `<out>/design/` (the participants read its files), then the `[prestress]`, if any
/// ([`crate::prestress::prepare`]). `valsalva run` and the verification runs both take this
/// path.
///
/// # Errors
/// The design's or the prestress's.
pub fn prepare(
    case: &mut Case,
    opts: &RunOptions,
    launcher: &mut crate::supervisor::ProcessLauncher,
) -> Result<(), CouplerError> {
    case.build_design(&opts.out_dir.join("design"))?;
    crate::prestress::prepare(case, &opts.out_dir, launcher, opts.resume, opts.progress)?;
    Ok(())
}

/// The [`Configure`] message of participant `i` of `case`.
pub fn configure(
    case: &Case,
    i: usize,
    out_dir: &Path,
    alpha: GenAlpha,
    steps: u64,
    resume: bool,
) -> Configure {
    let p = &case.participant[i];
    let multiplier = case
        .multiplier
        .as_ref()
        .filter(|m| p.reads.contains(&m.field))
        .map(|m| MultiplierInfo {
            field: m.field.clone(),
            beta: m.beta,
            r: m.r,
        });
    Configure {
        participant: p.name.clone(),
        kind: p.kind.clone(),
        params_toml: toml::to_string(&p.params).unwrap_or_default(),
        case_dir: case.dir.display().to_string(),
        out_dir: out_dir.display().to_string(),
        inputs: p.reads.clone(),
        outputs: p.writes.clone(),
        dt: case.time.dt,
        steps,
        alpha,
        multiplier,
        resume,
    }
}
