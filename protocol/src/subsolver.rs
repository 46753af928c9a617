//! The [`Subsolver`] trait: what every physics, stub and test double implements.
//!
//! A subsolver owns its discretization and its time-integration state. The participant loop
//! ([`crate::participant`]) drives it from protocol messages, the same way in a separate process
//! (over iceoryx2) and in a test (over the in-memory transport):
//!
//! ```text
//! initialize(cfg)            → declares input and output fields (lengths)
//! initial_outputs(out)       → outputs at t = 0
//! for each step n:
//!   predict(step)            → state at n+1 predicted (same-velocity predictor)
//!   solve(step, k, in, out)  × coupling iterations: inputs at n+αf → outputs at n+αf
//!   accept(step) | reject(step)
//! write_checkpoint / read_checkpoint at any step boundary
//! finalize()
//! ```
//! `solve` may be called any number of times per step with new inputs; each call starts from
//! the predicted state, or from the previous iterate as the solver prefers, but the outputs must
//! be a function of the inputs of that call only (the coupler's acceleration relies on it).

use std::error::Error;

use crate::message::{Configure, FieldDecl, Quantity, StepInfo};

/// Error type of subsolvers: any error, with its causes, as the participant reports it.
pub type SolverError = Box<dyn Error + Send + Sync + 'static>;

/// Result of a subsolver call.
pub type SolverResult<T> = Result<T, SolverError>;

/// The kind of a real physics participant; every other kind is a stub, run by the
/// `valsalva-stub` program (the `stubs` crate), so that no solver links the stubs.
pub const SOLVER_KIND: &str = "solver";

/// Refuses a configuration whose kind is not [`SOLVER_KIND`], for the solver programs' build
/// functions; `program` names the program in the message.
///
/// # Errors
/// A message naming the kind and the program that runs it.
pub fn require_solver(cfg: &crate::message::Configure, program: &str) -> SolverResult<()> {
    if cfg.kind == SOLVER_KIND {
        return Ok(());
    }
    Err(format!(
        "{program} runs kind `{SOLVER_KIND}`, participant `{}` is of kind `{}`: stubs run as \
         `valsalva-stub` (the coupler starts it for every other kind)",
        cfg.participant, cfg.kind
    )
    .into())
}

/// Input fields of one call, read in place.
pub struct Inputs<'a> {
    names: &'a [String],
    data: &'a [&'a [f64]],
}

impl<'a> Inputs<'a> {
    /// Wraps named slices (the order of [`Configure::inputs`]).
    pub fn new(names: &'a [String], data: &'a [&'a [f64]]) -> Self {
        Self { names, data }
    }
    /// The `i`-th input, in the case's order.
    pub fn at(&self, i: usize) -> &'a [f64] {
        self.data[i]
    }
    /// The name of the `i`-th input.
    pub fn name(&self, i: usize) -> &str {
        &self.names[i]
    }
    /// The input called `name`.
    ///
    /// # Errors
    /// If the participant has no input of that name.
    pub fn get(&self, name: &str) -> SolverResult<&'a [f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.data[i])
            .ok_or_else(|| format!("no input field named `{name}`").into())
    }
    /// Number of inputs.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True without inputs.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// Output fields of one call, written in place (every value must be written).
pub struct Outputs<'a, 'b> {
    names: &'a [String],
    data: &'a mut [&'b mut [f64]],
}

impl<'a, 'b> Outputs<'a, 'b> {
    /// Wraps named slices (the order of [`Configure::outputs`]).
    pub fn new(names: &'a [String], data: &'a mut [&'b mut [f64]]) -> Self {
        Self { names, data }
    }
    /// The name of the `i`-th output.
    pub fn name(&self, i: usize) -> &str {
        &self.names[i]
    }
    /// The `i`-th output, in the case's order.
    pub fn at(&mut self, i: usize) -> &mut [f64] {
        self.data[i]
    }
    /// The output called `name`.
    ///
    /// # Errors
    /// If the participant has no output of that name.
    pub fn get(&mut self, name: &str) -> SolverResult<&mut [f64]> {
        match self.names.iter().position(|n| n == name) {
            Some(i) => Ok(self.data[i]),
            None => Err(format!("no output field named `{name}`").into()),
        }
    }
    /// Number of outputs.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True without outputs.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// A physics, a stub or a test double behind the coupling protocol. See the [module docs](self).
pub trait Subsolver {
    /// Sets up from the participant's part of the case and declares the interface: one
    /// [`FieldDecl`] per name of `cfg.inputs` and `cfg.outputs` (in any order), with the length
    /// the solver needs (`None` for an input of any length).
    ///
    /// # Errors
    /// Bad parameters, missing files: the message names the parameter or file.
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>>;

    /// Validates the configuration as [`initialize`](Self::initialize) would, without writing
    /// anything or starting the physics: meshes, named faces, files, points, field names. This
    /// is what `valsalva check` asks of each participant (`<role>-proc check`). The default
    /// accepts what the factory accepted and declares nothing.
    ///
    /// # Errors
    /// As for `initialize`, naming the parameter.
    fn check(&mut self, _cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        Ok(Vec::new())
    }

    /// Writes the outputs at t = 0.
    ///
    /// # Errors
    /// As the physics sees fit.
    fn initial_outputs(&mut self, outputs: &mut Outputs<'_, '_>) -> SolverResult<()>;

    /// Starts a step: predicts the state at n+1. The default does nothing (for solvers that
    /// start every `solve` from the accepted state).
    ///
    /// # Errors
    /// As the physics sees fit.
    fn predict(&mut self, step: &StepInfo) -> SolverResult<()> {
        let _ = step;
        Ok(())
    }

    /// One coupling iteration: given inputs at n+αf, solves and writes outputs at n+αf.
    ///
    /// # Errors
    /// Divergence, NaN, a failed linear solve: the message says which and where.
    fn solve(
        &mut self,
        step: &StepInfo,
        iteration: u32,
        inputs: &Inputs<'_>,
        outputs: &mut Outputs<'_, '_>,
    ) -> SolverResult<()>;

    /// Accepts the last iterate as the state at n+1; returns the quantities of this step.
    ///
    /// # Errors
    /// As the physics sees fit (e.g. failing to write output).
    fn accept(&mut self, step: &StepInfo) -> SolverResult<Vec<Quantity>>;

    /// Discards the iterates of this step; the state returns to n. The default does nothing
    /// (right for solvers that change their state only in `accept`).
    ///
    /// # Errors
    /// As the physics sees fit.
    fn reject(&mut self, step: &StepInfo) -> SolverResult<()> {
        let _ = step;
        Ok(())
    }

    /// The state at the last accepted step, as bytes that [`read_checkpoint`](Self::read_checkpoint)
    /// restores bit for bit. A solver that keeps anything for speed only whose value still
    /// changes its iterates in the last bits (a kept preconditioner, search hints) drops it
    /// here, so that the run after a checkpoint is the same whether or not it was resumed
    /// from it; and it keeps in the bytes what it needs to put its result files back to
    /// this step.
    ///
    /// # Errors
    /// As the physics sees fit.
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>>;

    /// Restores a state written by [`write_checkpoint`](Self::write_checkpoint).
    ///
    /// # Errors
    /// A checkpoint of another solver or configuration.
    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()>;

    /// Ends the run: flushes output; returns final quantities.
    ///
    /// # Errors
    /// As the physics sees fit.
    fn finalize(&mut self) -> SolverResult<Vec<Quantity>> {
        Ok(Vec::new())
    }
}
