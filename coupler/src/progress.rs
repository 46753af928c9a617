//! Progress of a run: a bar on a terminal (steps, simulated time, the wall seconds per step,
//! ETA), a log line a minute otherwise (and at the first and last step).

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use crate::output::StepRecord;

/// The progress display of one run.
pub(crate) struct Progress {
    steps: u64,
    /// The first step of this run (after a resume, the checkpoint's step + 1).
    first: u64,
    bar: Option<indicatif::ProgressBar>,
    last: Instant,
    enabled: bool,
}

impl Progress {
    /// For a run of `steps` steps starting at `first`; nothing is shown unless `enabled`.
    pub(crate) fn new(steps: u64, first: u64, enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(steps);
            b.set_position(first);
            b.reset_eta();
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] step {pos}/{len} ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Self {
            steps,
            first,
            bar,
            last: Instant::now(),
            enabled,
        }
    }

    /// A step is done.
    pub(crate) fn step(&mut self, rec: &StepRecord, t_start: Instant) {
        let res: Vec<String> = rec
            .residuals
            .iter()
            .map(|(k, v)| format!("{k} {v:.1e}"))
            .collect();
        let done = rec.step + 1;
        let el = t_start.elapsed().as_secs_f64();
        let per_step = el / (done - self.first).max(1) as f64;
        let msg = format!(
            "t = {:.4} s, {per_step:.1} s/step, {} it, {}",
            rec.time,
            rec.iterations,
            res.join(", ")
        );
        if let Some(b) = &self.bar {
            b.set_position(done);
            b.set_message(msg);
        } else if self.enabled
            && (self.last.elapsed() > Duration::from_secs(60)
                || done == self.steps
                || rec.step == self.first)
        {
            let eta = per_step * (self.steps - done) as f64;
            eprintln!("step {done}/{} {msg}, ETA {eta:.0} s", self.steps);
            self.last = Instant::now();
        }
    }

    /// The run is over.
    pub(crate) fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
