//! The iceoryx2 transport: zero-copy shared memory between processes.
//!
//! Every link (coupler ↔ participant `p` of run `r`) consists of iceoryx2 services named
//! `r/p/ctl/down`, `r/p/ctl/up` (control bytes, `[u8]`), `r/p/ev/down`, `r/p/ev/up` (events that
//! wake a blocked reader) and one `[f64]` publish–subscribe service per field channel,
//! `r/p/field/<id>/<down|up>`, with a [`FieldHeader`] user header. The iceoryx2 prefix
//! (`vs_<run>_`) and root path (`<root>/<run>/`) carry the run id too, so two runs never share a
//! resource, and [`purge_run`] removes everything a run left behind.
//!
//! Field samples are loaned from the publisher's shared-memory pool and written in place by
//! the producer; the consumer reads the very same memory. Waiting polls for
//! [`IpcOptions::spin`], yielding the core between polls (a peer that answers quickly is seen
//! within microseconds, and with more processes than cores a busy spin would starve the peer
//! that has to answer), then blocks on the event service (no core burned while a peer computes).

use std::collections::HashMap;
use std::mem::MaybeUninit;
use std::path::{Path as StdPath, PathBuf};
use std::rc::Rc;
use std::sync::Once;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2_log::Log;

use crate::message::{FieldId, FieldSpec};
use crate::transport::{Endpoint, FieldHeader, FieldViews, TransportError};

type Svc = ipc::Service;

/// Largest control message, in bytes.
pub const CONTROL_CAPACITY: usize = 256 * 1024;

/// Which end of a link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The coupler's end.
    Coupler,
    /// The participant's end.
    Participant,
}

impl Side {
    fn outgoing(self) -> &'static str {
        match self {
            Side::Coupler => "down",
            Side::Participant => "up",
        }
    }
    fn incoming(self) -> &'static str {
        match self {
            Side::Coupler => "up",
            Side::Participant => "down",
        }
    }
}

/// Options of the iceoryx2 transport.
#[derive(Clone, Debug)]
pub struct IpcOptions {
    /// How long a reader spins on its queue before it blocks on the event service.
    pub spin: Duration,
}

impl Default for IpcOptions {
    fn default() -> Self {
        Self {
            spin: Duration::from_micros(100),
        }
    }
}

/// The environment variable that sets how much of iceoryx2's own log is shown.
pub const LOG_ENV: &str = "VALSALVA_LOG";

/// Writes iceoryx2's log messages to stderr as `iceoryx2: <level>: <message>`.
struct IoxLogger;

impl Log for IoxLogger {
    fn log(&self, level: LogLevel, origin: std::fmt::Arguments<'_>, msg: std::fmt::Arguments<'_>) {
        let tag = match level {
            LogLevel::Trace => "trace",
            LogLevel::Debug => "debug",
            LogLevel::Info => "info",
            LogLevel::Warn => "warning",
            LogLevel::Error => "error",
            LogLevel::Fatal => "fatal",
        };
        // The origin is often the Debug form of a whole object (~1 kB): only when debugging.
        if iceoryx2_log::get_log_level() <= LogLevel::Debug as u8 {
            eprintln!("iceoryx2: {tag}: {msg} (in {origin})");
        } else {
            eprintln!("iceoryx2: {tag}: {msg}");
        }
    }
}

/// Routes iceoryx2's log through [`IoxLogger`] at the level of [`LOG_ENV`]: `VALSALVA_LOG=LEVEL`
/// or `VALSALVA_LOG=...,iceoryx2=LEVEL,...` with LEVEL one of trace, debug, info, warn, error
/// (the default), off (only the message of an iceoryx2 panic). Without it, iceoryx2's own
/// `IOX2_LOG_LEVEL` is honoured. Once per process, before iceoryx2 logs anything (a logger set
/// later is refused); [`run_config`], the way into iceoryx2 of every process, calls it.
pub fn init_logging() {
    static ONCE: Once = Once::new();
    static LOGGER: IoxLogger = IoxLogger;
    ONCE.call_once(|| {
        let _ = set_logger(&LOGGER);
        let Ok(spec) = std::env::var(LOG_ENV) else {
            set_log_level_from_env_or(LogLevel::Error);
            return;
        };
        let spec = spec.to_ascii_lowercase();
        let word = spec
            .split(',')
            .find_map(|d| d.trim().strip_prefix("iceoryx2="))
            .or_else(|| spec.split(',').map(str::trim).find(|d| !d.contains('=')))
            .unwrap_or("");
        set_log_level(match word {
            "trace" => LogLevel::Trace,
            "debug" => LogLevel::Debug,
            "info" => LogLevel::Info,
            "warn" | "warning" => LogLevel::Warn,
            "off" | "fatal" => LogLevel::Fatal,
            _ => LogLevel::Error,
        });
    });
}

/// The iceoryx2 configuration of a run: prefix `vs_<run>_`, root path `<root>/<run>/`.
///
/// # Errors
/// [`TransportError::Setup`] if the run id or root are not valid file names.
pub fn run_config(run_id: &str, root: &StdPath) -> Result<Config, TransportError> {
    init_logging();
    let setup = |d: String| TransportError::Setup {
        what: format!("iceoryx2 configuration of run `{run_id}`"),
        detail: d,
    };
    if run_id.is_empty()
        || run_id.len() > 16
        || !run_id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-')
    {
        return Err(setup(
            "a run id is 1 to 16 ASCII letters, digits and '-'".into(),
        ));
    }
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::try_from(format!("vs_{run_id}_").as_str())
        .map_err(|e| setup(format!("prefix: {e:?}")))?;
    let root = run_root(run_id, root);
    let root = format!("{}/", root.display());
    // Listeners are Unix datagram sockets `<root><prefix><u128 id>.event`: keep within sun_path.
    if root.len() + run_id.len() + 4 + 39 + 6 >= 108 {
        return Err(setup(format!(
            "root path {root} is too long for Unix socket names (keep it under ~40 bytes)"
        )));
    }
    cfg.global.set_root_path(
        &Path::try_from(root.as_str()).map_err(|e| setup(format!("root {root}: {e:?}")))?,
    );
    Ok(cfg)
}

/// The directory that holds a run's iceoryx2 files.
pub fn run_root(run_id: &str, root: &StdPath) -> PathBuf {
    root.join(run_id)
}

/// Default root of iceoryx2 files of all runs.
pub fn default_root() -> PathBuf {
    PathBuf::from("/tmp/vs-iox2")
}

/// Every resource a run still has: files in /dev/shm with its prefix, regular files under its
/// root path. Empty after a clean end (and after [`purge_run`]).
pub fn leftovers(run_id: &str, root: &StdPath) -> Vec<PathBuf> {
    let prefix = format!("vs_{run_id}_");
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                out.push(e.path());
            }
        }
    }
    fn walk(p: &StdPath, out: &mut Vec<PathBuf>) {
        if let Ok(rd) = std::fs::read_dir(p) {
            for e in rd.flatten() {
                let path = e.path();
                if path.is_dir() {
                    walk(&path, out);
                } else {
                    out.push(path);
                }
            }
        }
    }
    walk(&run_root(run_id, root), &mut out);
    out
}

/// Removes every resource of a run: the stale resources of its dead nodes, its /dev/shm
/// segments (including the global management segment iceoryx2 never removes) and its root
/// directory. Call it when no process of the run is alive any more and this process has
/// dropped its own [`IpcEndpoint`]s and [`IpcNode`]: iceoryx2 removes the files of its live
/// ports, services and nodes itself as they drop (and warns for each one already gone).
/// While a node of the run is alive (this process's included) it only cleans up after dead
/// nodes, removes no file and returns false.
pub fn purge_run(run_id: &str, root: &StdPath) -> bool {
    if let Ok(cfg) = run_config(run_id, root) {
        let mut alive = false;
        let _ = Node::<Svc>::list(&cfg, |state| {
            match state {
                NodeState::Alive(_) => alive = true,
                NodeState::Dead(v) => {
                    let _ = v.try_remove_stale_resources();
                }
                _ => {}
            }
            CallbackProgression::Continue
        });
        if alive {
            return false;
        }
    }
    for p in leftovers(run_id, root) {
        if p.starts_with("/dev/shm") {
            let _ = std::fs::remove_file(&p);
        }
    }
    let _ = std::fs::remove_dir_all(run_root(run_id, root));
    true
}

/// A node of a run, shared by all the links of one process.
pub struct IpcNode {
    node: Rc<Node<Svc>>,
    run_id: String,
    opts: IpcOptions,
}

impl IpcNode {
    /// Creates the process's node for run `run_id` (signal handling left to the process).
    ///
    /// # Errors
    /// [`TransportError::Setup`].
    pub fn new(
        run_id: &str,
        root: &StdPath,
        name: &str,
        opts: IpcOptions,
    ) -> Result<Self, TransportError> {
        let cfg = run_config(run_id, root)?;
        let setup = |d: String| TransportError::Setup {
            what: format!("iceoryx2 node `{name}`"),
            detail: d,
        };
        let node = NodeBuilder::new()
            .config(&cfg)
            .name(&NodeName::new(name).map_err(|e| setup(format!("{e:?}")))?)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| setup(format!("{e:?}")))?;
        Ok(Self {
            node: Rc::new(node),
            run_id: run_id.into(),
            opts,
        })
    }

    /// Opens (or creates) the link to participant `participant` from side `side`.
    ///
    /// # Errors
    /// [`TransportError::Setup`].
    pub fn link(&self, participant: &str, side: Side) -> Result<IpcEndpoint, TransportError> {
        let base = format!("{}/{}", self.run_id, participant);
        let ctl = |dir: &str| -> Result<PubSubFactory<Svc, [u8], ()>, TransportError> {
            let name = format!("{base}/ctl/{dir}");
            self.node
                .service_builder(&service_name(&name)?)
                .publish_subscribe::<[u8]>()
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(0)
                .subscriber_max_buffer_size(crate::transport::CONTROL_QUEUE)
                .subscriber_max_borrowed_samples(1)
                .enable_safe_overflow(true)
                .open_or_create()
                .map_err(|e| setup_err(&name, e))
        };
        let ev = |dir: &str| {
            let name = format!("{base}/ev/{dir}");
            self.node
                .service_builder(&service_name(&name)?)
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .open_or_create()
                .map_err(|e| setup_err(&name, e))
        };
        let out_ctl = ctl(side.outgoing())?;
        let in_ctl = ctl(side.incoming())?;
        let ctl_pub = out_ctl
            .publisher_builder()
            .initial_max_slice_len(CONTROL_CAPACITY)
            .create()
            .map_err(|e| setup_err("control publisher", e))?;
        let ctl_sub = in_ctl
            .subscriber_builder()
            .create()
            .map_err(|e| setup_err("control subscriber", e))?;
        let notifier = ev(side.outgoing())?
            .notifier_builder()
            .create()
            .map_err(|e| setup_err("notifier", e))?;
        let listener = ev(side.incoming())?
            .listener_builder()
            .create()
            .map_err(|e| setup_err("listener", e))?;
        Ok(IpcEndpoint {
            node: self.node.clone(),
            base,
            side,
            opts: self.opts.clone(),
            ctl_factory: out_ctl,
            ctl_pub,
            ctl_sub,
            notifier,
            listener,
            pubs: HashMap::new(),
            subs: HashMap::new(),
            loaned: HashMap::new(),
            held: HashMap::new(),
        })
    }
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::Setup {
        what: name.into(),
        detail: format!("{e:?}"),
    })
}

fn setup_err(what: &str, e: impl std::fmt::Debug) -> TransportError {
    TransportError::Setup {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

struct Outgoing {
    factory: PubSubFactory<Svc, [f64], FieldHeader>,
    publisher: Publisher<Svc, [f64], FieldHeader>,
    len: usize,
}

/// One end of an iceoryx2 link; made by [`IpcNode::link`]. Not `Send` (iceoryx2 ports are not).
pub struct IpcEndpoint {
    node: Rc<Node<Svc>>,
    base: String,
    side: Side,
    opts: IpcOptions,
    ctl_factory: PubSubFactory<Svc, [u8], ()>,
    ctl_pub: Publisher<Svc, [u8], ()>,
    ctl_sub: Subscriber<Svc, [u8], ()>,
    notifier: Notifier<Svc>,
    listener: Listener<Svc>,
    pubs: HashMap<FieldId, Outgoing>,
    subs: HashMap<FieldId, Subscriber<Svc, [f64], FieldHeader>>,
    loaned: HashMap<FieldId, SampleMutUninit<Svc, [MaybeUninit<f64>], FieldHeader>>,
    held: HashMap<FieldId, Sample<Svc, [f64], FieldHeader>>,
}

impl IpcEndpoint {
    fn field_service(
        &self,
        id: FieldId,
        dir: &str,
    ) -> Result<PubSubFactory<Svc, [f64], FieldHeader>, TransportError> {
        let name = format!("{}/field/{id}/{dir}", self.base);
        self.node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<[f64]>()
            .user_header::<FieldHeader>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| setup_err(&name, e))
    }

    /// True when the peer's control subscriber is connected.
    pub fn peer_present(&self) -> bool {
        self.ctl_factory.dynamic_config().number_of_subscribers() >= 1
    }

    fn try_take(&mut self) -> Result<Option<Vec<u8>>, TransportError> {
        match self.ctl_sub.receive() {
            Ok(Some(s)) => Ok(Some(s.payload().to_vec())),
            Ok(None) => Ok(None),
            Err(e) => Err(TransportError::Receive {
                what: "control message".into(),
                detail: format!("{e:?}"),
            }),
        }
    }
}

impl Endpoint for IpcEndpoint {
    fn send(&mut self, msg: &[u8]) -> Result<(), TransportError> {
        if msg.len() > CONTROL_CAPACITY {
            return Err(TransportError::TooLarge {
                len: msg.len(),
                cap: CONTROL_CAPACITY,
            });
        }
        let send_err = |d: String| TransportError::Send {
            what: "control message".into(),
            detail: d,
        };
        let sample = self
            .ctl_pub
            .loan_slice_uninit(msg.len())
            .map_err(|e| send_err(format!("{e:?}")))?;
        sample
            .write_from_slice(msg)
            .send()
            .map_err(|e| send_err(format!("{e:?}")))?;
        self.notifier
            .notify()
            .map_err(|e| send_err(format!("notify: {e:?}")))?;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, TransportError> {
        let t0 = Instant::now();
        let spin_until = t0 + self.opts.spin.min(timeout);
        loop {
            if let Some(m) = self.try_take()? {
                return Ok(Some(m));
            }
            if Instant::now() >= spin_until {
                break;
            }
            // Yield rather than burn: with more processes than cores (the coupler and two
            // participants on two cores) a busy spin starves the peer that has to answer (a
            // 3-process chain run took 8× longer with `spin_loop` than with `yield_now`).
            std::thread::yield_now();
        }
        let deadline = t0 + timeout;
        let wait_err = |e: iceoryx2::port::listener::ListenerWaitError| TransportError::Receive {
            what: "control event".into(),
            detail: format!("{e:?}"),
        };
        // Drop wake-ups of messages already taken, then block until a new one or the deadline.
        self.listener.try_wait(|_| {}).map_err(wait_err)?;
        loop {
            if let Some(m) = self.try_take()? {
                return Ok(Some(m));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            match self.listener.timed_wait(|_| {}, deadline - now) {
                Ok(_) => {}
                // A signal interrupted the wait: look again, the caller checks its flags on timeout.
                Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {
                    return self.try_take();
                }
                Err(e) => return Err(wait_err(e)),
            }
        }
    }

    fn open_fields(
        &mut self,
        publish: &[FieldSpec],
        subscribe: &[FieldSpec],
    ) -> Result<(), TransportError> {
        for s in publish {
            let factory = self.field_service(s.id, self.side.outgoing())?;
            let publisher = factory
                .publisher_builder()
                .initial_max_slice_len(s.len.max(1))
                .create()
                .map_err(|e| setup_err(&format!("publisher of field `{}`", s.name), e))?;
            self.pubs.insert(
                s.id,
                Outgoing {
                    factory,
                    publisher,
                    len: s.len,
                },
            );
        }
        for s in subscribe {
            let factory = self.field_service(s.id, self.side.incoming())?;
            let sub = factory
                .subscriber_builder()
                .create()
                .map_err(|e| setup_err(&format!("subscriber of field `{}`", s.name), e))?;
            self.subs.insert(s.id, sub);
        }
        Ok(())
    }

    fn connected(&self) -> bool {
        self.peer_present()
            && self
                .pubs
                .values()
                .all(|o| o.factory.dynamic_config().number_of_subscribers() >= 1)
    }

    fn loan(&mut self, id: FieldId) -> Result<(), TransportError> {
        if self.loaned.contains_key(&id) {
            return Ok(());
        }
        let o = self.pubs.get(&id).ok_or(TransportError::UnknownField(id))?;
        let s = o
            .publisher
            .loan_slice_uninit(o.len)
            .map_err(|e| TransportError::Send {
                what: format!("field channel {id}"),
                detail: format!("loan: {e:?}"),
            })?;
        self.loaned.insert(id, s);
        Ok(())
    }

    fn publish(&mut self, id: FieldId, header: FieldHeader) -> Result<(), TransportError> {
        let mut s = self
            .loaned
            .remove(&id)
            .ok_or(TransportError::NotLoaned(id))?;
        *s.user_header_mut() = header;
        // SAFETY: the `loan` contract makes the producer write every value through `views`
        // before publishing; shared memory is zero-filled by the kernel and only ever holds f64
        // written by this publisher, so every element is an initialized f64 in any case.
        let s = unsafe { s.assume_init() };
        s.send().map_err(|e| TransportError::Send {
            what: format!("field channel {id}"),
            detail: format!("{e:?}"),
        })?;
        Ok(())
    }

    fn receive(&mut self, id: FieldId) -> Result<FieldHeader, TransportError> {
        if !self.subs.contains_key(&id) {
            return Err(TransportError::UnknownField(id));
        }
        // Release the held sample first: a subscriber may borrow one sample at a time.
        self.held.remove(&id);
        let sub = &self.subs[&id];
        match sub.receive() {
            Ok(Some(s)) => {
                let h = *s.user_header();
                self.held.insert(id, s);
                Ok(h)
            }
            Ok(None) => Err(TransportError::NoSample(id)),
            Err(e) => Err(TransportError::Receive {
                what: format!("field channel {id}"),
                detail: format!("{e:?}"),
            }),
        }
    }

    fn views(
        &mut self,
        inputs: &[FieldId],
        outputs: &[FieldId],
    ) -> Result<FieldViews<'_>, TransportError> {
        let mut ins = Vec::with_capacity(inputs.len());
        for id in inputs {
            match self.held.get(id) {
                Some(s) => ins.push(s.payload()),
                None if self.subs.contains_key(id) => return Err(TransportError::NoSample(*id)),
                None => return Err(TransportError::UnknownField(*id)),
            }
        }
        for id in outputs {
            if !self.pubs.contains_key(id) {
                return Err(TransportError::UnknownField(*id));
            }
            if !self.loaned.contains_key(id) {
                return Err(TransportError::NotLoaned(*id));
            }
        }
        let mut outs: Vec<(usize, &mut [f64])> = self
            .loaned
            .iter_mut()
            .filter_map(|(id, s)| {
                let pos = outputs.iter().position(|o| o == id)?;
                let p: &mut [MaybeUninit<f64>] = s.payload_mut();
                // SAFETY: see `publish`: the memory holds valid f64 bit patterns; MaybeUninit<f64>
                // has the layout of f64.
                let p: &mut [f64] = unsafe {
                    std::slice::from_raw_parts_mut(p.as_mut_ptr().cast::<f64>(), p.len())
                };
                Some((pos, p))
            })
            .collect();
        outs.sort_by_key(|(p, _)| *p);
        Ok(FieldViews {
            inputs: ins,
            outputs: outs.into_iter().map(|(_, s)| s).collect(),
        })
    }
}

/// Purges every run under `root` none of whose nodes is alive (the remains of a coupler that
/// was itself killed). Returns the run ids purged.
pub fn purge_stale_runs(root: &StdPath) -> Vec<String> {
    let mut purged = Vec::new();
    let Ok(rd) = std::fs::read_dir(root) else {
        return purged;
    };
    for e in rd.flatten() {
        let run = e.file_name().to_string_lossy().to_string();
        let Ok(cfg) = run_config(&run, root) else {
            continue;
        };
        let (mut alive, mut dead) = (false, false);
        let _ = Node::<Svc>::list(&cfg, |state| {
            match state {
                NodeState::Dead(_) => dead = true,
                _ => alive = true,
            }
            CallbackProgression::Continue
        });
        // A run with no node at all may be one that is just starting: only if it is old.
        let old = e
            .metadata()
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().unwrap_or_default() > std::time::Duration::from_secs(60));
        if !alive && (dead || old) {
            purge_run(&run, root);
            purged.push(run);
        }
    }
    purged
}
