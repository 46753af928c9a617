//! # coupler: the `valsalva` command
//!
//! The coupler starts the participants a case names, supervises them, and drives the coupled
//! generalized-α time loop (DESIGN.md §3): coupling iterations on every interface with a
//! convergence test per field, acceleration per group of fields, the semi-implicit update of
//! the fluid–shell multiplier, and the results (`summary.json`, `interface.h5`).
//!
//! | module | concern |
//! |---|---|
//! | [`case`] | the case file: schema and up-front validation |
//! | [`check`] | `valsalva check`: each physics participant validates its parameters |
//! | [`supervisor`] | starting, watching and stopping participants |
//! | [`run`] | the time loop, coupling iterations, multiplier update |
//! | [`accel`] | constant relaxation, Aitken, IQN-ILS |
//! | [`output`] | `interface.h5` and `summary.json` |
//! | [`verify`] | the verification ladder (`valsalva verify`) |
//! | [`bench`] | transport benchmarks (`valsalva bench transport`) |
//!
//! The coupler depends on `protocol` (and on `stubs` only to validate stub parameters before
//! any process starts); it never links a physics solver.
//!
//! ## Example
//! ```no_run
//! use coupler::{case::Case, run::{run_case, RunOptions}, supervisor::ProcessLauncher};
//! let case = Case::load("cases/verify/elastic-tube-1d.toml".as_ref()).unwrap();
//! let opts = RunOptions { out_dir: "out".into(), run_id: None, progress: true, timeout: None };
//! let mut launcher = ProcessLauncher::new(None, protocol::ipc::default_root());
//! let summary = run_case(&case, &opts, &mut launcher).map_err(|(e, _)| e).unwrap();
//! println!("{} steps, {:.1} coupling iterations per step", summary.steps, summary.mean_iterations);
//! ```
#![deny(missing_docs)]
// Errors carry the participant, program, stage and log tail: large, and only on the error path.
#![allow(clippy::result_large_err)]

pub mod accel;
pub mod bench;
pub mod case;
pub mod check;
pub mod error;
pub mod output;
pub mod run;
pub mod supervisor;
pub mod verify;

pub use error::CouplerError;
