//! Starting, watching and stopping participants.
//!
//! A [`Launcher`] starts one participant and hands back the coupler's end of its link and a
//! [`Handle`] to watch it. [`ProcessLauncher`] runs `<role>-proc` programs (and
//! `valsalva-stub` for stub kinds) over iceoryx2 (the product); [`ThreadLauncher`] runs subsolvers in threads over the in-memory transport (tests).
//!
//! Children run in their own process group (a terminal's Ctrl-C reaches only the coupler, which
//! then shuts them down in order) and get SIGKILL if the coupler dies (`PR_SET_PDEATHSIG`), so
//! no participant outlives its run.

use std::fs::File;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread::JoinHandle;
use std::time::Duration;

use protocol::Endpoint;
use protocol::ipc::{IpcNode, IpcOptions, Side};
use protocol::memory;
use protocol::participant::{self, Factory, LoopOptions};

use crate::case::{Case, ROLES};
use crate::error::CouplerError;

/// How a participant is doing.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    /// Still running.
    Alive,
    /// Gone: how (e.g. "was killed by signal 9 (SIGKILL)").
    Gone(String),
}

/// A started participant.
pub enum Handle {
    /// A child process.
    Process {
        /// The child.
        child: Child,
        /// Its program.
        program: PathBuf,
        /// Its log file (stdout and stderr).
        log: PathBuf,
    },
    /// A thread (tests).
    Thread(Option<JoinHandle<()>>),
}

impl Handle {
    /// Polls the participant without blocking (reaps a dead child).
    pub fn status(&mut self) -> Status {
        match self {
            Handle::Process { child, .. } => match child.try_wait() {
                Ok(None) => Status::Alive,
                Ok(Some(st)) => Status::Gone(describe_exit(st)),
                Err(e) => Status::Gone(format!("cannot be waited for ({e})")),
            },
            Handle::Thread(h) => match h {
                Some(j) if !j.is_finished() => Status::Alive,
                _ => Status::Gone("thread ended".into()),
            },
        }
    }

    /// The process id, if a process.
    pub fn pid(&self) -> Option<u32> {
        match self {
            Handle::Process { child, .. } => Some(child.id()),
            Handle::Thread(_) => None,
        }
    }

    /// The program, if a process.
    pub fn program(&self) -> String {
        match self {
            Handle::Process { program, .. } => program.display().to_string(),
            Handle::Thread(_) => "thread".into(),
        }
    }

    /// The last lines of the log, if any.
    pub fn log_tail(&self, lines: usize) -> Option<String> {
        match self {
            Handle::Process { log, .. } => {
                let text = std::fs::read_to_string(log).ok()?;
                let all: Vec<&str> = text.lines().collect();
                let tail = all[all.len().saturating_sub(lines)..].join("\n");
                (!tail.trim().is_empty()).then_some(tail)
            }
            Handle::Thread(_) => None,
        }
    }

    /// Kills the participant (and its process group) and reaps it.
    pub fn kill(&mut self) {
        match self {
            Handle::Process { child, .. } => {
                if matches!(child.try_wait(), Ok(None)) {
                    // SAFETY: plain kill(2) of our own child's process group and the child.
                    unsafe {
                        libc::kill(-(child.id() as i32), libc::SIGKILL);
                        libc::kill(child.id() as i32, libc::SIGKILL);
                    }
                }
                let _ = child.wait();
            }
            Handle::Thread(h) => {
                // A thread cannot be killed; it ends when its link reports the coupler gone.
                if let Some(j) = h.take()
                    && j.is_finished()
                {
                    let _ = j.join();
                }
            }
        }
    }

    /// Waits up to `limit` for the participant to end by itself.
    pub fn wait_for_exit(&mut self, limit: Duration) -> bool {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < limit {
            if self.status() != Status::Alive {
                if let Handle::Thread(h) = self
                    && let Some(j) = h.take()
                {
                    let _ = j.join();
                }
                return true;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        false
    }
}

fn describe_exit(st: std::process::ExitStatus) -> String {
    if let Some(code) = st.code() {
        return format!("exited with code {code}");
    }
    match st.signal() {
        Some(sig) => {
            let name = match sig {
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGABRT => " (SIGABRT)",
                libc::SIGTERM => " (SIGTERM)",
                libc::SIGINT => " (SIGINT)",
                libc::SIGBUS => " (SIGBUS)",
                _ => "",
            };
            format!("was killed by signal {sig}{name}")
        }
        None => "ended".into(),
    }
}

/// Starts participants.
pub trait Launcher {
    /// Starts participant `index` of `case` for run `run_id`, writing logs under `out_dir`.
    ///
    /// # Errors
    /// [`CouplerError::Spawn`].
    fn launch(
        &mut self,
        case: &Case,
        index: usize,
        run_id: &str,
        out_dir: &Path,
    ) -> Result<(Box<dyn Endpoint>, Handle), CouplerError>;

    /// Called when every participant is gone: release transport resources.
    fn teardown(&mut self, _run_id: &str) {}
}

/// The program of every stub participant (the `stubs` crate's binary).
pub const STUB_PROGRAM: &str = "valsalva-stub";

/// Runs participants as processes over iceoryx2.
pub struct ProcessLauncher {
    /// Where participant programs are looked for first (default: next to `valsalva`).
    pub bin_dir: Option<PathBuf>,
    /// Root of iceoryx2 files.
    pub root: PathBuf,
    /// Silence of the coupler a participant tolerates, in s.
    pub participant_timeout: f64,
    node: Option<IpcNode>,
}

impl ProcessLauncher {
    /// A launcher with programs from `bin_dir` (or next to the running executable, then PATH).
    pub fn new(bin_dir: Option<PathBuf>, root: PathBuf) -> Self {
        Self {
            bin_dir,
            root,
            participant_timeout: 3600.0,
            node: None,
        }
    }

    /// The program for a participant.
    pub fn program_for(&self, case: &Case, index: usize) -> PathBuf {
        let p = &case.participant[index];
        if let Some(prog) = &p.program {
            return case.dir.join(prog);
        }
        // The physics run as `<role>-proc`, every stub kind as `valsalva-stub`.
        let name = if p.kind == protocol::subsolver::SOLVER_KIND {
            ROLES
                .iter()
                .find(|r| r.0 == p.role)
                .map(|r| r.1)
                .unwrap_or("valsalva-participant")
        } else {
            STUB_PROGRAM
        };
        let dirs = self.bin_dir.clone().into_iter().chain(
            std::env::current_exe()
                .ok()
                .and_then(|e| e.parent().map(Path::to_path_buf)),
        );
        for d in dirs {
            let cand = d.join(name);
            if cand.is_file() {
                return cand;
            }
        }
        PathBuf::from(name)
    }
}

impl Launcher for ProcessLauncher {
    fn launch(
        &mut self,
        case: &Case,
        index: usize,
        run_id: &str,
        out_dir: &Path,
    ) -> Result<(Box<dyn Endpoint>, Handle), CouplerError> {
        let p = &case.participant[index];
        let program = self.program_for(case, index);
        let spawn_err = |detail: String| CouplerError::Spawn {
            participant: p.name.clone(),
            program: program.display().to_string(),
            detail,
        };
        if self.node.is_none() {
            self.node = Some(
                IpcNode::new(run_id, &self.root, "coupler", IpcOptions::default())
                    .map_err(|e| spawn_err(e.to_string()))?,
            );
        }
        let ep = self
            .node
            .as_ref()
            .unwrap()
            .link(&p.name, Side::Coupler)
            .map_err(|e| spawn_err(e.to_string()))?;
        let logs = out_dir.join("logs");
        std::fs::create_dir_all(&logs)
            .map_err(|e| spawn_err(format!("{}: {e}", logs.display())))?;
        let log = logs.join(format!("{}.log", p.name));
        let f = File::create(&log).map_err(|e| spawn_err(format!("{}: {e}", log.display())))?;
        let f2 = f.try_clone().map_err(|e| spawn_err(e.to_string()))?;
        let mut cmd = Command::new(&program);
        cmd.args(["--run-id", run_id, "--participant", &p.name, "--root"])
            .arg(&self.root)
            .args(["--timeout", &self.participant_timeout.to_string()])
            .stdin(Stdio::null())
            .stdout(f)
            .stderr(f2);
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                libc::setpgid(0, 0);
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|e| spawn_err(e.to_string()))?;
        Ok((
            Box::new(ep),
            Handle::Process {
                child,
                program,
                log,
            },
        ))
    }

    fn teardown(&mut self, run_id: &str) {
        self.node = None;
        protocol::ipc::purge_run(run_id, &self.root);
    }
}

/// A subsolver factory that can be sent to a thread.
pub type ThreadFactory = std::sync::Arc<
    dyn Fn(
            &protocol::message::Configure,
        ) -> Result<Box<dyn protocol::Subsolver>, protocol::SolverError>
        + Send
        + Sync,
>;

/// Runs participants in threads over the in-memory transport (tests).
pub struct ThreadLauncher {
    /// Builds subsolvers from their configuration.
    pub factory: ThreadFactory,
}

fn thread_alive() -> bool {
    true
}

impl Launcher for ThreadLauncher {
    fn launch(
        &mut self,
        case: &Case,
        index: usize,
        run_id: &str,
        _out_dir: &Path,
    ) -> Result<(Box<dyn Endpoint>, Handle), CouplerError> {
        let (coupler, mut part) = memory::pair();
        let opts = LoopOptions {
            run_id: run_id.into(),
            participant: case.participant[index].name.clone(),
            timeout: Duration::from_secs(60),
            coupler_alive: thread_alive,
        };
        let f = self.factory.clone();
        let h = std::thread::spawn(move || {
            let mut build = |c: &protocol::message::Configure| f(c);
            let factory: &mut Factory<'_> = &mut build;
            let _ = participant::run(&mut part, opts, factory);
        });
        Ok((Box::new(coupler), Handle::Thread(Some(h))))
    }
}
