//! # protocol: how valsalva's processes talk
//!
//! valsalva runs each physics in its own process (`fluid-proc`, `artery-proc`, `shell-proc`)
//! under a coupler (`valsalva`). This crate is everything they share and nothing numerical:
//!
//! | module | what it holds |
//! |---|---|
//! | [`message`] | versioned control messages ([`Down`], [`Up`]); they carry the generalized-α parameters of `timeint` |
//! | [`transport`] | the [`Endpoint`] trait: control messages and in-place field channels |
//! | [`ipc`] | the iceoryx2 implementation: zero-copy shared memory, spin-then-block waiting |
//! | [`memory`] | the in-process implementation, for tests |
//! | [`conformance`] | the one test suite both implementations pass |
//! | [`subsolver`] | the [`Subsolver`] trait every physics and stub implements |
//! | [`participant`] | the loop that drives a [`Subsolver`] from the coupler's messages |
//!
//! Solver crates depend on this crate (and on the spline core), never on the coupler; the
//! coupler depends on this crate, never on a solver.
//!
//! ## Example: a participant and a coupler in one process
//! ```
//! use protocol::{memory, Endpoint, message::{self, Down}};
//! use std::time::Duration;
//! let (mut coupler, mut participant) = memory::pair();
//! coupler.send(&message::encode(&Down::Shutdown)).unwrap();
//! let bytes = participant.recv(Duration::from_secs(1)).unwrap().unwrap();
//! assert_eq!(message::decode::<Down>(&bytes).unwrap(), Down::Shutdown);
//! ```
#![deny(missing_docs)]

pub mod conformance;
pub mod ipc;
pub mod memory;
pub mod message;
pub mod participant;
pub mod process;
pub mod subsolver;
pub mod transport;
pub mod verify;

pub use message::{Down, GenAlpha, StepInfo, Up};
pub use subsolver::{Inputs, Outputs, SolverError, SolverResult, Subsolver};
pub use transport::{Endpoint, FieldHeader, TransportError};
