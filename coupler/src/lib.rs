//! # coupler: the `valsalva` command
//!
//! The coupler starts the participants a case names, supervises them, and drives the coupled
//! generalized-α time loop, all processes at the same levels n + αf and n + αm with one
//! parameter set (see `timeint`): coupling iterations on every interface with a
//! convergence test per field, acceleration per group of fields, the semi-implicit update of
//! the fluid–shell multiplier, and the results (`summary.json`, `interface.h5`).
//!
//! | module | concern |
//! |---|---|
//! | [`case`] | the case file: schema and up-front validation |
//! | [`check`] | `valsalva check`: each physics participant validates its parameters |
//! | [`supervisor`] | starting, watching and stopping participant processes |
//! | [`run`] | the driver: start, set up, step the windows, record, stop |
//! | `peers` | the links to the participants: messages, timeouts, liveness |
//! | `handshake` | handshake, configuration, field lengths, channels, initial outputs |
//! | `fields` | the interface fields and their exchange, headers checked |
//! | `scheme` | one window: serial or parallel coupling iterations, acceptance |
//! | `convergence` | convergence measures per field (relative, absolute, residual-relative) |
//! | [`accel`] | constant relaxation, Aitken, IQN-ILS |
//! | `multiplier` | the semi-implicit update of the fluid–structure multiplier |
//! | [`signals`], `progress` | stop signals; the progress display |
//! | [`output`] | `interface.h5` and `summary.json` |
//! | [`planes`] | a run's cutting planes: PNG frames of the through-plane velocity, and the comparison with a measured series (`valsalva compare-plane`) |
//! | [`cycle`], `plot` | the valve's figures over a cardiac cycle (EOA, CA, volumes, times); `cycle.png` |
//! | [`verify`] | the verification ladder (`valsalva verify`) |
//! | [`bench`] | benchmarks: the transport (`valsalva bench transport`), the coupled valve step (`valsalva bench valve-step`) |
//!
//! Checkpoint and restart ([`checkpoint`]): every `output.checkpoint_every` steps each
//! participant writes its state (`Down::WriteCheckpoint`) and the coupler its own beside
//! them; `valsalva run --resume` reads them back and continues, bit for bit. The checkpoint
//! keeps the case as given (before its design was built), which a resumed run is compared
//! with, naming the first entry that differs.
//!
//! Before any process starts, [`run::prepare`] builds the case's `[design]` into
//! `<out>/design/` and computes its `[prestress]` ([`prestress::prepare`]: the rigid-wall
//! flow, then S₀ by `artery-proc prestress`) into `<out>/prestress/`.
//!
//! The coupler depends on `protocol` and `timeint`, on `stubs` to validate stub
//! parameters before any process starts and for the closed-form references of its
//! verification (the spring chain's modal solution, the tube's and the two masses' data), on
//! `geometry` for designs and on `iga` for the XDMF series it gathers into `results.xdmf`; it
//! never links a physics solver. Its verification runs stub participants, not the physics.
//!
//! ## Example
//! ```no_run
//! use coupler::{case::Case, run::{run_case, RunOptions}, supervisor::ProcessLauncher};
//! let case = Case::load("cases/verify/elastic-tube-1d.toml".as_ref()).unwrap();
//! let opts = RunOptions { out_dir: "out".into(), run_id: None, progress: true, timeout: None, resume: false };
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
pub mod checkpoint;
mod convergence;
pub mod cycle;
pub mod error;
mod fields;
mod handshake;
mod multiplier;
pub mod output;
mod peers;
pub mod planes;
mod plot;
pub mod prestress;
mod progress;
pub mod run;
mod scheme;
pub mod signals;
pub mod study;
pub mod supervisor;
pub mod verify;

pub use error::CouplerError;
