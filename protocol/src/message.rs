//! Versioned control messages between the coupler and a participant.
//!
//! Control messages are small and travel serialized with bincode (through `serde`); bulk
//! interface arrays never do: they travel as [`f64`] slices of their own field channels (see
//! [`crate::Endpoint::write_field`]) and the control message that follows only says that they
//! are there.
//!
//! The life of a participant, as the coupler sees it:
//! ```text
//! coupler → participant          participant → coupler
//! Handshake                      Hello            (versions and run ids compared)
//! Configure                      Configured       (the participant declares its fields)
//! OpenFields                     FieldsOpen       (initial outputs already written)
//! BeginStep                      Predicted
//! Iterate (inputs written)       Iterated         (outputs written)   × coupling iterations
//! AcceptStep | RejectStep        Accepted | Rejected
//! WriteCheckpoint | ReadCheckpoint   CheckpointDone
//! Shutdown                       Bye
//! any                            Error            (the participant's last word)
//! ```

use serde::{Deserialize, Serialize};

/// Version of this protocol. A participant built against another version is refused at the
/// handshake.
pub const PROTOCOL_VERSION: u32 = 1;

/// Index of a field channel on one link (coupler ↔ one participant), in the order of
/// [`Down::OpenFields`].
pub type FieldId = u32;

/// The generalized-α parameters every process of a run steps with: computed once by the
/// coupler (`timeint::GenAlpha::from_rho_inf`) and carried by [`Configure`] and [`StepInfo`].
/// The numerics live in `timeint`; this crate only carries the values.
pub use timeint::GenAlpha;

/// One time step (one coupling window) as every process sees it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Index of the step: it advances the state from t(n) to t(n+1) = t(n) + Δt. Starts at 0.
    pub step: u64,
    /// t(n), the time at the start of the step, in s.
    pub t: f64,
    /// Δt, in s.
    pub dt: f64,
    /// The generalized-α parameters.
    pub alpha: GenAlpha,
}

impl StepInfo {
    /// The time level n + αf at which interface data are exchanged.
    pub fn t_alpha_f(&self) -> f64 {
        self.t + self.alpha.alpha_f * self.dt
    }
    /// t(n+1).
    pub fn t_end(&self) -> f64 {
        self.t + self.dt
    }
}

/// The time level an interface array belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u32)]
pub enum TimeLevel {
    /// The initial state, t = 0.
    Initial = 0,
    /// The generalized-α intermediate level n + αf.
    AlphaF = 1,
    /// The end of the step, n + 1.
    End = 2,
}

/// How a participant declares one of its interface fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldDecl {
    /// Name of the field, as the case file names it.
    pub name: String,
    /// Number of f64 values; `None` for an input whose length the producer decides, or for an
    /// output whose length [`follows`](Self::follows) an input's.
    pub len: Option<usize>,
    /// An output whose length follows one of the same participant's inputs: `(input, k)`, k
    /// values per value of that input (the fluid's `qp_force`: 3 per value of `qp_weight`, so
    /// the shell's quadrature points decide it and no case counts them).
    pub follows: Option<(String, usize)>,
}

impl FieldDecl {
    /// A field of `len` values.
    pub fn fixed(name: impl Into<String>, len: usize) -> Self {
        Self {
            name: name.into(),
            len: Some(len),
            follows: None,
        }
    }

    /// An input of any length (its producer decides).
    pub fn any(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            len: None,
            follows: None,
        }
    }

    /// An output of `k` values per value of the participant's input `input`.
    pub fn follows(name: impl Into<String>, input: impl Into<String>, k: usize) -> Self {
        Self {
            name: name.into(),
            len: None,
            follows: Some((input.into(), k)),
        }
    }
}

/// A field channel as opened on a link.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FieldSpec {
    /// Channel index on the link.
    pub id: FieldId,
    /// Name of the field.
    pub name: String,
    /// Number of f64 values in each sample.
    pub len: usize,
}

/// The part of a case that one participant needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Configure {
    /// Name of the participant in the case.
    pub participant: String,
    /// What plays the role: `solver` (the real physics) or a stub or model kind.
    pub kind: String,
    /// The participant's parameter table from the case, as TOML text.
    pub params_toml: String,
    /// Directory of the case file, to resolve relative paths in the parameters.
    pub case_dir: String,
    /// Output directory of the run (each process writes its own files there).
    pub out_dir: String,
    /// Names of the fields this participant reads, in the case's order.
    pub inputs: Vec<String>,
    /// Names of the fields this participant writes, in the case's order.
    pub outputs: Vec<String>,
    /// Δt of the run, in s.
    pub dt: f64,
    /// Number of steps the run will take.
    pub steps: u64,
    /// The generalized-α parameters.
    pub alpha: GenAlpha,
    /// The dynamic augmented Lagrangian, when this participant reads the multiplier field.
    pub multiplier: Option<MultiplierInfo>,
    /// The run resumes from a checkpoint: write no initial results; `ReadCheckpoint`
    /// follows and puts the result files back to its step.
    #[serde(default)]
    pub resume: bool,
}

/// The dynamic augmented Lagrangian coupling (Kamensky et al. 2015) as a participant sees it.
///
/// The coupler holds the normal multiplier λ (a scalar per constraint point) and sends it as an
/// input field; each side adds the penalty β (u_f − u_s)·n n (and its tangential counterpart)
/// and λ n to its residual with opposite signs: +w_f·(β(u_f − u_s) + λn) on the fluid side,
/// −w_s·(β(u_f − u_s) + λn) on the structure side. After convergence the coupler updates
/// λⁿ⁺¹ = (λⁿ + β (u_f − u_s)ⁿ⁺ᵅᶠ·n)/(1 + r) (paper eq. 17–18).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MultiplierInfo {
    /// Name of the multiplier field.
    pub field: String,
    /// Normal penalty β, in g/(cm² s) for a surface (mass per time for a point constraint).
    pub beta: f64,
    /// Constraint perturbation r ≥ 0.
    pub r: f64,
}

/// Wall-clock time a participant spent, split by what it was doing, in s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// In the physics (predict, solve, accept).
    pub solve: f64,
    /// Moving data: writing and reading field channels and control messages.
    pub exchange: f64,
    /// Blocked waiting for the coupler.
    pub waiting: f64,
}

impl Timings {
    /// Sum of the three parts.
    pub fn total(&self) -> f64 {
        self.solve + self.exchange + self.waiting
    }
}

/// A named scalar that a participant reports (a quantity of interest, a monitor).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantity {
    /// Name, e.g. `coaptation_area`.
    pub name: String,
    /// Value in CGS units.
    pub value: f64,
}

/// Messages from the coupler to a participant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Down {
    /// First message: the coupler's protocol version and the run id.
    Handshake {
        /// The coupler's [`PROTOCOL_VERSION`].
        version: u32,
        /// Run id; every service name of the run carries it.
        run_id: String,
        /// The name the participant has in the case.
        participant: String,
    },
    /// The participant's part of the case.
    Configure(Box<Configure>),
    /// Open the field channels. `publish` are the participant's outputs, `subscribe` its inputs.
    OpenFields {
        /// Channels the participant writes.
        publish: Vec<FieldSpec>,
        /// Channels the participant reads.
        subscribe: Vec<FieldSpec>,
    },
    /// Start a step: predict the state at n+1.
    BeginStep(StepInfo),
    /// One coupling iteration: the inputs listed are written; solve and write every output.
    Iterate {
        /// The step.
        step: u64,
        /// Coupling iteration, from 1.
        iteration: u32,
        /// Channels that carry a new sample for this iteration.
        fresh: Vec<FieldId>,
    },
    /// The coupling converged: update the time-integration state to n+1.
    AcceptStep {
        /// The step.
        step: u64,
    },
    /// Discard the iterations of this step and go back to the state at n.
    RejectStep {
        /// The step.
        step: u64,
    },
    /// Write a checkpoint of the state at the end of the last accepted step to this path.
    WriteCheckpoint {
        /// File path.
        path: String,
    },
    /// Restore the state from a checkpoint written by `WriteCheckpoint`.
    ReadCheckpoint {
        /// File path.
        path: String,
    },
    /// Finish: flush outputs, report, and exit.
    Shutdown,
}

/// Messages from a participant to the coupler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Up {
    /// Answer to the handshake.
    Hello {
        /// The participant's [`PROTOCOL_VERSION`].
        version: u32,
        /// The run id the participant was started with.
        run_id: String,
        /// Name of the participant.
        participant: String,
        /// Its process id.
        pid: u32,
    },
    /// The participant's interface.
    Configured {
        /// Every input and output field, with its length where the participant decides it.
        fields: Vec<FieldDecl>,
    },
    /// Channels open; the initial outputs (t = 0) are written.
    FieldsOpen,
    /// Step started.
    Predicted,
    /// Iteration done; every output is written.
    Iterated {
        /// The step.
        step: u64,
        /// The coupling iteration.
        iteration: u32,
    },
    /// The step was accepted.
    Accepted {
        /// The step.
        step: u64,
        /// Quantities the physics report for this step.
        quantities: Vec<Quantity>,
        /// Cumulative timings so far.
        timings: Timings,
    },
    /// The step was rejected.
    Rejected,
    /// A checkpoint was written or read.
    CheckpointDone,
    /// Last message before exiting after `Shutdown`.
    Bye {
        /// Cumulative timings of the whole run.
        timings: Timings,
        /// Quantities the physics report at the end.
        quantities: Vec<Quantity>,
    },
    /// The participant failed; it exits after sending this.
    Error {
        /// What it was doing, e.g. `step 12 iteration 3 (solve)`.
        stage: String,
        /// The error, with its causes.
        message: String,
    },
}

/// Encodes a message for a control channel.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    bincode::serde::encode_to_vec(msg, bincode::config::standard())
        .expect("control messages always encode")
}

/// Decodes a control message.
///
/// # Errors
/// [`crate::TransportError::Decode`] if the bytes are not a message of this protocol version.
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, crate::TransportError> {
    bincode::serde::decode_from_slice(bytes, bincode::config::standard())
        .map(|(m, _)| m)
        .map_err(|e| crate::TransportError::Decode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip() {
        let m = Down::Iterate {
            step: 7,
            iteration: 3,
            fresh: vec![0, 2],
        };
        assert_eq!(decode::<Down>(&encode(&m)).unwrap(), m);
        let u = Up::Error {
            stage: "step 7".into(),
            message: "NaN".into(),
        };
        assert_eq!(decode::<Up>(&encode(&u)).unwrap(), u);
    }
}

/// Layout of the coupler's HDF5 interface history (`interface.h5`), which the replay stub reads.
pub mod history {
    /// File name in the output directory.
    pub const FILE: &str = "interface.h5";
    /// Group of a field's history: datasets `initial` (len), `values` (records × len).
    pub fn field_group(producer: &str, field: &str) -> String {
        format!("/fields/{producer}/{field}")
    }
    /// Dataset of the step index of each record.
    pub const STEPS: &str = "/steps/step";
    /// Dataset of the time t(n+1) of each record.
    pub const TIME: &str = "/steps/time";
    /// Dataset of the coupling iterations of each record.
    pub const ITERATIONS: &str = "/steps/iterations";
}
