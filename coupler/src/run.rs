//! The coupled run: start, handshake, the generalized-α time loop with coupling iterations,
//! acceleration and the multiplier update, results, and an orderly stop on every path.
//!
//! One step (DESIGN.md §3), all participants in lock-step:
//! ```text
//! BeginStep(n, t, Δt, α)                  → every participant predicts
//! repeat k = 1, 2, …                      (coupling iterations)
//!   serial:   for p in order: inputs of p → p solves → outputs of p
//!   parallel: all participants solve with the inputs of iteration k
//!   convergence: ‖x̃ᵏ − xᵏ‖ ≤ rel ‖x̃ᵏ‖ + abs for every measured field
//!   acceleration of each group: xᵏ⁺¹ = A(xᵏ, x̃ᵏ)
//! λⁿ⁺¹ = (λⁿ + β (u_f − u_s)ⁿ⁺ᵅᶠ · n)/(1 + r)
//! AcceptStep(n)                           → every participant advances its state
//! ```

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use protocol::message::{
    self, Configure, Down, FieldId, FieldSpec, MultiplierInfo, PROTOCOL_VERSION, StepInfo,
    TimeLevel, Up,
};
use protocol::{Endpoint, FieldHeader, GenAlpha};

use crate::accel::{self, Accelerator};
use crate::case::{Case, OnMax, Producer, Scheme};
use crate::error::CouplerError;
use crate::output::{History, ParticipantSummary, StepRecord, Summary};
use crate::supervisor::{Handle, Launcher, Status};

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
}

/// True when `VALSALVA_TRACE` is set: every coupling iteration's residuals go to stderr.
fn trace() -> bool {
    static T: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *T.get_or_init(|| std::env::var_os("VALSALVA_TRACE").is_some())
}

/// A signal number set by the handler, 0 if none.
pub static SIGNAL: AtomicUsize = AtomicUsize::new(0);

/// Installs SIGINT/SIGTERM/SIGHUP handlers that ask the run to stop (once per process).
pub fn install_signal_handlers() {
    static DONE: std::sync::Once = std::sync::Once::new();
    DONE.call_once(|| {
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            let flag = Arc::new(std::sync::atomic::AtomicBool::new(false));
            let _ = signal_hook::flag::register(sig, flag.clone());
            std::thread::spawn(move || {
                loop {
                    if flag.load(Ordering::Relaxed) {
                        SIGNAL.store(sig as usize, Ordering::SeqCst);
                        flag.store(false, Ordering::Relaxed);
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            });
        }
    });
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

struct Peer {
    name: String,
    ep: Box<dyn Endpoint>,
    handle: Handle,
    stage: String,
    inputs: Vec<usize>,
    outputs: Vec<usize>,
    summary: ParticipantSummary,
    done: bool,
}

struct Field {
    name: String,
    producer: Producer,
    consumers: Vec<usize>,
    len: usize,
    /// x: what consumers get.
    value: Vec<f64>,
    /// x̃: the producer's newest output.
    raw: Vec<f64>,
    /// x̃ of the previous iteration (the reference of non-accelerated fields).
    prev_raw: Vec<f64>,
    /// What the consumers used in the last coupling iteration of the step (recorded in the
    /// history, so a replay feeds a consumer exactly what it had).
    consumed: Vec<f64>,
    version: u64,
    group: Option<usize>,
}

struct Group {
    fields: Vec<usize>,
    acc: Box<dyn Accelerator>,
    x: Vec<f64>,
    xt: Vec<f64>,
}

struct Engine<'c> {
    case: &'c Case,
    peers: Vec<Peer>,
    fields: Vec<Field>,
    groups: Vec<Group>,
    /// Version of each field each consumer last got: sent[peer][field].
    sent: Vec<Vec<u64>>,
    timeout: Duration,
    summary: Summary,
    history: Option<History>,
    multiplier: Option<usize>,
    dissipation: f64,
    out_dir: PathBuf,
}

fn cut(s: &str) -> String {
    s.chars().take(120).collect()
}

impl Engine<'_> {
    fn peer_error(&mut self, i: usize, what: String) -> CouplerError {
        let p = &self.peers[i];
        CouplerError::Peer {
            participant: p.name.clone(),
            program: p.handle.program(),
            pid: p
                .handle
                .pid()
                .map(|x| format!(", pid {x}"))
                .unwrap_or_default(),
            what,
            stage: p.stage.clone(),
            log: p
                .handle
                .log_tail(5)
                .map(|t| format!("; its log ends:\n{t}"))
                .unwrap_or_default(),
        }
    }

    /// The stop signal, if one came.
    fn watch_signal(&self) -> Result<(), CouplerError> {
        let sig = SIGNAL.load(Ordering::SeqCst);
        if sig != 0 {
            let name = match sig as i32 {
                libc::SIGINT => "SIGINT",
                libc::SIGHUP => "SIGHUP",
                _ => "SIGTERM",
            };
            return Err(CouplerError::Interrupted(name.into()));
        }
        Ok(())
    }

    /// Checks every participant's liveness and the stop signal.
    fn watch(&mut self) -> Result<(), CouplerError> {
        self.watch_signal()?;
        for i in 0..self.peers.len() {
            if self.peers[i].done {
                continue;
            }
            if let Status::Gone(how) = self.peers[i].handle.status() {
                // Its last word may be waiting in the queue.
                if let Ok(Some(bytes)) = self.peers[i].ep.recv(Duration::ZERO)
                    && let Ok(Up::Error { stage, message }) = message::decode::<Up>(&bytes)
                {
                    return Err(CouplerError::Reported {
                        participant: self.peers[i].name.clone(),
                        stage,
                        message,
                    });
                }
                return Err(self.peer_error(i, how));
            }
        }
        Ok(())
    }

    fn send(&mut self, i: usize, msg: &Down, stage: String) -> Result<(), CouplerError> {
        let t0 = Instant::now();
        self.peers[i].stage = stage;
        let r = self.peers[i].ep.send(&message::encode(msg));
        self.summary.coupler.exchange += t0.elapsed().as_secs_f64();
        r.map_err(|source| CouplerError::Transport {
            participant: self.peers[i].name.clone(),
            source,
        })
    }

    fn wait(&mut self, i: usize) -> Result<Up, CouplerError> {
        self.wait_within(i, self.timeout)
    }

    fn wait_within(&mut self, i: usize, timeout: Duration) -> Result<Up, CouplerError> {
        match self.poll_reply(i, timeout)? {
            Some(up) => Ok(up),
            None => {
                let what = format!("did not answer within {:.1} s", timeout.as_secs_f64());
                Err(self.peer_error(i, what))
            }
        }
    }

    /// The next reply of participant `i` within `timeout` (None on timeout), watching every
    /// participant and the stop signal meanwhile.
    fn poll_reply(&mut self, i: usize, timeout: Duration) -> Result<Option<Up>, CouplerError> {
        let t0 = Instant::now();
        let slice = Duration::from_millis(20).min(timeout);
        loop {
            let got = self.peers[i]
                .ep
                .recv(slice)
                .map_err(|source| CouplerError::Transport {
                    participant: self.peers[i].name.clone(),
                    source,
                })?;
            if let Some(bytes) = got {
                self.summary.coupler.waiting += t0.elapsed().as_secs_f64();
                let up: Up = message::decode(&bytes).map_err(|e| CouplerError::Protocol {
                    participant: self.peers[i].name.clone(),
                    detail: e.to_string(),
                })?;
                match up {
                    Up::Error { stage, message } => {
                        return Err(CouplerError::Reported {
                            participant: self.peers[i].name.clone(),
                            stage,
                            message,
                        });
                    }
                    // Answers to repeated handshakes.
                    Up::Hello { .. } if self.peers[i].summary.pid.is_some() => continue,
                    up => return Ok(Some(up)),
                }
            }
            self.watch()?;
            if t0.elapsed() >= timeout {
                return Ok(None);
            }
        }
    }

    fn unexpected(&self, i: usize, got: &Up, expected: &str) -> CouplerError {
        CouplerError::Protocol {
            participant: self.peers[i].name.clone(),
            detail: format!("expected {expected}, got {}", cut(&format!("{got:?}"))),
        }
    }

    fn alpha(&self) -> GenAlpha {
        GenAlpha::from_rho_inf(self.case.time.rho_inf)
    }

    /// Handshake, configuration, field channels, initial outputs.
    fn setup(&mut self, run_id: &str, startup: Duration) -> Result<(), CouplerError> {
        let case = self.case;
        for i in 0..self.peers.len() {
            let t0 = Instant::now();
            self.peers[i].stage = "start-up (connecting)".into();
            while !self.peers[i].ep.connected() {
                self.watch()?;
                if t0.elapsed() > startup {
                    let what = format!("did not connect within {:.1} s", startup.as_secs_f64());
                    return Err(self.peer_error(i, what));
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        }
        // Handshake, repeated until answered: a message sent in the instant a subscriber
        // connects can be lost, and the first one is the only one at risk.
        for i in 0..self.peers.len() {
            let t0 = Instant::now();
            let name = self.peers[i].name.clone();
            let hello = loop {
                let msg = Down::Handshake {
                    version: PROTOCOL_VERSION,
                    run_id: run_id.into(),
                    participant: name.clone(),
                };
                self.send(i, &msg, "handshake".into())?;
                if let Some(up) = self.poll_reply(i, Duration::from_millis(200))? {
                    break up;
                }
                if t0.elapsed() > startup {
                    let what = format!(
                        "did not answer the handshake within {:.1} s",
                        startup.as_secs_f64()
                    );
                    return Err(self.peer_error(i, what));
                }
            };
            match hello {
                Up::Hello {
                    version,
                    run_id: rid,
                    participant,
                    pid,
                } => {
                    if version != PROTOCOL_VERSION {
                        return Err(CouplerError::Handshake {
                            participant: self.peers[i].name.clone(),
                            detail: format!(
                                "speaks protocol version {version}, the coupler {PROTOCOL_VERSION}"
                            ),
                        });
                    }
                    if rid != run_id || participant != self.peers[i].name {
                        return Err(CouplerError::Handshake {
                            participant: self.peers[i].name.clone(),
                            detail: format!("answered as run `{rid}` participant `{participant}`"),
                        });
                    }
                    self.peers[i].summary.pid = Some(pid);
                }
                u => return Err(self.unexpected(i, &u, "Hello")),
            }
        }
        // Configuration.
        let alpha = self.alpha();
        let steps = case.time.n_steps();
        for i in 0..self.peers.len() {
            let cfg = configure(case, i, &self.out_dir, alpha, steps);
            self.send(i, &Down::Configure(cfg), "configure".into())?;
        }
        let mut declared: Vec<BTreeMap<String, Option<usize>>> = Vec::new();
        for i in 0..self.peers.len() {
            match self.wait(i)? {
                Up::Configured { fields } => {
                    declared.push(fields.into_iter().map(|f| (f.name, f.len)).collect())
                }
                u => return Err(self.unexpected(i, &u, "Configured")),
            }
        }
        // Field lengths: the producer decides; consumers that care must agree.
        for f in 0..self.fields.len() {
            let name = self.fields[f].name.clone();
            let len = match self.fields[f].producer {
                Producer::Participant(p) => {
                    declared[p].get(&name).copied().flatten().ok_or_else(|| {
                        CouplerError::Interface(format!(
                            "`{}` declared no length for its output `{name}`",
                            self.peers[p].name
                        ))
                    })?
                }
                Producer::Coupler => {
                    let m = case.multiplier.as_ref().expect("multiplier field");
                    let uf = self
                        .fields
                        .iter()
                        .position(|x| x.name == m.fluid_velocity)
                        .expect("validated");
                    let uf_p = match self.fields[uf].producer {
                        Producer::Participant(p) => p,
                        Producer::Coupler => unreachable!(),
                    };
                    let l = declared[uf_p]
                        .get(&m.fluid_velocity)
                        .copied()
                        .flatten()
                        .unwrap_or(0);
                    if l % m.dim != 0 {
                        return Err(CouplerError::Interface(format!(
                            "`{}` has {l} values, not a multiple of dim = {}",
                            m.fluid_velocity, m.dim
                        )));
                    }
                    l / m.dim
                }
            };
            for &c in &self.fields[f].consumers {
                if let Some(Some(l)) = declared[c].get(&name)
                    && *l != len
                {
                    return Err(CouplerError::Interface(format!(
                        "field `{name}`: its producer writes {len} values, `{}` reads {l}",
                        self.peers[c].name
                    )));
                }
            }
            self.fields[f].len = len;
            self.fields[f].value = vec![0.0; len];
            self.fields[f].raw = vec![0.0; len];
            self.fields[f].prev_raw = vec![0.0; len];
            self.fields[f].consumed = vec![0.0; len];
        }
        if let Some(m) = &case.multiplier {
            let lf = self
                .field_index(&m.fluid_velocity)
                .map(|f| self.fields[f].len);
            for other in [Some(&m.structure_velocity), m.normal.as_ref()]
                .into_iter()
                .flatten()
            {
                let l = self.field_index(other).map(|f| self.fields[f].len);
                if l != lf {
                    return Err(CouplerError::Interface(format!(
                        "multiplier: `{other}` has {l:?} values, `{}` {lf:?}",
                        m.fluid_velocity
                    )));
                }
            }
        }
        // Field channels.
        for i in 0..self.peers.len() {
            let spec = |f: &usize| FieldSpec {
                id: *f as FieldId,
                name: self.fields[*f].name.clone(),
                len: self.fields[*f].len,
            };
            let publish: Vec<FieldSpec> = self.peers[i].outputs.iter().map(spec).collect();
            let subscribe: Vec<FieldSpec> = self.peers[i].inputs.iter().map(spec).collect();
            let name = self.peers[i].name.clone();
            self.peers[i]
                .ep
                .open_fields(&subscribe, &publish)
                .map_err(|source| CouplerError::Transport {
                    participant: name,
                    source,
                })?;
            self.send(
                i,
                &Down::OpenFields { publish, subscribe },
                "open fields".into(),
            )?;
        }
        for i in 0..self.peers.len() {
            match self.wait(i)? {
                Up::FieldsOpen => {}
                u => return Err(self.unexpected(i, &u, "FieldsOpen")),
            }
            let t0 = Instant::now();
            while !self.peers[i].ep.connected() {
                self.watch()?;
                if t0.elapsed() > startup {
                    return Err(self.peer_error(i, "never subscribed to its inputs".into()));
                }
                std::thread::sleep(Duration::from_micros(100));
            }
            for &f in &self.peers[i].outputs.clone() {
                self.read_output(i, f)?;
                let fl = &mut self.fields[f];
                fl.value.copy_from_slice(&fl.raw);
                fl.prev_raw.copy_from_slice(&fl.raw);
                fl.version = 1;
            }
        }
        if let Some(m) = self.multiplier {
            self.fields[m].version = 1;
        }
        Ok(())
    }

    fn field_index(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|f| f.name == name)
    }

    fn read_output(&mut self, i: usize, f: usize) -> Result<(), CouplerError> {
        let t0 = Instant::now();
        let name = self.peers[i].name.clone();
        let raw = &mut self.fields[f].raw;
        self.peers[i]
            .ep
            .read_field(f as FieldId, &mut |_, x| raw.copy_from_slice(x))
            .map_err(|source| CouplerError::Transport {
                participant: name,
                source,
            })?;
        self.summary.coupler.exchange += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// Writes the inputs of participant `i` that changed and sends `Iterate`.
    fn start_iteration(&mut self, i: usize, info: &StepInfo, k: u32) -> Result<(), CouplerError> {
        let t0 = Instant::now();
        let mut fresh = Vec::new();
        for f in self.peers[i].inputs.clone() {
            let fl = &self.fields[f];
            if self.sent[i][f] == fl.version {
                continue;
            }
            let header = FieldHeader::new(
                f as FieldId,
                info.step,
                k,
                TimeLevel::AlphaF,
                info.t_alpha_f(),
            );
            let value = &fl.value;
            self.peers[i]
                .ep
                .write_field(f as FieldId, header, &mut |out| out.copy_from_slice(value))
                .map_err(|source| CouplerError::Transport {
                    participant: self.peers[i].name.clone(),
                    source,
                })?;
            self.sent[i][f] = fl.version;
            fresh.push(f as FieldId);
        }
        self.summary.coupler.exchange += t0.elapsed().as_secs_f64();
        self.send(
            i,
            &Down::Iterate {
                step: info.step,
                iteration: k,
                fresh,
            },
            format!("step {}, coupling iteration {k} (solve)", info.step),
        )
    }

    fn finish_iteration(&mut self, i: usize, info: &StepInfo, k: u32) -> Result<(), CouplerError> {
        match self.wait(i)? {
            Up::Iterated { step, iteration } if step == info.step && iteration == k => {}
            u => return Err(self.unexpected(i, &u, "Iterated")),
        }
        for f in self.peers[i].outputs.clone() {
            self.read_output(i, f)?;
            if let Some(j) = self.fields[f].raw.iter().position(|x| !x.is_finite()) {
                return Err(CouplerError::Diverged {
                    step: info.step,
                    iteration: k,
                    detail: format!(
                        "`{}` wrote {} at index {j} of field `{}`",
                        self.peers[i].name, self.fields[f].raw[j], self.fields[f].name
                    ),
                });
            }
            let fl = &mut self.fields[f];
            if fl.group.is_none() {
                fl.value.copy_from_slice(&fl.raw);
                fl.version += 1;
            }
        }
        Ok(())
    }

    fn broadcast(&mut self, msg: &Down, stage: &str) -> Result<(), CouplerError> {
        for i in 0..self.peers.len() {
            self.send(i, msg, stage.into())?;
        }
        Ok(())
    }

    /// One step: returns (iterations, converged, residuals).
    fn step(&mut self, info: &StepInfo) -> Result<StepRecord, CouplerError> {
        let c = &self.case.coupling;
        self.broadcast(
            &Down::BeginStep(*info),
            &format!("step {} (predict)", info.step),
        )?;
        for i in 0..self.peers.len() {
            match self.wait(i)? {
                Up::Predicted => {}
                u => return Err(self.unexpected(i, &u, "Predicted")),
            }
        }
        let order = self.case.order();
        let mut rec = StepRecord {
            step: info.step,
            time: info.t_end(),
            ..Default::default()
        };
        for k in 1..=c.max_iterations {
            match c.scheme {
                Scheme::Serial => {
                    for &i in &order {
                        self.start_iteration(i, info, k)?;
                        self.finish_iteration(i, info, k)?;
                    }
                }
                Scheme::Parallel => {
                    for i in 0..self.peers.len() {
                        self.start_iteration(i, info, k)?;
                    }
                    for i in 0..self.peers.len() {
                        self.finish_iteration(i, info, k)?;
                    }
                }
            }
            let t0 = Instant::now();
            // Convergence: ‖x̃ − x‖ against the value sent (accelerated) or the last output.
            let mut all = true;
            rec.residuals.clear();
            for cv in &c.convergence {
                let f = self.field_index(&cv.field).expect("validated");
                let fl = &self.fields[f];
                let reference = if fl.group.is_some() || fl.producer == Producer::Coupler {
                    &fl.value
                } else {
                    &fl.prev_raw
                };
                let diff = fl
                    .raw
                    .iter()
                    .zip(reference)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let norm = fl.raw.iter().map(|a| a * a).sum::<f64>().sqrt();
                let ratio = if norm > 0.0 { diff / norm } else { diff };
                rec.residuals.insert(cv.field.clone(), ratio);
                // A NaN residual does not converge.
                if diff.is_nan() || diff > cv.relative * norm + cv.absolute {
                    all = false;
                }
                if !ratio.is_finite() || ratio > c.divergence_limit {
                    return Err(CouplerError::Diverged {
                        step: info.step,
                        iteration: k,
                        detail: format!("relative residual of `{}` is {ratio:.3e}", cv.field),
                    });
                }
            }
            for fl in &mut self.fields {
                if fl.producer != Producer::Coupler {
                    fl.prev_raw.copy_from_slice(&fl.raw);
                }
            }
            rec.iterations = k;
            if trace() {
                eprintln!(
                    "trace: step {} iteration {k}: {:?}",
                    info.step, rec.residuals
                );
            }
            let done = (all && k >= c.min_iterations) || k == c.max_iterations;
            for g in 0..self.groups.len() {
                let Group { fields, x, xt, .. } = &mut self.groups[g];
                let mut off = 0;
                for &f in fields.iter() {
                    let fl = &self.fields[f];
                    x[off..off + fl.len].copy_from_slice(&fl.value);
                    xt[off..off + fl.len].copy_from_slice(&fl.raw);
                    off += fl.len;
                }
                let grp = &mut self.groups[g];
                if done {
                    let mut off = 0;
                    for &f in &grp.fields {
                        let len = self.fields[f].len;
                        self.fields[f]
                            .consumed
                            .copy_from_slice(&grp.x[off..off + len]);
                        off += len;
                    }
                    grp.acc.converged(&grp.x, &grp.xt);
                    grp.x.copy_from_slice(&grp.xt);
                } else {
                    grp.acc.update(&mut grp.x, &grp.xt, k == 1);
                }
                let mut off = 0;
                for &f in &self.groups[g].fields {
                    let len = self.fields[f].len;
                    self.fields[f]
                        .value
                        .copy_from_slice(&self.groups[g].x[off..off + len]);
                    self.fields[f].version += 1;
                    off += len;
                }
            }
            self.summary.coupler.compute += t0.elapsed().as_secs_f64();
            if done {
                for fl in &mut self.fields {
                    if fl.group.is_none() {
                        fl.consumed.copy_from_slice(&fl.value);
                    }
                }
                rec.converged = all;
                break;
            }
        }
        if !rec.converged {
            self.summary.unconverged_steps += 1;
            if c.on_max_iterations == OnMax::Fail {
                return Err(CouplerError::NotConverged {
                    step: info.step,
                    max: c.max_iterations,
                    detail: format!("{:?}", rec.residuals),
                });
            }
        }
        self.update_multiplier(info);
        self.broadcast(
            &Down::AcceptStep { step: info.step },
            &format!("step {} (accept)", info.step),
        )?;
        for i in 0..self.peers.len() {
            match self.wait(i)? {
                Up::Accepted {
                    step,
                    quantities,
                    timings,
                } if step == info.step => {
                    let name = self.peers[i].name.clone();
                    let s = &mut self.peers[i].summary;
                    s.timings = timings;
                    for q in quantities {
                        self.summary
                            .series
                            .entry(format!("{name}.{}", q.name))
                            .or_default()
                            .push(q.value);
                        s.quantities.insert(q.name, q.value);
                    }
                }
                u => return Err(self.unexpected(i, &u, "Accepted")),
            }
        }
        Ok(rec)
    }

    /// λⁿ⁺¹ = (λⁿ + β (u_f − u_s)·n)/(1 + r), and the monitors of the constraint.
    fn update_multiplier(&mut self, info: &StepInfo) {
        let (Some(mf), Some(m)) = (self.multiplier, self.case.multiplier.as_ref()) else {
            return;
        };
        let t0 = Instant::now();
        let uf = self.field_index(&m.fluid_velocity).expect("validated");
        let us = self.field_index(&m.structure_velocity).expect("validated");
        let nf = m.normal.as_ref().and_then(|n| self.field_index(n));
        let mismatch = timeint::multiplier::normal_mismatch(
            &self.fields[uf].value,
            &self.fields[us].value,
            nf.map(|nf| self.fields[nf].value.as_slice()),
            m.dim,
        );
        let mut lambda = std::mem::take(&mut self.fields[mf].value);
        let upd = timeint::multiplier::Multiplier {
            beta: m.beta,
            r: m.r,
        }
        .update(&mut lambda, &mismatch, info.dt);
        let (worst, diss) = (upd.max_mismatch, upd.dissipation);
        self.dissipation += diss;
        let mean = if lambda.is_empty() {
            0.0
        } else {
            lambda.iter().sum::<f64>() / lambda.len() as f64
        };
        self.fields[mf].value = lambda;
        let Field { raw, value, .. } = &mut self.fields[mf];
        raw.copy_from_slice(value);
        self.fields[mf].version += 1;
        let s = &mut self.summary.series;
        s.entry("coupler.lambda_mean".into())
            .or_default()
            .push(mean);
        s.entry("coupler.normal_mismatch_max".into())
            .or_default()
            .push(worst);
        s.entry("coupler.penalty_dissipation".into())
            .or_default()
            .push(self.dissipation);
        self.summary.coupler.compute += t0.elapsed().as_secs_f64();
    }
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
    if let Err(e) = std::fs::create_dir_all(&opts.out_dir) {
        let err = CouplerError::Output {
            path: opts.out_dir.display().to_string(),
            detail: e.to_string(),
        };
        summary.status = err.to_string();
        return Err((err, summary));
    }
    // Fields and their consumers.
    let producers = case.fields();
    let mut fields: Vec<Field> = producers
        .iter()
        .map(|(name, p)| Field {
            name: name.clone(),
            producer: *p,
            consumers: case
                .participant
                .iter()
                .enumerate()
                .filter(|(_, q)| q.reads.contains(name))
                .map(|(i, _)| i)
                .collect(),
            len: 0,
            value: Vec::new(),
            raw: Vec::new(),
            prev_raw: Vec::new(),
            consumed: Vec::new(),
            version: 0,
            group: None,
        })
        .collect();
    for (g, a) in case.coupling.acceleration.iter().enumerate() {
        for f in &a.fields {
            if let Some(fl) = fields.iter_mut().find(|x| &x.name == f) {
                fl.group = Some(g);
            }
        }
    }
    let multiplier = case
        .multiplier
        .as_ref()
        .and_then(|m| fields.iter().position(|f| f.name == m.field));
    let n_fields = fields.len();
    let mut engine = Engine {
        case,
        peers: Vec::new(),
        fields,
        groups: Vec::new(),
        sent: vec![vec![0; n_fields]; case.participant.len()],
        timeout: Duration::from_secs_f64(opts.timeout.unwrap_or(case.run.timeout)),
        summary,
        history: None,
        multiplier,
        dissipation: 0.0,
        out_dir: opts.out_dir.clone(),
    };
    let result = drive(&mut engine, &run_id, opts, launcher, t_start);
    stop(&mut engine, result.is_ok());
    for p in &engine.peers {
        let mut s = p.summary.clone();
        s.program = p.handle.program();
        engine.summary.participants.insert(p.name.clone(), s);
    }
    // Every child is gone: drop our ends of the links, then remove what the run left.
    engine.peers.clear();
    launcher.teardown(&run_id);
    engine.summary.wall_time = t_start.elapsed().as_secs_f64();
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
        e.peers.push(Peer {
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
    for a in case.coupling.acceleration.iter() {
        let mut segments = Vec::new();
        let mut off = 0;
        let mut members = Vec::new();
        for f in &a.fields {
            let i = e.field_index(f).expect("validated");
            segments.push(off..off + e.fields[i].len);
            off += e.fields[i].len;
            members.push(i);
        }
        e.groups.push(Group {
            fields: members,
            acc: accel::build(a, segments),
            x: vec![0.0; off],
            xt: vec![0.0; off],
        });
    }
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
        e.history = Some(History::create(
            &opts.out_dir.join(message::history::FILE),
            &tracks,
        )?);
        e.summary.coupler.output += t0.elapsed().as_secs_f64();
    }
    let steps = case.time.n_steps();
    let mut progress = Progress::new(steps, opts.progress);
    let mut last_summary = Instant::now();
    let alpha = e.alpha();
    let mut summary_every = Duration::from_secs(2);
    for n in 0..steps {
        e.watch_signal()?;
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
        if last_summary.elapsed() > summary_every {
            let t1 = Instant::now();
            e.summary.wall_time = t_start.elapsed().as_secs_f64();
            e.summary.write(&opts.out_dir)?;
            // Keep the rewrites of a growing summary under ~5 % of the run.
            summary_every = summary_every.max(t1.elapsed() * 20);
            last_summary = Instant::now();
        }
        e.summary.coupler.output += t0.elapsed().as_secs_f64();
    }
    progress.finish();
    // Orderly end: every participant finalizes and says goodbye.
    e.broadcast(&Down::Shutdown, "shutdown (finalize)")?;
    for i in 0..e.peers.len() {
        match e.wait(i)? {
            Up::Bye {
                timings,
                quantities,
            } => {
                let s = &mut e.peers[i].summary;
                s.timings = timings;
                for q in quantities {
                    s.quantities.insert(q.name, q.value);
                }
                e.peers[i].done = true;
            }
            u => return Err(e.unexpected(i, &u, "Bye")),
        }
    }
    Ok(())
}

/// Stops every participant: after a clean end they exit by themselves; otherwise those still
/// alive are told to shut down, given a moment, then killed. Every child is reaped.
fn stop(e: &mut Engine<'_>, clean: bool) {
    e.history = None; // closes interface.h5
    if !clean {
        for p in &mut e.peers {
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
    for p in &mut e.peers {
        let left = grace.saturating_sub(t0.elapsed());
        if !p.handle.wait_for_exit(left) {
            p.handle.kill();
        }
    }
}

struct Progress {
    steps: u64,
    bar: Option<indicatif::ProgressBar>,
    last: Instant,
    enabled: bool,
}

impl Progress {
    fn new(steps: u64, enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(steps);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] step {pos}/{len} ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Self {
            steps,
            bar,
            last: Instant::now(),
            enabled,
        }
    }

    fn step(&mut self, rec: &StepRecord, t_start: Instant) {
        let res: Vec<String> = rec
            .residuals
            .iter()
            .map(|(k, v)| format!("{k} {v:.1e}"))
            .collect();
        let msg = format!(
            "t = {:.4e} s, {} it, {}",
            rec.time,
            rec.iterations,
            res.join(", ")
        );
        if let Some(b) = &self.bar {
            b.set_position(rec.step + 1);
            b.set_message(msg);
        } else if self.enabled
            && (self.last.elapsed() > Duration::from_secs(5)
                || rec.step + 1 == self.steps
                || rec.step == 0)
        {
            let done = rec.step + 1;
            let el = t_start.elapsed().as_secs_f64();
            let eta = el / done as f64 * (self.steps - done) as f64;
            eprintln!("step {done}/{} {msg}, ETA {eta:.0} s", self.steps);
            self.last = Instant::now();
        }
    }

    fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.finish();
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
    // The design, once, before any process starts; the participants read its files.
    case.build_design(&opts.out_dir.join("design"))
        .map_err(|e| (e.into(), None))?;
    // Remains of runs whose coupler was killed outright (nobody left to clean up after them).
    protocol::ipc::purge_stale_runs(&protocol::ipc::default_root());
    let mut launcher =
        crate::supervisor::ProcessLauncher::new(bin_dir, protocol::ipc::default_root());
    launcher.participant_timeout = opts.timeout.unwrap_or(case.run.timeout).max(60.0) * 2.0;
    run_case(&case, opts, &mut launcher).map_err(|(e, s)| (e, Some(s)))
}

/// The [`Configure`] message of participant `i` of `case`.
pub fn configure(case: &Case, i: usize, out_dir: &Path, alpha: GenAlpha, steps: u64) -> Configure {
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
    }
}
