//! The participant-side loop: drives a [`Subsolver`] from the coupler's messages.
//!
//! Every `*-proc` binary is this loop over an iceoryx2 endpoint; tests run the same loop in a
//! thread over the in-memory endpoint. A failure of the subsolver is reported to the coupler as
//! [`Up::Error`] naming the stage, and returned.

use std::time::{Duration, Instant};

use crate::message::{
    self, Configure, Down, FieldDecl, FieldId, FieldSpec, PROTOCOL_VERSION, StepInfo, TimeLevel,
    Timings, Up,
};
use crate::subsolver::{Inputs, Outputs, SolverError, Subsolver};
use crate::transport::{Endpoint, FieldHeader, TransportError};

/// Errors of the participant loop.
#[derive(Debug, thiserror::Error)]
pub enum ParticipantError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The coupler sent nothing within the timeout, or is gone.
    #[error("no message from the coupler for {0:?} while waiting for {1}")]
    CouplerSilent(Duration, String),
    /// The coupler vanished (its process is gone).
    #[error("the coupler process is gone (while waiting for {0})")]
    CouplerGone(String),
    /// The coupler speaks another protocol version or run id.
    #[error("handshake refused: {0}")]
    Handshake(String),
    /// A message out of order.
    #[error("unexpected message {got} while waiting for {expected}")]
    Unexpected {
        /// What came.
        got: String,
        /// What the protocol expected.
        expected: String,
    },
    /// The subsolver failed.
    #[error("{stage}: {source}")]
    Solver {
        /// What it was doing.
        stage: String,
        /// The error.
        source: SolverError,
    },
}

/// Options of the participant loop.
#[derive(Clone, Debug)]
pub struct LoopOptions {
    /// The run id the process was started with; the handshake must carry the same.
    pub run_id: String,
    /// The participant's name in the case.
    pub participant: String,
    /// Longest silence of the coupler accepted (the coupler may be waiting for slow peers).
    pub timeout: Duration,
    /// Called about once a second while waiting: false means the coupler is gone.
    pub coupler_alive: fn() -> bool,
}

/// A builder of subsolvers from the `kind` and parameters that [`Down::Configure`] names.
pub type Factory<'a> = dyn FnMut(&Configure) -> Result<Box<dyn Subsolver>, SolverError> + 'a;

struct Driver<'e, E: Endpoint> {
    ep: &'e mut E,
    opts: LoopOptions,
    timings: Timings,
}

impl<E: Endpoint> Driver<'_, E> {
    fn send(&mut self, m: &Up) -> Result<(), ParticipantError> {
        let t0 = Instant::now();
        self.ep.send(&message::encode(m))?;
        self.timings.exchange += t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn recv(&mut self, expecting: &str) -> Result<Down, ParticipantError> {
        let t0 = Instant::now();
        let slice = Duration::from_millis(500).min(self.opts.timeout);
        loop {
            if let Some(bytes) = self.ep.recv(slice)? {
                self.timings.waiting += t0.elapsed().as_secs_f64();
                return Ok(message::decode(&bytes)?);
            }
            if !(self.opts.coupler_alive)() {
                return Err(ParticipantError::CouplerGone(expecting.into()));
            }
            if t0.elapsed() >= self.opts.timeout {
                return Err(ParticipantError::CouplerSilent(
                    self.opts.timeout,
                    expecting.into(),
                ));
            }
        }
    }

    fn solved<T>(&mut self, stage: &str, r: Result<T, SolverError>) -> Result<T, ParticipantError> {
        r.map_err(|source| ParticipantError::Solver {
            stage: stage.into(),
            source,
        })
    }
}

fn unexpected(got: &Down, expected: &str) -> ParticipantError {
    let got = format!("{got:?}");
    ParticipantError::Unexpected {
        got: got.chars().take(80).collect(),
        expected: expected.into(),
    }
}

/// Runs a participant until the coupler says `Shutdown` (Ok) or something fails (Err, after
/// reporting [`Up::Error`] to the coupler when the link still works).
///
/// # Errors
/// [`ParticipantError`], naming the stage.
pub fn run<E: Endpoint>(
    ep: &mut E,
    opts: LoopOptions,
    factory: &mut Factory<'_>,
) -> Result<Timings, ParticipantError> {
    let mut d = Driver {
        ep,
        opts,
        timings: Timings::default(),
    };
    let mut stage = String::from("handshake");
    match drive(&mut d, factory, &mut stage) {
        Ok(()) => Ok(d.timings),
        Err(e) => {
            // Best effort: the coupler may already be gone.
            let _ = d.send(&Up::Error {
                stage: stage.clone(),
                message: e.to_string(),
            });
            Err(e)
        }
    }
}

fn drive<E: Endpoint>(
    d: &mut Driver<'_, E>,
    factory: &mut Factory<'_>,
    stage: &mut String,
) -> Result<(), ParticipantError> {
    // Handshake.
    match d.recv("the handshake")? {
        Down::Handshake {
            version,
            run_id,
            participant,
        } => {
            d.send(&Up::Hello {
                version: PROTOCOL_VERSION,
                run_id: d.opts.run_id.clone(),
                participant: d.opts.participant.clone(),
                pid: std::process::id(),
            })?;
            if version != PROTOCOL_VERSION {
                return Err(ParticipantError::Handshake(format!(
                    "coupler speaks protocol {version}, this participant {PROTOCOL_VERSION}"
                )));
            }
            if run_id != d.opts.run_id || participant != d.opts.participant {
                return Err(ParticipantError::Handshake(format!(
                    "coupler addressed run `{run_id}` participant `{participant}`, this is run `{}` participant `{}`",
                    d.opts.run_id, d.opts.participant
                )));
            }
        }
        m => return Err(unexpected(&m, "the handshake")),
    }

    // Configuration.
    *stage = "configure".into();
    let cfg = loop {
        match d.recv("the configuration")? {
            Down::Configure(c) => break *c,
            // The coupler repeats the handshake until it hears the answer.
            Down::Handshake { .. } => continue,
            m => return Err(unexpected(&m, "the configuration")),
        }
    };
    let t0 = Instant::now();
    let built = factory(&cfg);
    let mut solver = d.solved(&format!("configure (kind `{}`)", cfg.kind), built)?;
    let decls = solver.initialize(&cfg);
    let decls: Vec<FieldDecl> = d.solved("initialize", decls)?;
    d.timings.solve += t0.elapsed().as_secs_f64();
    d.send(&Up::Configured { fields: decls })?;

    // Field channels and initial outputs.
    *stage = "open fields".into();
    let (publish, subscribe) = match d.recv("the field channels")? {
        Down::OpenFields { publish, subscribe } => (publish, subscribe),
        m => return Err(unexpected(&m, "the field channels")),
    };
    d.ep.open_fields(&publish, &subscribe)?;
    let out_ids = ids_in_order(&cfg.outputs, &publish)?;
    let in_ids = ids_in_order(&cfg.inputs, &subscribe)?;
    let t0 = Instant::now();
    while !d.ep.connected() {
        if t0.elapsed() > Duration::from_secs(10) {
            return Err(TransportError::Setup {
                what: "field channels".into(),
                detail: "the coupler never subscribed".into(),
            }
            .into());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    *stage = "initial outputs".into();
    write_outputs(d, &cfg, &out_ids, None, &mut *solver, stage)?;
    d.send(&Up::FieldsOpen)?;

    let mut current: Option<StepInfo> = None;
    loop {
        let waiting_for = match &current {
            Some(s) => format!("step {} to go on", s.step),
            None => "the next step".into(),
        };
        let msg = d.recv(&waiting_for)?;
        match msg {
            Down::BeginStep(info) => {
                *stage = format!("step {} (predict)", info.step);
                let t0 = Instant::now();
                let r = solver.predict(&info);
                d.solved(stage, r)?;
                d.timings.solve += t0.elapsed().as_secs_f64();
                current = Some(info);
                d.send(&Up::Predicted)?;
            }
            Down::Iterate {
                step,
                iteration,
                fresh,
            } => {
                let info = current.ok_or_else(|| {
                    unexpected(
                        &Down::Iterate {
                            step,
                            iteration,
                            fresh: fresh.clone(),
                        },
                        "BeginStep",
                    )
                })?;
                *stage = format!("step {step} iteration {iteration} (solve)");
                let t0 = Instant::now();
                for id in &fresh {
                    d.ep.receive(*id)?.expect(*id, step, iteration)?;
                }
                d.timings.exchange += t0.elapsed().as_secs_f64();
                write_outputs(
                    d,
                    &cfg,
                    &out_ids,
                    Some((&info, iteration, &in_ids)),
                    &mut *solver,
                    stage,
                )?;
                d.send(&Up::Iterated { step, iteration })?;
            }
            Down::AcceptStep { step } => {
                *stage = format!("step {step} (accept)");
                let info = current
                    .take()
                    .ok_or_else(|| unexpected(&Down::AcceptStep { step }, "BeginStep"))?;
                let t0 = Instant::now();
                let r = solver.accept(&info);
                let quantities = d.solved(stage, r)?;
                d.timings.solve += t0.elapsed().as_secs_f64();
                let timings = d.timings;
                d.send(&Up::Accepted {
                    step,
                    quantities,
                    timings,
                })?;
            }
            Down::RejectStep { step } => {
                *stage = format!("step {step} (reject)");
                let info = current
                    .take()
                    .ok_or_else(|| unexpected(&Down::RejectStep { step }, "BeginStep"))?;
                let r = solver.reject(&info);
                d.solved(stage, r)?;
                d.send(&Up::Rejected)?;
            }
            Down::WriteCheckpoint { path } => {
                *stage = format!("write checkpoint {path}");
                let bytes = solver.write_checkpoint();
                let bytes = d.solved(stage, bytes)?;
                let r = write_atomically(&path, &bytes);
                d.solved(stage, r.map_err(Into::into))?;
                d.send(&Up::CheckpointDone)?;
            }
            Down::ReadCheckpoint { path } => {
                *stage = format!("read checkpoint {path}");
                let bytes = std::fs::read(&path).map_err(|e| format!("{path}: {e}").into());
                let bytes = d.solved(stage, bytes)?;
                let r = solver.read_checkpoint(&bytes);
                d.solved(stage, r)?;
                d.send(&Up::CheckpointDone)?;
            }
            Down::Shutdown => {
                *stage = "finalize".into();
                let r = solver.finalize();
                let mut quantities = d.solved(stage, r)?;
                quantities.push(crate::message::Quantity {
                    name: "peak_memory_mb".into(),
                    value: peak_memory_mb(),
                });
                let timings = d.timings;
                d.send(&Up::Bye {
                    timings,
                    quantities,
                })?;
                return Ok(());
            }
            m => return Err(unexpected(&m, "a step command")),
        }
    }
}

fn ids_in_order(names: &[String], specs: &[FieldSpec]) -> Result<Vec<FieldId>, ParticipantError> {
    names
        .iter()
        .map(|n| {
            specs
                .iter()
                .find(|s| &s.name == n)
                .map(|s| s.id)
                .ok_or_else(|| {
                    ParticipantError::Handshake(format!(
                        "the coupler opened no channel for field `{n}`"
                    ))
                })
        })
        .collect()
}

/// Loans every output, runs `initial_outputs` (no `iteration`) or `solve`, publishes.
fn write_outputs<E: Endpoint>(
    d: &mut Driver<'_, E>,
    cfg: &Configure,
    out_ids: &[FieldId],
    iteration: Option<(&StepInfo, u32, &[FieldId])>,
    solver: &mut dyn Subsolver,
    stage: &str,
) -> Result<(), ParticipantError> {
    let t0 = Instant::now();
    for id in out_ids {
        d.ep.loan(*id)?;
    }
    let t1 = Instant::now();
    let in_ids: &[FieldId] = iteration.map(|(_, _, ids)| ids).unwrap_or(&[]);
    let result = {
        let mut v = d.ep.views(in_ids, out_ids)?;
        let ins = Inputs::new(&cfg.inputs, &v.inputs);
        let mut outs = Outputs::new(&cfg.outputs, &mut v.outputs);
        match iteration {
            None => solver.initial_outputs(&mut outs),
            Some((info, k, _)) => solver.solve(info, k, &ins, &mut outs),
        }
    };
    let t2 = Instant::now();
    d.solved(stage, result)?;
    let (step, k, level, time) = match iteration {
        None => (0, 0, TimeLevel::Initial, 0.0),
        Some((info, k, _)) => (info.step, k, TimeLevel::AlphaF, info.t_alpha_f()),
    };
    for id in out_ids {
        d.ep.publish(*id, FieldHeader::new(*id, step, k, level, time))?;
    }
    d.timings.exchange += (t1 - t0).as_secs_f64() + t2.elapsed().as_secs_f64();
    d.timings.solve += (t2 - t1).as_secs_f64();
    Ok(())
}

fn write_atomically(path: &str, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = format!("{path}.tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// The process's peak resident memory so far (`getrusage`'s `ru_maxrss`), MB.
pub fn peak_memory_mb() -> f64 {
    // SAFETY: getrusage(2) fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: as above; RUSAGE_SELF is always valid.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } == 0 {
        u.ru_maxrss as f64 / 1024.0
    } else {
        f64::NAN
    }
}
