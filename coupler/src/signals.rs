//! SIGINT, SIGTERM and SIGHUP ask a run to stop: a handler sets a flag that the driver and the
//! peer watch check between messages, and the run then ends in order (exit code 130).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

use crate::CouplerError;

/// A signal number set by the handler, 0 if none.
pub static SIGNAL: AtomicUsize = AtomicUsize::new(0);

/// Installs SIGINT/SIGTERM/SIGHUP handlers that ask the run to stop (once per process).
pub fn install_signal_handlers() {
    static DONE: std::sync::Once = std::sync::Once::new();
    DONE.call_once(|| {
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            let flag = Arc::new(AtomicBool::new(false));
            let _ = signal_hook::flag::register(sig, flag.clone());
            std::thread::spawn(move || {
                loop {
                    if flag.load(Ordering::Relaxed) {
                        SIGNAL.store(sig as usize, Ordering::SeqCst);
                        flag.store(false, Ordering::Relaxed);
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            });
        }
    });
}

/// The stop signal, if one came.
///
/// # Errors
/// [`CouplerError::Interrupted`] naming the signal.
pub fn check() -> Result<(), CouplerError> {
    let sig = SIGNAL.load(Ordering::SeqCst);
    if sig != 0 {
        let name = match sig as i32 {
            libc::SIGINT => "SIGINT",
            libc::SIGHUP => "SIGHUP",
            _ => "SIGTERM",
        };
        return Err(CouplerError::Interrupted(name.into()));
    }
    Ok(())
}
