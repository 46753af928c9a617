//! The interface fields of a run (preCICE's "data"): who writes each, who reads it, the value
//! sent to its readers and the producer's newest output, and moving them through the links.
//!
//! Every sample carries a [`FieldHeader`] (channel, step, coupling iteration); the coupler
//! writes a reader's changed inputs before it asks for an iteration, and refuses an output
//! whose header is not of the step and iteration it asked for.

use std::time::Instant;

use protocol::FieldHeader;
use protocol::message::{FieldId, StepInfo, TimeLevel};

use crate::CouplerError;
use crate::case::{Case, Producer};
use crate::peers::Peers;

/// One interface field.
pub(crate) struct Field {
    /// Its name in the case.
    pub name: String,
    /// Who writes it.
    pub producer: Producer,
    /// Who reads it (participant indices).
    pub consumers: Vec<usize>,
    /// Values per sample (decided by the producer at configuration).
    pub len: usize,
    /// x: what consumers get.
    pub value: Vec<f64>,
    /// x̃: the producer's newest output.
    pub raw: Vec<f64>,
    /// x̃ of the previous iteration (the reference of non-accelerated fields).
    pub prev_raw: Vec<f64>,
    /// What the consumers used in the last coupling iteration of the step (recorded in the
    /// history, so a replay feeds a consumer exactly what it had).
    pub consumed: Vec<f64>,
    /// Bumped whenever `value` changes; a consumer is sent the field when its copy is older.
    pub version: u64,
    /// Its acceleration group, if any.
    pub group: Option<usize>,
    /// x at the start of the previous window (the extrapolation's xⁿ⁻¹).
    pub window_start: Vec<f64>,
}

impl Field {
    /// A field with no length yet ([`allocate`](Self::allocate) sizes it), no group.
    pub fn new(name: &str, producer: Producer, consumers: Vec<usize>) -> Self {
        Self {
            name: name.into(),
            producer,
            consumers,
            len: 0,
            value: Vec::new(),
            raw: Vec::new(),
            prev_raw: Vec::new(),
            consumed: Vec::new(),
            version: 0,
            group: None,
            window_start: Vec::new(),
        }
    }

    /// Gives the field its length (zeros everywhere).
    pub fn allocate(&mut self, len: usize) {
        self.len = len;
        for v in [
            &mut self.value,
            &mut self.raw,
            &mut self.prev_raw,
            &mut self.consumed,
            &mut self.window_start,
        ] {
            *v = vec![0.0; len];
        }
    }

    /// Starts a window: keeps x (= xⁿ, the last window's result) and, with `extrapolate`,
    /// sends x⁰ = 2xⁿ − xⁿ⁻¹ instead (`first`: no xⁿ⁻¹ yet, nothing extrapolated).
    pub fn start_window(&mut self, extrapolate: bool, first: bool) {
        if extrapolate && !first {
            for (x, old) in self.value.iter_mut().zip(&mut self.window_start) {
                let now = *x;
                *x = 2.0 * now - *old;
                *old = now;
            }
            self.version += 1;
        } else {
            self.window_start.copy_from_slice(&self.value);
        }
    }

    /// The iteration's change ‖x̃ − x‖₂ and ‖x̃‖₂, x the value sent (accelerated fields and the
    /// coupler's own) or the previous output (the others).
    pub fn change(&self) -> (f64, f64) {
        let reference = if self.group.is_some() || self.producer == Producer::Coupler {
            &self.value
        } else {
            &self.prev_raw
        };
        let diff = self
            .raw
            .iter()
            .zip(reference)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        (diff, self.raw.iter().map(|a| a * a).sum::<f64>().sqrt())
    }
}

/// The fields of `case` (no lengths yet), with their acceleration groups.
pub(crate) fn fields_of(case: &Case) -> Vec<Field> {
    let mut fields: Vec<Field> = case
        .fields()
        .iter()
        .map(|(name, p)| {
            let consumers = case
                .participant
                .iter()
                .enumerate()
                .filter(|(_, q)| q.reads.contains(name))
                .map(|(i, _)| i)
                .collect();
            Field::new(name, *p, consumers)
        })
        .collect();
    for (g, a) in case.coupling.acceleration.iter().enumerate() {
        for f in &a.fields {
            if let Some(fl) = fields.iter_mut().find(|x| &x.name == f) {
                fl.group = Some(g);
            }
        }
    }
    fields
}

/// Index of the field called `name`.
pub(crate) fn index(fields: &[Field], name: &str) -> Option<usize> {
    fields.iter().position(|f| f.name == name)
}

/// Reads output `f` of participant `i` into `raw`, refusing a sample that is not of `step`
/// and coupling `iteration` (0, 0 for the initial outputs).
///
/// # Errors
/// [`CouplerError::Transport`]; [`CouplerError::Protocol`] naming both headers.
pub(crate) fn read_output(
    peers: &mut Peers,
    fields: &mut [Field],
    i: usize,
    f: usize,
    step: u64,
    iteration: u32,
) -> Result<(), CouplerError> {
    let t0 = Instant::now();
    let peer = &mut peers.list[i];
    let raw = &mut fields[f].raw;
    let transport = |source| CouplerError::Transport {
        participant: peer.name.clone(),
        source,
    };
    let header = peer
        .ep
        .read_field(f as FieldId, &mut |_, x| raw.copy_from_slice(x))
        .map_err(transport)?;
    header
        .expect(f as FieldId, step, iteration)
        .map_err(|e| CouplerError::Protocol {
            participant: peer.name.clone(),
            detail: format!("output `{}`: {e}", fields[f].name),
        })?;
    peers.exchange += t0.elapsed().as_secs_f64();
    Ok(())
}

/// Writes the inputs of participant `i` that changed since it last got them, with the header
/// of coupling iteration `k` of `info`'s step; returns their channels (the `fresh` list of
/// `Iterate`).
///
/// # Errors
/// [`CouplerError::Transport`].
pub(crate) fn write_inputs(
    peers: &mut Peers,
    fields: &[Field],
    sent: &mut [u64],
    i: usize,
    info: &StepInfo,
    k: u32,
) -> Result<Vec<FieldId>, CouplerError> {
    let t0 = Instant::now();
    let mut fresh = Vec::new();
    let peer = &mut peers.list[i];
    for &f in &peer.inputs {
        let fl = &fields[f];
        if sent[f] == fl.version {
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
        peer.ep
            .write_field(f as FieldId, header, &mut |out| out.copy_from_slice(value))
            .map_err(|source| CouplerError::Transport {
                participant: peer.name.clone(),
                source,
            })?;
        sent[f] = fl.version;
        fresh.push(f as FieldId);
    }
    peers.exchange += t0.elapsed().as_secs_f64();
    Ok(fresh)
}
