//! Start-up of a run: connection, handshake (protocol version, run id, names), the
//! participants' configuration, the negotiation of field lengths (the producer decides, a
//! consumer that declares one must agree; the multiplier has one value per constraint point),
//! the field channels, and the initial outputs.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use protocol::message::{Down, FieldId, FieldSpec, PROTOCOL_VERSION, Up};

use crate::CouplerError;
use crate::case::Producer;
use crate::fields;
use crate::run::{Engine, configure};

/// A declared length and the input an output's length follows.
type Decl = (Option<usize>, Option<(String, usize)>);

impl Engine<'_> {
    /// Every field's length: the producer decides, by a number or as k values per value of one
    /// of its inputs (resolved once that input's length is known); the multiplier has one value
    /// per `dim` values of its fluid velocity.
    ///
    /// # Errors
    /// An output without a length, an output that follows a field it does not read, and lengths
    /// that cannot be resolved (a cycle).
    fn field_lengths(
        &self,
        declared: &[BTreeMap<String, Decl>],
    ) -> Result<Vec<usize>, CouplerError> {
        let mut lens: Vec<Option<usize>> = vec![None; self.fields.len()];
        loop {
            let mut progress = false;
            for f in 0..self.fields.len() {
                if lens[f].is_some() {
                    continue;
                }
                let name = &self.fields[f].name;
                let len = match self.fields[f].producer {
                    Producer::Participant(p) => {
                        let pname = &self.peers.list[p].name;
                        match declared[p].get(name) {
                            Some((Some(l), _)) => Some(*l),
                            Some((None, Some((input, k)))) => {
                                if !self.peers.list[p]
                                    .inputs
                                    .iter()
                                    .any(|&i| self.fields[i].name == *input)
                                {
                                    return Err(CouplerError::Interface(format!(
                                        "`{pname}`: the length of its output `{name}` follows `{input}`, which it does not read"
                                    )));
                                }
                                let i = fields::index(&self.fields, input)
                                    .expect("an input is a field");
                                lens[i].map(|l| k * l)
                            }
                            _ => {
                                return Err(CouplerError::Interface(format!(
                                    "`{pname}` declared no length for its output `{name}`"
                                )));
                            }
                        }
                    }
                    Producer::Coupler => {
                        let m = self.case.multiplier.as_ref().expect("multiplier field");
                        let uf = fields::index(&self.fields, &m.fluid_velocity).expect("validated");
                        match lens[uf] {
                            Some(l) if l % m.dim != 0 => {
                                return Err(CouplerError::Interface(format!(
                                    "`{}` has {l} values, not a multiple of dim = {}",
                                    m.fluid_velocity, m.dim
                                )));
                            }
                            l => l.map(|l| l / m.dim),
                        }
                    }
                };
                if len.is_some() {
                    lens[f] = len;
                    progress = true;
                }
            }
            if lens.iter().all(Option::is_some) {
                return Ok(lens.into_iter().map(|l| l.expect("all resolved")).collect());
            }
            if !progress {
                let open: Vec<&str> = (0..self.fields.len())
                    .filter(|&f| lens[f].is_none())
                    .map(|f| self.fields[f].name.as_str())
                    .collect();
                return Err(CouplerError::Interface(format!(
                    "the lengths of {open:?} follow one another in a cycle"
                )));
            }
        }
    }

    /// Handshake, configuration, field channels, initial outputs.
    ///
    /// # Errors
    /// A participant that does not connect or answer in time, speaks another protocol, or
    /// declares interfaces that do not fit.
    pub(crate) fn setup(&mut self, run_id: &str, startup: Duration) -> Result<(), CouplerError> {
        let case = self.case;
        for i in 0..self.peers.len() {
            let t0 = Instant::now();
            self.peers.list[i].stage = "start-up (connecting)".into();
            while !self.peers.list[i].ep.connected() {
                self.peers.watch()?;
                if t0.elapsed() > startup {
                    let what = format!("did not connect within {:.1} s", startup.as_secs_f64());
                    return Err(self.peers.error(i, what));
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        }
        // Handshake, repeated until answered: a message sent in the instant a subscriber
        // connects can be lost, and the first one is the only one at risk.
        for i in 0..self.peers.len() {
            let t0 = Instant::now();
            let name = self.peers.list[i].name.clone();
            let hello = loop {
                let msg = Down::Handshake {
                    version: PROTOCOL_VERSION,
                    run_id: run_id.into(),
                    participant: name.clone(),
                };
                self.peers.send(i, &msg, "handshake".into())?;
                if let Some(up) = self.peers.poll_reply(i, Duration::from_millis(200))? {
                    break up;
                }
                if t0.elapsed() > startup {
                    let what = format!(
                        "did not answer the handshake within {:.1} s",
                        startup.as_secs_f64()
                    );
                    return Err(self.peers.error(i, what));
                }
            };
            match hello {
                Up::Hello {
                    version,
                    run_id: rid,
                    participant,
                    pid,
                } => {
                    if version != PROTOCOL_VERSION {
                        return Err(CouplerError::Handshake {
                            participant: self.peers.list[i].name.clone(),
                            detail: format!(
                                "speaks protocol version {version}, the coupler {PROTOCOL_VERSION}"
                            ),
                        });
                    }
                    if rid != run_id || participant != self.peers.list[i].name {
                        return Err(CouplerError::Handshake {
                            participant: self.peers.list[i].name.clone(),
                            detail: format!("answered as run `{rid}` participant `{participant}`"),
                        });
                    }
                    self.peers.list[i].summary.pid = Some(pid);
                }
                u => return Err(self.peers.unexpected(i, &u, "Hello")),
            }
        }
        // Configuration.
        let alpha = self.alpha();
        let steps = case.time.n_steps();
        for i in 0..self.peers.len() {
            let cfg = configure(case, i, &self.out_dir, alpha, steps, self.resume);
            self.peers
                .send(i, &Down::Configure(Box::new(cfg)), "configure".into())?;
        }
        let mut declared: Vec<BTreeMap<String, Decl>> = Vec::new();
        for i in 0..self.peers.len() {
            match self.peers.wait(i)? {
                Up::Configured { fields } => declared.push(
                    fields
                        .into_iter()
                        .map(|f| (f.name, (f.len, f.follows)))
                        .collect(),
                ),
                u => return Err(self.peers.unexpected(i, &u, "Configured")),
            }
        }
        let lens = self.field_lengths(&declared)?;
        for (f, len) in lens.into_iter().enumerate() {
            let name = self.fields[f].name.clone();
            for &c in &self.fields[f].consumers {
                if let Some((Some(l), _)) = declared[c].get(&name)
                    && *l != len
                {
                    return Err(CouplerError::Interface(format!(
                        "field `{name}`: its producer writes {len} values, `{}` reads {l}",
                        self.peers.list[c].name
                    )));
                }
            }
            self.fields[f].allocate(len);
        }
        if let Some(m) = &case.multiplier {
            let lf = fields::index(&self.fields, &m.fluid_velocity).map(|f| self.fields[f].len);
            if let Some(w) = &m.weight {
                let lw = fields::index(&self.fields, w).map(|f| self.fields[f].len);
                let lm = fields::index(&self.fields, &m.field).map(|f| self.fields[f].len);
                if lw != lm {
                    return Err(CouplerError::Interface(format!(
                        "multiplier: `{w}` has {lw:?} values, the multiplier `{}` {lm:?}",
                        m.field
                    )));
                }
            }
            for other in [Some(&m.structure_velocity), m.normal.as_ref()]
                .into_iter()
                .flatten()
            {
                let l = fields::index(&self.fields, other).map(|f| self.fields[f].len);
                if l != lf {
                    return Err(CouplerError::Interface(format!(
                        "multiplier: `{other}` has {l:?} values, `{}` {lf:?}",
                        m.fluid_velocity
                    )));
                }
            }
        }
        // Field channels.
        for i in 0..self.peers.len() {
            let spec = |f: &usize| FieldSpec {
                id: *f as FieldId,
                name: self.fields[*f].name.clone(),
                len: self.fields[*f].len,
            };
            let publish: Vec<FieldSpec> = self.peers.list[i].outputs.iter().map(spec).collect();
            let subscribe: Vec<FieldSpec> = self.peers.list[i].inputs.iter().map(spec).collect();
            let name = self.peers.list[i].name.clone();
            self.peers.list[i]
                .ep
                .open_fields(&subscribe, &publish)
                .map_err(|source| CouplerError::Transport {
                    participant: name,
                    source,
                })?;
            self.peers.send(
                i,
                &Down::OpenFields { publish, subscribe },
                "open fields".into(),
            )?;
        }
        for i in 0..self.peers.len() {
            match self.peers.wait(i)? {
                Up::FieldsOpen => {}
                u => return Err(self.peers.unexpected(i, &u, "FieldsOpen")),
            }
            let t0 = Instant::now();
            while !self.peers.list[i].ep.connected() {
                self.peers.watch()?;
                if t0.elapsed() > startup {
                    return Err(self.peers.error(i, "never subscribed to its inputs".into()));
                }
                std::thread::sleep(Duration::from_micros(100));
            }
            for f in self.peers.list[i].outputs.clone() {
                fields::read_output(&mut self.peers, &mut self.fields, i, f, 0, 0)?;
                let fl = &mut self.fields[f];
                fl.value.copy_from_slice(&fl.raw);
                fl.prev_raw.copy_from_slice(&fl.raw);
                fl.version = 1;
            }
        }
        if let Some(m) = self.multiplier {
            self.fields[m].version = 1;
        }
        Ok(())
    }
}
