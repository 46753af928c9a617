//! Progress of a run: a bar on a terminal, a log line every few seconds otherwise.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use crate::output::StepRecord;

/// The progress display of one run.
pub(crate) struct Progress {
    steps: u64,
    bar: Option<indicatif::ProgressBar>,
    last: Instant,
    enabled: bool,
}

impl Progress {
    /// For a run of `steps` steps; nothing is shown unless `enabled`.
    pub(crate) fn new(steps: u64, enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(steps);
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
        let msg = format!(
            "t = {:.4e} s, {} it, {}",
            rec.time,
            rec.iterations,
            res.join(", ")
        );
        if let Some(b) = &self.bar {
            b.set_position(rec.step + 1);
            b.set_message(msg);
        } else if self.enabled
            && (self.last.elapsed() > Duration::from_secs(5)
                || rec.step + 1 == self.steps
                || rec.step == 0)
        {
            let done = rec.step + 1;
            let el = t_start.elapsed().as_secs_f64();
            let eta = el / done as f64 * (self.steps - done) as f64;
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
