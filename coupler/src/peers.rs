//! The participants as the coupler sees them (preCICE's "m2n" side of a coupler): one link
//! each, its supervisor handle and last stage, control messages with timeouts, and liveness
//! and stop-signal watching while waiting.

use std::time::{Duration, Instant};

use protocol::Endpoint;
use protocol::message::{self, Down, Up};

use crate::CouplerError;
use crate::output::ParticipantSummary;
use crate::supervisor::{Handle, Status};

/// One participant of the run.
pub(crate) struct Peer {
    /// Its name in the case.
    pub name: String,
    /// The coupler's end of its link.
    pub ep: Box<dyn Endpoint>,
    /// Its process (or thread).
    pub handle: Handle,
    /// What it was last asked to do (for error messages).
    pub stage: String,
    /// Indices of the fields it reads.
    pub inputs: Vec<usize>,
    /// Indices of the fields it writes.
    pub outputs: Vec<usize>,
    /// What the summary says of it.
    pub summary: ParticipantSummary,
    /// It said goodbye.
    pub done: bool,
}

/// Every participant, with the time the coupler spent talking to them and waiting.
pub(crate) struct Peers {
    /// In the case's order.
    pub list: Vec<Peer>,
    /// Longest silence accepted of a participant.
    pub timeout: Duration,
    /// Seconds writing and reading fields and sending messages.
    pub exchange: f64,
    /// Seconds waiting for replies.
    pub waiting: f64,
}

fn cut(s: &str) -> String {
    s.chars().take(120).collect()
}

impl Peers {
    /// No participants yet.
    pub fn new(timeout: Duration) -> Self {
        Self {
            list: Vec::new(),
            timeout,
            exchange: 0.0,
            waiting: 0.0,
        }
    }

    /// Number of participants.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// An error about participant `i`: its program, pid, stage and the end of its log.
    pub fn error(&self, i: usize, what: String) -> CouplerError {
        let p = &self.list[i];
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

    /// Checks every participant's liveness and the stop signal.
    ///
    /// # Errors
    /// A participant gone (with its last word if it left one), or a stop signal.
    pub fn watch(&mut self) -> Result<(), CouplerError> {
        crate::signals::check()?;
        for i in 0..self.list.len() {
            if self.list[i].done {
                continue;
            }
            if let Status::Gone(how) = self.list[i].handle.status() {
                // Its last word may be waiting in the queue.
                if let Ok(Some(bytes)) = self.list[i].ep.recv(Duration::ZERO)
                    && let Ok(Up::Error { stage, message }) = message::decode::<Up>(&bytes)
                {
                    return Err(CouplerError::Reported {
                        participant: self.list[i].name.clone(),
                        stage,
                        message,
                    });
                }
                return Err(self.error(i, how));
            }
        }
        Ok(())
    }

    /// Sends `msg` to participant `i`, which is then at `stage`.
    ///
    /// # Errors
    /// [`CouplerError::Transport`].
    pub fn send(&mut self, i: usize, msg: &Down, stage: String) -> Result<(), CouplerError> {
        let t0 = Instant::now();
        self.list[i].stage = stage;
        let r = self.list[i].ep.send(&message::encode(msg));
        self.exchange += t0.elapsed().as_secs_f64();
        r.map_err(|source| CouplerError::Transport {
            participant: self.list[i].name.clone(),
            source,
        })
    }

    /// Sends `msg` to every participant.
    ///
    /// # Errors
    /// As [`send`](Self::send).
    pub fn broadcast(&mut self, msg: &Down, stage: &str) -> Result<(), CouplerError> {
        for i in 0..self.list.len() {
            self.send(i, msg, stage.into())?;
        }
        Ok(())
    }

    /// The next reply of participant `i` within the run's timeout.
    ///
    /// # Errors
    /// Silence past the timeout, a reported error, a participant gone, a stop signal.
    pub fn wait(&mut self, i: usize) -> Result<Up, CouplerError> {
        self.wait_within(i, self.timeout)
    }

    /// The next reply of participant `i` within `timeout`.
    ///
    /// # Errors
    /// As [`wait`](Self::wait).
    pub fn wait_within(&mut self, i: usize, timeout: Duration) -> Result<Up, CouplerError> {
        match self.poll_reply(i, timeout)? {
            Some(up) => Ok(up),
            None => {
                let what = format!("did not answer within {:.1} s", timeout.as_secs_f64());
                Err(self.error(i, what))
            }
        }
    }

    /// The next reply of participant `i` within `timeout` (None on timeout), watching every
    /// participant and the stop signal meanwhile.
    ///
    /// # Errors
    /// A reported error, a participant gone, a stop signal, an undecodable message.
    pub fn poll_reply(&mut self, i: usize, timeout: Duration) -> Result<Option<Up>, CouplerError> {
        let t0 = Instant::now();
        let slice = Duration::from_millis(20).min(timeout);
        loop {
            let got = self.list[i]
                .ep
                .recv(slice)
                .map_err(|source| CouplerError::Transport {
                    participant: self.list[i].name.clone(),
                    source,
                })?;
            if let Some(bytes) = got {
                self.waiting += t0.elapsed().as_secs_f64();
                let up: Up = message::decode(&bytes).map_err(|e| CouplerError::Protocol {
                    participant: self.list[i].name.clone(),
                    detail: e.to_string(),
                })?;
                match up {
                    Up::Error { stage, message } => {
                        return Err(CouplerError::Reported {
                            participant: self.list[i].name.clone(),
                            stage,
                            message,
                        });
                    }
                    // Answers to repeated handshakes.
                    Up::Hello { .. } if self.list[i].summary.pid.is_some() => continue,
                    up => return Ok(Some(up)),
                }
            }
            self.watch()?;
            if t0.elapsed() >= timeout {
                return Ok(None);
            }
        }
    }

    /// The error for an answer of participant `i` that is not the `expected` one.
    pub fn unexpected(&self, i: usize, got: &Up, expected: &str) -> CouplerError {
        CouplerError::Protocol {
            participant: self.list[i].name.clone(),
            detail: format!("expected {expected}, got {}", cut(&format!("{got:?}"))),
        }
    }
}
