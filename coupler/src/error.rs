//! The coupler's error type: every variant names what failed, where and when.

use protocol::TransportError;

use crate::case::CaseError;

/// Errors of a coupled run.
#[derive(Debug, thiserror::Error)]
pub enum CouplerError {
    /// The case is invalid.
    #[error(transparent)]
    Case(#[from] CaseError),
    /// A participant could not be started.
    #[error("cannot start participant `{participant}` ({program}): {detail}")]
    Spawn {
        /// Participant.
        participant: String,
        /// Program.
        program: String,
        /// Cause.
        detail: String,
    },
    /// A participant died or stopped answering.
    #[error("participant `{participant}` ({program}{pid}) {what} during {stage}{log}")]
    Peer {
        /// Participant.
        participant: String,
        /// Program.
        program: String,
        /// ", pid N" or empty.
        pid: String,
        /// What happened: "was killed by signal 9 (SIGKILL)", "did not answer within 5 s".
        what: String,
        /// Its last stage: "step 12, coupling iteration 3 (solve)".
        stage: String,
        /// The end of its log, if any.
        log: String,
    },
    /// A participant reported an error.
    #[error("participant `{participant}` failed during {stage}: {message}")]
    Reported {
        /// Participant.
        participant: String,
        /// Its stage.
        stage: String,
        /// Its message.
        message: String,
    },
    /// The handshake failed.
    #[error("participant `{participant}`: {detail}")]
    Handshake {
        /// Participant.
        participant: String,
        /// What did not match.
        detail: String,
    },
    /// A participant refused its configuration at `valsalva check`.
    #[error("participant `{participant}` ({program}) refused its parameters: {detail}")]
    Check {
        /// Participant.
        participant: String,
        /// Program.
        program: String,
        /// Its message (naming the parameter).
        detail: String,
    },
    /// The participants' interfaces do not fit together.
    #[error("interface: {0}")]
    Interface(String),
    /// The transport failed.
    #[error("transport to `{participant}`: {source}")]
    Transport {
        /// Participant.
        participant: String,
        /// Cause.
        source: TransportError,
    },
    /// A signal asked the run to stop.
    #[error("interrupted by {0}")]
    Interrupted(String),
    /// The coupling diverged.
    #[error("coupling diverged at step {step}, coupling iteration {iteration}: {detail}")]
    Diverged {
        /// Step.
        step: u64,
        /// Iteration.
        iteration: u32,
        /// Which field and how.
        detail: String,
    },
    /// The coupling did not converge and the case asked to fail.
    #[error("coupling did not converge in {max} iterations at step {step}: {detail}")]
    NotConverged {
        /// Step.
        step: u64,
        /// The limit.
        max: u32,
        /// Residuals.
        detail: String,
    },
    /// Writing results failed.
    #[error("output {path}: {detail}")]
    Output {
        /// File.
        path: String,
        /// Cause.
        detail: String,
    },
    /// A checkpoint that does not belong to this run (`--resume`).
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// A message out of order.
    #[error("protocol error with `{participant}`: {detail}")]
    Protocol {
        /// Participant.
        participant: String,
        /// What came.
        detail: String,
    },
}
