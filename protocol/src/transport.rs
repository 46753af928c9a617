//! The [`Endpoint`] trait: one end of a link between the coupler and one participant.
//!
//! A link carries two kinds of traffic:
//! - **control messages** ([`crate::Down`], [`crate::Up`]), small, serialized, in order;
//! - **field channels**, one per interface field and direction, each carrying `len` f64 values
//!   plus a [`FieldHeader`]. A producer [`loan`](Endpoint::loan)s a sample, fills it in place
//!   through [`views`](Endpoint::views), and [`publish`](Endpoint::publish)es it; a consumer
//!   [`receive`](Endpoint::receive)s the newest sample and reads it in place through `views`
//!   until it receives the next one. With the iceoryx2 transport the sample *is* shared memory,
//!   so nothing is copied between processes.
//!
//! Ordering: a field sample published before a control message is visible to the peer when it
//! has received that control message. The protocol relies on it: fields first, then the
//! message that says they are fresh.

use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;

use crate::message::{FieldId, FieldSpec, TimeLevel};

/// Control messages that may be sent before the peer reads any (the protocol is lock-step and
/// never has more than two outstanding).
pub const CONTROL_QUEUE: usize = 8;

/// The header of every field sample: which field, which step and iteration, which time level.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("valsalva::FieldHeader")]
pub struct FieldHeader {
    /// Channel index on the link.
    pub field: FieldId,
    /// [`TimeLevel`] as its `u32` value.
    pub level: u32,
    /// Step index.
    pub step: u64,
    /// Coupling iteration (0 for initial and predicted data).
    pub iteration: u32,
    /// Padding, zero.
    pub reserved: u32,
    /// Physical time of the data, in s.
    pub time: f64,
}

impl FieldHeader {
    /// Checks that this sample is of channel `field`, `step` and coupling `iteration`: a
    /// reader refuses a sample from another iteration.
    ///
    /// # Errors
    /// [`TransportError::Header`] naming both headers.
    pub fn expect(&self, field: FieldId, step: u64, iteration: u32) -> Result<(), TransportError> {
        if self.field == field && self.step == step && self.iteration == iteration {
            return Ok(());
        }
        Err(TransportError::Header {
            field,
            got: format!(
                "channel {} step {} iteration {}",
                self.field, self.step, self.iteration
            ),
            expected: format!("channel {field} step {step} iteration {iteration}"),
        })
    }

    /// A header for field `field` at `step`, `iteration`, `level`, `time`.
    pub fn new(field: FieldId, step: u64, iteration: u32, level: TimeLevel, time: f64) -> Self {
        Self {
            field,
            level: level as u32,
            step,
            iteration,
            reserved: 0,
            time,
        }
    }
}

/// Errors of a transport.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// Creating or opening a shared-memory resource failed.
    #[error("transport setup failed for {what}: {detail}")]
    Setup {
        /// The resource, e.g. a service name.
        what: String,
        /// The cause.
        detail: String,
    },
    /// Sending failed.
    #[error("sending {what} failed: {detail}")]
    Send {
        /// The message or field.
        what: String,
        /// The cause.
        detail: String,
    },
    /// Receiving failed.
    #[error("receiving {what} failed: {detail}")]
    Receive {
        /// The message or field.
        what: String,
        /// The cause.
        detail: String,
    },
    /// A field was used that is not open in that direction.
    #[error("field channel {0} is not open in that direction on this link")]
    UnknownField(FieldId),
    /// No sample was available where the protocol guarantees one.
    #[error("no sample of field channel {0} has arrived")]
    NoSample(FieldId),
    /// A field was published without a loan.
    #[error("field channel {0} has no loaned sample to publish")]
    NotLoaned(FieldId),
    /// A control message larger than the channel's capacity.
    #[error("control message of {len} bytes exceeds the channel capacity of {cap} bytes")]
    TooLarge {
        /// Its size.
        len: usize,
        /// The capacity.
        cap: usize,
    },
    /// A field sample from another step or coupling iteration than the one expected.
    #[error("field channel {field} holds a sample of {got}, expected {expected}")]
    Header {
        /// The channel read.
        field: FieldId,
        /// The sample's header.
        got: String,
        /// What the reader expected.
        expected: String,
    },
    /// A control message could not be decoded.
    #[error("undecodable control message: {0}")]
    Decode(String),
    /// The peer is gone.
    #[error("the peer has disconnected")]
    Disconnected,
}

/// In-place views of field samples, built by [`Endpoint::views`].
pub struct FieldViews<'a> {
    /// The held input samples, in the order asked for.
    pub inputs: Vec<&'a [f64]>,
    /// The loaned output samples, in the order asked for.
    pub outputs: Vec<&'a mut [f64]>,
}

/// One end of a coupler ↔ participant link. See the [module docs](self).
pub trait Endpoint {
    /// Sends a control message.
    ///
    /// # Errors
    /// [`TransportError::TooLarge`], [`TransportError::Send`].
    fn send(&mut self, msg: &[u8]) -> Result<(), TransportError>;

    /// Waits up to `timeout` for the next control message; `Ok(None)` on timeout. Spins briefly,
    /// then blocks without burning a core.
    ///
    /// # Errors
    /// [`TransportError::Receive`].
    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, TransportError>;

    /// Opens field channels: `publish` are written by this end, `subscribe` read by it. Both
    /// ends open the same specs with the directions swapped. May be called more than once with
    /// new ids.
    ///
    /// # Errors
    /// [`TransportError::Setup`].
    fn open_fields(
        &mut self,
        publish: &[FieldSpec],
        subscribe: &[FieldSpec],
    ) -> Result<(), TransportError>;

    /// True when the peer is subscribed to this end's control messages and to every field
    /// channel this end publishes (anything sent before that may be lost).
    fn connected(&self) -> bool;

    /// Loans a sample of a published channel; its contents are unspecified until written through
    /// [`views`](Self::views) (every value must be written before [`publish`](Self::publish)).
    ///
    /// # Errors
    /// [`TransportError::UnknownField`], [`TransportError::Send`] if no sample can be loaned.
    fn loan(&mut self, id: FieldId) -> Result<(), TransportError>;

    /// Publishes the loaned sample of a channel with its header.
    ///
    /// # Errors
    /// [`TransportError::NotLoaned`], [`TransportError::Send`].
    fn publish(&mut self, id: FieldId, header: FieldHeader) -> Result<(), TransportError>;

    /// Takes the newest sample of a subscribed channel and holds it (releasing the one held
    /// before) until the next `receive` of that channel. Returns its header.
    ///
    /// # Errors
    /// [`TransportError::NoSample`] if nothing arrived since the last `receive`.
    fn receive(&mut self, id: FieldId) -> Result<FieldHeader, TransportError>;

    /// In-place views: held samples of `inputs`, loaned samples of `outputs`.
    ///
    /// # Errors
    /// [`TransportError::NoSample`] for an input never received, [`TransportError::NotLoaned`]
    /// for an output not loaned, [`TransportError::UnknownField`].
    fn views(
        &mut self,
        inputs: &[FieldId],
        outputs: &[FieldId],
    ) -> Result<FieldViews<'_>, TransportError>;

    /// Writes a whole field in one call: loan, fill, publish.
    ///
    /// # Errors
    /// As [`loan`](Self::loan) and [`publish`](Self::publish).
    fn write_field(
        &mut self,
        id: FieldId,
        header: FieldHeader,
        fill: &mut dyn FnMut(&mut [f64]),
    ) -> Result<(), TransportError> {
        self.loan(id)?;
        fill(
            self.views(&[], &[id])?
                .outputs
                .pop()
                .expect("one output view"),
        );
        self.publish(id, header)
    }

    /// Reads a whole field in one call: receive, then read in place.
    ///
    /// # Errors
    /// As [`receive`](Self::receive).
    fn read_field(
        &mut self,
        id: FieldId,
        read: &mut dyn FnMut(&FieldHeader, &[f64]),
    ) -> Result<FieldHeader, TransportError> {
        let h = self.receive(id)?;
        read(&h, self.views(&[id], &[])?.inputs[0]);
        Ok(h)
    }
}
